//! The `Study` RPC: conversion and validation of a `StudyRequest` (every error names the field path
//! from the request root, before any numerics), the concurrency limit, and the task that runs a
//! study on the blocking pool and streams its progress and report.
//!
//! Progress goes through a bounded channel with `try_send`: when the client reads slowly, updates
//! are dropped and the study never waits on it. When the client drops the stream (the receiver is
//! gone), or the server's study timeout passes, the progress callback returns `false` and the study
//! stops at its next progress point ([`StudyError::Cancelled`]); its thread then returns and frees
//! its slot.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use tokio::sync::{mpsc, OwnedSemaphorePermit, Semaphore};
use tokio_stream::wrappers::ReceiverStream;
use tonic::Status;

use super::convert::{invalid, matrix};
use super::limits::Limits;
use ltrmpc::lti::Mat;
use ltrmpc::quadrotor;
use ltrmpc::reference::{
    quadrotor_reference, MotionLimits, ReferenceSpec, StepChange, WaypointPath,
};
use ltrmpc::session::SolverKind;
use ltrmpc::sim::{quadrotor_truth, SimError, TruePlant};
use ltrmpc::study::{
    self, LtrParams, LtrReport, ObserverDesign, PredictionParams, PredictionReport, StudyError,
    TrackingParams, TrackingReport,
};
use ltrmpc::tuning::{Formulation, GainTable, ObserverSpec, Plant, TunedController};

/// Bytes a JSON number may take at most (`-2.2250738585072014e-308` and its separator), for the
/// report size estimate.
const BYTES_PER_VALUE: usize = 25;

/// Progress updates buffered for a slow client before further ones are dropped.
const PROGRESS_BUFFER: usize = 16;

/// Least time between two progress updates unless the fraction moved by [`PROGRESS_STEP`] or the
/// stage changed.
const PROGRESS_PERIOD: Duration = Duration::from_millis(100);

/// Fraction a study must advance before the next progress update (within [`PROGRESS_PERIOD`]).
const PROGRESS_STEP: f64 = 0.01;

/// A validated study, ready to run.
#[derive(Debug, Clone)]
pub enum StudyJob {
    /// The `tracking` study of a controller.
    Tracking {
        /// The controller.
        ctrl: Arc<TunedController>,
        /// The parameters.
        params: TrackingParams,
    },
    /// The `prediction` study on the controller's (stored) plant and spec.
    Prediction {
        /// The controller.
        ctrl: Arc<TunedController>,
        /// The parameters.
        params: PredictionParams,
    },
    /// The `ltr` study on the controller's (stored) plant and spec.
    Ltr {
        /// The controller.
        ctrl: Arc<TunedController>,
        /// The parameters.
        params: LtrParams,
    },
}

