//! Exact two-sphere resistance functions of two equal hard spheres at any separation, near
//! contact included: the exact two-body friction that the lubrication (two-body superposition)
//! correction of docs/two-body.md §1 needs, `zeta_exact^(2) - zeta_L^(2)`.
//!
//! Units b = 1 (the sphere radius a = b), eta0 = 1; `s = r/b` is the centre distance and
//! `xi = s - 2` the gap. The ten functions follow Jeffrey & Onishi (J. Fluid Mech. 139, 261
//! (1984), "JO") for `lambda = a2/a1 = 1`, normalized as in docs/two-body.md §2:
//! `A_ab = 6 pi [X^A_ab dd + Y^A_ab (I - dd)]`, `B_ab = 4 pi Y^B_ab eps.d`,
//! `C_ab = 8 pi [X^C_ab dd + Y^C_ab (I - dd)]`, with `(F_1, T_1, F_2, T_2)` the forces and
//! torques the spheres exert on the fluid, `d` the unit vector from sphere 1 to sphere 2, and
//! `T_a = sum_b B_ab U_b` (see [`ResistanceFunctions::friction_matrix`] for the whole matrix).
//!
//! **Sign convention of Y^B.** Conventions differ between references (B or B-tilde, which
//! sphere `d` points from). It is fixed here by the far-field term `Y^B_12 = +3/(2 s^2) + ...`:
//! the leading term of the inverse of the mobility, whose `y12b = -1/(2 s^2)`
//! (docs/reference-data.md §1.3; [`crate::multipole::pair`]) gives `Y^B_12 = -3 y12b`. With this
//! convention `Y^B_11 < 0` and `Y^B_12 > 0` at every `s`, exactly as in
//! docs/reference-data.md §1.2 (Townsend's files), and a sphere sliding along `+x` past a fixed
//! neighbour at `+z` pushes the fluid with a torque along `+y` (`T_1 = -4 pi Y^B_11 e_y`).
//!
//! Three routes, and how [`joined::resistance`] joins them:
//!
//! * [`multipole_resistance`]: invert the 12x12 mobility of the multipole pair solve. Exact as
//!   the order `L -> inf`, but the series converges slowly near contact, where the squeezing
//!   functions diverge like `1/xi` (a finite `L` always gives a finite friction).
//! * [`near_contact`]: the JO near-contact asymptotic forms
//!   `g1/xi + g2 ln(1/xi) + A + g3 xi ln(1/xi)`, errors `O(xi)`. They are what
//!   docs/reference-data.md §1.2 tabulates at s = 2.0001 and 2.01 (Townsend's near-field file,
//!   with 100-term constants); at s = 2.01 they are off the exact functions by up to 3.1e-3
//!   relative (Y^B_11, whose `O(xi)` term is `-0.29 xi`).
//! * [`near_field::jeffrey_onishi`]: the exact functions near contact. X^A and X^C from the exact
//!   bispherical-coordinate solutions (Stimson & Jeffery 1926, Brenner 1961, Jeffery 1915);
//!   Y^A, Y^B, Y^C from JO's power series in `t = 2/s`, with their singular parts summed in
//!   closed form so that the series converges at contact ("twin" form, JO section 3).
//!
//! [`joined::resistance`] uses [`near_field::jeffrey_onishi`] below [`joined::JOIN_SEPARATION`] = 2.5 and the order-20
//! multipole result, Aitken-extrapolated over L = 18, 19, 20, above it. Accuracy (tests):
//! X^A and X^C exact to round-off (1e-10 relative at `xi = 1e-6`); Y^A, Y^B, Y^C within about
//! 2e-6 absolute at contact, 5e-8 at s = 2.1, 1e-9 at 2.2, round-off from 2.5; above the join the
//! multipole result agrees with the near-field theory to 1e-13 (s = 2.5) and with Wilson's
//! mid-field table to its 6 printed digits.

use std::f64::consts::PI;

use faer::Mat;
use thiserror::Error;

use crate::aitken::extrapolate;
use crate::multipole::coaxial_pair::CoaxialPair;
use crate::multipole::error::SolveError;
use crate::single_particle::Coefficients;

pub mod joined;
pub mod near_field;

/// Fewest and most terms accepted for the JO series.
pub const MIN_TERMS: usize = 10;
pub const MAX_TERMS: usize = 400;

/// Why resistance functions could not be computed.
#[derive(Debug, Error)]
pub enum LubricationError {
    #[error(
        "the centre distance must be a finite number above contact, s > 2 (got s = {0}); at contact the squeezing resistances are infinite"
    )]
    InvalidSeparation(f64),
    #[error(
        "the near-contact forms hold for hard spheres only (got gamma = {gamma}, y = {y}); use multipole_resistance for core-shell particles"
    )]
    NotHardSphere { gamma: f64, y: f64 },
    #[error("the Jeffrey-Onishi series needs between {MIN_TERMS} and {MAX_TERMS} terms, got {0}")]
    InvalidTerms(usize),
    #[error("invalid two-body table: {0}")]
    InvalidTable(String),
    #[error(transparent)]
    Solve(#[from] SolveError),
}

