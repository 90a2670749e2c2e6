//! The DAQP law (the vendored dual active-set solver): the exact optimum of every fixture QP
//! (`fixtures/qp.json`, numpy's KKT solve), in both formulations; and, in the closed loop of the
//! aggressive quadrotor run with the scheduled B(u(k−1)), the same answers as the polished Clarabel
//! law step for step, each a KKT point, with the hot start saving most of the work.

use crate::qp_fixtures::{build, first_input, inf, max_abs_diff, File};
use ltrmpc::mpc::{DaqpLaw, DaqpSettings, Law, QpVariables, StepStatus};

use crate::common::load;

#[test]
fn daqp_law_is_the_exact_optimum_of_every_fixture_qp() {
    let file: File = load("qp.json");
    let (mut worst_x, mut worst_l, mut worst_kkt) = (0f64, 0f64, 0f64);
    let mut splits = 0;
    for c in &file.cases {
        // DAQP itself in both forms, and the split stage (docs/method.md §9.2) where the
        // fixture's Hessian splits by input
        for (formulation, split) in [
            (QpVariables::Inputs, false),
            (QpVariables::Decision, false),
            (QpVariables::Inputs, true),
        ] {
            let qp = build(c);
            let settings = DaqpSettings {
                formulation,
                split,
                ..Default::default()
            };
            let mut law = DaqpLaw::new(qp.clone(), settings).unwrap();
            let out = law.step_owned(&c.x, &c.u_prev, &c.reference).unwrap();
            let what = format!("{} ({formulation:?}, split {split})", c.name);
            assert_eq!(out.info.status, StepStatus::Optimal, "{what}");
            assert_eq!(out.info.unconstrained_feasible, c.bounds_inactive, "{what}");
            let by_split = law.last_solve().is_some_and(|l| l.split);
            splits += usize::from(by_split && !c.bounds_inactive);
            if !c.bounds_inactive && !by_split {
                assert!(out.info.iterations > 0, "{what}");
                assert_eq!(law.solver_status().as_deref(), Some("Optimal"), "{what}");
            }
            let exact = c.exact.as_ref().expect("fixture has the exact optimum");
            let scale = inf(&exact.x).max(1.0);
            let dx = max_abs_diff(law.decision(), &exact.x) / scale;
            assert!(dx <= 1e-9, "{what}: decision differs by {dx:e}");
            worst_x = worst_x.max(dx);
            let lscale = inf(&exact.multipliers).max(1.0);
            let dl = max_abs_diff(law.multipliers(), &exact.multipliers) / lscale;
            assert!(dl <= 1e-8, "{what}: multipliers differ by {dl:e}");
            worst_l = worst_l.max(dl);
            let r = qp
                .kkt_residuals(
                    law.decision(),
                    law.last_solve().unwrap().linear_term,
                    &c.u_prev,
                    law.multipliers(),
                )
                .unwrap();
            assert!(r.max() <= 1e-10, "{what}: {r:?}");
            worst_kkt = worst_kkt.max(r.max());
            // u(k) is the exact optimum's first move and within the bounds
            let du = max_abs_diff(&out.u, &first_input(&qp, &exact.x, &c.u_prev));
            assert!(du <= 1e-9, "{what}: u(k) differs by {du:e}");
            assert!(qp.bounds().contains(&out.u), "{what}");
        }
    }
    println!(
        "DAQP on {} fixture QPs × 2 forms and the split stage ({splits} constrained QPs by the \
         split): |U − U_exact| {worst_x:.1e} (relative), multipliers {worst_l:.1e}, KKT \
         {worst_kkt:.1e}",
        file.cases.len()
    );
}

