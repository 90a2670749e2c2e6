//! A control session: the estimator state of one running loop and the per-step law (docs/method.md §4–§5).
//! No gRPC here; `service` maps requests onto [`Session::step`].
//!
//! Per step, with `ξ = x̂(k|k−1)`: `e = y − C ξ`; the MPC sees `x̂ = ξ + M e` (filtered) or `ξ`
//! (predicted); the law (unconstrained first-move gains, plain or clipped to the limits, or the
//! Clarabel/OSQP QP with the limits) gives `u(k)`; then `ξ ← A ξ + B(u(k−1)) u(k) + L e` (eq. 8, with the scheduled input
//! gain of Sec. 4.2 when the plant has one). The QP data are prepared once per controller; a
//! solver is set up the first time a session uses it and kept.

use std::sync::Arc;
use std::time::Instant;

use crate::error::FieldError;
use crate::estimator::Estimator;
use crate::mpc::StepStatus;
use crate::mpc::{
    ClarabelLaw, ClarabelSettings, Condensed, ConstrainedQp, Law, LawError, LimitsOverride, QpForm,
    UnconstrainedLaw,
};
use crate::tuning::TunedController;

/// Which per-step law computes u.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    /// The unconstrained least-squares law (precomputed first-move gains), unclipped: the naive
    /// baseline whose observer and `u(k−1)` see the commanded input (windup).
    UnconstrainedLs,
    /// The least-squares law clipped to the input bounds and the rate limits of `Δu(k)`: the
    /// observer and `u(k−1)` see the clipped input (the fair baseline).
    UnconstrainedClipped,
    /// The constrained QP by Clarabel.
    ClarabelQp,
    /// The constrained QP by OSQP (feature `osqp`).
    OsqpQp,
    /// The constrained QP by DAQP (dual active set, hot-started from the shifted working set).
    DaqpQp,
}

/// Errors of a step or of opening a session.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    /// Malformed per-step input (field and reason).
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// The sequence number is not the next one; nothing changed.
    #[error("sequence {got} is not the next step of this session (expected {expected}); nothing changed")]
    Sequence {
        /// Expected sequence.
        expected: u64,
        /// Received.
        got: u64,
    },
    /// The requested solver is not available in this build or version.
    #[error("{0}")]
    Unavailable(String),
    /// Numerical trouble.
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// The optional parts of a step request.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepOptions<'a> {
    /// Overrides the session's solver for this step.
    pub solver: Option<SolverKind>,
    /// The input actually applied at the previous sample (m values, after any actuator
    /// saturation): the observer's last prediction and `u(k−1)` use it instead of the last answer.
    pub applied_input: Option<&'a [f64]>,
    /// Limits for this step only (parts replacing the tuned ones).
    pub limits: Option<&'a LimitsOverride>,
}

/// What a step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// The sequence number answered.
    pub sequence: u64,
    /// The input u(k).
    pub u: Vec<f64>,
    /// Solve status.
    pub status: StepStatus,
    /// Solver iterations (0 for the unconstrained law).
    pub iterations: u32,
    /// Wall time of the solve, µs.
    pub solve_time_us: f64,
    /// The unconstrained optimum lay inside the bounds.
    pub unconstrained_feasible: bool,
    /// Number of input bounds active in u(k).
    pub active_bounds: u32,
    /// The largest softened output violation (slack) of the answer.
    pub slack_max: f64,
    /// Number of inputs whose `Δu(k)` is at a rate limit.
    pub active_rate_bounds: u32,
    /// Number of output rows of the prediction window at or beyond a limit.
    pub active_output_bounds: u32,
    /// `x̂(k+1|k)` after this step.
    pub state_estimate: Vec<f64>,
}

/// A session's state at a step boundary ([`Session::snapshot`], [`Session::resume`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionState {
    /// The session's default solver.
    pub solver: SolverKind,
    /// The next expected sequence number.
    pub next_sequence: u64,
    /// The estimator.
    pub estimator: crate::estimator::EstimatorState,
}

