//! Active-set polish of the general-form QP of a step with rate or output limits
//! ([`RowPolisher`]): `min ½ vᵀ P v + cᵀ v` s.t. `lo ≤ v ≤ hi`, `glo ≤ G v ≤ ghi`.

use crate::lti::Mat;
use nalgebra::Cholesky;

/// Relative tolerance of the feasibility and multiplier-sign checks.
const TOL: f64 = 1e-9;

/// Active-set polish of the general QP: given a guess of the active rows (box rows fix their
/// variable at a limit, general rows hold with equality), solve the equality-constrained
/// problem by the Schur complement of the free block `P_FF` (two Cholesky factorisations) and
/// accept the result only if it is an exact KKT point: every inactive row within its limits,
/// every multiplier of the right sign (`λ ≥ 0` on upper, `≤ 0` on lower limits, with
/// `P v + c + [I; G]ᵀ λ = 0`). Corrective passes: violated rows made active, wrong-sign ones
/// freed.
#[derive(Clone, Debug)]
pub struct RowPolisher {
    nv: usize,
    ng: usize,
    side: Vec<i8>,
    v: Vec<f64>,
    lambda: Vec<f64>,
}

impl RowPolisher {
    /// Buffers for `nv` variables and `ng` general rows.
    pub fn new(nv: usize, ng: usize) -> Self {
        Self {
            nv,
            ng,
            side: vec![0; nv + ng],
            v: vec![0.0; nv],
            lambda: vec![0.0; nv + ng],
        }
    }

    /// The guess (`+1` upper, `−1` lower, `0` inactive) of the rows `[box (nv); general (ng)]`.
    pub fn side_mut(&mut self) -> &mut [i8] {
        &mut self.side
    }

    /// The active set of the last pass.
    pub fn side(&self) -> &[i8] {
        &self.side
    }

    /// The polished solution.
    pub fn solution(&self) -> &[f64] {
        &self.v
    }

    /// Signed multipliers of `[box; general]` rows.
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// Polish from the current guess with at most `passes` passes; true at an exact KKT point.
    #[allow(clippy::too_many_arguments)]
    pub fn polish(
        &mut self,
        p: &Mat,
        c: &[f64],
        lo: &[f64],
        hi: &[f64],
        g: &Mat,
        glo: &[f64],
        ghi: &[f64],
        passes: usize,
    ) -> bool {
        (0..passes).any(|_| self.try_once(p, c, lo, hi, g, glo, ghi))
    }

