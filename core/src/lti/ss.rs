//! Continuous and discrete state-space systems with shape-checked constructors.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Dense real matrix used throughout the numerical core.
pub type Mat = DMatrix<f64>;

/// Time domain of a system: continuous (`s`) or discrete (`z`) with sample time `ts`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Domain {
    /// `ẋ = A x + B u`.
    Continuous,
    /// `x(k+1) = A x(k) + B u(k)`, sampled every `ts` seconds.
    Discrete {
        /// Sample time in seconds (> 0, finite).
        ts: f64,
    },
}

/// Errors of the linear-systems core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LtiError {
    /// A matrix has the wrong shape.
    #[error("{what}: expected {expected_rows}x{expected_cols}, got {rows}x{cols}")]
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
    /// A matrix must be square.
    #[error("{what}: must be square, got {rows}x{cols}")]
    NotSquare {
        /// Which matrix.
        what: String,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// NaN or ±Inf in an input.
    #[error("{what}: contains NaN or Inf")]
    NonFinite {
        /// Which input.
        what: String,
    },
    /// An invalid sample time (≤ 0 or non-finite).
    #[error("sample time must be finite and > 0, got {0}")]
    SampleTime(f64),
    /// Two systems in different time domains (or with different sample times) were combined.
    #[error("time domains differ: {0:?} vs {1:?}")]
    DomainMismatch(Domain, Domain),
    /// The operation needs a system in the other time domain.
    #[error("{0}")]
    WrongDomain(String),
    /// An argument is out of range (described).
    #[error("{what}: {reason}")]
    Invalid {
        /// Which argument.
        what: String,
        /// Why it is refused.
        reason: String,
    },
    /// Numerical trouble: the result would not be trustworthy.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// A transfer function was evaluated at (numerically) a pole.
    #[error(
        "the transfer function is not defined at {point}: it is (numerically) a pole of the system"
    )]
    AtPole {
        /// The point, described (frequency and complex value).
        point: String,
    },
    /// A system norm is infinite: a pole lies on the stability boundary.
    #[error("the {norm} norm is infinite: the pole {pole} lies (numerically) on the {boundary}")]
    InfiniteNorm {
        /// Which norm (e.g. "L∞").
        norm: String,
        /// The offending pole, described.
        pole: String,
        /// "imaginary axis" or "unit circle".
        boundary: String,
    },
}

/// Check that every entry of `m` is finite; `what` names it in the error.
pub(crate) fn check_finite(what: &str, m: &Mat) -> Result<(), LtiError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(LtiError::NonFinite {
            what: what.to_string(),
        })
    }
}

/// Check the shape of `m`.
pub(crate) fn check_shape(what: &str, m: &Mat, rows: usize, cols: usize) -> Result<(), LtiError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(LtiError::Shape {
            what: what.to_string(),
            expected_rows: rows,
            expected_cols: cols,
            rows: m.nrows(),
            cols: m.ncols(),
        })
    }
}

/// Check that `m` is square.
pub(crate) fn check_square(what: &str, m: &Mat) -> Result<(), LtiError> {
    if m.is_square() {
        Ok(())
    } else {
        Err(LtiError::NotSquare {
            what: what.to_string(),
            rows: m.nrows(),
            cols: m.ncols(),
        })
    }
}

/// Check a system whose fields may have been set directly (they are public): consistent shapes,
/// finite entries, a valid sample time. Without `context` the errors are those of
/// [`StateSpace::new`]; with it (e.g. "series: first system") every matrix is named
/// "context: A" … and checked in turn, shape then entries.
pub(crate) fn check_system(context: Option<&str>, sys: &StateSpace) -> Result<(), LtiError> {
    match context {
        None => check_parts(&sys.a, &sys.b, &sys.c, &sys.d, sys.domain),
        Some(what) => check_named(what, sys),
    }
}

/// The rules of [`StateSpace::new`]: `A` square, `B`, `C`, `D` of matching shapes (all shapes
/// first), finite entries, a valid sample time.
fn check_parts(a: &Mat, b: &Mat, c: &Mat, d: &Mat, domain: Domain) -> Result<(), LtiError> {
    check_square("A", a)?;
    let n = a.nrows();
    if b.nrows() != n {
        return Err(LtiError::Shape {
            what: "B".into(),
            expected_rows: n,
            expected_cols: b.ncols(),
            rows: b.nrows(),
            cols: b.ncols(),
        });
    }
    if c.ncols() != n {
        return Err(LtiError::Shape {
            what: "C".into(),
            expected_rows: c.nrows(),
            expected_cols: n,
            rows: c.nrows(),
            cols: c.ncols(),
        });
    }
    check_shape("D", d, c.nrows(), b.ncols())?;
    for (what, m) in [("A", a), ("B", b), ("C", c), ("D", d)] {
        check_finite(what, m)?;
    }
    if let Domain::Discrete { ts } = domain {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(LtiError::SampleTime(ts));
        }
    }
    Ok(())
}

