//! The periodic operator at assembly speed: what depends on the box alone is computed once per
//! (box edge, order, tolerance) and shared by every configuration, thread and solve of the
//! process ([`cache::shared_setup`]); what depends on the positions is evaluated for many pairs at once.
//!
//! Three facts make the pair blocks cheap (the reference, pair by pair, is [`Ewald`]):
//!
//! * **Half the kernels.** The lattice kernels are sums of real-argument solid harmonics times
//!   radial functions, so `K_{N,-M} = (-1)^M conj(K_{NM})`: the `2N + 1` real numbers
//!   `Re K_{N0}, Re K_{N1}, Im K_{N1}, ..`, `M >= 0`, carry every kernel ([`KernelCoords`]).
//! * **The reciprocal sum of many pairs is one matrix product.** Per pair and wave vector only
//!   `cos k.(R_i - R_j)` (even N) or `sin k.(R_i - R_j)` (odd N) depends on the positions,
//!   so the reciprocal kernels of a batch of pairs are `W_even^T P_cos` and `W_odd^T P_sin`,
//!   with the box-only weights `W` and the phases built from per-particle `cos k.R_i`,
//!   `sin k.R_i`.
//! * **The rest is a fixed sparse linear map.** From the kernels to the scaled real block
//!   `Z0^(1/2) G Z0^(1/2)` the chain (Clebsch–Gordan sums, `G = S P^-1 J`, the real basis, the
//!   scaling, the constant `C / V`) is linear with a few non-zeros per element, so it is
//!   tabulated once ([`SparsePlan`]), composed term by term from the Clebsch–Gordan plan
//!   (tested against the chain applied to every unit kernel vector), and the scaling folded
//!   in once per solve.
//!
//! The real-space images are the same images, summed in the same order, as [`Ewald::kernels`];
//! results agree with the pair-by-pair reference to rounding (tested).

pub mod cache;
mod plan;

use faer::{Accum, Mat, Par};
use num_complex::Complex64;

use super::periodic::Ewald;
use super::real_space::{ImageBatch, RealSpaceTables};
use plan::green_plan;
pub use plan::{KernelCoords, SparsePlan};

/// Everything of the periodic operator that depends only on the box, the order and the
/// tolerance.
pub struct PeriodicSetup {
    pub box_length: f64,
    pub order: usize,
    pub tolerance: f64,
    nmax: usize,
    lambda: f64,
    r_cut: f64,
    /// Lattice vectors that can bring a minimum-image separation within `r_cut`, in the order
    /// of [`Ewald::kernels`].
    images: Vec<Image>,
    /// Images span `-span..=span` cells along each axis.
    span: usize,
    norms: Vec<f64>,
    inv_fact: Vec<f64>,
    coords: KernelCoords,
    /// Half-space wave vectors `2 pi n / L` as their indices `n` offset by `wave_span` (so in
    /// `0..=2 wave_span` along each axis).
    wave_cells: Vec<[usize; 3]>,
    wave_span: usize,
    /// `W^T` of the even-degree and odd-degree coordinates: `(n_even x waves)`, `(n_odd x waves)`.
    w_even_t: Mat<f64>,
    w_odd_t: Mat<f64>,
    /// Zero-mean background of `K_00`, added to every pair.
    background: f64,
    /// Kernel coordinates of the self term, with the trailing constant 1.
    self_kernels: Vec<f64>,
    plan: SparsePlan,
}

