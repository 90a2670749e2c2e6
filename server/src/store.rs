//! The embedded controller store (redb): tuning requests under their content-addressed id, so ids
//! survive restarts. A stored request is re-tuned on demand; the method is deterministic, so the
//! same id always gives the same controller.

use std::path::Path;

use redb::{Database, ReadableDatabase, TableDefinition};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use ltrmpc::tuning::{Plant, TuningSpec};

const CONTROLLERS: TableDefinition<&str, &[u8]> = TableDefinition::new("controllers");

/// Version of the stored record format (part of the id, so a format change never aliases).
const RECORD_VERSION: u32 = 1;

/// Store errors.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// File system trouble.
    #[error("controller store i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The database refused.
    #[error("controller store: {0}")]
    Db(String),
    /// A stored record does not decode.
    #[error("controller store: record {id} is corrupt: {reason}")]
    Corrupt {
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

/// The content-addressed id of a (normalised) plant and spec: the first 128 bits of the SHA-256 of
/// their canonical JSON, in hex. The same plant and spec always give the same id.
pub fn controller_id(plant: &Plant, spec: &TuningSpec) -> String {
    let record = StoredRequest {
        version: RECORD_VERSION,
        plant: plant.clone(),
        spec: spec.clone(),
    };
    // Serialising plain data (matrices of finite f64, enums, vectors) cannot fail.
    let bytes = serde_json::to_vec(&record).unwrap_or_default();
    let digest = Sha256::digest(&bytes);
    digest[..16].iter().map(|b| format!("{b:02x}")).collect()
}

/// The controller store.
pub struct Store {
    db: Database,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store").finish_non_exhaustive()
    }
}

impl Store {
    /// Open (or create) the store in `dir` (file `controllers.redb`).
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(dir)?;
        let db = Database::create(dir.join("controllers.redb")).map_err(db_err)?;
        let txn = db.begin_write().map_err(db_err)?;
        txn.open_table(CONTROLLERS).map_err(db_err)?;
        txn.commit().map_err(db_err)?;
        Ok(Self { db })
    }

    /// Store a request under its id (durable when this returns).
    pub fn put(&self, id: &str, plant: &Plant, spec: &TuningSpec) -> Result<(), StoreError> {
        let record = StoredRequest {
            version: RECORD_VERSION,
            plant: plant.clone(),
            spec: spec.clone(),
        };
        let bytes = serde_json::to_vec(&record).map_err(|e| StoreError::Corrupt {
            id: id.to_string(),
            reason: e.to_string(),
        })?;
        let txn = self.db.begin_write().map_err(db_err)?;
        {
            let mut table = txn.open_table(CONTROLLERS).map_err(db_err)?;
            table.insert(id, bytes.as_slice()).map_err(db_err)?;
        }
        txn.commit().map_err(db_err)?;
        Ok(())
    }

    /// The stored request of `id`, if any.
    pub fn get(&self, id: &str) -> Result<Option<StoredRequest>, StoreError> {
        use redb::ReadableTable;
        let txn = self.db.begin_read().map_err(db_err)?;
        let table = txn.open_table(CONTROLLERS).map_err(db_err)?;
        let Some(guard) = table.get(id).map_err(db_err)? else {
            return Ok(None);
        };
        let record: StoredRequest =
            serde_json::from_slice(guard.value()).map_err(|e| StoreError::Corrupt {
                id: id.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Some(record))
    }

    /// Number of stored controllers.
    pub fn len(&self) -> Result<u64, StoreError> {
        use redb::ReadableTableMetadata;
        let txn = self.db.begin_read().map_err(db_err)?;
        let table = txn.open_table(CONTROLLERS).map_err(db_err)?;
        table.len().map_err(db_err)
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> Result<bool, StoreError> {
        Ok(self.len()? == 0)
    }

    /// redb's own integrity check, then every record decodes and re-hashes to its id.
    pub fn check_integrity(&mut self) -> Result<u64, StoreError> {
        use redb::ReadableTable;
        if !self.db.check_integrity().map_err(db_err)? {
            return Err(StoreError::Db(
                "redb integrity check repaired the file".into(),
            ));
        }
        let txn = self.db.begin_read().map_err(db_err)?;
        let table = txn.open_table(CONTROLLERS).map_err(db_err)?;
        let mut count = 0;
        for item in table.iter().map_err(db_err)? {
            let (k, v) = item.map_err(db_err)?;
            let id = k.value().to_string();
            let record: StoredRequest =
                serde_json::from_slice(v.value()).map_err(|e| StoreError::Corrupt {
                    id: id.clone(),
                    reason: e.to_string(),
                })?;
            if controller_id(&record.plant, &record.spec) != id {
                return Err(StoreError::Corrupt {
                    id,
                    reason: "content does not hash to its id".into(),
                });
            }
            count += 1;
        }
        Ok(count)
    }
}
