//! Set-point references of the studies: third-order (jerk-limited) point-to-point profiles after
//! Lambrechts, Boerlage & Steinbuch, "Trajectory planning and feedforward design for
//! electromechanical motion systems", Control Engineering Practice 13 (2005), through a list of
//! waypoints with a dwell at each; steps; a given series; and the `N`-sample preview the tracking
//! MPC takes (docs/method.md §4).

use serde::{Deserialize, Serialize};

/// Largest number of samples a reference may have (a guard against absurd durations).
pub const MAX_SAMPLES: usize = 2_000_000;

use crate::error::FieldError;

/// A malformed reference request: the field (path as in the study request, e.g.
/// `reference.waypoints.points[2][1]`) and why.
pub type ReferenceError = FieldError;

fn positive(field: &str, v: f64) -> Result<(), ReferenceError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ReferenceError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

/// Limits of a third-order point-to-point motion (all > 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotionLimits {
    /// Velocity limit v̂.
    pub velocity: f64,
    /// Acceleration limit â.
    pub acceleration: f64,
    /// Jerk limit ĵ.
    pub jerk: f64,
}

impl MotionLimits {
    fn validate(&self, field: &str) -> Result<(), ReferenceError> {
        positive(&format!("{field}.velocity"), self.velocity)?;
        positive(&format!("{field}.acceleration"), self.acceleration)?;
        positive(&format!("{field}.jerk"), self.jerk)
    }
}

/// One state of a 1-D profile at a time instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProfilePoint {
    /// Position s.
    pub s: f64,
    /// Velocity ṡ.
    pub v: f64,
    /// Acceleration s̈.
    pub a: f64,
    /// Jerk (piecewise constant).
    pub j: f64,
}

/// The symmetric third-order point-to-point profile of Lambrechts et al. (2005): seven
/// phases of constant jerk `+ĵ, 0, −ĵ, 0, −ĵ, 0, +ĵ` with durations `t_j, t_a, t_j, t_v, t_j, t_a,
/// t_j`; total time `4 t_j + 2 t_a + t_v`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JerkProfile {
    /// Distance travelled (≥ 0).
    pub distance: f64,
    /// Jerk level used.
    pub jerk: f64,
    /// Duration of each constant-jerk phase.
    pub t_j: f64,
    /// Duration of each constant-acceleration phase.
    pub t_a: f64,
    /// Duration of the constant-velocity phase.
    pub t_v: f64,
}

impl JerkProfile {
    /// Plan the time-optimal symmetric profile over `distance` within `limits`: the full 7-phase
    /// solution when v̂ and â are reached, and the degenerate cases (â not reached because of v̂ or
    /// of the distance; v̂ not reached) of Lambrechts et al. (2005).
    pub fn plan(distance: f64, limits: &MotionLimits) -> Result<Self, ReferenceError> {
        non_negative("distance", distance)?;
        limits.validate("limits")?;
        let (v, a, j) = (limits.velocity, limits.acceleration, limits.jerk);
        if distance == 0.0 {
            return Ok(Self {
                distance,
                jerk: j,
                t_j: 0.0,
                t_a: 0.0,
                t_v: 0.0,
            });
        }
        // Jerk phase: â reached after â/ĵ, unless v̂ is reached first (v̂ ĵ < â²).
        let v_first = v * j < a * a;
        let mut t_j = if v_first { (v / j).sqrt() } else { a / j };
        // Distance of the jerk phases alone: 2 ĵ t_j³.
        if distance <= 2.0 * j * t_j.powi(3) {
            t_j = (distance / (2.0 * j)).cbrt();
            return Ok(Self {
                distance,
                jerk: j,
                t_j,
                t_a: 0.0,
                t_v: 0.0,
            });
        }
        let a_peak = j * t_j;
        // Constant-acceleration phase until v̂: v̂ = a_peak (t_j + t_a).
        let mut t_a = if v_first {
            0.0
        } else {
            (v / a_peak - t_j).max(0.0)
        };
        // Distance of acceleration + deceleration: a_peak (t_j + t_a)(2 t_j + t_a).
        let d_acc = a_peak * (t_j + t_a) * (2.0 * t_j + t_a);
        let t_v = if distance <= d_acc {
            // v̂ not reached: t_a² + 3 t_j t_a + 2 t_j² − L/a_peak = 0.
            t_a = 0.5 * (-3.0 * t_j + (t_j * t_j + 4.0 * distance / a_peak).sqrt());
            0.0
        } else {
            (distance - d_acc) / (a_peak * (t_j + t_a))
        };
        Ok(Self {
            distance,
            jerk: j,
            t_j,
            t_a: t_a.max(0.0),
            t_v,
        })
    }

