"""The answers as dataclasses with numpy arrays: controller, diagnostics, steps, studies."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, List, Optional

import numpy as np
from google.protobuf.descriptor import FieldDescriptor

from .convert import from_matrix
from .v1 import ltrmpc_pb2 as pb


@dataclass
class Diagnostics:
    """The tuning's diagnostics (proto `Diagnostics`); poles as complex arrays."""

    gamma_min: float
    gamma: float
    ltr_error: float
    dfl_discretization_error: float
    observer_poles: np.ndarray
    closed_loop_poles: np.ndarray
    warnings: List[str]


@dataclass
class FirstMove:
    """The unconstrained first move with the nominal B:
    u(k) = state @ xhat + previous_input @ u(k-1) + reference @ [r(k+1); ...; r(k+N)]."""

    state: np.ndarray
    previous_input: np.ndarray
    reference: np.ndarray


@dataclass
class Controller:
    """A tuned controller (proto `Controller` of a `TuneResponse`), everything as numpy arrays."""

    id: str
    sample_time: float
    horizon: int
    a_nk: np.ndarray
    b_nk: np.ndarray
    c_meas: np.ndarray
    c_control: np.ndarray
    a_dk: np.ndarray
    x_k: np.ndarray
    l_nk: np.ndarray
    l_dk: np.ndarray
    c_dk: np.ndarray
    filter_gain: np.ndarray
    q: np.ndarray
    r: np.ndarray
    p: np.ndarray
    first_move: FirstMove
    estimate: str
    diagnostics: Diagnostics
    spec: Optional[pb.TuningSpec] = None
    response: Optional[pb.TuneResponse] = field(default=None, repr=False)

    @property
    def tracking(self) -> bool:
        """Tracking form (the first move is Δu(0)) rather than the regulator form."""
        return self.first_move.reference.shape[1] > 0

    def augmented(self):
        """(A, B, C, L) of the augmented observer x = [x_n; x_d] (eq. 8)."""
        n, d = self.a_nk.shape[0], self.a_dk.shape[0]
        a = np.block([[self.a_nk, self.x_k], [np.zeros((d, n)), self.a_dk]])
        b = np.vstack([self.b_nk, np.zeros((d, self.b_nk.shape[1]))])
        c_dk = self.c_dk if self.c_dk.size else np.zeros((self.c_meas.shape[0], d))
        c = np.hstack([self.c_meas, c_dk])
        l_dk = self.l_dk if self.l_dk.size else np.zeros((d, self.c_meas.shape[0]))
        return a, b, c, np.vstack([self.l_nk, l_dk])

    def runner(self):
        """A `NumpyController` running this controller without the service (docs/controller.md)."""
        from .runner import NumpyController

        return NumpyController(self.response)

    def plot_loops(self, path=None, bandwidth=None, omega=None):
        """σ plots of the observer loop against ω_B/s, S and T, the achieved loop and the poles
        (matplotlib); saved to `path` if given; returns the figure. See `ltrmpc.loops`."""
        from .loops import plot_loops

        return plot_loops(self, path=path, bandwidth=bandwidth, omega=omega)


def _complex(v) -> np.ndarray:
    return np.array([c.re + 1j * c.im for c in v], dtype=complex)


def controller_from_proto(resp: pb.TuneResponse, spec: Optional[pb.TuningSpec] = None) -> Controller:
    """The `Controller` of a `TuneResponse`."""
    c, d, g = resp.controller, resp.diagnostics, resp.controller.first_move
    mats = {
        name: from_matrix(getattr(c, name))
        for name in (
            "a_nk", "b_nk", "c_meas", "c_control", "a_dk", "x_k", "l_nk", "l_dk", "c_dk",
            "filter_gain", "q", "r", "p",
        )
    }
    return Controller(
        id=resp.controller_id,
        sample_time=c.sample_time,
        horizon=c.horizon,
        first_move=FirstMove(
            from_matrix(g.state), from_matrix(g.previous_input), from_matrix(g.reference)
        ),
        estimate=pb.EstimateForm.Name(c.estimate)[len("ESTIMATE_FORM_"):].lower(),
        diagnostics=Diagnostics(
            gamma_min=d.gamma_min,
            gamma=d.gamma,
            ltr_error=d.ltr_error,
            dfl_discretization_error=d.dfl_discretization_error,
            observer_poles=_complex(d.observer_poles),
            closed_loop_poles=_complex(d.closed_loop_poles),
            warnings=list(d.warnings),
        ),
        spec=spec,
        response=resp,
        **mats,
    )


@dataclass
class SolveInfo:
    """How a step was solved (proto `SolveInfo`); `status` by name ("optimal", "fallback", ...)."""

    status: str
    iterations: int
    solve_time_us: float
    unconstrained_feasible: bool
    active_bounds: int
    slack_max: float
    active_rate_bounds: int
    active_output_bounds: int


