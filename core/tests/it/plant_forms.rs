//! Plant forms against `fixtures/plant_forms.json` (scripts/fixtures/gen_plant_forms.py):
//! transfer matrices realised minimally as python-control/slycot do, discrete models returned to
//! the continuous model scipy's `cont2discrete` sampled, and that continuous model tuning to the
//! same controller.

use crate::common::{load, FixMat};
use ltrmpc::lti::{c2d, d2c_zoh, eigenvalues, C2dMethod, Domain, Mat, StateSpace, TransferMatrix};
use ltrmpc::mpc::InputBounds;
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::tuning::{
    tune, Discretization, EstimateForm, Formulation, ObserverSpec, Plant, TunedController,
    TuningSpec, WeightPreset,
};
use num_complex::Complex64;
use serde::Deserialize;

#[derive(Deserialize)]
struct FixC {
    rows: usize,
    cols: usize,
    re: Vec<f64>,
    im: Vec<f64>,
}

#[derive(Deserialize)]
struct Transfer {
    name: String,
    rows: usize,
    cols: usize,
    numerators: Vec<Vec<f64>>,
    denominators: Vec<Vec<f64>>,
    order: usize,
    poles_re: Vec<f64>,
    poles_im: Vec<f64>,
    points_re: Vec<f64>,
    points_im: Vec<f64>,
    values: Vec<FixC>,
}

#[derive(Deserialize)]
struct Discrete {
    name: String,
    sample_time: f64,
    spec_sample_time: f64,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    ad: FixMat,
    bd: FixMat,
    a_logm: FixMat,
    b_logm: FixMat,
}

#[derive(Deserialize)]
struct Fixture {
    transfer: Vec<Transfer>,
    discrete: Vec<Discrete>,
}

fn fixture() -> Fixture {
    load("plant_forms.json")
}

/// Nested `[row][col][coeff]` of a row-major list of polynomials.
fn nested(list: &[Vec<f64>], rows: usize, cols: usize) -> Vec<Vec<Vec<f64>>> {
    (0..rows)
        .map(|i| (0..cols).map(|j| list[i * cols + j].clone()).collect())
        .collect()
}

fn value(sys: &StateSpace, s: Complex64) -> Vec<Complex64> {
    let n = sys.nstates();
    let a = sys.a.map(|v| Complex64::new(v, 0.0));
    let si = nalgebra::DMatrix::<Complex64>::identity(n, n) * s - a;
    let x = si
        .lu()
        .solve(&sys.b.map(|v| Complex64::new(v, 0.0)))
        .expect("not a pole");
    let g = sys.c.map(|v| Complex64::new(v, 0.0)) * x + sys.d.map(|v| Complex64::new(v, 0.0));
    // row-major, as the fixture
    (0..g.nrows())
        .flat_map(|i| (0..g.ncols()).map(move |j| (i, j)))
        .map(|(i, j)| g[(i, j)])
        .collect()
}

