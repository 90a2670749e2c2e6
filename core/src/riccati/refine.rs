//! Residuals of the Riccati equations evaluated in double-double arithmetic, and Newton
//! refinement with them (iterative refinement with extra-precise residuals).
//!
//! The residual is evaluated in the closed-loop ("Joseph") form, which equals `ℛ(X)` at the optimal
//! gain `K(X)` and is stationary in `K`, so that the gain may be computed in plain double precision:
//! - CARE: `ℛ = A_Kᵀ X + X A_K + KᵀRK + Q`, `A_K = A − BK`, `K = R⁻¹BᵀX`;
//! - DARE: `ℛ = A_Kᵀ X A_K + KᵀRK + Q − X`, `K = (R + BᵀXB)⁻¹BᵀXA`.
//!
//! Products use the exact `fma`-based TwoProduct and TwoSum transformations, so the evaluation error
//! is of the order of eps² times the terms, far below the rounding of `X` itself; the Newton
//! corrections (Kleinman / Hewer) then converge to the solution rounded to double precision.

use super::common::{sym, Kind};
use super::lyapunov::{solve_lyapunov, solve_stein};
use crate::lti::Mat;
use nalgebra::Cholesky;

/// Maximum number of refinement steps.
const MAX_POLISH_ITER: usize = 12;
/// Componentwise residual at which `X` is as good as its rounding to double precision.
const ROUNDING_LEVEL: f64 = 4.0 * f64::EPSILON;

/// A matrix in double-double: `hi + lo`.
struct DdMat {
    hi: Mat,
    lo: Mat,
}

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

/// Accumulator `(hi, lo)` += `x` (a double-double `(xh, xl)`).
#[inline]
fn acc(hi: &mut f64, lo: &mut f64, xh: f64, xl: f64) {
    let (s, e) = two_sum(*hi, xh);
    let t = e + *lo + xl;
    let (s2, e2) = two_sum(s, t);
    *hi = s2;
    *lo = e2;
}

impl DdMat {
    fn from(m: &Mat) -> Self {
        DdMat {
            hi: m.clone(),
            lo: Mat::zeros(m.nrows(), m.ncols()),
        }
    }

    fn value(&self) -> Mat {
        &self.hi + &self.lo
    }

    fn transpose(&self) -> Self {
        DdMat {
            hi: self.hi.transpose(),
            lo: self.lo.transpose(),
        }
    }

    /// `self + sign·other`, entrywise in double-double.
    fn add(&self, other: &DdMat, sign: f64) -> DdMat {
        let (r, c) = self.hi.shape();
        let mut hi = Mat::zeros(r, c);
        let mut lo = Mat::zeros(r, c);
        for j in 0..c {
            for i in 0..r {
                let (mut h, mut l) = (self.hi[(i, j)], self.lo[(i, j)]);
                acc(
                    &mut h,
                    &mut l,
                    sign * other.hi[(i, j)],
                    sign * other.lo[(i, j)],
                );
                hi[(i, j)] = h;
                lo[(i, j)] = l;
            }
        }
        DdMat { hi, lo }
    }

    /// `self · other` in double-double (the `lo·lo` term is dropped).
    fn mul(&self, other: &DdMat) -> DdMat {
        let (r, inner) = self.hi.shape();
        let c = other.hi.ncols();
        let mut hi = Mat::zeros(r, c);
        let mut lo = Mat::zeros(r, c);
        for j in 0..c {
            for i in 0..r {
                let (mut h, mut l) = (0.0, 0.0);
                for k in 0..inner {
                    let (ah, al) = (self.hi[(i, k)], self.lo[(i, k)]);
                    let (bh, bl) = (other.hi[(k, j)], other.lo[(k, j)]);
                    let (p, e) = two_prod(ah, bh);
                    acc(&mut h, &mut l, p, e + (ah * bl + al * bh));
                }
                hi[(i, j)] = h;
                lo[(i, j)] = l;
            }
        }
        DdMat { hi, lo }
    }
}

/// The residual of the equation at `X`, with the gain and closed loop it was evaluated with.
#[derive(Clone)]
pub(super) struct Evaluation {
    /// Optimal gain at `X` (double precision).
    pub k: Mat,
    /// `A − BK`.
    pub acl: Mat,
    /// `ℛ(X)`, evaluated in double-double and rounded.
    pub res: Mat,
    /// Componentwise relative residual `max_ij |ℛ_ij| / (Σ|terms|)_ij` (invariant under diagonal
    /// state scaling).
    pub componentwise: f64,
}

