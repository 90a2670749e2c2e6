//! The general form of the constrained step when there are rate or output limits
//! (docs/method.md §16): `min ½ vᵀ P v + cᵀ v` s.t. `lo ≤ v ≤ hi` (box rows) and
//! `glo ≤ G v ≤ ghi` (general rows), in the variables `v = [w; ε]`: the input sequence
//! `w = [u(k); …; u(k+N−1)]` (the [`QpVariables::Inputs`](super::QpVariables) form, an exact change
//! of variables of the condensed problem) and one slack per softened output limit.
//!
//! - `P = blkdiag(Dᵀ H D, diag(w_s))`, `c = [Dᵀ(q − H E₀ u(k−1)); w_s]`: the condensed cost plus
//!   the penalty `w·ε + ½·w·ε²` of each slack;
//! - box rows: `lb ≤ u(k+i) ≤ ub`, `0 ≤ ε`;
//! - rate rows (`i = 0…N−1`, input `j`): `dlb_j ≤ u_j(k+i) − u_j(k+i−1) ≤ dub_j`, the first with
//!   `u(k−1)` moved to the limits;
//! - output rows (`i = 1…N`, output `j`): `z(k+i) = Φ_i x̂ + Σ_{t<i} Γ_{i,t} u(k+t)`, with
//!   `Φ_i = C_z Aⁱ` and `Γ_{i,t} = C_z A^{i−1−t} B(u(k−1))`; a hard output has one row
//!   `lb_j − Φ_i x̂ ≤ Γ_i w ≤ ub_j − Φ_i x̂` (±∞ outside the window), a soft one a row per finite
//!   side with its slack: `Γ_i w − ε⁺ ≤ ub_j − Φ_i x̂`, `Γ_i w + ε⁻ ≥ lb_j − Φ_i x̂`.

use super::split::InputSplit;
use super::split_qp::{Derive, InputRows, RowKind, RowMeta, SplitRows};
use super::{ConstrainedQp, LawError, Limits, QpVariables, Side, ACTIVE_TOL};
use crate::lti::Mat;

/// Tolerance (absolute, in the limit's units, scaled by `max(1, |limit|)`) within which a row
/// counts as at its limit for the reported counts.
const ROW_ACTIVE_TOL: f64 = 1e-6;

/// What one output row constrains.
#[derive(Clone, Copy, Debug, PartialEq)]
enum OutKind {
    /// Both limits of a hard output.
    Hard,
    /// One softened side, with the index of its slack.
    Soft(Side, usize),
}

/// One output row: prediction step `i` (1-based), output `j`, kind.
#[derive(Clone, Copy, Debug, PartialEq)]
struct OutRow {
    step: usize,
    output: usize,
    kind: OutKind,
}

/// The general-form data of a [`ConstrainedQp`] with rate or output limits, and the per-step
/// buffers (see the module documentation).
#[derive(Clone, Debug)]
pub struct GeneralForm {
    m: usize,
    horizon: usize,
    nw: usize,
    /// `(output, side, weight)` of each slack (the tuned pattern).
    slacks: Vec<(usize, Side, f64)>,
    rate: bool,
    out_rows: Vec<OutRow>,
    /// `Φ` (N·p × n): row `(i−1)·p + j` is `C_z Aⁱ` row `j`.
    phi: Mat,
    /// `Γ` for the nominal `B` (N·p × N·m).
    gamma_nominal: Mat,
    /// Current `P` (n_v × n_v).
    pub p: Mat,
    /// Current `G` (n_g × n_v).
    pub g: Mat,
    /// Per-step linear term (n_v).
    pub c: Vec<f64>,
    /// Per-step box limits (n_v).
    pub lo: Vec<f64>,
    /// Per-step box limits (n_v).
    pub hi: Vec<f64>,
    /// Per-step general-row limits (n_g).
    pub glo: Vec<f64>,
    /// Per-step general-row limits (n_g).
    pub ghi: Vec<f64>,
    zfree: Vec<f64>,
    gv: Vec<f64>,
}

