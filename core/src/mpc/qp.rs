//! The constrained QP of one MPC step (METHOD §4, "constrained form"):
//! `min ½ Uᵀ H U + qᵀ U` subject to `lb − S u_prev ≤ T U ≤ ub − S u_prev`, i.e. the input bounds
//! `lb ≤ u(i) ≤ ub` for every `i = 0..N−1` of the horizon, with `u = T U + S u_prev` the
//! [`InputMap`] (regulator: `T = I`, `S = 0`, a box on `U`; tracking: cumulative sums).
//!
//! [`ConstrainedQp`] owns the condensed problem (rebuilt when a scheduled input gain changes),
//! the bounds, and the solver-neutral data the QP backends need: the Hessian and constraint
//! matrix in either [`Formulation`], sparse column storage ([`Csc`]), the per-step linear term
//! and bounds, and the KKT residuals of an answer ([`KktResiduals`]).

use super::law::LawError;
use super::schedule::GainSchedule;
use super::{
    FirstMoveGains, HessianFactor, InputMap, InputMapKind, MpcError, PredictionModel, RegulatorQp,
    RegulatorWeights, TrackingQp, TrackingWeights,
};
use crate::lti::Mat;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// An input is counted as at its bound within this fraction of its bound range `ub − lb`.
pub const ACTIVE_TOL: f64 = 1e-6;

/// Per-input bounds `lb_i ≤ u_i ≤ ub_i` (finite, `lb_i < ub_i`), applied at every step of the
/// horizon. Default `±1` (the quadrotor's inputs are normalised to [−1, 1]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputBounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl InputBounds {
    /// Bounds from per-input lower and upper limits.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self, LawError> {
        if lower.len() != upper.len() {
            return Err(LawError::Bounds(format!(
                "{} lower and {} upper limits: need one of each per input",
                lower.len(),
                upper.len()
            )));
        }
        for (i, (l, u)) in lower.iter().zip(&upper).enumerate() {
            if !l.is_finite() || !u.is_finite() {
                return Err(LawError::Bounds(format!(
                    "input {i}: limits must be finite, got [{l}, {u}]"
                )));
            }
            if l >= u {
                return Err(LawError::Bounds(format!(
                    "input {i}: the lower limit {l} must be below the upper limit {u}"
                )));
            }
        }
        Ok(Self { lower, upper })
    }

    /// `±1` on each of `m` inputs (the default).
    pub fn unit(m: usize) -> Self {
        Self {
            lower: vec![-1.0; m],
            upper: vec![1.0; m],
        }
    }

    /// `±limit` on each of `m` inputs.
    pub fn symmetric(m: usize, limit: f64) -> Result<Self, LawError> {
        Self::new(vec![-limit; m], vec![limit; m])
    }

    /// Number of inputs.
    pub fn ninputs(&self) -> usize {
        self.lower.len()
    }

    /// Lower limits.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Whether every `u_i` lies in `[lb_i, ub_i]` (`u` of length m).
    pub fn contains(&self, u: &[f64]) -> bool {
        u.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .all(|(v, (l, h))| *v >= *l && *v <= *h)
    }

    /// Clip `u` into the bounds in place (a NaN entry becomes 0 clipped into the bounds).
    pub fn clip(&self, u: &mut [f64]) {
        for (v, (l, h)) in u.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *v = if v.is_nan() {
                0f64.clamp(*l, *h)
            } else {
                v.clamp(*l, *h)
            };
        }
    }

    /// Number of `u_i` at (within [`ACTIVE_TOL`]·(ub−lb)) or beyond a bound.
    pub fn count_active(&self, u: &[f64]) -> u32 {
        u.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .filter(|(v, (l, h))| {
                let tol = ACTIVE_TOL * (*h - *l);
                **v >= *h - tol || **v <= *l + tol
            })
            .count() as u32
    }
}

/// Which cost: regulator (eq. 5/6) or tracking (eq. 14–16), with its weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum QpForm {
    /// Regulator form, decision `U = u(0..N−1)`.
    Regulator(RegulatorWeights),
    /// Tracking form, decision `ΔU = Δu(0..N−1)`.
    Tracking(TrackingWeights),
}

/// The condensed unconstrained problem of either form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Condensed {
    /// Regulator form.
    Regulator(RegulatorQp),
    /// Tracking form.
    Tracking(TrackingQp),
}

