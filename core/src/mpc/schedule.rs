//! Scheduled input gain (METHOD §4, the paper's Sec. 4.2): per input a static gain `k_i(|u_i|)`
//! given as a piecewise-linear table, and the prediction input matrix
//! `B(u(k−1)) = B_nk · diag(k_i(|u_i(k−1)|) / k_i(0))`, held over the horizon.

use super::LawError;
use crate::lti::Mat;
use serde::{Deserialize, Serialize};

/// Per-input piecewise-linear gain tables `k_i(|u_i|)/k_i(0)` (Sec. 4.2).
///
/// Table `i` is `(breakpoints, values)`: breakpoints of `|u_i|` (finite, `≥ 0`, strictly
/// increasing), values the gain at each breakpoint (finite, `> 0`). Values are normalised at
/// construction by the table's value at `|u| = 0`, so a table of raw gains `k_i` and a table of
/// ratios give the same factors. Below the first and beyond the last breakpoint the gain is held
/// constant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GainSchedule {
    tables: Vec<(Vec<f64>, Vec<f64>)>,
}

/// Linear interpolation in a validated table, constant outside its breakpoints.
fn interpolate(bp: &[f64], val: &[f64], a: f64) -> f64 {
    let last = bp.len() - 1;
    if a <= bp[0] {
        return val[0];
    }
    if a >= bp[last] {
        return val[last];
    }
    // first breakpoint strictly above a (exists: a < bp[last])
    let j = bp.partition_point(|&b| b <= a);
    let (b0, b1, v0, v1) = (bp[j - 1], bp[j], val[j - 1], val[j]);
    v0 + (v1 - v0) * (a - b0) / (b1 - b0)
}

