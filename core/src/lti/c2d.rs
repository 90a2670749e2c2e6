//! Discretisation of continuous-time systems: exact zero-order hold by one block matrix
//! exponential, Tustin (bilinear) with and without frequency prewarping, the matrix exponential
//! itself and the integral `Γ = ∫₀^Ts e^{Aτ} dτ`.

use serde::{Deserialize, Serialize};

use super::linalg::{balance_scaling, balance_system, lu_checked, lu_solve, norm1};
use super::ss::{check_finite, check_square, check_system, Domain, LtiError, Mat, StateSpace};

/// How a continuous-time system is mapped to discrete time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum C2dMethod {
    /// Exact zero-order hold of the inputs (`A_d = e^{A Ts}`, `B_d = Γ B`).
    Zoh,
    /// Bilinear (Tustin) map `s = (2/Ts)(z − 1)/(z + 1)`, scipy `cont2discrete(method='bilinear')`.
    Tustin,
    /// Tustin with the frequency response matched at `omega` (rad/s), python-control
    /// `c2d(sys, Ts, 'tustin', prewarp_frequency=omega)`.
    TustinPrewarp {
        /// Prewarp frequency in rad/s (`0 < ω` and `ω·Ts/2 < π/2`).
        omega: f64,
    },
}

/// Discretise a continuous-time system with sample time `ts` by `method`.
///
/// ZOH: `A_d = e^{A Ts}`, `B_d = ∫₀^Ts e^{Aτ}dτ B`, `C_d = C`, `D_d = D` (one block exponential).
/// Tustin (scipy's `gbt` with α = ½): with `M = I − A T/2`, `A_d = M⁻¹(I + A T/2)`,
/// `B_d = M⁻¹ B T`, `C_d = C M⁻¹`, `D_d = D + C B_d / 2`, where `T = Ts`, or for the prewarped
/// variant `T = 2 tan(ω Ts/2)/ω` (python-control 0.10.2 `StateSpace.sample`). The result has
/// sample time `ts` in every case.
pub fn c2d(sys: &StateSpace, ts: f64, method: C2dMethod) -> Result<StateSpace, LtiError> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(LtiError::SampleTime(ts));
    }
    if !sys.is_continuous() {
        return Err(LtiError::WrongDomain(format!(
            "c2d needs a continuous-time system, got a discrete one ({:?})",
            sys.domain
        )));
    }
    check_system(None, sys)?;
    let domain = Domain::Discrete { ts };
    match method {
        C2dMethod::Zoh => {
            let (ad, bd) = zoh(&sys.a, &sys.b, ts)?;
            StateSpace::new(ad, bd, sys.c.clone(), sys.d.clone(), domain)
        }
        C2dMethod::Tustin => tustin(sys, ts, ts),
        C2dMethod::TustinPrewarp { omega } => {
            if !(omega.is_finite() && omega > 0.0) {
                return Err(LtiError::Invalid {
                    what: "prewarp frequency".into(),
                    reason: format!("must be finite and > 0 rad/s, got {omega}"),
                });
            }
            let half = 0.5 * omega * ts;
            if half >= std::f64::consts::FRAC_PI_2 {
                return Err(LtiError::Invalid {
                    what: "prewarp frequency".into(),
                    reason: format!(
                        "ω·Ts/2 = {half} must be < π/2 (ω = {omega} rad/s is at or beyond the \
                         Nyquist frequency π/Ts = {} rad/s)",
                        std::f64::consts::PI / ts
                    ),
                });
            }
            let twarp = 2.0 * half.tan() / omega;
            tustin(sys, twarp, ts)
        }
    }
}

