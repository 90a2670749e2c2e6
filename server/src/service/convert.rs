//! Proto ↔ domain conversion and all request validation of the service, in one place. Every
//! error is `INVALID_ARGUMENT` naming the field path (as in the proto) and the reason.

use ltrmpc_proto::v1 as pb;
use num_complex::Complex64;
use tonic::Status;

use super::limits::Limits;

mod plant;
use ltrmpc::error::FieldError;
use ltrmpc::lti::{Mat, StateSpace};
use ltrmpc::mpc::{
    FirstMoveGains, InputBounds, LimitsOverride, MoveKind, OutputBounds, RateBounds,
};
use ltrmpc::tuning::{
    self, Discretization, DisturbanceModel, EstimateForm, Formulation, GainTable, ObserverSpec,
    Plant, TunedController, TuningSpec, WeightPreset,
};

/// `INVALID_ARGUMENT` for a malformed field, its path placed within the request path `path`
/// (`""` when the domain already names it from the request's top): the one mapping of a
/// [`FieldError`] to a gRPC status.
pub fn field_status(path: &str, e: FieldError) -> Status {
    Status::invalid_argument(e.within(path).to_string())
}

/// Longest request value (characters) echoed in an error message.
pub const ECHO_MAX_CHARS: usize = 64;

/// A request value (an id, a name) as echoed in an error message: longer than
/// [`ECHO_MAX_CHARS`] characters, its first [`ECHO_MAX_CHARS`] and "…", so an error never carries
/// unbounded input back.
pub fn echo(value: &str) -> String {
    match value.char_indices().nth(ECHO_MAX_CHARS) {
        None => value.to_string(),
        Some((cut, _)) => format!("{}…", &value[..cut]),
    }
}

/// `INVALID_ARGUMENT` with `field: reason` (a [`FieldError`] of the service's own checks).
pub fn invalid(field: &str, reason: impl std::fmt::Display) -> Status {
    field_status("", FieldError::new(field, reason.to_string()))
}

/// A proto matrix as a domain matrix; `None` for the 0x0 "absent" matrix.
pub fn matrix(field: &str, m: Option<&pb::Matrix>, limits: &Limits) -> Result<Option<Mat>, Status> {
    let Some(m) = m else { return Ok(None) };
    let (rows, cols) = (m.rows as usize, m.cols as usize);
    if rows == 0 && cols == 0 {
        if !m.data.is_empty() {
            return Err(invalid(
                field,
                format!("0x0 matrix with {} data values", m.data.len()),
            ));
        }
        return Ok(None);
    }
    if rows > limits.max_dimension || cols > limits.max_dimension {
        return Err(invalid(
            field,
            format!(
                "{rows}x{cols} exceeds the size limit of {} rows or columns",
                limits.max_dimension
            ),
        ));
    }
    if rows.checked_mul(cols) != Some(m.data.len()) {
        return Err(invalid(
            field,
            format!(
                "{rows}x{cols} needs {} values, got {}",
                rows.saturating_mul(cols),
                m.data.len()
            ),
        ));
    }
    if let Some(i) = m.data.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            field,
            format!(
                "entry ({}, {}) is {}",
                i / cols.max(1),
                i % cols.max(1),
                m.data[i]
            ),
        ));
    }
    Ok(Some(Mat::from_row_slice(rows, cols, &m.data)))
}

/// A domain matrix as a proto matrix (row-major).
pub fn to_matrix(m: &Mat) -> pb::Matrix {
    let mut data = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            data.push(m[(i, j)]);
        }
    }
    pb::Matrix {
        rows: m.nrows() as u32,
        cols: m.ncols() as u32,
        data,
    }
}

fn to_complex(v: &[Complex64]) -> Vec<pb::Complex> {
    v.iter()
        .map(|c| pb::Complex { re: c.re, im: c.im })
        .collect()
}

