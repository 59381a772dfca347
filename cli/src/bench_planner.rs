//! `csm bench planner`: the cost of accuracy on demand. For every scene it starts at the atlas
//! rung (the embedded atlas's answer in this process: its median cost per call and its total
//! errors; nothing where the scene lies beyond the atlas), then for every target runs
//! `csm run --target T` as a user would (this binary, a fresh job store, local workers; the
//! two-body tables from the disk cache once built): the atlas answers the targets it meets,
//! a job computes the others (`--compute`: every target computed). It records the CPU seconds
//! of each run, where the answer came from, the plan the rounds reached, and per coefficient
//! the achieved total error, whether the target was met, and the deviation from the published
//! value. Writes `OUT/planner.csv` and `OUT/planner.svg` (CPU seconds against the largest
//! relative total error of the four coefficients, one line per scene, the atlas rung first).
//! Timings are printed and recorded, never asserted.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use csm_atlas::Atlas;
use csm_models::Quantity;
use csm_shared::service::{AtlasEstimate, Estimate, JobView, ResultSource};

use crate::accuracy_cost::parse_point;
use crate::figures::{Axes, Legend, Series, chart};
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

/// Calls of the atlas timed per scene (the median is recorded).
const ATLAS_CALLS: usize = 2001;

/// The columns of `planner.csv`.
const COLUMNS: [&str; 22] = [
    "plan",
    "source",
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

/// One coefficient of a row of `planner.csv`: its value, errors (absolute; `None` where the
/// answer states none), whether it met its target.
struct Answered {
    quantity: &'static str,
    value: f64,
    stderr: Option<f64>,
    systematic: Option<f64>,
    total: f64,
    met: Option<bool>,
}

/// The published value of a coefficient at a point, if the table has one.
fn reference(
    table: &std::collections::BTreeMap<(Point, String), f64>,
    (gamma, y, phi): (f64, f64, f64),
    quantity: &str,
) -> Option<f64> {
    // The published table lists hard spheres (gamma = 1) once, under y = 0.
    let key_y = if gamma == 1.0 { 0.0 } else { y };
    table
        .get(&(Point::new(key_y, gamma, phi), quantity.to_string()))
        .copied()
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
    /// The atlas answered (no configuration computed).
    from_atlas: bool,
    deviations: Vec<String>,
}

/// What the benchmark runs: its scenes and targets, and how.
pub struct Request<'a> {
    pub scenes: &'a [String],
    pub targets: &'a [f64],
    /// Targets at which the fixed plan of before the planner also runs.
    pub fixed_targets: &'a [f64],
    pub threads: Option<u16>,
    /// Compute every target (`csm run --compute`), even one the atlas meets.
    pub compute: bool,
}

pub fn run(request: &Request, out: &Path) -> Result<()> {
    let Request {
        scenes,
        targets,
        fixed_targets,
        threads,
        compute,
    } = *request;
    let exe = std::env::current_exe().context("locating the csm binary")?;
    let table = published()?;
    let atlas = Atlas::embedded()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv_path = out.join("planner.csv");
    let mut csv = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("writing {}", csv_path.display()))?;
    csv.write_record(COLUMNS)?;
    println!(
        "{:>14} {:>7} {:>9} {:>8} {:>9} {:>7} {:>10} {:>5}  deviations from the published values",
        "scene", "target", "CPU s", "wall s", "N, L_h", "M/Md", "max total", "met"
    );
    for scene in scenes {
        let point = parse_point(scene)?;
        match atlas_rung(atlas, point) {
            Some((estimate, seconds)) => {
                let answers = atlas_answers(&estimate);
                let (worst, deviations) = write_answers(
                    &mut csv,
                    &table,
                    point,
                    &[
                        "atlas".to_string(),
                        "atlas".to_string(),
                        String::new(),
                        "0".into(),
                        "0".into(),
                        format!("{seconds:.3e}"),
                        format!("{seconds:.3e}"),
                        "0".into(),
                        "0".into(),
                    ],
                    &answers,
                    "",
                )?;
                println!(
                    "{:>14} {:>7} {seconds:>9.1e} {seconds:>8.1e} {:>9} {:>7} {:>9.2}% {:>5}  {}",
                    scene.as_str(),
                    "atlas",
                    "-",
                    "0/0",
                    100.0 * worst,
                    "-",
                    deviations.join(", ")
                );
            }
            None => println!(
                "{:>14} {:>7}  beyond the atlas (phi > {})",
                scene.as_str(),
                "atlas",
                atlas.info().phi_max
            ),
        }
        let runs = targets
            .iter()
            .map(|&t| (t, false))
            .chain(fixed_targets.iter().map(|&t| (t, true)));
        for (target, fixed) in runs {
            let (job, cpu, wall) = run_job(&exe, scene, point, target, (fixed, compute), threads)?;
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
                if o.from_atlas {
                    "atlas".to_string()
                } else {
                    format!("{}, {}", o.n, o.high)
                },
                format!("{}/{}", o.base, o.md),
                100.0 * o.worst,
                if o.all_met { "yes" } else { "no" },
                o.deviations.join(", ")
            );
        }
    }
    drop(csv);
    let svg = plot(out)?;
    println!("wrote {} and {}", csv_path.display(), svg.display());
    Ok(())
}

