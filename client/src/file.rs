//! The plant/spec files of `ltrmpc tune` (TOML or JSON): readable names for the `TuneRequest`.
//!
//! The plant is one of: `[plant]` with `a`, `b`, `c` (and `d`) — continuous state space;
//! `[plant.transfer_matrix]` with `numerators[i][j]` and `denominators[i][j]`, the coefficients of
//! entry (i, j) of G(s), highest power first; `[plant.discrete]` with `a`, `b`, `c` (`d`) and
//! `sample_time`. `measured_output`, `controlled_output` and `input_gain` stay in `[plant]`.
//! Examples: `examples/quadrotor.toml`, `examples/transfer_function.toml`; the rules:
//! docs/method.md §1.1.

use ltrmpc_proto::v1 as pb;
use serde::{Deserialize, Serialize};

/// A dense matrix as rows.
pub type Rows = Vec<Vec<f64>>;

/// File errors.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// Reading failed.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Parsing failed.
    #[error("{path}: {reason}")]
    Parse {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

/// A plant and spec file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneFile {
    /// The plant.
    pub plant: PlantFile,
    /// The spec.
    pub spec: SpecFile,
}

/// `[plant]`: the model as continuous state space (`a`, `b`, `c`, `d`), or as
/// `[plant.transfer_matrix]`, or as `[plant.discrete]` — exactly one of the three.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantFile {
    /// An (continuous state space).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<Rows>,
    /// Bn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<Rows>,
    /// Cn (optional when measured_output is given).
    #[serde(default)]
    pub c: Option<Rows>,
    /// Dn (absent = 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d: Option<Rows>,
    /// G(s) instead of `a`, `b`, `c`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transfer_matrix: Option<TransferFile>,
    /// A discrete-time model instead of `a`, `b`, `c`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discrete: Option<DiscreteFile>,
    /// C_meas.
    #[serde(default)]
    pub measured_output: Option<Rows>,
    /// C_control.
    #[serde(default)]
    pub controlled_output: Option<Rows>,
    /// Scheduled input gains.
    #[serde(default)]
    pub input_gain: Vec<GainFile>,
}

/// `[plant.transfer_matrix]`: `numerators[i][j]` and `denominators[i][j]` are the coefficients
/// of entry (i, j), highest power of s first.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferFile {
    /// Numerator polynomials, one row of entries per output.
    pub numerators: Vec<Vec<Vec<f64>>>,
    /// Denominator polynomials, in the same layout.
    pub denominators: Vec<Vec<Vec<f64>>>,
}

/// `[plant.discrete]`: `x(k+1) = A x(k) + B u(k)`, `y = C x (+ D u)`, sampled every
/// `sample_time` seconds.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscreteFile {
    /// A.
    pub a: Rows,
    /// B.
    pub b: Rows,
    /// C (optional when measured_output is given).
    #[serde(default)]
    pub c: Option<Rows>,
    /// D (absent = 0).
    #[serde(default)]
    pub d: Option<Rows>,
    /// Sample time of the model, s.
    pub sample_time: f64,
}

impl TransferFile {
    /// The proto message (entries row-major); ragged layouts are an error naming the field.
    pub fn to_proto(&self) -> Result<pb::TransferMatrix, String> {
        let rows = self.numerators.len();
        let cols = self.numerators.first().map_or(0, |r| r.len());
        for (name, list) in [
            ("numerators", &self.numerators),
            ("denominators", &self.denominators),
        ] {
            if list.len() != rows || list.iter().any(|r| r.len() != cols) {
                return Err(format!(
                    "plant.transfer_matrix.{name}: must be {rows} rows of {cols} entries \
                     (the layout of numerators)"
                ));
            }
        }
        let polys = |l: &Vec<Vec<Vec<f64>>>| {
            l.iter()
                .flatten()
                .map(|c| pb::Polynomial {
                    coefficients: c.clone(),
                })
                .collect()
        };
        Ok(pb::TransferMatrix {
            rows: rows as u32,
            cols: cols as u32,
            numerators: polys(&self.numerators),
            denominators: polys(&self.denominators),
        })
    }
}

