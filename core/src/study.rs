//! The studies of the paper's experiment (docs/quadrotor.md, "What the reproduction shows"), without
//! gRPC: closed-loop `tracking` of a [`TruePlant`] per solver, open-loop output `prediction` per
//! observer design (Fig. 3), and the `ltr` sweep over ρ (Sec. 3.3).
//!
//! Every study takes a progress callback `progress(fraction, stage) -> bool`; returning `false`
//! cancels the study, which then returns [`StudyError::Cancelled`]. Reports are plain serde types
//! laid out for plotting: time series are per channel (`z[i][k]` = output i at sample k).
//!
//! The controller runs as a [`Session`]: when the plant has input-gain tables it predicts and
//! observes with the scheduled `B(u(k−1))` (docs/method.md §4). The true plant applies its own gains
//! (docs/quadrotor.md: the table's shape with other levels), so the controller sees that mismatch like
//! any other.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::lti::Mat;
use crate::reference::{Reference, ReferenceError, ReferenceSpec};
use crate::session::{Prepared, Session, SessionError, SolveStatus, SolverKind};
use crate::sim::{SimError, Simulator, TruePlant};
use crate::tuning::{
    self, DisturbanceModel, Formulation, LoopSweep, ObserverSpec, Plant, TunedController,
    TuningError, TuningSpec, WeightPreset,
};

/// Why a study failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudyError {
    /// Malformed request: the field and why.
    #[error("{field}: {reason}")]
    Invalid {
        /// Field path, e.g. `reference.waypoints.points[1][0]`.
        field: String,
        /// Why.
        reason: String,
    },
    /// The progress callback asked to stop.
    #[error("the study was cancelled")]
    Cancelled,
    /// A controller of the study could not be tuned.
    #[error("tuning the {design} controller: {source}")]
    Tuning {
        /// Which design.
        design: String,
        /// The tuning error.
        source: TuningError,
    },
    /// A control step failed.
    #[error("{solver} at step {step}: {source}")]
    Session {
        /// Which solver.
        solver: String,
        /// Step index (0-based).
        step: usize,
        /// The session error.
        source: SessionError,
    },
    /// Numerical trouble (e.g. the closed loop diverged).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

impl StudyError {
    /// True when the request itself is malformed (INVALID_ARGUMENT).
    pub fn is_invalid_argument(&self) -> bool {
        match self {
            StudyError::Invalid { .. } => true,
            StudyError::Tuning { source, .. } => source.is_invalid_argument(),
            _ => false,
        }
    }
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> StudyError {
    StudyError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

impl From<ReferenceError> for StudyError {
    fn from(e: ReferenceError) -> Self {
        StudyError::Invalid {
            field: e.field,
            reason: e.reason,
        }
    }
}

impl From<SimError> for StudyError {
    fn from(e: SimError) -> Self {
        match e {
            SimError::Invalid(e) => e.into(),
            SimError::Numerical(s) => StudyError::Numerical(s),
        }
    }
}

/// The progress callback: `(fraction in [0, 1], stage) -> keep going`.
pub type Progress<'a> = &'a dyn Fn(f64, &str) -> bool;

/// Most samples of a simulated loop between two progress calls, so that a cancelled study stops
/// within this many steps however long it is.
const PROGRESS_EVERY_MAX: usize = 10;

fn report(progress: Progress<'_>, fraction: f64, stage: &str) -> Result<(), StudyError> {
    if progress(fraction.clamp(0.0, 1.0), stage) {
        Ok(())
    } else {
        Err(StudyError::Cancelled)
    }
}

/// The API name of a solver (`unconstrained_ls`, `clarabel_qp`, `osqp_qp`).
pub fn solver_name(s: SolverKind) -> &'static str {
    match s {
        SolverKind::UnconstrainedLs => "unconstrained_ls",
        SolverKind::ClarabelQp => "clarabel_qp",
        SolverKind::OsqpQp => "osqp_qp",
    }
}

/// Parse a solver name (as [`solver_name`] writes it); `field` names the request field.
pub fn parse_solver(field: &str, name: &str) -> Result<SolverKind, StudyError> {
    match name {
        "unconstrained_ls" => Ok(SolverKind::UnconstrainedLs),
        "clarabel_qp" => Ok(SolverKind::ClarabelQp),
        "osqp_qp" => Ok(SolverKind::OsqpQp),
        other => Err(invalid(
            field,
            format!("unknown solver {other:?} (expected unconstrained_ls, clarabel_qp or osqp_qp)"),
        )),
    }
}

fn steps_for(duration: Option<f64>, reference: &Reference, ts: f64) -> Result<usize, StudyError> {
    let d = match duration {
        None => reference.duration(),
        Some(d) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(
                    "duration",
                    format!("must be finite and > 0, got {d}"),
                ));
            }
            d
        }
    };
    let k = (d / ts + 1e-9).floor() + 1.0;
    if k > crate::reference::MAX_SAMPLES as f64 {
        return Err(invalid(
            "duration",
            format!("more than {} samples", crate::reference::MAX_SAMPLES),
        ));
    }
    Ok(k as usize)
}

