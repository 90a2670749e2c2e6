//! Property suite of malformed and random requests (≥ 10,000 per run). Most go in process through
//! the real handlers of `LtrMpcService` (the `LtrMpc` trait methods with a `tonic::Request`), a
//! share over loopback as raw bytes. Every request must be answered — `Ok`, or a status with a
//! non-empty message that is not `INTERNAL`/`UNKNOWN` (a caught panic answers `INTERNAL`) — within
//! a per-call deadline, and the server must keep serving. Deterministic by default; set
//! `LTRMPC_FUZZ_RANDOM=1` for a fresh seed.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{LtrMpcService, ServerConfig};
use ltrmpc_tests::{open_quadrotor_session, quadrotor_request, RawCodec, TestServer};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use prost::Message;
use tonic::{Code, Request, Status};

/// Deadline of one call.
const CALL_DEADLINE: Duration = Duration::from_secs(5);

// ---------------------------------------------------------------------------------------------
// strategies

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        12 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(1e-300),
        1 => Just(-1e-300),
        1 => Just(5e-324),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => any::<f64>(),
    ]
}

/// A positive scalar that is usually sensible (sample time, bandwidth, …), sometimes absurd.
fn scalar(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![8 => lo..hi, 2 => value()]
}

fn dim() -> impl Strategy<Value = u32> {
    prop_oneof![
        20 => 0u32..7,
        2 => 200u32..300,
        1 => Just(1_000_000),
        1 => Just(u32::MAX),
        1 => any::<u32>(),
    ]
}

fn values(max: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(value(), 0..max)
}

/// Limits of one step: each part present or not, of random lengths and values.
fn step_bounds() -> impl Strategy<Value = pb::StepBounds> {
    let lists = (values(4), values(4), values(4), values(4), values(4));
    (lists, 0u32..60, 0u32..60, 0u8..8).prop_map(|((a, b, c, d, w), first, last, mask)| {
        pb::StepBounds {
            input: (mask & 1 != 0).then_some(pb::InputBounds { lower: a, upper: b }),
            rate: (mask & 2 != 0).then(|| pb::InputRateBounds {
                lower: c.clone(),
                upper: d.clone(),
            }),
            output: (mask & 4 != 0).then_some(pb::OutputBounds {
                lower: c,
                upper: d,
                soft_weight: w,
                first_step: first,
                last_step: last,
            }),
        }
    })
}

/// Matrices of random declared shapes; the data usually matches the shape, sometimes not.
fn matrix() -> impl Strategy<Value = Option<pb::Matrix>> {
    let shaped = (dim(), dim()).prop_flat_map(|(r, c)| {
        let want = (r as usize).saturating_mul(c as usize);
        let exact = if want <= 2000 { want } else { 3 };
        let data = prop_oneof![
            3 => prop::collection::vec(value(), exact..=exact),
            1 => values(40),
        ];
        data.prop_map(move |data| {
            Some(pb::Matrix {
                rows: r,
                cols: c,
                data,
            })
        })
    });
    prop_oneof![1 => Just(None), 8 => shaped]
}

/// Mostly ordinary values, now and then an absurd one.
fn tame() -> impl Strategy<Value = f64> {
    prop_oneof![40 => -3.0..3.0f64, 4 => Just(0.0), 1 => value()]
}

/// An `r`×`c` matrix with the right amount of data (values mostly ordinary).
fn exact(r: usize, c: usize) -> impl Strategy<Value = Option<pb::Matrix>> {
    prop::collection::vec(tame(), r * c..=r * c).prop_map(move |data| {
        Some(pb::Matrix {
            rows: r as u32,
            cols: c as u32,
            data,
        })
    })
}

fn state_space() -> impl Strategy<Value = pb::StateSpace> {
    (matrix(), matrix(), matrix(), matrix()).prop_map(|(a, b, c, d)| pb::StateSpace { a, b, c, d })
}

fn horizon() -> impl Strategy<Value = u32> {
    prop_oneof![
        1 => Just(0u32),
        8 => 1u32..12,
        1 => 50u32..70,
        1 => Just(400),
        1 => Just(401),
        1 => Just(1_000_000),
        1 => Just(u32::MAX),
    ]
}

fn tables() -> impl Strategy<Value = Vec<pb::InputGainTable>> {
    prop::collection::vec(
        (values(6), values(6)).prop_map(|(abs_input, relative_gain)| pb::InputGainTable {
            abs_input,
            relative_gain,
        }),
        0..3,
    )
}

