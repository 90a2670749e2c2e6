//! The "true" plant of a study (docs/quadrotor.md, "The true plant a study simulates"): a continuous
//! linear plant with its own input gains and cross-coupling, a constant input-equivalent
//! disturbance, actuator saturation and seeded white measurement noise, integrated exactly per
//! sample.
//!
//! Per sample, with the commanded input `u_c` held over `[kTs, (k+1)Ts)`:
//! `u_a = clip(u_c, lower, upper)` (what the actuator applies),
//! `w_i = f_i · k_i(|u_a,i|)/k_i(0) · u_a,i + d_i` (static input nonlinearity, gain factor, then the
//! disturbance added before the plant), `ẋ = A x + (B + B_c) w`. The input is piecewise constant, so
//! the ZOH `x(k+1) = e^{A Ts} x(k) + ∫₀^Ts e^{Aτ}dτ (B + B_c) w(k)` is exact.

use rand_core::{Rng, SeedableRng};
use rand_xorshift::XorShiftRng;
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::lti::{self, Mat};
use crate::quadrotor::{self, AXIS_X, AXIS_Y};
use crate::tuning::GainTable;

/// A malformed true plant: the field and why, or numerical trouble.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// Malformed field (path e.g. `truth.gain_factor[1]`).
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// Numerical trouble (the discretisation failed or the state diverged).
    #[error("true plant: {0}")]
    Numerical(String),
}

/// The true plant of a study (see the module documentation for the equations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruePlant {
    /// `A`, n×n (continuous).
    pub a: Mat,
    /// `B`, n×m: the input matrix the gains act through.
    pub b: Mat,
    /// `B_c`, n×m: extra input columns (cross-coupling), added to `B`.
    pub coupling: Mat,
    /// Measured outputs `C_meas`, l×n (what the controller receives, with noise).
    pub c_meas: Mat,
    /// Controlled outputs `C_control`, p×n (what the metrics judge, noise-free).
    pub c_control: Mat,
    /// Per-input static gain `k_i(|u|)/k_i(0)`; empty = linear.
    pub input_gain: Vec<GainTable>,
    /// Per-input gain factor `f_i` (the mismatch against the controller's table).
    pub gain_factor: Vec<f64>,
    /// Constant input-equivalent disturbance `d`, m values, added after the actuator.
    pub disturbance: Vec<f64>,
    /// Actuator lower bounds.
    pub lower: Vec<f64>,
    /// Actuator upper bounds.
    pub upper: Vec<f64>,
    /// Standard deviation of the white measurement noise per measured output.
    pub noise_std: Vec<f64>,
    /// Seed of the noise generator.
    pub seed: u64,
    /// Initial state, n values (empty = zeros).
    pub x0: Vec<f64>,
}

fn check_mat(field: &str, m: &Mat, rows: usize, cols: usize) -> Result<(), SimError> {
    if m.shape() != (rows, cols) {
        return Err(FieldError::new(
            field,
            format!("must be {rows}x{cols}, got {}x{}", m.nrows(), m.ncols()),
        )
        .into());
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(FieldError::new(field, "contains NaN or Inf").into());
    }
    Ok(())
}

fn check_vec(field: &str, v: &[f64], len: usize) -> Result<(), SimError> {
    if v.len() != len {
        return Err(
            FieldError::new(field, format!("expected {len} values, got {}", v.len())).into(),
        );
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(FieldError::new(
            format!("{field}[{i}]"),
            format!("must be finite, got {}", v[i]),
        )
        .into());
    }
    Ok(())
}

impl TruePlant {
    /// Number of states n.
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

