//! The scheduled input-box QP without a rebuild (docs/method.md §9.2): when the tracking Hessian
//! splits by input ([`InputSplit`]), the box rows `lo ≤ u_i(j) ≤ hi` are per input too, so the QP
//! of a step is `m` independent `N`-variable QPs. In the coordinates `y = V_iᵀ ΔU_i` each has the
//! diagonal Hessian `h = d_i² λ + 2 r_i` and the rows `u_i(j) − u_i(k−1) = c_jᵀ y` (`C_i = L V_i`,
//! computed once), and a dual active-set method (Goldfarb–Idnani, as DAQP) solves it from the
//! previous step's active rows and multipliers, each row taking those of the row one step later
//! or of itself, whichever start was the closer last step (`hot`): the Gram matrix
//! `C_W h⁻¹ C_Wᵀ` of that working set is formed and factored at once (`gram`), then grown by
//! one row per added limit and updated by rotations when one leaves. Nothing of size `N·m` is
//! factorised. An answer is returned only when it is certified (every
//! limit met to [`CERTIFY_TOL`], the active ones tight to it, every multiplier `≥ 0`); otherwise
//! `None`, and the law takes its ordinary route.
//!
//! With rate and output limits (docs/method.md §9.3) the same method takes more rows per input:
//! the rate rows `Δu_i(j)` (rows of `V_i`), the output rows of the outputs that input `i` alone
//! drives (`d_i Γ_i C_i`, with their slacks as extra variables of Hessian `w_s`) and the slacks'
//! `ε ≥ 0` ([`SplitRows`], built by the general form when every output row and every slack
//! belongs to one input).

mod frozen;
mod gram;
mod hot;
mod plan;
mod rows;

pub(crate) use rows::{Derive, GeneralLimits, InputRows, RowKind, RowMeta, SplitRows};

use super::split::{InputSplit, QP_MAX_KAPPA_EPS};
use frozen::Frozen;
use hot::Memory;
use rows::Rows;

