//! The precision scheme: how the averages of a few cheap levels become one extrapolated
//! transport coefficient with an error bar (multipole-formalism.md 5.5 and 6.3).
//!
//! Levels, all on the same seeded configurations (configuration k of a level is
//! `csm_configs::generate(seed, k, N, phi)`, so a smaller level's configurations are the first
//! ones of a larger level with the same N):
//!
//! * **base**: `M_b` configurations at order `L_b` (default 3) with the two-body correction;
//!   its mean `<X(L_b)>` carries almost all the statistical error;
//! * **order series**: the first `M_d` of them also at the orders `L_b + 1 ..= L_h`, recorded
//!   as per-configuration differences `X(L) - X(L_b)`. The differences of one configuration are
//!   strongly correlated, so a few configurations fix `<X(L_h) - X(L_b)>` well;
//! * **tail**: the convergence beyond `L_h`, from the last two steps
//!   `s_{h-1} = <X(L_h - 1) - X(L_h - 2)>`, `s_h = <X(L_h) - X(L_h - 1)>`: when they shrink
//!   geometrically (`0 < r = s_h / s_{h-1} < 0.8`, both resolved beyond twice their standard
//!   error) the geometric tail `s_h r / (1 - r)` is added and counted as systematic error in
//!   full; otherwise nothing is added and `|s_h|` is the systematic error;
//! * **finite size** (Dt and K only, [`crate::extrapolation::finite_size_correction`]):
//!   Ladd's `1.7601 (phi/N)^(1/3) eta0/eta_inf (D0t_hs/D0t)` with this scheme's own `eta_inf`,
//!   times `S(0)` (Carnahan–Starling) for K. `Dr` and `eta_inf` depend weakly on N and are
//!   not corrected.
//!
//! `X_inf = <X(L_b)> + <X(L_h) - X(L_b)> + tail (+ finite size)`, standard error
//! `hypot(se_base, se_difference)`, systematic error as above.

use crate::extrapolation::{Estimate, Stats, carnahan_starling_s0, finite_size_correction};

/// Ratio of the last two order steps below which the tail is taken as geometric.
pub const GEOMETRIC_RATIO_MAX: f64 = 0.8;

/// Method string recorded with every extrapolated result.
pub const METHOD: &str = "base <X(L_b)> + per-configuration <X(L_h) - X(L_b)> + geometric tail in L (systematic) + Ladd finite-size term for Dt and K";

/// The order series of one observable on the difference subset: `(L, stats of X(L) - X(L_b))`
/// for `L = L_b + 1 ..= L_h`, in increasing order.
pub type OrderSeries = [(usize, Stats)];

/// The L-extrapolated estimate of one observable, or `None` when a level has fewer than two
/// configurations.
pub fn extrapolate_in_order(base: &Stats, series: &OrderSeries) -> Option<Estimate> {
    let se_base = base.standard_error()?;
    let Some((_, last)) = series.last() else {
        // No order series: the base level as it is, with no claim on the truncation error.
        return Some(Estimate {
            value: base.mean,
            standard_error: se_base,
            systematic: f64::INFINITY,
        });
    };
    let se_diff = last.standard_error()?;
    // Step means: D(L) - D(L-1), with D(L_b) = 0.
    let cumulative: Vec<(f64, f64)> = std::iter::once((0.0, 0.0))
        .chain(
            series
                .iter()
                .map(|(_, s)| (s.mean, s.standard_error().unwrap_or(0.0))),
        )
        .collect();
    let steps: Vec<(f64, f64)> = cumulative
        .windows(2)
        .map(|w| (w[1].0 - w[0].0, w[1].1.max(w[0].1)))
        .collect();
    let (tail, systematic) = match steps.as_slice() {
        [.., (s1, se1), (s2, _)] => {
            let r = s2 / s1;
            if s1.abs() > 2.0 * se1 && r > 0.0 && r < GEOMETRIC_RATIO_MAX {
                let tail = s2 * r / (1.0 - r);
                (tail, tail.abs())
            } else {
                (0.0, s2.abs())
            }
        }
        [(s, _)] => (0.0, s.abs()),
        [] => (0.0, f64::INFINITY),
    };
    Some(Estimate {
        value: base.mean + last.mean + tail,
        standard_error: se_base.hypot(se_diff),
        systematic,
    })
}

