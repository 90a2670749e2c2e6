//! Serving: binding the listener, and the serve loop of the ltrmpc service with the health and
//! reflection services, the bearer-token interceptor, TLS and the session-expiry task.

use std::net::SocketAddr;
use std::time::Duration;

use ltrmpc_proto::v1::ltr_mpc_server::LtrMpcServer;
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;
use tokio_stream::StreamExt;

use super::auth::Auth;
use super::config::ServerConfig;
use super::error::ServeError;
use super::status::CodecStatusLayer;
use super::LtrMpcService;

/// Bind `addr` (port 0 picks a free port) and return the listener and the address it got.
pub async fn bind(addr: SocketAddr) -> Result<(TcpListener, SocketAddr), ServeError> {
    let listener = TcpListener::bind(addr).await?;
    let local = listener.local_addr()?;
    Ok((listener, local))
}

/// Serve the ltrmpc, health and reflection services on `listener` until `shutdown` resolves;
/// in-flight calls finish before this returns, and the store is closed (flushed) after.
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

/// As [`serve_with_shutdown`] with a service already built (its store already open).
pub async fn serve_service<F>(
    service: LtrMpcService,
    listener: TcpListener,
    shutdown: F,
) -> Result<(), ServeError>
where
    F: std::future::Future<Output = ()> + Send,
{
    let config = service.config.clone();
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    service.attach_health(health_reporter.clone());
    health_reporter
        .set_serving::<LtrMpcServer<LtrMpcService>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(ltrmpc_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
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
    // tonic's codec errors with their conventional codes (RESOURCE_EXHAUSTED, INVALID_ARGUMENT).
    let mut builder = tonic::transport::Server::builder().layer(CodecStatusLayer);
    if let Some(tls) = &config.tls {
        let err = |reason: String| ServeError::Tls {
            what: "certificate and key",
            path: "(configured)".into(),
            reason,
        };
        let cfg = tls.server_config().map_err(err)?;
        builder = builder.tls_config(cfg).map_err(|e| err(e.to_string()))?;
    }
    let result = builder
        .add_service(health_service)
        .add_service(tonic::service::interceptor::InterceptedService::new(
            reflection,
            auth.clone(),
        ))
        .add_service(tonic::service::interceptor::InterceptedService::new(
            svc, auth,
        ))
        .serve_with_incoming_shutdown(
            TcpListenerStream::new(listener).map(|conn| {
                // Control loops send small messages: no Nagle delay.
                conn.inspect(|s| {
                    let _ = s.set_nodelay(true);
                })
            }),
            shutdown,
        )
        .await;
    expiry.abort();
    result?;
    Ok(())
}
