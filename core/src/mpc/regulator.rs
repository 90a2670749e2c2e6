//! Regulator form (eq. 5/6): `min Σ_{i=0}^{N−1} [x_n(i)ᵀ Q x_n(i) + u(i)ᵀ R u(i)] + x_n(N)ᵀ P x_n(N)`
//! over `U = [u(0); …; u(N−1)]`, with the disturbance predicted autonomously; when the model asks
//! for it, the cost is on `x_n(i) − x_s`, `u(i) − u_s` about the steady-state target of the
//! disturbance estimate ([`SteadyTarget`], docs/method.md §4.1).

use super::check::{check_out, check_vec};
use super::condense::{
    adjoint_stack, check_weight, free_response_nominal, gemv_acc, markov_nominal, mul,
    quadratic_value, rescaled_factor, scaled_rows, toeplitz_gram,
};
use super::gains::{FirstMoveGains, MoveKind};
use super::input_map::{InputMap, InputMapKind};
use super::qr::{structured_qr, StackedLs};
use super::{HessianFactor, MpcError, PredictionModel, SolveMethod, SteadyTarget};
use crate::deadline::Deadline;
use crate::lti::Mat;
use serde::{Deserialize, Serialize};
use std::ops::AddAssign;

/// Weights of the regulator cost (eq. 5): state `Q` and terminal `P` on `x_n`, input `R`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegulatorWeights {
    /// Stage weight on `x_n` (n_n×n_n), the paper's `C_measᵀ C_meas`.
    pub q: Mat,
    /// Input weight (m×m), the paper's `ρ I`.
    pub r: Mat,
    /// Terminal weight on `x_n(N)` (n_n×n_n), normally the stabilising DARE solution.
    pub p: Mat,
}

/// Check `ρ ≥ 0` and finite.
pub(crate) fn check_rho(rho: f64) -> Result<(), MpcError> {
    // The one rule (`crate::error::check_rho`); here a guard of this public constructor, in the
    // MPC layer's terms.
    crate::error::check_rho(rho).map_err(|_| {
        if rho.is_finite() {
            MpcError::NotPositiveSemidefinite {
                what: "R = ρ I".into(),
                min_eigenvalue: rho,
            }
        } else {
            MpcError::NonFinite { what: "ρ".into() }
        }
    })
}

impl RegulatorWeights {
    /// The paper's weights (Sec. 3.1): `Q = C_measᵀ C_meas`, `R = ρ I`, terminal `P` given.
    pub fn paper(model: &PredictionModel, rho: f64, p: Mat) -> Result<Self, MpcError> {
        Self::from_output(model.c_meas(), model.ninputs(), rho, p)
    }

    /// `Q = Cᵀ C` for an output map `C` on `x_n` (e.g. `C_control`), `R = ρ I_m`, terminal `P`.
    pub fn from_output(c: &Mat, m: usize, rho: f64, p: Mat) -> Result<Self, MpcError> {
        check_rho(rho)?;
        super::check::check_finite("C", c)?;
        Ok(Self {
            q: c.transpose() * c,
            r: Mat::identity(m, m) * rho,
            p,
        })
    }
}

/// Condensed regulator QP `½ Uᵀ H U + (F_x x)ᵀ U`, its Hessian factor and first-move gains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegulatorQp {
    horizon: usize,
    n_nominal: usize,
    n_disturbance: usize,
    weights: RegulatorWeights,
    h: Mat,
    f_x: Mat,
    factor: HessianFactor,
    gains: FirstMoveGains,
    input_map: InputMap,
    /// The steady-state target of the disturbance estimate (§4.1), when the model asks for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    target: Option<SteadyTarget>,
}

/// The `x_d` columns the steady-state target adds to `F_x` (docs/method.md §4.1): with
/// `x_s = T_x x_d`, `u_s = T_u x_d` the cost on `x_n(i) − x_s`, `u(i) − u_s` adds
/// `−2 Γᵀ Q̄ (1_N ⊗ T_x) − 2 (1_N ⊗ R T_u)` (N·m × n_d).
fn target_term(
    model: &PredictionModel,
    target: &SteadyTarget,
    q: &Mat,
    p: &Mat,
    r: &Mat,
    horizon: usize,
) -> Mat {
    let last = horizon - 1;
    let y: Vec<Mat> = (0..horizon)
        .map(|i| mul(if i == last { p } else { q }, &target.t_x))
        .collect();
    let mut delta = -adjoint_stack(model.a_nk(), model.b_nk(), &y);
    let ru = mul(r, &target.t_u) * 2.0;
    let m = r.nrows();
    for j in 0..horizon {
        let mut blk = delta.rows_mut(j * m, m);
        blk -= &ru;
    }
    delta
}

