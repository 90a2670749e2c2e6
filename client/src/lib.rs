//! Typed async client of the ltrmpc service, and the TOML/JSON request files of the command line.

pub mod demo;
pub mod file;
pub mod load;
pub mod load_resume;
pub mod loops;
pub mod plot;
pub mod plot_cmd;
pub mod report;
pub mod resume;
pub mod study;
pub mod sweep;

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_client::LtrMpcClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};
use tonic::{Request, Status};

/// Client errors.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Could not connect.
    #[error("cannot connect to {url}: {source}")]
    Connect {
        /// The server URL.
        url: String,
        /// The transport error.
        source: tonic::transport::Error,
    },
    /// The URL is not valid.
    #[error("invalid server URL {0}")]
    Url(String),
    /// The server answered with a status.
    #[error("{}: {}", .0.code(), .0.message())]
    Status(#[from] Status),
    /// The token cannot be sent as metadata.
    #[error("the token contains characters not allowed in gRPC metadata")]
    Token,
    /// A `Study` stream ended without its report.
    #[error("the study stream ended without a report")]
    NoReport,
    /// The TLS settings are unusable (unreadable CA file, bad PEM).
    #[error("TLS: {0}")]
    Tls(String),
}

/// TLS of the client: the CA certificate (PEM) that signed the server's certificate, and the name
/// to check the certificate against (default: the URL's host). Without a CA the system's roots are
/// used.
#[derive(Clone, Debug, Default)]
pub struct ClientTls {
    /// PEM of the CA certificate(s) to trust.
    pub ca_pem: Option<Vec<u8>>,
    /// Server name in the certificate, when it differs from the URL's host.
    pub domain: Option<String>,
}

impl ClientTls {
    /// Trust the CA certificate(s) in the PEM file `path`.
    pub fn from_ca_file(path: &str) -> Result<Self, ClientError> {
        let pem = std::fs::read(path).map_err(|e| ClientError::Tls(format!("{path}: {e}")))?;
        if !String::from_utf8_lossy(&pem).contains("-----BEGIN CERTIFICATE-----") {
            return Err(ClientError::Tls(format!("{path}: no PEM certificate")));
        }
        Ok(Self {
            ca_pem: Some(pem),
            domain: None,
        })
    }
}

/// Adds `authorization: Bearer <token>` to every call when a token is set.
#[derive(Clone)]
pub struct TokenInterceptor {
    header: Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>,
}

impl tonic::service::Interceptor for TokenInterceptor {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.header {
            req.metadata_mut().insert("authorization", h.clone());
        }
        Ok(req)
    }
}

type Stub = LtrMpcClient<InterceptedService<Channel, TokenInterceptor>>;

/// A channel over the Unix domain socket at `path` (the URI's authority is a placeholder that
/// HTTP/2 needs; the connector ignores it).
async fn connect_unix(path: &str) -> Result<Channel, tonic::transport::Error> {
    let path = std::path::PathBuf::from(path);
    Endpoint::from_static("http://localhost")
        .connect_with_connector(tower::service_fn(move |_: tonic::transport::Uri| {
            let path = path.clone();
            async move {
                let stream = tokio::net::UnixStream::connect(path).await?;
                Ok::<_, std::io::Error>(hyper_util::rt::TokioIo::new(stream))
            }
        }))
        .await
}

/// A plain (no TLS) channel to `url`: `http://HOST:PORT` over TCP with `TCP_NODELAY`, or
/// `unix:PATH` over a Unix domain socket: the transport of [`Client::connect`], for other services
/// on the same kind of connection (the benchmarks' bare echo).
pub async fn connect_channel(url: &str) -> Result<Channel, ClientError> {
    let connect_err = |source| ClientError::Connect {
        url: url.to_string(),
        source,
    };
    if let Some(path) = url.strip_prefix("unix:") {
        return connect_unix(path).await.map_err(connect_err);
    }
    Endpoint::from_shared(url.to_string())
        .map_err(|_| ClientError::Url(url.to_string()))?
        .tcp_nodelay(true)
        .connect()
        .await
        .map_err(connect_err)
}

/// A connected ltrmpc client.
#[derive(Clone)]
pub struct Client {
    inner: Stub,
}

impl Client {
    /// Connect to `url` (e.g. `http://127.0.0.1:50051`) with an optional bearer token; an
    /// `https://` URL uses TLS with the system's roots; `unix:PATH` connects to a server listening
    /// on that Unix domain socket.
    pub async fn connect(url: &str, token: Option<&str>) -> Result<Self, ClientError> {
        Self::connect_with(url, token, None).await
    }

