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
//! Three routes, and how [`resistance`] joins them:
//!
//! * [`multipole_resistance`]: invert the 12x12 mobility of the multipole pair solve. Exact as
//!   the order `L -> inf`, but the series converges slowly near contact, where the squeezing
//!   functions diverge like `1/xi` (a finite `L` always gives a finite friction).
//! * [`near_contact`]: the JO near-contact asymptotic forms
//!   `g1/xi + g2 ln(1/xi) + A + g3 xi ln(1/xi)`, errors `O(xi)`. They are what
//!   docs/reference-data.md §1.2 tabulates at s = 2.0001 and 2.01 (Townsend's near-field file,
//!   with 100-term constants); at s = 2.01 they are off the exact functions by up to 3.1e-3
//!   relative (Y^B_11, whose `O(xi)` term is `-0.29 xi`).
//! * [`jeffrey_onishi`]: the exact functions near contact. X^A and X^C from the exact
//!   bispherical-coordinate solutions (Stimson & Jeffery 1926, Brenner 1961, Jeffery 1915);
//!   Y^A, Y^B, Y^C from JO's power series in `t = 2/s`, with their singular parts summed in
//!   closed form so that the series converges at contact ("twin" form, JO section 3).
//!
//! [`resistance`] uses [`jeffrey_onishi`] below [`JOIN_SEPARATION`] = 2.5 and the order-20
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
use crate::multipole::error::{MAX_ORDER, SolveError};
use crate::single_particle::{Coefficients, Method};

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
/// [`jeffrey_onishi`] for the exact functions.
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

// ---------------------------------------------------------------------------------------------
// Jeffrey–Onishi power series (the recurrences of JO sections 3-7)
// ---------------------------------------------------------------------------------------------

/// Fewest and most terms accepted for the JO series.
pub const MIN_TERMS: usize = 10;
pub const MAX_TERMS: usize = 400;

/// Coefficients `c_m`, `m = 0..=kmax`, of the JO series in `t = 2/s` at lambda = 1:
/// `X^A_11 = sum_even xa_m t^m`, `X^A_12 = -sum_odd xa_m t^m`, `Y^A_11 = sum_even ya_m t^m`,
/// `Y^A_12 = -sum_odd ya_m t^m`, `Y^B_11 = sum_odd yb_m t^m`, `Y^B_12 = -sum_even yb_m t^m`,
/// `Y^C_11 = sum_even yc_m t^m`, `Y^C_12 = sum_odd yc_m t^m`.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesCoefficients {
    pub xa: Vec<f64>,
    pub ya: Vec<f64>,
    pub yb: Vec<f64>,
    pub yc: Vec<f64>,
}

/// One family `P`, `Q` or `V` of recurrence coefficients `(n, p, q)` with `p + q <= kmax`.
/// Only `1 <= n <= p + 1` can be non-zero (every term of the recurrences carries an index
/// `p - n + 1 >= 0`), so just those are stored.
struct Table {
    kmax: usize,
    base: Vec<usize>,
    data: Vec<f64>,
}

impl Table {
    fn new(kmax: usize) -> Self {
        let mut base = vec![0; (kmax + 1) * (kmax + 1)];
        let mut len = 0;
        for p in 0..=kmax {
            for q in 0..=kmax - p {
                base[p * (kmax + 1) + q] = len;
                len += p + 1;
            }
        }
        Table {
            kmax,
            base,
            data: vec![0.0; len],
        }
    }
    /// The element `(n, p, q)`, zero outside the stored range (negative `p` or `q` included).
    #[inline]
    fn get(&self, n: usize, p: isize, q: isize) -> f64 {
        if p < 0 || q < 0 {
            return 0.0;
        }
        let (p, q) = (p as usize, q as usize);
        if n > p + 1 || p + q > self.kmax {
            return 0.0;
        }
        self.data[self.base[p * (self.kmax + 1) + q] + n - 1]
    }
    #[inline]
    fn set(&mut self, n: usize, p: usize, q: usize, v: f64) {
        let i = self.base[p * (self.kmax + 1) + q] + n - 1;
        self.data[i] = v;
    }
    /// `2^-k sum_{q=0..k} T(1, k - q, q)`: the lambda = 1 value of JO's `f_k(lambda)/(1+lambda)^k`
    /// (JO (3.15); Townsend eq (9)) divided by `2^k`, i.e. the coefficient of `t^k = (2/s)^k`.
    fn series(&self) -> Vec<f64> {
        (0..=self.kmax)
            .map(|k| {
                (0..=k)
                    .map(|q| self.get(1, (k - q) as isize, q as isize))
                    .sum::<f64>()
                    * 0.5f64.powi(k as i32)
            })
            .collect()
    }
}

