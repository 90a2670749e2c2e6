//! The equivalent well-scaled problem with `R = I` in the coordinates `x = D x̃`: the state
//! scalings `D`, its Hamiltonian, its residual and closed loop, and the stability test.

use super::common::{sym, Kind};
use super::validate::Problem;
use crate::lti::{balance_scaling, try_eigenvalues, Mat};
use nalgebra::Cholesky;
use num_complex::Complex64;

/// Margin from the stability boundary required of the closed-loop poles, relative to the norm of
/// the (balanced) closed-loop matrix: about 100 times the accuracy of its computed eigenvalues.
const STABILITY_MARGIN: f64 = 100.0 * f64::EPSILON;

/// Diagonal state scaling `d` (powers of two) balancing the Hamiltonian `[A, −G; −Q, −Aᵀ]` under the
/// symplectic similarity `diag(D, D⁻¹)`: `Ã = D⁻¹AD`, `G̃ = D⁻¹GD⁻¹`, `Q̃ = DQD`.
pub(super) fn hamiltonian_scaling(a: &Mat, g: &Mat, q: &Mat) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0_f64; n];
    if n == 0 {
        return d;
    }
    // Start from the plain balancing of A, then equilibrate with G and Q.
    let d0 = balance_scaling(a);
    d.copy_from_slice(&d0);
    let mut at = Mat::from_fn(n, n, |i, j| a[(i, j)].abs() * d[j] / d[i]);
    let mut gt = Mat::from_fn(n, n, |i, j| g[(i, j)].abs() / (d[i] * d[j]));
    let mut qt = Mat::from_fn(n, n, |i, j| q[(i, j)].abs() * d[i] * d[j]);
    for _sweep in 0..40 {
        let mut changed = false;
        for i in 0..n {
            let (mut alpha, mut beta) = (0.0, 0.0);
            for k in 0..n {
                if k != i {
                    alpha += at[(k, i)] + qt[(k, i)];
                    beta += at[(i, k)] + gt[(i, k)];
                }
            }
            let (gq, gg) = (qt[(i, i)], gt[(i, i)]);
            if alpha + gq == 0.0 || beta + gg == 0.0 {
                continue;
            }
            let phi = |f: f64| alpha * f + beta / f + gq * f * f + gg / (f * f);
            let base = phi(1.0);
            let mut f = 1.0;
            let mut best = base;
            for dir in [2.0, 0.5] {
                let mut trial = f * dir;
                let mut steps = 0;
                while steps < 200 {
                    let v = phi(trial);
                    if v < best {
                        best = v;
                        f = trial;
                        trial *= dir;
                        steps += 1;
                    } else {
                        break;
                    }
                }
                if f != 1.0 {
                    break;
                }
            }
            if f != 1.0 && best < 0.95 * base {
                changed = true;
                d[i] *= f;
                for k in 0..n {
                    at[(k, i)] *= f;
                    at[(i, k)] /= f;
                    qt[(k, i)] *= f;
                    qt[(i, k)] *= f;
                    gt[(k, i)] /= f;
                    gt[(i, k)] /= f;
                }
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// Balancing of `A` alone, times the power of two that equilibrates `‖G̃‖` and `‖Q̃‖`.
pub(super) fn a_scaling(a: &Mat, g: &Mat, q: &Mat) -> Vec<f64> {
    let n = a.nrows();
    let mut d = balance_scaling(a);
    let gn = Mat::from_fn(n, n, |i, j| g[(i, j)] / (d[i] * d[j])).norm();
    let qn = Mat::from_fn(n, n, |i, j| q[(i, j)] * d[i] * d[j]).norm();
    if gn > 0.0 && qn > 0.0 {
        let f = 2f64.powi((gn / qn).powf(0.25).log2().round() as i32);
        for v in d.iter_mut() {
            *v *= f;
        }
    }
    d
}

/// The equivalent well-scaled problem with `R = I` in the coordinates `x = D x̃`.
pub(super) struct Scaled {
    pub(super) a: Mat,
    pub(super) b: Mat,
    pub(super) g: Mat,
    pub(super) q: Mat,
}

impl Scaled {
    /// `Ã = D⁻¹AD`, `B̃ = D⁻¹B̂`, `G̃ = B̃B̃ᵀ`, `Q̃ = DQD`.
    pub(super) fn new(p: &Problem, d: &[f64]) -> Self {
        let n = p.a.nrows();
        let m = p.bhat.ncols();
        let a = Mat::from_fn(n, n, |i, j| p.a[(i, j)] * d[j] / d[i]);
        let b = Mat::from_fn(n, m, |i, j| p.bhat[(i, j)] / d[i]);
        let g = sym(&(&b * b.transpose()));
        let q = Mat::from_fn(n, n, |i, j| p.q[(i, j)] * d[i] * d[j]);
        Scaled { a, b, g, q }
    }
}

/// Riccati residual of the `R = I` problem and the sum of the norms of its terms.
pub(super) fn residual_identity_r(
    kind: Kind,
    a: &Mat,
    b: &Mat,
    q: &Mat,
    x: &Mat,
) -> Option<(Mat, f64)> {
    match kind {
        Kind::Care => {
            let xa = x * a;
            let y = b.transpose() * x;
            let xgx = y.transpose() * &y;
            let res = sym(&(&xa + xa.transpose() - &xgx + q));
            let terms = q.norm() + 2.0 * xa.norm() + xgx.norm();
            Some((res, terms))
        }
        Kind::Dare => {
            // Closed-loop (Joseph) form, stationary in K (see `refine`).
            let m = b.ncols();
            let s = Mat::identity(m, m) + b.transpose() * x * b;
            let k = Cholesky::new(sym(&s))?.solve(&(b.transpose() * x * a));
            let acl = a - b * &k;
            let axa = acl.transpose() * x * &acl;
            let kk = k.transpose() * &k;
            let res = sym(&(&axa + &kk + q - x));
            let terms = q.norm() + axa.norm() + kk.norm() + x.norm();
            Some((res, terms))
        }
    }
}

/// Closed-loop matrix of the `R = I` problem at `X`.
pub(super) fn closed_loop_identity_r(kind: Kind, a: &Mat, b: &Mat, x: &Mat) -> Option<Mat> {
    match kind {
        Kind::Care => Some(a - b * (b.transpose() * x)),
        Kind::Dare => {
            let m = b.ncols();
            let s = Mat::identity(m, m) + b.transpose() * x * b;
            let k = Cholesky::new(sym(&s))?.solve(&(b.transpose() * x * a));
            Some(a - b * k)
        }
    }
}

/// True if every eigenvalue lies inside the stability region with the relative margin
/// (`scale` is the norm of the matrix they belong to).
pub(super) fn poles_stable(kind: Kind, poles: &[Complex64], scale: f64) -> bool {
    let margin = STABILITY_MARGIN * scale.max(1.0);
    poles.iter().all(|p| match kind {
        Kind::Care => p.re < -margin,
        Kind::Dare => p.norm() < 1.0 - margin,
    })
}

/// True if `X` gives a stabilising gain for the scaled `R = I` problem.
pub(super) fn is_stabilizing(kind: Kind, s: &Scaled, x: &Mat) -> bool {
    x.iter().all(|v| v.is_finite())
        && closed_loop_identity_r(kind, &s.a, &s.b, x)
            .and_then(|acl| try_eigenvalues(&acl).map(|e| poles_stable(kind, &e, acl.norm())))
            .unwrap_or(false)
}

/// The Hamiltonian `[A, −G; −Q, −Aᵀ]` of the scaled problem.
pub(super) fn hamiltonian(s: &Scaled) -> Mat {
    let n = s.a.nrows();
    let mut h = Mat::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&s.a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&s.g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-&s.q));
    h.view_mut((n, n), (n, n)).copy_from(&(-s.a.transpose()));
    h
}
