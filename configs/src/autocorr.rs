//! Integrated autocorrelation time of a scalar time series.

/// Integrated autocorrelation time `tau = 1 + 2 sum_{t=1..W} rho(t)` in units of the sampling
/// interval, with Sokal's automatic window: the smallest `W` with `W >= 3 tau(W)` (Sokal's
/// `c = 6` in his convention `tau_S = tau / 2`).
///
/// With this convention `tau` is the spacing between effectively independent samples: the
/// variance of the mean of `n` samples is `tau * var / n`; `tau = 1` for uncorrelated data.
/// Returns `None` for a constant series or one too short for the window to close
/// (`W` must stay below `n / 4`).
pub fn integrated_autocorrelation_time(x: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 16 {
        return None;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let c0 = d.iter().map(|v| v * v).sum::<f64>() / n as f64;
    if c0 <= 0.0 {
        return None;
    }
    let mut tau = 1.0;
    for t in 1..n / 4 {
        let ct = d[..n - t]
            .iter()
            .zip(&d[t..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / n as f64;
        tau += 2.0 * ct / c0;
        if t as f64 >= 3.0 * tau {
            return Some(tau.max(1.0));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{config_rng, uniform};

    /// AR(1) with coefficient a has tau = (1 + a) / (1 - a).
    #[test]
    fn ar1_series_gives_known_tau() {
        let a: f64 = 0.9;
        let mut rng = config_rng(3, 0);
        let mut x = 0.0;
        let series: Vec<f64> = (0..200_000)
            .map(|_| {
                // Sum of 12 uniforms minus 6: unit-variance, near-Gaussian noise.
                let e: f64 = (0..12).map(|_| uniform(&mut rng)).sum::<f64>() - 6.0;
                x = a * x + e;
                x
            })
            .collect();
        let tau = integrated_autocorrelation_time(&series).unwrap();
        let exact = (1.0 + a) / (1.0 - a);
        assert!((tau - exact).abs() < 0.1 * exact, "tau {tau} vs {exact}");
    }

    #[test]
    fn white_noise_has_tau_one() {
        let mut rng = config_rng(4, 0);
        let series: Vec<f64> = (0..50_000).map(|_| uniform(&mut rng)).collect();
        let tau = integrated_autocorrelation_time(&series).unwrap();
        assert!((tau - 1.0).abs() < 0.1, "{tau}");
        assert!(integrated_autocorrelation_time(&[1.0; 100]).is_none());
    }
}
