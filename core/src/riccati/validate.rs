//! Validation of the data (shapes, finiteness, `R` symmetric positive definite, `Q` symmetric
//! positive semidefinite), the reduction to `R = I`, and the structural obstructions (PBH tests)
//! checked before anything is solved.

use super::common::Kind;
use super::error::{fmt_num, RiccatiError};
use crate::lti::{pbh_modes, Mat};
use nalgebra::{Cholesky, SymmetricEigen};
use num_complex::Complex64;

/// Relative asymmetry tolerated in `Q` and `R` (they are symmetrised).
const SYMMETRY_TOL: f64 = 1e-10;

/// Relative size of a negative eigenvalue of `Q` still taken as rounding.
const PSD_TOL: f64 = 1e-11;

/// Largest condition number accepted for the (diagonally pre-scaled) `R`.
const MAX_COND_R: f64 = 1e14;

/// Validated, symmetrised data with the reduction to `R = I`.
pub(super) struct Problem {
    pub(super) kind: Kind,
    pub(super) a: Mat,
    pub(super) b: Mat,
    pub(super) q: Mat,
    pub(super) r: Mat,
    /// `B S L̃⁻ᵀ`: the input matrix of the equivalent problem with `R = I`.
    pub(super) bhat: Mat,
}

/// Eigenvalues of a symmetric matrix (iteration-capped), `None` if the iteration fails.
fn symmetric_eigenvalues(m: &Mat) -> Option<Vec<f64>> {
    let n = m.nrows();
    if n == 0 {
        return Some(Vec::new());
    }
    SymmetricEigen::try_new(m.clone(), f64::EPSILON, 1000 * n.max(10))
        .map(|e| e.eigenvalues.iter().copied().collect())
}

/// Shapes, finiteness, `R` symmetric positive definite, `Q` symmetric PSD; the `R = I` reduction.
pub(super) fn validate(
    kind: Kind,
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
) -> Result<Problem, RiccatiError> {
    let n = a.nrows();
    if !a.is_square() {
        return Err(RiccatiError::shape("A", a, n, n));
    }
    if b.nrows() != n {
        return Err(RiccatiError::shape("B", b, n, b.ncols()));
    }
    let m = b.ncols();
    if q.shape() != (n, n) {
        return Err(RiccatiError::shape("Q", q, n, n));
    }
    if r.shape() != (m, m) {
        return Err(RiccatiError::shape("R", r, m, m));
    }
    for (what, mat) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        RiccatiError::check_finite(what, mat)?;
    }
    // R: symmetric positive definite, not numerically singular after diagonal pre-scaling.
    let rn = r.norm();
    if (r - r.transpose()).norm() > SYMMETRY_TOL * rn {
        return Err(RiccatiError::RNotPositiveDefinite {
            reason: "it is not symmetric".into(),
        });
    }
    let rs = (r + r.transpose()) * 0.5;
    let mut s = vec![1.0; m];
    for (i, si) in s.iter_mut().enumerate() {
        let d = rs[(i, i)];
        if d.is_nan() || d <= 0.0 {
            return Err(RiccatiError::RNotPositiveDefinite {
                reason: format!("diagonal entry R[{i},{i}] = {} is not positive", fmt_num(d)),
            });
        }
        *si = 1.0 / d.sqrt();
    }
    let rt = Mat::from_fn(m, m, |i, j| rs[(i, j)] * s[i] * s[j]);
    let ev = symmetric_eigenvalues(&rt).ok_or_else(|| {
        RiccatiError::Numerical("the eigenvalues of R could not be computed".into())
    })?;
    let (emin, emax) = ev.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &e| {
        (lo.min(e), hi.max(e))
    });
    if m > 0 && (emin.is_nan() || emin <= 0.0) {
        return Err(RiccatiError::RNotPositiveDefinite {
            reason: "it has a non-positive eigenvalue".into(),
        });
    }
    if m > 0 && emax / emin > MAX_COND_R {
        return Err(RiccatiError::RNotPositiveDefinite {
            reason: format!(
                "it is numerically singular (condition number {:.2e} after diagonal scaling)",
                emax / emin
            ),
        });
    }
    let chol = Cholesky::new(rt).ok_or_else(|| RiccatiError::RNotPositiveDefinite {
        reason: "its Cholesky factorisation failed".into(),
    })?;
    // B̂ = B S L̃⁻ᵀ = (L̃⁻¹ S Bᵀ)ᵀ.
    let sbt = Mat::from_fn(m, n, |i, j| s[i] * b[(j, i)]);
    let z = chol.l().solve_lower_triangular(&sbt).ok_or_else(|| {
        RiccatiError::RNotPositiveDefinite {
            reason: "its Cholesky factor is singular".into(),
        }
    })?;
    let bhat = z.transpose();
    // Q: symmetric positive semidefinite.
    let qn = q.norm();
    if (q - q.transpose()).norm() > SYMMETRY_TOL * qn {
        return Err(RiccatiError::QNotPositiveSemidefinite {
            reason: "it is not symmetric".into(),
        });
    }
    let qs = (q + q.transpose()) * 0.5;
    let qev = symmetric_eigenvalues(&qs).ok_or_else(|| {
        RiccatiError::Numerical("the eigenvalues of Q could not be computed".into())
    })?;
    let qmax = qev.iter().fold(0.0_f64, |acc, &e| acc.max(e.abs()));
    let qmin = qev.iter().copied().fold(f64::INFINITY, f64::min);
    if n > 0 && qmin < -PSD_TOL * qmax.max(f64::MIN_POSITIVE) {
        return Err(RiccatiError::QNotPositiveSemidefinite {
            reason: format!("it has the negative eigenvalue {}", fmt_num(qmin)),
        });
    }
    Ok(Problem {
        kind,
        a: a.clone(),
        b: b.clone(),
        q: qs,
        r: rs,
        bhat,
    })
}

/// Symmetric PSD square root `V diag(√max(λ, 0)) Vᵀ`.
fn psd_sqrt(q: &Mat) -> Option<Mat> {
    let n = q.nrows();
    if n == 0 {
        return Some(Mat::zeros(0, 0));
    }
    let e = SymmetricEigen::try_new(q.clone(), f64::EPSILON, 1000 * n.max(10))?;
    let d = e.eigenvalues.map(|v| v.max(0.0).sqrt());
    let v = &e.eigenvectors;
    Some(v * Mat::from_diagonal(&d) * v.transpose())
}

/// The structural obstructions, checked before solving: unstable or marginal modes that `B`
/// cannot reach, and modes on the stability boundary that `Q` does not see (PBH tests).
pub(super) fn structural_check(p: &Problem) -> Result<(), RiccatiError> {
    let discrete = p.kind.discrete();
    let modes: Vec<Complex64> = pbh_modes(&p.a, &p.b, discrete)
        .into_iter()
        .map(|(z, _)| z)
        .collect();
    if !modes.is_empty() {
        return Err(RiccatiError::NotStabilizable { modes, discrete });
    }
    let qh = psd_sqrt(&p.q).ok_or_else(|| {
        RiccatiError::Numerical("the square root of Q could not be computed".into())
    })?;
    let modes: Vec<Complex64> = pbh_modes(&p.a.transpose(), &qh, discrete)
        .into_iter()
        .filter(|&(_, boundary)| boundary)
        .map(|(z, _)| z)
        .collect();
    if !modes.is_empty() {
        return Err(RiccatiError::NotDetectable { modes, discrete });
    }
    Ok(())
}
