//! The N-body multipole solve, in unbounded fluid or a periodic cube (multipole-formalism.md 2.4, 5.4).
//!
//! With `Z` the single-particle friction operator (block diagonal) and `G` the Green operator,
//! the force multipoles answer the incident field by `m = Z^(1/2) M^-1 Z^(1/2) (c_rig - c_ext)`
//! with the symmetric positive definite `M = I + Z^(1/2) G Z^(1/2)` (unit diagonal). `M` is
//! assembled (lower triangle only) in the real basis, factored in place by Cholesky
//! (`M = L L^T`), and every projection needs only `L^-1` applied to a few right-hand sides:
//!
//! * rigid motions: `X` holds `Z^(1/2) c` for unit `U` and `Omega` of each particle, and the
//!   friction (force and torque exerted on the fluid per unit velocity) is `(L^-1 X)^T (L^-1 X)`;
//! * an imposed strain (5 unit strains `E_k = 2 Q_k`, `c_{2k2} = 1` on every particle): the
//!   force- and torque-free velocities follow from the friction, then one full solve per strain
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

use super::basis::{CARTESIAN_SLOTS, block_size, index, mobility_unit, q_tensors};
use super::displacement::green_real;
pub use super::error::{MAX_MATRIX_GIB, MAX_ORDER, OVERLAP_TOLERANCE, SolveError};
use super::matrix_pool;
use super::periodic_setup::{PairScratch, PeriodicSetup, Phases, SparsePlan, shared_setup};
use super::scaling::{SqrtBlock, apply_sqrt, sqrt_blocks};
use crate::single_particle::Coefficients;
use crate::two_body::PairCorrection;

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
    /// The grand resistance, when asked for ([`solve_with`]).
    pub grand: Option<GrandResistance>,
}

impl Solution {
    /// Mobility element `(row, col)` of the 6N x 6N matrix.
    pub fn mobility_at(&self, row: usize, col: usize) -> f64 {
        self.mobility[row * 6 * self.n_particles + col]
    }
}

/// Global ordering of the unknowns: orders descending (`l = L` first, `l = 1` last), then
/// particle, then `(m, rho)`. With the rigid-motion unknowns (l = 1) last and the strain ones
/// (l = 2) just before, their right-hand sides live in the trailing rows, so `L^-1` applied to
/// them only needs the trailing triangle of the factor (the Schur complement onto l <= 2):
/// the projections cost almost nothing next to the Cholesky.
struct Layout {
    np: usize,
    nb: usize,
    /// For each local index (particle-major layout of `basis::index`): its global offset
    /// minus `p * width(l)`, and `width(l) = 3 (2l + 1)`.
    base: Vec<usize>,
    width: Vec<usize>,
    /// First global row of section l (index l; entry 0 unused) and of the l <= 2 tail.
    section: Vec<usize>,
}

