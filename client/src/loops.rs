//! The numbers of the loop-shape picture of a tuning (`ltrmpc tune FILE --plot DIR`), computed
//! client-side from the `TuneResponse` matrices with the core's analysis (docs/method.md §6), as the
//! Python client's `ltrmpc.loops.loop_responses` does with numpy: the observer loop
//! `L_DFL = Ψ_k J_k = C (zI − A)⁻¹ L`, the plant `G`, the achieved loop `L_AFL = G K` of the
//! unconstrained MPC, `S` and `T` of both, the observer and closed-loop poles. The shaped plant
//! `Gs = W2 Ψ W1` is not in the response: it comes from the core's design of the request's own
//! plant and spec (`observer::design_j`), when the observer is loop-shaped.

use ltrmpc::lti::{self, Mat, StateSpace};
use ltrmpc::tuning::observer::{self, LoopShapingParams};
use ltrmpc::tuning::{analysis, DiscreteObserver, EstimateForm, LoopSweep};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{convert, Limits};

/// Points of the default frequency grid (the server's sweep has 200).
pub const GRID_POINTS: usize = 400;

/// What the figure takes from the request rather than the response: the target's ω_B and the
/// shaped plant of a loop-shaped observer.
#[derive(Debug, Clone, Default)]
pub struct LoopDesign {
    /// ω_B of the target loop ω_B/s, rad/s (`None` for a Kalman observer).
    pub bandwidth: Option<f64>,
    /// The continuous shaped plant `Gs = W2 Ψ W1` (l×l).
    pub shaped_plant: Option<StateSpace>,
}

/// The loops of a tuning on a frequency grid, ready to draw.
#[derive(Debug, Clone)]
pub struct TuningLoops {
    /// The core's sweep of the exported controller: σ(L_DFL), σ(L_AFL), σ(T_DFL), σ(T_AFL),
    /// σ(S_AFL) per frequency and `e_LTR` on this grid.
    pub sweep: LoopSweep,
    /// σ(S_DFL) = σ((I + L_DFL)⁻¹) per frequency (descending).
    pub sigma_s_dfl: Vec<Vec<f64>>,
    /// σ(G) of the discrete plant `C_meas (zI − A_nk)⁻¹ B_nk`.
    pub sigma_plant: Vec<Vec<f64>>,
    /// σ(Gs(jω)) of the continuous shaped plant, when known.
    pub sigma_shaped: Option<Vec<Vec<f64>>>,
    /// ω_B of the target ω_B/ω, when known.
    pub bandwidth: Option<f64>,
    /// Number of plant inputs m (G and G K have rank ≤ m: their other σ are rounding noise).
    pub ninputs: usize,
    /// Observer poles, eig(A − L C), as (re, im).
    pub observer_poles: Vec<(f64, f64)>,
    /// Poles of the nominal closed loop of G and the unconstrained MPC, as (re, im).
    pub closed_loop_poles: Vec<(f64, f64)>,
    /// The response's diagnostics (γ, γ_min, the server's e_LTR, warnings).
    pub diagnostics: pb::Diagnostics,
    /// Sample time, s.
    pub sample_time: f64,
    /// Horizon N.
    pub horizon: u32,
    /// The estimate the law is fed.
    pub estimate: EstimateForm,
}

/// Why the loops of a response could not be computed: the field (path as in the proto) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct LoopsError {
    /// Field path, e.g. `controller.first_move.state` or `spec.observer.loop_shaping`.
    pub field: String,
    /// Why.
    pub reason: String,
}

fn invalid(field: &str, reason: impl Into<String>) -> LoopsError {
    LoopsError {
        field: field.into(),
        reason: reason.into(),
    }
}

