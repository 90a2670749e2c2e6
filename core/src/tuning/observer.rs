//! The observer-loop design (docs/method.md §2): Ψ(s), J(s) by loop shaping with the W1 presets, and the
//! steady-state Kalman baselines.

use serde::{Deserialize, Serialize};

use super::types::{DisturbanceModel, ObserverSpec, Plant, WeightPreset};
use super::TuningError;
use crate::error::FieldError;
use crate::loopshape::{self, GloverMcFarlane, LoopShapeError};
use crate::lti::{self, Domain, Mat, StateSpace};
use crate::riccati;

/// `Ψ(s) = C_meas (sI − An)⁻¹`: the l×n plant seen from state injections (eq. 9; B = I_n).
pub fn psi(plant: &Plant) -> Result<StateSpace, TuningError> {
    let n = plant.nstates();
    Ok(StateSpace::strictly_proper(
        plant.a.clone(),
        Mat::identity(n, n),
        plant.c_meas.clone(),
    )?)
}

/// A loop-shaped J(s) = W1 Ks W2 with its synthesis figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopShapedJ {
    /// J(s), n×l, minimal: `(A_d, L_d, X, L_n) = (A_J, B_J, C_J, D_J)` (eq. 10).
    pub j: StateSpace,
    /// The weight W1 used.
    pub w1: StateSpace,
    /// The shaped plant Gs = W2 Ψ W1, minimal.
    pub shaped_plant: StateSpace,
    /// The synthesis on Gs.
    pub synthesis: GloverMcFarlane,
}

/// Parameters of the loop-shaping design.
#[derive(Debug, Clone)]
pub struct LoopShapingParams<'a> {
    /// ω_B, rad/s.
    pub bandwidth: f64,
    /// The W1 preset.
    pub preset: WeightPreset,
    /// ω_I (input_disturbance).
    pub integral_bandwidth: f64,
    /// γ factor.
    pub gamma_factor: f64,
    /// W1 for Custom (n×l, on state injections).
    pub w1: Option<&'a StateSpace>,
    /// The plant-side weight W for Custom (m×l), applied as `W1 = Bn·W`.
    pub input_weight: Option<&'a StateSpace>,
    /// W2 (identity when absent).
    pub w2: Option<&'a StateSpace>,
}

impl<'a> LoopShapingParams<'a> {
    /// The parameters of a loop-shaping observer spec (`None` for a Kalman observer).
    pub fn of(spec: &'a ObserverSpec) -> Option<Self> {
        match spec {
            ObserverSpec::LoopShaping {
                bandwidth,
                preset,
                integral_bandwidth,
                gamma_factor,
                w1,
                input_weight,
                w2,
            } => Some(Self {
                bandwidth: *bandwidth,
                preset: *preset,
                integral_bandwidth: *integral_bandwidth,
                gamma_factor: *gamma_factor,
                w1: w1.as_deref(),
                input_weight: input_weight.as_deref(),
                w2: w2.as_deref(),
            }),
            ObserverSpec::Kalman { .. } => None,
        }
    }
}

