//! Section (a): each observer design's open-loop prediction against the Kalman baselines.

use std::fmt::Write as _;

use ltrmpc::study::PredictionReport;

use super::words::{mm, pct, relative_change, Verdict};
use crate::plot::is_kalman;

/// One design against one Kalman baseline at one horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionFinding {
    /// The design compared.
    pub design: String,
    /// The Kalman baseline.
    pub baseline: String,
    /// The horizon, s.
    pub horizon: f64,
    /// The design's position RMSE, m.
    pub rmse: f64,
    /// The baseline's position RMSE, m.
    pub baseline_rmse: f64,
    /// `rmse / baseline_rmse`.
    pub ratio: f64,
    /// Lower RMSE is better.
    pub verdict: Verdict,
}

/// Every non-Kalman design against every Kalman baseline (`kalman_*`) at every horizon, skipped
/// designs left out.
pub fn prediction_findings(r: &PredictionReport) -> Vec<PredictionFinding> {
    let ok: Vec<_> = r.designs.iter().filter(|d| d.skipped.is_none()).collect();
    let mut out = Vec::new();
    for b in ok.iter().filter(|d| is_kalman(&d.design)) {
        for d in ok.iter().filter(|d| !is_kalman(&d.design)) {
            for (h, &horizon) in r.horizons.iter().enumerate() {
                let (Some(&v), Some(&bv)) = (d.position_rmse.get(h), b.position_rmse.get(h)) else {
                    continue;
                };
                out.push(PredictionFinding {
                    design: d.design.clone(),
                    baseline: b.design.clone(),
                    horizon,
                    rmse: v,
                    baseline_rmse: bv,
                    ratio: v / bv,
                    verdict: Verdict::lower_is_better(v, bv),
                });
            }
        }
    }
    out
}

/// The figures over the seeds: the position RMSE per design and horizon (mm) and the advantage
/// over the baseline, each as `mean [low, high]` of its 95 % interval.
fn seeds_text(md: &mut String, r: &PredictionReport) {
    let Some(s) = &r.seeds else { return };
    let n = s.seeds.len();
    let _ = writeln!(
        md,
        "Over {n} noise seeds ({}; the tables above and the traces are the first seed's): the \
         mean position RMSE (mm) with its 95 % t-interval, mean ± t₀.₉₇₅,ₙ₋₁·s/√n{}.\n",
        seed_list(&s.seeds),
        match &s.baseline {
            Some(b) => format!(
                ", and the advantage over `{b}` (its RMSE over the design's, per seed; geometric \
                 mean and the interval of the log-ratios; above 1: the design predicts better)"
            ),
            None => String::new(),
        }
    );
    md.push_str("| design |");
    for h in &r.horizons {
        let _ = write!(md, " RMSE {h} s |");
    }
    if s.baseline.is_some() {
        for h in &r.horizons {
            let _ = write!(md, " advantage {h} s |");
        }
    }
    md.push_str("\n| --- |");
    let cols = r.horizons.len() * if s.baseline.is_some() { 2 } else { 1 };
    md.push_str(&" --- |".repeat(cols));
    md.push('\n');
    for d in s.designs.iter().filter(|d| !d.position_rmse.is_empty()) {
        let _ = write!(md, "| `{}` |", d.design);
        for iv in &d.position_rmse {
            let _ = write!(
                md,
                " {:.2} [{:.2}, {:.2}] |",
                iv.mean * 1e3,
                iv.low * 1e3,
                iv.high * 1e3
            );
        }
        if s.baseline.is_some() {
            if d.advantage.is_empty() {
                md.push_str(&" (baseline) |".repeat(r.horizons.len()));
            }
            for iv in &d.advantage {
                let _ = write!(md, " {:.2}× [{:.2}, {:.2}] |", iv.mean, iv.low, iv.high);
            }
        }
        md.push('\n');
    }
    md.push('\n');
    for d in s.designs.iter().filter(|d| !d.advantage.is_empty()) {
        let lows: Vec<_> = d.advantage.iter().map(|iv| iv.low).collect();
        let highs: Vec<_> = d.advantage.iter().map(|iv| iv.high).collect();
        let verdict = if lows.iter().all(|l| *l > 1.0) {
            "better at every horizon, the whole interval above 1"
        } else if highs.iter().all(|h| *h < 1.0) {
            "worse at every horizon, the whole interval below 1"
        } else {
            "not better at every horizon beyond the seeds' spread (an interval reaches 1)"
        };
        let _ = writeln!(md, "- Over the seeds `{}` predicts {verdict}.", d.design);
    }
    md.push('\n');
}

