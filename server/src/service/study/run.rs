//! Running a study: the concurrency limit, and the task that runs a [`StudyJob`] on the blocking
//! pool and streams its progress and last message, stopping it when the client goes away or the
//! server's study timeout passes, and dropping its report when the client does not take it within
//! the delivery deadline ([`super::delivery`]).

use std::cell::{Cell, RefCell};
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use tokio::sync::{mpsc, oneshot, OwnedSemaphorePermit, Semaphore};
use tokio_stream::Stream;
use tonic::Status;

use super::delivery::{Delivery, DeliveryHandle, SlotHold};
use super::StudyJob;

/// Progress updates buffered for a slow client before further ones are dropped: room for a whole
/// study's updates (about 100 at `PROGRESS_STEP`, plus the stage changes), so a study faster than
/// its client's reads (a tracking study's QP steps take 20 µs by the split stage) loses none.
const PROGRESS_BUFFER: usize = 256;

/// Least time between two progress updates unless the fraction moved by [`PROGRESS_STEP`] or the
/// stage changed.
const PROGRESS_PERIOD: Duration = Duration::from_millis(100);

/// Fraction a study must advance before the next progress update (within [`PROGRESS_PERIOD`]).
const PROGRESS_STEP: f64 = 0.01;

/// The concurrency limit of studies: a slot is held until the study's thread has returned and its
/// last message (the report) is delivered or dropped at the delivery deadline.
#[derive(Debug)]
pub struct Studies {
    slots: Arc<Semaphore>,
    max: usize,
    undelivered: Arc<AtomicU64>,
}

/// A study slot, from [`Studies::try_start`].
#[derive(Debug)]
pub struct Slot {
    permit: OwnedSemaphorePermit,
    undelivered: Arc<AtomicU64>,
}

impl Studies {
    /// At most `max` studies at once.
    pub fn new(max: usize) -> Self {
        let max = max.min(Semaphore::MAX_PERMITS);
        Self {
            slots: Arc::new(Semaphore::new(max)),
            max,
            undelivered: Arc::new(AtomicU64::new(0)),
        }
    }

    /// A slot, or `RESOURCE_EXHAUSTED` when `max` studies run.
    pub fn try_start(&self) -> Result<Slot, Status> {
        let permit = Arc::clone(&self.slots).try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!(
                "{} studies are running (the limit); try again when one has finished",
                self.max
            ))
        })?;
        Ok(Slot {
            permit,
            undelivered: Arc::clone(&self.undelivered),
        })
    }

    /// Studies holding a slot now: running, or their report not yet delivered.
    pub fn running(&self) -> usize {
        self.max - self.slots.available_permits()
    }

    /// Bytes of finished studies' reports (their JSON) not yet delivered to their clients.
    pub fn undelivered_bytes(&self) -> u64 {
        self.undelivered.load(Ordering::Relaxed)
    }
}

/// Forwards progress to the client: rate-limited, never blocking, and reporting whether to go on.
pub(super) struct ProgressSink<'a> {
    tx: &'a mpsc::Sender<Result<pb::StudyUpdate, Status>>,
    stop: &'a AtomicBool,
    deadline: Instant,
    last_fraction: Cell<f64>,
    last_time: Cell<Option<Instant>>,
    last_stage: RefCell<String>,
}

impl<'a> ProgressSink<'a> {
    pub(super) fn new(
        tx: &'a mpsc::Sender<Result<pb::StudyUpdate, Status>>,
        stop: &'a AtomicBool,
        deadline: Instant,
    ) -> Self {
        Self {
            tx,
            stop,
            deadline,
            last_fraction: Cell::new(-1.0),
            last_time: Cell::new(None),
            last_stage: RefCell::new(String::new()),
        }
    }

    pub(super) fn update(&self, fraction: f64, stage: &str) -> bool {
        if self.tx.is_closed() || self.stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= self.deadline {
            self.stop.store(true, Ordering::Relaxed);
            return false;
        }
        let stage_changed = *self.last_stage.borrow() != stage;
        let due = match self.last_time.get() {
            None => true,
            Some(t) => {
                now.duration_since(t) >= PROGRESS_PERIOD
                    || fraction >= self.last_fraction.get() + PROGRESS_STEP
                    || (fraction >= 1.0 && self.last_fraction.get() < 1.0)
            }
        };
        if stage_changed || due {
            let msg = pb::StudyUpdate {
                update: Some(pb::study_update::Update::Progress(pb::StudyProgress {
                    fraction,
                    stage: stage.to_string(),
                })),
            };
            // A full buffer (slow client) drops this update; the study goes on.
            if self.tx.try_send(Ok(msg)).is_ok() {
                self.last_fraction.set(fraction);
                self.last_time.set(Some(now));
                stage.clone_into(&mut self.last_stage.borrow_mut());
            }
        }
        true
    }
}

