"""A real `ltrmpc-server` per test session, in a temp dir on a free loopback port.

The binary: $LTRMPC_SERVER, else $CARGO_TARGET_DIR/debug/ltrmpc-server, else
<repo>/target/debug/ltrmpc-server (built by `cargo build -p ltrmpc-server`)."""

import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

import ltrmpc

REPO = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "examples" / "python"))


def server_binary() -> pathlib.Path:
    if os.environ.get("LTRMPC_SERVER"):
        return pathlib.Path(os.environ["LTRMPC_SERVER"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "debug" / "ltrmpc-server"


class Server:
    """A running server process; `url` is http://127.0.0.1:PORT (or unix:PATH)."""

    def __init__(self, tmp: pathlib.Path, *args, env=None, unix=False):
        binary = server_binary()
        if not binary.exists():
            pytest.exit(f"no server binary at {binary}: run `cargo build -p ltrmpc-server`", 2)
        addr = f"unix:{tmp / 'ltrmpc.sock'}" if unix else "127.0.0.1:0"
        self.proc = subprocess.Popen(
            [str(binary), "--addr", addr, "--data-dir", str(tmp / "data"), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env={**os.environ, "RUST_LOG": "warn", **(env or {})},
        )
        line = self.proc.stdout.readline()
        m = re.match(r"listening on (\S+)", line)
        if m is None:
            self.proc.kill()
            raise RuntimeError(f"server did not start: {line!r}")
        where = m.group(1)
        self.url = where if where.startswith("unix:") else f"http://{where}"

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("srv"))
    yield s
    s.stop()


@pytest.fixture(scope="session")
def client(server):
    with ltrmpc.Client(server.url) as c:
        yield c


# The quadrotor numbers (examples/quadrotor.toml, docs/quadrotor.md).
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
TABLE = ([0.0, 0.25, 0.5, 0.75, 1.0], [1.0, 0.9125, 0.825, 0.7375, 0.65])


def quadrotor_plant(scheduled: bool = True) -> ltrmpc.Plant:
    return ltrmpc.Plant(
        (A, B, C_MEAS),
        controlled_output=C_CONTROL,
        input_gain=[TABLE, TABLE] if scheduled else [],
    )


def quadrotor_spec(preset="input_disturbance", horizon=50, **kw) -> ltrmpc.Spec:
    return ltrmpc.Spec(0.06, horizon, 1e-3, ltrmpc.LoopShaping(0.9, preset), **kw)
