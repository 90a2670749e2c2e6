//! The initial solution by the structure-preserving doubling algorithm (SDA, Chu, Fan and Lin
//! 2005): directly on the symplectic pencil for the DARE, after the Cayley transform of the
//! Hamiltonian for the CARE.

use super::common::{sym, Kind};
use super::error::RiccatiError;
use super::scaled::{hamiltonian, is_stabilizing, Scaled};
use crate::lti::{inverse_with_cond, norm1, try_eigenvalues, Mat};
use num_complex::Complex64;

/// Maximum number of doubling steps (each squares the contraction factor).
const MAX_SDA_ITER: usize = 80;

/// One SDA doubling step on `(E, G, H)`; `None` on breakdown.
fn sda_step(e: &Mat, g: &Mat, h: &Mat) -> Option<(Mat, Mat, Mat)> {
    let n = e.nrows();
    let m = Mat::identity(n, n) + g * h;
    let lu = m.lu();
    let y1 = lu.solve(e)?;
    let y2 = lu.solve(g)?;
    let e_new = e * &y1;
    let g_new = sym(&(g + e * y2 * e.transpose()));
    let h_new = sym(&(h + e.transpose() * h * y1));
    let finite = e_new
        .iter()
        .chain(g_new.iter())
        .chain(h_new.iter())
        .all(|v| v.is_finite());
    finite.then_some((e_new, g_new, h_new))
}

/// Result of a doubling run: the last iterate and whether it converged.
pub(super) struct SdaOutcome {
    pub(super) x: Mat,
    pub(super) converged: bool,
    pub(super) iterations: usize,
    /// `x` was verified to stabilise the problem it solves (false: not verified).
    pub(super) stabilizing: bool,
}

/// SDA iteration from the standard symplectic form `(E₀, G₀, H₀)`; `H_k` → `X`.
fn sda(mut e: Mat, mut g: Mat, mut h: Mat) -> Option<SdaOutcome> {
    for it in 1..=MAX_SDA_ITER {
        let (e1, g1, h1) = sda_step(&e, &g, &h)?;
        let diff = (&h1 - &h).norm();
        let hn = h1.norm();
        e = e1;
        g = g1;
        h = h1;
        if diff <= 1e-14 * hn.max(f64::MIN_POSITIVE) || (hn == 0.0 && e.norm() == 0.0) {
            return Some(SdaOutcome {
                x: h,
                converged: true,
                iterations: it,
                stabilizing: false,
            });
        }
    }
    Some(SdaOutcome {
        x: h,
        converged: false,
        iterations: MAX_SDA_ITER,
        stabilizing: false,
    })
}

/// A Cayley parameter without eigenvalues: the geometric mean `√(lo·hi)` of the bounds
/// `1/‖ℋ⁻¹‖₁ ≤ |λ| ≤ ‖ℋ‖₁` on the Hamiltonian's eigenvalues (the minimiser of the contraction
/// factor `max |λ + γ| / |λ − γ|` for real eigenvalues spread over `[−hi, −lo]`). `None` when `ℋ`
/// is numerically singular (eigenvalues at the origin; the eigenvalue-based choice then decides).
fn cheap_cayley_parameter(h: &Mat) -> Option<f64> {
    let (inv, cond) = inverse_with_cond(h)?;
    if cond > 1e12 {
        return None;
    }
    let (hi, lo) = (norm1(h), 1.0 / norm1(&inv));
    let gamma = (hi * lo).sqrt();
    (gamma.is_finite() && gamma > 0.0).then_some(gamma)
}