/// Matrices a step needs, prepared once per controller.
#[derive(Debug)]
pub struct Prepared {
    /// The controller.
    pub controller: Arc<TunedController>,
    /// The observer at x̂ = 0, u(k−1) = 0 (with the gain schedule of the QP data, if any).
    estimator: Estimator,
    nx: usize,
    ny: usize,
    nu: usize,
    np: usize,
    horizon: usize,
    qp: ConstrainedQp,
}

/// The constrained QP data of a tuned controller (with its gain schedule, if any).
fn constrained_qp(ctrl: &TunedController) -> Result<ConstrainedQp, LawError> {
    let model = ctrl.prediction_model()?;
    let form = match &ctrl.law {
        Condensed::Regulator(q) => QpForm::Regulator(q.weights().clone()),
        Condensed::Tracking(q) => QpForm::Tracking(q.weights().clone()),
    };
    let bounds = ctrl.spec.bounds.clone();
    // The controller's law is the nominal condensed problem of this model and form.
    let qp =
        ConstrainedQp::from_condensed(model, form, ctrl.spec.horizon, bounds, ctrl.law.clone())?
            .with_limits(
                ctrl.spec.rate_bounds.clone(),
                ctrl.spec.output_bounds.clone(),
            )?;
    match ctrl.gain_schedule()? {
        None => Ok(qp),
        Some(schedule) => qp.with_schedule(schedule),
    }
}

impl Prepared {
    /// Estimated heap bytes of this prepared controller: the controller's condensed law, the QP
    /// data's two copies of it (current and nominal), plus a fixed allowance for the observer,
    /// the diagnostics and the small matrices (a memory-bounded cache charges this).
    pub fn estimated_bytes(&self) -> usize {
        const SMALL: usize = 256 << 10;
        self.controller.law.heap_bytes() + self.qp.heap_bytes() + SMALL
    }

    /// Prepare the per-step matrices and the QP data of a tuned controller.
    pub fn new(controller: Arc<TunedController>) -> Result<Self, SessionError> {
        let qp = constrained_qp(&controller).map_err(|e| SessionError::Numerical(e.to_string()))?;
        let estimator = Estimator::new(&controller.observer, controller.spec.estimate)
            .with_schedule(qp.schedule().cloned());
        let (nx, ny, nu) = (
            estimator.nstates(),
            estimator.noutputs(),
            estimator.ninputs(),
        );
        let np = controller.plant.c_control.nrows();
        let horizon = controller.spec.horizon;
        Ok(Self {
            controller,
            estimator,
            nx,
            ny,
            nu,
            np,
            horizon,
            qp,
        })
    }

    /// Augmented state dimension n + d.
    pub fn nstates(&self) -> usize {
        self.nx
    }
    /// Measured outputs l.
    pub fn noutputs(&self) -> usize {
        self.ny
    }
    /// Inputs m.
    pub fn ninputs(&self) -> usize {
        self.nu
    }
    /// The constrained QP data the session laws are built from (nominal `B_nk`, with the gain
    /// schedule if the plant has one).
    pub fn qp(&self) -> &ConstrainedQp {
        &self.qp
    }
    fn is_tracking(&self) -> bool {
        matches!(self.controller.law, Condensed::Tracking(_))
    }
}

/// One running control loop.
pub struct Session {
    prep: Arc<Prepared>,
    solver: SolverKind,
    /// `x̂(k|k−1)`, `u(k−1)` and the observer's work buffers.
    estimator: Estimator,
    next_sequence: u64,
    last_used: Instant,
    /// Laws by solver, set up on first use: unconstrained, Clarabel, OSQP, clipped, DAQP.
    laws: [Option<Box<dyn Law + Send>>; 5],
    /// The last answered input, kept while a step replaces it by the applied one (to restore it
    /// if that step fails).
    answered: Vec<f64>,
    /// The limits override of the step being taken.
    pending_limits: Option<LimitsOverride>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("solver", &self.solver)
            .field("next_sequence", &self.next_sequence)
            .finish_non_exhaustive()
    }
}

fn law_index(kind: SolverKind) -> usize {
    match kind {
        SolverKind::UnconstrainedLs => 0,
        SolverKind::ClarabelQp => 1,
        SolverKind::OsqpQp => 2,
        SolverKind::UnconstrainedClipped => 3,
        SolverKind::DaqpQp => 4,
    }
}

