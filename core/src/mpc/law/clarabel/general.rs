//! Clarabel on the general form of a step with rate or output limits (docs/method.md §16): the
//! cone rows of the finite limits, the kept solver updated in place, the warm active set and the
//! polish by the [`RowPolisher`].

use super::super::driver::Answer;
use super::super::StepStatus;
use super::{setup_time_s, solver_error, to_clarabel, ClarabelSettings, WARM_PASSES};
use crate::lti::Mat;
use crate::mpc::{Csc, GeneralForm, LawError, RowPolisher};
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// Clarabel's tolerances on the general form (rate or output limits).
const GENERAL_TOL: f64 = 1e-10;
/// Clarabel's iteration limit on the general form.
const GENERAL_MAX_ITER: u32 = 100;
/// Passes of the polish of an interior-point answer (each one pair of factorisations).
const POLISH_PASSES: usize = 12;

/// What a step on the general form did, for the law's record.
pub(super) struct Outcome {
    /// The answer (written into `v`, `lambda` when solved).
    pub answer: Answer,
    /// Answered by the warm active set (Clarabel not called).
    pub warm_hit: bool,
    /// The answer is an exact active-set polish.
    pub polished: bool,
    /// 1 when the solver had to be re-created after a schedule rebuild.
    pub recreated: usize,
    /// Clarabel's status and own time (s) when it was called.
    pub solver: Option<(SolverStatus, f64)>,
}

/// Clarabel on the general form of a QP with rate or output limits: the rows with a finite
/// limit on a side, each as one non-negative cone row (`a·v ≤ hi` or `−a·v ≤ −lo`); the solver
/// is re-created when that set of rows changes (a per-step override), `P` and the cone rows are
/// overwritten in place after a schedule rebuild, and the warm active-set stage and the polish
/// use the [`RowPolisher`].
pub(super) struct GeneralClarabel {
    solver: Option<DefaultSolver<f64>>,
    /// `P` (upper) and the cone rows `A` the solver was built with, for in-place updates.
    p_csc: Csc,
    a_csc: Csc,
    /// `P` and `G` changed since the solver got its data (a schedule rebuild).
    pub(super) stale: bool,
    /// `(row of [box; general], +1 upper / −1 lower)` of each cone row of the solver.
    pattern: Vec<(usize, i8)>,
    next_pattern: Vec<(usize, i8)>,
    polisher: RowPolisher,
    pub(super) prev_side: Vec<i8>,
    shift: Vec<usize>,
    q: Vec<f64>,
    b: Vec<f64>,
    setup_time_s: f64,
}

impl GeneralClarabel {
    pub(super) fn new(form: &GeneralForm) -> Self {
        let (nv, ng) = (form.nvars(), form.ngeneral());
        Self {
            solver: None,
            p_csc: Csc::from_dense(&Mat::zeros(0, 0), true),
            a_csc: Csc::from_dense(&Mat::zeros(0, 0), false),
            stale: false,
            pattern: Vec::new(),
            next_pattern: Vec::new(),
            polisher: RowPolisher::new(nv, ng),
            prev_side: vec![0; nv + ng],
            shift: form.shift_map(),
            q: vec![0.0; nv],
            b: Vec::new(),
            setup_time_s: 0.0,
        }
    }

    /// The cone rows of this step's finite limits.
    fn rows_of(form: &GeneralForm, out: &mut Vec<(usize, i8)>) {
        out.clear();
        let nv = form.nvars();
        for i in 0..nv + form.ngeneral() {
            let (l, h) = if i < nv {
                (form.lo[i], form.hi[i])
            } else {
                (form.glo[i - nv], form.ghi[i - nv])
            };
            if h.is_finite() {
                out.push((i, 1));
            }
            if l.is_finite() {
                out.push((i, -1));
            }
        }
    }

    /// The cone rows `[±a_row]` of the pattern as a dense matrix (rows × n_v).
    fn cone_rows(&self, form: &GeneralForm) -> Mat {
        let nv = form.nvars();
        Mat::from_fn(self.pattern.len(), nv, |k, j| {
            let (row, side) = self.pattern[k];
            let a = if row < nv {
                if row == j {
                    1.0
                } else {
                    0.0
                }
            } else {
                form.g[(row - nv, j)]
            };
            side as f64 * a
        })
    }

