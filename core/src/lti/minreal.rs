//! Controllability staircase form, Kalman decomposition and minimal realisation.
//!
//! The staircase is the orthogonal reduction of Van Dooren (1981, "The generalized eigenstructure
//! problem in linear system theory", Algorithm 1) as implemented in SLICOT `TB01UD`: successive
//! rank-revealing factorisations (here SVDs) of `B` and of the sub-diagonal blocks of `A` split off
//! the controllable part. `minreal` follows SLICOT `TB01PD` (used by python-control's `minreal`):
//! balance, remove the uncontrollable part, then the unobservable part by the same reduction on the
//! dual. Rank decisions use SLICOT's default relative tolerance `n²·ε`: a singular value counts
//! when it exceeds `tol·max(σ₁, ν)`, `ν` being `‖B‖_F` for the first step and `‖A‖_F` after.

use super::linalg::{balance_system_matrix, full_svd, rank_of};
use super::ss::{check_finite, check_square, check_system, LtiError, Mat, StateSpace};

/// Orthogonal controllability staircase form of a pair `(A, B)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Staircase {
    /// `Zᵀ A Z = [[A_c, A_12], [0, A_ū]]`, `A_c` upper block Hessenberg with full-row-rank
    /// sub-diagonal blocks.
    pub a: Mat,
    /// `Zᵀ B = [B_c; 0]`, only the first `blocks[0]` rows non-zero.
    pub b: Mat,
    /// The orthogonal state transformation `Z` (n×n); its first `ncont` columns span the
    /// controllable subspace.
    pub z: Mat,
    /// Dimension of the controllable subspace.
    pub ncont: usize,
    /// Sizes of the staircase blocks (their number is the controllability index).
    pub blocks: Vec<usize>,
}

/// Result of the internal staircase, carrying a `C` matrix along.
struct Stair {
    a: Mat,
    b: Mat,
    c: Mat,
    z: Mat,
    ncont: usize,
    blocks: Vec<usize>,
}

/// Staircase reduction of `(A, B, C)` (SLICOT `TB01UD` scheme); `tol ≤ 0` means `n²·ε`.
fn staircase(mut a: Mat, mut b: Mat, mut c: Mat, tol: f64) -> Result<Stair, LtiError> {
    let n = a.nrows();
    let m = b.ncols();
    let mut z = Mat::identity(n, n);
    let mut blocks = Vec::new();
    let tol = if tol > 0.0 {
        tol
    } else {
        (n * n) as f64 * f64::EPSILON
    };
    let bnorm = b.norm();
    if n == 0 || m == 0 || bnorm == 0.0 {
        return Ok(Stair {
            a,
            b,
            c,
            z,
            ncont: 0,
            blocks,
        });
    }
    let mut svlmax = if bnorm < tol { 1.0 } else { bnorm };
    let anorm = a.norm();
    let mut k = 0usize; // states found controllable so far
    let mut prev = 0usize; // first column of the current block (in A, after the first step)
    let mut first = true;
    while k < n {
        let rows = n - k;
        let block = if first {
            b.rows(k, rows).into_owned()
        } else {
            a.view((k, prev), (rows, k - prev)).into_owned()
        };
        // SVD compression: the smallest perturbation, and the rank decisions that reproduce
        // slycot's orders on the fixtures (a pivoted QR moves two borderline decisions).
        let svd = full_svd(&block)?;
        let r = rank_of(&svd.s, tol, svlmax);
        let ut = svd.u.transpose();
        if r == 0 {
            // Negligible by the rank decision: the rest is uncontrollable, exactly.
            if first {
                b.rows_mut(k, rows).fill(0.0);
            } else {
                a.view_mut((k, prev), (rows, k - prev)).fill(0.0);
            }
            break;
        }
        let u = ut.transpose();
        let u = &u;
        let top = &ut * a.rows(k, rows);
        a.rows_mut(k, rows).copy_from(&top);
        let right = a.columns(k, rows) * u;
        a.columns_mut(k, rows).copy_from(&right);
        let bt = &ut * b.rows(k, rows);
        b.rows_mut(k, rows).copy_from(&bt);
        let cz = c.columns(k, rows) * u;
        c.columns_mut(k, rows).copy_from(&cz);
        let zz = z.columns(k, rows) * u;
        z.columns_mut(k, rows).copy_from(&zz);
        // The rows below the rank are negligible by the rank decision: make them exact zeros.
        if r < rows {
            if first {
                b.view_mut((k + r, 0), (rows - r, m)).fill(0.0);
            } else {
                a.view_mut((k + r, prev), (rows - r, k - prev)).fill(0.0);
            }
        }
        blocks.push(r);
        prev = k;
        k += r;
        if first {
            first = false;
            svlmax = anorm;
        }
    }
    Ok(Stair {
        a,
        b,
        c,
        z,
        ncont: k,
        blocks,
    })
}