/// Draws `OUT/planner.svg` from `OUT/planner.csv` (as written by [`run`], or recorded
/// earlier: `csm bench planner --replot` redraws without running anything): per scene one
/// line through the atlas rung and the planner's targets in the order run, and the fixed
/// plan's runs as crosses; each point the run's CPU seconds and the largest relative total
/// error of its coefficients.
pub fn plot(out: &Path) -> Result<PathBuf> {
    let csv_path = out.join("planner.csv");
    let mut reader = csv::Reader::from_path(&csv_path)
        .with_context(|| format!("reading {}", csv_path.display()))?;
    let header = reader.headers()?.clone();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column {name}", csv_path.display()))
    };
    let [plan, gamma, y, phi, target, cpu, total] = [
        "plan",
        "gamma",
        "y",
        "phi",
        "target",
        "cpu_seconds",
        "total_relative",
    ]
    .map(column);
    let (plan, gamma, y, phi, target, cpu, total) =
        (plan?, gamma?, y?, phi?, target?, cpu?, total?);
    let mut series: Vec<Series> = Vec::new();
    let mut scenes: Vec<String> = Vec::new();
    // The run the previous row belonged to: a run's coefficient rows are consecutive.
    let mut last: Option<(String, String, String)> = None;
    for record in reader.records() {
        let r = record.with_context(|| format!("reading {}", csv_path.display()))?;
        let number = |i: usize| -> Result<f64> {
            r[i].parse()
                .with_context(|| format!("{}: {:?} is not a number", csv_path.display(), &r[i]))
        };
        let scene = format!("{}:{}:{}", &r[gamma], &r[y], &r[phi]);
        let fixed = &r[plan] == "fixed";
        let run = (scene.clone(), r[plan].to_string(), r[target].to_string());
        let colour = match scenes.iter().position(|s| *s == scene) {
            Some(c) => c,
            None => {
                scenes.push(scene.clone());
                scenes.len() - 1
            }
        };
        let name = if fixed {
            format!("{scene} fixed plan")
        } else {
            scene
        };
        let index = match series.iter().position(|s| s.name == name) {
            Some(i) => i,
            None => {
                series.push(Series {
                    name,
                    points: Vec::new(),
                    filled: !fixed,
                    colour,
                });
                series.len() - 1
            }
        };
        let (seconds, relative) = (number(cpu)?, number(total)?);
        let points = &mut series[index].points;
        match points.last_mut() {
            Some(p) if last.as_ref() == Some(&run) => p.1 = p.1.max(relative),
            _ => points.push((seconds, relative, 0.0)),
        }
        last = Some(run);
    }
    let svg = out.join("planner.svg");
    chart(
        &svg,
        "cost of accuracy on demand: the atlas, then csm run --target 0.2 .. 0.005",
        "CPU seconds",
        "largest relative total error",
        (Axes::LogLog, Legend::UpperLeft),
        &series,
    )?;
    Ok(svg)
}

/// The atlas's answer at a scene and its median cost per call in seconds (in this process,
/// the atlas loaded), or `None` beyond the atlas.
fn atlas_rung(atlas: &Atlas, (gamma, y, phi): (f64, f64, f64)) -> Option<(AtlasEstimate, f64)> {
    let estimate = atlas.estimate(gamma, y, phi, None).ok()?;
    let mut seconds: Vec<f64> = (0..ATLAS_CALLS)
        .map(|_| {
            let t0 = Instant::now();
            let e = atlas.estimate(gamma, y, phi, None);
            let dt = t0.elapsed().as_secs_f64();
            std::hint::black_box(e).ok();
            dt
        })
        .collect();
    seconds.sort_by(f64::total_cmp);
    Some((estimate, seconds[ATLAS_CALLS / 2]))
}

