//! The scheduled box QP solved by input (docs/method.md §9.2, `mpc::split_qp`): on the aggressive
//! quadrotor run with the scheduled B(u(k−1)) every answer of that route is a KKT point of the
//! step's own rebuilt QP, it answers most of the QP steps, and replayed in order or scrambled (the
//! hot start then unrelated) it gives the interior-point law's optima.

use crate::qp_closed_loop::aggressive_ipm_recording;
use ltrmpc::mpc::{DaqpLaw, DaqpSettings, Law, StepStatus};
use ltrmpc::qp_sequence::{record_tracking, StepMethod};
use ltrmpc::session::{Prepared, SolverKind};

use crate::qp_fixtures::max_abs_diff;

#[test]
fn split_answers_are_kkt_points_of_the_steps_own_qp() {
    let (ctrl, params, ipm_rec) = aggressive_ipm_recording();
    let rec = record_tracking(ctrl, &params, SolverKind::ClarabelQp, "split").unwrap();
    let seq = &rec.sequence;
    let count = |m: StepMethod| seq.steps.iter().filter(|s| s.method == m).count();
    let (split, solver) = (count(StepMethod::Split), count(StepMethod::Solver));
    assert_eq!(count(StepMethod::Fallback), 0);
    let mut worst = 0f64;
    for (k, s) in seq.steps.iter().enumerate() {
        assert_eq!(s.status, StepStatus::Optimal, "step {k}");
        // the recorder rebuilt H for B(u(k−1)): the split's answer against the step's own QP
        let r = seq.kkt_of_step(k).unwrap();
        assert!(r.max() <= 1e-9, "step {k} ({:?}): {r:?}", s.method);
        if s.method == StepMethod::Split {
            assert!(s.solver_time_us.is_none() && s.active > 0, "step {k}");
            worst = worst.max(r.max());
        }
    }
    let ipm_steps = ipm_rec.steps.iter().filter(|s| s.solver_called).count();
    assert!(split >= 200, "{split} split steps");
    assert!(
        split >= 9 * (split + solver) / 10,
        "{split} split, {solver} solver"
    );
    println!(
        "aggressive run: {split} steps by the split (worst KKT residual {worst:.1e}), {solver} by \
         Clarabel; the interior-point run had {ipm_steps} QP steps"
    );
}

#[test]
fn split_route_gives_the_interior_point_optima_in_order_and_scrambled() {
    let (ctrl, _, ipm_rec) = aggressive_ipm_recording();
    let prep = Prepared::new(ctrl).unwrap();
    let qp_steps: Vec<usize> = (0..ipm_rec.steps.len())
        .filter(|&k| ipm_rec.steps[k].solver_called)
        .collect();
    assert!(qp_steps.len() >= 200, "{} QP steps", qp_steps.len());
    let n = qp_steps.len();
    for (scrambled, idx) in [
        (false, qp_steps.clone()),
        (true, (0..n).map(|i| qp_steps[(i * 97) % n]).collect()),
    ] {
        let mut law = DaqpLaw::new(prep.qp().clone(), DaqpSettings::default()).unwrap();
        let (mut by_split, mut worst, mut iterations) = (0usize, 0f64, 0u64);
        let mut u = [0.0; 2];
        for &k in &idx {
            let s = &ipm_rec.steps[k];
            let info = law.step(&s.x, &s.u_prev, &s.reference, &mut u).unwrap();
            assert_eq!(info.status, StepStatus::Optimal, "step {k}");
            let last = law.last_solve().unwrap();
            if last.split {
                by_split += 1;
                iterations += u64::from(info.iterations);
                assert!(!last.solver_called && !info.rebuilt, "step {k}");
            }
            // the interior-point law's recorded first move (polished: exact)
            let d = max_abs_diff(&u, &s.u);
            assert!(d <= 1e-8, "scrambled {scrambled}, step {k}: |Δu| = {d:e}");
            worst = worst.max(d);
        }
        println!(
            "scrambled {scrambled}: {by_split} of {n} QP steps by the split, {iterations} \
             working-set changes, worst |Δu| vs the interior point {worst:.1e}"
        );
        assert!(
            by_split * 10 >= n * 9,
            "scrambled {scrambled}: {by_split} of {n}"
        );
    }
}

