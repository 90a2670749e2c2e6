//! Plots of the study reports (`ltrmpc::study`): tracking (paper Fig. 4), prediction (Fig. 3) and
//! the loop-transfer-recovery sweep, drawn with `plotters` as SVG (default) or PNG.
//!
//! Text is laid out with the embedded DejaVu Sans font (`third_party/fonts/`), registered with
//! plotters' `ab_glyph` backend, so neither format needs a system font. Every figure is
//! [`FIGURE_SIZE`] pixels.

use std::fmt;
use std::ops::Range;
use std::path::Path;
use std::str::FromStr;
use std::sync::OnceLock;

use ltrmpc::study::{LtrReport, PredictionReport, TrackingReport};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

/// The pixel size of every figure (width, height).
pub const FIGURE_SIZE: (u32, u32) = (1200, 800);

/// The paper's per-step computation budget (Sec. 4: "less than 5 ms per step"), µs.
pub const PAPER_STEP_BUDGET_US: f64 = 5000.0;

/// The embedded font (DejaVu Sans 2.37, Bitstream Vera licence: `third_party/fonts/`).
static FONT: &[u8] = include_bytes!("../../third_party/fonts/DejaVuSans.ttf");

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

// ---------------------------------------------------------------------------------------------
// Styles and ranges
// ---------------------------------------------------------------------------------------------

/// Series colours (the "tab10" palette without its red, which is kept for the bounds and the
/// paper's time budget).
const COLORS: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The colour of series `i`.
fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// The colour of the actuator bounds.
const BOUND: RGBColor = RGBColor(200, 0, 0);

fn font(size: u32) -> FontDesc<'static> {
    (FAMILY, size).into_font()
}

fn stroke(c: RGBColor, w: u32) -> ShapeStyle {
    c.stroke_width(w)
}

/// Finite min and max of `values`.
fn extent<'a>(values: impl IntoIterator<Item = &'a f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

fn merge(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// A linear axis range around `(lo, hi)` with `frac` padding (widened when degenerate).
fn padded(e: Option<(f64, f64)>, frac: f64) -> Range<f64> {
    let (lo, hi) = e.unwrap_or((0.0, 1.0));
    let span = hi - lo;
    let pad = if span > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
        span * frac
    } else {
        (0.1 * lo.abs()).max(1e-3)
    };
    (lo - pad)..(hi + pad)
}

/// A log axis range covering the positive `(lo, hi)`, padded by a quarter decade each side.
fn log_range(e: Option<(f64, f64)>) -> Range<f64> {
    let (lo, hi) = e.unwrap_or((1.0, 10.0));
    let (lo, hi) = if hi / lo < 1.0001 {
        (lo / 2.0, hi * 2.0)
    } else {
        (lo, hi)
    };
    (lo / 10f64.powf(0.25))..(hi * 10f64.powf(0.25))
}

/// Positive finite values.
fn positive<'a>(values: impl IntoIterator<Item = &'a f64>) -> Option<(f64, f64)> {
    extent(values.into_iter().filter(|v| **v > 0.0))
}

/// `1e-3`, `0.01`, `10`, `1e4`: short labels of a log axis.
fn log_label(v: &f64) -> String {
    let v = *v;
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10();
    if (-2.0..4.0).contains(&e) {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.0e}")
    }
}

/// A duration given in µs: `12.3 µs`, `4.56 ms`.
pub fn time_label(us: f64) -> String {
    if us.abs() < 1000.0 {
        format!("{us:.1} µs")
    } else {
        format!("{:.2} ms", us / 1000.0)
    }
}

/// `1e-3`, `1e0`: scientific labels of a log axis.
fn sci_label(v: &f64) -> String {
    format!("{v:.0e}")
}

/// A linear range around `e` with `top` of the span added above (room for a legend box).
fn headroom(e: Option<(f64, f64)>, top: f64) -> Range<f64> {
    let r = padded(e, 0.06);
    let span = r.end - r.start;
    r.start..(r.end + top * span)
}

/// One entry of a figure-wide legend strip: label, style, dashed.
type Key = (String, ShapeStyle, bool);

/// A legend strip: the entries side by side, centred, in `area` (pixel coordinates).
fn legend_strip<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, keys: &[Key]) -> Drawn {
    let style = TextStyle::from(font(15)).color(&BLACK);
    let widths: Vec<i32> = keys
        .iter()
        .map(|(l, _, _)| {
            let (w, _) = area
                .estimate_text_size(l, &style)
                .unwrap_or((8 * l.len() as u32, 15));
            w as i32 + 30 + 28
        })
        .collect();
    let total: i32 = widths.iter().sum();
    let (w, h) = area.dim_in_pixel();
    let mut x = ((w as i32 - total) / 2).max(4);
    let y = h as i32 / 2;
    for ((label, st, dashed), wd) in keys.iter().zip(widths) {
        if *dashed {
            area.draw(&DashedPathElement::new(
                vec![(x, y), (x + 24, y)],
                5,
                3,
                *st,
            ))
            .map_err(de)?;
        } else {
            area.draw(&PathElement::new(vec![(x, y), (x + 24, y)], *st))
                .map_err(de)?;
        }
        area.draw(&Text::new(
            label.clone(),
            (x + 30, y),
            style.pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            )),
        ))
        .map_err(de)?;
        x += wd;
    }
    Ok(())
}

