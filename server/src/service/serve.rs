//! Serving: binding the listener, and the serve loop of the ltrmpc service with the health and
//! reflection services, the bearer-token interceptor, TLS and the session-expiry task.
//!
//! The transport limits are tonic's own settings (HTTP/2 keepalive, streams per connection, TLS
//! handshake timeout, connection age). Two pieces are written here because tonic has no setting
//! for them: the accept loop backs off when accepting fails for lack of file descriptors or memory
//! (tonic's loop retries at once, spinning a core), and after the shutdown grace the connections
//! still open are closed (tonic's graceful shutdown waits for every stream to end, which an idle
//! `Control` stream never does).

use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::task::{ready, Context, Poll};
use std::time::Duration;

use ltrmpc_proto::v1::ltr_mpc_server::LtrMpcServer;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream, UnixListener, UnixStream};
use tokio_stream::wrappers::{TcpListenerStream, UnixListenerStream};
use tokio_stream::{Stream, StreamExt};
use tonic::transport::server::Connected;

use super::auth::Auth;
use super::config::ServerConfig;
use super::error::ServeError;
use super::status::CodecStatusLayer;
use super::study::DeliveryService;
use super::LtrMpcService;

/// Bind `addr` (port 0 picks a free port) and return the listener and the address it got.
pub async fn bind(addr: SocketAddr) -> Result<(TcpListener, SocketAddr), ServeError> {
    let listener = TcpListener::bind(addr).await?;
    let local = listener.local_addr()?;
    Ok((listener, local))
}

/// Where the server listens: a TCP address, or a Unix domain socket path (`unix:PATH`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ListenAddr {
    /// A TCP address (port 0 picks a free port).
    Tcp(SocketAddr),
    /// A Unix domain socket at this path.
    Unix(std::path::PathBuf),
}

impl std::str::FromStr for ListenAddr {
    type Err = String;

    /// `unix:PATH` or `HOST:PORT`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Some(path) = s.strip_prefix("unix:") {
            if path.is_empty() {
                return Err("unix: needs a socket path, e.g. unix:/run/ltrmpc.sock".into());
            }
            return Ok(Self::Unix(path.into()));
        }
        s.parse()
            .map(Self::Tcp)
            .map_err(|e| format!("{s:?} is neither HOST:PORT nor unix:PATH ({e})"))
    }
}

/// Bind a Unix domain socket at `path`. A socket file left by a server that is gone (nothing
/// accepts on it) is removed first; a socket in use, or any other file there, is an error.
pub async fn bind_unix(path: &std::path::Path) -> Result<UnixListener, ServeError> {
    use std::os::unix::fs::FileTypeExt;
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        if !meta.file_type().is_socket() {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a socket", path.display()),
            )
            .into());
        }
        if UnixStream::connect(path).await.is_ok() {
            return Err(io::Error::new(
                io::ErrorKind::AddrInUse,
                format!("another server accepts on {}", path.display()),
            )
            .into());
        }
        std::fs::remove_file(path)?;
    }
    Ok(UnixListener::bind(path)?)
}

/// Serve the ltrmpc, health and reflection services on `listener` until `shutdown` resolves;
/// in-flight calls get the configured shutdown grace to finish, then the connections still open
/// are closed, and the store is closed (flushed) after.
pub async fn serve_with_shutdown<F>(
    config: ServerConfig,
    listener: TcpListener,
    shutdown: F,
) -> Result<(), ServeError>
where
    F: std::future::Future<Output = ()> + Send,
{
    let service = LtrMpcService::new(config)?;
    serve_service(service, listener, shutdown).await
}

/// How long the serve loop waits for the connections to close once they were told to, after the
/// shutdown grace (they close at their next poll; this only bounds a connection task that is not
/// being polled).
const CLOSE_WAIT: Duration = Duration::from_secs(2);

/// As [`serve_with_shutdown`] with a service already built (its store already open).
pub async fn serve_service<F>(
    service: LtrMpcService,
    listener: TcpListener,
    shutdown: F,
) -> Result<(), ServeError>
where
    F: std::future::Future<Output = ()> + Send,
{
    serve_connections(service, shutdown, move |close_rx| {
        AcceptBackoff::new(TcpListenerStream::new(listener)).map(move |conn| {
            conn.map(|s| {
                // Control loops send small messages: no Nagle delay.
                let _ = s.set_nodelay(true);
                Conn::new(s, close_rx.clone())
            })
        })
    })
    .await
}

