//! The true-plant simulator: exact per-sample integration (against the analytic solution and a
//! fine-step RK4), the static input nonlinearity, saturation, disturbance and seeded noise.

use ltrmpc::lti::Mat;
use ltrmpc::sim::{quadrotor_truth, SimError, Simulator, TruePlant};
use ltrmpc::tuning::GainTable;

fn scalar_plant(a: f64, b: f64) -> TruePlant {
    TruePlant {
        a: Mat::from_element(1, 1, a),
        b: Mat::from_element(1, 1, b),
        coupling: Mat::zeros(1, 1),
        c_meas: Mat::identity(1, 1),
        c_control: Mat::identity(1, 1),
        input_gain: vec![],
        gain_factor: vec![1.0],
        disturbance: vec![0.0],
        lower: vec![-10.0],
        upper: vec![10.0],
        noise_std: vec![0.0],
        seed: 7,
        x0: vec![1.0],
    }
}

#[test]
fn first_order_plant_matches_the_analytic_solution() {
    // ẋ = a x + b (u + d): x(t) = e^{at} x0 + (e^{at} − 1)/a · b (u + d)
    let (a, b, ts) = (-2.0, 3.0, 0.1);
    let mut p = scalar_plant(a, b);
    p.disturbance = vec![0.25];
    let mut sim = Simulator::new(&p, ts).unwrap();
    let mut x = 1.0_f64;
    let mut worst = 0.0_f64;
    for k in 0..50 {
        let u = (k as f64 * 0.3).sin();
        sim.advance(&[u]).unwrap();
        let e = (a * ts).exp();
        x = e * x + (e - 1.0) / a * b * (u + 0.25);
        worst = worst.max((sim.state()[0] - x).abs());
    }
    println!("first order: worst |x − analytic| = {worst:.2e}");
    assert!(worst <= 1e-12);
}

/// The applied plant input, written independently of the library: clip, interpolate the table,
/// scale, add the disturbance.
fn expected_w(p: &TruePlant, u: &[f64]) -> Vec<f64> {
    (0..u.len())
        .map(|i| {
            let ua = u[i].max(p.lower[i]).min(p.upper[i]);
            let t = &p.input_gain[i];
            let x = ua.abs();
            let mut k = *t.relative_gain.last().unwrap();
            for s in 1..t.abs_input.len() {
                if x <= t.abs_input[s] {
                    let f = (x - t.abs_input[s - 1]) / (t.abs_input[s] - t.abs_input[s - 1]);
                    k = t.relative_gain[s - 1] + f * (t.relative_gain[s] - t.relative_gain[s - 1]);
                    break;
                }
            }
            p.gain_factor[i] * k / t.relative_gain[0] * ua + p.disturbance[i]
        })
        .collect()
}

