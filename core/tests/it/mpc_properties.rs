//! Properties of the MPC layer checked against independent computations done here: the Riccati
//! difference equation iterated to convergence (LQR equivalence), a direct simulation of the
//! paper's costs, closed-loop offset-free tracking, and input validation.

use crate::common;

use common::{load, rel_diff, FixMat};
use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    expand_reference, expand_reference_into, MpcError, PredictionModel, RegulatorQp,
    RegulatorWeights, SolveMethod, TrackingQp, TrackingWeights,
};
use nalgebra::{DVector, SymmetricEigen};
use serde::Deserialize;
use std::time::Instant;

/// Small deterministic generator (xorshift64*), uniform in (−1, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
        (v >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn mat(&mut self, r: usize, c: usize) -> Mat {
        Mat::from_fn(r, c, |_, _| self.next())
    }
    fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.next()).collect()
    }
    fn spd(&mut self, n: usize) -> Mat {
        let g = self.mat(n, n);
        &g * g.transpose() / n as f64 + Mat::identity(n, n) * 0.1
    }
}

fn spectral_radius(a: &Mat) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// A random discrete `A` scaled to spectral radius `rad`.
fn scaled(rng: &mut Rng, n: usize, rad: f64) -> Mat {
    let a = rng.mat(n, n);
    let s = spectral_radius(&a);
    a * (rad / s)
}

