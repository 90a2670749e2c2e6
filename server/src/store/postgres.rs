//! The shared backend (PostgreSQL, `--store postgres://…`): every replica of a deployment reads
//! and writes the same controllers and persisted sessions.
//!
//! The schema is created on start by versioned migrations (the `schema_version` table, one row
//! per applied migration), under an advisory lock so replicas starting together apply each
//! migration once; a database of a newer schema than this server knows is refused. Records are
//! the same bytes as redb's (the canonical JSON a controller's id is the hash of), re-hashed on
//! every read. No TLS: the database is on loopback or a private network.
//!
//! The store's calls block (the trait's contract); the connections are driven by a small runtime
//! of the store's own, so a call works from the blocking pool and from any async context alike,
//! and every call ends within [`OP_TIMEOUT`] (an unreachable database is an error, never a hang).

use std::future::Future;
use std::str::FromStr;
use std::time::Duration;

use deadpool_postgres::{Manager, ManagerConfig, Pool, RecyclingMethod, Runtime};
use tokio_postgres::NoTls;

use ltrmpc::tuning::{Plant, TuningSpec};

use super::{
    checked_record_bytes, db_err, decode_record, decode_session, session_bytes, ControllerStore,
    SessionRecord, StoreError, StoredRequest,
};

/// Longest a store call may take (waiting for a connection included).
pub const OP_TIMEOUT: Duration = Duration::from_secs(10);

/// Most connections one replica holds.
const POOL_SIZE: usize = 16;

/// The advisory lock key the migrations run under ("ltrmpc" in ASCII).
const MIGRATION_LOCK: i64 = 0x6c74_726d_7063;

/// The migrations, in order: version `i + 1` is `MIGRATIONS[i]`. Never edit one that shipped;
/// append a new one.
const MIGRATIONS: [&str; 2] = [
    "CREATE TABLE controllers (
         id text PRIMARY KEY,
         record bytea NOT NULL,
         created_at timestamptz NOT NULL DEFAULT now()
     );
     CREATE TABLE write_probe (id integer PRIMARY KEY, at timestamptz NOT NULL);",
    "CREATE TABLE sessions (
         id text PRIMARY KEY,
         next_sequence bigint NOT NULL,
         record bytea NOT NULL,
         updated_at timestamptz NOT NULL DEFAULT now()
     );",
];

/// The PostgreSQL store.
pub struct PostgresStore {
    /// The URL without its password (for logs).
    shown: String,
    pool: Pool,
    /// Drives the connections; `None` only while dropping.
    rt: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for PostgresStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PostgresStore")
            .field("url", &self.shown)
            .finish_non_exhaustive()
    }
}

impl Drop for PostgresStore {
    fn drop(&mut self) {
        // Dropping a runtime blocks, which an async context forbids: shut it down in the
        // background instead (the connections close with it).
        if let Some(rt) = self.rt.take() {
            rt.shutdown_background();
        }
    }
}

/// `url` without the password, for logs.
fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let creds = &url[s + 3..at];
            match creds.find(':') {
                Some(c) => format!("{}{}:***{}", &url[..s + 3], &creds[..c], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

impl PostgresStore {
    /// Connect to `url` (a `postgres://` URL; `?host=/dir` for a Unix socket), apply the
    /// migrations this database lacks, and check the store takes a write.
    pub fn connect(url: &str) -> Result<Self, StoreError> {
        let shown = redact(url);
        let config = tokio_postgres::Config::from_str(url)
            .map_err(|e| StoreError::Db(format!("store URL {shown}: {e}")))?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("ltrmpc-store")
            .enable_all()
            .build()?;
        let manager = Manager::from_config(
            config,
            NoTls,
            ManagerConfig {
                recycling_method: RecyclingMethod::Fast,
            },
        );
        let pool = Pool::builder(manager)
            .max_size(POOL_SIZE)
            .runtime(Runtime::Tokio1)
            .wait_timeout(Some(OP_TIMEOUT))
            .create_timeout(Some(OP_TIMEOUT))
            .build()
            .map_err(db_err)?;
        let store = Self {
            shown,
            pool,
            rt: Some(rt),
        };
        let version = store.run(migrate(store.pool.clone()))?;
        store.reopen()?;
        tracing::info!(url = %store.shown, schema_version = version, "PostgreSQL controller store ready");
        Ok(store)
    }

    /// Run `f` on the store's runtime and wait for it, at most [`OP_TIMEOUT`].
    fn run<T, F>(&self, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: Future<Output = Result<T, StoreError>> + Send + 'static,
    {
        let rt = self
            .rt
            .as_ref()
            .ok_or_else(|| StoreError::Db("the store is closed".into()))?;
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        rt.spawn(async move {
            let r = match tokio::time::timeout(OP_TIMEOUT, f).await {
                Ok(r) => r,
                Err(_) => Err(StoreError::Db(format!(
                    "PostgreSQL did not answer within {} s",
                    OP_TIMEOUT.as_secs()
                ))),
            };
            let _ = tx.send(r);
        });
        rx.recv()
            .map_err(|_| StoreError::Db("the store's task ended without an answer".into()))?
    }
}

/// A pooled connection, or the reason there is none.
async fn client(pool: &Pool) -> Result<deadpool_postgres::Object, StoreError> {
    pool.get()
        .await
        .map_err(|e| StoreError::Db(format!("PostgreSQL: {e}")))
}

fn pg_err(e: tokio_postgres::Error) -> StoreError {
    StoreError::Db(format!("PostgreSQL: {e}"))
}

/// Apply the migrations the database lacks (under the advisory lock); the schema version after.
async fn migrate(pool: Pool) -> Result<i32, StoreError> {
    let mut c = client(&pool).await?;
    let txn = c.transaction().await.map_err(pg_err)?;
    txn.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])
        .await
        .map_err(pg_err)?;
    txn.batch_execute(
        "CREATE TABLE IF NOT EXISTS schema_version (
             version integer PRIMARY KEY,
             applied_at timestamptz NOT NULL DEFAULT now()
         )",
    )
    .await
    .map_err(pg_err)?;
    let row = txn
        .query_one("SELECT COALESCE(MAX(version), 0) FROM schema_version", &[])
        .await
        .map_err(pg_err)?;
    let current: i32 = row.get(0);
    let known = MIGRATIONS.len() as i32;
    if current > known {
        return Err(StoreError::Db(format!(
            "the database's schema is version {current}, newer than this server's {known}; \
             upgrade the server"
        )));
    }
    for (i, sql) in MIGRATIONS.iter().enumerate().skip(current as usize) {
        let version = i as i32 + 1;
        txn.batch_execute(sql).await.map_err(pg_err)?;
        txn.execute(
            "INSERT INTO schema_version (version) VALUES ($1)",
            &[&version],
        )
        .await
        .map_err(pg_err)?;
        tracing::info!(version, "applied store migration");
    }
    txn.commit().await.map_err(pg_err)?;
    Ok(known)
}

