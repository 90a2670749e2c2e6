//! The step skeleton shared by the QP laws: check the inputs, apply the gain schedule, form the
//! linear term, take the exact unconstrained shortcut when it is feasible, hand the solver-form
//! QP to a [`QpBackend`], map its answer back to the condensed decision and the inputs, and fall
//! back to the clipped least-squares input when there is no usable answer.

use super::{clipped_fallback, elapsed_us, LastSolve, StepInfo, StepStatus};
use crate::mpc::rows::clip_first_move;
use crate::mpc::split_qp::{GeneralLimits, SplitQpWork, SplitRows};
use crate::mpc::{ConstrainedQp, GeneralForm, LawError, QpVariables};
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

    /// The general form of a QP with rate or output limits changed its `P` or `G` (a schedule
    /// rebuild): update the solver.
    fn refresh_general(&mut self, form: &GeneralForm) -> Result<(), LawError>;

    /// Solve the general form (its per-step data filled); on success write `v` (`N·m + n_s`)
    /// and the signed multipliers of `[box; general]` rows into `lambda`.
    fn solve_general(
        &mut self,
        form: &mut GeneralForm,
        v: &mut [f64],
        lambda: &mut [f64],
    ) -> Result<Answer, LawError>;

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

/// The [`Law`](super::Law) of a QP law that is a [`QpDriver`] (`driver`) with a [`QpBackend`]
/// (`backend`): the same delegation for every backend.
macro_rules! qp_law {
    ($law:ty, $name:literal) => {
        impl $law {
            /// The last full decision (`U` or `ΔU`): the solver's answer, the unconstrained
            /// optimum (shortcut), or the unconstrained optimum after a fallback.
            pub fn decision(&self) -> &[f64] {
                &self.driver.decision
            }

            /// The last input sequence `u(0..N−1) = T U + S u_prev` (N·m, before clipping).
            pub fn inputs(&self) -> &[f64] {
                &self.driver.inputs
            }

            /// Signed multipliers of the rows of the last step (`> 0` upper, `< 0` lower; zero
            /// after the shortcut or a fallback).
            pub fn multipliers(&self) -> &[f64] {
                &self.driver.lambda
            }
        }

        impl $crate::mpc::Law for $law {
            fn name(&self) -> &'static str {
                $name
            }

            fn qp(&self) -> &$crate::mpc::ConstrainedQp {
                &self.driver.qp
            }

            fn set_step_limits(
                &mut self,
                limits: Option<&$crate::mpc::LimitsOverride>,
            ) -> Result<(), $crate::mpc::LawError> {
                self.driver.qp.set_step_limits(limits)
            }

            fn last_solve(&self) -> Option<$crate::mpc::LastSolve<'_>> {
                self.driver.last_solve(&self.backend)
            }

            fn step(
                &mut self,
                x: &[f64],
                u_prev: &[f64],
                reference: &[f64],
                u_out: &mut [f64],
            ) -> Result<$crate::mpc::StepInfo, $crate::mpc::LawError> {
                self.driver
                    .step(&mut self.backend, x, u_prev, reference, u_out)
            }
        }
    };
}
pub(crate) use qp_law;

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
    split_answer: bool,
    /// The general form, when the QP has rate or output limits.
    pub general: Option<GeneralForm>,
    /// The general form's variables of the last answer.
    gv: Vec<f64>,
    /// Solve a scheduled box QP by input without a rebuild when the Hessian splits (§9.2).
    pub split: bool,
    split_work: Option<SplitQpWork>,
    /// The linear term of a split answer, formed when the record asks for it.
    split_q: std::cell::OnceCell<Vec<f64>>,
    /// The general form's rows by input, when its QP splits (docs/method.md §9.3).
    split_rows: Option<SplitRows>,
    /// The general rows' values of a split answer (for the step's report).
    rowvals: Vec<f64>,
}

