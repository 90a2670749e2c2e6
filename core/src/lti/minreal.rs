//! Controllability staircase form, Kalman decomposition and minimal realisation.
//!
//! The staircase is the orthogonal reduction of Van Dooren (1981, "The generalized eigenstructure
//! problem in linear system theory", Algorithm 1) as implemented in SLICOT `TB01UD`: successive
//! rank-revealing factorisations (here SVDs) of `B` and of the sub-diagonal blocks of `A` split off
//! the controllable part. `minreal` follows SLICOT `TB01PD` (used by python-control's `minreal`):
//! balance, remove the uncontrollable part, then the unobservable part by the same reduction on the
//! dual. Rank decisions use SLICOT's default relative tolerance `n²·ε`: a singular value counts
//! when it exceeds `tol·max(σ₁, ν)`, `ν` being `‖B‖_F` for the first step and `‖A‖_F` after.

use super::connect::check_system;
use super::ss::{check_finite, check_square, LtiError, Mat, StateSpace};

/// Full singular value decomposition `M = U Σ Vᵀ` with square orthogonal `U`, `V` and the
/// singular values in decreasing order.
pub(crate) struct FullSvd {
    /// Left singular vectors, rows×rows.
    pub u: Mat,
    /// Singular values, decreasing, `min(rows, cols)` of them.
    pub s: Vec<f64>,
    /// Right singular vectors transposed, cols×cols.
    pub vt: Mat,
}

/// Full SVD of `m` (see [`FullSvd`]) by `faer` (nalgebra 0.35's SVD returns wrong singular
/// vectors for some rank-deficient 2×2 matrices). The factorisation is checked:
/// `‖U Σ Vᵀ − M‖ ≤ 100·max(r, c)·ε·‖M‖` and orthogonal factors, else a numerical error.
pub(crate) fn full_svd(m: &Mat) -> Result<FullSvd, LtiError> {
    let (r, c) = m.shape();
    if r == 0 || c == 0 {
        return Ok(FullSvd {
            u: Mat::identity(r, r),
            s: Vec::new(),
            vt: Mat::identity(c, c),
        });
    }
    check_finite("matrix given to the SVD", m)?;
    let fm = faer::Mat::<f64>::from_fn(r, c, |i, j| m[(i, j)]);
    let svd = fm
        .svd()
        .map_err(|e| LtiError::Numerical(format!("the SVD did not converge: {e:?}")))?;
    let k = r.min(c);
    let (fu, fv, fs) = (svd.U(), svd.V(), svd.S().column_vector());
    // decreasing order (faer sorts; made certain here)
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| fs[j].total_cmp(&fs[i]));
    let perm = |j: usize| if j < k { order[j] } else { j };
    let u = Mat::from_fn(r, r, |i, j| fu[(i, perm(j))]);
    let v = Mat::from_fn(c, c, |i, j| fv[(i, perm(j))]);
    let s: Vec<f64> = order.iter().map(|&i| fs[i]).collect();
    let mut sigma = Mat::zeros(r, c);
    for (i, v) in s.iter().enumerate() {
        sigma[(i, i)] = *v;
    }
    let scale = m.norm().max(f64::MIN_POSITIVE);
    let limit = 100.0 * (r.max(c) as f64) * f64::EPSILON;
    let resid = (&u * &sigma * v.transpose() - m).norm() / scale;
    let orth_u = (u.transpose() * &u - Mat::identity(r, r)).amax();
    let orth_v = (v.transpose() * &v - Mat::identity(c, c)).amax();
    if !(resid <= limit && orth_u <= limit && orth_v <= limit) {
        return Err(LtiError::Numerical(format!(
            "the SVD is inaccurate (residual {resid:.2e}, orthogonality {:.2e})",
            orth_u.max(orth_v)
        )));
    }
    Ok(FullSvd {
        u,
        s,
        vt: v.transpose(),
    })
}

