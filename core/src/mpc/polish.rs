//! Active-set polish of a box-constrained QP ([`BoxPolisher`]) and the small dense Cholesky it
//! factors the free block with.

use crate::lti::Mat;

/// In-place Cholesky `A = L Lᵀ` of the leading `n×n` block of `a` (column-major, lower part
/// used and overwritten); left-looking by columns, skipping zero multipliers (so a matrix that
/// is block diagonal up to a permutation costs only its blocks). False on a non-positive pivot.
fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        for k in 0..j {
            let ljk = a[k * n + j];
            if ljk != 0.0 {
                let (left, right) = a.split_at_mut(j * n);
                let colk = &left[k * n + j..k * n + n];
                let colj = &mut right[j..n];
                for (x, y) in colj.iter_mut().zip(colk) {
                    *x -= ljk * y;
                }
            }
        }
        let d = a[j * n + j];
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        for x in &mut a[j * n + j..j * n + n] {
            *x /= d;
        }
    }
    true
}

/// Solve `L Lᵀ x = b` in place with the factor of [`cholesky_in_place`].
fn cholesky_solve_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    for j in 0..n {
        b[j] /= l[j * n + j];
        let bj = b[j];
        for (bi, lij) in b[j + 1..n].iter_mut().zip(&l[j * n + j + 1..j * n + n]) {
            *bi -= lij * bj;
        }
    }
    for j in (0..n).rev() {
        let s: f64 = l[j * n + j + 1..j * n + n]
            .iter()
            .zip(&b[j + 1..n])
            .map(|(a, x)| a * x)
            .sum();
        b[j] = (b[j] - s) / l[j * n + j];
    }
}

/// Active-set polish of a box-constrained QP `min ½ vᵀ P v + cᵀ v`, `lo ≤ v ≤ hi` (the
/// constrained MPC step in a box formulation): given a guess of which bounds are active (from an
/// interior-point answer), fix those variables at their bounds, solve the reduced equality
/// system `P_FF v_F = −(c_F + P_FA v_A)` by Cholesky, and accept the result only if it is an
/// exact KKT point: `v_F` within the bounds and the multipliers `λ_A = −(P v + c)_A` of the
/// right sign (`≥ 0` on upper, `≤ 0` on lower bounds). Up to three corrective passes
/// (wrong-sign multipliers freed, violated free variables fixed) are tried. Buffers are preallocated.
#[derive(Clone, Debug)]
pub struct BoxPolisher {
    n: usize,
    side: Vec<i8>,
    free: Vec<usize>,
    chol: Vec<f64>,
    rhs: Vec<f64>,
    v: Vec<f64>,
    lambda: Vec<f64>,
}

/// Relative tolerance of the polish's feasibility and multiplier-sign checks.
const POLISH_TOL: f64 = 1e-9;
/// Passes of the polish (the first from the guess, then corrective ones).
const POLISH_PASSES: usize = 4;

impl BoxPolisher {
    /// Buffers for `n` variables.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            side: vec![0; n],
            free: Vec::with_capacity(n),
            chol: vec![0.0; n * n],
            rhs: vec![0.0; n],
            v: vec![0.0; n],
            lambda: vec![0.0; n],
        }
    }

    /// The active-set guess to fill before [`polish`](Self::polish): `+1` upper bound active,
    /// `−1` lower, `0` free.
    pub fn side_mut(&mut self) -> &mut [i8] {
        &mut self.side
    }

    /// The active set of the last pass (after a successful polish: the optimum's).
    pub fn side(&self) -> &[i8] {
        &self.side
    }

    /// The polished solution (valid after `polish` returned true).
    pub fn solution(&self) -> &[f64] {
        &self.v
    }

    /// Its signed multipliers `λ = −(P v + c)` on the active variables, 0 on the free ones.
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// Polish from the current guess; true if an exact KKT point was found.
    pub fn polish(&mut self, p: &Mat, c: &[f64], lo: &[f64], hi: &[f64]) -> bool {
        self.polish_passes(p, c, lo, hi, POLISH_PASSES)
    }

    /// [`polish`](Self::polish) with at most `passes` passes (each one Cholesky factorisation).
    pub fn polish_passes(
        &mut self,
        p: &Mat,
        c: &[f64],
        lo: &[f64],
        hi: &[f64],
        passes: usize,
    ) -> bool {
        (0..passes).any(|_| self.try_once(p, c, lo, hi).is_ok())
    }

    fn try_once(&mut self, p: &Mat, c: &[f64], lo: &[f64], hi: &[f64]) -> Result<(), ()> {
        let n = self.n;
        self.free.clear();
        for i in 0..n {
            match self.side[i] {
                1 => self.v[i] = hi[i],
                -1 => self.v[i] = lo[i],
                _ => self.free.push(i),
            }
        }
        let nf = self.free.len();
        let ps = p.as_slice();
        if nf > 0 {
            // rhs_F = −(c_F + P_FA v_A); chol = P_FF
            for (a, &i) in self.free.iter().enumerate() {
                let mut r = -c[i];
                for j in 0..n {
                    if self.side[j] != 0 {
                        r -= ps[j * n + i] * self.v[j];
                    }
                }
                self.rhs[a] = r;
                for (b, &j) in self.free.iter().enumerate() {
                    self.chol[b * nf + a] = ps[j * n + i];
                }
            }
            if !cholesky_in_place(&mut self.chol[..nf * nf], nf) {
                return Err(());
            }
            cholesky_solve_in_place(&self.chol[..nf * nf], nf, &mut self.rhs[..nf]);
            for (a, &i) in self.free.iter().enumerate() {
                self.v[i] = self.rhs[a];
            }
        }
        // multipliers and checks
        let scale = c.iter().fold(1f64, |a, x| a.max(x.abs()));
        let mut ok = true;
        for i in 0..n {
            let g: f64 = ps[i * n..(i + 1) * n]
                .iter()
                .zip(&self.v)
                .map(|(a, x)| a * x)
                .sum::<f64>()
                + c[i];
            let range = hi[i] - lo[i];
            match self.side[i] {
                0 => {
                    self.lambda[i] = 0.0;
                    let tol = POLISH_TOL * range;
                    if self.v[i] > hi[i] + tol {
                        self.side[i] = 1;
                        ok = false;
                    } else if self.v[i] < lo[i] - tol {
                        self.side[i] = -1;
                        ok = false;
                    } else {
                        self.v[i] = self.v[i].clamp(lo[i], hi[i]);
                    }
                }
                s => {
                    let lam = -g;
                    self.lambda[i] = lam;
                    if (s as f64) * lam < -POLISH_TOL * scale {
                        self.side[i] = 0;
                        ok = false;
                    }
                }
            }
        }
        if ok && self.v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(())
        }
    }
}
