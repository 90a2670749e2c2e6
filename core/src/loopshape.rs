//! Glover–McFarlane H∞ loop-shaping synthesis (Skogestad & Postlethwaite, *Multivariable Feedback
//! Control*, 2nd ed., Sec. 9.4) and the W1 weights of the observer-loop design (docs/method.md §2).

use nalgebra::Cholesky;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::lti::{self, LtiError, Mat, StateSpace};
use crate::riccati::{self, RiccatiError};

/// Relative tolerance of the H∞ norm checks of a design.
const HINF_RTOL: f64 = 1e-7;

/// Errors of the loop-shaping synthesis, in the terms a control engineer uses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopShapeError {
    /// A linear-systems routine refused its input.
    #[error(transparent)]
    Lti(#[from] LtiError),
    /// A Riccati equation of the synthesis has no stabilising solution.
    #[error("{which} Riccati equation of the shaped plant: {source}")]
    Riccati {
        /// "control (X)" or "filter (Z)".
        which: &'static str,
        /// Why.
        source: RiccatiError,
    },
    /// γ factor out of range.
    #[error("gamma_factor must be > 1 (the central controller needs γ > γ_min), got {0}")]
    GammaFactor(f64),
    /// The shaped plant must be square for the observer loop and have as many inputs as outputs of W.
    #[error("{0}")]
    Shape(String),
    /// The controller does not stabilise the shaped plant (numerical trouble).
    #[error("the loop-shaping controller does not stabilise the shaped plant (closed-loop pole at {0}); the design is numerically unreliable")]
    NotStabilising(Complex64),
    /// The achieved robustness margin is worse than designed.
    #[error("achieved ‖[I; Ks](I + Gs Ks)⁻¹[I, Gs]‖∞ = {achieved:.6} exceeds γ = {gamma:.6}")]
    MarginNotAchieved {
        /// Achieved norm.
        achieved: f64,
        /// Designed γ.
        gamma: f64,
    },
    /// The inverse weight would cancel a plant mode that is not strictly stable.
    #[error("the inverse weight would cancel the plant mode at s = {0}, which is not strictly stable; use input_disturbance or a custom W1")]
    CancelsUnstableMode(Complex64),
    /// A weight is not usable.
    #[error("{0}")]
    Weight(String),
}

/// The result of a Glover–McFarlane design on a shaped plant Gs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GloverMcFarlane {
    /// The controller for **negative** feedback, `u = −Ks y` (Ks = −K of S&P's positive-feedback K).
    pub ks: StateSpace,
    /// γ_min = sqrt(1 + λ_max(X Z)) (S&P eq. 9.66).
    pub gamma_min: f64,
    /// The design level γ = factor · γ_min.
    pub gamma: f64,
    /// The achieved ‖[I; Ks](I + Gs Ks)⁻¹[I, Gs]‖∞ (≤ γ).
    pub achieved: f64,
}