fn observer() -> impl Strategy<Value = Option<pb::ObserverDesign>> {
    let ls = (
        scalar(0.01, 5.0),
        -1i32..6,
        prop_oneof![2 => Just(0.0), 1 => value()],
        prop_oneof![2 => Just(0.0), 1 => value()],
        prop::option::of(state_space()),
    )
        .prop_map(|(bandwidth, preset, ib, gf, w1)| {
            pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                bandwidth,
                preset,
                integral_bandwidth: ib,
                gamma_factor: gf,
                w1,
                input_weight: None,
            })
        });
    let kalman = (matrix(), matrix(), -1i32..5).prop_map(|(q, r, d)| {
        pb::observer_design::Design::Kalman(pb::Kalman {
            process_noise: q,
            measurement_noise: r,
            disturbance: d,
        })
    });
    prop_oneof![
        1 => Just(None),
        1 => Just(Some(pb::ObserverDesign { design: None })),
        4 => ls.prop_map(|d| Some(pb::ObserverDesign { design: Some(d) })),
        3 => kalman.prop_map(|d| Some(pb::ObserverDesign { design: Some(d) })),
    ]
}

fn spec() -> impl Strategy<Value = Option<pb::TuningSpec>> {
    (
        scalar(0.01, 0.5),
        horizon(),
        scalar(0.0, 1.0),
        observer(),
        -1i32..5,
        -1i32..4,
        -1i32..4,
        prop::option::of(
            (values(4), values(4)).prop_map(|(lower, upper)| pb::InputBounds { lower, upper }),
        ),
    )
        .prop_map(|(ts, n, rho, obs, disc, form, est, bounds)| {
            Some(pb::TuningSpec {
                sample_time: ts,
                horizon: n,
                rho,
                observer: obs,
                discretization: disc,
                formulation: form,
                estimate: est,
                bounds,
                rate_bounds: None,
                output_bounds: None,
            })
        })
}

/// A spec that is usually valid (enums in range, sensible sample time and bandwidth).
fn tame_spec() -> impl Strategy<Value = Option<pb::TuningSpec>> {
    let enum_or = |hi: i32| prop_oneof![12 => 0..hi, 1 => -1i32..hi + 2];
    let ls = (0.05..3.0f64, enum_or(4), enum_or(2)).prop_map(|(bw, preset, k)| {
        pb::observer_design::Design::LoopShaping(pb::LoopShaping {
            bandwidth: bw,
            // custom W1 is not generated here: the wild requests cover it
            preset: if preset == 4 { 3 } else { preset },
            integral_bandwidth: if k == 1 { 0.3 * bw } else { 0.0 },
            gamma_factor: if k == 1 { 1.5 } else { 0.0 },
            w1: None,
            input_weight: None,
        })
    });
    let kalman = enum_or(4).prop_map(|d| {
        pb::observer_design::Design::Kalman(pb::Kalman {
            process_noise: None,
            measurement_noise: None,
            disturbance: d,
        })
    });
    (
        prop_oneof![12 => 0.01..0.3f64, 1 => value()],
        1u32..10,
        prop_oneof![8 => 0.0..1.0f64, 1 => value()],
        prop_oneof![3 => ls, 2 => kalman],
        enum_or(4),
        enum_or(3),
        enum_or(3),
    )
        .prop_map(|(ts, n, rho, design, disc, form, est)| {
            Some(pb::TuningSpec {
                sample_time: ts,
                horizon: n,
                rho,
                observer: Some(pb::ObserverDesign {
                    design: Some(design),
                }),
                discretization: disc,
                formulation: form,
                estimate: est,
                bounds: None,
                rate_bounds: None,
                output_bounds: None,
            })
        })
}

/// Anything: random shapes everywhere.
fn wild_tune() -> impl Strategy<Value = pb::TuneRequest> {
    (
        prop::option::of(state_space()),
        matrix(),
        matrix(),
        tables(),
        prop_oneof![1 => Just(None), 8 => spec()],
        any::<bool>(),
    )
        .prop_map(|(model, cm, cc, input_gain, spec, plant)| pb::TuneRequest {
            plant: plant.then_some(pb::Plant {
                model,
                measured_output: cm,
                controlled_output: cc,
                input_gain,
                ..Default::default()
            }),
            spec,
        })
}

/// Consistent shapes (n ≤ 4, m ≤ 3, l ≤ 4) with random values: these reach the numerics.
fn shaped_tune() -> impl Strategy<Value = pb::TuneRequest> {
    (1usize..5, 1usize..4, 1usize..5)
        .prop_flat_map(|(n, m, l)| {
            (
                exact(n, n),
                exact(n, m),
                exact(l, n),
                prop::option::of(exact(l.min(2), n)),
                prop_oneof![1 => spec(), 3 => tame_spec()],
            )
        })
        .prop_map(|(a, b, c, cc, spec)| pb::TuneRequest {
            plant: Some(pb::Plant {
                model: Some(pb::StateSpace { a, b, c, d: None }),
                measured_output: None,
                controlled_output: cc.flatten(),
                input_gain: vec![],
                ..Default::default()
            }),
            spec: spec.map(|mut s| {
                s.horizon = s.horizon.clamp(1, 10);
                s
            }),
        })
}

