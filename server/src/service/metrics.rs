//! Prometheus metrics of the service (`--metrics-addr`): steps by solver and status, step latency
//! per solver, open sessions, tunings and their duration, studies by kind and outcome, errors by
//! gRPC status code, store latency by operation; served as Prometheus text on `/metrics`.
//!
//! Every handle a step touches is registered up front ([`Metrics::new`]): a step costs two atomic
//! counter increments, one histogram observation (atomics) and one clock read, no allocation and
//! no lock. Without `--metrics-addr` the service holds no [`Metrics`] and a step checks one
//! `Option`. The open-session gauge is read from the session table at scrape time, so opening and
//! closing sessions costs nothing.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;

use ltrmpc::session::SolverKind;
use ltrmpc_proto::v1 as pb;
use prometheus::{
    Encoder, Histogram, HistogramOpts, HistogramVec, IntCounter, IntCounterVec, IntGauge, Opts,
    Registry, TextEncoder,
};
use tokio::net::TcpListener;
use tokio_stream::Stream;
use tonic::codegen::http;
use tonic::Status;

use super::sessions::Sessions;

/// The solvers, in label order (index by [`solver_index`]).
const SOLVERS: [&str; 5] = [
    "unconstrained_ls",
    "clarabel_qp",
    "osqp_qp",
    "unconstrained_clipped",
    "daqp_qp",
];

/// Step statuses, in label order: the three solve statuses and a refused step.
const STATUSES: [&str; 4] = ["optimal", "max_iterations", "fallback", "error"];

/// gRPC status codes 1..=16 by name (code 0, OK, is not an error).
const CODES: [&str; 16] = [
    "CANCELLED",
    "UNKNOWN",
    "INVALID_ARGUMENT",
    "DEADLINE_EXCEEDED",
    "NOT_FOUND",
    "ALREADY_EXISTS",
    "PERMISSION_DENIED",
    "RESOURCE_EXHAUSTED",
    "FAILED_PRECONDITION",
    "ABORTED",
    "OUT_OF_RANGE",
    "UNIMPLEMENTED",
    "INTERNAL",
    "UNAVAILABLE",
    "DATA_LOSS",
    "UNAUTHENTICATED",
];

/// Store operations, in label order.
const STORE_OPS: [&str; 2] = ["get", "put"];

/// A store operation timed by [`MetricsHandle::store`].
#[derive(Debug, Clone, Copy)]
pub(super) enum StoreOp {
    /// Reading a controller's stored request.
    Get = 0,
    /// Writing one.
    Put = 1,
}

fn solver_index(kind: SolverKind) -> usize {
    match kind {
        SolverKind::UnconstrainedLs => 0,
        SolverKind::ClarabelQp => 1,
        SolverKind::OsqpQp => 2,
        SolverKind::UnconstrainedClipped => 3,
        SolverKind::DaqpQp => 4,
    }
}

/// Step-latency buckets, seconds: 1 µs (an unconstrained step) to 1 s (a QP at its size limit).
const STEP_BUCKETS: [f64; 19] = [
    1e-6, 2e-6, 5e-6, 1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1,
    0.2, 0.5, 1.0,
];

/// Tuning-duration buckets, seconds.
const TUNING_BUCKETS: [f64; 12] = [
    1e-3, 3e-3, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 60.0, 120.0,
];

/// The registry and the pre-registered handles of one service.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    steps: [[IntCounter; STATUSES.len()]; SOLVERS.len()],
    step_seconds: [Histogram; SOLVERS.len()],
    sessions_open: IntGauge,
    sessions: Arc<Sessions>,
    tunings: [IntCounter; 2],
    tuning_seconds: Histogram,
    studies: IntCounterVec,
    errors: [IntCounter; CODES.len()],
    store_seconds: [Histogram; STORE_OPS.len()],
}

