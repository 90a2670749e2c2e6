//! The kernels compiled for AVX2 + FMA (called only when the CPU has them): the portable
//! loops instantiated with fused multiply-adds, and two written with the vector intrinsics.

use super::portable::*;

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn dot_fma(a: &[f64], b: &[f64]) -> f64 {
    dot_with(a, b, f64::mul_add)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn weighted_dot_fma(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    weighted_with(a, b, w, f64::mul_add)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn axpy_fma(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yk, xk) in y.iter_mut().zip(x) {
        *yk = alpha.mul_add(*xk, *yk);
    }
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gemv_fma(a: &[f64], x: &[f64], out: &mut [f64]) {
    let nc = x.len();
    // SAFETY: the caller checked that `a` holds `out.len()` rows of `nc`.
    gemv_avx(|r| a.as_ptr().add(r * nc), x, out)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gemv_idx_fma(
    a: &[f64],
    stride: usize,
    idx: &[usize],
    x: &[f64],
    out: &mut [f64],
) {
    // SAFETY: the caller checked that every row `idx[t]` holds `x.len()` values within `a`.
    gemv_avx(|t| a.as_ptr().add(idx[t] * stride), x, out)
}

/// `out_r = row(r)ᵀ x` with `row(r)` a pointer to `x.len()` readable values: four rows at a
/// time, two four-lane accumulators each (eight independent chains of fused multiply-adds).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gemv_avx(row: impl Fn(usize) -> *const f64, x: &[f64], out: &mut [f64]) {
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };
    let nc = x.len();
    let (full8, full4) = (nc - nc % 8, nc - nc % 4);
    let xp = x.as_ptr();
    let hsum = |v: __m256d| {
        let mut t = [0.0; 4];
        // SAFETY: `t` holds four values.
        unsafe { _mm256_storeu_pd(t.as_mut_ptr(), v) };
        (t[0] + t[2]) + (t[1] + t[3])
    };
    let mut r = 0;
    while r + 4 <= out.len() {
        let p = [row(r), row(r + 1), row(r + 2), row(r + 3)];
        let mut lo = [_mm256_setzero_pd(); 4];
        let mut hi = [_mm256_setzero_pd(); 4];
        let mut c = 0;
        while c < full8 {
            let (x0, x1) = (_mm256_loadu_pd(xp.add(c)), _mm256_loadu_pd(xp.add(c + 4)));
            for q in 0..4 {
                lo[q] = _mm256_fmadd_pd(_mm256_loadu_pd(p[q].add(c)), x0, lo[q]);
                hi[q] = _mm256_fmadd_pd(_mm256_loadu_pd(p[q].add(c + 4)), x1, hi[q]);
            }
            c += 8;
        }
        if c < full4 {
            let x0 = _mm256_loadu_pd(xp.add(c));
            for q in 0..4 {
                lo[q] = _mm256_fmadd_pd(_mm256_loadu_pd(p[q].add(c)), x0, lo[q]);
            }
        }
        for q in 0..4 {
            let mut v = hsum(_mm256_add_pd(lo[q], hi[q]));
            for (k, xk) in x.iter().enumerate().skip(full4) {
                v = (*p[q].add(k)).mul_add(*xk, v);
            }
            out[r + q] = v;
        }
        r += 4;
    }
    for (t, o) in out.iter_mut().enumerate().skip(r) {
        let pt = row(t);
        let mut v = 0.0;
        for (k, xk) in x.iter().enumerate() {
            v = (*pt.add(k)).mul_add(*xk, v);
        }
        *o = v;
    }
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn axpy_rows_fma(
    a: &[f64],
    stride: usize,
    terms: &[(usize, f64)],
    y: &mut [f64],
) {
    axpy_rows_with(a, stride, terms, y, f64::mul_add)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn forward_rows_fma(
    l: &[f64],
    stride: usize,
    inv_diag: &[f64],
    rhs: &[f64],
    x: &mut [f64],
) {
    forward_rows_with(l, stride, inv_diag, rhs, x, f64::mul_add)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn backward_rows_fma(l: &[f64], stride: usize, inv_diag: &[f64], x: &mut [f64]) {
    backward_rows_with(l, stride, inv_diag, x, f64::mul_add)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn cholesky_upper_skip_fma(
    a: &mut [f64],
    kc: usize,
    diag: &[f64],
    tol: f64,
    most: usize,
    kept: &mut Vec<usize>,
) {
    cholesky_upper_skip_with(a, kc, diag, tol, most, kept, f64::mul_add)
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gram_upper_fma(m: &[f64], nk: usize, kcp: usize, kc: usize, out: &mut [f64]) {
    use std::arch::x86_64::{
        _mm256_broadcast_sd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };
    let mut col = [0.0; 4];
    for a0 in (0..kc).step_by(8) {
        let wide = a0 + 8 <= kcp;
        for b0 in (a0..kc).step_by(4) {
            // one register per column `b0 + q` of the block and half of its eight rows
            let mut lo = [_mm256_setzero_pd(); 4];
            let mut hi = [_mm256_setzero_pd(); 4];
            for row in m[..nk * kcp].chunks_exact(kcp) {
                let bv = &row[b0..b0 + 4];
                // SAFETY: `row` holds `kcp` values and `a0 + 4 ≤ kcp` (`a0 < kc ≤ kcp`, both
                // multiples of four), `a0 + 8 ≤ kcp` when `wide`.
                let va = _mm256_loadu_pd(row.as_ptr().add(a0));
                let vb = if wide {
                    _mm256_loadu_pd(row.as_ptr().add(a0 + 4))
                } else {
                    _mm256_setzero_pd()
                };
                for ((l, h), bq) in lo.iter_mut().zip(hi.iter_mut()).zip(bv) {
                    let q = _mm256_broadcast_sd(bq);
                    *l = _mm256_fmadd_pd(va, q, *l);
                    *h = _mm256_fmadd_pd(vb, q, *h);
                }
            }
            for (half, regs) in [(0, &lo), (4, &hi)] {
                for (q, reg) in regs.iter().enumerate().take(kc - b0) {
                    // SAFETY: `col` holds four values.
                    _mm256_storeu_pd(col.as_mut_ptr(), *reg);
                    let b = b0 + q;
                    for (p, &v) in col.iter().enumerate() {
                        let a = a0 + half + p;
                        if a < kc && b >= a {
                            out[a * kc + b] = v;
                        }
                    }
                }
            }
        }
    }
}
