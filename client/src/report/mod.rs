//! The report of the studies: `report.md` with the plots of [`crate::plot`] embedded, summary
//! tables and sentences whose numbers and verdicts are computed from the study reports (nothing
//! in the text is decided in advance: "better"/"worse" come from comparing the numbers).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ltrmpc::study::{LtrReport, PredictionReport, SolverRun, TrackingReport};

use crate::plot::{self, is_kalman, Format, PlotError, PAPER_STEP_BUDGET_US};

/// The default output directory of the report.
pub const DEFAULT_OUT_DIR: &str = "ltrmpc-out";

/// Relative differences at or below this count as "about the same" (1 %).
pub const SAME_TOLERANCE: f64 = 0.01;

/// The study reports the report is made of; any may be missing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Studies<'a> {
    /// Tracking of the normal reference (bounds not expected to bind).
    pub tracking_normal: Option<&'a TrackingReport>,
    /// Tracking of the aggressive reference (the ±1 bounds bind).
    pub tracking_aggressive: Option<&'a TrackingReport>,
    /// Open-loop prediction per observer design (paper Fig. 3).
    pub prediction: Option<&'a PredictionReport>,
    /// The ρ sweep of loop-transfer recovery.
    pub ltr: Option<&'a LtrReport>,
}

/// Facts of the tuned controller quoted in the report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TuningFacts {
    /// The controller id (content hash) in the store.
    pub controller_id: Option<String>,
    /// γ_min of the loop-shaping synthesis.
    pub gamma_min: Option<f64>,
    /// Sample time Ts, s.
    pub sample_time: Option<f64>,
}

/// Why the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A plot failed.
    #[error("plot {file}: {source}")]
    Plot {
        /// The plot's file name.
        file: String,
        /// The plot error.
        source: PlotError,
    },
    /// A file or directory could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// The outcome of comparing a figure where lower is better with a baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Lower than the baseline by more than [`SAME_TOLERANCE`].
    Better,
    /// Higher than the baseline by more than [`SAME_TOLERANCE`].
    Worse,
    /// Within [`SAME_TOLERANCE`] of the baseline.
    Same,
    /// One of the two is not a finite number.
    Incomparable,
}

impl Verdict {
    /// Compare `value` with `baseline` (lower is better; relative to the baseline).
    pub fn lower_is_better(value: f64, baseline: f64) -> Verdict {
        let scale = baseline.abs().max(value.abs());
        if !(value.is_finite() && baseline.is_finite()) {
            Verdict::Incomparable
        } else if scale == 0.0 || (value - baseline).abs() <= SAME_TOLERANCE * scale {
            Verdict::Same
        } else if value < baseline {
            Verdict::Better
        } else {
            Verdict::Worse
        }
    }

    /// `better`, `worse`, `about the same`, `not comparable`.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Better => "better",
            Verdict::Worse => "worse",
            Verdict::Same => "about the same",
            Verdict::Incomparable => "not comparable",
        }
    }
}

/// `12 % lower`, `3.1× higher`, `equal`: the change of `value` relative to `baseline`.
pub fn relative_change(value: f64, baseline: f64) -> String {
    if baseline == 0.0 || !value.is_finite() || !baseline.is_finite() {
        return if value == baseline {
            "equal".into()
        } else {
            "not comparable".into()
        };
    }
    let ratio = value / baseline;
    if ratio >= 2.0 {
        format!("{ratio:.2}× higher")
    } else if ratio > 1.0 {
        format!("{:.1} % higher", (ratio - 1.0) * 100.0)
    } else if ratio == 1.0 {
        "equal".into()
    } else {
        format!("{:.1} % lower", (1.0 - ratio) * 100.0)
    }
}

// ---------------------------------------------------------------------------------------------
// Findings (the numbers the sentences are made of)
// ---------------------------------------------------------------------------------------------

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

/// A solver's per-step solve time against the paper's 5 ms.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingFinding {
    /// `normal` or `aggressive`.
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

fn tracking_cases<'a>(s: &Studies<'a>) -> Vec<(&'static str, &'a TrackingReport)> {
    let mut v = Vec::new();
    if let Some(r) = s.tracking_normal {
        v.push(("normal", r));
    }
    if let Some(r) = s.tracking_aggressive {
        v.push(("aggressive", r));
    }
    v
}

