//! The result of a job from its merged levels: the per-level averages as they are, and the
//! coefficients extrapolated by the precision scheme (`csm_physics::precision`): the base
//! level (no `reference_order`; the largest N, then the highest order, of those with
//! order-difference levels if any), plus its order-difference levels (same N and two-body
//! flag, `reference_order` = the base's order), plus the geometric tail in L, plus the
//! finite-size term for Dt and K at the base's N.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use csm_physics::extrapolation::{CoStats, Stats};
use csm_physics::hq_estimate::{self, ConfigValues, ShellStats};
use csm_physics::multipole::hydrodynamic_function::{shell_counts, wave_number};
use csm_physics::precision::{
    FiniteSizeCovariance, METHOD, MIN_RELIABLE_FINITE_SIZE_N, Observables, Tally,
};
use csm_physics::single_particle::Coefficients as ParticleCoefficients;
use csm_shared::service::{
    Coefficients, Estimate, Extrapolation, HqPeak, HqResult, HqShellResult, JobResult, JobSpec,
    LevelResult, LevelSpec, Partial, Provenance,
};

/// How configuration k of a level is made (recorded in every result).
pub const CONFIGURATIONS: &str = "csm_configs::generate(seed, k, N, phi), k = 0..configs: equilibrium hard spheres, ChaCha8, one stream per configuration";

/// The order-difference levels of base level `b` of a plan, by increasing order.
pub fn series_of(plan: &[LevelSpec], b: usize) -> Vec<usize> {
    let base = &plan[b];
    let mut s: Vec<usize> = (0..plan.len())
        .filter(|&i| base.is_base_of(&plan[i]))
        .collect();
    s.sort_by_key(|&i| plan[i].order);
    s
}

/// Index of the base level of a plan: among the levels without a reference order, those with
/// an order series first, then the largest N, then the highest order.
pub fn base_level(plan: &[LevelSpec]) -> Option<usize> {
    (0..plan.len())
        .filter(|&i| plan[i].reference_order.is_none())
        .max_by_key(|&i| {
            (
                !series_of(plan, i).is_empty(),
                plan[i].n,
                plan[i].order,
                plan[i].two_body,
            )
        })
}

/// The levels' specifications, in order.
fn plan_of(levels: &[LevelResult]) -> Vec<LevelSpec> {
    levels.iter().map(|l| l.level).collect()
}

fn wire(
    e: csm_physics::extrapolation::Estimate,
    finite_size: Option<f64>,
    residual: Option<f64>,
) -> Estimate {
    Estimate {
        value: e.value,
        stderr: Some(e.standard_error),
        systematic: e.systematic.is_finite().then_some(e.systematic),
        finite_size,
        finite_size_residual: residual,
        dof: e.dof.is_finite().then_some(e.dof),
        total: None,
        target: None,
        met: None,
    }
}

/// The extrapolated coefficients, the note on how, whether they were extrapolated in L, and
/// the warnings.
struct Extrapolated {
    coefficients: Coefficients,
    note: String,
    in_order: bool,
    warnings: Vec<String>,
    hq: Option<HqResult>,
}

/// A level's merged statistics as the precision scheme keeps them (`m2` exact, as merged).
fn observables(p: &Partial) -> Observables<Stats> {
    Observables {
        dt: p.dt.into(),
        dr: p.dr.into(),
        k: p.k.into(),
        eta: p.eta.map(Into::into),
    }
}