/// The four-block closed loop `[I; K](I + G K)⁻¹[I, G]` of a negative-feedback loop (S&P eq. 9.64).
pub fn four_block(g: &StateSpace, k: &StateSpace) -> Result<StateSpace, LtiError> {
    g.same_domain(k)?;
    let (p, m) = (g.noutputs(), g.ninputs());
    if k.ninputs() != p || k.noutputs() != m {
        return Err(LtiError::Invalid {
            what: "K".into(),
            reason: format!(
                "must be {m}x{p} to close the loop around G ({p}x{m}), got {}x{}",
                k.noutputs(),
                k.ninputs()
            ),
        });
    }
    let (ng, nk) = (g.nstates(), k.nstates());
    // Signals: e = w1 + y_G, u_G = w2 − v, v = K e.  Outputs z = [e; v].
    // (I + D_G D_K) e = w1 + C_G x_G + D_G w2 − D_G C_K x_K.
    let e_mat = Mat::identity(p, p) + &g.d * &k.d;
    let lu = e_mat.clone().lu();
    let solve = |rhs: &Mat| -> Result<Mat, LtiError> {
        lu.solve(rhs).ok_or_else(|| {
            LtiError::Numerical("the loop I + D_G D_K is singular (ill-posed feedback)".into())
        })
    };
    // e = Ex x + Ew w with x = [x_G; x_K], w = [w1; w2]
    let mut ex_rhs = Mat::zeros(p, ng + nk);
    ex_rhs.view_mut((0, 0), (p, ng)).copy_from(&g.c);
    ex_rhs
        .view_mut((0, ng), (p, nk))
        .copy_from(&(-(&g.d * &k.c)));
    let mut ew_rhs = Mat::zeros(p, p + m);
    ew_rhs
        .view_mut((0, 0), (p, p))
        .copy_from(&Mat::identity(p, p));
    ew_rhs.view_mut((0, p), (p, m)).copy_from(&g.d);
    let ex = solve(&ex_rhs)?;
    let ew = solve(&ew_rhs)?;
    // v = C_K x_K + D_K e
    let mut ck_full = Mat::zeros(m, ng + nk);
    ck_full.view_mut((0, ng), (m, nk)).copy_from(&k.c);
    let vx = &ck_full + &k.d * &ex;
    let vw = &k.d * &ew;
    // ẋ_G = A_G x_G + B_G (w2 − v);  ẋ_K = A_K x_K + B_K e
    let n = ng + nk;
    let mut a = Mat::zeros(n, n);
    a.view_mut((0, 0), (ng, ng)).copy_from(&g.a);
    a.view_mut((ng, ng), (nk, nk)).copy_from(&k.a);
    let mut b = Mat::zeros(n, p + m);
    let mut top_w = Mat::zeros(ng, p + m);
    top_w.view_mut((0, p), (ng, m)).copy_from(&g.b);
    let top_a = -(&g.b * &vx);
    let top_b = top_w - &g.b * &vw;
    let bot_a = &k.b * &ex;
    let bot_b = &k.b * &ew;
    {
        let mut v = a.view_mut((0, 0), (ng, n));
        v += &top_a;
    }
    {
        let mut v = a.view_mut((ng, 0), (nk, n));
        v += &bot_a;
    }
    b.view_mut((0, 0), (ng, p + m)).copy_from(&top_b);
    b.view_mut((ng, 0), (nk, p + m)).copy_from(&bot_b);
    let mut c = Mat::zeros(p + m, n);
    c.view_mut((0, 0), (p, n)).copy_from(&ex);
    c.view_mut((p, 0), (m, n)).copy_from(&vx);
    let mut d = Mat::zeros(p + m, p + m);
    d.view_mut((0, 0), (p, p + m)).copy_from(&ew);
    d.view_mut((p, 0), (m, p + m)).copy_from(&vw);
    StateSpace::new(a, b, c, d, g.domain)
}

/// Solve `M x = rhs` for a symmetric positive definite `M` (Cholesky), naming `what` on failure.
fn spd_solve(m: &Mat, rhs: &Mat, what: &str) -> Result<Mat, LoopShapeError> {
    let chol = Cholesky::new(m.clone()).ok_or_else(|| {
        LoopShapeError::Lti(LtiError::Numerical(format!(
            "{what} is not positive definite"
        )))
    })?;
    Ok(chol.solve(rhs))
}