/// A limit violated by more than this (absolute, in input units) enters the working set.
const ADD_TOL: f64 = 1e-10;
/// Violated limits within this fraction of the largest violation enter the working set with it:
/// on the aggressive run with box limits the per-step p99 drops from 136 µs to 88 µs (the median unchanged, 25 µs;
/// fastest of 7 replays per step, 0.3 / 0.4 / 0.6 / 0.7 measured 112 / 102 / 93 / 92 µs).
const ADD_FRACTION: f64 = 0.5;
/// The certificate: limits met, and the active ones tight, to this (absolute, input units).
const CERTIFY_TOL: f64 = 1e-9;
/// Relative pivot below which the Gram matrix is taken as singular.
const PIVOT_TOL: f64 = 1e-13;
/// Fewest hot-start rows whose Gram matrix is formed by the blocked product (`gram_upper`)
/// rather than pair by pair.
const BULK_GRAM: usize = 8;
/// Most kept Gram pairs (`m·rows²`, 16 bytes each: 4 MiB); a larger problem computes them.
const MAX_PAIRS: usize = 1 << 18;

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
    /// Horizon `N` (the `y` variables per input).
    n: usize,
    m: usize,
    /// Most variables of an input (`N` + its slacks): the stride of `chol`.
    nz: usize,
    /// Most rows of an input.
    nr: usize,
    t: Vec<f64>,
    h: Vec<f64>,
    inv_h: Vec<f64>,
    y0: Vec<f64>,
    y: Vec<f64>,
    eps0: Vec<f64>,
    eps: Vec<f64>,
    g0: Vec<f64>,
    g: Vec<f64>,
    w: Vec<f64>,
    we: Vec<f64>,
    /// Working set: (row, side `+1` upper / `−1` lower).
    set: Vec<(usize, i8)>,
    lam: Vec<f64>,
    lam_star: Vec<f64>,
    rhs: Vec<f64>,
    /// `L⁻¹ rhs` of the working set, kept as members come and go.
    fwd: Vec<f64>,
    /// Whether row `j` is in the working set.
    member: Vec<bool>,
    /// The Gram row of the member being factored (`b ≤ a`; room for one past a full set, a
    /// dependent row): only a new member's row is ever needed, a removal updates the factor.
    grow: Vec<f64>,
    /// Per row, the violation above which it enters ([`ADD_TOL`] scaled by its limits).
    tol: Vec<f64>,
    /// The hot-start rows' Gram diagonal before elimination, and the rows kept.
    diag0: Vec<f64>,
    kept: Vec<usize>,
    /// Each row's place among the hot-start rows `cand` of this solve (`u32::MAX`: none).
    pos: Vec<u32>,
    /// A new member's Gram entries not at hand: their places in the set, rows, values, and
    /// its row scaled by `diag(h)⁻¹`.
    miss: Vec<usize>,
    miss_rows: Vec<usize>,
    miss_val: Vec<f64>,
    scaled: Vec<f64>,
    /// `Γ g` of the output rows (see [`Derive::Output`]).
    outs: Vec<f64>,
    /// The violated rows of the current plan: (row, side, violation).
    viol: Vec<(usize, i8, f64)>,
    /// The working set's rows and their coefficients in the primal update.
    terms: Vec<(usize, f64)>,
    /// Gram entries by row pair with the stamp each was computed under (lower triangle, per
    /// input `nr × nr`), valid while the input's gain factor (so its `h`) stays the same: the
    /// pairs of rows added during a solve, found again when a row leaves and comes back, and at
    /// the next step when a saturated input keeps its factor.
    pairs: Vec<(f64, u32)>,
    /// Per input: the stamp of its current `h`, and the gain factor it was taken for.
    stamp: Vec<(u32, f64)>,
    /// Whether `pairs` is kept (at most [`MAX_PAIRS`] entries; else every pair is computed).
    cache: bool,
    /// The hot-start rows of a solve (row, side, multiplier), their scaled rows gathered, and
    /// their signed Gram matrix (its upper triangle then the factor, see `hot_factor`).
    cand: Vec<(usize, i8, f64)>,
    gather: Vec<f64>,
    bulk: Vec<f64>,
    /// The input being solved.
    input: usize,
    /// Lower-triangular Cholesky factor of the working set's Gram matrix (stride `nz`, room
    /// for a row past a full set).
    chol: Vec<f64>,
    /// `1 / chol[a][a]`.
    inv_diag: Vec<f64>,
    /// The last answers, for the hot start.
    memory: Memory,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Each row's constant (its value at `y = 0`, `ε = 0`), moved out of its limits.
    konst: Vec<f64>,
    /// Whether `g0[j]` is computed this solve (a hot start computes the rows it needs).
    g0_ok: Vec<bool>,
    /// Per input, the data of a fixed gain factor ([`Frozen`]; box rows without a schedule).
    frozen: Vec<Option<Frozen>>,
    /// Whether [`Frozen`] data are built (the QP has no schedule: `d = 1` at every step).
    fixed: bool,
    /// The last certified step's `x`, `u(k−1)`, `r`, `d` (its linear term on request).
    last: (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>),
}

