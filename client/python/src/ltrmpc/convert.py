"""numpy / python-control <-> proto: matrices, plants and tuning specs (the one place)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Sequence, Union

import numpy as np
from google.protobuf import json_format

from .errors import invalid
from .v1 import ltrmpc_pb2 as pb

try:  # python-control is optional
    import control as _control
except ImportError:  # pragma: no cover - exercised only without the extra
    _control = None


def to_matrix(a: Any, field_name: str = "matrix") -> pb.Matrix:
    """A 2-D array (or None = absent, 0x0) as a proto Matrix (row-major)."""
    if a is None:
        return pb.Matrix()
    m = np.asarray(a, dtype=float)
    if m.ndim == 1:
        m = m.reshape(1, -1) if m.size else m.reshape(0, 0)
    if m.ndim != 2:
        raise invalid(field_name, f"must be a 2-D matrix, got {m.ndim} dimensions")
    return pb.Matrix(rows=m.shape[0], cols=m.shape[1], data=m.ravel().tolist())


def from_matrix(m: pb.Matrix) -> np.ndarray:
    """A proto Matrix as a float array of shape (rows, cols)."""
    return np.asarray(m.data, dtype=float).reshape(m.rows, m.cols)


def _state_space(a, b, c, d, path: str) -> pb.StateSpace:
    ss = pb.StateSpace(
        a=to_matrix(a, f"{path}.a"), b=to_matrix(b, f"{path}.b"), c=to_matrix(c, f"{path}.c")
    )
    if d is not None and np.any(np.asarray(d, dtype=float) != 0):
        ss.d.CopyFrom(to_matrix(d, f"{path}.d"))
    return ss


@dataclass
class Plant:
    """A plant with its output maps and optional scheduled input gains.

    `model`: a `control.StateSpace` (continuous, or discrete with dt > 0), a
    `control.TransferFunction` or an `ltrmpc.TransferMatrix` (continuous; sent as
    `Plant.transfer_matrix`, realised by the server), or numpy `(A, B, C)` / `(A, B, C, D)`. `input_gain`: one `(abs_input, relative_gain)`
    table per input (the scheduled B(u))."""

    model: Any
    measured_output: Optional[Any] = None
    controlled_output: Optional[Any] = None
    input_gain: Sequence[tuple] = field(default_factory=list)
    sample_time: Optional[float] = None  # for a numpy model: > 0 makes it discrete-time


@dataclass
class TransferMatrix:
    """G(s) without python-control: `numerators[i][j]`, `denominators[i][j]` the coefficient lists
    (highest power first) of entry (i, j); a SISO G may give two flat lists."""

    numerators: Sequence
    denominators: Sequence

    def entries(self):
        """(rows, cols, [(num, den)] row-major)."""
        num, den = self.numerators, self.denominators
        if num and not isinstance(num[0], (list, tuple, np.ndarray)):
            num, den = [[num]], [[den]]
        elif num and not isinstance(num[0][0], (list, tuple, np.ndarray)):
            num, den = [num], [den]
        rows, cols = len(num), len(num[0]) if num else 0
        return rows, cols, [(num[i][j], den[i][j]) for i in range(rows) for j in range(cols)]


def _is_control(obj, name: str) -> bool:
    return _control is not None and isinstance(obj, getattr(_control, name))


def _polynomial(coefficients) -> pb.Polynomial:
    return pb.Polynomial(coefficients=np.atleast_1d(np.asarray(coefficients, float)).tolist())


def plant_to_proto(plant: Any) -> pb.Plant:
    """Any accepted plant form (see `Plant`) as the proto `Plant`."""
    if isinstance(plant, pb.Plant):
        return plant
    if not isinstance(plant, Plant):
        plant = Plant(plant)
    out = pb.Plant()
    model = plant.model
    if isinstance(model, TransferMatrix):
        rows, cols, entries = model.entries()
        tm = pb.TransferMatrix(rows=rows, cols=cols)
        for n_ij, d_ij in entries:
            tm.numerators.append(_polynomial(n_ij))
            tm.denominators.append(_polynomial(d_ij))
        out.transfer_matrix.CopyFrom(tm)
    elif _is_control(model, "TransferFunction"):
        if model.dt not in (0, None):
            raise invalid("plant.transfer_matrix", "a discrete-time transfer function is not supported")
        rows, cols = model.noutputs, model.ninputs
        tm = pb.TransferMatrix(rows=rows, cols=cols)
        for i in range(rows):
            for j in range(cols):
                tm.numerators.append(_polynomial(model.num[i][j]))
                tm.denominators.append(_polynomial(model.den[i][j]))
        out.transfer_matrix.CopyFrom(tm)
    else:
        if _is_control(model, "StateSpace"):
            a, b, c, d, dt = model.A, model.B, model.C, model.D, model.dt
        elif isinstance(model, (tuple, list)) and len(model) in (3, 4):
            a, b, c = model[:3]
            d = model[3] if len(model) == 4 else None
            dt = plant.sample_time
        else:
            raise invalid(
                "plant.model",
                "expected control.StateSpace, control.TransferFunction or (A, B, C[, D])",
            )
        if dt in (0, None):
            out.model.CopyFrom(_state_space(a, b, c, d, "plant.model"))
        elif dt is True:
            raise invalid("plant.discrete.sample_time", "a discrete model needs a numeric sample time")
        else:
            out.discrete.CopyFrom(
                pb.DiscreteStateSpace(
                    model=_state_space(a, b, c, d, "plant.discrete.model"), sample_time=float(dt)
                )
            )
    if plant.measured_output is not None:
        out.measured_output.CopyFrom(to_matrix(plant.measured_output, "plant.measured_output"))
    if plant.controlled_output is not None:
        out.controlled_output.CopyFrom(to_matrix(plant.controlled_output, "plant.controlled_output"))
    for i, t in enumerate(plant.input_gain):
        if len(t) != 2:
            raise invalid(f"plant.input_gain[{i}]", "expected (abs_input, relative_gain)")
        out.input_gain.append(
            pb.InputGainTable(
                abs_input=np.asarray(t[0], float).tolist(),
                relative_gain=np.asarray(t[1], float).tolist(),
            )
        )
    return out


@dataclass
class LoopShaping:
    """The loop-shaped observer J(s): bandwidth ω_B (rad/s) and the W1 preset ("inverse",
    "input_disturbance", "static"); 0 = the service's default for the other two."""

    bandwidth: float
    preset: str = "inverse"
    integral_bandwidth: float = 0.0
    gamma_factor: float = 0.0


