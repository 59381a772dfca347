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

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, MatMut, MatRef, Par};
use rayon::prelude::*;
use std::sync::Arc;
use tracing::info_span;

use super::basis::{
    CARTESIAN_SLOTS, STRESSLET_MIN_ORDER, block_size, has_stresslets, index, mobility_unit,
    order_size, q_tensors,
};
use super::displacement::green_real;
pub use super::error::{MAX_MATRIX_GIB, MAX_ORDER, OVERLAP_TOLERANCE, SolveError};
use super::matrix_pool;
use super::periodic_setup::{PairScratch, PeriodicSetup, Phases, SparsePlan, shared_setup};
use super::scaling::{SqrtBlock, apply_sqrt, rigid_motion_basis, sqrt_blocks};
use crate::single_particle::Coefficients;

/// Where the particles live: unbounded fluid, or a periodic cube (Hasimoto frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Boundary {
    Unbounded,
    /// Cube edge in units of b, and the relative tolerance of the Ewald sums.
    Periodic {
        box_length: f64,
        tolerance: f64,
    },
}

/// Where the blocks of `Z^(1/2) G Z^(1/2)` come from.
enum Green {
    /// Free space: pair by pair, by rotation to the pair axis.
    Unbounded,
    /// The periodic cube: the shared box tables, the Clebsch–Gordan plan scaled by this
    /// particle's `Z^(1/2)`, and this configuration's wave phases.
    Periodic {
        setup: Arc<PeriodicSetup>,
        plan: SparsePlan,
        phases: Phases,
    },
}

/// Pairs per batch of the periodic assembly: enough for the reciprocal matrix products to run
/// at speed, few enough for a batch's buffers to stay in cache and for the threads to share
/// the work at small N.
const PAIR_BATCH: usize = 32;

/// The scaled Green operator `Z^(1/2) G Z^(1/2)` between and on particles.
struct Operator<'a> {
    sqrt: &'a [SqrtBlock],
    order: usize,
    green: Green,
}

impl Operator<'_> {
    /// Block `(i, j)` for particles `i != j` at `r = R_i - R_j` in free space, column-major
    /// `nb x nb`.
    fn free_pair_block(&self, r: [f64; 3]) -> Vec<f64> {
        scale_block(green_real(r, self.order), self.sqrt, self.order)
    }
    /// `Z^(1/2) G(ii) Z^(1/2)` (zero in unbounded fluid), column-major.
    fn self_block(&self) -> Option<Vec<f64>> {
        match &self.green {
            Green::Unbounded => None,
            Green::Periodic { setup, plan, .. } => {
                let nb = block_size(self.order);
                let mut out = vec![0.0; nb * nb];
                plan.apply(setup.self_kernels(), &mut out);
                Some(out)
            }
        }
    }
    /// `R_i - R_j`, reduced to the minimum image in a periodic cube (the periodic operator
    /// is periodic in R; the reduction keeps the real-space image sum centred).
    fn separation(&self, a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        match &self.green {
            Green::Unbounded => d,
            Green::Periodic { setup, .. } => {
                d.map(|v| v - setup.box_length * (v / setup.box_length).round())
            }
        }
    }
}

/// `Z^(1/2) G Z^(1/2)` from a row-major real `G`, as a column-major `nb x nb` block.
fn scale_block(g: Vec<f64>, s: &[SqrtBlock], order: usize) -> Vec<f64> {
    let nb = block_size(order);
    // Left scaling acts on each column, right scaling on each row: do it on the row-major
    // data (columns are strided), then transpose into column-major.
    let mut a = g;
    for row in 0..nb {
        apply_sqrt(&mut a[row * nb..(row + 1) * nb], s, order); // right: G Z^(1/2)
    }
    let mut t = vec![0.0; nb * nb]; // column-major of a: t[c*nb + r] = a[r*nb + c]
    for r_ in 0..nb {
        for c in 0..nb {
            t[c * nb + r_] = a[r_ * nb + c];
        }
    }
    for col in 0..nb {
        apply_sqrt(&mut t[col * nb..(col + 1) * nb], s, order); // left: Z^(1/2) (.)
    }
    t
}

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
    /// particles kept from before the factorization.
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

