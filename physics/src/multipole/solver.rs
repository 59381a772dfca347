//! The N-body multipole solve, in unbounded fluid or a periodic cube
//! (docs/multipole-method.md §3, §6).
//!
//! With `Z` the single-particle friction operator (block diagonal) and `G` the Green operator,
//! the force multipoles answer the incident field by `m = Z^(1/2) M^-1 Z^(1/2) (c_rig - c_ext)`
//! with the symmetric positive definite `M = I + Z^(1/2) G Z^(1/2)` (unit diagonal). `M` is
//! assembled (lower triangle only) in the real basis, with the order-1 unknowns turned so that
//! every rigid motion is one unknown (`scaling::rigid_motion_basis`, an orthogonal change of
//! variables), and factored in place by Cholesky (`M = L L^T`), bordered by the strain fields:
//!
//! * rigid motions: ordered last, so the trailing `6N x 6N` block `L_R` of the factor gives the
//!   mobility directly, `mu ~ L_R L_R^T` (the friction `X^T M^-1 X` is its inverse);
//! * an imposed strain (5 unit strains `E_k = 2 Q_k`, `c_{2k2} = 1` on every particle): the
//!   Cholesky of `[[M, E], [E^T, D]]` leaves `L^-1 E` in its last rows, the force- and
//!   torque-free velocities follow from the mobility, then one backward solve per strain
//!   gives every particle's stresslet.
//!
//! Normalization of the outputs: the mobility `mu = zeta^-1` in units of `1/(6 pi eta0 b)`
//! (tt), `1/(8 pi eta0 b^3)` (rr) and `1/(6 pi eta0 b^2)` (tr, rt), ordered per particle
//! `(U_x, U_y, U_z, Omega_x, Omega_y, Omega_z)` against `(F_x, .., T_z)`: an isolated hard sphere
//! gives identity tt and rr blocks. Stresslets in units of `(20/3) pi eta0 b^3 |E|` (an isolated
//! hard sphere in strain `E` has `S = -E` in these units).
//!
//! Here the requests, the outputs and the solve's steps in order; `layout` numbers the
//! unknowns, `assembly` fills `M`, `system` factors it and makes the projections.

mod assembly;
mod layout;
mod system;
mod types;

use faer::Mat;
use tracing::info_span;

use super::basis::{STRESSLET_MIN_ORDER, block_size, mobility_unit, q_tensors};
pub use super::error::{MAX_MATRIX_GIB, MAX_ORDER, OVERLAP_TOLERANCE, SolveError};
use crate::single_particle::Coefficients;
pub use system::RESIDUAL_SAMPLE;
use system::System;
pub(crate) use types::inverse_spd;
pub use types::{Boundary, GrandResistance, SolveOptions};

/// Checks positions: finite, and no pair closer than contact (minus a rounding tolerance),
/// with the minimum image in a periodic cube (which must be at least 2 wide).
pub fn check_positions_in(positions: &[[f64; 3]], boundary: &Boundary) -> Result<(), SolveError> {
    let box_length = match *boundary {
        Boundary::Unbounded => None,
        Boundary::Periodic { box_length, .. } => {
            if !(box_length.is_finite() && box_length >= 2.0 - OVERLAP_TOLERANCE) {
                return Err(SolveError::BadBox(box_length));
            }
            Some(box_length)
        }
    };
    if positions.is_empty() {
        return Err(SolveError::Empty);
    }
    if let Some(i) = positions
        .iter()
        .position(|p| p.iter().any(|v| !v.is_finite()))
    {
        return Err(SolveError::NonFinitePosition(i));
    }
    for i in 0..positions.len() {
        for j in 0..i {
            let mut d = [0, 1, 2].map(|a| positions[i][a] - positions[j][a]);
            if let Some(lb) = box_length {
                d = d.map(|v| v - lb * (v / lb).round());
            }
            let dist = distance(d, [0.0; 3]);
            if dist < 2.0 - OVERLAP_TOLERANCE {
                return Err(SolveError::Overlap {
                    i: j,
                    j: i,
                    distance: dist,
                });
            }
        }
    }
    Ok(())
}

