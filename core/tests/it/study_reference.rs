//! The jerk-limited references (Lambrechts, Boerlage & Steinbuch 2005): limits hold, waypoints are
//! reached and held during the dwells, the preview has the MPC's layout.

use ltrmpc::reference::{
    quadrotor_reference, JerkProfile, MotionLimits, Reference, ReferenceSpec, StepChange,
    WaypointPath,
};

const TOL: f64 = 1e-9;

fn limits(v: f64, a: f64, j: f64) -> MotionLimits {
    MotionLimits {
        velocity: v,
        acceleration: a,
        jerk: j,
    }
}

/// Check a profile on a fine grid: limits, monotone position, rest at both ends, consistency of
/// s, v, a by the trapezoidal rule; returns (max |v|, max |a|).
fn check_profile(p: &JerkProfile, lim: &MotionLimits) -> (f64, f64) {
    let t_end = p.duration();
    let n = 20_000;
    let dt = t_end / n as f64;
    let (mut vmax, mut amax) = (0.0_f64, 0.0_f64);
    let mut prev = p.eval(0.0);
    assert_eq!(prev.s, 0.0);
    for k in 1..=n {
        let q = p.eval(k as f64 * dt);
        assert!(
            q.v.abs() <= lim.velocity * (1.0 + TOL),
            "v = {} at step {k}",
            q.v
        );
        assert!(q.a.abs() <= lim.acceleration * (1.0 + TOL), "a = {}", q.a);
        assert!(q.j.abs() <= lim.jerk * (1.0 + TOL), "j = {}", q.j);
        assert!(q.s >= prev.s - TOL, "position goes back at step {k}");
        // s' = v, v' = a (trapezoid; error O(dt³·j))
        let ds = (q.v + prev.v) / 2.0 * dt;
        assert!(
            (q.s - prev.s - ds).abs() <= 1e-6 * dt + lim.jerk * dt.powi(3),
            "s and v inconsistent at step {k}"
        );
        let dv = (q.a + prev.a) / 2.0 * dt;
        assert!(
            (q.v - prev.v - dv).abs() <= 1e-9 + lim.jerk * dt * dt,
            "v and a inconsistent at step {k}"
        );
        vmax = vmax.max(q.v.abs());
        amax = amax.max(q.a.abs());
        prev = q;
    }
    let end = p.eval(t_end);
    assert!((end.s - p.distance).abs() <= 1e-12 * p.distance.max(1.0));
    assert_eq!((end.v, end.a), (0.0, 0.0));
    // just before the end the profile is continuous with the end state
    let near = p.eval(t_end - 1e-9);
    assert!((near.s - p.distance).abs() <= 1e-9);
    assert!(near.v.abs() <= 1e-6 && near.a.abs() <= 1e-6);
    (vmax, amax)
}

#[test]
fn profile_cases_respect_the_limits_and_reach_them_where_they_should() {
    // full 7-phase: v and a reached
    let lim = limits(0.5, 0.5, 1.0);
    let p = JerkProfile::plan(2.0, &lim).unwrap();
    assert!(p.t_a > 0.0 && p.t_v > 0.0);
    let (v, a) = check_profile(&p, &lim);
    assert!(
        (v - 0.5).abs() <= 1e-9 && (a - 0.5).abs() <= 1e-9,
        "v {v}, a {a}"
    );
    // a not reached because of v: v < a²/j
    let lim = limits(0.2, 1.0, 1.0);
    let p = JerkProfile::plan(3.0, &lim).unwrap();
    assert_eq!(p.t_a, 0.0);
    let (v, a) = check_profile(&p, &lim);
    assert!((v - 0.2).abs() <= 1e-9, "v {v}");
    // the peak is a corner: the grid (dt ≈ 8e-4 s) sees it within ĵ·dt
    assert!((a - (0.2_f64).sqrt()).abs() <= 2e-3 && a < 1.0, "a {a}");
    // v not reached, a reached
    let lim = limits(5.0, 0.5, 1.0);
    let p = JerkProfile::plan(2.0, &lim).unwrap();
    assert!(p.t_v == 0.0 && p.t_a > 0.0);
    let (v, a) = check_profile(&p, &lim);
    assert!(v < 5.0 && (a - 0.5).abs() <= 1e-9);
    // neither reached (short distance): pure jerk phases, t_j = (L/2j)^(1/3)
    let lim = limits(5.0, 5.0, 1.0);
    let p = JerkProfile::plan(0.1, &lim).unwrap();
    assert!(p.t_v == 0.0 && p.t_a == 0.0);
    assert!((p.t_j - (0.05_f64).cbrt()).abs() <= 1e-12);
    check_profile(&p, &lim);
    // zero distance
    let p = JerkProfile::plan(0.0, &lim).unwrap();
    assert_eq!(p.duration(), 0.0);
}