fn check_compatible(pl: &Plant, truth: &TruePlant) -> Result<(), StudyError> {
    let checks = [
        ("truth.b", "inputs", truth.ninputs(), pl.ninputs()),
        (
            "truth.c_meas",
            "measured outputs",
            truth.noutputs(),
            pl.noutputs(),
        ),
        (
            "truth.c_control",
            "controlled outputs",
            truth.ncontrolled(),
            pl.ncontrolled(),
        ),
    ];
    for (field, what, got, want) in checks {
        if got != want {
            return Err(invalid(
                field,
                format!("the true plant has {got} {what}, the controller's plant {want}"),
            ));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The closed loop
// ---------------------------------------------------------------------------------------------

/// What one closed-loop run records, per sample k (time k·Ts).
struct LoopRecord {
    z: Vec<Vec<f64>>,
    y_clean: Vec<Vec<f64>>,
    u_cmd: Vec<Vec<f64>>,
    u_app: Vec<Vec<f64>>,
    status: Vec<SolveStatus>,
    solve_time_us: Vec<f64>,
    active_bounds: Vec<u32>,
}

/// Run `steps` samples of the loop: measure y(k), step the session with the preview
/// r(k+1..k+N) (or r(k) held), hold u(k) on the true plant.
fn run_loop(
    session: &mut Session,
    solver: SolverKind,
    sim: &mut Simulator,
    reference: &Reference,
    steps: usize,
    preview: bool,
    progress: &mut dyn FnMut(f64) -> Result<(), StudyError>,
) -> Result<LoopRecord, StudyError> {
    let horizon = session.controller().spec.horizon;
    let mut rec = LoopRecord {
        z: Vec::with_capacity(steps),
        y_clean: Vec::with_capacity(steps),
        u_cmd: Vec::with_capacity(steps),
        u_app: Vec::with_capacity(steps),
        status: Vec::with_capacity(steps),
        solve_time_us: Vec::with_capacity(steps),
        active_bounds: Vec::with_capacity(steps),
    };
    let mut r = Vec::with_capacity(horizon * reference.dim());
    let every = (steps / 100).clamp(1, PROGRESS_EVERY_MAX);
    for k in 0..steps {
        if k % every == 0 {
            progress(k as f64 / steps as f64)?;
        }
        let y = sim.measure();
        rec.z.push(sim.controlled());
        rec.y_clean.push(sim.measured_clean());
        if preview {
            reference.preview_into(k, horizon, &mut r);
        } else {
            r.clear();
            r.extend_from_slice(reference.at(k));
        }
        let out = session
            .step(k as u64 + 1, &y, &r, Some(solver))
            .map_err(|source| StudyError::Session {
                solver: solver_name(solver).into(),
                step: k,
                source,
            })?;
        let ua = sim.advance(&out.u)?;
        rec.u_cmd.push(out.u);
        rec.u_app.push(ua);
        rec.status.push(out.status);
        rec.solve_time_us.push(out.solve_time_us);
        rec.active_bounds.push(out.active_bounds);
    }
    Ok(rec)
}

/// `[sample][channel]` → `[channel][sample]`.
fn per_channel(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let c = rows.first().map_or(0, Vec::len);
    (0..c)
        .map(|i| rows.iter().map(|r| r[i]).collect())
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Tracking study
// ---------------------------------------------------------------------------------------------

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
}

impl TrackingParams {
    /// The given plant and reference with the unconstrained law, preview and a 2 % band.
    pub fn new(truth: TruePlant, reference: ReferenceSpec) -> Self {
        Self {
            truth,
            reference,
            solvers: vec![SolverKind::UnconstrainedLs],
            duration: None,
            preview: true,
            settling_band: 0.02,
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
    /// Whether the preview was fed.
    pub preview: bool,
    /// Settling band used.
    pub settling_band: f64,
    /// One run per requested solver, in request order.
    pub runs: Vec<SolverRun>,
    /// The controller's tuning warnings.
    pub warnings: Vec<String>,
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
    let prep = Arc::new(
        Prepared::new(Arc::clone(&ctrl))
            .map_err(|e| StudyError::Numerical(format!("preparing the controller: {e}")))?,
    );
    // Open every session first so an unavailable solver is refused before any work.
    let mut sessions = Vec::with_capacity(params.solvers.len());
    for (i, &s) in params.solvers.iter().enumerate() {
        let sess = Session::open(Arc::clone(&prep), s, &[], &[]).map_err(|e| match e {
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
    let mut runs = Vec::with_capacity(sessions.len());
    for (i, (mut sess, &solver)) in sessions.into_iter().zip(&params.solvers).enumerate() {
        let stage = format!("tracking: {}", solver_name(solver));
        let mut sim = Simulator::new(&params.truth, ts)?;
        let mut cb = |f: f64| report(progress, (i as f64 + f) / nsol, &stage);
        let rec = run_loop(
            &mut sess,
            solver,
            &mut sim,
            &reference,
            steps,
            params.preview,
            &mut cb,
        )?;
        let z = per_channel(&rec.z);
        let u_commanded = per_channel(&rec.u_cmd);
        let u_applied = per_channel(&rec.u_app);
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
                SolveStatus::Optimal => status.optimal += 1,
                SolveStatus::MaxIterations => status.max_iterations += 1,
                SolveStatus::Fallback => status.fallback += 1,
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
        });
    }
    report(progress, 1.0, "tracking: done")?;
    Ok(TrackingReport {
        ts,
        time: (0..steps).map(|k| k as f64 * ts).collect(),
        reference: r_ch,
        lower: params.truth.lower.clone(),
        upper: params.truth.upper.clone(),
        preview: params.preview,
        settling_band: params.settling_band,
        runs,
        warnings: ctrl.diagnostics.warnings.clone(),
    })
}

// ---------------------------------------------------------------------------------------------
// Prediction study
// ---------------------------------------------------------------------------------------------

/// An observer design compared by the `prediction` study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ObserverDesign {
    /// The proposed observer: J(s) by loop shaping with this W1 preset (not `Custom`).
    LoopShaping(WeightPreset),
    /// A Kalman baseline with this disturbance model.
    Kalman(DisturbanceModel),
}

impl ObserverDesign {
    /// The API name: `inverse`, `input_disturbance`, `static`, `kalman_nominal`,
    /// `kalman_output_integrators`, `kalman_input_integrators`.
    pub fn name(&self) -> &'static str {
        match self {
            ObserverDesign::LoopShaping(WeightPreset::Inverse) => "inverse",
            ObserverDesign::LoopShaping(WeightPreset::InputDisturbance) => "input_disturbance",
            ObserverDesign::LoopShaping(WeightPreset::Static) => "static",
            ObserverDesign::LoopShaping(WeightPreset::Custom) => "custom",
            ObserverDesign::Kalman(DisturbanceModel::None) => "kalman_nominal",
            ObserverDesign::Kalman(DisturbanceModel::OutputIntegrators) => {
                "kalman_output_integrators"
            }
            ObserverDesign::Kalman(DisturbanceModel::InputIntegrators) => {
                "kalman_input_integrators"
            }
        }
    }

    /// The three W1 presets and the three Kalman baselines.
    pub fn all() -> Vec<ObserverDesign> {
        vec![
            ObserverDesign::LoopShaping(WeightPreset::Inverse),
            ObserverDesign::LoopShaping(WeightPreset::InputDisturbance),
            ObserverDesign::LoopShaping(WeightPreset::Static),
            ObserverDesign::Kalman(DisturbanceModel::None),
            ObserverDesign::Kalman(DisturbanceModel::OutputIntegrators),
            ObserverDesign::Kalman(DisturbanceModel::InputIntegrators),
        ]
    }
}

/// Parameters of the `prediction` study.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionParams {
    /// The plant simulated.
    pub truth: TruePlant,
    /// The reference the driving closed loop follows.
    pub reference: ReferenceSpec,
    /// The designs compared.
    pub designs: Vec<ObserverDesign>,
    /// The controller whose closed loop (unconstrained law, preview) drives the true plant.
    pub driver: ObserverDesign,
    /// Prediction horizons, s (rounded to whole samples, at least one).
    pub horizons: Vec<f64>,
    /// Simulated duration, s (`None` = the reference's duration).
    pub duration: Option<f64>,
    /// Instants before this time are not scored (the observers' start-up transient), s.
    pub warmup: f64,
    /// Correlation time τ_d of the Kalman random-walk disturbance states, s (see
    /// [`kalman_covariances`]).
    pub kalman_disturbance_time: f64,
    /// Use the nominal plant's input-gain tables on the known inputs (`B(u)`, docs/method.md §4) in the
    /// observers and the predictions.
    pub schedule_input_gain: bool,
    /// Number of example prediction traces per design (evenly spread over the scored instants).
    pub traces: usize,
}

impl PredictionParams {
    /// All designs, driven by the `input_disturbance` controller, horizons 0.6/1.5/3 s, 5 s warm-up,
    /// τ_d = 1 s, scheduled input gain, 4 traces.
    pub fn new(truth: TruePlant, reference: ReferenceSpec) -> Self {
        Self {
            truth,
            reference,
            designs: ObserverDesign::all(),
            driver: ObserverDesign::LoopShaping(WeightPreset::InputDisturbance),
            horizons: vec![0.6, 1.5, 3.0],
            duration: None,
            warmup: 5.0,
            kalman_disturbance_time: 1.0,
            schedule_input_gain: true,
            traces: 4,
        }
    }
}

/// An example open-loop prediction from one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionTrace {
    /// The instant the observer loop is opened, s.
    pub start_time: f64,
    /// Times of the predicted samples, s.
    pub time: Vec<f64>,
    /// Predicted measured outputs `predicted[i][h]`.
    pub predicted: Vec<Vec<f64>>,
    /// Noise-free true measured outputs `actual[i][h]`.
    pub actual: Vec<Vec<f64>>,
}

/// One design's prediction errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignPrediction {
    /// Design name.
    pub design: String,
    /// Why the design was left out (it does not tune on this plant), or `None`.
    pub skipped: Option<String>,
    /// Disturbance states d of the design.
    pub disturbance_states: usize,
    /// RMSE of the positions per horizon (RMS over the position outputs), m.
    pub position_rmse: Vec<f64>,
    /// RMSE per horizon and measured output `output_rmse[h][i]`.
    pub output_rmse: Vec<Vec<f64>>,
    /// Example traces.
    pub traces: Vec<PredictionTrace>,
}

/// The `prediction` report (paper Fig. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionReport {
    /// Horizons requested, s.
    pub horizons: Vec<f64>,
    /// The same in samples.
    pub horizon_steps: Vec<usize>,
    /// Measured outputs counted as positions (rows of C_meas that are rows of C_control; all
    /// measured outputs when none is).
    pub position_outputs: Vec<usize>,
    /// Number of scored instants.
    pub instants: usize,
    /// The driving controller.
    pub driver: String,
    /// Whether `B(u)` was scheduled in the observers and predictions.
    pub schedule_input_gain: bool,
    /// Per design, in request order.
    pub designs: Vec<DesignPrediction>,
    /// What the driving loop did (for context): fraction of samples with a saturated input.
    pub driver_saturated_fraction: f64,
    /// Driving loop noise-free measured outputs `y[i][k]` (for plotting the traces in context).
    pub measured: Vec<Vec<f64>>,
    /// Sample times, s.
    pub time: Vec<f64>,
}

