//! Write the QP sequences the tracking study solves on the quadrotor (docs/quadrotor.md, illustrative
//! stand-in numbers; true plant, Clarabel in the loop, N = 50 unless `--horizon`) as
//! `ltrmpc-qp-sequence/1` files (`docs/qp-sequence.md`): `normal.json` and `aggressive.json`.
//!
//! `cargo run --release -p ltrmpc-benches --bin export-qp -- --out target/qp/`

use std::path::PathBuf;

use clap::Parser;
use ltrmpc::qp_sequence::StepMethod;
use ltrmpc_benches::{percentile, quadrotor_controller, quadrotor_params, record};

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
        let seq = &rec.sequence;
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
    }
    Ok(())
}
