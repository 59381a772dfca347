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

use crate::accuracy_cost::parse_point;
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

/// The fixed plan every target got before the planner: N = 64, L = 3 with two-body
/// corrections on `M = max(16, ceil((0.1 / t)^2))` configurations and L = 4, 5 on
/// `max(4, ceil(M / 8))`, as `--level` arguments of `csm run`.
fn fixed_plan(target: f64) -> Vec<String> {
    let m = ((0.1 / target).powi(2)).ceil().max(16.0) as u32;
    let md = m.div_ceil(8).max(4);
    vec![
        format!("64:3:{m}:tb"),
        format!("64:4:{md}:tb:r3"),
        format!("64:5:{md}:tb:r3"),
    ]
}

/// The columns of `planner.csv`.
const COLUMNS: [&str; 21] = [
    "plan",
    "gamma",
    "y",
    "phi",
    "target",
    "n",
    "high_order",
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
];

/// One `csm run` of the benchmark: the scene, its target, whether it ran the fixed plan, and
/// its CPU and wall seconds.
struct Case<'a> {
    scene: &'a str,
    point: (f64, f64, f64),
    target: f64,
    fixed: bool,
    cpu: f64,
    wall: f64,
}

/// What a run's job reached: its plan's N and highest order, its base and order-difference
/// configuration counts, the largest relative total error, whether every target was met,
/// and the deviations from the published values.
struct Outcome {
    n: u32,
    high: u32,
    base: u32,
    md: u32,
    worst: f64,
    all_met: bool,
    deviations: Vec<String>,
}

pub fn run(
    scenes: &[String],
    targets: &[f64],
    fixed_targets: &[f64],
    threads: Option<u16>,
    out: &Path,
) -> Result<()> {
    let exe = std::env::current_exe().context("locating the csm binary")?;
    let table = published()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv_path = out.join("planner.csv");
    let mut csv = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("writing {}", csv_path.display()))?;
    csv.write_record(COLUMNS)?;
    let mut series = Vec::new();
    println!(
        "{:>14} {:>7} {:>9} {:>8} {:>9} {:>7} {:>10} {:>5}  deviations from the published values",
        "scene", "target", "CPU s", "wall s", "N, L_h", "M/Md", "max total", "met"
    );
    for (colour, scene) in scenes.iter().enumerate() {
        let point = parse_point(scene)?;
        let mut points = Vec::new();
        let mut fixed_points = Vec::new();
        let runs = targets
            .iter()
            .map(|&t| (t, false))
            .chain(fixed_targets.iter().map(|&t| (t, true)));
        for (target, fixed) in runs {
            let (job, cpu, wall) = run_job(&exe, scene, point, target, fixed, threads)?;
            let case = Case {
                scene,
                point,
                target,
                fixed,
                cpu,
                wall,
            };
            let o = write_rows(&mut csv, &table, &case, &job)?;
            println!(
                "{:>14} {target:>7} {cpu:>9.1} {wall:>8.1} {:>9} {:>7} {:>9.2}% {:>5}  {}",
                if fixed { "fixed plan" } else { scene.as_str() },
                format!("{}, {}", o.n, o.high),
                format!("{}/{}", o.base, o.md),
                100.0 * o.worst,
                if o.all_met { "yes" } else { "no" },
                o.deviations.join(", ")
            );
            if fixed {
                fixed_points.push((cpu, o.worst, 0.0));
            } else {
                points.push((cpu, o.worst, 0.0));
            }
        }
        series.push(Series {
            name: scene.clone(),
            points,
            filled: true,
            colour,
        });
        if !fixed_points.is_empty() {
            series.push(Series {
                name: format!("{scene} fixed plan"),
                points: fixed_points,
                filled: false,
                colour,
            });
        }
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

/// Runs `csm run` on a fresh store for one scene and target (the planner's plan, or the fixed
/// one), and returns the job it wrote with the run's CPU and wall seconds.
fn run_job(
    exe: &Path,
    scene: &str,
    (gamma, y, phi): (f64, f64, f64),
    target: f64,
    fixed: bool,
    threads: Option<u16>,
) -> Result<(JobView, f64, f64)> {
    let dir = tempfile::tempdir()?;
    let results = dir.path().join("results");
    let mut cmd = Command::new(exe);
    cmd.args(["run", "--gamma", &gamma.to_string(), "--y"])
        .arg(if y.is_infinite() {
            "inf".to_string()
        } else {
            y.to_string()
        })
        .args(["--phi", &phi.to_string()]);
    if fixed {
        for level in fixed_plan(target) {
            cmd.args(["--level", &level]);
        }
    } else {
        cmd.args(["--target", &target.to_string()]);
    }
    cmd.arg("--db")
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
        &std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?,
    )
    .with_context(|| format!("parsing {}", path.display()))?;
    Ok((job, cpu, wall))
}

/// Writes one row of `planner.csv` per coefficient of a run's job, each against the
/// published value, and returns what the job reached.
fn write_rows(
    csv: &mut csv::Writer<std::fs::File>,
    table: &std::collections::BTreeMap<(Point, String), f64>,
    case: &Case,
    job: &JobView,
) -> Result<Outcome> {
    let (scene, target, fixed) = (case.scene, case.target, case.fixed);
    let (gamma, y, phi) = case.point;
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
    let n = job.spec.plan.first().map_or(0, |l| l.n);
    let high = job.spec.plan.iter().map(|l| l.order).max().unwrap_or(0);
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
        let total = e.total.unwrap_or_else(|| {
            e.stderr
                .unwrap_or(f64::NAN)
                .hypot(e.systematic.unwrap_or(0.0))
        });
        let relative = total / e.value.abs();
        worst = worst.max(relative);
        all_met &= e.met.unwrap_or(relative <= target);
        // The published table lists hard spheres (gamma = 1) once, under y = 0.
        let key_y = if gamma == 1.0 { 0.0 } else { y };
        let reference = table.get(&(Point::new(key_y, gamma, phi), q.to_string()));
        let deviation = reference.map(|p| (e.value - p) / p);
        let within =
            reference.map(|p| (e.value - p).abs() <= published_accuracy(q) * p.abs() + 2.0 * total);
        if let Some(d) = deviation {
            deviations.push(format!("{q} {:+.2} %", 100.0 * d));
        }
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        csv.write_record([
            if fixed { "fixed" } else { "planner" }.to_string(),
            gamma.to_string(),
            y.to_string(),
            phi.to_string(),
            target.to_string(),
            n.to_string(),
            high.to_string(),
            format!("{:.2}", case.cpu),
            format!("{:.2}", case.wall),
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
    Ok(Outcome {
        n,
        high,
        base,
        md,
        worst,
        all_met,
        deviations,
    })
}