/// The four coefficients after extrapolation in L and the finite-size terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrapolated {
    pub dt: Estimate,
    pub dr: Estimate,
    pub k: Estimate,
    pub eta: Option<Estimate>,
    /// The finite-size terms added to Dt and K.
    pub dt_finite_size: f64,
    pub k_finite_size: f64,
}

/// Adds the finite-size terms to L-extrapolated estimates at `n` particles. The terms use
/// `eta` (or 1 + 2.5 phi [A_20] when no stresslet is available) and `a10_normalized =
/// A_10/A_10^hs`; their uncertainty from that of `eta` is added to the systematic error.
#[allow(clippy::too_many_arguments)] // one input per coefficient and its inputs
pub fn with_finite_size(
    dt: Estimate,
    dr: Estimate,
    k: Estimate,
    eta: Option<Estimate>,
    phi: f64,
    n: usize,
    a10_normalized: f64,
    dilute_eta: f64,
) -> Extrapolated {
    let eta_value = eta.map_or(dilute_eta, |e| e.value);
    let term = finite_size_correction(phi, n, eta_value, a10_normalized);
    let eta_rel = eta.map_or(0.5, |e| (e.standard_error + e.systematic) / e.value);
    let s0 = carnahan_starling_s0(phi);
    let shift = |e: Estimate, t: f64| Estimate {
        value: e.value + t,
        standard_error: e.standard_error,
        systematic: e.systematic + t.abs() * eta_rel,
    };
    Extrapolated {
        dt: shift(dt, term),
        dr,
        k: shift(k, term * s0),
        eta,
        dt_finite_size: term,
        k_finite_size: term * s0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(values: &[f64]) -> Stats {
        Stats::from_values(values)
    }

    /// A geometric law X(L) = X_inf + c q^L is recovered exactly from three orders.
    #[test]
    fn geometric_convergence_is_extrapolated_exactly() {
        let (x_inf, c, q) = (0.5, 0.2, 0.5f64);
        let x = |l: usize, jitter: f64| x_inf + c * q.powi(l as i32) + jitter;
        let base = stats(&[x(3, 0.01), x(3, -0.01), x(3, 0.0)]);
        // Per-configuration differences cancel the configuration-to-configuration jitter.
        let series: Vec<(usize, Stats)> = (4..=5)
            .map(|l| (l, stats(&[x(l, 1e-6) - x(3, 0.0), x(l, -1e-6) - x(3, 0.0)])))
            .collect();
        let e = extrapolate_in_order(&base, &series).unwrap();
        assert!((e.value - x_inf).abs() < 1e-9, "{e:?}");
        assert!((e.systematic - c * q.powi(5)).abs() < 1e-9);
    }

    /// Steps that do not shrink (or change sign) add nothing and count in full as systematic.
    #[test]
    fn non_geometric_steps_are_not_extrapolated() {
        let base = stats(&[1.0, 1.1]);
        let series = vec![(4, stats(&[0.01, 0.0101])), (5, stats(&[0.005, 0.0051]))]; // steps 0.01005, -0.005
        let e = extrapolate_in_order(&base, &series).unwrap();
        assert!((e.value - (1.05 + 0.00505)).abs() < 1e-12);
        assert!((e.systematic - 0.005).abs() < 1e-12);
        let none = extrapolate_in_order(&base, &[]).unwrap();
        assert_eq!(none.systematic, f64::INFINITY);
        assert!(extrapolate_in_order(&stats(&[1.0]), &series).is_none());
    }

    /// The finite-size term: Ladd's law for hard spheres, scaled by S(0) for K.
    #[test]
    fn finite_size_terms_follow_ladd() {
        let e = |v| Estimate {
            value: v,
            standard_error: 0.0,
            systematic: 0.0,
        };
        let r = with_finite_size(
            e(0.42),
            e(0.8),
            e(0.18),
            Some(e(2.17)),
            0.25,
            64,
            1.0,
            1.625,
        );
        let want = 1.7601 * (0.25f64 / 64.0).cbrt() / 2.17;
        assert!((r.dt.value - 0.42 - want).abs() < 1e-12);
        assert!((r.k.value - 0.18 - want * carnahan_starling_s0(0.25)).abs() < 1e-12);
        assert_eq!(r.dr.value, 0.8);
    }
}