/// The quadrotor with one thing changed (short horizon, so each tuning is quick).
fn mutated_quadrotor() -> impl Strategy<Value = pb::TuneRequest> {
    (0usize..14, value(), 0usize..36, 1u32..8, 1i32..5).prop_map(|(what, v, i, n, preset)| {
        let mut req = quadrotor_request(pb::WeightPreset::try_from(preset).unwrap_or_default());
        let plant = req.plant.as_mut().expect("plant");
        let spec = req.spec.as_mut().expect("spec");
        spec.horizon = n;
        let model = plant.model.as_mut().expect("model");
        let set = |m: &mut Option<pb::Matrix>| {
            if let Some(m) = m.as_mut() {
                let k = i % m.data.len().max(1);
                if let Some(x) = m.data.get_mut(k) {
                    *x = v;
                }
            }
        };
        match what {
            0 => set(&mut model.a),
            1 => set(&mut model.b),
            2 => set(&mut model.c),
            3 => set(&mut plant.controlled_output),
            4 => spec.sample_time = v,
            5 => spec.rho = v,
            6 => {
                if let Some(pb::observer_design::Design::LoopShaping(ls)) =
                    spec.observer.as_mut().and_then(|o| o.design.as_mut())
                {
                    ls.bandwidth = v;
                }
            }
            7 => {
                if let Some(pb::observer_design::Design::LoopShaping(ls)) =
                    spec.observer.as_mut().and_then(|o| o.design.as_mut())
                {
                    ls.gamma_factor = v;
                    ls.integral_bandwidth = v.abs();
                }
            }
            8 => {
                if let Some(t) = plant.input_gain.get_mut(i % 2) {
                    let k = i % t.relative_gain.len().max(1);
                    if let Some(x) = t.relative_gain.get_mut(k) {
                        *x = v;
                    }
                }
            }
            9 => {
                spec.bounds = Some(pb::InputBounds {
                    lower: vec![-v.abs(), v],
                    upper: vec![v.abs(), v],
                })
            }
            10 => spec.formulation = pb::Formulation::Regulator as i32,
            11 => {
                spec.rate_bounds = Some(pb::InputRateBounds {
                    lower: vec![-v.abs(), v],
                    upper: vec![v.abs(), v.abs() + v],
                })
            }
            12 => {
                spec.output_bounds = Some(pb::OutputBounds {
                    lower: vec![v, -v.abs()],
                    upper: vec![v.abs(), v],
                    soft_weight: vec![v; i % 3],
                    first_step: (i % 10) as u32,
                    last_step: n + (i % 3) as u32,
                })
            }
            _ => spec.estimate = pb::EstimateForm::Predicted as i32,
        }
        req
    })
}

/// Random bytes, or an encoded request with one change: a byte flipped, the end cut off, bytes
/// appended, or a slice repeated (protobuf merges repeated fields and messages).
fn bytes_of(encoded: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let len = encoded.len().max(1);
    prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..200),
        4 => (Just(encoded), 0usize..4, 0..len, 0..len, any::<u8>(),
              prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(mut b, kind, i, j, x, tail)| {
                let (lo, hi) = (i.min(j), i.max(j));
                match kind {
                    0 => {
                        if let Some(v) = b.get_mut(i) {
                            *v ^= x.max(1);
                        }
                    }
                    1 => b.truncate(i),
                    2 => b.extend(tail),
                    _ => {
                        let slice = b.get(lo..hi).map(<[u8]>::to_vec).unwrap_or_default();
                        b.extend(slice);
                    }
                }
                b
            }),
    ]
}

// ---------------------------------------------------------------------------------------------
// the harness

/// Counts of the answers by code.
#[derive(Default)]
struct Tally {
    requests: AtomicU64,
    codes: Mutex<BTreeMap<String, u64>>,
    printed: Mutex<BTreeMap<String, u64>>,
}

impl Tally {
    /// Print the answers since the last report.
    fn report(&self, phase: &str, since: Instant) {
        let codes = self.codes.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let mut printed = self.printed.lock().unwrap_or_else(|p| p.into_inner());
        let diff: BTreeMap<&String, u64> = codes
            .iter()
            .map(|(k, v)| (k, v - printed.get(k).copied().unwrap_or(0)))
            .filter(|(_, v)| *v > 0)
            .collect();
        println!(
            "{phase}: {} answers in {:?}: {diff:?}",
            diff.values().sum::<u64>(),
            since.elapsed()
        );
        *printed = codes;
    }

