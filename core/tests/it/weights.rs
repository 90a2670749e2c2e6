//! Textbook loop-shaping weights (the fidelity issue, item 3): a custom W1 with an integrator, and
//! the plant-side `input_weight` W applied as W1 = Bn·W. γ_min against fixtures/weights.json
//! (scripts/fixtures/gen_weights.py: Gs = G·W formed in numpy, γ_min from scipy's CAREs and from
//! slycot's Hankel norm, S&P Example 9.3 published 2.34); offset-free closed loop; the refusals.

use std::sync::Arc;

use crate::common::{self, FixMat};
use ltrmpc::lti::{self, Mat, StateSpace};
use ltrmpc::mpc::InputBounds;
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::sim::{Simulator, TruePlant};
use ltrmpc::tuning::{
    self, Discretization, EstimateForm, Formulation, ObserverSpec, Plant, TunedController,
    TuningError, TuningSpec, WeightPreset,
};
use num_complex::Complex64;
use serde::Deserialize;

#[derive(Deserialize)]
struct FixPlant {
    a: FixMat,
    b: FixMat,
    c: FixMat,
}

#[derive(Deserialize)]
struct FixSystem {
    a: FixMat,
    b: FixMat,
    c: FixMat,
    d: FixMat,
}

impl FixSystem {
    fn ss(&self) -> StateSpace {
        StateSpace::ss(self.a.mat(), self.b.mat(), self.c.mat(), self.d.mat()).expect("fixture")
    }
}

#[derive(Deserialize)]
struct Published {
    value: f64,
    tol: f64,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    plant: FixPlant,
    input_weight: FixSystem,
    shaped_plant: FixSystem,
    gamma_min: f64,
    published: Option<Published>,
}

/// A plant measured and controlled at the same outputs.
fn plant(a: Mat, b: Mat, c: Mat) -> Plant {
    Plant {
        a,
        b,
        c_meas: c.clone(),
        c_control: c,
        input_gain: Vec::new(),
    }
}

/// `(b1 s + b0)/(s² + a1 s + a0)` in controllable canonical form.
fn siso2(a1: f64, a0: f64, b1: f64, b0: f64) -> Plant {
    plant(
        Mat::from_row_slice(2, 2, &[-a1, -a0, 1.0, 0.0]),
        Mat::from_row_slice(2, 1, &[1.0, 0.0]),
        Mat::from_row_slice(1, 2, &[b1, b0]),
    )
}

/// `k (s + z)/s` (one integrator), or `k (s + z)/(s − p)` for `p ≠ 0`.
fn weight(k: f64, z: f64, p: f64) -> StateSpace {
    // k (s + z)/(s − p) = k + k (z + p)/(s − p)
    StateSpace::ss(
        Mat::from_element(1, 1, p),
        Mat::from_element(1, 1, k * (z + p)),
        Mat::from_element(1, 1, 1.0),
        Mat::from_element(1, 1, k),
    )
    .expect("weight")
}

/// `Bn·W`: the plant-side weight moved onto the state injections.
fn on_injections(plant: &Plant, w: &StateSpace) -> StateSpace {
    StateSpace::ss(w.a.clone(), w.b.clone(), &plant.b * &w.c, &plant.b * &w.d).expect("Bn·W")
}

