//! `csm coverage`: are the reported standard errors honest? The precision scheme is run at
//! each state point on R independent configuration streams (seeds `first_seed ..
//! first_seed + R`), exactly as the service and `csm reproduce` run it, and each coefficient's
//! R estimates are compared with the standard errors they report:
//!
//! * `chi2 = sum_r (x_r - x_w)^2 / s_r^2` about the inverse-variance weighted mean `x_w`, on
//!   R - 1 degrees of freedom, and its upper-tail probability `p` (chi-squared distribution);
//! * the fractions of seeds within 1 and 2 standard errors of the mean of the *other* seeds
//!   (`|x_r - x_-r| <= k sqrt(s_r^2 + se(x_-r)^2)`; 0.683 and 0.954 for honest normal errors);
//! * the seed-to-seed scatter (sample standard deviation of the x_r) over the root mean
//!   square of the reported s_r: 1 for honest errors, above 1 when they are too small;
//! * the same test with each estimate's degrees of freedom (`chi2_t`, `p_t`): a standard
//!   error estimated from few configurations is itself uncertain, so `(x_r - x_-r) / s_r`
//!   follows Student's t rather than the normal law and `chi2` exceeds its degrees of
//!   freedom even for unbiased errors (by `dof / (dof - 2)` on average). Each standardized
//!   deviation is mapped through the t distribution of its reported `dof` to a normal score
//!   `u_r`, and `chi2_t = sum u_r^2` is tested on R degrees of freedom. This is the test of
//!   the errors as reported: the standard error with its degrees of freedom.
//!
//! Only the statistical error is tested: the systematic error (truncation in L, finite-size
//! law) is the same for every seed and cannot show in their scatter. The statistics are
//! `csm_models::stats::coverage`; this module runs the seeds and writes the tables. Writes
//! `OUT/coverage.csv` (one row per point and coefficient) and `OUT/seeds.csv` (every seed's
//! estimate), and prints the table.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_compute::series::Particle;
use csm_models::stats::{Coverage, coverage};
use csm_physics::extrapolation::Estimate;

use crate::accuracy_cost::parse_point;
use crate::atlas_jobs::ServiceArgs;
use crate::reproduce::{QUANTITIES, SchemeArgs, run_point};

#[derive(Args, Debug)]
pub struct CoverageArgs {
    /// State points as gamma:y:phi (y may be inf), comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1:inf:0.05,1:inf:0.25,1:inf:0.45,0.9:10:0.25,0:100:0.15"
    )]
    points: Vec<String>,
    /// Independent configuration streams (seeds) per point.
    #[arg(long, default_value_t = 30)]
    seeds: u64,
    /// Seed of the first stream (the others follow it).
    #[arg(long, default_value_t = 1001)]
    first_seed: u64,
    /// The scheme run on every stream (its --seed is replaced by each stream's).
    #[command(flatten)]
    scheme: SchemeArgs,
    /// Test the planner's target job instead of a fixed scheme: the job a user submits with
    /// this relative target (and a computation asked for), run through the service on every
    /// seed, rounds and stopping included (the scheme options are then unused).
    #[arg(long)]
    job_target: Option<f64>,
    /// Where the target jobs run (with `--job-target`).
    #[command(flatten)]
    service: ServiceArgs,
    #[arg(long, default_value = "csm-coverage")]
    out: PathBuf,
}

pub fn run(args: CoverageArgs) -> Result<()> {
    if args.seeds < 3 {
        bail!("--seeds must be at least 3 (a chi-squared test on seeds - 1 degrees of freedom)");
    }
    let points: Vec<(f64, f64, f64)> = args
        .points
        .iter()
        .map(|p| parse_point(p))
        .collect::<Result<_>>()?;
    if let Some(target) = args.job_target {
        return crate::job_coverage::run(
            &points,
            args.seeds,
            args.first_seed,
            target,
            &args.service,
            &args.out,
        );
    }
    args.scheme.check()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let seeds_path = args.out.join("seeds.csv");
    let mut seeds_csv = std::fs::File::create(&seeds_path)
        .with_context(|| format!("writing {}", seeds_path.display()))?;
    writeln!(
        seeds_csv,
        "gamma,y,phi,seed,quantity,value,stderr,dof,systematic,finite_size_term"
    )?;
    let path = args.out.join("coverage.csv");
    let mut csv =
        std::fs::File::create(&path).with_context(|| format!("writing {}", path.display()))?;
    writeln!(csv, "gamma,y,phi,quantity,scheme,{}", Coverage::CSV_HEADER)?;
    let scheme_text = args.scheme.scheme().describe();
    println!(
        "coverage of the reported standard errors: {scheme_text}, seeds {}..{}",
        args.first_seed,
        args.first_seed + args.seeds - 1
    );
    println!(
        "{:>22} {:>4} {:>10} {:>10} {:>5} {:>8} {:>8} {:>9} {:>8} {:>9} {:>6} {:>6}",
        "point",
        "q",
        "mean",
        "stderr",
        "dof",
        "scatter",
        "chi2/dof",
        "p",
        "chi2_t/R",
        "p_t",
        "1 se",
        "2 se"
    );
    for (gamma, y, phi) in points {
        let particle = Particle::new(gamma, y, 20)?;
        let mut per_quantity: [Vec<(f64, f64, f64)>; 4] = Default::default();
        for r in 0..args.seeds {
            let seed = args.first_seed + r;
            let scheme = SchemeArgs {
                seed,
                ..args.scheme.clone()
            };
            let result = run_point(&particle, phi, &scheme, None)
                .with_context(|| format!("gamma {gamma}, y {y}, phi {phi}, seed {seed}"))?;
            let e = result.estimates;
            let all: [(Option<Estimate>, f64); 4] = [
                (Some(e.dt), e.dt_finite_size),
                (Some(e.dr), 0.0),
                (Some(e.k), e.k_finite_size),
                (e.eta, 0.0),
            ];
            for (i, (est, fs)) in all.into_iter().enumerate() {
                let Some(est) = est else { continue };
                writeln!(
                    seeds_csv,
                    "{gamma},{y},{phi},{seed},{},{},{},{},{},{fs}",
                    QUANTITIES[i], est.value, est.standard_error, est.dof, est.systematic
                )?;
                per_quantity[i].push((est.value, est.standard_error, est.dof));
            }
        }
        for (i, estimates) in per_quantity.iter().enumerate() {
            let label = format!("{gamma}:{y}:{phi}");
            let Some(c) = coverage(estimates) else {
                println!(
                    "{label:>22} {:>4} not tested: the same value on every configuration (no statistical error)",
                    QUANTITIES[i]
                );
                continue;
            };
            println!(
                "{label:>22} {:>4} {:>10.6} {:>10.2e} {:>5.0} {:>8.2} {:>8.2} {:>9.2e} {:>8.2} {:>9.2e} {:>6.2} {:>6.2}",
                QUANTITIES[i],
                c.mean,
                c.reported,
                c.median_dof,
                c.scatter_over_reported,
                c.chi2 / c.dof as f64,
                c.p,
                c.chi2_t / c.seeds as f64,
                c.p_t,
                c.within_1,
                c.within_2
            );
            writeln!(
                csv,
                "{gamma},{y},{phi},{},\"{scheme_text}\",{}",
                QUANTITIES[i],
                c.csv_fields()
            )?;
        }
    }
    println!("wrote {} and {}", path.display(), seeds_path.display());
    Ok(())
}
