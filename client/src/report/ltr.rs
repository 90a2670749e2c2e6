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
    md.push_str("| ρ | e_LTR | loop error | e_LTR, other estimate |\n| --- | --- | --- | --- |\n");
    for p in &r.points {
        let _ = writeln!(
            md,
            "| {:e} | {} | {} | {} |",
            p.rho,
            num(p.ltr_error),
            num(p.loop_error),
            p.ltr_error_other_estimate.map_or("—".to_string(), num)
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
            "Why the recovery stops short: the loops are {0}×{0} (broken at the {0} measured \
             outputs). Over the sweep the desired loop L_DFL = Ψ_k J has numerical rank {1}, but \
             the actual loop L_AFL = G K passes through the plant inputs and has rank at most {2}. \
             The plant is non-square (more measured outputs than inputs), so the LTR theorem's \
             condition fails (docs/method.md §6): in {3} of the {0} output directions the actual loop \
             cannot follow the desired one whatever ρ (for the quadrotor, whose measured outputs \
             are the positions and velocities of both axes, these are the velocity channels). \
             e_LTR measures that unrecoverable part together with what a finite ρ leaves, so it \
             need not go to 0 as ρ → 0.",
            f.outputs,
            f.rank_dfl,
            f.rank_afl,
            f.rank_dfl - f.rank_afl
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
}
