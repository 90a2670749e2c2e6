"""The examples' main functions against the test server."""

import grpc
import numpy as np
import pytest

import ltrmpc


def test_quadrotor_example(server, tmp_path):
    import quadrotor

    r = quadrotor.main(["--server", server.url, "--out", str(tmp_path), "--study-seconds", "20"])
    assert abs(r["controller"].diagnostics.gamma_min - 1.8617) < 1e-3
    # the closed loop reaches the set-point (1, 0.5) within 2 cm in 12 s despite the mismatch
    assert np.all(r["final_error"] < 0.02), r["final_error"]
    assert [x.solver for x in r["report"].tracking_runs] == ["unconstrained_clipped", "clarabel_qp"]
    if r["plot"] is not None:
        assert r["plot"].read_bytes()[:4] == b"\x89PNG"
        assert (tmp_path / "quadrotor_loops.png").exists()


def test_siso_tf_example(server, tmp_path):
    """XFAIL until the server realises Plant.transfer_matrix (the parallel branch of issue 17)."""
    import siso_tf

    try:
        r = siso_tf.main(["--server", server.url, "--out", str(tmp_path)])
    except ltrmpc.LtrMpcError as e:
        if e.code == grpc.StatusCode.INVALID_ARGUMENT and (e.field or "").startswith("plant"):
            pytest.xfail(f"server does not realise Plant.transfer_matrix yet: {e.message}")
        raise
    y = r["y"]
    assert abs(y[int(5 / 0.05) - 1] - 1.0) < 0.02, "settles at the set-point before the load"
    assert abs(y[-1] - 1.0) < 0.02, "integral action rejects the load"


def test_siso_companion_realises_the_tf():
    import siso_tf

    a, b, c = siso_tf.companion(siso_tf.NUM, siso_tf.DEN)
    for s in (0.3j, 1.0 + 2j, 5.0):
        g = (c @ np.linalg.solve(s * np.eye(2) - a, b))[0, 0]
        assert abs(g - np.polyval(siso_tf.NUM, s) / np.polyval(siso_tf.DEN, s)) < 1e-12


def test_numpy_zoh_matches_scipy():
    scipy_linalg = pytest.importorskip("scipy.linalg")
    import quadrotor
    from _sim import zoh

    ad, bd = zoh(quadrotor.A, quadrotor.B, 0.06)
    n, m = quadrotor.B.shape
    e = scipy_linalg.expm(np.block([[quadrotor.A, quadrotor.B], [np.zeros((m, n + m))]]) * 0.06)
    np.testing.assert_allclose(ad, e[:n, :n], rtol=0, atol=1e-13)
    np.testing.assert_allclose(bd, e[:n, n:], rtol=0, atol=1e-13)
