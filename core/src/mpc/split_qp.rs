//! The scheduled input-box QP without a rebuild (docs/method.md §9.2): when the tracking Hessian
//! splits by input ([`InputSplit`]), the box rows `lo ≤ u_i(j) ≤ hi` are per input too, so the QP
//! of a step is `m` independent `N`-variable QPs. In the coordinates `y = V_iᵀ ΔU_i` each has the
//! diagonal Hessian `h = d_i² λ + 2 r_i` and the rows `u_i(j) − u_i(k−1) = c_jᵀ y` (`C_i = L V_i`,
//! computed once), and a dual active-set method (Goldfarb–Idnani, as DAQP) solves it from the
//! previous step's active rows shifted one step: the Gram matrix `C_W h⁻¹ C_Wᵀ` of the working
//! set is small, grown by one row per added limit, refactorised only when a limit leaves.
//! Nothing of size `N·m` is factorised. An answer is returned only when it is certified (every
//! limit met to [`CERTIFY_TOL`], the active ones tight to it, every multiplier `≥ 0`); otherwise
//! `None`, and the law takes its ordinary route.

use super::split::{InputSplit, QP_MAX_KAPPA_EPS};

/// A limit violated by more than this (absolute, in input units) enters the working set.
const ADD_TOL: f64 = 1e-11;
/// Violated limits within this fraction of the largest violation enter the working set with it:
/// on the aggressive run the per-step p99 drops from 136 µs to 88 µs (the median unchanged, 25 µs;
/// fastest of 7 replays per step, 0.3 / 0.4 / 0.6 / 0.7 measured 112 / 102 / 93 / 92 µs).
const ADD_FRACTION: f64 = 0.5;
/// The certificate: limits met, and the active ones tight, to this (absolute, input units).
const CERTIFY_TOL: f64 = 1e-9;
/// Relative pivot below which the Gram matrix is taken as singular.
const PIVOT_TOL: f64 = 1e-13;

/// What a certified split answer was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct SplitAnswer {
    /// Working-set changes over all inputs.
    pub iterations: u32,
    /// Every input's unconstrained optimum met its limits (nothing active).
    pub unconstrained: bool,
}

/// The buffers of the split QP and the final active rows of the last answer (for the hot start).
#[derive(Clone, Debug)]
pub(crate) struct SplitQpWork {
    n: usize,
    m: usize,
    t: Vec<f64>,
    h: Vec<f64>,
    inv_h: Vec<f64>,
    y0: Vec<f64>,
    y: Vec<f64>,
    g0: Vec<f64>,
    g: Vec<f64>,
    w: Vec<f64>,
    /// Working set: (row, side `+1` upper / `−1` lower).
    set: Vec<(usize, i8)>,
    lam: Vec<f64>,
    lam_star: Vec<f64>,
    rhs: Vec<f64>,
    /// Whether row `j` is in the working set.
    member: Vec<bool>,
    /// The working set's Gram matrix (lower triangle, row-major `N × N`), kept as members come
    /// and go so that a removal refactorises without new dot products.
    gm: Vec<f64>,
    /// `c_jᵀ h⁻¹ c_l` by row pair (lower triangle, per input `N × N`), valid while the input's
    /// gain factor (so its `h`) stays the same: a saturated input keeps its factor, and the
    /// shifted working set then finds most of its Gram entries already computed.
    pairs: Vec<f64>,
    /// The stamp each entry of `pairs` was computed under.
    pair_stamp: Vec<u32>,
    /// Per input: the stamp of its current `h`, and the gain factor it was taken for.
    stamp: Vec<(u32, f64)>,
    /// The input being solved.
    input: usize,
    /// Lower-triangular Cholesky factor of the working set's Gram matrix, row-major `N × N`.
    chol: Vec<f64>,
    /// Final sides of the last answer, input-major (`i·N + j`).
    sides: Vec<i8>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// `1 / chol[a][a]`.
    inv_diag: Vec<f64>,
    /// Whether `g0[j]` is computed this solve (a hot start computes the rows it needs).
    g0_ok: Vec<bool>,
    /// Per input, the data of a fixed gain factor ([`Frozen`]; only without a schedule).
    frozen: Vec<Option<Frozen>>,
    /// Whether [`Frozen`] data are built (the QP has no schedule: `d = 1` at every step).
    fixed: bool,
    /// The last certified step's `x`, `u(k−1)`, `r`, `d` (its linear term on request).
    last: (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>),
}

