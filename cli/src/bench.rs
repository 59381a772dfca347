//! `csm bench`: timings printed, never asserted (speed is measured in benchmarks, not tests).

use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use csm_physics::CoreShell;

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchKind,
}

#[derive(Subcommand, Debug)]
enum BenchKind {
    /// Time to compute all single-particle coefficients up to --lmax for one (gamma, y), for a
    /// case in each evaluation branch (or only the one given).
    Single {
        #[arg(long, value_parser = csm_shared::args::unit_interval, requires = "y")]
        gamma: Option<f64>,
        #[arg(long, value_parser = csm_shared::args::non_negative_or_inf, requires = "gamma")]
        y: Option<f64>,
        #[arg(long, default_value_t = 16)]
        lmax: usize,
        /// Repetitions per case (the median and the fastest are printed).
        #[arg(long, default_value_t = 21)]
        repeat: usize,
    },
    /// Per-configuration cost of the multipole solve (unbounded or periodic): assembly, the
    /// box's Ewald tables, Cholesky and projections, peak memory, and a bare faer Cholesky of
    /// the same dimension in the same run.
    Solve {
        /// Particle counts.
        #[arg(long, value_delimiter = ',', default_value = "2,64,256")]
        n: Vec<usize>,
        /// Multipole orders.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3,4")]
        orders: Vec<usize>,
        /// Volume fraction of the hard-sphere configuration (generated, seed 1, index 0; its
        /// periodic box is ignored: the particles are solved in unbounded fluid).
        #[arg(long, default_value_t = 0.25)]
        phi: f64,
        #[arg(long, value_parser = csm_shared::args::unit_interval, default_value_t = 0.9)]
        gamma: f64,
        #[arg(long, value_parser = csm_shared::args::non_negative_or_inf, default_value_t = 20.0)]
        y: f64,
        /// Solve in the periodic cube of the configuration (Ewald sums) instead of unbounded fluid.
        #[arg(long)]
        periodic: bool,
        /// Configurations per case (indices 0.., seed 1), as in one level of a plan: the times
        /// are medians over them, and the box's Ewald tables are built once and shared.
        #[arg(long, default_value_t = 4)]
        configs: usize,
    },
    /// Cost of accuracy on demand: the atlas's answer, then `csm run --target T` for every
    /// scene and target, CPU seconds against the achieved total errors and the published
    /// values (CSV and SVG).
    Planner {
        /// Scenes gamma:y:phi (comma-separated).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "1:inf:0.45,0.9:10:0.25,0:100:0.15,0.6:100:0.05,0.85:15:0.2"
        )]
        scenes: Vec<String>,
        /// Targets (relative total error).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "0.2,0.05,0.02,0.01,0.005"
        )]
        targets: Vec<f64>,
        /// Targets at which the fixed plan of before the planner is also run, for comparison
        /// (none by default: at 0.01 it costs minutes per scene).
        #[arg(long, value_delimiter = ',')]
        fixed_targets: Vec<f64>,
        /// Local solver threads of each run (default: the number of cores).
        #[arg(long)]
        threads: Option<u16>,
        /// Compute every target (`csm run --compute`), also those the atlas already meets.
        #[arg(long)]
        compute: bool,
        /// Run nothing: redraw OUT/planner.svg from the recorded OUT/planner.csv.
        #[arg(long)]
        replot: bool,
        #[arg(long, default_value = "csm-bench-planner")]
        out: std::path::PathBuf,
    },
    /// Cost of the two-body tables: the exact table (order-40 pair solves on the grid) and the
    /// per-order corrections, by the dense N-body pair solve and by the coaxial one, in the
    /// same run; then the same table read back from a fresh disk cache (warm).
    TwoBody {
        /// Particle models `gamma:y` (comma-separated).
        #[arg(long, value_delimiter = ',', default_value = "1:inf,0.9:20,0:50")]
        models: Vec<String>,
        /// Orders of the per-order corrections.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5")]
        orders: Vec<usize>,
        /// Skip the dense solver (it takes about a minute per model).
        #[arg(long)]
        no_dense: bool,
    },
    /// Cost of one atlas answer (`csm estimate`, `GET /v1/estimate` without HTTP): per call
    /// over random points covering the atlas (gamma uniform, y = 3u/(1-u), phi uniform up
    /// to the atlas's largest), median and tail; the atlas's parsing and leave-one-out
    /// measurement once, apart.
    Atlas {
        /// Random points.
        #[arg(long, default_value_t = 10_000)]
        points: usize,
        /// An atlas file instead of the embedded atlas of record.
        #[arg(long)]
        atlas: Option<std::path::PathBuf>,
    },
    /// Cost of H(q) per configuration against the periodic solve it is computed from, in the
    /// same run: the median over configurations of each.
    Hq {
        /// Particle counts.
        #[arg(long, value_delimiter = ',', default_value = "64")]
        n: Vec<usize>,
        /// Volume fractions.
        #[arg(long, value_delimiter = ',', default_value = "0.05,0.25,0.45")]
        phi: Vec<f64>,
        /// Largest |q| b.
        #[arg(long, value_delimiter = ',', default_value = "8,12")]
        q_max: Vec<f64>,
        /// Multipole order of the solve.
        #[arg(long, default_value_t = 3)]
        order: usize,
        /// Configurations per case (indices 0.., seed 1).
        #[arg(long, default_value_t = 4)]
        configs: usize,
    },
}

