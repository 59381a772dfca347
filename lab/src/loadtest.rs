//! `csm-lab loadtest`: the real server on loopback (in this process, on a temporary SQLite file)
//! and `--workers` concurrent workers (the real `csm_worker` loop, each with its own HTTP
//! connection) that really solve tiny problems (default N = 2, L = 1) over `--batches`
//! one-configuration batches spread over `--jobs` jobs. It reports batches per second and the
//! latency of granted leases (median, 99th percentile, max), and proves the bookkeeping: every
//! job succeeded, every configuration was merged exactly once (the merged count and mean
//! equal those recomputed from the stored per-configuration rows, whose indices are exactly
//! `0..M`), the server merged exactly `--batches` results with no duplicate or refused post,
//! no response was a 5xx (a database-busy error would be one) and no worker logged a warning
//! or error. Any violation is listed and makes the command fail (exit 1).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;
use csm_client::Client;
use csm_shared::service::{JobRequest, JobStatus, LevelSpec, Partial};
use csm_worker::{WorkerError, WorkerOptions, WorkerReport};
use serde::Serialize;

use crate::runs::{metric, rel};
use csm_shared::args as parse;

#[derive(Args, Debug)]
pub struct LoadtestArgs {
    /// Concurrent workers (each one batch loop with its own connection).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..=2000))]
    workers: u32,
    /// Batches in all (one configuration each).
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    batches: u32,
    /// Jobs the batches are spread over (so job completion is exercised too).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    jobs: u32,
    /// Particles per configuration.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(2..=64))]
    n: u32,
    /// Multipole order.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=3))]
    order: u32,
    /// Volume fraction of the configurations.
    #[arg(long, default_value_t = 0.1, value_parser = parse::positive)]
    phi: f64,
    /// Give up (and fail) after this many seconds.
    #[arg(long, default_value_t = 900)]
    timeout: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// What a load run measured and checked.
#[derive(Serialize, Debug)]
pub struct LoadReport {
    pub workers: u32,
    pub jobs: u32,
    pub batches: u64,
    pub n: u32,
    pub order: u32,
    pub seconds: f64,
    pub batches_per_second: f64,
    pub leases_granted: u64,
    pub lease_latency_median_ms: f64,
    pub lease_latency_p99_ms: f64,
    pub lease_latency_max_ms: f64,
    /// Merged by the server (`csm_results_accepted_total`).
    pub results_accepted: u64,
    pub results_duplicate: u64,
    pub results_rejected: u64,
    pub leases_expired: u64,
    /// 5xx answers of the server (`csm_http_server_errors_total`).
    pub server_errors: u64,
    /// Warnings and errors logged by the workers (refused or failed requests, retries).
    pub worker_warnings: u64,
    /// Batches the workers report as lost, released or failed.
    pub worker_lost: u64,
    pub worker_failed: u64,
    /// Configurations merged, from the stored per-configuration rows.
    pub configurations_stored: u64,
    pub violations: Vec<String>,
}

/// Counts warn and error events from the worker and compute crates (the ones that mean a request of a
/// worker failed or was refused).
struct WarnCounter(Arc<AtomicU64>);

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for WarnCounter {
    fn on_event(
        &self,
        event: &tracing::Event<'_>,
        _ctx: tracing_subscriber::layer::Context<'_, S>,
    ) {
        if *event.metadata().level() <= tracing::Level::WARN
            && (event.metadata().target().starts_with("csm_worker")
                || event.metadata().target().starts_with("csm_compute"))
        {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn init_tracing(warnings: Arc<AtomicU64>) {
    use tracing_subscriber::prelude::*;
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into());
    let _ = tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_filter(filter),
        )
        .with(WarnCounter(warnings).with_filter(tracing_subscriber::filter::LevelFilter::WARN))
        .try_init();
}

fn quantile(sorted: &[Duration], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    // Nearest rank: the smallest value with at least a fraction q of the sample at or below it.
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1].as_secs_f64() * 1e3
}

pub fn run(args: LoadtestArgs) -> Result<()> {
    let warnings = Arc::new(AtomicU64::new(0));
    init_tracing(Arc::clone(&warnings));
    let report = load(&args, &warnings)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "load test: {} workers, {} batches (N = {}, L = {}) over {} jobs",
            report.workers, report.batches, report.n, report.order, report.jobs
        );
        println!(
            "  {:.1} s, {:.0} batches/s",
            report.seconds, report.batches_per_second
        );
        println!(
            "  lease latency: median {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} leases)",
            report.lease_latency_median_ms,
            report.lease_latency_p99_ms,
            report.lease_latency_max_ms,
            report.leases_granted
        );
        println!(
            "  results merged {}, duplicates {}, refused {}, leases expired {}; configurations stored {}",
            report.results_accepted,
            report.results_duplicate,
            report.results_rejected,
            report.leases_expired,
            report.configurations_stored
        );
        println!(
            "  5xx answers {}, worker warnings {}, batches lost {}, failed {}",
            report.server_errors, report.worker_warnings, report.worker_lost, report.worker_failed
        );
    }
    crate::runs::no_problems("the load test", &report.violations)?;
    if !args.json {
        println!("  no result lost or counted twice; no error reached a worker");
    }
    Ok(())
}

