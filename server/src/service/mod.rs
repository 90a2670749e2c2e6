//! The gRPC adapter: the only module that knows protobuf. Requests are validated and converted to
//! domain types in `convert`; the numerical modules never see a proto type.

pub mod convert;
pub mod limits;
pub mod sessions;
pub mod study;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::{LtrMpc, LtrMpcServer};
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

pub use limits::Limits;

use crate::store::{controller_id, Store, StoreError};
use ltrmpc::mpc::StepStatus;
use ltrmpc::session::{Prepared, Session, SessionError, SolverKind, StepOutput};
use ltrmpc::tuning;
use sessions::{ControllerCache, Full, Sessions};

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
    fn server_config(&self) -> Result<tonic::transport::ServerTlsConfig, String> {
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
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            data_dir: PathBuf::from("./ltrmpc-data"),
            token: None,
            limits: Limits::default(),
            session_idle: Duration::from_secs(300),
            max_sessions: 1024,
            study_timeout: Duration::from_secs(300),
            max_studies: 2,
            tls: None,
            tune_concurrency: std::thread::available_parallelism().map_or(2, |n| n.get()),
            tune_timeout: Duration::from_secs(60),
        }
    }
}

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
    /// The store could not be opened.
    #[error("{0}")]
    Store(#[from] StoreError),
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

/// The `ltrmpc.v1.LtrMpc` service.
#[derive(Debug)]
pub struct LtrMpcService {
    config: ServerConfig,
    store: Arc<Store>,
    cache: Arc<ControllerCache>,
    sessions: Arc<Sessions>,
    studies: Arc<study::Studies>,
    tune_permits: Arc<tokio::sync::Semaphore>,
}

fn store_status(e: StoreError) -> Status {
    tracing::error!(error = %e, "controller store failure");
    Status::internal(e.to_string())
}

fn session_status(e: SessionError) -> Status {
    match e {
        SessionError::Invalid { .. } => Status::invalid_argument(e.to_string()),
        SessionError::Sequence { .. } => Status::failed_precondition(e.to_string()),
        SessionError::Unavailable(_) => Status::unimplemented(e.to_string()),
        SessionError::Numerical(_) => Status::failed_precondition(e.to_string()),
    }
}

fn tuning_status(e: tuning::TuningError) -> Status {
    if e.is_invalid_argument() {
        Status::invalid_argument(e.to_string())
    } else {
        Status::failed_precondition(e.to_string())
    }
}

fn solver_from(v: i32, field: &str) -> Result<Option<SolverKind>, Status> {
    match pb::Solver::try_from(v) {
        Ok(pb::Solver::Unspecified) => Ok(None),
        Ok(pb::Solver::UnconstrainedLs) => Ok(Some(SolverKind::UnconstrainedLs)),
        Ok(pb::Solver::ClarabelQp) => Ok(Some(SolverKind::ClarabelQp)),
        Ok(pb::Solver::OsqpQp) => Ok(Some(SolverKind::OsqpQp)),
        Err(_) => Err(convert::invalid(field, format!("unknown solver {v}"))),
    }
}

fn step_response(out: StepOutput) -> pb::StepResponse {
    let status = match out.status {
        StepStatus::Optimal => pb::SolveStatus::Optimal,
        StepStatus::MaxIterations => pb::SolveStatus::MaxIterations,
        StepStatus::Fallback => pb::SolveStatus::Fallback,
    };
    pb::StepResponse {
        sequence: out.sequence,
        u: out.u,
        info: Some(pb::SolveInfo {
            status: status as i32,
            iterations: out.iterations,
            solve_time_us: out.solve_time_us,
            unconstrained_feasible: out.unconstrained_feasible,
            active_bounds: out.active_bounds,
        }),
        state_estimate: out.state_estimate,
    }
}

/// Run `f` on the blocking pool, turning a panic into `INTERNAL` (the server stays up).
async fn blocking<T, F>(f: F) -> Result<T, Status>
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
fn guarded<T>(f: impl FnOnce() -> Result<T, Status>) -> Result<T, Status> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => {
            tracing::error!("step panicked");
            Err(Status::internal("internal error while handling the step"))
        }
    }
}

