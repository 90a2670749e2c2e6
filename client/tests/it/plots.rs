//! The study plots and the report, on small quadrotor studies run in process: every plot is a
//! valid SVG with its series labels (and the bounds), every PNG decodes at the figure size with
//! something drawn, and the report's comparison words agree with the numbers of the reports.
//!
//! `LTRMPC_PLOT_DIR=/some/dir` keeps the files there instead of a temporary directory. The ignored
//! test `full_length_report` runs the studies at their full length (minutes) into
//! `$LTRMPC_PLOT_DIR` (default `/tmp/ltrmpc-full-report`).

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use ltrmpc::quadrotor;
use ltrmpc::reference::quadrotor_reference;
use ltrmpc::session::SolverKind;
use ltrmpc::sim::quadrotor_truth;
use ltrmpc::study::{
    self, LtrParams, LtrReport, ObserverDesign, PredictionParams, PredictionReport, TrackingParams,
    TrackingReport,
};
use ltrmpc::tuning::{self, DisturbanceModel, WeightPreset};
use ltrmpc_client::plot::{self, Format, PlotError, FIGURE_SIZE, PAPER_STEP_BUDGET_US};
use ltrmpc_client::plot_cmd::{self, PlotArgs, StudyFile};
use ltrmpc_client::report::{self, Studies, TuningFacts, Verdict};

fn keep_going(_: f64, _: &str) -> bool {
    true
}

struct Reports {
    normal: TrackingReport,
    aggressive: TrackingReport,
    prediction: PredictionReport,
    ltr: LtrReport,
    gamma_min: f64,
}

const SOLVERS: [SolverKind; 3] = [
    SolverKind::UnconstrainedLs,
    SolverKind::UnconstrainedClipped,
    SolverKind::ClarabelQp,
];

fn run_studies(full: bool) -> Reports {
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    let ctrl = Arc::new(tuning::tune_without_sweep(&plant, &spec).unwrap());
    let tracking = |aggressive: bool, duration: f64| {
        let mut p = TrackingParams::new(quadrotor_truth(), quadrotor_reference(aggressive));
        p.solvers = SOLVERS.to_vec();
        p.duration = if full { None } else { Some(duration) };
        study::tracking(Arc::clone(&ctrl), &p, &keep_going).unwrap()
    };
    let normal = tracking(false, 12.0);
    // long enough for the first (4 m) leg of the aggressive square, where the bounds bind
    let aggressive = tracking(true, 8.0);
    let mut pp = PredictionParams::new(quadrotor_truth(), quadrotor_reference(false));
    if !full {
        pp.designs = vec![
            ObserverDesign::LoopShaping(WeightPreset::Inverse),
            ObserverDesign::LoopShaping(WeightPreset::InputDisturbance),
            ObserverDesign::Kalman(DisturbanceModel::None),
            ObserverDesign::Kalman(DisturbanceModel::InputIntegrators),
        ];
        pp.horizons = vec![0.6, 1.5];
        pp.duration = Some(14.0);
        pp.warmup = 3.0;
        pp.traces = 2;
    }
    let prediction = study::prediction(&plant, &spec, &pp, &keep_going).unwrap();
    let mut lspec = spec.clone();
    if !full {
        lspec.horizon = 10;
    }
    let rhos = if full {
        vec![1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6]
    } else {
        vec![1e-1, 1e-3, 1e-6]
    };
    let ltr = study::ltr(
        &plant,
        &lspec,
        &LtrParams {
            rhos,
            formulation: None,
        },
        &keep_going,
    )
    .unwrap();
    Reports {
        normal,
        aggressive,
        prediction,
        ltr,
        gamma_min: ctrl.diagnostics.gamma_min,
    }
}

fn reports() -> &'static Reports {
    static R: OnceLock<Reports> = OnceLock::new();
    R.get_or_init(|| run_studies(false))
}

fn studies(r: &Reports) -> Studies<'_> {
    Studies {
        tracking_normal: Some(&r.normal),
        tracking_aggressive: Some(&r.aggressive),
        prediction: Some(&r.prediction),
        ltr: Some(&r.ltr),
    }
}

