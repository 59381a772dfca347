//! Two particles on the z axis, solved block by block in the azimuthal index.
//!
//! Two spheres on a common axis are invariant under rotations about it, so the coaxial
//! translation conserves `m` ([`super::coaxial`]) and the symmetrized multipole system
//! `M = I + Z0^(1/2) G Z0^(1/2)` of the pair splits into independent blocks, one per `|m|`
//! (in the real basis the slots `+m` and `-m` of one `|m|` stay coupled: the toroidal family
//! turns a cosine into a sine). Forces and torques live in the `l = 1` slots (`|m| <= 1`),
//! stresslets in the `l = 2` ones (`|m| <= 2`), so only `|m| = 0, 1, 2` are solved: at order
//! `L`, blocks of `6 L`, `12 L` and `12 (L - 1)` unknowns instead of one of `6 L (L + 2)`.
//!
//! **All orders from one factorization.** The unknowns of a block are ordered by `l` first
//! (then particle, slot, `rho`). The order-`L` system is then the leading principal submatrix
//! of the order-`L_max` one, its Cholesky factor the leading block of the big factor, and
//! the right-hand sides (rigid motions at `l = 1`, strains at `l = 2`) sit in the leading rows,
//! so the forward substitution's first rows are those of the order-`L` problem. The grand
//! resistance at order `L` is the sum over those rows, `Y_L^T Y_L` with `Y = L^-1 Z0^(1/2) C`:
//! one factorization yields every order `1..=L_max`.
//!
//! Same conventions and units as [`super::solver`] (`dense_pair_grand_resistance` there is
//! the dense reference that the tests compare against): particle 1 at the origin, particle 2 at
//! `+s e_z`; the grand resistance is ordered `(U1, Omega1, U2, Omega2, E1, E2)`, 22 x 22, the
//! friction physical (force and torque on the fluid per unit velocity), strain slot `k` the
//! unit incident field `c_{2k2} = 1`.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltError, LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par};

use super::basis::{
    CARTESIAN_SLOTS, STRESSLET_MIN_ORDER, bar, has_stresslets, mobility_unit, pairing, real_map,
};
use super::coaxial;
use super::error::{OVERLAP_TOLERANCE, SolveError};
use super::scaling::{SqrtBlock, sqrt_blocks};
use crate::single_particle::Coefficients;

/// Highest order of the coaxial pair solve. The limit is numerical range, not cost: the
/// translation coefficients carry `s^-(l + l' + 1)` times binomials of `l + l'`.
pub const MAX_PAIR_ORDER: usize = 60;

/// Side of the pair grand resistance `(U1, Omega1, U2, Omega2, E1, E2)`.
pub const GRAND: usize = 22;

/// The grand resistance of a coaxial pair at every order `1..=max_order` (order 1 has no strain
/// unknowns: its strain rows and columns are zero).
#[derive(Clone, Debug)]
pub struct CoaxialPair {
    /// Row-major 22 x 22 per order, `grand[L - 1]`.
    grand: Vec<Vec<f64>>,
}

/// One unknown of a block: order, particle, real slot, family.
#[derive(Clone, Copy)]
struct Unknown {
    l: usize,
    p: usize,
    slot: i32,
    rho: usize,
}

/// The complex `m` values a real slot combines (`{slot, -slot}`, or `{0}`).
fn partners(slot: i32) -> &'static [i32] {
    // Only |slot| <= 2 occurs here.
    const P: [[i32; 2]; 5] = [[-2, 2], [-1, 1], [0, 0], [1, -1], [2, -2]];
    if slot == 0 {
        &P[2][..1]
    } else {
        &P[(slot + 2) as usize][..]
    }
}

/// `Z0^(1/2)` of order `l` as a 3 x 3 matrix over `rho`.
fn sqrt_matrix(b: &SqrtBlock) -> [[f64; 3]; 3] {
    [[b.s00, 0.0, b.s02], [0.0, b.s11, 0.0], [b.s20, 0.0, b.s22]]
}

