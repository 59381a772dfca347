//! Index layout of the multipole unknowns and the fixed constants of the basis.
//!
//! Per particle, component `(l, m, rho)` sits at `3 (l^2 - 1 + m + l) + rho`: orders first, then
//! `m = -l..=l`, then `rho = 0, 1, 2` (docs/multipole-method.md §2.3: `rho` labels the moment
//! with the regular fields; 0 is the pressure-carrying family, 1 toroidal, 2 potential).
//!
//! **Real basis.** The solver works with real combinations of the complex (Condon–Shortley)
//! fields, slot by slot: slot `m > 0` holds `((-1)^m v_{lm} + v_{l,-m}) / sqrt 2`, slot `m < 0`
//! (with `mu = -m`) holds `((-1)^mu v_{l mu} - v_{l,-mu}) / (i sqrt 2)`, slot 0 holds `v_{l0}`.
//! At `l = 1` the slots 1, -1, 0 are the Cartesian x, y, z directions:
//! `r Y^R_{1,(1,-1,0)} = sqrt(3/4pi) (x, y, z)`. Coefficients and moments transform with the
//! conjugate matrix `conj(U)`, so `G` becomes `conj(U) G U^T`, real and symmetric.

use num_complex::Complex64;

/// Number of unknowns per particle at multipole order `order`: `3 L (L + 2)`.
pub const fn block_size(order: usize) -> usize {
    3 * order * (order + 2)
}

/// Number of unknowns per particle of order `l >= 1` alone: `3 (2l + 1)`, the rows of one
/// order that [`block_size`] sums.
pub const fn order_size(l: usize) -> usize {
    block_size(l) - block_size(l - 1)
}

/// The stresslet, and the strain it answers, is the `l = 2` moment, in the basis from order 2
/// on: whether a basis (a solve) at `order` holds it, stated once for every layer in
/// `csm_observables` (the observables carry `eta_inf` exactly when it holds).
pub use csm_observables::{STRESSLET_MIN_ORDER, has_stresslets};

/// Position of `(l, m, rho)` within a particle's block.
pub fn index(l: usize, m: i32, rho: usize) -> usize {
    debug_assert!(l >= 1 && m.unsigned_abs() as usize <= l && rho < 3);
    3 * (l * l - 1 + (m + l as i32) as usize) + rho
}

/// The reciprocity pairing `P_{l sigma}` (eta = 1): `l(2l+1)`, `l(l+1)(2l+1)`, `(l+1)(2l+1)`
/// for `sigma = 0, 1, 2` (docs/multipole-method.md §2.2).
pub fn pairing(l: usize, sigma: usize) -> f64 {
    let l = l as f64;
    match sigma {
        0 => l * (2.0 * l + 1.0),
        1 => l * (l + 1.0) * (2.0 * l + 1.0),
        _ => (l + 1.0) * (2.0 * l + 1.0),
    }
}

/// The duality `rho -> rho bar`: 0 <-> 2, 1 -> 1.
pub const fn bar(rho: usize) -> usize {
    2 - rho
}

/// Entry `U[slot][m]` of the complex-to-real map of one order (see the module docs); the
/// matrix is unitary with two non-zeros per row.
pub fn real_map(slot: i32, m: i32) -> Complex64 {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let sign = |mu: i32| if mu % 2 == 0 { 1.0 } else { -1.0 };
    match slot.cmp(&0) {
        std::cmp::Ordering::Equal => Complex64::new(if m == 0 { 1.0 } else { 0.0 }, 0.0),
        std::cmp::Ordering::Greater => {
            if m == slot {
                Complex64::new(sign(slot) * s, 0.0)
            } else if m == -slot {
                Complex64::new(s, 0.0)
            } else {
                Complex64::new(0.0, 0.0)
            }
        }
        std::cmp::Ordering::Less => {
            let mu = -slot;
            if m == mu {
                Complex64::new(0.0, -sign(mu) * s)
            } else if m == -mu {
                Complex64::new(0.0, s)
            } else {
                Complex64::new(0.0, 0.0)
            }
        }
    }
}

/// The factor from a physical mobility element to the solvers' units (module docs of
/// [`super::solver`]): `8 pi` for rotation-rotation (`1/(8 pi eta0 b^3)`), else `6 pi`, for
/// rows and columns ordered per particle `(U, Omega)` against `(F, T)`.
pub fn mobility_unit(row: usize, col: usize) -> f64 {
    if row % 6 >= 3 && col % 6 >= 3 {
        8.0 * std::f64::consts::PI
    } else {
        6.0 * std::f64::consts::PI
    }
}

/// The real-basis slots of the Cartesian directions at l = 1 (x, y, z).
pub const CARTESIAN_SLOTS: [i32; 3] = [1, -1, 0];

/// The traceless symmetric tensors `Q_k` with `r^2 Y^R_{2k} = r . Q_k . r`, slots -2..=2.
pub fn q_tensors() -> [[f64; 9]; 5] {
    use std::f64::consts::PI;
    let a = (15.0 / (4.0 * PI)).sqrt();
    let b = (15.0 / (16.0 * PI)).sqrt();
    let c = (5.0 / (16.0 * PI)).sqrt();
    [
        [0.0, a / 2.0, 0.0, a / 2.0, 0.0, 0.0, 0.0, 0.0, 0.0], // -2: a xy
        [0.0, 0.0, 0.0, 0.0, 0.0, a / 2.0, 0.0, a / 2.0, 0.0], // -1: a yz
        [-c, 0.0, 0.0, 0.0, -c, 0.0, 0.0, 0.0, 2.0 * c],       //  0: c (3z^2 - r^2)
        [0.0, 0.0, a / 2.0, 0.0, 0.0, 0.0, a / 2.0, 0.0, 0.0], //  1: a xz
        [b, 0.0, 0.0, 0.0, -b, 0.0, 0.0, 0.0, 0.0],            //  2: b (x^2 - y^2)
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_dense_and_ordered() {
        for order in 1..=6 {
            let mut seen = vec![false; block_size(order)];
            for l in 1..=order {
                for m in -(l as i32)..=(l as i32) {
                    for rho in 0..3 {
                        let i = index(l, m, rho);
                        assert!(!seen[i]);
                        seen[i] = true;
                    }
                }
            }
            assert!(seen.iter().all(|&s| s));
        }
        assert_eq!(
            [
                block_size(1),
                block_size(2),
                block_size(3),
                block_size(4),
                block_size(5)
            ],
            [9, 24, 45, 72, 105]
        );
        // The rows of order l run from index(l, -l, 0) to the end of the block.
        for l in 1..=6 {
            assert_eq!(order_size(l), block_size(l) - index(l, -(l as i32), 0));
        }
    }

    #[test]
    fn real_map_is_unitary() {
        for l in 1..=5i32 {
            for a in -l..=l {
                for b in -l..=l {
                    let mut dot = Complex64::new(0.0, 0.0);
                    for m in -l..=l {
                        dot += real_map(a, m) * real_map(b, m).conj();
                    }
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot - want).norm() < 1e-15, "l={l} {a} {b}: {dot}");
                }
            }
        }
    }
}
