//! The scheduled `B(u)` without a factorisation per step (docs/method.md §13.2): when the
//! condensed tracking Hessian has no entry between two different inputs (each input drives its
//! own outputs, as the quadrotor's pitch and roll do), `H(D) = D̄ G D̄ + 2 I⊗R` splits into one
//! `N×N` block per input, `H_i(d_i) = d_i² G_i + 2 r_i I`, and with `G_i = V_i Λ_i V_iᵀ` computed
//! once, `H_i(d_i)⁻¹ = V_i (d_i² Λ_i + 2 r_i)⁻¹ V_iᵀ` for every `d_i`: the first move of any
//! scheduled step costs `O(N · (n + m + N·p))` per input and no factorisation.

use std::cmp::Ordering;

use super::check::check_vec;
use super::condense::{check_weight, mul};
use super::tracking::{free_outputs, step_responses};
use super::{MpcError, PredictionModel, TrackingQp};
use crate::lti::Mat;

/// Largest `κ₂(H_i)·ε` the split is used at. Its data come from the SVD of each block's
/// least-squares matrix (accuracy `√κ·ε`, not the normal equations' `κ·ε`), so the bound is
/// looser than the rescaled Cholesky factor's 1e-8: at N = 120, where `κ(H_i)` passes that bound,
/// the split's first moves and its certified QP answers stay within 5e-10 of the rebuilt
/// problem's (`split_agrees_with_the_rebuild_route_at_a_long_horizon`).
pub(super) const QP_MAX_KAPPA_EPS: f64 = 1e-4;

/// One input's block of a split tracking Hessian, as exported for running the scheduled law
/// outside the service (docs/controller.md): `d² G_i + 2 r_i I = V (d² Λ + 2 r_i) Vᵀ` and
/// `Δu_i(0) = −d Σ_k v0_k (W w′)_k / (d² λ_k + 2 r_i)` with `w′ = [x̂; D u(k−1); r(k+1..k+N)]`.
#[derive(Clone, Debug, PartialEq)]
pub struct InputBlock {
    /// `2 r_i`.
    pub ridge: f64,
    /// The `N` eigenvalues `λ_k` of `G_i` (zero for directions the outputs do not see).
    pub eigenvalues: Vec<f64>,
    /// `V_i[0, k]`, the `Δu_i(0)` entry of each eigenvector.
    pub first_row: Vec<f64>,
    /// `W_i` (`N × (n_x + m + N·p)`): the columns acting on `x̂`, on `D u(k−1)` and on the preview.
    pub projection: Mat,
}

/// The per-input eigendecomposition of a tracking problem whose Hessian splits by input.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct InputSplit {
    m: usize,
    horizon: usize,
    /// `2 r_i`, the ridge of input `i` (R diagonal).
    ridge: Vec<f64>,
    /// Eigenvalues of `G_i` (input-major, `N` per input), clamped at 0.
    lambda: Vec<f64>,
    /// `V_i[0, k]`: the first row of each `V_i` (the `Δu_i(0)` entry of each eigenvector).
    v0: Vec<f64>,
    /// `W_i = 2Σ U_iᵀ B` (`= V_iᵀ [F_x | F_u | F_r | F_r_held]_i`), per input `N × stride`,
    /// column-major (one column of `N` values per entry of `w′`: the step is a sum of columns).
    w: Vec<f64>,
    nx: usize,
    nr: usize,
    nh: usize,
    stride: usize,
    /// `min_k λ_k` and `max_k λ_k` per input, for the condition check.
    lambda_range: Vec<(f64, f64)>,
    /// `V_i` per input, `N × N` column-major (the constrained split, `split_qp`).
    pub(super) v: Vec<f64>,
    /// `C_i = L V_i` per input (`L` the lower-triangular ones: row `j` gives `u_i(j) − u_i(k−1)`
    /// in the coordinates `Vᵀ ΔU_i`), `N × N` row-major.
    pub(super) c: Vec<f64>,
    /// Whether every `V_i` is a whole basis (`N` modes; a short least-squares matrix has fewer,
    /// and the constrained split then declines).
    pub(super) complete: bool,
    /// Per input, the entries of `w′` whose column of `W_i` is not structurally zero (an entry
    /// that reaches only residual rows the input does not drive: the other axis's states and
    /// references), ascending.
    live: Vec<Vec<usize>>,
}

