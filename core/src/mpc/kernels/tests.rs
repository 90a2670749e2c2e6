//! The kernels against plain sums, and the portable build against the dispatched one.

use super::portable::*;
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
        // four rows and a partial block, and seven terms (one block and three left)
        let rows: Vec<f64> = (0..7 * len).map(|k| (k as f64 * 0.11).sin()).collect();
        let mut out = vec![0.0; 7];
        gemv(&rows, &b, &mut out);
        let mut sum = b.clone();
        let terms: Vec<(usize, f64)> = (0..7).map(|r| (r, 0.3 * r as f64 - 1.0)).collect();
        axpy_rows(&rows, len, &terms, &mut sum);
        for r in 0..7 {
            let row = &rows[r * len..(r + 1) * len];
            let want: f64 = row.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((out[r] - want).abs() <= 1e-13 * (1.0 + want.abs()), "{len}");
        }
        for k in 0..len {
            let want = b[k]
                + terms
                    .iter()
                    .map(|&(r, al)| al * rows[r * len + k])
                    .sum::<f64>();
            assert!((sum[k] - want).abs() <= 1e-13 * (1.0 + want.abs()), "{len}");
        }
        let mut y = b.clone();
        axpy(-0.5, &a, &mut y);
        for k in 0..len {
            assert!((y[k] - (b[k] - 0.5 * a[k])).abs() <= 1e-15, "{len}");
        }
    }
}

/// A deterministic fill in `(-1, 1)` with no linear structure (hashed sines).
fn fill(len: usize, seed: f64) -> Vec<f64> {
    (0..len)
        .map(|k| {
            let v = ((k as f64 + 1.0) * seed * 12.9898).sin() * 43758.5453;
            2.0 * (v - v.floor()) - 1.0
        })
        .collect()
}

/// The Gram kernel's upper triangle against plain sums, at sizes around its blocks.
#[test]
fn gram_upper_matches_plain_sums() {
    for kc in [1usize, 3, 4, 5, 8, 9, 13] {
        for nk in [0, 1, 7, 51] {
            let kcp = kc.div_ceil(4) * 4;
            let mut m = fill(nk * kcp, 0.731);
            for row in m.chunks_exact_mut(kcp) {
                row[kc..].iter_mut().for_each(|v| *v = 0.0);
            }
            let mut out = vec![f64::NAN; kc * kc];
            gram_upper(&m, nk, kcp, kc, &mut out);
            for a in 0..kc {
                for b in a..kc {
                    let want: f64 = (0..nk).map(|k| m[k * kcp + a] * m[k * kcp + b]).sum();
                    let got = out[a * kc + b];
                    assert!(
                        (got - want).abs() <= 1e-13 * (1.0 + want.abs()),
                        "{kc} {nk}"
                    );
                }
            }
        }
    }
}

/// The indexed product and the triangular solves against plain sums.
#[test]
fn indexed_product_and_triangular_solves_match_plain_sums() {
    let (n, stride) = (9, 11);
    let a = fill(12 * stride, 0.37);
    let x = fill(n, 1.1);
    let idx = [3, 0, 7, 7, 11, 2];
    let mut out = vec![0.0; idx.len()];
    gemv_idx(&a, stride, &idx, &x, &mut out);
    for (t, &r) in idx.iter().enumerate() {
        let want: f64 = (0..n).map(|k| a[r * stride + k] * x[k]).sum();
        assert!((out[t] - want).abs() <= 1e-13, "{t}");
    }
    // a well-conditioned lower triangle (stride 11, 9 rows)
    let mut l = fill(n * stride, 0.53);
    for r in 0..n {
        l[r * stride + r] = 2.0 + r as f64 * 0.1;
    }
    let inv: Vec<f64> = (0..n).map(|r| 1.0 / l[r * stride + r]).collect();
    let b = fill(n, 0.29);
    let mut z = vec![0.0; n];
    forward_rows(&l, stride, &inv, &b, &mut z);
    for r in 0..n {
        let lz: f64 = (0..=r).map(|c| l[r * stride + c] * z[c]).sum();
        assert!((lz - b[r]).abs() <= 1e-13, "forward {r}");
    }
    let mut w = b.clone();
    backward_rows(&l, stride, &inv, &mut w);
    for c in 0..n {
        let ltw: f64 = (c..n).map(|r| l[r * stride + c] * w[r]).sum();
        assert!((ltw - b[c]).abs() <= 1e-13, "backward {c}");
    }
}

