"""The quadrotor of docs/quadrotor.md from Python: tune, a closed loop against a simple
simulation (saturation, the input-gain table, a gain mismatch), a tracking study on the server,
and a plot.

    python examples/python/quadrotor.py [--server http://127.0.0.1:50051] [--out DIR]

Needs a server (README: `ltrmpc-server`); the plot needs matplotlib (skipped without it)."""

import argparse
import os
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import ltrmpc  # noqa: E402
from _sim import zoh  # noqa: E402

# examples/quadrotor.toml: per axis v/u = K / ((s/ω)² + 2ξ(s/ω) + 1), p = v/s
A = np.array(
    [
        [0, 1, 0, 0, 0, 0],
        [0, 0, 1, 0, 0, 0],
        [0, -2.56, -2.24, 0, 0, 0],
        [0, 0, 0, 0, 1, 0],
        [0, 0, 0, 0, 0, 1],
        [0, 0, 0, 0, -1.69, -1.95],
    ],
    float,
)
B = np.array([[0, 0], [0, 0], [0, 6.4], [0, 0], [0, 0], [3.718, 0]], float)
C_MEAS = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0]], float)
C_CONTROL = np.array([[1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0]], float)
TABLE = (np.array([0.0, 0.25, 0.5, 0.75, 1.0]), np.array([1.0, 0.9125, 0.825, 0.7375, 0.65]))
TS, HORIZON, RHO, OMEGA_B = 0.06, 50, 1e-3, 0.9


def simulate(client, ctrl, seconds=12.0, target=(1.0, 0.5), gain_factor=(0.85, 1.1), seed=1):
    """Closed loop with the Clarabel law against the nominal dynamics with ±1 saturation, the
    gain table, a gain mismatch and measurement noise; returns (t, z, u, r)."""
    ad, bd = zoh(A, B, TS)
    rng = np.random.default_rng(seed)
    noise = np.array([0.02, 0.05, 0.02, 0.05])
    x, applied = np.zeros(6), None
    ts, zs, us = [], [], []
    with client.session(ctrl, solver="clarabel_qp") as s:
        for k in range(int(seconds / TS)):
            y = C_MEAS @ x + noise * rng.standard_normal(4)
            u = s.step(y, reference=list(target), applied_input=applied).u
            ua = np.clip(u, -1, 1)
            w = np.asarray(gain_factor) * np.interp(np.abs(ua), *TABLE) * ua
            x = ad @ x + bd @ w
            applied = ua
            ts.append(k * TS)
            zs.append(C_CONTROL @ x)
            us.append(ua)
    return np.array(ts), np.array(zs), np.array(us), np.asarray(target)


def study(client, ctrl, duration=30.0):
    """The tracking study of docs/quadrotor.md (its true plant, the 2 m square) on the server."""
    st = client.study(
        ctrl,
        tracking={"solvers": ["SOLVER_UNCONSTRAINED_CLIPPED", "SOLVER_CLARABEL_QP"], "duration": duration},
    )
    last = -1.0
    for p in st:
        if p.fraction - last >= 0.25:
            print(f"  study {100 * p.fraction:3.0f} %  {p.stage}")
            last = p.fraction
    return st.report


def plot(out: pathlib.Path, sim, report):
    """Closed loop and study traces in one PNG; None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot (pip install 'ltrmpc[plot]')")
        return None
    t, z, u, r = sim
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    ax[0].plot(t, z[:, 0], label="x")
    ax[0].plot(t, z[:, 1], label="y")
    for v in r:
        ax[0].axhline(v, color="0.6", linewidth=0.8, linestyle=":")
    ax[0].set(title="closed loop (Clarabel, local simulation)", xlabel="t [s]", ylabel="m")
    ax[0].legend()
    ax[1].step(t, u[:, 0], label="u_θ")
    ax[1].step(t, u[:, 1], label="u_ψ")
    ax[1].set(title="applied inputs", xlabel="t [s]")
    ax[1].legend()
    for run in report.data["runs"]:
        z = run["z"]
        ax[2].plot(z[0], z[1], label=str(run.get("solver", "")))
    ref = report.data.get("reference")
    if isinstance(ref, np.ndarray) and ref.ndim == 2:
        ax[2].plot(ref[0], ref[1], color="k", linewidth=0.8, linestyle="--", label="reference")
    ax[2].set(title="tracking study (server)", xlabel="x [m]", ylabel="y [m]", aspect="equal")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    path = out / "quadrotor.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None):
    """Run the example; returns its numbers (the tests call this)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--server", default=os.environ.get("LTRMPC_SERVER_URL", "http://127.0.0.1:50051"))
    ap.add_argument("--token", default=os.environ.get("LTRMPC_TOKEN"))
    ap.add_argument("--out", default="ltrmpc-out/python", type=pathlib.Path)
    ap.add_argument("--study-seconds", default=30.0, type=float)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    plant = ltrmpc.Plant((A, B, C_MEAS), controlled_output=C_CONTROL, input_gain=[TABLE, TABLE])
    spec = ltrmpc.Spec(TS, HORIZON, RHO, ltrmpc.LoopShaping(OMEGA_B, "input_disturbance"))
    with ltrmpc.Client(args.server, token=args.token) as client:
        ctrl = client.tune(plant, spec)
        d = ctrl.diagnostics
        print(f"tuned {ctrl.id}: gamma_min {d.gamma_min:.4f}, gamma {d.gamma:.4f}, e_LTR {d.ltr_error:.3f}")
        sim = simulate(client, ctrl)
        err = np.abs(sim[1][-1] - sim[3])
        print(f"closed loop: final |z - r| = {err.max():.3g} m after {sim[0][-1] + TS:.1f} s")
        report = study(client, ctrl, args.study_seconds)
        for run in report.tracking_runs:
            print(f"  {run.solver:22s} RMSE x {run.rmse[0]:.4f} m, y {run.rmse[1]:.4f} m")
        path = plot(args.out, sim, report)
        if path is not None:
            print(f"plot: {path}")
            try:
                ctrl.plot_loops(args.out / "quadrotor_loops.png")
                print(f"loops: {args.out / 'quadrotor_loops.png'}")
            except ImportError:
                pass
    return {"controller": ctrl, "final_error": err, "report": report, "plot": path}


if __name__ == "__main__":
    try:
        main()
    except ltrmpc.LtrMpcError as e:
        sys.exit(f"error: {e}")
