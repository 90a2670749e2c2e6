//! The tuning method (docs/method.md §2–§6): one plant and spec in, a complete output-feedback MPC out,
//! with the evidence that it does what the frequency-domain design promised.
//!
//! `design` (J(s) by loop shaping, or a Kalman baseline) → `discretize` (ZOH of the augmented
//! observer, or Tustin of J) → `weights` (Q = CᵀC, R = ρI, P = DARE; first-move gains by a Cholesky
//! solve of the condensed Hessian) → `analysis` (DFL, AFL, `ltr_error`, margins, poles).

pub mod analysis;
pub mod discretize;
pub(crate) mod limits_serde;
pub mod observer;
pub mod recovery;
pub mod types;
mod validate;

use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::deadline::{Deadline, Expired};
use crate::error::FieldError;
use crate::loopshape::LoopShapeError;
use crate::lti::{self, LtiError, Mat};
use crate::mpc::split::InputSplit;
use crate::mpc::{
    Condensed, GainSchedule, InputBlock, MpcError, PredictionModel, RegulatorQp, RegulatorWeights,
    TrackingQp, TrackingWeights,
};
use crate::riccati;

pub use crate::error::MAX_MAGNITUDE;
pub use analysis::{DiskMargin, LoopSweep};
pub use observer::{DiscreteObserver, LoopShapedJ};
pub use recovery::{Peak, RecoveryMetrics};
pub use types::*;
pub use validate::{input_bounds, input_bounds_at, output_bounds, rate_bounds, validate};