/// Global ordering of the unknowns: orders descending (`l = L` first, `l = 1` last), then
/// particle, then `(m, rho)`; except that order 1, in the turned basis of
/// `rigid_motion_basis`, holds first the 3N complement unknowns (`rho = 0`, particle `p`,
/// Cartesian `k`: row `3p + k` of the section) and then the 6N rigid motions (`U_k` at
/// `3N + 6p + k`, `Omega_k` at `3N + 6p + 3 + k`). With the rigid motions last, the trailing
/// `6N x 6N` block `L_R` of the factor gives the mobility itself: `X^T M^-1 X` is the rigid
/// block of `M^-1`, which is `(L_R L_R^T)^-1`. With the strain unknowns (l = 2) just before
/// order 1, the strains' right-hand sides live in the trailing rows, so `L^-1` applied to them
/// only needs the trailing triangle of the factor.
struct Layout {
    np: usize,
    nb: usize,
    /// For each local index (particle-major layout of `basis::index`): its global row is
    /// `base + p * width`.
    base: Vec<usize>,
    width: Vec<usize>,
    /// First global row of the run of rows the local index belongs to (the rows
    /// `base + p * width` of all particles).
    run: Vec<usize>,
    /// First global row of section l (index l; entry 0 unused).
    section: Vec<usize>,
    /// Rows stored after the `n` unknowns: the strain fields (5 at order >= 2), which the
    /// Cholesky of the bordered matrix turns into `L^-1 E`.
    border: usize,
}

impl Layout {
    fn new(np: usize, order: usize) -> Self {
        let nb = block_size(order);
        let mut section = vec![0usize; order + 2];
        let mut offset = 0;
        for l in (1..=order).rev() {
            section[l] = offset;
            offset += np * order_size(l);
        }
        let mut cartesian = [0usize; 3];
        for (k, &slot) in CARTESIAN_SLOTS.iter().enumerate() {
            cartesian[(slot + 1) as usize] = k;
        }
        let (mut base, mut width, mut run) = (vec![0; nb], vec![0; nb], vec![0; nb]);
        for l in 1..=order {
            for m in -(l as i32)..=(l as i32) {
                for rho in 0..3 {
                    let local = index(l, m, rho);
                    (base[local], width[local], run[local]) = if l == 1 {
                        let k = cartesian[(m + 1) as usize];
                        let rigid = section[1] + 3 * np;
                        match rho {
                            0 => (section[1] + k, 3, section[1]),
                            1 => (rigid + 3 + k, 6, rigid),
                            _ => (rigid + k, 6, rigid),
                        }
                    } else {
                        let offset = local - block_size(l - 1);
                        (section[l] + offset, order_size(l), section[l])
                    };
                }
            }
        }
        Layout {
            np,
            nb,
            base,
            width,
            run,
            section,
            border: if has_stresslets(order) { 5 } else { 0 },
        }
    }
    /// Where element `e = c nb + q` of the block of particles `i > j` is stored in the lower
    /// triangle of a matrix with column stride `ld`: at `a + i bi + j bj` for `[a, bi, bj]`.
    /// Within one run of rows `i > j` puts it below the diagonal; across runs the later run
    /// holds the larger rows, whatever the particles.
    fn pair_destinations(&self, ld: usize) -> Vec<[usize; 3]> {
        let nb = self.nb;
        let mut out = Vec::with_capacity(nb * nb);
        for c in 0..nb {
            for q in 0..nb {
                let (bq, wq, bc, wc) = (self.base[q], self.width[q], self.base[c], self.width[c]);
                out.push(if self.run[q] >= self.run[c] {
                    [bc * ld + bq, wq, wc * ld]
                } else {
                    [bq * ld + bc, wq * ld, wc]
                });
            }
        }
        out
    }
    /// First global row of the rigid motions (`n - 6N`).
    fn rigid_start(&self) -> usize {
        self.section[1] + 3 * self.np
    }
    fn n(&self) -> usize {
        self.np * self.nb
    }
    /// Rows (and columns) of the stored matrix: the unknowns and the border.
    fn stored(&self) -> usize {
        self.n() + self.border
    }
    /// Column stride of the stored matrix: `n` rounded up to 8 mod 64 elements. A stride of a
    /// multiple of 512 bytes maps the rows of a column block onto few cache sets; measured on
    /// the 2-core machine, the padding makes the Cholesky of n = 1536 about 20 % faster (as
    /// fast as faer's own padded matrices).
    fn leading_dimension(&self) -> usize {
        let mut ld = self.stored().next_multiple_of(8);
        while ld % 64 != 8 {
            ld += 8;
        }
        ld
    }
    fn global(&self, p: usize, local: usize) -> usize {
        self.base[local] + p * self.width[local]
    }
    /// First global row of the order-`l` section.
    fn start_of(&self, l: usize) -> usize {
        self.section[l]
    }
}

/// Raw pointer to the matrix storage for the parallel assembly, where every task writes a
/// disjoint set of elements (each unordered pair of unknowns belongs to exactly one particle
/// pair), so no element is written twice.
#[derive(Clone, Copy)]
struct SharedMut(*mut f64);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// What [`solve`] keeps beyond the mobility and the stresslets, for the two-body correction
/// ([`crate::two_body::solve_corrected`]) and the pair tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolveOptions {
    /// The friction `X^T M^-1 X` (6N x 6N, solver units), [`Solution::friction`].
    pub keep_friction: bool,
    /// The grand resistance (order >= 2), [`Solution::grand`].
    pub keep_grand: bool,
}