impl Condensed {
    /// Condense `form` for `model` over `horizon` steps.
    pub fn build(model: &PredictionModel, form: &QpForm, horizon: usize) -> Result<Self, MpcError> {
        Ok(match form {
            QpForm::Regulator(w) => Self::Regulator(RegulatorQp::new(model, w, horizon)?),
            QpForm::Tracking(w) => Self::Tracking(TrackingQp::new(model, w, horizon)?),
        })
    }

    /// Condensed Hessian `H`.
    pub fn hessian(&self) -> &Mat {
        match self {
            Self::Regulator(p) => p.hessian(),
            Self::Tracking(p) => p.hessian(),
        }
    }

    /// The decision-to-input map.
    pub fn input_map(&self) -> &InputMap {
        match self {
            Self::Regulator(p) => p.input_map(),
            Self::Tracking(p) => p.input_map(),
        }
    }

    /// First-move gains.
    pub fn gains(&self) -> &FirstMoveGains {
        match self {
            Self::Regulator(p) => p.gains(),
            Self::Tracking(p) => p.gains(),
        }
    }

    /// Factor of `H`.
    pub fn factor(&self) -> &HessianFactor {
        match self {
            Self::Regulator(p) => p.factor(),
            Self::Tracking(p) => p.factor(),
        }
    }

    /// The same problem for the input matrix `B_nk·diag(d)` by rescaling (see
    /// [`TrackingQp::scaled`]); `Ok(None)` when the rescaled Hessian is too ill-conditioned for
    /// its Cholesky factor.
    pub fn scaled(&self, d: &[f64]) -> Result<Option<Self>, MpcError> {
        Ok(match self {
            Self::Regulator(p) => p.scaled(d)?.map(Self::Regulator),
            Self::Tracking(p) => p.scaled(d)?.map(Self::Tracking),
        })
    }
}

/// How the QP is handed to a solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Formulation {
    /// The condensed decision itself (`ΔU` for tracking) with the constraint rows `T` (dense lower
    /// block-triangular for tracking) and right-hand sides `ub − S u_prev`, `lb − S u_prev` that
    /// change with `u_prev`.
    Decision,
    /// The input sequence `w = T U + S u_prev` as the variable: a box `lb ≤ w ≤ ub` with constant
    /// limits, Hessian `Dᵀ H D` (`D = T⁻¹`, first differences) and linear term
    /// `Dᵀ (q − H E₀ u_prev)` (`E₀` puts `u_prev` in block 0); `U = D w − E₀ u_prev`. An exact
    /// change of variables: same optimum, same multipliers. Identical to `Decision` for the
    /// regulator (`T = I`).
    Inputs,
}

/// A sparse matrix in compressed-column storage (0-based), solver-neutral.
#[derive(Clone, Debug, PartialEq)]
pub struct Csc {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Column pointers (`cols + 1`).
    pub colptr: Vec<usize>,
    /// Row index of each stored entry.
    pub rowval: Vec<usize>,
    /// Value of each stored entry.
    pub nzval: Vec<f64>,
    /// Only the upper triangle is stored (a symmetric matrix).
    pub upper: bool,
}

