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

pub mod lyapunov;
mod refine;

pub use lyapunov::{solve_lyapunov, solve_stein};

use crate::lti::{balance_scaling, pbh_modes, try_eigenvalues, Mat};
use nalgebra::{Cholesky, SymmetricEigen};
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

/// Maximum number of doubling steps (each squares the contraction factor).
const MAX_SDA_ITER: usize = 80;
/// Maximum number of Newton refinement steps.
const MAX_NEWTON_ITER: usize = 80;
/// Acceptance threshold for the relative residual (see [`RiccatiSolution::residual`]).
pub const RESIDUAL_TOL: f64 = 1e-10;
/// Margin from the stability boundary required of the closed-loop poles, relative to the norm of
/// the (balanced) closed-loop matrix: about 100 times the accuracy of its computed eigenvalues.
const STABILITY_MARGIN: f64 = 100.0 * f64::EPSILON;
/// Relative asymmetry tolerated in `Q` and `R` (they are symmetrised).
const SYMMETRY_TOL: f64 = 1e-10;
/// Relative size of a negative eigenvalue of `Q` still taken as rounding.
const PSD_TOL: f64 = 1e-11;
/// Largest condition number accepted for the (diagonally pre-scaled) `R`.
const MAX_COND_R: f64 = 1e14;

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

/// Why a Riccati equation could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    /// A matrix has the wrong shape.
    #[error("{what}: expected a {expected_rows}x{expected_cols} matrix, got {rows}x{cols}")]
    Shape {
        /// Which matrix (e.g. "B").
        what: String,
        /// Expected rows.
        expected_rows: usize,
        /// Expected columns.
        expected_cols: usize,
        /// Actual rows.
        rows: usize,
        /// Actual columns.
        cols: usize,
    },
    /// NaN or ±Inf in an input.
    #[error("{what} contains NaN or Inf")]
    NonFinite {
        /// Which input.
        what: String,
    },
    /// The input weight `R` is not symmetric positive definite.
    #[error("R must be symmetric positive definite: {reason}")]
    RNotPositiveDefinite {
        /// What is wrong with it.
        reason: String,
    },
    /// The state weight `Q` is not symmetric positive semidefinite.
    #[error("Q must be symmetric positive semidefinite: {reason}")]
    QNotPositiveSemidefinite {
        /// What is wrong with it.
        reason: String,
    },
    /// Unstable or marginal modes that `B` cannot reach.
    #[error("(A, B) is not stabilizable: {}", describe_modes(modes, *discrete, "uncontrollable"))]
    NotStabilizable {
        /// The uncontrollable unstable or marginal eigenvalues of `A`.
        modes: Vec<Complex64>,
        /// True for the discrete equation (modes in `z`), false for continuous (`s`).
        discrete: bool,
    },
    /// Modes on the stability boundary (imaginary axis / unit circle) that the weight `Q` does not
    /// see (PBH on `(A, Q^½)`): the Hamiltonian then has boundary eigenvalues.
    #[error(
        "(A, Q^1/2) is not detectable on the stability boundary: {} (not weighted by Q), so no stabilizing solution exists",
        describe_modes(modes, *discrete, "unobservable")
    )]
    NotDetectable {
        /// The eigenvalues of `A` unobservable through `Q^½`.
        modes: Vec<Complex64>,
        /// True for the discrete equation.
        discrete: bool,
    },
    /// The Hamiltonian matrix (CARE) or symplectic pencil (DARE) has eigenvalues on the imaginary
    /// axis / unit circle, so no stabilising solution exists.
    #[error(
        "the {} has eigenvalues on the {} ({}), so no stabilizing solution exists",
        if *discrete { "symplectic pencil" } else { "Hamiltonian matrix" },
        if *discrete { "unit circle" } else { "imaginary axis" },
        list_values(eigenvalues, *discrete)
    )]
    BoundaryEigenvalues {
        /// The offending eigenvalues.
        eigenvalues: Vec<Complex64>,
        /// True for the discrete equation.
        discrete: bool,
    },
    /// An iteration did not converge.
    #[error("{method} did not converge in {iterations} iterations")]
    NoConvergence {
        /// Which iteration.
        method: String,
        /// Iterations performed.
        iterations: usize,
    },
    /// The computed solution does not satisfy the equation to the required accuracy.
    #[error(
        "the computed solution fails the residual check: relative residual {residual:.3e} exceeds {tolerance:.1e}"
    )]
    ResidualCheck {
        /// Scale-aware relative residual reached.
        residual: f64,
        /// Required bound.
        tolerance: f64,
    },
    /// The computed gain does not stabilise the closed loop.
    #[error(
        "the computed gain does not stabilize the closed loop: pole(s) at {}",
        list_values(poles, *discrete)
    )]
    ClosedLoopCheck {
        /// Closed-loop poles outside (or on the boundary of) the stability region.
        poles: Vec<Complex64>,
        /// True for the discrete equation.
        discrete: bool,
    },
    /// Other numerical failure (described).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