/// `csm bench hq`.
fn bench_hq(
    ns: &[usize],
    phis: &[f64],
    q_maxes: &[f64],
    order: usize,
    configs: usize,
) -> Result<()> {
    use csm_physics::multipole::hydrodynamic_function::shells;
    use csm_physics::multipole::solver::Boundary;
    let coefficients = CoreShell::new(1.0, f64::INFINITY)?.coefficients(order.max(2))?;
    println!(
        "{:>5} {:>6} {:>6} {:>8} {:>7} {:>10} {:>10} {:>8}",
        "N", "phi", "q_max", "vectors", "shells", "solve s", "H(q) s", "ratio"
    );
    for &n in ns {
        for &phi in phis {
            let mut solves = Vec::new();
            let mut hq: Vec<Vec<(f64, usize)>> = vec![Vec::new(); q_maxes.len()];
            for k in 0..configs {
                let config = csm_configs::generate(1, k as u64, n, phi)?.config;
                let boundary = Boundary::Periodic {
                    box_length: config.box_length,
                    tolerance: csm_physics::multipole::periodic::DEFAULT_TOLERANCE,
                };
                let t0 = Instant::now();
                let sol = csm_physics::two_body::corrected::solve_corrected(
                    &config.positions,
                    &boundary,
                    &coefficients,
                    order,
                    None,
                )?;
                solves.push(t0.elapsed().as_secs_f64());
                for (i, &q_max) in q_maxes.iter().enumerate() {
                    let t0 = Instant::now();
                    let out = shells(
                        &sol,
                        &config.positions,
                        config.box_length,
                        &coefficients,
                        q_max,
                    )?;
                    hq[i].push((t0.elapsed().as_secs_f64(), out.len()));
                }
            }
            let solve = median(&solves);
            for (i, &q_max) in q_maxes.iter().enumerate() {
                let t = median(&hq[i].iter().map(|x| x.0).collect::<Vec<_>>());
                let shells = hq[i][0].1;
                let l = csm_configs::box_edge(n, phi);
                let m = q_max * l / (2.0 * std::f64::consts::PI);
                println!(
                    "{n:>5} {phi:>6} {q_max:>6} {:>8.0} {shells:>7} {solve:>10.4} {t:>10.4} {:>8.3}",
                    4.0 / 3.0 * std::f64::consts::PI * m * m * m,
                    t / solve
                );
            }
        }
    }
    println!(
        "(hard spheres, L = {order}, no two-body correction; medians over {configs} configurations; both on one thread)"
    );
    Ok(())
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.what {
        BenchKind::Atlas { points, atlas } => bench_atlas(points, atlas.as_ref()),
        BenchKind::Hq {
            n,
            phi,
            q_max,
            order,
            configs,
        } => rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .context("a one-thread pool")?
            .install(|| bench_hq(&n, &phi, &q_max, order, configs)),
        BenchKind::Planner {
            replot: true, out, ..
        } => {
            let svg = crate::bench_planner::plot(&out)?;
            println!("wrote {}", svg.display());
            Ok(())
        }
        BenchKind::Planner {
            scenes,
            targets,
            fixed_targets,
            threads,
            compute,
            replot: false,
            out,
        } => crate::bench_planner::run(
            &crate::bench_planner::Request {
                scenes: &scenes,
                targets: &targets,
                fixed_targets: &fixed_targets,
                threads,
                compute,
            },
            &out,
        ),
        BenchKind::Single {
            gamma,
            y,
            lmax,
            repeat,
        } => {
            let cases: Vec<(f64, f64)> = match (gamma, y) {
                (Some(g), Some(y)) => vec![(g, y)],
                _ => vec![
                    (0.5, 10.0),
                    (0.9, 100.0),
                    (0.0, 1e6),
                    (0.97, 0.5),
                    (0.6, 1e-3),
                    (0.0, 1e-6),
                    (0.3, 1e-25),
                    (0.9, 1e12),
                ],
            };
            println!("single-particle coefficients, l = 1..{lmax}, {repeat} repetitions per case");
            println!(
                "{:>8} {:>10} {:>14} {:>14}  method",
                "gamma", "y", "median [us]", "fastest [us]"
            );
            for (g, y) in cases {
                let particle = CoreShell::new(g, y)?;
                let mut times = Vec::with_capacity(repeat);
                let mut method = String::new();
                for _ in 0..repeat.max(1) {
                    let t = Instant::now();
                    let c = particle.coefficients(lmax)?;
                    times.push(t.elapsed().as_secs_f64() * 1e6);
                    method = c.method.to_string();
                }
                times.sort_by(f64::total_cmp);
                println!(
                    "{g:>8} {y:>10.3e} {:>14.1} {:>14.1}  {method}",
                    times[times.len() / 2],
                    times[0]
                );
            }
            Ok(())
        }
        BenchKind::Solve {
            n,
            orders,
            phi,
            gamma,
            y,
            periodic,
            configs,
        } => bench_solve(&n, &orders, phi, gamma, y, periodic, configs),
        BenchKind::TwoBody {
            models,
            orders,
            no_dense,
        } => bench_two_body(&models, &orders, !no_dense),
    }
}