/// Run `job` on the blocking pool holding `slot`, and stream its progress then its report (or an
/// error status). The study stops when the client drops the stream or after `timeout`
/// (`DEADLINE_EXCEEDED`); a panic is `INTERNAL`. The slot is freed when the study's thread has
/// returned and the last message is delivered, or `delivery_timeout` after the study ended (the
/// report is then dropped).
pub fn spawn(
    job: StudyJob,
    slot: Slot,
    timeout: Duration,
    max_report_bytes: usize,
    delivery_timeout: Duration,
) -> StudyUpdates {
    let (tx, rx) = mpsc::channel(PROGRESS_BUFFER);
    let started = Instant::now();
    let deadline = started + timeout;
    let stop = Arc::new(AtomicBool::new(false));
    let kind = job.kind();
    let hold = Arc::new(SlotHold(slot.permit));
    let delivery = Delivery::new(Arc::clone(&hold), slot.undelivered);
    let (ready_tx, ready_rx) = oneshot::channel();
    let (tx_thread, stop_thread) = (tx.clone(), Arc::clone(&stop));
    let handle = tokio::task::spawn_blocking(move || {
        let _hold = hold; // the thread's share of the slot, until it returns (or unwinds)
        let sink = ProgressSink::new(&tx_thread, &stop_thread, deadline);
        let progress = |f: f64, stage: &str| sink.update(f, stage);
        job.run(&progress, max_report_bytes)
    });
    let task_delivery = Arc::clone(&delivery);
    tokio::spawn(async move {
        let delivery = task_delivery;
        let outcome = tokio::select! {
            r = handle => Some(r),
            _ = tokio::time::sleep_until(deadline.into()) => None,
        };
        let last = match outcome {
            Some(Ok(Ok(mut report))) => {
                report.elapsed_seconds = started.elapsed().as_secs_f64();
                tracing::info!(kind, elapsed_s = report.elapsed_seconds, "study done");
                Ok(pb::StudyUpdate {
                    update: Some(pb::study_update::Update::Report(report)),
                })
            }
            Some(Ok(Err(status))) if status.code() == tonic::Code::Cancelled => {
                if tx.is_closed() {
                    tracing::info!(kind, "study cancelled: the client went away");
                    delivery.finish(false);
                    return;
                }
                Err(deadline_status(kind, timeout))
            }
            Some(Ok(Err(status))) => Err(status),
            Some(Err(e)) => {
                tracing::error!(kind, error = %e, "study panicked");
                Err(Status::internal(format!(
                    "{kind}: internal error while running the study"
                )))
            }
            None => {
                // The thread stops at its next progress point and then lets go of the slot.
                stop.store(true, Ordering::Relaxed);
                Err(deadline_status(kind, timeout))
            }
        };
        drop(tx);
        if !delivery.set_last(last) {
            return; // the client went away meanwhile
        }
        let _ = ready_tx.send(());
        tokio::select! {
            () = delivery.finished() => {}
            _ = tokio::time::sleep(delivery_timeout) => {
                if delivery.finish(true) {
                    tracing::warn!(
                        kind,
                        delivery_timeout_s = delivery_timeout.as_secs_f64(),
                        "study report not delivered within the delivery deadline: dropped"
                    );
                }
            }
        }
    });
    StudyUpdates {
        progress: rx,
        ready: Some(ready_rx),
        delivery,
        done: false,
    }
}

/// The response stream of `Study`: progress, then the last message from its [`Delivery`].
#[derive(Debug)]
pub struct StudyUpdates {
    progress: mpsc::Receiver<Result<pb::StudyUpdate, Status>>,
    ready: Option<oneshot::Receiver<()>>,
    delivery: Arc<Delivery>,
    done: bool,
}

impl StudyUpdates {
    /// The delivery of this study's last message, for the response's extensions.
    pub fn delivery(&self) -> DeliveryHandle {
        DeliveryHandle(Arc::clone(&self.delivery))
    }
}

impl Stream for StudyUpdates {
    type Item = Result<pb::StudyUpdate, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        if self.done {
            return Poll::Ready(None);
        }
        if let Poll::Ready(Some(update)) = self.progress.poll_recv(cx) {
            return Poll::Ready(Some(update));
        }
        let Some(ready) = self.ready.as_mut() else {
            return Poll::Ready(None);
        };
        let r = std::task::ready!(Pin::new(ready).poll(cx));
        self.ready = None;
        self.done = true;
        match r {
            Ok(()) => Poll::Ready(Some(self.delivery.take_last().unwrap_or_else(|| {
                Err(Status::deadline_exceeded(
                    "the study report was not read within the server's delivery deadline",
                ))
            }))),
            // The study task ended without a last message (the study was cancelled).
            Err(_) => Poll::Ready(None),
        }
    }
}

impl Drop for StudyUpdates {
    fn drop(&mut self) {
        self.delivery.stream_dropped();
    }
}

fn deadline_status(kind: &str, timeout: Duration) -> Status {
    Status::deadline_exceeded(format!(
        "{kind}: the study ran longer than the server's study timeout of {} s",
        timeout.as_secs_f64()
    ))
}