impl StudyJob {
    /// `tracking`, `prediction` or `ltr`.
    pub fn kind(&self) -> &'static str {
        match self {
            StudyJob::Tracking { .. } => "tracking",
            StudyJob::Prediction { .. } => "prediction",
            StudyJob::Ltr { .. } => "ltr",
        }
    }

    /// Run the study and build its report (without `elapsed_seconds`); `max_report_bytes` bounds
    /// the JSON.
    pub fn run(
        &self,
        progress: study::Progress<'_>,
        max_report_bytes: usize,
    ) -> Result<pb::StudyReport, Status> {
        let kind = self.kind();
        let fail = |e: StudyError| study_status(kind, e);
        let (json, mut report) = match self {
            StudyJob::Tracking { ctrl, params } => {
                let rep = study::tracking(Arc::clone(ctrl), params, progress).map_err(fail)?;
                (to_json(&rep)?, tracking_summary(&rep, &params.solvers))
            }
            StudyJob::Prediction { ctrl, params } => {
                let rep =
                    study::prediction(&ctrl.plant, &ctrl.spec, params, progress).map_err(fail)?;
                (to_json(&rep)?, prediction_summary(&rep))
            }
            StudyJob::Ltr { ctrl, params } => {
                let rep = study::ltr(&ctrl.plant, &ctrl.spec, params, progress).map_err(fail)?;
                (to_json(&rep)?, ltr_summary(&rep))
            }
        };
        if json.len() > max_report_bytes {
            return Err(Status::resource_exhausted(format!(
                "{kind}: the report is {} bytes, over the report limit of {max_report_bytes} bytes; \
                 shorten the study",
                json.len()
            )));
        }
        report.kind = kind.into();
        report.report_json = json;
        Ok(report)
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<String, Status> {
    serde_json::to_string(v).map_err(|e| {
        tracing::error!(error = %e, "study report does not serialise");
        Status::internal(format!("the study report does not serialise: {e}"))
    })
}

/// The gRPC status of a failed study of `kind` (not for [`StudyError::Cancelled`], which the
/// runner handles).
fn study_status(kind: &str, e: StudyError) -> Status {
    match e {
        StudyError::Invalid { field, reason } => {
            if field.starts_with("spec.") || field.starts_with("controller.") {
                // About the stored controller, not a request field.
                Status::failed_precondition(format!(
                    "{kind}: the stored controller's {field}: {reason}"
                ))
            } else {
                let field = match (kind, field.strip_prefix("rhos")) {
                    ("ltr", Some(rest)) => format!("rho{rest}"),
                    _ => field,
                };
                invalid(&format!("{kind}.{field}"), reason)
            }
        }
        StudyError::Cancelled => Status::cancelled(format!("{kind}: the study was cancelled")),
        e @ StudyError::Tuning { .. } if e.is_invalid_argument() => {
            Status::invalid_argument(format!("{kind}: {e}"))
        }
        e => Status::failed_precondition(format!("{kind}: {e}")),
    }
}

fn tracking_summary(rep: &TrackingReport, solvers: &[SolverKind]) -> pb::StudyReport {
    let tracking_runs = rep
        .runs
        .iter()
        .zip(solvers)
        .map(|(run, &s)| pb::TrackingRunSummary {
            solver: solver_pb(s) as i32,
            rmse: run.outputs.iter().map(|o| o.rmse).collect(),
            max_error: run.outputs.iter().map(|o| o.max_error).collect(),
            saturated_fraction: run.inputs.iter().map(|i| i.saturated_fraction).collect(),
            solve_time_p50_us: run.solve_time.p50,
            solve_time_p99_us: run.solve_time.p99,
            fallback_steps: run.status.fallback,
        })
        .collect();
    pb::StudyReport {
        warnings: rep.warnings.clone(),
        tracking_runs,
        ..Default::default()
    }
}

fn prediction_summary(rep: &PredictionReport) -> pb::StudyReport {
    let warnings = rep
        .designs
        .iter()
        .filter_map(|d| {
            d.skipped
                .as_ref()
                .map(|r| format!("design {} skipped: {r}", d.design))
        })
        .collect();
    let prediction_designs = rep
        .designs
        .iter()
        .map(|d| pb::PredictionDesignSummary {
            design: d.design.clone(),
            skipped: d.skipped.clone().unwrap_or_default(),
            position_rmse: d.position_rmse.clone(),
        })
        .collect();
    pb::StudyReport {
        warnings,
        prediction_designs,
        ..Default::default()
    }
}

fn ltr_summary(rep: &LtrReport) -> pb::StudyReport {
    let warnings = rep
        .points
        .iter()
        .flat_map(|p| {
            p.warnings
                .iter()
                .map(move |w| format!("ρ = {:e}: {w}", p.rho))
        })
        .collect();
    let ltr_points = rep
        .points
        .iter()
        .map(|p| pb::LtrPointSummary {
            rho: p.rho,
            ltr_error: p.ltr_error,
            loop_error: p.loop_error,
        })
        .collect();
    pb::StudyReport {
        warnings,
        ltr_points,
        ..Default::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Conversion and validation
// ---------------------------------------------------------------------------------------------

fn solver_pb(s: SolverKind) -> pb::Solver {
    match s {
        SolverKind::UnconstrainedLs => pb::Solver::UnconstrainedLs,
        SolverKind::ClarabelQp => pb::Solver::ClarabelQp,
        SolverKind::OsqpQp => pb::Solver::OsqpQp,
    }
}

fn solver(field: &str, v: i32) -> Result<SolverKind, Status> {
    let s = match pb::Solver::try_from(v) {
        Ok(pb::Solver::Unspecified) => {
            return Err(invalid(
                field,
                "SOLVER_UNSPECIFIED is not a solver: name SOLVER_UNCONSTRAINED_LS, \
                 SOLVER_CLARABEL_QP or SOLVER_OSQP_QP",
            ))
        }
        Ok(pb::Solver::UnconstrainedLs) => SolverKind::UnconstrainedLs,
        Ok(pb::Solver::ClarabelQp) => SolverKind::ClarabelQp,
        Ok(pb::Solver::OsqpQp) => SolverKind::OsqpQp,
        Err(_) => return Err(invalid(field, format!("unknown solver {v}"))),
    };
    if s == SolverKind::OsqpQp && !cfg!(feature = "osqp") {
        return Err(Status::unimplemented(format!(
            "{field}: this server was built without the osqp feature; use SOLVER_CLARABEL_QP"
        )));
    }
    Ok(s)
}

fn design(field: &str, name: &str) -> Result<ObserverDesign, Status> {
    ObserverDesign::all()
        .into_iter()
        .find(|d| d.name() == name)
        .ok_or_else(|| {
            let names: Vec<&str> = ObserverDesign::all().iter().map(|d| d.name()).collect();
            invalid(
                field,
                format!(
                    "unknown observer design {name:?} (expected one of {})",
                    names.join(", ")
                ),
            )
        })
}

fn finite_positive(field: &str, v: f64) -> Result<f64, Status> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be finite and > 0, got {v}")))
    }
}

fn finite_non_negative(field: &str, v: f64) -> Result<f64, Status> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be finite and >= 0, got {v}")))
    }
}

fn finite_vec(field: &str, v: &[f64]) -> Result<(), Status> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(invalid(
            &format!("{field}[{i}]"),
            format!("must be finite, got {}", v[i]),
        )),
        None => Ok(()),
    }
}

fn count_limit(field: &str, got: usize, max: usize, what: &str) -> Result<(), Status> {
    if got > max {
        Err(invalid(
            field,
            format!("{got} {what} exceed the limit of {max}"),
        ))
    } else {
        Ok(())
    }
}

/// Samples of a span of `duration` s at `ts` (`floor(d/Ts) + 1`, as the studies count), checked
/// against the study limit.
fn samples(field: &str, duration: f64, ts: f64, limits: &Limits) -> Result<usize, Status> {
    let k = (duration / ts + 1e-9).floor() + 1.0;
    if !(k.is_finite() && k <= limits.max_study_samples as f64) {
        return Err(invalid(
            field,
            format!(
                "{duration} s at Ts = {ts} s is more than {} samples (the study limit); shorten it",
                limits.max_study_samples
            ),
        ));
    }
    Ok(k as usize)
}