@dataclass
class Kalman:
    """A Kalman observer baseline: covariances (None = the service's default) and the
    disturbance model ("none", "output_integrators", "input_integrators")."""

    process_noise: Optional[Any] = None
    measurement_noise: Optional[Any] = None
    disturbance: str = "none"


@dataclass
class Spec:
    """The tuning spec (proto `TuningSpec`); enumerations by their lower-case names.

    `bounds`: `(lower, upper)` per input (None = ±1); `extra`: any further `TuningSpec` fields as
    a dict in the proto's JSON form (e.g. `{"rateBounds": {...}}`)."""

    sample_time: float
    horizon: int
    rho: float
    observer: Union[LoopShaping, Kalman]
    formulation: str = "tracking"
    estimate: str = "filtered"
    discretization: str = "zoh"
    bounds: Optional[tuple] = None
    extra: dict = field(default_factory=dict)


def _enum(enum, prefix: str, name: str, path: str) -> int:
    try:
        return enum.Value(f"{prefix}_{name.upper()}")
    except ValueError:
        names = [n[len(prefix) + 1:].lower() for n in enum.keys() if not n.endswith("UNSPECIFIED")]
        raise invalid(path, f"unknown value {name!r}, expected one of {names}") from None


def spec_to_proto(spec: Any) -> pb.TuningSpec:
    """A `Spec`, a dict in the proto's JSON form, or a `TuningSpec` as the proto `TuningSpec`."""
    if isinstance(spec, pb.TuningSpec):
        return spec
    if isinstance(spec, dict):
        return json_format.ParseDict(spec, pb.TuningSpec())
    out = pb.TuningSpec(sample_time=spec.sample_time, horizon=spec.horizon, rho=spec.rho)
    obs = spec.observer
    if isinstance(obs, LoopShaping):
        out.observer.loop_shaping.CopyFrom(
            pb.LoopShaping(
                bandwidth=obs.bandwidth,
                preset=_enum(pb.WeightPreset, "WEIGHT_PRESET", obs.preset, "spec.observer.loop_shaping.preset"),
                integral_bandwidth=obs.integral_bandwidth,
                gamma_factor=obs.gamma_factor,
            )
        )
    elif isinstance(obs, Kalman):
        k = out.observer.kalman
        if obs.process_noise is not None:
            k.process_noise.CopyFrom(to_matrix(obs.process_noise, "spec.observer.kalman.process_noise"))
        if obs.measurement_noise is not None:
            k.measurement_noise.CopyFrom(
                to_matrix(obs.measurement_noise, "spec.observer.kalman.measurement_noise")
            )
        k.disturbance = _enum(
            pb.DisturbanceModel, "DISTURBANCE_MODEL", obs.disturbance, "spec.observer.kalman.disturbance"
        )
    else:
        raise invalid("spec.observer", "expected ltrmpc.LoopShaping or ltrmpc.Kalman")
    out.formulation = _enum(pb.Formulation, "FORMULATION", spec.formulation, "spec.formulation")
    out.estimate = _enum(pb.EstimateForm, "ESTIMATE_FORM", spec.estimate, "spec.estimate")
    out.discretization = _enum(pb.Discretization, "DISCRETIZATION", spec.discretization, "spec.discretization")
    if spec.bounds is not None:
        lower, upper = spec.bounds
        out.bounds.lower[:] = np.asarray(lower, float).tolist()
        out.bounds.upper[:] = np.asarray(upper, float).tolist()
    if spec.extra:
        json_format.ParseDict(spec.extra, out)
    return out


def solver_value(solver: Any) -> int:
    """A solver by name ("unconstrained_ls", "clarabel_qp", "daqp_qp", ...) or enum value."""
    if solver is None:
        return pb.SOLVER_UNSPECIFIED
    if isinstance(solver, int):
        return solver
    return _enum(pb.Solver, "SOLVER", str(solver), "solver")
