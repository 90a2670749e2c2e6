//! Rate and output limits (the constraints issue; docs/method.md §16) on the quadrotor in closed
//! loop (docs/quadrotor.md, illustrative numbers; true plant, aggressive waypoint reference):
//! every answer of the general form is a KKT point to 1e-8 with the hard limits held to 1e-9,
//! Clarabel and OSQP agree, inactive limits change nothing, an infeasible hard output limit
//! gives the flagged fallback and the next feasible step is optimal again.

use std::sync::Arc;

use ltrmpc::mpc::{
    GeneralForm, Law, LimitsOverride, OutputBounds, QpVariables, RateBounds, StepStatus,
};
use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, Reference};
use ltrmpc::session::{Prepared, Session, SolverKind, StepOptions};
use ltrmpc::sim::{quadrotor_truth, Simulator};
use ltrmpc::tuning::{self, TunedController, WeightPreset};

/// The quadrotor controller (N = 30, scheduled B) with rate limits ±`rate` per sample and
/// output limits on the position (output 0) `[−lim, lim]`, softened with `weight` (0 = hard).
fn controller(rate: f64, lim: f64, weight: f64) -> Arc<TunedController> {
    let plant = quadrotor::plant();
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.horizon = 30;
    spec.rate_bounds = Some(RateBounds::symmetric(2, rate).expect("rate"));
    spec.output_bounds = Some(
        OutputBounds::new(
            vec![-lim, f64::NEG_INFINITY],
            vec![lim, f64::INFINITY],
            vec![weight, 0.0],
            0,
            0,
        )
        .expect("output"),
    );
    Arc::new(tuning::tune_without_sweep(&plant, &spec).expect("tunes"))
}

/// One recorded step: what the law saw and answered.
struct Rec {
    x: Vec<f64>,
    u_prev: Vec<f64>,
    q: Vec<f64>,
    v: Vec<f64>,
    lambda: Vec<f64>,
    u: Vec<f64>,
    reference: Vec<f64>,
    status: StepStatus,
    how: String,
    warm: bool,
    solved: bool,
    slack_max: f64,
}

/// Run `steps` samples of the aggressive run with `solver`, recording each step.
fn run(ctrl: &Arc<TunedController>, solver: SolverKind, steps: usize) -> Vec<Rec> {
    let ts = ctrl.spec.sample_time;
    let n = ctrl.spec.horizon;
    let reference = Reference::build(&quadrotor_reference(true), ts).expect("reference");
    let mut sim = Simulator::new(&quadrotor_truth(), ts).expect("sim");
    let prep = Arc::new(Prepared::new(Arc::clone(ctrl)).expect("prepares"));
    let mut session = Session::open(prep, solver, &[], &[]).expect("opens");
    let mut out = Vec::new();
    let mut r = Vec::new();
    let mut u_prev = vec![0.0; 2];
    for k in 0..steps {
        let y = sim.measure();
        reference.preview_into(k, n, &mut r);
        let o = session.step(k as u64 + 1, &y, &r, None).expect("steps");
        let law = session.law(solver).expect("law");
        let last = law.last_solve().expect("record");
        out.push(Rec {
            x: session.mpc_state().to_vec(),
            u_prev: u_prev.clone(),
            q: last.linear_term.to_vec(),
            v: last.general_solution.expect("general form").to_vec(),
            lambda: last.multipliers.to_vec(),
            u: o.u.clone(),
            reference: r.clone(),
            status: o.status,
            warm: last.active_set_warm,
            how: format!(
                "{:?} polished {} warm {} called {}",
                o.status, last.polished, last.active_set_warm, last.solver_called
            ),
            solved: !o.unconstrained_feasible,
            slack_max: o.slack_max,
        });
        sim.advance(&o.u).expect("advances");
        u_prev.clone_from(&o.u);
    }
    out
}

