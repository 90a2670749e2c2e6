//! Semantic checks of a plant and spec before any numerics; errors name the field as the API does.

use super::types::{ObserverSpec, Plant, TuningSpec, WeightPreset};
use crate::error::{check_rho, FieldError, MAX_MAGNITUDE};
use crate::lti::Mat;
use crate::mpc::{InputBounds, OutputBounds, RateBounds};

/// Every entry of `m` finite and within ±[`MAX_MAGNITUDE`]; the error names the field and entry.
pub(crate) fn finite(field: &str, m: &Mat) -> Result<(), FieldError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(FieldError::new(field, "contains NaN or Inf"));
    }
    match m.iter().position(|v| v.abs() > MAX_MAGNITUDE) {
        None => Ok(()),
        Some(k) => Err(FieldError::new(
            field,
            format!(
                "entry ({}, {}) = {:e} is beyond ±{MAX_MAGNITUDE:e}, which the numerics cannot handle: \
                 rescale the model's units",
                k % m.nrows(),
                k / m.nrows(),
                m.as_slice()[k]
            ),
        )),
    }
}

/// A positive scalar within [1/[`MAX_MAGNITUDE`], [`MAX_MAGNITUDE`]].
fn moderate(field: &str, what: &str, v: f64) -> Result<(), FieldError> {
    if (1.0 / MAX_MAGNITUDE..=MAX_MAGNITUDE).contains(&v) {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "{what} = {v:e} is outside [{:e}, {MAX_MAGNITUDE:e}]",
                1.0 / MAX_MAGNITUDE
            ),
        ))
    }
}

fn shape(field: &str, m: &Mat, rows: usize, cols: usize) -> Result<(), FieldError> {
    if m.shape() == (rows, cols) {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be {rows}x{cols}, got {}x{}", m.nrows(), m.ncols()),
        ))
    }
}

/// The rule for input bounds (docs/method.md §4): one finite pair per input, lower below upper;
/// errors name `field` / `field[i]`.
fn check_bounds(
    field: &str,
    lower: &[f64],
    upper: &[f64],
    ninputs: usize,
) -> Result<(), FieldError> {
    if lower.len() != ninputs || upper.len() != ninputs {
        return Err(FieldError::new(
            field,
            format!(
                "one lower and one upper bound per input: expected {ninputs} each, got {} and {}",
                lower.len(),
                upper.len()
            ),
        ));
    }
    let base = field;
    for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        let field = format!("{base}[{i}]");
        if lo.is_nan() || hi.is_nan() {
            return Err(FieldError::new(field, "NaN bound"));
        }
        if lo > hi {
            return Err(FieldError::new(
                field,
                format!("lower bound {lo} exceeds upper bound {hi}"),
            ));
        }
        if !lo.is_finite() || !hi.is_finite() {
            return Err(FieldError::new(
                field,
                format!("limits must be finite, got [{lo}, {hi}]"),
            ));
        }
        if lo.abs().max(hi.abs()) > MAX_MAGNITUDE {
            return Err(FieldError::new(
                field,
                format!("limits must be within ±{MAX_MAGNITUDE:e}, got [{lo:e}, {hi:e}]"),
            ));
        }
        if lo >= hi {
            return Err(FieldError::new(
                field,
                format!("the lower limit {lo} must be below the upper limit {hi}"),
            ));
        }
    }
    Ok(())
}

/// The input bounds of a spec for a plant with `ninputs` inputs, checked by the same rule as
/// [`validate`]; errors name `bounds` / `bounds[i]` (place them with [`FieldError::within`]).
pub fn input_bounds(
    lower: Vec<f64>,
    upper: Vec<f64>,
    ninputs: usize,
) -> Result<InputBounds, FieldError> {
    input_bounds_at("bounds", lower, upper, ninputs)
}

/// [`input_bounds`] with the errors naming `field` / `field[i]` (e.g. `bounds.input` of a step).
pub fn input_bounds_at(
    field: &str,
    lower: Vec<f64>,
    upper: Vec<f64>,
    ninputs: usize,
) -> Result<InputBounds, FieldError> {
    check_bounds(field, &lower, &upper, ninputs)?;
    InputBounds::new(lower, upper).map_err(|e| FieldError::new(field, e.to_string()))
}