/// Candidate Cayley parameters `γ`, best first, from the stable eigenvalues of the Hamiltonian.
fn cayley_candidates(s: &Scaled) -> Vec<f64> {
    let n = s.a.nrows();
    let h = hamiltonian(s);
    let hn = h.norm().max(f64::MIN_POSITIVE);
    let stable: Vec<Complex64> = try_eigenvalues(&h)
        .unwrap_or_default()
        .into_iter()
        .filter(|z| z.re < 0.0 && z.norm() > 1e-14 * hn)
        .collect();
    let mut out: Vec<(f64, f64)> = Vec::new();
    if !stable.is_empty() {
        let lo = stable
            .iter()
            .map(|z| z.norm())
            .fold(f64::INFINITY, f64::min);
        let hi = stable.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let npts = 41;
        for k in 0..npts {
            let t = k as f64 / (npts - 1) as f64;
            let gamma = lo * (hi / lo).powf(t);
            let rho = stable
                .iter()
                .map(|&z| ((z + gamma) / (z - gamma)).norm())
                .fold(0.0, f64::max);
            out.push((rho, gamma));
        }
        out.sort_by(|x, y| x.0.total_cmp(&y.0));
    }
    let mut gammas: Vec<f64> = out.into_iter().map(|(_, g)| g).take(8).collect();
    // Fallbacks independent of the eigenvalues.
    let base = (hn / (2.0 * n as f64).sqrt()).max(1e-8);
    for f in [1.0, 0.37, 2.9, 0.11, 9.1] {
        gammas.push(base * f);
    }
    gammas
}

/// Initial standard symplectic form of the Cayley-transformed Hamiltonian (SDA for CARE):
/// `W = A_γ + G A_γ⁻ᵀ Q`, `E₀ = I + 2γW⁻¹`, `G₀ = 2γ W⁻¹ G A_γ⁻ᵀ`, `H₀ = 2γ W⁻ᵀ Q A_γ⁻¹`.
fn cayley_ssf(s: &Scaled, gamma: f64) -> Option<(Mat, Mat, Mat)> {
    let n = s.a.nrows();
    let ag = &s.a - Mat::identity(n, n) * gamma;
    let (ag_inv, c1) = inverse_with_cond(&ag)?;
    if c1 > 1e12 {
        return None;
    }
    let w = &ag + &s.g * ag_inv.transpose() * &s.q;
    let (w_inv, c2) = inverse_with_cond(&w)?;
    if c2 > 1e12 {
        return None;
    }
    let e0 = Mat::identity(n, n) + &w_inv * (2.0 * gamma);
    let g0 = sym(&(&w_inv * &s.g * ag_inv.transpose() * (2.0 * gamma)));
    let h0 = sym(&(w_inv.transpose() * &s.q * &ag_inv * (2.0 * gamma)));
    Some((e0, g0, h0))
}

/// Initial guess of `X̃` by the doubling algorithm; `Err` describes the failure.
pub(super) fn initial_solution(kind: Kind, s: &Scaled) -> Result<SdaOutcome, RiccatiError> {
    match kind {
        Kind::Dare => sda(s.a.clone(), s.g.clone(), s.q.clone()).ok_or_else(|| {
            RiccatiError::Numerical("the doubling algorithm broke down (singular I + GH)".into())
        }),
        Kind::Care => {
            // First the parameter from norm bounds (an LU instead of the 2n×2n eigenvalue
            // problem); the eigenvalue-based candidates only if that run fails.
            if let Some(mut out) = cheap_cayley_parameter(&hamiltonian(s))
                .and_then(|gamma| cayley_ssf(s, gamma))
                .and_then(|(e0, g0, h0)| sda(e0, g0, h0))
            {
                if out.converged && is_stabilizing(kind, s, &out.x) {
                    out.stabilizing = true;
                    return Ok(out);
                }
            }
            let mut last: Option<SdaOutcome> = None;
            for gamma in cayley_candidates(s) {
                let Some((e0, g0, h0)) = cayley_ssf(s, gamma) else {
                    continue;
                };
                if let Some(mut out) = sda(e0, g0, h0) {
                    // A converged but non-stabilising result (inaccurate initial form for this
                    // γ) is kept only if no other γ does better.
                    if out.converged && is_stabilizing(kind, s, &out.x) {
                        out.stabilizing = true;
                        return Ok(out);
                    }
                    if last.as_ref().is_none_or(|l| !l.converged || out.converged) {
                        last = Some(out);
                    }
                }
            }
            last.ok_or_else(|| {
                RiccatiError::Numerical(
                    "no admissible Cayley parameter was found (A − γI or W singular)".into(),
                )
            })
        }
    }
}
