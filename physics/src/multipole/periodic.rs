//! The periodic Green operator in the Hasimoto frame, at every multipole order
//! (docs/ewald.md §1-4).
//!
//! `S^per(R)` is the Clebsch–Gordan form of the displacement matrix with the free-space kernels
//! replaced by their Ewald-summed lattice counterparts, plus a constant `C / V` in four blocks
//! that the naive substitution misses (the `|nabla|^4` content of the biharmonic operators).
//! The `k = 0` mode is omitted at every order: velocities are in the zero-volume-flux frame,
//! and the imposed strain is the macroscopic one. The self term `S^self` (images of a particle
//! acting on itself, its own free-space field removed) uses the same sums with `n = 0` dropped.
//!
//! Splitting parameter and cutoffs follow from a relative tolerance `eps` (docs/ewald.md §5):
//! `lambda = s sqrt(pi)/L_b` with the splitting factor `s` ([`DEFAULT_SPLITTING`] = 1.6),
//! `r_c = (xi + 1)/lambda`, `k_c = 2 lambda (xi + sqrt(N_max)/2 + 1)`, `xi = sqrt(ln(1/eps))`,
//! `N_max = 2L`.

use std::f64::consts::PI;

use num_complex::Complex64;

use super::basis::{block_size, has_stresslets, index};
use super::harmonics::{
    CgPlan, Kernels, double_factorial_odd, solid_norms, solid_regular, solid_regular_into,
};

/// Default relative tolerance of the lattice sums.
pub const DEFAULT_TOLERANCE: f64 = 1e-10;

/// Splitting parameter in units of `sqrt(pi)/L_b`. The reciprocal sums of all pairs are
/// matrix products ([`super::periodic_setup`]) and far cheaper per term than the real-space
/// images of each pair, so the split leans towards reciprocal space: 1.6 cuts the images
/// about four-fold for four times the wave vectors (measured with `csm bench solve
/// --periodic`). The result does not depend on it beyond the tolerance (tested); changing it
/// changes the coefficients at the 1e-11 level, so it stays fixed.
pub const DEFAULT_SPLITTING: f64 = 1.6;

/// One reciprocal lattice vector of the half space (its partner `-k` is folded in through
/// `Phi^+_{NM}(-ik) = (-1)^N Phi^+_{NM}(ik)`: the pair contributes `w (e + (-1)^N conj e)`, i.e.
/// `2 w cos(k.R)` for even N and `2i w sin(k.R)` for odd N), with its box-only weights.
pub(super) struct Wave {
    pub(super) k: [f64; 3],
    /// `k = 2 pi cell / L`.
    pub(super) cell: [i32; 3],
    pub(super) harmonic: Vec<Complex64>,
    pub(super) biharmonic: Vec<Complex64>,
}

/// Ewald sums of the harmonic and biharmonic kernels for one cubic box and multipole order.
pub struct Ewald {
    pub box_length: f64,
    pub lambda: f64,
    pub r_cut: f64,
    pub k_cut: f64,
    pub(super) nmax: usize,
    pub(super) waves: Vec<Wave>,
    pub(super) plan: CgPlan,
    pub(super) norms: Vec<f64>,
    /// `1 / (2N-1)!!` for `N <= nmax`.
    pub(super) inv_fact: Vec<f64>,
}

impl Ewald {
    /// Sums accurate to `tolerance` (relative) for multipole order `order` in a cube of edge
    /// `box_length` (units of b).
    pub fn new(box_length: f64, order: usize, tolerance: f64) -> Self {
        Self::with_splitting(box_length, order, tolerance, DEFAULT_SPLITTING)
    }

