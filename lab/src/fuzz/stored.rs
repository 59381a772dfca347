//! The check at the end of a run: every stored job is a valid, normalized spec.

use anyhow::{Context, Result};
use csm_client::Client;
use csm_shared::service::{JobList, JobRequest, JobSpec, LevelSpec};

use super::report::FuzzReport;

/// Every stored job must be a spec that normalizes to itself.
pub(super) fn check_stored(client: &Client, report: &mut FuzzReport) -> Result<()> {
    let mut from: Option<i64> = None;
    loop {
        let q = match from {
            Some(f) => format!("?limit=100&from={f}"),
            None => "?limit=100".to_string(),
        };
        let list: JobList = client.jobs(&q).context("listing the stored jobs")?;
        for j in &list.results {
            report.jobs_stored += 1;
            let s = &j.spec;
            let request = JobRequest {
                hq_qmax: None,
                gamma: s.gamma,
                y: s.y,
                phi: s.phi,
                target: s.target,
                max_configs: s.max_configs,
                max_cpu_seconds: s.max_cpu_seconds,
                targets: (!s.targets.is_empty()).then(|| s.targets.clone()),
                quantities: (!s.targets.is_empty()).then(|| s.targets.keys().cloned().collect()),
                plan: if s.is_target_job() {
                    None
                } else {
                    Some(s.plan.clone())
                },
                seed: Some(s.seed),
                batch_size: Some(s.batch_size),
                compute: None,
            };
            // A target job's plan grows in rounds: its levels keep their theory, their counts
            // only grow from the pilot's, and an escalation appends order-difference levels.
            let grown_from = |again: &JobSpec| {
                s.is_target_job()
                    && again.plan.len() <= s.plan.len()
                    && s.plan[again.plan.len()..]
                        .iter()
                        .all(|l| l.reference_order.is_some())
                    && again.plan.iter().zip(&s.plan).all(|(a, b)| {
                        LevelSpec {
                            configs: b.configs,
                            ..*a
                        } == *b
                            && a.configs <= b.configs
                    })
                    && JobSpec {
                        hq_qmax: None,
                        plan: s.plan.clone(),
                        ..again.clone()
                    } == *s
            };
            // A job answered from the atlas is stored as the atlas's answer to that spec.
            let answered = |again: &JobSpec| {
                s.answered_by.is_some()
                    && csm_atlas::Atlas::embedded().is_ok_and(|atlas| {
                        csm_server::job::atlas_answer::answer(again, atlas)
                            .is_some_and(|(stored, _)| &stored == s)
                    })
            };
            match csm_server::job::request::normalize(&request) {
                Ok(again) if &again == s || grown_from(&again) || answered(&again) => {}
                Ok(again) => report.findings.push(format!(
                    "stored job {} does not normalize to itself: {again:?} vs {s:?}",
                    j.id
                )),
                Err(e) => report
                    .findings
                    .push(format!("stored job {} is invalid: {e}", j.id)),
            }
        }
        match list.next {
            Some(n) => from = Some(n),
            None => return Ok(()),
        }
    }
}
