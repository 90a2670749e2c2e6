//! Unit tests of the Riccati solvers.

use super::*;

fn m(r: usize, c: usize, v: &[f64]) -> Mat {
    Mat::from_row_slice(r, c, v)
}

#[test]
fn double_integrator_textbook() {
    // X = [[√3, 1], [1, √3]], K = [1, √3] for Q = I, R = 1.
    let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let sol = care(&a, &b, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap();
    let s3 = 3f64.sqrt();
    let xe = m(2, 2, &[s3, 1.0, 1.0, s3]);
    assert!((&sol.x - xe).norm() < 1e-13, "{}", sol.x);
    assert!((&sol.k - m(1, 2, &[1.0, s3])).norm() < 1e-13);
    assert!(sol.residual < 1e-14);
    assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
}

#[test]
fn scalar_closed_forms() {
    for &(a, b, q, r) in &[
        (1.0_f64, 1.0_f64, 1.0_f64, 1.0_f64),
        (-2.0, 0.5, 3.0, 0.1),
        (0.0, 1.0, 1.0, 1e-10),
        (5.0, 2.0, 0.0, 1.0),
    ] {
        let xe: f64 = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
        let sol = care(
            &m(1, 1, &[a]),
            &m(1, 1, &[b]),
            &m(1, 1, &[q]),
            &m(1, 1, &[r]),
        )
        .unwrap();
        assert!(
            (sol.x[(0, 0)] - xe).abs() <= 1e-12 * xe.abs().max(1e-300),
            "{a} {b} {q} {r}: {} vs {xe}",
            sol.x[(0, 0)]
        );
    }
    for &(a, b, q, r) in &[
        (2.0_f64, 1.0_f64, 1.0_f64, 1.0_f64),
        (0.5, 1.0, 2.0, 0.3),
        (1.0, 1.0, 1.0, 1e-10),
    ] {
        // b² x² + (r(1 − a²) − q b²) x − q r = 0
        let p1: f64 = r * (1.0 - a * a) - q * b * b;
        let xe = (-p1 + (p1 * p1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let sol = dare(
            &m(1, 1, &[a]),
            &m(1, 1, &[b]),
            &m(1, 1, &[q]),
            &m(1, 1, &[r]),
        )
        .unwrap();
        assert!(
            (sol.x[(0, 0)] - xe).abs() <= 1e-12 * xe.abs(),
            "{a} {b} {q} {r}: {} vs {xe}",
            sol.x[(0, 0)]
        );
    }
}

#[test]
fn error_messages_speak_control() {
    let a = m(2, 2, &[0.5, 0.0, 0.0, -1.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let err = care(&a, &b, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap_err();
    assert!(
        matches!(err, RiccatiError::NotStabilizable { .. }),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "(A, B) is not stabilizable: the mode at s = 0.5 is uncontrollable"
    );
    let err = RiccatiError::NotDetectable {
        modes: vec![Complex64::new(0.0, 1.0), Complex64::new(0.0, -1.0)],
        discrete: false,
    };
    assert!(
        err.to_string()
            .contains("the modes at s = 0 ± 1j are unobservable"),
        "{err}"
    );
}

#[test]
fn invalid_inputs() {
    let a = Mat::identity(2, 2);
    let b = m(2, 1, &[0.0, 1.0]);
    let q = Mat::identity(2, 2);
    let r = Mat::identity(1, 1);
    assert!(matches!(
        care(&a, &b, &q, &Mat::identity(2, 2)),
        Err(RiccatiError::Shape { .. })
    ));
    assert!(matches!(
        dare(&a, &m(3, 1, &[0.0, 1.0, 0.0]), &q, &r),
        Err(RiccatiError::Shape { .. })
    ));
    let mut an = a.clone();
    an[(0, 1)] = f64::NAN;
    assert!(matches!(
        care(&an, &b, &q, &r),
        Err(RiccatiError::NonFinite { .. })
    ));
    let mut qi = q.clone();
    qi[(1, 1)] = f64::INFINITY;
    assert!(matches!(
        dare(&a, &b, &qi, &r),
        Err(RiccatiError::NonFinite { .. })
    ));
    assert!(matches!(
        care(&a, &b, &q, &m(1, 1, &[0.0])),
        Err(RiccatiError::RNotPositiveDefinite { .. })
    ));
    assert!(matches!(
        care(&a, &b, &q, &m(1, 1, &[-1.0])),
        Err(RiccatiError::RNotPositiveDefinite { .. })
    ));
    assert!(matches!(
        care(&a, &b, &m(2, 2, &[1.0, 0.0, 0.0, -1.0]), &r),
        Err(RiccatiError::QNotPositiveSemidefinite { .. })
    ));
    assert!(matches!(
        care(&a, &b, &m(2, 2, &[1.0, 0.5, 0.0, 1.0]), &r),
        Err(RiccatiError::QNotPositiveSemidefinite { .. })
    ));
}

/// Double integrator, Q = I, R = r: x12 = √r, x22 = √(r(1 + 2√r)), x11 = x12·x22 / r.
#[test]
fn double_integrator_cheap_control_closed_form() {
    let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    for r in [1.0_f64, 1e-3, 1e-6, 1e-10] {
        let x12 = r.sqrt();
        let x22 = (r * (1.0 + 2.0 * x12)).sqrt();
        let xe = m(2, 2, &[x12 * x22 / r, x12, x12, x22]);
        let sol = care(&a, &b, &Mat::identity(2, 2), &m(1, 1, &[r])).unwrap();
        let err = (&sol.x - &xe).norm() / xe.norm();
        assert!(err < 1e-12, "r = {r}: {err:e}");
        assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
    }
}

#[test]
fn no_inputs_reduces_to_lyapunov() {
    let a = m(2, 2, &[-1.0, 2.0, 0.0, -3.0]);
    let b = Mat::zeros(2, 0);
    let q = Mat::identity(2, 2);
    let sol = care(&a, &b, &q, &Mat::zeros(0, 0)).unwrap();
    let xl = solve_lyapunov(&a, &q).unwrap();
    assert!((&sol.x - &xl).norm() < 1e-14 * xl.norm());
    assert_eq!(sol.k.shape(), (0, 2));
    let sol = dare(&(a.clone() * 0.2), &b, &q, &Mat::zeros(0, 0)).unwrap();
    let xs = solve_stein(&(a * 0.2), &q).unwrap();
    assert!((&sol.x - &xs).norm() < 1e-14 * xs.norm());
    // Unstable without inputs: not stabilizable.
    let err = care(
        &m(1, 1, &[1.0]),
        &Mat::zeros(1, 0),
        &m(1, 1, &[1.0]),
        &Mat::zeros(0, 0),
    );
    assert!(
        matches!(err, Err(RiccatiError::NotStabilizable { .. })),
        "{err:?}"
    );
    // No states at all.
    let sol = care(
        &Mat::zeros(0, 0),
        &Mat::zeros(0, 2),
        &Mat::zeros(0, 0),
        &Mat::identity(2, 2),
    )
    .unwrap();
    assert_eq!(sol.k.shape(), (2, 0));
}

#[test]
fn boundary_modes_not_weighted_by_q_are_not_detectable() {
    let a = m(2, 2, &[0.0, 0.0, 0.0, -1.0]);
    let b = m(2, 1, &[1.0, 1.0]);
    let q = m(2, 2, &[0.0, 0.0, 0.0, 1.0]);
    match care(&a, &b, &q, &Mat::identity(1, 1)) {
        Err(RiccatiError::NotDetectable { modes, discrete }) => {
            assert!(!discrete);
            assert_eq!(modes.len(), 1);
            assert!(modes[0].norm() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    let ad = m(2, 2, &[1.0, 0.0, 0.0, 0.5]);
    match dare(&ad, &b, &q, &Mat::identity(1, 1)) {
        Err(e @ RiccatiError::NotDetectable { .. }) => {
            assert!(
                e.to_string().contains("the mode at z = 1 is unobservable"),
                "{e}"
            );
        }
        other => panic!("{other:?}"),
    }
    // Strictly unstable and unweighted: the stabilising solution exists (the mode is mirrored).
    let au = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let sol = care(&au, &b, &q, &Mat::identity(1, 1)).unwrap();
    assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
    assert!(sol
        .closed_loop_poles
        .iter()
        .any(|z| (z.re + 1.0).abs() < 1e-9));
}

#[test]
fn dare_with_singular_a_and_coupled_r() {
    // Nilpotent A (a pure delay chain): the doubling algorithm needs no inverse of A.
    let a = m(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let b = m(3, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
    let r = m(2, 2, &[2.0, 0.5, 0.5, 1.0]);
    let q = Mat::identity(3, 3);
    let sol = dare(&a, &b, &q, &r).unwrap();
    let k = (&r + b.transpose() * &sol.x * &b)
        .lu()
        .solve(&(b.transpose() * &sol.x * &a))
        .unwrap();
    let res = a.transpose() * &sol.x * &a - &sol.x - a.transpose() * &sol.x * &b * &k + &q;
    assert!(res.norm() < 1e-14 * sol.x.norm(), "{res}");
    assert!((&sol.k - k).norm() < 1e-13);
    assert!(sol.closed_loop_poles.iter().all(|z| z.norm() < 1.0));
}

#[test]
fn slightly_asymmetric_weights_are_symmetrised() {
    let a = m(2, 2, &[0.0, 1.0, -1.0, -0.1]);
    let b = m(2, 1, &[0.0, 1.0]);
    let q = m(2, 2, &[1.0, 1e-14, 0.0, 1.0]);
    let sol = care(&a, &b, &q, &Mat::identity(1, 1)).unwrap();
    assert_eq!(sol.x, sol.x.transpose());
}

#[test]
fn badly_scaled_cheap_control_is_accurate_componentwise() {
    // Companion form of (s+1)(s+2)(s+3)(s−0.5), scaled by diag(1e-4, 1e-1, 1e2, 1e4).
    let a0 = m(
        4,
        4,
        &[
            0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 3.0, 0.5, -6.5, -5.5,
        ],
    );
    let b0 = m(4, 1, &[0.0, 0.0, 0.0, 1.0]);
    let t = [1e-4, 1e-1, 1e2, 1e4];
    let a = Mat::from_fn(4, 4, |i, j| t[i] * a0[(i, j)] / t[j]);
    let b = Mat::from_fn(4, 1, |i, j| t[i] * b0[(i, j)]);
    let c = Mat::from_fn(1, 4, |_, j| 1.0 / t[j]);
    let q = c.transpose() * &c;
    for r in [1.0, 1e-10] {
        let sol = care(&a, &b, &q, &m(1, 1, &[r])).unwrap();
        let ev = refine::evaluate(Kind::Care, &a, &b, &q, &m(1, 1, &[r]), &sol.x).unwrap();
        assert!(ev.componentwise < 1e-13, "r = {r}: {:e}", ev.componentwise);
        assert!(sol.closed_loop_poles.iter().all(|z| z.re < 0.0));
        // Same answer as in the well-scaled coordinates: X0 = T X T.
        let sol0 = care(
            &a0,
            &b0,
            &(Mat::from_fn(1, 4, |_, _| 1.0).transpose() * Mat::from_fn(1, 4, |_, _| 1.0)),
            &m(1, 1, &[r]),
        )
        .unwrap();
        let x_back = Mat::from_fn(4, 4, |i, j| sol.x[(i, j)] * t[i] * t[j]);
        // The two are computed with different rounding; they agree to about cond·eps, and the
        // condition number of this CARE grows as R shrinks.
        let err = (&x_back - &sol0.x).norm() / sol0.x.norm();
        let tol = if r == 1.0 { 1e-12 } else { 1e-6 };
        assert!(err < tol, "r = {r}: {err:e}");
    }
}

/// Random problems with entries spanning many orders of magnitude, singular and indefinite
/// weights, zero rows: every call returns (a verified solution or an error) without panicking.
/// (Checked once against scipy/SLICOT: where this solver refuses a problem with R > 0, both
/// references refuse it too.)
#[test]
fn random_problems_never_panic_and_solutions_verify() {
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut ok, mut err) = (0, 0);
    for case in 0..300 {
        let n = 1 + (next() * 7.0) as usize;
        let mm = 1 + (next() * 3.0) as usize;
        let spread = [0.0, 2.0, 8.0][case % 3];
        let mut g = |r: usize, c: usize| {
            Mat::from_fn(r, c, |_, _| {
                (2.0 * next() - 1.0) * 10f64.powf(spread * (2.0 * next() - 1.0))
            })
        };
        let a = g(n, n);
        let mut b = g(n, mm);
        if case % 7 == 0 {
            b.row_mut(0).fill(0.0);
        }
        let cq = g(1 + case % n.max(1), n);
        let q = cq.transpose() * &cq;
        let rr = g(mm, mm);
        let r = if case % 11 == 0 {
            -&rr * rr.transpose()
        } else {
            &rr * rr.transpose() + Mat::identity(mm, mm) * 1e-3
        };
        for kind in [Kind::Care, Kind::Dare] {
            match solve(kind, &a, &b, &q, &r) {
                Ok(sol) => {
                    ok += 1;
                    assert!(sol.x.iter().all(|v| v.is_finite()));
                    assert!(poles_stable(kind, &sol.closed_loop_poles, 0.0));
                    let ev = refine::evaluate(kind, &a, &b, &q, &r, &sol.x).unwrap();
                    assert!(
                        sol.residual.min(ev.componentwise) <= RESIDUAL_TOL,
                        "case {case}: {:e} {:e}",
                        sol.residual,
                        ev.componentwise
                    );
                }
                Err(e) => {
                    err += 1;
                    assert!(!e.to_string().is_empty());
                }
            }
        }
    }
    assert!(ok > 300, "only {ok} solved ({err} errors)");
}
