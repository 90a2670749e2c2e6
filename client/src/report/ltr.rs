//! Section (c): loop-transfer recovery, how close the actual loop comes to the desired one over
//! the ρ sweep.

use std::fmt::Write as _;

use ltrmpc::study::LtrReport;

use super::words::{num, relative_change};

/// Numerical rank of a vector of singular values (those above `1e-6·σ_max`).
fn numerical_rank(s: &[f64]) -> usize {
    let top = s.iter().copied().fold(0.0, f64::max);
    s.iter().filter(|v| **v > 1e-6 * top).count()
}

/// What the ρ sweep says, for the sentences of section (c).
#[derive(Debug, Clone, PartialEq)]
pub struct LtrFinding {
    /// `(ρ, e_LTR, loop error)` sorted by decreasing ρ.
    pub points: Vec<(f64, f64, f64)>,
    /// Whether `e_LTR` never increases as ρ decreases (1e-9 relative slack).
    pub monotone: bool,
    /// Relative change of `e_LTR` between the two smallest ρ (`None` with one ρ).
    pub last_change: Option<f64>,
    /// Number of measured outputs (size of L).
    pub outputs: usize,
    /// Largest numerical rank of `L_DFL` over the sweep.
    pub rank_dfl: usize,
    /// Largest numerical rank of `L_AFL` over the sweep.
    pub rank_afl: usize,
}

/// The ρ sweep summarised: sorted points, monotonicity, levelling-off and loop ranks.
pub fn ltr_finding(r: &LtrReport) -> Option<LtrFinding> {
    if r.points.is_empty() {
        return None;
    }
    let mut points: Vec<_> = r
        .points
        .iter()
        .map(|p| (p.rho, p.ltr_error, p.loop_error))
        .collect();
    points.sort_by(|a, b| b.0.total_cmp(&a.0));
    let monotone = points
        .windows(2)
        .all(|w| w[1].1 <= w[0].1 * (1.0 + 1e-9) + 1e-300);
    let last_change = if points.len() >= 2 {
        let (a, b) = (points[points.len() - 2].1, points[points.len() - 1].1);
        Some((b - a) / a.abs().max(1e-300))
    } else {
        None
    };
    let rank = |f: &dyn Fn(&ltrmpc::tuning::LoopSweep) -> &Vec<Vec<f64>>| {
        r.points
            .iter()
            .flat_map(|p| f(&p.sweep).iter().map(|s| numerical_rank(s)))
            .max()
            .unwrap_or(0)
    };
    let outputs = r
        .points
        .iter()
        .flat_map(|p| p.sweep.sigma_l_dfl.first().map(Vec::len))
        .max()
        .unwrap_or(0);
    Some(LtrFinding {
        points,
        monotone,
        last_change,
        outputs,
        rank_dfl: rank(&|s| &s.sigma_l_dfl),
        rank_afl: rank(&|s| &s.sigma_l_afl),
    })
}

