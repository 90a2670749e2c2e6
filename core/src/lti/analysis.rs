//! Structural analysis of state-space systems: eigenvalues and poles, stability, and the
//! Popov–Belevitch–Hautus (PBH) tests of stabilizability and detectability.

use super::linalg::{balance_scaling, scale_similarity};
use super::ss::{Domain, Mat, StateSpace};
use nalgebra::Schur;
use num_complex::Complex64;

/// Relative distance to the stability boundary within which a mode counts as marginal.
const BOUNDARY_TOL: f64 = 1e-8;
/// Relative size of the smallest singular value of the PBH matrix below which its rank is deficient.
const PBH_RANK_TOL: f64 = 1e-9;
/// Eigenvalues closer than this (relative) are grouped when testing defective (Jordan) modes.
const CLUSTER_TOL: f64 = 1e-4;

/// Eigenvalues of a real quasi-upper-triangular Schur factor `T` (1×1 and 2×2 diagonal blocks).
pub(crate) fn quasi_triangular_eigenvalues(t: &Mat) -> Vec<Complex64> {
    let n = t.nrows();
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    while i < n {
        if i + 1 < n && t[(i + 1, i)] != 0.0 {
            let (p, q, r, s) = (t[(i, i)], t[(i, i + 1)], t[(i + 1, i)], t[(i + 1, i + 1)]);
            let half_tr = 0.5 * (p + s);
            let half_diff = 0.5 * (p - s);
            let disc = half_diff * half_diff + q * r;
            if disc >= 0.0 {
                let sq = disc.sqrt();
                let big = if half_tr >= 0.0 {
                    half_tr + sq
                } else {
                    half_tr - sq
                };
                let det = p * s - q * r;
                let small = if big != 0.0 { det / big } else { half_tr - sq };
                out.push(Complex64::new(big, 0.0));
                out.push(Complex64::new(small, 0.0));
            } else {
                let sq = (-disc).sqrt();
                out.push(Complex64::new(half_tr, sq));
                out.push(Complex64::new(half_tr, -sq));
            }
            i += 2;
        } else {
            out.push(Complex64::new(t[(i, i)], 0.0));
            i += 1;
        }
    }
    out
}

/// Real Schur form `A = U T Uᵀ` by nalgebra's Francis QR with an iteration cap; retried after a
/// fixed orthogonal similarity if the iteration stalls. `None` if it does not converge.
pub(crate) fn real_schur(a: &Mat) -> Option<(Mat, Mat)> {
    let n = a.nrows();
    if !a.is_square() || !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    if n == 0 {
        return Some((Mat::zeros(0, 0), Mat::zeros(0, 0)));
    }
    let max_iter = 100 * n.max(10);
    if let Some(s) = Schur::try_new(a.clone(), f64::EPSILON, max_iter) {
        let (u, t) = s.unpack();
        if t.iter().all(|v| v.is_finite()) {
            return Some((u, t));
        }
    }
    // A stall of the shift strategy (e.g. on permutation-like matrices): rotate by a fixed
    // Householder reflection H = I − 2 v vᵀ and decompose H A H = (H U) T (H U)ᵀ ⇒ A = (H U) T (H U)ᵀ.
    for attempt in 1..=3 {
        let v = nalgebra::DVector::from_fn(n, |i, _| {
            ((i + 1) as f64 * 0.618_033_988_75 * attempt as f64).sin() + 0.1 * attempt as f64
        });
        let nv = v.norm();
        if nv == 0.0 {
            continue;
        }
        let v = v / nv;
        let h = Mat::identity(n, n) - 2.0 * &v * v.transpose();
        let rotated = &h * a * &h;
        if let Some(s) = Schur::try_new(rotated, f64::EPSILON, max_iter) {
            let (u, t) = s.unpack();
            if t.iter().all(|v| v.is_finite()) {
                return Some((&h * u, t));
            }
        }
    }
    None
}

