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
    /// Row `rho = 0`, column `rho = 2`, and the transposed element: equal for `Z0^(1/2)`
    /// itself, not for the rotated l = 1 block of [`rigid_motion_basis`].
    pub s02: f64,
    pub s20: f64,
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
                s20: z.z02 / t,
                s22: (z.z22 + det) / t,
                s11: z.z11.sqrt(),
            }
        })
        .collect())
}

/// `Q^T Z^(1/2)` with `Q` a rotation of the `rho = 0, 2` plane of order 1 (every other block
/// as it was), chosen so that `Q^T Z^(1/2)` takes the unit translation `c_{1m2}` to a multiple
/// of `rho = 2` alone: `Q`'s columns are the direction `u = (s02, s22)` of `Z^(1/2) c_{1m2}` and
/// its orthogonal complement `(s22, -s02)`. In the unknowns `m' = Q^T m` the system matrix
/// `Q^T M Q = I + (Q^T Z^(1/2)) G (Q^T Z^(1/2))^T` keeps its unit diagonal and its condition,
/// and each rigid motion (a translation at `rho = 2`, a rotation at `rho = 1`) is one unknown.
pub(crate) fn rigid_motion_basis(s: &[SqrtBlock]) -> Result<Vec<SqrtBlock>, SolveError> {
    let mut out = s.to_vec();
    let b = s[0];
    let n = b.s02.hypot(b.s22);
    if !(n > 0.0 && n.is_finite()) {
        return Err(SolveError::NonFinite("rigid-motion basis"));
    }
    let det = b.s00 * b.s22 - b.s02 * b.s20;
    out[0] = SqrtBlock {
        // Row rho = 0: (s22, -s02) / n times Z^(1/2); row rho = 2: (s02, s22) / n times it
        // (rho = 1 is untouched).
        s00: det / n,
        s02: 0.0, // (s22 s02 - s02 s22) / n
        s20: (b.s02 * b.s00 + b.s22 * b.s20) / n,
        s22: n,
        s11: b.s11,
    };
    Ok(out)
}

/// Applies `Z^(1/2)` (or the turned `Q^T Z^(1/2)`) to one particle's block of a vector (in
/// place).
pub(crate) fn apply_sqrt(v: &mut [f64], s: &[SqrtBlock], order: usize) {
    for l in 1..=order {
        let b = s[l - 1];
        for m in -(l as i32)..=(l as i32) {
            let (i0, i1, i2) = (index(l, m, 0), index(l, m, 1), index(l, m, 2));
            let (a, c) = (v[i0], v[i2]);
            v[i0] = b.s00 * a + b.s02 * c;
            v[i2] = b.s20 * a + b.s22 * c;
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
            out[i2] = [Some((i0, b.s20)), Some((i2, b.s22))];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::single_particle::CoreShell;

    /// The 2x2 `(rho = 0, 2)` block of order 1 as a matrix.
    fn block(b: &SqrtBlock) -> [[f64; 2]; 2] {
        [[b.s00, b.s02], [b.s20, b.s22]]
    }

    #[test]
    fn the_turned_root_is_a_rotation_of_the_root_that_isolates_the_translation() {
        for (gamma, y) in [(0.0, 10.0), (0.9, 20.0), (1.0, f64::INFINITY), (0.6, 0.5)] {
            let coefficients = CoreShell::new(gamma, y).unwrap().coefficients(3).unwrap();
            let s = sqrt_blocks(&coefficients, 3).unwrap();
            let t = rigid_motion_basis(&s).unwrap();
            // Orders above 1 untouched.
            for l in 1..3 {
                assert_eq!(block(&s[l]), block(&t[l]));
            }
            // (Q^T S)^T (Q^T S) = S^2 = Z0 for an orthogonal Q.
            let (a, b) = (block(&s[0]), block(&t[0]));
            let z0 = coefficients.orders[0].z0_block();
            let z = [[z0.z00, z0.z02], [z0.z02, z0.z22]];
            for i in 0..2 {
                for j in 0..2 {
                    let bb = b[0][i] * b[0][j] + b[1][i] * b[1][j];
                    let aa = a[0][i] * a[0][j] + a[1][i] * a[1][j];
                    let scale = z[0][0].abs() + z[1][1].abs();
                    assert!(
                        (bb - z[i][j]).abs() < 1e-13 * scale,
                        "{gamma} {y}: {bb} {}",
                        z[i][j]
                    );
                    assert!((aa - z[i][j]).abs() < 1e-13 * scale);
                }
            }
            // A unit translation (rho = 2) has no rho = 0 part after turning.
            let mut v = vec![0.0; super::super::basis::block_size(3)];
            v[index(1, 0, 2)] = 1.0;
            apply_sqrt(&mut v, &t, 3);
            assert_eq!(v[index(1, 0, 0)], 0.0);
            assert!(v[index(1, 0, 2)] > 0.0);
            assert_eq!(t[0].s11, s[0].s11);
        }
    }
}
