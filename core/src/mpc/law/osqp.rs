//! The constrained law by OSQP (ADMM; cargo feature `osqp`): the solver is set up once per law
//! (`P` upper-triangular, rows `lo ≤ A v ≤ hi`), each step updates `q` and the row limits and
//! warm-starts from the previous solution shifted one step (`u(1..N−1)` then `u(N−1)` again, the
//! multipliers likewise with a zero at the end). The same exact unconstrained shortcut and
//! clipped least-squares fallback as the Clarabel law.

use super::driver::{Answer, QpBackend, QpDriver, SolverQp};
use super::StepStatus;
use crate::lti::Mat;
use crate::mpc::{ConstrainedQp, Csc, GeneralForm, LawError, QpVariables, RowPolisher};
use osqp::{CscMatrix, Problem, Settings, Status};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Settings of the OSQP law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OsqpSettings {
    /// How the QP is handed to OSQP.
    pub formulation: QpVariables,
    /// Take the exact unconstrained shortcut when it is feasible.
    pub shortcut: bool,
    /// Solve a scheduled box QP by input, from the nominal Hessian's per-input split, without a
    /// rebuild when the Hessian splits (docs/method.md §9.2); a step it cannot certify takes
    /// this solver. Off: every scheduled step rebuilds and calls this solver.
    #[serde(default = "crate::mpc::law::default_true")]
    pub split: bool,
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
    /// `Inputs` (box) formulation, shifted warm start (the tolerance chosen by measurement:
    /// BENCHMARKS.md §`mpc::law::osqp`).
    fn default() -> Self {
        Self {
            formulation: QpVariables::Inputs,
            shortcut: true,
            split: true,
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
    driver: QpDriver,
    backend: OsqpBackend,
}

/// The kept OSQP problem and the warm-start memory.
struct OsqpBackend {
    settings: OsqpSettings,
    problem: Problem,
    p_pattern: Csc,
    prev_inputs: Vec<f64>,
    shifted: Vec<f64>,
    x_warm: Vec<f64>,
    y_warm: Vec<f64>,
    y_last: Vec<f64>,
    have_previous: bool,
    recreated: usize,
    solver_time_s: f64,
    solver_status: &'static str,
    /// OSQP on the general form (rate or output limits), if the QP has one.
    general: Option<GeneralOsqp>,
}

impl std::fmt::Debug for OsqpLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OsqpLaw")
            .field("settings", &self.backend.settings)
            .field("n_decision", &self.driver.qp.ndecision())
            .finish()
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

impl OsqpBackend {
    fn new(qp: &ConstrainedQp, settings: OsqpSettings) -> Result<Self, LawError> {
        let n = qp.ndecision();
        let p_pattern = Csc::from_dense(&qp.solver_hessian(settings.formulation), true);
        let problem = Self::build_problem(qp, &settings, &p_pattern)?;
        Ok(Self {
            problem,
            p_pattern,
            settings,
            prev_inputs: vec![0.0; n],
            shifted: vec![0.0; n],
            x_warm: vec![0.0; n],
            y_warm: vec![0.0; n],
            y_last: vec![0.0; n],
            have_previous: false,
            recreated: 0,
            solver_time_s: 0.0,
            solver_status: "",
            general: None,
        })
    }

    fn build_problem(
        qp: &ConstrainedQp,
        settings: &OsqpSettings,
        p_pattern: &Csc,
    ) -> Result<Problem, LawError> {
        let n = qp.ndecision();
        let a = qp.solver_constraints(settings.formulation);
        let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
        qp.solver_bounds_into(
            settings.formulation,
            &vec![0.0; qp.ninputs()],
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

    /// Shifted warm start from the previous input sequence and multipliers.
    fn warm_start(&mut self, qp: &ConstrainedQp, u_prev: &[f64]) -> Result<(), LawError> {
        let (n, m) = (qp.ndecision(), qp.ninputs());
        for i in 0..n {
            let src = if i + m < n { i + m } else { i };
            self.shifted[i] = self.prev_inputs[src];
            self.y_warm[i] = if i + m < n { self.y_last[i + m] } else { 0.0 };
        }
        // shifted inputs → condensed decision → solver variable (for this step's u_prev)
        qp.decision_from_solver(QpVariables::Inputs, &self.shifted, u_prev, &mut self.x_warm);
        self.shifted.copy_from_slice(&self.x_warm);
        qp.solver_from_decision(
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
}

/// OSQP's limit for an infinite bound.
const OSQP_INF: f64 = 1e30;

/// The loosest tolerance OSQP is given on the general form (its answer is then polished).
const GENERAL_EPS: f64 = 1e-6;

/// OSQP on the general form: `A = [I; G]` with the limits `[lo; glo]`, `[hi; ghi]` (±∞ as OSQP's
/// infinity), warm-started from the last answer shifted one step, its answer polished by the
/// [`RowPolisher`] on the active set its multipliers show.
struct GeneralOsqp {
    problem: Problem,
    p_pattern: Csc,
    a_pattern: Csc,
    shift: Vec<usize>,
    l: Vec<f64>,
    u: Vec<f64>,
    x_last: Vec<f64>,
    y_last: Vec<f64>,
    x_warm: Vec<f64>,
    y_warm: Vec<f64>,
    have_previous: bool,
    polisher: RowPolisher,
}

impl GeneralOsqp {
    fn stacked(form: &GeneralForm) -> Mat {
        let (nv, ng) = (form.nvars(), form.ngeneral());
        let mut a = Mat::zeros(nv + ng, nv);
        for i in 0..nv {
            a[(i, i)] = 1.0;
        }
        a.view_mut((nv, 0), (ng, nv)).copy_from(&form.g);
        a
    }

    fn new(form: &GeneralForm, settings: &OsqpSettings) -> Result<Self, LawError> {
        let (nv, ng) = (form.nvars(), form.ngeneral());
        let p_pattern = Csc::from_dense(&form.p, true);
        let a_pattern = Csc::from_dense(&Self::stacked(form), false);
        let mut me = Self {
            problem: Self::problem(&p_pattern, &a_pattern, nv, settings)?,
            p_pattern,
            a_pattern,
            shift: form.shift_map(),
            l: vec![0.0; nv + ng],
            u: vec![0.0; nv + ng],
            x_last: vec![0.0; nv],
            y_last: vec![0.0; nv + ng],
            x_warm: vec![0.0; nv],
            y_warm: vec![0.0; nv + ng],
            have_previous: false,
            polisher: RowPolisher::new(nv, ng),
        };
        me.fill_limits(form);
        Ok(me)
    }

    fn problem(p: &Csc, a: &Csc, nv: usize, settings: &OsqpSettings) -> Result<Problem, LawError> {
        let rows = a.rows;
        // ADMM stalls near 1e-8 on the rate and output rows (measured on the quadrotor: 20 000
        // iterations); it stops at 1e-6 here and the row polish makes the answer exact.
        let settings = OsqpSettings {
            eps_abs: settings.eps_abs.max(GENERAL_EPS),
            eps_rel: settings.eps_rel.max(GENERAL_EPS),
            ..settings.clone()
        };
        Problem::new(
            borrowed(p),
            &vec![0.0; nv],
            borrowed(a),
            &vec![-OSQP_INF; rows],
            &vec![OSQP_INF; rows],
            &settings.solver_settings()?,
        )
        .map_err(|e| solver_error(format!("setup failed: {e}")))
    }

    fn fill_limits(&mut self, form: &GeneralForm) {
        let clamp = |v: f64| v.clamp(-OSQP_INF, OSQP_INF);
        for (o, v) in self.l.iter_mut().zip(form.lo.iter().chain(&form.glo)) {
            *o = clamp(*v);
        }
        for (o, v) in self.u.iter_mut().zip(form.hi.iter().chain(&form.ghi)) {
            *o = clamp(*v);
        }
    }

    /// New `P` and `G` (a schedule rebuild): same patterns updated in place, else a new problem.
    fn refresh(&mut self, form: &GeneralForm, settings: &OsqpSettings) -> Result<bool, LawError> {
        let mut pv = std::mem::take(&mut self.p_pattern.nzval);
        let p_same = self.p_pattern.values_from_dense(&form.p, &mut pv);
        self.p_pattern.nzval = pv;
        let stacked = Self::stacked(form);
        let mut av = std::mem::take(&mut self.a_pattern.nzval);
        let a_same = self.a_pattern.values_from_dense(&stacked, &mut av);
        self.a_pattern.nzval = av;
        if p_same && a_same {
            self.problem.update_P(borrowed(&self.p_pattern));
            self.problem.update_A(borrowed(&self.a_pattern));
            return Ok(false);
        }
        self.p_pattern = Csc::from_dense(&form.p, true);
        self.a_pattern = Csc::from_dense(&stacked, false);
        self.problem = Self::problem(&self.p_pattern, &self.a_pattern, form.nvars(), settings)?;
        self.have_previous = false;
        Ok(true)
    }
}

impl QpBackend for OsqpBackend {
    fn refresh_general(&mut self, form: &GeneralForm) -> Result<(), LawError> {
        if let Some(g) = self.general.as_mut() {
            if g.refresh(form, &self.settings)? {
                self.recreated += 1;
            }
        }
        Ok(())
    }

    fn solve_general(
        &mut self,
        form: &mut GeneralForm,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError> {
        if self.general.is_none() {
            self.general = Some(GeneralOsqp::new(form, &self.settings)?);
        }
        let Some(g) = self.general.as_mut() else {
            return Err(solver_error("no solver".into()));
        };
        g.fill_limits(form);
        if self.settings.warm_start && g.have_previous {
            let nv = form.nvars();
            for (i, src) in g.shift.iter().enumerate() {
                if i < nv {
                    g.x_warm[i] = g.x_last[*src];
                }
                g.y_warm[i] = if *src != i || i >= nv {
                    g.y_last[*src]
                } else {
                    0.0
                };
            }
            if g.x_warm.iter().chain(&g.y_warm).all(|x| x.is_finite()) {
                g.problem.warm_start(&g.x_warm, &g.y_warm);
            }
        }
        g.problem.update_lin_cost(&form.c);
        g.problem.update_bounds(&g.l, &g.u);
        let status = g.problem.solve();
        let iterations = status.iter();
        self.solver_time_s = (status.solve_time() + status.polish_time()).as_secs_f64();
        self.solver_status = status_name(&status);
        // an iterate stopped by the iteration limit is kept only if its polish is exact
        let (solution, must_polish) = match &status {
            Status::Solved(s) | Status::SolvedInaccurate(s) => (Some(s.clone()), false),
            Status::MaxIterationsReached(s) => (Some(s.clone()), true),
            _ => (None, false),
        };
        let Some(s) = solution.filter(|s| s.x().iter().chain(s.y()).all(|x| x.is_finite())) else {
            return Ok(Answer::Unusable { iterations });
        };
        v.copy_from_slice(s.x());
        lambda.copy_from_slice(s.y());
        // exact answer on the active set the multipliers show
        // a row is taken as active where its multiplier has a sign and the iterate is close
        // to that limit
        let ymax = s.y().iter().fold(0f64, |a, y| a.max(y.abs()));
        let nv = form.nvars();
        let gx = &form.g * nalgebra::DVector::from_column_slice(s.x());
        let side = g.polisher.side_mut();
        for (i, (sd, y)) in side.iter_mut().zip(s.y()).enumerate() {
            let (x, l, h) = if i < nv {
                (s.x()[i], form.lo[i], form.hi[i])
            } else {
                (gx[i - nv], form.glo[i - nv], form.ghi[i - nv])
            };
            let near = |b: f64| (x - b).abs() <= 1e-5 * b.abs().max(1.0);
            *sd = if *y > 1e-9 * ymax.max(1.0) && near(h) {
                1
            } else if *y < -1e-9 * ymax.max(1.0) && near(l) {
                -1
            } else {
                0
            };
        }
        if g.polisher.polish(
            &form.p, &form.c, &form.lo, &form.hi, &form.g, &form.glo, &form.ghi, 4,
        ) {
            v.copy_from_slice(g.polisher.solution());
            lambda.copy_from_slice(g.polisher.multipliers());
            Ok(Answer::Solved {
                status: StepStatus::Optimal,
                iterations,
            })
        } else if must_polish {
            Ok(Answer::Unusable { iterations })
        } else {
            // solved to the loosened tolerance only: reduced accuracy
            Ok(Answer::Solved {
                status: StepStatus::MaxIterations,
                iterations,
            })
        }
    }

    fn refresh_hessian(&mut self, qp: &ConstrainedQp) -> Result<(), LawError> {
        let p = qp.solver_hessian(self.settings.formulation);
        let mut values = std::mem::take(&mut self.p_pattern.nzval);
        let same = self.p_pattern.values_from_dense(&p, &mut values);
        self.p_pattern.nzval = values;
        if same {
            self.problem.update_P(borrowed(&self.p_pattern));
            return Ok(());
        }
        self.p_pattern = Csc::from_dense(&p, true);
        self.problem = Self::build_problem(qp, &self.settings, &self.p_pattern)?;
        self.have_previous = false;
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
        if self.settings.warm_start && self.have_previous {
            self.warm_start(qp, data.u_prev)?;
        }
        self.problem.update_lin_cost(data.q);
        self.problem.update_bounds(data.lo, data.hi);
        let status = self.problem.solve();
        let iterations = status.iter();
        self.solver_time_s = (status.solve_time() + status.polish_time()).as_secs_f64();
        self.solver_status = status_name(&status);
        let (step_status, solution) = match &status {
            Status::Solved(s) => (StepStatus::Optimal, Some(s.clone())),
            Status::SolvedInaccurate(s) => (StepStatus::MaxIterations, Some(s.clone())),
            _ => (StepStatus::Fallback, None),
        };
        // (`polish_status()` of osqp 1.0.1 panics on OSQP's "no active set" code: unused)
        match solution.filter(|s| s.x().iter().chain(s.y()).all(|v| v.is_finite())) {
            Some(s) => {
                v.copy_from_slice(s.x());
                lambda.copy_from_slice(s.y());
                Ok(Answer::Solved {
                    status: step_status,
                    iterations,
                })
            }
            None => Ok(Answer::Unusable { iterations }),
        }
    }

    /// Keep the planned sequence and multipliers for the next warm start.
    fn finished(&mut self, inputs: &[f64], multipliers: &[f64]) {
        if let Some(g) = self.general.as_mut() {
            if inputs.len() == g.x_last.len() && multipliers.len() == g.y_last.len() {
                g.x_last.copy_from_slice(inputs);
                g.y_last.copy_from_slice(multipliers);
                g.have_previous = true;
                return;
            }
        }
        if inputs.len() != self.prev_inputs.len() || multipliers.len() != self.y_last.len() {
            // the general form's first answer (before its solver exists): nothing to keep
            return;
        }
        self.prev_inputs.copy_from_slice(inputs);
        self.y_last.copy_from_slice(multipliers);
        self.have_previous = true;
    }

    fn aborted(&mut self) {
        self.have_previous = false;
        if let Some(g) = self.general.as_mut() {
            g.have_previous = false;
        }
    }

    fn solver_time_us(&self) -> f64 {
        self.solver_time_s * 1e6
    }

    fn solver_status(&self) -> Option<String> {
        Some(self.solver_status.to_string())
    }
}

impl OsqpLaw {
    /// Build the law: OSQP is set up (and its KKT matrix factored) once here and kept.
    pub fn new(qp: ConstrainedQp, settings: OsqpSettings) -> Result<Self, LawError> {
        let backend = OsqpBackend::new(&qp, settings)?;
        let mut driver =
            QpDriver::new(qp, backend.settings.formulation, backend.settings.shortcut)?;
        driver.split = backend.settings.split;
        Ok(Self { driver, backend })
    }

    /// The settings.
    pub fn settings(&self) -> &OsqpSettings {
        &self.backend.settings
    }

    /// How often the solver had to be re-created (pattern change after a schedule rebuild).
    pub fn recreated(&self) -> usize {
        self.backend.recreated
    }
}

super::driver::qp_law!(OsqpLaw, "osqp");
