//! The constrained laws in closed loop on the quadrotor (docs/quadrotor.md, illustrative numbers):
//! agreement when the bounds are inactive, KKT conditions of every Clarabel answer over the
//! aggressive waypoint run of the tracking study (true plant, Clarabel in the loop, ±1 bounds
//! binding), agreement with OSQP on every step of it, the fallback path, and the handling of bad
//! per-step inputs.

use crate::qp_support;

use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    ClarabelLaw, ClarabelSettings, ConstrainedQp, InputBounds, Law, LawError, QpForm,
    RegulatorWeights, StepStatus, UnconstrainedLaw,
};
use qp_support::*;

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// A run whose references are small enough that the bounds never bind.
fn gentle(k: usize, horizon: usize) -> Vec<f64> {
    (1..=horizon)
        .flat_map(|i| {
            let t = k + i;
            [
                0.02 * (t >= 5) as u8 as f64,
                -0.015 * (t >= 40) as u8 as f64,
            ]
        })
        .collect()
}

#[test]
fn with_bounds_inactive_all_laws_give_the_same_input() {
    let n_h = 50;
    let qp = quadrotor_qp(n_h, 1e-3);
    let mut unc = UnconstrainedLaw::new(qp.clone(), false);
    let forced = ClarabelSettings {
        shortcut: false,
        ..ClarabelSettings::ipm_only()
    };
    let mut clar_forced = ClarabelLaw::new(qp.clone(), forced).unwrap();
    let mut clar = ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).unwrap();
    #[cfg(feature = "osqp")]
    let mut osqp_forced = ltrmpc::mpc::OsqpLaw::new(
        qp.clone(),
        ltrmpc::mpc::OsqpSettings {
            shortcut: false,
            ..Default::default()
        },
    )
    .unwrap();
    let (ad, bd) = quadrotor_discrete();
    let mut xn = nalgebra::DVector::<f64>::zeros(6);
    let mut u_prev = vec![0.0; 2];
    #[cfg_attr(not(feature = "osqp"), allow(unused_mut))]
    let (mut worst_c, mut worst_o) = (0f64, 0f64);
    let mut solver_iters = 0;
    for k in 0..120 {
        let mut x: Vec<f64> = xn.iter().copied().collect();
        x.extend([0.0, 0.0]);
        let r = gentle(k, n_h);
        let a = unc.step_owned(&x, &u_prev, &r).unwrap();
        assert_eq!(a.info.active_bounds, 0);
        let b = clar.step_owned(&x, &u_prev, &r).unwrap();
        assert!(
            b.info.unconstrained_feasible,
            "step {k}: bounds should be inactive"
        );
        assert_eq!((b.info.status, b.info.iterations), (StepStatus::Optimal, 0));
        // the shortcut and the gains are two routes to the same least-squares first move
        assert!(max_abs_diff(&a.u, &b.u) <= 1e-10, "step {k}");
        let c = clar_forced.step_owned(&x, &u_prev, &r).unwrap();
        assert_eq!(c.info.status, StepStatus::Optimal);
        assert!(!c.info.unconstrained_feasible && c.info.iterations > 0);
        solver_iters += c.info.iterations;
        let d = max_abs_diff(&a.u, &c.u);
        assert!(d <= 1e-6, "step {k}: Clarabel {d:e}");
        worst_c = worst_c.max(d);
        #[cfg(feature = "osqp")]
        {
            let o = osqp_forced.step_owned(&x, &u_prev, &r).unwrap();
            assert_eq!(o.info.status, StepStatus::Optimal);
            let d = max_abs_diff(&a.u, &o.u);
            assert!(d <= 1e-6, "step {k}: OSQP {d:e}");
            worst_o = worst_o.max(d);
        }
        xn = &ad * &xn + &bd * nalgebra::DVector::from_column_slice(&a.u);
        u_prev = a.u;
    }
    assert!(solver_iters > 0);
    println!("bounds inactive: worst |u − u_LS| Clarabel {worst_c:.1e}, OSQP {worst_o:.1e}");
}

