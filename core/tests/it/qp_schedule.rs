//! Scheduled input gain (METHOD §4, Sec. 4.2): each step predicts with
//! `B(u(k−1)) = B_nk · diag(k_i(|u_i(k−1)|)/k_i(0))`. Checked against laws rebuilt from scratch
//! for that `B`, over an aggressive quadrotor run with the docs/quadrotor.md gain table.

use crate::qp_support;

use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    ClarabelLaw, ClarabelSettings, Condensed, ConstrainedQp, GainSchedule, InputBounds, Law,
    LawError, QpForm, RegulatorWeights, StepStatus, TrackingWeights, UnconstrainedLaw,
};
use qp_support::*;

/// The docs/quadrotor.md table, the same for both inputs.
pub(crate) fn quadrotor_schedule() -> GainSchedule {
    GainSchedule::uniform(
        2,
        vec![0.0, 0.25, 0.5, 0.75, 1.0],
        vec![1.0, 0.9125, 0.825, 0.7375, 0.65],
    )
    .unwrap()
}

/// A law's problem rebuilt from scratch for `B_nk · diag(factors)` (no schedule).
fn fresh_qp(n_h: usize, factors: &[f64]) -> ConstrainedQp {
    let model = quadrotor_model();
    let b = GainSchedule::scaled_input_matrix(model.b_nk(), factors).unwrap();
    let scheduled = model.with_input_matrix(b).unwrap();
    let w = TrackingWeights::paper(2, 2, 1e-3).unwrap();
    ConstrainedQp::new(scheduled, QpForm::Tracking(w), n_h, InputBounds::unit(2)).unwrap()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn scheduled_laws_predict_with_the_previous_inputs_gain() {
    let n_h = 30;
    let schedule = quadrotor_schedule();
    let qp = quadrotor_qp(n_h, 1e-3)
        .with_schedule(schedule.clone())
        .unwrap();
    // the rebuild route (the split's own route: split_qp.rs)
    let rebuild = ClarabelSettings {
        split: false,
        ..ClarabelSettings::default()
    };
    let mut clar = ClarabelLaw::new(qp.clone(), rebuild).unwrap();
    let mut unc = UnconstrainedLaw::new(qp.clone(), true);
    let (mut worst_c, mut worst_u, mut rebuilt, mut constrained) = (0f64, 0f64, 0, 0);
    let mut min_factor = 1f64;
    simulate(&mut clar, 150, |k, rec, law| {
        let mut f = [0.0; 2];
        schedule.factors(&rec.u_prev, &mut f).unwrap();
        min_factor = min_factor.min(f[0]).min(f[1]);
        // the law's data were built for B(u(k−1))
        assert_eq!(law.qp().factors(), &f, "step {k}");
        if k == 0 {
            assert!(
                !rec.info.rebuilt,
                "u(−1) = 0: the nominal data are already right"
            );
        }
        rebuilt += rec.info.rebuilt as usize;
        constrained += !rec.info.unconstrained_feasible as usize;
        assert_eq!(rec.info.status, StepStatus::Optimal);
        // against a law built from scratch for that B
        let mut fresh = ClarabelLaw::new(fresh_qp(n_h, &f), ClarabelSettings::default()).unwrap();
        let want = fresh
            .step_owned(&rec.x, &rec.u_prev, &rec.reference)
            .unwrap();
        let d = max_abs_diff(&rec.u, &want.u);
        assert!(d <= 1e-9, "step {k}: scheduled Clarabel differs by {d:e}");
        worst_c = worst_c.max(d);
        let (h, hf) = (law.qp().hessian(), fresh.qp().hessian());
        let dh = (h - hf).amax() / hf.amax();
        assert!(
            dh <= 1e-13,
            "step {k}: H differs from the rebuilt one by {dh:e} (relative)"
        );
        // the unconstrained law too
        let got = unc.step_owned(&rec.x, &rec.u_prev, &rec.reference).unwrap();
        let mut fresh_u = UnconstrainedLaw::new(fresh_qp(n_h, &f), true);
        let want_u = fresh_u
            .step_owned(&rec.x, &rec.u_prev, &rec.reference)
            .unwrap();
        let d = max_abs_diff(&got.u, &want_u.u);
        assert!(d <= 1e-9, "step {k}: scheduled LS law differs by {d:e}");
        worst_u = worst_u.max(d);
    });
    // rebuilt whenever |u(k−1)| moved inside the table; skipped while saturated (constant gain)
    assert!((40..150).contains(&rebuilt), "{rebuilt} rebuilds");
    assert!(constrained > 30, "the bounds should bind");
    assert!(
        min_factor <= 0.66,
        "the run should reach saturation (factor {min_factor})"
    );
    // the P update path was used, never a re-creation (the pattern is scale-invariant)
    assert_eq!(clar.recreated(), 0);
    // every rebuild rescaled the nominal problem (κ(H) ≈ 3e5 here: no QR re-condensation)
    assert_eq!(clar.qp().rebuild_counts(), (rebuilt as u64, 0));
    println!(
        "scheduled: {rebuilt} rebuilds, {constrained} QP steps, worst vs rebuilt-from-scratch: \
         Clarabel {worst_c:.1e}, LS {worst_u:.1e}, smallest factor {min_factor}"
    );
}

#[test]
fn unchanged_gain_skips_the_rebuild() {
    let n_h = 10;
    let qp = quadrotor_qp(n_h, 1e-3)
        .with_schedule(quadrotor_schedule())
        .unwrap();
    let rebuild = ClarabelSettings {
        split: false,
        ..ClarabelSettings::default()
    };
    let mut law = ClarabelLaw::new(qp, rebuild).unwrap();
    let x = vec![0.0; 8];
    let r = preview(0, n_h);
    let a = law.step_owned(&x, &[0.0, 0.0], &r).unwrap();
    assert!(!a.info.rebuilt);
    let b = law.step_owned(&x, &[0.4, -0.1], &r).unwrap();
    assert!(b.info.rebuilt);
    let c = law.step_owned(&x, &[0.4, -0.1], &r).unwrap();
    assert!(!c.info.rebuilt, "same u(k−1), same gains");
    // beyond the last breakpoint the gain is constant: saturation does not rebuild
    let d = law.step_owned(&x, &[1.0, 1.0], &r).unwrap();
    assert!(d.info.rebuilt);
    let e = law.step_owned(&x, &[-1.0, 1.0], &r).unwrap();
    assert!(!e.info.rebuilt, "|u| enters the table");
    assert_eq!(law.qp().factors(), &[0.65, 0.65]);
    assert_eq!(c.u, law.step_owned(&x, &[0.4, -0.1], &r).unwrap().u);
}

#[cfg(feature = "osqp")]
#[test]
fn scheduled_osqp_law_agrees_with_the_rebuilt_one() {
    use ltrmpc::mpc::{OsqpLaw, OsqpSettings};
    let n_h = 30;
    let schedule = quadrotor_schedule();
    let qp = quadrotor_qp(n_h, 1e-3)
        .with_schedule(schedule.clone())
        .unwrap();
    // OSQP itself on the rebuilt data (the split stage has its own tests, split_qp.rs)
    let solver = OsqpSettings {
        split: false,
        ..OsqpSettings::default()
    };
    let mut osqp = OsqpLaw::new(qp, solver).unwrap();
    let mut worst = 0f64;
    simulate(&mut osqp, 120, |k, rec, law| {
        let mut f = [0.0; 2];
        schedule.factors(&rec.u_prev, &mut f).unwrap();
        assert_eq!(law.qp().factors(), &f);
        assert_eq!(rec.info.status, StepStatus::Optimal, "step {k}");
        let mut fresh = ClarabelLaw::new(fresh_qp(n_h, &f), ClarabelSettings::default()).unwrap();
        let want = fresh
            .step_owned(&rec.x, &rec.u_prev, &rec.reference)
            .unwrap();
        let d = max_abs_diff(&rec.u, &want.u);
        assert!(d <= 1e-4, "step {k}: {d:e}");
        worst = worst.max(d);
    });
    assert_eq!(osqp.recreated(), 0);
    println!("scheduled OSQP vs rebuilt Clarabel: worst {worst:.1e}");
}

#[test]
fn schedule_must_fit_the_model() {
    let three = GainSchedule::uniform(3, vec![0.0, 1.0], vec![1.0, 0.5]).unwrap();
    assert!(matches!(
        quadrotor_qp(5, 1e-3).with_schedule(three),
        Err(LawError::Schedule(_))
    ));
    // a NaN previous input is an error of the step, not a panic of the schedule
    let qp = quadrotor_qp(5, 1e-3)
        .with_schedule(quadrotor_schedule())
        .unwrap();
    let mut law = UnconstrainedLaw::new(qp, true);
    assert!(law
        .step_owned(&[0.0; 8], &[f64::NAN, 0.0], &[0.0, 0.0])
        .is_err());
}

/// Largest entry of `a − b` relative to the largest entry of `b`.
fn rel(a: &Mat, b: &Mat) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).amax() / b.amax().max(f64::MIN_POSITIVE)
}

