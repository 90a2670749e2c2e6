//! Section (b): tracking when the bounds bind, each QP solver against the two unconstrained
//! baselines — `unconstrained_ls` (the naive one: the actuator clips, the observer and `u(k−1)`
//! see the commanded input, so it winds up) and `unconstrained_clipped` (clipped in the
//! controller, the observer fed the applied input: the fair one) — and the normal reference.

use std::fmt::Write as _;

use ltrmpc::study::{SolverRun, TrackingReport};

use super::limits::limits_text;
use super::words::{num, pct, relative_change, Verdict};

/// The naive baseline's solver name.
pub const NAIVE: &str = "unconstrained_ls";

/// The fair (clipped) baseline's solver name.
pub const CLIPPED: &str = "unconstrained_clipped";

/// One figure of a QP solver's run against one unconstrained baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintFinding {
    /// The QP solver.
    pub solver: String,
    /// The baseline compared with ([`NAIVE`] or [`CLIPPED`]).
    pub baseline: String,
    /// What is compared, e.g. `output 0 RMSE (m)`.
    pub metric: String,
    /// The QP's value.
    pub qp: f64,
    /// The baseline's value.
    pub base: f64,
    /// Lower is better for every metric compared.
    pub verdict: Verdict,
}

/// The run of solver `name`, if the report has one.
fn run_of<'a>(r: &'a TrackingReport, name: &str) -> Option<&'a SolverRun> {
    r.runs.iter().find(|x| x.solver == name)
}

/// The baseline runs present, naive first.
fn baselines(r: &TrackingReport) -> Vec<&SolverRun> {
    [NAIVE, CLIPPED]
        .iter()
        .filter_map(|n| run_of(r, n))
        .collect()
}

/// The runs of the QP solvers (`*_qp`).
fn qp_runs(r: &TrackingReport) -> impl Iterator<Item = &SolverRun> {
    r.runs.iter().filter(|x| x.solver.ends_with("_qp"))
}

/// Each QP run against each baseline present: RMSE and max error per output; saturated fraction,
/// max excess over the bounds and effort per input (lower is better for all).
pub fn constraint_findings(r: &TrackingReport) -> Vec<ConstraintFinding> {
    let mut out = Vec::new();
    for q in qp_runs(r) {
        for base in baselines(r) {
            let mut push = |metric: String, qp: f64, b: f64| {
                out.push(ConstraintFinding {
                    solver: q.solver.clone(),
                    baseline: base.solver.clone(),
                    metric,
                    qp,
                    base: b,
                    verdict: Verdict::lower_is_better(qp, b),
                })
            };
            for (i, (a, b)) in q.outputs.iter().zip(&base.outputs).enumerate() {
                push(format!("output {i} RMSE (m)"), a.rmse, b.rmse);
                push(
                    format!("output {i} max error (m)"),
                    a.max_error,
                    b.max_error,
                );
            }
            for (j, (a, b)) in q.inputs.iter().zip(&base.inputs).enumerate() {
                push(
                    format!("input {j} saturated fraction"),
                    a.saturated_fraction,
                    b.saturated_fraction,
                );
                push(
                    format!("input {j} max excess over the bounds"),
                    a.max_excess,
                    b.max_excess,
                );
                push(format!("input {j} effort Σu²Ts"), a.effort, b.effort);
            }
        }
    }
    out
}

/// Whether the commanded inputs of the naive unconstrained law leave the bounds (the largest
/// saturated fraction over its inputs), or `None` without that run.
pub fn bounds_bind(r: &TrackingReport) -> Option<f64> {
    run_of(r, NAIVE).map(|run| {
        run.inputs
            .iter()
            .map(|u| u.saturated_fraction)
            .fold(0.0, f64::max)
    })
}

fn run_table(md: &mut String, r: &TrackingReport) {
    let p = r.reference.len();
    let m = r.runs.first().map_or(0, |x| x.inputs.len());
    md.push_str("| solver |");
    for i in 0..p {
        let _ = write!(md, " RMSE z{i} (m) | max err z{i} (m) |");
    }
    for j in 0..m {
        let _ = write!(md, " u{j} saturated | u{j} max excess | u{j} effort |");
    }
    md.push_str(" QP status (opt/max-it/fallback) |\n| --- |");
    for _ in 0..(2 * p + 3 * m + 1) {
        md.push_str(" --- |");
    }
    md.push('\n');
    for run in &r.runs {
        let _ = write!(md, "| `{}` |", run.solver);
        for o in &run.outputs {
            let _ = write!(md, " {} | {} |", num(o.rmse), num(o.max_error));
        }
        for u in &run.inputs {
            let _ = write!(
                md,
                " {} | {} | {} |",
                pct(u.saturated_fraction),
                num(u.max_excess),
                num(u.effort)
            );
        }
        let _ = writeln!(
            md,
            " {}/{}/{} |",
            run.status.optimal, run.status.max_iterations, run.status.fallback
        );
    }
    md.push('\n');
}

