//! The clipped baseline `SolverKind::UnconstrainedClipped` (the constraints issue): on the
//! aggressive quadrotor run its session follows an independent observer fed the clipped inputs,
//! and each answer is the least-squares input clamped to the input box and the rate limits.

use std::sync::Arc;

use ltrmpc::mpc::{InputBounds, Law, LimitsOverride, RateBounds, UnconstrainedLaw};
use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, Reference};
use ltrmpc::session::{Prepared, Session, SolverKind, StepOptions};
use ltrmpc::sim::{quadrotor_truth, Simulator};
use ltrmpc::tuning::{self, TunedController, WeightPreset};
use nalgebra::DVector;

/// The paper's controller (scheduled B(u(k−1))), with `rate` limits if given.
fn controller(rate: Option<RateBounds>) -> Arc<TunedController> {
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.rate_bounds = rate;
    Arc::new(tuning::tune_without_sweep(&quadrotor::plant(), &spec).expect("quadrotor tunes"))
}

/// `k(a)/k(0)` of a piecewise-linear table, constant outside its breakpoints (docs/method.md §4.4).
fn relative_gain(abs_input: &[f64], gain: &[f64], a: f64) -> f64 {
    let last = abs_input.len() - 1;
    let k = if a <= abs_input[0] {
        gain[0]
    } else if a >= abs_input[last] {
        gain[last]
    } else {
        let j = abs_input
            .iter()
            .position(|&b| b > a)
            .expect("inside the table");
        let t = (a - abs_input[j - 1]) / (abs_input[j] - abs_input[j - 1]);
        gain[j - 1] + t * (gain[j] - gain[j - 1])
    };
    k / gain[0]
}

/// `clamp(v, [max(lb, p + dl), min(ub, p + du)])`, the box point nearest the rate interval when
/// the two do not meet.
fn clamp_to_limits(v: f64, p: f64, lb: f64, ub: f64, dl: f64, du: f64) -> f64 {
    let (lo, hi) = (lb.max(p + dl), ub.min(p + du));
    if lo <= hi {
        v.clamp(lo, hi)
    } else if p + du < lb {
        lb
    } else {
        ub
    }
}

fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / (1.0 + y.abs()))
        .fold(0.0, f64::max)
}

#[test]
fn a_clipped_session_matches_an_independent_observer_fed_the_clipped_inputs() {
    // The acceptance check of the constraints issue: the session's observer and u(k−1) follow
    // e = y − C ξ, x̂ = ξ + M e, ξ ← A ξ + B diag(k(|u(k−1)|)/k(0)) u + L e with u the clipped
    // input the actuator applies, written here with nalgebra from the controller's matrices.
    let ctrl = controller(None);
    let ts = ctrl.spec.sample_time;
    let horizon = ctrl.spec.horizon;
    let obs = &ctrl.observer;
    let (a, b, c, l, m) = (
        obs.a_aug(),
        obs.b_aug(),
        obs.c_aug(),
        obs.l_aug(),
        obs.filter_gain.clone(),
    );
    let tables = &ctrl.plant.input_gain;
    assert_eq!(tables.len(), 2, "the quadrotor schedules both inputs");
    let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepares"));
    let mut session =
        Session::open(prep, SolverKind::UnconstrainedClipped, &[], &[]).expect("opens");
    let truth = quadrotor_truth();
    let mut sim = Simulator::new(&truth, ts).expect("simulates");
    let reference = Reference::build(&quadrotor_reference(true), ts).expect("reference");
    let steps = reference.len();
    let mut xi = DVector::<f64>::zeros(a.nrows());
    let mut u_prev = vec![0.0_f64; 2];
    let mut r = Vec::new();
    let (mut worst_mpc, mut worst_next, mut at_bound) = (0.0_f64, 0.0_f64, 0usize);
    for k in 0..steps {
        let y = sim.measure();
        reference.preview_into(k, horizon, &mut r);
        let out = session.step(k as u64 + 1, &y, &r, None).expect("steps");
        // the input the actuator applies is the answer itself: nothing left to clip
        let applied = sim.advance(&out.u).expect("advances");
        assert_eq!(
            applied, out.u,
            "step {k}: the answer lies within the actuator bounds"
        );
        at_bound += usize::from(out.active_bounds > 0);
        let e = DVector::from_column_slice(&y) - &c * &xi;
        let x_hat = &xi + &m * &e;
        worst_mpc = worst_mpc.max(relative_gap(session.mpc_state(), x_hat.as_slice()));
        let scaled: Vec<f64> = (0..2)
            .map(|i| {
                let t = &tables[i];
                out.u[i] * relative_gain(&t.abs_input, &t.relative_gain, u_prev[i].abs())
            })
            .collect();
        xi = &a * &xi + &b * DVector::from_column_slice(&scaled) + &l * &e;
        worst_next = worst_next.max(relative_gap(&out.state_estimate, xi.as_slice()));
        u_prev.clone_from(&out.u);
    }
    println!(
        "clipped baseline, aggressive run ({steps} steps, {at_bound} at a bound): largest relative \
         gap x̂(k|k) {worst_mpc:.1e}, x̂(k+1|k) {worst_next:.1e}"
    );
    assert!(
        at_bound >= 10,
        "the bounds bound in only {at_bound} steps: the test would not test the clipping"
    );
    assert!(
        worst_mpc <= 1e-12,
        "x̂(k|k): largest relative gap {worst_mpc:e}"
    );
    assert!(
        worst_next <= 1e-12,
        "x̂(k+1|k): largest relative gap {worst_next:e}"
    );
}