/// The bearer token of a request, if any.
fn token_of<T>(req: &Request<T>) -> Option<String> {
    req.metadata()
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|t| t.to_string())
}

impl LtrMpcService {
    /// A service with the given configuration, opening the store under `data_dir`.
    pub fn new(config: ServerConfig) -> Result<Self, ServeError> {
        let store = Arc::new(Store::open(&config.data_dir)?);
        let permits = config.tune_concurrency.max(1);
        Ok(Self {
            store,
            cache: Arc::new(ControllerCache::default()),
            sessions: Arc::new(Sessions::default()),
            studies: Arc::new(study::Studies::new(config.max_studies)),
            config,
            tune_permits: Arc::new(tokio::sync::Semaphore::new(permits)),
        })
    }

    /// Studies running now (their threads have not returned).
    pub fn running_studies(&self) -> usize {
        self.studies.running()
    }

    /// The session table (for the expiry task).
    pub fn sessions(&self) -> Arc<Sessions> {
        Arc::clone(&self.sessions)
    }

    /// Run a tuning `f` on the blocking pool, at most `tune_concurrency` at once, answering
    /// `DEADLINE_EXCEEDED` after `tune_timeout` (the work itself, bounded by the size limits, runs to
    /// its end and keeps its permit until then, so the memory of tunings in flight stays bounded).
    async fn tuning_work<T, F>(&self, f: F) -> Result<T, Status>
    where
        T: Send + 'static,
        F: FnOnce() -> Result<T, Status> + Send + 'static,
    {
        let timeout = self.config.tune_timeout;
        let permits = Arc::clone(&self.tune_permits);
        let work = async move {
            let permit = permits
                .acquire_owned()
                .await
                .map_err(|_| Status::unavailable("the server is shutting down"))?;
            blocking(move || {
                let r = f();
                drop(permit);
                r
            })
            .await
        };
        match tokio::time::timeout(timeout, work).await {
            Ok(r) => r,
            Err(_) => Err(Status::deadline_exceeded(format!(
                "tuning did not finish within {:.1} s (the server's tune timeout)",
                timeout.as_secs_f64()
            ))),
        }
    }

    /// The step context of this service.
    fn step_context(&self) -> StepContext {
        StepContext {
            sessions: Arc::clone(&self.sessions),
            limits: self.config.limits.clone(),
        }
    }

    fn owner<T>(&self, req: &Request<T>) -> Option<String> {
        let authenticated = self
            .config
            .token
            .as_deref()
            .is_some_and(|t| t.split(',').any(|t| !t.trim().is_empty()));
        if authenticated {
            token_of(req)
        } else {
            None
        }
    }

    /// The prepared controller of `id`: from the cache, or re-tuned from the store.
    async fn prepared(&self, id: &str) -> Result<Arc<Prepared>, Status> {
        if let Some(p) = self.cache.get(id) {
            return Ok(p);
        }
        let store = Arc::clone(&self.store);
        let id_owned = id.to_string();
        let record = blocking(move || store.get(&id_owned).map_err(store_status)).await?;
        let Some(record) = record else {
            return Err(Status::not_found(format!(
                "controller_id {id}: no such controller"
            )));
        };
        let prep = self
            .tuning_work(move || {
                let ctrl = tuning::tune(&record.plant, &record.spec).map_err(tuning_status)?;
                Prepared::new(Arc::new(ctrl)).map_err(session_status)
            })
            .await?;
        let prep = Arc::new(prep);
        self.cache.insert(id.to_string(), Arc::clone(&prep));
        Ok(prep)
    }

