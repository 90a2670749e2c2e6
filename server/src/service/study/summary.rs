//! The report of a study: the library's study run on a [`StudyJob`], the gRPC status of its
//! failure, and the report assembled from the JSON and the typed headline summaries.

use std::sync::Arc;

use ltrmpc_proto::v1 as pb;
use tonic::Status;

use super::StudyJob;
use crate::service::convert::invalid;
use ltrmpc::error::FieldError;
use ltrmpc::session::SolverKind;
use ltrmpc::study::{
    self, DesignSeeds, LtrReport, PredictionReport, RunSeeds, SeedInterval, StudyError,
    TrackingReport,
};

impl StudyJob {
    /// Run the study and build its report (without `elapsed_seconds`); `max_report_bytes` bounds
    /// the JSON.
    pub fn run(
        &self,
        progress: study::Progress<'_>,
        max_report_bytes: usize,
    ) -> Result<pb::StudyReport, Status> {
        let kind = self.kind();
        let fail = |e: StudyError| study_status(kind, e);
        let (json, mut report) = match self {
            StudyJob::Tracking { ctrl, params } => {
                let rep = study::tracking(Arc::clone(ctrl), params, progress).map_err(fail)?;
                (to_json(&rep)?, tracking_summary(&rep, &params.solvers))
            }
            StudyJob::Prediction { ctrl, params } => {
                let rep =
                    study::prediction(&ctrl.plant, &ctrl.spec, params, progress).map_err(fail)?;
                (to_json(&rep)?, prediction_summary(&rep))
            }
            StudyJob::Ltr { ctrl, params } => {
                let rep = study::ltr(&ctrl.plant, &ctrl.spec, params, progress).map_err(fail)?;
                (to_json(&rep)?, ltr_summary(&rep))
            }
        };
        if json.len() > max_report_bytes {
            return Err(Status::resource_exhausted(format!(
                "{kind}: the report is {} bytes, over the report limit of {max_report_bytes} bytes; \
                 shorten the study",
                json.len()
            )));
        }
        report.kind = kind.into();
        report.report_json = json;
        Ok(report)
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<String, Status> {
    serde_json::to_string(v).map_err(|e| {
        tracing::error!(error = %e, "study report does not serialise");
        Status::internal(format!("the study report does not serialise: {e}"))
    })
}

/// The gRPC status of a failed study of `kind` (not for [`StudyError::Cancelled`], which the
/// runner handles).
pub(super) fn study_status(kind: &str, e: StudyError) -> Status {
    match e {
        StudyError::Invalid(FieldError { field, reason }) => {
            if field.starts_with("spec.") || field.starts_with("controller.") {
                // About the stored controller, not a request field.
                Status::failed_precondition(format!(
                    "{kind}: the stored controller's {field}: {reason}"
                ))
            } else {
                let field = match (kind, field.strip_prefix("rhos")) {
                    ("ltr", Some(rest)) => format!("rho{rest}"),
                    _ => field,
                };
                invalid(&format!("{kind}.{field}"), reason)
            }
        }
        StudyError::Cancelled => Status::cancelled(format!("{kind}: the study was cancelled")),
        e @ StudyError::Tuning { .. } if e.is_invalid_argument() => {
            Status::invalid_argument(format!("{kind}: {e}"))
        }
        e => Status::failed_precondition(format!("{kind}: {e}")),
    }
}

fn tracking_summary(rep: &TrackingReport, solvers: &[SolverKind]) -> pb::StudyReport {
    let tracking_runs = rep
        .runs
        .iter()
        .zip(solvers)
        .enumerate()
        .map(|(ri, (run, &s))| pb::TrackingRunSummary {
            solver: solver_pb(s) as i32,
            rmse: run.outputs.iter().map(|o| o.rmse).collect(),
            max_error: run.outputs.iter().map(|o| o.max_error).collect(),
            saturated_fraction: run.inputs.iter().map(|i| i.saturated_fraction).collect(),
            solve_time_p50_us: run.solve_time.p50,
            solve_time_p99_us: run.solve_time.p99,
            fallback_steps: run.status.fallback,
            output_violation_max: run.limits.as_ref().map_or_else(Vec::new, |l| {
                l.outputs.iter().map(|o| o.max_violation).collect()
            }),
            output_violation_samples: run.limits.as_ref().map_or_else(Vec::new, |l| {
                l.outputs.iter().map(|o| o.violating_samples).collect()
            }),
            rate_excess_commanded_max: run.limits.as_ref().map_or_else(Vec::new, |l| {
                l.rates.iter().map(|r| r.max_excess_commanded).collect()
            }),
            rate_excess_applied_max: run.limits.as_ref().map_or_else(Vec::new, |l| {
                l.rates.iter().map(|r| r.max_excess_applied).collect()
            }),
            slack_max: run.limits.as_ref().map_or(0.0, |l| l.largest_slack),
            slack_mean: run.limits.as_ref().map_or(0.0, |l| l.mean_slack),
            ..seed_figures(rep.seeds.as_ref().and_then(|s| s.runs.get(ri)))
        })
        .collect();
    pb::StudyReport {
        warnings: rep.warnings.clone(),
        tracking_runs,
        ..Default::default()
    }
}

fn prediction_summary(rep: &PredictionReport) -> pb::StudyReport {
    let warnings = rep
        .designs
        .iter()
        .filter_map(|d| {
            d.skipped
                .as_ref()
                .map(|r| format!("design {} skipped: {r}", d.design))
        })
        .collect();
    let prediction_designs = rep
        .designs
        .iter()
        .enumerate()
        .map(|(di, d)| pb::PredictionDesignSummary {
            design: d.design.clone(),
            skipped: d.skipped.clone().unwrap_or_default(),
            position_rmse: d.position_rmse.clone(),
            position_rmse_seeds: seed_design(rep, di, |s| &s.position_rmse),
            advantage: seed_design(rep, di, |s| &s.advantage),
        })
        .collect();
    pb::StudyReport {
        warnings,
        prediction_designs,
        ..Default::default()
    }
}

/// A figure over the seeds in the proto form.
fn interval_pb(iv: &SeedInterval) -> pb::SeedInterval {
    pb::SeedInterval {
        values: iv.values.clone(),
        mean: iv.mean,
        low: iv.low,
        high: iv.high,
    }
}

/// The seed figures of one tracking run (none with one seed).
fn seed_figures(run: Option<&RunSeeds>) -> pb::TrackingRunSummary {
    let all = |v: &[SeedInterval]| v.iter().map(interval_pb).collect();
    match run {
        None => pb::TrackingRunSummary::default(),
        Some(r) => pb::TrackingRunSummary {
            rmse_seeds: all(&r.rmse),
            max_error_seeds: all(&r.max_error),
            rmse_advantage: all(&r.rmse_advantage),
            max_error_advantage: all(&r.max_error_advantage),
            ..Default::default()
        },
    }
}

/// One figure of design `di` over the seeds (empty with one seed).
fn seed_design(
    rep: &PredictionReport,
    di: usize,
    figure: fn(&DesignSeeds) -> &Vec<SeedInterval>,
) -> Vec<pb::SeedInterval> {
    rep.seeds
        .as_ref()
        .and_then(|s| s.designs.get(di))
        .map_or_else(Vec::new, |d| figure(d).iter().map(interval_pb).collect())
}

fn ltr_summary(rep: &LtrReport) -> pb::StudyReport {
    let warnings = rep
        .points
        .iter()
        .flat_map(|p| {
            p.warnings
                .iter()
                .map(move |w| format!("ρ = {:e}: {w}", p.rho))
        })
        .collect();
    let ltr_points = rep
        .points
        .iter()
        .map(|p| {
            let r = p.recovery.as_ref();
            let bound = r.and_then(|r| r.structural_bound);
            let block = r.and_then(|r| r.controlled_block_error);
            pb::LtrPointSummary {
                rho: p.rho,
                ltr_error: p.ltr_error,
                loop_error: p.loop_error,
                structural_bound: bound.map_or(0.0, |b| b.value),
                controlled_block_error: block.map_or(0.0, |b| b.value),
                input_sensitivity_peak: r.map_or(0.0, |r| r.input_sensitivity_peak.value),
                input_disk_gain_margin: r.map_or(0.0, |r| r.input_disk_margin.gain_margin),
                input_disk_phase_margin_deg: r
                    .map_or(0.0, |r| r.input_disk_margin.phase_margin_deg),
                input_complementary_peak: r.map_or(0.0, |r| r.input_complementary_peak.value),
                ltr_error_omega: r.map_or(0.0, |r| r.ltr_error.omega),
                structural_bound_omega: bound.map_or(0.0, |b| b.omega),
                controlled_block_error_omega: block.map_or(0.0, |b| b.omega),
                input_sensitivity_peak_omega: r.map_or(0.0, |r| r.input_sensitivity_peak.omega),
                input_disk_margin_omega: r.map_or(0.0, |r| r.input_disk_margin_omega),
            }
        })
        .collect();
    pb::StudyReport {
        warnings,
        ltr_points,
        ..Default::default()
    }
}

fn solver_pb(s: SolverKind) -> pb::Solver {
    match s {
        SolverKind::UnconstrainedLs => pb::Solver::UnconstrainedLs,
        SolverKind::ClarabelQp => pb::Solver::ClarabelQp,
        SolverKind::OsqpQp => pb::Solver::OsqpQp,
        SolverKind::UnconstrainedClipped => pb::Solver::UnconstrainedClipped,
        SolverKind::DaqpQp => pb::Solver::DaqpQp,
    }
}