/// The condensed problem of `form` condensed from scratch for `B_nk · diag(d)`.
fn condensed_for(form: &QpForm, n_h: usize, d: &[f64]) -> Condensed {
    let model = quadrotor_model();
    let b = GainSchedule::scaled_input_matrix(model.b_nk(), d).unwrap();
    Condensed::build(&model.with_input_matrix(b).unwrap(), form, n_h).unwrap()
}

/// `Condensed::scaled` (rescaling `H`, `F` and one Cholesky factorisation) gives the problem that
/// condensing the scaled model and QR-factoring it gives, in both forms and for factors well
/// outside the quadrotor table's range.
#[test]
fn rescaled_problem_is_the_recondensed_one() {
    let n_h = 25;
    let (cm, _) = quadrotor_outputs();
    let forms = [
        QpForm::Tracking(TrackingWeights::paper(2, 2, 1e-3).unwrap()),
        QpForm::Regulator(
            RegulatorWeights::from_output(&cm, 2, 1e-2, Mat::identity(6, 6) * 10.0).unwrap(),
        ),
    ];
    let factors = [[0.65, 0.65], [0.9125, 0.7], [1.0, 0.3], [1.4, 0.8]];
    for form in &forms {
        let nominal = Condensed::build(&quadrotor_model(), form, n_h).unwrap();
        for d in &factors {
            let fresh = condensed_for(form, n_h, d);
            let got = nominal.scaled(d).unwrap().expect("well conditioned");
            let what = format!(
                "{} at {d:?}",
                if matches!(form, QpForm::Tracking(_)) {
                    "tracking"
                } else {
                    "regulator"
                }
            );
            assert!(rel(got.hessian(), fresh.hessian()) <= 1e-13, "{what}: H");
            let (g, f) = (got.gains(), fresh.gains());
            for (name, a, b) in [
                ("G_x", g.g_x(), f.g_x()),
                ("G_u", g.g_u(), f.g_u()),
                ("G_r", g.g_r(), f.g_r()),
                ("G_r held", g.g_r_held(), f.g_r_held()),
            ] {
                if b.is_empty() {
                    assert!(a.is_empty(), "{what}: {name}");
                    continue;
                }
                let e = rel(a, b);
                assert!(e <= 1e-9, "{what}: {name} differs by {e:e} (relative)");
            }
            if let (Condensed::Tracking(a), Condensed::Tracking(b)) = (&got, &fresh) {
                assert!(rel(a.f_x(), b.f_x()) <= 1e-13, "{what}: F_x");
                assert!(rel(a.f_u(), b.f_u()) <= 1e-13, "{what}: F_u");
                assert!(rel(a.f_r(), b.f_r()) <= 1e-13, "{what}: F_r");
            }
            // the factor solves with the rescaled H
            let q: Vec<f64> = (0..got.hessian().nrows())
                .map(|i| (i as f64 * 0.37).sin())
                .collect();
            let mut w = vec![0.0; q.len()];
            got.factor().solve_into(&q, &mut w).unwrap();
            let hw = got.hessian() * Mat::from_column_slice(q.len(), 1, &w);
            let res = hw
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(res <= 1e-9, "{what}: residual {res:e}");
        }
    }
}

