//! `csm accuracy-cost`: what accuracy each level of theory buys and at what cost, for a few
//! representative state points. For every level (order L = 1..L_max with and without the
//! two-body correction at N particles; N variants at the base order), on the same seeded
//! configurations, it records the CPU seconds per configuration and the deviation of the
//! level's estimate (finite-size term included for Dt and K) from the best estimate (the
//! highest order with two-body corrections plus the geometric tail, as `csm reproduce`) and
//! from the published value where one exists. Writes `OUT/accuracy_cost.csv` and one log-log
//! SVG per state point and coefficient (`OUT/accuracy_cost_<point>_<quantity>.svg`). These are
//! the numbers the service's planner uses to model no more than a scene needs.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use cpu_time::ProcessTime;
use csm_compute::series::{Particle, solve_orders};
use csm_physics::precision::{Extrapolated, Observables, Scheme};

use crate::figures::{Axes, Legend, Series, chart};
use crate::reproduce::{Point, QUANTITIES, published};

/// Per coefficient: the points `(x, y, error)` of one chart line.
type ChartSeries = BTreeMap<&'static str, Vec<(f64, f64, f64)>>;

#[derive(Args, Debug)]
pub struct AccuracyCostArgs {
    /// State points as gamma:y:phi (y may be inf), comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1:inf:0.25,0.9:10:0.25,0:100:0.15"
    )]
    points: Vec<String>,
    /// Particles per cell of the order ladder.
    #[arg(long, default_value_t = 64)]
    n: usize,
    /// Other particle counts, solved at --base-order with two-body corrections.
    #[arg(long, value_delimiter = ',', default_value = "27,125")]
    other_n: Vec<usize>,
    /// Highest order of the ladder.
    #[arg(long, default_value_t = 5)]
    max_order: usize,
    /// Order of the N variants.
    #[arg(long, default_value_t = 3)]
    base_order: usize,
    /// Configurations per level (the same ones for every level of one N).
    #[arg(long, default_value_t = 8)]
    configs: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value = "csm-accuracy-cost")]
    out: PathBuf,
}

/// A state point `gamma:y:phi` (`y` may be `inf`).
pub(crate) fn parse_point(s: &str) -> Result<(f64, f64, f64)> {
    let f: Vec<&str> = s.split(':').collect();
    let [g, y, p] = f[..] else {
        bail!("a point is gamma:y:phi, got {s:?}")
    };
    let num = |v: &str| -> Result<f64> {
        if v == "inf" {
            Ok(f64::INFINITY)
        } else {
            v.parse().with_context(|| format!("{v:?} in point {s:?}"))
        }
    };
    Ok((num(g)?, num(y)?, num(p)?))
}

/// One level's per-configuration values and CPU seconds.
struct Level {
    label: String,
    family: &'static str,
    n: usize,
    order: usize,
    two_body: bool,
    values: Vec<Observables<f64>>,
    cpu: Vec<f64>,
}

impl Level {
    /// The level's own estimate, as the precision scheme reports a single level: its mean with
    /// the finite-size terms for Dt and K (no extrapolation in L).
    fn estimate(&self, particle: &Particle, phi: f64) -> Result<Extrapolated> {
        let scheme = Scheme {
            n: self.n,
            base_order: self.order,
            high_order: self.order,
            base_configs: self.values.len(),
            series_configs: 0,
            two_body: self.two_body,
        };
        let mut tally = scheme.tally();
        for v in &self.values {
            tally.push(std::slice::from_ref(v))?;
        }
        Ok(tally.finish(&particle.coefficients, phi, self.n)?)
    }
}

fn solve_level(
    particle: &Particle,
    phi: f64,
    n: usize,
    order: usize,
    two_body: bool,
    args: &AccuracyCostArgs,
) -> Result<Level> {
    if two_body {
        particle.correction(order)?; // table cost is per job, not per configuration
    }
    let mut values = Vec::new();
    let mut cpu = Vec::new();
    for k in 0..args.configs {
        let g = csm_configs::generate(args.seed, k as u64, n, phi)?;
        let t0 = ProcessTime::now();
        let r = solve_orders(
            &g.config,
            particle,
            &[order],
            two_body,
            csm_physics::multipole::periodic::DEFAULT_TOLERANCE,
            None,
        )?;
        cpu.push(t0.elapsed().as_secs_f64());
        values.push(r[0].observables);
    }
    let family = if n != args.n {
        "N variants"
    } else if two_body {
        "two-body"
    } else {
        "no two-body"
    };
    let label = format!("N={n} L={order}{}", if two_body { " +2b" } else { "" });
    Ok(Level {
        label,
        family,
        n,
        order,
        two_body,
        values,
        cpu,
    })
}

