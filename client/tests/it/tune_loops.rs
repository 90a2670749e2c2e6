//! `ltrmpc tune FILE --plot DIR`: the loops the figures draw, computed from the `TuneResponse`
//! matrices (client/src/loops.rs), against python-control (fixtures/tune_loops.json, written by
//! scripts/fixtures/gen_tune_loops.py) and the server's own analysis; the figures as files; the
//! command line against a server started here.

use std::path::{Path, PathBuf};

use ltrmpc_client::file::TuneFile;
use ltrmpc_client::loops::{design_of, tuning_loops, LoopDesign, TuningLoops};
use ltrmpc_client::plot::{tune_plots, Format, FIGURE_SIZE};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind, convert, serve_with_shutdown, Limits, ServerConfig};
use serde_json::Value;

const QUADROTOR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/quadrotor.toml");

fn fixture() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/tune_loops.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("fixture reads")).expect("json")
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ltrmpc-tune-loops-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn pm(v: &Value) -> Option<pb::Matrix> {
    Some(pb::Matrix {
        rows: v["rows"].as_u64().expect("rows") as u32,
        cols: v["cols"].as_u64().expect("cols") as u32,
        data: v["data"]
            .as_array()
            .expect("data")
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect(),
    })
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// The `TuneResponse` of a fixture case, from its exported matrices alone.
fn response_of(case: &Value) -> pb::TuneResponse {
    let c = &case["controller"];
    let estimate = match c["estimate"].as_str() {
        Some("filtered") => pb::EstimateForm::Filtered,
        Some("predicted") => pb::EstimateForm::Predicted,
        other => panic!("estimate {other:?}"),
    };
    let d = &case["diagnostics"];
    pb::TuneResponse {
        controller_id: case["name"].as_str().unwrap_or_default().to_string(),
        controller: Some(pb::Controller {
            sample_time: c["sample_time"].as_f64().expect("ts"),
            horizon: c["horizon"].as_u64().expect("horizon") as u32,
            a_nk: pm(&c["a_nk"]),
            b_nk: pm(&c["b_nk"]),
            c_meas: pm(&c["c_meas"]),
            a_dk: pm(&c["a_dk"]),
            x_k: pm(&c["x_k"]),
            l_nk: pm(&c["l_nk"]),
            l_dk: pm(&c["l_dk"]),
            filter_gain: pm(&c["filter_gain"]),
            c_dk: pm(&c["c_dk"]),
            first_move: Some(pb::FirstMoveGains {
                state: pm(&c["first_move"]["state"]),
                previous_input: pm(&c["first_move"]["previous_input"]),
                reference: None,
            }),
            estimate: estimate as i32,
            ..Default::default()
        }),
        diagnostics: Some(pb::Diagnostics {
            gamma: d["gamma"].as_f64().expect("gamma"),
            gamma_min: d["gamma_min"].as_f64().expect("gamma_min"),
            ltr_error: d["ltr_error"].as_f64().expect("ltr_error"),
            ..Default::default()
        }),
    }
}

/// Largest difference of two σ tables, relative to each frequency's largest σ (G and G K have
/// rank m < l: their last σ are rounding noise, equal only to that scale).
fn sigma_difference(ours: &[Vec<f64>], reference: &Value) -> f64 {
    let reference = reference.as_array().expect("rows");
    assert_eq!(ours.len(), reference.len(), "frequencies");
    let mut worst = 0.0_f64;
    for (a, b) in ours.iter().zip(reference) {
        let b = floats(b);
        assert_eq!(a.len(), b.len(), "singular values per frequency");
        let scale = b[0].max(1e-300);
        for (x, y) in a.iter().zip(&b) {
            worst = worst.max((x - y).abs() / scale);
        }
    }
    worst
}

/// Every pole of `a` within `tol` of one of `b` (poles at the origin, which the reference's
/// unit delay adds in the regulator form, left out of both).
fn same_poles(a: &[(f64, f64)], b: &[(f64, f64)], tol: f64) -> f64 {
    let keep = |p: &&(f64, f64)| p.0.hypot(p.1) > 1e-9;
    let (a, b): (Vec<_>, Vec<_>) = (
        a.iter().filter(keep).collect(),
        b.iter().filter(keep).collect(),
    );
    assert_eq!(a.len(), b.len(), "pole counts: {a:?} vs {b:?}");
    let mut worst = 0.0_f64;
    for (x, y) in [(&a, &b), (&b, &a)] {
        for p in x {
            let d = y
                .iter()
                .map(|q| (p.0 - q.0).hypot(p.1 - q.1))
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
        }
    }
    assert!(worst < tol, "poles differ by {worst:.3e}");
    worst
}

fn pairs(v: &Value) -> Vec<(f64, f64)> {
    v.as_array()
        .expect("poles")
        .iter()
        .map(|p| (p[0].as_f64().expect("re"), p[1].as_f64().expect("im")))
        .collect()
}

/// Agreement of the σ tables with python-control, relative to each frequency's σ_max. Measured
/// (`cargo test -p ltrmpc-client --test it tune_loops -- --nocapture`): up to 5.4e-8 on the
/// quadrotor's observer loop (3.5e-8 on the regulator's G K, 1e-12 or less elsewhere), whose A has
/// the eigenvalues 1 and 0.694 four times each; the core's
/// `lti::freqresp` balances A alone before its Hessenberg solve, and the same matrices evaluated by
/// a plain LU solve of (zI − A) agree with python-control to 1e-15 (see the report of this change).
const SIGMA_TOL: f64 = 1e-7;

#[test]
fn the_loops_drawn_are_python_controls() {
    let fx = fixture();
    for case in fx["cases"].as_array().expect("cases") {
        let name = case["name"].as_str().expect("name");
        let resp = response_of(case);
        let omega = floats(&case["omega"]);
        let design = LoopDesign {
            bandwidth: case["bandwidth"].as_f64(),
            shaped_plant: None,
        };
        let r = tuning_loops(&resp, &design, Some(&omega)).expect("loops");
        let s = &case["sigma"];
        for (what, ours) in [
            ("dfl", &r.sweep.sigma_l_dfl),
            ("plant", &r.sigma_plant),
            ("afl", &r.sweep.sigma_l_afl),
            ("s_dfl", &r.sigma_s_dfl),
            ("t_dfl", &r.sweep.sigma_t_dfl),
            ("s_afl", &r.sweep.sigma_s_afl),
            ("t_afl", &r.sweep.sigma_t_afl),
        ] {
            let d = sigma_difference(ours, &s[what]);
            println!("{name} σ({what}): largest relative difference {d:.2e}");
            assert!(
                d < SIGMA_TOL,
                "{name} σ({what}) differs from python-control by {d:.3e}"
            );
        }
        let d = same_poles(&r.observer_poles, &pairs(&case["observer_poles"]), 1e-6);
        println!("{name} observer poles: {d:.2e}");
        let d = same_poles(
            &r.closed_loop_poles,
            &pairs(&case["closed_loop_poles"]),
            1e-6,
        );
        println!("{name} closed-loop poles: {d:.2e}");
    }
}

/// The response's `ltr_error` is the server's sweep on its grid (10⁻²·ω_B to Nyquist, 200
/// points): the same sweep of the exported matrices gives it back.
#[test]
fn the_servers_ltr_error_comes_back_from_the_exported_matrices() {
    let fx = fixture();
    for case in fx["cases"].as_array().expect("cases") {
        let resp = response_of(case);
        let wb = case["bandwidth"].as_f64().expect("bandwidth");
        let ts = case["controller"]["sample_time"].as_f64().expect("ts");
        let grid = ltrmpc::tuning::analysis::nyquist_grid(1e-2 * wb, ts, 200);
        let design = LoopDesign {
            bandwidth: Some(wb),
            shaped_plant: None,
        };
        let r = tuning_loops(&resp, &design, Some(&grid)).expect("loops");
        let server = resp.diagnostics.as_ref().expect("diagnostics").ltr_error;
        let rel = (r.sweep.ltr_error - server).abs() / server;
        println!(
            "{}: e_LTR server {server:.12}, from the matrices {:.12} (relative {rel:.1e})",
            case["name"], r.sweep.ltr_error
        );
        assert!(rel < 1e-9, "e_LTR {} vs {server}", r.sweep.ltr_error);
    }
}

/// The quadrotor request of examples/quadrotor.toml, tuned by the library as the server does.
fn quadrotor() -> (pb::TuneRequest, pb::TuneResponse) {
    let req = TuneFile::read(QUADROTOR)
        .expect("example parses")
        .to_request()
        .expect("example converts");
    let (plant, spec) = convert::tune_request(&req, &Limits::default()).expect("valid");
    let ctrl = ltrmpc::tuning::tune(&plant, &spec).expect("tunes");
    (req.clone(), convert::tune_response("quadrotor", &ctrl))
}

fn quadrotor_loops() -> (pb::TuneRequest, pb::TuneResponse, TuningLoops) {
    let (req, resp) = quadrotor();
    let design = design_of(&req).expect("design");
    let loops = tuning_loops(&resp, &design, None).expect("loops");
    (req, resp, loops)
}

#[test]
fn the_observer_loop_crosses_over_near_the_bandwidth() {
    let (_, _, r) = quadrotor_loops();
    let wb = r.bandwidth.expect("loop-shaped");
    let s = &r.sweep;
    let l = s.sigma_l_dfl[0].len();
    for i in 0..l {
        // the first frequency at which σ_i(Ψ_k J_k) falls below 1, interpolated in log-log
        let k = (1..s.omega.len())
            .find(|&k| s.sigma_l_dfl[k - 1][i] >= 1.0 && s.sigma_l_dfl[k][i] < 1.0)
            .unwrap_or_else(|| panic!("σ_{i} never crosses 1"));
        let (w0, w1) = (s.omega[k - 1].ln(), s.omega[k].ln());
        let (g0, g1) = (s.sigma_l_dfl[k - 1][i].ln(), s.sigma_l_dfl[k][i].ln());
        let wc = (w0 + (w1 - w0) * g0 / (g0 - g1)).exp();
        println!("σ_{i}(Ψ_k J_k) crosses 0 dB at {wc:.4} rad/s (ω_B = {wb})");
        assert!(
            wc > wb / 1.5 && wc < wb * 1.5,
            "crossover {wc} not near ω_B = {wb}"
        );
    }
    // the inverse weight makes the shaped plant exactly the target: Ψ W1 = (ω_B/s)·I
    let gs = r.sigma_shaped.as_ref().expect("shaped plant");
    let mut worst = 0.0_f64;
    for (w, row) in s.omega.iter().zip(gs) {
        for v in row {
            worst = worst.max((v * w / wb - 1.0).abs());
        }
    }
    println!("σ(G_s) vs ω_B/ω: largest relative difference {worst:.2e}");
    assert!(worst < 1e-8, "σ(G_s) departs from ω_B/ω by {worst}");
}

/// Parse an SVG of the figure size and return its texts.
fn svg_texts(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).expect("svg reads");
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not well-formed XML: {e}", path.display()));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg");
    assert_eq!(
        root.attribute("width"),
        Some(FIGURE_SIZE.0.to_string().as_str())
    );
    assert_eq!(
        root.attribute("height"),
        Some(FIGURE_SIZE.1.to_string().as_str())
    );
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.descendants().filter_map(|t| t.text()).collect::<String>())
        .collect()
}

