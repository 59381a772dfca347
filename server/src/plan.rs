//! From a submitted [`JobRequest`] to the normalized [`JobSpec`] that is stored: validation of
//! every field (errors name it), the plan chosen for an accuracy target, and the batch size.

use csm_physics::precision::Scheme;
use csm_shared::service::{JobRequest, JobSpec, LevelSpec};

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
/// Accepted accuracy targets (relative standard error).
pub const TARGET_RANGE: (f64, f64) = (0.002, 0.2);
/// Seed used when a request gives none (so identical requests are the same job).
pub const DEFAULT_SEED: u64 = 1;
/// Ewald tolerance of every periodic solve.
pub const EWALD_TOLERANCE: f64 = csm_physics::multipole::periodic::DEFAULT_TOLERANCE;

/// The particle count and orders of the plan chosen for an accuracy target: the base level
/// at `TARGET_BASE_ORDER`, and order-difference levels up to `TARGET_HIGH_ORDER` on a subset
/// (the precision scheme of `csm_physics::precision`), all with two-body corrections.
pub const TARGET_N: u32 = 64;
pub const TARGET_BASE_ORDER: u32 = 3;
pub const TARGET_HIGH_ORDER: u32 = 5;
/// Relative standard deviation over configurations assumed for the noisiest coefficient at
/// N = 64, L = 3: K (measured 5.5 % at gamma = 0.9, y = 10, phi = 0.25, 12 configurations; Dt
/// 0.45 %, Dr 0.3 %, eta 0.2 %), rounded up about twofold because K's relative spread grows
/// with phi as K falls.
pub const TARGET_RELATIVE_SPREAD: f64 = 0.1;
/// Fewest configurations per level of a target plan.
pub const TARGET_MIN_CONFIGS: u32 = 16;
/// Fewest configurations, and the fraction of the base level's, of an order-difference level:
/// the per-configuration differences vary little (hard spheres at phi = 0.25: the L = 3 to 5
/// difference of Dt has a spread of 4 % of its mean, K 10 %), so a few suffice.
pub const TARGET_MIN_SERIES_CONFIGS: u32 = 4;
pub const TARGET_SERIES_FRACTION: u32 = 8;

/// The plan for an accuracy target `t`: N = 64, L = 3 with two-body corrections on
/// `M = max(16, ceil((0.1 / t)^2))` configurations (so that the standard error of the
/// noisiest coefficient, `0.1 / sqrt(M)` relative, is at most `t`; `t = 0.01`: 100), and the
/// differences to L = 4 and L = 5 on the first `max(4, ceil(M / 8))` of them.
pub fn plan_for_target(target: f64) -> Vec<LevelSpec> {
    let m = ((TARGET_RELATIVE_SPREAD / target).powi(2))
        .ceil()
        .max(TARGET_MIN_CONFIGS as f64) as u32;
    let m_series = m
        .div_ceil(TARGET_SERIES_FRACTION)
        .max(TARGET_MIN_SERIES_CONFIGS)
        .min(m);
    LevelSpec::plan_of(&Scheme {
        n: TARGET_N as usize,
        base_order: TARGET_BASE_ORDER as usize,
        high_order: TARGET_HIGH_ORDER as usize,
        base_configs: m as usize,
        series_configs: m_series as usize,
        two_body: true,
    })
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
    let plan = match (&req.target, &req.plan) {
        (None, None) => {
            return Err(ApiError::invalid(
                "target",
                "give either an accuracy target or an explicit plan",
            ));
        }
        (Some(_), Some(_)) => {
            return Err(ApiError::invalid(
                "plan",
                "give either an accuracy target or an explicit plan, not both",
            ));
        }
        (Some(t), None) => {
            let t = finite("target", *t)?;
            if !(TARGET_RANGE.0..=TARGET_RANGE.1).contains(&t) {
                return Err(ApiError::invalid(
                    "target",
                    format!(
                        "target (relative standard error) must lie in [{}, {}], got {t}",
                        TARGET_RANGE.0, TARGET_RANGE.1
                    ),
                ));
            }
            plan_for_target(t)
        }
        (None, Some(plan)) => plan.clone(),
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
        gamma,
        y,
        phi,
        seed: req.seed.unwrap_or(DEFAULT_SEED),
        target: req.target,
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
        let p = plan_for_target(0.01);
        assert_eq!(p.len(), 3);
        assert_eq!(
            p[0],
            LevelSpec {
                n: 64,
                order: 3,
                configs: 100,
                two_body: true,
                reference_order: None
            }
        );
        assert_eq!(
            p[2],
            LevelSpec {
                n: 64,
                order: 5,
                configs: 13,
                two_body: true,
                reference_order: Some(3)
            }
        );
        assert_eq!(plan_for_target(0.2)[0].configs, TARGET_MIN_CONFIGS);
        assert_eq!(plan_for_target(0.2)[1].configs, TARGET_MIN_SERIES_CONFIGS);
        let s = normalize(&req(r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01}"#)).unwrap();
        assert_eq!(s.seed, DEFAULT_SEED);
        assert!(s.batch_size >= 1 && s.batch_size <= 8, "{}", s.batch_size);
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
