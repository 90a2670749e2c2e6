from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class WeightPreset(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    WEIGHT_PRESET_UNSPECIFIED: _ClassVar[WeightPreset]
    WEIGHT_PRESET_INVERSE: _ClassVar[WeightPreset]
    WEIGHT_PRESET_INPUT_DISTURBANCE: _ClassVar[WeightPreset]
    WEIGHT_PRESET_STATIC: _ClassVar[WeightPreset]
    WEIGHT_PRESET_CUSTOM: _ClassVar[WeightPreset]

class DisturbanceModel(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DISTURBANCE_MODEL_UNSPECIFIED: _ClassVar[DisturbanceModel]
    DISTURBANCE_MODEL_NONE: _ClassVar[DisturbanceModel]
    DISTURBANCE_MODEL_OUTPUT_INTEGRATORS: _ClassVar[DisturbanceModel]
    DISTURBANCE_MODEL_INPUT_INTEGRATORS: _ClassVar[DisturbanceModel]

class Discretization(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DISCRETIZATION_UNSPECIFIED: _ClassVar[Discretization]
    DISCRETIZATION_ZOH: _ClassVar[Discretization]
    DISCRETIZATION_TUSTIN: _ClassVar[Discretization]
    DISCRETIZATION_TUSTIN_PREWARP: _ClassVar[Discretization]

class Formulation(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FORMULATION_UNSPECIFIED: _ClassVar[Formulation]
    FORMULATION_TRACKING: _ClassVar[Formulation]
    FORMULATION_REGULATOR: _ClassVar[Formulation]

class EstimateForm(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ESTIMATE_FORM_UNSPECIFIED: _ClassVar[EstimateForm]
    ESTIMATE_FORM_FILTERED: _ClassVar[EstimateForm]
    ESTIMATE_FORM_PREDICTED: _ClassVar[EstimateForm]

class Solver(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SOLVER_UNSPECIFIED: _ClassVar[Solver]
    SOLVER_UNCONSTRAINED_LS: _ClassVar[Solver]
    SOLVER_CLARABEL_QP: _ClassVar[Solver]
    SOLVER_OSQP_QP: _ClassVar[Solver]
    SOLVER_UNCONSTRAINED_CLIPPED: _ClassVar[Solver]
    SOLVER_DAQP_QP: _ClassVar[Solver]

class SolveStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SOLVE_STATUS_UNSPECIFIED: _ClassVar[SolveStatus]
    SOLVE_STATUS_OPTIMAL: _ClassVar[SolveStatus]
    SOLVE_STATUS_MAX_ITERATIONS: _ClassVar[SolveStatus]
    SOLVE_STATUS_FALLBACK: _ClassVar[SolveStatus]
WEIGHT_PRESET_UNSPECIFIED: WeightPreset
WEIGHT_PRESET_INVERSE: WeightPreset
WEIGHT_PRESET_INPUT_DISTURBANCE: WeightPreset
WEIGHT_PRESET_STATIC: WeightPreset
WEIGHT_PRESET_CUSTOM: WeightPreset
DISTURBANCE_MODEL_UNSPECIFIED: DisturbanceModel
DISTURBANCE_MODEL_NONE: DisturbanceModel
DISTURBANCE_MODEL_OUTPUT_INTEGRATORS: DisturbanceModel
DISTURBANCE_MODEL_INPUT_INTEGRATORS: DisturbanceModel
DISCRETIZATION_UNSPECIFIED: Discretization
DISCRETIZATION_ZOH: Discretization
DISCRETIZATION_TUSTIN: Discretization
DISCRETIZATION_TUSTIN_PREWARP: Discretization
FORMULATION_UNSPECIFIED: Formulation
FORMULATION_TRACKING: Formulation
FORMULATION_REGULATOR: Formulation
ESTIMATE_FORM_UNSPECIFIED: EstimateForm
ESTIMATE_FORM_FILTERED: EstimateForm
ESTIMATE_FORM_PREDICTED: EstimateForm
SOLVER_UNSPECIFIED: Solver
SOLVER_UNCONSTRAINED_LS: Solver
SOLVER_CLARABEL_QP: Solver
SOLVER_OSQP_QP: Solver
SOLVER_UNCONSTRAINED_CLIPPED: Solver
SOLVER_DAQP_QP: Solver
SOLVE_STATUS_UNSPECIFIED: SolveStatus
SOLVE_STATUS_OPTIMAL: SolveStatus
SOLVE_STATUS_MAX_ITERATIONS: SolveStatus
SOLVE_STATUS_FALLBACK: SolveStatus

class Matrix(_message.Message):
    __slots__ = ("rows", "cols", "data")
    ROWS_FIELD_NUMBER: _ClassVar[int]
    COLS_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    rows: int
    cols: int
    data: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, rows: _Optional[int] = ..., cols: _Optional[int] = ..., data: _Optional[_Iterable[float]] = ...) -> None: ...

class StateSpace(_message.Message):
    __slots__ = ("a", "b", "c", "d")
    A_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    C_FIELD_NUMBER: _ClassVar[int]
    D_FIELD_NUMBER: _ClassVar[int]
    a: Matrix
    b: Matrix
    c: Matrix
    d: Matrix
    def __init__(self, a: _Optional[_Union[Matrix, _Mapping]] = ..., b: _Optional[_Union[Matrix, _Mapping]] = ..., c: _Optional[_Union[Matrix, _Mapping]] = ..., d: _Optional[_Union[Matrix, _Mapping]] = ...) -> None: ...

class Plant(_message.Message):
    __slots__ = ("model", "measured_output", "controlled_output", "input_gain", "transfer_matrix", "discrete")
    MODEL_FIELD_NUMBER: _ClassVar[int]
    MEASURED_OUTPUT_FIELD_NUMBER: _ClassVar[int]
    CONTROLLED_OUTPUT_FIELD_NUMBER: _ClassVar[int]
    INPUT_GAIN_FIELD_NUMBER: _ClassVar[int]
    TRANSFER_MATRIX_FIELD_NUMBER: _ClassVar[int]
    DISCRETE_FIELD_NUMBER: _ClassVar[int]
    model: StateSpace
    measured_output: Matrix
    controlled_output: Matrix
    input_gain: _containers.RepeatedCompositeFieldContainer[InputGainTable]
    transfer_matrix: TransferMatrix
    discrete: DiscreteStateSpace
    def __init__(self, model: _Optional[_Union[StateSpace, _Mapping]] = ..., measured_output: _Optional[_Union[Matrix, _Mapping]] = ..., controlled_output: _Optional[_Union[Matrix, _Mapping]] = ..., input_gain: _Optional[_Iterable[_Union[InputGainTable, _Mapping]]] = ..., transfer_matrix: _Optional[_Union[TransferMatrix, _Mapping]] = ..., discrete: _Optional[_Union[DiscreteStateSpace, _Mapping]] = ...) -> None: ...

class Polynomial(_message.Message):
    __slots__ = ("coefficients",)
    COEFFICIENTS_FIELD_NUMBER: _ClassVar[int]
    coefficients: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, coefficients: _Optional[_Iterable[float]] = ...) -> None: ...

class TransferMatrix(_message.Message):
    __slots__ = ("rows", "cols", "numerators", "denominators")
    ROWS_FIELD_NUMBER: _ClassVar[int]
    COLS_FIELD_NUMBER: _ClassVar[int]
    NUMERATORS_FIELD_NUMBER: _ClassVar[int]
    DENOMINATORS_FIELD_NUMBER: _ClassVar[int]
    rows: int
    cols: int
    numerators: _containers.RepeatedCompositeFieldContainer[Polynomial]
    denominators: _containers.RepeatedCompositeFieldContainer[Polynomial]
    def __init__(self, rows: _Optional[int] = ..., cols: _Optional[int] = ..., numerators: _Optional[_Iterable[_Union[Polynomial, _Mapping]]] = ..., denominators: _Optional[_Iterable[_Union[Polynomial, _Mapping]]] = ...) -> None: ...

class DiscreteStateSpace(_message.Message):
    __slots__ = ("model", "sample_time")
    MODEL_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_TIME_FIELD_NUMBER: _ClassVar[int]
    model: StateSpace
    sample_time: float
    def __init__(self, model: _Optional[_Union[StateSpace, _Mapping]] = ..., sample_time: _Optional[float] = ...) -> None: ...

class InputGainTable(_message.Message):
    __slots__ = ("abs_input", "relative_gain")
    ABS_INPUT_FIELD_NUMBER: _ClassVar[int]
    RELATIVE_GAIN_FIELD_NUMBER: _ClassVar[int]
    abs_input: _containers.RepeatedScalarFieldContainer[float]
    relative_gain: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, abs_input: _Optional[_Iterable[float]] = ..., relative_gain: _Optional[_Iterable[float]] = ...) -> None: ...

class TuningSpec(_message.Message):
    __slots__ = ("sample_time", "horizon", "rho", "observer", "discretization", "formulation", "estimate", "bounds", "rate_bounds", "output_bounds")
    SAMPLE_TIME_FIELD_NUMBER: _ClassVar[int]
    HORIZON_FIELD_NUMBER: _ClassVar[int]
    RHO_FIELD_NUMBER: _ClassVar[int]
    OBSERVER_FIELD_NUMBER: _ClassVar[int]
    DISCRETIZATION_FIELD_NUMBER: _ClassVar[int]
    FORMULATION_FIELD_NUMBER: _ClassVar[int]
    ESTIMATE_FIELD_NUMBER: _ClassVar[int]
    BOUNDS_FIELD_NUMBER: _ClassVar[int]
    RATE_BOUNDS_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_BOUNDS_FIELD_NUMBER: _ClassVar[int]
    sample_time: float
    horizon: int
    rho: float
    observer: ObserverDesign
    discretization: Discretization
    formulation: Formulation
    estimate: EstimateForm
    bounds: InputBounds
    rate_bounds: InputRateBounds
    output_bounds: OutputBounds
    def __init__(self, sample_time: _Optional[float] = ..., horizon: _Optional[int] = ..., rho: _Optional[float] = ..., observer: _Optional[_Union[ObserverDesign, _Mapping]] = ..., discretization: _Optional[_Union[Discretization, str]] = ..., formulation: _Optional[_Union[Formulation, str]] = ..., estimate: _Optional[_Union[EstimateForm, str]] = ..., bounds: _Optional[_Union[InputBounds, _Mapping]] = ..., rate_bounds: _Optional[_Union[InputRateBounds, _Mapping]] = ..., output_bounds: _Optional[_Union[OutputBounds, _Mapping]] = ...) -> None: ...

class ObserverDesign(_message.Message):
    __slots__ = ("loop_shaping", "kalman")
    LOOP_SHAPING_FIELD_NUMBER: _ClassVar[int]
    KALMAN_FIELD_NUMBER: _ClassVar[int]
    loop_shaping: LoopShaping
    kalman: Kalman
    def __init__(self, loop_shaping: _Optional[_Union[LoopShaping, _Mapping]] = ..., kalman: _Optional[_Union[Kalman, _Mapping]] = ...) -> None: ...

class LoopShaping(_message.Message):
    __slots__ = ("bandwidth", "preset", "integral_bandwidth", "gamma_factor", "w1", "input_weight")
    BANDWIDTH_FIELD_NUMBER: _ClassVar[int]
    PRESET_FIELD_NUMBER: _ClassVar[int]
    INTEGRAL_BANDWIDTH_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FACTOR_FIELD_NUMBER: _ClassVar[int]
    W1_FIELD_NUMBER: _ClassVar[int]
    INPUT_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    bandwidth: float
    preset: WeightPreset
    integral_bandwidth: float
    gamma_factor: float
    w1: StateSpace
    input_weight: StateSpace
    def __init__(self, bandwidth: _Optional[float] = ..., preset: _Optional[_Union[WeightPreset, str]] = ..., integral_bandwidth: _Optional[float] = ..., gamma_factor: _Optional[float] = ..., w1: _Optional[_Union[StateSpace, _Mapping]] = ..., input_weight: _Optional[_Union[StateSpace, _Mapping]] = ...) -> None: ...

class Kalman(_message.Message):
    __slots__ = ("process_noise", "measurement_noise", "disturbance")
    PROCESS_NOISE_FIELD_NUMBER: _ClassVar[int]
    MEASUREMENT_NOISE_FIELD_NUMBER: _ClassVar[int]
    DISTURBANCE_FIELD_NUMBER: _ClassVar[int]
    process_noise: Matrix
    measurement_noise: Matrix
    disturbance: DisturbanceModel
    def __init__(self, process_noise: _Optional[_Union[Matrix, _Mapping]] = ..., measurement_noise: _Optional[_Union[Matrix, _Mapping]] = ..., disturbance: _Optional[_Union[DisturbanceModel, str]] = ...) -> None: ...

class InputBounds(_message.Message):
    __slots__ = ("lower", "upper")
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    lower: _containers.RepeatedScalarFieldContainer[float]
    upper: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, lower: _Optional[_Iterable[float]] = ..., upper: _Optional[_Iterable[float]] = ...) -> None: ...

class InputRateBounds(_message.Message):
    __slots__ = ("lower", "upper")
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    lower: _containers.RepeatedScalarFieldContainer[float]
    upper: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, lower: _Optional[_Iterable[float]] = ..., upper: _Optional[_Iterable[float]] = ...) -> None: ...

class OutputBounds(_message.Message):
    __slots__ = ("lower", "upper", "soft_weight", "first_step", "last_step")
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    SOFT_WEIGHT_FIELD_NUMBER: _ClassVar[int]
    FIRST_STEP_FIELD_NUMBER: _ClassVar[int]
    LAST_STEP_FIELD_NUMBER: _ClassVar[int]
    lower: _containers.RepeatedScalarFieldContainer[float]
    upper: _containers.RepeatedScalarFieldContainer[float]
    soft_weight: _containers.RepeatedScalarFieldContainer[float]
    first_step: int
    last_step: int
    def __init__(self, lower: _Optional[_Iterable[float]] = ..., upper: _Optional[_Iterable[float]] = ..., soft_weight: _Optional[_Iterable[float]] = ..., first_step: _Optional[int] = ..., last_step: _Optional[int] = ...) -> None: ...

class StepBounds(_message.Message):
    __slots__ = ("input", "rate", "output")
    INPUT_FIELD_NUMBER: _ClassVar[int]
    RATE_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_FIELD_NUMBER: _ClassVar[int]
    input: InputBounds
    rate: InputRateBounds
    output: OutputBounds
    def __init__(self, input: _Optional[_Union[InputBounds, _Mapping]] = ..., rate: _Optional[_Union[InputRateBounds, _Mapping]] = ..., output: _Optional[_Union[OutputBounds, _Mapping]] = ...) -> None: ...

class TuneRequest(_message.Message):
    __slots__ = ("plant", "spec")
    PLANT_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    plant: Plant
    spec: TuningSpec
    def __init__(self, plant: _Optional[_Union[Plant, _Mapping]] = ..., spec: _Optional[_Union[TuningSpec, _Mapping]] = ...) -> None: ...

class TuneResponse(_message.Message):
    __slots__ = ("controller_id", "controller", "diagnostics")
    CONTROLLER_ID_FIELD_NUMBER: _ClassVar[int]
    CONTROLLER_FIELD_NUMBER: _ClassVar[int]
    DIAGNOSTICS_FIELD_NUMBER: _ClassVar[int]
    controller_id: str
    controller: Controller
    diagnostics: Diagnostics
    def __init__(self, controller_id: _Optional[str] = ..., controller: _Optional[_Union[Controller, _Mapping]] = ..., diagnostics: _Optional[_Union[Diagnostics, _Mapping]] = ...) -> None: ...

class Controller(_message.Message):
    __slots__ = ("sample_time", "horizon", "a_nk", "b_nk", "c_meas", "c_control", "a_dk", "x_k", "l_nk", "l_dk", "filter_gain", "q", "r", "p", "first_move", "estimate", "c_dk", "scheduled_first_move")
    SAMPLE_TIME_FIELD_NUMBER: _ClassVar[int]
    HORIZON_FIELD_NUMBER: _ClassVar[int]
    A_NK_FIELD_NUMBER: _ClassVar[int]
    B_NK_FIELD_NUMBER: _ClassVar[int]
    C_MEAS_FIELD_NUMBER: _ClassVar[int]
    C_CONTROL_FIELD_NUMBER: _ClassVar[int]
    A_DK_FIELD_NUMBER: _ClassVar[int]
    X_K_FIELD_NUMBER: _ClassVar[int]
    L_NK_FIELD_NUMBER: _ClassVar[int]
    L_DK_FIELD_NUMBER: _ClassVar[int]
    FILTER_GAIN_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    R_FIELD_NUMBER: _ClassVar[int]
    P_FIELD_NUMBER: _ClassVar[int]
    FIRST_MOVE_FIELD_NUMBER: _ClassVar[int]
    ESTIMATE_FIELD_NUMBER: _ClassVar[int]
    C_DK_FIELD_NUMBER: _ClassVar[int]
    SCHEDULED_FIRST_MOVE_FIELD_NUMBER: _ClassVar[int]
    sample_time: float
    horizon: int
    a_nk: Matrix
    b_nk: Matrix
    c_meas: Matrix
    c_control: Matrix
    a_dk: Matrix
    x_k: Matrix
    l_nk: Matrix
    l_dk: Matrix
    filter_gain: Matrix
    q: Matrix
    r: Matrix
    p: Matrix
    first_move: FirstMoveGains
    estimate: EstimateForm
    c_dk: Matrix
    scheduled_first_move: ScheduledFirstMove
    def __init__(self, sample_time: _Optional[float] = ..., horizon: _Optional[int] = ..., a_nk: _Optional[_Union[Matrix, _Mapping]] = ..., b_nk: _Optional[_Union[Matrix, _Mapping]] = ..., c_meas: _Optional[_Union[Matrix, _Mapping]] = ..., c_control: _Optional[_Union[Matrix, _Mapping]] = ..., a_dk: _Optional[_Union[Matrix, _Mapping]] = ..., x_k: _Optional[_Union[Matrix, _Mapping]] = ..., l_nk: _Optional[_Union[Matrix, _Mapping]] = ..., l_dk: _Optional[_Union[Matrix, _Mapping]] = ..., filter_gain: _Optional[_Union[Matrix, _Mapping]] = ..., q: _Optional[_Union[Matrix, _Mapping]] = ..., r: _Optional[_Union[Matrix, _Mapping]] = ..., p: _Optional[_Union[Matrix, _Mapping]] = ..., first_move: _Optional[_Union[FirstMoveGains, _Mapping]] = ..., estimate: _Optional[_Union[EstimateForm, str]] = ..., c_dk: _Optional[_Union[Matrix, _Mapping]] = ..., scheduled_first_move: _Optional[_Union[ScheduledFirstMove, _Mapping]] = ...) -> None: ...

class ScheduledFirstMove(_message.Message):
    __slots__ = ("input_gain", "inputs")
    INPUT_GAIN_FIELD_NUMBER: _ClassVar[int]
    INPUTS_FIELD_NUMBER: _ClassVar[int]
    input_gain: _containers.RepeatedCompositeFieldContainer[InputGainTable]
    inputs: _containers.RepeatedCompositeFieldContainer[InputBlock]
    def __init__(self, input_gain: _Optional[_Iterable[_Union[InputGainTable, _Mapping]]] = ..., inputs: _Optional[_Iterable[_Union[InputBlock, _Mapping]]] = ...) -> None: ...

class InputBlock(_message.Message):
    __slots__ = ("ridge", "eigenvalues", "first_row", "projection")
    RIDGE_FIELD_NUMBER: _ClassVar[int]
    EIGENVALUES_FIELD_NUMBER: _ClassVar[int]
    FIRST_ROW_FIELD_NUMBER: _ClassVar[int]
    PROJECTION_FIELD_NUMBER: _ClassVar[int]
    ridge: float
    eigenvalues: _containers.RepeatedScalarFieldContainer[float]
    first_row: _containers.RepeatedScalarFieldContainer[float]
    projection: Matrix
    def __init__(self, ridge: _Optional[float] = ..., eigenvalues: _Optional[_Iterable[float]] = ..., first_row: _Optional[_Iterable[float]] = ..., projection: _Optional[_Union[Matrix, _Mapping]] = ...) -> None: ...

class FirstMoveGains(_message.Message):
    __slots__ = ("state", "previous_input", "reference")
    STATE_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_INPUT_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_FIELD_NUMBER: _ClassVar[int]
    state: Matrix
    previous_input: Matrix
    reference: Matrix
    def __init__(self, state: _Optional[_Union[Matrix, _Mapping]] = ..., previous_input: _Optional[_Union[Matrix, _Mapping]] = ..., reference: _Optional[_Union[Matrix, _Mapping]] = ...) -> None: ...

class Diagnostics(_message.Message):
    __slots__ = ("gamma_min", "gamma", "ltr_error", "dfl_discretization_error", "observer_poles", "closed_loop_poles", "warnings")
    GAMMA_MIN_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    LTR_ERROR_FIELD_NUMBER: _ClassVar[int]
    DFL_DISCRETIZATION_ERROR_FIELD_NUMBER: _ClassVar[int]
    OBSERVER_POLES_FIELD_NUMBER: _ClassVar[int]
    CLOSED_LOOP_POLES_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    gamma_min: float
    gamma: float
    ltr_error: float
    dfl_discretization_error: float
    observer_poles: _containers.RepeatedCompositeFieldContainer[Complex]
    closed_loop_poles: _containers.RepeatedCompositeFieldContainer[Complex]
    warnings: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, gamma_min: _Optional[float] = ..., gamma: _Optional[float] = ..., ltr_error: _Optional[float] = ..., dfl_discretization_error: _Optional[float] = ..., observer_poles: _Optional[_Iterable[_Union[Complex, _Mapping]]] = ..., closed_loop_poles: _Optional[_Iterable[_Union[Complex, _Mapping]]] = ..., warnings: _Optional[_Iterable[str]] = ...) -> None: ...

