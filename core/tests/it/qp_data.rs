//! The solver-neutral QP data of `mpc::qp`: the `Inputs` change of variables against explicit
//! matrices, sparse storage, the KKT residuals, the box polish against brute-force enumeration.

use crate::qp_support;

use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    BoxPolisher, ConstrainedQp, Csc, InputBounds, QpForm, QpVariables, RegulatorWeights,
};
use nalgebra::DVector;
use qp_support::*;

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn inputs_formulation_is_the_exact_change_of_variables() {
    let qp = quadrotor_qp(12, 1e-2);
    let n = qp.ndecision();
    let m = qp.ninputs();
    let map = qp.condensed().input_map();
    let t = map.decision_matrix();
    let s = map.offset_matrix();
    let d = t.clone().try_inverse().unwrap();
    let h = qp.hessian();
    // P_w = Dᵀ H D
    let pw = d.transpose() * h * &d;
    let got = qp.solver_hessian(QpVariables::Inputs);
    assert!((&got - &pw).amax() <= 1e-12 * pw.amax());
    assert_eq!(got, got.transpose());
    assert_eq!(&qp.solver_hessian(QpVariables::Decision), h);
    // q_w = Dᵀ (q − H E₀ u_prev): check on the cost itself, J(U) = J_w(w) + const
    let q: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
    let u_prev = [0.3, -0.4];
    let mut qw = vec![0.0; n];
    qp.solver_linear_into(QpVariables::Inputs, &q, &u_prev, &mut qw);
    let cost = |u: &[f64]| qp.objective(u, &q).unwrap();
    let cost_w = |w: &DVector<f64>| {
        0.5 * w.dot(&(&pw * w)) + w.iter().zip(&qw).map(|(a, b)| a * b).sum::<f64>()
    };
    let mut offset = None;
    for k in 0..3 {
        let du: Vec<f64> = (0..n).map(|i| ((i + 7 * k) as f64 * 0.91).cos()).collect();
        let mut w = vec![0.0; n];
        qp.inputs_into(&du, &u_prev, &mut w).unwrap();
        let wv = DVector::from_column_slice(&w);
        let want =
            t.clone() * DVector::from_column_slice(&du) + &s * DVector::from_column_slice(&u_prev);
        assert!(max_abs_diff(&w, want.as_slice()) < 1e-14);
        let c = cost(&du) - cost_w(&wv);
        if let Some(o) = offset {
            assert!(
                (c - o) / cost(&du).abs().max(1.0) < 1e-10,
                "constant offset: {c} vs {o}"
            );
        }
        offset = Some(c);
        // round trip decision → solver variable → decision
        let mut v = vec![0.0; n];
        qp.solver_from_decision(QpVariables::Inputs, &du, &u_prev, &mut v)
            .unwrap();
        let mut back = vec![0.0; n];
        qp.decision_from_solver(QpVariables::Inputs, &v, &u_prev, &mut back);
        assert!(max_abs_diff(&back, &du) < 1e-13);
        // Tᵀ λ
        let mut tl = vec![0.0; n];
        qp.transpose_constraints_into(&du, &mut tl);
        let want = t.transpose() * DVector::from_column_slice(&du);
        assert!(max_abs_diff(&tl, want.as_slice()) < 1e-13);
    }
    // constraint matrices
    let ci = qp.solver_constraints(QpVariables::Inputs);
    assert_eq!(ci.nnz(), n);
    let cd = qp.solver_constraints(QpVariables::Decision);
    assert_eq!(cd.nnz(), m * 12 * 13 / 2);
    let _ = m;
}

