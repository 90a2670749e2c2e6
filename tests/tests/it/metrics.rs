//! The Prometheus endpoint (`--metrics-addr`), scraped over HTTP on loopback: after known steps
//! of known solvers (unary and on a `Control` stream), refused steps and calls with known error
//! codes, the counters equal what was sent, the step histograms count every step of their solver,
//! the session gauge follows opens and closes, the tuning and store figures count the one tuning.

use std::collections::HashMap;
use std::net::SocketAddr;

use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind, serve_metrics, serve_service, LtrMpcService, ServerConfig};
use ltrmpc_tests::{quadrotor_request, temp_dir};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tonic::Code;

/// A server with metrics on: (gRPC URL, metrics address, stop sender).
async fn start() -> (String, SocketAddr, tokio::sync::oneshot::Sender<()>) {
    let (url, addr, stop) = start_with(true).await;
    (url, addr.expect("metrics on"), stop)
}

/// A server, with metrics or without: (gRPC URL, metrics address, stop sender).
async fn start_with(
    metrics: bool,
) -> (String, Option<SocketAddr>, tokio::sync::oneshot::Sender<()>) {
    let mut service = LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("metrics"),
        ..ServerConfig::default()
    })
    .expect("service");
    let mut maddr = None;
    if metrics {
        let m = service.enable_metrics().expect("metrics");
        let (mlistener, a) = bind("127.0.0.1:0".parse().expect("address"))
            .await
            .expect("bind metrics");
        tokio::spawn(serve_metrics(mlistener, m));
        maddr = Some(a);
    }
    let (listener, addr) = bind("127.0.0.1:0".parse().expect("address"))
        .await
        .expect("bind");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        serve_service(service, listener, async {
            let _ = rx.await;
        })
        .await
        .expect("server runs");
    });
    (format!("http://{addr}"), maddr, tx)
}

/// `GET path` over HTTP/1.1: (status line, body).
async fn http_get(addr: SocketAddr, path: &str) -> (String, String) {
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.expect("send");
    let mut buf = String::new();
    s.read_to_string(&mut buf).await.expect("read");
    let (head, body) = buf.split_once("\r\n\r\n").expect("a header block");
    (
        head.lines().next().unwrap_or("").to_string(),
        body.to_string(),
    )
}

/// The samples of a scrape: `name{labels}` (labels as written) → value.
async fn scrape(addr: SocketAddr) -> HashMap<String, f64> {
    let (status, body) = http_get(addr, "/metrics").await;
    assert!(status.contains("200"), "{status}");
    body.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').expect("name value");
            (k.to_string(), v.parse::<f64>().expect("a number"))
        })
        .collect()
}

fn get(m: &HashMap<String, f64>, key: &str) -> f64 {
    *m.get(key)
        .unwrap_or_else(|| panic!("{key} not in the scrape: {:?}", m.keys()))
}

fn steps(m: &HashMap<String, f64>, solver: &str, status: &str) -> f64 {
    get(
        m,
        &format!("ltrmpc_steps_total{{solver=\"{solver}\",status=\"{status}\"}}"),
    )
}

fn step_req(sid: &str, sequence: u64) -> pb::StepRequest {
    let k = sequence as f64;
    pb::StepRequest {
        session_id: sid.to_string(),
        sequence,
        y_measured: vec![0.01 * k, 0.0, -0.02 * k, 0.0],
        reference: vec![0.5, -0.5],
        solver: 0,
        applied_input: Vec::new(),
        bounds: None,
    }
}

/// The status name of a step answer, as the metrics label it.
fn status_of(r: &pb::StepResponse) -> &'static str {
    match r.info.as_ref().map(|i| i.status()) {
        Some(pb::SolveStatus::MaxIterations) => "max_iterations",
        Some(pb::SolveStatus::Fallback) => "fallback",
        _ => "optimal",
    }
}

