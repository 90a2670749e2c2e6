//! Block recursions that condense the predictions into `H` and `F` without Kronecker products,
//! the rescaling of a condensed problem for a scaled input matrix, and small dense kernels. (The
//! structured QR of the weighted least-squares form of the same problem is in `qr.rs`.)
//!
//! Notation: the decision block `j` (`j = 0..N−1`) acts on the predicted outputs `i = j+1..N`
//! through the Markov block `Ψ_{i−1−j}`; outputs `i < N` are weighted by `W`, output `N` by `W_N`.

use super::check::{check_finite, check_shape};
use super::{HessianFactor, MpcError, PredictionModel};
use crate::lti::Mat;
use nalgebra::SymmetricEigen;

/// Accepted relative asymmetry of a weight matrix (it is then symmetrised).
const SYMMETRY_TOL: f64 = 1e-9;
/// Accepted negative eigenvalue of a weight, relative to its largest eigenvalue magnitude.
const PSD_TOL: f64 = 1e-10;

/// A validated weight `W` (symmetrised) and a factor `S` with `SᵀS = W` (rows = numerical rank).
pub(crate) struct Weight {
    pub(crate) w: Mat,
    pub(crate) s: Mat,
}

/// Validate a weight matrix (shape, finite, symmetric, positive semidefinite); return it
/// symmetrised with its square-root factor `S = Λ_+^{1/2} V_+ᵀ` (eigenvalues ≤ `dim·ε·λ_max`
/// dropped).
pub(crate) fn check_weight(what: &str, w: &Mat, dim: usize) -> Result<Weight, MpcError> {
    check_shape(what, w, dim, dim)?;
    check_finite(what, w)?;
    let scale = w.amax();
    if dim == 0 || scale == 0.0 {
        return Ok(Weight {
            w: w.clone(),
            s: Mat::zeros(0, dim),
        });
    }
    let asym = (w - w.transpose()).amax() / scale;
    if asym > SYMMETRY_TOL {
        return Err(MpcError::NotSymmetric {
            what: what.to_string(),
            asymmetry: asym,
        });
    }
    let ws = (w + w.transpose()) * 0.5;
    let eig = SymmetricEigen::try_new(ws.clone(), f64::EPSILON, 10_000)
        .ok_or_else(|| MpcError::Numerical(format!("{what}: eigenvalues did not converge")))?;
    let lmax = eig.eigenvalues.amax();
    let lmin = eig.eigenvalues.min();
    if lmin < -PSD_TOL * lmax {
        return Err(MpcError::NotPositiveSemidefinite {
            what: what.to_string(),
            min_eigenvalue: lmin,
        });
    }
    let tol = dim as f64 * f64::EPSILON * lmax;
    let keep: Vec<usize> = (0..dim).filter(|&i| eig.eigenvalues[i] > tol).collect();
    let mut s = Mat::zeros(keep.len(), dim);
    for (r, &i) in keep.iter().enumerate() {
        let sq = eig.eigenvalues[i].sqrt();
        for c in 0..dim {
            s[(r, c)] = sq * eig.eigenvectors[(c, i)];
        }
    }
    Ok(Weight { w: ws, s })
}

/// `out = a b` (`accumulate`: `out += a b`) with column-major loops (small, allocation-free).
pub(crate) fn mul_into(out: &mut Mat, a: &Mat, b: &Mat, accumulate: bool) {
    let (ar, ac) = a.shape();
    debug_assert_eq!(ac, b.nrows());
    debug_assert_eq!(out.shape(), (ar, b.ncols()));
    if !accumulate {
        out.fill(0.0);
    }
    if ar == 0 {
        return;
    }
    let asl = a.as_slice();
    let br = b.nrows();
    let bsl = b.as_slice();
    let osl = out.as_mut_slice();
    for j in 0..b.ncols() {
        let ocol = &mut osl[j * ar..(j + 1) * ar];
        for k in 0..ac {
            let bkj = bsl[j * br + k];
            if bkj != 0.0 {
                for (o, &v) in ocol.iter_mut().zip(&asl[k * ar..(k + 1) * ar]) {
                    *o += v * bkj;
                }
            }
        }
    }
}