/// Pascal's triangle as f64 (exact up to 2^53, within 1 ulp beyond; C(800, 400) ~ 1e240).
fn binomials(nmax: usize) -> Vec<Vec<f64>> {
    let mut c = vec![vec![0.0; nmax + 1]; nmax + 1];
    for n in 0..=nmax {
        c[n][0] = 1.0;
        for k in 1..=n {
            c[n][k] = c[n - 1][k - 1] + if k < n { c[n - 1][k] } else { 0.0 };
        }
    }
    c
}

/// `n x s` table of a coefficient of the recurrences (they depend on `n` and the summation
/// index `s` only, so they are computed once, not in the inner loop).
fn coefficient_table(kmax: usize, f: impl Fn(f64, f64) -> f64) -> Vec<Vec<f64>> {
    (0..=kmax + 1)
        .map(|n| {
            (0..=kmax + 1)
                .map(|s| {
                    if n == 0 || s == 0 {
                        0.0
                    } else {
                        f(n as f64, s as f64)
                    }
                })
                .collect()
        })
        .collect()
}

/// The X^A (axisymmetric translation) recurrences, JO (3.9)-(3.10) with `P_100 = V_100 = 1`,
/// in the corrected form of Townsend (2018) eqs (5)-(8): for `s = 1..=q`,
/// `P_npq = sum C(n+s, n) [n(2n+1)(2ns-n-s+2)/(2(n+1)(2s-1)(n+s)) P_s(q-s)(p-n+1)
///   - n(2n-1)/(2(n+1)) P_s(q-s)(p-n-1) - n(4n^2-1)/(2(n+1)(2s+1)) V_s(q-s-2)(p-n+1)]`,
/// `V_npq = P_npq - 2n/((n+1)(2n+3)) sum C(n+s, n) P_s(q-s)(p-n-1)`.
/// Every term has a lower `p + q`, so the tables fill in order of `p + q`.
fn recurrence_xa(kmax: usize, c: &[Vec<f64>]) -> Vec<f64> {
    let a1 = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * n * (2.0 * n + 1.0) * (2.0 * n * s - n - s + 2.0)
            / (2.0 * (n + 1.0) * (2.0 * s - 1.0) * (n + s))
    });
    let a2 = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
    });
    let a3 = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * n * (4.0 * n * n - 1.0)
            / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
    });
    let av = coefficient_table(kmax, |n, s| {
        c[(n + s) as usize][n as usize] * 2.0 * n / ((n + 1.0) * (2.0 * n + 3.0))
    });
    let mut pt = Table::new(kmax);
    let mut vt = Table::new(kmax);
    pt.set(1, 0, 0, 1.0);
    vt.set(1, 0, 0, 1.0);
    for w in 1..=kmax {
        for p in 0..=w {
            let q = w - p;
            for n in 1..=p + 1 {
                let (pi, qi, ni) = (p as isize, q as isize, n as isize);
                let (mut sp, mut sv) = (0.0, 0.0);
                // P_s(q-s)(.) vanishes for s > q - s + 1.
                for s in 1..=q.div_ceil(2) {
                    let si = s as isize;
                    let pm = pt.get(s, qi - si, pi - ni - 1);
                    sp += a1[n][s] * pt.get(s, qi - si, pi - ni + 1)
                        - a2[n][s] * pm
                        - a3[n][s] * vt.get(s, qi - si - 2, pi - ni + 1);
                    sv += av[n][s] * pm;
                }
                pt.set(n, p, q, sp);
                vt.set(n, p, q, sp - sv);
            }
        }
    }
    pt.series()
}

