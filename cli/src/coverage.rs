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
//! law) is the same for every seed and cannot show in their scatter. Writes
//! `OUT/coverage.csv` (one row per point and coefficient) and `OUT/seeds.csv` (every seed's
//! estimate), and prints the table.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_compute::series::Particle;
use csm_physics::extrapolation::Estimate;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal, StudentsT};

use crate::accuracy_cost::parse_point;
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
    #[arg(long, default_value = "csm-coverage")]
    out: PathBuf,
}

/// The coverage of one coefficient at one point.
#[derive(Clone, Debug, PartialEq)]
pub struct Coverage {
    pub seeds: usize,
    /// Inverse-variance weighted mean of the seeds' values.
    pub mean: f64,
    pub chi2: f64,
    pub dof: usize,
    /// Upper-tail probability of `chi2` on `dof` degrees of freedom.
    pub p: f64,
    pub within_1: f64,
    pub within_2: f64,
    /// Sample standard deviation of the values over the RMS of their reported errors.
    pub scatter_over_reported: f64,
    /// RMS of the reported standard errors.
    pub reported: f64,
    /// `sum u_r^2` of the t-calibrated normal scores, on `seeds` degrees of freedom.
    pub chi2_t: f64,
    /// Its upper-tail probability.
    pub p_t: f64,
    /// Median of the reported degrees of freedom.
    pub median_dof: f64,
}

/// The coverage of R estimates `(value, standard error, degrees of freedom)`; `None` below
/// three estimates or with a standard error that is not positive and finite, or negligible
/// against its value (a coefficient that does not depend on the configuration, like Dr at
/// order 1).
pub fn coverage(with_dof: &[(f64, f64, f64)]) -> Option<Coverage> {
    let estimates: Vec<(f64, f64)> = with_dof.iter().map(|&(x, s, _)| (x, s)).collect();
    let r = estimates.len();
    if r < 3
        || estimates
            .iter()
            .any(|(x, s)| !(s.is_finite() && *s > 1e-12 * x.abs()))
    {
        return None;
    }
    let weighted = |skip: Option<usize>| {
        let (mut sw, mut swx) = (0.0, 0.0);
        for (i, (x, s)) in estimates.iter().enumerate() {
            if Some(i) != skip {
                let w = 1.0 / (s * s);
                sw += w;
                swx += w * x;
            }
        }
        (swx / sw, 1.0 / sw)
    };
    let (mean, _) = weighted(None);
    let chi2: f64 = estimates
        .iter()
        .map(|(x, s)| ((x - mean) / s).powi(2))
        .sum();
    let dof = r - 1;
    let p = ChiSquared::new(dof as f64).ok()?.sf(chi2);
    let (mut in1, mut in2) = (0usize, 0usize);
    let normal = Normal::standard();
    let mut chi2_t = 0.0;
    for (i, (x, s)) in estimates.iter().enumerate() {
        let (others, var) = weighted(Some(i));
        let z = (x - others) / (s * s + var).sqrt();
        in1 += usize::from(z.abs() <= 1.0);
        in2 += usize::from(z.abs() <= 2.0);
        let dof = with_dof[i].2;
        let u = if dof.is_finite() {
            let t = StudentsT::new(0.0, 1.0, dof).ok()?;
            // The upper tail where it is small, so that large |z| keep their precision.
            let tail = t.sf(z.abs()).clamp(1e-300, 0.5);
            -normal.inverse_cdf(tail)
        } else {
            z.abs()
        };
        chi2_t += u * u;
    }
    let p_t = ChiSquared::new(r as f64).ok()?.sf(chi2_t);
    let mut dofs: Vec<f64> = with_dof.iter().map(|e| e.2).collect();
    dofs.sort_by(f64::total_cmp);
    let median_dof = dofs[r / 2];
    let plain = estimates.iter().map(|(x, _)| x).sum::<f64>() / r as f64;
    let sd = (estimates
        .iter()
        .map(|(x, _)| (x - plain).powi(2))
        .sum::<f64>()
        / (r - 1) as f64)
        .sqrt();
    let reported = (estimates.iter().map(|(_, s)| s * s).sum::<f64>() / r as f64).sqrt();
    Some(Coverage {
        seeds: r,
        mean,
        chi2,
        dof,
        p,
        within_1: in1 as f64 / r as f64,
        within_2: in2 as f64 / r as f64,
        scatter_over_reported: sd / reported,
        reported,
        chi2_t,
        p_t,
        median_dof,
    })
}

