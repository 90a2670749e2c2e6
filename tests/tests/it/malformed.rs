//! Random and malformed requests: every one gets a status and the server stays up.

use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_tests::{quadrotor_request, TestServer};
use proptest::prelude::*;

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e-300),
        1 => Just(0.0),
    ]
}

fn matrix() -> impl Strategy<Value = Option<pb::Matrix>> {
    prop_oneof![
        1 => Just(None),
        6 => (0u32..8, 0u32..8, prop::collection::vec(value(), 0..70)).prop_map(|(r, c, data)| {
            Some(pb::Matrix { rows: r, cols: c, data })
        }),
        1 => (0u32..8, 0u32..8).prop_map(|(r, c)| {
            Some(pb::Matrix { rows: r, cols: c, data: vec![0.5; (r * c) as usize] })
        }),
        1 => Just(Some(pb::Matrix { rows: u32::MAX, cols: u32::MAX, data: vec![] })),
    ]
}

fn request() -> impl Strategy<Value = pb::TuneRequest> {
    (
        matrix(),
        matrix(),
        matrix(),
        matrix(),
        value(),
        0u32..80,
        value(),
        value(),
        -1i32..6,
        -1i32..4,
        any::<bool>(),
    )
        .prop_map(|(a, b, c, cm, ts, n, rho, bw, preset, disc, kalman)| {
            let design = if kalman {
                pb::observer_design::Design::Kalman(pb::Kalman {
                    process_noise: None,
                    measurement_noise: None,
                    disturbance: preset,
                })
            } else {
                pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                    bandwidth: bw,
                    preset,
                    integral_bandwidth: 0.0,
                    gamma_factor: 0.0,
                    w1: None,
                    input_weight: None,
                })
            };
            pb::TuneRequest {
                plant: Some(pb::Plant {
                    model: Some(pb::StateSpace { a, b, c, d: None }),
                    measured_output: cm,
                    controlled_output: None,
                    input_gain: vec![],
                    ..Default::default()
                }),
                spec: Some(pb::TuningSpec {
                    sample_time: ts,
                    horizon: n,
                    rho,
                    observer: Some(pb::ObserverDesign {
                        design: Some(design),
                    }),
                    discretization: disc,
                    formulation: 0,
                    estimate: 0,
                    bounds: None,
                    rate_bounds: None,
                    output_bounds: None,
                }),
            }
        })
}

fn step_request() -> impl Strategy<Value = (u64, Vec<f64>, Vec<f64>, i32)> {
    (
        0u64..5,
        prop::collection::vec(value(), 0..8),
        prop::collection::vec(value(), 0..120),
        -1i32..5,
    )
}

#[test]
fn random_and_malformed_requests_all_get_a_status() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let (url, id, srv) = rt.block_on(async {
        let srv = TestServer::start_default().await;
        let mut c = Client::connect(&srv.url(), None).await.expect("connect");
        let id = c
            .tune(quadrotor_request(pb::WeightPreset::Inverse))
            .await
            .expect("tune")
            .controller_id;
        (srv.url(), id, srv)
    });
    let client = rt.block_on(Client::connect(&url, None)).expect("connect");
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 300,
        ..ProptestConfig::default()
    });
    runner
        .run(
            &(request(), step_request()),
            |(req, (seq, y, r, solver))| {
                let mut c = client.clone();
                let id = id.clone();
                rt.block_on(async move {
                    // Any answer is fine as long as it is an answer (Ok or a status), not a transport error.
                    match c.tune(req).await {
                        Ok(_) | Err(ltrmpc_client::ClientError::Status(_)) => {}
                        Err(e) => panic!("tune: no status: {e}"),
                    }
                    let sid = c
                        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
                        .await
                        .expect("open still works");
                    let resp = c
                        .step(pb::StepRequest {
                            session_id: sid.clone(),
                            sequence: seq,
                            y_measured: y,
                            reference: r,
                            solver,
                            applied_input: Vec::new(),
                            bounds: None,
                        })
                        .await;
                    match resp {
                        Ok(_) | Err(ltrmpc_client::ClientError::Status(_)) => {}
                        Err(e) => panic!("step: no status: {e}"),
                    }
                    c.close_session(&sid).await.expect("close");
                });
                Ok(())
            },
        )
        .expect("every request answered");
    // still up
    rt.block_on(async {
        let mut c = Client::connect(&url, None).await.expect("connect");
        c.get_controller(&id).await.expect("server still serving");
        srv.stop().await;
    });
}