/// Why a tuning request was refused, in the terms a control engineer uses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TuningError {
    /// Malformed input: the field (path as in the API, e.g. `spec.sample_time`) and why.
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// Well-formed input the method cannot serve.
    #[error("{0}")]
    Precondition(String),
    /// The loop-shaping design failed.
    #[error("observer loop shaping: {0}")]
    LoopShape(#[from] LoopShapeError),
    /// A linear-systems routine failed.
    #[error("{0}")]
    Lti(#[from] LtiError),
    /// The MPC layer refused the data.
    #[error("MPC: {0}")]
    Mpc(#[from] MpcError),
    /// Numerical trouble.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The caller's deadline passed first (the tuning stopped).
    #[error("tuning {0}")]
    Expired(#[from] Expired),
}

impl TuningError {
    /// True when the request itself is malformed (INVALID_ARGUMENT); otherwise the method cannot
    /// serve well-formed input (FAILED_PRECONDITION).
    pub fn is_invalid_argument(&self) -> bool {
        matches!(self, TuningError::Invalid(_))
    }
}

/// Figures of the design and of the loops it produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// γ_min of the loop-shaping synthesis (0 for a Kalman observer).
    pub gamma_min: f64,
    /// γ of the design (0 for a Kalman observer).
    pub gamma: f64,
    /// The achieved ‖[I; Ks](I + Gs Ks)⁻¹[I, Gs]‖∞ (0 for a Kalman observer).
    pub achieved_margin: f64,
    /// `max σ̄(Φ_DFL(e^{jωTs}) − Φ_DFL(jω))`, ω ≤ π/(10Ts) (0 for a Kalman observer).
    pub dfl_discretization_error: f64,
    /// Eigenvalues of the observer error dynamics `A − L C` (discrete).
    pub observer_poles: Vec<Complex64>,
    /// Poles of plant + unconstrained controller (discrete).
    pub closed_loop_poles: Vec<Complex64>,
    /// The loop sweep with the chosen estimate (absent when tuned without the sweep).
    pub sweep: Option<LoopSweep>,
    /// `ltr_error` with the other estimate (predicted when filtered is chosen, and vice versa).
    pub ltr_error_other_estimate: Option<f64>,
    /// What recovers and what cannot, on the sweep's grid (docs/method.md §6; absent without it).
    #[serde(default)]
    pub recovery: Option<RecoveryMetrics>,
    /// Things the user should know.
    pub warnings: Vec<String>,
}

/// A tuned output-feedback MPC: everything needed to run it and to judge it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TunedController {
    /// The plant as given.
    pub plant: Plant,
    /// The spec as given.
    pub spec: TuningSpec,
    /// The discrete observer and disturbance model (eq. 8).
    pub observer: DiscreteObserver,
    /// The loop-shaped J(s) (absent for Kalman observers).
    pub j: Option<LoopShapedJ>,
    /// The condensed MPC of the chosen formulation (regulator eqs. 5/6, tracking eqs. 14–16).
    pub law: Condensed,
    /// State (or output-error) weight: `Q = C_measᵀ C_meas` (regulator) or `Q_z` (tracking).
    pub q: Mat,
    /// Input (or increment) weight `R = ρ I`.
    pub r: Mat,
    /// Terminal weight: `P` = DARE (regulator) or `P_z` (tracking).
    pub p: Mat,
    /// Diagnostics.
    pub diagnostics: Diagnostics,
}

impl TunedController {
    /// The prediction model of the MPC (§4): the observer's `A_nk, B_nk, X_k, A_dk` with the
    /// plant's `C_meas`, `C_control`, the observer's `C_dk` mapped onto z, and the regulator's
    /// steady-state target.
    pub fn prediction_model(&self) -> Result<PredictionModel, MpcError> {
        prediction_model(&self.observer, &self.plant)
    }

    /// The plant's input-gain tables as a [`GainSchedule`] (`None` without tables).
    pub fn gain_schedule(&self) -> Result<Option<GainSchedule>, crate::mpc::LawError> {
        if self.plant.input_gain.is_empty() {
            return Ok(None);
        }
        let tables = self
            .plant
            .input_gain
            .iter()
            .map(|t| (t.abs_input.clone(), t.relative_gain.clone()))
            .collect();
        GainSchedule::new(tables).map(Some)
    }

    /// The per-input blocks of the scheduled law (docs/method.md §9.1, docs/controller.md): for a
    /// plant with gain tables whose tracking Hessian splits by input (no cross-input entry, `R`
    /// diagonal); `None` otherwise (the service then rebuilds the condensed problem per step).
    pub fn input_blocks(&self) -> Option<Vec<InputBlock>> {
        if self.plant.input_gain.is_empty() {
            return None;
        }
        let Condensed::Tracking(qp) = &self.law else {
            return None;
        };
        let model = self.prediction_model().ok()?;
        InputSplit::of(qp, &model).map(|s| s.blocks())
    }
}

/// The prediction model of the discrete observer and the plant's output maps (§4).
fn prediction_model(
    observer: &DiscreteObserver,
    plant: &Plant,
) -> Result<PredictionModel, MpcError> {
    PredictionModel::new(
        observer.a_nk.clone(),
        observer.b_nk.clone(),
        observer.x_k.clone(),
        observer.a_dk.clone(),
        plant.c_meas.clone(),
        plant.c_control.clone(),
    )?
    .with_measured_disturbance(&observer.c_dk)
    .map(|m| m.with_steady_state_target(true))
}

/// An MPC error as a tuning error, a passed deadline as [`TuningError::Expired`].
fn expired_first(e: MpcError) -> TuningError {
    match e {
        MpcError::Expired(x) => TuningError::Expired(x),
        e => TuningError::Mpc(e),
    }
}

/// Number of points of the loop sweep.
pub const SWEEP_POINTS: usize = 200;

/// Tune, including the loop sweep on a log grid up to Nyquist (what `Tune` returns).
pub fn tune(plant: &Plant, spec: &TuningSpec) -> Result<TunedController, TuningError> {
    tune_by(plant, spec, Deadline::none())
}

/// [`tune`] that stops with [`TuningError::Expired`] once `deadline` has passed (checked between
/// the stages and at each frequency of the sweeps).
pub fn tune_by(
    plant: &Plant,
    spec: &TuningSpec,
    deadline: Deadline,
) -> Result<TunedController, TuningError> {
    let mut ctrl = tune_without_sweep_by(plant, spec, deadline)?;
    let lo = match &spec.observer {
        ObserverSpec::LoopShaping { bandwidth, .. } => 1e-2 * bandwidth,
        ObserverSpec::Kalman { .. } => 1e-4 * std::f64::consts::PI / spec.sample_time,
    };
    let grid = analysis::nyquist_grid(lo, spec.sample_time, SWEEP_POINTS);
    let gains = ctrl.law.gains();
    let k_u = analysis::controller_map(&ctrl.observer, gains, spec.estimate)?;
    deadline.check()?;
    let sweep = analysis::sweep_by(&ctrl.observer, &k_u, &grid, deadline)?;
    let other = match spec.estimate {
        EstimateForm::Filtered => EstimateForm::Predicted,
        EstimateForm::Predicted => EstimateForm::Filtered,
    };
    let k_other = analysis::controller_map(&ctrl.observer, gains, other)?;
    // The other estimate's loop may be unstable or singular somewhere; report what can be computed.
    ctrl.diagnostics.ltr_error_other_estimate =
        match analysis::sweep_by(&ctrl.observer, &k_other, &grid, deadline) {
            Ok(s) => Some(s.ltr_error),
            Err(TuningError::Expired(e)) => return Err(e.into()),
            Err(_) => None,
        };
    let rec = recovery::recovery(&ctrl.observer, &plant.c_control, &k_u, &grid, deadline)?;
    ctrl.diagnostics
        .warnings
        .extend(structural_bound_warning(&rec, plant));
    ctrl.diagnostics.recovery = Some(rec);
    ctrl.diagnostics.sweep = Some(sweep);
    Ok(ctrl)
}

/// Tune without the frequency sweep: design, discretisation, weights, gains, poles.
pub fn tune_without_sweep(
    plant: &Plant,
    spec: &TuningSpec,
) -> Result<TunedController, TuningError> {
    tune_without_sweep_by(plant, spec, Deadline::none())
}

/// Above this γ_min a loop-shaping design is flagged (a coprime-factor margin below 0.25).
const GAMMA_MIN_WARN: f64 = 4.0;

/// The warning for right-half-plane transmission zeros of the measured plant `(A, B, C_meas)`:
/// loop-transfer recovery cannot be exact then (docs/method.md §6). `None` without such zeros (or
/// when the zeros cannot be computed reliably).
fn rhp_zero_warning(plant: &Plant) -> Option<String> {
    let (l, m) = (plant.c_meas.nrows(), plant.ninputs());
    let sys = lti::StateSpace::new(
        plant.a.clone(),
        plant.b.clone(),
        plant.c_meas.clone(),
        Mat::zeros(l, m),
        lti::Domain::Continuous,
    )
    .ok()?;
    let rhp: Vec<Complex64> = lti::zeros(&sys)
        .ok()?
        .into_iter()
        .filter(|z| z.re > 1e-9 * (1.0 + z.norm()))
        .collect();
    if rhp.is_empty() {
        return None;
    }
    let list: Vec<String> = rhp
        .iter()
        .take(4)
        .map(|z| {
            if z.im.abs() <= 1e-12 * (1.0 + z.norm()) {
                format!("{:.4}", z.re)
            } else {
                format!("{:.4}{:+.4}i", z.re, z.im)
            }
        })
        .collect();
    Some(format!(
        "the plant (measured outputs) has {} right-half-plane zero(s) at s = {}{}: loop-transfer \
         recovery cannot be exact (e_LTR stays above zero as ρ → 0)",
        rhp.len(),
        list.join(", "),
        if rhp.len() > 4 { ", …" } else { "" }
    ))
}

/// e_LTR within this factor of its structural bound is flagged as at the bound.
const AT_BOUND_FACTOR: f64 = 1.05;

/// The warning when e_LTR is at its structural bound `max_ω σ_{m+1}(T_DFL)` (non-square plants,
/// docs/method.md §6): no ρ brings it lower. `None` when below the factor or the bound is ~0.
fn structural_bound_warning(rec: &RecoveryMetrics, plant: &Plant) -> Option<String> {
    let bound = rec.structural_bound?;
    let e = rec.ltr_error.value;
    if !(bound.value > 1e-3 && e <= AT_BOUND_FACTOR * bound.value) {
        return None;
    }
    Some(format!(
        "e_LTR = {e:.3} is at its structural bound {:.3} (σ_{}(T_DFL) at ω = {:.3} rad/s): LTR \
         cannot go below it here, the plant has {} inputs for {} measured outputs; judge the \
         recovery by the controlled-output block error and the input-side margins",
        bound.value,
        plant.ninputs() + 1,
        bound.omega,
        plant.ninputs(),
        plant.noutputs()
    ))
}

/// Above this steady-state offset gain (`observer::steady_state_offset_gain`) a design is flagged
/// as not offset-free.
const OFFSET_TOL: f64 = 1e-6;

/// The warning for a design that is not offset-free (docs/method.md §7): its observer leaves a
/// steady-state innovation for constant disturbances that reaches the controlled outputs.
fn offset_warning(observer: &DiscreteObserver, plant: &Plant) -> Option<String> {
    let gain = observer::steady_state_offset_gain(observer, &plant.c_control)?;
    (gain > OFFSET_TOL).then(|| {
        format!(
            "not offset-free: the disturbance model does not explain every constant input or \
             output disturbance, so one leaves a steady-state error on the controlled outputs \
             (gain {gain:.3})"
        )
    })
}

/// [`tune_without_sweep`] that stops once `deadline` has passed (checked between the stages).
fn tune_without_sweep_by(
    plant: &Plant,
    spec: &TuningSpec,
    deadline: Deadline,
) -> Result<TunedController, TuningError> {
    validate(plant, spec)?;
    deadline.check()?;
    let mut warnings = Vec::new();
    let ts = spec.sample_time;
    // 1. Observer design (§2) and discretisation (§3).
    let (observer, j, gm, dfl_err) = match (
        observer::LoopShapingParams::of(&spec.observer),
        &spec.observer,
    ) {
        (Some(params), _) => {
            let bandwidth = &params.bandwidth;
            let design = observer::design_j(plant, &params)?;
            deadline.check()?;
            let obs = discretize::discretize_observer(
                plant,
                &design.j,
                ts,
                spec.discretization,
                *bandwidth,
            )?;
            deadline.check()?;
            let err = discretize::dfl_discretization_error(plant, &design.j, &obs, *bandwidth)?;
            let gm = (
                design.synthesis.gamma_min,
                design.synthesis.gamma,
                design.synthesis.achieved,
            );
            (obs, Some(design), gm, err)
        }
        (
            None,
            ObserverSpec::Kalman {
                process_noise,
                measurement_noise,
                disturbance,
            },
        ) => {
            let obs = observer::design_kalman(
                plant,
                ts,
                *disturbance,
                process_noise.as_ref(),
                measurement_noise.as_ref(),
            )?;
            if *disturbance == DisturbanceModel::OutputIntegrators
                && obs.c_dk.ncols() < plant.noutputs()
            {
                warnings.push(format!(
                    "output integrators on {} of {} measured outputs: the others would make the \
                     model undetectable (they already integrate)",
                    obs.c_dk.ncols(),
                    plant.noutputs()
                ));
            }
            (obs, None, (0.0, 0.0, 0.0), 0.0)
        }
        (None, ObserverSpec::LoopShaping { .. }) => {
            // LoopShapingParams::of answers every loop-shaping spec
            return Err(FieldError::new("spec.observer", "no loop-shaping parameters").into());
        }
    };
    if gm.0 > GAMMA_MIN_WARN {
        warnings.push(format!(
            "γ_min = {:.3} > {GAMMA_MIN_WARN}: the shaped plant is hard to stabilise robustly with this \
             weight (normalised coprime-factor margin 1/γ_min = {:.3}, below 0.25), so the observer \
             loop departs from the target shape; a lower bandwidth or another weight helps",
            gm.0,
            1.0 / gm.0
        ));
    }
    warnings.extend(rhp_zero_warning(plant));
    warnings.extend(offset_warning(&observer, plant));
    let observer_poles = lti::eigenvalues(&observer.error_dynamics());
    if let Some(p) = observer_poles.iter().find(|p| p.norm() >= 1.0) {
        return Err(TuningError::Precondition(format!(
            "the discrete observer is unstable (pole at z = {:.6}{:+.6}i); the observer loop cannot \
             be closed at this sample time",
            p.re, p.im
        )));
    }
    deadline.check()?;
    // 2. Weights and the condensed MPC (§4).
    let model = prediction_model(&observer, plant)?;
    let (law, q, r, p) = match spec.formulation {
        Formulation::Regulator => {
            let q = plant.c_meas.transpose() * &plant.c_meas;
            let rho_p = if spec.rho > 0.0 {
                spec.rho
            } else {
                warnings.push(
                    "ρ = 0: the terminal weight P is the DARE solution for R = 1e-10·I".to_string(),
                );
                1e-10
            };
            let r_p = Mat::identity(plant.ninputs(), plant.ninputs()) * rho_p;
            let p = riccati::dare(&observer.a_nk, &observer.b_nk, &q, &r_p)
                .map_err(|e| {
                    TuningError::Precondition(format!(
                        "terminal weight P (DARE of A_nk, B_nk, Q, R): {e}"
                    ))
                })?
                .x;
            let weights = RegulatorWeights::paper(&model, spec.rho, p)?;
            let qp = RegulatorQp::new_by(&model, &weights, spec.horizon, deadline)
                .map_err(expired_first)?;
            let (q, r, p) = (weights.q.clone(), weights.r.clone(), weights.p.clone());
            (Condensed::Regulator(qp), q, r, p)
        }
        Formulation::Tracking => {
            let weights = TrackingWeights::paper(plant.ncontrolled(), plant.ninputs(), spec.rho)?;
            let qp = TrackingQp::new_by(&model, &weights, spec.horizon, deadline)
                .map_err(expired_first)?;
            let (q, r, p) = (weights.q_z.clone(), weights.r.clone(), weights.p_z.clone());
            (Condensed::Tracking(qp), q, r, p)
        }
    };
    if let Condensed::Regulator(qp) = &law {
        if let Some(t) = qp.target().filter(|t| t.residual > OFFSET_TOL) {
            warnings.push(format!(
                "not offset-free: the regulator's steady-state target cannot cancel every \
                 disturbance on the controlled outputs (relative residual {:.2e})",
                t.residual
            ));
        }
    }
    if law.gains().method() != crate::mpc::SolveMethod::Cholesky {
        let rho = if spec.rho == 0.0 {
            "ρ = 0".to_string()
        } else {
            format!("ρ = {:e}, negligible against Q,", spec.rho)
        };
        warnings.push(format!(
            "the condensed Hessian is singular ({rho} with a rank-deficient cost): the minimum-norm \
             least-squares move is used"
        ));
    }
    deadline.check()?;
    // 3. Poles of the actual loop (§6).
    let k_u = analysis::controller_map(&observer, law.gains(), spec.estimate)?;
    let g = analysis::plant_loop(&observer)?;
    let closed_loop_poles = analysis::closed_loop_poles(&g, &k_u);
    if let Some(p) = closed_loop_poles.iter().find(|p| p.norm() >= 1.0) {
        warnings.push(format!(
            "the unconstrained closed loop on the nominal plant is not stable (pole at z = {:.6}{:+.6}i)",
            p.re, p.im
        ));
    }
    Ok(TunedController {
        plant: plant.clone(),
        spec: spec.clone(),
        observer,
        j,
        law,
        q,
        r,
        p,
        diagnostics: Diagnostics {
            gamma_min: gm.0,
            gamma: gm.1,
            achieved_margin: gm.2,
            dfl_discretization_error: dfl_err,
            observer_poles,
            closed_loop_poles,
            sweep: None,
            ltr_error_other_estimate: None,
            recovery: None,
            warnings,
        },
    })
}