/// `field` as a `rows`×`cols` matrix; absent (or 0×0) is accepted only when it would be empty.
fn matrix(
    field: &str,
    m: &Option<pb::Matrix>,
    rows: usize,
    cols: usize,
) -> Result<Mat, LoopsError> {
    let (r, c, data) = match m {
        Some(m) if m.rows != 0 || m.cols != 0 => (m.rows as usize, m.cols as usize, &m.data[..]),
        _ if rows * cols == 0 => return Ok(Mat::zeros(rows, cols)),
        _ => return Err(invalid(field, format!("missing (expected {rows}x{cols})"))),
    };
    if (r, c) != (rows, cols) {
        return Err(invalid(
            field,
            format!("is {r}x{c}, expected {rows}x{cols}"),
        ));
    }
    if data.len() != r * c {
        return Err(invalid(
            field,
            format!("{r}x{c} needs {} values, got {}", r * c, data.len()),
        ));
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            field,
            format!("entry ({}, {}) is {}", i / c, i % c, data[i]),
        ));
    }
    Ok(Mat::from_row_slice(r, c, data))
}

/// The dimensions `(rows, cols)` a matrix claims (0×0 when absent).
fn dims(m: &Option<pb::Matrix>) -> (usize, usize) {
    m.as_ref()
        .map_or((0, 0), |m| (m.rows as usize, m.cols as usize))
}

/// The exported controller as the core's observer, the first move's state and previous-input
/// gains (`None` in the regulator form, whose previous-input gain is zero) and its estimate.
pub fn observer_of(
    c: &pb::Controller,
) -> Result<(DiscreteObserver, Mat, Option<Mat>, EstimateForm), LoopsError> {
    let n = dims(&c.a_nk).0;
    let m = dims(&c.b_nk).1;
    let l = dims(&c.c_meas).0;
    let d = dims(&c.a_dk).0;
    if n == 0 || m == 0 || l == 0 {
        return Err(invalid(
            "controller",
            "a_nk, b_nk and c_meas must be given (no plant states, inputs or outputs)",
        ));
    }
    if !(c.sample_time.is_finite() && c.sample_time > 0.0) {
        return Err(invalid(
            "controller.sample_time",
            format!("{} is not a positive sample time", c.sample_time),
        ));
    }
    let obs = DiscreteObserver {
        ts: c.sample_time,
        a_nk: matrix("controller.a_nk", &c.a_nk, n, n)?,
        b_nk: matrix("controller.b_nk", &c.b_nk, n, m)?,
        c_meas: matrix("controller.c_meas", &c.c_meas, l, n)?,
        c_dk: matrix("controller.c_dk", &c.c_dk, l, d)?,
        a_dk: matrix("controller.a_dk", &c.a_dk, d, d)?,
        x_k: matrix("controller.x_k", &c.x_k, n, d)?,
        l_nk: matrix("controller.l_nk", &c.l_nk, n, l)?,
        l_dk: matrix("controller.l_dk", &c.l_dk, d, l)?,
        filter_gain: matrix("controller.filter_gain", &c.filter_gain, n + d, l)?,
    };
    let fm = c
        .first_move
        .as_ref()
        .ok_or_else(|| invalid("controller.first_move", "missing"))?;
    let state = matrix("controller.first_move.state", &fm.state, m, n + d)?;
    let prev = matrix(
        "controller.first_move.previous_input",
        &fm.previous_input,
        m,
        m,
    )?;
    let prev = (prev.amax() != 0.0).then_some(prev);
    let estimate = match pb::EstimateForm::try_from(c.estimate) {
        Ok(pb::EstimateForm::Filtered) => EstimateForm::Filtered,
        Ok(pb::EstimateForm::Predicted) => EstimateForm::Predicted,
        _ => {
            return Err(invalid(
                "controller.estimate",
                format!("{} is not FILTERED or PREDICTED", c.estimate),
            ))
        }
    };
    Ok((obs, state, prev, estimate))
}

/// Size limits of the local design: the server that tuned the request has enforced its own.
const LOCAL_LIMIT: usize = 1 << 24;