impl RegulatorQp {
    /// Heap bytes of the condensed problem (for memory accounting).
    pub(crate) fn heap_bytes(&self) -> usize {
        super::check::mat_bytes(&[&self.h, &self.f_x])
            + self.factor.heap_bytes()
            + self.gains.heap_bytes()
    }

    /// Build `H = 2(Γᵀ Q̄ Γ + I ⊗ R)` and `F_x = 2 Γᵀ Q̄ Φ` (eq. 5/6 condensed, `Q̄ = diag(Q, …, Q, P)`,
    /// `x_n(1..N) = Φ x + Γ U`), factor `H` once and compute the first-move gains.
    pub fn new(
        model: &PredictionModel,
        weights: &RegulatorWeights,
        horizon: usize,
    ) -> Result<Self, MpcError> {
        Self::new_by(model, weights, horizon, Deadline::none())
    }

    /// [`Self::new`] that stops with [`MpcError::Expired`] once `deadline` has passed (checked
    /// between the condensing steps).
    pub fn new_by(
        model: &PredictionModel,
        weights: &RegulatorWeights,
        horizon: usize,
        deadline: Deadline,
    ) -> Result<Self, MpcError> {
        if horizon == 0 {
            return Err(MpcError::Horizon(horizon));
        }
        let (nn, nd, m) = (model.n_nominal(), model.n_disturbance(), model.ninputs());
        let qw = check_weight("Q", &weights.q, nn)?;
        let rw = check_weight("R", &weights.r, m)?;
        let pw = check_weight("P", &weights.p, nn)?;
        let g = markov_nominal(model, horizon);
        deadline.check()?;
        let h = toeplitz_gram(&g, &qw.w, &pw.w, &rw.w);
        let mres = free_response_nominal(model, horizon);
        let last = horizon - 1;
        let y: Vec<Mat> = mres
            .iter()
            .enumerate()
            .map(|(i, mi)| mul(if i == last { &pw.w } else { &qw.w }, mi))
            .collect();
        deadline.check()?;
        let f_x = adjoint_stack(model.a_nk(), model.b_nk(), &y);
        super::check::check_finite("H (condensed Hessian)", &h)?;
        super::check::check_finite("F_x", &f_x)?;
        // the same problem as weighted least squares, triangularised by the structured QR
        let mw: Vec<Mat> = g.iter().map(|gt| mul(&qw.s, gt)).collect();
        let mwn: Vec<Mat> = g.iter().map(|gt| mul(&pw.s, gt)).collect();
        let rhs: Vec<Mat> = mres
            .iter()
            .enumerate()
            .map(|(i, mi)| mul(if i == last { &pw.s } else { &qw.s }, mi))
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
        let empty = Mat::zeros(horizon * m, 0);
        deadline.check()?;
        let mut gains =
            FirstMoveGains::assemble(MoveKind::Input, &factor, &first, nn + nd, &empty, &empty)?;
        let mut f_x = f_x;
        let target = if model.steady_state_target() && nd > 0 {
            deadline.check()?;
            let target = SteadyTarget::of(model)?;
            let delta = target_term(model, &target, &qw.w, &pw.w, &rw.w, horizon);
            f_x.columns_mut(nn, nd).add_assign(&delta);
            gains.add_state_columns(&factor, nn, &delta)?;
            Some(target)
        } else {
            None
        };
        let (q, r, p) = (qw.w, rw.w, pw.w);
        Ok(Self {
            horizon,
            n_nominal: nn,
            n_disturbance: nd,
            weights: RegulatorWeights { q, r, p },
            h,
            f_x,
            factor,
            gains,
            input_map: InputMap::new(InputMapKind::Identity, m, horizon),
            target,
        })
    }

