//! The constrained law by OSQP (ADMM; cargo feature `osqp`): the solver is set up once per law
//! (`P` upper-triangular, rows `lo ≤ A v ≤ hi`), each step updates `q` and the row limits and
//! warm-starts from the previous solution shifted one step (`u(1..N−1)` then `u(N−1)` again, the
//! multipliers likewise with a zero at the end). The same exact unconstrained shortcut and
//! clipped least-squares fallback as the Clarabel law.

use super::law::{clipped_fallback, elapsed_us, LastSolve, Law, LawError, StepInfo, StepStatus};
use super::qp::{ConstrainedQp, Csc, Formulation};
use osqp::{CscMatrix, Problem, Settings, Status};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::time::Instant;

/// Settings of the OSQP law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OsqpSettings {
    /// How the QP is handed to OSQP.
    pub formulation: Formulation,
    /// Take the exact unconstrained shortcut when it is feasible.
    pub shortcut: bool,
    /// Warm-start from the previous solution shifted one step.
    pub warm_start: bool,
    /// ADMM iteration limit.
    pub max_iter: u32,
    /// Absolute tolerance.
    pub eps_abs: f64,
    /// Relative tolerance.
    pub eps_rel: f64,
    /// Polish the ADMM answer on its active set.
    pub polish: bool,
    /// Iterative-refinement steps of the polish.
    pub polish_refine_iter: u32,
}

impl Default for OsqpSettings {
    /// `eps_abs = eps_rel = 1e-8`, polishing with 10 refinement steps, 20 000 iterations, the
    /// `Inputs` (box) formulation, shifted warm start. Measured on the aggressive waypoint run
    /// of the tracking study (QUADROTOR.md, N = 50, 339 QP steps; `qp_closed_loop` test): at
    /// 1e-6 the first move differs from the exact (KKT-checked) optimum by up to 7.9e-4 and the
    /// planned sequence by 3e-2 (OSQP's polish fails on ill-conditioned steps); at 1e-7 by 4.6e-6
    /// and 2.7e-3; at 1e-8 the polish succeeds on every step (6e-13 and 4e-12) with at most
    /// 6 675 iterations, for about 1.8× the median step time of 1e-6.
    fn default() -> Self {
        Self {
            formulation: Formulation::Inputs,
            shortcut: true,
            warm_start: true,
            max_iter: 20_000,
            eps_abs: 1e-8,
            eps_rel: 1e-8,
            polish: true,
            polish_refine_iter: 10,
        }
    }
}

impl OsqpSettings {
    /// The OSQP settings object (verbose off).
    pub fn solver_settings(&self) -> Result<Settings, LawError> {
        for (what, v) in [("eps_abs", self.eps_abs), ("eps_rel", self.eps_rel)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(LawError::Settings(format!(
                    "OSQP {what} must be finite and non-negative, got {v}"
                )));
            }
        }
        if self.eps_abs == 0.0 && self.eps_rel == 0.0 {
            return Err(LawError::Settings(
                "OSQP needs eps_abs or eps_rel positive".into(),
            ));
        }
        if self.max_iter == 0 {
            return Err(LawError::Settings(
                "OSQP max_iter must be at least 1".into(),
            ));
        }
        Ok(Settings::default()
            .verbose(false)
            .max_iter(self.max_iter)
            .eps_abs(self.eps_abs)
            .eps_rel(self.eps_rel)
            .polishing(self.polish)
            .polish_refine_iter(self.polish_refine_iter)
            .warm_starting(self.warm_start))
    }
}

fn solver_error(message: String) -> LawError {
    LawError::Solver {
        solver: "OSQP",
        message,
    }
}

fn borrowed(c: &Csc) -> CscMatrix<'_> {
    CscMatrix {
        nrows: c.rows,
        ncols: c.cols,
        indptr: Cow::Borrowed(&c.colptr),
        indices: Cow::Borrowed(&c.rowval),
        data: Cow::Borrowed(&c.nzval),
    }
}

/// The constrained MPC law solved by OSQP, warm-started.
pub struct OsqpLaw {
    qp: ConstrainedQp,
    settings: OsqpSettings,
    problem: Problem,
    p_pattern: Csc,
    q: Vec<f64>,
    q_solver: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    decision: Vec<f64>,
    inputs: Vec<f64>,
    lambda: Vec<f64>,
    prev_inputs: Vec<f64>,
    shifted: Vec<f64>,
    x_warm: Vec<f64>,
    y_warm: Vec<f64>,
    y_last: Vec<f64>,
    have_previous: bool,
    recreated: usize,
    stepped: bool,
    solver_called: bool,
    solver_time_s: f64,
    solver_status: &'static str,
}

impl std::fmt::Debug for OsqpLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OsqpLaw")
            .field("settings", &self.settings)
            .field("n_decision", &self.qp.n_decision())
            .finish()
    }
}

