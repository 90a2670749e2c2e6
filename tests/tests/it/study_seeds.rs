//! Studies over noise seeds through the `Study` RPC: the per-seed figures with their mean and 95 %
//! interval arrive in the typed summaries and in the report JSON's `seeds` section, alike; a seed
//! count over the server's limit, both forms at once and a repeated seed are refused naming the
//! field.

use ltrmpc::study::{PredictionReport, SeedInterval, TrackingReport};
use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use ltrmpc_tests::{quadrotor_request, temp_dir, TestServer};
use tonic::Code;

use pb::study_request::Kind;
use pb::study_update::Update;

async fn report(
    client: &mut Client,
    id: &str,
    kind: Kind,
) -> Result<pb::StudyReport, tonic::Status> {
    let req = pb::StudyRequest {
        controller_id: id.to_string(),
        kind: Some(kind),
    };
    let mut stream = client.study(req).await.map_err(|e| match e {
        ClientError::Status(s) => s,
        other => panic!("expected a status, got {other}"),
    })?;
    let mut last = None;
    while let Some(u) = stream.message().await? {
        if let Some(Update::Report(r)) = u.update {
            last = Some(r);
        }
    }
    Ok(last.expect("one report"))
}

fn same(pb: &pb::SeedInterval, lib: &SeedInterval) {
    assert_eq!(pb.values, lib.values);
    assert_eq!((pb.mean, pb.low, pb.high), (lib.mean, lib.low, lib.high));
    assert!(pb.low < pb.mean && pb.mean < pb.high, "{pb:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn seeds_and_intervals_arrive_and_too_many_seeds_are_refused() {
    let srv = TestServer::start(ServerConfig {
        data_dir: temp_dir("study-seeds"),
        ..ServerConfig::default()
    })
    .await;
    let mut client = Client::connect(&srv.url(), None).await.expect("connect");
    let id = client
        .tune(quadrotor_request(pb::WeightPreset::InputDisturbance))
        .await
        .expect("quadrotor tunes")
        .controller_id;

    // prediction over 4 consecutive seeds
    let pred = |seed_count: u32, seeds: Vec<u64>| {
        Kind::Prediction(pb::PredictionStudy {
            designs: vec!["input_disturbance".into(), "kalman_nominal".into()],
            horizons: vec![0.6, 1.5],
            duration: Some(12.0),
            traces: Some(0),
            seed_count,
            seeds,
            ..Default::default()
        })
    };
    let r = report(&mut client, &id, pred(4, vec![]))
        .await
        .expect("prediction");
    let rep: PredictionReport = serde_json::from_str(&r.report_json).expect("PredictionReport");
    let s = rep.seeds.as_ref().expect("a seeds section");
    assert_eq!(
        s.seeds,
        vec![1, 2, 3, 4],
        "from the true plant's own seed (1)"
    );
    for (d, lib) in r.prediction_designs.iter().zip(&s.designs) {
        assert_eq!(d.position_rmse_seeds.len(), 2, "{}", d.design);
        for (a, b) in d.position_rmse_seeds.iter().zip(&lib.position_rmse) {
            same(a, b);
            assert_eq!(a.values.len(), 4);
        }
        assert_eq!(
            d.position_rmse,
            rep.designs[0..2]
                .iter()
                .find(|x| x.design == d.design)
                .unwrap()
                .position_rmse
        );
    }
    let id_sum = &r.prediction_designs[0];
    assert_eq!(id_sum.advantage.len(), 2);
    for (a, b) in id_sum.advantage.iter().zip(&s.designs[0].advantage) {
        same(a, b);
    }
    assert!(
        r.prediction_designs[1].advantage.is_empty(),
        "kalman_nominal is the baseline"
    );
    // one seed: no seed figures
    let r = report(&mut client, &id, pred(0, vec![5]))
        .await
        .expect("one seed");
    assert!(r
        .prediction_designs
        .iter()
        .all(|d| d.position_rmse_seeds.is_empty()));

    // tracking over two explicit seeds, the clipped law as the baseline
    let track = |seed_count: u32, seeds: Vec<u64>| {
        Kind::Tracking(pb::TrackingStudy {
            solvers: vec![
                pb::Solver::UnconstrainedClipped as i32,
                pb::Solver::UnconstrainedLs as i32,
            ],
            duration: Some(8.0),
            seed_count,
            seeds,
            ..Default::default()
        })
    };
    let r = report(&mut client, &id, track(0, vec![3, 9]))
        .await
        .expect("tracking");
    let rep: TrackingReport = serde_json::from_str(&r.report_json).expect("TrackingReport");
    let s = rep.seeds.as_ref().expect("a seeds section");
    assert_eq!(s.seeds, vec![3, 9]);
    assert_eq!(s.baseline, Some(0));
    for (run, lib) in r.tracking_runs.iter().zip(&s.runs) {
        assert_eq!(run.rmse_seeds.len(), 2);
        for (a, b) in run.rmse_seeds.iter().zip(&lib.rmse) {
            same(a, b);
        }
        for (a, b) in run.max_error_seeds.iter().zip(&lib.max_error) {
            same(a, b);
        }
    }
    assert!(r.tracking_runs[0].rmse_advantage.is_empty());
    assert_eq!(r.tracking_runs[1].rmse_advantage.len(), 2);
    for (a, b) in r.tracking_runs[1]
        .rmse_advantage
        .iter()
        .zip(&s.runs[1].rmse_advantage)
    {
        assert_eq!((a.mean, a.low, a.high), (b.mean, b.low, b.high));
    }

    // refusals name the field
    let cases = [
        (pred(1000, vec![]), "prediction.seed_count: 1000 seeds"),
        (track(1000, vec![]), "tracking.seed_count: 1000 seeds"),
        (track(0, (0..33).collect()), "tracking.seeds: 33 seeds"),
        (
            pred(2, vec![1, 2]),
            "prediction.seeds: give either seed_count or seeds",
        ),
        (track(0, vec![4, 4]), "tracking.seeds[1]: repeats seeds[0]"),
    ];
    for (kind, want) in cases {
        let e = report(&mut client, &id, kind).await.expect_err(want);
        assert_eq!(e.code(), Code::InvalidArgument, "{want}: {}", e.message());
        assert!(e.message().starts_with(want), "{want}: {}", e.message());
        if want.contains("1000") || want.contains("33") {
            assert!(e.message().contains("limit of 32"), "{}", e.message());
        }
    }
    srv.stop().await;
}
