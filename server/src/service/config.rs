//! The configuration of the server: [`ServerConfig`] (the command-line flags of
//! `ltrmpc-server`) and its [`TlsConfig`].

use std::path::PathBuf;
use std::time::Duration;

use super::error::ServeError;
use super::limits::Limits;
use crate::store::StoreLocation;

/// TLS of the server: a PEM certificate chain and its PEM private key.
#[derive(Clone)]
pub struct TlsConfig {
    /// The certificate chain, PEM.
    pub cert_pem: Vec<u8>,
    /// The private key, PEM.
    pub key_pem: Vec<u8>,
}

impl std::fmt::Debug for TlsConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlsConfig")
            .field("cert_pem", &format_args!("{} bytes", self.cert_pem.len()))
            .finish_non_exhaustive()
    }
}

impl TlsConfig {
    /// Read the certificate and key files (PEM); the error names the file that failed.
    pub fn from_files(cert: &std::path::Path, key: &std::path::Path) -> Result<Self, ServeError> {
        let read = |p: &std::path::Path, what: &'static str| {
            std::fs::read(p).map_err(|source| ServeError::Tls {
                what,
                path: p.display().to_string(),
                reason: source.to_string(),
            })
        };
        let cert_pem = read(cert, "certificate")?;
        let key_pem = read(key, "private key")?;
        let is_pem = |b: &[u8]| String::from_utf8_lossy(b).contains("-----BEGIN ");
        if !is_pem(&cert_pem) {
            return Err(ServeError::Tls {
                what: "certificate",
                path: cert.display().to_string(),
                reason: "not a PEM file".into(),
            });
        }
        if !is_pem(&key_pem) {
            return Err(ServeError::Tls {
                what: "private key",
                path: key.display().to_string(),
                reason: "not a PEM file".into(),
            });
        }
        let tls = Self { cert_pem, key_pem };
        tls.server_config().map_err(|reason| ServeError::Tls {
            what: "certificate and key",
            path: format!("{} and {}", cert.display(), key.display()),
            reason,
        })?;
        Ok(tls)
    }

    /// The tonic server configuration (parses the PEM data).
    pub(super) fn server_config(&self) -> Result<tonic::transport::ServerTlsConfig, String> {
        let identity = tonic::transport::Identity::from_pem(&self.cert_pem, &self.key_pem);
        let cfg = tonic::transport::ServerTlsConfig::new().identity(identity);
        // Building the acceptor parses the certificate and key: do it once to report errors early.
        tonic::transport::Server::builder()
            .tls_config(cfg.clone())
            .map_err(|e| {
                use std::error::Error;
                match e.source() {
                    Some(src) => format!("{e}: {src}"),
                    None => e.to_string(),
                }
            })?;
        Ok(cfg)
    }
}

/// Server configuration (command-line flags of `ltrmpc-server`).
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// Directory of the embedded controller store.
    pub data_dir: PathBuf,
    /// Where controllers (and persisted sessions) are kept: the embedded redb file under
    /// `data_dir` (the default) or a PostgreSQL database the replicas share.
    pub store: StoreLocation,
    /// Persist each session's state to the store every this many steps and when it closes, so
    /// `OpenSessionRequest.resume_from` continues it on any replica sharing the store; `None`:
    /// sessions live in memory only.
    pub persist_sessions_every: Option<u64>,
    /// Bearer token every RPC but health must carry, if set. Several tokens may be given separated
    /// by commas: each is its own tenant (a session belongs to the token that opened it).
    pub token: Option<String>,
    /// Request size limits.
    pub limits: Limits,
    /// Sessions idle longer than this are closed.
    pub session_idle: Duration,
    /// Most sessions open at once.
    pub max_sessions: usize,
    /// A study running longer is stopped (`DEADLINE_EXCEEDED`).
    pub study_timeout: Duration,
    /// Most studies running at once (`RESOURCE_EXHAUSTED` beyond).
    pub max_studies: usize,
    /// Serve TLS with this certificate and key (plaintext when absent).
    pub tls: Option<TlsConfig>,
    /// Most tunings (`Tune`, or re-tuning a stored controller) running at once; more wait.
    pub tune_concurrency: usize,
    /// A tuning not finished (waiting included) after this long answers `DEADLINE_EXCEEDED`.
    pub tune_timeout: Duration,
    /// Estimated memory of the controller cache, bytes (least recently used evicted first).
    pub max_cache_bytes: u64,
    /// A finished study's report not handed to the client's connection within this long is
    /// dropped (the stream is reset) and its study slot freed.
    pub study_delivery_timeout: Duration,
    /// After the shutdown signal, calls in flight get this long to finish; then the connections
    /// still open (and their streams) are closed and the serve loop returns.
    pub shutdown_grace: Duration,
    /// Ping every connection this often (HTTP/2 keepalive, also while it carries no call);
    /// `None`: never.
    pub http2_keepalive_interval: Option<Duration>,
    /// A keepalive ping not acknowledged within this long closes the connection.
    pub http2_keepalive_timeout: Duration,
    /// Most calls (HTTP/2 streams) open at once on one connection; the client queues the rest.
    pub max_concurrent_streams: u32,
    /// A TLS handshake not finished within this long closes the connection.
    pub tls_handshake_timeout: Duration,
    /// Connections older than this are closed gracefully (GOAWAY: calls in flight finish, clients
    /// reconnect for new ones); `None`: no limit.
    pub max_connection_age: Option<Duration>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            data_dir: PathBuf::from("./ltrmpc-data"),
            store: StoreLocation::Embedded,
            persist_sessions_every: None,
            token: None,
            limits: Limits::default(),
            session_idle: Duration::from_secs(300),
            max_sessions: 1024,
            study_timeout: Duration::from_secs(300),
            max_studies: 2,
            tls: None,
            tune_concurrency: std::thread::available_parallelism().map_or(2, |n| n.get()),
            tune_timeout: Duration::from_secs(60),
            max_cache_bytes: super::cache::default_capacity(),
            study_delivery_timeout: Duration::from_secs(60),
            shutdown_grace: Duration::from_secs(10),
            http2_keepalive_interval: Some(Duration::from_secs(60)),
            http2_keepalive_timeout: Duration::from_secs(20),
            max_concurrent_streams: 256,
            tls_handshake_timeout: Duration::from_secs(10),
            max_connection_age: None,
        }
    }
}
