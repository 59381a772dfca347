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
    }
}
