//! Per-step cost over loopback gRPC (quadrotor, unconstrained law): unary `Step` and the
//! streaming `Control` (one request and its response per step, as a control loop does), for the
//! quadrotor with fixed gains and with its scheduled input gain.
//!
//! The server runs on its own multi-threaded runtime with one worker per core (what
//! `ltrmpc-server` uses); the client is a single-threaded runtime on the bench thread, as a
//! control loop in another process would be.

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use ltrmpc_tests::{quadrotor_request, TestServer};

fn request(sid: &str, k: u64, solver: pb::Solver) -> pb::StepRequest {
    pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.to_string(),
        sequence: k,
        y_measured: vec![0.01 * (k as f64).sin(), 0.0, 0.0, 0.0],
        reference: vec![0.5, -0.5],
        solver: solver as i32,
    }
}

fn bench_grpc(c: &mut Criterion) {
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("server runtime");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("client runtime");
    let dir = ltrmpc_tests::temp_dir("bench-grpc");
    let server = server_rt.block_on(TestServer::start(ServerConfig {
        data_dir: dir.clone(),
        ..ServerConfig::default()
    }));
    let url = server.url();
    let mut client = rt.block_on(Client::connect(&url, None)).expect("connect");
    // The quadrotor with fixed gains (no input-gain tables, so no B(u(k−1)) schedule): the law is
    // the precomputed first-move gain and the rows measure the service. The scheduled quadrotor
    // (`_scheduled` rows) adds the law's rebuild of H whenever u(k−1) changes.
    let mut fixed = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(p) = fixed.plant.as_mut() {
        p.input_gain.clear();
    }
    let id = rt.block_on(client.tune(fixed)).expect("tune").controller_id;
    let id_scheduled = rt
        .block_on(client.tune(quadrotor_request(pb::WeightPreset::Inverse)))
        .expect("tune")
        .controller_id;
    let mut group = c.benchmark_group("grpc_step_quadrotor");
    group.measurement_time(Duration::from_secs(5));
    // unary Step
    let sid = rt
        .block_on(client.open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![]))
        .expect("open");
    let mut seq = 0u64;
    group.bench_function("unary_step", |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let start = Instant::now();
                for _ in 0..iters {
                    seq += 1;
                    client
                        .step(request(&sid, seq, pb::Solver::Unspecified))
                        .await
                        .expect("step");
                }
                start.elapsed()
            })
        })
    });
    // streaming Control: one request in flight at a time (a control loop's pattern)
    for (name, controller, solver) in [
        ("streaming_control_step", &id, pb::Solver::UnconstrainedLs),
        (
            "streaming_control_step_scheduled",
            &id_scheduled,
            pb::Solver::UnconstrainedLs,
        ),
        (
            "streaming_control_step_clarabel_scheduled",
            &id_scheduled,
            pb::Solver::ClarabelQp,
        ),
    ] {
        let sid = rt
            .block_on(client.open_session(controller, solver, vec![], vec![]))
            .expect("open");
        let (tx, mut rx) = rt.block_on(client.control(4)).expect("stream");
        let mut seq = 0u64;
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                rt.block_on(async {
                    let start = Instant::now();
                    for _ in 0..iters {
                        seq += 1;
                        tx.send(request(&sid, seq, pb::Solver::Unspecified))
                            .await
                            .expect("send");
                        rx.message().await.expect("ok").expect("response");
                    }
                    start.elapsed()
                })
            })
        });
    }
    group.finish();
    let _ = std::fs::remove_dir_all(dir);
}

criterion_group!(benches, bench_grpc);
criterion_main!(benches);
