//! A prediction study over seeds in the plot and the report: the RMSE figure draws one error bar
//! (three strokes: the bar and its whiskers) per design and horizon over the single run's figure,
//! and `report.md` names the true plant and tabulates each interval as the report holds it.

use ltrmpc::quadrotor;
use ltrmpc::reference::quadrotor_reference;
use ltrmpc::sim::quadrotor_truth;
use ltrmpc::study::{self, PredictionParams};
use ltrmpc::tuning::WeightPreset;
use ltrmpc_client::plot::{self, Format};
use ltrmpc_client::report::{self, PlantLabel, Studies, TuningFacts};

fn keep_going(_: f64, _: &str) -> bool {
    true
}

#[test]
fn seeds_draw_error_bars_and_the_report_names_the_plant() {
    let mut p = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    p.duration = Some(12.0);
    p.traces = 1;
    p.seeds = vec![1, 2, 3];
    let rep = study::prediction(
        &quadrotor::plant(),
        &quadrotor::spec(WeightPreset::InputDisturbance),
        &p,
        &keep_going,
    )
    .expect("prediction over seeds");
    let seeds = rep.seeds.clone().expect("a seeds section");
    let mut single = rep.clone();
    single.seeds = None;

    let dir = std::env::temp_dir().join(format!("ltrmpc-seeds-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let polylines = |r: &study::PredictionReport, name: &str| {
        let path = dir.join(name);
        plot::prediction_rmse(r, &path, Format::Svg).expect("plot");
        let text = std::fs::read_to_string(&path).expect("svg");
        (text.matches("<polyline").count(), text)
    };
    let (with, text) = polylines(&rep, "seeds.svg");
    let (without, _) = polylines(&single, "single.svg");
    let bars = rep.designs.iter().filter(|d| d.skipped.is_none()).count() * rep.horizons.len();
    assert_eq!(
        with - without,
        3 * bars,
        "one error bar per design and horizon"
    );
    assert!(text.contains("mean over 3 seeds"));
    let _ = std::fs::remove_dir_all(&dir);

    let plant = PlantLabel {
        short: "test plant",
        description: "the docs/quadrotor.md true plant, as the test runs it.",
    };
    let s = Studies {
        prediction: Some(&rep),
        prediction_plant: Some(plant),
        ..Studies::default()
    };
    let md = report::render_markdown(&s, &TuningFacts::default(), &[]);
    assert!(md.contains("True plant of this study: the docs/quadrotor.md true plant, as the test"));
    assert!(md.contains("Over 3 noise seeds (seeds 1, 2, 3;"));
    let id = seeds
        .designs
        .iter()
        .find(|d| d.design == "input_disturbance")
        .expect("input_disturbance");
    let (rmse, adv) = (&id.position_rmse[1], &id.advantage[1]);
    let cell = format!(
        "{:.2} [{:.2}, {:.2}]",
        rmse.mean * 1e3,
        rmse.low * 1e3,
        rmse.high * 1e3
    );
    let adv_cell = format!("{:.2}× [{:.2}, {:.2}]", adv.mean, adv.low, adv.high);
    let row = md
        .lines()
        .find(|l| l.starts_with("| `input_disturbance` |") && l.contains('×'))
        .expect("the seeds row");
    assert!(row.contains(&cell) && row.contains(&adv_cell), "{row}");
    let summary = report::summary_table(&s);
    assert!(summary.contains("prediction (test plant)"), "{summary}");
}
