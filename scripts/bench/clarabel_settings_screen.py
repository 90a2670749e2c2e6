#!/usr/bin/env python3
"""Mean and largest Clarabel iteration count over the solver steps of an exported QP sequence
(docs/qp-sequence.md) under a few settings variants, and the largest first-move difference of the
unpolished answer to ltrmpc's. Iteration counts do not depend on the machine, so this screens
settings without timing noise. Box form as ltrmpc hands it to Clarabel (A = [I; -I]), presolve
and iterative refinement off.

    python3 scripts/bench/clarabel_settings_screen.py target/qp/aggressive.json
"""
import statistics
import sys
from pathlib import Path

import clarabel
import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import qp_compare  # noqa: E402  (the same loader)

VARIANTS = [
    {},
    {"max_step_fraction": 0.995},
    {"max_step_fraction": 0.999},
    {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7},
    {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_step_fraction": 0.999},
    {"equilibrate_enable": False},
    {"static_regularization_constant": 1e-7},
]


def screen(seq, hess, variant):
    m = seq["n_inputs"]
    iterations, first_move = [], []
    for step in seq["steps"]:
        if step["method"] != "solver":
            continue
        h = hess[step["H"]]
        q = np.array(step["q"])
        lo, hi = np.array(step["lower"]), np.array(step["upper"])
        n = len(q)
        a = sp.vstack([sp.identity(n, format="csc"), -sp.identity(n, format="csc")]).tocsc()
        b = np.concatenate([hi, -lo])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        settings.iterative_refinement_enable = False
        for key, value in variant.items():
            setattr(settings, key, value)
        cones = [clarabel.NonnegativeConeT(2 * n)]
        sol = clarabel.DefaultSolver(h["upper"], q, a, b, cones, settings).solve()
        iterations.append(sol.iterations)
        first_move.append(float(np.abs(np.array(sol.x)[:m] - np.array(step["x_ours"])[:m]).max()))
    return statistics.mean(iterations), max(iterations), max(first_move), len(iterations)


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    seq, hess = qp_compare.load(sys.argv[1])
    print(f"{'settings':72} mean it  max it  max |du(k)| vs ours  steps")
    for variant in VARIANTS:
        mean, worst, du, count = screen(seq, hess, variant)
        label = ", ".join(f"{k}={v}" for k, v in variant.items()) or "defaults"
        print(f"{label:72} {mean:7.2f} {worst:7d} {du:19.1e} {count:6d}")


if __name__ == "__main__":
    main()