impl RiccatiError {
    /// A `Shape` error for matrix `what` that should be `rows`×`cols`.
    pub(crate) fn shape(what: &str, m: &Mat, rows: usize, cols: usize) -> Self {
        RiccatiError::Shape {
            what: what.to_string(),
            expected_rows: rows,
            expected_cols: cols,
            rows: m.nrows(),
            cols: m.ncols(),
        }
    }

    /// `NonFinite` unless every entry of `m` is finite.
    pub(crate) fn check_finite(what: &str, m: &Mat) -> Result<(), Self> {
        if m.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(RiccatiError::NonFinite {
                what: what.to_string(),
            })
        }
    }
}

/// A number with 6 significant digits, without trailing zeros.
fn fmt_num(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let ax = x.abs();
    if (1e-4..1e6).contains(&ax) {
        let digits = (5 - ax.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.digits$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        };
        if s == "-0" {
            "0".into()
        } else {
            s
        }
    } else {
        format!("{x:.5e}")
    }
}

/// Complex values as "s = a", "s = a ± bj" (conjugate pairs merged).
fn list_values(values: &[Complex64], discrete: bool) -> String {
    let var = if discrete { "z" } else { "s" };
    let mut parts: Vec<String> = Vec::new();
    let mut used = vec![false; values.len()];
    for i in 0..values.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        let v = values[i];
        let scale = v.norm().max(1e-300);
        let tol = 1e-9 * scale;
        if v.im.abs() > tol {
            if let Some(j) = (0..values.len())
                .find(|&j| !used[j] && (values[j] - v.conj()).norm() <= 1e-6 * scale)
            {
                used[j] = true;
                parts.push(format!(
                    "{var} = {} ± {}j",
                    fmt_num(v.re),
                    fmt_num(v.im.abs())
                ));
                continue;
            }
            let sign = if v.im < 0.0 { "-" } else { "+" };
            parts.push(format!(
                "{var} = {} {sign} {}j",
                fmt_num(v.re),
                fmt_num(v.im.abs())
            ));
        } else {
            parts.push(format!("{var} = {}", fmt_num(v.re)));
        }
    }
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(", ")
    }
}

/// "the mode at s = 0.5 is uncontrollable" / "the modes at s = 0.1 ± 2j are uncontrollable".
fn describe_modes(modes: &[Complex64], discrete: bool, what: &str) -> String {
    let single = modes.len() == 1;
    format!(
        "the mode{} at {} {} {what}",
        if single { "" } else { "s" },
        list_values(modes, discrete),
        if single { "is" } else { "are" }
    )
}

/// Continuous or discrete equation.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    /// `AᵀX + XA − XBR⁻¹BᵀX + Q = 0`.
    Care,
    /// `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0`.
    Dare,
}