fn state_space(field: &str, s: &pb::StateSpace, limits: &Limits) -> Result<StateSpace, Status> {
    let a =
        matrix(&format!("{field}.a"), s.a.as_ref(), limits)?.unwrap_or_else(|| Mat::zeros(0, 0));
    let n = a.nrows();
    if a.ncols() != n {
        return Err(invalid(
            &format!("{field}.a"),
            format!("must be square, got {}x{}", n, a.ncols()),
        ));
    }
    let d = matrix(&format!("{field}.d"), s.d.as_ref(), limits)?;
    let b = matrix(&format!("{field}.b"), s.b.as_ref(), limits)?;
    let c = matrix(&format!("{field}.c"), s.c.as_ref(), limits)?;
    let (p, m) = match (&b, &c, &d) {
        (_, _, Some(d)) => (d.nrows(), d.ncols()),
        (Some(b), Some(c), None) => (c.nrows(), b.ncols()),
        _ => return Err(invalid(field, "needs b and c (or d for a static gain)")),
    };
    let b = b.unwrap_or_else(|| Mat::zeros(n, m));
    let c = c.unwrap_or_else(|| Mat::zeros(p, n));
    let d = d.unwrap_or_else(|| Mat::zeros(p, m));
    StateSpace::ss(a, b, c, d).map_err(|e| invalid(field, e))
}

fn preset(v: i32) -> Result<WeightPreset, Status> {
    match pb::WeightPreset::try_from(v) {
        Ok(pb::WeightPreset::Unspecified) | Ok(pb::WeightPreset::Inverse) => {
            Ok(WeightPreset::Inverse)
        }
        Ok(pb::WeightPreset::InputDisturbance) => Ok(WeightPreset::InputDisturbance),
        Ok(pb::WeightPreset::Static) => Ok(WeightPreset::Static),
        Ok(pb::WeightPreset::Custom) => Ok(WeightPreset::Custom),
        Err(_) => Err(invalid(
            "spec.observer.loop_shaping.preset",
            format!("unknown value {v}"),
        )),
    }
}

/// Rate limits of a request for `m` inputs (`field` their path): both lists empty = every input
/// unbounded.
fn rate_limits(field: &str, r: &pb::InputRateBounds, m: usize) -> Result<RateBounds, Status> {
    let (lower, upper) = if r.lower.is_empty() && r.upper.is_empty() {
        (vec![f64::NEG_INFINITY; m], vec![f64::INFINITY; m])
    } else {
        (r.lower.clone(), r.upper.clone())
    };
    tuning::rate_bounds(field, lower, upper, m).map_err(|e| field_status("", e))
}

/// Output limits of a request for `p` controlled outputs and horizon `horizon` (`field` their
/// path): both limit lists empty = every output unbounded, `soft_weight` empty = all hard.
fn output_limits(
    field: &str,
    o: &pb::OutputBounds,
    p: usize,
    horizon: usize,
) -> Result<OutputBounds, Status> {
    let (lower, upper) = if o.lower.is_empty() && o.upper.is_empty() {
        (vec![f64::NEG_INFINITY; p], vec![f64::INFINITY; p])
    } else {
        (o.lower.clone(), o.upper.clone())
    };
    let window = (o.first_step as usize, o.last_step as usize);
    tuning::output_bounds(
        field,
        lower,
        upper,
        o.soft_weight.clone(),
        window,
        p,
        horizon,
    )
    .map_err(|e| field_status("", e))
}

/// The limits of one step (`StepRequest.bounds`) for `ctrl`: each part given is checked by the
/// tuning rules (errors name `bounds.input`, `bounds.rate`, `bounds.output`); an input part with
/// both lists empty is no override. `None` when nothing is overridden. Whether the parts fit the
/// controller's tuned limits is the session's check.
pub fn step_limits(
    b: &pb::StepBounds,
    ctrl: &TunedController,
) -> Result<Option<LimitsOverride>, Status> {
    let (m, p, horizon) = (
        ctrl.plant.b.ncols(),
        ctrl.plant.c_control.nrows(),
        ctrl.spec.horizon,
    );
    let input = match &b.input {
        Some(ib) if !(ib.lower.is_empty() && ib.upper.is_empty()) => Some(
            tuning::input_bounds_at("bounds.input", ib.lower.clone(), ib.upper.clone(), m)
                .map_err(|e| field_status("", e))?,
        ),
        _ => None,
    };
    let rate = b
        .rate
        .as_ref()
        .map(|r| rate_limits("bounds.rate", r, m))
        .transpose()?;
    let output = b
        .output
        .as_ref()
        .map(|o| output_limits("bounds.output", o, p, horizon))
        .transpose()?;
    let o = LimitsOverride {
        input,
        rate,
        output,
    };
    Ok((!o.is_empty()).then_some(o))
}

