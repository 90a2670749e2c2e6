//! Offset-free where claimed (docs/method.md §2, §4, §7): the Wood–Berry column (fixture
//! `fixtures/wood_berry.json`, by `scripts/fixtures/gen_wood_berry.py`) in closed loop with each
//! observer design, a set-point step and then a constant input or output disturbance at steady
//! state; and small plants where an output disturbance (`C_dk ≠ 0`) must be rejected by the
//! tracking and the regulator forms, with fixed and scheduled B. Run with `--nocapture` for the
//! figures quoted in docs/method.md.

use std::sync::Arc;

use ltrmpc::lti::{self, Mat};
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::tuning::{
    self, DisturbanceModel, Formulation, GainTable, ObserverSpec, Plant, TunedController,
    TuningSpec, WeightPreset,
};
use serde::Deserialize;

use crate::common::{load, FixMat};

#[derive(Deserialize)]
struct WoodBerry {
    a: FixMat,
    b: FixMat,
    c: FixMat,
    dc_gain: FixMat,
    gain: Vec<Vec<f64>>,
    ts: f64,
    step_u1: FixMat,
    step_u2: FixMat,
}

fn wood_berry() -> (WoodBerry, Plant) {
    let f: WoodBerry = load("wood_berry.json");
    let plant = Plant {
        a: f.a.mat(),
        b: f.b.mat(),
        c_meas: f.c.mat(),
        c_control: f.c.mat(),
        input_gain: Vec::new(),
    };
    (f, plant)
}

#[test]
fn wood_berry_fixture_is_the_published_column() {
    let (f, plant) = wood_berry();
    assert_eq!(plant.nstates(), 12);
    // DC gain −C A⁻¹ B against scipy's and the published gains (the Padé factors have unit DC gain)
    let ainv_b = plant.a.clone().lu().solve(&plant.b).expect("A invertible");
    let dc = -(&plant.c_meas * ainv_b);
    let fix = f.dc_gain.mat();
    for i in 0..2 {
        for j in 0..2 {
            assert!((dc[(i, j)] - fix[(i, j)]).abs() < 1e-10, "DC gain {i}{j}");
            assert!(
                (dc[(i, j)] - f.gain[i][j]).abs() < 1e-9,
                "published gain {i}{j}"
            );
        }
    }
    // ZOH unit step responses at Ts = 1 min against scipy's cont2discrete
    let (ad, bd) = lti::zoh(&plant.a, &plant.b, f.ts).expect("zoh");
    for (j, step) in [f.step_u1.mat(), f.step_u2.mat()].iter().enumerate() {
        let mut x = vec![0.0; 12];
        let mut worst = 0.0f64;
        for k in 0..step.ncols() {
            let y = mat_vec(&plant.c_meas, &x);
            for i in 0..2 {
                worst = worst.max((y[i] - step[(i, k)]).abs());
            }
            let mut next = mat_vec(&ad, &x);
            for (n, r) in next.iter_mut().enumerate() {
                *r += bd[(n, j)];
            }
            x = next;
        }
        assert!(worst < 1e-9, "step response of u{}: {worst:e}", j + 1);
    }
}

fn mat_vec(m: &Mat, x: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * x[j]).sum())
        .collect()
}

/// An observer design of the study.
#[derive(Clone, Copy, Debug)]
enum Design {
    /// A Kalman baseline with the default covariances (`observer::kalman_defaults`).
    Kalman(DisturbanceModel),
    /// A Kalman baseline that trusts the plant model: process noise `Ts·diag(q_n I_n, I_d)`,
    /// measurement noise `1e-2 I` (the usual offset-free tuning: the disturbances are the
    /// uncertain part).
    KalmanTrusting(DisturbanceModel, f64),
    /// A loop-shaped J with the preset at ω_B.
    Shaped(WeightPreset, f64),
}