/// The spec of `design` derived from `base` (loop-shaping parameters taken from `base.observer`
/// when it is a loop-shaping spec, else the paper's ω_B rules cannot be guessed: an error).
fn design_spec(
    base: &TuningSpec,
    design: ObserverDesign,
    kalman: Option<(Mat, Mat)>,
) -> Result<TuningSpec, StudyError> {
    let mut spec = base.clone();
    spec.observer = match design {
        ObserverDesign::LoopShaping(WeightPreset::Custom) => return Err(invalid(
            "designs",
            "the custom preset is not a study design (give its controller to the tracking study)",
        )),
        ObserverDesign::LoopShaping(preset) => match &base.observer {
            ObserverSpec::LoopShaping {
                bandwidth,
                integral_bandwidth,
                gamma_factor,
                w2,
                ..
            } => ObserverSpec::LoopShaping {
                bandwidth: *bandwidth,
                preset,
                integral_bandwidth: *integral_bandwidth,
                gamma_factor: *gamma_factor,
                w1: None,
                w2: w2.clone(),
            },
            ObserverSpec::Kalman { .. } => return Err(invalid(
                "spec.observer",
                "the loop-shaping designs take ω_B, ω_I and the γ factor from a loop-shaping spec",
            )),
        },
        ObserverDesign::Kalman(disturbance) => ObserverSpec::Kalman {
            process_noise: kalman.as_ref().map(|k| k.0.clone()),
            measurement_noise: kalman.map(|k| k.1),
            disturbance,
        },
    };
    Ok(spec)
}

