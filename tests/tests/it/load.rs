//! The load generator against an in-process server on loopback: 64 concurrent `Control` streams ×
//! 5000 lock-step steps, every step answered exactly once and in order; throughput and p50/p99
//! latency are printed. The controller is the quadrotor without its input-gain schedule, so that
//! the transport and the session machinery are measured (with the schedule each step rebuilds the
//! condensed problem, about a millisecond of numerics). Also: the generator notices what it is
//! meant to notice.

use ltrmpc_client::load::{self, LoadConfig};
use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_tests::{quadrotor_request, TestServer};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixty_four_sessions_of_five_thousand_steps_lose_nothing() {
    let srv = TestServer::start_default().await;
    let client = Client::connect(&srv.url(), None).await.expect("connect");
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(p) = req.plant.as_mut() {
        p.input_gain.clear();
    }
    let id = client.clone().tune(req).await.expect("tune").controller_id;
    let cfg = LoadConfig {
        timeout: std::time::Duration::from_secs(120),
        ..LoadConfig::new(id, 64, 5000)
    };
    let report = load::run(&client, &cfg).await.expect("load runs");
    println!("{report}");
    assert_eq!(report.answered, 64 * 5000, "{report}");
    assert_eq!(report.lost, 0);
    assert_eq!(report.duplicated, 0);
    assert_eq!(report.reordered, 0);
    assert_eq!(report.errors, 0, "{:?}", report.first_error);
    assert!(report.is_clean());
    assert!(report.p50 <= report.p99 && report.p99 <= report.max);
    assert!(report.p50 > std::time::Duration::ZERO);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_generator_reports_failures_and_pipelines() {
    let srv = TestServer::start(ltrmpc_server::service::ServerConfig {
        data_dir: ltrmpc_tests::temp_dir("load-small"),
        max_sessions: 3,
        ..Default::default()
    })
    .await;
    let client = Client::connect(&srv.url(), None).await.expect("connect");
    // unknown controller: an error before any load
    let e = load::run(&client, &LoadConfig::new("f".repeat(32), 2, 10)).await;
    assert!(e.is_err());
    let id = client
        .clone()
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    // more sessions than the server allows: counted as errors and lost steps, not hidden
    let report = load::run(&client, &LoadConfig::new(id.clone(), 5, 50))
        .await
        .expect("runs");
    println!("{report}");
    assert!(!report.is_clean());
    assert_eq!(report.errors, 2, "{report}");
    assert_eq!(report.answered, 3 * 50);
    assert_eq!(report.lost, 2 * 50);
    assert!(report
        .first_error
        .as_deref()
        .is_some_and(|e| e.contains("ResourceExhausted") || e.contains("resource")));
    // the first run's sessions end with their streams, which the server sees a little later:
    // wait until all three session slots are free again (unary opens and closes, at most 5 s)
    let t0 = std::time::Instant::now();
    loop {
        let mut c = client.clone();
        let mut open = Vec::new();
        for _ in 0..3 {
            match c
                .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
                .await
            {
                Ok(sid) => open.push(sid),
                Err(_) => break,
            }
        }
        let all = open.len() == 3;
        for sid in &open {
            c.close_session(sid).await.expect("close");
        }
        if all {
            break;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(5),
            "sessions not freed"
        );
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    // a pipelined window of 8 steps in flight: still exact
    let cfg = LoadConfig {
        window: 8,
        ..LoadConfig::new(id.clone(), 3, 500)
    };
    let report = load::run(&client, &cfg).await.expect("runs");
    println!("{report}");
    assert!(report.is_clean(), "{report}");
    // a regulator-form controller takes no reference: the probe finds out
    let mut reg = quadrotor_request(pb::WeightPreset::InputDisturbance);
    if let Some(s) = reg.spec.as_mut() {
        s.formulation = pb::Formulation::Regulator as i32;
    }
    let rid = client.clone().tune(reg).await.expect("tune").controller_id;
    let report = load::run(&client, &LoadConfig::new(rid, 2, 100))
        .await
        .expect("runs");
    assert!(report.is_clean(), "{report}");
    srv.stop().await;
}