/// Peak resident memory since the last reset, in MiB (Linux; `None` elsewhere).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Resets the peak-RSS counter so each case reports its own peak (Linux >= 4.0).
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Seconds of a bare faer Cholesky of dimension `a.nrows()`, refilled in place with a
/// diagonally dominant symmetric matrix (positive definite, the size and layout of M): the
/// same buffer for every call, so that the baseline pays no first touch of fresh memory.
fn bare_cholesky_seconds(a: &mut faer::Mat<f64>) -> f64 {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::factor::{
        LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
    };
    let dim = a.nrows();
    for j in 0..dim {
        for (i, v) in a.col_as_slice_mut(j).iter_mut().enumerate() {
            *v = if i == j {
                dim as f64
            } else {
                (((i * 7 + j * 13) % 17) as f64 - 8.0) / 17.0
            };
        }
    }
    let par = faer::Par::rayon(0);
    let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
        dim,
        par,
        Default::default(),
    ));
    let t = Instant::now();
    let _ = cholesky_in_place(
        a.as_mut(),
        LltRegularization::default(),
        par,
        MemStack::new(&mut mem),
        Default::default(),
    );
    t.elapsed().as_secs_f64()
}

fn bench_solve(
    ns: &[usize],
    orders: &[usize],
    phi: f64,
    gamma: f64,
    y: f64,
    periodic: bool,
    configs: usize,
) -> Result<()> {
    use csm_physics::multipole::basis::block_size;
    use csm_physics::multipole::periodic::DEFAULT_TOLERANCE;
    use csm_physics::multipole::periodic_setup::cache::{clear_setup_cache, setup_cache_stats};
    use csm_physics::multipole::solver::{Boundary, SolveOptions, solve};
    let configs = configs.max(1);
    let coefficients =
        CoreShell::new(gamma, y)?.coefficients(orders.iter().copied().max().unwrap_or(1).max(2))?;
    let kind = if periodic {
        format!("periodic (Ewald, tolerance {DEFAULT_TOLERANCE:e})")
    } else {
        "unbounded".to_string()
    };
    println!(
        "{kind} multipole solve, gamma = {gamma}, y = {y}, configurations 0..{configs} of phi = {phi} (seed 1), {} threads; seconds per configuration (medians)",
        rayon::current_num_threads()
    );
    println!(
        "{:>5} {:>2} {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>9} {:>10} {:>9} {:>14}",
        "N",
        "L",
        "dim",
        "assemble",
        "ewald-set",
        "cholesky",
        "project",
        "total [s]",
        "bare [s]",
        "ratio",
        "peak MiB",
        "set-up MiB",
        "residual",
        "Dt/D0t(self)"
    );
    for &n in ns {
        let generated: Vec<_> = (0..configs)
            .map(|k| csm_configs::generate(1, k as u64, n, phi))
            .collect::<Result<_, _>>()?;
        let boundary = if periodic {
            Boundary::Periodic {
                box_length: generated[0].config.box_length,
                tolerance: DEFAULT_TOLERANCE,
            }
        } else {
            Boundary::Unbounded
        };
        for &order in orders {
            let dim = n * block_size(order);
            clear_setup_cache();
            reset_peak_rss();
            // Each configuration's solve is followed by a bare Cholesky of the same dimension,
            // so that the two see the same machine; the columns are medians over the
            // configurations (a noisy neighbour on a shared machine moves means, not medians).
            let (mut assembly, mut factor, mut project, mut bare) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut setup = 0.0;
            let mut bare_matrix = faer::Mat::<f64>::zeros(dim, dim);
            let mut residual = 0.0f64;
            let mut self_t = 0.0;
            for g in &generated {
                let sol = solve(
                    &g.config.positions,
                    &boundary,
                    &coefficients,
                    order,
                    SolveOptions::default(),
                )?;
                // The box tables are built by the first configuration and shared by the others:
                // their cost is shown spread over the configurations, as in a level.
                assembly.push(sol.seconds_assembly - sol.seconds_ewald_setup);
                setup += sol.seconds_ewald_setup;
                factor.push(sol.seconds_factor);
                project.push(sol.seconds_projection);
                residual = residual.max(sol.residual);
                self_t +=
                    csm_physics::multipole::observables::transport(&sol, &coefficients, None).dt;
                bare.push(bare_cholesky_seconds(&mut bare_matrix));
            }
            // The baseline's matrix stays resident beside the solves: not the solve's memory.
            let peak =
                peak_rss_mib().unwrap_or(f64::NAN) - (dim * dim * 8) as f64 / f64::powi(1024.0, 2);
            let setup_mib = setup_cache_stats().bytes as f64 / f64::powi(1024.0, 2);
            let k = configs as f64;
            let setup = setup / k;
            let totals: Vec<f64> = (0..configs)
                .map(|c| assembly[c] + setup + factor[c] + project[c])
                .collect();
            let ratios: Vec<f64> = (0..configs).map(|c| totals[c] / bare[c]).collect();
            let (assembly, factor, project) =
                (median(&assembly), median(&factor), median(&project));
            let (total, bare, ratio) = (median(&totals), median(&bare), median(&ratios));
            println!(
                "{n:>5} {order:>2} {dim:>7} {assembly:>10.4} {setup:>10.4} {factor:>10.4} {project:>10.4} {total:>10.4} {bare:>10.4} {ratio:>7.2} {peak:>9.0} {setup_mib:>10.2} {residual:>9.1e} {:>14.8}",
                self_t / k,
            );
        }
    }
    println!(
        "medians over the configurations; assemble excludes ewald-set (the box's Ewald tables, built once per box and order and shared by every configuration, shown spread over the {configs}); ratio = median over the configurations of (assemble + ewald-set + cholesky + project) / bare Cholesky of the same dimension run just after it; Dt/D0t(self) is the mean over the configurations"
    );
    Ok(())
}

