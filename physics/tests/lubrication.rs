//! The exact two-sphere resistance functions (`csm_physics::lubrication`) against
//! docs/reference-data.md §1.2 (Townsend's near-field file and Wilson's mid-field file, via
//! Pecnut/stokesian-dynamics), the exact bispherical solutions, and the multipole solver.

use csm_physics::CoreShell;
use csm_physics::lubrication::joined::*;
use csm_physics::lubrication::near_field::*;
use csm_physics::lubrication::*;
use csm_physics::multipole::solver::{Boundary, SolveError, SolveOptions, solve};

/// docs/reference-data.md §1.2, columns in the order of `NAMES`, as printed (the printed digits
/// set each entry's rounding tolerance).
const TABLE: [(f64, [&str; 10]); 6] = [
    (
        2.0001,
        [
            "2503.07",
            "2.53337",
            "-2.06378",
            "1.05168",
            "2.54508",
            "-2502.42",
            "-1.80871",
            "2.30108",
            "-0.150142",
            "0.43311",
        ],
    ),
    (
        2.01,
        [
            "27.0328",
            "1.76585",
            "-0.918129",
            "1.04604",
            "1.63253",
            "-26.3876",
            "-1.04118",
            "1.15543",
            "-0.144501",
            "0.20565",
        ],
    ),
    (
        2.1,
        [
            "4.0321",
            "1.39301",
            "-0.394506",
            "1.02831",
            "1.23303",
            "-3.3812",
            "-0.659875",
            "0.617144",
            "-0.11683",
            "0.10174",
        ],
    ),
    (
        2.5,
        [
            "1.72267",
            "1.16486",
            "-0.124149",
            "1.00702",
            "1.05274",
            "-1.04975",
            "-0.401079",
            "0.297031",
            "-0.0648468",
            "0.0417154",
        ],
    ),
    (
        3.0,
        [
            "1.36848",
            "1.0921",
            "-0.0567465",
            "1.00196",
            "1.01799",
            "-0.670175",
            "-0.297176",
            "0.185388",
            "-0.0371454",
            "0.0216647",
        ],
    ),
    (
        4.0,
        [
            "1.16947",
            "1.0433",
            "-0.0203314",
            "1.0003",
            "1.00423",
            "-0.427212",
            "-0.204477",
            "0.0981523",
            "-0.0156307",
            "0.00845802",
        ],
    ),
];

/// Value and half a unit of the last printed digit.
fn entry(text: &str) -> (f64, f64) {
    let decimals = text.split('.').nth(1).map_or(0, |d| d.len()) as i32;
    (text.parse().unwrap(), 0.5 * 10f64.powi(-decimals))
}

fn hard_spheres(order: usize) -> csm_physics::Coefficients {
    CoreShell::new(1.0, f64::INFINITY)
        .unwrap()
        .coefficients(order)
        .unwrap()
}

fn max_rel(a: &ResistanceFunctions, b: &ResistanceFunctions) -> f64 {
    a.to_array()
        .iter()
        .zip(b.to_array())
        .map(|(x, y)| ((x - y) / y).abs())
        .fold(0.0, f64::max)
}

/// Checks every entry of one row to `slack` times its rounding, plus `rel` relative; returns
/// the largest relative deviation.
fn check_row(
    what: &str,
    s: f64,
    got: &ResistanceFunctions,
    row: &[&str; 10],
    slack: f64,
    rel: f64,
) -> f64 {
    let mut worst = 0.0f64;
    let mut line = format!("{what} s = {s}:");
    for (k, (g, t)) in got.to_array().iter().zip(row).enumerate() {
        let (want, half_unit) = entry(t);
        let dev = (g - want).abs();
        worst = worst.max(dev / want.abs());
        line += &format!(" {}={:.1e}", NAMES[k], dev / want.abs());
        assert!(
            dev <= slack * half_unit + rel * want.abs(),
            "{what}: {} at s = {s}: {g} vs table {want}",
            NAMES[k]
        );
    }
    println!("{line}");
    worst
}