/// Bilinear map with the (possibly prewarped) parameter `t`, result sampled at `ts`.
///
/// Computed on the balanced realisation `(T⁻¹AT, T⁻¹B, CT)` (`T` diagonal, powers of two, so the
/// similarity is exact) and transformed back: the formulas commute with a diagonal similarity, and
/// the conditioning test of `I − A·T/2` then measures the genuine closeness of an eigenvalue to
/// `2/T`, not the state scaling.
fn tustin(sys: &StateSpace, t: f64, ts: f64) -> Result<StateSpace, LtiError> {
    let n = sys.nstates();
    let scale = balance_scaling(&sys.a);
    let (a, b, c) = balance_system(&sys.a, &sys.b, &sys.c);
    let h = 0.5 * t;
    let ima = Mat::identity(n, n) - &a * h;
    let ipa = Mat::identity(n, n) + &a * h;
    let msg = "Tustin: I − A·T/2 is singular (A has an eigenvalue at 2/T)";
    let lu = lu_checked(&ima, msg)?;
    let mut ad = lu_solve(&lu, &ipa)?;
    let mut bd = lu_solve(&lu, &(&b * t))?;
    // C_d = C M⁻¹  ⇔  Mᵀ C_dᵀ = Cᵀ.
    let lut = lu_checked(&ima.transpose(), msg)?;
    let mut cd = lu_solve(&lut, &c.transpose())?.transpose();
    let dd = &sys.d + (&c * &bd) * 0.5;
    // M⁻¹ = (A_d + I)/2, so κ₁(M) = ‖M‖₁‖A_d + I‖₁/2 comes for free.
    let kappa = norm1(&ima) * norm1(&(&ad + Mat::identity(n, n))) * 0.5;
    if !kappa.is_finite() || kappa * f64::EPSILON > 1e-4 {
        return Err(LtiError::Numerical(format!(
            "Tustin: I − A·T/2 is too ill-conditioned (condition number ≈ {kappa:.3e}): A has an \
             eigenvalue (almost) at 2/T = {}",
            2.0 / t
        )));
    }
    // Undo the balancing: A_d ← T A_d T⁻¹, B_d ← T B_d, C_d ← C_d T⁻¹.
    for i in 0..n {
        for j in 0..n {
            ad[(i, j)] *= scale[i] / scale[j];
        }
        bd.row_mut(i).scale_mut(scale[i]);
        cd.column_mut(i).scale_mut(1.0 / scale[i]);
    }
    for (what, m) in [("A_d", &ad), ("B_d", &bd), ("C_d", &cd), ("D_d", &dd)] {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(LtiError::Numerical(format!(
                "Tustin: {what} is not finite (I − A·T/2 numerically singular)"
            )));
        }
    }
    StateSpace::new(ad, bd, cd, dd, Domain::Discrete { ts })
}

/// Exact zero-order hold `(A_d, B_d) = (e^{A ts}, ∫₀^ts e^{Aτ}dτ B)` from ONE block exponential
/// `expm([[A, B], [0, 0]]·ts)` (Van Loan 1978). `B` may be the concatenation `[B_u, L]` of several
/// held inputs; `B_d` then has the same column blocks.
pub fn zoh(a: &Mat, b: &Mat, ts: f64) -> Result<(Mat, Mat), LtiError> {
    check_square("A", a)?;
    check_finite("A", a)?;
    check_finite("B", b)?;
    if !(ts.is_finite() && ts > 0.0) {
        return Err(LtiError::SampleTime(ts));
    }
    let n = a.nrows();
    if b.nrows() != n {
        return Err(LtiError::Shape {
            what: "B".into(),
            expected_rows: n,
            expected_cols: b.ncols(),
            rows: b.nrows(),
            cols: b.ncols(),
        });
    }
    let m = b.ncols();
    let mut em = Mat::zeros(n + m, n + m);
    em.view_mut((0, 0), (n, n)).copy_from(&(a * ts));
    em.view_mut((0, n), (n, m)).copy_from(&(b * ts));
    let e = expm(&em)?;
    let ad = e.view((0, 0), (n, n)).into_owned();
    let bd = e.view((0, n), (n, m)).into_owned();
    Ok((ad, bd))
}

/// `Γ = ∫₀^ts e^{Aτ} dτ` from the block exponential `expm([[A, I], [0, 0]]·ts)`; `A` may be singular.
pub fn integral_expm(a: &Mat, ts: f64) -> Result<Mat, LtiError> {
    check_square("A", a)?;
    let n = a.nrows();
    zoh(a, &Mat::identity(n, n), ts).map(|(_, g)| g)
}

/// θ_m of Al-Mohy & Higham (2009), Table 3.1 (m = 3, 5, 7, 9, 13).
const THETA: [(usize, f64); 5] = [
    (3, 1.495_585_217_958_292e-2),
    (5, 2.539_398_330_063_23e-1),
    (7, 9.504_178_996_162_932e-1),
    (9, 2.097_847_961_257_068e0),
    (13, 4.25),
];

/// Padé numerator coefficients b_0..b_m of the [m/m] approximant of eˣ.
fn pade_coefficients(m: usize) -> &'static [f64] {
    match m {
        3 => &[120.0, 60.0, 12.0, 1.0],
        5 => &[30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0],
        7 => &[
            17_297_280.0,
            8_648_640.0,
            1_995_840.0,
            277_200.0,
            25_200.0,
            1_512.0,
            56.0,
            1.0,
        ],
        9 => &[
            17_643_225_600.0,
            8_821_612_800.0,
            2_075_673_600.0,
            302_702_400.0,
            30_270_240.0,
            2_162_160.0,
            110_880.0,
            3_960.0,
            90.0,
            1.0,
        ],
        _ => &[
            64_764_752_532_480_000.0,
            32_382_376_266_240_000.0,
            7_771_770_303_897_600.0,
            1_187_353_796_428_800.0,
            129_060_195_264_000.0,
            10_559_470_521_600.0,
            670_442_572_800.0,
            33_522_128_640.0,
            1_323_241_920.0,
            40_840_800.0,
            960_960.0,
            16_380.0,
            182.0,
            1.0,
        ],
    }
}