class Complex(_message.Message):
    __slots__ = ("re", "im")
    RE_FIELD_NUMBER: _ClassVar[int]
    IM_FIELD_NUMBER: _ClassVar[int]
    re: float
    im: float
    def __init__(self, re: _Optional[float] = ..., im: _Optional[float] = ...) -> None: ...

class GetControllerRequest(_message.Message):
    __slots__ = ("controller_id",)
    CONTROLLER_ID_FIELD_NUMBER: _ClassVar[int]
    controller_id: str
    def __init__(self, controller_id: _Optional[str] = ...) -> None: ...

class OpenSessionRequest(_message.Message):
    __slots__ = ("controller_id", "solver", "initial_state", "previous_input", "resume_from")
    CONTROLLER_ID_FIELD_NUMBER: _ClassVar[int]
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    INITIAL_STATE_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_INPUT_FIELD_NUMBER: _ClassVar[int]
    RESUME_FROM_FIELD_NUMBER: _ClassVar[int]
    controller_id: str
    solver: Solver
    initial_state: _containers.RepeatedScalarFieldContainer[float]
    previous_input: _containers.RepeatedScalarFieldContainer[float]
    resume_from: str
    def __init__(self, controller_id: _Optional[str] = ..., solver: _Optional[_Union[Solver, str]] = ..., initial_state: _Optional[_Iterable[float]] = ..., previous_input: _Optional[_Iterable[float]] = ..., resume_from: _Optional[str] = ...) -> None: ...

