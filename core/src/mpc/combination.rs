//! The controlled outputs as combinations of the measured ones (docs/method.md §4): the map of a
//! measured-output disturbance onto the controlled outputs, and the least-squares solve it and the
//! steady-state target share.

use super::check::check_finite;
use super::MpcError;
use crate::lti::{self, Mat};

/// Relative tolerance of `C_control = T C_meas` (the controlled outputs as combinations of the
/// measured ones).
const COMBINATION_TOL: f64 = 1e-9;

/// Relative singular-value cut-off of the least-squares solves.
const RANK_TOL: f64 = 1e-12;

/// `X = A⁺ B` (minimum-norm least squares, singular values below `RANK_TOL·σ_max` dropped) and
/// the relative residual `‖A X − B‖_F / max(‖B‖_F, tiny)`.
pub(crate) fn lstsq(a: &Mat, b: &Mat, what: &str) -> Result<(Mat, f64), MpcError> {
    if a.nrows() == 0 || a.ncols() == 0 {
        return Ok((
            Mat::zeros(a.ncols(), b.ncols()),
            if b.amax() > 0.0 { 1.0 } else { 0.0 },
        ));
    }
    let svd = lti::svd(a, true, true).map_err(|e| MpcError::Numerical(format!("{what}: {e}")))?;
    let tol = RANK_TOL * svd.singular_values.max().max(f64::MIN_POSITIVE);
    let x = svd
        .solve(b, tol)
        .map_err(|e| MpcError::Numerical(format!("{what}: {e}")))?;
    check_finite(what, &x)?;
    let res = (a * &x - b).norm() / b.norm().max(f64::MIN_POSITIVE);
    Ok((x, res))
}

/// `T` (p×l) with `C_control = T C_meas`, `T = C_control C_meas⁺`: how the controlled outputs are
/// made of the measured ones, so that a disturbance `C_dk` on the measured outputs acts on z as
/// `T C_dk` (docs/method.md §4). An error when some controlled output is not such a combination
/// (then an output disturbance has no defined effect on it).
pub(crate) fn output_combination(c_meas: &Mat, c_control: &Mat) -> Result<Mat, MpcError> {
    let (tt, res) = lstsq(
        &c_meas.transpose(),
        &c_control.transpose(),
        "C_control C_meas⁺",
    )?;
    if res > COMBINATION_TOL {
        return Err(MpcError::OutputDisturbance(format!(
            "the controlled outputs are not combinations of the measured outputs (relative \
             residual {res:.2e} of C_control = T C_meas), so the output disturbance C_dk has no \
             defined effect on them; measure what is controlled or use input disturbances"
        )));
    }
    Ok(tt.transpose())
}