/// The target's ω_B and the shaped plant of `req` (the core's design of its plant and spec; the
/// checks are those of the service, its size limits lifted, as the server already applied them).
pub fn design_of(req: &pb::TuneRequest) -> Result<LoopDesign, LoopsError> {
    let limits = Limits {
        max_states: LOCAL_LIMIT,
        max_inputs: LOCAL_LIMIT,
        max_outputs: LOCAL_LIMIT,
        max_horizon: LOCAL_LIMIT,
        max_dimension: LOCAL_LIMIT,
        max_table_points: LOCAL_LIMIT,
        max_decision_variables: LOCAL_LIMIT,
        ..Limits::default()
    };
    let (plant, spec) =
        convert::tune_request(req, &limits).map_err(|s| invalid("request", s.message()))?;
    match LoopShapingParams::of(&spec.observer) {
        Some(params) => {
            let bandwidth = &params.bandwidth;
            let design = observer::design_j(&plant, &params)
                .map_err(|e| invalid("spec.observer.loop_shaping", e.to_string()))?;
            Ok(LoopDesign {
                bandwidth: Some(*bandwidth),
                shaped_plant: Some(design.shaped_plant),
            })
        }
        None => Ok(LoopDesign::default()),
    }
}

/// The default grid: as the server's sweep, from 10⁻²·ω_B (10⁻⁴·Nyquist without ω_B, and at
/// most 10⁻³·Nyquist) to just below the Nyquist frequency, [`GRID_POINTS`] log-spaced points.
pub fn default_grid(sample_time: f64, bandwidth: Option<f64>) -> Vec<f64> {
    let lo = bandwidth.map_or(1e-4 * std::f64::consts::PI / sample_time, |b| 1e-2 * b);
    analysis::nyquist_grid(lo, sample_time, GRID_POINTS)
}

fn analysis_error(e: impl std::fmt::Display) -> LoopsError {
    invalid("controller", e.to_string())
}

/// The loops of `resp`'s controller on `omega` (default [`default_grid`]).
pub fn tuning_loops(
    resp: &pb::TuneResponse,
    design: &LoopDesign,
    omega: Option<&[f64]>,
) -> Result<TuningLoops, LoopsError> {
    let c = resp
        .controller
        .as_ref()
        .ok_or_else(|| invalid("controller", "missing"))?;
    let (obs, state, prev, estimate) = observer_of(c)?;
    let grid;
    let omega = match omega {
        Some(w) => w,
        None => {
            grid = default_grid(obs.ts, design.bandwidth);
            &grid
        }
    };
    let k_u =
        analysis::first_move_map(&obs, &state, prev.as_ref(), estimate).map_err(analysis_error)?;
    let sweep = analysis::sweep(&obs, &k_u, omega).map_err(analysis_error)?;
    let g = analysis::plant_loop(&obs).map_err(analysis_error)?;
    let sigma_plant = lti::sigma(&g, omega).map_err(analysis_error)?;
    // S_DFL = (I + L_DFL)⁻¹: the identity in negative feedback with L_DFL.
    let l = obs.c_meas.nrows();
    let eye = StateSpace::dss(
        Mat::zeros(0, 0),
        Mat::zeros(0, l),
        Mat::zeros(l, 0),
        Mat::identity(l, l),
        obs.ts,
    )
    .map_err(analysis_error)?;
    let ldfl = obs.loop_dfl().map_err(analysis_error)?;
    let s_dfl = lti::feedback(&eye, &ldfl, -1.0).map_err(analysis_error)?;
    let sigma_s_dfl = lti::sigma(&s_dfl, omega).map_err(analysis_error)?;
    let sigma_shaped = match &design.shaped_plant {
        Some(gs) => Some(lti::sigma(gs, omega).map_err(analysis_error)?),
        None => None,
    };
    Ok(TuningLoops {
        sweep,
        sigma_s_dfl,
        sigma_plant,
        sigma_shaped,
        bandwidth: design.bandwidth,
        ninputs: obs.b_nk.ncols(),
        observer_poles: lti::eigenvalues(&obs.error_dynamics())
            .iter()
            .map(|z| (z.re, z.im))
            .collect(),
        closed_loop_poles: analysis::closed_loop_poles(&g, &k_u)
            .iter()
            .map(|z| (z.re, z.im))
            .collect(),
        diagnostics: resp.diagnostics.clone().unwrap_or_default(),
        sample_time: obs.ts,
        horizon: c.horizon,
        estimate,
    })
}