#[test]
fn profile_is_time_optimal_against_the_limits_within_its_class() {
    // Travel time of the full 7-phase case in closed form: T = L/v̂ + v̂/â + â/ĵ.
    let lim = limits(0.5, 0.5, 1.0);
    let p = JerkProfile::plan(2.0, &lim).unwrap();
    let t = 2.0 / 0.5 + 0.5 / 0.5 + 0.5 / 1.0;
    assert!((p.duration() - t).abs() <= 1e-12, "{} vs {t}", p.duration());
}

fn divided_differences_within(values: &[Vec<f64>], ts: f64, lim: &MotionLimits) -> [f64; 3] {
    let dim = values[0].len();
    let mut worst = [0.0_f64; 3];
    for i in 0..dim {
        let x: Vec<f64> = values.iter().map(|r| r[i]).collect();
        let d1: Vec<f64> = x.windows(2).map(|w| (w[1] - w[0]) / ts).collect();
        let d2: Vec<f64> = d1.windows(2).map(|w| (w[1] - w[0]) / ts).collect();
        let d3: Vec<f64> = d2.windows(2).map(|w| (w[1] - w[0]) / ts).collect();
        let m = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        worst[0] = worst[0].max(m(&d1) / lim.velocity);
        worst[1] = worst[1].max(m(&d2) / lim.acceleration);
        worst[2] = worst[2].max(m(&d3) / lim.jerk);
    }
    worst
}

#[test]
fn quadrotor_references_respect_the_limits_and_reach_every_waypoint() {
    for aggressive in [false, true] {
        let spec = quadrotor_reference(aggressive);
        let ReferenceSpec::Waypoints {
            points,
            limits: lim,
            dwell,
        } = &spec
        else {
            panic!("waypoints expected");
        };
        let path = WaypointPath::plan(points, lim, *dwell, "reference.waypoints").unwrap();
        // fine grid: the path speed, acceleration and jerk (norms over the axes) within the limits
        let t_end = path.duration();
        let n = 40_000;
        for k in 0..=n {
            let q = path.eval(k as f64 * t_end / n as f64);
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(norm(&q.velocity) <= lim.velocity * (1.0 + TOL));
            assert!(norm(&q.acceleration) <= lim.acceleration * (1.0 + TOL));
            assert!(norm(&q.jerk) <= lim.jerk * (1.0 + TOL));
        }
        // each waypoint is reached and held for the whole dwell
        for (i, seg) in path.segments.iter().enumerate() {
            let arrive = seg.start_time + seg.profile.duration();
            for f in [0.0, 0.25, 0.5, 0.99] {
                let q = path.eval(arrive + f * dwell);
                for (c, (&pc, &wc)) in q.position.iter().zip(&points[i + 1]).enumerate() {
                    assert!(
                        (pc - wc).abs() <= 1e-12,
                        "waypoint {} axis {c}: {pc} vs {wc}",
                        i + 1
                    );
                }
                assert!(q.velocity.iter().all(|v| *v == 0.0));
            }
            // before the move, at the previous waypoint
            let q = path.eval(seg.start_time - 0.5 * dwell);
            assert_eq!(q.position, points[i]);
        }
        // sampled at Ts: divided differences are averages of the derivatives, so within the limits
        let ts = 0.06;
        let r = Reference::build(&spec, ts).unwrap();
        let worst = divided_differences_within(&r.values, ts, lim);
        println!(
            "aggressive = {aggressive}: {} samples ({:.2} s); sampled |Δr|/v̂, |Δ²r|/â, |Δ³r|/ĵ = {:.4}, {:.4}, {:.4}",
            r.len(),
            r.duration(),
            worst[0],
            worst[1],
            worst[2]
        );
        assert!(worst.iter().all(|w| *w <= 1.0 + 1e-6), "{worst:?}");
        assert!(worst[0] > 0.95, "the velocity limit is used");
        assert_eq!(r.values.last().unwrap(), &points[points.len() - 1]);
        assert_eq!(r.dim(), 2);
    }
}

