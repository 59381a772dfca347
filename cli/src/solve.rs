//! `csm solve` (one configuration file) and `csm virial` (two-body coefficients).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_physics::CoreShell;
use csm_physics::multipole::hydrodynamic_function::shells;
use csm_physics::multipole::observables::transport;
use csm_physics::multipole::pair::virial;
use csm_physics::multipole::solver::{Boundary, MAX_ORDER};
use csm_physics::two_body::corrected::solve_corrected;
use csm_shared::solve::{HqShell, SolveReport, VirialReport};

use csm_shared::args as parse;

#[derive(Args, Debug)]
pub struct SolveArgs {
    /// Configuration file: first line `N L` (L = 0: unbounded fluid), then N lines `x y z`.
    #[arg(long)]
    config: PathBuf,
    /// a/b in [0, 1].
    #[arg(long, value_parser = parse::unit_interval)]
    gamma: f64,
    /// kappa b in [0, inf].
    #[arg(long, value_parser = parse::non_negative_or_inf)]
    y: f64,
    /// Multipole order L.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=MAX_ORDER as i64))]
    order: u16,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// Include the 6N x 6N mobility matrix in the JSON.
    #[arg(long)]
    matrix: bool,
    /// Add the two-body (lubrication) correction to the rigid-body friction: exact pair
    /// friction minus the pair at order L for every pair closer than r_c(L). The exact pair
    /// table costs about a second on first use and is then read from the cache (--cache-dir).
    #[arg(long)]
    two_body: bool,
    /// Relative tolerance of the Ewald sums (periodic files).
    #[arg(long, value_parser = parse::tolerance, default_value_t = csm_physics::multipole::periodic::DEFAULT_TOLERANCE)]
    tolerance: f64,
    /// Add the hydrodynamic function H(q), its distinct part and S(q) per shell of wave
    /// vectors with 0 < |q| b <= QMAX (periodic files; key "hq" of the JSON).
    #[arg(long, value_name = "QMAX", value_parser = parse::positive)]
    hq: Option<f64>,
}