/// `Ts·diag(q_n I_n, I_d)` with `d = m` (input integrators) or `l = m` (output integrators: the
/// square plants here have every output integrator).
fn trusting_covariance(n: usize, m: usize, dist: DisturbanceModel, q_n: f64, ts: f64) -> Mat {
    let d = if dist == DisturbanceModel::None { 0 } else { m };
    let mut q = Mat::identity(n + d, n + d) * ts;
    for i in 0..n {
        q[(i, i)] = q_n * ts;
    }
    q
}

fn spec_for(design: Design, plant: &Plant, ts: f64, formulation: Formulation) -> TuningSpec {
    let (n, m) = (plant.nstates(), plant.ninputs());
    let observer = match design {
        Design::Kalman(disturbance) => ObserverSpec::Kalman {
            process_noise: None,
            measurement_noise: None,
            disturbance,
        },
        Design::KalmanTrusting(disturbance, q_n) => ObserverSpec::Kalman {
            process_noise: Some(trusting_covariance(n, m, disturbance, q_n, ts)),
            measurement_noise: None,
            disturbance,
        },
        Design::Shaped(preset, bandwidth) => ObserverSpec::LoopShaping {
            bandwidth,
            preset,
            integral_bandwidth: 0.5 * bandwidth,
            gamma_factor: 1.1,
            w1: None,
            w2: None,
            input_weight: None,
        },
    };
    TuningSpec {
        sample_time: ts,
        horizon: 30,
        rho: 1e-2,
        observer,
        discretization: tuning::Discretization::Zoh,
        formulation,
        estimate: tuning::EstimateForm::Filtered,
        bounds: tuning::input_bounds(vec![-BOUND; m], vec![BOUND; m], m).expect("bounds"),
        rate_bounds: None,
        output_bounds: None,
    }
}

/// The input bounds of the constrained form, ±100: wide enough never to bind (asserted per run), so
/// the Clarabel law solves the unconstrained problem (the set-point and the disturbances need
/// |u| ≲ 0.2 at steady state; the moves of ρ = 1e-2 reach a few units at the disturbance step).
const BOUND: f64 = 100.0;

/// Which disturbance steps in at `t_d`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Disturbance {
    /// Added to the plant input.
    Input,
    /// Added to the measured (= controlled) outputs.
    Output,
}

/// A closed-loop run: errors `r − y` per sample, and what the QP did.
struct Run {
    err: Vec<Vec<f64>>,
    active_bounds: u32,
    peak_u: f64,
}

/// `|r − y|_∞` settles below `tol` for good: minutes after `from` (None if it never does).
fn settling(run: &Run, from: usize, tol: f64, ts: f64) -> Option<f64> {
    let e = &run.err;
    let last_bad = (from..e.len())
        .rev()
        .find(|&k| e[k].iter().any(|v| v.abs() >= tol));
    match last_bad {
        None => Some(0.0),
        Some(k) if k + 1 < e.len() => Some((k + 1 - from) as f64 * ts),
        Some(_) => None,
    }
}

/// `Σ_k |r − y|_1 Ts` from sample `from` on.
fn iae(run: &Run, from: usize, ts: f64) -> f64 {
    run.err[from..]
        .iter()
        .map(|e| e.iter().map(|v| v.abs()).sum::<f64>() * ts)
        .sum()
}

