//! The dense kernels of the split QP (`split_qp`): dot products, row updates, matrix–vector
//! products, triangular solves, a Gram matrix and its Cholesky factor, of a few dozen rows,
//! most of its time. Compiled twice, for the baseline target and for AVX2 + FMA (`avx`), and
//! the second used when the CPU has them (checked at run time, once per call of a whole
//! routine): the portable build (`portable`) otherwise runs two lanes where the hardware has
//! four, and no fused multiply-add.

#[cfg(target_arch = "x86_64")]
mod avx;
mod portable;
#[cfg(test)]
mod tests;

/// `aᵀ b` (the shorter length).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: `fast()` checked that this CPU has AVX2 and FMA, the features `dot_fma` is
        // compiled for; it reads only within the two slices.
        return unsafe { avx::dot_fma(a, b) };
    }
    portable::dot_with(a, b, |x, y, acc| acc + x * y)
}

/// `Σ a_k b_k w_k` (the shortest length).
#[inline]
pub(crate) fn weighted_dot(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`.
        return unsafe { avx::weighted_dot_fma(a, b, w) };
    }
    portable::weighted_with(a, b, w, |x, y, acc| acc + x * y)
}

/// `y ← y + α x` (the shorter length).
#[inline]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`.
        return unsafe { avx::axpy_fma(alpha, x, y) };
    }
    for (yk, xk) in y.iter_mut().zip(x) {
        *yk += alpha * xk;
    }
}

/// `out_r = a_rᵀ x` for the rows `a_r` of the row-major `a` (`out.len()` rows of `x.len()`
/// entries): four rows at a time, so that each chunk of `x` is loaded once for four of them.
pub(crate) fn gemv(a: &[f64], x: &[f64], out: &mut [f64]) {
    let nc = x.len();
    if a.len() < out.len() * nc {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`; `a` holds `out.len()` rows of `nc` (checked above).
        return unsafe { avx::gemv_fma(a, x, out) };
    }
    portable::gemv_with(
        |r| &a[r * nc..(r + 1) * nc],
        x,
        out,
        |x, y, acc| acc + x * y,
    )
}

/// `out_t = a_{idx_t}ᵀ x`, `a_r` the `x.len()` entries of `a` from `r·stride` (as [`gemv`],
/// the rows by index). Nothing is done when a row is out of `a` or `idx` is short.
pub(crate) fn gemv_idx(a: &[f64], stride: usize, idx: &[usize], x: &[f64], out: &mut [f64]) {
    let nc = x.len();
    if idx.len() < out.len() || idx[..out.len()].iter().any(|&r| r * stride + nc > a.len()) {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`; every row is within `a` (checked above).
        return unsafe { avx::gemv_idx_fma(a, stride, idx, x, out) };
    }
    portable::gemv_with(
        |t| &a[idx[t] * stride..idx[t] * stride + nc],
        x,
        out,
        |x, y, acc| acc + x * y,
    )
}

/// `y ← y + Σ_t α_t a_{r_t}` over the terms `(r_t, α_t)`, `a_r` the `y.len()` entries of `a`
/// from `r·stride`: four rows at a time, so that each chunk of `y` is loaded and stored once for
/// four of them. Nothing is done when a row is out of `a`.
pub(crate) fn axpy_rows(a: &[f64], stride: usize, terms: &[(usize, f64)], y: &mut [f64]) {
    if terms.iter().any(|&(r, _)| r * stride + y.len() > a.len()) {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`; every row is within `a` (checked above).
        return unsafe { avx::axpy_rows_fma(a, stride, terms, y) };
    }
    portable::axpy_rows_with(a, stride, terms, y, |x, y, acc| acc + x * y)
}

/// Solve `L x = rhs` by rows (`x_a = (rhs_a − L_a[..a]·x[..a]) / L_aa`, `1 / L_aa` given) for
/// the row-major lower-triangular `L` of row stride `stride`; `x.len()` rows (at most
/// `rhs.len()`, `inv_diag.len()`, and the rows of `l`).
pub(crate) fn forward_rows(l: &[f64], stride: usize, inv_diag: &[f64], rhs: &[f64], x: &mut [f64]) {
    let k = x.len();
    if k > rhs.len() || k > inv_diag.len() || (k > 0 && (k - 1) * stride + k > l.len()) {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`; the rows read are within `l` (checked above).
        return unsafe { avx::forward_rows_fma(l, stride, inv_diag, rhs, x) };
    }
    portable::forward_rows_with(l, stride, inv_diag, rhs, x, |x, y, acc| acc + x * y)
}

/// Solve `Lᵀ x = b` in place (`x` holds `b`), `L` as for [`forward_rows`]: by rows of `L`
/// as row updates (no chain of dependent subtractions down a strided column).
pub(crate) fn backward_rows(l: &[f64], stride: usize, inv_diag: &[f64], x: &mut [f64]) {
    let k = x.len();
    if k > inv_diag.len() || (k > 0 && (k - 1) * stride + k > l.len()) {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `forward_rows`.
        return unsafe { avx::backward_rows_fma(l, stride, inv_diag, x) };
    }
    portable::backward_rows_with(l, stride, inv_diag, x, |x, y, acc| acc + x * y)
}

/// The upper Cholesky factor `U` (`UᵀU = A`) of the symmetric row-major `kc × kc` matrix `a`,
/// in place in its upper triangle, right-looking (every update a contiguous row operation);
/// a row whose pivot is not above `tol · diag[b]` is passed over (it has updated nothing), and
/// rows stop being taken once `most` are; the rows taken into `kept`.
pub(crate) fn cholesky_upper_skip(
    a: &mut [f64],
    kc: usize,
    diag: &[f64],
    tol: f64,
    most: usize,
    kept: &mut Vec<usize>,
) {
    kept.clear();
    if a.len() < kc * kc || diag.len() < kc {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`; `a` holds `kc × kc` (checked above).
        return unsafe { avx::cholesky_upper_skip_fma(a, kc, diag, tol, most, kept) };
    }
    portable::cholesky_upper_skip_with(a, kc, diag, tol, most, kept, |x, y, acc| acc + x * y)
}

/// The upper triangle (`b ≥ a`) of `MᵀM` into the row-major `kc × kc` `out`, for the row-major
/// `nk × kcp` matrix `m` (`kcp ≥ kc` a multiple of four, the columns past `kc` zero): blocks of
/// four by four accumulated over `k` as outer products, those below the diagonal skipped.
pub(crate) fn gram_upper(m: &[f64], nk: usize, kcp: usize, kc: usize, out: &mut [f64]) {
    if !kcp.is_multiple_of(4) || kcp < kc || m.len() < nk * kcp || out.len() < kc * kc {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`; the sizes are checked above.
        return unsafe { avx::gram_upper_fma(m, nk, kcp, kc, out) };
    }
    portable::gram_upper_with(m, nk, kcp, kc, out, |x, y, acc| acc + x * y)
}

/// Whether this CPU has AVX2 and FMA (the standard library caches the answer).
#[cfg(target_arch = "x86_64")]
#[inline]
fn fast() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}
