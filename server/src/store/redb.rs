//! The embedded backend (redb), the default: controllers and persisted sessions in one file,
//! `controllers.redb` under the data directory.
//!
//! Every read re-hashes the stored bytes: a record whose content does not hash to its id (an
//! altered byte on disk) is reported as corrupt and never decoded into a controller. After a
//! failed write redb refuses every later operation until the database is reopened
//! ([`Store::reopen`]).

use std::path::{Path, PathBuf};
use std::sync::{PoisonError, RwLock};

use redb::{Database, ReadableDatabase, TableDefinition};

use ltrmpc::tuning::{Plant, TuningSpec};

use super::{
    checked_record_bytes, db_err, decode_record, decode_session, session_bytes, ControllerStore,
    SessionRecord, StoreError, StoredRequest,
};

const CONTROLLERS: TableDefinition<&str, &[u8]> = TableDefinition::new("controllers");

/// Persisted sessions by id (JSON [`SessionRecord`]s).
const SESSIONS: TableDefinition<&str, &[u8]> = TableDefinition::new("sessions");

/// One key rewritten by [`Store::reopen`] to prove that the reopened file takes writes.
const PROBE: TableDefinition<&str, u64> = TableDefinition::new("write_probe");

/// A stored record that failed the integrity check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CorruptRecord {
    /// Its id (the key it is stored under).
    pub id: String,
    /// Why it is refused.
    pub reason: String,
}

/// What [`Store::integrity_report`] found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IntegrityReport {
    /// Records that hash to their id and decode.
    pub sound: u64,
    /// Records refused (never served).
    pub corrupt: Vec<CorruptRecord>,
    /// True when redb's own check had to repair the file.
    pub repaired: bool,
}

/// The controller store.
pub struct Store {
    path: PathBuf,
    /// `None` after a failed [`Store::reopen`] (every operation fails until one succeeds).
    db: RwLock<Option<Database>>,
    #[cfg(test)]
    faults: fault::Switch,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Store {
    /// Open (or create) the store in `dir` (file `controllers.redb`).
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("controllers.redb");
        #[cfg(test)]
        let faults = fault::Switch::default();
        #[cfg(test)]
        let db = fault::create(&path, &faults)?;
        #[cfg(not(test))]
        let db = Database::create(&path).map_err(db_err)?;
        let txn = db.begin_write().map_err(db_err)?;
        txn.open_table(CONTROLLERS).map_err(db_err)?;
        txn.open_table(SESSIONS).map_err(db_err)?;
        txn.commit().map_err(db_err)?;
        Ok(Self {
            path,
            db: RwLock::new(Some(db)),
            #[cfg(test)]
            faults,
        })
    }

    /// Open the store in `dir` and run [`Store::integrity_report`]: corrupt records are logged
    /// (warn, with their ids) and stay refused by [`Store::get`]; only a file redb cannot open or
    /// check is an error.
    pub fn open_checked(dir: &Path) -> Result<Self, StoreError> {
        let mut store = Self::open(dir)?;
        let report = store.integrity_report()?;
        if report.repaired {
            tracing::warn!(path = %store.path.display(), "redb's integrity check repaired the controller store");
        }
        for c in &report.corrupt {
            tracing::warn!(controller_id = %c.id, reason = %c.reason, "corrupt record in the controller store: it will not be served");
        }
        tracing::info!(
            records = report.sound,
            corrupt = report.corrupt.len(),
            "controller store checked"
        );
        Ok(store)
    }

    /// Run `f` on the open database (an error while it is closed after a failed reopen).
    fn with_db<T>(
        &self,
        f: impl FnOnce(&Database) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let guard = self.db.read().unwrap_or_else(PoisonError::into_inner);
        let db = guard.as_ref().ok_or_else(|| {
            StoreError::Db("the database is closed after a failure (not yet reopened)".into())
        })?;
        f(db)
    }