impl OsqpLaw {
    /// Build the law: OSQP is set up (and its KKT matrix factored) once here and kept.
    pub fn new(qp: ConstrainedQp, settings: OsqpSettings) -> Result<Self, LawError> {
        let n = qp.n_decision();
        let p_pattern = Csc::from_dense(&qp.solver_hessian(settings.formulation), true);
        let problem = Self::build_problem(&qp, &settings, &p_pattern)?;
        Ok(Self {
            problem,
            p_pattern,
            settings,
            q: vec![0.0; n],
            q_solver: vec![0.0; n],
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            decision: vec![0.0; n],
            inputs: vec![0.0; n],
            lambda: vec![0.0; n],
            prev_inputs: vec![0.0; n],
            shifted: vec![0.0; n],
            x_warm: vec![0.0; n],
            y_warm: vec![0.0; n],
            y_last: vec![0.0; n],
            have_previous: false,
            recreated: 0,
            stepped: false,
            solver_called: false,
            solver_time_s: 0.0,
            solver_status: "",
            qp,
        })
    }

    fn build_problem(
        qp: &ConstrainedQp,
        settings: &OsqpSettings,
        p_pattern: &Csc,
    ) -> Result<Problem, LawError> {
        let n = qp.n_decision();
        let a = qp.solver_constraints(settings.formulation);
        let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
        qp.solver_bounds_into(
            settings.formulation,
            &vec![0.0; qp.n_inputs()],
            &mut lo,
            &mut hi,
        );
        Problem::new(
            borrowed(p_pattern),
            &vec![0.0; n],
            borrowed(&a),
            &lo,
            &hi,
            &settings.solver_settings()?,
        )
        .map_err(|e| solver_error(format!("setup failed: {e}")))
    }

    fn refresh_hessian(&mut self) -> Result<(), LawError> {
        let p = self.qp.solver_hessian(self.settings.formulation);
        let mut values = std::mem::take(&mut self.p_pattern.nzval);
        let same = self.p_pattern.values_from_dense(&p, &mut values);
        self.p_pattern.nzval = values;
        if same {
            self.problem.update_P(borrowed(&self.p_pattern));
            return Ok(());
        }
        self.p_pattern = Csc::from_dense(&p, true);
        self.problem = Self::build_problem(&self.qp, &self.settings, &self.p_pattern)?;
        self.have_previous = false;
        self.recreated += 1;
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &OsqpSettings {
        &self.settings
    }

    /// The last full decision (`U` or `ΔU`).
    pub fn decision(&self) -> &[f64] {
        &self.decision
    }

    /// The last input sequence `u(0..N−1)` (N·m, before clipping).
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// Signed multipliers of the input rows from the last step (`> 0` upper, `< 0` lower).
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// How often the solver had to be re-created (pattern change after a schedule rebuild).
    pub fn recreated(&self) -> usize {
        self.recreated
    }

    /// Shifted warm start from the previous input sequence and multipliers.
    fn warm_start(&mut self, u_prev: &[f64]) -> Result<(), LawError> {
        let (n, m) = (self.qp.n_decision(), self.qp.n_inputs());
        for i in 0..n {
            let src = if i + m < n { i + m } else { i };
            self.shifted[i] = self.prev_inputs[src];
            self.y_warm[i] = if i + m < n { self.y_last[i + m] } else { 0.0 };
        }
        // shifted inputs → condensed decision → solver variable (for this step's u_prev)
        self.qp
            .decision_from_solver(Formulation::Inputs, &self.shifted, u_prev, &mut self.x_warm);
        self.shifted.copy_from_slice(&self.x_warm);
        self.qp.solver_from_decision(
            self.settings.formulation,
            &self.shifted,
            u_prev,
            &mut self.x_warm,
        )?;
        if self
            .x_warm
            .iter()
            .chain(&self.y_warm)
            .all(|v| v.is_finite())
        {
            self.problem.warm_start(&self.x_warm, &self.y_warm);
        }
        Ok(())
    }

    /// The clipped least-squares input, flagged [`StepStatus::Fallback`], without a solve.
    fn fallback(
        &mut self,
        start: Instant,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        u_out: &mut [f64],
        rebuilt: bool,
    ) -> Result<StepInfo, LawError> {
        self.have_previous = false;
        self.lambda.iter_mut().for_each(|v| *v = 0.0);
        clipped_fallback(&self.qp, start, x, u_prev, reference, u_out, rebuilt)
    }
}

/// OSQP's status as its name.
fn status_name(s: &Status<'_>) -> &'static str {
    match s {
        Status::Solved(_) => "Solved",
        Status::SolvedInaccurate(_) => "SolvedInaccurate",
        Status::MaxIterationsReached(_) => "MaxIterationsReached",
        Status::TimeLimitReached(_) => "TimeLimitReached",
        Status::PrimalInfeasible(_) => "PrimalInfeasible",
        Status::PrimalInfeasibleInaccurate(_) => "PrimalInfeasibleInaccurate",
        Status::DualInfeasible(_) => "DualInfeasible",
        Status::DualInfeasibleInaccurate(_) => "DualInfeasibleInaccurate",
        Status::NonConvex(_) => "NonConvex",
        _ => "Unknown",
    }
}

impl Law for OsqpLaw {
    fn name(&self) -> &'static str {
        "osqp"
    }

    fn last_solve(&self) -> Option<LastSolve<'_>> {
        if !self.stepped {
            return None;
        }
        Some(LastSolve {
            linear_term: &self.q,
            decision: &self.decision,
            multipliers: &self.lambda,
            solver_called: self.solver_called,
            solver_time_us: self.solver_called.then_some(self.solver_time_s * 1e6),
            solver_status: self.solver_called.then(|| self.solver_status.to_string()),
            polished: false,
        })
    }

