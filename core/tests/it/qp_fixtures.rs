//! The constrained MPC step against `fixtures/qp.json` (scripts/fixtures/gen_qp.py): QPs
//! condensed densely with numpy from random small models and the quadrotor (N = 50), solved by
//! the Python `clarabel` and `osqp` packages, plus the exact optimum (numpy KKT solve on the
//! active set of the Clarabel answer, kept only when it verifies).

use crate::common;

use common::{load, FixMat};
use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    ClarabelLaw, ClarabelSettings, ConstrainedQp, InputBounds, Law, PredictionModel, QpForm,
    QpVariables, RegulatorWeights, StepStatus, TrackingWeights, UnconstrainedLaw,
};
use serde::Deserialize;
use std::collections::HashMap;

#[derive(Deserialize)]
struct Sparse {
    rows: usize,
    cols: usize,
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
}

#[derive(Deserialize)]
pub(crate) struct Answer {
    pub x: Vec<f64>,
    pub multipliers: Vec<f64>,
}

#[derive(Deserialize)]
pub(crate) struct Case {
    pub name: String,
    form: String,
    horizon: usize,
    a_nk: FixMat,
    b_nk: FixMat,
    x_k: FixMat,
    a_dk: FixMat,
    c_meas: FixMat,
    c_control: FixMat,
    weights: HashMap<String, FixMat>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    pub x: Vec<f64>,
    pub u_prev: Vec<f64>,
    pub reference: Vec<f64>,
    h: FixMat,
    q: Vec<f64>,
    t: Sparse,
    lo: Vec<f64>,
    hi: Vec<f64>,
    clarabel: Answer,
    osqp: Answer,
    pub exact: Option<Answer>,
    pub objective: f64,
    active_rows: usize,
    pub bounds_inactive: bool,
}

#[derive(Deserialize)]
pub(crate) struct File {
    pub cases: Vec<Case>,
}

pub(crate) fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

pub(crate) fn inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

pub(crate) fn build(c: &Case) -> ConstrainedQp {
    let model = PredictionModel::new(
        c.a_nk.mat(),
        c.b_nk.mat(),
        c.x_k.mat(),
        c.a_dk.mat(),
        c.c_meas.mat(),
        c.c_control.mat(),
    )
    .unwrap();
    let w = |k: &str| c.weights[k].mat();
    let form = if c.form == "regulator" {
        QpForm::Regulator(RegulatorWeights {
            q: w("q"),
            r: w("r"),
            p: w("p"),
        })
    } else {
        QpForm::Tracking(TrackingWeights {
            q_z: w("q_z"),
            p_z: w("p_z"),
            r: w("r"),
        })
    };
    let bounds = InputBounds::new(c.lower.clone(), c.upper.clone()).unwrap();
    ConstrainedQp::new(model, form, c.horizon, bounds).unwrap()
}

/// First move `u(0)` of a decision.
pub(crate) fn first_input(qp: &ConstrainedQp, decision: &[f64], u_prev: &[f64]) -> Vec<f64> {
    let mut seq = vec![0.0; qp.ndecision()];
    qp.inputs_into(decision, u_prev, &mut seq).unwrap();
    seq[..qp.ninputs()].to_vec()
}

#[test]
fn condensed_data_match_the_dense_construction() {
    let file: File = load("qp.json");
    assert!(file.cases.len() >= 11);
    let mut worst = (0f64, 0f64);
    for c in &file.cases {
        let qp = build(c);
        let h_ref = c.h.mat();
        let dh = (qp.hessian() - &h_ref).amax() / h_ref.amax().max(1.0);
        let mut q = vec![0.0; qp.ndecision()];
        let up: &[f64] = &c.u_prev;
        qp.linear_term_into(&c.x, up, &c.reference, &mut q).unwrap();
        let dq = max_abs_diff(&q, &c.q) / inf(&c.q).max(1.0);
        assert!(dh < 1e-9 && dq < 1e-9, "{}: H {dh:e}, q {dq:e}", c.name);
        worst = (worst.0.max(dh), worst.1.max(dq));
        // the constraint rows and their limits
        let mut t = Mat::zeros(c.t.rows, c.t.cols);
        for ((&i, &j), &v) in c.t.i.iter().zip(&c.t.j).zip(&c.t.v) {
            t[(i, j)] = v;
        }
        assert_eq!(
            qp.condensed().input_map().decision_matrix(),
            t,
            "{}",
            c.name
        );
        let (mut lo, mut hi) = (vec![0.0; qp.ndecision()], vec![0.0; qp.ndecision()]);
        qp.solver_bounds_into(QpVariables::Decision, up, &mut lo, &mut hi);
        assert!(max_abs_diff(&lo, &c.lo) < 1e-14 && max_abs_diff(&hi, &c.hi) < 1e-14);
        // the Inputs formulation has the same optimum: its bounds are the plain box
        qp.solver_bounds_into(QpVariables::Inputs, up, &mut lo, &mut hi);
        assert_eq!(lo, c.lower.repeat(c.horizon));
        assert_eq!(hi, c.upper.repeat(c.horizon));
    }
    println!(
        "worst relative H difference {:.1e}, q {:.1e}",
        worst.0, worst.1
    );
}