/// The Kalman baselines' covariances from the true plant (a documented choice):
/// measurement `V = diag(σ_i²)` (the sim's noise, floored at 1e-12); the plant-state process noise
/// is an input-equivalent white noise held over the sample, `Q_nn = B_nk Σ_w B_nkᵀ + 1e-9 I`, with
/// `σ_w,i² = d_i² + ((f_i − 1)·0.5)²` (the constant disturbance plus the gain mismatch at half
/// scale); disturbance states are random walks that can drift by their scale within τ_d:
/// input integrators `Σ_w·Ts/τ_d`, output integrators `σ_i²·Ts/τ_d` (the output's noise level).
pub fn kalman_covariances(
    truth: &TruePlant,
    b_nk: &Mat,
    c_dk: &Mat,
    disturbance: DisturbanceModel,
    ts: f64,
    tau_d: f64,
) -> (Mat, Mat) {
    let (n, m, l) = (b_nk.nrows(), b_nk.ncols(), truth.noutputs());
    let sw: Vec<f64> = (0..m)
        .map(|i| {
            let d = truth.disturbance.get(i).copied().unwrap_or(0.0);
            let f = truth.gain_factor.get(i).copied().unwrap_or(1.0);
            d * d + ((f - 1.0) * 0.5).powi(2)
        })
        .collect();
    let sigma_w = Mat::from_diagonal(&nalgebra::DVector::from_vec(sw.clone()));
    let v_diag: Vec<f64> = truth.noise_std.iter().map(|s| (s * s).max(1e-12)).collect();
    let v = Mat::from_diagonal(&nalgebra::DVector::from_vec(v_diag.clone()));
    let d = match disturbance {
        DisturbanceModel::None => 0,
        DisturbanceModel::OutputIntegrators => c_dk.ncols(),
        DisturbanceModel::InputIntegrators => m,
    };
    let mut q = Mat::zeros(n + d, n + d);
    let qn = b_nk * &sigma_w * b_nk.transpose() + Mat::identity(n, n) * 1e-9;
    q.view_mut((0, 0), (n, n)).copy_from(&qn);
    let rate = ts / tau_d;
    match disturbance {
        DisturbanceModel::None => {}
        DisturbanceModel::InputIntegrators => {
            for (i, s) in sw.iter().enumerate() {
                q[(n + i, n + i)] = s.max(1e-12) * rate;
            }
        }
        DisturbanceModel::OutputIntegrators => {
            for k in 0..d {
                let row = (0..l).find(|&r| c_dk[(r, k)] != 0.0).unwrap_or(0);
                q[(n + k, n + k)] = v_diag.get(row).copied().unwrap_or(1e-12) * rate;
            }
        }
    }
    (q, v)
}

