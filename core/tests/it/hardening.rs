//! Requests at the edge of floating point: refused up front with the field, or answered within a
//! bounded amount of work (no unbounded iteration, no panic), and a tuning that stops at its
//! deadline.

use std::time::{Duration, Instant};

use ltrmpc::deadline::Deadline;
use ltrmpc::lti::Mat;
use ltrmpc::mpc::InputBounds;
use ltrmpc::quadrotor;
use ltrmpc::session::Prepared;
use ltrmpc::tuning::{
    self, Discretization, EstimateForm, Formulation, ObserverSpec, Plant, TuningError, TuningSpec,
    WeightPreset, MAX_MAGNITUDE,
};

/// The plant of `shared/repro/tune_hang_request.txtpb` (a 4-state plant found by probing the
/// server: the SVD of the inverse weight iterated for minutes on it), with its huge entries set
/// to `huge` (the recorded request has 2^1023 ≈ 8.99e307 and 1e300).
// The digits are those of the recorded request (protobuf text format prints 17 significant ones).
#[allow(clippy::excessive_precision)]
fn hang_plant(huge: f64) -> Plant {
    // column-major, as in the request
    let a = Mat::from_column_slice(
        4,
        4,
        &[
            0.21166972546715757,
            huge,
            924.56024232836785,
            huge,
            1.0,
            -312.11448277882022,
            -huge.min(1e300),
            2167.5818484608981,
            0.0077251405841076972,
            -156.25754433600423,
            1.6406659507134734e-05,
            huge.min(1e300),
            -1.3933659201512336,
            0.010261480957854561,
            -1e-300,
            0.54282707170721012,
        ],
    );
    let b = Mat::from_column_slice(
        4,
        1,
        &[
            15.672563633908039,
            9.0741674426915e-05,
            -0.00063055712541281719,
            4.94065645841247e-324,
        ],
    );
    let c = Mat::from_column_slice(
        4,
        4,
        &[
            -64.914303706524038,
            0.0,
            9.0329145357047089,
            -0.012170744033656228,
            0.0041749833151397218,
            0.14988053445360425,
            604.43171152663683,
            0.38952767039803754,
            -0.0095694208850583135,
            -0.0,
            -944.39555522610385,
            1.0,
            -0.00019939059654447395,
            0.0013029889571548802,
            1952.8837672509292,
            -0.0006872009606862003,
        ],
    );
    Plant {
        a,
        b,
        c_meas: c.clone(),
        c_control: c,
        input_gain: Vec::new(),
    }
}

