//! The queue protocol of a worker: the lease loop (with a jittered, capped back-off while the
//! server is unreachable), the heartbeat thread that keeps a lease while its batch runs, and
//! the end of each batch: its result posted, or the batch released (stopping) or failed (a
//! solve error or a caught panic), each retried across a server restart or a cut link. Every
//! request is bounded by `WorkerOptions::request_timeout`, so a half-open link (a server that
//! accepts but never answers) stalls a loop, or the end of a batch waiting for its heartbeat
//! thread, for at most that. What a batch computes is `csm_compute::LevelJob`'s.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use csm_client::{Client, ClientError};
use csm_compute::{LevelJob, SolveFailure, pair_cache};
use csm_shared::service::{
    BatchPhase, ConfigObservables, ErrorCode, Lease, LeaseRequest, Partial, ResultPost,
};

use crate::backoff::{Backoff, Link};
use crate::nap::nap;
use crate::options::WorkerOptions;

/// The server as a worker's loops see it: the client (with the request timeout) and whether
/// it answers (one log line per outage).
struct Server {
    client: Client,
    link: Link,
    backoff_cap: Duration,
}

impl Server {
    /// Records how a request ended: reachable unless it could not reach the server.
    fn heard<T>(&self, what: &str, r: &Result<T, ClientError>) {
        match r {
            Err(e) if e.is_transport() => self.link.unreachable(what, e),
            _ => self.link.reachable(),
        }
    }
}

/// Why a batch failed: a configuration could not be computed, or its solve panicked.
#[derive(Debug, thiserror::Error)]
enum BatchFailure {
    #[error(transparent)]
    Solve(#[from] SolveFailure),
    /// A panic in the solver, caught so that the batch is reported failed at once (not found
    /// at lease expiry) and the worker goes on with other batches.
    #[error("configuration {index}: the solver panicked: {message}")]
    Panic { index: u64, message: String },
}

/// The message of a caught panic (its payload is a `&str` or a `String` for `panic!`).
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".to_string())
}

/// What a worker did.
#[derive(Debug, Default)]
pub struct WorkerReport {
    pub batches: u64,
    pub configurations: u64,
    pub released: u64,
    pub lost: u64,
    pub failed: u64,
}

#[derive(Default)]
struct Counters {
    batches: AtomicU64,
    configurations: AtomicU64,
    released: AtomicU64,
    lost: AtomicU64,
    failed: AtomicU64,
}

#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// A missing or wrong worker token.
    #[error("the server refuses this worker: {0}")]
    Refused(ClientError),
    /// The server computes other numbers, or speaks another protocol: retrying cannot help.
    #[error("the server at {server} refuses this worker's build: {message}")]
    Incompatible { server: String, message: String },
    /// The server does not understand the lease request at all (a server older than this
    /// worker's protocol answers 400 to its fields).
    #[error(
        "the server at {server} does not understand this worker's lease request ({error}); it is probably older than this worker (worker build {build})"
    )]
    NotUnderstood {
        server: String,
        error: ClientError,
        build: String,
    },
}

/// The end of the lease loop for an answer that retrying cannot change; `Err(e)` gives back
/// an error worth retrying (the server unreachable, or failing for now).
fn refusal(options: &WorkerOptions, e: ClientError) -> Result<WorkerError, ClientError> {
    if let ClientError::Api { status: 409, body } = &e
        && body.code == ErrorCode::IncompatibleWorker
    {
        return Ok(WorkerError::Incompatible {
            server: options.server.clone(),
            message: body.message.clone(),
        });
    }
    match e.status() {
        Some(401) | Some(403) => Ok(WorkerError::Refused(e)),
        Some(400) | Some(404) | Some(405) | Some(409) | Some(422) => {
            Ok(WorkerError::NotUnderstood {
                server: options.server.clone(),
                error: e,
                build: options.build.describe(),
            })
        }
        _ => Err(e),
    }
}