fn tune_design(
    plant: &Plant,
    base: &TuningSpec,
    design: ObserverDesign,
    params: &PredictionParams,
) -> Result<TunedController, StudyError> {
    let wrap = |source: TuningError| StudyError::Tuning {
        design: design.name().into(),
        source,
    };
    let spec = match design {
        ObserverDesign::Kalman(dist) => {
            // Tune once with the defaults to learn the disturbance structure, then with the
            // study's covariances.
            let probe = tuning::tune_without_sweep(plant, &design_spec(base, design, None)?)
                .map_err(wrap)?;
            let cov = kalman_covariances(
                &params.truth,
                &probe.observer.b_nk,
                &probe.observer.c_dk,
                dist,
                base.sample_time,
                params.kalman_disturbance_time,
            );
            design_spec(base, design, Some(cov))?
        }
        ObserverDesign::LoopShaping(_) => design_spec(base, design, None)?,
    };
    tuning::tune_without_sweep(plant, &spec).map_err(wrap)
}

fn matvec(m: &Mat, x: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; m.nrows()];
    for (j, &xj) in x.iter().enumerate() {
        for (i, o) in out.iter_mut().enumerate() {
            *o += m[(i, j)] * xj;
        }
    }
    out
}

fn add_into(acc: &mut [f64], v: &[f64]) {
    for (a, b) in acc.iter_mut().zip(v) {
        *a += b;
    }
}

