//! Conversion and validation of a `StudyRequest` into the library's study parameters: shapes,
//! finiteness, ranges, names, size limits and the report size estimate, every error naming the
//! field path from the request root, all before any numerics.

use std::sync::Arc;

use ltrmpc_proto::v1 as pb;
use tonic::Status;

use super::StudyJob;
use crate::service::convert::{invalid, matrix};
use crate::service::limits::Limits;
use ltrmpc::lti::Mat;
use ltrmpc::quadrotor;
use ltrmpc::reference::{
    quadrotor_reference, MotionLimits, ReferenceSpec, StepChange, WaypointPath,
};
use ltrmpc::session::SolverKind;
use ltrmpc::sim::{quadrotor_truth, SimError, TruePlant};
use ltrmpc::study::{LtrParams, ObserverDesign, PredictionParams, TrackingParams};
use ltrmpc::tuning::{Formulation, GainTable, ObserverSpec, Plant, TunedController};

/// Bytes a JSON number may take at most (`-2.2250738585072014e-308` and its separator), for the
/// report size estimate.
const BYTES_PER_VALUE: usize = 25;

fn solver(field: &str, v: i32) -> Result<SolverKind, Status> {
    let s = match pb::Solver::try_from(v) {
        Ok(pb::Solver::Unspecified) => {
            return Err(invalid(
                field,
                "SOLVER_UNSPECIFIED is not a solver: name SOLVER_UNCONSTRAINED_LS, \
                 SOLVER_UNCONSTRAINED_CLIPPED, SOLVER_CLARABEL_QP, SOLVER_DAQP_QP or SOLVER_OSQP_QP",
            ))
        }
        Ok(pb::Solver::UnconstrainedLs) => SolverKind::UnconstrainedLs,
        Ok(pb::Solver::ClarabelQp) => SolverKind::ClarabelQp,
        Ok(pb::Solver::OsqpQp) => SolverKind::OsqpQp,
        Ok(pb::Solver::UnconstrainedClipped) => SolverKind::UnconstrainedClipped,
        Ok(pb::Solver::DaqpQp) => SolverKind::DaqpQp,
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
                    "unknown observer design {:?} (expected one of {})",
                    crate::service::convert::echo(name),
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

/// The seeds of a prediction or tracking study: `seed_count` consecutive seeds from the true
/// plant's, or the explicit `seeds` (all different), at most one of the two, at most
/// `max_study_seeds`; neither = empty (the true plant's own seed, once).
fn seeds(
    kind: &str,
    count: u32,
    list: &[u64],
    truth: &TruePlant,
    limits: &Limits,
) -> Result<Vec<u64>, Status> {
    if count > 0 && !list.is_empty() {
        return Err(invalid(
            &format!("{kind}.seeds"),
            "give either seed_count or seeds, not both",
        ));
    }
    let (field, n) = if count > 0 {
        ("seed_count", count as usize)
    } else {
        ("seeds", list.len())
    };
    count_limit(
        &format!("{kind}.{field}"),
        n,
        limits.max_study_seeds,
        "seeds (each reruns the whole study)",
    )?;
    for (i, s) in list.iter().enumerate() {
        if let Some(j) = list[..i].iter().position(|t| t == s) {
            return Err(invalid(
                &format!("{kind}.seeds[{i}]"),
                format!("repeats seeds[{j}] ({s}): each seed must be different"),
            ));
        }
    }
    Ok(if count > 0 {
        ltrmpc::study::consecutive_seeds(truth.seed, n)
    } else {
        list.to_vec()
    })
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
        SimError::Invalid(e) => crate::service::convert::field_status(kind, e),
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
            lower: bounds.lower().to_vec(),
            upper: bounds.upper().to_vec(),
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
            lower: or(&t.lower, bounds.lower()),
            upper: or(&t.upper, bounds.upper()),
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
    let seeds = seeds("tracking", t.seed_count, &t.seeds, &truth, limits)?;
    let (p, m) = (plant.ncontrolled() as f64, plant.ninputs() as f64);
    // Per run and sample: z, both inputs, the solve time, and with rate or output limits the
    // slack and the two active-limit counts.
    let limit_traces = if ctrl.spec.rate_bounds.is_some() || ctrl.spec.output_bounds.is_some() {
        3.0
    } else {
        0.0
    };
    // With seeds, per run and output five figures over the seeds (each n values and 3 more).
    let seed_figures = if seeds.len() > 1 {
        solvers.len() as f64 * p * 5.0 * (seeds.len() as f64 + 3.0)
    } else {
        0.0
    };
    report_fits(
        "tracking.duration",
        steps as f64 * (1.0 + p + solvers.len() as f64 * (p + 2.0 * m + 1.0 + limit_traces))
            + seed_figures,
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
        seeds,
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
    params.seeds = seeds("prediction", q.seed_count, &q.seeds, &params.truth, limits)?;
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
            + nd * params.horizons.len() as f64 * (1.0 + l)
            + if params.seeds.len() > 1 {
                // with seeds: per design and horizon the RMSE and the advantage over the seeds
                nd * params.horizons.len() as f64 * 2.0 * (params.seeds.len() as f64 + 3.0)
            } else {
                0.0
            },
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
