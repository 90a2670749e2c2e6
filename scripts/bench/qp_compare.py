#!/usr/bin/env python3
"""Solve every step of an `ltrmpc-qp-sequence/1` file (docs/qp-sequence.md) with the QP solvers
that pip-install here and compare them with ltrmpc's own answers and times.

    pip install -r scripts/bench/requirements.txt
    python3 scripts/bench/qp_compare.py target/qp/aggressive.json

Every step is the box QP  min 0.5 w'Hw + q'w  s.t.  lower <= w <= upper.  By default only the steps
ltrmpc's solver solved (`method == "solver"`) are compared; `--all` adds the shortcut steps (where
the unconstrained optimum is feasible and ltrmpc called no solver).

Each solver gets every step cold: a fresh setup per step (the Hessian may change from step to step
with the scheduled input gain), no warm start. Times are the solver's OWN reported solve time
where it reports one (setup excluded), otherwise the wall time of the call:

    solver     interface          time reported                       tolerances
    clarabel   clarabel (Python)  solution.solve_time (incl. setup*)  tol_gap_abs = tol_gap_rel = tol_feas = 1e-12, max_iter 200
    osqp       osqp 1.x           info.solve_time + info.polish_time  eps_abs = eps_rel = 1e-8, polish on, max_iter 200000
    piqp       piqp.DenseSolver   result.info.solve_time              eps_abs = eps_rel = eps_duality_gap_abs/rel = 1e-10
    proxqp     proxsuite dense    results.info.solve_time (µs)        eps_abs = 1e-10, eps_rel = 0, native box constraints
    daqp       daqp.solve         info["solve_time"]                  primal_tol = 1e-9 (active set: exact up to round-off)
    quadprog   quadprog.solve_qp  wall time of the call               none (dual active set, exact up to round-off)
    highs      qpsolvers 'highs'  wall time of qpsolvers.solve_qp     primal/dual feasibility 1e-10

* Clarabel's solve_time is the total of its timers, setup included (for a fresh solver per step,
  setup + solve); ltrmpc's in-loop figure subtracts the one-time setup of its kept solver.

The tolerances are tighter than each solver's default because the problem is ill-conditioned
(cond(H) about 2e5 for the quadrotor at N = 50): the late-horizon entries of w are poorly determined,
and an interior-point or ADMM answer at its default 1e-8 differs from the exact optimum by 1e-3 to
1e-2 there (while its first move u(k) is much closer). These are the loosest settings (tried in
decades) at which each solver met the 1e-4 agreement on the aggressive quadrotor sequence, where it
could: PIQP (down to 1e-12) and HiGHS (down to 1e-10) did not.

ltrmpc's reference row uses the file's `solver_time_us` (Clarabel's own `info.solve_time` in the
loop, less the one-time setup: kept solver, data updated per step) and `step_time_us` (the whole law step, wall time).

The table: median and p99 per-step time, the ratio of each median to ltrmpc's own solver-time
median, the largest |w - x_ours|_inf over the steps (and over the first move u(k) alone), and
whether w agrees within --tol (default 1e-4) on every step. Exit status 1 if any installed solver fails a step or disagrees; solvers that are
not installed are listed and skipped (exit status unaffected unless --require-all).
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
        hess.append({"upper": sp.csc_matrix(upper), "dense": full.toarray()})
    return seq, hess


@contextlib.contextmanager
def quiet_c_stdout():
    """Silence what C libraries print on the process's stdout (OSQP's polish notices)."""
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
# Solvers: each takes (H_dense, H_upper_csc, q, lo, hi) and returns (w, own_time_s or None, ok)
# ------------------------------------------------------------------------------------------------


def solver_clarabel():
    import clarabel

    def solve(hd, hu, q, lo, hi):
        n = len(q)
        a = sp.vstack([sp.identity(n, format="csc"), -sp.identity(n, format="csc")]).tocsc()
        b = np.concatenate([hi, -lo])
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-12
        s.max_iter = 200
        solver = clarabel.DefaultSolver(hu, q, a, b, [clarabel.NonnegativeConeT(2 * n)], s)
        sol = solver.solve()
        ok = str(sol.status) in ("Solved", "SolverStatus.Solved")
        return np.array(sol.x), sol.solve_time, ok

    return "clarabel", solve, "own"


def solver_osqp():
    import osqp

    def solve(hd, hu, q, lo, hi):
        n = len(q)
        prob = osqp.OSQP()
        with quiet_c_stdout():
            return _solve(prob, hu, q, lo, hi, n)

    def _solve(prob, hu, q, lo, hi, n):
        prob.setup(
            hu,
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
        ok = status == "solved" or "solved" == status.split(".")[-1]
        return np.array(res.x), res.info.solve_time + res.info.polish_time, ok

    return "osqp", solve, "own"


def solver_piqp():
    import piqp

    def solve(hd, hu, q, lo, hi):
        s = piqp.DenseSolver()
        s.settings.verbose = False
        st = s.settings
        st.eps_abs = st.eps_rel = 1e-10
        st.eps_duality_gap_abs = st.eps_duality_gap_rel = 1e-10
        st.compute_timings = True
        s.setup(np.asfortranarray(hd), q, None, None, None, None, None, lo, hi)
        status = s.solve()
        return np.array(s.result.x), s.result.info.solve_time, status == piqp.PIQP_SOLVED

    return "piqp", solve, "own"


def solver_proxqp():
    import proxsuite

    def solve(hd, hu, q, lo, hi):
        n = len(q)
        qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)
        qp.settings.eps_abs = 1e-10
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        qp.settings.compute_timings = True
        qp.init(hd, q, None, None, None, None, None, lo, hi)
        qp.solve()
        ok = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return np.array(qp.results.x), qp.results.info.solve_time * 1e-6, ok

    return "proxqp", solve, "own"


def solver_daqp():
    import daqp

    def solve(hd, hu, q, lo, hi):
        n = len(q)
        x, _, flag, info = daqp.solve(
            hd, q, np.zeros((0, n)), hi, lo, np.zeros(n, dtype=np.int32), primal_tol=1e-9
        )
        return np.array(x), info["solve_time"], flag == 1

    return "daqp", solve, "own"


def solver_quadprog():
    import quadprog

    def solve(hd, hu, q, lo, hi):
        n = len(q)
        c = np.hstack([np.identity(n), -np.identity(n)])
        b = np.concatenate([lo, -hi])
        x = quadprog.solve_qp(hd, -q, c, b, 0)[0]
        return np.array(x), None, True

    return "quadprog", solve, "wall"


def solver_highs():
    import qpsolvers

    def solve(hd, hu, q, lo, hi):
        x = qpsolvers.solve_qp(
            sp.csc_matrix(hd),
            q,
            lb=lo,
            ub=hi,
            solver="highs",
            dual_feasibility_tolerance=1e-10,
            primal_feasibility_tolerance=1e-10,
            output_flag=False,
        )
        if x is None:
            return np.full(len(q), np.nan), None, False
        return np.array(x), None, True

    return "highs", solve, "wall"


FACTORIES = [
    ("clarabel", solver_clarabel),
    ("osqp", solver_osqp),
    ("piqp", solver_piqp),
    ("proxqp", solver_proxqp),
    ("daqp", solver_daqp),
    ("quadprog", solver_quadprog),
    ("highs", solver_highs),
]


def version_of(name):
    import importlib.metadata as md

    pkg = {"proxqp": "proxsuite", "highs": "highspy"}.get(name, name)
    try:
        return md.version(pkg)
    except md.PackageNotFoundError:
        return "?"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sequence", help="an ltrmpc-qp-sequence/1 JSON file")
    ap.add_argument("--all", action="store_true", help="also compare the shortcut steps")
    ap.add_argument("--tol", type=float, default=1e-4, help="agreement tolerance on |w - x_ours|_inf")
    ap.add_argument("--solvers", default="", help="comma-separated subset of solvers")
    ap.add_argument("--require-all", action="store_true", help="fail if a solver is missing")
    args = ap.parse_args()

    seq, hess = load(args.sequence)
    steps = [s for s in seq["steps"] if args.all or s["method"] == "solver"]
    if not steps:
        print(f"{args.sequence}: no steps to compare (no solver steps; try --all)")
        return 0
    data = [
        (
            hess[s["H"]],
            np.array(s["q"]),
            np.array(s["lower"]),
            np.array(s["upper"]),
            np.array(s["x_ours"]),
        )
        for s in steps
    ]
    own = [s["solver_time_us"] for s in steps if s.get("solver_time_us") is not None]
    wall = [s["step_time_us"] for s in steps]
    ours_med = percentile(own, 0.5) if own else percentile(wall, 0.5)
    print(
        f"{args.sequence}: {seq['description']}\n"
        f"{len(steps)} of {len(seq['steps'])} steps compared, n = {seq['n_vars']} variables, "
        f"{len(seq['hessians'])} distinct H; ltrmpc solver {seq['solver']['name']}"
    )
    wanted = set(filter(None, args.solvers.split(",")))
    rows = []
    missing = []
    failed = False
    for name, factory in FACTORIES:
        if wanted and name not in wanted:
            continue
        try:
            label, solve, kind = factory()
        except ImportError as e:
            missing.append(f"{name} ({e})")
            continue
        m = seq["n_inputs"]
        times, worst, worst_u, bad = [], 0.0, 0.0, 0
        for (h, q, lo, hi, x_ours) in data:
            t0 = time.perf_counter()
            try:
                w, own_t, ok = solve(h["dense"], h["upper"], q, lo, hi)
            except Exception as e:  # a solver error counts as a failed step
                w, own_t, ok = np.full(len(q), np.nan), None, False
                print(f"  {label}: {type(e).__name__}: {e}", file=sys.stderr)
            t1 = time.perf_counter()
            times.append((own_t if own_t is not None else t1 - t0) * 1e6)
            d = float(np.max(np.abs(w - x_ours))) if np.all(np.isfinite(w)) else math.inf
            worst = max(worst, d)
            du = float(np.max(np.abs(w[:m] - x_ours[:m]))) if np.all(np.isfinite(w)) else math.inf
            worst_u = max(worst_u, du)
            if not ok or not d <= args.tol:
                bad += 1
        agree = bad == 0
        failed |= not agree
        rows.append(
            (
                f"{label} {version_of(name)}",
                kind,
                percentile(times, 0.5),
                percentile(times, 0.99),
                percentile(times, 0.5) / ours_med,
                worst,
                worst_u,
                "yes" if agree else f"NO ({bad} steps)",
            )
        )
    header = (
        "solver", "time", "median µs", "p99 µs", "ratio", "max|Δw|∞", "max|Δu(k)|∞",
        f"w agrees ≤ {args.tol:g}",
    )
    ours_rows = []
    if own:
        ours_rows.append(
            (f"ltrmpc {seq['solver']['name']} (in loop)", "own", percentile(own, 0.5),
             percentile(own, 0.99), 1.0, 0.0, 0.0, "-")
        )
    ours_rows.append(
        ("ltrmpc law step (in loop)", "wall", percentile(wall, 0.5), percentile(wall, 0.99),
         percentile(wall, 0.5) / ours_med, 0.0, 0.0, "-")
    )
    fmt = "{:<28} {:>5} {:>10} {:>10} {:>7} {:>10} {:>12} {:>17}"
    print(fmt.format(*header))
    for r in ours_rows + rows:
        print(
            fmt.format(
                r[0], r[1], f"{r[2]:.1f}", f"{r[3]:.1f}", f"{r[4]:.2f}", f"{r[5]:.1e}",
                f"{r[6]:.1e}", r[7],
            )
        )
    if missing:
        print("not installed (skipped): " + "; ".join(missing))
    if missing and args.require_all:
        failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
