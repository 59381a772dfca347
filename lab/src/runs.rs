//! What the lab's runs share: a one-level job, its batches, waiting for it to end, a run
//! compared against the fault-free run of the same job, and the server's counters.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use csm_client::Client;
use csm_shared::service::{
    BatchView, ConfigObservables, JobRequest, JobStatus, JobView, LevelSpec, Partial,
};

/// A job of one level: `configs` configurations of `n` particles at multipole `order`, volume
/// fraction `phi`, configuration seed `seed`, `batch_size` configurations per batch.
pub fn one_level_job(
    n: u32,
    order: u32,
    configs: u32,
    phi: f64,
    seed: u64,
    batch_size: u32,
) -> JobRequest {
    JobRequest {
        hq_qmax: None,
        gamma: 0.9,
        y: 10.0,
        phi,
        target: None,
        max_configs: None,
        max_cpu_seconds: None,
        targets: None,
        quantities: None,
        plan: Some(vec![LevelSpec {
            n,
            order,
            configs,
            two_body: false,
            reference_order: None,
        }]),
        seed: Some(seed),
        batch_size: Some(batch_size),
        compute: None,
    }
}

/// The batches of job `id`.
pub fn batches(client: &Client, id: i64) -> Result<Vec<BatchView>> {
    let (_, text) = client.raw("GET", &format!("/v1/jobs/{id}/batches"), None)?;
    Ok(serde_json::from_str(&text)?)
}

/// The relative difference of two values (0 when equal).
pub fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
    }
}

/// Polls until the job is terminal (a server that is down is waited for).
pub fn wait_terminal(
    client: &Client,
    id: i64,
    timeout: Duration,
    mut tick: impl FnMut() -> Result<()>,
) -> Result<JobView> {
    let start = Instant::now();
    loop {
        if let Ok(job) = client.job(id)
            && job.status.is_terminal()
        {
            return Ok(job);
        }
        if start.elapsed() > timeout {
            bail!("job {id} did not finish within {} s", timeout.as_secs());
        }
        tick()?;
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The value of a counter in a Prometheus text page.
pub fn metric(page: &str, name: &str) -> Option<f64> {
    page.lines().find_map(|l| {
        l.strip_prefix(name)
            .and_then(|rest| rest.strip_prefix(' '))
            .and_then(|v| v.trim().parse().ok())
    })
}

/// A run of a job against its fault-free run: the job succeeded, every batch is done, the
/// stored configurations are exactly `0..M` (each merged once: the merged counts and means are
/// those of the stored rows), and every configuration's values and every merged mean and
/// standard error equal the fault-free ones to 1e-12 relative. Pushes each violation to `v`;
/// the largest relative difference found.
pub fn compare(
    reference: &JobView,
    reference_rows: &[ConfigObservables],
    job: &JobView,
    rows: &[ConfigObservables],
    batch_list: &[BatchView],
    v: &mut Vec<String>,
) -> f64 {
    let mut worst = 0.0f64;
    if job.status != JobStatus::Succeeded {
        v.push(format!(
            "the job is {} ({:?})",
            job.status.as_str(),
            job.error
        ));
        return worst;
    }
    let m = job.spec.plan[0].configs as usize;
    if rows.len() != m || rows.iter().enumerate().any(|(i, c)| c.index != i as u64) {
        v.push(format!(
            "stored configurations are not exactly 0..{m} ({} rows)",
            rows.len()
        ));
    }
    if reference_rows.len() != rows.len() {
        v.push(format!(
            "{} configurations in this run, {} in the fault-free run",
            rows.len(),
            reference_rows.len()
        ));
    }
    for (a, b) in reference_rows.iter().zip(rows) {
        for (name, x, y) in [
            ("dt", a.dt, b.dt),
            ("dr", a.dr, b.dr),
            ("k", a.k, b.k),
            ("eta", a.eta.unwrap_or(0.0), b.eta.unwrap_or(0.0)),
        ] {
            let d = rel(x, y);
            worst = worst.max(d);
            if d > 1e-12 {
                v.push(format!(
                    "configuration {}: {name} {y} vs {x} fault-free",
                    b.index
                ));
            }
        }
    }
    let (lr, lc) = (&reference.result.levels[0], &job.result.levels[0]);
    let direct = Partial::of(rows);
    for (name, r, c, d) in [
        ("dt", lr.dt, lc.dt, direct.dt),
        ("dr", lr.dr, lc.dr, direct.dr),
        ("k", lr.k, lc.k, direct.k),
        ("eta", lr.eta, lc.eta, direct.eta.unwrap_or_default()),
    ] {
        let (Some(r), Some(c)) = (r, c) else {
            v.push(format!("{name}: missing summary"));
            continue;
        };
        // Counted once: the merged count and mean are those of the stored rows.
        if c.count != m as u64 || d.count != m as u64 || rel(c.mean, d.mean) > 1e-12 {
            v.push(format!(
                "{name}: merged count {} / mean {} but {} stored rows with mean {}",
                c.count, c.mean, d.count, d.mean
            ));
        }
        for (what, x, y) in [
            ("mean", r.mean, c.mean),
            ("stderr", r.stderr.unwrap_or(0.0), c.stderr.unwrap_or(0.0)),
        ] {
            let d = rel(x, y);
            worst = worst.max(d);
            if d > 1e-12 {
                v.push(format!(
                    "{name} {what}: {y} vs {x} fault-free (relative {d:.2e})"
                ));
            }
        }
    }
    if let Some(b) = batch_list.iter().find(|b| b.status != "done") {
        v.push(format!("batch {} is {}", b.id, b.status));
    }
    worst
}

/// Fails a run that found problems, listing them one per line (`what`: "the chaos run").
pub fn no_problems(what: &str, problems: &[String]) -> anyhow::Result<()> {
    if problems.is_empty() {
        return Ok(());
    }
    anyhow::bail!(
        "{what} found {} problem(s):\n  {}",
        problems.len(),
        problems.join("\n  ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_prometheus_counters() {
        let page = "# HELP x\ncsm_results_accepted_total 12\ncsm_results_accepted_total_other 3\n";
        assert_eq!(metric(page, "csm_results_accepted_total"), Some(12.0));
        assert_eq!(metric(page, "missing"), None);
    }
}