impl Layout {
    fn new(np: usize, order: usize) -> Self {
        let nb = block_size(order);
        let mut section = vec![0usize; order + 2];
        let mut offset = 0;
        for l in (1..=order).rev() {
            section[l] = offset;
            offset += np * 3 * (2 * l + 1);
        }
        let (mut base, mut width) = (vec![0; nb], vec![0; nb]);
        for l in 1..=order {
            for m in -(l as i32)..=(l as i32) {
                for rho in 0..3 {
                    let local = index(l, m, rho);
                    base[local] = section[l] + (local - 3 * (l * l - 1));
                    width[local] = 3 * (2 * l + 1);
                }
            }
        }
        Layout {
            np,
            nb,
            base,
            width,
            section,
        }
    }
    fn n(&self) -> usize {
        self.np * self.nb
    }
    /// Column stride of the stored matrix: `n` rounded up to 8 mod 64 elements. A stride of a
    /// multiple of 512 bytes maps the rows of a column block onto few cache sets; measured on
    /// the 2-core machine, the padding makes the Cholesky of n = 1536 about 20 % faster (as
    /// fast as faer's own padded matrices).
    fn leading_dimension(&self) -> usize {
        let mut ld = self.n().next_multiple_of(8);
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

/// Solves one configuration in unbounded fluid at multipole order `order`.
/// `coefficients` must hold at least `order` orders of the particle's scattering coefficients.
pub fn solve_unbounded(
    positions: &[[f64; 3]],
    coefficients: &Coefficients,
    order: usize,
) -> Result<Solution, SolveError> {
    solve(positions, &Boundary::Unbounded, coefficients, order)
}

/// Solves one configuration at multipole order `order`, in unbounded fluid or in a periodic
/// cube (all images, Hasimoto frame: velocities relative to the zero-volume-flux frame).
pub fn solve(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
) -> Result<Solution, SolveError> {
    solve_corrected(positions, boundary, coefficients, order, None)
}

/// [`solve`] with the two-body (lubrication) correction of [`crate::two_body`] for every pair
/// closer than the correction's cutoff. The rigid-body friction gets the exact pair friction
/// minus the order-L pair (Jeffrey–Onishi near contact for hard spheres) before it is
/// inverted: the mobility, so `Dt`, `Dr`, `K`. The strain problem (stresslets, `nu`) is solved
/// from the grand resistance with all three blocks (`uu`, `ue`, `ee`) corrected by the order-20
/// pair minus the order-L pair, one consistent set, because the strain response is a Schur
/// complement in which the large near-contact terms of the blocks cancel (a corrected `uu`
/// next to an uncorrected `ue` would not cancel). At order 1 there is no strain problem.
pub fn solve_corrected(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
    correction: Option<&PairCorrection>,
) -> Result<Solution, SolveError> {
    solve_with(positions, boundary, coefficients, order, correction, false)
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
    let sol = solve_with(
        &[[0.0; 3], [0.0, 0.0, s]],
        &Boundary::Unbounded,
        coefficients,
        order.max(2),
        None,
        true,
    )?;
    let g = sol.grand.expect("requested");
    Ok(Mat::from_fn(22, 22, |i, j| match (i < 12, j < 12) {
        (true, true) => g.uu[(i, j)],
        (true, false) => g.ue[(i, j - 12)],
        (false, true) => g.ue[(j, i - 12)],
        (false, false) => g.ee[(i - 12, j - 12)],
    }))
}

/// [`solve_corrected`], optionally keeping the grand resistance (`keep_grand`, order >= 2) in
/// [`Solution::grand`]. When the correction carries a stresslet table
/// ([`PairCorrection::has_stresslet`]), the viscosity and stresslets come from the corrected
/// grand resistance instead of the order-L strain solve.
pub fn solve_with(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
    correction: Option<&PairCorrection>,
    keep_grand: bool,
) -> Result<Solution, SolveError> {
    let _span = info_span!(
        "solve",
        n = positions.len(),
        order,
        two_body = correction.is_some()
    )
    .entered();
    if order == 0 || order > MAX_ORDER {
        return Err(SolveError::InvalidOrder {
            got: order,
            max: MAX_ORDER,
        });
    }
    if let Some(c) = correction
        && c.order() != order
    {
        return Err(SolveError::CorrectionOrder {
            table: c.order(),
            order,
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
    let sqrt = sqrt_blocks(coefficients, order)?;
    let t0 = std::time::Instant::now();
    let mut seconds_ewald_setup = 0.0;
    let green = match *boundary {
        Boundary::Unbounded => Green::Unbounded,
        Boundary::Periodic {
            box_length,
            tolerance,
        } => {
            if !(1e-16..=1e-2).contains(&tolerance) {
                return Err(SolveError::BadTolerance(tolerance));
            }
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
    let nb = layout.nb;
    let n = layout.n();

    let ld = layout.leading_dimension();
    let mut data = matrix_pool::take(matrix_pool::Kind::Matrix, ld * n);
    // The rows the residual check needs, kept before the factor overwrites them.
    let sample = residual_sample(np);
    let sampled_rows = assemble(positions, &op, &layout, &sample, &mut data);
    let seconds_assembly = t0.elapsed().as_secs_f64();

    // Cholesky in place (lower triangle).
    let t1 = std::time::Instant::now();
    let par = Par::rayon(0);
    {
        let a = MatMut::from_column_major_slice_with_stride_mut(&mut data, n, n, ld);
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Default::default()));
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
    }
    let seconds_factor = t1.elapsed().as_secs_f64();

    let t2 = std::time::Instant::now();
    let l_factor = MatRef::from_column_major_slice_with_stride(&data, n, n, ld);
    let (mut lmin, mut lmax) = (f64::INFINITY, 0.0f64);
    for k in 0..n {
        let v = l_factor[(k, k)];
        lmin = lmin.min(v);
        lmax = lmax.max(v);
    }
    let condition_estimate = (lmax / lmin).powi(2);

    // Right-hand sides: the rigid motions live in the l = 1 rows (from `tail1` on), the strains
    // in the l <= 2 rows (from `tail2` on); `L^-1` of each needs only that trailing triangle.
    let tail1 = layout.start_of(1);
    let tail2 = if order >= 2 {
        layout.start_of(2)
    } else {
        tail1
    };
    let (nt1, nt2) = (n - tail1, n - tail2);
    let unit = (4.0 * std::f64::consts::PI / 3.0).sqrt();
    let nr = 6 * np;
    let mut x = Mat::<f64>::zeros(nt1, nr);
    let mut e = Mat::<f64>::zeros(nt2, 5);
    let mut block = vec![0.0; nb];
    let scatter = |block: &[f64], p: usize, out: &mut Mat<f64>, col: usize, tail: usize| {
        for (q, v) in block.iter().enumerate() {
            if *v != 0.0 {
                out[(layout.global(p, q) - tail, col)] = *v;
            }
        }
    };
    for p in 0..np {
        for (k, &slot) in CARTESIAN_SLOTS.iter().enumerate() {
            for (col, rho, val) in [(6 * p + k, 2usize, unit), (6 * p + 3 + k, 1usize, -unit)] {
                // U_k = 1: c_{1k2} = sqrt(4pi/3); Omega_k = 1: c_{1k1} = -sqrt(4pi/3).
                block.iter_mut().for_each(|v| *v = 0.0);
                block[index(1, slot, rho)] = val;
                apply_sqrt(&mut block, &sqrt, order);
                scatter(&block, p, &mut x, col, tail1);
            }
        }
        if order >= 2 {
            for k in 0..5 {
                block.iter_mut().for_each(|v| *v = 0.0);
                block[index(2, k as i32 - 2, 2)] = 1.0; // c_{2k2} = 1 on every particle
                apply_sqrt(&mut block, &sqrt, order);
                scatter(&block, p, &mut e, k, tail2);
            }
        }
    }
    let l_tail1 = l_factor.submatrix(tail1, tail1, nt1, nt1);
    let l_tail2 = l_factor.submatrix(tail2, tail2, nt2, nt2);
    let mut ye = e.clone();
    solve_lower_triangular_in_place(l_tail2, ye.as_mut(), par);
    let ye_tail = ye.subrows(nt2 - nt1, nt1);
    // The friction is X^T S1^-1 X, with S1 = L1 L1^T the Schur complement of M onto the
    // l = 1 unknowns; its inverse, the mobility, is a Schur complement of S1 itself.
    let mobility_uncorrected = rigid_mobility(l_tail1, &x, np, par)?;
    // X^T L1^-T of the strain fields: coupling = X^T S1^-1 (L1 ye_tail).
    let mut z = ye_tail.to_owned();
    solve_upper_triangular_in_place(l_tail1.transpose(), z.as_mut(), par);
    let coupling: Mat<f64> = x.transpose() * &z;
    let stresslet_correction = correction.filter(|c| c.has_stresslet() && order >= 2);
    let need_grand = (keep_grand || stresslet_correction.is_some()) && order >= 2;
    // The friction itself (force and torque on the fluid per unit velocity) only where the
    // pair corrections are added to it or the grand resistance is kept.
    let friction = if need_grand || correction.is_some() {
        Some(inverse_spd(&mobility_uncorrected)?)
    } else {
        None
    };
    let grand = if need_grand {
        // Strain k on particle p alone: column 5p + k.
        let mut e_full = Mat::<f64>::zeros(nt2, 5 * np);
        for p in 0..np {
            for k in 0..5 {
                block.iter_mut().for_each(|v| *v = 0.0);
                block[index(2, k as i32 - 2, 2)] = 1.0;
                apply_sqrt(&mut block, &sqrt, order);
                scatter(&block, p, &mut e_full, 5 * p + k, tail2);
            }
        }
        solve_lower_triangular_in_place(l_tail2, e_full.as_mut(), par);
        let mut ze = e_full.subrows(nt2 - nt1, nt1).to_owned();
        solve_upper_triangular_in_place(l_tail1.transpose(), ze.as_mut(), par);
        let ue: Mat<f64> = x.transpose() * &ze;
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

    // Rigid velocities that make the particles force- and torque-free in the strains.
    let q: Mat<f64> = &mobility_uncorrected * &coupling;
    let (mobility_raw, corrected_pairs) = match correction {
        None => (mobility_uncorrected, 0),
        Some(c) => {
            let images = match *boundary {
                Boundary::Unbounded => vec![[0.0; 3]],
                Boundary::Periodic { box_length, .. } => {
                    crate::two_body::periodic_images(box_length, c.cutoff())
                }
            };
            let mut corrected = friction.clone().expect("computed with a correction");
            let count = crate::two_body::add_to_friction(c, positions, &images, &mut corrected)?;
            (inverse_spd(&corrected)?, count)
        }
    };
    let mut mobility = vec![0.0; nr * nr];
    for r_ in 0..nr {
        for c in 0..nr {
            mobility[r_ * nr + c] = mobility_raw[(r_, c)] * mobility_unit(r_, c);
        }
    }

    // Full solves of the strain problems, M m~ = Z^(1/2)(c_rig(q) - c_ext): forward on the
    // l <= 2 tail (the right-hand side lives there), backward over everything.
    let mut b_tail: Mat<f64> = -&e;
    {
        let xq: Mat<f64> = &x * &q;
        let mut rows = b_tail.as_mut().subrows_mut(nt2 - nt1, nt1);
        rows += &xq;
    }
    // Forward: L2^-1 b_tail = -ye + [0; L1^-1 X q], as X q lives in the l = 1 rows alone.
    let mut sol = Mat::<f64>::zeros(n, 5);
    let mut fwd: Mat<f64> = -&ye;
    {
        let mut yq: Mat<f64> = &x * &q;
        solve_lower_triangular_in_place(l_tail1, yq.as_mut(), par);
        let mut rows = fwd.as_mut().subrows_mut(nt2 - nt1, nt1);
        rows += &yq;
    }
    sol.as_mut().submatrix_mut(tail2, 0, nt2, 5).copy_from(&fwd);
    solve_upper_triangular_in_place(l_factor.transpose(), sol.as_mut(), par);
    let mut b_full = Mat::<f64>::zeros(n, 5);
    b_full
        .as_mut()
        .submatrix_mut(tail2, 0, nt2, 5)
        .copy_from(&b_tail);
    let residual = if order >= 2 {
        residual_of(&sampled_rows, &sample, &layout, &sol, &b_full)
    } else {
        // No strain at L = 1: check the solve of all particles translating along x instead.
        let ones = Mat::<f64>::from_fn(nr, 1, |r_, _| if r_ % 6 == 0 { 1.0 } else { 0.0 });
        let b1: Mat<f64> = &x * &ones;
        let mut x1 = b1.clone();
        solve_lower_triangular_in_place(l_tail1, x1.as_mut(), par);
        solve_upper_triangular_in_place(l_tail1.transpose(), x1.as_mut(), par);
        residual_of(&sampled_rows, &sample, &layout, &x1, &b1)
    };

    // Stresslets: m = Z^(1/2) x; S_f = (4pi/15) sum_k m_{2k2} Q_k, in units of (20/3) pi.
    let qs = q_tensors();
    let mut stresslets = vec![vec![[0.0; 9]; np]; 5];
    let mut total = 0.0;
    if order >= 2 {
        for (k, per_strain) in stresslets.iter_mut().enumerate() {
            for (p, s_out) in per_strain.iter_mut().enumerate() {
                let mut v: Vec<f64> = (0..nb).map(|qq| sol[(layout.global(p, qq), k)]).collect();
                apply_sqrt(&mut v, &sqrt, order);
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
    }
    // sum_k S:E_k = sum_k m_{2k2}; E_k:E_k = 15/(2 pi); isolated hard sphere: m = -50.
    let mut viscosity_per_particle = (order >= 2).then(|| -total / (5.0 * np as f64 * 50.0));
    if let (Some(c), Some(g)) = (stresslet_correction, &grand) {
        // The strain problem from the grand resistance with the pair corrections of all three
        // blocks: force- and torque-free particles, m = -(ee - ue^T uu^-1 ue) S.
        let images = match *boundary {
            Boundary::Unbounded => vec![[0.0; 3]],
            Boundary::Periodic { box_length, .. } => {
                crate::two_body::periodic_images(box_length, c.cutoff())
            }
        };
        let (mut uu, mut ue, mut ee) = (g.uu.clone(), g.ue.clone(), g.ee.clone());
        crate::two_body::add_to_grand(c, positions, &images, &mut uu, &mut ue, &mut ee)?;
        let llt = uu
            .llt(faer::Side::Lower)
            .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
        let sum = Mat::<f64>::from_fn(5 * np, 5, |r_, k| if r_ % 5 == k { 1.0 } else { 0.0 });
        let ue_s: Mat<f64> = &ue * &sum;
        let schur_s: Mat<f64> =
            &ee * &sum - ue.transpose() * faer::linalg::solvers::Solve::solve(&llt, &ue_s);
        let mut trace = 0.0;
        for (k, per_strain) in stresslets.iter_mut().enumerate() {
            for (p, s_out) in per_strain.iter_mut().enumerate() {
                *s_out = [0.0; 9];
                for (kp, qt) in qs.iter().enumerate() {
                    let mk = -schur_s[(5 * p + kp, k)];
                    for c9 in 0..9 {
                        s_out[c9] += (4.0 * std::f64::consts::PI / 15.0) * mk * qt[c9]
                            / (20.0 * std::f64::consts::PI / 3.0);
                    }
                }
                trace += schur_s[(5 * p + k, k)];
            }
        }
        viscosity_per_particle = Some(trace / (250.0 * np as f64));
    }
    let strains = qs.map(|q| q.map(|v| 2.0 * v));
    let seconds_projection = t2.elapsed().as_secs_f64();
    matrix_pool::give(matrix_pool::Kind::Matrix, data);
    matrix_pool::give(matrix_pool::Kind::Rows, sampled_rows);

    if mobility.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::NonFinite("mobility"));
    }
    if viscosity_per_particle.is_some_and(|v| !v.is_finite()) || !residual.is_finite() {
        return Err(SolveError::NonFinite("stresslet"));
    }
    Ok(Solution {
        n_particles: np,
        order,
        mobility,
        stresslets,
        strains: strains.to_vec(),
        viscosity_per_particle,
        residual,
        condition_estimate,
        seconds_assembly,
        seconds_ewald_setup,
        seconds_factor,
        seconds_projection,
        corrected_pairs,
        grand: if keep_grand { grand } else { None },
    })
}

/// The inverse of a symmetric positive definite matrix, by Cholesky.
fn inverse_spd(a: &Mat<f64>) -> Result<Mat<f64>, SolveError> {
    let llt = a
        .llt(faer::Side::Lower)
        .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
    Ok(faer::linalg::solvers::DenseSolveCore::inverse(&llt))
}

/// The rigid-body mobility `(X^T S1^-1 X)^-1` from the factor `L1` of `S1` (the Schur
/// complement of `M` onto the l = 1 unknowns, ordered particle, slot, rho) and the rigid
/// motions `X` (columns `6p + k`: `U_k`, `6p + 3 + k`: `Omega_k` of particle p).
///
/// In each (particle, slot) triple the rigid motions span two directions, `U = (a0, 0, a2)`
/// and `Omega = (0, b1, 0)`, which `C = (a2, 0, -a0)` completes to a basis `T`. With
/// `B = T^-1 S1 T^-T`, `X^T S1^-1 X` is the rigid block of `B^-1`, whose inverse is the Schur
/// complement `B_RR - B_RC B_CC^-1 B_CR`: a 3N x 3N factorization instead of a 9N-row
/// triangular solve, a product and a 6N x 6N inversion.
fn rigid_mobility(
    l1: MatRef<'_, f64>,
    x: &Mat<f64>,
    np: usize,
    par: Par,
) -> Result<Mat<f64>, SolveError> {
    use faer::linalg::matmul::triangular::{BlockStructure, matmul};
    let nt = l1.nrows();
    debug_assert_eq!(nt, 9 * np);
    let mut s1 = Mat::<f64>::zeros(nt, nt);
    matmul(
        s1.as_mut(),
        BlockStructure::TriangularLower,
        faer::Accum::Replace,
        l1,
        BlockStructure::TriangularLower,
        l1.transpose(),
        BlockStructure::TriangularUpper,
        1.0,
        par,
    );
    // Row of the (particle, slot, rho) unknown in the l = 1 section.
    let row = |p: usize, k: usize, rho: usize| 9 * p + 3 * (CARTESIAN_SLOTS[k] + 1) as usize + rho;
    // The basis of one triple, the same for all (particle, slot): read off X.
    let (a0, a2, b1) = (
        x[(row(0, 0, 0), 0)],
        x[(row(0, 0, 2), 0)],
        x[(row(0, 0, 1), 3)],
    );
    let norm = a0 * a0 + a2 * a2;
    if !(norm > 0.0 && b1 != 0.0) {
        return Err(SolveError::NonFinite("rigid-motion basis"));
    }
    // T^-1 = [[a0, 0, a2] / norm, [0, 1 / b1, 0], [a2, 0, -a0] / norm].
    let ti = [
        [a0 / norm, 0.0, a2 / norm],
        [0.0, 1.0 / b1, 0.0],
        [a2 / norm, 0.0, -a0 / norm],
    ];
    // B = T^-1 S1 T^-T triple by triple, from the lower triangle of S1, sorted straight into
    // its rigid and complement blocks.
    let (nr, nc) = (6 * np, 3 * np);
    let mut b_rr = Mat::<f64>::zeros(nr, nr);
    let mut b_cr = Mat::<f64>::zeros(nc, nr);
    let mut b_cc = Mat::<f64>::zeros(nc, nc);
    // Triple g = 3p + slot + 1 holds Cartesian direction cart[slot + 1] of particle p; its
    // three roles are U (rigid 6p + k), Omega (rigid 6p + 3 + k) and C (complement 3p + k).
    let mut cart = [0usize; 3];
    for (k, &slot) in CARTESIAN_SLOTS.iter().enumerate() {
        cart[(slot + 1) as usize] = k;
    }
    let roles = |g: usize| {
        let (p, k) = (g / 3, cart[g % 3]);
        (6 * p + k, 6 * p + 3 + k, 3 * p + k)
    };
    let ng = nt / 3;
    for h in 0..ng {
        let cols = [
            s1.col_as_slice(3 * h),
            s1.col_as_slice(3 * h + 1),
            s1.col_as_slice(3 * h + 2),
        ];
        let (hu, ho, hc) = roles(h);
        for g in h..ng {
            let mut blk = [[0.0; 3]; 3];
            for (i, row) in blk.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    // In a diagonal triple the upper elements come from the lower ones.
                    *v = if g == h && i < j {
                        cols[i][3 * g + j]
                    } else {
                        cols[j][3 * g + i]
                    };
                }
            }
            // T^-1 blk T^-T.
            let mut tmp = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    tmp[i][j] = ti[i][0] * blk[0][j] + ti[i][1] * blk[1][j] + ti[i][2] * blk[2][j];
                }
            }
            let mut bb = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    bb[i][j] = tmp[i][0] * ti[j][0] + tmp[i][1] * ti[j][1] + tmp[i][2] * ti[j][2];
                }
            }
            let (gu, go, gc) = roles(g);
            let (gr, hr) = ([gu, go], [hu, ho]);
            for i in 0..2 {
                for j in 0..2 {
                    b_rr[(gr[i], hr[j])] = bb[i][j];
                    b_rr[(hr[j], gr[i])] = bb[i][j];
                }
                b_cr[(gc, hr[i])] = bb[2][i];
                b_cr[(hc, gr[i])] = bb[i][2];
            }
            b_cc[(gc, hc)] = bb[2][2];
            b_cc[(hc, gc)] = bb[2][2];
        }
    }
    let llt = b_cc
        .llt(faer::Side::Lower)
        .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
    let w: Mat<f64> = faer::linalg::solvers::Solve::solve(&llt, &b_cr);
    Ok(&b_rr - b_cr.transpose() * &w)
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
    // Writes the column-major block (i, j) of M (i == j: the particle's diagonal block).
    let write = |i: usize, j: usize, blk: Option<&[f64]>| {
        #[allow(clippy::redundant_locals)]
        let (ptr, rows_ptr) = (ptr, rows_ptr);
        let (si, sj) = (slot[i], slot[j]);
        for c in 0..nb {
            let gc = layout.global(j, c);
            for q in 0..nb {
                let gr = layout.global(i, q);
                let mut v = blk.map_or(0.0, |b| b[c * nb + q]);
                if gr == gc {
                    v += 1.0;
                }
                // SAFETY: the indices are in bounds; an element of M belongs to one unordered
                // particle pair, and a sampled row element (row of one particle, column of
                // another) to one ordered pair, each handled by one task alone. In a
                // diagonal block only the lower half is written to M.
                unsafe {
                    if gr >= gc {
                        *ptr.0.add(gc * ld + gr) = v;
                    } else if i != j {
                        *ptr.0.add(gr * ld + gc) = v;
                    }
                    if si != usize::MAX {
                        *rows_ptr.0.add(gc * rows_stride + si * nb + q) = v;
                    }
                    if sj != usize::MAX && i != j {
                        *rows_ptr.0.add(gr * rows_stride + sj * nb + c) = v;
                    }
                }
            }
        }
    };
    let self_block = op.self_block();
    (0..np)
        .into_par_iter()
        .for_each(|p| write(p, p, self_block.as_deref()));
    match &op.green {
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
            pairs.par_chunks(PAIR_BATCH).for_each_init(
                || {
                    (
                        PairScratch::default(),
                        Mat::<f64>::zeros(0, 0),
                        vec![0.0; nb * nb],
                    )
                },
                |(scratch, kernels, blk), batch| {
                    let seps: Vec<[f64; 3]> = batch
                        .iter()
                        .map(|&(i, j)| op.separation(positions[i], positions[j]))
                        .collect();
                    setup.pair_kernels(phases, batch, &seps, scratch, kernels);
                    for (p, &(i, j)) in batch.iter().enumerate() {
                        plan.apply(kernels.col_as_slice(p), blk);
                        write(i, j, Some(blk));
                    }
                },
            );
        }
    }
    rows
}

/// `max_k |M x_k - b_k| / |b_k|` over the rows of the sampled particles ([`residual_sample`]),
/// with those rows of `M` kept from before the factorization: this checks the factor and the
/// solves against the matrix that was assembled, at the cost of a thin product.
fn residual_of(rows: &[f64], sample: &[usize], layout: &Layout, x: &Mat<f64>, b: &Mat<f64>) -> f64 {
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
