//! `csm reproduce`: runs a chosen subset of the published grid (Abade et al. 2012, Tables I
//! and II, as in `tests/data/published-transport-coefficients.csv`) locally, in parallel over
//! the cores, with the precision scheme of `csm_physics::precision`, and writes
//!
//! * `OUT/reproduce.csv`: one row per coefficient and state point, our value with its
//!   standard and systematic errors beside the published one, the relative deviation, the
//!   allowance `acc |published| + stderr` (acc = 0.5 % for Dt, Dr, eta, 1 % for K) and whether
//!   the deviation is within it, and the CPU seconds spent on the point. Rows are appended as
//!   each point finishes, and points already in the file are skipped, so an interrupted run
//!   resumes where it stopped;
//! * `OUT/configurations.csv`: every configuration's raw values at every order (seed and
//!   index reproduce it);
//! * `OUT/figures/<quantity>_y<y>.svg`: each coefficient against phi for the gammas of one y,
//!   ours (filled, with error bars) and the published values (crosses).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use cpu_time::ProcessTime;
use csm_compute::series::{OrderResult, Particle, solve_orders};
use csm_physics::precision::{Extrapolated, METHOD, Scheme};
use rayon::prelude::*;

use crate::figures::{Axes, Legend, Series, chart};

/// The published table, embedded (source and accuracy in its header lines).
pub const PUBLISHED: &str = include_str!("../../tests/data/published-transport-coefficients.csv");

pub const QUANTITIES: [&str; 4] = ["Dt", "Dr", "K", "eta"];

/// Published accuracy: about 0.5 % for Dt, Dr, eta and 1 % for K (the table's header).
pub fn published_accuracy(quantity: &str) -> f64 {
    if quantity == "K" { 0.01 } else { 0.005 }
}

/// A state point, keyed in thousandths so that 0.05 and 0.050 are the same point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Point {
    pub y_milli: i64,
    pub gamma_milli: i64,
    pub phi_milli: i64,
}

impl Point {
    pub fn new(y: f64, gamma: f64, phi: f64) -> Self {
        let k = |v: f64| (v * 1000.0).round() as i64;
        Point {
            y_milli: k(y),
            gamma_milli: k(gamma),
            phi_milli: k(phi),
        }
    }
    pub fn y(&self) -> f64 {
        self.y_milli as f64 / 1000.0
    }
    pub fn gamma(&self) -> f64 {
        self.gamma_milli as f64 / 1000.0
    }
    pub fn phi(&self) -> f64 {
        self.phi_milli as f64 / 1000.0
    }
    /// Hard spheres whatever y (gamma = 1): all such points share one particle model.
    pub fn is_hard_sphere(&self) -> bool {
        self.gamma_milli == 1000
    }
    /// gamma = 0 and y = 0: no particle at all, every coefficient is exactly 1.
    pub fn is_invisible(&self) -> bool {
        self.gamma_milli == 0 && self.y_milli == 0
    }
}

/// Published values by (point, quantity).
pub fn published() -> Result<BTreeMap<(Point, String), f64>> {
    let mut out = BTreeMap::new();
    for (i, line) in PUBLISHED.lines().enumerate() {
        if line.starts_with('#') || line.starts_with("quantity") || line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 5 {
            bail!(
                "published table line {}: expected 5 fields, got {}",
                i + 1,
                f.len()
            );
        }
        let num = |s: &str| {
            s.trim()
                .parse::<f64>()
                .with_context(|| format!("published table line {}: {s:?}", i + 1))
        };
        out.insert(
            (
                Point::new(num(f[1])?, num(f[2])?, num(f[3])?),
                f[0].to_string(),
            ),
            num(f[4])?,
        );
    }
    Ok(out)
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Set {
    /// The entries of issue 6's acceptance: phi <= 0.25 with y in {10, 100} (all gamma), and
    /// gamma in {0, 1} (all y, all phi).
    Criteria,
    /// Every entry of the published table.
    All,
}

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Which published entries to run (then narrowed by --gamma, --y, --phi).
    #[arg(long, value_enum, default_value = "criteria")]
    set: Set,
    /// Only these gamma values (comma separated).
    #[arg(long, value_delimiter = ',')]
    gamma: Vec<f64>,
    /// Only these y values.
    #[arg(long, value_delimiter = ',')]
    y: Vec<f64>,
    /// Only these volume fractions.
    #[arg(long, value_delimiter = ',')]
    phi: Vec<f64>,
    #[command(flatten)]
    pub scheme: SchemeArgs,
    /// Output directory (created if missing; an existing reproduce.csv is resumed).
    #[arg(long, default_value = "csm-reproduce")]
    out: PathBuf,
}

