//! The loop-shape figures of a tuning (`ltrmpc tune FILE --plot DIR`, the Python client's
//! `plot_loops`): the observer loop Ψ_k J_k against the target ω_B/ω with the shaped plant, the
//! plant and the achieved loop G K; S and T designed and achieved; the observer and closed-loop
//! poles in the z-plane with γ, γ_min and the other figures of the design.

use std::path::{Path, PathBuf};

use ltrmpc::tuning::EstimateForm;
use ltrmpc_proto::v1 as pb;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    color, dash_key, db, font, headroom, legend, line_key, log_label, log_range, positive, stroke,
    titled,
};
use super::{de, invalid, render, Drawn, Figure, Format, PlotError};
use crate::loops::{design_of, tuning_loops, TuningLoops};

/// Lowest level drawn below the top of a loop panel, dB (rounding noise lies far below it).
const DB_SPAN: f64 = 200.0;

/// The grey of the plant and the 0 dB line.
const GREY: RGBColor = RGBColor(150, 150, 150);

/// The runs of consecutive points of `(ω, dB)` at or above `floor` (a curve leaving the chart
/// is cut, not clamped to its edge).
fn segments(omega: &[f64], v: impl Iterator<Item = f64>, floor: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (w, y) in omega.iter().zip(v) {
        if y.is_finite() && y >= floor && w.is_finite() && *w > 0.0 {
            if let Some(last) = out.last_mut() {
                last.push((*w, y));
            }
        } else if out.last().is_some_and(|s| !s.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// Column `i` of per-frequency singular values, in dB.
fn column(s: &[Vec<f64>], i: usize) -> impl Iterator<Item = f64> + '_ {
    s.iter()
        .map(move |row| row.get(i).copied().map_or(f64::NAN, db))
}

/// One family of curves: σ_i for i < `count` of `values`, one style, one legend entry.
struct Family<'a> {
    label: String,
    values: &'a [Vec<f64>],
    count: usize,
    style: ShapeStyle,
    dashed: bool,
}

fn draw_families<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    omega: &[f64],
    families: &[Family<'_>],
    floor_span: f64,
    legend_at: SeriesLabelPosition,
) -> Drawn {
    let all: Vec<f64> = families
        .iter()
        .flat_map(|f| (0..f.count).flat_map(move |i| column(f.values, i)))
        .filter(|v| v.is_finite())
        .collect();
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let (lo, hi) = if hi.is_finite() {
        (lo.max(hi - floor_span), hi)
    } else {
        (-20.0, 20.0)
    };
    let wr = log_range(positive(omega.iter()));
    let yr = headroom(Some((lo, hi)), 0.35);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, font(16))
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(wr.clone().log_scale(), yr.clone())
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("ω (rad/s, log scale)")
        .y_desc("singular value (dB)")
        .x_label_formatter(&log_label)
        .label_style(font(13))
        .axis_desc_style(font(15))
        .draw()
        .map_err(de)?;
    chart
        .draw_series(LineSeries::new(
            [(wr.start, 0.0), (wr.end, 0.0)],
            stroke(GREY, 1),
        ))
        .map_err(de)?;
    for f in families {
        let mut labelled = false;
        for i in 0..f.count {
            for seg in segments(omega, column(f.values, i), yr.start) {
                let s = if f.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(seg, 8, 5, f.style))
                        .map_err(de)?
                } else {
                    chart
                        .draw_series(LineSeries::new(seg, f.style))
                        .map_err(de)?
                };
                if !labelled {
                    labelled = true;
                    if f.dashed {
                        s.label(f.label.clone()).legend(dash_key(f.style));
                    } else {
                        s.label(f.label.clone()).legend(line_key(f.style));
                    }
                }
            }
        }
    }
    legend(&mut chart, legend_at)
}

/// "γ = 2.345, γ_min = 2.132" (or that the observer is not loop-shaped).
fn gamma_text(d: &pb::Diagnostics) -> String {
    if d.gamma > 0.0 {
        format!("γ = {:.4}, γ_min = {:.4}", d.gamma, d.gamma_min)
    } else {
        "Kalman observer (no γ)".to_string()
    }
}

struct LoopShape<'a>(&'a TuningLoops);

