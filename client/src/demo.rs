//! `ltrmpc demo`: the whole reproduction of the paper's quadrotor experiment through the service.
//! Without a server URL it starts one in process on a free loopback port; then it tunes the
//! quadrotor of `examples/quadrotor.toml` (with the `input_disturbance` weight, so that the wind
//! is a disturbance state), runs the tracking study on the normal and the aggressive reference
//! (the Clarabel QP with the ±1 bounds against both unconstrained baselines: the naive law clipped
//! by the actuator, and the law clipped in the controller with its observer fed the clipped
//! input), tunes the same plant and weights with N = 30, rate limits (±0.15 per sample) and a soft
//! position limit (output 0 within [−0.25, 4.25] m, weight 50) and runs the aggressive reference with it
//! against the same two baselines, then the
//! prediction study (paper Fig. 3) over 5 noise seeds on two true plants (the docs/quadrotor.md
//! one, and the same with wind and noise only) and the LTR study (ρ = 1e-1 … 1e-6), measures the per-step
//! round trip of `Control`, and writes the study files, the plots and `report.md`.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use ltrmpc::study::{LtrReport, PredictionReport, TimeStats, TrackingReport};
use ltrmpc_proto::v1 as pb;

use crate::file::TuneFile;
use crate::plot::Format;
use crate::report::{self, PlantLabel, Studies, TuningFacts};
use crate::{Client, ClientError};

/// The example plant and spec the demo tunes.
const EXAMPLE: &str = include_str!("../../examples/quadrotor.toml");

/// The ρ values of the LTR study.
pub const LTR_RHOS: [f64; 6] = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6];

/// The rate limit of the limits run, per input, per sample: `|Δu| ≤ 0.15`.
pub const LIMITS_RATE: f64 = 0.15;

/// The soft position limit of the limits run: output 0 (x) within `[−0.25, 4.25]` m, a quarter
/// metre outside the square the reference flies (x from 0 to 4 m): the reference keeps to it, an
/// overshoot does not.
pub const LIMITS_POSITION: [f64; 2] = [-0.25, 4.25];

/// The soft weight of the position limit.
pub const LIMITS_SOFT_WEIGHT: f64 = 50.0;

/// The horizon of the limits run. Shorter than the example's N = 50 to keep the demo fast: with
/// the rate and output rows the Clarabel step takes p50 6.8–7.5 ms at N = 50 and 2.1–2.8 ms at
/// N = 30 on the development machine (docs/reproduction.md); N = 30 is also the horizon of the
/// limits fixture checked against cvxpy (`fixtures/limits_ref.json`).
pub const LIMITS_HORIZON: u32 = 30;

/// Noise seeds of each prediction study of the demo (seeds 1 … 5). Few, to keep the demo fast:
/// each seed reruns the driving loop and every design; `core/tests/it/study_seeds.rs` runs 10.
pub const PREDICTION_SEEDS: u32 = 5;

/// The true plant of the demo's first prediction study, as the report names it: the
/// docs/quadrotor.md true plant.
pub const FULL_PLANT: PlantLabel<'static> = PlantLabel {
    short: "full mismatch",
    description: "the docs/quadrotor.md true plant: real input gains ×0.85 (u_θ) and ×1.1 (u_ψ) \
                  against the controller's table, 5 % cross-coupling, wind d = (0.03, −0.03), \
                  measurement noise σ = 0.02 m on positions and 0.05 m/s on velocities, actuator \
                  bounds ±1.",
};

/// The true plant of the demo's second prediction study: the same without gain mismatch or
/// coupling (the earlier prototype's true plant).
pub const WIND_NOISE_PLANT: PlantLabel<'static> = PlantLabel {
    short: "wind + noise",
    description: "the docs/quadrotor.md true plant with wind and noise only: the controller's own \
                  input gains (factors 1, no cross-coupling), wind d = (0.03, −0.03), measurement \
                  noise σ = 0.02 m on positions and 0.05 m/s on velocities, actuator bounds ±1.",
};