/// The levels of the precision scheme (see `csm_physics::precision`).
#[derive(Args, Debug, Clone)]
pub struct SchemeArgs {
    /// Particles per periodic cell.
    #[arg(long, default_value_t = 64)]
    pub n: usize,
    /// Configurations of the base level.
    #[arg(long, default_value_t = 48)]
    pub configs: usize,
    /// Configurations (the first ones of the base level) also solved at the higher orders.
    #[arg(long, default_value_t = 6)]
    pub series_configs: usize,
    /// Order of the base level.
    #[arg(long, default_value_t = 3)]
    pub order: usize,
    /// Highest order of the order series (= --order: no extrapolation in L).
    #[arg(long, default_value_t = 5)]
    pub high_order: usize,
    /// Leave out the two-body (lubrication) correction.
    #[arg(long)]
    pub no_two_body: bool,
    /// Job seed: configuration k is csm_configs::generate(seed, k, N, phi).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Ewald tolerance.
    #[arg(long, default_value_t = csm_physics::multipole::periodic::DEFAULT_TOLERANCE)]
    pub tolerance: f64,
}

impl SchemeArgs {
    /// The levels as a precision scheme.
    pub fn scheme(&self) -> Scheme {
        Scheme {
            n: self.n,
            base_order: self.order,
            high_order: self.high_order,
            base_configs: self.configs,
            series_configs: self.series_configs,
            two_body: !self.no_two_body,
        }
    }
    pub fn check(&self) -> Result<()> {
        self.scheme()
            .check()
            .context("--n, --order, --high-order, --configs and --series-configs")
    }
    pub fn describe(&self) -> String {
        format!("{}, seed {}", self.scheme().describe(), self.seed)
    }
}

/// The outcome of the scheme at one state point.
pub struct PointResult {
    pub estimates: Extrapolated,
    pub cpu_seconds: f64,
    pub wall_seconds: f64,
    pub max_residual: f64,
}

/// Runs the scheme at one point for `particle` (whose two-body tables are built on first use
/// and then reused).
pub fn run_point(
    particle: &Particle,
    phi: f64,
    scheme: &SchemeArgs,
    per_config: Option<&mut dyn Write>,
) -> Result<PointResult> {
    let _span = tracing::info_span!("point", gamma = particle.gamma, y = particle.y, phi).entered();
    let cpu0 = ProcessTime::now();
    let t0 = Instant::now();
    let scheme_args = scheme;
    let scheme = scheme_args.scheme();
    if scheme.two_body {
        // Build the tables before the parallel loop (each is itself parallel).
        for order in scheme.base_order..=scheme.high_order {
            particle.correction(order)?;
        }
    }
    let mut sink = per_config;
    let per_config: Vec<Result<Vec<OrderResult>>> = (0..scheme.base_configs)
        .into_par_iter()
        .map(|k| {
            let generated = csm_configs::generate(scheme_args.seed, k as u64, scheme.n, phi)
                .with_context(|| format!("configuration {k}"))?;
            let orders: Vec<usize> = scheme.orders_of(k).collect();
            solve_orders(
                &generated.config,
                particle,
                &orders,
                scheme.two_body,
                scheme_args.tolerance,
                None,
            )
            .with_context(|| format!("solving configuration {k}"))
        })
        .collect();
    let mut tally = scheme.tally();
    let mut max_residual = 0.0f64;
    for (index, r) in per_config.into_iter().enumerate() {
        let r = r?;
        if let Some(w) = sink.as_mut() {
            for o in &r {
                let t = o.observables;
                writeln!(
                    w,
                    "{},{},{phi},{index},{},{},{},{},{},{},{:.3e},{:.3}",
                    particle.gamma,
                    particle.y,
                    o.order,
                    scheme.two_body,
                    t.dt,
                    t.dr,
                    t.k,
                    t.eta.map_or(String::new(), |e| e.to_string()),
                    o.residual,
                    o.seconds
                )?;
            }
        }
        let values: Vec<_> = r.iter().map(|o| o.observables).collect();
        tally.push(&values)?;
        max_residual = r.iter().map(|o| o.residual).fold(max_residual, f64::max);
    }
    let estimates = tally
        .finish(&particle.coefficients, phi, scheme.n)
        .with_context(|| format!("gamma {}, y {}, phi {phi}", particle.gamma, particle.y))?;
    Ok(PointResult {
        estimates,
        cpu_seconds: cpu0.elapsed().as_secs_f64(),
        wall_seconds: t0.elapsed().as_secs_f64(),
        max_residual,
    })
}

