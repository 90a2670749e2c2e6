//! One control step of a session (the `Step` RPC and each message of `Control`), and the checks
//! a session's solver must pass: the QP size limit and the session memory budget.

use std::sync::Arc;

use ltrmpc_proto::v1 as pb;
use tonic::Status;

use super::convert;
use super::limits::{self, Limits};
use super::metrics::MetricsHandle;
use super::persist::{keep_answer, save_failed, Persistence};
use super::sessions::{self, Sessions};
use super::status::{guarded, session_status};
use ltrmpc::mpc::StepStatus;
use ltrmpc::session::{SolverKind, StepOptions, StepOutput};
use ltrmpc::tuning;

pub(super) fn solver_from(v: i32, field: &str) -> Result<Option<SolverKind>, Status> {
    match pb::Solver::try_from(v) {
        Ok(pb::Solver::Unspecified) => Ok(None),
        Ok(pb::Solver::UnconstrainedLs) => Ok(Some(SolverKind::UnconstrainedLs)),
        Ok(pb::Solver::ClarabelQp) => Ok(Some(SolverKind::ClarabelQp)),
        Ok(pb::Solver::OsqpQp) => Ok(Some(SolverKind::OsqpQp)),
        Ok(pb::Solver::UnconstrainedClipped) => Ok(Some(SolverKind::UnconstrainedClipped)),
        Ok(pb::Solver::DaqpQp) => Ok(Some(SolverKind::DaqpQp)),
        Err(_) => Err(convert::invalid(field, format!("unknown solver {v}"))),
    }
}

pub(super) fn step_response(out: StepOutput) -> pb::StepResponse {
    let status = match out.status {
        StepStatus::Optimal => pb::SolveStatus::Optimal,
        StepStatus::MaxIterations => pb::SolveStatus::MaxIterations,
        StepStatus::Fallback => pb::SolveStatus::Fallback,
    };
    pb::StepResponse {
        sequence: out.sequence,
        u: out.u,
        info: Some(pb::SolveInfo {
            status: status as i32,
            iterations: out.iterations,
            solve_time_us: out.solve_time_us,
            unconstrained_feasible: out.unconstrained_feasible,
            active_bounds: out.active_bounds,
            slack_max: out.slack_max,
            active_rate_bounds: out.active_rate_bounds,
            active_output_bounds: out.active_output_bounds,
        }),
        state_estimate: out.state_estimate,
    }
}

/// Whether `solver` solves a QP per step (the two unconstrained laws do not).
pub(super) fn is_qp(solver: SolverKind) -> bool {
    match solver {
        SolverKind::UnconstrainedLs | SolverKind::UnconstrainedClipped => false,
        SolverKind::ClarabelQp | SolverKind::OsqpQp | SolverKind::DaqpQp => true,
    }
}

/// A QP solver on a controller larger than `max_qp_decision_variables` is refused.
pub(super) fn check_qp_size(
    ctrl: &tuning::TunedController,
    solver: SolverKind,
    limits: &Limits,
) -> Result<(), Status> {
    let n = ctrl.spec.horizon.saturating_mul(ctrl.plant.b.ncols());
    if is_qp(solver) && n > limits.max_qp_decision_variables {
        return Err(convert::invalid(
            "solver",
            format!(
                "this controller has N·m = {n} decision variables, over the limit of {} for a QP \
                 solver; use SOLVER_UNCONSTRAINED_LS or SOLVER_UNCONSTRAINED_CLIPPED",
                limits.max_qp_decision_variables
            ),
        ));
    }
    Ok(())
}

/// Estimated memory of `solver` in one session of `ctrl` (see [`limits::session_bytes`]), with
/// the general form of rate and output limits for a QP solver.
pub(super) fn solver_bytes(ctrl: &tuning::TunedController, solver: SolverKind) -> u64 {
    let plant = &ctrl.plant;
    let base = limits::session_bytes(
        ctrl.observer.a_nk.nrows() + ctrl.observer.a_dk.nrows(),
        plant.b.ncols(),
        plant.c_control.nrows().max(plant.c_meas.nrows()),
        ctrl.spec.horizon,
        is_qp(solver),
    );
    if is_qp(solver) {
        base.saturating_add(general_form_bytes(ctrl))
    } else {
        base
    }
}

/// Memory of the general form of a controller with rate or output limits (docs/method.md §16):
/// its dense `P` and `G`, counted four times (the form, the solver's copy, the polisher's and
/// the per-step work); 0 without such limits.
fn general_form_bytes(ctrl: &tuning::TunedController) -> u64 {
    let spec = &ctrl.spec;
    let (n, m) = (spec.horizon as u64, ctrl.plant.b.ncols() as u64);
    let rate_rows = if spec.rate_bounds.is_some() { n * m } else { 0 };
    let (out_rows, slacks) = spec.output_bounds.as_ref().map_or((0, 0), |o| {
        let slacks = o.slacks().len() as u64;
        let hard = (0..o.noutputs())
            .filter(|j| o.soft_weight()[*j] == 0.0)
            .count() as u64;
        (n * (hard + slacks), slacks)
    });
    if rate_rows + out_rows == 0 {
        return 0;
    }
    let nv = n * m + slacks;
    let entries = (rate_rows + out_rows + nv).saturating_mul(nv);
    entries.saturating_mul(8 * 4)
}

pub(super) fn memory_exhausted(bytes: u64, limits: &Limits) -> Status {
    Status::resource_exhausted(format!(
        "open sessions use the session memory budget of {} MiB (this one needs about {:.1} MiB); \
         close one first",
        limits.max_session_bytes >> 20,
        bytes as f64 / (1u64 << 20) as f64
    ))
}

