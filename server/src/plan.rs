//! From a submitted [`JobRequest`] to the normalized [`JobSpec`] that is stored: validation of
//! every field (errors name it), the plan chosen for an accuracy target, and the batch size.

use csm_physics::multipole::hydrodynamic_function::max_n2;
use csm_physics::precision::Scheme;
use std::collections::BTreeMap;

use csm_shared::service::{
    COEFFICIENTS, Coefficients, Estimate, JobRequest, JobSpec, LevelSpec, Partial, PlanChoice,
};

use crate::error::ApiError;

/// Fewest particles of a level (a periodic cube of one particle has no pair to average).
pub const MIN_N: u32 = 2;
/// Largest particle count of a level.
pub const MAX_N: u32 = csm_physics::precision::MAX_PARTICLES as u32;
/// Highest multipole order of a level.
pub const MAX_ORDER: u32 = csm_physics::precision::MAX_LEVEL_ORDER as u32;
/// Largest system dimension `N * 3 L (L + 2)` of a level (N = 256 at L = 3 is 11 520, about
/// 9 s per configuration on 2 cores; the cost grows with the square to cube of it).
pub const MAX_DIMENSION: u64 = 16_384;
/// Most configurations of one level, and of a whole job.
pub const MAX_CONFIGS: u32 = 100_000;
/// Most levels in a plan.
pub const MAX_LEVELS: usize = 16;
/// Most configurations of one batch.
pub const MAX_BATCH_SIZE: u32 = 1000;
/// Most batches a job may have.
pub const MAX_BATCHES: u64 = 100_000;
/// Accepted accuracy targets (relative total error).
pub const TARGET_RANGE: (f64, f64) = (0.002, 0.2);
/// Seed used when a request gives none (so identical requests are the same job).
pub const DEFAULT_SEED: u64 = 1;
/// Ewald tolerance of every periodic solve.
pub const EWALD_TOLERANCE: f64 = csm_physics::multipole::periodic::DEFAULT_TOLERANCE;

/// The pilot round of a target plan: at least these base-level configurations and
/// configurations of the order-difference levels (the smallest counts whose standard errors
/// the coverage study checked, `csm coverage`).
pub const TARGET_MIN_CONFIGS: u32 = crate::planner::MIN_BASE;
pub const TARGET_MIN_SERIES_CONFIGS: u32 = crate::planner::MIN_SERIES;
/// Default cap on the base level's configurations of a target job.
pub const TARGET_DEFAULT_MAX_CONFIGS: u32 = 1024;
/// Accepted CPU-second caps of a target job.
pub const MAX_CPU_SECONDS_RANGE: (f64, f64) = (1.0, 1e7);
/// Highest order the rounds may escalate the order series to when the truncation error alone
/// misses a target (N = 64 at L = 6 is about 5 CPU s per configuration).
pub const ESCALATION_MAX_ORDER: u32 = 6;
/// Most growth of a level in one round: the variances measured on a pilot are themselves
/// uncertain, so a round at most multiplies the counts by this and the next round re-plans.
pub const TARGET_MAX_GROWTH: f64 = 8.0;
/// Margin on the predicted counts of a round (the variance estimates' own scatter).
pub const TARGET_MARGIN: f64 = 1.15;

/// The plan for an accuracy target: the planner's choice of level of theory
/// ([`crate::planner::choose`]) with its first round's counts; the rounds ([`next_round`])
/// then add configurations until the target is met.
pub fn plan_for_target(ask: &crate::planner::Ask) -> (Vec<LevelSpec>, PlanChoice) {
    let choice = crate::planner::choose(ask);
    let a = &choice.alternatives[choice.chosen];
    let (base, series) = crate::planner::pilot_counts(a, ask.max_configs);
    let plan = LevelSpec::plan_of(&Scheme {
        n: a.n as usize,
        base_order: a.base_order as usize,
        high_order: a.high_order as usize,
        base_configs: base as usize,
        series_configs: series as usize,
        two_body: true,
    });
    (plan, choice)
}

/// One coefficient against a relative total-error target: `(total, met)`.
/// An unknown systematic error (no order series) counts as zero in the total but never
/// meets a target.
pub fn judge(target: f64, e: &Estimate) -> (f64, bool) {
    let total = e
        .stderr
        .unwrap_or(f64::INFINITY)
        .hypot(e.systematic.unwrap_or(0.0));
    (
        total,
        e.systematic.is_some() && total <= target * e.value.abs(),
    )
}

/// What a target job does once every batch of its plan is merged.
#[derive(Clone, Debug, PartialEq)]
pub enum Round {
    /// Finished: why.
    Stop(String),
    /// Another round: the base level grows to `base` configurations and every
    /// order-difference level to `series`.
    Grow { base: u32, series: u32 },
    /// The truncation in L alone misses a target: add the difference to `order` on the
    /// order series' configurations, `series` of them.
    Escalate { order: u32, series: u32 },
}

