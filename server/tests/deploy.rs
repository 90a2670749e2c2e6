//! The deployment, on loopback: PostgreSQL started here (`initdb` into a temp dir, a free port),
//! three `ltrmpc-server` replicas sharing it (`--store postgres://…`, sessions persisted every
//! step), nginx in front (`grpc_pass` to the three, session affinity by the `x-ltrmpc-session`
//! header). 64 `Control` streams run through the proxy; one replica is killed with SIGKILL mid-run;
//! every session is resumed (through the proxy, on a live replica) from its last persisted step:
//! no step lost or duplicated, and every answer bit-for-bit equal to an uninterrupted run of the
//! same inputs. The same run measures the throughput through the proxy against one replica direct.
//!
//! Skipped (with a message) only when PostgreSQL or nginx is not installed and
//! `LTRMPC_REQUIRE_DEPLOY` is unset; `.ci/run` installs both and sets it.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ltrmpc_client::load_resume::{self, Extras, Failover};
use ltrmpc_client::{load, Client};
use ltrmpc_proto::v1 as pb;

/// Concurrent sessions (one `Control` stream each).
const SESSIONS: usize = 64;
/// Steps per session.
const STEPS: u64 = 120;

/// The newest `/usr/lib/postgresql/*/bin` holding `initdb` and `postgres`.
fn pg_bin() -> Option<PathBuf> {
    let mut dirs: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .ok()?
        .flatten()
        .filter_map(|e| {
            let v = e.file_name().to_str()?.parse::<u32>().ok()?;
            let bin = e.path().join("bin");
            (bin.join("initdb").exists() && bin.join("postgres").exists()).then_some((v, bin))
        })
        .collect();
    dirs.sort();
    dirs.pop().map(|(_, b)| b)
}

/// The nginx binary, if installed.
fn nginx_bin() -> Option<PathBuf> {
    let on_path = std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join("nginx"))
            .find(|f| f.exists())
    });
    on_path.or_else(|| Some(PathBuf::from("/usr/sbin/nginx")).filter(|p| p.exists()))
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// A command run as the `postgres` user when this test runs as root (PostgreSQL refuses root).
fn pg_command(bin: &Path, root: bool) -> Command {
    if root {
        let mut c = Command::new("runuser");
        c.args(["-u", "postgres", "--"]).arg(bin);
        c
    } else {
        Command::new(bin)
    }
}

/// A child process killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// PostgreSQL: the process started (`runuser` when root, which stays its parent) and its data
/// directory; dropping it shuts the postmaster down at once (SIGQUIT to the pid in
/// `postmaster.pid`: immediate shutdown, its backends with it).
struct Postgres {
    _child: Proc,
    data: PathBuf,
}