const HEADER: &str = "quantity,y,gamma,phi,published,ours,stderr,systematic,relative_deviation,allowance,within,cpu_seconds,wall_seconds,finite_size_term,scheme";

fn selection(args: &ReproduceArgs, table: &BTreeMap<(Point, String), f64>) -> BTreeSet<Point> {
    let wanted =
        |v: f64, list: &[f64]| list.is_empty() || list.iter().any(|w| (w - v).abs() < 5e-4);
    table
        .keys()
        .map(|(p, _)| *p)
        .filter(|p| match args.set {
            Set::All => true,
            Set::Criteria => {
                (p.phi() <= 0.25 + 1e-9 && (p.y_milli == 10_000 || p.y_milli == 100_000))
                    || p.gamma_milli == 0
                    || p.gamma_milli == 1000
            }
        })
        .filter(|p| {
            wanted(p.gamma(), &args.gamma) && wanted(p.y(), &args.y) && wanted(p.phi(), &args.phi)
        })
        .collect()
}

/// Points already in an existing CSV (to resume).
fn done_points(path: &Path) -> Result<BTreeSet<Point>> {
    let mut out = BTreeSet::new();
    if !path.exists() {
        return Ok(out);
    }
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    for row in reader.records() {
        let row = row?;
        let num = |i: usize| row.get(i).and_then(|s| s.parse::<f64>().ok());
        if let (Some(y), Some(g), Some(p)) = (num(1), num(2), num(3)) {
            out.insert(Point::new(y, g, p));
        }
    }
    Ok(out)
}

pub fn run(args: ReproduceArgs) -> Result<()> {
    args.scheme.check()?;
    let table = published()?;
    let points = selection(&args, &table);
    if points.is_empty() {
        bail!("no published entry matches the selection");
    }
    std::fs::create_dir_all(args.out.join("figures"))
        .with_context(|| format!("creating {}", args.out.display()))?;
    let csv_path = args.out.join("reproduce.csv");
    let done = done_points(&csv_path)?;
    let mut file = open_appending(&csv_path, HEADER)?;
    let todo: Vec<Point> = points
        .iter()
        .copied()
        .filter(|p| !done.contains(p))
        .collect();
    // Every configuration's values, for inspection and re-analysis (appended like the table).
    let mut configs_file = open_appending(
        &args.out.join("configurations.csv"),
        "gamma,y,phi,configuration,order,two_body,Dt,Dr,K,eta,residual,seconds",
    )?;
    eprintln!(
        "csm reproduce: {} state points ({} already done), {}",
        points.len(),
        points.len() - todo.len(),
        args.scheme.describe()
    );
    let mut solver = PointSolver::default();
    for (i, p) in todo.iter().enumerate() {
        let result = solver.solve(p, &args.scheme, &mut configs_file)?;
        let line = write_point(&mut file, &table, p, &result, &args.scheme)?;
        eprintln!(
            "[{}/{}] gamma {} y {} phi {}:{line}  [{:.0} CPU s, {:.0} s]",
            i + 1,
            todo.len(),
            p.gamma(),
            p.y(),
            p.phi(),
            result.cpu_seconds,
            result.wall_seconds
        );
    }
    draw_figures(&csv_path, &args.out.join("figures"))?;
    summarize(&csv_path)?;
    println!("method: {METHOD}");
    Ok(())
}

