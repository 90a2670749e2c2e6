//! Export of the exact QP sequence a closed-loop run solved, for replay by other solvers
//! (format `ltrmpc-qp-sequence/1`, documented in `docs/qp-sequence.md`).
//!
//! Every step of the constrained MPC is the box QP
//! `min ½ wᵀ H w + qᵀ w  s.t.  lower ≤ w ≤ upper` in the input sequence
//! `w = [u(k); u(k+1); …; u(k+N−1)]` (the [`QpVariables::Inputs`] form of [`ConstrainedQp`], an
//! exact change of variables of the condensed problem: same optimum, same multipliers). `H` changes
//! only when the scheduled input gain `B(u(k−1))` changes; the file stores each distinct `H` once
//! (upper triangle, compressed columns) and every step names its `H` by index.
//!
//! [`record_tracking`] runs the closed loop of [`study::tracking`](crate::study::tracking) for
//! one QP solver (same session, true plant, noise, reference and preview, step by step) and
//! records, per step, the QP the law solved, its answer and multipliers, the solver's own reported
//! time and the law's wall time. [`SequenceRecorder`] does the recording for any other loop.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::lti::Mat;
use crate::mpc::{ConstrainedQp, Csc, KktResiduals, LastSolve, QpVariables, StepInfo, StepStatus};
use crate::reference::Reference;
use crate::session::{Prepared, Session, SessionError, SolverKind};
use crate::sim::Simulator;
use crate::study::{solver_name, TrackingParams};
use crate::tuning::{self, TunedController};

/// The format tag of this version.
pub const FORMAT: &str = "ltrmpc-qp-sequence/1";

/// Why a sequence could not be recorded, read or written.
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    /// Malformed input or file: the field (path e.g. `steps[3].q`) and why.
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// A control step failed.
    #[error("{solver} at step {step}: {source}")]
    Session {
        /// Which solver.
        solver: String,
        /// Step index (0-based).
        step: usize,
        /// The session error.
        source: SessionError,
    },
    /// Numerical trouble (the simulation diverged, the law has no QP record).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// Reading or writing the file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid JSON of this format.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: String,
        /// The parse error.
        source: serde_json::Error,
    },
}

/// A symmetric matrix by its upper triangle (diagonal included) in compressed-column storage,
/// 0-based: column `j` holds rows `rowval[colptr[j]..colptr[j+1]]` (all `≤ j`, increasing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpperCsc {
    /// Dimension.
    pub n: usize,
    /// Column pointers, `n + 1` values.
    pub colptr: Vec<usize>,
    /// Row index of each stored entry.
    pub rowval: Vec<usize>,
    /// Value of each stored entry.
    pub nzval: Vec<f64>,
}

impl UpperCsc {
    /// The upper triangle of a square `m` (non-zeros and the whole diagonal).
    pub fn from_dense(m: &Mat) -> Self {
        let c = Csc::from_dense(m, true);
        Self {
            n: c.cols,
            colptr: c.colptr,
            rowval: c.rowval,
            nzval: c.nzval,
        }
    }

    /// Check the structure (`field` names it in errors).
    pub fn validate(&self, field: &str) -> Result<(), SequenceError> {
        let n = self.n;
        if self.colptr.len() != n + 1 || self.colptr.first() != Some(&0) {
            return Err(FieldError::new(
                format!("{field}.colptr"),
                format!("needs n + 1 = {} entries starting at 0", n + 1),
            )
            .into());
        }
        if self.colptr.windows(2).any(|w| w[1] < w[0])
            || self.colptr[n] != self.rowval.len()
            || self.rowval.len() != self.nzval.len()
        {
            return Err(FieldError::new(
                format!("{field}.colptr"),
                "must be non-decreasing and end at the number of entries of rowval and nzval",
            )
            .into());
        }
        for j in 0..n {
            let rows = &self.rowval[self.colptr[j]..self.colptr[j + 1]];
            if rows.iter().any(|&i| i > j) || rows.windows(2).any(|w| w[1] <= w[0]) {
                return Err(FieldError::new(
                    format!("{field}.rowval"),
                    format!("column {j}: rows must increase and lie in the upper triangle"),
                )
                .into());
            }
        }
        if let Some(p) = self.nzval.iter().position(|v| !v.is_finite()) {
            return Err(FieldError::new(format!("{field}.nzval[{p}]"), "must be finite").into());
        }
        Ok(())
    }