class OpenSessionResponse(_message.Message):
    __slots__ = ("session_id", "next_sequence", "last_step")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    NEXT_SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    LAST_STEP_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    next_sequence: int
    last_step: StepResponse
    def __init__(self, session_id: _Optional[str] = ..., next_sequence: _Optional[int] = ..., last_step: _Optional[_Union[StepResponse, _Mapping]] = ...) -> None: ...

class StepRequest(_message.Message):
    __slots__ = ("session_id", "sequence", "y_measured", "reference", "solver", "bounds", "applied_input")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    Y_MEASURED_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_FIELD_NUMBER: _ClassVar[int]
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    BOUNDS_FIELD_NUMBER: _ClassVar[int]
    APPLIED_INPUT_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    sequence: int
    y_measured: _containers.RepeatedScalarFieldContainer[float]
    reference: _containers.RepeatedScalarFieldContainer[float]
    solver: Solver
    bounds: StepBounds
    applied_input: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, session_id: _Optional[str] = ..., sequence: _Optional[int] = ..., y_measured: _Optional[_Iterable[float]] = ..., reference: _Optional[_Iterable[float]] = ..., solver: _Optional[_Union[Solver, str]] = ..., bounds: _Optional[_Union[StepBounds, _Mapping]] = ..., applied_input: _Optional[_Iterable[float]] = ...) -> None: ...