/// The extrapolated coefficients, or why there are none; `H(q)` too when `hq` is given (the
/// per-shell covariance of the base and the last difference level, if known).
fn extrapolate(
    spec: &JobSpec,
    coefficients: &ParticleCoefficients,
    levels: &[LevelResult],
    partials: &[Partial],
    series_covariance: &[Option<Observables<CoStats>>],
    b: usize,
    hq: Option<Option<&ConfigValues>>,
) -> Result<Extrapolated, String> {
    let series = series_of(&plan_of(levels), b);
    let base = &levels[b];
    let tally = Tally {
        base: observables(&partials[b]),
        series: series
            .iter()
            .map(|&i| (levels[i].level.order as usize, observables(&partials[i])))
            .collect(),
        series_covariance: series
            .iter()
            .map(|&i| series_covariance.get(i).copied().flatten())
            .collect(),
        finite_size_covariance: partials[b].dt_eta.zip(partials[b].k_eta).map(|(dt, k)| {
            FiniteSizeCovariance {
                dt_eta: dt.into(),
                k_eta: k.into(),
            }
        }),
    };
    let e = tally
        .finish(coefficients, spec.phi, base.level.n as usize)
        .map_err(|e| e.to_string())?;
    let orders: Vec<String> = series
        .iter()
        .map(|&i| levels[i].level.order.to_string())
        .collect();
    let note = if series.is_empty() {
        format!(
            "base level {b} (N = {}, L = {}, two-body {}) with the finite-size term for Dt and K; no order-difference levels, so no extrapolation in L (systematic error unknown)",
            base.level.n, base.level.order, base.level.two_body
        )
    } else {
        format!(
            "base level {b} (N = {}, L = {}, two-body {}, {} configurations) + differences to L = {} on the first {} configurations + geometric tail in L; finite-size terms Dt {:+.5}, K {:+.5}",
            base.level.n,
            base.level.order,
            base.level.two_body,
            base.configs,
            orders.join(", "),
            series.iter().map(|&i| levels[i].configs).min().unwrap_or(0),
            e.dt_finite_size,
            e.k_finite_size
        )
    };
    let n = base.level.n as usize;
    let mut warnings = Vec::new();
    if n < MIN_RELIABLE_FINITE_SIZE_N {
        warnings.push(format!(
            "N = {n} is below {MIN_RELIABLE_FINITE_SIZE_N}, the smallest N at which Ladd's finite-size law was checked: the finite-size terms (Dt {:+.4}, K {:+.4}) and hence Dt and K are unreliable beyond their error bars",
            e.dt_finite_size, e.k_finite_size
        ));
    }
    let hq = match (hq, spec.hq_qmax) {
        (Some(configs), Some(q_max)) => Some(hq_result(
            spec,
            q_max,
            &e,
            base.level.n as usize,
            partials,
            b,
            &series,
            levels,
            configs,
        )?),
        _ => None,
    };
    Ok(Extrapolated {
        hq,
        coefficients: Coefficients {
            dt: wire(
                e.dt,
                Some(e.dt_finite_size),
                Some(e.finite_size_residual.dt),
            ),
            dr: wire(e.dr, None, Some(e.finite_size_residual.dr)),
            k: wire(e.k, Some(e.k_finite_size), Some(e.finite_size_residual.k)),
            eta: e.eta.map(|x| wire(x, None, e.finite_size_residual.eta)),
        },
        note,
        in_order: !series.is_empty(),
        warnings,
    })
}