fn db(x: f64) -> f64 {
    20.0 * x.max(1e-300).log10()
}

/// The legend box of a chart, in the corner given.
fn legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
) -> Drawn {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(font(14))
        .draw()
        .map_err(de)
}

/// A legend entry drawn as a solid line.
fn line_key(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style)
}

/// A legend entry drawn as a dashed line.
fn dash_key(
    style: ShapeStyle,
) -> impl Fn((i32, i32)) -> DashedPathElement<std::vec::IntoIter<(i32, i32)>, i32> {
    move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 24, y)], 5, 3, style)
}

fn series_points(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    t.iter()
        .zip(v)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect()
}

/// A title strip over the figure; returns the area below it.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawFailure> {
    root.titled(title, font(24)).map_err(de)
}

fn with_case(base: &str, case: &str) -> String {
    if case.is_empty() {
        base.to_string()
    } else {
        format!("{base} ({case})")
    }
}

// ---------------------------------------------------------------------------------------------
// Tracking
// ---------------------------------------------------------------------------------------------

fn check_tracking(r: &TrackingReport, need_outputs: usize) -> Result<(), PlotError> {
    if r.runs.is_empty() {
        return Err(invalid("runs", "the report has no solver run"));
    }
    if r.time.is_empty() {
        return Err(invalid("time", "the report has no sample"));
    }
    if r.reference.len() < need_outputs {
        return Err(invalid(
            "reference",
            format!(
                "has {} controlled outputs, the plot needs {need_outputs}",
                r.reference.len()
            ),
        ));
    }
    for (i, run) in r.runs.iter().enumerate() {
        if run.z.len() != r.reference.len() {
            return Err(invalid(
                format!("runs[{i}].z"),
                format!(
                    "has {} outputs, the reference {}",
                    run.z.len(),
                    r.reference.len()
                ),
            ));
        }
        if run.u_commanded.len() != run.u_applied.len() {
            return Err(invalid(
                format!("runs[{i}].u_commanded"),
                "has a different number of inputs than u_applied",
            ));
        }
    }
    Ok(())
}

/// Line style of solver run `i`: solid for the first, dashed for the others (so overlapping runs
/// stay visible).
fn run_dashed(i: usize) -> bool {
    i > 0
}

/// A linear chart of `f64` against `f64`.
type LinearChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The mesh of a linear chart with the axis descriptions, in the figures' fonts.
fn linear_mesh<'a, DB: DrawingBackend + 'a>(
    chart: &mut LinearChart<'a, DB>,
    x_desc: &str,
    y_desc: &str,
) -> Drawn {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(14))
        .axis_desc_style(font(16))
        .draw()
        .map_err(de)
}

/// The reference (black, labelled), each solver run's curve (solid for the first, dashed for the
/// others, labelled), then the reference again on top so the runs do not hide it.
fn reference_and_runs<'a, DB: DrawingBackend + 'a>(
    chart: &mut LinearChart<'a, DB>,
    reference: Vec<(f64, f64)>,
    reference_label: String,
    runs: impl IntoIterator<Item = (Vec<(f64, f64)>, String)>,
) -> Drawn {
    let ref_style = stroke(BLACK, 1);
    chart
        .draw_series(LineSeries::new(reference.iter().copied(), ref_style))
        .map_err(de)?
        .label(reference_label)
        .legend(line_key(ref_style));
    for (i, (pts, label)) in runs.into_iter().enumerate() {
        let st = stroke(color(i), 2);
        if run_dashed(i) {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, st))
                .map_err(de)?
                .label(label)
                .legend(dash_key(st));
        } else {
            chart
                .draw_series(LineSeries::new(pts, st))
                .map_err(de)?
                .label(label)
                .legend(line_key(st));
        }
    }
    chart
        .draw_series(LineSeries::new(reference, ref_style))
        .map_err(de)?;
    Ok(())
}

struct TrackingXy<'a>(&'a TrackingReport, &'a str);