/// The Y recurrences (transverse translation and rotation, coupled P, Q, V): JO (4.6)-(4.11)
/// and (7.3)-(7.5), as corrected in Townsend (2018) eq (18): for `s = 1..=q`, with
/// `C = C(n+s, n+1)`,
/// `P_npq = sum C [(2n+1)/(2(n+1)) (3(n+s) - (ns+1)(2ns-s-n+2))/(s(n+s)(2s-1)) P_s(q-s)(p-n+1)
///   + n(2n-1)/(2(n+1)) P_s(q-s)(p-n-1) + n(4n^2-1)/(2(n+1)(2s+1)) V_s(q-s-2)(p-n+1)
///   - 2(4n^2-1)/(3(n+1)) Q_s(q-s-1)(p-n+1)]`,
/// `Q_npq = sum C [s/(n+1) Q_s(q-s-1)(p-n) - 3/(2ns(n+1)) P_s(q-s)(p-n)]`,
/// `V_npq = P_npq + 2n/((n+1)(2n+3)) sum C P_s(q-s)(p-n-1)`.
/// Translation (Y^A, Y^B) starts from `P_100 = V_100 = 1, Q_100 = 0`, rotation (Y^C) from
/// `P_100 = V_100 = 0, Q_100 = 1`. Returns the P and Q series.
fn recurrence_y(kmax: usize, c: &[Vec<f64>], p0: f64, q0: f64) -> (Vec<f64>, Vec<f64>) {
    let bin = |n: f64, s: f64| c[(n + s) as usize][n as usize + 1];
    let b1 = coefficient_table(kmax, |n, s| {
        bin(n, s) * (2.0 * n + 1.0) / (2.0 * (n + 1.0))
            * (3.0 * (n + s) - (n * s + 1.0) * (2.0 * n * s - s - n + 2.0))
            / (s * (n + s) * (2.0 * s - 1.0))
    });
    let b2 = coefficient_table(kmax, |n, s| {
        bin(n, s) * n * (2.0 * n - 1.0) / (2.0 * (n + 1.0))
    });
    let b3 = coefficient_table(kmax, |n, s| {
        bin(n, s) * n * (4.0 * n * n - 1.0) / (2.0 * (n + 1.0) * (2.0 * s + 1.0))
    });
    let b4 = coefficient_table(kmax, |n, s| {
        bin(n, s) * 2.0 * (4.0 * n * n - 1.0) / (3.0 * (n + 1.0))
    });
    let bq1 = coefficient_table(kmax, |n, s| bin(n, s) * s / (n + 1.0));
    let bq2 = coefficient_table(kmax, |n, s| bin(n, s) * 3.0 / (2.0 * n * s * (n + 1.0)));
    let bv = coefficient_table(kmax, |n, s| {
        bin(n, s) * 2.0 * n / ((n + 1.0) * (2.0 * n + 3.0))
    });
    let mut pt = Table::new(kmax);
    let mut qt = Table::new(kmax);
    let mut vt = Table::new(kmax);
    pt.set(1, 0, 0, p0);
    vt.set(1, 0, 0, p0);
    qt.set(1, 0, 0, q0);
    for w in 1..=kmax {
        for p in 0..=w {
            let q = w - p;
            for n in 1..=p + 1 {
                let (pi, qi, ni) = (p as isize, q as isize, n as isize);
                let (mut sp, mut sq, mut sv) = (0.0, 0.0, 0.0);
                for s in 1..=q.div_ceil(2) {
                    let si = s as isize;
                    let pm = pt.get(s, qi - si, pi - ni - 1);
                    sp += b1[n][s] * pt.get(s, qi - si, pi - ni + 1)
                        + b2[n][s] * pm
                        + b3[n][s] * vt.get(s, qi - si - 2, pi - ni + 1)
                        - b4[n][s] * qt.get(s, qi - si - 1, pi - ni + 1);
                    sq += bq1[n][s] * qt.get(s, qi - si - 1, pi - ni)
                        - bq2[n][s] * pt.get(s, qi - si, pi - ni);
                    sv += bv[n][s] * pm;
                }
                pt.set(n, p, q, sp);
                qt.set(n, p, q, sq);
                vt.set(n, p, q, sp + sv);
            }
        }
    }
    (pt.series(), qt.series())
}

