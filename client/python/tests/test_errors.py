"""Every error class raises `ltrmpc.LtrMpcError` with the gRPC code and the field path."""

import grpc
import numpy as np
import pytest

import ltrmpc
from conftest import A, B, C_MEAS, Server, quadrotor_plant, quadrotor_spec


def test_invalid_argument_names_the_field(client):
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.tune((A[:5, :], B, C_MEAS), quadrotor_spec())
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert e.value.field is not None and e.value.field.startswith("plant.model.a"), e.value.message
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.tune(quadrotor_plant(), ltrmpc.Spec(-1.0, 10, 1e-3, ltrmpc.LoopShaping(0.9)))
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert e.value.field == "spec.sample_time", e.value.message


def test_client_side_refusals_take_the_same_form(client):
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.tune(quadrotor_plant(), quadrotor_spec(formulation="sideways"))
    assert (e.value.code, e.value.field) == (grpc.StatusCode.INVALID_ARGUMENT, "spec.formulation")
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        ltrmpc.Client("ftp://nowhere")
    assert e.value.field == "url"


def test_step_errors(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
    with client.session(ctrl) as s:
        with pytest.raises(ltrmpc.LtrMpcError) as e:
            s.step([0.0, 0.0, 0.0], reference=[0, 0])
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert e.value.field == "y_measured", e.value.message
        s.step([0.0] * 4, reference=[0, 0])
        s.sequence = 5  # not the next one
        with pytest.raises(ltrmpc.LtrMpcError) as e:
            s.step([0.0] * 4, reference=[0, 0])
        assert e.value.code == grpc.StatusCode.FAILED_PRECONDITION, e.value.message
        s.sequence = 1
        assert s.step([0.0] * 4, reference=[0, 0]).sequence == 2, "a refused step changes nothing"
        with s.control() as stream:
            with pytest.raises(ltrmpc.LtrMpcError) as e:
                stream.step([np.nan] * 4, reference=[0, 0])
            assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert not s.closed, "a refused streamed step leaves the session open"
        assert s.step([0.0] * 4, reference=[0, 0]).sequence == 3
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        s.step([0.0] * 4, reference=[0, 0])  # the session is closed
    assert e.value.code == grpc.StatusCode.NOT_FOUND


def test_not_found_and_unimplemented(client):
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.controller("no-such-controller")
    assert e.value.code == grpc.StatusCode.NOT_FOUND
    assert e.value.message.startswith("controller_id"), e.value.message
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.session("no-such-controller")
    assert e.value.code == grpc.StatusCode.NOT_FOUND
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
    # the debug server is built without the osqp feature
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.session(ctrl, solver="osqp_qp").step([0.0] * 4, reference=[0, 0])
    assert e.value.code == grpc.StatusCode.UNIMPLEMENTED, e.value.message


def test_failed_precondition_of_a_study(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=10, formulation="regulator"))
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.study(ctrl, tracking={"duration": 1.0}).result()
    assert e.value.code == grpc.StatusCode.FAILED_PRECONDITION, e.value.message


def test_invalid_study_field(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.study(ctrl, ltr={"rho": [-1.0]}).result()
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert e.value.field is not None and e.value.field.startswith("ltr.rho"), e.value.message


def test_deadline_exceeded(client):
    # a study of 50000 samples cannot finish within 50 ms (an RPC that answers at once, like an
    # empty Tune, can beat a microsecond deadline: grpc rounds the deadline it sends)
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
    with pytest.raises(ltrmpc.LtrMpcError) as e:
        client.study(ctrl, tracking={"duration": 3000.0}, timeout=0.05).result()
    assert e.value.code == grpc.StatusCode.DEADLINE_EXCEEDED, e.value.message


def test_unauthenticated_and_resource_exhausted(tmp_path):
    srv = Server(tmp_path, "--max-sessions", "1", env={"LTRMPC_TOKEN": "s3cret"})
    try:
        with ltrmpc.Client(srv.url) as anon:
            with pytest.raises(ltrmpc.LtrMpcError) as e:
                anon.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
            assert e.value.code == grpc.StatusCode.UNAUTHENTICATED
        with ltrmpc.Client(srv.url, token="s3cret") as c:
            ctrl = c.tune(quadrotor_plant(), quadrotor_spec(horizon=10))
            with c.session(ctrl):
                with pytest.raises(ltrmpc.LtrMpcError) as e:
                    c.session(ctrl)
                assert e.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED, e.value.message
    finally:
        srv.stop()