/// `out += aᵀ b` (column dot products, allocation-free).
pub(crate) fn tr_mul_acc(out: &mut Mat, a: &Mat, b: &Mat) {
    let r = a.nrows();
    debug_assert_eq!(r, b.nrows());
    debug_assert_eq!(out.shape(), (a.ncols(), b.ncols()));
    if r == 0 {
        return;
    }
    let oc = out.nrows();
    let (asl, bsl) = (a.as_slice(), b.as_slice());
    let osl = out.as_mut_slice();
    for j in 0..b.ncols() {
        let bcol = &bsl[j * r..(j + 1) * r];
        for i in 0..a.ncols() {
            let acol = &asl[i * r..(i + 1) * r];
            osl[j * oc + i] += acol.iter().zip(bcol).map(|(x, y)| x * y).sum::<f64>();
        }
    }
}

/// `a b` as a new matrix (small products).
pub(crate) fn mul(a: &Mat, b: &Mat) -> Mat {
    let mut out = Mat::zeros(a.nrows(), b.ncols());
    mul_into(&mut out, a, b, false);
    out
}

/// `G_t = A_nk^t B_nk` for `t = 0..N−1` (the x_n Markov parameters; `B = [B_nk; 0]` and the
/// block-triangular `A` make the x_n part of `A^t B` equal to this).
pub(crate) fn markov_nominal(model: &PredictionModel, n_h: usize) -> Vec<Mat> {
    let mut g = Vec::with_capacity(n_h);
    g.push(model.b_nk().clone());
    for t in 1..n_h {
        let next = mul(model.a_nk(), &g[t - 1]);
        g.push(next);
    }
    g
}

/// `M_i = E_n A^i` for `i = 1..N` (index `i−1`): the free response of `x_n(i)` to the augmented
/// state `x(0)` (eq. 6), by `M_{i+1} = M_i A`.
pub(crate) fn free_response_nominal(model: &PredictionModel, n_h: usize) -> Vec<Mat> {
    let nn = model.n_nominal();
    let a = model.augmented_a();
    let mut out: Vec<Mat> = Vec::with_capacity(n_h);
    out.push(a.rows(0, nn).into_owned());
    for i in 1..n_h {
        let next = mul(&out[i - 1], &a);
        out.push(next);
    }
    out
}

/// `H = 2 (Θᵀ W̄ Θ + I_N ⊗ R)` for the block lower-triangular Toeplitz `Θ` with blocks
/// `Θ_{i,j} = Ψ_{i−1−j}` (`W̄ = diag(W, …, W, W_N)`), by running sums along each block diagonal:
/// `H_{a, a−d} = 2 [Σ_{t<s} Ψ_tᵀ W Ψ_{t+d} + Ψ_sᵀ W_N Ψ_{s+d}]`, `s = N−1−a`.
pub(crate) fn toeplitz_gram(psi: &[Mat], w: &Mat, w_n: &Mat, r: &Mat) -> Mat {
    let n_h = psi.len();
    let m = r.nrows();
    let ro = psi.first().map_or(0, |p| p.nrows());
    let bs = ro * m;
    // flat copies: Ψ_t, W Ψ_t and W_N Ψ_t, each ro×m column-major
    let mut flat = vec![0.0; 3 * n_h * bs];
    let (fp, rest) = flat.split_at_mut(n_h * bs);
    let (fw, fwn) = rest.split_at_mut(n_h * bs);
    for (t, g) in psi.iter().enumerate() {
        fp[t * bs..(t + 1) * bs].copy_from_slice(g.as_slice());
        fw[t * bs..(t + 1) * bs].copy_from_slice(mul(w, g).as_slice());
        fwn[t * bs..(t + 1) * bs].copy_from_slice(mul(w_n, g).as_slice());
    }
    let dim = n_h * m;
    let mut h = Mat::zeros(dim, dim);
    let hs = h.as_mut_slice();
    let mut acc = vec![0.0; m * m];
    // Σ_k x[k] y[k] over one column of two flat blocks
    let dot = |x: &[f64], y: &[f64]| -> f64 { x.iter().zip(y).map(|(a, b)| a * b).sum() };
    for d in 0..n_h {
        acc.iter_mut().for_each(|v| *v = 0.0);
        for s in 0..n_h - d {
            let ps = &fp[s * bs..(s + 1) * bs];
            let pn = &fwn[(s + d) * bs..(s + d + 1) * bs];
            let pw = &fw[(s + d) * bs..(s + d + 1) * bs];
            let a = n_h - 1 - s;
            let b = a - d;
            for c in 0..m {
                let pnc = &pn[c * ro..(c + 1) * ro];
                let pwc = &pw[c * ro..(c + 1) * ro];
                for rr in 0..m {
                    let psr = &ps[rr * ro..(rr + 1) * ro];
                    let v = 2.0 * (acc[c * m + rr] + dot(psr, pnc));
                    // block (a, b), entry (rr, c), and its mirror (b, a), entry (c, rr)
                    hs[(b * m + c) * dim + a * m + rr] = v;
                    hs[(a * m + rr) * dim + b * m + c] = v;
                    acc[c * m + rr] += dot(psr, pwc);
                }
            }
        }
    }
    // diagonal blocks: symmetrise exactly and add 2R
    for a in 0..n_h {
        for c in 0..m {
            for rr in c..m {
                let i = a * m + rr;
                let j = a * m + c;
                let v = 0.5 * (hs[j * dim + i] + hs[i * dim + j]) + (r[(rr, c)] + r[(c, rr)]);
                hs[j * dim + i] = v;
                hs[i * dim + j] = v;
            }
        }
    }
    h
}

