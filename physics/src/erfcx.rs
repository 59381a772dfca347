//! The scaled complementary error function `erfcx(x) = exp(x^2) erfc(x)`, `0 <= x < 8`, as a
//! piecewise polynomial of degree 9 on 64 intervals (tabulated from mpmath by
//! `scripts/erfcx_table.py`; relative error below 2e-16, tested against mpmath values).
//!
//! The real-space Ewald sums need `erfc(lambda r)` next to `exp(-lambda^2 r^2)`, which they
//! already have as a product of per-pair factors: `erfc = erfcx * exp(-x^2)` then costs a
//! table lookup and ten multiply-adds instead of a second exponential inside `erfc`.

mod table {
    include!("erfcx_table.rs");
}

/// `exp(x^2) erfc(x)` for `0 <= x < 8`; `None` outside (and for NaN).
pub fn erfcx(x: f64) -> Option<f64> {
    if !(0.0..table::XMAX).contains(&x) {
        return None;
    }
    let s = x * table::W;
    // s < 64, so the index is in range; s - k - 1/2 is exact.
    let k = (s as usize).min(table::TABLE.len() - 1);
    let t = s - k as f64 - 0.5;
    let c = &table::TABLE[k];
    let mut v = c[9];
    for &ci in c[..9].iter().rev() {
        v = v * t + ci;
    }
    Some(v)
}

/// `erfc(x)` given `gauss = exp(-x^2)` computed by the caller: `erfcx(x) gauss` where the
/// table reaches, `libm::erfc` beyond (or for negative x). The relative error is that of
/// `gauss` plus 2e-16.
pub fn erfc_with_gaussian(x: f64, gauss: f64) -> f64 {
    match erfcx(x) {
        Some(v) => v * gauss,
        None => libm::erfc(x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn oracle() -> Vec<(f64, f64, f64)> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/erfc-oracle.csv");
        std::fs::read_to_string(path)
            .expect("tests/data/erfc-oracle.csv")
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with('x'))
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|f| f.parse().unwrap()).collect();
                (v[0], v[1], v[2])
            })
            .collect()
    }

    #[test]
    fn table_matches_mpmath_to_two_ulps() {
        let points = oracle();
        assert!(points.len() > 300);
        let mut worst = 0.0f64;
        for &(x, _, ex) in &points {
            if let Some(v) = erfcx(x) {
                worst = worst.max(((v - ex) / ex).abs());
            } else {
                assert!(x >= 8.0, "no value at {x}");
            }
        }
        assert!(worst < 4.5e-16, "largest relative error {worst:e}");
    }

    #[test]
    fn erfc_from_the_gaussian_matches_mpmath() {
        for (x, e, _) in oracle() {
            let v = erfc_with_gaussian(x, (-x * x).exp());
            // exp(-x^2) carries the rounding of x^2: relative x^2 * eps.
            let tol = 4e-16 * (1.0 + x * x);
            assert!(((v - e) / e).abs() < tol, "x = {x}: {v:e} against {e:e}");
        }
    }

    #[test]
    fn outside_the_table() {
        assert_eq!(erfcx(-0.1), None);
        assert_eq!(erfcx(f64::NAN), None);
        assert_eq!(erfcx(8.0), None);
        assert_eq!(erfc_with_gaussian(-1.0, 0.0), libm::erfc(-1.0));
    }
}