fn make_law(kind: SolverKind, qp: &ConstrainedQp) -> Result<Box<dyn Law + Send>, SessionError> {
    let qp = qp.clone();
    match kind {
        SolverKind::UnconstrainedLs => Ok(Box::new(UnconstrainedLaw::new(qp, false))),
        SolverKind::UnconstrainedClipped => Ok(Box::new(UnconstrainedLaw::new(qp, true))),
        SolverKind::ClarabelQp => ClarabelLaw::new(qp, ClarabelSettings::default())
            .map(|l| Box::new(l) as Box<dyn Law + Send>)
            .map_err(|e| SessionError::Numerical(e.to_string())),
        SolverKind::DaqpQp => crate::mpc::DaqpLaw::new(qp, crate::mpc::DaqpSettings::default())
            .map(|l| Box::new(l) as Box<dyn Law + Send>)
            .map_err(|e| SessionError::Numerical(e.to_string())),
        #[cfg(feature = "osqp")]
        SolverKind::OsqpQp => crate::mpc::OsqpLaw::new(qp, crate::mpc::OsqpSettings::default())
            .map(|l| Box::new(l) as Box<dyn Law + Send>)
            .map_err(|e| SessionError::Numerical(e.to_string())),
        #[cfg(not(feature = "osqp"))]
        SolverKind::OsqpQp => Err(osqp_unavailable()),
    }
}

/// The refusal of OSQP by a server built without the `osqp` feature.
#[cfg(not(feature = "osqp"))]
fn osqp_unavailable() -> SessionError {
    SessionError::Unavailable(
        "this server was built without the osqp feature; use SOLVER_CLARABEL_QP".into(),
    )
}

fn check_values(field: &'static str, v: &[f64], len: usize) -> Result<(), SessionError> {
    if v.len() != len {
        return Err(SessionError::Invalid(FieldError::new(
            field,
            format!("expected {len} values, got {}", v.len()),
        )));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(SessionError::Invalid(FieldError::new(
            field,
            format!("value {i} is {}", v[i]),
        )));
    }
    Ok(())
}

impl Session {
    /// Open a session; `initial_state` (a previous `state_estimate`) and `previous_input` resume one
    /// (empty = zeros).
    pub fn open(
        prep: Arc<Prepared>,
        solver: SolverKind,
        initial_state: &[f64],
        previous_input: &[f64],
    ) -> Result<Self, SessionError> {
        let (nx, nu) = (prep.nx, prep.nu);
        let xi = if initial_state.is_empty() {
            vec![0.0; nx]
        } else {
            check_values("initial_state", initial_state, nx)?;
            initial_state.to_vec()
        };
        let u_prev = if previous_input.is_empty() {
            vec![0.0; nu]
        } else {
            check_values("previous_input", previous_input, nu)?;
            previous_input.to_vec()
        };
        check_solver(solver)?;
        let mut estimator = prep.estimator.clone();
        estimator
            .set_state(&xi, &u_prev)
            .map_err(|e| SessionError::Numerical(e.to_string()))?;
        Ok(Self {
            prep,
            solver,
            estimator,
            next_sequence: 1,
            last_used: Instant::now(),
            laws: [None, None, None, None, None],
            answered: vec![0.0; nu],
            pending_limits: None,
        })
    }

    /// What a resumed session needs to continue this one bit-for-bit (see [`Session::resume`]);
    /// the solver's warm start is not kept (a QP law restarts cold).
    pub fn snapshot(&self) -> SessionState {
        SessionState {
            solver: self.solver,
            next_sequence: self.next_sequence,
            estimator: self.estimator.snapshot(),
        }
    }

    /// A session continuing a [`Session::snapshot`] of a session of the same controller: the next
    /// sequence and the estimator as they were. With an unconstrained law the answers are
    /// bit-for-bit those the snapshotted session would have given.
    pub fn resume(prep: Arc<Prepared>, state: &SessionState) -> Result<Self, SessionError> {
        let mut s = Self::open(prep, state.solver, &[], &[])?;
        s.restore(state)?;
        Ok(s)
    }

