//! The client side of failover: a [`ResumableSession`] runs one session's steps over a `Control`
//! stream and, when the stream breaks (its replica died, the proxy reset it) or the session is not
//! on the replica reached, reopens it with `OpenSessionRequest.resume_from` — on the next of its
//! server URLs, or through a proxy on whichever replica that routes to — and continues.
//!
//! The servers must share a store and persist sessions (`--persist-sessions-every K`). A resume
//! answers the sequence the session expects next, `n`, and the last persisted answer. With `r`
//! the last sequence answered here: `n = r + 2` means the server took the step in flight and its
//! answer is the persisted one; `n ≤ r + 1` means the steps `n..=r` are sent again (each answer
//! checked bit-for-bit against the one already received, then dropped) before the step in flight.
//! So no step is lost or duplicated; the last `K` steps are kept for that replay.
//!
//! Every call carries the session id in the `x-ltrmpc-session` header, for a proxy's affinity
//! (nginx: `hash $http_x_ltrmpc_session consistent`), so one session's calls reach one replica.

use std::collections::VecDeque;
use std::time::Duration;

use ltrmpc_proto::v1 as pb;
use tonic::{Code, Request};

use crate::{Client, ClientError, ClientTls};

/// The header naming the session of a call (for a proxy's affinity).
pub const SESSION_HEADER: &str = "x-ltrmpc-session";

/// Most resumes in a row without a step answered before [`ResumableSession::step`] gives up.
const MAX_ATTEMPTS: u32 = 20;

/// Errors of a resumable session beyond a plain [`ClientError`].
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// A call failed for a reason a resume does not cure.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// The server resumed at a sequence this client cannot continue from.
    #[error("session {session}: resumed at sequence {resumed}, but {answered} is the last answered here and only the last {kept} steps are kept")]
    Gap {
        /// The session id.
        session: String,
        /// The sequence the server expects.
        resumed: u64,
        /// The last sequence answered here.
        answered: u64,
        /// Steps kept for a replay.
        kept: usize,
    },
    /// A replayed step was answered differently than the first time.
    #[error("session {session}: step {sequence} replayed after a resume answered differently")]
    Mismatch {
        /// The session id.
        session: String,
        /// Its sequence.
        sequence: u64,
    },
    /// No server took the session within the attempts.
    #[error("session {session}: no server resumed it after {attempts} attempts: {last}")]
    Exhausted {
        /// The session id.
        session: String,
        /// Attempts made.
        attempts: u32,
        /// The last error.
        last: String,
    },
}

type Stream = (
    tokio::sync::mpsc::Sender<pb::StepRequest>,
    tonic::Streaming<pb::StepResponse>,
);

/// One session that survives the loss of its replica (see the module doc).
pub struct ResumableSession {
    urls: Vec<String>,
    token: Option<String>,
    tls: Option<ClientTls>,
    /// The URL in use.
    at: usize,
    client: Client,
    session_id: String,
    stream: Option<Stream>,
    /// The last steps and their answers, for a replay.
    kept: VecDeque<(pb::StepRequest, pb::StepResponse)>,
    keep: usize,
    /// The last sequence answered.
    answered: u64,
    /// The last sequence answered at each resume.
    resumed_at: Vec<u64>,
}

/// A request carrying the session header.
fn with_session<T>(msg: T, session: &str) -> Request<T> {
    let mut req = Request::new(msg);
    if let Ok(v) = session.parse() {
        req.metadata_mut().insert(SESSION_HEADER, v);
    }
    req
}

/// An `INTERNAL` status that is a broken transport, not the server: an HTTP/2 failure, or a
/// proxy's gateway error page (nginx answers 502 for a stream whose replica died).
fn transport_failure(message: &str) -> bool {
    [
        "h2 protocol error",
        "protocol error",
        "Bad Gateway",
        "Service Unavailable",
        "Gateway Timeout",
    ]
    .iter()
    .any(|m| message.contains(m))
}