impl Csc {
    /// The non-zero pattern of `m` (upper triangle and diagonal only if `upper`; the diagonal is
    /// always stored then, so a later update may fill it).
    pub fn from_dense(m: &Mat, upper: bool) -> Self {
        let (rows, cols) = m.shape();
        let mut colptr = Vec::with_capacity(cols + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..cols {
            let end = if upper { (j + 1).min(rows) } else { rows };
            for i in 0..end {
                let v = m[(i, j)];
                if v != 0.0 || (upper && i == j) {
                    rowval.push(i);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        Self {
            rows,
            cols,
            colptr,
            rowval,
            nzval,
            upper,
        }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.rowval.len()
    }

    /// Overwrite `out` (length nnz) with the entries of `m` at this pattern, without allocation.
    /// Returns false (and leaves `out` partly written) if `m` has a non-zero outside the pattern
    /// (in the upper triangle if `upper`) or a shape mismatch.
    pub fn values_from_dense(&self, m: &Mat, out: &mut [f64]) -> bool {
        if m.shape() != (self.rows, self.cols) || out.len() != self.nnz() {
            return false;
        }
        for j in 0..self.cols {
            let (s, e) = (self.colptr[j], self.colptr[j + 1]);
            let end = if self.upper {
                (j + 1).min(self.rows)
            } else {
                self.rows
            };
            let mut p = s;
            for i in 0..end {
                let v = m[(i, j)];
                if p < e && self.rowval[p] == i {
                    out[p] = v;
                    p += 1;
                } else if v != 0.0 {
                    return false;
                }
            }
        }
        true
    }
}

/// Relative KKT residuals of an answer `(U, λ)` of the QP (λ = signed multipliers of the input
/// rows: `λ_i > 0` on the upper bound, `< 0` on the lower).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct KktResiduals {
    /// `‖H U + q + Tᵀ λ‖∞ / max(1, ‖H U‖∞, ‖q‖∞, ‖Tᵀ λ‖∞)`.
    pub stationarity: f64,
    /// Largest bound violation of `u = T U + S u_prev`, over `max(1, max |bound|)`.
    pub primal: f64,
    /// `max_i |λ_i| · slack_i` on the side `λ_i` acts on, over `max(1, ‖λ‖∞) · max(1, ub − lb)`.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the three.
    pub fn max(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.complementarity)
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

/// The constrained QP of the MPC step: condensed problem, bounds over the horizon, optional
/// scheduled input gain.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstrainedQp {
    model: PredictionModel,
    form: QpForm,
    horizon: usize,
    bounds: InputBounds,
    lower_rep: Vec<f64>,
    upper_rep: Vec<f64>,
    schedule: Option<GainSchedule>,
    factors: Vec<f64>,
    scratch: Vec<f64>,
    /// The problem for the nominal `B_nk` (factored by the QR), shared by clones.
    nominal: Arc<Condensed>,
    condensed: Condensed,
    rescaled: u64,
    refactored: u64,
}

impl ConstrainedQp {
    /// Condense `form` for `model` (its `B_nk` is the nominal, unscheduled input matrix) over
    /// `horizon` steps with input `bounds`.
    pub fn new(
        model: PredictionModel,
        form: QpForm,
        horizon: usize,
        bounds: InputBounds,
    ) -> Result<Self, LawError> {
        let m = model.ninputs();
        if bounds.ninputs() != m {
            return Err(LawError::Bounds(format!(
                "bounds are given for {} inputs, the model has {m}",
                bounds.ninputs()
            )));
        }
        let condensed = Condensed::build(&model, &form, horizon)?;
        let nominal = Arc::new(condensed.clone());
        let lower_rep = bounds.lower().repeat(horizon);
        let upper_rep = bounds.upper().repeat(horizon);
        Ok(Self {
            model,
            form,
            horizon,
            bounds,
            lower_rep,
            upper_rep,
            schedule: None,
            factors: vec![1.0; m],
            scratch: vec![1.0; m],
            nominal,
            condensed,
            rescaled: 0,
            refactored: 0,
        })
    }

    /// Schedule the input gain (Sec. 4.2): from now on each step predicts with
    /// `B(u(k−1)) = B_nk · diag(k_i(|u_i(k−1)|)/k_i(0))`. The data stay those of the nominal
    /// `B_nk` (factors 1, as at `u = 0`) until the first step.
    pub fn with_schedule(mut self, schedule: GainSchedule) -> Result<Self, LawError> {
        let m = self.ninputs();
        if schedule.ninputs() != m {
            return Err(LawError::Schedule(format!(
                "{} tables for a model with {m} inputs",
                schedule.ninputs()
            )));
        }
        self.schedule = Some(schedule);
        Ok(self)
    }

    /// Drop the gain schedule: the data return to the nominal `B_nk` (rebuilt if the current
    /// factors are not all 1) and stay there.
    pub fn without_schedule(mut self) -> Result<Self, LawError> {
        if self.factors.iter().any(|f| *f != 1.0) {
            let ones = vec![1.0; self.ninputs()];
            self.rebuild_for(&ones)?;
        }
        self.schedule = None;
        Ok(self)
    }

    /// The model with the nominal `B_nk`.
    pub fn model(&self) -> &PredictionModel {
        &self.model
    }

    /// The cost form and weights.
    pub fn form(&self) -> &QpForm {
        &self.form
    }

    /// Whether this is the tracking form.
    pub fn is_tracking(&self) -> bool {
        matches!(self.form, QpForm::Tracking(_))
    }

    /// The current condensed problem (for the current scheduled `B`).
    pub fn condensed(&self) -> &Condensed {
        &self.condensed
    }

    /// The current condensed Hessian `H`.
    pub fn hessian(&self) -> &Mat {
        self.condensed.hessian()
    }

    /// The input bounds.
    pub fn bounds(&self) -> &InputBounds {
        &self.bounds
    }

    /// The gain schedule, if any.
    pub fn schedule(&self) -> Option<&GainSchedule> {
        self.schedule.as_ref()
    }

    /// The gain factors `k_i/k_i(0)` the current data were built with.
    pub fn factors(&self) -> &[f64] {
        &self.factors
    }

    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.model.ninputs()
    }

    /// Length of the state estimate (n_n + n_d).
    pub fn nstates(&self) -> usize {
        self.model.nstates()
    }

    /// Length `N·m` of the decision.
    pub fn ndecision(&self) -> usize {
        self.horizon * self.ninputs()
    }

    /// Length of the reference preview (`N·p` for tracking, 0 for the regulator).
    pub fn preview_len(&self) -> usize {
        if self.is_tracking() {
            self.horizon * self.model.n_controlled()
        } else {
            0
        }
    }

    /// Validate the per-step vectors: `x` (n_n + n_d), `u_prev` (m), reference (tracking:
    /// `N·p` or `p`; regulator: empty), output buffer (m); NaN/Inf is an error.
    pub fn check_step(
        &self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        u_out: &[f64],
    ) -> Result<(), LawError> {
        let check = |what: &'static str, v: &[f64], n: usize| -> Result<(), LawError> {
            if v.len() != n {
                return Err(LawError::Length {
                    what,
                    expected: n,
                    got: v.len(),
                });
            }
            if v.iter().any(|a| !a.is_finite()) {
                return Err(LawError::NonFiniteInput { what });
            }
            Ok(())
        };
        check("x", x, self.nstates())?;
        check("u_prev", u_prev, self.ninputs())?;
        let (preview, held) = (self.preview_len(), self.preview_len() / self.horizon);
        if reference.len() != preview && reference.len() != held {
            return Err(LawError::Reference {
                preview,
                held,
                got: reference.len(),
            });
        }
        check("reference", reference, reference.len())?;
        if u_out.len() != self.ninputs() {
            return Err(LawError::Length {
                what: "u_out",
                expected: self.ninputs(),
                got: u_out.len(),
            });
        }
        Ok(())
    }

    /// Rebuild the condensed problem for `B(u_prev)` if the scheduled gain factors changed
    /// (exact comparison); returns whether it was rebuilt. Without a schedule: nothing, false.
    pub fn apply_schedule(&mut self, u_prev: &[f64]) -> Result<bool, LawError> {
        let Some(schedule) = &self.schedule else {
            return Ok(false);
        };
        schedule.factors(u_prev, &mut self.scratch)?;
        if self.scratch == self.factors {
            return Ok(false);
        }
        self.rebuild_for(&self.scratch.clone())?;
        Ok(true)
    }

    /// Rebuild the condensed problem for the given gain factors (`B_nk · diag(factors)`): by
    /// rescaling the nominal problem ([`Condensed::scaled`], one Cholesky factorisation), or, when
    /// that factor would not be accurate enough, by condensing and QR-factoring the scaled model.
    pub fn rebuild_for(&mut self, factors: &[f64]) -> Result<(), LawError> {
        if factors.len() != self.ninputs() {
            return Err(LawError::Length {
                what: "gain factors",
                expected: self.ninputs(),
                got: factors.len(),
            });
        }
        if factors.iter().all(|f| *f == 1.0) {
            self.condensed = (*self.nominal).clone();
        } else if let Some(c) = self.nominal.scaled(factors)? {
            self.condensed = c;
            self.rescaled += 1;
        } else {
            let b = GainSchedule::scaled_input_matrix(self.model.b_nk(), factors)?;
            let scheduled = self.model.with_input_matrix(b)?;
            self.condensed = Condensed::build(&scheduled, &self.form, self.horizon)?;
            self.refactored += 1;
        }
        self.factors.copy_from_slice(factors);
        Ok(())
    }

    /// How many schedule rebuilds were done by rescaling (`.0`) and by a full QR re-condensation
    /// because the rescaled Hessian was too ill-conditioned for its Cholesky factor (`.1`).
    pub fn rebuild_counts(&self) -> (u64, u64) {
        (self.rescaled, self.refactored)
    }

    /// `q` of the condensed QP into `out` (N·m) without allocation (inputs as for
    /// [`check_step`](Self::check_step), which must have passed).
    pub fn linear_term_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        out: &mut [f64],
    ) -> Result<(), LawError> {
        match &self.condensed {
            Condensed::Regulator(p) => p.linear_term_into(x, out)?,
            Condensed::Tracking(p) => {
                if reference.len() == p.preview_len() {
                    p.linear_term_into(x, u_prev, reference, out)?
                } else {
                    p.linear_term_held_into(x, u_prev, reference, out)?
                }
            }
        }
        Ok(())
    }

