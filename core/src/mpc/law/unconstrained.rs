//! The unconstrained law: the precomputed first-move gains, no QP solver.

use super::{elapsed_us, Law, StepInfo, StepStatus};
use crate::mpc::{ConstrainedQp, LawError, LimitsOverride};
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
    /// The law for `qp`; with `clip` the output is clipped to the bounds (as the actuator would).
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
        "unconstrained"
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
        let rebuilt = self.qp.apply_schedule(u_prev)?;
        self.qp.first_move_input_into(x, u_prev, reference, u_out)?;
        let bounds = self.qp.bounds();
        // finite inputs can still overflow (a huge state): then clip whatever the setting
        let finite = u_out.iter().all(|v| v.is_finite());
        if self.clip || !finite {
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
            ..StepInfo::default()
        })
    }
}