/// Stabilising DARE solution by iterating the Riccati difference equation from `P = Q`, and the
/// LQR gain `K = (R + BᵀPB)⁻¹ BᵀPA` (`u = −K x`).
fn dare_by_iteration(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> (Mat, Mat) {
    let mut p = q.clone();
    for it in 0..200_000 {
        let s = r + b.transpose() * &p * b;
        let bpa = b.transpose() * &p * a;
        let k = s.clone().cholesky().expect("R + BᵀPB > 0").solve(&bpa);
        let mut next = q + a.transpose() * &p * a - a.transpose() * &p * b * &k;
        next = (&next + next.transpose()) * 0.5;
        let change = (&next - &p).norm() / next.norm();
        p = next;
        if change < 1e-15 && it > 10 {
            let s = r + b.transpose() * &p * b;
            let k = s.cholesky().unwrap().solve(&(b.transpose() * &p * a));
            return (p, k);
        }
    }
    panic!("Riccati iteration did not converge");
}

#[derive(Deserialize)]
struct LqrCase {
    name: String,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    r: FixMat,
    p: FixMat,
}

#[derive(Deserialize)]
struct ModelCase {
    name: String,
    a_nk: FixMat,
    b_nk: FixMat,
    x_k: FixMat,
    a_dk: FixMat,
    c_meas: FixMat,
    c_control: FixMat,
}

#[derive(Deserialize)]
struct Fixture {
    lqr: Vec<LqrCase>,
    brute: Vec<ModelCase>,
}

fn quadrotor_model() -> PredictionModel {
    let fx: Fixture = load("mpc.json");
    let c = fx.brute.iter().find(|c| c.name == "quadrotor_trk").unwrap();
    PredictionModel::new(
        c.a_nk.mat(),
        c.b_nk.mat(),
        c.x_k.mat(),
        c.a_dk.mat(),
        c.c_meas.mat(),
        c.c_control.mat(),
    )
    .unwrap()
}

/// docs/method.md §4: the x_n part of the regulator's first-move gain equals the LQR gain for every
/// N ≥ 1 when P is the DARE solution (reference: the Riccati difference equation iterated here).
#[test]
fn regulator_x_n_gain_equals_lqr_gain_from_riccati_iteration() {
    let fx: Fixture = load("mpc.json");
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut cases: Vec<(String, Mat, Mat, Mat, Mat)> = fx
        .lqr
        .iter()
        .map(|c| {
            let cm = c.c.mat();
            (c.name.clone(), c.a.mat(), c.b.mat(), cm.clone(), c.r.mat())
        })
        .collect();
    for (i, (n, m, l, rad)) in [
        (2, 1, 1, 1.05),
        (4, 2, 2, 0.9),
        (6, 2, 3, 1.2),
        (8, 3, 2, 0.99),
    ]
    .into_iter()
    .enumerate()
    {
        let a = scaled(&mut rng, n, rad);
        cases.push((
            format!("random_{i}"),
            a,
            rng.mat(n, m),
            rng.mat(l, n),
            rng.spd(m) * 0.05,
        ));
    }
    let mut worst: f64 = 0.0;
    let mut worst_p: f64 = 0.0;
    for (name, a, b, c, r) in &cases {
        let (n, m) = b.shape();
        let q = c.transpose() * c;
        let (p, k) = dare_by_iteration(a, b, &q, r);
        if let Some(fc) = fx.lqr.iter().find(|f| &f.name == name) {
            let e = rel_diff(&p, &fc.p.mat());
            worst_p = worst_p.max(e);
            assert!(e < 1e-9, "{name}: P from iteration vs scipy {e:e}");
        }
        let nd = 2;
        let model = PredictionModel::new(
            a.clone(),
            b.clone(),
            rng.mat(n, nd),
            Mat::identity(nd, nd) * 0.9 + rng.mat(nd, nd) * 0.05,
            c.clone(),
            c.clone(),
        )
        .unwrap();
        let rho_w = RegulatorWeights {
            q: q.clone(),
            r: r.clone(),
            p: p.clone(),
        };
        for horizon in [1, 5, 50] {
            let qp = RegulatorQp::new(&model, &rho_w, horizon).unwrap();
            let gx = qp.gains().g_x().columns(0, n).into_owned();
            let err = rel_diff(&gx, &(-&k));
            worst = worst.max(err);
            assert!(err < 1e-8, "{name} N={horizon}: {err:e}");
            assert_eq!(qp.gains().g_x().shape(), (m, n + nd));
        }
    }
    println!(
        "LQR equivalence (Riccati iteration): worst gain rel err {worst:e}, P vs scipy {worst_p:e}"
    );
}

/// Simulate the augmented model from `x` with inputs `u(0..N−1)`; returns `x(0..N)`.
fn simulate(model: &PredictionModel, x0: &[f64], u: &[Vec<f64>]) -> Vec<DVector<f64>> {
    let a = model.augmented_a();
    let b = model.augmented_b();
    let mut xs = vec![DVector::from_column_slice(x0)];
    for ui in u {
        let next = &a * xs.last().unwrap() + &b * DVector::from_column_slice(ui);
        xs.push(next);
    }
    xs
}

fn quad(w: &Mat, v: &DVector<f64>) -> f64 {
    (v.transpose() * w * v)[(0, 0)]
}

/// The paper's regulator cost (eq. 5) evaluated by simulation.
fn regulator_cost(model: &PredictionModel, w: &RegulatorWeights, x0: &[f64], u: &[f64]) -> f64 {
    let m = model.ninputs();
    let nn = model.n_nominal();
    let us: Vec<Vec<f64>> = u.chunks(m).map(|c| c.to_vec()).collect();
    let xs = simulate(model, x0, &us);
    let n_h = us.len();
    let mut j = 0.0;
    for i in 0..n_h {
        let xn = xs[i].rows(0, nn).into_owned();
        j += quad(&w.q, &xn) + quad(&w.r, &DVector::from_column_slice(&us[i]));
    }
    j + quad(&w.p, &xs[n_h].rows(0, nn).into_owned())
}

/// The paper's tracking cost (eq. 15) evaluated by simulation.
fn tracking_cost(
    model: &PredictionModel,
    w: &TrackingWeights,
    x0: &[f64],
    u_prev: &[f64],
    r: &[f64],
    du: &[f64],
) -> f64 {
    let m = model.ninputs();
    let nn = model.n_nominal();
    let p = model.n_controlled();
    let mut u = u_prev.to_vec();
    let mut us = Vec::new();
    let mut j = 0.0;
    for d in du.chunks(m) {
        u.iter_mut().zip(d).for_each(|(a, b)| *a += b);
        us.push(u.clone());
        j += quad(&w.r, &DVector::from_column_slice(d));
    }
    let xs = simulate(model, x0, &us);
    let n_h = us.len();
    for i in 1..=n_h {
        let z = model.c_control() * xs[i].rows(0, nn);
        let e = z - DVector::from_column_slice(&r[(i - 1) * p..i * p]);
        j += quad(if i == n_h { &w.p_z } else { &w.q_z }, &e);
    }
    j
}

/// `½UᵀHU + qᵀU` differs from the simulated paper cost only by a constant (checked on differences).
#[test]
fn condensed_cost_matches_simulated_cost() {
    let mut rng = Rng(12345);
    let mut worst: f64 = 0.0;
    for (nn, nd, m, p, n_h) in [
        (3, 2, 2, 2, 7),
        (5, 0, 1, 1, 4),
        (4, 3, 3, 2, 1),
        (6, 6, 2, 2, 12),
    ] {
        let model = PredictionModel::new(
            scaled(&mut rng, nn, 1.1),
            rng.mat(nn, m),
            rng.mat(nn, nd),
            scaled(&mut rng, nd.max(1), 1.0)
                .view((0, 0), (nd, nd))
                .into_owned(),
            rng.mat(2, nn),
            rng.mat(p, nn),
        )
        .unwrap();
        let x = rng.vec(nn + nd);
        // regulator
        let w = RegulatorWeights {
            q: rng.spd(nn),
            r: rng.spd(m),
            p: rng.spd(nn),
        };
        let qp = RegulatorQp::new(&model, &w, n_h).unwrap();
        let mut q = vec![0.0; n_h * m];
        qp.linear_term_into(&x, &mut q).unwrap();
        let (u1, u2) = (rng.vec(n_h * m), rng.vec(n_h * m));
        let d_sim = regulator_cost(&model, &w, &x, &u1) - regulator_cost(&model, &w, &x, &u2);
        let d_qp = qp.objective(&u1, &q).unwrap() - qp.objective(&u2, &q).unwrap();
        let e = (d_sim - d_qp).abs() / d_sim.abs().max(1.0);
        worst = worst.max(e);
        assert!(e < 1e-11, "regulator cost {d_sim} vs {d_qp}");
        // the optimum beats random perturbations
        let mut ustar = vec![0.0; n_h * m];
        qp.solution_into(&q, &mut ustar).unwrap();
        let jstar = regulator_cost(&model, &w, &x, &ustar);
        for _ in 0..5 {
            let pert: Vec<f64> = ustar.iter().map(|v| v + 1e-3 * rng.next()).collect();
            assert!(regulator_cost(&model, &w, &x, &pert) > jstar);
        }
        // tracking
        let wt = TrackingWeights {
            q_z: rng.spd(p),
            p_z: rng.spd(p),
            r: rng.spd(m),
        };
        let tq = TrackingQp::new(&model, &wt, n_h).unwrap();
        let up = rng.vec(m);
        let rp = rng.vec(n_h * p);
        let mut q = vec![0.0; n_h * m];
        tq.linear_term_into(&x, &up, &rp, &mut q).unwrap();
        let d_sim = tracking_cost(&model, &wt, &x, &up, &rp, &u1)
            - tracking_cost(&model, &wt, &x, &up, &rp, &u2);
        let d_qp = tq.objective(&u1, &q).unwrap() - tq.objective(&u2, &q).unwrap();
        let e = (d_sim - d_qp).abs() / d_sim.abs().max(1.0);
        worst = worst.max(e);
        assert!(e < 1e-11, "tracking cost {d_sim} vs {d_qp}");
        let mut dstar = vec![0.0; n_h * m];
        tq.solution_into(&q, &mut dstar).unwrap();
        let jstar = tracking_cost(&model, &wt, &x, &up, &rp, &dstar);
        for _ in 0..5 {
            let pert: Vec<f64> = dstar.iter().map(|v| v + 1e-3 * rng.next()).collect();
            assert!(tracking_cost(&model, &wt, &x, &up, &rp, &pert) > jstar);
        }
        // first move from the gains equals the first block of the full solution
        let mut first = vec![0.0; m];
        tq.first_move_into(&x, &up, &rp, &mut first).unwrap();
        for k in 0..m {
            assert!((first[k] - dstar[k]).abs() <= 1e-10 * (1.0 + dstar[k].abs()));
        }
        // input map reproduces u(i) = u_prev + Σ Δu
        let mut u_seq = vec![0.0; n_h * m];
        tq.input_map().apply(&dstar, &up, &mut u_seq).unwrap();
        let t = tq.input_map().decision_matrix();
        let s = tq.input_map().offset_matrix();
        let want = &t * DVector::from_column_slice(&dstar) + &s * DVector::from_column_slice(&up);
        for k in 0..n_h * m {
            assert!((u_seq[k] - want[k]).abs() < 1e-12);
        }
    }
    println!("condensed vs simulated cost differences: worst rel err {worst:e}");
}

/// H is exactly symmetric and its eigenvalues are ≥ 2ρ (H = 2(ΘᵀW̄Θ + ρI)) for ρ > 0.
#[test]
fn hessian_symmetric_positive_definite() {
    let model = quadrotor_model();
    let (nn, m) = (model.n_nominal(), model.ninputs());
    let (p_dare, _) = dare_by_iteration(
        model.a_nk(),
        model.b_nk(),
        &(model.c_meas().transpose() * model.c_meas()),
        &(Mat::identity(m, m) * 1e-3),
    );
    let mut worst_min: f64 = f64::INFINITY;
    let mut worst_fac: f64 = 0.0;
    for rho in [1e-6, 1e-3, 1.0, 100.0] {
        for horizon in [1, 10, 50] {
            let tq = TrackingQp::new(&model, &TrackingWeights::paper(2, m, rho).unwrap(), horizon)
                .unwrap();
            let w = RegulatorWeights::paper(&model, rho, p_dare.clone()).unwrap();
            let rq = RegulatorQp::new(&model, &w, horizon).unwrap();
            for h in [tq.hessian(), rq.hessian()] {
                assert_eq!(h, &h.transpose(), "H must be exactly symmetric");
                let eig = SymmetricEigen::new(h.clone()).eigenvalues;
                let ratio = eig.min() / (2.0 * rho);
                worst_min = worst_min.min(ratio);
                assert!(
                    ratio >= 1.0 - 1e-6,
                    "rho={rho} N={horizon}: λ_min/2ρ = {ratio}"
                );
            }
            assert_eq!(tq.solve_method(), SolveMethod::Cholesky);
            assert_eq!(rq.solve_method(), SolveMethod::Cholesky);
            for (f, h) in [(tq.factor(), tq.hessian()), (rq.factor(), rq.hessian())] {
                let e = rel_diff(&f.reconstruct(), h);
                worst_fac = worst_fac.max(e);
                assert!(e < 1e-12, "factor does not reproduce H: {e:e}");
                assert!(f.condition_estimate() >= 1.0);
            }
            let _ = nn;
        }
    }
    println!("min over cases of λ_min(H)/(2ρ): {worst_min}; factor vs H rel err {worst_fac:e}");
}

/// Closed loop with the exact model and the true state: a held reference is tracked with zero
/// steady-state error despite a constant disturbance (quadrotor with input-disturbance states, and
/// a single-input mass–spring–damper with an output-side disturbance).
#[test]
fn tracking_closed_loop_is_offset_free_with_disturbance() {
    let quad = quadrotor_model();
    let fx: Fixture = load("mpc.json");
    let msd = fx
        .lqr
        .iter()
        .find(|c| c.name == "mass_spring_damper")
        .unwrap();
    let (a, b) = (msd.a.mat(), msd.b.mat());
    let c = msd.c.mat();
    // disturbance: a constant acting on the second state plus a decaying one
    let msd_model = PredictionModel::new(
        a,
        b,
        Mat::from_row_slice(2, 2, &[0.0, 0.05, 0.1, 0.0]),
        Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.8]),
        c.clone(),
        c,
    )
    .unwrap();
    let cases = [
        (quad, 50, 1e-3, vec![0.03, -0.03], vec![1.0, -0.5], 800),
        (msd_model, 20, 1e-2, vec![0.7, 1.0], vec![0.4], 2000),
    ];
    for (model, horizon, rho, d0, r, steps) in cases {
        let (nn, nd, m, p) = (
            model.n_nominal(),
            model.n_disturbance(),
            model.ninputs(),
            model.n_controlled(),
        );
        let qp =
            TrackingQp::new(&model, &TrackingWeights::paper(p, m, rho).unwrap(), horizon).unwrap();
        let a = model.augmented_a();
        let b = model.augmented_b();
        let mut x = DVector::zeros(nn + nd);
        x.rows_mut(nn, nd).copy_from_slice(&d0);
        let mut u_prev = vec![0.0; m];
        let mut u = vec![0.0; m];
        let mut preview = vec![0.0; horizon * p];
        expand_reference_into(&r, &mut preview).unwrap();
        assert_eq!(preview, expand_reference(&r, horizon));
        let mut du_held = vec![0.0; m];
        let mut du_prev = vec![0.0; m];
        for _ in 0..steps {
            qp.next_input_into(x.as_slice(), &u_prev, &preview, &mut u)
                .unwrap();
            // the held-reference path gives the same move
            qp.gains()
                .apply_held(x.as_slice(), &u_prev, &r, &mut du_held)
                .unwrap();
            qp.first_move_into(x.as_slice(), &u_prev, &preview, &mut du_prev)
                .unwrap();
            // rounding scale of the products: Σ|G||v| over the terms
            let g = qp.gains();
            let scale = (g.g_x().abs() * x.abs()).sum()
                + (g.g_r().abs() * DVector::from_column_slice(&preview).abs()).sum()
                + (g.g_u().abs() * DVector::from_column_slice(&u_prev).abs()).sum();
            for k in 0..m {
                assert!((du_held[k] - du_prev[k]).abs() <= 1e-13 * (1.0 + scale));
                assert!((u[k] - u_prev[k] - du_prev[k]).abs() <= 1e-15 * (1.0 + u[k].abs()));
            }
            x = &a * &x + &b * DVector::from_column_slice(&u);
            u_prev.copy_from_slice(&u);
        }
        let z = model.c_control() * x.rows(0, nn);
        let err = (0..p).map(|i| (z[i] - r[i]).abs()).fold(0.0, f64::max);
        let last_du = du_prev.iter().map(|v| v.abs()).fold(0.0, f64::max);
        println!(
            "closed loop n_n={nn} n_d={nd}: |z − r|_max = {err:e} after {steps} steps, |Δu| = {last_du:e}"
        );
        assert!(err < 1e-9, "steady-state error {err:e}");
        assert!(last_du < 1e-9);

        // the same loop with the controller blind to the disturbance states keeps an offset:
        // the x_d part of the gain is what removes it
        let mut x = DVector::zeros(nn + nd);
        x.rows_mut(nn, nd).copy_from_slice(&d0);
        let mut u_prev = vec![0.0; m];
        for _ in 0..steps {
            let mut seen = x.clone();
            seen.rows_mut(nn, nd).fill(0.0);
            qp.next_input_into(seen.as_slice(), &u_prev, &preview, &mut u)
                .unwrap();
            x = &a * &x + &b * DVector::from_column_slice(&u);
            u_prev.copy_from_slice(&u);
        }
        let z = model.c_control() * x.rows(0, nn);
        let blind = (0..p).map(|i| (z[i] - r[i]).abs()).fold(0.0, f64::max);
        println!("  same loop blind to x_d: |z − r|_max = {blind:e}");
        assert!(
            blind > 1e-4,
            "disturbance has no visible effect ({blind:e}): weak test"
        );
    }
}

