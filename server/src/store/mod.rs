//! The controller store: tuning requests under their content-addressed id, so ids survive restarts
//! and are shared by the replicas of one deployment; and, when sessions are persisted, each
//! session's last stored state, so another replica can resume it.
//!
//! Two backends behind [`ControllerStore`]: the embedded redb file ([`Store`], the default) and a
//! shared PostgreSQL database ([`PostgresStore`], `--store postgres://…`). Both keep the same
//! records (the canonical JSON a controller's id is the hash of); a stored request is re-tuned on
//! demand, and the method is deterministic, so the same id gives the same controller on every
//! replica.

mod postgres;
mod redb;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use ltrmpc::tuning::{Plant, TuningSpec};

pub use self::postgres::PostgresStore;
pub use self::redb::{CorruptRecord, IntegrityReport, Store};

/// Version of the stored record format (part of the id, so a format change never aliases).
const RECORD_VERSION: u32 = 1;

/// Version of the stored session format.
pub const SESSION_RECORD_VERSION: u32 = 1;

/// Store errors.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// File system trouble.
    #[error("controller store i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The database refused or could not be reached.
    #[error("controller store: {0}")]
    Db(String),
    /// A stored record does not hash to its id or does not decode.
    #[error("controller store: record {id} is corrupt: {reason}")]
    Corrupt {
        /// The id.
        id: String,
        /// Why.
        reason: String,
    },
    /// A record could not be encoded, or was to be stored under an id that is not its hash.
    #[error("controller store: cannot store {id}: {reason}")]
    Encode {
        /// The id.
        id: String,
        /// Why.
        reason: String,
    },
}

fn db_err(e: impl std::fmt::Display) -> StoreError {
    StoreError::Db(e.to_string())
}

/// What is stored per controller: the normalised request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredRequest {
    /// Format version.
    pub version: u32,
    /// The plant.
    pub plant: Plant,
    /// The spec.
    pub spec: TuningSpec,
}

/// What is stored per persisted session: enough to continue it bit-for-bit on any replica.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionRecord {
    /// Format version ([`SESSION_RECORD_VERSION`]).
    pub version: u32,
    /// The controller the session runs.
    pub controller_id: String,
    /// The SHA-256 (hex) of the tenant's token, or `None` without authentication: only the same
    /// tenant may resume the session, and no token is stored.
    pub owner_hash: Option<String>,
    /// The session's default solver (its `Solver` enum name, e.g. `SOLVER_UNCONSTRAINED_LS`).
    pub solver: String,
    /// The next expected sequence number.
    pub next_sequence: u64,
    /// The estimator's state after the last stored step.
    pub estimator: ltrmpc::estimator::EstimatorState,
    /// The answer of the last stored step (a `StepResponse`, protobuf bytes), if any: a client
    /// whose connection broke before that answer arrived takes it from the resume.
    pub last_step: Option<Vec<u8>>,
}

/// The id of a record's bytes: the first 128 bits of their SHA-256, in hex.
fn id_of_bytes(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest[..16].iter().map(|b| format!("{b:02x}")).collect()
}

/// The canonical bytes of a record (its JSON), the content its id is the hash of.
fn record_bytes(plant: &Plant, spec: &TuningSpec) -> Result<Vec<u8>, serde_json::Error> {
    serde_json::to_vec(&StoredRequest {
        version: RECORD_VERSION,
        plant: plant.clone(),
        spec: spec.clone(),
    })
}

/// The canonical bytes of `plant` and `spec`, refused unless they hash to `id`.
fn checked_record_bytes(id: &str, plant: &Plant, spec: &TuningSpec) -> Result<Vec<u8>, StoreError> {
    let bytes = record_bytes(plant, spec).map_err(|e| StoreError::Encode {
        id: id.to_string(),
        reason: e.to_string(),
    })?;
    let actual = id_of_bytes(&bytes);
    if actual != id {
        return Err(StoreError::Encode {
            id: id.to_string(),
            reason: format!("the record hashes to {actual}"),
        });
    }
    Ok(bytes)
}

/// The content-addressed id of a (normalised) plant and spec: the first 128 bits of the SHA-256 of
/// their canonical JSON, in hex. The same plant and spec always give the same id.
pub fn controller_id(plant: &Plant, spec: &TuningSpec) -> String {
    // Serialising plain data (matrices of finite f64, enums, vectors) cannot fail.
    id_of_bytes(&record_bytes(plant, spec).unwrap_or_default())
}