/// The `prediction` study (paper Fig. 3): drive `truth` in closed loop with the `driver` controller
/// following the reference; run every design's observer (eq. 8, fed the measured outputs and the
/// applied inputs) on the same data; at every instant after the warm-up open the observer loop and
/// predict the measured outputs `h` samples ahead with the design's own `A_aug, B_aug, C_aug` from
/// the filtered estimate `x̂(k|k)` and the known future inputs; compare with the noise-free true
/// outputs. Designs that do not tune on the plant are reported as skipped.
pub fn prediction(
    plant: &Plant,
    spec: &TuningSpec,
    params: &PredictionParams,
    progress: Progress<'_>,
) -> Result<PredictionReport, StudyError> {
    let ts = spec.sample_time;
    if !(ts.is_finite() && ts > 0.0) {
        return Err(invalid("spec.sample_time", "must be finite and > 0"));
    }
    if params.designs.is_empty() {
        return Err(invalid("designs", "name at least one observer design"));
    }
    if params.horizons.is_empty() {
        return Err(invalid("horizons", "name at least one horizon"));
    }
    let mut horizon_steps = Vec::with_capacity(params.horizons.len());
    for (i, &h) in params.horizons.iter().enumerate() {
        if !(h.is_finite() && h > 0.0) {
            return Err(invalid(
                format!("horizons[{i}]"),
                format!("must be finite and > 0, got {h}"),
            ));
        }
        let k = (h / ts).round();
        if k > crate::reference::MAX_SAMPLES as f64 {
            return Err(invalid(
                format!("horizons[{i}]"),
                format!(
                    "{h} s is more than {} samples",
                    crate::reference::MAX_SAMPLES
                ),
            ));
        }
        horizon_steps.push((k as usize).max(1));
    }
    if !(params.warmup.is_finite() && params.warmup >= 0.0) {
        return Err(invalid("warmup", "must be finite and >= 0"));
    }
    if !(params.kalman_disturbance_time.is_finite() && params.kalman_disturbance_time > 0.0) {
        return Err(invalid("kalman_disturbance_time", "must be finite and > 0"));
    }
    params.truth.validate()?;
    let h_max = horizon_steps.iter().copied().max().unwrap_or(1);
    report(progress, 0.0, "prediction: tuning")?;
    // The driving loop.
    check_compatible(plant, &params.truth)?;
    let driver = Arc::new(tune_design(plant, spec, params.driver, params)?);
    let reference = Reference::build(&params.reference, ts)?;
    if reference.dim() != plant.ncontrolled() {
        return Err(invalid(
            "reference",
            format!(
                "has {} values per sample, the plant has {} controlled outputs",
                reference.dim(),
                plant.ncontrolled()
            ),
        ));
    }
    if driver.spec.formulation != Formulation::Tracking {
        return Err(invalid(
            "spec.formulation",
            "the driving closed loop needs the tracking form",
        ));
    }
    let steps = steps_for(params.duration, &reference, ts)?;
    let warm = (params.warmup / ts).ceil().min(usize::MAX as f64) as usize;
    if warm.saturating_add(h_max) >= steps {
        return Err(invalid(
            "duration",
            format!(
                "{steps} samples leave no instant to score after the {warm}-sample warm-up with a \
                 {h_max}-sample horizon"
            ),
        ));
    }
    // Tune all designs before the (longer) simulation so a bad request fails early.
    let mut tuned: Vec<Result<TunedController, String>> = Vec::with_capacity(params.designs.len());
    for (i, &d) in params.designs.iter().enumerate() {
        report(
            progress,
            0.1 * i as f64 / params.designs.len() as f64,
            "prediction: tuning",
        )?;
        match tune_design(plant, spec, d, params) {
            Ok(c) => tuned.push(Ok(c)),
            Err(StudyError::Tuning { source, .. }) if !source.is_invalid_argument() => {
                tuned.push(Err(source.to_string()))
            }
            Err(e) => return Err(e),
        }
    }
    let prep = Arc::new(
        Prepared::new(Arc::clone(&driver))
            .map_err(|e| StudyError::Numerical(format!("preparing the driver: {e}")))?,
    );
    let mut sess = Session::open(prep, SolverKind::UnconstrainedLs, &[], &[])
        .map_err(|e| StudyError::Numerical(format!("opening the driving session: {e}")))?;
    let mut sim = Simulator::new(&params.truth, ts)?;
    // The driving loop (as `run_loop`, keeping the noisy measurements the observers are fed).
    let horizon = driver.spec.horizon;
    let mut y_meas = Vec::with_capacity(steps);
    let mut y_clean = Vec::with_capacity(steps);
    let mut u_app = Vec::with_capacity(steps);
    let mut sat = 0usize;
    let mut r = Vec::new();
    let every = (steps / 50).clamp(1, PROGRESS_EVERY_MAX);
    for k in 0..steps {
        if k % every == 0 {
            report(
                progress,
                0.1 + 0.4 * k as f64 / steps as f64,
                "prediction: driving loop",
            )?;
        }
        let y = sim.measure();
        y_clean.push(sim.measured_clean());
        reference.preview_into(k, horizon, &mut r);
        let out = sess
            .step(k as u64 + 1, &y, &r, None)
            .map_err(|source| StudyError::Session {
                solver: solver_name(SolverKind::UnconstrainedLs).into(),
                step: k,
                source,
            })?;
        let ua = sim.advance(&out.u)?;
        if ua != out.u {
            sat += 1;
        }
        y_meas.push(y);
        u_app.push(ua);
    }
    // The known inputs as the observers' model sees them.
    let gains = &plant.input_gain;
    let u_model: Vec<Vec<f64>> = u_app
        .iter()
        .map(|u| {
            u.iter()
                .enumerate()
                .map(|(i, &v)| {
                    if params.schedule_input_gain {
                        gains.get(i).map_or(1.0, |t| t.relative(v)) * v
                    } else {
                        v
                    }
                })
                .collect()
        })
        .collect();
    // Position outputs.
    let mut position_outputs: Vec<usize> = (0..plant.noutputs())
        .filter(|&i| {
            (0..plant.ncontrolled()).any(|j| {
                (0..plant.nstates())
                    .all(|c| (plant.c_meas[(i, c)] - plant.c_control[(j, c)]).abs() <= 1e-12)
            })
        })
        .collect();
    if position_outputs.is_empty() {
        position_outputs = (0..plant.noutputs()).collect();
    }
    let scored: Vec<usize> = (warm..steps - h_max).collect();
    let trace_at: Vec<usize> = if params.traces == 0 {
        Vec::new()
    } else {
        (0..params.traces.min(scored.len()))
            .map(|t| scored[(t * scored.len()) / params.traces.min(scored.len())])
            .collect()
    };
    let mut designs = Vec::with_capacity(tuned.len());
    let nd = tuned.len() as f64;
    for (di, (design, t)) in params.designs.iter().zip(tuned).enumerate() {
        report(
            progress,
            0.5 + 0.5 * di as f64 / nd,
            &format!("prediction: {}", design.name()),
        )?;
        let ctrl = match t {
            Ok(c) => c,
            Err(reason) => {
                designs.push(DesignPrediction {
                    design: design.name().into(),
                    skipped: Some(reason),
                    disturbance_states: 0,
                    position_rmse: Vec::new(),
                    output_rmse: Vec::new(),
                    traces: Vec::new(),
                });
                continue;
            }
        };
        let obs = &ctrl.observer;
        let (a, b, c, l, mg) = (
            obs.a_aug(),
            obs.b_aug(),
            obs.c_aug(),
            obs.l_aug(),
            obs.filter_gain.clone(),
        );
        let nx = a.nrows();
        let ny = c.nrows();
        // Filtered estimates x̂(k|k).
        let mut xi = vec![0.0; nx];
        let mut xf = Vec::with_capacity(steps);
        for k in 0..steps {
            let cy = matvec(&c, &xi);
            let e: Vec<f64> = y_meas[k].iter().zip(&cy).map(|(y, p)| y - p).collect();
            let mut f = xi.clone();
            add_into(&mut f, &matvec(&mg, &e));
            xf.push(f);
            let mut next = matvec(&a, &xi);
            add_into(&mut next, &matvec(&b, &u_model[k]));
            add_into(&mut next, &matvec(&l, &e));
            xi = next;
        }
        if xi.iter().any(|v| !v.is_finite()) {
            return Err(StudyError::Numerical(format!(
                "the {} observer diverged on the study data",
                design.name()
            )));
        }
        let mut se = vec![vec![0.0; ny]; horizon_steps.len()];
        let mut traces = Vec::new();
        for &k in &scored {
            let mut x = xf[k].clone();
            let want_trace = trace_at.contains(&k);
            let mut pred = vec![Vec::with_capacity(h_max); ny];
            let mut act = vec![Vec::with_capacity(h_max); ny];
            for h in 1..=h_max {
                let mut nx_ = matvec(&a, &x);
                add_into(&mut nx_, &matvec(&b, &u_model[k + h - 1]));
                x = nx_;
                let yh = matvec(&c, &x);
                for (hi, &hs) in horizon_steps.iter().enumerate() {
                    if hs == h {
                        for i in 0..ny {
                            let e = yh[i] - y_clean[k + h][i];
                            se[hi][i] += e * e;
                        }
                    }
                }
                if want_trace {
                    for i in 0..ny {
                        pred[i].push(yh[i]);
                        act[i].push(y_clean[k + h][i]);
                    }
                }
            }
            if want_trace {
                traces.push(PredictionTrace {
                    start_time: k as f64 * ts,
                    time: (1..=h_max).map(|h| (k + h) as f64 * ts).collect(),
                    predicted: pred,
                    actual: act,
                });
            }
        }
        let count = scored.len() as f64;
        let output_rmse: Vec<Vec<f64>> = se
            .iter()
            .map(|row| row.iter().map(|s| (s / count).sqrt()).collect())
            .collect();
        let position_rmse = se
            .iter()
            .map(|row| {
                (position_outputs.iter().map(|&i| row[i]).sum::<f64>()
                    / (count * position_outputs.len() as f64))
                    .sqrt()
            })
            .collect();
        designs.push(DesignPrediction {
            design: design.name().into(),
            skipped: None,
            disturbance_states: obs.a_dk.nrows(),
            position_rmse,
            output_rmse,
            traces,
        });
    }
    report(progress, 1.0, "prediction: done")?;
    Ok(PredictionReport {
        horizons: params.horizons.clone(),
        horizon_steps,
        position_outputs,
        instants: scored.len(),
        driver: params.driver.name().into(),
        schedule_input_gain: params.schedule_input_gain,
        designs,
        driver_saturated_fraction: sat as f64 / steps as f64,
        measured: per_channel(&y_clean),
        time: (0..steps).map(|k| k as f64 * ts).collect(),
    })
}

