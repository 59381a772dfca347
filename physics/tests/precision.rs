//! The whole precision chain against the published table (Abade et al. 2012, the hard-sphere
//! rows; `tests/data/published-transport-coefficients.csv`): equilibrium configurations, the
//! periodic solve at L = 3 with the two-body (lubrication) correction, the order differences
//! to L = 4 and 5 on a subset, the geometric tail, and Ladd's finite-size term. Hard spheres at
//! phi = 0.25 are where the correction matters most among the moderate volume fractions:
//! without it Dt at L = 3 sits 9 % above its converged value.

use csm_physics::CoreShell;
use csm_physics::extrapolation::Stats;
use csm_physics::multipole::observables::transport;
use csm_physics::multipole::solver::{Boundary, solve_corrected};
use csm_physics::precision::{extrapolate_in_order, with_finite_size};
use csm_physics::two_body::ExactPairTable;

/// Dt, Dr, K and eta_inf of hard spheres at phi = 0.25 (N = 64, seed 1, 48 configurations at
/// L = 3, 6 of them also at L = 4 and 5, all with the two-body correction of the friction and
/// of the strain problem) agree with the published 0.546, 0.796, 0.192, 2.17 within the
/// published accuracy (0.5 %, 0.5 %, 1 %, 0.5 %) plus one standard error: the acceptance rule
/// of the precision issue. Without the stresslet correction eta came out 1.1 % low.
#[test]
fn hard_spheres_at_phi_025_match_the_published_table() {
    let (phi, n, base_configs, series_configs) = (0.25, 64, 48, 6);
    let hs = CoreShell::new(1.0, f64::INFINITY)
        .unwrap()
        .coefficients(20)
        .unwrap();
    let table = ExactPairTable::new(&hs).unwrap();
    let corrections: Vec<_> = (3..=5).map(|l| table.at_order(&hs, l).unwrap()).collect();
    let mut base: [Stats; 4] = Default::default();
    let mut series: Vec<[Stats; 4]> = vec![Default::default(); 2];
    for k in 0..base_configs {
        let config = csm_configs::generate(1, k as u64, n, phi).unwrap().config;
        let boundary = Boundary::Periodic {
            box_length: config.box_length,
            tolerance: 1e-10,
        };
        let orders = if k < series_configs { 3..=5 } else { 3..=3 };
        let mut values = Vec::new();
        for order in orders {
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
            values.push([t.dt, t.dr, t.k, t.eta.unwrap()]);
        }
        for q in 0..4 {
            base[q].push(values[0][q]);
            for (i, v) in values.iter().skip(1).enumerate() {
                series[i][q].push(v[q] - values[0][q]);
            }
        }
    }
    let est: Vec<_> = (0..4)
        .map(|q| extrapolate_in_order(&base[q], &[(4, series[0][q]), (5, series[1][q])]).unwrap())
        .collect();
    let e = with_finite_size(
        est[0],
        est[1],
        est[2],
        Some(est[3]),
        phi,
        n,
        1.0,
        1.0 + 2.5 * phi,
    );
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
    let config = csm_configs::generate(1, 0, n, phi).unwrap().config;
    let boundary = Boundary::Periodic {
        box_length: config.box_length,
        tolerance: 1e-10,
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