    /// Total duration `4 t_j + 2 t_a + t_v`.
    pub fn duration(&self) -> f64 {
        4.0 * self.t_j + 2.0 * self.t_a + self.t_v
    }

    /// Position, velocity, acceleration and jerk at `t` (exact cubic pieces; `s = 0` before the
    /// start and `s = distance` at rest after the end).
    pub fn eval(&self, t: f64) -> ProfilePoint {
        if t <= 0.0 || self.distance == 0.0 {
            return ProfilePoint::default();
        }
        if t >= self.duration() {
            return ProfilePoint {
                s: self.distance,
                ..ProfilePoint::default()
            };
        }
        let j = self.jerk;
        let phases = [
            (self.t_j, j),
            (self.t_a, 0.0),
            (self.t_j, -j),
            (self.t_v, 0.0),
            (self.t_j, -j),
            (self.t_a, 0.0),
            (self.t_j, j),
        ];
        let (mut s, mut v, mut a) = (0.0, 0.0, 0.0);
        let mut rest = t;
        for (dur, jk) in phases {
            let tau = rest.min(dur);
            let s1 = s + v * tau + a * tau * tau / 2.0 + jk * tau.powi(3) / 6.0;
            let v1 = v + a * tau + jk * tau * tau / 2.0;
            let a1 = a + jk * tau;
            if rest <= dur {
                return ProfilePoint {
                    s: s1.min(self.distance),
                    v: v1,
                    a: a1,
                    j: jk,
                };
            }
            (s, v, a) = (s1, v1, a1);
            rest -= dur;
        }
        ProfilePoint {
            s: self.distance,
            ..ProfilePoint::default()
        }
    }
}

/// One planned segment of a waypoint path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathSegment {
    /// When the motion starts, s.
    pub start_time: f64,
    /// Start waypoint.
    pub from: Vec<f64>,
    /// End waypoint.
    pub to: Vec<f64>,
    /// The profile of the path length along the segment.
    pub profile: JerkProfile,
}

/// A point of a multi-axis path: each vector has one value per axis.
#[derive(Debug, Clone, PartialEq)]
pub struct PathSample {
    /// Position.
    pub position: Vec<f64>,
    /// Velocity.
    pub velocity: Vec<f64>,
    /// Acceleration.
    pub acceleration: Vec<f64>,
    /// Jerk.
    pub jerk: Vec<f64>,
}

/// Straight segments between waypoints, all axes moving together: the path length along each
/// segment follows a [`JerkProfile`] and is projected on the axes, so the limits hold along the path
/// (and therefore on each axis). The path dwells `dwell` seconds at every waypoint, the first and
/// the last included: `dwell` at P0, motion P0→P1, `dwell` at P1, …, `dwell` at the last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointPath {
    /// The waypoints.
    pub points: Vec<Vec<f64>>,
    /// The limits along the path.
    pub limits: MotionLimits,
    /// The dwell at each waypoint, s.
    pub dwell: f64,
    /// The planned segments.
    pub segments: Vec<PathSegment>,
}

