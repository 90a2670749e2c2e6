//! Unconstrained first-move gains: the first `m` rows of `−H⁻¹ F` (eq. 6 / eq. 16 solved
//! without constraints), applied per step without allocation.

use super::check::{check_out, check_vec};
use super::{HessianFactor, MpcError, SolveMethod};
use crate::lti::Mat;
use serde::{Deserialize, Serialize};

/// What the first move is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MoveKind {
    /// Regulator form: the input `u(0)` itself.
    Input,
    /// Tracking form: the increment `Δu(0)`; apply `u(k) = u(k−1) + Δu(0)`.
    Increment,
}

/// `first move = G_x x + G_u u_prev + G_r r` (first `m` rows of `U* = −H⁻¹ q`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FirstMoveGains {
    kind: MoveKind,
    method: SolveMethod,
    g_x: Mat,
    g_u: Mat,
    g_r: Mat,
    g_r_held: Mat,
    /// `[G_x | G_u | G_r | G_r_held]ᵀ` row by row (row-major copy for the per-step products).
    packed: Vec<f64>,
}

/// `Y = −H⁻¹ E₀` (N·m × m), `E₀` selecting `u(0)`'s entries: `Yᵀ` is the first `m` rows of `−H⁻¹`.
fn first_columns_of_inverse(factor: &HessianFactor, m: usize) -> Result<Mat, MpcError> {
    let mut e0 = Mat::zeros(factor.dim(), m);
    for i in 0..m.min(factor.dim()) {
        e0[(i, i)] = 1.0;
    }
    Ok(-factor.solve_matrix(&e0)?)
}

impl FirstMoveGains {
    /// Heap bytes of the gains (for memory accounting).
    pub(crate) fn heap_bytes(&self) -> usize {
        super::check::mat_bytes(&[&self.g_x, &self.g_u, &self.g_r, &self.g_r_held])
            + 8 * self.packed.len()
    }

    /// Assemble the gains: `first_fixed = [G_x | G_u]` comes from the least-squares QR (accurate
    /// first rows of `−A⁺B`); `G_r = −(H⁻¹ E₀ᵀ)ᵀ F_r` with `E₀` selecting `u(0)`'s entries (`H`
    /// symmetric, so these are the first `m` rows of `−H⁻¹ F_r`, by `m` solves with the factor).
    /// `f_r_held` is `F_r (1_N ⊗ I_p)`.
    pub(crate) fn assemble(
        kind: MoveKind,
        factor: &HessianFactor,
        first_fixed: &Mat,
        n_x: usize,
        f_r: &Mat,
        f_r_held: &Mat,
    ) -> Result<Self, MpcError> {
        let m = first_fixed.nrows();
        let g_x = first_fixed.columns(0, n_x).into_owned();
        let g_u = first_fixed
            .columns(n_x, first_fixed.ncols() - n_x)
            .into_owned();
        let (g_r, g_r_held) = if f_r.ncols() > 0 {
            let yt = first_columns_of_inverse(factor, m)?.transpose();
            (&yt * f_r, &yt * f_r_held)
        } else {
            (Mat::zeros(m, 0), Mat::zeros(m, 0))
        };
        Self::pack(kind, factor.method(), g_x, g_u, g_r, g_r_held)
    }

    /// All gains from the factor of `H` alone: with `Yᵀ = −(H⁻¹ E₀)ᵀ` (`m` solves),
    /// `[G_x | G_u] = Yᵀ F_xu`, `G_r = Yᵀ F_r` (used for the rescaled problems of a scheduled
    /// `B(u)`, whose factor comes from [`HessianFactor::from_hessian`]). `f_xu` is `[F_x | F_u]`.
    pub(crate) fn from_factor(
        kind: MoveKind,
        factor: &HessianFactor,
        m: usize,
        f_xu: &Mat,
        n_x: usize,
        f_r: &Mat,
        f_r_held: &Mat,
    ) -> Result<Self, MpcError> {
        // `Yᵀ F` as column dot products `Y.tr_mul(F)` (contiguous columns of `Y`); the general
        // product `Yᵀ * F` was 29 % of a rescaled rebuild (BENCHMARKS.md)
        let y = first_columns_of_inverse(factor, m)?;
        let first = y.tr_mul(f_xu);
        let g_x = first.columns(0, n_x).into_owned();
        let g_u = first.columns(n_x, first.ncols() - n_x).into_owned();
        let (g_r, g_r_held) = if f_r.ncols() > 0 {
            (y.tr_mul(f_r), y.tr_mul(f_r_held))
        } else {
            (Mat::zeros(m, 0), Mat::zeros(m, 0))
        };
        Self::pack(kind, factor.method(), g_x, g_u, g_r, g_r_held)
    }

