//! Per-step control laws: the common output types, the [`Law`] trait and the fallback helpers
//! of the QP backends.
//!
//! A law turns `(x, u(k−1), reference)` into `u(k)`, writing it into a caller-supplied buffer and
//! returning a [`StepInfo`]. Four backends: [`UnconstrainedLaw`] (`unconstrained.rs`,
//! precomputed first-move gains of eq. 6 / eq. 16), [`ClarabelLaw`] (`clarabel.rs`, the
//! constrained QP by an interior-point solver kept between steps), [`DaqpLaw`] (`daqp/`, the
//! dual active-set solver DAQP, hot-started from the shifted working set) and, with the cargo feature
//! `osqp`, `OsqpLaw` (`osqp.rs`, ADMM, warm-started); the QP laws share the step skeleton of
//! `driver.rs`.

mod clarabel;
mod daqp;
mod driver;
#[cfg(feature = "osqp")]
mod osqp;
mod unconstrained;

pub use clarabel::{ClarabelLaw, ClarabelSettings};
pub use daqp::{DaqpLaw, DaqpSettings};
#[cfg(feature = "osqp")]
pub use osqp::{OsqpLaw, OsqpSettings};
pub use unconstrained::UnconstrainedLaw;

use super::{ConstrainedQp, LawError, LimitsOverride};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How the input of a step was obtained (the service's `SolveStatus`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepStatus {
    /// `u(k)` is the first move of the optimum: the unconstrained law's, the unconstrained optimum
    /// when it satisfies the bounds (the shortcut), or the QP solver's converged answer.
    Optimal,
    /// The QP solver stopped before full accuracy (iteration or time limit, or lack of progress)
    /// at a point that meets its reduced-accuracy tolerances (Clarabel `AlmostSolved`, OSQP
    /// `SolvedInaccurate`); `u(k)` is that point's first move, clipped to the bounds.
    MaxIterations,
    /// The solver gave no usable answer (iteration limit far from optimal, numerical trouble,
    /// infeasibility): `u(k)` is the least-squares (unconstrained) first move clipped to the bounds.
    Fallback,
}

/// What a step reports besides `u(k)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// How `u(k)` was obtained.
    pub status: StepStatus,
    /// Solver iterations (0 for the unconstrained law and the shortcut).
    pub iterations: u32,
    /// Wall-clock time of the whole step in µs (schedule update, linear term, solve, mapping).
    pub solve_time_us: f64,
    /// The unconstrained optimum satisfied the bounds over the whole horizon, so it was returned
    /// as the constrained optimum without calling the solver. Always false for the unconstrained
    /// law, which does not look at the horizon.
    pub unconstrained_feasible: bool,
    /// Number of inputs of `u(k)` at a bound (within 1e-6 of the bound range); for the
    /// unconstrained law, the inputs at or beyond a bound.
    pub active_bounds: u32,
    /// The scheduled input gain changed, so the prediction data were rebuilt for `B(u(k−1))`.
    pub rebuilt: bool,
    /// The largest softened output violation of the answer (the largest slack; 0 without soft
    /// output limits or when none is violated).
    #[serde(default)]
    pub slack_max: f64,
    /// Number of inputs whose first move `Δu(k)` is at (within [`ACTIVE_TOL`](crate::mpc::ACTIVE_TOL)
    /// of its range, or 1e-6 for a one-sided limit) or beyond a rate limit.
    #[serde(default)]
    pub active_rate_bounds: u32,
    /// Number of output rows `(j, i)` of the prediction window at or beyond a limit (hard or soft).
    #[serde(default)]
    pub active_output_bounds: u32,
}

impl Default for StepInfo {
    /// An optimal step with nothing active and no time.
    fn default() -> Self {
        Self {
            status: StepStatus::Optimal,
            iterations: 0,
            solve_time_us: 0.0,
            unconstrained_feasible: false,
            active_bounds: 0,
            rebuilt: false,
            slack_max: 0.0,
            active_rate_bounds: 0,
            active_output_bounds: 0,
        }
    }
}

/// `u(k)` with its [`StepInfo`] (the allocating convenience form of [`Law::step`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LawOutput {
    /// The input to apply, `m` values.
    pub u: Vec<f64>,
    /// How it was obtained.
    pub info: StepInfo,
}

