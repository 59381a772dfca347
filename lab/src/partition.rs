//! `csm-lab partition`: network faults between workers and the server. The real server runs
//! in this process on loopback (a fresh temporary store per run) with short leases; each of
//! `--workers` in-process workers (the real `csm_worker` loop, its own stop flag, a short
//! request timeout and back-off cap) reaches it through its own fault proxy
//! ([`crate::proxy`]), so that one worker's link can be broken alone. One small job is run
//! fault-free, then once per scenario on a fresh store:
//!
//! 1. `cut-expire`: one worker's link is cut while it holds a lease and healed only once the
//!    lease has expired and the batch was leased again: its late result must be refused as
//!    stale (409) and the batch computed by another;
//! 2. `cut-heal`: the same cut, healed well before the lease expires: the batch is not leased
//!    again and its result is merged once;
//! 3. `delay`: every answer of the server to every worker is held longer than the heartbeat
//!    interval (a quarter of the lease): no lease may be lost to latency alone;
//! 4. `server-down`: every link cut (the server unreachable) for longer than the back-off cap
//!    and the lease, then healed: each worker logs the outage once (not once per retry) and
//!    its return once;
//! 5. `half-open`: one worker's link accepts connections but never answers for longer than
//!    twice the request timeout and the lease, then heals: the worker's requests must time out
//!    (not hang) and the job end;
//! 6. `drain`: SIGTERM-style draining on a slow link: while one worker holds a lease its link
//!    is delayed (longer than the heartbeat interval, shorter than the lease) and its stop flag
//!    raised (what SIGTERM does in `csm work`): it must finish the configuration in progress,
//!    release the batch through the delayed link (released once, no failure counted on the
//!    batch) and return within a bound, while the other worker finishes the job.
//!
//! Each scenario must end with the job succeeded, every batch done, every configuration
//! stored exactly once and every value, mean and standard error equal to the fault-free run's
//! to 1e-12 relative ([`crate::runs::compare`]), every worker stopped within a bound once
//! told to, and every wait bounded (`--timeout` per run). Reported per scenario: wall time and
//! its ratio to the fault-free run, batches leased more than once, extra leases, stale posts
//! refused, the outage log lines and the requests that timed out on a half-open link.
//!
//! Every scenario's bookkeeping is checked against the server's own record of every lease
//! (`result.provenance.workers` of the finished job and the `leases` of each batch): the
//! workers' merged batches and configurations add up to the job's, their retries to the extra
//! leases counted from the batches' attempts, their stale posts to the refusals the server's
//! counter saw, their expiries to the failures counted on the batches, their releases to the
//! ones the workers report; and every batch has exactly one merged lease. Any violation is
//! listed and makes the command fail.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use csm_client::Client;
use csm_shared::service::{BatchView, ConfigObservables, JobRequest, JobView, WorkerContribution};
use csm_worker::{WorkerError, WorkerOptions, WorkerReport};
use serde::Serialize;

use crate::proxy::{Mode, Proxy};
use crate::runs::{batches, compare, metric, one_level_job, wait_terminal};
use csm_shared::args as parse;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// One link cut mid-lease, healed after the lease expired and the batch was re-leased.
    CutExpire,
    /// One link cut mid-lease, healed before the lease expires.
    CutHeal,
    /// Every answer delayed longer than the heartbeat interval.
    Delay,
    /// Every link cut for longer than the back-off cap and the lease.
    ServerDown,
    /// One link accepting but never answering for a while.
    HalfOpen,
    /// One worker told to stop (SIGTERM) mid-batch while its link is delayed.
    Drain,
}

impl Scenario {
    const ALL: [Scenario; 6] = [
        Scenario::CutExpire,
        Scenario::CutHeal,
        Scenario::Delay,
        Scenario::ServerDown,
        Scenario::HalfOpen,
        Scenario::Drain,
    ];

    fn name(self) -> &'static str {
        match self {
            Scenario::CutExpire => "cut-expire",
            Scenario::CutHeal => "cut-heal",
            Scenario::Delay => "delay",
            Scenario::ServerDown => "server-down",
            Scenario::HalfOpen => "half-open",
            Scenario::Drain => "drain",
        }
    }
}

#[derive(Args, Debug)]
pub struct PartitionArgs {
    /// In-process workers (one batch loop each), each behind its own proxy.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(2..=16))]
    workers: u32,
    /// Configurations of the job.
    #[arg(long, default_value_t = 24, value_parser = clap::value_parser!(u32).range(4..=100_000))]
    configs: u32,
    /// Particles per configuration (enough that a batch takes a while: a fault must find
    /// batches in flight).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(2..=256))]
    n: u32,
    /// Multipole order (2 or more, so that eta is compared too).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(2..=4))]
    order: u32,
    /// Configurations per batch.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
    batch_size: u32,
    /// Volume fraction.
    #[arg(long, default_value_t = 0.2, value_parser = parse::positive)]
    phi: f64,
    /// Seed of the job's configuration streams.
    #[arg(long, default_value_t = 5)]
    seed: u64,
    /// Lease length of the server, seconds.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=60))]
    lease_seconds: u64,
    /// Request timeout of the workers, milliseconds.
    #[arg(long, default_value_t = 1500, value_parser = clap::value_parser!(u64).range(100..=60_000))]
    request_timeout_ms: u64,
    /// Back-off cap of the workers, milliseconds.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(100..=60_000))]
    backoff_cap_ms: u64,
    /// The scenarios to run, comma-separated (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    scenarios: Vec<Scenario>,
    /// Give up (and fail) a run after this many seconds.
    #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u64).range(5..=3600))]
    timeout: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

impl PartitionArgs {
    fn lease(&self) -> Duration {
        Duration::from_secs(self.lease_seconds)
    }