/// Too ill-conditioned for a Cholesky factor of the formed `H` (ρ = 1e-9, κ(H) ≈ 1e12): the
/// rebuild re-condenses the scaled model and QR-factors it instead, so the gains stay accurate.
#[test]
fn ill_conditioned_rescaling_falls_back_to_the_qr() {
    let n_h = 25;
    let form = QpForm::Tracking(TrackingWeights::paper(2, 2, 1e-9).unwrap());
    let d = [0.8, 0.7];
    let nominal = Condensed::build(&quadrotor_model(), &form, n_h).unwrap();
    assert!(
        nominal.factor().condition_estimate() > 1e8,
        "κ(H) {:e}: the case must be ill-conditioned",
        nominal.factor().condition_estimate()
    );
    assert!(nominal.scaled(&d).unwrap().is_none());
    let mut qp = quadrotor_qp(n_h, 1e-9)
        .with_schedule(quadrotor_schedule())
        .unwrap();
    qp.rebuild_for(&d).unwrap();
    assert_eq!(qp.rebuild_counts(), (0, 1));
    let fresh = condensed_for(&form, n_h, &d);
    assert_eq!(
        qp.condensed(),
        &fresh,
        "the fallback is the re-condensed problem"
    );
    // back to the nominal factors: the QR-factored nominal problem itself
    qp.rebuild_for(&[1.0, 1.0]).unwrap();
    assert_eq!(qp.condensed(), &nominal);
}

