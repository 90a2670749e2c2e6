//! A bounded load generator: K concurrent `Control` streams of S steps each against one controller,
//! checking that every step is answered exactly once and in order, and measuring throughput and
//! per-step latency (from sending a step to receiving its answer).

use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use tokio::sync::mpsc;

use crate::{Client, ClientError};

/// The paper's quadrotor (`examples/quadrotor.toml`), the controller tuned when none is given.
pub const QUADROTOR_EXAMPLE: &str = include_str!("../../examples/quadrotor.toml");

/// The `TuneRequest` of [`QUADROTOR_EXAMPLE`].
pub fn quadrotor_example() -> Result<pb::TuneRequest, String> {
    let file: crate::file::TuneFile =
        toml::from_str(QUADROTOR_EXAMPLE).map_err(|e| format!("examples/quadrotor.toml: {e}"))?;
    file.to_request()
}

/// What to run.
#[derive(Debug, Clone)]
pub struct LoadConfig {
    /// Controller to run (a `Tune` answer's `controller_id`).
    pub controller_id: String,
    /// Concurrent sessions K, each on its own `Control` stream.
    pub sessions: usize,
    /// Steps S per session.
    pub steps: u64,
    /// Solver of every session.
    pub solver: pb::Solver,
    /// Steps in flight per stream: 1 is lock-step (send, wait for the answer, send the next), as a
    /// control loop runs; more pipelines the stream.
    pub window: usize,
    /// Give up (and count the rest as lost) after this long.
    pub timeout: Duration,
}

impl LoadConfig {
    /// K sessions × S steps on `controller_id`, unconstrained law, lock-step, 10 minute bound.
    pub fn new(controller_id: impl Into<String>, sessions: usize, steps: u64) -> Self {
        Self {
            controller_id: controller_id.into(),
            sessions,
            steps,
            solver: pb::Solver::UnconstrainedLs,
            window: 1,
            timeout: Duration::from_secs(600),
        }
    }
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadReport {
    /// Sessions K.
    pub sessions: usize,
    /// Steps S per session.
    pub steps_per_session: u64,
    /// Steps answered with the expected sequence number, in order.
    pub answered: u64,
    /// Steps sent but never answered (K·S − answered − the ones answered out of place).
    pub lost: u64,
    /// Answers whose sequence number was already answered.
    pub duplicated: u64,
    /// Answers with a sequence number ahead of the next expected one.
    pub reordered: u64,
    /// Sessions that ended with an error (open failed, stream status, transport, timeout).
    pub errors: u64,
    /// Times a session was reopened with `resume_from` (`ltrmpc load --resume`; 0 otherwise).
    pub resumes: u64,
    /// The first error seen, if any.
    pub first_error: Option<String>,
    /// Wall time from the first session opening to the last answer.
    pub elapsed: Duration,
    /// Answered steps per second over `elapsed`.
    pub throughput: f64,
    /// Median step latency.
    pub p50: Duration,
    /// 99th-percentile step latency.
    pub p99: Duration,
    /// Largest step latency.
    pub max: Duration,
}

impl LoadReport {
    /// True when every step was answered exactly once, in order, and nothing failed.
    pub fn is_clean(&self) -> bool {
        self.answered == self.sessions as u64 * self.steps_per_session
            && self.lost == 0
            && self.duplicated == 0
            && self.reordered == 0
            && self.errors == 0
    }
}

impl std::fmt::Display for LoadReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        writeln!(
            f,
            "sessions: {}  steps/session: {}  answered: {}  lost: {}  duplicated: {}  reordered: {}  errors: {}  resumes: {}",
            self.sessions,
            self.steps_per_session,
            self.answered,
            self.lost,
            self.duplicated,
            self.reordered,
            self.errors,
            self.resumes
        )?;
        writeln!(
            f,
            "elapsed: {:.3} s  throughput: {:.0} steps/s",
            self.elapsed.as_secs_f64(),
            self.throughput
        )?;
        write!(
            f,
            "latency: p50 {:.3} ms  p99 {:.3} ms  max {:.3} ms",
            ms(self.p50),
            ms(self.p99),
            ms(self.max)
        )?;
        if let Some(e) = &self.first_error {
            write!(f, "\nfirst error: {e}")?;
        }
        Ok(())
    }
}