/// What a QP backend solved in its last step, in the condensed decision (`U` or `ΔU`): for
/// diagnostics and for exporting the QP sequence (see `crate::qp_sequence`). Borrowed from the law;
/// valid until its next step.
#[derive(Clone, Debug, PartialEq)]
pub struct LastSolve<'a> {
    /// The condensed linear term `q` of the step.
    pub linear_term: &'a [f64],
    /// The condensed decision the law answered with (the solver's answer, its polish, or the
    /// unconstrained optimum after the shortcut or a fallback).
    pub decision: &'a [f64],
    /// Signed multipliers of the input rows (`> 0` upper bound, `< 0` lower; zero after the
    /// shortcut or a fallback).
    pub multipliers: &'a [f64],
    /// Whether the QP solver was called (false: the shortcut, or a fallback before any solve).
    pub solver_called: bool,
    /// The solver's own reported time of that call, µs (Clarabel `info.solve_time` less its
    /// one-time setup, which Clarabel includes in every call; OSQP `solve_time + polish_time`);
    /// `None` when the solver was not called.
    pub solver_time_us: Option<f64>,
    /// The solver's status name (e.g. Clarabel `Solved`, OSQP `Solved`).
    pub solver_status: Option<String>,
    /// The answer is the law's exact active-set polish of the solver's answer.
    pub polished: bool,
    /// The answer came from the previous step's active set (an exact KKT point found before the
    /// solver was called; `solver_called` is then false).
    pub active_set_warm: bool,
    /// The answer came from the per-input split of a scheduled step (docs/method.md §9.2: a
    /// certified optimum of the step's QP without a rebuild; `solver_called` is then false).
    pub split: bool,
    /// With rate or output limits: the general form's answer `[w; ε]` (input sequence, then the
    /// slacks), whose multipliers `multipliers` are over `[box; general]` rows
    /// ([`GeneralForm`](crate::mpc::GeneralForm)); `None` for the input box alone.
    pub general_solution: Option<&'a [f64]>,
}

/// A per-step MPC law.
pub trait Law {
    /// Short name of the backend (e.g. "clarabel").
    fn name(&self) -> &'static str;

    /// The problem data the law solves (horizon, bounds, schedule, current condensed QP).
    fn qp(&self) -> &ConstrainedQp;

    /// Use `limits` (replacing parts of the tuned limits) from the next step on, or the tuned
    /// limits again with `None` (see [`ConstrainedQp::set_step_limits`]).
    fn set_step_limits(&mut self, limits: Option<&LimitsOverride>) -> Result<(), LawError>;

    /// One step: from the state estimate `x` (n_n + n_d), the previous input `u_prev` (m; for
    /// the regulator only used by the gain schedule) and the reference (tracking: `N·p` preview
    /// or `p` held values; regulator: empty), write `u(k)` into `u_out` (m) and report how.
    /// NaN/Inf or wrong lengths give an error; a solver failure never does (see
    /// [`StepStatus::Fallback`]).
    fn step(
        &mut self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        u_out: &mut [f64],
    ) -> Result<StepInfo, LawError>;

    /// [`step`](Law::step) returning an owned `u(k)` (allocates).
    fn step_owned(
        &mut self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
    ) -> Result<LawOutput, LawError> {
        let mut u = vec![0.0; self.qp().ninputs()];
        let info = self.step(x, u_prev, reference, &mut u)?;
        Ok(LawOutput { u, info })
    }

    /// The QP of the last step and its answer (QP backends; `None` for the unconstrained law or
    /// before the first step).
    fn last_solve(&self) -> Option<LastSolve<'_>> {
        None
    }
}

/// The least-squares (unconstrained) first move clipped to the bounds, flagged
/// [`StepStatus::Fallback`]: the safe input of a QP backend that has no usable answer.
pub(crate) fn clipped_fallback(
    qp: &ConstrainedQp,
    start: Instant,
    x: &[f64],
    u_prev: &[f64],
    reference: &[f64],
    u_out: &mut [f64],
    rebuilt: bool,
) -> Result<StepInfo, LawError> {
    qp.first_move_input_into(x, u_prev, reference, u_out)?;
    let bounds = qp.bounds();
    bounds.clip(u_out);
    Ok(StepInfo {
        status: StepStatus::Fallback,
        iterations: 0,
        solve_time_us: elapsed_us(start),
        unconstrained_feasible: false,
        active_bounds: bounds.count_active(u_out),
        rebuilt,
        slack_max: 0.0,
        active_rate_bounds: 0,
        active_output_bounds: 0,
    })
}

/// Microseconds since `start`.
pub(crate) fn elapsed_us(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e6
}

/// `true` (a serde default of the settings' newer switches).
pub(crate) fn default_true() -> bool {
    true
}