fn spec(ts: f64, w1: Option<StateSpace>, input_weight: Option<StateSpace>, m: usize) -> TuningSpec {
    TuningSpec {
        sample_time: ts,
        horizon: 30,
        rho: 1e-2,
        observer: ObserverSpec::LoopShaping {
            bandwidth: 1.0,
            preset: WeightPreset::Custom,
            integral_bandwidth: 0.5,
            gamma_factor: 1.1,
            w1: w1.map(Box::new),
            input_weight: input_weight.map(Box::new),
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Tracking,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(m),
        rate_bounds: None,
        output_bounds: None,
    }
}

fn refused(plant: &Plant, spec: &TuningSpec) -> (String, String) {
    match tuning::tune_without_sweep(plant, spec) {
        Err(TuningError::Invalid(e)) => (e.field, e.reason),
        Err(e) => panic!("refused, but not as invalid input: {e}"),
        Ok(_) => panic!("tuned, but should be refused"),
    }
}

#[test]
fn an_input_weight_with_an_integrator_tunes_and_gamma_min_matches_the_references() {
    let cases: Vec<Case> = common::load("weights.json");
    assert!(cases.len() >= 3);
    for case in &cases {
        let p = plant(case.plant.a.mat(), case.plant.b.mat(), case.plant.c.mat());
        let w = case.input_weight.ss();
        assert!(
            lti::eigenvalues(&w.a).iter().any(|l| l.norm() == 0.0),
            "{}: the weight has an integrator",
            case.name
        );
        let ctrl = tuning::tune_without_sweep(&p, &spec(0.01, None, Some(w), p.ninputs()))
            .unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let g = ctrl.diagnostics.gamma_min;
        let rel = (g - case.gamma_min).abs() / case.gamma_min;
        println!(
            "{}: γ_min {g:.12} vs scipy {:.12} (rel {rel:.1e})",
            case.name, case.gamma_min
        );
        assert!(
            rel <= 1e-6,
            "{}: γ_min {g} vs {}",
            case.name,
            case.gamma_min
        );
        if let Some(pb) = &case.published {
            assert!((g - pb.value).abs() <= pb.tol, "{}: published", case.name);
        }
        // the shaped plant the library formed (minimal) is the fixture's G·W, at low and high
        // frequency (7e-9 relative at ω = 1e-3 on the 2×2 case, near the integrators)
        let j = ctrl.j.as_ref().expect("loop-shaped");
        let reference = case.shaped_plant.ss();
        for omega in [1e-3, 0.1, 1.0, 10.0, 100.0] {
            let s = Complex64::new(0.0, omega);
            let ours = lti::evalfr(&j.shaped_plant, s).expect("evalfr");
            let theirs = lti::evalfr(&reference, s).expect("evalfr");
            let scale = theirs.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let gap = (ours - &theirs)
                .iter()
                .map(|v| v.norm())
                .fold(0.0, f64::max);
            assert!(
                gap <= 1e-7 * scale,
                "{}: Gs at ω = {omega}: gap {gap:e}, scale {scale:e}",
                case.name
            );
        }
        // the integrator survives in J = W1 Ks: a disturbance state at s = 0
        assert!(
            lti::eigenvalues(&j.j.a).iter().any(|l| l.norm() < 1e-9),
            "{}: J keeps the integrator",
            case.name
        );
    }
}

#[test]
fn the_same_weight_as_w1_is_the_same_design() {
    // G = 1/((s+1)(s+0.1)), W = 2(s+2)/s: input_weight = W and w1 = Bn·W
    let p = siso2(1.1, 0.1, 0.0, 1.0);
    let w = weight(2.0, 2.0, 0.0);
    let a = tuning::tune_without_sweep(&p, &spec(0.05, None, Some(w.clone()), 1)).expect("W");
    let b = tuning::tune_without_sweep(&p, &spec(0.05, Some(on_injections(&p, &w)), None, 1))
        .expect("Bn·W");
    assert_eq!(a.diagnostics.gamma_min, b.diagnostics.gamma_min);
    assert_eq!(a.observer, b.observer);
    assert_eq!(a.law, b.law);
    assert_eq!(a.j, b.j);
    println!("γ_min {} either way", a.diagnostics.gamma_min);
}

/// The closed loop of `ctrl` on the exact plant with a constant input disturbance `d` from t = 0,
/// holding the reference `r`: the final |z − r| after `steps`.
fn final_offset(ctrl: TunedController, d: f64, r: f64, steps: usize) -> f64 {
    let ts = ctrl.spec.sample_time;
    let p = ctrl.plant.clone();
    let truth = TruePlant {
        a: p.a.clone(),
        b: p.b.clone(),
        coupling: Mat::zeros(p.nstates(), 1),
        c_meas: p.c_meas.clone(),
        c_control: p.c_control.clone(),
        input_gain: Vec::new(),
        gain_factor: vec![1.0],
        disturbance: vec![d],
        lower: vec![-1e3],
        upper: vec![1e3],
        noise_std: vec![0.0],
        seed: 1,
        x0: Vec::new(),
    };
    let mut sim = Simulator::new(&truth, ts).expect("simulates");
    let prep = Arc::new(Prepared::new(Arc::new(ctrl)).expect("prepares"));
    let mut session = Session::open(prep, SolverKind::UnconstrainedLs, &[], &[]).expect("opens");
    for k in 0..steps {
        let y = sim.measure();
        let out = session.step(k as u64 + 1, &y, &[r], None).expect("steps");
        sim.advance(&out.u).expect("advances");
    }
    (sim.controlled()[0] - r).abs()
}

#[test]
fn the_integrator_weight_is_offset_free_for_a_constant_input_disturbance() {
    let p = siso2(1.1, 0.1, 0.0, 1.0);
    let (d, r, steps) = (0.5, 1.0, 1600); // 80 s at Ts = 0.05 s
    let ctrl = tuning::tune_without_sweep(&p, &spec(0.05, None, Some(weight(2.0, 2.0, 0.0)), 1))
        .expect("tunes");
    let with_integrator = final_offset(ctrl, d, r, steps);
    // the same weight without its integrator, W = 2: the disturbance leaves an offset
    let static_w =
        StateSpace::gain(Mat::from_element(1, 1, 2.0), lti::Domain::Continuous).expect("gain");
    let ctrl = tuning::tune_without_sweep(&p, &spec(0.05, None, Some(static_w), 1)).expect("tunes");
    let without = final_offset(ctrl, d, r, steps);
    println!(
        "|z − r| after 80 s: {with_integrator:.2e} with (s+2)/s, {without:.2e} with a static W"
    );
    assert!(with_integrator < 1e-6, "offset {with_integrator:e}");
    assert!(
        without > 1e-3,
        "the static weight should leave an offset ({without:e}): weak test"
    );
}

#[test]
fn weights_the_shaped_plant_cannot_carry_are_refused_by_field() {
    let w1_field = "spec.observer.loop_shaping.w1";
    let iw_field = "spec.observer.loop_shaping.input_weight";
    // s/(s+1)²: the zero at s = 0 cancels the weight's integrator (Gs undetectable)
    let zero_at_0 = siso2(2.0, 1.0, 1.0, 0.0);
    let w = weight(1.0, 2.0, 0.0);
    let (field, reason) = refused(&zero_at_0, &spec(0.05, None, Some(w.clone()), 1));
    assert_eq!(field, iw_field, "{reason}");
    assert!(
        reason.contains("s = 0.000000") && reason.contains("plant zero"),
        "{reason}"
    );
    let w1 = on_injections(&zero_at_0, &w);
    let (field, reason) = refused(&zero_at_0, &spec(0.05, Some(w1), None, 1));
    assert_eq!(field, w1_field, "{reason}");
    println!("integrator against a plant zero at 0: {field}: {reason}");
    // an integrator injected only into a state the measurement cannot see (stable, so the plant
    // itself is detectable): Gs is undetectable
    let hidden = plant(
        Mat::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -2.0]),
        Mat::from_row_slice(2, 1, &[1.0, 1.0]),
        Mat::from_row_slice(1, 2, &[1.0, 0.0]),
    );
    let w1 = StateSpace::ss(
        Mat::zeros(1, 1),
        Mat::from_element(1, 1, 1.0),
        Mat::from_row_slice(2, 1, &[0.0, 1.0]),
        Mat::from_row_slice(2, 1, &[1.0, 0.0]),
    )
    .expect("w1");
    let (field, reason) = refused(&hidden, &spec(0.05, Some(w1), None, 1));
    assert_eq!(field, w1_field, "{reason}");
    // a pole in the open right half-plane: (s+2)/(s−1)
    let lag = siso2(1.1, 0.1, 0.0, 1.0);
    let (field, reason) = refused(&lag, &spec(0.05, None, Some(weight(1.0, 2.0, 1.0)), 1));
    assert_eq!(field, iw_field, "{reason}");
    assert!(reason.contains("open right half-plane"), "{reason}");
    let (field, _) = refused(
        &lag,
        &spec(
            0.05,
            Some(on_injections(&lag, &weight(1.0, 2.0, 1.0))),
            None,
            1,
        ),
    );
    assert_eq!(field, w1_field);
    // both forms at once, and neither
    let both = spec(0.05, Some(on_injections(&lag, &w)), Some(w.clone()), 1);
    let (field, reason) = refused(&lag, &both);
    assert_eq!(field, iw_field);
    assert!(reason.contains("exactly one"), "{reason}");
    assert_eq!(refused(&lag, &spec(0.05, None, None, 1)).0, w1_field);
    // the wrong shape: W must be m×l
    let wide =
        StateSpace::gain(Mat::from_element(2, 1, 1.0), lti::Domain::Continuous).expect("2x1");
    let (field, reason) = refused(&lag, &spec(0.05, None, Some(wide), 1));
    assert_eq!(field, iw_field);
    assert!(reason.contains("must be 1x1"), "{reason}");
}

