//! The scheduled box QP solved by input (docs/method.md §9.2, `mpc::split_qp`): on the aggressive
//! quadrotor run with the scheduled B(u(k−1)) every answer of that route is a KKT point of the
//! step's own rebuilt QP, it answers most of the QP steps, and replayed in order or scrambled (the
//! hot start then unrelated) it gives the interior-point law's optima.

use crate::qp_closed_loop::aggressive_ipm_recording;
use ltrmpc::mpc::{DaqpLaw, DaqpSettings, Law, StepStatus};
use ltrmpc::qp_sequence::{record_tracking, StepMethod};
use ltrmpc::session::{Prepared, SolverKind};

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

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