/// Rank-deficient cost (ρ = 0 and the last move invisible) falls back to the minimum-norm solve.
#[test]
fn zero_rho_falls_back_to_minimum_norm() {
    // double integrator (Euler), C_control B_nk = 0 exactly, so with ρ = 0 Δu(N−1) does not enter
    // e_z(N): H is singular; an integrating input disturbance as x_d.
    let ts = 0.1;
    let model = PredictionModel::new(
        Mat::from_row_slice(2, 2, &[1.0, ts, 0.0, 1.0]),
        Mat::from_row_slice(2, 1, &[0.0, ts]),
        Mat::from_row_slice(2, 1, &[0.0, ts]),
        Mat::identity(1, 1),
        Mat::from_row_slice(1, 2, &[1.0, 0.0]),
        Mat::from_row_slice(1, 2, &[1.0, 0.0]),
    )
    .unwrap();
    assert_eq!((model.c_control() * model.b_nk()).amax(), 0.0);
    let n_h = 10;
    let qp = TrackingQp::new(&model, &TrackingWeights::paper(1, 1, 0.0).unwrap(), n_h).unwrap();
    assert_eq!(
        qp.solve_method(),
        SolveMethod::MinimumNorm { rank: n_h - 1 }
    );
    assert_eq!(qp.gains().method(), qp.solve_method());
    let x = [0.3, -0.2, 0.05];
    let mut q = vec![0.0; n_h];
    qp.linear_term_held_into(&x, &[0.1], &[1.0], &mut q)
        .unwrap();
    let mut sol = vec![0.0; n_h];
    qp.solution_into(&q, &mut sol).unwrap();
    // stationarity H U* + q = 0 holds (q is in the range of H by construction) …
    let hu = qp.hessian() * DVector::from_column_slice(&sol) + DVector::from_column_slice(&q);
    let qn = DVector::from_column_slice(&q).amax();
    assert!(hu.amax() < 1e-9 * qn, "{}", hu.amax());
    // … with the invisible last move set to zero (minimum norm)
    assert!(sol[n_h - 1].abs() < 1e-12, "{}", sol[n_h - 1]);
    // and the first move from the gains agrees with the full minimum-norm solution
    let mut first = [0.0];
    qp.gains()
        .apply_held(&x, &[0.1], &[1.0], &mut first)
        .unwrap();
    assert!((first[0] - sol[0]).abs() < 1e-9 * (1.0 + sol[0].abs()));
}