#[test]
fn input_weight_is_left_out_of_the_serde_record_when_absent() {
    // controller ids hash the spec's JSON: a spec without input_weight serialises as before, an
    // old record (no such key) decodes, and a given weight round-trips
    let lag = siso2(1.1, 0.1, 0.0, 1.0);
    let old = spec(
        0.05,
        Some(on_injections(&lag, &weight(2.0, 2.0, 0.0))),
        None,
        1,
    );
    let text = serde_json::to_string(&old).expect("serialises");
    assert!(!text.contains("input_weight"), "{text}");
    let back: TuningSpec = serde_json::from_str(&text).expect("an old record decodes");
    assert_eq!(back, old);
    let new = spec(0.05, None, Some(weight(2.0, 2.0, 0.0)), 1);
    let text = serde_json::to_string(&new).expect("serialises");
    assert!(text.contains("\"input_weight\""), "{text}");
    assert_eq!(
        serde_json::from_str::<TuningSpec>(&text).expect("decodes"),
        new
    );
}

#[test]
fn an_integrator_in_w2_is_accepted_and_an_unstable_w2_is_refused() {
    // W2 = (s+1)/s at the measured output with the static preset W1 = ω_B C⁺ (library only)
    let p = siso2(1.1, 0.1, 0.0, 1.0);
    let with_w2 = |w2: StateSpace| {
        let mut s = spec(0.05, None, None, 1);
        if let ObserverSpec::LoopShaping {
            preset, w2: slot, ..
        } = &mut s.observer
        {
            *preset = WeightPreset::Static;
            *slot = Some(Box::new(w2));
        }
        s
    };
    let ctrl = tuning::tune_without_sweep(&p, &with_w2(weight(1.0, 1.0, 0.0))).expect("tunes");
    let j = ctrl.j.as_ref().expect("loop-shaped");
    assert!(lti::eigenvalues(&j.j.a).iter().any(|l| l.norm() < 1e-9));
    let offset = final_offset(ctrl, 0.5, 1.0, 1600);
    println!("W2 = (s+1)/s: |z − r| after 80 s {offset:.2e}");
    assert!(offset < 1e-6, "offset {offset:e}");
    let (field, reason) = refused(&p, &with_w2(weight(1.0, 1.0, 1.0)));
    assert_eq!(field, "spec.observer.loop_shaping.w2", "{reason}");
}