class StepResponse(_message.Message):
    __slots__ = ("sequence", "u", "info", "state_estimate")
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    INFO_FIELD_NUMBER: _ClassVar[int]
    STATE_ESTIMATE_FIELD_NUMBER: _ClassVar[int]
    sequence: int
    u: _containers.RepeatedScalarFieldContainer[float]
    info: SolveInfo
    state_estimate: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, sequence: _Optional[int] = ..., u: _Optional[_Iterable[float]] = ..., info: _Optional[_Union[SolveInfo, _Mapping]] = ..., state_estimate: _Optional[_Iterable[float]] = ...) -> None: ...

class SolveInfo(_message.Message):
    __slots__ = ("status", "iterations", "solve_time_us", "unconstrained_feasible", "active_bounds", "slack_max", "active_rate_bounds", "active_output_bounds")
    STATUS_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    SOLVE_TIME_US_FIELD_NUMBER: _ClassVar[int]
    UNCONSTRAINED_FEASIBLE_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_BOUNDS_FIELD_NUMBER: _ClassVar[int]
    SLACK_MAX_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_RATE_BOUNDS_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_OUTPUT_BOUNDS_FIELD_NUMBER: _ClassVar[int]
    status: SolveStatus
    iterations: int
    solve_time_us: float
    unconstrained_feasible: bool
    active_bounds: int
    slack_max: float
    active_rate_bounds: int
    active_output_bounds: int
    def __init__(self, status: _Optional[_Union[SolveStatus, str]] = ..., iterations: _Optional[int] = ..., solve_time_us: _Optional[float] = ..., unconstrained_feasible: _Optional[bool] = ..., active_bounds: _Optional[int] = ..., slack_max: _Optional[float] = ..., active_rate_bounds: _Optional[int] = ..., active_output_bounds: _Optional[int] = ...) -> None: ...

class CloseSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class CloseSessionResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class StudyRequest(_message.Message):
    __slots__ = ("controller_id", "tracking", "prediction", "ltr")
    CONTROLLER_ID_FIELD_NUMBER: _ClassVar[int]
    TRACKING_FIELD_NUMBER: _ClassVar[int]
    PREDICTION_FIELD_NUMBER: _ClassVar[int]
    LTR_FIELD_NUMBER: _ClassVar[int]
    controller_id: str
    tracking: TrackingStudy
    prediction: PredictionStudy
    ltr: LtrStudy
    def __init__(self, controller_id: _Optional[str] = ..., tracking: _Optional[_Union[TrackingStudy, _Mapping]] = ..., prediction: _Optional[_Union[PredictionStudy, _Mapping]] = ..., ltr: _Optional[_Union[LtrStudy, _Mapping]] = ...) -> None: ...

class TruePlant(_message.Message):
    __slots__ = ("nominal", "a", "b", "coupling", "c_meas", "c_control", "input_gain", "gain_factor", "disturbance", "lower", "upper", "noise_std", "seed", "x0")
    NOMINAL_FIELD_NUMBER: _ClassVar[int]
    A_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    COUPLING_FIELD_NUMBER: _ClassVar[int]
    C_MEAS_FIELD_NUMBER: _ClassVar[int]
    C_CONTROL_FIELD_NUMBER: _ClassVar[int]
    INPUT_GAIN_FIELD_NUMBER: _ClassVar[int]
    GAIN_FACTOR_FIELD_NUMBER: _ClassVar[int]
    DISTURBANCE_FIELD_NUMBER: _ClassVar[int]
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    NOISE_STD_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    X0_FIELD_NUMBER: _ClassVar[int]
    nominal: bool
    a: Matrix
    b: Matrix
    coupling: Matrix
    c_meas: Matrix
    c_control: Matrix
    input_gain: _containers.RepeatedCompositeFieldContainer[InputGainTable]
    gain_factor: _containers.RepeatedScalarFieldContainer[float]
    disturbance: _containers.RepeatedScalarFieldContainer[float]
    lower: _containers.RepeatedScalarFieldContainer[float]
    upper: _containers.RepeatedScalarFieldContainer[float]
    noise_std: _containers.RepeatedScalarFieldContainer[float]
    seed: int
    x0: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, nominal: _Optional[bool] = ..., a: _Optional[_Union[Matrix, _Mapping]] = ..., b: _Optional[_Union[Matrix, _Mapping]] = ..., coupling: _Optional[_Union[Matrix, _Mapping]] = ..., c_meas: _Optional[_Union[Matrix, _Mapping]] = ..., c_control: _Optional[_Union[Matrix, _Mapping]] = ..., input_gain: _Optional[_Iterable[_Union[InputGainTable, _Mapping]]] = ..., gain_factor: _Optional[_Iterable[float]] = ..., disturbance: _Optional[_Iterable[float]] = ..., lower: _Optional[_Iterable[float]] = ..., upper: _Optional[_Iterable[float]] = ..., noise_std: _Optional[_Iterable[float]] = ..., seed: _Optional[int] = ..., x0: _Optional[_Iterable[float]] = ...) -> None: ...

class Row(_message.Message):
    __slots__ = ("values",)
    VALUES_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, values: _Optional[_Iterable[float]] = ...) -> None: ...

