//! Per-step cost over loopback gRPC (quadrotor, unconstrained law): unary `Step` and the
//! streaming `Control` (one request and its response per step, as a control loop does), for the
//! quadrotor with fixed gains and with its scheduled input gain; the same over a Unix domain
//! socket; and the bare tonic echo of the same message sizes (`echo_*` rows, the baseline the
//! service's rows are read against; `target/release/grpc-latency --compare-echo` prints the
//! ratios from interleaved rounds).
//!
//! The server runs on its own multi-threaded runtime with one worker per core (what
//! `ltrmpc-server` uses); the client is a single-threaded runtime on the bench thread, as a
//! control loop in another process would be.

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use ltrmpc_benches::echo::{serve_echo_tcp, EchoClient};
use ltrmpc_client::{connect_channel, Client};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind_unix, serve_service_unix, LtrMpcService, ServerConfig};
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

type Group<'a> = criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>;

/// A streaming row: one request in flight at a time on `(tx, rx)` (a control loop's pattern).
fn bench_stream(
    group: &mut Group<'_>,
    name: &str,
    rt: &tokio::runtime::Runtime,
    sid: &str,
    (tx, mut rx): (
        tokio::sync::mpsc::Sender<pb::StepRequest>,
        tonic::Streaming<pb::StepResponse>,
    ),
) {
    let mut seq = 0u64;
    group.bench_function(name, |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let start = Instant::now();
                for _ in 0..iters {
                    seq += 1;
                    tx.send(request(sid, seq, pb::Solver::Unspecified))
                        .await
                        .expect("send");
                    rx.message().await.expect("ok").expect("response");
                }
                start.elapsed()
            })
        })
    });
}

/// A unary row: `$client.step(request($sid, k))` per iteration (the ltrmpc client or the echo's).
macro_rules! bench_unary {
    ($group:expr, $name:expr, $rt:expr, $client:expr, $sid:expr) => {{
        let mut seq = 0u64;
        $group.bench_function($name, |b| {
            b.iter_custom(|iters| {
                $rt.block_on(async {
                    let start = Instant::now();
                    for _ in 0..iters {
                        seq += 1;
                        $client
                            .step(request($sid, seq, pb::Solver::Unspecified))
                            .await
                            .expect("step");
                    }
                    start.elapsed()
                })
            })
        });
    }};
}

/// The quadrotor with fixed gains (no input-gain tables).
fn fixed_request() -> pb::TuneRequest {
    let mut fixed = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(p) = fixed.plant.as_mut() {
        p.input_gain.clear();
    }
    fixed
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
    let id = rt
        .block_on(client.tune(fixed_request()))
        .expect("tune")
        .controller_id;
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
    bench_unary!(group, "unary_step", rt, client, &sid);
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
        let stream = rt.block_on(client.control(4)).expect("stream");
        bench_stream(&mut group, name, &rt, &sid, stream);
    }
    // the same service over a Unix domain socket (co-located control loops)
    let sock = dir.join("ltrmpc.sock");
    let service = LtrMpcService::new(ServerConfig {
        data_dir: dir.join("uds-data"),
        ..ServerConfig::default()
    })
    .expect("service");
    let listener = server_rt.block_on(bind_unix(&sock)).expect("bind");
    server_rt.spawn(serve_service_unix(
        service,
        listener,
        std::future::pending(),
    ));
    let mut uds = rt
        .block_on(Client::connect(&format!("unix:{}", sock.display()), None))
        .expect("connect over the socket");
    let id_uds = rt
        .block_on(uds.tune(fixed_request()))
        .expect("tune")
        .controller_id;
    let open = |uds: &mut Client| {
        rt.block_on(uds.open_session(&id_uds, pb::Solver::UnconstrainedLs, vec![], vec![]))
            .expect("open")
    };
    // one real answer, in its own session: the echo's template
    let sid = open(&mut uds);
    let template = rt
        .block_on(uds.step(request(&sid, 1, pb::Solver::Unspecified)))
        .expect("step");
    let sid = open(&mut uds);
    bench_unary!(group, "unary_step_uds", rt, uds, &sid);
    let sid = open(&mut uds);
    let stream = rt.block_on(uds.control(4)).expect("stream");
    bench_stream(&mut group, "streaming_control_step_uds", &rt, &sid, stream);
    // the bare tonic echo: no session, no law, ltrmpc's messages at the sizes the server sends
    let echo_url = server_rt
        .block_on(serve_echo_tcp(template))
        .expect("echo server");
    let mut echo = EchoClient::new(
        rt.block_on(connect_channel(&echo_url))
            .expect("connect to the echo"),
    );
    bench_unary!(group, "echo_unary_step", rt, echo, "echo");
    let (tx, erx) = tokio::sync::mpsc::channel(4);
    let rx = rt
        .block_on(echo.control(tokio_stream::wrappers::ReceiverStream::new(erx)))
        .expect("echo stream")
        .into_inner();
    bench_stream(&mut group, "echo_streaming_step", &rt, "echo", (tx, rx));
    group.finish();
    let _ = std::fs::remove_dir_all(dir);
}

criterion_group!(benches, bench_grpc);
criterion_main!(benches);