#[tokio::test]
async fn the_scraped_counters_equal_the_steps_sent_and_errors_count_by_code() {
    let (url, maddr, stop) = start().await;
    let mut c = Client::connect(&url, None).await.expect("connect");
    let before = scrape(maddr).await;
    assert_eq!(get(&before, "ltrmpc_sessions_open"), 0.0);
    assert_eq!(steps(&before, "unconstrained_ls", "optimal"), 0.0);

    let id = c
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    let ls = c
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open ls");
    let qp = c
        .open_session(&id, pb::Solver::ClarabelQp, vec![], vec![])
        .await
        .expect("open clarabel");
    assert_eq!(get(&scrape(maddr).await, "ltrmpc_sessions_open"), 2.0);

    // 7 unary unconstrained steps; then one replayed sequence (refused: FAILED_PRECONDITION).
    let mut want: HashMap<(&str, &str), f64> = HashMap::new();
    for k in 1..=7 {
        let r = c.step(step_req(&ls, k)).await.expect("step");
        *want.entry(("unconstrained_ls", status_of(&r))).or_default() += 1.0;
    }
    let e = c
        .raw()
        .step(step_req(&ls, 7))
        .await
        .expect_err("a replayed sequence");
    assert_eq!(e.code(), Code::FailedPrecondition, "{e}");
    *want.entry(("unconstrained_ls", "error")).or_default() += 1.0;

    // 5 Clarabel steps on a Control stream, then a replay that ends the stream.
    let (tx, mut rx) = c.control(8).await.expect("stream");
    for k in 1..=5 {
        tx.send(step_req(&qp, k)).await.expect("send");
        let r = rx.message().await.expect("ok").expect("answer");
        *want.entry(("clarabel_qp", status_of(&r))).or_default() += 1.0;
    }
    tx.send(step_req(&qp, 2)).await.expect("send the replay");
    let e = rx.message().await.expect_err("a replay ends the stream");
    assert_eq!(e.code(), Code::FailedPrecondition, "{e}");
    *want.entry(("clarabel_qp", "error")).or_default() += 1.0;
    drop((tx, rx));

    // A step on no session (NOT_FOUND, before any solver runs), an empty controller id
    // (INVALID_ARGUMENT).
    let e = c
        .raw()
        .step(step_req("no-such-session", 1))
        .await
        .expect_err("no session");
    assert_eq!(e.code(), Code::NotFound, "{e}");
    let e = c
        .raw()
        .get_controller(pb::GetControllerRequest {
            controller_id: String::new(),
        })
        .await
        .expect_err("empty id");
    assert_eq!(e.code(), Code::InvalidArgument, "{e}");

    let m = scrape(maddr).await;
    for solver in ["unconstrained_ls", "clarabel_qp", "daqp_qp"] {
        let mut total = 0.0;
        for status in ["optimal", "max_iterations", "fallback", "error"] {
            let w = want.get(&(solver, status)).copied().unwrap_or(0.0);
            assert_eq!(steps(&m, solver, status), w, "{solver} {status}");
            total += w;
        }
        let count = get(
            &m,
            &format!("ltrmpc_step_seconds_count{{solver=\"{solver}\"}}"),
        );
        assert_eq!(count, total, "{solver}: one latency sample per step");
    }
    assert_eq!(steps(&m, "unconstrained_ls", "optimal"), 7.0);
    let qp_answered: f64 = ["optimal", "max_iterations", "fallback"]
        .iter()
        .map(|s| steps(&m, "clarabel_qp", s))
        .sum();
    assert_eq!(qp_answered, 5.0);
    // Errors by code: two replays (one unary, one on the stream), the missing session, the
    // empty id; nothing else.
    assert_eq!(
        get(&m, "ltrmpc_errors_total{code=\"FAILED_PRECONDITION\"}"),
        2.0
    );
    assert_eq!(get(&m, "ltrmpc_errors_total{code=\"NOT_FOUND\"}"), 1.0);
    assert_eq!(
        get(&m, "ltrmpc_errors_total{code=\"INVALID_ARGUMENT\"}"),
        1.0
    );
    assert_eq!(get(&m, "ltrmpc_errors_total{code=\"INTERNAL\"}"), 0.0);
    // One tuning, stored once; the refused stream kept its session open.
    assert_eq!(get(&m, "ltrmpc_tunings_total{outcome=\"ok\"}"), 1.0);
    assert_eq!(get(&m, "ltrmpc_tuning_seconds_count"), 1.0);
    assert_eq!(
        get(&m, "ltrmpc_store_seconds_count{operation=\"put\"}"),
        1.0
    );
    assert_eq!(get(&m, "ltrmpc_sessions_open"), 2.0);

    // Sessions down: close one, and a Control stream that finishes closes the other.
    c.close_session(&ls).await.expect("close");
    assert_eq!(get(&scrape(maddr).await, "ltrmpc_sessions_open"), 1.0);
    let (tx, mut rx) = c.control(2).await.expect("stream");
    tx.send(step_req(&qp, 6)).await.expect("send");
    rx.message().await.expect("ok").expect("answer");
    drop(tx);
    assert!(rx.message().await.expect("clean end").is_none());
    let m = scrape(maddr).await;
    assert_eq!(get(&m, "ltrmpc_sessions_open"), 0.0);
    assert_eq!(
        get(&m, "ltrmpc_step_seconds_count{solver=\"clarabel_qp\"}"),
        7.0
    );

    let (status, _) = http_get(maddr, "/other").await;
    assert!(status.contains("404"), "{status}");
    let _ = stop.send(());
}