/// The ten resistance functions of two equal spheres at one separation (normalization and
/// signs: module docs). `xa11, ya11, xc11, yc11 -> 1` as `s -> inf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResistanceFunctions {
    pub xa11: f64,
    pub ya11: f64,
    pub yb11: f64,
    pub xc11: f64,
    pub yc11: f64,
    pub xa12: f64,
    pub ya12: f64,
    pub yb12: f64,
    pub xc12: f64,
    pub yc12: f64,
}

/// Names in the order of [`ResistanceFunctions::to_array`] (the column order of
/// docs/reference-data.md §1.2).
pub const NAMES: [&str; 10] = [
    "XA11", "YA11", "YB11", "XC11", "YC11", "XA12", "YA12", "YB12", "XC12", "YC12",
];

impl ResistanceFunctions {
    pub fn to_array(&self) -> [f64; 10] {
        [
            self.xa11, self.ya11, self.yb11, self.xc11, self.yc11, self.xa12, self.ya12, self.yb12,
            self.xc12, self.yc12,
        ]
    }
    pub fn from_array(a: [f64; 10]) -> Self {
        ResistanceFunctions {
            xa11: a[0],
            ya11: a[1],
            yb11: a[2],
            xc11: a[3],
            yc11: a[4],
            xa12: a[5],
            ya12: a[6],
            yb12: a[7],
            xc12: a[8],
            yc12: a[9],
        }
    }

    /// The 12x12 pair friction in physical units (eta0 = b = 1) for sphere 2 at `+s d` from
    /// sphere 1 (`d` need not be normalized): `(F_1, T_1, F_2, T_2) = R (U_1, Omega_1, U_2,
    /// Omega_2)`, each particle ordered `(x, y, z)` of force then torque, forces and torques on
    /// the fluid. The blocks the ten functions do not name follow from the pair symmetry of
    /// equal spheres (JO section 1): `A_22 = A_11`, `A_21 = A_12`, likewise `C`; `B_22 = -B_11`,
    /// `B_21 = -B_12` (`B` is odd in `d`); and `F_a = ... + sum_b B_ba^T Omega_b` (reciprocity),
    /// so `R` is symmetric. Returns `None` for a zero or non-finite `d`.
    pub fn friction_matrix(&self, d: [f64; 3]) -> Option<[[f64; 12]; 12]> {
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        let d = d.map(|v| v / norm);
        let delta = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
        let eps_d = |i: usize, j: usize| {
            // eps_ijk d_k
            let k = 3 - i - j;
            if i == j {
                0.0
            } else if (i + 1) % 3 == j {
                d[k]
            } else {
                -d[k]
            }
        };
        let sym =
            |x: f64, y: f64, i: usize, j: usize| x * d[i] * d[j] + y * (delta(i, j) - d[i] * d[j]);
        // Y^B of the block (a, b): B_11, B_12 as given, B_21 = -B_12, B_22 = -B_11.
        let yb = |a: usize, b: usize| {
            let v = if a == b { self.yb11 } else { self.yb12 };
            if a == 0 { v } else { -v }
        };
        let mut r = [[0.0; 12]; 12];
        for a in 0..2 {
            for b in 0..2 {
                let (xa, ya, xc, yc) = if a == b {
                    (self.xa11, self.ya11, self.xc11, self.yc11)
                } else {
                    (self.xa12, self.ya12, self.xc12, self.yc12)
                };
                for i in 0..3 {
                    for j in 0..3 {
                        r[6 * a + i][6 * b + j] = 6.0 * PI * sym(xa, ya, i, j);
                        r[6 * a + 3 + i][6 * b + 3 + j] = 8.0 * PI * sym(xc, yc, i, j);
                        // T_a from U_b: B_ab; F_a from Omega_b: (B_ba)^T.
                        r[6 * a + 3 + i][6 * b + j] = 4.0 * PI * yb(a, b) * eps_d(i, j);
                        r[6 * a + i][6 * b + 3 + j] = 4.0 * PI * yb(b, a) * eps_d(j, i);
                    }
                }
            }
        }
        Some(r)
    }
}

fn check_separation(s: f64) -> Result<(), LubricationError> {
    if s.is_finite() && s > 2.0 {
        Ok(())
    } else {
        Err(LubricationError::InvalidSeparation(s))
    }
}

// ---------------------------------------------------------------------------------------------
// Multipole route
// ---------------------------------------------------------------------------------------------

