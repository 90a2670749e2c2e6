//! The paper's quadrotor experiment (Sec. 4) with this project's illustrative stand-in numbers
//! (`docs/quadrotor.md`; the paper does not publish its identified model).

use crate::lti::Mat;
use crate::mpc::InputBounds;
use crate::tuning::{
    Discretization, EstimateForm, Formulation, GainTable, ObserverSpec, Plant, TuningSpec,
    WeightPreset,
};

/// Per-axis parameters `v/u = K/((s/ω)² + 2ξ(s/ω) + 1)`, `p = v/s` (eqs. 12–13).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// Static gain K, m/s.
    pub gain: f64,
    /// Natural frequency ω, rad/s.
    pub omega: f64,
    /// Damping ξ.
    pub zeta: f64,
    /// Index of the driving input in `u = [u_θ, u_ψ]`.
    pub input: usize,
}

/// The x axis (driven by u_ψ, input 1).
pub const AXIS_X: Axis = Axis {
    gain: 2.5,
    omega: 1.6,
    zeta: 0.70,
    input: 1,
};

/// The y axis (driven by u_θ, input 0).
pub const AXIS_Y: Axis = Axis {
    gain: 2.2,
    omega: 1.3,
    zeta: 0.75,
    input: 0,
};

/// Sample time, s.
pub const TS: f64 = 0.06;
/// Horizon N.
pub const HORIZON: usize = 50;
/// Observer bandwidth ω_B, rad/s.
pub const OMEGA_B: f64 = 0.9;
/// Input weight ρ.
pub const RHO: f64 = 0.001;

/// `k(|u|)/k(0)` breakpoints, the same for both inputs.
pub fn gain_table() -> GainTable {
    GainTable {
        abs_input: vec![0.0, 0.25, 0.5, 0.75, 1.0],
        relative_gain: vec![1.0, 0.9125, 0.825, 0.7375, 0.65],
    }
}

/// `(A, B)` of the nominal model: states `[x, ẋ, ẍ, y, ẏ, ÿ]`, inputs `[u_θ, u_ψ]`.
pub fn nominal_ab() -> (Mat, Mat) {
    let mut a = Mat::zeros(6, 6);
    let mut b = Mat::zeros(6, 2);
    for (k, ax) in [AXIS_X, AXIS_Y].iter().enumerate() {
        let o = 3 * k;
        let w2 = ax.omega * ax.omega;
        a[(o, o + 1)] = 1.0;
        a[(o + 1, o + 2)] = 1.0;
        a[(o + 2, o + 1)] = -w2;
        a[(o + 2, o + 2)] = -2.0 * ax.zeta * ax.omega;
        b[(o + 2, ax.input)] = ax.gain * w2;
    }
    (a, b)
}

/// The nominal plant: measured `[x, ẋ, y, ẏ]`, controlled `[x, y]`, scheduled input gains.
pub fn plant() -> Plant {
    let (a, b) = nominal_ab();
    let mut c_meas = Mat::zeros(4, 6);
    c_meas[(0, 0)] = 1.0;
    c_meas[(1, 1)] = 1.0;
    c_meas[(2, 3)] = 1.0;
    c_meas[(3, 4)] = 1.0;
    let mut c_control = Mat::zeros(2, 6);
    c_control[(0, 0)] = 1.0;
    c_control[(1, 3)] = 1.0;
    Plant {
        a,
        b,
        c_meas,
        c_control,
        input_gain: vec![gain_table(), gain_table()],
    }
}

/// The paper's controller spec with the given W1 preset: Ts = 60 ms, N = 50, ω_B = 0.9 rad/s,
/// ρ = 0.001, tracking form, filtered estimate, ZOH, ±1 bounds.
pub fn spec(preset: WeightPreset) -> TuningSpec {
    TuningSpec {
        sample_time: TS,
        horizon: HORIZON,
        rho: RHO,
        observer: ObserverSpec::LoopShaping {
            bandwidth: OMEGA_B,
            preset,
            integral_bandwidth: 0.5 * OMEGA_B,
            gamma_factor: 1.1,
            w1: None,
            input_weight: None,
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Tracking,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(2),
        rate_bounds: None,
        output_bounds: None,
    }
}
