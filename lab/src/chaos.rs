//! `csm-lab chaos`: fault injection against real processes. It runs a job fault-free (`csm serve`
//! and `--workers` `csm work` processes on loopback), then the same job (same seeds) on a fresh
//! store while killing (SIGKILL) random workers and the server at random instants and
//! restarting them, and requires the two results to agree to 1e-12 relative, configuration by
//! configuration and in every merged mean and standard error, with every configuration merged
//! exactly once. Then a poisoned batch: workers that abort on one configuration
//! (`CSM_WORKER_DEBUG_POISON`), restarted whenever they crash; that batch must end `failed`
//! after exactly 3 attempts (its leases expire and are re-queued), its job `failed` naming
//! it, and every other batch of the job done before, not stalled behind it.
//!
//! The faults come from a seeded generator (`--chaos-seed`), so a run is reproducible up to
//! the operating system's timing. Any violation is listed and makes the command fail.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_client::Client;
use csm_shared::service::{BatchView, ConfigObservables, JobRequest, JobStatus, JobView};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::runs::{batches, compare, one_level_job, wait_terminal};
use csm_shared::args as parse;

#[derive(Args, Debug)]
pub struct ChaosArgs {
    /// Worker processes (one solver thread each).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=64))]
    workers: u32,
    /// Configurations of the job.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(2..=100_000))]
    configs: u32,
    /// Particles per configuration.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(2..=256))]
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
    /// The `csm` binary whose `serve` and `work` processes are run (default: the `csm` beside
    /// this executable, as cargo builds them). It must be built with the fault hooks
    /// (`cargo build --release -p csm --features fault-hooks`).
    #[arg(long, value_name = "PATH")]
    csm: Option<PathBuf>,
    /// Seed of the fault schedule.
    #[arg(long, default_value_t = 1)]
    chaos_seed: u64,
    /// Faults to inject (then the job is left to finish).
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(0..=100_000))]
    faults: u32,
    /// Mean time between faults, milliseconds.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(10..=600_000))]
    fault_every_ms: u64,
    /// Fraction of the faults that kill the server (the rest kill a worker).
    #[arg(long, default_value_t = 0.25, value_parser = parse::unit_interval)]
    server_fraction: f64,
    /// Lease length of the servers, seconds (short: killed workers' leases expire quickly).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=60))]
    lease_seconds: u64,
    /// Sleep of the workers before each configuration, milliseconds (keeps batches in flight
    /// when the faults strike).
    #[arg(long, default_value_t = 100)]
    delay_ms: u64,
    /// Skip the poisoned-batch run.
    #[arg(long)]
    no_poison: bool,
    /// Folder for the stores and the process logs (default: a temporary folder, removed).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Give up (and fail) after this many seconds per run.
    #[arg(long, default_value_t = 600)]
    timeout: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize, Debug, Default)]
pub struct PoisonReport {
    pub batch_id: i64,
    pub status: String,
    pub attempts: u32,
    pub failures: u32,
    pub worker_crashes: u32,
    pub job_status: String,
    pub job_error: Option<String>,
    pub other_batches: usize,
    pub other_batches_done: usize,
    /// Seconds from submission until every other batch was done, and until the job failed.
    pub others_done_after_seconds: Option<f64>,
    pub failed_after_seconds: f64,
}

#[derive(Serialize, Debug, Default)]
pub struct ChaosReport {
    pub configs: u32,
    pub batches: usize,
    pub reference_seconds: f64,
    pub chaos_seconds: f64,
    pub worker_kills: u32,
    pub server_kills: u32,
    /// Leases handed out beyond the first of each batch (re-queued after a kill or expiry).
    pub re_leases: u64,
    /// Expiries and failures the store counted.
    pub expiries: u64,
    /// Largest relative difference to the fault-free run (configurations, means, stderrs).
    pub max_relative_difference: f64,
    pub poison: Option<PoisonReport>,
    pub violations: Vec<String>,
}

/// A child process killed (SIGKILL) when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }

    fn exited(&mut self) -> bool {
        matches!(self.0.try_wait(), Ok(Some(_)))
    }
}

/// Starts processes of this very binary, their stderr appended to log files in `dir`.
struct Lab {
    exe: PathBuf,
    dir: PathBuf,
    port: u16,
    lease_seconds: u64,
}

