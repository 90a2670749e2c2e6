//! `ltrmpc study tracking|prediction|ltr <controller_id>`: build a `StudyRequest` from flags, run
//! it with a progress bar on stderr, and write the report to a JSON file
//! (`{"kind", "elapsed_seconds", "warnings", "report"}`, `report` being the server's report JSON).

use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::{Args, Subcommand, ValueEnum};
use ltrmpc_proto::v1 as pb;

use crate::{Client, ClientError};

/// Errors of the `study` command.
#[derive(Debug, thiserror::Error)]
pub enum StudyCliError {
    /// The server or the connection failed.
    #[error("{0}")]
    Client(#[from] ClientError),
    /// The report's JSON does not parse.
    #[error("the server's report is not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// The output file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// A solver of the tracking study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SolverArg {
    /// The unconstrained least-squares law, unclipped (the naive baseline).
    #[value(alias = "unconstrained_ls", alias = "ls")]
    Unconstrained,
    /// The least-squares law clipped to the input and rate limits (the fair baseline).
    #[value(alias = "unconstrained_clipped", alias = "clipped")]
    Clipped,
    /// The Clarabel QP with the input bounds.
    #[value(alias = "clarabel_qp")]
    Clarabel,
    /// The OSQP QP (a server built with the `osqp` feature).
    #[value(alias = "osqp_qp")]
    Osqp,
    /// The DAQP QP (dual active set, hot-started).
    #[value(alias = "daqp_qp")]
    Daqp,
}

impl SolverArg {
    fn to_pb(self) -> pb::Solver {
        match self {
            SolverArg::Unconstrained => pb::Solver::UnconstrainedLs,
            SolverArg::Clipped => pb::Solver::UnconstrainedClipped,
            SolverArg::Clarabel => pb::Solver::ClarabelQp,
            SolverArg::Osqp => pb::Solver::OsqpQp,
            SolverArg::Daqp => pb::Solver::DaqpQp,
        }
    }
}

/// The MPC form of the ltr study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormulationArg {
    /// Output tracking (Δu cost).
    Tracking,
    /// Regulator.
    Regulator,
}

/// The plant and reference flags shared by the tracking and prediction studies.
#[derive(Debug, Clone, Args)]
pub struct PlantArgs {
    /// The stored controller.
    pub controller_id: String,
    /// Follow the aggressive quadrotor square (the ±1 bounds bind) instead of the normal one.
    #[arg(long)]
    pub aggressive: bool,
    /// Simulate the controller's own plant without mismatch or noise instead of the docs/quadrotor.md
    /// true plant.
    #[arg(long)]
    pub nominal: bool,
    /// Simulated duration, s (default: the reference's).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Rerun the study with the true plant's noise from this many seeds (its own seed and the
    /// next ones) and report each figure's mean and 95 % interval (default: one run).
    #[arg(long, default_value_t = 0)]
    pub seeds: u32,
    /// Output file (default: ./ltrmpc-out/<kind>.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl PlantArgs {
    fn truth(&self) -> Option<pb::TruePlant> {
        self.nominal.then(|| pb::TruePlant {
            nominal: true,
            ..Default::default()
        })
    }

    fn reference(&self) -> Option<pb::Reference> {
        Some(pb::Reference {
            kind: Some(pb::reference::Kind::Quadrotor(
                pb::reference::QuadrotorPreset {
                    aggressive: self.aggressive,
                },
            )),
        })
    }
}

/// The studies.
#[derive(Debug, Clone, Subcommand)]
pub enum StudyCommand {
    /// Closed-loop tracking of the true plant along the quadrotor square, one run per solver.
    Tracking {
        #[command(flatten)]
        plant: PlantArgs,
        /// Solvers compared, comma-separated: unconstrained, clipped, clarabel, osqp (default:
        /// unconstrained,clarabel).
        #[arg(long, value_delimiter = ',')]
        solvers: Vec<SolverArg>,
        /// Hold r(k) instead of feeding the N-sample preview.
        #[arg(long)]
        hold: bool,
        /// Settling band as a fraction of each move (default 0.02).
        #[arg(long, allow_negative_numbers = true)]
        settling_band: Option<f64>,
    },
    /// Open-loop output prediction per observer design (the paper's Fig. 3).
    Prediction {
        #[command(flatten)]
        plant: PlantArgs,
        /// Designs, comma-separated: inverse, input_disturbance, static, kalman_nominal,
        /// kalman_output_integrators, kalman_input_integrators (default: all).
        #[arg(long, value_delimiter = ',')]
        designs: Vec<String>,
        /// The driving controller's design (default: input_disturbance).
        #[arg(long)]
        driver: Option<String>,
        /// Prediction horizons, s, comma-separated (default: 0.6,1.5,3).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        horizons: Vec<f64>,
        /// Instants before this time are not scored, s (default 5).
        #[arg(long, allow_negative_numbers = true)]
        warmup: Option<f64>,
        /// Example traces per design (default 4).
        #[arg(long)]
        traces: Option<u32>,
    },
    /// Loop-transfer recovery versus ρ.
    Ltr {
        /// The stored controller.
        controller_id: String,
        /// The input weights ρ, comma-separated.
        #[arg(
            long,
            value_delimiter = ',',
            required = true,
            allow_negative_numbers = true
        )]
        rho: Vec<f64>,
        /// The MPC form (default: the controller's).
        #[arg(long)]
        formulation: Option<FormulationArg>,
        /// Output file (default: ./ltrmpc-out/ltr.json).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

