//! The studies on the quadrotor (docs/quadrotor.md stand-in numbers): tracking on the nominal plant,
//! prediction per observer design, the ρ sweep, validation and cancellation, and the headline
//! numbers (run with `--nocapture` to see them).

use std::cell::Cell;
use std::sync::{Arc, OnceLock};

use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, MotionLimits, Reference, ReferenceSpec};
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::sim::{quadrotor_truth, TruePlant};
use ltrmpc::study::{
    self, LtrParams, ObserverDesign, PredictionParams, StudyError, TrackingParams,
};
use ltrmpc::tuning::{self, TunedController, WeightPreset};

fn keep_going(_: f64, _: &str) -> bool {
    true
}

fn controller() -> Arc<TunedController> {
    static C: OnceLock<Arc<TunedController>> = OnceLock::new();
    C.get_or_init(|| {
        Arc::new(
            tuning::tune_without_sweep(
                &quadrotor::plant(),
                &quadrotor::spec(WeightPreset::InputDisturbance),
            )
            .expect("quadrotor tunes"),
        )
    })
    .clone()
}

/// The nominal plant as the controller models it: the nominal input-gain tables (the controller
/// schedules B(u(k−1))), no mismatch, coupling, disturbance or noise.
fn nominal_truth() -> TruePlant {
    quadrotor_truth().ideal()
}

#[test]
fn tracking_on_the_nominal_plant_follows_the_normal_reference_closely() {
    let params = TrackingParams::new(nominal_truth(), quadrotor_reference(false));
    let rep = study::tracking(controller(), &params, &keep_going).expect("tracking");
    assert_eq!(rep.runs.len(), 1);
    let run = &rep.runs[0];
    let k = rep.time.len();
    assert_eq!(run.z[0].len(), k);
    assert_eq!(rep.reference[1].len(), k);
    for (i, o) in run.outputs.iter().enumerate() {
        println!(
            "nominal, axis {i}: RMSE {:.5} m, max {:.5} m, IAE {:.5} m·s, overshoot {:.4}, settling {:?} s, {} moves",
            o.rmse,
            o.max_error,
            o.iae,
            o.max_overshoot,
            o.max_settling_time,
            o.moves.len()
        );
        assert!(o.rmse <= 2e-3, "axis {i}: RMSE {}", o.rmse);
        assert!(o.max_error <= 5e-3, "axis {i}: max error {}", o.max_error);
        // the square moves each axis twice (0 → 2 and back)
        assert_eq!(o.moves.len(), 2);
        assert!(o.max_settling_time.is_some(), "axis {i} never settles");
        // final position at the last waypoint (0, 0)
        assert!(run.z[i][k - 1].abs() <= 1e-3);
    }
    for (j, u) in run.inputs.iter().enumerate() {
        assert_eq!(
            u.saturated_fraction, 0.0,
            "input {j} saturates on the normal reference"
        );
        assert!(u.effort > 0.0);
    }
    assert_eq!(run.status.optimal as usize, k);
    assert_eq!(run.solve_time_us.len(), k);
    assert!(run.solve_time.p50 <= run.solve_time.p99 && run.solve_time.p99 <= run.solve_time.max);
    // applied = commanded when nothing saturates
    assert_eq!(run.u_applied, run.u_commanded);
    // the report serialises (the client plots it)
    let json = serde_json::to_string(&rep).expect("serialise");
    let back: study::TrackingReport = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(back.runs[0].outputs.len(), 2);
}

#[test]
fn each_solver_run_sees_the_same_plant_and_noise() {
    let mut params = TrackingParams::new(quadrotor_truth(), quadrotor_reference(false));
    params.solvers = vec![SolverKind::UnconstrainedLs, SolverKind::UnconstrainedLs];
    params.duration = Some(10.0);
    let rep = study::tracking(controller(), &params, &keep_going).unwrap();
    assert_eq!(rep.runs.len(), 2);
    assert_eq!(rep.runs[0].z, rep.runs[1].z);
    assert_eq!(rep.runs[0].u_commanded, rep.runs[1].u_commanded);
    assert_eq!(rep.time.len(), 167);
    assert_eq!(rep.runs[0].solver, "unconstrained_ls");
}

