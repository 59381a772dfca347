//! The periodic operator at assembly speed: what depends on the box alone is computed once per
//! (box edge, order, tolerance) and shared by every configuration, thread and solve of the
//! process ([`shared_setup`]); what depends on the positions is evaluated for many pairs at once.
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

use std::sync::{Arc, Mutex, OnceLock};

use faer::{Accum, Mat, Par};
use num_complex::Complex64;

use super::basis::{bar, block_size, index, pairing, real_map};
use super::displacement::slot_partners;
use super::harmonics::Kernels;
use super::periodic::{Ewald, add_constants};
use super::real_space::{ImageBatch, RealSpaceTables};
use super::scaling::{SqrtBlock, sqrt_partners};

/// The real coordinates of the harmonic (kind 0) and biharmonic (kind 1) kernels up to degree
/// `nmax`: `Re K_{N0}`, then `Re K_{NM}, Im K_{NM}` for `M = 1..N`. Even degrees come first,
/// so the reciprocal products of the two parities fill two contiguous ranges.
#[derive(Clone, Debug)]
pub struct KernelCoords {
    nmax: usize,
    /// Start of degree N of each kind (`usize::MAX` where absent: biharmonic N < 2).
    offsets: [Vec<usize>; 2],
    /// Coordinates of even degree (they start at 0).
    n_even: usize,
    count: usize,
}

impl KernelCoords {
    pub fn new(nmax: usize) -> Self {
        let mut offsets = [vec![usize::MAX; nmax + 1], vec![usize::MAX; nmax + 1]];
        let mut next = 0;
        let mut n_even = 0;
        for parity in 0..2 {
            for (kind, off) in offsets.iter_mut().enumerate() {
                for (n, o) in off.iter_mut().enumerate() {
                    if n % 2 == parity && (kind == 0 || n >= 2) {
                        *o = next;
                        next += 2 * n + 1;
                    }
                }
            }
            if parity == 0 {
                n_even = next;
            }
        }
        KernelCoords {
            nmax,
            offsets,
            n_even,
            count: next,
        }
    }

    /// Number of real coordinates.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Position of `Re K_{NM}` (`part = 0`) or `Im K_{NM}` (`part = 1`, `M >= 1`).
    fn at(&self, kind: usize, n: usize, m: usize, part: usize) -> usize {
        let o = self.offsets[kind][n];
        if m == 0 { o } else { o + 2 * m - 1 + part }
    }

    /// The coordinates of complex kernels (which must have the symmetry of real arguments).
    pub fn from_kernels(&self, k: &Kernels) -> Vec<f64> {
        let mut out = vec![0.0; self.count];
        for (kind, values) in [&k.harmonic, &k.biharmonic].into_iter().enumerate() {
            for n in 0..=self.nmax {
                if self.offsets[kind][n] == usize::MAX {
                    continue;
                }
                for m in 0..=n {
                    let v = values[n * n + n + m];
                    out[self.at(kind, n, m, 0)] = v.re;
                    if m > 0 {
                        out[self.at(kind, n, m, 1)] = v.im;
                    }
                }
            }
        }
        out
    }

    /// The complex kernels of a coordinate vector (both signs of M).
    pub fn to_kernels(&self, v: &[f64]) -> Kernels {
        let len = (self.nmax + 1) * (self.nmax + 1);
        let mut k = [
            vec![Complex64::new(0.0, 0.0); len],
            vec![Complex64::new(0.0, 0.0); len],
        ];
        for (kind, values) in k.iter_mut().enumerate() {
            for n in 0..=self.nmax {
                if self.offsets[kind][n] == usize::MAX {
                    continue;
                }
                values[n * n + n] = Complex64::new(v[self.at(kind, n, 0, 0)], 0.0);
                for m in 1..=n {
                    let z = Complex64::new(v[self.at(kind, n, m, 0)], v[self.at(kind, n, m, 1)]);
                    let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
                    values[n * n + n + m] = z;
                    values[n * n + n - m] = z.conj() * sign;
                }
            }
        }
        let [harmonic, biharmonic] = k;
        Kernels {
            harmonic,
            biharmonic,
        }
    }
}

/// A sparse linear map from kernel coordinates (plus a last coordinate that is always 1: the
/// constant part) to the elements of one `nb x nb` block, column-major (element `c nb + q`).
#[derive(Clone, Debug)]
pub struct SparsePlan {
    nb: usize,
    start: Vec<u32>,
    coord: Vec<u16>,
    coef: Vec<f64>,
}

