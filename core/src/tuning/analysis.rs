//! Loop analysis (docs/method.md §6, paper Sec. 3.3, eq. 11): the desired loop `L_DFL = Ψ_k J_k`, the
//! actual loop `L_AFL = G K` of plant and unconstrained controller, their sensitivities, the recovery
//! error, margins and poles.

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::discretize::{complementary, sigma_max};
use super::observer::DiscreteObserver;
use super::types::EstimateForm;
use super::TuningError;
use crate::deadline::Deadline;
use crate::lti::{self, Mat, StateSpace};
use crate::mpc::{FirstMoveGains, MoveKind};

/// The discrete plant `G(z) = C_meas (zI − A_nk)⁻¹ B_nk` (eq. 11).
pub fn plant_loop(observer: &DiscreteObserver) -> Result<StateSpace, TuningError> {
    let (l, m) = (observer.c_meas.nrows(), observer.b_nk.ncols());
    Ok(StateSpace::dss(
        observer.a_nk.clone(),
        observer.b_nk.clone(),
        observer.c_meas.clone(),
        Mat::zeros(l, m),
        observer.ts,
    )?)
}

/// The unconstrained controller as an LTI map from `y_m` to `u` (reference 0): observer (eq. 8),
/// the chosen estimate (docs/method.md §5) and the first-move gains; for the tracking form the previous
/// input is a controller state and `u = u_prev + Δu(0)`.
pub fn controller_map(
    observer: &DiscreteObserver,
    gains: &FirstMoveGains,
    estimate: EstimateForm,
) -> Result<StateSpace, TuningError> {
    let previous_input = match gains.kind() {
        MoveKind::Input => None,
        MoveKind::Increment => Some(Mat::identity(gains.ninputs(), gains.ninputs()) + gains.g_u()),
    };
    first_move_map(observer, gains.g_x(), previous_input.as_ref(), estimate)
}

/// [`controller_map`] of the first move as exported (`Controller.first_move`): `u(k) = state·x̂ +
/// previous_input·u(k−1)`, `previous_input` `None` in the regulator form (`u(k−1)` is then no
/// controller state).
pub fn first_move_map(
    observer: &DiscreteObserver,
    state: &Mat,
    previous_input: Option<&Mat>,
    estimate: EstimateForm,
) -> Result<StateSpace, TuningError> {
    let a = observer.a_aug();
    let b = observer.b_aug();
    let c = observer.c_aug();
    let l = observer.l_aug();
    let nx = observer.nstates();
    let ny = c.nrows();
    let m = b.ncols();
    if state.shape() != (m, nx) {
        return Err(TuningError::Precondition(format!(
            "the state gain is {}x{}, the observer needs {m}x{nx}",
            state.nrows(),
            state.ncols()
        )));
    }
    // Estimate used by the MPC: x̂ = E ξ + F y, ξ = x̂(k|k−1).
    let (e, f) = match estimate {
        EstimateForm::Filtered => (
            Mat::identity(nx, nx) - &observer.filter_gain * &c,
            observer.filter_gain.clone(),
        ),
        EstimateForm::Predicted => (Mat::identity(nx, nx), Mat::zeros(nx, ny)),
    };
    let gxe = state * &e;
    let gxf = state * &f;
    let a_lc = &a - &l * &c;
    let sys = match previous_input {
        None => StateSpace::dss(&a_lc + &b * &gxe, &l + &b * &gxf, gxe, gxf, observer.ts)?,
        Some(iu) => {
            if iu.shape() != (m, m) {
                return Err(TuningError::Precondition(format!(
                    "the previous-input gain is {}x{}, the observer needs {m}x{m}",
                    iu.nrows(),
                    iu.ncols()
                )));
            }
            let mut ak = Mat::zeros(nx + m, nx + m);
            ak.view_mut((0, 0), (nx, nx))
                .copy_from(&(&a_lc + &b * &gxe));
            ak.view_mut((0, nx), (nx, m)).copy_from(&(&b * iu));
            ak.view_mut((nx, 0), (m, nx)).copy_from(&gxe);
            ak.view_mut((nx, nx), (m, m)).copy_from(iu);
            let mut bk = Mat::zeros(nx + m, ny);
            bk.view_mut((0, 0), (nx, ny)).copy_from(&(&l + &b * &gxf));
            bk.view_mut((nx, 0), (m, ny)).copy_from(&gxf);
            let mut ck = Mat::zeros(m, nx + m);
            ck.view_mut((0, 0), (m, nx)).copy_from(&gxe);
            ck.view_mut((0, nx), (m, m)).copy_from(iu);
            StateSpace::dss(ak, bk, ck, gxf, observer.ts)?
        }
    };
    Ok(sys)
}

