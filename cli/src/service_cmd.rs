//! The job service from the command line: `csm serve` (the server), `csm work` (a worker),
//! `csm run` (server, local workers and client in one process on an embedded SQLite file: the
//! README's main command), and `csm submit`, `csm status`, `csm wait` (clients of a remote
//! server).

use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_client::Client;
use csm_shared::service::{Estimate, JobRequest, JobStatus, JobView, LevelSpec, Summary};
use csm_worker::WorkerOptions;

use crate::embedded::{cores, runtime};

use csm_shared::args as parse;

/// When the logs have colours (`--color`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Color {
    Auto,
    Always,
    Never,
}

static COLOR: std::sync::OnceLock<Color> = std::sync::OnceLock::new();

pub(crate) fn set_color(color: Color) {
    let _ = COLOR.set(color);
}

/// Logs to stderr at `RUST_LOG` (else `default`). Colours as `--color` says; by default only
/// on a terminal and without `NO_COLOR`, so that log files stay plain text.
pub(crate) fn init_tracing(default: &str) {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| default.into());
    let ansi = match COLOR.get().copied().unwrap_or(Color::Auto) {
        Color::Always => true,
        Color::Never => false,
        Color::Auto => {
            std::io::stderr().is_terminal()
                && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
        }
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .try_init();
}

fn env_or(flag: Option<String>, var: &str) -> Option<String> {
    flag.or_else(|| std::env::var(var).ok())
        .filter(|s| !s.is_empty())
}

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on (a non-loopback address needs both tokens).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// SQLite file of the job store (created if missing).
    #[arg(long, default_value = "csm.sqlite")]
    db: PathBuf,
    /// Bearer token of clients (or CSM_CLIENT_TOKEN).
    #[arg(long)]
    client_token: Option<String>,
    /// Bearer token of workers (or CSM_WORKER_TOKEN).
    #[arg(long)]
    worker_token: Option<String>,
    /// Lease length in seconds (heartbeats extend it).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..=3600))]
    lease_seconds: u64,
}

/// `csm serve`: runs until SIGTERM or Ctrl-C.
pub fn run_serve(args: ServeArgs) -> Result<()> {
    init_tracing("info");
    let mut config = csm_server::ServerConfig::new(args.listen, args.db);
    config.client_token = env_or(args.client_token, "CSM_CLIENT_TOKEN");
    config.worker_token = env_or(args.worker_token, "CSM_WORKER_TOKEN");
    config.lease = Duration::from_secs(args.lease_seconds);
    config.upkeep_interval =
        Duration::from_millis((args.lease_seconds * 1000 / 4).clamp(100, 1000));
    let rt = runtime()?;
    rt.block_on(async move {
        let running = csm_server::start(config).await?;
        eprintln!("csm server listening on http://{}", running.addr);
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        tracing::info!("shutting down");
        running.shutdown().await?;
        Ok(())
    })
}

#[derive(Args, Debug)]
pub struct DbArgs {
    #[command(subcommand)]
    action: DbAction,
}

#[derive(clap::Subcommand, Debug)]
enum DbAction {
    /// A consistent online copy of the job store (safe while a server runs on it);
    /// `csm serve --db DEST` starts from the copy.
    Backup {
        /// The store to copy.
        #[arg(long, default_value = "csm.sqlite")]
        db: std::path::PathBuf,
        /// Where to write the copy (must not exist).
        dest: std::path::PathBuf,
    },
}

/// `csm db backup`.
pub fn run_db(args: DbArgs) -> Result<()> {
    let DbAction::Backup { db, dest } = args.action;
    if !db.exists() {
        anyhow::bail!("no job store at {}", db.display());
    }
    let rt = runtime()?;
    rt.block_on(async move {
        let store = csm_server::Store::open(&db).await?;
        store.backup(&dest).await?;
        store.close().await;
        eprintln!("backed up {} to {}", db.display(), dest.display());
        Ok(())
    })
}

