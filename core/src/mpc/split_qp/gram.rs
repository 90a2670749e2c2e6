//! The working set's algebra in the split QP: its Gram matrix (kept by row pair), the Cholesky
//! factor grown row by row, updated by Givens steps when a row leaves, the multipliers it gives,
//! and the dual-only step that lets a dependent row in (Goldfarb–Idnani).

use super::super::kernels::{axpy, dot, weighted_dot};
use super::rows::Rows;
use super::{SplitQpWork, PIVOT_TOL};

impl SplitQpWork {
    /// Row `a` of the Gram matrix, `s_a s_b r_aᵀ diag(h, w)⁻¹ r_b` for `b ≤ a`, into the
    /// working-set copy `gm` (from the kept pairs where they are current).
    pub(super) fn gram_row(&mut self, rows: Rows<'_>, a: usize) {
        let (nz, nr) = (self.nz, self.nr);
        let (ja, sa) = self.set[a];
        if let Some(fz) = &self.frozen[self.input] {
            let n = self.n;
            for b in 0..=a {
                let (jb, sb) = self.set[b];
                self.gm[a * nz + b] = f64::from(sa) * f64::from(sb) * fz.p[ja * n + jb];
            }
            return;
        }
        let base = self.input * nr * nr;
        let current = self.stamp[self.input].0;
        for b in 0..=a {
            let (jb, sb) = self.set[b];
            let (hi, lo) = if ja >= jb { (ja, jb) } else { (jb, ja) };
            let at = base + hi * nr + lo;
            let pair = if self.cache && self.pairs[at].1 == current {
                self.pairs[at].0
            } else {
                let mut v = rows.scale(hi)
                    * rows.scale(lo)
                    * weighted_dot(rows.ry(hi), rows.ry(lo), &self.inv_h);
                for ((x, y), w) in rows.re(hi).iter().zip(rows.re(lo)).zip(rows.inv_weight) {
                    v += x * y * w;
                }
                if self.cache {
                    self.pairs[at] = (v, current);
                }
                v
            };
            self.gm[a * nz + b] = f64::from(sa) * f64::from(sb) * pair;
        }
    }

