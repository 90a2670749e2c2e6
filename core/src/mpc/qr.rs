//! The structured Householder QR of the weighted least-squares form of a condensed problem
//! (docs/method.md §8): the square-root route to the factor of `H`
//! ([`HessianFactor`](super::HessianFactor)).

use crate::deadline::{Deadline, Expired};
use crate::lti::Mat;

/// The weighted least-squares form of a condensed problem, `min ‖A U + B θ‖²`, given by blocks:
/// output rows `S_i Θ_{i,·}` (`S_i Ψ_t` in `markov_w` for `i < N`, `markov_wn` for `i = N`) with
/// right-hand side `rhs[i−1]` (`S_i` times the free response of output `i` to `θ`), and input
/// rows `T_R` on every decision block (`T_Rᵀ T_R = R`).
pub(crate) struct StackedLs<'a> {
    pub(crate) m: usize,
    pub(crate) markov_w: &'a [Mat],
    pub(crate) markov_wn: &'a [Mat],
    pub(crate) rhs: &'a [Mat],
    pub(crate) t_r: &'a Mat,
    /// Checked at each eliminated block (the QR is most of a long condensing).
    pub(crate) deadline: Deadline,
}

/// Result of the structured QR: `R` (upper triangular, decision entries in *reversed* order,
/// `H = 2 Πᵀ RᵀR Π`) and `C`, the first `N·m` rows of `Qᵀ B` (same order).
pub(crate) struct StackedQr {
    pub(crate) r: Mat,
    pub(crate) c: Mat,
}

/// Householder QR of the stacked least-squares matrix, exploiting its staircase structure.
///
/// Decision entries are taken in reversed order (`u(N−1)` first) and the rows of output `i` and
/// of input block `i−1` are appended when `u(i−1)` is eliminated: the rows that enter later are
/// exactly zero in the columns already eliminated, so each reflection touches only the rows
/// entered so far. Orthogonal transformations act on the un-squared data, so the accuracy is
/// governed by `κ(A)`, not by `κ(H) = κ(A)²` as in a normal-equation solve.
pub(crate) fn structured_qr(ls: &StackedLs<'_>) -> Result<StackedQr, Expired> {
    let m = ls.m;
    let n_h = ls.markov_w.len();
    let dim = n_h * m;
    let n_rhs = ls.rhs.first().map_or(0, |b| b.ncols());
    let rw = ls.markov_w.first().map_or(0, |b| b.nrows());
    let rwn = ls.markov_wn.first().map_or(0, |b| b.nrows());
    let mr = ls.t_r.nrows();
    let rows = n_h.saturating_sub(1) * rw + rwn + n_h * mr;
    let cols = dim + n_rhs;
    let mut a = Mat::zeros(rows, cols);
    let mut step_end = Vec::with_capacity(n_h);
    let mut row = 0;
    let rev = |c: usize| dim - 1 - c;
    for k in 0..n_h {
        let i = n_h - k; // output entering now (1-based)
        let j = n_h - 1 - k; // decision block eliminated now
        let markov = if i == n_h { ls.markov_wn } else { ls.markov_w };
        let ri = if i == n_h { rwn } else { rw };
        for jp in 0..i {
            let blk = &markov[i - 1 - jp];
            for s in 0..m {
                let col = rev(jp * m + s);
                for rr in 0..ri {
                    a[(row + rr, col)] = blk[(rr, s)];
                }
            }
        }
        let rhs = &ls.rhs[i - 1];
        for cc in 0..n_rhs {
            for rr in 0..ri {
                a[(row + rr, dim + cc)] = rhs[(rr, cc)];
            }
        }
        row += ri;
        for s in 0..m {
            let col = rev(j * m + s);
            for rr in 0..mr {
                a[(row + rr, col)] = ls.t_r[(rr, s)];
            }
        }
        row += mr;
        step_end.push(row);
    }

    let mut v = vec![0.0; rows];
    let data = a.as_mut_slice();
    for (k, &end) in step_end.iter().enumerate() {
        ls.deadline.check()?;
        for s in 0..m {
            let c = k * m + s;
            if c >= end {
                continue;
            }
            let len = end - c;
            let col = &mut data[c * rows + c..c * rows + end];
            let x0 = col[0];
            let tail2: f64 = col[1..].iter().map(|x| x * x).sum();
            if tail2 == 0.0 {
                continue; // already triangular in this column (R_cc = x0, possibly 0)
            }
            let alpha = (x0 * x0 + tail2).sqrt();
            let beta = if x0 >= 0.0 { -alpha } else { alpha };
            let tau = (beta - x0) / beta;
            let scale = 1.0 / (x0 - beta);
            v[0] = 1.0;
            for (vi, &xi) in v[1..len].iter_mut().zip(&col[1..]) {
                *vi = xi * scale;
            }
            col[0] = beta;
            col[1..].iter_mut().for_each(|x| *x = 0.0);
            let vv = &v[..len];
            for cc in c + 1..cols {
                let colv = &mut data[cc * rows + c..cc * rows + end];
                let w: f64 = vv.iter().zip(colv.iter()).map(|(p, q)| p * q).sum();
                if w != 0.0 {
                    let tw = tau * w;
                    for (x, &vi) in colv.iter_mut().zip(vv) {
                        *x -= tw * vi;
                    }
                }
            }
        }
    }
    let mut r = a.view((0, 0), (dim.min(rows), dim)).into_owned();
    for j in 0..dim {
        for i in j + 1..r.nrows() {
            r[(i, j)] = 0.0;
        }
    }
    if r.nrows() < dim {
        // fewer rows than unknowns: pad with zero rows (rank deficient)
        let mut full = Mat::zeros(dim, dim);
        full.view_mut((0, 0), (r.nrows(), dim)).copy_from(&r);
        r = full;
    }
    let mut c = Mat::zeros(dim, n_rhs);
    let keep = dim.min(rows);
    c.view_mut((0, 0), (keep, n_rhs))
        .copy_from(&a.view((0, dim), (keep, n_rhs)));
    Ok(StackedQr { r, c })
}