/// Solves one configuration at multipole order `order`, in unbounded fluid or in a periodic
/// cube (all images, Hasimoto frame: velocities relative to the zero-volume-flux frame),
/// without pair corrections (for those, [`crate::two_body::solve_corrected`]).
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

/// The plain solve as [`crate::two_body::solve_corrected`] builds on it, without what the
/// correction replaces: the friction is kept and the mobility left empty (the corrected
/// friction is inverted instead); with `keep_grand` (and stresslets at `order`) the grand
/// resistance is kept and the strain problem left to the caller too (zero stresslets, no
/// viscosity, the residual that of a uniform translation), otherwise solved as in [`solve`].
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

/// The grand resistance of the rigid-motion and strain unknowns (solver units: the friction
/// is physical, forces and torques on the fluid per unit velocity; strain slot `k` is the
/// unit incident field `c_{2k2} = 1`, whose stresslet response is `-m_{2k2}`): `uu` is
/// `6N x 6N`, `ue` is `6N x 5N` (column `5p + k`: strain `k` on particle `p` alone), `ee`
/// `5N x 5N`. The viscosity per particle is `tr(S^T (ee - ue^T uu^-1 ue) S) / (250 N)` with `S`
/// the sum over particles.
#[derive(Clone, Debug)]
pub struct GrandResistance {
    pub uu: Mat<f64>,
    pub ue: Mat<f64>,
    pub ee: Mat<f64>,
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
    let strain = if for_correction && rigid.grand.is_some() {
        system.no_strain_response()
    } else {
        system.strain_response(&rigid)
    };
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

/// The bordered system of one configuration, assembled and then factored in place: `M`
/// (lower triangle, column-major with a padded leading dimension) bordered by the strain
/// fields `E`.
struct System {
    np: usize,
    order: usize,
    sqrt: Vec<SqrtBlock>,
    layout: Layout,
    data: Vec<f64>,
    /// The rows of `M` of the sampled particles, kept before the factor overwrites them (for
    /// the residual).
    sample: Vec<usize>,
    sampled_rows: Vec<f64>,
    /// The strain fields (`c_{2k2} = 1` on every particle, strain k in column k) in the
    /// trailing rows from `tail2` on (the l = 2 rows).
    e: Mat<f64>,
    tail2: usize,
    /// `Lambda` of a unit translation and of a unit rotation ([`rigid_motion_scales`]).
    lambda_u: f64,
    lambda_o: f64,
    seconds_ewald_setup: f64,
}

/// What the factor gives about the rigid motions.
struct RigidProjections {
    /// `mu ~ Lambda^-1 L_R L_R^T Lambda^-1` (6N x 6N, both triangles), before the unit
    /// normalization of the module docs.
    mobility: Mat<f64>,
    friction: Option<Mat<f64>>,
    grand: Option<GrandResistance>,
    condition_estimate: f64,
}

/// The response to the imposed strains of force- and torque-free particles.
struct StrainResponse {
    stresslets: Vec<Vec<[f64; 9]>>,
    viscosity_per_particle: Option<f64>,
    residual: f64,
}

impl System {
    /// Assembles `M` and its border for `positions` at `order` (the request already checked).
    fn assemble(
        positions: &[[f64; 3]],
        boundary: &Boundary,
        coefficients: &Coefficients,
        order: usize,
    ) -> Result<System, SolveError> {
        let sqrt = rigid_motion_basis(&sqrt_blocks(coefficients, order)?)?;
        let mut seconds_ewald_setup = 0.0;
        let green = match *boundary {
            Boundary::Unbounded => Green::Unbounded,
            Boundary::Periodic {
                box_length,
                tolerance,
            } => {
                let t_ewald = std::time::Instant::now();
                let (setup, _built) = shared_setup(box_length, order, tolerance);
                seconds_ewald_setup = t_ewald.elapsed().as_secs_f64();
                let plan = setup.green_plan().scaled(&sqrt, order);
                let phases = setup.phases(positions);
                Green::Periodic {
                    setup,
                    plan,
                    phases,
                }
            }
        };
        let op = Operator {
            sqrt: &sqrt,
            order,
            green,
        };
        let np = positions.len();
        let layout = Layout::new(np, order);
        let mut data = matrix_pool::take(
            matrix_pool::Kind::Matrix,
            layout.leading_dimension() * layout.stored(),
        );
        let sample = residual_sample(np);
        let sampled_rows = assemble(positions, &op, &layout, &sample, &mut data);
        let tail2 = if has_stresslets(order) {
            layout.start_of(2)
        } else {
            layout.rigid_start()
        };
        let (lambda_u, lambda_o) = rigid_motion_scales(&sqrt, order);
        let mut system = System {
            np,
            order,
            sqrt,
            e: Mat::<f64>::zeros(layout.n() - tail2, 5),
            layout,
            data,
            sample,
            sampled_rows,
            tail2,
            lambda_u,
            lambda_o,
            seconds_ewald_setup,
        };
        if has_stresslets(order) {
            let mut e = Mat::<f64>::zeros(system.layout.n() - tail2, 5);
            for p in 0..np {
                for k in 0..5 {
                    system.scatter_strain(p, k, &mut e, k);
                }
            }
            write_border(&mut system.data, &system.layout, &e, tail2);
            system.e = e;
        }
        Ok(system)
    }

