//! Tracking form (eq. 14–16): decision `ΔU = [Δu(0); …; Δu(N−1)]`,
//! `u(i) = u_prev + Σ_{j≤i} Δu(j)`, cost
//! `Σ_{i=1}^{N−1} e_z(i)ᵀ Q_z e_z(i) + e_z(N)ᵀ P_z e_z(N) + Σ_{i=0}^{N−1} Δu(i)ᵀ R Δu(i)`,
//! `e_z(i) = C_control x_n(i) − r(i)`, reference preview rows `r(1..N)`.

use super::check::{check_out, check_vec};
use super::condense::{
    adjoint_stack, check_weight, free_response_nominal, gemv_acc, markov_nominal, mul,
    quadratic_value, rescaled_factor, scaled_rows, toeplitz_gram,
};
use super::gains::{FirstMoveGains, MoveKind};
use super::input_map::{InputMap, InputMapKind};
use super::qr::{structured_qr, StackedLs};
use super::regulator::check_rho;
use super::{HessianFactor, MpcError, PredictionModel, SolveMethod};
use crate::deadline::Deadline;
use crate::lti::Mat;
use serde::{Deserialize, Serialize};

/// Weights of the tracking cost (eq. 15): `Q_z` on `e_z(1..N−1)`, `P_z` on `e_z(N)`, `R` on `Δu`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackingWeights {
    /// Stage weight on the tracking error (p×p), default `I`.
    pub q_z: Mat,
    /// Terminal weight on the tracking error (p×p), default `I`.
    pub p_z: Mat,
    /// Weight on the input increments (m×m), the paper's `ρ I`.
    pub r: Mat,
}

impl TrackingWeights {
    /// The paper's defaults (Sec. 4.3): `Q_z = P_z = I_p`, `R = ρ I_m`.
    pub fn paper(p: usize, m: usize, rho: f64) -> Result<Self, MpcError> {
        check_rho(rho)?;
        Ok(Self {
            q_z: Mat::identity(p, p),
            p_z: Mat::identity(p, p),
            r: Mat::identity(m, m) * rho,
        })
    }
}

/// A reference of `p` values held over `horizon` steps, as the `N·p` preview (row `i` = `r(k+i)`).
pub fn expand_reference(r: &[f64], horizon: usize) -> Vec<f64> {
    r.iter().copied().cycle().take(r.len() * horizon).collect()
}

/// [`expand_reference`] into a caller-supplied buffer whose length must be a multiple of `r.len()`.
pub fn expand_reference_into(r: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
    if r.is_empty() {
        return check_out("reference preview", out, 0);
    }
    if !out.len().is_multiple_of(r.len()) {
        return Err(MpcError::Length {
            what: "reference preview",
            expected: (out.len() / r.len() + 1) * r.len(),
            got: out.len(),
        });
    }
    for chunk in out.chunks_exact_mut(r.len()) {
        chunk.copy_from_slice(r);
    }
    Ok(())
}

/// Step-response blocks `Ψ_t = C Σ_{s≤t} A_nk^s B_nk`, `t = 0..N−1`: the effect of `Δu(j)` on
/// `z(j+1+t)`.
pub(crate) fn step_responses(model: &PredictionModel, horizon: usize) -> Vec<Mat> {
    let c = model.c_control();
    let mut step = Mat::zeros(model.n_nominal(), model.ninputs());
    markov_nominal(model, horizon)
        .iter()
        .map(|gt| {
            step += gt;
            mul(c, &step)
        })
        .collect()
}

/// Free responses of the controlled outputs, `z(i) = C_control x_n(i) + C_dz A_dk^i x_d`
/// (docs/method.md §4.2) as maps of the augmented state, `i = 1..N`.
pub(crate) fn free_outputs(model: &PredictionModel, horizon: usize) -> Vec<Mat> {
    let c = model.c_control();
    let (nn, nd) = (model.n_nominal(), model.n_disturbance());
    let mut zfree: Vec<Mat> = free_response_nominal(model, horizon)
        .iter()
        .map(|mi| mul(c, mi))
        .collect();
    if let Some(c_dz) = model.c_dz() {
        let mut power = model.a_dk().clone();
        for zi in zfree.iter_mut() {
            let mut blk = zi.columns_mut(nn, nd);
            blk += mul(c_dz, &power);
            power = mul(model.a_dk(), &power);
        }
    }
    zfree
}