    /// The kept pairs of the hot-start rows `cand` under a new gain factor, all at once: the
    /// rows scaled by `diag(h, w)^{-1/2}` gathered as the columns of `M`, and `MᵀM` by one
    /// matrix product (`O(k² N)` as the pairs one by one, at the product's speed).
    pub(super) fn bulk_pairs(&mut self, rows: Rows<'_>) {
        let (n, nr, s) = (self.n, self.nr, rows.s);
        let (nzi, kc) = (n + s, self.cand.len());
        self.gather.resize(nzi * kc, 0.0);
        self.bulk.resize(kc * kc, 0.0);
        for (a, &(j, _)) in self.cand.iter().enumerate() {
            let col = &mut self.gather[a * nzi..(a + 1) * nzi];
            let sc = rows.scale(j);
            for ((ck, rk), ih) in col[..n].iter_mut().zip(rows.ry(j)).zip(&self.inv_h) {
                *ck = sc * rk * ih.sqrt();
            }
            for ((ck, rk), iw) in col[n..].iter_mut().zip(rows.re(j)).zip(rows.inv_weight) {
                *ck = rk * iw.sqrt();
            }
        }
        // SAFETY: `gather` holds `nzi × kc` values (column-major: row stride 1, column stride
        // `nzi`), read as `Mᵀ` (kc × nzi) and `M` (nzi × kc); `bulk` holds `kc × kc` (row-major),
        // written; the three do not overlap.
        unsafe {
            let g = self.gather.as_ptr();
            matrixmultiply::dgemm(
                kc,
                nzi,
                kc,
                1.0,
                g,
                nzi as isize,
                1,
                g,
                1,
                nzi as isize,
                0.0,
                self.bulk.as_mut_ptr(),
                kc as isize,
                1,
            );
        }
        let base = self.input * nr * nr;
        let current = self.stamp[self.input].0;
        for a in 0..kc {
            let ja = self.cand[a].0;
            for b in 0..=a {
                let jb = self.cand[b].0;
                let (hi, lo) = if ja >= jb { (ja, jb) } else { (jb, ja) };
                let at = base + hi * nr + lo;
                self.pairs[at] = (self.bulk[a * kc + b], current);
            }
        }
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

    /// Factor row `a` from the cached Gram matrix (rows before it factored); false when its
    /// pivot is not positive (the row depends on those before it).
    pub(super) fn factor_row(&mut self, a: usize) -> bool {
        let nz = self.nz;
        let diag = self.gm[a * nz + a];
        let mut sum = 0.0;
        for b in 0..a {
            let (ra, rb) = (
                &self.chol[a * nz..a * nz + b],
                &self.chol[b * nz..b * nz + b],
            );
            let v = (self.gm[a * nz + b] - dot(ra, rb)) * self.inv_diag[b];
            self.chol[a * nz + b] = v;
            sum += v * v;
        }
        let pivot = diag - sum;
        if pivot.partial_cmp(&(PIVOT_TOL * diag)) != Some(std::cmp::Ordering::Greater) {
            return false;
        }
        let root = pivot.sqrt();
        self.chol[a * nz + a] = root;
        self.inv_diag[a] = 1.0 / root;
        true
    }

    /// Take member `a` out of the working set: its Gram row and column out of the cache, and
    /// the factor updated in `O((k − a)²)` (the rows after `a` lose their column `a`, whose
    /// entries return to the trailing block as a rank-one update).
    pub(super) fn remove(&mut self, a: usize) -> Option<()> {
        let nz = self.nz;
        let k = self.set.len();
        self.member[self.set[a].0] = false;
        self.set.remove(a);
        self.lam.remove(a);
        let x = &mut self.w;
        for (r, xr) in x.iter_mut().enumerate().take(k - 1).skip(a) {
            *xr = self.chol[(r + 1) * nz + a];
            // row r takes row r+1 without its column a (Gram matrix and factor alike)
            for b in 0..a {
                self.gm[r * nz + b] = self.gm[(r + 1) * nz + b];
                self.chol[r * nz + b] = self.chol[(r + 1) * nz + b];
            }
            for b in a..=r {
                self.gm[r * nz + b] = self.gm[(r + 1) * nz + b + 1];
                self.chol[r * nz + b] = self.chol[(r + 1) * nz + b + 1];
            }
        }
        // L22 L22ᵀ + x xᵀ by Givens steps on the trailing block (rows and columns a..k−1)
        for j in a..k - 1 {
            let d = self.chol[j * nz + j];
            let r = (d * d + x[j] * x[j]).sqrt();
            if !(r.is_finite() && r > 0.0) {
                return None;
            }
            let (c, s) = (r / d, x[j] / d);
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

    /// `lam* = G⁻¹ s (R_W z0 − b_W)` by the factor.
    pub(super) fn multipliers_star(&mut self) {
        let nz = self.nz;
        let k = self.set.len();
        for (a, &(j, s)) in self.set.iter().enumerate() {
            let b = if s > 0 { self.hi[j] } else { self.lo[j] };
            self.rhs[a] = f64::from(s) * (self.g0[j] - b);
        }
        // L x = rhs by rows (dot products), then Lᵀ λ = x by rows of L as axpys (no chain of
        // dependent subtractions down a strided column)
        for a in 0..k {
            let v = self.rhs[a] - dot(&self.chol[a * nz..a * nz + a], &self.lam_star[..a]);
            self.lam_star[a] = v * self.inv_diag[a];
        }
        for a in (0..k).rev() {
            let x = self.lam_star[a] * self.inv_diag[a];
            self.lam_star[a] = x;
            axpy(-x, &self.chol[a * nz..a * nz + a], &mut self.lam_star[..a]);
        }
    }
}
