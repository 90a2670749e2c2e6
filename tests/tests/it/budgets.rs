//! The time and memory budgets of `docs/operations.md`, in process through the real handlers: the
//! largest tuning the limits accept finishes within the tune deadline, one just over is refused at
//! once, QP solvers are refused on controllers over their size limit, open sessions are charged
//! against the session memory budget, and a tuning past its deadline answers DEADLINE_EXCEEDED.

use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{limits, Limits, LtrMpcService, ServerConfig};
use ltrmpc_tests::{kalman_request, quadrotor_request, temp_dir};
use tonic::{Code, Request};

fn service(config: ServerConfig) -> LtrMpcService {
    LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("budgets"),
        ..config
    })
    .expect("service")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_largest_accepted_tuning_finishes_within_the_deadline() {
    let config = ServerConfig::default();
    let limits = config.limits.clone();
    let deadline = config.tune_timeout;
    let svc = service(config);
    // Two corners: n, m, l at their limits with N·m at the decision-variable limit; and the longest
    // horizon with the most outputs (N·p largest).
    let (n, m, l) = (limits.max_states, limits.max_inputs, limits.max_outputs);
    let horizon = (limits.max_decision_variables / m) as u32;
    let long = limits.max_horizon.min(limits.max_decision_variables / 2) as u32;
    for (n, m, l, horizon) in [(n, m, l, horizon), (n, 2, l, long)] {
        let t = Instant::now();
        let r = svc
            .tune(Request::new(kalman_request(n, m, l, horizon)))
            .await
            .expect("the largest accepted tuning succeeds");
        let took = t.elapsed();
        println!("n = {n}, m = {m}, l = {l}, N = {horizon}: tuned in {took:?}");
        assert!(
            took < deadline,
            "{took:?} is over the tune deadline {deadline:?}"
        );
        assert_eq!(
            r.into_inner().controller.expect("controller").horizon,
            horizon
        );
    }
    // One more step of horizon: refused before any numerics.
    let t = Instant::now();
    let e = svc
        .tune(Request::new(kalman_request(n, m, l, horizon + 1)))
        .await
        .expect_err("over the limit");
    assert!(
        t.elapsed() < Duration::from_millis(500),
        "{:?}",
        t.elapsed()
    );
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("spec.horizon"), "{}", e.message());
    assert!(
        e.message().contains("decision variables"),
        "{}",
        e.message()
    );
}

fn open(controller_id: &str, solver: pb::Solver) -> Request<pb::OpenSessionRequest> {
    Request::new(pb::OpenSessionRequest {
        controller_id: controller_id.to_string(),
        solver: solver as i32,
        ..Default::default()
    })
}

