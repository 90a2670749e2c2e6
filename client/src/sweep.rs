//! `ltrmpc sweep`: a grid of tracking studies — reference scale × tuning (ρ × N) × seed, each
//! study running the baseline and the compared solvers — fanned out over one or more servers with
//! bounded concurrency, merged into one report: `sweep.json`, a `report.md` section and the plot
//! of the constrained-minus-baseline RMSE against the reference scale, with 95 % t-intervals over
//! the seeds (`ltrmpc::study::stats`).
//!
//! Every grid point tunes its controller on the server that runs it (`Tune` is content-addressed:
//! the same ρ and N give the same controller on every server, and a repeat is served from its
//! cache), then runs the study there with one explicit seed. The jobs are numbered in grid order
//! and merged by number, so the report does not depend on which server ran which job.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Args;
use ltrmpc::study::SeedInterval;
use ltrmpc_proto::v1 as pb;
use serde::{Deserialize, Serialize};

use crate::file::TuneFile;
use crate::plot::{DifferenceCurve, DifferencePoint, Format};
use crate::study::SolverArg;
use crate::{Client, ClientError, ClientTls};

/// Errors of the `sweep` command.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A flag's value is unusable: the flag and why.
    #[error("--{flag}: {reason}")]
    Invalid {
        /// The flag.
        flag: &'static str,
        /// Why.
        reason: String,
    },
    /// A job failed on its server.
    #[error("{server}: {what} (scale {scale}, ρ {rho}, N {horizon}, seed {seed}): {source}")]
    Job {
        /// The server URL.
        server: String,
        /// The call: connect, tune or study.
        what: &'static str,
        /// The job's grid point.
        scale: f64,
        /// ρ of the job.
        rho: f64,
        /// N of the job.
        horizon: u32,
        /// The seed of the job.
        seed: u64,
        /// The client's error.
        source: ClientError,
    },
    /// The tune file could not be read or used.
    #[error("--tune: {0}")]
    Tune(String),
    /// An output file could not be written.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

fn invalid(flag: &'static str, reason: impl Into<String>) -> SweepError {
    SweepError::Invalid {
        flag,
        reason: reason.into(),
    }
}

/// The flags of `ltrmpc sweep` (the servers are the global, repeatable `--server`).
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Reference scales, comma-separated: the quadrotor square scaled in size, velocity,
    /// acceleration and jerk (1 = the 2 m normal square; the ±1 input bounds bind from about 2).
    #[arg(long, value_delimiter = ',', required = true)]
    pub scales: Vec<f64>,
    /// Constrained solvers compared with the baseline, comma-separated (default: clarabel).
    #[arg(long, value_delimiter = ',')]
    pub solvers: Vec<SolverArg>,
    /// The unconstrained law the solvers are measured against.
    #[arg(long, default_value = "unconstrained")]
    pub baseline: SolverArg,
    /// Seeds of the true plant's noise per grid point: first-seed, first-seed + 1, ...
    #[arg(long, default_value_t = 3)]
    pub seeds: u32,
    /// The first seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Input weights ρ, comma-separated (default: the tune file's).
    #[arg(long, value_delimiter = ',')]
    pub rho: Vec<f64>,
    /// Horizons N, comma-separated (default: the tune file's).
    #[arg(long, value_delimiter = ',')]
    pub horizon: Vec<u32>,
    /// The plant and spec file tuned at every grid point (default: the demo's quadrotor).
    #[arg(long)]
    pub tune: Option<String>,
    /// Simulated duration of each study, s (default: the reference's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Studies running at once over all servers.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Output directory (sweep.json, report.md, the plot).
    #[arg(long, default_value = "ltrmpc-out/sweep")]
    pub out: PathBuf,
    /// Plot format: svg or png.
    #[arg(long, default_value = "svg")]
    pub format: Format,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The grid of a sweep, as run (defaults filled in).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepGrid {
    /// Reference scales.
    pub scales: Vec<f64>,
    /// Constrained solvers (proto names).
    pub solvers: Vec<String>,
    /// The baseline solver (proto name).
    pub baseline: String,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// ρ values.
    pub rho: Vec<f64>,
    /// Horizons.
    pub horizon: Vec<u32>,
    /// Simulated duration, s (`None`: the reference's).
    pub duration: Option<f64>,
}

