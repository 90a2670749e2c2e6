//! The delivery of a study's last message (its report, or the status it failed with), which holds
//! the study's slot until the client has it or the delivery deadline passes.
//!
//! Over gRPC a report is one message of up to `max_report_bytes`; handed to the HTTP/2 connection
//! whole, it would sit in the connection's send buffer for as long as the client does not read
//! (the buffer is only freed when the stream ends). [`DeliveryService`] wraps the `LtrMpc` service
//! and passes a study's encoded report to the connection in slices of [`SLICE`] bytes, so that at
//! most a flow-control window of it is ever queued there and the rest stays in the [`Delivery`],
//! where the deadline can drop it. The report counts as delivered when its last slice has been
//! handed over (the client has read all but the last window) and the stream has ended; at the
//! deadline the rest is dropped, the slot freed, and the stream reset when the connection next
//! polls it.
//!
//! Without the wrapper (the service called in process), delivered means taken from the response
//! stream.

use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{ready, Context, Poll};

use ltrmpc_proto::v1 as pb;
use tonic::codegen::{http, Bytes, Service};
use tonic::server::NamedService;
use tonic::Status;

/// Largest piece of a study response handed to the connection at once, bytes.
pub const SLICE: usize = 64 << 10;

/// A study's slot: freed when the study's thread has returned and its last message is delivered
/// (or dropped).
#[derive(Debug)]
pub(super) struct SlotHold(#[allow(dead_code)] pub(super) tokio::sync::OwnedSemaphorePermit);

/// The last message of one study on its way to the client.
#[derive(Debug)]
pub struct Delivery {
    state: Mutex<State>,
    /// Bytes of reports not yet delivered, over all studies (`Studies::undelivered_bytes`).
    undelivered: Arc<AtomicU64>,
    /// Notified once when the delivery finishes.
    finished: tokio::sync::Notify,
}

#[derive(Debug, Default)]
struct State {
    /// The delivery's share of the slot.
    hold: Option<Arc<SlotHold>>,
    /// The last message, until the response stream takes it.
    last: Option<Result<pb::StudyUpdate, Status>>,
    /// The encoded report not yet handed to the connection.
    rest: Option<Bytes>,
    /// Bytes counted in `undelivered`.
    counted: u64,
    /// The response goes over HTTP/2 through [`DeliveryService`].
    wire: bool,
    finished: bool,
    /// Finished by the deadline with something left to deliver.
    dropped: bool,
}

/// Handed from the handler to [`DeliveryService`] in the response's extensions.
#[derive(Debug, Clone)]
pub struct DeliveryHandle(pub(super) Arc<Delivery>);

impl Delivery {
    pub(super) fn new(hold: Arc<SlotHold>, undelivered: Arc<AtomicU64>) -> Arc<Self> {
        Arc::new(Self {
            state: Mutex::new(State {
                hold: Some(hold),
                ..State::default()
            }),
            undelivered,
            finished: tokio::sync::Notify::new(),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // Every update of the state is a single assignment: a poisoned lock is still consistent.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The last message is ready; false when the delivery already finished (the client left).
    pub(super) fn set_last(&self, msg: Result<pb::StudyUpdate, Status>) -> bool {
        let mut s = self.lock();
        if s.finished {
            return false;
        }
        // The report's JSON is its bulk.
        let bytes = match &msg {
            Ok(pb::StudyUpdate {
                update: Some(pb::study_update::Update::Report(r)),
            }) => r.report_json.len() as u64,
            _ => 0,
        };
        s.counted = bytes;
        s.last = Some(msg);
        drop(s);
        self.undelivered.fetch_add(bytes, Ordering::Relaxed);
        true
    }

    /// The last message, for the response stream (`None` once dropped by the deadline); in process
    /// this is its delivery.
    pub(super) fn take_last(&self) -> Option<Result<pb::StudyUpdate, Status>> {
        let (msg, wire) = {
            let mut s = self.lock();
            (s.last.take(), s.wire)
        };
        if !wire {
            self.finish(false);
        }
        msg
    }

    /// The response stream was dropped: in process nothing else will deliver the message.
    pub(super) fn stream_dropped(&self) {
        if !self.lock().wire {
            self.finish(false);
        }
    }

    /// The response goes over HTTP/2 through [`DeliveryService`], which decides its delivery.
    fn attach_wire(&self) {
        self.lock().wire = true;
    }

    /// Finish (once): drop what was not delivered, free the slot and the byte count, wake the
    /// delivery task. `deadline`: finished by the deadline (what is left counts as dropped).
    pub(super) fn finish(&self, deadline: bool) -> bool {
        let (leftover, hold, counted) = {
            let mut s = self.lock();
            if s.finished {
                return false;
            }
            s.finished = true;
            let leftover = s.last.take().is_some() | s.rest.take().is_some();
            s.dropped = deadline && leftover;
            (leftover, s.hold.take(), std::mem::take(&mut s.counted))
        };
        drop(hold);
        self.undelivered.fetch_sub(counted, Ordering::Relaxed);
        self.finished.notify_one();
        leftover
    }

    /// Wait until the delivery finishes.
    pub(super) async fn finished(&self) {
        self.finished.notified().await;
    }

    /// The next slice of the report being handed to the connection: `Some(Ok)` a slice,
    /// `Some(Err)` the rest was dropped by the deadline, `None` nothing left.
    fn next_slice(&self) -> Option<Result<Bytes, ()>> {
        let mut s = self.lock();
        if s.dropped {
            return Some(Err(()));
        }
        let rest = s.rest.as_mut()?;
        if rest.is_empty() {
            s.rest = None;
            return None;
        }
        let n = rest.len().min(SLICE);
        // A copy: a slice sharing the report's buffer would keep all of it alive while the
        // connection holds the slice.
        let slice = Bytes::copy_from_slice(&rest[..n]);
        let _ = rest.split_to(n);
        Some(Ok(slice))
    }

    /// A large piece of the response to hand over in slices; false when the delivery finished.
    fn put_rest(&self, data: Bytes) -> bool {
        let mut s = self.lock();
        if s.finished {
            return false;
        }
        s.rest = Some(data);
        true
    }
}

/// The `LtrMpc` service with bounded study delivery (see the module doc): a `Study` response's
/// body is handed to the connection in slices and its delivery decides when the study's slot is
/// freed. Other responses pass unchanged.
#[derive(Debug, Clone)]
pub struct DeliveryService<S> {
    inner: S,
}

impl<S> DeliveryService<S> {
    /// Wrap `inner` (the generated `LtrMpcServer`).
    pub fn new(inner: S) -> Self {
        Self { inner }
    }
}

impl<S: NamedService> NamedService for DeliveryService<S> {
    const NAME: &'static str = S::NAME;
}

impl<S, Req> Service<http::Request<Req>> for DeliveryService<S>
where
    S: Service<
        http::Request<Req>,
        Response = http::Response<tonic::body::Body>,
        Error = Infallible,
    >,
    S::Future: Unpin,
{
    type Response = http::Response<tonic::body::Body>;
    type Error = Infallible;
    type Future = DeliveryFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<Req>) -> Self::Future {
        DeliveryFuture(self.inner.call(req))
    }
}

/// The response future of [`DeliveryService`].
#[derive(Debug)]
pub struct DeliveryFuture<F>(F);

impl<F> Future for DeliveryFuture<F>
where
    F: Future<Output = Result<http::Response<tonic::body::Body>, Infallible>> + Unpin,
{
    type Output = Result<http::Response<tonic::body::Body>, Infallible>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let mut resp = ready!(Pin::new(&mut self.0).poll(cx))?;
        if let Some(DeliveryHandle(delivery)) = resp.extensions_mut().remove::<DeliveryHandle>() {
            delivery.attach_wire();
            resp = resp.map(|inner| {
                tonic::body::Body::new(DeliveryBody {
                    inner,
                    delivery,
                    ended: false,
                })
            });
        }
        Poll::Ready(Ok(resp))
    }
}

/// A `Study` response body: large data frames go out in slices, and the end of the body (or its
/// drop) finishes the delivery.
struct DeliveryBody {
    inner: tonic::body::Body,
    delivery: Arc<Delivery>,
    ended: bool,
}

impl tonic::codegen::Body for DeliveryBody {
    type Data = Bytes;
    type Error = Status;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, Status>>> {
        loop {
            match self.delivery.next_slice() {
                Some(Ok(slice)) => return Poll::Ready(Some(Ok(http_body::Frame::data(slice)))),
                // An error resets the HTTP/2 stream, which frees what the connection still holds.
                Some(Err(())) => {
                    return Poll::Ready(Some(Err(Status::deadline_exceeded(
                        "the study report was not read within the server's delivery deadline",
                    ))))
                }
                None => {}
            }
            if self.ended {
                return Poll::Ready(None);
            }
            match ready!(Pin::new(&mut self.inner).poll_frame(cx)) {
                Some(Ok(frame)) => match frame.into_data() {
                    Ok(data) if data.len() > SLICE => {
                        if !self.delivery.put_rest(data) {
                            // Finished by the deadline before the report reached the connection.
                            return Poll::Ready(Some(Err(Status::deadline_exceeded(
                                "the study report was not read within the server's delivery \
                                 deadline",
                            ))));
                        }
                    }
                    Ok(data) => return Poll::Ready(Some(Ok(http_body::Frame::data(data)))),
                    // Trailers: the stream's end, after everything before it was handed over.
                    Err(frame) => {
                        self.ended = true;
                        self.delivery.finish(false);
                        return Poll::Ready(Some(Ok(frame)));
                    }
                },
                Some(Err(status)) => return Poll::Ready(Some(Err(status))),
                None => {
                    self.ended = true;
                    self.delivery.finish(false);
                    return Poll::Ready(None);
                }
            }
        }
    }

    fn is_end_stream(&self) -> bool {
        self.ended
    }
}

impl Drop for DeliveryBody {
    fn drop(&mut self) {
        // Delivered, reset by the client, or the connection closed: nothing more will go out.
        self.delivery.finish(false);
    }
}