pub(super) fn ltr_text(md: &mut String, r: &LtrReport) {
    let Some(f) = ltr_finding(r) else {
        md.push_str("The ltr report has no point.\n\n");
        return;
    };
    md.push_str(
        "| ρ | e_LTR | loop error | e_LTR, other estimate | structural bound | controlled block \
         | σ̄(S_i) | σ̄(T_i) | input disk GM | input disk PM |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let dash = || "—".to_string();
    for p in &r.points {
        let rec = p.recovery.as_ref();
        let _ = writeln!(
            md,
            "| {:e} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            p.rho,
            num(p.ltr_error),
            num(p.loop_error),
            p.ltr_error_other_estimate.map_or_else(dash, num),
            rec.map_or_else(dash, |r| r
                .structural_bound
                .map_or("0".to_string(), |b| num(b.value))),
            rec.and_then(|r| r.controlled_block_error)
                .map_or_else(dash, |b| num(b.value)),
            rec.map_or_else(dash, |r| num(r.input_sensitivity_peak.value)),
            rec.map_or_else(dash, |r| num(r.input_complementary_peak.value)),
            rec.map_or_else(dash, |r| num(r.input_disk_margin.gain_margin)),
            rec.map_or_else(dash, |r| format!(
                "{:.1}°",
                r.input_disk_margin.phase_margin_deg
            )),
        );
    }
    md.push('\n');
    let _ = writeln!(
        md,
        "e_LTR = max over ω of σ_max(T_AFL − T_DFL): the largest gain, at any frequency and in \
         any output direction, of the difference between the actual closed loop's complementary \
         sensitivity and the desired one (0 would be full recovery; 1 is a difference as large as \
         the whole unit gain of a tracking loop). The loop error is max over ω of \
         σ_max(L_AFL − L_DFL)/σ_max(L_DFL), relative to the desired loop's size."
    );
    md.push('\n');
    let (first, last) = (f.points[0], f.points[f.points.len() - 1]);
    if f.points.len() >= 2 {
        let trend = if last.1 < first.1 {
            "falls"
        } else if last.1 > first.1 {
            "rises"
        } else {
            "stays"
        };
        let _ = writeln!(
            md,
            "From ρ = {:e} to ρ = {:e}, e_LTR {trend} from {} to {} ({}), {}; the loop error {} \
             from {} to {} ({}).",
            first.0,
            last.0,
            num(first.1),
            num(last.1),
            relative_change(last.1, first.1),
            if f.monotone {
                "never increasing as ρ decreases"
            } else {
                "not monotonically"
            },
            if last.2 < first.2 {
                "falls"
            } else if last.2 > first.2 {
                "rises"
            } else {
                "stays"
            },
            num(first.2),
            num(last.2),
            relative_change(last.2, first.2),
        );
        if let Some(c) = f.last_change {
            let pts = &f.points;
            let (a, b) = (pts[pts.len() - 2].0, pts[pts.len() - 1].0);
            if c.abs() <= 0.1 {
                let _ = writeln!(
                    md,
                    "Between ρ = {a:e} and ρ = {b:e} it {} by only {:.1} %: the recovery has \
                     levelled off at e_LTR ≈ {}, so a smaller ρ does not bring the actual loop \
                     closer.",
                    if c < 0.0 { "falls" } else { "rises" },
                    c.abs() * 100.0,
                    num(last.1)
                );
            } else {
                let _ = writeln!(
                    md,
                    "Between ρ = {a:e} and ρ = {b:e} it still {} by {:.1} %: it has not levelled \
                     off within the ρ swept.",
                    if c < 0.0 { "falls" } else { "rises" },
                    c.abs() * 100.0
                );
            }
        }
    } else {
        let _ = writeln!(
            md,
            "With the single ρ = {:e}: e_LTR = {}, loop error {}.",
            first.0,
            num(first.1),
            num(first.2)
        );
    }
    let _ = writeln!(
        md,
        "At the smallest ρ = {:e}, e_LTR = {}: at the worst frequency and output direction the \
         actual complementary sensitivity differs from the desired one by {:.0} % of a unit gain.",
        last.0,
        num(last.1),
        last.1 * 100.0
    );
    md.push('\n');
    if f.rank_afl < f.rank_dfl {
        let _ = writeln!(
            md,
            "Why e_LTR stops short: the loops are {0}×{0} (broken at the {0} measured outputs). \
             Over the sweep the desired loop L_DFL = Ψ_k J has numerical rank {1}, but the actual \
             loop L_AFL = G K passes through the plant inputs and has rank at most {2}. At each \
             frequency the nearest matrix of rank {2} to T_DFL lies σ_{3}(T_DFL) away \
             (Eckart–Young), so no ρ brings e_LTR below the structural bound \
             max over ω of σ_{3}(T_DFL) (docs/method.md §6). The directions the actual loop cannot \
             follow are not fixed output channels: they are the singular directions of T_DFL \
             beyond the first {2}, mixtures of the measured outputs that change with frequency.",
            f.outputs,
            f.rank_dfl,
            f.rank_afl,
            f.rank_afl + 1
        );
    } else {
        let _ = writeln!(
            md,
            "The desired and actual loops have the same numerical rank ({}) over the sweep, so \
             nothing structural prevents the recovery as ρ → 0.",
            f.rank_dfl
        );
    }
    md.push('\n');
    recovery_text(md, r);
    md.push('\n');
}

/// The recovery figures in words: the bound against e_LTR, the controlled-output block, the loop
/// at the plant input, and the noise let through above the desired bandwidth.
fn recovery_text(md: &mut String, r: &LtrReport) {
    let mut pts: Vec<_> = r
        .points
        .iter()
        .filter_map(|p| p.recovery.as_ref().map(|rec| (p, rec)))
        .collect();
    pts.sort_by(|a, b| b.0.rho.total_cmp(&a.0.rho));
    let (Some(&(p0, r0)), Some(&(p1, r1))) = (pts.first(), pts.last()) else {
        return;
    };
    if let Some(b) = r1.structural_bound {
        let at = r1.ltr_error.value <= 1.05 * b.value;
        let _ = writeln!(
            md,
            "Here the bound is {} (at ω = {} rad/s). At ρ = {:e}, e_LTR = {} is {}.",
            num(b.value),
            num(b.omega),
            p1.rho,
            num(r1.ltr_error.value),
            if at {
                "at the bound: e_LTR says nothing about ρ here, the recovery must be judged by \
                 the figures below"
                    .to_string()
            } else {
                format!(
                    "{:.2}× the bound: the bound is what no loop through the plant inputs can \
                     beat, the rest is what this design leaves at this ρ",
                    r1.ltr_error.value / b.value
                )
            }
        );
    }
    let trend = |a: f64, b: f64| {
        if b < a {
            "falls"
        } else if b > a {
            "rises"
        } else {
            "stays"
        }
    };
    let mut lines = Vec::new();
    if let (Some(a), Some(b)) = (r0.controlled_block_error, r1.controlled_block_error) {
        lines.push(format!(
            "the controlled-output block of T_AFL − T_DFL (the rows and columns of the controlled \
             outputs among the measured ones) {} from {} to {} (at ω = {} rad/s)",
            trend(a.value, b.value),
            num(a.value),
            num(b.value),
            num(b.omega)
        ));
    }
    let (s0, s1) = (r0.input_sensitivity_peak, r1.input_sensitivity_peak);
    lines.push(format!(
        "at the plant input the peak σ̄(S_i) {} from {} to {} (at ω = {} rad/s), σ̄(T_i) from {} to \
         {}",
        trend(s0.value, s1.value),
        num(s0.value),
        num(s1.value),
        num(s1.omega),
        num(r0.input_complementary_peak.value),
        num(r1.input_complementary_peak.value)
    ));
    let (d0, d1) = (r0.input_disk_margin, r1.input_disk_margin);
    lines.push(format!(
        "the input disk margin goes from gain {} and phase {:.1}° to gain {} and phase {:.1}° \
         (symmetric, all inputs at once, unstructured so conservative)",
        num(d0.gain_margin),
        d0.phase_margin_deg,
        num(d1.gain_margin),
        d1.phase_margin_deg
    ));
    if pts.len() >= 2 {
        let _ = writeln!(
            md,
            "What recovers from ρ = {:e} to ρ = {:e}: {}.",
            p0.rho,
            p1.rho,
            lines.join("; ")
        );
    }
    // Above the desired bandwidth: the largest ratio σ̄(T_AFL)/σ̄(T_DFL) where σ̄(T_DFL) < 0.1.
    let s = &p1.sweep;
    let top = |v: &Vec<f64>| v.iter().copied().fold(0.0, f64::max);
    let worst = s
        .omega
        .iter()
        .zip(s.sigma_t_afl.iter().zip(&s.sigma_t_dfl))
        .map(|(w, (a, d))| (*w, top(a), top(d)))
        .filter(|(_, _, d)| *d < 0.1 && *d > 0.0)
        .max_by(|x, y| (x.1 / x.2).total_cmp(&(y.1 / y.2)));
    if let Some((w, a, d)) = worst {
        if a > 2.0 * d {
            let _ = writeln!(
                md,
                "What does not: above the desired bandwidth the actual loop's crossover has moved \
                 up; at ω = {} rad/s σ̄(T_AFL) = {} against σ̄(T_DFL) = {} at ρ = {:e}, {:.0}× \
                 more measurement noise through than designed.",
                num(w),
                num(a),
                num(d),
                p1.rho,
                a / d
            );
        }
    }
    md.push('\n');
}