    /// The full symmetric matrix (the structure must be valid, see [`validate`](Self::validate)).
    pub fn to_dense(&self) -> Mat {
        let mut m = Mat::zeros(self.n, self.n);
        for j in 0..self.n {
            for p in self.colptr[j]..self.colptr[j + 1] {
                let i = self.rowval[p];
                m[(i, j)] = self.nzval[p];
                m[(j, i)] = self.nzval[p];
            }
        }
        m
    }
}

/// The solver whose answers the file records, with the settings it ran with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverDescription {
    /// `clarabel` or `osqp`.
    pub name: String,
    /// The crate and the workspace's version requirement (`Cargo.lock` pins the exact release).
    #[serde(rename = "crate")]
    pub crate_version: String,
    /// The law's settings as serialised by the law (`null` for an infinite time limit).
    pub settings: serde_json::Value,
    /// How the law handed the QP to the solver (`Inputs`: this box form; `Decision`: the condensed
    /// decision with general rows, whose optimum maps exactly onto this box form).
    pub formulation: QpVariables,
}

/// How a step's answer was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepMethod {
    /// The unconstrained optimum satisfied every bound, so it is the QP's optimum; no solver call.
    Shortcut,
    /// The QP solver was called.
    Solver,
    /// The previous step's active set, shifted one step, gave an exact KKT point (the optimum)
    /// before the solver was called (Clarabel's warm active-set stage); no solver call.
    ActiveSet,
    /// A scheduled step solved by input from the nominal Hessian's split (docs/method.md §9.2):
    /// a certified optimum with limits active, without a rebuild or a solver call.
    Split,
    /// No usable answer: the law applied the clipped least-squares input (`x_ours` is then the
    /// unconstrained optimum, not a solution of the QP).
    Fallback,
}

/// One step of the sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpStep {
    /// Sample index k of the run.
    pub k: usize,
    /// Index into [`QpSequence::hessians`] of this step's `H`.
    #[serde(rename = "H")]
    pub hessian: usize,
    /// Linear term `q`, `n_vars` values.
    pub q: Vec<f64>,
    /// Lower bounds on `w`.
    pub lower: Vec<f64>,
    /// Upper bounds on `w`.
    pub upper: Vec<f64>,
    /// Our answer `w` (the solver's answer, its polish, or the unconstrained optimum).
    pub x_ours: Vec<f64>,
    /// Our signed multipliers of the bounds (`> 0` upper bound active, `< 0` lower), so that
    /// `H w + q + multipliers = 0` at an optimum.
    pub multipliers: Vec<f64>,
    /// How the answer was obtained.
    pub method: StepMethod,
    /// The law's status (`Optimal`, `MaxIterations`, `Fallback`).
    pub status: StepStatus,
    /// The solver's own status name when it was called (e.g. Clarabel `Solved`).
    pub solver_status: Option<String>,
    /// Solver iterations (0 without a solver call).
    pub iterations: u32,
    /// The answer is the law's active-set polish of the solver's answer (an exact KKT point).
    pub polished: bool,
    /// The solver's own reported solve time, µs (Clarabel `info.solve_time` less its one-time
    /// setup; OSQP solve + polish time); `null` without a solver call.
    pub solver_time_us: Option<f64>,
    /// Our wall time of the whole law step, µs (schedule update, linear term, shortcut test,
    /// solve, polish, mapping back).
    pub step_time_us: f64,
    /// `H` differs from the previous step's (the scheduled input gain `B(u(k−1))` changed).
    pub h_changed: bool,
    /// Entries of `x_ours` at a bound (within 1e-6 of the bound range).
    pub active: usize,
}

