//! Replay one recorded quadrotor run's QP steps through one law, seven times, and print each
//! step's fastest time summarised (median, p90, and by the step's working-set changes), the
//! mean working-set changes and how many steps the split stage answered. For comparing two
//! builds in one sitting (run them alternately); Criterion's suites are the figures of record.
//!
//! `cargo run --release -p ltrmpc-benches --example replay -- {limits|scheduled|fixed} [clarabel]`
//! (`limits`: the limits bench's run, docs/method.md §16; `scheduled` / `fixed`: the aggressive
//! run's box QPs with the scheduled or the nominal `B`; the DAQP law unless `clarabel`).

use ltrmpc::mpc::{ClarabelLaw, DaqpLaw, Law};
use ltrmpc::session::{Prepared, SolverKind};
use ltrmpc_benches::{
    percentile, quadrotor_controller, quadrotor_limits_controller, quadrotor_params, record,
    record_loop, solver_steps,
};
use std::sync::Arc;
use std::time::Instant;

/// Replays per step (its fastest counted).
const PASSES: usize = 7;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let run = args.first().map_or("limits", String::as_str);
    let (qp, steps) = match run {
        "limits" => {
            let ctrl = quadrotor_limits_controller(50);
            let all = record_loop(&ctrl, &quadrotor_params(true), SolverKind::ClarabelQp);
            let qp = Prepared::new(Arc::clone(&ctrl))?.qp().clone();
            (qp, all.into_iter().filter(|s| s.solver_called).collect())
        }
        "scheduled" | "fixed" => {
            let ctrl = quadrotor_controller(50, true);
            let rec = record(&ctrl, &quadrotor_params(true), "aggressive");
            let qp = Prepared::new(Arc::clone(&ctrl))?.qp().clone();
            let qp = if run == "fixed" {
                qp.without_schedule()?
            } else {
                qp
            };
            (qp, solver_steps(&rec))
        }
        other => return Err(format!("unknown run {other:?}: limits, scheduled or fixed").into()),
    };
    let steps: Vec<_> = steps;
    let mut law: Box<dyn Law> = if args.get(1).map(String::as_str) == Some("clarabel") {
        Box::new(ClarabelLaw::new(qp, Default::default())?)
    } else {
        Box::new(DaqpLaw::new(qp, Default::default())?)
    };
    let mut u = vec![0.0; law.qp().ninputs()];
    let (mut best, mut changes) = (vec![f64::INFINITY; steps.len()], vec![0u32; steps.len()]);
    let mut split = 0;
    for _ in 0..PASSES {
        split = 0;
        for (k, s) in steps.iter().enumerate() {
            let start = Instant::now();
            let info = law.step(&s.x, &s.u_prev, &s.reference, &mut u)?;
            best[k] = best[k].min(start.elapsed().as_secs_f64() * 1e6);
            changes[k] = info.iterations;
            split += usize::from(law.last_solve().is_some_and(|l| l.split));
        }
    }
    let mean = changes.iter().map(|&c| f64::from(c)).sum::<f64>() / steps.len().max(1) as f64;
    println!(
        "{run}: {} QP steps, {split} answered by the split, {mean:.2} working-set changes per step",
        steps.len()
    );
    println!(
        "each step's best of {PASSES}: median {:.1} µs, p90 {:.1} µs",
        percentile(&best, 0.5),
        percentile(&best, 0.9)
    );
    let mut lo = 0;
    for hi in [0u32, 2, 8, 32, u32::MAX] {
        let t: Vec<f64> = (0..steps.len())
            .filter(|&k| changes[k] >= lo && changes[k] <= hi)
            .map(|k| best[k])
            .collect();
        if !t.is_empty() {
            println!(
                "  {lo:>3}–{:<4} changes: {:>4} steps, median {:.1} µs",
                if hi == u32::MAX {
                    "".to_string()
                } else {
                    hi.to_string()
                },
                t.len(),
                percentile(&t, 0.5)
            );
        }
        lo = hi.saturating_add(1);
    }
    Ok(())
}
