//! The limits of the constrained MPC step beyond the input box (docs/method.md §16): rate limits
//! on `Δu(k+i)`, output limits on the predicted controlled outputs `z(k+i)`, hard or softened by a
//! slack, and the per-step override of any of them.

use super::{InputBounds, LawError};
use serde::{Deserialize, Serialize};

/// Per-input limits on the increments `Δu(k+i) = u(k+i) − u(k+i−1)`, `i = 0…N−1` (the first
/// against `u(k−1)`): `lower_j ≤ Δu_j ≤ upper_j`. Entries may be `±∞` (that side unbounded);
/// `lower_j ≤ 0 ≤ upper_j`, so that holding the input is always allowed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RateBounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// Which side of a two-sided limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Side {
    /// `value ≥ lower`.
    Lower,
    /// `value ≤ upper`.
    Upper,
}

fn check_pairs(what: &str, lower: &[f64], upper: &[f64]) -> Result<(), LawError> {
    if lower.len() != upper.len() {
        return Err(LawError::Bounds(format!(
            "{what}: {} lower and {} upper limits: need one of each",
            lower.len(),
            upper.len()
        )));
    }
    for (i, (l, u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || u.is_nan() {
            return Err(LawError::Bounds(format!("{what} {i}: a limit is NaN")));
        }
        if *l == f64::INFINITY || *u == f64::NEG_INFINITY {
            return Err(LawError::Bounds(format!(
                "{what} {i}: lower limit {l} / upper limit {u} exclude every value"
            )));
        }
        if l >= u {
            return Err(LawError::Bounds(format!(
                "{what} {i}: the lower limit {l} must be below the upper limit {u}"
            )));
        }
    }
    Ok(())
}

impl RateBounds {
    /// Rate limits from per-input lower and upper limits (`±∞` allowed, `lower ≤ 0 ≤ upper`).
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self, LawError> {
        check_pairs("rate limit of input", &lower, &upper)?;
        for (i, (l, u)) in lower.iter().zip(&upper).enumerate() {
            if *l > 0.0 || *u < 0.0 {
                return Err(LawError::Bounds(format!(
                    "rate limit of input {i}: [{l}, {u}] must contain 0 (holding the input \
                     must be allowed)"
                )));
            }
        }
        Ok(Self { lower, upper })
    }

    /// `±limit` on each of `m` inputs.
    pub fn symmetric(m: usize, limit: f64) -> Result<Self, LawError> {
        Self::new(vec![-limit; m], vec![limit; m])
    }

    /// Number of inputs.
    pub fn ninputs(&self) -> usize {
        self.lower.len()
    }

    /// Lower limits (`≤ 0`, possibly `−∞`).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits (`≥ 0`, possibly `+∞`).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }
}

/// Limits on the predicted controlled outputs `z_j(k+i)`, `i = first_step…last_step` (1-based
/// prediction steps, `1 ≤ first_step ≤ last_step ≤ N`): `lower_j ≤ z_j(k+i) ≤ upper_j`, entries
/// `±∞` unbounded. `soft_weight_j > 0` softens both limits of output `j`: each finite side gets
/// one slack `ε ≥ 0` shared by the window (`z_j ≤ upper_j + ε`, `z_j ≥ lower_j − ε`) with the
/// penalty `w·ε + ½·w·ε²` added to the cost; `soft_weight_j = 0` keeps them hard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutputBounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
    soft_weight: Vec<f64>,
    first_step: usize,
    last_step: usize,
}