/// Observable part of `(A, C)` by the staircase on the dual `(Aᵀ, Cᵀ)`: returns the orthogonal
/// `Z` whose first `nobs` columns carry the observable part and whose last `n − nobs` columns
/// span the unobservable subspace, and `nobs`.
fn observability(a: &Mat, c: &Mat, tol: f64) -> Result<(Mat, usize), LtiError> {
    let n = a.nrows();
    let st = staircase(a.transpose(), c.transpose(), Mat::zeros(0, n), tol)?;
    Ok((st.z, st.ncont))
}

fn check_tol(tol: f64) -> Result<(), LtiError> {
    if tol.is_finite() && tol < 1.0 {
        Ok(())
    } else {
        Err(LtiError::Invalid {
            what: "tolerance".into(),
            reason: format!("must be finite and < 1 (<= 0 selects the default), got {tol}"),
        })
    }
}

/// Orthogonal controllability staircase form of `(A, B)` (Van Dooren 1981, SLICOT `TB01UD`).
/// `tol` is the relative rank tolerance; `tol ≤ 0` selects the default `n²·ε`.
pub fn controllable_staircase(a: &Mat, b: &Mat, tol: f64) -> Result<Staircase, LtiError> {
    check_square("A", a)?;
    if b.nrows() != a.nrows() {
        return Err(LtiError::Shape {
            what: "B".into(),
            expected_rows: a.nrows(),
            expected_cols: b.ncols(),
            rows: b.nrows(),
            cols: b.ncols(),
        });
    }
    check_finite("A", a)?;
    check_finite("B", b)?;
    check_tol(tol)?;
    let st = staircase(a.clone(), b.clone(), Mat::zeros(0, a.nrows()), tol)?;
    Ok(Staircase {
        a: st.a,
        b: st.b,
        z: st.z,
        ncont: st.ncont,
        blocks: st.blocks,
    })
}

/// Kalman decomposition by orthogonal transformations.
///
/// The state basis `T` is adapted to the chain of `A`-invariant subspaces
/// `R∩N ⊂ R ⊂ R+N ⊂ ℝⁿ` (`R` controllable, `N` unobservable subspace), so the new states are,
/// in this order: `cō` (`n_cuo` states), `co` (`n_co`), `c̄ō` (`n_ucuo`), `c̄o` (`n_uco`).
/// In these coordinates `Tᵀ A T` is block upper triangular, `Tᵀ B` is zero below the controllable
/// part and `C T` is zero on the `cō` block; the `co` block is a minimal realisation.
#[derive(Clone, Debug, PartialEq)]
pub struct KalmanDecomposition {
    /// Controllable and observable states.
    pub n_co: usize,
    /// Controllable, unobservable states.
    pub n_cuo: usize,
    /// Uncontrollable, observable states.
    pub n_uco: usize,
    /// Uncontrollable, unobservable states.
    pub n_ucuo: usize,
    /// Orthogonal transformation `T` (`x = T x̃`), columns ordered `[cō, co, c̄ō, c̄o]`.
    pub t: Mat,
    /// The transformed system `(Tᵀ A T, Tᵀ B, C T, D)`.
    pub system: StateSpace,
}

