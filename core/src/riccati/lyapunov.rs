//! Lyapunov and Stein equations by the Bartels–Stewart method on nalgebra's real Schur form,
//! after a diagonal balancing of `A`.

use super::error::RiccatiError;
use crate::lti::{balance_scaling, real_schur, Mat};

/// Which linear matrix equation is solved.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// `AᵀX + XA + C = 0`.
    Lyapunov,
    /// `AᵀXA − X + C = 0`.
    Stein,
}

/// Solve the continuous Lyapunov equation `AᵀX + XA + C = 0` (Bartels–Stewart).
///
/// Uniquely solvable when no two eigenvalues of `A` satisfy `λᵢ + λⱼ = 0` (e.g. `A` stable);
/// otherwise an error is returned. For the controllability Gramian (`AP + PAᵀ + BBᵀ = 0`) pass `Aᵀ`.
pub fn solve_lyapunov(a: &Mat, c: &Mat) -> Result<Mat, RiccatiError> {
    solve(a, c, Kind::Lyapunov)
}

/// Solve the Stein (discrete Lyapunov) equation `AᵀXA − X + C = 0` (Bartels–Stewart).
///
/// Uniquely solvable when no two eigenvalues of `A` satisfy `λᵢ λⱼ = 1` (e.g. `A` Schur stable);
/// otherwise an error is returned.
pub fn solve_stein(a: &Mat, c: &Mat) -> Result<Mat, RiccatiError> {
    solve(a, c, Kind::Stein)
}

fn solve(a: &Mat, c: &Mat, kind: Kind) -> Result<Mat, RiccatiError> {
    let n = a.nrows();
    if !a.is_square() {
        return Err(RiccatiError::shape("A", a, n, n));
    }
    if c.shape() != (n, n) {
        return Err(RiccatiError::shape("C", c, n, n));
    }
    RiccatiError::check_finite("A", a)?;
    RiccatiError::check_finite("C", c)?;
    if n == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    // Balance: Â = D⁻¹AD, X̂ = DXD, Ĉ = DCD satisfy the same equation.
    let d = balance_scaling(a);
    let ah = Mat::from_fn(n, n, |i, j| a[(i, j)] * d[j] / d[i]);
    let ch = Mat::from_fn(n, n, |i, j| c[(i, j)] * d[i] * d[j]);
    let (u, t) = real_schur(&ah).ok_or_else(|| {
        RiccatiError::Numerical("the Schur decomposition of A did not converge".into())
    })?;
    let f = -(u.transpose() * &ch * &u);
    let y = solve_quasi_triangular(&t, &f, kind)?;
    let xh = &u * y * u.transpose();
    let x = Mat::from_fn(n, n, |i, j| xh[(i, j)] / (d[i] * d[j]));
    if !x.iter().all(|v| v.is_finite()) {
        return Err(RiccatiError::Numerical(
            "the Lyapunov solution overflowed (A is too close to a singular equation)".into(),
        ));
    }
    Ok(x)
}

/// The 1×1 and 2×2 diagonal blocks `(start, size)` of a quasi-upper-triangular matrix.
fn schur_blocks(t: &Mat) -> Result<Vec<(usize, usize)>, RiccatiError> {
    let n = t.nrows();
    let mut blocks = Vec::with_capacity(n);
    let mut i = 0;
    while i < n {
        if i + 1 < n && t[(i + 1, i)] != 0.0 {
            if i + 2 < n && t[(i + 2, i + 1)] != 0.0 {
                return Err(RiccatiError::Numerical(
                    "the real Schur form has overlapping 2x2 blocks".into(),
                ));
            }
            blocks.push((i, 2));
            i += 2;
        } else {
            blocks.push((i, 1));
            i += 1;
        }
    }
    Ok(blocks)
}

