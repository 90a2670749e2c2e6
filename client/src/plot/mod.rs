//! Plots of the study reports (`ltrmpc::study`): tracking (paper Fig. 4), prediction (Fig. 3) and
//! the loop-transfer-recovery sweep, drawn with `plotters` as SVG (default) or PNG.
//!
//! Text is laid out with the embedded DejaVu Sans font (`third_party/fonts/`), registered with
//! plotters' `ab_glyph` backend, so neither format needs a system font. Every figure is
//! [`FIGURE_SIZE`] pixels.
//!
//! This module holds the output format, the errors and the rendering of a figure; `style` the
//! colours, fonts, ranges and legends the figures share, `tracking`, `prediction` and `ltr` the
//! figures of each study, `sweep` that of `ltrmpc sweep`, `limits` those of a tracking study with rate or output limits,
//! and `loops` the loop-shape figures of a tuning (`ltrmpc tune --plot`).

mod limits;
mod loops;
mod ltr;
mod prediction;
mod style;
mod sweep;
mod tracking;

use std::fmt;
use std::path::Path;
use std::str::FromStr;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

pub use limits::{has_slack, increments, tracking_rates, tracking_slack};
pub use loops::{loop_shape, tune_plots, tuning_poles};
pub use ltr::{ltr_error, ltr_loops};
pub use prediction::{
    is_kalman, prediction_rmse, prediction_rmse_on, prediction_traces, prediction_traces_of,
    trace_designs,
};
pub use style::time_label;
pub use sweep::{sweep_difference, DifferenceCurve, DifferencePoint};
pub use tracking::{solve_time_histogram, tracking_inputs, tracking_outputs, tracking_xy};

/// The pixel size of every figure (width, height).
pub const FIGURE_SIZE: (u32, u32) = (1200, 800);

/// The paper's per-step computation budget (Sec. 4: "less than 5 ms per step"), µs.
pub const PAPER_STEP_BUDGET_US: f64 = 5000.0;

/// The embedded font (DejaVu Sans 2.37, Bitstream Vera licence: `third_party/fonts/`).
static FONT: &[u8] = include_bytes!("../../../third_party/fonts/DejaVuSans.ttf");

/// The font family name the figures use (the embedded font is registered under it).
const FAMILY: &str = "sans-serif";

/// Output file format of a plot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// Scalable vector graphics (text as `<text>`).
    #[default]
    Svg,
    /// Portable network graphics, rendered with the embedded font.
    Png,
}

impl Format {
    /// The file extension (`svg`, `png`).
    pub fn extension(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.extension())
    }
}

impl FromStr for Format {
    type Err = PlotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "svg" => Ok(Format::Svg),
            "png" => Ok(Format::Png),
            other => Err(PlotError::Invalid {
                field: "format".into(),
                reason: format!("unknown format {other:?} (expected svg or png)"),
            }),
        }
    }
}

/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The report (or an argument) cannot be plotted: the field and why.
    #[error("{field}: {reason}")]
    Invalid {
        /// Field path in the report, e.g. `runs` or `points[2].sweep.omega`.
        field: String,
        /// Why.
        reason: String,
    },
    /// The embedded font could not be registered.
    #[error("the embedded font could not be loaded")]
    Font,
    /// The drawing backend failed (e.g. the file could not be written).
    #[error("drawing {path}: {reason}")]
    Draw {
        /// The output file.
        path: String,
        /// The backend's error.
        reason: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> PlotError {
    PlotError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Register the embedded font once (plotters' `ab_glyph` text backend has no other font).
fn ensure_font() -> Result<(), PlotError> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok =
        *OK.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// A drawing-area error as a [`PlotError`] (the path is filled in by [`render`]).
#[derive(Debug)]
struct DrawFailure(String);

type Drawn = Result<(), DrawFailure>;

fn de<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> DrawFailure {
    DrawFailure(e.to_string())
}

/// A figure that draws itself on any backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn;
}

fn render(fig: &impl Figure, path: &Path, format: Format) -> Result<(), PlotError> {
    ensure_font()?;
    let wrap = |DrawFailure(reason)| PlotError::Draw {
        path: path.display().to_string(),
        reason,
    };
    match format {
        Format::Svg => {
            let root = SVGBackend::new(path, FIGURE_SIZE).into_drawing_area();
            root.fill(&WHITE).map_err(de).map_err(wrap)?;
            fig.draw(&root).map_err(wrap)?;
            root.present().map_err(de).map_err(wrap)
        }
        Format::Png => {
            let root = BitMapBackend::new(path, FIGURE_SIZE).into_drawing_area();
            root.fill(&WHITE).map_err(de).map_err(wrap)?;
            fig.draw(&root).map_err(wrap)?;
            root.present().map_err(de).map_err(wrap)
        }
    }
}
