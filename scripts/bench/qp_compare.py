#!/usr/bin/env python3
"""Solve every step of `ltrmpc-qp-sequence/1` files (docs/qp-sequence.md) with the QP solvers that
pip-install here, compare them with ltrmpc's own answers and times, and judge every disagreement by
a measure that trusts no solver.

    pip install -r scripts/bench/requirements.txt
    python3 scripts/bench/qp_compare.py target/qp/aggressive.json target/qp/normal.json

Every step is the box QP  min f(w) = 0.5 w'Hw + q'w  s.t.  lower <= w <= upper,  H positive
definite.  By default the steps ltrmpc's solver solved (`method == "solver"`) are compared; a file
with none (the normal run: the bounds never bind) is compared on all its steps, the shortcut steps
where the unconstrained optimum is feasible and ltrmpc called no solver; `--all` always compares
all steps.  `fallback` steps are never compared (their `x_ours` is not a solution).

Each solver gets every step cold: a fresh setup per step (the Hessian may change from step to step
with the scheduled input gain), no warm start.  Times are the solver's OWN reported time where it
reports one, and the wall time of the Python call for every solver.  The own time includes the
solver's setup (scaling, factorisation of H): H changes at every step, so that is per-step work.

    solver     interface          own time (setup + solve)            settings
    clarabel   clarabel (Python)  solution.solve_time (*)             tol_gap_abs = tol_gap_rel = tol_feas = 1e-12, max_iter 200
    osqp       osqp 1.x           info.run_time (setup+solve+polish)  eps_abs = eps_rel = 1e-8, polish on, max_iter 200000
    piqp       piqp.DenseSolver   result.info.run_time                eps_abs = eps_rel = 1e-8, duality gap abs 1e-12, rel 0 (**)
    proxqp     proxsuite dense    results.info.run_time (µs)          eps_abs = 1e-10, eps_rel = 0, native box constraints
    daqp       daqp.solve         info setup_time + solve_time        primal_tol = 1e-9 (active set: exact up to round-off)
    daqp_hot   daqp.solve         info solve_time (setup excluded)    as daqp, hot-started: the previous step's active set shifted
    quadprog   quadprog.solve_qp  none (wall only)                    none (dual active set, exact up to round-off)
    highs      highspy.Highs      getRunTime() of run()               qp_regularization_value = 0 (***), column bounds

*   Clarabel's solve_time is the total of its timers, setup included; ltrmpc's in-loop figure
    subtracts the one-time setup of its kept solver (data updated and H refactored per step).
**  PIQP's default duality-gap test is relative to the objective (|f| up to 150 here), so it
    stops with an absolute gap up to about 1e-8, and f(w) - f* <= gap leaves |w - w*| up to
    sqrt(2 gap / lambda_min(H)), about 1e-2 (lambda_min about 1e-4): it disagreed with ours by
    1e-3 with eps = 1e-10 on every test.  An absolute gap test 1e-12 (rel 0) brings it within 4e-5.
*** HiGHS's active-set QP solver adds qp_regularization_value * I to H (default 1e-7), so it solves
    a different QP; with lambda_min(H) about 1e-4 that moved w by up to 1e-3.  H is positive
    definite, so no regularisation is needed.  HiGHS is given the bounds as column bounds (no
    rows); on problems whose optimum is interior (the normal run) it then reports 0 QP iterations
    and returns w with a KKT residual up to about 1e-4, which the check below attributes to HiGHS.
    Passing the bounds as rows instead makes it exact but 2x (aggressive) to 19x (normal) slower
    by its own run time, so the native form is kept.

The other tolerances are tighter than the defaults because the problem is ill-conditioned
(cond(H) about 1e5 for the quadrotor at N = 50): the late-horizon entries of w are poorly determined.

THE CHECK.  For every compared w (ltrmpc's and each solver's) the script computes, from H, q and the
bounds alone:
  * the KKT residual  r(w) = |w - P(w - g)|_inf,  g = Hw + q,  P the projection on the box.  It is
    zero exactly at the optimum; componentwise it is |g_i| where the bound g_i pushes towards is not
    reached (stationarity with multiplier 0) and the slack to that bound where it is (the
    complementarity gap of the multiplier lambda_i = -g_i), and it includes any bound violation.
    The breakdown (stationarity |g + lambda|, complementarity |lambda_i| * slack_i with lambda from
    the bounds as just said, bound violation) is printed in the KKT table;
  * the error bound  e(w) = (1 + lambda_max(H)) / lambda_min(H) * |r(w)|_2 >= |w - w*|_2,  which
    holds for any w (strong convexity and the projection's variational inequality);
  * the objective f(P(w)) at w projected on the box, against f(x_ours).
A solver that disagrees with ours by more than --tol on a step is held against OURS only if its
answer is at least as good there: a KKT residual no larger than ours, or an objective lower than
ours by more than round-off (1e-12 |f|).  Otherwise the disagreement is reported as the solver's
("no (its KKT residual X)") and does not fail the run; the e-bounds must then explain the gap
(|w - x_ours| <= e(w) + e(x_ours)), which is checked as a consistency test of the measure itself.

Exit status 1 if ours is held to be worse than a more accurate solver's on some step, if a solver
errors or reports a status other than solved, or if a gap is not explained; solvers that are not
installed are listed and skipped (exit status unaffected unless --require-all).

ltrmpc's reference rows use the file's `solver_time_us` (Clarabel's own `info.solve_time` in the
loop, less the one-time setup: kept solver, data updated per step) and `step_time_us` (the whole law
step, wall time).  "ratio" is a solver's median time (own where reported, else wall) over ltrmpc's
in-loop solver median.
"""

