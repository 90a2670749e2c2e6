//! Algebraic Riccati equations: the stabilising solutions of the continuous (CARE) and discrete
//! (DARE) equations of LQ control and steady-state Kalman filtering.
//!
//! Method (nalgebra has no ordered Schur or QZ decomposition, so no Schur-vector method):
//! 1. Validation, then the PBH tests: unstable or marginal modes that `B` cannot reach
//!    (not stabilizable), and modes on the stability boundary that `Q` does not weigh (no
//!    stabilising solution) are reported before anything is solved.
//! 2. Reduction to `R = I` (`B̂ = B S L̃⁻ᵀ`, `S` the diagonal pre-scaling of `R`, `L̃` the Cholesky
//!    factor of `S R S`) and a diagonal state scaling `D` (powers of two) balancing the Hamiltonian
//!    `[A, −G; −Q, −Aᵀ]`, `G = B̂B̂ᵀ`, under the symplectic similarity `diag(D, D⁻¹)`.
//! 3. An initial solution by the structure-preserving doubling algorithm (SDA, Chu, Fan and Lin
//!    2005): directly on the symplectic pencil `([A, 0; −Q, I], [I, G; 0, Aᵀ])` for the DARE; for the
//!    CARE after the Cayley transform `(ℋ − γI)⁻¹(ℋ + γI)` (SDA for CARE, Chu, Fan, Lin and Wang),
//!    `γ` chosen from the Hamiltonian's eigenvalues to minimise the doubling's contraction factor.
//!    When the result does not stabilise (the doubling needs `(A, Q^½)` detectable; or extreme
//!    conditioning), the start is taken from `Q + δI`, or from the gain of the better conditioned
//!    problem with `R·θ` and its cost for the actual weights.
//! 4. Newton refinement in correction form (Kleinman for CARE: `A_kᵀΔ + ΔA_k = −ℛ(X_k)`; Hewer for
//!    DARE: `A_kᵀΔA_k − Δ = −ℛ(X_k)`) with the Bartels–Stewart solvers of [`lyapunov`], first in the
//!    scaled coordinates, then in the original ones with residuals evaluated in double-double
//!    arithmetic (iterative refinement with extra-precise residuals, `refine`).
//! 5. Checks before anything is returned: the residual (relative to `max(1, ‖X‖)` or, scale-aware,
//!    componentwise relative to the first-order effect of rounding `X`) and closed-loop stability.
//!    If an attempt fails, two other state scalings are tried; the final failure is reported as an
//!    error (boundary eigenvalues of the Hamiltonian / symplectic matrix when they explain it).

mod common;
mod error;
pub mod lyapunov;
mod newton;
mod refine;
mod scaled;
mod sda;
mod validate;

pub use error::RiccatiError;
pub use lyapunov::{solve_lyapunov, solve_stein};

use crate::lti::{balance_scaling, inverse_with_cond, try_eigenvalues, Mat};
use common::{sym, Kind};
use newton::{newton_refine, stabilizing_start};
use num_complex::Complex64;
use scaled::{
    a_scaling, hamiltonian, hamiltonian_scaling, poles_stable, residual_identity_r, Scaled,
};
use serde::{Deserialize, Serialize};
use validate::{structural_check, validate, Problem};

/// Acceptance threshold for the relative residual (see [`RiccatiSolution::residual`]).
pub const RESIDUAL_TOL: f64 = 1e-10;

/// The stabilising solution of an algebraic Riccati equation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RiccatiSolution {
    /// The symmetric positive semidefinite stabilising solution `X`.
    pub x: Mat,
    /// The optimal state-feedback gain (`u = −K x`): `R⁻¹BᵀX` (CARE) or `(R + BᵀXB)⁻¹BᵀXA` (DARE).
    pub k: Mat,
    /// Eigenvalues of `A − BK` (all in the open left half plane / open unit disc).
    pub closed_loop_poles: Vec<Complex64>,
    /// Relative residual `‖ℛ(X)‖_F / max(1, ‖X‖_F)` of the Riccati equation at the returned `X`.
    pub residual: f64,
}

