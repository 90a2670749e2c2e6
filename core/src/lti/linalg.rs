//! Numerical helpers shared by the linear-systems code and the Riccati solvers: diagonal
//! balancing, the 1-norm, checked LU solves and inverses, and rank-revealing SVD / QR.

use nalgebra::linalg::LU;

use super::ss::{check_finite, LtiError, Mat};

/// Maximum number of balancing sweeps (convergence takes a few; the cap only bounds the work).
const MAX_BALANCE_SWEEPS: usize = 200;

/// Diagonal similarity scaling (powers of two) balancing the off-diagonal row and column
/// 1-norms of a square matrix (Parlett–Reinsch, as LAPACK `dgebal` without permutations).
///
/// Returns `d` such that `D⁻¹ A D` (entry `(i, j)` times `d[j] / d[i]`) is balanced; all ones for
/// fewer than two states or a non-finite `A`.
pub(crate) fn balance_scaling(a: &Mat) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0_f64; n];
    if n < 2 || !a.iter().all(|v| v.is_finite()) {
        return d;
    }
    let mut m = a.clone();
    for _sweep in 0..MAX_BALANCE_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for k in 0..n {
                if k != i {
                    c += m[(k, i)].abs();
                    r += m[(i, k)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / 2.0 && f < 1e150 {
                cc *= 2.0;
                rr /= 2.0;
                f *= 2.0;
            }
            while cc >= rr * 2.0 && f > 1e-150 {
                cc /= 2.0;
                rr *= 2.0;
                f /= 2.0;
            }
            if cc + rr < 0.95 * s {
                changed = true;
                d[i] *= f;
                for k in 0..n {
                    m[(k, i)] *= f;
                    m[(i, k)] /= f;
                }
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// `D⁻¹ A D` for the diagonal `d`.
pub(crate) fn scale_similarity(a: &Mat, d: &[f64]) -> Mat {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * d[j] / d[i])
}

/// The system `(T⁻¹AT, T⁻¹B, CT, D)` for the balancing `T` of [`balance_scaling`].
pub(crate) fn balance_system(a: &Mat, b: &Mat, c: &Mat) -> (Mat, Mat, Mat) {
    let t = balance_scaling(a);
    let n = a.nrows();
    let mut ab = a.clone();
    let mut bb = b.clone();
    let mut cb = c.clone();
    for i in 0..n {
        for j in 0..n {
            ab[(i, j)] *= t[j] / t[i];
        }
        bb.row_mut(i).scale_mut(1.0 / t[i]);
        cb.column_mut(i).scale_mut(t[i]);
    }
    (ab, bb, cb)
}

/// Diagonal balancing of the system matrix `[[A, B], [C, 0]]` (after SLICOT `TB01ID` and LAPACK
/// `DGEBAL`): `A ← D⁻¹ A D`, `B ← D⁻¹ B`, `C ← C D` with `D` a diagonal of powers of 2 (exact in
/// floating point) making the 1-norms of each state's row and column nearly equal. Unlike
/// [`balance_system`], the rows of `B` and columns of `C` take part in the balance.
pub(crate) fn balance_system_matrix(a: &mut Mat, b: &mut Mat, c: &mut Mat) {
    const RADIX: f64 = 2.0;
    const MAX_SWEEPS: usize = 200;
    let n = a.nrows();
    if n == 0 {
        return;
    }
    let mut snorm: f64 = 0.0;
    for j in 0..n {
        snorm = snorm.max(a.column(j).lp_norm(1) + c.column(j).lp_norm(1));
    }
    for j in 0..b.ncols() {
        snorm = snorm.max(b.column(j).lp_norm(1));
    }
    if snorm == 0.0 {
        return;
    }
    let sfmin = f64::MIN_POSITIVE / f64::EPSILON;
    let sfmax = 1.0 / sfmin;
    // maximum reduction when a row or column is zero (TB01ID's MAXRED = 10)
    let maxnrm = (snorm / 10.0).max(sfmin);
    let mut scale = vec![1.0f64; n];
    for _ in 0..MAX_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let mut co = 0.0;
            let mut ro = 0.0;
            for j in 0..n {
                if j != i {
                    co += a[(j, i)].abs();
                    ro += a[(i, j)].abs();
                }
            }
            co += c.column(i).lp_norm(1);
            ro += b.row(i).lp_norm(1);
            if co == 0.0 && ro == 0.0 {
                continue;
            }
            if co == 0.0 {
                if ro <= maxnrm {
                    continue;
                }
                co = maxnrm;
            }
            if ro == 0.0 {
                if co <= maxnrm {
                    continue;
                }
                ro = maxnrm;
            }
            let s = co + ro;
            let mut f = 1.0;
            let mut g = ro / RADIX;
            while co < g && f < sfmax / RADIX && co < sfmax / RADIX && ro > sfmin * RADIX {
                f *= RADIX;
                co *= RADIX;
                ro /= RADIX;
                g /= RADIX;
            }
            g = co / RADIX;
            while g >= ro && f > sfmin * RADIX && ro < sfmax / RADIX && g > sfmin * RADIX {
                f /= RADIX;
                co /= RADIX;
                g /= RADIX;
                ro *= RADIX;
            }
            if co + ro >= 0.95 * s {
                continue;
            }
            let newscale = scale[i] * f;
            if !(sfmin..=sfmax).contains(&newscale) {
                continue;
            }
            scale[i] = newscale;
            changed = true;
            let g = 1.0 / f;
            a.row_mut(i).scale_mut(g);
            a.column_mut(i).scale_mut(f);
            b.row_mut(i).scale_mut(g);
            c.column_mut(i).scale_mut(f);
        }
        if !changed {
            break;
        }
    }
}

/// 1-norm (maximum absolute column sum).
pub(crate) fn norm1(m: &Mat) -> f64 {
    m.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// LU with partial pivoting that refuses an (exactly or numerically) singular matrix.
pub(crate) fn lu_checked(
    m: &Mat,
    msg: &str,
) -> Result<LU<f64, nalgebra::Dyn, nalgebra::Dyn>, LtiError> {
    let n = m.nrows();
    let lu = LU::new(m.clone());
    let scale = m.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
    let u = lu.u();
    let tiny = f64::EPSILON * (n.max(1) as f64) * scale;
    for i in 0..n {
        let p = u[(i, i)];
        if !p.is_finite() || p.abs() <= tiny {
            return Err(LtiError::Numerical(msg.to_string()));
        }
    }
    Ok(lu)
}

/// Solve with a checked LU; a failure is reported as numerical trouble.
pub(crate) fn lu_solve(
    lu: &LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    b: &Mat,
) -> Result<Mat, LtiError> {
    if b.nrows() == 0 || b.ncols() == 0 {
        // nalgebra's triangular solves do not accept empty systems.
        return Ok(Mat::zeros(b.nrows(), b.ncols()));
    }
    lu.solve(b)
        .ok_or_else(|| LtiError::Numerical("singular matrix in a linear solve".into()))
}

/// `M⁻¹` and `‖M‖₁ ‖M⁻¹‖₁`, or `None` if `M` is singular (or its inverse not finite).
pub(crate) fn inverse_with_cond(m: &Mat) -> Option<(Mat, f64)> {
    let inv = m.clone().lu().try_inverse()?;
    if !inv.iter().all(|v| v.is_finite()) {
        return None;
    }
    let cond = norm1(m) * norm1(&inv);
    Some((inv, cond))
}

/// Full singular value decomposition `M = U Σ Vᵀ` with square orthogonal `U`, `V` and the
/// singular values in decreasing order.
pub(crate) struct FullSvd {
    /// Left singular vectors, rows×rows.
    pub u: Mat,
    /// Singular values, decreasing, `min(rows, cols)` of them.
    pub s: Vec<f64>,
    /// Right singular vectors transposed, cols×cols.
    pub vt: Mat,
}

/// Full SVD of `m` (see [`FullSvd`]) by `faer` (nalgebra 0.35's SVD returns wrong singular
/// vectors for some rank-deficient 2×2 matrices). The factorisation is checked:
/// `‖U Σ Vᵀ − M‖ ≤ 100·max(r, c)·ε·‖M‖` and orthogonal factors, else a numerical error.
pub(crate) fn full_svd(m: &Mat) -> Result<FullSvd, LtiError> {
    let (r, c) = m.shape();
    if r == 0 || c == 0 {
        return Ok(FullSvd {
            u: Mat::identity(r, r),
            s: Vec::new(),
            vt: Mat::identity(c, c),
        });
    }
    check_finite("matrix given to the SVD", m)?;
    let fm = faer::Mat::<f64>::from_fn(r, c, |i, j| m[(i, j)]);
    let svd = fm
        .svd()
        .map_err(|e| LtiError::Numerical(format!("the SVD did not converge: {e:?}")))?;
    let k = r.min(c);
    let (fu, fv, fs) = (svd.U(), svd.V(), svd.S().column_vector());
    // decreasing order (faer sorts; made certain here)
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| fs[j].total_cmp(&fs[i]));
    let perm = |j: usize| if j < k { order[j] } else { j };
    let u = Mat::from_fn(r, r, |i, j| fu[(i, perm(j))]);
    let v = Mat::from_fn(c, c, |i, j| fv[(i, perm(j))]);
    let s: Vec<f64> = order.iter().map(|&i| fs[i]).collect();
    let mut sigma = Mat::zeros(r, c);
    for (i, v) in s.iter().enumerate() {
        sigma[(i, i)] = *v;
    }
    let scale = m.norm().max(f64::MIN_POSITIVE);
    let limit = 100.0 * (r.max(c) as f64) * f64::EPSILON;
    let resid = (&u * &sigma * v.transpose() - m).norm() / scale;
    let orth_u = (u.transpose() * &u - Mat::identity(r, r)).amax();
    let orth_v = (v.transpose() * &v - Mat::identity(c, c)).amax();
    if !(resid <= limit && orth_u <= limit && orth_v <= limit) {
        return Err(LtiError::Numerical(format!(
            "the SVD is inaccurate (residual {resid:.2e}, orthogonality {:.2e})",
            orth_u.max(orth_v)
        )));
    }
    Ok(FullSvd {
        u,
        s,
        vt: v.transpose(),
    })
}

/// nalgebra's SVD of a real matrix with a bounded number of iterations (`SVD::new` has none: on
/// entries near the overflow threshold it has been seen to iterate for minutes). Refuses
/// non-finite entries; an error if the iteration does not converge.
pub(crate) fn svd(
    m: &Mat,
    want_u: bool,
    want_v: bool,
) -> Result<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>, LtiError> {
    check_finite("matrix given to the SVD", m)?;
    let max_iter = 1000 + 100 * m.nrows().max(m.ncols());
    let svd = nalgebra::SVD::try_new(m.clone(), want_u, want_v, f64::EPSILON, max_iter)
        .ok_or_else(|| {
            LtiError::Numerical(format!("the SVD did not converge in {max_iter} iterations"))
        })?;
    if svd.singular_values.iter().all(|s| s.is_finite()) {
        Ok(svd)
    } else {
        Err(LtiError::Numerical(
            "the SVD returned non-finite singular values".into(),
        ))
    }
}

/// Householder QR with column pivoting, `Qᵀ M P = R` (upper trapezoidal): returns the explicit
/// orthogonal `Q` (rows×rows) and `R`. Exact zeros of `M` that the reflectors do not touch stay
/// exact, so block structure (e.g. of appended systems) is not blurred by roundoff.
fn qr_colpiv(m: &Mat) -> (Mat, Mat) {
    let (rows, cols) = m.shape();
    let mut r = m.clone();
    let mut q = Mat::identity(rows, rows);
    for k in 0..rows.min(cols) {
        // pivot: the column of largest norm in rows k..
        let (mut best, mut bestn) = (k, -1.0);
        for j in k..cols {
            let nj = r.view((k, j), (rows - k, 1)).norm();
            if nj > bestn {
                best = j;
                bestn = nj;
            }
        }
        if bestn <= 0.0 {
            break;
        }
        r.swap_columns(k, best);
        let x = r.view((k, k), (rows - k, 1)).into_owned();
        let alpha = if x[0] >= 0.0 { -bestn } else { bestn };
        let mut v = x;
        v[0] -= alpha;
        let vv = v.norm_squared();
        if vv == 0.0 {
            continue;
        }
        // R[k.., k..] -= v (2 vᵀ R / vᵀv); Q[:, k..] -= (Q v) 2 vᵀ / vᵀv
        let blk = r.view((k, k), (rows - k, cols - k)).into_owned();
        let w = (v.transpose() * &blk) * (2.0 / vv);
        r.view_mut((k, k), (rows - k, cols - k))
            .copy_from(&(blk - &v * w));
        let qb = q.columns(k, rows - k).into_owned();
        let qv = &qb * &v * (2.0 / vv);
        q.columns_mut(k, rows - k)
            .copy_from(&(qb - qv * v.transpose()));
        r[(k, k)] = alpha;
        r.view_mut((k + 1, k), (rows - k - 1, 1)).fill(0.0);
    }
    (q, r)
}

/// Row compression `Uᵀ M = [M₁; ≈0]` with `M₁` of full row rank: the numerical rank from the
/// singular values (`tol`, `svlmax` as in [`rank_of`]) and `U` from a pivoted Householder QR
/// (structure preserving), or from the SVD when the QR's trailing rows are not below 10× the
/// rank threshold. Returns `Uᵀ` and the rank.
pub(crate) fn compress_rows(m: &Mat, tol: f64, svlmax: f64) -> Result<(Mat, usize), LtiError> {
    let rows = m.nrows();
    let svd = full_svd(m)?;
    let rank = rank_of(&svd.s, tol, svlmax);
    if rank == 0 || m.ncols() == 0 {
        return Ok((Mat::identity(rows, rows), rank));
    }
    let (q, r) = qr_colpiv(m);
    let thresh = tol * svd.s[0].max(svlmax);
    let tail = r.rows(rank, rows - rank).norm();
    if tail <= 10.0 * thresh {
        Ok((q.transpose(), rank))
    } else {
        Ok((svd.u.transpose(), rank))
    }
}

/// Numerical rank: the number of singular values above `tol·max(σ₁, svlmax)` (SLICOT `MB03OY`'s
/// rule, with exact singular values instead of incremental condition estimates).
pub(crate) fn rank_of(s: &[f64], tol: f64, svlmax: f64) -> usize {
    let Some(&s1) = s.first() else { return 0 };
    let thresh = tol * s1.max(svlmax);
    s.iter().take_while(|&&v| v > thresh && v > 0.0).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_svd_is_orthogonal_and_exact() {
        let m = Mat::from_row_slice(3, 2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        let f = full_svd(&m).unwrap();
        assert_eq!(f.u.shape(), (3, 3));
        assert_eq!(f.vt.shape(), (2, 2));
        assert!((f.u.transpose() * &f.u - Mat::identity(3, 3)).amax() < 1e-14);
        let mut sigma = Mat::zeros(3, 2);
        for (i, s) in f.s.iter().enumerate() {
            sigma[(i, i)] = *s;
        }
        assert!((&f.u * sigma * &f.vt - &m).amax() < 1e-13);
        assert!(f.s[0] >= f.s[1]);
    }

    #[test]
    fn pivoted_qr_compresses_and_keeps_block_structure() {
        // blkdiag of a rank-one 2×2 block and a 1×1 block
        let m = Mat::from_row_slice(3, 3, &[1.0, 2.0, 0.0, 2.0, 4.0, 0.0, 0.0, 0.0, 0.5]);
        let (q, r) = qr_colpiv(&m);
        assert!((q.transpose() * &q - Mat::identity(3, 3)).amax() < 1e-15);
        assert!((r.rows(2, 1)).amax() < 1e-15);
        let (ut, rank) = compress_rows(&m, 1e-12, 0.0).unwrap();
        assert_eq!(rank, 2);
        let c = &ut * &m;
        assert!(c.rows(2, 1).amax() < 1e-15);
        // the third column (other block) is untouched by the first block's reflector
        assert_eq!(c[(0, 2)].abs() + c[(1, 2)].abs() + c[(2, 2)].abs(), 0.5);
    }
}