/// The record stored as `bytes` under `id`: refused as corrupt unless the bytes hash to the id and
/// decode.
fn decode_record(id: &str, bytes: &[u8]) -> Result<StoredRequest, StoreError> {
    let corrupt = |reason: String| StoreError::Corrupt {
        id: id.to_string(),
        reason,
    };
    let actual = id_of_bytes(bytes);
    if actual != id {
        return Err(corrupt(format!(
            "its content does not hash to its id (it hashes to {actual})"
        )));
    }
    serde_json::from_slice(bytes).map_err(|e| corrupt(format!("it does not decode: {e}")))
}

/// The JSON of a session record.
fn session_bytes(id: &str, record: &SessionRecord) -> Result<Vec<u8>, StoreError> {
    serde_json::to_vec(record).map_err(|e| StoreError::Encode {
        id: id.to_string(),
        reason: e.to_string(),
    })
}

/// The session record stored as `bytes` under `id`: corrupt unless it decodes, has this format's
/// version and holds only finite numbers.
fn decode_session(id: &str, bytes: &[u8]) -> Result<SessionRecord, StoreError> {
    let corrupt = |reason: String| StoreError::Corrupt {
        id: id.to_string(),
        reason,
    };
    let r: SessionRecord =
        serde_json::from_slice(bytes).map_err(|e| corrupt(format!("it does not decode: {e}")))?;
    if r.version != SESSION_RECORD_VERSION {
        return Err(corrupt(format!("unknown session format {}", r.version)));
    }
    let e = &r.estimator;
    let all = [Some(&e.xi), Some(&e.u_prev), e.xi_before.as_ref()]
        .into_iter()
        .chain([e.u_before.as_ref(), e.e_before.as_ref()])
        .flatten();
    for v in all {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(corrupt("a stored number is not finite".into()));
        }
    }
    Ok(r)
}

/// A controller store (see the module doc). Calls block: call them on the blocking pool.
pub trait ControllerStore: Send + Sync + std::fmt::Debug {
    /// Store a request under its id (durable when this returns). `id` must be
    /// [`controller_id`]`(plant, spec)`.
    fn put(&self, id: &str, plant: &Plant, spec: &TuningSpec) -> Result<(), StoreError>;

    /// The stored request of `id`, if any; [`StoreError::Corrupt`] when the stored bytes do not
    /// hash to `id` or do not decode.
    fn get(&self, id: &str) -> Result<Option<StoredRequest>, StoreError>;

    /// Number of stored controllers.
    fn len(&self) -> Result<u64, StoreError>;

    /// True when no controller is stored.
    fn is_empty(&self) -> Result<bool, StoreError> {
        Ok(self.len()? == 0)
    }

    /// Recover after a failure and prove the store takes a write (redb: reopen the file;
    /// PostgreSQL: a fresh connection and a write).
    fn reopen(&self) -> Result<(), StoreError>;

    /// Store the state of session `id` (replacing an older one: a record whose `next_sequence` is
    /// not above the stored one is ignored, so late writes never go back in time).
    fn put_session(&self, id: &str, record: &SessionRecord) -> Result<(), StoreError>;

    /// The stored state of session `id`, if any.
    fn get_session(&self, id: &str) -> Result<Option<SessionRecord>, StoreError>;

    /// The backend's name for logs and health (`redb` or `postgres`).
    fn backend(&self) -> &'static str;

    /// Make every write fail (`true`) or work again (`false`), where the backend can inject
    /// that: tests of the failure handling only.
    #[cfg(test)]
    fn fail_writes(&self, _fail: bool) {}
}

/// Where the controllers are kept: the `--store` flag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StoreLocation {
    /// The embedded redb file under the data directory (the default).
    Embedded,
    /// A PostgreSQL database shared by the replicas: a `postgres://` URL.
    Postgres(String),
}

impl std::str::FromStr for StoreLocation {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "redb" || s.is_empty() {
            Ok(Self::Embedded)
        } else if s.starts_with("postgres://") || s.starts_with("postgresql://") {
            Ok(Self::Postgres(s.to_string()))
        } else {
            Err(format!(
                "store {s:?}: expected `redb` (the embedded file under --data-dir) or a \
                 postgres:// URL"
            ))
        }
    }
}
