//! Measurements behind the numbers of `docs/operations.md` (ignored: run them on purpose with
//! `cargo test -p ltrmpc-tests --test it measure:: -- --ignored --nocapture`). `MEASURE_CASES` overrides
//! the plant sizes: `n,m,l,N;n,m,l,N;…`; `MEASURE_SESSIONS=0` measures the tuning alone. The size
//! limits are lifted here, so that sizes beyond them can be measured too.

use std::time::Instant;

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{LtrMpcService, ServerConfig};
use ltrmpc_tests::{kalman_request as request, temp_dir};
use tonic::Request;

fn cases() -> Vec<(usize, usize, usize, u32)> {
    let default = "6,2,4,50;16,4,8,64;64,16,32,16;64,16,32,64;64,2,32,400";
    let s = std::env::var("MEASURE_CASES").unwrap_or_else(|_| default.into());
    s.split(';')
        .filter(|c| !c.is_empty())
        .map(|c| {
            let v: Vec<usize> = c
                .split(',')
                .map(|x| x.trim().parse().expect("number"))
                .collect();
            (v[0], v[1], v[2], v[3] as u32)
        })
        .collect()
}

/// A field of /proc/self/status in KiB: `VmRSS` (resident now) or `VmHWM` (peak resident).
fn status_kib(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Tune time, and per session: resident memory and step time, unconstrained and Clarabel, next
/// to the budget's estimate.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore]
async fn tune_time_and_session_memory() {
    let svc = LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("measure"),
        limits: ltrmpc_server::service::Limits {
            max_decision_variables: usize::MAX,
            max_qp_decision_variables: usize::MAX,
            ..Default::default()
        },
        tune_timeout: std::time::Duration::from_secs(3600),
        ..Default::default()
    })
    .expect("service");
    for (n, m, l, horizon) in cases() {
        let t = Instant::now();
        let r = svc.tune(Request::new(request(n, m, l, horizon))).await;
        let tuned = t.elapsed();
        let Ok(r) = r else {
            println!("n={n} m={m} l={l} N={horizon}: {:?}", r.err());
            continue;
        };
        let id = r.into_inner().controller_id;
        println!(
            "n={n} m={m} l={l} N={horizon} (N·m = {}): tuned in {tuned:.2?}, peak resident so far {} MiB",
            horizon as usize * m,
            status_kib("VmHWM") / 1024
        );
        if std::env::var("MEASURE_SESSIONS").is_ok_and(|v| v == "0") {
            continue;
        }
        for (solver, qp) in [
            (pb::Solver::UnconstrainedLs, false),
            (pb::Solver::ClarabelQp, true),
        ] {
            const K: usize = 4;
            let before = status_kib("VmRSS");
            let mut sids = Vec::new();
            for _ in 0..K {
                let req = pb::OpenSessionRequest {
                    controller_id: id.clone(),
                    solver: solver as i32,
                    ..Default::default()
                };
                let o = svc.open_session(Request::new(req)).await.expect("open");
                sids.push(o.into_inner().session_id);
            }
            let mut steps = Vec::new();
            for sid in &sids {
                for k in 1..=3u64 {
                    let y: Vec<f64> = (0..l)
                        .map(|i| 10.0 * ((i + k as usize) as f64).sin())
                        .collect();
                    let t = Instant::now();
                    svc.step(Request::new(pb::StepRequest {
                        applied_input: Vec::new(),
                        bounds: None,
                        session_id: sid.clone(),
                        sequence: k,
                        y_measured: y,
                        reference: vec![5.0; l],
                        solver: 0,
                    }))
                    .await
                    .expect("step");
                    steps.push(t.elapsed());
                }
            }
            let per = (status_kib("VmRSS").saturating_sub(before)) as f64 / K as f64 / 1024.0;
            let est = ltrmpc_server::service::limits::session_bytes(n, m, l, horizon as usize, qp)
                as f64
                / (1u64 << 20) as f64;
            steps.sort();
            println!(
                "  {solver:?}: {per:.2} MiB resident per session (estimate {est:.2} MiB); first step {:.2?}, median step {:.2?}",
                steps[steps.len() - 1],
                steps[steps.len() / 2]
            );
            // (left open: freed memory would be reused by the next measurement)
            drop(sids);
        }
    }
}