impl Drop for Postgres {
    fn drop(&mut self) {
        let pid = std::fs::read_to_string(self.data.join("postmaster.pid"))
            .ok()
            .and_then(|s| s.lines().next().map(|l| l.trim().to_string()));
        if let Some(pid) = pid {
            let _ = Command::new("kill").args(["-QUIT", &pid]).status();
            let deadline = Instant::now() + Duration::from_secs(10);
            while Path::new(&format!("/proc/{pid}")).exists() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// PostgreSQL in `dir` on a free port: the URL of its `postgres` database.
fn start_postgres(bin: &Path, dir: &Path) -> (Postgres, String) {
    let root = is_root();
    let data = dir.join("pgdata");
    let sock = dir.join("pgsock");
    std::fs::create_dir_all(&sock).expect("socket dir");
    if root {
        let ok = Command::new("chown")
            .args(["-R", "postgres"])
            .arg(dir)
            .status()
            .expect("chown")
            .success();
        assert!(ok, "chown the PostgreSQL directory to postgres");
    }
    let out = pg_command(&bin.join("initdb"), root)
        .args(["-U", "ltrmpc", "--auth=trust", "-E", "UTF8", "-D"])
        .arg(&data)
        .output()
        .expect("run initdb");
    assert!(
        out.status.success(),
        "initdb: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let port = free_port();
    let child = pg_command(&bin.join("postgres"), root)
        .arg("-D")
        .arg(&data)
        .args(["-p", &port.to_string(), "-k"])
        .arg(&sock)
        .args([
            "-c",
            "listen_addresses=127.0.0.1",
            "-c",
            "max_connections=200",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::from(
            std::fs::File::create(dir.join("postgres.log")).expect("log"),
        ))
        .spawn()
        .expect("spawn postgres");
    let pg = Postgres {
        _child: Proc(child),
        data: data.clone(),
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let ready = Command::new(bin.join("pg_isready"))
            .args(["-h", "127.0.0.1", "-p", &port.to_string(), "-U", "ltrmpc"])
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if ready {
            break;
        }
        assert!(Instant::now() < deadline, "PostgreSQL did not start");
        std::thread::sleep(Duration::from_millis(100));
    }
    (pg, format!("postgres://ltrmpc@127.0.0.1:{port}/postgres"))
}

/// One replica: `ltrmpc-server` on a free port, on the shared store.
fn start_replica(dir: &Path, store: &str) -> (Proc, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ltrmpc-server"))
        .args(["--addr", "127.0.0.1:0", "--data-dir"])
        .arg(dir)
        .args(["--store", store, "--persist-sessions-every", "1"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn ltrmpc-server");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("first line");
    let addr = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    (Proc(child), addr)
}

/// nginx in `dir` on a free port, `grpc_pass` to `replicas` with affinity by session: the URL.
fn start_nginx(bin: &Path, dir: &Path, replicas: &[String]) -> (Proc, String) {
    let port = free_port();
    let d = dir.display();
    let servers: String = replicas
        .iter()
        .map(|a| format!("        server {a} max_fails=1 fail_timeout=10s;\n"))
        .collect();
    let conf = format!(
        "daemon off;\nmaster_process off;\nworker_processes 1;\npid {d}/nginx.pid;\n\
         error_log {d}/error.log warn;\nevents {{ worker_connections 4096; }}\nhttp {{\n\
         access_log off;\nclient_body_temp_path {d}/body;\nproxy_temp_path {d}/proxy;\n\
         fastcgi_temp_path {d}/fastcgi;\nuwsgi_temp_path {d}/uwsgi;\nscgi_temp_path {d}/scgi;\n\
         # One session's calls go to one replica; a call without a session to any.\n\
         map $http_x_ltrmpc_session $affinity {{ \"\" $request_id; default $http_x_ltrmpc_session; }}\n\
         upstream ltrmpc {{\n        hash $affinity consistent;\n{servers}        keepalive 64;\n    }}\n\
         server {{\n        listen 127.0.0.1:{port} http2;\n        http2_max_concurrent_streams 512;\n\
         location / {{\n            grpc_pass grpc://ltrmpc;\n            grpc_read_timeout 60s;\n\
         grpc_send_timeout 60s;\n            grpc_next_upstream error timeout http_502 http_503;\n\
         }}\n    }}\n}}\n"
    );
    let path = dir.join("nginx.conf");
    std::fs::write(&path, conf).expect("write nginx.conf");
    let child = Command::new(bin)
        .arg("-p")
        .arg(dir)
        .arg("-c")
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::from(
            std::fs::File::create(dir.join("stderr.log")).expect("log"),
        ))
        .spawn()
        .expect("spawn nginx");
    let deadline = Instant::now() + Duration::from_secs(10);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "nginx did not start: {}",
            std::fs::read_to_string(dir.join("stderr.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    (Proc(child), format!("http://127.0.0.1:{port}"))
}

/// The inputs of step `k` of session `s`: measurement and reference.
fn inputs(s: usize, k: u64) -> pb::StepRequest {
    let t = k as f64 * 0.06;
    pb::StepRequest {
        y_measured: (0..4)
            .map(|i| 0.05 * (t * (0.7 + 0.1 * i as f64) + s as f64).sin())
            .collect(),
        reference: vec![(0.3 * t).sin(), 0.5],
        ..Default::default()
    }
}

/// What one run of the load gave: per session its answers in order, and its resumes.
struct Run {
    answers: Vec<Vec<pb::StepResponse>>,
    /// Per session, the last sequence answered at each of its resumes.
    resumes: Vec<Vec<u64>>,
    report: load::LoadReport,
}

/// `SESSIONS` resumable sessions over `urls`, `STEPS` each, concurrently, through the library
/// function of `ltrmpc load --resume`; `progress` counts the steps answered.
async fn run_load(urls: &[String], controller_id: &str, progress: Arc<AtomicU64>) -> Run {
    let fo = Failover {
        urls: urls.to_vec(),
        keep: 1,
        ..Failover::default()
    };
    let cfg = load::LoadConfig {
        timeout: Duration::from_secs(300),
        ..load::LoadConfig::new(controller_id, SESSIONS, STEPS)
    };
    let extras = Extras {
        inputs: Some(Arc::new(inputs)),
        solvers: vec![
            pb::Solver::UnconstrainedLs,
            pb::Solver::UnconstrainedClipped,
        ],
        progress: Some(progress),
        keep_answers: true,
    };
    let run = load_resume::run(&fo, &cfg, &extras)
        .await
        .expect("the load runs");
    let report = run.report;
    assert!(report.is_clean(), "{report}");
    assert_eq!(
        report.resumes,
        run.resumed_at.iter().map(|r| r.len() as u64).sum::<u64>(),
        "the report counts every resume"
    );
    Run {
        answers: run.answers,
        resumes: run.resumed_at,
        report,
    }
}

/// Every session answered each sequence once, in order, bit-for-bit as `reference`.
fn assert_exact(run: &Run, reference: &Run, what: &str) {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (s, (got, want)) in run.answers.iter().zip(&reference.answers).enumerate() {
        let seqs: Vec<u64> = got.iter().map(|r| r.sequence).collect();
        let expected: Vec<u64> = (1..=STEPS).collect();
        assert_eq!(
            seqs, expected,
            "{what}: session {s}: steps lost or duplicated"
        );
        for (a, b) in got.iter().zip(want) {
            assert_eq!(
                bits(&a.u),
                bits(&b.u),
                "{what}: session {s} step {} u",
                a.sequence
            );
            assert_eq!(
                bits(&a.state_estimate),
                bits(&b.state_estimate),
                "{what}: session {s} step {} state_estimate",
                a.sequence
            );
        }
    }
}

fn steps_per_second(run: &Run) -> f64 {
    (SESSIONS as u64 * STEPS) as f64 / run.report.elapsed.as_secs_f64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_replicas_behind_nginx_survive_a_sigkill_with_every_session_resumed_exactly() {
    let (Some(pg), Some(nginx)) = (pg_bin(), nginx_bin()) else {
        assert!(
            std::env::var_os("LTRMPC_REQUIRE_DEPLOY").is_none(),
            "LTRMPC_REQUIRE_DEPLOY is set but PostgreSQL (/usr/lib/postgresql/*/bin) or nginx \
             is not installed"
        );
        eprintln!(
            "SKIPPED: the deployment test needs PostgreSQL (/usr/lib/postgresql/*/bin) and nginx \
             (apt-get install postgresql nginx-light); set LTRMPC_REQUIRE_DEPLOY to fail instead"
        );
        return;
    };
    let tmp = tempfile::Builder::new()
        .prefix("ltrmpc-deploy-")
        .tempdir()
        .expect("temp dir");
    let dir = tmp.path();
    let pg_dir = dir.join("pg");
    std::fs::create_dir_all(&pg_dir).expect("pg dir");
    let (pg_proc, store) = start_postgres(&pg, &pg_dir);
    let mut replicas: Vec<Option<Proc>> = Vec::new();
    let mut addrs = Vec::new();
    for i in 0..3 {
        let (p, a) = start_replica(&dir.join(format!("replica{i}")), &store);
        replicas.push(Some(p));
        addrs.push(a);
    }
    let nginx_dir = dir.join("nginx");
    std::fs::create_dir_all(&nginx_dir).expect("nginx dir");
    let (_nginx, proxy) = start_nginx(&nginx, &nginx_dir, &addrs);

    // Tuned through the proxy (on whichever replica): every replica serves it from the store.
    let mut tune = load::quadrotor_example().expect("the example parses");
    if let Some(s) = tune.spec.as_mut() {
        s.formulation = pb::Formulation::Tracking as i32;
    }
    let mut c = Client::connect(&proxy, None).await.expect("connect proxy");
    let id = c.tune(tune).await.expect("tune").controller_id;
    for a in &addrs {
        let mut direct = Client::connect(&format!("http://{a}"), None)
            .await
            .expect("connect replica");
        let got = direct.get_controller(&id).await.expect("GetController");
        assert_eq!(got.controller_id, id, "replica {a} serves the controller");
    }

    // One replica direct: the uninterrupted reference, and its throughput.
    let direct_url = vec![format!("http://{}", addrs[0])];
    let reference = run_load(&direct_url, &id, Arc::default()).await;
    assert!(reference.resumes.iter().all(|r| r.is_empty()));
    // The same load through the proxy onto the three.
    let proxied = run_load(std::slice::from_ref(&proxy), &id, Arc::default()).await;
    assert_exact(&proxied, &reference, "through the proxy");
    // Without a failure a session moves at most once, before its first step (the proxy routed
    // its stream to another replica than its open).
    for (s, r) in proxied.resumes.iter().enumerate() {
        assert!(
            r.iter().all(|at| *at == 0),
            "session {s} resumed mid-run: {r:?}"
        );
    }
    println!(
        "throughput ({SESSIONS} Control streams x {STEPS} steps, sessions persisted every step): \
         one replica direct {:.0} steps/s; 3 replicas through nginx {:.0} steps/s",
        steps_per_second(&reference),
        steps_per_second(&proxied)
    );

    // Again through the proxy, with replica 1 killed when a third of the steps are answered.
    let progress = Arc::new(AtomicU64::new(0));
    let load = tokio::spawn({
        let (proxy, id, progress) = (proxy.clone(), id.clone(), progress.clone());
        async move { run_load(&[proxy], &id, progress).await }
    });
    let third = SESSIONS as u64 * STEPS / 3;
    let deadline = Instant::now() + Duration::from_secs(120);
    while progress.load(Ordering::Relaxed) < third {
        assert!(Instant::now() < deadline, "the load did not progress");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let answered_at_kill = progress.load(Ordering::Relaxed);
    let mut victim = replicas[1].take().expect("replica 1");
    victim.0.kill().expect("SIGKILL");
    let status = victim.0.wait().expect("wait");
    assert!(!status.success(), "killed: {status:?}");
    let killed = load.await.expect("the load under a kill");
    assert_eq!(killed.report.lost, 0, "{}", killed.report);
    assert_eq!(killed.report.duplicated, 0, "{}", killed.report);
    assert_exact(&killed, &reference, "after the SIGKILL");
    let resumed = killed
        .resumes
        .iter()
        .filter(|r| r.iter().any(|at| *at > 0))
        .count();
    assert!(
        resumed > 0,
        "some session ran on the killed replica and was resumed mid-run"
    );
    println!(
        "SIGKILL of one replica of three after {answered_at_kill} of {} steps: {resumed} of \
         {SESSIONS} sessions resumed mid-run ({} resumes in all), 0 steps lost, 0 duplicated, every answer \
         bit-for-bit equal to the uninterrupted run",
        SESSIONS as u64 * STEPS,
        killed.report.resumes
    );
    println!("the load under the kill:\n{}", killed.report);

    // The store goes away: a replica answers UNAVAILABLE with a retry hint, and stays up.
    drop(pg_proc);
    let mut live = Client::connect(&format!("http://{}", addrs[0]), None)
        .await
        .expect("connect replica 0");
    let e = live
        .raw()
        .open_session(pb::OpenSessionRequest {
            resume_from: "0".repeat(32),
            ..Default::default()
        })
        .await
        .expect_err("no store");
    assert_eq!(e.code(), tonic::Code::Unavailable, "{e}");
    assert!(e.message().contains("retry later"), "{e}");
    let still = replicas[0].as_mut().expect("replica 0").0.try_wait();
    assert!(
        matches!(still, Ok(None)),
        "replica 0 is still running: {still:?}"
    );
}