/// Convert and check a `TuneRequest` (shapes, finiteness, size limits, ranges).
pub fn tune_request(req: &pb::TuneRequest, limits: &Limits) -> Result<(Plant, TuningSpec), Status> {
    let plant_pb = req
        .plant
        .as_ref()
        .ok_or_else(|| invalid("plant", "required"))?;
    let model = plant::model(plant_pb, limits)?;
    let (a, b, c, f) = (model.a, model.b, model.c, model.field);
    let n = a.nrows();
    let m = b.ncols();
    let c_meas = match matrix(
        "plant.measured_output",
        plant_pb.measured_output.as_ref(),
        limits,
    )? {
        Some(cm) => cm,
        None => c.clone().ok_or_else(|| {
            invalid(
                &format!("{f}.c"),
                "required when plant.measured_output is absent",
            )
        })?,
    };
    let field_cm = if plant_pb
        .measured_output
        .as_ref()
        .is_some_and(|m| m.rows > 0)
    {
        "plant.measured_output".to_string()
    } else {
        format!("{f}.c")
    };
    if c_meas.ncols() != n {
        return Err(invalid(
            &field_cm,
            format!(
                "must have {n} columns (one per state), got {}",
                c_meas.ncols()
            ),
        ));
    }
    if c_meas.nrows() > limits.max_outputs {
        return Err(invalid(
            &field_cm,
            format!(
                "{} outputs exceed the limit of {}",
                c_meas.nrows(),
                limits.max_outputs
            ),
        ));
    }
    let c_control = matrix(
        "plant.controlled_output",
        plant_pb.controlled_output.as_ref(),
        limits,
    )?
    .unwrap_or_else(|| c_meas.clone());
    if c_control.ncols() != n {
        return Err(invalid(
            "plant.controlled_output",
            format!("must have {n} columns, got {}", c_control.ncols()),
        ));
    }
    if c_control.nrows() > limits.max_outputs {
        return Err(invalid(
            "plant.controlled_output",
            format!(
                "{} outputs exceed the limit of {}",
                c_control.nrows(),
                limits.max_outputs
            ),
        ));
    }
    let mut input_gain = Vec::with_capacity(plant_pb.input_gain.len());
    for (i, t) in plant_pb.input_gain.iter().enumerate() {
        if t.abs_input.len() > limits.max_table_points
            || t.relative_gain.len() > limits.max_table_points
        {
            return Err(invalid(
                &format!("plant.input_gain[{i}]"),
                format!("more than {} breakpoints", limits.max_table_points),
            ));
        }
        input_gain.push(GainTable {
            abs_input: t.abs_input.clone(),
            relative_gain: t.relative_gain.clone(),
        });
    }
    let plant = Plant {
        a,
        b,
        c_meas,
        c_control,
        input_gain,
    };

    let spec_pb = req
        .spec
        .as_ref()
        .ok_or_else(|| invalid("spec", "required"))?;
    if spec_pb.horizon as usize > limits.max_horizon {
        return Err(invalid(
            "spec.horizon",
            format!(
                "N = {} exceeds the limit of {}",
                spec_pb.horizon, limits.max_horizon
            ),
        ));
    }
    let decisions = (spec_pb.horizon as usize).saturating_mul(m);
    if decisions > limits.max_decision_variables {
        return Err(invalid(
            "spec.horizon",
            format!(
                "N·m = {} × {m} = {decisions} decision variables exceed the limit of {}",
                spec_pb.horizon, limits.max_decision_variables
            ),
        ));
    }
    let observer_pb = spec_pb
        .observer
        .as_ref()
        .and_then(|o| o.design.as_ref())
        .ok_or_else(|| invalid("spec.observer", "required: loop_shaping or kalman"))?;
    let observer = match observer_pb {
        pb::observer_design::Design::LoopShaping(ls) => {
            let preset = preset(ls.preset)?;
            let weight = |field: &str, w: &Option<pb::StateSpace>| match (w, preset) {
                (Some(w), WeightPreset::Custom) => {
                    let w = state_space(field, w, limits)?;
                    if w.nstates() > limits.max_states {
                        return Err(invalid(field, "too many states"));
                    }
                    Ok(Some(Box::new(w)))
                }
                _ => Ok(None),
            };
            let w1 = weight("spec.observer.loop_shaping.w1", &ls.w1)?;
            let input_weight = weight("spec.observer.loop_shaping.input_weight", &ls.input_weight)?;
            let integral_bandwidth = if ls.integral_bandwidth == 0.0 {
                0.5 * ls.bandwidth
            } else {
                ls.integral_bandwidth
            };
            let gamma_factor = if ls.gamma_factor == 0.0 {
                1.1
            } else {
                ls.gamma_factor
            };
            ObserverSpec::LoopShaping {
                bandwidth: ls.bandwidth,
                preset,
                integral_bandwidth,
                gamma_factor,
                w1,
                input_weight,
                w2: None,
            }
        }
        pb::observer_design::Design::Kalman(k) => {
            let disturbance = match pb::DisturbanceModel::try_from(k.disturbance) {
                Ok(pb::DisturbanceModel::Unspecified) | Ok(pb::DisturbanceModel::None) => {
                    DisturbanceModel::None
                }
                Ok(pb::DisturbanceModel::OutputIntegrators) => DisturbanceModel::OutputIntegrators,
                Ok(pb::DisturbanceModel::InputIntegrators) => DisturbanceModel::InputIntegrators,
                Err(_) => {
                    return Err(invalid(
                        "spec.observer.kalman.disturbance",
                        format!("unknown value {}", k.disturbance),
                    ))
                }
            };
            ObserverSpec::Kalman {
                process_noise: matrix(
                    "spec.observer.kalman.process_noise",
                    k.process_noise.as_ref(),
                    limits,
                )?,
                measurement_noise: matrix(
                    "spec.observer.kalman.measurement_noise",
                    k.measurement_noise.as_ref(),
                    limits,
                )?,
                disturbance,
            }
        }
    };
    let discretization = match pb::Discretization::try_from(spec_pb.discretization) {
        Ok(pb::Discretization::Unspecified) | Ok(pb::Discretization::Zoh) => Discretization::Zoh,
        Ok(pb::Discretization::Tustin) => Discretization::Tustin,
        Ok(pb::Discretization::TustinPrewarp) => Discretization::TustinPrewarp,
        Err(_) => {
            return Err(invalid(
                "spec.discretization",
                format!("unknown value {}", spec_pb.discretization),
            ))
        }
    };
    let formulation = match pb::Formulation::try_from(spec_pb.formulation) {
        Ok(pb::Formulation::Unspecified) | Ok(pb::Formulation::Tracking) => Formulation::Tracking,
        Ok(pb::Formulation::Regulator) => Formulation::Regulator,
        Err(_) => {
            return Err(invalid(
                "spec.formulation",
                format!("unknown value {}", spec_pb.formulation),
            ))
        }
    };
    let estimate = match pb::EstimateForm::try_from(spec_pb.estimate) {
        Ok(pb::EstimateForm::Unspecified) | Ok(pb::EstimateForm::Filtered) => {
            EstimateForm::Filtered
        }
        Ok(pb::EstimateForm::Predicted) => EstimateForm::Predicted,
        Err(_) => {
            return Err(invalid(
                "spec.estimate",
                format!("unknown value {}", spec_pb.estimate),
            ))
        }
    };
    let bounds = match &spec_pb.bounds {
        Some(bd) if !(bd.lower.is_empty() && bd.upper.is_empty()) => {
            tuning::input_bounds(bd.lower.clone(), bd.upper.clone(), m)
                .map_err(|e| field_status("spec", e))?
        }
        _ => InputBounds::unit(m),
    };
    let rate_bounds = spec_pb
        .rate_bounds
        .as_ref()
        .map(|r| rate_limits("spec.rate_bounds", r, m))
        .transpose()?;
    let horizon = spec_pb.horizon as usize;
    let output_bounds = match &spec_pb.output_bounds {
        // the window is checked against N, so N first (as `tuning::validate` does)
        Some(_) if horizon == 0 => return Err(invalid("spec.horizon", "N must be at least 1")),
        Some(o) => Some(output_limits(
            "spec.output_bounds",
            o,
            plant.c_control.nrows(),
            horizon,
        )?),
        None => None,
    };
    let spec = TuningSpec {
        sample_time: spec_pb.sample_time,
        horizon,
        rho: spec_pb.rho,
        observer,
        discretization,
        formulation,
        estimate,
        bounds,
        rate_bounds,
        output_bounds,
    };
    tuning::validate(&plant, &spec).map_err(|e| field_status("", e))?;
    Ok((plant, spec))
}

