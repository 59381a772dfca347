//! Aitken's delta-squared extrapolation in the multipole order, the one used by the pair
//! solvers ([`crate::multipole::pair`], [`crate::lubrication`], [`crate::two_body`]).

/// Aitken's delta-squared extrapolation of a sequence `f0, f1, f2` at consecutive orders: the
/// limit of a geometrically converging sequence, returned as `f2` itself where the sequence is
/// not (yet) geometric (differences of one sign, ratio below 0.9).
pub fn aitken(f0: f64, f1: f64, f2: f64) -> f64 {
    let (d1, d2) = (f1 - f0, f2 - f1);
    if d1 == 0.0 || d2 == 0.0 || d2 / d1 <= 0.0 || d2 / d1 >= 0.9 {
        return f2;
    }
    f2 - d2 * d2 / (d2 - d1)
}

/// [`aitken`] element by element over three arrays of functions at consecutive orders, and
/// the largest relative extrapolation step `|limit - f2| / |limit|` as an error estimate.
/// Relative, because the functions extrapolated together differ in size by orders of
/// magnitude near contact (`x11a ~ 1/xi` beside `x12c ~ 0.1`), so that an absolute step would
/// only ever measure the largest of them.
pub fn extrapolate<const K: usize>(f0: &[f64; K], f1: &[f64; K], f2: &[f64; K]) -> ([f64; K], f64) {
    let mut step = 0.0f64;
    let limit = std::array::from_fn(|k| {
        let v = aitken(f0[k], f1[k], f2[k]);
        step = step.max((v - f2[k]).abs() / v.abs().max(f64::MIN_POSITIVE));
        v
    });
    (limit, step)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_geometric_sequence_goes_to_its_limit_and_a_stalled_one_stays() {
        let geometric = |n: i32| 3.0 + 0.5f64.powi(n);
        let (limit, step) = extrapolate(
            &[geometric(4), 1.0],
            &[geometric(5), 1.0],
            &[geometric(6), 1.0],
        );
        assert!((limit[0] - 3.0).abs() < 1e-14);
        assert_eq!(limit[1], 1.0);
        assert!((step - 0.5f64.powi(6) / 3.0).abs() < 1e-14);
        // Alternating differences: not geometric in Aitken's sense here, left as it is.
        assert_eq!(aitken(1.0, 2.0, 1.5), 1.5);
    }
}
