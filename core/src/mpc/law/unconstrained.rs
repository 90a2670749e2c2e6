//! The unconstrained law: the precomputed first-move gains, no QP solver; optionally clipped to
//! the input bounds and the rate limits of `Δu(k)` (the clipped baseline).

use super::{elapsed_us, Law, StepInfo, StepStatus};
use crate::mpc::{ConstrainedQp, InputBounds, LawError, LimitsOverride, RateBounds, ACTIVE_TOL};
use std::time::Instant;

/// The unconstrained law: `u(k)` from the precomputed first-move gains (eq. 6 / eq. 14–16 without
/// constraints, `u(k) = u(k−1) + Δu(0)` for tracking). No factorisation per step unless the input
/// gain is scheduled (then `H`/`F` are rebuilt when `B(u(k−1))` changes).
#[derive(Clone, Debug)]
pub struct UnconstrainedLaw {
    qp: ConstrainedQp,
    clip: bool,
}

impl UnconstrainedLaw {
    /// The law for `qp`; with `clip` the output is clipped to the bounds and, when the step has
    /// rate limits, `Δu(k) = u(k) − u(k−1)` to them (the box wins when the two do not meet).
    pub fn new(qp: ConstrainedQp, clip: bool) -> Self {
        Self { qp, clip }
    }

    /// Whether the output is clipped to the bounds.
    pub fn clips(&self) -> bool {
        self.clip
    }
}

impl Law for UnconstrainedLaw {
    fn name(&self) -> &'static str {
        if self.clip {
            "unconstrained_clipped"
        } else {
            "unconstrained"
        }
    }

    fn qp(&self) -> &ConstrainedQp {
        &self.qp
    }

    fn set_step_limits(&mut self, limits: Option<&LimitsOverride>) -> Result<(), LawError> {
        self.qp.set_step_limits(limits)
    }

    fn step(
        &mut self,
        x: &[f64],
        u_prev: &[f64],
        reference: &[f64],
        u_out: &mut [f64],
    ) -> Result<StepInfo, LawError> {
        let start = Instant::now();
        self.qp.check_step(x, u_prev, reference, u_out)?;
        // the scheduled B(u(k−1)) by the per-input split when the Hessian allows it; otherwise
        // the data are rebuilt (rescaled and refactorised) for it
        let mut rebuilt = false;
        if !self.qp.scheduled_input_into(x, u_prev, reference, u_out)? {
            rebuilt = self.qp.apply_schedule(u_prev)?;
            self.qp.first_move_input_into(x, u_prev, reference, u_out)?;
        }
        let limits = self.qp.step_limits();
        let bounds = &limits.input;
        // finite inputs can still overflow (a huge state): then clip whatever the setting
        let finite = u_out.iter().all(|v| v.is_finite());
        let mut active_rate = 0;
        if self.clip {
            clip_to_limits(bounds, limits.rate.as_ref(), u_prev, u_out);
            if let Some(rate) = &limits.rate {
                active_rate = count_active_rate(rate, u_prev, u_out);
            }
        } else if !finite {
            bounds.clip(u_out);
        }
        let active = bounds.count_active(u_out);
        Ok(StepInfo {
            status: if finite {
                StepStatus::Optimal
            } else {
                StepStatus::Fallback
            },
            iterations: 0,
            solve_time_us: elapsed_us(start),
            unconstrained_feasible: false,
            active_bounds: active,
            rebuilt,
            active_rate_bounds: active_rate,
            ..StepInfo::default()
        })
    }
}

/// Clip `u` into `[max(lb, u_prev + Δlb), min(ub, u_prev + Δub)]` per input: clamped to the rate
/// interval around `u_prev`, then to the input box, so when the two do not meet the box wins (the
/// box point nearest the rate interval). A NaN entry becomes 0 before clipping.
fn clip_to_limits(bounds: &InputBounds, rate: Option<&RateBounds>, u_prev: &[f64], u: &mut [f64]) {
    if let Some(rate) = rate {
        let deltas = rate.lower().iter().zip(rate.upper());
        for ((v, p), (dl, du)) in u.iter_mut().zip(u_prev).zip(deltas) {
            let w = if v.is_nan() { 0.0 } else { *v };
            // max/min, not clamp: never a panic, whatever the limits
            *v = w.max(p + dl).min(p + du);
        }
    }
    bounds.clip(u);
}

/// Number of inputs whose `Δu = u − u_prev` is at or beyond a rate limit: within
/// [`ACTIVE_TOL`]·(Δub − Δlb) of it, or 1e-6 when the other side is unbounded.
fn count_active_rate(rate: &RateBounds, u_prev: &[f64], u: &[f64]) -> u32 {
    let deltas = rate.lower().iter().zip(rate.upper());
    u.iter()
        .zip(u_prev)
        .zip(deltas)
        .filter(|((v, p), (dl, du))| {
            let du_k = *v - *p;
            let range = *du - *dl;
            let tol = if range.is_finite() {
                ACTIVE_TOL * range
            } else {
                1e-6
            };
            (du.is_finite() && du_k >= *du - tol) || (dl.is_finite() && du_k <= *dl + tol)
        })
        .count() as u32
}