/// Poles of the closed loop of `G` and the controller map `u = K_u y` (positive interconnection).
pub fn closed_loop_poles(g: &StateSpace, k_u: &StateSpace) -> Vec<Complex64> {
    let (ng, nk) = (g.nstates(), k_u.nstates());
    let mut a = Mat::zeros(ng + nk, ng + nk);
    a.view_mut((0, 0), (ng, ng))
        .copy_from(&(&g.a + &g.b * &k_u.d * &g.c));
    a.view_mut((0, ng), (ng, nk)).copy_from(&(&g.b * &k_u.c));
    a.view_mut((ng, 0), (nk, ng)).copy_from(&(&k_u.b * &g.c));
    a.view_mut((ng, ng), (nk, nk)).copy_from(&k_u.a);
    lti::eigenvalues(&a)
}

/// Symmetric (skew 0) multivariable disk margin from `max σ̄(S − T)` (unstructured, so conservative
/// for loop-at-a-time perturbations): α = 2/‖S − T‖∞, gain margin `(1 + α/2)/(1 − α/2)`,
/// phase margin `2·atan(α/2)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DiskMargin {
    /// α (infinite for a loop with `S − T = 0`; JSON `null`).
    #[serde(deserialize_with = "infinite_if_null")]
    pub alpha: f64,
    /// Upper gain margin (≥ 1); the lower one is its reciprocal. Infinite for α ≥ 2 (JSON `null`,
    /// which serde_json writes for ±∞ and this reads back as +∞).
    #[serde(deserialize_with = "infinite_if_null")]
    pub gain_margin: f64,
    /// Phase margin, degrees.
    pub phase_margin_deg: f64,
}

/// A number that JSON writes as `null` when infinite: `null` reads back as +∞.
fn infinite_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

impl DiskMargin {
    /// The margin of a loop with `max_ω σ̄(S − T) = peak` (α = 2/peak, Blight et al. 1994; Seiler,
    /// Packard & Gahinet 2020, skew σ = 0).
    pub fn from_peak(peak: f64) -> Self {
        let alpha = if peak > 0.0 {
            2.0 / peak
        } else {
            f64::INFINITY
        };
        let gain_margin = if alpha < 2.0 {
            (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0)
        } else {
            f64::INFINITY
        };
        Self {
            alpha,
            gain_margin,
            phase_margin_deg: 2.0 * (alpha / 2.0).atan().to_degrees(),
        }
    }
}

/// Singular values of the desired and actual loops on a frequency grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopSweep {
    /// Frequencies, rad/s.
    pub omega: Vec<f64>,
    /// σ(L_DFL) per frequency (descending).
    pub sigma_l_dfl: Vec<Vec<f64>>,
    /// σ(L_AFL).
    pub sigma_l_afl: Vec<Vec<f64>>,
    /// σ(T_DFL).
    pub sigma_t_dfl: Vec<Vec<f64>>,
    /// σ(T_AFL).
    pub sigma_t_afl: Vec<Vec<f64>>,
    /// σ(S_AFL).
    pub sigma_s_afl: Vec<Vec<f64>>,
    /// `e_LTR = max_ω σ̄(T_AFL − T_DFL)`.
    pub ltr_error: f64,
    /// Relative loop error `max_ω σ̄(L_AFL − L_DFL)/σ̄(L_DFL)`.
    pub loop_error: f64,
    /// `max_ω σ̄(S_AFL)`.
    pub peak_sensitivity: f64,
    /// `max_ω σ̄(T_AFL)`.
    pub peak_complementary: f64,
    /// Disk margin of the actual loop.
    pub disk_margin: DiskMargin,
}