    /// Count an answer without judging its code.
    fn record_any<T>(&self, r: &Result<T, Status>) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        let key = match r {
            Ok(_) => "OK".to_string(),
            Err(s) => format!("{:?}", s.code()),
        };
        *self
            .codes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .entry(key)
            .or_default() += 1;
    }

    fn record<T>(&self, what: &str, r: &Result<T, Status>) -> Result<(), TestCaseError> {
        self.record_any(r);
        if let Err(s) = r {
            prop_assert!(
                !s.message().is_empty(),
                "{what}: {:?} with an empty message",
                s.code()
            );
            prop_assert!(
                !matches!(s.code(), Code::Internal | Code::Unknown),
                "{what}: {:?}: {} (a panic or an unexpected failure)",
                s.code(),
                s.message()
            );
        }
        Ok(())
    }
}

/// Run `fut` under the per-call deadline.
async fn timed<T>(
    what: &str,
    fut: impl std::future::Future<Output = Result<tonic::Response<T>, Status>>,
) -> Result<Result<T, Status>, TestCaseError> {
    let start = Instant::now();
    match tokio::time::timeout(CALL_DEADLINE, fut).await {
        Ok(r) => Ok(r.map(|r| r.into_inner())),
        Err(_) => Err(TestCaseError::fail(format!(
            "{what}: no answer within {CALL_DEADLINE:?} (started {:?} ago)",
            start.elapsed()
        ))),
    }
}