impl Round {
    /// What the round would have done, for a job that stopped before it.
    pub fn describe(&self) -> String {
        match self {
            Round::Stop(why) => why.clone(),
            Round::Grow { base, series } => format!(
                "stopped before the target was met (the next round would have grown the levels to {base} and {series} configurations)"
            ),
            Round::Escalate { order, series } => format!(
                "stopped before the target was met (the next round would have added the order-{order} difference on {series} configurations)"
            ),
        }
    }
}

/// The next round of a target job from its current estimate: for every coefficient that
/// misses the target, the counts that would meet it, by the multilevel Monte Carlo rule
/// (configurations of each level in proportion to `sqrt(variance / cost)` per configuration,
/// the variance budget `(target |value|)^2 - systematic^2`), scaled by the ratio of the
/// reported variance to the levels' own (which carries the covariance and the finite-size
/// terms), with a margin, at most `TARGET_MAX_GROWTH` times the current counts, at most
/// `max_configs` and within what `max_cpu_seconds` leaves. When a systematic error alone
/// misses a target and its truncation part (the systematic error less the finite-size
/// residual) is what keeps it there, the order series is escalated one order (up to
/// `ESCALATION_MAX_ORDER`) before anything else. `levels`: per level of the plan its merged
/// statistics and solver seconds.
pub fn next_round(spec: &JobSpec, coefficients: &Coefficients, levels: &[(Partial, f64)]) -> Round {
    if !spec.is_target_job() {
        return Round::Stop("no target".into());
    }
    let cap = spec.max_configs.unwrap_or(TARGET_DEFAULT_MAX_CONFIGS);
    let Some(b) = crate::result::base_level(&spec.plan) else {
        return Round::Stop("the plan has no base level".into());
    };
    // In increasing order: the last is the highest, whose variance and cost the rules use.
    let series = crate::result::series_of(&spec.plan, b);
    let (m, md) = (
        spec.plan[b].configs,
        series
            .iter()
            .map(|&i| spec.plan[i].configs)
            .max()
            .unwrap_or(0),
    );
    let cost = |i: usize| {
        let (p, seconds) = &levels[i];
        let done = p.dt.count.max(1) as f64;
        (seconds / done).max(1e-3)
    };
    let spent: f64 = levels.iter().map(|(_, s)| s).sum();
    let c_base = cost(b);
    // The series levels are solved together on the same configurations.
    let c_series: f64 = series.iter().map(|&i| cost(i)).sum();
    let pick = |p: &Partial, q: &str| -> Option<csm_shared::service::Welford> {
        match q {
            "dt" => Some(p.dt),
            "dr" => Some(p.dr),
            "k" => Some(p.k),
            _ => p.eta,
        }
    };
    let mut unmet = Vec::new();
    let mut unreachable = Vec::new();
    let mut escalate = false;
    let (mut want_m, mut want_md) = (m, md);
    let named = [
        ("dt", Some(&coefficients.dt)),
        ("dr", Some(&coefficients.dr)),
        ("k", Some(&coefficients.k)),
        ("eta", coefficients.eta.as_ref()),
    ];
    for (q, e) in named {
        let (Some(e), Some(target)) = (e, spec.target_of(q)) else {
            continue;
        };
        let (total, met) = judge(target, e);
        if met {
            continue;
        }
        let allowed = target * e.value.abs();
        let Some(systematic) = e.systematic else {
            unreachable.push(format!(
                "{q}: no order series, so no systematic error to judge"
            ));
            continue;
        };
        if systematic >= 0.95 * allowed {
            let residual = e.finite_size_residual.unwrap_or(0.0);
            if residual < 0.8 * allowed {
                escalate = true;
            }
            unreachable.push(format!(
                "{q}: the systematic error {systematic:.2e} (of which the finite-size residual {residual:.2e}) alone exceeds the target {allowed:.2e}"
            ));
            continue;
        }
        unmet.push(format!("{q}: total {total:.2e} > {allowed:.2e}"));
        let budget = allowed * allowed - systematic * systematic;
        let var = |i: usize| {
            pick(&levels[i].0, q)
                .and_then(|w| w.std_dev())
                .map_or(0.0, |s| s * s)
        };
        let v_base = var(b);
        let v_series = series.last().map_or(0.0, |&i| var(i));
        let own = v_base / m as f64 + if md > 0 { v_series / md as f64 } else { 0.0 };
        let reported = e.stderr.unwrap_or(0.0).powi(2);
        let scale = if own > 0.0 {
            (reported / own).max(1.0)
        } else {
            1.0
        };
        let spend = (v_base * c_base).sqrt() + (v_series * c_series).sqrt();
        let count =
            |v: f64, c: f64| (TARGET_MARGIN * scale * (v / c).sqrt() * spend / budget).ceil();
        want_m = want_m.max(count(v_base, c_base).min(u32::MAX as f64) as u32);
        if md > 0 {
            want_md = want_md.max(count(v_series, c_series).min(u32::MAX as f64) as u32);
        }
    }
    let cpu_left = spec.max_cpu_seconds.map(|c| c - spent);
    if escalate {
        let base_level = spec.plan[b];
        let high = series
            .iter()
            .map(|&i| spec.plan[i].order)
            .max()
            .unwrap_or(base_level.order);
        let order = high + 1;
        let dimension = base_level.n as u64 * 3 * order as u64 * (order as u64 + 2);
        let last_cost = series.last().map_or(c_base, |&i| cost(i));
        let predicted = md as f64 * last_cost * estimated_seconds(base_level.n, order)
            / estimated_seconds(base_level.n, high);
        let fits_cpu = cpu_left.is_none_or(|left| predicted <= left);
        if !series.is_empty()
            && order <= ESCALATION_MAX_ORDER
            && dimension <= MAX_DIMENSION
            && fits_cpu
        {
            return Round::Escalate { order, series: md };
        }
        unreachable.push(if order > ESCALATION_MAX_ORDER || series.is_empty() {
            format!("no escalation left (the order series already reaches L = {high})")
        } else if dimension > MAX_DIMENSION {
            format!(
                "no escalation left (N = {} at L = {order} is a system of dimension {dimension}, beyond the {MAX_DIMENSION} this service solves)",
                base_level.n
            )
        } else {
            format!("escalating to L = {order} would not fit the CPU cap")
        });
    }
    if unmet.is_empty() {
        return Round::Stop(if unreachable.is_empty() {
            "every coefficient asked for meets its target".to_string()
        } else {
            format!("target not met: {}", unreachable.join("; "))
        });
    }
    let grow = |now: u32, want: u32| {
        let most = ((now as f64) * TARGET_MAX_GROWTH).min(u32::MAX as f64) as u32;
        want.min(most).max(now)
    };
    let mut base = grow(m, want_m).min(cap.max(m));
    let mut series_count = grow(md, want_md).min(base).max(md);
    let mut cut_by_cpu = false;
    if let Some(left) = cpu_left {
        let extra = (base - m) as f64 * c_base + (series_count - md) as f64 * c_series;
        if extra > left {
            let f = (left / extra).max(0.0);
            base = m + ((base - m) as f64 * f).floor() as u32;
            series_count = (md + ((series_count - md) as f64 * f).floor() as u32).min(base);
            cut_by_cpu = true;
        }
    }
    if base == m && series_count == md {
        let why = if cut_by_cpu {
            format!(
                "target not met at the cap of {:.0} CPU s ({spent:.0} s spent): {}",
                spec.max_cpu_seconds.unwrap_or(0.0),
                unmet.join("; ")
            )
        } else {
            format!(
                "target not met at the cap of {cap} configurations: {}",
                unmet.join("; ")
            )
        };
        let mut why = vec![why];
        why.extend(unreachable);
        return Round::Stop(why.join("; "));
    }
    Round::Grow {
        base,
        series: series_count,
    }
}

