//! `ltrmpc load --resume`: the load generator's K sessions × S lock-step steps, each a
//! [`ResumableSession`] over every server URL, so that a replica lost mid-run costs no steps: its
//! sessions are reopened with `resume_from` on another replica (or through the proxy) and continue
//! from their last persisted step. The report is the plain load's ([`LoadReport`]) with the
//! resumes counted; the latency of a step includes any resume it waited for.
//!
//! The servers must share a store and persist sessions (`--persist-sessions-every K`, with K at
//! most [`Failover::keep`]). The deployment test (`server/tests/deploy.rs`) runs its loads through
//! [`run`], with [`Extras`] for its own inputs, solvers, progress and the answers it compares.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;

use crate::load::{self, LoadArgs, LoadConfig, LoadError, LoadReport, SessionTally, Shape};
use crate::resume::{ResumableSession, ResumeError};
use crate::{Client, ClientTls};

/// The request of step `k` (1-based) of session `s`; the session sets its id and sequence.
pub type Inputs = Arc<dyn Fn(usize, u64) -> pb::StepRequest + Send + Sync>;

/// Where the sessions run and resume.
#[derive(Clone, Debug, Default)]
pub struct Failover {
    /// Server URLs: the replicas, or one proxy in front of them.
    pub urls: Vec<String>,
    /// Bearer token.
    pub token: Option<String>,
    /// TLS settings for `https://` URLs.
    pub tls: Option<ClientTls>,
    /// Steps each session keeps for a replay after a resume: at least the servers' K.
    pub keep: usize,
}

/// What a caller may add to a run (the default is the command line's run).
#[derive(Clone, Default)]
pub struct Extras {
    /// The step inputs (default: the plain load's measurement and a zero reference of the
    /// length the controller takes, found by a probe).
    pub inputs: Option<Inputs>,
    /// Session `s` runs `solvers[s % len]` (default: the config's solver).
    pub solvers: Vec<pb::Solver>,
    /// Incremented at every answered step.
    pub progress: Option<Arc<AtomicU64>>,
    /// Keep every answer, in [`ResumeRun::answers`].
    pub keep_answers: bool,
}

/// What a resumable run gave.
#[derive(Debug, Clone)]
pub struct ResumeRun {
    /// The counts and timings (`resumes` included).
    pub report: LoadReport,
    /// Per session, the last sequence answered at each of its resumes.
    pub resumed_at: Vec<Vec<u64>>,
    /// Per session, its answers in order (empty unless [`Extras::keep_answers`]).
    pub answers: Vec<Vec<pb::StepResponse>>,
}

/// A client of the first of `fo`'s URLs that connects.
async fn connect_any(fo: &Failover) -> Result<Client, LoadError> {
    let mut last = None;
    for url in &fo.urls {
        match Client::connect_with(url, fo.token.as_deref(), fo.tls.as_ref()).await {
            Ok(c) => return Ok(c),
            Err(e) => last = Some(e),
        }
    }
    Err(last.map_or_else(
        || LoadError::Config("--server: no URL".into()),
        LoadError::from,
    ))
}