/// Townsend's near-field rows are exactly the JO near-contact forms with the constants of a
/// 100-term series: reproduced to the printed rounding (slack 1.1 for the last digit, plus
/// Townsend's own 100-term end correction, 1e-5 in A^X_11, as 2e-8 relative). This pins the
/// singular coefficients, the recurrences and the Y^B sign convention near contact.
#[test]
fn table_near_field_rows_are_the_100_term_asymptotic_forms() {
    let c = series_coefficients(100).unwrap();
    let a100 = contact_constants(&c);
    for (s, row) in &TABLE[..2] {
        let best = near_contact(*s).unwrap().to_array();
        // The same forms with the 100-term constants instead of the converged ones.
        let mut with100 = best;
        for k in 0..10 {
            with100[k] += a100[k] - CONTACT_CONSTANTS[k];
        }
        check_row(
            "100-term near-contact forms",
            *s,
            &ResistanceFunctions::from_array(with100),
            row,
            1.1,
            2e-8,
        );
        // With the converged constants the rows move by the truncation error of the 100-term
        // constants (at most 1.4e-4 relative, Y^C_12 at s = 2.01).
        let worst = check_row(
            "converged near-contact forms",
            *s,
            &ResistanceFunctions::from_array(best),
            row,
            1.0,
            1.5e-4,
        );
        assert!(
            worst > 1e-5,
            "the converged constants should differ visibly from Townsend's"
        );
    }
}

/// `resistance` against every row: the mid-field rows (Wilson's exact two-sphere code) to
/// their printed rounding; s = 2.0001 to 1e-4 (near-field row = asymptotic form, whose
/// O(xi) error and 100-term constants are below that); s = 2.01, where the table's asymptotic
/// form is off the exact functions by up to 3.1e-3 (Y^B_11), to 3.5e-3 — see
/// `near_contact_forms_are_the_exact_limit` for that difference.
#[test]
fn resistance_matches_the_table() {
    let hs = hard_spheres(20);
    for (s, row) in &TABLE {
        let t0 = std::time::Instant::now();
        let got = resistance(&hs, *s).unwrap();
        let (slack, rel) = match *s {
            2.0001 => (1.0, 1e-4),
            2.01 => (1.0, 3.5e-3),
            _ => (1.0, 1e-9),
        };
        let worst = check_row("resistance", *s, &got, row, slack, rel);
        println!(
            "    largest relative deviation {worst:.1e} ({:.2} s)",
            t0.elapsed().as_secs_f64()
        );
    }
}

/// The exact functions minus the near-contact forms vanish like `xi` (JO's `O(xi)`): the
/// difference divided by `xi` settles as `xi -> 0` (to within a factor 1.5 per decade,
/// slowly because of the `xi^2 ln xi` terms), and is at most 0.5 xi absolute (Y^B_11: 0.29 xi).
#[test]
fn near_contact_forms_are_the_exact_limit() {
    let c = series_coefficients(SERIES_TERMS).unwrap();
    let mut prev: Option<[f64; 10]> = None;
    for xi in [1e-2, 1e-3, 1e-4, 1e-5] {
        let s = 2.0 + xi;
        let exact = jeffrey_onishi_with(&c, s).unwrap().to_array();
        let near = near_contact(s).unwrap().to_array();
        let slope: Vec<f64> = exact.iter().zip(near).map(|(e, n)| (e - n) / xi).collect();
        println!(
            "xi = {xi:e}: (exact - near)/xi = {:?}",
            slope.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>()
        );
        for k in 0..10 {
            assert!(
                slope[k].abs() < 0.5,
                "{}: |exact - near| = {} xi at xi = {xi}",
                NAMES[k],
                slope[k]
            );
            if let Some(p) = prev
                && xi <= 1e-4
                && p[k].abs() > 1e-3
            {
                assert!(
                    (slope[k] / p[k] - 1.0).abs() < 0.5,
                    "{}: O(xi) coefficient not settling: {} then {}",
                    NAMES[k],
                    p[k],
                    slope[k]
                );
            }
        }
        prev = Some(slope.try_into().unwrap());
    }
}

