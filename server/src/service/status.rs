//! The gRPC status of a failure: of the store, a session or a tuning, and of a handler that
//! panicked (the server stays up); the store's effect on health (a failed write makes the service
//! `NOT_SERVING` until the store is reopened); and the layer that gives tonic's codec errors the
//! conventional codes.

use std::pin::Pin;
use std::sync::{Arc, Mutex, PoisonError, Weak};
use std::task::{Context, Poll};
use std::time::Duration;

use ltrmpc_proto::v1::ltr_mpc_server::SERVICE_NAME;
use tonic::codegen::http;
use tonic::{Code, Status};
use tonic_health::server::HealthReporter;
use tonic_health::ServingStatus;

use super::convert::echo;
use crate::store::{ControllerStore, StoreError};
use ltrmpc::session::SessionError;
use ltrmpc::tuning;

/// The status of a store failure: a corrupt record is `DATA_LOSS` naming its id, trouble with the
/// file or the database `UNAVAILABLE` (see [`StoreHealth::status`], which also starts recovery).
pub(super) fn store_status(e: StoreError) -> Status {
    match e {
        StoreError::Corrupt { id, reason } => {
            tracing::error!(controller_id = %id, %reason, "corrupt record in the controller store");
            Status::data_loss(format!(
                "controller_id {}: the stored record is corrupt ({reason}); it is not served",
                echo(&id)
            ))
        }
        StoreError::Encode { .. } => {
            tracing::error!(error = %e, "controller store failure");
            Status::internal(e.to_string())
        }
        StoreError::Io(_) | StoreError::Db(_) => {
            tracing::error!(error = %e, "controller store failure");
            Status::unavailable(format!(
                "{e}; the server is reopening the store, retry later"
            ))
        }
    }
}

pub(super) fn session_status(e: SessionError) -> Status {
    match e {
        SessionError::Invalid { .. } => Status::invalid_argument(e.to_string()),
        SessionError::Sequence { .. } => Status::failed_precondition(e.to_string()),
        SessionError::Unavailable(_) => Status::unimplemented(e.to_string()),
        SessionError::Numerical(_) => Status::failed_precondition(e.to_string()),
    }
}

pub(super) fn tuning_status(e: tuning::TuningError) -> Status {
    if let tuning::TuningError::Expired(_) = e {
        Status::deadline_exceeded(format!(
            "{e} (the server's tune timeout; the tuning was abandoned)"
        ))
    } else if e.is_invalid_argument() {
        Status::invalid_argument(e.to_string())
    } else {
        Status::failed_precondition(e.to_string())
    }
}

/// Run `f` on the blocking pool, turning a panic into `INTERNAL` (the server stays up).
pub(super) async fn blocking<T, F>(f: F) -> Result<T, Status>
where
    T: Send + 'static,
    F: FnOnce() -> Result<T, Status> + Send + 'static,
{
    match tokio::task::spawn_blocking(f).await {
        Ok(r) => r,
        Err(e) => {
            tracing::error!(error = %e, "handler panicked");
            Err(Status::internal(
                "internal error while handling the request",
            ))
        }
    }
}

/// Run `f` in place, turning a panic into `INTERNAL`.
pub(super) fn guarded<T>(f: impl FnOnce() -> Result<T, Status>) -> Result<T, Status> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => {
            tracing::error!("step panicked");
            Err(Status::internal("internal error while handling the step"))
        }
    }
}

// -------------------------------------------------------------------------------------------------
// the store and health

/// First wait before reopening the store after a failure; doubled after each failed reopen.
const REOPEN_FIRST: Duration = Duration::from_millis(100);
/// Longest wait between two reopen attempts.
const REOPEN_MAX: Duration = Duration::from_secs(10);

#[derive(Debug, Default)]
struct Recovery {
    /// The reporter of the health service (none when the service runs without `serve_service`).
    reporter: Option<HealthReporter>,
    /// The last failure while the store is being reopened (`None`: the store is healthy).
    failure: Option<String>,
    /// Failures seen so far: a reopen that raced a newer failure does not report recovery.
    failures: u64,
}

/// The store's health: after a failed write (or read) of the database the `ltrmpc.v1.LtrMpc`
/// service is `NOT_SERVING`, `Tune` answers `UNAVAILABLE`, and a task reopens the store with
/// back-off until the reopened file takes a write; then the service is `SERVING` again.
#[derive(Debug)]
pub(super) struct StoreHealth {
    store: Arc<dyn ControllerStore>,
    state: Mutex<Recovery>,
}