fn load(args: &LoadtestArgs, warnings: &AtomicU64) -> Result<LoadReport> {
    let dir = tempfile::tempdir().context("creating a temporary folder for the store")?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let config = csm_server::ServerConfig::new(
        "127.0.0.1:0".parse().expect("literal address"),
        dir.path().join("load.sqlite"),
    );
    let running = rt
        .block_on(csm_server::start(config))
        .context("starting the server")?;
    let url = format!("http://{}", running.addr);
    let client = Client::new(&url, None);

    // The jobs, submitted before any worker starts so that the queue never runs dry.
    let ids = submit_jobs(args, &client)?;
    let jobs = ids.len() as u32;

    let latencies = Arc::new(Mutex::new(Vec::with_capacity(
        args.batches as usize + args.workers as usize,
    )));
    let stop = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let handles = start_workers(args, &url, &latencies, &stop)?;

    let mut violations = Vec::new();
    let seconds = wait_until_done(args, &client, started, &mut violations);
    stop.store(true, Ordering::Relaxed);
    let (lost, failed) = join_workers(handles, &mut violations);

    // Every job succeeded and every configuration was merged exactly once.
    let mut stored = 0u64;
    for &(id, configs) in &ids {
        stored += check_job(&client, &rt, &running.store, id, configs, &mut violations)?;
    }

    let counters = Counters::read(&client);
    let _ = rt.block_on(running.shutdown());
    let total = args.batches as u64;
    counters.check(total, &mut violations);
    let worker_warnings = warnings.load(Ordering::Relaxed);
    if worker_warnings > 0 {
        violations.push(format!(
            "the workers logged {worker_warnings} warnings or errors"
        ));
    }
    if lost + failed > 0 {
        violations.push(format!(
            "{lost} batches lost or released and {failed} failed by the workers"
        ));
    }
    if stored != total {
        violations.push(format!("{stored} configurations stored, {total} planned"));
    }

    let mut lat = std::mem::take(&mut *latencies.lock().unwrap_or_else(|p| p.into_inner()));
    lat.sort_unstable();
    Ok(LoadReport {
        workers: args.workers,
        jobs,
        batches: total,
        n: args.n,
        order: args.order,
        seconds,
        batches_per_second: total as f64 / seconds.max(1e-9),
        leases_granted: lat.len() as u64,
        lease_latency_median_ms: quantile(&lat, 0.5),
        lease_latency_p99_ms: quantile(&lat, 0.99),
        lease_latency_max_ms: quantile(&lat, 1.0),
        results_accepted: counters.accepted,
        results_duplicate: counters.duplicate,
        results_rejected: counters.rejected,
        leases_expired: counters.expired,
        server_errors: counters.server_errors,
        worker_warnings,
        worker_lost: lost,
        worker_failed: failed,
        configurations_stored: stored,
        violations,
    })
}

/// Submits `--jobs` jobs (at most one per batch) sharing the `--batches` one-configuration
/// batches; their ids and configuration counts.
fn submit_jobs(args: &LoadtestArgs, client: &Client) -> Result<Vec<(i64, u32)>> {
    let jobs = args.jobs.min(args.batches);
    let mut ids = Vec::new();
    for j in 0..jobs {
        let configs = args.batches / jobs + u32::from(j < args.batches % jobs);
        let request = JobRequest {
            hq_qmax: None,
            gamma: 0.9,
            y: 10.0,
            phi: args.phi,
            target: None,
            max_configs: None,
            max_cpu_seconds: None,
            targets: None,
            quantities: None,
            plan: Some(vec![LevelSpec {
                n: args.n,
                order: args.order,
                configs,
                two_body: false,
                reference_order: None,
            }]),
            seed: Some(1_000 + j as u64),
            batch_size: Some(1),
            compute: None,
        };
        let r = client
            .submit(&request)
            .with_context(|| format!("submitting job {j}"))?;
        ids.push((r.id, configs));
    }
    Ok(ids)
}

type WorkerThread = JoinHandle<Result<WorkerReport, WorkerError>>;

/// Starts the `--workers` in-process workers, each on its own thread, recording their lease
/// latencies in `latencies` until `stop` is set.
fn start_workers(
    args: &LoadtestArgs,
    url: &str,
    latencies: &Arc<Mutex<Vec<Duration>>>,
    stop: &Arc<AtomicBool>,
) -> Result<Vec<WorkerThread>> {
    (0..args.workers)
        .map(|i| {
            let mut options = WorkerOptions::new(url, None, 1);
            options.name = format!("load-{i}");
            options.poll = Duration::from_millis(50);
            options.lease_latencies = Some(Arc::clone(latencies));
            let stop = Arc::clone(stop);
            std::thread::Builder::new()
                .name(format!("load-{i}"))
                .spawn(move || csm_worker::run(&options, stop))
                .context("starting a worker thread")
        })
        .collect()
}