/// A recorded QP sequence (see the module documentation and `docs/qp-sequence.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpSequence {
    /// [`FORMAT`].
    pub format: String,
    /// What was run.
    pub description: String,
    /// The problem every step poses, in words.
    pub problem: String,
    /// The variable, in words.
    pub variable: String,
    /// Number of variables `N·m`.
    pub n_vars: usize,
    /// Inputs m.
    pub n_inputs: usize,
    /// Horizon N.
    pub horizon: usize,
    /// Sample time of the run, s.
    pub sample_time: f64,
    /// The solver that produced `x_ours`.
    pub solver: SolverDescription,
    /// The distinct Hessians, upper triangle.
    pub hessians: Vec<UpperCsc>,
    /// The steps in order.
    pub steps: Vec<QpStep>,
    /// Every ltrmpc law's step time on the compared steps (the solver steps, or all when there are
    /// none), replayed in order after the run (written
    /// by `export-qp`; empty when not measured).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub laws: Vec<LawTiming>,
}

/// One ltrmpc law's per-step wall time over the recorded solver steps, replayed in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawTiming {
    /// The law (`unconstrained`, `clarabel_qp`, `daqp_qp`, `osqp_qp`).
    pub name: String,
    /// Steps timed (the solver steps, times the replay passes).
    pub steps: usize,
    /// Median of the per-step wall time, µs.
    pub median_us: f64,
    /// 99th percentile (nearest rank), µs.
    pub p99_us: f64,
    /// Largest `|u(k) − x_ours[0..m]|∞` over the steps: 0 up to round-off for a law that solves
    /// the same QP, large for the unconstrained law where the bounds bind.
    pub max_first_move_diff: f64,
}

/// Relative KKT residuals of `(w, λ)` for the box QP `min ½ wᵀ H w + qᵀ w`,
/// `lower ≤ w ≤ upper`, with the scalings of [`ConstrainedQp::kkt_residuals`]:
/// stationarity `‖H w + q + λ‖∞ / max(1, ‖H w‖∞, ‖q‖∞, ‖λ‖∞)`; primal: the largest bound
/// violation over `max(1, max |bound|)`; complementarity `max |λ_i|·slack_i` on the side `λ_i`
/// acts on, over `max(1, ‖λ‖∞)·max(1, max range)`. The lengths must agree (`n` = `H`'s order).
pub fn box_kkt_residuals(
    h: &Mat,
    q: &[f64],
    lower: &[f64],
    upper: &[f64],
    w: &[f64],
    lambda: &[f64],
) -> KktResiduals {
    let n = h.nrows();
    let norm = |v: &[f64]| v.iter().fold(0f64, |a, x| a.max(x.abs()));
    let hs = h.as_slice();
    let mut stat = 0f64;
    let mut hw_norm = 0f64;
    for i in 0..n {
        // H symmetric: row i = column i
        let hw: f64 = hs[i * n..(i + 1) * n]
            .iter()
            .zip(w)
            .map(|(a, x)| a * x)
            .sum();
        hw_norm = hw_norm.max(hw.abs());
        stat = stat.max((hw + q[i] + lambda[i]).abs());
    }
    let scale = 1f64.max(hw_norm).max(norm(q)).max(norm(lambda));
    let bscale = lower.iter().chain(upper).fold(1f64, |a, b| a.max(b.abs()));
    let range = lower.iter().zip(upper).fold(1f64, |a, (l, u)| a.max(u - l));
    let (mut primal, mut comp) = (0f64, 0f64);
    for i in 0..n {
        primal = primal.max(w[i] - upper[i]).max(lower[i] - w[i]);
        let slack = if lambda[i] >= 0.0 {
            upper[i] - w[i]
        } else {
            w[i] - lower[i]
        };
        comp = comp.max((lambda[i].abs() * slack).abs());
    }
    KktResiduals {
        stationarity: stat / scale,
        primal: primal.max(0.0) / bscale,
        complementarity: comp / (1f64.max(norm(lambda)) * range),
    }
}