/// Errors before any load runs.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The configuration is unusable.
    #[error("{0}")]
    Config(String),
    /// The controller could not be fetched or probed.
    #[error("{0}")]
    Client(#[from] ClientError),
    /// The probe's resumable session failed (`--resume`).
    #[error("{0}")]
    Resume(#[from] crate::resume::ResumeError),
}

/// The dimensions a step needs: measured outputs l, and the reference length (p, or 0 for a
/// regulator-form controller).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    pub(crate) l: usize,
    pub(crate) reference: usize,
}

/// The controller's measured outputs l and controlled outputs p.
pub(crate) async fn dimensions(
    client: &mut Client,
    controller_id: &str,
) -> Result<(usize, usize), LoadError> {
    let ctrl = client.get_controller(controller_id).await?;
    let c = ctrl
        .controller
        .ok_or_else(|| LoadError::Config("the controller answer has no controller".into()))?;
    let rows = |m: &Option<pb::Matrix>| m.as_ref().map_or(0, |m| m.rows as usize);
    Ok((rows(&c.c_meas), rows(&c.c_control)))
}

/// Whether a probe step was refused for its reference's length (the other length is then tried).
pub(crate) fn refuses_reference(e: &ClientError) -> bool {
    matches!(e, ClientError::Status(s)
        if s.code() == tonic::Code::InvalidArgument && s.message().starts_with("reference"))
}

