//! The transport limits over loopback: the shutdown grace (an idle `Control` stream does not keep
//! the server up), the cap on streams per connection, HTTP/2 keepalive, the TLS handshake timeout,
//! and the bounded delivery of study reports (an unread report is dropped at the delivery deadline
//! and frees its study slot). The HTTP/2 checks speak the protocol on a raw socket, so that they see
//! the server's frames and are not helped by a well-behaved client.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind, serve_service, LtrMpcService, ServerConfig, TlsConfig};
use ltrmpc_tests::{open_quadrotor_session, quadrotor_request, temp_dir};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tonic::Code;

/// A server on the test's runtime, with its service built here (to keep handles on it).
struct Server {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

async fn start(service: LtrMpcService) -> Server {
    let (listener, addr) = bind("127.0.0.1:0".parse().expect("address"))
        .await
        .expect("bind");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        serve_service(service, listener, async {
            let _ = stopped.await;
        })
        .await
        .expect("server runs");
    });
    Server {
        addr,
        stop: Some(stop),
        task,
    }
}

fn service(tag: &str, edit: impl FnOnce(&mut ServerConfig)) -> LtrMpcService {
    let mut config = ServerConfig {
        data_dir: temp_dir(tag),
        ..ServerConfig::default()
    };
    edit(&mut config);
    LtrMpcService::new(config).expect("service")
}

impl Server {
    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Send the shutdown signal and wait for the serve loop to return (at most `bound`); the time
    /// it took.
    async fn shut_down_within(mut self, bound: Duration) -> Duration {
        let t = Instant::now();
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        tokio::time::timeout(bound, &mut self.task)
            .await
            .expect("the serve loop returned within the bound")
            .expect("serve task");
        t.elapsed()
    }
}

/// Issue 19, item 7: SIGTERM never completed while an idle `Control` stream was open. With a grace
/// of 1 s, the stream is still served during the grace, then it is cancelled and the serve loop
/// returns.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_cancels_an_idle_control_stream_after_the_grace() {
    const GRACE: Duration = Duration::from_secs(1);
    let srv = start(service("shutdown-grace", |c| c.shutdown_grace = GRACE)).await;
    let mut c = Client::connect(&srv.url(), None).await.expect("connect");
    let (_, sid) = open_quadrotor_session(&mut c).await;
    let (tx, mut rx) = c.control(4).await.expect("stream");
    let step = |k: u64| pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.clone(),
        sequence: k,
        y_measured: vec![0.0; 4],
        reference: vec![0.5, -0.5],
        solver: 0,
    };
    tx.send(step(1)).await.expect("send");
    assert_eq!(rx.message().await.expect("ok").expect("answer").sequence, 1);
    // The stream is idle now, and would never end by itself. Shut down.
    let shutdown = tokio::spawn(srv.shut_down_within(GRACE + Duration::from_secs(10)));
    // During the grace the open stream is still served.
    tokio::time::sleep(GRACE / 4).await;
    tx.send(step(2)).await.expect("send during the grace");
    let answer = rx
        .message()
        .await
        .expect("answered during the grace")
        .expect("an answer");
    assert_eq!(answer.sequence, 2);
    let took = shutdown.await.expect("shutdown task");
    println!("serve returned {took:?} after the signal (grace {GRACE:?})");
    assert!(took >= GRACE, "returned before the grace: {took:?}");
    // A margin of 3 s over the grace: the serve loop closes the connections at the grace and
    // returns as soon as they are gone (milliseconds); the margin covers a loaded machine.
    assert!(
        took < GRACE + Duration::from_secs(3),
        "returned {took:?} after the signal"
    );
    // The stream was cancelled, not finished cleanly.
    match rx.message().await {
        Err(s) => assert_ne!(s.code(), Code::Ok),
        Ok(m) => panic!("the stream was not cancelled: {m:?}"),
    }
    drop(tx);
}