/// Runs `options.threads` batch loops until `stop` rises (or the server stays idle for
/// `exit_when_idle`).
pub fn run(options: &WorkerOptions, stop: Arc<AtomicBool>) -> Result<WorkerReport, WorkerError> {
    let counters = Counters::default();
    let server = Server {
        client: Client::with_timeouts(
            &options.server,
            options.token.clone(),
            options.request_timeout,
            options.connect_timeout(),
        ),
        link: Link::new(&options.server, options.backoff_cap),
        backoff_cap: options.backoff_cap,
    };
    let result: Result<(), WorkerError> = std::thread::scope(|scope| {
        let (server, stop, counters) = (&server, &stop, &counters);
        let handles: Vec<_> = (0..options.threads)
            .map(|t| scope.spawn(move || worker_loop(t, options, server, stop, counters)))
            .collect();
        let mut out = Ok(());
        for h in handles {
            if let Ok(Err(e)) = h.join() {
                stop.store(true, Ordering::Relaxed);
                out = Err(e);
            }
        }
        out
    });
    result?;
    Ok(WorkerReport {
        batches: counters.batches.load(Ordering::Relaxed),
        configurations: counters.configurations.load(Ordering::Relaxed),
        released: counters.released.load(Ordering::Relaxed),
        lost: counters.lost.load(Ordering::Relaxed),
        failed: counters.failed.load(Ordering::Relaxed),
    })
}

fn worker_loop(
    thread: usize,
    options: &WorkerOptions,
    server: &Server,
    stop: &AtomicBool,
    counters: &Counters,
) -> Result<(), WorkerError> {
    let request = LeaseRequest {
        worker: format!("{}/{thread}", options.name),
        host: Some(options.host.clone()),
        build: Some(options.build.clone()),
    };
    let mut idle_since = Instant::now();
    let mut backoff = Backoff::new(Duration::from_millis(200), server.backoff_cap);
    while !stop.load(Ordering::Relaxed) {
        let asked = Instant::now();
        let answer = server.client.lease(&request);
        server.heard("lease", &answer);
        if answer.is_ok() {
            backoff.reset();
        }
        match answer {
            Ok(Some(lease)) => {
                if let Some(latencies) = &options.lease_latencies {
                    latencies
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .push(asked.elapsed());
                }
                run_batch(&lease, options, server, stop, counters);
                idle_since = Instant::now();
            }
            Ok(None) => {
                if options
                    .exit_when_idle
                    .is_some_and(|d| idle_since.elapsed() >= d)
                {
                    break;
                }
                nap(options.poll, stop);
            }
            Err(e) => {
                let e = match refusal(options, e) {
                    Ok(refused) => return Err(refused),
                    Err(e) => e,
                };
                if !e.is_transport() {
                    tracing::warn!(error = %e, "lease failed; retrying");
                }
                nap(backoff.next_delay(), stop);
            }
        }
    }
    Ok(())
}

/// Keeps the lease alive until told to stop; raises `lost` when the server says it is gone.
/// A heartbeat in flight when the batch ends delays the end by at most the request timeout.
fn heartbeat_loop(server: &Server, lease: &Lease, done: mpsc::Receiver<()>, lost: &AtomicBool) {
    let every = Duration::from_secs_f64((lease.lease_seconds as f64 / 4.0).clamp(0.2, 15.0));
    loop {
        match done.recv_timeout(every) {
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            _ => return,
        }
        let beat = server.client.heartbeat(lease.batch_id, &lease.token, None);
        server.heard("heartbeat", &beat);
        match beat {
            Ok(_) => {}
            Err(e) if matches!(e.status(), Some(404) | Some(409)) => {
                tracing::warn!(error = %e, "lease lost");
                lost.store(true, Ordering::Relaxed);
                return;
            }
            // An outage is logged once, by `heard`.
            Err(e) if e.is_transport() => {}
            Err(e) => tracing::warn!(error = %e, "heartbeat failed; retrying"),
        }
    }
}

/// Retries `f` (the request `what`) while the server is unreachable (a restart, a cut link),
/// with the jittered back-off from 100 ms up to the cap, for at most `patience`.
fn with_retries<T>(
    server: &Server,
    what: &str,
    patience: Duration,
    mut f: impl FnMut() -> Result<T, ClientError>,
) -> Result<T, ClientError> {
    let end = Instant::now() + patience;
    let mut backoff = Backoff::new(Duration::from_millis(100), server.backoff_cap);
    loop {
        let r = f();
        server.heard(what, &r);
        let now = Instant::now();
        match r {
            Err(e) if e.is_transport() && now < end => {
                std::thread::sleep(backoff.next_delay().min(end - now));
            }
            other => return other,
        }
    }
}