import argparse
import contextlib
import json
import math
import os
import sys
import time

import numpy as np
import scipy.sparse as sp


def load(path):
    with open(path) as f:
        seq = json.load(f)
    if seq.get("format") != "ltrmpc-qp-sequence/1":
        sys.exit(f"{path}: format {seq.get('format')!r} is not ltrmpc-qp-sequence/1")
    n = seq["n_vars"]
    hess = []
    for i, h in enumerate(seq["hessians"]):
        if h["n"] != n or len(h["colptr"]) != n + 1:
            sys.exit(f"{path}: hessians[{i}] is not {n}x{n}")
        upper = sp.csc_matrix((h["nzval"], h["rowval"], h["colptr"]), shape=(n, n))
        full = upper + sp.triu(upper, k=1).T
        hess.append({"upper": sp.csc_matrix(upper), "dense": full.toarray(), "eig": None})
    return seq, hess


def eig_range(h):
    """(lambda_min, lambda_max) of a Hessian, computed once."""
    if h["eig"] is None:
        ev = np.linalg.eigvalsh(h["dense"])
        h["eig"] = (float(ev[0]), float(ev[-1]))
    return h["eig"]


@contextlib.contextmanager
def quiet_c_stdout():
    """Silence what C libraries print on the process's stdout (OSQP's notices, HiGHS's banner)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


def percentile(v, q):
    """Nearest-rank percentile (as ltrmpc's TimeStats)."""
    s = sorted(v)
    if not s:
        return math.nan
    return s[min(max(math.ceil(q * len(s)), 1), len(s)) - 1]


# ------------------------------------------------------------------------------------------------
# The measure that trusts no solver
# ------------------------------------------------------------------------------------------------


def objective(hd, q, w):
    return float(0.5 * w @ hd @ w + q @ w)


def kkt(h, q, lo, hi, w):
    """KKT residual, its breakdown, error bound and objective of w for the box QP (module doc)."""
    hd = h["dense"]
    g = hd @ w + q
    step = w - g
    p = np.clip(step, lo, hi)
    res = w - p
    # lambda from the bounds: -g_i on the components whose bound the gradient step reaches, else 0
    at_bound = (step < lo) | (step > hi)
    lam = np.where(at_bound, -g, 0.0)
    slack = np.where(lam >= 0.0, hi - w, w - lo)
    viol = float(max(np.max(lo - w), np.max(w - hi), 0.0))
    mu, big = eig_range(h)
    wp = np.clip(w, lo, hi)
    return {
        "res": float(np.max(np.abs(res))),
        "stat": float(np.max(np.abs(g + lam))),
        "comp": float(np.max(np.abs(lam) * np.abs(slack))),
        "viol": viol,
        "bound": (1.0 + big) / mu * float(np.linalg.norm(res)),
        "obj": objective(hd, q, wp),
    }


# ------------------------------------------------------------------------------------------------
# Solvers: each takes (h, q, lo, hi) with h = {"dense", "upper"} and returns (w, own_time_s or None, ok)
# ------------------------------------------------------------------------------------------------


def solver_clarabel(m=None):
    import clarabel

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        a = sp.vstack([sp.identity(n, format="csc"), -sp.identity(n, format="csc")]).tocsc()
        b = np.concatenate([hi, -lo])
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-12
        s.max_iter = 200
        solver = clarabel.DefaultSolver(h["upper"], q, a, b, [clarabel.NonnegativeConeT(2 * n)], s)
        sol = solver.solve()
        ok = str(sol.status) in ("Solved", "SolverStatus.Solved")
        return np.array(sol.x), sol.solve_time, ok

    return solve


def solver_osqp(m=None):
    import osqp

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        prob = osqp.OSQP()
        with quiet_c_stdout():
            prob.setup(
                h["upper"],
                q,
                sp.identity(n, format="csc"),
                lo,
                hi,
                verbose=False,
                eps_abs=1e-8,
                eps_rel=1e-8,
                polishing=True,
                max_iter=200000,
            )
            res = prob.solve()
        status = str(res.info.status).lower()
        ok = status.split(".")[-1] == "solved"
        return np.array(res.x), res.info.run_time, ok

    return solve


def solver_piqp(m=None):
    import piqp

    def solve(h, q, lo, hi, k=None):
        s = piqp.DenseSolver()
        st = s.settings
        st.verbose = False
        st.eps_abs = st.eps_rel = 1e-8
        # the default gap test is relative to |f|: see the module doc (**)
        st.eps_duality_gap_abs = 1e-12
        st.eps_duality_gap_rel = 0.0
        st.compute_timings = True
        s.setup(np.asfortranarray(h["dense"]), q, None, None, None, None, None, lo, hi)
        status = s.solve()
        return np.array(s.result.x), s.result.info.run_time, status == piqp.PIQP_SOLVED

    return solve


def solver_proxqp(m=None):
    import proxsuite

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)
        qp.settings.eps_abs = 1e-10
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        qp.settings.compute_timings = True
        qp.init(h["dense"], q, None, None, None, None, None, lo, hi)
        qp.solve()
        ok = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return np.array(qp.results.x), qp.results.info.run_time * 1e-6, ok

    return solve