// ---------------------------------------------------------------------------------------------
// LTR study
// ---------------------------------------------------------------------------------------------

/// Parameters of the `ltr` study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LtrParams {
    /// The input weights ρ (≥ 0).
    pub rhos: Vec<f64>,
    /// The MPC form (`None` = the spec's).
    pub formulation: Option<Formulation>,
}

/// One ρ of the `ltr` study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LtrPoint {
    /// ρ.
    pub rho: f64,
    /// `e_LTR = max_ω σ̄(T_AFL − T_DFL)`.
    pub ltr_error: f64,
    /// `max_ω σ̄(L_AFL − L_DFL)/σ̄(L_DFL)`.
    pub loop_error: f64,
    /// `ltr_error` with the other estimate (filtered ↔ predicted), when computable.
    pub ltr_error_other_estimate: Option<f64>,
    /// The sweep: ω and the singular values of L_DFL, L_AFL, T_DFL, T_AFL, S_AFL.
    pub sweep: LoopSweep,
    /// Tuning warnings.
    pub warnings: Vec<String>,
}

/// The `ltr` report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LtrReport {
    /// The MPC form used.
    pub formulation: Formulation,
    /// Per ρ, in request order.
    pub points: Vec<LtrPoint>,
}

/// The `ltr` study: for each ρ, tune and collect the loop singular values of the desired and actual
/// loops (`diagnostics.sweep`) and the recovery error.
pub fn ltr(
    plant: &Plant,
    spec: &TuningSpec,
    params: &LtrParams,
    progress: Progress<'_>,
) -> Result<LtrReport, StudyError> {
    if params.rhos.is_empty() {
        return Err(invalid("rhos", "name at least one ρ"));
    }
    for (i, &r) in params.rhos.iter().enumerate() {
        if !(r.is_finite() && r >= 0.0) {
            return Err(invalid(
                format!("rhos[{i}]"),
                format!("ρ must be finite and >= 0, got {r}"),
            ));
        }
    }
    let formulation = params.formulation.unwrap_or(spec.formulation);
    let mut points = Vec::with_capacity(params.rhos.len());
    for (i, &rho) in params.rhos.iter().enumerate() {
        report(
            progress,
            i as f64 / params.rhos.len() as f64,
            &format!("ltr: ρ = {rho:e}"),
        )?;
        let mut s = spec.clone();
        s.rho = rho;
        s.formulation = formulation;
        let ctrl = tuning::tune(plant, &s).map_err(|source| StudyError::Tuning {
            design: format!("ρ = {rho:e}"),
            source,
        })?;
        let sweep = ctrl
            .diagnostics
            .sweep
            .clone()
            .ok_or_else(|| StudyError::Numerical("the tuning returned no loop sweep".into()))?;
        points.push(LtrPoint {
            rho,
            ltr_error: sweep.ltr_error,
            loop_error: sweep.loop_error,
            ltr_error_other_estimate: ctrl.diagnostics.ltr_error_other_estimate,
            sweep,
            warnings: ctrl.diagnostics.warnings.clone(),
        });
    }
    report(progress, 1.0, "ltr: done")?;
    Ok(LtrReport {
        formulation,
        points,
    })
}