    fn step_once(
        &self,
        req: &pb::StepRequest,
        token: Option<&str>,
    ) -> Result<pb::StepResponse, Status> {
        self.step_context().step(req, token)
    }
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl LtrMpc for LtrMpcService {
    async fn tune(
        &self,
        request: Request<pb::TuneRequest>,
    ) -> Result<Response<pb::TuneResponse>, Status> {
        let limits = self.config.limits.clone();
        let req = request.into_inner();
        let (plant, spec) = convert::tune_request(&req, &limits)?;
        let id = controller_id(&plant, &spec);
        if let Some(p) = self.cache.get(&id) {
            return Ok(Response::new(convert::tune_response(&id, &p.controller)));
        }
        let store = Arc::clone(&self.store);
        let id2 = id.clone();
        let prep: Prepared = self
            .tuning_work(move || {
                let ctrl = tuning::tune(&plant, &spec).map_err(tuning_status)?;
                let prep = Prepared::new(Arc::new(ctrl)).map_err(session_status)?;
                store.put(&id2, &plant, &spec).map_err(store_status)?;
                Ok(prep)
            })
            .await?;
        let resp = convert::tune_response(&id, &prep.controller);
        self.cache.insert(id.clone(), Arc::new(prep));
        tracing::info!(controller_id = %id, "tuned");
        Ok(Response::new(resp))
    }

    async fn get_controller(
        &self,
        request: Request<pb::GetControllerRequest>,
    ) -> Result<Response<pb::TuneResponse>, Status> {
        let id = request.into_inner().controller_id;
        if id.is_empty() {
            return Err(convert::invalid("controller_id", "required"));
        }
        let prep = self.prepared(&id).await?;
        Ok(Response::new(convert::tune_response(&id, &prep.controller)))
    }

    async fn open_session(
        &self,
        request: Request<pb::OpenSessionRequest>,
    ) -> Result<Response<pb::OpenSessionResponse>, Status> {
        let owner = self.owner(&request);
        let req = request.into_inner();
        if req.controller_id.is_empty() {
            return Err(convert::invalid("controller_id", "required"));
        }
        let solver = solver_from(req.solver, "solver")?.unwrap_or(SolverKind::UnconstrainedLs);
        let prep = self.prepared(&req.controller_id).await?;
        let limits = &self.config.limits;
        check_qp_size(&prep.controller, solver, limits)?;
        let bytes = solver_bytes(&prep.controller, solver);
        let session = Session::open(prep, solver, &req.initial_state, &req.previous_input)
            .map_err(session_status)?;
        let id = self
            .sessions
            .insert(
                session,
                owner,
                self.config.max_sessions,
                bytes,
                limits.max_session_bytes,
            )
            .map_err(|full| match full {
                Full::Sessions => Status::resource_exhausted(format!(
                    "{} sessions are open (the limit); close one first",
                    self.config.max_sessions
                )),
                Full::Memory => memory_exhausted(bytes, limits),
            })?;
        Ok(Response::new(pb::OpenSessionResponse { session_id: id }))
    }

    async fn step(
        &self,
        request: Request<pb::StepRequest>,
    ) -> Result<Response<pb::StepResponse>, Status> {
        let owner = self.owner(&request);
        let req = request.into_inner();
        self.step_once(&req, owner.as_deref()).map(Response::new)
    }

    type ControlStream = BoxStream<pb::StepResponse>;

    async fn control(
        &self,
        request: Request<Streaming<pb::StepRequest>>,
    ) -> Result<Response<Self::ControlStream>, Status> {
        let owner = self.owner(&request);
        let inbound = request.into_inner();
        // The steps run as the response stream is polled: no task or channel between the
        // request and the response of a step.
        Ok(Response::new(Box::pin(ControlSteps {
            inbound,
            ctx: self.step_context(),
            owner,
            bound: None,
            entry: None,
            done: false,
        })))
    }

    async fn close_session(
        &self,
        request: Request<pb::CloseSessionRequest>,
    ) -> Result<Response<pb::CloseSessionResponse>, Status> {
        let owner = self.owner(&request);
        let id = request.into_inner().session_id;
        if self.sessions.remove(&id, owner.as_deref()) {
            Ok(Response::new(pb::CloseSessionResponse {}))
        } else {
            Err(Status::not_found(format!(
                "session_id {id}: no such session"
            )))
        }
    }

    type StudyStream = BoxStream<pb::StudyUpdate>;

    async fn study(
        &self,
        request: Request<pb::StudyRequest>,
    ) -> Result<Response<Self::StudyStream>, Status> {
        let req = request.into_inner();
        if req.controller_id.is_empty() {
            return Err(convert::invalid("controller_id", "required"));
        }
        let prep = self.prepared(&req.controller_id).await?;
        let limits = &self.config.limits;
        let job = study::study_request(&req, &prep.controller, limits)?;
        let slot = self.studies.try_start()?;
        let updates = study::spawn(
            job,
            slot,
            self.config.study_timeout,
            limits.max_report_bytes,
        );
        Ok(Response::new(Box::pin(updates)))
    }
}

/// A QP solver on a controller larger than `max_qp_decision_variables` is refused.
fn check_qp_size(
    ctrl: &tuning::TunedController,
    solver: SolverKind,
    limits: &Limits,
) -> Result<(), Status> {
    let n = ctrl.spec.horizon.saturating_mul(ctrl.plant.b.ncols());
    if solver != SolverKind::UnconstrainedLs && n > limits.max_qp_decision_variables {
        return Err(convert::invalid(
            "solver",
            format!(
                "this controller has N·m = {n} decision variables, over the limit of {} for a QP \
                 solver; use SOLVER_UNCONSTRAINED_LS",
                limits.max_qp_decision_variables
            ),
        ));
    }
    Ok(())
}

/// Estimated memory of `solver` in one session of `ctrl` (see [`limits::session_bytes`]).
fn solver_bytes(ctrl: &tuning::TunedController, solver: SolverKind) -> u64 {
    let plant = &ctrl.plant;
    limits::session_bytes(
        ctrl.observer.a_nk.nrows() + ctrl.observer.a_dk.nrows(),
        plant.b.ncols(),
        plant.c_control.nrows().max(plant.c_meas.nrows()),
        ctrl.spec.horizon,
        solver != SolverKind::UnconstrainedLs,
    )
}

fn memory_exhausted(bytes: u64, limits: &Limits) -> Status {
    Status::resource_exhausted(format!(
        "open sessions use the session memory budget of {} MiB (this one needs about {:.1} MiB); \
         close one first",
        limits.max_session_bytes >> 20,
        bytes as f64 / (1u64 << 20) as f64
    ))
}

/// What a streaming task needs to run steps.
struct StepContext {
    sessions: Arc<Sessions>,
    limits: Limits,
}

impl StepContext {
    fn lookup(
        &self,
        req: &pb::StepRequest,
        token: Option<&str>,
    ) -> Result<Arc<sessions::Entry>, Status> {
        self.sessions.get(&req.session_id, token).ok_or_else(|| {
            Status::not_found(format!("session_id {}: no such session", req.session_id))
        })
    }