/// The heading of `csm bench two-body`: what is timed, and the columns.
fn print_two_body_header(grid_points: usize, orders: &[usize]) {
    use csm_physics::two_body::EXACT_ORDER;
    println!(
        "two-body tables, {grid_points} grid points, {} threads",
        rayon::current_num_threads()
    );
    println!(
        "  pair solves at orders 18-20 (the table before the coaxial solver), dense and coaxial;"
    );
    println!(
        "  corrections at orders {orders:?}, dense and coaxial; the table in use (order {EXACT_ORDER}, coaxial) cold and from a fresh disk cache"
    );
    println!(
        "{:>16} {:>22} {:>10} {:>10} {:>8}",
        "model", "what", "dense [s]", "coax [s]", "ratio"
    );
}

/// A particle model given as `gamma:y`.
fn parse_model(m: &str) -> Result<(f64, f64)> {
    let (g, y) = m
        .split_once(':')
        .with_context(|| format!("model {m:?}: expected gamma:y"))?;
    Ok((
        csm_shared::args::unit_interval(g).map_err(anyhow::Error::msg)?,
        csm_shared::args::non_negative_or_inf(y).map_err(anyhow::Error::msg)?,
    ))
}

/// The largest difference of the coaxial from the dense pair solves, each element relative to
/// the geometric mean of its two diagonal elements (or to itself where that is larger), since
/// the blocks mix entries of very different sizes.
fn largest_difference(coaxial: &[Vec<faer::Mat<f64>>], dense: &[Vec<faer::Mat<f64>>]) -> f64 {
    let mut worst = 0.0f64;
    for (a, b) in coaxial.iter().flatten().zip(dense.iter().flatten()) {
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                let scale = (b[(i, i)].abs() * b[(j, j)].abs())
                    .sqrt()
                    .max(b[(i, j)].abs());
                worst = worst.max((a[(i, j)] - b[(i, j)]).abs() / scale);
            }
        }
    }
    worst
}

