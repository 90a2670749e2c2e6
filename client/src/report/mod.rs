//! The report of the studies: `report.md` with the plots of [`crate::plot`] embedded, summary
//! tables and sentences whose numbers and verdicts are computed from the study reports (nothing
//! in the text is decided in advance: "better"/"worse" come from comparing the numbers).
//!
//! This module holds the inputs and errors of the report; `words` the computed comparison words
//! and number formats, `prediction`, `tracking`, `limits` (rate and output limits), `ltr` and
//! `timing` the findings and the text of each section, `summary` the summary tables, `plots` the figures and `document` the whole
//! `report.md`.

mod document;
mod limits;
mod ltr;
mod plots;
mod prediction;
mod summary;
mod timing;
mod tracking;
mod words;

use ltrmpc::study::{LtrReport, PredictionReport, TrackingReport};

use crate::plot::PlotError;

pub use document::{render_markdown, write_report};
pub use limits::{has_limits, reference_beyond};
pub use ltr::{ltr_finding, LtrFinding};
pub use plots::{write_plots, PlotFile};
pub use prediction::{prediction_findings, PredictionFinding};
pub use summary::{summary_markdown, summary_table};
pub use timing::{timing_findings, TimingFinding};
pub use tracking::{bounds_bind, constraint_findings, ConstraintFinding};
pub use words::{relative_change, Verdict, SAME_TOLERANCE};

/// The default output directory of the report.
pub const DEFAULT_OUT_DIR: &str = "ltrmpc-out";

/// The study reports the report is made of; any may be missing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Studies<'a> {
    /// Tracking of the normal reference (bounds not expected to bind).
    pub tracking_normal: Option<&'a TrackingReport>,
    /// Tracking of the aggressive reference (the ±1 bounds bind).
    pub tracking_aggressive: Option<&'a TrackingReport>,
    /// Tracking with a controller that has rate or output limits (the demo: the aggressive
    /// reference with rate limits and a soft position limit).
    pub tracking_limits: Option<&'a TrackingReport>,
    /// Open-loop prediction per observer design (paper Fig. 3).
    pub prediction: Option<&'a PredictionReport>,
    /// The true plant `prediction` ran on, as the report names it (`None`: not said).
    pub prediction_plant: Option<PlantLabel<'a>>,
    /// The prediction study on a second true plant with its name (the demo: wind and noise only),
    /// reported after `prediction`.
    pub prediction_other: Option<(PlantLabel<'a>, &'a PredictionReport)>,
    /// The ρ sweep of loop-transfer recovery.
    pub ltr: Option<&'a LtrReport>,
}

/// How the report names the true plant of a study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlantLabel<'a> {
    /// A few words for titles and table rows, e.g. `wind + noise`.
    pub short: &'a str,
    /// One sentence: what the plant has (gains, coupling, disturbance, noise).
    pub description: &'a str,
}

/// Facts of the tuned controller quoted in the report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TuningFacts {
    /// The controller id (content hash) in the store.
    pub controller_id: Option<String>,
    /// γ_min of the loop-shaping synthesis.
    pub gamma_min: Option<f64>,
    /// Sample time Ts, s.
    pub sample_time: Option<f64>,
}

/// Why the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A plot failed.
    #[error("plot {file}: {source}")]
    Plot {
        /// The plot's file name.
        file: String,
        /// The plot error.
        source: PlotError,
    },
    /// A file or directory could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// How the text names a tracking case: `normal reference`, `aggressive reference`, `with rate
/// and output limits`.
fn case_label(case: &str) -> String {
    if case == "limits" {
        "with rate and output limits".to_string()
    } else {
        format!("{case} reference")
    }
}

/// The tracking studies given, with their case names (`normal`, `aggressive`, `limits`).
fn tracking_cases<'a>(s: &Studies<'a>) -> Vec<(&'static str, &'a TrackingReport)> {
    let mut v = Vec::new();
    if let Some(r) = s.tracking_normal {
        v.push(("normal", r));
    }
    if let Some(r) = s.tracking_aggressive {
        v.push(("aggressive", r));
    }
    if let Some(r) = s.tracking_limits {
        v.push(("limits", r));
    }
    v
}