/// The paper's controller (docs/quadrotor.md: N = 50, ρ = 1e-3, tracking, filtered estimate, the
/// input-disturbance W1 preset, scheduled B(u(k−1))), tuned without the loop sweep.
fn quadrotor_controller() -> std::sync::Arc<ltrmpc::tuning::TunedController> {
    std::sync::Arc::new(
        ltrmpc::tuning::tune_without_sweep(
            &ltrmpc::quadrotor::plant(),
            &ltrmpc::quadrotor::spec(ltrmpc::tuning::WeightPreset::InputDisturbance),
        )
        .unwrap(),
    )
}

/// The aggressive waypoint run of the tracking study (true plant, the session's observer and
/// scheduled B(u(k−1)), Clarabel in the loop) with the warm active-set stage off, so that every
/// step that misses the shortcut is a Clarabel solve; with the controller that ran it.
pub(crate) fn aggressive_ipm_recording() -> (
    std::sync::Arc<ltrmpc::tuning::TunedController>,
    ltrmpc::study::TrackingParams,
    ltrmpc::qp_sequence::Recording,
) {
    let ctrl = quadrotor_controller();
    let params = ltrmpc::study::TrackingParams::new(
        ltrmpc::sim::quadrotor_truth(),
        ltrmpc::reference::quadrotor_reference(true),
    );
    let rec = ltrmpc::qp_sequence::record_tracking_with(
        std::sync::Arc::clone(&ctrl),
        &params,
        ltrmpc::session::SolverKind::ClarabelQp,
        Some(ClarabelSettings::ipm_only()),
        "ipm",
    )
    .unwrap();
    (ctrl, params, rec)
}

