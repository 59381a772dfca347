//! The real-space image sum of the periodic kernels for one pair, all its images at once.
//!
//! Each image within the cutoff contributes Smith's screened functions of its distance times
//! the regular solid harmonics of its separation (the terms of the pair-by-pair reference,
//! `periodic::Ewald::kernels`). Here the images of a pair are laid out as a structure of
//! arrays, so that every step (the screened functions, the harmonic recurrences, the sums
//! over images) is a loop over images that the compiler turns into vector instructions; on
//! x86-64 with AVX2 the same code is compiled a second time for 4-wide vectors and chosen at
//! run time. Both paths do the same operations in the same order (no fused multiply-adds, the
//! sums over images in `LANES` fixed partial sums), so they give the same bits.
//!
//! `erfc(lambda r)` comes from [`crate::erfcx::erfc_with_gaussian`] and the Gaussian the
//! caller already has.

use crate::erfcx::erfc_with_gaussian;

/// Images per partial sum: the sums over images run in this many interleaved accumulators.
const LANES: usize = 4;

/// Rows of `ImageBatch::work`, one value per image each.
const WORK_ROWS: usize = 14;

/// The images of one pair inside the cutoff (structure of arrays) and the work arrays of
/// [`ImageBatch::add_to`], reused from pair to pair.
#[derive(Default)]
pub(super) struct ImageBatch {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    d2: Vec<f64>,
    gauss: Vec<f64>,
    /// Images kept.
    count: usize,
    /// Screened functions times the inverse factorials, `f1[n * len + i]`, `f2[n * len + i]`.
    f1: Vec<f64>,
    f2: Vec<f64>,
    /// The real solid harmonics, `phi[c * len + i]` in the layout of
    /// `harmonics::solid_regular_real_into`.
    phi: Vec<f64>,
    work: Vec<f64>,
}

/// What the sums need of the box's tables.
pub(super) struct RealSpaceTables<'a> {
    pub lambda: f64,
    pub nmax: usize,
    /// Normalization of the solid harmonics, `norms[n * n + n + m]`.
    pub norms: &'a [f64],
    /// `1 / (2n - 1)!!` (the factors of [`super::periodic::image_factors`]).
    pub inv_fact: &'a [f64],
    /// Start of the harmonic (`[0]`) and biharmonic (`[1]`) coordinates of degree n.
    pub offsets: [&'a [usize]; 2],
}

