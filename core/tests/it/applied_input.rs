//! The applied input of a step (the constraints issue's fair baseline): a session told the input
//! the actuator really applied follows an independent observer fed that input.

use ltrmpc::quadrotor;
use ltrmpc::session::Prepared;
use ltrmpc::tuning::{self, WeightPreset};

#[test]
fn a_session_fed_the_applied_input_matches_an_independent_observer() {
    // The fair baseline of the constraints issue: the session is told the input actually applied
    // (its answer clipped to ±1 by the actuator) and its observer must follow
    // x̂(k+1|k) = A x̂(k|k−1) + B u_applied(k) + L e(k), x̂(k|k) = x̂(k|k−1) + M e(k),
    // written here independently with nalgebra (no gain schedule: tables cleared).
    use ltrmpc::session::{Session, SolverKind};
    use nalgebra::DVector;
    let mut plant = quadrotor::plant();
    plant.input_gain.clear();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    let ctrl = std::sync::Arc::new(tuning::tune(&plant, &spec).expect("tunes"));
    let obs = &ctrl.observer;
    let (a, b, c, l, m) = (
        obs.a_aug(),
        obs.b_aug(),
        obs.c_aug(),
        obs.l_aug(),
        obs.filter_gain.clone(),
    );
    let prep = std::sync::Arc::new(Prepared::new(ctrl.clone()).expect("prepares"));
    let mut session = Session::open(prep, SolverKind::UnconstrainedLs, &[], &[]).expect("opens");
    let mut xi = DVector::<f64>::zeros(a.nrows());
    let mut applied: Option<Vec<f64>> = None;
    let mut clipped_any = false;
    let mut worst: f64 = 0.0;
    for k in 1..=120u64 {
        let t = k as f64 * 0.06;
        // an aggressive square reference makes the law ask beyond ±1
        let r = if ((t / 3.0) as u64).is_multiple_of(2) {
            [2.0, 1.0]
        } else {
            [-2.0, -1.0]
        };
        let y = [
            0.3 * t.sin(),
            0.2 * t.cos(),
            0.05 * t,
            -0.1 * (2.0 * t).sin(),
        ];
        let out = session
            .step_applied(k, &y, &r, None, applied.as_deref())
            .expect("steps");
        let e = DVector::from_column_slice(&y) - &c * &xi;
        let x_hat = &xi + &m * &e;
        for (s, w) in session.mpc_state().iter().zip(x_hat.iter()) {
            worst = worst.max((s - w).abs() / (1.0 + w.abs()));
        }
        let u_applied: Vec<f64> = out.u.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
        clipped_any |= u_applied != out.u;
        xi = &a * &xi + &b * DVector::from_column_slice(&u_applied) + &l * &e;
        applied = Some(u_applied);
    }
    assert!(
        clipped_any,
        "the run never saturated: the test would not test anything"
    );
    assert!(worst <= 1e-12, "largest relative difference {worst:e}");

    // A refused step changes nothing, the applied input included: after two refusals the
    // retried step still matches the independent observer.
    let seq = session.next_sequence();
    let bad_len = session.step_applied(seq, &[0.0; 4], &[0.0, 0.0], None, Some(&[0.5]));
    assert!(
        matches!(&bad_len, Err(ltrmpc::session::SessionError::Invalid(f)) if f.field == "applied_input"),
        "{bad_len:?}"
    );
    let bad_y = session.step_applied(seq, &[f64::NAN; 4], &[0.0, 0.0], None, Some(&[0.5, 0.5]));
    assert!(bad_y.is_err());
    assert_eq!(session.next_sequence(), seq);
    session
        .step_applied(seq, &[0.0; 4], &[0.0, 0.0], None, applied.as_deref())
        .expect("steps");
    let e = DVector::<f64>::zeros(4) - &c * &xi;
    let x_hat = &xi + &m * &e;
    for (s, w) in session.mpc_state().iter().zip(x_hat.iter()) {
        assert!((s - w).abs() <= 1e-12 * (1.0 + w.abs()), "{s} vs {w}");
    }
}
