//! The figures of the tracking study (paper Fig. 4): XY path, controlled outputs, inputs with the
//! actuator bounds, and the histogram of the per-step solve times.

use std::path::Path;

use ltrmpc::study::TrackingReport;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    color, dash_key, extent, font, headroom, legend, legend_strip, line_key, linear_mesh,
    log_label, log_range, merge, padded, positive, series_points, stroke, time_label, titled,
    with_case, Key, LinearChart, BOUND,
};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError, PAPER_STEP_BUDGET_US};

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
        let (lx, ly) = (output_limits(r, 0), output_limits(r, 1));
        if let Some((lo, hi, _)) = &lx {
            ex = merge(ex, extent([lo, hi]));
        }
        if let Some((lo, hi, _)) = &ly {
            ey = merge(ey, extent([lo, hi]));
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
            .build_cartesian_2d(xr.clone(), yr.clone())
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
        // The output limits: output 0's as vertical lines, output 1's as horizontal ones.
        let bst = stroke(BOUND, 2);
        let (x0, x1, y0, y1) = (xr.start, xr.end, yr.start, yr.end);
        for (limits, vertical) in [(lx, true), (ly, false)] {
            let Some((lo, hi, label)) = limits else {
                continue;
            };
            let mut labelled = false;
            for b in [lo, hi].into_iter().filter(|b| b.is_finite()) {
                let line = if vertical {
                    [(b, y0), (b, y1)]
                } else {
                    [(x0, b), (x1, b)]
                };
                let s = chart
                    .draw_series(DashedLineSeries::new(line, 10, 6, bst))
                    .map_err(de)?;
                if !labelled {
                    s.label(label.clone()).legend(dash_key(bst));
                    labelled = true;
                }
            }
        }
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
        let bst = stroke(BOUND, 2);
        for (i, panel) in panels.iter().enumerate() {
            let limits = output_limits(r, i);
            let mut e = extent(&r.reference[i]);
            for run in &r.runs {
                e = merge(e, extent(&run.z[i]));
            }
            if let Some((lo, hi, _)) = &limits {
                e = merge(e, extent([lo, hi]));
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
            if let Some((lo, hi, label)) = limits {
                let mut labelled = false;
                for b in [lo, hi].into_iter().filter(|b| b.is_finite()) {
                    let s = chart
                        .draw_series(DashedLineSeries::new(
                            [(tr.start, b), (tr.end, b)],
                            10,
                            6,
                            bst,
                        ))
                        .map_err(de)?;
                    if !labelled {
                        s.label(label.clone()).legend(dash_key(bst));
                        labelled = true;
                    }
                }
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// The controller's limits on controlled output `i` with a legend label, when one side is finite.
fn output_limits(r: &TrackingReport, i: usize) -> Option<(f64, f64, String)> {
    let o = r.output_bounds.as_ref()?;
    let (lo, hi) = (*o.lower().get(i)?, *o.upper().get(i)?);
    if !(lo.is_finite() || hi.is_finite()) {
        return None;
    }
    let w = o.soft_weight().get(i).copied().unwrap_or(0.0);
    let kind = if w > 0.0 {
        format!("soft, weight {w}")
    } else {
        "hard".to_string()
    };
    Some((lo, hi, format!("limits of z_{i}: [{lo}, {hi}] ({kind})")))
}

/// Per controlled output, one panel of `z_i(t)` of each solver against `r_i(t)`, with the
/// controller's output limits (dashed) when it has them.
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