/// The JO series machinery (twin form, restored tail) against the exact bispherical X^A: with
/// 100 terms to 1e-6 absolute from contact to s = 2.5; without the restored tail it is 7e-5
/// off near contact (here: the 100-term constants shifted by their known truncation).
#[test]
fn series_reproduces_the_exact_axisymmetric_functions() {
    let c = series_coefficients(100).unwrap();
    let mut worst = 0.0f64;
    for xi in [1e-5, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.2, 0.5] {
        let s = 2.0 + xi;
        let (x11, x12) = series_xa_functions(&c, s).unwrap();
        let exact = jeffrey_onishi_with(&c, s).unwrap();
        let err = (x11 - exact.xa11).abs().max((x12 - exact.xa12).abs());
        worst = worst.max(err);
        assert!(
            err < 1e-6,
            "series X^A at s = {s}: {x11}, {x12} vs exact {}, {}",
            exact.xa11,
            exact.xa12
        );
    }
    println!("JO series X^A (100 terms) vs exact bispherical: max abs error {worst:.1e}");
    // The X^A contact constants are the exact ones (fitted to the bispherical solution).
    let xi: f64 = 1e-4;
    let exact = jeffrey_onishi_with(&c, 2.0 + xi).unwrap();
    let sing = 0.25 / xi + 0.225 * (1.0 / xi).ln() + 3.0 / 112.0 * xi * (1.0 / xi).ln();
    assert!((exact.xa11 - sing - CONTACT_CONSTANTS[0] - 0.125 * xi).abs() < 1e-7);
    assert!((exact.xa12 + sing - CONTACT_CONSTANTS[5] + 0.067 * xi).abs() < 1e-7);
}

/// The converged constants are the limits of the series: a 150-term series is within its
/// truncation (3e-5) of them, and a 100-term one further away than that from at least one.
#[test]
fn near_contact_constants_are_the_series_limits() {
    let a150 = contact_constants(&series_coefficients(150).unwrap());
    for k in 0..10 {
        assert!(
            (a150[k] - CONTACT_CONSTANTS[k]).abs() < 3e-5,
            "{}: {} vs {}",
            NAMES[k],
            a150[k],
            CONTACT_CONSTANTS[k]
        );
    }
    // JO's 4-digit values for lambda = 1 (A^X_11 = 0.9954, A^Y_11 = 0.9983, C^Y_11 = 0.7029).
    assert!((CONTACT_CONSTANTS[0] - 0.9954).abs() < 5e-5);
    assert!((CONTACT_CONSTANTS[1] - 0.9983).abs() < 5e-5);
    assert!((CONTACT_CONSTANTS[4] - 0.7029).abs() < 5e-5);
}

/// docs/reference-data.md §1.2: XC11 -> 7 zeta(3)/8 = 1.05180, XC12 -> -zeta(3)/8 = -0.150257 at
/// contact; the exact rotation sums reach them with the `xi ln xi` approach of the JO forms.
/// Also the squeezing identities: `X^A_11 - X^A_12 ~ 1/(2 xi) + (9/20) ln(1/xi)`, while the
/// co-moving combinations `X^A_11 + X^A_12` (Stimson-Jeffery at contact), `Y^A_11 + Y^A_12`,
/// `Y^B_11 + Y^B_12` stay finite (their logarithms cancel).
#[test]
fn contact_limits_and_squeezing_identities() {
    let zeta3 = 1.202_056_903_159_594_3;
    let hs = hard_spheres(20);
    // The gap as the floating-point s carries it.
    let gap = |xi: f64| (2.0 + xi) - 2.0;
    let f = |xi: f64| resistance(&hs, 2.0 + xi).unwrap();
    for xi in [1e-4, 1e-6, 1e-8, 1e-10] {
        let r = f(xi);
        let xi = gap(xi);
        let l = xi * (1.0 / xi).ln();
        assert!(
            (r.xc11 - 7.0 * zeta3 / 8.0).abs() < 0.13 * l + 0.1 * xi + 1e-12,
            "XC11 at xi = {xi}: {}",
            r.xc11
        );
        assert!(
            (r.xc12 + zeta3 / 8.0).abs() < 0.13 * l + 0.1 * xi + 1e-12,
            "XC12 at xi = {xi}: {}",
            r.xc12
        );
        assert!(
            ((r.xa11 - r.xa12) * 2.0 * xi - 1.0).abs() < 2.0 * l + 3.0 * xi,
            "squeeze at xi = {xi}"
        );
    }
    let r = f(1e-10);
    assert!((r.xc11 - 1.05180).abs() < 5e-6 && (r.xc12 + 0.150257).abs() < 5e-7);
    // Logarithmic squeeze terms: (XA11 - XA12) - 1/(2 xi) -> (9/20) ln(1/xi) + const.
    let (a, b) = (f(1e-6), f(1e-8));
    let d = |r: &ResistanceFunctions, xi: f64| r.xa11 - r.xa12 - 0.5 / xi;
    assert!(
        ((d(&b, gap(1e-8)) - d(&a, gap(1e-6))) / (gap(1e-6) / gap(1e-8)).ln() - 0.45).abs() < 1e-6
    );
    // Co-moving combinations stay finite: no change beyond O(xi ln xi) between 1e-6 and 1e-8.
    for (name, x, y) in [
        ("XA11+XA12", a.xa11 + a.xa12, b.xa11 + b.xa12),
        ("YA11+YA12", a.ya11 + a.ya12, b.ya11 + b.ya12),
        ("YB11+YB12", a.yb11 + a.yb12, b.yb11 + b.yb12),
    ] {
        assert!((x - y).abs() < 1e-4, "{name} diverges: {x} then {y}");
    }
    // Stimson-Jeffery co-translation of touching spheres: 0.645 (docs/reference-data.md §1.5).
    assert!(
        (b.xa11 + b.xa12 - 0.6451).abs() < 1e-4,
        "{}",
        b.xa11 + b.xa12
    );
}

