//! The JSON form of a spec's rate and output limits (the controller store hashes and keeps it):
//! an unbounded side is `null` (JSON has no ±∞), and a spec without them has no key at all, so
//! the ids of the specs stored before the limits existed are unchanged.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::mpc::{OutputBounds, RateBounds};

/// `None` for ±∞ (an unbounded side), the value otherwise.
fn side(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().map(|x| x.is_finite().then_some(*x)).collect()
}

/// `None` as `fill` (−∞ for a lower limit, +∞ for an upper one).
fn unside(v: Vec<Option<f64>>, fill: f64) -> Vec<f64> {
    v.into_iter().map(|x| x.unwrap_or(fill)).collect()
}

#[derive(Serialize, Deserialize)]
struct RateJson {
    lower: Vec<Option<f64>>,
    upper: Vec<Option<f64>>,
}

#[derive(Serialize, Deserialize)]
struct OutputJson {
    lower: Vec<Option<f64>>,
    upper: Vec<Option<f64>>,
    soft_weight: Vec<f64>,
    first_step: usize,
    last_step: usize,
}

/// `TuningSpec::rate_bounds` (use with `#[serde(with = "...")]`).
pub mod rate {
    use super::*;

    /// Write the limits with `null` for an unbounded side.
    pub fn serialize<S: Serializer>(v: &Option<RateBounds>, s: S) -> Result<S::Ok, S::Error> {
        v.as_ref()
            .map(|r| RateJson {
                lower: side(r.lower()),
                upper: side(r.upper()),
            })
            .serialize(s)
    }

    /// Read the limits (`null` = unbounded) through [`RateBounds::new`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<RateBounds>, D::Error> {
        Option::<RateJson>::deserialize(d)?
            .map(|j| {
                RateBounds::new(
                    unside(j.lower, f64::NEG_INFINITY),
                    unside(j.upper, f64::INFINITY),
                )
                .map_err(serde::de::Error::custom)
            })
            .transpose()
    }
}

/// `TuningSpec::output_bounds` (use with `#[serde(with = "...")]`).
pub mod output {
    use super::*;

    /// Write the limits with `null` for an unbounded side.
    pub fn serialize<S: Serializer>(v: &Option<OutputBounds>, s: S) -> Result<S::Ok, S::Error> {
        v.as_ref()
            .map(|o| {
                let (first_step, last_step) = o.steps();
                OutputJson {
                    lower: side(o.lower()),
                    upper: side(o.upper()),
                    soft_weight: o.soft_weight().to_vec(),
                    first_step,
                    last_step,
                }
            })
            .serialize(s)
    }

    /// Read the limits (`null` = unbounded) through [`OutputBounds::new`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<OutputBounds>, D::Error> {
        Option::<OutputJson>::deserialize(d)?
            .map(|j| {
                OutputBounds::new(
                    unside(j.lower, f64::NEG_INFINITY),
                    unside(j.upper, f64::INFINITY),
                    j.soft_weight,
                    j.first_step,
                    j.last_step,
                )
                .map_err(serde::de::Error::custom)
            })
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Spec {
        #[serde(default, skip_serializing_if = "Option::is_none", with = "rate")]
        rate: Option<RateBounds>,
        #[serde(default, skip_serializing_if = "Option::is_none", with = "output")]
        output: Option<OutputBounds>,
    }

    #[test]
    fn infinite_sides_round_trip_through_json() {
        let inf = f64::INFINITY;
        let spec = Spec {
            rate: Some(RateBounds::new(vec![-inf, -0.25], vec![0.5, inf]).expect("valid")),
            output: Some(
                OutputBounds::new(vec![-inf, -1.5], vec![2.0, inf], vec![10.0, 0.0], 2, 7)
                    .expect("valid"),
            ),
        };
        let json = serde_json::to_string(&spec).expect("serialises");
        assert!(json.contains("\"lower\":[null,-0.25]"), "{json}");
        assert_eq!(serde_json::from_str::<Spec>(&json).expect("reads"), spec);
        let none = Spec {
            rate: None,
            output: None,
        };
        assert_eq!(serde_json::to_string(&none).expect("serialises"), "{}");
        assert_eq!(serde_json::from_str::<Spec>("{}").expect("reads"), none);
        // a stored limit that breaks the rules is refused on reading
        let bad = r#"{"rate":{"lower":[0.5],"upper":[1.0]}}"#;
        assert!(serde_json::from_str::<Spec>(bad).is_err());
    }
}