def solver_daqp(m=None):
    import daqp

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        x, _, flag, info = daqp.solve(
            h["dense"], q, np.zeros((0, n)), hi, lo, np.zeros(n, dtype=np.int32), primal_tol=1e-9
        )
        return np.array(x), info["setup_time"] + info["solve_time"], flag == 1

    return solve


def solver_daqp_hot(m=None):
    """DAQP hot-started as an MPC law would run it: each step starts from the previous compared
    step's active set shifted by the steps between them (the horizon moves on; the last block
    repeats), given as `sense` (1 = upper bound active, 3 = lower). The time is DAQP's solve time
    alone: its setup (the factorisation of H) is excluded, as a solver kept between steps with a
    fixed H would skip it — with the scheduled B(u(k-1)) H changes at every step, so this is DAQP
    at its best, not a like-for-like cost."""
    import daqp

    state = {"k": None, "sense": None, "m": m}

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        sense = np.zeros(n, dtype=np.int32)
        if state["sense"] is not None and k is not None and state["k"] is not None:
            m = state["m"]
            shift = max(k - state["k"], 0) * m
            prev = state["sense"]
            if shift < n:
                sense[: n - shift] = prev[shift:]
                for j in range(n - shift, n):
                    sense[j] = prev[n - m + (j - (n - shift)) % m]
        x, _, flag, info = daqp.solve(
            h["dense"], q, np.zeros((0, n)), hi, lo, sense, primal_tol=1e-9
        )
        lam = np.asarray(info["lam"])
        state["sense"] = np.where(lam > 0, 1, np.where(lam < 0, 3, 0)).astype(np.int32)
        state["k"] = k
        return np.array(x), info["solve_time"], flag == 1

    return solve


