//! The two-body (lubrication) correction of the many-body friction, docs/two-body.md §1:
//! `zeta ~ zeta_L^(N) + sum_{pairs, s < r_c(L)} [zeta_exact^(2)(r_ij) - zeta_L^(2)(r_ij)]`.
//!
//! A finite multipole order `L` misses the near-field part of the friction of close pairs
//! (for hard spheres it diverges like `1/xi` at contact, a finite `L` stays finite; for
//! core-shell particles it is finite but converges slowly in `L`). The difference between the
//! exact pair friction and the same pair at order `L` is short-ranged, so adding it pair by
//! pair repairs the near field without double counting the far field.
//!
//! What is tabulated, once per particle model and order (a [`PairCorrection`]):
//!
//! * "exact" pair functions: the multipole pair solve at order [`EXACT_ORDER`],
//!   Aitken-extrapolated over the last three orders (for core-shell particles the shell removes
//!   the singularity, not the slow convergence: docs/two-body.md §4); for hard spheres below
//!   s = 2.5 Jeffrey–Onishi's near-field series instead;
//! * minus the pair at order `L`, [`lubrication::multipole_resistance`];
//! * for hard spheres also minus the near-contact forms [`lubrication::near_contact`]
//!   (`1/xi`, `ln xi`, `xi ln xi`), which are added back analytically at every separation, so
//!   that what is interpolated is smooth and bounded at contact.
//!
//! The stresslet part (order >= 2): the 22 x 22 grand resistance of the pair (rigid motions
//! and strains of both particles, [`crate::multipole::coaxial_pair::pair_grand_resistance`]) at
//! order [`EXACT_ORDER`] minus the same at order L, tabulated in the pair's z frame and turned
//! to each pair's axis by [`frame_rotation`]; [`add_to_grand`] adds it to the many-body grand
//! resistance, from which [`solve_corrected`] takes the strain problem. It is used as it is
//! (not extrapolated): the strain response is a Schur complement that cancels the large
//! near-contact squeezing terms between the blocks, which must therefore be smooth in s and
//! mutually consistent. For hard spheres this leaves the near-contact stresslet at order
//! [`EXACT_ORDER`] (the JO functions of the G, H, M families are not implemented).
//!
//! The remainder is interpolated (cubic Lagrange) on a grid uniform in `ln xi + xi/0.5`
//! (`xi = s - 2`) from gap [`MIN_GAP`] to the largest cutoff: the near field varies on the
//! scale of the gap (for core-shell particles down to `1/kappa`), the far part on the scale
//! of `s`. Below [`MIN_GAP`] the remainder is continued linearly in
//! `xi` from the first two points (it is smooth in `xi` at contact).
//!
//! [`solve_corrected`] is the corrected solve: the multipole solver's plain solve up to the
//! friction and the grand resistance (`solver::solve_for_correction`, which skips the plain
//! mobility and strain problem that the corrected ones replace), these pair terms added, the
//! mobility and the strain problem finished here. The solver knows nothing of the correction.
//!
//! Cutoffs `r_c(L)`: HYDROLIB's 4.0, 3.8, 3.0, 2.6 (centre distances in units of b) for
//! L = 1..4, and 2.6 above; beyond them the correction is below [`CUTOFF_SIZE`] of the
//! contact-scale functions (measured by the test `correction_is_small_at_the_cutoff`).

use std::f64::consts::PI;

use rayon::prelude::*;

use faer::Mat;

use crate::aitken::extrapolate;
use crate::lubrication::{self, LubricationError, ResistanceFunctions};
use crate::multipole::basis::{STRESSLET_MIN_ORDER, has_stresslets, q_tensors};
use crate::multipole::coaxial_pair::{CoaxialPair, GRAND};
use crate::multipole::error::{OVERLAP_TOLERANCE, SolveError};
use crate::single_particle::{Coefficients, Method};

pub mod corrected;
pub mod pairs;