impl Lab {
    fn url(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    fn log(&self, name: &str) -> Result<std::fs::File> {
        let path = self.dir.join(name);
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))
    }

    /// `csm serve` on the lab's port; returns once `/healthz` answers.
    fn serve(&self, db: &Path) -> Result<Proc> {
        let child = Command::new(&self.exe)
            .args([
                "serve",
                "--listen",
                &format!("127.0.0.1:{}", self.port),
                "--db",
            ])
            .arg(db)
            .args(["--lease-seconds", &self.lease_seconds.to_string()])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(self.log("server.log")?)
            .spawn()
            .context("starting csm serve")?;
        let mut server = Proc(child);
        let client = Client::new(&self.url(), None);
        let start = Instant::now();
        while client.raw("GET", "/healthz", None).is_err() {
            if server.exited() || start.elapsed() > Duration::from_secs(30) {
                bail!(
                    "the server did not come up on port {} (see {})",
                    self.port,
                    self.dir.join("server.log").display()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(server)
    }

    fn work(&self, delay_ms: u64, poison: Option<(u64, u64)>) -> Result<Proc> {
        let mut cmd = Command::new(&self.exe);
        cmd.args(["work", "--server", &self.url(), "--threads", "1"])
            .env("RUST_LOG", "warn")
            .env("CSM_WORKER_DEBUG_DELAY_MS", delay_ms.to_string())
            .env_remove("CSM_WORKER_DEBUG_POISON")
            .stdout(Stdio::null())
            .stderr(self.log("workers.log")?);
        if let Some((seed, index)) = poison {
            cmd.env("CSM_WORKER_DEBUG_POISON", format!("{seed}:{index}"));
        }
        Ok(Proc(cmd.spawn().context("starting csm work")?))
    }
}

/// The delays and the poisoned batch need the worker's fault hooks, which the default `csm`
/// build leaves out; without them the run would only report violations that are not the
/// service's. `csm --version` names the hooks when they are built in.
fn require_fault_hooks(exe: &Path) -> Result<()> {
    let out = Command::new(exe)
        .arg("--version")
        .output()
        .with_context(|| format!("running {} --version", exe.display()))?;
    if !String::from_utf8_lossy(&out.stdout).contains("(fault-hooks)") {
        bail!(
            "{} has no fault hooks: build it with `cargo build --release -p csm --features fault-hooks` (or pass --csm PATH to such a build)",
            exe.display()
        );
    }
    Ok(())
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The per-configuration rows of level 0, read from the store file (its server stopped).
fn rows(db: &Path, id: i64) -> Result<Vec<ConfigObservables>> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let store = csm_server::Store::open(db).await?;
        let rows = store.config_results(id, 0).await?;
        store.close().await;
        Ok(rows)
    })
}

pub fn run(args: ChaosArgs) -> Result<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let tmp;
    let dir = match &args.dir {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            d.clone()
        }
        None => {
            tmp = tempfile::tempdir()?;
            tmp.path().to_path_buf()
        }
    };
    let report = chaos(&args, &dir)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "chaos: {} configurations in {} batches, {} workers",
            report.configs, report.batches, args.workers
        );
        println!(
            "  fault-free run {:.1} s; chaos run {:.1} s",
            report.reference_seconds, report.chaos_seconds
        );
        println!(
            "  faults: {} worker kills, {} server kills (SIGKILL); {} re-leases, {} expiries counted",
            report.worker_kills, report.server_kills, report.re_leases, report.expiries
        );
        println!(
            "  largest relative difference to the fault-free run: {:.3e}",
            report.max_relative_difference
        );
        if let Some(p) = &report.poison {
            println!(
                "  poisoned batch {}: {} after {} attempts ({} failures, {} worker crashes); job {}; {}/{} other batches done",
                p.batch_id,
                p.status,
                p.attempts,
                p.failures,
                p.worker_crashes,
                p.job_status,
                p.other_batches_done,
                p.other_batches
            );
        }
    }
    crate::runs::no_problems("the chaos run", &report.violations)?;
    if !args.json {
        println!(
            "  every configuration counted exactly once; results identical to the fault-free run"
        );
    }
    Ok(())
}

fn chaos(args: &ChaosArgs, dir: &Path) -> Result<ChaosReport> {
    let lab = Lab {
        exe: csm_exe(args)?,
        dir: dir.to_path_buf(),
        port: free_port()?,
        lease_seconds: args.lease_seconds,
    };
    let request = job_request(args);
    let timeout = Duration::from_secs(args.timeout);
    let client = Client::new(&lab.url(), None);
    let mut report = ChaosReport {
        configs: args.configs,
        ..ChaosReport::default()
    };

    // 1. The fault-free run.
    let reference_db = dir.join("reference.sqlite");
    let start = Instant::now();
    let (reference, reference_id) = {
        let _server = lab.serve(&reference_db)?;
        let _workers: Vec<Proc> = (0..args.workers)
            .map(|_| lab.work(0, None))
            .collect::<Result<_>>()?;
        let id = client.submit(&request)?.id;
        (wait_terminal(&client, id, timeout, || Ok(()))?, id)
    };
    report.reference_seconds = start.elapsed().as_secs_f64();
    if reference.status != JobStatus::Succeeded {
        bail!("the fault-free run did not succeed: {:?}", reference.error);
    }
    let reference_rows = rows(&reference_db, reference_id)?;

    // 2. The same job under faults.
    let chaos_db = dir.join("chaos.sqlite");
    let start = Instant::now();
    let (job, id, batch_list) = faulty_run(args, &lab, &chaos_db, &request, &mut report)?;
    report.chaos_seconds = start.elapsed().as_secs_f64();
    count_batches(&batch_list, &mut report);
    let chaos_rows = rows(&chaos_db, id)?;
    report.max_relative_difference = compare(
        &reference,
        &reference_rows,
        &job,
        &chaos_rows,
        &batch_list,
        &mut report.violations,
    );

    // 3. A poisoned batch.
    if !args.no_poison {
        report.poison = Some(poison(args, &lab, &mut report.violations)?);
    }
    Ok(report)
}

