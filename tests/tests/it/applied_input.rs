//! `StepRequest.applied_input` over the service: the answered input given back changes nothing
//! (bit for bit), a clipped one changes the observer, a malformed one is refused by name.

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{LtrMpcService, ServerConfig};
use ltrmpc_tests::{quadrotor_request, temp_dir};
use tonic::{Code, Request};

async fn session(svc: &LtrMpcService, id: &str) -> String {
    svc.open_session(Request::new(pb::OpenSessionRequest {
        controller_id: id.to_string(),
        solver: pb::Solver::UnconstrainedLs as i32,
        ..Default::default()
    }))
    .await
    .expect("opens")
    .into_inner()
    .session_id
}

fn step(sid: &str, k: u64, applied: Vec<f64>) -> Request<pb::StepRequest> {
    let t = k as f64 * 0.06;
    Request::new(pb::StepRequest {
        session_id: sid.to_string(),
        sequence: k,
        y_measured: vec![0.3 * t.sin(), 0.2 * t.cos(), 0.05 * t, 0.0],
        reference: vec![3.0, -2.0],
        solver: 0,
        applied_input: applied,
        bounds: None,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_applied_input_feeds_the_observer() {
    let svc = LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("applied"),
        ..ServerConfig::default()
    })
    .expect("service");
    let id = svc
        .tune(Request::new(quadrotor_request(
            pb::WeightPreset::InputDisturbance,
        )))
        .await
        .expect("tunes")
        .into_inner()
        .controller_id;
    let (plain, echoed, clipped) = (
        session(&svc, &id).await,
        session(&svc, &id).await,
        session(&svc, &id).await,
    );
    let mut last: Option<Vec<f64>> = None;
    let mut differs = false;
    for k in 1..=40 {
        let a = svc
            .step(step(&plain, k, vec![]))
            .await
            .expect("steps")
            .into_inner();
        let given = last.clone().unwrap_or_default();
        let b = svc
            .step(step(&echoed, k, given))
            .await
            .expect("steps")
            .into_inner();
        assert_eq!(
            a.u, b.u,
            "step {k}: the answered input given back changes nothing"
        );
        assert_eq!(a.state_estimate, b.state_estimate);
        let sat: Vec<f64> = last
            .as_ref()
            .map(|u| u.iter().map(|v| v.clamp(-0.5, 0.5)).collect())
            .unwrap_or_default();
        let c = svc
            .step(step(&clipped, k, sat))
            .await
            .expect("steps")
            .into_inner();
        differs |= c.state_estimate != a.state_estimate;
        last = Some(a.u);
    }
    assert!(differs, "a clipped applied input changes the observer");
    let e = svc
        .step(step(&plain, 41, vec![0.1]))
        .await
        .expect_err("one value for two inputs");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("applied_input"), "{}", e.message());
    svc.step(step(&plain, 41, vec![0.1, 0.2]))
        .await
        .expect("the refused step changed nothing");
}
