//! Shared set-up of the criterion benchmarks in `benches/benches/` and of the `export-qp` tool:
//! the quadrotor controller and its recorded closed-loop runs (docs/quadrotor.md, illustrative
//! stand-in numbers), seeded random plants for the scaling benchmarks, and replay helpers.

pub mod echo;

use std::sync::Arc;
use std::time::Instant;

use ltrmpc::lti::Mat;
use ltrmpc::mpc::ClarabelSettings;
use ltrmpc::mpc::InputBounds;
use ltrmpc::mpc::Law;
use ltrmpc::qp_sequence::{record_tracking_with, LoopStep, Recording};
use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, ReferenceSpec, StepChange};
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::sim::{quadrotor_truth, TruePlant};
use ltrmpc::study::TrackingParams;
use ltrmpc::tuning::{
    self, Discretization, EstimateForm, Formulation, ObserverSpec, Plant, TunedController,
    TuningSpec, WeightPreset,
};
use rand_core::{Rng, SeedableRng};
use rand_xorshift::XorShiftRng;

/// The W1 preset of every benchmarked controller: `input_disturbance` (integrators where the
/// inputs enter, so a constant input disturbance is a constant disturbance state; the preset the
/// studies use on the quadrotor, and it tunes the random plants too).
pub const PRESET: WeightPreset = WeightPreset::InputDisturbance;

/// The quadrotor spec of docs/quadrotor.md (N = 50 unless `horizon` says otherwise).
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

/// The tracking-study parameters of a quadrotor run: the true plant of docs/quadrotor.md and the
/// normal or aggressive waypoint reference (over its whole duration).
pub fn quadrotor_params(aggressive: bool) -> TrackingParams {
    TrackingParams::new(quadrotor_truth(), quadrotor_reference(aggressive))
}

