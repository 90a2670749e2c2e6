//! The limit metrics of a tracking run (docs/method.md §15): how far the true plant's controlled
//! outputs went beyond the controller's output limits, how far the input increments went beyond
//! its rate limits, and the slacks and active limits the controller reported, per sample.

use serde::{Deserialize, Serialize};

use crate::mpc::{OutputBounds, RateBounds};

/// A value counts as beyond a limit when it is beyond it by more than
/// `LIMIT_TOL · max(1, |limit|)` (the largest excess is reported as computed, round-off included).
pub const LIMIT_TOL: f64 = 1e-9;

/// One controlled output against the controller's output limits, sample by sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OutputLimitMetrics {
    /// Largest `max(z(k) − upper, lower − z(k), 0)` over the samples (noise-free `z` of the true
    /// plant; every sample against `[lower, upper]`, whatever the prediction window).
    pub max_violation: f64,
    /// Samples beyond a limit (by more than [`LIMIT_TOL`]).
    pub violating_samples: u64,
}

/// One input's increments `Δu(k) = u(k) − u(k−1)` (`u(−1) = 0`, the session's start) against the
/// controller's rate limits, for the commanded and for the applied input.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RateLimitMetrics {
    /// Largest `max(Δu − upper, lower − Δu, 0)` of the commanded input.
    pub max_excess_commanded: f64,
    /// Samples whose commanded increment is beyond a limit (by more than [`LIMIT_TOL`]).
    pub excess_samples_commanded: u64,
    /// Largest excess of the applied (saturated) input's increment.
    pub max_excess_applied: f64,
    /// Samples whose applied increment is beyond a limit.
    pub excess_samples_applied: u64,
}

/// The limit metrics and traces of one run; present when the controller has rate or output
/// limits.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LimitMetrics {
    /// Per controlled output; empty when the controller has no output limits.
    pub outputs: Vec<OutputLimitMetrics>,
    /// Per input; empty when the controller has no rate limits.
    pub rates: Vec<RateLimitMetrics>,
    /// Largest `slack_max` the controller reported over the run.
    pub largest_slack: f64,
    /// Mean of the reported `slack_max` over the samples.
    pub mean_slack: f64,
    /// Samples in which some `Δu(k)` was at a rate limit (`active_rate_bounds > 0`).
    pub rate_active_samples: u64,
    /// Samples in which some output row of the window was at or beyond a limit
    /// (`active_output_bounds > 0`).
    pub output_active_samples: u64,
    /// Per sample: the reported largest slack.
    pub slack_max: Vec<f64>,
    /// Per sample: the reported number of inputs at a rate limit.
    pub active_rate_bounds: Vec<u32>,
    /// Per sample: the reported number of output rows at or beyond a limit.
    pub active_output_bounds: Vec<u32>,
}

/// How far `v` is beyond `[lo, hi]` (0 inside; `±∞` sides never violated).
pub fn excess(v: f64, lo: f64, hi: f64) -> f64 {
    (v - hi).max(lo - v).max(0.0)
}

/// Whether an excess over the side it violates counts (see [`LIMIT_TOL`]).
fn counts(x: f64, v: f64, lo: f64, hi: f64) -> bool {
    let limit = if v > hi { hi } else { lo };
    x > LIMIT_TOL * limit.abs().max(1.0)
}

/// `(largest excess, samples beyond)` of a series against `[lo, hi]`.
fn series_excess(values: impl Iterator<Item = f64>, lo: f64, hi: f64) -> (f64, u64) {
    let (mut max, mut n) = (0.0_f64, 0u64);
    for v in values {
        let x = excess(v, lo, hi);
        max = max.max(x);
        if counts(x, v, lo, hi) {
            n += 1;
        }
    }
    (max, n)
}

/// The increments `u(k) − u(k−1)` of one input with `u(−1) = 0`.
fn increments(u: &[f64]) -> impl Iterator<Item = f64> + '_ {
    u.iter().scan(0.0, |prev, &v| {
        let d = v - *prev;
        *prev = v;
        Some(d)
    })
}

/// The recorded per-sample reports of the controller.
pub(super) struct LimitTraces {
    pub(super) slack_max: Vec<f64>,
    pub(super) active_rate_bounds: Vec<u32>,
    pub(super) active_output_bounds: Vec<u32>,
}

