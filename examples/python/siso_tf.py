"""A textbook SISO servo from its transfer function: the DC-motor position loop
G(s) = 1 / (s (0.5 s + 1)) (e.g. Franklin, Powell & Emami-Naeini), tuned by loop shaping with
integral action at the input (the `input_disturbance` preset), then a unit step with a load
disturbance, simulated here.

    python examples/python/siso_tf.py [--server http://127.0.0.1:50051] [--out DIR]

The plant goes to the service as `Plant.transfer_matrix` (python-control's `tf` when installed,
else `ltrmpc.TransferMatrix`); the service realises it. The local simulation uses a companion-form
realisation of the same G(s)."""

import argparse
import os
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import ltrmpc  # noqa: E402
from _sim import zoh  # noqa: E402

NUM, DEN = [1.0], [0.5, 1.0, 0.0]  # 1 / (0.5 s^2 + s)
TS = 0.05


def plant():
    """G(s) as python-control's TransferFunction where installed, else ltrmpc.TransferMatrix."""
    try:
        import control

        return control.tf(NUM, DEN)
    except ImportError:
        return ltrmpc.TransferMatrix(NUM, DEN)


def companion(num, den):
    """(A, B, C) of num/den in controllable companion form (strictly proper)."""
    den = np.asarray(den, float)
    num = np.asarray(num, float) / den[0]
    den = den / den[0]
    n = len(den) - 1
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = np.zeros((1, n))
    c[0, n - len(num):] = num
    return a, b, c


def main(argv=None):
    """Tune, simulate a unit step (load disturbance 0.2 at 5 s); returns the numbers."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--server", default=os.environ.get("LTRMPC_SERVER_URL", "http://127.0.0.1:50051"))
    ap.add_argument("--token", default=os.environ.get("LTRMPC_TOKEN"))
    ap.add_argument("--out", default="ltrmpc-out/python", type=pathlib.Path)
    args = ap.parse_args(argv)
    spec = ltrmpc.Spec(TS, 30, 1e-3, ltrmpc.LoopShaping(2.0, "input_disturbance"), bounds=([-5.0], [5.0]))
    a, b, c = companion(NUM, DEN)
    ad, bd = zoh(a, b, TS)
    with ltrmpc.Client(args.server, token=args.token) as client:
        ctrl = client.tune(plant(), spec)
        print(f"tuned {ctrl.id}: gamma_min {ctrl.diagnostics.gamma_min:.4f}, states {ctrl.a_nk.shape[0]}")
        x, t, ys, us = np.zeros(2), [], [], []
        with client.session(ctrl, solver="clarabel_qp") as s:
            for k in range(int(10 / TS)):
                y = c @ x
                u = s.step(y, reference=[1.0]).u
                load = 0.2 if k * TS >= 5 else 0.0
                x = ad @ x + bd @ (u + load)
                t.append(k * TS)
                ys.append(y[0])
                us.append(u[0])
    ys, us = np.array(ys), np.array(us)
    print(f"step: y(5 s) = {ys[int(5 / TS) - 1]:.4f}, y(10 s) = {ys[-1]:.4f} (load 0.2 from 5 s)")
    path = None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        args.out.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        ax[0].plot(t, ys)
        ax[0].axhline(1.0, color="0.6", linestyle=":")
        ax[0].set(ylabel="y", title="G(s) = 1/(s(0.5s+1)): unit step, load 0.2 at 5 s")
        ax[1].step(t, us)
        ax[1].set(ylabel="u", xlabel="t [s]")
        path = args.out / "siso_tf.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        print(f"plot: {path}")
    except ImportError:
        print("matplotlib not installed: no plot")
    return {"t": np.array(t), "y": ys, "u": us, "plot": path}


if __name__ == "__main__":
    try:
        main()
    except ltrmpc.LtrMpcError as e:
        sys.exit(f"error: {e}")