/// Learn l and p from the controller, then probe one step to find out whether it takes a reference
/// (the tracking form does, the regulator form refuses one).
async fn probe(client: &mut Client, cfg: &LoadConfig) -> Result<Shape, LoadError> {
    let (l, p) = dimensions(client, &cfg.controller_id).await?;
    for reference in [p, 0] {
        let sid = client
            .open_session(&cfg.controller_id, cfg.solver, vec![], vec![])
            .await?;
        let r = client
            .step(pb::StepRequest {
                applied_input: Vec::new(),
                bounds: None,
                session_id: sid.clone(),
                sequence: 1,
                y_measured: vec![0.0; l],
                reference: vec![0.0; reference],
                solver: 0,
            })
            .await;
        client.close_session(&sid).await?;
        match r {
            Ok(_) => return Ok(Shape { l, reference }),
            Err(e) if refuses_reference(&e) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Err(LoadError::Config(
        "the controller accepts neither a held reference nor none".into(),
    ))
}

/// The measurement sent at step `k` of session `s`: a small deterministic signal.
pub(crate) fn measurement(s: usize, k: u64, l: usize) -> Vec<f64> {
    (0..l)
        .map(|i| 0.1 * ((k as f64) * 0.01 + (s * 7 + i) as f64).sin())
        .collect()
}

/// The outcome of one session.
#[derive(Default)]
pub(crate) struct SessionTally {
    pub(crate) answered: u64,
    pub(crate) duplicated: u64,
    pub(crate) reordered: u64,
    pub(crate) resumes: u64,
    pub(crate) error: Option<String>,
    /// Each answered step's latency, µs.
    pub(crate) latencies_us: Vec<u32>,
}

async fn run_session(
    mut client: Client,
    cfg: LoadConfig,
    shape: Shape,
    s: usize,
    deadline: Instant,
) -> SessionTally {
    let mut tally = SessionTally {
        latencies_us: Vec::with_capacity(cfg.steps as usize),
        ..SessionTally::default()
    };
    let sid = match client
        .open_session(&cfg.controller_id, cfg.solver, vec![], vec![])
        .await
    {
        Ok(id) => id,
        Err(e) => {
            tally.error = Some(format!("session {s}: open: {e}"));
            return tally;
        }
    };
    let window = cfg.window.max(1);
    let (tx, mut rx) = match client.control(window).await {
        Ok(v) => v,
        Err(e) => {
            tally.error = Some(format!("session {s}: control: {e}"));
            return tally;
        }
    };
    // The sender may run `window` steps ahead of the answers: one credit per step in flight.
    let (credit_tx, mut credit_rx) = mpsc::channel::<()>(window);
    for _ in 0..window {
        let _ = credit_tx.try_send(());
    }
    let (sent_tx, mut sent_rx) = mpsc::unbounded_channel::<Instant>();
    let steps = cfg.steps;
    let sid2 = sid.clone();
    let sender = tokio::spawn(async move {
        for k in 1..=steps {
            if credit_rx.recv().await.is_none() {
                return;
            }
            let req = pb::StepRequest {
                applied_input: Vec::new(),
                bounds: None,
                session_id: sid2.clone(),
                sequence: k,
                y_measured: measurement(s, k, shape.l),
                reference: vec![0.0; shape.reference],
                solver: 0,
            };
            let _ = sent_tx.send(Instant::now());
            if tx.send(req).await.is_err() {
                return;
            }
        }
        // Keep `tx` (the request stream) open until the receiver is done (it drops the credits):
        // the end of the request stream ends the session on the server.
        while credit_rx.recv().await.is_some() {}
        drop(tx);
    });
    let mut next = 1u64;
    while next <= steps {
        let msg = match tokio::time::timeout_at(deadline.into(), rx.message()).await {
            Err(_) => {
                tally.error = Some(format!("session {s}: timed out at step {next}"));
                break;
            }
            Ok(Err(status)) => {
                tally.error = Some(format!(
                    "session {s}: step {next}: {}: {}",
                    status.code(),
                    status.message()
                ));
                break;
            }
            Ok(Ok(None)) => {
                tally.error = Some(format!("session {s}: stream ended at step {next}"));
                break;
            }
            Ok(Ok(Some(m))) => m,
        };
        let now = Instant::now();
        if let Ok(t) = sent_rx.try_recv() {
            let us = now.duration_since(t).as_micros().min(u32::MAX as u128) as u32;
            tally.latencies_us.push(us);
        }
        if msg.sequence == next {
            if msg.u.iter().any(|v| !v.is_finite()) {
                tally.error = Some(format!("session {s}: step {next}: non-finite u"));
                break;
            }
            tally.answered += 1;
            next += 1;
        } else if msg.sequence < next {
            tally.duplicated += 1;
        } else {
            tally.reordered += 1;
            next = msg.sequence + 1;
        }
        let _ = credit_tx.try_send(());
    }
    drop(credit_tx);
    if tally.error.is_some() {
        sender.abort();
    }
    let _ = sender.await;
    drop(rx);
    tally
}

/// Run K sessions × S steps and report. Errors only when the controller cannot be fetched or
/// probed; what happens under load is counted in the report.
pub async fn run(client: &Client, cfg: &LoadConfig) -> Result<LoadReport, LoadError> {
    if cfg.sessions == 0 || cfg.steps == 0 {
        return Err(LoadError::Config(
            "sessions and steps must be at least 1".into(),
        ));
    }
    let mut probe_client = client.clone();
    let shape = probe(&mut probe_client, cfg).await?;
    let start = Instant::now();
    let deadline = start + cfg.timeout;
    let mut tasks = Vec::with_capacity(cfg.sessions);
    for s in 0..cfg.sessions {
        tasks.push(tokio::spawn(run_session(
            client.clone(),
            cfg.clone(),
            shape,
            s,
            deadline,
        )));
    }
    let mut tallies = Vec::with_capacity(cfg.sessions);
    for t in tasks {
        tallies.push(match t.await {
            Ok(t) => t,
            Err(e) => SessionTally {
                error: Some(format!("session task failed: {e}")),
                ..SessionTally::default()
            },
        });
    }
    Ok(report_of(cfg, tallies, start.elapsed()))
}

/// The report of a run's session tallies over `elapsed`.
pub(crate) fn report_of(
    cfg: &LoadConfig,
    tallies: Vec<SessionTally>,
    elapsed: Duration,
) -> LoadReport {
    let mut report = LoadReport {
        sessions: cfg.sessions,
        steps_per_session: cfg.steps,
        answered: 0,
        lost: 0,
        duplicated: 0,
        reordered: 0,
        errors: 0,
        resumes: 0,
        first_error: None,
        elapsed,
        throughput: 0.0,
        p50: Duration::ZERO,
        p99: Duration::ZERO,
        max: Duration::ZERO,
    };
    let mut latencies: Vec<u32> = Vec::with_capacity(cfg.sessions * cfg.steps as usize);
    for tally in tallies {
        report.answered += tally.answered;
        report.duplicated += tally.duplicated;
        report.reordered += tally.reordered;
        report.resumes += tally.resumes;
        if let Some(e) = tally.error {
            report.errors += 1;
            report.first_error.get_or_insert(e);
        }
        latencies.extend(tally.latencies_us);
    }
    report.lost = (cfg.sessions as u64 * cfg.steps).saturating_sub(report.answered);
    report.throughput = report.answered as f64 / report.elapsed.as_secs_f64().max(1e-9);
    latencies.sort_unstable();
    let pct = |q: f64| -> Duration {
        if latencies.is_empty() {
            return Duration::ZERO;
        }
        let i = ((latencies.len() as f64 * q).ceil() as usize).clamp(1, latencies.len()) - 1;
        Duration::from_micros(latencies[i] as u64)
    };
    report.p50 = pct(0.50);
    report.p99 = pct(0.99);
    report.max = pct(1.0);
    report
}

/// The arguments of `ltrmpc load`.
#[derive(clap::Args, Debug, Clone)]
pub struct LoadArgs {
    /// Concurrent sessions K.
    #[arg(long, default_value_t = 64)]
    pub sessions: usize,
    /// Steps S per session.
    #[arg(long, default_value_t = 5000)]
    pub steps: u64,
    /// Controller to run (default: tune the built-in quadrotor example).
    #[arg(long)]
    pub controller: Option<String>,
    /// Tune the example without its input-gain tables (no scheduled B(u): each step is then the
    /// precomputed law alone, so the run measures the service rather than the numerics).
    #[arg(long, conflicts_with = "controller")]
    pub no_schedule: bool,
    /// Solver: ls, clipped, clarabel or osqp.
    #[arg(long, default_value = "ls")]
    pub solver: String,
    /// Steps in flight per stream (1 = lock-step, as a control loop).
    #[arg(long, default_value_t = 1)]
    pub window: usize,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 600)]
    pub timeout_secs: u64,
    /// Run every session as a resumable session over all the --server URLs (replicas sharing a
    /// store with --persist-sessions-every, or one proxy): a session whose replica dies is reopened
    /// with resume_from on another and continues, no step lost. Lock-step only (--window 1).
    #[arg(long)]
    pub resume: bool,
    /// With --resume: steps each session keeps for a replay after a resume (at least the
    /// servers' --persist-sessions-every).
    #[arg(long, default_value_t = 64, requires = "resume")]
    pub keep: usize,
}