    /// Go back to a [`Session::snapshot`] of this session (its next sequence and estimator; the
    /// default solver and the laws stay). On an error nothing changes.
    pub fn restore(&mut self, state: &SessionState) -> Result<(), SessionError> {
        self.estimator
            .restore(&state.estimator)
            .map_err(|e| SessionError::Invalid(FieldError::new("resume_from", e.to_string())))?;
        self.next_sequence = state.next_sequence.max(1);
        Ok(())
    }

    /// The session's default solver.
    pub fn solver(&self) -> SolverKind {
        self.solver
    }

    /// When the session was last used.
    pub fn last_used(&self) -> Instant {
        self.last_used
    }

    /// The next expected sequence number.
    pub fn next_sequence(&self) -> u64 {
        self.next_sequence
    }

    /// The controller this session runs.
    pub fn controller(&self) -> &Arc<TunedController> {
        &self.prep.controller
    }

    /// Set up the Clarabel law with `settings` instead of the defaults (replacing any kept one);
    /// for recordings and measurements of Clarabel itself.
    pub fn use_clarabel_settings(
        &mut self,
        settings: ClarabelSettings,
    ) -> Result<(), SessionError> {
        let law = ClarabelLaw::new(self.prep.qp.clone(), settings).map_err(|e| match e {
            LawError::Settings(reason) => {
                SessionError::Invalid(FieldError::new("clarabel_settings", reason))
            }
            other => SessionError::Numerical(other.to_string()),
        })?;
        self.laws[law_index(SolverKind::ClarabelQp)] = Some(Box::new(law));
        Ok(())
    }

    /// The law of `kind` if this session has used it (set up on first use).
    pub fn law(&self, kind: SolverKind) -> Option<&(dyn Law + Send)> {
        self.laws[law_index(kind)].as_deref()
    }

    /// The estimate `x̂` the MPC used in the last step (`x̂(k|k)` filtered or `x̂(k|k−1)`
    /// predicted; zeros before the first step).
    pub fn mpc_state(&self) -> &[f64] {
        self.estimator.estimate()
    }

    /// One control step: measurement `y` (l values) and `reference` (p values held, or N·p preview;
    /// tracking form only), with `solver` overriding the session's. Errors change nothing.
    pub fn step(
        &mut self,
        sequence: u64,
        y: &[f64],
        reference: &[f64],
        solver: Option<SolverKind>,
    ) -> Result<StepOutput, SessionError> {
        self.step_applied(sequence, y, reference, solver, None)
    }

    /// [`Session::step`] told the input actually applied at the previous sample
    /// (`applied_input`, m values, after any actuator saturation): the observer's last prediction
    /// and `u(k−1)` use it instead of the last answer (docs/method.md §5). Errors change nothing.
    pub fn step_applied(
        &mut self,
        sequence: u64,
        y: &[f64],
        reference: &[f64],
        solver: Option<SolverKind>,
        applied_input: Option<&[f64]>,
    ) -> Result<StepOutput, SessionError> {
        self.step_with(
            sequence,
            y,
            reference,
            StepOptions {
                solver,
                applied_input,
                limits: None,
            },
        )
    }

    /// One control step with the optional parts of a request ([`StepOptions`]): the solver, the
    /// applied input, and limits for this step only (checked against the controller's tuned
    /// limits: a misfit is refused by field, `bounds.input`/`bounds.rate`/`bounds.output`).
    /// Errors change nothing.
    pub fn step_with(
        &mut self,
        sequence: u64,
        y: &[f64],
        reference: &[f64],
        options: StepOptions<'_>,
    ) -> Result<StepOutput, SessionError> {
        let StepOptions {
            solver,
            applied_input,
            limits,
        } = options;
        if let Some(l) = limits {
            // checked up front, so a misfit changes nothing
            self.prep.qp.resolve_limits(Some(l)).map_err(limits_error)?;
        }
        self.pending_limits = limits.cloned();
        if sequence != self.next_sequence {
            return Err(SessionError::Sequence {
                expected: self.next_sequence,
                got: sequence,
            });
        }
        let Some(applied) = applied_input else {
            return self.step_inner(sequence, y, reference, solver);
        };
        check_values("applied_input", applied, self.prep.nu)?;
        self.answered
            .copy_from_slice(self.estimator.previous_input());
        self.estimator
            .replace_last_input(applied)
            .map_err(|e| SessionError::Numerical(format!("applied_input: {e}")))?;
        let r = self.step_inner(sequence, y, reference, solver);
        if r.is_err() {
            // back to the answered input: the same arithmetic as before, so the same state
            self.estimator
                .replace_last_input(&self.answered)
                .map_err(|e| SessionError::Numerical(e.to_string()))?;
        }
        r
    }