#[test]
fn the_clipped_law_answers_the_ls_input_clamped_to_the_box_and_the_rate_limits() {
    // Δu(k) within ±0.08 per sample: binds on the aggressive square, as does the ±1 box.
    let rate = RateBounds::new(vec![-0.08, -0.08], vec![0.08, f64::INFINITY]).expect("valid");
    let ctrl = controller(Some(rate.clone()));
    let ts = ctrl.spec.sample_time;
    let horizon = ctrl.spec.horizon;
    let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepares"));
    let mut session = Session::open(
        Arc::clone(&prep),
        SolverKind::UnconstrainedClipped,
        &[],
        &[],
    )
    .expect("opens");
    // the naive law on the same data: the LS input the clipped law starts from
    let mut ls = UnconstrainedLaw::new(prep.qp().clone(), false);
    let (lb, ub) = (
        ctrl.spec.bounds.lower().to_vec(),
        ctrl.spec.bounds.upper().to_vec(),
    );
    let mut sim = Simulator::new(&quadrotor_truth(), ts).expect("simulates");
    let reference = Reference::build(&quadrotor_reference(true), ts).expect("reference");
    let mut u_prev = vec![0.0; 2];
    let mut r = Vec::new();
    let (mut box_steps, mut rate_steps, mut ls_outside) = (0usize, 0usize, 0usize);
    for k in 0..reference.len() {
        let y = sim.measure();
        reference.preview_into(k, horizon, &mut r);
        let out = session.step(k as u64 + 1, &y, &r, None).expect("steps");
        let plain = ls
            .step_owned(session.mpc_state(), &u_prev, &r)
            .expect("LS step");
        let mut rate_active = 0;
        for i in 0..2 {
            let (dl, du) = (rate.lower()[i], rate.upper()[i]);
            let want = clamp_to_limits(plain.u[i], u_prev[i], lb[i], ub[i], dl, du);
            assert_eq!(out.u[i], want, "step {k}, input {i}: clamp of the LS input");
            assert!(
                lb[i] <= out.u[i] && out.u[i] <= ub[i],
                "step {k}: outside the box"
            );
            // u(k−1) + Δ then − u(k−1) rounds: within 1e-12
            let delta = out.u[i] - u_prev[i];
            assert!(
                dl - 1e-12 <= delta && delta <= du + 1e-12,
                "step {k}, input {i}: Δu = {delta} outside [{dl}, {du}]"
            );
            // at a limit: within 1e-6 of its range, or 1e-6 when the other side is unbounded
            let tol = if (du - dl).is_finite() {
                1e-6 * (du - dl)
            } else {
                1e-6
            };
            rate_active += u32::from(delta >= du - tol || delta <= dl + tol);
            ls_outside += usize::from(plain.u[i] != out.u[i]);
        }
        assert_eq!(
            out.active_rate_bounds, rate_active,
            "step {k}: rate bounds reported"
        );
        box_steps += usize::from(out.active_bounds > 0);
        rate_steps += usize::from(out.active_rate_bounds > 0);
        sim.advance(&out.u).expect("advances");
        u_prev.clone_from(&out.u);
    }
    println!(
        "clipped with rate limits: {box_steps} steps at the box, {rate_steps} at a rate limit, \
         {ls_outside} inputs changed by the clip"
    );
    assert!(
        box_steps > 0 && rate_steps > 0,
        "both limits must bind for the test to test them"
    );
}

#[test]
fn a_per_step_override_clips_that_step_only() {
    let ctrl = controller(Some(RateBounds::symmetric(2, 0.5).expect("valid")));
    let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepares"));
    let mut session =
        Session::open(prep, SolverKind::UnconstrainedClipped, &[], &[]).expect("opens");
    let y = [0.0; 4];
    let far = [4.0, -4.0];
    let narrow = LimitsOverride {
        input: Some(InputBounds::symmetric(2, 0.3).expect("valid")),
        rate: Some(RateBounds::symmetric(2, 0.1).expect("valid")),
        output: None,
    };
    let opts = StepOptions {
        limits: Some(&narrow),
        ..StepOptions::default()
    };
    let first = session.step_with(1, &y, &far, opts).expect("steps");
    // from u(k−1) = 0 the rate limit 0.1 is the tighter one
    assert!(first.u.iter().all(|v| v.abs() == 0.1), "{:?}", first.u);
    assert_eq!(first.active_rate_bounds, 2);
    let second = session.step(2, &y, &far, None).expect("steps");
    // the tuned limits again: Δu up to 0.5 from 0.1
    assert!(
        second
            .u
            .iter()
            .all(|v| v.abs() > 0.3 && v.abs() <= 0.6 + 1e-15),
        "{:?}",
        second.u
    );
    // a rate override for a controller tuned without rate limits is refused by name, nothing changes
    let plain = Arc::new(Prepared::new(controller(None)).expect("prepares"));
    let mut s = Session::open(plain, SolverKind::UnconstrainedClipped, &[], &[]).expect("opens");
    let e = s
        .step_with(1, &y, &far, opts)
        .expect_err("no rate limits tuned");
    assert!(
        matches!(&e, ltrmpc::session::SessionError::Invalid(f) if f.field == "bounds.rate"),
        "{e:?}"
    );
    assert_eq!(s.next_sequence(), 1);
    let ok = s.step(1, &y, &far, None).expect("steps");
    assert!(ok.u.iter().all(|v| v.abs() <= 1.0));
}
