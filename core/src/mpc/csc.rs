//! Compressed-column sparse storage, the solver-neutral form in which the QP laws hand `P` and
//! `A` to their solvers.

use crate::lti::Mat;

/// A sparse matrix in compressed-column storage (0-based), solver-neutral.
#[derive(Clone, Debug, PartialEq)]
pub struct Csc {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Column pointers (`cols + 1`).
    pub colptr: Vec<usize>,
    /// Row index of each stored entry.
    pub rowval: Vec<usize>,
    /// Value of each stored entry.
    pub nzval: Vec<f64>,
    /// Only the upper triangle is stored (a symmetric matrix).
    pub upper: bool,
}

impl Csc {
    /// The non-zero pattern of `m` (upper triangle and diagonal only if `upper`; the diagonal is
    /// always stored then, so a later update may fill it).
    pub fn from_dense(m: &Mat, upper: bool) -> Self {
        let (rows, cols) = m.shape();
        let mut colptr = Vec::with_capacity(cols + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..cols {
            let end = if upper { (j + 1).min(rows) } else { rows };
            for i in 0..end {
                let v = m[(i, j)];
                if v != 0.0 || (upper && i == j) {
                    rowval.push(i);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        Self {
            rows,
            cols,
            colptr,
            rowval,
            nzval,
            upper,
        }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.rowval.len()
    }

    /// Overwrite `out` (length nnz) with the entries of `m` at this pattern, without allocation.
    /// Returns false (and leaves `out` partly written) if `m` has a non-zero outside the pattern
    /// (in the upper triangle if `upper`) or a shape mismatch.
    pub fn values_from_dense(&self, m: &Mat, out: &mut [f64]) -> bool {
        if m.shape() != (self.rows, self.cols) || out.len() != self.nnz() {
            return false;
        }
        for j in 0..self.cols {
            let (s, e) = (self.colptr[j], self.colptr[j + 1]);
            let end = if self.upper {
                (j + 1).min(self.rows)
            } else {
                self.rows
            };
            let mut p = s;
            for i in 0..end {
                let v = m[(i, j)];
                if p < e && self.rowval[p] == i {
                    out[p] = v;
                    p += 1;
                } else if v != 0.0 {
                    return false;
                }
            }
        }
        true
    }
}
