//! From a submitted [`JobRequest`] to the normalized [`JobSpec`] that is stored: validation of
//! every field (errors name it), the plan chosen for an accuracy target, and the batch size.

use std::collections::BTreeMap;

use csm_physics::multipole::hydrodynamic_function::max_n2;
use csm_physics::precision::Scheme;
use csm_shared::service::{COEFFICIENTS, JobRequest, JobSpec, LevelSpec, PlanChoice};

use super::cost::default_batch_size;
use super::error::Invalid;
use super::limits::*;
use super::planner;

/// The plan of a precision scheme: its base level, then one order-difference level per
/// series order on the first `series_configs` configurations.
pub fn levels_of(scheme: &Scheme) -> Vec<LevelSpec> {
    let base = LevelSpec {
        n: scheme.n as u32,
        order: scheme.base_order as u32,
        configs: scheme.base_configs as u32,
        two_body: scheme.two_body,
        reference_order: None,
    };
    std::iter::once(base)
        .chain(scheme.series_orders().map(|order| LevelSpec {
            order: order as u32,
            configs: scheme.series_configs as u32,
            reference_order: Some(base.order),
            ..base
        }))
        .collect()
}

/// The plan for an accuracy target: the planner's choice of level of theory
/// ([`planner::choose`]) with its first round's counts; the rounds ([`super::rounds::next_round`])
/// then add configurations until the target is met.
pub fn plan_for_target(ask: &planner::Ask) -> (Vec<LevelSpec>, PlanChoice) {
    let choice = planner::choose(ask);
    let a = &choice.alternatives[choice.chosen];
    let (base, series) = planner::pilot_counts(a, ask.max_configs);
    let plan = levels_of(&Scheme {
        n: a.n as usize,
        base_order: a.base_order as usize,
        high_order: a.high_order as usize,
        base_configs: base as usize,
        series_configs: series as usize,
        two_body: true,
    });
    (plan, choice)
}

fn finite(field: &str, v: f64) -> Result<f64, Invalid> {
    if v.is_nan() {
        Err(Invalid::new(
            field,
            format!("{field} must be a number, got NaN"),
        ))
    } else {
        Ok(v)
    }
}