/// The wind + noise true plant ([`WIND_NOISE_PLANT`]) as a request field.
pub fn wind_noise_truth() -> pb::TruePlant {
    let t = ltrmpc::sim::quadrotor_truth();
    let m = |a: &ltrmpc::lti::Mat| pb::Matrix {
        rows: a.nrows() as u32,
        cols: a.ncols() as u32,
        data: a.transpose().as_slice().to_vec(),
    };
    pb::TruePlant {
        nominal: false,
        a: Some(m(&t.a)),
        b: Some(m(&t.b)),
        coupling: None,
        c_meas: Some(m(&t.c_meas)),
        c_control: Some(m(&t.c_control)),
        input_gain: t
            .input_gain
            .iter()
            .map(|g| pb::InputGainTable {
                abs_input: g.abs_input.clone(),
                relative_gain: g.relative_gain.clone(),
            })
            .collect(),
        gain_factor: vec![1.0; t.ninputs()],
        disturbance: t.disturbance.clone(),
        lower: t.lower.clone(),
        upper: t.upper.clone(),
        noise_std: t.noise_std.clone(),
        seed: t.seed,
        x0: Vec::new(),
    }
}

/// Steps of the `Control` round-trip measurement, per solver.
pub const ROUND_TRIP_STEPS: usize = 400;

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The example file does not describe a valid request.
    #[error("examples/quadrotor.toml: {0}")]
    Example(String),
    /// The in-process server could not start.
    #[error("cannot start the in-process server: {0}")]
    Server(String),
    /// A call failed.
    #[error("{stage}: {source}")]
    Call {
        /// What the demo was doing.
        stage: String,
        /// The error.
        source: ClientError,
    },
    /// A report does not parse as its study's report.
    #[error("the {kind} report does not parse: {source}")]
    Json {
        /// The study kind.
        kind: String,
        /// Why.
        source: serde_json::Error,
    },
    /// The report or the plots could not be written.
    #[error(transparent)]
    Report(#[from] report::ReportError),
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// What the demo runs.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// The server to use; `None` starts one in process.
    pub server: Option<String>,
    /// Bearer token for an external server.
    pub token: Option<String>,
    /// The output directory (study JSON files, plots, `report.md`).
    pub out: PathBuf,
    /// Plot format.
    pub format: Format,
    /// Shorten the tracking runs to this many seconds (`None` = the whole reference).
    pub duration: Option<f64>,
    /// Show progress bars on stderr.
    pub progress: bool,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            server: None,
            token: None,
            out: PathBuf::from(report::DEFAULT_OUT_DIR),
            format: Format::Svg,
            duration: None,
            progress: true,
        }
    }
}

/// Per-step round trip of `Control` for one solver, measured by the client.
#[derive(Debug, Clone)]
pub struct RoundTrip {
    /// The solver.
    pub solver: String,
    /// Round-trip time per step (client send → response), µs.
    pub round_trip_us: TimeStats,
    /// The solver time the server reported, µs.
    pub solve_us: TimeStats,
}

/// What the demo produced.
#[derive(Debug)]
pub struct DemoOutcome {
    /// `report.md`.
    pub report: PathBuf,
    /// The study files and plots written.
    pub files: Vec<PathBuf>,
    /// The terminal summary.
    pub summary: String,
    /// Wall time of the whole demo.
    pub elapsed: Duration,
}

/// The tune request of the demo: the example file with the `input_disturbance` weight.
pub fn tune_request() -> Result<pb::TuneRequest, DemoError> {
    let file: TuneFile = toml::from_str(EXAMPLE).map_err(|e| DemoError::Example(e.to_string()))?;
    let mut req = file.to_request().map_err(DemoError::Example)?;
    let design = req
        .spec
        .as_mut()
        .and_then(|s| s.observer.as_mut())
        .and_then(|o| o.design.as_mut());
    match design {
        Some(pb::observer_design::Design::LoopShaping(ls)) => {
            ls.preset = pb::WeightPreset::InputDisturbance as i32;
            Ok(req)
        }
        _ => Err(DemoError::Example(
            "spec.observer must be a loop-shaping design".into(),
        )),
    }
}

