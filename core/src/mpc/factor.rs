//! The factorisation of the condensed Hessian `H`, computed once, and the accurate first move.
//!
//! **Decision.** `H = 2 AᵀA` is never factored directly. The weighted least-squares form
//! `min ‖A U + B θ‖²` of the same problem is triangularised by a structured Householder QR
//! (see `qr::structured_qr`), giving `R` with `H = 2 Πᵀ RᵀR Π` (`Π` reverses the decision
//! order) — a Cholesky factor of `H` obtained without squaring the condition number — and the
//! transformed right-hand side, from which the first move follows by one `m×m` back-substitution.
//! A Cholesky solve of the normal equations loses `κ(A)²·ε` (measured accuracy: BENCHMARKS.md
//! §`mpc::factor`).
//!
//! `R` is accepted when no diagonal entry is zero and the estimated `κ₂(R)` is below `1/(dim·ε)`
//! (the rank rule of LAPACK/numpy `lstsq` on `A`). Otherwise (typically `ρ = 0` with a cost that
//! does not see the last moves) the SVD of `R` (= the SVD of `A`, up to the orthogonal factor)
//! truncated at `σ ≤ dim·ε·σ_max` gives the minimum-norm minimiser `U* = −A⁺ B θ`; this is flagged
//! as [`SolveMethod::MinimumNorm`]. Neither path forms `H⁻¹`.
//!
//! **Exception, the scheduled `B(u)`.** A new input gain `B·D` rescales the problem exactly
//! (`H(D) = D̄ (H − 2 I⊗R) D̄ + 2 I⊗R`), so the session forms `H(D)` in `O((N·m)²)` and factors
//! it by Cholesky ([`HessianFactor::from_hessian`]) instead of re-condensing and re-running the
//! QR — but only when the rigorous bound `κ₂(H(D)) ≤ (‖D̄(H−2I⊗R)D̄‖_∞ + 2λ_max(R))/(2λ_min(R))`
//! keeps `κ₂·ε ≤ 1e-8`; otherwise the QR path above is taken (measured accuracy: BENCHMARKS.md
//! §`mpc::factor`).

use super::check::{check_out, check_vec};
use super::qr::StackedQr;
use super::MpcError;
use crate::lti::Mat;
use nalgebra::SVD;
use serde::{Deserialize, Serialize};

/// Iterations of the power / inverse-power condition estimate.
const COND_ITERS: usize = 4;

/// Largest `κ₂(H)·ε` (from an upper bound of `κ₂(H)`) at which a Cholesky factor of an explicitly
/// formed `H` is accepted ([`HessianFactor::from_hessian`]).
const CHOLESKY_MAX_KAPPA_EPS: f64 = 1e-8;

/// How the unconstrained minimiser is obtained from `H`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolveMethod {
    /// `H` positive definite: triangular (Cholesky-type) factor, unique minimiser.
    Cholesky,
    /// `H` singular to working precision: minimum-norm minimiser on the retained subspace.
    MinimumNorm {
        /// Numerical rank of `H`.
        rank: usize,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum FactorData {
    /// Upper-triangular `R` in reversed decision order, `H = 2 Πᵀ RᵀR Π`.
    Triangular { r: Mat },
    /// Retained right singular vectors of `A` in the original order (dim×r) and the matching
    /// `1/λ` of `H` (`λ = 2σ²`).
    MinimumNorm { vectors: Mat, inv_values: Vec<f64> },
}

/// Factor of the condensed Hessian `H` (triangular from the least-squares QR, or the truncated
/// SVD when `H` is singular to working precision).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HessianFactor {
    dim: usize,
    condition_estimate: f64,
    data: FactorData,
}

fn normalise(v: &mut [f64]) -> f64 {
    let nrm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if nrm > 0.0 {
        v.iter_mut().for_each(|x| *x /= nrm);
    }
    nrm
}