    /// As [`Ewald::new`] with the splitting parameter scaled by `factor` (the cutoffs follow,
    /// so the result must not change: the tests check that).
    pub fn with_splitting(box_length: f64, order: usize, tolerance: f64, factor: f64) -> Self {
        let nmax = 2 * order;
        let xi = (1.0 / tolerance).ln().sqrt();
        let lambda = factor * PI.sqrt() / box_length;
        let r_cut = (xi + 1.0) / lambda;
        let k_cut = 2.0 * lambda * (xi + 0.5 * (nmax as f64).sqrt() + 1.0);
        let volume = box_length.powi(3);
        let nk = (k_cut * box_length / (2.0 * PI)).ceil() as i64;
        let mut waves = Vec::new();
        for a in -nk..=nk {
            for b in -nk..=nk {
                for c in -nk..=nk {
                    // Half space: a > 0, or a = 0 and b > 0, or a = b = 0 and c > 0.
                    if !(a > 0 || (a == 0 && (b > 0 || (b == 0 && c > 0)))) {
                        continue;
                    }
                    let k = [
                        2.0 * PI * a as f64 / box_length,
                        2.0 * PI * b as f64 / box_length,
                        2.0 * PI * c as f64 / box_length,
                    ];
                    let k2 = k[0] * k[0] + k[1] * k[1] + k[2] * k[2];
                    if k2 >= k_cut * k_cut {
                        continue;
                    }
                    let q = k2 / (4.0 * lambda * lambda);
                    let eq = (-q).exp();
                    // Phi^+_{NM}(i k) = i^N Phi^+_{NM}(k).
                    let phi = solid_regular(k, nmax);
                    let mut harmonic = vec![Complex64::new(0.0, 0.0); phi.len()];
                    let mut biharmonic = vec![Complex64::new(0.0, 0.0); phi.len()];
                    for nn in 0..=nmax {
                        let i_n = Complex64::new(0.0, 1.0).powu(nn as u32);
                        let h = (-1f64).powi(nn as i32) / double_factorial_odd(nn as i64);
                        let w1 = 4.0 * PI * h / volume * eq / k2;
                        let g = if nn >= 1 {
                            (-1f64).powi(nn as i32 - 1) / double_factorial_odd(nn as i64 - 1)
                        } else {
                            0.0
                        };
                        let w2 = -8.0 * PI * g / volume * (1.0 + q + 2.0 * q * q) * eq / (k2 * k2);
                        for mm in 0..=(2 * nn) {
                            let idx = nn * nn + mm;
                            harmonic[idx] = phi[idx] * i_n * w1;
                            if nn >= 2 {
                                biharmonic[idx] = phi[idx] * i_n * w2;
                            }
                        }
                    }
                    waves.push(Wave {
                        k,
                        cell: [a as i32, b as i32, c as i32],
                        harmonic,
                        biharmonic,
                    });
                }
            }
        }
        Ewald {
            box_length,
            lambda,
            r_cut,
            k_cut,
            nmax,
            waves,
            plan: CgPlan::new(order),
            norms: solid_norms(nmax),
            inv_fact: (0..=nmax)
                .map(|nn| 1.0 / double_factorial_odd(nn as i64))
                .collect(),
        }
    }

    /// Number of reciprocal vectors summed (both halves of the space).
    pub fn wave_count(&self) -> usize {
        2 * self.waves.len()
    }

    /// The periodic kernels at separation `r` (any representative), or the self kernels
    /// (`self_term`: `r` must be zero; the `n = 0` image is dropped), pair by pair: the
    /// reference for [`super::periodic_setup`], which evaluates many pairs at once.
    pub fn kernels(&self, r: [f64; 3], self_term: bool) -> Kernels {
        let lb = self.box_length;
        let nmax = self.nmax;
        let len = (nmax + 1) * (nmax + 1);
        let mut harmonic = vec![Complex64::new(0.0, 0.0); len];
        let mut biharmonic = vec![Complex64::new(0.0, 0.0); len];
        // Real space: minimum image first, so the image set is centred on the target.
        let r0 = r.map(|v| v - lb * (v / lb).round());
        let lam = self.lambda;
        let lam2 = lam * lam;
        let span = (self.r_cut / lb).ceil() as i64 + 1;
        let mut factors = ImageFactors::new(nmax);
        let mut phi = vec![Complex64::new(0.0, 0.0); len];
        for a in -span..=span {
            for b in -span..=span {
                for c in -span..=span {
                    if self_term && a == 0 && b == 0 && c == 0 {
                        continue;
                    }
                    let x = [
                        r0[0] + a as f64 * lb,
                        r0[1] + b as f64 * lb,
                        r0[2] + c as f64 * lb,
                    ];
                    let d2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
                    if d2 >= self.r_cut * self.r_cut {
                        continue;
                    }
                    image_factors(d2, (-lam2 * d2).exp(), lam, &self.inv_fact, &mut factors);
                    solid_regular_into(x, nmax, &self.norms, &mut phi);
                    for nn in 0..=nmax {
                        let (f1, f2) = (factors.f1[nn], factors.f2[nn]);
                        for mm in 0..=(2 * nn) {
                            let idx = nn * nn + mm;
                            harmonic[idx] += phi[idx] * f1;
                            if nn >= 2 {
                                biharmonic[idx] += phi[idx] * f2;
                            }
                        }
                    }
                }
            }
        }
        // Reciprocal space.
        self.add_reciprocal(r, &mut harmonic, &mut biharmonic);
        // Zero-mean background of the N = 0 harmonic kernel (and its self limit).
        let y00 = 1.0 / (4.0 * PI).sqrt();
        let volume = lb.powi(3);
        harmonic[0] -= y00 * PI / (lam2 * volume);
        if self_term {
            harmonic[0] -= y00 * 2.0 * lam / PI.sqrt();
        }
        Kernels {
            harmonic,
            biharmonic,
        }
    }