/// A small deterministic generator (the cases must be the same on every run).
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// 400 random steps (states, u(k−1) within and beyond the table, previews and held references,
/// per-step input limits) through the DAQP law with and without the split: the same inputs, and
/// every split answer a KKT point of the step's own QP; the unconstrained law's split first
/// move equals the rebuilt problem's unconstrained optimum where that is feasible. `scheduled`
/// false: the nominal `B` (a fixed `H`, the split's frozen route: whole Gram matrix, no `N × N`
/// product per step).
fn random_steps(n_h: usize, scheduled: bool) {
    use crate::qp_schedule::quadrotor_schedule;
    use crate::qp_support::quadrotor_qp;
    use ltrmpc::mpc::{InputBounds, LimitsOverride, UnconstrainedLaw};

    let qp = if scheduled {
        quadrotor_qp(n_h, 1e-3)
            .with_schedule(quadrotor_schedule())
            .unwrap()
    } else {
        quadrotor_qp(n_h, 1e-3)
    };
    let mut unc = UnconstrainedLaw::new(qp.clone(), true);
    let (mut w, mut worst_unc) = ([0.0; 2], 0f64);
    let mut split = DaqpLaw::new(qp.clone(), DaqpSettings::default()).unwrap();
    let rebuild_settings = DaqpSettings {
        split: false,
        ..DaqpSettings::default()
    };
    let mut rebuild = DaqpLaw::new(qp, rebuild_settings).unwrap();
    let mut rng = Lcg(7);
    let (mut by_split, mut constrained, mut worst, mut worst_kkt) = (0, 0, 0f64, 0f64);
    let (mut u, mut v) = ([0.0; 2], [0.0; 2]);
    for case in 0..400 {
        // small states and references every other case (the unconstrained optimum often feasible)
        let scale = if case % 2 == 0 { 0.002 } else { 1.0 };
        let x: Vec<f64> = (0..8).map(|_| scale * rng.uniform(-3.0, 3.0)).collect();
        let su = if case % 2 == 0 { 0.05 } else { 1.0 };
        let u_prev = [su * rng.uniform(-1.2, 1.2), su * rng.uniform(-1.2, 1.2)];
        // a held reference every third case, else a preview
        let reference: Vec<f64> = if case % 3 == 0 {
            (0..2).map(|_| scale * rng.uniform(-2.0, 2.0)).collect()
        } else {
            (0..2 * n_h)
                .map(|_| scale * rng.uniform(-2.0, 2.0))
                .collect()
        };
        // per-step input limits every fourth case (asymmetric, per input)
        let limits = (case % 4 == 1).then(|| LimitsOverride {
            input: Some(
                InputBounds::new(
                    vec![rng.uniform(-1.0, -0.2), rng.uniform(-1.0, -0.2)],
                    vec![rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.0)],
                )
                .unwrap(),
            ),
            ..LimitsOverride::default()
        });
        split.set_step_limits(limits.as_ref()).unwrap();
        rebuild.set_step_limits(limits.as_ref()).unwrap();
        let a = split.step(&x, &u_prev, &reference, &mut u).unwrap();
        let b = rebuild.step(&x, &u_prev, &reference, &mut v).unwrap();
        assert_eq!(a.status, StepStatus::Optimal, "case {case}");
        assert_eq!(b.status, StepStatus::Optimal, "case {case}");
        let d = max_abs_diff(&u, &v);
        assert!(d <= 1e-8, "case {case}: |Δu| = {d:e}");
        worst = worst.max(d);
        constrained += usize::from(!b.unconstrained_feasible);
        if b.unconstrained_feasible && limits.is_none() {
            unc.step(&x, &u_prev, &reference, &mut w).unwrap();
            let e = max_abs_diff(&w, &v);
            assert!(e <= 1e-8, "case {case}: unconstrained split |Δu| = {e:e}");
            worst_unc = worst_unc.max(e);
        }
        let last = split.last_solve().unwrap();
        if last.split && !a.unconstrained_feasible {
            by_split += 1;
            // a KKT point of the step's own QP: the rebuild law's data are for B(u_prev)
            let r = rebuild
                .qp()
                .kkt_residuals(last.decision, last.linear_term, &u_prev, last.multipliers)
                .unwrap();
            assert!(r.max() <= 1e-9, "case {case}: {r:?}");
            worst_kkt = worst_kkt.max(r.max());
        }
    }
    println!(
        "N = {n_h}, scheduled {scheduled}, 400 random steps: {constrained} with limits active, {by_split} of them by the \
         split; |Δu| vs the rebuild route ≤ {worst:.1e}, KKT ≤ {worst_kkt:.1e}; unconstrained \
         split ≤ {worst_unc:.1e} ({} split first moves)",
        unc.qp().split_steps()
    );
    assert!(constrained >= 100, "{constrained}");
    assert!(
        by_split * 10 >= constrained * 9,
        "{by_split} of {constrained}"
    );
    assert!(
        constrained <= 350,
        "{constrained}: too few unconstrained steps"
    );
}