impl PeriodicSetup {
    /// Builds the tables (the splitting of [`super::periodic::DEFAULT_SPLITTING`]).
    pub fn new(box_length: f64, order: usize, tolerance: f64) -> Self {
        let ewald = Ewald::new(box_length, order, tolerance);
        let nmax = ewald.nmax;
        let coords = KernelCoords::new(nmax);
        let lb = box_length;
        let volume = lb.powi(3);
        let span = (ewald.r_cut / lb).ceil() as i64 + 1;
        let reach = ewald.r_cut + 0.5 * 3f64.sqrt() * lb;
        let mut images = Vec::new();
        let lam2 = ewald.lambda * ewald.lambda;
        for a in -span..=span {
            for b in -span..=span {
                for c in -span..=span {
                    let n = [a as f64 * lb, b as f64 * lb, c as f64 * lb];
                    let n2 = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
                    if n2.sqrt() <= reach {
                        images.push(Image {
                            n,
                            cell: [a, b, c].map(|v| (v + span) as usize),
                            gauss: (-lam2 * n2).exp(),
                        });
                    }
                }
            }
        }
        let nw = ewald.waves.len();
        let wave_span = ewald
            .waves
            .iter()
            .flat_map(|w| w.cell)
            .map(|v| v.unsigned_abs() as usize)
            .max()
            .unwrap_or(0);
        let n_odd = coords.count - coords.n_even;
        let mut w_even_t = Mat::<f64>::zeros(coords.n_even, nw);
        let mut w_odd_t = Mat::<f64>::zeros(n_odd, nw);
        for (w, wave) in ewald.waves.iter().enumerate() {
            for (kind, weights) in [&wave.harmonic, &wave.biharmonic].into_iter().enumerate() {
                for n in 0..=nmax {
                    if coords.offsets[kind][n] == usize::MAX {
                        continue;
                    }
                    for m in 0..=n {
                        let z = weights[n * n + n + m];
                        // The pair (k, -k): 2 w cos(k.R) for even N, 2i w sin(k.R) for odd N.
                        let (re, im) = if n % 2 == 0 {
                            (2.0 * z.re, 2.0 * z.im)
                        } else {
                            (-2.0 * z.im, 2.0 * z.re)
                        };
                        let parts = if m == 0 { 1 } else { 2 };
                        for (part, v) in [re, im].into_iter().enumerate().take(parts) {
                            let at = coords.at(kind, n, m, part);
                            if n % 2 == 0 {
                                w_even_t[(at, w)] = v;
                            } else {
                                w_odd_t[(at - coords.n_even, w)] = v;
                            }
                        }
                    }
                }
            }
        }
        let y00 = 1.0 / (4.0 * std::f64::consts::PI).sqrt();
        let background = -y00 * std::f64::consts::PI / (ewald.lambda * ewald.lambda * volume);
        let mut self_kernels = coords.from_kernels(&ewald.kernels([0.0; 3], true));
        self_kernels.push(1.0);
        let plan = green_plan(&ewald, &coords, order, volume);
        PeriodicSetup {
            box_length,
            order,
            tolerance,
            nmax,
            lambda: ewald.lambda,
            r_cut: ewald.r_cut,
            images,
            span: span as usize,
            norms: ewald.norms.clone(),
            inv_fact: ewald.inv_fact.clone(),
            wave_cells: ewald
                .waves
                .iter()
                .map(|w| w.cell.map(|v| (v + wave_span as i32) as usize))
                .collect(),
            wave_span,
            w_even_t,
            w_odd_t,
            background,
            self_kernels,
            plan,
            coords,
        }
    }

    /// Memory held, in bytes.
    pub fn bytes(&self) -> usize {
        let nw = self.wave_cells.len();
        let mats = (self.w_even_t.nrows() + self.w_odd_t.nrows()) * nw * 8;
        mats + nw * 24
            + self.images.len() * std::mem::size_of::<Image>()
            + self.plan.bytes()
            + self.self_kernels.len() * 8
    }

    /// The plan of the unscaled block `G` (constant included).
    pub fn green_plan(&self) -> &SparsePlan {
        &self.plan
    }

    /// Kernel coordinates plus the trailing constant 1, one buffer per pair.
    pub fn kernel_width(&self) -> usize {
        self.coords.count + 1
    }

    /// The self term's coordinates (trailing 1 included).
    pub fn self_kernels(&self) -> &[f64] {
        &self.self_kernels
    }

