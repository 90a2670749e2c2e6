//! Loop-transfer recovery (docs/method.md §5–§6) and LQR equivalence of the regulator's first move.

use ltrmpc::lti::{self, Mat};
use ltrmpc::mpc::InputBounds;
use ltrmpc::riccati;
use ltrmpc::tuning::{
    self, Discretization, EstimateForm, Formulation, ObserverSpec, Plant, TuningSpec, WeightPreset,
};

/// Square (2×2) minimum-phase plants with det(C B) ≠ 0.
fn square_plants() -> Vec<(&'static str, Plant)> {
    let p1 = Plant {
        a: Mat::from_row_slice(2, 2, &[-1.0, 0.5, 0.0, -2.0]),
        b: Mat::identity(2, 2),
        c_meas: Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.3, 1.0]),
        c_control: Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.3, 1.0]),
        input_gain: vec![],
    };
    let a3 = Mat::from_row_slice(3, 3, &[-1.0, 0.4, 0.0, 0.0, -2.0, 1.0, 0.2, 0.0, -3.0]);
    let b3 = Mat::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.5, 0.5]);
    let c3 = Mat::from_row_slice(2, 3, &[1.0, 0.0, 0.2, 0.0, 1.0, 0.0]);
    let p2 = Plant {
        a: a3,
        b: b3,
        c_meas: c3.clone(),
        c_control: c3,
        input_gain: vec![],
    };
    let a4 = Mat::from_row_slice(
        4,
        4,
        &[
            0.0, 1.0, 0.0, 0.0, -4.0, -0.4, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.0, -9.0, -0.6,
        ],
    );
    let b4 = Mat::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let c4 = Mat::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let p3 = Plant {
        a: a4,
        b: b4,
        c_meas: c4.clone(),
        c_control: c4,
        input_gain: vec![],
    };
    vec![
        ("coupled_2", p1),
        ("three_state", p2),
        ("lightly_damped_4", p3),
    ]
}

fn regulator_spec(rho: f64, horizon: usize) -> TuningSpec {
    TuningSpec {
        sample_time: 0.05,
        horizon,
        rho,
        observer: ObserverSpec::LoopShaping {
            bandwidth: 1.0,
            preset: WeightPreset::InputDisturbance,
            integral_bandwidth: 0.5,
            gamma_factor: 1.1,
            w1: None,
            input_weight: None,
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Regulator,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(2),
        rate_bounds: None,
        output_bounds: None,
    }
}

#[test]
fn ltr_error_falls_monotonically_with_rho_for_the_filtered_estimate() {
    for (name, plant) in square_plants() {
        // the LTR theorem's hypotheses on the discrete plant
        let ctrl0 = tuning::tune(&plant, &regulator_spec(1e-2, 10)).expect("tunes");
        let obs = &ctrl0.observer;
        let cb = &plant.c_meas * &obs.b_nk;
        assert!(cb.determinant().abs() > 1e-8, "{name}: det(C B) = 0");
        let g = lti::StateSpace::dss(
            obs.a_nk.clone(),
            obs.b_nk.clone(),
            plant.c_meas.clone(),
            Mat::zeros(2, 2),
            0.05,
        )
        .expect("plant");
        let zeros = lti::zeros(&g).expect("zeros");
        assert!(
            zeros.iter().all(|z| z.norm() < 1.0),
            "{name}: not minimum phase: {zeros:?}"
        );
        let mut prev = f64::INFINITY;
        println!("{name}: rho, ltr_error (filtered), ltr_error (predicted)");
        for k in 2..=8 {
            let rho = 10f64.powi(-k);
            let ctrl = tuning::tune(&plant, &regulator_spec(rho, 10)).expect("tunes");
            let e = ctrl.diagnostics.sweep.as_ref().expect("sweep").ltr_error;
            let other = ctrl.diagnostics.ltr_error_other_estimate;
            println!("  {rho:.0e}  {e:.3e}  {other:?}");
            assert!(
                e < prev,
                "{name}: ltr_error did not fall at ρ = {rho:e}: {e} ≥ {prev}"
            );
            prev = e;
            let other = other.expect("the predicted estimate's error is reported");
            if k == 8 {
                assert!(e <= 1e-5, "{name}: ltr_error {e} at ρ = 1e-8");
                assert!(
                    other > 1e3 * e,
                    "{name}: predicted estimate recovers too ({other})"
                );
            }
        }
    }
}

#[test]
fn regulator_first_move_equals_the_lqr_gain() {
    for (name, plant) in square_plants() {
        for n_h in [1, 5, 50] {
            let ctrl =
                tuning::tune_without_sweep(&plant, &regulator_spec(1e-3, n_h)).expect("tunes");
            let obs = &ctrl.observer;
            let q = plant.c_meas.transpose() * &plant.c_meas;
            let r = Mat::identity(2, 2) * 1e-3;
            let lqr = riccati::dare(&obs.a_nk, &obs.b_nk, &q, &r).expect("dare");
            let n = plant.a.nrows();
            let gx = ctrl.law.gains().g_x().columns(0, n).into_owned();
            let rel = (&gx + &lqr.k).norm() / lqr.k.norm();
            assert!(rel <= 1e-8, "{name}, N = {n_h}: relative gap {rel:e}");
        }
    }
}
