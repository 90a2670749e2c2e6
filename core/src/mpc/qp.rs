//! The constrained QP of one MPC step (METHOD §4, "constrained form"):
//! `min ½ Uᵀ H U + qᵀ U` subject to `lb − S u_prev ≤ T U ≤ ub − S u_prev`, i.e. the input bounds
//! `lb ≤ u(i) ≤ ub` for every `i = 0..N−1` of the horizon, with `u = T U + S u_prev` the
//! [`InputMap`] (regulator: `T = I`, `S = 0`, a box on `U`; tracking: cumulative sums).
//!
//! [`ConstrainedQp`] owns the condensed problem (rebuilt when a scheduled input gain changes),
//! the bounds, and the solver-neutral data the QP backends need: the Hessian and constraint
//! matrix for either choice of solver variables ([`QpVariables`]), in sparse column storage
//! ([`Csc`](super::Csc)), and the per-step linear term and bounds. The KKT residuals of an
//! answer are in `kkt.rs` ([`KktResiduals`](super::KktResiduals)).

use super::csc::Csc;
use super::schedule::GainSchedule;
use super::split::InputSplit;
use super::{
    FirstMoveGains, HessianFactor, InputBounds, InputMap, InputMapKind, LawError, Limits,
    LimitsOverride, MpcError, OutputBounds, PredictionModel, RateBounds, RegulatorQp,
    RegulatorWeights, TrackingQp, TrackingWeights,
};
use crate::lti::Mat;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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
    /// Estimated heap bytes of the condensed problem: its matrices, factor and gains.
    pub fn heap_bytes(&self) -> usize {
        match self {
            Self::Regulator(q) => q.heap_bytes(),
            Self::Tracking(q) => q.heap_bytes(),
        }
    }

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

/// How the QP is handed to a solver: which variables the solver sees (the condensed decision,
/// or the input sequence).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum QpVariables {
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

/// The constrained QP of the MPC step: condensed problem, bounds over the horizon, optional
/// scheduled input gain.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstrainedQp {
    model: PredictionModel,
    form: QpForm,
    horizon: usize,
    /// The tuned limits.
    limits: Limits,
    /// The limits of the next step (the tuned ones, or a per-step override).
    step_limits: Limits,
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
    /// The nominal tracking Hessian split by input (scheduled first moves without a rebuild).
    split: Option<Arc<InputSplit>>,
    split_scratch: Vec<f64>,
    split_steps: u64,
}