#[test]
fn clarabel_law_matches_the_external_solvers() {
    let file: File = load("qp.json");
    let mut worst_exact = 0f64;
    let mut worst_first = 0f64;
    let mut worst_obj = 0f64;
    let mut worst_kkt = 0f64;
    // Clarabel itself (the interior-point solve), then the default law (whose warm active-set
    // stage may answer from its all-free starting guess without calling Clarabel)
    let variants = [
        (ClarabelSettings::ipm_only(), true),
        (ClarabelSettings::default(), false),
    ];
    for (c, (settings, ipm)) in file
        .cases
        .iter()
        .flat_map(|c| variants.iter().map(move |v| (c, v)))
    {
        let qp = build(c);
        let m = qp.ninputs();
        let mut law = ClarabelLaw::new(qp.clone(), settings.clone()).unwrap();
        let mut u = vec![0.0; m];
        let info = law.step(&c.x, &c.u_prev, &c.reference, &mut u).unwrap();
        assert_eq!(info.status, StepStatus::Optimal, "{}", c.name);
        assert_eq!(info.unconstrained_feasible, c.bounds_inactive, "{}", c.name);
        if !c.bounds_inactive {
            assert!(c.active_rows > 0, "{}", c.name);
            let warm = law.last_solve().is_some_and(|l| l.active_set_warm);
            if *ipm {
                assert!(info.iterations > 0 && !warm, "{}", c.name);
            } else {
                assert_eq!(info.iterations == 0, warm, "{}", c.name);
            }
        }
        // against the exact optimum: the whole decision
        let exact = c.exact.as_ref().expect("fixture has the exact optimum");
        let d = max_abs_diff(law.decision(), &exact.x);
        assert!(
            d <= 1e-6,
            "{}: decision differs from the exact optimum by {d:e}",
            c.name
        );
        worst_exact = worst_exact.max(d);
        // against the Python solvers' answers: the first move and the objective
        for (who, ans) in [("clarabel", &c.clarabel), ("osqp", &c.osqp)] {
            let ext = first_input(&qp, &ans.x, &c.u_prev);
            let d = max_abs_diff(&u, &ext);
            assert!(d <= 1e-6, "{}: u(k) differs from {who} by {d:e}", c.name);
            worst_first = worst_first.max(d);
            let j_ext = qp.objective(&ans.x, law.linear_term()).unwrap();
            let j = qp.objective(law.decision(), law.linear_term()).unwrap();
            assert!((j - c.objective).abs() <= 1e-9 * c.objective.abs().max(1.0));
            // ours is never worse than theirs beyond rounding
            let rel = (j - j_ext) / j_ext.abs().max(1.0);
            assert!(rel <= 1e-12, "{}: objective {j} vs {who} {j_ext}", c.name);
            worst_obj = worst_obj.max((j - j_ext).abs() / j_ext.abs().max(1.0));
        }
        // our multipliers satisfy the KKT conditions, and match the exact ones
        let r = qp
            .kkt_residuals(
                law.decision(),
                law.linear_term(),
                &c.u_prev,
                law.multipliers(),
            )
            .unwrap();
        assert!(r.max() <= 1e-9, "{}: {r:?}", c.name);
        worst_kkt = worst_kkt.max(r.max());
        let scale = inf(&exact.multipliers).max(1.0);
        let dl = max_abs_diff(law.multipliers(), &exact.multipliers) / scale;
        assert!(dl <= 1e-6, "{}: multipliers differ by {dl:e}", c.name);
        // applied input within the bounds, the unconstrained law agrees when bounds are inactive
        assert!(qp.bounds().contains(&u));
        if c.bounds_inactive {
            let mut un = UnconstrainedLaw::new(qp.clone(), false);
            let out = un.step_owned(&c.x, &c.u_prev, &c.reference).unwrap();
            assert!(max_abs_diff(&out.u, &u) <= 1e-9, "{}", c.name);
        }
    }
    println!(
        "worst: |U − U_exact| {worst_exact:.1e}, |u(k) − external| {worst_first:.1e}, \
         objective {worst_obj:.1e}, KKT {worst_kkt:.1e}"
    );
}

#[test]
fn decision_formulation_matches_too() {
    let file: File = load("qp.json");
    let mut worst = 0f64;
    for c in &file.cases {
        let qp = build(c);
        let settings = ClarabelSettings {
            formulation: QpVariables::Decision,
            ..Default::default()
        };
        let mut law = ClarabelLaw::new(qp.clone(), settings).unwrap();
        let out = law.step_owned(&c.x, &c.u_prev, &c.reference).unwrap();
        assert_ne!(out.info.status, StepStatus::Fallback, "{}", c.name);
        let exact = c.exact.as_ref().unwrap();
        let d = max_abs_diff(&out.u, &first_input(&qp, &exact.x, &c.u_prev));
        // the regulator is a box in both forms (polished); tracking in this form is the plain
        // interior-point answer at tolerance 1e-8
        assert!(d <= 1e-4, "{}: {d:e}", c.name);
        let r = qp
            .kkt_residuals(
                law.decision(),
                law.linear_term(),
                &c.u_prev,
                law.multipliers(),
            )
            .unwrap();
        assert!(r.max() <= 1e-6, "{}: {r:?}", c.name);
        worst = worst.max(d);
    }
    println!("Decision form: worst |u(k) − exact| {worst:.1e}");
}

#[cfg(feature = "osqp")]
#[test]
fn osqp_law_matches_the_external_solvers() {
    use ltrmpc::mpc::{OsqpLaw, OsqpSettings};
    let file: File = load("qp.json");
    let mut worst = 0f64;
    for c in &file.cases {
        let qp = build(c);
        let mut law = OsqpLaw::new(qp.clone(), OsqpSettings::default()).unwrap();
        let out = law.step_owned(&c.x, &c.u_prev, &c.reference).unwrap();
        assert_eq!(out.info.status, StepStatus::Optimal, "{}", c.name);
        let exact = c.exact.as_ref().unwrap();
        let d = max_abs_diff(&out.u, &first_input(&qp, &exact.x, &c.u_prev));
        assert!(d <= 1e-4, "{}: {d:e}", c.name);
        worst = worst.max(d);
    }
    println!("OSQP law: worst |u(k) − exact| {worst:.1e}");
}