/// `H(q)` of the base level `b` and its order series, finished by the precision scheme.
#[allow(clippy::too_many_arguments)]
fn hq_result(
    spec: &JobSpec,
    q_max: f64,
    e: &csm_physics::precision::Extrapolated,
    n: usize,
    partials: &[Partial],
    b: usize,
    series: &[usize],
    levels: &[LevelResult],
    configs: Option<&ConfigValues>,
) -> Result<HqResult, String> {
    let box_length = csm_configs::box_edge(n, spec.phi);
    let shells_of = |p: &Partial| -> Result<Vec<ShellStats>, String> {
        let hq =
            p.hq.as_ref()
                .ok_or("a level of an H(q) job has no H(q) statistics")?;
        let counts = shell_counts(hq.n2.last().copied().unwrap_or(0));
        Ok((0..hq.n2.len())
            .map(|i| ShellStats {
                n2: hq.n2[i],
                q: wave_number(box_length, hq.n2[i]),
                count: counts.get(&hq.n2[i]).copied().unwrap_or(0),
                h: hq.h[i].into(),
                h_distinct: hq.h_distinct[i].into(),
                s: hq.s[i].into(),
            })
            .collect())
    };
    let base = shells_of(&partials[b])?;
    let series: Vec<(usize, Vec<ShellStats>)> = series
        .iter()
        .map(|&i| Ok((levels[i].level.order as usize, shells_of(&partials[i])?)))
        .collect::<Result<_, String>>()?;
    let eta_rel = e.eta.map_or(0.5, |x| x.systematic / x.value);
    let h = hq_estimate::finish(&base, &series, configs, e.dt_finite_size, eta_rel, spec.phi)
        .map_err(|e| e.to_string())?;
    let wire_plain = |x: csm_physics::extrapolation::Estimate| wire(x, None, None);
    let k = e.k;
    let s0_cs = csm_physics::extrapolation::Estimate {
        value: h.s0_carnahan_starling,
        standard_error: 0.0,
        systematic: 0.0,
        dof: f64::INFINITY,
    };
    Ok(HqResult {
        q_max,
        box_length,
        finite_size: h.finite_size,
        shells: h
            .shells
            .iter()
            .map(|s| HqShellResult {
                n2: s.n2,
                q: s.q,
                count: s.count,
                h: wire_plain(s.h),
                h_distinct: wire_plain(s.h_distinct),
                s: wire_plain(s.s),
                d_over_d0: wire_plain(s.d_over_d0),
            })
            .collect(),
        peak: h.peak.map(|p| HqPeak {
            q: p.q,
            h: wire_plain(p.h),
            h_distinct: wire_plain(p.h_distinct),
            s: wire_plain(p.s),
        }),
        s0_measured: h.s0_measured.map(wire_plain),
        s0_carnahan_starling: h.s0_carnahan_starling,
        dc: Some(wire_plain(hq_estimate::ratio(&k, &s0_cs))),
        dc_measured_s0: h
            .s0_measured
            .filter(|s| s.value > 0.0)
            .map(|s| wire_plain(hq_estimate::ratio(&k, &s))),
        gse: e
            .eta
            .map(|eta| wire_plain(hq_estimate::product(&e.dt, &eta))),
        note: format!(
            "H(q) per shell of q = 2 pi n / L (L = {box_length:.4} b) up to q b = {q_max}: base level {b} plus the order differences plus the geometric tail in L, plus the finite-size term {:.5} S(q) (the Dt term times S(q)); errors of S(q) and of the term added independently; D(q)/D0 = H/S with independent errors (an upper bound); peak: vertex of the least-squares parabola of S(q) over the shells within 0.3/b of its largest value, H and H_distinct fitted over the same shells there, their standard errors from the per-configuration values of the fit (exact); Dc = K/S(0)",
            h.finite_size
        ),
    })
}

/// The particle's own coefficients (to order 2, enough for the finite-size inputs), computed
/// once per particle model and kept for the life of the process (bounded).
pub fn particle_coefficients(gamma: f64, y: f64) -> Result<Arc<ParticleCoefficients>, String> {
    type Cache = Mutex<HashMap<(u64, u64), Arc<ParticleCoefficients>>>;
    const MAX_MODELS: usize = 4096;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (gamma.to_bits(), y.to_bits());
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(c) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return Ok(c.clone());
    }
    let c = Arc::new(
        csm_physics::CoreShell::new(gamma, y)
            .and_then(|p| p.coefficients(2))
            .map_err(|e| e.to_string())?,
    );
    let mut map = cache.lock().unwrap_or_else(|e| e.into_inner());
    if map.len() >= MAX_MODELS {
        map.clear();
    }
    map.insert(key, c.clone());
    Ok(c)
}

