"""Studies (progress, then the report as dataclasses / numpy), and the loop-shape picture."""

import numpy as np
import pytest

from conftest import quadrotor_plant, quadrotor_spec


def test_tracking_study_yields_progress_then_the_report(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=20))
    study = client.study(
        ctrl,
        tracking={"solvers": ["SOLVER_UNCONSTRAINED_CLIPPED", "SOLVER_DAQP_QP"], "duration": 6.0},
    )
    progress = list(study)
    assert progress, "at least one progress update"
    fractions = [p.fraction for p in progress]
    assert fractions == sorted(fractions) and 0 <= fractions[0] and fractions[-1] <= 1
    rep = study.report
    assert rep.kind == "tracking"
    assert [r.solver for r in rep.tracking_runs] == ["unconstrained_clipped", "daqp_qp"]
    run = rep.tracking_runs[1]
    assert isinstance(run.rmse, np.ndarray) and run.rmse.shape == (2,)
    assert np.all(np.isfinite(run.rmse)) and np.all(run.rmse > 0)
    # the report JSON's time series as arrays: channel x sample, 6 s at 60 ms
    z = rep.data["runs"][1]["z"]
    assert isinstance(z, np.ndarray) and z.shape[0] == 2 and z.shape[1] >= 100


def test_ltr_study_report(client):
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec(horizon=20))
    rep = client.study(ctrl, ltr={"rho": [1e-1, 1e-3]}).result()
    assert rep.kind == "ltr"
    assert [p.rho for p in rep.ltr_points] == [1e-1, 1e-3]
    # more recovery at the smaller rho (docs/method.md section 6)
    assert rep.ltr_points[1].controlled_block_error < rep.ltr_points[0].controlled_block_error


def test_loop_responses_agree_with_the_servers_ltr_error(client):
    from ltrmpc.loops import loop_responses

    ctrl = client.tune(quadrotor_plant(), quadrotor_spec())
    r = loop_responses(ctrl, np.logspace(-3, np.log10(np.pi / 0.06 * 0.999), 2000))
    # the server's e_LTR is the max over its own 200-point grid: ours, on a finer grid of the
    # same range, is at least as large and close to it
    d = ctrl.diagnostics.ltr_error
    print(f"e_LTR: server {d:.6f}, numpy from the exported controller {r.ltr_error:.6f}")
    assert d <= r.ltr_error * (1 + 1e-6)
    assert r.ltr_error <= d * 1.02
    # at low frequency the observer loop is large (integral action of input_disturbance)
    assert r.dfl[0, 0] > 10


def test_plot_loops_writes_a_png(client, tmp_path):
    pytest.importorskip("matplotlib")
    ctrl = client.tune(quadrotor_plant(), quadrotor_spec())
    out = tmp_path / "loops.png"
    ctrl.plot_loops(out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
