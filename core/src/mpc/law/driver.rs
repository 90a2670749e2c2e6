//! The step skeleton shared by the QP laws: check the inputs, apply the gain schedule, form the
//! linear term, take the exact unconstrained shortcut when it is feasible, hand the solver-form
//! QP to a [`QpBackend`], map its answer back to the condensed decision and the inputs, and fall
//! back to the clipped least-squares input when there is no usable answer.

use super::{clipped_fallback, elapsed_us, LastSolve, StepInfo, StepStatus};
use crate::mpc::{ConstrainedQp, LawError, QpVariables};
use std::time::Instant;

/// The solver-form QP of one step: `min ½ vᵀ P v + qᵀ v` s.t. `lo ≤ A v ≤ hi` (see
/// [`ConstrainedQp::solver_hessian`] and friends for `P` and `A` in each [`QpVariables`]).
pub(crate) struct SolverQp<'a> {
    /// The linear term.
    pub q: &'a [f64],
    /// Row lower limits.
    pub lo: &'a [f64],
    /// Row upper limits.
    pub hi: &'a [f64],
    /// `u(k−1)` of the step (the OSQP warm start maps its shifted sequence with it).
    #[cfg_attr(not(feature = "osqp"), allow(dead_code))]
    pub u_prev: &'a [f64],
}

/// The answer of a backend.
pub(crate) enum Answer {
    /// A usable answer was written (solver variable and signed row multipliers).
    Solved {
        /// `Optimal` or `MaxIterations` (reduced accuracy).
        status: StepStatus,
        /// Solver iterations.
        iterations: u32,
    },
    /// No usable answer (the law falls back to the clipped least-squares input).
    Unusable {
        /// Solver iterations.
        iterations: u32,
    },
}

/// A QP solver kept by a law between steps.
pub(crate) trait QpBackend {
    /// The schedule rebuilt the condensed problem: update the solver's Hessian.
    fn refresh_hessian(&mut self, qp: &ConstrainedQp) -> Result<(), LawError>;

    /// Solve `data`; on success write the solver-variable answer into `v` and the signed row
    /// multipliers (`> 0` upper, `< 0` lower) into `lambda`.
    fn solve(
        &mut self,
        qp: &ConstrainedQp,
        data: &SolverQp<'_>,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError>;

    /// The step ended with `inputs` as the planned sequence (the answer's, the shortcut's, or the
    /// unconstrained one after an unusable answer) and `multipliers` (zero unless solved).
    fn finished(&mut self, _inputs: &[f64], _multipliers: &[f64]) {}

    /// The step fell back before any solve (non-finite data): forget the previous answer.
    fn aborted(&mut self) {}

    /// The solver's own time of the last call, µs.
    fn solver_time_us(&self) -> f64;

    /// The solver's status name of the last call.
    fn solver_status(&self) -> Option<String>;

    /// Whether the last answer is an active-set polish.
    fn polished(&self) -> bool {
        false
    }

    /// Whether the last answer of [`solve`](Self::solve) was found without calling the solver
    /// (the warm active-set stage).
    fn answered_without_solver(&self) -> bool {
        false
    }
}

/// The buffers and the per-step logic of a QP law.
#[derive(Debug, Clone)]
pub(crate) struct QpDriver {
    pub qp: ConstrainedQp,
    pub formulation: QpVariables,
    pub shortcut: bool,
    pub q: Vec<f64>,
    q_solver: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    v: Vec<f64>,
    pub decision: Vec<f64>,
    pub inputs: Vec<f64>,
    pub lambda: Vec<f64>,
    stepped: bool,
    solver_called: bool,
    warm_answer: bool,
}

impl QpDriver {
    /// Buffers for `qp`.
    pub fn new(qp: ConstrainedQp, formulation: QpVariables, shortcut: bool) -> Self {
        let n = qp.ndecision();
        Self {
            qp,
            formulation,
            shortcut,
            q: vec![0.0; n],
            q_solver: vec![0.0; n],
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            v: vec![0.0; n],
            decision: vec![0.0; n],
            inputs: vec![0.0; n],
            lambda: vec![0.0; n],
            stepped: false,
            solver_called: false,
            warm_answer: false,
        }
    }

    /// Whether the solver was called in the last step.
    pub fn solver_called(&self) -> bool {
        self.solver_called
    }