/// The JO series coefficients up to `t^kmax` (see [`SeriesCoefficients`]); `kmax` in
/// `MIN_TERMS..=MAX_TERMS`. The cost grows like `kmax^4` (release: 0.07 s at 100, 0.5 s at
/// 150, 2 s at 200, 100 s and 0.7 GB at 400).
/// Y^B's series is twice the Q series of the translation problem (Townsend eq (21)), Y^C's the
/// Q series of the rotation problem (eq (29)).
pub fn series_coefficients(kmax: usize) -> Result<SeriesCoefficients, LubricationError> {
    if !(MIN_TERMS..=MAX_TERMS).contains(&kmax) {
        return Err(LubricationError::InvalidTerms(kmax));
    }
    let c = binomials(2 * kmax + 2);
    let xa = recurrence_xa(kmax, &c);
    let (ya, qa) = recurrence_y(kmax, &c, 1.0, 0.0);
    let (_, yc) = recurrence_y(kmax, &c, 0.0, 1.0);
    Ok(SeriesCoefficients {
        xa,
        ya,
        yb: qa.iter().map(|v| 2.0 * v).collect(),
        yc,
    })
}

/// Closed forms of `(sum t^m, sum (2/m) t^m, sum 4/(m(m+2)) t^m)`, `t = 2/s`, over the odd
/// `m >= 1` or the even `m >= 2`. Derived here from `4/(m(m+2)) = 2/m - 2/(m+2)`:
/// odd: `t/(1-t^2)`, `L = ln((1+t)/(1-t))`, `L (1 - 1/t^2) + 2/t`;
/// even: `t^2/(1-t^2)`, `L = -ln(1-t^2)`, `L (1 - 1/t^2) + 1`.
/// Written with `xi = s - 2` (exact in floating point) so that `1 - t = xi/s` keeps its digits
/// at contact, and `1 - 1/t^2 = -xi (s+2)/4`.
fn closed_sums(s: f64, odd: bool) -> (f64, f64, f64) {
    let xi = s - 2.0;
    let w = -xi * (s + 2.0) / 4.0;
    if odd {
        let l = ((s + 2.0) / xi).ln();
        (2.0 * s / (xi * (s + 2.0)), l, l * w + s)
    } else {
        let l = (s * s / (xi * (s + 2.0))).ln();
        (4.0 / (xi * (s + 2.0)), l, l * w + 1.0)
    }
}

/// The remainders `r_m = c_m - g1 - 2 g2/m + 4 g3/(m(m+2))` of one parity, `m >= 1` (odd) or
/// `m >= 2` (even).
fn remainders(c: &[f64], odd: bool, g: (f64, f64, f64)) -> impl Iterator<Item = (usize, f64)> + '_ {
    let start = if odd { 1 } else { 2 };
    (start..c.len()).step_by(2).map(move |m| {
        let mf = m as f64;
        (
            m,
            c[m] - g.0 - 2.0 * g.1 / mf + 4.0 * g.2 / (mf * (mf + 2.0)),
        )
    })
}