/// What a fixed gain factor `d_i` lets a step skip: the whole Gram matrix of the rows and the map
/// from `w′` to the unconstrained row values, so no `N × N` product remains in the step.
#[derive(Clone, Debug)]
struct Frozen {
    /// The gain factor these are for.
    d: f64,
    /// `C h⁻¹ Cᵀ`, `N × N` row-major.
    p: Vec<f64>,
    /// `−d C h⁻¹ W_c` for each live column `c` of `W_i` (`N` each): `g0 = Σ_c w′_c (·)`.
    g0map: Vec<f64>,
}

impl Frozen {
    /// The data of input `i` at gain factor `d` (`O(N³ + N²·live)`, once).
    fn new(split: &InputSplit, i: usize, d: f64) -> Self {
        let n = split.horizon();
        let c = &split.c[i * n * n..(i + 1) * n * n];
        let (ridge, lambda) = split.block(i);
        let inv_h: Vec<f64> = lambda.iter().map(|l| 1.0 / (d * d * l + ridge)).collect();
        let mut p = vec![0.0; n * n];
        for j in 0..n {
            for l in 0..=j {
                let v = weighted_dot(&c[j * n..(j + 1) * n], &c[l * n..(l + 1) * n], &inv_h);
                p[j * n + l] = v;
                p[l * n + j] = v;
            }
        }
        let (live, w) = split.live_columns(i);
        let mut g0map = vec![0.0; live.len() * n];
        let mut y = vec![0.0; n];
        for (k, &col) in live.iter().enumerate() {
            for ((yk, wk), ih) in y.iter_mut().zip(&w[col * n..(col + 1) * n]).zip(&inv_h) {
                *yk = -d * wk * ih;
            }
            for j in 0..n {
                g0map[k * n + j] = dot(&c[j * n..(j + 1) * n], &y);
            }
        }
        Self { d, p, g0map }
    }
}

impl SplitQpWork {
    /// Buffers for `split`'s sizes, no active rows remembered; `fixed`: the QP has no schedule
    /// (every step at `d = 1`), so the per-input [`Frozen`] data pay off.
    pub(crate) fn new(split: &InputSplit, fixed: bool) -> Self {
        let (n, m) = (split.horizon(), split.ninputs());
        Self {
            n,
            m,
            t: vec![0.0; n],
            h: vec![0.0; n],
            inv_h: vec![0.0; n],
            y0: vec![0.0; n],
            y: vec![0.0; n],
            g0: vec![0.0; n],
            g: vec![0.0; n],
            w: vec![0.0; n],
            set: Vec::with_capacity(n),
            lam: Vec::with_capacity(n),
            lam_star: vec![0.0; n],
            rhs: vec![0.0; n],
            member: vec![false; n],
            gm: vec![0.0; n * n],
            pairs: vec![0.0; m * n * n],
            pair_stamp: vec![0; m * n * n],
            stamp: vec![(0, f64::NAN); m],
            input: 0,
            chol: vec![0.0; n * n],
            sides: vec![0; n * m],
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            inv_diag: vec![0.0; n],
            g0_ok: vec![false; n],
            frozen: vec![None; m],
            fixed,
            last: (Vec::new(), Vec::new(), Vec::new(), Vec::new()),
        }
    }

