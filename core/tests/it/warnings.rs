//! The tuning's honest warnings (the fidelity issue, item 4): a large γ_min and right-half-plane
//! zeros of the measured plant are said, with the numbers; the quadrotor has neither.

use ltrmpc::lti::Mat;
use ltrmpc::mpc::InputBounds;
use ltrmpc::quadrotor;
use ltrmpc::tuning::{
    self, Discretization, EstimateForm, Formulation, ObserverSpec, Plant, TuningSpec, WeightPreset,
};

/// A SISO plant `(A, B, C)` measured and controlled at its output.
fn siso(a: &[f64], b: &[f64], c: &[f64]) -> Plant {
    let n = b.len();
    Plant {
        a: Mat::from_row_slice(n, n, a),
        b: Mat::from_row_slice(n, 1, b),
        c_meas: Mat::from_row_slice(1, n, c),
        c_control: Mat::from_row_slice(1, n, c),
        input_gain: Vec::new(),
    }
}

fn spec(bandwidth: f64, preset: WeightPreset) -> TuningSpec {
    TuningSpec {
        sample_time: 0.05,
        horizon: 20,
        rho: 1e-2,
        observer: ObserverSpec::LoopShaping {
            bandwidth,
            preset,
            integral_bandwidth: 0.5 * bandwidth,
            gamma_factor: 1.1,
            w1: None,
            input_weight: None,
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Tracking,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(1),
        rate_bounds: None,
        output_bounds: None,
    }
}

#[test]
fn a_right_half_plane_zero_is_named_with_its_place() {
    // (s − 1)/((s + 1)(s + 2)): a zero at s = 1
    let plant = siso(&[0.0, 1.0, -2.0, -3.0], &[0.0, 1.0], &[-1.0, 1.0]);
    let ctrl =
        tuning::tune_without_sweep(&plant, &spec(1.0, WeightPreset::Inverse)).expect("tunes");
    let w = &ctrl.diagnostics.warnings;
    assert!(
        w.iter()
            .any(|m| m.contains("right-half-plane zero") && m.contains("s = 1.0000")),
        "{w:?}"
    );
    // the minimum-phase twin (s + 1)/((s + 1)(s + 2)) is not flagged
    let mp = siso(&[0.0, 1.0, -2.0, -3.0], &[0.0, 1.0], &[1.0, 1.0]);
    let ctrl = tuning::tune_without_sweep(&mp, &spec(1.0, WeightPreset::Inverse)).expect("tunes");
    assert!(
        !ctrl
            .diagnostics
            .warnings
            .iter()
            .any(|m| m.contains("right-half-plane")),
        "{:?}",
        ctrl.diagnostics.warnings
    );
}

#[test]
fn a_large_gamma_min_is_flagged_and_a_small_one_is_not() {
    // an unstable plant with the input-disturbance weight: γ_min well above 4
    let plant = siso(&[0.0, 1.0, 4.0, 0.0], &[0.0, 1.0], &[1.0, 0.0]);
    let ctrl = tuning::tune_without_sweep(&plant, &spec(0.5, WeightPreset::InputDisturbance))
        .expect("tunes");
    let g = ctrl.diagnostics.gamma_min;
    eprintln!("γ_min = {g}");
    let flagged = ctrl
        .diagnostics
        .warnings
        .iter()
        .any(|m| m.contains("γ_min = ") && m.contains("> 4"));
    assert_eq!(
        flagged,
        g > 4.0,
        "γ_min {g}: {:?}",
        ctrl.diagnostics.warnings
    );
    assert!(g > 4.0, "the case does not test the warning: γ_min = {g}");
    // the quadrotor (γ_min 1.86) has neither warning
    let q = tuning::tune_without_sweep(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
    )
    .expect("tunes");
    assert!(q.diagnostics.gamma_min < 4.0);
    assert!(
        !q.diagnostics
            .warnings
            .iter()
            .any(|m| m.contains("γ_min") || m.contains("right-half-plane")),
        "{:?}",
        q.diagnostics.warnings
    );
}