    /// The unconstrained minimiser `U* = −H⁻¹ q` into `out` (the existing factor, no allocation).
    pub fn unconstrained_into(&self, q: &[f64], out: &mut [f64]) -> Result<(), LawError> {
        match &self.condensed {
            Condensed::Regulator(p) => p.solution_into(q, out)?,
            Condensed::Tracking(p) => p.solution_into(q, out)?,
        }
        Ok(())
    }

    /// The condensed cost `½ Uᵀ H U + qᵀ U` of a decision.
    pub fn objective(&self, decision: &[f64], q: &[f64]) -> Result<f64, LawError> {
        Ok(match &self.condensed {
            Condensed::Regulator(p) => p.objective(decision, q)?,
            Condensed::Tracking(p) => p.objective(decision, q)?,
        })
    }

    /// The least-squares (unconstrained) `u(k)` from the first-move gains into `out` (m):
    /// `u(0)` for the regulator, `u(k−1) + Δu(0)` for tracking. Not clipped.
    pub fn first_move_input_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        out: &mut [f64],
    ) -> Result<(), LawError> {
        match &self.condensed {
            Condensed::Regulator(p) => p.first_move_into(x, out)?,
            Condensed::Tracking(p) => {
                if reference.len() == p.preview_len() {
                    p.next_input_into(x, u_prev, reference, out)?
                } else {
                    p.next_input_held_into(x, u_prev, reference, out)?
                }
            }
        }
        Ok(())
    }

    /// The input sequence `u = T U + S u_prev` (N·m) without allocation.
    pub fn inputs_into(
        &self,
        decision: &[f64],
        u_prev: &[f64],
        out: &mut [f64],
    ) -> Result<(), LawError> {
        let up: &[f64] = if self.is_tracking() { u_prev } else { &[] };
        self.condensed.input_map().apply(decision, up, out)?;
        Ok(())
    }

    /// Whether an input sequence (N·m) satisfies the bounds at every step.
    pub fn sequence_within_bounds(&self, inputs: &[f64]) -> bool {
        inputs.len() == self.lower_rep.len()
            && inputs
                .iter()
                .zip(self.lower_rep.iter().zip(&self.upper_rep))
                .all(|(v, (l, h))| *v >= *l && *v <= *h)
    }

    fn effective(&self, f: Formulation) -> Formulation {
        if self.is_tracking() {
            f
        } else {
            Formulation::Decision
        }
    }

    /// Whether the solver's constraints in formulation `f` are a box on its variable (`A = I`):
    /// always for the regulator, for tracking in the `Inputs` form.
    pub fn is_box(&self, f: Formulation) -> bool {
        !self.is_tracking() || f == Formulation::Inputs
    }

    /// The solver's Hessian: `H` (Decision) or `Dᵀ H D` (Inputs), dense symmetric.
    pub fn solver_hessian(&self, f: Formulation) -> Mat {
        let h = self.hessian();
        if self.effective(f) == Formulation::Decision {
            return h.clone();
        }
        let (n, m) = (h.nrows(), self.ninputs());
        // H D: column b = H col b − H col b+m (if it exists); then Dᵀ (H D): rows likewise
        let mut hd = h.clone();
        for b in 0..n {
            if b + m < n {
                for r in 0..n {
                    hd[(r, b)] = h[(r, b)] - h[(r, b + m)];
                }
            }
        }
        let mut out = hd.clone();
        for a in 0..n {
            if a + m < n {
                for c in 0..n {
                    out[(a, c)] = hd[(a, c)] - hd[(a + m, c)];
                }
            }
        }
        // exact symmetry (the differences are formed in different orders)
        for a in 0..n {
            for c in a + 1..n {
                let v = 0.5 * (out[(a, c)] + out[(c, a)]);
                out[(a, c)] = v;
                out[(c, a)] = v;
            }
        }
        out
    }

    /// The solver's constraint rows: `T` (Decision) or `I` (Inputs), N·m × N·m.
    pub fn solver_constraints(&self, f: Formulation) -> Csc {
        let t = match self.effective(f) {
            Formulation::Decision => self.condensed.input_map().decision_matrix(),
            Formulation::Inputs => {
                InputMap::new(InputMapKind::Identity, self.ninputs(), self.horizon)
                    .decision_matrix()
            }
        };
        Csc::from_dense(&t, false)
    }

    /// The solver's linear term from the condensed `q`: `q` (Decision) or
    /// `Dᵀ (q − H E₀ u_prev)` (Inputs), without allocation.
    pub fn solver_linear_into(&self, f: Formulation, q: &[f64], u_prev: &[f64], out: &mut [f64]) {
        let n = q.len();
        if self.effective(f) == Formulation::Decision {
            out.copy_from_slice(q);
            return;
        }
        let m = self.ninputs();
        let h = self.hessian();
        let hs = h.as_slice();
        // v = q − H[:, 0..m] u_prev, kept in out
        out.copy_from_slice(q);
        for (k, u) in u_prev.iter().enumerate() {
            let col = &hs[k * n..(k + 1) * n];
            for (o, c) in out.iter_mut().zip(col) {
                *o -= c * u;
            }
        }
        // Dᵀ v: out[a] = v[a] − v[a+m]
        for a in 0..n {
            if a + m < n {
                out[a] -= out[a + m];
            }
        }
    }

    /// The solver's row limits `lo ≤ A v ≤ hi`: `lb − S u_prev`, `ub − S u_prev` (Decision) or
    /// `lb`, `ub` (Inputs), repeated over the horizon, without allocation.
    pub fn solver_bounds_into(
        &self,
        f: Formulation,
        u_prev: &[f64],
        lo: &mut [f64],
        hi: &mut [f64],
    ) {
        lo.copy_from_slice(&self.lower_rep);
        hi.copy_from_slice(&self.upper_rep);
        if self.effective(f) == Formulation::Decision && self.is_tracking() {
            let m = self.ninputs();
            for (i, (l, h)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
                *l -= u_prev[i % m];
                *h -= u_prev[i % m];
            }
        }
    }

    /// The condensed decision from the solver's variable: identity (Decision) or
    /// `U = D w − E₀ u_prev` (Inputs).
    pub fn decision_from_solver(&self, f: Formulation, v: &[f64], u_prev: &[f64], out: &mut [f64]) {
        if self.effective(f) == Formulation::Decision {
            out.copy_from_slice(v);
            return;
        }
        let m = self.ninputs();
        for a in 0..v.len() {
            out[a] = if a >= m {
                v[a] - v[a - m]
            } else {
                v[a] - u_prev[a]
            };
        }
    }

    /// The solver's variable from a condensed decision (for warm starts): identity or
    /// `w = T U + S u_prev`.
    pub fn solver_from_decision(
        &self,
        f: Formulation,
        decision: &[f64],
        u_prev: &[f64],
        out: &mut [f64],
    ) -> Result<(), LawError> {
        if self.effective(f) == Formulation::Decision {
            out.copy_from_slice(decision);
            Ok(())
        } else {
            self.inputs_into(decision, u_prev, out)
        }
    }

    /// `Tᵀ λ` into `out` (N·m): `λ` itself for the regulator, suffix sums per input for tracking.
    pub fn transpose_constraints_into(&self, lambda: &[f64], out: &mut [f64]) {
        out.copy_from_slice(lambda);
        if self.is_tracking() {
            let m = self.ninputs();
            for a in (0..lambda.len().saturating_sub(m)).rev() {
                out[a] += out[a + m];
            }
        }
    }

    /// Relative KKT residuals of `(decision, λ)` for the linear term `q` and `u_prev`
    /// (diagnostics; allocates).
    pub fn kkt_residuals(
        &self,
        decision: &[f64],
        q: &[f64],
        u_prev: &[f64],
        lambda: &[f64],
    ) -> Result<KktResiduals, LawError> {
        let n = self.ndecision();
        for (what, v) in [("decision", decision), ("q", q), ("multipliers", lambda)] {
            if v.len() != n {
                return Err(LawError::Length {
                    what,
                    expected: n,
                    got: v.len(),
                });
            }
        }
        let h = self.hessian();
        let hu = h * nalgebra::DVector::from_column_slice(decision);
        let mut tl = vec![0.0; n];
        self.transpose_constraints_into(lambda, &mut tl);
        let mut grad = vec![0.0; n];
        for i in 0..n {
            grad[i] = hu[i] + q[i] + tl[i];
        }
        let scale = 1f64.max(hu.amax()).max(inf_norm(q)).max(inf_norm(&tl));
        let stationarity = inf_norm(&grad) / scale;
        let mut w = vec![0.0; n];
        self.inputs_into(decision, u_prev, &mut w)?;
        let bscale = self
            .lower_rep
            .iter()
            .chain(&self.upper_rep)
            .fold(1f64, |a, b| a.max(b.abs()));
        let range = self
            .lower_rep
            .iter()
            .zip(&self.upper_rep)
            .fold(1f64, |a, (l, h)| a.max(h - l));
        let lscale = 1f64.max(inf_norm(lambda));
        let mut primal = 0f64;
        let mut comp = 0f64;
        for i in 0..n {
            let (l, h) = (self.lower_rep[i], self.upper_rep[i]);
            primal = primal.max(w[i] - h).max(l - w[i]);
            let slack = if lambda[i] >= 0.0 { h - w[i] } else { w[i] - l };
            comp = comp.max((lambda[i].abs() * slack).abs());
        }
        Ok(KktResiduals {
            stationarity,
            primal: primal.max(0.0) / bscale,
            complementarity: comp / (lscale * range),
        })
    }
}

