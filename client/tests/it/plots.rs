//! The study plots and the report, on small quadrotor studies run in process: every plot is a
//! valid SVG with its series labels (and the bounds), every PNG decodes at the figure size with
//! something drawn, and the report's comparison words agree with the numbers of the reports.
//!
//! `LTRMPC_PLOT_DIR=/some/dir` keeps the files there instead of a temporary directory. The ignored
//! test `full_length_report` runs the studies at their full length (minutes) into
//! `$LTRMPC_PLOT_DIR` (default `/tmp/ltrmpc-full-report`).

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use ltrmpc::mpc::{OutputBounds, RateBounds};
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
    /// The aggressive reference with rate limits ±0.15 and a soft position limit ±1.6 m.
    limits: TrackingReport,
    prediction: PredictionReport,
    ltr: LtrReport,
    gamma_min: f64,
}

/// The rate limit of the limits run, per sample.
const RATE: f64 = 0.15;
/// The soft limit of output 0 in the limits run, m.
const POSITION: f64 = 1.6;

const SOLVERS: [SolverKind; 3] = [
    SolverKind::UnconstrainedLs,
    SolverKind::UnconstrainedClipped,
    SolverKind::ClarabelQp,
];

fn run_studies(full: bool) -> Reports {
    let plant = quadrotor::plant();
    let spec = quadrotor::spec(WeightPreset::InputDisturbance);
    let ctrl = Arc::new(tuning::tune_without_sweep(&plant, &spec).unwrap());
    let mut limits_spec = spec.clone();
    limits_spec.rate_bounds = Some(RateBounds::symmetric(2, RATE).unwrap());
    limits_spec.output_bounds = Some(
        OutputBounds::new(
            vec![-POSITION, f64::NEG_INFINITY],
            vec![POSITION, f64::INFINITY],
            vec![50.0, 0.0],
            0,
            0,
        )
        .unwrap(),
    );
    let limits_ctrl = Arc::new(tuning::tune_without_sweep(&plant, &limits_spec).unwrap());
    let tracking = |ctrl: &Arc<_>, aggressive: bool, duration: f64| {
        let mut p = TrackingParams::new(quadrotor_truth(), quadrotor_reference(aggressive));
        p.solvers = SOLVERS.to_vec();
        p.duration = if full { None } else { Some(duration) };
        study::tracking(Arc::clone(ctrl), &p, &keep_going).unwrap()
    };
    let normal = tracking(&ctrl, false, 12.0);
    // long enough for the first (4 m) leg of the aggressive square, where the bounds bind (and
    // x passes the 1.6 m limit)
    let aggressive = tracking(&ctrl, true, 8.0);
    let limits = tracking(&limits_ctrl, true, 8.0);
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
        limits,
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
        tracking_limits: Some(&r.limits),
        prediction: Some(&r.prediction),
        ltr: Some(&r.ltr),
        ..Studies::default()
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

    // the limits case: the position limit on the output panel, Δu against the rate limits, slack
    let p = dir.join("limits_outputs.svg");
    plot::tracking_outputs(&r.limits, "limits", &p, f).unwrap();
    let (doc, t) = svg_texts(&p);
    has(&t, "limits of z_0: [-1.6, 1.6] (soft, weight 50)", &p);
    assert!(
        !t.iter().any(|x| x.contains("limits of z_1")),
        "output 1 is unbounded"
    );
    // two dashed limit lines on one panel (several dash segments each)
    assert!(bound_strokes(&doc) >= 2 * 5, "{}", bound_strokes(&doc));
    let p = dir.join("limits_xy.svg");
    plot::tracking_xy(&r.limits, "limits", &p, f).unwrap();
    let (doc, t) = svg_texts(&p);
    has(&t, "limits of z_0: [-1.6, 1.6] (soft, weight 50)", &p);
    assert!(bound_strokes(&doc) >= 2 * 5, "{}", bound_strokes(&doc));
    let p = dir.join("outputs_plain.svg");
    plot::tracking_outputs(&r.aggressive, "", &p, f).unwrap();
    let (doc, t) = svg_texts(&p);
    assert!(!t.iter().any(|x| x.contains("limits of")));
    assert_eq!(bound_strokes(&doc), 0, "no limits, no limit lines");

    let p = dir.join("rates.svg");
    plot::tracking_rates(&r.limits, "limits", &p, f).unwrap();
    let (doc, t) = svg_texts(&p);
    for want in [
        "commanded Δu",
        "applied Δu, unconstrained_ls",
        "applied Δu, unconstrained_clipped",
        "applied Δu, clarabel_qp",
        "rate limits [-0.15, 0.15]",
        "unconstrained_ls: Δu_0",
        "clarabel_qp: Δu_1",
    ] {
        has(&t, want, &p);
    }
    // 2 inputs × 3 solvers panels, two dashed limits each
    assert!(
        bound_strokes(&doc) >= 2 * 3 * 2 * 5,
        "{}",
        bound_strokes(&doc)
    );
    let e = plot::tracking_rates(&r.aggressive, "", &p, f).unwrap_err();
    assert!(
        matches!(e, PlotError::Invalid { ref field, .. } if field == "rate_bounds"),
        "{e}"
    );

    let p = dir.join("slack.svg");
    assert!(plot::has_slack(&r.limits));
    plot::tracking_slack(&r.limits, "limits", &p, f).unwrap();
    let (_, t) = svg_texts(&p);
    for run in &r.limits.runs {
        let l = run.limits.as_ref().unwrap();
        has(
            &t,
            &format!(
                "{}: max {:.4}, mean {:.4}",
                run.solver, l.largest_slack, l.mean_slack
            ),
            &p,
        );
    }
    has(&t, "slack_max (units of z)", &p);
    assert!(!plot::has_slack(&r.aggressive));
    assert!(plot::tracking_slack(&r.aggressive, "", &p, f).is_err());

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
            "rates",
            Box::new(|p| plot::tracking_rates(&r.limits, "limits", p, f)),
        ),
        (
            "slack",
            Box::new(|p| plot::tracking_slack(&r.limits, "limits", p, f)),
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
        if name == "inputs" || name == "rates" {
            // four (six) panels, two dashed bound (rate limit) lines each across the width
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

/// The text of `md` from the line starting with `start` to the next line starting with `end`.
fn section<'a>(md: &'a str, start: &str, end: &str) -> &'a str {
    let a = md
        .find(&format!("\n{start}"))
        .unwrap_or_else(|| panic!("no section {start:?}"));
    let rest = &md[a + 1..];
    let b = rest[1..]
        .find(&format!("\n{end}"))
        .map_or(rest.len(), |b| b + 1);
    &rest[..b]
}

