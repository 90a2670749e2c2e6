//! The prediction and tracking studies over noise seeds (docs/method.md §15): the 95 % t-interval
//! against scipy (`fixtures/t_interval.json`), the intervals and advantages a 10-seed prediction
//! study reports on the wind + noise true plant (the fidelity issue's acceptance; run with
//! `--nocapture` for the numbers), one seed = the single run, reruns are identical, and the limits.

use std::sync::Arc;

use serde::Deserialize;

use ltrmpc::lti::Mat;
use ltrmpc::quadrotor;
use ltrmpc::reference::quadrotor_reference;
use ltrmpc::session::SolverKind;
use ltrmpc::sim::{quadrotor_truth, TruePlant};
use ltrmpc::study::{
    self, consecutive_seeds, t975, PredictionParams, SeedInterval, StudyError, TrackingParams,
    MAX_SEEDS,
};
use ltrmpc::tuning::{self, WeightPreset};

use super::common::load;

fn keep_going(_: f64, _: &str) -> bool {
    true
}

#[derive(Deserialize)]
struct Sample {
    values: Vec<f64>,
    mean: f64,
    low: f64,
    high: f64,
    baseline: Vec<f64>,
    ratio_mean: f64,
    ratio_low: f64,
    ratio_high: f64,
}

#[derive(Deserialize)]
struct Fixture {
    t975: Vec<(usize, f64)>,
    samples: Vec<Sample>,
}

#[test]
fn t_interval_matches_scipy() {
    let fx: Fixture = load("t_interval.json");
    assert!((t975(9) - 2.262157162798205).abs() < 1e-15);
    let mut worst: f64 = 0.0;
    for &(dof, t) in &fx.t975 {
        let err = (t975(dof) - t).abs();
        // the table (ν ≤ 30) is scipy's to the last digit, the A&S expansion beyond within 3e-8
        assert!(
            err < if dof <= 30 { 1e-15 } else { 3e-8 },
            "ν = {dof}: {err:e}"
        );
        worst = worst.max(err);
    }
    println!("t_0.975,ν against scipy, ν = 1…200: worst {worst:.2e}");
    assert!(t975(0).is_nan());
    for s in &fx.samples {
        let n = s.values.len();
        let iv = SeedInterval::of(s.values.clone());
        let tol = 1e-7 * s.mean.abs();
        assert!((iv.mean - s.mean).abs() < 1e-14, "n = {n}");
        assert!(
            (iv.low - s.low).abs() < tol,
            "n = {n}: {} vs {}",
            iv.low,
            s.low
        );
        assert!(
            (iv.high - s.high).abs() < tol,
            "n = {n}: {} vs {}",
            iv.high,
            s.high
        );
        let r = SeedInterval::ratio(&s.baseline, &s.values);
        let tol = 1e-7 * s.ratio_mean;
        assert!((r.mean - s.ratio_mean).abs() < tol, "n = {n}");
        assert!((r.low - s.ratio_low).abs() < tol, "n = {n}");
        assert!((r.high - s.ratio_high).abs() < tol, "n = {n}");
        assert_eq!(r.values.len(), n);
    }
    // one value has no interval
    let one = SeedInterval::of(vec![0.5]);
    assert_eq!(one.mean, 0.5);
    assert!(one.low.is_nan() && one.high.is_nan());
}

/// The docs/quadrotor.md true plant with wind and noise only: no gain mismatch, no coupling.
fn wind_noise_truth() -> TruePlant {
    let t = quadrotor_truth();
    TruePlant {
        gain_factor: vec![1.0; t.ninputs()],
        coupling: Mat::zeros(t.nstates(), t.ninputs()),
        ..t
    }
}

#[test]
fn ten_seeds_on_the_wind_noise_plant_give_input_disturbance_its_advantage() {
    let mut params = PredictionParams::new(wind_noise_truth(), quadrotor_reference(false));
    params.seeds = consecutive_seeds(1, 10);
    params.traces = 0;
    let rep = study::prediction(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &params,
        &keep_going,
    )
    .expect("prediction over seeds");
    let seeds = rep.seeds.as_ref().expect("a seeds section");
    assert_eq!(seeds.seeds, (1..=10).collect::<Vec<u64>>());
    assert_eq!(seeds.baseline.as_deref(), Some("kalman_nominal"));
    assert_eq!(seeds.designs.len(), rep.designs.len());
    println!(
        "wind + noise true plant, 10 seeds, horizons {:?} s: position RMSE mean [95 % interval], m; \
         advantage = kalman_nominal RMSE / design RMSE, geometric mean [interval]",
        rep.horizons
    );
    for (d, body) in seeds.designs.iter().zip(&rep.designs) {
        assert_eq!(d.design, body.design);
        assert_eq!(d.position_rmse.len(), 3, "{}", d.design);
        for (h, iv) in d.position_rmse.iter().enumerate() {
            assert_eq!(iv.values.len(), 10);
            // the first seed's figure is the report body's
            assert_eq!(iv.values[0], body.position_rmse[h]);
            assert!(
                iv.low < iv.mean && iv.mean < iv.high,
                "{}: {iv:?}",
                d.design
            );
            // the seeds differ: the values are not all one number
            assert!(iv.values.iter().any(|v| *v != iv.values[0]));
        }
        let fmt = |v: &[SeedInterval]| {
            v.iter()
                .map(|i| format!("{:.4} [{:.4}, {:.4}]", i.mean, i.low, i.high))
                .collect::<Vec<_>>()
                .join("  ")
        };
        println!(
            "  {:26} rmse {}   advantage {}",
            d.design,
            fmt(&d.position_rmse),
            fmt(&d.advantage)
        );
        if d.design == "kalman_nominal" {
            assert!(d.advantage.is_empty());
        } else {
            assert_eq!(d.advantage.len(), 3);
        }
    }
    let id = seeds
        .designs
        .iter()
        .find(|d| d.design == "input_disturbance")
        .expect("input_disturbance");
    let at_1_5 = &id.advantage[1];
    assert!(at_1_5.mean > 2.0, "advantage at 1.5 s {at_1_5:?}");
    assert!(at_1_5.low > 1.0, "advantage interval at 1.5 s {at_1_5:?}");
}