    fn qp(&self) -> &ConstrainedQp {
        &self.qp
    }

    fn step(
        &mut self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        u_out: &mut [f64],
    ) -> Result<StepInfo, LawError> {
        let start = Instant::now();
        self.qp.check_step(x, u_prev, reference, u_out)?;
        let rebuilt = self.qp.apply_schedule(u_prev)?;
        if rebuilt {
            self.refresh_hessian()?;
        }
        let m = self.qp.n_inputs();
        self.stepped = true;
        self.solver_called = false;
        self.qp
            .linear_term_into(x, u_prev, reference, &mut self.q)?;
        // finite inputs can still overflow (a huge state): then no solve, the fallback
        if !self.q.iter().all(|v| v.is_finite()) {
            return self.fallback(start, x, u_prev, reference, u_out, rebuilt);
        }
        self.qp.unconstrained_into(&self.q, &mut self.decision)?;
        if !self.decision.iter().all(|v| v.is_finite()) {
            return self.fallback(start, x, u_prev, reference, u_out, rebuilt);
        }
        self.qp
            .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
        if self.settings.shortcut && self.qp.sequence_within_bounds(&self.inputs) {
            u_out.copy_from_slice(&self.inputs[..m]);
            self.lambda.iter_mut().for_each(|v| *v = 0.0);
            self.y_last.iter_mut().for_each(|v| *v = 0.0);
            self.prev_inputs.copy_from_slice(&self.inputs);
            self.have_previous = true;
            return Ok(StepInfo {
                status: StepStatus::Optimal,
                iterations: 0,
                solve_time_us: elapsed_us(start),
                unconstrained_feasible: true,
                active_bounds: self.qp.bounds().count_active(u_out),
                rebuilt,
            });
        }
        let f = self.settings.formulation;
        self.qp
            .solver_linear_into(f, &self.q, u_prev, &mut self.q_solver);
        self.qp
            .solver_bounds_into(f, u_prev, &mut self.lo, &mut self.hi);
        if !self.q_solver.iter().all(|v| v.is_finite()) {
            return self.fallback(start, x, u_prev, reference, u_out, rebuilt);
        }
        if self.settings.warm_start && self.have_previous {
            self.warm_start(u_prev)?;
        }
        self.problem.update_lin_cost(&self.q_solver);
        self.problem.update_bounds(&self.lo, &self.hi);
        let status = self.problem.solve();
        let iterations = status.iter();
        self.solver_called = true;
        self.solver_time_s = (status.solve_time() + status.polish_time()).as_secs_f64();
        self.solver_status = status_name(&status);
        let (step_status, solution) = match &status {
            Status::Solved(s) => (StepStatus::Optimal, Some(s.clone())),
            Status::SolvedInaccurate(s) => (StepStatus::MaxIterations, Some(s.clone())),
            _ => (StepStatus::Fallback, None),
        };
        let solution = solution.filter(|s| s.x().iter().chain(s.y()).all(|v| v.is_finite()));
        let step_status = if solution.is_none() {
            StepStatus::Fallback
        } else {
            step_status
        };
        match solution {
            Some(s) => {
                // (`polish_status()` of osqp 1.0.1 panics on OSQP's "no active set" code: unused)
                self.qp
                    .decision_from_solver(f, s.x(), u_prev, &mut self.decision);
                self.lambda.copy_from_slice(s.y());
                self.y_last.copy_from_slice(s.y());
                self.qp
                    .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
                u_out.copy_from_slice(&self.inputs[..m]);
                self.have_previous = true;
            }
            None => {
                self.qp.first_move_input_into(x, u_prev, reference, u_out)?;
                self.lambda.iter_mut().for_each(|v| *v = 0.0);
                self.y_last.iter_mut().for_each(|v| *v = 0.0);
                // `inputs` holds the unconstrained sequence: a usable next warm start
                self.have_previous = true;
            }
        }
        self.prev_inputs.copy_from_slice(&self.inputs);
        let bounds = self.qp.bounds();
        bounds.clip(u_out);
        Ok(StepInfo {
            status: step_status,
            iterations,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: false,
            active_bounds: bounds.count_active(u_out),
            rebuilt,
        })
    }
}