/// Solve `TᵀY + YT = F` (Lyapunov) or `TᵀYT − Y = F` (Stein) for quasi-upper-triangular `T`,
/// block by block (Bartels–Stewart back substitution).
#[allow(clippy::needless_range_loop)]
fn solve_quasi_triangular(t: &Mat, f: &Mat, kind: Kind) -> Result<Mat, RiccatiError> {
    let n = t.nrows();
    let blocks = schur_blocks(t)?;
    let tnorm = t.norm().max(f64::MIN_POSITIVE);
    let tiny = match kind {
        Kind::Lyapunov => 4.0 * f64::EPSILON * tnorm,
        Kind::Stein => 4.0 * f64::EPSILON * tnorm.powi(2).max(1.0),
    };
    let mut y = Mat::zeros(n, n);
    // Stein only: rows of Y[:, J]·T_JJ already computed for the current column block.
    let mut yt = Mat::zeros(n, 2);
    let mut z = Mat::zeros(n, 2);
    for &(j0, q) in &blocks {
        // Z = Y[:, 0..j0] · T[0..j0, J]
        for k in 0..n {
            for cc in 0..q {
                let mut s = 0.0;
                for l in 0..j0 {
                    s += y[(k, l)] * t[(l, j0 + cc)];
                }
                z[(k, cc)] = s;
            }
        }
        for &(i0, p) in &blocks {
            let mut rhs = [[0.0_f64; 2]; 2];
            for r in 0..p {
                for cc in 0..q {
                    let ri = i0 + r;
                    let mut s = f[(ri, j0 + cc)];
                    match kind {
                        Kind::Lyapunov => {
                            for k in 0..i0 {
                                s -= t[(k, ri)] * y[(k, j0 + cc)];
                            }
                            s -= z[(ri, cc)];
                        }
                        Kind::Stein => {
                            for k in 0..(i0 + p) {
                                s -= t[(k, ri)] * z[(k, cc)];
                            }
                            for k in 0..i0 {
                                s -= t[(k, ri)] * yt[(k, cc)];
                            }
                        }
                    }
                    rhs[r][cc] = s;
                }
            }
            let sol = solve_block(t, i0, p, j0, q, &rhs, kind, tiny)?;
            for r in 0..p {
                for cc in 0..q {
                    y[(i0 + r, j0 + cc)] = sol[r][cc];
                }
            }
            if kind == Kind::Stein {
                for r in 0..p {
                    for cc in 0..q {
                        let mut s = 0.0;
                        for l in 0..q {
                            s += sol[r][l] * t[(j0 + l, j0 + cc)];
                        }
                        yt[(i0 + r, cc)] = s;
                    }
                }
            }
        }
    }
    Ok(y)
}