impl QpDriver {
    /// Buffers for `qp`; with rate or output limits also its general form (which needs the
    /// `Inputs` formulation for the tracking form).
    pub fn new(
        qp: ConstrainedQp,
        formulation: QpVariables,
        shortcut: bool,
    ) -> Result<Self, LawError> {
        let n = qp.ndecision();
        let general = if qp.limits().has_rows() {
            if qp.is_tracking() && formulation == QpVariables::Decision {
                return Err(LawError::Settings(
                    "rate and output limits need the Inputs formulation".into(),
                ));
            }
            Some(GeneralForm::new(&qp)?)
        } else {
            None
        };
        let (nv, nrows) = general
            .as_ref()
            .map_or((n, n), |g| (g.nvars(), g.nvars() + g.ngeneral()));
        let rowvals = vec![0.0; general.as_ref().map_or(0, |g| g.ngeneral())];
        let split_rows = match (&general, qp.input_split()) {
            (Some(g), Some(split)) => g.split_rows(split),
            _ => None,
        };
        Ok(Self {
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
            lambda: vec![0.0; nrows],
            stepped: false,
            solver_called: false,
            warm_answer: false,
            split_answer: false,
            general,
            gv: vec![0.0; nv],
            split: true,
            split_work: None,
            split_q: std::cell::OnceCell::new(),
            split_rows,
            rowvals,
        })
    }

    /// Whether the solver was called in the last step.
    pub fn solver_called(&self) -> bool {
        self.solver_called
    }

    /// The linear term `q` of the last step's condensed QP (a split answer forms it here, on
    /// request: the step itself does not need it).
    pub fn linear_term(&self) -> &[f64] {
        match (&self.split_work, self.qp.input_split()) {
            (Some(work), Some(split)) if self.split_answer => self.split_q.get_or_init(|| {
                let mut q = vec![0.0; self.q.len()];
                work.linear_term_into(split, &mut q);
                q
            }),
            _ => &self.q,
        }
    }