impl CoaxialPair {
    /// Solves the pair at centre distance `s` (units of b) for every order up to `max_order`.
    /// `coefficients` must reach `max_order`. A pair closer than contact (beyond the rounding
    /// tolerance of the configuration files) is refused.
    pub fn solve(
        coefficients: &Coefficients,
        s: f64,
        max_order: usize,
    ) -> Result<Self, SolveError> {
        let _span = tracing::trace_span!("coaxial_pair", s, max_order).entered();
        if max_order == 0 || max_order > MAX_PAIR_ORDER {
            return Err(SolveError::InvalidOrder {
                got: max_order,
                max: MAX_PAIR_ORDER,
            });
        }
        if !s.is_finite() {
            return Err(SolveError::NonFinitePosition(1));
        }
        if s < 2.0 - OVERLAP_TOLERANCE {
            return Err(SolveError::Overlap {
                i: 0,
                j: 1,
                distance: s,
            });
        }
        let sqrt = sqrt_blocks(coefficients, max_order)?;
        let mut grand = vec![vec![0.0; GRAND * GRAND]; max_order];
        for mu in 0..=2usize.min(max_order) {
            solve_block(&sqrt, s, max_order, mu, &mut grand)?;
        }
        if grand.iter().flatten().any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite("pair grand resistance"));
        }
        Ok(CoaxialPair { grand })
    }

    fn check(&self, order: usize) -> Result<&[f64], SolveError> {
        if order == 0 || order > self.grand.len() {
            return Err(SolveError::InvalidOrder {
                got: order,
                max: self.grand.len(),
            });
        }
        Ok(&self.grand[order - 1])
    }

    /// The 22 x 22 grand resistance at `order` (2..=max_order; order 1 has no strain problem).
    pub fn grand_resistance(&self, order: usize) -> Result<Mat<f64>, SolveError> {
        if !has_stresslets(order) {
            return Err(SolveError::InvalidOrder {
                got: order,
                max: self.grand.len(),
            });
        }
        let g = self.check(order)?;
        Ok(Mat::from_fn(GRAND, GRAND, |i, j| g[i * GRAND + j]))
    }

    /// The 12 x 12 rigid-body friction at `order` (physical units, solver ordering).
    pub fn friction(&self, order: usize) -> Result<Mat<f64>, SolveError> {
        let g = self.check(order)?;
        Ok(Mat::from_fn(12, 12, |i, j| g[i * GRAND + j]))
    }

    /// The 12 x 12 mobility at `order`, in the solver's units (tt and tr/rt in
    /// `1/(6 pi eta0 b)` and `1/(6 pi eta0 b^2)`, rr in `1/(8 pi eta0 b^3)`), row-major: the
    /// inverse of [`CoaxialPair::friction`], as [`super::solver::Solution::mobility`].
    pub fn mobility(&self, order: usize) -> Result<[[f64; 12]; 12], SolveError> {
        let friction = self.friction(order)?;
        let llt = friction
            .llt(faer::Side::Lower)
            .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
        let inv: Mat<f64> = faer::linalg::solvers::DenseSolveCore::inverse(&llt);
        let mut out = [[0.0; 12]; 12];
        for (r, row) in out.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = inv[(r, c)] * mobility_unit(r, c);
            }
        }
        if out.iter().flatten().any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite("pair mobility"));
        }
        Ok(out)
    }
}

/// Solves the `|m| = mu` block at every order and adds its share to `grand[L - 1]`.
fn solve_block(
    sqrt: &[SqrtBlock],
    s: f64,
    max_order: usize,
    mu: usize,
    grand: &mut [Vec<f64>],
) -> Result<(), SolveError> {
    let lmin = mu.max(1);
    if lmin > max_order {
        return Ok(());
    }
    let slots: &[i32] = if mu == 0 {
        &[0]
    } else {
        &[mu as i32, -(mu as i32)]
    };
    let mut unknowns = Vec::new();
    // One past the last row of each order's section (index l - lmin).
    let mut section_end = Vec::new();
    for l in lmin..=max_order {
        for p in 0..2 {
            for &slot in slots {
                for rho in 0..3 {
                    unknowns.push(Unknown { l, p, slot, rho });
                }
            }
        }
        section_end.push(unknowns.len());
    }
    let n = unknowns.len();
    let mut m = block_matrix(sqrt, s, max_order, mu, &unknowns);
    let (columns, mut b) = block_rhs(sqrt, max_order, mu, slots, &unknowns, &section_end);

    let par = Par::Seq;
    {
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Default::default()));
        let stack = MemStack::new(&mut mem);
        cholesky_in_place(
            m.as_mut(),
            LltRegularization::default(),
            par,
            stack,
            Default::default(),
        )
        .map_err(|LltError::NonPositivePivot { index }| {
            SolveError::NotPositiveDefinite { pivot: index }
        })?;
    }
    solve_lower_triangular_in_place(m.as_ref(), b.as_mut(), par);

    add_block_to_grand(&b, &columns, &section_end, lmin, grand);
    Ok(())
}