/// The general form of `law`'s QP for the recorded step (the law's current schedule: only for
/// the law's last step, or with a fixed B).
fn form_of(law: &dyn Law, rec: &Rec) -> GeneralForm {
    let qp = law.qp();
    let mut qw = vec![0.0; qp.ndecision()];
    qp.solver_linear_into(QpVariables::Inputs, &rec.q, &rec.u_prev, &mut qw);
    let mut f = GeneralForm::new(qp).expect("form");
    f.fill_step(qp.step_limits(), &rec.x, &rec.u_prev, &qw);
    f
}

#[test]
fn clarabel_answers_are_kkt_points_and_hold_the_hard_limits() {
    let mut plant = quadrotor::plant();
    plant.input_gain.clear();
    let ctrl = controller(0.15, 1.6, 50.0);
    let ctrl = Arc::new(TunedController {
        plant: plant.clone(),
        ..(*ctrl).clone()
    });
    let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepares"));
    let recs = run(&ctrl, SolverKind::ClarabelQp, 400);
    let session = Session::open(prep, SolverKind::ClarabelQp, &[], &[]).expect("opens");
    let _ = session;
    // the limits bind: some steps solved, rate limits active
    let solved = recs.iter().filter(|r| r.solved).count();
    assert!(solved > 20, "only {solved} steps needed the QP");
    // a law to rebuild the (fixed-B) general form with
    let law = ltrmpc::mpc::UnconstrainedLaw::new(
        Prepared::new(Arc::clone(&ctrl)).expect("p").qp().clone(),
        false,
    );
    let mut worst_kkt: f64 = 0.0;
    let mut worst_hard: f64 = 0.0;
    for rec in &recs {
        assert_eq!(rec.status, StepStatus::Optimal);
        let mut f = form_of(&law, rec);
        let kkt = f.kkt_residual(&rec.v, &rec.lambda);
        if rec.solved {
            worst_kkt = worst_kkt.max(kkt);
        }
        for j in 0..2 {
            let du = rec.u[j] - rec.u_prev[j];
            worst_hard = worst_hard.max(du.abs() - 0.15).max(rec.u[j].abs() - 1.0);
        }
    }
    assert!(worst_kkt <= 1e-8, "largest KKT residual {worst_kkt:e}");
    assert!(worst_hard <= 1e-9, "hard limits violated by {worst_hard:e}");
    let softened = recs.iter().filter(|r| r.slack_max > 0.0).count();
    let warm = recs.iter().filter(|r| r.warm).count();
    let polished = recs
        .iter()
        .filter(|r| r.how.contains("polished true") && r.how.contains("called true"))
        .count();
    let called = recs
        .iter()
        .filter(|r| r.how.contains("called true"))
        .count();
    eprintln!("{called} Clarabel calls, {polished} polished");
    eprintln!(
        "{solved} steps solved, {warm} by the warm active set, {softened} with a positive slack"
    );
}