impl Figure for LoopShape<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let s = &r.sweep;
        let area = titled(
            root,
            &format!("Loop shape of the tuning: {}", gamma_text(&r.diagnostics)),
        )?;
        let panels = area.split_evenly((2, 1));
        let l = s.sigma_l_dfl.first().map_or(0, Vec::len);
        let m = r.ninputs;
        let target: Vec<Vec<f64>> = match r.bandwidth {
            Some(wb) => s.omega.iter().map(|w| vec![wb / w]).collect(),
            None => Vec::new(),
        };
        let mut top = Vec::new();
        // The target first: the shaped plant of the inverse weight equals it and is drawn over it.
        if let Some(wb) = r.bandwidth {
            top.push(Family {
                label: format!("target ω_B/ω, ω_B = {wb} rad/s"),
                values: &target,
                count: 1,
                style: stroke(BLACK, 2),
                dashed: false,
            });
        }
        top.push(Family {
            label: "σ(Ψ_k J_k), observer loop (designed)".into(),
            values: &s.sigma_l_dfl,
            count: l,
            style: stroke(color(0), 2),
            dashed: false,
        });
        if let Some(gs) = &r.sigma_shaped {
            top.push(Family {
                label: "σ(G_s), shaped plant W2 Ψ W1 (continuous)".into(),
                values: gs,
                count: gs.first().map_or(0, Vec::len),
                style: stroke(color(2), 2),
                dashed: true,
            });
        }
        // G and G K have rank ≤ m: their other singular values are rounding noise, not drawn.
        top.push(Family {
            label: "σ(G K), achieved by the unconstrained MPC".into(),
            values: &s.sigma_l_afl,
            count: m.min(l),
            style: stroke(color(1), 2),
            dashed: true,
        });
        top.push(Family {
            label: "σ(G), plant".into(),
            values: &r.sigma_plant,
            count: m.min(l),
            style: stroke(GREY, 2),
            dashed: false,
        });
        draw_families(
            &panels[0],
            "Loops broken at the measured outputs",
            &s.omega,
            &top,
            DB_SPAN,
            SeriesLabelPosition::UpperRight,
        )?;
        let bottom = [
            Family {
                label: "σ_max(S), designed".into(),
                values: &r.sigma_s_dfl,
                count: 1,
                style: stroke(color(2), 2),
                dashed: false,
            },
            Family {
                label: "σ_max(T), designed".into(),
                values: &s.sigma_t_dfl,
                count: 1,
                style: stroke(color(3), 2),
                dashed: false,
            },
            Family {
                label: "σ_max(S), achieved".into(),
                values: &s.sigma_s_afl,
                count: 1,
                style: stroke(color(2), 2),
                dashed: true,
            },
            Family {
                label: "σ_max(T), achieved".into(),
                values: &s.sigma_t_afl,
                count: 1,
                style: stroke(color(3), 2),
                dashed: true,
            },
        ];
        draw_families(
            &panels[1],
            &format!(
                "Sensitivity S and complementary sensitivity T; e_LTR = max σ_max(T_AFL − T_DFL) \
                 = {:.4} on this grid",
                s.ltr_error
            ),
            &s.omega,
            &bottom,
            80.0,
            SeriesLabelPosition::UpperRight,
        )
    }
}

struct Poles<'a>(&'a TuningLoops);

/// The text lines of the design figures beside the pole map.
fn design_lines(r: &TuningLoops) -> Vec<String> {
    let d = &r.diagnostics;
    let rho = |p: &[(f64, f64)]| p.iter().map(|z| z.0.hypot(z.1)).fold(0.0, f64::max);
    let mut lines = vec![
        gamma_text(d),
        format!("e_LTR (server's grid) = {:.4e}", d.ltr_error),
        format!("e_LTR (this grid) = {:.4e}", r.sweep.ltr_error),
        format!(
            "DFL discretisation error = {:.3e}",
            d.dfl_discretization_error
        ),
        format!("observer spectral radius = {:.6}", rho(&r.observer_poles)),
        format!(
            "closed-loop spectral radius = {:.6}",
            rho(&r.closed_loop_poles)
        ),
        format!(
            "Ts = {} s, N = {}, {} estimate",
            r.sample_time,
            r.horizon,
            match r.estimate {
                EstimateForm::Filtered => "filtered",
                EstimateForm::Predicted => "predicted",
            }
        ),
    ];
    for w in d.warnings.iter().take(6) {
        let mut line = String::from("warning: ");
        for word in w.split_whitespace() {
            if line.chars().count() + word.chars().count() > 44 {
                lines.push(std::mem::replace(&mut line, String::from("   ")));
            }
            line.push(' ');
            line.push_str(word);
        }
        lines.push(line);
    }
    lines
}