#[test]
fn preview_has_the_mpc_layout_and_is_held_at_the_end() {
    let spec = ReferenceSpec::Series {
        values: (0..5).map(|k| vec![k as f64, -(k as f64)]).collect(),
    };
    let r = Reference::build(&spec, 0.1).unwrap();
    assert_eq!(r.preview(0, 3), vec![1.0, -1.0, 2.0, -2.0, 3.0, -3.0]);
    assert_eq!(r.preview(3, 3), vec![4.0, -4.0, 4.0, -4.0, 4.0, -4.0]);
    assert_eq!(r.at(100), &[4.0, -4.0]);
}

#[test]
fn steps_switch_at_the_first_sample_at_or_after_their_time() {
    let spec = ReferenceSpec::Steps {
        initial: vec![0.0],
        steps: vec![
            StepChange {
                time: 0.25,
                value: vec![2.0],
            },
            StepChange {
                time: 0.1,
                value: vec![1.0],
            },
        ],
        duration: 0.5,
    };
    let r = Reference::build(&spec, 0.1).unwrap();
    let v: Vec<f64> = r.values.iter().map(|x| x[0]).collect();
    assert_eq!(v, vec![0.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
}

#[test]
fn malformed_references_name_the_field() {
    let bad = |spec: ReferenceSpec, field: &str| {
        let e = Reference::build(&spec, 0.06).unwrap_err();
        assert_eq!(e.field, field, "{e}");
    };
    let lim = limits(1.0, 1.0, 1.0);
    bad(
        ReferenceSpec::Waypoints {
            points: vec![vec![0.0, 0.0], vec![f64::NAN, 1.0]],
            limits: lim,
            dwell: 1.0,
        },
        "reference.waypoints.points[1][0]",
    );
    bad(
        ReferenceSpec::Waypoints {
            points: vec![vec![0.0, 0.0], vec![1.0]],
            limits: lim,
            dwell: 1.0,
        },
        "reference.waypoints.points[1]",
    );
    bad(
        ReferenceSpec::Waypoints {
            points: vec![vec![0.0]],
            limits: limits(1.0, -1.0, 1.0),
            dwell: 1.0,
        },
        "reference.waypoints.limits.acceleration",
    );
    bad(
        ReferenceSpec::Waypoints {
            points: vec![vec![0.0]],
            limits: lim,
            dwell: -1.0,
        },
        "reference.waypoints.dwell",
    );
    bad(
        ReferenceSpec::Steps {
            initial: vec![0.0],
            steps: vec![],
            duration: -2.0,
        },
        "reference.steps.duration",
    );
    bad(
        ReferenceSpec::Series { values: vec![] },
        "reference.series.values",
    );
    let e = Reference::build(
        &ReferenceSpec::Series {
            values: vec![vec![1.0]],
        },
        f64::NAN,
    )
    .unwrap_err();
    assert_eq!(e.field, "sample_time");
}
