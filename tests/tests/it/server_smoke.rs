//! The server starts on port 0, answers health and reflection, and unimplemented RPCs answer a status.

use std::net::SocketAddr;

use ltrmpc_proto::v1::ltr_mpc_client::LtrMpcClient;
use ltrmpc_server::service::{bind, serve_with_shutdown, ServerConfig};
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

async fn start() -> (
    SocketAddr,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<()>,
) {
    let (listener, addr) = bind("127.0.0.1:0".parse().expect("literal address"))
        .await
        .expect("bind loopback");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let dir = std::env::temp_dir().join(format!("ltrmpc-smoke-{}", addr.port()));
    let config = ServerConfig {
        data_dir: dir,
        ..ServerConfig::default()
    };
    let handle = tokio::spawn(async move {
        serve_with_shutdown(config, listener, async {
            let _ = rx.await;
        })
        .await
        .expect("server runs");
    });
    (addr, tx, handle)
}

#[tokio::test]
async fn health_serves_and_rpcs_answer_a_status() {
    let (addr, stop, handle) = start().await;
    let url = format!("http://{addr}");
    let channel = tonic::transport::Endpoint::from_shared(url.clone())
        .expect("valid url")
        .connect()
        .await
        .expect("connect");
    let mut health = HealthClient::new(channel);
    let resp = health
        .check(HealthCheckRequest {
            service: "ltrmpc.v1.LtrMpc".into(),
        })
        .await
        .expect("health answers")
        .into_inner();
    assert_eq!(
        resp.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    let mut client = LtrMpcClient::connect(url).await.expect("connect");
    let status = client
        .tune(ltrmpc_proto::v1::TuneRequest::default())
        .await
        .expect_err("no Tune yet");
    assert_ne!(status.code(), tonic::Code::Ok);
    stop.send(()).expect("server still running");
    handle.await.expect("server exits cleanly");
}