    fn add_reciprocal(
        &self,
        r: [f64; 3],
        harmonic: &mut [Complex64],
        biharmonic: &mut [Complex64],
    ) {
        let nmax = self.nmax;
        for w in &self.waves {
            let (sin, cos) = (w.k[0] * r[0] + w.k[1] * r[1] + w.k[2] * r[2]).sin_cos();
            for nn in 0..=nmax {
                let f = if nn % 2 == 0 {
                    Complex64::new(2.0 * cos, 0.0)
                } else {
                    Complex64::new(0.0, 2.0 * sin)
                };
                for idx in nn * nn..(nn + 1) * (nn + 1) {
                    harmonic[idx] += w.harmonic[idx] * f;
                    biharmonic[idx] += w.biharmonic[idx] * f;
                }
            }
        }
    }

    /// `S^per(R)` (or `S^self` when `self_term`) in the complex basis, row-major.
    pub fn displacement(&self, r: [f64; 3], order: usize, self_term: bool) -> Vec<Complex64> {
        assert_eq!(
            order, self.plan.order,
            "Ewald sums were set up for another order"
        );
        let mut s = self.plan.apply(&self.kernels(r, self_term));
        add_constants(&mut s, order, self.box_length.powi(3));
        s
    }
}

/// The radial factors of one real-space image, per kernel degree N (buffers reused by the
/// caller).
pub(super) struct ImageFactors {
    bn: Vec<f64>,
    /// Multiplies the harmonic kernel of degree N.
    pub(super) f1: Vec<f64>,
    /// Multiplies the biharmonic kernel of degree N (zero for N < 2).
    pub(super) f2: Vec<f64>,
}

impl ImageFactors {
    pub(super) fn new(nmax: usize) -> Self {
        ImageFactors {
            bn: vec![0.0; nmax + 1],
            f1: vec![0.0; nmax + 1],
            f2: vec![0.0; nmax + 1],
        }
    }
}

/// The factors of the image at squared distance `d2`, with `gauss = exp(-lambda^2 d2)` however
/// the caller obtained it. Smith's functions `B_0 = erfc(lambda r)/r`,
/// `B_n = [(2n-1) B_{n-1} + (2 lambda^2)^n gauss / (lambda sqrt(pi))] / r^2` give
/// `f1_N = B_N / (2N-1)!!` and, for `N >= 2`,
/// `f2_N = (B_{N-1} - 2 lambda / sqrt(pi) (2 lambda^2)^(N-1) gauss) / (2N-3)!!`.
pub(super) fn image_factors(
    d2: f64,
    gauss: f64,
    lambda: f64,
    inv_fact: &[f64],
    out: &mut ImageFactors,
) {
    let nmax = out.bn.len() - 1;
    let lam2 = lambda * lambda;
    let sqrt_pi = PI.sqrt();
    let d = d2.sqrt();
    let inv_d2 = 1.0 / d2;
    let bn = &mut out.bn;
    bn[0] = libm::erfc(lambda * d) / d;
    let g = gauss / (lambda * sqrt_pi);
    let mut pw = 1.0;
    for nn in 1..=nmax {
        pw *= 2.0 * lam2;
        bn[nn] = ((2 * nn - 1) as f64 * bn[nn - 1] + pw * g) * inv_d2;
    }
    let g2 = 2.0 * lambda / sqrt_pi * gauss;
    let mut pw2 = 1.0; // (2 lambda^2)^(N-1)
    for nn in 0..=nmax {
        out.f1[nn] = bn[nn] * inv_fact[nn];
        out.f2[nn] = if nn >= 2 {
            pw2 *= 2.0 * lam2;
            (bn[nn - 1] - pw2 * g2) * inv_fact[nn - 1]
        } else {
            0.0
        };
    }
}