/// As [`serve_service`] on a Unix domain socket (co-located control loops: no TCP stack).
pub async fn serve_service_unix<F>(
    service: LtrMpcService,
    listener: UnixListener,
    shutdown: F,
) -> Result<(), ServeError>
where
    F: std::future::Future<Output = ()> + Send,
{
    serve_connections(service, shutdown, move |close_rx| {
        AcceptBackoff::new(UnixListenerStream::new(listener))
            .map(move |conn| conn.map(|s| Conn::new(s, close_rx.clone())))
    })
    .await
}

/// The serve loop over the connections `incoming` makes from the close signal.
async fn serve_connections<F, M, S, T>(
    service: LtrMpcService,
    shutdown: F,
    incoming: M,
) -> Result<(), ServeError>
where
    F: std::future::Future<Output = ()> + Send,
    M: FnOnce(tokio::sync::watch::Receiver<bool>) -> S,
    S: Stream<Item = io::Result<Conn<T>>> + Send + 'static,
    T: AsyncRead + AsyncWrite + Send + Unpin + 'static,
    Conn<T>: Connected,
    <Conn<T> as Connected>::ConnectInfo: Clone + Send + Sync + 'static,
{
    let config = service.config.clone();
    let error_count = super::metrics::ErrorCountLayer(service.metrics.clone());
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    service.attach_health(health_reporter.clone());
    health_reporter
        .set_serving::<LtrMpcServer<LtrMpcService>>()
        .await;
    // Reflection in both protocol versions: v1, and v1alpha for the clients that speak only it
    // (Python's grpcio-reflection, older grpcurl, Evans and Postman builds).
    let reflection_builder = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(ltrmpc_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection = reflection_builder().build_v1()?;
    let reflection_v1alpha = reflection_builder().build_v1alpha()?;
    let auth = Auth::new(config.token.as_deref())?;
    let max_msg = config.limits.max_message_bytes;
    let idle = config.session_idle;
    let sessions = service.sessions();
    let expiry = tokio::spawn(async move {
        let period = (idle / 4).clamp(Duration::from_millis(50), Duration::from_secs(5));
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            let n = sessions.expire(idle);
            if n > 0 {
                tracing::info!(expired = n, "closed idle sessions");
            }
        }
    });
    let svc = LtrMpcServer::new(service)
        .max_decoding_message_size(max_msg)
        .max_encoding_message_size(
            max_msg
                .max(16 << 20)
                .max(config.limits.max_report_bytes.saturating_add(1 << 20)),
        );
    let mut builder = tonic::transport::Server::builder()
        .http2_keepalive_interval(config.http2_keepalive_interval)
        .http2_keepalive_timeout(Some(config.http2_keepalive_timeout))
        .max_concurrent_streams(config.max_concurrent_streams);
    if let Some(age) = config.max_connection_age {
        builder = builder.max_connection_age(age);
    }
    // tonic's codec errors with their conventional codes (RESOURCE_EXHAUSTED, INVALID_ARGUMENT).
    // Errors counted by code (outermost: the codes after `CodecStatusLayer`'s remapping).
    let mut builder = builder.layer(error_count).layer(CodecStatusLayer);
    if let Some(tls) = &config.tls {
        let err = |reason: String| ServeError::Tls {
            what: "certificate and key",
            path: "(configured)".into(),
            reason,
        };
        let cfg = tls
            .server_config()
            .map_err(err)?
            .timeout(config.tls_handshake_timeout);
        builder = builder.tls_config(cfg).map_err(|e| err(e.to_string()))?;
    }
    // Set after the shutdown grace: every connection still open fails its next read or write.
    let (close_tx, close_rx) = tokio::sync::watch::channel(false);
    let incoming = incoming(close_rx);
    let (signalled_tx, signalled_rx) = tokio::sync::oneshot::channel::<()>();
    let signal = async move {
        shutdown.await;
        tracing::info!(
            grace_s = config.shutdown_grace.as_secs_f64(),
            "shutting down: no new connections; calls in flight may finish within the grace"
        );
        let _ = signalled_tx.send(());
    };
    let serve = builder
        .add_service(health_service)
        .add_service(tonic::service::interceptor::InterceptedService::new(
            reflection,
            auth.clone(),
        ))
        .add_service(tonic::service::interceptor::InterceptedService::new(
            reflection_v1alpha,
            auth.clone(),
        ))
        .add_service(tonic::service::interceptor::InterceptedService::new(
            DeliveryService::new(svc),
            auth,
        ))
        .serve_with_incoming_shutdown(incoming, signal);
    let mut serve = std::pin::pin!(serve);
    let grace_over = async {
        match signalled_rx.await {
            Ok(()) => tokio::time::sleep(config.shutdown_grace).await,
            // The serve loop ended without a signal.
            Err(_) => std::future::pending().await,
        }
    };
    let result = tokio::select! {
        r = &mut serve => r,
        () = grace_over => {
            tracing::warn!("shutdown grace over: closing the connections still open");
            let _ = close_tx.send(true);
            match tokio::time::timeout(CLOSE_WAIT, &mut serve).await {
                Ok(r) => r,
                Err(_) => {
                    tracing::warn!("connections did not close in time; returning anyway");
                    Ok(())
                }
            }
        }
    };
    expiry.abort();
    result?;
    Ok(())
}