/// A log grid from `lo` to just below the Nyquist frequency π/Ts.
pub fn nyquist_grid(lo: f64, ts: f64, points: usize) -> Vec<f64> {
    let hi = 0.999 * std::f64::consts::PI / ts;
    let lo = lo.min(hi * 1e-3).max(f64::MIN_POSITIVE);
    lti::logspace(lo.log10(), hi.log10(), points)
}

/// Singular values, descending (an error if the SVD does not converge).
fn svals(m: &DMatrix<Complex64>) -> Result<Vec<f64>, TuningError> {
    Ok(lti::complex_singular_values(m)?)
}

/// Sweep the desired and actual loops over `omega` (docs/method.md §6).
pub fn sweep(
    observer: &DiscreteObserver,
    k_u: &StateSpace,
    omega: &[f64],
) -> Result<LoopSweep, TuningError> {
    sweep_by(observer, k_u, omega, Deadline::none())
}

/// [`sweep`] that stops once `deadline` has passed (checked at each frequency).
pub fn sweep_by(
    observer: &DiscreteObserver,
    k_u: &StateSpace,
    omega: &[f64],
    deadline: Deadline,
) -> Result<LoopSweep, TuningError> {
    let g = plant_loop(observer)?;
    let ldfl = lti::freqresp(&observer.loop_dfl()?, omega)?;
    let gz = lti::freqresp(&g, omega)?;
    let kz = lti::freqresp(k_u, omega)?;
    let l = observer.c_meas.nrows();
    let mut out = LoopSweep {
        omega: omega.to_vec(),
        sigma_l_dfl: Vec::with_capacity(omega.len()),
        sigma_l_afl: Vec::with_capacity(omega.len()),
        sigma_t_dfl: Vec::with_capacity(omega.len()),
        sigma_t_afl: Vec::with_capacity(omega.len()),
        sigma_s_afl: Vec::with_capacity(omega.len()),
        ltr_error: 0.0,
        loop_error: 0.0,
        peak_sensitivity: 0.0,
        peak_complementary: 0.0,
        disk_margin: DiskMargin::from_peak(0.0),
    };
    let mut peak_s_minus_t = 0.0_f64;
    let eye = DMatrix::<Complex64>::identity(l, l);
    for ((ld, gm), km) in ldfl.iter().zip(&gz).zip(&kz) {
        deadline.check()?;
        // u = K_u y and negative-feedback convention K = −K_u: L_AFL = G K = −G K_u.
        let la = -(gm * km);
        let td = complementary(ld)?;
        let ta = complementary(&la)?;
        let sa = &eye - &ta;
        out.ltr_error = out.ltr_error.max(sigma_max(&(&ta - &td))?);
        let sd = sigma_max(ld)?;
        if sd > 0.0 {
            out.loop_error = out.loop_error.max(sigma_max(&(&la - ld))? / sd);
        }
        out.peak_sensitivity = out.peak_sensitivity.max(sigma_max(&sa)?);
        out.peak_complementary = out.peak_complementary.max(sigma_max(&ta)?);
        peak_s_minus_t = peak_s_minus_t.max(sigma_max(&(&sa - &ta))?);
        out.sigma_l_dfl.push(svals(ld)?);
        out.sigma_l_afl.push(svals(&la)?);
        out.sigma_t_dfl.push(svals(&td)?);
        out.sigma_t_afl.push(svals(&ta)?);
        out.sigma_s_afl.push(svals(&sa)?);
    }
    out.disk_margin = DiskMargin::from_peak(peak_s_minus_t);
    Ok(out)
}
