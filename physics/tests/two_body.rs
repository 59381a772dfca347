//! The two-body (lubrication) superposition correction (`csm_physics::two_body`): a pair
//! solved at a low order with the correction must give the exact pair friction (near contact:
//! docs/reference-data.md §1.2, s = 2.0001, 2.01, 2.1), for hard spheres and core-shell particles;
//! inside a many-body solve it must speed up the convergence in the order.

use csm_physics::CoreShell;
use csm_physics::lubrication::joined::resistance;
use csm_physics::lubrication::{NAMES, ResistanceFunctions, multipole_resistance_extrapolated};
use csm_physics::multipole::solver::{Boundary, SolveError, SolveOptions, solve};
use csm_physics::two_body::corrected::solve_corrected;
use csm_physics::two_body::{CUTOFF_SIZE, EXACT_ORDER, ExactPairTable, PairCorrection, cutoff};
use faer::Mat;
use faer::linalg::solvers::DenseSolveCore;
use std::f64::consts::PI;
use std::sync::OnceLock;

/// docs/reference-data.md §1.2 near contact (Townsend's rows at 2.0001 and 2.01 are the asymptotic
/// forms with 100-term constants, good to 1e-4 and 3.5e-3 of the exact functions: see
/// tests/lubrication.rs; the 2.1 row is Wilson's exact code, printed to 6 digits).
const TABLE: [(f64, [f64; 10], f64); 3] = [
    (
        2.0001,
        [
            2503.07, 2.53337, -2.06378, 1.05168, 2.54508, -2502.42, -1.80871, 2.30108, -0.150142,
            0.43311,
        ],
        1e-4,
    ),
    (
        2.01,
        [
            27.0328, 1.76585, -0.918129, 1.04604, 1.63253, -26.3876, -1.04118, 1.15543, -0.144501,
            0.20565,
        ],
        3.5e-3,
    ),
    (
        2.1,
        [
            4.0321, 1.39301, -0.394506, 1.02831, 1.23303, -3.3812, -0.659875, 0.617144, -0.11683,
            0.10174,
        ],
        2e-5,
    ),
];

/// The exact hard-sphere table (about 30 s), shared by the tests of this file.
fn hard_sphere_table() -> &'static (csm_physics::Coefficients, ExactPairTable) {
    static TABLE: OnceLock<(csm_physics::Coefficients, ExactPairTable)> = OnceLock::new();
    TABLE.get_or_init(|| {
        let hs = CoreShell::new(1.0, f64::INFINITY)
            .unwrap()
            .coefficients(EXACT_ORDER)
            .unwrap();
        let table = ExactPairTable::new(&hs).unwrap();
        (hs, table)
    })
}

/// The exact table of a thin-skinned permeable particle (gamma 0, y 50: the near field of a
/// hard sphere of radius about 1 - 1/y, the slowest core-shell convergence in L), shared.
fn core_shell_table() -> &'static (csm_physics::Coefficients, ExactPairTable) {
    static TABLE: OnceLock<(csm_physics::Coefficients, ExactPairTable)> = OnceLock::new();
    TABLE.get_or_init(|| {
        let cs = CoreShell::new(0.0, 50.0)
            .unwrap()
            .coefficients(EXACT_ORDER)
            .unwrap();
        let table = ExactPairTable::new(&cs).unwrap();
        (cs, table)
    })
}