impl StudyCommand {
    /// `tracking`, `prediction` or `ltr`.
    pub fn kind(&self) -> &'static str {
        match self {
            StudyCommand::Tracking { .. } => "tracking",
            StudyCommand::Prediction { .. } => "prediction",
            StudyCommand::Ltr { .. } => "ltr",
        }
    }

    /// The output file: `--out`, or `./ltrmpc-out/<kind>.json`.
    pub fn out_path(&self) -> PathBuf {
        let out = match self {
            StudyCommand::Tracking { plant, .. } | StudyCommand::Prediction { plant, .. } => {
                plant.out.clone()
            }
            StudyCommand::Ltr { out, .. } => out.clone(),
        };
        out.unwrap_or_else(|| Path::new("ltrmpc-out").join(format!("{}.json", self.kind())))
    }

    /// The `StudyRequest` of these flags.
    pub fn request(&self) -> pb::StudyRequest {
        use pb::study_request::Kind;
        match self {
            StudyCommand::Tracking {
                plant,
                solvers,
                hold,
                settling_band,
            } => pb::StudyRequest {
                controller_id: plant.controller_id.clone(),
                kind: Some(Kind::Tracking(pb::TrackingStudy {
                    truth: plant.truth(),
                    reference: plant.reference(),
                    solvers: solvers.iter().map(|s| s.to_pb() as i32).collect(),
                    duration: plant.duration,
                    preview: Some(!hold),
                    settling_band: *settling_band,
                    seed_count: plant.seeds,
                    seeds: Vec::new(),
                })),
            },
            StudyCommand::Prediction {
                plant,
                designs,
                driver,
                horizons,
                warmup,
                traces,
            } => pb::StudyRequest {
                controller_id: plant.controller_id.clone(),
                kind: Some(Kind::Prediction(pb::PredictionStudy {
                    truth: plant.truth(),
                    reference: plant.reference(),
                    designs: designs.clone(),
                    driver: driver.clone().unwrap_or_default(),
                    horizons: horizons.clone(),
                    duration: plant.duration,
                    warmup: *warmup,
                    kalman_disturbance_time: None,
                    schedule_input_gain: None,
                    traces: *traces,
                    seed_count: plant.seeds,
                    seeds: Vec::new(),
                })),
            },
            StudyCommand::Ltr {
                controller_id,
                rho,
                formulation,
                ..
            } => pb::StudyRequest {
                controller_id: controller_id.clone(),
                kind: Some(Kind::Ltr(pb::LtrStudy {
                    rho: rho.clone(),
                    formulation: match formulation {
                        None => pb::Formulation::Unspecified,
                        Some(FormulationArg::Tracking) => pb::Formulation::Tracking,
                        Some(FormulationArg::Regulator) => pb::Formulation::Regulator,
                    } as i32,
                })),
            },
        }
    }
}

/// The file written: the report's kind, time, warnings and the parsed report JSON.
pub fn output_document(report: &pb::StudyReport) -> Result<serde_json::Value, serde_json::Error> {
    let parsed: serde_json::Value = serde_json::from_str(&report.report_json)?;
    Ok(serde_json::json!({
        "kind": report.kind,
        "elapsed_seconds": report.elapsed_seconds,
        "warnings": report.warnings,
        "report": parsed,
    }))
}