/// The resistance functions from the multipole pair solve at order `order` (1..=60, the
/// coaxial solver of [`crate::multipole::coaxial_pair`]), for any particle model: its 12x12
/// friction in physical units, normalized by `6 pi`, `4 pi`, `8 pi`. Each function is the
/// mean of the two matrix elements that carry it (they agree to round-off).
pub fn multipole_resistance(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<ResistanceFunctions, LubricationError> {
    functions_of(&solve_pair(coefficients, s, order)?, order)
}

/// The coaxial pair at `s >= 2` (touching allowed: core-shell friction stays finite there).
fn solve_pair(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<CoaxialPair, LubricationError> {
    if !s.is_finite() || s < 2.0 {
        return Err(LubricationError::InvalidSeparation(s));
    }
    Ok(CoaxialPair::solve(coefficients, s, order)?)
}

/// The resistance functions of an already solved coaxial pair at `order`.
fn functions_of(pair: &CoaxialPair, order: usize) -> Result<ResistanceFunctions, LubricationError> {
    let f = functions_from_friction(&pair.friction(order)?);
    if f.to_array().iter().any(|v| !v.is_finite()) {
        return Err(SolveError::NonFinite("pair resistance").into());
    }
    Ok(f)
}

/// The ten functions read off a 12x12 pair friction in physical units (the solver's ordering,
/// sphere 2 at `+s e_z`), each the mean of the two matrix elements that carry it.
pub fn functions_from_friction(r: &Mat<f64>) -> ResistanceFunctions {
    let (a, b, c) = (6.0 * PI, 4.0 * PI, 8.0 * PI);
    ResistanceFunctions {
        xa11: r[(2, 2)] / a,
        ya11: 0.5 * (r[(0, 0)] + r[(1, 1)]) / a,
        // B_11 = 4 pi Y^B_11 eps.e_z: element (T_y, U_x) is -4 pi Y, (T_x, U_y) is +4 pi Y.
        yb11: 0.5 * (r[(3, 1)] - r[(4, 0)]) / b,
        xc11: r[(5, 5)] / c,
        yc11: 0.5 * (r[(3, 3)] + r[(4, 4)]) / c,
        xa12: r[(2, 8)] / a,
        ya12: 0.5 * (r[(0, 6)] + r[(1, 7)]) / a,
        yb12: 0.5 * (r[(3, 7)] - r[(4, 6)]) / b,
        xc12: r[(5, 11)] / c,
        yc12: 0.5 * (r[(3, 9)] + r[(4, 10)]) / c,
    }
}

/// [`multipole_resistance`] extrapolated in the order over `order - 2, order - 1, order`
/// (Aitken, function by function, [`crate::aitken::extrapolate`]), and the largest relative
/// extrapolation step as an error estimate. Below order 3 there is
/// nothing to extrapolate from: the plain result comes back with an infinite step.
pub fn multipole_resistance_extrapolated(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<(ResistanceFunctions, f64), LubricationError> {
    if order < 3 {
        return Ok((multipole_resistance(coefficients, s, order)?, f64::INFINITY));
    }
    let pair = solve_pair(coefficients, s, order)?;
    let f0 = functions_of(&pair, order - 2)?.to_array();
    let f1 = functions_of(&pair, order - 1)?.to_array();
    let f2 = functions_of(&pair, order)?.to_array();
    let (out, step) = extrapolate(&f0, &f1, &f2);
    Ok((ResistanceFunctions::from_array(out), step))
}

// ---------------------------------------------------------------------------------------------
// Near-contact asymptotic forms (JO 1984 as corrected by Townsend, arXiv:1802.08226)
// ---------------------------------------------------------------------------------------------

/// The singular coefficients `(g1, g2, g3)` of one JO function at lambda = 1: near contact
/// `F ~ g1/xi + g2 ln(1/xi) + A + g3 xi ln(1/xi)`, and in the series `F = sum c_m t^m` of one
/// parity `c_m -> g1 + 2 g2/m - 4 g3/(m (m+2))` (which is what makes the twin form converge).
/// Values: the lambda-polynomials of JO (3.16), (4.16), (5.6), (7.10) as printed in Townsend
/// (2018) eqs (10)-(12), (30) and his code `functions_nearfield.py` (Pecnut/stokesian-dynamics),
/// evaluated at lambda = 1, e.g. X^A: `g1 = 2 l^2/(1+l)^3 = 1/4`,
/// `g2 = l (1 + 7 l + l^2)/(5 (1+l)^3) = 9/40`,
/// `g3 = (1 + 18 l - 29 l^2 + 18 l^3 + l^4)/(42 (1+l)^3) = 3/112`.
const G_XA: (f64, f64, f64) = (0.25, 9.0 / 40.0, 3.0 / 112.0);
/// Y^A: `g2 = 4 l (2 + l + 2 l^2)/(15 (1+l)^3) = 1/6`; `g3 = 2 (16 - 45 l + 58 l^2 - 45 l^3 +
/// 16 l^4)/(375 (1+l)^3)` vanishes at lambda = 1.
const G_YA: (f64, f64, f64) = (0.0, 1.0 / 6.0, 0.0);
/// Y^B: `g2 = -l (4 + l)/(5 (1+l)^2) = -1/4`, `g3 = -(32 - 33 l + 83 l^2 + 43 l^3)/(250 (1+l)^2)
/// = -1/8`.
const G_YB: (f64, f64, f64) = (0.0, -0.25, -0.125);
/// Y^C_11: `g2 = 2 l/(5 (1+l)) = 1/5`, `g3 = (8 + 6 l + 33 l^2)/(125 (1+l)) = 47/250`.
const G_YC11: (f64, f64, f64) = (0.0, 0.2, 47.0 / 250.0);
/// Y^C_12: `g4 = l^2/(10 (1+l)) = 1/20`, `g5 = l (43 - 24 l + 43 l^2)/(500 (1+l)) = 31/500`.
const G_YC12: (f64, f64, f64) = (0.0, 0.05, 31.0 / 500.0);

/// Apery's constant zeta(3).
const ZETA3: f64 = 1.202_056_903_159_594_3;

/// The O(1) constants `A` of the near-contact forms, in the order of [`NAMES`] (JO's
/// `A^X_11`, `A^X_12`, `A^Y_11`, ..., `B^Y_11`, ..., `C^Y_12` at lambda = 1, which JO and
/// Townsend quote to 4 digits, e.g. 0.9954 for X^A_11):
/// * X^C: the contact values `7 zeta(3)/8` and `-zeta(3)/8` (Townsend eqs (26)-(27): the
///   Hurwitz zeta `l^3/(1+l)^3 zeta(3, l/(1+l))` at lambda = 1);
/// * X^A: the limit of the exact bispherical functions minus the singular terms, fitted by
///   `A + b xi + c xi^2 ln xi + d xi^2` on 40 gaps in [2e-5, 2e-3] (residual 7e-8; the same fit
///   gives the X^C contact values to 2e-12). The JO series with 400 terms agrees to 3e-7;
/// * Y^A, Y^B, Y^C: `contact_constants(&series_coefficients(400))` (100 s to compute, so not
///   redone at run time). Their truncation error is about 1e-6: 300 and 400 terms differ by at
///   most 1.3e-6 (Y^B), the X^A analogue of the 400-term value is off by 3e-7.
///
/// Townsend's near-field file (docs/reference-data.md §1.2) used 100 terms, so its constants are
/// off by up to 7e-5 (X^A_11) and 4.7e-5 (Y^B_11); the test `table_near_field_rows_are_the_
/// 100_term_asymptotic_forms` shows this.
pub const CONTACT_CONSTANTS: [f64; 10] = [
    0.995_360_805_0,   // XA11
    0.998_323_654_4,   // YA11
    0.238_966_538_8,   // YB11
    7.0 * ZETA3 / 8.0, // XC11
    0.702_851_729_8,   // YC11
    -0.350_219_379_5,  // XA12
    -0.273_662_553_0,  // YA12
    -0.001_664_092_0,  // YB12
    -ZETA3 / 8.0,      // XC12
    -0.027_434_917_5,  // YC12
];

/// The Jeffrey–Onishi near-contact asymptotic forms (lambda = 1) at `s > 2`:
/// `F = sigma [g1/xi + g2 ln(1/xi) + g3 xi ln(1/xi)] + A` with the singular coefficients above
/// and the constants [`CONTACT_CONSTANTS`]; X^C: `7 zeta(3)/8 - (1/8) xi ln(1/xi)` and
/// `-zeta(3)/8 + (1/8) xi ln(1/xi)` (Townsend eqs (26)-(27)). Errors are `O(xi)`: use
/// [`near_field::jeffrey_onishi`] for the exact functions.
pub fn near_contact(s: f64) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    Ok(near_contact_unchecked(s))
}

fn near_contact_unchecked(s: f64) -> ResistanceFunctions {
    let xi = s - 2.0;
    let l = (1.0 / xi).ln();
    let sing = |g: (f64, f64, f64)| g.0 / xi + g.1 * l + g.2 * xi * l;
    let a = CONTACT_CONSTANTS;
    ResistanceFunctions {
        xa11: sing(G_XA) + a[0],
        ya11: sing(G_YA) + a[1],
        yb11: sing(G_YB) + a[2],
        xc11: a[3] - 0.125 * xi * l,
        yc11: sing(G_YC11) + a[4],
        xa12: -sing(G_XA) + a[5],
        ya12: -sing(G_YA) + a[6],
        yb12: -sing(G_YB) + a[7],
        xc12: a[8] + 0.125 * xi * l,
        yc12: sing(G_YC12) + a[9],
    }
}