/// The `--solver` argument.
pub(crate) fn parse_solver(name: &str) -> Result<pb::Solver, String> {
    Ok(match name {
        "ls" => pb::Solver::UnconstrainedLs,
        "clipped" => pb::Solver::UnconstrainedClipped,
        "clarabel" => pb::Solver::ClarabelQp,
        "osqp" => pb::Solver::OsqpQp,
        "daqp" => pb::Solver::DaqpQp,
        other => {
            return Err(format!(
                "--solver: unknown {other:?} (ls, clipped, clarabel, daqp, osqp)"
            ))
        }
    })
}

/// The controller of a run: `--controller`, or the example tuned on `client` now.
pub(crate) async fn controller_of(client: &Client, args: &LoadArgs) -> Result<String, String> {
    match &args.controller {
        Some(id) => Ok(id.clone()),
        None => {
            let mut req = quadrotor_example()?;
            if args.no_schedule {
                if let Some(p) = req.plant.as_mut() {
                    p.input_gain.clear();
                }
            }
            let mut c = client.clone();
            Ok(c.tune(req).await.map_err(|e| e.to_string())?.controller_id)
        }
    }
}

/// `ltrmpc load` (without `--resume`): tune the example unless a controller is given, run, print
/// the report; an error when anything was lost or failed.
pub async fn run_cli(client: Client, args: &LoadArgs) -> Result<(), String> {
    let cfg = LoadConfig {
        solver: parse_solver(&args.solver)?,
        window: args.window,
        timeout: std::time::Duration::from_secs(args.timeout_secs),
        ..LoadConfig::new(
            controller_of(&client, args).await?,
            args.sessions,
            args.steps,
        )
    };
    let report = run(&client, &cfg).await.map_err(|e| e.to_string())?;
    println!("{report}");
    if report.is_clean() {
        Ok(())
    } else {
        Err("steps were lost, duplicated, reordered or failed".into())
    }
}