/// Headline lines of a report (printed after the study).
pub fn summary_lines(report: &pb::StudyReport) -> Vec<String> {
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.4e}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut lines = Vec::new();
    for r in &report.tracking_runs {
        let name = pb::Solver::try_from(r.solver)
            .map(|s| s.as_str_name())
            .unwrap_or("?");
        lines.push(format!(
            "{name}: rmse [{}], max error [{}], saturated [{}], solve p50 {:.1} µs, p99 {:.1} µs, \
             {} fallbacks",
            fmt(&r.rmse),
            fmt(&r.max_error),
            fmt(&r.saturated_fraction),
            r.solve_time_p50_us,
            r.solve_time_p99_us,
            r.fallback_steps
        ));
        if !r.output_violation_max.is_empty() || !r.rate_excess_commanded_max.is_empty() {
            let counts = r
                .output_violation_samples
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ");
            lines.push(format!(
                "  limits: output violation max [{}] (samples [{counts}]), rate excess commanded \
                 [{}], applied [{}], slack max {:.4e}, mean {:.4e}",
                fmt(&r.output_violation_max),
                fmt(&r.rate_excess_commanded_max),
                fmt(&r.rate_excess_applied_max),
                r.slack_max,
                r.slack_mean
            ));
        }
    }
    for d in &report.prediction_designs {
        if d.skipped.is_empty() {
            lines.push(format!(
                "{}: position rmse per horizon [{}]",
                d.design,
                fmt(&d.position_rmse)
            ));
        } else {
            lines.push(format!("{}: skipped ({})", d.design, d.skipped));
        }
    }
    for p in &report.ltr_points {
        lines.push(format!(
            "ρ = {:e}: ltr_error {:.4e}, loop_error {:.4e}",
            p.rho, p.ltr_error, p.loop_error
        ));
    }
    for w in &report.warnings {
        lines.push(format!("warning: {w}"));
    }
    lines
}

/// Run the study of `cmd` with a progress bar on stderr and write its report; returns the file.
pub async fn run(client: &mut Client, cmd: &StudyCommand) -> Result<PathBuf, StudyCliError> {
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] [{bar:40}] {percent:>3}% {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    bar.set_message(format!("{}: starting", cmd.kind()));
    let result = client
        .study_report(cmd.request(), |p| {
            bar.set_position((p.fraction.clamp(0.0, 1.0) * 1000.0) as u64);
            bar.set_message(p.stage.clone());
        })
        .await;
    bar.finish_and_clear();
    let report = result?;
    let doc = output_document(&report)?;
    let path = cmd.out_path();
    let write = |path: &Path| -> std::io::Result<()> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let text = serde_json::to_string(&doc).map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    };
    write(&path).map_err(|source| StudyCliError::Write {
        path: path.clone(),
        source,
    })?;
    for line in summary_lines(&report) {
        println!("{line}");
    }
    println!(
        "{} study done in {:.2} s: {}",
        report.kind,
        report.elapsed_seconds,
        path.display()
    );
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        cmd: StudyCommand,
    }

    fn parse(args: &[&str]) -> StudyCommand {
        Cli::try_parse_from(std::iter::once("study").chain(args.iter().copied()))
            .expect("parses")
            .cmd
    }

    #[test]
    fn tracking_flags_make_the_request() {
        let c = parse(&[
            "tracking",
            "abc",
            "--aggressive",
            "--solvers",
            "unconstrained,clarabel_qp",
            "--duration",
            "12.5",
        ]);
        assert_eq!(c.out_path(), Path::new("ltrmpc-out/tracking.json"));
        let req = c.request();
        assert_eq!(req.controller_id, "abc");
        let Some(pb::study_request::Kind::Tracking(t)) = req.kind else {
            panic!("tracking")
        };
        assert_eq!(
            t.solvers,
            vec![
                pb::Solver::UnconstrainedLs as i32,
                pb::Solver::ClarabelQp as i32
            ]
        );
        assert_eq!(t.duration, Some(12.5));
        assert_eq!(t.preview, Some(true));
        assert!(t.truth.is_none());
        match t.reference.and_then(|r| r.kind) {
            Some(pb::reference::Kind::Quadrotor(q)) => assert!(q.aggressive),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ltr_needs_rho_and_takes_the_out_file() {
        assert!(Cli::try_parse_from(["study", "ltr", "abc"]).is_err());
        let c = parse(&["ltr", "abc", "--rho", "1e-1,1e-3", "--out", "x/y.json"]);
        assert_eq!(c.out_path(), Path::new("x/y.json"));
        let Some(pb::study_request::Kind::Ltr(l)) = c.request().kind else {
            panic!("ltr")
        };
        assert_eq!(l.rho, vec![0.1, 1e-3]);
        assert_eq!(l.formulation, pb::Formulation::Unspecified as i32);
    }

    #[test]
    fn the_document_embeds_the_parsed_report() {
        let rep = pb::StudyReport {
            kind: "ltr".into(),
            report_json: r#"{"formulation":"Tracking","points":[]}"#.into(),
            elapsed_seconds: 1.5,
            warnings: vec!["w".into()],
            ..Default::default()
        };
        let doc = output_document(&rep).expect("valid");
        assert_eq!(doc["kind"], "ltr");
        assert_eq!(doc["report"]["formulation"], "Tracking");
        assert_eq!(doc["warnings"][0], "w");
        let bad = pb::StudyReport {
            report_json: "{".into(),
            ..rep
        };
        assert!(output_document(&bad).is_err());
    }
}
