//! The studies of the paper's experiment (docs/quadrotor.md, "What the reproduction shows"), without
//! gRPC: closed-loop `tracking` of a [`TruePlant`](crate::sim::TruePlant) per solver, open-loop output `prediction` per
//! observer design (Fig. 3), and the `ltr` sweep over ρ (Sec. 3.3).
//!
//! Every study takes a progress callback `progress(fraction, stage) -> bool`; returning `false`
//! cancels the study, which then returns [`StudyError::Cancelled`]. Reports are plain serde types
//! laid out for plotting: time series are per channel (`z[i][k]` = output i at sample k).
//!
//! The controller runs as a [`Session`](crate::session::Session): when the plant has input-gain tables it predicts and
//! observes with the scheduled `B(u(k−1))` (docs/method.md §4). The true plant applies its own gains
//! (docs/quadrotor.md: the table's shape with other levels), so the controller sees that mismatch like
//! any other.
//!
//! Files: `closed_loop` (one run of the loop through a session), `tracking`, `limits` (a run
//! against the controller's rate and output limits), `prediction`, `ltr`, `seeds` (the reruns
//! over noise seeds and their summary), `stats` (mean and 95 % t-interval over the seeds);
//! this module holds the shared errors, progress and request checks.

mod closed_loop;
mod limits;
mod ltr;
mod prediction;
mod seeds;
mod stats;
mod tracking;

use crate::error::FieldError;
use crate::reference::Reference;
use crate::session::SessionError;
use crate::session::SolverKind;
use crate::sim::{SimError, TruePlant};
use crate::tuning::{Plant, TuningError};

pub use limits::{excess, LimitMetrics, OutputLimitMetrics, RateLimitMetrics, LIMIT_TOL};
pub use ltr::{ltr, LtrParams, LtrPoint, LtrReport};
pub use prediction::{
    kalman_covariances, prediction, DesignPrediction, ObserverDesign, PredictionParams,
    PredictionReport, PredictionTrace,
};
pub use seeds::{
    consecutive_seeds, DesignSeeds, PredictionSeeds, RunSeeds, TrackingSeeds, MAX_SEEDS,
    PREDICTION_BASELINE,
};
pub use stats::{t975, SeedInterval};
pub use tracking::{
    tracking, InputMetrics, MoveMetrics, OutputMetrics, SolverRun, StatusCounts, TimeStats,
    TrackingParams, TrackingReport,
};

/// Errors of a study: a malformed request, a tuning that failed, or numerical trouble in a run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudyError {
    /// Malformed request: the field (e.g. `reference.waypoints.points[1][0]`) and why.
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// The progress callback asked to stop.
    #[error("the study was cancelled")]
    Cancelled,
    /// A controller of the study could not be tuned.
    #[error("tuning the {design} controller: {source}")]
    Tuning {
        /// Which design.
        design: String,
        /// The tuning error.
        source: TuningError,
    },
    /// A control step failed.
    #[error("{solver} at step {step}: {source}")]
    Session {
        /// Which solver.
        solver: String,
        /// Step index (0-based).
        step: usize,
        /// The session error.
        source: SessionError,
    },
    /// Numerical trouble (e.g. the closed loop diverged).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

impl StudyError {
    /// True when the request itself is malformed (INVALID_ARGUMENT).
    pub fn is_invalid_argument(&self) -> bool {
        match self {
            StudyError::Invalid(_) => true,
            StudyError::Tuning { source, .. } => source.is_invalid_argument(),
            _ => false,
        }
    }
}

pub(super) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> StudyError {
    StudyError::Invalid(FieldError::new(field, reason))
}

impl From<SimError> for StudyError {
    fn from(e: SimError) -> Self {
        match e {
            SimError::Invalid(e) => e.into(),
            SimError::Numerical(s) => StudyError::Numerical(s),
        }
    }
}

/// The progress callback: `(fraction in [0, 1], stage) -> keep going`.
pub type Progress<'a> = &'a dyn Fn(f64, &str) -> bool;

/// Most samples of a simulated loop between two progress calls, so that a cancelled study stops
/// within this many steps however long it is.
pub(super) const PROGRESS_EVERY_MAX: usize = 10;

pub(super) fn report(progress: Progress<'_>, fraction: f64, stage: &str) -> Result<(), StudyError> {
    if progress(fraction.clamp(0.0, 1.0), stage) {
        Ok(())
    } else {
        Err(StudyError::Cancelled)
    }
}

/// The API name of a solver (`unconstrained_ls`, `unconstrained_clipped`, `clarabel_qp`, `osqp_qp`,
/// `daqp_qp`).
pub fn solver_name(s: SolverKind) -> &'static str {
    match s {
        SolverKind::UnconstrainedLs => "unconstrained_ls",
        SolverKind::UnconstrainedClipped => "unconstrained_clipped",
        SolverKind::ClarabelQp => "clarabel_qp",
        SolverKind::OsqpQp => "osqp_qp",
        SolverKind::DaqpQp => "daqp_qp",
    }
}

/// Parse a solver name (as [`solver_name`] writes it); `field` names the request field.
pub fn parse_solver(field: &str, name: &str) -> Result<SolverKind, StudyError> {
    match name {
        "unconstrained_ls" => Ok(SolverKind::UnconstrainedLs),
        "unconstrained_clipped" => Ok(SolverKind::UnconstrainedClipped),
        "clarabel_qp" => Ok(SolverKind::ClarabelQp),
        "osqp_qp" => Ok(SolverKind::OsqpQp),
        "daqp_qp" => Ok(SolverKind::DaqpQp),
        other => Err(invalid(
            field,
            format!(
                "unknown solver {other:?} (expected unconstrained_ls, unconstrained_clipped, \
                 clarabel_qp, daqp_qp or osqp_qp)"
            ),
        )),
    }
}

pub(super) fn steps_for(
    duration: Option<f64>,
    reference: &Reference,
    ts: f64,
) -> Result<usize, StudyError> {
    let d = match duration {
        None => reference.duration(),
        Some(d) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(
                    "duration",
                    format!("must be finite and > 0, got {d}"),
                ));
            }
            d
        }
    };
    let k = (d / ts + 1e-9).floor() + 1.0;
    if k > crate::reference::MAX_SAMPLES as f64 {
        return Err(invalid(
            "duration",
            format!("more than {} samples", crate::reference::MAX_SAMPLES),
        ));
    }
    Ok(k as usize)
}

pub(super) fn check_compatible(pl: &Plant, truth: &TruePlant) -> Result<(), StudyError> {
    let checks = [
        ("truth.b", "inputs", truth.ninputs(), pl.ninputs()),
        (
            "truth.c_meas",
            "measured outputs",
            truth.noutputs(),
            pl.noutputs(),
        ),
        (
            "truth.c_control",
            "controlled outputs",
            truth.ncontrolled(),
            pl.ncontrolled(),
        ),
    ];
    for (field, what, got, want) in checks {
        if got != want {
            return Err(invalid(
                field,
                format!("the true plant has {got} {what}, the controller's plant {want}"),
            ));
        }
    }
    Ok(())
}

/// `[sample][channel]` → `[channel][sample]`.
pub(super) fn per_channel(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let c = rows.first().map_or(0, Vec::len);
    (0..c)
        .map(|i| rows.iter().map(|r| r[i]).collect())
        .collect()
}