    /// Writes the (scaled) unit strain `k` of particle `p` into column `col` of `out`, whose
    /// rows are the trailing rows from `tail2`.
    fn scatter_strain(&self, p: usize, k: usize, out: &mut Mat<f64>, col: usize) {
        let mut block = vec![0.0; self.layout.nb];
        block[index(2, k as i32 - 2, 2)] = 1.0;
        apply_sqrt(&mut block, &self.sqrt, self.order);
        for (q, v) in block.iter().enumerate() {
            if *v != 0.0 {
                out[(self.layout.global(p, q) - self.tail2, col)] = *v;
            }
        }
    }

    /// Cholesky in place (lower triangle) of M bordered by E: `[[M, E], [E^T, D]] =
    /// [[L, 0], [(L^-1 E)^T, *]] [[L, 0], [(L^-1 E)^T, *]]^T`, so the factor's last rows are
    /// `(L^-1 E)^T`, for 5 more rows of factorization instead of a triangular solve.
    fn factor(&mut self) -> Result<(), SolveError> {
        let (stored, ld) = (self.layout.stored(), self.layout.leading_dimension());
        let par = Par::rayon(0);
        let a = MatMut::from_column_major_slice_with_stride_mut(&mut self.data, stored, stored, ld);
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            stored,
            par,
            Default::default(),
        ));
        let stack = MemStack::new(&mut mem);
        cholesky_in_place(
            a,
            LltRegularization::default(),
            par,
            stack,
            Default::default(),
        )
        .map_err(|e| SolveError::NotPositiveDefinite {
            pivot: match e {
                faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index } => index,
            },
        })?;
        Ok(())
    }

    /// The whole factor `[[L, 0], [(L^-1 E)^T, *]]`.
    fn factor_all(&self) -> MatRef<'_, f64> {
        let (stored, ld) = (self.layout.stored(), self.layout.leading_dimension());
        MatRef::from_column_major_slice_with_stride(&self.data, stored, stored, ld)
    }

    /// The rigid-motion scale of unknown `r` (`Lambda`, diagonal: `Z^(1/2) c` of a unit U or
    /// Omega, turned).
    fn lambda(&self, r: usize) -> f64 {
        if r % 6 < 3 {
            self.lambda_u
        } else {
            self.lambda_o
        }
    }

    /// `X^T M^-1` of trailing-row fields `m` (rows from `tail2`): `Lambda L_R^-T (L^-1 m)_R`.
    fn rigid_rows(&self, m: &Mat<f64>) -> Mat<f64> {
        let (n, nr) = (self.layout.n(), 6 * self.np);
        let rigid = self.layout.rigid_start();
        let l_rigid = self.factor_all().submatrix(rigid, rigid, nr, nr);
        let nt2 = n - self.tail2;
        let mut z = m.subrows(nt2 - nr, nr).to_owned();
        // faer's triangular solves with a few right-hand sides run faster on one thread (about
        // at n = 1536, 5 columns: 0.77 ms against 1.16 ms on two).
        let par = if m.ncols() > 5 {
            Par::rayon(0)
        } else {
            Par::Seq
        };
        solve_upper_triangular_in_place(l_rigid.transpose(), z.as_mut(), par);
        Mat::<f64>::from_fn(nr, m.ncols(), |r_, c| self.lambda(r_) * z[(r_, c)])
    }

    /// The mobility and, as asked, the friction and the grand resistance, all from the
    /// factor.
    fn rigid_projections(&self, options: SolveOptions) -> Result<RigidProjections, SolveError> {
        let (n, nr) = (self.layout.n(), 6 * self.np);
        let (rigid, tail2) = (self.layout.rigid_start(), self.tail2);
        let nt2 = n - tail2;
        let par = Par::rayon(0);
        let l_all = self.factor_all();
        let l_factor = l_all.submatrix(0, 0, n, n);
        let (mut lmin, mut lmax) = (f64::INFINITY, 0.0f64);
        for k in 0..n {
            let v = l_factor[(k, k)];
            lmin = lmin.min(v);
            lmax = lmax.max(v);
        }
        let condition_estimate = (lmax / lmin).powi(2);
        let l_rigid = l_factor.submatrix(rigid, rigid, nr, nr);
        // The friction is X^T M^-1 X = Lambda (L_R L_R^T)^-1 Lambda; its inverse, the
        // mobility, is a triangular product.
        let mobility = {
            use faer::linalg::matmul::triangular::{BlockStructure, matmul};
            let mut m = Mat::<f64>::zeros(nr, nr);
            matmul(
                m.as_mut(),
                BlockStructure::TriangularLower,
                faer::Accum::Replace,
                l_rigid,
                BlockStructure::TriangularLower,
                l_rigid.transpose(),
                BlockStructure::TriangularUpper,
                1.0,
                par,
            );
            // Only the lower triangle is formed (the product is symmetric).
            let inv: Vec<f64> = (0..nr).map(|r_| 1.0 / self.lambda(r_)).collect();
            for c in 0..nr {
                let col = m.col_as_slice_mut(c);
                for r_ in c..nr {
                    col[r_] *= inv[r_] * inv[c];
                }
            }
            for c in 0..nr {
                for r_ in 0..c {
                    m[(r_, c)] = m[(c, r_)];
                }
            }
            m
        };
        let keep_grand = options.keep_grand && has_stresslets(self.order);
        // The friction itself (force and torque on the fluid per unit velocity) only where
        // the pair corrections are added to it or the grand resistance is kept.
        let friction = if keep_grand || options.keep_friction {
            Some(inverse_spd(&mobility)?)
        } else {
            None
        };
        let grand = if keep_grand {
            // Strain k on particle p alone: column 5p + k.
            let mut e_full = Mat::<f64>::zeros(nt2, 5 * self.np);
            for p in 0..self.np {
                for k in 0..5 {
                    self.scatter_strain(p, k, &mut e_full, 5 * p + k);
                }
            }
            let l_tail2 = l_factor.submatrix(tail2, tail2, nt2, nt2);
            solve_lower_triangular_in_place(l_tail2, e_full.as_mut(), par);
            let ue = self.rigid_rows(&e_full);
            let ee: Mat<f64> = e_full.transpose() * &e_full;
            Some(GrandResistance {
                uu: friction
                    .clone()
                    .expect("computed with the grand resistance"),
                ue,
                ee,
            })
        } else {
            None
        };
        Ok(RigidProjections {
            mobility,
            friction,
            grand,
            condition_estimate,
        })
    }

    /// The stresslets of force- and torque-free particles in each unit strain, and the
    /// residual of those solves (at order 1, of a uniform translation instead).
    fn strain_response(&self, rigid: &RigidProjections) -> StrainResponse {
        let (np, order, nb) = (self.np, self.order, self.layout.nb);
        if !has_stresslets(order) {
            return self.no_strain_response();
        }
        let (n, nr) = (self.layout.n(), 6 * np);
        let (rigid_start, tail2) = (self.layout.rigid_start(), self.tail2);
        let nt2 = n - tail2;
        let thin = Par::Seq;
        let l_all = self.factor_all();
        let l_factor = l_all.submatrix(0, 0, n, n);
        let l_rigid = l_factor.submatrix(rigid_start, rigid_start, nr, nr);
        // `L^-1 e` in the trailing rows, from the factor's border, and `X^T M^-1 e`.
        let ye: Mat<f64> = l_all.submatrix(n, tail2, 5, nt2).transpose().to_owned();
        let coupling = self.rigid_rows(&ye);
        // Rigid velocities that make the particles force- and torque-free in the strains.
        let mut q = Mat::<f64>::zeros(nr, 5);
        faer::linalg::matmul::matmul(
            q.as_mut(),
            faer::Accum::Replace,
            rigid.mobility.as_ref(),
            coupling.as_ref(),
            1.0,
            thin,
        );
        // Full solves of the strain problems, M m~ = Z^(1/2)(c_rig(q) - c_ext) = X q - e:
        // forward L^-1 (X q - e) = [0; L_R^-1 Lambda q] - ye, as X q lives in the rigid rows
        // alone; then backward over everything.
        let lq = Mat::<f64>::from_fn(nr, 5, |r_, c| self.lambda(r_) * q[(r_, c)]);
        let mut b_full = Mat::<f64>::zeros(n, 5);
        {
            let mut rows = b_full.as_mut().submatrix_mut(tail2, 0, nt2, 5);
            rows -= &self.e;
            let mut rows = b_full.as_mut().submatrix_mut(rigid_start, 0, nr, 5);
            rows += &lq;
        }
        // Stored row-major (as the transpose of a 5 x n matrix): faer's solve with L^T
        // (row-major itself) is then a column-major solve, measured 0.58 ms against 1.10 ms
        // at n = 1536.
        let mut sol_t = Mat::<f64>::zeros(5, n);
        {
            let mut sol = sol_t.as_mut().transpose_mut();
            let mut yq = lq.clone();
            solve_lower_triangular_in_place(l_rigid, yq.as_mut(), thin);
            let mut rows = sol.as_mut().submatrix_mut(tail2, 0, nt2, 5);
            rows -= &ye;
            let mut rows = sol.as_mut().submatrix_mut(rigid_start, 0, nr, 5);
            rows += &yq;
            solve_upper_triangular_in_place(l_factor.transpose(), sol, thin);
        }
        let sol = sol_t.transpose();
        let residual = residual_of(
            &self.sampled_rows,
            &self.sample,
            &self.layout,
            sol,
            b_full.as_ref(),
        );

        // Stresslets: m = Z^(1/2) x; S_f = (4pi/15) sum_k m_{2k2} Q_k, in units of (20/3) pi.
        // Only the l = 2 entries are read, where the turned Z^(1/2) is Z^(1/2) itself.
        let qs = q_tensors();
        let mut stresslets = vec![vec![[0.0; 9]; np]; 5];
        let mut total = 0.0;
        for (k, per_strain) in stresslets.iter_mut().enumerate() {
            for (p, s_out) in per_strain.iter_mut().enumerate() {
                let mut v: Vec<f64> = (0..nb)
                    .map(|qq| sol[(self.layout.global(p, qq), k)])
                    .collect();
                apply_sqrt(&mut v, &self.sqrt, order);
                for (kp, qt) in qs.iter().enumerate() {
                    let mk = v[index(2, kp as i32 - 2, 2)];
                    for c in 0..9 {
                        s_out[c] += (4.0 * std::f64::consts::PI / 15.0) * mk * qt[c]
                            / (20.0 * std::f64::consts::PI / 3.0);
                    }
                }
                total += v[index(2, k as i32 - 2, 2)];
            }
        }
        // sum_k S:E_k = sum_k m_{2k2}; E_k:E_k = 15/(2 pi); isolated hard sphere: m = -50.
        StrainResponse {
            stresslets,
            viscosity_per_particle: Some(-total / (5.0 * np as f64 * 50.0)),
            residual,
        }
    }

    /// No strain problem (order 1, or one that the caller solves otherwise): zero stresslets,
    /// no viscosity, and the residual of a uniform translation as the check of the factor.
    fn no_strain_response(&self) -> StrainResponse {
        StrainResponse {
            stresslets: vec![vec![[0.0; 9]; self.np]; 5],
            viscosity_per_particle: None,
            residual: self.translation_residual(),
        }
    }

    /// The residual of the solve of all particles translating along x.
    fn translation_residual(&self) -> f64 {
        let n = self.layout.n();
        let rigid_start = self.layout.rigid_start();
        let l_factor = self.factor_all().submatrix(0, 0, n, n);
        let lambda_u = self.lambda_u;
        let b1 = Mat::<f64>::from_fn(n, 1, |r_, _| {
            if r_ >= rigid_start && (r_ - rigid_start).is_multiple_of(6) {
                lambda_u
            } else {
                0.0
            }
        });
        let mut x1 = b1.clone();
        solve_lower_triangular_in_place(l_factor, x1.as_mut(), Par::Seq);
        solve_upper_triangular_in_place(l_factor.transpose(), x1.as_mut(), Par::Seq);
        residual_of(
            &self.sampled_rows,
            &self.sample,
            &self.layout,
            x1.as_ref(),
            b1.as_ref(),
        )
    }

    /// Returns the buffers to their pools.
    fn release(self) {
        matrix_pool::give(matrix_pool::Kind::Matrix, self.data);
        matrix_pool::give(matrix_pool::Kind::Rows, self.sampled_rows);
    }
}