/// Design J(s) by Glover–McFarlane loop shaping of `Gs = W2 Ψ W1` (docs/method.md §2; `J = W1 Ks W2`).
pub fn design_j(plant: &Plant, params: &LoopShapingParams<'_>) -> Result<LoopShapedJ, TuningError> {
    let l = plant.noutputs();
    let w1 = match params.preset {
        WeightPreset::Inverse => {
            loopshape::inverse_weight(&plant.a, &plant.c_meas, params.bandwidth)?
        }
        WeightPreset::InputDisturbance => input_disturbance_weight(plant, params)?,
        WeightPreset::Static => loopshape::static_weight(&plant.c_meas, params.bandwidth)?,
        WeightPreset::Custom => custom_w1(plant, params)?,
    };
    let psi = psi(plant)?;
    let mut gs = lti::series(&w1, &psi)?; // Ψ W1 (l×l)
    if let Some(w2) = params.w2 {
        check_weight(w2, l, l, FIELD_W2)?;
        gs = lti::series(&gs, w2)?; // W2 Ψ W1
    }
    // Modes the shaped plant hides (cancelled or unobservable) must be strictly stable.
    let hidden_c = lti::unstabilizable_modes(&gs.a, &gs.b, Domain::Continuous);
    let hidden_o = lti::undetectable_modes(&gs.a, &gs.c, Domain::Continuous);
    if let Some(&mode) = hidden_c.iter().chain(hidden_o.iter()).next() {
        return Err(match params.preset {
            WeightPreset::Inverse => LoopShapeError::CancelsUnstableMode(mode).into(),
            WeightPreset::Custom => hidden_by_custom_weight(plant, params, &w1, mode),
            _ => TuningError::Precondition(format!(
                "the shaped plant W2·Ψ·W1 hides the mode at s = {:.6}{:+.6}i, which is not strictly \
                 stable: the plant is not detectable from the measurements, or W1 cancels that mode",
                mode.re, mode.im
            )),
        });
    }
    let gs = lti::minreal(&gs, None)?;
    let synthesis = loopshape::glover_mcfarlane(&gs, params.gamma_factor)?;
    let mut j = lti::series(&synthesis.ks, &w1)?; // W1 Ks
    if let Some(w2) = params.w2 {
        j = lti::series(w2, &j)?; // W1 Ks W2
    }
    let j = lti::minreal(&j, None)?;
    Ok(LoopShapedJ {
        j,
        w1,
        shaped_plant: gs,
        synthesis,
    })
}

/// The `input_disturbance` W1 = `ω_B C_meas⁺ + (ω_I/s) Bn K_d` (docs/method.md §2): `K_d` from
/// [`dc_integral_gain`] on a strictly stable plant with a well-conditioned G(0), otherwise the fit
/// at ω_B, `K_d = ω_B·argmin ‖Ψ(jω_B) Bn K − I‖_F` (`loopshape::input_disturbance_weight`).
fn input_disturbance_weight(
    plant: &Plant,
    params: &LoopShapingParams<'_>,
) -> Result<StateSpace, TuningError> {
    let mut w1 = loopshape::input_disturbance_weight(
        &plant.a,
        &plant.b,
        &plant.c_meas,
        params.bandwidth,
        params.integral_bandwidth,
    )?;
    if let Some(k_d) = dc_integral_gain(plant, params.bandwidth, params.integral_bandwidth)? {
        w1.b = k_d;
    }
    Ok(w1)
}

/// `K_d = (ω_B/ω_I) G(0)⁺`, `G(0) = C_meas (−An)⁻¹ Bn`, for a strictly stable plant, so that the
/// integral part of the shaped loop is `(ω_I/s) G(0) K_d = (ω_B/s)·I` at low frequency (for
/// `l ≤ m`; the least-squares fit for `l > m`). `None` when An has an eigenvalue with `Re ≥ 0`
/// (G(0) is no steady-state gain, or does not exist) or G(0) is ill-conditioned
/// (`σ_min/σ_max < 1e-8` over its `min(l, m)` singular values: G(0)⁺ would be huge)
/// (docs/method.md §2).
pub fn dc_integral_gain(
    plant: &Plant,
    omega_b: f64,
    omega_i: f64,
) -> Result<Option<Mat>, TuningError> {
    let a = &plant.a;
    let stable = lti::eigenvalues(a)
        .iter()
        .all(|p| p.re < -1e-9 * (1.0 + p.norm()));
    if !stable {
        return Ok(None);
    }
    let Some(x) = (-a).clone().lu().solve(&plant.b) else {
        return Ok(None);
    };
    let g0 = &plant.c_meas * x; // G(0) = C (−A)⁻¹ B
    let svd = lti::svd(&g0, true, true)?;
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let scale = omega_b / omega_i;
    if !(smax.is_finite() && smax > 0.0 && smin >= 1e-8 * smax && scale.is_finite()) {
        return Ok(None);
    }
    let g0p = svd
        .pseudo_inverse(1e-12 * smax)
        .map_err(|e| TuningError::Numerical(format!("G(0)⁺: {e}")))?;
    Ok(Some(g0p * scale))
}

