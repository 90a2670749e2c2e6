//! Invariant (transmission and decoupling) zeros of a state-space realisation.
//!
//! The zeros are the finite values `λ` where the system matrix `S(λ) = [[A − λI, B], [C, D]]`
//! loses rank below its normal rank. They are computed as in Emami-Naeini & Van Dooren (1982,
//! "Computation of zeros of linear multivariable systems", Automatica 18(4)), the method of
//! SLICOT `AB08ND` used by python-control's `zeros()`: orthogonal reductions of `S` to a system
//! with the same finite zeros and `D` of full row rank, the same on the dual (pertransposed)
//! system, which leaves `D` square and invertible, then a column compression of `[C D]` giving a
//! regular pencil `A_f − λ B_f` whose generalized eigenvalues (QZ, `faer`) are the zeros.

use super::linalg::{balance_system_matrix, compress_rows, full_svd, rank_of};
use super::ss::{check_system, LtiError, Mat, StateSpace};
use num_complex::Complex64;

/// A system `(A, B, C, D)` being reduced.
struct Quad {
    a: Mat,
    b: Mat,
    c: Mat,
    d: Mat,
}

impl Quad {
    fn dual(self) -> Quad {
        Quad {
            a: self.a.transpose(),
            b: self.c.transpose(),
            c: self.b.transpose(),
            d: self.d.transpose(),
        }
    }
}

/// One Emami-Naeini–Van Dooren reduction: a system with the same finite zeros whose `D` has full
/// row rank. Each pass row-compresses `D`; the rows left with zero feedthrough, `C₂ x = 0`, force
/// the `τ = rank C₂` states they see to zero, which turns those states' equations into new
/// output rows `A₂₁ x₁ + B₂ u` and removes `τ` states.
fn reduce(mut q: Quad, tol: f64, svlmax: f64) -> Result<Quad, LtiError> {
    loop {
        let n = q.a.nrows();
        let m = q.b.ncols();
        let p = q.c.nrows();
        if p == 0 {
            return Ok(q);
        }
        // Row compression of D: Uᵀ D = [D₁; 0], D₁ of full row rank σ.
        let (ut, sigma) = compress_rows(&q.d, tol, svlmax)?;
        let mut d = &ut * &q.d;
        let c = &ut * &q.c;
        d.rows_mut(sigma, p - sigma).fill(0.0);
        if sigma == p {
            return Ok(Quad {
                a: q.a,
                b: q.b,
                c,
                d,
            });
        }
        let c1 = c.rows(0, sigma).into_owned();
        let d1 = d.rows(0, sigma).into_owned();
        let c2 = c.rows(sigma, p - sigma).into_owned();
        let (u2t, tau) = compress_rows(&c2, tol, svlmax)?;
        if tau == 0 || n == 0 {
            // The remaining rows of S are zero: drop them (no effect on the zeros).
            return Ok(Quad {
                a: q.a,
                b: q.b,
                c: c1,
                d: d1,
            });
        }
        // Ĉ₂ (τ×n, full row rank), then a state basis V = [V₂⊥, V₂] with Ĉ₂ V = [0, R],
        // R (τ×τ) invertible: V from the QR of Ĉ₂ᵀ (its first τ columns span the rows of Ĉ₂).
        let c2hat = (&u2t * &c2).rows(0, tau).into_owned();
        let (qc, _) = compress_rows(&c2hat.transpose(), tol, svlmax)?;
        let v = qc.transpose();
        let mut vv = Mat::zeros(n, n);
        vv.columns_mut(0, n - tau)
            .copy_from(&v.columns(tau, n - tau));
        vv.columns_mut(n - tau, tau).copy_from(&v.columns(0, tau));
        let a = vv.transpose() * &q.a * &vv;
        let b = vv.transpose() * &q.b;
        let c1 = c1 * &vv;
        let n1 = n - tau;
        let mut cn = Mat::zeros(sigma + tau, n1);
        cn.rows_mut(0, sigma).copy_from(&c1.columns(0, n1));
        cn.rows_mut(sigma, tau)
            .copy_from(&a.view((n1, 0), (tau, n1)));
        let mut dn = Mat::zeros(sigma + tau, m);
        dn.rows_mut(0, sigma).copy_from(&d1);
        dn.rows_mut(sigma, tau).copy_from(&b.rows(n1, tau));
        q = Quad {
            a: a.view((0, 0), (n1, n1)).into_owned(),
            b: b.rows(0, n1).into_owned(),
            c: cn,
            d: dn,
        };
    }
}