    /// `cos k.R_i`, `sin k.R_i` of every particle and half-space wave vector.
    pub fn phases(&self, positions: &[[f64; 3]]) -> Phases {
        use rayon::prelude::*;
        let nw = self.wave_cells.len();
        let span = self.wave_span;
        let mut cos = vec![0.0; positions.len() * nw];
        let mut sin = vec![0.0; positions.len() * nw];
        let step = 2.0 * std::f64::consts::PI / self.box_length;
        cos.par_chunks_mut(nw.max(1))
            .zip(sin.par_chunks_mut(nw.max(1)))
            .zip(positions.par_iter())
            .for_each(|((cos, sin), p)| {
                // exp(i k.R) = prod over axes of exp(i 2 pi n_a R_a / L): 3 (2 span + 1) sines
                // and cosines per particle instead of one per wave vector.
                let mut axes = vec![Complex64::new(0.0, 0.0); 3 * (2 * span + 1)];
                for (a, row) in axes.chunks_exact_mut(2 * span + 1).enumerate() {
                    for (k, z) in row.iter_mut().enumerate() {
                        let n = k as f64 - span as f64;
                        let (s, c) = (step * n * p[a]).sin_cos();
                        *z = Complex64::new(c, s);
                    }
                }
                let w = 2 * span + 1;
                for (cell, (c, s)) in self.wave_cells.iter().zip(cos.iter_mut().zip(sin)) {
                    let z = axes[cell[0]] * axes[w + cell[1]] * axes[2 * w + cell[2]];
                    *c = z.re;
                    *s = z.im;
                }
            });
        Phases { nw, cos, sin }
    }

    /// The kernel coordinates of a batch of pairs `(i, j)`, `i != j`, at `R_i - R_j`: column
    /// `p` of `out` (`kernel_width() x pairs.len()`) for pair `p`, trailing 1 included.
    /// `separations` are the minimum-image `R_i - R_j`; `scratch` is reused between calls.
    pub fn pair_kernels(
        &self,
        phases: &Phases,
        pairs: &[(usize, usize)],
        separations: &[[f64; 3]],
        scratch: &mut PairScratch,
        out: &mut Mat<f64>,
    ) {
        let nw = phases.nw;
        let np = pairs.len();
        let width = self.kernel_width();
        scratch.resize(nw, np);
        for (p, &(i, j)) in pairs.iter().enumerate() {
            let (ci, si) = (
                &phases.cos[i * nw..(i + 1) * nw],
                &phases.sin[i * nw..(i + 1) * nw],
            );
            let (cj, sj) = (
                &phases.cos[j * nw..(j + 1) * nw],
                &phases.sin[j * nw..(j + 1) * nw],
            );
            for (w, v) in scratch.p_cos.col_as_slice_mut(p).iter_mut().enumerate() {
                *v = ci[w] * cj[w] + si[w] * sj[w];
            }
            for (w, v) in scratch.p_sin.col_as_slice_mut(p).iter_mut().enumerate() {
                *v = si[w] * cj[w] - ci[w] * sj[w];
            }
        }
        out.resize_with(width, np, |_, _| 0.0);
        let n_even = self.coords.n_even;
        let n_odd = self.coords.count - n_even;
        faer::linalg::matmul::matmul(
            out.as_mut().submatrix_mut(0, 0, n_even, np),
            Accum::Replace,
            self.w_even_t.as_ref(),
            scratch.p_cos.as_ref().subcols(0, np),
            1.0,
            Par::Seq,
        );
        faer::linalg::matmul::matmul(
            out.as_mut().submatrix_mut(n_even, 0, n_odd, np),
            Accum::Replace,
            self.w_odd_t.as_ref(),
            scratch.p_sin.as_ref().subcols(0, np),
            1.0,
            Par::Seq,
        );
        for (p, r) in separations.iter().enumerate() {
            let k = out.col_as_slice_mut(p);
            self.add_real_space(*r, k, scratch);
            k[0] += self.background;
            k[width - 1] = 1.0;
        }
    }

