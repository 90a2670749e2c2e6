//! One closed-loop run of a [`TruePlant`](crate::sim::TruePlant) with a [`Session`]
//! (docs/method.md §14–§15): the samples the tracking study scores.

use crate::mpc::StepStatus;
use crate::reference::Reference;
use crate::session::{Session, SolverKind};
use crate::sim::Simulator;

use super::{solver_name, StudyError, PROGRESS_EVERY_MAX};

/// What one closed-loop run records, per sample k (time k·Ts).
pub(super) struct LoopRecord {
    pub(super) z: Vec<Vec<f64>>,
    pub(super) y_clean: Vec<Vec<f64>>,
    pub(super) u_cmd: Vec<Vec<f64>>,
    pub(super) u_app: Vec<Vec<f64>>,
    pub(super) status: Vec<StepStatus>,
    pub(super) solve_time_us: Vec<f64>,
    pub(super) active_bounds: Vec<u32>,
    pub(super) slack_max: Vec<f64>,
    pub(super) active_rate_bounds: Vec<u32>,
    pub(super) active_output_bounds: Vec<u32>,
}

/// Run `steps` samples of the loop: measure y(k), step the session with the preview
/// r(k+1..k+N) (or r(k) held), hold u(k) on the true plant.
pub(super) fn run_loop(
    session: &mut Session,
    solver: SolverKind,
    sim: &mut Simulator,
    reference: &Reference,
    steps: usize,
    preview: bool,
    progress: &mut dyn FnMut(f64) -> Result<(), StudyError>,
) -> Result<LoopRecord, StudyError> {
    let horizon = session.controller().spec.horizon;
    let mut rec = LoopRecord {
        z: Vec::with_capacity(steps),
        y_clean: Vec::with_capacity(steps),
        u_cmd: Vec::with_capacity(steps),
        u_app: Vec::with_capacity(steps),
        status: Vec::with_capacity(steps),
        solve_time_us: Vec::with_capacity(steps),
        active_bounds: Vec::with_capacity(steps),
        slack_max: Vec::with_capacity(steps),
        active_rate_bounds: Vec::with_capacity(steps),
        active_output_bounds: Vec::with_capacity(steps),
    };
    let mut r = Vec::with_capacity(horizon * reference.dim());
    let every = (steps / 100).clamp(1, PROGRESS_EVERY_MAX);
    for k in 0..steps {
        if k % every == 0 {
            progress(k as f64 / steps as f64)?;
        }
        let y = sim.measure();
        rec.z.push(sim.controlled());
        rec.y_clean.push(sim.measured_clean());
        if preview {
            reference.preview_into(k, horizon, &mut r);
        } else {
            r.clear();
            r.extend_from_slice(reference.at(k));
        }
        let out = session
            .step(k as u64 + 1, &y, &r, Some(solver))
            .map_err(|source| StudyError::Session {
                solver: solver_name(solver).into(),
                step: k,
                source,
            })?;
        let ua = sim.advance(&out.u)?;
        rec.u_cmd.push(out.u);
        rec.u_app.push(ua);
        rec.status.push(out.status);
        rec.solve_time_us.push(out.solve_time_us);
        rec.active_bounds.push(out.active_bounds);
        rec.slack_max.push(out.slack_max);
        rec.active_rate_bounds.push(out.active_rate_bounds);
        rec.active_output_bounds.push(out.active_output_bounds);
    }
    Ok(rec)
}