/// `sum_m c_m t^m` over one parity, rearranged as JO do so that it converges up to contact:
/// `c_0 + sum r_m t^m + g1 S1(t) + g2 S2(t) - g3 S3(t)` with the closed forms above. The closed
/// parts carry the `1/xi`, `ln xi` and `xi ln xi` singularities exactly; the remainders decay
/// like `m^-3` with a factor that oscillates in sign (checked at 60 digits for X^A up to
/// m = 100: a property of the series, not round-off), so truncation leaves about 7e-5 at
/// contact with 100 terms and much less away from it (`t^m` damps the tail).
fn twin_sum(c: &[f64], s: f64, odd: bool, g: (f64, f64, f64)) -> f64 {
    let t = 2.0 / s;
    if s > DIRECT_SUM_FROM {
        // Far from contact the plain series converges fast, and the closed forms would cancel.
        let start = if odd { 1 } else { 0 };
        return (start..c.len())
            .step_by(2)
            .map(|m| c[m] * t.powi(m as i32))
            .sum();
    }
    let (s1, s2, s3) = closed_sums(s, odd);
    let mut sum = if odd { 0.0 } else { c[0] };
    for (m, r) in remainders(c, odd, g) {
        sum += r * t.powi(m as i32);
    }
    sum + g.0 * s1 + g.1 * s2 - g.2 * s3
}

/// Above this centre distance the JO series are summed as they stand (t <= 1/2: 150 terms
/// reach 1e-45).
const DIRECT_SUM_FROM: f64 = 4.0;

/// The constants of the near-contact forms implied by a set of series coefficients: the
/// `t -> 1` limit of the twin form minus its singular terms. With `t = 1/(1 + xi/2)`:
/// even: `S1 = 1/xi - 1/4`, `S2 = ln(1/xi)`, `S3 = 1 - xi ln(1/xi)`; odd: `S1 = 1/xi + 1/4`,
/// `S2 = ln(1/xi) + 2 ln 2`, `S3 = 2 - xi ln(1/xi)`, all `+ O(xi)`. So the constant is
/// `c_0 - g1/4 - g3 + sum r_m` (even) or `g1/4 + 2 g2 ln 2 - 2 g3 + sum r_m` (odd), as in
/// Townsend eqs (14a), (15), (22), (23), (31), (32). Returned in the order of [`NAMES`]
/// (X^C entries: the exact contact values).
pub fn contact_constants(c: &SeriesCoefficients) -> [f64; 10] {
    let k = |c: &[f64], odd: bool, g: (f64, f64, f64)| {
        let tail: f64 = remainders(c, odd, g).map(|(_, r)| r).sum();
        if odd {
            g.0 / 4.0 + 2.0 * g.1 * std::f64::consts::LN_2 - 2.0 * g.2 + tail
        } else {
            c[0] - g.0 / 4.0 - g.2 + tail
        }
    };
    [
        k(&c.xa, false, G_XA),
        k(&c.ya, false, G_YA),
        k(&c.yb, true, G_YB),
        7.0 * ZETA3 / 8.0,
        k(&c.yc, false, G_YC11),
        -k(&c.xa, true, G_XA),
        -k(&c.ya, true, G_YA),
        -k(&c.yb, false, G_YB),
        -ZETA3 / 8.0,
        k(&c.yc, true, G_YC12),
    ]
}

// ---------------------------------------------------------------------------------------------
// Exact bispherical-coordinate solutions (axisymmetric motions)
// ---------------------------------------------------------------------------------------------

/// Below this gap the bispherical sums (which need about `40/sqrt(xi)` terms) give way to the
/// near-contact forms, whose `O(xi)` error is then below 1e-7 absolute.
const BISPHERICAL_MIN_GAP: f64 = 1e-6;

/// `sum_n term(n)` until the terms are negligible (they decay like `exp(-2 n alpha)` or faster).
fn bispherical_sum(alpha: f64, term: impl Fn(f64) -> f64) -> f64 {
    let nmax = (40.0 / alpha).ceil() as usize + 10;
    let mut sum = 0.0;
    for n in 1..=nmax {
        let t = term(n as f64);
        sum += t;
        if t.abs() < 1e-18 * sum.abs() && n as f64 * alpha > 20.0 {
            break;
        }
    }
    sum
}

