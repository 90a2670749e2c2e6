//! The `Study` RPC over loopback gRPC: progress then exactly one report per study kind (the report
//! JSON parses into the server library's report types), the field paths of bad parameters, the
//! concurrency limit, cancellation when the client drops the stream, the server's study timeout,
//! and the bearer token.

use std::time::{Duration, Instant};

use ltrmpc::study::{LtrReport, PredictionReport, TrackingReport};
use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use ltrmpc_tests::{quadrotor_request, temp_dir, TestServer};
use tonic::Code;

use pb::study_request::Kind;
use pb::study_update::Update;

async fn server(tag: &str, edit: impl FnOnce(&mut ServerConfig)) -> TestServer {
    let mut cfg = ServerConfig {
        data_dir: temp_dir(tag),
        ..ServerConfig::default()
    };
    edit(&mut cfg);
    TestServer::start(cfg).await
}

async fn tuned(client: &mut Client) -> String {
    client
        .tune(quadrotor_request(pb::WeightPreset::InputDisturbance))
        .await
        .expect("quadrotor tunes")
        .controller_id
}

fn request(id: &str, kind: Kind) -> pb::StudyRequest {
    pb::StudyRequest {
        controller_id: id.to_string(),
        kind: Some(kind),
    }
}

fn tracking(id: &str, t: pb::TrackingStudy) -> pb::StudyRequest {
    request(id, Kind::Tracking(t))
}

fn ltr(id: &str, rho: Vec<f64>) -> pb::StudyRequest {
    request(
        id,
        Kind::Ltr(pb::LtrStudy {
            rho,
            formulation: pb::Formulation::Unspecified as i32,
        }),
    )
}

/// A tracking study that runs for minutes unless stopped: 5000 s of the square with Clarabel.
fn long_tracking(id: &str) -> pb::StudyRequest {
    tracking(
        id,
        pb::TrackingStudy {
            solvers: vec![pb::Solver::ClarabelQp as i32],
            duration: Some(5000.0),
            ..Default::default()
        },
    )
}

fn status(e: ClientError) -> tonic::Status {
    match e {
        ClientError::Status(s) => s,
        other => panic!("expected a status, got {other}"),
    }
}

