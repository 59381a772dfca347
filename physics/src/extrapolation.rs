//! Statistics over configurations and the extrapolations in the multipole order L and the
//! particle number N that turn per-level averages into transport coefficients.
//!
//! * [`Stats`] — mean and standard error, merged exactly (Chan et al.'s parallel Welford
//!   update), so partial sums from any number of workers combine to the same result.
//! * [`extrapolate_by_difference`] — the scheme of Abade et al. (2012): the average at a cheap
//!   order `L_lo` over many configurations plus the mean per-configuration difference
//!   `X(L_hi) - X(L_lo)` over a subset; both standard errors add in quadrature (the difference
//!   is far less noisy than the values themselves, which is why a small subset suffices).
//! * [`extrapolate_in_inverse_order`] — a least-squares line in `1/L^p` through the last
//!   orders, with the fit's standard error and, as a systematic estimate, the change of the
//!   limit when the lowest order is dropped.
//! * [`finite_size_correction`] — the Ladd-type `N^(-1/3)` law for Dt and K (physics.md 2),
//!   whose slope `csm finite-size` measures.

/// Count, mean and sum of squared deviations of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    pub count: u64,
    pub mean: f64,
    /// Sum of squared deviations from the mean (`M2` of Welford's algorithm).
    pub m2: f64,
}

impl Stats {
    /// Adds one value (Welford).
    pub fn push(&mut self, x: f64) {
        self.count += 1;
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (x - self.mean);
    }

    /// The statistics of the union of two samples (Chan, Golub & LeVeque 1979), exact up to
    /// rounding whatever the split.
    pub fn merge(&self, other: &Stats) -> Stats {
        if self.count == 0 {
            return *other;
        }
        if other.count == 0 {
            return *self;
        }
        let n = self.count + other.count;
        let delta = other.mean - self.mean;
        let mean = self.mean + delta * other.count as f64 / n as f64;
        let m2 =
            self.m2 + other.m2 + delta * delta * self.count as f64 * other.count as f64 / n as f64;
        Stats { count: n, mean, m2 }
    }

    pub fn from_values(values: &[f64]) -> Stats {
        let mut s = Stats::default();
        values.iter().for_each(|&v| s.push(v));
        s
    }

    /// Sample variance (`n - 1` in the denominator); `None` below two values.
    pub fn variance(&self) -> Option<f64> {
        (self.count >= 2).then(|| self.m2 / (self.count - 1) as f64)
    }

    /// Standard error of the mean; `None` below two values.
    pub fn standard_error(&self) -> Option<f64> {
        self.variance().map(|v| (v / self.count as f64).sqrt())
    }
}

/// A value with its statistical standard error and an estimate of the systematic error of
/// the extrapolation that produced it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub standard_error: f64,
    pub systematic: f64,
}

/// `<X(L_lo)> + <X(L_hi) - X(L_lo)>` (see the module docs); needs two or more values in each.
pub fn extrapolate_by_difference(low: &Stats, difference: &Stats) -> Option<Estimate> {
    let (se_low, se_diff) = (low.standard_error()?, difference.standard_error()?);
    Some(Estimate {
        value: low.mean + difference.mean,
        standard_error: se_low.hypot(se_diff),
        systematic: 0.0,
    })
}

/// Least-squares line `X = X_inf + c / L^p` through `(L, mean, standard error)` points
/// (weighted by `1/se^2`), needs three or more orders. The systematic estimate is the change of
/// `X_inf` when the lowest order is dropped (zero with exactly two points left to fit).
pub fn extrapolate_in_inverse_order(points: &[(usize, f64, f64)], p: f64) -> Option<Estimate> {
    if points.len() < 2
        || points
            .iter()
            .any(|&(l, _, se)| l == 0 || se.is_nan() || se <= 0.0)
    {
        return None;
    }
    let fit = |pts: &[(usize, f64, f64)]| -> Option<(f64, f64)> {
        let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(l, y, se) in pts {
            let (x, w) = ((l as f64).powf(-p), 1.0 / (se * se));
            sw += w;
            sx += w * x;
            sy += w * y;
            sxx += w * x * x;
            sxy += w * x * y;
        }
        let det = sw * sxx - sx * sx;
        (det > 0.0).then(|| ((sxx * sy - sx * sxy) / det, (sxx / det).sqrt()))
    };
    let mut sorted = points.to_vec();
    sorted.sort_by_key(|pt| pt.0);
    let (value, se) = fit(&sorted)?;
    let systematic = if sorted.len() >= 3 {
        fit(&sorted[1..])
            .map(|(v, _)| (v - value).abs())
            .unwrap_or(0.0)
    } else {
        0.0
    };
    Some(Estimate {
        value,
        standard_error: se,
        systematic,
    })
}