#[test]
#[cfg_attr(not(feature = "osqp"), allow(unused_variables))]
fn aggressive_waypoint_run_every_clarabel_answer_is_a_kkt_point_and_agrees_with_osqp() {
    use ltrmpc::qp_sequence::StepMethod;

    // The closed loop of the tracking study: the true plant (gain mismatch, coupling, wind,
    // noise, saturation), the session's observer and scheduled B(u(k−1)), Clarabel in the loop.
    let (ctrl, _, rec) = aggressive_ipm_recording();
    let seq = &rec.sequence;
    seq.validate().unwrap();
    assert_eq!(seq.n_vars, 100);
    assert_eq!(seq.steps.len(), rec.steps.len());
    let mut worst = ltrmpc::mpc::KktResiduals {
        stationarity: 0.0,
        primal: 0.0,
        complementarity: 0.0,
    };
    let (mut solved, mut polished, mut horizon_active, mut u_at_bound) = (0, 0, 0, 0);
    let mut times = vec![];
    for (k, s) in seq.steps.iter().enumerate() {
        assert_eq!(s.status, StepStatus::Optimal, "step {k}");
        assert_ne!(s.method, StepMethod::Fallback, "step {k}");
        // every answer, the shortcut's included, is a KKT point of its box QP
        let r = seq.kkt_of_step(k).unwrap();
        assert!(r.max() <= 1e-6, "step {k}: {r:?}");
        worst.stationarity = worst.stationarity.max(r.stationarity);
        worst.primal = worst.primal.max(r.primal);
        worst.complementarity = worst.complementarity.max(r.complementarity);
        // u(k) is the first block of the answer
        assert!(
            max_abs_diff(&s.x_ours[..2], &rec.steps[k].u) <= 1e-12,
            "step {k}"
        );
        if s.method == StepMethod::Solver {
            solved += 1;
            polished += s.polished as usize;
            times.push(s.step_time_us);
            assert!(s.solver_time_us.is_some_and(|t| t > 0.0), "step {k}");
        }
        horizon_active += (s.active > 0) as usize;
        u_at_bound += ltrmpc::mpc::InputBounds::unit(2)
            .count_active(&rec.steps[k].u)
            .min(1) as usize;
    }
    let distinct_h = seq.hessians.len();
    // the bounds really bind: most of the run needs the solver, u(k) is often at a bound
    assert!(
        solved >= seq.steps.len() / 2,
        "only {solved} of {} steps needed the QP",
        seq.steps.len()
    );
    assert!(horizon_active >= solved, "{horizon_active} < {solved}");
    assert!(
        u_at_bound >= 100,
        "only {u_at_bound} steps with u(k) at a bound"
    );
    // the scheduled gain changes H during the run
    assert!(distinct_h > 1);
    #[cfg_attr(not(feature = "osqp"), allow(unused_mut))]
    let (mut worst_u, mut worst_w, mut osqp_times) = (0f64, 0f64, Vec::<f64>::new());
    #[cfg(feature = "osqp")]
    {
        // OSQP on the same QPs: its law replays the recorded law inputs (same schedule, same
        // linear term — checked bit for bit), warm-started as in a session.
        use ltrmpc::qp_sequence::{SequenceRecorder, SolverDescription};
        let prep = ltrmpc::session::Prepared::new(std::sync::Arc::clone(&ctrl)).unwrap();
        // OSQP itself (the split stage off), as the recorded interior-point law
        let solver = ltrmpc::mpc::OsqpSettings {
            split: false,
            ..Default::default()
        };
        let mut osqp = ltrmpc::mpc::OsqpLaw::new(prep.qp().clone(), solver).unwrap();
        let mut orec = SequenceRecorder::new(
            prep.qp(),
            SolverDescription {
                name: "osqp".into(),
                crate_version: String::new(),
                settings: serde_json::Value::Null,
                formulation: ltrmpc::mpc::QpVariables::Inputs,
            },
            0.06,
            "replay",
        );
        for (k, st) in rec.steps.iter().enumerate() {
            let o = osqp.step_owned(&st.x, &st.u_prev, &st.reference).unwrap();
            assert_eq!(o.info.status, StepStatus::Optimal, "step {k}");
            orec.push(
                k,
                osqp.qp(),
                &osqp.last_solve().unwrap(),
                &o.info,
                &st.u_prev,
            )
            .unwrap();
            let os = &orec.sequence().steps[k];
            let cs = &seq.steps[k];
            assert_eq!(os.q, cs.q, "step {k}: not the same QP");
            assert_eq!(
                orec.sequence().hessians[os.hessian],
                seq.hessians[cs.hessian],
                "step {k}: not the same H"
            );
            assert_eq!(os.method, cs.method, "step {k}");
            let du = max_abs_diff(&o.u, &st.u);
            assert!(du <= 1e-4, "step {k}: u(k) of OSQP differs by {du:e}");
            worst_u = worst_u.max(du);
            // the whole planned input sequence, too
            let dw = max_abs_diff(&os.x_ours, &cs.x_ours);
            assert!(dw <= 1e-4, "step {k}: OSQP's w differs by {dw:e}");
            worst_w = worst_w.max(dw);
            if os.method == StepMethod::Solver {
                osqp_times.push(o.info.solve_time_us);
            }
        }
    }
    let osqp_note = if cfg!(feature = "osqp") {
        format!(
            "worst OSQP difference |Δu(k)|∞ {worst_u:.1e}, |Δw|∞ {worst_w:.1e}; median QP step \
             OSQP {:.0} µs",
            median(osqp_times)
        )
    } else {
        "OSQP not built (feature osqp)".to_string()
    };
    println!(
        "aggressive waypoint run ({} steps, true plant, Clarabel in the loop): {solved} QP steps \
         ({polished} polished), {horizon_active} steps with a bound active over the horizon, \
         {u_at_bound} with u(k) at a bound, {distinct_h} distinct H; worst box KKT {worst:?}; \
         {osqp_note}; median QP step Clarabel {:.0} µs (test profile, shared machine)",
        seq.steps.len(),
        median(times),
    );
}