fn rk4(a: &Mat, b: &Mat, x: &[f64], w: &[f64], ts: f64, sub: usize) -> Vec<f64> {
    let h = ts / sub as f64;
    let wv = nalgebra::DVector::from_column_slice(w);
    let f = |x: &nalgebra::DVector<f64>| a * x + b * &wv;
    let mut x = nalgebra::DVector::from_column_slice(x);
    for _ in 0..sub {
        let k1 = f(&x);
        let k2 = f(&(&x + &k1 * (h / 2.0)));
        let k3 = f(&(&x + &k2 * (h / 2.0)));
        let k4 = f(&(&x + &k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x.iter().copied().collect()
}

#[test]
fn quadrotor_truth_matches_a_fine_step_rk4_with_the_nonlinearity_and_saturation() {
    let mut p = quadrotor_truth();
    p.noise_std = vec![0.0; 4];
    p.x0 = vec![0.1, -0.2, 0.3, -0.1, 0.05, 0.0];
    let ts = 0.06;
    let mut sim = Simulator::new(&p, ts).unwrap();
    let b = &p.b + &p.coupling;
    let mut x = p.x0.clone();
    let mut worst = 0.0_f64;
    for k in 0..120 {
        // commands beyond the ±1 bounds part of the time
        let u = [
            1.6 * (0.11 * k as f64).sin(),
            -1.3 * (0.07 * k as f64).cos(),
        ];
        let ua = sim.advance(&u).unwrap();
        assert!(ua.iter().all(|v| v.abs() <= 1.0));
        let w = expected_w(&p, &u);
        assert_eq!(sim.plant().plant_input(&ua), w);
        x = rk4(&p.a, &b, &x, &w, ts, 200);
        for (s, r) in sim.state().iter().zip(&x) {
            worst = worst.max((s - r).abs() / (1.0 + r.abs()));
        }
    }
    println!("quadrotor truth vs RK4 (200 sub-steps): worst relative state error {worst:.2e}");
    assert!(worst <= 1e-9);
    // the outputs are the states the maps select
    let y = sim.measured_clean();
    let s = sim.state();
    assert_eq!(y, vec![s[0], s[1], s[3], s[4]]);
    assert_eq!(sim.controlled(), vec![s[0], s[3]]);
}

#[test]
fn quadrotor_truth_has_the_documented_mismatch() {
    let p = quadrotor_truth();
    // relative gain at |u| = 0.5 is 0.825; real gains ×0.85 (u_θ) and ×1.1 (u_ψ); wind added
    let w = p.plant_input(&[0.5, -0.5]);
    assert!((w[0] - (0.85 * 0.825 * 0.5 + 0.03)).abs() <= 1e-15);
    assert!((w[1] - (1.1 * 0.825 * -0.5 - 0.03)).abs() <= 1e-15);
    // 5 % coupling relative to each axis's own input column
    assert!((p.coupling[(2, 0)] - 0.05 * p.b[(2, 1)]).abs() <= 1e-15);
    assert!((p.coupling[(5, 1)] - 0.05 * p.b[(5, 0)]).abs() <= 1e-15);
    assert_eq!(p.noise_std, vec![0.02, 0.05, 0.02, 0.05]);
}

#[test]
fn measurement_noise_is_seeded_white_gaussian_with_the_given_sigma() {
    let mut p = scalar_plant(-1.0, 1.0);
    p.x0 = vec![0.0];
    p.noise_std = vec![0.3];
    let draw = |p: &TruePlant| {
        let mut sim = Simulator::new(p, 0.1).unwrap();
        (0..20_000).map(|_| sim.measure()[0]).collect::<Vec<f64>>()
    };
    let a = draw(&p);
    assert_eq!(a, draw(&p), "same seed, same noise");
    let mut q = p.clone();
    q.seed = 8;
    assert_ne!(a, draw(&q));
    let n = a.len() as f64;
    let mean = a.iter().sum::<f64>() / n;
    let var = a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let lag1 = a
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>()
        / (n - 1.0)
        / var;
    // 4.5-sigma bounds of the estimators
    println!(
        "noise: mean {mean:.4}, std {:.4} (σ 0.3), lag-1 corr {lag1:.4}",
        var.sqrt()
    );
    assert!(mean.abs() <= 4.5 * 0.3 / n.sqrt());
    assert!((var.sqrt() / 0.3 - 1.0).abs() <= 4.5 / (2.0 * n).sqrt());
    assert!(lag1.abs() <= 4.5 / n.sqrt());
    // fraction within ±σ ≈ 0.6827
    let inside = a.iter().filter(|v| v.abs() <= 0.3).count() as f64 / n;
    assert!((inside - 0.6827).abs() <= 0.015, "{inside}");
}

#[test]
fn malformed_true_plants_name_the_field() {
    let field = |p: &TruePlant| match Simulator::new(p, 0.06).unwrap_err() {
        SimError::Invalid(e) => e.field,
        e => panic!("{e}"),
    };
    let mut p = quadrotor_truth();
    p.disturbance[1] = f64::NAN;
    assert_eq!(field(&p), "truth.disturbance[1]");
    let mut p = quadrotor_truth();
    p.gain_factor = vec![1.0];
    assert_eq!(field(&p), "truth.gain_factor");
    let mut p = quadrotor_truth();
    p.lower[0] = 2.0;
    assert_eq!(field(&p), "truth.lower[0]");
    let mut p = quadrotor_truth();
    p.noise_std[3] = -0.1;
    assert_eq!(field(&p), "truth.noise_std[3]");
    let mut p = quadrotor_truth();
    p.input_gain[0] = GainTable {
        abs_input: vec![0.0, 0.5, 0.4],
        relative_gain: vec![1.0, 0.9, 0.8],
    };
    assert_eq!(field(&p), "truth.input_gain[0].abs_input");
    let mut p = quadrotor_truth();
    p.coupling = Mat::zeros(6, 3);
    assert_eq!(field(&p), "truth.coupling");
    let p = quadrotor_truth();
    assert!(matches!(
        Simulator::new(&p, -1.0),
        Err(SimError::Invalid(e)) if e.field == "sample_time"
    ));
    let mut sim = Simulator::new(&p, 0.06).unwrap();
    assert!(sim.advance(&[f64::NAN, 0.0]).is_err());
    assert!(sim.advance(&[0.0]).is_err());
}
