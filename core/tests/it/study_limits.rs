//! The tracking study of a controller with rate limits (±0.15 per sample) and a soft position limit
//! (output 0 within ±1.6 m, weight 50) on the aggressive quadrotor square: the limit metrics of
//! every run agree with its recorded traces (recomputed here), the per-sample slack and active
//! limits are those of a session stepped by hand, and the laws differ as they must (the naive law
//! breaks the rate limits, the clipped law and the QP do not).

use std::sync::Arc;

use ltrmpc::mpc::{OutputBounds, RateBounds};
use ltrmpc::quadrotor;
use ltrmpc::reference::{quadrotor_reference, Reference};
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::sim::{quadrotor_truth, Simulator};
use ltrmpc::study::{self, LimitMetrics, SolverRun, TrackingParams, TrackingReport, LIMIT_TOL};
use ltrmpc::tuning::{self, TunedController, WeightPreset};

fn keep_going(_: f64, _: &str) -> bool {
    true
}

const RATE: f64 = 0.15;
const POSITION: f64 = 1.6;
const SOFT_WEIGHT: f64 = 50.0;
/// Long enough for the first 4 m leg to cross the 1.6 m limit (101 samples).
const DURATION: f64 = 6.0;

fn limits_controller() -> Arc<TunedController> {
    let mut spec = quadrotor::spec(WeightPreset::InputDisturbance);
    spec.rate_bounds = Some(RateBounds::symmetric(2, RATE).expect("rate"));
    spec.output_bounds = Some(
        OutputBounds::new(
            vec![-POSITION, f64::NEG_INFINITY],
            vec![POSITION, f64::INFINITY],
            vec![SOFT_WEIGHT, 0.0],
            0,
            0,
        )
        .expect("output"),
    );
    Arc::new(tuning::tune_without_sweep(&quadrotor::plant(), &spec).expect("quadrotor tunes"))
}

fn params() -> TrackingParams {
    let mut p = TrackingParams::new(quadrotor_truth(), quadrotor_reference(true));
    p.solvers = vec![
        SolverKind::UnconstrainedLs,
        SolverKind::UnconstrainedClipped,
        SolverKind::ClarabelQp,
    ];
    p.duration = Some(DURATION);
    p
}

/// `(largest excess, samples beyond by more than LIMIT_TOL·max(1, |limit|))`, written out
/// independently of the library.
fn beyond(values: &[f64], lo: f64, hi: f64) -> (f64, u64) {
    let mut max = 0.0_f64;
    let mut n = 0;
    for &v in values {
        if v > hi {
            max = max.max(v - hi);
            if v - hi > LIMIT_TOL * hi.abs().max(1.0) {
                n += 1;
            }
        } else if v < lo {
            max = max.max(lo - v);
            if lo - v > LIMIT_TOL * lo.abs().max(1.0) {
                n += 1;
            }
        }
    }
    (max, n)
}

fn increments(u: &[f64]) -> Vec<f64> {
    let mut prev = 0.0;
    u.iter()
        .map(|&v| {
            let d = v - prev;
            prev = v;
            d
        })
        .collect()
}

fn check_against_traces(rep: &TrackingReport, run: &SolverRun, steps: usize) -> LimitMetrics {
    let lim = run
        .limits
        .clone()
        .expect("a controller with limits gives limit metrics");
    let (rate, out) = (
        rep.rate_bounds.as_ref().expect("rate limits reported"),
        rep.output_bounds.as_ref().expect("output limits reported"),
    );
    assert_eq!(lim.slack_max.len(), steps);
    assert_eq!(lim.active_rate_bounds.len(), steps);
    assert_eq!(lim.active_output_bounds.len(), steps);
    assert_eq!(lim.outputs.len(), 2);
    for (i, o) in lim.outputs.iter().enumerate() {
        let (max, n) = beyond(&run.z[i], out.lower()[i], out.upper()[i]);
        assert_eq!(o.max_violation, max, "{} output {i}", run.solver);
        assert_eq!(o.violating_samples, n, "{} output {i}", run.solver);
    }
    assert_eq!(lim.rates.len(), 2);
    for (j, r) in lim.rates.iter().enumerate() {
        let (lo, hi) = (rate.lower()[j], rate.upper()[j]);
        let (mc, nc) = beyond(&increments(&run.u_commanded[j]), lo, hi);
        let (ma, na) = beyond(&increments(&run.u_applied[j]), lo, hi);
        assert_eq!(
            (r.max_excess_commanded, r.excess_samples_commanded),
            (mc, nc),
            "{} input {j} commanded",
            run.solver
        );
        assert_eq!(
            (r.max_excess_applied, r.excess_samples_applied),
            (ma, na),
            "{} input {j} applied",
            run.solver
        );
    }
    let largest = lim.slack_max.iter().copied().fold(0.0, f64::max);
    let mean = lim.slack_max.iter().sum::<f64>() / steps as f64;
    assert_eq!(lim.largest_slack, largest);
    assert!((lim.mean_slack - mean).abs() <= 1e-15 * largest.max(1.0));
    let active = |v: &[u32]| v.iter().filter(|&&a| a > 0).count() as u64;
    assert_eq!(lim.rate_active_samples, active(&lim.active_rate_bounds));
    assert_eq!(lim.output_active_samples, active(&lim.active_output_bounds));
    lim
}

