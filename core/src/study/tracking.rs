//! The `tracking` study: the closed loop of a true plant with a tuned controller per solver, with
//! metrics per output, input and solver (docs/quadrotor.md), and against the controller's rate and
//! output limits when it has them (docs/method.md §15).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::mpc::{OutputBounds, RateBounds, StepStatus};
use crate::reference::{Reference, ReferenceSpec};
use crate::session::{Prepared, Session, SessionError, SolverKind};
use crate::sim::{Simulator, TruePlant};
use crate::tuning::{Formulation, TunedController};

use super::closed_loop::run_loop;
use super::limits::{limit_metrics, LimitMetrics, LimitTraces};
use super::seeds::{RunSeeds, TrackingSeeds};
use super::stats::SeedInterval;
use super::{
    check_compatible, invalid, per_channel, report, solver_name, steps_for, Progress, StudyError,
};

/// Parameters of the `tracking` study.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingParams {
    /// The plant simulated.
    pub truth: TruePlant,
    /// The reference followed.
    pub reference: ReferenceSpec,
    /// The solvers compared, each on its own run (same noise sequence).
    pub solvers: Vec<SolverKind>,
    /// Simulated duration, s (`None` = the reference's duration).
    pub duration: Option<f64>,
    /// Feed the `N`-sample preview `r(k+1..k+N)` (the paper) instead of holding `r(k)`.
    pub preview: bool,
    /// Settling band as a fraction of each move (0.02 = 2 %).
    pub settling_band: f64,
    /// Noise seeds to rerun the study with (docs/method.md §15); empty = the true plant's own
    /// seed, once. At most [`super::MAX_SEEDS`], all different.
    pub seeds: Vec<u64>,
}

impl TrackingParams {
    /// The given plant and reference with the unconstrained law, preview, a 2 % band and the true
    /// plant's own seed.
    pub fn new(truth: TruePlant, reference: ReferenceSpec) -> Self {
        Self {
            truth,
            reference,
            solvers: vec![SolverKind::UnconstrainedLs],
            duration: None,
            preview: true,
            settling_band: 0.02,
            seeds: Vec::new(),
        }
    }
}

/// One move of a controlled output's reference: a maximal run of samples where it changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveMetrics {
    /// When the reference starts moving, s.
    pub start_time: f64,
    /// When it arrives, s.
    pub end_time: f64,
    /// Value before.
    pub from: f64,
    /// Value after.
    pub to: f64,
    /// Overshoot beyond `to` in the direction of the move, as a fraction of `|to − from|` (≥ 0),
    /// over the window from `start_time` to the next move of this output (or the end).
    pub overshoot: f64,
    /// Time after `end_time` from which `|z − to| ≤ band·|to − from|` holds to the end of the
    /// window, s; `None` when it never settles inside the window.
    pub settling_time: Option<f64>,
}

/// Metrics of one controlled output (error `e(k) = z(k) − r(k)`, `z` noise-free).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputMetrics {
    /// `sqrt(mean e²)`.
    pub rmse: f64,
    /// `max |e|`.
    pub max_error: f64,
    /// `Σ |e|·Ts`.
    pub iae: f64,
    /// Largest overshoot fraction over the moves (0 without moves).
    pub max_overshoot: f64,
    /// Largest settling time over the moves; `None` if a move never settled or there is no move.
    pub max_settling_time: Option<f64>,
    /// Per move.
    pub moves: Vec<MoveMetrics>,
}

/// Metrics of one input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputMetrics {
    /// Fraction of samples in which the commanded input lay outside the actuator bounds (so the
    /// actuator saturated).
    pub saturated_fraction: f64,
    /// Largest distance of the commanded input outside the bounds.
    pub max_excess: f64,
    /// Mean distance outside the bounds over all samples.
    pub mean_excess: f64,
    /// Effort `Σ u_applied²·Ts`.
    pub effort: f64,
}

/// Solve-status counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StatusCounts {
    /// Optimal (or the exact unconstrained law).
    pub optimal: u64,
    /// Iteration limit hit.
    pub max_iterations: u64,
    /// Clipped least-squares fallback.
    pub fallback: u64,
}

/// Statistics of the per-step solve times, µs (nearest-rank percentiles).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TimeStats {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl TimeStats {
    /// Nearest-rank percentiles of `samples` (zeros when empty).
    pub fn of(samples: &[f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut s = samples.to_vec();
        s.sort_by(f64::total_cmp);
        let rank = |q: f64| s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
        Self {
            p50: rank(0.5),
            p99: rank(0.99),
            max: s[s.len() - 1],
            mean: s.iter().sum::<f64>() / s.len() as f64,
        }
    }
}

