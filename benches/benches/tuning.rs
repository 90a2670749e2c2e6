//! Tuning cost: the quadrotor (docs/quadrotor.md stand-in numbers; design, discretisation, gains,
//! poles; with and without the frequency sweep) and a seeded random plant with 20 states,
//! 4 inputs and 4 outputs (`ltrmpc_benches::random_plant`: stable, passive, y = Bᵀx; the
//! `input_disturbance` preset, N = 25).
//!
//! `cargo bench -p ltrmpc-benches --bench tuning`

use criterion::{criterion_group, criterion_main, Criterion};
use ltrmpc::quadrotor;
use ltrmpc::tuning::{self, WeightPreset};
use ltrmpc_benches::{random_plant, random_spec};
use std::hint::black_box;
use std::time::Duration;

fn bench_tuning(c: &mut Criterion) {
    let plant = quadrotor::plant();
    let mut group = c.benchmark_group("tune_quadrotor");
    group
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    for (name, preset) in [
        ("inverse", WeightPreset::Inverse),
        ("input_disturbance", WeightPreset::InputDisturbance),
    ] {
        let spec = quadrotor::spec(preset);
        group.bench_function(format!("{name}/without_sweep"), |b| {
            b.iter(|| tuning::tune_without_sweep(black_box(&plant), black_box(&spec)))
        });
    }
    let spec = quadrotor::spec(WeightPreset::Inverse);
    group.sample_size(20);
    group.bench_function("inverse/with_sweep", |b| {
        b.iter(|| tuning::tune(black_box(&plant), black_box(&spec)))
    });
    group.finish();

    let plant = random_plant(20, 4, 20);
    let spec = random_spec(4, 25);
    let ctrl = tuning::tune_without_sweep(&plant, &spec).expect("the random plant tunes");
    println!(
        "random plant n = 20, m = 4, l = 4: γ_min {:.3}, {} disturbance states, warnings {:?}",
        ctrl.diagnostics.gamma_min,
        ctrl.observer.a_dk.nrows(),
        ctrl.diagnostics.warnings
    );
    let mut group = c.benchmark_group("tune_random_n20_m4_l4");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    group.bench_function("input_disturbance/without_sweep", |b| {
        b.iter(|| tuning::tune_without_sweep(black_box(&plant), black_box(&spec)))
    });
    group.bench_function("input_disturbance/with_sweep", |b| {
        b.iter(|| tuning::tune(black_box(&plant), black_box(&spec)))
    });
    group.finish();
}

criterion_group!(benches, bench_tuning);
criterion_main!(benches);
