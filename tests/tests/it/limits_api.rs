//! Rate and output limits over the service (the constraints issue): `TuningSpec.rate_bounds` /
//! `output_bounds` tuned, stored and used, malformed ones refused by field path, the per-step
//! `StepRequest.bounds` override, and `SOLVER_UNCONSTRAINED_CLIPPED`. The tests marked
//! `#[ignore]` need the QP rows of the limits (issue 14) and pass once the QP enforces them.

use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{LtrMpcService, ServerConfig};
use ltrmpc_tests::{quadrotor_request, temp_dir, TestServer};
use tonic::{Code, Request, Status};

const INF: f64 = f64::INFINITY;

fn rate(lower: Vec<f64>, upper: Vec<f64>) -> pb::InputRateBounds {
    pb::InputRateBounds { lower, upper }
}

/// The quadrotor request with the given rate and output limits.
fn request(rate: Option<pb::InputRateBounds>, output: Option<pb::OutputBounds>) -> pb::TuneRequest {
    let mut req = quadrotor_request(pb::WeightPreset::InputDisturbance);
    let spec = req.spec.as_mut().expect("the quadrotor request has a spec");
    spec.rate_bounds = rate;
    spec.output_bounds = output;
    req
}

fn service(tag: &str) -> LtrMpcService {
    LtrMpcService::new(ServerConfig {
        data_dir: temp_dir(tag),
        ..ServerConfig::default()
    })
    .expect("service")
}

async fn tune(svc: &LtrMpcService, req: pb::TuneRequest) -> Result<String, Status> {
    Ok(svc
        .tune(Request::new(req))
        .await?
        .into_inner()
        .controller_id)
}

async fn open(svc: &LtrMpcService, id: &str, solver: pb::Solver) -> String {
    svc.open_session(Request::new(pb::OpenSessionRequest {
        controller_id: id.to_string(),
        solver: solver as i32,
        ..Default::default()
    }))
    .await
    .expect("opens")
    .into_inner()
    .session_id
}

/// Step `k` of a loop asked to move far (4 m, −4 m), so the ±1 box and any rate limit bind.
fn step_req(sid: &str, k: u64, bounds: Option<pb::StepBounds>) -> pb::StepRequest {
    let t = k as f64 * 0.06;
    pb::StepRequest {
        session_id: sid.to_string(),
        sequence: k,
        y_measured: vec![0.1 * t.sin(), 0.05 * t.cos(), -0.02 * t, 0.0],
        reference: vec![4.0, -4.0],
        solver: 0,
        applied_input: Vec::new(),
        bounds,
    }
}

async fn step(
    svc: &LtrMpcService,
    sid: &str,
    k: u64,
    bounds: Option<pb::StepBounds>,
) -> Result<pb::StepResponse, Status> {
    Ok(svc
        .step(Request::new(step_req(sid, k, bounds)))
        .await?
        .into_inner())
}

fn info(r: &pb::StepResponse) -> &pb::SolveInfo {
    r.info.as_ref().expect("a step answers its info")
}