/// Eigenvalues of a square matrix (balanced, then real Schur form), or `None` if the input is
/// not square, not finite, or the QR iteration does not converge.
pub fn try_eigenvalues(a: &Mat) -> Option<Vec<Complex64>> {
    if !a.is_square() || !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = a.nrows();
    if n == 0 {
        return Some(Vec::new());
    }
    if n == 1 {
        return Some(vec![Complex64::new(a[(0, 0)], 0.0)]);
    }
    let d = balance_scaling(a);
    let ab = scale_similarity(a, &d);
    let (_, t) = real_schur(&ab)?;
    Some(quasi_triangular_eigenvalues(&t))
}

/// Eigenvalues of a square matrix (nalgebra's real Schur form after balancing).
///
/// Returns an empty vector for a non-square matrix and NaN entries when the input is not finite
/// or the QR iteration fails to converge.
pub fn eigenvalues(a: &Mat) -> Vec<Complex64> {
    if !a.is_square() {
        return Vec::new();
    }
    try_eigenvalues(a).unwrap_or_else(|| vec![Complex64::new(f64::NAN, f64::NAN); a.nrows()])
}

/// Poles of a system: the eigenvalues of `A` (no cancellation with zeros is attempted).
pub fn poles(sys: &StateSpace) -> Vec<Complex64> {
    eigenvalues(&sys.a)
}

/// True if every pole is strictly inside the stability region: `Re s < 0` (continuous) or
/// `|z| < 1` (discrete). A static gain (no states) is stable; NaN poles are not.
pub fn is_stable(sys: &StateSpace) -> bool {
    let discrete = !sys.is_continuous();
    poles(sys)
        .iter()
        .all(|p| if discrete { p.norm() < 1.0 } else { p.re < 0.0 })
}

/// True if `lambda` is unstable or (within a relative `BOUNDARY_TOL`) on the stability boundary.
fn is_unstable_or_marginal(lambda: Complex64, discrete: bool, anorm: f64) -> bool {
    if !lambda.re.is_finite() || !lambda.im.is_finite() {
        return true;
    }
    if discrete {
        lambda.norm() >= 1.0 - BOUNDARY_TOL
    } else {
        lambda.re >= -BOUNDARY_TOL * anorm.max(1.0)
    }
}

/// True if `lambda` lies on the stability boundary within the relative `BOUNDARY_TOL`.
fn on_boundary(lambda: Complex64, discrete: bool, anorm: f64) -> bool {
    if !lambda.re.is_finite() || !lambda.im.is_finite() {
        return true;
    }
    if discrete {
        (lambda.norm() - 1.0).abs() <= BOUNDARY_TOL
    } else {
        lambda.re.abs() <= BOUNDARY_TOL * anorm.max(1.0)
    }
}

/// Smallest singular value of the complex PBH matrix `[A − μI, B]`.
fn pbh_sigma_min(a: &Mat, b: &Mat, mu: Complex64) -> f64 {
    // faer's SVD: nalgebra 0.35's complex SVD of this wide matrix has been seen to report a
    // zero singular value of a well-conditioned [A − λI, B] (a false "uncontrollable" mode).
    let n = a.nrows();
    let m = b.ncols();
    let w = faer::Mat::<faer::c64>::from_fn(n, n + m, |i, j| {
        if j < n {
            let v = a[(i, j)];
            if i == j {
                faer::c64::new(v - mu.re, -mu.im)
            } else {
                faer::c64::new(v, 0.0)
            }
        } else {
            faer::c64::new(b[(i, j - n)], 0.0)
        }
    });
    match w.singular_values() {
        Ok(s) if s.len() == n => s.iter().copied().fold(f64::INFINITY, f64::min),
        _ => f64::NAN,
    }
}

