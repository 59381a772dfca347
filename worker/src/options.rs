//! The settings of a worker process.

use std::sync::Arc;
use std::time::Duration;

use csm_shared::service::BuildInfo;

use crate::fault_hooks::FaultHooks;

/// Settings of a worker process.
#[derive(Clone, Debug)]
pub struct WorkerOptions {
    pub server: String,
    pub token: Option<String>,
    /// Batches solved at once (each by one loop); also the size of the solver's thread pool.
    pub threads: usize,
    /// Name recorded with each lease (`host:pid` by default).
    pub name: String,
    /// Host recorded in the provenance.
    pub host: String,
    /// The build sent with every lease request (this binary's; a test may pose as another).
    pub build: BuildInfo,
    /// Wait between two empty lease answers.
    pub poll: Duration,
    /// Stop once the server has had nothing to hand out for this long (`None`: never).
    pub exit_when_idle: Option<Duration>,
    /// Longest time one request to the server may take in all (connecting, sending, waiting
    /// for the answer, reading it): a server that accepts connections but never answers (a
    /// half-open link) costs a loop at most this before it retries.
    pub request_timeout: Duration,
    /// Longest wait between two retries while the server is unreachable (the back-off doubles
    /// from 200 ms up to this, each wait drawn at random in its upper half).
    pub backoff_cap: Duration,
    /// The faults injected for reliability tests (none unless built with `fault-hooks`).
    pub faults: FaultHooks,
    /// Where to record how long each granted lease request took (load tests); `None`: not
    /// recorded.
    pub lease_latencies: Option<Arc<std::sync::Mutex<Vec<Duration>>>>,
}

impl WorkerOptions {
    /// The time a connection attempt may take: the request timeout, at most 5 s.
    pub fn connect_timeout(&self) -> Duration {
        self.request_timeout.min(Duration::from_secs(5))
    }

    pub fn new(server: &str, token: Option<String>, threads: usize) -> WorkerOptions {
        let host = hostname();
        WorkerOptions {
            server: server.to_string(),
            token,
            threads: threads.max(1),
            name: format!("{host}:{}", std::process::id()),
            host,
            build: csm_provenance::this_build(),
            poll: Duration::from_millis(500),
            exit_when_idle: None,
            request_timeout: Duration::from_secs(30),
            backoff_cap: Duration::from_secs(30),
            faults: FaultHooks::from_env(),
            lease_latencies: None,
        }
    }
}

/// This machine's name (`$HOSTNAME`, `/etc/hostname`, or `localhost`).
pub fn hostname() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| {
            std::fs::read_to_string("/etc/hostname")
                .ok()
                .map(|h| h.trim().to_string())
                .filter(|h| !h.is_empty())
        })
        .unwrap_or_else(|| "localhost".to_string())
}