#[derive(Args, Debug)]
pub struct WorkArgs {
    /// Server URL (or CSM_SERVER).
    #[arg(long)]
    server: Option<String>,
    /// Worker bearer token (or CSM_WORKER_TOKEN).
    #[arg(long)]
    token: Option<String>,
    /// Batches solved at once, and solver threads (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    threads: Option<u16>,
    /// Name recorded with each lease, 1 to 200 bytes (or CSM_WORKER_NAME; default HOST:PID).
    #[arg(long, value_parser = worker_name)]
    name: Option<String>,
    /// Exit (status 0) once the server has had nothing to hand out for this many seconds,
    /// 1 to 604800 (or CSM_MAX_IDLE; default: never).
    #[arg(long, value_name = "SECONDS", value_parser = max_idle)]
    max_idle: Option<u64>,
    /// Longest time one request to the server may take, in seconds (1 to 600): a server that
    /// accepts connections but never answers stalls the worker at most this long.
    #[arg(long, value_name = "SECONDS", default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=600))]
    request_timeout: u64,
    /// Longest wait between two retries while the server is unreachable, in seconds (1 to
    /// 3600; the waits double from 0.2 s, each drawn at random in its upper half).
    #[arg(long, value_name = "SECONDS", default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    backoff_cap: u64,
}

/// The longest `--name`: the server takes worker names of up to 256 bytes, and each solving
/// loop appends `/T` (its index) to the process's name.
const MAX_WORKER_NAME_BYTES: usize = 200;

/// The longest `--max-idle`: a week.
const MAX_IDLE_SECONDS: u64 = 7 * 24 * 3600;

/// `--name` / CSM_WORKER_NAME: 1 to 200 bytes, no control characters.
fn worker_name(s: &str) -> Result<String, String> {
    if s.is_empty() || s.len() > MAX_WORKER_NAME_BYTES {
        return Err(format!(
            "the worker name must be 1 to {MAX_WORKER_NAME_BYTES} bytes, got {}",
            s.len()
        ));
    }
    if s.chars().any(char::is_control) {
        return Err(format!(
            "the worker name must not contain control characters, got {s:?}"
        ));
    }
    Ok(s.to_string())
}

/// `--max-idle` / CSM_MAX_IDLE: whole seconds in 1..=604800.
fn max_idle(s: &str) -> Result<u64, String> {
    let n: u64 = s
        .trim()
        .parse()
        .map_err(|_| format!("expected whole seconds from 1 to {MAX_IDLE_SECONDS}, got {s:?}"))?;
    if !(1..=MAX_IDLE_SECONDS).contains(&n) {
        return Err(format!(
            "expected whole seconds from 1 to {MAX_IDLE_SECONDS} (a week), got {n}"
        ));
    }
    Ok(n)
}

/// A flag's value, else its environment variable's (checked by the flag's own parser, so the
/// two are refused with the same message).
fn flag_or_env<T>(
    flag: Option<T>,
    var: &str,
    parse: impl Fn(&str) -> Result<T, String>,
) -> Result<Option<T>> {
    if flag.is_some() {
        return Ok(flag);
    }
    match std::env::var(var) {
        Ok(v) if !v.is_empty() => parse(&v)
            .map(Some)
            .map_err(|e| anyhow::anyhow!("{var}: {e}")),
        _ => Ok(None),
    }
}

/// `csm work`: a worker until SIGTERM (which releases the batch in progress) or, with
/// `--max-idle`, until the server has had nothing to hand out for that long.
pub fn run_work(args: WorkArgs) -> Result<()> {
    init_tracing("info");
    let name = flag_or_env(args.name, "CSM_WORKER_NAME", worker_name)?;
    let idle = flag_or_env(args.max_idle, "CSM_MAX_IDLE", max_idle)?;
    let server =
        env_or(args.server, "CSM_SERVER").unwrap_or_else(|| "http://127.0.0.1:8080".to_string());
    let threads = args.threads.map_or_else(cores, |t| t as usize);
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global();
    let stop = csm_worker::stop_on_signals()?;
    let mut options = WorkerOptions::new(&server, env_or(args.token, "CSM_WORKER_TOKEN"), threads);
    if let Some(name) = name {
        options.name = name;
    }
    options.exit_when_idle = idle.map(Duration::from_secs);
    options.request_timeout = Duration::from_secs(args.request_timeout);
    options.backoff_cap = Duration::from_secs(args.backoff_cap);
    tracing::info!(server = %server, threads, name = %options.name, max_idle = ?idle, "worker started");
    let report = csm_worker::run(&options, Arc::clone(&stop))?;
    // The lease loops return on a signal (the stop flag) or, with --max-idle, when idle.
    match idle {
        Some(s) if !stop.load(Ordering::Relaxed) => {
            tracing::info!(?report, "no work for {s} s: exiting (--max-idle)")
        }
        _ => tracing::info!(?report, "stopped by a signal: exiting"),
    }
    Ok(())
}

