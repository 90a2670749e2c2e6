//! The rows of a split QP with rate or output limits, as the general form builds them
//! ([`SplitRows`]), and the view of one input's rows the solve works on ([`Rows`]).

/// What one row of an input's split QP is, for its constant and its limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum RowKind {
    /// `u_i(j)`: `c_jᵀ y` plus the constant `u_i(k−1)`.
    Input,
    /// The first rate row `u_i(0)` (the general form moved `u_i(k−1)` into its limits):
    /// `(V_i y)_0` plus `u_i(k−1)`.
    RateFirst,
    /// `u_i(j) − u_i(j−1) = (V_i y)_j`.
    Rate,
    /// An output row `Γ_r w` (plus its slack): `d_i (Γ_r C_i) y` plus `d_i u_i(k−1) Σ_t Γ_{r,t}`
    /// (the sum kept here).
    Output(f64),
    /// A slack's `ε ≥ 0`.
    Slack,
}

/// One row of an input's split QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RowMeta {
    pub kind: RowKind,
    /// Its index among the general form's rows `[box (n_v); general (n_g)]`: its limits and
    /// its multiplier there.
    pub index: usize,
    /// The row of this input whose side in the last answer this row takes in the hot start
    /// (one step later; the last step repeats, a slack keeps its own).
    pub shift: usize,
}

/// One input's rows when there are rate or output limits: the box rows first (`C_i`), then
/// the rate, output and slack rows; the variables `[y (N); ε (the input's slacks)]`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct InputRows {
    /// `y`-part of each row, `rows × N` row-major.
    pub y: Vec<f64>,
    /// `ε`-part of each row, `rows × s` row-major.
    pub e: Vec<f64>,
    /// The general form's index of each slack of this input (`ε_k` is variable `n_w + k`).
    pub slacks: Vec<usize>,
    /// `1 / w_s` of each slack (its Hessian entry is `w_s`, its linear term `w_s`).
    pub inv_weight: Vec<f64>,
    pub meta: Vec<RowMeta>,
    /// How each row's value follows from the box rows' (the step's row values without a
    /// product of their own), row by row.
    pub derive: Vec<Derive>,
    /// The `Γ_{r,t}` of the output rows over the box rows `t`, a row of `N` per output (an
    /// output's two sides share it; see [`Derive::Output`]).
    pub gamma: Vec<f64>,
}

/// A row value from the box row values `g_t = u_i(t) − u_i(k−1)` and the slacks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Derive {
    /// A box row (its own product `c_tᵀ y`).
    Box,
    /// Rate row `t`: `g_t − g_{t−1}` (`g_0` for the first).
    Rate(usize),
    /// An output row: `d Σ_t Γ_{r,t} g_t` (the input sequence through its Markov parameters,
    /// `Γ_r` row `r` of `gamma`) plus its slack term.
    Output(usize),
    /// Slack `k` of the input.
    Slack(usize),
}

/// The rows of a general-form QP that splits by input (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SplitRows {
    pub inputs: Vec<InputRows>,
    /// `n_w = N·m`, the input-sequence variables of the general form.
    pub nw: usize,
    /// `n_v`, all its variables (the box rows' count).
    pub nv: usize,
    /// The `(n, nrows)` [`consistent`](Self::consistent) last accepted.
    pub checked: std::cell::Cell<Option<(usize, usize)>>,
}

impl SplitRows {
    /// Whether every input's rows fit the horizon `n` and the general form's `nrows` rows (their
    /// sizes, derivations, indices and shifts): checked once when built, and cheaply per step.
    pub(crate) fn consistent(&self, n: usize, nrows: usize) -> bool {
        if self.checked.get() == Some((n, nrows)) {
            return true;
        }
        let ok = self.inputs.iter().all(|ir| {
            ir.y.len() == ir.meta.len() * n
                && ir.e.len() == ir.meta.len() * ir.slacks.len()
                && ir.inv_weight.len() == ir.slacks.len()
                && ir.derive.len() == ir.meta.len()
                && ir.derive.iter().all(|dv| match *dv {
                    Derive::Box => true,
                    Derive::Rate(t) => t < n,
                    Derive::Output(r) => (r + 1) * n <= ir.gamma.len(),
                    Derive::Slack(k) => k < ir.slacks.len(),
                })
                && ir.gamma.len() % n == 0
                && ir.meta.len() >= n
                && ir
                    .meta
                    .iter()
                    .all(|mt| mt.index < nrows && mt.shift < ir.meta.len())
                && ir.slacks.iter().all(|&k| self.nw + k < self.nv)
        });
        if ok {
            self.checked.set(Some((n, nrows)));
        }
        ok
    }

    /// Most rows and most slacks of any input.
    pub(super) fn sizes(&self) -> (usize, usize) {
        self.inputs.iter().fold((0, 0), |(r, s), i| {
            (r.max(i.meta.len()), s.max(i.slacks.len()))
        })
    }
}

/// The row limits of one step in the general form's order (`[box; general]`).
pub(crate) struct GeneralLimits<'a> {
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    pub glo: &'a [f64],
    pub ghi: &'a [f64],
}

/// The rows of one input as the solve sees them: box rows (`meta` empty, no slacks) or an
/// [`InputRows`].
#[derive(Clone, Copy)]
pub(super) struct Rows<'a> {
    pub n: usize,
    pub y: &'a [f64],
    pub s: usize,
    pub e: &'a [f64],
    pub inv_weight: &'a [f64],
    pub meta: &'a [RowMeta],
    pub derive: &'a [Derive],
    pub gamma: &'a [f64],
    pub d: f64,
}

impl<'a> Rows<'a> {
    pub(super) fn len(&self) -> usize {
        self.y.len() / self.n
    }

    pub(super) fn ry(&self, j: usize) -> &'a [f64] {
        &self.y[j * self.n..(j + 1) * self.n]
    }

    pub(super) fn re(&self, j: usize) -> &'a [f64] {
        &self.e[j * self.s..(j + 1) * self.s]
    }

    /// `d_i` for an output row (its `y`-part scales with the gain), else 1.
    pub(super) fn scale(&self, j: usize) -> f64 {
        match self.meta.get(j) {
            Some(RowMeta {
                kind: RowKind::Output(_),
                ..
            }) => self.d,
            _ => 1.0,
        }
    }
}