/// The loop with an exact ZOH plant: `x⁺ = A_d x + B_d (k(|u|)·u + d_in)` (`k` the plant's gain
/// tables, if any), `y = C x + d_out`; the
/// reference `r` from sample 0, the disturbance `d` from sample `k_d` on, `steps` samples.
#[allow(clippy::too_many_arguments)]
fn run_loop(
    ctrl: &Arc<TunedController>,
    truth: &Plant,
    solver: SolverKind,
    r: &[f64],
    kind: Disturbance,
    d: &[f64],
    k_d: usize,
    steps: usize,
) -> Run {
    let ts = ctrl.spec.sample_time;
    let prep = Arc::new(Prepared::new(ctrl.clone()).expect("prepared"));
    let mut session = Session::open(prep, solver, &[], &[]).expect("session");
    let (ad, bd) = lti::zoh(&truth.a, &truth.b, ts).expect("zoh");
    let (n, m) = (truth.nstates(), truth.ninputs());
    let mut x = vec![0.0; n];
    let mut err = Vec::with_capacity(steps);
    let mut active = 0;
    let mut peak_u = 0.0f64;
    for k in 0..steps {
        let on = k >= k_d;
        let mut y = mat_vec(&truth.c_meas, &x);
        if on && kind == Disturbance::Output {
            y.iter_mut().zip(d).for_each(|(v, dv)| *v += dv);
        }
        let z: Vec<f64> = if kind == Disturbance::Output {
            // the controlled outputs are the measured ones here, disturbance included
            y.clone()
        } else {
            mat_vec(&truth.c_control, &x)
        };
        err.push(
            z.iter()
                .enumerate()
                .map(|(i, zi)| r.get(i).copied().unwrap_or(0.0) - zi)
                .collect(),
        );
        let reference: &[f64] = if ctrl.spec.formulation == Formulation::Regulator {
            &[]
        } else {
            r
        };
        let out = session
            .step(k as u64 + 1, &y, reference, None)
            .expect("step");
        active += out.active_bounds;
        peak_u = out.u.iter().fold(peak_u, |a, v| a.max(v.abs()));
        let mut w: Vec<f64> = out
            .u
            .iter()
            .enumerate()
            .map(|(j, &u)| truth.input_gain.get(j).map_or(1.0, |t| t.relative(u)) * u)
            .collect();
        if on && kind == Disturbance::Input {
            w.iter_mut().zip(d).for_each(|(v, dv)| *v += dv);
        }
        let mut next = mat_vec(&ad, &x);
        for (i, v) in next.iter_mut().enumerate() {
            *v += (0..m).map(|j| bd[(i, j)] * w[j]).sum::<f64>();
        }
        x = next;
    }
    Run {
        err,
        active_bounds: active,
        peak_u,
    }
}

const K_D: usize = 300;
/// 300 min after the disturbance, inclusive.
const STEPS: usize = K_D + 301;
const D_IN: [f64; 2] = [0.05, -0.05];

/// The output disturbance with the open-loop effect of `D_IN`: `G(0)·D_IN` = (1.585, 1.3).
fn d_out(plant: &Plant) -> Vec<f64> {
    let ainv_b = plant.a.clone().lu().solve(&plant.b).expect("A invertible");
    let g0 = -(&plant.c_meas * ainv_b);
    mat_vec(&g0, &D_IN)
}

fn name(d: Design) -> String {
    let k = |m: DisturbanceModel| match m {
        DisturbanceModel::None => "kalman_nominal",
        DisturbanceModel::InputIntegrators => "kalman_input_integrators",
        DisturbanceModel::OutputIntegrators => "kalman_output_integrators",
    };
    match d {
        Design::Kalman(m) => k(m).into(),
        Design::KalmanTrusting(m, q) => format!("{} (q_n {q:e})", k(m)),
        Design::Shaped(p, w) => format!("{p:?} ω_B={w}"),
    }
}

/// What a Wood–Berry run shows after the disturbance.
struct Figures {
    /// Minutes until `|r − y|_∞ < 0.05` for good.
    settle_005: Option<f64>,
    /// Minutes until `|r − y|_∞ < 1e-3` for good.
    settle_1e3: Option<f64>,
    /// `|r − y|_∞` 300 min after the disturbance.
    final_err: f64,
    /// `Σ |r − y|_1 Ts` after the disturbance (minutes).
    iae: f64,
    /// The tuning's warnings.
    warnings: Vec<String>,
}