/// A level `N:L:M[:tb][:rR]` (particles, order, configurations; `tb`: two-body corrections;
/// `rR`: an order-difference level against order R).
fn level(s: &str) -> Result<LevelSpec, String> {
    let parts: Vec<&str> = s.split(':').collect();
    let usage = || {
        format!(
            "expected N:L:M[:tb][:rR] (particles:order:configurations, two-body, reference order), got {s:?}"
        )
    };
    if !(3..=5).contains(&parts.len()) {
        return Err(usage());
    }
    let p = |v: &str, what: &str| {
        v.parse::<u32>()
            .map_err(|_| format!("{what} must be a non-negative integer, got {v:?}"))
    };
    let mut level = LevelSpec {
        n: p(parts[0], "N")?,
        order: p(parts[1], "L")?,
        configs: p(parts[2], "M")?,
        two_body: false,
        reference_order: None,
    };
    for extra in &parts[3..] {
        match *extra {
            "tb" if !level.two_body => level.two_body = true,
            r if r.starts_with('r') && level.reference_order.is_none() => {
                level.reference_order = Some(p(&r[1..], "R")?)
            }
            _ => return Err(usage()),
        }
    }
    Ok(level)
}

#[derive(Args, Debug, Clone)]
pub struct JobArgs {
    /// a/b in [0, 1].
    #[arg(long, value_parser = parse::unit_interval)]
    gamma: f64,
    /// kappa b in [0, inf].
    #[arg(long, value_parser = parse::non_negative_or_inf)]
    y: f64,
    /// Volume fraction in (0, 0.55].
    #[arg(long, value_parser = parse::positive)]
    phi: f64,
    /// Accuracy target: relative total error sqrt(stderr^2 + systematic^2)/|value| of every
    /// coefficient (the server runs a pilot plan and adds configurations until it is met;
    /// default 0.01).
    #[arg(long, value_parser = parse::positive, conflicts_with = "level")]
    target: Option<f64>,
    /// Per-coefficient targets overriding --target, e.g. `--targets dt=0.005,k=0.02`.
    #[arg(long, value_delimiter = ',', value_parser = coefficient_target, conflicts_with = "level")]
    targets: Vec<(String, f64)>,
    /// The coefficients the targets apply to (dt, dr, k, eta; default: all four, or those
    /// of --targets when only they are given).
    #[arg(long, value_delimiter = ',', conflicts_with = "level")]
    quantities: Vec<String>,
    /// With a target: the most base-level configurations the rounds may reach (default 1024).
    #[arg(long, conflicts_with = "level")]
    max_configs: Option<u32>,
    /// With a target: the most CPU seconds of solving the rounds may spend (default: no cap
    /// but --max-configs); the planner picks a plan predicted to fit.
    #[arg(long, conflicts_with = "level")]
    max_cpu_seconds: Option<f64>,
    /// An explicit level N:L:M[:tb][:rR] instead of a target (repeat for several): tb adds the
    /// two-body correction, rR makes it an order-difference level against order R (e.g.
    /// `--level 64:3:32:tb --level 64:5:4:tb:r3`).
    #[arg(long, value_parser = level)]
    level: Vec<LevelSpec>,
    /// Seed of the configuration streams (default: the state point's own, from gamma, y and
    /// phi, `csm_shared::seeds::point_seed`; recorded in the job).
    #[arg(long)]
    seed: Option<u64>,
    /// Configurations per batch (default: from the cost of one).
    #[arg(long)]
    batch_size: Option<u32>,
    /// Also compute the hydrodynamic function H(q), S(q) and D(q)/D0 up to |q| b = QMAX
    /// (default 12), with the peak H(q_m), Dc = K/S(0) and the generalized Stokes-Einstein
    /// ratio (`csm run` prints them and writes hq-JOB.csv and hq-JOB.svg next to the JSON).
    #[arg(long, value_name = "QMAX", num_args = 0..=1, default_missing_value = "12", value_parser = parse::positive)]
    hq: Option<f64>,
    /// With a target: compute the point even when the atlas already meets the target (by
    /// default such a job is answered from the atlas at once, with no configuration).
    #[arg(long, conflicts_with = "level")]
    compute: bool,
}

