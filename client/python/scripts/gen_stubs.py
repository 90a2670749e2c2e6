"""Regenerate the committed gRPC stubs `src/ltrmpc/v1/ltrmpc_pb2*.py[i]` from `proto/` (repo root).

Usage: python client/python/scripts/gen_stubs.py [OUT_DIR]   (needs grpcio-tools; OUT_DIR
defaults to client/python/src). tests/test_stubs.py regenerates into a temp dir and compares.
"""

import pathlib
import sys

from grpc_tools import protoc

HERE = pathlib.Path(__file__).resolve().parent
PROTO_ROOT = HERE.parents[2] / "proto"
PROTO = "ltrmpc/v1/ltrmpc.proto"


def generate(out: pathlib.Path) -> None:
    """Run protoc (grpcio-tools' bundled one) on the service proto into `out`."""
    (out / "ltrmpc" / "v1").mkdir(parents=True, exist_ok=True)
    args = [
        "protoc",
        f"-I{PROTO_ROOT}",
        f"--python_out={out}",
        f"--pyi_out={out}",
        f"--grpc_python_out={out}",
        PROTO,
    ]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed")


if __name__ == "__main__":
    generate(pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parent / "src")