fn check_weight(w: &StateSpace, rows: usize, cols: usize, field: &str) -> Result<(), TuningError> {
    if w.noutputs() != rows || w.ninputs() != cols {
        return Err(TuningError::Invalid(FieldError::new(
            field,
            format!(
                "must be {rows}x{cols} (outputs x inputs), got {}x{}",
                w.noutputs(),
                w.ninputs()
            ),
        )));
    }
    if !w.is_continuous() {
        return Err(TuningError::Invalid(FieldError::new(
            field,
            "must be a continuous-time system",
        )));
    }
    for (part, m) in [("a", &w.a), ("b", &w.b), ("c", &w.c), ("d", &w.d)] {
        super::validate::finite(&format!("{field}.{part}"), m).map_err(TuningError::Invalid)?;
    }
    // Poles on the imaginary axis (integrators, resonators) are allowed: the synthesis needs a
    // stabilisable and detectable Gs, checked on Gs itself. Open-RHP poles are not (method.md §2).
    let tol = 1e-8 * w.a.amax().max(1.0);
    if let Some(p) = lti::eigenvalues(&w.a).into_iter().find(|p| p.re > tol) {
        return Err(TuningError::Invalid(FieldError::new(
            field,
            format!(
                "has a pole at s = {:.6}{:+.6}i in the open right half-plane: the weight's states \
                 become disturbance states that the MPC predicts open loop (the input does not \
                 reach them), so an unstable one grows without bound over the horizon; poles on \
                 the imaginary axis (integrators, e.g. (s+2)/s) are allowed",
                p.re, p.im
            ),
        )));
    }
    Ok(())
}

/// The custom W1 (docs/method.md §2): `w1` as given (n×l), or `W1 = Bn·W` from the plant-side
/// `input_weight` W (m×l); exactly one of the two.
fn custom_w1(plant: &Plant, params: &LoopShapingParams<'_>) -> Result<StateSpace, TuningError> {
    let (n, m, l) = (plant.nstates(), plant.ninputs(), plant.noutputs());
    match (params.w1, params.input_weight) {
        (Some(_), Some(_)) => Err(TuningError::Invalid(FieldError::new(
            FIELD_INPUT_WEIGHT,
            "give exactly one of w1 (n×l, on state injections) and input_weight (m×l, applied as \
             Bn·W), not both",
        ))),
        (None, None) => Err(TuningError::Invalid(FieldError::new(
            FIELD_W1,
            "the custom preset needs W1 (w1, n×l) or the plant-side weight (input_weight, m×l)",
        ))),
        (Some(w), None) => {
            check_weight(w, n, l, FIELD_W1)?;
            Ok(w.clone())
        }
        (None, Some(w)) => {
            check_weight(w, m, l, FIELD_INPUT_WEIGHT)?;
            Ok(StateSpace::new(
                w.a.clone(),
                w.b.clone(),
                &plant.b * &w.c,
                &plant.b * &w.d,
                Domain::Continuous,
            )?)
        }
    }
}

const FIELD_W1: &str = "spec.observer.loop_shaping.w1";
const FIELD_INPUT_WEIGHT: &str = "spec.observer.loop_shaping.input_weight";
const FIELD_W2: &str = "spec.observer.loop_shaping.w2";