    /// The same problem for the input matrix `B_nk·diag(d)` (the scheduled `B(u)`, Sec. 4.2):
    /// every Markov block becomes `Ψ_t D`, so with `D̄ = I_N ⊗ D`
    /// `H(D) = D̄ (H − 2 I⊗R) D̄ + 2 I⊗R` and `F_x → D̄ F_x`, in `O((N·m)²)` plus one Cholesky
    /// factorisation of `H(D)`. `Ok(None)` when that factor is not accurate enough (see
    /// `HessianFactor::from_hessian`): build the problem from the scaled model instead.
    pub fn scaled(&self, d: &[f64]) -> Result<Option<Self>, MpcError> {
        let m = self.ninputs();
        check_vec("gain factors", d, m)?;
        let Some((h, factor)) = rescaled_factor(&self.h, &self.weights.r, d) else {
            return Ok(None);
        };
        // the target's input part −2 (1_N ⊗ R T_u) does not scale with D̄: take it out, scale,
        // and put back the scaled model's −2 (1_N ⊗ R D⁻¹ T_u) (docs/method.md §9)
        let (nn, nd) = (self.n_nominal, self.n_disturbance);
        let input_part = |t: &SteadyTarget| {
            let ru = mul(&self.weights.r, &t.t_u) * 2.0;
            let mut f = Mat::zeros(h.nrows(), nd);
            for j in 0..self.horizon {
                f.rows_mut(j * m, m).copy_from(&ru);
            }
            f
        };
        let mut f_x = self.f_x.clone();
        if let Some(t) = &self.target {
            f_x.columns_mut(nn, nd).add_assign(&input_part(t));
        }
        let mut f_x = scaled_rows(&f_x, d, 0);
        let target = self.target.as_ref().map(|t| t.scaled(d));
        if let Some(t) = &target {
            f_x.columns_mut(nn, nd).add_assign(&(-input_part(t)));
        }
        let empty = Mat::zeros(h.nrows(), 0);
        let gains = FirstMoveGains::from_factor(
            MoveKind::Input,
            &factor,
            m,
            &f_x,
            self.nstates(),
            &empty,
            &empty,
        )?;
        Ok(Some(Self {
            h,
            f_x,
            factor,
            gains,
            weights: self.weights.clone(),
            target,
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

    /// Number of nominal states n_n.
    pub fn n_nominal(&self) -> usize {
        self.n_nominal
    }

    /// The steady-state target of the disturbance estimate, when the model asked for one (§4.1).
    pub fn target(&self) -> Option<&SteadyTarget> {
        self.target.as_ref()
    }

    /// The (validated, symmetrised) weights.
    pub fn weights(&self) -> &RegulatorWeights {
        &self.weights
    }

    /// Condensed Hessian `H` (N·m × N·m), symmetric.
    pub fn hessian(&self) -> &Mat {
        &self.h
    }

    /// Linear-term map `F_x` (N·m × (n_n + n_d)): `q = F_x x`.
    pub fn f_x(&self) -> &Mat {
        &self.f_x
    }

    /// The factor of `H`.
    pub fn factor(&self) -> &HessianFactor {
        &self.factor
    }

    /// How `H` is solved.
    pub fn solve_method(&self) -> SolveMethod {
        self.factor.method()
    }

    /// First-move gains: `u(0) = G_x x`.
    pub fn gains(&self) -> &FirstMoveGains {
        &self.gains
    }

    /// Decision-to-input map (identity).
    pub fn input_map(&self) -> &InputMap {
        &self.input_map
    }

    /// `q = F_x x` into `out` (N·m) without allocation.
    pub fn linear_term_into(&self, x: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
        check_vec("x", x, self.nstates())?;
        check_out("q", out, self.h.nrows())?;
        out.iter_mut().for_each(|v| *v = 0.0);
        gemv_acc(out, &self.f_x, x);
        Ok(())
    }

    /// The unconstrained minimiser `U* = −H⁻¹ q` (minimum-norm if `H` is singular) into `out`.
    pub fn solution_into(&self, q: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
        self.factor.solve_into(q, out)?;
        out.iter_mut().for_each(|v| *v = -*v);
        Ok(())
    }

    /// `u(0) = G_x x` into `out` (m) without allocation.
    pub fn first_move_into(&self, x: &[f64], out: &mut [f64]) -> Result<(), MpcError> {
        self.gains.apply(x, &[], &[], out)
    }

    /// The condensed cost `½ Uᵀ H U + qᵀ U` (the paper's cost up to a term independent of `U`).
    pub fn objective(&self, decision: &[f64], q: &[f64]) -> Result<f64, MpcError> {
        check_vec("decision", decision, self.h.nrows())?;
        check_vec("q", q, self.h.nrows())?;
        Ok(quadratic_value(&self.h, q, decision))
    }
}