/// The report's number format (`words::num`), written out for the test.
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

/// `(largest excess, samples beyond by more than 1e-9·max(1, |limit|))` of `v` against `[lo, hi]`.
fn beyond(v: &[f64], lo: f64, hi: f64) -> (f64, u64) {
    let (mut m, mut n) = (0.0_f64, 0);
    for &x in v {
        let (e, limit) = if x > hi {
            (x - hi, hi)
        } else {
            ((lo - x).max(0.0), lo)
        };
        m = m.max(e);
        if e > 1e-9 * limit.abs().max(1.0) {
            n += 1;
        }
    }
    (m, n)
}

/// The limits subsection of (b): the limits listed, and every statement's numbers and words
/// recomputed from the run's traces.
fn limits_statements_agree(md: &str, lim: &TrackingReport) {
    let part = section(md, "### With rate and output limits", "## (c)");
    let samples = lim.time.len();
    assert!(part
        .contains("- rate limits (hard, per sample): Δu_0 ∈ [-0.15, 0.15], Δu_1 ∈ [-0.15, 0.15]."));
    assert!(part.contains(
        "- output limits over the whole prediction: z_0 ∈ [-1.6, 1.6] (soft, weight 50), z_1 \
         unbounded."
    ));
    // the plots of the case are embedded here
    for f in ["rates", "slack", "outputs", "inputs"] {
        assert!(part.contains(&format!("](tracking_limits_{f}.svg)")), "{f}");
    }
    // the comparison with both baselines is here too
    for b in ["unconstrained_ls", "unconstrained_clipped"] {
        assert!(part.contains(&format!("- `clarabel_qp` against the `{b}` baseline")));
    }
    // the reference itself leaves the position limit
    let (rx, rn) = beyond(&lim.reference[0], -POSITION, POSITION);
    assert!(rn > 0);
    let l = line_with(
        part,
        &["- Output 0 against its limits [-1.6, 1.6]: the reference"],
    );
    assert_eq!(l.len(), 1, "{l:?}");
    assert!(
        l[0].contains(&format!(
            "by up to {} in {rn} of {samples} samples",
            num(rx)
        )),
        "{}",
        l[0]
    );
    println!("{}", l[0]);
    let by = |n: &str| lim.runs.iter().find(|x| x.solver == n).unwrap();
    let mut violation = std::collections::HashMap::new();
    for run in &lim.runs {
        let (m, n) = beyond(&run.z[0], -POSITION, POSITION);
        violation.insert(run.solver.clone(), m);
        let l = line_with(part, &[&format!("  - `{}`: output 0 ", run.solver)]);
        assert_eq!(l.len(), 1, "{l:?}");
        assert!(n > 0, "{} stays within ±1.6 m", run.solver);
        assert!(
            l[0].contains(&format!(
                "beyond its limits by up to {} in {n} of {samples} samples",
                num(m)
            )),
            "{}",
            l[0]
        );
        println!("{}", l[0]);
        // Δu of the commanded and the applied input against ±0.15
        let inc = |u: &[f64]| plot::increments(u);
        let cmd: Vec<(f64, u64)> = run
            .u_commanded
            .iter()
            .map(|u| beyond(&inc(u), -RATE, RATE))
            .collect();
        let app: Vec<(f64, u64)> = run
            .u_applied
            .iter()
            .map(|u| beyond(&inc(u), -RATE, RATE))
            .collect();
        let l = line_with(part, &[&format!("- `{}` ", run.solver), "rate limit"]);
        assert_eq!(l.len(), 1, "{l:?}");
        if cmd.iter().any(|c| c.1 > 0) {
            for (j, (m, n)) in cmd.iter().enumerate() {
                assert!(
                    l[0].contains(&format!(
                        "input {j} in {n} samples (largest excess {})",
                        num(*m)
                    )),
                    "{}",
                    l[0]
                );
            }
            assert!(l[0].contains("commands increments beyond the rate limits"));
        } else {
            assert!(l[0].contains("keeps every commanded increment within the rate limits"));
        }
        assert_eq!(
            l[0].contains("every applied increment within them"),
            app.iter().all(|a| a.1 == 0),
            "{}",
            l[0]
        );
        let active = run
            .limits
            .as_ref()
            .unwrap()
            .active_rate_bounds
            .iter()
            .filter(|&&a| a > 0)
            .count();
        assert!(
            l[0].contains(&format!(
                "a rate limit active in {active} of {samples} samples"
            )),
            "{}",
            l[0]
        );
        println!("{}", l[0]);
        // slack, from the per-sample trace
        let trace = &run.limits.as_ref().unwrap().slack_max;
        let with = trace.iter().filter(|&&x| x > 0.0).count();
        let (max, mean) = (
            trace.iter().copied().fold(0.0, f64::max),
            trace.iter().sum::<f64>() / samples as f64,
        );
        let l = line_with(part, &[&format!("- `{}` ", run.solver), "slack"]);
        assert_eq!(l.len(), 1, "{l:?}");
        if with > 0 {
            assert!(
                l[0].contains(&format!(
                    "(slack > 0) in {with} of {samples} samples: largest slack {}, mean {}",
                    num(max),
                    num(mean)
                )),
                "{}",
                l[0]
            );
        } else {
            assert!(l[0].contains("reports no slack"), "{}", l[0]);
        }
        println!("{}", l[0]);
    }
    // the verdicts on the position limit: the QP against each baseline
    for b in ["unconstrained_ls", "unconstrained_clipped"] {
        let (q, v) = (violation["clarabel_qp"], violation[b]);
        let word = Verdict::lower_is_better(q, v).word();
        let l = line_with(
            part,
            &[
                "- output 0 largest violation: `clarabel_qp`",
                &format!("`{b}` — "),
            ],
        );
        assert_eq!(l.len(), 1, "{l:?}");
        assert!(
            l[0].contains(&format!("{} vs {} `{b}` — {word} (", num(q), num(v))),
            "{}",
            l[0]
        );
        println!("{}", l[0]);
    }
    // what the run shows: the naive law breaks the rate limits, the QP alone softens the
    // position limit, and it goes less far beyond it than either baseline
    let naive = by("unconstrained_ls").limits.as_ref().unwrap();
    assert!(naive.rates.iter().any(|x| x.excess_samples_commanded > 0));
    assert!(by("clarabel_qp").limits.as_ref().unwrap().largest_slack > 0.0);
    for b in ["unconstrained_ls", "unconstrained_clipped"] {
        assert!(violation["clarabel_qp"] < violation[b], "{violation:?}");
    }
}

