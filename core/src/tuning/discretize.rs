//! Discretisation of the loop-shaped observer (docs/method.md §3, eqs. 2, 4, 8).

use nalgebra::DMatrix;
use num_complex::Complex64;

use super::observer::{block2, filter_gain, DiscreteObserver};
use super::types::{Discretization, Plant};
use super::TuningError;
use crate::lti::{self, C2dMethod, Mat, StateSpace};

/// Discretise the continuous observer defined by J(s) (eq. 7) into the discrete one of eq. 8.
///
/// `Zoh`: exact ZOH of the augmented observer with u and the innovation held over the sample,
/// `expm([[A_aug, [B_aug, L_aug]], [0, 0]]·Ts)`. `Tustin`/`TustinPrewarp`: Tustin of J(s) (prewarped at
/// ω_B), the injection scaled by `Γn = ∫₀^Ts e^{An τ} dτ`.
pub fn discretize_observer(
    plant: &Plant,
    j: &StateSpace,
    ts: f64,
    method: Discretization,
    omega_b: f64,
) -> Result<DiscreteObserver, TuningError> {
    let (n, m, l) = (plant.nstates(), plant.ninputs(), plant.noutputs());
    let d = j.nstates();
    let (a_nk, b_nk, a_dk, x_k, l_nk, l_dk) = match method {
        Discretization::Zoh => {
            // A_aug = [[An, X],[0, Ad]], held inputs [u, e] through [B_aug, L_aug]
            let a_aug = block2(&plant.a, &j.c, &j.a);
            let mut bl = Mat::zeros(n + d, m + l);
            bl.view_mut((0, 0), (n, m)).copy_from(&plant.b);
            bl.view_mut((0, m), (n, l)).copy_from(&j.d);
            bl.view_mut((n, m), (d, l)).copy_from(&j.b);
            let (ak, blk) = lti::zoh(&a_aug, &bl, ts)?;
            (
                ak.view((0, 0), (n, n)).into_owned(),
                blk.view((0, 0), (n, m)).into_owned(),
                ak.view((n, n), (d, d)).into_owned(),
                ak.view((0, n), (n, d)).into_owned(),
                blk.view((0, m), (n, l)).into_owned(),
                blk.view((n, m), (d, l)).into_owned(),
            )
        }
        Discretization::Tustin | Discretization::TustinPrewarp => {
            let c2d = if method == Discretization::Tustin {
                C2dMethod::Tustin
            } else {
                C2dMethod::TustinPrewarp { omega: omega_b }
            };
            let jd = lti::c2d(j, ts, c2d)?;
            let (ank, bnk) = lti::zoh(&plant.a, &plant.b, ts)?;
            let gamma_n = lti::integral_expm(&plant.a, ts)?;
            (
                ank,
                bnk,
                jd.a.clone(),
                &gamma_n * &jd.c,
                &gamma_n * &jd.d,
                jd.b.clone(),
            )
        }
    };
    let a_aug = block2(&a_nk, &x_k, &a_dk);
    let mut l_aug = Mat::zeros(n + d, l);
    l_aug.view_mut((0, 0), (n, l)).copy_from(&l_nk);
    l_aug.view_mut((n, 0), (d, l)).copy_from(&l_dk);
    let filter_gain = filter_gain(&a_aug, &l_aug)?;
    Ok(DiscreteObserver {
        ts,
        a_nk,
        b_nk,
        c_meas: plant.c_meas.clone(),
        c_dk: Mat::zeros(l, d),
        a_dk,
        x_k,
        l_nk,
        l_dk,
        filter_gain,
    })
}

/// `T = (I + L)⁻¹ L` of a square complex loop matrix.
pub(crate) fn complementary(l: &DMatrix<Complex64>) -> Result<DMatrix<Complex64>, TuningError> {
    let k = l.nrows();
    let i_plus = DMatrix::<Complex64>::identity(k, k) + l;
    i_plus.lu().solve(l).ok_or_else(|| {
        TuningError::Numerical("I + L is singular at a frequency of the grid".into())
    })
}

/// Largest singular value of a complex matrix.
pub(crate) fn sigma_max(m: &DMatrix<Complex64>) -> Result<f64, TuningError> {
    Ok(lti::complex_singular_values(m)?
        .first()
        .copied()
        .unwrap_or(0.0))
}

/// `max_ω σ̄(Φ_DFL(e^{jωTs}) − Φ_DFL(jω))` for `ω ≤ π/(10 Ts)` (docs/method.md §3), on a log grid.
pub fn dfl_discretization_error(
    plant: &Plant,
    j: &StateSpace,
    observer: &DiscreteObserver,
    omega_b: f64,
) -> Result<f64, TuningError> {
    let psi_j = lti::series(j, &super::observer::psi(plant)?)?; // Ψ J, continuous
    let ldisc = observer.loop_dfl()?;
    let hi = std::f64::consts::PI / (10.0 * observer.ts);
    let lo = (omega_b * 1e-3).min(hi * 1e-3);
    let grid = lti::logspace(lo.log10(), hi.log10(), 60);
    let lc = lti::freqresp(&psi_j, &grid)?;
    let ld = lti::freqresp(&ldisc, &grid)?;
    let mut worst = 0.0_f64;
    for (a, b) in lc.iter().zip(&ld) {
        let diff = complementary(b)? - complementary(a)?;
        worst = worst.max(sigma_max(&diff)?);
    }
    Ok(worst)
}