#[test]
fn tracking_metrics_of_a_known_error() {
    // A series reference with one step on x at sample 10: the metrics are recomputed by hand
    // from the returned series.
    let mut truth = nominal_truth();
    truth.x0 = vec![0.0; 6];
    let ctrl = controller();
    let n = 50;
    let mut values = vec![vec![0.0, 0.0]; n];
    for v in values.iter_mut().skip(10) {
        v[0] = 1.0;
    }
    let mut params = TrackingParams::new(truth, ReferenceSpec::Series { values });
    params.preview = false;
    let rep = study::tracking(ctrl, &params, &keep_going).unwrap();
    let o = &rep.runs[0].outputs[0];
    assert_eq!(o.moves.len(), 1);
    assert!((o.moves[0].start_time - 10.0 * 0.06).abs() <= 1e-12);
    assert_eq!((o.moves[0].from, o.moves[0].to), (0.0, 1.0));
    // y has a constant reference: no move, no settling time
    let oy = &rep.runs[0].outputs[1];
    assert!(oy.moves.is_empty() && oy.max_settling_time.is_none());
    // rmse² = mean e²; recompute from the series
    let z = &rep.runs[0].z[0];
    let r = &rep.reference[0];
    let ms: f64 = z.iter().zip(r).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n as f64;
    assert!((o.rmse - ms.sqrt()).abs() <= 1e-12);
    let iae: f64 = z.iter().zip(r).map(|(a, b)| (a - b).abs() * 0.06).sum();
    assert!((o.iae - iae).abs() <= 1e-12);
    let maxe = z
        .iter()
        .zip(r)
        .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
    assert_eq!(o.max_error, maxe);
    // overshoot: the largest excursion beyond 1 after the step, as a fraction of the step
    let os = z[10..].iter().fold(0.0_f64, |m, v| m.max(v - 1.0));
    assert!((o.moves[0].overshoot - os).abs() <= 1e-15);
    // settling: from the reported time on, within 2 % of the step
    if let Some(ts) = o.moves[0].settling_time {
        let k0 = 10 + (ts / 0.06).round() as usize;
        assert!(z[k0..].iter().all(|v| (v - 1.0).abs() <= 0.02));
        if k0 > 10 {
            assert!((z[k0 - 1] - 1.0).abs() > 0.02);
        }
    }
}

#[test]
fn prediction_study_gives_finite_numbers_for_every_design() {
    let mut params = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    params.duration = Some(20.0);
    params.traces = 2;
    let rep = study::prediction(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &params,
        &keep_going,
    )
    .expect("prediction");
    assert_eq!(rep.designs.len(), 6);
    assert_eq!(rep.horizon_steps, vec![10, 25, 50]);
    assert_eq!(rep.position_outputs, vec![0, 2]);
    assert!(rep.instants > 100);
    for d in &rep.designs {
        assert!(d.skipped.is_none(), "{} skipped: {:?}", d.design, d.skipped);
        assert_eq!(d.position_rmse.len(), 3);
        assert!(
            d.position_rmse.iter().all(|v| v.is_finite() && *v > 0.0),
            "{}: {:?}",
            d.design,
            d.position_rmse
        );
        assert!(d.output_rmse.iter().flatten().all(|v| v.is_finite()));
        assert_eq!(d.traces.len(), 2);
        assert_eq!(d.traces[0].predicted[0].len(), 50);
    }
    // the disturbance structures are what the designs say
    let by = |n: &str| rep.designs.iter().find(|d| d.design == n).unwrap();
    assert_eq!(by("kalman_nominal").disturbance_states, 0);
    assert_eq!(by("kalman_input_integrators").disturbance_states, 2);
    serde_json::to_string(&rep).expect("serialise");
}

#[test]
fn prediction_on_the_nominal_plant_is_near_exact_for_the_nominal_kalman_filter() {
    // No noise, disturbance or mismatch, the truth starting away from the zero estimate: after the
    // warm-up the nominal model predicts the truth up to the decayed start-up error. An
    // off-by-one between the known inputs and the predicted outputs would not vanish.
    // a linear truth (no input-gain tables), matched by the unscheduled nominal model
    let mut truth = nominal_truth();
    truth.input_gain.clear();
    truth.x0 = vec![0.3, -0.2, 0.1, -0.4, 0.2, 0.0];
    let mut params = PredictionParams::new(truth, quadrotor_reference(false));
    params.designs = vec![ObserverDesign::Kalman(
        ltrmpc::tuning::DisturbanceModel::None,
    )];
    params.schedule_input_gain = false;
    params.warmup = 10.0;
    params.duration = Some(20.0);
    // noise-free sim: the filter's measurement covariance is floored at 1e-12 by the study
    let rep = study::prediction(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &params,
        &keep_going,
    )
    .unwrap();
    let rmse = &rep.designs[0].position_rmse;
    println!("nominal plant, kalman_nominal position RMSE: {rmse:?}");
    assert!(rmse.iter().all(|v| *v <= 1e-6), "{rmse:?}");
}