/// `ℓ(A, m)` of Al-Mohy & Higham (2009), eq. (5.1): extra squarings that keep the relative
/// backward error of the degree-`m` Padé approximant below u = 2⁻⁵³ (uses the exact
/// ‖|A|^{2m+1}‖₁, a cheap vector iteration since |A| ≥ 0).
fn ell(a: &Mat, a_norm1: f64, m: usize) -> u32 {
    if a_norm1 == 0.0 {
        return 0;
    }
    let abs_t = a.abs().transpose();
    let mut v = nalgebra::DVector::<f64>::from_element(a.nrows(), 1.0);
    for _ in 0..(2 * m + 1) {
        v = &abs_t * v;
    }
    let pow_norm = v.max();
    // |c_{2m+1}| = (m!)² / ((2m)! (2m+1)!)
    let fact = |k: usize| (1..=k).fold(1.0_f64, |p, i| p * i as f64);
    let c = fact(m) * fact(m) / (fact(2 * m) * fact(2 * m + 1));
    let alpha = c * pow_norm / a_norm1;
    let u = 2f64.powi(-53);
    let val = ((alpha / u).log2() / (2.0 * m as f64)).ceil();
    if val.is_finite() && val > 0.0 {
        val.min(1000.0) as u32
    } else {
        0
    }
}

/// Matrix exponential `e^A` by the scaling-and-squaring Padé algorithm of Al-Mohy & Higham (2009),
/// "A new scaling and squaring algorithm for the matrix exponential", Algorithm 5.1 (the algorithm
/// of `scipy.linalg.expm`), with exact 1-norms of the matrix powers. Diagonal matrices are
/// exponentiated entrywise. Errors on NaN/Inf input or when the result overflows.
pub fn expm(a: &Mat) -> Result<Mat, LtiError> {
    check_square("A", a)?;
    check_finite("A", a)?;
    let n = a.nrows();
    let overflow = || {
        LtiError::Numerical(format!(
            "matrix exponential overflows (‖A‖₁ = {:.3e})",
            norm1(a)
        ))
    };
    let is_diag = (0..n).all(|j| (0..n).all(|i| i == j || a[(i, j)] == 0.0));
    if is_diag {
        let mut e = Mat::zeros(n, n);
        for i in 0..n {
            e[(i, i)] = a[(i, i)].exp();
        }
        return if e.iter().all(|v| v.is_finite()) {
            Ok(e)
        } else {
            Err(overflow())
        };
    }
    let ident = Mat::identity(n, n);
    let a_norm = norm1(a);
    let a2 = a * a;
    let a4 = &a2 * &a2;
    let a6 = &a2 * &a4;
    let d4 = norm1(&a4).powf(0.25);
    let d6 = norm1(&a6).powf(1.0 / 6.0);
    let eta1 = d4.max(d6);
    let pade_low = |m: usize, pw: &[&Mat]| -> Result<Mat, LtiError> {
        // pw = [I, A², A⁴, A⁶, A⁸] as needed.
        let b = pade_coefficients(m);
        let mut u_in = Mat::zeros(n, n);
        let mut v = Mat::zeros(n, n);
        for k in 0..=m / 2 {
            u_in += pw[k] * b[2 * k + 1];
            v += pw[k] * b[2 * k];
        }
        let u = a * u_in;
        solve_pade(&u, &v)
    };
    if eta1 <= THETA[0].1 && ell(a, a_norm, 3) == 0 {
        return finite_or(pade_low(3, &[&ident, &a2])?, overflow);
    }
    if eta1 <= THETA[1].1 && ell(a, a_norm, 5) == 0 {
        return finite_or(pade_low(5, &[&ident, &a2, &a4])?, overflow);
    }
    let a8 = &a4 * &a4;
    let d8 = norm1(&a8).powf(0.125);
    let eta3 = d6.max(d8);
    if eta3 <= THETA[2].1 && ell(a, a_norm, 7) == 0 {
        return finite_or(pade_low(7, &[&ident, &a2, &a4, &a6])?, overflow);
    }
    if eta3 <= THETA[3].1 && ell(a, a_norm, 9) == 0 {
        return finite_or(pade_low(9, &[&ident, &a2, &a4, &a6, &a8])?, overflow);
    }
    let a10 = &a4 * &a6;
    let d10 = norm1(&a10).powf(0.1);
    let eta4 = d8.max(d10);
    let eta5 = eta3.min(eta4);
    let mut s: i32 = if eta5 > 0.0 {
        let l = (eta5 / THETA[4].1).log2().ceil();
        if l.is_finite() && l > 0.0 {
            l as i32
        } else {
            0
        }
    } else {
        0
    };
    if s > 1100 {
        return Err(overflow());
    }
    let scaled = a * 2f64.powi(-s);
    s += ell(&scaled, norm1(&scaled), 13) as i32;
    if s > 1100 {
        return Err(overflow());
    }
    let f1 = 2f64.powi(-s);
    let f2 = f1 * f1;
    let (sa, sa2, sa4, sa6) = (a * f1, &a2 * f2, &a4 * (f2 * f2), &a6 * (f2 * f2 * f2));
    let b = pade_coefficients(13);
    let u_inner = &sa6 * (&sa6 * b[13] + &sa4 * b[11] + &sa2 * b[9])
        + &sa6 * b[7]
        + &sa4 * b[5]
        + &sa2 * b[3]
        + &ident * b[1];
    let u = &sa * u_inner;
    let v = &sa6 * (&sa6 * b[12] + &sa4 * b[10] + &sa2 * b[8])
        + &sa6 * b[6]
        + &sa4 * b[4]
        + &sa2 * b[2]
        + &ident * b[0];
    let mut x = solve_pade(&u, &v)?;
    for _ in 0..s {
        x = &x * &x;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(overflow());
        }
    }
    finite_or(x, overflow)
}