impl Figure for Poles<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let r = self.0;
        let area = titled(root, "Observer and closed-loop poles (z-plane)")?;
        let (w, h) = area.dim_in_pixel();
        let (map, text) = area.split_horizontally(h.min(w * 2 / 3));
        let reach = r
            .observer_poles
            .iter()
            .chain(&r.closed_loop_poles)
            .map(|z| z.0.abs().max(z.1.abs()))
            .filter(|v| v.is_finite())
            .fold(1.0, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&map)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(-reach..reach, -reach..reach)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("Re z")
            .y_desc("Im z")
            .x_label_formatter(&|v: &f64| format!("{:.1}", v + 0.0))
            .y_label_formatter(&|v: &f64| format!("{:.1}", v + 0.0))
            .label_style(font(13))
            .axis_desc_style(font(15))
            .draw()
            .map_err(de)?;
        let circle: Vec<(f64, f64)> = (0..=400)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 400.0;
                (t.cos(), t.sin())
            })
            .collect();
        chart
            .draw_series(LineSeries::new(circle, stroke(GREY, 1)))
            .map_err(de)?
            .label("unit circle")
            .legend(line_key(stroke(GREY, 1)));
        let obs = stroke(color(0), 2);
        chart
            .draw_series(r.observer_poles.iter().map(|&p| Cross::new(p, 6, obs)))
            .map_err(de)?
            .label("observer poles eig(A − L C)")
            .legend(move |(x, y)| Cross::new((x + 12, y), 6, obs));
        let cl = stroke(color(1), 2);
        chart
            .draw_series(r.closed_loop_poles.iter().map(|&p| Circle::new(p, 5, cl)))
            .map_err(de)?
            .label("nominal closed-loop poles")
            .legend(move |(x, y)| Circle::new((x + 12, y), 5, cl));
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        let style = TextStyle::from(font(16)).color(&BLACK);
        for (i, line) in design_lines(r).iter().enumerate() {
            text.draw(&Text::new(
                line.clone(),
                (10, 40 + 26 * i as i32),
                style.clone(),
            ))
            .map_err(de)?;
        }
        Ok(())
    }
}

fn check(r: &TuningLoops) -> Result<(), PlotError> {
    let n = r.sweep.omega.len();
    if n == 0 {
        return Err(invalid("omega", "empty frequency grid"));
    }
    for (f, v) in [
        ("sigma_l_dfl", &r.sweep.sigma_l_dfl),
        ("sigma_l_afl", &r.sweep.sigma_l_afl),
        ("sigma_t_dfl", &r.sweep.sigma_t_dfl),
        ("sigma_t_afl", &r.sweep.sigma_t_afl),
        ("sigma_s_afl", &r.sweep.sigma_s_afl),
        ("sigma_s_dfl", &r.sigma_s_dfl),
        ("sigma_plant", &r.sigma_plant),
    ] {
        if v.len() != n {
            return Err(invalid(
                f,
                format!("has {} frequencies, omega {n}", v.len()),
            ));
        }
    }
    Ok(())
}

/// σ of the observer loop against the target ω_B/ω with the shaped plant, σ(G K) and σ(G)
/// (top), σ_max of S and T designed and achieved (bottom); γ and γ_min in the title.
pub fn loop_shape(loops: &TuningLoops, path: &Path, format: Format) -> Result<(), PlotError> {
    check(loops)?;
    render(&LoopShape(loops), path, format)
}

/// The observer and nominal closed-loop poles in the z-plane with the unit circle, beside γ,
/// γ_min, e_LTR and the other figures of the design.
pub fn tuning_poles(loops: &TuningLoops, path: &Path, format: Format) -> Result<(), PlotError> {
    render(&Poles(loops), path, format)
}

/// Write the loop-shape figures of the tuning of `req` answered by `resp` into `dir` (created if
/// missing): `loop_shape.EXT` ([`loop_shape`]) and `poles.EXT` ([`tuning_poles`]). Returns the
/// files written.
pub fn tune_plots(
    req: &pb::TuneRequest,
    resp: &pb::TuneResponse,
    dir: &Path,
    format: Format,
) -> Result<Vec<PathBuf>, PlotError> {
    let as_plot = |e: crate::loops::LoopsError| invalid(e.field, e.reason);
    let design = design_of(req).map_err(as_plot)?;
    let loops = tuning_loops(resp, &design, None).map_err(as_plot)?;
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Draw {
        path: dir.display().to_string(),
        reason: e.to_string(),
    })?;
    let ext = format.extension();
    let shape = dir.join(format!("loop_shape.{ext}"));
    let poles = dir.join(format!("poles.{ext}"));
    loop_shape(&loops, &shape, format)?;
    tuning_poles(&loops, &poles, format)?;
    Ok(vec![shape, poles])
}