    /// The record of the last step.
    pub fn last_solve<B: QpBackend>(&self, backend: &B) -> Option<LastSolve<'_>> {
        if !self.stepped {
            return None;
        }
        let called = self.solver_called;
        Some(LastSolve {
            linear_term: self.linear_term(),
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
            split: self.split_answer,
            general_solution: self.general.as_ref().map(|_| &self.gv[..]),
        })
    }

    /// Start a step: the linear term `q`, the unconstrained optimum and its input sequence;
    /// false when any of them is not finite (finite inputs can still overflow, a huge state:
    /// then no solve, the fallback).
    fn unconstrained_plan(&mut self, args: (&[f64], &[f64], &[f64])) -> Result<bool, LawError> {
        let (x, u_prev, reference) = args;
        self.stepped = true;
        self.solver_called = false;
        self.warm_answer = false;
        self.split_answer = false;
        self.qp
            .linear_term_into(x, u_prev, reference, &mut self.q)?;
        if !self.q.iter().all(|v| v.is_finite()) {
            return Ok(false);
        }
        self.qp.unconstrained_into(&self.q, &mut self.decision)?;
        if !self.decision.iter().all(|v| v.is_finite()) {
            return Ok(false);
        }
        self.qp
            .inputs_into(&self.decision, u_prev, &mut self.inputs)?;
        Ok(true)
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
        let mut info = clipped_fallback(&self.qp, start, x, u_prev, reference, u_out, rebuilt)?;
        if self.general.is_some() {
            clip_first_move(self.qp.step_limits(), u_prev, u_out);
            info.active_bounds = self.qp.bounds().count_active(u_out);
        }
        Ok(info)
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
        self.split_q.take();
        if self.split && self.general.is_none() {
            if let Some(info) = self.split_step(backend, start, (x, u_prev, reference), u_out)? {
                return Ok(info);
            }
        }
        if self.split && self.split_rows.is_some() {
            let args = (x, u_prev, reference);
            if let Some(info) = self.split_general_step(backend, start, args, u_out)? {
                return Ok(info);
            }
        }
        let rebuilt = self.qp.apply_schedule(u_prev)?;
        if self.general.is_some() {
            if let Some(g) = self.general.as_mut() {
                if rebuilt {
                    g.refresh(&self.qp);
                    backend.refresh_general(g)?;
                }
            }
            return self.step_general(backend, start, (x, u_prev, reference), u_out, rebuilt);
        }
        if rebuilt {
            backend.refresh_hessian(&self.qp)?;
        }
        let m = self.qp.ninputs();
        let args = (x, u_prev, reference);
        if !self.unconstrained_plan(args)? {
            return self.fallback(backend, start, args, u_out, rebuilt);
        }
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

    /// The record of a step the split answered, and its first move into `u_out` (`m`).
    fn split_answered(&mut self, u_out: &mut [f64]) {
        self.stepped = true;
        self.solver_called = false;
        self.warm_answer = false;
        self.split_answer = true;
        u_out.copy_from_slice(&self.inputs[..u_out.len()]);
    }

    /// A scheduled box step solved by input from the nominal split (`split_qp`): `None` when
    /// the step is not of that kind or the answer is not certified (the caller goes on as usual).
    fn split_step<B: QpBackend>(
        &mut self,
        backend: &mut B,
        start: Instant,
        args: (&[f64], &[f64], &[f64]),
        u_out: &mut [f64],
    ) -> Result<Option<StepInfo>, LawError> {
        let u_prev = args.1;
        let m = self.qp.ninputs();
        self.qp
            .solver_bounds_into(QpVariables::Inputs, u_prev, &mut self.lo, &mut self.hi);
        let Self {
            qp,
            lo,
            hi,
            decision,
            inputs,
            lambda,
            split_work,
            ..
        } = self;
        let fixed = qp.schedule().is_none();
        let Some((split, d)) = qp.split_step(u_prev)? else {
            return Ok(None);
        };
        let work = split_work.get_or_insert_with(|| SplitQpWork::new(split, None, fixed));
        let Some(answer) = work.solve(split, d, args, lo, hi, (decision, inputs, lambda)) else {
            return Ok(None);
        };
        self.split_answered(&mut u_out[..m]);
        backend.finished(&self.inputs, &self.lambda);
        let bounds = self.qp.bounds();
        bounds.clip(u_out);
        Ok(Some(StepInfo {
            status: StepStatus::Optimal,
            iterations: answer.iterations,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: answer.unconstrained && self.shortcut,
            active_bounds: bounds.count_active(u_out),
            rebuilt: false,
            ..StepInfo::default()
        }))
    }

    /// A step with rate or output limits solved by input (`split_qp`, docs/method.md §9.3):
    /// `None` when the answer is not certified (the caller goes on as usual).
    fn split_general_step<B: QpBackend>(
        &mut self,
        backend: &mut B,
        start: Instant,
        args: (&[f64], &[f64], &[f64]),
        u_out: &mut [f64],
    ) -> Result<Option<StepInfo>, LawError> {
        let (x, u_prev, _) = args;
        let m = self.qp.ninputs();
        let Self {
            qp,
            general,
            split_rows,
            split_work,
            gv,
            lambda,
            decision,
            inputs,
            rowvals,
            ..
        } = self;
        let (Some(form), Some(rows)) = (general.as_mut(), split_rows.as_ref()) else {
            return Ok(None);
        };
        form.fill_limits(qp.step_limits(), x, u_prev);
        let Some((split, d)) = qp.split_step(u_prev)? else {
            return Ok(None);
        };
        let work = split_work.get_or_insert_with(|| SplitQpWork::new(split, Some(rows), false));
        let limits = GeneralLimits {
            lo: &form.lo,
            hi: &form.hi,
            glo: &form.glo,
            ghi: &form.ghi,
        };
        let out = (
            &mut gv[..],
            &mut lambda[..],
            &mut decision[..],
            &mut inputs[..],
        );
        let Some(answer) = work.solve_general(split, rows, d, args, &limits, out, rowvals) else {
            return Ok(None);
        };
        self.split_answered(&mut u_out[..m]);
        backend.finished(&self.gv, &self.lambda);
        let limits = self.qp.step_limits();
        clip_first_move(limits, u_prev, u_out);
        let Some(form) = self.general.as_mut() else {
            return Err(LawError::Settings("no general form".into()));
        };
        let (slack_max, active_rate_bounds, active_output_bounds) =
            form.report_with(&self.gv, Some(&self.rowvals), u_prev, limits);
        Ok(Some(StepInfo {
            status: StepStatus::Optimal,
            iterations: answer.iterations,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: answer.unconstrained && self.shortcut,
            active_bounds: self.qp.bounds().count_active(u_out),
            rebuilt: false,
            slack_max,
            active_rate_bounds,
            active_output_bounds,
        }))
    }

    /// The step of a QP with rate or output limits, after the schedule (module documentation;
    /// docs/method.md §16).
    fn step_general<B: QpBackend>(
        &mut self,
        backend: &mut B,
        start: Instant,
        args: (&[f64], &[f64], &[f64]),
        u_out: &mut [f64],
        rebuilt: bool,
    ) -> Result<StepInfo, LawError> {
        let (x, u_prev, reference) = args;
        let m = self.qp.ninputs();
        if !self.unconstrained_plan(args)? {
            return self.fallback(backend, start, args, u_out, rebuilt);
        }
        self.qp
            .solver_linear_into(QpVariables::Inputs, &self.q, u_prev, &mut self.q_solver);
        let Some(form) = self.general.as_mut() else {
            return Err(LawError::Settings("no general form".into()));
        };
        form.fill_step(self.qp.step_limits(), x, u_prev, &self.q_solver);
        // the limits may be ±∞, never NaN (a huge state overflowing Φ x̂)
        let finite = form.c.iter().all(|v| v.is_finite())
            && form.glo.iter().chain(&form.ghi).all(|v| !v.is_nan());
        if !finite {
            return self.fallback(backend, start, args, u_out, rebuilt);
        }
        let nw = form.ninput_vars();
        self.gv[..nw].copy_from_slice(&self.inputs);
        self.gv[nw..].iter_mut().for_each(|s| *s = 0.0);
        let limits = self.qp.step_limits();
        if self.shortcut && form.feasible(&self.gv, 0.0) {
            u_out.copy_from_slice(&self.inputs[..m]);
            self.lambda.iter_mut().for_each(|v| *v = 0.0);
            backend.finished(&self.gv, &self.lambda);
            let (slack_max, active_rate_bounds, active_output_bounds) =
                form.report(&self.gv, u_prev, limits);
            return Ok(StepInfo {
                status: StepStatus::Optimal,
                iterations: 0,
                solve_time_us: elapsed_us(start),
                unconstrained_feasible: true,
                active_bounds: self.qp.bounds().count_active(u_out),
                rebuilt,
                slack_max,
                active_rate_bounds,
                active_output_bounds,
            });
        }
        let answer = backend.solve_general(form, &mut self.gv, &mut self.lambda)?;
        self.warm_answer = backend.answered_without_solver();
        self.solver_called = !self.warm_answer;
        let (status, iterations) = match answer {
            Answer::Solved { status, iterations } => {
                self.inputs.copy_from_slice(&self.gv[..nw]);
                self.qp.decision_from_solver(
                    QpVariables::Inputs,
                    &self.inputs,
                    u_prev,
                    &mut self.decision,
                );
                u_out.copy_from_slice(&self.inputs[..m]);
                (status, iterations)
            }
            Answer::Unusable { iterations } => {
                // the unconstrained optimum stays in `decision`/`inputs`
                self.qp.first_move_input_into(x, u_prev, reference, u_out)?;
                self.lambda.iter_mut().for_each(|v| *v = 0.0);
                self.gv[..nw].copy_from_slice(&self.inputs);
                self.gv[nw..].iter_mut().for_each(|s| *s = 0.0);
                (StepStatus::Fallback, iterations)
            }
        };
        backend.finished(&self.gv, &self.lambda);
        clip_first_move(limits, u_prev, u_out);
        let (slack_max, active_rate_bounds, active_output_bounds) =
            form.report(&self.gv, u_prev, limits);
        Ok(StepInfo {
            status,
            iterations,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: false,
            active_bounds: self.qp.bounds().count_active(u_out),
            rebuilt,
            slack_max,
            active_rate_bounds,
            active_output_bounds,
        })
    }
}