/// One pair of bounds per input of `model`.
fn check_bound_inputs(model: &PredictionModel, bounds: &InputBounds) -> Result<(), LawError> {
    let m = model.ninputs();
    if bounds.ninputs() == m {
        Ok(())
    } else {
        Err(LawError::Bounds(format!(
            "bounds are given for {} inputs, the model has {m}",
            bounds.ninputs()
        )))
    }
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
        check_bound_inputs(&model, &bounds)?;
        let condensed = Condensed::build(&model, &form, horizon)?;
        Self::from_condensed(model, form, horizon, bounds, condensed)
    }

    /// As [`Self::new`] with `condensed` already built by `Condensed::build(&model, &form,
    /// horizon)` (a tuned controller's law): the problem is not condensed a second time.
    pub fn from_condensed(
        model: PredictionModel,
        form: QpForm,
        horizon: usize,
        bounds: InputBounds,
        condensed: Condensed,
    ) -> Result<Self, LawError> {
        check_bound_inputs(&model, &bounds)?;
        let m = model.ninputs();
        // the per-input split of a tracking Hessian without cross-input entries (§9.1): the QP
        // laws' split stage (§9.2) uses it with or without a schedule
        let split = match &condensed {
            Condensed::Tracking(p) => InputSplit::of(p, &model).map(Arc::new),
            Condensed::Regulator(_) => None,
        };
        let split_scratch = vec![0.0; split.as_ref().map_or(0, |s| s.horizon())];
        let nominal = Arc::new(condensed.clone());
        let lower_rep = bounds.lower().repeat(horizon);
        let upper_rep = bounds.upper().repeat(horizon);
        Ok(Self {
            model,
            form,
            horizon,
            limits: Limits::inputs(bounds.clone()),
            step_limits: Limits::inputs(bounds.clone()),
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
            split,
            split_scratch,
            split_steps: 0,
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

    /// Add rate and output limits to the input box (docs/method.md §16): from now on the QP has
    /// their rows (and one slack variable per softened output limit).
    pub fn with_limits(
        mut self,
        rate: Option<RateBounds>,
        output: Option<OutputBounds>,
    ) -> Result<Self, LawError> {
        let m = self.ninputs();
        if let Some(r) = &rate {
            if r.ninputs() != m {
                return Err(LawError::Bounds(format!(
                    "rate limits are given for {} inputs, the model has {m}",
                    r.ninputs()
                )));
            }
        }
        if let Some(o) = &output {
            let p = self.model.n_controlled();
            if o.noutputs() != p {
                return Err(LawError::Bounds(format!(
                    "output limits are given for {} controlled outputs, the model has {p}",
                    o.noutputs()
                )));
            }
            o.window(self.horizon)?;
        }
        self.limits = Limits {
            input: self.bounds.clone(),
            rate,
            output,
        };
        self.step_limits = self.limits.clone();
        Ok(self)
    }

    /// The tuned limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The limits the next step uses.
    pub fn step_limits(&self) -> &Limits {
        &self.step_limits
    }

    /// Replace parts of the tuned limits from the next step on (`None`: the tuned limits). An
    /// override that does not fit the tuned structure is refused (field path, reason) and
    /// changes nothing (see [`LimitsOverride`]).
    pub fn set_step_limits(&mut self, limits: Option<&LimitsOverride>) -> Result<(), LawError> {
        let next = self.resolve_limits(limits)?;
        if next.input != self.bounds {
            self.lower_rep = next.input.lower().repeat(self.horizon);
            self.upper_rep = next.input.upper().repeat(self.horizon);
            self.bounds = next.input.clone();
        }
        self.step_limits = next;
        Ok(())
    }

    /// The limits a step would use with `limits` (see [`Self::set_step_limits`]), without using them.
    pub fn resolve_limits(&self, limits: Option<&LimitsOverride>) -> Result<Limits, LawError> {
        Ok(match limits {
            None => self.limits.clone(),
            Some(o) => {
                let l = o
                    .apply(&self.limits)
                    .map_err(|(field, reason)| LawError::Override { field, reason })?;
                if let Some(out) = &l.output {
                    out.window(self.horizon).map_err(|e| LawError::Override {
                        field: "bounds.output",
                        reason: e.to_string(),
                    })?;
                }
                l
            }
        })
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

    /// Estimated heap bytes: the condensed problem and its nominal copy.
    pub fn heap_bytes(&self) -> usize {
        self.condensed.heap_bytes()
            + self.nominal.heap_bytes()
            + self.split.as_ref().map_or(0, |s| s.heap_bytes())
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

    /// The scheduled first input `u(k)` for `B(u(k−1))` by the per-input split of the nominal
    /// Hessian ([`InputSplit`], no rebuild, no factorisation), when the gain factors differ from
    /// those of the current data and the Hessian splits; `Ok(false)` otherwise (nothing written:
    /// rebuild with [`apply_schedule`](Self::apply_schedule) as before). Inputs as for
    /// [`check_step`](Self::check_step), which must have passed.
    pub fn scheduled_input_into(
        &mut self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        out: &mut [f64],
    ) -> Result<bool, LawError> {
        let (Some(schedule), Some(split), Condensed::Tracking(p)) =
            (&self.schedule, &self.split, &self.condensed)
        else {
            return Ok(false);
        };
        schedule.factors(u_prev, &mut self.scratch)?;
        if self.scratch == self.factors {
            return Ok(false);
        }
        let held = reference.len() != p.preview_len();
        let t = &mut self.split_scratch;
        if !split.increment_into(&self.scratch, x, u_prev, reference, held, t, out)? {
            return Ok(false);
        }
        for (o, u) in out.iter_mut().zip(u_prev) {
            *o += u;
        }
        self.split_steps += 1;
        Ok(true)
    }

    /// The split and the gain factors of `B(u_prev)` (all 1 without a schedule) when the
    /// Hessian splits by input (§9.2); `None` otherwise (the step takes
    /// [`apply_schedule`](Self::apply_schedule) and the law's solver).
    pub(crate) fn split_step(
        &mut self,
        u_prev: &[f64],
    ) -> Result<Option<(&InputSplit, &[f64])>, LawError> {
        let (Some(split), Condensed::Tracking(_)) = (&self.split, &self.condensed) else {
            return Ok(None);
        };
        match &self.schedule {
            Some(schedule) => schedule.factors(u_prev, &mut self.scratch)?,
            None => self.scratch.iter_mut().for_each(|f| *f = 1.0),
        }
        Ok(Some((split, &self.scratch)))
    }

    /// The per-input split of the Hessian, when it has one.
    pub(crate) fn input_split(&self) -> Option<&InputSplit> {
        self.split.as_deref()
    }

    /// How many scheduled first moves came from the per-input split without a rebuild.
    pub fn split_steps(&self) -> u64 {
        self.split_steps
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

    /// The bounds repeated over the horizon, `(lower, upper)`, N·m each.
    pub(crate) fn horizon_bounds(&self) -> (&[f64], &[f64]) {
        (&self.lower_rep, &self.upper_rep)
    }

    /// Whether an input sequence (N·m) satisfies the bounds at every step.
    pub fn sequence_within_bounds(&self, inputs: &[f64]) -> bool {
        inputs.len() == self.lower_rep.len()
            && inputs
                .iter()
                .zip(self.lower_rep.iter().zip(&self.upper_rep))
                .all(|(v, (l, h))| *v >= *l && *v <= *h)
    }

    fn effective(&self, f: QpVariables) -> QpVariables {
        if self.is_tracking() {
            f
        } else {
            QpVariables::Decision
        }
    }

    /// Whether the solver's constraints in formulation `f` are a box on its variable (`A = I`):
    /// always for the regulator, for tracking in the `Inputs` form.
    pub fn is_box(&self, f: QpVariables) -> bool {
        !self.is_tracking() || f == QpVariables::Inputs
    }

    /// The solver's Hessian: `H` (Decision) or `Dᵀ H D` (Inputs), dense symmetric.
    pub fn solver_hessian(&self, f: QpVariables) -> Mat {
        let h = self.hessian();
        if self.effective(f) == QpVariables::Decision {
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
    pub fn solver_constraints(&self, f: QpVariables) -> Csc {
        let t = match self.effective(f) {
            QpVariables::Decision => self.condensed.input_map().decision_matrix(),
            QpVariables::Inputs => {
                InputMap::new(InputMapKind::Identity, self.ninputs(), self.horizon)
                    .decision_matrix()
            }
        };
        Csc::from_dense(&t, false)
    }

    /// The solver's linear term from the condensed `q`: `q` (Decision) or
    /// `Dᵀ (q − H E₀ u_prev)` (Inputs), without allocation.
    pub fn solver_linear_into(&self, f: QpVariables, q: &[f64], u_prev: &[f64], out: &mut [f64]) {
        let n = q.len();
        if self.effective(f) == QpVariables::Decision {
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
        f: QpVariables,
        u_prev: &[f64],
        lo: &mut [f64],
        hi: &mut [f64],
    ) {
        lo.copy_from_slice(&self.lower_rep);
        hi.copy_from_slice(&self.upper_rep);
        if self.effective(f) == QpVariables::Decision && self.is_tracking() {
            let m = self.ninputs();
            for (i, (l, h)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
                *l -= u_prev[i % m];
                *h -= u_prev[i % m];
            }
        }
    }

    /// The condensed decision from the solver's variable: identity (Decision) or
    /// `U = D w − E₀ u_prev` (Inputs).
    pub fn decision_from_solver(&self, f: QpVariables, v: &[f64], u_prev: &[f64], out: &mut [f64]) {
        if self.effective(f) == QpVariables::Decision {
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
        f: QpVariables,
        decision: &[f64],
        u_prev: &[f64],
        out: &mut [f64],
    ) -> Result<(), LawError> {
        if self.effective(f) == QpVariables::Decision {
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
}