/// Build an array of `N` handles by index (the handles of a labelled family).
fn handles<T, const N: usize>(
    f: impl Fn(usize) -> prometheus::Result<T>,
) -> prometheus::Result<[T; N]> {
    let v = (0..N).map(f).collect::<prometheus::Result<Vec<T>>>()?;
    v.try_into()
        .map_err(|_| prometheus::Error::Msg("handle count".into()))
}

impl Metrics {
    /// A fresh registry with every family registered and every label set of a step created; the
    /// open-session gauge reads `sessions` at scrape time.
    pub(super) fn new(sessions: Arc<Sessions>) -> prometheus::Result<Self> {
        let registry = Registry::new();
        let steps_vec = IntCounterVec::new(
            Opts::new(
                "ltrmpc_steps_total",
                "Control steps answered, by solver and status",
            ),
            &["solver", "status"],
        )?;
        let step_vec = HistogramVec::new(
            HistogramOpts::new("ltrmpc_step_seconds", "Time to answer one step, by solver")
                .buckets(STEP_BUCKETS.to_vec()),
            &["solver"],
        )?;
        let sessions_open = IntGauge::new("ltrmpc_sessions_open", "Sessions open now")?;
        let tunings_vec = IntCounterVec::new(
            Opts::new(
                "ltrmpc_tunings_total",
                "Tunings run (not served from the cache), by outcome",
            ),
            &["outcome"],
        )?;
        let tuning_seconds = Histogram::with_opts(
            HistogramOpts::new("ltrmpc_tuning_seconds", "Duration of a tuning")
                .buckets(TUNING_BUCKETS.to_vec()),
        )?;
        let studies = IntCounterVec::new(
            Opts::new(
                "ltrmpc_studies_total",
                "Studies finished, by kind and outcome",
            ),
            &["kind", "outcome"],
        )?;
        let errors_vec = IntCounterVec::new(
            Opts::new(
                "ltrmpc_errors_total",
                "Calls answered with an error, by gRPC status code",
            ),
            &["code"],
        )?;
        let store_vec = HistogramVec::new(
            HistogramOpts::new(
                "ltrmpc_store_seconds",
                "Controller-store latency, by operation",
            )
            .buckets(prometheus::exponential_buckets(1e-5, 4.0, 10)?),
            &["operation"],
        )?;
        registry.register(Box::new(steps_vec.clone()))?;
        registry.register(Box::new(step_vec.clone()))?;
        registry.register(Box::new(sessions_open.clone()))?;
        registry.register(Box::new(tunings_vec.clone()))?;
        registry.register(Box::new(tuning_seconds.clone()))?;
        registry.register(Box::new(studies.clone()))?;
        registry.register(Box::new(errors_vec.clone()))?;
        registry.register(Box::new(store_vec.clone()))?;
        let steps = handles(|s| {
            handles(|st| steps_vec.get_metric_with_label_values(&[SOLVERS[s], STATUSES[st]]))
        })?;
        Ok(Self {
            steps,
            step_seconds: handles(|s| step_vec.get_metric_with_label_values(&[SOLVERS[s]]))?,
            sessions_open,
            sessions,
            tunings: handles(|i| tunings_vec.get_metric_with_label_values(&[["ok", "error"][i]]))?,
            tuning_seconds,
            studies,
            errors: handles(|c| errors_vec.get_metric_with_label_values(&[CODES[c]]))?,
            store_seconds: handles(|o| store_vec.get_metric_with_label_values(&[STORE_OPS[o]]))?,
            registry,
        })
    }

    /// The metrics as Prometheus text (exposition format 0.0.4).
    pub fn render(&self) -> Vec<u8> {
        self.sessions_open.set(self.sessions.len() as i64);
        let mut buf = Vec::new();
        if let Err(e) = TextEncoder::new().encode(&self.registry.gather(), &mut buf) {
            tracing::error!(error = %e, "metrics: encoding failed");
        }
        buf
    }

    /// Count an error answer of gRPC code `code` (0, OK, and unknown codes are not counted).
    fn error(&self, code: i32) {
        if let Some(c) = usize::try_from(code)
            .ok()
            .and_then(|c| c.checked_sub(1))
            .and_then(|c| self.errors.get(c))
        {
            c.inc();
        }
    }
}

