//! Statistics over configurations and the finite-size law: the pieces from which
//! [`crate::precision`] builds its extrapolated coefficients.
//!
//! * [`Stats`] — mean and standard error, merged exactly (Chan et al.'s parallel Welford
//!   update), so partial sums from any number of workers combine to the same result.
//! * [`Estimate`] — a value with its standard and systematic error.
//! * [`finite_size_correction`] and [`finite_size_terms`] — the Ladd-type `N^(-1/3)` law for
//!   Dt and K, whose slope `csm finite-size` measures.

use csm_configs::theory::s0_carnahan_starling;

use crate::single_particle::Coefficients;

pub use csm_observables::{CoStats, JointStats, Stats};

/// A value with its statistical standard error and an estimate of the systematic error of
/// the extrapolation that produced it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub standard_error: f64,
    pub systematic: f64,
    /// Effective degrees of freedom of `standard_error` (Welch–Satterthwaite over the sample
    /// variances it is made of; infinite for an exact value): `value ± t(dof) standard_error`
    /// is the interval with the coverage of the normal one.
    pub dof: f64,
}

/// Welch–Satterthwaite: the effective degrees of freedom of a sum of independent variance
/// estimates `(variance, dof)`; infinite when the sum is zero.
pub fn welch_satterthwaite(parts: &[(f64, f64)]) -> f64 {
    let total: f64 = parts.iter().map(|(v, _)| v).sum();
    let denominator: f64 = parts
        .iter()
        .filter(|(v, _)| *v > 0.0)
        .map(|(v, d)| v * v / d)
        .sum();
    if total > 0.0 && denominator > 0.0 {
        total * total / denominator
    } else {
        f64::INFINITY
    }
}

/// The Ladd-type finite-size correction to add to `Dt(N)` (Ladd 1990; Hasimoto's constant):
/// `1.7601 (phi/N)^(1/3) (eta0/eta_inf) (D0t_hs/D0t)`, where `D0t_hs/D0t = A_10/A_10^hs`.
/// [`finite_size_terms`] applies it to a particle model, for Dt and K.
pub fn finite_size_correction(phi: f64, n: usize, eta_inf: f64, a10_normalized: f64) -> f64 {
    1.7601 * (phi / n as f64).cbrt() / eta_inf * a10_normalized
}

/// The finite-size terms to add to `Dt(N)` and `K(N)` of one particle model.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FiniteSize {
    pub dt: f64,
    /// The Dt term times the osmotic compressibility `S(0)` (Carnahan–Starling).
    pub k: f64,
}

/// [`finite_size_correction`] for the particle of `coefficients` at volume fraction `phi` and
/// `n` particles per cell, with the suspension's `eta_inf / eta0`.
pub fn finite_size_terms(
    coefficients: &Coefficients,
    phi: f64,
    n: usize,
    eta_inf: f64,
) -> FiniteSize {
    let dt = finite_size_correction(phi, n, eta_inf, coefficients.a10_normalized());
    FiniteSize {
        dt,
        k: dt * s0_carnahan_starling(phi),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn co_moments_merge_to_the_two_pass_covariance() {
        let xs: Vec<f64> = (0..41).map(|k| ((k * 7919) % 101) as f64 / 13.0).collect();
        let ys: Vec<f64> = (0..41)
            .map(|k| 0.3 * xs[k] + ((k * 104_729) % 37) as f64 / 7.0)
            .collect();
        let of = |r: std::ops::Range<usize>| {
            let mut c = CoStats::default();
            r.for_each(|k| c.push(xs[k], ys[k]));
            c
        };
        let (mx, my) = (xs.iter().sum::<f64>() / 41.0, ys.iter().sum::<f64>() / 41.0);
        let two_pass = xs
            .iter()
            .zip(&ys)
            .map(|(x, y)| (x - mx) * (y - my))
            .sum::<f64>()
            / 40.0;
        for split in [0usize, 1, 17, 40, 41] {
            let m = of(0..split).merge(&of(split..41));
            assert_eq!(m.count, 41);
            assert!((m.covariance().unwrap() - two_pass).abs() < 1e-12 * two_pass.abs());
            assert!((m.mean_x - mx).abs() < 1e-13 && (m.mean_y - my).abs() < 1e-13);
        }
        assert!(of(0..1).covariance().is_none());
    }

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
    fn finite_size_law_matches_the_hasimoto_constant() {
        // One particle per cell, eta_inf = 1: the correction is 2.837297 b/L_b (1.7601 is
        // 2.837297 (3/4pi)^(1/3)).
        let lb = 10.0;
        let phi = 4.0 * std::f64::consts::PI / 3.0 / (lb * lb * lb);
        assert!((finite_size_correction(phi, 1, 1.0, 1.0) - 2.837297 / lb).abs() < 1e-5);
        // K's term carries S(0) = 0.097598 at phi = 0.3 (Carnahan–Starling), and a particle
        // with half a hard sphere's friction has half the term.
        let hs = crate::CoreShell::new(1.0, f64::INFINITY)
            .unwrap()
            .coefficients(2)
            .unwrap();
        let t = finite_size_terms(&hs, 0.3, 64, 2.0);
        assert!((t.k / t.dt - 0.097598).abs() < 1e-6);
        assert_eq!(t.dt, finite_size_correction(0.3, 64, 2.0, 1.0));
    }
}