    /// The real-space image sum of one pair, added to its coordinates (the images and the
    /// terms of [`Ewald::kernels`]). The Gaussian of each image is a product of factors
    /// computed once per pair, `exp(-l^2 |r0 + n|^2) = exp(-l^2 r0^2) exp(-l^2 n^2)
    /// prod_axes exp(-2 l^2 r0_a n_a)`, instead of an exponential per image.
    fn add_real_space(&self, r: [f64; 3], out: &mut [f64], scratch: &mut PairScratch) {
        let lb = self.box_length;
        let r0 = r.map(|v| v - lb * (v / lb).round());
        let lam = self.lambda;
        let lam2 = lam * lam;
        let rc2 = self.r_cut * self.r_cut;
        let span = self.span;
        let axes = &mut scratch.axes;
        axes.resize(3 * (2 * span + 1), 0.0);
        for a in 0..3 {
            let step = (-2.0 * lam2 * r0[a] * lb).exp();
            let row = &mut axes[a * (2 * span + 1)..(a + 1) * (2 * span + 1)];
            row[span] = 1.0;
            for k in 1..=span {
                row[span + k] = row[span + k - 1] * step;
                row[span - k] = row[span - k + 1] / step;
            }
        }
        let g0 = (-lam2 * (r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2])).exp();
        let w = 2 * span + 1;
        let batch = &mut scratch.images;
        batch.start(self.images.len());
        for img in &self.images {
            let n = img.n;
            let x = [r0[0] + n[0], r0[1] + n[1], r0[2] + n[2]];
            let d2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
            let gauss = g0
                * axes[img.cell[0]]
                * axes[w + img.cell[1]]
                * axes[2 * w + img.cell[2]]
                * img.gauss;
            batch.push_if(x, d2, gauss, d2 < rc2);
        }
        let tables = RealSpaceTables {
            lambda: lam,
            nmax: self.nmax,
            norms: &self.norms,
            inv_fact: &self.inv_fact,
            offsets: [&self.coords.offsets[0], &self.coords.offsets[1]],
        };
        batch.add_to(&tables, out);
    }
}

/// One lattice vector of the real-space sum.
struct Image {
    n: [f64; 3],
    /// Its cell indices along each axis, offset by `span` (so `0..=2 span`).
    cell: [usize; 3],
    /// `exp(-lambda^2 |n|^2)`.
    gauss: f64,
}

/// Per-particle phases of the wave vectors (see [`PeriodicSetup::phases`]).
pub struct Phases {
    nw: usize,
    cos: Vec<f64>,
    sin: Vec<f64>,
}

/// Reusable buffers of [`PeriodicSetup::pair_kernels`].
pub struct PairScratch {
    p_cos: Mat<f64>,
    p_sin: Mat<f64>,
    images: ImageBatch,
    axes: Vec<f64>,
}

impl Default for PairScratch {
    fn default() -> Self {
        PairScratch {
            p_cos: Mat::zeros(0, 0),
            p_sin: Mat::zeros(0, 0),
            images: ImageBatch::default(),
            axes: Vec::new(),
        }
    }
}