def solver_quadprog(m=None):
    import quadprog

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        c = np.hstack([np.identity(n), -np.identity(n)])
        b = np.concatenate([lo, -hi])
        x = quadprog.solve_qp(h["dense"], -q, c, b, 0)[0]
        return np.array(x), None, True

    return solve


def solver_highs(m=None):
    import highspy

    def solve(h, q, lo, hi, k=None):
        n = len(q)
        lower = sp.tril(h["upper"].T, format="csc")  # HiGHS takes the lower triangle by columns
        model = highspy.HighsModel()
        model.hessian_.dim_ = n
        model.hessian_.start_ = lower.indptr
        model.hessian_.index_ = lower.indices
        model.hessian_.value_ = lower.data
        lp = model.lp_
        lp.num_col_ = n
        lp.num_row_ = 0
        lp.col_cost_ = q
        lp.col_lower_ = lo
        lp.col_upper_ = hi
        with quiet_c_stdout():  # the constructor prints a banner
            solver = highspy.Highs()
        solver.setOptionValue("output_flag", False)
        # HiGHS adds this multiple of I to H unless told not to: see the module doc (***)
        solver.setOptionValue("qp_regularization_value", 0.0)
        solver.passModel(model)
        solver.run()
        ok = solver.getModelStatus() == highspy.HighsModelStatus.kOptimal
        return np.array(solver.getSolution().col_value), solver.getRunTime(), ok

    return solve


# (name, factory, warm-started, own time includes the per-step setup for this step's H)
FACTORIES = [
    ("clarabel", solver_clarabel, False, True),
    ("osqp", solver_osqp, False, True),
    ("piqp", solver_piqp, False, True),
    ("proxqp", solver_proxqp, False, True),
    ("daqp", solver_daqp, False, True),
    ("daqp_hot", solver_daqp_hot, True, False),
    ("quadprog", solver_quadprog, False, True),
    ("highs", solver_highs, False, True),
]


def version_of(name):
    import importlib.metadata as md

    pkg = {"proxqp": "proxsuite", "highs": "highspy", "daqp_hot": "daqp"}.get(name, name)
    try:
        return md.version(pkg)
    except md.PackageNotFoundError:
        return "?"


