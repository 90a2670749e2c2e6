"""docs/controller.md's numpy controller, run from a TuneResponse alone, against `Step`
(unconstrained law, fixed B) over 1000 steps: agreement within 1e-10."""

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


def test_scheduled_b_is_not_the_exported_law(client):
    """docs/controller.md: with gain tables the service re-solves for B(u(k−1)) every step; the
    exported first_move is the nominal-B law, equal to Step only while u(k−1) = 0."""
    ctrl = client.tune(quadrotor_plant(scheduled=True), quadrotor_spec())
    ours = doc_controller()(ctrl.response)
    diffs = []
    with client.session(ctrl, solver="unconstrained_ls") as s:
        for k in range(1, 51):
            y, sent, preview = data(k, 4, 2, ctrl.horizon, False)
            diffs.append(float(np.abs(s.step(y, reference=sent).u - ours.step(y, preview)).max()))
    print(f"scheduled B: step 1 differs by {diffs[0]:.1e}, the largest of 50 steps by {max(diffs):.3g}")
    assert diffs[0] <= 1e-10, "u(k-1) = 0 at the first step: the nominal B is the scheduled one"
    assert max(diffs) > 1e-3, "afterwards the scheduled law departs from the nominal gains"