fn wood_berry_case(design: Design, solver: SolverKind, kind: Disturbance) -> Figures {
    let (f, plant) = wood_berry();
    let spec = spec_for(design, &plant, f.ts, Formulation::Tracking);
    let ctrl = Arc::new(tuning::tune_without_sweep(&plant, &spec).expect("Wood–Berry tunes"));
    let d = match kind {
        Disturbance::Input => D_IN.to_vec(),
        Disturbance::Output => d_out(&plant),
    };
    let run = run_loop(&ctrl, &plant, solver, &[1.0, 0.0], kind, &d, K_D, STEPS);
    assert_eq!(
        run.active_bounds, 0,
        "the ±{BOUND} input bounds must not bind"
    );
    println!("  peak |u| {:.3}", run.peak_u);
    let last = run.err.last().expect("samples");
    let fig = Figures {
        settle_005: settling(&run, K_D, 0.05, f.ts),
        settle_1e3: settling(&run, K_D, 1e-3, f.ts),
        final_err: last.iter().fold(0.0f64, |a, v| a.max(v.abs())),
        iae: iae(&run, K_D, f.ts),
        warnings: ctrl.diagnostics.warnings.clone(),
    };
    println!(
        "Wood–Berry {:<44} {solver:?}, {kind:?} disturbance: |r−y| < 0.05 after {:?} min, < 1e-3 after {:?} min, \
         at +300 min {:.2e}, IAE {:.2} (γ_min {:.3})",
        name(design),
        fig.settle_005,
        fig.settle_1e3,
        fig.final_err,
        fig.iae,
        ctrl.diagnostics.gamma_min,
    );
    fig
}

fn not_offset_free(w: &[String]) -> bool {
    w.iter().any(|s| s.starts_with("not offset-free"))
}

/// The acceptance of the fidelity issue: the designs documented as offset-free reject a constant
/// input and a constant output disturbance on the Wood–Berry column, unconstrained and by Clarabel.
#[test]
fn wood_berry_offset_free_designs_reject_constant_disturbances() {
    for solver in [SolverKind::UnconstrainedLs, SolverKind::ClarabelQp] {
        for kind in [Disturbance::Input, Disturbance::Output] {
            for dist in [
                DisturbanceModel::OutputIntegrators,
                DisturbanceModel::InputIntegrators,
            ] {
                let design = Design::KalmanTrusting(dist, 1e-3);
                let fig = wood_berry_case(design, solver, kind);
                assert!(
                    fig.settle_1e3.is_some_and(|t| t <= 150.0),
                    "{}: |r − y| < 1e-3 after {:?} min",
                    name(design),
                    fig.settle_1e3
                );
                assert!(!not_offset_free(&fig.warnings), "{:?}", fig.warnings);
            }
            let design = Design::Shaped(WeightPreset::InputDisturbance, 0.1);
            let fig = wood_berry_case(design, solver, kind);
            assert!(
                fig.settle_005.is_some_and(|t| t <= 100.0),
                "input_disturbance: |r − y| < 0.05 after {:?} min",
                fig.settle_005
            );
            assert!(
                fig.final_err < 1e-3,
                "input_disturbance: {:e}",
                fig.final_err
            );
            assert!(!not_offset_free(&fig.warnings), "{:?}", fig.warnings);
        }
    }
}

/// The other figures of docs/method.md §2/§7 (printed; the designs without integral action
/// must keep an offset and say so).
#[test]
fn wood_berry_other_designs() {
    for kind in [Disturbance::Input, Disturbance::Output] {
        for design in [
            Design::Kalman(DisturbanceModel::OutputIntegrators),
            Design::Kalman(DisturbanceModel::InputIntegrators),
            Design::Shaped(WeightPreset::InputDisturbance, 0.3),
            Design::Shaped(WeightPreset::InputDisturbance, 1.0),
            Design::Shaped(WeightPreset::Inverse, 0.1),
        ] {
            let fig = wood_berry_case(design, SolverKind::UnconstrainedLs, kind);
            // offset-free on this plant (l = m = 2 integrating disturbance directions)
            assert!(
                fig.final_err < 1e-3,
                "{}: {:e}",
                name(design),
                fig.final_err
            );
            assert!(!not_offset_free(&fig.warnings), "{:?}", fig.warnings);
        }
        for design in [
            Design::Kalman(DisturbanceModel::None),
            Design::Shaped(WeightPreset::Static, 0.1),
        ] {
            let fig = wood_berry_case(design, SolverKind::UnconstrainedLs, kind);
            assert!(
                fig.final_err > 0.05,
                "{}: {:e}",
                name(design),
                fig.final_err
            );
            assert!(not_offset_free(&fig.warnings), "{:?}", fig.warnings);
        }
    }
}

