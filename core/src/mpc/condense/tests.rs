//! Unit tests of `condense.rs`.

use super::super::qr::{structured_qr, StackedLs};
use super::*;

#[test]
fn small_products_match_nalgebra() {
    let a = Mat::from_fn(3, 4, |i, j| (i as f64 + 1.0) * 0.3 - j as f64 * 0.7);
    let b = Mat::from_fn(4, 2, |i, j| (i * 2 + j) as f64 - 1.5);
    assert!((mul(&a, &b) - &a * &b).amax() < 1e-14);
    let mut o = Mat::from_element(4, 2, 1.0);
    let c = Mat::from_fn(3, 2, |i, j| (i + j) as f64);
    tr_mul_acc(&mut o, &a, &c);
    assert!((o - (a.transpose() * c).add_scalar(1.0)).amax() < 1e-14);
}

#[test]
fn structured_qr_reproduces_the_normal_matrix() {
    // H = 2 AᵀA must equal the Toeplitz Gram built by the recursion
    let m = 2;
    let psi: Vec<Mat> = (0..4)
        .map(|t| Mat::from_fn(3, m, |i, j| ((t + 1) * (i + 2) + j) as f64 * 0.1 - 0.4))
        .collect();
    let w = Mat::from_row_slice(3, 3, &[2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5]);
    let wn = Mat::identity(3, 3) * 3.0;
    let r = Mat::from_row_slice(2, 2, &[0.2, 0.05, 0.05, 0.1]);
    let h = toeplitz_gram(&psi, &w, &wn, &r);
    let (ws, wns, rs) = (
        check_weight("W", &w, 3).unwrap(),
        check_weight("W_N", &wn, 3).unwrap(),
        check_weight("R", &r, 2).unwrap(),
    );
    let mw: Vec<Mat> = psi.iter().map(|p| &ws.s * p).collect();
    let mwn: Vec<Mat> = psi.iter().map(|p| &wns.s * p).collect();
    let rhs: Vec<Mat> = (0..4).map(|_| Mat::zeros(3, 0)).collect();
    let qr = structured_qr(&StackedLs {
        m,
        markov_w: &mw,
        markov_wn: &mwn,
        rhs: &rhs,
        t_r: &rs.s,
        deadline: crate::deadline::Deadline::none(),
    })
    .expect("no deadline");
    let dim = 8;
    let hr = (qr.r.transpose() * &qr.r) * 2.0;
    // un-reverse
    let back = Mat::from_fn(dim, dim, |i, j| hr[(dim - 1 - i, dim - 1 - j)]);
    assert!(
        (back - &h).amax() < 1e-13 * h.amax(),
        "QR does not factor H"
    );
    for j in 0..dim {
        for i in j + 1..dim {
            assert_eq!(qr.r[(i, j)], 0.0);
        }
    }
}