#[test]
fn split_agrees_with_the_rebuild_route_on_random_steps() {
    random_steps(30, true);
}

#[test]
fn split_agrees_with_the_rebuild_route_at_a_long_horizon() {
    random_steps(120, true);
}

#[test]
fn frozen_split_agrees_with_daqp_on_random_steps() {
    random_steps(30, false);
    random_steps(120, false);
}

/// The quadrotor with rate limits ±0.15 per sample and a position limit ±1 (soft with weight
/// `weight`, hard with 0) at N = 30, scheduled B.
fn limits_qp(weight: f64) -> ltrmpc::mpc::ConstrainedQp {
    use ltrmpc::mpc::{OutputBounds, RateBounds};
    use ltrmpc::quadrotor;
    use ltrmpc::tuning::{self, WeightPreset};
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.horizon = 30;
    spec.rate_bounds = Some(RateBounds::symmetric(2, 0.15).unwrap());
    spec.output_bounds = Some(
        OutputBounds::new(
            vec![-1.0, f64::NEG_INFINITY],
            vec![1.0, f64::INFINITY],
            vec![weight, 0.0],
            0,
            0,
        )
        .unwrap(),
    );
    let ctrl = tuning::tune_without_sweep(&quadrotor::plant(), &spec).unwrap();
    Prepared::new(std::sync::Arc::new(ctrl))
        .unwrap()
        .qp()
        .clone()
}

