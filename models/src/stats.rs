//! Statistics of reported errors and of weighted fits, shared by the studies of `csm`
//! (`coverage`, `finite-size`, `error-model`) and open to the service.
//!
//! * [`coverage`]: are R independent estimates with reported standard errors (and degrees of
//!   freedom) consistent with their scatter? The chi-squared test about the inverse-variance
//!   weighted mean, the fractions within 1 and 2 standard errors of the other estimates, the
//!   scatter over the reported error, and the same chi-squared with each estimate's Student-t
//!   law mapped to a normal score (see `csm coverage`, docs/commands.md).
//! * [`fit_line`]: the weighted least-squares line `a + b x` with the standard errors of its
//!   coefficients (P. R. Bevington and D. K. Robinson, *Data Reduction and Error Analysis for
//!   the Physical Sciences*, 3rd ed. (2003), ch. 6).

use statrs::distribution::{ChiSquared, ContinuousCDF, Normal, StudentsT};
use thiserror::Error;

/// Why a line could not be fitted.
#[derive(Debug, Error, PartialEq)]
pub enum FitError {
    #[error(
        "a line fit needs as many values and standard errors as abscissae: {x} x, {y} y, {se} se"
    )]
    Lengths { x: usize, y: usize, se: usize },
    #[error("a line fit needs two distinct abscissae with finite values; got {points} point(s)")]
    Degenerate { points: usize },
}

/// A weighted least-squares line `intercept + slope x`, with the standard errors of both.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineFit {
    pub intercept: f64,
    pub intercept_se: f64,
    pub slope: f64,
    pub slope_se: f64,
}

/// The weighted least-squares line through `(x_i, y_i)` with weights `1 / se_i^2` (a zero
/// standard error is taken as 1e-15, so that such a point dominates instead of dividing by
/// zero). An error where the lengths differ or the fit is degenerate or not finite (fewer than
/// two distinct x).
pub fn fit_line(x: &[f64], y: &[f64], se: &[f64]) -> Result<LineFit, FitError> {
    if x.len() != y.len() || x.len() != se.len() {
        return Err(FitError::Lengths {
            x: x.len(),
            y: y.len(),
            se: se.len(),
        });
    }
    let w: Vec<f64> = se.iter().map(|s| 1.0 / (s * s).max(1e-30)).collect();
    let sw: f64 = w.iter().sum();
    let sx: f64 = w.iter().zip(x).map(|(w, x)| w * x).sum();
    let sy: f64 = w.iter().zip(y).map(|(w, y)| w * y).sum();
    let sxx: f64 = w.iter().zip(x).map(|(w, x)| w * x * x).sum();
    let sxy: f64 = w
        .iter()
        .zip(x.iter().zip(y))
        .map(|(w, (x, y))| w * x * y)
        .sum();
    let det = sw * sxx - sx * sx;
    let b = (sw * sxy - sx * sy) / det;
    let a = (sxx * sy - sx * sxy) / det;
    let fit = LineFit {
        intercept: a,
        intercept_se: (sxx / det).sqrt(),
        slope: b,
        slope_se: (sw / det).sqrt(),
    };
    let finite = [fit.intercept, fit.intercept_se, fit.slope, fit.slope_se]
        .iter()
        .all(|v| v.is_finite());
    if !(det > 0.0 && finite) {
        return Err(FitError::Degenerate { points: x.len() });
    }
    Ok(fit)
}

/// The coverage of one coefficient at one point.
#[derive(Clone, Debug, PartialEq)]
pub struct Coverage {
    pub seeds: usize,
    /// Inverse-variance weighted mean of the seeds' values.
    pub mean: f64,
    pub chi2: f64,
    pub dof: usize,
    /// Upper-tail probability of `chi2` on `dof` degrees of freedom.
    pub p: f64,
    pub within_1: f64,
    pub within_2: f64,
    /// Sample standard deviation of the values over the RMS of their reported errors.
    pub scatter_over_reported: f64,
    /// RMS of the reported standard errors.
    pub reported: f64,
    /// `sum u_r^2` of the t-calibrated normal scores, on `seeds` degrees of freedom.
    pub chi2_t: f64,
    /// Its upper-tail probability.
    pub p_t: f64,
    /// Median of the reported degrees of freedom.
    pub median_dof: f64,
}