    /// The linear term `q(D)` (time-major, `N·m`) of the last certified step, which the step
    /// itself does not form (it is for the record): `q_i = d_i V_i W_i w′`.
    pub(crate) fn linear_term_into(&self, split: &InputSplit, q: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let (x, u_prev, r, d) = &self.last;
        if q.len() != n * m || d.len() != m {
            return;
        }
        let held = r.len() != split.sizes().1;
        let mut t = vec![0.0; n];
        for i in 0..m {
            split.projected_into(i, d, x, u_prev, r, held, &mut t);
            let v = &split.v[i * n * n..(i + 1) * n * n];
            for j in 0..n {
                q[j * m + i] = 0.0;
            }
            for (k, tk) in t.iter().enumerate() {
                let tk = d[i] * tk;
                for (j, vjk) in v[k * n..(k + 1) * n].iter().enumerate() {
                    q[j * m + i] += vjk * tk;
                }
            }
        }
    }

    /// Forget the remembered active rows (the next solve starts from an empty working set).
    pub(crate) fn forget(&mut self) {
        self.sides.iter_mut().for_each(|s| *s = 0);
    }

    /// Solve the scheduled box QP of one step for the gain factors `d` (see the module
    /// documentation). `lower`/`upper`: the absolute limits of `u(0..N−1)` (time-major, `N·m`).
    /// On success writes the decision `ΔU`, the inputs `u(0..N−1)` and the signed row multipliers
    /// (`> 0` upper, `< 0` lower), all time-major (the linear term on request:
    /// [`linear_term_into`](Self::linear_term_into)); `None` (nothing certified, the remembered
    /// rows forgotten) otherwise.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn solve(
        &mut self,
        split: &InputSplit,
        d: &[f64],
        state: (&[f64], &[f64], &[f64]),
        lower: &[f64],
        upper: &[f64],
        out: (&mut [f64], &mut [f64], &mut [f64]),
    ) -> Option<SplitAnswer> {
        let (x, u_prev, r) = state;
        let (decision, inputs, lambda) = out;
        let (n, m) = (self.n, self.m);
        let (nx, nr, nh) = split.sizes();
        let held = r.len() != nr;
        let sizes_ok = split.horizon() == n
            && split.ninputs() == m
            && d.len() == m
            && x.len() == nx
            && u_prev.len() == m
            && r.len() == if held { nh } else { nr }
            && [lower.len(), upper.len(), decision.len()]
                .iter()
                .chain(&[inputs.len(), lambda.len()])
                .all(|&l| l == n * m);
        if !sizes_ok || !split.complete || !split.accurate_for(d, QP_MAX_KAPPA_EPS) {
            self.forget();
            return None;
        }
        let mut answer = SplitAnswer {
            iterations: 0,
            unconstrained: true,
        };
        for i in 0..m {
            match self.solve_input(split, i, d, (x, u_prev, r, held), lower, upper) {
                Some((iterations, free)) => {
                    answer.iterations += iterations;
                    answer.unconstrained &= free;
                }
                None => {
                    self.forget();
                    return None;
                }
            }
            self.write_input(i, u_prev[i], (decision, inputs, lambda));
        }
        let (lx, lu, lr, ld) = &mut self.last;
        for (dst, src) in [(lx, x), (lu, u_prev), (lr, r), (ld, d)] {
            dst.clear();
            dst.extend_from_slice(src);
        }
        Some(answer)
    }

    /// `y0` (unless frozen) and the unconstrained row values `g0` of input `i`: all of them
    /// (`all`), or none yet (a hot start computes the rows it needs, [`ensure_g0`]).
    #[allow(clippy::too_many_arguments)]
    fn unconstrained_rows(
        &mut self,
        split: &InputSplit,
        i: usize,
        d: &[f64],
        state: (&[f64], &[f64], &[f64], bool),
        all: bool,
    ) {
        let (x, u_prev, r, held) = state;
        let n = self.n;
        let c = &split.c[i * n * n..(i + 1) * n * n];
        if let Some(fz) = &self.frozen[i] {
            self.g0.iter_mut().for_each(|v| *v = 0.0);
            let (live, _) = split.live_columns(i);
            for (k, &col) in live.iter().enumerate() {
                let v = split.w_prime(col, d, x, u_prev, r, held);
                if v != 0.0 {
                    for (g, a) in self.g0.iter_mut().zip(&fz.g0map[k * n..(k + 1) * n]) {
                        *g += a * v;
                    }
                }
            }
            self.g0_ok.iter_mut().for_each(|b| *b = true);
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
        for j in 0..n {
            self.g0_ok[j] = all;
            if all {
                self.g0[j] = dot(&c[j * n..(j + 1) * n], &self.y0);
            }
        }
    }

    /// `g0[j]` computed if it is not yet.
    fn ensure_g0(&mut self, c: &[f64], j: usize) {
        if !self.g0_ok[j] {
            let n = self.n;
            self.g0[j] = dot(&c[j * n..(j + 1) * n], &self.y0);
            self.g0_ok[j] = true;
        }
    }

    /// The QP of input `i` into `g`, `set`, `lam` (and `y` unless frozen);
    /// `(iterations, unconstrained)`.
    fn solve_input(
        &mut self,
        split: &InputSplit,
        i: usize,
        d: &[f64],
        state: (&[f64], &[f64], &[f64], bool),
        lower: &[f64],
        upper: &[f64],
    ) -> Option<(u32, bool)> {
        let u_prev = state.1;
        let (n, m) = (self.n, self.m);
        let c = &split.c[i * n * n..(i + 1) * n * n];
        let di = d[i];
        self.input = i;
        if self.fixed
            && self.frozen[i]
                .as_ref()
                .is_none_or(|f| f.d.to_bits() != di.to_bits())
        {
            self.frozen[i] = Some(Frozen::new(split, i, di));
        }
        if !self.fixed {
            self.frozen[i] = None;
        }
        let (st, last) = self.stamp[i];
        if last.to_bits() != di.to_bits() {
            // a new h: the kept pairs are stale (stamp 0 is never current)
            let next = st.wrapping_add(1).max(1);
            if next < st {
                self.pair_stamp[i * n * n..(i + 1) * n * n]
                    .iter_mut()
                    .for_each(|s| *s = 0);
            }
            self.stamp[i] = (next, di);
        }
        for j in 0..n {
            self.lo[j] = lower[j * m + i] - u_prev[i];
            self.hi[j] = upper[j * m + i] - u_prev[i];
        }
        self.set.clear();
        self.lam.clear();
        self.member.iter_mut().for_each(|b| *b = false);
        // hot start: row j takes row j+1's side of the last answer (the last row repeats)
        for j in 0..n {
            let side = self.sides[i * n + (j + 1).min(n - 1)];
            let bound = if side > 0 { self.hi[j] } else { self.lo[j] };
            if side != 0 && bound.is_finite() {
                self.set.push((j, side));
                self.lam.push(0.0);
                self.member[j] = true;
            }
        }
        let cold = self.set.is_empty();
        self.unconstrained_rows(split, i, d, state, cold);
        if cold {
            if !self.g0.iter().all(|v| v.is_finite()) {
                return None;
            }
            if most_violated(&self.g0, &self.lo, &self.hi, &self.member).is_none() {
                self.y.copy_from_slice(&self.y0);
                self.g.copy_from_slice(&self.g0);
                self.sides[i * n..(i + 1) * n]
                    .iter_mut()
                    .for_each(|s| *s = 0);
                return Some((0, true));
            }
        } else {
            for a in 0..self.set.len() {
                self.ensure_g0(c, self.set[a].0);
            }
        }
        // working-set changes (reported), and passes of the loop (bounded)
        let (mut iterations, mut passes) = (0u32, 0u32);
        let limit = 4 * n as u32 + 8;
        for a in 0..self.set.len() {
            self.gram_row(c, a);
        }
        self.factor_from(0)?;
        loop {
            passes += 1;
            if passes > limit {
                return None;
            }
            self.multipliers_star();
            // the blocking multiplier on the way from lam to lam* (dual feasibility kept)
            let mut block: Option<(usize, f64)> = None;
            for (a, (&l, &ls)) in self.lam.iter().zip(&self.lam_star).enumerate() {
                if ls < 0.0 {
                    let alpha = l / (l - ls);
                    if block.is_none_or(|(_, b)| alpha < b) {
                        block = Some((a, alpha));
                    }
                }
            }
            if let Some((a, alpha)) = block {
                for (l, ls) in self.lam.iter_mut().zip(&self.lam_star) {
                    *l = (*l + alpha * (ls - *l)).max(0.0);
                }
                self.remove(a)?;
                iterations += 1;
                continue;
            }
            let k = self.set.len();
            self.lam.copy_from_slice(&self.lam_star[..k]);
            self.primal(c);
            if !self.g.iter().all(|v| v.is_finite()) {
                return None;
            }
            match most_violated(&self.g, &self.lo, &self.hi, &self.member) {
                None => break,
                Some((j, side)) => {
                    if self.set.len() == n {
                        return None;
                    }
                    // with the most violated limit, every other one violated by at least half as
                    // much enters too (each at λ = 0, so the dual stays feasible): a reference jump
                    // activates a run of rows at once
                    let worst = violation(self.g[j], self.lo[j], self.hi[j]).0;
                    let first = self.set.len();
                    self.set.push((j, side));
                    self.lam.push(0.0);
                    self.member[j] = true;
                    iterations += 1;
                    for r in 0..n {
                        let (v, sd) = violation(self.g[r], self.lo[r], self.hi[r]);
                        if !self.member[r] && v > ADD_FRACTION * worst && self.set.len() < n {
                            self.set.push((r, sd));
                            self.lam.push(0.0);
                            self.member[r] = true;
                            iterations += 1;
                        }
                    }
                    for a in first..self.set.len() {
                        self.ensure_g0(c, self.set[a].0);
                        self.gram_row(c, a);
                    }
                    self.factor_from(first)?;
                }
            }
        }
        let free = self.set.is_empty();
        self.certified().then_some((iterations, free))
    }

    /// Row `a` of the Gram matrix, `s_a s_b c_aᵀ h⁻¹ c_b` for `b ≤ a`, into the working-set
    /// copy `gm` (from the kept pairs where they are current).
    fn gram_row(&mut self, c: &[f64], a: usize) {
        let n = self.n;
        if let Some(fz) = &self.frozen[self.input] {
            let (ja, sa) = self.set[a];
            for b in 0..=a {
                let (jb, sb) = self.set[b];
                self.gm[a * n + b] = f64::from(sa) * f64::from(sb) * fz.p[ja * n + jb];
            }
            return;
        }
        let base = self.input * n * n;
        let current = self.stamp[self.input].0;
        let (ja, sa) = self.set[a];
        for b in 0..=a {
            let (jb, sb) = self.set[b];
            let (hi, lo) = if ja >= jb { (ja, jb) } else { (jb, ja) };
            let at = base + hi * n + lo;
            if self.pair_stamp[at] != current {
                let (ca, cb) = (&c[hi * n..(hi + 1) * n], &c[lo * n..(lo + 1) * n]);
                self.pairs[at] = weighted_dot(ca, cb, &self.inv_h);
                self.pair_stamp[at] = current;
            }
            self.gm[a * n + b] = f64::from(sa) * f64::from(sb) * self.pairs[at];
        }
    }

    /// Take member `a` out of the working set: its Gram row and column out of the cache, and
    /// the factor updated in `O((k − a)²)` (the rows after `a` lose their column `a`, whose
    /// entries return to the trailing block as a rank-one update).
    fn remove(&mut self, a: usize) -> Option<()> {
        let n = self.n;
        let k = self.set.len();
        self.member[self.set[a].0] = false;
        self.set.remove(a);
        self.lam.remove(a);
        let x = &mut self.w;
        for (r, xr) in x.iter_mut().enumerate().take(k - 1).skip(a) {
            *xr = self.chol[(r + 1) * n + a];
            // row r takes row r+1 without its column a (Gram matrix and factor alike)
            for b in 0..a {
                self.gm[r * n + b] = self.gm[(r + 1) * n + b];
                self.chol[r * n + b] = self.chol[(r + 1) * n + b];
            }
            for b in a..=r {
                self.gm[r * n + b] = self.gm[(r + 1) * n + b + 1];
                self.chol[r * n + b] = self.chol[(r + 1) * n + b + 1];
            }
        }
        // L22 L22ᵀ + x xᵀ by Givens steps on the trailing block (rows and columns a..k−1)
        for j in a..k - 1 {
            let d = self.chol[j * n + j];
            let r = d.hypot(x[j]);
            if !(r.is_finite() && r > 0.0) {
                return None;
            }
            let (c, s) = (r / d, x[j] / d);
            self.chol[j * n + j] = r;
            self.inv_diag[j] = 1.0 / r;
            for (i, xi) in x.iter_mut().enumerate().take(k - 1).skip(j + 1) {
                let l = (self.chol[i * n + j] + s * *xi) / c;
                *xi = c * *xi - s * l;
                self.chol[i * n + j] = l;
            }
        }
        Some(())
    }

    /// The factor's rows `start..` from the cached Gram matrix (the rows before stay).
    fn factor_from(&mut self, start: usize) -> Option<()> {
        let n = self.n;
        for a in start..self.set.len() {
            let diag = self.gm[a * n + a];
            let mut sum = 0.0;
            for b in 0..a {
                let (ra, rb) = (&self.chol[a * n..a * n + b], &self.chol[b * n..b * n + b]);
                let v = (self.gm[a * n + b] - dot(ra, rb)) * self.inv_diag[b];
                self.chol[a * n + b] = v;
                sum += v * v;
            }
            let pivot = diag - sum;
            if pivot.partial_cmp(&(PIVOT_TOL * diag)) != Some(std::cmp::Ordering::Greater) {
                return None;
            }
            let root = pivot.sqrt();
            self.chol[a * n + a] = root;
            self.inv_diag[a] = 1.0 / root;
        }
        Some(())
    }

    /// `lam* = G⁻¹ s (C_W y0 − b_W)` by the factor.
    fn multipliers_star(&mut self) {
        let n = self.n;
        let k = self.set.len();
        for (a, &(j, s)) in self.set.iter().enumerate() {
            let b = if s > 0 { self.hi[j] } else { self.lo[j] };
            self.rhs[a] = f64::from(s) * (self.g0[j] - b);
        }
        for a in 0..k {
            let mut v = self.rhs[a];
            for e in 0..a {
                v -= self.chol[a * n + e] * self.lam_star[e];
            }
            self.lam_star[a] = v * self.inv_diag[a];
        }
        for a in (0..k).rev() {
            let mut v = self.lam_star[a];
            for e in a + 1..k {
                v -= self.chol[e * n + a] * self.lam_star[e];
            }
            self.lam_star[a] = v * self.inv_diag[a];
        }
    }

    /// `y = y0 − h⁻¹ C_Wᵀ s lam` and `g = C y`; frozen: `g = g0 − C h⁻¹ C_Wᵀ s lam` from the
    /// whole Gram matrix (`y` not formed).
    fn primal(&mut self, c: &[f64]) {
        let n = self.n;
        if let Some(fz) = &self.frozen[self.input] {
            self.g.copy_from_slice(&self.g0);
            for (&(j, s), &l) in self.set.iter().zip(&self.lam) {
                let coef = f64::from(s) * l;
                if coef != 0.0 {
                    for (gk, pk) in self.g.iter_mut().zip(&fz.p[j * n..(j + 1) * n]) {
                        *gk -= coef * pk;
                    }
                }
            }
            return;
        }
        self.y.copy_from_slice(&self.y0);
        self.w.iter_mut().for_each(|v| *v = 0.0);
        for (&(j, s), &l) in self.set.iter().zip(&self.lam) {
            let coef = f64::from(s) * l;
            for (wk, ck) in self.w.iter_mut().zip(&c[j * n..(j + 1) * n]) {
                *wk += coef * ck;
            }
        }
        for ((yk, wk), ih) in self.y.iter_mut().zip(&self.w).zip(&self.inv_h) {
            *yk -= wk * ih;
        }
        for j in 0..n {
            self.g[j] = dot(&c[j * n..(j + 1) * n], &self.y);
        }
    }

    /// Every limit met, the active ones tight, every multiplier `≥ 0` and finite.
    fn certified(&self) -> bool {
        let met = self.g.iter().enumerate().all(|(j, &gj)| {
            let tol = CERTIFY_TOL * self.hi[j].abs().max(self.lo[j].abs()).max(1.0);
            gj <= self.hi[j] + tol && gj >= self.lo[j] - tol
        });
        let tight = self.set.iter().all(|&(j, s)| {
            let b = if s > 0 { self.hi[j] } else { self.lo[j] };
            (self.g[j] - b).abs() <= CERTIFY_TOL * b.abs().max(1.0)
        });
        met && tight && self.lam.iter().all(|l| l.is_finite() && *l >= 0.0)
    }

    /// Input `i`'s answer into the time-major outputs (`ΔU_i` as the differences of the rows
    /// `u_i(j) − u_i(k−1)`: `C = L V`), and its sides for the next hot start.
    fn write_input(&mut self, i: usize, u_prev: f64, out: (&mut [f64], &mut [f64], &mut [f64])) {
        let (decision, inputs, lambda) = out;
        let (n, m) = (self.n, self.m);
        let mut before = 0.0;
        for j in 0..n {
            let g = self.g[j];
            decision[j * m + i] = g - before;
            before = g;
            lambda[j * m + i] = 0.0;
            inputs[j * m + i] = u_prev + g;
        }
        let sides = &mut self.sides[i * n..(i + 1) * n];
        sides.iter_mut().for_each(|s| *s = 0);
        for (&(j, s), &l) in self.set.iter().zip(&self.lam) {
            lambda[j * m + i] = f64::from(s) * l;
            if l > 0.0 {
                sides[j] = s;
            }
        }
    }
}