/// `M = I + Z^(1/2) G Z^(1/2)` of the `|m| = mu` block over `unknowns`, column-major.
fn block_matrix(
    sqrt: &[SqrtBlock],
    s: f64,
    max_order: usize,
    mu: usize,
    unknowns: &[Unknown],
) -> Mat<f64> {
    let n = unknowns.len();
    // The scalar coaxial coefficients T_{l;l'}(m; s) of this block's m = +-mu, l = 0..=L
    // (l - 1 enters the (2, 0) element), tabulated once: they are the costly part.
    let width = max_order + 1;
    let scalars: Vec<Vec<f64>> = [mu as i32, -(mu as i32)]
        .iter()
        .map(|&m| {
            (0..width * width)
                .map(|k| coaxial::scalar(k / width, k % width, m, s))
                .collect()
        })
        .collect();
    let scalar = |l: usize, lp: usize, m: i32| scalars[usize::from(m < 0)][l * width + lp];

    // The real-basis Green operator from particle 1 (source, at the origin) to particle 2
    // (target, at +s z), `G(R = +s z)`, between the unknowns of this block: the complex
    // coaxial operator is diagonal in m, so `conj(U) G U^T` only sums over the shared m.
    let green = |t: Unknown, c: Unknown| -> f64 {
        let mut acc = 0.0;
        for &m in partners(t.slot) {
            if !partners(c.slot).contains(&m) {
                continue;
            }
            let u = real_map(t.slot, m).conj() * real_map(c.slot, m);
            let sbar = bar(c.rho);
            // t.l >= 1, and the table starts at l = 0 for the (2, 0) element's T_{l-1}.
            let g = coaxial::element_from_scalars(
                t.l,
                t.rho,
                c.l,
                sbar,
                m,
                s,
                scalar(t.l, c.l, m),
                scalar(t.l - 1, c.l, m),
            ) / pairing(c.l, sbar);
            acc += (u * g).re;
        }
        acc
    };

    // M = I + Z^(1/2) G Z^(1/2), column-major; the only off-diagonal particle block is
    // (2, 1) and its transpose. Rows/columns grouped in triples (l, p, slot, rho = 0..3).
    let mut m = Mat::<f64>::identity(n, n);
    let mut raw = [[0.0; 3]; 3];
    for ct in (0..n).step_by(3) {
        let c = unknowns[ct];
        if c.p != 0 {
            continue;
        }
        let zc = sqrt_matrix(&sqrt[c.l - 1]);
        for rt in (0..n).step_by(3) {
            let t = unknowns[rt];
            if t.p != 1 {
                continue;
            }
            let zt = sqrt_matrix(&sqrt[t.l - 1]);
            for (a, row) in raw.iter_mut().enumerate() {
                for (b, v) in row.iter_mut().enumerate() {
                    *v = green(Unknown { rho: a, ..t }, Unknown { rho: b, ..c });
                }
            }
            // zt * raw * zc
            for a in 0..3 {
                for b in 0..3 {
                    let mut acc = 0.0;
                    for (x, ztx) in zt[a].iter().enumerate() {
                        if *ztx == 0.0 {
                            continue;
                        }
                        for (y, zcy) in zc.iter().enumerate() {
                            acc += ztx * raw[x][y] * zcy[b];
                        }
                    }
                    m[(rt + a, ct + b)] = acc;
                    m[(ct + b, rt + a)] = acc;
                }
            }
        }
    }
    m
}