impl Figure for TrackingXy<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            &with_case("Tracking: XY path, output 0 vs output 1", self.1),
        )?;
        let mut ex = extent(&r.reference[0]);
        let mut ey = extent(&r.reference[1]);
        for run in &r.runs {
            ex = merge(ex, extent(&run.z[0]));
            ey = merge(ey, extent(&run.z[1]));
        }
        // Equal scales on both axes (a square looks square), in the plotting area left after
        // the label areas and margins.
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = (w as f64 - 110.0, h as f64 - 90.0);
        let (mut xr, mut yr) = (padded(ex, 0.08), padded(ey, 0.08));
        let (ux, uy) = ((xr.end - xr.start) / pw, (yr.end - yr.start) / ph);
        if ux > uy {
            let c = 0.5 * (yr.start + yr.end);
            let half = 0.5 * ux * ph;
            yr = (c - half)..(c + half);
        } else {
            let c = 0.5 * (xr.start + xr.end);
            let half = 0.5 * uy * pw;
            xr = (c - half)..(c + half);
        }
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)
            .map_err(de)?;
        linear_mesh(&mut chart, "output 0, x (m)", "output 1, y (m)")?;
        reference_and_runs(
            &mut chart,
            series_points(&r.reference[0], &r.reference[1]),
            "reference r".into(),
            r.runs.iter().map(|run| {
                (
                    series_points(&run.z[0], &run.z[1]),
                    format!("z, {}", run.solver),
                )
            }),
        )?;
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// XY path of each solver's noise-free controlled outputs (output 0 horizontal, output 1
/// vertical, equal scales) against the reference (paper Fig. 4). `case` (e.g. "aggressive
/// reference") is added to the title when not empty.
pub fn tracking_xy(
    report: &TrackingReport,
    case: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    check_tracking(report, 2)?;
    render(&TrackingXy(report, case), path, format)
}

struct TrackingOutputs<'a>(&'a TrackingReport, &'a str);

impl Figure for TrackingOutputs<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            &with_case(
                "Tracking: controlled outputs z_i(t) vs reference r_i(t)",
                self.1,
            ),
        )?;
        let p = r.reference.len();
        let panels = area.split_evenly((p, 1));
        let tr = padded(extent(&r.time), 0.0);
        for (i, panel) in panels.iter().enumerate() {
            let mut e = extent(&r.reference[i]);
            for run in &r.runs {
                e = merge(e, extent(&run.z[i]));
            }
            let mut chart = ChartBuilder::on(panel)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(tr.clone(), headroom(e, 0.3))
                .map_err(de)?;
            linear_mesh(&mut chart, "time (s)", &format!("output {i} (m)"))?;
            reference_and_runs(
                &mut chart,
                series_points(&r.time, &r.reference[i]),
                format!("r_{i}, reference"),
                r.runs.iter().map(|run| {
                    (
                        series_points(&r.time, &run.z[i]),
                        format!("z_{i}, {}", run.solver),
                    )
                }),
            )?;
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// Per controlled output, one panel of `z_i(t)` of each solver against `r_i(t)`.
pub fn tracking_outputs(
    report: &TrackingReport,
    case: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    check_tracking(report, 1)?;
    render(&TrackingOutputs(report, case), path, format)
}

struct TrackingInputs<'a>(&'a TrackingReport, &'a str);

impl Figure for TrackingInputs<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            &with_case(
                "Tracking: inputs u_i(t), commanded and applied, per solver",
                self.1,
            ),
        )?;
        let (_, h) = area.dim_in_pixel();
        let (grid, strip) = area.split_vertically(h.saturating_sub(36));
        let m = r.runs[0].u_commanded.len();
        let cols = r.runs.len();
        let panels = grid.split_evenly((m, cols));
        let tr = padded(extent(&r.time), 0.0);
        let cmd_style = stroke(RGBColor(120, 120, 120), 1);
        let bst = stroke(BOUND, 2);
        for i in 0..m {
            // One y range per input across solvers, so the columns compare at a glance.
            let mut e = extent(r.lower.get(i).into_iter().chain(r.upper.get(i)));
            for run in &r.runs {
                if let (Some(c), Some(a)) = (run.u_commanded.get(i), run.u_applied.get(i)) {
                    e = merge(e, merge(extent(c), extent(a)));
                }
            }
            let yr = padded(e, 0.08);
            for (j, run) in r.runs.iter().enumerate() {
                let panel = &panels[i * cols + j];
                let mut chart = ChartBuilder::on(panel)
                    .caption(format!("{}: input {i}", run.solver), font(16))
                    .margin(8)
                    .x_label_area_size(40)
                    .y_label_area_size(60)
                    .build_cartesian_2d(tr.clone(), yr.clone())
                    .map_err(de)?;
                chart
                    .configure_mesh()
                    .x_desc("time (s)")
                    .y_desc(format!("u_{i} (normalised)"))
                    .label_style(font(13))
                    .axis_desc_style(font(14))
                    .draw()
                    .map_err(de)?;
                let (Some(cmd), Some(app)) = (run.u_commanded.get(i), run.u_applied.get(i)) else {
                    continue;
                };
                for b in [r.lower.get(i), r.upper.get(i)].into_iter().flatten() {
                    if b.is_finite() {
                        chart
                            .draw_series(DashedLineSeries::new(
                                [(tr.start, *b), (tr.end, *b)],
                                10,
                                6,
                                bst,
                            ))
                            .map_err(de)?;
                    }
                }
                chart
                    .draw_series(LineSeries::new(series_points(&r.time, cmd), cmd_style))
                    .map_err(de)?;
                chart
                    .draw_series(LineSeries::new(
                        series_points(&r.time, app),
                        stroke(color(j), 2),
                    ))
                    .map_err(de)?;
            }
        }
        let mut keys: Vec<Key> = vec![("commanded".into(), cmd_style, false)];
        for (j, run) in r.runs.iter().enumerate() {
            keys.push((
                format!("applied, {}", run.solver),
                stroke(color(j), 2),
                false,
            ));
        }
        let bounds: Vec<String> = (0..m)
            .map(|i| {
                format!(
                    "[{}, {}]",
                    r.lower.get(i).copied().unwrap_or(f64::NAN),
                    r.upper.get(i).copied().unwrap_or(f64::NAN)
                )
            })
            .collect();
        let same = bounds.windows(2).all(|w| w[0] == w[1]);
        let label = if same {
            format!("bounds {}", bounds.first().cloned().unwrap_or_default())
        } else {
            format!("bounds {}", bounds.join(", "))
        };
        keys.push((label, bst, true));
        legend_strip(&strip, &keys)
    }
}

