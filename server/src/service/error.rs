//! Errors starting or running the server.

use crate::store::StoreError;

/// Errors starting or running the server.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Socket trouble.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    /// gRPC transport trouble.
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// Reflection service could not be built.
    #[error("reflection: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    /// The bearer-token setting yields no usable token.
    #[error("bearer token (LTRMPC_TOKEN): {0}")]
    Token(#[from] super::auth::TokenError),
    /// The store could not be opened.
    #[error("{0}")]
    Store(#[from] StoreError),
    /// The metrics registry could not be built.
    #[error("metrics: {0}")]
    Metrics(#[from] prometheus::Error),
    /// A TLS file could not be read or used.
    #[error("TLS {what} {path}: {reason}")]
    Tls {
        /// Which file: certificate or private key.
        what: &'static str,
        /// Its path.
        path: String,
        /// Why.
        reason: String,
    },
}
