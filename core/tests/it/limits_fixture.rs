//! The constrained step with rate and output limits against an independent reference
//! (`fixtures/limits_ref.json`, made by scripts/fixtures/gen_limits.py with cvxpy: Clarabel on the
//! uncondensed MPC problem, checked against PIQP and OSQP) on recorded steps of the aggressive
//! quadrotor run (`fixtures/limits_run.json`, written by the ignored test
//! `export_limits_run`: `cargo test -p ltrmpc --test it limits_fixture::export -- --ignored`).
//! Every ltrmpc answer (Clarabel, and OSQP where it solves exactly) equals the reference optimum
//! within 1e-6 (inputs and slacks), meets KKT within 1e-8, and holds the hard limits within 1e-9.

use std::sync::Arc;

use ltrmpc::mpc::{GeneralForm, Law, OutputBounds, QpForm, QpVariables, RateBounds, StepStatus};
use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, Reference};
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::sim::{quadrotor_truth, Simulator};
use ltrmpc::tuning::{self, TunedController, WeightPreset};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

const RATE: f64 = 0.15;
const POSITION: f64 = 1.6;
const SOFT_WEIGHT: f64 = 50.0;
const VELOCITY_FLOOR: f64 = -1.2;

/// The recorded controller: quadrotor, N = 30, scheduled B, rate limits ±0.15 per sample, a soft
/// position limit ±1.6 m (weight 50) and a hard lower limit −1.2 on output 1 over steps 1..=20.
fn controller() -> Arc<TunedController> {
    let plant = quadrotor::plant();
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.horizon = 30;
    spec.rate_bounds = Some(RateBounds::symmetric(2, RATE).expect("rate"));
    spec.output_bounds = Some(
        OutputBounds::new(
            vec![-POSITION, VELOCITY_FLOOR],
            vec![POSITION, f64::INFINITY],
            vec![SOFT_WEIGHT, 0.0],
            1,
            20,
        )
        .expect("output"),
    );
    Arc::new(tuning::tune_without_sweep(&plant, &spec).expect("tunes"))
}

fn rows(m: &ltrmpc::lti::Mat) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|i| json!((0..m.ncols()).map(|j| m[(i, j)]).collect::<Vec<_>>()))
            .collect(),
    )
}

fn opt(v: &[f64]) -> Value {
    json!(v
        .iter()
        .map(|x| if x.is_finite() { Some(*x) } else { None })
        .collect::<Vec<_>>())
}

fn path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures")
        .join(name)
}