impl GeneralForm {
    /// The general form of `qp` (which must have rate or output limits), for its current
    /// scheduled input gain.
    pub fn new(qp: &ConstrainedQp) -> Result<Self, LawError> {
        let limits = qp.limits();
        let (m, horizon) = (qp.ninputs(), qp.horizon());
        let nw = m * horizon;
        let model = qp.model();
        let p_out = model.n_controlled();
        let (slacks, out_rows, phi, gamma_nominal) = match &limits.output {
            None => (Vec::new(), Vec::new(), Mat::zeros(0, 0), Mat::zeros(0, nw)),
            Some(o) => {
                let slacks = o.slacks();
                let mut rows = Vec::new();
                for step in 1..=horizon {
                    for j in 0..p_out {
                        let mine: Vec<usize> =
                            (0..slacks.len()).filter(|s| slacks[*s].0 == j).collect();
                        if mine.is_empty() {
                            rows.push(OutRow {
                                step,
                                output: j,
                                kind: OutKind::Hard,
                            });
                        } else {
                            for s in mine {
                                rows.push(OutRow {
                                    step,
                                    output: j,
                                    kind: OutKind::Soft(slacks[s].1, s),
                                });
                            }
                        }
                    }
                }
                let (phi, gamma) = output_prediction(qp, horizon)?;
                (slacks, rows, phi, gamma)
            }
        };
        let ns = slacks.len();
        let nv = nw + ns;
        let rate = limits.rate.is_some();
        let ng = if rate { nw } else { 0 } + out_rows.len();
        let mut me = Self {
            m,
            horizon,
            nw,
            slacks,
            rate,
            out_rows,
            phi,
            gamma_nominal,
            p: Mat::zeros(nv, nv),
            g: Mat::zeros(ng, nv),
            c: vec![0.0; nv],
            lo: vec![0.0; nv],
            hi: vec![0.0; nv],
            glo: vec![0.0; ng],
            ghi: vec![0.0; ng],
            zfree: vec![0.0; horizon * p_out],
            gv: vec![0.0; ng],
        };
        if rate {
            for r in 0..nw {
                me.g[(r, r)] = 1.0;
                if r >= m {
                    me.g[(r, r - m)] = -1.0;
                }
            }
        }
        me.refresh(qp);
        Ok(me)
    }

    /// Number of variables `N·m + n_slacks`.
    pub fn nvars(&self) -> usize {
        self.p.nrows()
    }

    /// Number of general rows.
    pub fn ngeneral(&self) -> usize {
        self.g.nrows()
    }

    /// Number of input-sequence variables `N·m`.
    pub fn ninput_vars(&self) -> usize {
        self.nw
    }

    /// Number of slacks.
    pub fn nslacks(&self) -> usize {
        self.slacks.len()
    }

    fn rate_rows(&self) -> usize {
        if self.rate {
            self.nw
        } else {
            0
        }
    }

    /// After a schedule rebuild (or at construction): `P` from the current Hessian, the output
    /// rows of `G` from `Γ·diag(1_N ⊗ factors)`.
    pub fn refresh(&mut self, qp: &ConstrainedQp) {
        let h = qp.solver_hessian(QpVariables::Inputs);
        let nw = self.nw;
        self.p.view_mut((0, 0), (nw, nw)).copy_from(&h);
        for (s, (_, _, w)) in self.slacks.iter().enumerate() {
            self.p[(nw + s, nw + s)] = *w;
        }
        let factors = qp.factors();
        let p_out = self.zfree.len().checked_div(self.horizon).unwrap_or(0);
        let base = self.rate_rows();
        for (r, row) in self.out_rows.iter().enumerate() {
            let src = (row.step - 1) * p_out + row.output;
            for col in 0..nw {
                self.g[(base + r, col)] = self.gamma_nominal[(src, col)] * factors[col % self.m];
            }
            match row.kind {
                OutKind::Hard => {}
                OutKind::Soft(Side::Upper, s) => self.g[(base + r, nw + s)] = -1.0,
                OutKind::Soft(Side::Lower, s) => self.g[(base + r, nw + s)] = 1.0,
            }
        }
    }

    /// The data of one step: the linear term from the solver's (Inputs-form) linear term
    /// `q_w`, the box, and the row limits for the state estimate `x` and `u(k−1)` under the
    /// step's limits.
    pub fn fill_step(&mut self, limits: &Limits, x: &[f64], u_prev: &[f64], q_w: &[f64]) {
        let nw = self.nw;
        self.c[..nw].copy_from_slice(q_w);
        for (s, (_, _, w)) in self.slacks.iter().enumerate() {
            self.c[nw + s] = *w;
        }
        self.fill_limits(limits, x, u_prev);
    }