/// The multipole resistance is the inverse of the multipole mobility: the 12x12 friction
/// rebuilt from the ten functions (`friction_matrix`, any direction) times the physical
/// mobility of the same solve is the identity. This checks the unit conversions, the element
/// each function is read from, and the symmetry rules for the blocks the functions do not name.
#[test]
fn multipole_resistance_is_the_inverse_of_the_mobility() {
    let hs = hard_spheres(8);
    let s = 2.3;
    for d in [[0.0f64, 0.0, 1.0], [1.0, 2.0, -0.5], [-0.3, 0.0, 0.2]] {
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let p2 = [s * d[0] / n, s * d[1] / n, s * d[2] / n];
        let sol = solve(
            &[[0.0, 0.0, 0.0], p2],
            &Boundary::Unbounded,
            &hs,
            8,
            SolveOptions::default(),
        )
        .unwrap();
        let f = multipole_resistance(&hs, s, 8).unwrap();
        let r = f.friction_matrix(d).unwrap();
        let scale = csm_physics::multipole::basis::mobility_unit;
        let mut worst = 0.0f64;
        #[allow(clippy::needless_range_loop)]
        for i in 0..12 {
            for j in 0..12 {
                let rm: f64 = (0..12)
                    .map(|k| r[i][k] * sol.mobility_at(k, j) / scale(k, j))
                    .sum();
                let want = if i == j { 1.0 } else { 0.0 };
                worst = worst.max((rm - want).abs());
                assert!(
                    (r[i][j] - r[j][i]).abs() < 1e-12 * r[i][i].abs(),
                    "friction not symmetric"
                );
            }
        }
        println!("d = {d:?}: |R M - I| = {worst:.1e}");
        assert!(worst < 1e-11, "R M - I = {worst} for d = {d:?}");
    }
}

/// The join: below it the near-field theory, above it the order-20 multipole result
/// extrapolated over L = 18, 19, 20. Where both are computed at the join they agree to
/// round-off (measured: 1.2e-13 relative), and `resistance` is continuous across it. The
/// independent Y recurrences also agree with the multipole solve at s = 2.2 (6e-9).
#[test]
fn join_is_continuous() {
    let hs = hard_spheres(20);
    let c = series_coefficients(SERIES_TERMS).unwrap();
    let s = JOIN_SEPARATION;
    let jo = jeffrey_onishi_with(&c, s).unwrap();
    let (mp, step) = multipole_resistance_extrapolated(&hs, s, JOIN_ORDER).unwrap();
    let mismatch = max_rel(&jo, &mp);
    println!("join s = {s}: max relative mismatch {mismatch:.1e} (Aitken step {step:.1e})");
    assert!(mismatch < 1e-11);
    let below = resistance(&hs, s - 1e-12).unwrap();
    let above = resistance(&hs, s).unwrap();
    assert!(max_rel(&below, &above) < 1e-11);
    let (mp, _) = multipole_resistance_extrapolated(&hs, 2.2, JOIN_ORDER).unwrap();
    let m = max_rel(&jeffrey_onishi_with(&c, 2.2).unwrap(), &mp);
    println!("s = 2.2: JO series vs multipole {m:.1e}");
    assert!(m < 3e-8);
}