/// Condensed tracking QP `½ ΔUᵀ H ΔU + (F_x x + F_u u_prev + F_r r)ᵀ ΔU`, factor and gains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackingQp {
    horizon: usize,
    n_nominal: usize,
    n_disturbance: usize,
    n_controlled: usize,
    weights: TrackingWeights,
    h: Mat,
    f_x: Mat,
    f_u: Mat,
    f_r: Mat,
    f_r_held: Mat,
    factor: HessianFactor,
    gains: FirstMoveGains,
    input_map: InputMap,
}

impl TrackingQp {
    /// Heap bytes of the condensed problem (for memory accounting).
    pub(crate) fn heap_bytes(&self) -> usize {
        super::check::mat_bytes(&[&self.h, &self.f_x, &self.f_u, &self.f_r, &self.f_r_held])
            + self.factor.heap_bytes()
            + self.gains.heap_bytes()
    }

    /// Build the condensed eq. 15/16. With the step-response blocks
    /// `Θ_{i,j} = C_control Σ_{s≤i−1−j} A_nk^s B_nk`, `z(1..N) = Φ_z x + Θ (E₀ u_prev + ΔU)` (`Φ_z`
    /// includes the model's direct disturbance `C_dz A_dk^i` on the `x_d` columns; `u_prev`
    /// acts exactly like `Δu(0)`) and `W̄ = diag(Q_z, …, Q_z, P_z)`: `H = 2(Θᵀ W̄ Θ + I ⊗ R)`,
    /// `F_x = 2 Θᵀ W̄ Φ_z`, `F_u = 2 Θᵀ W̄ Θ E₀`, `F_r = −2 Θᵀ W̄`; factor `H` once (structured QR of
    /// the least-squares form) and compute the first-move gains.
    pub fn new(
        model: &PredictionModel,
        weights: &TrackingWeights,
        horizon: usize,
    ) -> Result<Self, MpcError> {
        Self::new_by(model, weights, horizon, Deadline::none())
    }

    /// [`Self::new`] that stops with [`MpcError::Expired`] once `deadline` has passed (checked
    /// between the condensing steps).
    pub fn new_by(
        model: &PredictionModel,
        weights: &TrackingWeights,
        horizon: usize,
        deadline: Deadline,
    ) -> Result<Self, MpcError> {
        if horizon == 0 {
            return Err(MpcError::Horizon(horizon));
        }
        let (nn, nd, m, p) = (
            model.n_nominal(),
            model.n_disturbance(),
            model.ninputs(),
            model.n_controlled(),
        );
        let qw = check_weight("Q_z", &weights.q_z, p)?;
        let pw = check_weight("P_z", &weights.p_z, p)?;
        let rw = check_weight("R", &weights.r, m)?;
        if p == 0 {
            return Err(MpcError::Empty("controlled output (C_control has no rows)"));
        }
        let c = model.c_control();
        let n = nn + nd;
        let last = horizon - 1;

        let psi = step_responses(model, horizon);
        deadline.check()?;
        let h = toeplitz_gram(&psi, &qw.w, &pw.w, &rw.w);

        // F_x by the adjoint recursion on the tail sums of y_i = Cᵀ W_i C M_i
        let zfree = free_outputs(model, horizon);
        let ct = c.transpose();
        let mut y: Vec<Mat> = zfree
            .iter()
            .enumerate()
            .map(|(i, zi)| mul(&ct, &mul(if i == last { &pw.w } else { &qw.w }, zi)))
            .collect();
        for i in (0..last).rev() {
            let (head, tail) = y.split_at_mut(i + 1);
            head[i] += &tail[0];
        }
        deadline.check()?;
        let f_x = adjoint_stack(model.a_nk(), model.b_nk(), &y);

        // u_prev enters every prediction exactly as Δu(0) does: F_u = (H − 2 I⊗R) E₀
        let mut f_u = h.columns(0, m).into_owned();
        {
            let mut top = f_u.view_mut((0, 0), (m, m));
            top -= &rw.w * 2.0;
        }

        // F_r: block (j, col) = −2 (W_{col+1} Ψ_{col−j})ᵀ for col ≥ j
        deadline.check()?;
        let mut f_r = Mat::zeros(horizon * m, horizon * p);
        let wpsi: Vec<Mat> = psi.iter().map(|ps| mul(&qw.w, ps)).collect();
        let wnpsi: Vec<Mat> = psi.iter().map(|ps| mul(&pw.w, ps)).collect();
        for j in 0..horizon {
            for col in j..horizon {
                let blk = if col == last {
                    &wnpsi[col - j]
                } else {
                    &wpsi[col - j]
                };
                let mut dst = f_r.view_mut((j * m, col * p), (m, p));
                for b in 0..p {
                    for a in 0..m {
                        dst[(a, b)] = -2.0 * blk[(b, a)];
                    }
                }
            }
        }
        let mut f_r_held = Mat::zeros(horizon * m, p);
        for col in 0..horizon {
            f_r_held += f_r.columns(col * p, p);
        }
        for (what, mat) in [
            ("H (condensed Hessian)", &h),
            ("F_x", &f_x),
            ("F_u", &f_u),
            ("F_r", &f_r),
        ] {
            super::check::check_finite(what, mat)?;
        }

        // the same problem as weighted least squares; x and u_prev are carried through the QR
        let mw: Vec<Mat> = psi.iter().map(|ps| mul(&qw.s, ps)).collect();
        let mwn: Vec<Mat> = psi.iter().map(|ps| mul(&pw.s, ps)).collect();
        let rhs: Vec<Mat> = (0..horizon)
            .map(|i| {
                let s = if i == last { &pw.s } else { &qw.s };
                let mut b = Mat::zeros(s.nrows(), n + m);
                b.columns_mut(0, n).copy_from(&mul(s, &zfree[i]));
                b.columns_mut(n, m).copy_from(&mul(s, &psi[i]));
                b
            })
            .collect();
        deadline.check()?;
        let qr = structured_qr(&StackedLs {
            m,
            markov_w: &mw,
            markov_wn: &mwn,
            rhs: &rhs,
            t_r: &rw.s,
            deadline,
        })?;
        deadline.check()?;
        let (factor, first) = HessianFactor::from_stacked(qr, m)?;
        deadline.check()?;
        let gains =
            FirstMoveGains::assemble(MoveKind::Increment, &factor, &first, n, &f_r, &f_r_held)?;
        let (q_z, p_z, r) = (qw.w, pw.w, rw.w);
        Ok(Self {
            horizon,
            n_nominal: nn,
            n_disturbance: nd,
            n_controlled: p,
            weights: TrackingWeights { q_z, p_z, r },
            h,
            f_x,
            f_u,
            f_r,
            f_r_held,
            factor,
            gains,
            input_map: InputMap::new(InputMapKind::CumulativeSum, m, horizon),
        })
    }