/// In place: solve `Rᵀ y = b`, then `R z = y` (upper-triangular column-major `R`).
fn normal_solve_in_place(r: &Mat, b: &mut [f64]) {
    let n = r.nrows();
    let rs = r.as_slice();
    for j in 0..n {
        let col = &rs[j * n..(j + 1) * n];
        let s: f64 = col[..j].iter().zip(&b[..j]).map(|(a, x)| a * x).sum();
        b[j] = (b[j] - s) / col[j];
    }
    for j in (0..n).rev() {
        let col = &rs[j * n..(j + 1) * n];
        let zj = b[j] / col[j];
        b[j] = zj;
        for i in 0..j {
            b[i] -= col[i] * zj;
        }
    }
}

impl HessianFactor {
    /// Heap bytes of the factor (for memory accounting).
    pub(crate) fn heap_bytes(&self) -> usize {
        match &self.data {
            FactorData::Triangular { r } => super::check::mat_bytes(&[r]),
            FactorData::MinimumNorm {
                vectors,
                inv_values,
            } => super::check::mat_bytes(&[vectors]) + 8 * inv_values.len(),
        }
    }

    /// From the structured QR of the least-squares form: the factor of `H` and the first-move map
    /// `first = −(first m rows of A⁺ B)` on the right-hand-side columns carried through the QR.
    pub(crate) fn from_stacked(qr: StackedQr, m: usize) -> Result<(Self, Mat), MpcError> {
        let dim = qr.r.nrows();
        super::check::check_finite("R (least-squares factor)", &qr.r)?;
        super::check::check_finite("QᵀB (least-squares right-hand side)", &qr.c)?;
        let diag_ok = (0..dim).all(|i| qr.r[(i, i)] != 0.0);
        if diag_ok {
            let mut f = Self {
                dim,
                condition_estimate: f64::INFINITY,
                data: FactorData::Triangular { r: qr.r },
            };
            let kappa_h = f.estimate_condition();
            let kappa_r = kappa_h.sqrt();
            if kappa_r.is_finite() && kappa_r * dim as f64 * f64::EPSILON < 1.0 {
                f.condition_estimate = kappa_h.max(1.0);
                let first = match &f.data {
                    FactorData::Triangular { r } => first_from_triangular(r, &qr.c, m),
                    FactorData::MinimumNorm { .. } => unreachable!("just built as triangular"),
                };
                return Ok((f, first));
            }
            let r = match f.data {
                FactorData::Triangular { r } => r,
                FactorData::MinimumNorm { .. } => unreachable!("just built as triangular"),
            };
            return Self::minimum_norm(StackedQr { r, c: qr.c }, m);
        }
        Self::minimum_norm(qr, m)
    }

    /// Cholesky factor of an explicitly formed `H` (the rescaled Hessian of a scheduled `B(u)`):
    /// `Π H Π = 2 RᵀR` with `R` upper triangular, the same representation as the QR's. Forming `H`
    /// squares the condition number, so the factor is accepted only when the caller's upper bound
    /// `kappa_bound ≥ κ₂(H)` satisfies `κ·ε ≤ 1e-8` (a solve then errs by at most about 1e-8,
    /// relative); `None` otherwise or when `H` is not positive definite, and the caller falls
    /// back to the structured QR of the least-squares form. The bound is kept as the condition
    /// estimate.
    pub(crate) fn from_hessian(h: &Mat, kappa_bound: f64) -> Option<Self> {
        let n = h.nrows();
        if !(kappa_bound.is_finite() && kappa_bound * f64::EPSILON <= CHOLESKY_MAX_KAPPA_EPS) {
            return None;
        }
        if n == 0 || h.ncols() != n || !h.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut half_reversed = Mat::zeros(n, n);
        for (dst, src) in half_reversed
            .as_mut_slice()
            .chunks_exact_mut(n)
            .zip(h.as_slice().chunks_exact(n).rev())
        {
            for (d, s) in dst.iter_mut().zip(src.iter().rev()) {
                *d = 0.5 * s;
            }
        }
        let l = nalgebra::Cholesky::new(half_reversed)?.unpack();
        let r = l.transpose();
        if (0..n).any(|i| !(r[(i, i)] > 0.0 && r[(i, i)].is_finite())) {
            return None;
        }
        Some(Self {
            dim: n,
            condition_estimate: kappa_bound.max(1.0),
            data: FactorData::Triangular { r },
        })
    }