/// The reference's own duration once planned; errors name `field` (e.g. `tracking.reference`).
fn reference(
    field: &str,
    r: Option<&pb::Reference>,
    p: usize,
    ts: f64,
    limits: &Limits,
) -> Result<(ReferenceSpec, f64), Status> {
    use pb::reference::Kind;
    let dim_check = |f: String, got: usize| -> Result<(), Status> {
        if got != p {
            Err(invalid(
                &f,
                format!("has {got} values, the controller has {p} controlled outputs"),
            ))
        } else {
            Ok(())
        }
    };
    let quadrotor_fits = |f: &str| -> Result<(), Status> {
        if p != quadrotor::plant().ncontrolled() {
            Err(invalid(
                f,
                format!(
                    "the quadrotor reference needs {} controlled outputs, the controller has {p}",
                    quadrotor::plant().ncontrolled()
                ),
            ))
        } else {
            Ok(())
        }
    };
    let spec = match r.map(|r| r.kind.as_ref()) {
        None => {
            quadrotor_fits(field).map_err(|_| {
                invalid(
                    field,
                    format!(
                        "required: the default (the quadrotor square) needs 2 controlled outputs, \
                         the controller has {p}"
                    ),
                )
            })?;
            quadrotor_reference(false)
        }
        Some(None) => {
            return Err(invalid(
                field,
                "set one of waypoints, steps, series or quadrotor",
            ))
        }
        Some(Some(Kind::Quadrotor(q))) => {
            quadrotor_fits(&format!("{field}.quadrotor"))?;
            quadrotor_reference(q.aggressive)
        }
        Some(Some(Kind::Waypoints(w))) => {
            let f = format!("{field}.waypoints");
            if let Some(first) = w.points.first() {
                dim_check(format!("{f}.points[0]"), first.values.len())?;
            }
            let l = w
                .limits
                .as_ref()
                .ok_or_else(|| invalid(&format!("{f}.limits"), "required"))?;
            ReferenceSpec::Waypoints {
                points: w.points.iter().map(|r| r.values.clone()).collect(),
                limits: MotionLimits {
                    velocity: l.velocity,
                    acceleration: l.acceleration,
                    jerk: l.jerk,
                },
                dwell: w.dwell,
            }
        }
        Some(Some(Kind::Steps(s))) => {
            let f = format!("{field}.steps");
            if s.initial.is_empty() {
                return Err(invalid(
                    &format!("{f}.initial"),
                    "required: one value per controlled output",
                ));
            }
            dim_check(format!("{f}.initial"), s.initial.len())?;
            finite_vec(&format!("{f}.initial"), &s.initial)?;
            finite_positive(&format!("{f}.duration"), s.duration)?;
            for (i, c) in s.steps.iter().enumerate() {
                finite_non_negative(&format!("{f}.steps[{i}].time"), c.time)?;
                dim_check(format!("{f}.steps[{i}].value"), c.value.len())?;
                finite_vec(&format!("{f}.steps[{i}].value"), &c.value)?;
            }
            ReferenceSpec::Steps {
                initial: s.initial.clone(),
                steps: s
                    .steps
                    .iter()
                    .map(|c| StepChange {
                        time: c.time,
                        value: c.value.clone(),
                    })
                    .collect(),
                duration: s.duration,
            }
        }
        Some(Some(Kind::Series(s))) => {
            let f = format!("{field}.series.values");
            if s.values.is_empty() {
                return Err(invalid(&f, "required: at least one row"));
            }
            count_limit(&f, s.values.len(), limits.max_study_samples, "rows")?;
            for (k, row) in s.values.iter().enumerate() {
                dim_check(format!("{f}[{k}]"), row.values.len())?;
                finite_vec(&format!("{f}[{k}]"), &row.values)?;
            }
            ReferenceSpec::Series {
                values: s.values.iter().map(|r| r.values.clone()).collect(),
            }
        }
    };
    // The duration (planning a waypoint path is cheap and checks the points, limits and dwell).
    let (duration, dfield) = match &spec {
        ReferenceSpec::Waypoints {
            points,
            limits: ml,
            dwell,
        } => {
            let f = match r.and_then(|r| r.kind.as_ref()) {
                Some(pb::reference::Kind::Quadrotor(_)) => format!("{field}.quadrotor"),
                _ if r.is_none() => field.to_string(),
                _ => format!("{field}.waypoints"),
            };
            let path = WaypointPath::plan(points, ml, *dwell, &f)
                .map_err(|e| invalid(&e.field, e.reason))?;
            (path.duration(), f)
        }
        ReferenceSpec::Steps { duration, .. } => (*duration, format!("{field}.steps.duration")),
        ReferenceSpec::Series { values } => (
            values.len().saturating_sub(1) as f64 * ts,
            format!("{field}.series.values"),
        ),
    };
    samples(&dfield, duration, ts, limits)?;
    Ok((spec, duration))
}

fn absent_matrix(m: &Option<pb::Matrix>) -> bool {
    m.as_ref().is_none_or(|m| m.rows == 0 && m.cols == 0)
}

fn dims_fit(field: &str, truth: &TruePlant, plant: &Plant) -> Result<(), Status> {
    let checks = [
        ("b", "inputs", truth.ninputs(), plant.ninputs()),
        (
            "c_meas",
            "measured outputs",
            truth.noutputs(),
            plant.noutputs(),
        ),
        (
            "c_control",
            "controlled outputs",
            truth.ncontrolled(),
            plant.ncontrolled(),
        ),
    ];
    for (f, what, got, want) in checks {
        if got != want {
            return Err(invalid(
                &format!("{field}.{f}"),
                format!("the true plant has {got} {what}, the controller's plant {want}"),
            ));
        }
    }
    Ok(())
}

/// `SimError` fields are `truth.…`; `kind` is the request's study field (`tracking`).
fn sim_status(kind: &str, e: SimError) -> Status {
    match e {
        SimError::Invalid { field, reason } => invalid(&format!("{kind}.{field}"), reason),
        SimError::Numerical(s) => Status::failed_precondition(format!("{kind}.truth: {s}")),
    }
}

