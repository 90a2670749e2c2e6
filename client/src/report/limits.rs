//! The text of a tracking study whose controller has rate or output limits: the limits, a table of
//! each run's figures against them, and one sentence per output, run and comparison, every number
//! and word computed from the report (`ltrmpc::study::LimitMetrics`).

use std::fmt::Write as _;

use ltrmpc::study::{excess, SolverRun, TrackingReport, LIMIT_TOL};

use super::words::{num, relative_change, Verdict};

/// Whether the report's controller has rate or output limits.
pub fn has_limits(r: &TrackingReport) -> bool {
    r.rate_bounds.is_some() || r.output_bounds.is_some()
}

/// `[lo, hi]` with `−inf`/`inf` for an unbounded side.
fn interval(lo: f64, hi: f64) -> String {
    format!("[{lo}, {hi}]")
}

/// `(largest excess, samples beyond)` of the reference of output `i` against `[lo, hi]`, counted
/// as the study counts (beyond by more than `LIMIT_TOL · max(1, |limit|)`).
pub fn reference_beyond(r: &TrackingReport, i: usize, lo: f64, hi: f64) -> (f64, u64) {
    let mut out = (0.0_f64, 0);
    for &v in r.reference.get(i).map_or(&[][..], Vec::as_slice) {
        let x = excess(v, lo, hi);
        out.0 = out.0.max(x);
        let limit = if v > hi { hi } else { lo };
        if x > LIMIT_TOL * limit.abs().max(1.0) {
            out.1 += 1;
        }
    }
    out
}

fn limits_list(md: &mut String, r: &TrackingReport) {
    md.push_str("The controller's limits beyond the input box:\n");
    if let Some(rate) = &r.rate_bounds {
        let parts: Vec<String> = rate
            .lower()
            .iter()
            .zip(rate.upper())
            .enumerate()
            .map(|(j, (lo, hi))| format!("Δu_{j} ∈ {}", interval(*lo, *hi)))
            .collect();
        let _ = writeln!(
            md,
            "- rate limits (hard, per sample): {}.",
            parts.join(", ")
        );
    }
    if let Some(o) = &r.output_bounds {
        let (first, last) = o.steps();
        let window = match (first, last) {
            (0, 0) => "over the whole prediction".to_string(),
            (f, l) => format!(
                "over prediction steps {}–{}",
                f.max(1),
                if l == 0 {
                    "N".to_string()
                } else {
                    l.to_string()
                }
            ),
        };
        let parts: Vec<String> = (0..o.noutputs())
            .map(|i| {
                let (lo, hi, w) = (o.lower()[i], o.upper()[i], o.soft_weight()[i]);
                if !(lo.is_finite() || hi.is_finite()) {
                    format!("z_{i} unbounded")
                } else if w > 0.0 {
                    format!("z_{i} ∈ {} (soft, weight {w})", interval(lo, hi))
                } else {
                    format!("z_{i} ∈ {} (hard)", interval(lo, hi))
                }
            })
            .collect();
        let _ = writeln!(md, "- output limits {window}: {}.", parts.join(", "));
    }
    md.push_str(
        "\nThe figures below score every sample of the true plant's noise-free z against the \
         output limits (whatever the prediction window), the increments Δu(k) = u(k) − u(k−1) \
         (u(−1) = 0) of the commanded and of the applied input against the rate limits, and the \
         slack and active limits the controller reported; a sample counts as beyond a limit when \
         it is beyond by more than 1e-9·max(1, |limit|).\n\n",
    );
}

fn limits_table(md: &mut String, r: &TrackingReport) {
    let p = r.output_bounds.as_ref().map_or(0, |o| o.noutputs());
    let m = r.rate_bounds.as_ref().map_or(0, |b| b.ninputs());
    md.push_str("| solver |");
    for i in 0..p {
        let _ = write!(md, " z{i} beyond limits: max (samples) |");
    }
    for j in 0..m {
        let _ = write!(
            md,
            " Δu{j} commanded beyond rate: max (samples) | Δu{j} applied beyond rate: max (samples) |"
        );
    }
    md.push_str(
        " slack max / mean | samples at a rate limit | samples at an output limit |\n|---|",
    );
    for _ in 0..(p + 2 * m + 3) {
        md.push_str("---|");
    }
    md.push('\n');
    for run in &r.runs {
        let Some(l) = &run.limits else { continue };
        let _ = write!(md, "| `{}` |", run.solver);
        for (i, o) in l.outputs.iter().enumerate() {
            let unbounded = r.output_bounds.as_ref().is_some_and(|b| {
                !(b.lower().get(i).is_some_and(|v| v.is_finite())
                    || b.upper().get(i).is_some_and(|v| v.is_finite()))
            });
            if unbounded {
                md.push_str(" no limit |");
            } else {
                let _ = write!(md, " {} ({}) |", num(o.max_violation), o.violating_samples);
            }
        }
        for x in &l.rates {
            let _ = write!(
                md,
                " {} ({}) | {} ({}) |",
                num(x.max_excess_commanded),
                x.excess_samples_commanded,
                num(x.max_excess_applied),
                x.excess_samples_applied
            );
        }
        let _ = writeln!(
            md,
            " {} / {} | {} | {} |",
            num(l.largest_slack),
            num(l.mean_slack),
            l.rate_active_samples,
            l.output_active_samples
        );
    }
    md.push('\n');
}