impl SplitQpWork {
    /// Buffers for `split`'s sizes (and `rows`' when there are rate or output limits), no
    /// active rows remembered; `fixed`: the QP has no schedule (every step at `d = 1`), so the
    /// per-input [`Frozen`] data of a box QP pay off.
    pub(crate) fn new(split: &InputSplit, rows: Option<&SplitRows>, fixed: bool) -> Self {
        let (n, m) = (split.horizon(), split.ninputs());
        let (nr, smax) = rows.map_or((n, 0), |r| {
            let (nr, s) = r.sizes();
            (nr.max(n), s)
        });
        let nz = n + smax;
        let cache = m * nr * nr <= MAX_PAIRS;
        let npairs = if cache { m * nr * nr } else { 0 };
        Self {
            n,
            m,
            nz,
            nr,
            t: vec![0.0; n],
            h: vec![0.0; n],
            inv_h: vec![0.0; n],
            y0: vec![0.0; n],
            y: vec![0.0; n],
            eps0: vec![0.0; smax],
            eps: vec![0.0; smax],
            g0: vec![0.0; nr],
            g: vec![0.0; nr],
            w: vec![0.0; nz + 1],
            we: vec![0.0; smax],
            set: Vec::with_capacity(nz + 1),
            lam: Vec::with_capacity(nz + 1),
            lam_star: vec![0.0; nz + 1],
            rhs: vec![0.0; nz + 1],
            fwd: vec![0.0; nz + 1],
            member: vec![false; nr],
            grow: vec![0.0; nz + 1],
            tol: vec![0.0; nr],
            diag0: Vec::with_capacity(nr),
            pos: vec![u32::MAX; nr],
            miss: Vec::with_capacity(nz + 1),
            miss_rows: Vec::with_capacity(nz + 1),
            miss_val: vec![0.0; nz + 1],
            scaled: vec![0.0; n],
            outs: vec![0.0; nr],
            kept: Vec::with_capacity(nr),
            viol: Vec::with_capacity(nr),
            terms: Vec::with_capacity(nz + 1),
            pairs: touched(npairs),
            stamp: vec![(0, f64::NAN); m],
            cache,
            cand: Vec::with_capacity(nr),
            gather: Vec::with_capacity(nz * nr),
            bulk: Vec::with_capacity(nr * nr),
            input: 0,
            chol: vec![0.0; (nz + 1) * nz + 1],
            inv_diag: vec![0.0; nz + 1],
            memory: Memory::new(nr, m),
            lo: vec![0.0; nr],
            hi: vec![0.0; nr],
            konst: vec![0.0; nr],
            g0_ok: vec![false; nr],
            frozen: vec![None; m],
            fixed: fixed && rows.is_none(),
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
        self.memory.forget();
    }

    /// Whether the sizes of a step fit `split` and this work, and the split is accurate for `d`.
    fn fits(&self, split: &InputSplit, d: &[f64], x: &[f64], u_prev: &[f64], r: &[f64]) -> bool {
        let (nx, nr, nh) = split.sizes();
        split.horizon() == self.n
            && split.ninputs() == self.m
            && d.len() == self.m
            && x.len() == nx
            && u_prev.len() == self.m
            && (r.len() == nr || r.len() == nh)
            && split.complete
            && split.accurate_for(d, QP_MAX_KAPPA_EPS)
    }

    fn remember(&mut self, x: &[f64], u_prev: &[f64], r: &[f64], d: &[f64]) {
        let (lx, lu, lr, ld) = &mut self.last;
        for (dst, src) in [(lx, x), (lu, u_prev), (lr, r), (ld, d)] {
            dst.clear();
            dst.extend_from_slice(src);
        }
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
        let sizes_ok = self.nr == n
            && self.fits(split, d, x, u_prev, r)
            && [lower.len(), upper.len(), decision.len()]
                .iter()
                .chain(&[inputs.len(), lambda.len()])
                .all(|&l| l == n * m);
        if !sizes_ok {
            self.forget();
            return None;
        }
        let held = r.len() != split.sizes().1;
        let mut answer = SplitAnswer {
            iterations: 0,
            unconstrained: true,
        };
        for i in 0..m {
            let rows = Rows {
                n,
                y: &split.c[i * n * n..(i + 1) * n * n],
                s: 0,
                e: &[],
                inv_weight: &[],
                meta: &[],
                derive: &[],
                gamma: &[],
                d: d[i],
            };
            for j in 0..n {
                self.lo[j] = lower[j * m + i] - u_prev[i];
                self.hi[j] = upper[j * m + i] - u_prev[i];
            }
            self.solve_counted(split, rows, i, d, (x, u_prev, r, held), &mut answer)
                .map(|()| self.write_inputs(i, u_prev[i], (&mut *decision, &mut *inputs)))?;
            lambda.iter_mut().skip(i).step_by(m).for_each(|v| *v = 0.0);
            for (&(j, s), &l) in self.set.iter().zip(&self.lam) {
                lambda[j * m + i] = f64::from(s) * l;
            }
        }
        self.remember(x, u_prev, r, d);
        Some(answer)
    }

    /// Solve the step's QP with rate or output limits by input (module documentation), its
    /// limits `limits` in the general form's order. On success writes the general form's
    /// variables `gv = [w; ε]` and signed multipliers (`[box; general]`), the general rows'
    /// values `G gv` (`rowvals`: those with a finite limit), and the condensed decision and
    /// inputs (time-major); `None` otherwise (as [`solve`](Self::solve)).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn solve_general(
        &mut self,
        split: &InputSplit,
        rows: &SplitRows,
        d: &[f64],
        state: (&[f64], &[f64], &[f64]),
        limits: &GeneralLimits<'_>,
        out: (&mut [f64], &mut [f64], &mut [f64], &mut [f64]),
        rowvals: &mut [f64],
    ) -> Option<SplitAnswer> {
        let (x, u_prev, r) = state;
        let (gv, lambda, decision, inputs) = out;
        let (n, m) = (self.n, self.m);
        let nrows = limits.lo.len() + limits.glo.len();
        let (nr, smax) = rows.sizes();
        let sizes_ok = self.fits(split, d, x, u_prev, r)
            && rows.inputs.len() == m
            && nr <= self.nr
            && smax + n <= self.nz
            && rows.nw == n * m
            && limits.lo.len() == rows.nv
            && limits.hi.len() == rows.nv
            && limits.ghi.len() == limits.glo.len()
            && gv.len() == rows.nv
            && lambda.len() == nrows
            && decision.len() == n * m
            && inputs.len() == n * m
            && rowvals.len() == limits.glo.len()
            && rows.consistent(n, nrows);
        if !sizes_ok {
            self.forget();
            return None;
        }
        let held = r.len() != split.sizes().1;
        let mut answer = SplitAnswer {
            iterations: 0,
            unconstrained: true,
        };
        lambda.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..m {
            let ir = &rows.inputs[i];
            let view = Rows {
                n,
                y: &ir.y,
                s: ir.slacks.len(),
                e: &ir.e,
                inv_weight: &ir.inv_weight,
                meta: &ir.meta,
                derive: &ir.derive,
                gamma: &ir.gamma,
                d: d[i],
            };
            for (j, mt) in ir.meta.iter().enumerate() {
                let (lo, hi) = if mt.index < rows.nv {
                    (limits.lo[mt.index], limits.hi[mt.index])
                } else {
                    let g = mt.index - rows.nv;
                    (limits.glo[g], limits.ghi[g])
                };
                let constant = match mt.kind {
                    RowKind::Input | RowKind::RateFirst => u_prev[i],
                    RowKind::Output(sum) => d[i] * u_prev[i] * sum,
                    RowKind::Rate | RowKind::Slack => 0.0,
                };
                self.lo[j] = lo - constant;
                self.hi[j] = hi - constant;
                self.konst[j] = constant;
            }
            self.solve_counted(split, view, i, d, (x, u_prev, r, held), &mut answer)
                .map(|()| self.write_inputs(i, u_prev[i], (&mut *decision, &mut *inputs)))?;
            for j in 0..n {
                gv[j * m + i] = inputs[j * m + i];
            }
            for (k, &s) in ir.slacks.iter().enumerate() {
                gv[rows.nw + s] = self.eps[k];
            }
            for (&(j, s), &l) in self.set.iter().zip(&self.lam) {
                lambda[ir.meta[j].index] = f64::from(s) * l;
            }
            for (j, mt) in ir.meta.iter().enumerate() {
                if mt.index >= rows.nv {
                    rowvals[mt.index - rows.nv] = self.g[j] + self.konst[j];
                }
            }
        }
        self.remember(x, u_prev, r, d);
        Some(answer)
    }

