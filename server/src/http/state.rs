//! The server's shared state: the store, the configuration, the counters of `/metrics` and the
//! workers heard from.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use csm_shared::service::{BuildInfo, WorkerSeen};

use crate::config::ServerConfig;
use crate::job::fleet::worker_of;
use crate::store::Store;
use crate::time::{now_ms, rfc3339};

/// Counters since start-up, for `/metrics`.
#[derive(Default)]
pub struct Metrics {
    pub batches_leased: AtomicU64,
    /// Lease requests refused for an incompatible build.
    pub leases_refused: AtomicU64,
    pub batches_expired: AtomicU64,
    pub batches_failed: AtomicU64,
    pub results_accepted: AtomicU64,
    pub results_duplicate: AtomicU64,
    pub results_rejected: AtomicU64,
    pub configurations: AtomicU64,
    pub jobs_submitted: AtomicU64,
    /// Responses with a 5xx status (the store failed, e.g. stayed busy past its timeout): load
    /// and fuzz runs require zero.
    pub server_errors: AtomicU64,
}

#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub config: Arc<ServerConfig>,
    pub metrics: Arc<Metrics>,
    workers: Arc<Mutex<HashMap<String, Heard>>>,
    fleet: Arc<Mutex<HashMap<FleetKey, FleetCounters>>>,
    pub(crate) started_ms: i64,
}

/// When a worker last called, and the batch it held then.
#[derive(Clone, Copy)]
struct Heard {
    at_ms: i64,
    batch: Option<(i64, i64)>,
}

/// A worker process and its build, as the `csm_worker_*` metrics label it.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) struct FleetKey {
    /// The worker's name (its lease loops `NAME/K` together).
    pub worker: String,
    /// Its crate version.
    pub version: String,
    /// Its commit (12 hex digits, `-dirty` when the tree differed).
    pub commit: String,
}

impl FleetKey {
    pub(crate) fn of(lease_loop: &str, build: Option<&BuildInfo>) -> FleetKey {
        FleetKey {
            worker: worker_of(lease_loop).to_string(),
            version: build.map_or_else(|| "unknown".to_string(), |b| b.version.clone()),
            commit: build.map_or_else(
                || "unknown".to_string(),
                |b| b.short_commit() + if b.dirty { "-dirty" } else { "" },
            ),
        }
    }
}

/// What one worker process of one build did since start-up.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct FleetCounters {
    pub leases: u64,
    pub batches: u64,
    pub configurations: u64,
    pub solve_seconds: f64,
    pub last_seen_ms: i64,
}

/// How far back `GET /v1/workers` looks.
pub const WORKER_WINDOW_MS: i64 = 60_000;

/// Workers not heard from for this long are forgotten (bounds the table).
const WORKER_FORGET_MS: i64 = 10 * WORKER_WINDOW_MS;

/// At most this many worker-and-build counters are kept for `/metrics`; once full, those not
/// heard from for `WORKER_FORGET_MS` make room, and a new worker beyond that is not counted.
const MAX_FLEET: usize = 4096;

impl AppState {
    pub fn new(store: Store, config: Arc<ServerConfig>) -> AppState {
        AppState {
            store,
            config,
            metrics: Arc::new(Metrics::default()),
            workers: Arc::default(),
            fleet: Arc::default(),
            started_ms: now_ms(),
        }
    }

    /// Records a lease request of a compatible worker: it is idle (`None`) or was leased
    /// `(batch, job)`.
    pub(crate) fn heard_from(
        &self,
        worker: &str,
        build: Option<&BuildInfo>,
        batch: Option<(i64, i64)>,
    ) {
        let now = now_ms();
        self.count(&FleetKey::of(worker, build), now, |c| {
            c.leases += u64::from(batch.is_some())
        });
        let mut w = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        w.retain(|_, h| now - h.at_ms < WORKER_FORGET_MS);
        w.insert(worker.to_string(), Heard { at_ms: now, batch });
    }

    /// Records a call about a leased batch by whichever worker holds it; `done`: the batch
    /// leaves that worker (result, failure, release).
    pub(crate) fn heard_about(&self, batch_id: i64, done: bool) {
        let now = now_ms();
        let mut w = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(h) = w
            .values_mut()
            .find(|h| h.batch.is_some_and(|(b, _)| b == batch_id))
        {
            h.at_ms = now;
            if done {
                h.batch = None;
            }
        }
    }

    /// A merged batch of `by`'s: its configurations and solver seconds.
    pub(crate) fn merged_by(&self, by: &FleetKey, configurations: u64, solve_seconds: f64) {
        self.count(by, now_ms(), |c| {
            c.batches += 1;
            c.configurations += configurations;
            c.solve_seconds += solve_seconds;
        });
    }

    fn count(&self, key: &FleetKey, now: i64, f: impl FnOnce(&mut FleetCounters)) {
        let mut fleet = self.fleet.lock().unwrap_or_else(|p| p.into_inner());
        if fleet.len() >= MAX_FLEET && !fleet.contains_key(key) {
            fleet.retain(|_, c| now - c.last_seen_ms < WORKER_FORGET_MS);
        }
        if fleet.len() >= MAX_FLEET && !fleet.contains_key(key) {
            return;
        }
        let c = fleet.entry(key.clone()).or_default();
        c.last_seen_ms = now;
        f(c);
    }

    /// Every worker's counters since start-up, sorted by worker and build.
    pub(crate) fn fleet_counters(&self) -> Vec<(FleetKey, FleetCounters)> {
        let fleet = self.fleet.lock().unwrap_or_else(|p| p.into_inner());
        let mut all: Vec<(FleetKey, FleetCounters)> =
            fleet.iter().map(|(k, c)| (k.clone(), *c)).collect();
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }

    /// The workers heard from in the last `WORKER_WINDOW_MS`, most recent first.
    pub(crate) fn workers_seen(&self) -> Vec<WorkerSeen> {
        let now = now_ms();
        let w = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        let mut seen: Vec<(&String, &Heard)> = w
            .iter()
            .filter(|(_, h)| now - h.at_ms < WORKER_WINDOW_MS)
            .collect();
        seen.sort_by_key(|(name, h)| (std::cmp::Reverse(h.at_ms), (*name).clone()));
        seen.into_iter()
            .map(|(name, h)| WorkerSeen {
                worker: name.clone(),
                last_seen: rfc3339(h.at_ms),
                seconds_ago: (now - h.at_ms).max(0) as f64 / 1000.0,
                batch_id: h.batch.map(|(b, _)| b),
                job_id: h.batch.map(|(_, j)| j),
            })
            .collect()
    }

    pub(crate) fn lease_ms(&self) -> i64 {
        self.config.lease.as_millis() as i64
    }

    /// Re-queues expired leases (called by the upkeep loop).
    pub async fn upkeep(&self) {
        match self.store.requeue_expired(now_ms()).await {
            Ok(up) => {
                if up.requeued + up.failed > 0 {
                    tracing::warn!(requeued = up.requeued, failed = up.failed, "expired leases");
                }
                self.metrics
                    .batches_expired
                    .fetch_add(up.requeued + up.failed, Ordering::Relaxed);
                self.metrics
                    .batches_failed
                    .fetch_add(up.failed, Ordering::Relaxed);
            }
            Err(e) => tracing::error!(error = %e, "upkeep failed"),
        }
    }
}
