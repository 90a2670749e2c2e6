//! Newton refinement in correction form (Kleinman for the CARE, Hewer for the DARE) in the scaled
//! coordinates, and a stabilising starting point for it.

use super::common::{sym, Kind};
use super::error::RiccatiError;
use super::lyapunov::{solve_lyapunov, solve_stein};
use super::scaled::{closed_loop_identity_r, is_stabilizing, residual_identity_r, Scaled};
use super::sda::initial_solution;
use crate::lti::Mat;
use nalgebra::Cholesky;

/// Maximum number of Newton refinement steps.
const MAX_NEWTON_ITER: usize = 80;

/// Newton refinement in correction form; returns the iterate with the smallest residual.
pub(super) fn newton_refine(kind: Kind, s: &Scaled, x0: Mat) -> (Mat, f64) {
    let mut x = sym(&x0);
    let Some((mut res, mut terms)) = residual_identity_r(kind, &s.a, &s.b, &s.q, &x) else {
        return (x, f64::INFINITY);
    };
    // Far from the solution Newton (Kleinman/Hewer) roughly halves the error per step, so the
    // iteration goes on while the residual norm keeps falling; it stops at rounding level.
    let mut best = (
        x.clone(),
        res.norm(),
        res.norm() / terms.max(f64::MIN_POSITIVE),
    );
    let mut stalls = 0;
    let mut prev = res.norm();
    for _ in 0..MAX_NEWTON_ITER {
        if res.norm() <= 2.0 * f64::EPSILON * terms {
            break;
        }
        let Some(acl) = closed_loop_identity_r(kind, &s.a, &s.b, &x) else {
            break;
        };
        let delta = match kind {
            Kind::Care => solve_lyapunov(&acl, &res),
            Kind::Dare => solve_stein(&acl, &res),
        };
        let Ok(delta) = delta else {
            break;
        };
        let x_new = sym(&(&x + delta));
        let Some((r_new, t_new)) = residual_identity_r(kind, &s.a, &s.b, &s.q, &x_new) else {
            break;
        };
        x = x_new;
        res = r_new;
        terms = t_new;
        let rn = res.norm();
        if !rn.is_finite() {
            break;
        }
        if rn < 0.9 * best.1 {
            stalls = 0;
        } else if rn >= 0.9 * prev {
            stalls += 1;
        }
        prev = rn;
        if rn < best.1 {
            best = (x.clone(), rn, rn / terms.max(f64::MIN_POSITIVE));
        }
        if stalls >= 3 {
            break;
        }
    }
    (best.0, best.2)
}

/// A stabilising starting point for Newton, and whether it is the converged doubling solution
/// itself (then already accurate). Otherwise — when `(A, Q^½)` has unobservable unstable modes,
/// which the doubling cannot handle, or for extreme conditioning — the doubling solution for
/// `Q + δI` or the cost of a better conditioned problem's gain, from which Newton converges to
/// the stabilising solution.
pub(super) fn stabilizing_start(kind: Kind, s: &Scaled) -> Result<(Mat, bool), RiccatiError> {
    let first = initial_solution(kind, s);
    if let Ok(out) = &first {
        if out.stabilizing || is_stabilizing(kind, s, &out.x) {
            return Ok((out.x.clone(), out.converged));
        }
    }
    let n = s.a.nrows();
    let gn = s.g.norm();
    let natural = match kind {
        Kind::Care if gn > 0.0 => s.a.norm().powi(2) / gn,
        Kind::Dare if gn > 0.0 => 1.0 / gn,
        _ => 1.0,
    };
    let delta = 1e-3 * s.q.norm().max(natural).max(f64::MIN_POSITIVE);
    let reg = Scaled {
        a: s.a.clone(),
        b: s.b.clone(),
        g: s.g.clone(),
        q: &s.q + Mat::identity(n, n) * delta,
    };
    if let Ok(out) = initial_solution(kind, &reg) {
        if is_stabilizing(kind, s, &out.x) {
            return Ok((out.x, false));
        }
    }
    // Expensive control: the gain of the problem with R·θ (θ ≫ 1, better conditioned) stabilises
    // (A, B) too; its cost X₀ for the actual weights (a Lyapunov / Stein equation) is a start from
    // which Newton converges monotonically (Kleinman, Hewer).
    for theta in [1e4_f64, 1e8, 1e12] {
        let bc = &s.b / theta.sqrt();
        let cont = Scaled {
            a: s.a.clone(),
            g: sym(&(&bc * bc.transpose())),
            b: bc,
            q: s.q.clone(),
        };
        let Ok(out) = initial_solution(kind, &cont) else {
            continue;
        };
        if !(out.stabilizing || is_stabilizing(kind, &cont, &out.x)) {
            continue;
        }
        let Some(acl) = closed_loop_identity_r(kind, &cont.a, &cont.b, &out.x) else {
            continue;
        };
        // u = −K₀x with K₀ such that A − B̃K₀ = acl.
        let k0 = match kind {
            Kind::Care => cont.b.transpose() * &out.x / theta.sqrt(),
            Kind::Dare => {
                let m = cont.b.ncols();
                let sm = Mat::identity(m, m) + cont.b.transpose() * &out.x * &cont.b;
                let Some(ch) = Cholesky::new(sym(&sm)) else {
                    continue;
                };
                ch.solve(&(cont.b.transpose() * &out.x * &cont.a)) / theta.sqrt()
            }
        };
        let rhs = &s.q + k0.transpose() * &k0;
        let x0 = match kind {
            Kind::Care => solve_lyapunov(&acl, &rhs),
            Kind::Dare => solve_stein(&acl, &rhs),
        };
        if let Ok(x0) = x0 {
            let x0 = sym(&x0);
            if is_stabilizing(kind, s, &x0) {
                return Ok((x0, false));
            }
        }
    }
    Err(match first {
        Ok(out) if out.converged => RiccatiError::Numerical(
            "the doubling algorithm converged to a non-stabilizing solution".into(),
        ),
        Ok(out) => RiccatiError::NoConvergence {
            method: match kind {
                Kind::Care => "the doubling algorithm (SDA) for the CARE".into(),
                Kind::Dare => "the doubling algorithm (SDA) for the DARE".into(),
            },
            iterations: out.iterations,
        },
        Err(e) => e,
    })
}