/// Estimated seconds of one configuration on 2 cores (fit to N = 27..256, L = 2..3).
pub fn estimated_seconds(n: u32, order: u32) -> f64 {
    let d = n as f64 * (order * (order + 2)) as f64 / (64.0 * 15.0);
    0.4 * d * d
}

/// Configurations per batch: about 3 s of work, at least 8 batches per level, 1..=32.
pub fn default_batch_size(level: &LevelSpec) -> u32 {
    let seconds = estimated_seconds(level.n, level.order)
        + level
            .reference_order
            .map_or(0.0, |r| estimated_seconds(level.n, r));
    let by_cost = (3.0 / seconds).floor().clamp(1.0, 32.0) as u32;
    by_cost.min(level.configs.div_ceil(8)).max(1)
}

fn finite(field: &str, v: f64) -> Result<f64, ApiError> {
    if v.is_nan() {
        Err(ApiError::invalid(
            field,
            format!("{field} must be a number, got NaN"),
        ))
    } else {
        Ok(v)
    }
}

/// One target value, checked.
fn target_value(field: &str, t: f64) -> Result<f64, ApiError> {
    let t = finite(field, t)?;
    if !(TARGET_RANGE.0..=TARGET_RANGE.1).contains(&t) {
        return Err(ApiError::invalid(
            field,
            format!(
                "{field} (relative total error) must lie in [{}, {}], got {t}",
                TARGET_RANGE.0, TARGET_RANGE.1
            ),
        ));
    }
    Ok(t)
}

