//! `H(q)` through the precision scheme (docs/hydrodynamic-function.md §2): per shell of wave
//! vectors, the base level's mean plus the per-configuration order differences plus the
//! geometric tail in L ([`crate::precision::extrapolate_in_order`], the same rule as the four
//! coefficients), then the finite-size term `c S(q)` with `c` the term of `Dt`
//! (Ladd's `1.7601 (phi/N)^(1/3) eta0/eta_inf`, scaled to the particle's `D0t`), and the
//! derived numbers light scattering compares with: `D(q)/D0 = H(q)/S(q)`, the principal peak
//! `q_m` of `S(q)` with `H(q_m)`, `Dc = K/S(0)` and the generalized Stokes–Einstein ratio.

use csm_configs::structure::{SkShell, extrapolate_s0, invert3};
use csm_configs::theory::s0_carnahan_starling;

use crate::extrapolation::{CoStats, Estimate, Stats, welch_satterthwaite};
use crate::precision::extrapolate_in_order;

/// Per shell, the running statistics of one level over its configurations: for the base level
/// the values, for an order-difference level the differences `X(L) - X(L_b)` of `h` and
/// `h_distinct` (`s` is the configuration's own `S(q)` at every level: it does not depend on L).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellStats {
    pub n2: u32,
    pub q: f64,
    pub count: u32,
    pub h: Stats,
    pub h_distinct: Stats,
    pub s: Stats,
}

/// Co-moments of `(X(L_b), X(L_h) - X(L_b))` of one shell over the configurations of the
/// last order-difference level, for `h` and `h_distinct`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ShellCovariance {
    pub h: CoStats,
    pub h_distinct: CoStats,
}

/// One configuration's shells (the values of a base level, the differences of an
/// order-difference level; `s` always the configuration's own `S(q)`).
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigShells {
    pub h: Vec<f64>,
    pub h_distinct: Vec<f64>,
    pub s: Vec<f64>,
}

/// The per-configuration values behind the base level and the last order-difference level
/// (whose configurations are the first ones of the base level): for the covariance of their
/// means, and for the exact standard error of the peak, a linear functional of them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ConfigValues {
    pub base: Vec<ConfigShells>,
    pub last_difference: Vec<ConfigShells>,
}

impl ConfigValues {
    /// Per shell, the co-moments of `(X(L_b), X(L_h) - X(L_b))` over the difference
    /// configurations; `None` when there are none or the shells differ.
    pub fn covariance(&self, shells: usize) -> Option<Vec<ShellCovariance>> {
        if self.last_difference.is_empty() {
            return None;
        }
        let mut out = vec![ShellCovariance::default(); shells];
        for (b, d) in self.base.iter().zip(&self.last_difference) {
            if b.h.len() != shells || d.h.len() != shells {
                return None;
            }
            for (i, c) in out.iter_mut().enumerate() {
                c.h.push(b.h[i], d.h[i]);
                c.h_distinct.push(b.h_distinct[i], d.h_distinct[i]);
            }
        }
        Some(out)
    }
}

/// One shell of the finished `H(q)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellEstimate {
    pub n2: u32,
    pub q: f64,
    pub count: u32,
    pub h: Estimate,
    pub h_distinct: Estimate,
    pub s: Estimate,
    /// `D(q)/D0 = H(q)/S(q)`.
    pub d_over_d0: Estimate,
}

/// The principal peak of `S(q)` and `H` there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peak {
    /// `q_m b`, the vertex of the count-weighted least-squares parabola of `S(q)` over the
    /// shells within [`PEAK_WINDOW`] of the largest smoothed `S(q)`.
    pub q: f64,
    pub s: Estimate,
    pub h: Estimate,
    pub h_distinct: Estimate,
}

/// The finished `H(q)` with its derived numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct HqEstimate {
    pub shells: Vec<ShellEstimate>,
    /// `None` when `S(q)` has no interior maximum below `q_max`.
    pub peak: Option<Peak>,
    /// The finite-size coefficient `c` of `H += c S(q)` (the `Dt` term).
    pub finite_size: f64,
    /// `S(0)` extrapolated from the shells with `q b <= 1` (a line in `q^2`); `None` with fewer
    /// than two such shells.
    pub s0_measured: Option<Estimate>,
    pub s0_carnahan_starling: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HqError {
    #[error("the levels' H(q) shells differ (shell {0}): not one box")]
    ShellMismatch(usize),
    #[error("a level of H(q) has fewer than two configurations")]
    TooFewConfigurations,
    #[error("H(q) is not finite at q b = {0}")]
    NonFinite(f64),
}

