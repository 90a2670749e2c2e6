//! Section (b): tracking when the bounds bind, each QP solver against the clipped unconstrained
//! law, and the tracking of the normal reference.

use std::fmt::Write as _;

use ltrmpc::study::{SolverRun, TrackingReport};

use super::words::{num, pct, relative_change, Verdict};

/// One figure of a QP solver's run against the clipped unconstrained law.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintFinding {
    /// The QP solver.
    pub solver: String,
    /// What is compared, e.g. `output 0 RMSE (m)`.
    pub metric: String,
    /// The QP's value.
    pub qp: f64,
    /// The clipped unconstrained law's value.
    pub clipped: f64,
    /// Lower is better for every metric compared.
    pub verdict: Verdict,
}

/// The run of the unconstrained (clipped) least-squares law.
fn clipped_run(r: &TrackingReport) -> Option<&SolverRun> {
    r.runs.iter().find(|x| x.solver == "unconstrained_ls")
}

/// The runs of the QP solvers (`*_qp`).
fn qp_runs(r: &TrackingReport) -> impl Iterator<Item = &SolverRun> {
    r.runs.iter().filter(|x| x.solver.ends_with("_qp"))
}

/// Each QP run against the clipped unconstrained law: RMSE and max error per output; saturated
/// fraction, max excess over the bounds and effort per input (lower is better for all).
pub fn constraint_findings(r: &TrackingReport) -> Vec<ConstraintFinding> {
    let Some(base) = clipped_run(r) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for q in qp_runs(r) {
        let mut push = |metric: String, qp: f64, clipped: f64| {
            out.push(ConstraintFinding {
                solver: q.solver.clone(),
                metric,
                qp,
                clipped,
                verdict: Verdict::lower_is_better(qp, clipped),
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
    out
}

/// Whether the commanded inputs of the unconstrained law leave the bounds (the largest saturated
/// fraction over its inputs), or `None` without that run.
pub fn bounds_bind(r: &TrackingReport) -> Option<f64> {
    clipped_run(r).map(|run| {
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

pub(super) fn constraint_text(md: &mut String, r: &TrackingReport) {
    run_table(md, r);
    match bounds_bind(r) {
        None => {
            md.push_str(
                "The report has no `unconstrained_ls` run, so there is no clipped law to compare \
                 with.\n\n",
            );
            return;
        }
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
             outside them, so the QP and the clipped law should coincide.\n\n",
        ),
    }
    let findings = constraint_findings(r);
    if findings.is_empty() {
        md.push_str("The report has no QP run (`*_qp`) to compare.\n\n");
        return;
    }
    let mut solvers: Vec<String> = findings.iter().map(|f| f.solver.clone()).collect();
    solvers.dedup();
    for s in solvers {
        let fs: Vec<_> = findings.iter().filter(|f| f.solver == s).collect();
        let track: Vec<_> = fs
            .iter()
            .filter(|f| f.metric.starts_with("output"))
            .collect();
        let count = |v: Verdict| track.iter().filter(|f| f.verdict == v).count();
        let odd = count(Verdict::Incomparable);
        let _ = writeln!(
            md,
            "- `{s}` against the clipped `unconstrained_ls` law: tracking figures better in {}, \
             worse in {}, about the same in {}{} of {}.",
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
                "  - {}: `{s}` {} vs {} clipped — {} ({}).",
                f.metric,
                num(f.qp),
                num(f.clipped),
                f.verdict.word(),
                relative_change(f.qp, f.clipped)
            );
        }
    }
    md.push('\n');
}

pub(super) fn normal_text(md: &mut String, r: &TrackingReport) {
    run_table(md, r);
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
