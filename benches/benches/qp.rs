//! Per-step cost of the MPC laws in process on the quadrotor (docs/quadrotor.md, illustrative stand-in
//! numbers; tracking form, N = 50 → 100 variables, ρ = 1e-3, ±1 bounds, input-disturbance
//! preset). The closed loop of the tracking study (true plant, Clarabel in the loop, the normal
//! and the aggressive waypoint reference) is run once and every step's law inputs are recorded
//! (`ltrmpc::qp_sequence::record_tracking`); the benches replay that sequence step by step through
//! fresh laws:
//!
//! - `unconstrained`: the least-squares law with fixed gains (nominal `B`; target ≤ 2 µs);
//! - `unconstrained_scheduled`: the same with the scheduled `B(u(k−1))` (rebuilds `H`, `F` and
//!   the gains whenever `u(k−1)` changes);
//! - `clarabel`, `osqp`: the QP laws as the session runs them (scheduled `B`), over all steps
//!   (the shortcut included) and over the steps at which a bound binds over the horizon
//!   (`*_qp_only`; the "Clarabel median ≤ 1 ms" target). The Clarabel law first tries the
//!   previous step's active set (an exact KKT point, or on to the interior-point solve);
//! - `daqp`, `daqp_qp_only`, `daqp_fixed_qp_only`: the DAQP law (dual active set, hot-started
//!   from the shifted working set), scheduled `B` and fixed `H`;
//! - `clarabel_ipm_qp_only`: the Clarabel law without that stage (an interior-point solve at
//!   every QP step: Clarabel itself);
//! - `clarabel_fixed_qp_only`, `clarabel_ipm_fixed_qp_only`, `osqp_fixed_qp_only`: the QP laws
//!   with the nominal `B` (fixed `H`);
//! - `clarabel_fresh_default_qp_only`: a fresh Clarabel with its default settings on each
//!   recorded box QP (what a solver without kept state pays);
//! - `schedule_rebuild`: the schedule's rebuild alone for the recorded steps' `u(k−1)` (rescaled
//!   `H`, `F`, one Cholesky factorisation and the gains);
//! - `qp_horizon`: the cost against N ∈ {10, 25, 50, 100, 200} (nominal `B`; the first 12 s of
//!   the aggressive run, recorded at each N).
//!
//! `cargo bench -p ltrmpc-benches --bench qp` (add `--features osqp` for OSQP). Besides the
//! Criterion estimates (means over the replayed sequence) it prints medians and p99 of
//! individually timed steps and Clarabel's own reported solve times.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use ltrmpc::mpc::{
    ClarabelLaw, ClarabelSettings, ConstrainedQp, DaqpLaw, DaqpSettings, Law, UnconstrainedLaw,
};
use ltrmpc::qp_sequence::LoopStep;
use ltrmpc::qp_sequence::{QpSequence, QpStep, StepMethod};
use ltrmpc::session::Prepared;
use ltrmpc_benches::{
    percentile, quadrotor_controller, quadrotor_params, record, replay_step, solver_steps,
    timed_steps,
};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

/// The QP data of a controller: as the session has it (scheduled `B` if the plant has tables) and
/// with the nominal `B`.
fn qps(ctrl: &Arc<ltrmpc::tuning::TunedController>) -> (ConstrainedQp, ConstrainedQp) {
    let prep = Prepared::new(Arc::clone(ctrl)).expect("prepared");
    let scheduled = prep.qp().clone();
    let fixed = scheduled.clone().without_schedule().expect("nominal B");
    (scheduled, fixed)
}

fn clarabel(qp: &ConstrainedQp) -> ClarabelLaw {
    ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).expect("law")
}

fn daqp(qp: &ConstrainedQp) -> DaqpLaw {
    DaqpLaw::new(qp.clone(), DaqpSettings::default()).expect("law")
}

/// The DAQP law without the per-input split: every scheduled step rebuilds `H(D)` and calls DAQP.
fn daqp_rebuild(qp: &ConstrainedQp) -> DaqpLaw {
    let settings = DaqpSettings {
        split: false,
        ..DaqpSettings::default()
    };
    DaqpLaw::new(qp.clone(), settings).expect("law")
}

/// The Clarabel law without its warm active-set stage: an interior-point solve at every QP step.
fn clarabel_ipm(qp: &ConstrainedQp) -> ClarabelLaw {
    ClarabelLaw::new(qp.clone(), ClarabelSettings::ipm_only()).expect("law")
}