/// The metrics of one run: `z[i][k]`, `u_commanded[j][k]`, `u_applied[j][k]` per channel.
pub(super) fn limit_metrics(
    rate: Option<&RateBounds>,
    output: Option<&OutputBounds>,
    z: &[Vec<f64>],
    u_commanded: &[Vec<f64>],
    u_applied: &[Vec<f64>],
    traces: LimitTraces,
) -> LimitMetrics {
    let outputs = output.map_or_else(Vec::new, |o| {
        z.iter()
            .zip(o.lower().iter().zip(o.upper()))
            .map(|(zi, (&lo, &hi))| {
                let (max_violation, violating_samples) = series_excess(zi.iter().copied(), lo, hi);
                OutputLimitMetrics {
                    max_violation,
                    violating_samples,
                }
            })
            .collect()
    });
    let rates = rate.map_or_else(Vec::new, |r| {
        u_commanded
            .iter()
            .zip(u_applied)
            .zip(r.lower().iter().zip(r.upper()))
            .map(|((c, a), (&lo, &hi))| {
                let (max_excess_commanded, excess_samples_commanded) =
                    series_excess(increments(c), lo, hi);
                let (max_excess_applied, excess_samples_applied) =
                    series_excess(increments(a), lo, hi);
                RateLimitMetrics {
                    max_excess_commanded,
                    excess_samples_commanded,
                    max_excess_applied,
                    excess_samples_applied,
                }
            })
            .collect()
    });
    let n = traces.slack_max.len();
    let largest_slack = traces.slack_max.iter().copied().fold(0.0, f64::max);
    let mean_slack = if n == 0 {
        0.0
    } else {
        traces.slack_max.iter().sum::<f64>() / n as f64
    };
    let active = |v: &[u32]| v.iter().filter(|&&a| a > 0).count() as u64;
    LimitMetrics {
        outputs,
        rates,
        largest_slack,
        mean_slack,
        rate_active_samples: active(&traces.active_rate_bounds),
        output_active_samples: active(&traces.active_output_bounds),
        slack_max: traces.slack_max,
        active_rate_bounds: traces.active_rate_bounds,
        active_output_bounds: traces.active_output_bounds,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excess_and_counts() {
        let inf = f64::INFINITY;
        assert_eq!(excess(2.0, -1.0, 1.5), 0.5);
        assert_eq!(excess(-3.0, -1.0, 1.5), 2.0);
        assert_eq!(excess(0.0, -1.0, 1.5), 0.0);
        assert_eq!(excess(1e300, -inf, inf), 0.0);
        // round-off beyond a limit is reported but not counted
        let (m, n) = series_excess([1.5 + 1e-15, 1.7, -1.0].into_iter(), -1.0, 1.5);
        assert!((m - 0.2).abs() < 1e-12, "{m}");
        assert_eq!(n, 1);
        let d: Vec<f64> = increments(&[0.5, 0.25, 0.25]).collect();
        assert_eq!(d, vec![0.5, -0.25, 0.0]);
    }

    #[test]
    fn metrics_of_known_series() {
        let rate = RateBounds::symmetric(1, 0.1).expect("rate");
        let out = OutputBounds::new(
            vec![f64::NEG_INFINITY, -1.0],
            vec![1.0, f64::INFINITY],
            vec![],
            0,
            0,
        )
        .expect("output");
        let z = vec![vec![0.5, 1.25, 0.75], vec![-2.0, 0.0, -1.5]];
        let cmd = vec![vec![0.05, 0.4, 0.1]];
        let app = vec![vec![0.05, 0.15, 0.1]];
        let m = limit_metrics(
            Some(&rate),
            Some(&out),
            &z,
            &cmd,
            &app,
            LimitTraces {
                slack_max: vec![0.0, 0.5, 0.25],
                active_rate_bounds: vec![0, 1, 1],
                active_output_bounds: vec![2, 0, 0],
            },
        );
        assert_eq!(m.outputs[0].violating_samples, 1);
        assert!((m.outputs[0].max_violation - 0.25).abs() < 1e-15);
        assert_eq!(m.outputs[1].violating_samples, 2);
        assert!((m.outputs[1].max_violation - 1.0).abs() < 1e-15);
        // commanded increments 0.05, 0.35, -0.3; applied 0.05, 0.1, -0.05
        assert!((m.rates[0].max_excess_commanded - 0.25).abs() < 1e-15);
        assert_eq!(m.rates[0].excess_samples_commanded, 2);
        assert!(m.rates[0].max_excess_applied < 1e-15);
        assert_eq!(m.rates[0].excess_samples_applied, 0);
        assert_eq!(m.largest_slack, 0.5);
        assert!((m.mean_slack - 0.25).abs() < 1e-15);
        assert_eq!((m.rate_active_samples, m.output_active_samples), (2, 1));
        let none = limit_metrics(
            None,
            None,
            &z,
            &cmd,
            &app,
            LimitTraces {
                slack_max: vec![],
                active_rate_bounds: vec![],
                active_output_bounds: vec![],
            },
        );
        assert!(none.outputs.is_empty() && none.rates.is_empty());
        assert_eq!(none.mean_slack, 0.0);
    }
}
