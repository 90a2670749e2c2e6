//! `ltrmpc sweep` over two in-process servers on loopback: the grid is spread over both, merged
//! into sweep.json, report.md and the plot; the same grid on one server gives the same numbers
//! (the seeds are explicit and the controllers content-addressed), bit for bit.

use ltrmpc_client::plot::Format;
use ltrmpc_client::study::SolverArg;
use ltrmpc_client::sweep::{run, SweepArgs, SweepOptions, SweepReport};
use ltrmpc_tests::{temp_dir, TestServer};

fn args(out: std::path::PathBuf) -> SweepArgs {
    SweepArgs {
        scales: vec![1.0, 3.0],
        solvers: vec![SolverArg::Daqp],
        baseline: SolverArg::Unconstrained,
        seeds: 2,
        first_seed: 7,
        rho: Vec::new(),
        horizon: vec![20],
        tune: None,
        duration: Some(8.0),
        jobs: 3,
        out,
        format: Format::Svg,
        quiet: true,
    }
}

/// The figures of a report with where each run ran left out.
fn figures(r: &SweepReport) -> serde_json::Value {
    let mut runs = r.runs.clone();
    for run in &mut runs {
        run.server.clear();
    }
    serde_json::json!({ "grid": r.grid, "points": r.points, "runs": runs })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_sweep_over_two_servers_merges_and_equals_the_same_grid_on_one() {
    let (a, b) = (
        TestServer::start_default().await,
        TestServer::start_default().await,
    );
    let out2 = temp_dir("sweep2");
    let two = run(&SweepOptions {
        servers: vec![a.url(), b.url()],
        token: None,
        tls: None,
        args: args(out2.clone()),
    })
    .await
    .expect("the sweep over two servers");
    let r = &two.report;
    // 2 scales × 2 seeds studies, 2 scales × 1 solver merged points, both servers used.
    assert_eq!(r.runs.len(), 4);
    assert_eq!(r.points.len(), 2);
    for url in [a.url(), b.url()] {
        assert!(
            r.runs.iter().any(|run| run.server == url),
            "{url} ran no job"
        );
    }
    for p in &r.points {
        let d = &p.rmse_difference;
        assert_eq!(d.values.len(), 2, "one value per seed");
        assert!(d.low <= d.mean && d.mean <= d.high, "{d:?}");
        for (v, (s, b)) in d
            .values
            .iter()
            .zip(p.rmse.values.iter().zip(&p.baseline_rmse.values))
        {
            assert_eq!(*v, s - b, "difference = solver − baseline per seed");
        }
    }
    // The controllers: one tuning, the same id on both servers.
    let ids: std::collections::BTreeSet<&str> =
        r.runs.iter().map(|x| x.controller_id.as_str()).collect();
    assert_eq!(ids.len(), 1, "{ids:?}");
    // The files: the JSON reads back as the report, the report.md section names every point,
    // the plot is an SVG.
    let back: SweepReport =
        serde_json::from_str(&std::fs::read_to_string(out2.join("sweep.json")).expect("json"))
            .expect("parses");
    assert_eq!(figures(&back), figures(r));
    let md = std::fs::read_to_string(out2.join("report.md")).expect("report.md");
    assert!(md.contains("## Sweep"), "{md}");
    assert_eq!(md.matches("| SOLVER_DAQP_QP |").count(), 2, "{md}");
    assert!(md.contains("sweep_rmse_difference.svg"));
    let svg = std::fs::read_to_string(out2.join("sweep_rmse_difference.svg")).expect("svg");
    assert!(
        svg.starts_with("<svg") && svg.contains("reference scale"),
        "an SVG plot"
    );
    // The same figure as PNG (the embedded font, no system font).
    let png = out2.join("sweep.png");
    ltrmpc_client::plot::sweep_difference(
        &ltrmpc_client::sweep::curves(r),
        &r.grid.baseline,
        &png,
        Format::Png,
    )
    .expect("png");
    let bytes = std::fs::read(&png).expect("png file");
    assert_eq!(&bytes[1..4], b"PNG");

    let one = run(&SweepOptions {
        servers: vec![a.url()],
        token: None,
        tls: None,
        args: args(temp_dir("sweep1")),
    })
    .await
    .expect("the sweep on one server");
    assert!(one.report.runs.iter().all(|x| x.server == a.url()));
    assert_eq!(
        figures(&one.report),
        figures(r),
        "the same numbers on one server"
    );
    a.stop().await;
    b.stop().await;
}

#[tokio::test]
async fn a_bad_grid_is_refused_naming_the_flag() {
    let mut a = args(temp_dir("sweep-bad"));
    a.scales = vec![1.0, -2.0];
    let e = run(&SweepOptions {
        servers: vec!["http://127.0.0.1:9".into()],
        token: None,
        tls: None,
        args: a,
    })
    .await
    .expect_err("a negative scale");
    assert!(e.to_string().contains("--scales: scales[1] = -2"), "{e}");
}