/// Order of the "exact" core-shell pair solve (Aitken over `EXACT_ORDER - 2..=EXACT_ORDER`)
/// and of the pair grand resistance. 40 rather than 20: near contact at large y the Aitken
/// limit over 18..=20 is off the limit (Aitken over 58..=60) by up to 1.5e-3 (gamma 0, y 100)
/// and 1e-3 (gamma 0.9, y 100), over 38..=40 by at most 7e-7; the pair viscosity at order 20
/// by 1.2e-4, at order 40 by 2.4e-7 (test `exact_order_convergence_near_contact`, ignored:
/// a measurement). With the coaxial solver order 40 costs about what order 20 did.
pub const EXACT_ORDER: usize = 40;
/// Smallest tabulated gap `xi = s - 2`.
pub const MIN_GAP: f64 = 1e-5;
/// Grid points of the table (`MIN_GAP` to the cutoff of order 1).
pub const GRID_POINTS: usize = 96;
/// Size of the correction at the cutoff relative to its contact value, that the test checks.
pub const CUTOFF_SIZE: f64 = 2e-2;

/// The centre-distance cutoff `r_c(L)` below which a pair is corrected.
pub fn cutoff(order: usize) -> f64 {
    match order {
        0 | 1 => 4.0,
        2 => 3.8,
        3 => 3.0,
        _ => 2.6,
    }
}

/// The tabulated two-body correction for one particle model at one multipole order.
#[derive(Clone, Debug)]
pub struct PairCorrection {
    order: usize,
    cutoff: f64,
    hard_sphere: bool,
    /// The grid variable ([`grid_variable`]) of the grid points, uniformly spaced.
    log_gap: Vec<f64>,
    /// The remainder (exact - order L - near-contact forms for hard spheres) at each point.
    remainder: Vec<[f64; 10]>,
    /// The stresslet correction: exact-order grand resistance minus order L (22 x 22 row-major,
    /// z frame) at each point; `None` at order 1 (no strain unknowns).
    grand_remainder: Option<Vec<Vec<f64>>>,
    /// Largest relative Aitken step of the "exact" core-shell functions over the grid (0 for
    /// hard spheres, whose exact functions come from the near-field theory near contact).
    pub exact_extrapolation_step: f64,
}

/// The "exact" pair functions on a grid, for every order at once: computing them is the
/// expensive part (a pair solve at order [`EXACT_ORDER`] per point), so one table serves all
/// orders.
#[derive(Clone, Debug)]
pub struct ExactPairTable {
    hard_sphere: bool,
    log_gap: Vec<f64>,
    exact: Vec<[f64; 10]>,
    /// The order-[`EXACT_ORDER`] pair grand resistance (22 x 22, row-major) at each point.
    grand: Vec<Vec<f64>>,
    step: f64,
}

/// Version of what an [`ExactPairTable`] holds and how (grid, orders, the meaning of the
/// values): a stored table of another version must be rebuilt, never read. Raise it with any
/// change of [`EXACT_ORDER`], [`GRID_POINTS`], [`MIN_GAP`], [`GAP_SCALE`], the cutoffs or
/// the exact functions.
pub const TABLE_FORMAT: u32 = 1;

/// Gap at which the grid variable turns from logarithmic to linear.
pub const GAP_SCALE: f64 = 0.5;

/// The grid variable `t = ln xi + xi / GAP_SCALE`: logarithmic near contact, where the near
/// field varies on the scale of the gap itself, linear far from it, where a log grid would be
/// too coarse (at s = 3.5 a pure log grid of 96 points is 0.2 apart in s).
fn grid_variable(xi: f64) -> f64 {
    xi.ln() + xi / GAP_SCALE
}

/// The gap of a grid variable value (Newton on `u = ln xi`; `t(u)` is increasing and convex).
fn gap_of(t: f64) -> f64 {
    let mut u = t.min((GAP_SCALE * t.max(1e-300)).ln().max(t - 50.0)).min(t);
    for _ in 0..100 {
        let e = u.exp() / GAP_SCALE;
        let step = (u + e - t) / (1.0 + e);
        u -= step;
        if step.abs() < 1e-15 * u.abs().max(1.0) {
            break;
        }
    }
    u.exp()
}

/// The centre distances of the table's grid points.
pub fn grid_separations() -> Vec<f64> {
    grid().into_iter().map(|t| 2.0 + gap_of(t)).collect()
}

