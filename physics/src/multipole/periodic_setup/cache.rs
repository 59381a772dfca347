//! The process-wide cache of periodic set-ups: one per (box edge, order, tolerance), built on
//! first use, shared by every solve, the least recently used evicted beyond a memory limit.

use std::sync::{Arc, Mutex, OnceLock};

use super::PeriodicSetup;

/// Most memory the process keeps in shared set-ups; the least recently used go first.
pub const SETUP_CACHE_BYTES: usize = 256 << 20;

struct CacheEntry {
    key: (u64, usize, u64),
    setup: Arc<PeriodicSetup>,
    last_use: u64,
}

#[derive(Default)]
struct SetupCache {
    entries: Vec<CacheEntry>,
    clock: u64,
    builds: u64,
    hits: u64,
}

fn cache() -> &'static Mutex<SetupCache> {
    static CACHE: OnceLock<Mutex<SetupCache>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// What the process-wide set-up cache holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetupCacheStats {
    pub entries: usize,
    pub bytes: usize,
    /// Set-ups built and requests served from the cache since the process started.
    pub builds: u64,
    pub hits: u64,
}

/// The set-up of `(box_length, order, tolerance)`, built on first use and shared afterwards;
/// the second value says whether this call built it.
pub fn shared_setup(box_length: f64, order: usize, tolerance: f64) -> (Arc<PeriodicSetup>, bool) {
    let key = (box_length.to_bits(), order, tolerance.to_bits());
    // A poisoned lock only means a panic elsewhere while it was held; the entries stay valid.
    let mut c = cache().lock().unwrap_or_else(|e| e.into_inner());
    c.clock += 1;
    let now = c.clock;
    if let Some(e) = c.entries.iter_mut().find(|e| e.key == key) {
        e.last_use = now;
        let s = e.setup.clone();
        c.hits += 1;
        return (s, false);
    }
    // Built under the lock: a build takes milliseconds, and concurrent solves of one box then
    // wait for it instead of building it twice.
    let setup = Arc::new(PeriodicSetup::new(box_length, order, tolerance));
    c.builds += 1;
    c.entries.push(CacheEntry {
        key,
        setup: setup.clone(),
        last_use: now,
    });
    evict(&mut c.entries, SETUP_CACHE_BYTES);
    (setup, true)
}

/// Drops the least recently used entries until the rest fit in `limit` bytes (the newest
/// always stays).
fn evict(entries: &mut Vec<CacheEntry>, limit: usize) {
    while entries.len() > 1 && entries.iter().map(|e| e.setup.bytes()).sum::<usize>() > limit {
        let oldest = entries
            .iter()
            .enumerate()
            .min_by_key(|(_, e)| e.last_use)
            .map(|(i, _)| i)
            .expect("non-empty");
        entries.swap_remove(oldest);
    }
}

/// The cache's contents (entries, bytes) and its counters.
pub fn setup_cache_stats() -> SetupCacheStats {
    let c = cache().lock().unwrap_or_else(|e| e.into_inner());
    SetupCacheStats {
        entries: c.entries.len(),
        bytes: c.entries.iter().map(|e| e.setup.bytes()).sum(),
        builds: c.builds,
        hits: c.hits,
    }
}

/// Empties the cache (benchmarks time the build this way).
pub fn clear_setup_cache() {
    cache()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entries
        .clear();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_setups_are_built_once_and_evicted_oldest_first() {
        let (a, built_a) = shared_setup(4.75, 2, 1e-9);
        let (b, built_b) = shared_setup(4.75, 2, 1e-9);
        assert!(built_a && !built_b && Arc::ptr_eq(&a, &b));
        let (c, built_c) = shared_setup(4.75, 3, 1e-9);
        assert!(built_c && !Arc::ptr_eq(&a, &c));
        assert!(setup_cache_stats().bytes >= a.bytes() + c.bytes());
        let entry = |s: &Arc<PeriodicSetup>, t: u64| CacheEntry {
            key: (s.box_length.to_bits(), s.order, 0),
            setup: s.clone(),
            last_use: t,
        };
        let mut entries = vec![entry(&a, 1), entry(&c, 3), entry(&b, 2)];
        evict(&mut entries, a.bytes() + c.bytes());
        assert_eq!(entries.len(), 2);
        assert!(
            entries.iter().all(|e| e.last_use != 1),
            "the oldest goes first"
        );
        evict(&mut entries, 0);
        assert_eq!(entries.len(), 1, "the newest always stays");
        assert_eq!(entries[0].last_use, 3);
    }
}