/// The Y^B sign convention, fixed by the far field: `Y^B_12 = +3/(2 s^2) + O(s^-4)` (the
/// inverse of `y12b = -1/(2 s^2)`), `Y^B_11 = -(9/8)/s^3 + ...` (the first term of its JO series);
/// and the other leading terms,
/// `X^A_12 = -3/(2s)`, `Y^A_12 = -3/(4s)`, `X^C_12 = -1/s^3`, `Y^C_12 = 1/(2 s^3)`.
#[test]
fn far_field_fixes_the_conventions() {
    let hs = hard_spheres(20);
    let s = 20.0;
    let r = resistance(&hs, s).unwrap();
    println!("s = 20: {:?}", r);
    assert!((r.yb12 * s * s / 1.5 - 1.0).abs() < 0.01);
    assert!(
        (r.yb11 * s.powi(3) / -1.125 - 1.0).abs() < 0.05,
        "YB11 {}",
        r.yb11
    );
    assert!((r.xa12 * s / -1.5 - 1.0).abs() < 0.01);
    assert!((r.ya12 * s / -0.75 - 1.0).abs() < 0.01);
    assert!((r.xc12 * s.powi(3) + 1.0).abs() < 0.01);
    assert!((r.yc12 * s.powi(3) - 0.5).abs() < 0.01);
    // Self terms: X^A_11 = 1 + (9/4)/s^2 + ... (the reflected Stokeslet), the others closer to 1.
    assert!(((r.xa11 - 1.0) * s * s / 2.25 - 1.0).abs() < 0.02);
    for v in [r.ya11, r.xc11, r.yc11] {
        assert!((v - 1.0).abs() < 2e-3);
    }
}

/// Bad input is an error, never a panic or a NaN.
#[test]
fn bad_input_is_an_error() {
    let hs = hard_spheres(20);
    for s in [1.9, 2.0, f64::NAN, f64::INFINITY, -3.0] {
        assert!(
            matches!(
                resistance(&hs, s),
                Err(LubricationError::InvalidSeparation(_))
            ),
            "s = {s}"
        );
        assert!(matches!(
            near_contact(s),
            Err(LubricationError::InvalidSeparation(_))
        ));
        assert!(matches!(
            jeffrey_onishi(s, 20),
            Err(LubricationError::InvalidSeparation(_))
        ));
    }
    assert!(matches!(
        multipole_resistance(&hs, 1.5, 4),
        Err(LubricationError::InvalidSeparation(_))
    ));
    assert!(matches!(
        multipole_resistance(&hs, 3.0, 0),
        Err(LubricationError::Solve(SolveError::InvalidOrder { .. }))
    ));
    assert!(matches!(
        multipole_resistance(&hard_spheres(4), 3.0, 6),
        Err(LubricationError::Solve(SolveError::MissingOrders(_)))
    ));
    assert!(matches!(
        jeffrey_onishi(2.5, 5),
        Err(LubricationError::InvalidTerms(5))
    ));
    assert!(matches!(
        series_coefficients(10_000),
        Err(LubricationError::InvalidTerms(_))
    ));
    let shell = CoreShell::new(0.9, 10.0).unwrap().coefficients(6).unwrap();
    assert!(matches!(
        resistance(&shell, 2.5),
        Err(LubricationError::NotHardSphere { .. })
    ));
    // Core-shell pairs do go through the multipole route.
    let r = multipole_resistance(&shell, 2.5, 6).unwrap();
    assert!(r.to_array().iter().all(|v| v.is_finite()));
    let ones = ResistanceFunctions::from_array([1.0; 10]);
    assert!(
        ones.friction_matrix([0.0; 3]).is_none()
            && ones.friction_matrix([f64::NAN, 0.0, 1.0]).is_none()
    );
    // Too few orders in the given coefficients: resistance re-evaluates them.
    assert!(resistance(&hard_spheres(3), 3.0).is_ok());
}