impl QpSequence {
    /// Check the format tag, the Hessians and every step's lengths, indices and finiteness.
    pub fn validate(&self) -> Result<(), SequenceError> {
        if self.format != FORMAT {
            return Err(FieldError::new(
                "format",
                format!("expected {FORMAT:?}, got {:?}", self.format),
            )
            .into());
        }
        let n = self.n_vars;
        if n == 0 {
            return Err(FieldError::new("n_vars", "must be at least 1").into());
        }
        for (i, h) in self.hessians.iter().enumerate() {
            let f = format!("hessians[{i}]");
            if h.n != n {
                return Err(FieldError::new(
                    format!("{f}.n"),
                    format!("must equal n_vars = {n}, got {}", h.n),
                )
                .into());
            }
            h.validate(&f)?;
        }
        for (k, s) in self.steps.iter().enumerate() {
            if s.hessian >= self.hessians.len() {
                return Err(FieldError::new(
                    format!("steps[{k}].H"),
                    format!("{} is not an index of hessians", s.hessian),
                )
                .into());
            }
            for (what, v) in [
                ("q", &s.q),
                ("lower", &s.lower),
                ("upper", &s.upper),
                ("x_ours", &s.x_ours),
                ("multipliers", &s.multipliers),
            ] {
                if v.len() != n {
                    return Err(FieldError::new(
                        format!("steps[{k}].{what}"),
                        format!("expected {n} values, got {}", v.len()),
                    )
                    .into());
                }
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(FieldError::new(
                        format!("steps[{k}].{what}[{i}]"),
                        "must be finite",
                    )
                    .into());
                }
            }
            if let Some(i) = (0..n).find(|&i| s.lower[i] > s.upper[i]) {
                return Err(FieldError::new(
                    format!("steps[{k}].lower[{i}]"),
                    "must not exceed the upper bound",
                )
                .into());
            }
        }
        Ok(())
    }

    /// The KKT residuals of step `k`'s recorded answer (see [`box_kkt_residuals`]).
    pub fn kkt_of_step(&self, k: usize) -> Option<KktResiduals> {
        let s = self.steps.get(k)?;
        let h = self.hessians.get(s.hessian)?.to_dense();
        Some(box_kkt_residuals(
            &h,
            &s.q,
            &s.lower,
            &s.upper,
            &s.x_ours,
            &s.multipliers,
        ))
    }

    /// Write as JSON.
    pub fn write_json(&self, path: &Path) -> Result<(), SequenceError> {
        let p = path.display().to_string();
        let file = std::fs::File::create(path).map_err(|source| SequenceError::Io {
            path: p.clone(),
            source,
        })?;
        let mut w = std::io::BufWriter::new(file);
        serde_json::to_writer(&mut w, self).map_err(|source| SequenceError::Json {
            path: p.clone(),
            source,
        })?;
        std::io::Write::flush(&mut w).map_err(|source| SequenceError::Io { path: p, source })
    }

    /// Read a JSON file and [`validate`](Self::validate) it.
    pub fn read_json(path: &Path) -> Result<Self, SequenceError> {
        let p = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|source| SequenceError::Io {
            path: p.clone(),
            source,
        })?;
        let seq: Self = serde_json::from_reader(std::io::BufReader::new(file))
            .map_err(|source| SequenceError::Json { path: p, source })?;
        seq.validate()?;
        Ok(seq)
    }
}

/// Records steps of a QP law into a [`QpSequence`], storing each distinct `H` once.
#[derive(Debug)]
pub struct SequenceRecorder {
    seq: QpSequence,
    index: HashMap<Vec<u64>, usize>,
}

impl SequenceRecorder {
    /// An empty sequence for the law's problem size; `solver` and `sample_time` are written as
    /// given.
    pub fn new(
        qp: &ConstrainedQp,
        solver: SolverDescription,
        sample_time: f64,
        description: impl Into<String>,
    ) -> Self {
        Self {
            seq: QpSequence {
                format: FORMAT.into(),
                description: description.into(),
                problem: "minimize 0.5 w'Hw + q'w subject to lower <= w <= upper".into(),
                variable: "w = [u(k); u(k+1); ...; u(k+N-1)], N*m values, input-major \
                           within each step"
                    .into(),
                n_vars: qp.ndecision(),
                n_inputs: qp.ninputs(),
                horizon: qp.horizon(),
                sample_time,
                solver,
                hessians: Vec::new(),
                steps: Vec::new(),
                laws: Vec::new(),
            },
            index: HashMap::new(),
        }
    }