/// A small square plant (2 inputs, 2 measured = controlled outputs), optionally with gain tables.
fn small_plant(scheduled: bool) -> Plant {
    let table = GainTable {
        abs_input: vec![0.0, 0.2, 2.0],
        relative_gain: vec![1.0, 0.8, 0.5],
    };
    Plant {
        a: Mat::from_row_slice(2, 2, &[-1.0, 0.3, 0.0, -0.5]),
        b: Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.2, 0.8]),
        c_meas: Mat::identity(2, 2),
        c_control: Mat::identity(2, 2),
        input_gain: if scheduled {
            vec![table.clone(), table]
        } else {
            Vec::new()
        },
    }
}

/// A constant output disturbance (`C_dk ≠ 0`: `kalman_output_integrators`) is rejected by the
/// tracking and the regulator forms, with fixed and scheduled B, unconstrained and by Clarabel.
#[test]
fn output_disturbance_is_rejected_by_both_forms() {
    let d = [0.3, -0.2];
    for scheduled in [false, true] {
        let plant = small_plant(scheduled);
        for formulation in [Formulation::Tracking, Formulation::Regulator] {
            let design = Design::Kalman(DisturbanceModel::OutputIntegrators);
            let mut spec = spec_for(design, &plant, 0.1, formulation);
            spec.horizon = 20;
            let ctrl = Arc::new(tuning::tune_without_sweep(&plant, &spec).expect("tunes"));
            assert_eq!(
                ctrl.observer.c_dk.ncols(),
                2,
                "an integrator on each output"
            );
            let r = if formulation == Formulation::Tracking {
                vec![0.5, -0.2]
            } else {
                Vec::new()
            };
            for solver in [SolverKind::UnconstrainedLs, SolverKind::ClarabelQp] {
                let run = run_loop(&ctrl, &plant, solver, &r, Disturbance::Output, &d, 100, 500);
                let before = run.err[99].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let jump = run.err[100].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let last = run.err[499].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                println!(
                    "small plant, scheduled {scheduled}, {formulation:?}, {solver:?}: |r − y| {before:.2e} before, \
                     {jump:.2e} at the step, {last:.2e} 40 s later"
                );
                assert!(
                    before < 1e-3,
                    "set-point reached before the disturbance: {before:e}"
                );
                assert!(jump > 0.1, "the disturbance shows at first");
                assert!(last < 1e-6, "rejected: {last:e}");
            }
        }
    }
}

/// The regulator form steers to the steady-state target of the disturbance estimate: an input
/// disturbance (`kalman_input_integrators`, through X_k) and the loop-shaped `input_disturbance`
/// both end with y = 0, fixed and scheduled B.
#[test]
fn regulator_rejects_input_disturbances_through_the_target() {
    let d = [0.2, 0.1];
    for scheduled in [false, true] {
        let plant = small_plant(scheduled);
        for design in [
            Design::Kalman(DisturbanceModel::InputIntegrators),
            Design::Shaped(WeightPreset::InputDisturbance, 2.0),
        ] {
            let mut spec = spec_for(design, &plant, 0.1, Formulation::Regulator);
            spec.horizon = 20;
            let ctrl = Arc::new(tuning::tune_without_sweep(&plant, &spec).expect("tunes"));
            let run = run_loop(
                &ctrl,
                &plant,
                SolverKind::UnconstrainedLs,
                &[],
                Disturbance::Input,
                &d,
                0,
                600,
            );
            let last = run.err[599].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            println!(
                "regulator, scheduled {scheduled}, {}: |y| {last:.2e} after 60 s",
                name(design)
            );
            assert!(last < 1e-6, "{}: {last:e}", name(design));
        }
    }
}