/// In-place Cholesky `A = L Lᵀ` of the leading `n×n` block of `a` (column-major, lower part
/// used and overwritten); left-looking by columns, skipping zero multipliers (so a matrix that
/// is block diagonal up to a permutation costs only its blocks). False on a non-positive pivot.
fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        for k in 0..j {
            let ljk = a[k * n + j];
            if ljk != 0.0 {
                let (left, right) = a.split_at_mut(j * n);
                let colk = &left[k * n + j..k * n + n];
                let colj = &mut right[j..n];
                for (x, y) in colj.iter_mut().zip(colk) {
                    *x -= ljk * y;
                }
            }
        }
        let d = a[j * n + j];
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        for x in &mut a[j * n + j..j * n + n] {
            *x /= d;
        }
    }
    true
}

/// Solve `L Lᵀ x = b` in place with the factor of [`cholesky_in_place`].
fn cholesky_solve_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    for j in 0..n {
        b[j] /= l[j * n + j];
        let bj = b[j];
        for (bi, lij) in b[j + 1..n].iter_mut().zip(&l[j * n + j + 1..j * n + n]) {
            *bi -= lij * bj;
        }
    }
    for j in (0..n).rev() {
        let s: f64 = l[j * n + j + 1..j * n + n]
            .iter()
            .zip(&b[j + 1..n])
            .map(|(a, x)| a * x)
            .sum();
        b[j] = (b[j] - s) / l[j * n + j];
    }
}