/// Generalized eigenvalues `α/β` of the real pencil `(A, B)` by the QZ algorithm; pairs with
/// `|β| ≤ ε·‖B‖·n` relative to `|α|` are infinite and left out.
fn finite_generalized_eigenvalues(a: &Mat, b: &Mat) -> Result<Vec<Complex64>, LtiError> {
    let n = a.nrows();
    if n == 0 {
        return Ok(Vec::new());
    }
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::gevd::{gevd_real, gevd_scratch, ComputeEigenvectors};
    let mut fa = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    let mut fb = faer::Mat::<f64>::from_fn(n, n, |i, j| b[(i, j)]);
    let mut s_re = faer::diag::Diag::<f64>::zeros(n);
    let mut s_im = faer::diag::Diag::<f64>::zeros(n);
    let mut s_beta = faer::diag::Diag::<f64>::zeros(n);
    let par = faer::Par::Seq;
    let req = gevd_scratch::<f64>(
        n,
        ComputeEigenvectors::No,
        ComputeEigenvectors::No,
        par,
        Default::default(),
    );
    let mut buf = MemBuffer::new(req);
    gevd_real(
        fa.as_mut(),
        fb.as_mut(),
        s_re.as_mut(),
        s_im.as_mut(),
        s_beta.as_mut(),
        None,
        None,
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|e| LtiError::Numerical(format!("QZ iteration failed: {e:?}")))?;
    let bnorm = b.norm().max(f64::MIN_POSITIVE);
    let anorm = a.norm().max(f64::MIN_POSITIVE);
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    while i < n {
        let alpha = Complex64::new(s_re[i], s_im[i]);
        let beta = s_beta[i];
        // A complex pair is stored as two consecutive entries with opposite imaginary parts.
        // faer 0.24's QZ deflation of a 2×2 block stores the first entry's β for the second
        // entry while scaling its α by another factor (LAPACK DHGEQZ stores B2A), so only the
        // first entry of a pair is trusted and the second is its conjugate.
        let pair = s_im[i] != 0.0 && i + 1 < n && s_im[i + 1] * s_im[i] < 0.0;
        let step = if pair { 2 } else { 1 };
        let infinite =
            beta.abs() / bnorm <= (n as f64) * f64::EPSILON * (alpha.norm() / anorm).max(1.0);
        if !infinite {
            let z = alpha / beta;
            if !(z.re.is_finite() && z.im.is_finite()) {
                return Err(LtiError::Numerical(
                    "QZ returned a non-finite eigenvalue".into(),
                ));
            }
            out.push(z);
            if pair {
                out.push(z.conj());
            }
        }
        i += step;
    }
    Ok(out)
}