/// The refusal when `Gs = W2·Ψ·W1` of a custom design hides `mode` (not strictly stable), naming
/// the weight responsible; a plant that is itself undetectable from the measurements is a
/// precondition failure instead.
fn hidden_by_custom_weight(
    plant: &Plant,
    params: &LoopShapingParams<'_>,
    w1: &StateSpace,
    mode: num_complex::Complex64,
) -> TuningError {
    let at = format!("s = {:.6}{:+.6}i", mode.re, mode.im);
    if !lti::undetectable_modes(&plant.a, &plant.c_meas, Domain::Continuous).is_empty() {
        return TuningError::Precondition(format!(
            "the shaped plant hides the mode at {at}: the plant is not detectable from the \
             measurements"
        ));
    }
    let near = |p: &num_complex::Complex64| (p - mode).norm() <= 1e-6 * p.norm().max(1.0);
    let is_pole_of = |w: &StateSpace| lti::eigenvalues(&w.a).iter().any(near);
    let w1_field = if params.input_weight.is_some() {
        FIELD_INPUT_WEIGHT
    } else {
        FIELD_W1
    };
    let gs = "the shaped plant W2·Ψ·W1 must be stabilisable and detectable for the \
              Glover–McFarlane synthesis";
    let (field, why) = match params.w2 {
        Some(w2) if is_pole_of(w2) && !is_pole_of(w1) => (
            FIELD_W2,
            format!("its pole at {at} is cancelled by a zero of Ψ·W1 (or is hidden in W2's own realisation)"),
        ),
        _ if is_pole_of(w1) => (
            w1_field,
            format!(
                "its pole at {at} is hidden in Gs: cancelled by a plant zero there (an integrator \
                 against a plant zero at s = 0, for instance), injected where the measurements \
                 cannot see it, or uncontrollable or unobservable in the weight's own realisation"
            ),
        ),
        _ if params.input_weight.is_some()
            && lti::unstabilizable_modes(&plant.a, &plant.b, Domain::Continuous)
                .iter()
                .any(near) =>
        (
            w1_field,
            format!(
                "the plant mode at {at} is not reachable from the inputs, so Bn·W hides it; give \
                 w1 on state injections instead"
            ),
        ),
        _ => (
            w1_field,
            format!("a zero of the weight cancels the plant mode at {at}"),
        ),
    };
    TuningError::Invalid(FieldError::new(field, format!("{why}; {gs}")))
}

/// The discrete observer and disturbance model every design ends in: predictor recursion (eq. 8)
/// `x̂(k+1|k) = A x̂(k|k−1) + B u(k) + L e(k)`, `e = y − C x̂(k|k−1)`, with
/// `A = [[A_nk, X_k], [0, A_dk]]`, `B = [B_nk; 0]`, `C = [C_meas, C_dk]`, `L = [L_nk; L_dk]`,
/// and the filtered estimate `x̂(k|k) = x̂(k|k−1) + M e(k)`, `M = A⁻¹ L` (docs/method.md §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscreteObserver {
    /// Sample time.
    pub ts: f64,
    /// `A_nk`.
    pub a_nk: Mat,
    /// `B_nk`.
    pub b_nk: Mat,
    /// `C_meas`.
    pub c_meas: Mat,
    /// `C_dk` (l×d): direct output disturbance (zero for loop-shaped J; the output-integrator
    /// Kalman baseline uses it).
    pub c_dk: Mat,
    /// `A_dk` (d×d).
    pub a_dk: Mat,
    /// `X_k` (n×d).
    pub x_k: Mat,
    /// `L_nk` (n×l).
    pub l_nk: Mat,
    /// `L_dk` (d×l).
    pub l_dk: Mat,
    /// `M = A_aug,k⁻¹ L_aug,k`.
    pub filter_gain: Mat,
}

