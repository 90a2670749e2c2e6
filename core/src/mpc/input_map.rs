//! The map from the decision vector to the inputs `u(0..N−1)`, for writing input bounds as linear
//! constraints `u_min ≤ T U + S u_prev ≤ u_max`.

use super::check::{check_out, check_vec};
use super::MpcError;
use crate::lti::Mat;
use serde::{Deserialize, Serialize};

/// How the decision becomes the input sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum InputMapKind {
    /// Regulator (eq. 5): the decision is `u(0..N−1)` itself (`T = I`, `S = 0`).
    Identity,
    /// Tracking (eq. 14): `u(i) = u_prev + Σ_{j≤i} Δu(j)` (`T` block lower-triangular ones,
    /// `S = 1_N ⊗ I_m`).
    CumulativeSum,
}

/// `u = T U + S u_prev` over the horizon (`N·m` entries, `u(i)` in block `i`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputMap {
    kind: InputMapKind,
    m: usize,
    horizon: usize,
}

impl InputMap {
    /// A map for `m` inputs over `horizon` steps.
    pub fn new(kind: InputMapKind, m: usize, horizon: usize) -> Self {
        Self { kind, m, horizon }
    }

    /// Identity or cumulative sum.
    pub fn kind(&self) -> InputMapKind {
        self.kind
    }

    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.m
    }

    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The decision-to-input matrix `T` (N·m × N·m).
    pub fn decision_matrix(&self) -> Mat {
        let (m, n) = (self.m, self.horizon);
        match self.kind {
            InputMapKind::Identity => Mat::identity(n * m, n * m),
            InputMapKind::CumulativeSum => Mat::from_fn(n * m, n * m, |i, j| {
                if i % m == j % m && j / m <= i / m {
                    1.0
                } else {
                    0.0
                }
            }),
        }
    }

    /// The previous-input matrix `S` (N·m × m; zero for the regulator).
    pub fn offset_matrix(&self) -> Mat {
        let (m, n) = (self.m, self.horizon);
        match self.kind {
            InputMapKind::Identity => Mat::zeros(n * m, m),
            InputMapKind::CumulativeSum => {
                Mat::from_fn(n * m, m, |i, j| if i % m == j { 1.0 } else { 0.0 })
            }
        }
    }

    /// `out = T U + S u_prev` without allocation (`u_prev` may be empty for the regulator).
    pub fn apply(&self, decision: &[f64], u_prev: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
        let (m, n) = (self.m, self.horizon);
        check_vec("decision", decision, n * m)?;
        check_out("out", out, n * m)?;
        match self.kind {
            InputMapKind::Identity => {
                if !u_prev.is_empty() {
                    check_vec("u_prev", u_prev, m)?;
                }
                out.copy_from_slice(decision);
            }
            InputMapKind::CumulativeSum => {
                check_vec("u_prev", u_prev, m)?;
                for k in 0..m {
                    let mut acc = u_prev[k];
                    for i in 0..n {
                        acc += decision[i * m + k];
                        out[i * m + k] = acc;
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cumulative_sum_matches_matrices() {
        let map = InputMap::new(InputMapKind::CumulativeSum, 2, 3);
        let du = [1.0, -1.0, 0.5, 0.25, -2.0, 3.0];
        let up = [0.1, 0.2];
        let mut out = [0.0; 6];
        map.apply(&du, &up, &mut out).unwrap();
        let t = map.decision_matrix();
        let s = map.offset_matrix();
        let expect =
            &t * Mat::from_column_slice(6, 1, &du) + &s * Mat::from_column_slice(2, 1, &up);
        for i in 0..6 {
            assert!((out[i] - expect[(i, 0)]).abs() < 1e-15);
        }
        assert_eq!(out[4], 0.1 + 1.0 + 0.5 - 2.0);
        assert!(map.apply(&du, &[0.0], &mut out).is_err());
        let id = InputMap::new(InputMapKind::Identity, 2, 3);
        id.apply(&du, &[], &mut out).unwrap();
        assert_eq!(out, du);
        assert_eq!(id.offset_matrix(), Mat::zeros(6, 2));
    }
}
