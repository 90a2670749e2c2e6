//! Per-step cost of the laws with rate and soft output limits (docs/method.md §16) on the
//! quadrotor (docs/quadrotor.md, illustrative stand-in numbers; tracking form, N = 50, scheduled
//! `B(u(k−1))`, ±1 inputs, rate limits ±0.15 per sample, soft position limit ±1.6 m with weight
//! 50: 100 input variables, 2 slacks, 100 rate rows, 100 output rows). The aggressive run's closed
//! loop (true plant, Clarabel in the loop) is recorded once; the benches replay its steps
//! through fresh laws: `unconstrained` (the LS law, clipped), `clarabel` (the session's default:
//! warm active set, polish), `clarabel_ipm` (an interior-point solve at every QP step), `daqp`
//! (the DAQP law: the per-input split of docs/method.md §9.3 first, then DAQP hot-started from
//! the shifted working set; `daqp_without_split` skips the split), and with
//! `--features osqp` `osqp`; each over all steps and over the steps that needed the QP
//! (`*_qp_only`). The speed issue's target: the fastest law's median per QP step ≤ 100 µs.
//!
//! `cargo bench -p ltrmpc-benches --bench limits [--features osqp]`. Besides Criterion's means it
//! prints medians and p99 of individually timed steps (three passes over the run per law).

use criterion::{criterion_group, criterion_main, Criterion};
use ltrmpc::mpc::{ClarabelLaw, ClarabelSettings, DaqpLaw, Law, UnconstrainedLaw};
use ltrmpc::qp_sequence::LoopStep;
use ltrmpc::session::{Prepared, SolverKind};
use ltrmpc_benches::{
    best_per_step, percentile, quadrotor_limits_controller, quadrotor_params, record_loop,
    replay_step, timed_steps,
};
use std::sync::Arc;
use std::time::Duration;

fn bench_law<L: Law>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    law: &mut L,
    steps: &[LoopStep],
) {
    // three passes over the run: a slow patch of the host (tens of ms here) then moves one
    // pass's median, not the figure
    let t = timed_steps(law, steps, 3);
    let best = best_per_step(&t, steps.len());
    println!(
        "  {name:<26} median {:>9.2} µs  p99 {:>9.2} µs  ({} steps timed; each step's best \
         of 3: median {:.2} µs, p99 {:.2} µs)",
        percentile(&t, 0.5),
        percentile(&t, 0.99),
        t.len(),
        percentile(&best, 0.5),
        percentile(&best, 0.99),
    );
    let mut u = vec![0.0; law.qp().ninputs()];
    let mut k = 0;
    g.bench_function(name, |b| b.iter(|| replay_step(law, steps, &mut k, &mut u)));
}

fn limits_n50(c: &mut Criterion) {
    let ctrl = quadrotor_limits_controller(50);
    let all = record_loop(&ctrl, &quadrotor_params(true), SolverKind::ClarabelQp);
    let qp_only: Vec<LoopStep> = all.iter().filter(|s| s.solver_called).cloned().collect();
    println!(
        "quadrotor aggressive run with rate and soft output limits, N = 50: {} steps, {} needed \
         the QP",
        all.len(),
        qp_only.len()
    );
    let qp = Prepared::new(Arc::clone(&ctrl))
        .expect("prepared")
        .qp()
        .clone();
    let mut g = c.benchmark_group("limits_step_n50_aggressive");
    g.sample_size(10)
        .measurement_time(Duration::from_millis(1500))
        .warm_up_time(Duration::from_millis(300));
    let mut unc = UnconstrainedLaw::new(qp.clone(), true);
    bench_law(&mut g, "unconstrained", &mut unc, &all);
    let mut clar = ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).expect("law");
    bench_law(&mut g, "clarabel", &mut clar, &all);
    let mut clar = ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).expect("law");
    bench_law(&mut g, "clarabel_qp_only", &mut clar, &qp_only);
    let mut ipm = ClarabelLaw::new(qp.clone(), ClarabelSettings::ipm_only()).expect("law");
    bench_law(&mut g, "clarabel_ipm_qp_only", &mut ipm, &qp_only);
    let mut dq = DaqpLaw::new(qp.clone(), Default::default()).expect("law");
    bench_law(&mut g, "daqp", &mut dq, &all);
    let mut dq = DaqpLaw::new(qp.clone(), Default::default()).expect("law");
    bench_law(&mut g, "daqp_qp_only", &mut dq, &qp_only);
    // the same law without the per-input split: the rebuild for B(u(k−1)) and DAQP itself
    let no_split = ltrmpc::mpc::DaqpSettings {
        split: false,
        ..Default::default()
    };
    let mut dq = DaqpLaw::new(qp.clone(), no_split).expect("law");
    bench_law(&mut g, "daqp_without_split_qp_only", &mut dq, &qp_only);
    #[cfg(feature = "osqp")]
    {
        let mut osqp = ltrmpc::mpc::OsqpLaw::new(qp.clone(), Default::default()).expect("law");
        bench_law(&mut g, "osqp", &mut osqp, &all);
        let mut osqp = ltrmpc::mpc::OsqpLaw::new(qp.clone(), Default::default()).expect("law");
        bench_law(&mut g, "osqp_qp_only", &mut osqp, &qp_only);
    }
    g.finish();
}

criterion_group!(benches, limits_n50);
criterion_main!(benches);