/// `[[plant.input_gain]]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainFile {
    /// |u| breakpoints.
    pub abs_input: Vec<f64>,
    /// k(|u|)/k(0).
    pub relative_gain: Vec<f64>,
}

/// `[spec]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// Ts, s.
    pub sample_time: f64,
    /// N.
    pub horizon: u32,
    /// ρ.
    pub rho: f64,
    /// `tracking` (default) or `regulator`.
    #[serde(default)]
    pub formulation: Option<String>,
    /// `filtered` (default) or `predicted`.
    #[serde(default)]
    pub estimate: Option<String>,
    /// `zoh` (default), `tustin`, `tustin_prewarp`.
    #[serde(default)]
    pub discretization: Option<String>,
    /// The observer.
    pub observer: ObserverFile,
    /// Input bounds (default ±1).
    #[serde(default)]
    pub bounds: Option<BoundsFile>,
    /// Rate limits on Δu (absent = none).
    #[serde(default)]
    pub rate_bounds: Option<RateBoundsFile>,
    /// Limits on the predicted controlled outputs (absent = none).
    #[serde(default)]
    pub output_bounds: Option<OutputBoundsFile>,
}

/// `[spec.observer]`: exactly one of the tables.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverFile {
    /// Loop shaping.
    #[serde(default)]
    pub loop_shaping: Option<LoopShapingFile>,
    /// Kalman baseline.
    #[serde(default)]
    pub kalman: Option<KalmanFile>,
}

/// `[spec.observer.loop_shaping]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopShapingFile {
    /// ω_B, rad/s.
    pub bandwidth: f64,
    /// `inverse` (default), `input_disturbance`, `static`, `custom`.
    #[serde(default)]
    pub preset: Option<String>,
    /// ω_I.
    #[serde(default)]
    pub integral_bandwidth: Option<f64>,
    /// γ factor.
    #[serde(default)]
    pub gamma_factor: Option<f64>,
}

/// `[spec.observer.kalman]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KalmanFile {
    /// `none` (default), `output_integrators`, `input_integrators`.
    #[serde(default)]
    pub disturbance: Option<String>,
    /// Process noise covariance.
    #[serde(default)]
    pub process_noise: Option<Rows>,
    /// Measurement noise covariance.
    #[serde(default)]
    pub measurement_noise: Option<Rows>,
}

/// `[spec.bounds]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsFile {
    /// Lower bounds.
    pub lower: Vec<f64>,
    /// Upper bounds.
    pub upper: Vec<f64>,
}

/// `[spec.rate_bounds]`: per input, `lower ≤ Δu ≤ upper` per sample. An entry `null` (JSON) or
/// `-inf`/`inf` (TOML), or a list left out, is unbounded.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateBoundsFile {
    /// Lower limits (≤ 0), one per input.
    #[serde(default)]
    pub lower: Vec<Option<f64>>,
    /// Upper limits (≥ 0), one per input.
    #[serde(default)]
    pub upper: Vec<Option<f64>>,
}

/// `[spec.output_bounds]`: per controlled output, `lower ≤ z(k+i) ≤ upper` for `i` in
/// `first_step..=last_step`. Unbounded entries as in [`RateBoundsFile`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputBoundsFile {
    /// Lower limits, one per controlled output.
    #[serde(default)]
    pub lower: Vec<Option<f64>>,
    /// Upper limits, one per controlled output.
    #[serde(default)]
    pub upper: Vec<Option<f64>>,
    /// Soft weights, one per controlled output (0 = hard; absent = all hard).
    #[serde(default)]
    pub soft_weight: Vec<f64>,
    /// First prediction step limited, 1-based (absent or 0 = 1).
    #[serde(default)]
    pub first_step: u32,
    /// Last prediction step limited, 1-based (absent or 0 = N).
    #[serde(default)]
    pub last_step: u32,
}