/// Solve the small (≤ 4 unknowns) Kronecker system of one block pair with complete pivoting.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn solve_block(
    t: &Mat,
    i0: usize,
    p: usize,
    j0: usize,
    q: usize,
    rhs: &[[f64; 2]; 2],
    kind: Kind,
    tiny: f64,
) -> Result<[[f64; 2]; 2], RiccatiError> {
    let dim = p * q;
    let mut k = [[0.0_f64; 4]; 4];
    let mut b = [0.0_f64; 4];
    // vec index of Y(r, c) is c·p + r.
    for c in 0..q {
        for r in 0..p {
            let row = c * p + r;
            b[row] = rhs[r][c];
            match kind {
                Kind::Lyapunov => {
                    for s in 0..p {
                        k[row][c * p + s] += t[(i0 + s, i0 + r)];
                    }
                    for s in 0..q {
                        k[row][s * p + r] += t[(j0 + s, j0 + c)];
                    }
                }
                Kind::Stein => {
                    for s in 0..p {
                        for u in 0..q {
                            k[row][u * p + s] += t[(i0 + s, i0 + r)] * t[(j0 + u, j0 + c)];
                        }
                    }
                    k[row][row] -= 1.0;
                }
            }
        }
    }
    // Gaussian elimination with complete pivoting.
    let mut perm = [0usize, 1, 2, 3];
    for col in 0..dim {
        let (mut pr, mut pc, mut best) = (col, col, -1.0);
        for r in col..dim {
            for c in col..dim {
                if k[r][c].abs() > best {
                    best = k[r][c].abs();
                    pr = r;
                    pc = c;
                }
            }
        }
        if best.is_nan() || best <= tiny {
            return Err(RiccatiError::Numerical(match kind {
                Kind::Lyapunov => {
                    "the Lyapunov equation is singular: A has eigenvalues with λi + λj = 0".into()
                }
                Kind::Stein => {
                    "the Stein equation is singular: A has eigenvalues with λi·λj = 1".into()
                }
            }));
        }
        k.swap(col, pr);
        b.swap(col, pr);
        if pc != col {
            for row in k.iter_mut() {
                row.swap(col, pc);
            }
            perm.swap(col, pc);
        }
        for r in (col + 1)..dim {
            let factor = k[r][col] / k[col][col];
            if factor != 0.0 {
                for c in col..dim {
                    k[r][c] -= factor * k[col][c];
                }
                b[r] -= factor * b[col];
            }
        }
    }
    let mut xs = [0.0_f64; 4];
    for row in (0..dim).rev() {
        let mut s = b[row];
        for c in (row + 1)..dim {
            s -= k[row][c] * xs[c];
        }
        xs[row] = s / k[row][row];
    }
    let mut out = [[0.0_f64; 2]; 2];
    for (pos, &var) in perm.iter().enumerate().take(dim) {
        let (r, c) = (var % p, var / p);
        out[r][c] = xs[pos];
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random matrix with entries in (-1, 1).
    fn pseudo_random(n: usize, m: usize, seed: u64) -> Mat {
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        Mat::from_fn(n, m, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
    }

    fn shifted_stable(n: usize, seed: u64, margin: f64) -> Mat {
        let a = pseudo_random(n, n, seed);
        let e = crate::lti::eigenvalues(&a);
        let max_re = e.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        a - Mat::identity(n, n) * (max_re + margin)
    }

    fn lyap_residual(a: &Mat, x: &Mat, c: &Mat) -> f64 {
        (a.transpose() * x + x * a + c).norm() / (2.0 * a.norm() * x.norm() + c.norm())
    }

    fn stein_residual(a: &Mat, x: &Mat, c: &Mat) -> f64 {
        (a.transpose() * x * a - x + c).norm() / (a.norm().powi(2) * x.norm() + x.norm() + c.norm())
    }

    #[test]
    fn lyapunov_scalar_and_known_2x2() {
        // a x + x a + c = 0 ⇒ x = −c / (2a).
        let x = solve_lyapunov(
            &Mat::from_element(1, 1, -2.0),
            &Mat::from_element(1, 1, 3.0),
        )
        .unwrap();
        assert!((x[(0, 0)] - 0.75).abs() < 1e-15);
        // A = [[0, 1], [-2, -3]], C = I: check against the equation, and symmetry.
        let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -3.0]);
        let c = Mat::identity(2, 2);
        let x = solve_lyapunov(&a, &c).unwrap();
        assert!(lyap_residual(&a, &x, &c) < 1e-15);
        assert!((&x - x.transpose()).norm() < 1e-14);
        // Hand solution: x11 = 1.25, x12 = 0.25, x22 = 0.25.
        assert!((x[(0, 0)] - 1.25).abs() < 1e-14, "{x}");
        assert!((x[(0, 1)] - 0.25).abs() < 1e-14);
        assert!((x[(1, 1)] - 0.25).abs() < 1e-14);
    }

    #[test]
    fn lyapunov_random_with_complex_blocks() {
        for (seed, n) in [(1u64, 3usize), (2, 6), (3, 10), (4, 20)] {
            let a = shifted_stable(n, seed, 0.3);
            let c0 = pseudo_random(n, n, seed + 100);
            let c = &c0 * c0.transpose();
            let x = solve_lyapunov(&a, &c).unwrap();
            let r = lyap_residual(&a, &x, &c);
            assert!(r < 1e-14, "n = {n}: residual {r:e}");
            // Non-symmetric right-hand side too.
            let x = solve_lyapunov(&a, &c0).unwrap();
            let r = lyap_residual(&a, &x, &c0);
            assert!(r < 1e-14, "n = {n}: residual {r:e}");
        }
    }

    #[test]
    fn lyapunov_badly_scaled() {
        let n = 6;
        let a0 = shifted_stable(n, 7, 0.5);
        let t: Vec<f64> = (0..n)
            .map(|i| 10f64.powf(-4.0 + 8.0 * i as f64 / (n - 1) as f64))
            .collect();
        let a = Mat::from_fn(n, n, |i, j| t[i] * a0[(i, j)] / t[j]);
        let c0 = pseudo_random(n, n, 8);
        let c = &c0 * c0.transpose();
        let x = solve_lyapunov(&a, &c).unwrap();
        // Entrywise scaled residual: the equation in the well-scaled coordinates.
        let r = a.transpose() * &x + &x * &a + &c;
        let rs = Mat::from_fn(n, n, |i, j| r[(i, j)] * t[i] * t[j]);
        let xs = Mat::from_fn(n, n, |i, j| x[(i, j)] * t[i] * t[j]);
        let cs = Mat::from_fn(n, n, |i, j| c[(i, j)] * t[i] * t[j]);
        let rel = rs.norm() / (2.0 * a0.norm() * xs.norm() + cs.norm());
        assert!(rel < 1e-13, "scaled residual {rel:e}");
    }

    #[test]
    fn stein_random_and_scalar() {
        let x = solve_stein(&Mat::from_element(1, 1, 0.5), &Mat::from_element(1, 1, 3.0)).unwrap();
        // 0.25 x − x + 3 = 0 ⇒ x = 4.
        assert!((x[(0, 0)] - 4.0).abs() < 1e-14);
        for (seed, n) in [(11u64, 2usize), (12, 5), (13, 8), (14, 20)] {
            let a0 = pseudo_random(n, n, seed);
            let rho = crate::lti::eigenvalues(&a0)
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
            let a = a0 * (0.95 / rho);
            let c0 = pseudo_random(n, n, seed + 50);
            let c = &c0 * c0.transpose();
            let x = solve_stein(&a, &c).unwrap();
            let r = stein_residual(&a, &x, &c);
            assert!(r < 1e-14, "n = {n}: residual {r:e}");
            let x = solve_stein(&a, &c0).unwrap();
            let r = stein_residual(&a, &x, &c0);
            assert!(r < 1e-14, "n = {n}: residual {r:e}");
        }
    }

    #[test]
    fn singular_equations_are_errors() {
        // λ = ±1: λ1 + λ2 = 0.
        let a = Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        assert!(matches!(
            solve_lyapunov(&a, &Mat::identity(2, 2)),
            Err(RiccatiError::Numerical(_))
        ));
        // Integrator: λ = 0 ⇒ 2λ = 0.
        assert!(solve_lyapunov(&Mat::zeros(1, 1), &Mat::identity(1, 1)).is_err());
        // Unit-circle eigenvalue for Stein.
        assert!(solve_stein(&Mat::identity(2, 2), &Mat::identity(2, 2)).is_err());
        // NaN input.
        let mut c = Mat::identity(2, 2);
        c[(0, 1)] = f64::NAN;
        assert!(matches!(
            solve_lyapunov(&Mat::identity(2, 2), &c),
            Err(RiccatiError::NonFinite { .. })
        ));
        assert!(matches!(
            solve_stein(&Mat::identity(2, 2), &Mat::identity(3, 3)),
            Err(RiccatiError::Shape { .. })
        ));
    }
}