/// Replay `steps` once through a fresh default Clarabel law; how many answers came from the warm
/// active-set stage.
fn warm_hits(qp: &ConstrainedQp, steps: &[LoopStep]) -> usize {
    let mut law = clarabel(qp);
    let mut u = vec![0.0; qp.ninputs()];
    steps
        .iter()
        .filter(|s| {
            law.step(&s.x, &s.u_prev, &s.reference, &mut u)
                .expect("step");
            law.last_solve().is_some_and(|l| l.active_set_warm)
        })
        .count()
}

#[cfg(feature = "osqp")]
fn osqp(qp: &ConstrainedQp) -> ltrmpc::mpc::OsqpLaw {
    ltrmpc::mpc::OsqpLaw::new(qp.clone(), ltrmpc::mpc::OsqpSettings::default()).expect("law")
}

/// A recorded box QP `min ½wᵀHw + qᵀw`, `lo ≤ w ≤ hi`, in Clarabel's form (`[I; −I] w + s = b`).
struct FreshProblem {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

fn fresh_problems(seq: &QpSequence) -> Vec<FreshProblem> {
    let n = seq.n_vars;
    let colptr: Vec<usize> = (0..=n).map(|j| 2 * j).collect();
    let rowval: Vec<usize> = (0..n).flat_map(|j| [j, j + n]).collect();
    let nzval: Vec<f64> = (0..n).flat_map(|_| [1.0, -1.0]).collect();
    let a = CscMatrix::new(2 * n, n, colptr, rowval, nzval);
    seq.steps
        .iter()
        .filter(|s| s.method == StepMethod::Solver)
        .map(|s: &QpStep| {
            let h = &seq.hessians[s.hessian];
            FreshProblem {
                p: CscMatrix::new(n, n, h.colptr.clone(), h.rowval.clone(), h.nzval.clone()),
                a: a.clone(),
                q: s.q.clone(),
                b: s.upper
                    .iter()
                    .copied()
                    .chain(s.lower.iter().map(|v| -v))
                    .collect(),
            }
        })
        .collect()
}

fn fresh_solve(fp: &FreshProblem) {
    let n = fp.q.len();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("settings");
    let mut s = DefaultSolver::new(
        &fp.p,
        &fp.q,
        &fp.a,
        &fp.b,
        &[SupportedConeT::NonnegativeConeT(2 * n)],
        settings,
    )
    .expect("solver");
    s.solve();
    black_box(&s.solution.x);
}

fn summary(what: &str, t: &[f64]) {
    println!(
        "  {what:<34} median {:>8.2} µs  p99 {:>8.2} µs  ({} steps timed)",
        percentile(t, 0.5),
        percentile(t, 0.99),
        t.len()
    );
}

fn group_config(g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>) {
    g.sample_size(10)
        .measurement_time(Duration::from_millis(1500))
        .warm_up_time(Duration::from_millis(300));
}

fn bench_law<L: Law>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    law: &mut L,
    steps: &[LoopStep],
) {
    if steps.is_empty() {
        println!("  {name}: no steps to replay (skipped)");
        return;
    }
    let mut u = vec![0.0; law.qp().ninputs()];
    let mut k = 0;
    g.bench_function(name, |b| b.iter(|| replay_step(law, steps, &mut k, &mut u)));
}