#[cfg(feature = "osqp")]
#[test]
fn osqp_agrees_with_clarabel_on_the_recorded_steps() {
    // OSQP replays the steps of the Clarabel run (same x̂, u(k−1), preview: the same QP, the
    // schedule included); where it converges its answer must equal Clarabel's
    let ctrl = controller(0.15, 1.6, 50.0);
    let recs = run(&ctrl, SolverKind::ClarabelQp, 250);
    let prep = Prepared::new(Arc::clone(&ctrl)).expect("prepares");
    let mut osqp =
        ltrmpc::mpc::OsqpLaw::new(prep.qp().clone(), Default::default()).expect("osqp law");
    let (mut worst, mut compared, mut solved) = (0f64, 0, 0);
    let mut u = [0.0; 2];
    for rec in &recs {
        let info = osqp
            .step(&rec.x, &rec.u_prev, &rec.reference, &mut u)
            .expect("steps");
        if !rec.solved {
            continue;
        }
        solved += 1;
        if info.status == StepStatus::Optimal {
            compared += 1;
            let d = rec
                .u
                .iter()
                .zip(&u)
                .fold(0f64, |a, (p, q)| a.max((p - q).abs()));
            if d > 1e-6 {
                let last = osqp.last_solve().expect("record");
                let (ov, ol) = (
                    last.general_solution.expect("g").to_vec(),
                    last.multipliers.to_vec(),
                );
                let mut f = form_of(&osqp, rec);
                eprintln!(
                    "differ {d:e} ({}): kkt clarabel {:e} osqp {:e}; u {:?} vs {:?}",
                    rec.how,
                    f.kkt_residual(&rec.v, &rec.lambda),
                    f.kkt_residual(&ov, &ol),
                    rec.u,
                    u
                );
            }
            worst = worst.max(d);
        }
    }
    assert!(
        compared * 10 >= solved * 9,
        "OSQP converged on only {compared} of {solved} solved steps"
    );
    eprintln!("OSQP exact on {compared} of {solved} solved steps");
    assert!(worst <= 1e-6, "Clarabel and OSQP differ by {worst:e}");
}

#[test]
fn inactive_limits_change_nothing() {
    // limits far outside anything the run reaches: the QP answer is the unconstrained law's
    let ctrl = controller(1e3, 1e3, 0.0);
    let mut plain_spec = ctrl.spec.clone();
    plain_spec.rate_bounds = None;
    plain_spec.output_bounds = None;
    let mut input_only = (*ctrl).clone();
    input_only.spec = plain_spec;
    let input_only = Arc::new(input_only);
    let a = run(&ctrl, SolverKind::ClarabelQp, 120);
    // the same loop through the unconstrained law with the huge input box
    let gentle = |recs: &[Rec]| recs.iter().map(|r| r.u.clone()).collect::<Vec<_>>();
    let b = run_box(&input_only, 120);
    let mut worst: f64 = 0.0;
    for (x, y) in gentle(&a).iter().zip(&b) {
        for (p, q) in x.iter().zip(y) {
            worst = worst.max((p - q).abs());
        }
    }
    assert!(
        worst <= 1e-9,
        "limits that never bind changed u by {worst:e}"
    );
}

/// The same loop with the box-only Clarabel law (no general form).
fn run_box(ctrl: &Arc<TunedController>, steps: usize) -> Vec<Vec<f64>> {
    let ts = ctrl.spec.sample_time;
    let n = ctrl.spec.horizon;
    let reference = Reference::build(&quadrotor_reference(true), ts).expect("reference");
    let mut sim = Simulator::new(&quadrotor_truth(), ts).expect("sim");
    let prep = Arc::new(Prepared::new(Arc::clone(ctrl)).expect("prepares"));
    let mut session = Session::open(prep, SolverKind::ClarabelQp, &[], &[]).expect("opens");
    let mut r = Vec::new();
    let mut out = Vec::new();
    for k in 0..steps {
        let y = sim.measure();
        reference.preview_into(k, n, &mut r);
        let o = session.step(k as u64 + 1, &y, &r, None).expect("steps");
        sim.advance(&o.u).expect("advances");
        out.push(o.u);
    }
    out
}