fn has(texts: &[String], want: &str, path: &Path) {
    assert!(
        texts.iter().any(|t| t.contains(want)),
        "{}: no text {want:?} in {texts:?}",
        path.display()
    );
}

/// A PNG of the figure size with something drawn on it; returns its non-white pixel count.
fn png_ink(path: &Path) -> usize {
    let file = std::fs::File::open(path).expect("png opens");
    let mut dec = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{} is not a PNG: {e}", path.display()));
    let mut buf = vec![0; dec.output_buffer_size()];
    let info = dec.next_frame(&mut buf).expect("frame");
    assert_eq!((info.width, info.height), FIGURE_SIZE, "{}", path.display());
    buf[..info.buffer_size()]
        .chunks(3)
        .filter(|p| p.iter().any(|&c| c < 250))
        .count()
}

#[test]
fn the_figures_are_valid_svg_and_png_with_gamma_and_the_target() {
    let (req, resp, _) = quadrotor_loops();
    let d = resp.diagnostics.as_ref().expect("diagnostics");
    let gamma = format!("γ = {:.4}, γ_min = {:.4}", d.gamma, d.gamma_min);
    let dir = out_dir("files");
    let files = tune_plots(&req, &resp, &dir, Format::Svg).expect("svg figures");
    assert_eq!(
        files,
        vec![dir.join("loop_shape.svg"), dir.join("poles.svg")]
    );
    let shape = svg_texts(&files[0]);
    for want in [
        gamma.as_str(),
        "σ(Ψ_k J_k), observer loop (designed)",
        "σ(G_s), shaped plant W2 Ψ W1 (continuous)",
        "σ(G K), achieved by the unconstrained MPC",
        "σ(G), plant",
        "target ω_B/ω, ω_B = 0.9 rad/s",
        "σ_max(S), designed",
        "σ_max(T), achieved",
    ] {
        has(&shape, want, &files[0]);
    }
    let poles = svg_texts(&files[1]);
    for want in [
        gamma.as_str(),
        "observer poles eig(A − L C)",
        "unit circle",
        "Re z",
    ] {
        has(&poles, want, &files[1]);
    }
    let files = tune_plots(&req, &resp, &dir, Format::Png).expect("png figures");
    for f in &files {
        let ink = png_ink(f);
        println!("{}: {ink} non-white pixels", f.display());
        assert!(ink > 20_000, "{} is nearly blank ({ink})", f.display());
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_malformed_controller_names_the_field() {
    let (_, resp) = quadrotor();
    let design = LoopDesign::default();
    let mut bad = resp.clone();
    let c = bad.controller.as_mut().expect("controller");
    if let Some(fm) = c.first_move.as_mut() {
        fm.state = Some(pb::Matrix {
            rows: 2,
            cols: 3,
            data: vec![0.0; 6],
        });
    }
    let e = tuning_loops(&bad, &design, None).expect_err("wrong shape");
    assert_eq!(e.field, "controller.first_move.state", "{e}");
    assert!(e.reason.contains("expected 2x12"), "{e}");
    let mut bad = resp.clone();
    if let Some(m) = bad.controller.as_mut().and_then(|c| c.l_nk.as_mut()) {
        m.data[3] = f64::NAN;
    }
    let e = tuning_loops(&bad, &design, None).expect_err("NaN");
    assert_eq!(e.field, "controller.l_nk", "{e}");
    let mut bad = resp;
    if let Some(c) = bad.controller.as_mut() {
        c.filter_gain = None;
    }
    let e = tuning_loops(&bad, &design, None).expect_err("missing");
    assert_eq!(e.field, "controller.filter_gain", "{e}");
    assert!(e.reason.contains("missing"), "{e}");
}

/// `ltrmpc tune examples/quadrotor.toml --plot DIR` against a server started here on a free
/// loopback port: exit 0, the figures' paths printed, the files PNG; a bad `--format` refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tune_plot_on_the_command_line() {
    let data = out_dir("srv");
    let (listener, addr) = bind("127.0.0.1:0".parse().expect("address"))
        .await
        .expect("bind");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve_with_shutdown(
        ServerConfig {
            data_dir: data.clone(),
            ..ServerConfig::default()
        },
        listener,
        async {
            let _ = rx.await;
        },
    ));
    let url = format!("http://{addr}");
    let dir = out_dir("cli");
    let run = |args: Vec<String>| {
        tokio::task::spawn_blocking(move || {
            std::process::Command::new(env!("CARGO_BIN_EXE_ltrmpc"))
                .args(args)
                .output()
                .expect("ltrmpc runs")
        })
    };
    let args = |format: &str| {
        vec![
            "--server".into(),
            url.clone(),
            "tune".into(),
            QUADROTOR.into(),
            "--plot".into(),
            dir.display().to_string(),
            "--format".into(),
            format.into(),
        ]
    };
    let out = run(args("png")).await.expect("joins");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "ltrmpc failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("gamma_min: 1.414214  gamma: 1.555635"),
        "{stdout}"
    );
    for name in ["loop_shape.png", "poles.png"] {
        let p = dir.join(name);
        assert!(
            stdout.contains(&format!("wrote {}", p.display())),
            "{name} not printed: {stdout}"
        );
        assert!(png_ink(&p) > 20_000, "{name}");
    }
    let out = run(args("gif")).await.expect("joins");
    assert!(!out.status.success(), "gif accepted");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("format"), "{stderr}");
    let _ = tx.send(());
    let _ = server.await;
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(data);
}