/// Evaluate `ℛ(X)` for the original data (closed-loop form, double-double); `None` if the gain
/// cannot be formed (`R + BᵀXB` not positive definite).
pub(super) fn evaluate(
    kind: Kind,
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
    x: &Mat,
) -> Option<Evaluation> {
    let k = match kind {
        Kind::Care => Cholesky::new(r.clone())?.solve(&(b.transpose() * x)),
        Kind::Dare => {
            let s = sym(&(r + b.transpose() * x * b));
            Cholesky::new(s)?.solve(&(b.transpose() * x * a))
        }
    };
    let (ddx, ddk) = (DdMat::from(x), DdMat::from(&k));
    let acl = DdMat::from(a).add(&DdMat::from(b).mul(&ddk), -1.0);
    let krk = ddk.transpose().mul(&DdMat::from(r).mul(&ddk));
    let abs = |m: &Mat| m.map(f64::abs);
    let acl_d = acl.value();
    let (res, den) = match kind {
        Kind::Care => {
            let xa = ddx.mul(&acl);
            let res = xa
                .add(&xa.transpose(), 1.0)
                .add(&krk, 1.0)
                .add(&DdMat::from(q), 1.0);
            let den = abs(&acl_d).transpose() * abs(x)
                + abs(x) * abs(&acl_d)
                + abs(&k).transpose() * abs(r) * abs(&k)
                + abs(q);
            (res.value(), den)
        }
        Kind::Dare => {
            let axa = acl.transpose().mul(&ddx.mul(&acl));
            let res = axa.add(&krk, 1.0).add(&DdMat::from(q), 1.0).add(&ddx, -1.0);
            let den = abs(&acl_d).transpose() * abs(x) * abs(&acl_d)
                + abs(&k).transpose() * abs(r) * abs(&k)
                + abs(q)
                + abs(x);
            (res.value(), den)
        }
    };
    let res = sym(&res);
    let componentwise = res
        .iter()
        .zip(den.iter())
        .map(|(v, d)| if *v == 0.0 { 0.0 } else { v.abs() / d })
        .fold(0.0, f64::max);
    if !(res.iter().all(|v| v.is_finite()) && componentwise.is_finite()) {
        return None;
    }
    Some(Evaluation {
        k,
        acl: acl_d,
        res,
        componentwise,
    })
}

/// Newton refinement of `X` in the original coordinates with double-double residuals; returns
/// the iterate with the smallest residual and its evaluation.
pub(super) fn polish(
    kind: Kind,
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
    x0: Mat,
) -> Option<(Mat, Evaluation)> {
    let mut x = sym(&x0);
    let mut cur = evaluate(kind, a, b, q, r, &x)?;
    let mut best = (x.clone(), cur.clone());
    let mut stalls = 0;
    for _ in 0..MAX_POLISH_ITER {
        if cur.componentwise <= ROUNDING_LEVEL {
            break;
        }
        let delta = match kind {
            Kind::Care => solve_lyapunov(&cur.acl, &cur.res),
            Kind::Dare => solve_stein(&cur.acl, &cur.res),
        };
        let Ok(delta) = delta else {
            break;
        };
        let dn = delta.norm();
        x = sym(&(&x + delta));
        let Some(next) = evaluate(kind, a, b, q, r, &x) else {
            break;
        };
        let (rn, best_norm) = (next.res.norm(), best.1.res.norm());
        stalls = if rn < 0.5 * best_norm { 0 } else { stalls + 1 };
        if rn < best_norm {
            best = (x.clone(), next.clone());
        }
        cur = next;
        if stalls >= 2 || dn <= f64::EPSILON * x.norm() || rn == 0.0 {
            break;
        }
    }
    Some(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_double_products_are_exact_beyond_double() {
        // (1 + 2⁻³⁰)² = 1 + 2⁻²⁹ + 2⁻⁶⁰: the last term is lost in double, kept in double-double.
        let v = 1.0 + 2f64.powi(-30);
        let a = DdMat::from(&Mat::from_element(1, 1, v));
        let p = a.mul(&a);
        assert_eq!(p.hi[(0, 0)], 1.0 + 2f64.powi(-29));
        assert_eq!(p.lo[(0, 0)], 2f64.powi(-60));
        // Cancellation: (1 + 2⁻³⁰)² − (1 + 2⁻²⁹) = 2⁻⁶⁰ exactly.
        let c = DdMat::from(&Mat::from_element(1, 1, 1.0 + 2f64.powi(-29)));
        let d = p.add(&c, -1.0);
        assert_eq!(d.value()[(0, 0)], 2f64.powi(-60));
    }

    #[test]
    fn residual_of_exact_solution_is_tiny() {
        // Double integrator, Q = I, R = 1: X = [[√3, 1], [1, √3]].
        let s3 = 3f64.sqrt();
        let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let x = Mat::from_row_slice(2, 2, &[s3, 1.0, 1.0, s3]);
        let ev = evaluate(
            Kind::Care,
            &a,
            &b,
            &Mat::identity(2, 2),
            &Mat::identity(1, 1),
            &x,
        )
        .unwrap();
        assert!(ev.res.norm() < 1e-15, "{}", ev.res);
        assert!(ev.componentwise < 1e-15);
        // A perturbed X has a residual of the size of the perturbation.
        let xp = &x + Mat::from_element(2, 2, 1e-9);
        let ev = evaluate(
            Kind::Care,
            &a,
            &b,
            &Mat::identity(2, 2),
            &Mat::identity(1, 1),
            &xp,
        )
        .unwrap();
        assert!(ev.res.norm() > 1e-10);
        // Polishing brings it back.
        let (xr, ev) = polish(
            Kind::Care,
            &a,
            &b,
            &Mat::identity(2, 2),
            &Mat::identity(1, 1),
            xp,
        )
        .unwrap();
        assert!((&xr - &x).norm() < 1e-15, "{}", xr - x);
        assert!(ev.res.norm() < 1e-15);
    }
}
