use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use tokio::sync::mpsc;
use tonic::Status;

use super::run::ProgressSink;
use super::summary::study_status;
use super::{study_request, Studies, StudyJob};
use crate::service::limits::Limits;
use ltrmpc::quadrotor;
use ltrmpc::reference::quadrotor_reference;
use ltrmpc::session::SolverKind;
use ltrmpc::sim::quadrotor_truth;
use ltrmpc::study::StudyError;
use ltrmpc::tuning::{self, ObserverSpec, TunedController, WeightPreset};

fn ctrl() -> Arc<TunedController> {
    Arc::new(
        tuning::tune_without_sweep(
            &quadrotor::plant(),
            &quadrotor::spec(WeightPreset::InputDisturbance),
        )
        .expect("quadrotor tunes"),
    )
}

fn tracking_req(t: pb::TrackingStudy) -> pb::StudyRequest {
    pb::StudyRequest {
        controller_id: "x".into(),
        kind: Some(pb::study_request::Kind::Tracking(t)),
    }
}

fn err(req: &pb::StudyRequest, c: &Arc<TunedController>) -> Status {
    study_request(req, c, &Limits::default()).expect_err("refused")
}

#[test]
fn defaults_are_the_quadrotor_truth_square_and_two_solvers() {
    let c = ctrl();
    let job = study_request(
        &tracking_req(pb::TrackingStudy::default()),
        &c,
        &Limits::default(),
    )
    .expect("valid");
    let StudyJob::Tracking { params, .. } = job else {
        panic!("tracking job")
    };
    assert_eq!(params.truth, quadrotor_truth());
    assert_eq!(params.reference, quadrotor_reference(false));
    assert_eq!(
        params.solvers,
        vec![SolverKind::UnconstrainedLs, SolverKind::ClarabelQp]
    );
    assert!(params.preview);
    assert_eq!(params.settling_band, 0.02);
    assert_eq!(params.duration, None);
}

