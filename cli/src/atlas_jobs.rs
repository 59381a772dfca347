//! Many jobs on the service, shared by `csm atlas build`, `csm atlas validate` and
//! `csm coverage --job-target`: where they run (`--server` or an embedded server), the request
//! of an atlas node's state point at the nodes' targets, and following many jobs to their end.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_client::Client;
use csm_shared::service::{JobRequest, JobStatus, JobView};

/// Where the jobs run: a server, or the embedded one.
#[derive(Args, Debug)]
pub struct ServiceArgs {
    /// Server URL: its workers compute the jobs (default: an embedded server on `--db` with
    /// local workers).
    #[arg(long)]
    pub server: Option<String>,
    /// Client bearer token (or CSM_CLIENT_TOKEN).
    #[arg(long)]
    pub token: Option<String>,
    /// SQLite file of the embedded server (default: the command's own, csm-atlas.sqlite for
    /// the atlas, csm-coverage.sqlite for coverage).
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Local solver threads of the embedded server (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub threads: Option<u16>,
}

/// The largest volume fraction at which a node's K is computed to the published 1 %.
pub const K_PUBLISHED_PHI_MAX: f64 = 0.25;

/// The largest volume fraction of the atlas's nodes at the full targets
/// (`NodeGrid::of_record().phis`): a node or held-out point beyond it lies in the dense band.
pub const NODE_PHI_MAX: f64 = 0.45;

/// The per-coefficient targets of a node at `phi`: the accuracy at which the published tables
/// quote D_t, D_r and eta_inf (0.5 %) relaxed to 1 %, so that the 200 nodes fit a working day
/// of two cores; K at its published 1 % up to [`K_PUBLISHED_PHI_MAX`], where configurations
/// are cheap and K scatters most (about 7 % per configuration at N = 27, so that 2 % nodes
/// left the atlas's K short of 2 % on held-out points), and at 2 % beyond. Beyond
/// [`NODE_PHI_MAX`] (the dense band's nodes and held-out points) 3 % and K 5 %: at 3 % the
/// held-out jobs of the dense band took 2 to 207 solver seconds (N = 27 to 125), and the hard
/// sphere at phi 0.5 about 330 (N = 125 to L = 5), which a percent would make most of an
/// hour; the atlas keeps those nodes out of its answers below the band
/// (`AtlasFile::dense_from`).
pub fn node_targets(phi: f64) -> BTreeMap<String, f64> {
    let (d, k) = if phi <= K_PUBLISHED_PHI_MAX {
        (0.01, 0.01)
    } else if phi <= NODE_PHI_MAX {
        (0.01, 0.02)
    } else {
        (0.03, 0.05)
    };
    [("dt", d), ("dr", d), ("k", k), ("eta", d)]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

/// The cap on a node job's base-level configurations.
pub const NODE_MAX_CONFIGS: u32 = 256;

/// A client of the service the jobs run on, and what stops following them.
pub struct Service {
    pub client: Client,
    pub stop: std::sync::Arc<AtomicBool>,
    pub label: String,
    embedded: Option<crate::embedded::Embedded>,
}

impl Service {
    /// Opens the server of `args`, or an embedded one on `args.db` (else `default_db`).
    pub fn open(args: &ServiceArgs, default_db: &str) -> Result<Service> {
        match &args.server {
            Some(url) => Ok(Service {
                client: Client::new(
                    url,
                    args.token
                        .clone()
                        .or_else(|| std::env::var("CSM_CLIENT_TOKEN").ok()),
                ),
                stop: csm_worker::stop_on_signals()?,
                label: url.clone(),
                embedded: None,
            }),
            None => {
                let threads = args
                    .threads
                    .map_or_else(crate::embedded::cores, |t| t as usize);
                let db = args.db.clone().unwrap_or_else(|| PathBuf::from(default_db));
                let e = crate::embedded::Embedded::start(&db, threads)?;
                Ok(Service {
                    client: Client::new(&e.url, None),
                    stop: std::sync::Arc::clone(&e.stop),
                    label: format!("embedded ({})", db.display()),
                    embedded: Some(e),
                })
            }
        }
    }

    pub fn close(self) {
        if let Some(e) = self.embedded {
            e.stop();
        }
    }
}

/// A request at one state point with the given seed and a computation asked for (not an
/// atlas answer), everything else at its default: the caller sets the target.
pub fn computed_request(gamma: f64, y: f64, phi: f64, seed: u64) -> JobRequest {
    JobRequest {
        gamma,
        y,
        phi,
        target: None,
        targets: None,
        quantities: None,
        max_configs: None,
        max_cpu_seconds: None,
        hq_qmax: None,
        plan: None,
        seed: Some(seed),
        batch_size: None,
        compute: Some(true),
    }
}

/// A target job at one state point with the nodes' targets there and the given seed.
pub fn point_request(gamma: f64, y: f64, phi: f64, seed: u64) -> JobRequest {
    targeted_request(gamma, y, phi, seed, node_targets(phi))
}

/// A target job at one state point with the given per-coefficient targets and seed, at most
/// [`NODE_MAX_CONFIGS`] base configurations.
pub fn targeted_request(
    gamma: f64,
    y: f64,
    phi: f64,
    seed: u64,
    targets: BTreeMap<String, f64>,
) -> JobRequest {
    JobRequest {
        targets: Some(targets),
        max_configs: Some(NODE_MAX_CONFIGS),
        ..computed_request(gamma, y, phi, seed)
    }
}

/// The published tables' accuracy as per-coefficient targets (`reproduce::published_accuracy`:
/// Dt, Dr and eta_inf 0.5 %, K 1 %).
pub fn published_targets() -> BTreeMap<String, f64> {
    csm_models::Quantity::ALL
        .into_iter()
        .map(|q| {
            let accuracy = crate::reproduce::published_accuracy(q.name());
            (q.key().to_string(), accuracy)
        })
        .collect()
}

/// Submits the atlas jobs of `points` (`(gamma, y, phi, seed)`, [`point_request`]) and calls
/// `finished` with each succeeded job as it ends; prints progress. Returns the failed jobs'
/// messages.
pub fn run_jobs(
    service: &Service,
    points: &[(f64, f64, f64, u64)],
    finished: impl FnMut(usize, &JobView) -> Result<()>,
) -> Result<Vec<String>> {
    let requests: Vec<JobRequest> = points
        .iter()
        .map(|&(g, y, phi, seed)| point_request(g, y, phi, seed))
        .collect();
    run_requests(service, &requests, finished)
}

/// Submits `requests` (an identical request resumes its stored job) and calls `finished` with
/// each succeeded job as it ends; prints progress. Returns the failed jobs' messages.
pub fn run_requests(
    service: &Service,
    requests: &[JobRequest],
    mut finished: impl FnMut(usize, &JobView) -> Result<()>,
) -> Result<Vec<String>> {
    let mut pending: Vec<(usize, i64)> = Vec::new();
    for (i, q) in requests.iter().enumerate() {
        let r = service
            .client
            .submit(q)
            .with_context(|| format!("submitting gamma {}, y {}, phi {}", q.gamma, q.y, q.phi))?;
        pending.push((i, r.id));
    }
    let total = pending.len();
    let start = Instant::now();
    let mut last = Instant::now();
    let mut failures = Vec::new();
    while !pending.is_empty() {
        let mut still = Vec::new();
        for &(i, id) in &pending {
            let job = service.client.job(id)?;
            if !job.status.is_terminal() {
                still.push((i, id));
                continue;
            }
            if job.status == JobStatus::Succeeded {
                finished(i, &job)?;
            } else {
                let q = &requests[i];
                failures.push(format!(
                    "job {id} (gamma {}, y {}, phi {}) {}: {}",
                    q.gamma,
                    q.y,
                    q.phi,
                    job.status.as_str(),
                    job.error.as_deref().unwrap_or("no error recorded")
                ));
            }
        }
        pending = still;
        if last.elapsed() >= Duration::from_secs(10) || pending.is_empty() {
            eprintln!(
                "{}/{total} jobs finished after {:.0} s ({} failed)",
                total - pending.len(),
                start.elapsed().as_secs_f64(),
                failures.len()
            );
            last = Instant::now();
        }
        if service.stop.load(Ordering::Relaxed) {
            bail!("interrupted: the jobs stay on the server; the same command resumes them");
        }
        if !pending.is_empty() {
            std::thread::sleep(Duration::from_millis(500));
        }
    }
    Ok(failures)
}

/// Writes `file` to `path` through a temporary file in the same folder (a crash leaves the
/// old file or the new one, never half of one).
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = tempfile::NamedTempFile::new_in(dir)?;
    std::fs::write(tmp.path(), text)?;
    tmp.persist(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