fn true_plant(
    kind: &str,
    t: Option<&pb::TruePlant>,
    ctrl: &TunedController,
    limits: &Limits,
) -> Result<TruePlant, Status> {
    let field = format!("{kind}.truth");
    let plant = &ctrl.plant;
    let bounds = &ctrl.spec.bounds;
    let Some(t) = t else {
        let truth = quadrotor_truth();
        dims_fit(&field, &truth, plant).map_err(|_| {
            invalid(
                &field,
                format!(
                    "required: the default (the docs/quadrotor.md true plant, {} inputs, {} measured and \
                     {} controlled outputs) does not fit the controller's plant ({}, {}, {}); \
                     give a true plant or set nominal",
                    truth.ninputs(),
                    truth.noutputs(),
                    truth.ncontrolled(),
                    plant.ninputs(),
                    plant.noutputs(),
                    plant.ncontrolled()
                ),
            )
        })?;
        return Ok(truth);
    };
    let truth = if t.nominal {
        let present = [
            ("a", !absent_matrix(&t.a)),
            ("b", !absent_matrix(&t.b)),
            ("coupling", !absent_matrix(&t.coupling)),
            ("c_meas", !absent_matrix(&t.c_meas)),
            ("c_control", !absent_matrix(&t.c_control)),
            ("input_gain", !t.input_gain.is_empty()),
            ("gain_factor", !t.gain_factor.is_empty()),
            ("disturbance", !t.disturbance.is_empty()),
            ("lower", !t.lower.is_empty()),
            ("upper", !t.upper.is_empty()),
        ];
        if let Some((f, _)) = present.iter().find(|(_, p)| *p) {
            return Err(invalid(
                &format!("{field}.{f}"),
                format!(
                    "must be absent when {field}.nominal is set (the controller's plant is used)"
                ),
            ));
        }
        let (n, m, l) = (plant.nstates(), plant.ninputs(), plant.noutputs());
        TruePlant {
            a: plant.a.clone(),
            b: plant.b.clone(),
            coupling: Mat::zeros(n, m),
            c_meas: plant.c_meas.clone(),
            c_control: plant.c_control.clone(),
            input_gain: plant.input_gain.clone(),
            gain_factor: vec![1.0; m],
            disturbance: vec![0.0; m],
            lower: bounds.lower.clone(),
            upper: bounds.upper.clone(),
            noise_std: if t.noise_std.is_empty() {
                vec![0.0; l]
            } else {
                t.noise_std.clone()
            },
            seed: t.seed,
            x0: t.x0.clone(),
        }
    } else {
        let req = |name: &str, m: &Option<pb::Matrix>| -> Result<Mat, Status> {
            let f = format!("{field}.{name}");
            matrix(&f, m.as_ref(), limits)?
                .ok_or_else(|| invalid(&f, format!("required (or set {field}.nominal)")))
        };
        let a = req("a", &t.a)?;
        let b = req("b", &t.b)?;
        let c_meas = req("c_meas", &t.c_meas)?;
        let (n, m) = (a.nrows(), b.ncols());
        if n > limits.max_states {
            return Err(invalid(
                &format!("{field}.a"),
                format!("{n} states exceed the limit of {}", limits.max_states),
            ));
        }
        let coupling = matrix(&format!("{field}.coupling"), t.coupling.as_ref(), limits)?
            .unwrap_or_else(|| Mat::zeros(n, m));
        let c_control = matrix(&format!("{field}.c_control"), t.c_control.as_ref(), limits)?
            .unwrap_or_else(|| c_meas.clone());
        for (i, g) in t.input_gain.iter().enumerate() {
            if g.abs_input.len() > limits.max_table_points
                || g.relative_gain.len() > limits.max_table_points
            {
                return Err(invalid(
                    &format!("{field}.input_gain[{i}]"),
                    format!("more than {} breakpoints", limits.max_table_points),
                ));
            }
        }
        let or = |v: &[f64], default: &[f64]| {
            if v.is_empty() {
                default.to_vec()
            } else {
                v.to_vec()
            }
        };
        let truth = TruePlant {
            a,
            b,
            coupling,
            c_meas,
            c_control,
            input_gain: t
                .input_gain
                .iter()
                .map(|g| GainTable {
                    abs_input: g.abs_input.clone(),
                    relative_gain: g.relative_gain.clone(),
                })
                .collect(),
            gain_factor: or(&t.gain_factor, &vec![1.0; m]),
            disturbance: or(&t.disturbance, &vec![0.0; m]),
            lower: vec![],
            upper: vec![],
            noise_std: vec![],
            seed: t.seed,
            x0: t.x0.clone(),
        };
        // Inputs and outputs must fit before the defaults taken from the controller apply.
        if truth.b.nrows() == n && truth.c_meas.ncols() == n {
            dims_fit(&field, &truth, plant)?;
        }
        TruePlant {
            lower: or(&t.lower, &bounds.lower),
            upper: or(&t.upper, &bounds.upper),
            noise_std: or(&t.noise_std, &vec![0.0; truth.noutputs()]),
            ..truth
        }
    };
    truth.validate().map_err(|e| sim_status(kind, e))?;
    dims_fit(&field, &truth, plant)?;
    Ok(truth)
}

/// The stored controller cannot serve this study: `FAILED_PRECONDITION` naming the field.
fn precondition(field: &str, reason: impl std::fmt::Display) -> Status {
    Status::failed_precondition(format!("{field}: {reason}"))
}

fn needs_tracking_form(field: &str, ctrl: &TunedController, what: &str) -> Result<(), Status> {
    if ctrl.spec.formulation != Formulation::Tracking {
        return Err(precondition(
            field,
            format!("{what} needs a controller of the tracking formulation; this one is the regulator form"),
        ));
    }
    Ok(())
}

fn study_duration(field: &str, d: Option<f64>) -> Result<Option<f64>, Status> {
    d.map(|d| finite_positive(field, d)).transpose()
}

fn report_fits(field: &str, values: f64, limits: &Limits, advice: &str) -> Result<(), Status> {
    let bytes = values * BYTES_PER_VALUE as f64;
    if bytes > limits.max_report_bytes as f64 {
        return Err(invalid(
            field,
            format!(
                "the report would hold about {values:.0} numbers (up to {:.1} MiB of JSON), over the \
                 report limit of {:.1} MiB; {advice}",
                bytes / (1u64 << 20) as f64,
                limits.max_report_bytes as f64 / (1u64 << 20) as f64
            ),
        ));
    }
    Ok(())
}