    /// Check shapes, finiteness and ranges (field names under `truth`).
    pub fn validate(&self) -> Result<(), SimError> {
        let (n, m) = (self.a.nrows(), self.b.ncols());
        if n == 0 || m == 0 {
            return Err(FieldError::new(
                "truth.a",
                "the true plant needs at least one state and one input",
            )
            .into());
        }
        check_mat("truth.a", &self.a, n, n)?;
        check_mat("truth.b", &self.b, n, m)?;
        check_mat("truth.coupling", &self.coupling, n, m)?;
        let l = self.c_meas.nrows();
        check_mat("truth.c_meas", &self.c_meas, l, n)?;
        let p = self.c_control.nrows();
        check_mat("truth.c_control", &self.c_control, p, n)?;
        if !self.input_gain.is_empty() && self.input_gain.len() != m {
            return Err(FieldError::new(
                "truth.input_gain",
                format!(
                    "one table per input: expected {m}, got {}",
                    self.input_gain.len()
                ),
            )
            .into());
        }
        for (i, t) in self.input_gain.iter().enumerate() {
            let f = format!("truth.input_gain[{i}]");
            let (xs, ys) = (&t.abs_input, &t.relative_gain);
            if xs.is_empty() || xs.len() != ys.len() {
                return Err(FieldError::new(
                    f,
                    "needs as many relative gains as breakpoints, at least one",
                )
                .into());
            }
            if xs.iter().any(|x| !x.is_finite())
                || xs[0] != 0.0
                || xs.windows(2).any(|w| w[1] <= w[0])
            {
                return Err(FieldError::new(
                    format!("{f}.abs_input"),
                    "breakpoints must be finite, start at 0 and increase strictly",
                )
                .into());
            }
            if ys.iter().any(|y| !(y.is_finite() && *y > 0.0)) {
                return Err(FieldError::new(
                    format!("{f}.relative_gain"),
                    "relative gains must be finite and > 0",
                )
                .into());
            }
        }
        check_vec("truth.gain_factor", &self.gain_factor, m)?;
        check_vec("truth.disturbance", &self.disturbance, m)?;
        check_vec("truth.lower", &self.lower, m)?;
        check_vec("truth.upper", &self.upper, m)?;
        if let Some(i) = (0..m).find(|&i| self.lower[i] >= self.upper[i]) {
            return Err(FieldError::new(
                format!("truth.lower[{i}]"),
                format!(
                    "must be below truth.upper[{i}] ({} >= {})",
                    self.lower[i], self.upper[i]
                ),
            )
            .into());
        }
        check_vec("truth.noise_std", &self.noise_std, l)?;
        if let Some(i) = self.noise_std.iter().position(|s| *s < 0.0) {
            return Err(FieldError::new(format!("truth.noise_std[{i}]"), "must be >= 0").into());
        }
        if !self.x0.is_empty() {
            check_vec("truth.x0", &self.x0, n)?;
        }
        Ok(())
    }

    /// The effective plant input `w = f ⊙ k(|u_a|)/k(0) ⊙ u_a + d` of an applied input `u_a`.
    pub fn plant_input(&self, u_applied: &[f64]) -> Vec<f64> {
        u_applied
            .iter()
            .enumerate()
            .map(|(i, &u)| {
                let k = self.input_gain.get(i).map_or(1.0, |t| t.relative(u));
                self.gain_factor[i] * k * u + self.disturbance[i]
            })
            .collect()
    }

    /// The same plant without noise, disturbance, mismatch or coupling (the nominal truth), keeping
    /// the gain tables and bounds.
    pub fn ideal(&self) -> Self {
        let (n, m) = (self.nstates(), self.ninputs());
        Self {
            coupling: Mat::zeros(n, m),
            gain_factor: vec![1.0; m],
            disturbance: vec![0.0; m],
            noise_std: vec![0.0; self.noutputs()],
            ..self.clone()
        }
    }
}

/// A running simulation of a [`TruePlant`] at a sample time.
#[derive(Debug, Clone)]
pub struct Simulator {
    plant: TruePlant,
    phi: Mat,
    gamma: Mat,
    x: Vec<f64>,
    rng: XorShiftRng,
    spare: Option<f64>,
    ts: f64,
}