/// Opens `path` for appending, writing `header` first where the file is new, so that an
/// interrupted run continues the same file.
fn open_appending(path: &Path, header: &str) -> Result<std::fs::File> {
    let fresh = !path.exists();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    if fresh {
        writeln!(file, "{header}")?;
    }
    Ok(file)
}

/// Solves the state points of a run, keeping each particle model's tables for its later
/// points.
#[derive(Default)]
struct PointSolver {
    /// Hard spheres are one particle model whatever y: computed once, reported for every y.
    hard_spheres: HashMap<i64, PointResult>,
    particles: HashMap<(i64, i64), Particle>,
}

impl PointSolver {
    /// The estimates at `p`, its configurations' values appended to `configs_file` (none for
    /// the invisible particle, which is exact, or for hard spheres already solved at this phi,
    /// which are reported again at no cost).
    fn solve(
        &mut self,
        p: &Point,
        scheme: &SchemeArgs,
        configs_file: &mut std::fs::File,
    ) -> Result<PointResult> {
        if p.is_invisible() {
            return Ok(PointResult {
                estimates: Extrapolated::exact(1.0),
                cpu_seconds: 0.0,
                wall_seconds: 0.0,
                max_residual: 0.0,
            });
        }
        if p.is_hard_sphere()
            && let Some(r) = self.hard_spheres.get(&p.phi_milli)
        {
            return Ok(PointResult {
                estimates: r.estimates,
                cpu_seconds: 0.0,
                wall_seconds: 0.0,
                max_residual: r.max_residual,
            });
        }
        let key = if p.is_hard_sphere() {
            (1000, -1)
        } else {
            (p.gamma_milli, p.y_milli)
        };
        if let std::collections::hash_map::Entry::Vacant(slot) = self.particles.entry(key) {
            let (g, y) = if p.is_hard_sphere() {
                (1.0, f64::INFINITY)
            } else {
                (p.gamma(), p.y())
            };
            slot.insert(Particle::new(g, y, 20)?);
        }
        let r = run_point(
            &self.particles[&key],
            p.phi(),
            scheme,
            Some(&mut *configs_file),
        )?;
        configs_file.flush()?;
        if p.is_hard_sphere() {
            self.hard_spheres.insert(
                p.phi_milli,
                PointResult {
                    estimates: r.estimates,
                    cpu_seconds: 0.0,
                    wall_seconds: 0.0,
                    max_residual: r.max_residual,
                },
            );
        }
        Ok(r)
    }
}

/// Appends the rows of one point to `reproduce.csv`, one per coefficient with a published
/// value, and returns them as the progress line's text.
fn write_point(
    file: &mut std::fs::File,
    table: &BTreeMap<(Point, String), f64>,
    p: &Point,
    result: &PointResult,
    scheme: &SchemeArgs,
) -> Result<String> {
    let e = &result.estimates;
    let mut line = String::new();
    for (q, est) in QUANTITIES
        .iter()
        .zip([Some(e.dt), Some(e.dr), Some(e.k), e.eta])
    {
        let Some(est) = est else { continue };
        let Some(&pubv) = table.get(&(*p, q.to_string())) else {
            continue;
        };
        let allowance = published_accuracy(q) * pubv.abs() + est.standard_error;
        let dev = est.value - pubv;
        let fs = match *q {
            "Dt" => e.dt_finite_size,
            "K" => e.k_finite_size,
            _ => 0.0,
        };
        writeln!(
            file,
            "{q},{},{},{},{pubv},{:.6},{:.6},{:.6},{:.5},{:.6},{},{:.1},{:.1},{:.6},\"{}\"",
            p.y(),
            p.gamma(),
            p.phi(),
            est.value,
            est.standard_error,
            est.systematic,
            dev / pubv,
            allowance,
            dev.abs() <= allowance,
            result.cpu_seconds,
            result.wall_seconds,
            fs,
            scheme.describe()
        )?;
        line += &format!(
            " {q} {:.4}±{:.4} ({:+.2}%)",
            est.value,
            est.standard_error,
            100.0 * dev / pubv
        );
    }
    file.flush()?;
    Ok(line)
}