fn hang_spec() -> TuningSpec {
    TuningSpec {
        sample_time: 1.0,
        horizon: 5,
        rho: 1.0,
        observer: ObserverSpec::LoopShaping {
            bandwidth: 1.0,
            preset: WeightPreset::Inverse,
            integral_bandwidth: 1199.0166307793443,
            gamma_factor: 1000.0,
            w1: None,
            input_weight: None,
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Regulator,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(1),
        rate_bounds: None,
        output_bounds: None,
    }
}

#[test]
fn the_recorded_hang_is_refused_up_front_naming_the_entry() {
    let e = tuning::tune(&hang_plant(8.98846567431158e307), &hang_spec()).expect_err("refused");
    let TuningError::Invalid(f) = &e else {
        panic!("not a field error: {e}");
    };
    assert_eq!(f.field, "plant.model.a");
    assert!(
        f.reason.contains("entry (1, 0)") && f.reason.contains("8.98846567431158e307"),
        "{f}"
    );
}

#[test]
fn entries_just_inside_the_limit_are_answered_not_iterated_forever() {
    // The same plant with its huge entries at the accepted limit and just under it: the bounded
    // decompositions answer (a result or a numerical error), whatever the numbers do.
    for huge in [MAX_MAGNITUDE, 1e120, 1e60] {
        match tuning::tune(&hang_plant(huge), &hang_spec()) {
            Ok(c) => assert!(c.diagnostics.observer_poles.iter().all(|p| p.norm() < 1.0)),
            Err(e) => assert!(!e.is_invalid_argument(), "{huge:e}: {e}"),
        }
    }
    let e = tuning::tune(&hang_plant(MAX_MAGNITUDE * 1.01), &hang_spec()).expect_err("refused");
    assert!(e.is_invalid_argument(), "{e}");
}

#[test]
fn scalars_beyond_the_limits_are_refused_with_their_field() {
    let plant = quadrotor::plant();
    type Change = Box<dyn Fn(&mut TuningSpec)>;
    let cases: Vec<(&str, Change)> = vec![
        ("spec.sample_time", Box::new(|s| s.sample_time = 1e-200)),
        ("spec.rho", Box::new(|s| s.rho = 1e200)),
        (
            "spec.bounds[0]",
            Box::new(|s| s.bounds = InputBounds::new(vec![-1e160, -1.0], vec![1.0, 1.0]).unwrap()),
        ),
        (
            "spec.observer.loop_shaping.gamma_factor",
            Box::new(|s| {
                if let ObserverSpec::LoopShaping { gamma_factor, .. } = &mut s.observer {
                    *gamma_factor = 1e300;
                }
            }),
        ),
    ];
    for (field, set) in cases {
        let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
        set(&mut spec);
        match tuning::tune(&plant, &spec) {
            Err(TuningError::Invalid(f)) => assert_eq!(f.field, field, "{f}"),
            other => panic!("{field}: {other:?}"),
        }
    }
}

#[test]
fn a_tuning_stops_at_its_deadline() {
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    let past = Deadline::at(Instant::now());
    assert!(matches!(
        tuning::tune_by(&plant, &spec, past),
        Err(TuningError::Expired(_))
    ));
    // A deadline that passes during the work: the tuning gives up rather than finishing (the
    // quadrotor tunes in tens of milliseconds; sweep frequencies check the deadline).
    let full = Instant::now();
    tuning::tune(&plant, &spec).expect("tunes");
    let whole = full.elapsed();
    let mut stopped = 0;
    for k in 1..=4 {
        let d = Deadline::after(whole.mul_f64(0.2 * k as f64));
        if matches!(
            tuning::tune_by(&plant, &spec, d),
            Err(TuningError::Expired(_))
        ) {
            stopped += 1;
        }
    }
    assert!(
        stopped >= 1,
        "no tuning stopped at a deadline inside its run ({whole:?})"
    );
    // and a distant deadline changes nothing
    let far =
        tuning::tune_by(&plant, &spec, Deadline::after(Duration::from_secs(3600))).expect("tunes");
    assert_eq!(far.law, tuning::tune(&plant, &spec).expect("tunes").law);
}

#[test]
fn the_memory_estimate_of_a_prepared_controller_follows_its_matrices() {
    // The estimate counts the condensed problem three times (the controller's, the QP data's
    // current and nominal copies): check it against the matrices' own sizes for two horizons.
    let plant = quadrotor::plant();
    let mut sizes = Vec::new();
    for horizon in [25, 100] {
        let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
        spec.horizon = horizon;
        let ctrl = tuning::tune(&plant, &spec).expect("tunes");
        let law = ctrl.law.heap_bytes();
        let (nm, p) = (horizon * plant.ninputs(), plant.ncontrolled());
        // the tracking Hessian and its factor alone are 2·(N·m)² doubles, f_r (N·m)·(N·p)
        assert!(law >= 8 * (2 * nm * nm + nm * horizon * p), "{law}");
        let prep = Prepared::new(std::sync::Arc::new(ctrl)).expect("prepares");
        let est = prep.estimated_bytes();
        assert!(
            est >= 3 * law && est <= 3 * law + (1 << 20),
            "{est} vs {law}"
        );
        sizes.push(law);
    }
    // (N·m)² growth: 4× the horizon, at least 10× the bytes
    assert!(sizes[1] > 10 * sizes[0], "{sizes:?}");
}

#[test]
fn the_qp_data_reuse_the_controllers_law_exactly() {
    // Prepared::new takes the controller's condensed law instead of condensing again: the
    // result equals a fresh condensing of the same model, form and horizon, for both forms.
    use ltrmpc::mpc::{Condensed, ConstrainedQp, QpForm};
    let plant = quadrotor::plant();
    for formulation in [Formulation::Tracking, Formulation::Regulator] {
        let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
        spec.formulation = formulation;
        let ctrl = tuning::tune(&plant, &spec).expect("tunes");
        let form = match &ctrl.law {
            Condensed::Regulator(q) => QpForm::Regulator(q.weights().clone()),
            Condensed::Tracking(q) => QpForm::Tracking(q.weights().clone()),
        };
        let model = ctrl.prediction_model().expect("model");
        let fresh = ConstrainedQp::new(
            model.clone(),
            form.clone(),
            spec.horizon,
            spec.bounds.clone(),
        )
        .expect("condenses");
        let reused = ConstrainedQp::from_condensed(
            model,
            form,
            spec.horizon,
            spec.bounds.clone(),
            ctrl.law.clone(),
        )
        .expect("reuses");
        assert!(fresh == reused, "{formulation:?}");
    }
}

#[test]
fn a_tiny_rho_is_named_as_given_in_the_warnings() {
    // ρ = 1e-300 used to be reported as "ρ = 0".
    let plant = quadrotor::plant();
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.rho = 1e-300;
    let ctrl = tuning::tune(&plant, &spec).expect("tunes");
    let w = &ctrl.diagnostics.warnings;
    assert!(w.iter().any(|m| m.contains("ρ = 1e-300")), "{w:?}");
    assert!(!w.iter().any(|m| m.contains("ρ = 0")), "{w:?}");
}
