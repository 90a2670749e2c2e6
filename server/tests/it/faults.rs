//! Faults with the real `ltrmpc-server` binary: SIGKILL under load, then a restart on the same data
//! directory (every acknowledged controller intact, the store passing its integrity check,
//! sessions resumable from their last acknowledged `state_estimate`); clients that drop mid-stream
//! free their sessions; the TLS flags.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc_client::{load, Client, ClientError, ClientTls};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::store::Store;

const TOKEN: &str = "fault-token";

/// A fresh, uniquely named directory (created atomically), kept for the child server.
fn temp_dir(tag: &str) -> PathBuf {
    tempfile::Builder::new()
        .prefix(&format!("ltrmpc-{tag}-"))
        .tempdir()
        .expect("temp dir")
        .keep()
}

/// A running `ltrmpc-server` child process.
struct Server {
    child: std::process::Child,
    addr: SocketAddr,
}

impl Server {
    fn spawn(dir: &Path, extra: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ltrmpc-server"))
            .args(["--addr", "127.0.0.1:0", "--data-dir"])
            .arg(dir)
            .args(extra)
            .env("LTRMPC_TOKEN", TOKEN)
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
            .parse()
            .expect("HOST:PORT");
        Self { child, addr }
    }

    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// SIGKILL and wait for the process to be gone.
    fn kill9(mut self) {
        self.child.kill().expect("SIGKILL");
        let status = self.child.wait().expect("wait");
        assert!(!status.success(), "killed: {status:?}");
    }