/// Householder QR with column pivoting, `Qᵀ M P = R` (upper trapezoidal): returns the explicit
/// orthogonal `Q` (rows×rows) and `R`. Exact zeros of `M` that the reflectors do not touch stay
/// exact, so block structure (e.g. of appended systems) is not blurred by roundoff.
fn qr_colpiv(m: &Mat) -> (Mat, Mat) {
    let (rows, cols) = m.shape();
    let mut r = m.clone();
    let mut q = Mat::identity(rows, rows);
    for k in 0..rows.min(cols) {
        // pivot: the column of largest norm in rows k..
        let (mut best, mut bestn) = (k, -1.0);
        for j in k..cols {
            let nj = r.view((k, j), (rows - k, 1)).norm();
            if nj > bestn {
                best = j;
                bestn = nj;
            }
        }
        if bestn <= 0.0 {
            break;
        }
        r.swap_columns(k, best);
        let x = r.view((k, k), (rows - k, 1)).into_owned();
        let alpha = if x[0] >= 0.0 { -bestn } else { bestn };
        let mut v = x;
        v[0] -= alpha;
        let vv = v.norm_squared();
        if vv == 0.0 {
            continue;
        }
        // R[k.., k..] -= v (2 vᵀ R / vᵀv); Q[:, k..] -= (Q v) 2 vᵀ / vᵀv
        let blk = r.view((k, k), (rows - k, cols - k)).into_owned();
        let w = (v.transpose() * &blk) * (2.0 / vv);
        r.view_mut((k, k), (rows - k, cols - k))
            .copy_from(&(blk - &v * w));
        let qb = q.columns(k, rows - k).into_owned();
        let qv = &qb * &v * (2.0 / vv);
        q.columns_mut(k, rows - k)
            .copy_from(&(qb - qv * v.transpose()));
        r[(k, k)] = alpha;
        r.view_mut((k + 1, k), (rows - k - 1, 1)).fill(0.0);
    }
    (q, r)
}

/// Row compression `Uᵀ M = [M₁; ≈0]` with `M₁` of full row rank: the numerical rank from the
/// singular values (`tol`, `svlmax` as in [`rank_of`]) and `U` from a pivoted Householder QR
/// (structure preserving), or from the SVD when the QR's trailing rows are not below 10× the
/// rank threshold. Returns `Uᵀ` and the rank.
pub(crate) fn compress_rows(m: &Mat, tol: f64, svlmax: f64) -> Result<(Mat, usize), LtiError> {
    let rows = m.nrows();
    let svd = full_svd(m)?;
    let rank = rank_of(&svd.s, tol, svlmax);
    if rank == 0 || m.ncols() == 0 {
        return Ok((Mat::identity(rows, rows), rank));
    }
    let (q, r) = qr_colpiv(m);
    let thresh = tol * svd.s[0].max(svlmax);
    let tail = r.rows(rank, rows - rank).norm();
    if tail <= 10.0 * thresh {
        Ok((q.transpose(), rank))
    } else {
        Ok((svd.u.transpose(), rank))
    }
}

/// Numerical rank: the number of singular values above `tol·max(σ₁, svlmax)` (SLICOT `MB03OY`'s
/// rule, with exact singular values instead of incremental condition estimates).
pub(crate) fn rank_of(s: &[f64], tol: f64, svlmax: f64) -> usize {
    let Some(&s1) = s.first() else { return 0 };
    let thresh = tol * s1.max(svlmax);
    s.iter().take_while(|&&v| v > thresh && v > 0.0).count()
}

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
    check_system("kalman_decomposition", sys)?;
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

