//! Small items shared by the stages of the solver: which equation is solved, and the symmetric
//! part of a matrix.

use crate::lti::Mat;

/// Continuous or discrete equation.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Kind {
    /// `AᵀX + XA − XBR⁻¹BᵀX + Q = 0`.
    Care,
    /// `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0`.
    Dare,
}

impl Kind {
    /// True for the DARE.
    pub(super) fn discrete(self) -> bool {
        self == Kind::Dare
    }
}

/// Symmetric part `(M + Mᵀ)/2`.
pub(super) fn sym(m: &Mat) -> Mat {
    (m + m.transpose()) * 0.5
}
