//! Plant forms over loopback gRPC: a transfer matrix and its state-space realisation, a
//! discrete-time model and the continuous plant it samples, drive the same closed loops through
//! sessions; every refusal names its field (`fixtures/plant_forms.json`,
//! scripts/fixtures/gen_plant_forms.py).

use ltrmpc::lti::{c2d, C2dMethod, Domain, Mat, StateSpace, TransferMatrix};
use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{convert::tune_request, Limits};
use ltrmpc_tests::{pm, TestServer};
use serde_json::Value;
use tonic::Code;

fn fixture() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/plant_forms.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("fixture")).expect("json")
}

fn fmat(v: &Value) -> Mat {
    let (r, c) = (
        v["rows"].as_u64().unwrap() as usize,
        v["cols"].as_u64().unwrap() as usize,
    );
    let data: Vec<f64> = v["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Mat::from_row_slice(r, c, &data)
}

fn polys(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            p.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn transfer_pb(t: &Value) -> pb::TransferMatrix {
    let wrap = |l: Vec<Vec<f64>>| {
        l.into_iter()
            .map(|coefficients| pb::Polynomial { coefficients })
            .collect()
    };
    pb::TransferMatrix {
        rows: t["rows"].as_u64().unwrap() as u32,
        cols: t["cols"].as_u64().unwrap() as u32,
        numerators: wrap(polys(&t["numerators"])),
        denominators: wrap(polys(&t["denominators"])),
    }
}

fn model(a: &Mat, b: &Mat, c: &Mat) -> pb::StateSpace {
    pb::StateSpace {
        a: Some(pm(a)),
        b: Some(pm(b)),
        c: Some(pm(c)),
        d: None,
    }
}

fn spec(ts: f64) -> pb::TuningSpec {
    pb::TuningSpec {
        sample_time: ts,
        horizon: 20,
        rho: 0.1,
        observer: Some(pb::ObserverDesign {
            design: Some(pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                bandwidth: 2.0,
                preset: pb::WeightPreset::InputDisturbance as i32,
                integral_bandwidth: 1.0,
                gamma_factor: 1.1,
                w1: None,
                input_weight: None,
            })),
        }),
        ..Default::default()
    }
}

fn request(plant: pb::Plant, ts: f64) -> pb::TuneRequest {
    pb::TuneRequest {
        plant: Some(plant),
        spec: Some(spec(ts)),
    }
}

/// Outputs and inputs of 300 steps through a session of controller `id` in closed loop with the
/// discrete plant `true_plant` (at the controller's Ts), a unit step reference on every output.
async fn closed_loop(client: &mut Client, id: &str, true_plant: &StateSpace) -> Vec<f64> {
    let sid = client
        .open_session(id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open");
    let p = true_plant.noutputs();
    let mut x = nalgebra::DVector::<f64>::zeros(true_plant.nstates());
    let mut out = Vec::new();
    for k in 1..=300u64 {
        let y = &true_plant.c * &x;
        let u = client
            .step(pb::StepRequest {
                session_id: sid.clone(),
                sequence: k,
                y_measured: y.iter().copied().collect(),
                reference: vec![1.0; p],
                ..Default::default()
            })
            .await
            .expect("step")
            .u;
        x = &true_plant.a * &x + &true_plant.b * nalgebra::DVector::from_column_slice(&u);
        out.extend(y.iter().chain(&u));
    }
    client.close_session(&sid).await.expect("close");
    out
}

fn trace_difference(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len());
    let big = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    x.iter()
        .zip(y)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
        / big
}

fn zoh(a: &Mat, b: &Mat, c: &Mat, ts: f64) -> StateSpace {
    let d = Mat::zeros(c.nrows(), b.ncols());
    c2d(
        &StateSpace::ss(a.clone(), b.clone(), c.clone(), d).expect("plant"),
        ts,
        C2dMethod::Zoh,
    )
    .expect("c2d")
}