// ---------------------------------------------------------------------------------------------
// Plots
// ---------------------------------------------------------------------------------------------

/// A plot of the report: its file name (in the output directory) and caption.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotFile {
    /// File name, e.g. `tracking_aggressive_xy.svg`.
    pub file: String,
    /// Caption (also the image's alt text).
    pub caption: String,
}

/// Draw every plot the studies allow into `dir`; returns them in report order.
pub fn write_plots(
    s: &Studies<'_>,
    dir: &Path,
    format: Format,
) -> Result<Vec<PlotFile>, ReportError> {
    let ext = format.extension();
    let mut out = Vec::new();
    let mut run = |stem: String, caption: String, f: &dyn Fn(&Path) -> Result<(), PlotError>| {
        let file = format!("{stem}.{ext}");
        f(&dir.join(&file)).map_err(|source| ReportError::Plot {
            file: file.clone(),
            source,
        })?;
        out.push(PlotFile { file, caption });
        Ok::<(), ReportError>(())
    };
    for (case, r) in tracking_cases(s) {
        let label = format!("{case} reference");
        if r.reference.len() >= 2 {
            run(
                format!("tracking_{case}_xy"),
                format!("XY path per solver against the reference, {label}"),
                &|p| plot::tracking_xy(r, &label, p, format),
            )?;
        }
        run(
            format!("tracking_{case}_outputs"),
            format!("Controlled outputs z_i(t) per solver against r_i(t), {label}"),
            &|p| plot::tracking_outputs(r, &label, p, format),
        )?;
        run(
            format!("tracking_{case}_inputs"),
            format!("Commanded and applied inputs per solver with the actuator bounds (dashed), {label}"),
            &|p| plot::tracking_inputs(r, &label, p, format),
        )?;
        run(
            format!("tracking_{case}_solve_time"),
            format!("Per-step solve time per solver (log bins) and the paper's 5 ms, {label}"),
            &|p| plot::solve_time_histogram(r, &label, p, format),
        )?;
    }
    if let Some(r) = s.prediction {
        run(
            "prediction_rmse".into(),
            "Position RMSE of the open-loop prediction per observer design and horizon (Fig. 3)"
                .into(),
            &|p| plot::prediction_rmse(r, p, format),
        )?;
        let designs = plot::trace_designs(r);
        if !designs.is_empty() {
            run(
                "prediction_traces".into(),
                format!(
                    "Example open-loop predictions against the noise-free outputs: {}",
                    designs.join(", ")
                ),
                &|p| plot::prediction_traces_of(r, &designs, p, format),
            )?;
        }
    }
    if let Some(r) = s.ltr {
        run(
            "ltr_loops".into(),
            "σ_max of the desired loop L_DFL and of the actual loop L_AFL (and of T) vs ω, per ρ"
                .into(),
            &|p| plot::ltr_loops(r, p, format),
        )?;
        if r.points.iter().any(|p| p.rho > 0.0) {
            run(
                "ltr_error".into(),
                "Recovery error e_LTR and loop error vs ρ (log-log)".into(),
                &|p| plot::ltr_error(r, p, format),
            )?;
        }
    }
    Ok(out)
}

/// Write the plots and `report.md` into `dir` (created if missing); returns the path of
/// `report.md` and the plots.
pub fn write_report(
    s: &Studies<'_>,
    facts: &TuningFacts,
    dir: &Path,
    format: Format,
) -> Result<(PathBuf, Vec<PlotFile>), ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let plots = write_plots(s, dir, format)?;
    let md = render_markdown(s, facts, &plots);
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|source| ReportError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok((path, plots))
}

// ---------------------------------------------------------------------------------------------
// Text
// ---------------------------------------------------------------------------------------------

fn mm(v: f64) -> String {
    format!("{:.2} mm", v * 1e3)
}

fn pct(v: f64) -> String {
    format!("{:.1} %", v * 100.0)
}

fn us(v: f64) -> String {
    plot::time_label(v)
}

