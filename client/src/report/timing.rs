//! Section (d): the per-step solve time of every tracking run against the paper's 5 ms.

use std::fmt::Write as _;

use super::words::{factor, us};
use super::{case_label, tracking_cases, Studies};
use crate::plot::PAPER_STEP_BUDGET_US;

/// A solver's per-step solve time against the paper's 5 ms.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingFinding {
    /// `normal`, `aggressive` or `limits`.
    pub case: String,
    /// Solver name.
    pub solver: String,
    /// Median solve time, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
    /// `PAPER_STEP_BUDGET_US / p99_us` (> 1: within the budget).
    pub headroom: f64,
}

/// The solve-time percentiles of every run of the tracking studies.
pub fn timing_findings(s: &Studies<'_>) -> Vec<TimingFinding> {
    let mut out = Vec::new();
    for (case, rep) in tracking_cases(s) {
        for run in &rep.runs {
            out.push(TimingFinding {
                case: case.into(),
                solver: run.solver.clone(),
                p50_us: run.solve_time.p50,
                p99_us: run.solve_time.p99,
                max_us: run.solve_time.max,
                headroom: PAPER_STEP_BUDGET_US / run.solve_time.p99,
            });
        }
    }
    out
}

pub(super) fn timing_text(md: &mut String, s: &Studies<'_>) {
    let t = timing_findings(s);
    if t.is_empty() {
        md.push_str("No tracking study was given, so there are no solve times.\n\n");
        return;
    }
    md.push_str(
        "| case | solver | p50 | p99 | max | 5 ms / p99 |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for f in &t {
        let _ = writeln!(
            md,
            "| {} | `{}` | {} | {} | {} | {} |",
            f.case,
            f.solver,
            us(f.p50_us),
            us(f.p99_us),
            us(f.max_us),
            factor(f.headroom)
        );
    }
    md.push('\n');
    for f in &t {
        let within = if !(f.p99_us.is_finite() && f.p99_us > 0.0) {
            "no solve time recorded".to_string()
        } else if f.p99_us <= PAPER_STEP_BUDGET_US {
            format!(
                "within the paper's 5 ms per step ({}× below)",
                factor(f.headroom)
            )
        } else {
            format!(
                "over the paper's 5 ms per step ({}× above)",
                factor(1.0 / f.headroom)
            )
        };
        let _ = writeln!(
            md,
            "- `{}` ({}): p50 {}, p99 {}: {within}.",
            f.solver,
            case_label(&f.case),
            us(f.p50_us),
            us(f.p99_us)
        );
    }
    md.push_str(
        "\nThe times are measured in this process on this machine (one solve per step, the \
         study's own clock), not on the paper's hardware.\n\n",
    );
}