/// Lower and upper limit lists of a file as proto lists: `None` is `−∞` resp. `+∞`, and a list
/// left out while the other is given is unbounded on that side.
fn limit_lists(lower: &[Option<f64>], upper: &[Option<f64>]) -> (Vec<f64>, Vec<f64>) {
    let side = |v: &[Option<f64>], fill: f64, n: usize| -> Vec<f64> {
        if v.is_empty() {
            vec![fill; n]
        } else {
            v.iter().map(|x| x.unwrap_or(fill)).collect()
        }
    };
    let n = lower.len().max(upper.len());
    (
        side(lower, f64::NEG_INFINITY, n),
        side(upper, f64::INFINITY, n),
    )
}

impl RateBoundsFile {
    /// The proto message.
    pub fn to_proto(&self) -> pb::InputRateBounds {
        let (lower, upper) = limit_lists(&self.lower, &self.upper);
        pb::InputRateBounds { lower, upper }
    }
}

impl OutputBoundsFile {
    /// The proto message.
    pub fn to_proto(&self) -> pb::OutputBounds {
        let (lower, upper) = limit_lists(&self.lower, &self.upper);
        pb::OutputBounds {
            lower,
            upper,
            soft_weight: self.soft_weight.clone(),
            first_step: self.first_step,
            last_step: self.last_step,
        }
    }
}

/// Rows as a proto matrix; ragged rows are an error naming the field.
pub fn matrix(field: &str, rows: &Rows) -> Result<pb::Matrix, String> {
    let r = rows.len();
    let c = rows.first().map_or(0, |x| x.len());
    if rows.iter().any(|x| x.len() != c) {
        return Err(format!("{field}: rows of unequal length"));
    }
    Ok(pb::Matrix {
        rows: r as u32,
        cols: c as u32,
        data: rows.iter().flatten().copied().collect(),
    })
}

fn opt_matrix(field: &str, rows: &Option<Rows>) -> Result<Option<pb::Matrix>, String> {
    rows.as_ref().map(|r| matrix(field, r)).transpose()
}

fn choice<T: Copy>(
    field: &str,
    v: &Option<String>,
    options: &[(&str, T)],
    default: T,
) -> Result<T, String> {
    match v {
        None => Ok(default),
        Some(s) => options
            .iter()
            .find(|(name, _)| name == s)
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
                format!("{field}: unknown value {s:?} (one of {})", names.join(", "))
            }),
    }
}

impl TuneFile {
    /// Read a TOML (`.toml`) or JSON file.
    pub fn read(path: &str) -> Result<Self, FileError> {
        let text = std::fs::read_to_string(path).map_err(|source| FileError::Read {
            path: path.to_string(),
            source,
        })?;
        let parsed = if path.ends_with(".json") {
            serde_json::from_str(&text).map_err(|e| e.to_string())
        } else {
            toml::from_str(&text).map_err(|e| e.to_string())
        };
        parsed.map_err(|reason| FileError::Parse {
            path: path.to_string(),
            reason,
        })
    }

