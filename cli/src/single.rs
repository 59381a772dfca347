//! `csm single`: the exact single-particle coefficients of one core-shell particle, in the
//! dimensionless units of the physics (b = 1) and, when the particle is given in metres, in SI.

use anyhow::{Context, Result};
use clap::Args;
use csm_physics::units::PhysicalParticle;
use csm_physics::{Coefficients, CoreShell, ScatteringCoefficients};
use csm_shared::single_particle::{
    OrderCoefficients, PhysicalReport, SingleParticleReport, Z0Block,
};

use csm_shared::args as parse;

/// Water at 25 degrees C.
const DEFAULT_ETA0: f64 = 0.890e-3;
const DEFAULT_TEMPERATURE: f64 = 298.15;

#[derive(Args, Debug)]
#[command(
    allow_negative_numbers = true,
    after_help = "Dimensionless: --gamma G --y Y. In SI: --b B with --a A (or --gamma) and \
--penetration-depth D (or --y); --eta0 and --temperature default to water at 25 C. \
`--y inf` (or a zero penetration depth) is an impermeable shell."
)]
pub struct SingleArgs {
    /// Core-to-particle radius ratio a/b, in [0, 1].
    #[arg(long, value_parser = parse::unit_interval, required_unless_present = "a", conflicts_with = "a")]
    gamma: Option<f64>,
    /// Particle radius over penetration depth, kappa*b, in [0, inf] ("inf" accepted).
    #[arg(long, value_parser = parse::non_negative_or_inf, required_unless_present = "penetration_depth", conflicts_with = "penetration_depth")]
    y: Option<f64>,
    /// Highest multipole order l.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u16).range(1..=csm_physics::single_particle::LMAX_LIMIT as i64))]
    lmax: u16,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Outer radius b in metres (enables SI output).
    #[arg(long, value_parser = parse::positive)]
    b: Option<f64>,
    /// Core radius a in metres (needs --b).
    #[arg(long, value_parser = parse::non_negative, requires = "b")]
    a: Option<f64>,
    /// Hydrodynamic penetration depth 1/kappa in metres (needs --b; "inf" = transparent shell).
    #[arg(long, value_parser = parse::non_negative_or_inf, requires = "b")]
    penetration_depth: Option<f64>,
    /// Solvent viscosity eta0 in Pa s (SI output only).
    #[arg(long, value_parser = parse::positive, default_value_t = DEFAULT_ETA0)]
    eta0: f64,
    /// Temperature in K (SI output only).
    #[arg(long, value_parser = parse::positive, default_value_t = DEFAULT_TEMPERATURE)]
    temperature: f64,
}

pub fn run(args: SingleArgs) -> Result<()> {
    let report = report(&args)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).context("writing the JSON report")?
        );
    } else {
        print!("{}", table(&report));
    }
    Ok(())
}

/// Resolves the particle from either argument style and computes everything reported.
fn report(args: &SingleArgs) -> Result<SingleParticleReport> {
    let physical = args.b.map(|b| {
        let a = args.a.unwrap_or_else(|| args.gamma.unwrap_or(0.0) * b);
        let penetration_depth = args
            .penetration_depth
            .unwrap_or_else(|| b / args.y.unwrap_or(0.0));
        PhysicalParticle {
            b,
            a,
            penetration_depth,
            eta0: args.eta0,
            temperature: args.temperature,
        }
    });
    let (gamma, y) = match &physical {
        Some(p) => {
            let (g, y) = p.dimensionless()?;
            (args.gamma.unwrap_or(g), args.y.unwrap_or(y))
        }
        None => (
            args.gamma.expect("clap requires --gamma"),
            args.y.expect("clap requires --y"),
        ),
    };
    let particle = CoreShell::new(gamma, y)?;
    let coefficients = particle.coefficients(args.lmax as usize)?;
    let mut report = build_report(&coefficients);
    report.physical = physical.map(|p| PhysicalReport {
        b_m: p.b,
        a_m: p.a,
        penetration_depth_m: p.penetration_depth,
        eta0_pa_s: p.eta0,
        temperature_k: p.temperature,
        d0t_m2_per_s: p.d0t(coefficients.orders[0].a_l0),
        d0r_per_s: p.d0r(coefficients.orders[0].a_l1),
        intrinsic_viscosity: report.intrinsic_viscosity,
    });
    Ok(report)
}