impl ImageBatch {
    /// Empties the batch and makes room for `capacity` images.
    pub fn start(&mut self, capacity: usize) {
        let len = capacity.next_multiple_of(LANES) + LANES;
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.d2,
            &mut self.gauss,
        ] {
            if v.len() < len {
                v.resize(len, 0.0);
            }
        }
        self.count = 0;
    }

    /// One image at separation `x`, `d2 = |x|^2`, `gauss = exp(-lambda^2 d2)`, kept when
    /// `keep`: it is written either way and counted only then, without a branch (whether an
    /// image is inside the cutoff is not predictable). At most the `capacity` of
    /// [`ImageBatch::start`] calls.
    #[inline(always)]
    pub fn push_if(&mut self, x: [f64; 3], d2: f64, gauss: f64, keep: bool) {
        let i = self.count;
        self.x[i] = x[0];
        self.y[i] = x[1];
        self.z[i] = x[2];
        self.d2[i] = d2;
        self.gauss[i] = gauss;
        self.count += keep as usize;
    }

    /// Adds the sum over the pushed images to the kernel coordinates `out`.
    pub fn add_to(&mut self, t: &RealSpaceTables<'_>, out: &mut [f64]) {
        let count = self.count;
        if count == 0 {
            return;
        }
        // Padding images: unit distance and zero Gaussian, their factors zeroed below.
        let len = count.next_multiple_of(LANES);
        for _ in count..len {
            self.push_if([1.0, 0.0, 0.0], 1.0, 0.0, true);
        }
        self.count = count;
        let nh = t.nmax + 1;
        self.f1.resize(nh * len, 0.0);
        self.f2.resize(nh * len, 0.0);
        self.phi.resize(nh * nh * len, 0.0);
        self.work.resize(WORK_ROWS * len, 0.0);
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe { self.sums_avx2(t, count, len, out) };
                return;
            }
        }
        self.sums(t, count, len, out);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sums_avx2(
        &mut self,
        t: &RealSpaceTables<'_>,
        count: usize,
        len: usize,
        out: &mut [f64],
    ) {
        self.sums(t, count, len, out);
    }

    #[inline(always)]
    fn sums(&mut self, t: &RealSpaceTables<'_>, count: usize, len: usize, out: &mut [f64]) {
        let nmax = t.nmax;
        let lam = t.lambda;
        let lam2 = lam * lam;
        let sqrt_pi = std::f64::consts::PI.sqrt();
        let (x, y, z) = (&self.x[..len], &self.y[..len], &self.z[..len]);
        let (d2, gauss) = (&self.d2[..len], &self.gauss[..len]);
        let (f1, f2, phi) = (&mut self.f1, &mut self.f2, &mut self.phi);
        let mut rows = self.work.chunks_exact_mut(len);
        let mut row = || rows.next().expect("work rows");
        let (inv_d2, g1, g2, b_prev, b_cur) = (row(), row(), row(), row(), row());
        let (dist, arg, erfc) = (row(), row(), row());
        let (pre, pim, cre, cim, prev_re, prev_im) = (row(), row(), row(), row(), row(), row());

        // Smith's functions B_0 = erfc(lambda r) / r, B_n = [(2n-1) B_{n-1}
        // + (2 lambda^2)^n gauss / (lambda sqrt(pi))] / r^2, and the factors
        // f1_n = B_n / (2n-1)!!, f2_n = (B_{n-1} - 2 lambda / sqrt(pi) (2 lambda^2)^(n-1) gauss)
        // / (2n-3)!!.
        let inv_lam_sqrt_pi = 1.0 / (lam * sqrt_pi);
        for i in 0..len {
            dist[i] = d2[i].sqrt();
            arg[i] = lam * dist[i];
        }
        // erfc(lambda r) = erfcx(lambda r) exp(-lambda^2 r^2); the images inside the cutoff
        // have lambda r < xi + 1 <= 7.1, inside the table (libm's beyond it).
        for i in 0..len {
            erfc[i] = erfc_with_gaussian(arg[i], gauss[i]);
        }
        for i in 0..len {
            inv_d2[i] = 1.0 / d2[i];
            // B_0 = erfc / r = erfc r / r^2.
            b_cur[i] = erfc[i] * dist[i] * inv_d2[i];
            g1[i] = gauss[i] * inv_lam_sqrt_pi;
            g2[i] = 2.0 * lam / sqrt_pi * gauss[i];
        }
        {
            let f = &mut f1[..len];
            for i in 0..len {
                f[i] = b_cur[i] * t.inv_fact[0];
            }
            f2[..len].fill(0.0);
        }
        let mut pw = 1.0;
        let mut pw2 = 1.0;
        for n in 1..=nmax {
            pw *= 2.0 * lam2;
            let k = (2 * n - 1) as f64;
            b_prev.copy_from_slice(b_cur);
            for i in 0..len {
                b_cur[i] = (k * b_prev[i] + pw * g1[i]) * inv_d2[i];
            }
            let f = &mut f1[n * len..(n + 1) * len];
            for i in 0..len {
                f[i] = b_cur[i] * t.inv_fact[n];
            }
            let f = &mut f2[n * len..(n + 1) * len];
            if n >= 2 {
                pw2 *= 2.0 * lam2;
                for i in 0..len {
                    f[i] = (b_prev[i] - pw2 * g2[i]) * t.inv_fact[n - 1];
                }
            } else {
                f.fill(0.0);
            }
        }
        for n in 0..=nmax {
            f1[n * len + count..(n + 1) * len].fill(0.0);
            f2[n * len + count..(n + 1) * len].fill(0.0);
        }

        // Regular solid harmonics by the recurrences of `harmonics::solid_regular_each`:
        // p(M,M) = (-1)^M (2M-1)!! (x+iy)^M, p(M+1,M) = (2M+1) z p(M,M),
        // p(N,M) = ((2N-1) z p(N-1,M) - (N+M-1) r^2 p(N-2,M)) / (N-M).
        pre.fill(1.0);
        pim.fill(0.0);
        for m in 0..=nmax {
            if m > 0 {
                let s = -(2.0 * m as f64 - 1.0);
                for i in 0..len {
                    let (a, b) = (pre[i], pim[i]);
                    pre[i] = (a * x[i] - b * y[i]) * s;
                    pim[i] = (a * y[i] + b * x[i]) * s;
                }
            }
            cre.copy_from_slice(pre);
            cim.copy_from_slice(pim);
            prev_re.fill(0.0);
            prev_im.fill(0.0);
            for n in m..=nmax {
                if n == m + 1 {
                    let s = 2.0 * m as f64 + 1.0;
                    for i in 0..len {
                        prev_re[i] = cre[i];
                        prev_im[i] = cim[i];
                        cre[i] = pre[i] * z[i] * s;
                        cim[i] = pim[i] * z[i] * s;
                    }
                } else if n > m + 1 {
                    let (a, b) = ((2 * n - 1) as f64, (n + m - 1) as f64);
                    let inv_c = 1.0 / (n - m) as f64;
                    for i in 0..len {
                        let r2 = d2[i];
                        let nre = (cre[i] * z[i] * a - prev_re[i] * r2 * b) * inv_c;
                        let nim = (cim[i] * z[i] * a - prev_im[i] * r2 * b) * inv_c;
                        prev_re[i] = cre[i];
                        prev_im[i] = cim[i];
                        cre[i] = nre;
                        cim[i] = nim;
                    }
                }
                let norm = t.norms[n * n + n + m];
                if m == 0 {
                    let row = &mut phi[n * n * len..(n * n + 1) * len];
                    for i in 0..len {
                        row[i] = cre[i] * norm;
                    }
                } else {
                    let at = n * n + 2 * m - 1;
                    let (rre, rim) = phi[at * len..(at + 2) * len].split_at_mut(len);
                    for i in 0..len {
                        rre[i] = cre[i] * norm;
                        rim[i] = cim[i] * norm;
                    }
                }
            }
        }

        // The sums over images.
        let (h, bh) = (t.offsets[0], t.offsets[1]);
        for n in 0..=nmax {
            let w1 = &f1[n * len..(n + 1) * len];
            let w2 = &f2[n * len..(n + 1) * len];
            for j in 0..2 * n + 1 {
                let row = &phi[(n * n + j) * len..(n * n + j + 1) * len];
                out[h[n] + j] += dot(row, w1);
                if n >= 2 {
                    out[bh[n] + j] += dot(row, w2);
                }
            }
        }
        self.count = 0;
    }
}

