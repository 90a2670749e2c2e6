//! Unit tests of `factor.rs`.

use super::*;

fn upper(n: usize) -> Mat {
    Mat::from_fn(n, n, |i, j| {
        if i == j {
            1.0 + i as f64 * 0.3
        } else if i < j {
            ((i * 7 + j * 3) % 5) as f64 * 0.2 - 0.4
        } else {
            0.0
        }
    })
}

#[test]
fn triangular_solve_and_condition() {
    let r = upper(6);
    let c = Mat::from_fn(6, 3, |i, j| (i + 2 * j) as f64 * 0.1 - 0.3);
    let (f, first) = HessianFactor::from_stacked(
        StackedQr {
            r: r.clone(),
            c: c.clone(),
        },
        2,
    )
    .unwrap();
    assert_eq!(f.method(), SolveMethod::Cholesky);
    let h = f.reconstruct();
    let b: Vec<f64> = (0..6).map(|i| i as f64 - 2.5).collect();
    let mut x = vec![0.0; 6];
    f.solve_into(&b, &mut x).unwrap();
    let hx = &h * Mat::from_column_slice(6, 1, &x);
    for i in 0..6 {
        assert!((hx[(i, 0)] - b[i]).abs() < 1e-12);
    }
    // first move = first rows (original order) of −(R⁻¹ C) un-reversed
    let full = -r.clone().lu().solve(&c).unwrap();
    for s in 0..2 {
        for cc in 0..3 {
            assert!((first[(s, cc)] - full[(5 - s, cc)]).abs() < 1e-12);
        }
    }
    let eig = nalgebra::SymmetricEigen::new(h).eigenvalues;
    let kappa = eig.max() / eig.min();
    let est = f.condition_estimate();
    assert!(
        est <= kappa * (1.0 + 1e-9) && est >= 0.05 * kappa,
        "{est} vs {kappa}"
    );
}

#[test]
fn singular_falls_back_to_minimum_norm() {
    let mut r = upper(4);
    // make the second column dependent: zero its diagonal and below
    r[(1, 1)] = 0.0;
    let c = Mat::from_fn(4, 2, |i, j| (i + j) as f64 - 1.0);
    let (f, first) = HessianFactor::from_stacked(
        StackedQr {
            r: r.clone(),
            c: c.clone(),
        },
        1,
    )
    .unwrap();
    assert_eq!(f.method(), SolveMethod::MinimumNorm { rank: 3 });
    // minimum-norm LS solution of min ‖R U + C θ‖ via the pseudo-inverse, reversed
    let pinv = r.clone().pseudo_inverse(1e-12).unwrap();
    let full = -(pinv * &c);
    for cc in 0..2 {
        assert!((first[(0, cc)] - full[(3, cc)]).abs() < 1e-12);
    }
    // H⁺ solve gives a solution of H x = b for b in range(H)
    let h = f.reconstruct();
    let want = Mat::from_fn(4, 4, |i, j| {
        let hr = r.transpose() * &r * 2.0;
        hr[(3 - i, 3 - j)]
    });
    assert!((&h - &want).amax() < 1e-12);
}

#[test]
fn cholesky_of_a_formed_hessian() {
    let r = upper(7);
    let h = {
        let hr = r.transpose() * &r * 2.0;
        Mat::from_fn(7, 7, |i, j| hr[(6 - i, 6 - j)])
    };
    let eig = nalgebra::SymmetricEigen::new(h.clone()).eigenvalues;
    let kappa = eig.max() / eig.min();
    let f = HessianFactor::from_hessian(&h, kappa).expect("positive definite, well conditioned");
    assert_eq!(f.condition_estimate(), kappa);
    assert_eq!(f.method(), SolveMethod::Cholesky);
    assert!((f.reconstruct() - &h).amax() <= 1e-13 * h.amax());
    let b: Vec<f64> = (0..7).map(|i| 1.0 - i as f64 * 0.4).collect();
    let mut x = vec![0.0; 7];
    f.solve_into(&b, &mut x).unwrap();
    let want = h
        .clone()
        .lu()
        .solve(&Mat::from_column_slice(7, 1, &b))
        .unwrap();
    for i in 0..7 {
        assert!((x[i] - want[(i, 0)]).abs() <= 1e-12 * want.amax());
    }
    // indefinite and singular matrices are refused whatever the bound says, and so is any
    // matrix whose condition bound is beyond 1e-8/ε ≈ 4.5e7
    let mut indefinite = h.clone();
    indefinite[(3, 3)] = -1.0;
    assert!(HessianFactor::from_hessian(&indefinite, 10.0).is_none());
    assert!(HessianFactor::from_hessian(&Mat::zeros(3, 3), 10.0).is_none());
    assert!(HessianFactor::from_hessian(&h, 1e8).is_none());
    assert!(HessianFactor::from_hessian(&h, f64::NAN).is_none());
    assert!(HessianFactor::from_hessian(&h, 4e7).is_some());
}