/// Glover–McFarlane robust stabilisation of the shaped plant `gs` at γ = `gamma_factor`·γ_min
/// (S&P Sec. 9.4.1–9.4.2, eqs. 9.63–9.67 and the central controller of eq. 9.86, general D).
pub fn glover_mcfarlane(
    gs: &StateSpace,
    gamma_factor: f64,
) -> Result<GloverMcFarlane, LoopShapeError> {
    if !gs.is_continuous() {
        return Err(LoopShapeError::Lti(LtiError::WrongDomain(
            "Glover–McFarlane synthesis here is for continuous-time shaped plants".into(),
        )));
    }
    if !(gamma_factor.is_finite() && gamma_factor > 1.0) {
        return Err(LoopShapeError::GammaFactor(gamma_factor));
    }
    let (a, b, c, d) = (&gs.a, &gs.b, &gs.c, &gs.d);
    let (n, m, p) = (gs.nstates(), gs.ninputs(), gs.noutputs());
    if n == 0 {
        return Err(LoopShapeError::Shape(
            "the shaped plant has no states: nothing to loop-shape".into(),
        ));
    }
    let r_mat = Mat::identity(p, p) + d * d.transpose(); // R = I + D Dᵀ
    let s_mat = Mat::identity(m, m) + d.transpose() * d; // S = I + Dᵀ D
    let sinv_dt = spd_solve(&s_mat, &d.transpose(), "I + DᵀD")?; // S⁻¹Dᵀ
    let sinv_bt = spd_solve(&s_mat, &b.transpose(), "I + DᵀD")?; // S⁻¹Bᵀ
    let rinv_c = spd_solve(&r_mat, c, "I + D Dᵀ")?; // R⁻¹C
    let a_r = a - b * &sinv_dt * c;
    let q_x = c.transpose() * &rinv_c;
    let q_x = (&q_x + q_x.transpose()) * 0.5;
    let x = riccati::care(&a_r, b, &q_x, &s_mat)
        .map_err(|source| LoopShapeError::Riccati {
            which: "control (X)",
            source,
        })?
        .x;
    let q_z = b * &sinv_bt;
    let q_z = (&q_z + q_z.transpose()) * 0.5;
    let z = riccati::care(&a_r.transpose(), &c.transpose(), &q_z, &r_mat)
        .map_err(|source| LoopShapeError::Riccati {
            which: "filter (Z)",
            source,
        })?
        .x;
    let xz = &x * &z;
    let lam_max = lti::eigenvalues(&xz)
        .iter()
        .map(|l| l.re)
        .fold(0.0_f64, f64::max);
    let gamma_min = (1.0 + lam_max).sqrt();
    let gamma = gamma_factor * gamma_min;
    let g2 = gamma * gamma;
    // F = −S⁻¹(DᵀC + BᵀX), L = (1 − γ²) I + X Z
    let f = -spd_solve(&s_mat, &(d.transpose() * c + b.transpose() * &x), "I + DᵀD")?;
    let l = Mat::identity(n, n) * (1.0 - g2) + &xz;
    // W = γ² L⁻ᵀ Z Cᵀ  (solve Lᵀ W = γ² Z Cᵀ)
    let w = l
        .transpose()
        .lu()
        .solve(&(&z * c.transpose() * g2))
        .ok_or_else(|| {
            LoopShapeError::Lti(LtiError::Numerical(
                "(1 − γ²)I + XZ is singular: γ is too close to γ_min".into(),
            ))
        })?;
    let a_k = a + b * &f + &w * (c + d * &f);
    let b_k = w;
    let c_k = b.transpose() * &x;
    let d_k = -d.transpose();
    // K above is for positive feedback; the loop here is negative feedback: Ks = −K.
    let ks = StateSpace::new(a_k, b_k, -c_k, -d_k, gs.domain)?;
    let cl = four_block(gs, &ks)?;
    if let Some(pole) = lti::eigenvalues(&cl.a).into_iter().find(|l| l.re >= 0.0) {
        return Err(LoopShapeError::NotStabilising(pole));
    }
    let achieved = lti::hinfnorm(&cl, HINF_RTOL)?.norm;
    if achieved.is_nan() || achieved > gamma * (1.0 + 1e-6) {
        return Err(LoopShapeError::MarginNotAchieved { achieved, gamma });
    }
    Ok(GloverMcFarlane {
        ks,
        gamma_min,
        gamma,
        achieved,
    })
}

/// Moore–Penrose pseudo-inverse of a measurement matrix (`C_meas⁺`), refusing rank deficiency.
pub fn pinv_full_row_rank(c: &Mat) -> Result<Mat, LoopShapeError> {
    let (l, n) = c.shape();
    if l > n {
        return Err(LoopShapeError::Weight(format!(
            "C_meas has more rows ({l}) than states ({n}): the measurements are redundant"
        )));
    }
    let svd = lti::svd(c, true, true)?;
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smin.is_nan() || smin <= 1e-10 * smax.max(f64::MIN_POSITIVE) {
        return Err(LoopShapeError::Weight(
            "C_meas does not have full row rank: some measurements are linear combinations of others"
                .into(),
        ));
    }
    svd.pseudo_inverse(0.0)
        .map_err(|e| LoopShapeError::Weight(format!("pseudo-inverse of C_meas: {e}")))
}