#[test]
fn constrained_regulator_is_a_kkt_point_at_every_step() {
    let model = quadrotor_model();
    let (cm, _) = quadrotor_outputs();
    let q = cm.transpose() * &cm;
    let w = RegulatorWeights {
        q: q.clone(),
        r: Mat::identity(2, 2) * 1e-2,
        p: q * 10.0,
    };
    let qp = ConstrainedQp::new(model, QpForm::Regulator(w), 30, InputBounds::unit(2)).unwrap();
    let mut law = ClarabelLaw::new(qp, ClarabelSettings::default()).unwrap();
    let (ad, bd) = quadrotor_discrete();
    let mut xn = nalgebra::DVector::from_column_slice(&[3.0, 0.0, 0.0, -3.0, 0.0, 0.0]);
    let mut u_prev = vec![0.0; 2];
    let mut worst = 0f64;
    let mut solved = 0;
    for k in 0..150 {
        let mut x: Vec<f64> = xn.iter().copied().collect();
        x.extend([0.0, 0.0]);
        let out = law.step_owned(&x, &u_prev, &[]).unwrap();
        assert_eq!(out.info.status, StepStatus::Optimal);
        let r = law
            .qp()
            .kkt_residuals(
                law.decision(),
                law.linear_term(),
                &u_prev,
                law.multipliers(),
            )
            .unwrap();
        assert!(r.max() <= 1e-6, "step {k}: {r:?}");
        worst = worst.max(r.max());
        solved += !out.info.unconstrained_feasible as usize;
        xn = &ad * &xn + &bd * nalgebra::DVector::from_column_slice(&out.u);
        u_prev = out.u;
    }
    assert!(solved >= 5, "the regulator never hit the bounds");
    assert!(xn.amax() < 0.05, "not regulated: {xn}");
    println!("regulator: {solved} QP steps, worst KKT {worst:.1e}");
}

#[test]
fn a_qp_stopped_early_falls_back_to_the_clipped_least_squares_input() {
    let n_h = 50;
    let qp = quadrotor_qp(n_h, 1e-3);
    let one_iter = ClarabelSettings {
        max_iter: 1,
        polish: false,
        split: false,
        ..Default::default()
    };
    let mut law = ClarabelLaw::new(qp.clone(), one_iter).unwrap();
    let mut ls = UnconstrainedLaw::new(qp.clone(), true);
    let x = vec![0.0; 8];
    let u_prev = vec![0.3, -0.2];
    let r = preview(0, n_h);
    let out = law.step_owned(&x, &u_prev, &r).unwrap();
    let want = ls.step_owned(&x, &u_prev, &r).unwrap();
    assert_eq!(out.info.status, StepStatus::Fallback);
    assert_eq!(out.info.iterations, 1);
    assert!(!out.info.unconstrained_feasible);
    assert_eq!(out.u, want.u, "fallback must be the clipped LS first move");
    assert!(qp.bounds().contains(&out.u));
    assert_eq!(out.info.active_bounds, want.info.active_bounds);
    assert!(
        out.info.active_bounds > 0,
        "the LS move of a 4 m step saturates"
    );
    assert!(law.multipliers().iter().all(|v| *v == 0.0));
    // the same law, allowed to iterate, solves the step
    law.update_settings(ClarabelSettings::default()).unwrap();
    let ok = law.step_owned(&x, &u_prev, &r).unwrap();
    assert_eq!(ok.info.status, StepStatus::Optimal);
    assert!(ok.info.iterations > 1);
    // fixed-at-build settings cannot be changed
    assert!(law
        .update_settings(ClarabelSettings {
            formulation: ltrmpc::mpc::QpVariables::Decision,
            ..Default::default()
        })
        .is_err());
    #[cfg(feature = "osqp")]
    {
        use ltrmpc::mpc::{OsqpLaw, OsqpSettings};
        let mut o = OsqpLaw::new(
            qp.clone(),
            OsqpSettings {
                max_iter: 1,
                split: false,
                ..Default::default()
            },
        )
        .unwrap();
        let out = o.step_owned(&x, &u_prev, &r).unwrap();
        assert_eq!(out.info.status, StepStatus::Fallback);
        assert_eq!(out.u, want.u);
    }
}