/// Largest distance from a pole to its nearest reference pole (orders are equal).
fn pole_distance(ours: &[Complex64], reference: &[Complex64]) -> f64 {
    ours.iter()
        .map(|p| {
            reference
                .iter()
                .map(|q| (p - q).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

#[test]
fn transfer_matrices_realise_minimally_as_python_control() {
    for t in fixture().transfer {
        let g = TransferMatrix::from_coeffs(
            &nested(&t.numerators, t.rows, t.cols),
            &nested(&t.denominators, t.rows, t.cols),
            Domain::Continuous,
        )
        .expect("valid transfer matrix");
        let ss = g.realize().expect("realises");
        assert_eq!(
            ss.nstates(),
            t.order,
            "{}: order (python-control minreal)",
            t.name
        );
        let reference: Vec<Complex64> = t
            .poles_re
            .iter()
            .zip(&t.poles_im)
            .map(|(&re, &im)| Complex64::new(re, im))
            .collect();
        let dist = pole_distance(&eigenvalues(&ss.a), &reference);
        assert!(dist < 1e-9, "{}: poles differ by {dist:e}", t.name);
        for (k, v) in t.values.iter().enumerate() {
            assert_eq!((v.rows, v.cols), (t.rows, t.cols));
            let s = Complex64::new(t.points_re[k], t.points_im[k]);
            let ours = value(&ss, s);
            for (idx, o) in ours.iter().enumerate() {
                let r = Complex64::new(v.re[idx], v.im[idx]);
                let err = (o - r).norm() / r.norm().max(1e-12);
                assert!(
                    err < 1e-11,
                    "{} at s = {s}: entry {idx} off by {err:e}",
                    t.name
                );
            }
        }
    }
}

#[test]
fn d2c_recovers_the_continuous_model_scipy_sampled() {
    for d in fixture().discrete {
        let (p, m) = (d.c.rows, d.b.cols);
        let sys = StateSpace::dss(
            d.ad.mat(),
            d.bd.mat(),
            d.c.mat(),
            Mat::zeros(p, m),
            d.sample_time,
        )
        .expect("discrete model");
        let cont = d2c_zoh(&sys).expect("has a principal logarithm");
        assert!(cont.is_continuous());
        let ea = (&cont.a - d.a.mat()).amax();
        let eb = (&cont.b - d.b.mat()).amax();
        assert!(
            ea < 1e-11 && eb < 1e-11,
            "{}: A off by {ea:e}, B by {eb:e}",
            d.name
        );
        // and scipy's own logm agrees with ours
        let la = (&cont.a - d.a_logm.mat()).amax();
        let lb = (&cont.b - d.b_logm.mat()).amax();
        assert!(
            la < 1e-11 && lb < 1e-11,
            "{}: vs scipy logm {la:e}, {lb:e}",
            d.name
        );
    }
}

fn spec(ts: f64, m: usize) -> TuningSpec {
    TuningSpec {
        sample_time: ts,
        horizon: 20,
        rho: 0.1,
        observer: ObserverSpec::LoopShaping {
            bandwidth: 2.0,
            preset: WeightPreset::InputDisturbance,
            integral_bandwidth: 1.0,
            gamma_factor: 1.1,
            w1: None,
            input_weight: None,
            w2: None,
        },
        discretization: Discretization::Zoh,
        formulation: Formulation::Tracking,
        estimate: EstimateForm::Filtered,
        bounds: InputBounds::unit(m),
        rate_bounds: None,
        output_bounds: None,
    }
}

fn plant(a: Mat, b: Mat, c: Mat) -> Plant {
    Plant {
        a,
        b,
        c_meas: c.clone(),
        c_control: c,
        input_gain: Vec::new(),
    }
}

/// Largest entry difference over the matrices of a controller that do not depend on the state
/// basis of J (whose realisation is any of many similar ones), relative to the larger of 1 and
/// the matrix's own largest entry.
fn invariant_difference(x: &TunedController, y: &TunedController) -> f64 {
    let (ox, oy) = (&x.observer, &y.observer);
    let (gx, gy) = (x.law.gains(), y.law.gains());
    let pairs: [(&Mat, &Mat); 7] = [
        (&ox.a_nk, &oy.a_nk),
        (&ox.b_nk, &oy.b_nk),
        (&ox.l_nk, &oy.l_nk),
        (&x.q, &y.q),
        (&x.r, &y.r),
        (gx.g_u(), gy.g_u()),
        (gx.g_r(), gy.g_r()),
    ];
    pairs
        .iter()
        .map(|(a, b)| {
            assert_eq!(a.shape(), b.shape());
            (*a - *b).amax() / a.amax().max(1.0)
        })
        .fold(0.0, f64::max)
}

/// Inputs and outputs of 300 steps of `ctrl` (unconstrained law) in closed loop with the plant
/// `(ad, bd, c)` sampled at the controller's Ts, tracking a unit step on every output from k = 1.
fn closed_loop(ctrl: &TunedController, ad: &Mat, bd: &Mat, c: &Mat) -> Vec<f64> {
    let prep =
        std::sync::Arc::new(Prepared::new(std::sync::Arc::new(ctrl.clone())).expect("prepares"));
    let mut session = Session::open(prep, SolverKind::UnconstrainedLs, &[], &[]).expect("opens");
    let p = c.nrows();
    let mut x = nalgebra::DVector::<f64>::zeros(ad.nrows());
    let mut out = Vec::new();
    for k in 1..=300u64 {
        let y = c * &x;
        let u = session
            .step(k, y.as_slice(), &vec![1.0; p], None)
            .expect("steps")
            .u;
        x = ad * &x + bd * nalgebra::DVector::from_column_slice(&u);
        out.extend(y.iter().chain(&u));
    }
    out
}

/// Largest difference of two closed-loop traces relative to the larger of 1 and the trace's
/// largest entry.
fn trace_difference(x: &[f64], y: &[f64]) -> f64 {
    let big = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    x.iter()
        .zip(y)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
        / big
}

#[test]
fn a_zoh_plant_tunes_to_the_controller_of_its_continuous_model() {
    for d in fixture().discrete {
        let (p, m) = (d.c.rows, d.b.cols);
        let s = spec(d.spec_sample_time, m);
        let reference = tune(&plant(d.a.mat(), d.b.mat(), d.c.mat()), &s)
            .unwrap_or_else(|e| panic!("{}: {e}", d.name));
        let sys = StateSpace::dss(
            d.ad.mat(),
            d.bd.mat(),
            d.c.mat(),
            Mat::zeros(p, m),
            d.sample_time,
        )
        .expect("discrete model");
        let cont = d2c_zoh(&sys).expect("d2c");
        let from_discrete = tune(&plant(cont.a, cont.b, d.c.mat()), &s).expect("tunes");
        let diff = invariant_difference(&from_discrete, &reference);
        assert!(diff < 1e-8, "{}: controllers differ by {diff:e}", d.name);
        let (gamma_x, gamma_y) = (from_discrete.diagnostics.gamma, reference.diagnostics.gamma);
        assert!((gamma_x - gamma_y).abs() < 1e-8 * gamma_y, "{}: γ", d.name);
        // the same controller: the same closed loop with the true plant, input by input
        let true_plant = c2d(
            &StateSpace::ss(d.a.mat(), d.b.mat(), d.c.mat(), Mat::zeros(p, m)).expect("plant"),
            d.spec_sample_time,
            C2dMethod::Zoh,
        )
        .expect("c2d");
        let run =
            |ctrl: &TunedController| closed_loop(ctrl, &true_plant.a, &true_plant.b, &true_plant.c);
        let (reference_run, discrete_run) = (run(&reference), run(&from_discrete));
        let trace = trace_difference(&discrete_run, &reference_run);
        eprintln!("{}: matrices {diff:.2e}, closed loop {trace:.2e}", d.name);
        assert!(trace < 1e-8, "{}: closed loops differ by {trace:e}", d.name);
        // a plant that is not that model's ZOH tunes to a different controller
        let mut other = d.a.mat();
        other[(0, 0)] -= 0.05;
        let moved = tune(&plant(other, d.b.mat(), d.c.mat()), &s).expect("tunes");
        assert!(
            trace_difference(&run(&moved), &reference_run) > 1e-4,
            "{}",
            d.name
        );
    }
}

#[test]
fn d2c_refuses_poles_without_a_real_principal_logarithm() {
    let c = Mat::from_row_slice(1, 2, &[1.0, 0.0]);
    let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
    // z = −0.5: a sign-alternating mode
    let a = Mat::from_row_slice(2, 2, &[-0.5, 1.0, 0.0, 0.9]);
    let sys = StateSpace::dss(a, b.clone(), c.clone(), Mat::zeros(1, 1), 0.1).expect("model");
    let e = d2c_zoh(&sys).expect_err("refused").to_string();
    assert!(
        e.contains("z = -0.5") && e.contains("negative real axis"),
        "{e}"
    );
    // z = 0: a one-sample delay
    let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let sys = StateSpace::dss(a, b.clone(), c.clone(), Mat::zeros(1, 1), 0.1).expect("model");
    let e = d2c_zoh(&sys).expect_err("refused").to_string();
    assert!(e.contains("z = 0 "), "{e}");
    // a continuous plant is not a discrete one
    let cont = StateSpace::ss(Mat::identity(2, 2), b, c, Mat::zeros(1, 1)).expect("model");
    assert!(d2c_zoh(&cont).is_err());
    // but a resampled ZOH round-trips: c2d at 0.02 s, d2c, c2d at 0.05 s = c2d at 0.05 s directly
    let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -0.4]);
    let sys = StateSpace::ss(
        a,
        Mat::from_row_slice(2, 1, &[0.0, 2.0]),
        Mat::from_row_slice(1, 2, &[1.0, 0.0]),
        Mat::zeros(1, 1),
    )
    .expect("model");
    let fast = c2d(&sys, 0.02, C2dMethod::Zoh).expect("c2d");
    let slow = c2d(&d2c_zoh(&fast).expect("d2c"), 0.05, C2dMethod::Zoh).expect("c2d");
    let direct = c2d(&sys, 0.05, C2dMethod::Zoh).expect("c2d");
    assert!((&slow.a - &direct.a).amax() < 1e-12 && (&slow.b - &direct.b).amax() < 1e-12);
}
