//! The `Control` stream under load and on bad input, over loopback: QP steps do not starve the
//! server's runtime (a health check answers while two clients pipeline Clarabel steps on a 2-worker
//! server), a refused step ends the stream with its status and leaves the session open and
//! unchanged, and a message the server cannot read ends the stream with its decoding status.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind, serve_with_shutdown, ServerConfig};
use ltrmpc_tests::{open_quadrotor_session, quadrotor_request, temp_dir, RawCodec, TestServer};
use tonic::{Code, Request, Status};

/// A server on its own runtime with two worker threads (as on a 2-core machine), so that the
/// clients of a test do not share its workers.
struct TwoWorkerServer {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TwoWorkerServer {
    fn start(config: ServerConfig) -> Self {
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .expect("server runtime");
            rt.block_on(async move {
                let (listener, addr) = bind("127.0.0.1:0".parse().expect("address"))
                    .await
                    .expect("bind");
                addr_tx.send(addr).expect("report the address");
                serve_with_shutdown(config, listener, async {
                    let _ = stopped.await;
                })
                .await
                .expect("server runs");
            });
        });
        let addr = addr_rx.recv().expect("server address");
        Self {
            addr,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }
}

impl Drop for TwoWorkerServer {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn step(sid: &str, sequence: u64, y: Vec<f64>, reference: Vec<f64>) -> pb::StepRequest {
    pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.to_string(),
        sequence,
        y_measured: y,
        reference,
        solver: 0,
    }
}

/// A measurement that keeps the ±1 input bounds active under a reference of 5: every step is a
/// real interior-point solve, not the unconstrained shortcut.
fn busy_step(sid: &str, k: u64) -> pb::StepRequest {
    let y = (0..4)
        .map(|i| 3.0 * ((i + k as usize) as f64).sin())
        .collect();
    step(sid, k, y, vec![5.0, -5.0])
}

fn status_of(e: ClientError) -> Status {
    match e {
        ClientError::Status(s) => s,
        other => panic!("expected a status, got {other}"),
    }
}

