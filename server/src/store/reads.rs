//! The projections the API shows. Reads never decide anything: a finished job's result was
//! built and stored by the transaction that merged its last batch ([`super::merge`]), and is
//! read back as stored (a result post refused as stale later updates the stored provenance's
//! record of the workers, in the transaction that counts it on its lease).

use csm_physics::extrapolation::JointStats;
use csm_physics::hq_estimate::{ConfigShells, ConfigValues};
use csm_physics::precision::Observables;
use std::collections::HashMap;

use csm_shared::service::{
    BatchLease, BatchView, ConfigObservables, JobList, JobResult, JobSpec, JobStatus, JobView,
    LevelConfigs, LevelProgress, LevelResult, Plan, Progress, Summary, Welford,
};
use sqlx::SqliteConnection;

use super::rows::{BatchRow, ConfigRow, JobRow, LeaseRow, LevelRow, LevelValues};
use super::{Store, StoreError, StoreResult, parse_build, parse_spec, parse_stats, status_of};
use crate::job::Invalid;
use crate::job::fleet::{Fleet, LeaseRecord, contributions};
use crate::job::result::{Decision, Finished, Merged, build_result, decide, estimate};
use crate::time::rfc3339;

impl Store {
    /// The full view of one job (status, progress, per-level results, provenance).
    pub async fn job(&self, job_id: i64) -> StoreResult<Option<JobView>> {
        let mut tx = self.pool.begin().await?;
        let row: Option<JobRow> = sqlx::query_as(
            "SELECT spec, status, error, created_at, started_at, finished_at, result FROM jobs WHERE id = ?1",
        )
        .bind(job_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            return Ok(None);
        };
        let spec = parse_spec(&row.spec)?;
        let status = status_of(&row.status)?;
        let (merged, mut progress) = merged(&mut tx, job_id, &spec, false).await?;
        let (preparing,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM batches WHERE job_id = ?1 AND status = 'leased' AND phase = 'preparing'")
            .bind(job_id)
            .fetch_one(&mut *tx)
            .await?;
        progress.preparing = preparing as u64;
        let mut legacy = None;
        let result: JobResult = match row.result {
            Some(text) => serde_json::from_str(&text)
                .map_err(|e| StoreError::Corrupt(format!("job {job_id}: stored result: {e}")))?,
            None if status == JobStatus::Succeeded => {
                // Succeeded before results were stored by the merge: decided once now, kept.
                let r = legacy_result(&mut tx, job_id, &spec).await?;
                legacy = Some(result_text(job_id, &r)?);
                r
            }
            None => {
                let fleet = fleet(&mut tx, job_id).await?;
                build_result(&spec, merged, None, None, fleet)
            }
        };
        tx.commit().await?;
        if let Some(text) = legacy {
            sqlx::query("UPDATE jobs SET result = ?2 WHERE id = ?1 AND result IS NULL")
                .bind(job_id)
                .bind(text)
                .execute(&self.pool)
                .await?;
        }
        Ok(Some(JobView {
            id: job_id,
            status,
            spec,
            created_at: rfc3339(row.created_at),
            started_at: row.started_at.map(rfc3339),
            finished_at: row.finished_at.map(rfc3339),
            progress,
            result,
            error: row.error,
            si: None,
        }))
    }

    /// One page of jobs, newest first, optionally only those in `statuses`.
    pub async fn jobs(
        &self,
        statuses: &[JobStatus],
        limit: u32,
        from: Option<i64>,
    ) -> StoreResult<JobList> {
        let wanted: Vec<&str> = if statuses.is_empty() {
            JobStatus::ALL.iter().map(|s| s.as_str()).collect()
        } else {
            statuses.iter().map(|s| s.as_str()).collect()
        };
        let wanted = serde_json::to_string(&wanted).expect("strings serialize");
        let ids: Vec<(i64,)> = sqlx::query_as("SELECT id FROM jobs WHERE status IN (SELECT value FROM json_each(?1)) AND id <= ?2 ORDER BY id DESC LIMIT ?3")
            .bind(&wanted)
            .bind(from.unwrap_or(i64::MAX))
            .bind(limit as i64 + 1)
            .fetch_all(&self.pool)
            .await?;
        let (total,): (i64,) = sqlx::query_as(
            "SELECT COUNT(*) FROM jobs WHERE status IN (SELECT value FROM json_each(?1))",
        )
        .bind(&wanted)
        .fetch_one(&self.pool)
        .await?;
        let next = (ids.len() > limit as usize).then(|| ids[limit as usize].0);
        let mut results = Vec::new();
        for (id,) in ids.into_iter().take(limit as usize) {
            if let Some(j) = self.job(id).await? {
                results.push(j);
            }
        }
        Ok(JobList {
            results,
            limit,
            from,
            next,
            total: total as u64,
        })
    }

    /// The batches of a job, in order.
    pub async fn batches(&self, job_id: i64) -> StoreResult<Option<Vec<BatchView>>> {
        let exists: Option<(i64,)> = sqlx::query_as("SELECT id FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_optional(&self.pool)
            .await?;
        if exists.is_none() {
            return Ok(None);
        }
        let rows: Vec<BatchRow> = sqlx::query_as(
            "SELECT id, level, first_index, count, status, attempts, failures, COALESCE(host, worker) AS worker, last_error FROM batches WHERE job_id = ?1 ORDER BY id",
        )
        .bind(job_id)
        .fetch_all(&self.pool)
        .await?;
        let mut conn = self.pool.acquire().await?;
        let mut leases: HashMap<i64, Vec<BatchLease>> = HashMap::new();
        for (row, record) in lease_records(&mut conn, job_id).await? {
            leases.entry(row.batch_id).or_default().push(BatchLease {
                attempt: row.attempt.max(0) as u32,
                worker: record.worker,
                host: record.host,
                build: record.build,
                outcome: record.outcome,
                error: row.error,
                solve_seconds: row.solve_seconds,
                stale_posts: record.stale_posts as u32,
            });
        }
        Ok(Some(
            rows.into_iter()
                .map(|r| BatchView {
                    leases: leases.remove(&r.id).unwrap_or_default(),
                    id: r.id,
                    level: r.level as u32,
                    first_index: r.first_index as u64,
                    count: r.count as u32,
                    status: r.status,
                    attempts: r.attempts as u32,
                    failures: r.failures as u32,
                    worker: r.worker,
                    last_error: r.last_error,
                })
                .collect(),
        ))
    }

    /// The per-configuration observables of a level, by index (for checks and exports).
    pub async fn config_results(
        &self,
        job_id: i64,
        level: usize,
    ) -> StoreResult<Vec<ConfigObservables>> {
        let mut conn = self.pool.acquire().await?;
        config_results(&mut conn, job_id, level).await
    }

    /// The stored values of level `level`'s merged configurations, in index order (`None`
    /// when there is no such job; an error naming the range when the level is not in its plan).
    pub async fn level_configs(
        &self,
        job_id: i64,
        level: u32,
    ) -> StoreResult<Option<LevelConfigs>> {
        let spec: Option<(String,)> = sqlx::query_as("SELECT spec FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_optional(&self.pool)
            .await?;
        let Some((spec,)) = spec else {
            return Ok(None);
        };
        let spec = parse_spec(&spec)?;
        let Some(level_spec) = spec.plan.get(level as usize).copied() else {
            return Err(Invalid::new(
                "level",
                format!(
                    "job {job_id} has levels 0 to {}, not {level}",
                    spec.plan.len() - 1
                ),
            )
            .into());
        };
        Ok(Some(LevelConfigs {
            level,
            spec: level_spec,
            configs: self.config_results(job_id, level as usize).await?,
        }))
    }

    /// For a batch of an order-difference level: the values of its configurations that the
    /// job's base level (same N and two-body flag, order = the reference order) has merged,
    /// in index order, if it has merged all of them (so that the worker need not solve the
    /// base order again); `None` otherwise.
    pub async fn reference_values(
        &self,
        job_id: i64,
        spec: &JobSpec,
        level: usize,
        first_index: u64,
        count: u32,
    ) -> StoreResult<Option<Vec<ConfigObservables>>> {
        let Some(this) = spec.plan.get(level) else {
            return Ok(None);
        };
        let Some(base) = spec.plan.iter().position(|l| l.is_base_of(this)) else {
            return Ok(None);
        };
        let mut conn = self.pool.acquire().await?;
        let end = first_index + count as u64;
        let rows = config_rows(&mut conn, job_id, base, first_index..end).await?;
        if rows.len() != count as usize {
            return Ok(None);
        }
        Ok(Some(
            rows.into_iter()
                .map(config_observables)
                .collect::<Result<_, _>>()?,
        ))
    }

    /// Counts for `/metrics`: jobs by status, batches by status, configurations finished since
    /// `since` (ms).
    pub async fn counts(&self, since: i64) -> StoreResult<Counts> {
        let jobs: Vec<(String, i64)> =
            sqlx::query_as("SELECT status, COUNT(*) FROM jobs GROUP BY status")
                .fetch_all(&self.pool)
                .await?;
        let batches: Vec<(String, i64)> =
            sqlx::query_as("SELECT status, COUNT(*) FROM batches GROUP BY status")
                .fetch_all(&self.pool)
                .await?;
        let (recent,): (i64,) =
            sqlx::query_as("SELECT COALESCE(SUM(count), 0) FROM batches WHERE status = 'done' AND finished_at >= ?1").bind(since).fetch_one(&self.pool).await?;
        Ok(Counts {
            jobs,
            batches,
            recent_configurations: recent,
        })
    }
}

/// What `/metrics` counts in the store.
pub struct Counts {
    /// Jobs by status.
    pub jobs: Vec<(String, i64)>,
    /// Batches by status.
    pub batches: Vec<(String, i64)>,
    /// Configurations merged since the time asked for.
    pub recent_configurations: i64,
}

/// A job's levels as merged, with its progress (`preparing` left at 0); the series
/// co-moments only when `covariance` (a finished job's estimate needs them, a view does not).
pub(super) async fn merged(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
    covariance: bool,
) -> StoreResult<(Merged, Progress)> {
    let rows: Vec<LevelRow> = sqlx::query_as(
        "SELECT done, stats, residual_max, solve_seconds FROM levels WHERE job_id = ?1 ORDER BY level",
    )
    .bind(job_id)
    .fetch_all(&mut *conn)
    .await?;
    if rows.len() != spec.plan.len() {
        return Err(StoreError::Corrupt(format!(
            "job {job_id} has {} level rows for a plan of {} levels",
            rows.len(),
            spec.plan.len()
        )));
    }
    let mut progress = Progress {
        done: 0,
        total: 0,
        levels: Vec::new(),
        preparing: 0,
    };
    let mut merged = Merged::default();
    for (level, row) in spec.plan.iter().zip(rows) {
        let stats = parse_stats(&row.stats)?;
        let done = row.done as u64;
        progress.done += done;
        progress.total += level.configs as u64;
        progress.levels.push(LevelProgress {
            level: *level,
            done,
        });
        let some = |w: &Welford| (w.count > 0).then(|| Summary::of(w));
        merged.levels.push(LevelResult {
            level: *level,
            configs: done,
            dt: some(&stats.dt),
            dr: some(&stats.dr),
            k: some(&stats.k),
            eta: stats.eta.as_ref().and_then(some),
            residual_max: row.residual_max,
            solve_seconds: row.solve_seconds,
        });
        merged.partials.push(stats);
    }
    if covariance {
        merged.series_joint = series_joint(conn, job_id, spec).await?;
    }
    Ok((merged, progress))
}

/// Who contributed to a job: the hosts that posted its merged results, and every lease of
/// its batches grouped by worker.
pub(super) async fn fleet(conn: &mut SqliteConnection, job_id: i64) -> StoreResult<Fleet> {
    let hosts: Vec<(String,)> = sqlx::query_as(
        "SELECT DISTINCT host FROM batches WHERE job_id = ?1 AND host IS NOT NULL ORDER BY host",
    )
    .bind(job_id)
    .fetch_all(&mut *conn)
    .await?;
    let leases = lease_records(conn, job_id).await?;
    let records: Vec<LeaseRecord> = leases.into_iter().map(|(_, r)| r).collect();
    Ok(Fleet {
        hosts: hosts.into_iter().map(|h| h.0).collect(),
        workers: contributions(&records),
    })
}

/// Every lease of a job's batches, in batch and attempt order, with its batch id and row.
async fn lease_records(
    conn: &mut SqliteConnection,
    job_id: i64,
) -> StoreResult<Vec<(LeaseRow, LeaseRecord)>> {
    let rows: Vec<LeaseRow> = sqlx::query_as(
        "SELECT batch_id, attempt, worker, host, build, outcome, error, configs, solve_seconds, stale_posts FROM batch_attempts WHERE job_id = ?1 ORDER BY batch_id, attempt",
    )
    .bind(job_id)
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter()
        .map(|r| {
            let build = parse_build(r.batch_id, r.build.as_deref())?;
            let record = LeaseRecord {
                worker: r.worker.clone(),
                host: r.host.clone(),
                build,
                outcome: r.outcome.clone(),
                configs: r.configs.unwrap_or(0).max(0) as u64,
                solve_seconds: r.solve_seconds.unwrap_or(0.0),
                stale_posts: r.stale_posts.max(0) as u64,
            };
            Ok((r, record))
        })
        .collect()
}

/// The result of a finished job from the decision on its merged levels: what the merge
/// stores.
pub(super) async fn finished_result(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
    merged: Merged,
    finished: Finished,
) -> StoreResult<JobResult> {
    let hq_configs = match spec.hq_qmax {
        Some(_) => hq_configs(conn, job_id, spec).await?,
        None => None,
    };
    let fleet = fleet(conn, job_id).await?;
    Ok(build_result(
        spec,
        merged,
        Some(finished),
        hq_configs.as_ref(),
        fleet,
    ))
}

/// A succeeded job's result computed from its stored levels (jobs that succeeded before the
/// merge stored results).
async fn legacy_result(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
) -> StoreResult<JobResult> {
    let (merged, _) = merged(conn, job_id, spec, true).await?;
    let finished = match decide(spec, &merged) {
        Decision::Finish(f) => *f,
        Decision::Continue(round) => Finished {
            estimated: estimate(spec, &merged),
            stopping: Some(round.describe()),
        },
    };
    finished_result(conn, job_id, spec, merged, finished).await
}

/// A result as stored.
pub(super) fn result_text(job_id: i64, result: &JobResult) -> StoreResult<String> {
    serde_json::to_string(result)
        .map_err(|e| StoreError::Corrupt(format!("job {job_id}: result not serializable: {e}")))
}

async fn config_results(
    conn: &mut SqliteConnection,
    job_id: i64,
    level: usize,
) -> StoreResult<Vec<ConfigObservables>> {
    config_rows(conn, job_id, level, 0..i64::MAX as u64)
        .await?
        .into_iter()
        .map(config_observables)
        .collect()
}

/// The stored configurations `indices` of a level, in index order.
async fn config_rows(
    conn: &mut SqliteConnection,
    job_id: i64,
    level: usize,
    indices: std::ops::Range<u64>,
) -> StoreResult<Vec<ConfigRow>> {
    Ok(sqlx::query_as(
        "SELECT idx, dt, dr, k, eta, nu, residual, condition_estimate, seconds, hq FROM config_results WHERE job_id = ?1 AND level = ?2 AND idx >= ?3 AND idx < ?4 ORDER BY idx",
    )
    .bind(job_id)
    .bind(level as i64)
    .bind(indices.start as i64)
    .bind(indices.end as i64)
    .fetch_all(&mut *conn)
    .await?)
}

/// The per-configuration `H(q)` of the result's base level and of its last
/// order-difference level (empty without one), from the stored configurations; `None`
/// when a configuration has none or the shells differ.
async fn hq_configs(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
) -> StoreResult<Option<ConfigValues>> {
    let Some(b) = spec.plan.base_level() else {
        return Ok(None);
    };
    let last = spec.plan.series_of(b).last().copied();
    let shells = |configs: Vec<ConfigObservables>| -> Option<Vec<ConfigShells>> {
        configs
            .into_iter()
            .map(|c| {
                c.hq.map(|v| ConfigShells {
                    h: v.h,
                    h_distinct: v.h_distinct,
                    s: v.s,
                })
            })
            .collect()
    };
    let Some(base) = shells(config_results(conn, job_id, b).await?) else {
        return Ok(None);
    };
    let last_difference = match last {
        Some(d) => match shells(config_results(conn, job_id, d).await?) {
            Some(v) => v,
            None => return Ok(None),
        },
        None => Vec::new(),
    };
    Ok(Some(ConfigValues {
        base,
        last_difference,
    }))
}

/// The joint co-moments of `(X(base order), X(L) - X(base order)` for every order L of the
/// order series`)` over the configurations that carry the base level and every level of its
/// series (the precision scheme's covariances of the means it combines); `None` without a
/// base level with a series.
async fn series_joint(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
) -> StoreResult<Option<Observables<JointStats>>> {
    let Some(base) = spec.plan.base_level() else {
        return Ok(None);
    };
    let series = spec.plan.series_of(base);
    if series.is_empty() {
        return Ok(None);
    }
    // Position of each level in the joint vector: the base first, then the series by order.
    let slot = |level: i64| {
        std::iter::once(base)
            .chain(series.iter().copied())
            .position(|l| l as i64 == level)
    };
    let rows: Vec<LevelValues> = sqlx::query_as(
        "SELECT idx, level, dt, dr, k, eta FROM config_results WHERE job_id = ?1 ORDER BY idx, level",
    )
    .bind(job_id)
    .fetch_all(&mut *conn)
    .await?;
    let dim = 1 + series.len();
    let stresslets =
        spec.plan[base].has_stresslets() && series.iter().all(|&i| spec.plan[i].has_stresslets());
    let mut joint = Observables::<JointStats>::empty(stresslets, dim);
    for configuration in rows.chunk_by(|a, b| a.idx == b.idx) {
        let mut values: Vec<Option<Observables<f64>>> = vec![None; dim];
        for r in configuration {
            if let Some(i) = slot(r.level) {
                values[i] = Some(Observables {
                    dt: r.dt,
                    dr: r.dr,
                    k: r.k,
                    eta: r.eta,
                });
            }
        }
        if let Some(values) = values.into_iter().collect::<Option<Vec<_>>>() {
            joint.push(&values).map_err(|e| {
                StoreError::Corrupt(format!("job {job_id}: configuration values: {e}"))
            })?;
        }
    }
    Ok(Some(joint))
}

fn config_observables(row: ConfigRow) -> StoreResult<ConfigObservables> {
    let hq = row
        .hq
        .map(|text| serde_json::from_str(&text))
        .transpose()
        .map_err(|e| StoreError::Corrupt(format!("configuration {}: stored H(q): {e}", row.idx)))?;
    Ok(ConfigObservables {
        index: row.idx as u64,
        dt: row.dt,
        dr: row.dr,
        k: row.k,
        eta: row.eta,
        nu: row.nu,
        residual: row.residual,
        condition_estimate: row.condition_estimate,
        seconds: row.seconds,
        hq,
    })
}