#[test]
#[ignore = "writes fixtures/limits_run.json; then run scripts/fixtures/gen_limits.py"]
fn export_limits_run() {
    let ctrl = controller();
    let ts = ctrl.spec.sample_time;
    let n = ctrl.spec.horizon;
    let reference = Reference::build(&quadrotor_reference(true), ts).expect("reference");
    let mut sim = Simulator::new(&quadrotor_truth(), ts).expect("sim");
    let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepares"));
    let qp = prep.qp().clone();
    let mut session =
        Session::open(Arc::clone(&prep), SolverKind::ClarabelQp, &[], &[]).expect("opens");
    let model = qp.model();
    let (p, nx) = (model.n_controlled(), model.nstates());
    let mut cz = ltrmpc::lti::Mat::zeros(p, nx);
    cz.view_mut((0, 0), (p, model.n_nominal()))
        .copy_from(model.c_control());
    let QpForm::Tracking(w) = qp.form() else {
        panic!("tracking form expected");
    };
    let limits = qp.limits();
    let rate = limits.rate.as_ref().expect("rate");
    let out = limits.output.as_ref().expect("output");
    let (first, last) = out.window(n).expect("window");
    let mut steps = Vec::new();
    let (mut r, mut u_prev) = (Vec::new(), vec![0.0; 2]);
    let mut solved = 0usize;
    for k in 0..500usize {
        let y = sim.measure();
        reference.preview_into(k, n, &mut r);
        let o = session.step(k as u64 + 1, &y, &r, None).expect("steps");
        let law = session.law(SolverKind::ClarabelQp).expect("law");
        // every 10th step that needed the QP, and every 50th step
        let keep = if o.unconstrained_feasible {
            k % 50 == 0
        } else {
            solved += 1;
            solved % 10 == 1
        };
        if keep {
            steps.push(json!({
                "k": k,
                "x": session.mpc_state(),
                "u_prev": u_prev,
                "reference": r,
                "gain_factors": law.qp().factors(),
                "input_override": null,
            }));
        }
        sim.advance(&o.u).expect("advances");
        u_prev.clone_from(&o.u);
    }
    let file = json!({
        "format": "ltrmpc-limits-run/1",
        "description": "quadrotor (docs/quadrotor.md stand-in numbers), aggressive waypoint \
            reference, true plant (sim::quadrotor_truth), Clarabel in the loop, N = 30, scheduled \
            B(u(k-1)), rate limits ±0.15, soft position limit ±1.6 (weight 50), hard lower limit \
            -1.2 on output 1, window 1..=20; recorded steps: every 10th step that needed the QP \
            and every 50th step",
        "n_states": nx, "n_inputs": 2, "n_controlled": p, "horizon": n,
        "a": rows(&model.augmented_a()),
        "b": rows(&model.augmented_b()),
        "c_control": rows(&cz),
        "q_z": rows(&w.q_z), "p_z": rows(&w.p_z), "r": rows(&w.r),
        "limits": {
            "input_lower": limits.input.lower(), "input_upper": limits.input.upper(),
            "rate_lower": opt(rate.lower()), "rate_upper": opt(rate.upper()),
            "output_lower": opt(out.lower()), "output_upper": opt(out.upper()),
            "soft_weight": out.soft_weight(), "first_step": first, "last_step": last,
        },
        "steps": steps,
    });
    let text = serde_json::to_string(&file).expect("json");
    std::fs::write(path("limits_run.json"), text).expect("writes");
}

/// Step `law` on each recorded step and compare with the reference.
fn check_law(law: &mut dyn Law, run: &Value, reference: &Value, exact_only: bool) -> usize {
    let n = run["horizon"].as_u64().expect("horizon") as usize;
    let vec = |v: &Value| -> Vec<f64> {
        v.as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect()
    };
    let (mut compared, mut splits) = (0, 0);
    let (mut worst_u, mut worst_s, mut worst_kkt, mut worst_hard) = (0f64, 0f64, 0f64, 0f64);
    for (s, rf) in run["steps"]
        .as_array()
        .expect("steps")
        .iter()
        .zip(reference["steps"].as_array().expect("steps"))
    {
        assert_eq!(s["k"], rf["k"]);
        let (x, u_prev, r) = (vec(&s["x"]), vec(&s["u_prev"]), vec(&s["reference"]));
        let mut u = [0.0; 2];
        let info = law.step(&x, &u_prev, &r, &mut u).expect("steps");
        if rf["status"] == "infeasible" {
            assert_eq!(info.status, StepStatus::Fallback);
            continue;
        }
        // the factors the law used are the recorded ones (a split answer keeps the nominal
        // data and is checked against the step's own rebuilt QP below)
        let factors = vec(&s["gain_factors"]);
        let split = law.last_solve().is_some_and(|l| l.split);
        if !split {
            assert_eq!(law.qp().factors(), &factors[..]);
        }
        for j in 0..2 {
            worst_hard = worst_hard
                .max((u[j] - u_prev[j]).abs() - RATE)
                .max(u[j].abs() - 1.0);
        }
        if exact_only && info.status != StepStatus::Optimal {
            continue;
        }
        assert_eq!(info.status, StepStatus::Optimal, "step {}", s["k"]);
        compared += 1;
        let last = law.last_solve().expect("record");
        let (v, lambda) = match last.general_solution {
            Some(g) => (g.to_vec(), last.multipliers.to_vec()),
            None => panic!("no general form"),
        };
        let want = vec(&rf["inputs"]);
        let nw = 2 * n;
        for (a, b) in v[..nw].iter().zip(&want) {
            worst_u = worst_u.max((a - b).abs());
        }
        for (a, b) in v[nw..].iter().zip(&vec(&rf["slacks"])) {
            worst_s = worst_s.max((a - b).abs());
        }
        if last.solver_called || last.active_set_warm || last.split {
            let mut own = law.qp().clone();
            if own.factors() != &factors[..] {
                own.rebuild_for(&factors).expect("rebuild");
            }
            splits += usize::from(last.split);
            let qp = &own;
            let mut qw = vec![0.0; qp.ndecision()];
            qp.solver_linear_into(QpVariables::Inputs, last.linear_term, &u_prev, &mut qw);
            let mut f = GeneralForm::new(qp).expect("form");
            f.fill_step(qp.step_limits(), &x, &u_prev, &qw);
            worst_kkt = worst_kkt.max(f.kkt_residual(&v, &lambda));
        }
    }
    eprintln!(
        "{}: {compared} steps compared ({splits} by the split); inputs {worst_u:e}, slacks {worst_s:e}, KKT \
         {worst_kkt:e}, hard limits {worst_hard:e}",
        law.name()
    );
    assert!(
        worst_u <= 1e-6,
        "inputs differ from the reference by {worst_u:e}"
    );
    assert!(
        worst_s <= 1e-6,
        "slacks differ from the reference by {worst_s:e}"
    );
    assert!(worst_kkt <= 1e-8, "KKT residual {worst_kkt:e}");
    assert!(worst_hard <= 1e-9, "hard limits violated by {worst_hard:e}");
    compared
}