fn step(sid: &str, sequence: u64, solver: pb::Solver) -> Request<pb::StepRequest> {
    Request::new(pb::StepRequest {
        session_id: sid.to_string(),
        sequence,
        y_measured: vec![0.1, 0.0, 0.0, 0.0],
        reference: vec![0.5, 0.5],
        solver: solver as i32,
        applied_input: Vec::new(),
        bounds: None,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn qp_solvers_are_refused_over_their_size_limit() {
    let svc = service(ServerConfig::default());
    let max_qp = Limits::default().max_qp_decision_variables;
    // the quadrotor (m = 2) with N·m just over the QP limit
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    let horizon = (max_qp / 2 + 1) as u32;
    if let Some(s) = req.spec.as_mut() {
        s.horizon = horizon;
    }
    let id = svc
        .tune(Request::new(req))
        .await
        .expect("tune")
        .into_inner()
        .controller_id;
    let e = svc
        .open_session(open(&id, pb::Solver::ClarabelQp))
        .await
        .expect_err("QP over the limit");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("solver"), "{}", e.message());
    let sid = svc
        .open_session(open(&id, pb::Solver::UnconstrainedLs))
        .await
        .expect("the unconstrained law is fine")
        .into_inner()
        .session_id;
    let e = svc
        .step(step(&sid, 1, pb::Solver::ClarabelQp))
        .await
        .expect_err("QP override over the limit");
    assert_eq!(e.code(), Code::InvalidArgument);
    // nothing changed: step 1 is still the next one
    let r = svc
        .step(step(&sid, 1, pb::Solver::Unspecified))
        .await
        .expect("LS step")
        .into_inner();
    assert_eq!(r.sequence, 1);
    // the clipped law solves no QP: not subject to the limit, as a session's solver or per step
    let clipped = svc
        .open_session(open(&id, pb::Solver::UnconstrainedClipped))
        .await
        .expect("the clipped law is fine")
        .into_inner()
        .session_id;
    svc.step(step(&clipped, 1, pb::Solver::Unspecified))
        .await
        .expect("clipped step");
    let r = svc
        .step(step(&sid, 2, pb::Solver::UnconstrainedClipped))
        .await
        .expect("clipped override")
        .into_inner();
    assert!(r.u.iter().all(|v| v.abs() <= 1.0), "{:?}", r.u);
    // at the limit (N·m = max_qp) the QP runs, and a step stays well within a sample
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = req.spec.as_mut() {
        s.horizon = (max_qp / 2) as u32;
    }
    let id = svc
        .tune(Request::new(req))
        .await
        .expect("tune")
        .into_inner()
        .controller_id;
    let sid = svc
        .open_session(open(&id, pb::Solver::ClarabelQp))
        .await
        .expect("QP at the limit")
        .into_inner()
        .session_id;
    let mut worst = Duration::ZERO;
    for k in 1..=20 {
        let t = Instant::now();
        svc.step(step(&sid, k, pb::Solver::Unspecified))
            .await
            .expect("QP step");
        worst = worst.max(t.elapsed());
    }
    println!("Clarabel at N·m = {max_qp}: slowest of 20 steps {worst:?}");
    assert!(worst < Duration::from_secs(2), "{worst:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn open_sessions_are_charged_against_the_memory_budget() {
    // The quadrotor's unconstrained session: augmented states from the tuned controller.
    let probe = service(ServerConfig::default());
    let resp = probe
        .tune(Request::new(quadrotor_request(pb::WeightPreset::Inverse)))
        .await
        .expect("tune")
        .into_inner();
    let c = resp.controller.as_ref().expect("controller");
    let rows = |m: &Option<pb::Matrix>| m.as_ref().map_or(0, |m| m.rows as usize);
    let nx = rows(&c.a_nk) + rows(&c.a_dk);
    let outputs = rows(&c.c_control).max(rows(&c.c_meas));
    let ls = limits::session_bytes(nx, 2, outputs, c.horizon as usize, false);
    let qp = limits::session_bytes(nx, 2, outputs, c.horizon as usize, true);
    assert!(ls > 0 && qp == 3 * ls);
    // A budget of three and a half unconstrained sessions.
    let svc = service(ServerConfig {
        limits: Limits {
            max_session_bytes: 3 * ls + ls / 2,
            ..Limits::default()
        },
        ..ServerConfig::default()
    });
    let id = svc
        .tune(Request::new(quadrotor_request(pb::WeightPreset::Inverse)))
        .await
        .expect("tune")
        .into_inner()
        .controller_id;
    let mut sids = Vec::new();
    for _ in 0..3 {
        let sid = svc
            .open_session(open(&id, pb::Solver::UnconstrainedLs))
            .await
            .expect("within the budget")
            .into_inner()
            .session_id;
        sids.push(sid);
    }
    assert_eq!(svc.sessions().bytes(), 3 * ls);
    let e = svc
        .open_session(open(&id, pb::Solver::UnconstrainedLs))
        .await
        .expect_err("over the budget");
    assert_eq!(e.code(), Code::ResourceExhausted);
    assert!(e.message().contains("memory budget"), "{}", e.message());
    // A QP step on an open session needs its solver's memory too: refused, nothing changes.
    let e = svc
        .step(step(&sids[0], 1, pb::Solver::ClarabelQp))
        .await
        .expect_err("QP solver over the budget");
    assert_eq!(e.code(), Code::ResourceExhausted);
    svc.step(step(&sids[0], 1, pb::Solver::Unspecified))
        .await
        .expect("the session still runs its law");
    // Closing frees the charge: a session opens again.
    svc.close_session(Request::new(pb::CloseSessionRequest {
        session_id: sids.pop().expect("one"),
    }))
    .await
    .expect("close");
    assert_eq!(svc.sessions().bytes(), 2 * ls);
    svc.open_session(open(&id, pb::Solver::UnconstrainedLs))
        .await
        .expect("room again");
    assert_eq!(svc.sessions().len(), 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tuning_past_its_deadline_answers_deadline_exceeded() {
    let svc = service(ServerConfig {
        tune_timeout: Duration::from_millis(1),
        tune_concurrency: 1,
        ..ServerConfig::default()
    });
    let t = Instant::now();
    let e = svc
        .tune(Request::new(quadrotor_request(pb::WeightPreset::Inverse)))
        .await
        .expect_err("a 1 ms deadline");
    assert_eq!(e.code(), Code::DeadlineExceeded);
    assert!(e.message().contains("tune timeout"), "{}", e.message());
    assert!(
        t.elapsed() < Duration::from_millis(500),
        "{:?}",
        t.elapsed()
    );
    // With one permit, concurrent tunings queue and all finish.
    let svc = std::sync::Arc::new(service(ServerConfig {
        tune_concurrency: 1,
        ..ServerConfig::default()
    }));
    let mut tasks = Vec::new();
    for preset in [
        pb::WeightPreset::Inverse,
        pb::WeightPreset::InputDisturbance,
        pb::WeightPreset::Static,
    ] {
        let svc = std::sync::Arc::clone(&svc);
        tasks.push(tokio::spawn(async move {
            svc.tune(Request::new(quadrotor_request(preset))).await
        }));
    }
    for t in tasks {
        t.await.expect("task").expect("queued tuning finishes");
    }
}