const TS: f64 = 0.05;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_transfer_matrix_and_its_realisation_run_the_same_closed_loop() {
    let server = TestServer::start_default().await;
    let mut client = Client::connect(&server.url(), None).await.expect("connect");
    let fx = fixture();
    // the square plants (the tracking form needs no more outputs than inputs)
    for t in fx["transfer"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["rows"] == t["cols"])
    {
        let name = t["name"].as_str().unwrap();
        let tf = pb::Plant {
            transfer_matrix: Some(transfer_pb(t)),
            ..Default::default()
        };
        let from_tf = client
            .tune(request(tf, TS))
            .await
            .expect("tunes the transfer matrix");
        let id_tf = from_tf.controller_id.clone();
        // the realisation the service made, as the core makes it, sent as a state-space plant
        let (rows, cols) = (
            t["rows"].as_u64().unwrap() as usize,
            t["cols"].as_u64().unwrap() as usize,
        );
        let nest = |l: Vec<Vec<f64>>| -> Vec<Vec<Vec<f64>>> {
            (0..rows)
                .map(|i| l[i * cols..(i + 1) * cols].to_vec())
                .collect()
        };
        let g = TransferMatrix::from_coeffs(
            &nest(polys(&t["numerators"])),
            &nest(polys(&t["denominators"])),
            Domain::Continuous,
        )
        .expect("tf");
        let real = g.realize().expect("realises");
        assert_eq!(
            real.nstates(),
            t["order"].as_u64().unwrap() as usize,
            "{name}"
        );
        let ss = pb::Plant {
            model: Some(model(&real.a, &real.b, &real.c)),
            ..Default::default()
        };
        let id_ss = client
            .tune(request(ss, TS))
            .await
            .expect("tunes")
            .controller_id;
        // the true plant: python-control's minimal realisation (another state basis), sampled
        let pc = zoh(&fmat(&t["a"]), &fmat(&t["b"]), &fmat(&t["c"]), TS);
        let run_tf = closed_loop(&mut client, &id_tf, &pc).await;
        let run_ss = closed_loop(&mut client, &id_ss, &pc).await;
        let same_controller = trace_difference(&run_tf, &run_ss);
        // and the controller against its own nominal model (the service's realisation, sampled)
        let c = from_tf.controller.as_ref().expect("controller");
        let own = StateSpace::dss(
            ltrmpc_tests::mat_of(&c.a_nk),
            ltrmpc_tests::mat_of(&c.b_nk),
            ltrmpc_tests::mat_of(&c.c_meas),
            Mat::zeros(rows, cols),
            TS,
        )
        .expect("nominal");
        let run_own = closed_loop(&mut client, &id_tf, &own).await;
        let same_plant = trace_difference(&run_own, &run_tf);
        eprintln!(
            "{name}: tf vs ss controller {same_controller:.2e}, realisations {same_plant:.2e}"
        );
        assert!(same_controller < 1e-9, "{name}: {same_controller:e}");
        assert!(same_plant < 1e-9, "{name}: {same_plant:e}");
        // the loop does something: the output reaches the reference
        let last_y = run_tf[run_tf.len() - rows - cols];
        assert!((last_y - 1.0).abs() < 1e-3, "{name}: y = {last_y}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_zoh_model_runs_the_closed_loop_of_its_continuous_plant() {
    let server = TestServer::start_default().await;
    let mut client = Client::connect(&server.url(), None).await.expect("connect");
    for d in fixture()["discrete"].as_array().unwrap() {
        let name = d["name"].as_str().unwrap();
        let (a, b, c) = (fmat(&d["a"]), fmat(&d["b"]), fmat(&d["c"]));
        let cont = pb::Plant {
            model: Some(model(&a, &b, &c)),
            ..Default::default()
        };
        let disc = pb::Plant {
            discrete: Some(pb::DiscreteStateSpace {
                model: Some(model(&fmat(&d["ad"]), &fmat(&d["bd"]), &c)),
                sample_time: d["sample_time"].as_f64().unwrap(),
            }),
            ..Default::default()
        };
        let ts = d["spec_sample_time"].as_f64().unwrap();
        let id_c = client
            .tune(request(cont, ts))
            .await
            .expect("tunes")
            .controller_id;
        let r_d = client
            .tune(request(disc, ts))
            .await
            .expect("tunes the discrete model");
        let truth = zoh(&a, &b, &c, ts);
        let run_c = closed_loop(&mut client, &id_c, &truth).await;
        let run_d = closed_loop(&mut client, &r_d.controller_id, &truth).await;
        let diff = trace_difference(&run_d, &run_c);
        eprintln!("{name}: closed loops differ by {diff:.2e}");
        assert!(diff < 1e-8, "{name}: {diff:e}");
        // the controller's nominal model is the true plant at the spec's Ts
        let a_nk = ltrmpc_tests::mat_of(&r_d.controller.as_ref().expect("controller").a_nk);
        assert!((&a_nk - &truth.a).amax() < 1e-10, "{name}: A_nk");
    }
    server.stop().await;
}

fn refused(req: &pb::TuneRequest) -> String {
    match tune_request(req, &Limits::default()) {
        Ok(_) => panic!("accepted"),
        Err(s) => {
            assert_eq!(s.code(), Code::InvalidArgument, "{s:?}");
            s.message().to_string()
        }
    }
}

fn siso_tf(num: Vec<f64>, den: Vec<f64>) -> pb::TransferMatrix {
    pb::TransferMatrix {
        rows: 1,
        cols: 1,
        numerators: vec![pb::Polynomial { coefficients: num }],
        denominators: vec![pb::Polynomial { coefficients: den }],
    }
}

fn tf_plant(tm: pb::TransferMatrix) -> pb::TuneRequest {
    request(
        pb::Plant {
            transfer_matrix: Some(tm),
            ..Default::default()
        },
        TS,
    )
}

fn discrete_plant(a: &[f64], d: Option<f64>, ts: f64) -> pb::TuneRequest {
    let mut m = model(
        &Mat::from_row_slice(2, 2, a),
        &Mat::from_row_slice(2, 1, &[0.0, 0.1]),
        &Mat::from_row_slice(1, 2, &[1.0, 0.0]),
    );
    m.d = d.map(|v| pm(&Mat::from_element(1, 1, v)));
    request(
        pb::Plant {
            discrete: Some(pb::DiscreteStateSpace {
                model: Some(m),
                sample_time: ts,
            }),
            ..Default::default()
        },
        TS,
    )
}

fn expect_field(msg: &str, field: &str, reason: &str) {
    assert!(
        msg.starts_with(&format!("{field}: ")),
        "{msg} (want {field})"
    );
    assert!(msg.contains(reason), "{msg} (want {reason:?})");
}

#[test]
fn each_refusal_names_its_field() {
    let fx = fixture();
    let t = &fx["transfer"][2]; // 2x2
    let mut tm = transfer_pb(t);
    tm.denominators[3].coefficients.insert(0, 0.0);
    expect_field(
        &refused(&tf_plant(tm)),
        "plant.transfer_matrix.denominators[3]",
        "leading coefficient is zero",
    );
    let mut tm = transfer_pb(t);
    tm.denominators[1].coefficients = vec![0.0, 0.0];
    expect_field(
        &refused(&tf_plant(tm)),
        "plant.transfer_matrix.denominators[1]",
        "zero polynomial",
    );
    let mut tm = transfer_pb(t);
    tm.numerators.pop();
    expect_field(
        &refused(&tf_plant(tm)),
        "plant.transfer_matrix.numerators",
        "needs 4 polynomials",
    );
    let mut tm = transfer_pb(t);
    tm.numerators[2].coefficients = vec![];
    expect_field(
        &refused(&tf_plant(tm)),
        "plant.transfer_matrix.numerators[2]",
        "required",
    );
    let mut tm = transfer_pb(t);
    tm.numerators[0].coefficients = vec![1.0, f64::NAN];
    expect_field(
        &refused(&tf_plant(tm)),
        "plant.transfer_matrix.numerators[0]",
        "coefficient 1 is NaN",
    );
    expect_field(
        &refused(&tf_plant(siso_tf(vec![1.0, 0.0, 0.0], vec![1.0, 1.0]))),
        "plant.transfer_matrix.numerators[0]",
        "improper",
    );
    // biproper: D = G(∞) ≠ 0, refused with the reason
    let msg = refused(&tf_plant(siso_tf(vec![2.0, 1.0], vec![1.0, 3.0])));
    expect_field(&msg, "plant.transfer_matrix.numerators[0]", "biproper");
    assert!(msg.contains("algebraic loop"), "{msg}");
    // padded numerators are fine: [0, 0, 1]/(s² + s + 1) is strictly proper
    assert!(tune_request(
        &tf_plant(siso_tf(vec![0.0, 0.0, 1.0], vec![1.0, 1.0, 1.0])),
        &Limits::default()
    )
    .is_ok());
    let mut big = siso_tf(vec![1.0], vec![1.0, 1.0]);
    big.rows = 40;
    expect_field(
        &refused(&tf_plant(big)),
        "plant.transfer_matrix.rows",
        "exceed the limit of 32",
    );
    let mut deg = siso_tf(vec![1.0], vec![1.0; 70]);
    deg.rows = 1;
    expect_field(
        &refused(&tf_plant(deg)),
        "plant.transfer_matrix.denominators[0]",
        "degree 69 exceeds",
    );
    let mut with_c = tf_plant(transfer_pb(t));
    with_c.plant.as_mut().unwrap().measured_output = Some(pm(&Mat::identity(2, 3)));
    expect_field(
        &refused(&with_c),
        "plant.measured_output",
        "not allowed with plant.transfer_matrix",
    );

    // discrete models
    let ok = [0.9, 0.1, 0.0, 0.8];
    assert!(tune_request(&discrete_plant(&ok, None, 0.02), &Limits::default()).is_ok());
    expect_field(
        &refused(&discrete_plant(&ok, None, 0.0)),
        "plant.discrete.sample_time",
        "> 0",
    );
    let msg = refused(&discrete_plant(&[-0.5, 0.1, 0.0, 0.8], None, TS));
    expect_field(&msg, "plant.discrete.model.a", "z = -0.5");
    assert!(msg.contains("negative real axis"), "{msg}");
    let msg = refused(&discrete_plant(&[0.0, 1.0, 0.0, 0.8], None, TS));
    expect_field(&msg, "plant.discrete.model.a", "z = 0 ");
    expect_field(
        &refused(&discrete_plant(&ok, Some(0.3), TS)),
        "plant.discrete.model.d",
        "strictly proper",
    );

    // exactly one form
    let mut none = tf_plant(transfer_pb(t));
    none.plant.as_mut().unwrap().transfer_matrix = None;
    expect_field(&refused(&none), "plant", "none given");
    let mut two = discrete_plant(&ok, None, TS);
    two.plant.as_mut().unwrap().transfer_matrix = Some(transfer_pb(t));
    expect_field(
        &refused(&two),
        "plant",
        "plant.transfer_matrix and plant.discrete given",
    );

    // D ≠ 0 on a continuous model: refused where C is used, accepted where both output matrices
    // replace it
    let (a, b, c) = (
        fmat(&fx["discrete"][0]["a"]),
        fmat(&fx["discrete"][0]["b"]),
        fmat(&fx["discrete"][0]["c"]),
    );
    let mut m = model(&a, &b, &c);
    m.d = Some(pm(&Mat::from_element(1, 1, 0.5)));
    let mut req = request(
        pb::Plant {
            model: Some(m),
            ..Default::default()
        },
        TS,
    );
    expect_field(&refused(&req), "plant.model.d", "strictly proper");
    let p = req.plant.as_mut().unwrap();
    p.measured_output = Some(pm(&c));
    p.controlled_output = Some(pm(&c));
    assert!(tune_request(&req, &Limits::default()).is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_refuses_a_bad_plant_form_by_field() {
    let server = TestServer::start_default().await;
    let mut client = Client::connect(&server.url(), None).await.expect("connect");
    let bad = tf_plant(siso_tf(vec![1.0], vec![0.0, 1.0, 1.0]));
    match client.tune(bad).await {
        Err(ClientError::Status(s)) => {
            assert_eq!(s.code(), Code::InvalidArgument);
            expect_field(
                s.message(),
                "plant.transfer_matrix.denominators[0]",
                "leading coefficient is zero",
            );
        }
        other => panic!("{other:?}"),
    }
    // and the server still tunes
    let ok = tf_plant(siso_tf(vec![0.5, 2.0], vec![1.0, 0.6, 4.0]));
    client.tune(ok).await.expect("tunes");
    server.stop().await;
}

#[test]
fn tune_files_give_the_two_new_forms() {
    use ltrmpc_client::file::TuneFile;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/transfer_function.toml"
    );
    let req = TuneFile::read(path)
        .expect("parses")
        .to_request()
        .expect("converts");
    let tm = req
        .plant
        .as_ref()
        .and_then(|p| p.transfer_matrix.as_ref())
        .expect("transfer matrix");
    assert_eq!((tm.rows, tm.cols), (1, 1));
    assert_eq!(tm.numerators[0].coefficients, vec![0.5, 2.0]);
    assert_eq!(tm.denominators[0].coefficients, vec![1.0, 0.6, 4.0]);
    let (plant, _) = tune_request(&req, &Limits::default()).expect("valid");
    assert_eq!(plant.nstates(), 2);

    let base = std::fs::read_to_string(path).expect("reads");
    let spec = &base[base.find("[spec]").expect("spec")..];
    let dir = ltrmpc_tests::temp_dir("plant-forms");
    // a discrete model, and a 2x2 transfer matrix (rows of entries)
    let discrete = format!(
        "[plant.discrete]\na = [[0.9, 0.1], [0.0, 0.8]]\nb = [[0.0], [0.1]]\nc = [[1.0, 0.0]]\n\
         sample_time = 0.02\n\n{spec}"
    );
    let p = dir.join("discrete.toml");
    std::fs::write(&p, discrete).expect("writes");
    let req = TuneFile::read(p.to_str().unwrap())
        .expect("parses")
        .to_request()
        .expect("converts");
    let d = req
        .plant
        .as_ref()
        .and_then(|p| p.discrete.as_ref())
        .expect("discrete");
    assert_eq!(d.sample_time, 0.02);
    assert!(req.plant.as_ref().unwrap().model.is_none());
    tune_request(&req, &Limits::default()).expect("valid");
    let ragged = format!(
        "[plant.transfer_matrix]\nnumerators = [[[1.0], [2.0]], [[1.0]]]\n\
         denominators = [[[1.0, 1.0], [1.0, 1.0]], [[1.0, 2.0]]]\n\n{spec}"
    );
    let p = dir.join("ragged.toml");
    std::fs::write(&p, ragged).expect("writes");
    let e = TuneFile::read(p.to_str().unwrap())
        .expect("parses")
        .to_request()
        .expect_err("ragged");
    assert!(e.starts_with("plant.transfer_matrix.numerators"), "{e}");
    // two forms in one file: the service says which
    let both = format!(
        "[plant]\na = [[-1.0]]\nb = [[1.0]]\nc = [[1.0]]\n\n\
         [plant.transfer_matrix]\nnumerators = [[[1.0]]]\ndenominators = [[[1.0, 1.0]]]\n\n{spec}"
    );
    let p = dir.join("both.toml");
    std::fs::write(&p, both).expect("writes");
    let req = TuneFile::read(p.to_str().unwrap())
        .expect("parses")
        .to_request()
        .expect("converts");
    expect_field(
        &refused(&req),
        "plant",
        "plant.model and plant.transfer_matrix given",
    );
}