/// The plain load's inputs, the reference length learnt as the plain load does (one resumable
/// session per tried length, so that a proxy's routing cannot fail the probe).
async fn probe(fo: &Failover, cfg: &LoadConfig) -> Result<Shape, LoadError> {
    let mut client = connect_any(fo).await?;
    let (l, p) = load::dimensions(&mut client, &cfg.controller_id).await?;
    for reference in [p, 0] {
        let mut sess = ResumableSession::open_with(
            &fo.urls,
            fo.token.as_deref(),
            fo.tls.as_ref(),
            &cfg.controller_id,
            cfg.solver,
            1,
        )
        .await?;
        let r = sess
            .step(pb::StepRequest {
                y_measured: vec![0.0; l],
                reference: vec![0.0; reference],
                ..Default::default()
            })
            .await;
        sess.finish().await;
        match r {
            Ok(_) => return Ok(Shape { l, reference }),
            Err(ResumeError::Client(e)) if load::refuses_reference(&e) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Err(LoadError::Config(
        "the controller accepts neither a held reference nor none".into(),
    ))
}

/// One session's outcome: its tally, resumes and (kept) answers.
type SessionRun = (SessionTally, Vec<u64>, Vec<pb::StepResponse>);

async fn run_session(
    fo: Failover,
    cfg: LoadConfig,
    inputs: Inputs,
    solver: pb::Solver,
    s: usize,
    deadline: Instant,
    extras: Extras,
) -> SessionRun {
    let mut tally = SessionTally {
        latencies_us: Vec::with_capacity(cfg.steps as usize),
        ..SessionTally::default()
    };
    let mut answers = Vec::new();
    let opened = tokio::time::timeout_at(
        deadline.into(),
        ResumableSession::open_with(
            &fo.urls,
            fo.token.as_deref(),
            fo.tls.as_ref(),
            &cfg.controller_id,
            solver,
            fo.keep,
        ),
    )
    .await;
    let mut sess = match opened {
        Ok(Ok(sess)) => sess,
        Ok(Err(e)) => {
            tally.error = Some(format!("session {s}: open: {e}"));
            return (tally, Vec::new(), answers);
        }
        Err(_) => {
            tally.error = Some(format!("session {s}: timed out opening"));
            return (tally, Vec::new(), answers);
        }
    };
    for k in 1..=cfg.steps {
        let sent = Instant::now();
        let resp = match tokio::time::timeout_at(deadline.into(), sess.step(inputs(s, k))).await {
            Err(_) => {
                tally.error = Some(format!("session {s}: timed out at step {k}"));
                break;
            }
            Ok(Err(e)) => {
                tally.error = Some(format!("session {s}: step {k}: {e}"));
                break;
            }
            Ok(Ok(resp)) => resp,
        };
        let us = sent.elapsed().as_micros().min(u32::MAX as u128) as u32;
        tally.latencies_us.push(us);
        if resp.sequence < k {
            tally.duplicated += 1;
            break;
        }
        if resp.sequence > k {
            tally.reordered += 1;
            break;
        }
        if resp.u.iter().any(|v| !v.is_finite()) {
            tally.error = Some(format!("session {s}: step {k}: non-finite u"));
            break;
        }
        tally.answered += 1;
        if let Some(p) = &extras.progress {
            p.fetch_add(1, Ordering::Relaxed);
        }
        if extras.keep_answers {
            answers.push(resp);
        }
    }
    if tally.error.is_none() && tally.duplicated + tally.reordered > 0 {
        tally.error = Some(format!(
            "session {s}: an answer out of sequence after step {}",
            tally.answered
        ));
    }
    tally.resumes = sess.resumes() as u64;
    let resumed_at = sess.resumed_at().to_vec();
    // Closing persists the session's last state; a dead server cannot hold the run up past the
    // deadline.
    let _ = tokio::time::timeout_at(deadline.into(), sess.finish()).await;
    (tally, resumed_at, answers)
}

/// Run `cfg.sessions` resumable sessions × `cfg.steps` lock-step steps over `fo`'s servers and
/// report. Errors only when the configuration is unusable or the controller cannot be fetched or
/// probed; what happens under load (failures no resume cured) is counted in the report.
pub async fn run(fo: &Failover, cfg: &LoadConfig, extras: &Extras) -> Result<ResumeRun, LoadError> {
    if cfg.sessions == 0 || cfg.steps == 0 {
        return Err(LoadError::Config(
            "sessions and steps must be at least 1".into(),
        ));
    }
    if fo.urls.is_empty() {
        return Err(LoadError::Config("--server: no URL".into()));
    }
    if cfg.window != 1 {
        return Err(LoadError::Config(format!(
            "--window: a resumable session runs lock-step (1), got {}",
            cfg.window
        )));
    }
    let inputs: Inputs = match &extras.inputs {
        Some(f) => f.clone(),
        None => {
            let shape = probe(fo, cfg).await?;
            Arc::new(move |s, k| pb::StepRequest {
                y_measured: load::measurement(s, k, shape.l),
                reference: vec![0.0; shape.reference],
                ..Default::default()
            })
        }
    };
    let start = Instant::now();
    let deadline = start + cfg.timeout;
    let tasks: Vec<_> = (0..cfg.sessions)
        .map(|s| {
            let solver = match extras.solvers.len() {
                0 => cfg.solver,
                n => extras.solvers[s % n],
            };
            tokio::spawn(run_session(
                fo.clone(),
                cfg.clone(),
                inputs.clone(),
                solver,
                s,
                deadline,
                extras.clone(),
            ))
        })
        .collect();
    let (mut tallies, mut resumed_at, mut answers) = (Vec::new(), Vec::new(), Vec::new());
    for t in tasks {
        let (tally, at, a) = t.await.unwrap_or_else(|e| {
            let tally = SessionTally {
                error: Some(format!("session task failed: {e}")),
                ..SessionTally::default()
            };
            (tally, Vec::new(), Vec::new())
        });
        tallies.push(tally);
        resumed_at.push(at);
        answers.push(a);
    }
    Ok(ResumeRun {
        report: load::report_of(cfg, tallies, start.elapsed()),
        resumed_at,
        answers,
    })
}

/// `ltrmpc load --resume`: tune the example on the first URL that connects unless a controller is
/// given, run
/// over all `urls`, print the report; an error when anything was lost or failed.
pub async fn run_cli(
    urls: Vec<String>,
    token: Option<String>,
    tls: Option<ClientTls>,
    args: &LoadArgs,
) -> Result<(), String> {
    if args.window != 1 {
        return Err(format!(
            "--window: a resumable session runs lock-step (1), got {}",
            args.window
        ));
    }
    let fo = Failover {
        urls,
        token,
        tls,
        keep: args.keep,
    };
    let client = connect_any(&fo).await.map_err(|e| e.to_string())?;
    let cfg = LoadConfig {
        solver: load::parse_solver(&args.solver)?,
        window: args.window,
        timeout: Duration::from_secs(args.timeout_secs),
        ..LoadConfig::new(
            load::controller_of(&client, args).await?,
            args.sessions,
            args.steps,
        )
    };
    let run = run(&fo, &cfg, &Extras::default())
        .await
        .map_err(|e| e.to_string())?;
    let report = run.report;
    println!("{report}");
    let moved = run.resumed_at.iter().filter(|r| !r.is_empty()).count();
    let mid_run = run
        .resumed_at
        .iter()
        .filter(|r| r.iter().any(|at| *at > 0))
        .count();
    println!(
        "resumed: {moved} of {} sessions, {mid_run} of them mid-run",
        report.sessions
    );
    if report.is_clean() {
        Ok(())
    } else {
        Err("steps were lost, duplicated, reordered or failed".into())
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        load: LoadArgs,
    }

    #[test]
    fn keep_needs_resume_and_resume_defaults_to_keeping_64_steps() {
        let e = Cli::try_parse_from(["ltrmpc", "--keep", "4"]).err();
        let msg = e.map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.contains("--resume"), "{msg}");
        let cli = Cli::try_parse_from(["ltrmpc", "--resume"]).expect("parses");
        assert!(cli.load.resume);
        assert_eq!(cli.load.keep, 64);
        let cli = Cli::try_parse_from(["ltrmpc", "--resume", "--keep", "4"]).expect("parses");
        assert_eq!(cli.load.keep, 4);
        let cli = Cli::try_parse_from(["ltrmpc"]).expect("parses");
        assert!(!cli.load.resume);
    }

    #[tokio::test]
    async fn unusable_configurations_are_refused_by_flag_before_any_call() {
        // Nothing listens on port 9 (discard): a refusal must come before a connection is tried.
        let fo = Failover {
            urls: vec!["http://127.0.0.1:9".into()],
            keep: 1,
            ..Failover::default()
        };
        let cfg = LoadConfig {
            window: 4,
            ..LoadConfig::new("f".repeat(32), 2, 10)
        };
        let msg = |r: Result<ResumeRun, LoadError>| r.err().map(|e| e.to_string());
        let e = msg(run(&fo, &cfg, &Extras::default()).await).unwrap_or_default();
        assert!(e.starts_with("--window"), "{e}");
        let none = Failover {
            urls: vec![],
            ..fo.clone()
        };
        let e = msg(run(&none, &LoadConfig::new("x", 1, 1), &Extras::default()).await);
        assert!(e.unwrap_or_default().starts_with("--server"));
        let e = msg(run(&fo, &LoadConfig::new("x", 0, 1), &Extras::default()).await);
        assert!(e.unwrap_or_default().contains("at least 1"));
        // A usable configuration reaches the (absent) server: a connection error, not a panic.
        let e = msg(run(&fo, &LoadConfig::new("x", 1, 1), &Extras::default()).await);
        assert!(e.unwrap_or_default().contains("cannot connect"));
    }
}
