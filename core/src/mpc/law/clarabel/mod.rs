//! The constrained law by Clarabel (interior point): the solver is built once per law and kept;
//! each step updates only the linear term `q` (and, in the [`QpVariables::Decision`] form of the
//! tracking problem, the constraint right-hand side `b`), after the exact shortcut: if the
//! unconstrained optimum `U* = −H⁻¹ q` satisfies the bounds over the whole horizon it *is* the
//! constrained optimum (the QP is convex and `U*` minimises it over a superset), and the solver
//! is skipped.
//!
//! **Warm active set** (box formulations, [`ClarabelSettings::warm_active_set`], on by default).
//! An interior-point method cannot be warm-started, but the previous step's answer says which
//! bounds were active; shifted one step ahead (the receding horizon) it is usually this step's
//! active set. Before calling Clarabel the law solves the equality-constrained problem on that
//! set with the [`BoxPolisher`] (a Cholesky of the free block, up to three corrective passes;
//! a single pass after two failed attempts in a row, so a stage that keeps failing costs one
//! factorisation per step)
//! and keeps the result only if it is an exact KKT point of the box QP — feasible, multipliers
//! of the right sign — which for a convex QP *is* the optimum. Otherwise Clarabel solves the
//! step as before. Such a step reports `iterations = 0` with `unconstrained_feasible = false`,
//! and no solver time (measured cost and hit rate: BENCHMARKS.md §`mpc::law::clarabel`).
//!
//! Clarabel form: `min ½ vᵀ P v + q_vᵀ v` s.t. `A_c v + s = b`, `s ∈ ℝ₊^{2Nm}` with
//! `A_c = [A; −A]`, `b = [hi; −lo]` (the bounds `lo ≤ A v ≤ hi` as a pair of non-negative cones),
//! `P` upper-triangular CSC. Data updating requires presolve off (it would drop rows) and no
//! dropped structural zeros; both are forced here.
//!
//! **Settings.** The defaults — `Inputs` form, qdldl without iterative refinement, tolerances
//! 1e-8, the active-set polish, equilibration on, 50 iterations — were chosen by measuring the
//! variants on the aggressive quadrotor run (measured cost: BENCHMARKS.md §`mpc::law::clarabel`).

mod general;

use super::driver::{Answer, QpBackend, QpDriver, SolverQp};
use super::StepStatus;
use crate::lti::Mat;
use crate::mpc::{BoxPolisher, ConstrainedQp, Csc, GeneralForm, LawError, QpVariables};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use general::GeneralClarabel;
use serde::{Deserialize, Serialize};