    /// Store a request under its id (durable when this returns). `id` must be
    /// [`controller_id`]`(plant, spec)`.
    pub fn put(&self, id: &str, plant: &Plant, spec: &TuningSpec) -> Result<(), StoreError> {
        let bytes = checked_record_bytes(id, plant, spec)?;
        self.with_db(|db| {
            let txn = db.begin_write().map_err(db_err)?;
            {
                let mut table = txn.open_table(CONTROLLERS).map_err(db_err)?;
                table.insert(id, bytes.as_slice()).map_err(db_err)?;
            }
            txn.commit().map_err(db_err)
        })
    }

    /// The stored request of `id`, if any; [`StoreError::Corrupt`] when the stored bytes do not
    /// hash to `id` or do not decode.
    pub fn get(&self, id: &str) -> Result<Option<StoredRequest>, StoreError> {
        use redb::ReadableTable;
        self.with_db(|db| {
            let txn = db.begin_read().map_err(db_err)?;
            let table = txn.open_table(CONTROLLERS).map_err(db_err)?;
            let Some(guard) = table.get(id).map_err(db_err)? else {
                return Ok(None);
            };
            decode_record(id, guard.value()).map(Some)
        })
    }

    /// Number of stored controllers.
    pub fn len(&self) -> Result<u64, StoreError> {
        use redb::ReadableTableMetadata;
        self.with_db(|db| {
            let txn = db.begin_read().map_err(db_err)?;
            let table = txn.open_table(CONTROLLERS).map_err(db_err)?;
            table.len().map_err(db_err)
        })
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> Result<bool, StoreError> {
        Ok(self.len()? == 0)
    }

    /// redb's own integrity check (repairing the file if it must), then every record: those that
    /// do not hash to their id or do not decode are listed, the others counted.
    pub fn integrity_report(&mut self) -> Result<IntegrityReport, StoreError> {
        use redb::ReadableTable;
        let slot = self.db.get_mut().unwrap_or_else(PoisonError::into_inner);
        let db = slot.as_mut().ok_or_else(|| {
            StoreError::Db("the database is closed after a failure (not yet reopened)".into())
        })?;
        let repaired = !db.check_integrity().map_err(db_err)?;
        let txn = db.begin_read().map_err(db_err)?;
        let table = txn.open_table(CONTROLLERS).map_err(db_err)?;
        let mut report = IntegrityReport {
            repaired,
            ..IntegrityReport::default()
        };
        for item in table.iter().map_err(db_err)? {
            let (k, v) = item.map_err(db_err)?;
            match decode_record(k.value(), v.value()) {
                Ok(_) => report.sound += 1,
                Err(StoreError::Corrupt { id, reason }) => {
                    report.corrupt.push(CorruptRecord { id, reason })
                }
                Err(e) => return Err(e),
            }
        }
        Ok(report)
    }

    /// [`Store::integrity_report`] as a pass or fail: the number of records, or an error when redb
    /// had to repair the file or a record is corrupt (the first one).
    pub fn check_integrity(&mut self) -> Result<u64, StoreError> {
        let report = self.integrity_report()?;
        if report.repaired {
            return Err(StoreError::Db(
                "redb integrity check repaired the file".into(),
            ));
        }
        if let Some(c) = report.corrupt.into_iter().next() {
            return Err(StoreError::Corrupt {
                id: c.id,
                reason: c.reason,
            });
        }
        Ok(report.sound)
    }

    /// Close the database and open it again (redb refuses every operation after a failed write
    /// until then), and prove it takes a write. On failure the store stays closed (every operation
    /// fails) until a later reopen succeeds. Waits for the reads and writes in flight.
    pub fn reopen(&self) -> Result<(), StoreError> {
        let mut slot = self.db.write().unwrap_or_else(PoisonError::into_inner);
        // The old handle holds the file lock: drop it before opening the file again.
        *slot = None;
        #[cfg(test)]
        let db = fault::create(&self.path, &self.faults)?;
        #[cfg(not(test))]
        let db = Database::create(&self.path).map_err(db_err)?;
        let probe = || -> Result<(), StoreError> {
            let txn = db.begin_write().map_err(db_err)?;
            {
                txn.open_table(CONTROLLERS).map_err(db_err)?;
                let mut t = txn.open_table(PROBE).map_err(db_err)?;
                let now = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs());
                t.insert("reopened", now).map_err(db_err)?;
            }
            txn.commit().map_err(db_err)
        };
        probe()?;
        *slot = Some(db);
        Ok(())
    }