impl PairScratch {
    fn resize(&mut self, nw: usize, np: usize) {
        if self.p_cos.nrows() != nw || self.p_cos.ncols() < np {
            self.p_cos = Mat::zeros(nw, np);
            self.p_sin = Mat::zeros(nw, np);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multipole::basis::block_size;
    use crate::multipole::displacement::{green_from_displacement, to_real_basis};
    use crate::multipole::periodic::add_constants;
    use crate::multipole::scaling::SqrtBlock;
    use crate::multipole::scaling::{apply_sqrt, sqrt_blocks};
    use crate::single_particle::CoreShell;

    /// Asserts that the largest `|want - got|` is below 1e-13 of the largest `|want|`.
    fn assert_close(want: &[f64], got: &[f64], what: impl std::fmt::Display) {
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let rel = want
            .iter()
            .zip(got)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / scale;
        assert!(rel < 1e-13, "{what}: {rel:.1e}");
    }

    /// `Z^(1/2) G Z^(1/2)` of the reference chain, column-major.
    fn reference_block(
        ew: &Ewald,
        r: [f64; 3],
        order: usize,
        self_term: bool,
        sqrt: Option<&[SqrtBlock]>,
    ) -> Vec<f64> {
        let nb = block_size(order);
        let (g, _) = to_real_basis(
            &green_from_displacement(&ew.displacement(r, order, self_term), order),
            order,
        );
        let mut out = vec![0.0; nb * nb];
        for q in 0..nb {
            for c in 0..nb {
                out[c * nb + q] = g[q * nb + c];
            }
        }
        if let Some(s) = sqrt {
            for col in out.chunks_mut(nb) {
                apply_sqrt(col, s, order);
            }
            let mut t = vec![0.0; nb * nb];
            for q in 0..nb {
                let mut row: Vec<f64> = (0..nb).map(|c| out[c * nb + q]).collect();
                apply_sqrt(&mut row, s, order);
                for c in 0..nb {
                    t[c * nb + q] = row[c];
                }
            }
            out = t;
        }
        out
    }

    #[test]
    fn periodic_kernels_have_the_symmetry_of_real_arguments() {
        let ew = Ewald::new(6.3, 3, 1e-12);
        let coords = KernelCoords::new(6);
        for (r, self_term) in [
            ([0.9, -1.7, 2.3], false),
            ([2.9, 3.1, -0.2], false),
            ([0.0; 3], true),
        ] {
            let k = ew.kernels(r, self_term);
            let back = coords.to_kernels(&coords.from_kernels(&k));
            for (a, b) in k
                .harmonic
                .iter()
                .zip(&back.harmonic)
                .chain(k.biharmonic.iter().zip(&back.biharmonic))
            {
                assert!(
                    (a - b).norm() <= 1e-13 * (1.0 + a.norm()),
                    "{r:?}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn batched_pair_kernels_equal_the_pair_by_pair_sums() {
        let lb = 7.1;
        let positions = [
            [0.1, 0.2, 0.3],
            [2.9, -1.1, 0.4],
            [4.4, 3.3, -2.0],
            [6.9, 6.8, 0.1],
            [-3.0, 1.0, 5.5],
        ];
        for order in 1..=4 {
            let setup = PeriodicSetup::new(lb, order, 1e-10);
            let ew = Ewald::new(lb, order, 1e-10);
            let phases = setup.phases(&positions);
            let pairs: Vec<(usize, usize)> = (0..5)
                .flat_map(|j| (0..5).filter(move |&i| i != j).map(move |i| (i, j)))
                .collect();
            let seps: Vec<[f64; 3]> = pairs
                .iter()
                .map(|&(i, j)| {
                    [0, 1, 2].map(|a| {
                        let v = positions[i][a] - positions[j][a];
                        v - lb * (v / lb).round()
                    })
                })
                .collect();
            let mut out = Mat::zeros(0, 0);
            let mut scratch = PairScratch::default();
            setup.pair_kernels(&phases, &pairs, &seps, &mut scratch, &mut out);
            for (p, r) in seps.iter().enumerate() {
                let mut want = setup.coords.from_kernels(&ew.kernels(*r, false));
                want.push(1.0);
                let got = out.col_as_slice(p);
                assert_close(&want, got, format!("order {order}, pair {p}"));
                // And the blocks: the plan against the reference chain, unscaled.
                let nb = block_size(order);
                let mut blk = vec![0.0; nb * nb];
                setup.green_plan().apply(got, &mut blk);
                let reference = reference_block(&ew, *r, order, false, None);
                assert_close(&reference, &blk, format!("order {order}: block"));
            }
        }
    }

    /// Every coordinate of the composed plan against the reference chain applied to that
    /// unit kernel vector (and the constant alone).
    #[test]
    fn composed_plan_equals_the_reference_chain_coordinate_by_coordinate() {
        for order in 1..=4 {
            let lb = 5.7;
            let ew = Ewald::new(lb, order, 1e-10);
            let coords = KernelCoords::new(2 * order);
            let plan = green_plan(&ew, &coords, order, lb.powi(3));
            let nb = block_size(order);
            let mut unit = vec![0.0; coords.count + 1];
            let mut blk = vec![0.0; nb * nb];
            for k in 0..=coords.count {
                unit[k] = 1.0;
                plan.apply(&unit, &mut blk);
                let s = if k < coords.count {
                    ew.plan.apply(&coords.to_kernels(&unit[..coords.count]))
                } else {
                    let mut s = vec![Complex64::new(0.0, 0.0); nb * nb];
                    add_constants(&mut s, order, lb.powi(3));
                    s
                };
                unit[k] = 0.0;
                let (g, _) = to_real_basis(&green_from_displacement(&s, order), order);
                let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for q in 0..nb {
                    for c in 0..nb {
                        let (want, got) = (g[q * nb + c], blk[c * nb + q]);
                        assert!(
                            (want - got).abs() <= 1e-13 * scale,
                            "order {order}, coordinate {k}, ({q}, {c}): {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_batched_plan_gives_the_bits_of_the_pair_by_pair_plan() {
        let coefficients = CoreShell::new(0.9, 20.0).unwrap().coefficients(3).unwrap();
        let sqrt =
            crate::multipole::scaling::rigid_motion_basis(&sqrt_blocks(&coefficients, 3).unwrap())
                .unwrap();
        let setup = PeriodicSetup::new(6.7, 3, 1e-10);
        let plan = setup.green_plan().scaled(&sqrt, 3);
        let (width, nb, stride, count) = (setup.kernel_width(), block_size(3), 8, 5);
        let mut k = vec![0.0; width * stride];
        for c in 0..width {
            for p in 0..count {
                k[c * stride + p] = ((c * 31 + p * 17) % 23) as f64 / 7.0 - 1.5;
            }
        }
        let mut batched = vec![0.0; nb * nb * stride];
        plan.apply_batch(&k, stride, count, &mut batched);
        for p in 0..count {
            let kp: Vec<f64> = (0..width).map(|c| k[c * stride + p]).collect();
            let mut one = vec![0.0; nb * nb];
            plan.apply(&kp, &mut one);
            for (e, v) in one.iter().enumerate() {
                assert_eq!(v.to_bits(), batched[e * stride + p].to_bits());
            }
        }
    }

    #[test]
    fn scaled_plan_gives_the_scaled_blocks_and_the_self_term() {
        let lb = 5.2;
        for (gamma, y) in [(0.9, 20.0), (1.0, f64::INFINITY), (0.0, 5.0)] {
            for order in 1..=3 {
                let coefficients = CoreShell::new(gamma, y)
                    .unwrap()
                    .coefficients(order)
                    .unwrap();
                let sqrt = sqrt_blocks(&coefficients, order).unwrap();
                let setup = PeriodicSetup::new(lb, order, 1e-10);
                let ew = Ewald::new(lb, order, 1e-10);
                let plan = setup.green_plan().scaled(&sqrt, order);
                let nb = block_size(order);
                let mut blk = vec![0.0; nb * nb];
                plan.apply(setup.self_kernels(), &mut blk);
                let reference = reference_block(&ew, [0.0; 3], order, true, Some(&sqrt));
                assert_close(&reference, &blk, format!("{gamma} {y} {order}: self"));
                let r = [1.3, -2.2, 0.7];
                let mut k = setup.coords.from_kernels(&ew.kernels(r, false));
                k.push(1.0);
                plan.apply(&k, &mut blk);
                let reference = reference_block(&ew, r, order, false, Some(&sqrt));
                assert_close(&reference, &blk, format!("{gamma} {y} {order}: pair"));
            }
        }
    }
}