/// One solver's figures in one study run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverFigures {
    /// The solver (proto name).
    pub solver: String,
    /// RMSE per controlled output.
    pub rmse: Vec<f64>,
    /// Saturated fraction per input.
    pub saturated_fraction: Vec<f64>,
    /// Steps that fell back to the clipped law.
    pub fallback_steps: u64,
}

/// One study of the grid: its point, seed and figures per solver (baseline first).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRun {
    /// Reference scale.
    pub scale: f64,
    /// ρ.
    pub rho: f64,
    /// N.
    pub horizon: u32,
    /// Seed of the true plant's noise.
    pub seed: u64,
    /// The controller tuned for (ρ, N).
    pub controller_id: String,
    /// The server that ran it.
    pub server: String,
    /// Per solver, the baseline first.
    pub solvers: Vec<SolverFigures>,
}

/// A merged figure: one (scale, ρ, N, solver) over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// Reference scale.
    pub scale: f64,
    /// ρ.
    pub rho: f64,
    /// N.
    pub horizon: u32,
    /// The constrained solver (proto name).
    pub solver: String,
    /// RMSE over all controlled outputs, `sqrt(mean_i rmse_i²)`, of the solver.
    pub rmse: SeedInterval,
    /// The same of the baseline.
    pub baseline_rmse: SeedInterval,
    /// The solver's minus the baseline's, per seed.
    pub rmse_difference: SeedInterval,
    /// The baseline's largest saturated fraction over the inputs (how far the reference drives
    /// the unconstrained law past the bounds).
    pub baseline_saturated_fraction: SeedInterval,
}

/// The merged report (`sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// The grid.
    pub grid: SweepGrid,
    /// The servers the jobs were spread over.
    pub servers: Vec<String>,
    /// Wall time of the sweep, s.
    pub elapsed_seconds: f64,
    /// Merged figures, in grid order (ρ, N, solver, scale).
    pub points: Vec<SweepPoint>,
    /// Every study, in grid order (ρ, N, scale, seed).
    pub runs: Vec<SweepRun>,
}

/// Where and how a sweep runs.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The server URLs (one may be a proxy in front of replicas).
    pub servers: Vec<String>,
    /// Bearer token.
    pub token: Option<String>,
    /// TLS settings of https:// servers.
    pub tls: Option<ClientTls>,
    /// The flags.
    pub args: SweepArgs,
}

/// What a sweep wrote.
#[derive(Debug)]
pub struct SweepOutcome {
    /// The merged report.
    pub report: SweepReport,
    /// The files written (sweep.json, report.md, the plot).
    pub files: Vec<PathBuf>,
}

/// One study to run.
#[derive(Debug, Clone, Copy)]
struct Job {
    scale: f64,
    rho: f64,
    horizon: u32,
    seed: u64,
}

fn solver_pb(s: SolverArg) -> pb::Solver {
    match s {
        SolverArg::Unconstrained => pb::Solver::UnconstrainedLs,
        SolverArg::Clipped => pb::Solver::UnconstrainedClipped,
        SolverArg::Clarabel => pb::Solver::ClarabelQp,
        SolverArg::Osqp => pb::Solver::OsqpQp,
        SolverArg::Daqp => pb::Solver::DaqpQp,
    }
}

/// The quadrotor square (docs/quadrotor.md, normal) scaled by `s` in size and motion limits.
pub fn scaled_square(s: f64) -> pb::Reference {
    let side = 2.0 * s;
    let row = |x: f64, y: f64| pb::Row { values: vec![x, y] };
    pb::Reference {
        kind: Some(pb::reference::Kind::Waypoints(pb::reference::Waypoints {
            points: vec![
                row(0.0, 0.0),
                row(side, 0.0),
                row(side, side),
                row(0.0, side),
                row(0.0, 0.0),
            ],
            limits: Some(pb::MotionLimits {
                velocity: 0.5 * s,
                acceleration: 0.5 * s,
                jerk: s,
            }),
            dwell: 2.0,
        })),
    }
}