fn scaled(e: Estimate, shift: f64, extra_variance: f64, extra_dof: f64, sys: f64) -> Estimate {
    Estimate {
        value: e.value + shift,
        standard_error: (e.standard_error.powi(2) + extra_variance).sqrt(),
        systematic: e.systematic + sys,
        dof: welch_satterthwaite(&[
            (e.standard_error.powi(2), e.dof),
            (extra_variance, extra_dof),
        ]),
    }
}

fn plain(s: &Stats) -> Option<Estimate> {
    Some(Estimate {
        value: s.mean,
        standard_error: s.standard_error()?,
        systematic: 0.0,
        dof: (s.count - 1) as f64,
    })
}

/// Finishes `H(q)`: `base` the base level's shells, `series` per higher order the difference
/// levels' shells (increasing order, possibly none), `configs` the per-configuration values of
/// the base and the last difference level (`None`: the covariance of their means is taken as
/// zero, and the peak's standard error is the shells' added linearly, an upper bound).
/// `finite_size` is the `Dt` term of the same job and `eta_relative_systematic` the relative
/// systematic error of its `eta_inf` (carried into the term's systematic error as for `Dt`).
pub fn finish(
    base: &[ShellStats],
    series: &[(usize, Vec<ShellStats>)],
    configs: Option<&ConfigValues>,
    finite_size: f64,
    eta_relative_systematic: f64,
    phi: f64,
) -> Result<HqEstimate, HqError> {
    let covariance = configs.and_then(|c| c.covariance(base.len()));
    let covariance = covariance.as_deref();
    for (_, level) in series {
        if level.len() != base.len() {
            return Err(HqError::ShellMismatch(level.len().min(base.len())));
        }
        if let Some(i) = base.iter().zip(level).position(|(a, b)| a.n2 != b.n2) {
            return Err(HqError::ShellMismatch(i));
        }
    }
    let mut shells = Vec::with_capacity(base.len());
    for (i, b) in base.iter().enumerate() {
        let pick = |f: fn(&ShellStats) -> Stats| -> Vec<(usize, Stats)> {
            series.iter().map(|(l, level)| (*l, f(&level[i]))).collect()
        };
        // Only the base–last covariance is known per shell, so the tail's statistical error
        // is not propagated here.
        let last = series.len();
        let cov_of = |f: fn(&ShellCovariance) -> CoStats| {
            let c = covariance
                .and_then(|c| c.get(i))
                .and_then(|c| f(c).covariance())
                .map(|c| c / b.h.count as f64);
            move |i: usize, j: usize| if (i, j) == (0, last) { c } else { None }
        };
        let h = extrapolate_in_order(&b.h, &pick(|s| s.h), cov_of(|c| c.h))
            .ok_or(HqError::TooFewConfigurations)?;
        let hd = extrapolate_in_order(
            &b.h_distinct,
            &pick(|s| s.h_distinct),
            cov_of(|c| c.h_distinct),
        )
        .ok_or(HqError::TooFewConfigurations)?;
        let s = plain(&b.s).ok_or(HqError::TooFewConfigurations)?;
        // H(q) += c S(q), H_distinct += c (S(q) - 1); the statistical error of S enters through
        // c se(S), taken as independent of that of H.
        let term_variance = (finite_size * s.standard_error).powi(2);
        let h = scaled(
            h,
            finite_size * s.value,
            term_variance,
            s.dof,
            (finite_size * s.value).abs() * eta_relative_systematic,
        );
        let hd = scaled(
            hd,
            finite_size * (s.value - 1.0),
            term_variance,
            s.dof,
            (finite_size * (s.value - 1.0)).abs() * eta_relative_systematic,
        );
        // Independent errors: an upper bound (H and S of the same configurations are
        // positively correlated).
        let d_over_d0 = ratio(&h, &s);
        for v in [h.value, hd.value, s.value, d_over_d0.value] {
            if !v.is_finite() {
                return Err(HqError::NonFinite(b.q));
            }
        }
        shells.push(ShellEstimate {
            n2: b.n2,
            q: b.q,
            count: b.count,
            h,
            h_distinct: hd,
            s,
            d_over_d0,
        });
    }
    let sk: Vec<SkShell> = base
        .iter()
        .filter_map(|b| {
            Some(SkShell {
                k: b.q,
                n2: b.n2,
                s: b.s.mean,
                std_err: b.s.standard_error()?,
                vectors: b.count as usize / 2,
            })
        })
        .collect();
    let s0_measured = extrapolate_s0(&sk, 1.0).map(|(v, se)| Estimate {
        value: v,
        standard_error: se,
        systematic: 0.0,
        dof: base.first().map_or(0.0, |b| (b.s.count - 1) as f64),
    });
    Ok(HqEstimate {
        peak: peak(&shells, configs.map(|c| (c, finite_size))),
        shells,
        finite_size,
        s0_measured,
        s0_carnahan_starling: s0_carnahan_starling(phi),
    })
}