/// Polls until no job is queued or running, or `--timeout` passed; the seconds since
/// `started`.
fn wait_until_done(
    args: &LoadtestArgs,
    client: &Client,
    started: Instant,
    violations: &mut Vec<String>,
) -> f64 {
    let deadline = started + Duration::from_secs(args.timeout);
    loop {
        match client.jobs("?status=queued,running&limit=1") {
            Ok(list) if list.total == 0 => break started.elapsed().as_secs_f64(),
            Ok(_) => {}
            Err(e) => violations.push(format!("the client's progress poll failed: {e}")),
        }
        if Instant::now() >= deadline {
            violations.push(format!("timed out after {} s", args.timeout));
            break started.elapsed().as_secs_f64();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for the stopped workers; the batches they lost or released, and those they failed.
fn join_workers(handles: Vec<WorkerThread>, violations: &mut Vec<String>) -> (u64, u64) {
    let (mut lost, mut failed) = (0, 0);
    for h in handles {
        match h.join() {
            Ok(Ok(r)) => {
                lost += r.lost + r.released;
                failed += r.failed;
            }
            Ok(Err(e)) => violations.push(format!("a worker stopped: {e}")),
            Err(_) => violations.push("a worker thread panicked".to_string()),
        }
    }
    (lost, failed)
}
/// Checks that job `id` succeeded with each of its `configs` configurations merged exactly
/// once, its merged means those of the stored rows; the number of rows stored.
fn check_job(
    client: &Client,
    rt: &tokio::runtime::Runtime,
    store: &csm_server::Store,
    id: i64,
    configs: u32,
    violations: &mut Vec<String>,
) -> Result<u64> {
    let job = client
        .job(id)
        .with_context(|| format!("reading job {id}"))?;
    if job.status != JobStatus::Succeeded {
        violations.push(format!(
            "job {id} is {} ({:?})",
            job.status.as_str(),
            job.error
        ));
    }
    let level = &job.result.levels[0];
    if level.configs != configs as u64 || level.dt.map(|d| d.count) != Some(configs as u64) {
        violations.push(format!(
            "job {id}: {} configurations merged (count {:?}), {configs} planned",
            level.configs,
            level.dt.map(|d| d.count)
        ));
    }
    let rows = rt.block_on(store.config_results(id, 0))?;
    if rows.len() != configs as usize || rows.iter().enumerate().any(|(i, c)| c.index != i as u64) {
        violations.push(format!(
            "job {id}: stored configuration indices are not exactly 0..{configs} ({} rows)",
            rows.len()
        ));
    }
    let direct = Partial::of(&rows);
    for (name, merged, want) in [
        ("dt", level.dt, direct.dt),
        ("dr", level.dr, direct.dr),
        ("k", level.k, direct.k),
    ] {
        match merged {
            Some(m) if m.count == want.count && rel(m.mean, want.mean) <= 1e-12 => {}
            other => violations.push(format!(
                "job {id}: merged {name} {other:?} differs from the stored rows {want:?}"
            )),
        }
    }
    Ok(rows.len() as u64)
}

/// The server's result and error counters, from its `/metrics` page.
struct Counters {
    accepted: u64,
    duplicate: u64,
    rejected: u64,
    expired: u64,
    server_errors: u64,
}

impl Counters {
    fn read(client: &Client) -> Self {
        let page = client
            .raw("GET", "/metrics", None)
            .map(|(_, t)| t)
            .unwrap_or_default();
        let counter = |name: &str| metric(&page, name).unwrap_or(f64::NAN) as u64;
        Counters {
            accepted: counter("csm_results_accepted_total"),
            duplicate: counter("csm_results_duplicate_total"),
            rejected: counter("csm_results_rejected_total"),
            expired: counter("csm_batches_expired_total"),
            server_errors: counter("csm_http_server_errors_total"),
        }
    }

    /// Every one of the `total` batches merged once, no duplicate or refused post, no 5xx.
    fn check(&self, total: u64, violations: &mut Vec<String>) {
        let Counters {
            accepted,
            duplicate,
            rejected,
            server_errors,
            ..
        } = *self;
        if accepted != total {
            violations.push(format!(
                "the server merged {accepted} results, {total} batches were submitted"
            ));
        }
        if duplicate + rejected > 0 {
            violations.push(format!(
                "{duplicate} duplicate and {rejected} refused result posts"
            ));
        }
        if server_errors > 0 {
            violations.push(format!("{server_errors} responses were 5xx"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let v: Vec<Duration> = (1..=100).map(Duration::from_millis).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert_eq!(quantile(&v[..1], 0.99), 1.0);
    }
}
