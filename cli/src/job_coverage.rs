//! `csm coverage --job-target T`: coverage of what users get. Instead of a fixed scheme, the
//! planner's own target job (`{"target": T, "seed": s, "compute": true}`) runs through the
//! service on each seed, rounds and stopping included, and its reported standard errors are
//! tested against the seeds' scatter exactly as `csm coverage` tests a scheme's
//! (`csm_models::stats::coverage`). The systematic error is the same on every seed by
//! design, so it must not show in the scatter; the table also says how often the reported
//! total error covers a seed's distance from the mean of the others, and the spread of the
//! configuration counts and CPU seconds the rounds chose.
//!
//! Writes `OUT/job-coverage.csv` (one row per point and coefficient) and
//! `OUT/job-seeds.csv` (every seed's coefficients, counts and cost), and prints the table.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};
use csm_models::Quantity;
use csm_models::stats::{Coverage, coverage};
use csm_shared::service::{Estimate, JobRequest, JobView, Plan};

use crate::atlas_jobs::{Service, ServiceArgs, computed_request, run_requests};

/// One seed's job as the table needs it.
struct SeedJob {
    seed: u64,
    coefficients: [Option<Estimate>; 4],
    base_configs: u64,
    cpu_seconds: f64,
}

/// The request of one seed: the target job a user submits, with a computation asked for.
fn request(gamma: f64, y: f64, phi: f64, target: f64, seed: u64) -> JobRequest {
    JobRequest {
        target: Some(target),
        ..computed_request(gamma, y, phi, seed)
    }
}

fn seed_job(seed: u64, job: &JobView) -> Result<SeedJob> {
    let c = job
        .result
        .coefficients
        .as_ref()
        .with_context(|| format!("job {} (seed {seed}) has no coefficients", job.id))?;
    // The precision scheme's base level, the one rule that picks it.
    let base = job
        .spec
        .plan
        .base_level()
        .and_then(|b| job.result.levels.get(b))
        .map_or(0, |l| l.configs);
    Ok(SeedJob {
        seed,
        coefficients: [Some(c.dt), Some(c.dr), Some(c.k), c.eta],
        base_configs: base,
        cpu_seconds: job.result.solve_seconds(),
    })
}

