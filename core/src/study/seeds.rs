//! The seeds of a prediction or tracking study (docs/method.md §15): the study reruns with the true
//! plant's measurement noise drawn from each seed, and its figures are summarised over the seeds
//! (mean, 95 % t-interval, the ratio against the baseline; see [`super::stats`]).
//!
//! The report of a study over seeds is the full report of its first seed (time series, traces),
//! with a `seeds` section of the per-seed figures; with one seed there is no section, so
//! `seeds = [s]` gives exactly the single-run report of a true plant with seed `s`.

use serde::{Deserialize, Serialize};

use super::stats::SeedInterval;
use super::{invalid, StudyError};

/// Most seeds of one study.
pub const MAX_SEEDS: usize = 100;

/// The seeds to run: `seeds`, or the true plant's own seed when empty; refused when there are more
/// than [`MAX_SEEDS`] or one repeats (a repeated seed reruns the same noise and narrows the
/// interval for nothing).
pub(super) fn resolve(seeds: &[u64], own: u64) -> Result<Vec<u64>, StudyError> {
    if seeds.len() > MAX_SEEDS {
        return Err(invalid(
            "seeds",
            format!("{} seeds exceed the limit of {MAX_SEEDS}", seeds.len()),
        ));
    }
    for (i, s) in seeds.iter().enumerate() {
        if let Some(j) = seeds[..i].iter().position(|t| t == s) {
            return Err(invalid(
                format!("seeds[{i}]"),
                format!("repeats seeds[{j}] ({s}): each seed must be different"),
            ));
        }
    }
    Ok(if seeds.is_empty() {
        vec![own]
    } else {
        seeds.to_vec()
    })
}

/// `count` consecutive seeds from `first` (`first, first + 1, …`, wrapping): the seeds of a
/// request that gives a count.
pub fn consecutive_seeds(first: u64, count: usize) -> Vec<u64> {
    (0..count as u64).map(|i| first.wrapping_add(i)).collect()
}

/// One design of a prediction study over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSeeds {
    /// Design name.
    pub design: String,
    /// Position RMSE per horizon over the seeds, m (empty when the design was skipped).
    pub position_rmse: Vec<SeedInterval>,
    /// Per horizon, the baseline's position RMSE over this design's, per seed (> 1: this design
    /// predicts better), with the interval of the log-ratios; empty for the baseline itself, a
    /// skipped design, or without a baseline.
    pub advantage: Vec<SeedInterval>,
}

/// The `seeds` section of a prediction report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionSeeds {
    /// The seeds, in run order (the report's traces and series are the first's).
    pub seeds: Vec<u64>,
    /// The design the advantages are against: `kalman_nominal` when it ran, else none.
    pub baseline: Option<String>,
    /// Per design, in request order.
    pub designs: Vec<DesignSeeds>,
}

/// The baseline of the prediction advantages.
pub const PREDICTION_BASELINE: &str = "kalman_nominal";

/// One run (solver) of a tracking study over the seeds, per controlled output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSeeds {
    /// Solver name.
    pub solver: String,
    /// RMSE of each controlled output over the seeds.
    pub rmse: Vec<SeedInterval>,
    /// Largest error of each controlled output over the seeds.
    pub max_error: Vec<SeedInterval>,
    /// IAE of each controlled output over the seeds.
    pub iae: Vec<SeedInterval>,
    /// The baseline run's RMSE over this run's, per output and seed (> 1: this run tracks
    /// better), with the interval of the log-ratios; empty for the baseline itself or without one.
    pub rmse_advantage: Vec<SeedInterval>,
    /// The same for the largest error.
    pub max_error_advantage: Vec<SeedInterval>,
}

/// The `seeds` section of a tracking report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingSeeds {
    /// The seeds, in run order (the report's runs and series are the first's).
    pub seeds: Vec<u64>,
    /// The run the advantages are against (index into `runs`): the first `unconstrained_clipped`
    /// run, else the first `unconstrained_ls` run, else none.
    pub baseline: Option<usize>,
    /// Per run, in request order.
    pub runs: Vec<RunSeeds>,
}