/// One solver's closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverRun {
    /// Solver name (`unconstrained_ls`, …).
    pub solver: String,
    /// Per controlled output.
    pub outputs: Vec<OutputMetrics>,
    /// Per input.
    pub inputs: Vec<InputMetrics>,
    /// Status counts.
    pub status: StatusCounts,
    /// Solve-time statistics, µs.
    pub solve_time: TimeStats,
    /// Per-step solve times, µs (for histograms).
    pub solve_time_us: Vec<f64>,
    /// Noise-free controlled outputs `z[i][k]`.
    pub z: Vec<Vec<f64>>,
    /// Commanded inputs `u_commanded[i][k]`.
    pub u_commanded: Vec<Vec<f64>>,
    /// Applied (saturated) inputs `u_applied[i][k]`.
    pub u_applied: Vec<Vec<f64>>,
    /// The run against the controller's rate and output limits, with the per-sample slack and
    /// active limits; present when the controller has rate or output limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<LimitMetrics>,
}

/// The `tracking` report: the reference once, then one run per solver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingReport {
    /// Sample time, s.
    pub ts: f64,
    /// Sample times `t[k] = k·Ts`, s.
    pub time: Vec<f64>,
    /// The reference `reference[i][k]` (XY path: outputs 0 and 1).
    pub reference: Vec<Vec<f64>>,
    /// Actuator lower bounds.
    pub lower: Vec<f64>,
    /// Actuator upper bounds.
    pub upper: Vec<f64>,
    /// The controller's rate limits on `Δu` (`TuningSpec.rate_bounds`), if any; in JSON an
    /// unbounded side is `null`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "crate::tuning::limits_serde::rate"
    )]
    pub rate_bounds: Option<RateBounds>,
    /// The controller's output limits (`TuningSpec.output_bounds`), if any; in JSON an unbounded
    /// side is `null`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "crate::tuning::limits_serde::output"
    )]
    pub output_bounds: Option<OutputBounds>,
    /// Whether the preview was fed.
    pub preview: bool,
    /// Settling band used.
    pub settling_band: f64,
    /// One run per requested solver, in request order.
    pub runs: Vec<SolverRun>,
    /// The controller's tuning warnings.
    pub warnings: Vec<String>,
    /// The figures over the seeds, when the study ran more than one (the rest of the report is
    /// the first seed's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<TrackingSeeds>,
}

/// The moves of one reference channel (see [`MoveMetrics`]).
fn moves_of(r: &[f64]) -> Vec<(usize, usize)> {
    let scale = r.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
    let tol = 1e-12 * scale;
    let mut out = Vec::new();
    let mut k = 1;
    while k < r.len() {
        if (r[k] - r[k - 1]).abs() > tol {
            let start = k;
            while k + 1 < r.len() && (r[k + 1] - r[k]).abs() > tol {
                k += 1;
            }
            out.push((start, k));
        }
        k += 1;
    }
    out
}

fn output_metrics(z: &[f64], r: &[f64], ts: f64, band: f64) -> OutputMetrics {
    let n = z.len().max(1) as f64;
    let (mut se, mut maxe, mut iae) = (0.0, 0.0_f64, 0.0);
    for (zi, ri) in z.iter().zip(r) {
        let e = zi - ri;
        se += e * e;
        maxe = maxe.max(e.abs());
        iae += e.abs() * ts;
    }
    let mv = moves_of(r);
    let mut moves = Vec::with_capacity(mv.len());
    for (idx, &(start, end)) in mv.iter().enumerate() {
        let window_end = mv.get(idx + 1).map_or(z.len(), |m| m.0);
        let (from, to) = (r[start - 1], r[end]);
        let size = (to - from).abs();
        let dir = (to - from).signum();
        let overshoot = z[start..window_end]
            .iter()
            .map(|v| (v - to) * dir)
            .fold(0.0_f64, f64::max)
            / size;
        // last sample outside the band in [end, window_end)
        let tol = band * size;
        let last_out = (end..window_end).rev().find(|&k| (z[k] - to).abs() > tol);
        let settling_time = match last_out {
            None => Some(0.0),
            Some(k) if k + 1 < window_end => Some((k + 1 - end) as f64 * ts),
            Some(_) => None,
        };
        moves.push(MoveMetrics {
            start_time: start as f64 * ts,
            end_time: end as f64 * ts,
            from,
            to,
            overshoot,
            settling_time,
        });
    }
    let max_overshoot = moves.iter().map(|m| m.overshoot).fold(0.0, f64::max);
    let max_settling_time = if moves.is_empty() {
        None
    } else {
        moves
            .iter()
            .try_fold(0.0_f64, |acc, m| m.settling_time.map(|s| acc.max(s)))
    };
    OutputMetrics {
        rmse: (se / n).sqrt(),
        max_error: maxe,
        iae,
        max_overshoot,
        max_settling_time,
        moves,
    }
}