/// The `csm` binary to run: `--csm`, or the one beside this executable, with the fault hooks.
fn csm_exe(args: &ChaosArgs) -> Result<PathBuf> {
    let exe = match &args.csm {
        Some(path) => path.clone(),
        None => {
            let me = std::env::current_exe().context("locating this executable")?;
            me.with_file_name(format!("csm{}", std::env::consts::EXE_SUFFIX))
        }
    };
    if !exe.is_file() {
        bail!(
            "no csm binary at {} (build it with `cargo build --release -p csm`, or pass --csm PATH)",
            exe.display()
        );
    }
    require_fault_hooks(&exe)?;
    Ok(exe)
}

/// The job run fault-free and under faults: one level of `--configs` configurations.
fn job_request(args: &ChaosArgs) -> JobRequest {
    one_level_job(
        args.n,
        args.order,
        args.configs,
        args.phi,
        args.seed,
        args.batch_size,
    )
}

/// The instant of the next fault: in half to one and a half times `--fault-every-ms`.
fn next_fault_at(args: &ChaosArgs, rng: &mut StdRng) -> Instant {
    Instant::now()
        + Duration::from_millis(
            rng.random_range(args.fault_every_ms / 2..=args.fault_every_ms * 3 / 2),
        )
}

/// The job run on a fresh store while workers and the server are killed and restarted; the
/// job at its end, its id and its batches. Counts the kills in `report`.
fn faulty_run(
    args: &ChaosArgs,
    lab: &Lab,
    db: &Path,
    request: &JobRequest,
    report: &mut ChaosReport,
) -> Result<(JobView, i64, Vec<BatchView>)> {
    let timeout = Duration::from_secs(args.timeout);
    let client = Client::new(&lab.url(), None);
    let mut rng = StdRng::seed_from_u64(args.chaos_seed);
    let mut server = lab.serve(db)?;
    let mut workers: Vec<Proc> = (0..args.workers)
        .map(|_| lab.work(args.delay_ms, None))
        .collect::<Result<_>>()?;
    let id = client.submit(request)?.id;
    let mut next_fault = next_fault_at(args, &mut rng);
    let (mut worker_kills, mut server_kills) = (0u32, 0u32);
    let job = wait_terminal(&client, id, timeout, || {
        if worker_kills + server_kills >= args.faults || Instant::now() < next_fault {
            return Ok(());
        }
        // Evenly spread server kills (fault k is one when k * fraction crosses an integer),
        // so that a short run has both kinds whatever the seed; the instants and the
        // workers hit are random.
        let k = (worker_kills + server_kills) as f64;
        if ((k + 1.0) * args.server_fraction).floor() > (k * args.server_fraction).floor() {
            server.kill();
            server_kills += 1;
            // Down for up to a quarter of a lease: the workers' heartbeats resume before
            // their leases run out (a longer outage expires every lease at once, which the
            // restart test of cli/tests/service.rs covers).
            std::thread::sleep(Duration::from_millis(
                rng.random_range(0..=args.lease_seconds * 250),
            ));
            server = lab.serve(db)?;
        } else if kill_a_worker(args, lab, &client, id, &mut workers, &mut rng)? {
            worker_kills += 1;
        } else {
            return Ok(());
        }
        next_fault = next_fault_at(args, &mut rng);
        Ok(())
    })?;
    report.worker_kills = worker_kills;
    report.server_kills = server_kills;
    let list = batches(&client, id)?;
    drop(workers);
    drop(server);
    Ok((job, id, list))
}