/// Whether `e` is cured by a resume: the connection or stream broke, the replica is unavailable,
/// or the session is not on the replica reached.
fn resumable(e: &tonic::Status) -> bool {
    // A replica holding an older copy of the session than the store (it lost the session's
    // stream to another replica): a resume replaces that copy.
    let stale = e.code() == Code::FailedPrecondition
        && e.message().contains("is not the next step of this session");
    stale
        || matches!(
            e.code(),
            Code::Unavailable | Code::Unknown | Code::Cancelled | Code::Aborted | Code::NotFound
        )
        || (e.code() == Code::Internal && transport_failure(e.message()))
}

/// Bit-for-bit equality of two answers' numbers.
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl ResumableSession {
    /// Open a session of `controller_id` with `solver` on the first of `urls` that answers,
    /// keeping the last `keep` steps for a replay (at least the servers' `K`).
    pub async fn open(
        urls: &[String],
        token: Option<&str>,
        controller_id: &str,
        solver: pb::Solver,
        keep: usize,
    ) -> Result<Self, ResumeError> {
        Self::open_with(urls, token, None, controller_id, solver, keep).await
    }

    /// As [`ResumableSession::open`], with TLS settings for `https://` URLs.
    pub async fn open_with(
        urls: &[String],
        token: Option<&str>,
        tls: Option<&ClientTls>,
        controller_id: &str,
        solver: pb::Solver,
        keep: usize,
    ) -> Result<Self, ResumeError> {
        let mut last = String::from("no server URL");
        for (at, url) in urls.iter().enumerate() {
            let mut client = match Client::connect_with(url, token, tls).await {
                Ok(c) => c,
                Err(e) => {
                    last = e.to_string();
                    continue;
                }
            };
            let req = pb::OpenSessionRequest {
                controller_id: controller_id.to_string(),
                solver: solver as i32,
                ..Default::default()
            };
            match client.raw().open_session(req).await {
                Ok(r) => {
                    return Ok(Self {
                        urls: urls.to_vec(),
                        token: token.map(String::from),
                        tls: tls.cloned(),
                        at,
                        client,
                        session_id: r.into_inner().session_id,
                        stream: None,
                        kept: VecDeque::new(),
                        keep: keep.max(1),
                        answered: 0,
                        resumed_at: Vec::new(),
                    })
                }
                Err(e) if resumable(&e) => last = e.to_string(),
                Err(e) => return Err(ClientError::from(e).into()),
            }
        }
        Err(ResumeError::Exhausted {
            session: String::new(),
            attempts: urls.len() as u32,
            last,
        })
    }

    /// The session id (the same on every replica).
    pub fn session_id(&self) -> &str {
        &self.session_id
    }

    /// How many times the session was resumed.
    pub fn resumes(&self) -> usize {
        self.resumed_at.len()
    }

    /// The last sequence answered at each resume (0: before the first step, e.g. when a proxy
    /// routed the first stream to another replica than the open).
    pub fn resumed_at(&self) -> &[u64] {
        &self.resumed_at
    }

    /// The last sequence answered.
    pub fn answered(&self) -> u64 {
        self.answered
    }

    /// Take the next step: `req`'s session id and sequence are set here. Resumes the session as
    /// often as needed (at most [`MAX_ATTEMPTS`] times in a row).
    pub async fn step(
        &mut self,
        mut req: pb::StepRequest,
    ) -> Result<pb::StepResponse, ResumeError> {
        req.session_id = self.session_id.clone();
        req.sequence = self.answered + 1;
        let mut last = String::new();
        for attempt in 0..MAX_ATTEMPTS {
            if attempt > 0 {
                match self.resume().await {
                    Ok(Some(resp)) => return Ok(self.answer(req, resp)),
                    Ok(None) => {}
                    Err(ResumeError::Client(ClientError::Status(s))) if resumable(&s) => {
                        last = s.to_string();
                        self.backoff(attempt).await;
                        continue;
                    }
                    Err(ResumeError::Client(ClientError::Connect { url, source })) => {
                        last = format!("{url}: {source}");
                        self.backoff(attempt).await;
                        continue;
                    }
                    Err(e) => return Err(e),
                }
            }
            match self.send(req.clone()).await {
                Ok(resp) => return Ok(self.answer(req, resp)),
                Err(s) if resumable(&s) => {
                    last = s.to_string();
                    self.stream = None;
                }
                Err(s) => return Err(ClientError::from(s).into()),
            }
        }
        Err(ResumeError::Exhausted {
            session: self.session_id.clone(),
            attempts: MAX_ATTEMPTS,
            last,
        })
    }

    /// Close the stream (the server persists the session's last state and closes it).
    pub async fn finish(mut self) {
        if let Some((tx, mut rx)) = self.stream.take() {
            drop(tx);
            while let Ok(Some(_)) = rx.message().await {}
        }
    }

    async fn backoff(&mut self, attempt: u32) {
        // The next URL, and a growing pause while no replica has taken over yet.
        self.at = (self.at + 1) % self.urls.len().max(1);
        tokio::time::sleep(Duration::from_millis(20 * u64::from(attempt.min(10)))).await;
    }

    fn answer(&mut self, req: pb::StepRequest, resp: pb::StepResponse) -> pb::StepResponse {
        self.answered = req.sequence;
        self.kept.push_back((req, resp.clone()));
        while self.kept.len() > self.keep {
            self.kept.pop_front();
        }
        resp
    }

    /// One step over the stream (opened if need be).
    async fn send(&mut self, req: pb::StepRequest) -> Result<pb::StepResponse, tonic::Status> {
        if self.stream.is_none() {
            let (tx, rx) = tokio::sync::mpsc::channel(4);
            let inbound = tokio_stream::wrappers::ReceiverStream::new(rx);
            let resp = self
                .client
                .raw()
                .control(with_session(inbound, &self.session_id))
                .await?
                .into_inner();
            self.stream = Some((tx, resp));
        }
        let Some((tx, rx)) = self.stream.as_mut() else {
            return Err(tonic::Status::unavailable("no stream"));
        };
        if tx.send(req).await.is_err() {
            self.stream = None;
            return Err(tonic::Status::unavailable("the stream closed"));
        }
        match rx.message().await {
            Ok(Some(resp)) => Ok(resp),
            Ok(None) => {
                self.stream = None;
                Err(tonic::Status::unavailable("the stream ended"))
            }
            Err(s) => {
                self.stream = None;
                Err(s)
            }
        }
    }

    /// Reopen the session with `resume_from` and replay what the server lacks; `Some(answer)`
    /// when the server had taken the step in flight (its persisted answer).
    async fn resume(&mut self) -> Result<Option<pb::StepResponse>, ResumeError> {
        self.stream = None;
        let url = &self.urls[self.at % self.urls.len().max(1)];
        self.client = Client::connect_with(url, self.token.as_deref(), self.tls.as_ref()).await?;
        let req = pb::OpenSessionRequest {
            resume_from: self.session_id.clone(),
            ..Default::default()
        };
        let opened = self
            .client
            .raw()
            .open_session(with_session(req, &self.session_id))
            .await
            .map_err(ClientError::from)?
            .into_inner();
        self.resumed_at.push(self.answered);
        let n = opened.next_sequence;
        let r = self.answered;
        if n == r + 2 {
            // The step in flight was taken: its answer is the persisted one.
            return match opened.last_step {
                Some(last) if last.sequence == r + 1 => Ok(Some(last)),
                _ => Err(ResumeError::Gap {
                    session: self.session_id.clone(),
                    resumed: n,
                    answered: r,
                    kept: self.kept.len(),
                }),
            };
        }
        let oldest = self.kept.front().map_or(r + 1, |(q, _)| q.sequence);
        if n > r + 2 || n < oldest {
            return Err(ResumeError::Gap {
                session: self.session_id.clone(),
                resumed: n,
                answered: r,
                kept: self.kept.len(),
            });
        }
        let replay: Vec<_> = self
            .kept
            .iter()
            .filter(|(q, _)| q.sequence >= n)
            .cloned()
            .collect();
        for (q, first) in replay {
            let again = self.send(q.clone()).await.map_err(ClientError::from)?;
            if !same_bits(&again.u, &first.u)
                || !same_bits(&again.state_estimate, &first.state_estimate)
            {
                return Err(ResumeError::Mismatch {
                    session: self.session_id.clone(),
                    sequence: q.sequence,
                });
            }
        }
        Ok(None)
    }
}