/// The figures over the seeds, when the study ran several: each run's RMSE and largest error per
/// output, `mean [low, high]` of the 95 % t-interval, and the advantage over the baseline run.
fn seeds_table(md: &mut String, r: &TrackingReport) {
    let Some(s) = &r.seeds else { return };
    let p = r.reference.len();
    let base = s
        .baseline
        .and_then(|b| r.runs.get(b))
        .map(|b| b.solver.as_str());
    let _ = writeln!(
        md,
        "Over {} noise seeds ({}; the table above is the first seed's): mean and 95 % t-interval \
         (mean ± t₀.₉₇₅,ₙ₋₁·s/√n){}.\n",
        s.seeds.len(),
        s.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        base.map_or(String::new(), |b| format!(
            "; advantage = `{b}`'s RMSE over the run's, geometric mean and the interval of the \
             log-ratios (above 1: the run tracks better)"
        ))
    );
    md.push_str("| solver |");
    for i in 0..p {
        let _ = write!(md, " RMSE z{i} (m) | max err z{i} (m) |");
        if base.is_some() {
            let _ = write!(md, " RMSE advantage z{i} |");
        }
    }
    let cols = p * if base.is_some() { 3 } else { 2 };
    let _ = writeln!(md, "\n| --- |{}", " --- |".repeat(cols));
    let iv = |v: &ltrmpc::study::SeedInterval| {
        format!("{} [{}, {}]", num(v.mean), num(v.low), num(v.high))
    };
    for run in &s.runs {
        let _ = write!(md, "| `{}` |", run.solver);
        for i in 0..p {
            let (Some(a), Some(b)) = (run.rmse.get(i), run.max_error.get(i)) else {
                continue;
            };
            let _ = write!(md, " {} | {} |", iv(a), iv(b));
            if base.is_some() {
                match run.rmse_advantage.get(i) {
                    Some(adv) => {
                        let _ = write!(md, " {:.3}× [{:.3}, {:.3}] |", adv.mean, adv.low, adv.high);
                    }
                    None => md.push_str(" (baseline) |"),
                }
            }
        }
        md.push('\n');
    }
    md.push('\n');
}

/// How much of the naive baseline's tracking error is windup: the clipped baseline's RMSE per
/// output against the naive one's.
fn windup_text(md: &mut String, r: &TrackingReport) {
    let (Some(naive), Some(clipped)) = (run_of(r, NAIVE), run_of(r, CLIPPED)) else {
        return;
    };
    let _ = writeln!(
        md,
        "The two baselines differ only in what the observer and `u(k−1)` see (the commanded or \
         the applied input): `{CLIPPED}` against `{NAIVE}`:"
    );
    for (i, (c, n)) in clipped.outputs.iter().zip(&naive.outputs).enumerate() {
        let _ = writeln!(
            md,
            "- output {i} RMSE (m): {} vs {} — {} ({}).",
            num(c.rmse),
            num(n.rmse),
            Verdict::lower_is_better(c.rmse, n.rmse).word(),
            relative_change(c.rmse, n.rmse)
        );
    }
    md.push('\n');
}

pub(super) fn constraint_text(md: &mut String, r: &TrackingReport) {
    run_table(md, r);
    seeds_table(md, r);
    constraint_comparison(md, r);
    limits_text(md, r);
}

fn constraint_comparison(md: &mut String, r: &TrackingReport) {
    let _ = writeln!(
        md,
        "Two unconstrained baselines: `{NAIVE}` commands the least-squares input and the actuator \
         clips it, but the observer and `u(k−1)` see the commanded input (windup); \
         `{CLIPPED}` clips it to the bounds (and any rate limits) in the controller, so they see \
         the applied input (the fair baseline).\n"
    );
    match bounds_bind(r) {
        None => md.push_str(
            "The report has no `unconstrained_ls` run, so it does not show whether the \
             unconstrained law leaves the bounds.\n\n",
        ),
        Some(f) if f > 0.0 => {
            let _ = writeln!(
                md,
                "The bounds bind: the unconstrained law commands inputs outside them in up to {} \
                 of the samples (the actuator clips them).\n",
                pct(f)
            );
        }
        Some(_) => md.push_str(
            "The bounds do not bind in this run: the unconstrained law never commands an input \
             outside them, so the QP and the baselines should coincide.\n\n",
        ),
    }
    windup_text(md, r);
    if baselines(r).is_empty() {
        md.push_str("The report has no unconstrained baseline to compare the QP with.\n\n");
        return;
    }
    let findings = constraint_findings(r);
    if findings.is_empty() {
        md.push_str("The report has no QP run (`*_qp`) to compare.\n\n");
        return;
    }
    let mut pairs: Vec<(String, String)> = findings
        .iter()
        .map(|f| (f.solver.clone(), f.baseline.clone()))
        .collect();
    pairs.dedup();
    for (s, b) in pairs {
        let fs: Vec<_> = findings
            .iter()
            .filter(|f| f.solver == s && f.baseline == b)
            .collect();
        let track: Vec<_> = fs
            .iter()
            .filter(|f| f.metric.starts_with("output"))
            .collect();
        let count = |v: Verdict| track.iter().filter(|f| f.verdict == v).count();
        let odd = count(Verdict::Incomparable);
        let _ = writeln!(
            md,
            "- `{s}` against the `{b}` baseline: tracking figures better in {}, worse in {}, \
             about the same in {}{} of {}.",
            count(Verdict::Better),
            count(Verdict::Worse),
            count(Verdict::Same),
            if odd > 0 {
                format!(", not comparable in {odd}")
            } else {
                String::new()
            },
            track.len()
        );
        for f in fs {
            let _ = writeln!(
                md,
                "  - {}: `{s}` {} vs {} `{b}` — {} ({}).",
                f.metric,
                num(f.qp),
                num(f.base),
                f.verdict.word(),
                relative_change(f.qp, f.base)
            );
        }
    }
    md.push('\n');
}

pub(super) fn normal_text(md: &mut String, r: &TrackingReport) {
    run_table(md, r);
    seeds_table(md, r);
    normal_bounds(md, r);
    limits_text(md, r);
}

fn normal_bounds(md: &mut String, r: &TrackingReport) {
    if let Some(f) = bounds_bind(r) {
        if f > 0.0 {
            let _ = writeln!(
                md,
                "Even on the normal reference the unconstrained law leaves the bounds in up to {} \
                 of the samples.\n",
                pct(f)
            );
        } else {
            md.push_str(
                "On the normal reference the unconstrained law stays within the bounds.\n\n",
            );
        }
    }
}
