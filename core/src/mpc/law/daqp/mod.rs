//! The constrained law by DAQP, the dual active-set solver of Arnström, Bemporad and Axehill
//! (IEEE TAC 2022), built from its vendored C sources (`third_party/daqp`). The workspace is set up
//! once per law and kept: each step hands it the new linear term and limits, and starts it from
//! the previous step's final working set shifted one step ahead (the receding horizon: block `i`
//! takes block `i + 1`'s constraint states, the last block repeats), which DAQP turns into its
//! initial working set. A schedule rebuild hands it the new Hessian (DAQP refactorises it).
//!
//! Forms: with the input box alone in the [`QpVariables::Inputs`] form (and always for the
//! regulator) the bounds are DAQP *simple bounds* on the variables; the tracking
//! [`QpVariables::Decision`] form gives DAQP the rows `lo ≤ T ΔU ≤ hi` as general rows. With rate
//! or output limits DAQP solves the [`GeneralForm`] as it is: its box rows (inputs, slacks ≥ 0) as
//! simple bounds, the rate and output rows as general rows, each softened output side by its
//! explicit slack variable (docs/method.md §16).
//!
//! As for the other backends: the exact unconstrained shortcut first, DAQP's exit flag mapped to
//! [`StepStatus`] (`Optimal`/`SoftOptimal` → `Optimal`; `OptimalInexact` — a hard limit violated
//! above `primal_tol` by rounding — → `MaxIterations`, clipped; anything else → the flagged clipped
//! fallback). A hot-started solve that fails is retried once from an empty working set.

mod ffi;

use super::driver::{Answer, QpBackend, QpDriver, SolverQp};
use super::StepStatus;
use crate::lti::Mat;
use crate::mpc::{ConstrainedQp, GeneralForm, LawError, QpVariables};
use ffi::Daqp;
use serde::{Deserialize, Serialize};
use std::os::raw::c_int;
use std::time::Instant;

/// Settings of the DAQP law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaqpSettings {
    /// How the QP is handed to DAQP (box rows as simple bounds in the `Inputs` form).
    pub formulation: QpVariables,
    /// Take the exact unconstrained shortcut when it is feasible.
    pub shortcut: bool,
    /// Solve a scheduled box QP by input, from the nominal Hessian's per-input split, without a
    /// rebuild when the Hessian splits (docs/method.md §9.2); a step it cannot certify takes
    /// this solver. Off: every scheduled step rebuilds and calls this solver.
    #[serde(default = "crate::mpc::law::default_true")]
    pub split: bool,
    /// Start each solve from the previous step's final working set shifted one step ahead
    /// (off: every solve starts from an empty working set).
    pub hot_start: bool,
    /// DAQP's primal feasibility tolerance (a limit violated by less is not added).
    pub primal_tol: f64,
    /// DAQP's dual feasibility tolerance.
    pub dual_tol: f64,
    /// DAQP's iteration limit (working-set changes).
    pub iter_limit: u32,
}

impl Default for DaqpSettings {
    /// The `Inputs` form, hot-started, `primal_tol` 1e-9 (the answer meets every hard limit to
    /// 1e-9), DAQP's default `dual_tol` 1e-12, 1000 iterations.
    fn default() -> Self {
        Self {
            formulation: QpVariables::Inputs,
            shortcut: true,
            split: true,
            hot_start: true,
            primal_tol: 1e-9,
            dual_tol: 1e-12,
            iter_limit: 1000,
        }
    }
}