#[test]
fn non_finite_or_misshaped_inputs_are_errors_never_panics() {
    let n_h = 10;
    let qp = quadrotor_qp(n_h, 1e-3);
    let mut laws: Vec<Box<dyn Law>> = vec![
        Box::new(UnconstrainedLaw::new(qp.clone(), true)),
        Box::new(ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).unwrap()),
    ];
    #[cfg(feature = "osqp")]
    laws.push(Box::new(
        ltrmpc::mpc::OsqpLaw::new(qp.clone(), ltrmpc::mpc::OsqpSettings::default()).unwrap(),
    ));
    let x = vec![0.1; 8];
    let u_prev = vec![0.0; 2];
    let r = preview(0, n_h);
    for law in laws.iter_mut() {
        let mut u = vec![0.0; 2];
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut xb = x.clone();
            xb[3] = bad;
            assert!(matches!(
                law.step(&xb, &u_prev, &r, &mut u),
                Err(LawError::NonFiniteInput { what: "x" })
            ));
            assert!(matches!(
                law.step(&x, &[0.0, bad], &r, &mut u),
                Err(LawError::NonFiniteInput { what: "u_prev" })
            ));
            let mut rb = r.clone();
            rb[7] = bad;
            assert!(matches!(
                law.step(&x, &u_prev, &rb, &mut u),
                Err(LawError::NonFiniteInput { what: "reference" })
            ));
            assert!(law.step(&x, &u_prev, &[bad, 0.0], &mut u).is_err());
        }
        assert!(matches!(
            law.step(&x[..7], &u_prev, &r, &mut u),
            Err(LawError::Length { what: "x", .. })
        ));
        assert!(law.step(&x, &u_prev[..1], &r, &mut u).is_err());
        assert!(matches!(
            law.step(&x, &u_prev, &r[..5], &mut u),
            Err(LawError::Reference { .. })
        ));
        assert!(law.step(&x, &u_prev, &r, &mut [0.0; 3]).is_err());
        // finite but overflowing: a usable input within the bounds, flagged
        let huge = law.step_owned(&[f64::MAX / 2.0; 8], &u_prev, &r).unwrap();
        assert_eq!(huge.info.status, StepStatus::Fallback, "{}", law.name());
        assert!(
            qp.bounds().contains(&huge.u),
            "{}: {:?}",
            law.name(),
            huge.u
        );
        // still usable, with a preview or a held reference of p values
        let a = law.step_owned(&x, &u_prev, &r).unwrap();
        let b = law.step_owned(&x, &u_prev, &reference_at(1)).unwrap();
        assert_eq!(a.u.len(), 2);
        assert!(max_abs_diff(&a.u, &b.u) < 1e-6, "{}", law.name());
        assert!(qp.bounds().contains(&a.u));
    }
}