    /// As [`Client::connect`], with TLS settings (which need an `https://` URL).
    pub async fn connect_with(
        url: &str,
        token: Option<&str>,
        tls: Option<&ClientTls>,
    ) -> Result<Self, ClientError> {
        let https = url.starts_with("https://");
        if tls.is_some() && !https {
            return Err(ClientError::Tls(format!(
                "TLS settings need an https:// server URL, got {url}"
            )));
        }
        if !https {
            return Self::from_channel(connect_channel(url).await?, token);
        }
        let mut endpoint = Endpoint::from_shared(url.to_string())
            .map_err(|_| ClientError::Url(url.to_string()))?;
        let mut cfg = tonic::transport::ClientTlsConfig::new();
        match tls.and_then(|t| t.ca_pem.as_ref()) {
            Some(pem) => cfg = cfg.ca_certificate(tonic::transport::Certificate::from_pem(pem)),
            None => cfg = cfg.with_native_roots(),
        }
        if let Some(d) = tls.and_then(|t| t.domain.as_ref()) {
            cfg = cfg.domain_name(d.clone());
        }
        endpoint = endpoint
            .tls_config(cfg)
            .map_err(|e| ClientError::Tls(e.to_string()))?;
        let channel = endpoint
            .tcp_nodelay(true)
            .connect()
            .await
            .map_err(|source| ClientError::Connect {
                url: url.to_string(),
                source,
            })?;
        Self::from_channel(channel, token)
    }

    /// A client on a channel connected by the caller (its own endpoint settings), with an
    /// optional bearer token.
    pub fn from_channel(channel: Channel, token: Option<&str>) -> Result<Self, ClientError> {
        let header = match token {
            Some(t) => Some(
                format!("Bearer {t}")
                    .parse()
                    .map_err(|_| ClientError::Token)?,
            ),
            None => None,
        };
        let inner = LtrMpcClient::with_interceptor(channel, TokenInterceptor { header })
            .max_decoding_message_size(64 << 20);
        Ok(Self { inner })
    }

    /// The generated stub, for calls the typed layer does not wrap.
    pub fn raw(&mut self) -> &mut Stub {
        &mut self.inner
    }

    /// `Tune`.
    pub async fn tune(&mut self, req: pb::TuneRequest) -> Result<pb::TuneResponse, ClientError> {
        Ok(self.inner.tune(req).await?.into_inner())
    }

    /// `GetController`.
    pub async fn get_controller(&mut self, id: &str) -> Result<pb::TuneResponse, ClientError> {
        let req = pb::GetControllerRequest {
            controller_id: id.to_string(),
        };
        Ok(self.inner.get_controller(req).await?.into_inner())
    }

    /// `OpenSession`; returns the session id.
    pub async fn open_session(
        &mut self,
        controller_id: &str,
        solver: pb::Solver,
        initial_state: Vec<f64>,
        previous_input: Vec<f64>,
    ) -> Result<String, ClientError> {
        let req = pb::OpenSessionRequest {
            controller_id: controller_id.to_string(),
            solver: solver as i32,
            initial_state,
            previous_input,
            resume_from: String::new(),
        };
        Ok(self.inner.open_session(req).await?.into_inner().session_id)
    }

    /// Unary `Step`.
    pub async fn step(&mut self, req: pb::StepRequest) -> Result<pb::StepResponse, ClientError> {
        Ok(self.inner.step(req).await?.into_inner())
    }

    /// `CloseSession`.
    pub async fn close_session(&mut self, session_id: &str) -> Result<(), ClientError> {
        let req = pb::CloseSessionRequest {
            session_id: session_id.to_string(),
        };
        self.inner.close_session(req).await?;
        Ok(())
    }

    /// `Study`: the stream of progress updates, then one report (or an error status).
    pub async fn study(
        &mut self,
        req: pb::StudyRequest,
    ) -> Result<tonic::Streaming<pb::StudyUpdate>, ClientError> {
        Ok(self.inner.study(req).await?.into_inner())
    }

    /// Run a study to its end, calling `on_progress` on every progress update; the report.
    pub async fn study_report(
        &mut self,
        req: pb::StudyRequest,
        mut on_progress: impl FnMut(&pb::StudyProgress),
    ) -> Result<pb::StudyReport, ClientError> {
        let mut stream = self.study(req).await?;
        while let Some(update) = stream.message().await? {
            match update.update {
                Some(pb::study_update::Update::Progress(p)) => on_progress(&p),
                Some(pb::study_update::Update::Report(r)) => return Ok(r),
                None => {}
            }
        }
        Err(ClientError::NoReport)
    }

    /// Open the bidirectional `Control` stream: send requests on the returned sender, read
    /// responses from the stream.
    pub async fn control(
        &mut self,
        buffer: usize,
    ) -> Result<
        (
            tokio::sync::mpsc::Sender<pb::StepRequest>,
            tonic::Streaming<pb::StepResponse>,
        ),
        ClientError,
    > {
        let (tx, rx) = tokio::sync::mpsc::channel(buffer.max(1));
        let stream = tokio_stream::wrappers::ReceiverStream::new(rx);
        let resp = self.inner.control(stream).await?.into_inner();
        Ok((tx, resp))
    }
}
