"""docs/controller.md's numpy controller, run from a TuneResponse alone, against `Step`
(unconstrained law, fixed and scheduled B) over 1000 steps: agreement within 1e-10."""

import pathlib
import re

import numpy as np
import pytest

import ltrmpc
from conftest import REPO, quadrotor_plant, quadrotor_spec

DOC = REPO / "docs" / "controller.md"


def doc_controller():
    """The `NumpyController` class of the doc's python block, executed as written."""
    block = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert block, "docs/controller.md has a python block"
    scope: dict = {}
    exec(compile(block.group(1), str(DOC), "exec"), scope)
    return scope["NumpyController"]


def data(k, ny, np_, horizon, held):
    t = 0.06 * k
    y = [0.3 * np.sin(0.7 * t + i) + 0.01 * i for i in range(ny)]
    if np_ == 0:
        return y, [], []
    if held:
        r = [np.cos(0.05 * t + j) for j in range(np_)]
        return y, r, np.tile(r, horizon)
    preview = [np.cos(0.05 * (t + 0.06 * i) + j) for i in range(1, horizon + 1) for j in range(np_)]
    return y, preview, preview


def compare(client, spec, held=False, steps=1000, cls=None):
    ctrl = client.tune(quadrotor_plant(scheduled=False), spec)
    cls = cls or doc_controller()
    ours = cls(ctrl.response)
    np_ = ctrl.first_move.reference.shape[1] // ctrl.horizon
    worst, largest = 0.0, 0.0
    with client.session(ctrl, solver="unconstrained_ls") as s:
        for k in range(1, steps + 1):
            y, sent, preview = data(k, 4, np_, ctrl.horizon, held)
            served = s.step(y, reference=sent).u
            mine = ours.step(y, preview)
            worst = max(worst, float(np.abs(served - mine).max()))
            largest = max(largest, float(np.abs(served).max()))
    print(f"{spec.formulation}/{spec.estimate}/{'held' if held else 'preview'}: "
          f"max |u_step - u_numpy| = {worst:.3e} over {steps} steps, max |u| = {largest:.3g}")
    return worst, largest


@pytest.mark.parametrize("held", [False, True])
def test_doc_controller_matches_step_tracking(client, held):
    worst, largest = compare(client, quadrotor_spec(), held=held)
    assert largest > 1e-2
    assert worst <= 1e-10


def test_doc_controller_matches_step_regulator_predicted(client):
    worst, largest = compare(client, quadrotor_spec(preset="inverse", formulation="regulator", estimate="predicted"))
    assert largest > 1e-2
    assert worst <= 1e-10


def test_the_packaged_runner_is_the_doc_one(client):
    worst, _ = compare(client, quadrotor_spec(), steps=200, cls=ltrmpc.NumpyController)
    assert worst <= 1e-10


@pytest.mark.parametrize("packaged", [False, True])
def test_scheduled_b_matches_step(client, packaged):
    """With the quadrotor's gain tables the service re-solves for B(u(k−1)) every step; the doc's
    controller runs it from `scheduled_first_move` and agrees with `Step` within 1e-10 over 1000
    steps (the scheduled factors move away from 1: the nominal first_move alone departs)."""
    ctrl = client.tune(quadrotor_plant(scheduled=True), quadrotor_spec())
    c = ctrl.response.controller
    blocks = c.scheduled_first_move.inputs
    assert len(blocks) == 2
    cols = c.a_nk.rows + c.a_dk.rows + 2 + ctrl.horizon * 2  # n + d + m + N p
    assert all((b.projection.rows, b.projection.cols) == (ctrl.horizon, cols) for b in blocks)
    print(f"projection {ctrl.horizon} x {cols} per input")
    cls = ltrmpc.NumpyController if packaged else doc_controller()
    ours, nominal = cls(ctrl.response), cls(ctrl.response)
    nominal.blocks, nominal.tables = [], []  # the nominal-B law and observer
    worst, departs, smallest = 0.0, 0.0, 1.0
    with client.session(ctrl, solver="unconstrained_ls") as s:
        for k in range(1, 1001):
            y, sent, preview = data(k, 4, 2, ctrl.horizon, k > 500)
            served = s.step(y, reference=sent).u
            worst = max(worst, float(np.abs(served - ours.step(y, preview)).max()))
            departs = max(departs, float(np.abs(served - nominal.step(y, preview)).max()))
            smallest = min(smallest, *(np.interp(abs(v), *t) for v, t in zip(served, ours.tables)))
    print(f"scheduled B: max |u_step - u_numpy| = {worst:.3e} over 1000 steps; the nominal law "
          f"departs by {departs:.3g}; smallest gain factor {smallest:.3f}")
    assert smallest < 0.99, "the run reaches the schedule"
    assert departs > 1e-3, "the scheduled law is not the nominal one"
    assert worst <= 1e-10


def test_no_scheduled_export_without_tables(client):
    ctrl = client.tune(quadrotor_plant(scheduled=False), quadrotor_spec())
    assert not ctrl.response.controller.HasField("scheduled_first_move")
    reg = client.tune(quadrotor_plant(scheduled=True), quadrotor_spec(preset="inverse", formulation="regulator"))
    assert not reg.response.controller.HasField("scheduled_first_move")
