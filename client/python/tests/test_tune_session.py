"""Tune, sessions (unary Step and the Control stream) against a real server."""

import numpy as np
import pytest

import ltrmpc
from conftest import C_CONTROL, C_MEAS, A, B, quadrotor_plant, quadrotor_spec

control = pytest.importorskip("control")


def test_tune_returns_the_controller_as_numpy(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec())
    assert ctrl.id
    assert ctrl.a_nk.shape == (6, 6) and ctrl.b_nk.shape == (6, 2)
    assert ctrl.c_meas.shape == (4, 6) and ctrl.c_control.shape == (2, 6)
    # input_disturbance: two disturbance states, x = [x_n; x_d] has 8 entries
    nx = ctrl.a_nk.shape[0] + ctrl.a_dk.shape[0]
    assert ctrl.first_move.state.shape == (2, nx)
    assert ctrl.first_move.reference.shape == (2, 50 * 2)
    assert ctrl.estimate == "filtered" and ctrl.tracking
    d = ctrl.diagnostics
    # docs/quadrotor.md: gamma_min 1.8617 with input_disturbance
    assert abs(d.gamma_min - 1.8617) < 1e-3, d.gamma_min
    assert d.gamma > d.gamma_min
    assert d.observer_poles.dtype == complex and np.all(np.abs(d.observer_poles) < 1)
    # GetController answers the same controller
    again = client.controller(ctrl.id)
    np.testing.assert_array_equal(again.first_move.state, ctrl.first_move.state)


def test_control_statespace_and_numpy_tune_to_the_same_controller(client):
    a = client.tune(quadrotor_plant(), quadrotor_spec())
    sys = control.ss(A, B, C_MEAS, np.zeros((4, 2)))
    b = client.tune(
        ltrmpc.Plant(sys, controlled_output=C_CONTROL, input_gain=quadrotor_plant().input_gain),
        quadrotor_spec(),
    )
    assert a.id == b.id
    np.testing.assert_array_equal(a.l_nk, b.l_nk)


def _run(session_or_stream, steps=30):
    out = []
    for k in range(steps):
        t = 0.06 * (k + 1)
        y = [0.1 * np.sin(t), 0.1 * np.cos(t), 0.05 * t, 0.0]
        out.append(session_or_stream.step(y, reference=[1.0, -0.5]))
    return out


def test_session_steps_and_the_control_stream_answer_alike(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec())
    with client.session(ctrl, solver="clarabel_qp") as s:
        unary = _run(s)
        assert s.sequence == 30
    with client.session(ctrl, solver="clarabel_qp") as s:
        with s.control() as stream:
            streamed = _run(stream)
    assert s.closed
    assert max(np.abs(r.u).max() for r in unary) > 0.05
    for a, b in zip(unary, streamed):
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.state_estimate, b.state_estimate)
    assert all(np.all(np.abs(r.u) <= 1 + 1e-9) for r in unary), "Clarabel keeps the ±1 bounds"
    assert unary[0].info.status == "optimal"


def test_applied_input_and_resume(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec())
    with client.session(ctrl) as s:
        first = _run(s, 10)
        # give back the answered input: bit for bit the same as not giving it
        with client.session(ctrl) as t:
            again = [t.step([0.1 * np.sin(0.06 * (k + 1)), 0.1 * np.cos(0.06 * (k + 1)), 0.003 * (k + 1), 0.0],
                            reference=[1.0, -0.5],
                            applied_input=None if k == 0 else first[k - 1].u)
                     for k in range(10)]
        for a, b in zip(first, again):
            np.testing.assert_array_equal(a.u, b.u)
        # resume from the last state estimate and input: the next answers agree
        y = [0.0, 0.0, 0.1, 0.0]
        nxt = s.step(y, reference=[1.0, -0.5])
    with client.session(ctrl, initial_state=first[-1].state_estimate, previous_input=first[-1].u) as r:
        resumed = r.step(y, reference=[1.0, -0.5])
    np.testing.assert_allclose(resumed.u, nxt.u, rtol=0, atol=1e-12)


def test_a_unix_socket_url(tmp_path):
    from conftest import Server

    srv = Server(tmp_path, unix=True)
    try:
        with ltrmpc.Client(srv.url) as c:
            ctrl = c.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
            with c.session(ctrl) as s:
                assert s.step([0, 0, 0, 0], reference=[1, 0]).u.shape == (2,)
    finally:
        srv.stop()
