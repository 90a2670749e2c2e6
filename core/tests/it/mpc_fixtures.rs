//! The MPC layer against `fixtures/mpc.json` (scipy `solve_discrete_are` and numpy `lstsq` on the
//! densely stacked prediction matrices; see `scripts/fixtures/gen_mpc.py`).

use crate::common;

use common::{load, rel_diff, FixMat};
use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    PredictionModel, RegulatorQp, RegulatorWeights, SolveMethod, TrackingQp, TrackingWeights,
};
use serde::Deserialize;

#[derive(Deserialize)]
struct LqrCase {
    name: String,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    q: FixMat,
    r: FixMat,
    p: FixMat,
    k: FixMat,
}

#[derive(Deserialize)]
struct BruteCase {
    name: String,
    form: String,
    horizon: usize,
    a_nk: FixMat,
    b_nk: FixMat,
    x_k: FixMat,
    a_dk: FixMat,
    c_meas: FixMat,
    c_control: FixMat,
    q: Option<FixMat>,
    p: Option<FixMat>,
    q_z: Option<FixMat>,
    p_z: Option<FixMat>,
    r: FixMat,
    x: Vec<f64>,
    u_prev: Option<Vec<f64>>,
    r_preview: Option<Vec<f64>>,
    u_opt: Vec<f64>,
    first: Vec<f64>,
    rank: usize,
    full_rank: bool,
    h: Option<FixMat>,
    f_x: Option<FixMat>,
    f_u: Option<FixMat>,
    f_r: Option<FixMat>,
}

#[derive(Deserialize)]
struct Fixture {
    lqr: Vec<LqrCase>,
    brute: Vec<BruteCase>,
}

fn vrel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let num: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    num / den.max(1e-300)
}

/// The x_n part of the regulator's first-move gain equals the scipy LQR gain (`u = −K x`) for every
/// horizon when the terminal weight is the DARE solution, with or without a disturbance model.
#[test]
fn regulator_first_move_equals_scipy_lqr_gain() {
    let fx: Fixture = load("mpc.json");
    let mut worst: f64 = 0.0;
    for case in &fx.lqr {
        let (a, b, c) = (case.a.mat(), case.b.mat(), case.c.mat());
        let (n, m) = b.shape();
        let k = case.k.mat();
        // input-disturbance model (X_k = B, A_dk = I) and an output-side one, plus none
        let models = [
            PredictionModel::nominal(a.clone(), b.clone(), c.clone(), c.clone()).unwrap(),
            PredictionModel::new(
                a.clone(),
                b.clone(),
                b.clone(),
                Mat::identity(m, m),
                c.clone(),
                c.clone(),
            )
            .unwrap(),
            PredictionModel::new(
                a.clone(),
                b.clone(),
                Mat::from_fn(n, 1, |i, _| 0.3 + 0.1 * i as f64),
                Mat::from_element(1, 1, 0.95),
                c.clone(),
                c.clone(),
            )
            .unwrap(),
        ];
        for model in &models {
            let w = RegulatorWeights {
                q: case.q.mat(),
                r: case.r.mat(),
                p: case.p.mat(),
            };
            for horizon in [1, 5, 50] {
                let qp = RegulatorQp::new(model, &w, horizon).unwrap();
                assert_eq!(qp.solve_method(), SolveMethod::Cholesky, "{}", case.name);
                let gx = qp.gains().g_x().columns(0, n).into_owned();
                let err = rel_diff(&gx, &(-&k));
                worst = worst.max(err);
                assert!(
                    err < 1e-8,
                    "{} N={horizon} n_d={}: rel err {err:e}",
                    case.name,
                    model.n_disturbance()
                );
            }
        }
    }
    println!("worst relative LQR-gain error vs scipy: {worst:e}");
}

fn build_model(c: &BruteCase) -> PredictionModel {
    PredictionModel::new(
        c.a_nk.mat(),
        c.b_nk.mat(),
        c.x_k.mat(),
        c.a_dk.mat(),
        c.c_meas.mat(),
        c.c_control.mat(),
    )
    .unwrap()
}

