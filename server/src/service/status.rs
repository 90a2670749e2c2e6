//! The gRPC status of a failure: of the store, a session or a tuning, and of a handler that
//! panicked (the server stays up).

use tonic::Status;

use crate::store::StoreError;
use ltrmpc::session::SessionError;
use ltrmpc::tuning;

pub(super) fn store_status(e: StoreError) -> Status {
    tracing::error!(error = %e, "controller store failure");
    Status::internal(e.to_string())
}

pub(super) fn session_status(e: SessionError) -> Status {
    match e {
        SessionError::Invalid { .. } => Status::invalid_argument(e.to_string()),
        SessionError::Sequence { .. } => Status::failed_precondition(e.to_string()),
        SessionError::Unavailable(_) => Status::unimplemented(e.to_string()),
        SessionError::Numerical(_) => Status::failed_precondition(e.to_string()),
    }
}

pub(super) fn tuning_status(e: tuning::TuningError) -> Status {
    if let tuning::TuningError::Expired(_) = e {
        Status::deadline_exceeded(format!(
            "{e} (the server's tune timeout; the tuning was abandoned)"
        ))
    } else if e.is_invalid_argument() {
        Status::invalid_argument(e.to_string())
    } else {
        Status::failed_precondition(e.to_string())
    }
}

/// Run `f` on the blocking pool, turning a panic into `INTERNAL` (the server stays up).
pub(super) async fn blocking<T, F>(f: F) -> Result<T, Status>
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
pub(super) fn guarded<T>(f: impl FnOnce() -> Result<T, Status>) -> Result<T, Status> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => {
            tracing::error!("step panicked");
            Err(Status::internal("internal error while handling the step"))
        }
    }
}
