//! The whole precision chain against the published table (Abade et al. 2012, the hard-sphere
//! rows; `tests/data/published-transport-coefficients.csv`): equilibrium configurations, the
//! periodic solve at L = 3 with the two-body (lubrication) correction, the order differences
//! to L = 4 and 5 on a subset, the geometric tail, and Ladd's finite-size term. Hard spheres at
//! phi = 0.25 are where the correction matters most among the moderate volume fractions:
//! without it Dt at L = 3 sits 9 % above its converged value.

use csm_physics::CoreShell;
use csm_physics::multipole::observables::transport;
use csm_physics::multipole::periodic::DEFAULT_TOLERANCE;
use csm_physics::multipole::solver::Boundary;
use csm_physics::precision::{Observables, Scheme};
use csm_physics::two_body::ExactPairTable;
use csm_physics::two_body::corrected::solve_corrected;

/// Dt, Dr, K and eta_inf of hard spheres at phi = 0.25 (N = 64, seed 1, 48 configurations at
/// L = 3, 6 of them also at L = 4 and 5, all with the two-body correction of the friction and
/// of the strain problem) agree with the published 0.546, 0.796, 0.192, 2.17 within the
/// published accuracy (0.5 %, 0.5 %, 1 %, 0.5 %) plus one standard error: the acceptance rule
/// of the precision issue. Without the stresslet correction eta came out 1.1 % low.
#[test]
fn hard_spheres_at_phi_025_match_the_published_table() {
    let phi = 0.25;
    let scheme = Scheme {
        n: 64,
        base_order: 3,
        high_order: 5,
        base_configs: 48,
        series_configs: 6,
        two_body: true,
    };
    scheme.check().unwrap();
    let hs = CoreShell::new(1.0, f64::INFINITY)
        .unwrap()
        .coefficients(20)
        .unwrap();
    let table = ExactPairTable::new(&hs).unwrap();
    let corrections: Vec<_> = (3..=5).map(|l| table.at_order(&hs, l).unwrap()).collect();
    let mut tally = scheme.tally();
    for k in 0..scheme.base_configs {
        let config = csm_configs::generate(1, k as u64, scheme.n, phi)
            .unwrap()
            .config;
        let boundary = Boundary::Periodic {
            box_length: config.box_length,
            tolerance: DEFAULT_TOLERANCE,
        };
        let mut values = Vec::new();
        for order in scheme.orders_of(k) {
            let sol = solve_corrected(
                &config.positions,
                &boundary,
                &hs,
                order,
                Some(&corrections[order - 3]),
            )
            .unwrap();
            assert!(sol.residual < 1e-10, "residual {}", sol.residual);
            let t = transport(&sol, &hs, Some(phi));
            values.push(Observables {
                dt: t.dt,
                dr: t.dr,
                k: t.k,
                eta: t.eta,
            });
        }
        tally.push(&values).unwrap();
    }
    let e = tally.finish(&hs, phi, scheme.n).unwrap();
    for (name, got, published, accuracy) in [
        ("Dt", e.dt, 0.546, 0.005),
        ("Dr", e.dr, 0.796, 0.005),
        ("K", e.k, 0.192, 0.01),
        ("eta", e.eta.unwrap(), 2.17, 0.005),
    ] {
        let dev = got.value - published;
        println!(
            "{name}: {:.4} ± {:.4} (systematic {:.4}) vs published {published}: {:+.2} %",
            got.value,
            got.standard_error,
            got.systematic,
            100.0 * dev / published
        );
        assert!(
            dev.abs() <= accuracy * published + got.standard_error,
            "{name}: {} vs {published}",
            got.value
        );
    }
    // Without the correction, L = 3 alone is far off (the slow convergence it repairs).
    let config = csm_configs::generate(1, 0, scheme.n, phi).unwrap().config;
    let boundary = Boundary::Periodic {
        box_length: config.box_length,
        tolerance: DEFAULT_TOLERANCE,
    };
    let plain = transport(
        &solve_corrected(&config.positions, &boundary, &hs, 3, None).unwrap(),
        &hs,
        Some(phi),
    );
    let corrected = transport(
        &solve_corrected(&config.positions, &boundary, &hs, 3, Some(&corrections[0])).unwrap(),
        &hs,
        Some(phi),
    );
    println!(
        "configuration 0 at L = 3: Dt {:.4} without, {:.4} with the two-body correction",
        plain.dt, corrected.dt
    );
    assert!(plain.dt > corrected.dt * 1.05);
}