fn run_batch(
    lease: &Lease,
    options: &WorkerOptions,
    server: &Server,
    stop: &AtomicBool,
    counters: &Counters,
) {
    let span = tracing::info_span!(
        "batch",
        batch_id = lease.batch_id,
        job_id = lease.job_id,
        n = lease.level.n,
        order = lease.level.order,
        first = lease.first_index,
        count = lease.count
    );
    let _entered = span.enter();
    tracing::info!(attempt = lease.attempt, "batch leased");
    let lost = AtomicBool::new(false);
    let (done_tx, done_rx) = mpsc::channel();
    std::thread::scope(|scope| {
        let hb = scope.spawn(|| heartbeat_loop(server, lease, done_rx, &lost));
        let outcome = solve_batch(lease, options, &server.client, stop, &lost);
        let _ = done_tx.send(());
        let _ = hb.join();
        if lost.load(Ordering::Relaxed) {
            counters.lost.fetch_add(1, Ordering::Relaxed);
            tracing::warn!("batch abandoned: the lease was lost");
            return;
        }
        finish_batch(lease, options, server, counters, outcome);
    });
}

/// Solves the batch's configurations in order: `Ok(None)` when `stop` rose or the lease was
/// lost before the last one (the batch is then released or abandoned, not posted).
fn solve_batch(
    lease: &Lease,
    options: &WorkerOptions,
    client: &Client,
    stop: &AtomicBool,
    lost: &AtomicBool,
) -> Result<Option<Vec<ConfigObservables>>, BatchFailure> {
    let level = LevelJob::of(lease);
    let particle = level.particle()?;
    if level.level.two_body && !pair_cache::in_memory(&particle.coefficients) {
        // Tell the server (so job progress shows it) before the tables are fetched or built.
        let _ = client.heartbeat(lease.batch_id, &lease.token, Some(BatchPhase::Preparing));
        level.prepare()?;
        let _ = client.heartbeat(lease.batch_id, &lease.token, Some(BatchPhase::Solving));
    }
    let faults = &options.faults;
    let mut configs = Vec::with_capacity(lease.count as usize);
    for index in lease.first_index..lease.first_index + lease.count as u64 {
        faults.before_configuration(stop);
        if stop.load(Ordering::Relaxed) || lost.load(Ordering::Relaxed) {
            return Ok(None);
        }
        faults.before_solve(lease.seed, index);
        let solved = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            faults.in_solve(lease.seed, index);
            let reference = lease
                .reference
                .as_ref()
                .and_then(|r| r.get((index - lease.first_index) as usize));
            level.solve_configuration(index, reference)
        }))
        .map_err(|payload| BatchFailure::Panic {
            index,
            message: panic_message(payload.as_ref()),
        })?;
        configs.push(solved?);
    }
    Ok(Some(configs))
}

/// Ends a batch whose lease is still held: posts its result, releases it (stopping) or reports
/// its failure, retrying while the server is unreachable.
fn finish_batch(
    lease: &Lease,
    options: &WorkerOptions,
    server: &Server,
    counters: &Counters,
    outcome: Result<Option<Vec<ConfigObservables>>, BatchFailure>,
) {
    let patience = Duration::from_secs(lease.lease_seconds.max(1) * 2);
    match outcome {
        Ok(Some(configs)) => {
            let post = ResultPost {
                token: lease.token.clone(),
                host: options.host.clone(),
                partial: Partial::of(&configs),
                configs,
            };
            match with_retries(server, "result post", patience, || {
                server.client.post_result(lease.batch_id, &post)
            }) {
                Ok(ack) => {
                    counters.batches.fetch_add(1, Ordering::Relaxed);
                    counters
                        .configurations
                        .fetch_add(post.configs.len() as u64, Ordering::Relaxed);
                    tracing::info!(
                        duplicate = ack.duplicate,
                        job_status = ack.job_status.as_str(),
                        "result posted"
                    );
                }
                Err(e) => {
                    counters.lost.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(error = %e, "result refused");
                }
            }
        }
        Ok(None) => {
            counters.released.fetch_add(1, Ordering::Relaxed);
            match with_retries(server, "release", Duration::from_secs(5), || {
                server.client.release(lease.batch_id, &lease.token)
            }) {
                Ok(_) => tracing::info!("batch released (stopping)"),
                Err(e) => tracing::warn!(error = %e, "release failed; the lease will expire"),
            }
        }
        Err(failure) => {
            counters.failed.fetch_add(1, Ordering::Relaxed);
            tracing::error!(error = %failure, "batch failed");
            if let Err(e) = with_retries(server, "failure report", patience, || {
                server
                    .client
                    .fail(lease.batch_id, &lease.token, &failure.to_string())
            }) {
                tracing::warn!(error = %e, "failure report refused");
            }
        }
    }
}

/// Sets `stop` on SIGTERM and SIGINT (a second signal of either kind exits at once).
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop))?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }
    Ok(stop)
}