/// Fewer least-squares rows than unknowns (R = 0, rank-one Q and P, two inputs): still a valid
/// minimum-norm minimiser, for the regulator form.
#[test]
fn regulator_with_fewer_rows_than_unknowns() {
    let c = Mat::from_row_slice(1, 3, &[1.0, 0.5, 0.0]);
    let model = PredictionModel::nominal(
        Mat::from_row_slice(3, 3, &[0.9, 0.2, 0.0, 0.0, 0.8, 0.1, 0.0, 0.0, 1.05]),
        Mat::from_row_slice(3, 2, &[0.0, 1.0, 1.0, 0.0, 0.5, 0.5]),
        c.clone(),
        c.clone(),
    )
    .unwrap();
    let w = RegulatorWeights::from_output(&c, 2, 0.0, c.transpose() * &c).unwrap();
    let n_h = 6;
    let qp = RegulatorQp::new(&model, &w, n_h).unwrap();
    match qp.solve_method() {
        SolveMethod::MinimumNorm { rank } => assert!(rank <= n_h, "rank {rank}"),
        other => panic!("expected minimum norm, got {other:?}"),
    }
    let x = [1.0, -0.5, 0.25];
    let mut q = vec![0.0; 2 * n_h];
    qp.linear_term_into(&x, &mut q).unwrap();
    let mut sol = vec![0.0; 2 * n_h];
    qp.solution_into(&q, &mut sol).unwrap();
    let g = qp.hessian() * DVector::from_column_slice(&sol) + DVector::from_column_slice(&q);
    assert!(g.amax() < 1e-10 * DVector::from_column_slice(&q).amax());
    let mut first = [0.0; 2];
    qp.first_move_into(&x, &mut first).unwrap();
    for k in 0..2 {
        assert!((first[k] - sol[k]).abs() < 1e-9 * (1.0 + sol[k].abs()));
    }
    assert!(rel_diff(&qp.factor().reconstruct(), qp.hessian()) < 1e-12);
}