/// Every progress fraction, and the one report (asserting it is the last message).
async fn collect(
    client: &mut Client,
    req: pb::StudyRequest,
) -> (Vec<pb::StudyProgress>, pb::StudyReport) {
    let mut stream = client.study(req).await.expect("study accepted");
    let mut progress = Vec::new();
    let mut report = None;
    while let Some(u) = stream.message().await.expect("stream ok") {
        match u.update.expect("an update") {
            Update::Progress(p) => {
                assert!(report.is_none(), "progress after the report");
                progress.push(p);
            }
            Update::Report(r) => {
                assert!(report.is_none(), "a second report");
                report = Some(r);
            }
        }
    }
    let report = report.expect("one report");
    for w in progress.windows(2) {
        assert!(
            w[0].fraction <= w[1].fraction,
            "{} then {}",
            w[0].fraction,
            w[1].fraction
        );
    }
    assert!(progress.iter().all(|p| (0.0..=1.0).contains(&p.fraction)));
    (progress, report)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tracking_study_streams_progress_then_one_report() {
    let srv = server("study-tracking", |_| {}).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = tuned(&mut client).await;
    let req = tracking(
        &id,
        pb::TrackingStudy {
            solvers: vec![
                pb::Solver::UnconstrainedLs as i32,
                pb::Solver::ClarabelQp as i32,
            ],
            duration: Some(6.0),
            ..Default::default()
        },
    );
    let (progress, report) = collect(&mut client, req).await;
    assert!(progress.len() >= 3, "{} progress updates", progress.len());
    assert!(progress.iter().any(|p| p.stage.contains("clarabel_qp")));
    assert_eq!(report.kind, "tracking");
    assert!(report.elapsed_seconds > 0.0);
    let rep: TrackingReport = serde_json::from_str(&report.report_json).expect("TrackingReport");
    // 6 s at Ts = 0.06 s: floor(6 / 0.06) + 1 samples
    assert_eq!(rep.time.len(), 101);
    assert_eq!(rep.reference.len(), 2);
    assert_eq!(rep.runs.len(), 2);
    assert_eq!(rep.runs[0].solver, "unconstrained_ls");
    assert_eq!(rep.runs[1].solver, "clarabel_qp");
    for run in &rep.runs {
        assert_eq!(run.z.len(), 2);
        assert!(run.z.iter().all(|z| z.len() == 101));
        assert_eq!(run.u_commanded[0].len(), 101);
        assert_eq!(run.solve_time_us.len(), 101);
        assert_eq!(
            run.status.optimal + run.status.max_iterations + run.status.fallback,
            101
        );
    }
    // the headline numbers are those of the JSON
    assert_eq!(report.tracking_runs.len(), 2);
    assert_eq!(
        report.tracking_runs[1].solver,
        pb::Solver::ClarabelQp as i32
    );
    for (s, run) in report.tracking_runs.iter().zip(&rep.runs) {
        let rmse: Vec<f64> = run.outputs.iter().map(|o| o.rmse).collect();
        assert_eq!(s.rmse, rmse);
        assert!(rmse.iter().all(|v| v.is_finite()));
    }
    // the normal square stays inside the ±1 bounds here: Clarabel takes the unconstrained optimum,
    // so both runs follow the same trajectory (same plant, same noise)
    let inside = rep.runs[0]
        .u_commanded
        .iter()
        .flatten()
        .all(|u| u.abs() <= 1.0);
    assert!(inside, "the normal square saturated");
    let gap = rep.runs[0]
        .z
        .iter()
        .flatten()
        .zip(rep.runs[1].z.iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(gap <= 1e-6, "unconstrained and clarabel differ by {gap}");
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn prediction_and_ltr_studies_report() {
    let srv = server("study-pred", |_| {}).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = tuned(&mut client).await;
    let req = request(
        &id,
        Kind::Prediction(pb::PredictionStudy {
            designs: vec!["input_disturbance".into(), "kalman_nominal".into()],
            horizons: vec![0.6],
            duration: Some(12.0),
            warmup: Some(5.0),
            traces: Some(1),
            ..Default::default()
        }),
    );
    let (_, report) = collect(&mut client, req).await;
    assert_eq!(report.kind, "prediction");
    let rep: PredictionReport =
        serde_json::from_str(&report.report_json).expect("PredictionReport");
    assert_eq!(rep.horizon_steps, vec![10]);
    // 201 samples, scored from ceil(5 / 0.06) = 84 to 201 - 10
    assert_eq!(rep.instants, 201 - 10 - 84);
    assert_eq!(rep.designs.len(), 2);
    assert_eq!(report.prediction_designs.len(), 2);
    for (d, s) in rep.designs.iter().zip(&report.prediction_designs) {
        assert_eq!(d.design, s.design);
        assert!(d.skipped.is_none(), "{:?}", d.skipped);
        assert_eq!(d.position_rmse, s.position_rmse);
        assert!(d.position_rmse[0].is_finite() && d.position_rmse[0] > 0.0);
        assert_eq!(d.traces.len(), 1);
    }

    let (_, report) = collect(&mut client, ltr(&id, vec![1e-2, 1e-4])).await;
    assert_eq!(report.kind, "ltr");
    let rep: LtrReport = serde_json::from_str(&report.report_json).expect("LtrReport");
    assert_eq!(rep.points.len(), 2);
    assert_eq!(report.ltr_points.len(), 2);
    for (p, s) in rep.points.iter().zip(&report.ltr_points) {
        assert_eq!((p.rho, p.ltr_error), (s.rho, s.ltr_error));
        assert!(p.ltr_error.is_finite() && p.loop_error.is_finite());
        assert_eq!(p.sweep.omega.len(), p.sweep.sigma_t_afl.len());
        // the recovery figures of the 4×2 quadrotor arrive in the summary as in the report
        let r = p.recovery.as_ref().expect("recovery metrics in the report");
        let bound = r.structural_bound.expect("non-square: a bound");
        let block = r
            .controlled_block_error
            .expect("positions among the measured");
        assert_eq!(s.structural_bound, bound.value);
        assert_eq!(s.structural_bound_omega, bound.omega);
        assert!(s.structural_bound > 0.3 && s.structural_bound <= s.ltr_error);
        assert_eq!(s.controlled_block_error, block.value);
        assert!(s.controlled_block_error > 0.0 && s.controlled_block_error < s.ltr_error);
        assert_eq!(s.input_sensitivity_peak, r.input_sensitivity_peak.value);
        assert!(s.input_sensitivity_peak >= 1.0);
        assert_eq!(s.input_disk_gain_margin, r.input_disk_margin.gain_margin);
        assert!(s.input_disk_gain_margin > 1.0);
        assert_eq!(
            s.input_disk_phase_margin_deg,
            r.input_disk_margin.phase_margin_deg
        );
        assert!(s.input_disk_phase_margin_deg > 0.0 && s.input_disk_phase_margin_deg < 90.0);
        assert_eq!(s.input_disk_margin_omega, r.input_disk_margin_omega);
    }
    // smaller ρ: the position block recovers further
    assert!(
        report.ltr_points[1].controlled_block_error < report.ltr_points[0].controlled_block_error
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_parameters_name_the_field() {
    let srv = server("study-bad", |_| {}).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = tuned(&mut client).await;
    let square = |bad: f64| pb::Reference {
        kind: Some(pb::reference::Kind::Waypoints(pb::reference::Waypoints {
            points: [[0.0, 0.0], [1.0, 0.0], [bad, 1.0]]
                .iter()
                .map(|p| pb::Row { values: p.to_vec() })
                .collect(),
            limits: Some(pb::MotionLimits {
                velocity: 0.5,
                acceleration: 0.5,
                jerk: 1.0,
            }),
            dwell: 1.0,
        })),
    };
    let cases: Vec<(pb::StudyRequest, Code, &str)> = vec![
        (
            tracking(
                &id,
                pb::TrackingStudy {
                    duration: Some(-1.0),
                    ..Default::default()
                },
            ),
            Code::InvalidArgument,
            "tracking.duration: must be finite and > 0",
        ),
        (
            tracking(
                &id,
                pb::TrackingStudy {
                    solvers: vec![pb::Solver::UnconstrainedLs as i32, 42],
                    ..Default::default()
                },
            ),
            Code::InvalidArgument,
            "tracking.solvers[1]: unknown solver 42",
        ),
        (
            tracking(
                &id,
                pb::TrackingStudy {
                    reference: Some(square(f64::NAN)),
                    ..Default::default()
                },
            ),
            Code::InvalidArgument,
            "tracking.reference.waypoints.points[2][0]: must be finite",
        ),
        (ltr(&id, vec![]), Code::InvalidArgument, "ltr.rho: required"),
        (
            ltr(&id, vec![1e-3, -1e-3]),
            Code::InvalidArgument,
            "ltr.rho[1]: ρ must be finite and >= 0",
        ),
        (
            request(
                &id,
                Kind::Prediction(pb::PredictionStudy {
                    designs: vec!["kalman".into()],
                    ..Default::default()
                }),
            ),
            Code::InvalidArgument,
            "prediction.designs[0]: unknown observer design \"kalman\"",
        ),
        (
            pb::StudyRequest {
                controller_id: id.clone(),
                kind: None,
            },
            Code::InvalidArgument,
            "kind: required",
        ),
        (
            tracking(
                "0123456789abcdef0123456789abcdef",
                pb::TrackingStudy::default(),
            ),
            Code::NotFound,
            "controller_id 0123456789abcdef0123456789abcdef",
        ),
    ];
    for (req, code, prefix) in cases {
        let e = status(client.study(req).await.expect_err("refused"));
        assert_eq!(e.code(), code, "{}", e.message());
        assert!(
            e.message().starts_with(prefix),
            "{:?} does not start with {prefix:?}",
            e.message()
        );
    }
    // a regulator controller cannot serve the tracking study
    let mut reg = quadrotor_request(pb::WeightPreset::InputDisturbance);
    if let Some(spec) = reg.spec.as_mut() {
        spec.formulation = pb::Formulation::Regulator as i32;
        spec.horizon = 10;
    }
    let reg_id = client
        .tune(reg)
        .await
        .expect("regulator tunes")
        .controller_id;
    let e = status(
        client
            .study(tracking(&reg_id, pb::TrackingStudy::default()))
            .await
            .expect_err("refused"),
    );
    assert_eq!(e.code(), Code::FailedPrecondition, "{}", e.message());
    assert!(e.message().starts_with("controller_id:"), "{}", e.message());
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropping_the_stream_stops_the_study_and_frees_its_slot() {
    let srv = server("study-cancel", |c| c.max_studies = 1).await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = tuned(&mut client).await;
    let started = Instant::now();
    let mut stream = client.study(long_tracking(&id)).await.expect("accepted");
    // wait for 1 % of the work to estimate how long the whole study would take
    let (fraction, at) = loop {
        let u = stream
            .message()
            .await
            .expect("stream ok")
            .expect("progress before the end");
        if let Some(Update::Progress(p)) = u.update {
            if p.fraction >= 0.01 {
                break (p.fraction, started.elapsed());
            }
        }
    };
    let whole = at.as_secs_f64() / fraction;
    // the one slot is taken
    let e = status(
        client
            .study(ltr(&id, vec![1e-2]))
            .await
            .expect_err("the limit is one study"),
    );
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    drop(stream);
    let dropped = Instant::now();
    // the study stops at its next progress point and its thread frees the slot
    let second = loop {
        match client.study(ltr(&id, vec![1e-2])).await {
            Ok(s) => break s,
            Err(e) => {
                let e = status(e);
                assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
                assert!(
                    dropped.elapsed() < Duration::from_secs(10),
                    "the slot was not freed within 10 s"
                );
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    };
    let freed = dropped.elapsed().as_secs_f64();
    println!(
        "long study: {fraction:.3} done after {:.2} s (whole ≈ {whole:.1} s); slot freed {freed:.3} s \
         after the drop",
        at.as_secs_f64()
    );
    // the loop checks for cancellation at least every 10 samples
    assert!(
        freed < 1.0,
        "the slot was freed {freed:.3} s after the drop"
    );
    assert!(
        whole > 10.0 * (at.as_secs_f64() + freed),
        "the study would have ended by itself (≈ {whole:.1} s)"
    );
    // the freed slot serves the next study to its report
    let mut second = second;
    let mut got_report = false;
    while let Some(u) = second.message().await.expect("stream ok") {
        if let Some(Update::Report(r)) = u.update {
            assert_eq!(r.kind, "ltr");
            got_report = true;
        }
    }
    assert!(got_report);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_past_the_server_timeout_is_deadline_exceeded() {
    let srv = server("study-timeout", |c| {
        c.study_timeout = Duration::from_millis(700);
        c.max_studies = 1;
    })
    .await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = tuned(&mut client).await;
    let started = Instant::now();
    let mut stream = client.study(long_tracking(&id)).await.expect("accepted");
    let mut progress = 0;
    let end = loop {
        match stream.message().await {
            Ok(Some(u)) => match u.update {
                Some(Update::Progress(_)) => progress += 1,
                other => panic!("expected progress, got {other:?}"),
            },
            Ok(None) => panic!("the stream ended without a status"),
            Err(s) => break s,
        }
    };
    let took = started.elapsed();
    assert_eq!(end.code(), Code::DeadlineExceeded, "{}", end.message());
    assert!(end.message().contains("timeout"), "{}", end.message());
    assert!(progress >= 1);
    assert!(
        took >= Duration::from_millis(700) && took < Duration::from_secs(5),
        "{took:?}"
    );
    // and the slot is free again
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match client.study(ltr(&id, vec![1e-2])).await {
            Ok(_) => break,
            Err(e) => {
                assert_eq!(status(e).code(), Code::ResourceExhausted);
                assert!(Instant::now() < deadline, "the slot was not freed");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    }
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn study_needs_the_token() {
    let srv = server("study-auth", |c| c.token = Some("s3cret".into())).await;
    let req = ltr("0123456789abcdef0123456789abcdef", vec![1e-2]);
    let mut anon = Client::connect(&srv.url(), None).await.expect("connect");
    let e = status(anon.study(req.clone()).await.expect_err("no token"));
    assert_eq!(e.code(), Code::Unauthenticated);
    let mut wrong = Client::connect(&srv.url(), Some("nope"))
        .await
        .expect("connect");
    let e = status(wrong.study(req.clone()).await.expect_err("wrong token"));
    assert_eq!(e.code(), Code::Unauthenticated);
    // with the token the same request reaches the handler
    let mut ok = Client::connect(&srv.url(), Some("s3cret"))
        .await
        .expect("connect");
    let e = status(ok.study(req).await.expect_err("unknown controller"));
    assert_eq!(e.code(), Code::NotFound);
    srv.stop().await;
}
