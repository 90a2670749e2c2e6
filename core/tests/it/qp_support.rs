//! Shared set-up of the constrained-law tests:
//! the quadrotor nominal model of docs/quadrotor.md (illustrative stand-in numbers), ZOH at
//! Ts = 0.06 s with an input-disturbance augmentation (`X_k = B_nk`, `A_dk = I`), the tracking
//! form, and a closed loop with the true state fed back following large reference steps.

#![allow(dead_code)]

use ltrmpc::lti::{zoh, Mat};
use ltrmpc::mpc::{
    ConstrainedQp, InputBounds, Law, PredictionModel, QpForm, StepInfo, TrackingWeights,
};

/// Sample time of the paper's controller.
pub const TS: f64 = 0.06;

/// Continuous nominal quadrotor (docs/quadrotor.md): states [x, ẋ, ẍ, y, ẏ, ÿ], inputs [u_θ, u_ψ];
/// x is driven by u_ψ (K 2.5, ω 1.6, ξ 0.70), y by u_θ (K 2.2, ω 1.3, ξ 0.75).
pub fn quadrotor_continuous() -> (Mat, Mat) {
    let mut a = Mat::zeros(6, 6);
    let mut b = Mat::zeros(6, 2);
    for (k, (gain, w, xi, inp)) in [(2.5, 1.6, 0.70, 1usize), (2.2, 1.3, 0.75, 0usize)]
        .into_iter()
        .enumerate()
    {
        let o = 3 * k;
        a[(o, o + 1)] = 1.0;
        a[(o + 1, o + 2)] = 1.0;
        a[(o + 2, o + 1)] = -w * w;
        a[(o + 2, o + 2)] = -2.0 * xi * w;
        b[(o + 2, inp)] = gain * w * w;
    }
    (a, b)
}

/// The discrete nominal `(A_nk, B_nk)` by ZOH at Ts.
pub fn quadrotor_discrete() -> (Mat, Mat) {
    let (a, b) = quadrotor_continuous();
    zoh(&a, &b, TS).expect("quadrotor ZOH")
}

/// Measured `[x, ẋ, y, ẏ]` and controlled `[x, y]` maps.
pub fn quadrotor_outputs() -> (Mat, Mat) {
    let mut cm = Mat::zeros(4, 6);
    cm[(0, 0)] = 1.0;
    cm[(1, 1)] = 1.0;
    cm[(2, 3)] = 1.0;
    cm[(3, 4)] = 1.0;
    let mut cc = Mat::zeros(2, 6);
    cc[(0, 0)] = 1.0;
    cc[(1, 3)] = 1.0;
    (cm, cc)
}

/// The augmented prediction model with an input disturbance (`X_k = B_nk`, `A_dk = I`).
pub fn quadrotor_model() -> PredictionModel {
    let (ad, bd) = quadrotor_discrete();
    let (cm, cc) = quadrotor_outputs();
    PredictionModel::new(ad, bd.clone(), bd, Mat::identity(2, 2), cm, cc).expect("model")
}

/// Tracking form (Q_z = P_z = I, R = ρ I) with ±1 bounds.
pub fn quadrotor_qp(horizon: usize, rho: f64) -> ConstrainedQp {
    let w = TrackingWeights::paper(2, 2, rho).expect("weights");
    ConstrainedQp::new(
        quadrotor_model(),
        QpForm::Tracking(w),
        horizon,
        InputBounds::unit(2),
    )
    .expect("qp")
}

/// The aggressive reference: x steps 0 → 4 m at t = 0, y steps 0 → 4 m at step 60,
/// both back to 0 at step 130.
pub fn reference_at(k: usize) -> [f64; 2] {
    let x = if k < 130 { 4.0 } else { 0.0 };
    let y = if (60..130).contains(&k) { 4.0 } else { 0.0 };
    [x, y]
}

/// The N·p preview at step k: row i = r(k+i), i = 1..N.
pub fn preview(k: usize, horizon: usize) -> Vec<f64> {
    (1..=horizon).flat_map(|i| reference_at(k + i)).collect()
}

/// One recorded step of a closed loop: the law's inputs and its answer.
#[derive(Clone, Debug)]
pub struct Record {
    pub x: Vec<f64>,
    pub u_prev: Vec<f64>,
    pub reference: Vec<f64>,
    pub u: Vec<f64>,
    pub info: StepInfo,
}

/// Simulate the closed loop `x_n(k+1) = A_nk x_n + B_nk u(k)` (true state fed back, disturbance
/// states zero) for `steps` steps; `inspect` sees the law after each step.
pub fn simulate<L: Law>(
    law: &mut L,
    steps: usize,
    mut inspect: impl FnMut(usize, &Record, &L),
) -> Vec<Record> {
    let (ad, bd) = quadrotor_discrete();
    let horizon = law.qp().horizon();
    let mut xn = nalgebra::DVector::<f64>::zeros(6);
    let mut u_prev = vec![0.0; 2];
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let mut x: Vec<f64> = xn.iter().copied().collect();
        x.extend([0.0, 0.0]);
        let reference = preview(k, horizon);
        let mut u = vec![0.0; 2];
        let info = law.step(&x, &u_prev, &reference, &mut u).expect("step");
        let rec = Record {
            x,
            u_prev: u_prev.clone(),
            reference,
            u: u.clone(),
            info,
        };
        inspect(k, &rec, law);
        out.push(rec);
        xn = &ad * &xn + &bd * nalgebra::DVector::from_column_slice(&u);
        u_prev = u;
    }
    out
}
