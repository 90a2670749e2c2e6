//! Running a study: the concurrency limit, and the task that runs a [`StudyJob`] on the blocking
//! pool and streams its progress and report, stopping it when the client goes away or the
//! server's study timeout passes.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ltrmpc_proto::v1 as pb;
use tokio::sync::{mpsc, OwnedSemaphorePermit, Semaphore};
use tokio_stream::wrappers::ReceiverStream;
use tonic::Status;

use super::StudyJob;

/// Progress updates buffered for a slow client before further ones are dropped.
const PROGRESS_BUFFER: usize = 16;

/// Least time between two progress updates unless the fraction moved by [`PROGRESS_STEP`] or the
/// stage changed.
const PROGRESS_PERIOD: Duration = Duration::from_millis(100);

/// Fraction a study must advance before the next progress update (within [`PROGRESS_PERIOD`]).
const PROGRESS_STEP: f64 = 0.01;

/// The concurrency limit of studies: a slot is held by the study's thread until it returns.
#[derive(Debug)]
pub struct Studies {
    slots: Arc<Semaphore>,
    max: usize,
}

impl Studies {
    /// At most `max` studies at once.
    pub fn new(max: usize) -> Self {
        let max = max.min(Semaphore::MAX_PERMITS);
        Self {
            slots: Arc::new(Semaphore::new(max)),
            max,
        }
    }

    /// A slot, or `RESOURCE_EXHAUSTED` when `max` studies run.
    pub fn try_start(&self) -> Result<OwnedSemaphorePermit, Status> {
        Arc::clone(&self.slots).try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!(
                "{} studies are running (the limit); try again when one has finished",
                self.max
            ))
        })
    }

    /// Studies running now (their threads have not returned).
    pub fn running(&self) -> usize {
        self.max - self.slots.available_permits()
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
/// (`DEADLINE_EXCEEDED`); a panic is `INTERNAL`.
pub fn spawn(
    job: StudyJob,
    slot: OwnedSemaphorePermit,
    timeout: Duration,
    max_report_bytes: usize,
) -> ReceiverStream<Result<pb::StudyUpdate, Status>> {
    let (tx, rx) = mpsc::channel(PROGRESS_BUFFER);
    let started = Instant::now();
    let deadline = started + timeout;
    let stop = Arc::new(AtomicBool::new(false));
    let kind = job.kind();
    let (tx_thread, stop_thread) = (tx.clone(), Arc::clone(&stop));
    let handle = tokio::task::spawn_blocking(move || {
        let _slot = slot; // freed when this thread returns (or unwinds)
        let sink = ProgressSink::new(&tx_thread, &stop_thread, deadline);
        let progress = |f: f64, stage: &str| sink.update(f, stage);
        job.run(&progress, max_report_bytes)
    });
    tokio::spawn(async move {
        let outcome = tokio::select! {
            r = handle => Some(r),
            _ = tokio::time::sleep_until(deadline.into()) => None,
        };
        let sent = match outcome {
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
                // The thread stops at its next progress point and then frees its slot.
                stop.store(true, Ordering::Relaxed);
                Err(deadline_status(kind, timeout))
            }
        };
        let _ = tx.send(sent).await;
    });
    ReceiverStream::new(rx)
}

fn deadline_status(kind: &str, timeout: Duration) -> Status {
    Status::deadline_exceeded(format!(
        "{kind}: the study ran longer than the server's study timeout of {} s",
        timeout.as_secs_f64()
    ))
}