/// The violation of `lo ≤ g ≤ hi` and the side it is on.
fn violation(g: f64, lo: f64, hi: f64) -> (f64, i8) {
    if g - hi > lo - g {
        (g - hi, 1)
    } else {
        (lo - g, -1)
    }
}

/// `(row, side)` of the largest violation of `lo ≤ g ≤ hi` above [`ADD_TOL`] among the rows not
/// in the working set (`member`).
fn most_violated(g: &[f64], lo: &[f64], hi: &[f64], member: &[bool]) -> Option<(usize, i8)> {
    let mut worst: Option<(usize, i8, f64)> = None;
    for (j, &gj) in g.iter().enumerate() {
        let tol = ADD_TOL * hi[j].abs().max(lo[j].abs()).max(1.0);
        let (v, side) = if gj - hi[j] > lo[j] - gj {
            (gj - hi[j], 1)
        } else {
            (lo[j] - gj, -1)
        };
        if v > tol && !member[j] && worst.is_none_or(|(_, _, w)| v > w) {
            worst = Some((j, side, v));
        }
    }
    worst.map(|(j, s, _)| (j, s))
}

/// `aᵀ b` with four accumulators (a reduction the compiler can pipeline and vectorise).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for q in 0..4 {
            acc[q] += x[q] * y[q];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// `Σ a_k b_k w_k` with four accumulators.
fn weighted_dot(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    let (ca, cb, cw) = (a.chunks_exact(4), b.chunks_exact(4), w.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .zip(cw.remainder())
        .map(|((x, y), z)| x * y * z)
        .sum();
    let mut acc = [0.0; 4];
    for ((x, y), z) in ca.zip(cb).zip(cw) {
        for q in 0..4 {
            acc[q] += x[q] * y[q] * z[q];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}
