//! The tuning method on the paper's quadrotor (docs/quadrotor.md stand-in numbers): the acceptance of the
//! tuning-method issue.

use ltrmpc::lti::{self, StateSpace};
use ltrmpc::quadrotor;
use ltrmpc::tuning::{self, DisturbanceModel, ObserverSpec, TuningError, WeightPreset};

fn psi_j(ctrl: &tuning::TunedController) -> StateSpace {
    let j = &ctrl.j.as_ref().expect("loop-shaped").j;
    let psi = tuning::observer::psi(&ctrl.plant).expect("psi");
    lti::series(j, &psi).expect("Ψ J")
}

#[test]
fn inverse_preset_gives_sqrt2_and_the_desired_shape() {
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::Inverse);
    let ctrl = tuning::tune(&plant, &spec).expect("quadrotor tunes with inverse");
    let d = &ctrl.diagnostics;
    assert!(
        (d.gamma_min - 2f64.sqrt()).abs() <= 1e-6,
        "γ_min = {} (expected √2)",
        d.gamma_min
    );
    assert!(d.achieved_margin <= d.gamma * (1.0 + 1e-6));
    // all four singular values of Ψ·J within ±3 dB of ω_B/ω on [0.1 ω_B, 3 ω_B]
    let wb = quadrotor::OMEGA_B;
    let grid = lti::logspace((0.1 * wb).log10(), (3.0 * wb).log10(), 80);
    let sv = lti::sigma(&psi_j(&ctrl), &grid).expect("sigma");
    let mut worst_db = 0.0_f64;
    for (w, s) in grid.iter().zip(&sv) {
        assert_eq!(s.len(), 4);
        for &si in s {
            let db = 20.0 * (si / (wb / w)).log10();
            worst_db = worst_db.max(db.abs());
        }
    }
    println!(
        "inverse: γ_min = {:.9}, worst deviation from ω_B/s: {worst_db:.3} dB",
        d.gamma_min
    );
    assert!(
        worst_db <= 3.0,
        "singular values deviate {worst_db} dB from ω_B/s"
    );
    // observer stable, continuous and discrete
    assert!(d.observer_poles.iter().all(|p| p.norm() < 1.0));
    let obs = &ctrl.observer;
    assert!(lti::eigenvalues(&obs.error_dynamics())
        .iter()
        .all(|p| p.norm() < 1.0));
    assert!(d.dfl_discretization_error.is_finite());
    let sweep = d.sweep.as_ref().expect("sweep");
    println!(
        "inverse: ltr_error = {:.4}, predicted-estimate ltr_error = {:?}, dfl disc. error = {:.2e}",
        sweep.ltr_error, d.ltr_error_other_estimate, d.dfl_discretization_error
    );
}

#[test]
fn input_disturbance_preset_tunes_with_a_stable_observer() {
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    let ctrl = tuning::tune(&plant, &spec).expect("quadrotor tunes with input_disturbance");
    let d = &ctrl.diagnostics;
    println!(
        "input_disturbance: γ_min = {:.6}, γ = {:.6}",
        d.gamma_min, d.gamma
    );
    assert!(d.gamma_min >= 1.0 && d.gamma_min.is_finite());
    assert!(d.gamma > d.gamma_min);
    assert!(d.observer_poles.iter().all(|p| p.norm() < 1.0));
    // integrators enter where the inputs enter: the disturbance model has at least m states
    assert!(ctrl.observer.a_dk.nrows() >= 2);
}

#[test]
fn static_preset_and_kalman_baselines_tune() {
    let plant = quadrotor::plant();
    let ctrl = tuning::tune(&plant, &quadrotor::spec(WeightPreset::Static)).expect("static");
    assert!(ctrl
        .diagnostics
        .observer_poles
        .iter()
        .all(|p| p.norm() < 1.0));
    for dist in [
        DisturbanceModel::None,
        DisturbanceModel::OutputIntegrators,
        DisturbanceModel::InputIntegrators,
    ] {
        let mut spec = quadrotor::spec(WeightPreset::Inverse);
        spec.observer = ObserverSpec::Kalman {
            process_noise: None,
            measurement_noise: None,
            disturbance: dist,
        };
        let ctrl = tuning::tune(&plant, &spec).unwrap_or_else(|e| panic!("{dist:?}: {e}"));
        assert!(ctrl
            .diagnostics
            .observer_poles
            .iter()
            .all(|p| p.norm() < 1.0));
        assert_eq!(ctrl.diagnostics.gamma_min, 0.0);
        // Kalman filter gain consistency: M = A⁻¹ L
        let obs = &ctrl.observer;
        let lhs = obs.a_aug() * &obs.filter_gain;
        assert!((lhs - obs.l_aug()).amax() <= 1e-9 * obs.l_aug().amax().max(1.0));
    }
}

#[test]
fn inverse_weight_on_an_unstable_plant_is_refused_with_the_reason() {
    let mut plant = quadrotor::plant();
    // negative damping on the x axis: an unstable pair among the modes the inverse weight cancels
    plant.a[(2, 2)] = 0.5;
    let err = tuning::tune(&plant, &quadrotor::spec(WeightPreset::Inverse))
        .expect_err("inverse must refuse to cancel an unstable mode");
    let msg = err.to_string();
    println!("{msg}");
    assert!(!err.is_invalid_argument());
    assert!(msg.contains("inverse weight would cancel"), "{msg}");
    assert!(msg.contains("input_disturbance"), "{msg}");
}

#[test]
fn bad_specs_are_invalid_arguments_naming_the_field() {
    let plant = quadrotor::plant();
    let mut spec = quadrotor::spec(WeightPreset::Inverse);
    spec.sample_time = -0.1;
    let e = tuning::tune(&plant, &spec).expect_err("negative Ts");
    assert!(
        matches!(&e, TuningError::Invalid(f) if f.field == "spec.sample_time"),
        "{e}"
    );
    let mut spec = quadrotor::spec(WeightPreset::Inverse);
    spec.horizon = 0;
    let e = tuning::tune(&plant, &spec).expect_err("N = 0");
    assert!(
        matches!(&e, TuningError::Invalid(f) if f.field == "spec.horizon"),
        "{e}"
    );
    let mut bad = plant.clone();
    bad.a[(0, 1)] = f64::NAN;
    let e = tuning::tune(&bad, &quadrotor::spec(WeightPreset::Inverse)).expect_err("NaN");
    assert!(
        matches!(&e, TuningError::Invalid(f) if f.field == "plant.model.a"),
        "{e}"
    );
}

#[test]
fn tuned_controller_round_trips_through_serde() {
    let plant = quadrotor::plant();
    let ctrl = tuning::tune(&plant, &quadrotor::spec(WeightPreset::Inverse)).expect("tunes");
    let json = serde_json::to_string(&ctrl).expect("serialise");
    let back: tuning::TunedController = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(back.observer, ctrl.observer);
    assert_eq!(back.law, ctrl.law);
}
