//! The bidirectional `Control` stream: the steps of one session, answered in order as the response
//! stream is polled.

use std::pin::Pin;
use std::sync::Arc;

use ltrmpc_proto::v1 as pb;
use tokio_stream::Stream;
use tonic::{Status, Streaming};

use super::convert;
use super::sessions;
use super::step::StepContext;

/// The response stream of `Control`: each inbound step request is answered in order as it
/// arrives. The stream is bound to the session of its first message; when it ends (the client
/// finished, went away, or the session is gone) the session is closed.
pub(super) struct ControlSteps {
    inbound: Streaming<pb::StepRequest>,
    ctx: StepContext,
    owner: Option<String>,
    bound: Option<String>,
    entry: Option<Arc<sessions::Entry>>,
    done: bool,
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
            done: false,
        }
    }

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