    /// Add `Yᵀ ΔF` to the state gain columns `first..first + ΔF.ncols()`, `Yᵀ = −(H⁻¹ E₀)ᵀ`: the
    /// first move after the linear term `F_x` gained `ΔF` on those columns (the regulator's
    /// steady-state target, docs/method.md §4.1).
    pub(crate) fn add_state_columns(
        &mut self,
        factor: &HessianFactor,
        first: usize,
        delta_f: &Mat,
    ) -> Result<(), MpcError> {
        let m = self.ninputs();
        let y = first_columns_of_inverse(factor, m)?;
        let mut g_x = self.g_x.clone();
        {
            let mut cols = g_x.columns_mut(first, delta_f.ncols());
            cols += y.tr_mul(delta_f);
        }
        *self = Self::pack(
            self.kind,
            self.method,
            g_x,
            self.g_u.clone(),
            self.g_r.clone(),
            self.g_r_held.clone(),
        )?;
        Ok(())
    }

    /// Check the gains and keep a row-major copy for the per-step products.
    fn pack(
        kind: MoveKind,
        method: SolveMethod,
        g_x: Mat,
        g_u: Mat,
        g_r: Mat,
        g_r_held: Mat,
    ) -> Result<Self, MpcError> {
        for (what, g) in [("G_x", &g_x), ("G_u", &g_u), ("G_r", &g_r)] {
            if !g.iter().all(|v| v.is_finite()) {
                return Err(MpcError::Numerical(format!(
                    "first-move gain {what} is not finite"
                )));
            }
        }
        let m = g_x.nrows();
        let mut packed = Vec::with_capacity(m * (g_x.ncols() + g_u.ncols() + 2 * g_r.ncols()));
        for i in 0..m {
            for g in [&g_x, &g_u, &g_r, &g_r_held] {
                packed.extend(g.row(i).iter());
            }
        }
        Ok(Self {
            kind,
            method,
            g_x,
            g_u,
            g_r,
            g_r_held,
            packed,
        })
    }

    /// Whether the move is `u(0)` (regulator) or `Δu(0)` (tracking).
    pub fn kind(&self) -> MoveKind {
        self.kind
    }

    /// How `H` was solved (Cholesky, or minimum-norm when rank deficient).
    pub fn method(&self) -> SolveMethod {
        self.method
    }

    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.g_x.nrows()
    }

    /// State gain `G_x` (m × (n_n + n_d)).
    pub fn g_x(&self) -> &Mat {
        &self.g_x
    }

    /// Previous-input gain `G_u` (m×m for tracking, m×0 for the regulator).
    pub fn g_u(&self) -> &Mat {
        &self.g_u
    }

    /// Reference-preview gain `G_r` (m × N·p for tracking, m×0 for the regulator).
    pub fn g_r(&self) -> &Mat {
        &self.g_r
    }

    /// Gain on a reference of `p` values held over the horizon, `G_r (1_N ⊗ I_p)`.
    pub fn g_r_held(&self) -> &Mat {
        &self.g_r_held
    }

    /// `out = G_x x + G_u u_prev + G_r r` without allocation; `u_prev` and `r` are empty for
    /// the regulator form. Errors on wrong lengths or NaN/Inf inputs.
    pub fn apply(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.apply_with(false, x, u_prev, r, out)
    }

    /// As [`apply`](Self::apply) with a reference of `p` values held over the horizon.
    pub fn apply_held(
        &self,
        x: &[f64],
        u_prev: &[f64],
        r_held: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        self.apply_with(true, x, u_prev, r_held, out)
    }

    fn apply_with(
        &self,
        held: bool,
        x: &[f64],
        u_prev: &[f64],
        r: &[f64],
        out: &mut [f64],
    ) -> Result<(), MpcError> {
        let (nx, nu, nr, nh) = (
            self.g_x.ncols(),
            self.g_u.ncols(),
            self.g_r.ncols(),
            self.g_r_held.ncols(),
        );
        check_vec("x", x, nx)?;
        check_vec("u_prev", u_prev, nu)?;
        check_vec("reference", r, if held { nh } else { nr })?;
        check_out("out", out, self.g_x.nrows())?;
        let stride = nx + nu + nr + nh;
        let dot = |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(p, q)| p * q).sum() };
        for (o, row) in out.iter_mut().zip(self.packed.chunks_exact(stride.max(1))) {
            let (gx, rest) = row.split_at(nx);
            let (gu, rest) = rest.split_at(nu);
            let (gr, gh) = rest.split_at(nr);
            *o = dot(gx, x) + dot(gu, u_prev) + if held { dot(gh, r) } else { dot(gr, r) };
        }
        Ok(())
    }
}