/// The runs with limit metrics.
fn limit_runs(r: &TrackingReport) -> impl Iterator<Item = &SolverRun> {
    r.runs.iter().filter(|x| x.limits.is_some())
}

fn output_text(md: &mut String, r: &TrackingReport) {
    let Some(o) = &r.output_bounds else { return };
    let samples = r.time.len();
    for i in 0..o.noutputs() {
        let (lo, hi) = (o.lower()[i], o.upper()[i]);
        if !(lo.is_finite() || hi.is_finite()) {
            continue;
        }
        let (rx, rn) = reference_beyond(r, i, lo, hi);
        if rn > 0 {
            let _ = writeln!(
                md,
                "- Output {i} against its limits {}: the reference itself goes beyond them by up \
                 to {} in {rn} of {samples} samples, so no law can follow it and stay within \
                 them.",
                interval(lo, hi),
                num(rx)
            );
        } else {
            let _ = writeln!(
                md,
                "- Output {i} against its limits {}: the reference stays within them.",
                interval(lo, hi)
            );
        }
        for run in limit_runs(r) {
            let Some(v) = run.limits.as_ref().and_then(|l| l.outputs.get(i)) else {
                continue;
            };
            if v.violating_samples > 0 {
                let _ = writeln!(
                    md,
                    "  - `{}`: output {i} beyond its limits by up to {} in {} of {samples} \
                     samples.",
                    run.solver,
                    num(v.max_violation),
                    v.violating_samples
                );
            } else {
                let _ = writeln!(
                    md,
                    "  - `{}`: output {i} within its limits in every sample (largest excess {}).",
                    run.solver,
                    num(v.max_violation)
                );
            }
        }
        for q in limit_runs(r).filter(|x| x.solver.ends_with("_qp")) {
            for b in limit_runs(r).filter(|x| !x.solver.ends_with("_qp")) {
                let (Some(a), Some(c)) = (
                    q.limits.as_ref().and_then(|l| l.outputs.get(i)),
                    b.limits.as_ref().and_then(|l| l.outputs.get(i)),
                ) else {
                    continue;
                };
                let v = Verdict::lower_is_better(a.max_violation, c.max_violation);
                let _ = writeln!(
                    md,
                    "  - output {i} largest violation: `{}` {} vs {} `{}` — {} ({}).",
                    q.solver,
                    num(a.max_violation),
                    num(c.max_violation),
                    b.solver,
                    v.word(),
                    relative_change(a.max_violation, c.max_violation)
                );
            }
        }
    }
}

fn rate_text(md: &mut String, r: &TrackingReport) {
    if r.rate_bounds.is_none() {
        return;
    }
    let samples = r.time.len();
    for run in limit_runs(r) {
        let Some(l) = &run.limits else { continue };
        let per = |commanded: bool| -> String {
            l.rates
                .iter()
                .enumerate()
                .map(|(j, x)| {
                    let (m, n) = if commanded {
                        (x.max_excess_commanded, x.excess_samples_commanded)
                    } else {
                        (x.max_excess_applied, x.excess_samples_applied)
                    };
                    format!("input {j} in {n} samples (largest excess {})", num(m))
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let beyond: u64 = l.rates.iter().map(|x| x.excess_samples_commanded).sum();
        let applied: u64 = l.rates.iter().map(|x| x.excess_samples_applied).sum();
        let cmd = if beyond > 0 {
            format!("commands increments beyond the rate limits: {}", per(true))
        } else {
            format!(
                "keeps every commanded increment within the rate limits (largest excess {})",
                num(l
                    .rates
                    .iter()
                    .map(|x| x.max_excess_commanded)
                    .fold(0.0, f64::max))
            )
        };
        let app = if applied > 0 {
            format!("applied increments beyond them: {}", per(false))
        } else {
            "every applied increment within them".to_string()
        };
        let _ = writeln!(
            md,
            "- `{}` {cmd}; {app}; a rate limit active in {} of {samples} samples.",
            run.solver, l.rate_active_samples
        );
    }
}

fn slack_text(md: &mut String, r: &TrackingReport) {
    let samples = r.time.len();
    for run in limit_runs(r) {
        let Some(l) = &run.limits else { continue };
        let with = l.slack_max.iter().filter(|&&s| s > 0.0).count();
        if l.largest_slack > 0.0 {
            let _ = writeln!(
                md,
                "- `{}` softened an output limit (slack > 0) in {with} of {samples} samples: \
                 largest slack {}, mean {} over the run; an output limit active in {} samples.",
                run.solver,
                num(l.largest_slack),
                num(l.mean_slack),
                l.output_active_samples
            );
        } else {
            let _ = writeln!(
                md,
                "- `{}` reports no slack; an output limit active in {} samples.",
                run.solver, l.output_active_samples
            );
        }
    }
}

/// The limits section of a tracking report (nothing when its controller has no limits).
pub(super) fn limits_text(md: &mut String, r: &TrackingReport) {
    if !has_limits(r) {
        return;
    }
    limits_list(md, r);
    limits_table(md, r);
    if r.output_bounds.is_some() {
        md.push_str("What the output limits did:\n\n");
        output_text(md, r);
        md.push('\n');
    }
    if r.rate_bounds.is_some() {
        md.push_str("What the rate limits did:\n\n");
        rate_text(md, r);
        md.push('\n');
    }
    md.push_str("Slack:\n\n");
    slack_text(md, r);
    md.push('\n');
}
