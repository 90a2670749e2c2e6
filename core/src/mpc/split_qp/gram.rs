//! The working set's algebra in the split QP: its Gram matrix (kept by row pair), the Cholesky
//! factor grown row by row, updated by Givens steps when a row leaves, the multipliers it gives,
//! and the dual-only step that lets a dependent row in (Goldfarb–Idnani).

use super::super::kernels::{
    axpy, backward_rows, cholesky_upper_skip, dot, forward_rows, gemv_idx, gram_upper, weighted_dot,
};
use super::rows::Rows;
use super::{SplitQpWork, BULK_GRAM, PIVOT_TOL};

impl SplitQpWork {
    /// The Gram entry `r_jaᵀ diag(h, w)⁻¹ r_jb` of rows `ja`, `jb` (no sides): from the frozen
    /// Gram matrix, the kept pairs where they are current, or computed (and kept).
    fn pair(&mut self, rows: Rows<'_>, ja: usize, jb: usize) -> f64 {
        if let Some(v) = self.known_pair(ja, jb) {
            return v;
        }
        let v =
            rows.scale(ja) * rows.scale(jb) * weighted_dot(rows.ry(ja), rows.ry(jb), &self.inv_h)
                + slack_part(rows, ja, jb);
        self.keep_pair(ja, jb, v);
        v
    }

    /// Keep the Gram entry `v` of rows `ja`, `jb`, computed under the input's current `h`.
    fn keep_pair(&mut self, ja: usize, jb: usize, v: f64) {
        if self.cache {
            let (hi, lo) = if ja >= jb { (ja, jb) } else { (jb, ja) };
            let at = self.input * self.nr * self.nr + hi * self.nr + lo;
            self.pairs[at] = (v, self.stamp[self.input].0);
        }
    }

    /// The Gram entry of rows `ja`, `jb` if it is at hand: frozen, among the hot start's, or
    /// kept and current.
    fn known_pair(&self, ja: usize, jb: usize) -> Option<f64> {
        if let Some(fz) = &self.frozen[self.input] {
            return Some(fz.p[ja * self.n + jb]);
        }
        let (pa, pb) = (self.pos[ja], self.pos[jb]);
        if pa != u32::MAX && pb != u32::MAX {
            // both hot-start rows: their signed entry in `bulk` (strict lower triangle, or
            // the diagonal kept in `diag0`)
            let (pa, pb) = (pa as usize, pb as usize);
            let kc = self.cand.len();
            let signed = match pa.cmp(&pb) {
                std::cmp::Ordering::Equal => self.diag0[pa],
                std::cmp::Ordering::Greater => self.bulk[pa * kc + pb],
                std::cmp::Ordering::Less => self.bulk[pb * kc + pa],
            };
            return Some(signed * f64::from(self.cand[pa].1) * f64::from(self.cand[pb].1));
        }
        let nr = self.nr;
        let (hi, lo) = if ja >= jb { (ja, jb) } else { (jb, ja) };
        let at = self.input * nr * nr + hi * nr + lo;
        (self.cache && self.pairs[at].1 == self.stamp[self.input].0).then(|| self.pairs[at].0)
    }

    /// Row `a` of the Gram matrix, `s_a s_b r_aᵀ diag(h, w)⁻¹ r_b` for `b ≤ a`, into the
    /// row buffer `grow`: the entries not kept computed together, as one product of their rows
    /// with `diag(h)⁻¹ r_a`.
    pub(super) fn gram_row(&mut self, rows: Rows<'_>, a: usize) {
        let (ja, sa) = self.set[a];
        self.miss.clear();
        for b in 0..=a {
            let (jb, sb) = self.set[b];
            match self.known_pair(ja, jb) {
                Some(v) => self.grow[b] = f64::from(sa) * f64::from(sb) * v,
                None => self.miss.push(b),
            }
        }
        if self.miss.is_empty() {
            return;
        }
        let n = self.n;
        let sc = rows.scale(ja);
        for ((t, r), ih) in self.scaled.iter_mut().zip(rows.ry(ja)).zip(&self.inv_h) {
            *t = sc * r * ih;
        }
        self.miss_rows.clear();
        self.miss_rows
            .extend(self.miss.iter().map(|&b| self.set[b].0));
        let cnt = self.miss.len();
        gemv_idx(
            rows.y,
            n,
            &self.miss_rows,
            &self.scaled[..n],
            &mut self.miss_val[..cnt],
        );
        for t in 0..cnt {
            let (b, jb) = (self.miss[t], self.miss_rows[t]);
            let v = rows.scale(jb) * self.miss_val[t] + slack_part(rows, ja, jb);
            self.keep_pair(ja, jb, v);
            self.grow[b] = f64::from(sa) * f64::from(self.set[b].1) * v;
        }
    }