fn runner(cases: u32) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    };
    if std::env::var_os("LTRMPC_FUZZ_RANDOM").is_some() {
        TestRunner::new(config)
    } else {
        TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

/// A data directory in memory when possible: thousands of accepted tunings each commit to the
/// store, and the point here is the handlers, not the disk.
fn fast_dir(tag: &str) -> std::path::PathBuf {
    let shm = std::path::Path::new("/dev/shm");
    if shm.is_dir() {
        let d = shm.join(format!("ltrmpc-{tag}-{}", std::process::id()));
        if std::fs::create_dir_all(&d).is_ok() {
            return d;
        }
    }
    ltrmpc_tests::temp_dir(tag)
}

struct Fixture {
    svc: Arc<LtrMpcService>,
    tracking_id: String,
    regulator_id: String,
}

fn fixture(rt: &tokio::runtime::Runtime, dir: &std::path::Path) -> Fixture {
    let svc = Arc::new(
        LtrMpcService::new(ServerConfig {
            data_dir: dir.to_path_buf(),
            tune_timeout: CALL_DEADLINE,
            ..ServerConfig::default()
        })
        .expect("service"),
    );
    let (tracking_id, regulator_id) = rt.block_on(async {
        let t = svc
            .tune(Request::new(quadrotor_request(pb::WeightPreset::Inverse)))
            .await
            .expect("quadrotor tunes")
            .into_inner()
            .controller_id;
        let mut reg = quadrotor_request(pb::WeightPreset::InputDisturbance);
        if let Some(s) = reg.spec.as_mut() {
            s.formulation = pb::Formulation::Regulator as i32;
        }
        let r = svc
            .tune(Request::new(reg))
            .await
            .expect("regulator tunes")
            .into_inner()
            .controller_id;
        (t, r)
    });
    Fixture {
        svc,
        tracking_id,
        regulator_id,
    }
}

#[test]
fn ten_thousand_malformed_requests_all_answer_a_status_in_time() {
    let started = Instant::now();
    let rt = runtime();
    let dir = fast_dir("fuzz");
    let fx = fixture(&rt, &dir);
    let tally = Tally::default();
    let svc = &fx.svc;

    // 1. Tune: anything, consistent shapes with random values, and the mutated quadrotor.
    let tune = |req: pb::TuneRequest| -> Result<(), TestCaseError> {
        rt.block_on(async {
            let r = timed("tune", svc.tune(Request::new(req))).await?;
            tally.record("tune", &r)
        })
    };
    let mut t = Instant::now();
    runner(4000)
        .run(&wild_tune(), tune)
        .expect("wild tune requests");
    tally.report("wild tune", t);
    t = Instant::now();
    runner(2500)
        .run(&shaped_tune(), tune)
        .expect("shaped tune requests");
    tally.report("shaped tune", t);
    t = Instant::now();
    runner(800)
        .run(&mutated_quadrotor(), tune)
        .expect("mutated quadrotor");
    tally.report("mutated quadrotor", t);

    // 2. Sessions: open with random state, step with random sequence/lengths/values/solvers.
    t = Instant::now();
    let ids = [
        fx.tracking_id.clone(),
        fx.regulator_id.clone(),
        "ffffffffffffffffffffffffffffffff".to_string(),
        String::new(),
        "x".repeat(10_000),
    ];
    let open = (0usize..5, -1i32..5, values(14), values(4));
    runner(600)
        .run(&open, |(which, solver, x0, u0)| {
            rt.block_on(async {
                let req = pb::OpenSessionRequest {
                    controller_id: ids[which].clone(),
                    solver,
                    initial_state: x0,
                    previous_input: u0,
                    ..Default::default()
                };
                let r = timed("open_session", svc.open_session(Request::new(req))).await?;
                tally.record("open_session", &r)?;
                if let Ok(o) = r {
                    let step = pb::StepRequest {
                        session_id: o.session_id.clone(),
                        sequence: 1,
                        y_measured: vec![0.1, 0.0, -0.1, 0.0],
                        reference: if which == 0 { vec![0.5, 0.5] } else { vec![] },
                        solver: 0,
                        applied_input: Vec::new(),
                        bounds: None,
                    };
                    let r = timed("step", svc.step(Request::new(step))).await?;
                    tally.record("step after open", &r)?;
                    let close = pb::CloseSessionRequest {
                        session_id: o.session_id,
                    };
                    let r = timed("close", svc.close_session(Request::new(close))).await?;
                    prop_assert!(r.is_ok(), "an open session closes: {r:?}");
                    tally.record("close", &r)?;
                }
                Ok(())
            })
        })
        .expect("open requests");
    // A pool of long-lived sessions that random steps hit (they advance when a step succeeds).
    let pool: Vec<(String, bool)> = rt.block_on(async {
        let mut v = Vec::new();
        for (id, tracking) in [(&fx.tracking_id, true), (&fx.regulator_id, false)] {
            for solver in [
                pb::Solver::UnconstrainedLs,
                pb::Solver::ClarabelQp,
                pb::Solver::UnconstrainedClipped,
            ] {
                let req = pb::OpenSessionRequest {
                    controller_id: id.clone(),
                    solver: solver as i32,
                    ..Default::default()
                };
                let sid = svc
                    .open_session(Request::new(req))
                    .await
                    .expect("open pool session")
                    .into_inner()
                    .session_id;
                v.push((sid, tracking));
            }
        }
        v
    });
    let next: Mutex<Vec<u64>> = Mutex::new(vec![1; pool.len()]);
    let step = (
        0usize..pool.len() + 2,
        prop_oneof![6 => Just(None), 1 => any::<u64>().prop_map(Some), 1 => Just(Some(0))],
        prop_oneof![6 => prop::collection::vec(-1.0..1.0f64, 4..=4), 2 => values(8)],
        prop_oneof![
            3 => prop::collection::vec(-1.0..1.0f64, 2..=2),
            1 => Just(vec![]),
            1 => values(120),
            1 => prop::collection::vec(-1.0..1.0f64, 100..=100),
        ],
        prop_oneof![6 => Just(0i32), 1 => -1i32..6],
        prop_oneof![6 => Just(None), 1 => step_bounds().prop_map(Some)],
    );
    runner(1500)
        .run(&step, |(which, seq, y, mut reference, solver, bounds)| {
            rt.block_on(async {
                let (session_id, expected) = match pool.get(which) {
                    Some((sid, tracking)) => {
                        if !tracking && reference.len() == 2 {
                            reference.clear();
                        }
                        let n = next.lock().unwrap_or_else(|p| p.into_inner())[which];
                        (sid.clone(), Some(n))
                    }
                    None if which == pool.len() => ("no-such-session".to_string(), None),
                    None => (String::new(), None),
                };
                let sequence = seq.or(expected).unwrap_or(1);
                let req = pb::StepRequest {
                    session_id,
                    sequence,
                    y_measured: y,
                    reference,
                    solver,
                    applied_input: Vec::new(),
                    bounds: bounds.clone(),
                };
                let r = timed("step", svc.step(Request::new(req))).await?;
                tally.record("step", &r)?;
                match (&r, expected) {
                    (Ok(resp), Some(n)) => {
                        prop_assert_eq!(resp.sequence, n);
                        prop_assert!(resp.u.iter().all(|v| v.is_finite()));
                        next.lock().unwrap_or_else(|p| p.into_inner())[which] = n + 1;
                    }
                    (Ok(_), None) => prop_assert!(false, "a step on no session succeeded"),
                    // (malformed limits are refused before the sequence is looked at)
                    (Err(s), Some(n))
                        if sequence != n && (0..=4).contains(&solver) && bounds.is_none() =>
                    {
                        prop_assert_eq!(s.code(), Code::FailedPrecondition)
                    }
                    _ => {}
                }
                Ok(())
            })
        })
        .expect("step requests");
    tally.report("open and step", t);

    // 3. The other RPCs with random ids.
    t = Instant::now();
    let id = prop_oneof![
        Just(fx.tracking_id.clone()),
        "[0-9a-f]{32}",
        ".{0,40}",
        Just("y".repeat(100_000)),
    ];
    runner(300)
        .run(&id, |id| {
            rt.block_on(async {
                let g = pb::GetControllerRequest {
                    controller_id: id.clone(),
                };
                let r = timed("get_controller", svc.get_controller(Request::new(g))).await?;
                if id == fx.tracking_id {
                    prop_assert!(r.is_ok());
                }
                tally.record("get_controller", &r)?;
                let c = pb::CloseSessionRequest {
                    session_id: id.clone(),
                };
                let r = timed("close_session", svc.close_session(Request::new(c))).await?;
                prop_assert!(r.is_err(), "no session has that id");
                tally.record("close_session", &r)?;
                if id != fx.tracking_id {
                    // (the Study RPC's request gains fields with the studies issue)
                    #[allow(clippy::needless_update)]
                    let s = pb::StudyRequest {
                        controller_id: id,
                        ..Default::default()
                    };
                    let r = timed("study", svc.study(Request::new(s))).await?;
                    let r = r.map(|_| ());
                    tally.record("study", &r)?;
                }
                Ok(())
            })
        })
        .expect("id requests");
    tally.report("ids", t);
    t = Instant::now();

    // 4. Bytes decoded as each request message (what the gRPC layer would hand the handlers).
    let tune_bytes = quadrotor_request(pb::WeightPreset::Inverse).encode_to_vec();
    let step_bytes = pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: pool[0].0.clone(),
        sequence: 3,
        y_measured: vec![0.1; 4],
        reference: vec![0.2; 2],
        solver: 2,
    }
    .encode_to_vec();
    let open_bytes = pb::OpenSessionRequest {
        controller_id: fx.tracking_id.clone(),
        solver: 1,
        initial_state: vec![0.5; 10],
        previous_input: vec![0.1; 2],
        ..Default::default()
    }
    .encode_to_vec();
    let raw = (0usize..3).prop_flat_map(move |k| {
        let base = [&tune_bytes, &step_bytes, &open_bytes][k].clone();
        (Just(k), bytes_of(base))
    });
    let undecodable = AtomicU64::new(0);
    runner(700)
        .run(&raw, |(k, bytes)| {
            rt.block_on(async {
                match k {
                    0 => {
                        if let Ok(mut req) = pb::TuneRequest::decode(bytes.as_slice()) {
                            if let Some(s) = req.spec.as_mut() {
                                s.horizon = s.horizon.min(10);
                            }
                            let r = timed("tune (decoded)", svc.tune(Request::new(req))).await?;
                            tally.record("tune (decoded)", &r)?;
                        } else {
                            undecodable.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    1 => {
                        if let Ok(req) = pb::StepRequest::decode(bytes.as_slice()) {
                            let r = timed("step (decoded)", svc.step(Request::new(req))).await?;
                            tally.record("step (decoded)", &r)?;
                        } else {
                            undecodable.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    _ => {
                        if let Ok(req) = pb::OpenSessionRequest::decode(bytes.as_slice()) {
                            let r = timed("open (decoded)", svc.open_session(Request::new(req)))
                                .await?;
                            tally.record("open (decoded)", &r)?;
                            if let Ok(o) = r {
                                let c = pb::CloseSessionRequest {
                                    session_id: o.session_id,
                                };
                                let _ = svc.close_session(Request::new(c)).await;
                            }
                        } else {
                            undecodable.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                Ok(())
            })
        })
        .expect("decoded bytes");
    tally.report("decoded bytes", t);
    println!(
        "({} of 700 byte strings did not decode: those are tonic's to refuse, over loopback)",
        undecodable.load(Ordering::Relaxed)
    );

    // Still serving: the fixture controller and a pool session work.
    rt.block_on(async {
        let g = pb::GetControllerRequest {
            controller_id: fx.tracking_id.clone(),
        };
        svc.get_controller(Request::new(g))
            .await
            .expect("still serving");
    });
    let n = tally.requests.load(Ordering::Relaxed);
    println!(
        "{n} requests in {:?}; answers by code: {:?}",
        started.elapsed(),
        tally.codes.lock().unwrap_or_else(|p| p.into_inner())
    );
    assert!(n >= 10_000, "only {n} requests");
    drop(fx);
    let _ = std::fs::remove_dir_all(dir);
}

// ---------------------------------------------------------------------------------------------
// over loopback: raw bytes as the body of every RPC, through tonic's own decoding

const METHODS: [&str; 6] = [
    "/ltrmpc.v1.LtrMpc/Tune",
    "/ltrmpc.v1.LtrMpc/GetController",
    "/ltrmpc.v1.LtrMpc/OpenSession",
    "/ltrmpc.v1.LtrMpc/Step",
    "/ltrmpc.v1.LtrMpc/CloseSession",
    "/ltrmpc.v1.LtrMpc/Control",
];

#[test]
fn raw_bytes_over_loopback_answer_a_status_and_the_server_stays_up() {
    let rt = runtime();
    let (srv, channel, sid) = rt.block_on(async {
        let srv = TestServer::start(ServerConfig {
            data_dir: fast_dir("fuzz-loopback"),
            ..ServerConfig::default()
        })
        .await;
        let mut c = ltrmpc_client::Client::connect(&srv.url(), None)
            .await
            .expect("connect");
        let (_, sid) = open_quadrotor_session(&mut c).await;
        let channel = tonic::transport::Endpoint::from_shared(srv.url())
            .expect("url")
            .connect()
            .await
            .expect("channel");
        (srv, channel, sid)
    });
    let step_bytes = pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid,
        sequence: 1,
        y_measured: vec![0.0; 4],
        reference: vec![0.0; 2],
        solver: 0,
    }
    .encode_to_vec();
    let tune_bytes = quadrotor_request(pb::WeightPreset::Static).encode_to_vec();
    let case = (0usize..METHODS.len()).prop_flat_map(move |k| {
        let base = if k == 0 {
            tune_bytes.clone()
        } else {
            step_bytes.clone()
        };
        (Just(k), prop::collection::vec(bytes_of(base), 1..4))
    });
    let tally = Tally::default();
    let t = Instant::now();
    runner(400)
        .run(&case, |(k, bodies)| {
            let channel = channel.clone();
            rt.block_on(async {
                let mut grpc = tonic::client::Grpc::new(channel);
                grpc.ready()
                    .await
                    .map_err(|e| TestCaseError::fail(format!("channel not ready: {e}")))?;
                let path = tonic::codegen::http::uri::PathAndQuery::from_static(METHODS[k]);
                let answer = async {
                    if k == 5 {
                        let stream = tokio_stream::iter(bodies);
                        let mut resp = grpc
                            .streaming(Request::new(stream), path, RawCodec)
                            .await?
                            .into_inner();
                        while resp.message().await?.is_some() {}
                        Ok(tonic::Response::new(()))
                    } else {
                        let body = bodies.into_iter().next().unwrap_or_default();
                        grpc.unary(Request::new(body), path, RawCodec)
                            .await
                            .map(|r| r.map(|_| ()))
                    }
                };
                let r = timed(METHODS[k], answer).await?;
                tally.record_any(&r);
                // A body that is not the message answers tonic's decode error, mapped to
                // INVALID_ARGUMENT by the server (INTERNAL is kept for caught panics); the
                // handlers' own answers are checked in process above.
                if let Err(s) = &r {
                    prop_assert!(!s.message().is_empty(), "{}: empty message", METHODS[k]);
                    prop_assert!(
                        !matches!(s.code(), Code::Unknown | Code::Unavailable | Code::Internal),
                        "{}: {:?} {} (a panic, or the connection failed)",
                        METHODS[k],
                        s.code(),
                        s.message()
                    );
                }
                Ok(())
            })
        })
        .expect("raw bodies");
    tally.report("raw bytes over loopback", t);
    rt.block_on(async {
        let mut c = ltrmpc_client::Client::connect(&srv.url(), None)
            .await
            .expect("connect after");
        c.tune(quadrotor_request(pb::WeightPreset::Inverse))
            .await
            .expect("still serving");
        srv.stop().await;
    });
}

/// A finite value of any magnitude up to ±f64::MAX: a mantissa in [1, 10) times 10^e, e uniform
/// in [−`e_max`, `e_max`] (so a matrix drawn with a small `e_max` stays within what the method
/// accepts and reaches the numerics), or an extreme.
fn huge_value(e_max: i32) -> impl Strategy<Value = f64> {
    let scaled = (1.0..10.0f64, -e_max..=e_max, any::<bool>()).prop_map(|(m, e, neg)| {
        let v = (m * 10f64.powi(e)).min(f64::MAX);
        if neg {
            -v
        } else {
            v
        }
    });
    prop_oneof![
        300 => scaled,
        1 => Just(f64::MAX),
        1 => Just(-f64::MAX),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(5e-324),
        1 => Just(1e150),
        1 => Just(-1.0000001e150),
    ]
}

/// An `r`×`c` matrix of [`huge_value`]s whose magnitude range is drawn per matrix (from ordinary
/// to ±1.7e308).
fn huge_matrix(r: usize, c: usize) -> impl Strategy<Value = Option<pb::Matrix>> {
    prop_oneof![
        3 => Just(2),
        3 => Just(20),
        2 => Just(60),
        2 => Just(100),
        2 => Just(150),
        1 => Just(160),
        1 => Just(308),
    ]
    .prop_flat_map(move |e_max| {
        prop::collection::vec(huge_value(e_max), r * c..=r * c).prop_map(move |data| {
            Some(pb::Matrix {
                rows: r as u32,
                cols: c as u32,
                data,
            })
        })
    })
}

/// Well-shaped plants with finite values of every magnitude, with a sensible spec whose scalars
/// are sometimes huge or tiny too.
fn huge_tune() -> impl Strategy<Value = pb::TuneRequest> {
    (1usize..5, 1usize..3, 1usize..4)
        .prop_flat_map(|(n, m, l)| {
            (
                huge_matrix(n, n),
                huge_matrix(n, m),
                huge_matrix(l, n),
                prop::option::of(huge_matrix(l.min(2), n)),
                tame_spec(),
                prop_oneof![4 => Just(None), 1 => huge_value(308).prop_map(Some)],
                0usize..4,
                Just(m),
            )
        })
        .prop_map(|(a, b, c, cc, mut spec, scalar, which, m)| {
            if let (Some(s), Some(v)) = (spec.as_mut(), scalar) {
                match which {
                    0 => s.sample_time = v.abs(),
                    1 => s.rho = v.abs(),
                    2 => {
                        if let Some(pb::observer_design::Design::LoopShaping(ls)) =
                            s.observer.as_mut().and_then(|o| o.design.as_mut())
                        {
                            ls.bandwidth = v.abs();
                        }
                    }
                    _ => {
                        s.bounds = Some(pb::InputBounds {
                            lower: vec![-v.abs(); m],
                            upper: vec![v.abs(); m],
                        })
                    }
                }
            }
            pb::TuneRequest {
                plant: Some(pb::Plant {
                    model: Some(pb::StateSpace { a, b, c, d: None }),
                    measured_output: None,
                    controlled_output: cc.flatten(),
                    input_gain: Vec::new(),
                    ..Default::default()
                }),
                spec,
            }
        })
}

#[test]
fn huge_finite_values_never_panic_and_every_tuning_answers_in_time() {
    // Hardening II: 10,000 structured cases with finite values up to ±1.7e308 (8,000 tunings,
    // 2,000 steps with huge measurements and references on open sessions): no panic (INTERNAL),
    // every answer within the per-call deadline (the tune timeout is 5 s here, as in the
    // issue's acceptance, and `timed` fails any call that takes longer).
    let started = Instant::now();
    let rt = runtime();
    let dir = fast_dir("fuzz-huge");
    let fx = fixture(&rt, &dir);
    let tally = Tally::default();
    let svc = &fx.svc;
    let t = Instant::now();
    runner(8000)
        .run(&huge_tune(), |req| {
            rt.block_on(async {
                let r = timed("tune", svc.tune(Request::new(req))).await?;
                tally.record("tune", &r)
            })
        })
        .expect("huge tune requests");
    tally.report("huge tune", t);
    let late = tally
        .codes
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .get("DeadlineExceeded")
        .copied();
    assert_eq!(late, None, "tunings past their deadline");

    let t = Instant::now();
    let pool: Vec<String> = rt.block_on(async {
        let mut v = Vec::new();
        for solver in [pb::Solver::UnconstrainedLs, pb::Solver::ClarabelQp] {
            let req = pb::OpenSessionRequest {
                controller_id: fx.tracking_id.clone(),
                solver: solver as i32,
                ..Default::default()
            };
            let o = svc.open_session(Request::new(req)).await.expect("opens");
            v.push(o.into_inner().session_id);
        }
        v
    });
    let next: Mutex<Vec<u64>> = Mutex::new(vec![1; pool.len()]);
    let step = (
        0usize..pool.len(),
        prop::collection::vec(huge_value(308), 4..=4),
        prop::collection::vec(huge_value(308), 2..=2),
    );
    runner(2000)
        .run(&step, |(which, y, reference)| {
            rt.block_on(async {
                let sequence = next.lock().unwrap_or_else(|p| p.into_inner())[which];
                let req = pb::StepRequest {
                    session_id: pool[which].clone(),
                    sequence,
                    y_measured: y,
                    reference,
                    solver: 0,
                    applied_input: Vec::new(),
                    bounds: None,
                };
                let r = timed("step", svc.step(Request::new(req))).await?;
                tally.record("step", &r)?;
                if let Ok(resp) = &r {
                    prop_assert!(resp.u.iter().all(|v| v.is_finite()), "{:?}", resp.u);
                    next.lock().unwrap_or_else(|p| p.into_inner())[which] = sequence + 1;
                }
                Ok(())
            })
        })
        .expect("huge steps");
    tally.report("huge steps", t);
    assert!(
        tally.requests.load(Ordering::Relaxed) >= 10_000,
        "{} requests",
        tally.requests.load(Ordering::Relaxed)
    );
    eprintln!("huge-value fuzz: {:.1} s", started.elapsed().as_secs_f64());
}
