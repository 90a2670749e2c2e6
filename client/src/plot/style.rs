//! The look the figures share: series colours, the figures' fonts, strokes, axis ranges and
//! labels, legends, title strips and the mesh of a linear chart.

use std::ops::Range;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::{de, DrawFailure, Drawn, FAMILY};

/// Series colours (the "tab10" palette without its red, which is kept for the bounds and the
/// paper's time budget).
pub(super) const COLORS: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The colour of series `i`.
pub(super) fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// The colour of the actuator bounds.
pub(super) const BOUND: RGBColor = RGBColor(200, 0, 0);

pub(super) fn font(size: u32) -> FontDesc<'static> {
    (FAMILY, size).into_font()
}

pub(super) fn stroke(c: RGBColor, w: u32) -> ShapeStyle {
    c.stroke_width(w)
}

/// Finite min and max of `values`.
pub(super) fn extent<'a>(values: impl IntoIterator<Item = &'a f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

pub(super) fn merge(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// A linear axis range around `(lo, hi)` with `frac` padding (widened when degenerate).
pub(super) fn padded(e: Option<(f64, f64)>, frac: f64) -> Range<f64> {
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
pub(super) fn log_range(e: Option<(f64, f64)>) -> Range<f64> {
    let (lo, hi) = e.unwrap_or((1.0, 10.0));
    let (lo, hi) = if hi / lo < 1.0001 {
        (lo / 2.0, hi * 2.0)
    } else {
        (lo, hi)
    };
    (lo / 10f64.powf(0.25))..(hi * 10f64.powf(0.25))
}

/// Positive finite values.
pub(super) fn positive<'a>(values: impl IntoIterator<Item = &'a f64>) -> Option<(f64, f64)> {
    extent(values.into_iter().filter(|v| **v > 0.0))
}

/// `1e-3`, `0.01`, `10`, `1e4`: short labels of a log axis.
pub(super) fn log_label(v: &f64) -> String {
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
pub(super) fn sci_label(v: &f64) -> String {
    format!("{v:.0e}")
}

/// A linear range around `e` with `top` of the span added above (room for a legend box).
pub(super) fn headroom(e: Option<(f64, f64)>, top: f64) -> Range<f64> {
    let r = padded(e, 0.06);
    let span = r.end - r.start;
    r.start..(r.end + top * span)
}

/// One entry of a figure-wide legend strip: label, style, dashed.
pub(super) type Key = (String, ShapeStyle, bool);

/// A legend strip: the entries side by side, centred, in `area` (pixel coordinates).
pub(super) fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    keys: &[Key],
) -> Drawn {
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

pub(super) fn db(x: f64) -> f64 {
    20.0 * x.max(1e-300).log10()
}

/// The legend box of a chart, in the corner given.
pub(super) fn legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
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
pub(super) fn line_key(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style)
}

/// A legend entry drawn as a dashed line.
pub(super) fn dash_key(
    style: ShapeStyle,
) -> impl Fn((i32, i32)) -> DashedPathElement<std::vec::IntoIter<(i32, i32)>, i32> {
    move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 24, y)], 5, 3, style)
}

pub(super) fn series_points(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    t.iter()
        .zip(v)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect()
}

/// A title strip over the figure; returns the area below it.
pub(super) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawFailure> {
    root.titled(title, font(24)).map_err(de)
}

pub(super) fn with_case(base: &str, case: &str) -> String {
    if case.is_empty() {
        base.to_string()
    } else {
        format!("{base} ({case})")
    }
}

/// A linear chart of `f64` against `f64`.
pub(super) type LinearChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The mesh of a linear chart with the axis descriptions, in the figures' fonts.
pub(super) fn linear_mesh<'a, DB: DrawingBackend + 'a>(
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
