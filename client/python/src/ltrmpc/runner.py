"""The controller of a `TuneResponse` run in numpy alone: the observer (eq. 8) and the
unconstrained first move (`Controller.first_move`, or `Controller.scheduled_first_move` for a
scheduled B(u(k−1))). docs/controller.md quotes this class."""

import numpy as np


def mat(m):  # a proto Matrix as a numpy array
    return np.asarray(m.data, float).reshape(m.rows, m.cols)


class NumpyController:
    """Runs the controller of a TuneResponse: observer update + unconstrained first move."""

    def __init__(self, resp):
        c = resp.controller
        n, d, l, m = c.a_nk.rows, c.a_dk.rows, c.c_meas.rows, c.b_nk.cols
        self.A = np.block([[mat(c.a_nk), mat(c.x_k).reshape(n, d)], [np.zeros((d, n)), mat(c.a_dk)]])
        self.B = np.vstack([mat(c.b_nk), np.zeros((d, m))])
        self.C = np.hstack([mat(c.c_meas), mat(c.c_dk).reshape(l, d)])
        self.L = np.vstack([mat(c.l_nk), mat(c.l_dk).reshape(d, l)])
        filtered = c.estimate == 1  # ESTIMATE_FORM_FILTERED
        self.M = mat(c.filter_gain) if filtered else np.zeros((n + d, l))
        g = c.first_move
        self.Gx, self.Gu, self.Gr = mat(g.state), mat(g.previous_input), mat(g.reference)
        s = c.scheduled_first_move  # the scheduled B(u(k−1)), when exported
        self.tables = [(np.array(t.abs_input), np.array(t.relative_gain)) for t in s.input_gain]
        self.blocks = [(b.ridge, np.array(b.eigenvalues), np.array(b.first_row), mat(b.projection))
                       for b in s.inputs]
        assert self.blocks or not self.tables, "gain tables without an exported scheduled law"
        self.xi, self.u = np.zeros(n + d), np.zeros(m)  # x̂(k|k−1), u(k−1)

    def step(self, y, preview=()):
        """u(k) from y(k) and the preview [r(k+1); …; r(k+N)] (N·p values; none: regulator)."""
        e = np.asarray(y, float) - self.C @ self.xi  # innovation
        xhat = self.xi + self.M @ e  # x̂(k|k) (filtered), or x̂(k|k−1) (predicted)
        k = np.array([np.interp(abs(v), *t) for v, t in zip(self.u, self.tables)])
        d = k if self.tables else np.ones_like(self.u)  # k_i(|u_i(k−1)|)/k_i(0)
        if self.blocks and (d != 1).any():  # scheduled: one N-long block per input
            w = np.concatenate([xhat, d * self.u, np.ravel(preview)])
            u = self.u - d * [v0 @ (W @ w / (di * di * lam + ridge))
                              for di, (ridge, lam, v0, W) in zip(d, self.blocks)]
        else:
            u = self.Gx @ xhat + self.Gu @ self.u + self.Gr @ np.ravel(preview)
        self.xi = self.A @ self.xi + self.B @ (d * u) + self.L @ e  # eq. 8 with B(u(k−1))
        self.u = u
        return u