    /// SIGTERM and wait for a clean exit.
    fn term(mut self) {
        let ok = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .expect("kill -TERM")
            .success();
        assert!(ok);
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                assert!(s.success(), "exit status {s:?}");
                return;
            }
            assert!(Instant::now() < deadline, "no exit after SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The quadrotor example with sample time `ts` (a distinct controller id per value).
fn request(ts: f64, formulation: pb::Formulation) -> pb::TuneRequest {
    let mut r = load::quadrotor_example().expect("the example parses");
    if let Some(s) = r.spec.as_mut() {
        s.sample_time = ts;
        s.formulation = formulation as i32;
    }
    r
}

/// The inputs of step `k` of session `s`: measurement and reference (empty for the regulator).
fn inputs(s: usize, k: u64, tracking: bool) -> (Vec<f64>, Vec<f64>) {
    let t = k as f64 * 0.06;
    let y = (0..4)
        .map(|i| 0.05 * (t * (0.7 + 0.1 * i as f64) + s as f64).sin())
        .collect();
    let r = if tracking {
        vec![(0.3 * t).sin(), 0.5]
    } else {
        vec![]
    };
    (y, r)
}

fn step_req(sid: &str, seq: u64, (y, r): (Vec<f64>, Vec<f64>)) -> pb::StepRequest {
    pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.to_string(),
        sequence: seq,
        y_measured: y,
        reference: r,
        solver: 0,
    }
}

/// One streaming session until its stream fails: every acknowledged response, in order.
async fn run_until_failure(
    mut c: Client,
    controller_id: String,
    s: usize,
    tracking: bool,
    log: Arc<Mutex<Vec<pb::StepResponse>>>,
) {
    let Ok(sid) = c
        .open_session(&controller_id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
    else {
        return;
    };
    let Ok((tx, mut rx)) = c.control(1).await else {
        return;
    };
    for k in 1.. {
        if tx
            .send(step_req(&sid, k, inputs(s, k, tracking)))
            .await
            .is_err()
        {
            return;
        }
        match rx.message().await {
            Ok(Some(resp)) => log.lock().expect("log").push(resp),
            _ => return,
        }
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / (1.0 + x.abs().max(y.abs())))
        .fold(0.0, f64::max)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_under_load_then_restart_keeps_the_store_and_sessions_resume() {
    let dir = temp_dir("faults");
    let srv = Server::spawn(&dir, &[]);
    let client = Client::connect(&srv.url(), Some(TOKEN))
        .await
        .expect("connect");
    // Three controllers (two tracking, one regulator) acknowledged before the load.
    let acked: Arc<Mutex<Vec<(String, pb::TuneResponse)>>> = Arc::default();
    let mut controllers = Vec::new();
    for (ts, form) in [
        (0.06, pb::Formulation::Tracking),
        (0.05, pb::Formulation::Tracking),
        (0.06, pb::Formulation::Regulator),
    ] {
        let r = client.clone().tune(request(ts, form)).await.expect("tune");
        controllers.push((r.controller_id.clone(), form == pb::Formulation::Tracking));
        acked
            .lock()
            .expect("acked")
            .push((r.controller_id.clone(), r));
    }
    // Load: six lock-step streams, and a tuner storing new controllers the whole time.
    let mut logs = Vec::new();
    let mut tasks = Vec::new();
    for s in 0..6 {
        let (id, tracking) = controllers[s % controllers.len()].clone();
        let log: Arc<Mutex<Vec<pb::StepResponse>>> = Arc::default();
        logs.push((id.clone(), tracking, Arc::clone(&log)));
        tasks.push(tokio::spawn(run_until_failure(
            client.clone(),
            id,
            s,
            tracking,
            log,
        )));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let tuner = tokio::spawn({
        let (mut c, acked, stop) = (client.clone(), Arc::clone(&acked), Arc::clone(&stop));
        async move {
            for i in 1.. {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let req = request(0.06 + i as f64 * 1e-4, pb::Formulation::Tracking);
                match c.tune(req).await {
                    Ok(r) => acked
                        .lock()
                        .expect("acked")
                        .push((r.controller_id.clone(), r)),
                    Err(_) => break, // the server is gone
                }
            }
        }
    });
    // Kill once the load has run for a while (enough steps and stored controllers).
    let start = Instant::now();
    loop {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let steps = logs
            .iter()
            .map(|l| l.2.lock().expect("log").len())
            .min()
            .unwrap_or(0);
        let tuned = acked.lock().expect("acked").len();
        if (steps >= 100 && tuned >= 8) || start.elapsed() > Duration::from_secs(30) {
            break;
        }
    }
    srv.kill9();
    stop.store(true, Ordering::Relaxed);
    for t in tasks {
        tokio::time::timeout(Duration::from_secs(20), t)
            .await
            .expect("sessions notice the kill")
            .expect("task");
    }
    tokio::time::timeout(Duration::from_secs(20), tuner)
        .await
        .expect("tuner notices the kill")
        .expect("task");
    let acked = acked.lock().expect("acked").clone();
    println!(
        "killed after {:?}: {} controllers acknowledged, steps per session {:?}",
        start.elapsed(),
        acked.len(),
        logs.iter()
            .map(|l| l.2.lock().expect("log").len())
            .collect::<Vec<_>>()
    );
    assert!(logs.iter().all(|l| !l.2.lock().expect("log").is_empty()));

    // The store after the crash: redb's check, every record re-hashing to its id, every
    // acknowledged controller present.
    let stored = {
        let mut store = Store::open(&dir).expect("the store opens after SIGKILL");
        let n = store.check_integrity().expect("integrity check passes");
        assert!(
            n as usize >= acked.len(),
            "{n} stored < {} acknowledged",
            acked.len()
        );
        let mut stored = std::collections::HashMap::new();
        for (id, _) in &acked {
            let rec = store
                .get(id)
                .expect("readable")
                .expect("acknowledged ⇒ stored");
            stored.insert(id.clone(), rec);
        }
        println!("store after SIGKILL: {n} records, integrity ok");
        stored
    };

    // Restart on the same data dir: every acknowledged controller answers identically.
    let srv = Server::spawn(&dir, &[]);
    let mut c = Client::connect(&srv.url(), Some(TOKEN))
        .await
        .expect("reconnect");
    for (id, before) in &acked {
        let after = c.get_controller(id).await.expect("still there");
        assert_eq!(&after.controller_id, id);
        assert_eq!(
            after.controller, before.controller,
            "controller {id} changed"
        );
        assert_eq!(
            after.diagnostics.as_ref().map(|d| d.gamma),
            before.diagnostics.as_ref().map(|d| d.gamma)
        );
    }

    // Resume every session from its last acknowledged step; compare with an uninterrupted
    // in-process session fed the same inputs.
    const MORE: u64 = 40;
    let mut worst = 0.0_f64;
    for (s, (id, tracking, log)) in logs.iter().enumerate() {
        let log = log.lock().expect("log").clone();
        let last = log.last().expect("acknowledged steps");
        let k = last.sequence;
        assert_eq!(k as usize, log.len(), "acknowledged in order, none lost");
        let rec = &stored[id];
        let ctrl = ltrmpc::tuning::tune(&rec.plant, &rec.spec).expect("tune in process");
        let prep = Arc::new(Prepared::new(Arc::new(ctrl)).expect("prepare"));
        let mut reference =
            Session::open(prep, SolverKind::UnconstrainedLs, &[], &[]).expect("open");
        for (j, seen) in log.iter().enumerate() {
            let (y, r) = inputs(s, j as u64 + 1, *tracking);
            let out = reference.step(j as u64 + 1, &y, &r, None).expect("step");
            worst = worst.max(max_diff(&out.u, &seen.u));
            worst = worst.max(max_diff(&out.state_estimate, &seen.state_estimate));
        }
        let sid = c
            .open_session(
                id,
                pb::Solver::UnconstrainedLs,
                last.state_estimate.clone(),
                last.u.clone(),
            )
            .await
            .expect("resume");
        let (tx, mut rx) = c.control(1).await.expect("stream");
        for j in 1..=MORE {
            let (y, r) = inputs(s, k + j, *tracking);
            tx.send(step_req(&sid, j, (y.clone(), r.clone())))
                .await
                .expect("send");
            let got = rx.message().await.expect("ok").expect("answer");
            assert_eq!(got.sequence, j);
            let want = reference.step(k + j, &y, &r, None).expect("step");
            let d =
                max_diff(&want.u, &got.u).max(max_diff(&want.state_estimate, &got.state_estimate));
            assert!(
                d < 1e-9,
                "session {s}, step {}: resumed differs by {d:e}",
                k + j
            );
            worst = worst.max(d);
        }
        drop(tx);
    }
    println!("resumed sessions vs uninterrupted: largest relative difference {worst:e}");
    assert!(worst < 1e-9);
    srv.term();
    let mut store = Store::open(&dir).expect("store after a clean stop");
    store
        .check_integrity()
        .expect("integrity after the clean stop");
    drop(store);
    let _ = std::fs::remove_dir_all(dir);
}

/// Open a session, retrying while the server is at its limit (a dropped stream is noticed
/// asynchronously); the time it took, or `None` if it never succeeded within `within`.
async fn open_when_free(c: &mut Client, id: &str, within: Duration) -> Option<(String, Duration)> {
    let start = Instant::now();
    while start.elapsed() < within {
        match c
            .open_session(id, pb::Solver::UnconstrainedLs, vec![], vec![])
            .await
        {
            Ok(sid) => return Some((sid, start.elapsed())),
            Err(ClientError::Status(s)) if s.code() == tonic::Code::ResourceExhausted => {
                tokio::time::sleep(Duration::from_millis(20)).await
            }
            Err(e) => panic!("open: {e}"),
        }
    }
    None
}

async fn stream_some_steps(
    c: &mut Client,
    sid: &str,
    n: u64,
) -> (
    tokio::sync::mpsc::Sender<pb::StepRequest>,
    tonic::Streaming<pb::StepResponse>,
) {
    let (tx, mut rx) = c.control(1).await.expect("stream");
    for k in 1..=n {
        tx.send(step_req(sid, k, inputs(0, k, true)))
            .await
            .expect("send");
        rx.message().await.expect("ok").expect("answer");
    }
    (tx, rx)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_drops_mid_stream_frees_its_session() {
    let dir = temp_dir("drops");
    let srv = Server::spawn(&dir, &["--max-sessions", "3"]);
    let mut main = Client::connect(&srv.url(), Some(TOKEN))
        .await
        .expect("connect");
    let id = main
        .tune(request(0.06, pb::Formulation::Tracking))
        .await
        .expect("tune")
        .controller_id;
    // A: its own connection, streaming. B: streaming on the main connection. C: unary.
    let mut a = Client::connect(&srv.url(), Some(TOKEN))
        .await
        .expect("connect");
    let sa = a
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open A");
    let stream_a = stream_some_steps(&mut a, &sa, 10).await;
    let sb = main
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open B");
    let stream_b = stream_some_steps(&mut main, &sb, 10).await;
    let sc = main
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open C");
    // full: the fourth is refused
    let full = main
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await;
    assert!(
        matches!(&full, Err(ClientError::Status(s)) if s.code() == tonic::Code::ResourceExhausted),
        "{full:?}"
    );
    // B drops its stream mid-way (the connection stays, C still uses it)
    drop(stream_b);
    let (sd, took) = open_when_free(&mut main, &id, Duration::from_secs(5))
        .await
        .expect("B's session is freed after its stream dropped");
    println!("stream dropped: session freed within {took:?}");
    let step_b = main.step(step_req(&sb, 11, inputs(0, 11, true))).await;
    assert!(
        matches!(&step_b, Err(ClientError::Status(s)) if s.code() == tonic::Code::NotFound),
        "{step_b:?}"
    );
    main.step(step_req(&sc, 1, inputs(0, 1, true)))
        .await
        .expect("C is untouched");
    // A's whole client goes away mid-stream (its connection closes)
    drop(stream_a);
    drop(a);
    let (_se, took) = open_when_free(&mut main, &id, Duration::from_secs(5))
        .await
        .expect("A's session is freed after its client dropped");
    println!("client dropped: session freed within {took:?}");
    // and the table is full again with C, D, E
    let again = main
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await;
    assert!(
        matches!(&again, Err(ClientError::Status(s)) if s.code() == tonic::Code::ResourceExhausted)
    );
    let _ = sd;
    srv.term();
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_flags_serve_tls_or_exit_with_code_2() {
    let dir = temp_dir("tls-bin");
    let bin = env!("CARGO_BIN_EXE_ltrmpc-server");
    // missing files: a clear error naming the file, exit code 2
    let missing = dir.join("missing-cert.pem");
    let out = Command::new(bin)
        .args(["--addr", "127.0.0.1:0", "--data-dir"])
        .arg(&dir)
        .arg("--tls-cert")
        .arg(&missing)
        .arg("--tls-key")
        .arg(&missing)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("missing-cert.pem") && err.contains("TLS"),
        "{err}"
    );
    // only one of the pair: refused by the argument parser, exit code 2
    let out = Command::new(bin)
        .args(["--addr", "127.0.0.1:0", "--tls-cert", "x.pem"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tls-key"));
    // a good pair: the binary serves TLS
    let ck = rcgen::generate_simple_self_signed(vec!["localhost".into()]).expect("cert");
    let (cert, key) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert, ck.cert.pem()).expect("write");
    std::fs::write(&key, ck.signing_key.serialize_pem()).expect("write");
    let (c, k) = (cert.display().to_string(), key.display().to_string());
    let srv = Server::spawn(&dir, &["--tls-cert", &c, "--tls-key", &k]);
    let tls = ClientTls::from_ca_file(&c).expect("CA");
    let url = format!("https://localhost:{}", srv.addr.port());
    let mut client = Client::connect_with(&url, Some(TOKEN), Some(&tls))
        .await
        .expect("TLS connect");
    let e = client.get_controller(&"0".repeat(32)).await;
    assert!(
        matches!(&e, Err(ClientError::Status(s)) if s.code() == tonic::Code::NotFound),
        "{e:?}"
    );
    srv.term();
    let _ = std::fs::remove_dir_all(dir);
}