/// `sinh x - x` without cancellation (Taylor series below 1).
fn sinh_minus_x(x: f64) -> f64 {
    if x.abs() >= 1.0 {
        return x.sinh() - x;
    }
    let (x2, mut term, mut sum) = (x * x, x * x * x / 6.0, 0.0);
    for j in 1..12 {
        sum += term;
        term *= x2 / ((2 * j + 2) as f64 * (2 * j + 3) as f64);
    }
    sum
}

/// `cosh x - 1 - x^2/2` without cancellation (Taylor series below 1).
fn cosh_minus_quadratic(x: f64) -> f64 {
    if x.abs() >= 1.0 {
        return x.cosh() - 1.0 - 0.5 * x * x;
    }
    let (x2, mut term, mut sum) = (x * x, x.powi(4) / 24.0, 0.0);
    for j in 2..13 {
        sum += term;
        term *= x2 / ((2 * j + 1) as f64 * (2 * j + 2) as f64);
    }
    sum
}

/// `(X^A_11, X^A_12, X^C_11, X^C_12)` exact, from the bispherical solutions with
/// `cosh alpha = s/2`:
/// * co-translation along the line of centres, `X^A_11 + X^A_12` (Stimson & Jeffery, Proc. R.
///   Soc. A 111, 110 (1926)): `(4/3) sinh a sum n(n+1)/((2n-1)(2n+3)) [1 - (4 sinh^2((n+1/2)a)
///   - (2n+1)^2 sinh^2 a)/(2 sinh((2n+1)a) + (2n+1) sinh 2a)]`;
/// * approach, `X^A_11 - X^A_12`: a sphere moving towards a free (shear-free) plane, which is
///   the mid-plane of the symmetric squeeze (Brenner, Chem. Eng. Sci. 16, 242 (1961)):
///   `(4/3) sinh a sum n(n+1)/((2n-1)(2n+3)) [(4 cosh^2((n+1/2)a) + (2n+1)^2 sinh^2 a)/
///   (2 sinh((2n+1)a) - (2n+1) sinh 2a) - 1]`;
/// * rotation about the line of centres (Jeffery, Proc. London Math. Soc. 14, 327 (1915)):
///   counter-rotation sees a no-slip mid-plane, co-rotation a shear-free one, so
///   `X^C_11 -+ X^C_12 = sinh^3 a sum (+-1)^(n+1) csch^3(n a)`.
///
/// All four reproduce docs/reference-data.md §1.2 at s = 2.1 ... 4 to its 6 digits, and the
/// near-contact forms as `xi -> 0`. Near contact (`k alpha << 1`, `k = 2n+1`) the brackets are
/// differences of nearly equal terms (e.g. `2 sinh k a - k sinh 2a = O(k a^3 (k^2 - 4))`), so
/// they are written with `sinh x - x` and `cosh x - 1 - x^2/2`; for `k alpha >= 1` they are
/// divided through by `exp(k alpha)` to stay finite. `alpha` itself comes from `xi`:
/// `sinh alpha = sqrt(xi (s + 2))/2`.
fn bispherical_axisymmetric(s: f64) -> (f64, f64, f64, f64) {
    let xi = s - 2.0;
    let sh = 0.5 * (xi * (s + 2.0)).sqrt();
    let alpha = sh.asinh();
    let sh2a = 2.0 * sh * (1.0 + sh * sh).sqrt();
    let weight = |n: f64| n * (n + 1.0) / ((2.0 * n - 1.0) * (2.0 * n + 3.0));
    // The two brackets [1 - N_t/D_t] and [N_a/D_a - 1].
    let brackets = |n: f64| -> (f64, f64) {
        let k = 2.0 * n + 1.0;
        let x = k * alpha;
        if x < 1.0 {
            let (gk, g2) = (sinh_minus_x(x), sinh_minus_x(2.0 * alpha));
            let (hk, h2) = (cosh_minus_quadratic(x), cosh_minus_quadratic(2.0 * alpha));
            // 4 sinh^2(x/2) - k^2 sinh^2 a = 2 h(x) - (k^2/2) h(2a);
            // 2 sinh x + k sinh 2a = 4 x + 2 g(x) + k g(2a);
            // 4 cosh^2(x/2) + k^2 sinh^2 a = 4 + 2 x^2 + 2 h(x) + (k^2/2) h(2a)  (with k^2 a^2 = x^2);
            // 2 sinh x - k sinh 2a = 2 g(x) - k g(2a).
            let nt = 2.0 * hk - 0.5 * k * k * h2;
            let dt = 4.0 * x + 2.0 * gk + k * g2;
            let na = 4.0 + 2.0 * x * x + 2.0 * hk + 0.5 * k * k * h2;
            let da = 2.0 * gk - k * g2;
            (1.0 - nt / dt, na / da - 1.0)
        } else {
            let e = (-x).exp();
            let ksh2 = (k * sh).powi(2) * e;
            let nt = (1.0 - 2.0 * e + e * e) - ksh2;
            let dt = (1.0 - e * e) + k * sh2a * e;
            let na = (1.0 + 2.0 * e + e * e) + ksh2;
            let da = (1.0 - e * e) - k * sh2a * e;
            (1.0 - nt / dt, na / da - 1.0)
        }
    };
    let together = bispherical_sum(alpha, |n| weight(n) * brackets(n).0);
    let apart = bispherical_sum(alpha, |n| weight(n) * brackets(n).1);
    let sum_xa = 4.0 / 3.0 * sh * together;
    let diff_xa = 4.0 / 3.0 * sh * apart;
    let rot = |sign: f64| {
        bispherical_sum(alpha, |n| {
            let ratio = sh / (n * alpha).sinh();
            let sgn = if (n as usize) % 2 == 1 { 1.0 } else { sign };
            sgn * ratio * ratio * ratio
        })
    };
    let counter = rot(1.0); // X^C_11 - X^C_12
    let co = rot(-1.0); // X^C_11 + X^C_12
    (
        0.5 * (sum_xa + diff_xa),
        0.5 * (sum_xa - diff_xa),
        0.5 * (counter + co),
        0.5 * (co - counter),
    )
}

