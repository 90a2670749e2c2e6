//! The dense kernels of the split QP (`split_qp`): dot products and row updates of a few
//! dozen entries, most of its time. Compiled twice, for the baseline target and for AVX2 + FMA,
//! and the second used when the CPU has them (checked at run time): the portable build otherwise
//! runs two lanes where the hardware has four, and no fused multiply-add.

/// `aᵀ b` (the shorter length).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: `fast()` checked that this CPU has AVX2 and FMA, the features `dot_fma` is
        // compiled for; it reads only within the two slices.
        return unsafe { dot_fma(a, b) };
    }
    dot_with(a, b, |x, y, acc| acc + x * y)
}

/// `Σ a_k b_k w_k` (the shortest length).
#[inline]
pub(crate) fn weighted_dot(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`.
        return unsafe { weighted_dot_fma(a, b, w) };
    }
    weighted_with(a, b, w, |x, y, acc| acc + x * y)
}

/// `y ← y + α x` (the shorter length).
#[inline]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if fast() {
        // SAFETY: as for `dot`.
        return unsafe { axpy_fma(alpha, x, y) };
    }
    for (yk, xk) in y.iter_mut().zip(x) {
        *yk += alpha * xk;
    }
}

/// Whether this CPU has AVX2 and FMA (the standard library caches the answer).
#[cfg(target_arch = "x86_64")]
#[inline]
fn fast() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_fma(a: &[f64], b: &[f64]) -> f64 {
    dot_with(a, b, f64::mul_add)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn weighted_dot_fma(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    weighted_with(a, b, w, f64::mul_add)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn axpy_fma(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yk, xk) in y.iter_mut().zip(x) {
        *yk = alpha.mul_add(*xk, *yk);
    }
}

/// `Σ f(a_k, b_k, ·)` with eight accumulators (two four-lane registers: a reduction the
/// compiler can pipeline and vectorise); `f(x, y, acc)` is `acc + x·y`, fused or not.
#[inline(always)]
fn dot_with(a: &[f64], b: &[f64], f: impl Fn(f64, f64, f64) -> f64) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail = f(*x, *y, tail);
    }
    let mut acc = [0.0; 8];
    for (x, y) in ca.zip(cb) {
        for q in 0..8 {
            acc[q] = f(x[q], y[q], acc[q]);
        }
    }
    sum8(&acc) + tail
}

/// As [`dot_with`], of `a_k (b_k w_k)`.
#[inline(always)]
fn weighted_with(a: &[f64], b: &[f64], w: &[f64], f: impl Fn(f64, f64, f64) -> f64) -> f64 {
    let len = a.len().min(b.len()).min(w.len());
    let (a, b, w) = (&a[..len], &b[..len], &w[..len]);
    let (ca, cb, cw) = (a.chunks_exact(8), b.chunks_exact(8), w.chunks_exact(8));
    let mut tail = 0.0;
    for ((x, y), z) in ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .zip(cw.remainder())
    {
        tail = f(*x, y * z, tail);
    }
    let mut acc = [0.0; 8];
    for ((x, y), z) in ca.zip(cb).zip(cw) {
        for q in 0..8 {
            acc[q] = f(x[q], y[q] * z[q], acc[q]);
        }
    }
    sum8(&acc) + tail
}

#[inline(always)]
fn sum8(acc: &[f64; 8]) -> f64 {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The kernels against plain sums, at lengths around the eight-lane blocks.
    #[test]
    fn kernels_match_plain_sums() {
        for len in [0, 1, 7, 8, 9, 15, 16, 17, 50, 103] {
            let a: Vec<f64> = (0..len).map(|k| (k as f64 * 0.37).sin()).collect();
            let b: Vec<f64> = (0..len).map(|k| (k as f64 * 1.3).cos() + 0.5).collect();
            let w: Vec<f64> = (0..len).map(|k| 1.0 / (1.0 + k as f64)).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            let plain_w: f64 = a.iter().zip(&b).zip(&w).map(|((x, y), z)| x * y * z).sum();
            assert!(
                (dot(&a, &b) - plain).abs() <= 1e-13 * (1.0 + plain.abs()),
                "{len}"
            );
            let got = weighted_dot(&a, &b, &w);
            assert!(
                (got - plain_w).abs() <= 1e-13 * (1.0 + plain_w.abs()),
                "{len}"
            );
            let mut y = b.clone();
            axpy(-0.5, &a, &mut y);
            for k in 0..len {
                assert!((y[k] - (b[k] - 0.5 * a[k])).abs() <= 1e-15, "{len}");
            }
        }
    }
}
