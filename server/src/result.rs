//! The result of a job from its merged levels: the per-level averages as they are, and the
//! coefficients from the finest level, marked "not extrapolated" until the L and N
//! extrapolation exists.

use csm_shared::service::{Coefficients, Estimate, Extrapolation, JobResult, JobSpec, LevelResult, Provenance, Summary};

/// How configuration k of a level is made (recorded in every result).
pub const CONFIGURATIONS: &str = "csm_configs::generate(seed, k, N, phi), k = 0..configs: equilibrium hard spheres, ChaCha8, one stream per configuration";

/// Index of the finest level: largest N, then highest L.
pub fn finest_level(levels: &[LevelResult]) -> usize {
    (0..levels.len()).max_by_key(|&i| (levels[i].n, levels[i].order)).unwrap_or(0)
}

fn estimate(s: &Summary) -> Estimate {
    Estimate { value: s.mean, stderr: s.stderr }
}

pub fn build_result(spec: &JobSpec, complete: bool, levels: Vec<LevelResult>, worker_hosts: Vec<String>) -> JobResult {
    let provenance = Provenance {
        code_version: csm_shared::CODE_VERSION.to_string(),
        seed: spec.seed,
        configurations: CONFIGURATIONS.to_string(),
        counts: levels.iter().map(|l| l.configs).collect(),
        worker_hosts,
        ewald_tolerance: spec.ewald_tolerance,
    };
    let (coefficients, extrapolation) = if complete && !levels.is_empty() {
        let i = finest_level(&levels);
        let l = &levels[i];
        let coefficients = match (&l.dt, &l.dr, &l.k) {
            (Some(dt), Some(dr), Some(k)) => Some(Coefficients { dt: estimate(dt), dr: estimate(dr), k: estimate(k), eta: l.eta.as_ref().map(estimate) }),
            _ => None,
        };
        let note = format!(
            "not extrapolated: extrapolation in L and N is not available yet; the coefficients are the raw averages of the finest level (N = {}, L = {}) over {} configurations",
            l.n, l.order, l.configs
        );
        (coefficients, Some(Extrapolation { extrapolated: false, method: "none".to_string(), from_level: i, note }))
    } else {
        (None, None)
    };
    JobResult { complete, coefficients, extrapolation, levels, provenance }
}