/// The tune request of the limits run: [`tune_request`] with the horizon `LIMITS_HORIZON`, rate
/// limits `±LIMITS_RATE` on both inputs and the soft limit `LIMITS_POSITION` (weight
/// `LIMITS_SOFT_WEIGHT`) on output 0 over the whole prediction; output 1 unbounded.
pub fn limits_tune_request() -> Result<pb::TuneRequest, DemoError> {
    let mut req = tune_request()?;
    let spec = req
        .spec
        .as_mut()
        .ok_or_else(|| DemoError::Example("the example has no spec".into()))?;
    spec.horizon = LIMITS_HORIZON;
    spec.rate_bounds = Some(pb::InputRateBounds {
        lower: vec![-LIMITS_RATE; 2],
        upper: vec![LIMITS_RATE; 2],
    });
    spec.output_bounds = Some(pb::OutputBounds {
        lower: vec![LIMITS_POSITION[0], f64::NEG_INFINITY],
        upper: vec![LIMITS_POSITION[1], f64::INFINITY],
        soft_weight: vec![LIMITS_SOFT_WEIGHT, 0.0],
        first_step: 0,
        last_step: 0,
    });
    Ok(req)
}

fn call<T>(stage: &str, r: Result<T, ClientError>) -> Result<T, DemoError> {
    r.map_err(|source| DemoError::Call {
        stage: stage.to_string(),
        source,
    })
}

fn bar(progress: bool, what: &str) -> indicatif::ProgressBar {
    if !progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed}] [{bar:32}] {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    bar.set_message(what.to_string());
    bar
}

/// Run one study and parse its report.
async fn study<T: serde::de::DeserializeOwned>(
    client: &mut Client,
    req: pb::StudyRequest,
    name: &str,
    opts: &DemoOptions,
    files: &mut Vec<PathBuf>,
) -> Result<(T, f64), DemoError> {
    let b = bar(opts.progress, name);
    let result = client
        .study_report(req, |p| {
            b.set_position((p.fraction.clamp(0.0, 1.0) * 1000.0) as u64);
            b.set_message(format!("{name}: {}", p.stage));
        })
        .await;
    b.finish_and_clear();
    let rep = call(name, result)?;
    let doc = crate::study::output_document(&rep).map_err(|source| DemoError::Json {
        kind: rep.kind.clone(),
        source,
    })?;
    let path = opts.out.join(format!("{name}.json"));
    let text = serde_json::to_string(&doc).map_err(|source| DemoError::Json {
        kind: rep.kind.clone(),
        source,
    })?;
    std::fs::write(&path, text).map_err(|source| DemoError::Io {
        path: path.display().to_string(),
        source,
    })?;
    files.push(path);
    let parsed = serde_json::from_str(&rep.report_json).map_err(|source| DemoError::Json {
        kind: rep.kind.clone(),
        source,
    })?;
    Ok((parsed, rep.elapsed_seconds))
}

fn tracking_request(id: &str, aggressive: bool, duration: Option<f64>) -> pb::StudyRequest {
    pb::StudyRequest {
        controller_id: id.to_string(),
        kind: Some(pb::study_request::Kind::Tracking(pb::TrackingStudy {
            truth: None,
            reference: Some(pb::Reference {
                kind: Some(pb::reference::Kind::Quadrotor(
                    pb::reference::QuadrotorPreset { aggressive },
                )),
            }),
            solvers: vec![
                pb::Solver::UnconstrainedLs as i32,
                pb::Solver::UnconstrainedClipped as i32,
                pb::Solver::ClarabelQp as i32,
            ],
            duration,
            preview: Some(true),
            settling_band: None,
            ..Default::default()
        })),
    }
}