#[tokio::test]
async fn a_study_is_counted_by_kind_and_outcome() {
    let (url, maddr, stop) = start().await;
    let mut c = Client::connect(&url, None).await.expect("connect");
    let id = c
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    let req = |duration: f64| pb::StudyRequest {
        controller_id: id.clone(),
        kind: Some(pb::study_request::Kind::Tracking(pb::TrackingStudy {
            solvers: vec![pb::Solver::UnconstrainedLs as i32],
            duration: Some(duration),
            ..Default::default()
        })),
    };
    c.study_report(req(1.0), |_| {}).await.expect("a study");
    let e = c
        .study_report(req(-1.0), |_| {})
        .await
        .expect_err("a negative duration");
    assert!(e.to_string().contains("duration"), "{e}");
    let m = scrape(maddr).await;
    assert_eq!(
        get(&m, "ltrmpc_studies_total{kind=\"tracking\",outcome=\"ok\"}"),
        1.0
    );
    // The refused request never started a study: it is an error by code, not a study.
    assert!(!m.contains_key("ltrmpc_studies_total{kind=\"tracking\",outcome=\"error\"}"));
    assert_eq!(
        get(&m, "ltrmpc_errors_total{code=\"INVALID_ARGUMENT\"}"),
        1.0
    );
    let _ = stop.send(());
}

/// The per-step cost of the metrics (ignored: a measurement, run with `cargo test -p
/// ltrmpc-tests --test it measure_the_step_cost -- --ignored --nocapture`): the load generator's
/// 64 lock-step `Control` streams of unscheduled quadrotor steps against a server without metrics
/// and one with, alternated, each run's throughput and p50 printed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore]
async fn measure_the_step_cost_with_and_without_metrics() {
    use ltrmpc_client::load::{self, LoadConfig};
    let steps: u64 = std::env::var("MEASURE_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let mut servers = Vec::new();
    for on in [false, true] {
        let (url, _, stop) = start_with(on).await;
        let client = Client::connect(&url, None).await.expect("connect");
        let mut req = quadrotor_request(pb::WeightPreset::Inverse);
        if let Some(p) = req.plant.as_mut() {
            p.input_gain.clear();
        }
        let id = client.clone().tune(req).await.expect("tune").controller_id;
        servers.push((on, client, id, stop));
    }
    for round in 0..2 {
        for (on, client, id, _) in &servers {
            let cfg = LoadConfig {
                timeout: std::time::Duration::from_secs(300),
                ..LoadConfig::new(id.clone(), 64, steps)
            };
            let r = load::run(client, &cfg).await.expect("load runs");
            assert!(r.is_clean(), "{r}");
            println!(
                "round {round}, metrics {}: {} steps in {:.2} s = {:.0} steps/s, p50 {:.3} ms, \
                 p99 {:.3} ms",
                if *on { "on " } else { "off" },
                r.answered,
                r.elapsed.as_secs_f64(),
                r.answered as f64 / r.elapsed.as_secs_f64(),
                r.p50.as_secs_f64() * 1e3,
                r.p99.as_secs_f64() * 1e3
            );
        }
    }
    for (_, _, _, stop) in servers {
        let _ = stop.send(());
    }
}