fn quadrotor_n50(c: &mut Criterion) {
    let ctrl = quadrotor_controller(50, true);
    let (sched, fixed) = qps(&ctrl);
    for (name, aggressive) in [("normal", false), ("aggressive", true)] {
        let rec = record(&ctrl, &quadrotor_params(aggressive), name);
        let all = &rec.steps;
        let qp_only = solver_steps(&rec);
        let seq = &rec.sequence;
        let own: Vec<f64> = seq.steps.iter().filter_map(|s| s.solver_time_us).collect();
        println!(
            "quadrotor {name} run, N = 50: {} steps, {} needed the QP solver, {} with a bound \
             active over the horizon, {} distinct H",
            all.len(),
            qp_only.len(),
            seq.steps.iter().filter(|s| s.active > 0).count(),
            seq.hessians.len()
        );
        let mut g = c.benchmark_group(format!("qp_step_n50_{name}"));
        group_config(&mut g);
        let mut unc = UnconstrainedLaw::new(fixed.clone(), true);
        let mut unc_s = UnconstrainedLaw::new(sched.clone(), true);
        let mut clar = clarabel(&sched);
        let mut clar_f = clarabel(&fixed);
        let mut ipm = clarabel_ipm(&sched);
        let mut ipm_f = clarabel_ipm(&fixed);
        let (mut dq, mut dq_f) = (daqp(&sched), daqp(&fixed));
        let mut dq_r = daqp_rebuild(&sched);
        bench_law(&mut g, "unconstrained", &mut unc, all);
        bench_law(&mut g, "unconstrained_scheduled", &mut unc_s, all);
        bench_law(&mut g, "clarabel", &mut clar, all);
        bench_law(&mut g, "clarabel_qp_only", &mut clar, &qp_only);
        bench_law(&mut g, "clarabel_fixed_qp_only", &mut clar_f, &qp_only);
        bench_law(&mut g, "clarabel_ipm_qp_only", &mut ipm, &qp_only);
        bench_law(&mut g, "clarabel_ipm_fixed_qp_only", &mut ipm_f, &qp_only);
        bench_law(&mut g, "daqp", &mut dq, all);
        bench_law(&mut g, "daqp_qp_only", &mut dq, &qp_only);
        bench_law(&mut g, "daqp_fixed_qp_only", &mut dq_f, &qp_only);
        bench_law(&mut g, "daqp_rebuild_qp_only", &mut dq_r, &qp_only);
        #[cfg(feature = "osqp")]
        let (mut osq, mut osq_f) = (osqp(&sched), osqp(&fixed));
        #[cfg(feature = "osqp")]
        {
            bench_law(&mut g, "osqp", &mut osq, all);
            bench_law(&mut g, "osqp_qp_only", &mut osq, &qp_only);
            bench_law(&mut g, "osqp_fixed_qp_only", &mut osq_f, &qp_only);
        }
        if aggressive {
            // the schedule's rebuild alone: rescale H, F and factor H(D), for the gain factors
            // of the recorded steps in turn
            let schedule = sched
                .schedule()
                .expect("the quadrotor schedules B(u)")
                .clone();
            let factors: Vec<Vec<f64>> = all
                .iter()
                .map(|s| {
                    let mut f = vec![0.0; s.u_prev.len()];
                    schedule.factors(&s.u_prev, &mut f).expect("factors");
                    f
                })
                .collect();
            let mut qp = sched.clone();
            let mut k = 0;
            g.bench_function("schedule_rebuild", |b| {
                b.iter(|| {
                    k = (k + 1) % factors.len();
                    qp.rebuild_for(&factors[k]).expect("rebuild");
                })
            });
        }
        let fresh = fresh_problems(seq);
        if aggressive && !fresh.is_empty() {
            let mut k = 0;
            g.bench_function("clarabel_fresh_default_qp_only", |b| {
                b.iter_batched(
                    || {
                        k += 1;
                        k % fresh.len()
                    },
                    |i| fresh_solve(&fresh[i]),
                    BatchSize::SmallInput,
                )
            });
        }
        g.finish();
        println!("per-step times, quadrotor {name} run, N = 50 (individually timed, 2 passes):");
        summary(
            "unconstrained (fixed gains)",
            &timed_steps(&mut unc, all, 2),
        );
        summary(
            "unconstrained (scheduled B)",
            &timed_steps(&mut unc_s, all, 2),
        );
        summary("clarabel, all steps", &timed_steps(&mut clar, all, 2));
        summary("daqp, all steps", &timed_steps(&mut dq, all, 2));
        if !qp_only.is_empty() {
            println!(
                "  warm active-set answers: {} of {} QP steps (scheduled B), {} (fixed H)",
                warm_hits(&sched, &qp_only),
                qp_only.len(),
                warm_hits(&fixed, &qp_only)
            );
            summary("clarabel, QP steps", &timed_steps(&mut clar, &qp_only, 2));
            summary(
                "clarabel fixed H, QP steps",
                &timed_steps(&mut clar_f, &qp_only, 2),
            );
            summary(
                "clarabel IPM only, QP steps",
                &timed_steps(&mut ipm, &qp_only, 2),
            );
            summary(
                "clarabel IPM only fixed H, QP steps",
                &timed_steps(&mut ipm_f, &qp_only, 2),
            );
            summary("clarabel own solve_time (in the loop)", &own);
            summary("daqp, QP steps", &timed_steps(&mut dq, &qp_only, 2));
            summary(
                "daqp without the split, QP steps",
                &timed_steps(&mut dq_r, &qp_only, 2),
            );
            summary(
                "daqp fixed H, QP steps",
                &timed_steps(&mut dq_f, &qp_only, 2),
            );
        }
        #[cfg(feature = "osqp")]
        {
            summary("osqp, all steps", &timed_steps(&mut osq, all, 2));
            if !qp_only.is_empty() {
                summary("osqp, QP steps", &timed_steps(&mut osq, &qp_only, 2));
                summary(
                    "osqp fixed H, QP steps",
                    &timed_steps(&mut osq_f, &qp_only, 2),
                );
            }
        }
    }
}