/// Half-width in `q b` of the window of shells that the peak's parabolas are fitted over
/// (the main peak of hard-sphere `S(q)` is about 1/b wide at phi = 0.45).
pub const PEAK_WINDOW: f64 = 0.3;

/// Shells closer than this in `q b` are averaged to find the peak's neighbourhood.
const PEAK_SMOOTHING: f64 = 0.2;

/// The principal peak can not lie below this `q b` (the small-q rise of `S` is no peak).
const PEAK_Q_MIN: f64 = 1.5;

/// The count-weighted least-squares parabola `y = c0 + c1 x + c2 x^2`, `x = q_j - q`, through
/// the points `(q_j, count_j)`: for each coefficient the weights `a_j` with `c_k = sum a_j
/// y_j`, so `c0` is the fitted value at `q`. `None` with fewer than three distinct `q`.
fn parabola(points: &[(f64, f64)], q: f64) -> Option<[Vec<f64>; 3]> {
    let mut distinct: Vec<f64> = points.iter().map(|p| p.0).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    if distinct.len() < 3 {
        return None;
    }
    let mut m = [[0.0f64; 3]; 3];
    for &(qj, w) in points {
        let x = qj - q;
        let p = [1.0, x, x * x];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v += w * p[r] * p[c];
            }
        }
    }
    let inv = invert3(&m)?;
    if inv.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    Some(inv.map(|row| {
        points
            .iter()
            .map(|&(qj, w)| {
                let x = qj - q;
                w * (row[0] + row[1] * x + row[2] * x * x)
            })
            .collect()
    }))
}

/// `sum_j a_j X_j` of one quantity over the window (indices into `shells`), its errors the
/// shells' added linearly with the weights' magnitudes: an upper bound, replaced by the exact
/// error where the per-configuration values are known ([`exact_error`]).
fn fitted(
    shells: &[ShellEstimate],
    window: &[usize],
    weights: &[f64],
    pick: fn(&ShellEstimate) -> Estimate,
) -> Estimate {
    let mut e = Estimate {
        value: 0.0,
        standard_error: 0.0,
        systematic: 0.0,
        dof: f64::INFINITY,
    };
    for (&j, a) in window.iter().zip(weights) {
        let x = pick(&shells[j]);
        e.value += a * x.value;
        e.standard_error += a.abs() * x.standard_error;
        e.systematic += a.abs() * x.systematic;
        e.dof = e.dof.min(x.dof);
    }
    e
}

/// The standard error of `sum_j a_j X_j` over the window from the per-configuration values:
/// `x(k) = sum_j a_j x_j(k)` on each base configuration (with the finite-size term `c S`
/// folded in), `d(k)` likewise of the differences, and the variance of `mean x + mean d`.
fn exact_error(
    configs: &ConfigValues,
    window: &[usize],
    weights: &[f64],
    base_value: impl Fn(&ConfigShells, usize) -> f64,
    difference_value: impl Fn(&ConfigShells, usize) -> f64,
) -> Option<(f64, f64)> {
    let combine = |c: &ConfigShells, f: &dyn Fn(&ConfigShells, usize) -> f64| {
        window
            .iter()
            .zip(weights)
            .map(|(&j, a)| a * f(c, j))
            .sum::<f64>()
    };
    let xs: Vec<f64> = configs
        .base
        .iter()
        .map(|c| combine(c, &base_value))
        .collect();
    let x = Stats::from_values(&xs);
    let mut variance = x.standard_error()?.powi(2);
    let mut parts = vec![(variance, (x.count - 1) as f64)];
    if !configs.last_difference.is_empty() {
        let ds: Vec<f64> = configs
            .last_difference
            .iter()
            .map(|c| combine(c, &difference_value))
            .collect();
        let d = Stats::from_values(&ds);
        let mut co = CoStats::default();
        for (a, b) in xs.iter().zip(&ds) {
            co.push(*a, *b);
        }
        let se_d = d.standard_error()?.powi(2);
        variance += se_d + 2.0 * co.covariance().unwrap_or(0.0) / x.count as f64;
        parts.push((se_d, (d.count - 1) as f64));
    }
    Some((variance.max(0.0).sqrt(), welch_satterthwaite(&parts)))
}