/// Rows `j = 0..N−1` of `F = 2 [B_nkᵀ Λ_j]` with the adjoint recursion `Λ_{N−1} = y_N`,
/// `Λ_j = y_{j+1} + A_nkᵀ Λ_{j+1}` (`y[i−1]` is the term of output `i`): this is
/// `F_j = 2 Σ_{i>j} (A_nk^{i−1−j} B_nk)ᵀ y_i` in `O(N n_n² n)` flops.
pub(crate) fn adjoint_stack(a_nk: &Mat, b_nk: &Mat, y: &[Mat]) -> Mat {
    let n_h = y.len();
    let m = b_nk.ncols();
    let (nn, n) = y[n_h - 1].shape();
    let mut f = Mat::zeros(n_h * m, n);
    let mut lam = y[n_h - 1].clone();
    let mut tmp = Mat::zeros(nn, n);
    let mut blk = Mat::zeros(m, n);
    for j in (0..n_h).rev() {
        if j + 1 < n_h {
            tmp.copy_from(&y[j]);
            tr_mul_acc(&mut tmp, a_nk, &lam);
            std::mem::swap(&mut lam, &mut tmp);
        }
        blk.fill(0.0);
        tr_mul_acc(&mut blk, b_nk, &lam);
        f.view_mut((j * m, 0), (m, n)).copy_from(&(&blk * 2.0));
    }
    f
}

/// The Hessian of the same cost after the input matrix is scaled to `B·diag(d)` (every Markov
/// block `Ψ_t → Ψ_t D`): `H(D) = D̄ (H − 2 I⊗R) D̄ + 2 I⊗R`, `D̄ = I_N ⊗ diag(d)`, `m = d.len()`;
/// with it `‖D̄ (H − 2 I⊗R) D̄‖_∞` (largest absolute column sum of the scaled Gram part).
pub(crate) fn scaled_hessian(h: &Mat, r: &Mat, d: &[f64]) -> (Mat, f64) {
    let m = d.len();
    let dim = h.nrows();
    let dd: Vec<f64> = (0..dim).map(|i| d[i % m]).collect();
    let mut out = h.clone();
    let mut gram_norm = 0.0f64;
    if dim == 0 {
        return (out, gram_norm);
    }
    for (j, col) in out.as_mut_slice().chunks_exact_mut(dim).enumerate() {
        let dj = dd[j];
        for (o, di) in col.iter_mut().zip(&dd) {
            *o *= di * dj;
        }
        // the diagonal block: the ridge 2R is not scaled
        let (first, sj) = (j - j % m, j % m);
        let mut sum = 0.0;
        for si in 0..m {
            let i = first + si;
            let ridge = 2.0 * r[(si, sj)];
            let gram = dd[i] * dj * (h[(i, j)] - ridge);
            col[i] = gram + ridge;
            sum += gram.abs() - col[i].abs();
        }
        sum += col.iter().map(|v| v.abs()).sum::<f64>();
        gram_norm = gram_norm.max(sum);
    }
    (out, gram_norm)
}

