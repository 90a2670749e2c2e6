//! Sessions that survive a replica (`--persist-sessions-every K`): each session's state is written
//! to the store every K steps (before that step's answer is sent) and when it closes, and
//! `OpenSessionRequest.resume_from` continues a persisted session on any replica sharing the
//! store, from its last persisted step.
//!
//! The persisted state is the session's [`SessionState`] (default solver, next sequence, the
//! estimator's `x̂(k+1|k)`, `u(k)` and the start of its last prediction) and the last answer, so
//! a resumed session answers the next steps bit-for-bit as the original would have (with an
//! unconstrained law; a QP law restarts its warm start cold).

use std::sync::atomic::Ordering;
use std::sync::Arc;

use ltrmpc_proto::v1 as pb;
use prost::Message;
use sha2::{Digest, Sha256};
use tonic::Status;

use super::convert;
use super::sessions::Entry;
use super::status::store_status;
use crate::store::{ControllerStore, SessionRecord, StoreError, SESSION_RECORD_VERSION};
use ltrmpc::session::{Session, SessionState, SolverKind};

/// Where and how often sessions are persisted.
#[derive(Debug, Clone)]
pub(super) struct Persistence {
    /// The store.
    pub(super) store: Arc<dyn ControllerStore>,
    /// Persist after every step whose sequence is a multiple of this (at least 1).
    pub(super) every: u64,
}

