//! Box size, periodic wrapping and the minimum-image convention.
use std::f64::consts::PI;

/// Edge of the periodic cube (units of b) that holds `n` spheres of radius 1 at volume
/// fraction `phi`: `L = (4 pi n / (3 phi))^(1/3)`.
///
/// The cube root is taken by [`cbrt_det`] so that `L`, and with it every configuration, has the
/// same bits on every machine.
pub fn box_edge(n: usize, phi: f64) -> f64 {
    cbrt_det(4.0 * PI * n as f64 / (3.0 * phi))
}

/// Volume fraction of `n` unit spheres in a cube of edge `l`.
pub fn volume_fraction(n: usize, l: f64) -> f64 {
    4.0 * PI * n as f64 / (3.0 * l * l * l)
}

/// Cube root of a positive finite number by Newton's iteration in plain IEEE arithmetic.
///
/// `f64::cbrt` goes to the platform's libm, which is not required to round correctly, so two
/// machines could disagree in the last bit; +, -, *, / are exactly specified by IEEE 754.
pub fn cbrt_det(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return f64::NAN;
    }
    // Starting above the root makes Newton's iteration decrease monotonically.
    let mut y = if v > 1.0 { v } else { 1.0 };
    for _ in 0..400 {
        let next = (2.0 * y + v / (y * y)) / 3.0;
        if next >= y {
            break;
        }
        y = next;
    }
    y
}

/// Minimum-image component of `a - b` for coordinates in [0, l); `half` is `l / 2`.
#[inline(always)]
pub fn min_image(a: f64, b: f64, l: f64, half: f64) -> f64 {
    let d = a - b;
    // Branch-free: the sign of the correction is unpredictable, a mispredicted branch costs
    // more than the arithmetic. Exactly the same result as the if/else form.
    let shift = (d > half) as i32 - (d < -half) as i32;
    d - l * shift as f64
}

/// Squared minimum-image distance between two points of the periodic cube of edge `l`.
#[inline(always)]
pub fn dist2_periodic(a: &[f64; 3], b: &[f64; 3], l: f64, half: f64) -> f64 {
    let dx = min_image(a[0], b[0], l, half);
    let dy = min_image(a[1], b[1], l, half);
    let dz = min_image(a[2], b[2], l, half);
    dx * dx + dy * dy + dz * dz
}

/// Brings `x` (within one box edge of [0, l)) back into [0, l).
#[inline(always)]
pub fn wrap(x: f64, l: f64) -> f64 {
    if x >= l {
        let y = x - l;
        // x - l can only reach l again through rounding when x is huge; never for |step| < l.
        if y >= l { 0.0 } else { y }
    } else if x < 0.0 {
        let y = x + l;
        // -tiny + l rounds to l: the point is at the periodic origin.
        if y >= l { 0.0 } else { y }
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cbrt_matches_libm_closely() {
        for &v in &[1e-9, 0.3, 1.0, 8.0, 27.0, 2382.6, 1e10] {
            let y = cbrt_det(v);
            assert!(
                (y - f64::cbrt(v)).abs() <= 2.0 * f64::EPSILON * y,
                "{v}: {y}"
            );
        }
        assert_eq!(cbrt_det(27.0), 3.0);
    }

    #[test]
    fn box_edge_gives_phi_back() {
        let l = box_edge(256, 0.45);
        assert!((volume_fraction(256, l) - 0.45).abs() < 1e-14);
    }

    #[test]
    fn wrap_and_min_image() {
        assert_eq!(wrap(-1e-17, 10.0), 0.0);
        assert_eq!(wrap(10.5, 10.0), 0.5);
        assert_eq!(min_image(9.5, 0.5, 10.0, 5.0), -1.0);
        assert_eq!(min_image(0.5, 9.5, 10.0, 5.0), 1.0);
    }
}