/// Kills a random worker and starts another in its place; whether one was killed.
///
/// Spares the worker holding a batch that has already lost two leases: a third strike is, by
/// design, the poisoned-batch rule (a batch whose worker dies three times fails its job;
/// tested on its own), not a fault to survive.
fn kill_a_worker(
    args: &ChaosArgs,
    lab: &Lab,
    client: &Client,
    id: i64,
    workers: &mut [Proc],
    rng: &mut StdRng,
) -> Result<bool> {
    let Ok(list) = batches(client, id) else {
        return Ok(false);
    };
    let at_risk: Vec<String> = list
        .iter()
        .filter(|b| b.status == "leased" && b.failures >= 2)
        .filter_map(|b| b.worker.clone())
        .collect();
    let candidates: Vec<usize> = (0..workers.len())
        .filter(|&k| {
            !at_risk
                .iter()
                .any(|w| w.contains(&format!(":{}/", workers[k].0.id())))
        })
        .collect();
    if candidates.is_empty() {
        return Ok(false);
    }
    let k = candidates[rng.random_range(0..candidates.len())];
    workers[k].kill();
    workers[k] = lab.work(args.delay_ms, None)?;
    Ok(true)
}

/// The batch counts of the run under faults: batches, leases beyond the first, expiries.
fn count_batches(batch_list: &[BatchView], report: &mut ChaosReport) {
    report.batches = batch_list.len();
    report.re_leases = batch_list
        .iter()
        .map(|b| b.attempts as u64)
        .sum::<u64>()
        .saturating_sub(batch_list.len() as u64);
    report.expiries = batch_list.iter().map(|b| b.failures as u64).sum();
}

fn poison(args: &ChaosArgs, lab: &Lab, violations: &mut Vec<String>) -> Result<PoisonReport> {
    let seed = args.seed + 1_000;
    let batch_size = 2u32;
    let configs = 12u32;
    let poisoned = 5u64; // in the third batch (indices 4 and 5)
    let request = one_level_job(args.n, args.order, configs, args.phi, seed, batch_size);
    let db = lab.dir.join("poison.sqlite");
    let client = Client::new(&lab.url(), None);
    let _server = lab.serve(&db)?;
    let workers = args.workers.clamp(2, 4);
    let mut pool: Vec<Proc> = (0..workers)
        .map(|_| lab.work(0, Some((seed, poisoned))))
        .collect::<Result<_>>()?;
    let start = Instant::now();
    let id = client.submit(&request)?.id;
    let mut crashes = 0u32;
    let mut others_done: Option<f64> = None;
    let poisoned_first = poisoned / batch_size as u64 * batch_size as u64;
    let job = wait_terminal(&client, id, Duration::from_secs(args.timeout), || {
        for w in pool.iter_mut() {
            if w.exited() {
                crashes += 1;
                *w = lab.work(0, Some((seed, poisoned)))?;
            }
        }
        if others_done.is_none()
            && let Ok(list) = batches(&client, id)
            && list
                .iter()
                .filter(|b| b.first_index != poisoned_first)
                .all(|b| b.status == "done")
        {
            others_done = Some(start.elapsed().as_secs_f64());
        }
        Ok(())
    })?;
    let failed_after = start.elapsed().as_secs_f64();
    let list = batches(&client, id)?;
    drop(pool);
    let Some(bad) = list.iter().find(|b| b.first_index == poisoned_first) else {
        bail!("the poisoned batch is missing")
    };
    let others: Vec<&BatchView> = list.iter().filter(|b| b.id != bad.id).collect();
    let r = PoisonReport {
        batch_id: bad.id,
        status: bad.status.clone(),
        attempts: bad.attempts,
        failures: bad.failures,
        worker_crashes: crashes,
        job_status: job.status.as_str().to_string(),
        job_error: job.error.clone(),
        other_batches: others.len(),
        other_batches_done: others.iter().filter(|b| b.status == "done").count(),
        others_done_after_seconds: others_done,
        failed_after_seconds: failed_after,
    };
    if (r.status.as_str(), r.attempts, r.failures) != ("failed", 3, 3) {
        violations.push(format!(
            "the poisoned batch ended {} after {} attempts and {} failures (want failed, 3, 3)",
            r.status, r.attempts, r.failures
        ));
    }
    if job.status != JobStatus::Failed
        || !job
            .error
            .as_deref()
            .is_some_and(|e| e.contains(&format!("batch {}", bad.id)))
    {
        violations.push(format!(
            "the poisoned job is {} with error {:?}",
            r.job_status, r.job_error
        ));
    }
    if r.other_batches_done != r.other_batches {
        violations.push(format!(
            "only {} of the {} other batches were done: they stalled behind the poisoned one",
            r.other_batches_done, r.other_batches
        ));
    }
    if job.progress.done != (configs - batch_size) as u64 {
        violations.push(format!(
            "{} configurations merged, {} expected (all but the poisoned batch)",
            job.progress.done,
            configs - batch_size
        ));
    }
    if crashes < 3 {
        violations.push(format!(
            "only {crashes} worker crashes were seen for 3 attempts"
        ));
    }
    Ok(r)
}