impl DiscreteObserver {
    /// n + d.
    pub fn nstates(&self) -> usize {
        self.a_nk.nrows() + self.a_dk.nrows()
    }
    /// Augmented `A`.
    pub fn a_aug(&self) -> Mat {
        block2(&self.a_nk, &self.x_k, &self.a_dk)
    }
    /// Augmented `B = [B_nk; 0]`.
    pub fn b_aug(&self) -> Mat {
        let (n, m) = self.b_nk.shape();
        let mut b = Mat::zeros(self.nstates(), m);
        b.view_mut((0, 0), (n, m)).copy_from(&self.b_nk);
        b
    }
    /// Augmented `C = [C_meas, C_dk]`.
    pub fn c_aug(&self) -> Mat {
        let (l, n) = self.c_meas.shape();
        let mut c = Mat::zeros(l, self.nstates());
        c.view_mut((0, 0), (l, n)).copy_from(&self.c_meas);
        c.view_mut((0, n), (l, self.c_dk.ncols()))
            .copy_from(&self.c_dk);
        c
    }
    /// Augmented `L = [L_nk; L_dk]`.
    pub fn l_aug(&self) -> Mat {
        let (n, l) = self.l_nk.shape();
        let mut g = Mat::zeros(self.nstates(), l);
        g.view_mut((0, 0), (n, l)).copy_from(&self.l_nk);
        g.view_mut((n, 0), (self.l_dk.nrows(), l))
            .copy_from(&self.l_dk);
        g
    }
    /// Observer error dynamics `A − L C` (its eigenvalues are the observer poles).
    pub fn error_dynamics(&self) -> Mat {
        self.a_aug() - self.l_aug() * self.c_aug()
    }
    /// The discrete observer loop `C (zI − A)⁻¹ L` (= Ψ_k(z) J_k(z) for a loop-shaped J).
    pub fn loop_dfl(&self) -> Result<StateSpace, TuningError> {
        let l = self.c_meas.nrows();
        Ok(StateSpace::dss(
            self.a_aug(),
            self.l_aug(),
            self.c_aug(),
            Mat::zeros(l, l),
            self.ts,
        )?)
    }
}

/// `[[a11, a12], [0, a22]]`.
pub(crate) fn block2(a11: &Mat, a12: &Mat, a22: &Mat) -> Mat {
    let (n, d) = (a11.nrows(), a22.nrows());
    let mut a = Mat::zeros(n + d, n + d);
    a.view_mut((0, 0), (n, n)).copy_from(a11);
    a.view_mut((0, n), (n, d)).copy_from(a12);
    a.view_mut((n, n), (d, d)).copy_from(a22);
    a
}

/// Filter gain `M = A⁻¹ L` by an LU solve (docs/method.md §5).
pub(crate) fn filter_gain(a_aug: &Mat, l_aug: &Mat) -> Result<Mat, TuningError> {
    a_aug.clone().lu().solve(l_aug).ok_or_else(|| {
        TuningError::Precondition(
            "the discrete augmented state matrix is singular, so the filtered estimate M = A⁻¹L \
             does not exist; use the predicted estimate or another discretisation"
                .into(),
        )
    })
}

/// Default covariances of the Kalman baselines, per sample: process `Q = Ts·diag(Bn Bnᵀ + 1e-6 I,
/// I_d)`, measurement `V = 1e-2·I_l`.
pub fn kalman_defaults(plant: &Plant, d: usize, ts: f64) -> (Mat, Mat) {
    let n = plant.nstates();
    let mut q = Mat::zeros(n + d, n + d);
    let qn = &plant.b * plant.b.transpose() + Mat::identity(n, n) * 1e-6;
    q.view_mut((0, 0), (n, n)).copy_from(&(qn * ts));
    q.view_mut((n, n), (d, d))
        .copy_from(&(Mat::identity(d, d) * ts));
    (q, Mat::identity(plant.noutputs(), plant.noutputs()) * 1e-2)
}