#[test]
fn invalid_inputs_are_errors() {
    let model = quadrotor_model();
    let m = model.ninputs();
    let w = TrackingWeights::paper(2, m, 1e-3).unwrap();
    assert_eq!(
        TrackingQp::new(&model, &w, 0).unwrap_err(),
        MpcError::Horizon(0)
    );
    let mut bad = w.clone();
    bad.q_z[(0, 1)] = 0.5;
    assert!(matches!(
        TrackingQp::new(&model, &bad, 5),
        Err(MpcError::NotSymmetric { .. })
    ));
    let mut bad = w.clone();
    bad.p_z[(1, 1)] = -1.0;
    assert!(matches!(
        TrackingQp::new(&model, &bad, 5),
        Err(MpcError::NotPositiveSemidefinite { .. })
    ));
    let mut bad = w.clone();
    bad.r[(0, 0)] = f64::NAN;
    assert!(matches!(
        TrackingQp::new(&model, &bad, 5),
        Err(MpcError::NonFinite { .. })
    ));
    assert!(matches!(
        TrackingWeights::paper(2, m, -1.0),
        Err(MpcError::NotPositiveSemidefinite { .. })
    ));
    assert!(matches!(
        TrackingWeights::paper(2, m, f64::INFINITY),
        Err(MpcError::NonFinite { .. })
    ));
    let mut bad = w.clone();
    bad.q_z = Mat::identity(3, 3);
    assert!(matches!(
        TrackingQp::new(&model, &bad, 5),
        Err(MpcError::Shape { .. })
    ));
    let rw = RegulatorWeights::paper(&model, 1e-3, Mat::identity(5, 5)).unwrap();
    assert!(matches!(
        RegulatorQp::new(&model, &rw, 5),
        Err(MpcError::Shape { .. })
    ));

    let qp = TrackingQp::new(&model, &w, 5).unwrap();
    let n = qp.nstates();
    let x = vec![0.0; n];
    let mut out = vec![0.0; m];
    let rp = vec![0.0; qp.preview_len()];
    let mut xn = x.clone();
    xn[3] = f64::NAN;
    assert_eq!(
        qp.first_move_into(&xn, &[0.0, 0.0], &rp, &mut out),
        Err(MpcError::NonFiniteInput { what: "x" })
    );
    assert!(matches!(
        qp.first_move_into(&x[1..], &[0.0, 0.0], &rp, &mut out),
        Err(MpcError::Length { what: "x", .. })
    ));
    assert!(matches!(
        qp.first_move_into(&x, &[0.0], &rp, &mut out),
        Err(MpcError::Length { what: "u_prev", .. })
    ));
    assert!(matches!(
        qp.first_move_into(&x, &[0.0, 0.0], &rp[1..], &mut out),
        Err(MpcError::Length { .. })
    ));
    assert!(matches!(
        qp.first_move_into(&x, &[0.0, f64::INFINITY], &rp, &mut out),
        Err(MpcError::NonFiniteInput { what: "u_prev" })
    ));
    assert!(matches!(
        qp.first_move_into(&x, &[0.0, 0.0], &rp, &mut out[..1]),
        Err(MpcError::Length { what: "out", .. })
    ));
    assert!(expand_reference_into(&[1.0, 2.0], &mut [0.0; 5]).is_err());
}