/// The inverse of a symmetric positive definite matrix, by Cholesky.
pub(crate) fn inverse_spd(a: &Mat<f64>) -> Result<Mat<f64>, SolveError> {
    let llt = a
        .llt(faer::Side::Lower)
        .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
    Ok(faer::linalg::solvers::DenseSolveCore::inverse(&llt))
}

/// Writes the border of the stored matrix: rows `n..n + 5` hold `E^T` (zero outside the
/// l = 2 rows of `E`, which start at `tail2`), and the corner `D = delta I`, with `delta`
/// 1e10 times `|E|^2`: the corner of the factor is `D - E^T M^-1 E`, positive unless the
/// smallest eigenvalue of `M` is below 1e-10 (a matrix no solve can be trusted with; the
/// Cholesky then reports a pivot at or beyond `n`).
fn write_border(data: &mut [f64], layout: &Layout, e: &Mat<f64>, tail2: usize) {
    let (n, ld, border) = (layout.n(), layout.leading_dimension(), layout.border);
    for c in 0..n {
        data[c * ld + n..c * ld + n + border].fill(0.0);
    }
    let mut norm2 = 0.0;
    for k in 0..border {
        for (r, v) in e.col_as_slice(k).iter().enumerate() {
            data[(tail2 + r) * ld + n + k] = *v;
            norm2 += v * v;
        }
    }
    let delta = 1e10 * norm2.max(f64::MIN_POSITIVE);
    for k in 0..border {
        let col = &mut data[(n + k) * ld + n..(n + k) * ld + n + border];
        col.fill(0.0);
        col[k] = delta;
    }
}