/// The per-input split (docs/method.md §13.2): the quadrotor's Hessian has no entry between pitch
/// and roll, so the unconstrained law's scheduled first move comes from the fixed
/// decompositions of the two blocks, with no rebuild, and equals the law re-condensed and
/// QR-factored from scratch for that `B` to 1e-10, with the preview and with a held reference.
#[test]
fn split_first_move_equals_the_refactorised_one() {
    let n_h = 50;
    let schedule = quadrotor_schedule();
    let qp = quadrotor_qp(n_h, 1e-3)
        .with_schedule(schedule.clone())
        .unwrap();
    let mut law = UnconstrainedLaw::new(qp, true);
    let (mut worst, mut worst_rescaled, mut changed) = (0f64, 0f64, 0u64);
    simulate(&mut law, 200, |k, rec, law| {
        let mut f = [0.0; 2];
        schedule.factors(&rec.u_prev, &mut f).unwrap();
        // the data stay the nominal ones: every step off the nominal gain takes the split
        changed += (f != [1.0, 1.0]) as u64;
        assert!(!rec.info.rebuilt, "step {k}: the split needs no rebuild");
        let mut fresh = UnconstrainedLaw::new(fresh_qp(n_h, &f), true);
        let want = fresh
            .step_owned(&rec.x, &rec.u_prev, &rec.reference)
            .unwrap();
        let d = max_abs_diff(&rec.u, &want.u);
        // and the rescaled, refactorised data of the rebuild path, clipped as the law clips
        let mut rebuilt = law.qp().clone();
        rebuilt.rebuild_for(&f).unwrap();
        let mut u2 = vec![0.0; 2];
        rebuilt
            .first_move_input_into(&rec.x, &rec.u_prev, &rec.reference, &mut u2)
            .unwrap();
        u2.iter_mut().for_each(|v| *v = v.clamp(-1.0, 1.0));
        worst_rescaled = worst_rescaled.max(max_abs_diff(&u2, &want.u));
        worst = worst.max(d);
        // a held reference (p values) through the same split
        let held = &rec.reference[..2];
        let mut again = law.clone();
        let got = again.step_owned(&rec.x, &rec.u_prev, held).unwrap();
        let want = fresh.step_owned(&rec.x, &rec.u_prev, held).unwrap();
        let d = max_abs_diff(&got.u, &want.u);
        assert!(d <= 1e-10, "step {k}: split (held) differs by {d:e}");
    });
    assert!(changed > 40, "the gain should change often ({changed})");
    assert_eq!(law.qp().split_steps(), changed);
    assert_eq!(law.qp().rebuild_counts(), (0, 0));
    // the split is at least as accurate as the rescaled Cholesky factor it replaces (whose
    // normal-equation error κ(H)·ε reaches a few 1e-10 here)
    assert!(worst <= worst_rescaled, "{worst:e} vs {worst_rescaled:e}");
    println!(
        "split: {changed} scheduled steps; worst vs re-condensed from scratch: split {worst:.1e}, \
         rescaled Cholesky {worst_rescaled:.1e}"
    );
}

/// Where the Hessian does not split (a plant whose first input also moves the second axis) or the
/// form is the regulator's, the scheduled law rebuilds and refactorises as before.
#[test]
fn coupled_hessian_rebuilds_instead_of_splitting() {
    let n_h = 20;
    let model = quadrotor_model();
    let mut b = model.b_nk().clone();
    b[(2, 0)] = 0.05 * b[(5, 0)];
    let coupled = model.with_input_matrix(b).unwrap();
    let tracking = QpForm::Tracking(TrackingWeights::paper(2, 2, 1e-3).unwrap());
    let (cm, _) = quadrotor_outputs();
    let regulator = QpForm::Regulator(
        RegulatorWeights::from_output(&cm, 2, 1e-2, Mat::identity(6, 6) * 10.0).unwrap(),
    );
    for (model, form) in [(coupled, tracking), (quadrotor_model(), regulator)] {
        let qp = ConstrainedQp::new(model, form, n_h, InputBounds::unit(2))
            .unwrap()
            .with_schedule(quadrotor_schedule())
            .unwrap();
        let mut law = UnconstrainedLaw::new(qp, true);
        let x = vec![0.1; law.qp().nstates()];
        let r = if law.qp().is_tracking() {
            preview(0, n_h)
        } else {
            vec![]
        };
        let got = law.step_owned(&x, &[0.4, -0.2], &r).unwrap();
        assert!(got.info.rebuilt);
        assert_eq!(law.qp().split_steps(), 0);
        assert_eq!(law.qp().rebuild_counts().0, 1);
    }
}