/// `q=t`: a coefficient's target.
fn coefficient_target(s: &str) -> Result<(String, f64), String> {
    let (q, t) = s
        .split_once('=')
        .ok_or_else(|| format!("expected coefficient=target (e.g. k=0.02), got {s:?}"))?;
    let t: f64 = t
        .parse()
        .map_err(|_| format!("{t:?} is not a number (in {s:?})"))?;
    Ok((q.to_string(), t))
}

impl JobArgs {
    fn request(&self) -> JobRequest {
        let plan = (!self.level.is_empty()).then(|| self.level.clone());
        let target = if plan.is_none() && (self.target.is_some() || self.targets.is_empty()) {
            Some(self.target.unwrap_or(0.01))
        } else {
            None
        };
        JobRequest {
            gamma: self.gamma,
            y: self.y,
            phi: self.phi,
            target,
            max_configs: self.max_configs,
            max_cpu_seconds: self.max_cpu_seconds,
            targets: (!self.targets.is_empty()).then(|| self.targets.iter().cloned().collect()),
            quantities: (!self.quantities.is_empty() || self.hq.is_some()).then(|| {
                let mut q = self.quantities.clone();
                if self.hq.is_some() {
                    q.push("H(q)".to_string());
                }
                q
            }),
            hq_qmax: self.hq,
            plan,
            seed: self.seed,
            batch_size: self.batch_size,
            compute: self.compute.then_some(true),
        }
    }
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    job: JobArgs,
    /// SQLite file of the embedded job store.
    #[arg(long, default_value = "csm.sqlite")]
    db: PathBuf,
    /// Local solver threads (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    threads: Option<u16>,
    /// Folder the JSON result is written to.
    #[arg(long, default_value = "csm-results")]
    out: PathBuf,
    /// Print the job as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// `csm run`: server, local workers and client in one process.
pub fn run_run(args: RunArgs) -> Result<()> {
    init_tracing("warn");
    let started = Instant::now();
    let threads = args.threads.map_or_else(cores, |t| t as usize);
    let service = crate::embedded::Embedded::start(&args.db, threads)?;
    let client = Client::new(&service.url, None);
    let outcome = (|| -> Result<JobView> {
        let submitted = client.submit(&args.job.request())?;
        if submitted.deduplicated {
            eprintln!(
                "job {} already in {} ({}): reusing it",
                submitted.id,
                args.db.display(),
                submitted.status.as_str()
            );
        }
        follow(&client, submitted.id, &service.stop, None)
    })();
    service.stop();
    let job = outcome?;
    print_job(&job, args.json)?;
    if job.status == JobStatus::Succeeded {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let path = args.out.join(format!("job-{}.json", job.id));
        std::fs::write(&path, serde_json::to_string_pretty(&job)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("result: {}", path.display());
        if let Some(hq) = &job.result.hq {
            let (csv, svg) = crate::hq_output::write(hq, &args.out, job.id)?;
            println!("H(q): {} and {}", csv.display(), svg.display());
        }
        eprintln!("done in {:.1} s", started.elapsed().as_secs_f64());
        Ok(())
    } else {
        bail!(
            "job {} {}: {}",
            job.id,
            job.status.as_str(),
            job.error.as_deref().unwrap_or("no error recorded")
        )
    }
}

/// Polls a job until it is terminal, drawing a progress bar on a terminal (log lines
/// otherwise). Returns early with an error when `stop` rises or `timeout` passes.
fn follow(
    client: &Client,
    id: i64,
    stop: &AtomicBool,
    timeout: Option<Duration>,
) -> Result<JobView> {
    let tty = std::io::stderr().is_terminal();
    let start = Instant::now();
    let mut last_line = Instant::now();
    loop {
        let job = client.job(id)?;
        let (done, total) = (job.progress.done, job.progress.total);
        let preparing = if job.progress.preparing > 0 {
            format!(
                ", {} batch(es) preparing two-body tables",
                job.progress.preparing
            )
        } else {
            String::new()
        };
        if tty {
            let width = 40;
            let filled = if total > 0 {
                (done as usize * width) / total as usize
            } else {
                0
            };
            eprint!(
                "\r[{}{}] {done}/{total} configurations{preparing}  {:.0} s  \x1b[K",
                "#".repeat(filled),
                ".".repeat(width - filled),
                start.elapsed().as_secs_f64()
            );
        } else if last_line.elapsed() >= Duration::from_secs(5) || job.status.is_terminal() {
            eprintln!(
                "job {id}: {} {done}/{total} configurations{preparing} after {:.0} s",
                job.status.as_str(),
                start.elapsed().as_secs_f64()
            );
            last_line = Instant::now();
        }
        if job.status.is_terminal() {
            if tty {
                eprintln!();
            }
            return Ok(job);
        }
        if stop.load(Ordering::Relaxed) {
            bail!(
                "interrupted: job {id} stays in the store and resumes when the same command is run again"
            );
        }
        if timeout.is_some_and(|t| start.elapsed() >= t) {
            bail!(
                "job {id} is still {} after {:.0} s",
                job.status.as_str(),
                start.elapsed().as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(250));
    }
}

fn est(e: &Estimate) -> String {
    let mut out = match e.stderr {
        Some(s) => format!("{:.6} ± {:.6}", e.value, s),
        None => format!("{:.6}", e.value),
    };
    match (e.systematic, e.finite_size_residual) {
        (Some(sys), Some(r)) if r > 0.0 => {
            out += &format!(" (systematic ± {sys:.6}, of which finite-size residual {r:.6})")
        }
        (Some(sys), _) => out += &format!(" (systematic ± {sys:.6})"),
        _ => {}
    }
    if let Some(fs) = e.finite_size {
        out += &format!(" [finite-size term {fs:+.6} included]");
    }
    if let (Some(total), Some(target), Some(met)) = (e.total, e.target, e.met) {
        out += &format!(
            " total {:.2} % of target {:.2} %: {}",
            100.0 * total / e.value.abs(),
            100.0 * target,
            if met { "met" } else { "NOT met" }
        );
    }
    out
}

fn summ(s: &Option<Summary>) -> String {
    match s {
        Some(s) => est(&Estimate {
            value: s.mean,
            stderr: s.stderr,
            systematic: None,
            finite_size: None,
            finite_size_residual: None,
            dof: None,
            total: None,
            target: None,
            met: None,
        }),
        None => "-".to_string(),
    }
}

/// The results table (or the job as JSON).
fn print_job(job: &JobView, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(job)?);
        return Ok(());
    }
    let s = &job.spec;
    println!(
        "job {}: {} (gamma = {}, y = {}, phi = {}, seed {})",
        job.id,
        job.status.as_str(),
        s.gamma,
        s.y,
        s.phi,
        s.seed
    );
    if let Some(by) = &s.answered_by {
        println!(
            "answered from the {by}: no configuration computed (--compute computes the point)"
        );
    } else {
        // Order-difference levels show `L-R`: their columns are X(L) - X(R); `+2b`: two-body.
        println!(
            "  {:>4} {:>6} {:>8}  {:>22} {:>22} {:>22} {:>22}",
            "N", "L", "configs", "Dt/D0t", "Dr/D0r", "K", "eta_inf/eta0"
        );
    }
    for (l, p) in job.result.levels.iter().zip(&job.progress.levels) {
        let spec = &l.level;
        let order = match spec.reference_order {
            Some(r) => format!("{}-{r}", spec.order),
            None => spec.order.to_string(),
        } + if spec.two_body { "+2b" } else { "" };
        println!(
            "  {:>4} {:>6} {:>8}  {:>22} {:>22} {:>22} {:>22}",
            spec.n,
            order,
            format!("{}/{}", p.done, spec.configs),
            summ(&l.dt),
            summ(&l.dr),
            summ(&l.k),
            summ(&l.eta)
        );
    }
    if let Some(p) = &s.planner {
        println!("plan: {}", p.reason);
        println!(
            "  {:>4} {:>7} {:>14} {:>10} {:>5}  predicted total error per coefficient",
            "N", "L", "configs", "CPU s", "meets"
        );
        for (i, a) in p.alternatives.iter().enumerate() {
            let errors: Vec<String> = a
                .errors
                .iter()
                .map(|(q, e)| format!("{q} {:.2} %", 100.0 * e.total))
                .collect();
            println!(
                "{} {:>4} {:>7} {:>14} {:>10.1} {:>5}  {}",
                if i == p.chosen { '*' } else { ' ' },
                a.n,
                format!("{}->{}", a.base_order, a.high_order),
                format!("{}/{}", a.base_configs, a.series_configs),
                a.cpu_seconds,
                if a.meets_target { "yes" } else { "no" },
                errors.join(", ")
            );
        }
        println!(
            "  (predictions from the error tables at {})",
            p.table_particle
        );
    }
    if let (Some(c), Some(x)) = (&job.result.coefficients, &job.result.extrapolation) {
        println!("coefficients ({}):", x.note);
        println!("  Dt/D0t       = {}", est(&c.dt));
        println!("  Dr/D0r       = {}", est(&c.dr));
        println!("  K            = {}", est(&c.k));
        if let Some(eta) = &c.eta {
            println!("  eta_inf/eta0 = {}", est(eta));
        }
        for w in &x.warnings {
            println!("  warning: {w}");
        }
        if let Some(why) = &x.stopping {
            println!("  stopped: {why}");
        }
    }
    if let Some(hq) = &job.result.hq {
        crate::hq_output::print(hq);
    }
    if let Some(e) = &job.error {
        println!("error: {e}");
    }
    crate::fleet_output::print(&job.result.provenance);
    Ok(())
}

#[derive(Args, Debug)]
pub struct RemoteArgs {
    /// Server URL (or CSM_SERVER; default http://127.0.0.1:8080).
    #[arg(long)]
    server: Option<String>,
    /// Client bearer token (or CSM_CLIENT_TOKEN).
    #[arg(long)]
    token: Option<String>,
}

impl RemoteArgs {
    fn client(&self) -> Client {
        let server = env_or(self.server.clone(), "CSM_SERVER")
            .unwrap_or_else(|| "http://127.0.0.1:8080".to_string());
        Client::new(&server, env_or(self.token.clone(), "CSM_CLIENT_TOKEN"))
    }
}

#[derive(Args, Debug)]
pub struct SubmitArgs {
    #[command(flatten)]
    remote: RemoteArgs,
    #[command(flatten)]
    job: JobArgs,
    /// Print the answer as JSON.
    #[arg(long)]
    json: bool,
}

/// `csm submit`: prints the job id (an identical job's id if one exists).
pub fn run_submit(args: SubmitArgs) -> Result<()> {
    let r = args.remote.client().submit(&args.job.request())?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("{}", r.id);
        eprintln!(
            "job {} {}{}",
            r.id,
            r.status.as_str(),
            if r.deduplicated {
                " (an identical job existed)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    remote: RemoteArgs,
    /// Job id (none: list the latest jobs).
    id: Option<i64>,
    #[arg(long)]
    json: bool,
}

/// `csm status [ID]`.
pub fn run_status(args: StatusArgs) -> Result<()> {
    let client = args.remote.client();
    match args.id {
        Some(id) => print_job(&client.job(id)?, args.json),
        None => {
            let list = client.jobs("?limit=50")?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&list)?);
            } else {
                for j in &list.results {
                    println!(
                        "{:>6}  {:<9}  gamma = {}, y = {}, phi = {}  {}/{}",
                        j.id,
                        j.status.as_str(),
                        j.spec.gamma,
                        j.spec.y,
                        j.spec.phi,
                        j.progress.done,
                        j.progress.total
                    );
                }
            }
            Ok(())
        }
    }
}

#[derive(Args, Debug)]
pub struct WaitArgs {
    #[command(flatten)]
    remote: RemoteArgs,
    /// Job id.
    id: i64,
    /// Give up after this many seconds.
    #[arg(long)]
    timeout: Option<u64>,
    #[arg(long)]
    json: bool,
}

/// `csm wait ID`: follows a job to its end and prints its results; fails unless it succeeded.
pub fn run_wait(args: WaitArgs) -> Result<()> {
    let client = args.remote.client();
    let stop = csm_worker::stop_on_signals()?;
    let job = follow(
        &client,
        args.id,
        &stop,
        args.timeout.map(Duration::from_secs),
    )?;
    print_job(&job, args.json)?;
    if job.status != JobStatus::Succeeded {
        bail!("job {} {}", job.id, job.status.as_str());
    }
    Ok(())
}
