//! Study throughput: steps per second of `ltrmpc::study::tracking` (the whole closed loop: true
//! plant with noise, session observer, scheduled B(u(k−1)), law, metrics) on the first 10 s
//! (167 steps) of the quadrotor's normal and aggressive waypoint runs (docs/quadrotor.md stand-in
//! numbers), for the unconstrained law and Clarabel. Criterion reports the throughput in
//! elements (= steps) per second.
//!
//! `cargo bench -p ltrmpc-benches --bench study`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ltrmpc::session::SolverKind;
use ltrmpc::study;
use ltrmpc_benches::{quadrotor_controller, quadrotor_params};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

const DURATION_S: f64 = 10.0;

fn keep_going(_: f64, _: &str) -> bool {
    true
}

fn bench_study(c: &mut Criterion) {
    let ctrl = quadrotor_controller(50, true);
    let mut g = c.benchmark_group("study_tracking_10s");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    for (name, aggressive) in [("normal", false), ("aggressive", true)] {
        for (sname, solver) in [
            ("unconstrained_ls", SolverKind::UnconstrainedLs),
            ("clarabel_qp", SolverKind::ClarabelQp),
        ] {
            let mut params = quadrotor_params(aggressive);
            params.solvers = vec![solver];
            params.duration = Some(DURATION_S);
            let steps = study::tracking(Arc::clone(&ctrl), &params, &keep_going)
                .expect("study")
                .time
                .len();
            g.throughput(Throughput::Elements(steps as u64));
            g.bench_function(format!("{sname}/{name}"), |b| {
                b.iter(|| {
                    black_box(
                        study::tracking(Arc::clone(&ctrl), black_box(&params), &keep_going)
                            .expect("study"),
                    )
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_study);
criterion_main!(benches);