/// The QP's loop stepped by hand: the per-sample slack and active limits of the session.
fn by_hand(ctrl: &Arc<TunedController>, p: &TrackingParams, steps: usize) -> Vec<(f64, u32, u32)> {
    let ts = ctrl.spec.sample_time;
    let n = ctrl.spec.horizon;
    let reference = Reference::build(&p.reference, ts).expect("reference");
    let mut sim = Simulator::new(&p.truth, ts).expect("sim");
    let prep = Arc::new(Prepared::new(Arc::clone(ctrl)).expect("prepared"));
    let mut s = Session::open(prep, SolverKind::ClarabelQp, &[], &[]).expect("session");
    let mut r = Vec::new();
    (0..steps)
        .map(|k| {
            let y = sim.measure();
            reference.preview_into(k, n, &mut r);
            let o = s.step(k as u64 + 1, &y, &r, None).expect("step");
            sim.advance(&o.u).expect("advance");
            (o.slack_max, o.active_rate_bounds, o.active_output_bounds)
        })
        .collect()
}

#[test]
fn tracking_with_limits_reports_violations_that_match_the_traces() {
    let ctrl = limits_controller();
    let p = params();
    let rep = study::tracking(Arc::clone(&ctrl), &p, &keep_going).expect("tracking");
    let steps = rep.time.len();
    assert_eq!(steps, 101);
    assert_eq!(rep.rate_bounds, ctrl.spec.rate_bounds);
    assert_eq!(rep.output_bounds, ctrl.spec.output_bounds);
    let m: Vec<LimitMetrics> = rep
        .runs
        .iter()
        .map(|run| check_against_traces(&rep, run, steps))
        .collect();
    let (naive, clipped, qp) = (&m[0], &m[1], &m[2]);
    for (name, l) in [("naive", naive), ("clipped", clipped), ("qp", qp)] {
        println!(
            "{name}: x beyond ±{POSITION} by {:.4} m in {} samples; Δu excess commanded {:.3e} / \
             {:.3e} ({} / {} samples), applied {:.3e} / {:.3e}; slack max {:.4}, mean {:.4}; \
             rate active in {}, output active in {}",
            l.outputs[0].max_violation,
            l.outputs[0].violating_samples,
            l.rates[0].max_excess_commanded,
            l.rates[1].max_excess_commanded,
            l.rates[0].excess_samples_commanded,
            l.rates[1].excess_samples_commanded,
            l.rates[0].max_excess_applied,
            l.rates[1].max_excess_applied,
            l.largest_slack,
            l.mean_slack,
            l.rate_active_samples,
            l.output_active_samples
        );
    }
    // The naive law knows no rate limit: it moves faster than ±0.15 per sample.
    assert!(naive.rates.iter().any(|r| r.max_excess_commanded > 1e-3));
    assert!(naive.rates.iter().any(|r| r.excess_samples_commanded > 0));
    // The clipped law and the QP keep every increment within the limits (round-off only) ...
    for l in [clipped, qp] {
        for r in &l.rates {
            assert!(r.max_excess_commanded <= 1e-12, "{r:?}");
            assert_eq!(r.excess_samples_commanded, 0);
            assert_eq!(r.excess_samples_applied, 0);
        }
    }
    // ... and both run into them.
    assert!(clipped.rate_active_samples > 0 && qp.rate_active_samples > 0);
    // Only the QP plans with the soft position limit: it reports slack and active output rows;
    // the LS laws report none.
    assert!(qp.largest_slack > 0.0 && qp.output_active_samples > 0);
    for l in [naive, clipped] {
        assert_eq!(l.largest_slack, 0.0);
        assert_eq!(l.output_active_samples, 0);
    }
    // The reference itself leaves ±1.6 m (the leg goes to 4 m), so every law violates it.
    assert!(rep.reference[0].iter().any(|&x| x > POSITION));
    for l in &m {
        assert!(l.outputs[0].violating_samples > 0);
        // output 1 has no finite limit
        assert_eq!(l.outputs[1].max_violation, 0.0);
    }

    // The recorded per-sample reports are the session's own.
    let hand = by_hand(&ctrl, &p, steps);
    for (k, &(s, ar, ao)) in hand.iter().enumerate() {
        assert_eq!(qp.slack_max[k], s, "slack at {k}");
        assert_eq!(qp.active_rate_bounds[k], ar, "active rate at {k}");
        assert_eq!(qp.active_output_bounds[k], ao, "active output at {k}");
    }

    // The report survives JSON (±∞ sides as null) unchanged.
    let json = serde_json::to_string(&rep).expect("serialises");
    assert!(
        json.contains("\"lower\":[-1.6,null]"),
        "the unbounded side is null"
    );
    let back: TrackingReport = serde_json::from_str(&json).expect("parses");
    assert_eq!(back, rep);
}

#[test]
fn a_controller_without_limits_gives_no_limit_metrics() {
    let ctrl = Arc::new(
        tuning::tune_without_sweep(
            &quadrotor::plant(),
            &quadrotor::spec(WeightPreset::InputDisturbance),
        )
        .expect("quadrotor tunes"),
    );
    let mut p = params();
    p.solvers = vec![SolverKind::UnconstrainedClipped];
    p.duration = Some(1.0);
    let rep = study::tracking(ctrl, &p, &keep_going).expect("tracking");
    assert!(rep.rate_bounds.is_none() && rep.output_bounds.is_none());
    assert!(rep.runs[0].limits.is_none());
    let json = serde_json::to_string(&rep).expect("serialises");
    assert!(!json.contains("rate_bounds") && !json.contains("\"limits\""));
}