/// The Ladd-type finite-size correction to add to `Dt(N)` (physics.md 2):
/// `1.7601 (phi/N)^(1/3) (eta0/eta_inf) (D0t_hs/D0t)`, where `D0t_hs/D0t = A_10/A_10^hs`.
/// For `K` multiply by the osmotic compressibility `S(0)` ([`carnahan_starling_s0`]).
pub fn finite_size_correction(phi: f64, n: usize, eta_inf: f64, a10_normalized: f64) -> f64 {
    1.7601 * (phi / n as f64).cbrt() / eta_inf * a10_normalized
}

/// `S(0)` of hard spheres from the Carnahan–Starling equation of state.
pub fn carnahan_starling_s0(phi: f64) -> f64 {
    (1.0 - phi).powi(4) / ((1.0 + 2.0 * phi).powi(2) + phi.powi(3) * (phi - 4.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_equals_the_pooled_sample_whatever_the_split() {
        let xs: Vec<f64> = (0..37)
            .map(|k| ((k * 7919) % 101) as f64 / 13.0 - 2.0)
            .collect();
        let all = Stats::from_values(&xs);
        for split in [1usize, 5, 18, 36] {
            let m = Stats::from_values(&xs[..split]).merge(&Stats::from_values(&xs[split..]));
            assert_eq!(m.count, all.count);
            assert!((m.mean - all.mean).abs() < 1e-14);
            assert!((m.m2 - all.m2).abs() < 1e-12 * all.m2);
        }
        // Two-pass reference for the variance.
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        assert!((all.variance().unwrap() - var).abs() < 1e-13 * var);
        assert_eq!(Stats::from_values(&[1.0]).standard_error(), None);
        assert_eq!(Stats::default().merge(&all), all);
    }

    #[test]
    fn difference_scheme_adds_errors_in_quadrature() {
        let low = Stats::from_values(&[1.0, 1.2, 0.8, 1.0]);
        let diff = Stats::from_values(&[0.1, 0.12, 0.08]);
        let e = extrapolate_by_difference(&low, &diff).unwrap();
        assert!((e.value - 1.1).abs() < 1e-15);
        let want =
            (low.standard_error().unwrap().powi(2) + diff.standard_error().unwrap().powi(2)).sqrt();
        assert!((e.standard_error - want).abs() < 1e-15);
        assert!(extrapolate_by_difference(&Stats::from_values(&[1.0]), &diff).is_none());
    }

    #[test]
    fn inverse_order_fit_recovers_an_exact_law() {
        // X(L) = 0.7 + 0.3 / L^2 exactly: the limit is recovered and dropping an order changes
        // nothing; with a 1/L^3 contamination the systematic estimate is non-zero.
        let pts: Vec<(usize, f64, f64)> = (2..=5)
            .map(|l| (l, 0.7 + 0.3 / (l * l) as f64, 1e-3))
            .collect();
        let e = extrapolate_in_inverse_order(&pts, 2.0).unwrap();
        assert!((e.value - 0.7).abs() < 1e-12 && e.systematic < 1e-12);
        let bent: Vec<(usize, f64, f64)> = (2..=5)
            .map(|l| {
                (
                    l,
                    0.7 + 0.3 / (l * l) as f64 + 0.2 / (l * l * l) as f64,
                    1e-3,
                )
            })
            .collect();
        let e = extrapolate_in_inverse_order(&bent, 2.0).unwrap();
        assert!(e.systematic > 1e-3 && (e.value - 0.7).abs() < 0.05);
        assert!(extrapolate_in_inverse_order(&[(3, 1.0, 0.0), (4, 1.0, 0.1)], 1.0).is_none());
    }

    #[test]
    fn finite_size_law_matches_the_hasimoto_constant() {
        // One particle per cell, eta_inf = 1: the correction is 2.837297 b/L_b (1.7601 is
        // 2.837297 (3/4pi)^(1/3)).
        let lb = 10.0;
        let phi = 4.0 * std::f64::consts::PI / 3.0 / (lb * lb * lb);
        assert!((finite_size_correction(phi, 1, 1.0, 1.0) - 2.837297 / lb).abs() < 1e-5);
        assert!((carnahan_starling_s0(0.3) - 0.097598).abs() < 1e-6); // validation-data.md 7
    }
}