/// `W1(s) = ω_B (I − A_n/s) C_meas⁺`, realised with one integrator per non-zero singular value of
/// `A_n C_meas⁺` (docs/method.md §2, preset `inverse`).
pub fn inverse_weight(an: &Mat, c_meas: &Mat, omega_b: f64) -> Result<StateSpace, LoopShapeError> {
    check_bandwidth(omega_b)?;
    let cp = pinv_full_row_rank(c_meas)?; // n×l
    let n = an.nrows();
    let l = cp.ncols();
    let acp = an * &cp; // n×l
    let svd = lti::svd(&acp, true, true)?;
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => {
            return Err(LoopShapeError::Lti(LtiError::Numerical(
                "SVD of A_n C_meas⁺ failed".into(),
            )))
        }
    };
    let smax = svd.singular_values.max();
    let tol = 1e-12 * smax.max(1.0) * (n.max(l) as f64);
    let r = svd.singular_values.iter().filter(|&&s| s > tol).count();
    // ω_B (I − A/s) C⁺ = ω_B C⁺ + (1/s)(−ω_B U_r Σ_r)(V_rᵀ)
    let mut cw = Mat::zeros(n, r);
    let mut bw = Mat::zeros(r, l);
    let mut k = 0;
    for (i, &s) in svd.singular_values.iter().enumerate() {
        if s > tol {
            cw.set_column(k, &(u.column(i) * (-omega_b * s)));
            bw.set_row(k, &vt.row(i));
            k += 1;
        }
    }
    Ok(StateSpace::ss(Mat::zeros(r, r), bw, cw, cp * omega_b)?)
}

/// `W1(s) = ω_B C_meas⁺ + (ω_I/s) B_n K_d`, `K_d = ω_B·argmin_real ‖Ψ(jω_B) B_n K − I‖_F`
/// (docs/method.md §2, preset `input_disturbance`).
pub fn input_disturbance_weight(
    an: &Mat,
    bn: &Mat,
    c_meas: &Mat,
    omega_b: f64,
    omega_i: f64,
) -> Result<StateSpace, LoopShapeError> {
    check_bandwidth(omega_b)?;
    if !(omega_i.is_finite() && omega_i > 0.0) {
        return Err(LoopShapeError::Weight(format!(
            "integral_bandwidth must be finite and > 0, got {omega_i}"
        )));
    }
    let cp = pinv_full_row_rank(c_meas)?;
    let (n, m) = bn.shape();
    let l = c_meas.nrows();
    // G(jω_B) = C (jω_B I − A)⁻¹ B, complex l×m
    let g = lti::evalfr(
        &StateSpace::strictly_proper(an.clone(), bn.clone(), c_meas.clone())?,
        Complex64::new(0.0, omega_b),
    )?;
    // Real least squares: [Re G; Im G] K ≈ [I; 0]
    let mut lhs = Mat::zeros(2 * l, m);
    let mut rhs = Mat::zeros(2 * l, l);
    for i in 0..l {
        for j in 0..m {
            lhs[(i, j)] = g[(i, j)].re;
            lhs[(l + i, j)] = g[(i, j)].im;
        }
        rhs[(i, i)] = 1.0;
    }
    let svd = lti::svd(&lhs, true, true)?;
    let k = svd
        .solve(
            &rhs,
            1e-12 * svd.singular_values.max().max(f64::MIN_POSITIVE),
        )
        .map_err(|e| LoopShapeError::Weight(format!("least squares for K_d: {e}")))?;
    let k_d = k * omega_b; // m×l
    let _ = n;
    Ok(StateSpace::ss(
        Mat::zeros(m, m),
        k_d,
        bn * omega_i,
        cp * omega_b,
    )?)
}

/// `W1 = ω_B C_meas⁺` (docs/method.md §2, preset `static`).
pub fn static_weight(c_meas: &Mat, omega_b: f64) -> Result<StateSpace, LoopShapeError> {
    check_bandwidth(omega_b)?;
    let cp = pinv_full_row_rank(c_meas)?;
    Ok(StateSpace::gain(cp * omega_b, lti::Domain::Continuous)?)
}

fn check_bandwidth(omega_b: f64) -> Result<(), LoopShapeError> {
    if omega_b.is_finite() && omega_b > 0.0 {
        Ok(())
    } else {
        Err(LoopShapeError::Weight(format!(
            "bandwidth ω_B must be finite and > 0, got {omega_b}"
        )))
    }
}