impl KalmanDecomposition {
    /// The controllable and observable block `(A_co, B_co, C_co, D)`: a minimal realisation.
    pub fn minimal(&self) -> Result<StateSpace, LtiError> {
        let (o, k) = (self.n_cuo, self.n_co);
        let s = &self.system;
        StateSpace::new(
            s.a.view((o, o), (k, k)).into_owned(),
            s.b.rows(o, k).into_owned(),
            s.c.columns(o, k).into_owned(),
            s.d.clone(),
            s.domain,
        )
    }
}

/// Kalman decomposition of `sys` (see [`KalmanDecomposition`]) by three staircases with the
/// default tolerances: controllability of `(A, B)` (giving `R`), observability of the controllable
/// part (splitting `R` into `cō`, `co`), and observability of the quotient system on `[co, ū]`
/// (its unobservable subspace, projected on `ū`, spans the `c̄ō` part of `R + N`). No balancing,
/// so the transformation stays orthogonal (for badly scaled systems evaluate the result with
/// care: `κ(sI − A)` is the same but no longer hidden by the scaling). Inconsistent rank
/// decisions, or structural blocks that are not negligible (> √ε relative), are errors.
pub fn kalman_decomposition(sys: &StateSpace) -> Result<KalmanDecomposition, LtiError> {
    check_system(Some("kalman_decomposition"), sys)?;
    let n = sys.nstates();
    let st = staircase(sys.a.clone(), sys.b.clone(), sys.c.clone(), 0.0)?;
    let nc = st.ncont;
    let a11 = st.a.view((0, 0), (nc, nc)).into_owned();
    let c1 = st.c.columns(0, nc).into_owned();
    let (zo1, n_co) = observability(&a11, &c1, 0.0)?;
    let n_cuo = nc - n_co;
    let r = st.z.columns(0, nc);
    let rperp = st.z.columns(nc, n - nc);
    // T₁ = [cō | co | ū]: block upper triangular, C zero on cō.
    let mut t1 = Mat::zeros(n, n);
    t1.columns_mut(0, n_cuo)
        .copy_from(&(r * zo1.columns(n_co, n_cuo)));
    t1.columns_mut(n_cuo, n_co)
        .copy_from(&(r * zo1.columns(0, n_co)));
    t1.columns_mut(nc, n - nc).copy_from(&rperp);
    // The unobservable subspace N contains cō; modulo cō, N is the unobservable subspace Ñ of
    // the quotient system on [co | ū], which meets co only in 0. Its ū components span the c̄ō
    // part of R + N.
    let aq = (t1.transpose() * &sys.a * &t1)
        .view((n_cuo, n_cuo), (n - n_cuo, n - n_cuo))
        .into_owned();
    let cq = (&sys.c * &t1).columns(n_cuo, n - n_cuo).into_owned();
    let (zq, nobs_q) = observability(&aq, &cq, 0.0)?;
    let n_ucuo = n - n_cuo - nobs_q;
    let n_uco = (n - nc).checked_sub(n_ucuo).ok_or_else(|| {
        LtiError::Numerical(format!(
            "kalman_decomposition: inconsistent rank decisions (controllable {nc}, \
             minimal {n_co}, unobservable modulo the controllable part {n_ucuo}); the system \
             is too close to a boundary"
        ))
    })?;
    let p = zq.view((n_co, nobs_q), (n - nc, n_ucuo)).into_owned();
    let svd = full_svd(&p)?;
    let v_ucuo = rperp * svd.u.columns(0, n_ucuo);
    let v_uco = rperp * svd.u.columns(n_ucuo, n_uco);
    let mut t = t1;
    t.columns_mut(nc, n_ucuo).copy_from(&v_ucuo);
    t.columns_mut(nc + n_ucuo, n_uco).copy_from(&v_uco);
    let mut at = t.transpose() * &sys.a * &t;
    let mut bt = t.transpose() * &sys.b;
    let mut ct = &sys.c * &t;
    // Structural zeros: check they are negligible, then make them exact.
    let scale = sys.a.norm() + sys.b.norm() + sys.c.norm();
    let limit = f64::EPSILON.sqrt() * scale.max(f64::MIN_POSITIVE);
    let starts = [0, n_cuo, nc, nc + n_ucuo, n];
    let mut worst: f64 = 0.0;
    for i in 0..4 {
        for j in 0..i {
            let (r0, r1, c0, c1) = (starts[i], starts[i + 1], starts[j], starts[j + 1]);
            let mut blk = at.view_mut((r0, c0), (r1 - r0, c1 - c0));
            worst = worst.max(blk.amax());
            blk.fill(0.0);
        }
    }
    {
        let mut blk = bt.rows_mut(nc, n - nc);
        worst = worst.max(blk.amax());
        blk.fill(0.0);
    }
    {
        let mut blk = ct.columns_mut(0, n_cuo);
        worst = worst.max(blk.amax());
        blk.fill(0.0);
    }
    if worst > limit {
        return Err(LtiError::Numerical(format!(
            "kalman_decomposition: a structural block is not negligible ({worst:.3e} against \
             {limit:.3e}); the rank decisions are not trustworthy for this system"
        )));
    }
    let system = StateSpace::new(at, bt, ct, sys.d.clone(), sys.domain)?;
    Ok(KalmanDecomposition {
        n_co,
        n_cuo,
        n_uco,
        n_ucuo,
        t,
        system,
    })
}

