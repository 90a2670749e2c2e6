//! The session table: ids (128-bit random), ownership by token, idle expiry, and the controller
//! cache shared by sessions. The table lock is never held across a step.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::session::{Prepared, Session};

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
}

impl Entry {
    /// True once the session was closed (by `CloseSession`, its stream ending, or expiry).
    pub fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    fn close(&self) {
        self.closed.store(true, Ordering::Release);
    }
}

/// All open sessions.
#[derive(Debug, Default)]
pub struct Sessions {
    map: Mutex<HashMap<String, Arc<Entry>>>,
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
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<Entry>>> {
        // A panic while holding this lock cannot leave the map inconsistent (single inserts and
        // removes), so a poisoned lock is still usable.
        self.map.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Number of open sessions.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// True when no session is open.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Insert a session; `None` when `max` sessions are already open.
    pub fn insert(&self, session: Session, owner: Option<String>, max: usize) -> Option<String> {
        let mut map = self.lock();
        if map.len() >= max {
            return None;
        }
        let id = random_id();
        map.insert(
            id.clone(),
            Arc::new(Entry {
                session: Mutex::new(session),
                owner,
                touched: Mutex::new(Instant::now()),
                closed: AtomicBool::new(false),
            }),
        );
        Some(id)
    }

    /// The session `id` if it exists and belongs to `token`.
    pub fn get(&self, id: &str, token: Option<&str>) -> Option<Arc<Entry>> {
        let map = self.lock();
        let entry = map.get(id)?;
        if entry.owner.as_deref() != token {
            return None;
        }
        Some(Arc::clone(entry))
    }

    /// Remove the session `id` if it belongs to `token`; true when removed.
    pub fn remove(&self, id: &str, token: Option<&str>) -> bool {
        let mut map = self.lock();
        match map.get(id) {
            Some(e) if e.owner.as_deref() == token => {
                e.close();
                map.remove(id);
                true
            }
            _ => false,
        }
    }

    /// Drop sessions idle for longer than `idle`; returns how many.
    pub fn expire(&self, idle: Duration) -> usize {
        let now = Instant::now();
        let mut map = self.lock();
        let before = map.len();
        map.retain(|_, e| {
            let t = *e.touched.lock().unwrap_or_else(|p| p.into_inner());
            let keep = now.duration_since(t) <= idle;
            if !keep {
                e.close();
            }
            keep
        });
        before - map.len()
    }
}

/// Cache of prepared controllers by id.
#[derive(Debug, Default)]
pub struct ControllerCache {
    map: Mutex<HashMap<String, Arc<Prepared>>>,
}

impl ControllerCache {
    /// The prepared controller of `id`, if cached.
    pub fn get(&self, id: &str) -> Option<Arc<Prepared>> {
        self.map
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(id)
            .cloned()
    }

    /// Cache a prepared controller.
    pub fn insert(&self, id: String, prep: Arc<Prepared>) {
        self.map
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(id, prep);
    }
}
