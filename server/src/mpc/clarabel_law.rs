//! The constrained law by Clarabel (interior point): the solver is built once per law and kept;
//! each step updates only the linear term `q` (and, in the [`Formulation::Decision`] form of the
//! tracking problem, the constraint right-hand side `b`), after the exact shortcut: if the
//! unconstrained optimum `U* = −H⁻¹ q` satisfies the bounds over the whole horizon it *is* the
//! constrained optimum (the QP is convex and `U*` minimises it over a superset), and the solver
//! is skipped.
//!
//! Clarabel form: `min ½ vᵀ P v + q_vᵀ v` s.t. `A_c v + s = b`, `s ∈ ℝ₊^{2Nm}` with
//! `A_c = [A; −A]`, `b = [hi; −lo]` (the bounds `lo ≤ A v ≤ hi` as a pair of non-negative cones),
//! `P` upper-triangular CSC. Data updating requires presolve off (it would drop rows) and no
//! dropped structural zeros; both are forced here.
//!
//! **Settings (chosen by measurement).** Aggressive quadrotor run (tracking, N = 50, ρ = 1e-3,
//! ±1 bounds, 164 of 200 steps needing the solver), release build, shared and noisy machine;
//! median solver time per step, worst KKT residual ([`KktResiduals`](super::KktResiduals)), worst
//! first-move difference to a 1e-12-tolerance reference solve:
//!
//! | variant | median | mean iterations | worst KKT | worst Δu(k) |
//! |---|---|---|---|---|
//! | `Decision` form (`A = [T; −T]`), Clarabel defaults | 4.0 ms | 11.1 | 6.7e-7 | – |
//! | `Inputs` form (box), Clarabel defaults | 1.3 ms | 9.4 | 2.2e-7 | 8.6e-5 |
//! | `Inputs`, no iterative refinement | 0.94 ms | 9.4 | 2.2e-7 | 8.6e-5 |
//! | `Inputs`, faer instead of qdldl, no refinement | 1.13 ms | 9.4 | 2.2e-7 | – |
//! | `Inputs`, no refinement, tolerances 1e-9 | 1.00 ms | 10.0 | 3.1e-8 | 5.4e-6 |
//! | `Inputs`, no refinement, **polish** | 0.96 ms | 9.4 | 3e-15 | 1e-8 |
//! | `Inputs`, no refinement, polish, tolerances 1e-7 | 0.92 ms | 8.6 | 3e-15 | 1e-8 |
//! | `Inputs`, no refinement, polish, tolerances 1e-6 | 0.84 ms | 7.9 | 6.5e-7 | 2.3e-6 |
//!
//! The problem is ill-conditioned (`κ(H) ≈ 3e6`, `κ(Dᵀ H D) ≈ 2e5`): at tolerance 1e-8 the
//! interior-point answer's late-horizon inputs are only good to about 1e-2 and its first move to
//! 1e-4. Hence the defaults: `Inputs` form, qdldl, iterative refinement off (30 % of the time, no
//! accuracy gained), tolerances 1e-8 (so that even an unpolished answer meets the 1e-6 KKT
//! target), the active-set polish (about 40 µs: all 164 answers become exact KKT points),
//! equilibration on (done once at setup), 50 iterations (at most 12 seen). A fresh solve would
//! additionally pay about 0.25 ms of setup.

use super::law::{clipped_fallback, elapsed_us, LastSolve, Law, LawError, StepInfo, StepStatus};
use super::qp::{BoxPolisher, ConstrainedQp, Csc, Formulation};
use crate::lti::Mat;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Settings of the Clarabel law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClarabelSettings {
    /// How the QP is handed to Clarabel.
    pub formulation: Formulation,
    /// Take the exact unconstrained shortcut when it is feasible.
    pub shortcut: bool,
    /// Polish the interior-point answer on its active set (box formulations only, see
    /// [`BoxPolisher`]): an exact KKT point, or the interior-point answer if the check fails.
    pub polish: bool,
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Absolute duality-gap tolerance.
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance.
    pub tol_gap_rel: f64,
    /// Primal/dual feasibility tolerance.
    pub tol_feas: f64,
    /// Ruiz equilibration of the data at setup.
    pub equilibrate: bool,
    /// Clarabel's direct KKT solver ("qdldl", or "auto").
    pub direct_solve_method: String,
    /// Iterative refinement of each KKT solve.
    pub iterative_refinement: bool,
    /// Time limit of one solve in seconds (`f64::INFINITY`: none).
    pub time_limit_s: f64,
}