/// The columns of the grand resistance that live in the `|m| = mu` block, and their
/// right-hand sides `Z^(1/2) c` over `unknowns` (`section_end`: one past each order's rows).
fn block_rhs(
    sqrt: &[SqrtBlock],
    max_order: usize,
    mu: usize,
    slots: &[i32],
    unknowns: &[Unknown],
    section_end: &[usize],
) -> (Vec<usize>, Mat<f64>) {
    let (n, lmin) = (unknowns.len(), mu.max(1));
    let per_particle = 3 * slots.len();
    // Right-hand sides Z^(1/2) c of the columns of the grand resistance that live in this
    // block: U (rho = 2) and Omega (rho = 1) at l = 1, strains (rho = 2) at l = 2.
    let unit = (4.0 * std::f64::consts::PI / 3.0).sqrt();
    let mut rhs: Vec<(usize, usize, i32, usize, usize, f64)> = Vec::new(); // (column, l, slot, p, rho, value)
    for p in 0..2 {
        for (k, &slot) in CARTESIAN_SLOTS.iter().enumerate() {
            if slot.unsigned_abs() as usize == mu {
                rhs.push((6 * p + k, 1, slot, p, 2, unit));
                rhs.push((6 * p + 3 + k, 1, slot, p, 1, -unit));
            }
        }
        if has_stresslets(max_order) {
            for k in 0..5 {
                let slot = k as i32 - 2;
                if slot.unsigned_abs() as usize == mu {
                    rhs.push((12 + 5 * p + k, 2, slot, p, 2, 1.0));
                }
            }
        }
    }
    let columns: Vec<usize> = rhs.iter().map(|r| r.0).collect();
    let mut b = Mat::<f64>::zeros(n, rhs.len());
    for (col, &(_, l, slot, p, rho, value)) in rhs.iter().enumerate() {
        let section_start = if l > lmin {
            section_end[l - lmin - 1]
        } else {
            0
        };
        let slot_pos = slots
            .iter()
            .position(|&x| x == slot)
            .expect("slot of this block");
        let base = section_start + p * per_particle + 3 * slot_pos;
        debug_assert!(
            unknowns[base].l == l && unknowns[base].p == p && unknowns[base].slot == slot
        );
        let z = sqrt_matrix(&sqrt[l - 1]);
        for a in 0..3 {
            b[(base + a, col)] = z[a][rho] * value;
        }
    }
    (columns, b)
}

/// Adds the block's share to `grand[L - 1]` at every order `L`: the sum over the rows of
/// orders `<= L` of `y_r^T y_r`, `y = L^-1 b` (`section_end`: one past each order's rows).
fn add_block_to_grand(
    b: &Mat<f64>,
    columns: &[usize],
    section_end: &[usize],
    lmin: usize,
    grand: &mut [Vec<f64>],
) {
    let nc = columns.len();
    let mut acc = vec![0.0; nc * nc];
    let mut row = 0;
    for (k, &end) in section_end.iter().enumerate() {
        while row < end {
            for i in 0..nc {
                let yi = b[(row, i)];
                if yi == 0.0 {
                    continue;
                }
                for j in 0..nc {
                    acc[i * nc + j] += yi * b[(row, j)];
                }
            }
            row += 1;
        }
        let order = lmin + k;
        let g = &mut grand[order - 1];
        for i in 0..nc {
            for j in 0..nc {
                g[columns[i] * GRAND + columns[j]] += acc[i * nc + j];
            }
        }
    }
}

/// The grand resistance of two particles, the second at `+s e_z` from the first, at `order`
/// (at least 2), ordered `(U1, Omega1, U2, Omega2, E1, E2)` (22 x 22).
pub fn pair_grand_resistance(
    coefficients: &Coefficients,
    s: f64,
    order: usize,
) -> Result<Mat<f64>, SolveError> {
    let order = order.max(STRESSLET_MIN_ORDER);
    CoaxialPair::solve(coefficients, s, order)?.grand_resistance(order)
}