/// The base tune request: the `--tune` file, or the demo's quadrotor.
fn base_request(args: &SweepArgs) -> Result<pb::TuneRequest, SweepError> {
    match &args.tune {
        Some(path) => TuneFile::read(path)
            .map_err(|e| SweepError::Tune(e.to_string()))?
            .to_request()
            .map_err(SweepError::Tune),
        None => crate::demo::tune_request().map_err(|e| SweepError::Tune(e.to_string())),
    }
}

/// Check the flags and fill in the defaults: the grid and the base tune request.
fn grid_of(args: &SweepArgs) -> Result<(SweepGrid, pb::TuneRequest), SweepError> {
    let base = base_request(args)?;
    let spec = base
        .spec
        .as_ref()
        .ok_or_else(|| SweepError::Tune("the file has no spec".into()))?;
    if let Some((i, s)) = args
        .scales
        .iter()
        .enumerate()
        .find(|(_, s)| !(s.is_finite() && **s > 0.0))
    {
        return Err(invalid(
            "scales",
            format!("scales[{i}] = {s}: must be finite and > 0"),
        ));
    }
    if args.scales.is_empty() {
        return Err(invalid("scales", "at least one scale"));
    }
    let rho = if args.rho.is_empty() {
        vec![spec.rho]
    } else {
        args.rho.clone()
    };
    if let Some((i, r)) = rho
        .iter()
        .enumerate()
        .find(|(_, r)| !(r.is_finite() && **r > 0.0))
    {
        return Err(invalid(
            "rho",
            format!("rho[{i}] = {r}: must be finite and > 0"),
        ));
    }
    let horizon = if args.horizon.is_empty() {
        vec![spec.horizon]
    } else {
        args.horizon.clone()
    };
    if horizon.contains(&0) {
        return Err(invalid("horizon", "every N must be at least 1"));
    }
    if args.seeds == 0 {
        return Err(invalid("seeds", "at least one seed"));
    }
    if args.jobs == 0 {
        return Err(invalid("jobs", "at least one job at a time"));
    }
    if let Some(d) = args.duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(invalid("duration", format!("{d}: must be finite and > 0")));
    }
    let solvers = if args.solvers.is_empty() {
        vec![SolverArg::Clarabel]
    } else {
        args.solvers.clone()
    };
    let seeds = (0..u64::from(args.seeds))
        .map(|i| args.first_seed.checked_add(i))
        .collect::<Option<Vec<u64>>>()
        .ok_or_else(|| invalid("first-seed", "the seeds overflow u64"))?;
    let grid = SweepGrid {
        scales: args.scales.clone(),
        solvers: solvers
            .iter()
            .map(|s| solver_pb(*s).as_str_name().to_string())
            .collect(),
        baseline: solver_pb(args.baseline).as_str_name().to_string(),
        seeds,
        rho,
        horizon,
        duration: args.duration,
    };
    Ok((grid, base))
}

/// The jobs of `grid`, in grid order (ρ, N, scale, seed).
fn jobs_of(grid: &SweepGrid) -> Vec<Job> {
    let mut jobs = Vec::new();
    for &rho in &grid.rho {
        for &horizon in &grid.horizon {
            for &scale in &grid.scales {
                for &seed in &grid.seeds {
                    jobs.push(Job {
                        scale,
                        rho,
                        horizon,
                        seed,
                    });
                }
            }
        }
    }
    jobs
}

/// What every worker shares.
struct Shared {
    grid: SweepGrid,
    solvers: Vec<i32>,
    base: pb::TuneRequest,
    jobs: Vec<Job>,
    next: AtomicUsize,
    failed: AtomicBool,
    token: Option<String>,
    tls: Option<ClientTls>,
}

/// Retries of a study the server refused for lack of a study slot (`RESOURCE_EXHAUSTED`: more
/// jobs than its `--max-studies`) or while it was unavailable, waiting 0.1 s doubling to 2 s.
const STUDY_RETRIES: u32 = 30;