impl Default for ClarabelSettings {
    /// Measured choice (see the module docs): the `Inputs` formulation (box constraints, a third
    /// of the `Decision` form's time), qdldl without iterative refinement, equilibration on,
    /// tolerances 1e-8 (Clarabel's defaults), 50 iterations.
    fn default() -> Self {
        Self {
            formulation: Formulation::Inputs,
            shortcut: true,
            polish: true,
            max_iter: 50,
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            equilibrate: true,
            direct_solve_method: "qdldl".into(),
            iterative_refinement: false,
            time_limit_s: f64::INFINITY,
        }
    }
}

impl ClarabelSettings {
    /// The Clarabel settings object (verbose off, presolve off, structural zeros kept).
    pub fn solver_settings(&self) -> Result<DefaultSettings<f64>, LawError> {
        for (what, v) in [
            ("tol_gap_abs", self.tol_gap_abs),
            ("tol_gap_rel", self.tol_gap_rel),
            ("tol_feas", self.tol_feas),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LawError::Settings(format!(
                    "Clarabel {what} must be finite and positive, got {v}"
                )));
            }
        }
        if self.max_iter == 0 {
            return Err(LawError::Settings(
                "Clarabel max_iter must be at least 1".into(),
            ));
        }
        if self.time_limit_s.is_nan() || self.time_limit_s <= 0.0 {
            return Err(LawError::Settings(format!(
                "Clarabel time limit must be positive, got {}",
                self.time_limit_s
            )));
        }
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(self.max_iter)
            .time_limit(self.time_limit_s)
            .tol_gap_abs(self.tol_gap_abs)
            .tol_gap_rel(self.tol_gap_rel)
            .tol_feas(self.tol_feas)
            .equilibrate_enable(self.equilibrate)
            .direct_solve_method(self.direct_solve_method.clone())
            .iterative_refinement_enable(self.iterative_refinement)
            .build()
            .map_err(|e| LawError::Settings(format!("Clarabel: {e}")))
    }
}

fn solver_error(message: String) -> LawError {
    LawError::Solver {
        solver: "Clarabel",
        message,
    }
}