/// The diagonal of `Lambda` (the turned `Z^(1/2) c` of a unit translation, `c_{1m2}`
/// = sqrt(4 pi / 3), and of a unit rotation, `c_{1m1} = -sqrt(4 pi / 3)`): the same for every
/// particle and direction.
fn rigid_motion_scales(sqrt: &[SqrtBlock], order: usize) -> (f64, f64) {
    let unit = (4.0 * std::f64::consts::PI / 3.0).sqrt();
    let nb = block_size(order);
    let along = |rho: usize, val: f64| {
        let mut block = vec![0.0; nb];
        block[index(1, 0, rho)] = val;
        apply_sqrt(&mut block, sqrt, order);
        debug_assert!(
            block
                .iter()
                .enumerate()
                .all(|(q, v)| q == index(1, 0, rho) || *v == 0.0)
        );
        block[index(1, 0, rho)]
    };
    (along(2, unit), along(1, -unit))
}

/// Most particles whose rows enter the residual; beyond this they are sampled evenly.
pub const RESIDUAL_SAMPLE: usize = 8;

/// The particles whose rows enter the residual: all of them for small N, evenly spaced ones
/// otherwise.
fn residual_sample(np: usize) -> Vec<usize> {
    if np <= RESIDUAL_SAMPLE {
        (0..np).collect()
    } else {
        (0..RESIDUAL_SAMPLE)
            .map(|k| k * np / RESIDUAL_SAMPLE)
            .collect()
    }
}