impl WaypointPath {
    /// Plan the path (field names under `field`, e.g. `reference.waypoints`).
    pub fn plan(
        points: &[Vec<f64>],
        limits: &MotionLimits,
        dwell: f64,
        field: &str,
    ) -> Result<Self, ReferenceError> {
        let Some(first) = points.first() else {
            return Err(FieldError::new(
                format!("{field}.points"),
                "at least one waypoint is needed",
            ));
        };
        let dim = first.len();
        if dim == 0 {
            return Err(FieldError::new(
                format!("{field}.points[0]"),
                "a waypoint needs at least one coordinate",
            ));
        }
        for (i, p) in points.iter().enumerate() {
            if p.len() != dim {
                return Err(FieldError::new(
                    format!("{field}.points[{i}]"),
                    format!("has {} coordinates, the first waypoint has {dim}", p.len()),
                ));
            }
            if let Some(c) = p.iter().position(|v| !v.is_finite()) {
                return Err(FieldError::new(
                    format!("{field}.points[{i}][{c}]"),
                    format!("must be finite, got {}", p[c]),
                ));
            }
        }
        limits.validate(&format!("{field}.limits"))?;
        non_negative(&format!("{field}.dwell"), dwell)?;
        let mut t = dwell;
        let mut segments = Vec::with_capacity(points.len().saturating_sub(1));
        for w in points.windows(2) {
            let length = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| (b - a) * (b - a))
                .sum::<f64>()
                .sqrt();
            if !length.is_finite() {
                return Err(FieldError::new(
                    format!("{field}.points"),
                    "the distance between two waypoints overflows",
                ));
            }
            let profile = JerkProfile::plan(length, limits)?;
            segments.push(PathSegment {
                start_time: t,
                from: w[0].clone(),
                to: w[1].clone(),
                profile,
            });
            t += profile.duration() + dwell;
        }
        Ok(Self {
            points: points.to_vec(),
            limits: *limits,
            dwell,
            segments,
        })
    }

    /// Total duration, s: the dwells plus the motions.
    pub fn duration(&self) -> f64 {
        match self.segments.last() {
            Some(s) => s.start_time + s.profile.duration() + self.dwell,
            None => self.dwell,
        }
    }

    /// Axis dimension.
    pub fn dim(&self) -> usize {
        self.points.first().map_or(0, Vec::len)
    }

    /// The path at time `t` (held at the first waypoint before 0 and at the last after the end).
    pub fn eval(&self, t: f64) -> PathSample {
        let dim = self.dim();
        let zero = vec![0.0; dim];
        let mut out = PathSample {
            position: self.points.first().cloned().unwrap_or_default(),
            velocity: zero.clone(),
            acceleration: zero.clone(),
            jerk: zero,
        };
        // The last segment that has started.
        let Some(seg) = self.segments.iter().rev().find(|s| t >= s.start_time) else {
            return out;
        };
        let q = seg.profile.eval(t - seg.start_time);
        let length = seg.profile.distance;
        for i in 0..dim {
            let delta = seg.to[i] - seg.from[i];
            if length > 0.0 && q.s >= length {
                out.position[i] = seg.to[i];
                continue;
            }
            let dir = if length > 0.0 { delta / length } else { 0.0 };
            out.position[i] = seg.from[i] + dir * q.s;
            out.velocity[i] = dir * q.v;
            out.acceleration[i] = dir * q.a;
            out.jerk[i] = dir * q.j;
        }
        out
    }
}

/// A step change of the set-point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepChange {
    /// When, s (≥ 0); the new value holds from the first sample at or after it.
    pub time: f64,
    /// The new set-point, one value per controlled output.
    pub value: Vec<f64>,
}

/// How a study's reference is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ReferenceSpec {
    /// Jerk-limited point-to-point motions through waypoints with a dwell at each.
    Waypoints {
        /// The waypoints, one value per controlled output each.
        points: Vec<Vec<f64>>,
        /// Limits along the path.
        limits: MotionLimits,
        /// Dwell at each waypoint (first and last included), s.
        dwell: f64,
    },
    /// Piecewise-constant set-points.
    Steps {
        /// The set-point from t = 0.
        initial: Vec<f64>,
        /// The changes (any order; sorted by time).
        steps: Vec<StepChange>,
        /// Total duration, s.
        duration: f64,
    },
    /// A given series, one row per sample at the controller's Ts.
    Series {
        /// `values[k]` = r(k·Ts).
        values: Vec<Vec<f64>>,
    },
}

/// A sampled reference `r(k·Ts)`, `k = 0..len`, held at its last value beyond the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// Sample time, s.
    pub ts: f64,
    /// `values[k]` = r(k·Ts), p values each.
    pub values: Vec<Vec<f64>>,
}

fn sample_count(duration: f64, ts: f64, field: &str) -> Result<usize, ReferenceError> {
    let k = (duration / ts + 1e-9).floor();
    if !k.is_finite() || k + 1.0 > MAX_SAMPLES as f64 {
        return Err(FieldError::new(
            field,
            format!(
                "{duration} s at Ts = {ts} s is more than {MAX_SAMPLES} samples; shorten the study"
            ),
        ));
    }
    Ok(k as usize + 1)
}