#[test]
fn regulator_formulations_coincide() {
    let model = quadrotor_model();
    let (cm, _) = quadrotor_outputs();
    let q = cm.transpose() * &cm;
    let w = RegulatorWeights {
        q: q.clone(),
        r: Mat::identity(2, 2) * 1e-2,
        p: q,
    };
    let qp = ConstrainedQp::new(model, QpForm::Regulator(w), 8, InputBounds::unit(2)).unwrap();
    assert!(qp.is_box(QpVariables::Decision) && qp.is_box(QpVariables::Inputs));
    assert_eq!(
        qp.solver_hessian(QpVariables::Inputs),
        qp.solver_hessian(QpVariables::Decision)
    );
    let q: Vec<f64> = (0..16).map(|i| i as f64 - 7.0).collect();
    let mut a = vec![0.0; 16];
    qp.solver_linear_into(QpVariables::Inputs, &q, &[0.5, 0.5], &mut a);
    assert_eq!(
        a, q,
        "the regulator's linear term does not depend on u_prev"
    );
    let (mut lo, mut hi) = (vec![0.0; 16], vec![0.0; 16]);
    qp.solver_bounds_into(QpVariables::Decision, &[0.5, 0.5], &mut lo, &mut hi);
    assert!(lo.iter().all(|v| *v == -1.0) && hi.iter().all(|v| *v == 1.0));
}

#[test]
fn csc_round_trip_and_pattern_check() {
    let m = Mat::from_row_slice(3, 3, &[4.0, 1.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.0, 2.0]);
    let c = Csc::from_dense(&m, true);
    assert_eq!(c.colptr, vec![0, 1, 3, 4]);
    assert_eq!(c.rowval, vec![0, 0, 1, 2]);
    assert_eq!(c.nzval, vec![4.0, 1.0, 3.0, 2.0]);
    let mut v = vec![0.0; 4];
    assert!(c.values_from_dense(&(&m * 2.0), &mut v));
    assert_eq!(v, vec![8.0, 2.0, 6.0, 4.0]);
    // a non-zero outside the stored pattern (upper triangle) is refused
    let mut m2 = m.clone();
    m2[(0, 2)] = 1.0;
    assert!(!c.values_from_dense(&m2, &mut v));
    // the lower triangle is not looked at
    let mut m3 = m.clone();
    m3[(2, 0)] = 5.0;
    assert!(c.values_from_dense(&m3, &mut v));
    let full = Csc::from_dense(&m, false);
    assert_eq!(full.nnz(), 5);
    assert!(!full.values_from_dense(&Mat::zeros(2, 2), &mut [0.0; 5]));
}

#[test]
fn input_bounds_clip_and_count() {
    let b = InputBounds::new(vec![-1.0, 0.0], vec![1.0, 0.5]).unwrap();
    let mut u = [1.5, f64::NAN];
    b.clip(&mut u);
    assert_eq!(u, [1.0, 0.0]);
    assert_eq!(b.count_active(&u), 2);
    assert_eq!(b.count_active(&[0.2, 0.25]), 0);
    assert_eq!(b.count_active(&[-1.0 + 1e-7, 0.25]), 1);
    assert_eq!(b.count_active(&[3.0, -2.0]), 2);
    assert!(b.contains(&[1.0, 0.5]) && !b.contains(&[1.0, 0.6]));
    let s = InputBounds::symmetric(2, 0.5).unwrap();
    assert_eq!((s.lower(), s.upper()), (&[-0.5, -0.5][..], &[0.5, 0.5][..]));
}