    /// Input `i`'s QP into `answer`; `None` (the remembered rows forgotten) when it is not
    /// certified.
    fn solve_counted(
        &mut self,
        split: &InputSplit,
        rows: Rows<'_>,
        i: usize,
        d: &[f64],
        state: (&[f64], &[f64], &[f64], bool),
        answer: &mut SplitAnswer,
    ) -> Option<()> {
        match self.solve_input(split, rows, i, d, state) {
            Some((iterations, free)) => {
                answer.iterations += iterations;
                answer.unconstrained &= free;
                Some(())
            }
            None => {
                self.forget();
                None
            }
        }
    }

    /// The QP of input `i` (its limits in `lo`, `hi`) into `g`, `set`, `lam` (and `y`, `ε`
    /// unless frozen); `(iterations, unconstrained)`.
    fn solve_input(
        &mut self,
        split: &InputSplit,
        rows: Rows<'_>,
        i: usize,
        d: &[f64],
        state: (&[f64], &[f64], &[f64], bool),
    ) -> Option<(u32, bool)> {
        let (n, nr) = (self.n, self.nr);
        let nrow = rows.len();
        let nvar = n + rows.s;
        let di = d[i];
        self.input = i;
        let frozen_ok = self.fixed && rows.meta.is_empty();
        if frozen_ok
            && self.frozen[i]
                .as_ref()
                .is_none_or(|f| f.d.to_bits() != di.to_bits())
        {
            self.frozen[i] = Some(Frozen::new(split, i, di));
        }
        if !frozen_ok {
            self.frozen[i] = None;
        }
        let (st, last) = self.stamp[i];
        let stale = last.to_bits() != di.to_bits();
        if stale {
            // a new h: the kept pairs are stale (stamp 0 is never current)
            let next = st.wrapping_add(1).max(1);
            if next < st && self.cache {
                self.pairs[i * nr * nr..(i + 1) * nr * nr]
                    .iter_mut()
                    .for_each(|p| p.1 = 0);
            }
            self.stamp[i] = (next, di);
        }
        self.set.clear();
        self.lam.clear();
        self.clear_hot();
        self.member[..nrow].iter_mut().for_each(|b| *b = false);
        // hot start: each row takes the side and multiplier of the row it follows in the last
        // answer (hot.rs: one step later, or the same row)
        self.memory.describe(rows);
        for j in 0..nrow {
            self.tol[j] = ADD_TOL * scale_of(self.lo[j], self.hi[j]);
        }
        let cold = !self.memory.any(i);
        self.unconstrained_rows(split, rows, i, d, state, cold);
        if cold {
            let (g0, lo, hi) = (&self.g0[..nrow], &self.lo[..nrow], &self.hi[..nrow]);
            if !g0.iter().all(|v| v.is_finite()) {
                return None;
            }
            violated(
                g0,
                lo,
                hi,
                &self.tol[..nrow],
                &self.member[..nrow],
                &mut self.viol,
            );
            if self.viol.is_empty() {
                self.y.copy_from_slice(&self.y0);
                self.eps[..rows.s].copy_from_slice(&self.eps0[..rows.s]);
                self.g[..nrow].copy_from_slice(&self.g0[..nrow]);
                self.memory.clear(i);
                return Some((0, true));
            }
        } else {
            for j in 0..nrow {
                let (side, lam) = self.memory.start(i, j);
                let bound = if side > 0 { self.hi[j] } else { self.lo[j] };
                if side != 0 && bound.is_finite() {
                    self.cand.push((j, side, lam));
                }
            }
            // the rows kept only if independent of those before them (the repeated last step
            // can make a box, a rate and an earlier box row dependent)
            self.hot_factor(rows, nvar);
        }
        // working-set changes (reported), and passes of the loop (bounded)
        let (mut iterations, mut passes) = (0u32, 0u32);
        let limit = 4 * nrow as u32 + 8;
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
            self.primal(rows);
            let g = &self.g[..nrow];
            if !g.iter().all(|v| v.is_finite()) {
                return None;
            }
            violated(
                g,
                &self.lo[..nrow],
                &self.hi[..nrow],
                &self.tol[..nrow],
                &self.member[..nrow],
                &mut self.viol,
            );
            let Some(&(j, side, worst)) = self.viol.iter().max_by(|a, b| a.2.total_cmp(&b.2))
            else {
                break;
            };
            iterations += 1;
            let pushed = self.try_push(rows, j, side, 0.0);
            if !pushed {
                // dependent on the working set: a step in the dual alone (Goldfarb–Idnani)
                // until an active row's multiplier reaches 0; that row leaves and the new one
                // enters with the multiplier it has reached
                let t = self.dependent_step()?;
                iterations += 1;
                if !self.try_push(rows, j, side, t) {
                    return None;
                }
                continue;
            }
            // with the most violated limit, every other one violated by at least half as much
            // enters too (each at λ = 0, so the dual stays feasible), if independent of those
            // in: a reference jump activates a run of rows at once
            for c in 0..self.viol.len() {
                let (r, sd, v) = self.viol[c];
                if r != j
                    && v > ADD_FRACTION * worst
                    && self.set.len() < nvar
                    && self.try_push(rows, r, sd, 0.0)
                {
                    iterations += 1;
                }
            }
        }
        // (a slack's `ε ≥ 0` alone active: the unconstrained plan, its soft limits met)
        let free = self.set.iter().all(|&(j, _)| {
            matches!(
                rows.meta.get(j),
                Some(RowMeta {
                    kind: RowKind::Slack,
                    ..
                })
            )
        });
        self.certified(nrow).then_some((iterations, free))
    }

    /// Input `i`'s plan into the time-major outputs (`ΔU_i` as the differences of the box rows
    /// `u_i(j) − u_i(k−1)`: `C = L V`), and its sides for the next hot start.
    fn write_inputs(&mut self, i: usize, u_prev: f64, out: (&mut [f64], &mut [f64])) {
        let (decision, inputs) = out;
        let (n, m) = (self.n, self.m);
        let mut before = 0.0;
        for j in 0..n {
            let g = self.g[j];
            decision[j * m + i] = g - before;
            before = g;
            inputs[j * m + i] = u_prev + g;
        }
        self.memory.record(i, &self.set, &self.lam);
    }
}