#[test]
fn ltr_study_sweeps_rho() {
    let params = LtrParams {
        rhos: vec![1e-2, 1e-4],
        formulation: None,
    };
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.horizon = 10;
    let rep = study::ltr(&quadrotor::plant(), &spec, &params, &keep_going).unwrap();
    assert_eq!(rep.points.len(), 2);
    for p in &rep.points {
        println!(
            "ρ = {:e}: ltr_error {:.4}, loop_error {:.4}",
            p.rho, p.ltr_error, p.loop_error
        );
        assert!(p.ltr_error.is_finite() && p.loop_error.is_finite());
        assert_eq!(p.sweep.omega.len(), p.sweep.sigma_l_afl.len());
        assert_eq!(p.sweep.sigma_l_dfl[0].len(), 4);
    }
    let e = study::ltr(
        &quadrotor::plant(),
        &spec,
        &LtrParams {
            rhos: vec![1e-3, f64::NAN],
            formulation: None,
        },
        &keep_going,
    )
    .unwrap_err();
    assert!(
        matches!(e, StudyError::Invalid(ref f) if f.field == "rhos[1]"),
        "{e}"
    );
}

fn field_of(e: StudyError) -> String {
    match e {
        StudyError::Invalid(f) => f.field,
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn bad_parameters_name_the_field() {
    let ctrl = controller();
    let base = TrackingParams::new(quadrotor_truth(), quadrotor_reference(false));
    let run = |p: &TrackingParams| study::tracking(Arc::clone(&ctrl), p, &keep_going);

    let mut p = base.clone();
    p.duration = Some(-1.0);
    assert_eq!(field_of(run(&p).unwrap_err()), "duration");

    let mut p = base.clone();
    p.reference = ReferenceSpec::Waypoints {
        points: vec![vec![0.0, 0.0], vec![f64::NAN, 1.0]],
        limits: MotionLimits {
            velocity: 1.0,
            acceleration: 1.0,
            jerk: 1.0,
        },
        dwell: 1.0,
    };
    assert_eq!(
        field_of(run(&p).unwrap_err()),
        "reference.waypoints.points[1][0]"
    );

    let mut p = base.clone();
    p.reference = ReferenceSpec::Series {
        values: vec![vec![0.0]; 10],
    };
    assert_eq!(field_of(run(&p).unwrap_err()), "reference");

    let mut p = base.clone();
    p.solvers = vec![];
    assert_eq!(field_of(run(&p).unwrap_err()), "solvers");

    let mut p = base.clone();
    p.truth.noise_std = vec![0.1; 3];
    assert_eq!(field_of(run(&p).unwrap_err()), "truth.noise_std");

    assert_eq!(
        field_of(study::parse_solver("solvers[0]", "simplex").unwrap_err()),
        "solvers[0]"
    );
    // An unsupported solver in this build is refused with its index, before any work.
    for s in [SolverKind::ClarabelQp, SolverKind::OsqpQp] {
        let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepared"));
        if Session::open(prep, s, &[], &[]).is_err() {
            let mut p = base.clone();
            p.solvers = vec![SolverKind::UnconstrainedLs, s];
            p.duration = Some(1.0);
            assert_eq!(field_of(run(&p).unwrap_err()), "solvers[1]");
        }
    }

    // prediction: bad horizon, too short a run
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    let mut pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    pp.horizons = vec![0.6, -3.0];
    assert_eq!(
        field_of(study::prediction(&plant, &spec, &pp, &keep_going).unwrap_err()),
        "horizons[1]"
    );
    let mut pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    pp.horizons = vec![1e300];
    assert_eq!(
        field_of(study::prediction(&plant, &spec, &pp, &keep_going).unwrap_err()),
        "horizons[0]"
    );
    let mut pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    pp.warmup = 1e300;
    assert_eq!(
        field_of(study::prediction(&plant, &spec, &pp, &keep_going).unwrap_err()),
        "duration"
    );
    let mut pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    pp.duration = Some(6.0);
    assert_eq!(
        field_of(study::prediction(&plant, &spec, &pp, &keep_going).unwrap_err()),
        "duration"
    );
}

#[test]
fn cancellation_stops_each_study() {
    let ctrl = controller();
    let params = TrackingParams::new(quadrotor_truth(), quadrotor_reference(false));
    // cancel at once
    let e = study::tracking(Arc::clone(&ctrl), &params, &|_, _| false).unwrap_err();
    assert_eq!(e, StudyError::Cancelled);
    // cancel half-way; the fractions seen were increasing and within [0, 1]
    let last = Cell::new(-1.0_f64);
    let calls = Cell::new(0usize);
    let cb = |f: f64, stage: &str| {
        assert!(
            (0.0..=1.0).contains(&f) && f >= last.get(),
            "{f} after {}",
            last.get()
        );
        assert!(stage.starts_with("tracking"));
        last.set(f);
        calls.set(calls.get() + 1);
        f < 0.5
    };
    let e = study::tracking(Arc::clone(&ctrl), &params, &cb).unwrap_err();
    assert_eq!(e, StudyError::Cancelled);
    assert!(calls.get() > 10 && last.get() >= 0.5 && last.get() < 0.6);

    let pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    let e = study::prediction(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &pp,
        &|f, _| f < 0.3,
    )
    .unwrap_err();
    assert_eq!(e, StudyError::Cancelled);
    let e = study::ltr(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &LtrParams {
            rhos: vec![1e-3],
            formulation: None,
        },
        &|_, _| false,
    )
    .unwrap_err();
    assert_eq!(e, StudyError::Cancelled);
}

/// The headline numbers on the quadrotor defaults (illustrative stand-in model).
#[test]
fn headline_numbers() {
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    for schedule in [true, false] {
        let mut pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
        pp.schedule_input_gain = schedule;
        let rep = study::prediction(&plant, &spec, &pp, &keep_going).unwrap();
        println!(
            "prediction (driver {}, {} instants, B(u) scheduled in the observers: {schedule}, driver saturated {:.3}):",
            rep.driver, rep.instants, rep.driver_saturated_fraction
        );
        println!(
            "  {:<28} {:>9} {:>9} {:>9}",
            "design", "0.6 s", "1.5 s", "3 s"
        );
        for d in &rep.designs {
            match &d.skipped {
                Some(r) => println!("  {:<28} skipped: {r}", d.design),
                None => println!(
                    "  {:<28} {:>9.4} {:>9.4} {:>9.4}",
                    d.design, d.position_rmse[0], d.position_rmse[1], d.position_rmse[2]
                ),
            }
            assert!(d.position_rmse.iter().all(|v| v.is_finite()));
        }
    }
    for preset in [WeightPreset::InputDisturbance, WeightPreset::Inverse] {
        let ctrl = Arc::new(tuning::tune_without_sweep(&plant, &quadrotor::spec(preset)).unwrap());
        for aggressive in [false, true] {
            let mut params =
                TrackingParams::new(quadrotor_truth(), quadrotor_reference(aggressive));
            // 10 s beyond the reference so the last move can settle
            let ref_end = Reference::build(&params.reference, quadrotor::TS)
                .unwrap()
                .duration();
            params.duration = Some(ref_end + 10.0);
            let rep = study::tracking(Arc::clone(&ctrl), &params, &keep_going).unwrap();
            let run = &rep.runs[0];
            println!(
                "tracking {preset:?}, {} reference, unconstrained_ls ({:.1} s): solve p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
                if aggressive { "aggressive" } else { "normal" },
                rep.time.last().unwrap(),
                run.solve_time.p50,
                run.solve_time.p99,
                run.solve_time.max
            );
            for (i, o) in run.outputs.iter().enumerate() {
                println!(
                    "  {}: RMSE {:.4} m, max error {:.4} m, overshoot {:.3}, settling {:?} s",
                    ["x", "y"][i],
                    o.rmse,
                    o.max_error,
                    o.max_overshoot,
                    o.max_settling_time
                );
                for m in &o.moves {
                    println!(
                        "    move {:.1} → {:.1} at {:.2}–{:.2} s: overshoot {:.3}, settling {:?} s",
                        m.from, m.to, m.start_time, m.end_time, m.overshoot, m.settling_time
                    );
                }
            }
            for (j, u) in run.inputs.iter().enumerate() {
                println!(
                    "  {}: saturated {:.3} of the time, excess max {:.3} mean {:.4}, effort {:.3}",
                    ["u_θ", "u_ψ"][j],
                    u.saturated_fraction,
                    u.max_excess,
                    u.mean_excess,
                    u.effort
                );
            }
            assert!(run.outputs.iter().all(|o| o.rmse.is_finite()));
        }
    }
}