fn tracking(
    t: &pb::TrackingStudy,
    ctrl: &Arc<TunedController>,
    limits: &Limits,
) -> Result<StudyJob, Status> {
    let ts = ctrl.spec.sample_time;
    let plant = &ctrl.plant;
    needs_tracking_form("controller_id", ctrl, "the tracking study")?;
    let truth = true_plant("tracking", t.truth.as_ref(), ctrl, limits)?;
    let (reference, ref_duration) = reference(
        "tracking.reference",
        t.reference.as_ref(),
        plant.ncontrolled(),
        ts,
        limits,
    )?;
    count_limit(
        "tracking.solvers",
        t.solvers.len(),
        limits.max_study_solvers,
        "solvers",
    )?;
    let solvers = if t.solvers.is_empty() {
        vec![SolverKind::UnconstrainedLs, SolverKind::ClarabelQp]
    } else {
        t.solvers
            .iter()
            .enumerate()
            .map(|(i, &v)| solver(&format!("tracking.solvers[{i}]"), v))
            .collect::<Result<Vec<_>, _>>()?
    };
    let duration = study_duration("tracking.duration", t.duration)?;
    let steps = samples(
        "tracking.duration",
        duration.unwrap_or(ref_duration),
        ts,
        limits,
    )?;
    let settling_band = finite_positive("tracking.settling_band", t.settling_band.unwrap_or(0.02))?;
    let (p, m) = (plant.ncontrolled() as f64, plant.ninputs() as f64);
    report_fits(
        "tracking.duration",
        steps as f64 * (1.0 + p + solvers.len() as f64 * (p + 2.0 * m + 1.0)),
        limits,
        "shorten the study or compare fewer solvers",
    )?;
    let params = TrackingParams {
        truth,
        reference,
        solvers,
        duration,
        preview: t.preview.unwrap_or(true),
        settling_band,
    };
    Ok(StudyJob::Tracking {
        ctrl: Arc::clone(ctrl),
        params,
    })
}

fn prediction(
    q: &pb::PredictionStudy,
    ctrl: &Arc<TunedController>,
    limits: &Limits,
) -> Result<StudyJob, Status> {
    let ts = ctrl.spec.sample_time;
    let plant = &ctrl.plant;
    needs_tracking_form("controller_id", ctrl, "the prediction study's driving loop")?;
    let truth = true_plant("prediction", q.truth.as_ref(), ctrl, limits)?;
    let (reference, ref_duration) = reference(
        "prediction.reference",
        q.reference.as_ref(),
        plant.ncontrolled(),
        ts,
        limits,
    )?;
    let mut params = PredictionParams::new(truth, reference);
    if let ObserverSpec::Kalman { disturbance, .. } = &ctrl.spec.observer {
        // A Kalman controller has no ω_B for the loop-shaping designs: compare the Kalman
        // baselines, driven by its own design.
        params
            .designs
            .retain(|d| matches!(d, ObserverDesign::Kalman(_)));
        params.driver = ObserverDesign::Kalman(*disturbance);
    }
    count_limit(
        "prediction.designs",
        q.designs.len(),
        limits.max_study_designs,
        "designs",
    )?;
    if !q.designs.is_empty() {
        params.designs = q
            .designs
            .iter()
            .enumerate()
            .map(|(i, d)| design(&format!("prediction.designs[{i}]"), d))
            .collect::<Result<_, _>>()?;
    }
    if !q.driver.is_empty() {
        params.driver = design("prediction.driver", &q.driver)?;
    }
    // The loop-shaping designs take ω_B, ω_I and the γ factor from the stored spec.
    if matches!(ctrl.spec.observer, ObserverSpec::Kalman { .. }) {
        let loop_shaped = |d: &ObserverDesign| matches!(d, ObserverDesign::LoopShaping(_));
        let why = "a loop-shaping design takes ω_B, ω_I and the γ factor from the stored spec, \
                   which is a Kalman spec; tune a loop-shaping controller or name Kalman designs";
        if loop_shaped(&params.driver) {
            return Err(precondition("prediction.driver", why));
        }
        if let Some(i) = params.designs.iter().position(loop_shaped) {
            return Err(precondition(&format!("prediction.designs[{i}]"), why));
        }
    }
    count_limit(
        "prediction.horizons",
        q.horizons.len(),
        limits.max_study_horizons,
        "horizons",
    )?;
    if !q.horizons.is_empty() {
        params.horizons = q.horizons.clone();
    }
    for (i, &h) in params.horizons.iter().enumerate() {
        let f = format!("prediction.horizons[{i}]");
        finite_positive(&f, h)?;
        samples(&f, h, ts, limits)?;
    }
    params.duration = study_duration("prediction.duration", q.duration)?;
    let steps = samples(
        "prediction.duration",
        params.duration.unwrap_or(ref_duration),
        ts,
        limits,
    )?;
    if let Some(w) = q.warmup {
        params.warmup = finite_non_negative("prediction.warmup", w)?;
    }
    if let Some(tau) = q.kalman_disturbance_time {
        params.kalman_disturbance_time =
            finite_positive("prediction.kalman_disturbance_time", tau)?;
    }
    if let Some(s) = q.schedule_input_gain {
        params.schedule_input_gain = s;
    }
    if let Some(tr) = q.traces {
        count_limit(
            "prediction.traces",
            tr as usize,
            limits.max_study_traces,
            "traces",
        )?;
        params.traces = tr as usize;
    }
    // As the study rounds them: whole samples, at least one.
    let h_max = params
        .horizons
        .iter()
        .map(|h| ((h / ts).round() as usize).max(1))
        .max()
        .unwrap_or(1);
    let warm = (params.warmup / ts).ceil();
    if warm + h_max as f64 >= steps as f64 {
        return Err(invalid(
            "prediction.duration",
            format!(
                "{steps} samples leave no instant to score after the {warm}-sample warm-up with a \
                 {h_max}-sample horizon"
            ),
        ));
    }
    let (l, nd) = (plant.noutputs() as f64, params.designs.len() as f64);
    report_fits(
        "prediction.duration",
        steps as f64 * (1.0 + l)
            + nd * params.traces as f64 * (1.0 + 2.0 * l) * h_max as f64
            + nd * params.horizons.len() as f64 * (1.0 + l),
        limits,
        "shorten the study, or ask for fewer traces or designs",
    )?;
    Ok(StudyJob::Prediction {
        ctrl: Arc::clone(ctrl),
        params,
    })
}

fn ltr(q: &pb::LtrStudy, ctrl: &Arc<TunedController>, limits: &Limits) -> Result<StudyJob, Status> {
    if q.rho.is_empty() {
        return Err(invalid("ltr.rho", "required: name at least one ρ"));
    }
    count_limit("ltr.rho", q.rho.len(), limits.max_study_rhos, "values")?;
    for (i, &r) in q.rho.iter().enumerate() {
        if !(r.is_finite() && r >= 0.0) {
            return Err(invalid(
                &format!("ltr.rho[{i}]"),
                format!("ρ must be finite and >= 0, got {r}"),
            ));
        }
    }
    let formulation = match pb::Formulation::try_from(q.formulation) {
        Ok(pb::Formulation::Unspecified) => None,
        Ok(pb::Formulation::Tracking) => Some(Formulation::Tracking),
        Ok(pb::Formulation::Regulator) => Some(Formulation::Regulator),
        Err(_) => {
            return Err(invalid(
                "ltr.formulation",
                format!("unknown value {}", q.formulation),
            ))
        }
    };
    Ok(StudyJob::Ltr {
        ctrl: Arc::clone(ctrl),
        params: LtrParams {
            rhos: q.rho.clone(),
            formulation,
        },
    })
}