/// A Kalman observer (output integrators: C_dk ≠ 0): no target, no shaped plant, no γ; the
/// figures are drawn all the same and the loops still give back the server's e_LTR.
#[test]
fn a_kalman_tuning_is_drawn_without_target() {
    let base = std::fs::read_to_string(QUADROTOR).expect("example reads");
    let ls =
        "[spec.observer.loop_shaping]\nbandwidth = 0.9\npreset = \"inverse\"\ngamma_factor = 1.1\n";
    assert!(base.contains(ls), "the example's observer section moved");
    let toml = base.replace(
        ls,
        "[spec.observer.kalman]\ndisturbance = \"output_integrators\"\n",
    );
    let dir = out_dir("kalman");
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("kalman.toml");
    std::fs::write(&path, toml).expect("writes");
    let req = TuneFile::read(path.to_str().expect("utf-8"))
        .expect("parses")
        .to_request()
        .expect("converts");
    let (plant, spec) = convert::tune_request(&req, &Limits::default()).expect("valid");
    let ctrl = ltrmpc::tuning::tune(&plant, &spec).expect("tunes");
    let resp = convert::tune_response("kalman", &ctrl);
    let design = design_of(&req).expect("design");
    assert!(design.bandwidth.is_none() && design.shaped_plant.is_none());
    let c = resp.controller.as_ref().expect("controller");
    let c_dk = c.c_dk.as_ref().expect("c_dk");
    assert!(c_dk.data.iter().any(|v| *v != 0.0), "C_dk is zero");
    // the server's grid of a Kalman tuning: 10⁻⁴·Nyquist to Nyquist, 200 points
    let grid = ltrmpc::tuning::analysis::nyquist_grid(
        1e-4 * std::f64::consts::PI / c.sample_time,
        c.sample_time,
        200,
    );
    let r = tuning_loops(&resp, &design, Some(&grid)).expect("loops");
    let server = resp.diagnostics.as_ref().expect("diagnostics").ltr_error;
    println!(
        "Kalman: e_LTR server {server:.12}, from the matrices {:.12}",
        r.sweep.ltr_error
    );
    assert!((r.sweep.ltr_error - server).abs() <= 1e-9 * server);
    let files = tune_plots(&req, &resp, &dir.join("plots"), Format::Svg).expect("figures");
    let texts = svg_texts(&files[0]);
    has(&texts, "Kalman observer (no γ)", &files[0]);
    assert!(
        !texts
            .iter()
            .any(|t| t.contains("target ω_B/ω") || t.contains("σ(G_s)")),
        "a target or shaped plant drawn for a Kalman observer"
    );
    let _ = std::fs::remove_dir_all(dir);
}