#[test]
fn serde_round_trip() {
    let model = quadrotor_model();
    let qp = TrackingQp::new(&model, &TrackingWeights::paper(2, 2, 1e-3).unwrap(), 8).unwrap();
    let back: TrackingQp = serde_json::from_str(&serde_json::to_string(&qp).unwrap()).unwrap();
    // serde_json parses floats to within an ulp or so (no `float_roundtrip` feature)
    assert_eq!(back.horizon(), qp.horizon());
    assert_eq!(back.solve_method(), qp.solve_method());
    assert_eq!(back.input_map(), qp.input_map());
    for (a, b) in [
        (back.hessian(), qp.hessian()),
        (back.f_x(), qp.f_x()),
        (back.f_r(), qp.f_r()),
        (back.gains().g_x(), qp.gains().g_x()),
        (back.gains().g_r(), qp.gains().g_r()),
        (&back.factor().reconstruct(), &qp.factor().reconstruct()),
    ] {
        assert!(rel_diff(a, b) < 1e-15);
    }
    let back: PredictionModel =
        serde_json::from_str(&serde_json::to_string(&model).unwrap()).unwrap();
    assert!(rel_diff(back.a_nk(), model.a_nk()) < 1e-15);
    assert!(rel_diff(back.x_k(), model.x_k()) < 1e-15);
}