def compare_file(path, args, solvers):
    """Compare one sequence file: (failed, {solver: verdict}, json rows); failed when the
    comparison fails."""
    seq, hess = load(path)
    usable = [s for s in seq["steps"] if s["method"] != "fallback"]
    solver_steps = [s for s in usable if s["method"] == "solver"]
    steps = usable if args.all or not solver_steps else solver_steps
    print(
        f"{path}: {seq['description']}\n"
        f"{len(steps)} of {len(seq['steps'])} steps compared "
        f"({'all non-fallback steps' if steps is usable else 'the solver steps'}; "
        f"{len(solver_steps)} solver steps), n = {seq['n_vars']} variables, "
        f"{len(seq['hessians'])} distinct H; ltrmpc solver {seq['solver']['name']}"
    )
    if not steps:
        print("  nothing to compare")
        return False, {}, []
    data = []
    for s in steps:
        h = hess[s["H"]]
        q, lo, hi = np.array(s["q"]), np.array(s["lower"]), np.array(s["upper"])
        x = np.array(s["x_ours"])
        data.append((h, q, lo, hi, x, kkt(h, q, lo, hi, x)))
    conds = [b / a for a, b in (eig_range(d[0]) for d in data)]
    own = [s["solver_time_us"] for s in steps if s.get("solver_time_us") is not None]
    wall = [s["step_time_us"] for s in steps]
    ours_med = percentile(own, 0.5) if own else percentile(wall, 0.5)
    ours_k = [d[5] for d in data]
    ours_cert = sum(k["bound"] <= args.tol for k in ours_k)
    print(
        f"cond(H) {min(conds):.2g} … {max(conds):.2g}; ours: max KKT residual "
        f"{max(k['res'] for k in ours_k):.1e}, error bound |x_ours - w*|_2 <= "
        f"{max(k['bound'] for k in ours_k):.1e} (within {args.tol:g} on {ours_cert} of "
        f"{len(steps)} steps)"
    )
    m = seq["n_inputs"]
    rows, kkt_rows, missing, failed, verdicts, json_rows = [], [], [], False, {}, []
    for name, factory, warm, setup_included in solvers:
        try:
            solve = factory(m)
        except ImportError as e:
            missing.append(f"{name} ({e})")
            continue
        own_t, wall_t = [], []
        worst = worst_u = 0.0
        st = {"res": 0.0, "stat": 0.0, "comp": 0.0, "viol": 0.0, "bound": 0.0}
        gap_hi, gap_lo = -math.inf, math.inf
        errors, disagree, blamed, unexplained, disagree_res = 0, 0, 0, 0, 0.0
        for (h, q, lo, hi, x_ours, ko), step in zip(data, steps):
            t0 = time.perf_counter()
            try:
                w, t_own, ok = solve(h, q, lo, hi, step.get("k"))
            except Exception as e:  # a solver error fails the run
                w, t_own, ok = np.full(len(q), np.nan), None, False
                print(f"  {name}: {type(e).__name__}: {e}", file=sys.stderr)
            t1 = time.perf_counter()
            wall_t.append((t1 - t0) * 1e6)
            if t_own is not None:
                own_t.append(t_own * 1e6)
            if not ok or not np.all(np.isfinite(w)):
                errors += 1
                continue
            d = float(np.max(np.abs(w - x_ours)))
            worst = max(worst, d)
            worst_u = max(worst_u, float(np.max(np.abs(w[:m] - x_ours[:m]))))
            k = kkt(h, q, lo, hi, w)
            for key in st:
                st[key] = max(st[key], k[key])
            gap = k["obj"] - ko["obj"]
            gap_hi, gap_lo = max(gap_hi, gap), min(gap_lo, gap)
            if d > args.tol:
                disagree += 1
                disagree_res = max(disagree_res, k["res"])
                lower_obj = gap < -1e-12 * max(1.0, abs(ko["obj"]))
                if k["res"] <= ko["res"] or lower_obj:
                    blamed += 1  # its answer is at least as good as ours: ours is at fault
                elif d > k["bound"] + ko["bound"]:
                    unexplained += 1  # cannot happen if the measure is right
        if errors:
            verdict = f"ERROR ({errors} steps)"
        elif blamed:
            verdict = f"NO: ours worse ({blamed} steps)"
        elif unexplained:
            verdict = f"NO: unexplained ({unexplained})"
        elif disagree:
            verdict = f"no ({disagree} steps; its KKT residual {disagree_res:.1e})"
        else:
            verdict = "yes"
        failed |= bool(errors or blamed or unexplained)
        verdicts[name] = verdict
        t_med = percentile(own_t, 0.5) if own_t else percentile(wall_t, 0.5)
        label = f"{name} {version_of(name)}"
        rows.append(
            (
                label,
                f"{percentile(own_t, 0.5):.1f}" if own_t else "–",
                f"{percentile(own_t, 0.99):.1f}" if own_t else "–",
                f"{percentile(wall_t, 0.5):.1f}",
                f"{t_med / ours_med:.2f}",
                f"{worst:.1e}",
                f"{worst_u:.1e}",
                f"{st['res']:.1e}",
                f"{gap_lo:+.1e} … {gap_hi:+.1e}" if math.isfinite(gap_hi) else "–",
                verdict,
            )
        )
        kkt_rows.append(
            (label, st["res"], st["stat"], st["comp"], st["viol"], st["bound"])
        )
        json_rows.append({
            "name": label,
            "ours": False,
            "warm": warm,
            "setup_included": setup_included,
            "median_us": t_med,
            "p99_us": percentile(own_t, 0.99) if own_t else percentile(wall_t, 0.99),
            "agrees": verdict == "yes",
        })
    ok_res = max(k["res"] for k in ours_k)
    ours_rows = []
    if own:
        ours_rows.append(
            (f"ltrmpc {seq['solver']['name']} (in loop)", f"{percentile(own, 0.5):.1f}",
             f"{percentile(own, 0.99):.1f}", "–", "1.00", "–", "–", f"{ok_res:.1e}", "0", "-")
        )
    ours_rows.append(
        ("ltrmpc law step (in loop)", "–", "–", f"{percentile(wall, 0.5):.1f}",
         f"{percentile(wall, 0.5) / ours_med:.2f}", "–", "–", f"{ok_res:.1e}", "0", "-")
    )
    # every ltrmpc law the export timed on these steps (replayed in order; the whole law step)
    for law in seq.get("laws", []):
        # (JSON null: a law with no steps timed)
        law = {k: (math.nan if v is None else v) for k, v in law.items()}
        agrees = law["max_first_move_diff"] <= args.tol
        ours_rows.append(
            (f"ltrmpc {law['name']} (replay)", "–", "–", f"{law['median_us']:.1f}",
             f"{law['median_us'] / ours_med:.2f}", "–", f"{law['max_first_move_diff']:.1e}",
             "–", "–", "yes" if agrees else "no (unconstrained)" if law["name"] == "unconstrained"
             else "no")
        )
        json_rows.append({
            "name": f"ltrmpc {law['name']}",
            "ours": True,
            "warm": law["name"] != "unconstrained",
            "setup_included": True,
            "median_us": law["median_us"],
            "p99_us": law["p99_us"],
            "agrees": agrees,
        })
    header = (
        "solver", "own med µs", "own p99 µs", "wall med µs", "ratio", "max|Δw|∞", "max|Δu(k)|∞",
        "max KKT res", "f(w) − f(ours)", f"agrees ≤ {args.tol:g}",
    )
    fmt = "{:<28} {:>10} {:>10} {:>11} {:>6} {:>9} {:>11} {:>11} {:>21}  {}"
    print(fmt.format(*header))
    for r in ours_rows + rows:
        print(fmt.format(*r))
    kfmt = "{:<28} {:>11} {:>13} {:>15} {:>10} {:>14}"
    print(kfmt.format("KKT, max over steps", "residual r", "stationarity", "complementarity",
                      "violation", "error bound e"))
    ko_all = [("ltrmpc (x_ours)", *(max(k[key] for k in ours_k)
                                     for key in ("res", "stat", "comp", "viol", "bound")))]
    for r in ko_all + kkt_rows:
        print(kfmt.format(r[0], *(f"{v:.1e}" for v in r[1:])))
    if missing:
        print("not installed (skipped): " + "; ".join(missing))
    if missing and args.require_all:
        failed = True
    return failed, verdicts, json_rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sequence", nargs="+", help="ltrmpc-qp-sequence/1 JSON files")
    ap.add_argument("--all", action="store_true", help="also compare the shortcut steps")
    ap.add_argument("--tol", type=float, default=1e-4, help="agreement tolerance on |w - x_ours|_inf")
    ap.add_argument("--solvers", default="", help="comma-separated subset of solvers")
    ap.add_argument("--require-all", action="store_true", help="fail if a solver is missing")
    ap.add_argument(
        "--json",
        metavar="OUT",
        help="write {stem: {rows: [{name, ours, warm, setup_included, median_us, p99_us, "
        "agrees}]}} per input file to OUT",
    )
    args = ap.parse_args()
    wanted = set(filter(None, args.solvers.split(",")))
    unknown = wanted - {f[0] for f in FACTORIES}
    if unknown:
        ap.error(f"unknown solvers: {', '.join(sorted(unknown))}")
    solvers = [f for f in FACTORIES if not wanted or f[0] in wanted]
    failed, out = False, {}
    for i, path in enumerate(args.sequence):
        if i:
            print()
        bad, _, json_rows = compare_file(path, args, solvers)
        failed |= bad
        out[os.path.splitext(os.path.basename(path))[0]] = {"rows": json_rows}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