/// Issue 19, item 7: the store of a server whose serve loop returned after a forced close is
/// released (no connection task keeps the service alive).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_a_forced_close_the_store_is_released() {
    let dir = temp_dir("shutdown-store");
    let config = ServerConfig {
        data_dir: dir.clone(),
        shutdown_grace: Duration::from_millis(200),
        ..ServerConfig::default()
    };
    let srv = start(LtrMpcService::new(config.clone()).expect("service")).await;
    let mut c = Client::connect(&srv.url(), None).await.expect("connect");
    let (_, sid) = open_quadrotor_session(&mut c).await;
    let (tx, mut rx) = c.control(4).await.expect("stream");
    tx.send(pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid,
        sequence: 1,
        y_measured: vec![0.0; 4],
        reference: vec![0.0, 0.0],
        solver: 0,
    })
    .await
    .expect("send");
    rx.message().await.expect("ok").expect("answer");
    srv.shut_down_within(Duration::from_secs(10)).await;
    // The service (and its store) goes with the last connection task: opening the directory
    // again succeeds once it has (at once, or after the tasks' last polls).
    let t0 = Instant::now();
    let reopened = loop {
        match LtrMpcService::new(config.clone()) {
            Ok(s) => break s,
            Err(e) => {
                assert!(
                    t0.elapsed() < Duration::from_secs(5),
                    "the store is still held 5 s after the serve loop returned: {e}"
                );
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    };
    drop(reopened);
    drop((tx, rx));
}

// ---------------------------------------------------------------------------------------------
// raw HTTP/2

const PREFACE: &[u8] = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
const DATA: u8 = 0x0;
const HEADERS: u8 = 0x1;
const RST_STREAM: u8 = 0x3;
const SETTINGS: u8 = 0x4;
const PING: u8 = 0x6;
const GOAWAY: u8 = 0x7;
const END_STREAM: u8 = 0x1;
const END_HEADERS: u8 = 0x4;
const ACK: u8 = 0x1;
const SETTINGS_MAX_CONCURRENT_STREAMS: u16 = 0x3;
const REFUSED_STREAM: u32 = 0x7;

struct Frame {
    kind: u8,
    flags: u8,
    stream: u32,
    payload: Vec<u8>,
}

async fn write_frame(s: &mut TcpStream, kind: u8, flags: u8, stream: u32, payload: &[u8]) {
    let len = payload.len() as u32;
    let mut f = vec![(len >> 16) as u8, (len >> 8) as u8, len as u8, kind, flags];
    f.extend_from_slice(&stream.to_be_bytes());
    f.extend_from_slice(payload);
    s.write_all(&f).await.expect("write a frame");
}

/// The next frame, or `None` when the server closed the connection.
async fn read_frame(s: &mut TcpStream) -> Option<Frame> {
    let mut h = [0u8; 9];
    s.read_exact(&mut h).await.ok()?;
    let len = (h[0] as usize) << 16 | (h[1] as usize) << 8 | h[2] as usize;
    let mut payload = vec![0u8; len];
    s.read_exact(&mut payload).await.ok()?;
    Some(Frame {
        kind: h[3],
        flags: h[4],
        stream: u32::from_be_bytes([h[5], h[6], h[7], h[8]]) & 0x7fff_ffff,
        payload,
    })
}

/// The connection preface and an empty SETTINGS frame; returns the server's SETTINGS (id, value)
/// pairs, after acknowledging them.
async fn handshake(s: &mut TcpStream) -> Vec<(u16, u32)> {
    s.write_all(PREFACE).await.expect("preface");
    write_frame(s, SETTINGS, 0, 0, &[]).await;
    loop {
        let f = read_frame(s).await.expect("the server's SETTINGS");
        if f.kind == SETTINGS && f.flags & ACK == 0 {
            write_frame(s, SETTINGS, ACK, 0, &[]).await;
            return f
                .payload
                .chunks(6)
                .map(|c| {
                    (
                        u16::from_be_bytes([c[0], c[1]]),
                        u32::from_be_bytes([c[2], c[3], c[4], c[5]]),
                    )
                })
                .collect();
        }
    }
}

/// HPACK: a literal header field without indexing, new name, no Huffman coding.
fn literal(block: &mut Vec<u8>, name: &str, value: &str) {
    block.push(0x00);
    block.push(name.len() as u8);
    block.extend_from_slice(name.as_bytes());
    block.push(value.len() as u8);
    block.extend_from_slice(value.as_bytes());
}

/// Open a `grpc.health.v1.Health/Watch` call on `stream` and send its request: a server-streaming
/// call that stays open (half-closed by the client, which still counts against the cap).
async fn open_watch(s: &mut TcpStream, stream: u32) {
    let mut block = Vec::new();
    literal(&mut block, ":method", "POST");
    literal(&mut block, ":scheme", "http");
    literal(&mut block, ":path", "/grpc.health.v1.Health/Watch");
    literal(&mut block, ":authority", "localhost");
    literal(&mut block, "content-type", "application/grpc");
    literal(&mut block, "te", "trailers");
    write_frame(s, HEADERS, END_HEADERS, stream, &block).await;
    // an empty HealthCheckRequest: not compressed, length 0
    write_frame(s, DATA, END_STREAM, stream, &[0, 0, 0, 0, 0]).await;
}

/// Issue 19, item 7: 2000 idle streams were held on few connections. With a cap of 2 streams per
/// connection the server advertises it and refuses a third open stream (REFUSED_STREAM), while
/// the first two are served.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_cap_per_connection_is_advertised_and_enforced() {
    let srv = start(service("streams-cap", |c| c.max_concurrent_streams = 2)).await;
    let mut s = TcpStream::connect(srv.addr).await.expect("connect");
    let settings = handshake(&mut s).await;
    assert!(
        settings.contains(&(SETTINGS_MAX_CONCURRENT_STREAMS, 2)),
        "SETTINGS {settings:?}"
    );
    for id in [1, 3, 5] {
        open_watch(&mut s, id).await;
    }
    let mut answered = Vec::new();
    let refused = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let f = read_frame(&mut s).await.expect("the connection stays open");
            match f.kind {
                HEADERS => answered.push(f.stream),
                RST_STREAM => {
                    let code = u32::from_be_bytes([
                        f.payload[0],
                        f.payload[1],
                        f.payload[2],
                        f.payload[3],
                    ]);
                    break (f.stream, code);
                }
                _ => {}
            }
            if answered.contains(&5) {
                panic!("a third concurrent stream was served: {answered:?}");
            }
        }
    })
    .await
    .expect("the third stream was refused");
    assert_eq!(refused, (5, REFUSED_STREAM));
    // the two streams within the cap are answered (the Watch call sends its headers first)
    let answers = tokio::time::timeout(Duration::from_secs(10), async {
        while !(answered.contains(&1) && answered.contains(&3)) {
            let f = read_frame(&mut s).await.expect("the connection stays open");
            if f.kind == HEADERS {
                answered.push(f.stream);
            }
            // (a second reset of stream 5 answers its DATA frame, sent after it was refused)
            assert!(
                f.kind != RST_STREAM || f.stream == 5,
                "stream {} within the cap was reset",
                f.stream
            );
        }
    })
    .await;
    assert!(answers.is_ok(), "streams 1 and 3 answered: {answered:?}");
    drop(s);
    srv.shut_down_within(Duration::from_secs(15)).await;
}