/// Assembles `M = I + Z^(1/2) G Z^(1/2)` into `data`: every element of the lower triangle,
/// column-major, each at (max, min) of its global row and column (M is symmetric; the upper
/// triangle is left as it was). Returns the full rows of the `sample` particles, one per
/// unknown of each (column-major, `sample.len() nb x n`, from [`matrix_pool`]).
fn assemble(
    positions: &[[f64; 3]],
    op: &Operator<'_>,
    layout: &Layout,
    sample: &[usize],
    data: &mut [f64],
) -> Vec<f64> {
    let (np, nb, n) = (layout.np, layout.nb, layout.n());
    let ld = layout.leading_dimension();
    let ns = sample.len() * nb;
    // Every element is written below: a pooled buffer needs no clearing.
    let mut rows = matrix_pool::take(matrix_pool::Kind::Rows, ns * n);
    let mut slot = vec![usize::MAX; np];
    for (s, &p) in sample.iter().enumerate() {
        slot[p] = s;
    }
    let ptr = SharedMut(data.as_mut_ptr());
    let rows_ptr = SharedMut(rows.as_mut_ptr());
    let rows_stride = ns;
    // Writes the kept rows of block (i, j) of M, whose element (q, c) off the identity is
    // `src[(c nb + q) stride]`: row q of particle i (if sampled) against the columns of
    // particle j, and, off the diagonal, row c of particle j (if sampled) against those of i.
    let write_rows = |i: usize, j: usize, src: &[f64], stride: usize| {
        #[allow(clippy::redundant_locals)]
        let rows_ptr = rows_ptr;
        let (si, sj) = (slot[i], slot[j]);
        let value = |c: usize, q: usize| {
            let v = src[(c * nb + q) * stride];
            if i == j && c == q { v + 1.0 } else { v }
        };
        // SAFETY (both): in bounds; a kept row element (row of one particle, column of
        // another) belongs to one ordered pair, handled by one task alone.
        if si != usize::MAX {
            for c in 0..nb {
                let at = layout.global(j, c) * rows_stride + si * nb;
                for q in 0..nb {
                    unsafe { *rows_ptr.0.add(at + q) = value(c, q) };
                }
            }
        }
        if sj != usize::MAX && i != j {
            for c in 0..nb {
                for q in 0..nb {
                    let at = layout.global(i, q) * rows_stride + sj * nb + c;
                    unsafe { *rows_ptr.0.add(at) = value(c, q) };
                }
            }
        }
    };
    let zero_block = vec![0.0; nb * nb];
    // Writes the column-major block (i, j) of M (i == j: the particle's diagonal block, which
    // adds the identity); `None`: a zero block.
    let write = |i: usize, j: usize, blk: Option<&[f64]>| {
        #[allow(clippy::redundant_locals)]
        let ptr = ptr;
        let blk = blk.unwrap_or(&zero_block);
        for c in 0..nb {
            let gc = layout.global(j, c);
            for q in 0..nb {
                let gr = layout.global(i, q);
                let mut v = blk[c * nb + q];
                if gr == gc {
                    v += 1.0;
                }
                // SAFETY: the indices are in bounds; an element of M belongs to one unordered
                // particle pair, handled by one task alone. In a diagonal block only the lower
                // half is written.
                unsafe {
                    if gr >= gc {
                        *ptr.0.add(gc * ld + gr) = v;
                    } else if i != j {
                        *ptr.0.add(gr * ld + gc) = v;
                    }
                }
            }
        }
        write_rows(i, j, blk, 1);
    };
    let self_block = op.self_block();
    // The diagonal blocks on this thread while the pool starts on the pairs.
    let diagonal = || (0..np).for_each(|p| write(p, p, self_block.as_deref()));
    let pairs = || match &op.green {
        Green::Unbounded => (0..np).into_par_iter().for_each(|j| {
            for i in j + 1..np {
                let r = op.separation(positions[i], positions[j]);
                write(i, j, Some(&op.free_pair_block(r)));
            }
        }),
        Green::Periodic {
            setup,
            plan,
            phases,
        } => {
            let pairs: Vec<(usize, usize)> = (0..np)
                .flat_map(|j| (j + 1..np).map(move |i| (i, j)))
                .collect();
            let dest = layout.pair_destinations(ld);
            let width = setup.kernel_width();
            pairs.par_chunks(PAIR_BATCH).for_each_init(
                || {
                    (
                        PairScratch::default(),
                        Mat::<f64>::zeros(0, 0),
                        vec![0.0; width * PAIR_BATCH],
                        vec![0.0; nb * nb * PAIR_BATCH],
                    )
                },
                |(scratch, kernels, kt, blocks), batch| {
                    let seps: Vec<[f64; 3]> = batch
                        .iter()
                        .map(|&(i, j)| op.separation(positions[i], positions[j]))
                        .collect();
                    setup.pair_kernels(phases, batch, &seps, scratch, kernels);
                    let count = batch.len();
                    for p in 0..count {
                        for (c, v) in kernels.col_as_slice(p).iter().enumerate() {
                            kt[c * PAIR_BATCH + p] = *v;
                        }
                    }
                    plan.apply_batch(kt, PAIR_BATCH, count, blocks);
                    #[allow(clippy::redundant_locals)]
                    let ptr = ptr;
                    for (e, &[a, bi, bj]) in dest.iter().enumerate() {
                        let row = &blocks[e * PAIR_BATCH..e * PAIR_BATCH + count];
                        for (&(i, j), v) in batch.iter().zip(row) {
                            // SAFETY: in bounds; each element of the lower triangle belongs
                            // to one unordered particle pair, handled by this task alone.
                            unsafe { *ptr.0.add(a + i * bi + j * bj) = *v };
                        }
                    }
                    // The rows of the sampled particles.
                    for (p, &(i, j)) in batch.iter().enumerate() {
                        write_rows(i, j, &blocks[p..], PAIR_BATCH);
                    }
                },
            );
        }
    };
    rayon::join(diagonal, pairs);
    rows
}

