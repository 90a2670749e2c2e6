#!/usr/bin/env python3
"""Tests of qp_compare.py's agreement check on a small synthetic sequence (stdlib unittest):

    python3 -m unittest scripts/bench/test_qp_compare.py

The sequence has ill-conditioned box QPs whose exact optimum is computed here by enumerating
active sets, so each verdict (ours right / ours wrong / the other solver inaccurate) is known.
"""

import contextlib
import io
import itertools
import json
import os
import sys
import tempfile
import types
import unittest

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qp_compare as qc  # noqa: E402

N = 6


def exact_box_qp(h, q, lo, hi):
    """The optimum of min ½wᵀHw+qᵀw, lo ≤ w ≤ hi, by trying every active set (N is small)."""
    for fixed in itertools.product((None, "lo", "hi"), repeat=len(q)):
        w = np.array([lo[i] if f == "lo" else hi[i] if f == "hi" else 0.0 for i, f in
                      enumerate(fixed)])
        free = [i for i, f in enumerate(fixed) if f is None]
        if free:
            fx = [i for i in range(len(q)) if i not in free]
            rhs = -q[free] - h[np.ix_(free, fx)] @ w[fx]
            w[free] = np.linalg.solve(h[np.ix_(free, free)], rhs)
        g = h @ w + q
        ok = all(
            (lo[i] - 1e-12 <= w[i] <= hi[i] + 1e-12) if f is None
            else (g[i] >= -1e-12 if f == "lo" else g[i] <= 1e-12)
            for i, f in enumerate(fixed)
        )
        if ok:
            return w
    raise AssertionError("no active set satisfies the KKT conditions")


def make_sequence(path, perturb_ours=0.0):
    rng = np.random.default_rng(7)
    hessians, steps = [], []
    for k in range(4):
        qm, _ = np.linalg.qr(rng.standard_normal((N, N)))
        h = qm @ np.diag(np.logspace(-4, 1, N)) @ qm.T  # cond(H) = 1e5, as the quadrotor's
        h = 0.5 * (h + h.T)
        q = 3.0 * rng.standard_normal(N)
        lo, hi = -np.ones(N), np.ones(N)
        w = exact_box_qp(h, q, lo, hi)
        x = w.copy()
        if perturb_ours:
            free = np.flatnonzero((w > lo + 1e-9) & (w < hi - 1e-9))
            x[free[0] if free.size else 0] += perturb_ours
        upper = [(i, j, h[i, j]) for j in range(N) for i in range(j + 1)]
        colptr = [0]
        for j in range(N):
            colptr.append(colptr[-1] + j + 1)
        hessians.append({"n": N, "colptr": colptr, "rowval": [i for i, _, _ in upper],
                         "nzval": [v for _, _, v in upper]})
        steps.append({"k": k, "H": k, "q": q.tolist(), "lower": lo.tolist(),
                      "upper": hi.tolist(), "x_ours": x.tolist(),
                      "multipliers": [0.0] * N, "method": "solver", "status": "Optimal",
                      "solver_status": "Solved", "iterations": 1, "polished": True,
                      "solver_time_us": 10.0, "step_time_us": 20.0, "h_changed": True,
                      "active": 0})
    seq = {"format": "ltrmpc-qp-sequence/1", "description": "synthetic", "problem": "",
           "variable": "", "n_vars": N, "n_inputs": 1, "horizon": N, "sample_time": 0.1,
           "solver": {"name": "test", "crate": "", "formulation": "Inputs", "settings": {}},
           "hessians": hessians, "steps": steps}
    with open(path, "w") as f:
        json.dump(seq, f)


def regularised_solver():
    """Exact optimum of the QP with H + 1e-3 I: a wrong answer with a visible KKT residual."""
    def solve(h, q, lo, hi):
        return exact_box_qp(h["dense"] + 1e-3 * np.identity(len(q)), q, lo, hi), None, True
    return solve


def exact_solver():
    def solve(h, q, lo, hi):
        return exact_box_qp(h["dense"], q, lo, hi), None, True
    return solve


def failing_solver():
    def solve(h, q, lo, hi):
        raise RuntimeError("boom")
    return solve


ARGS = types.SimpleNamespace(all=False, tol=1e-4, require_all=False)


class AgreementCheck(unittest.TestCase):
    def run_check(self, perturb, solvers):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "seq.json")
            make_sequence(path, perturb)
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                return qc.compare_file(path, ARGS, solvers)

    def test_exact_ours_agrees_with_exact_solver(self):
        failed, v = self.run_check(0.0, [("exact", exact_solver)])
        self.assertFalse(failed)
        self.assertEqual(v["exact"], "yes")

    def test_inaccurate_solver_is_reported_not_failed(self):
        failed, v = self.run_check(0.0, [("reg", regularised_solver)])
        self.assertFalse(failed)
        self.assertTrue(v["reg"].startswith("no ("), v["reg"])
        self.assertIn("its KKT residual", v["reg"])

    def test_wrong_ours_fails_against_a_more_accurate_solver(self):
        failed, v = self.run_check(1e-3, [("exact", exact_solver)])
        self.assertTrue(failed)
        self.assertTrue(v["exact"].startswith("NO: ours worse"), v["exact"])

    def test_wrong_ours_is_not_excused_by_an_inaccurate_solver(self):
        # ours off by 1e-2 in a free entry; the regularised solver is also off, by less
        failed, v = self.run_check(1e-2, [("exact", exact_solver), ("reg", regularised_solver)])
        self.assertTrue(failed)
        self.assertTrue(v["exact"].startswith("NO: ours worse"), v["exact"])

    def test_solver_error_fails(self):
        failed, v = self.run_check(0.0, [("bad", failing_solver)])
        self.assertTrue(failed)
        self.assertTrue(v["bad"].startswith("ERROR"), v["bad"])

    def test_installed_solvers_agree_on_the_synthetic_sequence(self):
        installed = []
        for name, factory in qc.FACTORIES:
            try:
                factory()
            except ImportError:
                continue
            installed.append((name, factory))
        failed, v = self.run_check(0.0, installed)
        self.assertFalse(failed, v)

    def test_error_bound_holds(self):
        rng = np.random.default_rng(3)
        qm, _ = np.linalg.qr(rng.standard_normal((N, N)))
        hd = qm @ np.diag(np.logspace(-3, 1, N)) @ qm.T
        hd = 0.5 * (hd + hd.T)
        h = {"dense": hd, "eig": None}
        q, lo, hi = 2.0 * rng.standard_normal(N), -np.ones(N), np.ones(N)
        w_star = exact_box_qp(hd, q, lo, hi)
        for _ in range(200):
            w = w_star + rng.standard_normal(N) * 10.0 ** rng.uniform(-8, 0)
            k = qc.kkt(h, q, lo, hi, w)
            self.assertLessEqual(np.linalg.norm(w - w_star), k["bound"] * (1 + 1e-9) + 1e-12)
        self.assertLess(qc.kkt(h, q, lo, hi, w_star)["res"], 1e-12)


if __name__ == "__main__":
    unittest.main()