#[test]
fn answers_match_the_cvxpy_reference() {
    let run_text = std::fs::read(path("limits_run.json")).expect("fixtures/limits_run.json");
    let reference: Value = serde_json::from_slice(
        &std::fs::read(path("limits_ref.json")).expect("fixtures/limits_ref.json"),
    )
    .expect("json");
    let digest = Sha256::digest(&run_text);
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(
        reference["input_sha256"].as_str(),
        Some(hex.as_str()),
        "limits_ref.json was made from another limits_run.json: rerun gen_limits.py"
    );
    let run: Value = serde_json::from_slice(&run_text).expect("json");
    let prep = Prepared::new(controller()).expect("prepares");
    let softened = reference["steps"]
        .as_array()
        .expect("steps")
        .iter()
        .filter(|s| s["slack_max"].as_f64().unwrap_or(0.0) > 1e-6)
        .count();
    assert!(softened > 0, "no recorded step softens the position limit");
    // the default laws (the per-input split answers these steps), then the solvers themselves
    let mut clarabel =
        ltrmpc::mpc::ClarabelLaw::new(prep.qp().clone(), Default::default()).expect("law");
    let n = check_law(&mut clarabel, &run, &reference, false);
    assert!(n >= 20, "only {n} steps compared");
    let settings = ltrmpc::mpc::ClarabelSettings {
        split: false,
        ..Default::default()
    };
    let mut clarabel = ltrmpc::mpc::ClarabelLaw::new(prep.qp().clone(), settings).expect("law");
    let n = check_law(&mut clarabel, &run, &reference, false);
    assert!(n >= 20, "only {n} steps compared");
    // DAQP, an active-set method, is exact at every step
    let mut daqp = ltrmpc::mpc::DaqpLaw::new(prep.qp().clone(), Default::default()).expect("law");
    let n = check_law(&mut daqp, &run, &reference, false);
    assert!(n >= 20, "only {n} steps compared");
    let settings = ltrmpc::mpc::DaqpSettings {
        split: false,
        ..Default::default()
    };
    let mut daqp = ltrmpc::mpc::DaqpLaw::new(prep.qp().clone(), settings).expect("law");
    let n = check_law(&mut daqp, &run, &reference, false);
    assert!(n >= 20, "only {n} steps compared");
    #[cfg(feature = "osqp")]
    {
        let mut osqp =
            ltrmpc::mpc::OsqpLaw::new(prep.qp().clone(), Default::default()).expect("law");
        check_law(&mut osqp, &run, &reference, true);
    }
}