#[test]
fn nominal_truth_is_the_controllers_plant() {
    let c = ctrl();
    let t = pb::TrackingStudy {
        truth: Some(pb::TruePlant {
            nominal: true,
            x0: vec![0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        }),
        ..Default::default()
    };
    let StudyJob::Tracking { params, .. } =
        study_request(&tracking_req(t), &c, &Limits::default()).expect("valid")
    else {
        panic!("tracking job")
    };
    let mut want = quadrotor_truth().ideal();
    want.seed = 0;
    want.x0 = vec![0.1, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(params.truth, want);
    // nominal with a matrix is refused, naming it
    let t = pb::TrackingStudy {
        truth: Some(pb::TruePlant {
            nominal: true,
            gain_factor: vec![1.0, 1.0],
            ..Default::default()
        }),
        ..Default::default()
    };
    let e = err(&tracking_req(t), &c);
    assert_eq!(e.code(), tonic::Code::InvalidArgument);
    assert!(
        e.message().starts_with("tracking.truth.gain_factor:"),
        "{}",
        e.message()
    );
}

#[test]
fn field_paths_of_bad_parameters() {
    let c = ctrl();
    let cases: Vec<(pb::TrackingStudy, &str)> = vec![
        (
            pb::TrackingStudy {
                duration: Some(f64::NAN),
                ..Default::default()
            },
            "tracking.duration:",
        ),
        (
            pb::TrackingStudy {
                solvers: vec![pb::Solver::UnconstrainedLs as i32, 99],
                ..Default::default()
            },
            "tracking.solvers[1]:",
        ),
        (
            pb::TrackingStudy {
                settling_band: Some(0.0),
                ..Default::default()
            },
            "tracking.settling_band:",
        ),
        (
            pb::TrackingStudy {
                reference: Some(pb::Reference {
                    kind: Some(pb::reference::Kind::Steps(pb::reference::Steps {
                        initial: vec![0.0, 0.0],
                        steps: vec![pb::reference::StepChange {
                            time: 1.0,
                            value: vec![1.0],
                        }],
                        duration: 5.0,
                    })),
                }),
                ..Default::default()
            },
            "tracking.reference.steps.steps[0].value:",
        ),
        (
            pb::TrackingStudy {
                reference: Some(pb::Reference {
                    kind: Some(pb::reference::Kind::Waypoints(pb::reference::Waypoints {
                        points: vec![
                            pb::Row {
                                values: vec![0.0, 0.0],
                            },
                            pb::Row {
                                values: vec![1.0, f64::INFINITY],
                            },
                        ],
                        limits: Some(pb::MotionLimits {
                            velocity: 1.0,
                            acceleration: 1.0,
                            jerk: 1.0,
                        }),
                        dwell: 0.0,
                    })),
                }),
                ..Default::default()
            },
            "tracking.reference.waypoints.points[1][1]:",
        ),
        (
            pb::TrackingStudy {
                truth: Some(pb::TruePlant {
                    a: Some(pb::Matrix {
                        rows: 1,
                        cols: 1,
                        data: vec![0.0],
                    }),
                    b: Some(pb::Matrix {
                        rows: 1,
                        cols: 1,
                        data: vec![1.0],
                    }),
                    c_meas: Some(pb::Matrix {
                        rows: 1,
                        cols: 1,
                        data: vec![1.0],
                    }),
                    ..Default::default()
                }),
                ..Default::default()
            },
            "tracking.truth.b:",
        ),
        (
            // 2e6 s at Ts = 0.06 s: over the sample limit
            pb::TrackingStudy {
                duration: Some(2e6),
                ..Default::default()
            },
            "tracking.duration:",
        ),
    ];
    for (t, prefix) in cases {
        let e = err(&tracking_req(t), &c);
        assert_eq!(e.code(), tonic::Code::InvalidArgument, "{}", e.message());
        assert!(
            e.message().starts_with(prefix),
            "{} vs {prefix}",
            e.message()
        );
    }
}

#[test]
fn report_estimate_refuses_huge_reports_before_running() {
    let c = ctrl();
    let limits = Limits {
        max_report_bytes: 1 << 20,
        ..Limits::default()
    };
    // the square lasts about 30 s = 500 samples; 8 runs of 3000 s do not fit in 1 MiB
    let t = pb::TrackingStudy {
        solvers: vec![pb::Solver::UnconstrainedLs as i32; 8],
        duration: Some(3000.0),
        ..Default::default()
    };
    let e = study_request(&tracking_req(t), &c, &limits).expect_err("too big");
    assert!(e.message().contains("report limit"), "{}", e.message());
}

#[test]
fn prediction_and_ltr_names() {
    let c = ctrl();
    let pred = |p: pb::PredictionStudy| pb::StudyRequest {
        controller_id: "x".into(),
        kind: Some(pb::study_request::Kind::Prediction(p)),
    };
    let e = err(
        &pred(pb::PredictionStudy {
            designs: vec!["inverse".into(), "custom".into()],
            ..Default::default()
        }),
        &c,
    );
    assert!(
        e.message().starts_with("prediction.designs[1]:"),
        "{}",
        e.message()
    );
    let e = err(
        &pred(pb::PredictionStudy {
            duration: Some(5.0),
            ..Default::default()
        }),
        &c,
    );
    assert!(
        e.message().starts_with("prediction.duration:"),
        "{}",
        e.message()
    );
    let ltr = |rho: Vec<f64>| pb::StudyRequest {
        controller_id: "x".into(),
        kind: Some(pb::study_request::Kind::Ltr(pb::LtrStudy {
            rho,
            formulation: 0,
        })),
    };
    assert!(err(&ltr(vec![]), &c).message().starts_with("ltr.rho:"));
    assert!(err(&ltr(vec![1e-3, -1.0]), &c)
        .message()
        .starts_with("ltr.rho[1]:"));
    // the domain's rhos[i] is renamed to the proto's rho[i]
    let s = study_status(
        "ltr",
        StudyError::Invalid(ltrmpc::error::FieldError::new("rhos[2]", "r")),
    );
    assert_eq!(s.message(), "ltr.rho[2]: r");
}

#[test]
fn prediction_on_a_kalman_controller_defaults_to_the_kalman_designs() {
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.observer = ObserverSpec::Kalman {
        process_noise: None,
        measurement_noise: None,
        disturbance: ltrmpc::tuning::DisturbanceModel::InputIntegrators,
    };
    let c = Arc::new(tuning::tune_without_sweep(&quadrotor::plant(), &spec).expect("tunes"));
    let pred = |designs: Vec<String>| pb::StudyRequest {
        controller_id: "x".into(),
        kind: Some(pb::study_request::Kind::Prediction(pb::PredictionStudy {
            designs,
            ..Default::default()
        })),
    };
    let StudyJob::Prediction { params, .. } =
        study_request(&pred(vec![]), &c, &Limits::default()).expect("valid")
    else {
        panic!("prediction job")
    };
    let names: Vec<&str> = params.designs.iter().map(|d| d.name()).collect();
    assert_eq!(
        names,
        [
            "kalman_nominal",
            "kalman_output_integrators",
            "kalman_input_integrators"
        ]
    );
    assert_eq!(params.driver.name(), "kalman_input_integrators");
    let e = err(&pred(vec!["kalman_nominal".into(), "static".into()]), &c);
    assert_eq!(e.code(), tonic::Code::FailedPrecondition);
    assert!(
        e.message().starts_with("prediction.designs[1]:"),
        "{}",
        e.message()
    );
}

#[test]
fn progress_sink_rate_limits_and_cancels() {
    let later = Instant::now() + Duration::from_secs(60);
    let (tx, mut rx) = mpsc::channel(256);
    let stop = AtomicBool::new(false);
    let sink = ProgressSink::new(&tx, &stop, later);
    // 1000 calls 0.1 % apart within far less than 100 ms: about one update per 1 %
    for i in 0..1000 {
        assert!(sink.update(i as f64 / 1000.0, "s"));
    }
    assert!(sink.update(1.0, "s"));
    let mut fractions = Vec::new();
    while let Ok(Ok(u)) = rx.try_recv() {
        match u.update {
            Some(pb::study_update::Update::Progress(p)) => fractions.push(p.fraction),
            other => panic!("{other:?}"),
        }
    }
    assert!((80..=110).contains(&fractions.len()), "{fractions:?}");
    assert!(fractions.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(fractions.last(), Some(&1.0));
    // a full buffer drops updates without blocking, and the study goes on
    let (tx2, mut rx2) = mpsc::channel(1);
    let sink2 = ProgressSink::new(&tx2, &stop, later);
    for i in 0..10 {
        assert!(sink2.update(i as f64 / 10.0, &format!("stage {i}")));
    }
    let mut n = 0;
    while rx2.try_recv().is_ok() {
        n += 1;
    }
    assert_eq!(n, 1);
    // the receiver gone: stop
    drop(rx);
    assert!(!sink.update(0.5, "s"));
    // the stop flag: stop
    let (tx3, _rx3) = mpsc::channel(4);
    let stopped = AtomicBool::new(true);
    assert!(!ProgressSink::new(&tx3, &stopped, later).update(0.0, "s"));
    // past the deadline: stop, and the flag is set
    let fresh = AtomicBool::new(false);
    assert!(!ProgressSink::new(&tx3, &fresh, Instant::now()).update(0.0, "s"));
    assert!(fresh.load(Ordering::Relaxed));
}

#[test]
fn studies_slots() {
    let s = Studies::new(1);
    let a = s.try_start().expect("first");
    assert_eq!(s.running(), 1);
    assert_eq!(
        s.try_start().expect_err("full").code(),
        tonic::Code::ResourceExhausted
    );
    drop(a);
    assert_eq!(s.running(), 0);
    assert!(s.try_start().is_ok());
}

fn limits_ctrl() -> Arc<TunedController> {
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.rate_bounds = Some(ltrmpc::mpc::RateBounds::symmetric(2, 0.15).expect("rate"));
    spec.output_bounds = Some(
        ltrmpc::mpc::OutputBounds::new(
            vec![-1.6, f64::NEG_INFINITY],
            vec![1.6, f64::INFINITY],
            vec![50.0, 0.0],
            0,
            0,
        )
        .expect("output"),
    );
    Arc::new(tuning::tune_without_sweep(&quadrotor::plant(), &spec).expect("quadrotor tunes"))
}

#[test]
fn the_report_estimate_counts_the_limit_traces() {
    // 60 s = 1001 samples, one run: 1001 × (1 + 2 + 7) numbers without limits, 1001 × 13 with
    // the slack and the two active counts; 300 000 bytes lies between the two estimates.
    let limits = Limits {
        max_report_bytes: 300_000,
        ..Limits::default()
    };
    let t = pb::TrackingStudy {
        solvers: vec![pb::Solver::UnconstrainedClipped as i32],
        duration: Some(60.0),
        ..Default::default()
    };
    assert!(study_request(&tracking_req(t.clone()), &ctrl(), &limits).is_ok());
    let e = study_request(&tracking_req(t), &limits_ctrl(), &limits).expect_err("too big");
    assert!(e.message().contains("report limit"), "{}", e.message());
}

#[test]
fn the_summary_carries_the_limit_figures_of_the_report() {
    let t = pb::TrackingStudy {
        solvers: vec![
            pb::Solver::UnconstrainedLs as i32,
            pb::Solver::ClarabelQp as i32,
        ],
        reference: Some(pb::Reference {
            kind: Some(pb::reference::Kind::Quadrotor(
                pb::reference::QuadrotorPreset { aggressive: true },
            )),
        }),
        duration: Some(6.0),
        ..Default::default()
    };
    let job =
        study_request(&tracking_req(t.clone()), &limits_ctrl(), &Limits::default()).expect("valid");
    let report = job.run(&|_, _| true, 48 << 20).expect("runs");
    let rep: ltrmpc::study::TrackingReport =
        serde_json::from_str(&report.report_json).expect("TrackingReport");
    // the JSON is within the size estimate of the request check (25 bytes per number)
    let steps = rep.time.len();
    assert!(report.report_json.len() <= steps * (1 + 2 + 2 * (2 + 4 + 1 + 3)) * 25);
    assert_eq!(report.tracking_runs.len(), 2);
    for (s, run) in report.tracking_runs.iter().zip(&rep.runs) {
        let l = run.limits.as_ref().expect("limit metrics");
        let out: Vec<f64> = l.outputs.iter().map(|o| o.max_violation).collect();
        let n: Vec<u64> = l.outputs.iter().map(|o| o.violating_samples).collect();
        let rc: Vec<f64> = l.rates.iter().map(|r| r.max_excess_commanded).collect();
        let ra: Vec<f64> = l.rates.iter().map(|r| r.max_excess_applied).collect();
        assert_eq!(s.output_violation_max, out);
        assert_eq!(s.output_violation_samples, n);
        assert_eq!(s.rate_excess_commanded_max, rc);
        assert_eq!(s.rate_excess_applied_max, ra);
        assert_eq!((s.slack_max, s.slack_mean), (l.largest_slack, l.mean_slack));
        assert_eq!(out.len(), 2);
        assert_eq!(rc.len(), 2);
    }
    // the naive law breaks the rate limits, the QP does not and softens the position limit
    let (naive, qp) = (&report.tracking_runs[0], &report.tracking_runs[1]);
    assert!(naive.rate_excess_commanded_max.iter().any(|&x| x > 1e-3));
    assert!(qp.rate_excess_commanded_max.iter().all(|&x| x <= 1e-12));
    assert!(qp.slack_max > 0.0 && naive.slack_max == 0.0);
    // without limits the figures are empty
    let job = study_request(&tracking_req(t), &ctrl(), &Limits::default()).expect("valid");
    let report = job.run(&|_, _| true, 48 << 20).expect("runs");
    for s in &report.tracking_runs {
        assert!(s.output_violation_max.is_empty() && s.rate_excess_commanded_max.is_empty());
        assert_eq!(s.slack_max, 0.0);
    }
}