fn grid() -> Vec<f64> {
    let (lo, hi) = (grid_variable(MIN_GAP), grid_variable(cutoff(1) - 2.0));
    (0..GRID_POINTS)
        .map(|i| lo + (hi - lo) * i as f64 / (GRID_POINTS - 1) as f64)
        .collect()
}

/// A pair solver for the tables: the 22 x 22 pair grand resistances (particle 2 at `+s e_z`,
/// orders >= 2) at each of `orders`. [`coaxial_grand`] is the one in use; the dense N-body
/// solve can be passed instead to check or time the coaxial one against it.
pub type PairGrandFn =
    dyn Fn(&Coefficients, f64, &[usize]) -> Result<Vec<Mat<f64>>, SolveError> + Sync;

/// [`PairGrandFn`] by the coaxial pair solver: one factorization for all the orders.
pub fn coaxial_grand(
    coefficients: &Coefficients,
    s: f64,
    orders: &[usize],
) -> Result<Vec<Mat<f64>>, SolveError> {
    let top = orders
        .iter()
        .copied()
        .max()
        .unwrap_or(STRESSLET_MIN_ORDER)
        .max(STRESSLET_MIN_ORDER);
    let pair = CoaxialPair::solve(coefficients, s, top)?;
    orders.iter().map(|&o| pair.grand_resistance(o)).collect()
}

impl ExactPairTable {
    /// Tabulates the exact pair functions of `coefficients`' particle (its coefficients are
    /// re-evaluated to order [`EXACT_ORDER`] where needed), and the pair grand resistance at
    /// order [`EXACT_ORDER`] for the stresslet correction: one coaxial pair solve per grid
    /// point (all orders from one factorization), 0.4–0.6 s on 2 cores.
    pub fn new(coefficients: &Coefficients) -> Result<Self, LubricationError> {
        Self::with_solver(coefficients, &coaxial_grand)
    }

    /// [`ExactPairTable::new`] with the pair grand resistances from `pair_solver`.
    pub fn with_solver(
        coefficients: &Coefficients,
        pair_solver: &PairGrandFn,
    ) -> Result<Self, LubricationError> {
        let _span = tracing::info_span!(
            "two_body_table",
            gamma = coefficients.particle.gamma(),
            y = coefficients.particle.y()
        )
        .entered();
        let hard_sphere = coefficients.method == Method::HardSphereLimit;
        let own;
        let coefficients = if coefficients.orders.len() >= EXACT_ORDER {
            coefficients
        } else {
            own = coefficients
                .particle
                .coefficients(EXACT_ORDER)
                .map_err(SolveError::from)?;
            &own
        };
        let log_gap = grid();
        let series = if hard_sphere {
            Some(lubrication::near_field::series_coefficients(
                lubrication::joined::SERIES_TERMS,
            )?)
        } else {
            None
        };
        type Row = ([f64; 10], Vec<f64>, f64);
        let rows: Vec<Result<Row, LubricationError>> = log_gap
            .par_iter()
            .map(|&t| {
                let s = 2.0 + gap_of(t);
                let g = pair_solver(
                    coefficients,
                    s,
                    &[EXACT_ORDER - 2, EXACT_ORDER - 1, EXACT_ORDER],
                )?;
                // The ten functions: Aitken over the three orders, function by function (as
                // `multipole_resistance_extrapolated`); hard spheres near contact from the
                // exact near-field theory (the series cannot reach the 1/xi divergence).
                let f: Vec<[f64; 10]> = g
                    .iter()
                    .map(|m| {
                        lubrication::functions_from_friction(&Mat::<f64>::from_fn(
                            12,
                            12,
                            |i, j| m[(i, j)],
                        ))
                        .to_array()
                    })
                    .collect();
                let (extrapolated, step) = extrapolate(&f[0], &f[1], &f[2]);
                let functions = match &series {
                    Some(c) if s < lubrication::joined::JOIN_SEPARATION => {
                        lubrication::near_field::jeffrey_onishi_with(c, s)?.to_array()
                    }
                    _ => extrapolated,
                };
                // The grand resistance for the stresslet correction: the exact-order pair as it
                // is. An elementwise extrapolation would switch on and off between grid
                // points (Aitken's guard), and the strain problem's Schur complement, which
                // cancels the large near-contact squeezing terms between its blocks, needs the
                // blocks smooth and mutually consistent.
                let grand: Vec<f64> = (0..GRAND * GRAND)
                    .map(|k| g[2][(k / GRAND, k % GRAND)])
                    .collect();
                let step = if hard_sphere { 0.0 } else { step };
                Ok((functions, grand, step))
            })
            .collect();
        let mut exact = Vec::with_capacity(rows.len());
        let mut grand = Vec::with_capacity(rows.len());
        let mut step = 0.0f64;
        for r in rows {
            let (f, g, st) = r?;
            exact.push(f);
            grand.push(g);
            step = step.max(st);
        }
        Ok(ExactPairTable {
            hard_sphere,
            log_gap,
            exact,
            grand,
            step,
        })
    }