/// The per-step cost of the quadrotor example with its scheduled input gain B(u(k−1)) (the
/// condensed problem is rebuilt when u(k−1) changes) and without it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore]
async fn scheduled_quadrotor_step() {
    let svc = LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("measure-q"),
        ..Default::default()
    })
    .expect("service");
    for scheduled in [true, false] {
        let mut req = ltrmpc_tests::quadrotor_request(pb::WeightPreset::Inverse);
        if !scheduled {
            if let Some(p) = req.plant.as_mut() {
                p.input_gain.clear();
            }
        }
        let id = svc
            .tune(Request::new(req))
            .await
            .expect("tune")
            .into_inner()
            .controller_id;
        let open = pb::OpenSessionRequest {
            controller_id: id,
            solver: pb::Solver::UnconstrainedLs as i32,
            ..Default::default()
        };
        let sid = svc
            .open_session(Request::new(open))
            .await
            .expect("open")
            .into_inner()
            .session_id;
        let mut times = Vec::new();
        for k in 1..=2000u64 {
            let t = k as f64 * 0.06;
            let y = vec![0.05 * (0.7 * t).sin(), 0.0, 0.05 * (0.9 * t).cos(), 0.0];
            let start = Instant::now();
            svc.step(Request::new(pb::StepRequest {
                session_id: sid.clone(),
                sequence: k,
                y_measured: y,
                reference: vec![(0.3 * t).sin(), 0.5],
                solver: 0,
                applied_input: Vec::new(),
                bounds: None,
            }))
            .await
            .expect("step");
            times.push(start.elapsed());
        }
        times.sort();
        println!(
            "quadrotor, scheduled B(u): {scheduled}: median step {:.2?}, p99 {:.2?} (2000 steps, in process)",
            times[1000],
            times[1980]
        );
    }
}

/// Hardening II's cache acceptance: eight distinct large controllers (n = 64, m = 2, l = 32,
/// N = 400, Kalman; distinct ρ) tuned on a server whose cache holds `MEASURE_CACHE_MIB` (256),
/// then `GetController` on every id: the resident size after, against the cache bound plus the
/// peak of one tuning.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore]
async fn cache_bound_with_large_controllers() {
    let mib: u64 = std::env::var("MEASURE_CACHE_MIB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256);
    let svc = LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("measure-cache"),
        max_cache_bytes: mib << 20,
        ..Default::default()
    })
    .expect("service");
    let start = status_kib("VmRSS");
    let mut ids = Vec::new();
    for k in 0..8 {
        let mut req = request(64, 2, 32, 400);
        if let Some(s) = req.spec.as_mut() {
            s.rho = 0.01 * (1.0 + k as f64);
        }
        let t = Instant::now();
        let r = svc.tune(Request::new(req)).await.expect("tunes");
        ids.push(r.into_inner().controller_id);
        println!(
            "tune {k}: {:.2?}, resident {} MiB, cache {} controllers / {} MiB estimated",
            t.elapsed(),
            status_kib("VmRSS") >> 10,
            svc.cache().len(),
            svc.cache().bytes() >> 20
        );
    }
    for id in &ids {
        svc.get_controller(Request::new(pb::GetControllerRequest {
            controller_id: id.clone(),
        }))
        .await
        .expect("every id answers");
    }
    println!(
        "--max-cache-mib {mib}: resident {} MiB at the start, {} MiB after 8 tunings and 8 \
         GetController (peak {} MiB); cache {} controllers / {} MiB estimated",
        start >> 10,
        status_kib("VmRSS") >> 10,
        status_kib("VmHWM") >> 10,
        svc.cache().len(),
        svc.cache().bytes() >> 20
    );
}