/// `D̄ F` for `D̄ = I_N ⊗ diag(d)` (row `i` scaled by `d[i mod m]`), with each of the last
/// `tail_cols` columns `c` scaled by `d[c mod m]` as well (`F_u → D̄ F_u D`).
pub(crate) fn scaled_rows(f: &Mat, d: &[f64], tail_cols: usize) -> Mat {
    let m = d.len();
    let rows = f.nrows();
    let first_tail = f.ncols() - tail_cols;
    let dd: Vec<f64> = (0..rows).map(|i| d[i % m]).collect();
    let mut out = f.clone();
    if rows == 0 {
        return out;
    }
    for (j, col) in out.as_mut_slice().chunks_exact_mut(rows).enumerate() {
        let cj = if j >= first_tail {
            d[(j - first_tail) % m]
        } else {
            1.0
        };
        for (o, di) in col.iter_mut().zip(&dd) {
            *o *= di * cj;
        }
    }
    out
}

/// An upper bound on `κ₂(H)` for `H = G + 2 I⊗R` with `G ⪰ 0`: `(‖G‖_∞ + 2λ_max(R)) /
/// (2λ_min(R))` (`λ_min(H) ≥ 2λ_min(R)`, `λ_max(G) ≤ ‖G‖_∞`); infinite if `R` is singular.
pub(crate) fn ridge_condition_bound(gram_norm: f64, r: &Mat) -> f64 {
    let Some(eig) =
        nalgebra::SymmetricEigen::try_new(r.clone(), f64::EPSILON, 1000 + 100 * r.nrows())
    else {
        return f64::INFINITY;
    };
    let eig = eig.eigenvalues;
    let (r_min, r_max) = (eig.min(), eig.max());
    if r_min.is_nan() || r_min <= 0.0 || !gram_norm.is_finite() {
        return f64::INFINITY;
    }
    (gram_norm + 2.0 * r_max) / (2.0 * r_min)
}

/// The rescaled Hessian `H(D)` of [`scaled_hessian`] with its Cholesky factor, or `None` when
/// the factor would not be accurate enough (bound of [`ridge_condition_bound`]).
pub(crate) fn rescaled_factor(h: &Mat, r: &Mat, d: &[f64]) -> Option<(Mat, HessianFactor)> {
    let (h_d, gram_norm) = scaled_hessian(h, r, d);
    let factor = HessianFactor::from_hessian(&h_d, ridge_condition_bound(gram_norm, r))?;
    Some((h_d, factor))
}

/// `out += G v` for a column-major `G` (no allocation).
pub(crate) fn gemv_acc(out: &mut [f64], g: &Mat, v: &[f64]) {
    let rows = g.nrows();
    if rows == 0 {
        return;
    }
    for (col, &vj) in g.as_slice().chunks_exact(rows).zip(v) {
        if vj != 0.0 {
            for (o, &gij) in out.iter_mut().zip(col) {
                *o += gij * vj;
            }
        }
    }
}

/// `½ Uᵀ H U + qᵀ U` without allocation.
pub(crate) fn quadratic_value(h: &Mat, q: &[f64], u: &[f64]) -> f64 {
    let n = h.nrows();
    if n == 0 {
        return 0.0;
    }
    let mut val = 0.0;
    for (j, col) in h.as_slice().chunks_exact(n).enumerate() {
        let hu: f64 = col.iter().zip(u).map(|(a, b)| a * b).sum();
        val += 0.5 * hu * u[j] + q[j] * u[j];
    }
    val
}

#[cfg(test)]
mod tests;