    fn step(&self, req: &pb::StepRequest, token: Option<&str>) -> Result<pb::StepResponse, Status> {
        let entry = self.lookup(req, token)?;
        self.step_entry(&entry, req)
    }

    fn step_entry(
        &self,
        entry: &sessions::Entry,
        req: &pb::StepRequest,
    ) -> Result<pb::StepResponse, Status> {
        if entry.is_closed() {
            return Err(Status::not_found(format!(
                "session_id {}: no such session (it was closed or expired)",
                req.session_id
            )));
        }
        let solver = solver_from(req.solver, "solver")?;
        guarded(|| {
            let mut s = entry.session.lock().unwrap_or_else(|p| p.into_inner());
            let kind = solver.unwrap_or(s.solver());
            if !entry.is_charged(kind) {
                check_qp_size(s.controller(), kind, &self.limits)?;
                let bytes = solver_bytes(s.controller(), kind);
                if !self
                    .sessions
                    .charge(entry, kind, bytes, self.limits.max_session_bytes)
                {
                    return Err(memory_exhausted(bytes, &self.limits));
                }
            }
            let out = s
                .step(req.sequence, &req.y_measured, &req.reference, solver)
                .map_err(session_status)?;
            *entry.touched.lock().unwrap_or_else(|p| p.into_inner()) = s.last_used();
            Ok(step_response(out))
        })
    }
}

/// The response stream of `Control`: each inbound step request is answered in order as it
/// arrives. The stream is bound to the session of its first message; when it ends (the client
/// finished, went away, or the session is gone) the session is closed.
struct ControlSteps {
    inbound: Streaming<pb::StepRequest>,
    ctx: StepContext,
    owner: Option<String>,
    bound: Option<String>,
    entry: Option<Arc<sessions::Entry>>,
    done: bool,
}

impl ControlSteps {
    /// Answer one step request of the stream.
    fn answer(&mut self, req: &pb::StepRequest) -> Result<pb::StepResponse, Status> {
        match &self.bound {
            None => self.bound = Some(req.session_id.clone()),
            Some(id) if *id != req.session_id => {
                return Err(convert::invalid(
                    "session_id",
                    "one session per stream: this stream is bound to another session",
                ))
            }
            Some(_) => {}
        }
        if self.entry.is_none() {
            self.entry = Some(self.ctx.lookup(req, self.owner.as_deref())?);
        }
        match &self.entry {
            Some(e) => self.ctx.step_entry(e, req),
            None => Err(Status::internal("session lookup failed")),
        }
    }
}

impl Stream for ControlSteps {
    type Item = Result<pb::StepResponse, Status>;