fn wire(c: &ScatteringCoefficients) -> OrderCoefficients {
    OrderCoefficients {
        l: c.l,
        a_l0: c.a_l0,
        a_l1: c.a_l1,
        a_l2: c.a_l2,
        b_l2: c.b_l2,
    }
}

/// The serializable counterpart of the physics result.
pub fn build_report(c: &Coefficients) -> SingleParticleReport {
    SingleParticleReport {
        code_version: csm_shared::CODE_VERSION.to_string(),
        build: Some(csm_provenance::this_build()),
        gamma: c.particle.gamma(),
        y: c.particle.y(),
        lmax: c.orders.len(),
        method: c.method.to_string(),
        coefficients: c.orders.iter().map(wire).collect(),
        normalized: c.orders.iter().map(|o| wire(&o.normalized())).collect(),
        z0_blocks: c
            .orders
            .iter()
            .map(|o| {
                let z = o.z0_block();
                Z0Block {
                    l: z.l,
                    z00: z.z00,
                    z02: z.z02,
                    z22: z.z22,
                    z11: z.z11,
                }
            })
            .collect(),
        d0t_ratio: c.d0t_ratio(),
        d0r_ratio: c.d0r_ratio(),
        intrinsic_viscosity: c.intrinsic_viscosity(),
        physical: None,
    }
}

fn table(r: &SingleParticleReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "core-shell particle: gamma = a/b = {}, y = kappa b = {}",
        r.gamma, r.y
    );
    let _ = writeln!(s, "method: {}", r.method);
    let _ = writeln!(
        s,
        "scattering coefficients (published normalization, b = 1; in brackets: / hard-sphere value)"
    );
    let _ = writeln!(
        s,
        "{:>3}  {:>24}  {:>24}  {:>24}  {:>24}",
        "l", "A_l0", "A_l1", "A_l2", "B_l2"
    );
    for (c, n) in r.coefficients.iter().zip(&r.normalized) {
        let cell = |v: f64, h: f64| format!("{v:.10e} [{h:.6}]");
        let _ = writeln!(
            s,
            "{:>3}  {:>24}  {:>24}  {:>24}  {:>24}",
            c.l,
            cell(c.a_l0, n.a_l0),
            cell(c.a_l1, n.a_l1),
            cell(c.a_l2, n.a_l2),
            cell(c.b_l2, n.b_l2)
        );
    }
    let _ = writeln!(
        s,
        "D0t / D0t(hard sphere of radius b) = {:.15}",
        r.d0t_ratio
    );
    let _ = writeln!(
        s,
        "D0r / D0r(hard sphere of radius b) = {:.15}",
        r.d0r_ratio
    );
    let _ = writeln!(
        s,
        "intrinsic viscosity [eta] = A_20    = {:.15}",
        r.intrinsic_viscosity
    );
    if let Some(p) = &r.physical {
        let _ = writeln!(
            s,
            "SI (b = {:e} m, a = {:e} m, 1/kappa = {:e} m, eta0 = {:e} Pa s, T = {} K):",
            p.b_m, p.a_m, p.penetration_depth_m, p.eta0_pa_s, p.temperature_k
        );
        let _ = writeln!(s, "  D0t = {:.6e} m^2/s", p.d0t_m2_per_s);
        let _ = writeln!(s, "  D0r = {:.6e} 1/s", p.d0r_per_s);
        let _ = writeln!(s, "  [eta] = {:.6}", p.intrinsic_viscosity);
    }
    s
}