/// Least and largest pause of the accept loop after a failed accept.
const BACKOFF_MIN: Duration = Duration::from_millis(5);
const BACKOFF_MAX: Duration = Duration::from_secs(1);

/// Accept errors that concern one connection (the next accept may succeed at once); any other
/// (out of file descriptors, out of memory or buffers) is a condition of the process or system
/// that retrying at once does not cure.
fn is_connection_error(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::Interrupted
            | io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
    )
}

/// The listener's connections, with back-off: after a failed accept that is not about one
/// connection (EMFILE, ENFILE, ENOBUFS, ENOMEM ...) the stream waits 5 ms, doubling up to 1 s while
/// accepts keep failing, before it polls the listener again; an accepted connection resets the
/// pause. Errors are logged, never passed on (tonic's loop would retry them at once).
pub(crate) struct AcceptBackoff<S> {
    inner: S,
    pause: Pin<Box<tokio::time::Sleep>>,
    paused: bool,
    next_pause: Duration,
}

impl<S> AcceptBackoff<S> {
    /// Back-off around the accept stream `inner`.
    pub(crate) fn new(inner: S) -> Self {
        Self {
            inner,
            pause: Box::pin(tokio::time::sleep(Duration::ZERO)),
            paused: false,
            next_pause: BACKOFF_MIN,
        }
    }
}

impl<S, T> Stream for AcceptBackoff<S>
where
    S: Stream<Item = io::Result<T>> + Unpin,
{
    type Item = io::Result<T>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        loop {
            if self.paused {
                ready!(self.pause.as_mut().poll(cx));
                self.paused = false;
            }
            match ready!(Pin::new(&mut self.inner).poll_next(cx)) {
                None => return Poll::Ready(None),
                Some(Ok(conn)) => {
                    self.next_pause = BACKOFF_MIN;
                    return Poll::Ready(Some(Ok(conn)));
                }
                Some(Err(e)) if is_connection_error(&e) => {
                    tracing::debug!(error = %e, "accept: connection failed");
                }
                Some(Err(e)) => {
                    let pause = self.next_pause;
                    tracing::warn!(
                        error = %e,
                        pause_ms = pause.as_millis() as u64,
                        "accept failed (out of file descriptors or memory?): pausing the accept loop"
                    );
                    self.next_pause = (pause * 2).min(BACKOFF_MAX);
                    let until = tokio::time::Instant::now() + pause;
                    self.pause.as_mut().reset(until);
                    self.paused = true;
                }
            }
        }
    }
}

/// An accepted connection that fails its reads and writes once the server closes the connections
/// still open after the shutdown grace: hyper then ends the connection and drops its calls.
pub(crate) struct Conn<T> {
    io: T,
    closing: Pin<Box<dyn Future<Output = ()> + Send>>,
    closed: bool,
}

impl<T> Conn<T> {
    /// `io`, closed when `close` turns true (or its sender is gone).
    pub(crate) fn new(io: T, mut close: tokio::sync::watch::Receiver<bool>) -> Self {
        Self {
            io,
            closing: Box::pin(async move {
                let _ = close.wait_for(|c| *c).await;
            }),
            closed: false,
        }
    }

    /// True once the connection is to be closed (registers for the wake-up otherwise).
    fn poll_closed(&mut self, cx: &mut Context<'_>) -> bool {
        if !self.closed && self.closing.as_mut().poll(cx).is_ready() {
            self.closed = true;
        }
        self.closed
    }
}

fn closed_error() -> io::Error {
    io::Error::new(
        io::ErrorKind::ConnectionAborted,
        "the server is shutting down: connection closed after the shutdown grace",
    )
}

impl<T: AsyncRead + Unpin> AsyncRead for Conn<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        if self.poll_closed(cx) {
            return Poll::Ready(Err(closed_error()));
        }
        Pin::new(&mut self.io).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Conn<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        if self.poll_closed(cx) {
            return Poll::Ready(Err(closed_error()));
        }
        Pin::new(&mut self.io).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        if self.poll_closed(cx) {
            return Poll::Ready(Err(closed_error()));
        }
        Pin::new(&mut self.io).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        if self.poll_closed(cx) {
            return Poll::Ready(Err(closed_error()));
        }
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

