//! The one error of a malformed field, shared by every domain module that validates input: the
//! field's path (as in the API) and why. Transports map it to their own "invalid argument".

/// Largest magnitude of a model entry, bound or scalar the method accepts (docs/method.md §1):
/// beyond it products of two entries overflow and the decompositions lose all accuracy, so such
/// values are refused up front rather than met as an overflow deep in the numerics. Positive
/// scalars (sample time, bandwidths, gains) must also be at least its reciprocal.
pub const MAX_MAGNITUDE: f64 = 1e150;

/// A malformed field: its path (e.g. `spec.horizon`, `truth.gain_factor[1]`) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// Field path, e.g. `spec.sample_time` or `reference.waypoints.points[2][1]`.
    pub field: String,
    /// Why the value is refused.
    pub reason: String,
}

impl FieldError {
    /// The field `field` is malformed because of `reason`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same error with the field path inside `path`: `within("spec")` turns `horizon` into
    /// `spec.horizon` (an empty `path` leaves the field as it is).
    pub fn within(self, path: &str) -> Self {
        let field = match (path.is_empty(), self.field.is_empty()) {
            (true, _) => self.field,
            (false, true) => path.to_string(),
            (false, false) => format!("{path}.{}", self.field),
        };
        Self {
            field,
            reason: self.reason,
        }
    }
}

/// The rule for the input weight `R = ρ I` (docs/method.md §4): ρ finite, `>= 0` and at most `1e150`. The error
/// names the field `rho`; callers place it with [`FieldError::within`].
pub fn check_rho(rho: f64) -> Result<(), FieldError> {
    if !(rho.is_finite() && rho >= 0.0) {
        Err(FieldError::new(
            "rho",
            format!("must be finite and >= 0, got {rho}"),
        ))
    } else if rho > MAX_MAGNITUDE {
        Err(FieldError::new(
            "rho",
            format!("must be at most {:e}, got {rho:e}", MAX_MAGNITUDE),
        ))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_and_paths() {
        let e = FieldError::new("horizon", "N must be at least 1");
        assert_eq!(e.to_string(), "horizon: N must be at least 1");
        assert_eq!(e.clone().within("spec").field, "spec.horizon");
        assert_eq!(e.clone().within("").field, "horizon");
        assert_eq!(FieldError::new("", "r").within("spec").field, "spec");
    }

    #[test]
    fn rho_rule() {
        assert!(check_rho(0.0).is_ok());
        assert!(check_rho(2.5).is_ok());
        for bad in [-1e-12, f64::NAN, f64::INFINITY] {
            let e = check_rho(bad).expect_err("refused");
            assert_eq!(e.field, "rho");
            assert_eq!(e.reason, format!("must be finite and >= 0, got {bad}"));
        }
    }
}