class MotionLimits(_message.Message):
    __slots__ = ("velocity", "acceleration", "jerk")
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_FIELD_NUMBER: _ClassVar[int]
    JERK_FIELD_NUMBER: _ClassVar[int]
    velocity: float
    acceleration: float
    jerk: float
    def __init__(self, velocity: _Optional[float] = ..., acceleration: _Optional[float] = ..., jerk: _Optional[float] = ...) -> None: ...

class Reference(_message.Message):
    __slots__ = ("waypoints", "steps", "series", "quadrotor")
    class Waypoints(_message.Message):
        __slots__ = ("points", "limits", "dwell")
        POINTS_FIELD_NUMBER: _ClassVar[int]
        LIMITS_FIELD_NUMBER: _ClassVar[int]
        DWELL_FIELD_NUMBER: _ClassVar[int]
        points: _containers.RepeatedCompositeFieldContainer[Row]
        limits: MotionLimits
        dwell: float
        def __init__(self, points: _Optional[_Iterable[_Union[Row, _Mapping]]] = ..., limits: _Optional[_Union[MotionLimits, _Mapping]] = ..., dwell: _Optional[float] = ...) -> None: ...
    class StepChange(_message.Message):
        __slots__ = ("time", "value")
        TIME_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        time: float
        value: _containers.RepeatedScalarFieldContainer[float]
        def __init__(self, time: _Optional[float] = ..., value: _Optional[_Iterable[float]] = ...) -> None: ...
    class Steps(_message.Message):
        __slots__ = ("initial", "steps", "duration")
        INITIAL_FIELD_NUMBER: _ClassVar[int]
        STEPS_FIELD_NUMBER: _ClassVar[int]
        DURATION_FIELD_NUMBER: _ClassVar[int]
        initial: _containers.RepeatedScalarFieldContainer[float]
        steps: _containers.RepeatedCompositeFieldContainer[Reference.StepChange]
        duration: float
        def __init__(self, initial: _Optional[_Iterable[float]] = ..., steps: _Optional[_Iterable[_Union[Reference.StepChange, _Mapping]]] = ..., duration: _Optional[float] = ...) -> None: ...
    class Series(_message.Message):
        __slots__ = ("values",)
        VALUES_FIELD_NUMBER: _ClassVar[int]
        values: _containers.RepeatedCompositeFieldContainer[Row]
        def __init__(self, values: _Optional[_Iterable[_Union[Row, _Mapping]]] = ...) -> None: ...
    class QuadrotorPreset(_message.Message):
        __slots__ = ("aggressive",)
        AGGRESSIVE_FIELD_NUMBER: _ClassVar[int]
        aggressive: bool
        def __init__(self, aggressive: _Optional[bool] = ...) -> None: ...
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    SERIES_FIELD_NUMBER: _ClassVar[int]
    QUADROTOR_FIELD_NUMBER: _ClassVar[int]
    waypoints: Reference.Waypoints
    steps: Reference.Steps
    series: Reference.Series
    quadrotor: Reference.QuadrotorPreset
    def __init__(self, waypoints: _Optional[_Union[Reference.Waypoints, _Mapping]] = ..., steps: _Optional[_Union[Reference.Steps, _Mapping]] = ..., series: _Optional[_Union[Reference.Series, _Mapping]] = ..., quadrotor: _Optional[_Union[Reference.QuadrotorPreset, _Mapping]] = ...) -> None: ...

class TrackingStudy(_message.Message):
    __slots__ = ("truth", "reference", "solvers", "duration", "preview", "settling_band", "seed_count", "seeds")
    TRUTH_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_FIELD_NUMBER: _ClassVar[int]
    SOLVERS_FIELD_NUMBER: _ClassVar[int]
    DURATION_FIELD_NUMBER: _ClassVar[int]
    PREVIEW_FIELD_NUMBER: _ClassVar[int]
    SETTLING_BAND_FIELD_NUMBER: _ClassVar[int]
    SEED_COUNT_FIELD_NUMBER: _ClassVar[int]
    SEEDS_FIELD_NUMBER: _ClassVar[int]
    truth: TruePlant
    reference: Reference
    solvers: _containers.RepeatedScalarFieldContainer[Solver]
    duration: float
    preview: bool
    settling_band: float
    seed_count: int
    seeds: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, truth: _Optional[_Union[TruePlant, _Mapping]] = ..., reference: _Optional[_Union[Reference, _Mapping]] = ..., solvers: _Optional[_Iterable[_Union[Solver, str]]] = ..., duration: _Optional[float] = ..., preview: _Optional[bool] = ..., settling_band: _Optional[float] = ..., seed_count: _Optional[int] = ..., seeds: _Optional[_Iterable[int]] = ...) -> None: ...

class PredictionStudy(_message.Message):
    __slots__ = ("truth", "reference", "designs", "driver", "horizons", "duration", "warmup", "kalman_disturbance_time", "schedule_input_gain", "traces", "seed_count", "seeds")
    TRUTH_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_FIELD_NUMBER: _ClassVar[int]
    DESIGNS_FIELD_NUMBER: _ClassVar[int]
    DRIVER_FIELD_NUMBER: _ClassVar[int]
    HORIZONS_FIELD_NUMBER: _ClassVar[int]
    DURATION_FIELD_NUMBER: _ClassVar[int]
    WARMUP_FIELD_NUMBER: _ClassVar[int]
    KALMAN_DISTURBANCE_TIME_FIELD_NUMBER: _ClassVar[int]
    SCHEDULE_INPUT_GAIN_FIELD_NUMBER: _ClassVar[int]
    TRACES_FIELD_NUMBER: _ClassVar[int]
    SEED_COUNT_FIELD_NUMBER: _ClassVar[int]
    SEEDS_FIELD_NUMBER: _ClassVar[int]
    truth: TruePlant
    reference: Reference
    designs: _containers.RepeatedScalarFieldContainer[str]
    driver: str
    horizons: _containers.RepeatedScalarFieldContainer[float]
    duration: float
    warmup: float
    kalman_disturbance_time: float
    schedule_input_gain: bool
    traces: int
    seed_count: int
    seeds: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, truth: _Optional[_Union[TruePlant, _Mapping]] = ..., reference: _Optional[_Union[Reference, _Mapping]] = ..., designs: _Optional[_Iterable[str]] = ..., driver: _Optional[str] = ..., horizons: _Optional[_Iterable[float]] = ..., duration: _Optional[float] = ..., warmup: _Optional[float] = ..., kalman_disturbance_time: _Optional[float] = ..., schedule_input_gain: _Optional[bool] = ..., traces: _Optional[int] = ..., seed_count: _Optional[int] = ..., seeds: _Optional[_Iterable[int]] = ...) -> None: ...