impl Connected for Conn<TcpStream> {
    type ConnectInfo = <TcpStream as Connected>::ConnectInfo;

    fn connect_info(&self) -> Self::ConnectInfo {
        self.io.connect_info()
    }
}

impl Connected for Conn<UnixStream> {
    type ConnectInfo = <UnixStream as Connected>::ConnectInfo;

    fn connect_info(&self) -> Self::ConnectInfo {
        self.io.connect_info()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    use std::time::Instant;

    /// An accept stream that fails with `err` `failures` times, then yields `Ok(k)`, counting polls.
    struct Failing {
        polls: Arc<AtomicUsize>,
        failures: usize,
        err: fn() -> io::Error,
    }

    impl Stream for Failing {
        type Item = io::Result<usize>;
        fn poll_next(mut self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<Option<Self::Item>> {
            let k = self.polls.fetch_add(1, Ordering::SeqCst);
            if self.failures > 0 {
                self.failures -= 1;
                Poll::Ready(Some(Err((self.err)())))
            } else {
                Poll::Ready(Some(Ok(k)))
            }
        }
    }

    fn emfile() -> io::Error {
        io::Error::from_raw_os_error(24) // EMFILE: too many open files
    }

    #[tokio::test]
    async fn accept_errors_back_off_instead_of_spinning() {
        // Accept fails with EMFILE for good: over 400 ms the listener is polled only at the
        // back-off's pace (5, 10, 20, 40, 80, 160 ms ...), where a loop retrying at once would poll
        // it millions of times.
        let polls = Arc::new(AtomicUsize::new(0));
        let mut s = AcceptBackoff::new(Failing {
            polls: Arc::clone(&polls),
            failures: usize::MAX,
            err: emfile,
        });
        let t = Instant::now();
        let r = tokio::time::timeout(Duration::from_millis(400), s.next()).await;
        assert!(r.is_err(), "the stream never yields the errors");
        let n = polls.load(Ordering::SeqCst);
        println!("{n} accepts in {:?}", t.elapsed());
        // 5 + 10 + 20 + 40 + 80 + 160 = 315 ms: seven polls by 400 ms (one more on a slow timer).
        assert!(
            (5..=8).contains(&n),
            "{n} polls of a failing listener in 400 ms"
        );
    }

    #[tokio::test]
    async fn a_connection_after_failures_is_yielded_and_resets_the_pause() {
        let polls = Arc::new(AtomicUsize::new(0));
        let mut s = AcceptBackoff::new(Failing {
            polls: Arc::clone(&polls),
            failures: 3,
            err: emfile,
        });
        // three failures: pauses of 5, 10 and 20 ms, then the connection
        let t = Instant::now();
        let k = s.next().await.expect("an item").expect("a connection");
        assert_eq!(k, 3);
        assert!(
            t.elapsed() >= Duration::from_millis(35),
            "{:?}",
            t.elapsed()
        );
        assert_eq!(
            s.next_pause, BACKOFF_MIN,
            "an accepted connection resets the pause"
        );
        // errors about one connection are skipped without a pause
        let mut s = AcceptBackoff::new(Failing {
            polls: Arc::clone(&polls),
            failures: 1000,
            err: || io::Error::from(io::ErrorKind::ConnectionAborted),
        });
        let t = Instant::now();
        s.next().await.expect("an item").expect("a connection");
        assert!(
            t.elapsed() < Duration::from_millis(500),
            "{:?}",
            t.elapsed()
        );
    }

    #[tokio::test]
    async fn a_closed_connection_fails_its_reads_and_writes() {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let (a, mut b) = tokio::io::duplex(64);
        let (tx, rx) = tokio::sync::watch::channel(false);
        let mut conn = Conn::new(a, rx);
        b.write_all(b"hi").await.expect("write");
        let mut buf = [0u8; 2];
        conn.read_exact(&mut buf).await.expect("open: reads");
        // A read waiting for data is woken by the close.
        let reader = tokio::spawn(async move {
            let mut buf = [0u8; 1];
            let r = conn.read(&mut buf).await;
            (r.map_err(|e| e.kind()), conn)
        });
        tx.send(true).expect("close");
        let (r, mut conn) = reader.await.expect("reader");
        assert_eq!(r, Err(io::ErrorKind::ConnectionAborted));
        let w = conn.write(b"x").await.map_err(|e| e.kind());
        assert_eq!(w, Err(io::ErrorKind::ConnectionAborted));
        drop(b);
    }
}
