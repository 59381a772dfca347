//! The symmetric square root `Z0^(1/2)` of the single-particle friction operator, per order:
//! both the N-body solver and the coaxial pair solver work with the symmetrized system
//! `I + Z0^(1/2) G Z0^(1/2)`.

use super::basis::index;
use super::error::SolveError;
use crate::single_particle::Coefficients;

/// The symmetric square root of one order's Z0 block, in the same layout as `Z0Block`: the
/// `rho = 0, 2` pair mixes (`s00`, `s02`, `s22`), `rho = 1` is alone (`s11`). It does not
/// depend on `m`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SqrtBlock {
    pub s00: f64,
    pub s02: f64,
    pub s22: f64,
    pub s11: f64,
}

/// The square-root blocks of orders `1..=order`.
pub(crate) fn sqrt_blocks(
    coefficients: &Coefficients,
    order: usize,
) -> Result<Vec<SqrtBlock>, SolveError> {
    if coefficients.orders.len() < order {
        return Err(SolveError::MissingOrders(order));
    }
    Ok(coefficients.orders[..order]
        .iter()
        .map(|c| {
            let z = c.z0_block();
            // sqrt of a 2x2 SPD matrix A: (A + sqrt(det) I) / sqrt(tr A + 2 sqrt(det)).
            let det = (z.z00 * z.z22 - z.z02 * z.z02).max(0.0).sqrt();
            let t = (z.z00 + z.z22 + 2.0 * det).sqrt();
            SqrtBlock {
                s00: (z.z00 + det) / t,
                s02: z.z02 / t,
                s22: (z.z22 + det) / t,
                s11: z.z11.sqrt(),
            }
        })
        .collect())
}

/// Applies `Z^(1/2)` to one particle's block of a vector (in place).
pub(crate) fn apply_sqrt(v: &mut [f64], s: &[SqrtBlock], order: usize) {
    for l in 1..=order {
        let b = s[l - 1];
        for m in -(l as i32)..=(l as i32) {
            let (i0, i1, i2) = (index(l, m, 0), index(l, m, 1), index(l, m, 2));
            let (a, c) = (v[i0], v[i2]);
            v[i0] = b.s00 * a + b.s02 * c;
            v[i2] = b.s02 * a + b.s22 * c;
            v[i1] *= b.s11;
        }
    }
}

/// For each slot `q` of one particle's block, the slots `q'` with `Z^(1/2)_{q q'} != 0` and
/// those values: the matrix that [`apply_sqrt`] applies, as a sparse list.
pub(crate) fn sqrt_partners(s: &[SqrtBlock], order: usize) -> Vec<[Option<(usize, f64)>; 2]> {
    let mut out = vec![[None; 2]; super::basis::block_size(order)];
    for l in 1..=order {
        let b = s[l - 1];
        for m in -(l as i32)..=(l as i32) {
            let (i0, i1, i2) = (index(l, m, 0), index(l, m, 1), index(l, m, 2));
            out[i0] = [Some((i0, b.s00)), Some((i2, b.s02))];
            out[i1] = [Some((i1, b.s11)), None];
            out[i2] = [Some((i0, b.s02)), Some((i2, b.s22))];
        }
    }
    out
}