/// A limit the numerics take: not NaN, and `±∞` or finite within ±[`MAX_MAGNITUDE`].
fn check_limit(field: &str, lo: f64, hi: f64) -> Result<(), FieldError> {
    if lo.is_nan() || hi.is_nan() {
        return Err(FieldError::new(field, "NaN limit"));
    }
    let huge = |v: f64| v.is_finite() && v.abs() > MAX_MAGNITUDE;
    if huge(lo) || huge(hi) {
        return Err(FieldError::new(
            field,
            format!("limits must be ±inf or within ±{MAX_MAGNITUDE:e}, got [{lo:e}, {hi:e}]"),
        ));
    }
    Ok(())
}

/// One lower and one upper limit per item: `n` each.
fn check_lengths(
    field: &str,
    what: &str,
    lower: &[f64],
    upper: &[f64],
    n: usize,
) -> Result<(), FieldError> {
    if lower.len() == n && upper.len() == n {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "one lower and one upper limit per {what}: expected {n} each, got {} and {}",
                lower.len(),
                upper.len()
            ),
        ))
    }
}

/// The rule for rate limits (docs/method.md §14): one pair per input, not NaN, `±∞` or within
/// ±[`MAX_MAGNITUDE`], `lower ≤ 0 ≤ upper`, `lower < upper`; errors name `field` / `field[i]`.
fn check_rate(field: &str, lower: &[f64], upper: &[f64], ninputs: usize) -> Result<(), FieldError> {
    check_lengths(field, "input", lower, upper, ninputs)?;
    for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        let f = format!("{field}[{i}]");
        check_limit(&f, lo, hi)?;
        if lo > 0.0 || hi < 0.0 {
            return Err(FieldError::new(
                f,
                format!(
                    "[{lo}, {hi}] must contain 0 (lower ≤ 0 ≤ upper: holding the input must be                      allowed)"
                ),
            ));
        }
        if lo >= hi {
            return Err(FieldError::new(
                f,
                format!("the lower limit {lo} must be below the upper limit {hi}"),
            ));
        }
    }
    Ok(())
}

/// Rate limits for a plant with `ninputs` inputs, checked by the same rule as [`validate`];
/// errors name `field` / `field[i]` (e.g. `spec.rate_bounds[1]`).
pub fn rate_bounds(
    field: &str,
    lower: Vec<f64>,
    upper: Vec<f64>,
    ninputs: usize,
) -> Result<RateBounds, FieldError> {
    check_rate(field, &lower, &upper, ninputs)?;
    RateBounds::new(lower, upper).map_err(|e| FieldError::new(field, e.to_string()))
}

/// The rule for output limits (docs/method.md §14): one pair per controlled output (not NaN,
/// `±∞` or within ±[`MAX_MAGNITUDE`], lower below upper), soft weights none or one per output
/// (finite, `≥ 0`, at most [`MAX_MAGNITUDE`]), the window `first..=last` (0 = 1 and N) within
/// `1..=horizon`; errors name `field`, `field[j]`, `field.soft_weight[j]`,
/// `field.first_step`, `field.last_step`.
fn check_output(
    field: &str,
    lower: &[f64],
    upper: &[f64],
    soft_weight: &[f64],
    (first_step, last_step): (usize, usize),
    noutputs: usize,
    horizon: usize,
) -> Result<(), FieldError> {
    check_lengths(field, "controlled output", lower, upper, noutputs)?;
    for (j, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        let f = format!("{field}[{j}]");
        check_limit(&f, lo, hi)?;
        if lo == f64::INFINITY || hi == f64::NEG_INFINITY {
            return Err(FieldError::new(
                f,
                format!("[{lo}, {hi}] excludes every value"),
            ));
        }
        if lo >= hi {
            return Err(FieldError::new(
                f,
                format!("the lower limit {lo} must be below the upper limit {hi}"),
            ));
        }
    }
    if !soft_weight.is_empty() && soft_weight.len() != noutputs {
        return Err(FieldError::new(
            format!("{field}.soft_weight"),
            format!(
                "one weight per controlled output or none (all hard): expected {noutputs}, got {}",
                soft_weight.len()
            ),
        ));
    }
    for (j, &w) in soft_weight.iter().enumerate() {
        if !(w.is_finite() && (0.0..=MAX_MAGNITUDE).contains(&w)) {
            return Err(FieldError::new(
                format!("{field}.soft_weight[{j}]"),
                format!("must be finite, ≥ 0 (0 = hard) and at most {MAX_MAGNITUDE:e}, got {w}"),
            ));
        }
    }
    let first = if first_step == 0 { 1 } else { first_step };
    let last = if last_step == 0 { horizon } else { last_step };
    if last > horizon {
        return Err(FieldError::new(
            format!("{field}.last_step"),
            format!("{last} is beyond the horizon N = {horizon}"),
        ));
    }
    if first > last {
        return Err(FieldError::new(
            format!("{field}.first_step"),
            format!(
                "{first} is after the last step {last} (prediction steps 1..={horizon}, 0 = the                  default 1 and N)"
            ),
        ));
    }
    Ok(())
}