/// The output-integrator disturbance model `C_d` (l×d): one integrator per measured output, except
/// on outputs where it would make the model undetectable (an output that already integrates, such
/// as a measured position, cannot tell its own drift from an output offset); those are skipped, in
/// output order.
fn detectable_output_integrators(plant: &Plant, ts: f64) -> Result<Mat, TuningError> {
    let (n, l) = (plant.nstates(), plant.noutputs());
    let (ank, _) = lti::zoh(&plant.a, &Mat::zeros(n, 0), ts)?;
    let mut chosen: Vec<usize> = Vec::new();
    for i in 0..l {
        let mut trial = chosen.clone();
        trial.push(i);
        let d = trial.len();
        let mut a = Mat::identity(n + d, n + d);
        a.view_mut((0, 0), (n, n)).copy_from(&ank);
        let mut c = Mat::zeros(l, n + d);
        c.view_mut((0, 0), (l, n)).copy_from(&plant.c_meas);
        for (k, &row) in trial.iter().enumerate() {
            c[(row, n + k)] = 1.0;
        }
        if lti::is_detectable(&a, &c, Domain::Discrete { ts }) {
            chosen = trial;
        }
    }
    let mut c_d = Mat::zeros(l, chosen.len());
    for (k, &row) in chosen.iter().enumerate() {
        c_d[(row, k)] = 1.0;
    }
    Ok(c_d)
}

/// A steady-state discrete Kalman filter on the ZOH-discretised model with the chosen disturbance
/// states (the baselines `kalman_nominal`, `kalman_output_integrators`, `kalman_input_integrators`).
pub fn design_kalman(
    plant: &Plant,
    ts: f64,
    disturbance: DisturbanceModel,
    process_noise: Option<&Mat>,
    measurement_noise: Option<&Mat>,
) -> Result<DiscreteObserver, TuningError> {
    let (n, m, l) = (plant.nstates(), plant.ninputs(), plant.noutputs());
    let (x_c, a_d, c_d) = match disturbance {
        DisturbanceModel::None => (Mat::zeros(n, 0), Mat::zeros(0, 0), Mat::zeros(l, 0)),
        DisturbanceModel::OutputIntegrators => {
            let c_d = detectable_output_integrators(plant, ts)?;
            let d = c_d.ncols();
            (Mat::zeros(n, d), Mat::zeros(d, d), c_d)
        }
        DisturbanceModel::InputIntegrators => (plant.b.clone(), Mat::zeros(m, m), Mat::zeros(l, m)),
    };
    let d = a_d.nrows();
    let a_aug = block2(&plant.a, &x_c, &a_d);
    let mut b_aug = Mat::zeros(n + d, m);
    b_aug.view_mut((0, 0), (n, m)).copy_from(&plant.b);
    let (ak, bk) = lti::zoh(&a_aug, &b_aug, ts)?;
    let (q_def, v_def) = kalman_defaults(plant, d, ts);
    let q = match process_noise {
        Some(q) => {
            if q.shape() != (n + d, n + d) {
                return Err(TuningError::Invalid(FieldError::new(
                    "spec.observer.kalman.process_noise",
                    format!(
                        "must be {0}x{0} (plant plus disturbance states), got {1}x{2}",
                        n + d,
                        q.nrows(),
                        q.ncols()
                    ),
                )));
            }
            q.clone()
        }
        None => q_def,
    };
    let v = match measurement_noise {
        Some(v) => {
            if v.shape() != (l, l) {
                return Err(TuningError::Invalid(FieldError::new(
                    "spec.observer.kalman.measurement_noise",
                    format!("must be {l}x{l}, got {}x{}", v.nrows(), v.ncols()),
                )));
            }
            v.clone()
        }
        None => v_def,
    };
    let mut c_aug = Mat::zeros(l, n + d);
    c_aug.view_mut((0, 0), (l, n)).copy_from(&plant.c_meas);
    c_aug.view_mut((0, n), (l, d)).copy_from(&c_d);
    // Filter DARE: the dual of the control DARE with (Aᵀ, Cᵀ, Q, V); its gain Kᵀ is the predictor gain.
    let sol = riccati::dare(&ak.transpose(), &c_aug.transpose(), &q, &v)
        .map_err(|e| TuningError::Precondition(format!("Kalman filter Riccati equation: {e}")))?;
    let l_aug = sol.k.transpose();
    let m_gain = filter_gain(&ak, &l_aug)?;
    Ok(DiscreteObserver {
        ts,
        a_nk: ak.view((0, 0), (n, n)).into_owned(),
        b_nk: bk.view((0, 0), (n, m)).into_owned(),
        c_meas: plant.c_meas.clone(),
        c_dk: c_d,
        a_dk: ak.view((n, n), (d, d)).into_owned(),
        x_k: ak.view((0, n), (n, d)).into_owned(),
        l_nk: l_aug.view((0, 0), (n, l)).into_owned(),
        l_dk: l_aug.view((n, 0), (d, l)).into_owned(),
        filter_gain: m_gain,
    })
}