impl OutputBounds {
    /// Output limits over the window `first_step..=last_step` (0 for either: 1 and N, resolved
    /// against the horizon by [`Self::window`]); `soft_weight` empty = all hard.
    pub fn new(
        lower: Vec<f64>,
        upper: Vec<f64>,
        soft_weight: Vec<f64>,
        first_step: usize,
        last_step: usize,
    ) -> Result<Self, LawError> {
        check_pairs("limit of controlled output", &lower, &upper)?;
        let soft_weight = if soft_weight.is_empty() {
            vec![0.0; lower.len()]
        } else {
            soft_weight
        };
        if soft_weight.len() != lower.len() {
            return Err(LawError::Bounds(format!(
                "{} soft weights for {} controlled outputs",
                soft_weight.len(),
                lower.len()
            )));
        }
        if let Some((j, w)) = soft_weight
            .iter()
            .enumerate()
            .find(|(_, w)| !(w.is_finite() && **w >= 0.0))
        {
            return Err(LawError::Bounds(format!(
                "soft weight of controlled output {j} must be finite and ≥ 0, got {w}"
            )));
        }
        if first_step != 0 && last_step != 0 && first_step > last_step {
            return Err(LawError::Bounds(format!(
                "output limit window: first_step {first_step} is after last_step {last_step}"
            )));
        }
        Ok(Self {
            lower,
            upper,
            soft_weight,
            first_step,
            last_step,
        })
    }

    /// Number of controlled outputs.
    pub fn noutputs(&self) -> usize {
        self.lower.len()
    }

    /// Lower limits (possibly `−∞`).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits (possibly `+∞`).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Soft weights (0 = hard).
    pub fn soft_weight(&self) -> &[f64] {
        &self.soft_weight
    }

    /// The window as given (0 = default).
    pub fn steps(&self) -> (usize, usize) {
        (self.first_step, self.last_step)
    }

    /// The window `(first, last)` for horizon `n` (1-based, inclusive); an error if it does not
    /// fit in `1..=n`.
    pub fn window(&self, n: usize) -> Result<(usize, usize), LawError> {
        let first = if self.first_step == 0 {
            1
        } else {
            self.first_step
        };
        let last = if self.last_step == 0 {
            n
        } else {
            self.last_step
        };
        if last > n || first > last {
            return Err(LawError::Bounds(format!(
                "output limit window {first}..={last} does not fit the prediction steps 1..={n}"
            )));
        }
        Ok((first, last))
    }

    /// The softened sides: `(output, side, weight)` for every soft output and finite limit, in
    /// output order, upper before lower (one slack variable each).
    pub fn slacks(&self) -> Vec<(usize, Side, f64)> {
        let mut out = Vec::new();
        for j in 0..self.noutputs() {
            let w = self.soft_weight[j];
            if w > 0.0 {
                if self.upper[j].is_finite() {
                    out.push((j, Side::Upper, w));
                }
                if self.lower[j].is_finite() {
                    out.push((j, Side::Lower, w));
                }
            }
        }
        out
    }
}

/// All limits of the constrained step: the hard input box, and optional rate and output limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Hard input bounds at every step of the horizon.
    pub input: InputBounds,
    /// Hard rate limits, if any.
    pub rate: Option<RateBounds>,
    /// Output limits (hard or soft), if any.
    pub output: Option<OutputBounds>,
}

impl Limits {
    /// Only the input box.
    pub fn inputs(input: InputBounds) -> Self {
        Self {
            input,
            rate: None,
            output: None,
        }
    }

    /// Whether there are rate or output limits (rows beyond the input box).
    pub fn has_rows(&self) -> bool {
        self.rate.is_some() || self.output.is_some()
    }
}

/// A per-step override of the limits: each given part replaces the tuned one for one step. An
/// override may change every value (and the output window) of a limit the controller was tuned
/// with, but not add a kind of limit the controller was tuned without, nor turn a hard output
/// limit soft or a soft one hard (those change the QP's structure).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LimitsOverride {
    /// Input bounds for this step.
    pub input: Option<InputBounds>,
    /// Rate limits for this step.
    pub rate: Option<RateBounds>,
    /// Output limits for this step.
    pub output: Option<OutputBounds>,
}

impl LimitsOverride {
    /// Whether nothing is overridden.
    pub fn is_empty(&self) -> bool {
        self.input.is_none() && self.rate.is_none() && self.output.is_none()
    }