/// The ten resistance functions of a pair on the z axis solved at `order` with `correction`
/// (the inverse of the 12x12 mobility in physical units, normalized as `ResistanceFunctions`).
fn corrected_pair(
    coefficients: &csm_physics::Coefficients,
    s: f64,
    order: usize,
    correction: Option<&PairCorrection>,
) -> ResistanceFunctions {
    let sol = solve_corrected(
        &[[0.0; 3], [0.0, 0.0, s]],
        &Boundary::Unbounded,
        coefficients,
        order,
        correction,
    )
    .unwrap();
    let phys = Mat::<f64>::from_fn(12, 12, |i, j| {
        sol.mobility_at(i, j) / csm_physics::multipole::basis::mobility_unit(i, j)
    });
    let r = phys.llt(faer::Side::Lower).unwrap().inverse();
    let (a, b, c) = (6.0 * PI, 4.0 * PI, 8.0 * PI);
    ResistanceFunctions {
        xa11: r[(2, 2)] / a,
        ya11: r[(0, 0)] / a,
        yb11: r[(3, 1)] / b,
        xc11: r[(5, 5)] / c,
        yc11: r[(3, 3)] / c,
        xa12: r[(2, 8)] / a,
        ya12: r[(0, 6)] / a,
        yb12: r[(3, 7)] / b,
        xc12: r[(5, 11)] / c,
        yc12: r[(3, 9)] / c,
    }
}

/// Largest deviation relative to the size of each function (|f| floored at 0.1, so that the
/// small Y^B and X^C_12 entries are judged on the scale of the friction, not their own).
fn worst(got: &ResistanceFunctions, want: &[f64; 10]) -> (f64, &'static str) {
    got.to_array()
        .iter()
        .zip(want)
        .enumerate()
        .map(|(k, (g, w))| ((g - w).abs() / w.abs().max(0.1), NAMES[k]))
        .fold((0.0, ""), |a, b| if b.0 > a.0 { b } else { a })
}

/// Hard spheres at orders 1..5 with the correction reproduce the table near contact (to the
/// table's own accuracy) and the exact functions to the interpolation error (1e-5; measured
/// at most 3.3e-6, L = 5 at s = 2.1); without it the order-3 pair is off by up to 1e3 (X^A
/// at s = 2.0001).
#[test]
fn corrected_hard_sphere_pairs_are_exact_near_contact() {
    let (hs, table) = hard_sphere_table();
    let hs = hs.clone();
    for order in 1..=5 {
        let corr = table.at_order(&hs, order).unwrap();
        for (s, row, table_accuracy) in &TABLE {
            let got = corrected_pair(&hs, *s, order, Some(&corr));
            let (dev, name) = worst(&got, row);
            let exact = resistance(&hs, *s).unwrap().to_array();
            let (dev_exact, name_exact) = worst(&got, &exact);
            println!(
                "L = {order} s = {s}: vs table {dev:.1e} ({name}), vs exact {dev_exact:.1e} ({name_exact})"
            );
            assert!(
                dev <= table_accuracy + 1e-5,
                "L = {order}, s = {s}: {name} off the table by {dev:.1e}"
            );
            assert!(
                dev_exact <= 1e-5,
                "L = {order}, s = {s}: {name_exact} off the exact functions by {dev_exact:.1e}"
            );
        }
        // Between grid points far from contact, where the order-L part dominates.
        for s in [2.3, 2.55, 2.9] {
            if s < corr.cutoff() {
                let got = corrected_pair(&hs, s, order, Some(&corr));
                let (dev, name) = worst(&got, &resistance(&hs, s).unwrap().to_array());
                assert!(dev <= 1e-5, "L = {order}, s = {s}: {name} off by {dev:.1e}");
            }
        }
    }
    let plain = corrected_pair(&hs, 2.0001, 3, None);
    assert!(
        worst(&plain, &TABLE[0].1).0 > 0.9,
        "without the correction the order-3 pair misses the lubrication singularity"
    );
}