/// Issue 19, item 7: a dead peer held its connection indefinitely. With HTTP/2 keepalive the
/// server pings the connection and closes it when the ping is not acknowledged.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unanswered_keepalive_ping_closes_the_connection() {
    let srv = start(service("keepalive", |c| {
        c.http2_keepalive_interval = Some(Duration::from_millis(300));
        c.http2_keepalive_timeout = Duration::from_millis(300);
    }))
    .await;
    let mut s = TcpStream::connect(srv.addr).await.expect("connect");
    handshake(&mut s).await;
    let t = Instant::now();
    let (pinged, closed) = tokio::time::timeout(Duration::from_secs(10), async {
        let mut pinged = None;
        loop {
            match read_frame(&mut s).await {
                // a ping from the server: left unanswered, as by a peer that is gone
                Some(f) if f.kind == PING && f.flags & ACK == 0 => {
                    pinged.get_or_insert(t.elapsed());
                }
                Some(f) if f.kind == GOAWAY => {}
                Some(_) => {}
                None => break (pinged, t.elapsed()),
            }
        }
    })
    .await
    .expect("the server closed the connection");
    let pinged = pinged.expect("the server pinged the idle connection");
    println!("pinged after {pinged:?}, closed after {closed:?}");
    assert!(closed > pinged);
    drop(s);
    srv.shut_down_within(Duration::from_secs(15)).await;
}

/// Issue 19, item 7: a client that opens a TCP connection to a TLS server and never starts the
/// handshake is disconnected after the handshake timeout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_tls_handshake_is_closed() {
    let ck = rcgen::generate_simple_self_signed(vec!["localhost".into()]).expect("certificate");
    let tls = TlsConfig {
        cert_pem: ck.cert.pem().into_bytes(),
        key_pem: ck.signing_key.serialize_pem().into_bytes(),
    };
    let srv = start(service("tls-timeout", |c| {
        c.tls = Some(tls);
        c.tls_handshake_timeout = Duration::from_millis(300);
    }))
    .await;
    let mut s = TcpStream::connect(srv.addr).await.expect("connect");
    let t = Instant::now();
    let mut buf = [0u8; 64];
    let r = tokio::time::timeout(Duration::from_secs(10), s.read(&mut buf))
        .await
        .expect("the server closed the stalled connection");
    // closed (EOF) or reset, without a byte of TLS
    assert!(matches!(r, Ok(0) | Err(_)), "{r:?}");
    println!("closed after {:?}", t.elapsed());
    assert!(
        t.elapsed() >= Duration::from_millis(250),
        "{:?}",
        t.elapsed()
    );
    drop(s);
    srv.shut_down_within(Duration::from_secs(15)).await;
}

// ---------------------------------------------------------------------------------------------
// study delivery