    /// Record step `k` from the law's QP data after its step (`qp` = `law.qp()`, `last` =
    /// `law.last_solve()`, `info` its [`StepInfo`] (`rebuilt` is not used), `u_prev` the previous
    /// input it was given).
    pub fn push(
        &mut self,
        k: usize,
        qp: &ConstrainedQp,
        last: &LastSolve<'_>,
        info: &StepInfo,
        u_prev: &[f64],
    ) -> Result<(), SequenceError> {
        let n = self.seq.n_vars;
        if qp.limits().has_rows() || last.general_solution.is_some() {
            return Err(FieldError::new(
                "qp",
                format!(
                    "{FORMAT} holds box QPs (input bounds only); this controller has rate or \
                     output limits"
                ),
            )
            .into());
        }
        if qp.ndecision() != n || last.linear_term.len() != n || last.decision.len() != n {
            return Err(FieldError::new(
                "qp",
                format!("the law's problem does not have {n} variables"),
            )
            .into());
        }
        let f = QpVariables::Inputs;
        // a law that solved a scheduled step by input (the split, docs/method.md §9.2) kept its
        // data at other gain factors: the step's own Hessian is that of B(u_prev)
        let mut own = None;
        if let Some(schedule) = qp.schedule() {
            let mut factors = vec![0.0; qp.ninputs()];
            schedule
                .factors(u_prev, &mut factors)
                .map_err(|e| SequenceError::Numerical(e.to_string()))?;
            if factors != qp.factors() {
                let mut rebuilt = qp.clone();
                rebuilt
                    .rebuild_for(&factors)
                    .map_err(|e| SequenceError::Numerical(e.to_string()))?;
                own = Some(rebuilt);
            }
        }
        let qp = own.as_ref().unwrap_or(qp);
        let h = qp.solver_hessian(f);
        let key: Vec<u64> = h.iter().map(|v| v.to_bits()).collect();
        let next = self.seq.hessians.len();
        let hessian = *self.index.entry(key).or_insert(next);
        if hessian == next {
            self.seq.hessians.push(UpperCsc::from_dense(&h));
        }
        let h_changed = self.seq.steps.last().is_some_and(|s| s.hessian != hessian);
        let mut q = vec![0.0; n];
        qp.solver_linear_into(f, last.linear_term, u_prev, &mut q);
        let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
        qp.solver_bounds_into(f, u_prev, &mut lower, &mut upper);
        let mut x_ours = vec![0.0; n];
        qp.solver_from_decision(f, last.decision, u_prev, &mut x_ours)
            .map_err(|e| SequenceError::Numerical(e.to_string()))?;
        let method = match (info.status, last.solver_called) {
            (StepStatus::Fallback, _) => StepMethod::Fallback,
            (_, true) => StepMethod::Solver,
            (_, false) if last.split && !info.unconstrained_feasible => StepMethod::Split,
            (_, false) if last.active_set_warm => StepMethod::ActiveSet,
            (_, false) => StepMethod::Shortcut,
        };
        let active = x_ours
            .iter()
            .zip(lower.iter().zip(&upper))
            .filter(|(w, (l, u))| {
                let tol = crate::mpc::ACTIVE_TOL * (*u - *l);
                **w >= *u - tol || **w <= *l + tol
            })
            .count();
        self.seq.steps.push(QpStep {
            k,
            hessian,
            q,
            lower,
            upper,
            x_ours,
            multipliers: last.multipliers.to_vec(),
            method,
            status: info.status,
            solver_status: last.solver_status.clone(),
            iterations: info.iterations,
            polished: last.polished,
            solver_time_us: last.solver_time_us,
            step_time_us: info.solve_time_us,
            h_changed,
            active,
        });
        Ok(())
    }

    /// The sequence so far.
    pub fn sequence(&self) -> &QpSequence {
        &self.seq
    }