    /// The box and row limits of one step (as [`fill_step`](Self::fill_step), without the
    /// linear term).
    pub(crate) fn fill_limits(&mut self, limits: &Limits, x: &[f64], u_prev: &[f64]) {
        let (nw, m) = (self.nw, self.m);
        for i in 0..nw {
            self.lo[i] = limits.input.lower()[i % m];
            self.hi[i] = limits.input.upper()[i % m];
        }
        for s in 0..self.slacks.len() {
            self.lo[nw + s] = 0.0;
            self.hi[nw + s] = f64::INFINITY;
        }
        if let Some(r) = &limits.rate {
            for i in 0..nw {
                let shift = if i < m {
                    u_prev.get(i).copied().unwrap_or(0.0)
                } else {
                    0.0
                };
                self.glo[i] = r.lower()[i % m] + shift;
                self.ghi[i] = r.upper()[i % m] + shift;
            }
        }
        let base = self.rate_rows();
        if let Some(o) = &limits.output {
            let n = self.phi.ncols();
            let ps = self.phi.as_slice();
            let rows = self.phi.nrows();
            for (r, z) in self.zfree.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (c, xc) in x.iter().enumerate().take(n) {
                    acc += ps[c * rows + r] * xc;
                }
                *z = acc;
            }
            let (first, last) = o.window(self.horizon).unwrap_or((1, self.horizon));
            let p_out = o.noutputs();
            for (r, row) in self.out_rows.iter().enumerate() {
                let inside = row.step >= first && row.step <= last;
                let zf = self.zfree[(row.step - 1) * p_out + row.output];
                let (l, u) = (o.lower()[row.output], o.upper()[row.output]);
                let (gl, gh) = match row.kind {
                    _ if !inside => (f64::NEG_INFINITY, f64::INFINITY),
                    OutKind::Hard => (l - zf, u - zf),
                    OutKind::Soft(Side::Upper, _) => (f64::NEG_INFINITY, u - zf),
                    OutKind::Soft(Side::Lower, _) => (l - zf, f64::INFINITY),
                };
                self.glo[base + r] = gl;
                self.ghi[base + r] = gh;
            }
        }
    }

    /// `G v` into the work buffer and whether `v` satisfies every box and general row within
    /// `tol·max(1, |limit|)`.
    pub fn feasible(&mut self, v: &[f64], tol: f64) -> bool {
        // (an infinite limit admits everything: no `0·∞`)
        let within = |x: f64, l: f64, h: f64| {
            (l == f64::NEG_INFINITY || x >= l - tol * l.abs().max(1.0))
                && (h == f64::INFINITY || x <= h + tol * h.abs().max(1.0))
        };
        if !v
            .iter()
            .zip(self.lo.iter().zip(&self.hi))
            .all(|(x, (l, h))| within(*x, *l, *h))
        {
            return false;
        }
        self.product(v);
        self.gv
            .iter()
            .zip(self.glo.iter().zip(&self.ghi))
            .all(|(x, (l, h))| within(*x, *l, *h))
    }

    fn product(&mut self, v: &[f64]) {
        let (ng, nv) = (self.g.nrows(), self.g.ncols());
        let gs = self.g.as_slice();
        self.gv.iter_mut().for_each(|x| *x = 0.0);
        for (c, vc) in v.iter().enumerate().take(nv) {
            if *vc != 0.0 {
                let col = &gs[c * ng..(c + 1) * ng];
                for (o, a) in self.gv.iter_mut().zip(col) {
                    *o += a * vc;
                }
            }
        }
    }

    /// What a step reports of an answer `v`: the largest slack, the number of inputs whose
    /// first move is at a rate limit, the number of output rows at or beyond a limit.
    pub fn report(&mut self, v: &[f64], u_prev: &[f64], limits: &Limits) -> (f64, u32, u32) {
        self.report_with(v, None, u_prev, limits)
    }

    /// [`report`](Self::report) with the general rows' values `G v` given when the caller has
    /// them (`gvals`, `n_g`; the split QP's rows), else formed here.
    pub(crate) fn report_with(
        &mut self,
        v: &[f64],
        gvals: Option<&[f64]>,
        u_prev: &[f64],
        limits: &Limits,
    ) -> (f64, u32, u32) {
        let nw = self.nw;
        let slack_max = v[nw..].iter().fold(0f64, |a, s| a.max(*s));
        let mut rate_active = 0;
        if let Some(r) = &limits.rate {
            for j in 0..self.m {
                let du = v[j] - u_prev[j];
                let (l, h) = (r.lower()[j], r.upper()[j]);
                let tol = if l.is_finite() && h.is_finite() {
                    ACTIVE_TOL * (h - l)
                } else {
                    let finite = |x: f64| if x.is_finite() { x.abs() } else { 0.0 };
                    ROW_ACTIVE_TOL * finite(l).max(finite(h)).max(1.0)
                };
                if du >= h - tol || du <= l + tol {
                    rate_active += 1;
                }
            }
        }
        let mut out_active = 0;
        if limits.output.is_some() {
            match gvals {
                Some(g) if g.len() == self.gv.len() => self.gv.copy_from_slice(g),
                _ => self.product(v),
            }
            let base = self.rate_rows();
            for (r, row) in self.out_rows.iter().enumerate() {
                let (l, h) = (self.glo[base + r], self.ghi[base + r]);
                // the output row without its slack term
                let x = self.gv[base + r]
                    - match row.kind {
                        OutKind::Hard => 0.0,
                        OutKind::Soft(_, s) => self.g[(base + r, nw + s)] * v[nw + s],
                    };
                let tl = ROW_ACTIVE_TOL * l.abs().max(1.0);
                let th = ROW_ACTIVE_TOL * h.abs().max(1.0);
                if (h.is_finite() && x >= h - th) || (l.is_finite() && x <= l + tl) {
                    out_active += 1;
                }
            }
        }
        (slack_max, rate_active, out_active)
    }

    /// For each row of `[box (n_v); general (n_g)]`, the row of the previous step that plays its
    /// part one step later (the receding horizon): input and rate rows of block `i` take block
    /// `i + 1`, output rows of step `i` take step `i + 1`, the last repeat; slacks keep theirs.
    pub fn shift_map(&self) -> Vec<usize> {
        let (nw, m) = (self.nw, self.m);
        let nv = self.nvars();
        let mut map = Vec::with_capacity(nv + self.ngeneral());
        for i in 0..nw {
            map.push(if i + m < nw { i + m } else { i });
        }
        for s in 0..self.slacks.len() {
            map.push(nw + s);
        }
        let base = nv;
        for i in 0..self.rate_rows() {
            map.push(base + if i + m < nw { i + m } else { i });
        }
        let obase = base + self.rate_rows();
        let per_step = self.out_rows.len().checked_div(self.horizon).unwrap_or(0);
        for r in 0..self.out_rows.len() {
            let src = if r + per_step < self.out_rows.len() {
                r + per_step
            } else {
                r
            };
            map.push(obase + src);
        }
        map
    }
}