fn input_metrics(cmd: &[f64], app: &[f64], lo: f64, hi: f64, ts: f64) -> InputMetrics {
    let n = cmd.len().max(1) as f64;
    let mut sat = 0usize;
    let (mut maxx, mut sumx) = (0.0_f64, 0.0);
    for &u in cmd {
        let x = (u - hi).max(lo - u).max(0.0);
        if x > 0.0 {
            sat += 1;
        }
        maxx = maxx.max(x);
        sumx += x;
    }
    InputMetrics {
        saturated_fraction: sat as f64 / n,
        max_excess: maxx,
        mean_excess: sumx / n,
        effort: app.iter().map(|u| u * u * ts).sum(),
    }
}

/// The `tracking` study: the closed loop of `truth` with `ctrl` (through [`Session`]) for each
/// requested solver, following the reference; metrics per output, input and solver, and the time
/// series. Each run starts from the plant's `x0`, a zero estimate and the same noise seed.
///
/// With several `seeds` every run repeats on the noise of each, and the report is the first
/// seed's with the `seeds` section (see [`super::seeds`]).
pub fn tracking(
    ctrl: Arc<TunedController>,
    params: &TrackingParams,
    progress: Progress<'_>,
) -> Result<TrackingReport, StudyError> {
    if ctrl.spec.formulation != Formulation::Tracking {
        return Err(invalid(
            "controller.spec.formulation",
            "the tracking study needs a controller of the tracking form",
        ));
    }
    if params.solvers.is_empty() {
        return Err(invalid("solvers", "name at least one solver"));
    }
    if !(params.settling_band.is_finite() && params.settling_band > 0.0) {
        return Err(invalid(
            "settling_band",
            format!("must be finite and > 0, got {}", params.settling_band),
        ));
    }
    let ts = ctrl.spec.sample_time;
    params.truth.validate()?;
    check_compatible(&ctrl.plant, &params.truth)?;
    let reference = Reference::build(&params.reference, ts)?;
    if reference.dim() != ctrl.plant.ncontrolled() {
        return Err(invalid(
            "reference",
            format!(
                "has {} values per sample, the controller has {} controlled outputs",
                reference.dim(),
                ctrl.plant.ncontrolled()
            ),
        ));
    }
    let steps = steps_for(params.duration, &reference, ts)?;
    let seeds = super::seeds::resolve(&params.seeds, params.truth.seed)?;
    let prep = Arc::new(
        Prepared::new(Arc::clone(&ctrl))
            .map_err(|e| StudyError::Numerical(format!("preparing the controller: {e}")))?,
    );
    let n = seeds.len();
    let mut reps = Vec::with_capacity(n);
    for (i, &seed) in seeds.iter().enumerate() {
        let truth = TruePlant {
            seed,
            ..params.truth.clone()
        };
        let suffix = if n > 1 {
            format!(" (seed {}/{n})", i + 1)
        } else {
            String::new()
        };
        let sub =
            |f: f64, stage: &str| progress((i as f64 + f) / n as f64, &format!("{stage}{suffix}"));
        reps.push(run_seed(
            &ctrl, params, &prep, &reference, steps, &truth, &sub,
        )?);
    }
    let summary = (n > 1).then(|| tracking_seeds(&seeds, &reps));
    let mut first = reps.swap_remove(0);
    first.seeds = summary;
    report(progress, 1.0, "tracking: done")?;
    Ok(first)
}

