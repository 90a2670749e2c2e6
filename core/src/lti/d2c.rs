//! Discrete to continuous time: the inverse of the exact zero-order hold, by the principal
//! logarithm of the ZOH block matrix (docs/method.md §1.1).

use super::c2d::{expm, zoh};
use super::linalg::norm1;
use super::logm::{fmt_complex, logm, principal_log_obstacle, LOG_EIG_TOL};
use super::ss::{check_system, Domain, LtiError, Mat, StateSpace};

/// Largest accepted relative residual `‖e^{L·Ts} − M‖₁ / ‖M‖₁` of the logarithm.
pub const D2C_RESIDUAL_TOL: f64 = 1e-10;

/// The continuous-time system whose zero-order hold at the system's sample time is `sys`.
///
/// The ZOH block matrix `M = [[A_d, B_d], [0, I]] = exp([[A, B], [0, 0]]·Ts)` is inverted by its
/// principal logarithm: `[[A, B], [0, 0]] = log(M)/Ts` (block upper triangular, the `log I = 0`
/// block exactly). `C` and `D` are unchanged. The principal logarithm is the continuous model whose
/// poles have `|Im s| < π/Ts`; it exists as a real matrix exactly when no eigenvalue of `A_d` lies on
/// the closed negative real axis — a pole at `z = 0` (a delay, a deadbeat mode) or at a negative
/// real `z` (a mode that alternates sign every sample, which no real continuous mode sampled by
/// ZOH produces). Those are refused naming the pole; so is a logarithm whose exponential does not
/// reproduce `M` within [`D2C_RESIDUAL_TOL`].
pub fn d2c_zoh(sys: &StateSpace) -> Result<StateSpace, LtiError> {
    let Domain::Discrete { ts } = sys.domain else {
        return Err(LtiError::WrongDomain(
            "d2c needs a discrete-time system, got a continuous one".into(),
        ));
    };
    check_system(None, sys)?;
    let (n, m) = (sys.nstates(), sys.ninputs());
    if let Some(z) = principal_log_obstacle(&sys.a)? {
        let why = if z.norm() <= LOG_EIG_TOL * norm1(&sys.a).max(1.0) {
            "at z = 0 (a delay or deadbeat mode: e^{A·Ts} is never singular)"
        } else {
            "on the negative real axis (no real continuous mode sampled by zero-order hold gives it)"
        };
        return Err(LtiError::Invalid {
            what: "A".into(),
            reason: format!(
                "pole z = {} lies {why}, so no continuous-time model has this zero-order hold \
                 (the matrix logarithm of [[A, B], [0, I]] has no real principal value)",
                fmt_complex(z)
            ),
        });
    }
    let mut big = Mat::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&sys.a);
    big.view_mut((0, n), (n, m)).copy_from(&sys.b);
    big.view_mut((n, n), (m, m)).fill_with_identity();
    let log = logm(&big)?;
    let residual = norm1(&(expm(&log)? - &big)) / norm1(&big).max(1.0);
    if residual.is_nan() || residual > D2C_RESIDUAL_TOL {
        return Err(LtiError::Numerical(format!(
            "d2c: the logarithm of [[A, B], [0, I]] reproduces it only to a relative {residual:.2e} \
             (a pole of A near the negative real axis or near z = 0)"
        )));
    }
    let a = log.view((0, 0), (n, n)) / ts;
    let b = log.view((0, n), (n, m)) / ts;
    let out = StateSpace::new(a, b, sys.c.clone(), sys.d.clone(), Domain::Continuous)?;
    // Mathematically exact; a check that the round trip holds to roundoff.
    let (ad, bd) = zoh(&out.a, &out.b, ts)?;
    let err = norm1(&(&ad - &sys.a)).max(norm1(&(&bd - &sys.b)));
    if err.is_nan() || err > 1e3 * D2C_RESIDUAL_TOL * norm1(&big).max(1.0) {
        return Err(LtiError::Numerical(format!(
            "d2c: the zero-order hold of the result differs from the model by {err:.2e}"
        )));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::{c2d, C2dMethod};

    #[test]
    fn inverts_zoh_and_refuses_negative_poles() {
        let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -0.4]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 2.0]);
        let c = Mat::from_row_slice(1, 2, &[1.0, 0.0]);
        let sys = StateSpace::ss(a.clone(), b.clone(), c, Mat::zeros(1, 1)).unwrap();
        let d = c2d(&sys, 0.1, C2dMethod::Zoh).unwrap();
        let back = d2c_zoh(&d).unwrap();
        assert!((&back.a - &a).norm() < 1e-11 && (&back.b - &b).norm() < 1e-11);
        let mut bad = d.clone();
        bad.a = Mat::from_row_slice(2, 2, &[-0.5, 0.0, 0.0, 0.9]);
        let e = d2c_zoh(&bad).unwrap_err().to_string();
        assert!(
            e.contains("z = -0.5") && e.contains("negative real axis"),
            "{e}"
        );
        bad.a = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.9]);
        let e = d2c_zoh(&bad).unwrap_err().to_string();
        assert!(e.contains("z = 0"), "{e}");
    }
}
