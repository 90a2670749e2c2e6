//! Cost against the plant's state dimension: seeded random plants (`ltrmpc_benches::random_plant`;
//! stable and passive, 4 inputs, 4 measured = controlled outputs y = Bᵀx) of n = 6, 12, 24, 36, 60
//! states, the `input_disturbance` preset, N = 25 (100 variables, as the quadrotor's N = 50).
//! Per n: the tuning time (without the loop sweep), and the per-step cost in process of the
//! unconstrained law and of Clarabel (the default law, and without its warm active-set stage) on
//! the plant's recorded closed loop (set-point steps that
//! saturate the ±1 inputs in the transient, Clarabel in the loop; `ltrmpc_benches::random_case`).
//!
//! `cargo bench -p ltrmpc-benches --bench state_dim`

use criterion::{criterion_group, criterion_main, Criterion};
use ltrmpc::mpc::{ClarabelLaw, ClarabelSettings, UnconstrainedLaw};
use ltrmpc::session::Prepared;
use ltrmpc::tuning;
use ltrmpc_benches::{
    percentile, random_case, random_spec, replay_step, solver_steps, timed_steps,
};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

const HORIZON: usize = 25;

fn bench_state_dim(c: &mut Criterion) {
    let mut g = c.benchmark_group("state_dim");
    g.sample_size(10)
        .measurement_time(Duration::from_millis(1500))
        .warm_up_time(Duration::from_millis(300));
    for n in [6, 12, 24, 36, 60] {
        let (plant, ctrl, rec) = random_case(n, HORIZON);
        let spec = random_spec(4, HORIZON);
        g.bench_function(format!("tune_without_sweep/n{n}"), |b| {
            b.iter(|| tuning::tune_without_sweep(black_box(&plant), black_box(&spec)))
        });
        let qp = Prepared::new(Arc::clone(&ctrl))
            .expect("prepared")
            .qp()
            .clone();
        let qp_only = solver_steps(&rec);
        let mut unc = UnconstrainedLaw::new(qp.clone(), true);
        let mut clar = ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).expect("law");
        let mut ipm = ClarabelLaw::new(qp, ClarabelSettings::ipm_only()).expect("law");
        let mut u = vec![0.0; 4];
        let mut k = 0;
        g.bench_function(format!("unconstrained_step/n{n}"), |b| {
            b.iter(|| replay_step(&mut unc, &rec.steps, &mut k, &mut u))
        });
        if !qp_only.is_empty() {
            let mut k = 0;
            g.bench_function(format!("clarabel_step_qp_only/n{n}"), |b| {
                b.iter(|| replay_step(&mut clar, &qp_only, &mut k, &mut u))
            });
            let mut k = 0;
            g.bench_function(format!("clarabel_ipm_step_qp_only/n{n}"), |b| {
                b.iter(|| replay_step(&mut ipm, &qp_only, &mut k, &mut u))
            });
        }
        let tu = timed_steps(&mut unc, &rec.steps, 2);
        let tc = timed_steps(&mut clar, &qp_only, 2);
        let ti = timed_steps(&mut ipm, &qp_only, 2);
        println!(
            "n = {n} (+{} disturbance states), N = {HORIZON}: {} steps, {} QP steps; \
             unconstrained median {:.2} µs, Clarabel QP step median {:.0} µs p99 {:.0} µs \
             (IPM only: median {:.0} µs p99 {:.0} µs)",
            ctrl.observer.a_dk.nrows(),
            rec.steps.len(),
            qp_only.len(),
            percentile(&tu, 0.5),
            percentile(&tc, 0.5),
            percentile(&tc, 0.99),
            percentile(&ti, 0.5),
            percentile(&ti, 0.99)
        );
    }
    g.finish();
}

criterion_group!(benches, bench_state_dim);
criterion_main!(benches);