    fn request_timeout(&self) -> Duration {
        Duration::from_millis(self.request_timeout_ms)
    }

    fn backoff_cap(&self) -> Duration {
        Duration::from_millis(self.backoff_cap_ms)
    }

    /// How long a stopped worker may take to return: a request in flight, the wait before the
    /// next retry, a release retried, and room.
    fn stop_bound(&self) -> Duration {
        self.request_timeout() * 2 + self.backoff_cap() + Duration::from_secs(5)
    }
}

#[derive(Serialize, Debug, Default)]
pub struct ScenarioReport {
    pub scenario: String,
    /// Submission to the job's end.
    pub seconds: f64,
    /// `seconds` over the fault-free run's.
    pub slowdown: f64,
    pub batches: usize,
    /// Batches leased more than once.
    pub retried_batches: usize,
    /// Leases beyond the first of each batch (sum of attempts - 1).
    pub extra_leases: u64,
    /// Expiries and failures the store counted.
    pub expiries: u64,
    /// Result posts the server refused (`csm_results_rejected_total`: stale leases).
    pub stale_posts_refused: u64,
    /// Repeats of an accepted post (an answer lost on a cut link), acknowledged, not merged.
    pub duplicate_posts: u64,
    /// The workers' "server unreachable" warnings and "reachable again" lines.
    pub unreachable_warnings: u64,
    pub reachable_again: u64,
    /// Requests the workers gave up on (timed out) while their link was half-open.
    pub half_open_timeouts: u64,
    /// Leases whose answer a cut lost before the worker got it (granted, never held: they
    /// expire and are leased again); the fault then waits for the worker's next lease.
    pub lost_lease_answers: u64,
    /// The batch the fault hit (the scenarios that fault one lease).
    pub faulted_batch: Option<i64>,
    /// From the heal until every faulted link carried an answer again (its worker came back).
    pub recovery_seconds: Option<f64>,
    /// Longest time a worker took to return once told to stop.
    pub worker_stop_seconds: f64,
    /// Batches the workers reported lost (a refused late post, a lost lease) and released.
    pub worker_lost: u64,
    /// Batches the workers report they released (stopping mid-batch).
    pub released: u64,
    /// `cut-expire`: the job's status just before the late post's refusal was seen (a
    /// `succeeded` job's stored provenance was written before it).
    pub job_status_at_stale_post: Option<String>,
    /// `drain`: from the stop flag to the drained worker's release request (the configuration
    /// in progress finished first).
    pub drain_release_seconds: Option<f64>,
    /// `drain`: from the stop flag until the drained worker returned (its release answered
    /// through the delayed link).
    pub drain_stop_seconds: Option<f64>,
    /// The server's record (`result.provenance.workers`, all workers together): merged
    /// batches and configurations, leases not merged, and those by how they ended, and result
    /// posts refused as stale.
    pub fleet_batches: u64,
    pub fleet_configurations: u64,
    pub fleet_retries: u64,
    pub fleet_released: u64,
    pub fleet_failed: u64,
    pub fleet_expired: u64,
    pub fleet_canceled: u64,
    pub fleet_stale_posts: u64,
    pub max_relative_difference: f64,
    pub passed: bool,
    pub violations: Vec<String>,
}

#[derive(Serialize, Debug, Default)]
pub struct PartitionReport {
    pub workers: u32,
    pub configs: u32,
    pub batches: usize,
    pub lease_seconds: u64,
    pub request_timeout_seconds: f64,
    pub backoff_cap_seconds: f64,
    pub reference_seconds: f64,
    pub scenarios: Vec<ScenarioReport>,
    pub max_relative_difference: f64,
    pub total_seconds: f64,
    /// Every scenario's violations, each prefixed with its scenario.
    pub violations: Vec<String>,
}

/// Counts the workers' outage lines (target `csm_worker::link`: warn when the server becomes
/// unreachable, info when it answers again).
struct LinkLines;

static UNREACHABLE: AtomicU64 = AtomicU64::new(0);
static REACHABLE: AtomicU64 = AtomicU64::new(0);

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for LinkLines {
    fn on_event(
        &self,
        event: &tracing::Event<'_>,
        _ctx: tracing_subscriber::layer::Context<'_, S>,
    ) {
        if event.metadata().target() == "csm_worker::link" {
            match *event.metadata().level() {
                tracing::Level::WARN => UNREACHABLE.fetch_add(1, Ordering::Relaxed),
                tracing::Level::INFO => REACHABLE.fetch_add(1, Ordering::Relaxed),
                _ => 0,
            };
        }
    }
}

fn init_tracing() {
    use tracing_subscriber::prelude::*;
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        let filter =
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into());
        let _ = tracing_subscriber::registry()
            .with(
                tracing_subscriber::fmt::layer()
                    .with_writer(std::io::stderr)
                    .with_filter(filter),
            )
            .with(LinkLines.with_filter(tracing_subscriber::filter::LevelFilter::INFO))
            .try_init();
    });
}