/// Condensed matrices and the unconstrained optimum equal the dense numpy `lstsq` reference,
/// including the rank-deficient (ρ = 0) cases, which must give the minimum-norm solution.
#[test]
fn condensed_qp_equals_dense_lstsq_reference() {
    let fx: Fixture = load("mpc.json");
    let mut worst_mat: f64 = 0.0;
    let mut worst_first: f64 = 0.0;
    let mut worst_full: f64 = 0.0;
    for c in &fx.brute {
        let model = build_model(c);
        let m = model.ninputs();
        let (h, first, full, method) = match c.form.as_str() {
            "regulator" => {
                let w = RegulatorWeights {
                    q: c.q.as_ref().unwrap().mat(),
                    r: c.r.mat(),
                    p: c.p.as_ref().unwrap().mat(),
                };
                let qp = RegulatorQp::new(&model, &w, c.horizon).unwrap();
                if let Some(f) = &c.f_x {
                    let e = rel_diff(qp.f_x(), &f.mat());
                    worst_mat = worst_mat.max(e);
                    assert!(e < 1e-12, "{} F_x {e:e}", c.name);
                }
                let mut first = vec![0.0; m];
                qp.first_move_into(&c.x, &mut first).unwrap();
                let mut q = vec![0.0; c.horizon * m];
                qp.linear_term_into(&c.x, &mut q).unwrap();
                let mut full = vec![0.0; c.horizon * m];
                qp.solution_into(&q, &mut full).unwrap();
                (qp.hessian().clone(), first, full, qp.solve_method())
            }
            "tracking" => {
                let w = TrackingWeights {
                    q_z: c.q_z.as_ref().unwrap().mat(),
                    p_z: c.p_z.as_ref().unwrap().mat(),
                    r: c.r.mat(),
                };
                let qp = TrackingQp::new(&model, &w, c.horizon).unwrap();
                for (name, got, want) in [
                    ("F_x", qp.f_x(), &c.f_x),
                    ("F_u", qp.f_u(), &c.f_u),
                    ("F_r", qp.f_r(), &c.f_r),
                ] {
                    if let Some(want) = want {
                        let e = rel_diff(got, &want.mat());
                        worst_mat = worst_mat.max(e);
                        assert!(e < 1e-12, "{} {name} {e:e}", c.name);
                    }
                }
                let up = c.u_prev.as_ref().unwrap();
                let rp = c.r_preview.as_ref().unwrap();
                let mut first = vec![0.0; m];
                qp.first_move_into(&c.x, up, rp, &mut first).unwrap();
                let mut q = vec![0.0; c.horizon * m];
                qp.linear_term_into(&c.x, up, rp, &mut q).unwrap();
                let mut full = vec![0.0; c.horizon * m];
                qp.solution_into(&q, &mut full).unwrap();
                (qp.hessian().clone(), first, full, qp.solve_method())
            }
            other => panic!("unknown form {other}"),
        };
        if let Some(hf) = &c.h {
            let e = rel_diff(&h, &hf.mat());
            worst_mat = worst_mat.max(e);
            assert!(e < 1e-12, "{} H {e:e}", c.name);
        }
        if c.full_rank {
            assert_eq!(method, SolveMethod::Cholesky, "{}", c.name);
        } else {
            assert_eq!(
                method,
                SolveMethod::MinimumNorm { rank: c.rank },
                "{}",
                c.name
            );
        }
        let ef = vrel(&first, &c.first);
        let eu = vrel(&full, &c.u_opt);
        worst_first = worst_first.max(ef);
        worst_full = worst_full.max(eu);
        assert!(ef < 1e-9, "{}: first move rel err {ef:e}", c.name);
        assert!(eu < 1e-9, "{}: full sequence rel err {eu:e}", c.name);
    }
    println!(
        "dense numpy reference: worst matrix rel err {worst_mat:e}, first move {worst_first:e}, \
         full sequence {worst_full:e}"
    );
}
