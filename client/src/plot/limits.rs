//! The figures of a tracking study whose controller has rate or output limits: the input increments
//! `Δu(k)` per solver against the rate limits, and the slack the controller reported.

use std::path::Path;

use ltrmpc::study::TrackingReport;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    color, extent, font, legend, legend_strip, line_key, linear_mesh, merge, padded, series_points,
    stroke, titled, with_case, Key, BOUND,
};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError};

/// The increments `u(k) − u(k−1)` of one input, `u(−1) = 0` (the session's start), as the
/// study's limit metrics take them.
pub fn increments(u: &[f64]) -> Vec<f64> {
    let mut prev = 0.0;
    u.iter()
        .map(|&v| {
            let d = v - prev;
            prev = v;
            d
        })
        .collect()
}

struct Rates<'a>(&'a TrackingReport, &'a str);

impl Figure for Rates<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            &with_case(
                "Tracking: input increments Δu_i(k) = u_i(k) − u_i(k−1) vs the rate limits",
                self.1,
            ),
        )?;
        let Some(rate) = r.rate_bounds.as_ref() else {
            return Ok(());
        };
        let (_, h) = area.dim_in_pixel();
        let (grid, strip) = area.split_vertically(h.saturating_sub(36));
        let m = r.runs[0].u_commanded.len();
        let cols = r.runs.len();
        let panels = grid.split_evenly((m, cols));
        let tr = padded(extent(&r.time), 0.0);
        let cmd_style = stroke(RGBColor(120, 120, 120), 1);
        let bst = stroke(BOUND, 2);
        for i in 0..m {
            let (lo, hi) = (
                rate.lower().get(i).copied().unwrap_or(f64::NEG_INFINITY),
                rate.upper().get(i).copied().unwrap_or(f64::INFINITY),
            );
            let series: Vec<(Vec<f64>, Vec<f64>)> = r
                .runs
                .iter()
                .map(|run| {
                    (
                        run.u_commanded
                            .get(i)
                            .map_or_else(Vec::new, |u| increments(u)),
                        run.u_applied
                            .get(i)
                            .map_or_else(Vec::new, |u| increments(u)),
                    )
                })
                .collect();
            // One y range per input across solvers, so the columns compare at a glance.
            let mut e = extent([lo, hi].iter());
            for (c, a) in &series {
                e = merge(e, merge(extent(c), extent(a)));
            }
            let yr = padded(e, 0.08);
            for (j, (run, (c, a))) in r.runs.iter().zip(&series).enumerate() {
                let mut chart = ChartBuilder::on(&panels[i * cols + j])
                    .caption(format!("{}: Δu_{i}", run.solver), font(16))
                    .margin(8)
                    .x_label_area_size(40)
                    .y_label_area_size(60)
                    .build_cartesian_2d(tr.clone(), yr.clone())
                    .map_err(de)?;
                chart
                    .configure_mesh()
                    .x_desc("time (s)")
                    .y_desc(format!("Δu_{i} per sample"))
                    .label_style(font(13))
                    .axis_desc_style(font(14))
                    .draw()
                    .map_err(de)?;
                for b in [lo, hi].into_iter().filter(|b| b.is_finite()) {
                    chart
                        .draw_series(DashedLineSeries::new(
                            [(tr.start, b), (tr.end, b)],
                            10,
                            6,
                            bst,
                        ))
                        .map_err(de)?;
                }
                chart
                    .draw_series(LineSeries::new(series_points(&r.time, c), cmd_style))
                    .map_err(de)?;
                chart
                    .draw_series(LineSeries::new(
                        series_points(&r.time, a),
                        stroke(color(j), 2),
                    ))
                    .map_err(de)?;
            }
        }
        let mut keys: Vec<Key> = vec![("commanded Δu".into(), cmd_style, false)];
        for (j, run) in r.runs.iter().enumerate() {
            keys.push((
                format!("applied Δu, {}", run.solver),
                stroke(color(j), 2),
                false,
            ));
        }
        let limits: Vec<String> = (0..m)
            .map(|i| {
                format!(
                    "[{}, {}]",
                    rate.lower().get(i).copied().unwrap_or(f64::NAN),
                    rate.upper().get(i).copied().unwrap_or(f64::NAN)
                )
            })
            .collect();
        let label = if limits.windows(2).all(|w| w[0] == w[1]) {
            format!(
                "rate limits {}",
                limits.first().cloned().unwrap_or_default()
            )
        } else {
            format!("rate limits {}", limits.join(", "))
        };
        keys.push((label, bst, true));
        legend_strip(&strip, &keys)
    }
}

/// The increments `Δu_i(k)` per solver (rows: inputs, columns: solvers): commanded (grey) and
/// applied (colour), with the controller's rate limits as dashed lines. Needs rate limits in the
/// report.
pub fn tracking_rates(
    report: &TrackingReport,
    case: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    if report.runs.is_empty() {
        return Err(invalid("runs", "the report has no solver run"));
    }
    if report.time.is_empty() {
        return Err(invalid("time", "the report has no sample"));
    }
    if report.rate_bounds.is_none() {
        return Err(invalid(
            "rate_bounds",
            "the controller of the report has no rate limits",
        ));
    }
    if report.runs[0].u_commanded.is_empty() {
        return Err(invalid("runs[0].u_commanded", "the report has no input"));
    }
    render(&Rates(report, case), path, format)
}

/// Whether some run reported a positive slack (the slack figure has something to show).
pub fn has_slack(report: &TrackingReport) -> bool {
    report
        .runs
        .iter()
        .filter_map(|r| r.limits.as_ref())
        .any(|l| l.largest_slack > 0.0)
}

struct Slack<'a>(&'a TrackingReport, &'a str);

impl Figure for Slack<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(
            root,
            &with_case(
                "Tracking: largest slack of the softened output limits per step",
                self.1,
            ),
        )?;
        let tr = padded(extent(&r.time), 0.0);
        let mut e = Some((0.0, 0.0));
        for l in r.runs.iter().filter_map(|run| run.limits.as_ref()) {
            e = merge(e, extent(&l.slack_max));
        }
        let (lo, hi) = e.unwrap_or((0.0, 1.0));
        let yr = lo..(hi + 0.35 * (hi - lo).max(1e-9));
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(tr, yr)
            .map_err(de)?;
        linear_mesh(&mut chart, "time (s)", "slack_max (units of z)")?;
        for (j, run) in r.runs.iter().enumerate() {
            let Some(l) = run.limits.as_ref() else {
                continue;
            };
            let st = stroke(color(j), 2);
            chart
                .draw_series(LineSeries::new(series_points(&r.time, &l.slack_max), st))
                .map_err(de)?
                .label(format!(
                    "{}: max {:.4}, mean {:.4}",
                    run.solver, l.largest_slack, l.mean_slack
                ))
                .legend(line_key(st));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// The `slack_max` each solver's controller reported per step (units of the controlled outputs).
/// Needs a run with a positive slack.
pub fn tracking_slack(
    report: &TrackingReport,
    case: &str,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    if report.time.is_empty() {
        return Err(invalid("time", "the report has no sample"));
    }
    if !has_slack(report) {
        return Err(invalid(
            "runs[].limits.slack_max",
            "no run reported a positive slack",
        ));
    }
    render(&Slack(report, case), path, format)
}