/// `Control` round trips for timing only (not a closed loop): the measurements stay at zero and
/// the reference is a held 2 m step in x and y, so the QP's bounds bind on the first steps.
async fn round_trip(
    client: &mut Client,
    id: &str,
    solver: pb::Solver,
) -> Result<RoundTrip, DemoError> {
    let name = solver.as_str_name().to_string();
    let sid = call(
        "open session",
        client.open_session(id, solver, vec![], vec![]).await,
    )?;
    let (tx, mut rx) = call("control", client.control(4).await)?;
    let mut rtt = Vec::with_capacity(ROUND_TRIP_STEPS);
    let mut solve = Vec::with_capacity(ROUND_TRIP_STEPS);
    for k in 1..=ROUND_TRIP_STEPS as u64 {
        let req = pb::StepRequest {
            applied_input: Vec::new(),
            bounds: None,
            session_id: sid.clone(),
            sequence: k,
            y_measured: vec![0.0; 4],
            reference: vec![2.0, 2.0],
            solver: pb::Solver::Unspecified as i32,
        };
        let t = Instant::now();
        if tx.send(req).await.is_err() {
            break;
        }
        let resp = call(
            "control step",
            rx.message().await.map_err(ClientError::from),
        )?;
        let Some(resp) = resp else { break };
        rtt.push(t.elapsed().as_secs_f64() * 1e6);
        if let Some(info) = resp.info {
            solve.push(info.solve_time_us);
        }
    }
    drop(tx);
    Ok(RoundTrip {
        solver: name,
        round_trip_us: TimeStats::of(&rtt),
        solve_us: TimeStats::of(&solve),
    })
}

/// An in-process server on a free loopback port; stops when dropped.
struct LocalServer {
    url: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
    dir: PathBuf,
}

impl LocalServer {
    async fn start(dir: PathBuf) -> Result<Self, DemoError> {
        use ltrmpc_server::service::{bind, serve_with_shutdown, ServerConfig};
        let addr = "127.0.0.1:0"
            .parse()
            .map_err(|e: std::net::AddrParseError| DemoError::Server(e.to_string()))?;
        let (listener, local) = bind(addr)
            .await
            .map_err(|e| DemoError::Server(e.to_string()))?;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let config = ServerConfig {
            data_dir: dir.clone(),
            ..ServerConfig::default()
        };
        let task = tokio::spawn(async move {
            if let Err(e) = serve_with_shutdown(config, listener, async {
                let _ = rx.await;
            })
            .await
            {
                eprintln!("in-process server stopped: {e}");
            }
        });
        Ok(Self {
            url: format!("http://{local}"),
            stop: Some(tx),
            task: Some(task),
            dir,
        })
    }