/// `[A; −A]` as a Clarabel CSC matrix (A is `n × n`).
fn stacked_constraints(a: &Csc) -> CscMatrix<f64> {
    let n = a.rows;
    let mut colptr = Vec::with_capacity(a.cols + 1);
    let mut rowval = Vec::with_capacity(2 * a.nnz());
    let mut nzval = Vec::with_capacity(2 * a.nnz());
    colptr.push(0);
    for j in 0..a.cols {
        let (s, e) = (a.colptr[j], a.colptr[j + 1]);
        for p in s..e {
            rowval.push(a.rowval[p]);
            nzval.push(a.nzval[p]);
        }
        for p in s..e {
            rowval.push(a.rowval[p] + n);
            nzval.push(-a.nzval[p]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(2 * n, a.cols, colptr, rowval, nzval)
}

fn to_clarabel(c: &Csc) -> CscMatrix<f64> {
    CscMatrix::new(
        c.rows,
        c.cols,
        c.colptr.clone(),
        c.rowval.clone(),
        c.nzval.clone(),
    )
}

/// The constrained MPC law solved by Clarabel, with the exact unconstrained shortcut and the
/// clipped least-squares fallback.
pub struct ClarabelLaw {
    qp: ConstrainedQp,
    settings: ClarabelSettings,
    solver: DefaultSolver<f64>,
    p_pattern: Csc,
    p_values: Vec<f64>,
    p_dense: Mat,
    polisher: BoxPolisher,
    polished: bool,
    q: Vec<f64>,
    q_solver: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    b: Vec<f64>,
    decision: Vec<f64>,
    inputs: Vec<f64>,
    lambda: Vec<f64>,
    last_status: Option<SolverStatus>,
    recreated: usize,
    stepped: bool,
    solver_called: bool,
    solver_time_s: f64,
}

impl std::fmt::Debug for ClarabelLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelLaw")
            .field("settings", &self.settings)
            .field("n_decision", &self.qp.n_decision())
            .field("last_status", &self.last_status)
            .finish()
    }
}

impl ClarabelLaw {
    /// Build the law: the Clarabel solver is set up once here (P, A, cones) and kept.
    pub fn new(qp: ConstrainedQp, settings: ClarabelSettings) -> Result<Self, LawError> {
        let n = qp.n_decision();
        let p_dense = qp.solver_hessian(settings.formulation);
        let p_pattern = Csc::from_dense(&p_dense, true);
        let solver = Self::build_solver(&qp, &settings, &p_pattern)?;
        Ok(Self {
            p_values: p_pattern.nzval.clone(),
            p_pattern,
            p_dense,
            polisher: BoxPolisher::new(n),
            polished: false,
            solver,
            settings,
            q: vec![0.0; n],
            q_solver: vec![0.0; n],
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            b: vec![0.0; 2 * n],
            decision: vec![0.0; n],
            inputs: vec![0.0; n],
            lambda: vec![0.0; n],
            last_status: None,
            recreated: 0,
            stepped: false,
            solver_called: false,
            solver_time_s: 0.0,
            qp,
        })
    }

    fn build_solver(
        qp: &ConstrainedQp,
        settings: &ClarabelSettings,
        p_pattern: &Csc,
    ) -> Result<DefaultSolver<f64>, LawError> {
        let n = qp.n_decision();
        let p = to_clarabel(p_pattern);
        let a = stacked_constraints(&qp.solver_constraints(settings.formulation));
        let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
        qp.solver_bounds_into(
            settings.formulation,
            &vec![0.0; qp.n_inputs()],
            &mut lo,
            &mut hi,
        );
        let b: Vec<f64> = hi.iter().copied().chain(lo.iter().map(|v| -v)).collect();
        let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
        let solver = DefaultSolver::new(
            &p,
            &vec![0.0; n],
            &a,
            &b,
            &cones,
            settings.solver_settings()?,
        )
        .map_err(|e| solver_error(format!("setup failed: {e}")))?;
        if !solver.is_data_update_allowed() {
            return Err(solver_error(
                "the solver does not allow data updates (presolve or zero dropping active)".into(),
            ));
        }
        Ok(solver)
    }

    /// After a schedule rebuild: overwrite Clarabel's `P` (same pattern), or re-create the
    /// solver when the new Hessian has a non-zero outside the stored pattern.
    fn refresh_hessian(&mut self) -> Result<(), LawError> {
        self.p_dense = self.qp.solver_hessian(self.settings.formulation);
        if self
            .p_pattern
            .values_from_dense(&self.p_dense, &mut self.p_values)
            && self.solver.update_P(&self.p_values).is_ok()
        {
            return Ok(());
        }
        self.recreate()
    }

    fn recreate(&mut self) -> Result<(), LawError> {
        self.p_pattern = Csc::from_dense(&self.p_dense, true);
        self.p_values = self.p_pattern.nzval.clone();
        self.solver = Self::build_solver(&self.qp, &self.settings, &self.p_pattern)?;
        self.recreated += 1;
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &ClarabelSettings {
        &self.settings
    }

    /// The last full decision (`U` or `ΔU`): the solver's answer, the unconstrained optimum
    /// (shortcut), or the unconstrained optimum after a fallback.
    pub fn decision(&self) -> &[f64] {
        &self.decision
    }

    /// The last input sequence `u(0..N−1) = T U + S u_prev` (N·m, before clipping).
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// Signed multipliers of the input rows from the last step (`z_upper − z_lower`; zero after
    /// the shortcut or a fallback).
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// The last linear term `q` of the condensed QP.
    pub fn linear_term(&self) -> &[f64] {
        &self.q
    }

    /// Whether the last solver answer was replaced by its exact active-set polish.
    pub fn polished(&self) -> bool {
        self.polished
    }

    /// Clarabel's status of the last solver call (None if it was never called).
    pub fn solver_status(&self) -> Option<SolverStatus> {
        self.last_status
    }

    /// How often the solver had to be re-created (pattern change after a schedule rebuild).
    pub fn recreated(&self) -> usize {
        self.recreated
    }

    /// Replace the iteration limit and tolerances (kept solver; Clarabel allows this update).
    pub fn update_settings(&mut self, settings: ClarabelSettings) -> Result<(), LawError> {
        if settings.formulation != self.settings.formulation
            || settings.equilibrate != self.settings.equilibrate
            || settings.direct_solve_method != self.settings.direct_solve_method
        {
            return Err(LawError::Settings(
                "formulation, equilibration and direct solver are fixed when the law is built"
                    .into(),
            ));
        }
        self.solver
            .update_settings(settings.solver_settings()?)
            .map_err(|e| LawError::Settings(format!("Clarabel: {e}")))?;
        self.settings = settings;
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
        self.lambda.iter_mut().for_each(|v| *v = 0.0);
        clipped_fallback(&self.qp, start, x, u_prev, reference, u_out, rebuilt)
    }
}

impl Law for ClarabelLaw {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn qp(&self) -> &ConstrainedQp {
        &self.qp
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
            solver_status: self
                .solver_called
                .then(|| self.last_status.map(|s| format!("{s:?}")))
                .flatten(),
            polished: self.polished,
        })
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
        self.polished = false;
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
        let n = self.qp.n_decision();
        for i in 0..n {
            self.b[i] = self.hi[i];
            self.b[n + i] = -self.lo[i];
        }
        // finite inputs can still overflow (a huge state): then no solve, the fallback
        let data_finite = self.q_solver.iter().chain(&self.b).all(|v| v.is_finite());
        let (mut status, iterations) = if data_finite {
            self.solver
                .update_q(&self.q_solver)
                .map_err(|e| solver_error(format!("q update failed: {e}")))?;
            self.solver
                .update_b(&self.b)
                .map_err(|e| solver_error(format!("b update failed: {e}")))?;
            self.solver.solve();
            self.solver_called = true;
            self.solver_time_s = self.solver.info.solve_time;
            let sol = &self.solver.solution;
            self.last_status = Some(sol.status);
            let usable = sol.x.iter().chain(&sol.z).all(|v| v.is_finite());
            let status = match sol.status {
                SolverStatus::Solved if usable => StepStatus::Optimal,
                SolverStatus::AlmostSolved if usable => StepStatus::MaxIterations,
                _ => StepStatus::Fallback,
            };
            (status, sol.iterations)
        } else {
            (StepStatus::Fallback, 0)
        };
        let sol = &self.solver.solution;
        if status != StepStatus::Fallback && self.settings.polish && self.qp.is_box(f) {
            let side = self.polisher.side_mut();
            for (i, s) in side.iter_mut().enumerate() {
                *s = if sol.z[i] > sol.s[i] {
                    1
                } else if sol.z[n + i] > sol.s[n + i] {
                    -1
                } else {
                    0
                };
            }
            if self
                .polisher
                .polish(&self.p_dense, &self.q_solver, &self.lo, &self.hi)
            {
                self.polished = true;
                status = StepStatus::Optimal;
            }
        }
        if status == StepStatus::Fallback {
            // the unconstrained optimum stays in `decision`/`inputs`
            self.qp.first_move_input_into(x, u_prev, reference, u_out)?;
            self.lambda.iter_mut().for_each(|v| *v = 0.0);
        } else if self.polished {
            let v = self.polisher.solution();
            self.qp
                .decision_from_solver(f, v, u_prev, &mut self.decision);
            self.lambda.copy_from_slice(self.polisher.multipliers());
            self.qp
                .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
            u_out.copy_from_slice(&self.inputs[..m]);
        } else {
            self.qp
                .decision_from_solver(f, &sol.x, u_prev, &mut self.decision);
            for i in 0..n {
                self.lambda[i] = sol.z[i] - sol.z[n + i];
            }
            self.qp
                .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
            u_out.copy_from_slice(&self.inputs[..m]);
        }
        let bounds = self.qp.bounds();
        bounds.clip(u_out);
        Ok(StepInfo {
            status,
            iterations,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: false,
            active_bounds: bounds.count_active(u_out),
            rebuilt,
        })
    }
}
