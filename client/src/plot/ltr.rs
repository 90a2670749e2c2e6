//! The figures of the loop-transfer-recovery sweep: the desired and actual loops per ρ, and the
//! recovery error against ρ.

use std::path::Path;

use ltrmpc::study::LtrReport;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    color, dash_key, db, extent, font, legend, line_key, log_label, log_range, padded, positive,
    sci_label, series_points, stroke, titled,
};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError};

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
        let (xr_lo, xr_hi) = (xr.start, xr.end);
        let ys = pts
            .iter()
            .flat_map(|p| {
                [
                    Some(p.ltr_error),
                    Some(p.loop_error),
                    p.ltr_error_other_estimate,
                    p.recovery
                        .as_ref()
                        .and_then(|r| r.structural_bound)
                        .map(|b| b.value),
                    p.recovery
                        .as_ref()
                        .and_then(|r| r.controlled_block_error)
                        .map(|b| b.value),
                    p.recovery.as_ref().map(|r| r.input_sensitivity_peak.value),
                    p.recovery.as_ref().map(|r| r.input_disk_margin.gain_margin),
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
            .y_desc("error, σ_max peak or gain margin (log scale)")
            .x_label_formatter(&sci_label)
            .y_label_formatter(&log_label)
            .label_style(font(14))
            .axis_desc_style(font(16))
            .draw()
            .map_err(de)?;
        let mut sorted = pts.clone();
        sorted.sort_by(|a, b| a.rho.total_cmp(&b.rho));
        let series: [(&str, PickError); 6] = [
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
            (
                "controlled-output block max_ω σ_max of (T_AFL − T_DFL)",
                |p| {
                    p.recovery
                        .as_ref()
                        .and_then(|r| r.controlled_block_error)
                        .map(|b| b.value)
                },
            ),
            ("plant input: peak σ_max(S_i)", |p| {
                p.recovery.as_ref().map(|r| r.input_sensitivity_peak.value)
            }),
            ("plant input: disk gain margin", |p| {
                p.recovery.as_ref().map(|r| r.input_disk_margin.gain_margin)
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
        // The structural bound max_ω σ_{m+1}(T_DFL) does not depend on ρ: one dashed line each.
        let mut bounds: Vec<f64> = sorted
            .iter()
            .filter_map(|p| p.recovery.as_ref().and_then(|r| r.structural_bound))
            .map(|b| b.value)
            .filter(|v| *v > 0.0 && v.is_finite())
            .collect();
        bounds.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs());
        let st = stroke(BLACK, 2);
        for (i, b) in bounds.iter().enumerate() {
            let s = chart
                .draw_series(DashedLineSeries::new([(xr_lo, *b), (xr_hi, *b)], 10, 5, st))
                .map_err(de)?;
            if i == 0 {
                s.label("structural bound of e_LTR, max_ω σ_(m+1)(T_DFL)")
                    .legend(dash_key(st));
            }
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// `e_LTR`, the relative loop error, (when given) `e_LTR` with the other estimate, the
/// controlled-output block error, the peak σ̄(S_i) and disk gain margin at the plant input vs ρ,
/// log-log, with the structural bound as a dashed line (ρ = 0 cannot be shown and is left out).
pub fn ltr_error(report: &LtrReport, path: &Path, format: Format) -> Result<(), PlotError> {
    if !report.points.iter().any(|p| p.rho > 0.0) {
        return Err(invalid("points", "no ρ > 0 to plot on a log axis"));
    }
    render(&LtrErrors(report), path, format)
}