impl StoreHealth {
    /// The health of `store` (healthy, no reporter yet).
    pub(super) fn new(store: Arc<dyn ControllerStore>) -> Arc<Self> {
        Arc::new(Self {
            store,
            state: Mutex::default(),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Recovery> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Report the service's health to `reporter` from now on.
    pub(super) fn attach(&self, reporter: HealthReporter) {
        self.lock().reporter = Some(reporter);
    }

    /// `UNAVAILABLE` while the store is being reopened after a failure (a `Tune` would not be
    /// stored).
    pub(super) fn writable(&self) -> Result<(), Status> {
        match &self.lock().failure {
            None => Ok(()),
            Some(reason) => Err(Status::unavailable(format!(
                "the controller store failed ({reason}) and is being reopened; retry later"
            ))),
        }
    }

    /// The status of a store failure. A database or file failure also makes the service
    /// `NOT_SERVING` (before this returns) and starts the recovery task if it is not running.
    pub(super) async fn status(self: &Arc<Self>, e: StoreError) -> Status {
        if !matches!(e, StoreError::Io(_) | StoreError::Db(_)) {
            return store_status(e);
        }
        let (reporter, start) = {
            let mut s = self.lock();
            let start = s.failure.is_none();
            s.failure = Some(e.to_string());
            s.failures += 1;
            (s.reporter.clone(), start)
        };
        if let Some(r) = &reporter {
            r.set_service_status(SERVICE_NAME, ServingStatus::NotServing)
                .await;
        }
        if start {
            tracing::warn!("controller store failed: health NOT_SERVING while it is reopened");
            tokio::spawn(recover(Arc::downgrade(self)));
        }
        store_status(e)
    }
}

/// Reopen the store until it takes a write, then report `SERVING`; ends early when the service is
/// gone.
async fn recover(health: Weak<StoreHealth>) {
    let mut wait = REOPEN_FIRST;
    loop {
        tokio::time::sleep(wait).await;
        let Some(h) = health.upgrade() else { return };
        let seen = h.lock().failures;
        let store = Arc::clone(&h.store);
        let result = tokio::task::spawn_blocking(move || store.reopen())
            .await
            .unwrap_or_else(|e| Err(StoreError::Db(format!("reopen panicked: {e}"))));
        match result {
            Ok(()) => {
                let reporter = {
                    let mut s = h.lock();
                    if s.failures != seen {
                        // Failed again while reopening: try once more.
                        None
                    } else {
                        s.failure = None;
                        Some(s.reporter.clone())
                    }
                };
                if let Some(reporter) = reporter {
                    if let Some(r) = reporter {
                        r.set_service_status(SERVICE_NAME, ServingStatus::Serving)
                            .await;
                    }
                    tracing::info!("controller store reopened: health SERVING");
                    return;
                }
                wait = REOPEN_FIRST;
            }
            Err(e) => {
                tracing::warn!(error = %e, retry_in = ?wait, "reopening the controller store failed");
                h.lock().failure = Some(e.to_string());
                wait = (wait * 2).min(REOPEN_MAX);
            }
        }
    }
}

// -------------------------------------------------------------------------------------------------
// the codes of tonic's codec errors

/// Messages of tonic's (and prost's) errors for request bytes that are not a message: the request
/// is malformed, not the server.
const DECODE_ERRORS: [&str; 3] = [
    "failed to decode Protobuf message",
    "Unexpected EOF decoding stream",
    "Missing request message",
];

/// The conventional code of a status tonic's codec gives: a message over the size limit is
/// `RESOURCE_EXHAUSTED` (tonic says `OUT_OF_RANGE`, which the service itself never answers), bytes
/// that are not a message `INVALID_ARGUMENT` (tonic says `INTERNAL`, the code of a caught panic,
/// which stays `INTERNAL`). `None`: keep the code.
fn conventional(code: Code, message: &str) -> Option<Code> {
    match code {
        Code::OutOfRange => Some(Code::ResourceExhausted),
        Code::Internal if DECODE_ERRORS.iter().any(|p| message.starts_with(p)) => {
            Some(Code::InvalidArgument)
        }
        _ => None,
    }
}

/// Rewrite the `grpc-status` in `headers` (response headers of a trailers-only answer, or
/// trailers) by [`conventional`].
fn remap(headers: &mut http::HeaderMap) {
    let code = headers
        .get("grpc-status")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<i32>().ok())
        .map(Code::from);
    if !matches!(code, Some(Code::OutOfRange | Code::Internal)) {
        return;
    }
    let Some(status) = Status::from_header_map(headers) else {
        return;
    };
    if let Some(code) = conventional(status.code(), status.message()) {
        headers.insert("grpc-status", http::HeaderValue::from(code as i32));
    }
}

/// A tower layer over all served services that gives tonic's codec errors their conventional
/// codes (see [`conventional`]), in trailers-only answers and in the trailers of streams.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CodecStatusLayer;

impl<S> tower_layer::Layer<S> for CodecStatusLayer {
    type Service = CodecStatus<S>;
    fn layer(&self, inner: S) -> CodecStatus<S> {
        CodecStatus(inner)
    }
}

/// The service of [`CodecStatusLayer`].
#[derive(Debug, Clone)]
pub(super) struct CodecStatus<S>(S);

type BoxFuture<T> = Pin<Box<dyn std::future::Future<Output = T> + Send>>;

impl<S, ReqBody, ResBody> tonic::codegen::Service<http::Request<ReqBody>> for CodecStatus<S>
where
    S: tonic::codegen::Service<http::Request<ReqBody>, Response = http::Response<ResBody>>,
    S::Future: Send + 'static,
{
    type Response = http::Response<MapTrailers<ResBody>>;
    type Error = S::Error;
    type Future = BoxFuture<Result<Self::Response, S::Error>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.0.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<ReqBody>) -> Self::Future {
        let fut = self.0.call(req);
        Box::pin(async move {
            let mut resp = fut.await?;
            remap(resp.headers_mut());
            Ok(resp.map(MapTrailers))
        })
    }
}

/// A response body whose trailers are rewritten by [`remap`].
#[derive(Debug)]
pub(super) struct MapTrailers<B>(B);

impl<B: http_body::Body + Unpin> http_body::Body for MapTrailers<B> {
    type Data = B::Data;
    type Error = B::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<B::Data>, B::Error>>> {
        let mut polled = Pin::new(&mut self.0).poll_frame(cx);
        if let Poll::Ready(Some(Ok(frame))) = &mut polled {
            if let Some(t) = frame.trailers_mut() {
                remap(t);
            }
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.0.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.0.size_hint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(code: Code, message: &str) -> http::HeaderMap {
        let mut h = http::HeaderMap::new();
        Status::new(code, message)
            .add_header(&mut h)
            .expect("status headers");
        h
    }

    #[test]
    fn codec_errors_get_the_conventional_codes_and_a_panic_stays_internal() {
        let cases = [
            (
                Code::OutOfRange,
                "Error, decoded message length too large: found 9 bytes, the limit is: 4 bytes",
                Code::ResourceExhausted,
            ),
            (
                Code::Internal,
                "failed to decode Protobuf message: invalid varint",
                Code::InvalidArgument,
            ),
            (
                Code::Internal,
                "Unexpected EOF decoding stream.",
                Code::InvalidArgument,
            ),
            (
                Code::Internal,
                "internal error while handling the request",
                Code::Internal,
            ),
            (
                Code::Internal,
                "protocol error: received message with compressed-flag but no grpc-encoding was \
                 specified",
                Code::Internal,
            ),
            (
                Code::NotFound,
                "session_id x: no such session",
                Code::NotFound,
            ),
        ];
        for (code, message, want) in cases {
            let mut h = headers(code, message);
            remap(&mut h);
            let got = Status::from_header_map(&h).expect("a status");
            assert_eq!(got.code(), want, "{code:?} {message}");
            assert_eq!(got.message(), message);
        }
    }

    #[test]
    fn echoed_values_are_cut_to_a_short_prefix() {
        use super::super::convert::{echo, ECHO_MAX_CHARS};
        assert_eq!(echo("abc"), "abc");
        let exact = "x".repeat(ECHO_MAX_CHARS);
        assert_eq!(echo(&exact), exact);
        let long = "ü".repeat(1 << 20);
        let cut = echo(&long);
        assert_eq!(cut.chars().count(), ECHO_MAX_CHARS + 1);
        assert!(cut.ends_with('…') && cut.starts_with("üü"));
    }

    /// A write failure of the store: health `NOT_SERVING` (set before the failing `Tune`
    /// answers) and `Tune` `UNAVAILABLE`; once the disk works again the store is reopened, health
    /// is `SERVING` and `Tune` works. The failure is injected in redb's file backend
    /// (`Store::fail_writes`), so redb's own latching of a failed write is what is recovered from.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_failed_store_write_is_not_serving_until_the_store_is_reopened() {
        use tonic_health::pb::health_check_response::ServingStatus as Pb;
        use tonic_health::pb::health_client::HealthClient;
        use tonic_health::pb::HealthCheckRequest;

        use super::super::{bind, serve_service, LtrMpcService, ServerConfig};

        let dir = tempfile::tempdir().expect("temp dir");
        let service = LtrMpcService::new(ServerConfig {
            data_dir: dir.path().to_path_buf(),
            ..ServerConfig::default()
        })
        .expect("service");
        let store = Arc::clone(&service.store);
        let (listener, addr) = bind("127.0.0.1:0".parse().expect("address"))
            .await
            .expect("bind");
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(serve_service(service, listener, async {
            let _ = stopped.await;
        }));
        let url = format!("http://{addr}");
        let mut client = ltrmpc_client::Client::connect(&url, None)
            .await
            .expect("connect");
        let channel = tonic::transport::Endpoint::from_shared(url)
            .expect("url")
            .connect()
            .await
            .expect("channel");
        let mut health = HealthClient::new(channel);
        let ask = || HealthCheckRequest {
            service: SERVICE_NAME.to_string(),
        };
        let mut watch = health.watch(ask()).await.expect("watch").into_inner();
        let first = watch.message().await.expect("watch").expect("a status");
        assert_eq!(first.status(), Pb::Serving);

        let request = |rho: f64| {
            let mut r = ltrmpc_client::load::quadrotor_example().expect("the example");
            if let Some(s) = r.spec.as_mut() {
                s.rho = rho;
            }
            r
        };
        store.fail_writes(true);
        let e = client.tune(request(0.001)).await;
        let Err(ltrmpc_client::ClientError::Status(s)) = &e else {
            panic!("a status: {e:?}")
        };
        assert_eq!(s.code(), Code::Unavailable, "{}", s.message());
        assert!(
            s.message().contains("controller store") && s.message().contains("injected"),
            "{}",
            s.message()
        );
        let now = health.check(ask()).await.expect("check").into_inner();
        assert_eq!(now.status(), Pb::NotServing);

        // Recovery: the disk works again; the next reopen succeeds and health says so. The
        // timeout only keeps a broken recovery from hanging the test (reopens back off to 10 s).
        store.fail_writes(false);
        tokio::time::timeout(Duration::from_secs(120), async {
            loop {
                let m = watch.message().await.expect("watch").expect("a status");
                if m.status() == Pb::Serving {
                    break;
                }
            }
        })
        .await
        .expect("health SERVING again after the store is reopened");
        let tuned = client
            .tune(request(0.001))
            .await
            .expect("Tune after recovery");
        client
            .get_controller(&tuned.controller_id)
            .await
            .expect("stored and served");
        assert!(store.get(&tuned.controller_id).expect("read").is_some());
        // A graceful stop waits for open calls: end the watch (and the connections) first.
        drop((watch, health, client));
        let _ = stop.send(());
        server.await.expect("server task").expect("server");
    }

    #[test]
    fn the_trailers_of_a_stream_are_remapped() {
        /// One data frame, then trailers with an `OUT_OF_RANGE` status.
        struct Stream(u8);
        impl http_body::Body for Stream {
            type Data = tonic::codegen::Bytes;
            type Error = std::convert::Infallible;
            fn poll_frame(
                mut self: Pin<&mut Self>,
                _: &mut Context<'_>,
            ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
                self.0 += 1;
                Poll::Ready(match self.0 {
                    1 => Some(Ok(http_body::Frame::data(
                        tonic::codegen::Bytes::from_static(b"x"),
                    ))),
                    2 => Some(Ok(http_body::Frame::trailers(headers(
                        Code::OutOfRange,
                        "Error, decoded message length too large",
                    )))),
                    _ => None,
                })
            }
        }
        let mut body = MapTrailers(Stream(0));
        let waker = std::task::Waker::noop();
        let mut cx = Context::from_waker(waker);
        let mut poll = || match http_body::Body::poll_frame(Pin::new(&mut body), &mut cx) {
            Poll::Ready(Some(Ok(f))) => f,
            other => panic!("a frame: {:?}", other.is_ready()),
        };
        assert!(poll().is_data());
        let trailers = poll().into_trailers().expect("trailers");
        let status = Status::from_header_map(&trailers).expect("status");
        assert_eq!(status.code(), Code::ResourceExhausted);
    }
}
