//! The domain types of a tuning request: the plant (docs/method.md §1) and the tuning spec.

use serde::{Deserialize, Serialize};

use crate::lti::{Mat, StateSpace};
use crate::mpc::{InputBounds, OutputBounds, RateBounds};

/// Continuous nominal plant `ẋn = An xn + Bn u`, `y_m = C_meas xn`, `z = C_control xn` (eq. 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    /// `An`, n×n.
    pub a: Mat,
    /// `Bn`, n×m.
    pub b: Mat,
    /// `C_meas`, l×n: what is measured (used by the observer).
    pub c_meas: Mat,
    /// `C_control`, p×n: what the tracking cost penalises.
    pub c_control: Mat,
    /// Optional scheduled input gain, one table per input (docs/method.md §4).
    pub input_gain: Vec<GainTable>,
}

impl Plant {
    /// Number of plant states n.
    pub fn nstates(&self) -> usize {
        self.a.nrows()
    }
    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.b.ncols()
    }
    /// Number of measured outputs l.
    pub fn noutputs(&self) -> usize {
        self.c_meas.nrows()
    }
    /// Number of controlled outputs p.
    pub fn ncontrolled(&self) -> usize {
        self.c_control.nrows()
    }
}

/// A piecewise-linear static gain `k(|u|)/k(0)` of one input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GainTable {
    /// Breakpoints in |u|, strictly increasing, starting at 0.
    pub abs_input: Vec<f64>,
    /// Relative gain at each breakpoint (> 0; the first is the reference, normally 1).
    pub relative_gain: Vec<f64>,
}

impl GainTable {
    /// `k(|u|)/k(0)` by linear interpolation, held constant beyond the last breakpoint.
    pub fn relative(&self, u: f64) -> f64 {
        let x = u.abs();
        let (xs, ys) = (&self.abs_input, &self.relative_gain);
        let (Some(&y0), Some(&x_last), Some(&y_last)) = (ys.first(), xs.last(), ys.last()) else {
            return 1.0;
        };
        let base = y0;
        if x >= x_last {
            return y_last / base;
        }
        for i in 1..xs.len() {
            if x <= xs[i] {
                let t = (x - xs[i - 1]) / (xs[i] - xs[i - 1]);
                return (ys[i - 1] + t * (ys[i] - ys[i - 1])) / base;
            }
        }
        y_last / base
    }
}

/// The W1 presets of the observer-loop design (docs/method.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WeightPreset {
    /// `W1 = ω_B (I − An/s) C_meas⁺`: Ψ W1 = ω_B/s·I exactly.
    Inverse,
    /// `W1 = ω_B C_meas⁺ + (ω_I/s) Bn K_d`: integrators where the inputs enter.
    InputDisturbance,
    /// `W1 = ω_B C_meas⁺`.
    Static,
    /// A user-given proper W1 (n×l on state injections, `w1`) or plant-side weight W (m×l,
    /// `input_weight`, W1 = Bn·W), optional W2; poles in the closed left half-plane (integrators
    /// allowed where the shaped plant stays stabilisable and detectable).
    Custom,
}

/// The disturbance model of the Kalman baselines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DisturbanceModel {
    /// `kalman_nominal`: no disturbance states.
    None,
    /// `kalman_output_integrators`: integrated white noise on each measured output.
    OutputIntegrators,
    /// `kalman_input_integrators`: integrated white noise on each input.
    InputIntegrators,
}

/// How the observer (and disturbance model) is designed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ObserverSpec {
    /// J(s) by Glover–McFarlane loop shaping of Ψ (docs/method.md §2).
    LoopShaping {
        /// ω_B, rad/s.
        bandwidth: f64,
        /// The W1 preset.
        preset: WeightPreset,
        /// ω_I for `InputDisturbance` (default 0.5·ω_B).
        integral_bandwidth: f64,
        /// γ = factor·γ_min (default 1.1).
        gamma_factor: f64,
        /// W1 for `Custom` (n×l on state injections, continuous, proper, no pole in the open
        /// right half-plane).
        w1: Option<Box<StateSpace>>,
        /// The plant-side weight W for `Custom` (m×l, continuous, proper, no pole in the open
        /// right half-plane), applied as `W1 = Bn·W` (S&P's W1 at the plant input, so that
        /// `Gs = W2·G·W`); exactly one of `w1` / `input_weight`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        input_weight: Option<Box<StateSpace>>,
        /// W2 (l×l), identity when absent.
        w2: Option<Box<StateSpace>>,
    },
    /// A steady-state discrete Kalman filter (the baselines).
    Kalman {
        /// Process noise covariance of the augmented state per sample (default documented in
        /// `observer::kalman_defaults`).
        process_noise: Option<Mat>,
        /// Measurement noise covariance, l×l (default I).
        measurement_noise: Option<Mat>,
        /// Which disturbance states to add.
        disturbance: DisturbanceModel,
    },
}

/// How the continuous design is discretised (docs/method.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Discretization {
    /// Exact ZOH of the augmented observer with u and the innovation held (default).
    Zoh,
    /// Tustin of J(s), injection scaled by Γn.
    Tustin,
    /// Tustin prewarped at ω_B.
    TustinPrewarp,
}

/// Which MPC cost (docs/method.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Formulation {
    /// Tracking with Δu and reference preview (eqs. 14–16; default).
    Tracking,
    /// Regulator (eqs. 5/6).
    Regulator,
}

/// Which estimate feeds the MPC (docs/method.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EstimateForm {
    /// `x̂(k|k) = x̂(k|k−1) + M e(k)` (default: recovers the desired loop).
    Filtered,
    /// `x̂(k|k−1)` (eq. 8 as written).
    Predicted,
}

/// The tuning spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuningSpec {
    /// Ts, seconds.
    pub sample_time: f64,
    /// N ≥ 1.
    pub horizon: usize,
    /// R = ρ I (ρ ≥ 0).
    pub rho: f64,
    /// The observer design.
    pub observer: ObserverSpec,
    /// The discretisation.
    pub discretization: Discretization,
    /// The MPC cost.
    pub formulation: Formulation,
    /// Which estimate feeds the MPC.
    pub estimate: EstimateForm,
    /// Input bounds of the constrained form (build them with [`super::input_bounds`]).
    pub bounds: InputBounds,
    /// Rate limits on `Δu` of the constrained form (docs/method.md §16); `None` = none. Check
    /// them with [`super::rate_bounds`].
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "super::limits_serde::rate"
    )]
    pub rate_bounds: Option<RateBounds>,
    /// Limits on the predicted controlled outputs, hard or soft (docs/method.md §16); `None` =
    /// none. Check them with [`super::output_bounds`].
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "super::limits_serde::output"
    )]
    pub output_bounds: Option<OutputBounds>,
}
