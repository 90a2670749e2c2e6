//! Write the QP sequences the tracking study solves on the quadrotor (docs/quadrotor.md, illustrative
//! stand-in numbers; true plant, Clarabel in the loop, N = 50 unless `--horizon`) as
//! `ltrmpc-qp-sequence/1` files (`docs/qp-sequence.md`): `normal.json` and `aggressive.json`.
//!
//! Each file also records every law's step time on its solver steps, replayed in order after the
//! run (`laws`: unconstrained, Clarabel, DAQP, DAQP without the per-input split, and OSQP with the
//! `osqp` feature).
//!
//! `cargo run --release -p ltrmpc-benches --bin export-qp -- --out target/qp/`

use std::path::PathBuf;

use clap::Parser;
use ltrmpc::mpc::{
    ClarabelLaw, ClarabelSettings, ConstrainedQp, DaqpLaw, DaqpSettings, Law, UnconstrainedLaw,
};
use ltrmpc::qp_sequence::{LawTiming, LoopStep, StepMethod};
use ltrmpc::session::Prepared;
use ltrmpc_benches::{percentile, quadrotor_controller, quadrotor_params, record, solver_steps};

/// Replay passes per law.
const PASSES: usize = 6;

/// Every law of the build on the solver steps of a recording (QP data as the session has them):
/// each law's per-step wall time over `steps` (replayed in order, `PASSES` times, the laws taking
/// turns pass by pass, so that a slow patch of the host falls on one pass of each rather than on
/// every pass of one) and its largest first-move difference from the recorded answers.
fn law_timings(qp: &ConstrainedQp, steps: &[LoopStep]) -> Vec<LawTiming> {
    #[cfg_attr(not(feature = "osqp"), allow(unused_mut))]
    let mut laws: Vec<(&str, Box<dyn Law>)> = vec![
        (
            "unconstrained",
            Box::new(UnconstrainedLaw::new(qp.clone(), false)),
        ),
        (
            "clarabel_qp",
            Box::new(ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).expect("law")),
        ),
        (
            "daqp_qp",
            Box::new(DaqpLaw::new(qp.clone(), DaqpSettings::default()).expect("law")),
        ),
        // without the per-input split: every scheduled step rebuilds H(D) and calls DAQP
        (
            "daqp_qp_rebuild",
            Box::new(
                DaqpLaw::new(
                    qp.clone(),
                    DaqpSettings {
                        split: false,
                        ..DaqpSettings::default()
                    },
                )
                .expect("law"),
            ),
        ),
    ];
    #[cfg(feature = "osqp")]
    laws.push((
        "osqp_qp",
        Box::new(
            ltrmpc::mpc::OsqpLaw::new(qp.clone(), ltrmpc::mpc::OsqpSettings::default())
                .expect("law"),
        ),
    ));
    let mut times = vec![Vec::with_capacity(PASSES * steps.len()); laws.len()];
    let mut diffs = vec![0f64; laws.len()];
    for _ in 0..PASSES {
        for ((_, law), (t, diff)) in laws.iter_mut().zip(times.iter_mut().zip(&mut diffs)) {
            let mut u = vec![0.0; law.qp().ninputs()];
            for s in steps {
                let start = std::time::Instant::now();
                law.step(&s.x, &s.u_prev, &s.reference, &mut u)
                    .expect("replayed step");
                t.push(start.elapsed().as_secs_f64() * 1e6);
                for (a, b) in u.iter().zip(&s.u) {
                    *diff = diff.max((a - b).abs());
                }
            }
        }
    }
    laws.iter()
        .zip(times.iter().zip(&diffs))
        .map(|((name, _), (t, &diff))| LawTiming {
            name: (*name).into(),
            steps: t.len(),
            median_us: percentile(t, 0.5),
            p99_us: percentile(t, 0.99),
            max_first_move_diff: diff,
        })
        .collect()
}

/// Export the quadrotor's QP sequences (normal and aggressive waypoint references).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// Output directory (created if missing).
    #[arg(long, default_value = "target/qp")]
    out: PathBuf,
    /// MPC horizon N.
    #[arg(long, default_value_t = 50)]
    horizon: usize,
    /// Drop the scheduled input gain (a fixed H for the whole run).
    #[arg(long)]
    no_schedule: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    if args.horizon == 0 || args.horizon > 400 {
        return Err(format!("--horizon must be in 1..=400, got {}", args.horizon).into());
    }
    std::fs::create_dir_all(&args.out)?;
    let ctrl = quadrotor_controller(args.horizon, !args.no_schedule);
    for (name, aggressive) in [("normal", false), ("aggressive", true)] {
        let what = format!(
            "quadrotor (docs/quadrotor.md stand-in numbers), {name} waypoint reference, true plant \
             (sim::quadrotor_truth), tracking study loop, Clarabel in the loop, N = {}, {}",
            args.horizon,
            if args.no_schedule {
                "nominal B (schedule dropped)"
            } else {
                "scheduled B(u(k-1))"
            }
        );
        let rec = record(&ctrl, &quadrotor_params(aggressive), &what);
        let mut seq = rec.sequence.clone();
        let qp = Prepared::new(ctrl.clone()).expect("prepared").qp().clone();
        // the steps qp_compare.py compares: the solver steps, or all when there are none
        let mut steps = solver_steps(&rec);
        if steps.is_empty() {
            steps = rec.steps.clone();
        }
        seq.laws = law_timings(&qp, &steps);
        let seq = &seq;
        let path = args.out.join(format!("{name}.json"));
        seq.write_json(&path)?;
        let solved: Vec<_> = seq
            .steps
            .iter()
            .filter(|s| s.method == StepMethod::Solver)
            .collect();
        let own: Vec<f64> = solved.iter().filter_map(|s| s.solver_time_us).collect();
        let wall: Vec<f64> = solved.iter().map(|s| s.step_time_us).collect();
        println!(
            "{}: {} steps, {} with the solver, {} distinct H, {:.1} MB; Clarabel's own time \
             median {:.0} µs, step wall time median {:.0} µs (solver steps)",
            path.display(),
            seq.steps.len(),
            solved.len(),
            seq.hessians.len(),
            std::fs::metadata(&path)?.len() as f64 / 1e6,
            percentile(&own, 0.5),
            percentile(&wall, 0.5)
        );
        for l in &seq.laws {
            println!(
                "  {:<14} median {:8.1} µs  p99 {:8.1} µs  max |u - recorded| {:.1e}",
                l.name, l.median_us, l.p99_us, l.max_first_move_diff
            );
        }
    }
    Ok(())
}
