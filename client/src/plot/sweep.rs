//! The figure of `ltrmpc sweep`: the constrained-minus-baseline RMSE against the reference scale,
//! one line per solver and tuning, with the 95 % t-interval over the seeds as error bars.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{color, extent, legend, line_key, linear_mesh, merge, padded, stroke, titled};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError};
use crate::sweep::{SweepPoint, SweepReport};

struct Difference<'a> {
    /// The curves: label and points in scale order.
    curves: Vec<(String, Vec<&'a SweepPoint>)>,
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
        let all = || self.curves.iter().flat_map(|(_, c)| c.iter());
        let xs: Vec<f64> = all().map(|p| p.scale).collect();
        let ys: Vec<f64> = all()
            .flat_map(|p| {
                let d = &p.rmse_difference;
                [d.mean, d.low, d.high]
            })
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
        for (k, (label, pts)) in self.curves.iter().enumerate() {
            let st = stroke(color(k), 2);
            let line: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| p.rmse_difference.mean.is_finite())
                .map(|p| (p.scale, p.rmse_difference.mean))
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
            let bars = pts.iter().filter_map(|p| {
                let d = &p.rmse_difference;
                (d.low.is_finite() && d.high.is_finite())
                    .then(|| PathElement::new(vec![(p.scale, d.low), (p.scale, d.high)], st))
            });
            chart.draw_series(bars).map_err(de)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }
}

/// Draw the sweep's RMSE-difference figure to `path`.
pub fn sweep_difference(r: &SweepReport, path: &Path, format: Format) -> Result<(), PlotError> {
    if r.points.is_empty() {
        return Err(invalid("points", "no merged figures to plot"));
    }
    let mut curves: Vec<(String, Vec<&SweepPoint>)> = Vec::new();
    for p in &r.points {
        let label = format!("{}, ρ = {:e}, N = {}", p.solver, p.rho, p.horizon);
        match curves.iter_mut().find(|(l, _)| *l == label) {
            Some((_, c)) => c.push(p),
            None => curves.push((label, vec![p])),
        }
    }
    for (_, c) in &mut curves {
        c.sort_by(|a, b| a.scale.total_cmp(&b.scale));
    }
    render(
        &Difference {
            curves,
            baseline: &r.grid.baseline,
        },
        path,
        format,
    )
}