/// `max_k |M x_k - b_k| / |b_k|` over the rows of the sampled particles ([`residual_sample`]),
/// with those rows of `M` kept from before the factorization: this checks the factor and the
/// solves against the matrix that was assembled, at the cost of a thin product.
fn residual_of(
    rows: &[f64],
    sample: &[usize],
    layout: &Layout,
    x: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
) -> f64 {
    let nb = layout.nb;
    let rows = MatRef::from_column_major_slice(rows, sample.len() * nb, layout.n());
    let prod: Mat<f64> = rows * x;
    let mut worst = 0.0f64;
    for c in 0..x.ncols() {
        let (mut num, mut den) = (0.0, 0.0);
        for r in 0..prod.nrows() {
            let bv = b[(layout.global(sample[r / nb], r % nb), c)];
            num += (prod[(r, c)] - bv).powi(2);
            den += bv * bv;
        }
        if den > 0.0 {
            worst = worst.max((num / den).sqrt());
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_numbers_every_unknown_once_and_the_pair_table_finds_the_lower_triangle() {
        for (np, order) in [(1, 1), (3, 1), (4, 2), (5, 3)] {
            let layout = Layout::new(np, order);
            let (n, nb) = (layout.n(), layout.nb);
            let mut seen = vec![false; n];
            for p in 0..np {
                for q in 0..nb {
                    let g = layout.global(p, q);
                    assert!(!seen[g], "row {g} twice");
                    seen[g] = true;
                }
            }
            assert!(seen.iter().all(|s| *s));
            // Rigid motions last: U_k of particle p at rigid + 6p + k (rho = 2), Omega_k at
            // rigid + 6p + 3 + k (rho = 1).
            for p in 0..np {
                for (k, &slot) in CARTESIAN_SLOTS.iter().enumerate() {
                    let r = layout.rigid_start();
                    assert_eq!(layout.global(p, index(1, slot, 2)), r + 6 * p + k);
                    assert_eq!(layout.global(p, index(1, slot, 1)), r + 6 * p + 3 + k);
                }
            }
            let ld = layout.leading_dimension();
            let dest = layout.pair_destinations(ld);
            for i in 0..np {
                for j in 0..i {
                    for c in 0..nb {
                        for q in 0..nb {
                            let (gr, gc) = (layout.global(i, q), layout.global(j, c));
                            let want = gr.max(gc) + gr.min(gc) * ld;
                            let [a, bi, bj] = dest[c * nb + q];
                            assert_eq!(a + i * bi + j * bj, want);
                        }
                    }
                }
            }
        }
    }
}