impl Coverage {
    /// The CSV columns of [`Coverage::csv_fields`], in its order.
    pub const CSV_HEADER: &'static str = "seeds,mean,reported_stderr,median_stderr_dof,scatter_over_reported,chi2,dof,p,chi2_t,p_t,within_1,within_2";

    /// The statistics as CSV fields (the columns of [`Coverage::CSV_HEADER`]).
    pub fn csv_fields(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            self.seeds,
            self.mean,
            self.reported,
            self.median_dof,
            self.scatter_over_reported,
            self.chi2,
            self.dof,
            self.p,
            self.chi2_t,
            self.p_t,
            self.within_1,
            self.within_2
        )
    }
}

/// The coverage of R estimates `(value, standard error, degrees of freedom)`; `None` below
/// three estimates or with a standard error that is not positive and finite, or negligible
/// against its value (a coefficient that does not depend on the configuration, like Dr at
/// order 1).
pub fn coverage(with_dof: &[(f64, f64, f64)]) -> Option<Coverage> {
    let estimates: Vec<(f64, f64)> = with_dof.iter().map(|&(x, s, _)| (x, s)).collect();
    let r = estimates.len();
    if r < 3
        || estimates
            .iter()
            .any(|(x, s)| !(s.is_finite() && *s > 1e-12 * x.abs()))
    {
        return None;
    }
    let weighted = |skip: Option<usize>| {
        let (mut sw, mut swx) = (0.0, 0.0);
        for (i, (x, s)) in estimates.iter().enumerate() {
            if Some(i) != skip {
                let w = 1.0 / (s * s);
                sw += w;
                swx += w * x;
            }
        }
        (swx / sw, 1.0 / sw)
    };
    let (mean, _) = weighted(None);
    let chi2: f64 = estimates
        .iter()
        .map(|(x, s)| ((x - mean) / s).powi(2))
        .sum();
    let dof = r - 1;
    let p = ChiSquared::new(dof as f64).ok()?.sf(chi2);
    let (mut in1, mut in2) = (0usize, 0usize);
    let normal = Normal::standard();
    let mut chi2_t = 0.0;
    for (i, (x, s)) in estimates.iter().enumerate() {
        let (others, var) = weighted(Some(i));
        let z = (x - others) / (s * s + var).sqrt();
        in1 += usize::from(z.abs() <= 1.0);
        in2 += usize::from(z.abs() <= 2.0);
        let dof = with_dof[i].2;
        let u = if dof.is_finite() {
            let t = StudentsT::new(0.0, 1.0, dof).ok()?;
            // The upper tail where it is small, so that large |z| keep their precision.
            let tail = t.sf(z.abs()).clamp(1e-300, 0.5);
            -normal.inverse_cdf(tail)
        } else {
            z.abs()
        };
        chi2_t += u * u;
    }
    let p_t = ChiSquared::new(r as f64).ok()?.sf(chi2_t);
    let mut dofs: Vec<f64> = with_dof.iter().map(|e| e.2).collect();
    dofs.sort_by(f64::total_cmp);
    let median_dof = dofs[r / 2];
    let plain = estimates.iter().map(|(x, _)| x).sum::<f64>() / r as f64;
    let sd = (estimates
        .iter()
        .map(|(x, _)| (x - plain).powi(2))
        .sum::<f64>()
        / (r - 1) as f64)
        .sqrt();
    let reported = (estimates.iter().map(|(_, s)| s * s).sum::<f64>() / r as f64).sqrt();
    Some(Coverage {
        seeds: r,
        mean,
        chi2,
        dof,
        p,
        within_1: in1 as f64 / r as f64,
        within_2: in2 as f64 / r as f64,
        scatter_over_reported: sd / reported,
        reported,
        chi2_t,
        p_t,
        median_dof,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Honest errors of a known distribution: chi2 near its dof, coverage near 68 % and 95 %;
    /// errors reported half as large: rejected.
    #[test]
    fn honest_errors_pass_and_halved_errors_fail() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let normal = |rng: &mut rand::rngs::StdRng| {
            // Box-Muller.
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let honest: Vec<(f64, f64, f64)> = (0..400)
            .map(|i| {
                let s = 0.01 * (1.0 + (i % 3) as f64);
                (1.0 + s * normal(&mut rng), s, f64::INFINITY)
            })
            .collect();
        let c = coverage(&honest).unwrap();
        assert!(c.p > 0.01, "{c:?}");
        assert!(
            (c.within_1 - 0.683).abs() < 0.06 && (c.within_2 - 0.954).abs() < 0.03,
            "{c:?}"
        );
        assert!((c.scatter_over_reported - 1.0).abs() < 0.2, "{c:?}");
        assert!(c.p_t > 0.01, "{c:?}");
        let halved: Vec<(f64, f64, f64)> =
            honest.iter().map(|(x, s, d)| (*x, s / 2.0, *d)).collect();
        let c = coverage(&halved).unwrap();
        assert!(c.p < 1e-6 && c.p_t < 1e-6 && c.within_1 < 0.5, "{c:?}");
        assert!(coverage(&honest[..2]).is_none());
    }

    /// Means of 5 values with their own sample standard errors: unbiased, but t-distributed
    /// on 4 degrees of freedom. The plain chi-squared rejects them, the t-calibrated one
    /// accepts them; told the wrong (infinite) dof, it rejects them too.
    #[test]
    fn errors_from_few_values_pass_with_their_degrees_of_freedom() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let mut normal = move || {
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let estimates: Vec<(f64, f64, f64)> = (0..600)
            .map(|_| {
                let xs: Vec<f64> = (0..5).map(|_| 2.0 + 0.1 * normal()).collect();
                let s = csm_physics::extrapolation::Stats::from_values(&xs);
                (s.mean, s.standard_error().unwrap(), 4.0)
            })
            .collect();
        let c = coverage(&estimates).unwrap();
        assert!(c.p < 1e-6, "{c:?}");
        assert!(c.p_t > 0.01, "{c:?}");
        let as_if_normal: Vec<(f64, f64, f64)> = estimates
            .iter()
            .map(|(x, s, _)| (*x, *s, f64::INFINITY))
            .collect();
        assert!(coverage(&as_if_normal).unwrap().p_t < 1e-6);
    }

    #[test]
    fn line_fit_recovers_a_line_and_refuses_degenerate_input() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y: Vec<f64> = x.iter().map(|x| 2.0 - 0.5 * x).collect();
        let fit = fit_line(&x, &y, &[0.1; 4]).unwrap();
        assert!((fit.intercept - 2.0).abs() < 1e-12 && (fit.slope + 0.5).abs() < 1e-12);
        // Unweighted errors of a line through 4 equally spaced points, sigma = 0.1.
        assert!((fit.slope_se - 0.1 / 5f64.sqrt()).abs() < 1e-12, "{fit:?}");
        assert!(
            (fit.intercept_se - 0.1 * (0.7f64).sqrt()).abs() < 1e-12,
            "{fit:?}"
        );
        assert_eq!(
            fit_line(&[1.0, 1.0], &[1.0, 2.0], &[0.1, 0.1]),
            Err(FitError::Degenerate { points: 2 })
        );
        assert!(matches!(
            fit_line(&[1.0, 2.0], &[1.0], &[0.1, 0.1]),
            Err(FitError::Lengths { .. })
        ));
    }
}