/// The observer's steady-state innovation map (docs/method.md §7): at a steady state with constant
/// input `u` and measurement `y`, the predictor (eq. 8) settles at
/// `ξ = (I − A + L C)⁻¹ (B u + L y)` with the innovation `e = E_y y − E_u u`,
/// `E_y = I − C (I − A + L C)⁻¹ L`, `E_u = C (I − A + L C)⁻¹ B`. Returns `[E_y, −E_u]` (l×(l+m)):
/// zero when every constant input or output disturbance is explained by the disturbance states.
/// `None` if `I − A + L C` is singular (an observer pole at z = 1, which the tuning refuses).
pub fn steady_state_innovation(observer: &DiscreteObserver) -> Option<Mat> {
    let (a, b, c, l) = (
        observer.a_aug(),
        observer.b_aug(),
        observer.c_aug(),
        observer.l_aug(),
    );
    let nx = a.nrows();
    let (ny, nu) = (c.nrows(), b.ncols());
    let mut rhs = Mat::zeros(nx, ny + nu);
    rhs.columns_mut(0, ny).copy_from(&l);
    rhs.columns_mut(ny, nu).copy_from(&(-b));
    let lhs = Mat::identity(nx, nx) - &a + &l * &c;
    let sol = lhs.lu().solve(&rhs)?;
    let mut e = -(&c * sol);
    for i in 0..ny {
        e[(i, i)] += 1.0;
    }
    e.iter().all(|v| v.is_finite()).then_some(e)
}

/// `σ̄([T E_y T⁺, −T E_u])` with `T = C_control C_meas⁺` ([`steady_state_innovation`]): the
/// steady-state error on the controlled outputs left by a constant input disturbance or a constant
/// disturbance on the controlled outputs (`y += T⁺ d_z`). The MPC drives the model's z to the
/// reference; the true z differs by `T e` (docs/method.md §7). Zero for an offset-free design. When
/// z is no combination of the measured outputs, `T = I` (all of e).
pub fn steady_state_offset_gain(observer: &DiscreteObserver, c_control: &Mat) -> Option<f64> {
    let e = steady_state_innovation(observer)?;
    let l = observer.c_meas.nrows();
    let m = e.ncols() - l;
    let t = crate::mpc::output_combination(&observer.c_meas, c_control)
        .unwrap_or_else(|_| Mat::identity(l, l));
    let tp = lti::svd(&t, true, true)
        .ok()?
        .pseudo_inverse(1e-12 * t.amax().max(f64::MIN_POSITIVE))
        .ok()?;
    let p = t.nrows();
    let mut te = Mat::zeros(p, p + m);
    te.columns_mut(0, p).copy_from(&(&t * e.columns(0, l) * tp));
    te.columns_mut(p, m).copy_from(&(&t * e.columns(l, m)));
    lti::svd(&te, false, false)
        .ok()
        .map(|s| s.singular_values.max())
}
