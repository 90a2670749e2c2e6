//! The data of a fixed gain factor in the box QP by input ([`Frozen`]).

use super::super::kernels::{dot, weighted_dot};
use super::super::split::InputSplit;

/// What a fixed gain factor `d_i` lets a box step skip: the whole Gram matrix of the rows and
/// the map from `w′` to the unconstrained row values, so no `N × N` product remains in the step.
#[derive(Clone, Debug)]
pub(super) struct Frozen {
    /// The gain factor these are for.
    pub d: f64,
    /// `C h⁻¹ Cᵀ`, `N × N` row-major.
    pub p: Vec<f64>,
    /// `−d C h⁻¹ W_c` for each live column `c` of `W_i` (`N` each): `g0 = Σ_c w′_c (·)`.
    pub g0map: Vec<f64>,
}

impl Frozen {
    /// The data of input `i` at gain factor `d` (`O(N³ + N²·live)`, once).
    pub(super) fn new(split: &InputSplit, i: usize, d: f64) -> Self {
        let n = split.horizon();
        let c = &split.c[i * n * n..(i + 1) * n * n];
        let (ridge, lambda) = split.block(i);
        let inv_h: Vec<f64> = lambda.iter().map(|l| 1.0 / (d * d * l + ridge)).collect();
        let mut p = vec![0.0; n * n];
        for j in 0..n {
            for l in 0..=j {
                let v = weighted_dot(&c[j * n..(j + 1) * n], &c[l * n..(l + 1) * n], &inv_h);
                p[j * n + l] = v;
                p[l * n + j] = v;
            }
        }
        let (live, w) = split.live_columns(i);
        let mut g0map = vec![0.0; live.len() * n];
        let mut y = vec![0.0; n];
        for (k, &col) in live.iter().enumerate() {
            for ((yk, wk), ih) in y.iter_mut().zip(&w[col * n..(col + 1) * n]).zip(&inv_h) {
                *yk = -d * wk * ih;
            }
            for j in 0..n {
                g0map[k * n + j] = dot(&c[j * n..(j + 1) * n], &y);
            }
        }
        Self { d, p, g0map }
    }
}