#[test]
fn settings_and_bounds_are_validated() {
    let qp = quadrotor_qp(5, 1e-3);
    for bad in [
        ClarabelSettings {
            max_iter: 0,
            ..Default::default()
        },
        ClarabelSettings {
            tol_feas: f64::NAN,
            ..Default::default()
        },
        ClarabelSettings {
            tol_gap_rel: -1.0,
            ..Default::default()
        },
        ClarabelSettings {
            direct_solve_method: "no such solver".into(),
            ..Default::default()
        },
    ] {
        assert!(matches!(
            ClarabelLaw::new(qp.clone(), bad),
            Err(LawError::Settings(_))
        ));
    }
    assert!(InputBounds::new(vec![-1.0], vec![1.0, 2.0]).is_err());
    assert!(InputBounds::new(vec![1.0], vec![1.0]).is_err());
    assert!(InputBounds::new(vec![f64::NEG_INFINITY], vec![1.0]).is_err());
    assert!(InputBounds::new(vec![f64::NAN], vec![1.0]).is_err());
    let w = ltrmpc::mpc::TrackingWeights::paper(2, 2, 1e-3).unwrap();
    assert!(matches!(
        ConstrainedQp::new(
            quadrotor_model(),
            QpForm::Tracking(w),
            5,
            InputBounds::unit(3)
        ),
        Err(LawError::Bounds(_))
    ));
    #[cfg(feature = "osqp")]
    {
        use ltrmpc::mpc::{OsqpLaw, OsqpSettings};
        for bad in [
            OsqpSettings {
                max_iter: 0,
                ..Default::default()
            },
            OsqpSettings {
                eps_abs: f64::NAN,
                ..Default::default()
            },
            OsqpSettings {
                eps_abs: 0.0,
                eps_rel: 0.0,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                OsqpLaw::new(qp.clone(), bad),
                Err(LawError::Settings(_))
            ));
        }
    }
}

#[test]
fn per_input_bounds_are_respected() {
    // asymmetric, per-input limits: u_θ in [−0.2, 0.5], u_ψ in [−0.7, 0.3]
    let w = ltrmpc::mpc::TrackingWeights::paper(2, 2, 1e-3).unwrap();
    let bounds = InputBounds::new(vec![-0.2, -0.7], vec![0.5, 0.3]).unwrap();
    let qp = ConstrainedQp::new(quadrotor_model(), QpForm::Tracking(w), 30, bounds).unwrap();
    let mut law = ClarabelLaw::new(qp, ClarabelSettings::default()).unwrap();
    let mut hit = [false; 4];
    simulate(&mut law, 150, |k, rec, law| {
        assert_eq!(rec.info.status, StepStatus::Optimal, "step {k}");
        let b = law.qp().bounds();
        assert!(b.contains(&rec.u));
        // the whole planned input sequence respects the bounds too
        for (i, v) in law.inputs().iter().enumerate() {
            let (l, h) = (b.lower()[i % 2], b.upper()[i % 2]);
            assert!(*v >= l - 1e-9 && *v <= h + 1e-9, "step {k}, entry {i}: {v}");
        }
        for (i, u) in rec.u.iter().enumerate() {
            hit[2 * i] |= (*u - b.lower()[i]).abs() < 1e-9;
            hit[2 * i + 1] |= (*u - b.upper()[i]).abs() < 1e-9;
        }
    });
    assert!(
        hit.iter().all(|h| *h),
        "every bound should bind at some step: {hit:?}"
    );
}

#[test]
fn laws_can_move_between_threads() {
    fn send<T: Send>() {}
    send::<ClarabelLaw>();
    send::<UnconstrainedLaw>();
    send::<ConstrainedQp>();
    #[cfg(feature = "osqp")]
    send::<ltrmpc::mpc::OsqpLaw>();
}

/// The default Clarabel law without the per-input split (so that every scheduled step that misses
/// the shortcut reaches the warm active-set stage; the split has its own tests, `split_qp.rs`).
fn warm_only() -> ClarabelSettings {
    ClarabelSettings {
        split: false,
        ..ClarabelSettings::default()
    }
}

