"""The committed stubs are what grpcio-tools generates from proto/ today (regenerate with
`python client/python/scripts/gen_stubs.py`)."""

import importlib.util
import pathlib

import pytest

HERE = pathlib.Path(__file__).resolve().parent
SRC = HERE.parent / "src" / "ltrmpc" / "v1"


def test_committed_stubs_match_the_proto(tmp_path):
    pytest.importorskip("grpc_tools")
    spec = importlib.util.spec_from_file_location("gen_stubs", HERE.parent / "scripts" / "gen_stubs.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    gen.generate(tmp_path)
    for name in ("ltrmpc_pb2.py", "ltrmpc_pb2.pyi", "ltrmpc_pb2_grpc.py"):
        fresh = (tmp_path / "ltrmpc" / "v1" / name).read_text()
        committed = (SRC / name).read_text()
        assert fresh == committed, f"{name} is stale: run python client/python/scripts/gen_stubs.py"
