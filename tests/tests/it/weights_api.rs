//! A custom plant-side weight over gRPC (`LoopShaping.input_weight`, the fidelity issue, item 3):
//! W = 2(s+2)/s on G = 1/((s+1)(s+0.1)) arrives and tunes to the library's γ_min, and bad weights
//! are INVALID_ARGUMENT naming the field.

use ltrmpc::lti::Mat;
use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_tests::{pm, TestServer};
use tonic::Code;

fn m(r: usize, c: usize, v: &[f64]) -> Option<pb::Matrix> {
    Some(pm(&Mat::from_row_slice(r, c, v)))
}

/// `k (s + z)/(s − p)` = `k + k (z + p)/(s − p)`.
fn weight(k: f64, z: f64, p: f64) -> pb::StateSpace {
    pb::StateSpace {
        a: m(1, 1, &[p]),
        b: m(1, 1, &[k * (z + p)]),
        c: m(1, 1, &[1.0]),
        d: m(1, 1, &[k]),
    }
}

/// `(b1 s + b0)/(s² + a1 s + a0)` with the custom preset and the given weights.
fn request(
    (a1, a0, b1, b0): (f64, f64, f64, f64),
    w1: Option<pb::StateSpace>,
    input_weight: Option<pb::StateSpace>,
) -> pb::TuneRequest {
    pb::TuneRequest {
        plant: Some(pb::Plant {
            model: Some(pb::StateSpace {
                a: m(2, 2, &[-a1, -a0, 1.0, 0.0]),
                b: m(2, 1, &[1.0, 0.0]),
                c: m(1, 2, &[b1, b0]),
                d: None,
            }),
            ..Default::default()
        }),
        spec: Some(pb::TuningSpec {
            sample_time: 0.05,
            horizon: 30,
            rho: 1e-2,
            observer: Some(pb::ObserverDesign {
                design: Some(pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                    bandwidth: 1.0,
                    preset: pb::WeightPreset::Custom as i32,
                    w1,
                    input_weight,
                    ..Default::default()
                })),
            }),
            ..Default::default()
        }),
    }
}

fn invalid(e: ClientError) -> String {
    match e {
        ClientError::Status(s) if s.code() == Code::InvalidArgument => s.message().to_string(),
        other => panic!("expected INVALID_ARGUMENT, got {other}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_input_weight_arrives_and_tunes_and_a_bad_one_names_its_field() {
    let srv = TestServer::start_default().await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let lag = (1.1, 0.1, 0.0, 1.0);
    let resp = client
        .tune(request(lag, None, Some(weight(2.0, 2.0, 0.0))))
        .await
        .expect("the integrator weight tunes");
    let g = resp.diagnostics.as_ref().expect("diagnostics").gamma_min;
    // the library's design of the same weight (checked against scipy in core/tests/it/weights.rs)
    let plant = ltrmpc::tuning::Plant {
        a: Mat::from_row_slice(2, 2, &[-1.1, -0.1, 1.0, 0.0]),
        b: Mat::from_row_slice(2, 1, &[1.0, 0.0]),
        c_meas: Mat::from_row_slice(1, 2, &[0.0, 1.0]),
        c_control: Mat::from_row_slice(1, 2, &[0.0, 1.0]),
        input_gain: Vec::new(),
    };
    let w = ltrmpc::lti::StateSpace::ss(
        Mat::zeros(1, 1),
        Mat::from_element(1, 1, 4.0),
        Mat::from_element(1, 1, 1.0),
        Mat::from_element(1, 1, 2.0),
    )
    .expect("W");
    let w1 = ltrmpc::tuning::observer::design_j(
        &plant,
        &ltrmpc::tuning::observer::LoopShapingParams {
            bandwidth: 1.0,
            preset: ltrmpc::tuning::WeightPreset::Custom,
            integral_bandwidth: 0.5,
            gamma_factor: 1.1,
            w1: None,
            input_weight: Some(&w),
            w2: None,
        },
    )
    .expect("library design");
    println!("γ_min over gRPC {g}, library {}", w1.synthesis.gamma_min);
    assert!((g - w1.synthesis.gamma_min).abs() <= 1e-12 * g);

    let field = "spec.observer.loop_shaping.input_weight";
    let mut nan = weight(2.0, 2.0, 0.0);
    if let Some(a) = nan.a.as_mut() {
        a.data[0] = f64::NAN;
    }
    let msg = invalid(
        client
            .tune(request(lag, None, Some(nan)))
            .await
            .expect_err("NaN"),
    );
    assert!(msg.contains(&format!("{field}.a")), "{msg}");
    let msg = invalid(
        client
            .tune(request(lag, None, Some(weight(1.0, 2.0, 1.0))))
            .await
            .expect_err("RHP pole"),
    );
    assert!(
        msg.contains(field) && msg.contains("open right half-plane"),
        "{msg}"
    );
    // s/(s+1)²: the plant zero at 0 cancels the integrator
    let msg = invalid(
        client
            .tune(request(
                (2.0, 1.0, 1.0, 0.0),
                None,
                Some(weight(1.0, 2.0, 0.0)),
            ))
            .await
            .expect_err("integrator against a zero at 0"),
    );
    assert!(msg.contains(field) && msg.contains("plant zero"), "{msg}");
    let injected = pb::StateSpace {
        a: m(1, 1, &[0.0]),
        b: m(1, 1, &[4.0]),
        c: m(2, 1, &[1.0, 0.0]),
        d: m(2, 1, &[2.0, 0.0]),
    };
    let msg = invalid(
        client
            .tune(request(lag, Some(injected), Some(weight(2.0, 2.0, 0.0))))
            .await
            .expect_err("both"),
    );
    assert!(msg.contains(field) && msg.contains("exactly one"), "{msg}");
    srv.stop().await;
}