/// The service's metrics, if enabled: cheap to clone, and a no-op when disabled.
#[derive(Debug, Clone, Default)]
pub(super) struct MetricsHandle(pub(super) Option<Arc<Metrics>>);

impl MetricsHandle {
    /// Run the step `f` of solver `kind`, counting its status and timing it.
    pub(super) fn step(
        &self,
        kind: SolverKind,
        f: impl FnOnce() -> Result<pb::StepResponse, Status>,
    ) -> Result<pb::StepResponse, Status> {
        let Some(m) = &self.0 else { return f() };
        let t = Instant::now();
        let r = f();
        let s = solver_index(kind);
        m.step_seconds[s].observe(t.elapsed().as_secs_f64());
        let status = match &r {
            Ok(resp) => match resp.info.as_ref().map(|i| i.status()) {
                Some(pb::SolveStatus::MaxIterations) => 1,
                Some(pb::SolveStatus::Fallback) => 2,
                _ => 0,
            },
            Err(_) => 3,
        };
        m.steps[s][status].inc();
        r
    }

    /// Run the tuning `f`, counting it by outcome and timing it.
    pub(super) fn tuning<T>(&self, f: impl FnOnce() -> Result<T, Status>) -> Result<T, Status> {
        let Some(m) = &self.0 else { return f() };
        let t = Instant::now();
        let r = f();
        m.tuning_seconds.observe(t.elapsed().as_secs_f64());
        m.tunings[usize::from(r.is_err())].inc();
        r
    }

    /// Run the store operation `f`, timing it.
    pub(super) fn store<T>(&self, op: StoreOp, f: impl FnOnce() -> T) -> T {
        let Some(m) = &self.0 else { return f() };
        let t = Instant::now();
        let r = f();
        m.store_seconds[op as usize].observe(t.elapsed().as_secs_f64());
        r
    }

    /// The update stream of a study of `kind`, counted by outcome when it ends: `ok` (a report),
    /// `error` (an error status) or `cancelled` (dropped before either).
    pub(super) fn study<S>(&self, kind: &'static str, inner: S) -> StudyCount<S> {
        StudyCount {
            inner,
            kind,
            metrics: self.0.clone(),
        }
    }
}

/// The update stream of a study, counted in `ltrmpc_studies_total` when it ends.
pub(super) struct StudyCount<S> {
    inner: S,
    kind: &'static str,
    metrics: Option<Arc<Metrics>>,
}

impl<S> StudyCount<S> {
    fn count(&mut self, outcome: &str) {
        if let Some(m) = self.metrics.take() {
            m.studies.with_label_values(&[self.kind, outcome]).inc();
        }
    }
}

impl<S> Stream for StudyCount<S>
where
    S: Stream<Item = Result<pb::StudyUpdate, Status>> + Unpin,
{
    type Item = S::Item;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let r = Pin::new(&mut self.inner).poll_next(cx);
        match &r {
            Poll::Ready(Some(Ok(pb::StudyUpdate {
                update: Some(pb::study_update::Update::Report(_)),
            }))) => self.count("ok"),
            Poll::Ready(Some(Err(_))) => self.count("error"),
            _ => {}
        }
        r
    }
}

impl<S> Drop for StudyCount<S> {
    fn drop(&mut self) {
        self.count("cancelled");
    }
}

/// A tower layer over all served services counting error answers by gRPC code, from the
/// `grpc-status` of trailers-only answers and of the trailers of streams.
#[derive(Debug, Clone, Default)]
pub(super) struct ErrorCountLayer(pub(super) MetricsHandle);

impl<S> tower_layer::Layer<S> for ErrorCountLayer {
    type Service = ErrorCount<S>;
    fn layer(&self, inner: S) -> ErrorCount<S> {
        ErrorCount {
            inner,
            metrics: self.0 .0.clone(),
        }
    }
}