/// Inputs per solver (rows: inputs, columns: solvers): the commanded `u_i(t)` (grey), the applied
/// (saturated) one (colour) and the actuator bounds as dashed lines.
pub fn tracking_inputs(
    report: &TrackingReport,
    case: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    check_tracking(report, 1)?;
    if report.runs[0].u_commanded.is_empty() {
        return Err(invalid("runs[0].u_commanded", "the report has no input"));
    }
    render(&TrackingInputs(report, case), path, format)
}

/// Log-spaced histogram bin edges over `(lo, hi)`: `per_decade` bins per decade.
fn log_bins(lo: f64, hi: f64, per_decade: f64) -> Vec<f64> {
    let (a, b) = (lo.log10(), hi.log10());
    let a = (a * per_decade).floor() / per_decade;
    let b = ((b * per_decade).ceil() / per_decade).max(a + 1.0 / per_decade);
    let n = ((b - a) * per_decade).round() as usize;
    (0..=n)
        .map(|k| 10f64.powf(a + k as f64 / per_decade))
        .collect()
}

struct SolveTimes<'a>(&'a TrackingReport, &'a str);

impl Figure for SolveTimes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(root, &with_case("Per-step solve time per solver", self.1))?;
        let all = positive(r.runs.iter().flat_map(|run| &run.solve_time_us));
        let (lo, hi) = all.unwrap_or((1.0, 10.0));
        let edges = log_bins(lo, hi, 10.0);
        let mut hist = Vec::with_capacity(r.runs.len());
        let mut top = 0.0_f64;
        for run in &r.runs {
            let n = run.solve_time_us.len().max(1) as f64;
            let mut counts = vec![0.0; edges.len() - 1];
            for &t in &run.solve_time_us {
                if t > 0.0 && t.is_finite() {
                    let k = edges.partition_point(|e| *e <= t).clamp(1, edges.len() - 1) - 1;
                    counts[k] += 100.0 / n;
                }
            }
            top = counts.iter().copied().fold(top, f64::max);
            hist.push(counts);
        }
        let xr = log_range(Some((
            edges[0],
            edges[edges.len() - 1].max(PAPER_STEP_BUDGET_US),
        )));
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.log_scale(), 0.0..(top * 1.15).max(1.0))
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("solve time per step (µs, log scale; 10 bins per decade)")
            .y_desc("share of steps (%)")
            .x_label_formatter(&log_label)
            .label_style(font(14))
            .axis_desc_style(font(16))
            .draw()
            .map_err(de)?;
        // Side by side within each bin (geometric sub-bins), so no solver hides another.
        let ns = r.runs.len() as f64;
        let sub = |k: usize, j: usize, part: f64| {
            let ratio = edges[k + 1] / edges[k];
            edges[k] * ratio.powf((j as f64 + part) / ns)
        };
        for (j, (run, counts)) in r.runs.iter().zip(&hist).enumerate() {
            let c = color(j);
            let fill = c.mix(0.55).filled();
            chart
                .draw_series(
                    counts
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| **v > 0.0)
                        .map(|(k, v)| {
                            Rectangle::new([(sub(k, j, 0.0), 0.0), (sub(k, j, 1.0), *v)], fill)
                        }),
                )
                .map_err(de)?;
            // Outlines of the non-empty bins; the legend entry carries the percentiles.
            let st = stroke(c, 2);
            chart
                .draw_series(
                    counts
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| **v > 0.0)
                        .map(|(k, v)| {
                            Rectangle::new([(sub(k, j, 0.0), 0.0), (sub(k, j, 1.0), *v)], st)
                        }),
                )
                .map_err(de)?
                .label(format!(
                    "{}: p50 {}, p99 {}",
                    run.solver,
                    time_label(run.solve_time.p50),
                    time_label(run.solve_time.p99)
                ))
                .legend(line_key(st));
        }
        let bst = stroke(BOUND, 2);
        chart
            .draw_series(DashedLineSeries::new(
                [
                    (PAPER_STEP_BUDGET_US, 0.0),
                    (PAPER_STEP_BUDGET_US, (top * 1.15).max(1.0)),
                ],
                10,
                6,
                bst,
            ))
            .map_err(de)?
            .label("paper's budget: 5 ms per step")
            .legend(dash_key(bst));
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// Histogram of the per-step solve times of each solver (µs, log bins, share of steps) with the
/// paper's 5 ms per step marked.
pub fn solve_time_histogram(
    report: &TrackingReport,
    case: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    if report.runs.is_empty() {
        return Err(invalid("runs", "the report has no solver run"));
    }
    if positive(report.runs.iter().flat_map(|r| &r.solve_time_us)).is_none() {
        return Err(invalid(
            "runs[].solve_time_us",
            "no positive solve time to plot",
        ));
    }
    render(&SolveTimes(report, case), path, format)
}