/// True if `σ_min([A − μI, B]) ≥ max(tau, 1e-5 ‖W‖_F)` is certified by a Cholesky factorisation
/// of the Gram matrix `W Wᴴ − cI`, `W = [A − μI, B]`, `c = τ² + max(1e-10, 2ρ) ‖W‖²_F`, where
/// `ρ ‖W‖²_F`, `ρ = 64 (n + m) eps`, bounds the rounding of the Gram matrix and of the
/// factorisation: a cheap sufficient test of full rank (`n²(n + m)` real flops, against the
/// iterative complex SVD). `false` means only "not certified" (the SVD decides).
fn pbh_full_rank_certified(a: &Mat, b: &Mat, mu: Complex64, tau: f64) -> bool {
    let n = a.nrows();
    let m = b.ncols();
    if !(mu.re.is_finite() && mu.im.is_finite()) {
        return false;
    }
    let w_norm2 = {
        let mut s = b.norm_squared();
        for j in 0..n {
            for i in 0..n {
                let v = if i == j {
                    Complex64::new(a[(i, j)] - mu.re, -mu.im)
                } else {
                    Complex64::new(a[(i, j)], 0.0)
                };
                s += v.norm_sqr();
            }
        }
        s
    };
    let rounding = 64.0 * (n + m) as f64 * f64::EPSILON;
    let c = tau * tau + (2.0 * rounding).max(1e-10) * w_norm2;
    if !c.is_finite() || c <= 0.0 {
        return false;
    }
    // G = W Wᴴ − cI = (A − μI)(A − μI)ᴴ + BBᵀ − cI, entry by entry (Hermitian).
    let mut g = nalgebra::DMatrix::<Complex64>::zeros(n, n);
    for j in 0..n {
        for i in j..n {
            let mut s = Complex64::new(0.0, 0.0);
            for k in 0..n {
                let aik = if i == k {
                    Complex64::new(a[(i, k)] - mu.re, -mu.im)
                } else {
                    Complex64::new(a[(i, k)], 0.0)
                };
                let ajk = if j == k {
                    Complex64::new(a[(j, k)] - mu.re, -mu.im)
                } else {
                    Complex64::new(a[(j, k)], 0.0)
                };
                s += aik * ajk.conj();
            }
            for k in 0..m {
                s += Complex64::new(b[(i, k)] * b[(j, k)], 0.0);
            }
            if i == j {
                s = Complex64::new(s.re - c, 0.0);
            }
            g[(i, j)] = s;
            g[(j, i)] = s.conj();
        }
    }
    hermitian_positive_definite(&mut g)
}

/// True if the Hermitian matrix `g` (lower triangle read) has a Cholesky factorisation with
/// positive real pivots; `g` is overwritten by the factor.
fn hermitian_positive_definite(g: &mut nalgebra::DMatrix<Complex64>) -> bool {
    let n = g.nrows();
    for j in 0..n {
        let mut d = g[(j, j)].re;
        for k in 0..j {
            d -= g[(j, k)].norm_sqr();
        }
        if !(d.is_finite() && d > 0.0) {
            return false;
        }
        let ljj = d.sqrt();
        g[(j, j)] = Complex64::new(ljj, 0.0);
        for i in j + 1..n {
            let mut s = g[(i, j)];
            for k in 0..j {
                s -= g[(i, k)] * g[(j, k)].conj();
            }
            g[(i, j)] = s / ljj;
        }
    }
    true
}

/// The modes of `A` that are unstable or on the boundary and not controllable from `B`
/// (`rank [A − λI, B] < n`, PBH test, by the SVD of the complex PBH matrix after balancing `A`
/// and normalising `B`, with a relative rank tolerance). A NaN entry means the test could not be
/// carried out (non-finite data or a failed eigenvalue computation).
fn uncontrollable_boundary_modes(a: &Mat, b: &Mat, discrete: bool) -> Vec<Complex64> {
    pbh_modes(a, b, discrete)
        .into_iter()
        .map(|(z, _)| z)
        .collect()
}

