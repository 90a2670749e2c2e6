//! `ltrmpc-server`: the gRPC service of ltrmpc.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use std::time::Duration;

use ltrmpc_server::service::{
    bind, bind_unix, serve_metrics, serve_service, serve_service_unix, Auth, Limits, ListenAddr,
    LtrMpcService, ServerConfig, TlsConfig,
};
use ltrmpc_server::store::StoreLocation;

/// Tune output-feedback MPC by the frequency-domain method and run it step by step, over gRPC.
#[derive(Parser, Debug)]
#[command(name = "ltrmpc-server", version)]
struct Args {
    /// Address to listen on: HOST:PORT (port 0 picks a free one, printed as `listening on
    /// HOST:PORT`) or unix:PATH, a Unix domain socket for co-located control loops (printed as
    /// `listening on unix:PATH`; the socket file is removed on shutdown).
    #[arg(long, default_value = "127.0.0.1:50051")]
    addr: ListenAddr,
    /// Directory of the embedded controller store.
    #[arg(long, default_value = "./ltrmpc-data")]
    data_dir: PathBuf,
    /// Where controllers (and persisted sessions) are kept: `redb` (the embedded file under
    /// --data-dir) or a PostgreSQL URL shared by the replicas, e.g.
    /// `postgres://ltrmpc@127.0.0.1:5432/ltrmpc` (also from LTRMPC_STORE, which keeps a password
    /// out of the process list).
    #[arg(
        long,
        env = "LTRMPC_STORE",
        default_value = "redb",
        hide_env_values = true
    )]
    store: StoreLocation,
    /// Persist each session's state to the store every this many steps and when it closes, so
    /// `OpenSessionRequest.resume_from` continues it on any replica sharing the store (1: every
    /// step, nothing lost). Default: sessions live in memory only.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    persist_sessions_every: Option<u64>,
    /// Close sessions idle for longer than this many seconds.
    #[arg(long, default_value_t = 300)]
    session_idle_secs: u64,
    /// Most sessions open at once.
    #[arg(long, default_value_t = 1024)]
    max_sessions: usize,
    /// Largest plant state dimension n accepted.
    #[arg(long, default_value_t = 64)]
    max_states: usize,
    /// Largest horizon N accepted.
    #[arg(long, default_value_t = 400)]
    max_horizon: usize,
    /// Largest request message, bytes.
    #[arg(long, default_value_t = 4 << 20)]
    max_message_bytes: usize,
    /// Most samples of one simulated study run.
    #[arg(long, default_value_t = 100_000)]
    max_study_samples: usize,
    /// Largest study report (JSON), bytes.
    #[arg(long, default_value_t = 48 << 20)]
    max_report_bytes: usize,
    /// Most studies running at once.
    #[arg(long, default_value_t = 2)]
    max_studies: usize,
    /// Stop a study running longer than this many seconds.
    #[arg(long, default_value_t = 300)]
    study_timeout_secs: u64,
    /// Largest number of decision variables N·m of a tuned controller.
    #[arg(long, default_value_t = 1024)]
    max_decision_variables: usize,
    /// Largest N·m of a controller run by a QP solver (Clarabel, OSQP).
    #[arg(long, default_value_t = 256)]
    max_qp_decision_variables: usize,
    /// Memory budget of all open sessions together (estimated), MiB.
    #[arg(long, default_value_t = 4096)]
    max_session_mib: u64,
    /// Most tunings running at once (default: the number of CPUs).
    #[arg(long)]
    tune_concurrency: Option<usize>,
    /// A tuning not finished after this many seconds answers DEADLINE_EXCEEDED (and stops).
    #[arg(long, default_value_t = 60)]
    tune_timeout_secs: u64,
    /// Memory of the controller cache (estimated), MiB; least recently used evicted first
    /// (default: a quarter of the machine's memory).
    #[arg(long)]
    max_cache_mib: Option<u64>,
    /// Serve TLS with this PEM certificate chain (needs --tls-key).
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Drop a finished study's report not delivered to its client within this many seconds (and
    /// free its study slot).
    #[arg(long, default_value_t = 60)]
    study_delivery_secs: u64,
    /// After SIGTERM or SIGINT, calls in flight get this many seconds; then the connections still
    /// open are closed and the server exits.
    #[arg(long, default_value_t = 10)]
    shutdown_grace_secs: u64,
    /// Ping every connection this often, seconds (HTTP/2 keepalive); 0 = never.
    #[arg(long, default_value_t = 60)]
    http2_keepalive_secs: u64,
    /// Close a connection whose keepalive ping is not acknowledged within this many seconds.
    #[arg(long, default_value_t = 20)]
    http2_keepalive_timeout_secs: u64,
    /// Most calls (HTTP/2 streams) open at once on one connection.
    #[arg(long, default_value_t = 256)]
    max_concurrent_streams: u32,
    /// Close a connection whose TLS handshake has not finished within this many seconds.
    #[arg(long, default_value_t = 10)]
    tls_handshake_timeout_secs: u64,
    /// Close connections older than this many seconds gracefully (calls in flight finish, clients
    /// reconnect); default: no limit.
    #[arg(long)]
    max_connection_age_secs: Option<u64>,
    /// Serve Prometheus metrics (text format) on http://HOST:PORT/metrics (port 0 picks a free
    /// one, printed as `metrics on HOST:PORT`); default: no metrics.
    #[arg(long)]
    metrics_addr: Option<std::net::SocketAddr>,
}

