"""The loop-shape picture of a tuning from what `Controller` exports (docs/method.md §6):
the observer loop L_DFL = C_aug (zI − A_aug)⁻¹ L_aug = Ψ_k J_k (the discretised Ψ J) against
the target ω_B/ω, its S and T, the achieved loop L_AFL = G K of the unconstrained MPC, the
plant G, and the observer poles. The continuous J(s) and the weight W1 are not exported, so the
shaped plant G W1 is not drawn."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


def _freq(a, b, c, d, z):
    """c (zI − a)⁻¹ b + d at one complex z."""
    n = a.shape[0]
    return c @ np.linalg.solve(z * np.eye(n) - a, b) + d


def controller_ss(ctrl):
    """(A_k, B_k, C_k, D_k) of the unconstrained controller u = K_u y (reference 0): observer,
    estimate (filtered x̂ = (I − M C) ξ + M y), first-move gains, u(k−1) as m states."""
    a, b, c, l = ctrl.augmented()
    nx, ny = a.shape[0], c.shape[0]
    m_gain = ctrl.filter_gain if ctrl.estimate == "filtered" else np.zeros((nx, ny))
    sx, pu = ctrl.first_move.state, ctrl.first_move.previous_input
    sxe = sx @ (np.eye(nx) - m_gain @ c)
    ak = np.block([[a - l @ c + b @ sxe, b @ pu], [sxe, pu]])
    bk = np.vstack([l + b @ sx @ m_gain, sx @ m_gain])
    ck = np.hstack([sxe, pu])
    return ak, bk, ck, sx @ m_gain


@dataclass
class LoopResponses:
    """Singular values (rows = ω) of the loops on the grid `omega` (rad/s)."""

    omega: np.ndarray
    dfl: np.ndarray  # L_DFL = Ψ_k J_k
    afl: np.ndarray  # L_AFL = G K
    plant: np.ndarray  # G
    s_dfl: np.ndarray
    t_dfl: np.ndarray
    t_afl: np.ndarray
    ltr_error: float  # max over the grid of σ̄(T_AFL − T_DFL)


def loop_responses(ctrl, omega: Optional[np.ndarray] = None) -> LoopResponses:
    """The loops of `ctrl` on `omega` (default: 400 log points from 1e-3·Nyquist to just below it)."""
    ts = ctrl.sample_time
    nyq = np.pi / ts
    if omega is None:
        omega = np.logspace(np.log10(nyq * 1e-3), np.log10(nyq * 0.999), 400)
    a, b, c, l = ctrl.augmented()
    ny = c.shape[0]
    nu = ctrl.b_nk.shape[1]
    ak, bk, ck, dk = controller_ss(ctrl)
    out = {k: [] for k in ("dfl", "afl", "plant", "s_dfl", "t_dfl", "t_afl")}
    worst = 0.0
    eye = np.eye(ny)
    for w in omega:
        z = np.exp(1j * w * ts)
        ldfl = _freq(a, l, c, np.zeros((ny, ny)), z)
        g = _freq(ctrl.a_nk, ctrl.b_nk, ctrl.c_meas, np.zeros((ny, nu)), z)
        lafl = -g @ _freq(ak, bk, ck, dk, z)
        s = np.linalg.inv(eye + ldfl)
        t = ldfl @ s
        ta = lafl @ np.linalg.inv(eye + lafl)
        sv = lambda x: np.linalg.svd(x, compute_uv=False)  # noqa: E731
        for k, v in (("dfl", ldfl), ("afl", lafl), ("plant", g), ("s_dfl", s), ("t_dfl", t), ("t_afl", ta)):
            out[k].append(sv(v))
        worst = max(worst, sv(ta - t)[0])
    return LoopResponses(omega=np.asarray(omega), ltr_error=worst, **{k: np.array(v) for k, v in out.items()})


def _bandwidth(ctrl) -> Optional[float]:
    spec = ctrl.spec
    if spec is not None and spec.observer.WhichOneof("design") == "loop_shaping":
        return spec.observer.loop_shaping.bandwidth
    return None


def plot_loops(ctrl, path=None, bandwidth: Optional[float] = None, omega=None):
    """Draw the loops (see the module doc) with matplotlib; save to `path` if given; return the
    figure. `bandwidth` = ω_B of the target ω_B/ω (default: the loop-shaping spec's, if known)."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    r = loop_responses(ctrl, omega)
    wb = bandwidth if bandwidth is not None else _bandwidth(ctrl)
    db = lambda x: 20 * np.log10(np.maximum(x, 1e-300))  # noqa: E731
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    a0 = ax[0, 0]
    a0.semilogx(r.omega, db(r.dfl), color="C0")
    # G and G K have rank <= m: their other singular values are rounding noise, not drawn
    m = ctrl.b_nk.shape[1]
    a0.semilogx(r.omega, db(r.afl[:, :m]), color="C1", linestyle="--")
    a0.semilogx(r.omega, db(r.plant[:, :m]), color="0.6", linestyle=":")
    if wb:
        a0.semilogx(r.omega, db(wb / r.omega), color="k", linewidth=1)
    a0.plot([], [], color="C0", label="σ(Ψ_k J_k) observer loop")
    a0.plot([], [], color="C1", linestyle="--", label="σ(G K) achieved (unconstrained MPC)")
    a0.plot([], [], color="0.6", linestyle=":", label="σ(G) plant")
    if wb:
        a0.plot([], [], color="k", label=f"target ω_B/ω, ω_B = {wb:g} rad/s")
    a0.set(xlabel="ω [rad/s]", ylabel="dB", title="loops at the measured outputs")
    a0.set_ylim(bottom=max(db(r.dfl.min()) - 20, db(r.dfl.max()) - 200))
    a0.legend(fontsize=7)
    a1 = ax[0, 1]
    a1.semilogx(r.omega, db(r.s_dfl[:, 0]), color="C2", label="σ̄(S) designed")
    a1.semilogx(r.omega, db(r.t_dfl[:, 0]), color="C3", label="σ̄(T) designed")
    a1.semilogx(r.omega, db(r.t_afl[:, 0]), color="C3", linestyle="--", label="σ̄(T) achieved")
    a1.set(xlabel="ω [rad/s]", ylabel="dB", title=f"S and T (e_LTR = {r.ltr_error:.3g} on this grid)")
    a1.legend(fontsize=7)
    a2 = ax[1, 0]
    a, b, c, l = ctrl.augmented()
    poles = np.linalg.eigvals(a - l @ c)
    t = np.linspace(0, 2 * np.pi, 400)
    a2.plot(np.cos(t), np.sin(t), color="0.7", linewidth=1)
    a2.plot(poles.real, poles.imag, "x", color="C0", label="observer poles eig(A − L C)")
    cl = ctrl.diagnostics.closed_loop_poles
    if cl.size:
        a2.plot(cl.real, cl.imag, "+", color="C1", label="nominal closed-loop poles")
    a2.set(aspect="equal", xlabel="Re z", ylabel="Im z", title="poles (z-plane)")
    a2.legend(fontsize=7)
    a3 = ax[1, 1]
    a3.axis("off")
    d = ctrl.diagnostics
    lines = [
        f"γ = {d.gamma:.4g}   γ_min = {d.gamma_min:.4g}",
        f"e_LTR (server) = {d.ltr_error:.4g}",
        f"DFL discretisation error = {d.dfl_discretization_error:.3g}",
        f"Ts = {ctrl.sample_time:g} s, N = {ctrl.horizon}, estimate {ctrl.estimate}",
    ] + [f"warning: {w[:90]}" for w in d.warnings[:6]]
    a3.text(0.0, 1.0, "\n".join(lines), va="top", fontsize=8, family="monospace")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
