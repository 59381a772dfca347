//! `csm bench`: timings printed, never asserted (speed is measured in benchmarks, not tests).

use std::time::Instant;

use anyhow::Result;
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
        #[arg(long, value_parser = crate::parse::unit_interval, requires = "y")]
        gamma: Option<f64>,
        #[arg(long, value_parser = crate::parse::non_negative_or_inf, requires = "gamma")]
        y: Option<f64>,
        #[arg(long, default_value_t = 16)]
        lmax: usize,
        /// Repetitions per case (the median and the fastest are printed).
        #[arg(long, default_value_t = 21)]
        repeat: usize,
    },
    /// Per-configuration cost of the unbounded multipole solve: assembly, Cholesky and
    /// projections, peak memory, and a bare faer Cholesky of the same dimension in the same run.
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
        #[arg(long, value_parser = crate::parse::unit_interval, default_value_t = 0.9)]
        gamma: f64,
        #[arg(long, value_parser = crate::parse::non_negative_or_inf, default_value_t = 20.0)]
        y: f64,
        /// Solve in the periodic cube of the configuration (Ewald sums) instead of unbounded fluid.
        #[arg(long)]
        periodic: bool,
    },
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.what {
        BenchKind::Single { gamma, y, lmax, repeat } => {
            let cases: Vec<(f64, f64)> = match (gamma, y) {
                (Some(g), Some(y)) => vec![(g, y)],
                _ => vec![(0.5, 10.0), (0.9, 100.0), (0.0, 1e6), (0.97, 0.5), (0.6, 1e-3), (0.0, 1e-6), (0.3, 1e-25), (0.9, 1e12)],
            };
            println!("single-particle coefficients, l = 1..{lmax}, {repeat} repetitions per case");
            println!("{:>8} {:>10} {:>14} {:>14}  method", "gamma", "y", "median [us]", "fastest [us]");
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
                println!("{g:>8} {y:>10.3e} {:>14.1} {:>14.1}  {method}", times[times.len() / 2], times[0]);
            }
            Ok(())
        }
        BenchKind::Solve { n, orders, phi, gamma, y, periodic } => bench_solve(&n, &orders, phi, gamma, y, periodic),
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

fn bare_cholesky_seconds(dim: usize) -> f64 {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::factor::{LltRegularization, cholesky_in_place, cholesky_in_place_scratch};
    // A diagonally dominant symmetric matrix: positive definite, same size and layout as M.
    let mut a = faer::Mat::<f64>::from_fn(dim, dim, |i, j| if i == j { dim as f64 } else { (((i * 7 + j * 13) % 17) as f64 - 8.0) / 17.0 });
    let par = faer::Par::rayon(0);
    let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(dim, par, Default::default()));
    let t = Instant::now();
    let _ = cholesky_in_place(a.as_mut(), LltRegularization::default(), par, MemStack::new(&mut mem), Default::default());
    t.elapsed().as_secs_f64()
}

fn bench_solve(ns: &[usize], orders: &[usize], phi: f64, gamma: f64, y: f64, periodic: bool) -> Result<()> {
    use csm_physics::multipole::basis::block_size;
    use csm_physics::multipole::solver::{Boundary, solve};
    let coefficients = CoreShell::new(gamma, y)?.coefficients(orders.iter().copied().max().unwrap_or(1).max(2))?;
    let kind = if periodic { "periodic (Ewald, tolerance 1e-10)" } else { "unbounded" };
    println!("{kind} multipole solve, gamma = {gamma}, y = {y}, configurations from phi = {phi} (seed 1), {} threads", rayon::current_num_threads());
    println!("{:>5} {:>2} {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>9} {:>9} {:>14}", "N", "L", "dim", "assemble", "ewald-set", "cholesky", "project", "total [s]", "bare [s]", "ratio", "peak MiB", "residual", "Dt/D0t(self)");
    for &n in ns {
        let generated = csm_configs::generate(1, 0, n, phi)?;
        let boundary = if periodic { Boundary::Periodic { box_length: generated.config.box_length, tolerance: 1e-10 } } else { Boundary::Unbounded };
        let positions = generated.config.positions;
        for &order in orders {
            let dim = n * block_size(order);
            reset_peak_rss();
            let sol = solve(&positions, &boundary, &coefficients, order)?;
            let peak = peak_rss_mib().unwrap_or(f64::NAN);
            let total = sol.seconds_assembly + sol.seconds_factor + sol.seconds_projection;
            let bare = bare_cholesky_seconds(dim);
            let self_t = csm_physics::multipole::observables::transport(&sol, &coefficients, None).dt;
            println!(
                "{n:>5} {order:>2} {dim:>7} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {total:>10.4} {bare:>10.4} {:>7.2} {peak:>9.0} {:>9.1e} {self_t:>14.8}",
                sol.seconds_assembly, sol.seconds_ewald_setup, sol.seconds_factor, sol.seconds_projection, total / bare, sol.residual
            );
        }
    }
    println!("assemble includes ewald-set (Ewald tables and the self term); ratio = (assembly + Cholesky + projections) / bare Cholesky of the same dimension");
    Ok(())
}