    /// The hot start's rows `cand` into the (empty) working set at their multipliers, each kept
    /// only if independent of those kept before it (as [`try_push`](Self::try_push) one by
    /// one, at most `nvar`). Their signed Gram matrix `S R_C diag(h, w)⁻¹ R_Cᵀ S` into `bulk`:
    /// with at least [`BULK_GRAM`] rows (and no frozen Gram) by one matrix product of the rows
    /// scaled by `diag(h, w)^{-1/2}` and their sides, gathered as the columns of `M`, else from
    /// the pairs; then factored at once, right-looking on its upper triangle `U = Lᵀ` (its
    /// strict lower triangle and `diag0` keep the Gram entries for [`pair`](Self::pair)).
    pub(super) fn hot_factor(&mut self, rows: Rows<'_>, nvar: usize) {
        let (n, s, kc) = (self.n, rows.s, self.cand.len());
        self.bulk.resize(kc * kc, 0.0);
        if kc >= BULK_GRAM && self.frozen[self.input].is_none() {
            let nzi = n + s;
            let kcp = kc.div_ceil(4) * 4;
            self.gather.clear();
            self.gather.resize(nzi * kcp, 0.0);
            // (the scaling's square roots once, in `w`)
            for (r, ih) in self.w[..n].iter_mut().zip(&self.inv_h) {
                *r = ih.sqrt();
            }
            for (a, &(j, side, _)) in self.cand.iter().enumerate() {
                let sc = f64::from(side) * rows.scale(j);
                for (k, (rk, r)) in rows.ry(j).iter().zip(&self.w[..n]).enumerate() {
                    self.gather[k * kcp + a] = sc * rk * r;
                }
                let se = f64::from(side);
                for (k, (rk, iw)) in rows.re(j).iter().zip(rows.inv_weight).enumerate() {
                    self.gather[(n + k) * kcp + a] = se * rk * iw.sqrt();
                }
            }
            gram_upper(&self.gather, nzi, kcp, kc, &mut self.bulk);
            for a in 0..kc {
                for b in 0..a {
                    self.bulk[a * kc + b] = self.bulk[b * kc + a];
                }
            }
        } else {
            for a in 0..kc {
                let (ja, sa, _) = self.cand[a];
                for b in 0..=a {
                    let (jb, sb, _) = self.cand[b];
                    let v = f64::from(sa) * f64::from(sb) * self.pair(rows, ja, jb);
                    self.bulk[a * kc + b] = v;
                    self.bulk[b * kc + a] = v;
                }
            }
        }
        self.diag0.clear();
        self.diag0.extend((0..kc).map(|a| self.bulk[a * kc + a]));
        for (a, &(j, _, _)) in self.cand.iter().enumerate() {
            self.pos[j] = a as u32;
        }
        cholesky_upper_skip(
            &mut self.bulk,
            kc,
            &self.diag0,
            PIVOT_TOL,
            nvar,
            &mut self.kept,
        );
        // L = Uᵀ over the kept rows, into the factor
        let nz = self.nz;
        for p in 0..self.kept.len() {
            let bp = self.kept[p];
            let (j, side, lam) = self.cand[bp];
            self.set.push((j, side));
            self.lam.push(lam);
            self.member[j] = true;
            self.ensure_g0(rows, j);
            for q in 0..p {
                self.chol[p * nz + q] = self.bulk[self.kept[q] * kc + bp];
            }
            let root = self.bulk[bp * kc + bp];
            self.chol[p * nz + p] = root;
            self.inv_diag[p] = 1.0 / root;
        }
        let k = self.set.len();
        for a in 0..k {
            self.rhs[a] = self.rhs_of(a);
        }
        forward_rows(
            &self.chol,
            nz,
            &self.inv_diag,
            &self.rhs[..k],
            &mut self.fwd[..k],
        );
    }

    /// Forget the hot start's Gram matrix (`pos` cleared for its rows).
    pub(super) fn clear_hot(&mut self) {
        for &(j, _, _) in &self.cand {
            self.pos[j] = u32::MAX;
        }
        self.cand.clear();
    }

    /// Row `j` into the working set at side `side` with multiplier `lam`, if it is independent
    /// of the rows in (its factor row's pivot positive); false (nothing changed, but the
    /// factor row `set.len()` holds `L⁻¹` of its Gram column for [`dependent_step`](Self::dependent_step)) otherwise.
    pub(super) fn try_push(&mut self, rows: Rows<'_>, j: usize, side: i8, lam: f64) -> bool {
        self.set.push((j, side));
        self.lam.push(lam);
        self.member[j] = true;
        self.ensure_g0(rows, j);
        let a = self.set.len() - 1;
        self.gram_row(rows, a);
        // (a full set has no room: the row is dependent whatever its rounded pivot)
        if self.factor_row(a) && a < self.n + rows.s {
            self.extend_forward(a);
            return true;
        }
        self.set.pop();
        self.lam.pop();
        self.member[j] = false;
        false
    }