/// A factor for the text: `1.07`, `4.3`, `143`.
fn factor(v: f64) -> String {
    if v < 2.0 {
        format!("{v:.2}")
    } else if v < 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

/// A number for a table cell: fixed for ordinary magnitudes, scientific otherwise.
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if !v.is_finite() {
        format!("{v}")
    } else if (1e-3..1e4).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

fn embed(md: &mut String, plots: &[PlotFile], prefix: &str) {
    for p in plots.iter().filter(|p| p.file.starts_with(prefix)) {
        let _ = writeln!(md, "![{}]({})\n", p.caption, p.file);
    }
}

/// The whole `report.md` text (the plots are referenced by file name, relative to the report).
pub fn render_markdown(s: &Studies<'_>, facts: &TuningFacts, plots: &[PlotFile]) -> String {
    let mut md = String::new();
    md.push_str("# ltrmpc studies\n\n");
    md.push_str(
        "Generated by `ltrmpc` from the study reports; every number and every comparison word \
         below is computed from them.\n\n",
    );
    // Tuning facts.
    md.push_str("## Controller\n\n");
    let ts = facts
        .sample_time
        .or_else(|| s.tracking_normal.or(s.tracking_aggressive).map(|r| r.ts));
    md.push_str("| fact | value |\n| --- | --- |\n");
    let _ = writeln!(
        md,
        "| controller id | {} |",
        facts
            .controller_id
            .as_deref()
            .map_or("(not given)".to_string(), |c| format!("`{c}`"))
    );
    let _ = writeln!(
        md,
        "| γ_min | {} |",
        facts
            .gamma_min
            .map_or("(not given)".to_string(), |g| format!("{g:.4}"))
    );
    let _ = writeln!(
        md,
        "| sample time Ts | {} |",
        ts.map_or("(not given)".to_string(), |t| format!("{} ms", t * 1e3))
    );
    md.push('\n');
    md.push_str("## Summary\n\n");
    md.push_str(&summary_markdown(s));
    md.push('\n');

    // (a) prediction
    md.push_str("## (a) Prediction: each observer design against the Kalman baselines\n\n");
    match s.prediction {
        None => md.push_str("No prediction study was given.\n\n"),
        Some(r) => {
            embed(&mut md, plots, "prediction_");
            prediction_text(&mut md, r);
        }
    }

    // (b) constraints
    md.push_str(
        "## (b) Tracking when the bounds bind: QP against the clipped unconstrained law\n\n",
    );
    match s.tracking_aggressive {
        None => md.push_str("No tracking study of the aggressive reference was given.\n\n"),
        Some(r) => {
            embed(&mut md, plots, "tracking_aggressive_");
            constraint_text(&mut md, r);
        }
    }
    if let Some(r) = s.tracking_normal {
        md.push_str("### Normal reference\n\n");
        embed(&mut md, plots, "tracking_normal_");
        normal_text(&mut md, r);
    }

    // (c) ltr
    md.push_str(
        "## (c) Loop-transfer recovery: how close the actual loop is to the desired one\n\n",
    );
    match s.ltr {
        None => md.push_str("No ltr study was given.\n\n"),
        Some(r) => {
            embed(&mut md, plots, "ltr_");
            ltr_text(&mut md, r);
        }
    }

    // (d) timing
    md.push_str("## (d) Solve time per step against the paper's 5 ms\n\n");
    timing_text(&mut md, s);
    md
}

fn prediction_text(md: &mut String, r: &PredictionReport) {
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

fn constraint_text(md: &mut String, r: &TrackingReport) {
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

fn normal_text(md: &mut String, r: &TrackingReport) {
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

fn ltr_text(md: &mut String, r: &LtrReport) {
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

fn timing_text(md: &mut String, s: &Studies<'_>) {
    let t = timing_findings(s);
    if t.is_empty() {
        md.push_str("No tracking study was given, so there are no solve times.\n\n");
        return;
    }
    md.push_str("| reference | solver | p50 | p99 | max | 5 ms / p99 |\n| --- | --- | --- | --- | --- | --- |\n");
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
            "- `{}` ({} reference): p50 {}, p99 {}: {within}.",
            f.solver,
            f.case,
            us(f.p50_us),
            us(f.p99_us)
        );
    }
    md.push_str(
        "\nThe times are measured in this process on this machine (one solve per step, the \
         study's own clock), not on the paper's hardware.\n\n",
    );
}

// ---------------------------------------------------------------------------------------------
// Summary tables
// ---------------------------------------------------------------------------------------------

/// Rows of the summary: (study, who, figures...).
fn summary_rows(s: &Studies<'_>) -> (Vec<&'static str>, Vec<[String; 6]>) {
    let head = vec![
        "study",
        "solver / design / ρ",
        "metric 1",
        "metric 2",
        "metric 3",
        "metric 4",
    ];
    let mut rows = Vec::new();
    for (case, r) in tracking_cases(s) {
        for run in &r.runs {
            let rmse = run
                .outputs
                .iter()
                .map(|o| format!("{:.4}", o.rmse))
                .collect::<Vec<_>>()
                .join("/");
            let maxe = run
                .outputs
                .iter()
                .map(|o| format!("{:.4}", o.max_error))
                .collect::<Vec<_>>()
                .join("/");
            let sat = run
                .inputs
                .iter()
                .map(|u| format!("{:.1}", u.saturated_fraction * 100.0))
                .collect::<Vec<_>>()
                .join("/");
            rows.push([
                format!("tracking ({case})"),
                run.solver.clone(),
                format!("RMSE {rmse} m"),
                format!("max err {maxe} m"),
                format!("saturated {sat} %"),
                format!(
                    "p50 {}, p99 {}",
                    us(run.solve_time.p50),
                    us(run.solve_time.p99)
                ),
            ]);
        }
    }
    if let Some(r) = s.prediction {
        for d in &r.designs {
            let mut cells: Vec<String> = match &d.skipped {
                Some(_) => vec!["skipped".into()],
                None => r
                    .horizons
                    .iter()
                    .zip(&d.position_rmse)
                    .map(|(h, v)| format!("{h} s: {:.2} mm", v * 1e3))
                    .collect(),
            };
            cells.resize(4, String::new());
            if r.horizons.len() > 4 && d.skipped.is_none() {
                cells[3] = format!("… ({} horizons)", r.horizons.len());
            }
            rows.push([
                "prediction".into(),
                d.design.clone(),
                cells[0].clone(),
                cells[1].clone(),
                cells[2].clone(),
                cells[3].clone(),
            ]);
        }
    }
    if let Some(r) = s.ltr {
        for p in &r.points {
            rows.push([
                "ltr".into(),
                format!("ρ = {:e}", p.rho),
                format!("e_LTR {}", num(p.ltr_error)),
                format!("loop err {}", num(p.loop_error)),
                format!("peak S {}", num(p.sweep.peak_sensitivity)),
                format!("peak T {}", num(p.sweep.peak_complementary)),
            ]);
        }
    }
    (head, rows)
}

/// The summary as a Markdown table.
pub fn summary_markdown(s: &Studies<'_>) -> String {
    let (head, rows) = summary_rows(s);
    if rows.is_empty() {
        return "No study was given.\n".into();
    }
    let mut md = format!("| {} |\n", head.join(" | "));
    md.push_str(&format!("|{}\n", " --- |".repeat(head.len())));
    for r in rows {
        md.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    md
}

/// The summary as an aligned plain-text table for the terminal.
pub fn summary_table(s: &Studies<'_>) -> String {
    let (head, rows) = summary_rows(s);
    if rows.is_empty() {
        return "no study\n".into();
    }
    let mut width: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for r in &rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        let mut l = String::new();
        for (i, (c, w)) in cells.iter().zip(&width).enumerate() {
            if i > 0 {
                l.push_str("  ");
            }
            l.push_str(c);
            if i + 1 < cells.len() {
                l.push_str(&" ".repeat(w - c.chars().count()));
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut out = line(head.clone());
    out.push_str(&line(
        width
            .iter()
            .map(|w| "-".repeat(*w))
            .collect::<Vec<_>>()
            .iter()
            .map(String::as_str)
            .collect(),
    ));
    for r in &rows {
        out.push_str(&line(r.iter().map(String::as_str).collect()));
    }
    out
}
