//! The session table: ids (128-bit random), ownership by token, idle expiry, the memory budget of
//! all open sessions. The table lock is never held
//! across a step.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ltrmpc::session::{Session, SolverKind};

/// A session and the token that opened it.
#[derive(Debug)]
pub struct Entry {
    /// The session (its own lock: one step at a time per session).
    pub session: Mutex<Session>,
    /// Token of the caller that opened it (`None` without authentication).
    pub owner: Option<String>,
    /// Last use, for expiry.
    pub touched: Mutex<Instant>,
    /// Set when the session is closed or expires, so that a stream holding the entry stops using it.
    closed: AtomicBool,
    /// Solvers whose memory is charged to the budget (bit per [`SolverKind`]), and the bytes.
    charged: Mutex<(u8, u64)>,
    /// The id of the controller the session runs (for its persisted state).
    pub controller_id: String,
    /// The last answer (a `StepResponse`, protobuf bytes), kept while sessions are persisted.
    pub last_step: Mutex<Option<Vec<u8>>>,
    /// The `next_sequence` of the last state persisted (0: none yet).
    pub persisted: AtomicU64,
}

/// A session to insert into the table.
#[derive(Debug)]
pub struct NewSession {
    /// The session.
    pub session: Session,
    /// The tenant opening it.
    pub owner: Option<String>,
    /// The controller it runs.
    pub controller_id: String,
    /// Its id when it resumes a persisted one (replacing a session of that id and tenant still
    /// open here); `None`: a fresh random id.
    pub id: Option<String>,
}

fn solver_bit(kind: SolverKind) -> u8 {
    match kind {
        SolverKind::UnconstrainedLs => 1,
        SolverKind::ClarabelQp => 2,
        SolverKind::OsqpQp => 4,
        SolverKind::UnconstrainedClipped => 8,
        SolverKind::DaqpQp => 16,
    }
}

impl Entry {
    /// True once the session was closed (by `CloseSession`, its stream ending, or expiry).
    pub fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    fn close(&self) {
        self.closed.store(true, Ordering::Release);
    }

    /// True when the memory of `kind`'s solver is already charged for this session.
    pub fn is_charged(&self, kind: SolverKind) -> bool {
        self.charged.lock().unwrap_or_else(|p| p.into_inner()).0 & solver_bit(kind) != 0
    }
}

/// Why a session could not be opened or grow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Full {
    /// `max` sessions are open.
    Sessions,
    /// The memory budget would be exceeded.
    Memory,
}

#[derive(Debug, Default)]
struct Table {
    map: HashMap<String, Arc<Entry>>,
    bytes: u64,
}

/// All open sessions.
#[derive(Debug, Default)]
pub struct Sessions {
    table: Mutex<Table>,
}