/// One seed of the tracking study: a run of `truth` per solver.
fn run_seed(
    ctrl: &Arc<TunedController>,
    params: &TrackingParams,
    prep: &Arc<Prepared>,
    reference: &Reference,
    steps: usize,
    truth: &TruePlant,
    progress: Progress<'_>,
) -> Result<TrackingReport, StudyError> {
    let ts = ctrl.spec.sample_time;
    // Open every session first so an unavailable solver is refused before any work.
    let mut sessions = Vec::with_capacity(params.solvers.len());
    for (i, &s) in params.solvers.iter().enumerate() {
        let sess = Session::open(Arc::clone(prep), s, &[], &[]).map_err(|e| match e {
            SessionError::Unavailable(reason) => invalid(format!("solvers[{i}]"), reason),
            other => invalid(format!("solvers[{i}]"), other.to_string()),
        })?;
        sessions.push(sess);
    }
    report(progress, 0.0, "tracking")?;
    let nsol = params.solvers.len() as f64;
    let r_ch = per_channel(
        &(0..steps)
            .map(|k| reference.at(k).to_vec())
            .collect::<Vec<_>>(),
    );
    let has_limits = ctrl.spec.rate_bounds.is_some() || ctrl.spec.output_bounds.is_some();
    let mut runs = Vec::with_capacity(sessions.len());
    for (i, (mut sess, &solver)) in sessions.into_iter().zip(&params.solvers).enumerate() {
        let stage = format!("tracking: {}", solver_name(solver));
        let mut sim = Simulator::new(truth, ts)?;
        let mut cb = |f: f64| report(progress, (i as f64 + f) / nsol, &stage);
        let rec = run_loop(
            &mut sess,
            solver,
            &mut sim,
            reference,
            steps,
            params.preview,
            &mut cb,
        )?;
        let z = per_channel(&rec.z);
        let u_commanded = per_channel(&rec.u_cmd);
        let u_applied = per_channel(&rec.u_app);
        let limits = has_limits.then(|| {
            limit_metrics(
                ctrl.spec.rate_bounds.as_ref(),
                ctrl.spec.output_bounds.as_ref(),
                &z,
                &u_commanded,
                &u_applied,
                LimitTraces {
                    slack_max: rec.slack_max,
                    active_rate_bounds: rec.active_rate_bounds,
                    active_output_bounds: rec.active_output_bounds,
                },
            )
        });
        let outputs = z
            .iter()
            .zip(&r_ch)
            .map(|(zi, ri)| output_metrics(zi, ri, ts, params.settling_band))
            .collect();
        let inputs = u_commanded
            .iter()
            .zip(&u_applied)
            .enumerate()
            .map(|(j, (c, a))| {
                input_metrics(c, a, params.truth.lower[j], params.truth.upper[j], ts)
            })
            .collect();
        let mut status = StatusCounts::default();
        for s in &rec.status {
            match s {
                StepStatus::Optimal => status.optimal += 1,
                StepStatus::MaxIterations => status.max_iterations += 1,
                StepStatus::Fallback => status.fallback += 1,
            }
        }
        runs.push(SolverRun {
            solver: solver_name(solver).into(),
            outputs,
            inputs,
            status,
            solve_time: TimeStats::of(&rec.solve_time_us),
            solve_time_us: rec.solve_time_us,
            z,
            u_commanded,
            u_applied,
            limits,
        });
    }
    Ok(TrackingReport {
        ts,
        time: (0..steps).map(|k| k as f64 * ts).collect(),
        reference: r_ch,
        lower: params.truth.lower.clone(),
        upper: params.truth.upper.clone(),
        rate_bounds: ctrl.spec.rate_bounds.clone(),
        output_bounds: ctrl.spec.output_bounds.clone(),
        preview: params.preview,
        settling_band: params.settling_band,
        runs,
        warnings: ctrl.diagnostics.warnings.clone(),
        seeds: None,
    })
}

/// Summarise the per-seed tracking reports (same runs, seed order).
fn tracking_seeds(seeds: &[u64], reps: &[TrackingReport]) -> TrackingSeeds {
    let first = &reps[0];
    let find = |name: &str| first.runs.iter().position(|r| r.solver == name);
    let base = find("unconstrained_clipped").or_else(|| find("unconstrained_ls"));
    let per_seed = |ri: usize, o: usize, f: fn(&OutputMetrics) -> f64| -> Vec<f64> {
        reps.iter().map(|r| f(&r.runs[ri].outputs[o])).collect()
    };
    let rmse = |o: &OutputMetrics| o.rmse;
    let max_error = |o: &OutputMetrics| o.max_error;
    let iae = |o: &OutputMetrics| o.iae;
    let runs = first
        .runs
        .iter()
        .enumerate()
        .map(|(ri, run)| {
            let np = run.outputs.len();
            let over = |f: fn(&OutputMetrics) -> f64| -> Vec<SeedInterval> {
                (0..np)
                    .map(|o| SeedInterval::of(per_seed(ri, o, f)))
                    .collect()
            };
            let against = |f: fn(&OutputMetrics) -> f64| -> Vec<SeedInterval> {
                match base {
                    Some(b) if b != ri => (0..np)
                        .map(|o| SeedInterval::ratio(&per_seed(b, o, f), &per_seed(ri, o, f)))
                        .collect(),
                    _ => Vec::new(),
                }
            };
            RunSeeds {
                solver: run.solver.clone(),
                rmse: over(rmse),
                max_error: over(max_error),
                iae: over(iae),
                rmse_advantage: against(rmse),
                max_error_advantage: against(max_error),
            }
        })
        .collect();
    TrackingSeeds {
        seeds: seeds.to_vec(),
        baseline: base,
        runs,
    }
}