/// Core-shell pairs: with the correction, the order-2 pair equals the order-`EXACT_ORDER` Aitken pair
/// (what the correction was built from) between the grid points, and its error without the
/// correction is much larger.
#[test]
fn corrected_core_shell_pairs_match_the_high_order_solve() {
    let (gamma, y) = (0.0, 50.0);
    {
        let (cs, table) = core_shell_table();
        let corr = table.at_order(cs, 2).unwrap();
        for s in [2.0, 2.003, 2.07, 2.6, 3.3] {
            let got = corrected_pair(cs, s, 2, Some(&corr));
            let plain = corrected_pair(cs, s, 2, None);
            let exact = multipole_resistance_extrapolated(cs, s, EXACT_ORDER)
                .unwrap()
                .0
                .to_array();
            let (dev, name) = worst(&got, &exact);
            let (dev_plain, _) = worst(&plain, &exact);
            println!(
                "gamma {gamma} y {y} s = {s}: corrected {dev:.1e} ({name}), plain {dev_plain:.1e}"
            );
            assert!(
                dev <= 1e-5,
                "gamma {gamma}, y {y}, s = {s}: {name} off by {dev:.1e}"
            );
            assert!(
                dev_plain > 20.0 * dev.max(1e-9),
                "the correction should matter at s = {s}"
            );
        }
        assert!(
            corr.exact_extrapolation_step < 0.05,
            "Aitken step {}",
            corr.exact_extrapolation_step
        );
    }
}

/// At the cutoff the correction is small next to its size near contact, and it shrinks with
/// the order; touching hard spheres are refused with a named error, touching core-shell
/// particles are not.
#[test]
fn correction_is_small_at_the_cutoff_and_contact_is_handled() {
    let (hs, table) = hard_sphere_table();
    let hs = hs.clone();
    let mut previous = f64::INFINITY;
    for order in 1..=4 {
        let corr = table.at_order(&hs, order).unwrap();
        let near = corr.functions(2.1).unwrap().unwrap().to_array();
        let at_cut = corr
            .functions(cutoff(order) - 1e-9)
            .unwrap()
            .unwrap()
            .to_array();
        let scale = near.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let size = at_cut.iter().map(|v| v.abs()).fold(0.0, f64::max) / scale;
        println!(
            "L = {order}: correction at r_c = {} is {size:.1e} of its size at s = 2.1",
            cutoff(order)
        );
        assert!(size < CUTOFF_SIZE, "L = {order}: {size:.1e}");
        assert!(corr.functions(cutoff(order)).unwrap().is_none());
        let mid = corr
            .functions(2.5)
            .unwrap()
            .unwrap()
            .to_array()
            .iter()
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        assert!(
            mid < previous,
            "the correction at s = 2.5 should shrink with L"
        );
        previous = mid;
    }
    let corr = table.at_order(&hs, 2).unwrap();
    let err = solve_corrected(
        &[[0.0; 3], [0.0, 0.0, 2.0]],
        &Boundary::Unbounded,
        &hs,
        2,
        Some(&corr),
    )
    .unwrap_err();
    assert!(
        matches!(err, SolveError::TouchingHardSpheres { i: 0, j: 1, .. }),
        "{err}"
    );
    let wrong = solve_corrected(
        &[[0.0; 3], [0.0, 0.0, 3.0]],
        &Boundary::Unbounded,
        &hs,
        3,
        Some(&corr),
    )
    .unwrap_err();
    assert!(
        matches!(wrong, SolveError::CorrectionOrder { table: 2, order: 3 }),
        "{wrong}"
    );
    let (cs, cs_table) = core_shell_table();
    let cs_corr = cs_table.at_order(cs, 1).unwrap();
    let sol = solve_corrected(
        &[[0.0; 3], [0.0, 0.0, 2.0]],
        &Boundary::Unbounded,
        cs,
        1,
        Some(&cs_corr),
    )
    .unwrap();
    assert!(sol.mobility.iter().all(|v| v.is_finite()));
    assert_eq!(sol.corrected_pairs, 1);
}