/// Run `study` on `client`, retrying while the server has no free study slot.
async fn study_retrying(
    client: &mut Client,
    study: pb::StudyRequest,
) -> Result<pb::StudyReport, ClientError> {
    let mut pause = Duration::from_millis(100);
    let mut tries = 0;
    loop {
        match client.study_report(study.clone(), |_| {}).await {
            Err(ClientError::Status(s))
                if tries < STUDY_RETRIES
                    && matches!(
                        s.code(),
                        tonic::Code::ResourceExhausted | tonic::Code::Unavailable
                    ) =>
            {
                tries += 1;
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(Duration::from_secs(2));
            }
            r => return r,
        }
    }
}

/// Run one job on `client`.
async fn run_job(
    client: &mut Client,
    shared: &Shared,
    job: Job,
    server: &str,
) -> Result<SweepRun, SweepError> {
    let fail = |what, source| SweepError::Job {
        server: server.to_string(),
        what,
        scale: job.scale,
        rho: job.rho,
        horizon: job.horizon,
        seed: job.seed,
        source,
    };
    let mut req = shared.base.clone();
    if let Some(spec) = req.spec.as_mut() {
        spec.rho = job.rho;
        spec.horizon = job.horizon;
    }
    let tuned = client.tune(req).await.map_err(|e| fail("tune", e))?;
    let study = pb::StudyRequest {
        controller_id: tuned.controller_id.clone(),
        kind: Some(pb::study_request::Kind::Tracking(pb::TrackingStudy {
            truth: None,
            reference: Some(scaled_square(job.scale)),
            solvers: shared.solvers.clone(),
            duration: shared.grid.duration,
            preview: Some(true),
            settling_band: None,
            seed_count: 0,
            seeds: vec![job.seed],
        })),
    };
    let report = study_retrying(client, study)
        .await
        .map_err(|e| fail("study", e))?;
    let solvers = report
        .tracking_runs
        .iter()
        .map(|r| SolverFigures {
            solver: pb::Solver::try_from(r.solver)
                .map(|s| s.as_str_name())
                .unwrap_or("SOLVER_UNSPECIFIED")
                .to_string(),
            rmse: r.rmse.clone(),
            saturated_fraction: r.saturated_fraction.clone(),
            fallback_steps: r.fallback_steps,
        })
        .collect();
    Ok(SweepRun {
        scale: job.scale,
        rho: job.rho,
        horizon: job.horizon,
        seed: job.seed,
        controller_id: tuned.controller_id,
        server: server.to_string(),
        solvers,
    })
}

/// A worker: connect to `server`, then take jobs until none are left or one failed.
async fn worker(
    shared: Arc<Shared>,
    server: String,
    done: tokio::sync::mpsc::UnboundedSender<(usize, Result<SweepRun, SweepError>)>,
) {
    let mut client: Option<Client> = None;
    loop {
        if shared.failed.load(Ordering::Relaxed) {
            return;
        }
        let i = shared.next.fetch_add(1, Ordering::Relaxed);
        let Some(&job) = shared.jobs.get(i) else {
            return;
        };
        let c = match client.as_mut() {
            Some(c) => c,
            None => {
                match Client::connect_with(&server, shared.token.as_deref(), shared.tls.as_ref())
                    .await
                {
                    Ok(c) => client.insert(c),
                    Err(source) => {
                        let e = SweepError::Job {
                            server: server.clone(),
                            what: "connect",
                            scale: job.scale,
                            rho: job.rho,
                            horizon: job.horizon,
                            seed: job.seed,
                            source,
                        };
                        shared.failed.store(true, Ordering::Relaxed);
                        let _ = done.send((i, Err(e)));
                        return;
                    }
                }
            }
        };
        let r = run_job(c, &shared, job, &server).await;
        if r.is_err() {
            shared.failed.store(true, Ordering::Relaxed);
        }
        if done.send((i, r)).is_err() {
            return;
        }
    }
}