/// The exact resistance functions of two equal hard spheres at `s > 2` from the classical
/// near-field theory: X^A and X^C from the bispherical solutions (exact; below `xi = 1e-6` the
/// near-contact forms, whose `O(xi)` error is then below 2e-7), Y^A, Y^B, Y^C from the JO
/// series with `terms` terms (see [`jeffrey_onishi_with`]). About 0.07 s with 100 terms.
pub fn jeffrey_onishi(s: f64, terms: usize) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    let c = series_coefficients(terms)?;
    jeffrey_onishi_with(&c, s)
}

/// One Y function from its series in twin form, with the tail of the series restored: the
/// truncated remainders miss `sum_{m > K} r_m t^m`, which at contact is exactly the difference
/// between the converged constant ([`CONTACT_CONSTANTS`]) and the one the `K` terms imply
/// ([`contact_constants`]), and which decays like `t^K` away from it. So
/// `F = F_K(t) + (A - A_K) t^K`. Measured on X^A against the exact bispherical functions, this
/// takes the error of 100 terms from 7e-5 to below 1e-6 at every `s` (the remaining tail
/// oscillates in sign, so no smooth model does much better); with 60 terms it is below 3e-6.
fn y_function(
    c: &[f64],
    s: f64,
    odd: bool,
    g: (f64, f64, f64),
    sign: f64,
    index: usize,
    truncated: &[f64; 10],
) -> f64 {
    let f = sign * twin_sum(c, s, odd, g);
    if s > DIRECT_SUM_FROM {
        return f;
    }
    let k = (c.len() - 1) as i32;
    f + (CONTACT_CONSTANTS[index] - truncated[index]) * (2.0 / s).powi(k)
}

