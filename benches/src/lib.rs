//! Shared set-up of the criterion benchmarks in `benches/benches/` and of the `export-qp` tool:
//! the quadrotor controller and its recorded closed-loop runs (QUADROTOR.md, illustrative
//! stand-in numbers), seeded random plants for the scaling benchmarks, and replay helpers.

use std::sync::Arc;
use std::time::Instant;

use ltrmpc::lti::Mat;
use ltrmpc::mpc::Law;
use ltrmpc::qp_sequence::{record_tracking, LoopStep, Recording};
use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, ReferenceSpec, StepChange};
use ltrmpc::session::SolverKind;
use ltrmpc::sim::{quadrotor_truth, TruePlant};
use ltrmpc::study::TrackingParams;
use ltrmpc::tuning::{
    self, Discretization, EstimateForm, Formulation, InputBounds, ObserverSpec, Plant,
    TunedController, TuningSpec, WeightPreset,
};
use rand_core::{Rng, SeedableRng};
use rand_xorshift::XorShiftRng;

/// The W1 preset of every benchmarked controller: `input_disturbance` (integrators where the
/// inputs enter; works on the quadrotor and on the random plants, which `inverse` refuses when a
/// cancelled mode is not strictly stable).
pub const PRESET: WeightPreset = WeightPreset::InputDisturbance;

/// The quadrotor spec of QUADROTOR.md (N = 50 unless `horizon` says otherwise).
pub fn quadrotor_spec(horizon: usize) -> TuningSpec {
    TuningSpec {
        horizon,
        ..quadrotor::spec(PRESET)
    }
}

/// The paper's quadrotor controller at horizon `horizon` (tuned without the loop sweep); with
/// `scheduled` false the plant's input-gain tables are dropped, so the controller predicts with
/// the nominal `B` (fixed gains, fixed `H`).
pub fn quadrotor_controller(horizon: usize, scheduled: bool) -> Arc<TunedController> {
    let mut plant = quadrotor::plant();
    if !scheduled {
        plant.input_gain.clear();
    }
    Arc::new(tuning::tune_without_sweep(&plant, &quadrotor_spec(horizon)).expect("quadrotor tunes"))
}

/// The tracking-study parameters of a quadrotor run: the true plant of QUADROTOR.md and the
/// normal or aggressive waypoint reference (over its whole duration).
pub fn quadrotor_params(aggressive: bool) -> TrackingParams {
    TrackingParams::new(quadrotor_truth(), quadrotor_reference(aggressive))
}

/// The closed-loop run of the tracking study with Clarabel in the loop, recorded.
pub fn record(ctrl: &Arc<TunedController>, params: &TrackingParams, what: &str) -> Recording {
    record_tracking(Arc::clone(ctrl), params, SolverKind::ClarabelQp, what).expect("recorded run")
}

/// The steps of a recording at which the QP solver was called.
pub fn solver_steps(rec: &Recording) -> Vec<LoopStep> {
    rec.steps
        .iter()
        .filter(|s| s.solver_called)
        .cloned()
        .collect()
}

/// One step of a replay: step `law` on `steps[*k % len]` and advance `k`.
pub fn replay_step<L: Law + ?Sized>(law: &mut L, steps: &[LoopStep], k: &mut usize, u: &mut [f64]) {
    let s = &steps[*k % steps.len()];
    *k += 1;
    std::hint::black_box(law.step(&s.x, &s.u_prev, &s.reference, u).expect("step"));
}

/// Per-step wall times (µs) of `passes` replays of `steps` through `law`, each step timed on its
/// own.
pub fn timed_steps<L: Law + ?Sized>(law: &mut L, steps: &[LoopStep], passes: usize) -> Vec<f64> {
    let mut u = vec![0.0; law.qp().n_inputs()];
    let mut t = Vec::with_capacity(passes * steps.len());
    for _ in 0..passes {
        for s in steps {
            let start = Instant::now();
            std::hint::black_box(
                law.step(&s.x, &s.u_prev, &s.reference, &mut u)
                    .expect("step"),
            );
            t.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    t
}

/// Nearest-rank percentile `q ∈ (0, 1]` of `v` (NaN when empty).
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1]
}

/// Standard normal samples from a seeded xorshift generator (Box–Muller).
struct Normal(XorShiftRng);

impl Normal {
    fn new(seed: u64) -> Self {
        Self(XorShiftRng::seed_from_u64(seed))
    }