/// The result of a job: `levels` as shown, `partials` their merged statistics (one per level).
pub fn build_result(
    spec: &JobSpec,
    complete: bool,
    levels: Vec<LevelResult>,
    partials: &[Partial],
    series_covariance: &[Option<Observables<CoStats>>],
    hq_configs: Option<&ConfigValues>,
    worker_hosts: Vec<String>,
) -> JobResult {
    let provenance = Provenance {
        code_version: csm_shared::CODE_VERSION.to_string(),
        seed: spec.seed,
        configurations: CONFIGURATIONS.to_string(),
        counts: levels.iter().map(|l| l.configs).collect(),
        worker_hosts,
        ewald_tolerance: spec.ewald_tolerance,
    };
    let mut hq = None;
    let (coefficients, extrapolation) = match (complete, base_level(&plan_of(&levels))) {
        (true, Some(b)) => match particle_coefficients(spec.gamma, spec.y).and_then(|c| {
            extrapolate(
                spec,
                &c,
                &levels,
                partials,
                series_covariance,
                b,
                Some(hq_configs),
            )
        }) {
            Ok(x) => (
                {
                    hq = x.hq;
                    Some(x.coefficients)
                },
                Some(Extrapolation {
                    extrapolated: x.in_order,
                    method: METHOD.to_string(),
                    from_level: b,
                    note: x.note,
                    warnings: x.warnings,
                    stopping: None,
                }),
            ),
            Err(why) => (
                None,
                Some(Extrapolation {
                    extrapolated: false,
                    method: "none".to_string(),
                    from_level: b,
                    note: why,
                    warnings: Vec::new(),
                    stopping: None,
                }),
            ),
        },
        _ => (None, None),
    };
    let (coefficients, extrapolation) = match (spec.is_target_job(), coefficients, extrapolation) {
        (true, Some(mut c), Some(mut x)) => {
            let stats: Vec<(Partial, f64)> = partials
                .iter()
                .zip(&levels)
                .map(|(p, l)| (p.clone(), l.solve_seconds))
                .collect();
            x.stopping = Some(crate::plan::next_round(spec, &c, &stats).describe());
            let named = [
                ("dt", Some(&mut c.dt)),
                ("dr", Some(&mut c.dr)),
                ("k", Some(&mut c.k)),
                ("eta", c.eta.as_mut()),
            ];
            for (q, e) in named {
                if let (Some(e), Some(target)) = (e, spec.target_of(q)) {
                    let (total, met) = crate::plan::judge(target, e);
                    e.total = Some(total);
                    e.target = Some(target);
                    e.met = Some(met);
                }
            }
            (Some(c), Some(x))
        }
        (_, c, x) => (c, x),
    };
    JobResult {
        complete,
        coefficients,
        extrapolation,
        levels,
        provenance,
        hq,
    }
}

/// The coefficients of a complete plan from its merged statistics alone (`None` with the
/// reason when they cannot be formed): what the rounds of a target job are judged on.
pub fn coefficients_of(
    spec: &JobSpec,
    levels: &[(Partial, f64)],
    series_covariance: &[Option<Observables<CoStats>>],
) -> Result<Coefficients, String> {
    let views: Vec<LevelResult> = spec
        .plan
        .iter()
        .zip(levels)
        .map(|(l, (p, seconds))| LevelResult {
            level: *l,
            configs: p.dt.count,
            dt: None,
            dr: None,
            k: None,
            eta: None,
            residual_max: None,
            solve_seconds: *seconds,
        })
        .collect();
    let partials: Vec<Partial> = levels.iter().map(|(p, _)| p.clone()).collect();
    let b = base_level(&spec.plan).ok_or("the plan has no base level")?;
    let c = particle_coefficients(spec.gamma, spec.y)?;
    extrapolate(spec, &c, &views, &partials, series_covariance, b, None).map(|x| x.coefficients)
}

#[cfg(test)]
mod tests {
    use super::*;
    use csm_shared::service::{Summary, Welford};