/// Checks positions in unbounded fluid: finite, no pair closer than contact.
pub fn check_positions(positions: &[[f64; 3]]) -> Result<(), SolveError> {
    check_positions_in(positions, &Boundary::Unbounded)
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Everything the solve of one configuration yields.
#[derive(Clone, Debug)]
pub struct Solution {
    pub n_particles: usize,
    pub order: usize,
    /// `6N x 6N` mobility, row-major, normalized as in the module docs.
    pub mobility: Vec<f64>,
    /// For each of the 5 unit strains `E_k` (`E_k = 2 Q_k`, real basis order m = -2..2), each
    /// particle's stresslet as a row-major 3x3 tensor in units of `(20/3) pi eta0 b^3`.
    pub stresslets: Vec<Vec<[f64; 9]>>,
    /// The unit strains themselves (row-major 3x3 velocity gradients).
    pub strains: Vec<[f64; 9]>,
    /// `nu = -(1/5N) sum_k S_total : E_k / ((20/3) pi E_k : E_k)`: 1 for one isolated hard
    /// sphere, `A_20 / (5/2)` for one core-shell particle; in a periodic cell
    /// `eta_inf / eta0 = 1 + (5/2) phi nu`.
    /// `None` at order 1, which has no stresslet.
    pub viscosity_per_particle: Option<f64>,
    /// Relative residual `|M x - b| / |b|` of the strain solves, over the rows of a sample of
    /// particles kept from before the factorization (at order 1, of a uniform translation).
    pub residual: f64,
    /// `(max L_ii / min L_ii)^2`: a cheap lower bound on the condition number of `M`.
    pub condition_estimate: f64,
    /// Timings in seconds: assembly of `M`, Cholesky, projections.
    pub seconds_assembly: f64,
    /// Part of the assembly: fetching the box's Ewald tables (periodic only): their build
    /// when this solve was the first of its box, order and tolerance in the process, next to
    /// nothing when they were shared.
    pub seconds_ewald_setup: f64,
    pub seconds_factor: f64,
    pub seconds_projection: f64,
    /// Pairs (image pairs included) that received the two-body correction (0 without one).
    pub corrected_pairs: usize,
    /// The friction `X^T M^-1 X`, when asked for ([`SolveOptions::keep_friction`]), in
    /// solver units (forces and torques on the fluid per unit velocity), uncorrected.
    pub friction: Option<Mat<f64>>,
    /// The grand resistance, when asked for ([`SolveOptions::keep_grand`]).
    pub grand: Option<GrandResistance>,
}

impl Solution {
    /// Mobility element `(row, col)` of the 6N x 6N matrix.
    pub fn mobility_at(&self, row: usize, col: usize) -> f64 {
        self.mobility[row * 6 * self.n_particles + col]
    }
}

/// Solves one configuration at multipole order `order`, in unbounded fluid or in a periodic
/// cube (all images, Hasimoto frame: velocities relative to the zero-volume-flux frame),
/// without pair corrections (for those, [`crate::two_body::corrected::solve_corrected`]).
/// `coefficients` must hold at least `order` orders of the particle's scattering coefficients.
pub fn solve(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
    options: SolveOptions,
) -> Result<Solution, SolveError> {
    in_pool(|| {
        solve_in_pool(
            positions,
            boundary,
            coefficients,
            order,
            options,
            Projections::All,
        )
    })
}

/// The plain solve as [`crate::two_body::corrected::solve_corrected`] builds on it, without what the
/// correction replaces: the friction is kept and the mobility left empty (the corrected
/// friction is inverted instead); with `keep_grand` (and stresslets at `order`) the grand
/// resistance is kept and the stresslets left to the caller too (zero, no viscosity; the
/// strain solves are still made, for the residual), otherwise solved as in [`solve`].
pub(crate) fn solve_for_correction(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
    keep_grand: bool,
) -> Result<Solution, SolveError> {
    let options = SolveOptions {
        keep_friction: true,
        keep_grand,
    };
    in_pool(|| {
        solve_in_pool(
            positions,
            boundary,
            coefficients,
            order,
            options,
            Projections::ForCorrection,
        )
    })
}

/// Runs `f` on a thread of the rayon pool, the caller sleeping meanwhile: a caller outside the
/// pool is one thread more than the cores, and after each parallel step the pool's threads
/// spin for a while, so the sequential steps (the projections) would share a core with them
/// (measured on 2 cores: the thin triangular solves of N = 27, L = 2 took 3 ms instead of
/// 0.2 ms in every other solve). Inside the pool this runs in place.
fn in_pool<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    let parent = tracing::Span::current();
    rayon::scope(|_| parent.in_scope(f))
}

/// What a solve projects from the factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Projections {
    /// The mobility and the strain problem: [`solve`].
    All,
    /// What the two-body correction does not replace: [`solve_for_correction`].
    ForCorrection,
}

