//! Two spheres on the z axis: the ten mobility functions, their extrapolation in the
//! multipole order, and the two-body virial integrals built from them.
//!
//! Functions are in the Jeffrey–Onishi normalization (docs/reference-data.md §1.1) with `a = b`:
//! `a11 = x11a dd + y11a (I - dd)` in units of `1/(6 pi eta0 b)`, `b` in `1/(4 pi eta0 b^2)`,
//! `c` in `1/(8 pi eta0 b^3)`; `s = r/b`. The sign of `y^b` is fixed by the far field
//! `y12b = -1/(2 s^2)` (a force `F x` on sphere 1 turns sphere 2, at `+s z`, about `-y`).

use super::coaxial_pair::CoaxialPair;
use super::error::SolveError;
use crate::aitken::extrapolate;
use crate::single_particle::Coefficients;

/// Where the pair solvers' Aitken extrapolation was first defined; kept at this path for its
/// callers.
pub use crate::aitken::aitken;

/// The ten pair mobility functions at one separation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairFunctions {
    pub x11a: f64,
    pub y11a: f64,
    pub y11b: f64,
    pub x11c: f64,
    pub y11c: f64,
    pub x12a: f64,
    pub y12a: f64,
    pub y12b: f64,
    pub x12c: f64,
    pub y12c: f64,
}

/// Names in the order of [`PairFunctions::to_array`].
pub const NAMES: [&str; 10] = [
    "x11a", "y11a", "y11b", "x11c", "y11c", "x12a", "y12a", "y12b", "x12c", "y12c",
];

impl PairFunctions {
    pub fn to_array(&self) -> [f64; 10] {
        [
            self.x11a, self.y11a, self.y11b, self.x11c, self.y11c, self.x12a, self.y12a, self.y12b,
            self.x12c, self.y12c,
        ]
    }
    pub fn from_array(a: [f64; 10]) -> Self {
        PairFunctions {
            x11a: a[0],
            y11a: a[1],
            y11b: a[2],
            x11c: a[3],
            y11c: a[4],
            x12a: a[5],
            y12a: a[6],
            y12b: a[7],
            x12c: a[8],
            y12c: a[9],
        }
    }
}

/// The pair functions at centre distance `s` (units of b) and multipole order `order`.
pub fn pair_functions(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<PairFunctions, SolveError> {
    functions_of(&CoaxialPair::solve(coefficients, s, order)?, order)
}

/// The pair functions of an already solved coaxial pair at `order`.
fn functions_of(pair: &CoaxialPair, order: usize) -> Result<PairFunctions, SolveError> {
    let mobility = pair.mobility(order)?;
    let m = |r: usize, c: usize| mobility[r][c];
    // Component k of particle p sits at 6p + k: 0..2 translation x, y, z; 3..5 rotation.
    Ok(PairFunctions {
        x11a: m(2, 2),
        y11a: m(0, 0),
        y11b: -(2.0 / 3.0) * m(4, 0),
        x11c: m(5, 5),
        y11c: m(3, 3),
        x12a: m(2, 8),
        y12a: m(0, 6),
        y12b: (2.0 / 3.0) * m(10, 0),
        x12c: m(5, 11),
        y12c: m(3, 9),
    })
}

/// The pair functions extrapolated in the order from `order - 2, order - 1, order` (Aitken,
/// element by element), and the largest relative extrapolation step as an error estimate
/// ([`crate::aitken::extrapolate`]).
pub fn pair_functions_extrapolated(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<(PairFunctions, f64), SolveError> {
    let lo = order.saturating_sub(2).max(1);
    let pair = CoaxialPair::solve(coefficients, s, order)?;
    let f0 = functions_of(&pair, lo)?.to_array();
    let f1 = functions_of(&pair, lo + 1)?.to_array();
    let f2 = functions_of(&pair, order)?.to_array();
    let (out, step) = extrapolate(&f0, &f1, &f2);
    Ok((PairFunctions::from_array(out), step))
}

/// First-order (two-body) virial coefficients of the short-time transport properties:
/// `Dt/D0t = 1 + lambda_t phi`, `Dr/D0r = 1 + lambda_r phi`, `K = 1 + lambda_k phi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Virial {
    pub lambda_t: f64,
    pub lambda_r: f64,
    pub lambda_k: f64,
}

/// Gauss–Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// The virial integrals over the pair distribution `g = 1` for `s > 2`, with every mobility
/// normalized by the isolated particle's (so core-shell particles give their own coefficients):
///
/// * `lambda_t = int_2^inf (x11a + 2 y11a - 3) s^2 ds`, `lambda_r` likewise with `c`;
/// * `lambda_k = A12 - 6 A10 + int_2^inf [x11a + 2 y11a - 3 + x12a + 2 y12a - 3 A10/s] s^2 ds`,
///   `A1x` the normalized single-particle coefficients: the excluded-volume Oseen term
///   `-6 A10` and the backflow `A12` of the zero-volume-flux frame (carried by each particle's
///   potential dipole). For hard spheres this is Batchelor's `-5 + int`, for the annulus
///   `-6 gamma + gamma^3 + ...` (docs/reference-data.md §6).
///
/// Integrated in `u = 1/s` over (0, 1/2] (the integrands tend to constants as `u -> 0`) by
/// Gauss–Legendre on panels graded towards contact; each point from the pair solve at `order`
/// extrapolated by [`pair_functions_extrapolated`].
pub fn virial(
    coefficients: &Coefficients,
    order: usize,
    points_per_panel: usize,
) -> Result<Virial, SolveError> {
    let a10 = coefficients.a10_normalized();
    let a11 = coefficients.orders[0].normalized().a_l1;
    let a12 = coefficients.orders[0].normalized().a_l2;
    let panels = [
        (0.0, 0.25),
        (0.25, 0.4),
        (0.4, 0.46),
        (0.46, 0.49),
        (0.49, 0.499),
        (0.499, 0.5),
    ];
    let nodes = gauss_legendre(points_per_panel);
    let (mut it, mut ir, mut ik) = (0.0, 0.0, 0.0);
    for (ua, ub) in panels {
        for &(x, w) in &nodes {
            let u = 0.5 * (ua + ub) + 0.5 * (ub - ua) * x;
            let wu = 0.5 * (ub - ua) * w;
            let s = 1.0 / u;
            let (f, _) = pair_functions_extrapolated(coefficients, s, order)?;
            // Normalize by the isolated particle: tt by 1/A10, rr by 1/A11.
            let t_self = (f.x11a + 2.0 * f.y11a) * a10 - 3.0;
            let r_self = (f.x11c + 2.0 * f.y11c) * a11 - 3.0;
            let t_pair = (f.x12a + 2.0 * f.y12a) * a10 - 3.0 * a10 / s;
            let jac = s.powi(4); // s^2 ds = s^4 du (in magnitude)
            it += wu * jac * t_self;
            ir += wu * jac * r_self;
            ik += wu * jac * (t_self + t_pair);
        }
    }
    Ok(Virial {
        lambda_t: it,
        lambda_r: ir,
        lambda_k: a12 - 6.0 * a10 + ik,
    })
}
