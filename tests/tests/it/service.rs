//! The service over real loopback gRPC: tune, sessions, streaming, the store across restarts, and
//! every error class of API.md.

use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use ltrmpc_tests::{mat_of, quadrotor_request, temp_dir, TestServer};
use tonic::Code;

async fn tuned(client: &mut Client, preset: pb::WeightPreset) -> pb::TuneResponse {
    client
        .tune(quadrotor_request(preset))
        .await
        .expect("quadrotor tunes over gRPC")
}

fn code(e: ltrmpc_client::ClientError) -> Code {
    match e {
        ltrmpc_client::ClientError::Status(s) => s.code(),
        other => panic!("expected a status, got {other}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tune_open_stream_1000_steps_close() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let resp = tuned(&mut client, pb::WeightPreset::Inverse).await;
    let d = resp.diagnostics.as_ref().expect("diagnostics");
    assert!((d.gamma_min - 2f64.sqrt()).abs() < 1e-6);
    // same plant and spec → same id
    let again = tuned(&mut client, pb::WeightPreset::Inverse).await;
    assert_eq!(again.controller_id, resp.controller_id);
    let sid = client
        .open_session(
            &resp.controller_id,
            pb::Solver::UnconstrainedLs,
            vec![],
            vec![],
        )
        .await
        .expect("open");
    let (tx, mut rx) = client.control(16).await.expect("control stream");
    let sender = tokio::spawn({
        let sid = sid.clone();
        async move {
            for k in 1..=1000u64 {
                let req = pb::StepRequest {
                    applied_input: Vec::new(),
                    bounds: None,
                    session_id: sid.clone(),
                    sequence: k,
                    y_measured: vec![0.0; 4],
                    reference: vec![0.5, -0.5],
                    solver: 0,
                };
                if tx.send(req).await.is_err() {
                    break;
                }
            }
        }
    });
    let mut seen = 0u64;
    while seen < 1000 {
        let msg = rx.message().await.expect("stream ok").expect("a response");
        seen += 1;
        assert_eq!(msg.sequence, seen, "responses in order, each once");
        assert_eq!(msg.u.len(), 2);
        assert!(msg.u.iter().all(|v| v.is_finite()));
    }
    sender.await.expect("sender");
    drop(rx);
    // the stream ended: its session is freed
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    let step = client
        .step(pb::StepRequest {
            applied_input: Vec::new(),
            bounds: None,
            session_id: sid.clone(),
            sequence: 1001,
            y_measured: vec![0.0; 4],
            reference: vec![0.0, 0.0],
            solver: 0,
        })
        .await;
    assert_eq!(code(step.expect_err("freed")), Code::NotFound);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn controllers_survive_a_restart_on_the_same_data_dir() {
    let dir = temp_dir("restart");
    let cfg = ServerConfig {
        data_dir: dir.clone(),
        ..ServerConfig::default()
    };
    let srv = TestServer::start(cfg.clone()).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let resp = tuned(&mut client, pb::WeightPreset::InputDisturbance).await;
    srv.stop().await;
    let srv = TestServer::start(cfg).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let got = client
        .get_controller(&resp.controller_id)
        .await
        .expect("still there after restart");
    assert_eq!(got.controller, resp.controller);
    let err = client
        .get_controller("0123456789abcdef0123456789abcdef")
        .await;
    assert_eq!(code(err.expect_err("unknown id")), Code::NotFound);
    srv.stop().await;
    let _ = std::fs::remove_dir_all(dir);
}

/// Closed loop through `Control` on the nominal plant (its exact ZOH from the returned controller)
/// with a constant input disturbance: steps in x and y are tracked with no steady-state offset.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn closed_loop_tracks_steps_without_offset_under_an_input_disturbance() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    // `inverse` is not offset-free for an input disturbance (its integrators inject along A_n C⁺,
    // not where the inputs enter; docs/method.md §2), so the offset-free claim is checked with
    // `input_disturbance`.
    {
        let preset = pb::WeightPreset::InputDisturbance;
        let resp = tuned(&mut client, preset).await;
        let c = resp.controller.as_ref().expect("controller");
        let (a, b, cm) = (mat_of(&c.a_nk), mat_of(&c.b_nk), mat_of(&c.c_meas));
        let sid = client
            .open_session(
                &resp.controller_id,
                pb::Solver::UnconstrainedLs,
                vec![],
                vec![],
            )
            .await
            .expect("open");
        let (tx, mut rx) = client.control(4).await.expect("stream");
        let mut x = nalgebra::DVector::<f64>::zeros(6);
        let d = nalgebra::DVector::from_vec(vec![0.03, -0.03]);
        let steps_per_phase = 600; // 36 s each
        let phases = [[1.0, 0.0], [1.0, 1.0]];
        let mut seq = 0u64;
        for r in phases {
            let mut last_err = f64::INFINITY;
            for k in 0..steps_per_phase {
                let y = &cm * &x;
                seq += 1;
                tx.send(pb::StepRequest {
                    session_id: sid.clone(),
                    sequence: seq,
                    y_measured: y.iter().copied().collect(),
                    reference: r.to_vec(),
                    solver: 0,
                    applied_input: Vec::new(),
                    bounds: None,
                })
                .await
                .expect("send");
                let resp = rx.message().await.expect("ok").expect("response");
                let u = nalgebra::DVector::from_vec(resp.u.clone());
                x = &a * &x + &b * (u + &d);
                if k == steps_per_phase - 1 {
                    last_err = ((x[0] - r[0]).powi(2) + (x[3] - r[1]).powi(2)).sqrt();
                }
            }
            println!("{preset:?}: reference {r:?}, final error {last_err:.2e}");
            assert!(
                last_err < 1e-3,
                "{preset:?}: offset {last_err} at reference {r:?}"
            );
        }
        drop(tx);
    }
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_class_answers_its_status() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    // INVALID_ARGUMENT: negative sample time, N = 0, NaN, wrong shapes — with the field path
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = req.spec.as_mut() {
        s.sample_time = -0.06;
    }
    match client.tune(req).await {
        Err(ltrmpc_client::ClientError::Status(s)) => {
            assert_eq!(s.code(), Code::InvalidArgument);
            assert!(s.message().contains("spec.sample_time"), "{}", s.message());
        }
        other => panic!("expected INVALID_ARGUMENT, got {other:?}"),
    }
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = req.spec.as_mut() {
        s.horizon = 0;
    }
    assert_eq!(
        code(client.tune(req).await.expect_err("N = 0")),
        Code::InvalidArgument
    );
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(a) = req
        .plant
        .as_mut()
        .and_then(|p| p.model.as_mut())
        .and_then(|m| m.a.as_mut())
    {
        a.data[3] = f64::NAN;
    }
    match client.tune(req).await {
        Err(ltrmpc_client::ClientError::Status(s)) => {
            assert_eq!(s.code(), Code::InvalidArgument);
            assert!(s.message().contains("plant.model.a"), "{}", s.message());
        }
        other => panic!("expected INVALID_ARGUMENT, got {other:?}"),
    }
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(b) = req
        .plant
        .as_mut()
        .and_then(|p| p.model.as_mut())
        .and_then(|m| m.b.as_mut())
    {
        b.data.pop();
    }
    assert_eq!(
        code(client.tune(req).await.expect_err("shape")),
        Code::InvalidArgument
    );
    // over the size limit
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = req.spec.as_mut() {
        s.horizon = 100_000;
    }
    assert_eq!(
        code(client.tune(req).await.expect_err("N too big")),
        Code::InvalidArgument
    );
    // FAILED_PRECONDITION: the inverse weight would cancel an unstable mode
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(a) = req
        .plant
        .as_mut()
        .and_then(|p| p.model.as_mut())
        .and_then(|m| m.a.as_mut())
    {
        a.data[2 * 6 + 2] = 0.5; // negative damping on the x axis
    }
    match client.tune(req).await {
        Err(ltrmpc_client::ClientError::Status(s)) => {
            assert_eq!(s.code(), Code::FailedPrecondition);
            assert!(s.message().contains("cancel"), "{}", s.message());
        }
        other => panic!("expected FAILED_PRECONDITION, got {other:?}"),
    }
    // NOT_FOUND: unknown controller and session ids
    let e = client
        .open_session(
            "ffffffffffffffffffffffffffffffff",
            pb::Solver::UnconstrainedLs,
            vec![],
            vec![],
        )
        .await;
    assert_eq!(code(e.expect_err("unknown controller")), Code::NotFound);
    let e = client.close_session("nope").await;
    assert_eq!(code(e.expect_err("unknown session")), Code::NotFound);
    // sequence not the next one: FAILED_PRECONDITION, and nothing changes
    let resp = tuned(&mut client, pb::WeightPreset::Inverse).await;
    let sid = client
        .open_session(
            &resp.controller_id,
            pb::Solver::UnconstrainedLs,
            vec![],
            vec![],
        )
        .await
        .expect("open");
    let step = |seq: u64, y: Vec<f64>| pb::StepRequest {
        session_id: sid.clone(),
        sequence: seq,
        y_measured: y,
        reference: vec![0.1, 0.2],
        solver: 0,
        applied_input: Vec::new(),
        bounds: None,
    };
    let e = client.step(step(2, vec![0.0; 4])).await;
    assert_eq!(code(e.expect_err("out of order")), Code::FailedPrecondition);
    let e = client.step(step(1, vec![0.0; 3])).await;
    assert_eq!(code(e.expect_err("wrong y length")), Code::InvalidArgument);
    let e = client
        .step(step(1, vec![f64::INFINITY, 0.0, 0.0, 0.0]))
        .await;
    assert_eq!(code(e.expect_err("Inf y")), Code::InvalidArgument);
    let first = client
        .step(step(1, vec![0.1, 0.0, 0.0, 0.0]))
        .await
        .expect("step 1");
    assert_eq!(first.sequence, 1);
    // resume: a second session opened from the first's state continues identically
    let sid2 = client
        .open_session(
            &resp.controller_id,
            pb::Solver::UnconstrainedLs,
            first.state_estimate.clone(),
            first.u.clone(),
        )
        .await
        .expect("resume");
    let a2 = client
        .step(step(2, vec![0.2, 0.1, 0.0, 0.0]))
        .await
        .expect("step 2");
    let b2 = client
        .step(pb::StepRequest {
            session_id: sid2.clone(),
            sequence: 1,
            y_measured: vec![0.2, 0.1, 0.0, 0.0],
            reference: vec![0.1, 0.2],
            solver: 0,
            applied_input: Vec::new(),
            bounds: None,
        })
        .await
        .expect("resumed step");
    assert_eq!(a2.u, b2.u);
    assert_eq!(a2.state_estimate, b2.state_estimate);
    let e = client
        .open_session(
            &resp.controller_id,
            pb::Solver::UnconstrainedLs,
            vec![1.0; 3],
            vec![],
        )
        .await;
    assert_eq!(
        code(e.expect_err("bad initial_state")),
        Code::InvalidArgument
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_is_required_on_every_rpc_but_health() {
    let srv = TestServer::start(ServerConfig {
        data_dir: temp_dir("auth"),
        token: Some("s3cret".into()),
        ..ServerConfig::default()
    })
    .await;
    let mut anon = Client::connect(&srv.url(), None).await.expect("connect");
    let e = anon
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await;
    assert_eq!(code(e.expect_err("no token")), Code::Unauthenticated);
    let mut wrong = Client::connect(&srv.url(), Some("guess"))
        .await
        .expect("connect");
    let e = wrong.get_controller("x").await;
    assert_eq!(code(e.expect_err("wrong token")), Code::Unauthenticated);
    let mut ok = Client::connect(&srv.url(), Some("s3cret"))
        .await
        .expect("connect");
    ok.tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("right token");
    // health answers without a token
    let channel = tonic::transport::Endpoint::from_shared(srv.url())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    health
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .expect("health without token");
    srv.stop().await;
}

/// The constrained QP through the service: with a large reference step the ±1 bounds bind and every
/// Clarabel input respects them, and a DAQP session fed the same measurements answers the same
/// inputs; with a small one Clarabel and the unconstrained law agree.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clarabel_and_daqp_sessions_respect_the_bounds_and_match_the_law_when_inactive() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let resp = tuned(&mut client, pb::WeightPreset::InputDisturbance).await;
    let c = resp.controller.as_ref().expect("controller");
    let (a, b, cm) = (mat_of(&c.a_nk), mat_of(&c.b_nk), mat_of(&c.c_meas));
    for (reference, expect_active) in [([4.0, 4.0], true), ([0.01, -0.01], false)] {
        let qp = client
            .open_session(&resp.controller_id, pb::Solver::ClarabelQp, vec![], vec![])
            .await
            .expect("open clarabel");
        let dq = client
            .open_session(&resp.controller_id, pb::Solver::DaqpQp, vec![], vec![])
            .await
            .expect("open daqp");
        let ls = client
            .open_session(
                &resp.controller_id,
                pb::Solver::UnconstrainedLs,
                vec![],
                vec![],
            )
            .await
            .expect("open ls");
        let mut x = nalgebra::DVector::<f64>::zeros(6);
        let mut any_active = false;
        let (mut worst_gap, mut worst_daqp) = (0.0_f64, 0.0_f64);
        for k in 1..=150u64 {
            let y: Vec<f64> = (&cm * &x).iter().copied().collect();
            let req = |sid: &str| pb::StepRequest {
                session_id: sid.to_string(),
                sequence: k,
                y_measured: y.clone(),
                reference: reference.to_vec(),
                solver: 0,
                applied_input: Vec::new(),
                bounds: None,
            };
            let rq = client.step(req(&qp)).await.expect("qp step");
            let rl = client.step(req(&ls)).await.expect("ls step");
            let rd = client.step(req(&dq)).await.expect("daqp step");
            let di = rd.info.as_ref().expect("info");
            assert_eq!(di.status, pb::SolveStatus::Optimal as i32, "step {k}");
            let d =
                rq.u.iter()
                    .zip(&rd.u)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
            assert!(d <= 1e-8, "step {k}: DAQP and Clarabel differ by {d:e}");
            worst_daqp = worst_daqp.max(d);
            let info = rq.info.as_ref().expect("info");
            assert_ne!(info.status, pb::SolveStatus::Fallback as i32, "step {k}");
            for &u in &rq.u {
                assert!((-1.0 - 1e-9..=1.0 + 1e-9).contains(&u), "step {k}: u = {u}");
            }
            any_active |= info.active_bounds > 0;
            let gap =
                rq.u.iter()
                    .zip(&rl.u)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
            worst_gap = worst_gap.max(gap);
            let u = nalgebra::DVector::from_vec(rq.u.clone());
            x = &a * &x + &b * u;
        }
        println!(
            "reference {reference:?}: bounds active {any_active}, worst |u_qp − u_ls| \
             {worst_gap:.2e}, |u_clarabel − u_daqp| {worst_daqp:.2e}"
        );
        assert_eq!(any_active, expect_active);
        if !expect_active {
            assert!(
                worst_gap <= 1e-6,
                "inactive bounds: QP and LS differ by {worst_gap}"
            );
        }
    }
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn closing_a_session_mid_stream_ends_its_stream_with_not_found() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let resp = tuned(&mut client, pb::WeightPreset::Inverse).await;
    let sid = client
        .open_session(
            &resp.controller_id,
            pb::Solver::UnconstrainedLs,
            vec![],
            vec![],
        )
        .await
        .expect("open");
    let (tx, mut rx) = client.control(4).await.expect("control stream");
    let req = |k: u64| pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.clone(),
        sequence: k,
        y_measured: vec![0.0; 4],
        reference: vec![0.5, -0.5],
        solver: 0,
    };
    for k in 1..=3u64 {
        tx.send(req(k)).await.expect("send");
        let msg = rx.message().await.expect("ok").expect("response");
        assert_eq!(msg.sequence, k);
    }
    // Another call closes the session while the stream still holds it.
    let mut other = Client::connect(&srv.url(), None).await.expect("connect");
    other.close_session(&sid).await.expect("close");
    tx.send(req(4)).await.expect("send");
    let err = rx.message().await.expect_err("the session is gone");
    assert_eq!(err.code(), Code::NotFound, "{err}");
    assert!(err.message().contains(&sid), "{err}");
    srv.stop().await;
}