// ---------------------------------------------------------------------------------------------
// Prediction
// ---------------------------------------------------------------------------------------------

/// Whether a design name is one of the Kalman baselines (`kalman_*`).
pub fn is_kalman(design: &str) -> bool {
    design.starts_with("kalman")
}

struct PredictionRmse<'a>(&'a PredictionReport);

impl Figure for PredictionRmse<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            "Open-loop prediction: position RMSE per observer design and horizon",
        )?;
        let designs: Vec<_> = r.designs.iter().filter(|d| d.skipped.is_none()).collect();
        let nh = r.horizons.len();
        let top = designs
            .iter()
            .flat_map(|d| d.position_rmse.iter())
            .filter(|v| v.is_finite())
            .fold(0.0_f64, |a, &v| a.max(v * 1e3));
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..(nh as f64 - 0.5), 0.0..(top * 1.45).max(1e-3))
            .map_err(de)?;
        let horizons = r.horizons.clone();
        let steps = r.horizon_steps.clone();
        let xfmt = move |v: &f64| {
            let k = v.round();
            if (v - k).abs() > 1e-6 || k < 0.0 || k as usize >= horizons.len() {
                return String::new();
            }
            let k = k as usize;
            match steps.get(k) {
                Some(s) => format!("{} s ({s} samples)", horizons[k]),
                None => format!("{} s", horizons[k]),
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(nh + 1)
            .x_label_formatter(&xfmt)
            .x_desc("prediction horizon")
            .y_desc("position RMSE (mm)")
            .label_style(font(14))
            .axis_desc_style(font(16))
            .draw()
            .map_err(de)?;
        let nd = designs.len().max(1) as f64;
        let width = 0.8 / nd;
        for (j, d) in designs.iter().enumerate() {
            let c = color(j);
            let style = if is_kalman(&d.design) {
                c.mix(0.45).filled()
            } else {
                c.filled()
            };
            let x0 = |h: usize| h as f64 - 0.4 + j as f64 * width;
            chart
                .draw_series(
                    d.position_rmse
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .map(|(h, v)| {
                            Rectangle::new([(x0(h), 0.0), (x0(h) + 0.92 * width, v * 1e3)], style)
                        }),
                )
                .map_err(de)?
                .label(format!(
                    "{}: {}{} disturbance states",
                    d.design,
                    if is_kalman(&d.design) {
                        "Kalman baseline, "
                    } else {
                        ""
                    },
                    d.disturbance_states
                ))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], style));
            chart
                .draw_series(
                    d.position_rmse
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .map(|(h, v)| {
                            Rectangle::new(
                                [(x0(h), 0.0), (x0(h) + 0.92 * width, v * 1e3)],
                                stroke(BLACK, 1),
                            )
                        }),
                )
                .map_err(de)?;
            // The value over each bar.
            let centre = TextStyle::from(font(13)).pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Bottom,
            ));
            chart
                .draw_series(
                    d.position_rmse
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .map(|(h, v)| {
                            Text::new(
                                format!("{:.1}", v * 1e3),
                                (x0(h) + 0.46 * width, v * 1e3 + 0.01 * top),
                                centre.clone(),
                            )
                        }),
                )
                .map_err(de)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }
}

/// Grouped bars of the position RMSE (mm) of each (non-skipped) design at each horizon; the
/// Kalman baselines are drawn lighter (paper Fig. 3).
pub fn prediction_rmse(
    report: &PredictionReport,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    if report.horizons.is_empty() {
        return Err(invalid("horizons", "the report has no horizon"));
    }
    if report.designs.iter().all(|d| d.skipped.is_some()) {
        return Err(invalid("designs", "every design was skipped"));
    }
    for (i, d) in report.designs.iter().enumerate() {
        if d.skipped.is_none() && d.position_rmse.len() != report.horizons.len() {
            return Err(invalid(
                format!("designs[{i}].position_rmse"),
                format!(
                    "has {} values for {} horizons",
                    d.position_rmse.len(),
                    report.horizons.len()
                ),
            ));
        }
    }
    render(&PredictionRmse(report), path, format)
}

