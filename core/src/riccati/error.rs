//! Why a Riccati (or Lyapunov) equation could not be solved, and the messages that say so in
//! control terms (modes, boundary eigenvalues, closed-loop poles).

use crate::lti::Mat;
use num_complex::Complex64;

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
pub(super) fn fmt_num(x: f64) -> String {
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