/// A fresh unguessable id: 128 random bits in hex.
pub fn random_id() -> String {
    let mut bytes = [0u8; 16];
    if getrandom::fill(&mut bytes).is_err() {
        // The OS generator is unavailable: fall back to a time- and address-derived value that is
        // still unique (never expected on Linux).
        let t = Instant::now();
        let seed = format!("{:?}{:p}", t, &bytes);
        let h = <sha2::Sha256 as sha2::Digest>::digest(seed.as_bytes());
        bytes.copy_from_slice(&h[..16]);
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Sessions {
    fn lock(&self) -> std::sync::MutexGuard<'_, Table> {
        // A panic while holding this lock cannot leave the map inconsistent (single inserts and
        // removes), so a poisoned lock is still usable.
        self.table.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Number of open sessions.
    pub fn len(&self) -> usize {
        self.lock().map.len()
    }

    /// Estimated memory charged by all open sessions, bytes.
    pub fn bytes(&self) -> u64 {
        self.lock().bytes
    }

    /// True when no session is open.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Insert a session charged `bytes` (the memory of its default solver); refused when `max`
    /// sessions are open or the charged total would exceed `max_bytes`. A resumed session
    /// replaces the session of its id still open here, if any (the resume checked the tenant).
    pub fn insert(
        &self,
        new: NewSession,
        max: usize,
        bytes: u64,
        max_bytes: u64,
    ) -> Result<String, Full> {
        let mut table = self.lock();
        let NewSession {
            session,
            owner,
            controller_id,
            id,
        } = new;
        if let Some(id) = &id {
            if let Some(old) = table.map.remove(id) {
                old.close();
                let freed = old.charged.lock().unwrap_or_else(|p| p.into_inner()).1;
                table.bytes = table.bytes.saturating_sub(freed);
            }
        }
        if table.map.len() >= max {
            return Err(Full::Sessions);
        }
        let total = table.bytes.saturating_add(bytes);
        if total > max_bytes {
            return Err(Full::Memory);
        }
        let bit = solver_bit(session.solver());
        let id = id.unwrap_or_else(random_id);
        table.map.insert(
            id.clone(),
            Arc::new(Entry {
                session: Mutex::new(session),
                owner,
                touched: Mutex::new(Instant::now()),
                closed: AtomicBool::new(false),
                charged: Mutex::new((bit, bytes)),
                controller_id,
                last_step: Mutex::new(None),
                persisted: AtomicU64::new(0),
            }),
        );
        table.bytes = total;
        Ok(id)
    }

    /// Charge `bytes` more to `entry` for the solver `kind` (first use in the session); false when
    /// the budget `max_bytes` would be exceeded. A session no longer in the table is not charged.
    pub fn charge(&self, entry: &Entry, kind: SolverKind, bytes: u64, max_bytes: u64) -> bool {
        let mut table = self.lock();
        let mut charged = entry.charged.lock().unwrap_or_else(|p| p.into_inner());
        if charged.0 & solver_bit(kind) != 0 {
            return true;
        }
        let total = table.bytes.saturating_add(bytes);
        if total > max_bytes {
            return false;
        }
        if table
            .map
            .values()
            .any(|e| std::ptr::eq(Arc::as_ptr(e), entry))
        {
            table.bytes = total;
            charged.1 = charged.1.saturating_add(bytes);
        }
        charged.0 |= solver_bit(kind);
        true
    }

    /// The session `id` if it exists and belongs to `token`.
    pub fn get(&self, id: &str, token: Option<&str>) -> Option<Arc<Entry>> {
        let table = self.lock();
        let entry = table.map.get(id)?;
        if entry.owner.as_deref() != token {
            return None;
        }
        Some(Arc::clone(entry))
    }

    /// Remove the session `id` if it belongs to `token`; the removed entry, if any.
    pub fn remove(&self, id: &str, token: Option<&str>) -> Option<Arc<Entry>> {
        let mut table = self.lock();
        match table.map.get(id) {
            Some(e) if e.owner.as_deref() == token => {
                let e = table.map.remove(id)?;
                e.close();
                let bytes = e.charged.lock().unwrap_or_else(|p| p.into_inner()).1;
                table.bytes = table.bytes.saturating_sub(bytes);
                Some(e)
            }
            _ => None,
        }
    }

    /// Remove the session `id` if it is still `entry` (not replaced by a resume since); the
    /// removed entry, if any.
    pub fn remove_entry(&self, id: &str, entry: &Arc<Entry>) -> Option<Arc<Entry>> {
        let mut table = self.lock();
        if !table.map.get(id).is_some_and(|e| Arc::ptr_eq(e, entry)) {
            return None;
        }
        let e = table.map.remove(id)?;
        e.close();
        let bytes = e.charged.lock().unwrap_or_else(|p| p.into_inner()).1;
        table.bytes = table.bytes.saturating_sub(bytes);
        Some(e)
    }

    /// Drop sessions idle for longer than `idle`; returns how many.
    pub fn expire(&self, idle: Duration) -> usize {
        let now = Instant::now();
        let mut table = self.lock();
        let before = table.map.len();
        let mut freed = 0u64;
        table.map.retain(|_, e| {
            let t = *e.touched.lock().unwrap_or_else(|p| p.into_inner());
            let keep = now.duration_since(t) <= idle;
            if !keep {
                e.close();
                freed += e.charged.lock().unwrap_or_else(|p| p.into_inner()).1;
            }
            keep
        });
        table.bytes = table.bytes.saturating_sub(freed);
        before - table.map.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltrmpc::session::Prepared;
    use ltrmpc::tuning::{tune, WeightPreset};

    fn session() -> Session {
        let q = ltrmpc::quadrotor::plant();
        let ctrl = tune(&q, &ltrmpc::quadrotor::spec(WeightPreset::Inverse)).expect("tune");
        let prep = Arc::new(Prepared::new(Arc::new(ctrl)).expect("prepare"));
        Session::open(prep, SolverKind::UnconstrainedLs, &[], &[]).expect("open")
    }

    fn new(owner: Option<&str>) -> NewSession {
        NewSession {
            session: session(),
            owner: owner.map(String::from),
            controller_id: "c".into(),
            id: None,
        }
    }

    #[test]
    fn a_resumed_session_replaces_the_open_one_of_its_id() {
        let t = Sessions::default();
        let a = t.insert(new(None), 10, 100, 1000).expect("a");
        let old = t.get(&a, None).expect("a");
        let mut again = new(None);
        again.id = Some(a.clone());
        assert_eq!(t.insert(again, 10, 200, 1000), Ok(a.clone()));
        assert!(old.is_closed(), "the replaced entry is closed");
        assert_eq!((t.len(), t.bytes()), (1, 200));
    }

    #[test]
    fn charges_follow_inserts_charges_removes_and_expiry() {
        let t = Sessions::default();
        let a = t.insert(new(None), 10, 100, 1000).expect("a");
        let b = t.insert(new(Some("tok")), 10, 300, 1000).expect("b");
        assert_eq!(t.bytes(), 400);
        assert_eq!(t.insert(new(None), 10, 601, 1000), Err(Full::Memory));
        assert_eq!(t.insert(new(None), 2, 1, 1000), Err(Full::Sessions));
        // another solver on `a`: charged once, refused over the budget
        let ea = t.get(&a, None).expect("a");
        assert!(ea.is_charged(SolverKind::UnconstrainedLs));
        assert!(!t.charge(&ea, SolverKind::ClarabelQp, 700, 1000));
        assert!(t.charge(&ea, SolverKind::ClarabelQp, 500, 1000));
        assert!(
            t.charge(&ea, SolverKind::ClarabelQp, 500, 1000),
            "already charged"
        );
        assert_eq!(t.bytes(), 900);
        // removal needs the owner, and frees what the session was charged
        assert!(t.remove(&b, None).is_none());
        assert!(t.remove(&b, Some("tok")).is_some());
        assert_eq!(t.bytes(), 600);
        std::thread::sleep(Duration::from_millis(5));
        assert_eq!(t.expire(Duration::from_millis(1)), 1);
        assert_eq!((t.len(), t.bytes()), (0, 0));
        // a removed session is not charged any more
        assert!(t.charge(&ea, SolverKind::OsqpQp, 100, 1000));
        assert_eq!(t.bytes(), 0);
    }
}