impl DaqpSettings {
    /// Checked: tolerances finite and positive, at least one iteration.
    fn check(&self) -> Result<(), LawError> {
        for (what, v) in [("primal_tol", self.primal_tol), ("dual_tol", self.dual_tol)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LawError::Settings(format!(
                    "DAQP {what} must be finite and positive, got {v}"
                )));
            }
        }
        if self.iter_limit == 0 {
            return Err(LawError::Settings(
                "DAQP iter_limit must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

fn solver_error(message: String) -> LawError {
    LawError::Solver {
        solver: "DAQP",
        message,
    }
}

/// One kept DAQP workspace with the working set of its last answer.
#[derive(Debug)]
struct Kept {
    daqp: Daqp,
    /// Final constraint states of the last answer (`+1` upper, `−1` lower, `0` inactive); all
    /// inactive after the shortcut or a fallback.
    prev_side: Vec<i8>,
    /// The start of the next solve (the shifted `prev_side`).
    start: Vec<i8>,
    /// For each constraint, the constraint of the last step that plays its part now.
    shift: Vec<usize>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Kept {
    fn new(daqp: Daqp, shift: Vec<usize>) -> Self {
        let m = daqp.m();
        Self {
            daqp,
            prev_side: vec![0; m],
            start: vec![0; m],
            shift,
            lo: vec![0.0; m],
            hi: vec![0.0; m],
        }
    }

    /// Solve with `f` and the limits in `lo`/`hi` (already filled), hot-started if asked, a
    /// failed hot start retried from an empty working set.
    fn solve(
        &mut self,
        f: &[f64],
        hot: bool,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<(c_int, u32), LawError> {
        let warm = hot && self.prev_side.iter().any(|&s| s != 0);
        for (s, &src) in self.start.iter_mut().zip(&self.shift) {
            *s = if hot { self.prev_side[src] } else { 0 };
        }
        self.daqp.set_start(&self.start);
        let (mut flag, mut iterations) = self
            .daqp
            .solve(f, &self.lo, &self.hi, v, lambda)
            .map_err(solver_error)?;
        if warm && flag <= 0 {
            self.start.iter_mut().for_each(|s| *s = 0);
            self.daqp.set_start(&self.start);
            let (f2, it2) = self
                .daqp
                .solve(f, &self.lo, &self.hi, v, lambda)
                .map_err(solver_error)?;
            flag = f2;
            iterations += it2;
        }
        Ok((flag, iterations))
    }
}

/// The receding-horizon shift of `rows` constraints in blocks of `m` (block `i` takes block
/// `i + 1`, the last block repeats).
fn block_shift(rows: usize, m: usize) -> Vec<usize> {
    (0..rows)
        .map(|i| if i + m < rows { i + m } else { i })
        .collect()
}

/// The kept DAQP workspaces (input box form; general form if the QP has rate or output limits).
#[derive(Debug)]
struct DaqpBackend {
    settings: DaqpSettings,
    boxed: Kept,
    general: Option<Kept>,
    general_stale: bool,
    answered: bool,
    last_flag: Option<c_int>,
    solver_time_s: f64,
}

impl DaqpBackend {
    fn new(qp: &ConstrainedQp, settings: DaqpSettings) -> Result<Self, LawError> {
        settings.check()?;
        let f = settings.formulation;
        let h = qp.solver_hessian(f);
        let n = qp.ndecision();
        let daqp = if qp.is_box(f) {
            Daqp::new(
                &h,
                n,
                &Mat::zeros(0, n),
                settings.primal_tol,
                settings.dual_tol,
                settings.iter_limit,
            )
        } else {
            let a = qp.solver_constraints(f);
            let mut dense = Mat::zeros(a.rows, a.cols);
            for j in 0..a.cols {
                for p in a.colptr[j]..a.colptr[j + 1] {
                    dense[(a.rowval[p], j)] = a.nzval[p];
                }
            }
            Daqp::new(
                &h,
                0,
                &dense,
                settings.primal_tol,
                settings.dual_tol,
                settings.iter_limit,
            )
        }
        .map_err(solver_error)?;
        let shift = block_shift(daqp.m(), qp.ninputs());
        Ok(Self {
            boxed: Kept::new(daqp, shift),
            general: None,
            general_stale: false,
            answered: false,
            last_flag: None,
            solver_time_s: 0.0,
            settings,
        })
    }

    /// DAQP's exit flag as an [`Answer`], recording the working set of a usable one.
    fn answer(&mut self, general: bool, flag: c_int, iterations: u32) -> Answer {
        self.last_flag = Some(flag);
        let status = match flag {
            ffi::EXIT_OPTIMAL | ffi::EXIT_SOFT_OPTIMAL => StepStatus::Optimal,
            ffi::EXIT_OPTIMAL_INEXACT => StepStatus::MaxIterations,
            _ => return Answer::Unusable { iterations },
        };
        let kept = if general {
            self.general.as_mut()
        } else {
            Some(&mut self.boxed)
        };
        if let Some(k) = kept {
            k.daqp.final_sides(&mut k.prev_side);
        }
        self.answered = true;
        Answer::Solved { status, iterations }
    }

    fn forget(&mut self) {
        self.boxed.prev_side.iter_mut().for_each(|s| *s = 0);
        if let Some(g) = self.general.as_mut() {
            g.prev_side.iter_mut().for_each(|s| *s = 0);
        }
        self.answered = false;
    }
}

impl QpBackend for DaqpBackend {
    fn refresh_hessian(&mut self, qp: &ConstrainedQp) -> Result<(), LawError> {
        self.boxed
            .daqp
            .set_hessian(&qp.solver_hessian(self.settings.formulation));
        Ok(())
    }

    fn solve(
        &mut self,
        qp: &ConstrainedQp,
        data: &SolverQp<'_>,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError> {
        let _ = qp;
        self.answered = false;
        self.boxed.lo.copy_from_slice(data.lo);
        self.boxed.hi.copy_from_slice(data.hi);
        let start = Instant::now();
        let (flag, iterations) = self
            .boxed
            .solve(data.q, self.settings.hot_start, v, lambda)?;
        self.solver_time_s = start.elapsed().as_secs_f64();
        let usable = v.iter().chain(lambda.iter()).all(|x| x.is_finite());
        if !usable {
            self.last_flag = Some(flag);
            return Ok(Answer::Unusable { iterations });
        }
        Ok(self.answer(false, flag, iterations))
    }

    fn refresh_general(&mut self, form: &GeneralForm) -> Result<(), LawError> {
        let _ = form;
        self.general_stale = true;
        Ok(())
    }

    fn solve_general(
        &mut self,
        form: &mut GeneralForm,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError> {
        self.answered = false;
        let s = &self.settings;
        match self.general.as_mut() {
            None => {
                let daqp = Daqp::new(
                    &form.p,
                    form.nvars(),
                    &form.g,
                    s.primal_tol,
                    s.dual_tol,
                    s.iter_limit,
                )
                .map_err(solver_error)?;
                self.general = Some(Kept::new(daqp, form.shift_map()));
            }
            Some(g) if self.general_stale => {
                g.daqp.set_hessian(&form.p);
                g.daqp.set_rows(&form.g);
            }
            Some(_) => {}
        }
        self.general_stale = false;
        let hot = self.settings.hot_start;
        let Some(g) = self.general.as_mut() else {
            return Err(solver_error("no general-form workspace".into()));
        };
        let nv = form.nvars();
        g.lo[..nv].copy_from_slice(&form.lo);
        g.lo[nv..].copy_from_slice(&form.glo);
        g.hi[..nv].copy_from_slice(&form.hi);
        g.hi[nv..].copy_from_slice(&form.ghi);
        let start = Instant::now();
        let (flag, iterations) = g.solve(&form.c, hot, v, lambda)?;
        self.solver_time_s = start.elapsed().as_secs_f64();
        if !v.iter().chain(lambda.iter()).all(|x| x.is_finite()) {
            self.last_flag = Some(flag);
            return Ok(Answer::Unusable { iterations });
        }
        Ok(self.answer(true, flag, iterations))
    }

    fn finished(&mut self, _inputs: &[f64], _multipliers: &[f64]) {
        if !self.answered {
            // the shortcut (nothing active) or a fallback
            self.forget();
        }
        self.answered = false;
    }

    fn aborted(&mut self) {
        self.forget();
    }

    fn solver_time_us(&self) -> f64 {
        self.solver_time_s * 1e6
    }

    fn solver_status(&self) -> Option<String> {
        self.last_flag.map(|f| ffi::exit_name(f).to_string())
    }
}

/// The constrained MPC law solved by DAQP, with the exact unconstrained shortcut and the clipped
/// least-squares fallback (see the module documentation).
#[derive(Debug)]
pub struct DaqpLaw {
    driver: QpDriver,
    backend: DaqpBackend,
}

impl DaqpLaw {
    /// Build the law: DAQP is set up once here (H factorised, the rows formed) and kept.
    pub fn new(qp: ConstrainedQp, settings: DaqpSettings) -> Result<Self, LawError> {
        let backend = DaqpBackend::new(&qp, settings)?;
        let mut driver =
            QpDriver::new(qp, backend.settings.formulation, backend.settings.shortcut)?;
        driver.split = backend.settings.split;
        Ok(Self { driver, backend })
    }

    /// The settings.
    pub fn settings(&self) -> &DaqpSettings {
        &self.backend.settings
    }

    /// DAQP's exit flag name of the last solver call (None if it was never called).
    pub fn solver_status(&self) -> Option<String> {
        self.backend.solver_status()
    }
}

super::driver::qp_law!(DaqpLaw, "daqp");