/// Stabilising solution of the CARE `AᵀX + XA − XBR⁻¹BᵀX + Q = 0` and the LQR gain
/// `K = R⁻¹BᵀX` (so that `A − BK` is stable).
///
/// `Q` must be symmetric positive semidefinite and `R` symmetric positive definite. The stabilising
/// solution exists when `(A, B)` is stabilizable and no mode on the imaginary axis is unobservable
/// through `Q` (detectability of `(A, Q^½)` suffices).
pub fn care(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<RiccatiSolution, RiccatiError> {
    solve(Kind::Care, a, b, q, r)
}

/// Stabilising solution of the DARE `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0` and the gain
/// `K = (R + BᵀXB)⁻¹BᵀXA` (so that `A − BK` is Schur stable).
///
/// Conditions as for [`care`], with the unit circle in place of the imaginary axis.
pub fn dare(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<RiccatiSolution, RiccatiError> {
    solve(Kind::Dare, a, b, q, r)
}

/// Common driver of [`care`] and [`dare`].
fn solve(kind: Kind, a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<RiccatiSolution, RiccatiError> {
    let p = validate(kind, a, b, q, r)?;
    let n = p.a.nrows();
    let m = p.b.ncols();
    if n == 0 {
        return Ok(RiccatiSolution {
            x: Mat::zeros(0, 0),
            k: Mat::zeros(m, 0),
            closed_loop_poles: Vec::new(),
            residual: 0.0,
        });
    }
    structural_check(&p)?;
    let g = sym(&(&p.bhat * p.bhat.transpose()));
    // State scalings tried in turn: the symplectic balancing of the Hamiltonian, the balancing of
    // A alone (with a uniform factor equilibrating G and Q), and none. The first is almost always
    // enough; the others rescue extreme combinations of bad scaling and cheap control.
    let mut first_error = None;
    for (i, d) in [
        hamiltonian_scaling(&p.a, &g, &p.q),
        a_scaling(&p.a, &g, &p.q),
        vec![1.0; n],
    ]
    .into_iter()
    .enumerate()
    {
        let s = Scaled::new(&p, &d);
        match attempt(&p, &s, &d) {
            Ok(sol) => return Ok(sol),
            Err(e) => {
                if i == 0 {
                    first_error = Some(classify(&p, &s, e));
                }
            }
        }
    }
    Err(first_error.unwrap_or_else(|| RiccatiError::Numerical("no attempt was made".into())))
}

/// One solution attempt in the scaled coordinates `s` (`x = D x̃`): doubling, Newton, polishing
/// and the acceptance checks in the original coordinates.
fn attempt(p: &Problem, s: &Scaled, d: &[f64]) -> Result<RiccatiSolution, RiccatiError> {
    let kind = p.kind;
    let n = p.a.nrows();
    let (x0, converged) = stabilizing_start(kind, s)?;
    // A start that is not yet accurate is refined cheaply in the scaled coordinates first.
    let accurate = converged
        && residual_identity_r(kind, &s.a, &s.b, &s.q, &x0)
            .is_some_and(|(res, terms)| res.norm() <= 1e-8 * terms);
    let xs = if accurate {
        x0
    } else {
        newton_refine(kind, s, x0).0
    };
    // Back to the original coordinates: X = D⁻¹ X̃ D⁻¹.
    let x_scaled = sym(&Mat::from_fn(n, n, |i, j| xs[(i, j)] / (d[i] * d[j])));
    // Polish in the original coordinates, where the answer is judged, with residuals evaluated in
    // double-double (for badly scaled data the double-precision evaluation is itself inaccurate).
    let (x, ev) = refine::polish(kind, &p.a, &p.b, &p.q, &p.r, x_scaled).ok_or_else(|| {
        RiccatiError::Numerical("R + BᵀXB is not positive definite at the computed X".into())
    })?;
    let residual = ev.res.norm() / x.norm().max(1.0);
    if !(residual.is_finite() && ev.k.iter().all(|v| v.is_finite())) {
        return Err(RiccatiError::Numerical("non-finite solution".into()));
    }
    // Accepted if small relative to max(1, ‖X‖) or, scale-aware, entry by entry relative to the
    // first-order effect of rounding X (invariant under diagonal scaling of the states).
    let measure = residual.min(ev.componentwise);
    if measure > RESIDUAL_TOL {
        return Err(RiccatiError::ResidualCheck {
            residual: measure,
            tolerance: RESIDUAL_TOL,
        });
    }
    let poles = try_eigenvalues(&ev.acl).ok_or_else(|| {
        RiccatiError::Numerical("the closed-loop eigenvalues could not be computed".into())
    })?;
    // Stability margin relative to the balanced closed-loop matrix.
    let dcl = balance_scaling(&ev.acl);
    let acl_norm = Mat::from_fn(n, n, |i, j| ev.acl[(i, j)] * dcl[j] / dcl[i]).norm();
    if !poles_stable(kind, &poles, acl_norm) {
        let bad: Vec<Complex64> = poles
            .iter()
            .copied()
            .filter(|z| !poles_stable(kind, std::slice::from_ref(z), acl_norm))
            .collect();
        return Err(RiccatiError::ClosedLoopCheck {
            poles: bad,
            discrete: kind.discrete(),
        });
    }
    Ok(RiccatiSolution {
        x,
        k: ev.k,
        closed_loop_poles: poles,
        residual,
    })
}

/// After a numerical failure of a structurally solvable problem: boundary eigenvalues of the
/// Hamiltonian / symplectic matrix explain it, else the failure is reported as it is.
fn classify(p: &Problem, s: &Scaled, failure: RiccatiError) -> RiccatiError {
    let discrete = p.kind.discrete();
    let n = s.a.nrows();
    let ham = match p.kind {
        Kind::Care => Some(hamiltonian(s)),
        Kind::Dare => inverse_with_cond(&s.a).and_then(|(ainv, cond)| {
            (cond < 1e12).then(|| {
                // Symplectic matrix [A + G A⁻ᵀ Q, −G A⁻ᵀ; −A⁻ᵀ Q, A⁻ᵀ].
                let ait = ainv.transpose();
                let mut h = Mat::zeros(2 * n, 2 * n);
                h.view_mut((0, 0), (n, n))
                    .copy_from(&(&s.a + &s.g * &ait * &s.q));
                h.view_mut((0, n), (n, n)).copy_from(&(-(&s.g * &ait)));
                h.view_mut((n, 0), (n, n)).copy_from(&(-(&ait * &s.q)));
                h.view_mut((n, n), (n, n)).copy_from(&ait);
                h
            })
        }),
    };
    if let Some(h) = ham {
        let hn = h.norm().max(1.0);
        if let Some(eig) = try_eigenvalues(&h) {
            let boundary: Vec<Complex64> = eig
                .into_iter()
                .filter(|z| match p.kind {
                    Kind::Care => z.re.abs() <= 1e-8 * z.norm() + 1e-12 * hn,
                    Kind::Dare => (z.norm() - 1.0).abs() <= 1e-8,
                })
                .collect();
            if !boundary.is_empty() {
                return RiccatiError::BoundaryEigenvalues {
                    eigenvalues: boundary,
                    discrete,
                };
            }
        }
    }
    failure
}

#[cfg(test)]
mod tests;
