//! The primal side of the split QP: an input's unconstrained plan and row values, the plan
//! of a dual point (`z = z0 − diag(h, w)⁻¹ R_Wᵀ s λ`, row values `R z`), and its certificate.

use super::super::kernels::{axpy, axpy_rows, dot, gemv};
use super::super::split::InputSplit;
use super::rows::{Derive, Rows};
use super::{scale_of, SplitQpWork, CERTIFY_TOL};

impl SplitQpWork {
    /// `y0`, `ε0` (unless frozen) and the unconstrained row values `g0` of input `i`: all of
    /// them (`all`), or none yet (a hot start computes the rows it needs, `ensure_g0`).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn unconstrained_rows(
        &mut self,
        split: &InputSplit,
        rows: Rows<'_>,
        i: usize,
        d: &[f64],
        state: (&[f64], &[f64], &[f64], bool),
        all: bool,
    ) {
        let (x, u_prev, r, held) = state;
        let n = self.n;
        if let Some(fz) = &self.frozen[i] {
            self.g0[..n].iter_mut().for_each(|v| *v = 0.0);
            let (live, _) = split.live_columns(i);
            for (k, &col) in live.iter().enumerate() {
                let v = split.w_prime(col, d, x, u_prev, r, held);
                if v != 0.0 {
                    axpy(v, &fz.g0map[k * n..(k + 1) * n], &mut self.g0[..n]);
                }
            }
            self.g0_ok[..n].iter_mut().for_each(|b| *b = true);
            return;
        }
        split.projected_into(i, d, x, u_prev, r, held, &mut self.t);
        let (ridge, lambda) = split.block(i);
        let di = d[i];
        for ((((h, ih), y0), t), l) in self
            .h
            .iter_mut()
            .zip(&mut self.inv_h)
            .zip(&mut self.y0)
            .zip(&self.t)
            .zip(lambda)
        {
            *h = di * di * l + ridge;
            *ih = 1.0 / *h;
            *y0 = -di * t * *ih;
        }
        // a slack's cost w·ε + ½·w·ε²: unconstrained at ε = −1
        self.eps0[..rows.s].iter_mut().for_each(|e| *e = -1.0);
        for j in 0..rows.len() {
            self.g0_ok[j] = false;
            if all {
                self.ensure_g0(rows, j);
            }
        }
    }

    /// `g0[j]` computed if it is not yet.
    pub(super) fn ensure_g0(&mut self, rows: Rows<'_>, j: usize) {
        if !self.g0_ok[j] {
            let mut v = rows.scale(j) * dot(rows.ry(j), &self.y0);
            if rows.s > 0 {
                v += dot(rows.re(j), &self.eps0[..rows.s]);
            }
            self.g0[j] = v;
            self.g0_ok[j] = true;
        }
    }

    /// `z = z0 − diag(h, w)⁻¹ R_Wᵀ s lam` and `g = R z` (rows with no finite limit left out);
    /// frozen: `g = g0 − C h⁻¹ C_Wᵀ s lam` from the whole Gram matrix (`y` not formed).
    pub(super) fn primal(&mut self, rows: Rows<'_>) {
        let n = self.n;
        if let Some(fz) = &self.frozen[self.input] {
            self.g[..n].copy_from_slice(&self.g0[..n]);
            for (&(j, s), &l) in self.set.iter().zip(&self.lam) {
                let coef = f64::from(s) * l;
                if coef != 0.0 {
                    axpy(-coef, &fz.p[j * n..(j + 1) * n], &mut self.g[..n]);
                }
            }
            return;
        }
        let s = rows.s;
        self.y.copy_from_slice(&self.y0);
        self.eps[..s].copy_from_slice(&self.eps0[..s]);
        self.w[..n].iter_mut().for_each(|v| *v = 0.0);
        self.we[..s].iter_mut().for_each(|v| *v = 0.0);
        self.terms.clear();
        for (&(j, sd), &l) in self.set.iter().zip(&self.lam) {
            let coef = f64::from(sd) * l;
            if coef != 0.0 {
                self.terms.push((j, coef * rows.scale(j)));
                for (wk, ck) in self.we[..s].iter_mut().zip(rows.re(j)) {
                    *wk += coef * ck;
                }
            }
        }
        axpy_rows(rows.y, n, &self.terms, &mut self.w[..n]);
        for ((yk, wk), ih) in self.y.iter_mut().zip(&self.w).zip(&self.inv_h) {
            *yk -= wk * ih;
        }
        for ((ek, wk), iw) in self.eps.iter_mut().zip(&self.we).zip(rows.inv_weight) {
            *ek -= wk * iw;
        }
        // the box rows (the first `N`) by one product, the output rows' input parts by another,
        // the others from them
        gemv(&rows.y[..n * n], &self.y, &mut self.g[..n]);
        let nd = rows.gamma.len() / n;
        gemv(rows.gamma, &self.g[..n], &mut self.outs[..nd]);
        for j in n..rows.len() {
            let v = match rows.derive[j] {
                Derive::Box => dot(rows.ry(j), &self.y),
                Derive::Rate(0) => self.g[0],
                Derive::Rate(t) => self.g[t] - self.g[t - 1],
                Derive::Output(r) => {
                    let slack: f64 = rows
                        .re(j)
                        .iter()
                        .zip(&self.eps[..s])
                        .map(|(c, e)| c * e)
                        .sum();
                    rows.d * self.outs[r] + slack
                }
                Derive::Slack(k) => self.eps[k],
            };
            self.g[j] = v;
        }
    }

    /// Every limit met, the active ones tight, every multiplier `≥ 0` and finite.
    pub(super) fn certified(&self, nrow: usize) -> bool {
        let met = (0..nrow).all(|j| {
            let (gj, lo, hi) = (self.g[j], self.lo[j], self.hi[j]);
            let tol = CERTIFY_TOL * scale_of(lo, hi);
            gj <= hi + tol && gj >= lo - tol
        });
        let tight = self.set.iter().all(|&(j, s)| {
            let b = if s > 0 { self.hi[j] } else { self.lo[j] };
            (self.g[j] - b).abs() <= CERTIFY_TOL * b.abs().max(1.0)
        });
        met && tight && self.lam.iter().all(|l| l.is_finite() && *l >= 0.0)
    }
}