/// `len` kept pairs, every page written now: zeroed memory from the allocator is mapped on
/// first touch, which would otherwise fall on the first steps of a session.
fn touched(len: usize) -> Vec<(f64, u32)> {
    let mut v = Vec::with_capacity(len);
    v.resize(len, (0.0, 0));
    v
}

/// `max(1, |lo|, |hi|)` over the finite limits.
fn scale_of(lo: f64, hi: f64) -> f64 {
    let finite = |v: f64| if v.is_finite() { v.abs() } else { 0.0 };
    finite(lo).max(finite(hi)).max(1.0)
}

/// The violation of `lo ≤ g ≤ hi` and the side it is on.
fn violation(g: f64, lo: f64, hi: f64) -> (f64, i8) {
    if g - hi > lo - g {
        (g - hi, 1)
    } else {
        (lo - g, -1)
    }
}

/// The rows not in the working set (`member`) whose limits `lo ≤ g ≤ hi` are violated by more
/// than their tolerance, with the side and the violation, into `out`.
fn violated(
    g: &[f64],
    lo: &[f64],
    hi: &[f64],
    tol: &[f64],
    member: &[bool],
    out: &mut Vec<(usize, i8, f64)>,
) {
    out.clear();
    for (j, (((&gj, &l), &h), &t)) in g.iter().zip(lo).zip(hi).zip(tol).enumerate() {
        let (v, side) = violation(gj, l, h);
        if v > t && !member[j] {
            out.push((j, side, v));
        }
    }
}