/// `|u| ≤ 1` and `lower_i ≤ u_i − u_prev_i ≤ upper_i` (to rounding), for every input.
fn within(u: &[f64], u_prev: &[f64], lower: &[f64], upper: &[f64]) -> bool {
    u.iter().zip(u_prev).enumerate().all(|(i, (v, p))| {
        let d = v - p;
        v.abs() <= 1.0 && d >= lower[i] - 1e-12 && d <= upper[i] + 1e-12
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tuned_limits_are_stored_across_a_restart_and_used_by_the_clipped_solver() {
    let dir = temp_dir("limits-restart");
    let cfg = ServerConfig {
        data_dir: dir.clone(),
        ..ServerConfig::default()
    };
    let limited = request(
        Some(rate(vec![-0.05, -INF], vec![0.05, INF])),
        Some(pb::OutputBounds {
            lower: vec![-INF, -INF],
            upper: vec![4.5, INF],
            soft_weight: vec![100.0, 0.0],
            first_step: 2,
            last_step: 0,
        }),
    );
    let srv = TestServer::start(cfg.clone()).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let plain_id = client
        .tune(request(None, None))
        .await
        .expect("tunes")
        .controller_id;
    let id = client
        .tune(limited.clone())
        .await
        .expect("rate and output limits with ±inf entries are accepted")
        .controller_id;
    assert_ne!(id, plain_id, "the limits are part of the controller");
    let again = client.tune(limited).await.expect("tunes").controller_id;
    assert_eq!(again, id, "the same limits give the same id");
    srv.stop().await;

    // a restart reads the controller back from the store, its infinite sides included
    let srv = TestServer::start(cfg).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    client
        .get_controller(&id)
        .await
        .expect("the limited controller is still there");
    let sid = client
        .open_session(&id, pb::Solver::UnconstrainedClipped, vec![], vec![])
        .await
        .expect("opens");
    let mut u_prev = vec![0.0; 2];
    let mut at_rate = 0;
    for k in 1..=40 {
        let r = client.step(step_req(&sid, k, None)).await.expect("steps");
        assert!(
            within(&r.u, &u_prev, &[-0.05, -INF], &[0.05, INF]),
            "step {k}: u {:?} after {u_prev:?} leaves the tuned limits",
            r.u
        );
        at_rate += info(&r).active_rate_bounds;
        u_prev = r.u;
    }
    assert!(
        at_rate > 0,
        "the tuned rate limit never bound: nothing was tested"
    );
    // the override of the tuned output limits is accepted (the controller has them)
    let output = pb::OutputBounds {
        upper: vec![5.0, INF],
        lower: vec![-INF, -INF],
        soft_weight: vec![50.0, 0.0],
        ..Default::default()
    };
    let bounds = pb::StepBounds {
        output: Some(output),
        ..Default::default()
    };
    client
        .step(step_req(&sid, 41, Some(bounds)))
        .await
        .expect("an output override of the tuned soft limit");
    srv.stop().await;
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_limits_are_refused_with_the_field_path() {
    let svc = service("limits-malformed");
    let n = ltrmpc::quadrotor::HORIZON as u32;
    let out = |lower: Vec<f64>, upper: Vec<f64>, w: Vec<f64>, first: u32, last: u32| {
        Some(pb::OutputBounds {
            lower,
            upper,
            soft_weight: w,
            first_step: first,
            last_step: last,
        })
    };
    let cases = [
        (
            request(Some(rate(vec![-0.1], vec![0.1, 0.1])), None),
            "spec.rate_bounds: ",
        ),
        (
            request(Some(rate(vec![-0.1, f64::NAN], vec![0.1, 0.1])), None),
            "spec.rate_bounds[1]: ",
        ),
        (
            request(Some(rate(vec![0.1, -0.1], vec![0.2, 0.1])), None),
            "spec.rate_bounds[0]: ",
        ),
        (
            request(Some(rate(vec![-1e151, -0.1], vec![0.1, 0.1])), None),
            "spec.rate_bounds[0]: ",
        ),
        (
            request(None, out(vec![0.0; 3], vec![1.0; 3], vec![], 0, 0)),
            "spec.output_bounds: ",
        ),
        (
            request(None, out(vec![f64::NAN, 0.0], vec![1.0; 2], vec![], 0, 0)),
            "spec.output_bounds[0]: ",
        ),
        (
            request(None, out(vec![0.0; 2], vec![1.0; 2], vec![-1.0, 0.0], 0, 0)),
            "spec.output_bounds.soft_weight[0]: ",
        ),
        (
            request(None, out(vec![0.0; 2], vec![1.0; 2], vec![], 1, n + 1)),
            "spec.output_bounds.last_step: ",
        ),
        (
            request(None, out(vec![0.0; 2], vec![1.0; 2], vec![], n + 1, 0)),
            "spec.output_bounds.first_step: ",
        ),
    ];
    for (req, prefix) in cases {
        let e = tune(&svc, req).await.expect_err("malformed limits");
        assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
        assert!(
            e.message().starts_with(prefix),
            "expected {prefix:?}, got {:?}",
            e.message()
        );
    }
    // rate limits given as empty lists are "all unbounded", not an error
    tune(&svc, request(Some(rate(vec![], vec![])), None))
        .await
        .expect("empty rate lists = unbounded");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_step_override_holds_for_its_step_and_a_refused_one_changes_nothing() {
    let svc = service("limits-override");
    let id = tune(&svc, request(Some(rate(vec![-0.5; 2], vec![0.5; 2])), None))
        .await
        .expect("tunes");
    let sid = open(&svc, &id, pb::Solver::UnconstrainedClipped).await;
    let narrow = pb::StepBounds {
        input: Some(pb::InputBounds {
            lower: vec![-0.3; 2],
            upper: vec![0.3; 2],
        }),
        rate: Some(rate(vec![-0.1; 2], vec![0.1; 2])),
        output: None,
    };
    let first = step(&svc, &sid, 1, Some(narrow))
        .await
        .expect("override accepted");
    assert!(
        within(&first.u, &[0.0; 2], &[-0.1; 2], &[0.1; 2]),
        "{:?}",
        first.u
    );
    assert_eq!(info(&first).active_rate_bounds, 2, "both inputs at ±0.1");
    let second = step(&svc, &sid, 2, None).await.expect("steps");
    assert!(
        within(&second.u, &first.u, &[-0.5; 2], &[0.5; 2]),
        "{:?}",
        second.u
    );
    assert!(
        second
            .u
            .iter()
            .zip(&first.u)
            .any(|(a, b)| (a - b).abs() > 0.1 + 1e-9),
        "the tuned rate limits are back: {:?} after {:?}",
        second.u,
        first.u
    );

    // a controller tuned without rate or output limits: refused overrides change nothing
    let plain = tune(&svc, request(None, None)).await.expect("tunes");
    let (sid, twin) = (
        open(&svc, &plain, pb::Solver::UnconstrainedClipped).await,
        open(&svc, &plain, pb::Solver::UnconstrainedClipped).await,
    );
    let refused = [
        (
            pb::StepBounds {
                rate: Some(rate(vec![-0.1; 2], vec![0.1; 2])),
                ..Default::default()
            },
            "bounds.rate: ",
        ),
        (
            pb::StepBounds {
                output: Some(pb::OutputBounds::default()),
                ..Default::default()
            },
            "bounds.output: ",
        ),
        (
            pb::StepBounds {
                input: Some(pb::InputBounds {
                    lower: vec![0.5, -1.0],
                    upper: vec![0.2, 1.0],
                }),
                ..Default::default()
            },
            "bounds.input[0]: ",
        ),
        (
            pb::StepBounds {
                rate: Some(rate(vec![-0.1], vec![0.1])),
                ..Default::default()
            },
            "bounds.rate: ",
        ),
    ];
    for k in 1..=3u64 {
        for (b, prefix) in &refused {
            let e = step(&svc, &sid, k, Some(b.clone()))
                .await
                .expect_err("refused override");
            assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
            assert!(
                e.message().starts_with(prefix),
                "expected {prefix:?}, got {:?}",
                e.message()
            );
        }
        // the same sequence is still the next one, and the session is where its twin is
        let a = step(&svc, &sid, k, None).await.expect("continues");
        let b = step(&svc, &twin, k, None).await.expect("twin steps");
        assert_eq!(a.u, b.u, "step {k}");
        assert_eq!(a.state_estimate, b.state_estimate, "step {k}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_clipped_solver_answers_inputs_within_the_limits_over_grpc() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = client
        .tune(request(Some(rate(vec![-0.05; 2], vec![0.08; 2])), None))
        .await
        .expect("tunes")
        .controller_id;
    let clipped = client
        .open_session(&id, pb::Solver::UnconstrainedClipped, vec![], vec![])
        .await
        .expect("opens");
    let naive = client
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("opens");
    let (mut u_prev, mut naive_outside, mut box_active, mut rate_active) = (vec![0.0; 2], 0, 0, 0);
    for k in 1..=60 {
        let r = client
            .step(step_req(&clipped, k, None))
            .await
            .expect("steps");
        assert!(
            within(&r.u, &u_prev, &[-0.05; 2], &[0.08; 2]),
            "step {k}: {:?} after {u_prev:?}",
            r.u
        );
        let i = info(&r);
        assert_eq!(i.status, pb::SolveStatus::Optimal as i32);
        assert_eq!(i.iterations, 0, "no QP solver");
        box_active += i.active_bounds;
        rate_active += i.active_rate_bounds;
        u_prev = r.u;
        let n = client.step(step_req(&naive, k, None)).await.expect("steps");
        naive_outside += usize::from(n.u.iter().any(|v| v.abs() > 1.0));
    }
    assert!(
        naive_outside > 0,
        "the naive law never left the box: nothing was clipped"
    );
    assert!(
        box_active > 0 && rate_active > 0,
        "box {box_active}, rate {rate_active}"
    );
    // the Control stream answers the same solver with the same limits
    let (tx, mut rx) = client.control(4).await.expect("control stream");
    tx.send(step_req(&clipped, 61, None)).await.expect("sends");
    let r = rx.message().await.expect("answer").expect("a response");
    assert!(within(&r.u, &u_prev, &[-0.05; 2], &[0.08; 2]), "{:?}", r.u);
    drop(tx);
    srv.stop().await;
}

/// A Clarabel session of the limited controller: `steps` answers of the far move, with the
/// given override on every step.
async fn qp_run(
    svc: &LtrMpcService,
    req: pb::TuneRequest,
    steps: u64,
    bounds: Option<pb::StepBounds>,
) -> Vec<pb::StepResponse> {
    let id = tune(svc, req).await.expect("tunes");
    let sid = open(svc, &id, pb::Solver::ClarabelQp).await;
    let mut out = Vec::new();
    for k in 1..=steps {
        out.push(step(svc, &sid, k, bounds.clone()).await.expect("steps"));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_qp_holds_tuned_rate_limits_and_reports_them() {
    let svc = service("limits-qp-rate");
    let run = qp_run(
        &svc,
        request(Some(rate(vec![-0.05; 2], vec![0.05; 2])), None),
        40,
        None,
    )
    .await;
    let mut u_prev = vec![0.0; 2];
    let mut active = 0;
    for (k, r) in run.iter().enumerate() {
        assert!(
            r.u.iter()
                .zip(&u_prev)
                .all(|(v, p)| (v - p).abs() <= 0.05 + 1e-9),
            "step {k}: {:?} after {u_prev:?}",
            r.u
        );
        active += info(r).active_rate_bounds;
        u_prev.clone_from(&r.u);
    }
    assert!(
        active > 0,
        "the rate limits bind on the far move and are reported"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_qp_holds_a_per_step_rate_override() {
    let svc = service("limits-qp-override");
    let narrow = pb::StepBounds {
        rate: Some(rate(vec![-0.02; 2], vec![0.02; 2])),
        ..Default::default()
    };
    let run = qp_run(
        &svc,
        request(Some(rate(vec![-0.5; 2], vec![0.5; 2])), None),
        20,
        Some(narrow),
    )
    .await;
    let mut u_prev = vec![0.0; 2];
    for (k, r) in run.iter().enumerate() {
        assert!(
            r.u.iter()
                .zip(&u_prev)
                .all(|(v, p)| (v - p).abs() <= 0.02 + 1e-9),
            "step {k}: {:?} after {u_prev:?}",
            r.u
        );
        assert!(
            info(r).active_rate_bounds > 0,
            "step {k}: the override binds"
        );
        u_prev.clone_from(&r.u);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_soft_output_limit_that_cannot_be_met_reports_its_slack() {
    let svc = service("limits-qp-soft");
    // z0 ≤ −1 m from the start at 0 with the ±1 box: the first predicted positions cannot get
    // there, so the softened limit is violated (slack > 0) and the step still answers
    let output = pb::OutputBounds {
        lower: vec![-INF, -INF],
        upper: vec![-1.0, INF],
        soft_weight: vec![10.0, 0.0],
        first_step: 1,
        last_step: 5,
    };
    let run = qp_run(&svc, request(None, Some(output)), 5, None).await;
    for (k, r) in run.iter().enumerate() {
        let i = info(r);
        assert_ne!(i.status, pb::SolveStatus::Fallback as i32, "step {k}");
        assert!(i.slack_max > 0.0, "step {k}: slack {}", i.slack_max);
        assert!(i.active_output_bounds > 0, "step {k}");
        assert!(
            r.u.iter().all(|v| v.abs() <= 1.0 + 1e-9),
            "step {k}: {:?}",
            r.u
        );
    }
}