/// Convert and check a `StudyRequest` against its controller `ctrl` (already looked up by
/// `controller_id`): shapes, finiteness, ranges, names, size limits and the report size estimate,
/// all before any numerics. `INVALID_ARGUMENT` names the field path; `FAILED_PRECONDITION` when
/// the stored controller cannot serve the study.
pub fn study_request(
    req: &pb::StudyRequest,
    ctrl: &Arc<TunedController>,
    limits: &Limits,
) -> Result<StudyJob, Status> {
    use pb::study_request::Kind;
    match &req.kind {
        None => Err(invalid(
            "kind",
            "required: set one of tracking, prediction or ltr",
        )),
        Some(Kind::Tracking(t)) => tracking(t, ctrl, limits),
        Some(Kind::Prediction(p)) => prediction(p, ctrl, limits),
        Some(Kind::Ltr(l)) => ltr(l, ctrl, limits),
    }
}

// ---------------------------------------------------------------------------------------------
// Running
// ---------------------------------------------------------------------------------------------

/// The concurrency limit of studies: a slot is held by the study's thread until it returns.
#[derive(Debug)]
pub struct Studies {
    slots: Arc<Semaphore>,
    max: usize,
}

impl Studies {
    /// At most `max` studies at once.
    pub fn new(max: usize) -> Self {
        let max = max.min(Semaphore::MAX_PERMITS);
        Self {
            slots: Arc::new(Semaphore::new(max)),
            max,
        }
    }

    /// A slot, or `RESOURCE_EXHAUSTED` when `max` studies run.
    pub fn try_start(&self) -> Result<OwnedSemaphorePermit, Status> {
        Arc::clone(&self.slots).try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!(
                "{} studies are running (the limit); try again when one has finished",
                self.max
            ))
        })
    }

    /// Studies running now (their threads have not returned).
    pub fn running(&self) -> usize {
        self.max - self.slots.available_permits()
    }
}

/// Forwards progress to the client: rate-limited, never blocking, and reporting whether to go on.
struct ProgressSink<'a> {
    tx: &'a mpsc::Sender<Result<pb::StudyUpdate, Status>>,
    stop: &'a AtomicBool,
    deadline: Instant,
    last_fraction: Cell<f64>,
    last_time: Cell<Option<Instant>>,
    last_stage: RefCell<String>,
}

impl<'a> ProgressSink<'a> {
    fn new(
        tx: &'a mpsc::Sender<Result<pb::StudyUpdate, Status>>,
        stop: &'a AtomicBool,
        deadline: Instant,
    ) -> Self {
        Self {
            tx,
            stop,
            deadline,
            last_fraction: Cell::new(-1.0),
            last_time: Cell::new(None),
            last_stage: RefCell::new(String::new()),
        }
    }

    fn update(&self, fraction: f64, stage: &str) -> bool {
        if self.tx.is_closed() || self.stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= self.deadline {
            self.stop.store(true, Ordering::Relaxed);
            return false;
        }
        let stage_changed = *self.last_stage.borrow() != stage;
        let due = match self.last_time.get() {
            None => true,
            Some(t) => {
                now.duration_since(t) >= PROGRESS_PERIOD
                    || fraction >= self.last_fraction.get() + PROGRESS_STEP
                    || (fraction >= 1.0 && self.last_fraction.get() < 1.0)
            }
        };
        if stage_changed || due {
            let msg = pb::StudyUpdate {
                update: Some(pb::study_update::Update::Progress(pb::StudyProgress {
                    fraction,
                    stage: stage.to_string(),
                })),
            };
            // A full buffer (slow client) drops this update; the study goes on.
            if self.tx.try_send(Ok(msg)).is_ok() {
                self.last_fraction.set(fraction);
                self.last_time.set(Some(now));
                stage.clone_into(&mut self.last_stage.borrow_mut());
            }
        }
        true
    }
}

/// Run `job` on the blocking pool holding `slot`, and stream its progress then its report (or an
/// error status). The study stops when the client drops the stream or after `timeout`
/// (`DEADLINE_EXCEEDED`); a panic is `INTERNAL`.
pub fn spawn(
    job: StudyJob,
    slot: OwnedSemaphorePermit,
    timeout: Duration,
    max_report_bytes: usize,
) -> ReceiverStream<Result<pb::StudyUpdate, Status>> {
    let (tx, rx) = mpsc::channel(PROGRESS_BUFFER);
    let started = Instant::now();
    let deadline = started + timeout;
    let stop = Arc::new(AtomicBool::new(false));
    let kind = job.kind();
    let (tx_thread, stop_thread) = (tx.clone(), Arc::clone(&stop));
    let handle = tokio::task::spawn_blocking(move || {
        let _slot = slot; // freed when this thread returns (or unwinds)
        let sink = ProgressSink::new(&tx_thread, &stop_thread, deadline);
        let progress = |f: f64, stage: &str| sink.update(f, stage);
        job.run(&progress, max_report_bytes)
    });
    tokio::spawn(async move {
        let outcome = tokio::select! {
            r = handle => Some(r),
            _ = tokio::time::sleep_until(deadline.into()) => None,
        };
        let sent = match outcome {
            Some(Ok(Ok(mut report))) => {
                report.elapsed_seconds = started.elapsed().as_secs_f64();
                tracing::info!(kind, elapsed_s = report.elapsed_seconds, "study done");
                Ok(pb::StudyUpdate {
                    update: Some(pb::study_update::Update::Report(report)),
                })
            }
            Some(Ok(Err(status))) if status.code() == tonic::Code::Cancelled => {
                if tx.is_closed() {
                    tracing::info!(kind, "study cancelled: the client went away");
                    return;
                }
                Err(deadline_status(kind, timeout))
            }
            Some(Ok(Err(status))) => Err(status),
            Some(Err(e)) => {
                tracing::error!(kind, error = %e, "study panicked");
                Err(Status::internal(format!(
                    "{kind}: internal error while running the study"
                )))
            }
            None => {
                // The thread stops at its next progress point and then frees its slot.
                stop.store(true, Ordering::Relaxed);
                Err(deadline_status(kind, timeout))
            }
        };
        let _ = tx.send(sent).await;
    });
    ReceiverStream::new(rx)
}