    /// The rank-revealing fallback: SVD of `R`, truncated at `dim·ε·σ_max`.
    fn minimum_norm(qr: StackedQr, m: usize) -> Result<(Self, Mat), MpcError> {
        let dim = qr.r.nrows();
        let svd = SVD::try_new(qr.r, true, true, f64::EPSILON, 10_000).ok_or_else(|| {
            MpcError::Numerical("SVD of the least-squares factor did not converge".into())
        })?;
        let (u, vt) = match (svd.u, svd.v_t) {
            (Some(u), Some(vt)) => (u, vt),
            _ => {
                return Err(MpcError::Numerical(
                    "SVD of the least-squares factor returned no singular vectors".into(),
                ))
            }
        };
        let sv = svd.singular_values;
        let smax = sv.max();
        let tol = dim as f64 * f64::EPSILON * smax;
        let keep: Vec<usize> = (0..sv.len())
            .filter(|&k| sv[k] > tol && smax > 0.0)
            .collect();
        let rank = keep.len();
        let n_rhs = qr.c.ncols();
        let mut vectors = Mat::zeros(dim, rank);
        let mut inv_values = Vec::with_capacity(rank);
        let mut first = Mat::zeros(m, n_rhs);
        let mut smin = f64::INFINITY;
        for (kk, &k) in keep.iter().enumerate() {
            let s = sv[k];
            smin = smin.min(s);
            for c in 0..dim {
                vectors[(c, kk)] = vt[(k, dim - 1 - c)];
            }
            inv_values.push(1.0 / (2.0 * s * s));
            // (u_kᵀ C) / σ_k, mapped by the first-move rows of v_k
            let uc = u.column(k).transpose() * &qr.c;
            for sidx in 0..m {
                let vk = vt[(k, dim - 1 - sidx)];
                for cc in 0..n_rhs {
                    first[(sidx, cc)] -= vk * uc[(0, cc)] / s;
                }
            }
        }
        let condition_estimate = if rank == 0 {
            f64::INFINITY
        } else {
            (smax / smin).powi(2)
        };
        Ok((
            Self {
                dim,
                condition_estimate,
                data: FactorData::MinimumNorm {
                    vectors,
                    inv_values,
                },
            },
            first,
        ))
    }

    /// Lower-bound estimate of `κ₂(H) = κ₂(R)²`: the largest column norm of `R` bounds `σ_max`
    /// from below, inverse iteration on `RᵀR` (solves with the factor) bounds `1/σ_min²` from below.
    fn estimate_condition(&self) -> f64 {
        let r = match &self.data {
            FactorData::Triangular { r } => r,
            FactorData::MinimumNorm { .. } => return self.condition_estimate,
        };
        let n = self.dim;
        let smax2 = r
            .as_slice()
            .chunks_exact(n)
            .enumerate()
            .map(|(j, col)| col[..=j].iter().map(|x| x * x).sum::<f64>())
            .fold(0.0, f64::max);
        let mut v: Vec<f64> = (0..n)
            .map(|i| 1.0 + (0.618_033_988_75 * (i as f64 + 1.0)).fract())
            .collect();
        normalise(&mut v);
        let mut inv = 0.0;
        for _ in 0..COND_ITERS {
            normal_solve_in_place(r, &mut v);
            inv = normalise(&mut v);
        }
        smax2 * inv
    }