/// The tenant's token as stored: its SHA-256 in hex (no token is stored).
pub(super) fn owner_hash(owner: Option<&str>) -> Option<String> {
    owner.map(|t| {
        Sha256::digest(t.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    })
}

/// The proto enum of a solver.
pub(super) fn solver_pb(kind: SolverKind) -> pb::Solver {
    match kind {
        SolverKind::UnconstrainedLs => pb::Solver::UnconstrainedLs,
        SolverKind::UnconstrainedClipped => pb::Solver::UnconstrainedClipped,
        SolverKind::ClarabelQp => pb::Solver::ClarabelQp,
        SolverKind::OsqpQp => pb::Solver::OsqpQp,
        SolverKind::DaqpQp => pb::Solver::DaqpQp,
    }
}

/// The solver named `name` in a stored record.
fn solver_named(name: &str) -> Option<SolverKind> {
    [
        SolverKind::UnconstrainedLs,
        SolverKind::UnconstrainedClipped,
        SolverKind::ClarabelQp,
        SolverKind::OsqpQp,
        SolverKind::DaqpQp,
    ]
    .into_iter()
    .find(|k| solver_pb(*k).as_str_name() == name)
}

impl Persistence {
    /// Whether the step `sequence` is persisted before its answer is sent.
    pub(super) fn due(&self, sequence: u64) -> bool {
        sequence.is_multiple_of(self.every.max(1))
    }

    /// Write the state of `session` (entry `id`) to the store; nothing when that state is already
    /// stored. Blocks: call it on the blocking pool.
    pub(super) fn save(
        &self,
        id: &str,
        entry: &Entry,
        session: &Session,
    ) -> Result<(), StoreError> {
        let state = session.snapshot();
        if entry.persisted.load(Ordering::Acquire) >= state.next_sequence {
            return Ok(());
        }
        let record = SessionRecord {
            version: SESSION_RECORD_VERSION,
            controller_id: entry.controller_id.clone(),
            owner_hash: owner_hash(entry.owner.as_deref()),
            solver: solver_pb(state.solver).as_str_name().to_string(),
            next_sequence: state.next_sequence,
            estimator: state.estimator,
            last_step: entry
                .last_step
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
        };
        self.store.put_session(id, &record)?;
        entry
            .persisted
            .fetch_max(record.next_sequence, Ordering::AcqRel);
        Ok(())
    }

    /// The state of `entry` written when it closes (by its stream ending or `CloseSession`), on
    /// the blocking pool; a failure is logged (the state of the last persisted step stays).
    pub(super) fn save_on_close(&self, id: String, entry: Arc<Entry>) {
        let Ok(rt) = tokio::runtime::Handle::try_current() else {
            tracing::warn!(session_id = %id, "no runtime: the closed session's state was not persisted");
            return;
        };
        let this = self.clone();
        rt.spawn_blocking(move || {
            let s = entry.session.lock().unwrap_or_else(|p| p.into_inner());
            if let Err(e) = this.save(&id, &entry, &s) {
                tracing::warn!(error = %e, session_id = %id, "the closed session's state was not persisted");
            }
        });
    }
}

/// Keep the answer `resp` as the session's last one (sent again by a resume).
pub(super) fn keep_answer(entry: &Entry, resp: &pb::StepResponse) {
    *entry.last_step.lock().unwrap_or_else(|p| p.into_inner()) = Some(resp.encode_to_vec());
}

/// The status of a step whose state could not be stored: nothing changed, retry it.
pub(super) fn save_failed(sequence: u64, e: StoreError) -> Status {
    tracing::error!(error = %e, sequence, "a session's state was not persisted");
    let inner = store_status(e);
    Status::new(
        inner.code(),
        format!(
            "step {sequence} was not taken: its state could not be persisted ({}); nothing \
             changed, retry it",
            inner.message()
        ),
    )
}

/// A persisted session to resume: its record, checked against the request.
pub(super) struct Resumed {
    /// The state to continue from.
    pub(super) state: SessionState,
    /// Its controller.
    pub(super) controller_id: String,
    /// The last persisted answer, if any.
    pub(super) last_step: Option<pb::StepResponse>,
}

/// Check the record of `resume_from` against the request (the controller and the solver, when
/// named, must be the record's; no initial state) and the tenant.
pub(super) fn resumed(
    req: &pb::OpenSessionRequest,
    record: Option<SessionRecord>,
    owner: Option<&str>,
) -> Result<Resumed, Status> {
    let not_found = || {
        Status::not_found(format!(
            "resume_from {}: no persisted session of that id (sessions are persisted with \
             --persist-sessions-every on a replica sharing this store)",
            convert::echo(&req.resume_from)
        ))
    };
    let record = record.ok_or_else(not_found)?;
    if record.owner_hash != owner_hash(owner) {
        return Err(not_found());
    }
    if !req.initial_state.is_empty() || !req.previous_input.is_empty() {
        return Err(convert::invalid(
            "resume_from",
            "a resumed session continues its persisted state: leave initial_state and \
             previous_input empty",
        ));
    }
    if !req.controller_id.is_empty() && req.controller_id != record.controller_id {
        return Err(convert::invalid(
            "controller_id",
            format!(
                "the session {} runs controller {}, not {}",
                convert::echo(&req.resume_from),
                record.controller_id,
                convert::echo(&req.controller_id)
            ),
        ));
    }
    let solver = solver_named(&record.solver).ok_or_else(|| {
        store_status(StoreError::Corrupt {
            id: req.resume_from.clone(),
            reason: format!("unknown solver {:?}", record.solver),
        })
    })?;
    if req.solver != pb::Solver::Unspecified as i32 && req.solver != solver_pb(solver) as i32 {
        return Err(convert::invalid(
            "solver",
            format!(
                "the session {} runs {}; leave solver unspecified or name that one",
                convert::echo(&req.resume_from),
                record.solver
            ),
        ));
    }
    let last_step = match &record.last_step {
        Some(bytes) => Some(pb::StepResponse::decode(bytes.as_slice()).map_err(|e| {
            store_status(StoreError::Corrupt {
                id: req.resume_from.clone(),
                reason: format!("its last answer does not decode: {e}"),
            })
        })?),
        None => None,
    };
    Ok(Resumed {
        state: SessionState {
            solver,
            next_sequence: record.next_sequence,
            estimator: record.estimator,
        },
        controller_id: record.controller_id,
        last_step,
    })
}