    fn poll_next(
        mut self: Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Self::Item>> {
        use std::task::Poll;
        if self.done {
            return Poll::Ready(None);
        }
        match Pin::new(&mut self.inbound).poll_next(cx) {
            Poll::Pending => Poll::Pending,
            // The client finished or went away.
            Poll::Ready(None) | Poll::Ready(Some(Err(_))) => {
                self.done = true;
                Poll::Ready(None)
            }
            Poll::Ready(Some(Ok(req))) => {
                let resp = self.answer(&req);
                if matches!(&resp, Err(s) if s.code() == tonic::Code::NotFound) {
                    self.done = true;
                }
                Poll::Ready(Some(resp))
            }
        }
    }
}

impl Drop for ControlSteps {
    fn drop(&mut self) {
        // The stream ended or the client dropped: its session is freed.
        if let Some(id) = &self.bound {
            self.ctx.sessions.remove(id, self.owner.as_deref());
        }
    }
}

/// Bearer-token check for every RPC but health. The SHA-256 digests of the given and of every
/// accepted token are compared in constant time (the digests have one length, so neither the
/// length of a token nor which one matched shows in the timing).
#[derive(Clone)]
pub struct Auth {
    /// Digests of the accepted tokens; `None`: no authentication.
    digests: Option<Arc<[[u8; 32]]>>,
}

impl Auth {
    /// Accept the comma-separated tokens of `token` (empty entries ignored); `None` or no token:
    /// every call passes.
    pub fn new(token: Option<&str>) -> Self {
        let digests: Vec<[u8; 32]> = token
            .map(|t| {
                t.split(',')
                    .map(str::trim)
                    .filter(|t| !t.is_empty())
                    .map(|t| Self::digest(t.as_bytes()))
                    .collect()
            })
            .unwrap_or_default();
        Self {
            digests: (!digests.is_empty()).then(|| Arc::from(digests)),
        }
    }

    fn digest(b: &[u8]) -> [u8; 32] {
        <sha2::Sha256 as sha2::Digest>::digest(b).into()
    }

    /// True when `given` is one of the accepted tokens (always true without authentication).
    pub fn accepts(&self, given: Option<&str>) -> bool {
        use subtle::ConstantTimeEq;
        let Some(digests) = &self.digests else {
            return true;
        };
        let Some(given) = given else { return false };
        let d = Self::digest(given.as_bytes());
        let mut ok = subtle::Choice::from(0u8);
        for e in digests.iter() {
            ok |= d.ct_eq(e);
        }
        bool::from(ok)
    }
}

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        if self.digests.is_none() {
            return Ok(req);
        }
        let given = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        if self.accepts(given) {
            Ok(req)
        } else {
            Err(Status::unauthenticated("missing or wrong bearer token"))
        }
    }
}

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
    health_reporter
        .set_serving::<LtrMpcServer<LtrMpcService>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(ltrmpc_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let auth = Auth::new(config.token.as_deref());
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
    let mut builder = tonic::transport::Server::builder();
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