    /// The tabulated values, for a store outside this crate: the exact functions and the
    /// order-[`EXACT_ORDER`] grand resistance (row-major 22 x 22) at each of the
    /// [`GRID_POINTS`] points of [`grid_separations`], and the largest relative Aitken step.
    pub fn values(&self) -> (&[[f64; 10]], &[Vec<f64>], f64) {
        (&self.exact, &self.grand, self.step)
    }

    /// A table from values returned by [`ExactPairTable::values`] (the grid is this build's,
    /// so values must come from a build with the same [`TABLE_FORMAT`]): refused unless every
    /// length is right and every value finite.
    pub fn from_values(
        hard_sphere: bool,
        exact: Vec<[f64; 10]>,
        grand: Vec<Vec<f64>>,
        step: f64,
    ) -> Result<Self, LubricationError> {
        let bad = |what: &str| Err(LubricationError::InvalidTable(what.to_string()));
        if exact.len() != GRID_POINTS || grand.len() != GRID_POINTS {
            return bad("wrong number of grid points");
        }
        if grand.iter().any(|g| g.len() != GRAND * GRAND) {
            return bad("a grand resistance of the wrong size");
        }
        if !step.is_finite()
            || exact
                .iter()
                .flatten()
                .chain(grand.iter().flatten())
                .any(|v| !v.is_finite())
        {
            return bad("a non-finite value");
        }
        Ok(ExactPairTable {
            hard_sphere,
            log_gap: grid(),
            exact,
            grand,
            step,
        })
    }

    /// The correction at multipole order `order` (cheap: order-`L` pair solves on the grid).
    pub fn at_order(
        &self,
        coefficients: &Coefficients,
        order: usize,
    ) -> Result<PairCorrection, LubricationError> {
        self.at_order_with(coefficients, order, &coaxial_grand)
    }

    /// [`ExactPairTable::at_order`] with the order-`L` pairs from `pair_solver` (order >= 2).
    pub fn at_order_with(
        &self,
        coefficients: &Coefficients,
        order: usize,
        pair_solver: &PairGrandFn,
    ) -> Result<PairCorrection, LubricationError> {
        let _span = tracing::info_span!("two_body_order", order).entered();
        let rc = cutoff(order);
        type Row = ([f64; 10], Option<Vec<f64>>);
        let rows: Vec<Result<Row, LubricationError>> = self
            .log_gap
            .par_iter()
            .zip(self.exact.par_iter())
            .zip(self.grand.par_iter())
            .map(|((&t, exact), grand)| {
                let s = 2.0 + gap_of(t);
                let (approx, grand_remainder) = if has_stresslets(order) {
                    let g = pair_solver(coefficients, s, &[order])?.remove(0);
                    let uu = Mat::<f64>::from_fn(12, 12, |i, j| g[(i, j)]);
                    let rem: Vec<f64> = (0..GRAND * GRAND)
                        .map(|k| grand[k] - g[(k / GRAND, k % GRAND)])
                        .collect();
                    (
                        lubrication::functions_from_friction(&uu).to_array(),
                        Some(rem),
                    )
                } else {
                    (
                        lubrication::multipole_resistance(coefficients, s, order)?.to_array(),
                        None,
                    )
                };
                let singular = if self.hard_sphere {
                    lubrication::near_contact(s)?.to_array()
                } else {
                    [0.0; 10]
                };
                Ok((
                    std::array::from_fn(|k| exact[k] - approx[k] - singular[k]),
                    grand_remainder,
                ))
            })
            .collect();
        let mut remainder = Vec::with_capacity(rows.len());
        let mut grand_remainder = Vec::with_capacity(rows.len());
        for r in rows {
            let (f, g) = r?;
            remainder.push(f);
            if let Some(g) = g {
                grand_remainder.push(g);
            }
        }
        let grand_remainder = (grand_remainder.len() == remainder.len()).then_some(grand_remainder);
        Ok(PairCorrection {
            order,
            cutoff: rc,
            hard_sphere: self.hard_sphere,
            log_gap: self.log_gap.clone(),
            remainder,
            grand_remainder,
            exact_extrapolation_step: self.step,
        })
    }
}