    /// For a row found dependent by [`try_push`](Self::try_push) (its `L⁻¹` column left in factor row `k`):
    /// its coefficients `α = L⁻ᵀ l` on the working set, the largest dual step `t` keeping every
    /// `λ_b − t α_b ≥ 0`, the multipliers moved, and the row that reached 0 removed; `None`
    /// when no `α_b > 0` (the new limit cannot be met with the others: infeasible here).
    pub(super) fn dependent_step(&mut self) -> Option<f64> {
        let (nz, k) = (self.nz, self.set.len());
        self.w[..k].copy_from_slice(&self.chol[k * nz..k * nz + k]);
        for a in (0..k).rev() {
            let x = self.w[a] * self.inv_diag[a];
            self.w[a] = x;
            axpy(-x, &self.chol[a * nz..a * nz + a], &mut self.w[..a]);
        }
        let mut block: Option<(usize, f64)> = None;
        for a in 0..k {
            let alpha = self.w[a];
            if alpha > 0.0 {
                let t = self.lam[a] / alpha;
                if block.is_none_or(|(_, b)| t < b) {
                    block = Some((a, t));
                }
            }
        }
        let (b, t) = block?;
        for a in 0..k {
            self.lam[a] = (self.lam[a] - t * self.w[a]).max(0.0);
        }
        self.lam[b] = 0.0;
        self.remove(b)?;
        Some(t)
    }

    /// Factor row `a` from its Gram row `grow` (rows before it factored); false when its
    /// pivot is not positive (the row depends on those before it).
    pub(super) fn factor_row(&mut self, a: usize) -> bool {
        let nz = self.nz;
        let diag = self.grow[a];
        let (head, row) = self.chol.split_at_mut(a * nz);
        let out = &mut row[..a];
        forward_rows(head, nz, &self.inv_diag, &self.grow[..a], out);
        let sum = dot(out, out);
        let pivot = diag - sum;
        if pivot.partial_cmp(&(PIVOT_TOL * diag)) != Some(std::cmp::Ordering::Greater) {
            return false;
        }
        let root = pivot.sqrt();
        self.chol[a * nz + a] = root;
        self.inv_diag[a] = 1.0 / root;
        true
    }

    /// Take member `a` out of the working set: the factor updated in `O((k − a)²)` (the rows after `a` lose their column `a`, whose
    /// entries return to the trailing block as a rank-one update).
    pub(super) fn remove(&mut self, a: usize) -> Option<()> {
        let nz = self.nz;
        let k = self.set.len();
        self.member[self.set[a].0] = false;
        self.set.remove(a);
        self.lam.remove(a);
        // the forward solution `L⁻¹ rhs` follows the factor: its entries after `a` move up, and
        // the removed one returns through the same rotations
        let mut v = self.fwd[a];
        self.fwd.copy_within(a + 1..k, a);
        let x = &mut self.w;
        for (r, xr) in x.iter_mut().enumerate().take(k - 1).skip(a) {
            // row r takes row r+1 without its column a
            let (to, from) = (r * nz, (r + 1) * nz);
            *xr = self.chol[from + a];
            self.chol.copy_within(from..from + a, to);
            self.chol.copy_within(from + a + 1..from + r + 2, to + a);
        }
        // L22 L22ᵀ + x xᵀ by Givens steps on the trailing block (rows and columns a..k−1)
        for j in a..k - 1 {
            let d = self.chol[j * nz + j];
            let r = (d * d + x[j] * x[j]).sqrt();
            if !(r.is_finite() && r > 0.0) {
                return None;
            }
            let (c, s) = (r / d, x[j] / d);
            let zj = self.fwd[j];
            self.fwd[j] = (d * zj + x[j] * v) / r;
            v = (d * v - x[j] * zj) / r;
            self.chol[j * nz + j] = r;
            self.inv_diag[j] = 1.0 / r;
            for (i, xi) in x.iter_mut().enumerate().take(k - 1).skip(j + 1) {
                let l = (self.chol[i * nz + j] + s * *xi) / c;
                *xi = c * *xi - s * l;
                self.chol[i * nz + j] = l;
            }
        }
        Some(())
    }

    /// Row `a`'s right-hand side `s (r_a z0 − b_a)` of the multipliers.
    fn rhs_of(&self, a: usize) -> f64 {
        let (j, s) = self.set[a];
        let b = if s > 0 { self.hi[j] } else { self.lo[j] };
        f64::from(s) * (self.g0[j] - b)
    }

    /// Entry `a` of the forward solution `L⁻¹ rhs` for a member just factored at the end.
    pub(super) fn extend_forward(&mut self, a: usize) {
        let nz = self.nz;
        let v = self.rhs_of(a) - dot(&self.chol[a * nz..a * nz + a], &self.fwd[..a]);
        self.fwd[a] = v * self.inv_diag[a];
    }

    /// `lam* = G⁻¹ s (R_W z0 − b_W)`: the kept forward solution `L⁻¹ rhs` solved back by `Lᵀ`.
    pub(super) fn multipliers_star(&mut self) {
        let k = self.set.len();
        self.lam_star[..k].copy_from_slice(&self.fwd[..k]);
        backward_rows(&self.chol, self.nz, &self.inv_diag, &mut self.lam_star[..k]);
    }
}

/// The slacks' part `Σ_k e_{ja,k} e_{jb,k} / w_k` of a Gram entry.
fn slack_part(rows: Rows<'_>, ja: usize, jb: usize) -> f64 {
    rows.re(ja)
        .iter()
        .zip(rows.re(jb))
        .zip(rows.inv_weight)
        .map(|((x, y), w)| x * y * w)
        .sum()
}