impl SparsePlan {
    /// Evaluates the block for the coordinates `k` (whose last entry must be 1) into `out`.
    pub fn apply(&self, k: &[f64], out: &mut [f64]) {
        for (e, o) in out.iter_mut().enumerate().take(self.nb * self.nb) {
            let (a, b) = (self.start[e] as usize, self.start[e + 1] as usize);
            let mut acc = 0.0;
            for t in a..b {
                acc += self.coef[t] * k[self.coord[t] as usize];
            }
            *o = acc;
        }
    }

    /// [`SparsePlan::apply`] for `count` pairs at once: `k[c * stride + p]` is coordinate `c` of
    /// pair `p`, and block element `e` of pair `p` goes to `out[e * stride + p]`. The inner loop
    /// runs over the pairs, so it is vectorized; each element sums its terms in the same order
    /// as [`SparsePlan::apply`] (the same bits).
    pub fn apply_batch(&self, k: &[f64], stride: usize, count: usize, out: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe { self.apply_batch_avx2(k, stride, count, out) };
                return;
            }
        }
        self.apply_batch_body(k, stride, count, out);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn apply_batch_avx2(&self, k: &[f64], stride: usize, count: usize, out: &mut [f64]) {
        self.apply_batch_body(k, stride, count, out);
    }

    #[inline(always)]
    fn apply_batch_body(&self, k: &[f64], stride: usize, count: usize, out: &mut [f64]) {
        for e in 0..self.nb * self.nb {
            let row = &mut out[e * stride..e * stride + count];
            row.fill(0.0);
            for t in self.start[e] as usize..self.start[e + 1] as usize {
                let c = self.coef[t];
                let at = self.coord[t] as usize * stride;
                for (o, v) in row.iter_mut().zip(&k[at..at + count]) {
                    *o += c * v;
                }
            }
        }
    }

    fn bytes(&self) -> usize {
        self.start.len() * 4 + self.coord.len() * 2 + self.coef.len() * 8
    }

    /// The plan of `Z^(1/2) G Z^(1/2)` from the plan of `G`: element `(q, c)` becomes
    /// `sum_{q', c'} Z^(1/2)_{q q'} G_{q' c'} Z^(1/2)_{c' c}`, where `Z^(1/2)` mixes only the
    /// `rho = 0, 2` slots of one `(l, m)`.
    pub(crate) fn scaled(&self, sqrt: &[SqrtBlock], order: usize) -> SparsePlan {
        let nb = self.nb;
        let partners = sqrt_partners(sqrt, order);
        let width = self
            .coord
            .iter()
            .map(|&c| c as usize + 1)
            .max()
            .unwrap_or(0);
        let mut acc = vec![0.0; width];
        let mut seen = vec![false; width];
        let mut touched: Vec<u16> = Vec::new();
        let mut start = Vec::with_capacity(nb * nb + 1);
        let (mut coord, mut coef) = (Vec::new(), Vec::new());
        start.push(0u32);
        for c in 0..nb {
            for q in 0..nb {
                for &(qp, sq) in partners[q].iter().flatten() {
                    for &(cp, sc) in partners[c].iter().flatten() {
                        let e = cp * nb + qp;
                        let w = sq * sc;
                        for t in self.start[e] as usize..self.start[e + 1] as usize {
                            let k = self.coord[t];
                            if !seen[k as usize] {
                                seen[k as usize] = true;
                                touched.push(k);
                            }
                            acc[k as usize] += w * self.coef[t];
                        }
                    }
                }
                touched.sort_unstable();
                for &k in &touched {
                    coord.push(k);
                    coef.push(acc[k as usize]);
                    acc[k as usize] = 0.0;
                    seen[k as usize] = false;
                }
                touched.clear();
                start.push(coord.len() as u32);
            }
        }
        SparsePlan {
            nb,
            start,
            coord,
            coef,
        }
    }
}