fn best_of<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    best
}

/// Rough build/apply timings (printed; real benchmarks come later). Asserts only a loose bound.
#[test]
fn rough_timings() {
    let quad = quadrotor_model();
    let mut rng = Rng(777);
    // the quadrotor-sized case of the brief: n_n = 6, n_d = 6, m = 2, N = 50
    let model = PredictionModel::new(
        quad.a_nk().clone(),
        quad.b_nk().clone(),
        rng.mat(6, 6) * 0.05,
        Mat::identity(6, 6) * 0.98,
        quad.c_meas().clone(),
        quad.c_control().clone(),
    )
    .unwrap();
    let (p_dare, _) = dare_by_iteration(
        model.a_nk(),
        model.b_nk(),
        &(model.c_meas().transpose() * model.c_meas()),
        &(Mat::identity(2, 2) * 1e-3),
    );
    let tw = TrackingWeights::paper(2, 2, 1e-3).unwrap();
    let rw = RegulatorWeights::paper(&model, 1e-3, p_dare).unwrap();
    let t_trk = best_of(20, || {
        std::hint::black_box(TrackingQp::new(&model, &tw, 50).unwrap());
    });
    let t_reg = best_of(20, || {
        std::hint::black_box(RegulatorQp::new(&model, &rw, 50).unwrap());
    });
    let qp = TrackingQp::new(&model, &tw, 50).unwrap();
    let x = rng.vec(12);
    let up = [0.1, -0.1];
    let rp = rng.vec(100);
    let mut out = [0.0; 2];
    let reps = 100_000;
    let t0 = Instant::now();
    for _ in 0..reps {
        qp.gains()
            .apply(std::hint::black_box(&x), &up, &rp, &mut out)
            .unwrap();
        std::hint::black_box(&out);
    }
    let t_apply = t0.elapsed().as_secs_f64() / reps as f64;

    // a larger case for information: n_n = 30, n_d = 30, m = 2, N = 200
    let big = PredictionModel::new(
        scaled(&mut rng, 30, 0.99),
        rng.mat(30, 2),
        rng.mat(30, 30) * 0.1,
        Mat::identity(30, 30) * 0.99,
        rng.mat(4, 30),
        rng.mat(2, 30),
    )
    .unwrap();
    let btw = TrackingWeights::paper(2, 2, 1e-2).unwrap();
    let t_big = best_of(2, || {
        std::hint::black_box(TrackingQp::new(&big, &btw, 200).unwrap());
    });
    println!(
        "timings (test profile, opt-level 2): tracking build n=6+6 m=2 N=50: {:.1} µs, regulator \
         build: {:.1} µs, gains apply: {:.0} ns, tracking build n=30+30 N=200: {:.1} ms",
        t_trk * 1e6,
        t_reg * 1e6,
        t_apply * 1e9,
        t_big * 1e3
    );
    assert!(t_trk < 0.05 && t_reg < 0.05, "build unexpectedly slow");
}