/// Minimal realisation (SLICOT `TB01PD` as python-control's `minreal`): balance `(A, B, C)`,
/// remove the uncontrollable part by the staircase on `(A, B)`, then the unobservable part by the
/// staircase on `(Aᵀ, Cᵀ)`. `tol` is the relative rank tolerance (`None`: SLICOT's default
/// `n²·ε` for each reduction of order `n`); `D` and the domain are kept.
pub fn minreal(sys: &StateSpace, tol: Option<f64>) -> Result<StateSpace, LtiError> {
    check_system(Some("minreal"), sys)?;
    let tol = match tol {
        None => 0.0,
        Some(t) => {
            check_tol(t)?;
            if t <= 0.0 {
                return Err(LtiError::Invalid {
                    what: "tolerance".into(),
                    reason: format!("must be > 0 (use None for the default), got {t}"),
                });
            }
            t
        }
    };
    reduce_order(sys, tol, true)
}

/// The two staircase reductions of [`minreal`], with or without balancing; `tol ≤ 0` selects the
/// default tolerance.
pub(crate) fn reduce_order(
    sys: &StateSpace,
    tol: f64,
    balanced: bool,
) -> Result<StateSpace, LtiError> {
    if sys.nstates() == 0 {
        return Ok(sys.clone());
    }
    let (mut a, mut b, mut c) = (sys.a.clone(), sys.b.clone(), sys.c.clone());
    if balanced {
        balance_system_matrix(&mut a, &mut b, &mut c);
    }
    let st = staircase(a, b, c, tol)?;
    let nc = st.ncont;
    let ac = st.a.view((0, 0), (nc, nc)).into_owned();
    let bc = st.b.rows(0, nc).into_owned();
    let cc = st.c.columns(0, nc).into_owned();
    let du = staircase(ac.transpose(), cc.transpose(), bc.transpose(), tol)?;
    let no = du.ncont;
    let ar = du.a.view((0, 0), (no, no)).transpose();
    let br = du.c.columns(0, no).transpose();
    let cr = du.b.rows(0, no).transpose();
    StateSpace::new(ar, br, cr, sys.d.clone(), sys.domain)
}

impl StateSpace {
    /// Minimal realisation (see [`minreal`]).
    pub fn minreal(&self, tol: Option<f64>) -> Result<StateSpace, LtiError> {
        minreal(self, tol)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staircase_finds_uncontrollable_mode() {
        // x2 is not reached by the input.
        let a = Mat::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -2.0]);
        let b = Mat::from_row_slice(2, 1, &[1.0, 0.0]);
        let st = controllable_staircase(&a, &b, 0.0).unwrap();
        assert_eq!(st.ncont, 1);
        assert_eq!(st.blocks, vec![1]);
        let back = &st.z * &st.a * st.z.transpose();
        assert!((back - &a).amax() < 1e-14);
        assert!(controllable_staircase(&a, &Mat::zeros(3, 1), 0.0).is_err());
        assert!(controllable_staircase(&a, &b, f64::NAN).is_err());
    }
}
