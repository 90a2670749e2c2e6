//! The gRPC adapter: the only module that knows protobuf. Requests are validated and converted to
//! domain types in `convert`; the numerical modules never see a proto type.
//!
//! This module holds the service type and its RPC handlers; the configuration is in `config`,
//! authentication in `auth`, one control step in `step`, the `Control` stream in `control`, the
//! `Study` RPC in `study` and the serve loop in `serve`.

mod auth;
pub mod cache;
mod config;
mod control;
pub mod convert;
mod error;
pub mod limits;
mod metrics;
mod persist;
mod serve;
pub mod sessions;
mod status;
mod step;
pub mod study;

use std::collections::HashMap;
use std::pin::Pin;
use std::sync::Arc;

use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

pub use auth::{Auth, TokenError};
pub use config::{ServerConfig, TlsConfig};
pub use error::ServeError;
pub use limits::Limits;
pub use metrics::{serve_metrics, Metrics};
pub use serve::{
    bind, bind_unix, serve_service, serve_service_unix, serve_with_shutdown, ListenAddr,
};

use crate::store::{controller_id, ControllerStore, PostgresStore, Store, StoreLocation};
use cache::ControllerCache;
use control::ControlSteps;
use ltrmpc::deadline::Deadline;
use ltrmpc::session::{Prepared, Session, SolverKind};
use ltrmpc::tuning;
use metrics::{MetricsHandle, StoreOp};
use persist::Persistence;
use sessions::{Full, NewSession, Sessions};
use status::{blocking, session_status, tuning_status, StoreHealth};
use step::{check_qp_size, memory_exhausted, solver_bytes, solver_from, StepContext};

/// The `ltrmpc.v1.LtrMpc` service.
#[derive(Debug)]
pub struct LtrMpcService {
    config: ServerConfig,
    store: Arc<dyn ControllerStore>,
    cache: Arc<ControllerCache>,
    sessions: Arc<Sessions>,
    studies: Arc<study::Studies>,
    tune_permits: Arc<tokio::sync::Semaphore>,
    /// Tunings in flight by controller id: identical concurrent requests share one.
    inflight: std::sync::Mutex<HashMap<String, Arc<Inflight>>>,
    /// Tunings started (each `Tune` or re-tuning that ran the method, not one served from the
    /// cache or shared with an identical one in flight).
    tunings: Arc<std::sync::atomic::AtomicU64>,
    /// The store's health (a failed write: `NOT_SERVING` until the store is reopened).
    store_health: Arc<StoreHealth>,
    /// The Prometheus metrics, when enabled ([`Self::enable_metrics`]).
    metrics: MetricsHandle,
    /// Session persistence (`--persist-sessions-every`), if on.
    persist: Option<Persistence>,
}

/// The shared result of one tuning in flight.
type Inflight = tokio::sync::OnceCell<Result<Arc<Prepared>, Status>>;

impl LtrMpcService {
    /// A service with the given configuration, opening the store (`config.store`: the redb file
    /// under `data_dir`, checked — corrupt records are logged and never served — or PostgreSQL,
    /// migrated); refused when `config.token` is set but yields no usable token.
    pub fn new(config: ServerConfig) -> Result<Self, ServeError> {
        Auth::new(config.token.as_deref())?;
        let store: Arc<dyn ControllerStore> = match &config.store {
            StoreLocation::Embedded => Arc::new(Store::open_checked(&config.data_dir)?),
            StoreLocation::Postgres(url) => Arc::new(PostgresStore::connect(url)?),
        };
        let permits = config.tune_concurrency.max(1);
        let persist = config.persist_sessions_every.map(|every| Persistence {
            store: Arc::clone(&store),
            every: every.max(1),
        });
        Ok(Self {
            persist,
            store_health: StoreHealth::new(Arc::clone(&store)),
            store,
            cache: Arc::new(ControllerCache::new(config.max_cache_bytes)),
            sessions: Arc::new(Sessions::default()),
            studies: Arc::new(study::Studies::new(config.max_studies)),
            config,
            tune_permits: Arc::new(tokio::sync::Semaphore::new(permits)),
            inflight: std::sync::Mutex::new(HashMap::new()),
            tunings: Arc::default(),
            metrics: MetricsHandle::default(),
        })
    }

    /// Turn on the Prometheus metrics of this service and return them (serve them with
    /// [`serve_metrics`]); without this call the service keeps none.
    pub fn enable_metrics(&mut self) -> Result<Arc<Metrics>, ServeError> {
        let m = Arc::new(Metrics::new(Arc::clone(&self.sessions))?);
        self.metrics = MetricsHandle(Some(Arc::clone(&m)));
        Ok(m)
    }

    /// Studies holding a slot now: running, or their report not yet delivered.
    pub fn running_studies(&self) -> usize {
        self.studies.running()
    }

    /// The study slots (running studies and undelivered reports), shared with the service.
    pub fn studies(&self) -> Arc<study::Studies> {
        Arc::clone(&self.studies)
    }