    /// After a schedule rebuild: `P` and `A` overwritten in the kept solver when their patterns
    /// hold (the cone rows' values written straight into the stored pattern, no dense copy);
    /// false when the solver must be re-created.
    fn update_values(&mut self, form: &GeneralForm) -> bool {
        let mut pv = std::mem::take(&mut self.p_csc.nzval);
        let p_ok = self.p_csc.values_from_dense(&form.p, &mut pv);
        self.p_csc.nzval = pv;
        let a_ok = self.cone_values_into_pattern(form);
        let Some(solver) = self.solver.as_mut() else {
            return false;
        };
        p_ok && a_ok
            && solver.update_P(&self.p_csc.nzval).is_ok()
            && solver.update_A(&self.a_csc.nzval).is_ok()
    }

    /// The cone rows' values at the stored pattern of `a_csc`; false if a non-zero falls outside it.
    fn cone_values_into_pattern(&mut self, form: &GeneralForm) -> bool {
        let nv = form.nvars();
        let a = &mut self.a_csc;
        if a.cols != nv || a.rows != self.pattern.len() {
            return false;
        }
        for j in 0..nv {
            let (mut p, e) = (a.colptr[j], a.colptr[j + 1]);
            for (k, &(row, side)) in self.pattern.iter().enumerate() {
                let v = if row < nv {
                    f64::from(u8::from(row == j))
                } else {
                    form.g[(row - nv, j)]
                };
                if p < e && a.rowval[p] == k {
                    a.nzval[p] = side as f64 * v;
                    p += 1;
                } else if v != 0.0 {
                    return false;
                }
            }
        }
        true
    }

    fn build(&mut self, form: &GeneralForm, settings: &ClarabelSettings) -> Result<(), LawError> {
        let nv = form.nvars();
        self.p_csc = Csc::from_dense(&form.p, true);
        self.a_csc = Csc::from_dense(&self.cone_rows(form), false);
        let p = to_clarabel(&self.p_csc);
        let rows = self.pattern.len();
        let a = to_clarabel(&self.a_csc);
        self.b = vec![0.0; rows];
        let cones = [SupportedConeT::NonnegativeConeT(rows)];
        // the rate and output rows make the optimum degenerate (many weakly active rows) and
        // ill-conditioned, so the polish often cannot identify the active set: the interior
        // point answer itself must be accurate (at 1e-8 it is 1e-5 off in u on the quadrotor)
        let tight = ClarabelSettings {
            tol_gap_abs: settings.tol_gap_abs.min(GENERAL_TOL),
            tol_gap_rel: settings.tol_gap_rel.min(GENERAL_TOL),
            tol_feas: settings.tol_feas.min(GENERAL_TOL),
            max_iter: settings.max_iter.max(GENERAL_MAX_ITER),
            ..settings.clone()
        };
        let solver = DefaultSolver::new(
            &p,
            &vec![0.0; nv],
            &a,
            &self.b,
            &cones,
            tight.solver_settings()?,
        )
        .map_err(|e| solver_error(format!("setup failed: {e}")))?;
        self.setup_time_s = setup_time_s(&solver);
        self.solver = Some(solver);
        Ok(())
    }

    /// The warm active-set stage: the last answer's active rows shifted one step ahead.
    fn warm(&mut self, form: &GeneralForm, passes: usize) -> bool {
        let side = self.polisher.side_mut();
        for (s, src) in side.iter_mut().zip(&self.shift) {
            *s = self.prev_side[*src];
        }
        self.polisher.polish(
            &form.p, &form.c, &form.lo, &form.hi, &form.g, &form.glo, &form.ghi, passes,
        )
    }