/// The warm active-set stage of the default Clarabel law (the previous step's active set, shifted,
/// polished to an exact KKT point before any Clarabel call) over the aggressive run: every answer
/// it gives is the optimum the interior-point law reaches, it answers most QP steps, and a guess
/// from an unrelated step (the QP steps replayed in a scrambled order) is never accepted wrongly.
#[test]
fn warm_active_set_answers_are_the_interior_point_optima() {
    use ltrmpc::qp_sequence::StepMethod;
    use ltrmpc::session::{Prepared, SolverKind};

    let (ctrl, params, ipm_rec) = aggressive_ipm_recording();
    let qp_steps: Vec<usize> = (0..ipm_rec.steps.len())
        .filter(|&k| ipm_rec.steps[k].solver_called)
        .collect();
    assert!(qp_steps.len() >= 200, "{} QP steps", qp_steps.len());
    let prep = Prepared::new(std::sync::Arc::clone(&ctrl)).unwrap();
    for (order, what) in [(false, "in order"), (true, "scrambled")] {
        let mut idx = qp_steps.clone();
        if order {
            // a fixed scramble: stride through the QP steps so neighbours are far apart
            let n = idx.len();
            idx = (0..n).map(|i| qp_steps[(i * 97) % n]).collect();
            assert_eq!(
                {
                    let mut s = idx.clone();
                    s.sort();
                    s
                },
                qp_steps
            );
        }
        let mut warm = ClarabelLaw::new(prep.qp().clone(), warm_only()).unwrap();
        let mut ipm = ClarabelLaw::new(prep.qp().clone(), ClarabelSettings::ipm_only()).unwrap();
        let (mut hits, mut worst) = (0usize, 0f64);
        let mut u = [0.0; 2];
        let mut v = [0.0; 2];
        for &k in &idx {
            let s = &ipm_rec.steps[k];
            let a = warm.step(&s.x, &s.u_prev, &s.reference, &mut u).unwrap();
            let b = ipm.step(&s.x, &s.u_prev, &s.reference, &mut v).unwrap();
            assert_eq!(a.status, StepStatus::Optimal, "{what}, step {k}");
            assert_eq!(b.status, StepStatus::Optimal, "{what}, step {k}");
            let last = warm.last_solve().unwrap();
            if last.active_set_warm {
                hits += 1;
                assert!(!last.solver_called && a.iterations == 0 && !a.unconstrained_feasible);
            } else {
                assert!(last.solver_called && a.iterations > 0, "{what}, step {k}");
            }
            // the same optimum: the first moves agree, and the interior-point law's first move is
            // the recorded one
            let d = max_abs_diff(&u, &v);
            assert!(d <= 1e-6, "{what}, step {k}: |Δu| = {d:e}");
            assert!(max_abs_diff(&v, &s.u) <= 1e-9, "{what}, step {k}");
            assert!(u.iter().all(|x| x.abs() <= 1.0), "{what}, step {k}: {u:?}");
            worst = worst.max(d);
        }
        println!(
            "warm active set, {what}: {hits} of {} QP steps answered, worst |Δu| {worst:.1e}",
            idx.len()
        );
        if order {
            // unrelated guesses mostly fail (then Clarabel runs); any accepted one was checked
            assert!(hits < idx.len() / 2, "{what}: {hits}");
        } else {
            assert!(
                hits * 4 >= idx.len() * 3,
                "{what}: only {hits} of {}",
                idx.len()
            );
        }
    }
    // the law records the warm answers as their own method, with exact KKT
    let rec = ltrmpc::qp_sequence::record_tracking_with(
        std::sync::Arc::clone(&ctrl),
        &params,
        SolverKind::ClarabelQp,
        Some(warm_only()),
        "warm",
    )
    .unwrap();
    let seq = &rec.sequence;
    let warm_steps = seq
        .steps
        .iter()
        .filter(|s| s.method == StepMethod::ActiveSet)
        .count();
    assert!(warm_steps * 4 >= qp_steps.len() * 3, "{warm_steps}");
    for (k, s) in seq.steps.iter().enumerate() {
        if s.method == StepMethod::ActiveSet {
            assert!(s.solver_time_us.is_none() && s.iterations == 0, "step {k}");
            let r = seq.kkt_of_step(k).unwrap();
            assert!(r.max() <= 1e-9, "step {k}: {r:?}");
        }
    }
}