/// Invariant zeros of the realisation `sys` (Emami-Naeini & Van Dooren 1982, SLICOT `AB08ND`),
/// for square and non-square systems, with or without feedthrough; zeros at infinity are not
/// returned. Decoupling zeros (uncontrollable or unobservable modes) of a non-minimal
/// realisation are invariant zeros and are included. The system is balanced first (an exact
/// diagonal state scaling, as `AB08ND` with `EQUIL = 'S'`); rank decisions use the tolerance
/// `(n+p)(n+m)·ε` relative to `‖[[A, B], [C, D]]‖_F` (`AB08ND`'s default is the smaller
/// `√((n+p)(n+m))·ε`, which misses zeros of some connections, see `gen_structure.py`), and the
/// compressions are pivoted Householder QRs, which keep exact zeros (block structure) exact.
pub fn zeros(sys: &StateSpace) -> Result<Vec<Complex64>, LtiError> {
    check_system(Some("zeros"), sys)?;
    let (n, m, p) = (sys.nstates(), sys.ninputs(), sys.noutputs());
    if n == 0 {
        return Ok(Vec::new());
    }
    // Balancing by an exact diagonal state scaling leaves the zeros unchanged and makes the rank
    // decisions and the QZ meaningful for badly scaled systems (AB08ND with EQUIL = 'S').
    let (mut a, mut b, mut c) = (sys.a.clone(), sys.b.clone(), sys.c.clone());
    balance_system_matrix(&mut a, &mut b, &mut c);
    let d = sys.d.clone();
    let svlmax = (a.norm_squared() + b.norm_squared() + c.norm_squared() + d.norm_squared()).sqrt();
    let tol = ((n + p) * (n + m)) as f64 * f64::EPSILON;
    let q = Quad { a, b, c, d };
    let q = reduce(q, tol, svlmax)?;
    let q = reduce(q.dual(), tol, svlmax)?;
    let nr = q.a.nrows();
    let k = q.d.nrows();
    if nr == 0 {
        return Ok(Vec::new());
    }
    if q.d.ncols() != k {
        return Err(LtiError::Numerical(format!(
            "zeros: the reduced feedthrough is {}x{}, not square; the rank decisions are not \
             trustworthy for this system",
            k,
            q.d.ncols()
        )));
    }
    if k == 0 {
        return finite_generalized_eigenvalues(&q.a, &Mat::identity(nr, nr));
    }
    // Column compression [C D] W = [0, X]: W = [V₀, V₁] with V₀ spanning the null space.
    let mut cd = Mat::zeros(k, nr + k);
    cd.columns_mut(0, nr).copy_from(&q.c);
    cd.columns_mut(nr, k).copy_from(&q.d);
    let s = full_svd(&cd)?;
    if rank_of(&s.s, tol, svlmax) < k {
        return Err(LtiError::Numerical(
            "zeros: the reduced feedthrough is singular; the rank decisions are not \
             trustworthy for this system"
                .into(),
        ));
    }
    let v = s.vt.transpose();
    let v0 = v.columns(k, nr);
    let mut ab = Mat::zeros(nr, nr + k);
    ab.columns_mut(0, nr).copy_from(&q.a);
    ab.columns_mut(nr, k).copy_from(&q.b);
    let af = ab * v0;
    let bf = v0.rows(0, nr).into_owned();
    finite_generalized_eigenvalues(&af, &bf)
}

impl StateSpace {
    /// Invariant zeros of this realisation (see [`zeros`]).
    pub fn zeros(&self) -> Result<Vec<Complex64>, LtiError> {
        zeros(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn siso_zero_of_a_companion_form() {
        // G = (s + 3) / (s^2 + 3 s + 2)
        let a = Mat::from_row_slice(2, 2, &[-3.0, -2.0, 1.0, 0.0]);
        let b = Mat::from_row_slice(2, 1, &[1.0, 0.0]);
        let c = Mat::from_row_slice(1, 2, &[1.0, 3.0]);
        let sys = StateSpace::strictly_proper(a, b, c).unwrap();
        let z = zeros(&sys).unwrap();
        assert_eq!(z.len(), 1);
        assert!((z[0] - Complex64::new(-3.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn feedthrough_zero() {
        // G = 1 + 1/(s+1) = (s+2)/(s+1)
        let sys = StateSpace::ss(
            Mat::from_element(1, 1, -1.0),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
        )
        .unwrap();
        let z = zeros(&sys).unwrap();
        assert_eq!(z.len(), 1);
        assert!((z[0] + 2.0).norm() < 1e-12);
    }
}
