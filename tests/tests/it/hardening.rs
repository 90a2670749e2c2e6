//! Hardening II, the tuning side: a request that once kept its tuning slot for minutes, a tuning
//! past its deadline, identical concurrent tunings, and the memory-bounded controller cache.

use std::sync::Arc;
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use ltrmpc_server::service::{LtrMpcService, ServerConfig};
use ltrmpc_tests::{kalman_request, quadrotor_request, temp_dir};
use prost::Message;
use tonic::{Code, Request};

fn service(tune_timeout: Duration, tune_concurrency: usize, cache_bytes: u64) -> LtrMpcService {
    LtrMpcService::new(ServerConfig {
        data_dir: temp_dir("hardening"),
        tune_timeout,
        tune_concurrency,
        max_cache_bytes: cache_bytes,
        ..ServerConfig::default()
    })
    .expect("service")
}

/// Wait (up to `limit`) until no tuning holds a permit; the time it took.
async fn slots_free(svc: &LtrMpcService, limit: Duration) -> Option<Duration> {
    let t = Instant::now();
    while t.elapsed() < limit {
        if svc.tunings_in_flight() == 0 {
            return Some(t.elapsed());
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    None
}

fn hang_request() -> pb::TuneRequest {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fixtures/repro/tune_hang_request.binpb"
    );
    let bytes = std::fs::read(path).expect("the recorded request");
    pb::TuneRequest::decode(&bytes[..]).expect("decodes")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_recorded_hang_is_answered_at_once_twice_and_the_server_tunes_after() {
    // The acceptance: sent twice with a 5 s tune timeout, both answered within 6 s, a
    // normal Tune right after succeeds, and no tuning keeps running.
    let svc = Arc::new(service(Duration::from_secs(5), 2, 1 << 30));
    let t = Instant::now();
    let (a, b) = tokio::join!(
        svc.tune(Request::new(hang_request())),
        svc.tune(Request::new(hang_request()))
    );
    let answered = t.elapsed();
    for r in [a, b] {
        let s = r.expect_err("refused");
        assert_eq!(s.code(), Code::InvalidArgument, "{s:?}");
        assert!(s.message().contains("plant.model.a"), "{}", s.message());
    }
    assert!(answered < Duration::from_secs(6), "{answered:?}");
    let ok = svc
        .tune(Request::new(quadrotor_request(
            pb::WeightPreset::InputDisturbance,
        )))
        .await
        .expect("the quadrotor tunes right after");
    assert!(!ok.into_inner().controller_id.is_empty());
    assert!(slots_free(&svc, Duration::from_secs(10)).await.is_some());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tuning_past_its_deadline_stops_and_frees_its_slot() {
    // n = 64, l = 32, N = 400 takes about 5 s (docs/operations.md); with a 1 s timeout and one
    // tuning slot, it answers DEADLINE_EXCEEDED and must give its slot back soon after — before
    // this change it ran to its end holding the slot, and the quadrotor Tune below timed out too.
    let svc = service(Duration::from_secs(1), 1, 1 << 30);
    let t = Instant::now();
    let big = svc
        .tune(Request::new(kalman_request(64, 2, 32, 400)))
        .await
        .expect_err("past its deadline");
    assert_eq!(big.code(), Code::DeadlineExceeded, "{big:?}");
    let freed = slots_free(&svc, Duration::from_secs(10))
        .await
        .expect("the slot is freed");
    // Stage granularity: the slot comes back well before the 5 s the whole tuning takes.
    assert!(
        t.elapsed() < Duration::from_secs(3),
        "slot freed {freed:?} after the answer ({:?} in all)",
        t.elapsed()
    );
    eprintln!(
        "deadline 1 s: slot free {:.2} s after the start",
        t.elapsed().as_secs_f64()
    );
    svc.tune(Request::new(quadrotor_request(
        pb::WeightPreset::InputDisturbance,
    )))
    .await
    .expect("the next tuning gets the slot");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identical_concurrent_tunings_run_once() {
    let svc = service(Duration::from_secs(60), 4, 1 << 30);
    let req = || Request::new(quadrotor_request(pb::WeightPreset::Inverse));
    let (a, b, c, d) = tokio::join!(
        svc.tune(req()),
        svc.tune(req()),
        svc.tune(req()),
        svc.tune(req())
    );
    let ids: Vec<String> = [a, b, c, d]
        .into_iter()
        .map(|r| r.expect("tunes").into_inner().controller_id)
        .collect();
    assert!(ids.iter().all(|i| *i == ids[0]), "{ids:?}");
    assert_eq!(
        svc.tunings_started(),
        1,
        "one tuning for four identical requests"
    );
    // identical refused requests share one answer too
    let mut bad = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = bad.spec.as_mut() {
        s.rho = 1e-300; // valid, but warned about; any distinct request would do
    }
    let (x, y) = tokio::join!(
        svc.tune(Request::new(bad.clone())),
        svc.tune(Request::new(bad))
    );
    assert_eq!(x.is_ok(), y.is_ok());
    assert_eq!(svc.tunings_started(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_controller_cache_stays_within_its_bound_and_evicted_ids_still_answer() {
    // Room for about two of these controllers: tuning four keeps the cache under its bound, and
    // every id (evicted ones re-tuned from the store) still answers GetController.
    let sizes = [
        (16, 2, 8, 60),
        (16, 2, 8, 61),
        (16, 2, 8, 62),
        (16, 2, 8, 63),
    ];
    let probe = service(Duration::from_secs(60), 2, 1 << 40);
    probe
        .tune(Request::new(kalman_request(16, 2, 8, 63)))
        .await
        .expect("tunes");
    let one = probe.cache().bytes();
    assert!(one > 1 << 20, "{one}");
    let bound = 2 * one + one / 2;
    let svc = service(Duration::from_secs(60), 2, bound);
    let mut ids = Vec::new();
    for (n, m, l, horizon) in sizes {
        let r = svc
            .tune(Request::new(kalman_request(n, m, l, horizon)))
            .await
            .expect("tunes");
        ids.push(r.into_inner().controller_id);
        assert!(
            svc.cache().bytes() <= bound,
            "{} > {bound}",
            svc.cache().bytes()
        );
    }
    assert!(svc.cache().len() <= 2, "{}", svc.cache().len());
    let before = svc.tunings_started();
    for id in &ids {
        svc.get_controller(Request::new(pb::GetControllerRequest {
            controller_id: id.clone(),
        }))
        .await
        .expect("every id answers");
        assert!(svc.cache().bytes() <= bound);
    }
    assert!(
        svc.tunings_started() > before,
        "evicted controllers were re-tuned"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_bounds_are_refused_before_the_numerics_with_their_field() {
    // ±inf and lower = upper used to be refused after the tuning, without a field path.
    let svc = service(Duration::from_secs(60), 2, 1 << 30);
    for (lower, upper, reason) in [
        (vec![-1.0, f64::NEG_INFINITY], vec![1.0, 1.0], "finite"),
        (vec![-1.0, 0.5], vec![1.0, 0.5], "below the upper limit"),
        (vec![-1.0, -1e200], vec![1.0, 1.0], "within"),
    ] {
        let mut req = quadrotor_request(pb::WeightPreset::Inverse);
        if let Some(s) = req.spec.as_mut() {
            s.bounds = Some(pb::InputBounds { lower, upper });
        }
        let e = svc.tune(Request::new(req)).await.expect_err("refused");
        assert_eq!(e.code(), Code::InvalidArgument);
        assert!(
            e.message().starts_with("spec.bounds[1]: ") && e.message().contains(reason),
            "{}",
            e.message()
        );
    }
    assert_eq!(svc.tunings_started(), 0, "refused before any tuning ran");
}
