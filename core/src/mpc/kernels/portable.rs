//! The kernels' loops, generic in the multiply-add `f(x, y, acc) = acc + x·y` (fused in the
//! AVX2 build, plain in the portable one), written so that the compiler can vectorise them.

#[inline(always)]
pub(super) fn forward_rows_with(
    l: &[f64],
    stride: usize,
    inv_diag: &[f64],
    rhs: &[f64],
    x: &mut [f64],
    f: impl Fn(f64, f64, f64) -> f64 + Copy,
) {
    for a in 0..x.len() {
        let v = rhs[a] - dot_with(&l[a * stride..a * stride + a], &x[..a], f);
        x[a] = v * inv_diag[a];
    }
}

#[inline(always)]
pub(super) fn backward_rows_with(
    l: &[f64],
    stride: usize,
    inv_diag: &[f64],
    x: &mut [f64],
    f: impl Fn(f64, f64, f64) -> f64 + Copy,
) {
    for a in (0..x.len()).rev() {
        let v = x[a] * inv_diag[a];
        x[a] = v;
        for (xb, lb) in x[..a].iter_mut().zip(&l[a * stride..a * stride + a]) {
            *xb = f(-v, *lb, *xb);
        }
    }
}

#[inline(always)]
pub(super) fn cholesky_upper_skip_with(
    a: &mut [f64],
    kc: usize,
    diag: &[f64],
    tol: f64,
    most: usize,
    kept: &mut Vec<usize>,
    f: impl Fn(f64, f64, f64) -> f64 + Copy,
) {
    // panels of up to four rows: each panel row takes the updates of the panel rows kept
    // before it, then the rows below the panel take the panel's (one pass over each for up to
    // four pivots)
    let mut b0 = 0;
    while b0 < kc && kept.len() < most {
        let b1 = (b0 + 4).min(kc);
        let first = kept.len();
        for b in b0..b1 {
            if kept.len() >= most {
                break;
            }
            for &p in &kept[first..] {
                let (head, tail) = a.split_at_mut(b * kc);
                let up = &head[p * kc..(p + 1) * kc];
                let g = -up[b];
                if g != 0.0 {
                    for (r, u) in tail[b..kc].iter_mut().zip(&up[b..kc]) {
                        *r = f(g, *u, *r);
                    }
                }
            }
            let pivot = a[b * kc + b];
            if pivot.partial_cmp(&(tol * diag[b])) != Some(std::cmp::Ordering::Greater) {
                continue;
            }
            let root = pivot.sqrt();
            let inv = 1.0 / root;
            a[b * kc + b] = root;
            for v in &mut a[b * kc + b + 1..(b + 1) * kc] {
                *v *= inv;
            }
            kept.push(b);
        }
        let panel = &kept[first..];
        let (head, tail) = a.split_at_mut(b1 * kc);
        match *panel {
            [p0, p1, p2, p3] => {
                let (u0, u1, u2, u3) = (
                    &head[p0 * kc..(p0 + 1) * kc],
                    &head[p1 * kc..(p1 + 1) * kc],
                    &head[p2 * kc..(p2 + 1) * kc],
                    &head[p3 * kc..(p3 + 1) * kc],
                );
                for c in b1..kc {
                    let (g0, g1, g2, g3) = (-u0[c], -u1[c], -u2[c], -u3[c]);
                    let row = &mut tail[(c - b1) * kc + c..(c - b1 + 1) * kc];
                    for (k, r) in row.iter_mut().enumerate() {
                        let at = c + k;
                        *r = f(g3, u3[at], f(g2, u2[at], f(g1, u1[at], f(g0, u0[at], *r))));
                    }
                }
            }
            _ => {
                for &p in panel {
                    let up = &head[p * kc..(p + 1) * kc];
                    for c in b1..kc {
                        let g = -up[c];
                        if g != 0.0 {
                            let row = &mut tail[(c - b1) * kc + c..(c - b1 + 1) * kc];
                            for (r, u) in row.iter_mut().zip(&up[c..]) {
                                *r = f(g, *u, *r);
                            }
                        }
                    }
                }
            }
        }
        b0 = b1;
    }
}