/// The unconstrained first move with the nominal B as `u(k) = state·x̂(k|k) + previous_input·u(k−1)
/// + reference·[r(k+1); …; r(k+N)]`: tracking `u(k) = u(k−1) + Δu(0)` (previous_input = I + G_u),
/// regulator `u(k) = u(0)` (previous_input = 0, reference m×0).
fn first_move(g: &FirstMoveGains) -> pb::FirstMoveGains {
    let m = g.ninputs();
    let previous_input = match g.kind() {
        MoveKind::Increment => Mat::identity(m, m) + g.g_u(),
        MoveKind::Input => Mat::zeros(m, m),
    };
    pb::FirstMoveGains {
        state: Some(to_matrix(g.g_x())),
        previous_input: Some(to_matrix(&previous_input)),
        // m×0 in the regulator form
        reference: Some(to_matrix(g.g_r())),
    }
}

/// Most `projection` entries `scheduled_first_move` exports (2 MiB of doubles over all inputs),
/// so a `TuneResponse` stays under the 4 MiB a stock gRPC client accepts.
const MAX_SCHEDULED_ENTRIES: usize = 1 << 18;

/// The scheduled unconstrained law of a plant with gain tables whose Hessian splits by input
/// (`None` otherwise, or beyond [`MAX_SCHEDULED_ENTRIES`]): the normalised tables and each
/// input's block.
fn scheduled_first_move(ctrl: &TunedController) -> Option<pb::ScheduledFirstMove> {
    let blocks = ctrl.input_blocks()?;
    let entries: usize = blocks.iter().map(|b| b.projection.len()).sum();
    if entries > MAX_SCHEDULED_ENTRIES {
        return None;
    }
    // the tuned plant's tables were validated; a refusal here means no export, not a panic
    let schedule = ctrl.gain_schedule().ok()??;
    Some(pb::ScheduledFirstMove {
        input_gain: schedule
            .tables()
            .iter()
            .map(|(bp, val)| pb::InputGainTable {
                abs_input: bp.clone(),
                relative_gain: val.clone(),
            })
            .collect(),
        inputs: blocks
            .into_iter()
            .map(|b| pb::InputBlock {
                ridge: b.ridge,
                eigenvalues: b.eigenvalues,
                first_row: b.first_row,
                projection: Some(to_matrix(&b.projection)),
            })
            .collect(),
    })
}