    /// The finished sequence.
    pub fn finish(self) -> QpSequence {
        self.seq
    }
}

/// The law inputs of one recorded step (for replaying the run through other laws).
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStep {
    /// The estimate the MPC used.
    pub x: Vec<f64>,
    /// `u(k−1)`.
    pub u_prev: Vec<f64>,
    /// The reference given (preview `N·p` or held `p`).
    pub reference: Vec<f64>,
    /// The input the law returned.
    pub u: Vec<f64>,
    /// Whether the QP solver was called (false: the unconstrained shortcut, or the warm
    /// active-set stage answered).
    pub solver_called: bool,
}

/// A recorded run: the QP sequence and the law inputs of every step.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The QP sequence.
    pub sequence: QpSequence,
    /// The law inputs, one per step.
    pub steps: Vec<LoopStep>,
}

/// The description of a session's QP law (name, crate, settings, formulation).
fn describe(solver: SolverKind) -> Result<SolverDescription, SequenceError> {
    let to_value = |v: Result<serde_json::Value, serde_json::Error>| {
        v.map_err(|e| SequenceError::Numerical(format!("settings: {e}")))
    };
    match solver {
        SolverKind::ClarabelQp => {
            let s = crate::mpc::ClarabelSettings::default();
            Ok(SolverDescription {
                name: "clarabel".into(),
                crate_version: "clarabel 0.11".into(),
                formulation: s.formulation,
                settings: to_value(serde_json::to_value(&s))?,
            })
        }
        SolverKind::DaqpQp => {
            let s = crate::mpc::DaqpSettings::default();
            Ok(SolverDescription {
                name: "daqp".into(),
                crate_version: "DAQP 0.11.0 (vendored C sources)".into(),
                formulation: s.formulation,
                settings: to_value(serde_json::to_value(&s))?,
            })
        }
        #[cfg(feature = "osqp")]
        SolverKind::OsqpQp => {
            let s = crate::mpc::OsqpSettings::default();
            Ok(SolverDescription {
                name: "osqp".into(),
                crate_version: "osqp 1 (OSQP 1.0 C library)".into(),
                formulation: s.formulation,
                settings: to_value(serde_json::to_value(&s))?,
            })
        }
        other => Err(FieldError::new(
            "solver",
            format!(
                "{} is not a QP solver of this build (clarabel_qp, daqp_qp{})",
                solver_name(other),
                if cfg!(feature = "osqp") {
                    " or osqp_qp"
                } else {
                    ""
                }
            ),
        )
        .into()),
    }
}

/// Run the closed loop of the `tracking` study for one QP `solver` (the session's default law
/// settings) and record every step's QP. The loop is the study's: same session, true plant,
/// noise seed, reference, preview and duration (`params.solvers` and `settling_band` are not
/// used), so the sequence is exactly what `study::tracking` solves for that solver.
pub fn record_tracking(
    ctrl: Arc<TunedController>,
    params: &TrackingParams,
    solver: SolverKind,
    description: impl Into<String>,
) -> Result<Recording, SequenceError> {
    record_tracking_with(ctrl, params, solver, None, description)
}