impl InputSplit {
    /// The split of `qp` (condensed from `model`) when its Hessian has no cross-input entry and
    /// `R` is diagonal and positive; `None` otherwise (the caller rebuilds and refactorises as
    /// before). Each block comes from the SVD of its weighted least-squares matrix
    /// `A_i = U Σ Vᵀ` (`G_i = 2 A_iᵀA_i`), and the linear term from `Uᵀ b`, not from `F = 2Aᵀb`:
    /// the small-σ directions then keep the least-squares accuracy (`√κ(H)·ε`, as the QR of the
    /// nominal gains) instead of the normal equations' `κ(H)·ε`.
    pub(crate) fn of(qp: &TrackingQp, model: &PredictionModel) -> Option<Self> {
        let (m, horizon) = (qp.ninputs(), qp.horizon());
        let h = qp.hessian();
        let weights = qp.weights();
        let r = &weights.r;
        let dim = m * horizon;
        if m == 0 || horizon == 0 || h.nrows() != dim || r.nrows() != m {
            return None;
        }
        // a diagonal R with a positive (and not NaN) ridge on every input
        let diagonal = (0..m).all(|i| (0..m).all(|j| i == j || r[(i, j)] == 0.0));
        if !diagonal || (0..m).any(|i| r[(i, i)].partial_cmp(&0.0) != Some(Ordering::Greater)) {
            return None;
        }
        let crossed = (0..dim).any(|j| (0..dim).any(|i| i % m != j % m && h[(i, j)] != 0.0));
        if crossed || !h.iter().all(|v| v.is_finite()) {
            return None;
        }
        let p = model.n_controlled();
        let qw = check_weight("Q_z", &weights.q_z, p).ok()?;
        let pw = check_weight("P_z", &weights.p_z, p).ok()?;
        let (nx, nr, nh) = (qp.f_x().ncols(), qp.f_r().ncols(), qp.f_r_held().ncols());
        if nr != horizon * p || nh != p || qp.f_u().ncols() != m {
            return None;
        }
        let stride = nx + m + nr + nh;
        // the weighted residual of step t is S_t (z_free(t) x + Ψ_t D u_prev − r(t+1)) plus the
        // effect of ΔU: one row block per step, S_t = W_t^{1/2}
        let psi = step_responses(model, horizon);
        let zfree = free_outputs(model, horizon);
        let last = horizon - 1;
        let sq = |t: usize| if t == last { &pw.s } else { &qw.s };
        let offsets: Vec<usize> = (0..=horizon)
            .scan(0, |acc, t| {
                let o = *acc;
                if t < horizon {
                    *acc += sq(t).nrows();
                }
                Some(o)
            })
            .collect();
        let rows = offsets[horizon];
        let mut b = Mat::zeros(rows, stride);
        for t in 0..horizon {
            let (st, o, k) = (sq(t), offsets[t], sq(t).nrows());
            b.view_mut((o, 0), (k, nx)).copy_from(&mul(st, &zfree[t]));
            b.view_mut((o, nx), (k, m)).copy_from(&mul(st, &psi[t]));
            b.view_mut((o, nx + m + t * p), (k, p)).copy_from(&(-st));
            b.view_mut((o, nx + m + nr), (k, p)).copy_from(&(-st));
        }
        let mut split = Self {
            m,
            horizon,
            ridge: (0..m).map(|i| 2.0 * r[(i, i)]).collect(),
            lambda: Vec::with_capacity(dim),
            v0: Vec::with_capacity(dim),
            w: Vec::with_capacity(dim * stride),
            nx,
            nr,
            nh,
            stride,
            lambda_range: Vec::with_capacity(m),
            v: Vec::with_capacity(dim * horizon),
            c: Vec::with_capacity(dim * horizon),
            complete: true,
            live: Vec::with_capacity(m),
        };
        for i in 0..m {
            let mut a = Mat::zeros(rows, horizon);
            for j in 0..horizon {
                for t in j..horizon {
                    let blk = mul(sq(t), &psi[t - j].columns(i, 1).into_owned());
                    a.view_mut((offsets[t], j), (blk.nrows(), 1))
                        .copy_from(&blk);
                }
            }
            // the columns of B that touch only rows where A_i is zero: U's columns span A_i's
            // range, so their W_i columns are zero exactly (set so, and skipped per step)
            let seen: Vec<bool> = (0..rows)
                .map(|r| a.row(r).iter().any(|v| *v != 0.0))
                .collect();
            let live: Vec<usize> = (0..stride)
                .filter(|&c| (0..rows).any(|r| seen[r] && b[(r, c)] != 0.0))
                .collect();
            let svd = nalgebra::SVD::try_new(a, true, true, f64::EPSILON, 10_000)?;
            let (u, vt) = (svd.u?, svd.v_t?);
            let sigma = svd.singular_values;
            // G_i = 2 AᵀA = V (2Σ²) Vᵀ and F_i w = 2 Aᵀ b = V (2Σ Uᵀ b): store λ = 2σ² and
            // W_i = 2Σ Uᵀ B, so the first move is −d Σ_k V[0,k] (W_i w')_k / (d²λ_k + 2r)
            let mut w_i = u.tr_mul(&b);
            for (k, mut row) in w_i.row_iter_mut().enumerate() {
                row *= 2.0 * sigma[k];
            }
            for c in 0..stride {
                if live.binary_search(&c).is_err() {
                    w_i.column_mut(c).fill(0.0);
                }
            }
            split.live.push(live);
            let lambda: Vec<f64> = sigma.iter().map(|s| 2.0 * s * s).collect();
            let lo = lambda.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = lambda.iter().copied().fold(0.0, f64::max);
            split.lambda_range.push((lo, hi));
            split.lambda.extend(&lambda);
            split.v0.extend(vt.column(0).iter());
            // V (N × modes) by columns, zero columns for the padded modes; C = L V by rows
            let modes_v = vt.nrows();
            split.complete &= modes_v == horizon;
            for k in 0..horizon {
                if k < modes_v {
                    split.v.extend(vt.row(k).iter());
                } else {
                    split.v.extend(std::iter::repeat_n(0.0, horizon));
                }
            }
            let mut acc = vec![0.0; horizon];
            for j in 0..horizon {
                for (k, a) in acc.iter_mut().enumerate() {
                    if k < modes_v {
                        *a += vt[(k, j)];
                    }
                }
                split.c.extend(&acc);
            }
            // a thin SVD of a short A (fewer rows than N) has fewer than N directions: pad with
            // zero modes (λ = 0, no effect on the first move)
            let modes = lambda.len();
            for _ in modes..horizon {
                split.lambda.push(0.0);
                split.v0.push(0.0);
            }
            for c in 0..stride {
                split.w.extend(w_i.column(c).iter());
                split.w.extend(std::iter::repeat_n(0.0, horizon - modes));
            }
        }
        if !split
            .w
            .iter()
            .chain(&split.v0)
            .chain(&split.c)
            .all(|v| v.is_finite())
        {
            return None;
        }
        Some(split)
    }