    fn level(
        n: u32,
        order: u32,
        reference_order: Option<u32>,
        v: &[f64],
    ) -> (LevelResult, Partial) {
        let w = Welford::of(v.iter().copied());
        let s = Some(Summary::of(&w));
        let view = LevelResult {
            level: LevelSpec {
                n,
                order,
                configs: v.len() as u32,
                two_body: true,
                reference_order,
            },
            configs: v.len() as u64,
            dt: s,
            dr: s,
            k: s,
            eta: s,
            residual_max: None,
            solve_seconds: 0.0,
        };
        let partial = Partial {
            dt: w,
            dr: w,
            k: w,
            eta: Some(w),
            dt_eta: None,
            k_eta: None,
            hq: None,
        };
        (view, partial)
    }

    fn result(complete: bool, levels: Vec<(LevelResult, Partial)>) -> JobResult {
        let (views, partials): (Vec<_>, Vec<_>) = levels.into_iter().unzip();
        build_result(&spec(vec![]), complete, views, &partials, &[], None, vec![])
    }

    fn spec(plan: Vec<LevelSpec>) -> JobSpec {
        JobSpec {
            gamma: 1.0,
            y: f64::INFINITY,
            phi: 0.25,
            seed: 1,
            target: None,
            max_configs: None,
            max_cpu_seconds: None,
            planner: None,
            hq_qmax: None,
            targets: Default::default(),
            plan,
            batch_size: 4,
            ewald_tolerance: 1e-10,
        }
    }

    /// The base level plus its order differences plus the geometric tail plus Ladd's term,
    /// computed independently here from the same numbers.
    #[test]
    fn levels_are_combined_by_the_precision_scheme() {
        let levels = vec![
            level(64, 3, None, &[0.40, 0.42, 0.44, 0.42]),
            level(64, 4, Some(3), &[-0.010, -0.012]),
            level(64, 5, Some(3), &[-0.015, -0.017]),
        ];
        let r = result(true, levels);
        let c = r.coefficients.unwrap();
        let x = r.extrapolation.unwrap();
        assert!(x.extrapolated && x.from_level == 0, "{x:?}");
        // Steps -0.011, -0.005: ratio 0.4545, tail -0.005 * 0.4545 / 0.5455.
        let tail = -0.005 * (0.005 / 0.011) / (1.0 - 0.005 / 0.011);
        let ladd = 1.7601 * (0.25f64 / 64.0).cbrt() / c.eta.unwrap().value;
        assert!((c.dr.value - (0.42 - 0.016 + tail)).abs() < 1e-12, "{c:?}");
        assert!(
            (c.dt.value - (0.42 - 0.016 + tail + ladd)).abs() < 1e-12,
            "{c:?}"
        );
        // The systematic error: the tail, plus the finite-size law's residual bound at N = 64.
        let relative = csm_physics::finite_size_residual::relative_residual(0.25, 64);
        let residual = Observables {
            dt: relative.dt * c.dt.value,
            dr: relative.dr * c.dr.value,
            k: relative.k * c.k.value,
            eta: None,
        };
        assert!((c.dr.finite_size_residual.unwrap() - residual.dr).abs() < 1e-15);
        assert!(
            (c.dr.systematic.unwrap() - tail.abs() - residual.dr).abs() < 1e-12
                && c.dt.systematic.unwrap() > tail.abs() + residual.dt,
            "{c:?}"
        );
    }

    /// Without order-difference levels the base level is reported with an infinite (null)
    /// systematic error; an incomplete job has no coefficients.
    #[test]
    fn plain_levels_and_incomplete_jobs() {
        let levels = vec![
            level(64, 2, None, &[0.5, 0.52]),
            level(64, 3, None, &[0.45, 0.47]),
        ];
        let r = result(true, levels.clone());
        assert_eq!(r.extrapolation.as_ref().unwrap().from_level, 1);
        assert!(!r.extrapolation.as_ref().unwrap().extrapolated);
        assert!(r.coefficients.unwrap().dr.systematic.is_none());
        assert!(result(false, levels).coefficients.is_none());
        let lonely = vec![level(64, 3, None, &[0.45])];
        let r = result(true, lonely);
        assert!(r.coefficients.is_none() && !r.extrapolation.unwrap().extrapolated);
    }
}
