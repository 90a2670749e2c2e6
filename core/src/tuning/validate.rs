//! Semantic checks of a plant and spec before any numerics; errors name the field as the API does.

use super::types::{ObserverSpec, Plant, TuningSpec, WeightPreset};
use super::TuningError;
use crate::lti::Mat;

fn invalid(field: &str, reason: impl Into<String>) -> TuningError {
    TuningError::Invalid {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn finite(field: &str, m: &Mat) -> Result<(), TuningError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(invalid(field, "contains NaN or Inf"))
    }
}

fn shape(field: &str, m: &Mat, rows: usize, cols: usize) -> Result<(), TuningError> {
    if m.shape() == (rows, cols) {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be {rows}x{cols}, got {}x{}", m.nrows(), m.ncols()),
        ))
    }
}

/// Check shapes, finiteness and ranges of a plant and spec (docs/method.md §1; API.md field names).
pub fn validate(plant: &Plant, spec: &TuningSpec) -> Result<(), TuningError> {
    let (n, m) = (plant.a.nrows(), plant.b.ncols());
    if n == 0 {
        return Err(invalid(
            "plant.model.a",
            "the plant needs at least one state",
        ));
    }
    shape("plant.model.a", &plant.a, n, n)?;
    if m == 0 {
        return Err(invalid(
            "plant.model.b",
            "the plant needs at least one input",
        ));
    }
    shape("plant.model.b", &plant.b, n, m)?;
    let l = plant.c_meas.nrows();
    if l == 0 {
        return Err(invalid(
            "plant.measured_output",
            "at least one measured output is needed",
        ));
    }
    shape("plant.measured_output", &plant.c_meas, l, n)?;
    let p = plant.c_control.nrows();
    if p == 0 {
        return Err(invalid(
            "plant.controlled_output",
            "at least one controlled output is needed",
        ));
    }
    shape("plant.controlled_output", &plant.c_control, p, n)?;
    finite("plant.model.a", &plant.a)?;
    finite("plant.model.b", &plant.b)?;
    finite("plant.measured_output", &plant.c_meas)?;
    finite("plant.controlled_output", &plant.c_control)?;
    if !plant.input_gain.is_empty() && plant.input_gain.len() != m {
        return Err(invalid(
            "plant.input_gain",
            format!(
                "one table per input: expected {m}, got {}",
                plant.input_gain.len()
            ),
        ));
    }
    for (i, t) in plant.input_gain.iter().enumerate() {
        let f = format!("plant.input_gain[{i}]");
        if t.abs_input.is_empty() || t.abs_input.len() != t.relative_gain.len() {
            return Err(invalid(
                &f,
                "abs_input and relative_gain must be non-empty and of equal length",
            ));
        }
        if t.abs_input
            .iter()
            .chain(&t.relative_gain)
            .any(|v| !v.is_finite())
        {
            return Err(invalid(&f, "contains NaN or Inf"));
        }
        if t.abs_input[0] != 0.0 {
            return Err(invalid(&format!("{f}.abs_input"), "must start at 0"));
        }
        if t.abs_input.windows(2).any(|w| w[1] <= w[0]) {
            return Err(invalid(
                &format!("{f}.abs_input"),
                "must be strictly increasing",
            ));
        }
        if t.relative_gain.iter().any(|&g| g <= 0.0) {
            return Err(invalid(&format!("{f}.relative_gain"), "gains must be > 0"));
        }
    }
    if !(spec.sample_time.is_finite() && spec.sample_time > 0.0) {
        return Err(invalid(
            "spec.sample_time",
            format!("must be finite and > 0 seconds, got {}", spec.sample_time),
        ));
    }
    if spec.horizon == 0 {
        return Err(invalid("spec.horizon", "N must be at least 1"));
    }
    if !(spec.rho.is_finite() && spec.rho >= 0.0) {
        return Err(invalid(
            "spec.rho",
            format!("must be finite and >= 0, got {}", spec.rho),
        ));
    }
    let b = &spec.bounds;
    if b.lower.len() != m || b.upper.len() != m {
        return Err(invalid(
            "spec.bounds",
            format!(
                "one lower and one upper bound per input: expected {m} each, got {} and {}",
                b.lower.len(),
                b.upper.len()
            ),
        ));
    }
    for i in 0..m {
        let (lo, hi) = (b.lower[i], b.upper[i]);
        if lo.is_nan() || hi.is_nan() {
            return Err(invalid(&format!("spec.bounds[{i}]"), "NaN bound"));
        }
        if lo > hi {
            return Err(invalid(
                &format!("spec.bounds[{i}]"),
                format!("lower bound {lo} exceeds upper bound {hi}"),
            ));
        }
    }
    match &spec.observer {
        ObserverSpec::LoopShaping {
            bandwidth,
            preset,
            integral_bandwidth,
            gamma_factor,
            w1,
            ..
        } => {
            let f = "spec.observer.loop_shaping";
            if !(bandwidth.is_finite() && *bandwidth > 0.0) {
                return Err(invalid(
                    &format!("{f}.bandwidth"),
                    format!("ω_B must be finite and > 0 rad/s, got {bandwidth}"),
                ));
            }
            let nyquist = std::f64::consts::PI / spec.sample_time;
            if *bandwidth >= nyquist {
                return Err(invalid(
                    &format!("{f}.bandwidth"),
                    format!("ω_B = {bandwidth} rad/s is at or above the Nyquist frequency {nyquist:.4} rad/s"),
                ));
            }
            if !(integral_bandwidth.is_finite() && *integral_bandwidth > 0.0) {
                return Err(invalid(
                    &format!("{f}.integral_bandwidth"),
                    format!("ω_I must be finite and > 0, got {integral_bandwidth}"),
                ));
            }
            if !(gamma_factor.is_finite() && *gamma_factor > 1.0) {
                return Err(invalid(
                    &format!("{f}.gamma_factor"),
                    format!("must be > 1, got {gamma_factor}"),
                ));
            }
            if *preset == WeightPreset::Custom && w1.is_none() {
                return Err(invalid(&format!("{f}.w1"), "the custom preset needs W1"));
            }
        }
        ObserverSpec::Kalman {
            process_noise,
            measurement_noise,
            ..
        } => {
            let f = "spec.observer.kalman";
            for (name, mat) in [
                ("process_noise", process_noise),
                ("measurement_noise", measurement_noise),
            ] {
                if let Some(q) = mat {
                    if q.nrows() != q.ncols() {
                        return Err(invalid(
                            &format!("{f}.{name}"),
                            format!("must be square, got {}x{}", q.nrows(), q.ncols()),
                        ));
                    }
                    finite(&format!("{f}.{name}"), q)?;
                    let asym = (q - q.transpose()).amax();
                    if asym > 1e-9 * q.amax().max(1.0) {
                        return Err(invalid(&format!("{f}.{name}"), "must be symmetric"));
                    }
                }
            }
        }
    }
    Ok(())
}