/// The target of every judged coefficient, from `target`, `targets` and `quantities`
/// (empty: not a target job).
fn targets_of(req: &JobRequest) -> Result<BTreeMap<String, f64>, ApiError> {
    let known = |field: &str, q: &str| {
        if COEFFICIENTS.contains(&q) {
            Ok(())
        } else {
            Err(ApiError::invalid(
                field,
                format!("unknown coefficient {q:?}; expected one of dt, dr, k, eta"),
            ))
        }
    };
    // "H(q)" is reported, never judged: the coefficients judged are the others.
    let named: Option<Vec<String>> = req
        .quantities
        .as_ref()
        .map(|qs| qs.iter().filter(|q| q.as_str() != HQ).cloned().collect());
    let named = named.filter(|qs| !qs.is_empty() || !wants_hq(req));
    let given = req.targets.clone().unwrap_or_default();
    for (q, t) in &given {
        known(&format!("targets.{q}"), q)?;
        target_value(&format!("targets.{q}"), *t)?;
    }
    if req.target.is_none() && given.is_empty() {
        if named.is_some() {
            return Err(ApiError::invalid(
                "quantities",
                "quantities choose the coefficients a target applies to; give target or targets",
            ));
        }
        return Ok(BTreeMap::new());
    }
    let target = req.target.map(|t| target_value("target", t)).transpose()?;
    if let Some(qs) = &req.quantities {
        for (i, q) in qs.iter().enumerate() {
            if q != HQ {
                known(&format!("quantities[{i}]"), q)?;
            }
            if qs[..i].contains(q) {
                return Err(ApiError::invalid(
                    format!("quantities[{i}]"),
                    format!("{q} is named twice"),
                ));
            }
        }
    }
    let quantities: Vec<String> = match &named {
        Some(qs) => {
            if qs.is_empty() {
                return Err(ApiError::invalid(
                    "quantities",
                    "quantities must name at least one coefficient",
                ));
            }
            for (i, q) in qs.iter().enumerate() {
                known(&format!("quantities[{i}]"), q)?;
                if qs[..i].contains(q) {
                    return Err(ApiError::invalid(
                        format!("quantities[{i}]"),
                        format!("{q} is named twice"),
                    ));
                }
            }
            qs.clone()
        }
        None if target.is_some() => COEFFICIENTS.iter().map(|q| q.to_string()).collect(),
        None => given.keys().cloned().collect(),
    };
    if let Some(q) = given.keys().find(|q| !quantities.contains(q)) {
        return Err(ApiError::invalid(
            format!("targets.{q}"),
            format!("{q} has a target but is not among quantities"),
        ));
    }
    quantities
        .into_iter()
        .map(|q| match given.get(&q).copied().or(target) {
            Some(t) => Ok((q, t)),
            None => Err(ApiError::invalid(
                "target",
                format!("no target for {q}: give target, or targets.{q}"),
            )),
        })
        .collect()
}

/// The name by which `quantities` asks for the hydrodynamic function.
pub const HQ: &str = "H(q)";

/// Default largest `|q| b` of `H(q)`.
pub const DEFAULT_HQ_QMAX: f64 = 12.0;

/// Whether the request asks for `H(q)`.
fn wants_hq(req: &JobRequest) -> bool {
    req.quantities
        .as_ref()
        .is_some_and(|qs| qs.iter().any(|q| q == HQ))
}

/// The checked `hq_qmax` of a request: every level's cube must have a wave vector below it
/// and not too many.
fn hq_qmax_of(req: &JobRequest, plan: &[LevelSpec], phi: f64) -> Result<Option<f64>, ApiError> {
    if !wants_hq(req) {
        return match req.hq_qmax {
            Some(_) => Err(ApiError::invalid(
                "hq_qmax",
                "hq_qmax is the range of H(q): add \"H(q)\" to quantities",
            )),
            None => Ok(None),
        };
    }
    let q_max = req.hq_qmax.unwrap_or(DEFAULT_HQ_QMAX);
    for level in plan {
        let l = csm_configs::box_edge(level.n as usize, phi);
        max_n2(l, q_max)
            .map_err(|e| ApiError::invalid("hq_qmax", format!("N = {}: {e}", level.n)))?;
    }
    Ok(Some(q_max))
}

/// Bytes a configuration's H(q) adds to a result post at the largest cube of the plan: about
/// 100 per shell (four numbers in the configuration, three running statistics in the sums).
fn hq_post_bytes(plan: &[LevelSpec], phi: f64, q_max: f64) -> u64 {
    plan.iter()
        .map(|l| {
            let edge = csm_configs::box_edge(l.n as usize, phi);
            let n2_max = max_n2(edge, q_max).unwrap_or(0) as u64;
            // Integers that are sums of three squares: about 5/6 of them.
            n2_max * 5 / 6 * 100 + 1000
        })
        .max()
        .unwrap_or(1000)
}