/// The bearer-token setting of `LTRMPC_TOKEN`: `None` when unset; refused (the message says why)
/// when set but not UTF-8 or yielding no usable token, so authentication never fails open.
fn token_from_env() -> Result<Option<String>, String> {
    let Some(v) = std::env::var_os("LTRMPC_TOKEN") else {
        return Ok(None);
    };
    let v = v
        .into_string()
        .map_err(|_| "LTRMPC_TOKEN: set but not valid UTF-8".to_string())?;
    Auth::new(Some(&v)).map_err(|e| format!("LTRMPC_TOKEN: {e}"))?;
    Ok(Some(v))
}

/// Register SIGTERM and SIGINT handlers now (before the address is printed, so a signal sent
/// right after never meets the default action) and return a future that resolves on either.
fn shutdown_signal() -> std::io::Result<impl std::future::Future<Output = ()>> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = term.recv() => {},
            _ = int.recv() => {},
        }
        tracing::info!("shutdown requested: finishing in-flight calls");
    })
}

fn main() -> ExitCode {
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let code = runtime.block_on(run());
    // The serve loop has returned (after the shutdown grace at the latest): a tuning or study
    // still running on the blocking pool does not hold up the exit.
    runtime.shutdown_timeout(Duration::from_secs(1));
    code
}

async fn run() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let limits = Limits {
        max_states: args.max_states,
        max_horizon: args.max_horizon,
        max_message_bytes: args.max_message_bytes,
        max_study_samples: args.max_study_samples,
        max_report_bytes: args.max_report_bytes,
        max_decision_variables: args.max_decision_variables,
        max_qp_decision_variables: args.max_qp_decision_variables,
        max_session_bytes: args.max_session_mib.saturating_mul(1 << 20),
        ..Limits::default()
    };
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(cert), Some(key)) => match TlsConfig::from_files(cert, key) {
            Ok(t) => Some(t),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        },
        _ => None,
    };
    let token = match token_from_env() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let defaults = ServerConfig::default();
    let config = ServerConfig {
        data_dir: args.data_dir,
        store: args.store,
        persist_sessions_every: args.persist_sessions_every,
        token,
        limits,
        session_idle: Duration::from_secs(args.session_idle_secs.max(1)),
        max_sessions: args.max_sessions,
        study_timeout: Duration::from_secs(args.study_timeout_secs.max(1)),
        max_studies: args.max_studies,
        tls,
        tune_concurrency: args.tune_concurrency.unwrap_or(defaults.tune_concurrency),
        tune_timeout: Duration::from_secs(args.tune_timeout_secs.max(1)),
        max_cache_bytes: args
            .max_cache_mib
            .map_or(defaults.max_cache_bytes, |mib| mib.saturating_mul(1 << 20)),
        study_delivery_timeout: Duration::from_secs(args.study_delivery_secs.max(1)),
        shutdown_grace: Duration::from_secs(args.shutdown_grace_secs),
        http2_keepalive_interval: (args.http2_keepalive_secs > 0)
            .then(|| Duration::from_secs(args.http2_keepalive_secs)),
        http2_keepalive_timeout: Duration::from_secs(args.http2_keepalive_timeout_secs.max(1)),
        max_concurrent_streams: args.max_concurrent_streams.max(1),
        tls_handshake_timeout: Duration::from_secs(args.tls_handshake_timeout_secs.max(1)),
        max_connection_age: args.max_connection_age_secs.map(Duration::from_secs),
    };
    let shutdown = match shutdown_signal() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: cannot install signal handlers: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut service = match LtrMpcService::new(config) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    if let Some(addr) = args.metrics_addr {
        let metrics = match service.enable_metrics() {
            Ok(m) => m,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        };
        let listener = match bind(addr).await {
            Ok((l, local)) => {
                println!("metrics on {local}");
                l
            }
            Err(e) => {
                eprintln!("error: cannot listen on {addr} (--metrics-addr): {e}");
                return ExitCode::FAILURE;
            }
        };
        tokio::spawn(serve_metrics(listener, metrics));
    }
    let served = match &args.addr {
        ListenAddr::Tcp(addr) => {
            let (listener, local) = match bind(*addr).await {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: cannot listen on {addr}: {e}");
                    return ExitCode::FAILURE;
                }
            };
            println!("listening on {local}");
            serve_service(service, listener, shutdown).await
        }
        ListenAddr::Unix(path) => {
            let listener = match bind_unix(path).await {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: cannot listen on unix:{}: {e}", path.display());
                    return ExitCode::FAILURE;
                }
            };
            println!("listening on unix:{}", path.display());
            let r = serve_service_unix(service, listener, shutdown).await;
            let _ = std::fs::remove_file(path);
            r
        }
    };
    match served {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