/// Brute force: every assignment of {lower, free, upper} to each variable, keep the feasible
/// KKT point (the optimum of a strictly convex box QP is the unique one).
fn brute_box(p: &Mat, c: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    let n = c.len();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for code in 0..3usize.pow(n as u32) {
        let mut side = vec![0i8; n];
        let mut k = code;
        for s in side.iter_mut() {
            *s = (k % 3) as i8 - 1;
            k /= 3;
        }
        let mut v = vec![0.0; n];
        let free: Vec<usize> = (0..n).filter(|&i| side[i] == 0).collect();
        for i in 0..n {
            v[i] = match side[i] {
                1 => hi[i],
                -1 => lo[i],
                _ => 0.0,
            };
        }
        if !free.is_empty() {
            let pf = Mat::from_fn(free.len(), free.len(), |a, b| p[(free[a], free[b])]);
            let rhs = DVector::from_fn(free.len(), |a, _| {
                -c[free[a]]
                    - (0..n)
                        .filter(|j| side[*j] != 0)
                        .map(|j| p[(free[a], j)] * v[j])
                        .sum::<f64>()
            });
            let x = pf.lu().solve(&rhs).unwrap();
            for (a, &i) in free.iter().enumerate() {
                v[i] = x[a];
            }
        }
        if (0..n).any(|i| v[i] < lo[i] - 1e-12 || v[i] > hi[i] + 1e-12) {
            continue;
        }
        let vv = DVector::from_column_slice(&v);
        let j = 0.5 * vv.dot(&(p * &vv)) + vv.iter().zip(c).map(|(a, b)| a * b).sum::<f64>();
        if best.as_ref().is_none_or(|(bj, _)| j < *bj) {
            best = Some((j, v));
        }
    }
    best.unwrap().1
}

#[test]
fn box_polish_finds_the_exact_optimum_from_a_rough_guess() {
    let n = 6;
    let g = Mat::from_fn(n, n, |i, j| ((i * 5 + j * 3) % 7) as f64 - 3.0);
    let p = &g * g.transpose() + Mat::identity(n, n) * 0.5;
    let lo = vec![-1.0; n];
    let hi = vec![0.7; n];
    let mut pol = BoxPolisher::new(n);
    for trial in 0..20 {
        let c: Vec<f64> = (0..n)
            .map(|i| 8.0 * ((i * 13 + trial * 7) as f64 * 0.77).sin())
            .collect();
        let want = brute_box(&p, &c, &lo, &hi);
        // a guess from the optimum's bound pattern, then one with two entries flipped to free
        for perturb in [false, true] {
            for (i, s) in pol.side_mut().iter_mut().enumerate() {
                *s = if want[i] >= hi[i] - 1e-12 {
                    1
                } else if want[i] <= lo[i] + 1e-12 {
                    -1
                } else {
                    0
                };
                if perturb && i < 2 {
                    *s = 0;
                }
            }
            if pol.polish(&p, &c, &lo, &hi) {
                assert!(
                    max_abs_diff(pol.solution(), &want) < 1e-10,
                    "trial {trial}: {:?} vs {want:?}",
                    pol.solution()
                );
                // multipliers: λ = −(P v + c) on the active set, sign-correct
                let g = &p * DVector::from_column_slice(pol.solution());
                for i in 0..n {
                    let lam = pol.multipliers()[i];
                    if pol.solution()[i] > lo[i] && pol.solution()[i] < hi[i] {
                        assert_eq!(lam, 0.0);
                    } else {
                        assert!((lam + g[i] + c[i]).abs() < 1e-9);
                    }
                }
            } else {
                assert!(perturb, "trial {trial}: the exact active set must polish");
            }
        }
    }
}

#[test]
fn kkt_residuals_detect_a_non_optimal_answer() {
    let qp = quadrotor_qp(10, 1e-3);
    let n = qp.ndecision();
    let q: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
    let mut u = vec![0.0; n];
    qp.unconstrained_into(&q, &mut u).unwrap();
    let zero = vec![0.0; n];
    // the unconstrained optimum is stationary; its bound violation (if any) is reported
    let r = qp.kkt_residuals(&u, &q, &[0.0, 0.0], &zero).unwrap();
    assert!(r.stationarity < 1e-10, "{r:?}");
    // a perturbed point is not
    let mut up = u.clone();
    up[3] += 1e-2;
    let r = qp.kkt_residuals(&up, &q, &[0.0, 0.0], &zero).unwrap();
    assert!(r.stationarity > 1e-6);
    // a decision outside the bounds is not primal feasible
    let far = vec![0.5; n];
    let r = qp.kkt_residuals(&far, &q, &[0.0, 0.0], &zero).unwrap();
    assert!(r.primal > 1.0);
    assert!(qp.kkt_residuals(&far[..3], &q, &[0.0, 0.0], &zero).is_err());
}