/// `1, 2, …, 5` or the list.
fn seed_list(seeds: &[u64]) -> String {
    let consecutive = seeds.windows(2).all(|w| w[1] == w[0].wrapping_add(1));
    if consecutive && seeds.len() > 3 {
        format!("seeds {} … {}", seeds[0], seeds[seeds.len() - 1])
    } else {
        format!(
            "seeds {}",
            seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

/// The prediction section's text; `plant` describes the true plant the study ran on.
pub(super) fn prediction_text(md: &mut String, r: &PredictionReport, plant: Option<&str>) {
    if let Some(p) = plant {
        let _ = writeln!(md, "True plant of this study: {p}\n");
    }
    let _ = writeln!(
        md,
        "Every design's observer runs on the same closed-loop data (driven by the `{}` \
         controller, {} scored instants, inputs saturated in {} of the samples; B(u) scheduled \
         in the observers: {}), then predicts open loop with the design's own nominal model. \
         Position RMSE (mm) per horizon:\n",
        r.driver,
        r.instants,
        pct(r.driver_saturated_fraction),
        if r.schedule_input_gain { "yes" } else { "no" }
    );
    md.push_str("| design | d states |");
    for h in &r.horizons {
        let _ = write!(md, " {h} s |");
    }
    md.push_str("\n| --- | --- |");
    for _ in &r.horizons {
        md.push_str(" --- |");
    }
    md.push('\n');
    for d in &r.designs {
        let _ = write!(md, "| `{}` | {} |", d.design, d.disturbance_states);
        match &d.skipped {
            Some(why) => {
                let _ = write!(md, " skipped: {why} |");
                for _ in 1..r.horizons.len() {
                    md.push_str(" |");
                }
            }
            None => {
                for v in &d.position_rmse {
                    let _ = write!(md, " {:.2} |", v * 1e3);
                }
            }
        }
        md.push('\n');
    }
    md.push('\n');
    if let Some(base) = r
        .designs
        .iter()
        .find(|d| d.design == "kalman_nominal" && d.skipped.is_none())
    {
        md.push_str("RMSE relative to `kalman_nominal` (below 1: predicts better):\n\n| design |");
        for h in &r.horizons {
            let _ = write!(md, " {h} s |");
        }
        md.push_str("\n| --- |");
        for _ in &r.horizons {
            md.push_str(" --- |");
        }
        md.push('\n');
        for d in r.designs.iter().filter(|d| d.skipped.is_none()) {
            let _ = write!(md, "| `{}` |", d.design);
            for (v, b) in d.position_rmse.iter().zip(&base.position_rmse) {
                let _ = write!(md, " {:.3} |", v / b);
            }
            md.push('\n');
        }
        md.push('\n');
    }
    for (h, horizon) in r.horizons.iter().enumerate() {
        let best = r
            .designs
            .iter()
            .filter(|d| d.skipped.is_none())
            .filter_map(|d| d.position_rmse.get(h).map(|v| (d, *v)))
            .filter(|(_, v)| v.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((d, v)) = best {
            let _ = writeln!(
                md,
                "- At {horizon} s the lowest position RMSE is `{}`'s, {}{}.",
                d.design,
                mm(v),
                if is_kalman(&d.design) {
                    " (a Kalman baseline)"
                } else {
                    ""
                }
            );
        }
    }
    md.push('\n');
    seeds_text(md, r);
    let findings = prediction_findings(r);
    if findings.is_empty() {
        md.push_str(
            "No comparison is possible: the study needs at least one Kalman design (`kalman_*`) \
             and one other design, neither skipped.\n\n",
        );
        return;
    }
    let mut pairs: Vec<(String, String)> = Vec::new();
    for f in &findings {
        let key = (f.design.clone(), f.baseline.clone());
        if !pairs.contains(&key) {
            pairs.push(key);
        }
    }
    if r.seeds.is_some() {
        md.push_str("The first seed's run, design by design:\n\n");
    }
    for (d, b) in pairs {
        let fs: Vec<_> = findings
            .iter()
            .filter(|f| f.design == d && f.baseline == b)
            .collect();
        let better = fs.iter().filter(|f| f.verdict == Verdict::Better).count();
        let worse = fs.iter().filter(|f| f.verdict == Verdict::Worse).count();
        let overall = if better == fs.len() {
            format!("better than `{b}` at every horizon")
        } else if worse == fs.len() {
            format!("worse than `{b}` at every horizon")
        } else {
            format!(
                "better than `{b}` at {better} and worse at {worse} of {} horizons",
                fs.len()
            )
        };
        let _ = writeln!(md, "- `{d}` predicts {overall}:");
        for f in fs {
            let _ = writeln!(
                md,
                "  - at {} s `{}` predicts {} than `{}`: position RMSE {} vs {} (ratio {:.3}, {}).",
                f.horizon,
                f.design,
                f.verdict.word(),
                f.baseline,
                mm(f.rmse),
                mm(f.baseline_rmse),
                f.ratio,
                relative_change(f.rmse, f.baseline_rmse)
            );
        }
    }
    md.push('\n');
}
