//! Assembly of `M = I + Z^(1/2) G Z^(1/2)` (lower triangle) from the pair blocks, in free
//! space or from the periodic tables, in parallel over particle pairs.

use faer::Mat;
use rayon::prelude::*;
use std::sync::Arc;

use super::layout::Layout;
use crate::multipole::basis::block_size;
use crate::multipole::displacement::green_real;
use crate::multipole::matrix_pool;
use crate::multipole::periodic_setup::{PairScratch, PeriodicSetup, Phases, SparsePlan};
use crate::multipole::scaling::{SqrtBlock, apply_sqrt};

/// Where the blocks of `Z^(1/2) G Z^(1/2)` come from.
pub(super) enum Green {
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
pub(super) struct Operator<'a> {
    pub(super) sqrt: &'a [SqrtBlock],
    pub(super) order: usize,
    pub(super) green: Green,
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

/// Raw pointer to the matrix storage for the parallel assembly, where every task writes a
/// disjoint set of elements (each unordered pair of unknowns belongs to exactly one particle
/// pair), so no element is written twice.
#[derive(Clone, Copy)]
struct SharedMut(*mut f64);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// Assembles `M = I + Z^(1/2) G Z^(1/2)` into `data`: every element of the lower triangle,
/// column-major, each at (max, min) of its global row and column (M is symmetric; the upper
/// triangle is left as it was). Returns the full rows of the `sample` particles, one per
/// unknown of each (column-major, `sample.len() nb x n`, from [`matrix_pool`]).
pub(super) fn assemble(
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
        } => periodic_pairs(
            positions,
            op,
            (setup, plan, phases),
            layout,
            ptr,
            &write_rows,
        ),
    };
    rayon::join(diagonal, pairs);
    rows
}

/// The periodic pair blocks of [`assemble`], a batch of pairs at a time (the reciprocal sums
/// as matrix products, the kernel-to-block plan applied to the whole batch), written into the
/// lower triangle at `ptr` and, for the sampled particles, by `write_rows`.
fn periodic_pairs(
    positions: &[[f64; 3]],
    op: &Operator<'_>,
    (setup, plan, phases): (&PeriodicSetup, &SparsePlan, &Phases),
    layout: &Layout,
    ptr: SharedMut,
    write_rows: &(impl Fn(usize, usize, &[f64], usize) + Sync),
) {
    let (np, nb) = (layout.np, layout.nb);
    let ld = layout.leading_dimension();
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