/// [`record_tracking`] with the Clarabel law's settings given (`None`: the service's defaults);
/// e.g. [`ClarabelSettings::ipm_only`](crate::mpc::ClarabelSettings::ipm_only) so that every
/// step that misses the shortcut is a Clarabel solve.
pub fn record_tracking_with(
    ctrl: Arc<TunedController>,
    params: &TrackingParams,
    solver: SolverKind,
    clarabel: Option<crate::mpc::ClarabelSettings>,
    description: impl Into<String>,
) -> Result<Recording, SequenceError> {
    let mut desc = describe(solver)?;
    if let (SolverKind::ClarabelQp, Some(s)) = (solver, &clarabel) {
        desc.settings = serde_json::to_value(s)
            .map_err(|e| SequenceError::Numerical(format!("settings: {e}")))?;
    }
    if ctrl.spec.formulation != tuning::Formulation::Tracking {
        return Err(FieldError::new(
            "controller.spec.formulation",
            "the tracking run needs a controller of the tracking form",
        )
        .into());
    }
    let ts = ctrl.spec.sample_time;
    let horizon = ctrl.spec.horizon;
    let reference = Reference::build(&params.reference, ts).map_err(SequenceError::Invalid)?;
    if reference.dim() != ctrl.plant.ncontrolled() {
        return Err(FieldError::new(
            "reference",
            format!(
                "has {} values per sample, the controller has {} controlled outputs",
                reference.dim(),
                ctrl.plant.ncontrolled()
            ),
        )
        .into());
    }
    let duration = params.duration.unwrap_or(reference.duration());
    if !(duration.is_finite() && duration > 0.0) {
        return Err(FieldError::new(
            "duration",
            format!("must be finite and > 0, got {duration}"),
        )
        .into());
    }
    let steps = (duration / ts + 1e-9).floor() + 1.0;
    if steps > crate::reference::MAX_SAMPLES as f64 {
        return Err(FieldError::new(
            "duration",
            format!("more than {} samples", crate::reference::MAX_SAMPLES),
        )
        .into());
    }
    let steps = steps as usize;
    let sim_err = |e: crate::sim::SimError| match e {
        crate::sim::SimError::Invalid(e) => SequenceError::Invalid(e),
        crate::sim::SimError::Numerical(s) => SequenceError::Numerical(s),
    };
    let mut sim = Simulator::new(&params.truth, ts).map_err(sim_err)?;
    let prep = Arc::new(
        Prepared::new(Arc::clone(&ctrl))
            .map_err(|e| SequenceError::Numerical(format!("preparing the controller: {e}")))?,
    );
    let mut session = Session::open(Arc::clone(&prep), solver, &[], &[])
        .map_err(|e| SequenceError::Invalid(FieldError::new("solver", e.to_string())))?;
    if let (SolverKind::ClarabelQp, Some(settings)) = (solver, clarabel) {
        session
            .use_clarabel_settings(settings)
            .map_err(|e| match e {
                crate::session::SessionError::Invalid(e) => SequenceError::Invalid(e),
                other => SequenceError::Numerical(other.to_string()),
            })?;
    }
    let mut rec = SequenceRecorder::new(prep.qp(), desc, ts, description);
    let mut loop_steps = Vec::with_capacity(steps);
    let mut u_prev = vec![0.0; ctrl.plant.ninputs()];
    let mut r = Vec::with_capacity(horizon * reference.dim());
    for k in 0..steps {
        let y = sim.measure();
        if params.preview {
            reference.preview_into(k, horizon, &mut r);
        } else {
            r.clear();
            r.extend_from_slice(reference.at(k));
        }
        let out = session
            .step(k as u64 + 1, &y, &r, Some(solver))
            .map_err(|source| SequenceError::Session {
                solver: solver_name(solver).into(),
                step: k,
                source,
            })?;
        let law = session
            .law(solver)
            .ok_or_else(|| SequenceError::Numerical("the session has no law".into()))?;
        let last = law
            .last_solve()
            .ok_or_else(|| SequenceError::Numerical("the law kept no QP record".into()))?;
        let info = StepInfo {
            status: out.status,
            iterations: out.iterations,
            solve_time_us: out.solve_time_us,
            unconstrained_feasible: out.unconstrained_feasible,
            active_bounds: out.active_bounds,
            rebuilt: false,
            slack_max: out.slack_max,
            active_rate_bounds: out.active_rate_bounds,
            active_output_bounds: out.active_output_bounds,
        };
        rec.push(k, law.qp(), &last, &info, &u_prev)?;
        loop_steps.push(LoopStep {
            x: session.mpc_state().to_vec(),
            u_prev: u_prev.clone(),
            reference: r.clone(),
            u: out.u.clone(),
            solver_called: last.solver_called,
        });
        sim.advance(&out.u).map_err(sim_err)?;
        u_prev.clone_from(&out.u);
    }
    Ok(Recording {
        sequence: rec.finish(),
        steps: loop_steps,
    })
}
