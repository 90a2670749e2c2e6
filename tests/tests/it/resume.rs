//! Persisted sessions on one server (the embedded store): `--persist-sessions-every K` and
//! `OpenSessionRequest.resume_from`. A resumed session continues under its id from its last
//! persisted step, its answers bit-for-bit those of an uninterrupted session; the resume reports
//! where it continues (`next_sequence`) and the last persisted answer (`last_step`); bad resumes
//! are refused by field. (Across replicas and a SIGKILL: `cargo test -p ltrmpc-server --test
//! deploy`.)

use ltrmpc_client::{load, Client};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use ltrmpc_tests::{temp_dir, TestServer};
use tonic::Code;

const STEPS: u64 = 20;

async fn server(every: u64) -> (TestServer, Client, String) {
    let srv = TestServer::start(ServerConfig {
        data_dir: temp_dir("resume"),
        persist_sessions_every: Some(every),
        ..ServerConfig::default()
    })
    .await;
    let mut c = Client::connect(&srv.url(), None).await.expect("connect");
    let mut req = load::quadrotor_example().expect("the example parses");
    if let Some(s) = req.spec.as_mut() {
        s.formulation = pb::Formulation::Tracking as i32;
    }
    let id = c.tune(req).await.expect("tune").controller_id;
    (srv, c, id)
}

fn step(sid: &str, k: u64) -> pb::StepRequest {
    let t = k as f64 * 0.06;
    pb::StepRequest {
        session_id: sid.to_string(),
        sequence: k,
        y_measured: (0..4)
            .map(|i| 0.05 * (t * (0.7 + 0.1 * i as f64)).sin())
            .collect(),
        reference: vec![(0.3 * t).sin(), 0.5],
        ..Default::default()
    }
}

fn bits(r: &pb::StepResponse) -> (Vec<u64>, Vec<u64>) {
    (
        r.u.iter().map(|x| x.to_bits()).collect(),
        r.state_estimate.iter().map(|x| x.to_bits()).collect(),
    )
}

async fn open(c: &mut Client, id: &str) -> String {
    c.open_session(id, pb::Solver::UnconstrainedClipped, vec![], vec![])
        .await
        .expect("open")
}

async fn resume(c: &mut Client, sid: &str) -> Result<pb::OpenSessionResponse, tonic::Status> {
    c.raw()
        .open_session(pb::OpenSessionRequest {
            resume_from: sid.to_string(),
            ..Default::default()
        })
        .await
        .map(|r| r.into_inner())
}

/// The answers of an uninterrupted session.
async fn reference(c: &mut Client, id: &str) -> Vec<pb::StepResponse> {
    let sid = open(c, id).await;
    let mut out = Vec::new();
    for k in 1..=STEPS {
        out.push(c.step(step(&sid, k)).await.expect("step"));
    }
    out
}

#[tokio::test]
async fn a_session_whose_stream_ended_resumes_bit_for_bit_under_its_id() {
    let (_srv, mut c, id) = server(1).await;
    let want = reference(&mut c, &id).await;
    let sid = open(&mut c, &id).await;
    let (tx, mut rx) = c.control(4).await.expect("control");
    for k in 1..=8 {
        tx.send(step(&sid, k)).await.expect("send");
        let r = rx.message().await.expect("answer").expect("one");
        assert_eq!(bits(&r), bits(&want[k as usize - 1]), "step {k}");
    }
    // The client goes away: the stream ends and the session is closed (its state persisted).
    drop((tx, rx));
    let opened = resume(&mut c, &sid).await.expect("resume");
    assert_eq!(opened.session_id, sid, "the same id");
    assert_eq!(opened.next_sequence, 9);
    let last = opened.last_step.expect("the last persisted answer");
    assert_eq!(last.sequence, 8);
    assert_eq!(bits(&last), bits(&want[7]));
    for k in 9..=STEPS {
        let r = c.step(step(&sid, k)).await.expect("step after the resume");
        assert_eq!(
            bits(&r),
            bits(&want[k as usize - 1]),
            "step {k} after the resume"
        );
    }
    // Closed by CloseSession: stored before the close answers, resumable at once.
    c.close_session(&sid).await.expect("close");
    let again = resume(&mut c, &sid).await.expect("resume after close");
    assert_eq!(again.next_sequence, STEPS + 1);
}

#[tokio::test]
async fn every_k_steps_a_resume_continues_from_the_last_multiple_of_k_and_replays_the_rest() {
    let (_srv, mut c, id) = server(4).await;
    let want = reference(&mut c, &id).await;
    let sid = open(&mut c, &id).await;
    for k in 1..=6 {
        c.step(step(&sid, k)).await.expect("step");
    }
    // Resumed while still open (as after the loss of its replica): from step 4's state; the
    // copy still open is replaced.
    let opened = resume(&mut c, &sid).await.expect("resume");
    assert_eq!(opened.next_sequence, 5, "the last persisted step is 4");
    assert_eq!(bits(&opened.last_step.expect("step 4")), bits(&want[3]));
    for k in 5..=STEPS {
        let r = c.step(step(&sid, k)).await.expect("replayed and new steps");
        assert_eq!(bits(&r), bits(&want[k as usize - 1]), "step {k}");
    }
}

#[tokio::test]
async fn bad_resumes_are_refused_by_field() {
    let (_srv, mut c, id) = server(1).await;
    let e = resume(&mut c, "0123456789abcdef0123456789abcdef")
        .await
        .expect_err("unknown id");
    assert_eq!(e.code(), Code::NotFound, "{e}");
    assert!(e.message().contains("resume_from"), "{e}");
    let sid = open(&mut c, &id).await;
    let with_state = pb::OpenSessionRequest {
        resume_from: sid.clone(),
        initial_state: vec![0.0; 3],
        ..Default::default()
    };
    let e = c.raw().open_session(with_state).await.expect_err("state");
    assert_eq!(e.code(), Code::InvalidArgument, "{e}");
    assert!(e.message().contains("resume_from"), "{e}");
    let other = pb::OpenSessionRequest {
        resume_from: sid.clone(),
        controller_id: "f".repeat(32),
        ..Default::default()
    };
    let e = c.raw().open_session(other).await.expect_err("controller");
    assert_eq!(e.code(), Code::InvalidArgument, "{e}");
    assert!(e.message().contains("controller_id"), "{e}");
    let solver = pb::OpenSessionRequest {
        resume_from: sid.clone(),
        solver: pb::Solver::UnconstrainedLs as i32,
        ..Default::default()
    };
    let e = c.raw().open_session(solver).await.expect_err("solver");
    assert_eq!(e.code(), Code::InvalidArgument, "{e}");
    assert!(e.message().contains("solver"), "{e}");
}

#[tokio::test]
async fn without_persistence_nothing_is_resumable() {
    let srv = TestServer::start_default().await;
    let mut c = Client::connect(&srv.url(), None).await.expect("connect");
    let (_, sid) = ltrmpc_tests::open_quadrotor_session(&mut c).await;
    let e = resume(&mut c, &sid).await.expect_err("not persisted");
    assert_eq!(e.code(), Code::NotFound, "{e}");
}