/// `sqrt(mean_i x_i²)`: the RMSE over all outputs from the per-output RMSEs.
fn combined(rmse: &[f64]) -> f64 {
    if rmse.is_empty() {
        return f64::NAN;
    }
    (rmse.iter().map(|v| v * v).sum::<f64>() / rmse.len() as f64).sqrt()
}

/// The merged figures of `runs` (in grid order) over the seeds.
pub fn merge(grid: &SweepGrid, runs: &[SweepRun]) -> Vec<SweepPoint> {
    let mut points = Vec::new();
    for &rho in &grid.rho {
        for &horizon in &grid.horizon {
            for (si, solver) in grid.solvers.iter().enumerate() {
                for &scale in &grid.scales {
                    let at: Vec<&SweepRun> = runs
                        .iter()
                        .filter(|r| r.rho == rho && r.horizon == horizon && r.scale == scale)
                        .collect();
                    // The study's runs: the baseline first, then the solvers in grid order.
                    let fig = |r: &SweepRun, k: usize| r.solvers.get(k).cloned();
                    let of = |k: usize, f: &dyn Fn(&SolverFigures) -> f64| {
                        at.iter()
                            .map(|r| fig(r, k).map_or(f64::NAN, |s| f(&s)))
                            .collect::<Vec<f64>>()
                    };
                    let rmse = of(si + 1, &|s| combined(&s.rmse));
                    let base = of(0, &|s| combined(&s.rmse));
                    let sat = of(0, &|s| {
                        s.saturated_fraction.iter().copied().fold(0.0, f64::max)
                    });
                    let diff = rmse.iter().zip(&base).map(|(a, b)| a - b).collect();
                    points.push(SweepPoint {
                        scale,
                        rho,
                        horizon,
                        solver: solver.clone(),
                        rmse: SeedInterval::of(rmse),
                        baseline_rmse: SeedInterval::of(base),
                        rmse_difference: SeedInterval::of(diff),
                        baseline_saturated_fraction: SeedInterval::of(sat),
                    });
                }
            }
        }
    }
    points
}