/// One target value, checked (a request's, and an estimate's `target`).
pub fn target_value(field: &str, t: f64) -> Result<f64, Invalid> {
    let t = finite(field, t)?;
    if !(TARGET_RANGE.0..=TARGET_RANGE.1).contains(&t) {
        return Err(Invalid::new(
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
fn targets_of(req: &JobRequest) -> Result<BTreeMap<String, f64>, Invalid> {
    let known = |field: &str, q: &str| {
        if COEFFICIENTS.contains(&q) {
            Ok(())
        } else {
            Err(Invalid::new(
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
            return Err(Invalid::new(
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
                return Err(Invalid::new(
                    format!("quantities[{i}]"),
                    format!("{q} is named twice"),
                ));
            }
        }
    }
    let quantities: Vec<String> = match &named {
        Some(qs) => {
            if qs.is_empty() {
                return Err(Invalid::new(
                    "quantities",
                    "quantities must name at least one coefficient",
                ));
            }
            for (i, q) in qs.iter().enumerate() {
                known(&format!("quantities[{i}]"), q)?;
                if qs[..i].contains(q) {
                    return Err(Invalid::new(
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
        return Err(Invalid::new(
            format!("targets.{q}"),
            format!("{q} has a target but is not among quantities"),
        ));
    }
    quantities
        .into_iter()
        .map(|q| match given.get(&q).copied().or(target) {
            Some(t) => Ok((q, t)),
            None => Err(Invalid::new(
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
fn hq_qmax_of(req: &JobRequest, plan: &[LevelSpec], phi: f64) -> Result<Option<f64>, Invalid> {
    if !wants_hq(req) {
        return match req.hq_qmax {
            Some(_) => Err(Invalid::new(
                "hq_qmax",
                "hq_qmax is the range of H(q): add \"H(q)\" to quantities",
            )),
            None => Ok(None),
        };
    }
    let q_max = req.hq_qmax.unwrap_or(DEFAULT_HQ_QMAX);
    for level in plan {
        let l = csm_configs::box_edge(level.n as usize, phi);
        max_n2(l, q_max).map_err(|e| Invalid::new("hq_qmax", format!("N = {}: {e}", level.n)))?;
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
pub fn normalize(req: &JobRequest) -> Result<JobSpec, Invalid> {
    let (gamma, y, phi) = particle(req)?;
    let targets = targets_of(req)?;
    let is_target = !targets.is_empty();
    let max_cpu_seconds = max_cpu_seconds_of(req, is_target)?;
    let max_configs = max_configs_of(req, is_target)?;
    let (plan, planner) = match (is_target, &req.plan) {
        (false, None) => {
            return Err(Invalid::new(
                "target",
                "give either an accuracy target (target or targets) or an explicit plan",
            ));
        }
        (true, Some(_)) => {
            return Err(Invalid::new(
                "plan",
                "give either an accuracy target or an explicit plan, not both",
            ));
        }
        (true, None) => {
            let (plan, choice) = plan_for_target(&planner::Ask {
                gamma,
                y,
                phi,
                targets: &targets,
                max_configs: max_configs.unwrap_or(TARGET_DEFAULT_MAX_CONFIGS),
                max_cpu_seconds,
            });
            (plan, Some(choice))
        }
        (false, Some(plan)) => (plan.clone(), None),
    };
    check_plan(&plan)?;
    let hq_qmax = hq_qmax_of(req, &plan, phi)?;
    let batch_size = batch_size_of(req, &plan, phi, hq_qmax)?;
    Ok(JobSpec {
        max_cpu_seconds,
        planner,
        hq_qmax,
        gamma,
        y,
        phi,
        seed: req.seed.unwrap_or_else(|| default_seed(gamma, y, phi)),
        target: req.target,
        targets,
        max_configs,
        plan,
        batch_size,
        ewald_tolerance: EWALD_TOLERANCE,
        answered_by: None,
    })
}

/// `gamma = a/b`, a number, in `[0, 1]` (the request's and the isolated particle's check).
pub fn check_gamma(gamma: f64) -> Result<f64, Invalid> {
    if !(0.0..=1.0).contains(&gamma) {
        return Err(Invalid::new(
            "gamma",
            format!("gamma = a/b must lie in [0, 1], got {gamma}"),
        ));
    }
    Ok(gamma)
}

/// `y = kappa b`, a number, in `[0, inf]`.
pub fn check_y(y: f64) -> Result<f64, Invalid> {
    if y < 0.0 {
        return Err(Invalid::new(
            "y",
            format!("y = kappa b must lie in [0, inf], got {y}"),
        ));
    }
    Ok(y)
}

/// The particle and its volume fraction, checked: `(gamma, y, phi)`.
fn particle(req: &JobRequest) -> Result<(f64, f64, f64), Invalid> {
    let gamma = check_gamma(finite("gamma", req.gamma)?)?;
    let y = check_y(finite("y", req.y)?)?;
    if csm_physics::single_particle::is_invisible(gamma, y) {
        return Err(Invalid::new(
            "y",
            "gamma = 0 and y = 0 is a hydrodynamically invisible particle: there is nothing to compute",
        ));
    }
    let phi = finite("phi", req.phi)?;
    if !(phi > 0.0 && phi <= csm_configs::PHI_MAX) {
        return Err(Invalid::new(
            "phi",
            format!(
                "phi must satisfy 0 < phi <= {}, got {phi}",
                csm_configs::PHI_MAX
            ),
        ));
    }
    Ok((gamma, y, phi))
}

/// The CPU-second cap of a target job (none for an explicit plan, which states its counts).
fn max_cpu_seconds_of(req: &JobRequest, is_target: bool) -> Result<Option<f64>, Invalid> {
    match (is_target, req.max_cpu_seconds) {
        (_, None) => Ok(None),
        (false, Some(_)) => Err(Invalid::new(
            "max_cpu_seconds",
            "max_cpu_seconds caps the rounds of a target job; an explicit plan states its counts",
        )),
        (true, Some(c)) => {
            let c = finite("max_cpu_seconds", c)?;
            let (lo, hi) = MAX_CPU_SECONDS_RANGE;
            if !(lo..=hi).contains(&c) {
                return Err(Invalid::new(
                    "max_cpu_seconds",
                    format!("max_cpu_seconds must lie in [{lo}, {hi}], got {c}"),
                ));
            }
            Ok(Some(c))
        }
    }
}

/// The cap on a target job's base-level configurations (default
/// [`TARGET_DEFAULT_MAX_CONFIGS`]; none for an explicit plan).
fn max_configs_of(req: &JobRequest, is_target: bool) -> Result<Option<u32>, Invalid> {
    match (is_target, req.max_configs) {
        (true, None) => Ok(Some(TARGET_DEFAULT_MAX_CONFIGS)),
        (false, None) => Ok(None),
        (false, Some(_)) => Err(Invalid::new(
            "max_configs",
            "max_configs caps the rounds of a target job; an explicit plan states its counts",
        )),
        (true, Some(c)) if !(TARGET_MIN_CONFIGS..=MAX_CONFIGS).contains(&c) => Err(Invalid::new(
            "max_configs",
            format!("max_configs must lie in {TARGET_MIN_CONFIGS}..={MAX_CONFIGS}, got {c}"),
        )),
        (true, c) => Ok(c),
    }
}

/// Every level of a plan within the service's limits, each order-difference level with its
/// base, no level twice, and the configurations in all under [`MAX_CONFIGS`].
fn check_plan(plan: &[LevelSpec]) -> Result<(), Invalid> {
    if plan.is_empty() || plan.len() > MAX_LEVELS {
        return Err(Invalid::new(
            "plan",
            format!("a plan has 1 to {MAX_LEVELS} levels, got {}", plan.len()),
        ));
    }
    let mut total_configs = 0u64;
    for (i, level) in plan.iter().enumerate() {
        check_level(plan, i)?;
        total_configs += level.configs as u64;
    }
    if total_configs > MAX_CONFIGS as u64 {
        return Err(Invalid::new(
            "plan",
            format!("a job has at most {MAX_CONFIGS} configurations in all, got {total_configs}"),
        ));
    }
    Ok(())
}

/// Level `i` of `plan`, checked against the limits and the levels before it.
fn check_level(plan: &[LevelSpec], i: usize) -> Result<(), Invalid> {
    let level = &plan[i];
    let f = |name: &str| format!("plan[{i}].{name}");
    if !(MIN_N..=MAX_N).contains(&level.n) {
        return Err(Invalid::new(
            f("n"),
            format!(
                "the particle count must lie in {MIN_N}..={MAX_N}, got {}",
                level.n
            ),
        ));
    }
    if !(1..=MAX_ORDER).contains(&level.order) {
        return Err(Invalid::new(
            f("order"),
            format!(
                "the multipole order must lie in 1..={MAX_ORDER}, got {}",
                level.order
            ),
        ));
    }
    let dim = dimension(level.n, level.order);
    if dim > MAX_DIMENSION {
        return Err(Invalid::new(
            f("n"),
            format!(
                "N = {} at L = {} is a system of dimension {dim}, beyond the {MAX_DIMENSION} this service solves",
                level.n, level.order
            ),
        ));
    }
    if !(1..=MAX_CONFIGS).contains(&level.configs) {
        return Err(Invalid::new(
            f("configs"),
            format!(
                "the number of configurations must lie in 1..={MAX_CONFIGS}, got {}",
                level.configs
            ),
        ));
    }
    if let Some(r) = level.reference_order {
        check_reference(plan, i, r)?;
    }
    if plan[..i].iter().any(|o| {
        o.n == level.n
            && o.order == level.order
            && o.two_body == level.two_body
            && o.reference_order == level.reference_order
    }) {
        return Err(Invalid::new(
            f("n"),
            format!(
                "level (N = {}, L = {}) appears twice in the plan",
                level.n, level.order
            ),
        ));
    }
    Ok(())
}

/// The reference order `r` of order-difference level `i`: below its order, with its base
/// level in the plan and at most the base's configurations.
fn check_reference(plan: &[LevelSpec], i: usize, r: u32) -> Result<(), Invalid> {
    let level = &plan[i];
    let f = |name: &str| format!("plan[{i}].{name}");
    if !(1..level.order).contains(&r) {
        return Err(Invalid::new(
            f("reference_order"),
            format!(
                "reference_order must lie in 1..{} (below the level's order), got {r}",
                level.order
            ),
        ));
    }
    match plan.iter().find(|o| o.is_base_of(level)) {
        None => Err(Invalid::new(
            f("reference_order"),
            format!(
                "an order-difference level needs its base level in the plan: N = {}, order = {r}, two_body = {}, no reference_order",
                level.n, level.two_body
            ),
        )),
        Some(b) if b.configs < level.configs => Err(Invalid::new(
            f("configs"),
            format!(
                "an order-difference level runs on the first configurations of its base level: at most {}, got {}",
                b.configs, level.configs
            ),
        )),
        Some(_) => Ok(()),
    }
}

/// The batch size: the request's, or about 3 s of work; with `H(q)` small enough that a
/// batch's post stays well inside the body limit; and no more than [`MAX_BATCHES`] batches.
fn batch_size_of(
    req: &JobRequest,
    plan: &[LevelSpec],
    phi: f64,
    hq_qmax: Option<f64>,
) -> Result<u32, Invalid> {
    let batch_size = match req.batch_size {
        Some(b) if !(1..=MAX_BATCH_SIZE).contains(&b) => {
            return Err(Invalid::new(
                "batch_size",
                format!("batch_size must lie in 1..={MAX_BATCH_SIZE}, got {b}"),
            ));
        }
        Some(b) => b,
        None => plan.iter().map(default_batch_size).min().unwrap_or(1),
    };
    let batch_size = match hq_qmax {
        Some(q_max) => {
            let per_config = hq_post_bytes(plan, phi, q_max);
            let fits = ((BODY_LIMIT / 2) as u64 / per_config.max(1)).max(1) as u32;
            if req.batch_size.is_some_and(|b| b > fits) {
                return Err(Invalid::new(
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
        return Err(Invalid::new(
            "batch_size",
            format!(
                "the job would have {batches} batches, more than {MAX_BATCHES}: raise batch_size"
            ),
        ));
    }
    Ok(batch_size)
}

#[cfg(test)]
#[path = "request_tests.rs"]
mod tests;
