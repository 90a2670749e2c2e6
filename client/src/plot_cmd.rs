//! `ltrmpc plot <report.json>... [--format svg|png] [--out DIR]`: the plots and `report.md` of
//! study reports saved as JSON (`{ "kind": "tracking"|"prediction"|"ltr", "report": {...} }`).
//!
//! A tracking report whose controller has rate or output limits is the limits case; any other is
//! taken as the aggressive-reference case when its file name contains `aggressive`, else as the
//! normal-reference case.

use std::path::{Path, PathBuf};

use ltrmpc::study::{LtrReport, PredictionReport, TrackingReport};
use serde::{Deserialize, Serialize};

use crate::plot::Format;
use crate::report::{self, ReportError, Studies, TuningFacts};

/// A study report file: the kind and the report (the serde JSON of `ltrmpc::study`'s types).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "report", rename_all = "lowercase")]
pub enum StudyFile {
    /// A `tracking` study.
    Tracking(TrackingReport),
    /// A `prediction` study.
    Prediction(PredictionReport),
    /// An `ltr` study.
    Ltr(LtrReport),
}

/// Why `ltrmpc plot` failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotCmdError {
    /// A file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file is not a study report.
    #[error("{path}: not a study report file ({{\"kind\": ..., \"report\": ...}}): {source}")]
    Parse {
        /// The file.
        path: String,
        /// The JSON error (with line and column).
        source: serde_json::Error,
    },
    /// Two files give the same study.
    #[error("{path}: a second {what} report (the first was {first})")]
    Duplicate {
        /// The second file.
        path: String,
        /// Which study.
        what: String,
        /// The first file.
        first: String,
    },
    /// The plots or the report could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
}

impl StudyFile {
    /// Read and parse a study report file.
    pub fn read(path: &Path) -> Result<Self, PlotCmdError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlotCmdError::Read {
            path: path.display().to_string(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| PlotCmdError::Parse {
            path: path.display().to_string(),
            source,
        })
    }

    /// `tracking`, `prediction` or `ltr`.
    pub fn kind(&self) -> &'static str {
        match self {
            StudyFile::Tracking(_) => "tracking",
            StudyFile::Prediction(_) => "prediction",
            StudyFile::Ltr(_) => "ltr",
        }
    }
}

/// Arguments of `ltrmpc plot`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// Study report JSON files (a tracking report with rate or output limits is the limits
    /// case, else a tracking file whose name contains `aggressive` is the aggressive-reference
    /// case).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Plot format: svg or png.
    #[arg(long, default_value = "svg")]
    pub format: Format,
    /// Output directory (created if missing).
    #[arg(long, default_value = report::DEFAULT_OUT_DIR)]
    pub out: PathBuf,
    /// Controller id quoted in the report.
    #[arg(long)]
    pub controller_id: Option<String>,
    /// γ_min quoted in the report.
    #[arg(long)]
    pub gamma_min: Option<f64>,
}

/// The studies read from the files, with the file each came from.
#[derive(Debug, Default)]
pub struct Loaded {
    /// Normal-reference tracking.
    pub tracking_normal: Option<(PathBuf, TrackingReport)>,
    /// Aggressive-reference tracking.
    pub tracking_aggressive: Option<(PathBuf, TrackingReport)>,
    /// Tracking with rate or output limits.
    pub tracking_limits: Option<(PathBuf, TrackingReport)>,
    /// Prediction.
    pub prediction: Option<(PathBuf, PredictionReport)>,
    /// Prediction on the wind + noise true plant (a file named `*wind_noise*`, as the demo
    /// writes it).
    pub prediction_wind_noise: Option<(PathBuf, PredictionReport)>,
    /// LTR.
    pub ltr: Option<(PathBuf, LtrReport)>,
}

impl Loaded {
    /// Read the files into their roles (see the module doc).
    pub fn read(files: &[PathBuf]) -> Result<Self, PlotCmdError> {
        fn put<T>(
            slot: &mut Option<(PathBuf, T)>,
            path: &Path,
            what: &str,
            v: T,
        ) -> Result<(), PlotCmdError> {
            if let Some((first, _)) = slot {
                return Err(PlotCmdError::Duplicate {
                    path: path.display().to_string(),
                    what: what.into(),
                    first: first.display().to_string(),
                });
            }
            *slot = Some((path.to_path_buf(), v));
            Ok(())
        }
        let mut l = Loaded::default();
        for f in files {
            match StudyFile::read(f)? {
                StudyFile::Tracking(r) => {
                    let aggressive = f
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy().contains("aggressive"));
                    if report::has_limits(&r) {
                        put(&mut l.tracking_limits, f, "limits tracking", r)?;
                    } else if aggressive {
                        put(&mut l.tracking_aggressive, f, "aggressive tracking", r)?;
                    } else {
                        put(&mut l.tracking_normal, f, "normal tracking", r)?;
                    }
                }
                StudyFile::Prediction(r) => {
                    let wind_noise = f
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy().contains("wind_noise"));
                    if wind_noise {
                        put(
                            &mut l.prediction_wind_noise,
                            f,
                            "wind + noise prediction",
                            r,
                        )?;
                    } else {
                        put(&mut l.prediction, f, "prediction", r)?;
                    }
                }
                StudyFile::Ltr(r) => put(&mut l.ltr, f, "ltr", r)?,
            }
        }
        Ok(l)
    }

    /// The studies, borrowed.
    pub fn studies(&self) -> Studies<'_> {
        Studies {
            tracking_normal: self.tracking_normal.as_ref().map(|x| &x.1),
            tracking_aggressive: self.tracking_aggressive.as_ref().map(|x| &x.1),
            tracking_limits: self.tracking_limits.as_ref().map(|x| &x.1),
            prediction: self.prediction.as_ref().map(|x| &x.1),
            prediction_plant: None,
            prediction_other: self
                .prediction_wind_noise
                .as_ref()
                .map(|x| (crate::demo::WIND_NOISE_PLANT, &x.1)),
            ltr: self.ltr.as_ref().map(|x| &x.1),
        }
    }
}

/// Run `ltrmpc plot`: write the plots and `report.md` into `args.out`; returns the report's path
/// and the summary table.
pub fn run(args: &PlotArgs) -> Result<(PathBuf, String), PlotCmdError> {
    let loaded = Loaded::read(&args.files)?;
    let studies = loaded.studies();
    let facts = TuningFacts {
        controller_id: args.controller_id.clone(),
        gamma_min: args.gamma_min,
        sample_time: None,
    };
    let (path, _) = report::write_report(&studies, &facts, &args.out, args.format)?;
    Ok((path, report::summary_table(&studies)))
}
