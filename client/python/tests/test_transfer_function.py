"""A `control.TransferFunction` plant goes as `Plant.transfer_matrix`; the server realises it
(another branch of issue 17). Until that is merged the server refuses the form, and this test is
marked XFAIL with the server's message; afterwards it checks that the TF and its state-space
realisation give the same step responses within 1e-9."""

import grpc
import numpy as np
import pytest

import ltrmpc

control = pytest.importorskip("control")


def test_transfer_function_and_its_realisation_behave_alike(client):
    g = control.tf([2.0], [1.0, 3.0, 2.0])  # 2 / ((s + 1)(s + 2))
    spec = ltrmpc.Spec(0.05, 20, 1e-3, ltrmpc.LoopShaping(1.0, "input_disturbance"))
    try:
        from_tf = client.tune(g, spec)
    except ltrmpc.LtrMpcError as e:
        if e.code == grpc.StatusCode.INVALID_ARGUMENT and (e.field or "").startswith("plant"):
            pytest.xfail(f"server does not realise Plant.transfer_matrix yet: {e.message}")
        raise
    ss = control.ss(g)
    from_ss = client.tune((ss.A, ss.B, ss.C), spec)
    outs = []
    for ctrl in (from_tf, from_ss):
        with client.session(ctrl) as s:
            y, x, u = [], 0.0, None
            # closed loop against the true G(s) discretised exactly (ZOH)
            gd = control.c2d(ss, 0.05)
            x = np.zeros(gd.A.shape[0])
            for _ in range(200):
                yk = (gd.C @ x).ravel()
                u = s.step(yk, reference=[1.0]).u
                x = gd.A @ x + (gd.B @ u).ravel()
                y.append(yk[0])
        outs.append(np.array(y))
    assert abs(outs[0][-1] - 1.0) < 1e-2, "tracks the step"
    np.testing.assert_allclose(outs[0], outs[1], rtol=0, atol=1e-9)