    async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.task.take() {
            let _ = t.await;
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn stats_row(md: &mut String, what: &str, s: &TimeStats) {
    let _ = writeln!(
        md,
        "| {what} | {:.1} | {:.1} | {:.1} | {:.1} |",
        s.p50,
        s.p99,
        s.max,
        s.p50 / 5000.0 * 100.0
    );
}

/// The section the demo adds to `report.md`: how the run was made and the round trips.
fn demo_section(
    facts: &TuningFacts,
    limits_id: &str,
    server: &str,
    trips: &[RoundTrip],
    times: &[(String, f64)],
    elapsed: Duration,
) -> String {
    let mut md = String::new();
    md.push_str("\n## How this run was made\n\n");
    let _ = writeln!(
        md,
        "`ltrmpc demo` against {server}: the quadrotor of `examples/quadrotor.toml` (the \
         illustrative stand-in numbers of docs/quadrotor.md, not the paper's identified drone) tuned \
         with the `input_disturbance` weight (controller `{}`), the tracking study on the normal and \
         the aggressive reference (the docs/quadrotor.md true plant: gain mismatch, coupling, wind, \
         noise, actuator saturating at ±1), the aggressive reference again with the same plant \
         and weights tuned with N = {LIMITS_HORIZON}, rate limits ±{LIMITS_RATE} per sample and a \
         soft limit [{}, {}] m (weight {LIMITS_SOFT_WEIGHT}) on output 0 (controller \
         `{}`), the prediction study on the normal reference over {PREDICTION_SEEDS} noise seeds \
         on two true plants (the docs/quadrotor.md one, and the same with wind and noise only) \
         and the LTR study for ρ = {}.",
        facts.controller_id.as_deref().unwrap_or("?"),
        LIMITS_POSITION[0],
        LIMITS_POSITION[1],
        limits_id,
        LTR_RHOS
            .iter()
            .map(|r| format!("{r:e}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    md.push_str("\n| study | server time, s |\n|---|---|\n");
    for (name, t) in times {
        let _ = writeln!(md, "| {name} | {t:.2} |");
    }
    let _ = writeln!(
        md,
        "\nThe whole demo took {:.1} s.\n",
        elapsed.as_secs_f64()
    );
    md.push_str("### A step over gRPC\n\n");
    let _ = writeln!(
        md,
        "{ROUND_TRIP_STEPS} steps per solver through one `Control` stream (one request in flight, \
         a held 2 m step in x and y so that the bounds bind first), timed by the client from \
         sending the request to receiving its answer, next to the solver time the server reported. \
         The last column is the median as a share of the paper's 5 ms per step.\n"
    );
    md.push_str("| solver, µs | p50 | p99 | max | p50 / 5 ms, % |\n|---|---|---|---|---|\n");
    for t in trips {
        stats_row(
            &mut md,
            &format!("{} round trip", t.solver),
            &t.round_trip_us,
        );
        stats_row(&mut md, &format!("{} solver", t.solver), &t.solve_us);
    }
    md
}

/// Run the demo (see the module documentation).
pub async fn run(opts: &DemoOptions) -> Result<DemoOutcome, DemoError> {
    let start = Instant::now();
    std::fs::create_dir_all(&opts.out).map_err(|source| DemoError::Io {
        path: opts.out.display().to_string(),
        source,
    })?;
    let local = match &opts.server {
        Some(_) => None,
        None => {
            let dir = std::env::temp_dir().join(format!(
                "ltrmpc-demo-{}-{}",
                std::process::id(),
                start.elapsed().as_nanos()
            ));
            Some(LocalServer::start(dir).await?)
        }
    };
    let url = match (&opts.server, &local) {
        (Some(u), _) => u.clone(),
        (None, Some(l)) => l.url.clone(),
        (None, None) => return Err(DemoError::Server("no server".into())),
    };
    let result = run_through(opts, &url, start).await;
    if let Some(l) = local {
        l.stop().await;
    }
    result
}

async fn run_through(
    opts: &DemoOptions,
    url: &str,
    start: Instant,
) -> Result<DemoOutcome, DemoError> {
    let token = if opts.server.is_some() {
        opts.token.as_deref()
    } else {
        None
    };
    let mut client = call("connect", Client::connect(url, token).await)?;
    let tuned = call("tune", client.tune(tune_request()?).await)?;
    let id = tuned.controller_id.clone();
    let facts = TuningFacts {
        controller_id: Some(id.clone()),
        gamma_min: tuned.diagnostics.as_ref().map(|d| d.gamma_min),
        sample_time: Some(ltrmpc::quadrotor::TS),
    };
    let mut files = Vec::new();
    let mut times = Vec::new();
    let (normal, t): (TrackingReport, f64) = study(
        &mut client,
        tracking_request(&id, false, opts.duration),
        "tracking_normal",
        opts,
        &mut files,
    )
    .await?;
    times.push(("tracking, normal reference".to_string(), t));
    let (aggressive, t): (TrackingReport, f64) = study(
        &mut client,
        tracking_request(&id, true, opts.duration),
        "tracking_aggressive",
        opts,
        &mut files,
    )
    .await?;
    times.push(("tracking, aggressive reference".to_string(), t));
    let limits_id = call("tune (limits)", client.tune(limits_tune_request()?).await)?.controller_id;
    let (limits, t): (TrackingReport, f64) = study(
        &mut client,
        tracking_request(&limits_id, true, opts.duration),
        "tracking_limits",
        opts,
        &mut files,
    )
    .await?;
    times.push((
        "tracking, aggressive reference, rate and soft position limits".to_string(),
        t,
    ));
    let prediction_req = |truth: Option<pb::TruePlant>| pb::StudyRequest {
        controller_id: id.clone(),
        kind: Some(pb::study_request::Kind::Prediction(pb::PredictionStudy {
            truth,
            duration: opts.duration,
            seed_count: PREDICTION_SEEDS,
            ..Default::default()
        })),
    };
    let (prediction, t): (PredictionReport, f64) = study(
        &mut client,
        prediction_req(None),
        "prediction",
        opts,
        &mut files,
    )
    .await?;
    times.push((
        format!("prediction, {}, {PREDICTION_SEEDS} seeds", FULL_PLANT.short),
        t,
    ));
    let (prediction_wind, t): (PredictionReport, f64) = study(
        &mut client,
        prediction_req(Some(wind_noise_truth())),
        "prediction_wind_noise",
        opts,
        &mut files,
    )
    .await?;
    times.push((
        format!(
            "prediction, {}, {PREDICTION_SEEDS} seeds",
            WIND_NOISE_PLANT.short
        ),
        t,
    ));
    let ltr_req = pb::StudyRequest {
        controller_id: id.clone(),
        kind: Some(pb::study_request::Kind::Ltr(pb::LtrStudy {
            rho: LTR_RHOS.to_vec(),
            formulation: pb::Formulation::Unspecified as i32,
        })),
    };
    let (ltr, t): (LtrReport, f64) = study(&mut client, ltr_req, "ltr", opts, &mut files).await?;
    times.push(("ltr".to_string(), t));
    let mut trips = Vec::new();
    for solver in [
        pb::Solver::UnconstrainedLs,
        pb::Solver::UnconstrainedClipped,
        pb::Solver::ClarabelQp,
    ] {
        trips.push(round_trip(&mut client, &id, solver).await?);
    }
    let studies = Studies {
        tracking_normal: Some(&normal),
        tracking_aggressive: Some(&aggressive),
        tracking_limits: Some(&limits),
        prediction: Some(&prediction),
        prediction_plant: Some(FULL_PLANT),
        prediction_other: Some((WIND_NOISE_PLANT, &prediction_wind)),
        ltr: Some(&ltr),
    };
    let (report_path, plots) = report::write_report(&studies, &facts, &opts.out, opts.format)?;
    files.extend(plots.iter().map(|p| opts.out.join(&p.file)));
    let server = if opts.server.is_some() {
        url.to_string()
    } else {
        "an in-process server on a loopback port".to_string()
    };
    let elapsed = start.elapsed();
    let section = demo_section(&facts, &limits_id, &server, &trips, &times, elapsed);
    let mut md = std::fs::read_to_string(&report_path).map_err(|source| DemoError::Io {
        path: report_path.display().to_string(),
        source,
    })?;
    md.push_str(&section);
    std::fs::write(&report_path, md).map_err(|source| DemoError::Io {
        path: report_path.display().to_string(),
        source,
    })?;
    let mut summary = report::summary_table(&studies);
    for t in &trips {
        let _ = writeln!(
            summary,
            "Control round trip, {}: p50 {:.1} µs, p99 {:.1} µs (solver p50 {:.1} µs; paper: 5 ms)",
            t.solver, t.round_trip_us.p50, t.round_trip_us.p99, t.solve_us.p50
        );
    }
    Ok(DemoOutcome {
        report: report_path,
        files,
        summary,
        elapsed,
    })
}