impl Simulator {
    /// Validate the plant and discretise it exactly at `ts` (ZOH of `(A, B + B_c)`).
    pub fn new(plant: &TruePlant, ts: f64) -> Result<Self, SimError> {
        plant.validate()?;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(FieldError::new(
                "sample_time",
                format!("must be finite and > 0, got {ts}"),
            )
            .into());
        }
        let b = &plant.b + &plant.coupling;
        let (phi, gamma) =
            lti::zoh(&plant.a, &b, ts).map_err(|e| SimError::Numerical(e.to_string()))?;
        let x = if plant.x0.is_empty() {
            vec![0.0; plant.nstates()]
        } else {
            plant.x0.clone()
        };
        Ok(Self {
            plant: plant.clone(),
            phi,
            gamma,
            x,
            rng: XorShiftRng::seed_from_u64(plant.seed),
            spare: None,
            ts,
        })
    }

    /// The plant simulated.
    pub fn plant(&self) -> &TruePlant {
        &self.plant
    }

    /// Sample time, s.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// The current state x(k).
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// Noise-free measured outputs `C_meas x(k)`.
    pub fn measured_clean(&self) -> Vec<f64> {
        mul(&self.plant.c_meas, &self.x)
    }

    /// Noise-free controlled outputs `C_control x(k)`.
    pub fn controlled(&self) -> Vec<f64> {
        mul(&self.plant.c_control, &self.x)
    }

    /// A standard normal sample (Box–Muller on the seeded generator).
    fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        // Uniforms in (0, 1]: 53 random bits.
        let u1 = ((self.rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
        let u2 = (self.rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let r = (-2.0 * u1.ln()).sqrt();
        let th = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * th.sin());
        r * th.cos()
    }

    /// The measurement `C_meas x(k) + v(k)`, `v` white Gaussian with the plant's σ per output.
    /// Each call draws new noise.
    pub fn measure(&mut self) -> Vec<f64> {
        let mut y = self.measured_clean();
        for (i, yi) in y.iter_mut().enumerate() {
            // Draw even when σ = 0 so the noise sequence of an output does not depend on the others.
            let z = self.normal();
            *yi += self.plant.noise_std[i] * z;
        }
        y
    }

    /// Clip a commanded input to the actuator bounds.
    pub fn saturate(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .enumerate()
            .map(|(i, &v)| v.clamp(self.plant.lower[i], self.plant.upper[i]))
            .collect()
    }

    /// Hold the commanded input `u` over one sample: saturate, apply the input nonlinearity and the
    /// disturbance, and advance the state exactly. Returns the applied (saturated) input.
    pub fn advance(&mut self, u: &[f64]) -> Result<Vec<f64>, SimError> {
        if u.len() != self.plant.ninputs() {
            return Err(FieldError::new(
                "u",
                format!("expected {} values, got {}", self.plant.ninputs(), u.len()),
            )
            .into());
        }
        if let Some(i) = u.iter().position(|v| v.is_nan()) {
            return Err(FieldError::new(format!("u[{i}]"), "is NaN").into());
        }
        let ua = self.saturate(u);
        let w = self.plant.plant_input(&ua);
        let mut next = mul(&self.phi, &self.x);
        for (o, g) in next.iter_mut().zip(mul(&self.gamma, &w)) {
            *o += g;
        }
        if next.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Numerical(
                "the state of the true plant is no longer finite".into(),
            ));
        }
        self.x = next;
        Ok(ua)
    }
}

fn mul(m: &Mat, x: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; m.nrows()];
    for (j, &xj) in x.iter().enumerate() {
        for (i, o) in out.iter_mut().enumerate() {
            *o += m[(i, j)] * xj;
        }
    }
    out
}

/// The quadrotor's true plant of docs/quadrotor.md (illustrative stand-ins): the nominal model with the
/// gain table, real gains ×0.85 (u_θ) and ×1.1 (u_ψ), 5 % cross-coupling (u_θ into the x-velocity
/// dynamics, u_ψ into the y-velocity dynamics, each as 5 % of that axis's own input column),
/// wind `d = (0.03, −0.03)`, noise σ = 0.02 m on positions and 0.05 m/s on velocities (seed 1), and
/// ±1 actuator bounds.
pub fn quadrotor_truth() -> TruePlant {
    let nominal = quadrotor::plant();
    let (n, m) = (nominal.nstates(), nominal.ninputs());
    let mut coupling = Mat::zeros(n, m);
    // x axis states 0..3 (acceleration row 2), driven by input 1 (u_ψ); y axis rows 3..6.
    coupling[(2, AXIS_Y.input)] = 0.05 * AXIS_X.gain * AXIS_X.omega * AXIS_X.omega;
    coupling[(5, AXIS_X.input)] = 0.05 * AXIS_Y.gain * AXIS_Y.omega * AXIS_Y.omega;
    TruePlant {
        a: nominal.a,
        b: nominal.b,
        coupling,
        c_meas: nominal.c_meas,
        c_control: nominal.c_control,
        input_gain: nominal.input_gain,
        gain_factor: vec![0.85, 1.1],
        disturbance: vec![0.03, -0.03],
        lower: vec![-1.0; m],
        upper: vec![1.0; m],
        noise_std: vec![0.02, 0.05, 0.02, 0.05],
        seed: 1,
        x0: Vec::new(),
    }
}