    /// The same problem for the input matrix `B_nk·diag(d)` (the scheduled `B(u)`, Sec. 4.2):
    /// every step-response block becomes `Ψ_t D`, so with `D̄ = I_N ⊗ D`
    /// `H(D) = D̄ (H − 2 I⊗R) D̄ + 2 I⊗R`, `F_x → D̄ F_x`, `F_u → D̄ F_u D`, `F_r → D̄ F_r`,
    /// in `O((N·m)²)` plus one Cholesky factorisation of `H(D)` and the gains from it.
    /// `Ok(None)` when that factor is not accurate enough (see
    /// `HessianFactor::from_hessian`): build the problem from the scaled model instead.
    pub fn scaled(&self, d: &[f64]) -> Result<Option<Self>, MpcError> {
        let m = self.ninputs();
        check_vec("gain factors", d, m)?;
        let Some((h, factor)) = rescaled_factor(&self.h, &self.weights.r, d) else {
            return Ok(None);
        };
        let f_x = scaled_rows(&self.f_x, d, 0);
        let f_u = scaled_rows(&self.f_u, d, m);
        let f_r = scaled_rows(&self.f_r, d, 0);
        let f_r_held = scaled_rows(&self.f_r_held, d, 0);
        let mut f_xu = Mat::zeros(h.nrows(), f_x.ncols() + m);
        f_xu.columns_mut(0, f_x.ncols()).copy_from(&f_x);
        f_xu.columns_mut(f_x.ncols(), m).copy_from(&f_u);
        let gains = FirstMoveGains::from_factor(
            MoveKind::Increment,
            &factor,
            m,
            &f_xu,
            self.nstates(),
            &f_r,
            &f_r_held,
        )?;
        Ok(Some(Self {
            h,
            f_x,
            f_u,
            f_r,
            f_r_held,
            factor,
            gains,
            weights: self.weights.clone(),
            ..*self
        }))
    }

    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.input_map.ninputs()
    }

    /// Number of augmented states n_n + n_d (length of `x`).
    pub fn nstates(&self) -> usize {
        self.n_nominal + self.n_disturbance
    }

    /// Number of controlled outputs p.
    pub fn n_controlled(&self) -> usize {
        self.n_controlled
    }

    /// Length `N·p` of the reference preview.
    pub fn preview_len(&self) -> usize {
        self.horizon * self.n_controlled
    }

    /// The (validated, symmetrised) weights.
    pub fn weights(&self) -> &TrackingWeights {
        &self.weights
    }

    /// Condensed Hessian `H` (N·m × N·m), symmetric.
    pub fn hessian(&self) -> &Mat {
        &self.h
    }

    /// `F_x` (N·m × (n_n + n_d)).
    pub fn f_x(&self) -> &Mat {
        &self.f_x
    }

    /// `F_u` (N·m × m).
    pub fn f_u(&self) -> &Mat {
        &self.f_u
    }

    /// `F_r` (N·m × N·p).
    pub fn f_r(&self) -> &Mat {
        &self.f_r
    }

    /// `F_r (1_N ⊗ I_p)` (N·m × p), for a held reference.
    pub fn f_r_held(&self) -> &Mat {
        &self.f_r_held
    }

    /// The factor of `H`.
    pub fn factor(&self) -> &HessianFactor {
        &self.factor
    }

    /// How `H` is solved.
    pub fn solve_method(&self) -> SolveMethod {
        self.factor.method()
    }

    /// First-move gains: `Δu(0) = G_x x + G_u u_prev + G_r r`.
    pub fn gains(&self) -> &FirstMoveGains {
        &self.gains
    }

    /// Decision-to-input map (cumulative sum plus `u_prev`).
    pub fn input_map(&self) -> &InputMap {
        &self.input_map
    }

    /// `q = F_x x + F_u u_prev + F_r r` into `out` (N·m) without allocation.
    pub fn linear_term_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r_preview: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.linear_term_with(&self.f_r, x, u_prev, r_preview, out)
    }

    /// As [`linear_term_into`](Self::linear_term_into) with a reference of `p` values held.
    pub fn linear_term_held_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r_held: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.linear_term_with(&self.f_r_held, x, u_prev, r_held, out)
    }

    fn linear_term_with(
        &self,
        f_r: &Mat,
        x: &[f64],
        u_prev: &[f64],
        r: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        check_vec("x", x, self.nstates())?;
        check_vec("u_prev", u_prev, self.ninputs())?;
        check_vec("reference", r, f_r.ncols())?;
        check_out("q", out, self.h.nrows())?;
        out.iter_mut().for_each(|v| *v = 0.0);
        gemv_acc(out, &self.f_x, x);
        gemv_acc(out, &self.f_u, u_prev);
        gemv_acc(out, f_r, r);
        Ok(())
    }

    /// The unconstrained minimiser `ΔU* = −H⁻¹ q` (minimum-norm if `H` is singular) into `out`.
    pub fn solution_into(&self, q: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
        self.factor.solve_into(q, out)?;
        out.iter_mut().for_each(|v| *v = -*v);
        Ok(())
    }

    /// `Δu(0) = G_x x + G_u u_prev + G_r r` into `out` (m) without allocation.
    pub fn first_move_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r_preview: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.gains.apply(x, u_prev, r_preview, out)
    }

    /// The input to apply, `u(k) = u(k−1) + Δu(0)` (eq. 14), into `out` without allocation.
    pub fn next_input_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r_preview: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.gains.apply(x, u_prev, r_preview, out)?;
        out.iter_mut().zip(u_prev).for_each(|(o, u)| *o += u);
        Ok(())
    }

    /// As [`next_input_into`](Self::next_input_into) with a reference of `p` values held.
    pub fn next_input_held_into(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r_held: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.gains.apply_held(x, u_prev, r_held, out)?;
        out.iter_mut().zip(u_prev).for_each(|(o, u)| *o += u);
        Ok(())
    }

    /// The condensed cost `½ ΔUᵀ H ΔU + qᵀ ΔU` (eq. 15 up to a term independent of `ΔU`).
    pub fn objective(&self, decision: &[f64], q: &[f64]) -> Result<f64, MpcError> {
        check_vec("decision", decision, self.h.nrows())?;
        check_vec("q", q, self.h.nrows())?;
        Ok(quadratic_value(&self.h, q, decision))
    }
}