/// The plan of the unscaled real block `G` (the displacement's constant `C / V` included) from
/// the kernel coordinates, composed term by term from the Clebsch–Gordan plan: a term
/// `c K_{NM}` of `S[row, col_S]` lands in `G = S P^-1 J` at column `col` with
/// `col_S = (l', m', bar sigma)`, divided by `P_{l' bar sigma}`, and the real basis spreads it
/// over the slots `(+-m, +-m')` with the weights of `conj(U) G U^T`; `K_{N,-M}` is
/// `(-1)^M conj K_{NM}`. The cost is a few operations per term, so the plan of any order is
/// built in milliseconds (tested against the unit-vector images of the reference chain).
fn green_plan(ewald: &Ewald, coords: &KernelCoords, order: usize, volume: f64) -> SparsePlan {
    let nb = block_size(order);
    // (l, m, rho) of each local index.
    let mut lmr = Vec::with_capacity(nb);
    for l in 1..=order {
        for m in -(l as i32)..=(l as i32) {
            for rho in 0..3 {
                lmr.push((l, m, rho));
            }
        }
    }
    let mut per_element: Vec<Vec<(u16, f64)>> = vec![Vec::new(); nb * nb];
    // Adds z * (a + i b) to the real element (q, c) for every slot pair fed by the complex
    // element (row, col): `z` the complex weight, `re`/`im` the coordinates of a and b.
    let mut spread = |row: usize, col: usize, z: Complex64, re: usize, im: Option<(usize, f64)>| {
        let (l, m, rho) = lmr[row];
        let (lp, mp, sigma) = lmr[col];
        // The slots fed by m are the m values a slot combines: {m, -m}, or {0}.
        for &slot in slot_partners(m) {
            let q = index(l, slot, rho);
            let u = real_map(slot, m).conj();
            for &slot_p in slot_partners(mp) {
                let c = index(lp, slot_p, sigma);
                let w = u * z * real_map(slot_p, mp);
                let list = &mut per_element[c * nb + q];
                list.push((re as u16, w.re));
                if let Some((k, sign)) = im {
                    // Re(w (a + i s b)) = w.re a - s w.im b.
                    list.push((k as u16, -sign * w.im));
                }
            }
        }
    };
    // G[row, col] = S[row, src(col)] / P: column col_S of S feeds column col = (l', m', bar).
    let g_column = |col_s: usize| {
        let (lp, mp, rho_s) = lmr[col_s];
        let sigma = bar(rho_s);
        (index(lp, mp, sigma), pairing(lp, rho_s))
    };
    for &(el, kind, kidx, coef) in ewald.plan.entries() {
        let (row, col_s) = (el as usize / nb, el as usize % nb);
        let (col, p) = g_column(col_s);
        let n = (kidx as f64).sqrt() as usize;
        let n = if (n + 1) * (n + 1) <= kidx as usize {
            n + 1
        } else {
            n
        };
        let mm = kidx as i64 - (n * n + n) as i64;
        let kind = (kind - 1) as usize;
        let am = mm.unsigned_abs() as usize;
        let re = coords.at(kind, n, am, 0);
        let z = coef / p;
        if mm >= 0 {
            let im = (am > 0).then(|| (coords.at(kind, n, am, 1), 1.0));
            spread(row, col, z, re, im);
        } else {
            // K_{N,-|M|} = (-1)^M (a - i b).
            let sign = if am.is_multiple_of(2) { 1.0 } else { -1.0 };
            spread(
                row,
                col,
                z * sign,
                re,
                Some((coords.at(kind, n, am, 1), -1.0)),
            );
        }
    }
    let mut constants = vec![Complex64::new(0.0, 0.0); nb * nb];
    add_constants(&mut constants, order, volume);
    for (el, v) in constants.iter().enumerate() {
        if *v != Complex64::new(0.0, 0.0) {
            let (col, p) = g_column(el % nb);
            spread(el / nb, col, v / p, coords.count, None);
        }
    }
    // Merge the terms of each element and coordinate; what cancels to rounding (the +-m pairs)
    // is dropped relative to the coordinate's largest coefficient.
    let mut scale = vec![0.0f64; coords.count + 1];
    for list in per_element.iter_mut() {
        list.sort_by_key(|t| t.0);
        let mut merged: Vec<(u16, f64)> = Vec::with_capacity(list.len());
        for &(k, v) in list.iter() {
            match merged.last_mut() {
                Some(last) if last.0 == k => last.1 += v,
                _ => merged.push((k, v)),
            }
        }
        for &(k, v) in &merged {
            scale[k as usize] = scale[k as usize].max(v.abs());
        }
        *list = merged;
    }
    let mut start = Vec::with_capacity(nb * nb + 1);
    let (mut coord, mut coef) = (Vec::new(), Vec::new());
    start.push(0u32);
    for list in per_element {
        for (k, v) in list {
            if v.abs() > 1e-14 * scale[k as usize] {
                coord.push(k);
                coef.push(v);
            }
        }
        start.push(coord.len() as u32);
    }
    SparsePlan {
        nb,
        start,
        coord,
        coef,
    }
}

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

