//! Local Lagrange interpolation weights on a sorted set of abscissae: the one 1-D rule the
//! atlas composes in phi, in the particle coordinate and in gamma.

/// The weights of the polynomial of degree `k - 1` through the `k` abscissae of `xs` (sorted,
/// distinct) nearest to `x`, as `(index, weight)`; a single node when `x` is one of them, so
/// that an answer at a node is that node's value exactly. `k` is cut to `xs.len()`. Outside
/// `[xs[0], xs[last]]` the end window extrapolates; callers check the range first.
pub fn local_weights(xs: &[f64], x: f64, k: usize) -> Vec<(usize, f64)> {
    let n = xs.len();
    if n == 0 {
        return Vec::new();
    }
    if let Some(i) = xs.iter().position(|&v| v == x) {
        return vec![(i, 1.0)];
    }
    let k = k.clamp(1, n);
    // The interval [xs[j], xs[j + 1]] holding x.
    let j = xs
        .partition_point(|&v| v <= x)
        .saturating_sub(1)
        .min(n.saturating_sub(2));
    let mut start = j as isize - (k as isize - 2) / 2;
    if k % 2 == 1 && k > 1 {
        // An odd window has one node more on one side: the side of the nearer extra node.
        let left = j.checked_sub((k - 1) / 2).map(|i| x - xs[i]);
        let right = xs.get(j + 1 + (k - 1) / 2).map(|&v| v - x);
        start = match (left, right) {
            (Some(l), Some(r)) if r < l => j as isize - (k as isize - 3) / 2,
            (None, Some(_)) => j as isize - (k as isize - 3) / 2,
            _ => j as isize - (k as isize - 1) / 2,
        };
    }
    let start = start.clamp(0, (n - k) as isize) as usize;
    let window = &xs[start..start + k];
    (0..k)
        .map(|a| {
            let w = (0..k)
                .filter(|&b| b != a)
                .map(|b| (x - window[b]) / (window[a] - window[b]))
                .product::<f64>();
            (start + a, w)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(xs: &[f64], x: f64, k: usize, f: impl Fn(f64) -> f64) -> f64 {
        local_weights(xs, x, k)
            .iter()
            .map(|&(i, w)| w * f(xs[i]))
            .sum()
    }

    #[test]
    fn reproduces_polynomials_of_its_degree() {
        let xs = [0.0, 0.05, 0.15, 0.25, 0.35, 0.45];
        for x in [0.01, 0.07, 0.2, 0.3, 0.44] {
            let cubic = |t: f64| 1.0 - 2.0 * t + 3.0 * t * t - 5.0 * t * t * t;
            assert!((apply(&xs, x, 4, cubic) - cubic(x)).abs() < 1e-14, "{x}");
            let quad = |t: f64| 0.5 + t - 7.0 * t * t;
            assert!((apply(&xs, x, 3, quad) - quad(x)).abs() < 1e-14, "{x}");
        }
    }

    #[test]
    fn weights_sum_to_one_and_nodes_are_exact() {
        let xs = [0.0, 0.1, 0.5, 0.9, 0.99, 1.0];
        for x in [0.0, 0.03, 0.3, 0.95, 0.995, 1.0] {
            for k in 1..=6 {
                let s: f64 = local_weights(&xs, x, k).iter().map(|w| w.1).sum();
                assert!((s - 1.0).abs() < 1e-12, "{x} {k}");
            }
        }
        assert_eq!(local_weights(&xs, 0.5, 3), vec![(2, 1.0)]);
        assert_eq!(local_weights(&[2.0], 5.0, 3), vec![(0, 1.0)]);
    }

    #[test]
    fn windows_hold_the_point() {
        let xs = [0.0, 1.0, 2.0, 3.0, 4.0];
        for (x, k) in [(0.5, 4), (3.5, 4), (1.2, 3), (1.8, 3), (3.9, 2)] {
            let w = local_weights(&xs, x, k);
            let lo = xs[w[0].0];
            let hi = xs[w[w.len() - 1].0];
            assert!(lo <= x && x <= hi, "{x} {k}: {lo}..{hi}");
        }
        // An odd window leans to the nearer side.
        assert_eq!(local_weights(&xs, 1.2, 3)[0].0, 0);
        assert_eq!(local_weights(&xs, 1.8, 3)[0].0, 1);
    }
}