/// Runs `seeds` seeds (from `first_seed`) of the target job at each point and writes the
/// tables under `out`.
pub fn run(
    points: &[(f64, f64, f64)],
    seeds: u64,
    first_seed: u64,
    target: f64,
    service_args: &ServiceArgs,
    out: &Path,
) -> Result<()> {
    if !(target.is_finite() && target > 0.0 && target < 1.0) {
        bail!("--job-target must be a relative error in (0, 1), got {target}");
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let service = Service::open(service_args, "csm-coverage.sqlite")?;
    let seeds_path = out.join("job-seeds.csv");
    let mut seeds_csv = std::fs::File::create(&seeds_path)
        .with_context(|| format!("writing {}", seeds_path.display()))?;
    writeln!(
        seeds_csv,
        "gamma,y,phi,target,seed,quantity,value,stderr,dof,systematic,total,met,base_configs,cpu_seconds"
    )?;
    let path = out.join("job-coverage.csv");
    let mut csv =
        std::fs::File::create(&path).with_context(|| format!("writing {}", path.display()))?;
    writeln!(
        csv,
        "gamma,y,phi,target,quantity,{},mean_total,within_total,met,base_configs_min,base_configs_max,cpu_seconds_mean",
        Coverage::CSV_HEADER
    )?;
    println!(
        "coverage of the planner's target job (target {target}, computed, rounds included) on {}, seeds {first_seed}..{}",
        service.label,
        first_seed + seeds - 1
    );
    println!(
        "{:>22} {:>4} {:>10} {:>10} {:>8} {:>8} {:>9} {:>9} {:>6} {:>6} {:>8} {:>8}",
        "point",
        "q",
        "mean",
        "stderr",
        "scatter",
        "chi2/dof",
        "p",
        "p_t",
        "1 se",
        "2 se",
        "total",
        "in total"
    );
    for &(gamma, y, phi) in points {
        let requests: Vec<JobRequest> = (0..seeds)
            .map(|r| request(gamma, y, phi, target, first_seed + r))
            .collect();
        let mut jobs: Vec<Option<SeedJob>> = (0..seeds).map(|_| None).collect();
        let failures = run_requests(&service, &requests, |i, job| {
            jobs[i] = Some(seed_job(first_seed + i as u64, job)?);
            Ok(())
        })?;
        if !failures.is_empty() {
            bail!(
                "{} of {seeds} jobs failed: {}",
                failures.len(),
                failures.join("; ")
            );
        }
        let jobs: Vec<SeedJob> = jobs.into_iter().flatten().collect();
        for j in &jobs {
            for (i, name) in Quantity::ALL.map(Quantity::name).into_iter().enumerate() {
                let Some(e) = &j.coefficients[i] else {
                    continue;
                };
                writeln!(
                    seeds_csv,
                    "{gamma},{y},{phi},{target},{},{name},{},{},{},{},{},{},{},{}",
                    j.seed,
                    e.value,
                    e.stderr.unwrap_or(f64::NAN),
                    e.dof.unwrap_or(f64::INFINITY),
                    e.systematic.unwrap_or(f64::NAN),
                    e.total.unwrap_or(f64::NAN),
                    e.met.map_or("", |m| if m { "true" } else { "false" }),
                    j.base_configs,
                    j.cpu_seconds
                )?;
            }
        }
        let configs = jobs.iter().map(|j| j.base_configs);
        let (configs_min, configs_max) = (configs.clone().min(), configs.max());
        let cpu_mean = jobs.iter().map(|j| j.cpu_seconds).sum::<f64>() / jobs.len() as f64;
        for (i, name) in Quantity::ALL.map(Quantity::name).into_iter().enumerate() {
            let label = format!("{gamma}:{y}:{phi}");
            let estimates: Vec<&Estimate> = jobs
                .iter()
                .filter_map(|j| j.coefficients[i].as_ref())
                .collect();
            let with_dof: Vec<(f64, f64, f64)> = estimates
                .iter()
                .filter_map(|e| Some((e.value, e.stderr?, e.dof.unwrap_or(f64::INFINITY))))
                .collect();
            let Some(c) = coverage(&with_dof) else {
                println!("{label:>22} {name:>4} not tested: no statistical error on some seed");
                continue;
            };
            // The total error against each seed's distance from the mean of the others.
            let totals: Vec<f64> = estimates.iter().filter_map(|e| e.total).collect();
            let mean_total = totals.iter().sum::<f64>() / totals.len().max(1) as f64;
            let sum: f64 = estimates.iter().map(|e| e.value).sum();
            let r = estimates.len() as f64;
            let within_total = estimates
                .iter()
                .filter(|e| {
                    let others = (sum - e.value) / (r - 1.0);
                    e.total.is_some_and(|t| (e.value - others).abs() <= t)
                })
                .count() as f64
                / r;
            let met = estimates.iter().filter(|e| e.met == Some(true)).count();
            println!(
                "{label:>22} {name:>4} {:>10.6} {:>10.2e} {:>8.2} {:>8.2} {:>9.2e} {:>9.2e} {:>6.2} {:>6.2} {:>8.2e} {:>8.2}",
                c.mean,
                c.reported,
                c.scatter_over_reported,
                c.chi2 / c.dof as f64,
                c.p,
                c.p_t,
                c.within_1,
                c.within_2,
                mean_total,
                within_total
            );
            writeln!(
                csv,
                "{gamma},{y},{phi},{target},{name},{},{mean_total},{within_total},{met},{},{},{cpu_mean}",
                c.csv_fields(),
                configs_min.unwrap_or(0),
                configs_max.unwrap_or(0)
            )?;
        }
        println!(
            "{:>22} base configurations {}..{}, mean {cpu_mean:.1} solver CPU s per job",
            "",
            configs_min.unwrap_or(0),
            configs_max.unwrap_or(0)
        );
    }
    service.close();
    println!("wrote {} and {}", path.display(), seeds_path.display());
    Ok(())
}