impl Kind {
    /// True for the DARE.
    fn discrete(self) -> bool {
        self == Kind::Dare
    }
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

/// Validated, symmetrised data with the reduction to `R = I`.
struct Problem {
    kind: Kind,
    a: Mat,
    b: Mat,
    q: Mat,
    r: Mat,
    /// `B S L̃⁻ᵀ`: the input matrix of the equivalent problem with `R = I`.
    bhat: Mat,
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
fn validate(kind: Kind, a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<Problem, RiccatiError> {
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

/// Symmetric part `(M + Mᵀ)/2`.
fn sym(m: &Mat) -> Mat {
    (m + m.transpose()) * 0.5
}

/// Diagonal state scaling `d` (powers of two) balancing the Hamiltonian `[A, −G; −Q, −Aᵀ]` under the
/// symplectic similarity `diag(D, D⁻¹)`: `Ã = D⁻¹AD`, `G̃ = D⁻¹GD⁻¹`, `Q̃ = DQD`.
fn hamiltonian_scaling(a: &Mat, g: &Mat, q: &Mat) -> Vec<f64> {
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

/// The equivalent well-scaled problem with `R = I` in the coordinates `x = D x̃`.
struct Scaled {
    a: Mat,
    b: Mat,
    g: Mat,
    q: Mat,
}

impl Scaled {
    /// `Ã = D⁻¹AD`, `B̃ = D⁻¹B̂`, `G̃ = B̃B̃ᵀ`, `Q̃ = DQD`.
    fn new(p: &Problem, d: &[f64]) -> Self {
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
fn residual_identity_r(kind: Kind, a: &Mat, b: &Mat, q: &Mat, x: &Mat) -> Option<(Mat, f64)> {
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
fn closed_loop_identity_r(kind: Kind, a: &Mat, b: &Mat, x: &Mat) -> Option<Mat> {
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
fn poles_stable(kind: Kind, poles: &[Complex64], scale: f64) -> bool {
    let margin = STABILITY_MARGIN * scale.max(1.0);
    poles.iter().all(|p| match kind {
        Kind::Care => p.re < -margin,
        Kind::Dare => p.norm() < 1.0 - margin,
    })
}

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
struct SdaOutcome {
    x: Mat,
    converged: bool,
    iterations: usize,
    /// `x` was verified to stabilise the problem it solves (false: not verified).
    stabilizing: bool,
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

/// `‖M‖₁ ‖M⁻¹‖₁` and `M⁻¹`, or `None` if `M` is singular.
fn inverse_with_cond(m: &Mat) -> Option<(Mat, f64)> {
    let inv = m.clone().lu().try_inverse()?;
    if !inv.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n1 = |x: &Mat| {
        (0..x.ncols())
            .map(|j| x.column(j).iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let cond = n1(m) * n1(&inv);
    Some((inv, cond))
}

/// The Hamiltonian `[A, −G; −Q, −Aᵀ]` of the scaled problem.
fn hamiltonian(s: &Scaled) -> Mat {
    let n = s.a.nrows();
    let mut h = Mat::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&s.a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&s.g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-&s.q));
    h.view_mut((n, n), (n, n)).copy_from(&(-s.a.transpose()));
    h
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
    let n1 = |x: &Mat| {
        (0..x.ncols())
            .map(|j| x.column(j).iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let (hi, lo) = (n1(h), 1.0 / n1(&inv));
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
fn initial_solution(kind: Kind, s: &Scaled) -> Result<SdaOutcome, RiccatiError> {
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

/// Newton refinement in correction form; returns the iterate with the smallest residual.
fn newton_refine(kind: Kind, s: &Scaled, x0: Mat) -> (Mat, f64) {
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
fn structural_check(p: &Problem) -> Result<(), RiccatiError> {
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

/// True if `X` gives a stabilising gain for the scaled `R = I` problem.
fn is_stabilizing(kind: Kind, s: &Scaled, x: &Mat) -> bool {
    x.iter().all(|v| v.is_finite())
        && closed_loop_identity_r(kind, &s.a, &s.b, x)
            .and_then(|acl| try_eigenvalues(&acl).map(|e| poles_stable(kind, &e, acl.norm())))
            .unwrap_or(false)
}

/// A stabilising starting point for Newton, and whether it is the converged doubling solution
/// itself (then already accurate). Otherwise — when `(A, Q^½)` has unobservable unstable modes,
/// which the doubling cannot handle, or for extreme conditioning — the doubling solution for
/// `Q + δI` or the cost of a better conditioned problem's gain, from which Newton converges to
/// the stabilising solution.
fn stabilizing_start(kind: Kind, s: &Scaled) -> Result<(Mat, bool), RiccatiError> {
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

/// Balancing of `A` alone, times the power of two that equilibrates `‖G̃‖` and `‖Q̃‖`.
fn a_scaling(a: &Mat, g: &Mat, q: &Mat) -> Vec<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn m(r: usize, c: usize, v: &[f64]) -> Mat {
        Mat::from_row_slice(r, c, v)
    }

    #[test]
    fn double_integrator_textbook() {
        // X = [[√3, 1], [1, √3]], K = [1, √3] for Q = I, R = 1.
        let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        let sol = care(&a, &b, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap();
        let s3 = 3f64.sqrt();
        let xe = m(2, 2, &[s3, 1.0, 1.0, s3]);
        assert!((&sol.x - xe).norm() < 1e-13, "{}", sol.x);
        assert!((&sol.k - m(1, 2, &[1.0, s3])).norm() < 1e-13);
        assert!(sol.residual < 1e-14);
        assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
    }

    #[test]
    fn scalar_closed_forms() {
        for &(a, b, q, r) in &[
            (1.0_f64, 1.0_f64, 1.0_f64, 1.0_f64),
            (-2.0, 0.5, 3.0, 0.1),
            (0.0, 1.0, 1.0, 1e-10),
            (5.0, 2.0, 0.0, 1.0),
        ] {
            let xe: f64 = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
            let sol = care(
                &m(1, 1, &[a]),
                &m(1, 1, &[b]),
                &m(1, 1, &[q]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            assert!(
                (sol.x[(0, 0)] - xe).abs() <= 1e-12 * xe.abs().max(1e-300),
                "{a} {b} {q} {r}: {} vs {xe}",
                sol.x[(0, 0)]
            );
        }
        for &(a, b, q, r) in &[
            (2.0_f64, 1.0_f64, 1.0_f64, 1.0_f64),
            (0.5, 1.0, 2.0, 0.3),
            (1.0, 1.0, 1.0, 1e-10),
        ] {
            // b² x² + (r(1 − a²) − q b²) x − q r = 0
            let p1: f64 = r * (1.0 - a * a) - q * b * b;
            let xe = (-p1 + (p1 * p1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
            let sol = dare(
                &m(1, 1, &[a]),
                &m(1, 1, &[b]),
                &m(1, 1, &[q]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            assert!(
                (sol.x[(0, 0)] - xe).abs() <= 1e-12 * xe.abs(),
                "{a} {b} {q} {r}: {} vs {xe}",
                sol.x[(0, 0)]
            );
        }
    }

    #[test]
    fn error_messages_speak_control() {
        let a = m(2, 2, &[0.5, 0.0, 0.0, -1.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        let err = care(&a, &b, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap_err();
        assert!(
            matches!(err, RiccatiError::NotStabilizable { .. }),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            "(A, B) is not stabilizable: the mode at s = 0.5 is uncontrollable"
        );
        let err = RiccatiError::NotDetectable {
            modes: vec![Complex64::new(0.0, 1.0), Complex64::new(0.0, -1.0)],
            discrete: false,
        };
        assert!(
            err.to_string()
                .contains("the modes at s = 0 ± 1j are unobservable"),
            "{err}"
        );
    }

    #[test]
    fn invalid_inputs() {
        let a = Mat::identity(2, 2);
        let b = m(2, 1, &[0.0, 1.0]);
        let q = Mat::identity(2, 2);
        let r = Mat::identity(1, 1);
        assert!(matches!(
            care(&a, &b, &q, &Mat::identity(2, 2)),
            Err(RiccatiError::Shape { .. })
        ));
        assert!(matches!(
            dare(&a, &m(3, 1, &[0.0, 1.0, 0.0]), &q, &r),
            Err(RiccatiError::Shape { .. })
        ));
        let mut an = a.clone();
        an[(0, 1)] = f64::NAN;
        assert!(matches!(
            care(&an, &b, &q, &r),
            Err(RiccatiError::NonFinite { .. })
        ));
        let mut qi = q.clone();
        qi[(1, 1)] = f64::INFINITY;
        assert!(matches!(
            dare(&a, &b, &qi, &r),
            Err(RiccatiError::NonFinite { .. })
        ));
        assert!(matches!(
            care(&a, &b, &q, &m(1, 1, &[0.0])),
            Err(RiccatiError::RNotPositiveDefinite { .. })
        ));
        assert!(matches!(
            care(&a, &b, &q, &m(1, 1, &[-1.0])),
            Err(RiccatiError::RNotPositiveDefinite { .. })
        ));
        assert!(matches!(
            care(&a, &b, &m(2, 2, &[1.0, 0.0, 0.0, -1.0]), &r),
            Err(RiccatiError::QNotPositiveSemidefinite { .. })
        ));
        assert!(matches!(
            care(&a, &b, &m(2, 2, &[1.0, 0.5, 0.0, 1.0]), &r),
            Err(RiccatiError::QNotPositiveSemidefinite { .. })
        ));
    }

    /// Double integrator, Q = I, R = r: x12 = √r, x22 = √(r(1 + 2√r)), x11 = x12·x22 / r.
    #[test]
    fn double_integrator_cheap_control_closed_form() {
        let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        for r in [1.0_f64, 1e-3, 1e-6, 1e-10] {
            let x12 = r.sqrt();
            let x22 = (r * (1.0 + 2.0 * x12)).sqrt();
            let xe = m(2, 2, &[x12 * x22 / r, x12, x12, x22]);
            let sol = care(&a, &b, &Mat::identity(2, 2), &m(1, 1, &[r])).unwrap();
            let err = (&sol.x - &xe).norm() / xe.norm();
            assert!(err < 1e-12, "r = {r}: {err:e}");
            assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
        }
    }

    #[test]
    fn no_inputs_reduces_to_lyapunov() {
        let a = m(2, 2, &[-1.0, 2.0, 0.0, -3.0]);
        let b = Mat::zeros(2, 0);
        let q = Mat::identity(2, 2);
        let sol = care(&a, &b, &q, &Mat::zeros(0, 0)).unwrap();
        let xl = solve_lyapunov(&a, &q).unwrap();
        assert!((&sol.x - &xl).norm() < 1e-14 * xl.norm());
        assert_eq!(sol.k.shape(), (0, 2));
        let sol = dare(&(a.clone() * 0.2), &b, &q, &Mat::zeros(0, 0)).unwrap();
        let xs = solve_stein(&(a * 0.2), &q).unwrap();
        assert!((&sol.x - &xs).norm() < 1e-14 * xs.norm());
        // Unstable without inputs: not stabilizable.
        let err = care(
            &m(1, 1, &[1.0]),
            &Mat::zeros(1, 0),
            &m(1, 1, &[1.0]),
            &Mat::zeros(0, 0),
        );
        assert!(
            matches!(err, Err(RiccatiError::NotStabilizable { .. })),
            "{err:?}"
        );
        // No states at all.
        let sol = care(
            &Mat::zeros(0, 0),
            &Mat::zeros(0, 2),
            &Mat::zeros(0, 0),
            &Mat::identity(2, 2),
        )
        .unwrap();
        assert_eq!(sol.k.shape(), (2, 0));
    }

    #[test]
    fn boundary_modes_not_weighted_by_q_are_not_detectable() {
        let a = m(2, 2, &[0.0, 0.0, 0.0, -1.0]);
        let b = m(2, 1, &[1.0, 1.0]);
        let q = m(2, 2, &[0.0, 0.0, 0.0, 1.0]);
        match care(&a, &b, &q, &Mat::identity(1, 1)) {
            Err(RiccatiError::NotDetectable { modes, discrete }) => {
                assert!(!discrete);
                assert_eq!(modes.len(), 1);
                assert!(modes[0].norm() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        let ad = m(2, 2, &[1.0, 0.0, 0.0, 0.5]);
        match dare(&ad, &b, &q, &Mat::identity(1, 1)) {
            Err(e @ RiccatiError::NotDetectable { .. }) => {
                assert!(
                    e.to_string().contains("the mode at z = 1 is unobservable"),
                    "{e}"
                );
            }
            other => panic!("{other:?}"),
        }
        // Strictly unstable and unweighted: the stabilising solution exists (the mode is mirrored).
        let au = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        let sol = care(&au, &b, &q, &Mat::identity(1, 1)).unwrap();
        assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
        assert!(sol
            .closed_loop_poles
            .iter()
            .any(|z| (z.re + 1.0).abs() < 1e-9));
    }

    #[test]
    fn dare_with_singular_a_and_coupled_r() {
        // Nilpotent A (a pure delay chain): the doubling algorithm needs no inverse of A.
        let a = m(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        let b = m(3, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
        let r = m(2, 2, &[2.0, 0.5, 0.5, 1.0]);
        let q = Mat::identity(3, 3);
        let sol = dare(&a, &b, &q, &r).unwrap();
        let k = (&r + b.transpose() * &sol.x * &b)
            .lu()
            .solve(&(b.transpose() * &sol.x * &a))
            .unwrap();
        let res = a.transpose() * &sol.x * &a - &sol.x - a.transpose() * &sol.x * &b * &k + &q;
        assert!(res.norm() < 1e-14 * sol.x.norm(), "{res}");
        assert!((&sol.k - k).norm() < 1e-13);
        assert!(sol.closed_loop_poles.iter().all(|z| z.norm() < 1.0));
    }

    #[test]
    fn slightly_asymmetric_weights_are_symmetrised() {
        let a = m(2, 2, &[0.0, 1.0, -1.0, -0.1]);
        let b = m(2, 1, &[0.0, 1.0]);
        let q = m(2, 2, &[1.0, 1e-14, 0.0, 1.0]);
        let sol = care(&a, &b, &q, &Mat::identity(1, 1)).unwrap();
        assert_eq!(sol.x, sol.x.transpose());
    }

    #[test]
    fn badly_scaled_cheap_control_is_accurate_componentwise() {
        // Companion form of (s+1)(s+2)(s+3)(s−0.5), scaled by diag(1e-4, 1e-1, 1e2, 1e4).
        let a0 = m(
            4,
            4,
            &[
                0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 3.0, 0.5, -6.5, -5.5,
            ],
        );
        let b0 = m(4, 1, &[0.0, 0.0, 0.0, 1.0]);
        let t = [1e-4, 1e-1, 1e2, 1e4];
        let a = Mat::from_fn(4, 4, |i, j| t[i] * a0[(i, j)] / t[j]);
        let b = Mat::from_fn(4, 1, |i, j| t[i] * b0[(i, j)]);
        let c = Mat::from_fn(1, 4, |_, j| 1.0 / t[j]);
        let q = c.transpose() * &c;
        for r in [1.0, 1e-10] {
            let sol = care(&a, &b, &q, &m(1, 1, &[r])).unwrap();
            let ev = refine::evaluate(Kind::Care, &a, &b, &q, &m(1, 1, &[r]), &sol.x).unwrap();
            assert!(ev.componentwise < 1e-13, "r = {r}: {:e}", ev.componentwise);
            assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
            // Same answer as in the well-scaled coordinates: X0 = T X T.
            let sol0 = care(
                &a0,
                &b0,
                &(Mat::from_fn(1, 4, |_, _| 1.0).transpose() * Mat::from_fn(1, 4, |_, _| 1.0)),
                &m(1, 1, &[r]),
            )
            .unwrap();
            let x_back = Mat::from_fn(4, 4, |i, j| sol.x[(i, j)] * t[i] * t[j]);
            // The two are computed with different rounding; they agree to about cond·eps, and the
            // condition number of this CARE grows as R shrinks.
            let err = (&x_back - &sol0.x).norm() / sol0.x.norm();
            let tol = if r == 1.0 { 1e-12 } else { 1e-6 };
            assert!(err < tol, "r = {r}: {err:e}");
        }
    }

    /// Random problems with entries spanning many orders of magnitude, singular and indefinite
    /// weights, zero rows: every call returns (a verified solution or an error) without panicking.
    /// (Checked once against scipy/SLICOT: where this solver refuses a problem with R > 0, both
    /// references refuse it too.)
    #[test]
    fn random_problems_never_panic_and_solutions_verify() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut ok, mut err) = (0, 0);
        for case in 0..300 {
            let n = 1 + (next() * 7.0) as usize;
            let mm = 1 + (next() * 3.0) as usize;
            let spread = [0.0, 2.0, 8.0][case % 3];
            let mut g = |r: usize, c: usize| {
                Mat::from_fn(r, c, |_, _| {
                    (2.0 * next() - 1.0) * 10f64.powf(spread * (2.0 * next() - 1.0))
                })
            };
            let a = g(n, n);
            let mut b = g(n, mm);
            if case % 7 == 0 {
                b.row_mut(0).fill(0.0);
            }
            let cq = g(1 + case % n.max(1), n);
            let q = cq.transpose() * &cq;
            let rr = g(mm, mm);
            let r = if case % 11 == 0 {
                -&rr * rr.transpose()
            } else {
                &rr * rr.transpose() + Mat::identity(mm, mm) * 1e-3
            };
            for kind in [Kind::Care, Kind::Dare] {
                match solve(kind, &a, &b, &q, &r) {
                    Ok(sol) => {
                        ok += 1;
                        assert!(sol.x.iter().all(|v| v.is_finite()));
                        assert!(poles_stable(kind, &sol.closed_loop_poles, 0.0));
                        let ev = refine::evaluate(kind, &a, &b, &q, &r, &sol.x).unwrap();
                        assert!(
                            sol.residual.min(ev.componentwise) <= RESIDUAL_TOL,
                            "case {case}: {:e} {:e}",
                            sol.residual,
                            ev.componentwise
                        );
                    }
                    Err(e) => {
                        err += 1;
                        assert!(!e.to_string().is_empty());
                    }
                }
            }
        }
        assert!(ok > 300, "only {ok} solved ({err} errors)");
    }
}
