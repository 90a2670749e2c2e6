//! What loop-transfer recovery achieves and what it cannot (docs/method.md §6): the structural lower
//! bound of `e_LTR` on non-square plants, the error of the controlled-output block, and the loop
//! broken at the plant input, on the frequency grid of the loop sweep.

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::analysis::{plant_loop, DiskMargin};
use super::discretize::{complementary, sigma_max};
use super::observer::DiscreteObserver;
use super::TuningError;
use crate::deadline::Deadline;
use crate::lti::{self, Mat, StateSpace};

/// A largest value over the frequency grid and the frequency where it sits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// The largest value.
    pub value: f64,
    /// Where it sits, rad/s (the first such grid point).
    pub omega: f64,
}

impl Peak {
    fn new() -> Self {
        Self {
            value: f64::NEG_INFINITY,
            omega: 0.0,
        }
    }

    fn offer(&mut self, value: f64, omega: f64) {
        if value > self.value {
            *self = Self { value, omega };
        }
    }
}

/// The recovery figures of one tuning (docs/method.md §6), on the grid of the loop sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecoveryMetrics {
    /// `e_LTR = max_ω σ̄(T_AFL − T_DFL)` and where it sits (the same value as the sweep's).
    pub ltr_error: Peak,
    /// Structural lower bound of `e_LTR`, `max_ω σ_{m+1}(T_DFL)` (rank T_AFL ≤ m, Eckart–Young);
    /// `None` when `l ≤ m` (the bound is 0).
    pub structural_bound: Option<Peak>,
    /// `max_ω σ̄(E (T_AFL − T_DFL) E⁺)`, `E = C_control C_meas⁺` (the rows and columns of the
    /// controlled outputs among the measured ones); `None` when `C_control ≠ E C_meas`.
    pub controlled_block_error: Option<Peak>,
    /// `max_ω σ̄(S_i)`, `S_i = (I + K G)⁻¹`: the loop broken at the plant input.
    pub input_sensitivity_peak: Peak,
    /// `max_ω σ̄(T_i)`, `T_i = K G (I + K G)⁻¹`.
    pub input_complementary_peak: Peak,
    /// Symmetric disk margin at the plant input from `max_ω σ̄(S_i − T_i)` (see [`DiskMargin`]).
    pub input_disk_margin: DiskMargin,
    /// Where `σ̄(S_i − T_i)` peaks, rad/s.
    pub input_disk_margin_omega: f64,
}

/// The map `E = C_control C_meas⁺` (p×l) with `C_control = E C_meas`, when it exists (relative
/// residual ≤ 1e-9): the controlled outputs as combinations of the measured ones.
pub fn controlled_selector(c_meas: &Mat, c_control: &Mat) -> Option<Mat> {
    if c_meas.ncols() != c_control.ncols() || c_meas.nrows() == 0 || c_control.nrows() == 0 {
        return None;
    }
    let pinv = c_meas.clone().pseudo_inverse(1e-12).ok()?;
    let e = c_control * pinv;
    let residual = (&e * c_meas - c_control).norm();
    (residual <= 1e-9 * c_control.norm().max(1.0)).then_some(e)
}

/// The recovery figures of the plant `G` (l×m, discrete), the controller map `u = K_u y` (m×l) and
/// the desired loop `L_DFL` (l×l) on `omega`; `selector` is `E` of [`controlled_selector`].
/// Negative-feedback convention `K = −K_u`: `L_AFL = G K` at the output, `L_i = K G` at the input.
pub fn recovery_metrics(
    g: &StateSpace,
    k_u: &StateSpace,
    l_dfl: &StateSpace,
    selector: Option<&Mat>,
    omega: &[f64],
    deadline: Deadline,
) -> Result<RecoveryMetrics, TuningError> {
    let (l, m) = (g.noutputs(), g.ninputs());
    if k_u.ninputs() != l || k_u.noutputs() != m || l_dfl.ninputs() != l || l_dfl.noutputs() != l {
        return Err(TuningError::Numerical(format!(
            "recovery: G is {l}×{m}, K_u {}×{}, L_DFL {}×{}",
            k_u.noutputs(),
            k_u.ninputs(),
            l_dfl.noutputs(),
            l_dfl.ninputs()
        )));
    }
    if omega.is_empty() {
        return Err(TuningError::Numerical(
            "recovery: empty frequency grid".into(),
        ));
    }
    let gz = lti::freqresp(g, omega)?;
    let kz = lti::freqresp(k_u, omega)?;
    let ldz = lti::freqresp(l_dfl, omega)?;
    let block = selector.and_then(|e| {
        let pinv = e.clone().pseudo_inverse(1e-12).ok()?;
        Some((to_complex(e), to_complex(&pinv)))
    });
    let mut ltr = Peak::new();
    let mut bound = Peak::new();
    let mut ctrl = Peak::new();
    let mut s_i = Peak::new();
    let mut t_i = Peak::new();
    let mut s_minus_t = Peak::new();
    let eye_m = DMatrix::<Complex64>::identity(m, m);
    for (((&w, gm), km), ld) in omega.iter().zip(&gz).zip(&kz).zip(&ldz) {
        deadline.check()?;
        let td = complementary(ld)?;
        let diff = complementary(&-(gm * km))? - &td;
        ltr.offer(sigma_max(&diff)?, w);
        if l > m {
            let sv = lti::complex_singular_values(&td)?;
            bound.offer(sv.get(m).copied().unwrap_or(0.0), w);
        }
        if let Some((e, e_pinv)) = &block {
            ctrl.offer(sigma_max(&(e * &diff * e_pinv))?, w);
        }
        let li = -(km * gm);
        let ti = complementary(&li)?;
        let si = &eye_m - &ti;
        s_i.offer(sigma_max(&si)?, w);
        t_i.offer(sigma_max(&ti)?, w);
        s_minus_t.offer(sigma_max(&(&si - &ti))?, w);
    }
    Ok(RecoveryMetrics {
        ltr_error: ltr,
        structural_bound: (l > m).then_some(bound),
        controlled_block_error: block.map(|_| ctrl),
        input_sensitivity_peak: s_i,
        input_complementary_peak: t_i,
        input_disk_margin: DiskMargin::from_peak(s_minus_t.value),
        input_disk_margin_omega: s_minus_t.omega,
    })
}

/// [`recovery_metrics`] of a tuned observer and controller map: `G = C_meas (zI − A_nk)⁻¹ B_nk`,
/// `L_DFL = Ψ_k J_k` (eq. 11) and `E` from the plant's `C_meas`, `C_control`.
pub fn recovery(
    observer: &DiscreteObserver,
    c_control: &Mat,
    k_u: &StateSpace,
    omega: &[f64],
    deadline: Deadline,
) -> Result<RecoveryMetrics, TuningError> {
    let g = plant_loop(observer)?;
    let selector = controlled_selector(&observer.c_meas, c_control);
    recovery_metrics(
        &g,
        k_u,
        &observer.loop_dfl()?,
        selector.as_ref(),
        omega,
        deadline,
    )
}

fn to_complex(m: &Mat) -> DMatrix<Complex64> {
    m.map(|v| Complex64::new(v, 0.0))
}
