//! The global ordering of the solver's unknowns and where each element of `M` is stored.

use crate::multipole::basis::{CARTESIAN_SLOTS, block_size, has_stresslets, index, order_size};

/// Global ordering of the unknowns: orders descending (`l = L` first, `l = 1` last), then
/// particle, then `(m, rho)`; except that order 1, in the turned basis of
/// `rigid_motion_basis`, holds first the 3N complement unknowns (`rho = 0`, particle `p`,
/// Cartesian `k`: row `3p + k` of the section) and then the 6N rigid motions (`U_k` at
/// `3N + 6p + k`, `Omega_k` at `3N + 6p + 3 + k`). With the rigid motions last, the trailing
/// `6N x 6N` block `L_R` of the factor gives the mobility itself: `X^T M^-1 X` is the rigid
/// block of `M^-1`, which is `(L_R L_R^T)^-1`. With the strain unknowns (l = 2) just before
/// order 1, the strains' right-hand sides live in the trailing rows, so `L^-1` applied to them
/// only needs the trailing triangle of the factor.
pub(super) struct Layout {
    pub(super) np: usize,
    pub(super) nb: usize,
    /// For each local index (particle-major layout of `basis::index`): its global row is
    /// `base + p * width`.
    pub(super) base: Vec<usize>,
    pub(super) width: Vec<usize>,
    /// First global row of the run of rows the local index belongs to (the rows
    /// `base + p * width` of all particles).
    pub(super) run: Vec<usize>,
    /// First global row of section l (index l; entry 0 unused).
    pub(super) section: Vec<usize>,
    /// Rows stored after the `n` unknowns: the strain fields (5 at order >= 2), which the
    /// Cholesky of the bordered matrix turns into `L^-1 E`.
    pub(super) border: usize,
}

impl Layout {
    pub(super) fn new(np: usize, order: usize) -> Self {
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
    pub(super) fn pair_destinations(&self, ld: usize) -> Vec<[usize; 3]> {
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
    pub(super) fn rigid_start(&self) -> usize {
        self.section[1] + 3 * self.np
    }
    pub(super) fn n(&self) -> usize {
        self.np * self.nb
    }
    /// Rows (and columns) of the stored matrix: the unknowns and the border.
    pub(super) fn stored(&self) -> usize {
        self.n() + self.border
    }
    /// Column stride of the stored matrix: `n` rounded up to 8 mod 64 elements. A stride of a
    /// multiple of 512 bytes maps the rows of a column block onto few cache sets; measured on
    /// the 2-core machine, the padding makes the Cholesky of n = 1536 about 20 % faster (as
    /// fast as faer's own padded matrices).
    pub(super) fn leading_dimension(&self) -> usize {
        let mut ld = self.stored().next_multiple_of(8);
        while ld % 64 != 8 {
            ld += 8;
        }
        ld
    }
    pub(super) fn global(&self, p: usize, local: usize) -> usize {
        self.base[local] + p * self.width[local]
    }
    /// First global row of the order-`l` section.
    pub(super) fn start_of(&self, l: usize) -> usize {
        self.section[l]
    }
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