class LtrStudy(_message.Message):
    __slots__ = ("rho", "formulation")
    RHO_FIELD_NUMBER: _ClassVar[int]
    FORMULATION_FIELD_NUMBER: _ClassVar[int]
    rho: _containers.RepeatedScalarFieldContainer[float]
    formulation: Formulation
    def __init__(self, rho: _Optional[_Iterable[float]] = ..., formulation: _Optional[_Union[Formulation, str]] = ...) -> None: ...

class StudyUpdate(_message.Message):
    __slots__ = ("progress", "report")
    PROGRESS_FIELD_NUMBER: _ClassVar[int]
    REPORT_FIELD_NUMBER: _ClassVar[int]
    progress: StudyProgress
    report: StudyReport
    def __init__(self, progress: _Optional[_Union[StudyProgress, _Mapping]] = ..., report: _Optional[_Union[StudyReport, _Mapping]] = ...) -> None: ...

class StudyProgress(_message.Message):
    __slots__ = ("fraction", "stage")
    FRACTION_FIELD_NUMBER: _ClassVar[int]
    STAGE_FIELD_NUMBER: _ClassVar[int]
    fraction: float
    stage: str
    def __init__(self, fraction: _Optional[float] = ..., stage: _Optional[str] = ...) -> None: ...

class StudyReport(_message.Message):
    __slots__ = ("kind", "report_json", "elapsed_seconds", "warnings", "tracking_runs", "prediction_designs", "ltr_points")
    KIND_FIELD_NUMBER: _ClassVar[int]
    REPORT_JSON_FIELD_NUMBER: _ClassVar[int]
    ELAPSED_SECONDS_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    TRACKING_RUNS_FIELD_NUMBER: _ClassVar[int]
    PREDICTION_DESIGNS_FIELD_NUMBER: _ClassVar[int]
    LTR_POINTS_FIELD_NUMBER: _ClassVar[int]
    kind: str
    report_json: str
    elapsed_seconds: float
    warnings: _containers.RepeatedScalarFieldContainer[str]
    tracking_runs: _containers.RepeatedCompositeFieldContainer[TrackingRunSummary]
    prediction_designs: _containers.RepeatedCompositeFieldContainer[PredictionDesignSummary]
    ltr_points: _containers.RepeatedCompositeFieldContainer[LtrPointSummary]
    def __init__(self, kind: _Optional[str] = ..., report_json: _Optional[str] = ..., elapsed_seconds: _Optional[float] = ..., warnings: _Optional[_Iterable[str]] = ..., tracking_runs: _Optional[_Iterable[_Union[TrackingRunSummary, _Mapping]]] = ..., prediction_designs: _Optional[_Iterable[_Union[PredictionDesignSummary, _Mapping]]] = ..., ltr_points: _Optional[_Iterable[_Union[LtrPointSummary, _Mapping]]] = ...) -> None: ...

class TrackingRunSummary(_message.Message):
    __slots__ = ("solver", "rmse", "max_error", "saturated_fraction", "solve_time_p50_us", "solve_time_p99_us", "fallback_steps", "output_violation_max", "output_violation_samples", "rate_excess_commanded_max", "rate_excess_applied_max", "slack_max", "slack_mean", "rmse_seeds", "max_error_seeds", "rmse_advantage", "max_error_advantage")
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    RMSE_FIELD_NUMBER: _ClassVar[int]
    MAX_ERROR_FIELD_NUMBER: _ClassVar[int]
    SATURATED_FRACTION_FIELD_NUMBER: _ClassVar[int]
    SOLVE_TIME_P50_US_FIELD_NUMBER: _ClassVar[int]
    SOLVE_TIME_P99_US_FIELD_NUMBER: _ClassVar[int]
    FALLBACK_STEPS_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_VIOLATION_MAX_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_VIOLATION_SAMPLES_FIELD_NUMBER: _ClassVar[int]
    RATE_EXCESS_COMMANDED_MAX_FIELD_NUMBER: _ClassVar[int]
    RATE_EXCESS_APPLIED_MAX_FIELD_NUMBER: _ClassVar[int]
    SLACK_MAX_FIELD_NUMBER: _ClassVar[int]
    SLACK_MEAN_FIELD_NUMBER: _ClassVar[int]
    RMSE_SEEDS_FIELD_NUMBER: _ClassVar[int]
    MAX_ERROR_SEEDS_FIELD_NUMBER: _ClassVar[int]
    RMSE_ADVANTAGE_FIELD_NUMBER: _ClassVar[int]
    MAX_ERROR_ADVANTAGE_FIELD_NUMBER: _ClassVar[int]
    solver: Solver
    rmse: _containers.RepeatedScalarFieldContainer[float]
    max_error: _containers.RepeatedScalarFieldContainer[float]
    saturated_fraction: _containers.RepeatedScalarFieldContainer[float]
    solve_time_p50_us: float
    solve_time_p99_us: float
    fallback_steps: int
    output_violation_max: _containers.RepeatedScalarFieldContainer[float]
    output_violation_samples: _containers.RepeatedScalarFieldContainer[int]
    rate_excess_commanded_max: _containers.RepeatedScalarFieldContainer[float]
    rate_excess_applied_max: _containers.RepeatedScalarFieldContainer[float]
    slack_max: float
    slack_mean: float
    rmse_seeds: _containers.RepeatedCompositeFieldContainer[SeedInterval]
    max_error_seeds: _containers.RepeatedCompositeFieldContainer[SeedInterval]
    rmse_advantage: _containers.RepeatedCompositeFieldContainer[SeedInterval]
    max_error_advantage: _containers.RepeatedCompositeFieldContainer[SeedInterval]
    def __init__(self, solver: _Optional[_Union[Solver, str]] = ..., rmse: _Optional[_Iterable[float]] = ..., max_error: _Optional[_Iterable[float]] = ..., saturated_fraction: _Optional[_Iterable[float]] = ..., solve_time_p50_us: _Optional[float] = ..., solve_time_p99_us: _Optional[float] = ..., fallback_steps: _Optional[int] = ..., output_violation_max: _Optional[_Iterable[float]] = ..., output_violation_samples: _Optional[_Iterable[int]] = ..., rate_excess_commanded_max: _Optional[_Iterable[float]] = ..., rate_excess_applied_max: _Optional[_Iterable[float]] = ..., slack_max: _Optional[float] = ..., slack_mean: _Optional[float] = ..., rmse_seeds: _Optional[_Iterable[_Union[SeedInterval, _Mapping]]] = ..., max_error_seeds: _Optional[_Iterable[_Union[SeedInterval, _Mapping]]] = ..., rmse_advantage: _Optional[_Iterable[_Union[SeedInterval, _Mapping]]] = ..., max_error_advantage: _Optional[_Iterable[_Union[SeedInterval, _Mapping]]] = ...) -> None: ...