pub fn run_solve(args: SolveArgs) -> Result<()> {
    let config = csm_configs::io::read_config(&args.config)?;
    let boundary = if config.is_periodic() {
        Boundary::Periodic {
            box_length: config.box_length,
            tolerance: args.tolerance,
        }
    } else {
        Boundary::Unbounded
    };
    let order = args.order as usize;
    let particle = CoreShell::new(args.gamma, args.y)?;
    if particle.is_invisible() {
        bail!(
            "gamma = 0 and y = 0 is a hydrodynamically invisible particle: there is no friction to solve for"
        );
    }
    let coefficients = particle.coefficients(order.max(2))?;
    let correction = if args.two_body {
        crate::service_cmd::init_tracing("info");
        let (table, _) = csm_compute::pair_cache::exact_table(&coefficients)
            .context("tabulating the two-body correction")?;
        Some(
            table
                .at_order(&coefficients, order)
                .context("tabulating the two-body correction")?,
        )
    } else {
        None
    };
    let sol = solve_corrected(
        &config.positions,
        &boundary,
        &coefficients,
        order,
        correction.as_ref(),
    )
    .context("solving the configuration")?;
    let hq = match args.hq {
        Some(q_max) => {
            if !config.is_periodic() {
                bail!("--hq needs a periodic configuration (the file's L is 0: unbounded fluid)");
            }
            Some(
                shells(
                    &sol,
                    &config.positions,
                    config.box_length,
                    &coefficients,
                    q_max,
                )
                .context("--hq")?
                .into_iter()
                .map(hq_shell)
                .collect::<Vec<_>>(),
            )
        }
        None => None,
    };
    let np = sol.n_particles;
    let nr = 6 * np;
    let phi = config.volume_fraction();
    let t = transport(&sol, &coefficients, phi);
    let report = SolveReport {
        code_version: csm_shared::CODE_VERSION.to_string(),
        build: Some(csm_provenance::this_build()),
        config: args.config.display().to_string(),
        n: np,
        box_length: config.box_length,
        gamma: args.gamma,
        y: args.y,
        order,
        phi,
        dt: t.dt,
        dr: t.dr,
        k: t.k,
        eta: t.eta,
        viscosity_per_particle: sol.viscosity_per_particle,
        ewald_tolerance: config.is_periodic().then_some(args.tolerance),
        residual: sol.residual,
        condition_estimate: sol.condition_estimate,
        seconds_assembly: sol.seconds_assembly,
        seconds_factor: sol.seconds_factor,
        seconds_projection: sol.seconds_projection,
        mobility: args.matrix.then(|| {
            (0..nr)
                .map(|r| sol.mobility[r * nr..(r + 1) * nr].to_vec())
                .collect()
        }),
        hq,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

/// The report as text: the coefficients, the solve's residual, condition and timings, and
/// H(q) per shell where it was asked for.
fn print_report(report: &SolveReport) {
    let place = match report.phi {
        Some(phi) => format!("periodic cube L = {} (phi = {phi:.4})", report.box_length),
        None => "unbounded fluid".to_string(),
    };
    println!(
        "{}: N = {}, {place}, gamma = {}, y = {}, L = {}",
        report.config, report.n, report.gamma, report.y, report.order
    );
    println!("  Dt/D0t = {:.10}", report.dt);
    println!("  Dr/D0r = {:.10}", report.dr);
    println!("  K      = {:.10}", report.k);
    if let Some(eta) = report.eta {
        println!("  eta_inf/eta0 = {eta:.10}");
    }
    if let Some(nu) = report.viscosity_per_particle {
        println!("  stresslet viscosity per particle nu = {nu:.10}");
    }
    println!(
        "  residual {:.1e}, condition >= {:.1e}",
        report.residual, report.condition_estimate
    );
    println!(
        "  time: assembly {:.3} s, Cholesky {:.3} s, projections {:.3} s",
        report.seconds_assembly, report.seconds_factor, report.seconds_projection
    );
    if let Some(hq) = &report.hq {
        println!(
            "  {:>5} {:>8} {:>6} {:>10} {:>11} {:>10}",
            "n2", "q b", "count", "H", "H_distinct", "S"
        );
        for s in hq {
            println!(
                "  {:>5} {:>8.4} {:>6} {:>10.6} {:>11.6} {:>10.6}",
                s.n2, s.q, s.count, s.h, s.h_distinct, s.s
            );
        }
    }
}

#[derive(Args, Debug)]
pub struct VirialArgs {
    /// a/b in [0, 1].
    #[arg(long, value_parser = parse::unit_interval)]
    gamma: f64,
    /// kappa b in [0, inf].
    #[arg(long, value_parser = parse::non_negative_or_inf)]
    y: f64,
    /// Highest multipole order of the pair solves (extrapolated from order - 2 .. order).
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u16).range(3..=MAX_ORDER as i64))]
    order: u16,
    /// Gauss–Legendre points per panel of the separation integral.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u16).range(2..=64))]
    points: u16,
    #[arg(long)]
    json: bool,
}

pub fn run_virial(args: VirialArgs) -> Result<()> {
    if csm_physics::single_particle::is_invisible(args.gamma, args.y) {
        bail!(
            "gamma = 0 and y = 0 is a hydrodynamically invisible particle: all virial coefficients vanish"
        );
    }
    let order = args.order as usize;
    let c = CoreShell::new(args.gamma, args.y)?.coefficients(order)?;
    let v = virial(&c, order, args.points as usize)?;
    let report = VirialReport {
        code_version: csm_shared::CODE_VERSION.to_string(),
        build: Some(csm_provenance::this_build()),
        gamma: args.gamma,
        y: args.y,
        order,
        extrapolation: format!("Aitken over L = {}..{order}, per separation", order - 2),
        lambda_t: v.lambda_t,
        lambda_r: v.lambda_r,
        lambda_k: v.lambda_k,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "gamma = {}, y = {}: lambda_t = {:.5}, lambda_r = {:.5}, lambda_K = {:.5}  ({})",
            report.gamma, report.y, v.lambda_t, v.lambda_r, v.lambda_k, report.extrapolation
        );
    }
    Ok(())
}

/// One shell of a configuration's `H(q)` as `csm solve --hq` writes it.
fn hq_shell(s: csm_physics::multipole::hydrodynamic_function::Shell) -> HqShell {
    HqShell {
        n2: s.n2,
        q: s.q,
        count: s.count,
        h: s.h,
        h_distinct: s.h_distinct,
        s: s.s,
    }
}