/// `sum_i a_i b_i` in `LANES` interleaved partial sums (`a.len()` a multiple of `LANES`).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; LANES];
    for (ca, cb) in a.chunks_exact(LANES).zip(b.chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] += ca[l] * cb[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch of images around a separation, with Gaussians as the caller computes them.
    fn batch(lambda: f64) -> ImageBatch {
        let mut b = ImageBatch::default();
        b.start(64);
        for k in 0..37 {
            let x = [
                0.3 + (k % 5) as f64 * 1.7 - 3.0,
                -1.1 + (k % 7) as f64 * 0.9,
                2.0 - (k % 3) as f64 * 2.2,
            ];
            let d2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
            b.push_if(x, d2, (-lambda * lambda * d2).exp(), k % 4 != 3);
        }
        b
    }

    #[test]
    fn the_vector_path_gives_the_bits_of_the_generic_path() {
        let nmax = 6;
        let lambda = 0.4;
        let norms: Vec<f64> = (0..(nmax + 1) * (nmax + 1))
            .map(|k| 1.0 + 0.01 * k as f64)
            .collect();
        let inv_fact: Vec<f64> = (0..=nmax).map(|n| 1.0 / (n + 1) as f64).collect();
        let h: Vec<usize> = (0..=nmax).map(|n| n * n).collect();
        let b: Vec<usize> = (0..=nmax).map(|n| 49 + n * n).collect();
        let t = RealSpaceTables {
            lambda,
            nmax,
            norms: &norms,
            inv_fact: &inv_fact,
            offsets: [&h, &b],
        };
        let mut generic = vec![0.0; 100];
        let mut x = batch(lambda);
        let count = x.count;
        let len = count.next_multiple_of(LANES);
        for _ in count..len {
            x.push_if([1.0, 0.0, 0.0], 1.0, 0.0, true);
        }
        x.count = count;
        x.f1.resize((nmax + 1) * len, 0.0);
        x.f2.resize((nmax + 1) * len, 0.0);
        x.phi.resize((nmax + 1) * (nmax + 1) * len, 0.0);
        x.work.resize(WORK_ROWS * len, 0.0);
        x.sums(&t, count, len, &mut generic);
        let mut dispatched = vec![0.0; 100];
        batch(lambda).add_to(&t, &mut dispatched);
        assert!(generic.iter().any(|v| *v != 0.0));
        for (a, b) in generic.iter().zip(&dispatched) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }
}
