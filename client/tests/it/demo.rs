//! `ltrmpc demo` end to end through an in-process server (shortened runs): every study file,
//! every plot and the report are written, and the report carries the demo's own section.

use ltrmpc_client::demo::{self, DemoOptions};
use ltrmpc_client::plot::Format;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn demo_writes_the_studies_the_plots_and_the_report() {
    let out = std::env::temp_dir().join(format!("ltrmpc-demo-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let opts = DemoOptions {
        out: out.clone(),
        format: Format::Svg,
        duration: Some(12.0),
        progress: false,
        ..DemoOptions::default()
    };
    let outcome = demo::run(&opts).await.expect("the demo runs");
    for name in [
        "tracking_normal.json",
        "tracking_aggressive.json",
        "tracking_limits.json",
        "prediction.json",
        "ltr.json",
        "report.md",
        "tracking_aggressive_inputs.svg",
        "tracking_limits_rates.svg",
        "tracking_normal_xy.svg",
        "prediction_rmse.svg",
        "ltr_loops.svg",
    ] {
        let p = out.join(name);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{} missing or empty", p.display());
    }
    for f in &outcome.files {
        assert!(f.exists(), "{} listed but not written", f.display());
    }
    // the slack figure is drawn exactly when a run of the limits study used its slack
    let limits: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("tracking_limits.json")).expect("limits study"),
    )
    .expect("json");
    let slack_used = limits["report"]["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .any(|r| r["limits"]["largest_slack"].as_f64().unwrap_or(0.0) > 0.0);
    assert_eq!(out.join("tracking_limits_slack.svg").exists(), slack_used);
    let md = std::fs::read_to_string(&outcome.report).expect("report");
    assert!(md.contains("## How this run was made"), "demo section");
    assert!(md.contains("SOLVER_CLARABEL_QP round trip"), "round trips");
    // every plot the report embeds exists
    for line in md.lines().filter(|l| l.starts_with("![")) {
        let file = line
            .rsplit_once('(')
            .and_then(|(_, f)| f.strip_suffix(')'))
            .expect("image link");
        assert!(out.join(file).exists(), "{file} embedded but missing");
    }
    // the aggressive study file parses back into the domain report with two runs
    let doc: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("tracking_aggressive.json")).expect("read"),
    )
    .expect("json");
    let rep: ltrmpc::study::TrackingReport =
        serde_json::from_value(doc["report"].clone()).expect("tracking report");
    let names: Vec<&str> = rep.runs.iter().map(|r| r.solver.as_str()).collect();
    assert_eq!(
        names,
        ["unconstrained_ls", "unconstrained_clipped", "clarabel_qp"],
        "the QP and both baselines"
    );
    // the clipped baseline answers within the actuator bounds: nothing for the actuator to clip
    let clipped = &rep.runs[1];
    assert_eq!(clipped.u_commanded, clipped.u_applied);
    assert!(
        md.contains("- `clarabel_qp` against the `unconstrained_ls` baseline")
            && md.contains("- `clarabel_qp` against the `unconstrained_clipped` baseline"),
        "the report compares the QP with both baselines"
    );
    assert!(md.contains("SOLVER_UNCONSTRAINED_CLIPPED round trip"));
    // the limits run: its controller's limits came through the service into the report, every
    // run carries its limit metrics, and the report lists the limits and the per-run figures
    let doc: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("tracking_limits.json")).expect("read"),
    )
    .expect("json");
    let lim: ltrmpc::study::TrackingReport =
        serde_json::from_value(doc["report"].clone()).expect("tracking report");
    let rate = lim.rate_bounds.as_ref().expect("rate limits");
    assert_eq!(rate.lower(), [-demo::LIMITS_RATE; 2]);
    assert_eq!(rate.upper(), [demo::LIMITS_RATE; 2]);
    let o = lim.output_bounds.as_ref().expect("output limits");
    assert_eq!(o.upper(), [demo::LIMITS_POSITION[1], f64::INFINITY]);
    assert_eq!(o.lower(), [demo::LIMITS_POSITION[0], f64::NEG_INFINITY]);
    assert_eq!(o.soft_weight(), [demo::LIMITS_SOFT_WEIGHT, 0.0]);
    let names: Vec<&str> = lim.runs.iter().map(|r| r.solver.as_str()).collect();
    assert_eq!(
        names,
        ["unconstrained_ls", "unconstrained_clipped", "clarabel_qp"]
    );
    assert!(lim.runs.iter().all(|r| r.limits.is_some()));
    // the same controller otherwise: the aggressive runs without limits differ from these
    assert_ne!(lim.runs[2].z, rep.runs[2].z);
    assert!(md.contains("### With rate and output limits"));
    assert!(md.contains("- rate limits (hard, per sample): Δu_0 ∈ [-0.15, 0.15]"));
    assert!(md.contains(&format!(
        "z_0 ∈ [{}, {}] (soft, weight 50)",
        demo::LIMITS_POSITION[0],
        demo::LIMITS_POSITION[1]
    )));
    for run in &lim.runs {
        let v = run.limits.as_ref().unwrap().outputs[0];
        let line = if v.violating_samples == 0 {
            format!(
                "  - `{}`: output 0 within its limits in every sample",
                run.solver
            )
        } else {
            format!(
                "  - `{}`: output 0 beyond its limits by up to {:.4} in {} of",
                run.solver, v.max_violation, v.violating_samples
            )
        };
        assert!(md.contains(&line), "{line}");
    }
    // the fair baseline clipped to the rate limits overshoots the position limit, the QP does not
    let excess = |solver: &str| {
        lim.runs
            .iter()
            .find(|r| r.solver == solver)
            .and_then(|r| r.limits.as_ref())
            .map(|l| l.outputs[0].violating_samples)
    };
    assert!(excess("unconstrained_clipped") > Some(0));
    assert_eq!(excess("clarabel_qp"), Some(0));
    assert!(outcome.summary.contains("prediction"));
    // the prediction study on both true plants, over the seeds, each named in the report
    for (file, plant) in [
        ("prediction.json", demo::FULL_PLANT),
        ("prediction_wind_noise.json", demo::WIND_NOISE_PLANT),
    ] {
        let doc: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(file)).expect(file)).expect("json");
        let seeds = doc["report"]["seeds"]["seeds"].as_array().expect("seeds");
        assert_eq!(seeds.len(), demo::PREDICTION_SEEDS as usize, "{file}");
        let line = format!("True plant of this study: {}", plant.description);
        assert!(md.contains(&line), "{line}");
        assert!(outcome
            .summary
            .contains(&format!("prediction ({})", plant.short)));
    }
    assert!(out.join("other_prediction_rmse.svg").exists());
    assert!(md.contains(&format!(
        "Over {} noise seeds (seeds 1 … {};",
        demo::PREDICTION_SEEDS,
        demo::PREDICTION_SEEDS
    )));
    let _ = std::fs::remove_dir_all(&out);
}