fn peak(shells: &[ShellEstimate], configs: Option<(&ConfigValues, f64)>) -> Option<Peak> {
    // The neighbourhood of the peak: the largest count-weighted mean of S over shells within
    // PEAK_SMOOTHING, beyond PEAK_Q_MIN.
    let smoothed = |q: f64| {
        let (mut sum, mut w) = (0.0, 0.0);
        for s in shells.iter().filter(|s| (s.q - q).abs() <= PEAK_SMOOTHING) {
            sum += s.count as f64 * s.s.value;
            w += s.count as f64;
        }
        sum / w
    };
    let centre = shells
        .iter()
        .filter(|s| s.q >= PEAK_Q_MIN)
        .max_by(|a, b| smoothed(a.q).total_cmp(&smoothed(b.q)))?
        .q;
    // The window: the shells within PEAK_WINDOW of the centre, at least the five nearest.
    let mut window: Vec<usize> = (0..shells.len()).collect();
    window.sort_by(|&a, &b| {
        (shells[a].q - centre)
            .abs()
            .total_cmp(&(shells[b].q - centre).abs())
    });
    let inside = window
        .iter()
        .filter(|&&j| (shells[j].q - centre).abs() <= PEAK_WINDOW)
        .count();
    window.truncate(inside.max(5));
    // No interior maximum: the window must reach both sides of its centre.
    let qs = || window.iter().map(|&j| shells[j].q);
    if !(qs().any(|q| q < centre) && qs().any(|q| q > centre)) {
        return None;
    }
    let points: Vec<(f64, f64)> = window
        .iter()
        .map(|&j| (shells[j].q, shells[j].count as f64))
        .collect();
    // Vertex of the fitted parabola of S, from its slope and curvature at the centre.
    let [_, slope, half_curvature] =
        parabola(&points, centre)?.map(|w| fitted(shells, &window, &w, |s| s.s).value);
    let (lo, hi) = qs().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
        (lo.min(q), hi.max(q))
    });
    let q_m = if half_curvature < 0.0 {
        (centre - slope / (2.0 * half_curvature)).clamp(lo, hi)
    } else {
        centre
    };
    let [weights, _, _] = parabola(&points, q_m)?;
    let mut peak = Peak {
        q: q_m,
        s: fitted(shells, &window, &weights, |s| s.s),
        h: fitted(shells, &window, &weights, |s| s.h),
        h_distinct: fitted(shells, &window, &weights, |s| s.h_distinct),
    };
    // With the per-configuration values the fitted values' errors are exact: each is a fixed
    // linear combination of the same configurations' shells.
    if let Some((configs, c)) = configs {
        let exact = [
            exact_error(configs, &window, &weights, |x, j| x.s[j], |_, _| 0.0),
            exact_error(
                configs,
                &window,
                &weights,
                |x, j| x.h[j] + c * x.s[j],
                |x, j| x.h[j],
            ),
            exact_error(
                configs,
                &window,
                &weights,
                |x, j| x.h_distinct[j] + c * (x.s[j] - 1.0),
                |x, j| x.h_distinct[j],
            ),
        ];
        for (e, exact) in [&mut peak.s, &mut peak.h, &mut peak.h_distinct]
            .into_iter()
            .zip(exact)
        {
            if let Some((se, dof)) = exact {
                e.standard_error = se;
                e.dof = dof;
            }
        }
    }
    Some(peak)
}

