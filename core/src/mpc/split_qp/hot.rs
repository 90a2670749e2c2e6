//! What a split solve starts from: the last answer's active rows and multipliers per input,
//! and for each group of rows (box, rate, output, slack) whether they take their sides from
//! the row one step later (the plan carried out as planned: the last answer shifted) or from
//! the same row (the plan repeated, as at a steady state held against a limit). After each
//! answer the start that would have been closer to it is chosen for the next step's group.

use super::rows::{RowKind, Rows};

/// The row groups whose start is chosen apart.
const GROUPS: usize = 4;

/// The last answers and the start chosen per input and group.
#[derive(Clone, Debug)]
pub(super) struct Memory {
    /// Rows per input (the stride of `sides` and `mults`).
    nr: usize,
    /// Sides of the last answer's active rows (`+1` upper, `−1` lower, `0` inactive), input-
    /// major (`i·nr + j`).
    sides: Vec<i8>,
    /// Their multipliers (the hot start's dual point).
    mults: Vec<f64>,
    /// Per input and group: take the sides shifted one step (else in place).
    shifted: Vec<[bool; GROUPS]>,
    /// Per row of the input being solved: the row one step later, and the row's group.
    later: Vec<usize>,
    group: Vec<u8>,
    /// The rows described in `later` and `group`.
    nrow: usize,
    /// An answer's sides by row (scratch).
    answer: Vec<i8>,
}

impl Memory {
    pub(super) fn new(nr: usize, m: usize) -> Self {
        Self {
            nr,
            sides: vec![0; nr * m],
            mults: vec![0.0; nr * m],
            shifted: vec![[true; GROUPS]; m],
            later: vec![0; nr],
            group: vec![0; nr],
            nrow: 0,
            answer: vec![0; nr],
        }
    }

    /// Forget every input's last answer.
    pub(super) fn forget(&mut self) {
        self.sides.iter_mut().for_each(|s| *s = 0);
    }

    /// Describe the rows of the input about to be solved.
    pub(super) fn describe(&mut self, rows: Rows<'_>) {
        let n = rows.n;
        self.nrow = rows.len().min(self.nr);
        for j in 0..self.nrow {
            let (later, group) = match rows.meta.get(j) {
                None => ((j + 1).min(n - 1), 0),
                Some(mt) => (
                    mt.shift,
                    match mt.kind {
                        RowKind::Input => 0,
                        RowKind::Rate | RowKind::RateFirst => 1,
                        RowKind::Output(_) => 2,
                        RowKind::Slack => 3,
                    },
                ),
            };
            self.later[j] = later;
            self.group[j] = group;
        }
    }

    /// Row `j`'s start for input `i`: the side and multiplier of the row it follows.
    pub(super) fn start(&self, i: usize, j: usize) -> (i8, f64) {
        let from = if self.shifted[i][usize::from(self.group[j])] {
            self.later[j]
        } else {
            j
        };
        (
            self.sides[i * self.nr + from],
            self.mults[i * self.nr + from],
        )
    }

    /// Whether any row of input `i` starts active.
    pub(super) fn any(&self, i: usize) -> bool {
        (0..self.nrow).any(|j| self.start(i, j).0 != 0)
    }

    /// Input `i`'s answer (its working set and multipliers; those at 0 count as inactive):
    /// for each group the start closer to it (fewer rows on another side) chosen for the next
    /// step, then the answer kept.
    pub(super) fn record(&mut self, i: usize, set: &[(usize, i8)], lam: &[f64]) {
        let (nr, nrow) = (self.nr, self.nrow);
        self.answer[..nrow].iter_mut().for_each(|s| *s = 0);
        for (&(j, s), &l) in set.iter().zip(lam) {
            if l > 0.0 && j < nrow {
                self.answer[j] = s;
            }
        }
        let last = &self.sides[i * nr..(i + 1) * nr];
        let (mut miss_shifted, mut miss_same) = ([0usize; GROUPS], [0usize; GROUPS]);
        for j in 0..nrow {
            let (a, g) = (self.answer[j], usize::from(self.group[j]));
            miss_shifted[g] += usize::from(a != last[self.later[j]]);
            miss_same[g] += usize::from(a != last[j]);
        }
        for (g, shifted) in self.shifted[i].iter_mut().enumerate() {
            *shifted = miss_shifted[g] <= miss_same[g];
        }
        let sides = &mut self.sides[i * nr..(i + 1) * nr];
        sides.iter_mut().for_each(|s| *s = 0);
        let mults = &mut self.mults[i * nr..(i + 1) * nr];
        for (&(j, s), &l) in set.iter().zip(lam) {
            if l > 0.0 && j < nr {
                sides[j] = s;
                mults[j] = l;
            }
        }
    }

    /// Input `i` answered with nothing active.
    pub(super) fn clear(&mut self, i: usize) {
        let nr = self.nr;
        self.sides[i * nr..(i + 1) * nr]
            .iter_mut()
            .for_each(|s| *s = 0);
    }
}