fn bench_two_body(models: &[String], orders: &[usize], dense: bool) -> Result<()> {
    use csm_compute::pair_cache::{self, ModelKey};
    use csm_physics::multipole::solver::dense_pair_grand_resistance;
    use csm_physics::two_body::{
        EXACT_ORDER, ExactPairTable, PairGrandFn, coaxial_grand, grid_separations,
    };
    use rayon::prelude::*;
    let dense_fn = |c: &csm_physics::Coefficients, s: f64, orders: &[usize]| {
        orders
            .iter()
            .map(|&o| dense_pair_grand_resistance(c, s, o))
            .collect()
    };
    let dense_fn: &PairGrandFn = &dense_fn;
    let coaxial_fn: &PairGrandFn = &coaxial_grand;
    // The pair solves of a table at the dense solver's highest order (what the table was
    // built from before the coaxial solver): orders 18..=20 on every grid point.
    let old_orders = [18, 19, 20];
    let grid = grid_separations();
    let table_solves = |c: &csm_physics::Coefficients,
                        solver: &PairGrandFn|
     -> Result<(f64, Vec<Vec<faer::Mat<f64>>>)> {
        let t = Instant::now();
        let out: Vec<Vec<faer::Mat<f64>>> = grid
            .par_iter()
            .map(|&s| solver(c, s, &old_orders))
            .collect::<Result<_, _>>()?;
        Ok((t.elapsed().as_secs_f64(), out))
    };
    let corrections = |table: &ExactPairTable,
                       c: &csm_physics::Coefficients,
                       solver: &PairGrandFn|
     -> Result<f64> {
        let t = Instant::now();
        for &o in orders {
            table.at_order_with(c, o, solver)?;
        }
        Ok(t.elapsed().as_secs_f64())
    };
    let dir = tempfile::tempdir()?;
    print_two_body_header(grid.len(), orders);
    for m in models {
        let (gamma, y) = parse_model(m)?;
        let c = CoreShell::new(gamma, y)?.coefficients(EXACT_ORDER)?;
        let key = ModelKey::of(&c).to_string();
        let row = |what: &str, dense: Option<f64>, coax: f64| match dense {
            Some(d) => println!(
                "{key:>16} {what:>22} {d:>10.3} {coax:>10.4} {:>8.1}",
                d / coax
            ),
            None => println!("{key:>16} {what:>22} {:>10} {coax:>10.4} {:>8}", "-", "-"),
        };
        let (coax_t, coax_g) = table_solves(&c, coaxial_fn)?;
        let cold = Instant::now();
        let table = ExactPairTable::new(&c)?;
        let table_t = cold.elapsed().as_secs_f64();
        let corr_coax = corrections(&table, &c, coaxial_fn)?;
        if dense {
            let (dense_t, dense_g) = table_solves(&c, dense_fn)?;
            let worst = largest_difference(&coax_g, &dense_g);
            row("pair solves 18-20", Some(dense_t), coax_t);
            row(
                "corrections",
                Some(corrections(&table, &c, dense_fn)?),
                corr_coax,
            );
            println!(
                "{:>16} {:>22} largest difference coaxial - dense {worst:.1e} (relative to the diagonal)",
                "", ""
            );
        } else {
            row("pair solves 18-20", None, coax_t);
            row("corrections", None, corr_coax);
        }
        row(
            &format!("table L={EXACT_ORDER}, cold"),
            None,
            table_t + corr_coax,
        );
        pair_cache::store(dir.path(), &ModelKey::of(&c), &table)?;
        let t = Instant::now();
        let loaded =
            pair_cache::load(dir.path(), &ModelKey::of(&c))?.context("the table just stored")?;
        let warm = t.elapsed().as_secs_f64();
        let warm_corr = corrections(&loaded, &c, coaxial_fn)?;
        row("table, warm cache", None, warm + warm_corr);
        println!(
            "{key:>16} {:>22} read {warm:.4} s + corrections {warm_corr:.4} s",
            ""
        );
    }
    println!(
        "ratio = dense / coaxial; the order-1 correction is coaxial in both rows (it needs no strain problem); \"table\" rows include the corrections; warm = read back from disk (checked)"
    );
    Ok(())
}