/// [`jeffrey_onishi`] with precomputed series coefficients (for many separations at once).
pub fn jeffrey_onishi_with(
    c: &SeriesCoefficients,
    s: f64,
) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    let (xa11, xa12, xc11, xc12) = if s - 2.0 < BISPHERICAL_MIN_GAP {
        let n = near_contact_unchecked(s);
        (n.xa11, n.xa12, n.xc11, n.xc12)
    } else {
        bispherical_axisymmetric(s)
    };
    let a = contact_constants(c);
    Ok(ResistanceFunctions {
        xa11,
        ya11: y_function(&c.ya, s, false, G_YA, 1.0, 1, &a),
        yb11: y_function(&c.yb, s, true, G_YB, 1.0, 2, &a),
        xc11,
        yc11: y_function(&c.yc, s, false, G_YC11, 1.0, 4, &a),
        xa12,
        ya12: y_function(&c.ya, s, true, G_YA, -1.0, 6, &a),
        yb12: y_function(&c.yb, s, false, G_YB, -1.0, 7, &a),
        xc12,
        yc12: y_function(&c.yc, s, true, G_YC12, 1.0, 9, &a),
    })
}

/// `(X^A_11, X^A_12)` from the JO series, evaluated exactly as the Y functions are (twin form,
/// tail restored). [`jeffrey_onishi_with`] takes X^A from the exact bispherical solution
/// instead; this is the check that the series machinery it uses for Y reaches that accuracy.
pub fn series_xa_functions(c: &SeriesCoefficients, s: f64) -> Result<(f64, f64), LubricationError> {
    check_separation(s)?;
    let a = contact_constants(c);
    Ok((
        y_function(&c.xa, s, false, G_XA, 1.0, 0, &a),
        y_function(&c.xa, s, true, G_XA, -1.0, 5, &a),
    ))
}

// ---------------------------------------------------------------------------------------------
// The joined exact functions
// ---------------------------------------------------------------------------------------------

/// Below this centre distance [`resistance`] takes the near-field theory, above it the
/// multipole solve. Chosen where the two agree to round-off: the largest relative mismatch of
/// the ten functions between [`jeffrey_onishi`] (100 terms) and the extrapolated order-20
/// multipole result is 2e-13 at s = 2.5 (test `join_is_continuous`); nearer contact the
/// multipole side converges too slowly: 7e-11 at 2.3, 2e-8 at 2.2, 4e-6 at 2.1, 5e-4 at 2.05
/// (X^A and Y^C_12 worst).
pub const JOIN_SEPARATION: f64 = 2.5;
/// Multipole order of [`resistance`] above the join (Aitken over `JOIN_ORDER - 2..=JOIN_ORDER`).
pub const JOIN_ORDER: usize = MAX_ORDER;
/// JO series terms of [`resistance`] below the join.
pub const SERIES_TERMS: usize = 100;

/// The exact resistance functions of two equal hard spheres at centre distance `s > 2`:
/// [`jeffrey_onishi`] below [`JOIN_SEPARATION`], the multipole solve at order [`JOIN_ORDER`]
/// extrapolated in the order above it. `coefficients` must describe hard spheres (gamma = 1
/// or y = inf); it is used as given if it reaches order 20, otherwise re-evaluated to order 20
/// (exact for hard spheres). Costs three pair solves (about 1 s) above the join, one series
/// evaluation (about 0.1 s) below it.
pub fn resistance(
    coefficients: &Coefficients,
    s: f64,
) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    if coefficients.method != Method::HardSphereLimit {
        return Err(LubricationError::NotHardSphere {
            gamma: coefficients.particle.gamma(),
            y: coefficients.particle.y(),
        });
    }
    if s < JOIN_SEPARATION {
        return jeffrey_onishi(s, SERIES_TERMS);
    }
    let own;
    let coefficients = if coefficients.orders.len() >= JOIN_ORDER {
        coefficients
    } else {
        own = coefficients
            .particle
            .coefficients(JOIN_ORDER)
            .map_err(SolveError::from)?;
        &own
    };
    Ok(multipole_resistance_extrapolated(coefficients, s, JOIN_ORDER)?.0)
}