/// What a streaming task needs to run steps.
#[derive(Clone)]
pub(super) struct StepContext {
    pub(super) sessions: Arc<Sessions>,
    pub(super) limits: Limits,
    pub(super) metrics: MetricsHandle,
    /// Session persistence (`--persist-sessions-every`), if on.
    pub(super) persist: Option<Persistence>,
}

/// How one step runs: an unconstrained law in place (microseconds), a QP solver on the blocking
/// pool (tens of milliseconds at the QP size limit: too long for an async worker).
pub(super) enum StepRun {
    /// Answered in place.
    Done(Result<pb::StepResponse, Status>),
    /// Running on the blocking pool.
    Blocking(tokio::task::JoinHandle<Result<pb::StepResponse, Status>>),
}

/// The status of a step whose blocking task failed (it panicked outside the step's own guard, or
/// the runtime is shutting down).
pub(super) fn join_status(e: tokio::task::JoinError) -> Status {
    if e.is_cancelled() {
        Status::unavailable("the server is shutting down")
    } else {
        tracing::error!(error = %e, "step task panicked");
        Status::internal("internal error while handling the step")
    }
}

impl StepContext {
    pub(super) fn lookup(
        &self,
        req: &pb::StepRequest,
        token: Option<&str>,
    ) -> Result<Arc<sessions::Entry>, Status> {
        self.sessions.get(&req.session_id, token).ok_or_else(|| {
            Status::not_found(format!(
                "session_id {}: no such session",
                convert::echo(&req.session_id)
            ))
        })
    }

    /// The unary `Step`: a QP step runs on the blocking pool, the unconstrained law in place.
    pub(super) async fn step(
        &self,
        req: pb::StepRequest,
        token: Option<&str>,
    ) -> Result<pb::StepResponse, Status> {
        let entry = self.lookup(&req, token)?;
        match self.start(entry, req) {
            StepRun::Done(r) => r,
            StepRun::Blocking(handle) => handle.await.map_err(join_status)?,
        }
    }

    /// Start the step `req` on `entry`: answered in place for the unconstrained law, handed to the
    /// blocking pool for a QP solver (the request's override, else the session's solver).
    pub(super) fn start(&self, entry: Arc<sessions::Entry>, req: pb::StepRequest) -> StepRun {
        let solver = match solver_from(req.solver, "solver") {
            Ok(s) => s,
            Err(e) => return StepRun::Done(Err(e)),
        };
        let (default, next) = {
            let s = entry.session.lock().unwrap_or_else(|p| p.into_inner());
            (s.solver(), s.next_sequence())
        };
        let kind = solver.unwrap_or(default);
        // A step persisted before its answer waits for the store: on the blocking pool.
        let persisted = req.sequence == next && self.persist.as_ref().is_some_and(|p| p.due(next));
        if !is_qp(kind) && !persisted {
            return StepRun::Done(self.metrics.step(kind, || self.step_entry(&entry, &req)));
        }
        let ctx = self.clone();
        StepRun::Blocking(tokio::task::spawn_blocking(move || {
            ctx.metrics.step(kind, || ctx.step_entry(&entry, &req))
        }))
    }

    pub(super) fn step_entry(
        &self,
        entry: &sessions::Entry,
        req: &pb::StepRequest,
    ) -> Result<pb::StepResponse, Status> {
        if entry.is_closed() {
            return Err(Status::not_found(format!(
                "session_id {}: no such session (it was closed or expired)",
                convert::echo(&req.session_id)
            )));
        }
        let solver = solver_from(req.solver, "solver")?;
        guarded(|| {
            let mut s = entry.session.lock().unwrap_or_else(|p| p.into_inner());
            let kind = solver.unwrap_or(s.solver());
            if !entry.is_charged(kind) {
                check_qp_size(s.controller(), kind, &self.limits)?;
                let bytes = solver_bytes(s.controller(), kind);
                if !self
                    .sessions
                    .charge(entry, kind, bytes, self.limits.max_session_bytes)
                {
                    return Err(memory_exhausted(bytes, &self.limits));
                }
            }
            let applied = (!req.applied_input.is_empty()).then_some(req.applied_input.as_slice());
            let limits = match &req.bounds {
                Some(b) => convert::step_limits(b, s.controller())?,
                None => None,
            };
            let options = StepOptions {
                solver,
                applied_input: applied,
                limits: limits.as_ref(),
            };
            // The state before a step that is persisted, to go back to if the write fails.
            let due = self.persist.as_ref().filter(|p| p.due(req.sequence));
            let before = due.map(|_| s.snapshot());
            let out = s
                .step_with(req.sequence, &req.y_measured, &req.reference, options)
                .map_err(session_status)?;
            *entry.touched.lock().unwrap_or_else(|p| p.into_inner()) = s.last_used();
            let resp = step_response(out);
            if self.persist.is_some() {
                let last = entry
                    .last_step
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .take();
                keep_answer(entry, &resp);
                if let (Some(p), Some(before)) = (due, before) {
                    if let Err(e) = p.save(&req.session_id, entry, &s) {
                        // Not stored, not taken: back to the state before the step.
                        *entry.last_step.lock().unwrap_or_else(|p| p.into_inner()) = last;
                        s.restore(&before).map_err(session_status)?;
                        return Err(save_failed(req.sequence, e));
                    }
                }
            }
            Ok(resp)
        })
    }
}