impl ControllerStore for PostgresStore {
    fn put(&self, id: &str, plant: &Plant, spec: &TuningSpec) -> Result<(), StoreError> {
        let bytes = checked_record_bytes(id, plant, spec)?;
        let (pool, id) = (self.pool.clone(), id.to_string());
        self.run(async move {
            let c = client(&pool).await?;
            c.execute(
                "INSERT INTO controllers (id, record) VALUES ($1, $2) ON CONFLICT (id) DO NOTHING",
                &[&id, &bytes],
            )
            .await
            .map_err(pg_err)?;
            Ok(())
        })
    }

    fn get(&self, id: &str) -> Result<Option<StoredRequest>, StoreError> {
        let (pool, id) = (self.pool.clone(), id.to_string());
        self.run(async move {
            let c = client(&pool).await?;
            let row = c
                .query_opt("SELECT record FROM controllers WHERE id = $1", &[&id])
                .await
                .map_err(pg_err)?;
            match row {
                None => Ok(None),
                Some(row) => {
                    let bytes: Vec<u8> = row.get(0);
                    decode_record(&id, &bytes).map(Some)
                }
            }
        })
    }

    fn len(&self) -> Result<u64, StoreError> {
        let pool = self.pool.clone();
        self.run(async move {
            let c = client(&pool).await?;
            let row = c
                .query_one("SELECT COUNT(*) FROM controllers", &[])
                .await
                .map_err(pg_err)?;
            let n: i64 = row.get(0);
            Ok(n.max(0) as u64)
        })
    }

    fn reopen(&self) -> Result<(), StoreError> {
        let pool = self.pool.clone();
        self.run(async move {
            let c = client(&pool).await?;
            c.execute(
                "INSERT INTO write_probe (id, at) VALUES (1, now())
                 ON CONFLICT (id) DO UPDATE SET at = now()",
                &[],
            )
            .await
            .map_err(pg_err)?;
            Ok(())
        })
    }

    fn put_session(&self, id: &str, record: &SessionRecord) -> Result<(), StoreError> {
        let bytes = session_bytes(id, record)?;
        let next = i64::try_from(record.next_sequence).map_err(|_| StoreError::Encode {
            id: id.to_string(),
            reason: format!(
                "sequence {} is past the store's range",
                record.next_sequence
            ),
        })?;
        let (pool, id) = (self.pool.clone(), id.to_string());
        self.run(async move {
            let c = client(&pool).await?;
            c.execute(
                "INSERT INTO sessions (id, next_sequence, record) VALUES ($1, $2, $3)
                 ON CONFLICT (id) DO UPDATE
                   SET next_sequence = EXCLUDED.next_sequence, record = EXCLUDED.record,
                       updated_at = now()
                   WHERE sessions.next_sequence < EXCLUDED.next_sequence",
                &[&id, &next, &bytes],
            )
            .await
            .map_err(pg_err)?;
            Ok(())
        })
    }

    fn get_session(&self, id: &str) -> Result<Option<SessionRecord>, StoreError> {
        let (pool, id) = (self.pool.clone(), id.to_string());
        self.run(async move {
            let c = client(&pool).await?;
            let row = c
                .query_opt("SELECT record FROM sessions WHERE id = $1", &[&id])
                .await
                .map_err(pg_err)?;
            match row {
                None => Ok(None),
                Some(row) => {
                    let bytes: Vec<u8> = row.get(0);
                    decode_session(&id, &bytes).map(Some)
                }
            }
        })
    }

    fn backend(&self) -> &'static str {
        "postgres"
    }
}

#[cfg(test)]
mod tests {
    use super::redact;

    #[test]
    fn the_password_is_not_shown() {
        assert_eq!(
            redact("postgres://u:secret@127.0.0.1:5/db"),
            "postgres://u:***@127.0.0.1:5/db"
        );
        assert_eq!(redact("postgres://u@h/db"), "postgres://u@h/db");
    }
}
