//! The principal matrix logarithm of a real matrix (inverse scaling and squaring).
//!
//! `log M` is the unique logarithm whose eigenvalues have imaginary parts in `(−π, π)`; it exists
//! and is real exactly when `M` has no eigenvalue on the closed negative real axis `(−∞, 0]`
//! (Higham, *Functions of Matrices*, Thm. 1.31). Computed as `2ᵏ log(M^{1/2ᵏ})`: square roots by
//! the product form of the Denman–Beavers iteration until `‖M^{1/2ᵏ} − I‖₁ ≤ 1/4`, then the
//! logarithm of `I + Y` by Gauss–Legendre quadrature of `∫₀¹ Y (I + tY)⁻¹ dt`, which is the
//! `[q/q]` Padé approximant of `log(1 + x)` (Higham 2001, Dieci et al. 1996).

use num_complex::Complex64;

use super::analysis::try_eigenvalues;
use super::linalg::{lu_checked, lu_solve, norm1};
use super::ss::{check_finite, check_square, LtiError, Mat};

/// Relative size below which an eigenvalue counts as zero, and an imaginary part as zero on the
/// negative real axis, in [`principal_log_obstacle`].
pub const LOG_EIG_TOL: f64 = 1e-10;

/// Largest number of square roots taken before the logarithm is given up.
const MAX_SQRTS: usize = 64;
/// Gauss–Legendre points of the quadrature (`[8/8]` Padé: error below roundoff for `‖Y‖₁ ≤ 1/4`).
const QUAD_POINTS: usize = 8;

/// The first eigenvalue of `m` that keeps its principal logarithm from existing as a real matrix:
/// one at zero (`|λ| ≤ LOG_EIG_TOL·max(1, ‖M‖₁)`) or on the negative real axis
/// (`Re λ < 0`, `|Im λ| ≤ LOG_EIG_TOL·|λ|`). `Err` when the eigenvalues cannot be computed.
pub fn principal_log_obstacle(m: &Mat) -> Result<Option<Complex64>, LtiError> {
    check_square("M", m)?;
    check_finite("M", m)?;
    let eig = try_eigenvalues(m).ok_or_else(|| {
        LtiError::Numerical("matrix logarithm: the eigenvalue iteration did not converge".into())
    })?;
    let zero = LOG_EIG_TOL * norm1(m).max(1.0);
    Ok(eig
        .into_iter()
        .find(|z| z.norm() <= zero || (z.re < 0.0 && z.im.abs() <= LOG_EIG_TOL * z.norm())))
}

/// The principal logarithm of a real square matrix; an error naming the eigenvalue when it lies
/// at zero or on the negative real axis (no real principal logarithm exists).
pub fn logm(m: &Mat) -> Result<Mat, LtiError> {
    let n = m.nrows();
    if let Some(z) = principal_log_obstacle(m)? {
        return Err(LtiError::Invalid {
            what: "matrix logarithm".into(),
            reason: format!(
                "eigenvalue {} lies on the closed negative real axis: no real principal \
                 logarithm exists",
                fmt_complex(z)
            ),
        });
    }
    if n == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    let eye = Mat::identity(n, n);
    let mut x = m.clone();
    let mut k = 0usize;
    while norm1(&(&x - &eye)) > 0.25 {
        if k == MAX_SQRTS {
            return Err(LtiError::Numerical(format!(
                "matrix logarithm: {MAX_SQRTS} square roots did not bring the matrix near I"
            )));
        }
        x = sqrtm_db(&x)?;
        k += 1;
    }
    let y = &x - &eye;
    let mut log = Mat::zeros(n, n);
    for (t, w) in gauss_legendre_01(QUAD_POINTS) {
        // w · Y (I + tY)⁻¹ = w · (I + tY)⁻¹ Y (they commute)
        let lu = lu_checked(
            &(&eye + &y * t),
            "matrix logarithm: I + tY singular in the quadrature",
        )?;
        log += lu_solve(&lu, &y)? * w;
    }
    log *= 2f64.powi(k as i32);
    if !log.iter().all(|v| v.is_finite()) {
        return Err(LtiError::Numerical(
            "matrix logarithm: result not finite".into(),
        ));
    }
    Ok(log)
}

