//! `csm bench planner`: the cost of accuracy on demand. For every scene and target it runs
//! `csm run --target T` (this binary, a fresh job store, local workers; the two-body tables
//! from the disk cache once built) and records the CPU seconds of the run, the plan the rounds
//! reached, and per coefficient the achieved total error, whether the target was met, and
//! the deviation from the published value. Writes `OUT/planner.csv` and
//! `OUT/planner.svg` (CPU seconds against the largest relative total error of the four
//! coefficients, one line per scene). Timings are printed and recorded, never asserted.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use csm_shared::service::{Estimate, JobView};

use crate::figures::{Axes, Series, chart};
use crate::reproduce::{Point, published, published_accuracy};

/// CPU seconds (user + system) of the waited-for child processes so far.
fn children_cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given and nothing else.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) } != 0 {
        return f64::NAN;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

fn parse_scene(s: &str) -> Result<(f64, f64, f64)> {
    let f: Vec<&str> = s.split(':').collect();
    let [g, y, p] = f[..] else {
        bail!("a scene is gamma:y:phi, got {s:?}")
    };
    let num = |v: &str| -> Result<f64> {
        if v == "inf" {
            Ok(f64::INFINITY)
        } else {
            v.parse().with_context(|| format!("{v:?} in scene {s:?}"))
        }
    };
    Ok((num(g)?, num(y)?, num(p)?))
}

pub fn run(scenes: &[String], targets: &[f64], threads: Option<u16>, out: &Path) -> Result<()> {
    let exe = std::env::current_exe().context("locating the csm binary")?;
    let table = published()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv_path = out.join("planner.csv");
    let mut csv = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("writing {}", csv_path.display()))?;
    csv.write_record([
        "gamma",
        "y",
        "phi",
        "target",
        "cpu_seconds",
        "wall_seconds",
        "base_configs",
        "series_configs",
        "quantity",
        "value",
        "stderr",
        "systematic",
        "total_relative",
        "met",
        "published",
        "deviation_relative",
        "within_published_accuracy_plus_2_total",
        "stopping",
    ])?;
    let mut series = Vec::new();
    println!(
        "{:>14} {:>7} {:>9} {:>8} {:>7} {:>10} {:>5}  deviations from the published values",
        "scene", "target", "CPU s", "wall s", "M/Md", "max total", "met"
    );
    for (colour, scene) in scenes.iter().enumerate() {
        let (gamma, y, phi) = parse_scene(scene)?;
        let mut points = Vec::new();
        for &target in targets {
            let dir = tempfile::tempdir()?;
            let results = dir.path().join("results");
            let mut cmd = Command::new(&exe);
            cmd.args(["run", "--gamma", &gamma.to_string(), "--y"])
                .arg(if y.is_infinite() {
                    "inf".to_string()
                } else {
                    y.to_string()
                })
                .args(["--phi", &phi.to_string(), "--target", &target.to_string()])
                .arg("--db")
                .arg(dir.path().join("jobs.sqlite"))
                .arg("--out")
                .arg(&results);
            if let Some(t) = threads {
                cmd.args(["--threads", &t.to_string()]);
            }
            let cpu0 = children_cpu_seconds();
            let t0 = Instant::now();
            let run = cmd.output().context("running csm run")?;
            let wall = t0.elapsed().as_secs_f64();
            let cpu = children_cpu_seconds() - cpu0;
            if !run.status.success() {
                bail!(
                    "csm run at {scene}, target {target} failed:\n{}",
                    String::from_utf8_lossy(&run.stderr)
                );
            }
            let path: PathBuf = results.join("job-1.json");
            let job: JobView = serde_json::from_str(
                &std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {}", path.display()))?,
            )
            .with_context(|| format!("parsing {}", path.display()))?;
            let Some(c) = &job.result.coefficients else {
                bail!("{scene}, target {target}: no coefficients");
            };
            let stopping = job
                .result
                .extrapolation
                .as_ref()
                .and_then(|x| x.stopping.clone())
                .unwrap_or_default();
            let base = job.spec.plan.first().map_or(0, |l| l.configs);
            let md = job.spec.plan.get(1).map_or(0, |l| l.configs);
            let named: [(&str, Option<&Estimate>); 4] = [
                ("Dt", Some(&c.dt)),
                ("Dr", Some(&c.dr)),
                ("K", Some(&c.k)),
                ("eta", c.eta.as_ref()),
            ];
            let mut worst = 0.0f64;
            let mut all_met = true;
            let mut deviations = Vec::new();
            for (q, e) in named {
                let Some(e) = e else { continue };
                let total = e.total.unwrap_or(f64::NAN);
                let relative = total / e.value.abs();
                worst = worst.max(relative);
                all_met &= e.met == Some(true);
                let reference = table.get(&(Point::new(y, gamma, phi), q.to_string()));
                let deviation = reference.map(|p| (e.value - p) / p);
                let within = reference
                    .map(|p| (e.value - p).abs() <= published_accuracy(q) * p.abs() + 2.0 * total);
                if let Some(d) = deviation {
                    deviations.push(format!("{q} {:+.2} %", 100.0 * d));
                }
                let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
                csv.write_record([
                    gamma.to_string(),
                    y.to_string(),
                    phi.to_string(),
                    target.to_string(),
                    format!("{cpu:.2}"),
                    format!("{wall:.2}"),
                    base.to_string(),
                    md.to_string(),
                    q.to_string(),
                    e.value.to_string(),
                    opt(e.stderr),
                    opt(e.systematic),
                    relative.to_string(),
                    opt(e.met.map(|m| if m { 1.0 } else { 0.0 })),
                    opt(reference.copied()),
                    opt(deviation),
                    within.map_or(String::new(), |w| w.to_string()),
                    stopping.clone(),
                ])?;
            }
            csv.flush()?;
            println!(
                "{scene:>14} {target:>7} {cpu:>9.1} {wall:>8.1} {:>7} {:>9.2}% {:>5}  {}",
                format!("{base}/{md}"),
                100.0 * worst,
                if all_met { "yes" } else { "no" },
                deviations.join(", ")
            );
            points.push((cpu, worst, 0.0));
        }
        series.push(Series {
            name: scene.clone(),
            points,
            filled: true,
            colour,
        });
    }
    let svg = out.join("planner.svg");
    chart(
        &svg,
        "cost of accuracy on demand (targets 0.2 .. 0.005)",
        "CPU seconds",
        "largest relative total error",
        Axes::LogLog,
        &series,
    )?;
    println!("wrote {} and {}", csv_path.display(), svg.display());
    Ok(())
}