/// The contextual form of [`check_system`]: each matrix, shape then entries, named "what: X".
fn check_named(what: &str, sys: &StateSpace) -> Result<(), LtiError> {
    let n = sys.a.nrows();
    let (m, p) = (sys.b.ncols(), sys.c.nrows());
    let shapes = [
        ("A", &sys.a, n, n),
        ("B", &sys.b, n, m),
        ("C", &sys.c, p, n),
        ("D", &sys.d, p, m),
    ];
    for (name, mat, r, c) in shapes {
        if mat.nrows() != r || mat.ncols() != c {
            return Err(LtiError::Shape {
                what: format!("{what}: {name}"),
                expected_rows: r,
                expected_cols: c,
                rows: mat.nrows(),
                cols: mat.ncols(),
            });
        }
        check_finite(&format!("{what}: {name}"), mat)?;
    }
    if let Some(ts) = sys.sample_time() {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(LtiError::SampleTime(ts));
        }
    }
    Ok(())
}

/// A state-space system `(A, B, C, D)` in continuous or discrete time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateSpace {
    /// State matrix, n×n.
    pub a: Mat,
    /// Input matrix, n×m.
    pub b: Mat,
    /// Output matrix, p×n.
    pub c: Mat,
    /// Feedthrough, p×m.
    pub d: Mat,
    /// Continuous or discrete (with its sample time).
    pub domain: Domain,
}

impl StateSpace {
    /// Build a system, checking shapes, finiteness and the sample time.
    pub fn new(a: Mat, b: Mat, c: Mat, d: Mat, domain: Domain) -> Result<Self, LtiError> {
        check_parts(&a, &b, &c, &d, domain)?;
        Ok(Self { a, b, c, d, domain })
    }

    /// Continuous-time system (python-control's `ss`).
    pub fn ss(a: Mat, b: Mat, c: Mat, d: Mat) -> Result<Self, LtiError> {
        Self::new(a, b, c, d, Domain::Continuous)
    }

    /// Discrete-time system with sample time `ts`.
    pub fn dss(a: Mat, b: Mat, c: Mat, d: Mat, ts: f64) -> Result<Self, LtiError> {
        Self::new(a, b, c, d, Domain::Discrete { ts })
    }

    /// Continuous system with `D = 0`.
    pub fn strictly_proper(a: Mat, b: Mat, c: Mat) -> Result<Self, LtiError> {
        let d = Mat::zeros(c.nrows(), b.ncols());
        Self::ss(a, b, c, d)
    }

    /// A static gain `D` (no states) in the given domain.
    pub fn gain(d: Mat, domain: Domain) -> Result<Self, LtiError> {
        let (p, m) = d.shape();
        Self::new(
            Mat::zeros(0, 0),
            Mat::zeros(0, m),
            Mat::zeros(p, 0),
            d,
            domain,
        )
    }

    /// Number of states n.
    pub fn nstates(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of outputs p.
    pub fn noutputs(&self) -> usize {
        self.c.nrows()
    }

    /// True for continuous time.
    pub fn is_continuous(&self) -> bool {
        matches!(self.domain, Domain::Continuous)
    }

    /// Sample time, `None` in continuous time.
    pub fn sample_time(&self) -> Option<f64> {
        match self.domain {
            Domain::Continuous => None,
            Domain::Discrete { ts } => Some(ts),
        }
    }

    /// Error unless `other` lives in the same time domain (same sample time).
    pub fn same_domain(&self, other: &Self) -> Result<(), LtiError> {
        let ok = match (self.domain, other.domain) {
            (Domain::Continuous, Domain::Continuous) => true,
            (Domain::Discrete { ts: t1 }, Domain::Discrete { ts: t2 }) => {
                (t1 - t2).abs() <= 1e-12 * t1.abs().max(t2.abs())
            }
            _ => false,
        };
        if ok {
            Ok(())
        } else {
            Err(LtiError::DomainMismatch(self.domain, other.domain))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructor_checks_shapes_and_finiteness() {
        let a = Mat::identity(2, 2);
        let b = Mat::zeros(2, 1);
        let c = Mat::zeros(1, 2);
        let d = Mat::zeros(1, 1);
        assert!(StateSpace::ss(a.clone(), b.clone(), c.clone(), d.clone()).is_ok());
        assert!(matches!(
            StateSpace::ss(a.clone(), Mat::zeros(3, 1), c.clone(), d.clone()),
            Err(LtiError::Shape { .. })
        ));
        let mut bad = a.clone();
        bad[(0, 1)] = f64::NAN;
        assert!(matches!(
            StateSpace::ss(bad, b.clone(), c.clone(), d.clone()),
            Err(LtiError::NonFinite { .. })
        ));
        assert!(matches!(
            StateSpace::dss(a, b, c, d, -0.1),
            Err(LtiError::SampleTime(_))
        ));
    }
}