impl Reference {
    /// Build the reference of `spec` sampled at `ts` (field names under `reference`).
    pub fn build(spec: &ReferenceSpec, ts: f64) -> Result<Self, ReferenceError> {
        positive("sample_time", ts)?;
        let values = match spec {
            ReferenceSpec::Waypoints {
                points,
                limits,
                dwell,
            } => {
                let path = WaypointPath::plan(points, limits, *dwell, "reference.waypoints")?;
                let k = sample_count(path.duration(), ts, "reference.waypoints")?;
                (0..k).map(|i| path.eval(i as f64 * ts).position).collect()
            }
            ReferenceSpec::Steps {
                initial,
                steps,
                duration,
            } => {
                let p = initial.len();
                if p == 0 {
                    return Err(FieldError::new(
                        "reference.steps.initial",
                        "needs one value per controlled output",
                    ));
                }
                if let Some(i) = initial.iter().position(|v| !v.is_finite()) {
                    return Err(FieldError::new(
                        format!("reference.steps.initial[{i}]"),
                        "must be finite",
                    ));
                }
                positive("reference.steps.duration", *duration)?;
                for (i, s) in steps.iter().enumerate() {
                    non_negative(&format!("reference.steps.steps[{i}].time"), s.time)?;
                    if s.value.len() != p {
                        return Err(FieldError::new(
                            format!("reference.steps.steps[{i}].value"),
                            format!(
                                "has {} values, the initial set-point has {p}",
                                s.value.len()
                            ),
                        ));
                    }
                    if let Some(c) = s.value.iter().position(|v| !v.is_finite()) {
                        return Err(FieldError::new(
                            format!("reference.steps.steps[{i}].value[{c}]"),
                            "must be finite",
                        ));
                    }
                }
                let mut sorted: Vec<&StepChange> = steps.iter().collect();
                sorted.sort_by(|a, b| a.time.total_cmp(&b.time));
                let k = sample_count(*duration, ts, "reference.steps.duration")?;
                let mut cur = initial.clone();
                let mut next = 0;
                (0..k)
                    .map(|i| {
                        let t = i as f64 * ts;
                        while next < sorted.len() && sorted[next].time <= t + 1e-9 * ts {
                            cur.clone_from(&sorted[next].value);
                            next += 1;
                        }
                        cur.clone()
                    })
                    .collect()
            }
            ReferenceSpec::Series { values } => {
                let Some(first) = values.first() else {
                    return Err(FieldError::new(
                        "reference.series.values",
                        "needs at least one row",
                    ));
                };
                let p = first.len();
                if p == 0 {
                    return Err(FieldError::new(
                        "reference.series.values[0]",
                        "needs one value per controlled output",
                    ));
                }
                if values.len() > MAX_SAMPLES {
                    return Err(FieldError::new(
                        "reference.series.values",
                        format!("more than {MAX_SAMPLES} rows"),
                    ));
                }
                for (k, row) in values.iter().enumerate() {
                    if row.len() != p {
                        return Err(FieldError::new(
                            format!("reference.series.values[{k}]"),
                            format!("has {} values, row 0 has {p}", row.len()),
                        ));
                    }
                    if let Some(c) = row.iter().position(|v| !v.is_finite()) {
                        return Err(FieldError::new(
                            format!("reference.series.values[{k}][{c}]"),
                            "must be finite",
                        ));
                    }
                }
                values.clone()
            }
        };
        Ok(Self { ts, values })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when there are no samples (never for a built reference).
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Number of controlled outputs p.
    pub fn dim(&self) -> usize {
        self.values.first().map_or(0, Vec::len)
    }

    /// Duration `(len − 1)·Ts`, s.
    pub fn duration(&self) -> f64 {
        self.len().saturating_sub(1) as f64 * self.ts
    }

    /// `r(k)`, held at the last sample beyond the end.
    pub fn at(&self, k: usize) -> &[f64] {
        match self.values.get(k).or(self.values.last()) {
            Some(v) => v,
            None => &[],
        }
    }

    /// The `N`-sample preview `r(k+1), …, r(k+N)` flattened row by row into `out` (`N·p` values,
    /// the tracking MPC's layout), held at the last sample beyond the end.
    pub fn preview_into(&self, k: usize, n: usize, out: &mut Vec<f64>) {
        out.clear();
        for i in 1..=n {
            out.extend_from_slice(self.at(k + i));
        }
    }

    /// As [`preview_into`](Self::preview_into), allocating.
    pub fn preview(&self, k: usize, n: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(n * self.dim());
        self.preview_into(k, n, &mut out);
        out
    }
}

/// The quadrotor references of docs/quadrotor.md (illustrative stand-ins): the square
/// (0,0) → (2,0) → (2,2) → (0,2) → (0,0) with v 0.5 m/s, a 0.5 m/s², j 1 m/s³ and a 2 s dwell, or
/// the `aggressive` variant (waypoints ×2, v 1.5, a 1.5, j 3) in which the ±1 input bounds bind.
pub fn quadrotor_reference(aggressive: bool) -> ReferenceSpec {
    let (scale, limits) = if aggressive {
        (
            2.0,
            MotionLimits {
                velocity: 1.5,
                acceleration: 1.5,
                jerk: 3.0,
            },
        )
    } else {
        (
            1.0,
            MotionLimits {
                velocity: 0.5,
                acceleration: 0.5,
                jerk: 1.0,
            },
        )
    };
    let square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]];
    ReferenceSpec::Waypoints {
        points: square
            .iter()
            .map(|p| p.iter().map(|c| c * scale).collect())
            .collect(),
        limits,
        dwell: 2.0,
    }
}