/// Duration of the recorded run of the horizon sweep, s.
const SWEEP_DURATION_S: f64 = 12.0;

fn horizons(c: &mut Criterion) {
    let mut g = c.benchmark_group("qp_horizon");
    group_config(&mut g);
    // the first 12 s of the aggressive run (its first two moves, 201 steps): enough QP steps at
    // every N while keeping the recording at N = 200 short
    let mut params = quadrotor_params(true);
    params.duration = Some(SWEEP_DURATION_S);
    for n_h in [10, 25, 50, 100, 200] {
        let ctrl = quadrotor_controller(n_h, false);
        let rec = record(&ctrl, &params, "horizon sweep");
        let qp_only = solver_steps(&rec);
        let (_, fixed) = qps(&ctrl);
        let mut unc = UnconstrainedLaw::new(fixed.clone(), true);
        let mut clar = clarabel(&fixed);
        let mut ipm = clarabel_ipm(&fixed);
        bench_law(
            &mut g,
            &format!("unconstrained/N{n_h}"),
            &mut unc,
            &rec.steps,
        );
        bench_law(
            &mut g,
            &format!("clarabel_qp_only/N{n_h}"),
            &mut clar,
            &qp_only,
        );
        bench_law(
            &mut g,
            &format!("clarabel_ipm_qp_only/N{n_h}"),
            &mut ipm,
            &qp_only,
        );
        #[cfg(feature = "osqp")]
        let mut osq = osqp(&fixed);
        #[cfg(feature = "osqp")]
        bench_law(&mut g, &format!("osqp_qp_only/N{n_h}"), &mut osq, &qp_only);
        println!(
            "N = {n_h} ({} variables): {} QP steps of {}",
            n_h * 2,
            qp_only.len(),
            rec.steps.len()
        );
        summary("unconstrained", &timed_steps(&mut unc, &rec.steps, 1));
        summary("clarabel, QP steps", &timed_steps(&mut clar, &qp_only, 1));
        summary(
            "clarabel IPM only, QP steps",
            &timed_steps(&mut ipm, &qp_only, 1),
        );
        #[cfg(feature = "osqp")]
        summary("osqp, QP steps", &timed_steps(&mut osq, &qp_only, 1));
    }
    g.finish();
}

/// The per-input split route against N (docs/method.md §9.2): the scheduled `B(u(k−1))`, the DAQP
/// law with the split (the default) and without it, on the QP steps of the same 12 s.
fn horizons_scheduled(c: &mut Criterion) {
    let mut g = c.benchmark_group("qp_horizon_scheduled");
    group_config(&mut g);
    let mut params = quadrotor_params(true);
    params.duration = Some(SWEEP_DURATION_S);
    for n_h in [10, 25, 50, 100, 200] {
        let ctrl = quadrotor_controller(n_h, true);
        let rec = record(&ctrl, &params, "horizon sweep, scheduled");
        let qp_only = solver_steps(&rec);
        let (sched, _) = qps(&ctrl);
        let (mut split, mut rebuild) = (daqp(&sched), daqp_rebuild(&sched));
        bench_law(
            &mut g,
            &format!("daqp_qp_only/N{n_h}"),
            &mut split,
            &qp_only,
        );
        bench_law(
            &mut g,
            &format!("daqp_rebuild_qp_only/N{n_h}"),
            &mut rebuild,
            &qp_only,
        );
        println!(
            "N = {n_h} ({} variables), scheduled B: {} QP steps of {}",
            n_h * 2,
            qp_only.len(),
            rec.steps.len()
        );
        summary(
            "daqp (split), QP steps",
            &timed_steps(&mut split, &qp_only, 2),
        );
        summary(
            "daqp without the split, QP steps",
            &timed_steps(&mut rebuild, &qp_only, 2),
        );
    }
    g.finish();
}

criterion_group!(benches, quadrotor_n50, horizons, horizons_scheduled);
criterion_main!(benches);