/// A tracking study whose report is a few MiB of JSON: 600 s of the square, one unconstrained run.
fn big_study(id: &str) -> pb::StudyRequest {
    pb::StudyRequest {
        controller_id: id.to_string(),
        kind: Some(pb::study_request::Kind::Tracking(pb::TrackingStudy {
            solvers: vec![pb::Solver::UnconstrainedLs as i32],
            duration: Some(600.0),
            ..Default::default()
        })),
    }
}

fn small_study(id: &str) -> pb::StudyRequest {
    pb::StudyRequest {
        controller_id: id.to_string(),
        kind: Some(pb::study_request::Kind::Tracking(pb::TrackingStudy {
            solvers: vec![pb::Solver::UnconstrainedLs as i32],
            duration: Some(3.0),
            ..Default::default()
        })),
    }
}

fn status_of(e: ClientError) -> tonic::Status {
    match e {
        ClientError::Status(s) => s,
        other => panic!("expected a status, got {other}"),
    }
}

/// Wait (at most `bound`) until `f` holds.
async fn eventually(bound: Duration, what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < bound, "{what}: not within {bound:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Issue 19, item 7: an unread study report pinned its memory (~29 MiB each) for as long as the
/// client kept the stream. Now the report holds the study's slot until it is delivered; a client
/// that never reads loses it at the delivery deadline, which frees the slot and the memory.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unread_study_report_is_dropped_at_the_delivery_deadline() {
    const DELIVERY: Duration = Duration::from_secs(2);
    let svc = service("study-delivery", |c| {
        c.max_studies = 1;
        c.study_delivery_timeout = DELIVERY;
    });
    let studies = svc.studies();
    let srv = start(svc).await;
    let mut reader = Client::connect(&srv.url(), None).await.expect("connect");
    let id = reader
        .tune(quadrotor_request(pb::WeightPreset::InputDisturbance))
        .await
        .expect("tune")
        .controller_id;
    // A client that starts a study and never reads it, with the smallest HTTP/2 windows (64 KiB),
    // so that the report cannot all sit in its receive buffers.
    let channel = tonic::transport::Endpoint::from_shared(srv.url())
        .expect("url")
        .initial_stream_window_size(65_535)
        .initial_connection_window_size(65_535)
        .connect()
        .await
        .expect("channel");
    let mut idle = Client::from_channel(channel, None).expect("client");
    let mut unread = idle.study(big_study(&id)).await.expect("study accepted");
    // The study ends and its report waits for the client.
    eventually(
        Duration::from_secs(120),
        "the study's report is ready",
        || studies.undelivered_bytes() > 0,
    )
    .await;
    let pending = studies.undelivered_bytes();
    println!(
        "undelivered report: {:.1} MiB",
        pending as f64 / (1u64 << 20) as f64
    );
    assert!(
        pending > 1 << 20,
        "the report is {pending} bytes: too small to test"
    );
    // The undelivered report still holds the one study slot.
    assert_eq!(studies.running(), 1);
    let e = status_of(
        reader
            .study(small_study(&id))
            .await
            .expect_err("the slot is held until delivery"),
    );
    assert_eq!(e.code(), Code::ResourceExhausted, "{e}");
    // At the deadline the report is dropped: no bytes pending, the slot free.
    eventually(
        DELIVERY + Duration::from_secs(5),
        "the unread report is dropped",
        || studies.undelivered_bytes() == 0 && studies.running() == 0,
    )
    .await;
    // A client that reads gets its report (whole, though it went out in slices), and its slot is
    // freed once delivered.
    let report = reader
        .study_report(big_study(&id), |_| {})
        .await
        .expect("the freed slot serves the next study");
    assert_eq!(report.kind, "tracking");
    assert!(report.report_json.len() as u64 > pending / 2);
    let parsed: ltrmpc::study::TrackingReport =
        serde_json::from_str(&report.report_json).expect("the report JSON parses");
    assert_eq!(parsed.time.len(), 10_001, "600 s at Ts = 0.06 s");
    eventually(
        Duration::from_secs(5),
        "the delivered study frees its slot",
        || studies.running() == 0,
    )
    .await;
    // The client that did not read finds the stream reset, not the report.
    let end = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            match unread.message().await {
                Ok(Some(pb::StudyUpdate {
                    update: Some(pb::study_update::Update::Report(_)),
                })) => break Ok(()),
                Ok(Some(_)) => {}
                Ok(None) => break Ok(()),
                Err(s) => break Err(s),
            }
        }
    })
    .await
    .expect("the unread stream ends");
    let e = end.expect_err("the dropped report is not delivered late");
    println!(
        "the unread stream ended with {:?}: {}",
        e.code(),
        e.message()
    );
    srv.shut_down_within(Duration::from_secs(15)).await;
}