@dataclass
class StepResult:
    """One step's answer: u(k), how it was solved, and x(k+1|k) (enough to resume)."""

    sequence: int
    u: np.ndarray
    info: SolveInfo
    state_estimate: np.ndarray


def step_from_proto(r: pb.StepResponse) -> StepResult:
    """The `StepResult` of a `StepResponse`."""
    i = r.info
    return StepResult(
        sequence=r.sequence,
        u=np.asarray(r.u, float),
        info=SolveInfo(
            status=pb.SolveStatus.Name(i.status)[len("SOLVE_STATUS_"):].lower(),
            iterations=i.iterations,
            solve_time_us=i.solve_time_us,
            unconstrained_feasible=i.unconstrained_feasible,
            active_bounds=i.active_bounds,
            slack_max=i.slack_max,
            active_rate_bounds=i.active_rate_bounds,
            active_output_bounds=i.active_output_bounds,
        ),
        state_estimate=np.asarray(r.state_estimate, float),
    )


@dataclass
class StudyProgress:
    """How far a study is: fraction in [0, 1] and the stage running."""

    fraction: float
    stage: str


def _dataclass_of(descriptor):
    """A dataclass with the fields of a proto message (repeated doubles as numpy arrays)."""
    return dataclasses.make_dataclass(descriptor.name, [(f.name, Any) for f in descriptor.fields])


_CLASSES: dict = {}


def message_to_dataclass(msg) -> Any:
    """Any proto message as a dataclass of the same fields: repeated numbers -> numpy arrays,
    enums -> lower-case names without the prefix, nested messages recursively."""
    desc = msg.DESCRIPTOR
    cls = _CLASSES.setdefault(desc.full_name, _dataclass_of(desc))
    values = {}
    for f in desc.fields:
        v = getattr(msg, f.name)
        if f.type == FieldDescriptor.TYPE_MESSAGE:
            values[f.name] = (
                [message_to_dataclass(x) for x in v]
                if _is_repeated(f)
                else message_to_dataclass(v)
            )
        elif f.type == FieldDescriptor.TYPE_ENUM:
            names = [f.enum_type.values_by_number[x].name for x in (v if _is_repeated(f) else [v])]
            names = [_enum_short(n) for n in names]
            values[f.name] = names if _is_repeated(f) else names[0]
        elif _is_repeated(f):
            values[f.name] = np.asarray(list(v), dtype=float)
        else:
            values[f.name] = v
    return cls(**values)


def _is_repeated(f) -> bool:
    # protobuf >= 5 has `is_repeated`; `label` is deprecated there
    rep = getattr(f, "is_repeated", None)
    return rep if isinstance(rep, bool) else f.label == FieldDescriptor.LABEL_REPEATED


def _enum_short(name: str) -> str:
    for prefix in ("SOLVER_", "SOLVE_STATUS_", "FORMULATION_"):
        if name.startswith(prefix):
            return name[len(prefix):].lower()
    return name.lower()


def _arrays(v: Any) -> Any:
    """JSON lists of numbers (any depth, rectangular) -> numpy arrays; dicts recursively."""
    if isinstance(v, dict):
        return {k: _arrays(x) for k, x in v.items()}
    if isinstance(v, list):
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) or x is None for x in v):
            return np.array([np.nan if x is None else x for x in v], dtype=float)
        items = [_arrays(x) for x in v]
        if items and all(isinstance(x, np.ndarray) for x in items):
            shapes = {x.shape for x in items}
            if len(shapes) == 1:
                return np.stack(items)
        return items
    return v


@dataclass
class StudyReport:
    """A study's report: `data` is the report JSON with number lists as numpy arrays (e.g.
    `data["runs"][0]["z"]`, channel × sample); the summaries are dataclasses of the proto's."""

    kind: str
    data: dict
    elapsed_seconds: float
    warnings: List[str]
    tracking_runs: list
    prediction_designs: list
    ltr_points: list
    json: str = field(repr=False, default="")


def report_from_proto(r: pb.StudyReport) -> StudyReport:
    """The `StudyReport` of the proto's."""
    return StudyReport(
        kind=r.kind,
        data=_arrays(json.loads(r.report_json)) if r.report_json else {},
        elapsed_seconds=r.elapsed_seconds,
        warnings=list(r.warnings),
        tracking_runs=[message_to_dataclass(x) for x in r.tracking_runs],
        prediction_designs=[message_to_dataclass(x) for x in r.prediction_designs],
        ltr_points=[message_to_dataclass(x) for x in r.ltr_points],
        json=r.report_json,
    )
