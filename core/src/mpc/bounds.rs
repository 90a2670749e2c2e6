//! Per-input bounds of the constrained MPC step (docs/method.md §4, §10), applied
//! at every step of the horizon, and the tolerance that counts an input as at its bound.

use super::LawError;
use serde::{Deserialize, Serialize};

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