/// The 22 x 22 rotation taking the z-frame pair quantities to the frame where the pair axis
/// is `d` (unit): `R` on each of the four Cartesian 3-vectors (U, Omega of both particles;
/// proper rotation, so the pseudovectors turn alike) and the real l = 2 representation
/// `D_{k'k} = <Q_k', R Q_k R^T> / <Q_k', Q_k'>` on each particle's five strain slots.
pub fn frame_rotation(d: [f64; 3]) -> Mat<f64> {
    let a = if d[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let ad = a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
    let mut u = [a[0] - ad * d[0], a[1] - ad * d[1], a[2] - ad * d[2]];
    let nu = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    u = u.map(|v| v / nu);
    let v = [
        d[1] * u[2] - d[2] * u[1],
        d[2] * u[0] - d[0] * u[2],
        d[0] * u[1] - d[1] * u[0],
    ];
    // Columns u, v, d: R e_x = u, R e_y = v, R e_z = d.
    let r = [[u[0], v[0], d[0]], [u[1], v[1], d[1]], [u[2], v[2], d[2]]];
    let q = q_tensors();
    let rotate = |m: &[f64; 9]| -> [f64; 9] {
        let mut out = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                let mut acc = 0.0;
                for k in 0..3 {
                    for l in 0..3 {
                        acc += r[i][k] * m[3 * k + l] * r[j][l];
                    }
                }
                out[3 * i + j] = acc;
            }
        }
        out
    };
    let dot = |a: &[f64; 9], b: &[f64; 9]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut dmat = [[0.0; 5]; 5];
    for k in 0..5 {
        let rq = rotate(&q[k]);
        for kp in 0..5 {
            dmat[kp][k] = dot(&q[kp], &rq) / dot(&q[kp], &q[kp]);
        }
    }
    let mut t = Mat::<f64>::zeros(GRAND, GRAND);
    for b in 0..4 {
        for i in 0..3 {
            for j in 0..3 {
                t[(3 * b + i, 3 * b + j)] = r[i][j];
            }
        }
    }
    for p in 0..2 {
        for i in 0..5 {
            for j in 0..5 {
                t[(12 + 5 * p + i, 12 + 5 * p + j)] = dmat[i][j];
            }
        }
    }
    t
}

impl PairCorrection {
    /// Tabulates the correction of `coefficients`' particle at order `order` (builds its own
    /// [`ExactPairTable`]; build that once and call [`ExactPairTable::at_order`] for several).
    pub fn new(coefficients: &Coefficients, order: usize) -> Result<Self, LubricationError> {
        ExactPairTable::new(coefficients)?.at_order(coefficients, order)
    }

    pub fn order(&self) -> usize {
        self.order
    }

    /// Pairs at centre distance below this are corrected.
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// The ten correction functions (exact minus order L, normalized as
    /// [`ResistanceFunctions`]) at centre distance `s`; `None` at or beyond the cutoff.
    /// `s <= 2` (touching or overlapping hard spheres) is an error.
    pub fn functions(&self, s: f64) -> Result<Option<ResistanceFunctions>, LubricationError> {
        // Core-shell particles may touch (the friction stays finite; the remainder is held
        // below MIN_GAP anyway); touching hard spheres have an infinite friction.
        let touching = s > 2.0 - OVERLAP_TOLERANCE && s <= 2.0;
        if !s.is_finite() || (s <= 2.0 && (self.hard_sphere || !touching)) {
            return Err(LubricationError::InvalidSeparation(s));
        }
        if s >= self.cutoff {
            return Ok(None);
        }
        let (i, w) = self.stencil(s - 2.0);
        let mut out: [f64; 10] = std::array::from_fn(|k| {
            w.iter()
                .enumerate()
                .map(|(q, wq)| wq * self.remainder[i + q][k])
                .sum()
        });
        if self.hard_sphere {
            let nc = lubrication::near_contact(s)?.to_array();
            for k in 0..10 {
                out[k] += nc[k];
            }
        }
        Ok(Some(ResistanceFunctions::from_array(out)))
    }