/// Issue 19, item 3: two clients pipelining Clarabel steps (N·m = 256) on a server with two
/// workers; before QP steps left the async workers and a stream yielded between messages, a health
/// check on a third connection took 7.9 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_health_check_answers_while_two_clients_pipeline_qp_steps() {
    let srv = TwoWorkerServer::start(ServerConfig {
        data_dir: temp_dir("control-starve"),
        ..ServerConfig::default()
    });
    let mut tuner = Client::connect(&srv.url(), None).await.expect("connect");
    // The quadrotor (m = 2) at N·m = 256, the default QP size limit.
    let mut req = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(s) = req.spec.as_mut() {
        s.horizon = 128;
    }
    let id = tuner.tune(req).await.expect("tune").controller_id;
    const STEPS: u64 = 2000;
    let done = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    // Steps answered, and of them those the QP solved (not the unconstrained shortcut).
    let answered_all = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let qp_all = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut pipelines = Vec::new();
    let (first_tx, mut first_rx) = tokio::sync::mpsc::channel::<()>(2);
    for _ in 0..2 {
        // Each pipelining client on its own connection.
        let mut c = Client::connect(&srv.url(), None).await.expect("connect");
        let sid = c
            .open_session(&id, pb::Solver::ClarabelQp, vec![], vec![])
            .await
            .expect("open a Clarabel session");
        let first_tx = first_tx.clone();
        let done = std::sync::Arc::clone(&done);
        let (answered_all, qp_all) = (
            std::sync::Arc::clone(&answered_all),
            std::sync::Arc::clone(&qp_all),
        );
        pipelines.push(tokio::spawn(async move {
            // Every request queued at once: the server always has the next one waiting.
            let (tx, mut rx) = c.control(STEPS as usize).await.expect("stream");
            for k in 1..=STEPS {
                tx.send(busy_step(&sid, k)).await.expect("queue a step");
            }
            let mut answered = 0u64;
            while let Ok(Some(msg)) = rx.message().await {
                answered += 1;
                assert_eq!(msg.sequence, answered, "in order");
                answered_all.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                if !msg.info.is_some_and(|i| i.unconstrained_feasible) {
                    qp_all.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                }
                if answered == 1 {
                    let _ = first_tx.send(()).await;
                }
                if answered == STEPS {
                    break;
                }
            }
            done.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }));
    }
    // Both streams are answering steps.
    for _ in 0..2 {
        first_rx.recv().await.expect("a first answer");
    }
    let channel = tonic::transport::Endpoint::from_shared(srv.url())
        .expect("url")
        .connect()
        .await
        .expect("health channel");
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let mut times = Vec::new();
    for _ in 0..15 {
        let t = Instant::now();
        let r = health
            .check(tonic_health::pb::HealthCheckRequest {
                service: String::new(),
            })
            .await
            .expect("health answers");
        times.push(t.elapsed());
        assert_eq!(
            r.into_inner().status,
            tonic_health::pb::health_check_response::ServingStatus::Serving as i32
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    let (answered, qp) = (
        answered_all.load(std::sync::atomic::Ordering::SeqCst),
        qp_all.load(std::sync::atomic::Ordering::SeqCst),
    );
    let finished = done.load(std::sync::atomic::Ordering::SeqCst);
    for p in pipelines {
        p.abort();
        let _ = p.await;
    }
    times.sort();
    let median = times[times.len() / 2];
    println!(
        "health check under two QP pipelines ({answered} steps answered, {qp} by the QP, \
         {finished} pipelines finished): median {median:?}, all {times:?}"
    );
    // The checks ran while both pipelines still had steps queued, and the QP did run.
    assert_eq!(
        finished, 0,
        "a pipeline finished its {STEPS} steps before the health checks did"
    );
    assert!(
        qp > 0 && qp * 2 >= answered,
        "{qp} of {answered} steps solved the QP"
    );
    // The acceptance is 100 ms. A health check costs well under a millisecond of server
    // work; the median of fifteen is what the bound is asserted on, so that one check that meets a
    // descheduled thread on this shared 2-core machine does not decide the test (measured: a
    // median of about 2 ms).
    assert!(
        median < Duration::from_millis(100),
        "median health check {median:?} under QP load (all: {times:?})"
    );
    // And no check waited for the queued steps: before the fix the first check took 39.8 s (until
    // one pipeline had run all its steps and freed a worker). 2 s is twenty times the acceptance,
    // room for the slowest check on a loaded machine.
    let slowest = times[times.len() - 1];
    assert!(
        slowest < Duration::from_secs(2),
        "the slowest health check took {slowest:?}"
    );
}

async fn quadrotor_session(srv: &TestServer) -> (Client, String) {
    let mut c = Client::connect(&srv.url(), None).await.expect("connect");
    let (_, sid) = open_quadrotor_session(&mut c).await;
    (c, sid)
}

fn y_of(k: u64) -> Vec<f64> {
    (0..4)
        .map(|i| 0.1 * ((i as u64 + k) as f64).cos())
        .collect()
}

/// Steps 1..=n of a reference session, for comparing a session that met refused steps with one
/// that did not.
async fn reference_answers(c: &mut Client, id: &str, n: u64) -> Vec<pb::StepResponse> {
    let sid = c
        .open_session(id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open");
    let mut out = Vec::new();
    for k in 1..=n {
        out.push(
            c.step(step(&sid, k, y_of(k), vec![0.5, -0.5]))
                .await
                .expect("reference step"),
        );
    }
    c.close_session(&sid).await.expect("close");
    out
}

/// The same step answer (sequence, input and estimate; the solve time differs).
fn assert_same(got: &pb::StepResponse, want: &pb::StepResponse) {
    assert_eq!(got.sequence, want.sequence);
    assert_eq!(got.u, want.u, "step {}", want.sequence);
    assert_eq!(
        got.state_estimate, want.state_estimate,
        "step {}",
        want.sequence
    );
}

/// Issue 19, item 4: a refused step (a replayed sequence, a wrong length) ends the stream with its
/// status and leaves the session open and unchanged: a new stream and a unary `Step` continue it
/// exactly as a session that never saw the refused messages.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_step_ends_the_stream_with_its_status_and_keeps_the_session() {
    let srv = TestServer::start_default().await;
    let (mut c, sid) = quadrotor_session(&srv).await;
    let id = c
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    let want = reference_answers(&mut c, &id, 4).await;

    // Steps 1 and 2, then step 2 again: FAILED_PRECONDITION, the stream ends.
    let (tx, mut rx) = c.control(4).await.expect("stream");
    for k in 1..=2 {
        tx.send(step(&sid, k, y_of(k), vec![0.5, -0.5]))
            .await
            .expect("send");
        let got = rx.message().await.expect("ok").expect("answer");
        assert_same(&got, &want[k as usize - 1]);
    }
    tx.send(step(&sid, 2, y_of(2), vec![0.5, -0.5]))
        .await
        .expect("send the replay");
    let e = rx.message().await.expect_err("a replayed sequence");
    assert_eq!(e.code(), Code::FailedPrecondition, "{e}");
    drop((tx, rx));

    // A new stream: a wrong length is INVALID_ARGUMENT naming the field, the stream ends.
    let (tx, mut rx) = c.control(4).await.expect("a second stream");
    tx.send(step(&sid, 3, vec![0.0; 3], vec![0.5, -0.5]))
        .await
        .expect("send");
    let e = rx.message().await.expect_err("a wrong length");
    assert_eq!(e.code(), Code::InvalidArgument, "{e}");
    assert!(e.message().contains("y_measured"), "{e}");
    drop((tx, rx));

    // The session is open and exactly where it was: step 3 on a third stream, step 4 unary.
    let (tx, mut rx) = c.control(4).await.expect("a third stream");
    tx.send(step(&sid, 3, y_of(3), vec![0.5, -0.5]))
        .await
        .expect("send");
    let got = rx
        .message()
        .await
        .expect("the session is still open")
        .expect("answer");
    assert_same(&got, &want[2]);
    let got = c
        .step(step(&sid, 4, y_of(4), vec![0.5, -0.5]))
        .await
        .expect("unary step 4");
    assert_same(&got, &want[3]);

    // A stream the client finishes still closes its session.
    drop(tx);
    assert!(rx.message().await.expect("clean end").is_none());
    wait_until_closed(&mut c, &sid).await;
    srv.stop().await;
}

/// Poll the session with unary steps of a sequence it can never accept (0) until it answers
/// NOT_FOUND: the stream's end is seen by the server a little after the client's.
async fn wait_until_closed(c: &mut Client, sid: &str) {
    let t0 = Instant::now();
    loop {
        let e = status_of(
            c.step(step(sid, 0, y_of(0), vec![0.0, 0.0]))
                .await
                .expect_err("sequence 0 is never accepted"),
        );
        if e.code() == Code::NotFound {
            return;
        }
        assert_eq!(e.code(), Code::FailedPrecondition, "{e}");
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the session was not closed after its stream ended"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// The status a raw `Control` stream of `bodies` ends with (`Ok` after its answers otherwise),
/// and the number of answers before it.
async fn raw_control(url: &str, bodies: Vec<Vec<u8>>) -> (usize, Result<(), Status>) {
    let channel = tonic::transport::Endpoint::from_shared(url.to_string())
        .expect("url")
        .connect()
        .await
        .expect("channel");
    let mut grpc = tonic::client::Grpc::new(channel).max_encoding_message_size(64 << 20);
    grpc.ready().await.expect("ready");
    let path = tonic::codegen::http::uri::PathAndQuery::from_static("/ltrmpc.v1.LtrMpc/Control");
    let mut resp = match grpc
        .streaming(Request::new(tokio_stream::iter(bodies)), path, RawCodec)
        .await
    {
        Ok(r) => r.into_inner(),
        Err(s) => return (0, Err(s)),
    };
    let mut answers = 0;
    loop {
        match resp.message().await {
            Ok(Some(_)) => answers += 1,
            Ok(None) => return (answers, Ok(())),
            Err(s) => return (answers, Err(s)),
        }
    }
}

/// Issue 19, item 4: an undecodable or oversize message ends the `Control` stream with the decoding
/// status, not OK (the session goes with the broken stream).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unreadable_message_ends_the_stream_with_its_status() {
    use prost::Message;
    let srv = TestServer::start_default().await;
    let (mut c, sid) = quadrotor_session(&srv).await;
    let good = step(&sid, 1, y_of(1), vec![0.5, -0.5]).encode_to_vec();
    // Field 1 (session_id) declared 100 bytes long with 2 present: not a StepRequest.
    let garbage = vec![0x0a, 100, b'a', b'b'];
    let (answers, end) = raw_control(&srv.url(), vec![good, garbage]).await;
    assert_eq!(answers, 1, "the good step before it was answered");
    let e = end.expect_err("an undecodable message is not a clean end");
    // tonic's decoding status, mapped by the server's codec-status layer (INTERNAL is left to
    // caught panics).
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    wait_until_closed(&mut c, &sid).await;

    // Over the 4 MiB message limit: the size status.
    let (_, sid) = open_quadrotor_session(&mut c).await;
    let big = step(&sid, 1, vec![0.5; 1 << 20], vec![0.5, -0.5]).encode_to_vec();
    assert!(big.len() > ServerConfig::default().limits.max_message_bytes);
    let (answers, end) = raw_control(&srv.url(), vec![big]).await;
    assert_eq!(answers, 0);
    let e = end.expect_err("an oversize message is not a clean end");
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    srv.stop().await;
}