fn deadline_status(kind: &str, timeout: Duration) -> Status {
    Status::deadline_exceeded(format!(
        "{kind}: the study ran longer than the server's study timeout of {} s",
        timeout.as_secs_f64()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltrmpc::tuning::{self, WeightPreset};

    fn ctrl() -> Arc<TunedController> {
        Arc::new(
            tuning::tune_without_sweep(
                &quadrotor::plant(),
                &quadrotor::spec(WeightPreset::InputDisturbance),
            )
            .expect("quadrotor tunes"),
        )
    }

    fn tracking_req(t: pb::TrackingStudy) -> pb::StudyRequest {
        pb::StudyRequest {
            controller_id: "x".into(),
            kind: Some(pb::study_request::Kind::Tracking(t)),
        }
    }

    fn err(req: &pb::StudyRequest, c: &Arc<TunedController>) -> Status {
        study_request(req, c, &Limits::default()).expect_err("refused")
    }

    #[test]
    fn defaults_are_the_quadrotor_truth_square_and_two_solvers() {
        let c = ctrl();
        let job = study_request(
            &tracking_req(pb::TrackingStudy::default()),
            &c,
            &Limits::default(),
        )
        .expect("valid");
        let StudyJob::Tracking { params, .. } = job else {
            panic!("tracking job")
        };
        assert_eq!(params.truth, quadrotor_truth());
        assert_eq!(params.reference, quadrotor_reference(false));
        assert_eq!(
            params.solvers,
            vec![SolverKind::UnconstrainedLs, SolverKind::ClarabelQp]
        );
        assert!(params.preview);
        assert_eq!(params.settling_band, 0.02);
        assert_eq!(params.duration, None);
    }

    #[test]
    fn nominal_truth_is_the_controllers_plant() {
        let c = ctrl();
        let t = pb::TrackingStudy {
            truth: Some(pb::TruePlant {
                nominal: true,
                x0: vec![0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
                ..Default::default()
            }),
            ..Default::default()
        };
        let StudyJob::Tracking { params, .. } =
            study_request(&tracking_req(t), &c, &Limits::default()).expect("valid")
        else {
            panic!("tracking job")
        };
        let mut want = quadrotor_truth().ideal();
        want.seed = 0;
        want.x0 = vec![0.1, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(params.truth, want);
        // nominal with a matrix is refused, naming it
        let t = pb::TrackingStudy {
            truth: Some(pb::TruePlant {
                nominal: true,
                gain_factor: vec![1.0, 1.0],
                ..Default::default()
            }),
            ..Default::default()
        };
        let e = err(&tracking_req(t), &c);
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(
            e.message().starts_with("tracking.truth.gain_factor:"),
            "{}",
            e.message()
        );
    }

    #[test]
    fn field_paths_of_bad_parameters() {
        let c = ctrl();
        let cases: Vec<(pb::TrackingStudy, &str)> = vec![
            (
                pb::TrackingStudy {
                    duration: Some(f64::NAN),
                    ..Default::default()
                },
                "tracking.duration:",
            ),
            (
                pb::TrackingStudy {
                    solvers: vec![pb::Solver::UnconstrainedLs as i32, 99],
                    ..Default::default()
                },
                "tracking.solvers[1]:",
            ),
            (
                pb::TrackingStudy {
                    settling_band: Some(0.0),
                    ..Default::default()
                },
                "tracking.settling_band:",
            ),
            (
                pb::TrackingStudy {
                    reference: Some(pb::Reference {
                        kind: Some(pb::reference::Kind::Steps(pb::reference::Steps {
                            initial: vec![0.0, 0.0],
                            steps: vec![pb::reference::StepChange {
                                time: 1.0,
                                value: vec![1.0],
                            }],
                            duration: 5.0,
                        })),
                    }),
                    ..Default::default()
                },
                "tracking.reference.steps.steps[0].value:",
            ),
            (
                pb::TrackingStudy {
                    reference: Some(pb::Reference {
                        kind: Some(pb::reference::Kind::Waypoints(pb::reference::Waypoints {
                            points: vec![
                                pb::Row {
                                    values: vec![0.0, 0.0],
                                },
                                pb::Row {
                                    values: vec![1.0, f64::INFINITY],
                                },
                            ],
                            limits: Some(pb::MotionLimits {
                                velocity: 1.0,
                                acceleration: 1.0,
                                jerk: 1.0,
                            }),
                            dwell: 0.0,
                        })),
                    }),
                    ..Default::default()
                },
                "tracking.reference.waypoints.points[1][1]:",
            ),
            (
                pb::TrackingStudy {
                    truth: Some(pb::TruePlant {
                        a: Some(pb::Matrix {
                            rows: 1,
                            cols: 1,
                            data: vec![0.0],
                        }),
                        b: Some(pb::Matrix {
                            rows: 1,
                            cols: 1,
                            data: vec![1.0],
                        }),
                        c_meas: Some(pb::Matrix {
                            rows: 1,
                            cols: 1,
                            data: vec![1.0],
                        }),
                        ..Default::default()
                    }),
                    ..Default::default()
                },
                "tracking.truth.b:",
            ),
            (
                // 2e6 s at Ts = 0.06 s: over the sample limit
                pb::TrackingStudy {
                    duration: Some(2e6),
                    ..Default::default()
                },
                "tracking.duration:",
            ),
        ];
        for (t, prefix) in cases {
            let e = err(&tracking_req(t), &c);
            assert_eq!(e.code(), tonic::Code::InvalidArgument, "{}", e.message());
            assert!(
                e.message().starts_with(prefix),
                "{} vs {prefix}",
                e.message()
            );
        }
    }

    #[test]
    fn report_estimate_refuses_huge_reports_before_running() {
        let c = ctrl();
        let limits = Limits {
            max_report_bytes: 1 << 20,
            ..Limits::default()
        };
        // the square lasts about 30 s = 500 samples; 8 runs of 3000 s do not fit in 1 MiB
        let t = pb::TrackingStudy {
            solvers: vec![pb::Solver::UnconstrainedLs as i32; 8],
            duration: Some(3000.0),
            ..Default::default()
        };
        let e = study_request(&tracking_req(t), &c, &limits).expect_err("too big");
        assert!(e.message().contains("report limit"), "{}", e.message());
    }

    #[test]
    fn prediction_and_ltr_names() {
        let c = ctrl();
        let pred = |p: pb::PredictionStudy| pb::StudyRequest {
            controller_id: "x".into(),
            kind: Some(pb::study_request::Kind::Prediction(p)),
        };
        let e = err(
            &pred(pb::PredictionStudy {
                designs: vec!["inverse".into(), "custom".into()],
                ..Default::default()
            }),
            &c,
        );
        assert!(
            e.message().starts_with("prediction.designs[1]:"),
            "{}",
            e.message()
        );
        let e = err(
            &pred(pb::PredictionStudy {
                duration: Some(5.0),
                ..Default::default()
            }),
            &c,
        );
        assert!(
            e.message().starts_with("prediction.duration:"),
            "{}",
            e.message()
        );
        let ltr = |rho: Vec<f64>| pb::StudyRequest {
            controller_id: "x".into(),
            kind: Some(pb::study_request::Kind::Ltr(pb::LtrStudy {
                rho,
                formulation: 0,
            })),
        };
        assert!(err(&ltr(vec![]), &c).message().starts_with("ltr.rho:"));
        assert!(err(&ltr(vec![1e-3, -1.0]), &c)
            .message()
            .starts_with("ltr.rho[1]:"));
        // the domain's rhos[i] is renamed to the proto's rho[i]
        let s = study_status(
            "ltr",
            StudyError::Invalid {
                field: "rhos[2]".into(),
                reason: "r".into(),
            },
        );
        assert_eq!(s.message(), "ltr.rho[2]: r");
    }

    #[test]
    fn prediction_on_a_kalman_controller_defaults_to_the_kalman_designs() {
        let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
        spec.observer = ObserverSpec::Kalman {
            process_noise: None,
            measurement_noise: None,
            disturbance: ltrmpc::tuning::DisturbanceModel::InputIntegrators,
        };
        let c = Arc::new(tuning::tune_without_sweep(&quadrotor::plant(), &spec).expect("tunes"));
        let pred = |designs: Vec<String>| pb::StudyRequest {
            controller_id: "x".into(),
            kind: Some(pb::study_request::Kind::Prediction(pb::PredictionStudy {
                designs,
                ..Default::default()
            })),
        };
        let StudyJob::Prediction { params, .. } =
            study_request(&pred(vec![]), &c, &Limits::default()).expect("valid")
        else {
            panic!("prediction job")
        };
        let names: Vec<&str> = params.designs.iter().map(|d| d.name()).collect();
        assert_eq!(
            names,
            [
                "kalman_nominal",
                "kalman_output_integrators",
                "kalman_input_integrators"
            ]
        );
        assert_eq!(params.driver.name(), "kalman_input_integrators");
        let e = err(&pred(vec!["kalman_nominal".into(), "static".into()]), &c);
        assert_eq!(e.code(), tonic::Code::FailedPrecondition);
        assert!(
            e.message().starts_with("prediction.designs[1]:"),
            "{}",
            e.message()
        );
    }

    #[test]
    fn progress_sink_rate_limits_and_cancels() {
        let later = Instant::now() + Duration::from_secs(60);
        let (tx, mut rx) = mpsc::channel(256);
        let stop = AtomicBool::new(false);
        let sink = ProgressSink::new(&tx, &stop, later);
        // 1000 calls 0.1 % apart within far less than 100 ms: about one update per 1 %
        for i in 0..1000 {
            assert!(sink.update(i as f64 / 1000.0, "s"));
        }
        assert!(sink.update(1.0, "s"));
        let mut fractions = Vec::new();
        while let Ok(Ok(u)) = rx.try_recv() {
            match u.update {
                Some(pb::study_update::Update::Progress(p)) => fractions.push(p.fraction),
                other => panic!("{other:?}"),
            }
        }
        assert!((80..=110).contains(&fractions.len()), "{fractions:?}");
        assert!(fractions.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(fractions.last(), Some(&1.0));
        // a full buffer drops updates without blocking, and the study goes on
        let (tx2, mut rx2) = mpsc::channel(1);
        let sink2 = ProgressSink::new(&tx2, &stop, later);
        for i in 0..10 {
            assert!(sink2.update(i as f64 / 10.0, &format!("stage {i}")));
        }
        let mut n = 0;
        while rx2.try_recv().is_ok() {
            n += 1;
        }
        assert_eq!(n, 1);
        // the receiver gone: stop
        drop(rx);
        assert!(!sink.update(0.5, "s"));
        // the stop flag: stop
        let (tx3, _rx3) = mpsc::channel(4);
        let stopped = AtomicBool::new(true);
        assert!(!ProgressSink::new(&tx3, &stopped, later).update(0.0, "s"));
        // past the deadline: stop, and the flag is set
        let fresh = AtomicBool::new(false);
        assert!(!ProgressSink::new(&tx3, &fresh, Instant::now()).update(0.0, "s"));
        assert!(fresh.load(Ordering::Relaxed));
    }

    #[test]
    fn studies_slots() {
        let s = Studies::new(1);
        let a = s.try_start().expect("first");
        assert_eq!(s.running(), 1);
        assert_eq!(
            s.try_start().expect_err("full").code(),
            tonic::Code::ResourceExhausted
        );
        drop(a);
        assert_eq!(s.running(), 0);
        assert!(s.try_start().is_ok());
    }
}