/// Principal square root by the product form of the Denman–Beavers iteration
/// (`M₀ = Y₀ = A`, `M ← (I + (M + M⁻¹)/2)/2`, `Y ← Y (I + M⁻¹)/2`, Higham eq. 6.17), with the
/// determinant scaling `M ← μ²M`, `Y ← μY`, `μ = |det M|^{−1/(2n)}` of the first steps (eq. 6.29).
fn sqrtm_db(a: &Mat) -> Result<Mat, LtiError> {
    let n = a.nrows();
    let eye = Mat::identity(n, n);
    let mut mk = a.clone();
    let mut yk = a.clone();
    for it in 0..100 {
        let lu = lu_checked(&mk, "matrix square root: singular iterate")?;
        let mut inv = lu_solve(&lu, &eye)?;
        // Determinant scaling μ = |det M|^{-1/(2n)} while far from convergence (Higham eq. 6.28).
        if it < 8 {
            let det = lu.determinant().abs();
            if det.is_finite() && det > 0.0 {
                let mu = det.powf(-1.0 / (2.0 * n as f64));
                mk *= mu * mu;
                inv /= mu * mu;
                yk *= mu;
            }
        }
        let next_m = (&eye + (&mk + &inv) * 0.5) * 0.5;
        yk = &yk * (&eye + &inv) * 0.5;
        let step = norm1(&(&next_m - &eye));
        mk = next_m;
        if !yk.iter().all(|v| v.is_finite()) {
            return Err(LtiError::Numerical("matrix square root: not finite".into()));
        }
        if step <= 4.0 * f64::EPSILON * n as f64 {
            return Ok(yk);
        }
    }
    Err(LtiError::Numerical(
        "matrix square root: Denman–Beavers did not converge".into(),
    ))
}

/// Nodes and weights of the `q`-point Gauss–Legendre rule on `[0, 1]` (Newton on `P_q`).
fn gauss_legendre_01(q: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(q);
    for i in 0..q {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (q as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // P_q(x) and P_q'(x) by the three-term recurrence
            let (mut p0, mut p1) = (1.0, x);
            for j in 2..=q {
                let p2 = ((2 * j - 1) as f64 * x * p1 - (j - 1) as f64 * p0) / j as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = q as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        out.push((0.5 * (x + 1.0), 0.5 * w));
    }
    out
}

/// A complex number as `a ± bi` (or `a` when real).
pub(crate) fn fmt_complex(z: Complex64) -> String {
    let z = Complex64::new(z.re + 0.0, z.im + 0.0); // no "-0"
    if z.im == 0.0 {
        format!("{}", z.re)
    } else if z.im > 0.0 {
        format!("{} + {}i", z.re, z.im)
    } else {
        format!("{} − {}i", z.re, -z.im)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::expm;

    #[test]
    fn quadrature_integrates_polynomials() {
        let r = gauss_legendre_01(QUAD_POINTS);
        let total: f64 = r.iter().map(|(_, w)| w).sum();
        assert!((total - 1.0).abs() < 1e-15);
        // exact for degree 2q − 1 = 15: ∫₀¹ t¹⁵ dt = 1/16
        let m: f64 = r.iter().map(|(t, w)| w * t.powi(15)).sum();
        assert!((m - 1.0 / 16.0).abs() < 1e-15);
    }

    #[test]
    fn log_inverts_exp() {
        let a = Mat::from_row_slice(3, 3, &[-1.0, 2.0, 0.5, -2.0, -0.3, 1.0, 0.0, 0.4, -4.0]);
        let l = logm(&expm(&a).unwrap()).unwrap();
        assert!((&l - &a).norm() < 1e-12 * a.norm(), "{}", (&l - &a).norm());
    }

    #[test]
    fn refuses_negative_real_and_zero_eigenvalues() {
        let neg = Mat::from_row_slice(2, 2, &[-0.5, 0.0, 0.0, 0.8]);
        let e = logm(&neg).unwrap_err().to_string();
        assert!(e.contains("-0.5"), "{e}");
        let sing = Mat::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(logm(&sing).is_err());
        // a rotation by less than π has a real principal logarithm
        let th: f64 = 3.0;
        let rot = Mat::from_row_slice(2, 2, &[th.cos(), -th.sin(), th.sin(), th.cos()]);
        let l = logm(&rot).unwrap();
        assert!((l[(1, 0)] - th).abs() < 1e-12 && l[(0, 0)].abs() < 1e-12);
    }
}