/// `r_m = (V − U)⁻¹ (V + U)`.
fn solve_pade(u: &Mat, v: &Mat) -> Result<Mat, LtiError> {
    let q = v - u;
    let p = v + u;
    let lu = lu_checked(&q, "matrix exponential: singular Padé denominator")?;
    lu_solve(&lu, &p)
}

fn finite_or(m: Mat, err: impl Fn() -> LtiError) -> Result<Mat, LtiError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(m)
    } else {
        Err(err())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_rotation_generator() {
        // e^{[[0, w], [−w, 0]] t} = [[cos wt, sin wt], [−sin wt, cos wt]]
        for &w in &[0.01, 0.5, 3.0, 40.0] {
            let a = Mat::from_row_slice(2, 2, &[0.0, w, -w, 0.0]);
            let e = expm(&a).unwrap();
            let r = Mat::from_row_slice(2, 2, &[w.cos(), w.sin(), -w.sin(), w.cos()]);
            assert!((e - r).norm() < 1e-13 * (1.0 + w), "w = {w}");
        }
    }

    #[test]
    fn zoh_of_integrator_chain_is_exact() {
        // double integrator: A_d = [[1, T], [0, 1]], B_d = [T²/2, T]
        let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let (ad, bd) = zoh(&a, &b, 0.3).unwrap();
        assert!((ad - Mat::from_row_slice(2, 2, &[1.0, 0.3, 0.0, 1.0])).norm() < 1e-16);
        assert!((bd - Mat::from_row_slice(2, 1, &[0.045, 0.3])).norm() < 1e-16);
        let g = integral_expm(&a, 2.0).unwrap();
        assert!((g - Mat::from_row_slice(2, 2, &[2.0, 2.0, 0.0, 2.0])).norm() < 1e-15);
    }

    #[test]
    fn bad_arguments_are_errors() {
        let a = Mat::from_row_slice(1, 1, &[-1.0]);
        let b = Mat::from_row_slice(1, 1, &[1.0]);
        let sys = StateSpace::strictly_proper(a.clone(), b.clone(), b.clone()).unwrap();
        assert!(matches!(
            c2d(&sys, 0.0, C2dMethod::Zoh),
            Err(LtiError::SampleTime(_))
        ));
        assert!(matches!(
            c2d(&sys, f64::NAN, C2dMethod::Tustin),
            Err(LtiError::SampleTime(_))
        ));
        assert!(matches!(
            c2d(&sys, 1.0, C2dMethod::TustinPrewarp { omega: 4.0 }),
            Err(LtiError::Invalid { .. })
        ));
        let sysd = c2d(&sys, 0.1, C2dMethod::Zoh).unwrap();
        assert!(matches!(
            c2d(&sysd, 0.1, C2dMethod::Zoh),
            Err(LtiError::WrongDomain(_))
        ));
        let mut nan = a.clone();
        nan[(0, 0)] = f64::NAN;
        assert!(matches!(expm(&nan), Err(LtiError::NonFinite { .. })));
        assert!(matches!(
            zoh(&nan, &b, 0.1),
            Err(LtiError::NonFinite { .. })
        ));
        // Tustin at the singular point: A = 2/T.
        let s2 = StateSpace::strictly_proper(Mat::from_element(1, 1, 20.0), b.clone(), b).unwrap();
        assert!(c2d(&s2, 0.1, C2dMethod::Tustin).is_err());
        // overflow
        let big = Mat::from_row_slice(2, 2, &[800.0, 1.0, 0.0, 1.0]);
        assert!(matches!(expm(&big), Err(LtiError::Numerical(_))));
    }
}