    /// Interpolation stencil at gap `xi`: first grid index and weights. Four-point Lagrange in
    /// the grid variable; below [`MIN_GAP`] linear in `xi` from the first two points (the
    /// remainder is smooth in `xi` at contact; hard spheres: its leading terms are O(xi)).
    fn stencil(&self, xi: f64) -> (usize, Vec<f64>) {
        if xi < MIN_GAP {
            let (x0, x1) = (gap_of(self.log_gap[0]), gap_of(self.log_gap[1]));
            let w = (xi.max(0.0) - x0) / (x1 - x0);
            return (0, vec![1.0 - w, w]);
        }
        let t = grid_variable(xi);
        let h = self.log_gap[1] - self.log_gap[0];
        let n = self.log_gap.len();
        // Four-point stencil around t, shifted inward at the ends.
        let i = (((t - self.log_gap[0]) / h).floor() as usize).clamp(1, n - 3) - 1;
        let u = (t - self.log_gap[i]) / h; // in [0, 3]
        (
            i,
            vec![
                -(u - 1.0) * (u - 2.0) * (u - 3.0) / 6.0,
                u * (u - 2.0) * (u - 3.0) / 2.0,
                -u * (u - 1.0) * (u - 3.0) / 2.0,
                u * (u - 1.0) * (u - 2.0) / 6.0,
            ],
        )
    }

    /// Whether this correction also carries the stresslet (grand resistance) part.
    pub fn has_stresslet(&self) -> bool {
        self.grand_remainder.is_some()
    }

    /// The 22 x 22 correction of the pair grand resistance (solver units, ordered `(U1,
    /// Omega1, U2, Omega2, E1, E2)`) for particle 2 at `d` from particle 1, rotated from the
    /// tabulated z frame; `None` beyond the cutoff or without a stresslet table.
    pub fn grand_matrix(&self, d: [f64; 3]) -> Result<Option<Mat<f64>>, LubricationError> {
        let Some(table) = &self.grand_remainder else {
            return Ok(None);
        };
        let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !s.is_finite() || s < 2.0 - OVERLAP_TOLERANCE {
            return Err(LubricationError::InvalidSeparation(s));
        }
        if s >= self.cutoff {
            return Ok(None);
        }
        let (i, w) = self.stencil(s - 2.0);
        let z = Mat::<f64>::from_fn(GRAND, GRAND, |r, c| {
            w.iter()
                .enumerate()
                .map(|(q, wq)| wq * table[i + q][r * GRAND + c])
                .sum()
        });
        let t = frame_rotation(d.map(|v| v / s));
        Ok(Some(&t * &z * t.transpose()))
    }

    /// The 12x12 correction of the pair friction (physical units, the layout of
    /// [`ResistanceFunctions::friction_matrix`]) for particle 2 at `d` from particle 1;
    /// `None` at or beyond the cutoff.
    pub fn pair_matrix(&self, d: [f64; 3]) -> Result<Option<[[f64; 12]; 12]>, LubricationError> {
        let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        Ok(match self.functions(s)? {
            None => None,
            Some(f) => f.friction_matrix(d),
        })
    }
}

/// The friction scale of the ten functions (`6 pi`, `4 pi`, `8 pi` for A, B, C), for tests and
/// reports that want physical units.
pub const SCALES: [f64; 10] = [
    6.0 * PI,
    6.0 * PI,
    4.0 * PI,
    8.0 * PI,
    8.0 * PI,
    6.0 * PI,
    6.0 * PI,
    4.0 * PI,
    8.0 * PI,
    8.0 * PI,
];