/// Output limits for a plant with `noutputs` controlled outputs and horizon `horizon`, checked by
/// the same rule as [`validate`]; `window` is `(first_step, last_step)`, 0 = 1 and N; errors name
/// `field`, `field[j]`, `field.soft_weight[j]`, `field.first_step`, `field.last_step`.
pub fn output_bounds(
    field: &str,
    lower: Vec<f64>,
    upper: Vec<f64>,
    soft_weight: Vec<f64>,
    window: (usize, usize),
    noutputs: usize,
    horizon: usize,
) -> Result<OutputBounds, FieldError> {
    check_output(
        field,
        &lower,
        &upper,
        &soft_weight,
        window,
        noutputs,
        horizon,
    )?;
    OutputBounds::new(lower, upper, soft_weight, window.0, window.1)
        .map_err(|e| FieldError::new(field, e.to_string()))
}

/// Check shapes, finiteness and ranges of a plant and spec (docs/method.md §1; API.md field names).
pub fn validate(plant: &Plant, spec: &TuningSpec) -> Result<(), FieldError> {
    let (n, m) = (plant.a.nrows(), plant.b.ncols());
    if n == 0 {
        return Err(FieldError::new(
            "plant.model.a",
            "the plant needs at least one state",
        ));
    }
    shape("plant.model.a", &plant.a, n, n)?;
    if m == 0 {
        return Err(FieldError::new(
            "plant.model.b",
            "the plant needs at least one input",
        ));
    }
    shape("plant.model.b", &plant.b, n, m)?;
    let l = plant.c_meas.nrows();
    if l == 0 {
        return Err(FieldError::new(
            "plant.measured_output",
            "at least one measured output is needed",
        ));
    }
    shape("plant.measured_output", &plant.c_meas, l, n)?;
    let p = plant.c_control.nrows();
    if p == 0 {
        return Err(FieldError::new(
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
        return Err(FieldError::new(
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
            return Err(FieldError::new(
                &f,
                "abs_input and relative_gain must be non-empty and of equal length",
            ));
        }
        if t.abs_input
            .iter()
            .chain(&t.relative_gain)
            .any(|v| !v.is_finite())
        {
            return Err(FieldError::new(&f, "contains NaN or Inf"));
        }
        if t.abs_input.iter().any(|v| v.abs() > MAX_MAGNITUDE) {
            return Err(FieldError::new(
                format!("{f}.abs_input"),
                format!("breakpoints must be within {MAX_MAGNITUDE:e}"),
            ));
        }
        for g in &t.relative_gain {
            moderate(&format!("{f}.relative_gain"), "a gain", *g)?;
        }
        if t.abs_input[0] != 0.0 {
            return Err(FieldError::new(format!("{f}.abs_input"), "must start at 0"));
        }
        if t.abs_input.windows(2).any(|w| w[1] <= w[0]) {
            return Err(FieldError::new(
                format!("{f}.abs_input"),
                "must be strictly increasing",
            ));
        }
        if t.relative_gain.iter().any(|&g| g <= 0.0) {
            return Err(FieldError::new(
                format!("{f}.relative_gain"),
                "gains must be > 0",
            ));
        }
    }
    if !(spec.sample_time.is_finite() && spec.sample_time > 0.0) {
        return Err(FieldError::new(
            "spec.sample_time",
            format!("must be finite and > 0 seconds, got {}", spec.sample_time),
        ));
    }
    moderate("spec.sample_time", "Ts", spec.sample_time)?;
    if spec.horizon == 0 {
        return Err(FieldError::new("spec.horizon", "N must be at least 1"));
    }
    check_rho(spec.rho).map_err(|e| e.within("spec"))?;
    let b = &spec.bounds;
    check_bounds("spec.bounds", b.lower(), b.upper(), m)?;
    if let Some(r) = &spec.rate_bounds {
        check_rate("spec.rate_bounds", r.lower(), r.upper(), m)?;
    }
    if let Some(o) = &spec.output_bounds {
        check_output(
            "spec.output_bounds",
            o.lower(),
            o.upper(),
            o.soft_weight(),
            o.steps(),
            p,
            spec.horizon,
        )?;
    }
    match &spec.observer {
        ObserverSpec::LoopShaping {
            bandwidth,
            preset,
            integral_bandwidth,
            gamma_factor,
            w1,
            input_weight,
            ..
        } => {
            let f = "spec.observer.loop_shaping";
            if !(bandwidth.is_finite() && *bandwidth > 0.0) {
                return Err(FieldError::new(
                    format!("{f}.bandwidth"),
                    format!("ω_B must be finite and > 0 rad/s, got {bandwidth}"),
                ));
            }
            moderate(&format!("{f}.bandwidth"), "ω_B", *bandwidth)?;
            let nyquist = std::f64::consts::PI / spec.sample_time;
            if *bandwidth >= nyquist {
                return Err(FieldError::new(
                    format!("{f}.bandwidth"),
                    format!("ω_B = {bandwidth} rad/s is at or above the Nyquist frequency {nyquist:.4} rad/s"),
                ));
            }
            if !(integral_bandwidth.is_finite() && *integral_bandwidth > 0.0) {
                return Err(FieldError::new(
                    format!("{f}.integral_bandwidth"),
                    format!("ω_I must be finite and > 0, got {integral_bandwidth}"),
                ));
            }
            moderate(
                &format!("{f}.integral_bandwidth"),
                "ω_I",
                *integral_bandwidth,
            )?;
            if !(gamma_factor.is_finite() && *gamma_factor > 1.0) {
                return Err(FieldError::new(
                    format!("{f}.gamma_factor"),
                    format!("must be > 1, got {gamma_factor}"),
                ));
            }
            moderate(&format!("{f}.gamma_factor"), "the factor", *gamma_factor)?;
            if *preset == WeightPreset::Custom {
                match (w1, input_weight) {
                    (None, None) => {
                        return Err(FieldError::new(
                            format!("{f}.w1"),
                            "the custom preset needs W1 (w1, n×l on state injections) or the \
                             plant-side weight (input_weight, m×l, applied as Bn·W)",
                        ))
                    }
                    (Some(_), Some(_)) => {
                        return Err(FieldError::new(
                            format!("{f}.input_weight"),
                            "give exactly one of w1 (n×l, on state injections) and input_weight \
                             (m×l, applied as Bn·W), not both",
                        ))
                    }
                    _ => {}
                }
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
                        return Err(FieldError::new(
                            format!("{f}.{name}"),
                            format!("must be square, got {}x{}", q.nrows(), q.ncols()),
                        ));
                    }
                    finite(&format!("{f}.{name}"), q)?;
                    let asym = (q - q.transpose()).amax();
                    if asym > 1e-9 * q.amax().max(1.0) {
                        return Err(FieldError::new(format!("{f}.{name}"), "must be symmetric"));
                    }
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{input_bounds, output_bounds, rate_bounds};

    #[test]
    fn validate_refuses_limits_that_do_not_fit_the_plant_or_horizon() {
        use crate::mpc::{OutputBounds, RateBounds};
        let plant = crate::quadrotor::plant();
        let mut spec = crate::quadrotor::spec(crate::tuning::WeightPreset::Inverse);
        spec.rate_bounds = Some(RateBounds::symmetric(3, 0.1).expect("valid"));
        let e = super::validate(&plant, &spec).expect_err("3 rate limits for 2 inputs");
        assert_eq!(e.field, "spec.rate_bounds", "{e}");
        spec.rate_bounds = Some(RateBounds::symmetric(2, 0.1).expect("valid"));
        let late = spec.horizon + 1;
        spec.output_bounds =
            Some(OutputBounds::new(vec![-1.0; 2], vec![1.0; 2], vec![], 0, late).expect("valid"));
        let e = super::validate(&plant, &spec).expect_err("window beyond N");
        assert_eq!(e.field, "spec.output_bounds.last_step", "{e}");
        spec.output_bounds =
            Some(OutputBounds::new(vec![-1.0; 2], vec![1.0; 2], vec![], 0, 0).expect("valid"));
        super::validate(&plant, &spec).expect("fits");
    }

    #[test]
    fn rate_and_output_limits_name_the_field() {
        let inf = f64::INFINITY;
        let f = "spec.rate_bounds";
        let r = rate_bounds(f, vec![-inf, -0.5], vec![0.5, inf], 2).expect("valid");
        assert_eq!(r.upper(), &[0.5, inf]);
        let rate = |lo: Vec<f64>, hi: Vec<f64>| rate_bounds(f, lo, hi, 2).expect_err("refused");
        assert_eq!(rate(vec![-1.0], vec![1.0, 1.0]).field, f);
        assert_eq!(
            rate(vec![-1.0, f64::NAN], vec![1.0, 1.0]).field,
            "spec.rate_bounds[1]"
        );
        let e = rate(vec![0.1, -1.0], vec![1.0, 1.0]);
        assert_eq!(e.field, "spec.rate_bounds[0]");
        assert!(e.reason.contains("must contain 0"), "{e}");
        let e = rate(vec![-1e151, -1.0], vec![1.0, 1.0]);
        assert!(e.reason.contains("±inf or within ±1e150"), "{e}");
        assert_eq!(
            rate(vec![0.0, -1.0], vec![0.0, 1.0]).field,
            "spec.rate_bounds[0]"
        );

        let f = "spec.output_bounds";
        let out = |lo: Vec<f64>, hi: Vec<f64>, w: Vec<f64>, win: (usize, usize)| {
            output_bounds(f, lo, hi, w, win, 2, 10)
        };
        let o = out(vec![-inf, 0.0], vec![1.0, inf], vec![], (0, 0)).expect("valid");
        assert_eq!(
            (o.soft_weight(), o.window(10).expect("fits")),
            (&[0.0, 0.0][..], (1, 10))
        );
        let field = |lo, hi, w, win| out(lo, hi, w, win).expect_err("refused").field;
        assert_eq!(field(vec![0.0; 3], vec![1.0; 3], vec![], (0, 0)), f);
        assert_eq!(
            field(vec![0.0, 2.0], vec![1.0, 1.0], vec![], (0, 0)),
            "spec.output_bounds[1]"
        );
        assert_eq!(
            field(vec![0.0, inf], vec![1.0, inf], vec![], (0, 0)),
            "spec.output_bounds[1]"
        );
        assert_eq!(
            field(vec![0.0; 2], vec![1.0; 2], vec![1.0], (0, 0)),
            "spec.output_bounds.soft_weight"
        );
        assert_eq!(
            field(vec![0.0; 2], vec![1.0; 2], vec![1.0, -1.0], (0, 0)),
            "spec.output_bounds.soft_weight[1]"
        );
        assert_eq!(
            field(vec![0.0; 2], vec![1.0; 2], vec![], (2, 11)),
            "spec.output_bounds.last_step"
        );
        assert_eq!(
            field(vec![0.0; 2], vec![1.0; 2], vec![], (11, 0)),
            "spec.output_bounds.first_step"
        );
        assert_eq!(
            field(vec![0.0; 2], vec![1.0; 2], vec![], (5, 4)),
            "spec.output_bounds.first_step"
        );
    }

    #[test]
    fn input_bounds_name_the_field() {
        let b = input_bounds(vec![-1.0, 0.0], vec![1.0, 0.5], 2).expect("valid");
        assert_eq!((b.lower(), b.upper()), (&[-1.0, 0.0][..], &[1.0, 0.5][..]));
        let msg = |lo: Vec<f64>, hi: Vec<f64>| {
            input_bounds(lo, hi, 2)
                .expect_err("refused")
                .within("spec")
                .to_string()
        };
        assert_eq!(
            msg(vec![-1.0], vec![1.0, 1.0]),
            "spec.bounds: one lower and one upper bound per input: expected 2 each, got 1 and 2"
        );
        assert_eq!(
            msg(vec![-1.0, f64::NAN], vec![1.0, 1.0]),
            "spec.bounds[1]: NaN bound"
        );
        assert_eq!(
            msg(vec![2.0, -1.0], vec![1.0, 1.0]),
            "spec.bounds[0]: lower bound 2 exceeds upper bound 1"
        );
        assert_eq!(
            msg(vec![-1.0, f64::NEG_INFINITY], vec![1.0, 1.0]),
            "spec.bounds[1]: limits must be finite, got [-inf, 1]"
        );
        assert_eq!(
            msg(vec![-1.0, 0.5], vec![1.0, 0.5]),
            "spec.bounds[1]: the lower limit 0.5 must be below the upper limit 0.5"
        );
    }
}