pub fn run(args: AccuracyCostArgs) -> Result<()> {
    if args.configs < 2
        || args.max_order < 2
        || args.max_order > 8
        || !(1..=args.max_order).contains(&args.base_order)
    {
        bail!("need --configs >= 2, 2 <= --max-order <= 8 and 1 <= --base-order <= --max-order");
    }
    let table = published()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let csv_path = args.out.join("accuracy_cost.csv");
    let mut csv = std::fs::File::create(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    writeln!(
        csv,
        "gamma,y,phi,quantity,level,N,L,two_body,configs,cpu_seconds_per_config,table_cpu_seconds,value,stderr,best,error_vs_best,published,error_vs_published"
    )?;
    for spec in &args.points {
        let (gamma, y, phi) = parse_point(spec)?;
        eprintln!("accuracy-cost: gamma {gamma}, y {y}, phi {phi}");
        let particle = Particle::new(gamma, y, 20)?;
        let t_table = ProcessTime::now();
        particle.correction(args.base_order)?;
        let table_cpu = t_table.elapsed().as_secs_f64();
        let levels = solve_levels(&particle, phi, &args)?;
        let best = best_estimate(&particle, phi, &levels, &args)?;
        let key = Point::new(if y.is_infinite() { 10.0 } else { y }, gamma, phi);
        let mut chart_series: BTreeMap<usize, ChartSeries> = BTreeMap::new();
        for l in &levels {
            let cpu = l.cpu.iter().sum::<f64>() / l.cpu.len() as f64;
            let own = l.estimate(&particle, phi)?.estimates();
            for (q, ((name, e), (_, b))) in own.named().zip(best.named()).enumerate() {
                let (value, se) = (e.value, e.standard_error);
                let pubv = table.get(&(key, name.to_string())).copied();
                let err_best = ((value - b.value) / b.value).abs();
                writeln!(
                    csv,
                    "{gamma},{y},{phi},{name},{},{},{},{},{},{cpu:.4},{table_cpu:.1},{value:.6},{se:.6},{:.6},{err_best:.5},{},{}",
                    l.label,
                    l.n,
                    l.order,
                    l.two_body,
                    l.values.len(),
                    b.value,
                    pubv.map_or(String::new(), |p| p.to_string()),
                    pubv.map_or(String::new(), |p| format!("{:.5}", ((value - p) / p).abs()))
                )?;
                chart_series
                    .entry(q)
                    .or_default()
                    .entry(l.family)
                    .or_default()
                    .push((cpu, err_best.max(1e-5), 0.0));
            }
        }
        charts(&args, (gamma, y, phi), chart_series)?;
        csv.flush()?;
    }
    println!("wrote {}", csv_path.display());
    Ok(())
}

/// Every level of one point: orders 1 to `max_order` at N with and without the two-body
/// correction, then the base order with it at each other N.
fn solve_levels(particle: &Particle, phi: f64, args: &AccuracyCostArgs) -> Result<Vec<Level>> {
    let mut levels = Vec::new();
    for order in 1..=args.max_order {
        for two_body in [false, true] {
            let l = solve_level(particle, phi, args.n, order, two_body, args)?;
            eprintln!(
                "  {}: {:.2} CPU s per configuration",
                l.label,
                l.cpu.iter().sum::<f64>() / l.cpu.len() as f64
            );
            levels.push(l);
        }
    }
    for &n in &args.other_n {
        let l = solve_level(particle, phi, n, args.base_order, true, args)?;
        eprintln!(
            "  {}: {:.2} CPU s per configuration",
            l.label,
            l.cpu.iter().sum::<f64>() / l.cpu.len() as f64
        );
        levels.push(l);
    }
    Ok(levels)
}

/// Best estimate: the two-body ladder at N from base_order up, tail and finite-size terms
/// included (the precision scheme with every configuration in the order series).
fn best_estimate(
    particle: &Particle,
    phi: f64,
    levels: &[Level],
    args: &AccuracyCostArgs,
) -> Result<Observables<csm_physics::extrapolation::Estimate>> {
    let ladder: BTreeMap<usize, &Level> = levels
        .iter()
        .filter(|l| l.n == args.n && l.two_body)
        .map(|l| (l.order, l))
        .collect();
    let best_scheme = Scheme {
        n: args.n,
        base_order: args.base_order,
        high_order: args.max_order,
        base_configs: args.configs,
        series_configs: args.configs,
        two_body: true,
    };
    let mut tally = best_scheme.tally();
    for k in 0..args.configs {
        let values: Vec<Observables<f64>> = best_scheme
            .orders_of(k)
            .map(|o| ladder[&o].values[k])
            .collect();
        tally.push(&values)?;
    }
    Ok(tally
        .finish(&particle.coefficients, phi, args.n)?
        .estimates())
}

/// One chart per coefficient of one point: error against CPU time, a series per family.
fn charts(
    args: &AccuracyCostArgs,
    (gamma, y, phi): (f64, f64, f64),
    chart_series: BTreeMap<usize, ChartSeries>,
) -> Result<()> {
    for (q, families) in chart_series {
        let series: Vec<Series> = families
            .into_iter()
            .enumerate()
            .map(|(c, (name, pts))| Series {
                name: name.to_string(),
                points: pts,
                filled: true,
                colour: c,
            })
            .collect();
        let file = args.out.join(format!(
            "accuracy_cost_g{gamma}_y{y}_phi{phi}_{}.svg",
            QUANTITIES[q]
        ));
        chart(
            &file,
            &format!(
                "{}: |error| vs best estimate, gamma {gamma}, y {y}, phi {phi}",
                QUANTITIES[q]
            ),
            "CPU seconds per configuration",
            "relative error (floor 1e-5)",
            (Axes::LogLog, Legend::UpperRight),
            &series,
        )?;
    }
    Ok(())
}
