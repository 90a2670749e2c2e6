//! Recovery metrics (docs/method.md §6): the structural bound of e_LTR on non-square plants, the
//! controlled-output block error, the loop at the plant input, against numpy/python-control
//! (`fixtures/ltr_metrics.json`, `scripts/fixtures/gen_ltr_metrics.py`) and on the quadrotor.

use ltrmpc::deadline::Deadline;
use ltrmpc::lti::{Mat, StateSpace};
use ltrmpc::mpc::InputBounds;
use ltrmpc::quadrotor;
use ltrmpc::study::{self, LtrParams};
use ltrmpc::tuning::{
    self, recovery, Discretization, EstimateForm, Formulation, ObserverSpec, Peak, Plant,
    TuningSpec, WeightPreset,
};
use serde::Deserialize;

use crate::common::{load, FixMat};

/// The `coupled_2` plant of `tuning_ltr`: square, minimum phase, det(C B) ≠ 0.
fn coupled_2() -> Plant {
    Plant {
        a: Mat::from_row_slice(2, 2, &[-1.0, 0.5, 0.0, -2.0]),
        b: Mat::identity(2, 2),
        c_meas: Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.3, 1.0]),
        c_control: Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.3, 1.0]),
        input_gain: vec![],
    }
}

fn square_spec(rho: f64) -> TuningSpec {
    TuningSpec {
        sample_time: 0.05,
        horizon: 10,
        rho,
        observer: ObserverSpec::LoopShaping {
            bandwidth: 1.0,
            preset: WeightPreset::InputDisturbance,
            integral_bandwidth: 0.5,
            gamma_factor: 1.1,
            w1: None,
            w2: None,
            input_weight: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Regulator,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(2),
        rate_bounds: None,
        output_bounds: None,
    }
}

const AT_BOUND: &str = "at its structural bound";

/// In discrete time the cheap-control gain is analytic in ρ at ρ = 0 (det(C B) ≠ 0), so both errors
/// are O(ρ), not O(√ρ) as in continuous-time LTR: once the first-order term dominates, a decade of ρ
/// is a decade of error. Measured per decade (`input_disturbance` with its DC integral gain, the
/// regulator with its steady-state target): e_LTR 7.54, 6.93, 9.14, 9.85, 9.98, 9.998 and the loop
/// error 1.69, 4.48, 8.70, 9.85, 9.98, 9.998 over ρ = 1e-2 … 1e-8. A 5 % band over ρ = 1e-5 … 1e-8
/// holds both and rules out √ρ (3.16).
#[test]
fn square_plant_errors_fall_in_proportion_to_rho() {
    let errors = |k: i32| {
        let c = tuning::tune(&coupled_2(), &square_spec(10f64.powi(-k))).expect("tunes");
        assert!(
            !c.diagnostics.warnings.iter().any(|w| w.contains(AT_BOUND)),
            "square plant flagged at the bound: {:?}",
            c.diagnostics.warnings
        );
        let r = c.diagnostics.recovery.expect("recovery metrics");
        assert!(r.structural_bound.is_none(), "square plant has no bound");
        let s = c.diagnostics.sweep.expect("sweep");
        assert_eq!(r.ltr_error.value, s.ltr_error);
        (s.ltr_error, s.loop_error)
    };
    let e: Vec<(f64, f64)> = (2..=8).map(errors).collect();
    println!("ρ = 1e-2 … 1e-8: (e_LTR, loop error) {e:?}");
    for (k, w) in e.windows(2).enumerate() {
        let rho = 10f64.powi(-(k as i32 + 2));
        let ratio_ltr = w[0].0 / w[1].0;
        if rho <= 1e-5 * 1.01 {
            assert!(
                (ratio_ltr - 10.0).abs() <= 0.5,
                "e_LTR {:.3e} → {:.3e} from ρ = {rho:e}: ratio {ratio_ltr}",
                w[0].0,
                w[1].0
            );
        }
        let ratio_loop = w[0].1 / w[1].1;
        if rho <= 1e-5 * 1.01 {
            assert!(
                (ratio_loop - 10.0).abs() <= 0.5,
                "loop error {:.3e} → {:.3e} from ρ = {rho:e}: ratio {ratio_loop}",
                w[0].1,
                w[1].1
            );
        }
    }
}

/// The quadrotor in the tracking form (the experiment): the controlled-output (position) block
/// error falls monotonically with ρ, the structural bound is reported, is ρ-independent, equals
/// `max_ω σ_3(T_DFL)` of the sweep's own singular values, and lies below e_LTR at every ρ.
#[test]
fn quadrotor_block_error_falls_and_the_bound_holds() {
    let plant = quadrotor::plant();
    let rep = study::ltr(
        &plant,
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &LtrParams {
            rhos: (1..=6).map(|k| 10f64.powi(-k)).collect(),
            formulation: Some(Formulation::Tracking),
        },
        &|_, _| true,
    )
    .expect("ltr study");
    let mut prev_block = f64::INFINITY;
    let mut prev_gm = 0.0;
    for p in &rep.points {
        let r = p.recovery.as_ref().expect("recovery metrics");
        let bound = r.structural_bound.expect("a 4×2 plant has a bound");
        let block = r
            .controlled_block_error
            .expect("C_control selects C_meas rows");
        println!(
            "ρ = {:e}: e_LTR {:.4} bound {:.4} (ω {:.3}) block {:.4} (ω {:.3}) σ̄(S_i) {:.3} \
             σ̄(T_i) {:.3} GM {:.3} PM {:.1}°",
            p.rho,
            p.ltr_error,
            bound.value,
            bound.omega,
            block.value,
            block.omega,
            r.input_sensitivity_peak.value,
            r.input_complementary_peak.value,
            r.input_disk_margin.gain_margin,
            r.input_disk_margin.phase_margin_deg
        );
        // independent of the recovery code: σ_3 of the sweep's T_DFL singular values
        let from_sweep = p.sweep.sigma_t_dfl.iter().map(|s| s[2]).fold(0.0, f64::max);
        assert!(
            (bound.value - from_sweep).abs() <= 1e-10,
            "bound {} vs sweep {from_sweep}",
            bound.value
        );
        assert!(
            bound.value <= p.ltr_error,
            "bound above e_LTR at ρ = {}",
            p.rho
        );
        assert!(
            (bound.value - 0.3534).abs() <= 5e-4,
            "bound {} (the issue's 0.353)",
            bound.value
        );
        assert!(
            block.value < prev_block,
            "block error rose at ρ = {}",
            p.rho
        );
        assert!(block.value < p.ltr_error);
        let gm = r.input_disk_margin.gain_margin;
        assert!(gm > prev_gm, "input disk gain margin fell at ρ = {}", p.rho);
        prev_block = block.value;
        prev_gm = gm;
    }
    let (first, last) = (&rep.points[0], &rep.points[rep.points.len() - 1]);
    let b = |p: &study::LtrPoint| p.recovery.as_ref().and_then(|r| r.controlled_block_error);
    assert!(b(first).expect("block").value > 10.0 * b(last).expect("block").value);
}

/// e_LTR at its bound: `inverse` on the quadrotor (bound 1.000) is flagged at small ρ; the square
/// plant never is (checked in the proportionality test too).
#[test]
fn at_bound_warning_for_a_non_square_plant_only() {
    let mut spec = quadrotor::spec(WeightPreset::Inverse);
    spec.rho = 1e-6;
    let c = tuning::tune(&quadrotor::plant(), &spec).expect("tunes");
    let r = c.diagnostics.recovery.as_ref().expect("recovery");
    let bound = r.structural_bound.expect("bound");
    assert!(r.ltr_error.value <= 1.05 * bound.value);
    let w: Vec<_> = c
        .diagnostics
        .warnings
        .iter()
        .filter(|w| w.contains(AT_BOUND))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", c.diagnostics.warnings);
    assert!(w[0].contains("2 inputs for 4 measured outputs"), "{}", w[0]);
    // input_disturbance levels off at about twice its bound: no warning there
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.rho = 1e-6;
    let c = tuning::tune(&quadrotor::plant(), &spec).expect("tunes");
    assert!(!c.diagnostics.warnings.iter().any(|w| w.contains(AT_BOUND)));
    let c = tuning::tune(&coupled_2(), &square_spec(1e-6)).expect("tunes");
    assert!(!c.diagnostics.warnings.iter().any(|w| w.contains(AT_BOUND)));
}

#[derive(Deserialize)]
struct FixSs {
    a: FixMat,
    b: FixMat,
    c: FixMat,
    d: FixMat,
}

impl FixSs {
    fn ss(&self, ts: f64) -> StateSpace {
        StateSpace::dss(self.a.mat(), self.b.mat(), self.c.mat(), self.d.mat(), ts)
            .expect("fixture system")
    }
}

#[derive(Deserialize)]
struct FixPeak {
    value: f64,
    omega: f64,
}

#[derive(Deserialize)]
struct Sigmas {
    omega: Vec<f64>,
    sigma: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    ts: f64,
    omega: Vec<f64>,
    g: FixSs,
    k_u: FixSs,
    l_dfl: FixSs,
    selector: Option<FixMat>,
    t_dfl_sigma: Sigmas,
    ltr_error: FixPeak,
    structural_bound: Option<FixPeak>,
    controlled_block_error: Option<FixPeak>,
    input_sensitivity_peak: FixPeak,
    input_complementary_peak: FixPeak,
    input_disk_alpha: f64,
    input_disk_gain_margin: Option<f64>,
    input_disk_phase_margin_deg: f64,
    input_disk_margin_omega: f64,
    control_disk_alpha: f64,
    control_disk_gain_margin: f64,
    control_disk_phase_margin_deg: f64,
    siso: bool,
}

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

fn close(name: &str, what: &str, ours: f64, theirs: f64) {
    assert!(
        (ours - theirs).abs() <= 1e-9 * theirs.abs().max(1.0),
        "{name}: {what} {ours} vs reference {theirs}"
    );
}

fn same_peak(name: &str, what: &str, ours: &Peak, theirs: &FixPeak) {
    close(name, what, ours.value, theirs.value);
    close(name, &format!("{what} ω"), ours.omega, theirs.omega);
}

/// Every figure of `recovery_metrics` equals numpy's (1e-9), the ω of each maximum included; the
/// SISO input disk margins equal python-control's `disk_margins`, the MIMO ones are no larger than
/// its structured (μ, slycot ab13md) margin; σ(T_DFL) at five frequencies equals numpy's SVD.
#[test]
fn recovery_metrics_match_numpy_and_python_control() {
    let fx: Fixture = load("ltr_metrics.json");
    assert_eq!(fx.cases.len(), 4);
    for c in &fx.cases {
        let n = c.name.as_str();
        let (g, k, ld) = (c.g.ss(c.ts), c.k_u.ss(c.ts), c.l_dfl.ss(c.ts));
        let sel = c.selector.as_ref().map(FixMat::mat);
        let r = recovery::recovery_metrics(&g, &k, &ld, sel.as_ref(), &c.omega, Deadline::none())
            .expect("metrics");
        same_peak(n, "e_LTR", &r.ltr_error, &c.ltr_error);
        match (&r.structural_bound, &c.structural_bound) {
            (Some(o), Some(t)) => same_peak(n, "structural bound", o, t),
            (None, None) => {}
            (o, t) => panic!(
                "{n}: bound {o:?} vs reference {:?}",
                t.as_ref().map(|p| p.value)
            ),
        }
        match (&r.controlled_block_error, &c.controlled_block_error) {
            (Some(o), Some(t)) => same_peak(n, "block error", o, t),
            (o, t) => panic!(
                "{n}: block {o:?} vs reference {:?}",
                t.as_ref().map(|p| p.value)
            ),
        }
        same_peak(
            n,
            "σ̄(S_i)",
            &r.input_sensitivity_peak,
            &c.input_sensitivity_peak,
        );
        same_peak(
            n,
            "σ̄(T_i)",
            &r.input_complementary_peak,
            &c.input_complementary_peak,
        );
        let dm = r.input_disk_margin;
        close(n, "α", dm.alpha, c.input_disk_alpha);
        close(n, "PM", dm.phase_margin_deg, c.input_disk_phase_margin_deg);
        close(
            n,
            "disk ω",
            r.input_disk_margin_omega,
            c.input_disk_margin_omega,
        );
        match c.input_disk_gain_margin {
            Some(gm) => close(n, "GM", dm.gain_margin, gm),
            None => assert!(dm.gain_margin.is_infinite()),
        }
        if c.siso {
            close(n, "α vs python-control", dm.alpha, c.control_disk_alpha);
            close(
                n,
                "GM vs python-control",
                dm.gain_margin,
                c.control_disk_gain_margin,
            );
            close(
                n,
                "PM vs python-control",
                dm.phase_margin_deg,
                c.control_disk_phase_margin_deg,
            );
        } else {
            assert!(
                dm.alpha <= c.control_disk_alpha * (1.0 + 1e-9),
                "{n}: above μ"
            );
        }
        // σ(T_DFL) by our SVD at the picked frequencies, from the frequency response of L_DFL
        let resp = ltrmpc::lti::freqresp(&ld, &c.t_dfl_sigma.omega).expect("freqresp");
        for (lz, want) in resp.iter().zip(&c.t_dfl_sigma.sigma) {
            let nl = lz.nrows();
            let i_plus = nalgebra::DMatrix::<num_complex::Complex64>::identity(nl, nl) + lz;
            let t = i_plus.lu().solve(lz).expect("I + L regular");
            let mut sv: Vec<f64> = t.singular_values().iter().copied().collect();
            sv.sort_by(|a, b| b.total_cmp(a));
            for (a, b) in sv.iter().zip(want) {
                close(n, "σ(T_DFL)", *a, *b);
            }
        }
    }
}

/// An infinite disk margin (α ≥ 2) survives the JSON round trip of a report (`null` ↔ +∞).
#[test]
fn infinite_disk_margin_round_trips_through_json() {
    let dm = tuning::DiskMargin::from_peak(0.5);
    assert!(dm.gain_margin.is_infinite() && (dm.alpha - 4.0).abs() < 1e-15);
    let text = serde_json::to_string(&dm).expect("serialises");
    assert!(text.contains("null"), "{text}");
    let back: tuning::DiskMargin = serde_json::from_str(&text).expect("reads back");
    assert_eq!(back, dm);
}
