//! Per-step cost over loopback gRPC (quadrotor, unconstrained law): unary `Step` and the
//! streaming `Control` (one request and its response per step); and a load run outside Criterion:
//! 64 concurrent `Control` streams × 5000 steps, each one request in flight (a control loop's
//! pattern), printing the per-step round-trip p50 / p99 / max and the total rate (`--test`: 50
//! steps per session; `LTRMPC_LOAD_STEPS` overrides the 5000).

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use ltrmpc::service::{bind, serve_with_shutdown, ServerConfig};
use ltrmpc_benches::percentile;
use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_tests::quadrotor_request;

/// A runtime and a loopback server on a fresh data directory; the sender stops the server.
fn start_server(
    tag: &str,
) -> (
    tokio::runtime::Runtime,
    String,
    tokio::sync::oneshot::Sender<()>,
    std::path::PathBuf,
) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let dir = ltrmpc_tests::temp_dir(tag);
    let (url, stop) = rt.block_on(async {
        let (listener, addr) = bind("127.0.0.1:0".parse().expect("addr"))
            .await
            .expect("bind");
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let config = ServerConfig {
            data_dir: dir.clone(),
            ..ServerConfig::default()
        };
        tokio::spawn(async move {
            let _ = serve_with_shutdown(config, listener, async {
                let _ = rx.await;
            })
            .await;
        });
        (format!("http://{addr}"), tx)
    });
    (rt, url, stop, dir)
}

/// 64 concurrent streaming sessions, each stepping with one request in flight; per-step
/// round-trip latencies, all sessions pooled.
fn load_sessions(_c: &mut Criterion) {
    const SESSIONS: usize = 64;
    let steps: u64 = if std::env::args().any(|a| a == "--test") {
        50
    } else {
        std::env::var("LTRMPC_LOAD_STEPS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(5000)
    };
    let (rt, url, stop, dir) = start_server("bench-grpc-load");
    let (lat, total) = rt.block_on(async {
        let mut client = Client::connect(&url, None).await.expect("connect");
        let id = client
            .tune(quadrotor_request(pb::WeightPreset::Inverse))
            .await
            .expect("tune")
            .controller_id;
        let start = Instant::now();
        let mut tasks = Vec::new();
        for s in 0..SESSIONS {
            let mut c = client.clone();
            let id = id.clone();
            tasks.push(tokio::spawn(async move {
                let sid = c
                    .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
                    .await
                    .expect("open");
                let (tx, mut rx) = c.control(4).await.expect("stream");
                let mut lat = Vec::with_capacity(steps as usize);
                for k in 1..=steps {
                    let y = (k as f64 * 0.01 + s as f64).sin() * 0.1;
                    let t = Instant::now();
                    tx.send(pb::StepRequest {
                        session_id: sid.clone(),
                        sequence: k,
                        y_measured: vec![y, 0.0, -y, 0.0],
                        reference: vec![0.5, -0.5],
                        solver: 0,
                    })
                    .await
                    .expect("send");
                    let msg = rx.message().await.expect("ok").expect("response");
                    assert_eq!(msg.sequence, k, "session {s}: out of order");
                    lat.push(t.elapsed().as_secs_f64() * 1e6);
                }
                lat
            }));
        }
        let mut lat = Vec::with_capacity(SESSIONS * steps as usize);
        for t in tasks {
            lat.extend(t.await.expect("session task"));
        }
        (lat, start.elapsed())
    });
    let _ = stop.send(());
    drop(rt);
    let _ = std::fs::remove_dir_all(dir);
    println!(
        "{SESSIONS} sessions × {steps} steps (streaming, one request in flight each): per-step \
         round trip p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; {:.2} s in all, {:.0} steps/s",
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        percentile(&lat, 1.0),
        total.as_secs_f64(),
        lat.len() as f64 / total.as_secs_f64()
    );
}

fn bench_grpc(c: &mut Criterion) {
    let (rt, url, _stop, dir) = start_server("bench-grpc");
    let mut client = rt.block_on(Client::connect(&url, None)).expect("connect");
    let id = rt
        .block_on(client.tune(quadrotor_request(pb::WeightPreset::Inverse)))
        .expect("tune")
        .controller_id;
    let request = |sid: &str, k: u64| pb::StepRequest {
        session_id: sid.to_string(),
        sequence: k,
        y_measured: vec![0.01 * (k as f64).sin(), 0.0, 0.0, 0.0],
        reference: vec![0.5, -0.5],
        solver: 0,
    };
    let mut group = c.benchmark_group("grpc_step_quadrotor");
    group.measurement_time(Duration::from_secs(4));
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
                    client.step(request(&sid, seq)).await.expect("step");
                }
                start.elapsed()
            })
        })
    });
    // streaming Control: one request in flight at a time (a control loop's pattern)
    let sid2 = rt
        .block_on(client.open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![]))
        .expect("open");
    let (tx, mut rx) = rt.block_on(client.control(4)).expect("stream");
    let mut seq2 = 0u64;
    group.bench_function("streaming_control_step", |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let start = Instant::now();
                for _ in 0..iters {
                    seq2 += 1;
                    tx.send(request(&sid2, seq2)).await.expect("send");
                    rx.message().await.expect("ok").expect("response");
                }
                start.elapsed()
            })
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(dir);
}

criterion_group!(benches, bench_grpc, load_sessions);
criterion_main!(benches);