/// The service of [`ErrorCountLayer`].
#[derive(Debug, Clone)]
pub(super) struct ErrorCount<S> {
    inner: S,
    metrics: Option<Arc<Metrics>>,
}

/// The gRPC code in `headers`, if any.
fn grpc_code(headers: &http::HeaderMap) -> Option<i32> {
    headers
        .get("grpc-status")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse().ok())
}

impl<S, ReqBody, ResBody> tonic::codegen::Service<http::Request<ReqBody>> for ErrorCount<S>
where
    S: tonic::codegen::Service<http::Request<ReqBody>, Response = http::Response<ResBody>>,
    S::Future: Unpin,
{
    type Response = http::Response<CountTrailers<ResBody>>;
    type Error = S::Error;
    type Future = CountFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<ReqBody>) -> Self::Future {
        CountFuture {
            inner: self.inner.call(req),
            metrics: self.metrics.clone(),
        }
    }
}

/// The response future of [`ErrorCount`] (no allocation: the inner future, `CodecStatus`'s, is
/// already boxed and so `Unpin`).
pub(super) struct CountFuture<F> {
    inner: F,
    metrics: Option<Arc<Metrics>>,
}

impl<F, B, E> Future for CountFuture<F>
where
    F: Future<Output = Result<http::Response<B>, E>> + Unpin,
{
    type Output = Result<http::Response<CountTrailers<B>>, E>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let resp = std::task::ready!(Pin::new(&mut self.inner).poll(cx))?;
        let metrics = match (self.metrics.take(), grpc_code(resp.headers())) {
            // Trailers-only: the status is in the headers, the body has none.
            (Some(m), Some(code)) => {
                m.error(code);
                None
            }
            (m, _) => m,
        };
        Poll::Ready(Ok(resp.map(|inner| CountTrailers { inner, metrics })))
    }
}

/// A response body whose trailers' `grpc-status` is counted by [`Metrics::error`].
#[derive(Debug)]
pub(super) struct CountTrailers<B> {
    inner: B,
    metrics: Option<Arc<Metrics>>,
}

impl<B: http_body::Body + Unpin> http_body::Body for CountTrailers<B> {
    type Data = B::Data;
    type Error = B::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<B::Data>, B::Error>>> {
        let polled = Pin::new(&mut self.inner).poll_frame(cx);
        if self.metrics.is_some() {
            if let Poll::Ready(Some(Ok(frame))) = &polled {
                if let Some(code) = frame.trailers_ref().and_then(grpc_code) {
                    if let Some(m) = self.metrics.take() {
                        m.error(code);
                    }
                }
            }
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// Serve `metrics` as Prometheus text on `GET /metrics` (HTTP/1.1) on `listener`, until the task
/// is dropped; any other path is 404.
pub async fn serve_metrics(listener: TcpListener, metrics: Arc<Metrics>) {
    use http_body_util::Full;
    use hyper::body::Bytes;
    loop {
        let (stream, _) = match listener.accept().await {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "metrics: accept failed");
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                continue;
            }
        };
        let metrics = Arc::clone(&metrics);
        tokio::spawn(async move {
            let svc =
                hyper::service::service_fn(move |req: http::Request<hyper::body::Incoming>| {
                    let metrics = Arc::clone(&metrics);
                    async move {
                        let resp = if req.uri().path() == "/metrics" {
                            http::Response::builder()
                                .header("content-type", "text/plain; version=0.0.4; charset=utf-8")
                                .body(Full::new(Bytes::from(metrics.render())))
                        } else {
                            http::Response::builder()
                                .status(http::StatusCode::NOT_FOUND)
                                .body(Full::new(Bytes::from_static(b"not found: try /metrics\n")))
                        };
                        resp.map_err(|e| e.to_string())
                    }
                });
            let io = hyper_util::rt::TokioIo::new(stream);
            if let Err(e) = hyper::server::conn::http1::Builder::new()
                .serve_connection(io, svc)
                .await
            {
                tracing::debug!(error = %e, "metrics: connection ended");
            }
        });
    }
}