fn facts(r: &Reports) -> TuningFacts {
    TuningFacts {
        controller_id: Some("c-test".into()),
        gamma_min: Some(r.gamma_min),
        sample_time: Some(quadrotor::TS),
    }
}

/// A fresh output directory (`$LTRMPC_PLOT_DIR/<tag>` when set).
fn out_dir(tag: &str) -> PathBuf {
    let base = std::env::var_os("LTRMPC_PLOT_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::env::temp_dir().join(format!("ltrmpc-plots-{}", std::process::id()))
        });
    let d = base.join(tag);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Parse an SVG: the root is `<svg>`, and all its text content.
fn svg_texts(path: &Path) -> (roxmltree::Document<'static>, Vec<String>) {
    let text: &'static str = Box::leak(std::fs::read_to_string(path).unwrap().into_boxed_str());
    let doc = roxmltree::Document::parse(text)
        .unwrap_or_else(|e| panic!("{} is not well-formed XML: {e}", path.display()));
    assert_eq!(
        doc.root_element().tag_name().name(),
        "svg",
        "{}",
        path.display()
    );
    let (w, h) = FIGURE_SIZE;
    assert_eq!(
        doc.root_element().attribute("width"),
        Some(w.to_string().as_str())
    );
    assert_eq!(
        doc.root_element().attribute("height"),
        Some(h.to_string().as_str())
    );
    let texts = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            n.descendants()
                .filter(|t| t.is_text())
                .filter_map(|t| t.text())
                .collect::<String>()
                .trim()
                .to_string()
        })
        .collect();
    (doc, texts)
}

fn has(texts: &[String], want: &str, file: &Path) {
    assert!(
        texts.iter().any(|t| t.contains(want)),
        "{}: no text {want:?} in {texts:?}",
        file.display()
    );
}

/// Elements stroked in the bounds' colour (rgb(200, 0, 0)).
fn bound_strokes(doc: &roxmltree::Document<'_>) -> usize {
    doc.descendants()
        .filter(|n| {
            n.attribute("stroke")
                .is_some_and(|s| s.eq_ignore_ascii_case("#C80000"))
        })
        .count()
}