/// Run the grid over the servers and merge the results (no files written).
pub async fn sweep(opts: &SweepOptions) -> Result<SweepReport, SweepError> {
    let start = Instant::now();
    if opts.servers.is_empty() {
        return Err(invalid("server", "at least one server URL"));
    }
    let (grid, base) = grid_of(&opts.args)?;
    let jobs = jobs_of(&grid);
    let mut solvers = vec![solver_pb(opts.args.baseline) as i32];
    solvers.extend(
        grid.solvers
            .iter()
            .filter_map(|s| pb::Solver::from_str_name(s).map(|s| s as i32)),
    );
    let n = jobs.len();
    let shared = Arc::new(Shared {
        grid: grid.clone(),
        solvers,
        base,
        jobs,
        next: AtomicUsize::new(0),
        failed: AtomicBool::new(false),
        token: opts.token.clone(),
        tls: opts.tls.clone(),
    });
    let bar = progress_bar(n as u64, opts.args.quiet);
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let workers: Vec<_> = (0..opts.args.jobs.min(n.max(1)))
        .map(|w| {
            let server = opts.servers[w % opts.servers.len()].clone();
            tokio::spawn(worker(Arc::clone(&shared), server, tx.clone()))
        })
        .collect();
    drop(tx);
    let mut runs: Vec<Option<SweepRun>> = vec![None; n];
    let mut first_error = None;
    while let Some((i, r)) = rx.recv().await {
        match r {
            Ok(run) => {
                bar.set_message(format!(
                    "scale {} ρ {} N {}",
                    run.scale, run.rho, run.horizon
                ));
                bar.inc(1);
                if let Some(slot) = runs.get_mut(i) {
                    *slot = Some(run);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    for w in workers {
        let _ = w.await;
    }
    bar.finish_and_clear();
    if let Some(e) = first_error {
        return Err(e);
    }
    let runs: Vec<SweepRun> = runs.into_iter().flatten().collect();
    if runs.len() != n {
        return Err(invalid("jobs", "a worker stopped before the grid was done"));
    }
    Ok(SweepReport {
        points: merge(&grid, &runs),
        grid,
        servers: opts.servers.clone(),
        elapsed_seconds: start.elapsed().as_secs_f64(),
        runs,
    })
}

fn progress_bar(n: u64, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] [{bar:40}] {pos}/{len} studies {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    bar
}

/// Run the sweep and write `sweep.json`, `report.md` and the plot under `--out`.
pub async fn run(opts: &SweepOptions) -> Result<SweepOutcome, SweepError> {
    let report = sweep(opts).await?;
    let out = &opts.args.out;
    let write_err = |path: &Path, reason: String| SweepError::Write {
        path: path.to_path_buf(),
        reason,
    };
    std::fs::create_dir_all(out).map_err(|e| write_err(out, e.to_string()))?;
    let json = out.join("sweep.json");
    let text =
        serde_json::to_string_pretty(&report).map_err(|e| write_err(&json, e.to_string()))?;
    std::fs::write(&json, text).map_err(|e| write_err(&json, e.to_string()))?;
    let plot_name = format!("sweep_rmse_difference.{}", opts.args.format.extension());
    let plot = out.join(&plot_name);
    crate::plot::sweep_difference(
        &curves(&report),
        &report.grid.baseline,
        &plot,
        opts.args.format,
    )
    .map_err(|e| write_err(&plot, e.to_string()))?;
    let md = out.join("report.md");
    std::fs::write(&md, markdown(&report, &plot_name))
        .map_err(|e| write_err(&md, e.to_string()))?;
    Ok(SweepOutcome {
        report,
        files: vec![json, md, plot],
    })
}

/// The curves of the plot: one per solver, ρ and N, in the order of the points.
pub fn curves(r: &SweepReport) -> Vec<DifferenceCurve> {
    let mut curves: Vec<DifferenceCurve> = Vec::new();
    for p in &r.points {
        let label = format!("{}, ρ = {:e}, N = {}", p.solver, p.rho, p.horizon);
        let d = &p.rmse_difference;
        let point = DifferencePoint {
            scale: p.scale,
            mean: d.mean,
            low: d.low,
            high: d.high,
        };
        match curves.iter_mut().find(|c| c.label == label) {
            Some(c) => c.points.push(point),
            None => curves.push(DifferenceCurve {
                label,
                points: vec![point],
            }),
        }
    }
    curves
}

/// `x.xxxe±y`, or `–` for NaN.
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3e}")
    } else {
        "–".into()
    }
}

/// The `report.md` section of a sweep: how it ran, the table of merged figures, the plot.
pub fn markdown(r: &SweepReport, plot_file: &str) -> String {
    let g = &r.grid;
    let mut s = String::from("## Sweep: constrained minus baseline RMSE\n\n");
    s.push_str(&format!(
        "{} tracking studies ({} scales × {} ρ × {} N × {} seeds {:?}), each running {} and {}, \
         spread over {} server(s) in {:.1} s. RMSE is over both controlled outputs, \
         `sqrt(mean_i rmse_i²)`; intervals are 95 % t-intervals over the seeds.\n\n",
        r.runs.len(),
        g.scales.len(),
        g.rho.len(),
        g.horizon.len(),
        g.seeds.len(),
        g.seeds,
        g.baseline,
        g.solvers.join(", "),
        r.servers.len(),
        r.elapsed_seconds
    ));
    s.push_str(
        "| scale | ρ | N | solver | RMSE | baseline RMSE | difference (mean) | 95 % interval | \
         baseline saturated (max input) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for p in &r.points {
        s.push_str(&format!(
            "| {} | {:e} | {} | {} | {} | {} | {} | [{}, {}] | {:.3} |\n",
            p.scale,
            p.rho,
            p.horizon,
            p.solver,
            num(p.rmse.mean),
            num(p.baseline_rmse.mean),
            num(p.rmse_difference.mean),
            num(p.rmse_difference.low),
            num(p.rmse_difference.high),
            p.baseline_saturated_fraction.mean
        ));
    }
    s.push_str(&format!(
        "\n![constrained minus baseline RMSE against the reference scale]({plot_file})\n"
    ));
    s
}