#[test]
fn an_infeasible_hard_output_limit_falls_back_and_recovers() {
    let ctrl = controller(0.15, 1e3, 0.0);
    let ts = ctrl.spec.sample_time;
    let n = ctrl.spec.horizon;
    let reference = Reference::build(&quadrotor_reference(true), ts).expect("reference");
    let mut sim = Simulator::new(&quadrotor_truth(), ts).expect("sim");
    let prep = Arc::new(Prepared::new(Arc::clone(&ctrl)).expect("prepares"));
    let mut session = Session::open(prep, SolverKind::ClarabelQp, &[], &[]).expect("opens");
    let mut r = Vec::new();
    let mut statuses = Vec::new();
    for k in 0..80usize {
        let y = sim.measure();
        reference.preview_into(k, n, &mut r);
        // steps 40..43: the position must be within ±1e-4 of 5 m at once (impossible with rate
        // limits 0.15 from where the craft is)
        let ovr = LimitsOverride {
            output: Some(
                OutputBounds::new(
                    vec![5.0 - 1e-4, f64::NEG_INFINITY],
                    vec![5.0 + 1e-4, f64::INFINITY],
                    vec![0.0, 0.0],
                    1,
                    2,
                )
                .expect("bounds"),
            ),
            ..Default::default()
        };
        let limits = (40..43).contains(&k).then_some(&ovr);
        let o = session
            .step_with(
                k as u64 + 1,
                &y,
                &r,
                StepOptions {
                    limits,
                    ..Default::default()
                },
            )
            .expect("a step always answers an input");
        assert!(o.u.iter().all(|u| u.abs() <= 1.0));
        statuses.push(o.status);
        sim.advance(&o.u).expect("advances");
    }
    assert!(
        statuses[40..43].iter().all(|s| *s == StepStatus::Fallback),
        "{:?}",
        &statuses[38..46]
    );
    assert!(statuses[43..].iter().all(|s| *s == StepStatus::Optimal));
    assert!(statuses[..40].iter().all(|s| *s == StepStatus::Optimal));
}

#[test]
fn qp_sequence_files_refuse_limits_beyond_the_box() {
    // format ltrmpc-qp-sequence/1 holds box QPs: a run with rate and output limits is refused
    // with the reason, not written with rows missing
    let ctrl = controller(0.15, 1.6, 50.0);
    let mut params =
        ltrmpc::study::TrackingParams::new(quadrotor_truth(), quadrotor_reference(true));
    params.duration = Some(3.0);
    let Err(err) =
        ltrmpc::qp_sequence::record_tracking(ctrl, &params, SolverKind::ClarabelQp, "limits")
    else {
        panic!("a run with rate and output limits was recorded");
    };
    assert!(err.to_string().contains("rate or output limits"), "{err}");
}

#[test]
fn with_every_limit_inactive_the_qp_answers_the_unconstrained_law() {
    // input box, rate and output limits far from anything the run reaches; the Clarabel law
    // without its shortcut still solves the general form each step: its answer must be the
    // unconstrained least-squares input within 1e-9
    let base = controller(1e3, 1e3, 50.0);
    let mut spec = base.spec.clone();
    spec.bounds = ltrmpc::mpc::InputBounds::symmetric(2, 1e3).expect("bounds");
    let ctrl = Arc::new(tuning::tune_without_sweep(&base.plant, &spec).expect("tunes"));
    let recs = run(&ctrl, SolverKind::ClarabelQp, 150);
    let prep = Prepared::new(Arc::clone(&ctrl)).expect("prepares");
    let settings = ltrmpc::mpc::ClarabelSettings {
        shortcut: false,
        ..Default::default()
    };
    let mut qp_law = ltrmpc::mpc::ClarabelLaw::new(prep.qp().clone(), settings).expect("law");
    let mut ls = ltrmpc::mpc::UnconstrainedLaw::new(prep.qp().clone(), false);
    let (mut worst, mut solver_steps) = (0f64, 0);
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    for rec in &recs {
        let info = qp_law
            .step(&rec.x, &rec.u_prev, &rec.reference, &mut a)
            .expect("steps");
        ls.step(&rec.x, &rec.u_prev, &rec.reference, &mut b)
            .expect("steps");
        assert_eq!(info.status, StepStatus::Optimal);
        assert!(!info.unconstrained_feasible);
        solver_steps += 1;
        for (p, q) in a.iter().zip(&b) {
            worst = worst.max((p - q).abs());
        }
    }
    assert!(solver_steps > 100);
    assert!(worst <= 1e-9, "QP and LS law differ by {worst:e}");
}