#[test]
fn every_plot_is_valid_svg_with_its_labels() {
    let r = reports();
    let dir = out_dir("svg");
    let f = Format::Svg;

    let p = dir.join("xy.svg");
    plot::tracking_xy(&r.aggressive, "aggressive reference", &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    for want in [
        "reference r",
        "z, unconstrained_ls",
        "z, clarabel_qp",
        "output 0, x (m)",
        "aggressive reference",
    ] {
        has(&t, want, &p);
    }

    let p = dir.join("outputs.svg");
    plot::tracking_outputs(&r.normal, "", &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    for want in [
        "r_0, reference",
        "r_1, reference",
        "z_1, clarabel_qp",
        "time (s)",
    ] {
        has(&t, want, &p);
    }

    let p = dir.join("inputs.svg");
    plot::tracking_inputs(&r.aggressive, "aggressive", &p, f).unwrap();
    let (doc, t) = svg_texts(&p);
    for want in [
        "commanded",
        "applied, unconstrained_ls",
        "applied, clarabel_qp",
        "bounds [-1, 1]",
        "unconstrained_ls: input 0",
        "clarabel_qp: input 1",
    ] {
        has(&t, want, &p);
    }
    // 2 inputs × 2 solvers panels, two dashed bounds each (several dash segments per line)
    assert!(
        bound_strokes(&doc) >= 2 * 2 * 2 * 5,
        "{}",
        bound_strokes(&doc)
    );

    let p = dir.join("solve_time.svg");
    plot::solve_time_histogram(&r.normal, "", &p, f).unwrap();
    let (doc, t) = svg_texts(&p);
    has(&t, "paper's budget: 5 ms per step", &p);
    for run in &r.normal.runs {
        has(
            &t,
            &format!(
                "{}: p50 {}, p99 {}",
                run.solver,
                plot::time_label(run.solve_time.p50),
                plot::time_label(run.solve_time.p99)
            ),
            &p,
        );
    }
    // the 5 ms line, and a log axis reaching it: a tick label of 1000 µs or more
    assert!(bound_strokes(&doc) > 0);
    has(&t, "1000", &p);

    let p = dir.join("rmse.svg");
    plot::prediction_rmse(&r.prediction, &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    for d in &r.prediction.designs {
        has(&t, &d.design, &p);
    }
    has(
        &t,
        "kalman_nominal: Kalman baseline, 0 disturbance states",
        &p,
    );
    has(&t, "0.6 s (10 samples)", &p);
    has(&t, "1.5 s (25 samples)", &p);

    let p = dir.join("traces.svg");
    plot::prediction_traces(&r.prediction, &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    let chosen = plot::trace_designs(&r.prediction);
    assert_eq!(chosen.len(), 2, "{chosen:?}");
    assert!(chosen.iter().any(|d| d == "kalman_nominal"), "{chosen:?}");
    for d in &chosen {
        has(&t, &format!("{d}, predicted 1.5 s open loop"), &p);
    }
    // rows: the position outputs; columns: the instants the loops are opened at
    for tr in &r.prediction.designs[0].traces {
        for out in [0, 2] {
            has(
                &t,
                &format!("output {out}, opened at {:.2} s", tr.start_time),
                &p,
            );
        }
    }
    has(&t, "actual (noise-free)", &p);

    let p = dir.join("loops.svg");
    plot::ltr_loops(&r.ltr, &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    has(&t, "desired L_DFL (all ρ)", &p);
    has(&t, "desired T_DFL (all ρ)", &p);
    for rho in ["1e-1", "1e-3", "1e-6"] {
        has(&t, &format!("actual L_AFL, ρ = {rho}"), &p);
    }
    has(&t, "σ_max(L) (dB)", &p);

    let p = dir.join("ltr_error.svg");
    plot::ltr_error(&r.ltr, &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    has(&t, "e_LTR = max_ω σ_max(T_AFL − T_DFL)", &p);
    // log-log: decade tick labels at both ends of the ρ range
    has(&t, "1e-6", &p);
    has(&t, "1e-1", &p);
}

#[test]
fn png_plots_decode_at_the_figure_size_with_the_bounds_drawn() {
    let r = reports();
    let dir = out_dir("png");
    let f = Format::Png;
    type Draw<'a> = Box<dyn Fn(&Path) -> Result<(), PlotError> + 'a>;
    let plots: Vec<(&str, Draw)> = vec![
        (
            "xy",
            Box::new(|p| plot::tracking_xy(&r.aggressive, "aggressive", p, f)),
        ),
        (
            "outputs",
            Box::new(|p| plot::tracking_outputs(&r.aggressive, "aggressive", p, f)),
        ),
        (
            "inputs",
            Box::new(|p| plot::tracking_inputs(&r.aggressive, "aggressive", p, f)),
        ),
        (
            "solve_time",
            Box::new(|p| plot::solve_time_histogram(&r.aggressive, "", p, f)),
        ),
        (
            "rmse",
            Box::new(|p| plot::prediction_rmse(&r.prediction, p, f)),
        ),
        (
            "traces",
            Box::new(|p| plot::prediction_traces(&r.prediction, p, f)),
        ),
        ("loops", Box::new(|p| plot::ltr_loops(&r.ltr, p, f))),
        ("ltr_error", Box::new(|p| plot::ltr_error(&r.ltr, p, f))),
    ];
    for (name, draw) in plots {
        let p = dir.join(format!("{name}.png"));
        draw(&p).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap()));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), FIGURE_SIZE, "{name}");
        assert_eq!(info.color_type, png::ColorType::Rgb, "{name}");
        let px: Vec<&[u8]> = buf[..info.buffer_size()].chunks(3).collect();
        let ink = px.iter().filter(|c| c.iter().any(|&v| v < 200)).count();
        let frac = ink as f64 / px.len() as f64;
        // text, axes and curves: a real figure, not a blank page
        assert!(frac > 0.01, "{name}: only {frac:.4} of the pixels drawn");
        let red = px
            .iter()
            .filter(|c| c[0] >= 180 && c[1] < 40 && c[2] < 40)
            .count();
        if name == "inputs" {
            // four panels, two dashed bound lines each across the width
            assert!(red > 2000, "{name}: {red} bound-coloured pixels");
        }
    }
}

#[test]
fn tracking_shows_what_it_should() {
    // The aggressive reference makes the bounds bind (the plots' and report's premise) and the
    // QP keeps its commands inside them.
    let r = reports();
    let base = r
        .aggressive
        .runs
        .iter()
        .find(|x| x.solver == "unconstrained_ls")
        .unwrap();
    let qp = r
        .aggressive
        .runs
        .iter()
        .find(|x| x.solver == "clarabel_qp")
        .unwrap();
    let sat = base
        .inputs
        .iter()
        .map(|u| u.saturated_fraction)
        .fold(0.0, f64::max);
    println!("aggressive, clipped law: saturated fraction {sat:.3}");
    assert!(sat > 0.0);
    let qp_excess = qp.inputs.iter().map(|u| u.max_excess).fold(0.0, f64::max);
    println!("aggressive, clarabel_qp: max excess {qp_excess:.3e}");
    assert!(qp_excess <= 1e-6);
    assert_eq!(report::bounds_bind(&r.aggressive), Some(sat));
}

fn line_with<'a>(md: &'a str, parts: &[&str]) -> Vec<&'a str> {
    md.lines()
        .filter(|l| parts.iter().all(|p| l.contains(p)))
        .collect()
}