pub fn run(args: PartitionArgs) -> Result<()> {
    init_tracing();
    let report = partition(&args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    crate::runs::no_problems("the partition run", &report.violations)?;
    if !args.json {
        println!(
            "  every configuration merged exactly once; results identical to the fault-free run"
        );
    }
    Ok(())
}

fn print_report(r: &PartitionReport) {
    println!(
        "partition: {} configurations in {} batches, {} workers each behind its own proxy; lease {} s, request timeout {:.1} s, back-off cap {:.1} s",
        r.configs,
        r.batches,
        r.workers,
        r.lease_seconds,
        r.request_timeout_seconds,
        r.backoff_cap_seconds
    );
    println!("  fault-free run {:.2} s", r.reference_seconds);
    for s in &r.scenarios {
        println!(
            "  {:<11} {:>6.2} s ({:>4.1}x)  retried batches {}, extra leases {}, stale posts refused {}, duplicates {}, outage lines {}/{}, half-open timeouts {}, back after {}, stop {:.2} s: {}",
            s.scenario,
            s.seconds,
            s.slowdown,
            s.retried_batches,
            s.extra_leases,
            s.stale_posts_refused,
            s.duplicate_posts,
            s.unreachable_warnings,
            s.reachable_again,
            s.half_open_timeouts,
            s.recovery_seconds
                .map_or_else(|| "-".to_string(), |t| format!("{t:.2} s")),
            s.worker_stop_seconds,
            if s.passed { "ok" } else { "FAILED" }
        );
        println!(
            "  {:<11} released {}{}; server's record: retries {} (released {}, expired {}, failed {}), stale posts {}, {} batches / {} configurations merged",
            "",
            s.released,
            match (s.drain_release_seconds, s.drain_stop_seconds) {
                (Some(r), Some(t)) =>
                    format!(" (release sent {r:.2} s after the stop flag, worker back {t:.2} s)"),
                _ => String::new(),
            },
            s.fleet_retries,
            s.fleet_released,
            s.fleet_expired,
            s.fleet_failed,
            s.fleet_stale_posts,
            s.fleet_batches,
            s.fleet_configurations
        );
    }
    println!(
        "  largest relative difference to the fault-free run: {:.3e}; {:.1} s in all",
        r.max_relative_difference, r.total_seconds
    );
}

fn partition(args: &PartitionArgs) -> Result<PartitionReport> {
    let started = Instant::now();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let request = one_level_job(
        args.n,
        args.order,
        args.configs,
        args.phi,
        args.seed,
        args.batch_size,
    );
    let mut report = PartitionReport {
        workers: args.workers,
        configs: args.configs,
        lease_seconds: args.lease_seconds,
        request_timeout_seconds: args.request_timeout().as_secs_f64(),
        backoff_cap_seconds: args.backoff_cap().as_secs_f64(),
        ..PartitionReport::default()
    };

    // The fault-free run.
    let run = Run::start(args, &rt, &request)?;
    let reference = run.wait_done()?;
    let reference_seconds = run.started.elapsed().as_secs_f64();
    let reference = run.finish(reference)?;
    if !reference.violations.is_empty() {
        bail!(
            "the fault-free run failed: {}",
            reference.violations.join("; ")
        );
    }
    report.reference_seconds = reference_seconds;
    report.batches = reference.batches.len();

    let scenarios = if args.scenarios.is_empty() {
        Scenario::ALL.to_vec()
    } else {
        args.scenarios.clone()
    };
    for scenario in scenarios {
        let s = run_scenario(args, &rt, &request, scenario, &reference, reference_seconds)?;
        report.max_relative_difference = report
            .max_relative_difference
            .max(s.max_relative_difference);
        report
            .violations
            .extend(s.violations.iter().map(|v| format!("{}: {v}", s.scenario)));
        report.scenarios.push(s);
    }
    report.total_seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

type WorkerThread = JoinHandle<Result<WorkerReport, WorkerError>>;

/// A job running on a fresh in-process server, its workers each behind its own proxy.
struct Run<'rt> {
    args: &'rt PartitionArgs,
    rt: &'rt tokio::runtime::Runtime,
    server: Option<csm_server::Running>,
    _dir: tempfile::TempDir,
    /// Straight to the server, past the proxies.
    direct: Client,
    proxies: Vec<Proxy>,
    stops: Vec<Arc<AtomicBool>>,
    workers: Vec<WorkerThread>,
    id: i64,
    started: Instant,
    deadline: Instant,
}

/// What a run ended with.
struct Ended {
    job: JobView,
    rows: Vec<ConfigObservables>,
    batches: Vec<BatchView>,
    rejected: u64,
    duplicate: u64,
    worker_lost: u64,
    /// Batches the workers report they released.
    released: u64,
    stop_seconds: f64,
    violations: Vec<String>,
}

impl<'rt> Run<'rt> {
    /// Starts the server, the proxies and the workers (all links passing), then submits the
    /// job.
    fn start(
        args: &'rt PartitionArgs,
        rt: &'rt tokio::runtime::Runtime,
        request: &JobRequest,
    ) -> Result<Run<'rt>> {
        let mut run = Run::idle(args, rt)?;
        run.submit(request)?;
        Ok(run)
    }

    /// The server, proxies and workers, no job yet.
    fn idle(args: &'rt PartitionArgs, rt: &'rt tokio::runtime::Runtime) -> Result<Run<'rt>> {
        let dir = tempfile::tempdir().context("creating a temporary folder for the store")?;
        let mut config = csm_server::ServerConfig::new(
            "127.0.0.1:0".parse().expect("literal address"),
            dir.path().join("partition.sqlite"),
        );
        config.lease = args.lease();
        config.upkeep_interval = Duration::from_millis(200);
        let server = rt
            .block_on(csm_server::start(config))
            .context("starting the server")?;
        let direct = Client::new(&format!("http://{}", server.addr), None);
        let proxies = (0..args.workers)
            .map(|_| Proxy::start(server.addr).context("starting a proxy"))
            .collect::<Result<Vec<_>>>()?;
        let mut run = Run {
            args,
            rt,
            server: Some(server),
            _dir: dir,
            direct,
            proxies,
            stops: Vec::new(),
            workers: Vec::new(),
            id: 0,
            started: Instant::now(),
            deadline: Instant::now() + Duration::from_secs(args.timeout),
        };
        for (i, proxy) in run.proxies.iter().enumerate() {
            let mut options = WorkerOptions::new(&proxy.url(), None, 1);
            options.name = format!("w{i}");
            options.poll = Duration::from_millis(50);
            options.request_timeout = args.request_timeout();
            options.backoff_cap = args.backoff_cap();
            let stop = Arc::new(AtomicBool::new(false));
            let flag = Arc::clone(&stop);
            let handle = std::thread::Builder::new()
                .name(format!("worker-{i}"))
                .spawn(move || csm_worker::run(&options, flag))
                .context("starting a worker thread")?;
            run.stops.push(stop);
            run.workers.push(handle);
        }
        Ok(run)
    }

    fn submit(&mut self, request: &JobRequest) -> Result<()> {
        self.started = Instant::now();
        self.deadline = self.started + Duration::from_secs(self.args.timeout);
        self.id = self
            .direct
            .submit(request)
            .context("submitting the job")?
            .id;
        Ok(())
    }

    fn batches(&self) -> Result<Vec<BatchView>> {
        batches(&self.direct, self.id)
    }

    fn left(&self) -> Duration {
        self.deadline.saturating_duration_since(Instant::now())
    }

    /// Polls (every 5 ms, until the run's deadline) until `done` holds of the batches.
    fn wait_batches(
        &self,
        what: &str,
        mut done: impl FnMut(&[BatchView]) -> bool,
    ) -> Result<Vec<BatchView>> {
        loop {
            let list = self.batches()?;
            if done(&list) {
                return Ok(list);
            }
            if Instant::now() >= self.deadline {
                bail!("timed out waiting until {what}");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits until worker `w` holds a lease, breaks its link with `mode`, and returns the
    /// batch it holds. Checked twice once the fault took hold: the worker tries a request of
    /// that batch (its result or a heartbeat, seen by the proxy), so the lease's answer did
    /// reach it; and the server still has the batch leased to it, so its result did not get
    /// through just before. Otherwise (counted in `lost_answers` when the worker asks for a
    /// lease again: the answer of the one granted was lost) heals and tries the next lease.
    fn fault_a_lease(&self, w: usize, mode: Mode, lost_answers: &mut u64) -> Result<BatchView> {
        let prefix = format!("w{w}/");
        let held = |b: &BatchView| {
            b.status == "leased" && b.worker.as_deref().is_some_and(|n| n.starts_with(&prefix))
        };
        let proxy = &self.proxies[w];
        let bound = self.args.request_timeout() + self.args.backoff_cap() + Duration::from_secs(1);
        for _ in 0..20 {
            let list = self.wait_batches(&format!("worker {w} holds a lease"), |l| {
                l.iter().any(held) || l.iter().all(|b| b.status == "done")
            })?;
            let Some(batch) = list.into_iter().find(|b| held(b)) else {
                bail!("the job ended before worker {w} held a lease that could be faulted");
            };
            // Room for the lease's answer to reach the worker (its batch takes longer).
            std::thread::sleep(Duration::from_millis(10));
            let mark = proxy.request_count();
            proxy.set_mode(mode);
            let own = format!("/v1/batches/{}/", batch.id);
            let since = Instant::now();
            let holds = loop {
                let tried = proxy.requests_after(mark);
                if tried.iter().any(|r| r.contains(&own)) {
                    break true;
                }
                if tried.iter().any(|r| r.contains("/v1/batches/lease")) {
                    *lost_answers += 1;
                    break false;
                }
                if since.elapsed() > bound || Instant::now() >= self.deadline {
                    break false;
                }
                std::thread::sleep(Duration::from_millis(5));
            };
            if holds
                && self
                    .batches()?
                    .iter()
                    .any(|b| b.id == batch.id && held(b) && b.attempts == batch.attempts)
            {
                return Ok(batch);
            }
            proxy.set_mode(Mode::Pass);
        }
        bail!("worker {w} never held a lease long enough to fault it")
    }

    /// Sleeps `d`, or until the deadline.
    fn hold(&self, d: Duration) {
        std::thread::sleep(d.min(self.left()));
    }

    fn heal_all(&self) {
        for p in &self.proxies {
            p.set_mode(Mode::Pass);
        }
    }

    /// Heals the links `which` and waits until each has carried an answer of the server again
    /// (its worker came back), for at most a request timeout, a back-off cap and a second;
    /// the seconds that took, or `None` when a worker did not come back in time.
    fn heal_and_wait(&self, which: &[usize]) -> Option<f64> {
        let before: Vec<u64> = which
            .iter()
            .map(|&w| self.proxies[w].stats().bytes_to_client)
            .collect();
        for &w in which {
            self.proxies[w].set_mode(Mode::Pass);
        }
        let healed = Instant::now();
        let bound = self.args.request_timeout() + self.args.backoff_cap() + Duration::from_secs(1);
        loop {
            let back = which
                .iter()
                .zip(&before)
                .all(|(&w, &b)| self.proxies[w].stats().bytes_to_client > b);
            if back {
                return Some(healed.elapsed().as_secs_f64());
            }
            if healed.elapsed() > bound || Instant::now() >= self.deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Result posts the server refused so far.
    fn rejected(&self) -> u64 {
        self.direct
            .raw("GET", "/metrics", None)
            .ok()
            .and_then(|(_, page)| metric(&page, "csm_results_rejected_total"))
            .unwrap_or(0.0) as u64
    }

    /// Waits for the job's end (bounded by the deadline).
    fn wait_done(&self) -> Result<JobView> {
        wait_terminal(&self.direct, self.id, self.left(), || Ok(()))
    }

    /// Heals every link, stops the workers (each within a bound), reads what the run ended
    /// with (once they stopped: no late post is missed by one read and seen by another) and
    /// shuts everything down.
    fn finish(mut self, job: JobView) -> Result<Ended> {
        self.heal_all();
        let mut violations = Vec::new();
        for s in &self.stops {
            s.store(true, Ordering::Relaxed);
        }
        let told = Instant::now();
        let bound = self.args.stop_bound();
        while self.workers.iter().any(|h| !h.is_finished()) && told.elapsed() < bound {
            std::thread::sleep(Duration::from_millis(10));
        }
        let stop_seconds = told.elapsed().as_secs_f64();
        let (mut worker_lost, mut released) = (0, 0);
        for (i, h) in self.workers.drain(..).enumerate() {
            if !h.is_finished() {
                violations.push(format!(
                    "worker {i} did not stop within {:.1} s of being told to",
                    bound.as_secs_f64()
                ));
                continue; // left running: joining it would hang the run
            }
            match h.join() {
                Ok(Ok(r)) => {
                    worker_lost += r.lost + r.released;
                    released += r.released;
                }
                Ok(Err(e)) => violations.push(format!("worker {i} stopped: {e}")),
                Err(_) => violations.push(format!("worker {i} panicked")),
            }
        }

        let list = self.batches()?;
        let job = self.direct.job(self.id).unwrap_or(job);
        let page = self
            .direct
            .raw("GET", "/metrics", None)
            .map(|(_, t)| t)
            .unwrap_or_default();
        let counter = |name: &str| metric(&page, name).unwrap_or(f64::NAN) as u64;
        let (rejected, duplicate) = (
            counter("csm_results_rejected_total"),
            counter("csm_results_duplicate_total"),
        );
        let server = self.server.take().expect("a running server");
        let rows = self.rt.block_on(server.store.config_results(self.id, 0))?;
        for p in self.proxies.drain(..) {
            p.shutdown();
        }
        let _ = self.rt.block_on(server.shutdown());
        Ok(Ended {
            job,
            rows,
            batches: list,
            rejected,
            duplicate,
            worker_lost,
            released,
            stop_seconds,
            violations,
        })
    }
}

impl Drop for Run<'_> {
    fn drop(&mut self) {
        for s in &self.stops {
            s.store(true, Ordering::Relaxed);
        }
        if let Some(server) = self.server.take() {
            let _ = self.rt.block_on(server.shutdown());
        }
    }
}

/// Runs one scenario on a fresh store and checks it against the fault-free run.
fn run_scenario(
    args: &PartitionArgs,
    rt: &tokio::runtime::Runtime,
    request: &JobRequest,
    scenario: Scenario,
    reference: &Ended,
    reference_seconds: f64,
) -> Result<ScenarioReport> {
    let mut report = ScenarioReport {
        scenario: scenario.name().to_string(),
        ..ScenarioReport::default()
    };
    let (unreachable0, reachable0) = (
        UNREACHABLE.load(Ordering::Relaxed),
        REACHABLE.load(Ordering::Relaxed),
    );
    let mut run = Run::idle(args, rt)?;
    let lease = args.lease();
    let mut violations = Vec::new();
    let mut faulted: Option<BatchView> = None;
    if scenario == Scenario::Delay {
        // More than the heartbeat interval (a quarter of the lease), from the first request.
        for p in &run.proxies {
            p.set_mode(Mode::Delay(lease * 3 / 8));
        }
    }
    run.submit(request)?;
    // One configuration's wall time in the fault-free run, every worker busy.
    let config_seconds = reference_seconds * f64::from(args.workers) / f64::from(args.configs);
    let outcome = drive(
        &run,
        scenario,
        &mut faulted,
        &mut report,
        config_seconds,
        &mut violations,
    );
    let half_open_timeouts: u64 = run.proxies.iter().map(|p| p.stats().abandoned).sum();
    if let Ok(Some(back)) = &outcome {
        report.recovery_seconds = *back;
        if back.is_none() {
            violations.push(
                "a worker sent no request through its link within a request timeout and a back-off cap of the heal"
                    .to_string(),
            );
        }
    }
    let job = match outcome.and_then(|_| run.wait_done()) {
        Ok(job) => job,
        Err(e) => {
            violations.push(format!("{e:#}"));
            run.direct.job(run.id)?
        }
    };
    report.seconds = run.started.elapsed().as_secs_f64();
    let ended = run.finish(job)?;
    violations.extend(ended.violations.iter().cloned());
    report.max_relative_difference = compare(
        &reference.job,
        &reference.rows,
        &ended.job,
        &ended.rows,
        &ended.batches,
        &mut violations,
    );

    let list = &ended.batches;
    report.slowdown = report.seconds / reference_seconds.max(1e-9);
    report.batches = list.len();
    report.retried_batches = list.iter().filter(|b| b.attempts > 1).count();
    report.extra_leases = list
        .iter()
        .map(|b| b.attempts as u64)
        .sum::<u64>()
        .saturating_sub(list.len() as u64);
    report.expiries = list.iter().map(|b| b.failures as u64).sum();
    report.stale_posts_refused = ended.rejected;
    report.duplicate_posts = ended.duplicate;
    report.unreachable_warnings = UNREACHABLE.load(Ordering::Relaxed) - unreachable0;
    report.reachable_again = REACHABLE.load(Ordering::Relaxed) - reachable0;
    report.half_open_timeouts = half_open_timeouts;
    report.faulted_batch = faulted.as_ref().map(|b| b.id);
    report.worker_stop_seconds = ended.stop_seconds;
    report.worker_lost = ended.worker_lost;
    report.released = ended.released;
    check_fleet(&mut report, &ended.job, list, &mut violations);
    check_scenario(
        args,
        scenario,
        faulted.as_ref(),
        &report,
        list,
        &mut violations,
    );
    report.passed = violations.is_empty();
    report.violations = violations;
    Ok(report)
}

/// The faults of a scenario, from submission until the links are healed; the seconds the
/// faulted workers took to come back after the heal (`Some(None)`: they did not).
fn drive(
    run: &Run,
    scenario: Scenario,
    faulted: &mut Option<BatchView>,
    report: &mut ScenarioReport,
    config_seconds: f64,
    violations: &mut Vec<String>,
) -> Result<Option<Option<f64>>> {
    let args = run.args;
    let lost_answers = &mut report.lost_lease_answers;
    let lease = args.lease();
    let all: Vec<usize> = (0..run.proxies.len()).collect();
    let recovery = match scenario {
        Scenario::CutExpire => {
            let b = run.fault_a_lease(0, Mode::Cut, lost_answers)?;
            let attempts = b.attempts;
            *faulted = Some(b.clone());
            // Healed once the lease expired and someone else leased the batch.
            run.wait_batches("the cut worker's batch is leased again", |l| {
                l.iter().any(|x| x.id == b.id && x.attempts > attempts)
            })?;
            let back = run.heal_and_wait(&[0]);
            // Its late post, still retried, reaches the server (and must be refused).
            let bound = Instant::now() + args.request_timeout() + args.backoff_cap() * 2;
            let mut status = None;
            while Instant::now() < bound.min(run.deadline) {
                let now = run.direct.job(run.id).ok().map(|j| j.status);
                if run.rejected() > 0 {
                    status = now;
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            report.job_status_at_stale_post = status.map(|s| s.as_str().to_string());
            Some(back)
        }
        Scenario::CutHeal => {
            let b = run.fault_a_lease(0, Mode::Cut, lost_answers)?;
            *faulted = Some(b);
            // Cut for about a sixth of the lease in all (the check above took 0.1 s).
            run.hold(lease / 10);
            Some(run.heal_and_wait(&[0]))
        }
        Scenario::Delay => None,
        Scenario::ServerDown => {
            run.wait_batches("a batch is leased", |l| {
                l.iter().any(|b| b.status == "leased")
            })?;
            for p in &run.proxies {
                p.set_mode(Mode::Cut);
            }
            run.hold(args.backoff_cap() + lease + Duration::from_millis(500));
            Some(run.heal_and_wait(&all))
        }
        Scenario::HalfOpen => {
            let b = run.fault_a_lease(0, Mode::Drop, lost_answers)?;
            *faulted = Some(b);
            run.hold(args.request_timeout() * 2 + args.backoff_cap());
            Some(run.heal_and_wait(&[0]))
        }
        Scenario::Drain => {
            // Longer than the heartbeat interval (a quarter of the lease), shorter than the
            // lease.
            let delay = lease * 3 / 8;
            let prefix = "w0/";
            let held = |b: &BatchView| {
                b.status == "leased" && b.worker.as_deref().is_some_and(|n| n.starts_with(prefix))
            };
            let list = run.wait_batches("worker 0 holds a lease", |l| {
                l.iter().any(held) || l.iter().all(|b| b.status == "done")
            })?;
            let Some(batch) = list.into_iter().find(|b| held(b)) else {
                bail!("the job ended before worker 0 held a lease that could be drained");
            };
            // Room for the lease's answer to reach the worker: it is then in its batch's first
            // configuration (each takes far longer).
            std::thread::sleep(Duration::from_millis(10));
            let proxy = &run.proxies[0];
            let mark = proxy.request_count();
            proxy.set_mode(Mode::Delay(delay));
            *faulted = Some(batch.clone());
            // What SIGTERM does in `csm work`: the stop flag of this worker alone.
            run.stops[0].store(true, Ordering::Relaxed);
            let told = Instant::now();
            // The configuration in progress, the release answered through the delayed link,
            // a request timeout, and room.
            let bound = Duration::from_secs_f64(config_seconds * 3.0)
                + delay
                + args.request_timeout()
                + Duration::from_secs(1);
            let (release, post) = (
                format!("/v1/batches/{}/release", batch.id),
                format!("/v1/batches/{}/result", batch.id),
            );
            let mut released_at = None;
            let mut posted = false;
            while !run.workers[0].is_finished() && told.elapsed() <= bound {
                let tried = proxy.requests_after(mark);
                if released_at.is_none() && tried.iter().any(|r| r.contains(&release)) {
                    released_at = Some(told.elapsed().as_secs_f64());
                }
                posted |= tried.iter().any(|r| r.contains(&post));
                std::thread::sleep(Duration::from_millis(5));
            }
            let tried = proxy.requests_after(mark);
            if released_at.is_none() && tried.iter().any(|r| r.contains(&release)) {
                released_at = Some(told.elapsed().as_secs_f64());
            }
            posted |= tried.iter().any(|r| r.contains(&post));
            report.drain_release_seconds = released_at;
            if run.workers[0].is_finished() {
                let t = told.elapsed().as_secs_f64();
                report.drain_stop_seconds = Some(t);
                if t < delay.as_secs_f64() {
                    violations.push(format!(
                        "the drained worker returned {t:.2} s after its stop flag, before a delayed answer ({:.2} s) could reach it",
                        delay.as_secs_f64()
                    ));
                }
            } else {
                violations.push(format!(
                    "the drained worker did not return within {:.2} s of its stop flag",
                    bound.as_secs_f64()
                ));
            }
            if posted {
                violations.push(format!(
                    "the drained worker posted batch {}'s result instead of releasing it (the stop came during its last configuration)",
                    batch.id
                ));
            }
            if released_at.is_none() {
                violations.push(format!(
                    "the drained worker sent no release of batch {} through its link",
                    batch.id
                ));
            }
            None
        }
    };
    Ok(recovery)
}

/// What each scenario must show beyond the comparison with the fault-free run.
fn check_scenario(
    args: &PartitionArgs,
    scenario: Scenario,
    faulted: Option<&BatchView>,
    r: &ScenarioReport,
    list: &[BatchView],
    v: &mut Vec<String>,
) {
    let now_of = |b: &BatchView| list.iter().find(|x| x.id == b.id);
    match (scenario, faulted) {
        (Scenario::CutExpire, Some(b)) => {
            match now_of(b) {
                Some(x) if x.attempts > b.attempts && x.status == "done" => {}
                other => v.push(format!(
                    "the cut worker's batch {} was not recomputed by another: {other:?}",
                    b.id
                )),
            }
            if r.stale_posts_refused == 0 {
                v.push("the cut worker's late result was not refused as stale".to_string());
            }
        }
        (Scenario::CutHeal, Some(b)) => {
            match now_of(b) {
                Some(x) if x.attempts == b.attempts && x.status == "done" => {}
                other => v.push(format!(
                    "the cut worker's batch {} was leased again or not done: {other:?}",
                    b.id
                )),
            }
            if r.stale_posts_refused > 0 {
                v.push(format!(
                    "{} result posts refused although the lease never expired",
                    r.stale_posts_refused
                ));
            }
        }
        (Scenario::Delay, _) => {
            if r.retried_batches > 0 {
                v.push(format!(
                    "{} batches were leased again: leases lost to latency alone",
                    r.retried_batches
                ));
            }
        }
        (Scenario::ServerDown, _) => {
            let workers = args.workers as u64;
            if r.unreachable_warnings < workers || r.unreachable_warnings > 2 * workers {
                v.push(format!(
                    "{} \"server unreachable\" warnings for one outage of {workers} workers (want one each)",
                    r.unreachable_warnings
                ));
            }
            if r.reachable_again < workers {
                v.push(format!(
                    "only {} \"reachable again\" lines for {workers} workers",
                    r.reachable_again
                ));
            }
        }
        (Scenario::Drain, Some(b)) => {
            match now_of(b) {
                Some(x) if x.status == "done" && x.failures == 0 && x.attempts > b.attempts => {
                    let drained = x.leases.iter().find(|l| l.attempt == b.attempts);
                    if !drained.is_some_and(|l| {
                        l.outcome.as_deref() == Some("released") && l.worker.starts_with("w0/")
                    }) {
                        v.push(format!(
                            "the drained lease of batch {} (attempt {}) is not recorded released by worker 0: {drained:?}",
                            b.id, b.attempts
                        ));
                    }
                    if x
                        .leases
                        .iter()
                        .any(|l| l.outcome.as_deref() == Some("merged") && l.worker.starts_with("w0/"))
                    {
                        v.push(format!(
                            "the drained batch {} was merged from the stopped worker",
                            b.id
                        ));
                    }
                }
                other => v.push(format!(
                    "the drained batch {} was not leased again and done with no failure counted: {other:?}",
                    b.id
                )),
            }
            if r.released != 1 || r.fleet_released != 1 {
                v.push(format!(
                    "{} releases reported by the workers, {} recorded by the server (want 1 each)",
                    r.released, r.fleet_released
                ));
            }
            if r.expiries > 0 || r.stale_posts_refused > 0 {
                v.push(format!(
                    "{} expiries or failures and {} stale posts although no lease was lost",
                    r.expiries, r.stale_posts_refused
                ));
            }
        }
        (Scenario::HalfOpen, _) => {
            if r.half_open_timeouts == 0 {
                v.push(
                    "no request of the worker timed out on its half-open link (a hung request?)"
                        .to_string(),
                );
            }
        }
        (_, None) => v.push("no batch was faulted".to_string()),
    }
}

/// The server's record of every lease against the driver's own bookkeeping: from the finished
/// job's `result.provenance.workers`, the merged batches and configurations add up to the
/// job's, the retries to the extra leases counted from the batches' attempts, the stale posts
/// to the refusals of `csm_results_rejected_total`, the expiries and failures to those counted
/// on the batches, the releases to those the workers report; each worker's retries are its
/// leases not merged; and from `/batches`, every batch has one lease per attempt, each ended,
/// exactly one merged, and each worker's leases there add up to its record. Fills the `fleet_*`
/// figures of `r`.
fn check_fleet(r: &mut ScenarioReport, job: &JobView, list: &[BatchView], v: &mut Vec<String>) {
    let workers = &job.result.provenance.workers;
    let sum = |f: fn(&WorkerContribution) -> u64| workers.iter().map(f).sum::<u64>();
    r.fleet_batches = sum(|w| w.batches);
    r.fleet_configurations = sum(|w| w.configurations);
    r.fleet_retries = sum(|w| w.retries);
    r.fleet_released = sum(|w| w.released);
    r.fleet_failed = sum(|w| w.failed);
    r.fleet_expired = sum(|w| w.expired);
    r.fleet_canceled = sum(|w| w.canceled);
    r.fleet_stale_posts = sum(|w| w.stale_posts);
    let configs: u64 = job.spec.plan.iter().map(|l| u64::from(l.configs)).sum();
    for (what, fleet, driver, how) in [
        (
            "merged batches",
            r.fleet_batches,
            list.len() as u64,
            "batches of the job",
        ),
        (
            "merged configurations",
            r.fleet_configurations,
            configs,
            "configurations of the job",
        ),
        (
            "retries",
            r.fleet_retries,
            r.extra_leases,
            "extra leases counted from the batches' attempts",
        ),
        (
            "stale posts",
            r.fleet_stale_posts,
            r.stale_posts_refused,
            "result posts refused (csm_results_rejected_total)",
        ),
        (
            "expired + failed leases",
            r.fleet_expired + r.fleet_failed,
            r.expiries,
            "expiries and failures counted on the batches",
        ),
        (
            "released leases",
            r.fleet_released,
            r.released,
            "releases the workers report",
        ),
    ] {
        if fleet != driver {
            let per_worker: Vec<String> = workers
                .iter()
                .map(|w| {
                    format!(
                        "{}: {} batches, {} configurations, retries {} (released {}, failed {}, expired {}, canceled {}), stale posts {}",
                        w.worker,
                        w.batches,
                        w.configurations,
                        w.retries,
                        w.released,
                        w.failed,
                        w.expired,
                        w.canceled,
                        w.stale_posts
                    )
                })
                .collect();
            v.push(format!(
                "the job's provenance: {what} {fleet} but {driver} {how} ({})",
                per_worker.join("; ")
            ));
        }
    }
    for w in workers {
        if w.worker.contains('/') {
            v.push(format!(
                "fleet record names a lease loop, not a worker: {}",
                w.worker
            ));
        }
        if w.retries != w.released + w.failed + w.expired + w.canceled {
            v.push(format!(
                "fleet record of {}: retries {} but released {} + failed {} + expired {} + canceled {}",
                w.worker, w.retries, w.released, w.failed, w.expired, w.canceled
            ));
        }
    }
    let describe = |b: &BatchView| {
        b.leases
            .iter()
            .map(|l| {
                format!(
                    "#{} {} {} (stale posts {})",
                    l.attempt,
                    l.worker,
                    l.outcome.as_deref().unwrap_or("holding"),
                    l.stale_posts
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    // Per worker, from the batches' leases: (merged, released, failed, expired, canceled,
    // stale posts), and the batches it leased.
    type Tally = (u64, u64, u64, u64, u64, u64);
    let mut by_lease: std::collections::BTreeMap<String, (Tally, Vec<&BatchView>)> =
        std::collections::BTreeMap::new();
    for b in list {
        let merged = b
            .leases
            .iter()
            .filter(|l| l.outcome.as_deref() == Some("merged"))
            .count();
        if merged != 1 || b.leases.len() != b.attempts as usize {
            v.push(format!(
                "batch {} ({} attempts): {merged} merged leases of {} recorded: {}",
                b.id,
                b.attempts,
                b.leases.len(),
                describe(b)
            ));
        }
        for l in &b.leases {
            let (t, batches) = by_lease
                .entry(worker_of(&l.worker).to_string())
                .or_default();
            match l.outcome.as_deref() {
                Some("merged") => t.0 += 1,
                Some("released") => t.1 += 1,
                Some("failed") => t.2 += 1,
                Some("expired") => t.3 += 1,
                Some("canceled") => t.4 += 1,
                _ => {}
            }
            t.5 += u64::from(l.stale_posts);
            if batches.last().is_none_or(|x| x.id != b.id) {
                batches.push(b);
            }
        }
    }
    let mut names: Vec<&str> = workers.iter().map(|w| w.worker.as_str()).collect();
    names.extend(by_lease.keys().map(String::as_str));
    names.sort_unstable();
    names.dedup();
    for name in names {
        let fleet: Tally = workers
            .iter()
            .filter(|w| w.worker == name)
            .map(|w| {
                (
                    w.batches,
                    w.released,
                    w.failed,
                    w.expired,
                    w.canceled,
                    w.stale_posts,
                )
            })
            .fold(Tally::default(), |a, b| {
                (
                    a.0 + b.0,
                    a.1 + b.1,
                    a.2 + b.2,
                    a.3 + b.3,
                    a.4 + b.4,
                    a.5 + b.5,
                )
            });
        let (leases, batches) = by_lease
            .get(name)
            .map_or((Tally::default(), Vec::new()), |(t, b)| (*t, b.clone()));
        if fleet != leases {
            // The batches where they can differ: those with a lease of this worker not
            // merged, or refused a post.
            let shown: Vec<String> = batches
                .iter()
                .filter(|b| {
                    b.leases.iter().any(|l| {
                        worker_of(&l.worker) == name
                            && (l.outcome.as_deref() != Some("merged") || l.stale_posts > 0)
                    })
                })
                .map(|b| format!("batch {}: {}", b.id, describe(b)))
                .collect();
            v.push(format!(
                "worker {name}: the job's provenance (merged, released, failed, expired, canceled, stale posts) {fleet:?} but its leases in /batches {leases:?}; job {} finished at {}; {}",
                job.status.as_str(),
                job.finished_at.as_deref().unwrap_or("-"),
                shown.join("; ")
            ));
        }
    }
}

/// The worker a lease loop belongs to: `NAME/K` (K digits) is loop K of worker `NAME`.
fn worker_of(lease_loop: &str) -> &str {
    match lease_loop.rsplit_once('/') {
        Some((name, k)) if !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) => name,
        _ => lease_loop,
    }
}