    /// Make every write to the file fail (`true`) or work again (`false`): tests of the failure
    /// handling only.
    #[cfg(test)]
    pub(crate) fn fail_writes(&self, fail: bool) {
        self.faults.set(fail);
    }
}

impl ControllerStore for Store {
    fn put(&self, id: &str, plant: &Plant, spec: &TuningSpec) -> Result<(), StoreError> {
        Store::put(self, id, plant, spec)
    }

    fn get(&self, id: &str) -> Result<Option<StoredRequest>, StoreError> {
        Store::get(self, id)
    }

    fn len(&self) -> Result<u64, StoreError> {
        Store::len(self)
    }

    fn reopen(&self) -> Result<(), StoreError> {
        Store::reopen(self)
    }

    fn put_session(&self, id: &str, record: &SessionRecord) -> Result<(), StoreError> {
        use redb::ReadableTable;
        let bytes = session_bytes(id, record)?;
        self.with_db(|db| {
            let txn = db.begin_write().map_err(db_err)?;
            {
                let mut table = txn.open_table(SESSIONS).map_err(db_err)?;
                let newer = match table.get(id).map_err(db_err)? {
                    Some(old) => decode_session(id, old.value())
                        .map_or(true, |o| record.next_sequence > o.next_sequence),
                    None => true,
                };
                if newer {
                    table.insert(id, bytes.as_slice()).map_err(db_err)?;
                }
            }
            txn.commit().map_err(db_err)
        })
    }

    fn get_session(&self, id: &str) -> Result<Option<SessionRecord>, StoreError> {
        use redb::ReadableTable;
        self.with_db(|db| {
            let txn = db.begin_read().map_err(db_err)?;
            let table = txn.open_table(SESSIONS).map_err(db_err)?;
            let Some(guard) = table.get(id).map_err(db_err)? else {
                return Ok(None);
            };
            decode_session(id, guard.value()).map(Some)
        })
    }

    fn backend(&self) -> &'static str {
        "redb"
    }

    #[cfg(test)]
    fn fail_writes(&self, fail: bool) {
        Store::fail_writes(self, fail);
    }
}

/// Fault injection for the tests: the database file behind a redb backend whose writes can be
/// made to fail, as a full or failing disk would.
#[cfg(test)]
mod fault {
    use std::ops::Bound;
    use std::path::Path;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    use redb::backends::FileBackend;
    use redb::{BackendError, Database, StorageBackend};

    use super::super::{db_err, StoreError};

    /// Shared by the store and every backend it opens.
    #[derive(Debug, Clone, Default)]
    pub(super) struct Switch(Arc<AtomicBool>);

    impl Switch {
        pub(super) fn set(&self, fail: bool) {
            self.0.store(fail, Ordering::SeqCst);
        }

        fn check(&self) -> Result<(), BackendError> {
            if self.0.load(Ordering::SeqCst) {
                Err(BackendError::Io(std::io::Error::other(
                    "injected write failure",
                )))
            } else {
                Ok(())
            }
        }
    }

    /// redb's file backend with failing writes while the switch is on.
    #[derive(Debug)]
    struct Faulty {
        inner: FileBackend,
        switch: Switch,
    }