#[inline(always)]
pub(super) fn gram_upper_with(
    m: &[f64],
    nk: usize,
    kcp: usize,
    kc: usize,
    out: &mut [f64],
    f: impl Fn(f64, f64, f64) -> f64 + Copy,
) {
    for a0 in (0..kc).step_by(4) {
        for b0 in (a0..kc).step_by(4) {
            let mut acc = [[0.0; 4]; 4];
            for row in m[..nk * kcp].chunks_exact(kcp) {
                let (av, bv) = (&row[a0..a0 + 4], &row[b0..b0 + 4]);
                for (accp, &ap) in acc.iter_mut().zip(av) {
                    for (q, &bq) in bv.iter().enumerate() {
                        accp[q] = f(ap, bq, accp[q]);
                    }
                }
            }
            for (p, accp) in acc.iter().enumerate().take(kc - a0) {
                let a = a0 + p;
                for (q, &v) in accp.iter().enumerate().take(kc - b0) {
                    let b = b0 + q;
                    if b >= a {
                        out[a * kc + b] = v;
                    }
                }
            }
        }
    }
}

/// [`gemv`] with `f(x, y, acc) = acc + x·y`, fused or not, row `r` of the product being row
/// `row(r)` of the matrix: four rows, each with a four-lane accumulator, over four-column
/// chunks, and the rows and columns left over one by one.
#[inline(always)]
pub(super) fn gemv_with<'a>(
    row: impl Fn(usize) -> &'a [f64],
    x: &[f64],
    out: &mut [f64],
    f: impl Fn(f64, f64, f64) -> f64 + Copy,
) {
    let nc = x.len();
    let full = nc - nc % 4;
    let mut r = 0;
    while r + 4 <= out.len() {
        let rows = [row(r), row(r + 1), row(r + 2), row(r + 3)];
        let mut acc = [[0.0; 4]; 4];
        for c in (0..full).step_by(4) {
            let xc = &x[c..c + 4];
            for (accq, row) in acc.iter_mut().zip(&rows) {
                let rc = &row[c..c + 4];
                for l in 0..4 {
                    accq[l] = f(rc[l], xc[l], accq[l]);
                }
            }
        }
        for (q, (accq, row)) in acc.iter().zip(&rows).enumerate() {
            let mut v = (accq[0] + accq[2]) + (accq[1] + accq[3]);
            for c in full..nc {
                v = f(row[c], x[c], v);
            }
            out[r + q] = v;
        }
        r += 4;
    }
    for (q, o) in out.iter_mut().enumerate().skip(r) {
        *o = dot_with(row(q), x, f);
    }
}

/// [`axpy_rows`] with `f(x, y, acc) = acc + x·y`, fused or not.
#[inline(always)]
pub(super) fn axpy_rows_with(
    a: &[f64],
    stride: usize,
    terms: &[(usize, f64)],
    y: &mut [f64],
    f: impl Fn(f64, f64, f64) -> f64,
) {
    let n = y.len();
    let row = |r: usize| &a[r * stride..r * stride + n];
    let mut chunks = terms.chunks_exact(4);
    for t in &mut chunks {
        let (x0, x1, x2, x3) = (row(t[0].0), row(t[1].0), row(t[2].0), row(t[3].0));
        let (a0, a1, a2, a3) = (t[0].1, t[1].1, t[2].1, t[3].1);
        for k in 0..n {
            y[k] = f(a3, x3[k], f(a2, x2[k], f(a1, x1[k], f(a0, x0[k], y[k]))));
        }
    }
    for &(r, alpha) in chunks.remainder() {
        for (yk, xk) in y.iter_mut().zip(row(r)) {
            *yk = f(alpha, *xk, *yk);
        }
    }
}

/// `Σ f(a_k, b_k, ·)` with eight accumulators (two four-lane registers: a reduction the
/// compiler can pipeline and vectorise); `f(x, y, acc)` is `acc + x·y`, fused or not.
#[inline(always)]
pub(super) fn dot_with(a: &[f64], b: &[f64], f: impl Fn(f64, f64, f64) -> f64 + Copy) -> f64 {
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
pub(super) fn weighted_with(
    a: &[f64],
    b: &[f64],
    w: &[f64],
    f: impl Fn(f64, f64, f64) -> f64,
) -> f64 {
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
pub(super) fn sum8(acc: &[f64; 8]) -> f64 {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}