/// A periodic cell: a pair closer than the cutoff across the boundary is corrected through its
/// image, and the corrected friction of a dimer in a large cell equals the unbounded one to
/// the periodic interaction's size.
#[test]
fn periodic_pairs_are_corrected_through_the_nearest_image() {
    let hs = CoreShell::new(1.0, f64::INFINITY)
        .unwrap()
        .coefficients(3)
        .unwrap();
    let corr = hard_sphere_table().1.at_order(&hs, 2).unwrap();
    let lb = 40.0;
    let positions = [[0.5, 20.0, 20.0], [lb - 1.55, 20.0, 20.0]]; // s = 2.05 across x = 0
    let boundary = Boundary::Periodic {
        box_length: lb,
        tolerance: 1e-10,
    };
    let sol = solve_corrected(&positions, &boundary, &hs, 2, Some(&corr)).unwrap();
    assert_eq!(sol.corrected_pairs, 1);
    let free = solve_corrected(
        &[[0.0; 3], [2.05, 0.0, 0.0]],
        &Boundary::Unbounded,
        &hs,
        2,
        Some(&corr),
    )
    .unwrap();
    // Relative velocity along the line of centres under opposite unit forces: 2 (mu11 - mu12)_xx.
    let rel = |m: &dyn Fn(usize, usize) -> f64| m(0, 0) - m(0, 6);
    let per = rel(&|i, j| sol.mobility_at(i, j));
    let unb = rel(&|i, j| free.mobility_at(i, j));
    println!("squeezing mobility: periodic {per:.6e}, unbounded {unb:.6e}");
    assert!(
        ((per - unb) / unb).abs() < 1e-3,
        "periodic {per} vs unbounded {unb}"
    );
}

/// The grand resistance reproduces the solver's own strain solve: the viscosity per particle
/// `tr(S^T (ee - ue^T uu^-1 ue) S) / (250 N)` equals `nu` of the full solve, and a pair's grand
/// resistance along any axis is the z-axis one turned by `frame_rotation` (checks the l = 2
/// rotation of the strain slots and the ordering).
#[test]
fn grand_resistance_is_consistent_and_rotates() {
    use csm_physics::multipole::coaxial_pair::pair_grand_resistance;

    let cs = CoreShell::new(0.9, 10.0).unwrap().coefficients(4).unwrap();
    let positions = [
        [0.0, 0.0, 0.0],
        [2.3, 0.4, -0.2],
        [-0.5, 2.2, 0.9],
        [1.0, -1.9, 1.7],
    ];
    let sol = solve(
        &positions,
        &Boundary::Unbounded,
        &cs,
        3,
        SolveOptions {
            keep_grand: true,
            ..SolveOptions::default()
        },
    )
    .unwrap();
    let g = sol.grand.as_ref().unwrap();
    let n = positions.len();
    let sum = Mat::<f64>::from_fn(5 * n, 5, |r, k| if r % 5 == k { 1.0 } else { 0.0 });
    let llt = g.uu.llt(faer::Side::Lower).unwrap();
    let ue_s: Mat<f64> = &g.ue * &sum;
    let schur: Mat<f64> = sum.transpose() * (&g.ee * &sum)
        - ue_s.transpose() * faer::linalg::solvers::Solve::solve(&llt, &ue_s);
    let nu: f64 = (0..5).map(|k| schur[(k, k)]).sum::<f64>() / (250.0 * n as f64);
    println!(
        "nu from the grand resistance {nu:.14}, from the strain solve {:.14}",
        sol.viscosity_per_particle.unwrap()
    );
    assert!((nu - sol.viscosity_per_particle.unwrap()).abs() < 1e-12);

    let s = 2.37;
    let z = pair_grand_resistance(&cs, s, 3).unwrap();
    for d in [
        [1.0, 0.0, 0.0],
        [0.3, -0.5, 0.81],
        [-0.2, 0.9, -0.1],
        [0.0, 0.0, -1.0],
    ] {
        let norm: f64 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let unit = d.map(|v: f64| v / norm.sqrt());
        let direct = solve(
            &[[0.0; 3], unit.map(|v| v * s)],
            &Boundary::Unbounded,
            &cs,
            3,
            SolveOptions {
                keep_grand: true,
                ..SolveOptions::default()
            },
        )
        .unwrap()
        .grand
        .unwrap();
        let t = csm_physics::two_body::frame_rotation(unit);
        let rotated: Mat<f64> = &t * &z * t.transpose();
        let mut worst = 0.0f64;
        for i in 0..22 {
            for j in 0..22 {
                let want = match (i < 12, j < 12) {
                    (true, true) => direct.uu[(i, j)],
                    (true, false) => direct.ue[(i, j - 12)],
                    (false, true) => direct.ue[(j, i - 12)],
                    (false, false) => direct.ee[(i - 12, j - 12)],
                };
                worst = worst.max((rotated[(i, j)] - want).abs());
            }
        }
        let scale = (0..22).map(|i| z[(i, i)].abs()).fold(0.0, f64::max);
        println!(
            "d = {unit:?}: largest difference {:.1e} of {scale:.1}",
            worst
        );
        assert!(worst < 1e-10 * scale, "rotation off by {worst}");
    }
}