    /// The limits of one step: `tuned` with the given parts replaced, checked against its
    /// structure (error messages name `bounds.input`, `bounds.rate`, `bounds.output`).
    pub fn apply(&self, tuned: &Limits) -> Result<Limits, (&'static str, String)> {
        let mut out = tuned.clone();
        if let Some(b) = &self.input {
            if b.ninputs() != tuned.input.ninputs() {
                return Err((
                    "bounds.input",
                    format!(
                        "{} inputs given, the controller has {}",
                        b.ninputs(),
                        tuned.input.ninputs()
                    ),
                ));
            }
            out.input = b.clone();
        }
        if let Some(r) = &self.rate {
            let Some(t) = &tuned.rate else {
                return Err((
                    "bounds.rate",
                    "the controller was tuned without rate limits; tune with \
                     spec.rate_bounds (±inf where none is wanted) to change them per step"
                        .into(),
                ));
            };
            if r.ninputs() != t.ninputs() {
                return Err((
                    "bounds.rate",
                    format!(
                        "{} inputs given, the controller has {}",
                        r.ninputs(),
                        t.ninputs()
                    ),
                ));
            }
            out.rate = Some(r.clone());
        }
        if let Some(o) = &self.output {
            let Some(t) = &tuned.output else {
                return Err((
                    "bounds.output",
                    "the controller was tuned without output limits; tune with \
                     spec.output_bounds (±inf where none is wanted) to change them per step"
                        .into(),
                ));
            };
            if o.noutputs() != t.noutputs() {
                return Err((
                    "bounds.output",
                    format!(
                        "{} controlled outputs given, the controller has {}",
                        o.noutputs(),
                        t.noutputs()
                    ),
                ));
            }
            let pattern = |b: &OutputBounds| -> Vec<(usize, Side)> {
                b.slacks().into_iter().map(|(j, s, _)| (j, s)).collect()
            };
            if pattern(o) != pattern(t) {
                return Err((
                    "bounds.output",
                    "the soft limits (soft_weight > 0 with a finite limit) must be those the \
                     controller was tuned with: softening changes the QP's variables"
                        .into(),
                ));
            }
            out.output = Some(o.clone());
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_bounds_must_allow_holding() {
        assert!(RateBounds::new(vec![-0.1], vec![0.2]).is_ok());
        assert!(RateBounds::new(vec![f64::NEG_INFINITY], vec![0.2]).is_ok());
        assert!(RateBounds::new(vec![0.1], vec![0.2]).is_err());
        assert!(RateBounds::new(vec![-0.1], vec![f64::NAN]).is_err());
        assert!(RateBounds::new(vec![-0.1, 0.0], vec![0.2]).is_err());
    }

    #[test]
    fn output_window_and_slacks() {
        let b = OutputBounds::new(
            vec![f64::NEG_INFINITY, -1.0],
            vec![2.0, 1.0],
            vec![5.0, 0.0],
            0,
            0,
        )
        .expect("valid");
        assert_eq!(b.window(10).expect("fits"), (1, 10));
        assert_eq!(b.slacks(), vec![(0, Side::Upper, 5.0)]);
        let w = OutputBounds::new(vec![0.0], vec![1.0], vec![], 3, 12).expect("valid");
        assert!(w.window(10).is_err());
        assert!(OutputBounds::new(vec![0.0], vec![1.0], vec![-1.0], 0, 0).is_err());
    }

    #[test]
    fn override_keeps_structure() {
        let tuned = Limits {
            input: InputBounds::unit(1),
            rate: None,
            output: Some(OutputBounds::new(vec![-1.0], vec![1.0], vec![1.0], 0, 0).expect("valid")),
        };
        let rate = LimitsOverride {
            rate: Some(RateBounds::symmetric(1, 0.1).expect("valid")),
            ..Default::default()
        };
        assert_eq!(rate.apply(&tuned).expect_err("no rate").0, "bounds.rate");
        let hard = LimitsOverride {
            output: Some(OutputBounds::new(vec![-2.0], vec![2.0], vec![], 0, 0).expect("v")),
            ..Default::default()
        };
        assert_eq!(hard.apply(&tuned).expect_err("pattern").0, "bounds.output");
        let soft = LimitsOverride {
            output: Some(OutputBounds::new(vec![-2.0], vec![2.0], vec![9.0], 2, 4).expect("v")),
            ..Default::default()
        };
        let l = soft.apply(&tuned).expect("same pattern");
        assert_eq!(l.output.expect("output").upper(), &[2.0]);
    }
}
