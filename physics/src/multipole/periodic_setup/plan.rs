//! The box-only linear maps of the periodic operator: the real coordinates of the lattice
//! kernels ([`KernelCoords`]) and the sparse map from them to the scaled real block
//! ([`SparsePlan`]), composed once per box from the Clebsch–Gordan plan.

use num_complex::Complex64;

use crate::multipole::basis::{bar, block_size, index, pairing, real_map};
use crate::multipole::displacement::slot_partners;
use crate::multipole::harmonics::Kernels;
use crate::multipole::periodic::{Ewald, add_constants};
use crate::multipole::scaling::{SqrtBlock, sqrt_partners};

/// The real coordinates of the harmonic (kind 0) and biharmonic (kind 1) kernels up to degree
/// `nmax`: `Re K_{N0}`, then `Re K_{NM}, Im K_{NM}` for `M = 1..N`. Even degrees come first,
/// so the reciprocal products of the two parities fill two contiguous ranges.
#[derive(Clone, Debug)]
pub struct KernelCoords {
    nmax: usize,
    /// Start of degree N of each kind (`usize::MAX` where absent: biharmonic N < 2).
    pub(super) offsets: [Vec<usize>; 2],
    /// Coordinates of even degree (they start at 0).
    pub(super) n_even: usize,
    pub(super) count: usize,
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
    pub(super) fn at(&self, kind: usize, n: usize, m: usize, part: usize) -> usize {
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

    pub(super) fn bytes(&self) -> usize {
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
pub(super) fn green_plan(
    ewald: &Ewald,
    coords: &KernelCoords,
    order: usize,
    volume: f64,
) -> SparsePlan {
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