/// The stresslet correction: a pair solved at order 2 with the correction has the viscosity
/// per particle of the order-20 pair (what the table was built from), between
/// grid points too, for hard spheres and core-shell particles; without it the order-2 pair
/// is visibly off near contact.
#[test]
fn corrected_pair_viscosity_matches_the_high_order_pair() {
    use csm_physics::multipole::coaxial_pair::pair_grand_resistance;

    let nu_of = |g: &Mat<f64>| -> f64 {
        let uu = Mat::<f64>::from_fn(12, 12, |i, j| g[(i, j)]);
        let ue = Mat::<f64>::from_fn(12, 10, |i, j| g[(i, 12 + j)]);
        let ee = Mat::<f64>::from_fn(10, 10, |i, j| g[(12 + i, 12 + j)]);
        let sum = Mat::<f64>::from_fn(10, 5, |r, k| if r % 5 == k { 1.0 } else { 0.0 });
        let ue_s: Mat<f64> = &ue * &sum;
        let llt = uu.llt(faer::Side::Lower).unwrap();
        let schur: Mat<f64> = sum.transpose() * (&ee * &sum)
            - ue_s.transpose() * faer::linalg::solvers::Solve::solve(&llt, &ue_s);
        (0..5).map(|k| schur[(k, k)]).sum::<f64>() / 500.0
    };
    for (name, (c, table)) in [
        ("hard spheres", hard_sphere_table()),
        ("gamma 0, y 50", core_shell_table()),
    ] {
        let corr = table.at_order(c, 2).unwrap();
        assert!(corr.has_stresslet());
        for s in [2.0005, 2.02, 2.21, 2.9] {
            let want = nu_of(&pair_grand_resistance(c, s, EXACT_ORDER).unwrap());
            let got = solve_corrected(
                &[[0.0; 3], [0.0, 0.0, s]],
                &Boundary::Unbounded,
                c,
                2,
                Some(&corr),
            )
            .unwrap()
            .viscosity_per_particle
            .unwrap();
            let plain = solve(
                &[[0.0; 3], [0.0, 0.0, s]],
                &Boundary::Unbounded,
                c,
                2,
                SolveOptions::default(),
            )
            .unwrap()
            .viscosity_per_particle
            .unwrap();
            println!(
                "{name} s = {s}: nu corrected {got:.8}, order-{EXACT_ORDER} {want:.8}, plain order 2 {plain:.8}"
            );
            assert!(
                (got - want).abs() < 1e-5 * want.abs(),
                "{name} s = {s}: {got} vs {want}"
            );
            if s < 2.1 {
                assert!(
                    (plain - want).abs() > 20.0 * (got - want).abs().max(1e-9),
                    "{name} s = {s}: the correction should matter"
                );
            }
        }
    }
}