/// Most memory the process keeps in shared set-ups; the least recently used go first.
pub const SETUP_CACHE_BYTES: usize = 256 << 20;

struct CacheEntry {
    key: (u64, usize, u64),
    setup: Arc<PeriodicSetup>,
    last_use: u64,
}

#[derive(Default)]
struct SetupCache {
    entries: Vec<CacheEntry>,
    clock: u64,
    builds: u64,
    hits: u64,
}

fn cache() -> &'static Mutex<SetupCache> {
    static CACHE: OnceLock<Mutex<SetupCache>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// What the process-wide set-up cache holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetupCacheStats {
    pub entries: usize,
    pub bytes: usize,
    /// Set-ups built and requests served from the cache since the process started.
    pub builds: u64,
    pub hits: u64,
}

/// The set-up of `(box_length, order, tolerance)`, built on first use and shared afterwards;
/// the second value says whether this call built it.
pub fn shared_setup(box_length: f64, order: usize, tolerance: f64) -> (Arc<PeriodicSetup>, bool) {
    let key = (box_length.to_bits(), order, tolerance.to_bits());
    // A poisoned lock only means a panic elsewhere while it was held; the entries stay valid.
    let mut c = cache().lock().unwrap_or_else(|e| e.into_inner());
    c.clock += 1;
    let now = c.clock;
    if let Some(e) = c.entries.iter_mut().find(|e| e.key == key) {
        e.last_use = now;
        let s = e.setup.clone();
        c.hits += 1;
        return (s, false);
    }
    // Built under the lock: a build takes milliseconds, and concurrent solves of one box then
    // wait for it instead of building it twice.
    let setup = Arc::new(PeriodicSetup::new(box_length, order, tolerance));
    c.builds += 1;
    c.entries.push(CacheEntry {
        key,
        setup: setup.clone(),
        last_use: now,
    });
    evict(&mut c.entries, SETUP_CACHE_BYTES);
    (setup, true)
}

/// Drops the least recently used entries until the rest fit in `limit` bytes (the newest
/// always stays).
fn evict(entries: &mut Vec<CacheEntry>, limit: usize) {
    while entries.len() > 1 && entries.iter().map(|e| e.setup.bytes()).sum::<usize>() > limit {
        let oldest = entries
            .iter()
            .enumerate()
            .min_by_key(|(_, e)| e.last_use)
            .map(|(i, _)| i)
            .expect("non-empty");
        entries.swap_remove(oldest);
    }
}

/// The cache's contents (entries, bytes) and its counters.
pub fn setup_cache_stats() -> SetupCacheStats {
    let c = cache().lock().unwrap_or_else(|e| e.into_inner());
    SetupCacheStats {
        entries: c.entries.len(),
        bytes: c.entries.iter().map(|e| e.setup.bytes()).sum(),
        builds: c.builds,
        hits: c.hits,
    }
}

/// Empties the cache (benchmarks time the build this way).
pub fn clear_setup_cache() {
    cache()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entries
        .clear();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multipole::displacement::{green_from_displacement, to_real_basis};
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

    #[test]
    fn shared_setups_are_built_once_and_evicted_oldest_first() {
        let (a, built_a) = shared_setup(4.75, 2, 1e-9);
        let (b, built_b) = shared_setup(4.75, 2, 1e-9);
        assert!(built_a && !built_b && Arc::ptr_eq(&a, &b));
        let (c, built_c) = shared_setup(4.75, 3, 1e-9);
        assert!(built_c && !Arc::ptr_eq(&a, &c));
        assert!(setup_cache_stats().bytes >= a.bytes() + c.bytes());
        let entry = |s: &Arc<PeriodicSetup>, t: u64| CacheEntry {
            key: (s.box_length.to_bits(), s.order, 0),
            setup: s.clone(),
            last_use: t,
        };
        let mut entries = vec![entry(&a, 1), entry(&c, 3), entry(&b, 2)];
        evict(&mut entries, a.bytes() + c.bytes());
        assert_eq!(entries.len(), 2);
        assert!(
            entries.iter().all(|e| e.last_use != 1),
            "the oldest goes first"
        );
        evict(&mut entries, 0);
        assert_eq!(entries.len(), 1, "the newest always stays");
        assert_eq!(entries[0].last_use, 3);
    }
}