    /// The record of the last step.
    pub fn last_solve<B: QpBackend>(&self, backend: &B) -> Option<LastSolve<'_>> {
        if !self.stepped {
            return None;
        }
        let called = self.solver_called;
        Some(LastSolve {
            linear_term: &self.q,
            decision: &self.decision,
            multipliers: &self.lambda,
            solver_called: called,
            solver_time_us: called.then(|| backend.solver_time_us()),
            solver_status: if called {
                backend.solver_status()
            } else {
                None
            },
            polished: called && backend.polished(),
            active_set_warm: self.warm_answer,
        })
    }

    fn fallback<B: QpBackend>(
        &mut self,
        backend: &mut B,
        start: Instant,
        args: (&[f64], &[f64], &[f64]),
        u_out: &mut [f64],
        rebuilt: bool,
    ) -> Result<StepInfo, LawError> {
        let (x, u_prev, reference) = args;
        backend.aborted();
        self.lambda.iter_mut().for_each(|v| *v = 0.0);
        clipped_fallback(&self.qp, start, x, u_prev, reference, u_out, rebuilt)
    }

    /// One step of the law with `backend` (see the module documentation).
    pub fn step<B: QpBackend>(
        &mut self,
        backend: &mut B,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        u_out: &mut [f64],
    ) -> Result<StepInfo, LawError> {
        let start = Instant::now();
        self.qp.check_step(x, u_prev, reference, u_out)?;
        let rebuilt = self.qp.apply_schedule(u_prev)?;
        if rebuilt {
            backend.refresh_hessian(&self.qp)?;
        }
        let m = self.qp.ninputs();
        self.stepped = true;
        self.solver_called = false;
        self.warm_answer = false;
        let args = (x, u_prev, reference);
        self.qp
            .linear_term_into(x, u_prev, reference, &mut self.q)?;
        // finite inputs can still overflow (a huge state): then no solve, the fallback
        if !self.q.iter().all(|v| v.is_finite()) {
            return self.fallback(backend, start, args, u_out, rebuilt);
        }
        self.qp.unconstrained_into(&self.q, &mut self.decision)?;
        if !self.decision.iter().all(|v| v.is_finite()) {
            return self.fallback(backend, start, args, u_out, rebuilt);
        }
        self.qp
            .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
        if self.shortcut && self.qp.sequence_within_bounds(&self.inputs) {
            u_out.copy_from_slice(&self.inputs[..m]);
            self.lambda.iter_mut().for_each(|v| *v = 0.0);
            backend.finished(&self.inputs, &self.lambda);
            return Ok(StepInfo {
                status: StepStatus::Optimal,
                iterations: 0,
                solve_time_us: elapsed_us(start),
                unconstrained_feasible: true,
                active_bounds: self.qp.bounds().count_active(u_out),
                rebuilt,
                ..StepInfo::default()
            });
        }
        let f = self.formulation;
        self.qp
            .solver_linear_into(f, &self.q, u_prev, &mut self.q_solver);
        self.qp
            .solver_bounds_into(f, u_prev, &mut self.lo, &mut self.hi);
        let finite = self
            .q_solver
            .iter()
            .chain(&self.lo)
            .chain(&self.hi)
            .all(|v| v.is_finite());
        if !finite {
            return self.fallback(backend, start, args, u_out, rebuilt);
        }
        let data = SolverQp {
            q: &self.q_solver,
            lo: &self.lo,
            hi: &self.hi,
            u_prev,
        };
        let answer = backend.solve(&self.qp, &data, &mut self.v, &mut self.lambda)?;
        self.warm_answer = backend.answered_without_solver();
        self.solver_called = !self.warm_answer;
        let (status, iterations) = match answer {
            Answer::Solved { status, iterations } => {
                self.qp
                    .decision_from_solver(f, &self.v, u_prev, &mut self.decision);
                self.qp
                    .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
                u_out.copy_from_slice(&self.inputs[..m]);
                (status, iterations)
            }
            Answer::Unusable { iterations } => {
                // the unconstrained optimum stays in `decision`/`inputs`
                self.qp.first_move_input_into(x, u_prev, reference, u_out)?;
                self.lambda.iter_mut().for_each(|v| *v = 0.0);
                (StepStatus::Fallback, iterations)
            }
        };
        backend.finished(&self.inputs, &self.lambda);
        let bounds = self.qp.bounds();
        bounds.clip(u_out);
        Ok(StepInfo {
            status,
            iterations,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: false,
            active_bounds: bounds.count_active(u_out),
            rebuilt,
            ..StepInfo::default()
        })
    }
}