#[test]
fn report_statements_agree_with_the_numbers() {
    let r = reports();
    let dir = out_dir("report");
    let (path, plots) = report::write_report(&studies(r), &facts(r), &dir, Format::Svg).unwrap();
    let md = std::fs::read_to_string(&path).unwrap();
    // every plot is embedded and exists
    assert_eq!(plots.len(), 4 + 4 + 2 + 2);
    for p in &plots {
        assert!(dir.join(&p.file).is_file(), "{}", p.file);
        assert!(
            md.contains(&format!("![{}]({})", p.caption, p.file)),
            "{}",
            p.file
        );
    }
    assert!(md.contains("`c-test`"));
    assert!(md.contains(&format!("{:.4}", r.gamma_min)));
    assert!(md.contains("| sample time Ts | 60 ms |"));

    // (a) each design against each Kalman baseline at each horizon, the word from the numbers
    let pr = &r.prediction;
    let by = |n: &str| pr.designs.iter().find(|d| d.design == n).unwrap();
    let mut checked = 0;
    for d in ["inverse", "input_disturbance"] {
        for b in ["kalman_nominal", "kalman_input_integrators"] {
            for (h, horizon) in pr.horizons.iter().enumerate() {
                let (v, bv) = (by(d).position_rmse[h], by(b).position_rmse[h]);
                let word = if (v - bv).abs() <= 0.01 * v.max(bv) {
                    "about the same"
                } else if v < bv {
                    "better"
                } else {
                    "worse"
                };
                let lines = line_with(
                    &md,
                    &[
                        &format!("at {horizon} s `{d}` predicts "),
                        &format!("than `{b}`"),
                    ],
                );
                assert_eq!(lines.len(), 1, "{d} vs {b} at {horizon}: {lines:?}");
                let l = lines[0];
                assert!(l.contains(&format!("predicts {word} than")), "{l}");
                assert!(
                    l.contains(&format!("{:.2} mm vs {:.2} mm", v * 1e3, bv * 1e3)),
                    "{l}"
                );
                println!("{}", l.trim());
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 8);

    // (b) every QP figure against each baseline
    let agg = &r.aggressive;
    let qp = agg.runs.iter().find(|x| x.solver == "clarabel_qp").unwrap();
    for name in ["unconstrained_ls", "unconstrained_clipped"] {
        let base = agg.runs.iter().find(|x| x.solver == name).unwrap();
        let mut figs = Vec::new();
        for i in 0..2 {
            figs.push((
                format!("output {i} RMSE (m)"),
                qp.outputs[i].rmse,
                base.outputs[i].rmse,
            ));
            figs.push((
                format!("output {i} max error (m)"),
                qp.outputs[i].max_error,
                base.outputs[i].max_error,
            ));
            figs.push((
                format!("input {i} saturated fraction"),
                qp.inputs[i].saturated_fraction,
                base.inputs[i].saturated_fraction,
            ));
            figs.push((
                format!("input {i} effort Σu²Ts"),
                qp.inputs[i].effort,
                base.inputs[i].effort,
            ));
        }
        for (metric, a, b) in figs {
            let lines = line_with(
                &md,
                &[
                    &format!("- {metric}: `clarabel_qp`"),
                    &format!("`{name}` — "),
                ],
            );
            assert_eq!(lines.len(), 1, "{metric}: {lines:?}");
            let v = Verdict::lower_is_better(a, b);
            assert_eq!(
                v == Verdict::Better,
                a < b && (a - b).abs() > 0.01 * a.max(b)
            );
            assert!(
                lines[0].contains(&format!("`{name}` — {} (", v.word())),
                "{}",
                lines[0]
            );
            println!("{}", lines[0].trim());
        }
    }
    assert!(md.contains("The bounds bind: the unconstrained law commands inputs outside them"));
    // the windup of the naive baseline: the clipped baseline's RMSE against it, per output
    let (naive, clipped) = (
        agg.runs
            .iter()
            .find(|x| x.solver == "unconstrained_ls")
            .unwrap(),
        agg.runs
            .iter()
            .find(|x| x.solver == "unconstrained_clipped")
            .unwrap(),
    );
    for i in 0..2 {
        let (c, n) = (clipped.outputs[i].rmse, naive.outputs[i].rmse);
        let lines = line_with(&md, &[&format!("- output {i} RMSE (m): "), " vs ", " — "]);
        let windup: Vec<_> = lines.iter().filter(|l| !l.contains('`')).collect();
        assert_eq!(windup.len(), 1, "{windup:?}");
        let word = Verdict::lower_is_better(c, n).word();
        assert!(windup[0].contains(&format!("— {word} (")), "{}", windup[0]);
        println!("windup: {}", windup[0].trim());
    }

    // (c) the ρ sweep: the trend word and the numbers
    let l = &r.ltr.points;
    let (hi, lo) = (&l[0], &l[l.len() - 1]);
    let trend = if lo.ltr_error < hi.ltr_error {
        "falls"
    } else {
        "rises"
    };
    let s = line_with(&md, &["From ρ = 1e-1 to ρ = 1e-6, e_LTR "]);
    assert_eq!(s.len(), 1, "{s:?}");
    assert!(s[0].contains(&format!("e_LTR {trend} from")), "{}", s[0]);
    println!("{}", s[0]);
    let ltrend = if lo.loop_error < hi.loop_error {
        "falls"
    } else {
        "rises"
    };
    assert!(
        s[0].contains(&format!("the loop error {ltrend} from")),
        "{}",
        s[0]
    );
    let (prev, last) = (&l[l.len() - 2], &l[l.len() - 1]);
    let change = (last.ltr_error - prev.ltr_error) / prev.ltr_error;
    assert_eq!(
        md.contains("the recovery has levelled off"),
        change.abs() <= 0.1,
        "change {change}"
    );
    assert_eq!(md.contains("it has not levelled off"), change.abs() > 0.1);
    for p in l {
        assert!(md.contains(&format!("| {:e} | {:.4} |", p.rho, p.ltr_error)));
    }
    // the ratio table against the nominal Kalman filter
    let kn = by("kalman_nominal");
    let ratios: String = by("input_disturbance")
        .position_rmse
        .iter()
        .zip(&kn.position_rmse)
        .map(|(v, b)| format!(" {:.3} |", v / b))
        .collect();
    assert!(
        md.contains(&format!("| `input_disturbance` |{ratios}")),
        "{ratios}"
    );
    // the quadrotor: 4 measured outputs, 2 inputs
    let f = report::ltr_finding(&r.ltr).unwrap();
    assert_eq!(f.outputs, 4);
    assert!(f.rank_afl <= 2, "{}", f.rank_afl);
    assert!(f.rank_dfl > f.rank_afl, "{} vs {}", f.rank_dfl, f.rank_afl);
    assert!(md.contains("has rank at most 2"));

    // (d) the timing verdict per run
    for (case, rep) in [("normal", &r.normal), ("aggressive", &r.aggressive)] {
        for run in &rep.runs {
            let lines = line_with(
                &md,
                &[&format!("- `{}` ({case} reference): p50", run.solver)],
            );
            assert_eq!(lines.len(), 1, "{lines:?}");
            let within = run.solve_time.p99 <= PAPER_STEP_BUDGET_US;
            assert_eq!(
                lines[0].contains("within the paper's 5 ms"),
                within,
                "{}",
                lines[0]
            );
            println!("{}", lines[0]);
        }
    }
}

#[test]
fn the_words_follow_the_numbers_when_the_numbers_change() {
    // Make the nominal Kalman filter 100× better, then 100× worse: every comparison against it
    // must flip with it (nothing in the text is decided in advance).
    assert_eq!(Verdict::lower_is_better(0.5, 1.0), Verdict::Better);
    assert_eq!(Verdict::lower_is_better(2.0, 1.0), Verdict::Worse);
    assert_eq!(Verdict::lower_is_better(1.005, 1.0), Verdict::Same);
    assert_eq!(Verdict::lower_is_better(0.0, 0.0), Verdict::Same);
    assert_eq!(
        Verdict::lower_is_better(f64::NAN, 1.0),
        Verdict::Incomparable
    );
    let r = reports();
    for (scale, word) in [(0.01, "worse"), (100.0, "better")] {
        let mut pr = r.prediction.clone();
        for d in pr
            .designs
            .iter_mut()
            .filter(|d| d.design == "kalman_nominal")
        {
            for v in &mut d.position_rmse {
                *v *= scale;
            }
        }
        let s = Studies {
            prediction: Some(&pr),
            ..Studies::default()
        };
        let md = report::render_markdown(&s, &TuningFacts::default(), &[]);
        let lines = line_with(&md, &["than `kalman_nominal`:"]);
        assert_eq!(lines.len(), 2 * pr.horizons.len());
        for l in lines {
            assert!(l.contains(&format!("predicts {word} than")), "{l}");
        }
        assert!(md.contains(&format!(
            "`inverse` predicts {word} than `kalman_nominal` at every horizon"
        )));
        // the sections without data say so
        assert!(md.contains("No tracking study of the aggressive reference was given."));
        assert!(md.contains("No ltr study was given."));
    }
}

#[test]
fn summary_table_lists_every_run_design_and_rho() {
    let r = reports();
    let t = report::summary_table(&studies(r));
    print!("{t}");
    let lines: Vec<&str> = t.lines().collect();
    // header, rule, the tracking runs of both references, designs, ρ points
    assert_eq!(
        lines.len(),
        2 + r.normal.runs.len()
            + r.aggressive.runs.len()
            + r.prediction.designs.len()
            + r.ltr.points.len()
    );
    for run in &r.aggressive.runs {
        let row = lines
            .iter()
            .find(|l| l.starts_with("tracking (aggressive)") && l.contains(&run.solver))
            .unwrap();
        assert!(row.contains(&format!(
            "{:.4}/{:.4}",
            run.outputs[0].rmse, run.outputs[1].rmse
        )));
    }
    for d in &r.prediction.designs {
        let row = lines
            .iter()
            .find(|l| l.starts_with("prediction") && l.contains(&format!(" {} ", d.design)))
            .unwrap();
        assert!(
            row.contains(&format!("0.6 s: {:.2} mm", d.position_rmse[0] * 1e3)),
            "{row}"
        );
    }
    // aligned: every row's second column starts at the same character
    let col = lines[0].find("solver").unwrap();
    for l in &lines[2..] {
        assert_eq!(l.chars().nth(col - 1), Some(' '), "{l}");
    }
}

#[test]
fn plot_command_reads_study_files_and_writes_the_report() {
    let r = reports();
    let dir = out_dir("cmd");
    let write = |name: &str, f: StudyFile| {
        let p = dir.join(name);
        let v = serde_json::to_value(&f).unwrap();
        assert_eq!(v["kind"], f.kind());
        std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
        p
    };
    let files = vec![
        write(
            "tracking_normal.json",
            StudyFile::Tracking(r.normal.clone()),
        ),
        write(
            "tracking_aggressive.json",
            StudyFile::Tracking(r.aggressive.clone()),
        ),
        write("ltr.json", StudyFile::Ltr(r.ltr.clone())),
    ];
    let out = dir.join("out");
    let args = PlotArgs {
        files: files.clone(),
        format: Format::Png,
        out: out.clone(),
        controller_id: Some("c-cli".into()),
        gamma_min: None,
    };
    let (path, table) = plot_cmd::run(&args).unwrap();
    let md = std::fs::read_to_string(&path).unwrap();
    assert!(md.contains("![XY path per solver against the reference, aggressive reference](tracking_aggressive_xy.png)"));
    assert!(md.contains("tracking_normal_inputs.png"));
    assert!(out.join("ltr_loops.png").is_file());
    assert!(md.contains("No prediction study was given."));
    assert!(table.contains("tracking (aggressive)"));

    // extra keys in the wrapper are ignored; a bad kind or report names the file
    let p = dir.join("extra.json");
    let mut v = serde_json::to_value(StudyFile::Ltr(r.ltr.clone())).unwrap();
    v["generated_by"] = "ltrmpc study".into();
    std::fs::write(&p, v.to_string()).unwrap();
    assert!(matches!(StudyFile::read(&p).unwrap(), StudyFile::Ltr(_)));
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"kind": "bode", "report": {}}"#).unwrap();
    let e = StudyFile::read(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.json") && e.contains("bode"), "{e}");
    // two normal tracking reports are refused
    let mut twice = files.clone();
    twice.push(files[0].clone());
    let e = plot_cmd::Loaded::read(&twice).unwrap_err().to_string();
    assert!(e.contains("a second normal tracking report"), "{e}");
}

#[test]
fn unplottable_reports_name_the_field() {
    let r = reports();
    let mut t = r.normal.clone();
    t.runs.clear();
    let dir = out_dir("bad");
    let e = plot::tracking_xy(&t, "", &dir.join("x.svg"), Format::Svg).unwrap_err();
    assert!(
        matches!(e, PlotError::Invalid { ref field, .. } if field == "runs"),
        "{e}"
    );
    let mut p = r.prediction.clone();
    for d in &mut p.designs {
        d.skipped = Some("test".into());
    }
    let e = plot::prediction_rmse(&p, &dir.join("x.svg"), Format::Svg).unwrap_err();
    assert!(
        matches!(e, PlotError::Invalid { ref field, .. } if field == "designs"),
        "{e}"
    );
    let mut l = r.ltr.clone();
    l.points[1].sweep.sigma_l_afl.pop();
    let e = plot::ltr_loops(&l, &dir.join("x.svg"), Format::Svg).unwrap_err();
    assert!(
        matches!(e, PlotError::Invalid { ref field, .. } if field == "points[1].sweep.sigma_l_afl"),
        "{e}"
    );
    assert!("jpeg".parse::<Format>().is_err());
    assert_eq!("PNG".parse::<Format>().unwrap(), Format::Png);
    // an unwritable path is an error, not a panic
    let e = plot::ltr_error(&r.ltr, Path::new("/nonexistent-dir/x.png"), Format::Png).unwrap_err();
    assert!(matches!(e, PlotError::Draw { .. }), "{e}");
}

/// The full-length studies into `$LTRMPC_PLOT_DIR` (default `/tmp/ltrmpc-full-report`), SVG and
/// PNG: for looking at the plots. Minutes; run with `--ignored`.
#[test]
#[ignore]
fn full_length_report() {
    let r = run_studies(true);
    let base = std::env::var_os("LTRMPC_PLOT_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/ltrmpc-full-report"));
    for f in [Format::Svg, Format::Png] {
        let dir = base.join(f.extension());
        report::write_report(&studies(&r), &facts(&r), &dir, f).unwrap();
    }
    print!("{}", report::summary_table(&studies(&r)));
}
