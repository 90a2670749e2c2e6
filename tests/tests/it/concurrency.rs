//! 64 concurrent streaming sessions × 2000 steps: every step answered exactly once, in order.

use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_tests::{quadrotor_request, TestServer};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixty_four_streams_of_two_thousand_steps() {
    const SESSIONS: usize = 64;
    const STEPS: u64 = 2000;
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = client
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    let mut tasks = Vec::new();
    for s in 0..SESSIONS {
        let mut c = client.clone();
        let id = id.clone();
        tasks.push(tokio::spawn(async move {
            let sid = c
                .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
                .await
                .expect("open");
            let (tx, mut rx) = c.control(32).await.expect("stream");
            let sid2 = sid.clone();
            let sender = tokio::spawn(async move {
                for k in 1..=STEPS {
                    let y = (k as f64 * 0.01 + s as f64).sin() * 0.1;
                    let req = pb::StepRequest {
                        session_id: sid2.clone(),
                        sequence: k,
                        y_measured: vec![y, 0.0, -y, 0.0],
                        reference: vec![0.0, 0.0],
                        solver: 0,
                        applied_input: Vec::new(),
                        bounds: None,
                    };
                    if tx.send(req).await.is_err() {
                        return;
                    }
                }
            });
            let mut next = 1u64;
            while let Some(msg) = rx.message().await.expect("stream ok") {
                assert_eq!(
                    msg.sequence, next,
                    "session {s}: out of order or duplicated"
                );
                next += 1;
                if next > STEPS {
                    break;
                }
            }
            sender.await.expect("sender");
            next - 1
        }));
    }
    let bounded = tokio::time::timeout(std::time::Duration::from_secs(240), async {
        let mut total = 0;
        for t in tasks {
            total += t.await.expect("session task");
        }
        total
    })
    .await
    .expect("finished within the bound");
    assert_eq!(
        bounded,
        SESSIONS as u64 * STEPS,
        "every step answered exactly once"
    );
    srv.stop().await;
}
