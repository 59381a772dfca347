//! A target job answered from the atlas: when the atlas's estimate at the job's state point
//! meets every judged target, the job succeeds at once with that estimate and no
//! configuration (unless the request asked for a computation). Pure: the HTTP layer asks,
//! the store records.

use csm_atlas::Atlas;
use csm_shared::service::{
    AtlasEstimate, Coefficients, Estimate, Extrapolation, JobResult, JobSpec, Provenance,
    ResultSource,
};

/// What `answered_by` holds for an atlas answer.
pub const ANSWERED_BY_ATLAS: &str = "atlas";

/// The atlas's answer to `spec`, as the job to store (its plan emptied) and its result; `None`
/// when the job must be computed: not a target job, `H(q)` asked for, outside the atlas or
/// beyond its nodes (an extrapolation is checked on a few held-out points only, so it is a
/// preview, never a result), or a judged coefficient's target missed.
pub fn answer(spec: &JobSpec, atlas: &Atlas) -> Option<(JobSpec, JobResult)> {
    if !spec.is_target_job() || spec.hq_qmax.is_some() {
        return None;
    }
    let estimate = atlas.estimate(spec.gamma, spec.y, spec.phi, None).ok()?;
    if estimate.extrapolated {
        return None;
    }
    let judged = ["dt", "dr", "k", "eta"]
        .into_iter()
        .filter_map(|q| Some((q, spec.target_of(q)?)));
    for (q, target) in judged {
        let v = estimate.coefficients.get(q)?;
        if v.total > target * v.value.abs() {
            return None;
        }
    }
    let coefficient = |q: &str| -> Option<Estimate> {
        let v = estimate.coefficients.get(q)?;
        let target = spec.target_of(q);
        Some(Estimate {
            value: v.value,
            stderr: None,
            systematic: Some(v.total),
            finite_size: None,
            finite_size_residual: None,
            dof: None,
            total: Some(v.total),
            target,
            met: target.map(|t| v.total <= t * v.value.abs()),
        })
    };
    let coefficients = Coefficients {
        dt: coefficient("dt")?,
        dr: coefficient("dr")?,
        k: coefficient("k")?,
        eta: coefficient("eta"),
    };
    let stored = JobSpec {
        plan: Vec::new(),
        planner: None,
        answered_by: Some(ANSWERED_BY_ATLAS.to_string()),
        ..spec.clone()
    };
    let result = JobResult {
        complete: true,
        coefficients: Some(coefficients),
        extrapolation: Some(Extrapolation {
            extrapolated: false,
            method: "atlas: local Lagrange interpolation over its nodes (cubic in phi, linear in the particle coordinate and in gamma), node errors carried by the weights, interpolation error measured by leaving nodes out".into(),
            from_level: 0,
            note: note(&estimate),
            warnings: Vec::new(),
            stopping: Some("the atlas meets every target: no configuration computed (ask for \"compute\": true to compute)".into()),
        }),
        levels: Vec::new(),
        provenance: Provenance {
            code_version: csm_shared::CODE_VERSION.to_string(),
            build: Some(csm_provenance::this_build()),
            seed: spec.seed,
            configurations: "none: answered from the atlas (docs/atlas.md)".into(),
            counts: Vec::new(),
            worker_hosts: Vec::new(),
            worker_builds: Vec::new(),
            workers: Vec::new(),
            ewald_tolerance: spec.ewald_tolerance,
        },
        hq: None,
        source: ResultSource::Atlas,
        atlas: Some(estimate),
    };
    Some((stored, result))
}

fn note(e: &AtlasEstimate) -> String {
    format!(
        "interpolated from {} weights over the atlas's {} nodes (phi <= {}, written {}{})",
        e.nodes.len(),
        e.atlas.nodes,
        e.atlas.phi_max,
        e.atlas.written_at,
        e.atlas
            .commit
            .as_ref()
            .map(|c| format!(", node jobs under {c}"))
            .unwrap_or_default()
    )
}