    /// Report the health of the ltrmpc service to `reporter` (`NOT_SERVING` while the store is
    /// being reopened after a failed write).
    pub fn attach_health(&self, reporter: tonic_health::server::HealthReporter) {
        self.store_health.attach(reporter);
    }

    /// The session table (for the expiry task).
    pub fn sessions(&self) -> Arc<Sessions> {
        Arc::clone(&self.sessions)
    }

    /// Tunings running now (holding a permit).
    pub fn tunings_in_flight(&self) -> usize {
        self.config
            .tune_concurrency
            .max(1)
            .saturating_sub(self.tune_permits.available_permits())
    }

    /// Tunings started since the service was created.
    pub fn tunings_started(&self) -> u64 {
        self.tunings.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The controllers in the cache (for tests and operators).
    pub fn cache(&self) -> &ControllerCache {
        &self.cache
    }

    /// Run a tuning `f` on the blocking pool, at most `tune_concurrency` at once, answering
    /// `DEADLINE_EXCEEDED` after `tune_timeout` (waiting included). `f` gets that deadline and
    /// stops at it (`tuning::tune_by`), so a tuning past its deadline frees its permit within one
    /// stage; the permit is held until then, so the memory of tunings in flight stays bounded.
    async fn tuning_work<T, F>(&self, f: F) -> Result<T, Status>
    where
        T: Send + 'static,
        F: FnOnce(Deadline) -> Result<T, Status> + Send + 'static,
    {
        let timeout = self.config.tune_timeout;
        let deadline = Deadline::after(timeout);
        let permits = Arc::clone(&self.tune_permits);
        let started = Arc::clone(&self.tunings);
        let metrics = self.metrics.clone();
        let work = async move {
            let permit = permits
                .acquire_owned()
                .await
                .map_err(|_| Status::unavailable("the server is shutting down"))?;
            blocking(move || {
                started.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let r = metrics.tuning(|| f(deadline));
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
            metrics: self.metrics.clone(),
            persist: self.persist.clone(),
        }
    }

    /// The tenant of a request: its bearer token when the server authenticates, else none.
    fn owner<T>(&self, req: &Request<T>) -> Option<String> {
        auth::tenant(self.config.token.as_deref(), req)
    }

    /// The prepared controller of `id`: from the cache, else from the tuning of `id` in flight,
    /// else by `work` (run by [`Self::tuning_work`]) — so identical concurrent requests tune once
    /// and share the answer, failures included. A success is cached.
    async fn coalesced<F>(&self, id: &str, work: F) -> Result<Arc<Prepared>, Status>
    where
        F: FnOnce(Deadline) -> Result<Prepared, Status> + Send + 'static,
    {
        if let Some(p) = self.cache.get(id) {
            return Ok(p);
        }
        let cell = {
            let mut inflight = self.inflight.lock().unwrap_or_else(|p| p.into_inner());
            Arc::clone(inflight.entry(id.to_string()).or_default())
        };
        let result = cell
            .get_or_init(|| async {
                let r = self.tuning_work(work).await.map(Arc::new);
                if let Ok(p) = &r {
                    self.cache.insert(id.to_string(), Arc::clone(p));
                }
                r
            })
            .await
            .clone();
        let mut inflight = self.inflight.lock().unwrap_or_else(|p| p.into_inner());
        if inflight.get(id).is_some_and(|c| Arc::ptr_eq(c, &cell)) {
            inflight.remove(id);
        }
        result
    }

    /// The prepared controller of `id`: from the cache, or re-tuned from the store.
    async fn prepared(&self, id: &str) -> Result<Arc<Prepared>, Status> {
        if let Some(p) = self.cache.get(id) {
            return Ok(p);
        }
        let store = Arc::clone(&self.store);
        let id_owned = id.to_string();
        let metrics = self.metrics.clone();
        let get = move || Ok(metrics.store(StoreOp::Get, || store.get(&id_owned)));
        let record = match blocking(get).await? {
            Ok(r) => r,
            Err(e) => return Err(self.store_health.status(e).await),
        };
        let Some(record) = record else {
            return Err(Status::not_found(format!(
                "controller_id {}: no such controller",
                convert::echo(id)
            )));
        };
        self.coalesced(id, move |deadline| {
            let ctrl =
                tuning::tune_by(&record.plant, &record.spec, deadline).map_err(tuning_status)?;
            Prepared::new(Arc::new(ctrl)).map_err(session_status)
        })
        .await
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
        // After a failed store write no tuning runs until the store is reopened.
        self.store_health.writable()?;
        let store = Arc::clone(&self.store);
        let id2 = id.clone();
        // A failed write, kept for the health below (the work runs on the blocking pool).
        let failed = Arc::new(std::sync::Mutex::new(None));
        let failed2 = Arc::clone(&failed);
        let metrics = self.metrics.clone();
        let result = self
            .coalesced(&id, move |deadline| {
                let ctrl = tuning::tune_by(&plant, &spec, deadline).map_err(tuning_status)?;
                let prep = Prepared::new(Arc::new(ctrl)).map_err(session_status)?;
                if let Err(e) = metrics.store(StoreOp::Put, || store.put(&id2, &plant, &spec)) {
                    let status = Status::unavailable(format!("the controller was not stored: {e}"));
                    *failed2.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                    return Err(status);
                }
                tracing::info!(controller_id = %id2, "tuned");
                Ok(prep)
            })
            .await;
        let write_error = failed.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(e) = write_error {
            return Err(self.store_health.status(e).await);
        }
        let prep = result?;
        Ok(Response::new(convert::tune_response(&id, &prep.controller)))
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
        let resumed = if req.resume_from.is_empty() {
            None
        } else {
            let store = Arc::clone(&self.store);
            let id = req.resume_from.clone();
            let record = match blocking(move || Ok(store.get_session(&id))).await? {
                Ok(r) => r,
                Err(e) => return Err(self.store_health.status(e).await),
            };
            Some(persist::resumed(&req, record, owner.as_deref())?)
        };
        let controller_id = resumed
            .as_ref()
            .map_or(&req.controller_id, |r| &r.controller_id)
            .clone();
        if controller_id.is_empty() {
            return Err(convert::invalid("controller_id", "required"));
        }
        let solver = match &resumed {
            Some(r) => r.state.solver,
            None => solver_from(req.solver, "solver")?.unwrap_or(SolverKind::UnconstrainedLs),
        };
        let prep = self.prepared(&controller_id).await?;
        let limits = &self.config.limits;
        check_qp_size(&prep.controller, solver, limits)?;
        let bytes = solver_bytes(&prep.controller, solver);
        let session = match &resumed {
            Some(r) => Session::resume(prep, &r.state),
            None => Session::open(prep, solver, &req.initial_state, &req.previous_input),
        }
        .map_err(session_status)?;
        let next_sequence = session.next_sequence();
        let new = NewSession {
            session,
            owner: owner.clone(),
            controller_id,
            id: resumed.as_ref().map(|_| req.resume_from.clone()),
        };
        let id = self
            .sessions
            .insert(
                new,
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
        if let (Some(p), Some(entry)) = (&self.persist, self.sessions.get(&id, owner.as_deref())) {
            if let Some(r) = &resumed {
                entry
                    .persisted
                    .store(next_sequence, std::sync::atomic::Ordering::Release);
                if let Some(last) = &r.last_step {
                    persist::keep_answer(&entry, last);
                }
            } else {
                // A new session is stored at once: resumable from its first step.
                let (p, id2, entry2) = (p.clone(), id.clone(), Arc::clone(&entry));
                let saved = blocking(move || {
                    let s = entry2.session.lock().unwrap_or_else(|e| e.into_inner());
                    Ok(p.save(&id2, &entry2, &s))
                })
                .await?;
                if let Err(e) = saved {
                    self.sessions.remove(&id, owner.as_deref());
                    return Err(self.store_health.status(e).await);
                }
            }
        }
        Ok(Response::new(pb::OpenSessionResponse {
            session_id: id,
            next_sequence,
            last_step: resumed.and_then(|r| r.last_step),
        }))
    }

    async fn step(
        &self,
        request: Request<pb::StepRequest>,
    ) -> Result<Response<pb::StepResponse>, Status> {
        let owner = self.owner(&request);
        let req = request.into_inner();
        // A QP step runs on the blocking pool, the unconstrained law in place.
        self.step_context()
            .step(req, owner.as_deref())
            .await
            .map(Response::new)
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
        Ok(Response::new(Box::pin(ControlSteps::new(
            inbound,
            self.step_context(),
            owner,
        ))))
    }

    async fn close_session(
        &self,
        request: Request<pb::CloseSessionRequest>,
    ) -> Result<Response<pb::CloseSessionResponse>, Status> {
        let owner = self.owner(&request);
        let id = request.into_inner().session_id;
        if let Some(entry) = self.sessions.remove(&id, owner.as_deref()) {
            if let Some(p) = self.persist.clone() {
                // The session's last state is stored before the close is answered.
                let saved = blocking(move || {
                    let s = entry.session.lock().unwrap_or_else(|e| e.into_inner());
                    Ok(p.save(&id, &entry, &s))
                })
                .await?;
                if let Err(e) = saved {
                    return Err(self.store_health.status(e).await);
                }
            }
            Ok(Response::new(pb::CloseSessionResponse {}))
        } else {
            Err(Status::not_found(format!(
                "session_id {}: no such session",
                convert::echo(&id)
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
        let kind = job.kind();
        let updates = study::spawn(
            job,
            slot,
            self.config.study_timeout,
            limits.max_report_bytes,
            self.config.study_delivery_timeout,
        );
        // The delivery holds the slot until the report is delivered (serve's `DeliveryService`).
        let delivery = updates.delivery();
        let updates = self.metrics.study(kind, updates);
        let mut resp = Response::new(Box::pin(updates) as Self::StudyStream);
        resp.extensions_mut().insert(delivery);
        Ok(resp)
    }
}