/// The warning follows the design on the plant: on the quadrotor `input_disturbance` is
/// offset-free and `inverse` (integrators along `An C_meas⁺`, not where the inputs enter) is not.
#[test]
fn quadrotor_warns_for_inverse_only() {
    let plant = ltrmpc::quadrotor::plant();
    for (preset, warns) in [
        (WeightPreset::InputDisturbance, false),
        (WeightPreset::Inverse, true),
        (WeightPreset::Static, true),
    ] {
        let ctrl = tuning::tune_without_sweep(&plant, &ltrmpc::quadrotor::spec(preset))
            .expect("quadrotor tunes");
        let gain = tuning::observer::steady_state_offset_gain(&ctrl.observer, &plant.c_control);
        println!("quadrotor {preset:?}: steady-state offset gain {gain:?}");
        assert_eq!(
            not_offset_free(&ctrl.diagnostics.warnings),
            warns,
            "{preset:?}: {:?}",
            ctrl.diagnostics.warnings
        );
    }
}

/// The rescaled regulator with a target (scheduled B, docs/method.md §9) is the regulator built
/// from the scaled model: same `F_x`, same first-move gains (the target of a square plant is
/// unique, so `u_s → D⁻¹ u_s` is that model's target).
#[test]
fn rescaled_target_equals_the_target_of_the_scaled_model() {
    use ltrmpc::mpc::{PredictionModel, RegulatorQp, RegulatorWeights};
    let a = Mat::from_row_slice(2, 2, &[0.9, 0.05, 0.0, 0.95]);
    let b = Mat::from_row_slice(2, 2, &[0.1, 0.0, 0.02, 0.08]);
    let x = Mat::from_row_slice(2, 2, &[0.1, 0.0, 0.0, 0.08]);
    let ad = Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.9]);
    let c = Mat::identity(2, 2);
    let c_dk = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let model = PredictionModel::new(a, b.clone(), x, ad, c.clone(), c.clone())
        .and_then(|m| m.with_measured_disturbance(&c_dk))
        .expect("model")
        .with_steady_state_target(true);
    let w = RegulatorWeights::paper(&model, 1e-2, Mat::identity(2, 2)).expect("weights");
    let qp = RegulatorQp::new(&model, &w, 8).expect("regulator");
    let t = qp.target().expect("a target");
    assert!(t.residual < 1e-12, "square plant: exact target");
    let d = [0.7, 1.3];
    let rescaled = qp.scaled(&d).expect("scaled").expect("accurate factor");
    let mut bd = b.clone();
    for (j, f) in d.iter().enumerate() {
        bd.column_mut(j).scale_mut(*f);
    }
    let direct = RegulatorQp::new(&model.with_input_matrix(bd).expect("B D"), &w, 8).expect("qp");
    let rel = |p: &Mat, q: &Mat| (p - q).amax() / q.amax();
    assert!(
        rel(rescaled.f_x(), direct.f_x()) < 1e-12,
        "F_x {:e}",
        rel(rescaled.f_x(), direct.f_x())
    );
    let (g1, g2) = (rescaled.gains().g_x(), direct.gains().g_x());
    assert!(rel(g1, g2) < 1e-9, "G_x {:e}", rel(g1, g2));
    // the target makes the x_d gains differ from the paper's regulator (the check can fail)
    let paper =
        RegulatorQp::new(&model.clone().with_steady_state_target(false), &w, 8).expect("qp");
    assert!(rel(qp.gains().g_x(), paper.gains().g_x()) > 1e-3);
}