/// The `TuneResponse` of a tuned controller.
pub fn tune_response(id: &str, ctrl: &TunedController) -> pb::TuneResponse {
    let obs = &ctrl.observer;
    let d = &ctrl.diagnostics;
    pb::TuneResponse {
        controller_id: id.to_string(),
        controller: Some(pb::Controller {
            sample_time: obs.ts,
            horizon: ctrl.spec.horizon as u32,
            a_nk: Some(to_matrix(&obs.a_nk)),
            b_nk: Some(to_matrix(&obs.b_nk)),
            c_meas: Some(to_matrix(&obs.c_meas)),
            c_control: Some(to_matrix(&ctrl.plant.c_control)),
            a_dk: Some(to_matrix(&obs.a_dk)),
            x_k: Some(to_matrix(&obs.x_k)),
            l_nk: Some(to_matrix(&obs.l_nk)),
            l_dk: Some(to_matrix(&obs.l_dk)),
            filter_gain: Some(to_matrix(&obs.filter_gain)),
            q: Some(to_matrix(&ctrl.q)),
            r: Some(to_matrix(&ctrl.r)),
            p: Some(to_matrix(&ctrl.p)),
            first_move: Some(first_move(ctrl.law.gains())),
            estimate: match ctrl.spec.estimate {
                EstimateForm::Filtered => pb::EstimateForm::Filtered,
                EstimateForm::Predicted => pb::EstimateForm::Predicted,
            } as i32,
            c_dk: Some(to_matrix(&obs.c_dk)),
            scheduled_first_move: scheduled_first_move(ctrl),
        }),
        diagnostics: Some(pb::Diagnostics {
            gamma_min: d.gamma_min,
            gamma: d.gamma,
            ltr_error: d.sweep.as_ref().map(|s| s.ltr_error).unwrap_or(0.0),
            dfl_discretization_error: d.dfl_discretization_error,
            observer_poles: to_complex(&d.observer_poles),
            closed_loop_poles: to_complex(&d.closed_loop_poles),
            warnings: d.warnings.clone(),
        }),
    }
}