/// The skipping Cholesky factor: a row dependent on earlier ones is passed over, the rows
/// kept are factored (`UᵀU` equals their block), and no more than `most` are kept.
#[test]
fn cholesky_skips_dependent_rows() {
    let (kc, nk) = (7, 5);
    // Gram matrix of 7 vectors in 5 dimensions, vector 3 = vector 0 + vector 1
    let mut v = fill(kc * nk, 0.91);
    for k in 0..nk {
        v[3 * nk + k] = v[k] + v[nk + k];
    }
    let gram: Vec<f64> = (0..kc * kc)
        .map(|e| {
            let (a, b) = (e / kc, e % kc);
            (0..nk).map(|k| v[a * nk + k] * v[b * nk + k]).sum()
        })
        .collect();
    let diag: Vec<f64> = (0..kc).map(|a| gram[a * kc + a]).collect();
    let mut u = gram.clone();
    let mut kept = Vec::new();
    cholesky_upper_skip(&mut u, kc, &diag, 1e-12, usize::MAX, &mut kept);
    // five independent directions: rows 0, 1, 2, 4, 5 (3 dependent, 6 past the rank)
    assert_eq!(kept, vec![0, 1, 2, 4, 5]);
    for (p, &a) in kept.iter().enumerate() {
        for &b in &kept[p..] {
            let utu: f64 = kept[..=p]
                .iter()
                .map(|&q| u[q * kc + a] * u[q * kc + b])
                .sum();
            let want = gram[a * kc + b];
            assert!((utu - want).abs() <= 1e-12 * (1.0 + want.abs()), "{a} {b}");
        }
    }
    let mut u = gram.clone();
    cholesky_upper_skip(&mut u, kc, &diag, 1e-12, 2, &mut kept);
    assert_eq!(kept, vec![0, 1]);
}

/// The portable builds of the kernels with an AVX2 one (what a CPU without AVX2 and FMA
/// runs) give the same values to rounding.
#[test]
fn portable_kernels_agree_with_the_dispatched_ones() {
    let plain = |x: f64, y: f64, acc: f64| acc + x * y;
    let (rows, nc) = (11, 13);
    let a = fill(rows * nc, 0.61);
    let x = fill(nc, 0.83);
    let (mut fast_out, mut slow_out) = (vec![0.0; rows], vec![0.0; rows]);
    gemv(&a, &x, &mut fast_out);
    gemv_with(|r| &a[r * nc..(r + 1) * nc], &x, &mut slow_out, plain);
    for (f, s) in fast_out.iter().zip(&slow_out) {
        assert!((f - s).abs() <= 1e-13, "gemv");
    }
    let (kc, kcp, nk) = (9, 12, 10);
    let mut m = fill(nk * kcp, 0.47);
    for row in m.chunks_exact_mut(kcp) {
        row[kc..].iter_mut().for_each(|v| *v = 0.0);
    }
    let (mut gf, mut gs) = (vec![0.0; kc * kc], vec![0.0; kc * kc]);
    gram_upper(&m, nk, kcp, kc, &mut gf);
    gram_upper_with(&m, nk, kcp, kc, &mut gs, plain);
    for a in 0..kc {
        for b in a..kc {
            assert!((gf[a * kc + b] - gs[a * kc + b]).abs() <= 1e-12, "gram");
            gf[b * kc + a] = gf[a * kc + b];
        }
    }
    let diag: Vec<f64> = (0..kc).map(|a| gf[a * kc + a]).collect();
    let (mut uf, mut us) = (gf.clone(), gf.clone());
    let (mut kf, mut ks) = (Vec::new(), Vec::new());
    cholesky_upper_skip(&mut uf, kc, &diag, 1e-12, usize::MAX, &mut kf);
    cholesky_upper_skip_with(&mut us, kc, &diag, 1e-12, usize::MAX, &mut ks, plain);
    assert_eq!(kf, ks);
    for a in 0..kc {
        for b in a..kc {
            assert!((uf[a * kc + b] - us[a * kc + b]).abs() <= 1e-10, "cholesky");
        }
    }
}