/// The constant `C / V` of docs/ewald.md §4, diagonal in m, in four blocks.
pub(super) fn add_constants(s: &mut [Complex64], order: usize, volume: f64) {
    let n = block_size(order);
    for m in -1..=1 {
        s[index(1, m, 2) * n + index(1, m, 2)] += 8.0 * PI / 3.0 / volume;
        s[index(1, m, 0) * n + index(1, m, 0)] += 4.0 * PI / 3.0 / volume;
        s[index(1, m, 1) * n + index(1, m, 1)] += -4.0 * PI / 3.0 / volume;
    }
    if has_stresslets(order) {
        for m in -2..=2 {
            s[index(2, m, 2) * n + index(2, m, 0)] += -4.0 * PI / 15.0 / volume;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(v: Complex64, re: f64, im: f64, tol: f64) -> bool {
        (v - Complex64::new(re, im)).norm() <= tol * (1.0 + re.abs().max(im.abs()))
    }

    /// docs/reference-data.md §9.3: unit cube, R = (0.31, 0.12, -0.23).
    #[test]
    fn periodic_kernel_and_operator_test_vectors() {
        let ew = Ewald::new(1.0, 3, 1e-14);
        let r = [0.31, 0.12, -0.23];
        let k = ew.kernels(r, false);
        let h = |n: usize, m: i64| k.harmonic[((n * n + n) as i64 + m) as usize];
        let b = |n: usize, m: i64| k.biharmonic[((n * n + n) as i64 + m) as usize];
        assert!(
            close(h(0, 0), -0.014172958374303, 0.0, 1e-12),
            "{}",
            h(0, 0)
        );
        assert!(
            close(h(1, 1), -1.18472743408456, -0.546745947044473, 1e-12),
            "{}",
            h(1, 1)
        );
        assert!(
            close(h(2, -1), -4.430348353718845, 1.829918057734458, 1e-12),
            "{}",
            h(2, -1)
        );
        assert!(
            close(h(3, 2), -11.24430527439844, -9.44299003520579, 1e-12),
            "{}",
            h(3, 2)
        );
        assert!(
            close(b(2, 1), 0.532319425483817, 0.234527769011655, 1e-12),
            "{}",
            b(2, 1)
        );
        assert!(
            close(b(4, -3), -1.997773161554089, 5.611859882414081, 1e-12),
            "{}",
            b(4, -3)
        );
        let s = ew.displacement(r, 3, false);
        let n = block_size(3);
        let el = |a: (usize, i32, usize), c: (usize, i32, usize)| {
            s[index(a.0, a.1, a.2) * n + index(c.0, c.1, c.2)]
        };
        type Case = ((usize, i32, usize), (usize, i32, usize), f64, f64);
        let cases: &[Case] = &[
            ((1, 0, 2), (1, 0, 0), -0.041770077625358, 0.0),
            ((1, 1, 2), (1, 1, 0), -0.029356790485836, 0.0),
            (
                (1, -1, 2),
                (1, 1, 0),
                -0.387017170262322,
                -0.187344123427788,
            ),
            ((2, 1, 2), (1, 0, 0), 0.739898563475298, -0.324242855121549),
            ((1, 0, 0), (1, 0, 0), 4.444867906363005, 0.0),
            ((1, 1, 1), (1, 0, 1), 6.082588510036938, -2.512361932655169),
            ((1, 0, 2), (1, 1, 1), 1.118999460144211, -2.424726449871286),
            ((3, 2, 2), (2, 1, 1), 13.56868094706785, 31.61768650072387),
            ((2, 0, 2), (2, 0, 0), 3.511061842984792, 0.0),
            ((1, 0, 2), (3, -2, 0), 7.07349650683063, -5.68537077782334),
            ((3, -3, 0), (3, 3, 0), -1096.22729880768, 1448.60926903466),
            ((2, 2, 2), (3, 1, 2), -358.13038017141, 139.59824178312),
        ];
        for &(a, c, re, im) in cases {
            let v = el(a, c);
            assert!(close(v, re, im, 1e-11), "{a:?};{c:?}: {v} vs {re}+{im}i");
        }
    }

    /// docs/reference-data.md §9.3: the self-image term of the unit cube.
    #[test]
    fn self_term_test_vectors() {
        let ew = Ewald::new(1.0, 3, 1e-14);
        let k = ew.kernels([0.0; 3], true);
        let h = |n: usize, m: i64| k.harmonic[((n * n + n) as i64 + m) as usize];
        let b = |n: usize, m: i64| k.biharmonic[((n * n + n) as i64 + m) as usize];
        assert!(
            close(h(0, 0), -0.800386841674635, 0.0, 1e-12),
            "{}",
            h(0, 0)
        );
        assert!(close(h(4, 0), 2.630443676526332, 0.0, 1e-12), "{}", h(4, 0));
        assert!(close(h(4, 4), 1.571990768713509, 0.0, 1e-12), "{}", h(4, 4));
        assert!(close(h(6, 0), 0.583137369056285, 0.0, 1e-12), "{}", h(6, 0));
        assert!(close(b(4, 0), 2.305247431126171, 0.0, 1e-12), "{}", b(4, 0));
        assert!(close(b(4, 4), 1.377648840638308, 0.0, 1e-12), "{}", b(4, 4));
        assert!(close(b(6, 0), 0.440053782514915, 0.0, 1e-12), "{}", b(6, 0));
        for m in -2..=2 {
            assert!(h(2, m).norm() < 1e-12 && b(2, m).norm() < 1e-12);
        }
        let s = ew.displacement([0.0; 3], 3, true);
        let n = block_size(3);
        let el = |a: (usize, i32, usize), c: (usize, i32, usize)| {
            s[index(a.0, a.1, a.2) * n + index(c.0, c.1, c.2)]
        };
        type Case = ((usize, i32, usize), (usize, i32, usize), f64);
        let cases: &[Case] = &[
            ((1, 0, 2), (1, 0, 0), -1.89153165298708),
            ((1, 1, 0), (1, 1, 0), 4.0 * PI / 3.0),
            ((1, -1, 1), (1, -1, 1), -4.0 * PI / 3.0),
            ((1, 0, 2), (1, 0, 2), 8.0 * PI / 3.0),
            ((2, 0, 2), (2, 0, 0), -3.172583576151353),
            ((2, 2, 2), (2, 2, 0), -1.226895630156291),
            ((3, 0, 2), (1, 0, 0), 0.509500702359173),
            ((1, 0, 2), (3, 0, 0), 3.566504916514209),
            ((3, 0, 2), (1, 0, 2), -8.13924802888667),
            ((2, 0, 0), (2, 0, 0), 12.43290673079776),
            ((3, 0, 1), (1, 0, 1), 2.034812007221666),
        ];
        for &(a, c, re) in cases {
            let v = el(a, c);
            assert!(close(v, re, 0.0, 1e-11), "{a:?};{c:?}: {v} vs {re}");
        }
    }

    #[test]
    fn independent_of_the_splitting_parameter() {
        let r = [0.9, -1.7, 2.3];
        let lb = 5.3;
        let base = Ewald::new(lb, 4, 1e-12).displacement(r, 4, false);
        let selfb = Ewald::new(lb, 4, 1e-12).displacement([0.0; 3], 4, true);
        let scale = base
            .iter()
            .chain(&selfb)
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        for factor in [0.25, 0.5, 2.0, 4.0] {
            let other = Ewald::with_splitting(lb, 4, 1e-12, factor).displacement(r, 4, false);
            let other_self =
                Ewald::with_splitting(lb, 4, 1e-12, factor).displacement([0.0; 3], 4, true);
            for (a, b) in base.iter().zip(&other).chain(selfb.iter().zip(&other_self)) {
                assert!(
                    (a - b).norm() <= 1e-10 * scale,
                    "factor {factor}: {a} vs {b}"
                );
            }
        }
    }
}