#[test]
fn report_statements_agree_with_the_numbers() {
    let r = reports();
    let dir = out_dir("report");
    let (path, plots) = report::write_report(&studies(r), &facts(r), &dir, Format::Svg).unwrap();
    let md = std::fs::read_to_string(&path).unwrap();
    // every plot is embedded and exists: 4 per tracking case, plus Δu and slack with limits
    assert_eq!(plots.len(), 4 + 4 + 6 + 2 + 2);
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

    // (b) every QP figure against each baseline (the aggressive case: (b) up to its normal
    // reference subsection)
    let b_part = section(&md, "## (b) ", "### Normal reference");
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
                b_part,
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
    assert!(b_part.contains("The bounds bind: the unconstrained law commands inputs outside them"));
    assert!(
        !b_part.contains("The controller's limits beyond the input box"),
        "no limits, no limits text"
    );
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
        let lines = line_with(
            b_part,
            &[&format!("- output {i} RMSE (m): "), " vs ", " — "],
        );
        let windup: Vec<_> = lines.iter().filter(|l| !l.contains('`')).collect();
        assert_eq!(windup.len(), 1, "{windup:?}");
        let word = Verdict::lower_is_better(c, n).word();
        assert!(windup[0].contains(&format!("— {word} (")), "{}", windup[0]);
        println!("windup: {}", windup[0].trim());
    }

    // (b) with rate and output limits
    limits_statements_agree(&md, &r.limits);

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
    for (case, rep) in [
        ("normal reference", &r.normal),
        ("aggressive reference", &r.aggressive),
        ("with rate and output limits", &r.limits),
    ] {
        for run in &rep.runs {
            let lines = line_with(&md, &[&format!("- `{}` ({case}): p50", run.solver)]);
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
    // header, rule, the tracking runs of the three cases, designs, ρ points
    assert_eq!(
        lines.len(),
        2 + r.normal.runs.len()
            + r.aggressive.runs.len()
            + r.limits.runs.len()
            + r.prediction.designs.len()
            + r.ltr.points.len()
    );
    for run in &r.limits.runs {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("tracking (limits)") && l.contains(&run.solver)),
            "{}",
            run.solver
        );
    }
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
        // a tracking report with limits is the limits case whatever its name
        write("tracking_other.json", StudyFile::Tracking(r.limits.clone())),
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
    assert!(md.contains("### With rate and output limits"));
    assert!(md.contains("](tracking_limits_rates.png)"));
    assert!(out.join("tracking_limits_slack.png").is_file());
    assert!(table.contains("tracking (limits)"));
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