    #[allow(clippy::too_many_arguments)]
    fn try_once(
        &mut self,
        p: &Mat,
        c: &[f64],
        lo: &[f64],
        hi: &[f64],
        g: &Mat,
        glo: &[f64],
        ghi: &[f64],
    ) -> bool {
        let (nv, ng) = (self.nv, self.ng);
        // a side on an infinite limit cannot be active
        for i in 0..nv + ng {
            let (l, h) = if i < nv {
                (lo[i], hi[i])
            } else {
                (glo[i - nv], ghi[i - nv])
            };
            if (self.side[i] == 1 && !h.is_finite()) || (self.side[i] == -1 && !l.is_finite()) {
                self.side[i] = 0;
            }
        }
        // an active row all of whose variables sit at a box limit: consistent (at its own limit)
        // it adds nothing; inconsistent, those variables are let go so the row can hold
        for r in 0..ng {
            let s = self.side[nv + r];
            if s == 0 || (0..nv).any(|i| g[(r, i)] != 0.0 && self.side[i] == 0) {
                continue;
            }
            let lim = if s > 0 { ghi[r] } else { glo[r] };
            let mut x = 0.0;
            for i in 0..nv {
                if g[(r, i)] != 0.0 {
                    x += g[(r, i)] * if self.side[i] > 0 { hi[i] } else { lo[i] };
                }
            }
            if (x - lim).abs() > TOL * lim.abs().max(1.0) {
                // free the one whose bound pushes least (smallest signed gradient multiplier)
                let mut best: Option<(usize, f64)> = None;
                for i in 0..nv {
                    if g[(r, i)] == 0.0 {
                        continue;
                    }
                    let mut grad = c[i];
                    for j in 0..nv {
                        if self.side[j] != 0 {
                            grad += p[(i, j)] * if self.side[j] > 0 { hi[j] } else { lo[j] };
                        }
                    }
                    let push = -(self.side[i] as f64) * grad;
                    if best.is_none_or(|(_, b)| push < b) {
                        best = Some((i, push));
                    }
                }
                if let Some((i, _)) = best {
                    self.side[i] = 0;
                }
            }
        }
        let free: Vec<usize> = (0..nv).filter(|i| self.side[*i] == 0).collect();
        // an active row with no free variable is held by the box rows alone (e.g. the first rate
        // row when u(k) sits at its bound): it adds no equation, it is checked like an inactive
        // row below
        let mut act: Vec<usize> = (0..ng)
            .filter(|r| self.side[nv + r] != 0 && free.iter().any(|i| g[(*r, *i)] != 0.0))
            .collect();
        for r in 0..ng {
            if self.side[nv + r] != 0 && !act.contains(&r) {
                self.side[nv + r] = 0;
            }
        }
        for i in 0..nv {
            match self.side[i] {
                1 => self.v[i] = hi[i],
                -1 => self.v[i] = lo[i],
                _ => {}
            }
        }
        let (nf, k) = (free.len(), act.len());
        if k > nf {
            // more equality rows than free variables: dependent, not this set
            self.drop_excess(k - nf);
            return false;
        }
        if nf > 0 {
            // r_F = −(c_F + P_FA v_A); target b_W = limit − G_WA v_A
            let pff = Mat::from_fn(nf, nf, |a, b| p[(free[a], free[b])]);
            let mut r = nalgebra::DVector::from_fn(nf, |a, _| {
                let i = free[a];
                let mut s = -c[i];
                for j in 0..nv {
                    if self.side[j] != 0 {
                        s -= p[(i, j)] * self.v[j];
                    }
                }
                s
            });
            let Some(chol) = Cholesky::new(pff) else {
                return false;
            };
            if k > 0 {
                let gwf = Mat::from_fn(k, nf, |a, b| g[(act[a], free[b])]);
                let target = nalgebra::DVector::from_fn(k, |a, _| {
                    let row = act[a];
                    let lim = if self.side[nv + row] == 1 {
                        ghi[row]
                    } else {
                        glo[row]
                    };
                    let mut s = lim;
                    for j in 0..nv {
                        if self.side[j] != 0 {
                            s -= g[(row, j)] * self.v[j];
                        }
                    }
                    s
                });
                // S μ = G_WF P⁻¹ r − b,  S = G_WF P⁻¹ G_WFᵀ; rows dependent on earlier ones (an
                // interior-point answer marks every weakly active row of a degenerate optimum)
                // are left out of the equations and checked as inactive rows
                let pinv_gt = chol.solve(&gwf.transpose());
                let pinv_r = chol.solve(&r);
                let s = &gwf * &pinv_gt;
                let rhs = &gwf * &pinv_r - target;
                let keep = independent_rows(&s);
                if keep.is_empty() {
                    return false;
                }
                let sk = Mat::from_fn(keep.len(), keep.len(), |a, b| s[(keep[a], keep[b])]);
                let rk = nalgebra::DVector::from_fn(keep.len(), |a, _| rhs[keep[a]]);
                let Some(schur) = Cholesky::new(sk) else {
                    return false;
                };
                let mu = schur.solve(&rk);
                let gk = Mat::from_fn(keep.len(), nf, |a, b| gwf[(keep[a], b)]);
                r -= gk.transpose() * &mu;
                let kept: Vec<usize> = keep.iter().map(|a| act[*a]).collect();
                for row in &act {
                    if !kept.contains(row) {
                        self.side[nv + row] = 0;
                    }
                }
                for (a, row) in kept.iter().enumerate() {
                    self.lambda[nv + row] = mu[a];
                }
                act = kept;
            }
            let vf = chol.solve(&r);
            for (a, &i) in free.iter().enumerate() {
                self.v[i] = vf[a];
            }
        } else if k > 0 {
            self.drop_excess(k);
            return false;
        }
        for r in 0..ng {
            if self.side[nv + r] == 0 {
                self.lambda[nv + r] = 0.0;
            }
        }
        // box multipliers: λ_i = −(P v + c + G_Wᵀ μ)_i on the fixed variables
        let scale = c.iter().fold(1f64, |a, x| a.max(x.abs()));
        let mut ok = self.v.iter().all(|x| x.is_finite());
        for i in 0..nv {
            let mut grad = c[i];
            for j in 0..nv {
                grad += p[(i, j)] * self.v[j];
            }
            for &row in &act {
                grad += g[(row, i)] * self.lambda[nv + row];
            }
            match self.side[i] {
                0 => {
                    self.lambda[i] = 0.0;
                    if self.v[i] > hi[i] + TOL * hi[i].abs().max(1.0) {
                        self.side[i] = 1;
                        ok = false;
                    } else if self.v[i] < lo[i] - TOL * lo[i].abs().max(1.0) {
                        self.side[i] = -1;
                        ok = false;
                    } else {
                        self.v[i] = self.v[i].clamp(lo[i], hi[i]);
                    }
                }
                s => {
                    let lam = -grad;
                    self.lambda[i] = lam;
                    if (s as f64) * lam < -TOL * scale {
                        self.side[i] = 0;
                        ok = false;
                    }
                }
            }
        }
        for r in 0..ng {
            let s = self.side[nv + r];
            if s != 0 {
                if (s as f64) * self.lambda[nv + r] < -TOL * scale {
                    self.side[nv + r] = 0;
                    ok = false;
                }
                continue;
            }
            let mut x = 0.0;
            for j in 0..nv {
                x += g[(r, j)] * self.v[j];
            }
            if x > ghi[r] + TOL * ghi[r].abs().max(1.0) {
                self.side[nv + r] = 1;
                ok = false;
            } else if x < glo[r] - TOL * glo[r].abs().max(1.0) {
                self.side[nv + r] = -1;
                ok = false;
            }
        }
        ok
    }

