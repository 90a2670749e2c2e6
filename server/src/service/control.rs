//! The bidirectional `Control` stream: the steps of one session, answered in order as the response
//! stream is polled.
//!
//! An unconstrained step runs in place (microseconds); a QP step runs on the blocking pool and the
//! stream waits for it without holding an async worker. Every message takes one unit of tokio's
//! cooperative budget, so a stream whose requests are queued still yields to the other tasks of its
//! worker (a health check, other streams) every budget's worth of messages.
//!
//! How the stream ends decides what happens to its session:
//! - a step the server refuses (a sequence that is not the next one, wrong lengths, an unknown or
//!   oversized solver, the memory budget, another session's id) ends the stream with that status
//!   and leaves the session open and unchanged: a new `Control` stream or a unary `Step` with the
//!   right sequence continues it;
//! - the client finished (half-closed) or went away, or sent a message the server cannot read (not
//!   a `StepRequest`, over the size limit): the stream ends (with the decoding status in the last
//!   case) and the session is closed.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{ready, Context, Poll};

use ltrmpc_proto::v1 as pb;
use tokio_stream::Stream;
use tonic::{Status, Streaming};

use super::convert;
use super::sessions;
use super::step::{join_status, StepContext, StepRun};

/// The response stream of `Control`: each inbound step request is answered in order as it
/// arrives. The stream is bound to the session of its first message (see the module doc for what
/// its end does to the session).
pub(super) struct ControlSteps {
    inbound: Streaming<pb::StepRequest>,
    ctx: StepContext,
    owner: Option<String>,
    bound: Option<String>,
    entry: Option<Arc<sessions::Entry>>,
    /// The QP step running on the blocking pool, if any.
    running: Option<tokio::task::JoinHandle<Result<pb::StepResponse, Status>>>,
    done: bool,
    /// Set when a step was refused: the session outlives the stream.
    keep_session: bool,
}

impl ControlSteps {
    /// The response stream of `inbound`, run with `ctx` for the tenant `owner`, not yet bound.
    pub(super) fn new(
        inbound: Streaming<pb::StepRequest>,
        ctx: StepContext,
        owner: Option<String>,
    ) -> Self {
        Self {
            inbound,
            ctx,
            owner,
            bound: None,
            entry: None,
            running: None,
            done: false,
            keep_session: false,
        }
    }

    /// Start answering one step request of the stream.
    fn start(&mut self, req: pb::StepRequest) -> StepRun {
        match &self.bound {
            None => self.bound = Some(req.session_id.clone()),
            Some(id) if *id != req.session_id => {
                return StepRun::Done(Err(convert::invalid(
                    "session_id",
                    "one session per stream: this stream is bound to another session",
                )))
            }
            Some(_) => {}
        }
        let entry = match &self.entry {
            Some(e) => Arc::clone(e),
            None => match self.ctx.lookup(&req, self.owner.as_deref()) {
                Ok(e) => {
                    self.entry = Some(Arc::clone(&e));
                    e
                }
                Err(status) => return StepRun::Done(Err(status)),
            },
        };
        self.ctx.start(entry, req)
    }

    /// The answer of a step: a refused step ends the stream and keeps the session.
    fn answered(
        &mut self,
        r: Result<pb::StepResponse, Status>,
    ) -> Poll<Option<Result<pb::StepResponse, Status>>> {
        if r.is_err() {
            self.done = true;
            self.keep_session = true;
        }
        Poll::Ready(Some(r))
    }
}

impl Stream for ControlSteps {
    type Item = Result<pb::StepResponse, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        if self.done {
            return Poll::Ready(None);
        }
        if let Some(handle) = self.running.as_mut() {
            let r = ready!(Pin::new(handle).poll(cx));
            self.running = None;
            return self.answered(r.unwrap_or_else(|e| Err(join_status(e))));
        }
        // One unit of the task's budget per message: with requests queued, the stream yields to
        // the scheduler when the budget is spent instead of running its worker indefinitely.
        let coop = ready!(tokio::task::coop::poll_proceed(cx));
        let msg = ready!(Pin::new(&mut self.inbound).poll_next(cx));
        coop.made_progress();
        match msg {
            // The client finished or went away.
            None => {
                self.done = true;
                Poll::Ready(None)
            }
            // Not a readable message (undecodable, over the size limit, the transport broke): the
            // stream ends with that status, and its session with it.
            Some(Err(status)) => {
                self.done = true;
                Poll::Ready(Some(Err(status)))
            }
            Some(Ok(req)) => match self.start(req) {
                StepRun::Done(r) => self.answered(r),
                StepRun::Blocking(mut handle) => match Pin::new(&mut handle).poll(cx) {
                    Poll::Ready(r) => self.answered(r.unwrap_or_else(|e| Err(join_status(e)))),
                    Poll::Pending => {
                        self.running = Some(handle);
                        Poll::Pending
                    }
                },
            },
        }
    }
}

impl Drop for ControlSteps {
    fn drop(&mut self) {
        // The stream ended or the client dropped: its session is freed, unless the stream ended
        // because a step was refused (a refused step changes nothing, the session included).
        if self.keep_session {
            return;
        }
        // Only the entry this stream ran: a resume may have replaced it under the same id.
        if let (Some(id), Some(entry)) = (&self.bound, &self.entry) {
            let removed = self.ctx.sessions.remove_entry(id, entry);
            if let (Some(p), Some(entry)) = (&self.ctx.persist, removed) {
                p.save_on_close(id.clone(), entry);
            }
        }
    }
}