/// The designs [`prediction_traces`] shows: the first Kalman baseline with traces
/// (`kalman_nominal` preferred) and the non-Kalman design with the lowest position RMSE at the
/// longest horizon; when either is missing, the first designs with traces.
pub fn trace_designs(report: &PredictionReport) -> Vec<String> {
    let with: Vec<_> = report
        .designs
        .iter()
        .filter(|d| d.skipped.is_none() && !d.traces.is_empty())
        .collect();
    let last = report.horizons.len().saturating_sub(1);
    let mut out = Vec::new();
    let best = with
        .iter()
        .filter(|d| !is_kalman(&d.design))
        .filter_map(|d| d.position_rmse.get(last).map(|v| (d, *v)))
        .filter(|(_, v)| v.is_finite())
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((d, _)) = best {
        out.push(d.design.clone());
    }
    let kal = with
        .iter()
        .find(|d| d.design == "kalman_nominal")
        .or_else(|| with.iter().find(|d| is_kalman(&d.design)));
    if let Some(d) = kal {
        out.push(d.design.clone());
    }
    for d in &with {
        if out.len() >= 2 {
            break;
        }
        if !out.contains(&d.design) {
            out.push(d.design.clone());
        }
    }
    out
}

/// At most this many trace instants are shown (evenly picked).
const MAX_TRACE_COLUMNS: usize = 4;

struct PredictionTraces<'a>(&'a PredictionReport, Vec<String>);

impl Figure for PredictionTraces<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            "Open-loop predictions from the filtered estimate vs the noise-free outputs",
        )?;
        let (_, h) = area.dim_in_pixel();
        let (grid, strip) = area.split_vertically(h.saturating_sub(36));
        let designs: Vec<_> = self
            .1
            .iter()
            .filter_map(|n| r.designs.iter().find(|d| &d.design == n))
            .collect();
        // The study opens every design's loop at the same instants: index traces by position.
        let ntr = designs.iter().map(|d| d.traces.len()).min().unwrap_or(0);
        let cols = ntr.clamp(1, MAX_TRACE_COLUMNS);
        let picks: Vec<usize> = (0..cols).map(|c| c * ntr / cols).collect();
        let outs = &r.position_outputs;
        let panels = grid.split_evenly((outs.len(), cols));
        let actual = stroke(BLACK, 1);
        let styles: Vec<(ShapeStyle, bool)> = designs
            .iter()
            .enumerate()
            .map(|(j, d)| (stroke(color(j), 2), is_kalman(&d.design)))
            .collect();
        for (oi, &out) in outs.iter().enumerate() {
            for (ci, &k) in picks.iter().enumerate() {
                let Some(first) = designs.first().and_then(|d| d.traces.get(k)) else {
                    continue;
                };
                let (Some(&t0), Some(&t1)) = (first.time.first(), first.time.last()) else {
                    continue;
                };
                // A little of the past for context: a quarter of the horizon.
                let from = first.start_time - 0.25 * (t1 - first.start_time);
                let window: Vec<(f64, f64)> = r
                    .measured
                    .get(out)
                    .map(|m| {
                        series_points(&r.time, m)
                            .into_iter()
                            .filter(|(t, _)| *t >= from && *t <= t1)
                            .collect()
                    })
                    .unwrap_or_default();
                let mut e = extent(window.iter().map(|p| &p.1));
                for d in &designs {
                    if let Some(p) = d.traces.get(k).and_then(|t| t.predicted.get(out)) {
                        e = merge(e, extent(p));
                    }
                }
                let panel = &panels[oi * cols + ci];
                let mut chart = ChartBuilder::on(panel)
                    .caption(
                        format!("output {out}, opened at {:.2} s", first.start_time),
                        font(15),
                    )
                    .margin(8)
                    .x_label_area_size(40)
                    .y_label_area_size(60)
                    .build_cartesian_2d(from..t1, padded(e, 0.08))
                    .map_err(de)?;
                chart
                    .configure_mesh()
                    .x_desc("time (s)")
                    .y_desc(format!("y_{out} (m)"))
                    .x_labels(4)
                    .label_style(font(13))
                    .axis_desc_style(font(14))
                    .draw()
                    .map_err(de)?;
                chart
                    .draw_series(LineSeries::new(window, actual))
                    .map_err(de)?;
                for (d, (st, dashed)) in designs.iter().zip(&styles) {
                    let Some(p) = d.traces.get(k).and_then(|t| t.predicted.get(out)) else {
                        continue;
                    };
                    let Some(t) = d.traces.get(k) else { continue };
                    let pts = series_points(&t.time, p);
                    if *dashed {
                        chart
                            .draw_series(DashedLineSeries::new(pts, 8, 5, *st))
                            .map_err(de)?;
                    } else {
                        chart.draw_series(LineSeries::new(pts, *st)).map_err(de)?;
                    }
                    if let Some(y0) = p.first() {
                        chart
                            .draw_series([Circle::new((t0, *y0), 4, st.color.filled())])
                            .map_err(de)?;
                    }
                }
            }
        }
        let hmax = r.horizons.iter().copied().fold(0.0, f64::max);
        let mut keys: Vec<Key> = vec![("actual (noise-free)".into(), actual, false)];
        for (d, (st, dashed)) in designs.iter().zip(&styles) {
            keys.push((
                format!("{}, predicted {hmax} s open loop", d.design),
                *st,
                *dashed,
            ));
        }
        legend_strip(&strip, &keys)
    }
}