    /// Dimension `N·m` of the decision.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Which solve is used.
    pub fn method(&self) -> SolveMethod {
        match &self.data {
            FactorData::Triangular { .. } => SolveMethod::Cholesky,
            FactorData::MinimumNorm { inv_values, .. } => SolveMethod::MinimumNorm {
                rank: inv_values.len(),
            },
        }
    }

    /// Estimated 2-norm condition number of `H` (a lower bound from 4 inverse iterations for the
    /// triangular path; `λ_max/λ_min` of the retained part for the minimum-norm path).
    pub fn condition_estimate(&self) -> f64 {
        self.condition_estimate
    }

    /// The matrix this factor represents (`2 Πᵀ RᵀR Π`, or `V Λ Vᵀ` on the retained subspace),
    /// for diagnostics and tests.
    pub fn reconstruct(&self) -> Mat {
        let n = self.dim;
        match &self.data {
            FactorData::Triangular { r } => {
                let hr = r.transpose() * r * 2.0;
                Mat::from_fn(n, n, |i, j| hr[(n - 1 - i, n - 1 - j)])
            }
            FactorData::MinimumNorm {
                vectors,
                inv_values,
            } => {
                let mut h = Mat::zeros(n, n);
                for (k, &iv) in inv_values.iter().enumerate() {
                    let v = vectors.column(k);
                    h += v * v.transpose() / iv;
                }
                h
            }
        }
    }

    /// `out = H⁻¹ rhs` (or `H⁺ rhs`, the minimum-norm solution) without allocation.
    pub fn solve_into(&self, rhs: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
        check_vec("rhs", rhs, self.dim)?;
        check_out("out", out, self.dim)?;
        self.solve_unchecked(rhs, out);
        Ok(())
    }

    fn solve_unchecked(&self, rhs: &[f64], out: &mut [f64]) {
        let n = self.dim;
        match &self.data {
            FactorData::Triangular { r } => {
                out.copy_from_slice(rhs);
                out.reverse();
                normal_solve_in_place(r, out);
                out.iter_mut().for_each(|x| *x *= 0.5);
                out.reverse();
            }
            FactorData::MinimumNorm {
                vectors,
                inv_values,
            } => {
                out.iter_mut().for_each(|x| *x = 0.0);
                for (vk, &ik) in vectors.as_slice().chunks_exact(n).zip(inv_values) {
                    let c = vk.iter().zip(rhs).map(|(a, b)| a * b).sum::<f64>() * ik;
                    for (o, &v) in out.iter_mut().zip(vk) {
                        *o += c * v;
                    }
                }
            }
        }
    }

    /// `H⁻¹ B` (or `H⁺ B`) column by column.
    pub fn solve_matrix(&self, b: &Mat) -> Result<Mat, MpcError> {
        super::check::check_shape("right-hand side", b, self.dim, b.ncols())?;
        super::check::check_finite("right-hand side", b)?;
        let mut x = Mat::zeros(self.dim, b.ncols());
        let mut buf = vec![0.0; self.dim];
        for c in 0..b.ncols() {
            let col = b.column(c);
            self.solve_unchecked(col.as_slice(), &mut buf);
            x.column_mut(c).copy_from_slice(&buf);
        }
        Ok(x)
    }
}

/// `−(last m rows of R⁻¹ C)` re-ordered to `u(0)`'s entries: the back-substitution's first block.
fn first_from_triangular(r: &Mat, c: &Mat, m: usize) -> Mat {
    let dim = r.nrows();
    let n_rhs = c.ncols();
    let o = dim - m;
    let mut z = c.rows(o, m).into_owned();
    for cc in 0..n_rhs {
        for i in (0..m).rev() {
            let mut s = z[(i, cc)];
            for k in i + 1..m {
                s -= r[(o + i, o + k)] * z[(k, cc)];
            }
            z[(i, cc)] = s / r[(o + i, o + i)];
        }
    }
    Mat::from_fn(m, n_rhs, |s, cc| -z[(m - 1 - s, cc)])
}

#[cfg(test)]
mod tests;