    fn uniform(&mut self) -> f64 {
        ((self.0.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn sample(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// A seeded random continuous plant with `n` states, `m` inputs and `l` measured outputs (also
/// the controlled outputs, p = l). `A = S Λ S⁻¹` with `Λ` block diagonal: damped oscillatory
/// pairs `σ ± jω` (σ ∈ [−2, −0.3], ω ∈ [0.3, 3] rad/s), a real pole in [−3, −0.3] when `n` is
/// odd, and one mildly unstable pair `0.05 ± 0.4j`; `S = I + G/√n` with `G` standard normal;
/// `B`, `C` standard normal (stabilisable and detectable with probability one; the tuning
/// checks). `B` is scaled so that the static gain `‖C A⁻¹ B‖` is about 2.
pub fn random_plant(n: usize, m: usize, l: usize, seed: u64) -> Plant {
    assert!(n >= 2, "random_plant needs at least two states");
    let mut g = Normal::new(seed);
    let mut lambda = Mat::zeros(n, n);
    let mut i = 0;
    let mut first = true;
    while i + 1 < n {
        let (sigma, omega) = if first {
            (0.05, 0.4)
        } else {
            (g.between(-2.0, -0.3), g.between(0.3, 3.0))
        };
        first = false;
        lambda[(i, i)] = sigma;
        lambda[(i + 1, i + 1)] = sigma;
        lambda[(i, i + 1)] = omega;
        lambda[(i + 1, i)] = -omega;
        i += 2;
    }
    if i < n {
        lambda[(i, i)] = g.between(-3.0, -0.3);
    }
    let scale = 1.0 / (n as f64).sqrt();
    let s = Mat::identity(n, n) + Mat::from_fn(n, n, |_, _| scale * g.sample());
    let s_inv = s.clone().try_inverse().expect("S invertible");
    let a = &s * lambda * s_inv;
    let mut b = Mat::from_fn(n, m, |_, _| g.sample());
    let c = Mat::from_fn(l, n, |_, _| g.sample());
    let dc = &c * a.clone().try_inverse().expect("A invertible") * &b;
    let gain = dc.norm() / ((l * m) as f64).sqrt();
    b *= 2.0 / gain.max(1e-12);
    Plant {
        a,
        b,
        c_meas: c.clone(),
        c_control: c,
        input_gain: Vec::new(),
    }
}

/// The spec of the random plants: Ts = 60 ms, N = `horizon`, ω_B = 1 rad/s, ρ = 1e-3, tracking,
/// filtered estimate, ZOH, ±1 bounds, [`PRESET`].
pub fn random_spec(m: usize, horizon: usize) -> TuningSpec {
    TuningSpec {
        sample_time: 0.06,
        horizon,
        rho: 1e-3,
        observer: ObserverSpec::LoopShaping {
            bandwidth: 1.0,
            preset: PRESET,
            integral_bandwidth: 0.5,
            gamma_factor: 1.1,
            w1: None,
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Tracking,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(m),
    }
}

/// The random plant as the true plant of a study: no mismatch or disturbance, noise σ = 0.01 on
/// every output (seed 1), ±1 actuator bounds.
pub fn random_truth(plant: &Plant) -> TruePlant {
    let (n, m, l) = (plant.n(), plant.m(), plant.l());
    TruePlant {
        a: plant.a.clone(),
        b: plant.b.clone(),
        coupling: Mat::zeros(n, m),
        c_meas: plant.c_meas.clone(),
        c_control: plant.c_control.clone(),
        input_gain: Vec::new(),
        gain_factor: vec![1.0; m],
        disturbance: vec![0.0; m],
        lower: vec![-1.0; m],
        upper: vec![1.0; m],
        noise_std: vec![0.01; l],
        seed: 1,
        x0: Vec::new(),
    }
}

/// Set-point steps for a random plant that the ±1 bounds allow in steady state but not in the
/// transient: `r = G(0) u_ss` with `u_ss = ±0.6` alternating per input, at 0.6 s, then `−r` at
/// 6 s; 12 s in all.
pub fn random_reference(plant: &Plant) -> ReferenceSpec {
    let m = plant.m();
    let u_ss = nalgebra::DVector::from_fn(m, |i, _| if i % 2 == 0 { 0.6 } else { -0.6 });
    let dc = -(&plant.c_control * plant.a.clone().try_inverse().expect("A invertible") * &plant.b);
    let r: Vec<f64> = (dc * u_ss).iter().copied().collect();
    ReferenceSpec::Steps {
        initial: vec![0.0; plant.p()],
        steps: vec![
            StepChange {
                time: 0.6,
                value: r.clone(),
            },
            StepChange {
                time: 6.0,
                value: r.iter().map(|v| -v).collect(),
            },
        ],
        duration: 12.0,
    }
}

/// A random plant of order `n` (4 inputs, 4 outputs, seed `1000 + n`), its controller at
/// `horizon` and its recorded Clarabel run on [`random_reference`].
pub fn random_case(n: usize, horizon: usize) -> (Plant, Arc<TunedController>, Recording) {
    let plant = random_plant(n, 4, 4, 1000 + n as u64);
    let ctrl = Arc::new(
        tuning::tune_without_sweep(&plant, &random_spec(4, horizon)).expect("random plant tunes"),
    );
    let params = TrackingParams::new(random_truth(&plant), random_reference(&plant));
    let rec = record(&ctrl, &params, &format!("random plant n = {n}"));
    (plant, ctrl, rec)
}