/// Example open-loop prediction traces against the noise-free outputs (rows: position outputs,
/// columns: the designs of [`trace_designs`]).
pub fn prediction_traces(
    report: &PredictionReport,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    prediction_traces_of(report, &trace_designs(report), path, format)
}

/// [`prediction_traces`] for the named designs.
pub fn prediction_traces_of(
    report: &PredictionReport,
    designs: &[String],
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    if designs.is_empty() {
        return Err(invalid("designs", "no design with prediction traces"));
    }
    for (i, name) in designs.iter().enumerate() {
        match report.designs.iter().find(|d| &d.design == name) {
            None => {
                return Err(invalid(
                    format!("designs[{i}]"),
                    format!("the report has no design {name:?}"),
                ))
            }
            Some(d) if d.traces.is_empty() => {
                return Err(invalid(
                    format!("designs[{i}]"),
                    format!("design {name:?} has no trace"),
                ))
            }
            Some(_) => {}
        }
    }
    if report.position_outputs.is_empty() {
        return Err(invalid(
            "position_outputs",
            "the report has no position output",
        ));
    }
    render(&PredictionTraces(report, designs.to_vec()), path, format)
}

// ---------------------------------------------------------------------------------------------
// LTR
// ---------------------------------------------------------------------------------------------

/// `max_i σ_i` per frequency.
fn sigma_max(s: &[Vec<f64>]) -> Vec<f64> {
    s.iter()
        .map(|row| row.iter().copied().fold(0.0, f64::max))
        .collect()
}

fn rho_label(rho: f64) -> String {
    format!("ρ = {rho:.0e}")
}

struct LtrLoops<'a>(&'a LtrReport);

impl Figure for LtrLoops<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            "Loop-transfer recovery: desired (DFL) vs actual (AFL) loop, largest singular value",
        )?;
        let panels = area.split_evenly((2, 1));
        let wr = log_range(positive(r.points.iter().flat_map(|p| &p.sweep.omega)));
        // The desired loop does not depend on ρ: draw it once unless the points disagree.
        let same_dfl = r.points.windows(2).all(|w| {
            w[0].sweep.omega == w[1].sweep.omega
                && sigma_max(&w[0].sweep.sigma_l_dfl)
                    .iter()
                    .zip(sigma_max(&w[1].sweep.sigma_l_dfl))
                    .all(|(a, b)| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300))
        });
        for (pi, panel) in panels.iter().enumerate() {
            let (dfl, afl, name, what): (fn(&_) -> _, fn(&_) -> _, _, _) = if pi == 0 {
                (
                    |s: &ltrmpc::tuning::LoopSweep| sigma_max(&s.sigma_l_dfl),
                    |s: &ltrmpc::tuning::LoopSweep| sigma_max(&s.sigma_l_afl),
                    "L",
                    "loop (broken at the plant output)",
                )
            } else {
                (
                    |s: &ltrmpc::tuning::LoopSweep| sigma_max(&s.sigma_t_dfl),
                    |s: &ltrmpc::tuning::LoopSweep| sigma_max(&s.sigma_t_afl),
                    "T",
                    "complementary sensitivity",
                )
            };
            let curves: Vec<(Vec<f64>, Vec<f64>)> = r
                .points
                .iter()
                .map(|p| (dfl(&p.sweep), afl(&p.sweep)))
                .collect();
            let e = extent(
                curves
                    .iter()
                    .flat_map(|(d, a)| d.iter().chain(a))
                    .map(|v| db(*v))
                    .collect::<Vec<_>>()
                    .iter(),
            );
            let e = e.map(|(lo, hi)| (lo.max(hi - 200.0), hi));
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("σ_max of the {what}"), font(16))
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(wr.clone().log_scale(), padded(e, 0.05))
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("ω (rad/s, log scale)")
                .y_desc(format!("σ_max({name}) (dB)"))
                .x_label_formatter(&log_label)
                .label_style(font(13))
                .axis_desc_style(font(15))
                .draw()
                .map_err(de)?;
            let zero = stroke(RGBColor(150, 150, 150), 1);
            chart
                .draw_series(LineSeries::new([(wr.start, 0.0), (wr.end, 0.0)], zero))
                .map_err(de)?;
            let dfl_style = stroke(BLACK, 3);
            let dfl_points = |p: &ltrmpc::study::LtrPoint, d: &[f64]| {
                series_points(
                    &p.sweep.omega,
                    &d.iter().map(|v| db(*v)).collect::<Vec<_>>(),
                )
            };
            // The desired loop(s): first for the legend, again after the actual loops so they
            // stay visible on top.
            for pass in 0..2 {
                for (k, (p, (d, a))) in r.points.iter().zip(&curves).enumerate() {
                    if k == 0 || !same_dfl {
                        let s = chart
                            .draw_series(DashedLineSeries::new(dfl_points(p, d), 10, 5, dfl_style))
                            .map_err(de)?;
                        if pass == 0 {
                            s.label(if same_dfl {
                                format!("desired {name}_DFL (all ρ)")
                            } else {
                                format!("desired {name}_DFL, {}", rho_label(p.rho))
                            })
                            .legend(dash_key(dfl_style));
                        }
                    }
                    if pass == 0 {
                        let st = stroke(color(k), 2);
                        chart
                            .draw_series(LineSeries::new(dfl_points(p, a), st))
                            .map_err(de)?
                            .label(format!("actual {name}_AFL, {}", rho_label(p.rho)))
                            .legend(line_key(st));
                    }
                }
            }
            legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        Ok(())
    }
}

