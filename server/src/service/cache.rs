//! The controller cache: prepared controllers by id, bounded by their estimated memory
//! ([`Prepared::estimated_bytes`]); the least recently used go first. An evicted controller is
//! re-tuned from the store on its next use (the method is deterministic: same id, same
//! controller), and sessions already holding it keep their own reference.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use ltrmpc::session::Prepared;

/// Cache of prepared controllers by id, at most `capacity` estimated bytes.
#[derive(Debug)]
pub struct ControllerCache {
    capacity: u64,
    inner: Mutex<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    map: HashMap<String, Slot>,
    bytes: u64,
    clock: u64,
}

#[derive(Debug)]
struct Slot {
    prep: Arc<Prepared>,
    bytes: u64,
    used: u64,
}

impl ControllerCache {
    /// An empty cache holding at most `capacity` estimated bytes.
    pub fn new(capacity: u64) -> Self {
        Self {
            capacity,
            inner: Mutex::new(Inner::default()),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The prepared controller of `id`, if cached (it becomes the most recently used).
    pub fn get(&self, id: &str) -> Option<Arc<Prepared>> {
        let mut inner = self.lock();
        inner.clock += 1;
        let now = inner.clock;
        inner.map.get_mut(id).map(|s| {
            s.used = now;
            Arc::clone(&s.prep)
        })
    }

    /// Cache a prepared controller, evicting the least recently used until the estimated total
    /// fits the capacity; one larger than the whole capacity is not kept. Returns the number of
    /// controllers evicted.
    pub fn insert(&self, id: String, prep: Arc<Prepared>) -> usize {
        let bytes = prep.estimated_bytes() as u64;
        let mut inner = self.lock();
        if let Some(old) = inner.map.remove(&id) {
            inner.bytes -= old.bytes;
        }
        if bytes > self.capacity {
            tracing::warn!(
                controller_id = %id,
                estimated_mib = bytes >> 20,
                "controller larger than the whole cache: served, not cached"
            );
            return 0;
        }
        let mut evicted = 0;
        while inner.bytes + bytes > self.capacity {
            let Some(oldest) = inner
                .map
                .iter()
                .min_by_key(|(_, s)| s.used)
                .map(|(k, _)| k.clone())
            else {
                break;
            };
            if let Some(s) = inner.map.remove(&oldest) {
                inner.bytes -= s.bytes;
                evicted += 1;
            }
        }
        inner.clock += 1;
        let used = inner.clock;
        inner.bytes += bytes;
        inner.map.insert(id, Slot { prep, bytes, used });
        evicted
    }

    /// Estimated bytes of the cached controllers.
    pub fn bytes(&self) -> u64 {
        self.lock().bytes
    }

    /// Number of cached controllers.
    pub fn len(&self) -> usize {
        self.lock().map.len()
    }

    /// True when nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The default capacity: a quarter of the machine's memory (`/proc/meminfo`), 1 GiB where that
/// cannot be read.
pub fn default_capacity() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kib| kib.parse::<u64>().ok())
        })
        .map_or(1 << 30, |kib| kib.saturating_mul(1024) / 4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltrmpc::tuning::{tune, WeightPreset};

    fn prepared(horizon: usize) -> Arc<Prepared> {
        let q = ltrmpc::quadrotor::plant();
        let mut spec = ltrmpc::quadrotor::spec(WeightPreset::Inverse);
        spec.horizon = horizon;
        let ctrl = tune(&q, &spec).expect("tune");
        Arc::new(Prepared::new(Arc::new(ctrl)).expect("prepare"))
    }

    #[test]
    fn least_recently_used_go_first_and_the_total_stays_under_the_capacity() {
        let p = prepared(20);
        let one = p.estimated_bytes() as u64;
        let cache = ControllerCache::new(3 * one + one / 2);
        for id in ["a", "b", "c"] {
            assert_eq!(cache.insert(id.into(), Arc::clone(&p)), 0);
        }
        assert!(cache.get("a").is_some()); // b is now the oldest
        assert_eq!(cache.insert("d".into(), Arc::clone(&p)), 1);
        assert!(
            cache.get("b").is_none(),
            "the least recently used is evicted"
        );
        for id in ["a", "c", "d"] {
            assert!(cache.get(id).is_some(), "{id}");
        }
        assert_eq!(cache.bytes(), 3 * one);
        // re-inserting an id replaces it without double charging
        cache.insert("a".into(), Arc::clone(&p));
        assert_eq!((cache.len(), cache.bytes()), (3, 3 * one));
    }

    #[test]
    fn a_controller_larger_than_the_cache_is_not_kept() {
        let small = prepared(10);
        let big = prepared(60);
        let cache = ControllerCache::new(big.estimated_bytes() as u64 - 1);
        cache.insert("s".into(), small);
        assert_eq!(cache.insert("b".into(), big), 0);
        assert!(cache.get("b").is_none());
        assert!(
            cache.get("s").is_some(),
            "nothing evicted for a controller that is not kept"
        );
        assert!(default_capacity() >= 1 << 20);
    }
}