/// The grand resistance of two particles, the second at `+s e_z` from the first, at `order`
/// (unbounded fluid), ordered `(U1, Omega1, U2, Omega2, E1, E2)` (22 x 22), by the dense
/// N-body solve: the reference that [`super::coaxial_pair`] (the fast route, used everywhere
/// else) is tested and benchmarked against.
pub fn dense_pair_grand_resistance(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<Mat<f64>, SolveError> {
    let sol = solve(
        &[[0.0; 3], [0.0, 0.0, s]],
        &Boundary::Unbounded,
        coefficients,
        order.max(STRESSLET_MIN_ORDER),
        SolveOptions {
            keep_grand: true,
            ..SolveOptions::default()
        },
    )?;
    let g = sol.grand.expect("requested");
    Ok(Mat::from_fn(22, 22, |i, j| match (i < 12, j < 12) {
        (true, true) => g.uu[(i, j)],
        (true, false) => g.ue[(i, j - 12)],
        (false, true) => g.ue[(j, i - 12)],
        (false, false) => g.ee[(i - 12, j - 12)],
    }))
}

/// Refuses what no solve can do: an order out of range, overlapping or misplaced particles, a
/// matrix beyond the memory limit, a bad Ewald tolerance.
fn check_request(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    order: usize,
) -> Result<(), SolveError> {
    if order == 0 || order > MAX_ORDER {
        return Err(SolveError::InvalidOrder {
            got: order,
            max: MAX_ORDER,
        });
    }
    check_positions_in(positions, boundary)?;
    let dimension = positions.len() * block_size(order);
    let gib = (dimension as f64).powi(2) * 8.0 / f64::powi(1024.0, 3);
    if gib > MAX_MATRIX_GIB {
        return Err(SolveError::TooLarge {
            dimension,
            gib,
            limit_gib: MAX_MATRIX_GIB,
        });
    }
    if let Boundary::Periodic { tolerance, .. } = *boundary
        && !(1e-16..=1e-2).contains(&tolerance)
    {
        return Err(SolveError::BadTolerance(tolerance));
    }
    Ok(())
}

fn solve_in_pool(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
    options: SolveOptions,
    projections: Projections,
) -> Result<Solution, SolveError> {
    let _span = info_span!("solve", n = positions.len(), order).entered();
    check_request(positions, boundary, order)?;
    let t0 = std::time::Instant::now();
    let mut system = System::assemble(positions, boundary, coefficients, order)?;
    let seconds_assembly = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    system.factor()?;
    let seconds_factor = t1.elapsed().as_secs_f64();
    let t2 = std::time::Instant::now();
    let rigid = system.rigid_projections(options)?;
    let for_correction = projections == Projections::ForCorrection;
    let strain = system.strain_response(&rigid, !(for_correction && rigid.grand.is_some()));
    let seconds_projection = t2.elapsed().as_secs_f64();
    let seconds_ewald_setup = system.seconds_ewald_setup;
    system.release();

    let mobility = if for_correction {
        Vec::new()
    } else {
        // Mirrored when it was formed.
        normalized_mobility(&rigid.mobility, true)?
    };
    if strain
        .viscosity_per_particle
        .is_some_and(|v| !v.is_finite())
        || !strain.residual.is_finite()
    {
        return Err(SolveError::NonFinite("stresslet"));
    }
    let strains = q_tensors().map(|q| q.map(|v| 2.0 * v));
    Ok(Solution {
        n_particles: positions.len(),
        order,
        mobility,
        stresslets: strain.stresslets,
        strains: strains.to_vec(),
        viscosity_per_particle: strain.viscosity_per_particle,
        residual: strain.residual,
        condition_estimate: rigid.condition_estimate,
        seconds_assembly,
        seconds_ewald_setup,
        seconds_factor,
        seconds_projection,
        corrected_pairs: 0,
        friction: if options.keep_friction {
            rigid.friction
        } else {
            None
        },
        grand: rigid.grand,
    })
}

/// The `6N x 6N` mobility `m` in solver units, normalized as in the module docs and stored
/// row-major. `mirrored`: `m` is exactly symmetric (mirrored when formed), so column c is row c
/// and is copied contiguously (about 0.3 ms faster at N = 64 than the strided copy, measured);
/// otherwise each column is scattered into its row-major place.
pub(crate) fn normalized_mobility(m: &Mat<f64>, mirrored: bool) -> Result<Vec<f64>, SolveError> {
    let nr = m.nrows();
    let unit: [Vec<f64>; 2] = [0, 3].map(|c| (0..nr).map(|r| mobility_unit(r, c)).collect());
    let mut out = vec![0.0; nr * nr];
    if mirrored {
        for (c, row) in out.chunks_exact_mut(nr).enumerate() {
            let unit = &unit[usize::from(c % 6 >= 3)];
            for ((v, x), u) in row.iter_mut().zip(m.col_as_slice(c)).zip(unit) {
                *v = x * u;
            }
        }
    } else {
        for c in 0..nr {
            let unit = &unit[usize::from(c % 6 >= 3)];
            for (r, (x, u)) in m.col_as_slice(c).iter().zip(unit).enumerate() {
                out[r * nr + c] = x * u;
            }
        }
    }
    if out.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::NonFinite("mobility"));
    }
    Ok(out)
}