pub fn run(args: CoverageArgs) -> Result<()> {
    args.scheme.check()?;
    if args.seeds < 3 {
        bail!("--seeds must be at least 3 (a chi-squared test on seeds - 1 degrees of freedom)");
    }
    let points: Vec<(f64, f64, f64)> = args
        .points
        .iter()
        .map(|p| parse_point(p))
        .collect::<Result<_>>()?;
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
    writeln!(
        csv,
        "gamma,y,phi,quantity,seeds,scheme,mean,reported_stderr,median_stderr_dof,scatter_over_reported,chi2,dof,p,chi2_t,p_t,within_1,within_2"
    )?;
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
                "{gamma},{y},{phi},{},{},\"{scheme_text}\",{},{},{},{},{},{},{},{},{},{},{}",
                QUANTITIES[i],
                c.seeds,
                c.mean,
                c.reported,
                c.median_dof,
                c.scatter_over_reported,
                c.chi2,
                c.dof,
                c.p,
                c.chi2_t,
                c.p_t,
                c.within_1,
                c.within_2
            )?;
        }
    }
    println!("wrote {} and {}", path.display(), seeds_path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Honest errors of a known distribution: chi2 near its dof, coverage near 68 % and 95 %;
    /// errors reported half as large: rejected.
    #[test]
    fn honest_errors_pass_and_halved_errors_fail() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let normal = |rng: &mut rand::rngs::StdRng| {
            // Box-Muller.
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let honest: Vec<(f64, f64, f64)> = (0..400)
            .map(|i| {
                let s = 0.01 * (1.0 + (i % 3) as f64);
                (1.0 + s * normal(&mut rng), s, f64::INFINITY)
            })
            .collect();
        let c = coverage(&honest).unwrap();
        assert!(c.p > 0.01, "{c:?}");
        assert!(
            (c.within_1 - 0.683).abs() < 0.06 && (c.within_2 - 0.954).abs() < 0.03,
            "{c:?}"
        );
        assert!((c.scatter_over_reported - 1.0).abs() < 0.2, "{c:?}");
        assert!(c.p_t > 0.01, "{c:?}");
        let halved: Vec<(f64, f64, f64)> =
            honest.iter().map(|(x, s, d)| (*x, s / 2.0, *d)).collect();
        let c = coverage(&halved).unwrap();
        assert!(c.p < 1e-6 && c.p_t < 1e-6 && c.within_1 < 0.5, "{c:?}");
        assert!(coverage(&honest[..2]).is_none());
    }

    /// Means of 5 values with their own sample standard errors: unbiased, but t-distributed
    /// on 4 degrees of freedom. The plain chi-squared rejects them, the t-calibrated one
    /// accepts them; told the wrong (infinite) dof, it rejects them too.
    #[test]
    fn errors_from_few_values_pass_with_their_degrees_of_freedom() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let mut normal = move || {
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let estimates: Vec<(f64, f64, f64)> = (0..600)
            .map(|_| {
                let xs: Vec<f64> = (0..5).map(|_| 2.0 + 0.1 * normal()).collect();
                let s = csm_physics::extrapolation::Stats::from_values(&xs);
                (s.mean, s.standard_error().unwrap(), 4.0)
            })
            .collect();
        let c = coverage(&estimates).unwrap();
        assert!(c.p < 1e-6, "{c:?}");
        assert!(c.p_t > 0.01, "{c:?}");
        let as_if_normal: Vec<(f64, f64, f64)> = estimates
            .iter()
            .map(|(x, s, _)| (*x, *s, f64::INFINITY))
            .collect();
        assert!(coverage(&as_if_normal).unwrap().p_t < 1e-6);
    }
}