/// Active-set polish of a box-constrained QP `min ½ vᵀ P v + cᵀ v`, `lo ≤ v ≤ hi` (the
/// constrained MPC step in a box formulation): given a guess of which bounds are active (from an
/// interior-point answer), fix those variables at their bounds, solve the reduced equality
/// system `P_FF v_F = −(c_F + P_FA v_A)` by Cholesky, and accept the result only if it is an
/// exact KKT point: `v_F` within the bounds and the multipliers `λ_A = −(P v + c)_A` of the
/// right sign (`≥ 0` on upper, `≤ 0` on lower bounds). Up to three corrective passes
/// (wrong-sign multipliers freed, violated free variables fixed) are tried. Buffers are preallocated.
#[derive(Clone, Debug)]
pub struct BoxPolisher {
    n: usize,
    side: Vec<i8>,
    free: Vec<usize>,
    chol: Vec<f64>,
    rhs: Vec<f64>,
    v: Vec<f64>,
    lambda: Vec<f64>,
}

/// Relative tolerance of the polish's feasibility and multiplier-sign checks.
const POLISH_TOL: f64 = 1e-9;
/// Passes of the polish (the first from the guess, then corrective ones).
const POLISH_PASSES: usize = 4;

impl BoxPolisher {
    /// Buffers for `n` variables.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            side: vec![0; n],
            free: Vec::with_capacity(n),
            chol: vec![0.0; n * n],
            rhs: vec![0.0; n],
            v: vec![0.0; n],
            lambda: vec![0.0; n],
        }
    }

    /// The active-set guess to fill before [`polish`](Self::polish): `+1` upper bound active,
    /// `−1` lower, `0` free.
    pub fn side_mut(&mut self) -> &mut [i8] {
        &mut self.side
    }

    /// The active set of the last pass (after a successful polish: the optimum's).
    pub fn side(&self) -> &[i8] {
        &self.side
    }

    /// The polished solution (valid after `polish` returned true).
    pub fn solution(&self) -> &[f64] {
        &self.v
    }

    /// Its signed multipliers `λ = −(P v + c)` on the active variables, 0 on the free ones.
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// Polish from the current guess; true if an exact KKT point was found.
    pub fn polish(&mut self, p: &Mat, c: &[f64], lo: &[f64], hi: &[f64]) -> bool {
        self.polish_passes(p, c, lo, hi, POLISH_PASSES)
    }

    /// [`polish`](Self::polish) with at most `passes` passes (each one Cholesky factorisation).
    pub fn polish_passes(
        &mut self,
        p: &Mat,
        c: &[f64],
        lo: &[f64],
        hi: &[f64],
        passes: usize,
    ) -> bool {
        (0..passes).any(|_| self.try_once(p, c, lo, hi).is_ok())
    }

    fn try_once(&mut self, p: &Mat, c: &[f64], lo: &[f64], hi: &[f64]) -> Result<(), ()> {
        let n = self.n;
        self.free.clear();
        for i in 0..n {
            match self.side[i] {
                1 => self.v[i] = hi[i],
                -1 => self.v[i] = lo[i],
                _ => self.free.push(i),
            }
        }
        let nf = self.free.len();
        let ps = p.as_slice();
        if nf > 0 {
            // rhs_F = −(c_F + P_FA v_A); chol = P_FF
            for (a, &i) in self.free.iter().enumerate() {
                let mut r = -c[i];
                for j in 0..n {
                    if self.side[j] != 0 {
                        r -= ps[j * n + i] * self.v[j];
                    }
                }
                self.rhs[a] = r;
                for (b, &j) in self.free.iter().enumerate() {
                    self.chol[b * nf + a] = ps[j * n + i];
                }
            }
            if !cholesky_in_place(&mut self.chol[..nf * nf], nf) {
                return Err(());
            }
            cholesky_solve_in_place(&self.chol[..nf * nf], nf, &mut self.rhs[..nf]);
            for (a, &i) in self.free.iter().enumerate() {
                self.v[i] = self.rhs[a];
            }
        }
        // multipliers and checks
        let scale = c.iter().fold(1f64, |a, x| a.max(x.abs()));
        let mut ok = true;
        for i in 0..n {
            let g: f64 = ps[i * n..(i + 1) * n]
                .iter()
                .zip(&self.v)
                .map(|(a, x)| a * x)
                .sum::<f64>()
                + c[i];
            let range = hi[i] - lo[i];
            match self.side[i] {
                0 => {
                    self.lambda[i] = 0.0;
                    let tol = POLISH_TOL * range;
                    if self.v[i] > hi[i] + tol {
                        self.side[i] = 1;
                        ok = false;
                    } else if self.v[i] < lo[i] - tol {
                        self.side[i] = -1;
                        ok = false;
                    } else {
                        self.v[i] = self.v[i].clamp(lo[i], hi[i]);
                    }
                }
                s => {
                    let lam = -g;
                    self.lambda[i] = lam;
                    if (s as f64) * lam < -POLISH_TOL * scale {
                        self.side[i] = 0;
                        ok = false;
                    }
                }
            }
        }
        if ok && self.v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(())
        }
    }
}