    /// The `TuneRequest` this file describes.
    pub fn to_request(&self) -> Result<pb::TuneRequest, String> {
        let p = &self.plant;
        // The service checks that exactly one form is given.
        let model = if p.a.is_some() || p.b.is_some() || p.d.is_some() {
            Some(pb::StateSpace {
                a: opt_matrix("plant.a", &p.a)?,
                b: opt_matrix("plant.b", &p.b)?,
                c: opt_matrix("plant.c", &p.c)?,
                d: opt_matrix("plant.d", &p.d)?,
            })
        } else {
            None
        };
        let discrete = match &p.discrete {
            Some(d) => Some(pb::DiscreteStateSpace {
                model: Some(pb::StateSpace {
                    a: Some(matrix("plant.discrete.a", &d.a)?),
                    b: Some(matrix("plant.discrete.b", &d.b)?),
                    c: opt_matrix("plant.discrete.c", &d.c)?,
                    d: opt_matrix("plant.discrete.d", &d.d)?,
                }),
                sample_time: d.sample_time,
            }),
            None => None,
        };
        let plant = pb::Plant {
            model,
            measured_output: opt_matrix("plant.measured_output", &p.measured_output)?,
            controlled_output: opt_matrix("plant.controlled_output", &p.controlled_output)?,
            input_gain: p
                .input_gain
                .iter()
                .map(|g| pb::InputGainTable {
                    abs_input: g.abs_input.clone(),
                    relative_gain: g.relative_gain.clone(),
                })
                .collect(),
            transfer_matrix: p
                .transfer_matrix
                .as_ref()
                .map(TransferFile::to_proto)
                .transpose()?,
            discrete,
        };
        let s = &self.spec;
        let design = match (&s.observer.loop_shaping, &s.observer.kalman) {
            (Some(ls), None) => pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                bandwidth: ls.bandwidth,
                preset: choice(
                    "spec.observer.loop_shaping.preset",
                    &ls.preset,
                    &[
                        ("inverse", pb::WeightPreset::Inverse),
                        ("input_disturbance", pb::WeightPreset::InputDisturbance),
                        ("static", pb::WeightPreset::Static),
                        ("custom", pb::WeightPreset::Custom),
                    ],
                    pb::WeightPreset::Inverse,
                )? as i32,
                integral_bandwidth: ls.integral_bandwidth.unwrap_or(0.0),
                gamma_factor: ls.gamma_factor.unwrap_or(0.0),
                w1: None,
                input_weight: None,
            }),
            (None, Some(k)) => pb::observer_design::Design::Kalman(pb::Kalman {
                process_noise: opt_matrix("spec.observer.kalman.process_noise", &k.process_noise)?,
                measurement_noise: opt_matrix(
                    "spec.observer.kalman.measurement_noise",
                    &k.measurement_noise,
                )?,
                disturbance: choice(
                    "spec.observer.kalman.disturbance",
                    &k.disturbance,
                    &[
                        ("none", pb::DisturbanceModel::None),
                        (
                            "output_integrators",
                            pb::DisturbanceModel::OutputIntegrators,
                        ),
                        ("input_integrators", pb::DisturbanceModel::InputIntegrators),
                    ],
                    pb::DisturbanceModel::None,
                )? as i32,
            }),
            _ => return Err("spec.observer: give exactly one of loop_shaping or kalman".into()),
        };
        let spec = pb::TuningSpec {
            sample_time: s.sample_time,
            horizon: s.horizon,
            rho: s.rho,
            observer: Some(pb::ObserverDesign {
                design: Some(design),
            }),
            discretization: choice(
                "spec.discretization",
                &s.discretization,
                &[
                    ("zoh", pb::Discretization::Zoh),
                    ("tustin", pb::Discretization::Tustin),
                    ("tustin_prewarp", pb::Discretization::TustinPrewarp),
                ],
                pb::Discretization::Zoh,
            )? as i32,
            formulation: choice(
                "spec.formulation",
                &s.formulation,
                &[
                    ("tracking", pb::Formulation::Tracking),
                    ("regulator", pb::Formulation::Regulator),
                ],
                pb::Formulation::Tracking,
            )? as i32,
            estimate: choice(
                "spec.estimate",
                &s.estimate,
                &[
                    ("filtered", pb::EstimateForm::Filtered),
                    ("predicted", pb::EstimateForm::Predicted),
                ],
                pb::EstimateForm::Filtered,
            )? as i32,
            bounds: s.bounds.as_ref().map(|b| pb::InputBounds {
                lower: b.lower.clone(),
                upper: b.upper.clone(),
            }),
            rate_bounds: s.rate_bounds.as_ref().map(RateBoundsFile::to_proto),
            output_bounds: s.output_bounds.as_ref().map(OutputBoundsFile::to_proto),
        };
        Ok(pb::TuneRequest {
            plant: Some(plant),
            spec: Some(spec),
        })
    }
}