/// The closed-loop run of the tracking study with Clarabel in the loop, recorded; every step that
/// misses the unconstrained shortcut is a Clarabel solve ([`ClarabelSettings::ipm_only`]), so
/// the recorded QP steps are exactly the steps at which a bound binds over the horizon.
pub fn record(ctrl: &Arc<TunedController>, params: &TrackingParams, what: &str) -> Recording {
    record_tracking_with(
        Arc::clone(ctrl),
        params,
        SolverKind::ClarabelQp,
        Some(ClarabelSettings::ipm_only()),
        what,
    )
    .expect("recorded run")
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
    let mut u = vec![0.0; law.qp().ninputs()];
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

/// Each step's fastest of the `passes` replays in `timed` (as [`timed_steps`] returns them,
/// pass after pass over `len` steps): a slow patch of the host then costs a step one pass.
pub fn best_per_step(timed: &[f64], len: usize) -> Vec<f64> {
    let mut best = vec![f64::INFINITY; len];
    for (k, t) in timed.iter().enumerate() {
        let b = &mut best[k % len.max(1)];
        *b = b.min(*t);
    }
    best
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
}

/// A seeded random continuous plant with `n` states and `m` inputs, measured and controlled
/// outputs `y = z = Bᵀ x` (l = p = m): `A = −(0.3 I + G Gᵀ/n)/2 + 1.5 (K − Kᵀ)/√(2n)` with `G`,
/// `K` and `B` standard normal. `A + Aᵀ < 0`, so the plant is stable and, with `C = Bᵀ`,
/// passive: its transmission zeros lie in the closed left half plane (a random square plant with
/// a dense `C` generically has right-half-plane zeros, which the cheap-control tracking MPC tries
/// to invert: its unconstrained closed loop was unstable on every seed tried). Real parts of the
/// poles about −0.15 … −2.2, imaginary parts up to about ±3 rad/s. `B` is scaled so that the
/// static gain `‖Bᵀ(−A)⁻¹B‖_F / m` is 2.
pub fn random_plant(n: usize, m: usize, seed: u64) -> Plant {
    assert!(n >= 1 && m >= 1, "random_plant needs states and inputs");
    let mut g = Normal::new(seed);
    let gm = Mat::from_fn(n, n, |_, _| g.sample());
    let km = Mat::from_fn(n, n, |_, _| g.sample());
    let sym = (Mat::identity(n, n) * 0.3 + &gm * gm.transpose() / n as f64) * 0.5;
    let skew = (&km - km.transpose()) * (1.5 / (2.0 * n as f64).sqrt());
    let a = skew - sym;
    let mut b = Mat::from_fn(n, m, |_, _| g.sample());
    let dc = b.transpose() * (-a.clone()).try_inverse().expect("A invertible") * &b;
    let gain = dc.norm() / m as f64;
    b *= (2.0 / gain.max(1e-12)).sqrt();
    let c = b.transpose();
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
            input_weight: None,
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

/// The random plant as the true plant of a study: no mismatch or disturbance, noise σ = 0.01 on
/// every output (seed 1), ±1 actuator bounds.
pub fn random_truth(plant: &Plant) -> TruePlant {
    let (n, m, l) = (plant.nstates(), plant.ninputs(), plant.noutputs());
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
    let m = plant.ninputs();
    let u_ss = nalgebra::DVector::from_fn(m, |i, _| if i % 2 == 0 { 0.6 } else { -0.6 });
    let dc = -(&plant.c_control * plant.a.clone().try_inverse().expect("A invertible") * &plant.b);
    let r: Vec<f64> = (dc * u_ss).iter().copied().collect();
    ReferenceSpec::Steps {
        initial: vec![0.0; plant.ncontrolled()],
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
    let plant = random_plant(n, 4, 1000 + n as u64);
    let ctrl = Arc::new(
        tuning::tune_without_sweep(&plant, &random_spec(4, horizon)).expect("random plant tunes"),
    );
    let params = TrackingParams::new(random_truth(&plant), random_reference(&plant));
    let rec = record(&ctrl, &params, &format!("random plant n = {n}"));
    (plant, ctrl, rec)
}

/// The quadrotor controller of the limits benchmark and fixture: N = `horizon`, scheduled B,
/// rate limits ±0.15 per sample, a soft position limit ±1.6 m (weight 50) on output 0.
pub fn quadrotor_limits_controller(horizon: usize) -> Arc<TunedController> {
    let mut spec = quadrotor_spec(horizon);
    spec.rate_bounds = Some(ltrmpc::mpc::RateBounds::symmetric(2, 0.15).expect("rate"));
    spec.output_bounds = Some(
        ltrmpc::mpc::OutputBounds::new(
            vec![-1.6, f64::NEG_INFINITY],
            vec![1.6, f64::INFINITY],
            vec![50.0, 0.0],
            0,
            0,
        )
        .expect("output"),
    );
    Arc::new(tuning::tune_without_sweep(&quadrotor::plant(), &spec).expect("quadrotor tunes"))
}

/// The tracking study's closed loop (true plant, the reference's whole duration, preview) with
/// `solver` in the loop, recorded step by step as the laws' inputs (no QP sequence: this works
/// for every limit, rate and output rows included). `solver_called` here marks the steps that
/// needed the QP (the unconstrained shortcut did not apply).
pub fn record_loop(
    ctrl: &Arc<TunedController>,
    params: &TrackingParams,
    solver: SolverKind,
) -> Vec<LoopStep> {
    let ts = ctrl.spec.sample_time;
    let n = ctrl.spec.horizon;
    let reference = ltrmpc::reference::Reference::build(&params.reference, ts).expect("reference");
    let mut sim = ltrmpc::sim::Simulator::new(&params.truth, ts).expect("sim");
    let prep = Arc::new(Prepared::new(Arc::clone(ctrl)).expect("prepared"));
    let mut session = Session::open(prep, solver, &[], &[]).expect("session");
    let steps = (reference.duration() / ts).floor() as usize + 1;
    let (mut out, mut r, mut u_prev) = (Vec::with_capacity(steps), Vec::new(), vec![0.0; 2]);
    for k in 0..steps {
        let y = sim.measure();
        reference.preview_into(k, n, &mut r);
        let o = session.step(k as u64 + 1, &y, &r, None).expect("step");
        out.push(LoopStep {
            x: session.mpc_state().to_vec(),
            u_prev: u_prev.clone(),
            reference: r.clone(),
            u: o.u.clone(),
            solver_called: !o.unconstrained_feasible,
        });
        sim.advance(&o.u).expect("advance");
        u_prev.clone_from(&o.u);
    }
    out
}