fn bench_atlas(points: usize, path: Option<&std::path::PathBuf>) -> Result<()> {
    let start = Instant::now();
    let atlas = crate::estimate::load(path)?;
    let load = start.elapsed().as_secs_f64();
    let phi_max = atlas.info().phi_max;
    // The same points in every run.
    let mut draw = csm_atlas::SplitMix64::new(0x6174_6c61_735f_6265);
    let mut uniform = move || draw.uniform();
    let mut times = Vec::with_capacity(points);
    let mut checksum = 0.0;
    for _ in 0..points {
        let (g, u, phi) = (uniform(), uniform(), phi_max * uniform());
        let y = 3.0 * u / (1.0 - u);
        let t = Instant::now();
        let e = atlas.estimate(g, y, phi, Some(0.01))?;
        times.push(t.elapsed().as_secs_f64());
        checksum += e.coefficients.get("dt").map_or(0.0, |v| v.value);
    }
    times.sort_by(f64::total_cmp);
    let pick = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    println!(
        "csm bench atlas: {points} random points (phi <= {phi_max}), one thread; atlas of {} nodes",
        atlas.info().nodes
    );
    println!(
        "  loading the atlas (parse + leave-one-out measurement, once per process): {:.1} ms",
        1e3 * load
    );
    println!(
        "  per answer: median {:.2} us, 90 % {:.2} us, 99 % {:.2} us, largest {:.2} us (mean Dt over the points {:.5})",
        1e6 * median(&times),
        1e6 * pick(0.9),
        1e6 * pick(0.99),
        1e6 * times[times.len() - 1],
        checksum / points as f64
    );
    Ok(())
}

/// Median of a non-empty sample (NaN for an empty one).
fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}