/// `v = a^p b^q` (`p, q = ±1`) with the relative errors of independent `a` and `b` added in
/// quadrature, and their relative systematic errors likewise.
fn relative_combination(v: f64, a: &Estimate, b: &Estimate) -> Estimate {
    let rel = |x: f64, e: &Estimate| x / e.value;
    Estimate {
        value: v,
        standard_error: v.abs()
            * (rel(a.standard_error, a).powi(2) + rel(b.standard_error, b).powi(2)).sqrt(),
        systematic: v.abs() * (rel(a.systematic, a).powi(2) + rel(b.systematic, b).powi(2)).sqrt(),
        dof: a.dof.min(b.dof),
    }
}

/// `a / b`, errors as independent ([`relative_combination`]).
pub fn ratio(a: &Estimate, b: &Estimate) -> Estimate {
    relative_combination(a.value / b.value, a, b)
}

/// `a b`, errors as independent ([`relative_combination`]).
pub fn product(a: &Estimate, b: &Estimate) -> Estimate {
    relative_combination(a.value * b.value, a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(values: &[f64]) -> Stats {
        Stats::from_values(values)
    }

    #[test]
    fn peak_of_a_parabola_is_found_exactly() {
        // S(q) = 2 - (q - 3.3)^2 on bins at q = 1, 2, 3, 4, 5 with one shell each.
        let shells: Vec<ShellStats> = (1..=5u32)
            .map(|k| {
                let q = k as f64;
                let s = 2.0 - (q - 3.3) * (q - 3.3);
                ShellStats {
                    n2: k * k,
                    q,
                    count: 6,
                    h: stats(&[0.5 + 0.1 * q, 0.5 + 0.1 * q + 1e-3]),
                    h_distinct: stats(&[0.1 * q, 0.1 * q + 1e-3]),
                    s: stats(&[s, s + 1e-3]),
                }
            })
            .collect();
        let e = finish(&shells, &[], None, 0.0, 0.0, 0.25).unwrap();
        let p = e.peak.unwrap();
        // The same from per-configuration values: the two configurations' shells.
        let configs = ConfigValues {
            base: (0..2)
                .map(|k| ConfigShells {
                    h: shells
                        .iter()
                        .map(|s| s.h.mean + (k as f64 - 0.5) * 1e-3)
                        .collect(),
                    h_distinct: shells
                        .iter()
                        .map(|s| s.h_distinct.mean + (k as f64 - 0.5) * 1e-3)
                        .collect(),
                    s: shells
                        .iter()
                        .map(|s| s.s.mean + (k as f64 - 0.5) * 1e-3)
                        .collect(),
                })
                .collect(),
            last_difference: Vec::new(),
        };
        let exact = finish(&shells, &[], Some(&configs), 0.0, 0.0, 0.25).unwrap();
        let q = exact.peak.unwrap();
        // Every shell moves by the same 1e-3 between the two configurations and the weights
        // sum to one: the peak moves by 1e-3, a standard error of 5e-4.
        assert!(
            (q.h.standard_error - 5e-4).abs() < 1e-9,
            "{}",
            q.h.standard_error
        );
        assert!((q.h.value - p.h.value).abs() < 1e-12);
        assert!((p.q - 3.3).abs() < 1e-9, "{}", p.q);
        // H is linear in q: the parabola through three points reproduces it.
        assert!((p.h.value - (0.5 + 0.1 * 3.3 + 5e-4)).abs() < 1e-9);
        assert!((p.s.value - (2.0 + 5e-4)).abs() < 1e-9);
    }

    #[test]
    fn finite_size_term_scales_with_s() {
        let shell = ShellStats {
            n2: 1,
            q: 1.0,
            count: 6,
            h: stats(&[0.5, 0.6]),
            h_distinct: stats(&[-0.1, 0.0]),
            s: stats(&[0.2, 0.4]),
        };
        let e = finish(&[shell], &[], None, 0.1, 0.0, 0.25).unwrap();
        let s = &e.shells[0];
        assert!((s.h.value - (0.55 + 0.1 * 0.3)).abs() < 1e-12);
        assert!((s.h_distinct.value - (-0.05 + 0.1 * (0.3 - 1.0))).abs() < 1e-12);
        // Without an order series there is no claim on the truncation error.
        assert!(s.h.systematic.is_infinite());
    }
}