    /// One step on the general form (its per-step data filled): the warm active set, else
    /// Clarabel and the polish of its answer; `v` and the signed multipliers `lambda` of
    /// `[box; general]` rows written when the answer is usable.
    pub(super) fn solve(
        &mut self,
        form: &GeneralForm,
        settings: &ClarabelSettings,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Outcome, LawError> {
        let mut out = Outcome {
            answer: Answer::Unusable { iterations: 0 },
            warm_hit: false,
            polished: false,
            recreated: 0,
            solver: None,
        };
        // all passes every time: on these degenerate problems a single pass rarely lands
        // (measured on the aggressive quadrotor run: 28 of 343 QP steps with the one-pass policy
        // of the box form, 63 with four passes)
        if settings.warm_active_set && self.warm(form, WARM_PASSES) {
            v.copy_from_slice(self.polisher.solution());
            lambda.copy_from_slice(self.polisher.multipliers());
            self.prev_side.copy_from_slice(self.polisher.side());
            out.warm_hit = true;
            out.polished = true;
            out.answer = Answer::Solved {
                status: StepStatus::Optimal,
                iterations: 0,
            };
            return Ok(out);
        }
        Self::rows_of(form, &mut self.next_pattern);
        if self.solver.is_none() || self.next_pattern != self.pattern {
            std::mem::swap(&mut self.pattern, &mut self.next_pattern);
            self.build(form, settings)?;
        } else if self.stale && !self.update_values(form) {
            self.build(form, settings)?;
            out.recreated = 1;
        }
        self.stale = false;
        let nv = form.nvars();
        for (k, &(row, side)) in self.pattern.iter().enumerate() {
            let (l, h) = if row < nv {
                (form.lo[row], form.hi[row])
            } else {
                (form.glo[row - nv], form.ghi[row - nv])
            };
            self.b[k] = if side > 0 { h } else { -l };
        }
        self.q.copy_from_slice(&form.c);
        let Some(solver) = self.solver.as_mut() else {
            return Err(solver_error("no solver".into()));
        };
        solver
            .update_q(&self.q)
            .map_err(|e| solver_error(format!("q update failed: {e}")))?;
        solver
            .update_b(&self.b)
            .map_err(|e| solver_error(format!("b update failed: {e}")))?;
        solver.solve();
        let sol = &solver.solution;
        out.solver = Some((
            sol.status,
            (solver.info.solve_time - self.setup_time_s).max(0.0),
        ));
        let iterations = sol.iterations;
        let usable = sol.x.iter().chain(&sol.z).all(|x| x.is_finite());
        let mut status = match sol.status {
            SolverStatus::Solved if usable => StepStatus::Optimal,
            SolverStatus::AlmostSolved if usable => StepStatus::MaxIterations,
            _ => {
                out.answer = Answer::Unusable { iterations };
                return Ok(out);
            }
        };
        // the active rows of the interior-point answer: dual above slack
        let side = self.polisher.side_mut();
        side.iter_mut().for_each(|s| *s = 0);
        for (k, &(row, sd)) in self.pattern.iter().enumerate() {
            if sol.z[k] > sol.s[k] {
                side[row] = sd;
            }
        }
        let polish = |pol: &mut RowPolisher| {
            pol.polish(
                &form.p,
                &form.c,
                &form.lo,
                &form.hi,
                &form.g,
                &form.glo,
                &form.ghi,
                POLISH_PASSES,
            )
        };
        let mut exact = settings.polish && polish(&mut self.polisher);
        if settings.polish && !exact {
            // second guess: rows whose slack is at round-off with a positive dual
            let zmax = sol.z.iter().fold(0f64, |a, z| a.max(z.abs())).max(1.0);
            let side = self.polisher.side_mut();
            side.iter_mut().for_each(|s| *s = 0);
            for (k, &(row, sd)) in self.pattern.iter().enumerate() {
                let b = self.b[k].abs().max(1.0);
                if sol.z[k] > 1e-9 * zmax && sol.s[k] <= 1e-6 * b {
                    side[row] = sd;
                }
            }
            exact = polish(&mut self.polisher);
        }
        if exact {
            out.polished = true;
            status = StepStatus::Optimal;
            v.copy_from_slice(self.polisher.solution());
            lambda.copy_from_slice(self.polisher.multipliers());
            self.prev_side.copy_from_slice(self.polisher.side());
        } else {
            v.copy_from_slice(&sol.x);
            lambda.iter_mut().for_each(|l| *l = 0.0);
            self.prev_side.iter_mut().for_each(|s| *s = 0);
            for (k, &(row, sd)) in self.pattern.iter().enumerate() {
                lambda[row] += sd as f64 * sol.z[k];
                if sol.z[k] > sol.s[k] {
                    self.prev_side[row] = sd;
                }
            }
        }
        out.answer = Answer::Solved { status, iterations };
        Ok(out)
    }
}