fn check_ltr(r: &LtrReport) -> Result<(), PlotError> {
    if r.points.is_empty() {
        return Err(invalid("points", "the report has no ρ"));
    }
    for (i, p) in r.points.iter().enumerate() {
        let n = p.sweep.omega.len();
        if n == 0 {
            return Err(invalid(format!("points[{i}].sweep.omega"), "empty sweep"));
        }
        for (f, s) in [
            ("sigma_l_dfl", &p.sweep.sigma_l_dfl),
            ("sigma_l_afl", &p.sweep.sigma_l_afl),
            ("sigma_t_dfl", &p.sweep.sigma_t_dfl),
            ("sigma_t_afl", &p.sweep.sigma_t_afl),
        ] {
            if s.len() != n {
                return Err(invalid(
                    format!("points[{i}].sweep.{f}"),
                    format!("has {} frequencies, omega {n}", s.len()),
                ));
            }
        }
    }
    Ok(())
}

/// Largest singular value (dB) vs ω (log) of the desired loop `L_DFL` and of the actual loop
/// `L_AFL` for each ρ (top), and the same for `T_DFL`, `T_AFL` (bottom).
pub fn ltr_loops(report: &LtrReport, path: &Path, format: Format) -> Result<(), PlotError> {
    check_ltr(report)?;
    render(&LtrLoops(report), path, format)
}

/// Which error of an LTR point a series shows.
type PickError = fn(&ltrmpc::study::LtrPoint) -> Option<f64>;

struct LtrErrors<'a>(&'a LtrReport);

impl Figure for LtrErrors<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(root, "Loop-transfer recovery error vs the input weight ρ")?;
        let pts: Vec<_> = r.points.iter().filter(|p| p.rho > 0.0).collect();
        let xr = log_range(positive(pts.iter().map(|p| &p.rho)));
        let ys = pts
            .iter()
            .flat_map(|p| {
                [
                    Some(p.ltr_error),
                    Some(p.loop_error),
                    p.ltr_error_other_estimate,
                ]
            })
            .flatten()
            .collect::<Vec<_>>();
        let yr = log_range(positive(ys.iter()));
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(xr.log_scale(), yr.log_scale())
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("ρ (input weight, log scale)")
            .y_desc("error (log scale)")
            .x_label_formatter(&sci_label)
            .y_label_formatter(&log_label)
            .label_style(font(14))
            .axis_desc_style(font(16))
            .draw()
            .map_err(de)?;
        let mut sorted = pts.clone();
        sorted.sort_by(|a, b| a.rho.total_cmp(&b.rho));
        let series: [(&str, PickError); 3] = [
            ("e_LTR = max_ω σ_max(T_AFL − T_DFL)", |p| {
                Some(p.ltr_error)
            }),
            (
                "loop error max_ω σ_max(L_AFL − L_DFL)/σ_max(L_DFL)",
                |p| Some(p.loop_error),
            ),
            ("e_LTR with the other estimate", |p| {
                p.ltr_error_other_estimate
            }),
        ];
        for (k, (label, f)) in series.iter().enumerate() {
            let data: Vec<(f64, f64)> = sorted
                .iter()
                .filter_map(|p| f(p).map(|v| (p.rho, v)))
                .filter(|(_, v)| *v > 0.0 && v.is_finite())
                .collect();
            if data.is_empty() {
                continue;
            }
            let c = color(k);
            let st = stroke(c, 2);
            chart
                .draw_series(LineSeries::new(data.clone(), st))
                .map_err(de)?
                .label(*label)
                .legend(line_key(st));
            chart
                .draw_series(data.iter().map(|&p| Circle::new(p, 5, c.filled())))
                .map_err(de)?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// `e_LTR`, the relative loop error and (when given) `e_LTR` with the other estimate vs ρ,
/// log-log (ρ = 0 cannot be shown and is left out).
pub fn ltr_error(report: &LtrReport, path: &Path, format: Format) -> Result<(), PlotError> {
    if !report.points.iter().any(|p| p.rho > 0.0) {
        return Err(invalid("points", "no ρ > 0 to plot on a log axis"));
    }
    render(&LtrErrors(report), path, format)
}