    pub(super) fn create(path: &Path, switch: &Switch) -> Result<Database, StoreError> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)?;
        let backend = Faulty {
            inner: FileBackend::new(file),
            switch: switch.clone(),
        };
        redb::Builder::new()
            .create_with_backend(backend)
            .map_err(db_err)
    }

    impl StorageBackend for Faulty {
        fn len(&self) -> Result<u64, BackendError> {
            self.inner.len()
        }
        fn read(&self, offset: u64, out: &mut [u8]) -> Result<(), BackendError> {
            self.inner.read(offset, out)
        }
        fn set_len(&self, len: u64) -> Result<(), BackendError> {
            self.switch.check()?;
            self.inner.set_len(len)
        }
        fn sync_data(&self) -> Result<(), BackendError> {
            self.switch.check()?;
            self.inner.sync_data()
        }
        fn write(&self, offset: u64, data: &[u8]) -> Result<(), BackendError> {
            self.switch.check()?;
            self.inner.write(offset, data)
        }
        fn close(&self) -> Result<(), BackendError> {
            self.inner.close()
        }
        fn try_lock_range(&self, s: Bound<u64>, e: Bound<u64>) -> Result<bool, BackendError> {
            self.inner.try_lock_range(s, e)
        }
        fn try_lock_shared_range(
            &self,
            s: Bound<u64>,
            e: Bound<u64>,
        ) -> Result<bool, BackendError> {
            self.inner.try_lock_shared_range(s, e)
        }
        fn lock_range(&self, s: Bound<u64>, e: Bound<u64>) -> Result<(), BackendError> {
            self.inner.lock_range(s, e)
        }
        fn lock_shared_range(&self, s: Bound<u64>, e: Bound<u64>) -> Result<(), BackendError> {
            self.inner.lock_shared_range(s, e)
        }
        fn unlock_range(&self, s: Bound<u64>, e: Bound<u64>) -> Result<(), BackendError> {
            self.inner.unlock_range(s, e)
        }
        fn query_lock_range(&self, s: Bound<u64>, e: Bound<u64>) -> Result<bool, BackendError> {
            self.inner.query_lock_range(s, e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::controller_id;
    use super::*;

    fn plant_and_spec(rho: f64) -> (Plant, TuningSpec) {
        let plant = ltrmpc::quadrotor::plant();
        let mut spec = ltrmpc::quadrotor::spec(ltrmpc::tuning::WeightPreset::Inverse);
        spec.rho = rho;
        (plant, spec)
    }

    #[test]
    fn a_failed_write_fails_every_later_write_until_reopened() {
        let dir = tempfile::tempdir().expect("temp dir");
        let store = Store::open(dir.path()).expect("open");
        let (plant, spec) = plant_and_spec(0.001);
        let id = controller_id(&plant, &spec);
        store.fail_writes(true);
        assert!(store.put(&id, &plant, &spec).is_err(), "injected failure");
        store.fail_writes(false);
        // redb latches the failure: the disk works again, the handle does not.
        let e = store.put(&id, &plant, &spec);
        assert!(e.is_err(), "redb latches a failed write: {e:?}");
        // A reopen while the disk still fails is refused and leaves the store closed.
        store.fail_writes(true);
        assert!(store.reopen().is_err());
        assert!(store.get(&id).is_err());
        store.fail_writes(false);
        store.reopen().expect("reopen once the disk works");
        store.put(&id, &plant, &spec).expect("write after reopen");
        assert_eq!(
            store.get(&id).expect("read").map(|r| r.spec.rho),
            Some(0.001)
        );
    }

    #[test]
    fn put_refuses_an_id_that_is_not_the_records_hash() {
        let dir = tempfile::tempdir().expect("temp dir");
        let store = Store::open(dir.path()).expect("open");
        let (plant, spec) = plant_and_spec(0.001);
        let e = store.put(&"0".repeat(32), &plant, &spec);
        assert!(matches!(e, Err(StoreError::Encode { .. })), "{e:?}");
        assert!(store.is_empty().expect("len"));
    }
}