impl GainSchedule {
    /// Validate the tables (one per input) and normalise each by its value at `|u| = 0`.
    pub fn new(tables: Vec<(Vec<f64>, Vec<f64>)>) -> Result<Self, LawError> {
        if tables.is_empty() {
            return Err(LawError::Schedule(
                "a gain schedule needs one table per input, got none".into(),
            ));
        }
        let mut out = Vec::with_capacity(tables.len());
        for (i, (bp, val)) in tables.into_iter().enumerate() {
            if bp.is_empty() || bp.len() != val.len() {
                return Err(LawError::Schedule(format!(
                    "input {i}: the table needs as many gains as breakpoints (at least one), \
                     got {} breakpoints and {} gains",
                    bp.len(),
                    val.len()
                )));
            }
            if bp.iter().any(|b| !b.is_finite() || *b < 0.0) {
                return Err(LawError::Schedule(format!(
                    "input {i}: breakpoints of |u| must be finite and non-negative"
                )));
            }
            if bp.windows(2).any(|w| w[1] <= w[0]) {
                return Err(LawError::Schedule(format!(
                    "input {i}: breakpoints of |u| must be strictly increasing"
                )));
            }
            if val.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                return Err(LawError::Schedule(format!(
                    "input {i}: gains must be finite and positive (a zero or negative gain \
                     would remove or reverse the input's effect)"
                )));
            }
            let k0 = interpolate(&bp, &val, 0.0);
            let val = val.iter().map(|v| v / k0).collect();
            out.push((bp, val));
        }
        Ok(Self { tables: out })
    }

    /// The same table for each of `m` inputs (e.g. the quadrotor's, docs/quadrotor.md).
    pub fn uniform(m: usize, breakpoints: Vec<f64>, gains: Vec<f64>) -> Result<Self, LawError> {
        Self::new(vec![(breakpoints, gains); m])
    }

    /// Number of inputs (tables).
    pub fn ninputs(&self) -> usize {
        self.tables.len()
    }

    /// The normalised tables `(breakpoints, k_i/k_i(0))`.
    pub fn tables(&self) -> &[(Vec<f64>, Vec<f64>)] {
        &self.tables
    }

    /// `out_i = k_i(|u_prev_i|)/k_i(0)` by linear interpolation (constant beyond the last
    /// breakpoint) without allocation. Errors on wrong lengths or NaN/Inf in `u_prev`.
    pub fn factors(&self, u_prev: &[f64], out: &mut [f64]) -> Result<(), LawError> {
        let m = self.tables.len();
        if u_prev.len() != m {
            return Err(LawError::Length {
                what: "u_prev",
                expected: m,
                got: u_prev.len(),
            });
        }
        if out.len() != m {
            return Err(LawError::Length {
                what: "gain factors",
                expected: m,
                got: out.len(),
            });
        }
        if u_prev.iter().any(|u| !u.is_finite()) {
            return Err(LawError::NonFiniteInput { what: "u_prev" });
        }
        for ((o, (bp, val)), u) in out.iter_mut().zip(&self.tables).zip(u_prev) {
            *o = interpolate(bp, val, u.abs());
        }
        Ok(())
    }

    /// `B_nk · diag(factors)` (the scheduled prediction input matrix `B(u(k−1))`).
    pub fn scaled_input_matrix(b_nk: &Mat, factors: &[f64]) -> Result<Mat, LawError> {
        if factors.len() != b_nk.ncols() {
            return Err(LawError::Length {
                what: "gain factors",
                expected: b_nk.ncols(),
                got: factors.len(),
            });
        }
        let mut b = b_nk.clone();
        for (j, f) in factors.iter().enumerate() {
            b.column_mut(j).scale_mut(*f);
        }
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadrotor_table_interpolates_and_holds() {
        let s = GainSchedule::uniform(
            2,
            vec![0.0, 0.25, 0.5, 0.75, 1.0],
            vec![1.0, 0.9125, 0.825, 0.7375, 0.65],
        )
        .unwrap();
        let mut f = [0.0; 2];
        s.factors(&[0.125, -0.6], &mut f).unwrap();
        assert!((f[0] - (1.0 + 0.9125) / 2.0).abs() < 1e-15);
        assert!((f[1] - (0.825 + 0.4 * (0.7375 - 0.825))).abs() < 1e-15);
        s.factors(&[-3.0, 1.0], &mut f).unwrap();
        assert_eq!(f, [0.65, 0.65]);
        s.factors(&[0.0, 0.5], &mut f).unwrap();
        assert_eq!(f, [1.0, 0.825]);
        assert!(s.factors(&[f64::NAN, 0.0], &mut f).is_err());
        assert!(s.factors(&[0.0], &mut f).is_err());
    }

    #[test]
    fn raw_gains_are_normalised_and_bad_tables_rejected() {
        let s = GainSchedule::new(vec![(vec![0.0, 1.0], vec![2.0, 1.0])]).unwrap();
        let mut f = [0.0];
        s.factors(&[0.5], &mut f).unwrap();
        assert!((f[0] - 0.75).abs() < 1e-15);
        // first breakpoint above zero: constant below it
        let s = GainSchedule::new(vec![(vec![0.5, 1.0], vec![4.0, 2.0])]).unwrap();
        s.factors(&[0.1], &mut f).unwrap();
        assert_eq!(f[0], 1.0);
        s.factors(&[2.0], &mut f).unwrap();
        assert_eq!(f[0], 0.5);
        for bad in [
            vec![(vec![], vec![])],
            vec![(vec![0.0, 1.0], vec![1.0])],
            vec![(vec![0.0, 0.0], vec![1.0, 1.0])],
            vec![(vec![-1.0, 1.0], vec![1.0, 1.0])],
            vec![(vec![0.0, 1.0], vec![1.0, 0.0])],
            vec![(vec![0.0, f64::NAN], vec![1.0, 1.0])],
        ] {
            assert!(GainSchedule::new(bad).is_err());
        }
        assert!(GainSchedule::new(vec![]).is_err());
        let b = Mat::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]);
        let bs = GainSchedule::scaled_input_matrix(&b, &[0.5, 2.0]).unwrap();
        assert_eq!(bs, Mat::from_row_slice(2, 2, &[0.5, 4.0, 1.5, 8.0]));
    }
}