/// Validates a request and normalizes it into the stored spec.
pub fn normalize(req: &JobRequest) -> Result<JobSpec, ApiError> {
    let gamma = finite("gamma", req.gamma)?;
    if !(0.0..=1.0).contains(&gamma) {
        return Err(ApiError::invalid(
            "gamma",
            format!("gamma = a/b must lie in [0, 1], got {gamma}"),
        ));
    }
    let y = finite("y", req.y)?;
    if y < 0.0 {
        return Err(ApiError::invalid(
            "y",
            format!("y = kappa b must lie in [0, inf], got {y}"),
        ));
    }
    if gamma == 0.0 && y == 0.0 {
        return Err(ApiError::invalid(
            "y",
            "gamma = 0 and y = 0 is a hydrodynamically invisible particle: there is nothing to compute",
        ));
    }
    let phi = finite("phi", req.phi)?;
    if !(phi > 0.0 && phi <= csm_configs::PHI_MAX) {
        return Err(ApiError::invalid(
            "phi",
            format!(
                "phi must satisfy 0 < phi <= {}, got {phi}",
                csm_configs::PHI_MAX
            ),
        ));
    }
    let targets = targets_of(req)?;
    let is_target = !targets.is_empty();
    let max_cpu_seconds = match (is_target, req.max_cpu_seconds) {
        (_, None) => None,
        (false, Some(_)) => {
            return Err(ApiError::invalid(
                "max_cpu_seconds",
                "max_cpu_seconds caps the rounds of a target job; an explicit plan states its counts",
            ));
        }
        (true, Some(c)) => {
            let c = finite("max_cpu_seconds", c)?;
            let (lo, hi) = MAX_CPU_SECONDS_RANGE;
            if !(lo..=hi).contains(&c) {
                return Err(ApiError::invalid(
                    "max_cpu_seconds",
                    format!("max_cpu_seconds must lie in [{lo}, {hi}], got {c}"),
                ));
            }
            Some(c)
        }
    };
    let plan = match (is_target, &req.plan) {
        (false, None) => {
            return Err(ApiError::invalid(
                "target",
                "give either an accuracy target (target or targets) or an explicit plan",
            ));
        }
        (true, Some(_)) => {
            return Err(ApiError::invalid(
                "plan",
                "give either an accuracy target or an explicit plan, not both",
            ));
        }
        (true, None) => Vec::new(),
        (false, Some(plan)) => plan.clone(),
    };
    let max_configs = match (is_target, req.max_configs) {
        (true, None) => Some(TARGET_DEFAULT_MAX_CONFIGS),
        (false, None) => None,
        (false, Some(_)) => {
            return Err(ApiError::invalid(
                "max_configs",
                "max_configs caps the rounds of a target job; an explicit plan states its counts",
            ));
        }
        (true, Some(c)) if !(TARGET_MIN_CONFIGS..=MAX_CONFIGS).contains(&c) => {
            return Err(ApiError::invalid(
                "max_configs",
                format!("max_configs must lie in {TARGET_MIN_CONFIGS}..={MAX_CONFIGS}, got {c}"),
            ));
        }
        (true, c) => c,
    };
    let (plan, planner) = if is_target {
        let (plan, choice) = plan_for_target(&crate::planner::Ask {
            gamma,
            y,
            phi,
            targets: &targets,
            max_configs: max_configs.unwrap_or(TARGET_DEFAULT_MAX_CONFIGS),
            max_cpu_seconds,
        });
        (plan, Some(choice))
    } else {
        (plan, None)
    };
    if plan.is_empty() || plan.len() > MAX_LEVELS {
        return Err(ApiError::invalid(
            "plan",
            format!("a plan has 1 to {MAX_LEVELS} levels, got {}", plan.len()),
        ));
    }
    let mut total_configs = 0u64;
    for (i, level) in plan.iter().enumerate() {
        let f = |name: &str| format!("plan[{i}].{name}");
        if !(MIN_N..=MAX_N).contains(&level.n) {
            return Err(ApiError::invalid(
                f("n"),
                format!(
                    "the particle count must lie in {MIN_N}..={MAX_N}, got {}",
                    level.n
                ),
            ));
        }
        if !(1..=MAX_ORDER).contains(&level.order) {
            return Err(ApiError::invalid(
                f("order"),
                format!(
                    "the multipole order must lie in 1..={MAX_ORDER}, got {}",
                    level.order
                ),
            ));
        }
        let dim = level.n as u64 * 3 * (level.order as u64) * (level.order as u64 + 2);
        if dim > MAX_DIMENSION {
            return Err(ApiError::invalid(
                f("n"),
                format!(
                    "N = {} at L = {} is a system of dimension {dim}, beyond the {MAX_DIMENSION} this service solves",
                    level.n, level.order
                ),
            ));
        }
        if !(1..=MAX_CONFIGS).contains(&level.configs) {
            return Err(ApiError::invalid(
                f("configs"),
                format!(
                    "the number of configurations must lie in 1..={MAX_CONFIGS}, got {}",
                    level.configs
                ),
            ));
        }
        if let Some(r) = level.reference_order {
            if !(1..level.order).contains(&r) {
                return Err(ApiError::invalid(
                    f("reference_order"),
                    format!(
                        "reference_order must lie in 1..{} (below the level's order), got {r}",
                        level.order
                    ),
                ));
            }
            let base = plan.iter().find(|o| o.is_base_of(level));
            match base {
                None => {
                    return Err(ApiError::invalid(
                        f("reference_order"),
                        format!(
                            "an order-difference level needs its base level in the plan: N = {}, order = {r}, two_body = {}, no reference_order",
                            level.n, level.two_body
                        ),
                    ));
                }
                Some(b) if b.configs < level.configs => {
                    return Err(ApiError::invalid(
                        f("configs"),
                        format!(
                            "an order-difference level runs on the first configurations of its base level: at most {}, got {}",
                            b.configs, level.configs
                        ),
                    ));
                }
                Some(_) => {}
            }
        }
        if plan[..i].iter().any(|o| {
            o.n == level.n
                && o.order == level.order
                && o.two_body == level.two_body
                && o.reference_order == level.reference_order
        }) {
            return Err(ApiError::invalid(
                f("n"),
                format!(
                    "level (N = {}, L = {}) appears twice in the plan",
                    level.n, level.order
                ),
            ));
        }
        total_configs += level.configs as u64;
    }
    if total_configs > MAX_CONFIGS as u64 {
        return Err(ApiError::invalid(
            "plan",
            format!("a job has at most {MAX_CONFIGS} configurations in all, got {total_configs}"),
        ));
    }
    let batch_size = match req.batch_size {
        Some(b) if !(1..=MAX_BATCH_SIZE).contains(&b) => {
            return Err(ApiError::invalid(
                "batch_size",
                format!("batch_size must lie in 1..={MAX_BATCH_SIZE}, got {b}"),
            ));
        }
        Some(b) => b,
        None => plan.iter().map(default_batch_size).min().unwrap_or(1),
    };
    let hq_qmax = hq_qmax_of(req, &plan, phi)?;
    // A batch's post carries every configuration's H(q): keep it well inside the body limit.
    let batch_size = match hq_qmax {
        Some(q_max) => {
            let per_config = hq_post_bytes(&plan, phi, q_max);
            let fits = ((crate::api::BODY_LIMIT / 2) as u64 / per_config.max(1)).max(1) as u32;
            if req.batch_size.is_some_and(|b| b > fits) {
                return Err(ApiError::invalid(
                    "batch_size",
                    format!(
                        "with H(q) up to q b = {q_max} a batch of {batch_size} configurations would post about {} kB; at most {fits} configurations per batch",
                        per_config * batch_size as u64 / 1000
                    ),
                ));
            }
            batch_size.min(fits)
        }
        None => batch_size,
    };
    let batches: u64 = plan
        .iter()
        .map(|l| l.configs.div_ceil(batch_size) as u64)
        .sum();
    if batches > MAX_BATCHES {
        return Err(ApiError::invalid(
            "batch_size",
            format!(
                "the job would have {batches} batches, more than {MAX_BATCHES}: raise batch_size"
            ),
        ));
    }
    Ok(JobSpec {
        max_cpu_seconds,
        planner,
        hq_qmax,
        gamma,
        y,
        phi,
        seed: req.seed.unwrap_or(DEFAULT_SEED),
        target: req.target,
        targets,
        max_configs,
        plan,
        batch_size,
        ewald_tolerance: EWALD_TOLERANCE,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(json: &str) -> JobRequest {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn target_plan_and_batches() {
        // The planner's choice: two-body base level, differences on a subset, the pilot's
        // smallest counts at least, and the reason recorded.
        let s = normalize(&req(r#"{"gamma":0.9,"y":10,"phi":0.25,"target":0.01}"#)).unwrap();
        let choice = s
            .planner
            .as_ref()
            .expect("a target job records the planner's choice");
        let a = &choice.alternatives[choice.chosen];
        assert_eq!(s.plan.len(), (a.high_order - a.base_order + 1) as usize);
        assert_eq!(
            s.plan[0],
            LevelSpec {
                n: a.n,
                order: a.base_order,
                configs: s.plan[0].configs,
                two_body: true,
                reference_order: None
            }
        );
        assert!(s.plan[0].configs >= TARGET_MIN_CONFIGS);
        let last = s.plan.last().unwrap();
        assert_eq!(last.order, a.high_order);
        assert_eq!(last.reference_order, Some(a.base_order));
        assert!(last.configs >= TARGET_MIN_SERIES_CONFIGS && last.configs <= s.plan[0].configs);
        assert!(!choice.reason.is_empty());
        for (json, field) in [
            (
                r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_cpu_seconds":0.5}"#,
                "max_cpu_seconds",
            ),
            (
                r#"{"gamma":0.9,"y":10,"phi":0.2,"plan":[{"n":8,"order":2,"configs":2}],"max_cpu_seconds":60}"#,
                "max_cpu_seconds",
            ),
        ] {
            let e = normalize(&req(json)).unwrap_err();
            assert_eq!(e.body().field.as_deref(), Some(field), "{json}");
        }
        let s = normalize(&req(r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01}"#)).unwrap();
        assert_eq!(s.seed, DEFAULT_SEED);
        assert_eq!(s.max_configs, Some(TARGET_DEFAULT_MAX_CONFIGS));
        assert!(s.batch_size >= 1 && s.batch_size <= 8, "{}", s.batch_size);
        for (json, field) in [
            (
                r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_configs":8}"#,
                "max_configs",
            ),
            (
                r#"{"gamma":0.9,"y":10,"phi":0.2,"plan":[{"n":8,"order":2,"configs":2}],"max_configs":64}"#,
                "max_configs",
            ),
        ] {
            let e = normalize(&req(json)).unwrap_err();
            assert_eq!(e.body().field.as_deref(), Some(field), "{json}");
        }
    }

    /// `target`, `targets` and `quantities` make one target per judged coefficient.
    #[test]
    fn per_coefficient_targets() {
        let spec = |json: &str| normalize(&req(json)).map(|s| s.targets);
        let base = r#""gamma":0.9,"y":10,"phi":0.2"#;
        let map = |pairs: &[(&str, f64)]| -> BTreeMap<String, f64> {
            pairs.iter().map(|(q, t)| (q.to_string(), *t)).collect()
        };
        assert_eq!(
            spec(&format!(r#"{{{base},"targets":{{"dt":0.005,"k":0.02}}}}"#)).unwrap(),
            map(&[("dt", 0.005), ("k", 0.02)])
        );
        assert_eq!(
            spec(&format!(
                r#"{{{base},"target":0.01,"targets":{{"k":0.05}}}}"#
            ))
            .unwrap(),
            map(&[("dr", 0.01), ("dt", 0.01), ("eta", 0.01), ("k", 0.05)])
        );
        assert_eq!(
            spec(&format!(
                r#"{{{base},"target":0.01,"quantities":["dt","eta"]}}"#
            ))
            .unwrap(),
            map(&[("dt", 0.01), ("eta", 0.01)])
        );
        for (json, field) in [
            (
                format!(r#"{{{base},"targets":{{"Dt":0.01}}}}"#),
                "targets.Dt",
            ),
            (
                format!(r#"{{{base},"targets":{{"dt":0.5}}}}"#),
                "targets.dt",
            ),
            (
                format!(
                    r#"{{{base},"quantities":["dt"],"plan":[{{"n":8,"order":2,"configs":2}}]}}"#
                ),
                "quantities",
            ),
            (
                format!(r#"{{{base},"targets":{{"dt":0.01}},"quantities":["dt","k"]}}"#),
                "target",
            ),
            (
                format!(r#"{{{base},"target":0.01,"targets":{{"k":0.01}},"quantities":["dt"]}}"#),
                "targets.k",
            ),
            (
                format!(r#"{{{base},"target":0.01,"quantities":["dt","dt"]}}"#),
                "quantities[1]",
            ),
            (
                format!(
                    r#"{{{base},"targets":{{"dt":0.01}},"plan":[{{"n":8,"order":2,"configs":2}}]}}"#
                ),
                "plan",
            ),
        ] {
            let e = normalize(&req(&json)).unwrap_err();
            assert_eq!(e.body().field.as_deref(), Some(field), "{json}: {e}");
        }
        // Only the judged coefficients drive the rounds: a noisy K does not grow a Dt-only job.
        let dt_only = JobSpec {
            plan: pilot(),
            ..normalize(&req(&format!(r#"{{{base},"targets":{{"dt":0.01}}}}"#))).unwrap()
        };
        let levels = vec![
            (stats(16, 0.02), 1.6),
            (stats(4, 0.001), 4.0),
            (stats(4, 0.001), 4.0),
        ];
        let c = Coefficients {
            dt: estimate(1.0, 0.001, 0.001),
            dr: estimate(1.0, 0.5, 0.001),
            k: estimate(1.0, 0.5, 0.001),
            eta: Some(estimate(1.0, 0.5, 0.001)),
        };
        assert!(matches!(next_round(&dt_only, &c, &levels), Round::Stop(_)));
    }

    fn estimate(value: f64, stderr: f64, systematic: f64) -> Estimate {
        Estimate {
            value,
            stderr: Some(stderr),
            systematic: Some(systematic),
            finite_size: None,
            finite_size_residual: None,
            dof: None,
            total: None,
            target: None,
            met: None,
        }
    }

    /// Statistics of `n` configurations with standard deviation `sd`.
    fn stats(n: u64, sd: f64) -> Partial {
        let w = csm_shared::service::Welford {
            count: n,
            mean: 1.0,
            m2: sd * sd * (n - 1) as f64,
        };
        Partial {
            dt: w,
            dr: w,
            k: w,
            eta: Some(w),
            dt_eta: None,
            k_eta: None,
            hq: None,
        }
    }

    /// The rounds: met targets stop; a missed one grows the levels by the multilevel rule
    /// (the cheap, noisy base level far more than the costly, quiet difference levels), at
    /// most eightfold a round and never past the cap; a systematic error above the target
    /// stops with the reason.
    #[test]
    fn rounds_meet_the_target_at_least_cost() {
        let spec = JobSpec {
            plan: pilot(),
            ..normalize(&req(
                r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_configs":200}"#,
            ))
            .unwrap()
        };
        // Base: sd 0.02 per configuration at 0.1 s; differences: sd 0.001 at 1 s each.
        let levels = vec![
            (stats(16, 0.02), 1.6),
            (stats(4, 0.001), 4.0),
            (stats(4, 0.001), 4.0),
        ];
        let se = |m: f64| (0.0004 / m + 1e-6 / 4.0).sqrt();
        let c = |se: f64, sys: f64| Coefficients {
            dt: estimate(1.0, se, sys),
            dr: estimate(1.0, se, sys),
            k: estimate(1.0, se, sys),
            eta: Some(estimate(1.0, se, sys)),
        };
        // se 0.005 at M = 16: the target 0.01 is met.
        assert!(
            matches!(next_round(&spec, &c(se(16.0), 0.001), &levels), Round::Stop(why) if why.contains("every coefficient"))
        );
        // A target of 0.002 needs M ~ 0.0004 / (0.002^2 - 0.001^2) ~ 133 base configurations.
        let tight = JobSpec {
            targets: COEFFICIENTS
                .iter()
                .map(|q| (q.to_string(), 0.002))
                .collect(),
            ..spec.clone()
        };
        match next_round(&tight, &c(se(16.0), 0.001), &levels) {
            Round::Grow { base, series } => {
                assert!((16 * 8 - 10..=16 * 8).contains(&base), "{base}");
                assert!((4..=8).contains(&series), "{series}");
            }
            r => panic!("{r:?}"),
        }
        // At the cap: stop, and say so.
        let capped = JobSpec {
            max_configs: Some(16),
            ..tight.clone()
        };
        assert!(
            matches!(next_round(&capped, &c(se(16.0), 0.001), &levels), Round::Stop(why) if why.contains("cap of 16"))
        );
        // A systematic error above the target cannot be sampled away: the order series is
        // escalated one order, then, at the highest order, the job stops and says why.
        assert_eq!(
            next_round(&tight, &c(se(16.0), 0.003), &levels),
            Round::Escalate {
                order: 6,
                series: 4
            }
        );
        let mut escalated = tight.clone();
        escalated.plan.push(LevelSpec {
            order: 6,
            ..escalated.plan[2]
        });
        let mut levels6 = levels.clone();
        levels6.push((stats(4, 0.001), 12.0));
        assert!(
            matches!(next_round(&escalated, &c(se(16.0), 0.003), &levels6), Round::Stop(why) if why.contains("systematic") && why.contains("no escalation left"))
        );
        // When the finite-size residual is what exceeds the target, a higher order cannot help.
        let residual_bound = |e: Estimate| Estimate {
            finite_size_residual: Some(0.0025),
            ..e
        };
        let by_residual = Coefficients {
            dt: residual_bound(estimate(1.0, se(16.0), 0.003)),
            dr: residual_bound(estimate(1.0, se(16.0), 0.003)),
            k: residual_bound(estimate(1.0, se(16.0), 0.003)),
            eta: Some(residual_bound(estimate(1.0, se(16.0), 0.003))),
        };
        assert!(
            matches!(next_round(&tight, &by_residual, &levels), Round::Stop(why) if why.contains("finite-size residual"))
        );
        // A CPU cap cuts the round to what it leaves, then stops the job.
        let cpu_capped = JobSpec {
            max_cpu_seconds: Some(9.6 + 5.0),
            ..tight.clone()
        };
        match next_round(&cpu_capped, &c(se(16.0), 0.001), &levels) {
            // 5 CPU s left at 0.1 s per base configuration: at most 50 more.
            Round::Grow { base, .. } => assert!((17..=66).contains(&base), "{base}"),
            r => panic!("{r:?}"),
        }
        let spent = JobSpec {
            max_cpu_seconds: Some(9.6),
            ..tight.clone()
        };
        assert!(
            matches!(next_round(&spent, &c(se(16.0), 0.001), &levels), Round::Stop(why) if why.contains("CPU s"))
        );
        let (total, met) = judge(0.01, &estimate(0.4, 0.003, 0.004));
        assert!((total - 0.005).abs() < 1e-15 && !met);
        // An unknown systematic error never meets a target.
        let unknown = Estimate {
            systematic: None,
            ..estimate(1.0, 1e-4, 0.0)
        };
        assert!(!judge(0.01, &unknown).1);
    }

    /// A fixed pilot: N = 64, L = 3 with two-body on 16, L = 4, 5 on 4.
    fn pilot() -> Vec<LevelSpec> {
        LevelSpec::plan_of(&Scheme {
            n: 64,
            base_order: 3,
            high_order: 5,
            base_configs: 16,
            series_configs: 4,
            two_body: true,
        })
    }

    #[test]
    fn errors_name_the_field() {
        for (json, field) in [
            (r#"{"gamma":1.5,"y":1,"phi":0.1,"target":0.01}"#, "gamma"),
            (r#"{"gamma":0,"y":0,"phi":0.1,"target":0.01}"#, "y"),
            (r#"{"gamma":0.5,"y":1,"phi":0.7,"target":0.01}"#, "phi"),
            (r#"{"gamma":0.5,"y":1,"phi":0.1}"#, "target"),
            (r#"{"gamma":0.5,"y":1,"phi":0.1,"target":1e-9}"#, "target"),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2},{"n":100000,"order":2,"configs":2}]}"#,
                "plan[1].n",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":300,"order":8,"configs":2}]}"#,
                "plan[0].n",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":0,"configs":2}]}"#,
                "plan[0].order",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":0}]}"#,
                "plan[0].configs",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2,"reference_order":2}]}"#,
                "plan[0].reference_order",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":3,"configs":2,"reference_order":2}]}"#,
                "plan[0].reference_order",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2},{"n":8,"order":3,"configs":3,"reference_order":2}]}"#,
                "plan[1].configs",
            ),
            (
                r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2,"two_body":true},{"n":8,"order":3,"configs":2,"reference_order":2}]}"#,
                "plan[1].reference_order",
            ),
            (r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[]}"#, "plan"),
        ] {
            let err = normalize(&req(json)).unwrap_err();
            assert_eq!(err.body().field.as_deref(), Some(field), "{json}: {err}");
            assert!(err.status().is_client_error());
        }
    }
}