/// As `uncontrollable_boundary_modes`, each mode with a flag telling whether it lies on the
/// stability boundary (within the relative margin) rather than strictly outside it.
pub(crate) fn pbh_modes(a: &Mat, b: &Mat, discrete: bool) -> Vec<(Complex64, bool)> {
    let n = a.nrows();
    if n == 0 {
        return Vec::new();
    }
    let nan = vec![(Complex64::new(f64::NAN, f64::NAN), true)];
    if !a.is_square()
        || b.nrows() != n
        || !a.iter().all(|v| v.is_finite())
        || !b.iter().all(|v| v.is_finite())
    {
        return nan;
    }
    let d = balance_scaling(a);
    let ab = scale_similarity(a, &d);
    let mut bb = Mat::from_fn(n, b.ncols(), |i, j| b[(i, j)] / d[i]);
    let anorm = ab.norm();
    let bnorm = bb.norm();
    let scale = anorm.max(f64::MIN_POSITIVE);
    if bnorm > 0.0 {
        bb *= scale / bnorm;
    }
    let Some((_, t)) = real_schur(&ab) else {
        return nan;
    };
    let eig = quasi_triangular_eigenvalues(&t);
    let mut reported: Vec<(Complex64, bool)> = Vec::new();
    // The unbalanced test data (B normalised to ‖A‖), formed when first needed.
    let mut raw: Option<(Mat, f64)> = None;
    // Cluster means whose modes are certified controllable.
    let mut certified_means: Vec<Complex64> = Vec::new();
    for &lam in &eig {
        if !is_unstable_or_marginal(lam, discrete, anorm) {
            continue;
        }
        // Mean of the cluster around lam: accurate for a defective (Jordan) eigenvalue whose
        // computed copies are spread by O(eps^(1/k)).
        let radius = CLUSTER_TOL * lam.norm().max(anorm).max(1e-300);
        let members: Vec<Complex64> = eig
            .iter()
            .copied()
            .filter(|z| (z - lam).norm() <= radius)
            .collect();
        let mean = members.iter().sum::<Complex64>() / members.len() as f64;
        // Cheap certificate of full rank first (σ_min well above the rank tolerance); the SVD
        // only for the modes it cannot certify.
        // As below, a mode is deficient only if both the balanced and the unbalanced tests say
        // so: a certificate for either settles it. One certificate at the cluster mean covers
        // every member (σ_min moves by at most |λ − mean|), so a cluster is certified once.
        if bnorm > 0.0 {
            if certified_means.contains(&mean) {
                continue;
            }
            let spread = members
                .iter()
                .map(|z| (z - mean).norm())
                .fold(0.0, f64::max);
            if pbh_full_rank_certified(&ab, &bb, mean, PBH_RANK_TOL * scale + spread) || {
                let (b_raw, a_scale) = raw.get_or_insert_with(|| {
                    let a_scale = a.norm().max(f64::MIN_POSITIVE);
                    (b * (a_scale / b.norm().max(f64::MIN_POSITIVE)), a_scale)
                });
                pbh_full_rank_certified(a, b_raw, mean, PBH_RANK_TOL * *a_scale + spread)
            } {
                certified_means.push(mean);
                continue;
            }
        }
        let sigma = pbh_sigma_min(&ab, &bb, lam).min(pbh_sigma_min(&ab, &bb, mean));
        // Rank is invariant under the balancing similarity, but its numerical test is not: a
        // balancing that spreads the scaling over many orders (A with zero rows or Jordan blocks)
        // can make a well-conditioned [A − λI, B] look deficient. Call the mode uncontrollable only
        // when the unbalanced test agrees.
        let deficient = bnorm == 0.0
            || sigma.is_nan()
            || (sigma <= PBH_RANK_TOL * scale && {
                let a_scale = a.norm().max(f64::MIN_POSITIVE);
                let b_raw = b * (a_scale / b.norm().max(f64::MIN_POSITIVE));
                let raw = pbh_sigma_min(a, &b_raw, lam).min(pbh_sigma_min(a, &b_raw, mean));
                raw.is_nan() || raw <= PBH_RANK_TOL * a_scale
            });
        if deficient {
            let rep = if members.len() > 1 { mean } else { lam };
            if !reported
                .iter()
                .any(|(r, _)| (r - rep).norm() <= radius.max(f64::MIN_POSITIVE))
            {
                reported.push((rep, on_boundary(rep, discrete, anorm)));
            }
        }
    }
    reported
}