class SeedInterval(_message.Message):
    __slots__ = ("values", "mean", "low", "high")
    VALUES_FIELD_NUMBER: _ClassVar[int]
    MEAN_FIELD_NUMBER: _ClassVar[int]
    LOW_FIELD_NUMBER: _ClassVar[int]
    HIGH_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    mean: float
    low: float
    high: float
    def __init__(self, values: _Optional[_Iterable[float]] = ..., mean: _Optional[float] = ..., low: _Optional[float] = ..., high: _Optional[float] = ...) -> None: ...

class PredictionDesignSummary(_message.Message):
    __slots__ = ("design", "skipped", "position_rmse", "position_rmse_seeds", "advantage")
    DESIGN_FIELD_NUMBER: _ClassVar[int]
    SKIPPED_FIELD_NUMBER: _ClassVar[int]
    POSITION_RMSE_FIELD_NUMBER: _ClassVar[int]
    POSITION_RMSE_SEEDS_FIELD_NUMBER: _ClassVar[int]
    ADVANTAGE_FIELD_NUMBER: _ClassVar[int]
    design: str
    skipped: str
    position_rmse: _containers.RepeatedScalarFieldContainer[float]
    position_rmse_seeds: _containers.RepeatedCompositeFieldContainer[SeedInterval]
    advantage: _containers.RepeatedCompositeFieldContainer[SeedInterval]
    def __init__(self, design: _Optional[str] = ..., skipped: _Optional[str] = ..., position_rmse: _Optional[_Iterable[float]] = ..., position_rmse_seeds: _Optional[_Iterable[_Union[SeedInterval, _Mapping]]] = ..., advantage: _Optional[_Iterable[_Union[SeedInterval, _Mapping]]] = ...) -> None: ...

class LtrPointSummary(_message.Message):
    __slots__ = ("rho", "ltr_error", "loop_error", "structural_bound", "controlled_block_error", "input_sensitivity_peak", "input_disk_gain_margin", "input_disk_phase_margin_deg", "input_complementary_peak", "ltr_error_omega", "structural_bound_omega", "controlled_block_error_omega", "input_sensitivity_peak_omega", "input_disk_margin_omega")
    RHO_FIELD_NUMBER: _ClassVar[int]
    LTR_ERROR_FIELD_NUMBER: _ClassVar[int]
    LOOP_ERROR_FIELD_NUMBER: _ClassVar[int]
    STRUCTURAL_BOUND_FIELD_NUMBER: _ClassVar[int]
    CONTROLLED_BLOCK_ERROR_FIELD_NUMBER: _ClassVar[int]
    INPUT_SENSITIVITY_PEAK_FIELD_NUMBER: _ClassVar[int]
    INPUT_DISK_GAIN_MARGIN_FIELD_NUMBER: _ClassVar[int]
    INPUT_DISK_PHASE_MARGIN_DEG_FIELD_NUMBER: _ClassVar[int]
    INPUT_COMPLEMENTARY_PEAK_FIELD_NUMBER: _ClassVar[int]
    LTR_ERROR_OMEGA_FIELD_NUMBER: _ClassVar[int]
    STRUCTURAL_BOUND_OMEGA_FIELD_NUMBER: _ClassVar[int]
    CONTROLLED_BLOCK_ERROR_OMEGA_FIELD_NUMBER: _ClassVar[int]
    INPUT_SENSITIVITY_PEAK_OMEGA_FIELD_NUMBER: _ClassVar[int]
    INPUT_DISK_MARGIN_OMEGA_FIELD_NUMBER: _ClassVar[int]
    rho: float
    ltr_error: float
    loop_error: float
    structural_bound: float
    controlled_block_error: float
    input_sensitivity_peak: float
    input_disk_gain_margin: float
    input_disk_phase_margin_deg: float
    input_complementary_peak: float
    ltr_error_omega: float
    structural_bound_omega: float
    controlled_block_error_omega: float
    input_sensitivity_peak_omega: float
    input_disk_margin_omega: float
    def __init__(self, rho: _Optional[float] = ..., ltr_error: _Optional[float] = ..., loop_error: _Optional[float] = ..., structural_bound: _Optional[float] = ..., controlled_block_error: _Optional[float] = ..., input_sensitivity_peak: _Optional[float] = ..., input_disk_gain_margin: _Optional[float] = ..., input_disk_phase_margin_deg: _Optional[float] = ..., input_complementary_peak: _Optional[float] = ..., ltr_error_omega: _Optional[float] = ..., structural_bound_omega: _Optional[float] = ..., controlled_block_error_omega: _Optional[float] = ..., input_sensitivity_peak_omega: _Optional[float] = ..., input_disk_margin_omega: _Optional[float] = ...) -> None: ...