    /// The step after the sequence check (and the applied input).
    fn step_inner(
        &mut self,
        sequence: u64,
        y: &[f64],
        reference: &[f64],
        solver: Option<SolverKind>,
    ) -> Result<StepOutput, SessionError> {
        let solver = solver.unwrap_or(self.solver);
        check_solver(solver)?;
        let prep = Arc::clone(&self.prep);
        let p = &*prep;
        check_values("y_measured", y, p.ny)?;
        if p.is_tracking() {
            if reference.len() != p.np && reference.len() != p.np * p.horizon {
                return Err(SessionError::Invalid(FieldError::new(
                    "reference",
                    format!(
                        "expected {} values (held) or {} (N·p preview, row i = r(k+i)), got {}",
                        p.np,
                        p.np * p.horizon,
                        reference.len()
                    ),
                )));
            }
            check_values("reference", reference, reference.len())?;
        } else if !reference.is_empty() {
            return Err(SessionError::Invalid(FieldError::new(
                "reference",
                "the regulator form takes no reference",
            )));
        }
        let idx = law_index(solver);
        if self.laws[idx].is_none() {
            self.laws[idx] = Some(make_law(solver, &p.qp)?);
        }
        // e = y − C ξ; x̂ used by the MPC (docs/method.md §5)
        self.estimator
            .correct(y)
            .map_err(|e| SessionError::Numerical(e.to_string()))?;
        let mut u = vec![0.0; p.nu];
        let law = self.laws[idx]
            .as_mut()
            .ok_or_else(|| SessionError::Numerical("solver not set up".into()))?;
        law.set_step_limits(self.pending_limits.as_ref())
            .map_err(limits_error)?;
        let info = law
            .step(
                self.estimator.estimate(),
                self.estimator.previous_input(),
                reference,
                &mut u,
            )
            .map_err(|e| match e {
                LawError::NonFiniteInput { .. } | LawError::Length { .. } => {
                    SessionError::Numerical(format!(
                        "the state estimate is not usable ({e}); reopen the session"
                    ))
                }
                other => SessionError::Numerical(other.to_string()),
            })?;
        if u.iter().any(|v| !v.is_finite()) {
            return Err(SessionError::Numerical(
                "the computed input is not finite (the estimate diverged)".into(),
            ));
        }
        // ξ ← A ξ + B(u(k−1)) u + L e, with the scheduled input gain (docs/method.md §4)
        self.estimator
            .predict(&u)
            .map_err(|e| SessionError::Numerical(e.to_string()))?;
        self.next_sequence += 1;
        self.last_used = Instant::now();
        Ok(StepOutput {
            sequence,
            u,
            status: info.status,
            iterations: info.iterations,
            solve_time_us: info.solve_time_us,
            unconstrained_feasible: info.unconstrained_feasible,
            active_bounds: info.active_bounds,
            slack_max: info.slack_max,
            active_rate_bounds: info.active_rate_bounds,
            active_output_bounds: info.active_output_bounds,
            state_estimate: self.estimator.predicted().to_vec(),
        })
    }
}

/// A refused limits override as the field error it is.
fn limits_error(e: LawError) -> SessionError {
    match e {
        LawError::Override { field, reason } => {
            SessionError::Invalid(FieldError::new(field, reason))
        }
        other => SessionError::Invalid(FieldError::new("bounds", other.to_string())),
    }
}

fn check_solver(solver: SolverKind) -> Result<(), SessionError> {
    #[cfg(not(feature = "osqp"))]
    if solver == SolverKind::OsqpQp {
        return Err(osqp_unavailable());
    }
    let _ = solver;
    Ok(())
}