impl GeneralForm {
    /// The rows by input for the split QP (docs/method.md §9.3, `split_qp`) in the
    /// coordinates of `split`: `None` when an output row acts through more than one input or a
    /// slack serves rows of two inputs, or a slack weight is not positive (the QP does not split).
    pub(crate) fn split_rows(&self, split: &InputSplit) -> Option<SplitRows> {
        let (m, n, nw) = (self.m, self.horizon, self.nw);
        if split.ninputs() != m || split.horizon() != n || !split.complete {
            return None;
        }
        let nv = self.nvars();
        let base = nv + self.rate_rows();
        let p_out = self.zfree.len().checked_div(n).unwrap_or(0);
        // the input each output row acts through (rows no input reaches: their slack's, or 0)
        let mut slack_owner: Vec<Option<usize>> = vec![None; self.slacks.len()];
        let mut owner = Vec::with_capacity(self.out_rows.len());
        for row in &self.out_rows {
            let src = (row.step - 1) * p_out + row.output;
            let mut by: Option<usize> = None;
            for col in 0..nw {
                if self.gamma_nominal[(src, col)] != 0.0 {
                    let i = col % m;
                    if by.is_some_and(|b| b != i) {
                        return None;
                    }
                    by = Some(i);
                }
            }
            owner.push(by);
        }
        for (r, row) in self.out_rows.iter().enumerate() {
            if let OutKind::Soft(_, s) = row.kind {
                if let Some(i) = owner[r] {
                    if slack_owner[s].is_some_and(|o| o != i) {
                        return None;
                    }
                    slack_owner[s] = Some(i);
                }
            }
        }
        let owner: Vec<usize> = self
            .out_rows
            .iter()
            .zip(&owner)
            .map(|(row, o)| match (o, row.kind) {
                (Some(i), _) => *i,
                (None, OutKind::Soft(_, s)) => slack_owner[s].unwrap_or(0),
                (None, OutKind::Hard) => 0,
            })
            .collect();
        let slack_owner: Vec<usize> = slack_owner.iter().map(|o| o.unwrap_or(0)).collect();
        if self
            .slacks
            .iter()
            .any(|(_, _, w)| w.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
        {
            return None;
        }
        let per_step = self.out_rows.len().checked_div(n).unwrap_or(0);
        let mut inputs = Vec::with_capacity(m);
        for i in 0..m {
            let c = &split.c[i * n * n..(i + 1) * n * n];
            let v = &split.v[i * n * n..(i + 1) * n * n];
            let slacks: Vec<usize> = (0..self.slacks.len())
                .filter(|&s| slack_owner[s] == i)
                .collect();
            let ns = slacks.len();
            let mut ir = InputRows {
                y: Vec::new(),
                e: Vec::new(),
                inv_weight: slacks.iter().map(|&s| 1.0 / self.slacks[s].2).collect(),
                slacks: slacks.clone(),
                meta: Vec::new(),
                derive: Vec::new(),
                gamma: Vec::new(),
            };
            let push = |ir: &mut InputRows, y: &[f64], e: &[f64], meta: RowMeta, dv: Derive| {
                ir.y.extend_from_slice(y);
                ir.e.extend_from_slice(e);
                ir.meta.push(meta);
                ir.derive.push(dv);
            };
            let zeros = vec![0.0; ns];
            for j in 0..n {
                let meta = RowMeta {
                    kind: RowKind::Input,
                    index: j * m + i,
                    shift: (j + 1).min(n - 1),
                };
                push(&mut ir, &c[j * n..(j + 1) * n], &zeros, meta, Derive::Box);
            }
            if self.rate {
                let mut row = vec![0.0; n];
                for j in 0..n {
                    for (k, rk) in row.iter_mut().enumerate() {
                        *rk = v[k * n + j];
                    }
                    let meta = RowMeta {
                        kind: if j == 0 {
                            RowKind::RateFirst
                        } else {
                            RowKind::Rate
                        },
                        index: nv + j * m + i,
                        shift: n + (j + 1).min(n - 1),
                    };
                    push(&mut ir, &row, &zeros, meta, Derive::Rate(j));
                }
            }
            // output rows: local indices first (for the shift), then the rows
            let mine: Vec<usize> = (0..self.out_rows.len())
                .filter(|&r| owner[r] == i)
                .collect();
            let first = ir.meta.len();
            let local = |r: usize| mine.binary_search(&r).ok().map(|k| first + k);
            let mut yrow = vec![0.0; n];
            let mut erow = vec![0.0; ns];
            let mut last_src: Option<usize> = None;
            for &r in &mine {
                let row = self.out_rows[r];
                let src = (row.step - 1) * p_out + row.output;
                yrow.iter_mut().for_each(|y| *y = 0.0);
                let mut sum = 0.0;
                let twin = last_src == Some(src);
                last_src = Some(src);
                for t in 0..n {
                    let gam = self.gamma_nominal[(src, t * m + i)];
                    if !twin {
                        ir.gamma.push(gam);
                    }
                    if gam != 0.0 {
                        sum += gam;
                        for (yk, ck) in yrow.iter_mut().zip(&c[t * n..(t + 1) * n]) {
                            *yk += gam * ck;
                        }
                    }
                }
                let dense = ir.gamma.len() / n - 1;
                erow.iter_mut().for_each(|e| *e = 0.0);
                if let OutKind::Soft(side, s) = row.kind {
                    let k = slacks.iter().position(|&x| x == s)?;
                    erow[k] = if side == Side::Upper { -1.0 } else { 1.0 };
                }
                let later = if r + per_step < self.out_rows.len() {
                    r + per_step
                } else {
                    r
                };
                let own = local(r)?;
                let meta = RowMeta {
                    kind: RowKind::Output(sum),
                    index: base + r,
                    shift: local(later).unwrap_or(own),
                };
                push(&mut ir, &yrow, &erow, meta, Derive::Output(dense));
            }
            for (k, &s) in slacks.iter().enumerate() {
                erow.iter_mut().for_each(|e| *e = 0.0);
                erow[k] = 1.0;
                let own = ir.meta.len();
                let meta = RowMeta {
                    kind: RowKind::Slack,
                    index: nw + s,
                    shift: own,
                };
                yrow.iter_mut().for_each(|y| *y = 0.0);
                push(&mut ir, &yrow, &erow, meta, Derive::Slack(k));
            }
            if !ir.y.iter().chain(&ir.e).all(|x| x.is_finite()) {
                return None;
            }
            inputs.push(ir);
        }
        let rows = SplitRows {
            inputs,
            nw,
            nv,
            checked: std::cell::Cell::new(None),
        };
        rows.consistent(n, nv + self.ngeneral()).then_some(rows)
    }

    /// The relative KKT residual of `(v, λ)` (λ signed over `[box; general]` rows): the largest of
    /// stationarity `‖P v + c + [I; G]ᵀ λ‖∞ / max(1, ‖P v‖∞, ‖c‖∞)`, primal violation over
    /// `max(1, |limit|)`, and complementarity `|λ_i|·(distance to the limit λ_i acts on)` over
    /// `max(1, ‖λ‖∞)` — for the current step's data.
    pub fn kkt_residual(&mut self, v: &[f64], lambda: &[f64]) -> f64 {
        let (nv, ng) = (self.nvars(), self.ngeneral());
        if v.len() != nv || lambda.len() != nv + ng {
            return f64::INFINITY;
        }
        let pv = &self.p * nalgebra::DVector::from_column_slice(v);
        let gt = self.g.transpose() * nalgebra::DVector::from_column_slice(&lambda[nv..]);
        let cmax = self.c.iter().fold(1f64, |a, x| a.max(x.abs()));
        let scale = cmax.max(pv.amax());
        let mut stat = 0f64;
        for i in 0..nv {
            stat = stat.max((pv[i] + self.c[i] + lambda[i] + gt[i]).abs());
        }
        self.product(v);
        let lmax = lambda.iter().fold(1f64, |a, x| a.max(x.abs()));
        let mut primal = 0f64;
        let mut comp = 0f64;
        for r in 0..nv + ng {
            let (x, l, h) = if r < nv {
                (v[r], self.lo[r], self.hi[r])
            } else {
                (self.gv[r - nv], self.glo[r - nv], self.ghi[r - nv])
            };
            primal = primal
                .max((x - h) / h.abs().max(1.0))
                .max((l - x) / l.abs().max(1.0));
            let lam = lambda[r];
            let dist = if lam > 0.0 {
                h - x
            } else if lam < 0.0 {
                x - l
            } else {
                0.0
            };
            comp = comp.max((lam.abs() * dist).abs() / lmax);
        }
        (stat / scale).max(primal.max(0.0)).max(comp)
    }
}

/// Clamp the first move `u` into the input box and, with rate limits, into
/// `[u(k−1) + dlb, u(k−1) + dub]` (the input box wins where the two do not meet).
pub(crate) fn clip_first_move(limits: &Limits, u_prev: &[f64], u: &mut [f64]) {
    limits.input.clip(u);
    if let Some(r) = &limits.rate {
        let (lb, ub) = (limits.input.lower(), limits.input.upper());
        for j in 0..u.len() {
            let lo = (u_prev[j] + r.lower()[j]).max(lb[j]);
            let hi = (u_prev[j] + r.upper()[j]).min(ub[j]);
            if lo <= hi {
                u[j] = u[j].clamp(lo, hi);
            }
        }
    }
}

/// `Φ` (N·p × n) and `Γ` (N·p × N·m) of the controlled outputs `z(k+1…k+N)` for the nominal
/// augmented model of `qp` (Markov parameters `C_z A^s B`).
fn output_prediction(qp: &ConstrainedQp, horizon: usize) -> Result<(Mat, Mat), LawError> {
    let model = qp.model();
    let a = model.augmented_a();
    let b = model.augmented_b();
    let n = a.nrows();
    let (p, m) = (model.n_controlled(), model.ninputs());
    // [C_control, C_dz]: a direct output disturbance shifts the limited outputs too (§4)
    let cz = model.controlled_augmented();
    let mut phi = Mat::zeros(horizon * p, n);
    let mut gamma = Mat::zeros(horizon * p, horizon * m);
    // markov[s] = C_z A^s B, s = 0..N−1; power = C_z A^i
    let mut power = cz.clone();
    let mut markov = Vec::with_capacity(horizon);
    for i in 1..=horizon {
        markov.push(&power * &b);
        power = &power * &a;
        phi.view_mut(((i - 1) * p, 0), (p, n)).copy_from(&power);
    }
    for i in 1..=horizon {
        for t in 0..i {
            gamma
                .view_mut(((i - 1) * p, t * m), (p, m))
                .copy_from(&markov[i - 1 - t]);
        }
    }
    if !(phi.iter().all(|v| v.is_finite()) && gamma.iter().all(|v| v.is_finite())) {
        return Err(LawError::Bounds(
            "the output prediction over the horizon overflows (unstable model, long horizon)"
                .into(),
        ));
    }
    Ok((phi, gamma))
}