    /// Heap bytes (memory accounting).
    pub(crate) fn heap_bytes(&self) -> usize {
        8 * (self.ridge.len() + self.lambda.len() + self.v0.len() + self.w.len())
            + 8 * (self.v.len() + self.c.len())
            + 16 * self.lambda_range.len()
            + 8 * self.live.iter().map(Vec::len).sum::<usize>()
    }

    /// `t = W_i w′` of input `i` with `w′ = [x; D u_prev; r]` (sizes checked by the caller), as a
    /// sum of the live columns (no reduction in the inner loop: it vectorises).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn projected_into(
        &self,
        i: usize,
        d: &[f64],
        x: &[f64],
        u_prev: &[f64],
        r: &[f64],
        held: bool,
        t: &mut [f64],
    ) {
        let n = self.horizon;
        let cols = &self.w[i * n * self.stride..(i + 1) * n * self.stride];
        t.iter_mut().for_each(|v| *v = 0.0);
        for &c in &self.live[i] {
            let v = self.w_prime(c, d, x, u_prev, r, held);
            if v != 0.0 {
                super::kernels::axpy(v, &cols[c * n..(c + 1) * n], t);
            }
        }
    }

    /// Entry `c` of `w′ = [x; D u_prev; r_preview; r_held]` (the preview's or the held
    /// reference's entries are 0 for the other kind).
    #[inline]
    pub(super) fn w_prime(
        &self,
        c: usize,
        d: &[f64],
        x: &[f64],
        u_prev: &[f64],
        r: &[f64],
        held: bool,
    ) -> f64 {
        let (nx, m, nr) = (self.nx, self.m, self.nr);
        if c < nx {
            x[c]
        } else if c < nx + m {
            d[c - nx] * u_prev[c - nx]
        } else if c < nx + m + nr {
            if held {
                0.0
            } else {
                r[c - nx - m]
            }
        } else if held {
            r[c - nx - m - nr]
        } else {
            0.0
        }
    }

    /// The live entries of `w′` for input `i` and the matching columns of `W_i` (column-major,
    /// `N` each): what a per-input map built from `W_i` needs.
    pub(super) fn live_columns(&self, i: usize) -> (&[usize], &[f64]) {
        let n = self.horizon;
        (
            &self.live[i],
            &self.w[i * n * self.stride..(i + 1) * n * self.stride],
        )
    }

    /// Sizes of `x`, a preview and a held reference.
    pub(super) fn sizes(&self) -> (usize, usize, usize) {
        (self.nx, self.nr, self.nh)
    }

    /// `2 r_i` and the eigenvalues `λ` of input `i`'s block.
    pub(super) fn block(&self, i: usize) -> (f64, &[f64]) {
        let n = self.horizon;
        (self.ridge[i], &self.lambda[i * n..(i + 1) * n])
    }

    /// Inputs m.
    pub(super) fn ninputs(&self) -> usize {
        self.m
    }

    /// Whether every block `d_i² G_i + 2 r_i I` has `κ₂·ε ≤ limit` ([`QP_MAX_KAPPA_EPS`]).
    pub(super) fn accurate_for(&self, d: &[f64], limit: f64) -> bool {
        d.iter()
            .zip(&self.lambda_range)
            .zip(&self.ridge)
            .all(|((di, (lo, hi)), ridge)| {
                let d2 = di * di;
                let kappa = (d2 * hi + ridge) / (d2 * lo + ridge);
                kappa.is_finite() && kappa * f64::EPSILON <= limit
            })
    }

    /// `Δu(0) = −[H(D)⁻¹ q(D)]_{u(0)}` for `B_nk·diag(d)` (the scheduled first move, eq. 16 with
    /// `q(D) = D̄ (F_x x + F_u D u_prev + F_r r)`), into `out` (m) without allocation; `held`: `r`
    /// is `p` values held over the horizon; `t` is scratch of `N` values. `Ok(false)` when a
    /// block is too ill-conditioned for this route (then nothing is written to `out`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn increment_into(
        &self,
        d: &[f64],
        x: &[f64],
        u_prev: &[f64],
        r: &[f64],
        held: bool,
        t: &mut [f64],
        out: &mut [f64],
    ) -> Result<bool, MpcError> {
        let (m, n) = (self.m, self.horizon);
        check_vec("gain factors", d, m)?;
        check_vec("x", x, self.nx)?;
        check_vec("u_prev", u_prev, m)?;
        check_vec("reference", r, if held { self.nh } else { self.nr })?;
        check_vec("scratch", t, n)?;
        check_vec("out", out, m)?;
        if !self.accurate_for(d, QP_MAX_KAPPA_EPS) {
            return Ok(false);
        }
        for (i, o) in out.iter_mut().enumerate() {
            self.projected_into(i, d, x, u_prev, r, held, t);
            let (di, ridge) = (d[i], self.ridge[i]);
            let d2 = di * di;
            let (lambda, v0) = (
                &self.lambda[i * n..(i + 1) * n],
                &self.v0[i * n..(i + 1) * n],
            );
            let acc: f64 = t
                .iter()
                .zip(lambda.iter().zip(v0))
                .map(|(tk, (lk, vk))| vk * tk / (d2 * lk + ridge))
                .sum();
            *o = -di * acc;
        }
        Ok(true)
    }

    /// The blocks as [`InputBlock`]s (the held-reference columns left out: a held reference is
    /// the preview `1_N ⊗ r`).
    pub(crate) fn blocks(&self) -> Vec<InputBlock> {
        let (n, cols) = (self.horizon, self.nx + self.m + self.nr);
        (0..self.m)
            .map(|i| {
                let w = &self.w[i * n * self.stride..][..n * cols];
                InputBlock {
                    ridge: self.ridge[i],
                    eigenvalues: self.lambda[i * n..(i + 1) * n].to_vec(),
                    first_row: self.v0[i * n..(i + 1) * n].to_vec(),
                    projection: Mat::from_column_slice(n, cols, w),
                }
            })
            .collect()
    }

    /// Horizon N (the length of the scratch [`increment_into`](Self::increment_into) needs).
    pub(crate) fn horizon(&self) -> usize {
        self.horizon
    }
}
