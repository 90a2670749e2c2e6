//! The figures of the prediction study (paper Fig. 3): position RMSE per observer design and
//! horizon, and example open-loop prediction traces.

use std::path::Path;

use ltrmpc::study::{DesignPrediction, PredictionReport};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    color, extent, font, legend, legend_strip, merge, padded, series_points, stroke, titled, Key,
};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError};

/// Whether a design name is one of the Kalman baselines (`kalman_*`).
pub fn is_kalman(design: &str) -> bool {
    design.starts_with("kalman")
}

struct PredictionRmse<'a>(&'a PredictionReport, Option<&'a str>);

/// The bar of each design and horizon, m: the mean over the seeds when the report has them (with
/// the 95 % interval), else the single run's RMSE.
fn bars(r: &PredictionReport, design: &DesignPrediction) -> Vec<(f64, Option<(f64, f64)>)> {
    let over_seeds = r
        .seeds
        .as_ref()
        .and_then(|s| s.designs.iter().find(|d| d.design == design.design))
        .filter(|d| d.position_rmse.len() == design.position_rmse.len());
    match over_seeds {
        Some(d) => d
            .position_rmse
            .iter()
            .map(|iv| (iv.mean, Some((iv.low, iv.high))))
            .collect(),
        None => design.position_rmse.iter().map(|&v| (v, None)).collect(),
    }
}

impl Figure for PredictionRmse<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let seeds = r.seeds.as_ref().map_or(1, |s| s.seeds.len());
        let mut title = if seeds > 1 {
            format!(
                "Open-loop prediction: position RMSE per design and horizon, mean over {seeds} \
                 seeds with its 95 % interval"
            )
        } else {
            "Open-loop prediction: position RMSE per observer design and horizon".to_string()
        };
        if let Some(plant) = self.1 {
            title = format!("{title} ({plant})");
        }
        let area = titled(root, &title)?;
        let designs: Vec<_> = r.designs.iter().filter(|d| d.skipped.is_none()).collect();
        let values: Vec<_> = designs.iter().map(|d| bars(r, d)).collect();
        let nh = r.horizons.len();
        let top = values
            .iter()
            .flatten()
            .flat_map(|(v, iv)| [Some(*v), iv.map(|i| i.1)])
            .flatten()
            .filter(|v| v.is_finite())
            .fold(0.0_f64, |a, v| a.max(v * 1e3));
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
        for (j, (d, vals)) in designs.iter().zip(&values).enumerate() {
            let c = color(j);
            let style = if is_kalman(&d.design) {
                c.mix(0.45).filled()
            } else {
                c.filled()
            };
            let x0 = |h: usize| h as f64 - 0.4 + j as f64 * width;
            chart
                .draw_series(
                    vals.iter()
                        .enumerate()
                        .filter(|(_, (v, _))| v.is_finite())
                        .map(|(h, (v, _))| {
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
                    vals.iter()
                        .enumerate()
                        .filter(|(_, (v, _))| v.is_finite())
                        .map(|(h, (v, _))| {
                            Rectangle::new(
                                [(x0(h), 0.0), (x0(h) + 0.92 * width, v * 1e3)],
                                stroke(BLACK, 1),
                            )
                        }),
                )
                .map_err(de)?;
            // The 95 % interval over the seeds: an error bar with whiskers.
            let whisker = 0.2 * width;
            chart
                .draw_series(
                    vals.iter()
                        .enumerate()
                        .filter_map(|(h, (_, iv))| iv.map(|i| (h, i)))
                        .filter(|(_, (lo, hi))| lo.is_finite() && hi.is_finite())
                        .flat_map(|(h, (lo, hi))| {
                            let xc = x0(h) + 0.46 * width;
                            let (lo, hi) = (lo.max(0.0) * 1e3, hi * 1e3);
                            [
                                vec![(xc, lo), (xc, hi)],
                                vec![(xc - whisker, lo), (xc + whisker, lo)],
                                vec![(xc - whisker, hi), (xc + whisker, hi)],
                            ]
                        })
                        .map(|pts| PathElement::new(pts, stroke(BLACK, 2))),
                )
                .map_err(de)?;
            // The value over each bar.
            let centre = TextStyle::from(font(13)).pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Bottom,
            ));
            chart
                .draw_series(
                    vals.iter()
                        .enumerate()
                        .filter(|(_, (v, _))| v.is_finite())
                        .map(|(h, (v, iv))| {
                            let above = iv.map_or(*v, |i| i.1.max(*v));
                            Text::new(
                                format!("{:.1}", v * 1e3),
                                (x0(h) + 0.46 * width, above * 1e3 + 0.01 * top),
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
/// Kalman baselines are drawn lighter (paper Fig. 3). With seeds: the mean over the seeds with its
/// 95 % interval as an error bar.
pub fn prediction_rmse(
    report: &PredictionReport,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    prediction_rmse_on(report, None, path, format)
}

/// [`prediction_rmse`] with the true plant of the study named in the title.
pub fn prediction_rmse_on(
    report: &PredictionReport,
    plant: Option<&str>,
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
    render(&PredictionRmse(report, plant), path, format)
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