/// The paper's controller (docs/quadrotor.md: N = 50, tracking, input-disturbance preset,
/// scheduled B(u(k−1))) and its aggressive waypoint run with the default Clarabel law.
fn aggressive_recording() -> (
    std::sync::Arc<ltrmpc::tuning::TunedController>,
    ltrmpc::qp_sequence::Recording,
) {
    let ctrl = std::sync::Arc::new(
        ltrmpc::tuning::tune_without_sweep(
            &ltrmpc::quadrotor::plant(),
            &ltrmpc::quadrotor::spec(ltrmpc::tuning::WeightPreset::InputDisturbance),
        )
        .unwrap(),
    );
    let params = ltrmpc::study::TrackingParams::new(
        ltrmpc::sim::quadrotor_truth(),
        ltrmpc::reference::quadrotor_reference(true),
    );
    let rec = ltrmpc::qp_sequence::record_tracking_with(
        std::sync::Arc::clone(&ctrl),
        &params,
        ltrmpc::session::SolverKind::ClarabelQp,
        None,
        "clarabel",
    )
    .unwrap();
    (ctrl, rec)
}

#[test]
fn on_the_aggressive_run_daqp_gives_clarabels_answers_and_the_hot_start_saves_work() {
    use ltrmpc::qp_sequence::StepMethod;
    let (ctrl, rec) = aggressive_recording();
    let prep = ltrmpc::session::Prepared::new(ctrl).unwrap();
    let seq = &rec.sequence;
    let mut iterations = [Vec::new(), Vec::new()];
    let (mut worst_w, mut worst_kkt, mut solver_steps) = (0f64, 0f64, 0usize);
    for (variant, hot_start) in [true, false].into_iter().enumerate() {
        // DAQP itself on every scheduled step (the recording's default Clarabel law answers most of
        // them by the per-input split: this compares the two routes too)
        let settings = DaqpSettings {
            hot_start,
            split: false,
            ..Default::default()
        };
        let mut law = DaqpLaw::new(prep.qp().clone(), settings).unwrap();
        for (k, st) in rec.steps.iter().enumerate() {
            let o = law.step_owned(&st.x, &st.u_prev, &st.reference).unwrap();
            let cs = &seq.steps[k];
            assert_eq!(o.info.status, StepStatus::Optimal, "step {k}");
            let last = law.last_solve().unwrap();
            // the whole planned input sequence equals Clarabel's polished (exact) answer
            let mut w = vec![0.0; law.qp().ndecision()];
            law.qp()
                .inputs_into(law.decision(), &st.u_prev, &mut w)
                .unwrap();
            let dw = max_abs_diff(&w, &cs.x_ours);
            assert!(dw <= 1e-8, "step {k}: w differs from Clarabel's by {dw:e}");
            worst_w = worst_w.max(dw);
            let r = law
                .qp()
                .kkt_residuals(
                    law.decision(),
                    last.linear_term,
                    &st.u_prev,
                    law.multipliers(),
                )
                .unwrap();
            assert!(r.max() <= 1e-9, "step {k}: {r:?}");
            worst_kkt = worst_kkt.max(r.max());
            assert_eq!(
                o.info.unconstrained_feasible,
                cs.method == StepMethod::Shortcut,
                "step {k}"
            );
            if !o.info.unconstrained_feasible {
                iterations[variant].push(o.info.iterations);
            }
        }
        solver_steps = iterations[variant].len();
    }
    let total = |v: &[u32]| v.iter().map(|&i| u64::from(i)).sum::<u64>();
    let median = |v: &[u32]| {
        let mut s = v.to_vec();
        s.sort_unstable();
        s[s.len() / 2]
    };
    assert!(
        solver_steps >= rec.steps.len() / 2,
        "{solver_steps} QP steps"
    );
    let (hot, cold) = (total(&iterations[0]), total(&iterations[1]));
    assert!(
        2 * hot < cold,
        "hot start {hot} iterations, cold {cold}: the shifted working set does not help"
    );
    println!(
        "aggressive run, {} steps, {solver_steps} QP steps: DAQP = Clarabel (polished) within \
         {worst_w:.1e}, KKT {worst_kkt:.1e}; iterations hot-started {hot} (median {}), cold \
         {cold} (median {})",
        rec.steps.len(),
        median(&iterations[0]),
        median(&iterations[1]),
    );
}