/// Settings of the Clarabel law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClarabelSettings {
    /// How the QP is handed to Clarabel.
    pub formulation: QpVariables,
    /// Take the exact unconstrained shortcut when it is feasible.
    pub shortcut: bool,
    /// Solve a scheduled box QP by input, from the nominal Hessian's per-input split, without a
    /// rebuild when the Hessian splits (docs/method.md §9.2); a step it cannot certify takes
    /// this solver. Off: every scheduled step rebuilds and calls this solver.
    #[serde(default = "crate::mpc::law::default_true")]
    pub split: bool,
    /// Polish the interior-point answer on its active set (box formulations only, see
    /// [`BoxPolisher`]): an exact KKT point, or the interior-point answer if the check fails.
    pub polish: bool,
    /// Before calling Clarabel, try the previous step's active set shifted one step ahead (with
    /// the polish's corrective passes, see [`BoxPolisher`]); an exact KKT point found that way is
    /// the optimum and Clarabel is not called (box formulations only). Off: every step that
    /// misses the unconstrained shortcut goes to the interior-point method.
    #[serde(default = "crate::mpc::law::default_true")]
    pub warm_active_set: bool,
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
    /// Measured choice (BENCHMARKS.md §`mpc::law::clarabel`): the `Inputs` formulation (box
    /// constraints, a third of the `Decision` form's time), qdldl without iterative refinement,
    /// equilibration on, tolerances 1e-8 (Clarabel's defaults), 50 iterations.
    fn default() -> Self {
        Self {
            formulation: QpVariables::Inputs,
            shortcut: true,
            split: true,
            polish: true,
            warm_active_set: true,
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

/// Passes of the warm active-set stage after a success (the guess, then corrective passes).
pub(super) const WARM_PASSES: usize = 4;

impl ClarabelSettings {
    /// The defaults with the warm active-set stage off: every step that misses the unconstrained
    /// shortcut is an interior-point solve (for measuring and comparing Clarabel itself).
    pub fn ipm_only() -> Self {
        Self {
            warm_active_set: false,
            split: false,
            ..Self::default()
        }
    }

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

pub(super) fn solver_error(message: String) -> LawError {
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

/// The active set of an interior-point answer of the stacked rows `[upper; lower]`: a bound is
/// active where its dual exceeds its slack.
fn ipm_sides(z: &[f64], slack: &[f64], side: &mut [i8]) {
    let n = side.len();
    for (i, s) in side.iter_mut().enumerate() {
        *s = if z[i] > slack[i] {
            1
        } else if z[n + i] > slack[n + i] {
            -1
        } else {
            0
        };
    }
}

pub(super) fn to_clarabel(c: &Csc) -> CscMatrix<f64> {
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
    driver: QpDriver,
    backend: ClarabelBackend,
}

/// The kept Clarabel solver and the polish.
struct ClarabelBackend {
    settings: ClarabelSettings,
    solver: DefaultSolver<f64>,
    p_pattern: Csc,
    p_values: Vec<f64>,
    p_dense: Mat,
    polisher: BoxPolisher,
    polished: bool,
    /// The final active set of the last answer (`+1` upper, `−1` lower, `0` free), in solver
    /// variables; all free after the shortcut or a fallback.
    prev_side: Vec<i8>,
    /// The last step was answered in [`solve`](QpBackend::solve) (so `prev_side` is its set).
    answered: bool,
    /// The last answer came from the warm active-set stage (Clarabel not called).
    warm_hit: bool,
    /// Consecutive failed attempts of the warm stage (after two, attempts make a single pass,
    /// one factorisation, so that a stage that keeps failing costs little beside Clarabel).
    warm_misses: u32,
    q: Vec<f64>,
    b: Vec<f64>,
    last_status: Option<SolverStatus>,
    solver_time_s: f64,
    setup_time_s: f64,
    recreated: usize,
    /// The solver of the general form (rate or output limits), if the QP has one.
    general: Option<GeneralClarabel>,
}

/// The solver's setup time, s. Clarabel's `info.solve_time` is the total of its timers, and the
/// `setup` timer of the constructor is never reset: a kept solver's `solve_time` includes it on
/// every call, so the law subtracts it.
pub(super) fn setup_time_s(solver: &DefaultSolver<f64>) -> f64 {
    solver
        .timers
        .as_ref()
        .map_or(0.0, |t| t.total_time().as_secs_f64())
}

impl std::fmt::Debug for ClarabelLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelLaw")
            .field("settings", &self.backend.settings)
            .field("n_decision", &self.driver.qp.ndecision())
            .field("last_status", &self.backend.last_status)
            .finish()
    }
}

impl ClarabelBackend {
    fn new(qp: &ConstrainedQp, settings: ClarabelSettings) -> Result<Self, LawError> {
        let n = qp.ndecision();
        let p_dense = qp.solver_hessian(settings.formulation);
        let p_pattern = Csc::from_dense(&p_dense, true);
        let solver = Self::build_solver(qp, &settings, &p_pattern)?;
        let setup_time_s = setup_time_s(&solver);
        Ok(Self {
            setup_time_s,
            p_values: p_pattern.nzval.clone(),
            p_pattern,
            p_dense,
            polisher: BoxPolisher::new(n),
            polished: false,
            prev_side: vec![0; n],
            answered: false,
            warm_hit: false,
            warm_misses: 0,
            solver,
            settings,
            q: vec![0.0; n],
            b: vec![0.0; 2 * n],
            last_status: None,
            solver_time_s: 0.0,
            recreated: 0,
            general: None,
        })
    }

    /// The warm active-set stage: polish from the last answer's active set shifted one step
    /// ahead (block `i` takes block `i + 1`'s sides, the last block repeats); true if that ends
    /// in an exact KKT point, which is then the optimum (the QP is convex). All the polish's
    /// passes, or one after two failed attempts in a row.
    fn warm_start(&mut self, qp: &ConstrainedQp, data: &SolverQp<'_>) -> bool {
        let m = qp.ninputs();
        let n = self.prev_side.len();
        if m == 0 || n < m {
            return false;
        }
        let side = self.polisher.side_mut();
        side[..n - m].copy_from_slice(&self.prev_side[m..]);
        side[n - m..].copy_from_slice(&self.prev_side[n - m..]);
        let passes = if self.warm_misses >= 2 {
            1
        } else {
            WARM_PASSES
        };
        self.warm_hit =
            self.polisher
                .polish_passes(&self.p_dense, data.q, data.lo, data.hi, passes);
        self.warm_misses = if self.warm_hit {
            0
        } else {
            self.warm_misses.saturating_add(1)
        };
        self.polished = self.warm_hit;
        self.warm_hit
    }

    /// Answer with the polisher's exact KKT point, and keep its active set for the next step.
    fn take_polish(&mut self, v: &mut [f64], lambda: &mut [f64]) {
        v.copy_from_slice(self.polisher.solution());
        lambda.copy_from_slice(self.polisher.multipliers());
        self.prev_side.copy_from_slice(self.polisher.side());
        self.answered = true;
    }

    fn build_solver(
        qp: &ConstrainedQp,
        settings: &ClarabelSettings,
        p_pattern: &Csc,
    ) -> Result<DefaultSolver<f64>, LawError> {
        let n = qp.ndecision();
        let p = to_clarabel(p_pattern);
        let a = stacked_constraints(&qp.solver_constraints(settings.formulation));
        let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
        qp.solver_bounds_into(
            settings.formulation,
            &vec![0.0; qp.ninputs()],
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
}

impl QpBackend for ClarabelBackend {
    fn refresh_general(&mut self, form: &GeneralForm) -> Result<(), LawError> {
        let _ = form;
        if let Some(g) = self.general.as_mut() {
            // P and G changed: updated in place at the next call (or a new solver)
            g.stale = true;
        }
        Ok(())
    }

    fn solve_general(
        &mut self,
        form: &mut GeneralForm,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError> {
        let g = self
            .general
            .get_or_insert_with(|| GeneralClarabel::new(form));
        let out = g.solve(form, &self.settings, v, lambda)?;
        self.warm_hit = out.warm_hit;
        self.polished = out.polished;
        self.answered = matches!(out.answer, Answer::Solved { .. });
        self.recreated += out.recreated;
        if let Some((status, time_s)) = out.solver {
            self.last_status = Some(status);
            self.solver_time_s = time_s;
        }
        Ok(out.answer)
    }

    /// After a schedule rebuild: overwrite Clarabel's `P` (same pattern), or re-create the
    /// solver when the new Hessian has a non-zero outside the stored pattern.
    fn refresh_hessian(&mut self, qp: &ConstrainedQp) -> Result<(), LawError> {
        self.p_dense = qp.solver_hessian(self.settings.formulation);
        if self
            .p_pattern
            .values_from_dense(&self.p_dense, &mut self.p_values)
            && self.solver.update_P(&self.p_values).is_ok()
        {
            return Ok(());
        }
        self.p_pattern = Csc::from_dense(&self.p_dense, true);
        self.p_values = self.p_pattern.nzval.clone();
        self.solver = Self::build_solver(qp, &self.settings, &self.p_pattern)?;
        self.setup_time_s = setup_time_s(&self.solver);
        self.recreated += 1;
        Ok(())
    }

    fn solve(
        &mut self,
        qp: &ConstrainedQp,
        data: &SolverQp<'_>,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError> {
        let n = qp.ndecision();
        self.polished = false;
        self.warm_hit = false;
        self.answered = false;
        let boxed = qp.is_box(self.settings.formulation);
        if self.settings.warm_active_set && boxed && self.warm_start(qp, data) {
            self.take_polish(v, lambda);
            return Ok(Answer::Solved {
                status: StepStatus::Optimal,
                iterations: 0,
            });
        }
        // (Clarabel takes its data updates as `Vec`s)
        self.q.copy_from_slice(data.q);
        for i in 0..n {
            self.b[i] = data.hi[i];
            self.b[n + i] = -data.lo[i];
        }
        self.solver
            .update_q(&self.q)
            .map_err(|e| solver_error(format!("q update failed: {e}")))?;
        self.solver
            .update_b(&self.b)
            .map_err(|e| solver_error(format!("b update failed: {e}")))?;
        self.solver.solve();
        self.solver_time_s = (self.solver.info.solve_time - self.setup_time_s).max(0.0);
        let sol = &self.solver.solution;
        self.last_status = Some(sol.status);
        let iterations = sol.iterations;
        let usable = sol.x.iter().chain(&sol.z).all(|v| v.is_finite());
        let mut status = match sol.status {
            SolverStatus::Solved if usable => StepStatus::Optimal,
            SolverStatus::AlmostSolved if usable => StepStatus::MaxIterations,
            _ => return Ok(Answer::Unusable { iterations }),
        };
        if self.settings.polish && boxed {
            ipm_sides(&sol.z, &sol.s, self.polisher.side_mut());
            if self
                .polisher
                .polish(&self.p_dense, data.q, data.lo, data.hi)
            {
                self.polished = true;
                status = StepStatus::Optimal;
            }
        }
        if self.polished {
            self.take_polish(v, lambda);
        } else {
            v.copy_from_slice(&sol.x);
            let (z_upper, z_lower) = sol.z.split_at(n);
            for ((l, zu), zl) in lambda.iter_mut().zip(z_upper).zip(z_lower) {
                *l = zu - zl;
            }
            ipm_sides(&sol.z, &sol.s, &mut self.prev_side);
            self.answered = true;
        }
        Ok(Answer::Solved { status, iterations })
    }

    fn finished(&mut self, _inputs: &[f64], _multipliers: &[f64]) {
        if !self.answered {
            // the shortcut (all bounds inactive) or a fallback
            self.prev_side.iter_mut().for_each(|s| *s = 0);
            if let Some(g) = self.general.as_mut() {
                g.prev_side.iter_mut().for_each(|s| *s = 0);
            }
        }
        self.answered = false;
    }

    fn aborted(&mut self) {
        self.prev_side.iter_mut().for_each(|s| *s = 0);
        if let Some(g) = self.general.as_mut() {
            g.prev_side.iter_mut().for_each(|s| *s = 0);
        }
        self.answered = false;
    }

    fn answered_without_solver(&self) -> bool {
        self.warm_hit
    }

    fn solver_time_us(&self) -> f64 {
        self.solver_time_s * 1e6
    }

    fn solver_status(&self) -> Option<String> {
        self.last_status.map(|s| format!("{s:?}"))
    }

    fn polished(&self) -> bool {
        self.polished
    }
}

impl ClarabelLaw {
    /// Build the law: the Clarabel solver is set up once here (P, A, cones) and kept.
    pub fn new(qp: ConstrainedQp, settings: ClarabelSettings) -> Result<Self, LawError> {
        let backend = ClarabelBackend::new(&qp, settings)?;
        let mut driver =
            QpDriver::new(qp, backend.settings.formulation, backend.settings.shortcut)?;
        driver.split = backend.settings.split;
        Ok(Self { driver, backend })
    }

    /// The settings.
    pub fn settings(&self) -> &ClarabelSettings {
        &self.backend.settings
    }

    /// The last linear term `q` of the condensed QP.
    pub fn linear_term(&self) -> &[f64] {
        self.driver.linear_term()
    }

    /// Whether the last solver answer was replaced by its exact active-set polish.
    pub fn polished(&self) -> bool {
        self.driver.solver_called() && self.backend.polished
    }

    /// Clarabel's status of the last solver call (None if it was never called).
    pub fn solver_status(&self) -> Option<SolverStatus> {
        self.backend.last_status
    }

    /// How often the solver had to be re-created (pattern change after a schedule rebuild).
    pub fn recreated(&self) -> usize {
        self.backend.recreated
    }

    /// Replace the iteration limit and tolerances (kept solver; Clarabel allows this update).
    pub fn update_settings(&mut self, settings: ClarabelSettings) -> Result<(), LawError> {
        let old = &self.backend.settings;
        if settings.formulation != old.formulation
            || settings.equilibrate != old.equilibrate
            || settings.direct_solve_method != old.direct_solve_method
        {
            return Err(LawError::Settings(
                "formulation, equilibration and direct solver are fixed when the law is built"
                    .into(),
            ));
        }
        self.backend
            .solver
            .update_settings(settings.solver_settings()?)
            .map_err(|e| LawError::Settings(format!("Clarabel: {e}")))?;
        self.driver.shortcut = settings.shortcut;
        self.backend.settings = settings;
        Ok(())
    }
}

super::driver::qp_law!(ClarabelLaw, "clarabel");
