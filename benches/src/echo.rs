//! The bare tonic baseline of the gRPC benchmarks: a service that does no work, takes ltrmpc's own
//! `StepRequest` and answers a copy of a `StepResponse` template (the sizes the real server
//! sends), over the same tonic transport settings as `ltrmpc-server` but without its layers (no
//! token interceptor, no codec-status layer, no session lookup, no law). ltrmpc's per-step time
//! as a ratio to it measures the service, not the host.

use std::pin::Pin;

use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

/// Generated code of `proto/ltrmpc_bench/v1/echo.proto`.
#[allow(clippy::all, missing_docs)]
pub mod echo_pb {
    tonic::include_proto!("ltrmpc_bench.v1");
}

pub use echo_pb::echo_client::EchoClient;
use echo_pb::echo_server::{Echo, EchoServer};

/// The echo service: every request answered with `template`, its sequence set to the request's.
#[derive(Clone, Debug)]
pub struct EchoService {
    template: pb::StepResponse,
}

impl EchoService {
    /// An echo answering copies of `template` (take one of the real server's answers).
    pub fn new(template: pb::StepResponse) -> Self {
        Self { template }
    }

    fn answer(&self, req: &pb::StepRequest) -> pb::StepResponse {
        pb::StepResponse {
            sequence: req.sequence,
            ..self.template.clone()
        }
    }
}

type ResponseStream = Pin<Box<dyn Stream<Item = Result<pb::StepResponse, Status>> + Send>>;

#[tonic::async_trait]
impl Echo for EchoService {
    async fn step(
        &self,
        request: Request<pb::StepRequest>,
    ) -> Result<Response<pb::StepResponse>, Status> {
        Ok(Response::new(self.answer(request.get_ref())))
    }

    type ControlStream = ResponseStream;

    async fn control(
        &self,
        request: Request<Streaming<pb::StepRequest>>,
    ) -> Result<Response<Self::ControlStream>, Status> {
        let me = self.clone();
        let out = request
            .into_inner()
            .map(move |r| r.map(|req| me.answer(&req)));
        Ok(Response::new(Box::pin(out)))
    }
}

/// tonic's server builder with the transport settings `ltrmpc-server` uses by default.
fn builder() -> tonic::transport::Server {
    let c = ServerConfig::default();
    tonic::transport::Server::builder()
        .http2_keepalive_interval(c.http2_keepalive_interval)
        .http2_keepalive_timeout(Some(c.http2_keepalive_timeout))
        .max_concurrent_streams(c.max_concurrent_streams)
}

/// Serve the echo on a free loopback TCP port (spawned on the current runtime); its URL.
pub async fn serve_echo_tcp(template: pb::StepResponse) -> std::io::Result<String> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let addr = listener.local_addr()?;
    let incoming = tokio_stream::wrappers::TcpListenerStream::new(listener);
    let svc = EchoServer::new(EchoService::new(template));
    tokio::spawn(builder().add_service(svc).serve_with_incoming(incoming));
    Ok(format!("http://{addr}"))
}

/// Serve the echo on a Unix domain socket at `path` (spawned on the current runtime).
pub async fn serve_echo_unix(
    template: pb::StepResponse,
    path: &std::path::Path,
) -> std::io::Result<()> {
    let listener = tokio::net::UnixListener::bind(path)?;
    let incoming = tokio_stream::wrappers::UnixListenerStream::new(listener);
    let svc = EchoServer::new(EchoService::new(template));
    tokio::spawn(builder().add_service(svc).serve_with_incoming(incoming));
    Ok(())
}