struct Row {
    quantity: String,
    y: f64,
    gamma: f64,
    phi: f64,
    published: f64,
    ours: f64,
    stderr: f64,
    within: bool,
    cpu: f64,
}

fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let mut reader = csv::Reader::from_path(path)?;
    let mut rows = Vec::new();
    for r in reader.records() {
        let r = r?;
        let num = |i: usize| {
            r.get(i)
                .and_then(|s| s.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        rows.push(Row {
            quantity: r.get(0).unwrap_or("").to_string(),
            y: num(1),
            gamma: num(2),
            phi: num(3),
            published: num(4),
            ours: num(5),
            stderr: num(6),
            within: r.get(10) == Some("true"),
            cpu: num(11),
        });
    }
    Ok(rows)
}

/// One SVG per (quantity, y): the coefficient against phi, a series per gamma.
pub fn draw_figures(csv_path: &Path, dir: &Path) -> Result<()> {
    let rows = read_rows(csv_path)?;
    let mut groups: BTreeMap<(String, i64), Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        groups
            .entry((r.quantity.clone(), (r.y * 1000.0).round() as i64))
            .or_default()
            .push(r);
    }
    for ((q, y_milli), rs) in groups {
        let gammas: BTreeSet<i64> = rs
            .iter()
            .map(|r| (r.gamma * 1000.0).round() as i64)
            .collect();
        let mut series = Vec::new();
        for (c, g) in gammas.iter().enumerate() {
            let mut pts: Vec<&&Row> = rs
                .iter()
                .filter(|r| (r.gamma * 1000.0).round() as i64 == *g)
                .collect();
            pts.sort_by(|a, b| a.phi.total_cmp(&b.phi));
            let gv = *g as f64 / 1000.0;
            series.push(Series {
                name: format!("csm, gamma {gv}"),
                points: pts.iter().map(|r| (r.phi, r.ours, r.stderr)).collect(),
                filled: true,
                colour: c,
            });
            series.push(Series {
                name: format!("published, gamma {gv}"),
                points: pts.iter().map(|r| (r.phi, r.published, 0.0)).collect(),
                filled: false,
                colour: c,
            });
        }
        let y = y_milli as f64 / 1000.0;
        let label = match q.as_str() {
            "Dt" => "D_t / D_0t",
            "Dr" => "D_r / D_0r",
            "K" => "K = U / U_0",
            _ => "eta_inf / eta_0",
        };
        chart(
            &dir.join(format!("{q}_y{y}.svg")),
            &format!("{label} at y = kappa b = {y}"),
            "volume fraction phi",
            label,
            (Axes::Linear, Legend::UpperRight),
            &series,
        )?;
    }
    Ok(())
}

fn summarize(csv_path: &Path) -> Result<()> {
    let rows = read_rows(csv_path)?;
    let within = rows.iter().filter(|r| r.within).count();
    let worst = rows
        .iter()
        .map(|r| ((r.ours - r.published) / r.published).abs())
        .fold(0.0, f64::max);
    let cpu: f64 = rows
        .iter()
        .filter(|r| r.quantity == "Dt")
        .map(|r| r.cpu)
        .sum();
    println!(
        "{within} of {} entries within the allowance; largest relative deviation {:.2} %; {cpu:.0} CPU s",
        rows.len(),
        100.0 * worst
    );
    for r in rows.iter().filter(|r| !r.within) {
        println!(
            "  outside: {} y {} gamma {} phi {}: {:.4} vs {} ({:+.2} %)",
            r.quantity,
            r.y,
            r.gamma,
            r.phi,
            r.ours,
            r.published,
            100.0 * (r.ours - r.published) / r.published
        );
    }
    Ok(())
}
