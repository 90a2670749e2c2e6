//! `Controller.first_move`: the exported gains and observer, run outside the service, reproduce
//! the unconstrained `Step` answers (tracking and regulator form, filtered and predicted estimate,
//! an output-integrator Kalman observer with its `C_dk`).

use ltrmpc::lti::Mat;
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{LtrMpcService, ServerConfig};
use ltrmpc_tests::{kalman_request, mat_of, quadrotor_request, temp_dir};
use tonic::Request;

/// The controller of a `TuneResponse`, run from its matrices alone (docs/controller.md).
struct Exported {
    a: Mat,
    b: Mat,
    c: Mat,
    l: Mat,
    m: Mat,
    filtered: bool,
    state: Mat,
    previous: Mat,
    reference: Mat,
    xi: Mat,
    u: Mat,
}

impl Exported {
    fn new(c: &pb::Controller) -> Self {
        let (a_nk, x_k, a_dk) = (mat_of(&c.a_nk), mat_of(&c.x_k), mat_of(&c.a_dk));
        let (n, d) = (a_nk.nrows(), a_dk.nrows());
        let mut a = Mat::zeros(n + d, n + d);
        a.view_mut((0, 0), (n, n)).copy_from(&a_nk);
        a.view_mut((0, n), (n, d)).copy_from(&x_k);
        a.view_mut((n, n), (d, d)).copy_from(&a_dk);
        let b_nk = mat_of(&c.b_nk);
        let mm = b_nk.ncols();
        let mut b = Mat::zeros(n + d, mm);
        b.view_mut((0, 0), (n, mm)).copy_from(&b_nk);
        let (c_meas, c_dk) = (mat_of(&c.c_meas), mat_of(&c.c_dk));
        let ly = c_meas.nrows();
        let mut cc = Mat::zeros(ly, n + d);
        cc.view_mut((0, 0), (ly, n)).copy_from(&c_meas);
        if d > 0 {
            cc.view_mut((0, n), (ly, d)).copy_from(&c_dk);
        }
        let mut l = Mat::zeros(n + d, ly);
        l.view_mut((0, 0), (n, ly)).copy_from(&mat_of(&c.l_nk));
        if d > 0 {
            l.view_mut((n, 0), (d, ly)).copy_from(&mat_of(&c.l_dk));
        }
        let g = c.first_move.as_ref().expect("first_move filled");
        Self {
            a,
            b,
            c: cc,
            l,
            m: mat_of(&c.filter_gain),
            filtered: c.estimate == pb::EstimateForm::Filtered as i32,
            state: mat_of(&g.state),
            previous: mat_of(&g.previous_input),
            reference: mat_of(&g.reference),
            xi: Mat::zeros(n + d, 1),
            u: Mat::zeros(mm, 1),
        }
    }

    /// One step: the innovation, the estimate the law uses, the first move, the observer update.
    fn step(&mut self, y: &[f64], preview: &[f64]) -> Vec<f64> {
        let e = Mat::from_column_slice(y.len(), 1, y) - &self.c * &self.xi;
        let xhat = if self.filtered {
            &self.xi + &self.m * &e
        } else {
            self.xi.clone()
        };
        let mut u = &self.state * &xhat + &self.previous * &self.u;
        if self.reference.ncols() > 0 {
            u += &self.reference * Mat::from_column_slice(preview.len(), 1, preview);
        }
        self.xi = &self.a * &self.xi + &self.b * &u + &self.l * &e;
        self.u = u.clone();
        u.iter().copied().collect()
    }
}

/// Tune `req`, then run `steps` steps through `Step` (unconstrained LS) and through the exported
/// gains on the same data; returns the largest |Δu| and the largest |u|.
async fn compare(mut req: pb::TuneRequest, steps: u64, tag: &str) -> (f64, f64) {
    if let Some(p) = req.plant.as_mut() {
        p.input_gain.clear(); // fixed, nominal B
    }
    let svc = LtrMpcService::new(ServerConfig {
        data_dir: temp_dir(tag),
        ..ServerConfig::default()
    })
    .expect("service");
    let tuned = svc
        .tune(Request::new(req))
        .await
        .expect("tunes")
        .into_inner();
    let ctrl = tuned.controller.expect("controller");
    let mut ours = Exported::new(&ctrl);
    let horizon = ctrl.horizon as usize;
    let np = mat_of(&ctrl.c_control).nrows();
    let ny = mat_of(&ctrl.c_meas).nrows();
    let tracking = ours.reference.ncols() > 0;
    let sid = svc
        .open_session(Request::new(pb::OpenSessionRequest {
            controller_id: tuned.controller_id.clone(),
            solver: pb::Solver::UnconstrainedLs as i32,
            ..Default::default()
        }))
        .await
        .expect("opens")
        .into_inner()
        .session_id;
    let (mut worst, mut largest) = (0.0f64, 0.0f64);
    for k in 1..=steps {
        let t = k as f64 * ctrl.sample_time;
        let y: Vec<f64> = (0..ny)
            .map(|i| 0.3 * (0.7 * t + i as f64).sin() + 0.01 * (i as f64))
            .collect();
        let preview: Vec<f64> = if tracking {
            (1..=horizon)
                .flat_map(|i| (0..np).map(move |j| (0.05 * (t + i as f64 * 0.06) + j as f64).cos()))
                .collect()
        } else {
            vec![]
        };
        let served = svc
            .step(Request::new(pb::StepRequest {
                session_id: sid.clone(),
                sequence: k,
                y_measured: y.clone(),
                reference: preview.clone(),
                ..Default::default()
            }))
            .await
            .expect("steps")
            .into_inner()
            .u;
        let mine = ours.step(&y, &preview);
        for (a, b) in served.iter().zip(&mine) {
            worst = worst.max((a - b).abs());
            largest = largest.max(a.abs());
        }
    }
    println!(
        "{tag}: max |u_step - u_gains| = {worst:.3e} over {steps} steps, max |u| = {largest:.3}"
    );
    (worst, largest)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_move_gains_reproduce_step_tracking_filtered() {
    let (worst, largest) = compare(
        quadrotor_request(pb::WeightPreset::InputDisturbance),
        1000,
        "fm-track",
    )
    .await;
    assert!(largest > 1e-2, "the inputs move ({largest})");
    assert!(worst <= 1e-10, "max |u_step - u_gains| = {worst:e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_move_gains_reproduce_step_regulator_predicted() {
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = req.spec.as_mut() {
        s.formulation = pb::Formulation::Regulator as i32;
        s.estimate = pb::EstimateForm::Predicted as i32;
    }
    let (worst, largest) = compare(req, 1000, "fm-reg").await;
    assert!(largest > 1e-2, "the inputs move ({largest})");
    assert!(worst <= 1e-10, "max |u_step - u_gains| = {worst:e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_move_gains_reproduce_step_kalman_output_integrators() {
    let mut req = kalman_request(4, 2, 2, 12);
    if let Some(pb::observer_design::Design::Kalman(k)) = req
        .spec
        .as_mut()
        .and_then(|s| s.observer.as_mut())
        .and_then(|o| o.design.as_mut())
    {
        k.disturbance = pb::DisturbanceModel::OutputIntegrators as i32;
    }
    let (worst, largest) = compare(req, 1000, "fm-kal").await;
    assert!(largest > 1e-2, "the inputs move ({largest})");
    assert!(worst <= 1e-10, "max |u_step - u_gains| = {worst:e}");
}