/// The coefficients of an atlas answer (its total error; no split into standard and
/// systematic parts: nothing in it varies from seed to seed).
fn atlas_answers(estimate: &AtlasEstimate) -> Vec<Answered> {
    Quantity::ALL
        .into_iter()
        .filter_map(|q| {
            let a = estimate.coefficients.get(q.key())?;
            Some(Answered {
                quantity: q.name(),
                value: a.value,
                stderr: None,
                systematic: None,
                total: a.total,
                met: None,
            })
        })
        .collect()
}

/// Runs `csm run` on a fresh store for one scene and target (the planner's plan, or the fixed
/// one; with `compute`, computed even where the atlas meets the target), and returns the job
/// it wrote with the run's CPU and wall seconds.
fn run_job(
    exe: &Path,
    scene: &str,
    (gamma, y, phi): (f64, f64, f64),
    target: f64,
    (fixed, compute): (bool, bool),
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
        if compute {
            cmd.arg("--compute");
        }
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
    let from_atlas = job.result.source == ResultSource::Atlas;
    let named: [(&'static str, Option<&Estimate>); 4] = [
        ("Dt", Some(&c.dt)),
        ("Dr", Some(&c.dr)),
        ("K", Some(&c.k)),
        ("eta", c.eta.as_ref()),
    ];
    let answers: Vec<Answered> = named
        .into_iter()
        .filter_map(|(quantity, e)| {
            let e = e?;
            let total = e.total.unwrap_or_else(|| {
                e.stderr
                    .unwrap_or(f64::NAN)
                    .hypot(e.systematic.unwrap_or(0.0))
            });
            Some(Answered {
                quantity,
                value: e.value,
                stderr: e.stderr,
                systematic: e.systematic,
                total,
                met: Some(e.met.unwrap_or(total <= target * e.value.abs())),
            })
        })
        .collect();
    let lead = [
        if fixed { "fixed" } else { "planner" }.to_string(),
        if from_atlas { "atlas" } else { "job" }.to_string(),
        target.to_string(),
        n.to_string(),
        high.to_string(),
        format!("{:.2}", case.cpu),
        format!("{:.2}", case.wall),
        base.to_string(),
        md.to_string(),
    ];
    let (worst, deviations) =
        write_answers(csv, table, (gamma, y, phi), &lead, &answers, &stopping)?;
    Ok(Outcome {
        n,
        high,
        base,
        md,
        worst,
        all_met: answers.iter().all(|a| a.met != Some(false)),
        from_atlas,
        deviations,
    })
}

/// Writes one row per answered coefficient: the leading fields (plan, source, target, N,
/// highest order, CPU and wall seconds, configurations), the point, the coefficient against
/// the published value, and the stopping reason. Returns the largest relative total error
/// and the deviations from the published values, for the printed table.
fn write_answers(
    csv: &mut csv::Writer<std::fs::File>,
    table: &std::collections::BTreeMap<(Point, String), f64>,
    point: (f64, f64, f64),
    lead: &[String; 9],
    answers: &[Answered],
    stopping: &str,
) -> Result<(f64, Vec<String>)> {
    let (gamma, y, phi) = point;
    let mut worst = 0.0f64;
    let mut deviations = Vec::new();
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for a in answers {
        let relative = a.total / a.value.abs();
        worst = worst.max(relative);
        let reference = reference(table, point, a.quantity);
        let deviation = reference.map(|p| (a.value - p) / p);
        let within = reference.map(|p| {
            (a.value - p).abs() <= published_accuracy(a.quantity) * p.abs() + 2.0 * a.total
        });
        if let Some(d) = deviation {
            deviations.push(format!("{} {:+.2} %", a.quantity, 100.0 * d));
        }
        let [plan, source, target, n, high, cpu, wall, base, md] = lead.clone();
        csv.write_record([
            plan,
            source,
            gamma.to_string(),
            y.to_string(),
            phi.to_string(),
            target,
            n,
            high,
            cpu,
            wall,
            base,
            md,
            a.quantity.to_string(),
            a.value.to_string(),
            opt(a.stderr),
            opt(a.systematic),
            relative.to_string(),
            opt(a.met.map(|m| if m { 1.0 } else { 0.0 })),
            opt(reference),
            opt(deviation),
            within.map_or(String::new(), |w| w.to_string()),
            stopping.to_string(),
        ])?;
    }
    csv.flush()?;
    Ok((worst, deviations))
}