    /// Free the last `count` active general rows (a set with more equalities than freedom).
    fn drop_excess(&mut self, count: usize) {
        let nv = self.nv;
        let mut left = count;
        for s in self.side[nv..].iter_mut().rev() {
            if left == 0 {
                break;
            }
            if *s != 0 {
                *s = 0;
                left -= 1;
            }
        }
    }
}

/// The rows of the symmetric positive semidefinite `s` that a Cholesky factorisation in order
/// keeps with a pivot above `1e-10` of the row's diagonal (the others depend on earlier ones).
fn independent_rows(s: &Mat) -> Vec<usize> {
    let k = s.nrows();
    let mut keep: Vec<usize> = Vec::with_capacity(k);
    // rows of L for the kept rows, over the kept columns
    let mut l: Vec<Vec<f64>> = Vec::with_capacity(k);
    for j in 0..k {
        let d0 = s[(j, j)];
        if !(d0 > 0.0 && d0.is_finite()) {
            continue;
        }
        let mut row = Vec::with_capacity(keep.len() + 1);
        for (a, &i) in keep.iter().enumerate() {
            let mut v = s[(j, i)];
            for b in 0..a {
                v -= row[b] * l[a][b];
            }
            row.push(v / l[a][a]);
        }
        let d = d0 - row.iter().map(|x| x * x).sum::<f64>();
        if d > 1e-10 * d0 {
            row.push(d.sqrt());
            l.push(row);
            keep.push(j);
        }
    }
    keep
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½‖v − t‖² s.t. v0 + v1 ≤ 1, 0 ≤ v ≤ 2 with t = (2, 2): optimum (0.5, 0.5), μ = 1.5.
    #[test]
    fn one_general_row() {
        let p = Mat::identity(2, 2);
        let c = [-2.0, -2.0];
        let g = Mat::from_row_slice(1, 2, &[1.0, 1.0]);
        let mut pol = RowPolisher::new(2, 1);
        assert!(pol.polish(
            &p,
            &c,
            &[0.0, 0.0],
            &[2.0, 2.0],
            &g,
            &[f64::NEG_INFINITY],
            &[1.0],
            4
        ));
        assert!((pol.solution()[0] - 0.5).abs() < 1e-14);
        assert!((pol.multipliers()[2] - 1.5).abs() < 1e-14);
        assert_eq!(pol.side(), &[0, 0, 1]);
    }

    /// t = (3, −1): the row and the lower box of v1 are active: v = (1, 0).
    #[test]
    fn row_and_box() {
        let p = Mat::identity(2, 2);
        let c = [-3.0, 1.0];
        let g = Mat::from_row_slice(1, 2, &[1.0, 1.0]);
        let mut pol = RowPolisher::new(2, 1);
        assert!(pol.polish(
            &p,
            &c,
            &[0.0, 0.0],
            &[2.0, 2.0],
            &g,
            &[f64::NEG_INFINITY],
            &[1.0],
            6
        ));
        let v = pol.solution();
        assert!((v[0] - 1.0).abs() < 1e-14 && v[1].abs() < 1e-14, "{v:?}");
        // stationarity: v − t + λ_box + Gᵀ μ = 0
        let l = pol.multipliers();
        assert!((v[0] - 3.0 + l[0] + l[2]).abs() < 1e-13);
        assert!((v[1] + 1.0 + l[1] + l[2]).abs() < 1e-13);
        assert!(l[1] <= 0.0 && l[2] >= 0.0);
    }
}
