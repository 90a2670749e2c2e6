//! Co-located control loops over a Unix domain socket (`--addr unix:PATH`, `unix:PATH` client
//! URLs): the same answers as over loopback TCP, bit for bit, from the same requests; a stale socket
//! file is replaced, a live one or another file is refused.

use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind_unix, serve_service_unix, LtrMpcService, ServerConfig};
use ltrmpc_tests::{open_quadrotor_session, temp_dir, TestServer};

/// 50 steps of a session opened on the quadrotor, as (u, state estimate) per step.
async fn run(client: &mut Client) -> Vec<(Vec<f64>, Vec<f64>)> {
    let (_, sid) = open_quadrotor_session(client).await;
    let mut out = Vec::new();
    for k in 1..=50u64 {
        let t = k as f64 * 0.06;
        let r = client
            .step(pb::StepRequest {
                session_id: sid.clone(),
                sequence: k,
                y_measured: vec![0.1 * t, 0.05 * t, 0.01, -0.02],
                reference: vec![1.0, -0.5],
                ..Default::default()
            })
            .await
            .expect("step");
        out.push((r.u, r.state_estimate));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_unix_socket_serves_the_same_answers_as_tcp() {
    let dir = temp_dir("uds");
    let path = dir.join("ltrmpc.sock");
    let service = LtrMpcService::new(ServerConfig {
        data_dir: dir.join("data"),
        ..ServerConfig::default()
    })
    .expect("service");
    let listener = bind_unix(&path).await.expect("bind");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve_service_unix(service, listener, async {
        let _ = rx.await;
    }));
    let url = format!("unix:{}", path.display());
    let mut uds = Client::connect(&url, None)
        .await
        .expect("connect over the socket");
    let over_uds = run(&mut uds).await;

    let tcp_server = TestServer::start_default().await;
    let mut tcp = Client::connect(&tcp_server.url(), None)
        .await
        .expect("connect");
    let over_tcp = run(&mut tcp).await;
    assert_eq!(over_uds, over_tcp, "the socket's answers differ from TCP's");

    // a second server cannot take a socket in use
    let err = bind_unix(&path).await.expect_err("socket in use");
    assert!(err.to_string().contains("another server"), "{err}");
    let _ = tx.send(());
    server.await.expect("joins").expect("serves");
    tcp_server.stop().await;

    // the socket file left behind is stale now: a new server replaces it
    assert!(path.exists());
    let listener = bind_unix(&path).await.expect("a stale socket is replaced");
    drop(listener);
    // a file that is not a socket is never removed
    let plain = dir.join("not-a-socket");
    std::fs::write(&plain, b"data").expect("write");
    let err = bind_unix(&plain).await.expect_err("not a socket");
    assert!(err.to_string().contains("not a socket"), "{err}");
    assert_eq!(std::fs::read(&plain).expect("kept"), b"data");
}