/// The unstable or marginal modes λ of `A` (`Re λ ≥ 0`, or `|λ| ≥ 1` in discrete time, with a
/// relative margin of 1e-8) for which `rank [A − λI, B] < n` (PBH test): the modes that no
/// feedback can move.
pub fn unstabilizable_modes(a: &Mat, b: &Mat, domain: Domain) -> Vec<Complex64> {
    uncontrollable_boundary_modes(a, b, matches!(domain, Domain::Discrete { .. }))
}

/// The unstable or marginal modes λ of `A` for which `rank [A − λI; C] < n` (PBH test): the
/// modes that no observer can see.
pub fn undetectable_modes(a: &Mat, c: &Mat, domain: Domain) -> Vec<Complex64> {
    uncontrollable_boundary_modes(
        &a.transpose(),
        &c.transpose(),
        matches!(domain, Domain::Discrete { .. }),
    )
}

/// True if every unstable or marginal mode of `A` is controllable from `B` (PBH test).
pub fn is_stabilizable(a: &Mat, b: &Mat, domain: Domain) -> bool {
    unstabilizable_modes(a, b, domain).is_empty()
}

/// True if every unstable or marginal mode of `A` is observable from `C` (PBH test).
pub fn is_detectable(a: &Mat, c: &Mat, domain: Domain) -> bool {
    undetectable_modes(a, c, domain).is_empty()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Complex64, b: Complex64, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    fn contains(v: &[Complex64], z: Complex64, tol: f64) -> bool {
        v.iter().any(|w| close(*w, z, tol))
    }

    #[test]
    fn eigenvalues_of_known_matrices() {
        // Companion matrix of (s + 1)(s + 2)(s + 3) = s³ + 6 s² + 11 s + 6.
        let a = Mat::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -6.0, -11.0, -6.0]);
        let e = eigenvalues(&a);
        for z in [-1.0, -2.0, -3.0] {
            assert!(contains(&e, Complex64::new(z, 0.0), 1e-10), "{e:?}");
        }
        // Rotation generator: ±2j.
        let a = Mat::from_row_slice(2, 2, &[0.0, 2.0, -2.0, 0.0]);
        let e = eigenvalues(&a);
        assert!(contains(&e, Complex64::new(0.0, 2.0), 1e-12));
        assert!(contains(&e, Complex64::new(0.0, -2.0), 1e-12));
        // A cyclic permutation (a classic stall of unshifted QR): the cube roots of unity.
        let a = Mat::from_row_slice(3, 3, &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let e = eigenvalues(&a);
        assert_eq!(e.len(), 3);
        for k in 0..3 {
            let th = 2.0 * std::f64::consts::PI * k as f64 / 3.0;
            assert!(
                contains(&e, Complex64::new(th.cos(), th.sin()), 1e-10),
                "{e:?}"
            );
        }
        // Badly scaled: similarity by diag(1e-4, 1, 1e4) of the companion matrix above.
        let t = [1e-4, 1.0, 1e4];
        let a0 = Mat::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -6.0, -11.0, -6.0]);
        let a = Mat::from_fn(3, 3, |i, j| t[i] * a0[(i, j)] / t[j]);
        let e = eigenvalues(&a);
        for z in [-1.0, -2.0, -3.0] {
            assert!(contains(&e, Complex64::new(z, 0.0), 1e-9), "{e:?}");
        }
        // Non-finite input gives NaN, non-square gives nothing.
        let mut bad = Mat::identity(2, 2);
        bad[(0, 0)] = f64::INFINITY;
        assert!(eigenvalues(&bad).iter().all(|z| z.re.is_nan()));
        assert!(eigenvalues(&Mat::zeros(2, 3)).is_empty());
    }

    #[test]
    fn stability_in_both_domains() {
        let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -3.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = Mat::from_row_slice(1, 2, &[1.0, 0.0]);
        let d = Mat::zeros(1, 1);
        let sys = StateSpace::ss(a, b.clone(), c.clone(), d.clone()).unwrap();
        assert!(is_stable(&sys));
        let integ = StateSpace::ss(
            Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, -1.0]),
            b.clone(),
            c.clone(),
            d.clone(),
        )
        .unwrap();
        assert!(!is_stable(&integ));
        let dsys = StateSpace::dss(
            Mat::from_row_slice(2, 2, &[0.5, 0.2, 0.0, -0.9]),
            b.clone(),
            c.clone(),
            d.clone(),
            0.1,
        )
        .unwrap();
        assert!(is_stable(&dsys));
        let dsys2 = StateSpace::dss(
            Mat::from_row_slice(2, 2, &[1.0, 0.2, 0.0, -0.9]),
            b,
            c,
            d,
            0.1,
        )
        .unwrap();
        assert!(!is_stable(&dsys2));
    }

    #[test]
    fn pbh_detects_uncontrollable_unstable_mode() {
        // Mode at s = 0.5 not reached by B; mode at -2 is reached.
        let a = Mat::from_row_slice(2, 2, &[0.5, 0.0, 0.0, -2.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let modes = unstabilizable_modes(&a, &b, Domain::Continuous);
        assert_eq!(modes.len(), 1);
        assert!(close(modes[0], Complex64::new(0.5, 0.0), 1e-12));
        assert!(!is_stabilizable(&a, &b, Domain::Continuous));
        // Same mode seen through a rotation of the coordinates: still found.
        let th = 0.7_f64;
        let q = Mat::from_row_slice(2, 2, &[th.cos(), -th.sin(), th.sin(), th.cos()]);
        let ar = &q * &a * q.transpose();
        let br = &q * &b;
        assert!(!is_stabilizable(&ar, &br, Domain::Continuous));
        // An uncontrollable *stable* mode does not matter.
        let a2 = Mat::from_row_slice(2, 2, &[-0.5, 0.0, 0.0, 2.0]);
        assert!(is_stabilizable(&a2, &b, Domain::Continuous));
        // Discrete: z = 0.5 is stable, z = -2 is not.
        assert!(is_stabilizable(
            &Mat::from_row_slice(2, 2, &[0.5, 0.0, 0.0, -2.0]),
            &b,
            Domain::Discrete { ts: 0.1 }
        ));
        let modes = unstabilizable_modes(
            &Mat::from_row_slice(2, 2, &[-2.0, 0.0, 0.0, 0.5]),
            &b,
            Domain::Discrete { ts: 0.1 },
        );
        assert_eq!(modes.len(), 1);
        assert!(close(modes[0], Complex64::new(-2.0, 0.0), 1e-12));
    }

    #[test]
    fn pbh_handles_jordan_blocks_and_oscillators() {
        // Double integrator: controllable from the second state, not from the first.
        let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        assert!(is_stabilizable(
            &a,
            &Mat::from_row_slice(2, 1, &[0.0, 1.0]),
            Domain::Continuous
        ));
        let modes = unstabilizable_modes(
            &a,
            &Mat::from_row_slice(2, 1, &[1.0, 0.0]),
            Domain::Continuous,
        );
        assert_eq!(modes.len(), 1, "{modes:?}");
        assert!(modes[0].norm() < 1e-10);
        // Detectability: y = x1 sees the double integrator, y = x2 does not.
        assert!(is_detectable(
            &a,
            &Mat::from_row_slice(1, 2, &[1.0, 0.0]),
            Domain::Continuous
        ));
        assert!(!is_detectable(
            &a,
            &Mat::from_row_slice(1, 2, &[0.0, 1.0]),
            Domain::Continuous
        ));
        // An undamped oscillator ±j plus a stable mode, the oscillator unobservable.
        let a = Mat::from_row_slice(3, 3, &[0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
        let c = Mat::from_row_slice(1, 3, &[0.0, 0.0, 1.0]);
        let modes = undetectable_modes(&a, &c, Domain::Continuous);
        assert_eq!(modes.len(), 2, "{modes:?}");
        assert!(contains(&modes, Complex64::new(0.0, 1.0), 1e-10));
        assert!(contains(&modes, Complex64::new(0.0, -1.0), 1e-10));
        // With C seeing the first state, detectable.
        let c = Mat::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        assert!(is_detectable(&a, &c, Domain::Continuous));
        // No inputs at all: every unstable mode is unstabilizable.
        let modes = unstabilizable_modes(&a, &Mat::zeros(3, 0), Domain::Continuous);
        assert_eq!(modes.len(), 2);
    }

    #[test]
    fn pbh_is_scale_invariant() {
        // Controllable unstable system, badly scaled by diag(1e-4, 1, 1e4): still stabilizable.
        let a0 = Mat::from_row_slice(3, 3, &[1.0, 2.0, 0.0, 0.0, 0.5, 1.0, 1.0, 0.0, -1.0]);
        let b0 = Mat::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
        assert!(is_stabilizable(&a0, &b0, Domain::Continuous));
        let t = [1e-4, 1.0, 1e4];
        let a = Mat::from_fn(3, 3, |i, j| t[i] * a0[(i, j)] / t[j]);
        let b = Mat::from_fn(3, 1, |i, j| t[i] * b0[(i, j)]);
        assert!(is_stabilizable(&a, &b, Domain::Continuous));
        assert!(is_stabilizable(&a, &(b * 1e-6), Domain::Continuous));
    }

    #[test]
    fn pbh_non_finite_is_not_stabilizable() {
        let mut a = Mat::identity(2, 2);
        a[(1, 0)] = f64::NAN;
        assert!(!is_stabilizable(
            &a,
            &Mat::identity(2, 1),
            Domain::Continuous
        ));
    }

    /// The Gram-matrix certificate never claims full rank where the SVD finds σ_min below the
    /// certified level, and certifies the well-conditioned cases.
    #[test]
    fn pbh_certificate_agrees_with_svd() {
        let mut state = 0x1234_5678_9abc_def1_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            2.0 * ((state >> 11) as f64 / (1u64 << 53) as f64) - 1.0
        };
        let (mut certified, mut refused) = (0, 0);
        for case in 0..400 {
            let n = 1 + case % 7;
            let m = 1 + case % 3;
            let mut a = Mat::from_fn(n, n, |_, _| next());
            let mut b = Mat::from_fn(n, m, |_, _| next());
            let mut mu = Complex64::new(next(), if case % 3 == 0 { next() } else { 0.0 });
            if case % 2 == 0 {
                // Nearly rank deficient: the first row of [A − μI, B] of size eps (μ real).
                let eps = 10f64.powi(-((case % 16) as i32));
                mu.im = 0.0;
                for j in 0..n {
                    a[(0, j)] *= eps;
                }
                a[(0, 0)] += mu.re;
                for j in 0..m {
                    b[(0, j)] *= eps;
                }
            }
            let w_norm = {
                let mut s = b.norm_squared();
                for j in 0..n {
                    for i in 0..n {
                        let v = if i == j {
                            Complex64::new(a[(i, j)] - mu.re, -mu.im)
                        } else {
                            Complex64::new(a[(i, j)], 0.0)
                        };
                        s += v.norm_sqr();
                    }
                }
                s.sqrt()
            };
            let sigma = pbh_sigma_min(&a, &b, mu);
            if pbh_full_rank_certified(&a, &b, mu, 0.0) {
                certified += 1;
                assert!(sigma >= 0.9e-5 * w_norm, "case {case}: σ = {sigma:e}");
            } else {
                refused += 1;
                // Refusal of a clearly full-rank matrix would only cost time; it must be rare.
                assert!(sigma <= 1e-3 * w_norm, "case {case}: σ = {sigma:e}");
            }
        }
        assert!(certified > 100 && refused > 0, "{certified} {refused}");
        // Exactly singular: A − μI with a zero row and B zero in that row.
        let a = Mat::from_row_slice(2, 2, &[0.0, 0.0, 1.0, -1.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        assert!(!pbh_full_rank_certified(
            &a,
            &b,
            Complex64::new(0.0, 0.0),
            0.0
        ));
    }
}