fn short_prediction(truth: TruePlant) -> PredictionParams {
    let mut p = PredictionParams::new(truth, quadrotor_reference(false));
    p.duration = Some(15.0);
    p.traces = 1;
    p
}

fn predict(p: &PredictionParams) -> Result<study::PredictionReport, StudyError> {
    study::prediction(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        p,
        &keep_going,
    )
}

fn controller() -> Arc<tuning::TunedController> {
    Arc::new(
        tuning::tune_without_sweep(
            &quadrotor::plant(),
            &quadrotor::spec(WeightPreset::InputDisturbance),
        )
        .expect("quadrotor tunes"),
    )
}

fn short_tracking(truth: TruePlant) -> TrackingParams {
    let mut p = TrackingParams::new(truth, quadrotor_reference(true));
    p.duration = Some(12.0);
    p.solvers = vec![SolverKind::UnconstrainedClipped, SolverKind::ClarabelQp];
    p
}

#[test]
fn one_seed_is_the_single_run_and_reruns_are_identical() {
    // prediction: seeds = [7] on a plant of seed 1 is the plant of seed 7 run once
    let mut one = short_prediction(quadrotor_truth());
    one.seeds = vec![7];
    let single = short_prediction(TruePlant {
        seed: 7,
        ..quadrotor_truth()
    });
    let a = predict(&one).unwrap();
    assert!(a.seeds.is_none());
    assert_eq!(a, predict(&single).unwrap());
    // the same seeds twice: identical reports; the body is the first seed's single run
    let mut three = short_prediction(quadrotor_truth());
    three.seeds = vec![7, 8, 9];
    let b = predict(&three).unwrap();
    assert_eq!(b, predict(&three).unwrap());
    let mut body = b.clone();
    body.seeds = None;
    assert_eq!(body, a);
    // tracking: the same three properties
    let ctrl = controller();
    let mut one = short_tracking(quadrotor_truth());
    one.seeds = vec![7];
    let single = short_tracking(TruePlant {
        seed: 7,
        ..quadrotor_truth()
    });
    let strip = |mut r: study::TrackingReport| {
        // solve times are wall-clock: not part of what a seed reproduces
        for run in &mut r.runs {
            run.solve_time = Default::default();
            run.solve_time_us.clear();
        }
        r
    };
    let a = strip(study::tracking(Arc::clone(&ctrl), &one, &keep_going).unwrap());
    assert!(a.seeds.is_none());
    assert_eq!(
        a,
        strip(study::tracking(Arc::clone(&ctrl), &single, &keep_going).unwrap())
    );
    let mut three = short_tracking(quadrotor_truth());
    three.seeds = vec![7, 8, 9];
    let b = strip(study::tracking(Arc::clone(&ctrl), &three, &keep_going).unwrap());
    assert_eq!(
        b,
        strip(study::tracking(Arc::clone(&ctrl), &three, &keep_going).unwrap())
    );
    let s = b.seeds.clone().expect("a seeds section");
    let mut body = b.clone();
    body.seeds = None;
    assert_eq!(body, a);
    // the clipped run is the baseline; the QP's advantage per seed is the ratio of the RMSEs
    assert_eq!(s.baseline, Some(0));
    assert!(s.runs[0].rmse_advantage.is_empty());
    let adv = &s.runs[1].rmse_advantage;
    assert_eq!(adv.len(), 2);
    for (o, iv) in adv.iter().enumerate() {
        let want = b.runs[0].outputs[o].rmse / b.runs[1].outputs[o].rmse;
        assert!(
            (iv.values[0] - want).abs() <= 1e-15 * want,
            "{iv:?} vs {want}"
        );
        assert_eq!(s.runs[1].rmse[o].values[0], b.runs[1].outputs[o].rmse);
        assert_eq!(iv.values.len(), 3);
    }
    println!(
        "aggressive square, 12 s, seeds 7–9: clarabel_qp RMSE advantage over unconstrained_clipped \
         {:?}",
        adv.iter()
            .map(|i| (i.mean, i.low, i.high))
            .collect::<Vec<_>>()
    );
}

fn field_of(e: StudyError) -> String {
    match e {
        StudyError::Invalid(f) => f.field,
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn too_many_or_repeated_seeds_are_refused() {
    let mut p = short_prediction(quadrotor_truth());
    p.seeds = consecutive_seeds(0, 1000);
    let e = predict(&p).unwrap_err();
    assert!(
        e.to_string().contains(&format!("limit of {MAX_SEEDS}")),
        "{e}"
    );
    assert_eq!(field_of(e), "seeds");
    p.seeds = vec![4, 5, 4];
    assert_eq!(field_of(predict(&p).unwrap_err()), "seeds[2]");
    let mut t = short_tracking(quadrotor_truth());
    t.seeds = consecutive_seeds(0, MAX_SEEDS + 1);
    assert_eq!(
        field_of(study::tracking(controller(), &t, &keep_going).unwrap_err()),
        "seeds"
    );
    // the count wraps instead of overflowing
    assert_eq!(consecutive_seeds(u64::MAX, 2), vec![u64::MAX, 0]);
}
