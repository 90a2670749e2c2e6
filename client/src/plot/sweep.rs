//! The figure of `ltrmpc sweep`: the constrained-minus-baseline RMSE against the reference scale,
//! one line per solver and tuning, with the 95 % t-interval over the seeds as error bars.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{color, extent, legend, line_key, linear_mesh, merge, padded, stroke, titled};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError};

/// One merged point of a sweep curve: the reference scale and the RMSE difference's mean and
/// 95 % interval over the seeds (the ends `NaN` with one seed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DifferencePoint {
    /// Reference scale.
    pub scale: f64,
    /// Mean difference.
    pub mean: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end of the interval.
    pub high: f64,
}

/// One curve of the sweep figure: a solver and tuning, its points.
#[derive(Debug, Clone, PartialEq)]
pub struct DifferenceCurve {
    /// The legend entry.
    pub label: String,
    /// The points (any order; drawn in scale order).
    pub points: Vec<DifferencePoint>,
}

struct Difference<'a> {
    curves: Vec<DifferenceCurve>,
    baseline: &'a str,
}

impl Figure for Difference<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let area = titled(
            root,
            &format!(
                "Constrained minus baseline ({}) RMSE against the reference scale",
                self.baseline
            ),
        )?;
        let all = || self.curves.iter().flat_map(|c| c.points.iter());
        let xs: Vec<f64> = all().map(|p| p.scale).collect();
        let ys: Vec<f64> = all()
            .flat_map(|d| [d.mean, d.low, d.high])
            .filter(|v| v.is_finite())
            .chain([0.0])
            .collect();
        let mut chart = ChartBuilder::on(&area)
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d(
                padded(extent(&xs), 0.05),
                padded(merge(extent(&ys), None), 0.08),
            )
            .map_err(de)?;
        linear_mesh(
            &mut chart,
            "reference scale (1 = the 2 m normal square; size, velocity, acceleration, jerk × scale)",
            "RMSE difference (m), mean and 95 % interval over seeds",
        )?;
        let x = chart.x_range();
        chart
            .draw_series(LineSeries::new(
                [(x.start, 0.0), (x.end, 0.0)],
                stroke(RGBColor(150, 150, 150), 1),
            ))
            .map_err(de)?;
        for (k, curve) in self.curves.iter().enumerate() {
            let (label, pts) = (&curve.label, &curve.points);
            let st = stroke(color(k), 2);
            let line: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| p.mean.is_finite())
                .map(|p| (p.scale, p.mean))
                .collect();
            chart
                .draw_series(LineSeries::new(line.clone(), st))
                .map_err(de)?
                .label(label.clone())
                .legend(line_key(st));
            chart
                .draw_series(
                    line.iter()
                        .map(|&(x, y)| Circle::new((x, y), 4, st.filled())),
                )
                .map_err(de)?;
            // The interval as a vertical bar through each mean.
            let bars = pts
                .iter()
                .filter(|d| d.low.is_finite() && d.high.is_finite())
                .map(|d| PathElement::new(vec![(d.scale, d.low), (d.scale, d.high)], st));
            chart.draw_series(bars).map_err(de)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }
}

/// Draw the sweep's RMSE-difference figure (solvers minus `baseline`) to `path`.
pub fn sweep_difference(
    curves: &[DifferenceCurve],
    baseline: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    if curves.iter().all(|c| c.points.is_empty()) {
        return Err(invalid("points", "no merged figures to plot"));
    }
    let mut curves = curves.to_vec();
    for c in &mut curves {
        c.points.sort_by(|a, b| a.scale.total_cmp(&b.scale));
    }
    render(&Difference { curves, baseline }, path, format)
}
