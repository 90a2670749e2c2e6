//! Argument checks shared by the MPC modules: matrix shapes and finiteness, vector lengths and
//! finiteness, output-buffer lengths.

use super::MpcError;
use crate::lti::Mat;

/// Error unless every entry of `m` is finite.
pub(crate) fn check_finite(what: &str, m: &Mat) -> Result<(), MpcError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(MpcError::NonFinite {
            what: what.to_string(),
        })
    }
}

/// Error unless `m` is `rows × cols`.
pub(crate) fn check_shape(what: &str, m: &Mat, rows: usize, cols: usize) -> Result<(), MpcError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(MpcError::Shape {
            what: what.to_string(),
            expected_rows: rows,
            expected_cols: cols,
            rows: m.nrows(),
            cols: m.ncols(),
        })
    }
}

/// Error unless `v` has `expected` entries, all finite.
#[inline]
pub(crate) fn check_vec(what: &'static str, v: &[f64], expected: usize) -> Result<(), MpcError> {
    if v.len() != expected {
        return Err(MpcError::Length {
            what,
            expected,
            got: v.len(),
        });
    }
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(MpcError::NonFiniteInput { what })
    }
}

/// Error unless an output buffer has `expected` entries.
#[inline]
pub(crate) fn check_out(what: &'static str, v: &[f64], expected: usize) -> Result<(), MpcError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(MpcError::Length {
            what,
            expected,
            got: v.len(),
        })
    }
}

/// Bytes held by the entries of the matrices `ms`.
pub(crate) fn mat_bytes(ms: &[&crate::lti::Mat]) -> usize {
    ms.iter()
        .map(|m| m.len() * std::mem::size_of::<f64>())
        .sum()
}