/// 400 random steps with rate and output limits (states, u(k−1), previews, per-step rate and
/// output limits every fourth step) through the DAQP law with and without the split
/// (docs/method.md §9.3): the same inputs and slacks, and every split answer a KKT point of the
/// step's own general form (rebuilt for B(u(k−1))).
fn random_general_steps(weight: f64) {
    use ltrmpc::mpc::{GeneralForm, LimitsOverride, OutputBounds, QpVariables, RateBounds};
    let qp = limits_qp(weight);
    let nx = qp.nstates();
    let n_h = qp.horizon();
    let schedule = qp.schedule().expect("the quadrotor schedules B(u)").clone();
    let mut split = DaqpLaw::new(qp.clone(), DaqpSettings::default()).unwrap();
    let settings = DaqpSettings {
        split: false,
        ..DaqpSettings::default()
    };
    let mut plain = DaqpLaw::new(qp.clone(), settings).unwrap();
    let mut rng = Lcg(11);
    let (mut by_split, mut constrained, mut worst, mut worst_kkt) = (0, 0, 0f64, 0f64);
    let (mut u, mut v) = ([0.0; 2], [0.0; 2]);
    for case in 0..400 {
        // every eighth case near the origin (no limit binds, the slacks stay 0)
        let scale = match case % 8 {
            0 => 1e-3,
            c if c % 2 == 0 => 0.05,
            _ => 1.0,
        };
        let x: Vec<f64> = (0..nx).map(|_| scale * rng.uniform(-2.0, 2.0)).collect();
        let su = if case % 8 == 0 { 1e-3 } else { 1.0 };
        let u_prev = [su * rng.uniform(-0.9, 0.9), su * rng.uniform(-0.9, 0.9)];
        let reference: Vec<f64> = (0..2 * n_h)
            .map(|_| scale * rng.uniform(-2.0, 2.0))
            .collect();
        let limits = (case % 4 == 1).then(|| LimitsOverride {
            rate: Some(
                RateBounds::new(
                    vec![rng.uniform(-0.3, -0.05), rng.uniform(-0.3, -0.05)],
                    vec![rng.uniform(0.05, 0.3), rng.uniform(0.05, 0.3)],
                )
                .unwrap(),
            ),
            output: Some(
                OutputBounds::new(
                    vec![rng.uniform(-1.5, -0.5), f64::NEG_INFINITY],
                    vec![rng.uniform(0.5, 1.5), f64::INFINITY],
                    vec![weight, 0.0],
                    0,
                    0,
                )
                .unwrap(),
            ),
            ..LimitsOverride::default()
        });
        split.set_step_limits(limits.as_ref()).unwrap();
        plain.set_step_limits(limits.as_ref()).unwrap();
        let a = split.step(&x, &u_prev, &reference, &mut u).unwrap();
        let b = plain.step(&x, &u_prev, &reference, &mut v).unwrap();
        if b.status != StepStatus::Optimal {
            // a hard output limit no input sequence meets: both flag it
            assert_eq!(a.status, b.status, "case {case}");
            continue;
        }
        assert_eq!(a.status, StepStatus::Optimal, "case {case}");
        let d = max_abs_diff(&u, &v);
        assert!(d <= 1e-8, "case {case}: |Δu| = {d:e}");
        worst = worst.max(d);
        // a soft limit's ε ≥ 0 active alone is still the unconstrained plan
        assert_eq!(
            a.unconstrained_feasible, b.unconstrained_feasible,
            "case {case}"
        );
        constrained += usize::from(!b.unconstrained_feasible);
        let last = split.last_solve().unwrap();
        let (ls, lp) = (last.general_solution.unwrap(), plain.last_solve().unwrap());
        let ds = max_abs_diff(&ls[2 * n_h..], &lp.general_solution.unwrap()[2 * n_h..]);
        assert!(ds <= 1e-7, "case {case}: slacks differ by {ds:e}");
        if last.split && !a.unconstrained_feasible {
            by_split += 1;
            let mut factors = vec![0.0; 2];
            schedule.factors(&u_prev, &mut factors).unwrap();
            let mut own = qp.clone();
            own.rebuild_for(&factors).unwrap();
            own.set_step_limits(limits.as_ref()).unwrap();
            let mut qw = vec![0.0; own.ndecision()];
            own.solver_linear_into(QpVariables::Inputs, last.linear_term, &u_prev, &mut qw);
            let mut f = GeneralForm::new(&own).unwrap();
            f.fill_step(own.step_limits(), &x, &u_prev, &qw);
            let r = f.kkt_residual(ls, last.multipliers);
            assert!(r <= 1e-9, "case {case}: KKT residual {r:e}");
            worst_kkt = worst_kkt.max(r);
        }
    }
    println!(
        "weight {weight}, 400 random steps with rate and output limits: {constrained} \
         constrained, {by_split} of them by the split; |Δu| vs DAQP ≤ {worst:.1e}, KKT ≤ \
         {worst_kkt:.1e}"
    );
    assert!(constrained >= 100, "{constrained}");
    assert!(
        constrained <= 360,
        "{constrained}: too few unconstrained steps"
    );
    assert!(
        by_split * 10 >= constrained * 9,
        "{by_split} of {constrained}"
    );
}

#[test]
fn general_split_agrees_with_daqp_on_random_steps() {
    random_general_steps(50.0);
    random_general_steps(0.0);
}
