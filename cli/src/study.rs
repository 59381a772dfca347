//! `csm finite-size`: averages over equilibrium configurations at several N and the fit of
//! Dt and K in N^(-1/3), against the Ladd-type prediction (docs/model.md §5).

use anyhow::Result;
use clap::Args;
use csm_configs::theory::s0_carnahan_starling;
use csm_models::stats::fit_line;
use csm_physics::CoreShell;
use csm_physics::extrapolation::{Stats, finite_size_correction};
use csm_physics::multipole::observables::transport;
use csm_physics::multipole::solver::{Boundary, SolveOptions, solve};

use csm_shared::args as parse;

#[derive(Args, Debug)]
pub struct FiniteSizeArgs {
    #[arg(long, value_parser = parse::unit_interval, default_value_t = 1.0)]
    gamma: f64,
    #[arg(long, value_parser = parse::non_negative_or_inf, default_value = "inf")]
    y: f64,
    #[arg(long, default_value_t = 0.25)]
    phi: f64,
    /// Particle counts.
    #[arg(long, value_delimiter = ',', default_value = "27,64,125,256")]
    n: Vec<usize>,
    /// Configurations per particle count (one value, or one per N).
    #[arg(long, value_delimiter = ',', default_value = "16,8,4,2")]
    configs: Vec<usize>,
    #[arg(long, default_value_t = 2)]
    order: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Mean and standard error of the mean (NaN below two values).
fn mean_se(v: &[f64]) -> (f64, f64) {
    let s = Stats::from_values(v);
    (s.mean, s.standard_error().unwrap_or(f64::NAN))
}

pub fn run(args: FiniteSizeArgs) -> Result<()> {
    let c = CoreShell::new(args.gamma, args.y)?.coefficients(args.order.max(2))?;
    println!(
        "finite-size study: gamma = {}, y = {}, phi = {}, L = {}, seed {}",
        args.gamma, args.y, args.phi, args.order, args.seed
    );
    println!(
        "{:>5} {:>4} {:>22} {:>22} {:>22} {:>22} {:>8}",
        "N", "cfg", "Dt", "K", "Dr", "eta", "s/cfg"
    );
    let mut rows = Vec::new();
    for (k, &n) in args.n.iter().enumerate() {
        let count = *args.configs.get(k).or(args.configs.last()).unwrap_or(&1);
        let (mut dt, mut kk, mut dr, mut eta) = (vec![], vec![], vec![], vec![]);
        let t = std::time::Instant::now();
        for index in 0..count as u64 {
            let g = csm_configs::generate(args.seed, index, n, args.phi)?;
            let boundary = Boundary::Periodic {
                box_length: g.config.box_length,
                tolerance: csm_physics::multipole::periodic::DEFAULT_TOLERANCE,
            };
            let sol = solve(
                &g.config.positions,
                &boundary,
                &c,
                args.order,
                SolveOptions::default(),
            )?;
            let tr = transport(&sol, &c, Some(args.phi));
            dt.push(tr.dt);
            dr.push(tr.dr);
            kk.push(tr.k);
            eta.push(tr.eta.unwrap_or(f64::NAN));
        }
        let per = t.elapsed().as_secs_f64() / count as f64;
        let (a, b, cc, d) = (mean_se(&dt), mean_se(&kk), mean_se(&dr), mean_se(&eta));
        println!(
            "{n:>5} {count:>4} {:>13.6} ± {:>6.4} {:>13.6} ± {:>6.4} {:>13.6} ± {:>6.4} {:>13.6} ± {:>6.4} {per:>8.2}",
            a.0, a.1, b.0, b.1, cc.0, cc.1, d.0, d.1
        );
        rows.push((n, a, b, d));
    }
    if rows.len() >= 2 {
        let x: Vec<f64> = rows.iter().map(|r| (r.0 as f64).powf(-1.0 / 3.0)).collect();
        let eta_inf = rows.last().map(|r| r.3.0).unwrap_or(1.0);
        let s0 = s0_carnahan_starling(args.phi);
        // Ladd: X(N) = X(inf) - 1.7601 (phi/N)^(1/3) (eta0/eta_inf) (D0t_hs/D0t) [x S(0) for K];
        // the slope in N^(-1/3) is the correction at N = 1.
        let pred_dt = -finite_size_correction(args.phi, 1, eta_inf, c.a10_normalized());
        for (name, idx, pred) in [("Dt", 0usize, pred_dt), ("K", 1, pred_dt * s0)] {
            let y: Vec<f64> = rows
                .iter()
                .map(|r| if idx == 0 { r.1.0 } else { r.2.0 })
                .collect();
            let se: Vec<f64> = rows
                .iter()
                .map(|r| if idx == 0 { r.1.1 } else { r.2.1 })
                .collect();
            let fit = fit_line(&x, &y, &se)?;
            let (a, sa, b, sb) = (fit.intercept, fit.intercept_se, fit.slope, fit.slope_se);
            println!(
                "{name}: fit {name}(N) = {a:.5}(±{sa:.5}) + {b:.5}(±{sb:.5}) N^(-1/3); Ladd slope {pred:.5} (eta_inf = {eta_inf:.4}, S(0)_CS = {s0:.5}); {name}(inf) = {a:.5} ± {sa:.5}"
            );
        }
    }
    Ok(())
}