/// Diagonal balancing of the system matrix `[[A, B], [C, 0]]` (after SLICOT `TB01ID` and LAPACK
/// `DGEBAL`): `A ← D⁻¹ A D`, `B ← D⁻¹ B`, `C ← C D` with `D` a diagonal of powers of 2 (exact in
/// floating point) making the 1-norms of each state's row and column nearly equal.
pub(crate) fn balance(a: &mut Mat, b: &mut Mat, c: &mut Mat) {
    const RADIX: f64 = 2.0;
    const MAX_SWEEPS: usize = 200;
    let n = a.nrows();
    if n == 0 {
        return;
    }
    let mut snorm: f64 = 0.0;
    for j in 0..n {
        snorm = snorm.max(a.column(j).lp_norm(1) + c.column(j).lp_norm(1));
    }
    for j in 0..b.ncols() {
        snorm = snorm.max(b.column(j).lp_norm(1));
    }
    if snorm == 0.0 {
        return;
    }
    let sfmin = f64::MIN_POSITIVE / f64::EPSILON;
    let sfmax = 1.0 / sfmin;
    // maximum reduction when a row or column is zero (TB01ID's MAXRED = 10)
    let maxnrm = (snorm / 10.0).max(sfmin);
    let mut scale = vec![1.0f64; n];
    for _ in 0..MAX_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let mut co = 0.0;
            let mut ro = 0.0;
            for j in 0..n {
                if j != i {
                    co += a[(j, i)].abs();
                    ro += a[(i, j)].abs();
                }
            }
            co += c.column(i).lp_norm(1);
            ro += b.row(i).lp_norm(1);
            if co == 0.0 && ro == 0.0 {
                continue;
            }
            if co == 0.0 {
                if ro <= maxnrm {
                    continue;
                }
                co = maxnrm;
            }
            if ro == 0.0 {
                if co <= maxnrm {
                    continue;
                }
                ro = maxnrm;
            }
            let s = co + ro;
            let mut f = 1.0;
            let mut g = ro / RADIX;
            while co < g && f < sfmax / RADIX && co < sfmax / RADIX && ro > sfmin * RADIX {
                f *= RADIX;
                co *= RADIX;
                ro /= RADIX;
                g /= RADIX;
            }
            g = co / RADIX;
            while g >= ro && f > sfmin * RADIX && ro < sfmax / RADIX && g > sfmin * RADIX {
                f /= RADIX;
                co /= RADIX;
                g /= RADIX;
                ro *= RADIX;
            }
            if co + ro >= 0.95 * s {
                continue;
            }
            let newscale = scale[i] * f;
            if !(sfmin..=sfmax).contains(&newscale) {
                continue;
            }
            scale[i] = newscale;
            changed = true;
            let g = 1.0 / f;
            a.row_mut(i).scale_mut(g);
            a.column_mut(i).scale_mut(f);
            b.row_mut(i).scale_mut(g);
            c.column_mut(i).scale_mut(f);
        }
        if !changed {
            break;
        }
    }
}

/// Minimal realisation (SLICOT `TB01PD` as python-control's `minreal`): balance `(A, B, C)`,
/// remove the uncontrollable part by the staircase on `(A, B)`, then the unobservable part by the
/// staircase on `(Aᵀ, Cᵀ)`. `tol` is the relative rank tolerance (`None`: SLICOT's default
/// `n²·ε` for each reduction of order `n`); `D` and the domain are kept.
pub fn minreal(sys: &StateSpace, tol: Option<f64>) -> Result<StateSpace, LtiError> {
    check_system("minreal", sys)?;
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
        balance(&mut a, &mut b, &mut c);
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
    fn full_svd_is_orthogonal_and_exact() {
        let m = Mat::from_row_slice(3, 2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        let f = full_svd(&m).unwrap();
        assert_eq!(f.u.shape(), (3, 3));
        assert_eq!(f.vt.shape(), (2, 2));
        assert!((f.u.transpose() * &f.u - Mat::identity(3, 3)).amax() < 1e-14);
        let mut sigma = Mat::zeros(3, 2);
        for (i, s) in f.s.iter().enumerate() {
            sigma[(i, i)] = *s;
        }
        assert!((&f.u * sigma * &f.vt - &m).amax() < 1e-13);
        assert!(f.s[0] >= f.s[1]);
    }

    #[test]
    fn pivoted_qr_compresses_and_keeps_block_structure() {
        // blkdiag of a rank-one 2×2 block and a 1×1 block
        let m = Mat::from_row_slice(3, 3, &[1.0, 2.0, 0.0, 2.0, 4.0, 0.0, 0.0, 0.0, 0.5]);
        let (q, r) = qr_colpiv(&m);
        assert!((q.transpose() * &q - Mat::identity(3, 3)).amax() < 1e-15);
        assert!((r.rows(2, 1)).amax() < 1e-15);
        let (ut, rank) = compress_rows(&m, 1e-12, 0.0).unwrap();
        assert_eq!(rank, 2);
        let c = &ut * &m;
        assert!(c.rows(2, 1).amax() < 1e-15);
        // the third column (other block) is untouched by the first block's reflector
        assert_eq!(c[(0, 2)].abs() + c[(1, 2)].abs() + c[(2, 2)].abs(), 0.5);
    }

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
