//! Writes that merge: a job submitted with its levels and batches, a batch's result merged
//! once under its lease token, and — in the transaction that merged a job's last batch — the
//! job layer's decision applied: another round's levels and batches, or the finished result
//! stored. The decision is taken there, once; reads only show it.

use csm_shared::service::{
    BuildInfo, JobSpec, JobStatus, LevelSpec, Partial, Plan, ResultAck, ResultPost,
};
use sqlx::SqliteConnection;

use super::leases::tokens_equal;
use super::reads::{finished_result, merged, result_text};
use super::rows::PostedBatch;
use super::{Store, StoreError, StoreResult, parse_build, parse_spec, parse_stats, status_of};
use crate::job::post::check_post;
use crate::job::result::Decision;
use crate::job::rounds::Round;

impl Store {
    /// Stores a new job, or returns the live (or succeeded) job with the same spec:
    /// `(id, status, created)`. The batch size is not part of a job's identity: it changes how
    /// the work is cut, not the numbers (configuration k is a function of the seed and k).
    pub async fn submit(&self, spec: &JobSpec, now: i64) -> StoreResult<(i64, JobStatus, bool)> {
        let (stored, key) = spec_texts(spec)?;
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        if let Some(found) = existing_job(&mut tx, &key).await? {
            return Ok(found);
        }
        let (id,): (i64,) = sqlx::query_as("INSERT INTO jobs (dedup_key, spec, status, created_at) VALUES (?1, ?2, 'queued', ?3) RETURNING id")
            .bind(&key)
            .bind(&stored)
            .bind(now)
            .fetch_one(&mut *tx)
            .await?;
        for (level, l) in spec.plan.iter().enumerate() {
            insert_level(&mut tx, id, level, l, spec.batch_size).await?;
        }
        tx.commit().await?;
        Ok((id, JobStatus::Queued, true))
    }

    /// Records a job answered without computation (from the atlas): stored succeeded, its
    /// result with it, no level and no batch. An identical job already stored is returned
    /// instead, as [`Store::submit`] does.
    pub async fn submit_answered(
        &self,
        spec: &JobSpec,
        result: &csm_shared::service::JobResult,
        now: i64,
    ) -> StoreResult<(i64, JobStatus, bool)> {
        let (stored, key) = spec_texts(spec)?;
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        if let Some(found) = existing_job(&mut tx, &key).await? {
            return Ok(found);
        }
        let (id,): (i64,) = sqlx::query_as("INSERT INTO jobs (dedup_key, spec, status, created_at, started_at, finished_at) VALUES (?1, ?2, 'succeeded', ?3, ?3, ?3) RETURNING id")
            .bind(&key)
            .bind(&stored)
            .bind(now)
            .fetch_one(&mut *tx)
            .await?;
        sqlx::query("UPDATE jobs SET result = ?2 WHERE id = ?1")
            .bind(id)
            .bind(super::reads::result_text(id, result)?)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok((id, JobStatus::Succeeded, true))
    }

    /// Accepts the result of a batch once, under its current token; a repeat of the accepted
    /// post is acknowledged as a duplicate and merged no second time. With the ack: for a
    /// merged post, the lease loop that held the batch and its build.
    pub async fn post_result(
        &self,
        batch_id: i64,
        post: &ResultPost,
        now: i64,
    ) -> StoreResult<(ResultAck, Option<MergedBy>)> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let batch: Option<PostedBatch> = sqlx::query_as(
            "SELECT status, token, job_id, level, first_index, count FROM batches WHERE id = ?1",
        )
        .bind(batch_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(batch) = batch else {
            return Err(StoreError::NotFound(format!("no batch {batch_id}")));
        };
        let current = batch
            .token
            .as_deref()
            .is_some_and(|t| tokens_equal(t, &post.token));
        if batch.status == "done" && current {
            let (js,): (String,) = sqlx::query_as("SELECT status FROM jobs WHERE id = ?1")
                .bind(batch.job_id)
                .fetch_one(&mut *tx)
                .await?;
            let ack = ResultAck {
                accepted: false,
                duplicate: true,
                job_status: status_of(&js)?,
            };
            return Ok((ack, None));
        }
        if batch.status != "leased" || !current {
            drop(tx);
            self.count_stale_post(batch_id, &post.token).await?;
            return Err(self.not_current(batch_id).await);
        }
        let job_id = batch.job_id;
        let (spec,): (String,) = sqlx::query_as("SELECT spec FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_one(&mut *tx)
            .await?;
        let spec = parse_spec(&spec)?;
        let by = merge_batch(&mut tx, batch_id, &batch, &spec, post, now).await?;
        let (left,): (i64,) =
            sqlx::query_as("SELECT COUNT(*) FROM batches WHERE job_id = ?1 AND status != 'done'")
                .bind(job_id)
                .fetch_one(&mut *tx)
                .await?;
        let job_status = if left == 0 {
            complete(&mut tx, job_id, &spec, now).await?
        } else {
            JobStatus::Running
        };
        tx.commit().await?;
        let ack = ResultAck {
            accepted: true,
            duplicate: false,
            job_status,
        };
        Ok((ack, by))
    }
}

/// A spec as stored, and its deduplication key (the spec without its batch size).
fn spec_texts(spec: &JobSpec) -> StoreResult<(String, String)> {
    let json = |s: &JobSpec| {
        serde_json::to_string(s)
            .map_err(|e| StoreError::Corrupt(format!("spec not serializable: {e}")))
    };
    Ok((
        json(spec)?,
        json(&JobSpec {
            batch_size: 0,
            ..spec.clone()
        })?,
    ))
}

/// The live job (neither failed nor canceled) with this deduplication key, as a submission
/// answers it.
async fn existing_job(
    conn: &mut SqliteConnection,
    key: &str,
) -> StoreResult<Option<(i64, JobStatus, bool)>> {
    let existing: Option<(i64, String)> = sqlx::query_as(
        "SELECT id, status FROM jobs WHERE dedup_key = ?1 AND status NOT IN ('failed', 'canceled')",
    )
    .bind(key)
    .fetch_optional(&mut *conn)
    .await?;
    existing
        .map(|(id, status)| Ok((id, status_of(&status)?, false)))
        .transpose()
}

/// The lease loop whose post was merged, its build, and what the post held.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedBy {
    pub worker: String,
    pub build: Option<BuildInfo>,
    pub configurations: u64,
    /// The solver seconds of the post's configurations.
    pub solve_seconds: f64,
}

/// Checks a post against its batch and merges it: every configuration stored, the level's
/// statistics merged (Chan), the batch done, its lease closed as merged. Returns who held
/// the lease (`None` for a lease from before leases were recorded).
async fn merge_batch(
    conn: &mut SqliteConnection,
    batch_id: i64,
    batch: &PostedBatch,
    spec: &JobSpec,
    post: &ResultPost,
    now: i64,
) -> StoreResult<Option<MergedBy>> {
    let (job_id, level) = (batch.job_id, batch.level);
    let Some(level_spec) = spec.plan.get(level as usize).copied() else {
        return Err(StoreError::Corrupt(format!(
            "job {job_id} has no level {level} in its plan"
        )));
    };
    let partial = check_post(
        post,
        batch.first_index as u64,
        batch.count as usize,
        level_spec.has_stresslets(),
        spec.hq_qmax.is_some(),
    )?;
    let (stats, residual_max, solve_seconds): (String, Option<f64>, f64) = sqlx::query_as(
        "SELECT stats, residual_max, solve_seconds FROM levels WHERE job_id = ?1 AND level = ?2",
    )
    .bind(job_id)
    .bind(level)
    .fetch_one(&mut *conn)
    .await?;
    for c in &post.configs {
        let hq =
            c.hq.as_ref()
                .map(serde_json::to_string)
                .transpose()
                .map_err(|e| StoreError::Corrupt(format!("H(q) not serializable: {e}")))?;
        sqlx::query(
            "INSERT INTO config_results (job_id, level, idx, batch_id, dt, dr, k, eta, nu, residual, condition_estimate, seconds, hq)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)",
        )
        .bind(job_id)
        .bind(level)
        .bind(c.index as i64)
        .bind(batch_id)
        .bind(c.dt)
        .bind(c.dr)
        .bind(c.k)
        .bind(c.eta)
        .bind(c.nu)
        .bind(c.residual)
        .bind(c.condition_estimate)
        .bind(c.seconds)
        .bind(hq)
        .execute(&mut *conn)
        .await?;
    }
    let merged = parse_stats(&stats)?.merge(&partial);
    let batch_residual = post.configs.iter().map(|c| c.residual).fold(0.0, f64::max);
    let residual_max = Some(residual_max.map_or(batch_residual, |r| r.max(batch_residual)));
    let batch_seconds: f64 = post.configs.iter().map(|c| c.seconds).sum();
    let seconds = solve_seconds + batch_seconds;
    sqlx::query("UPDATE levels SET stats = ?3, done = done + ?4, residual_max = ?5, solve_seconds = ?6 WHERE job_id = ?1 AND level = ?2")
        .bind(job_id)
        .bind(level)
        .bind(stats_text(&merged)?)
        .bind(batch.count)
        .bind(residual_max)
        .bind(seconds)
        .execute(&mut *conn)
        .await?;
    sqlx::query("UPDATE batches SET status = 'done', host = ?2, finished_at = ?3, deadline = NULL WHERE id = ?1")
        .bind(batch_id)
        .bind(&post.host)
        .bind(now)
        .execute(&mut *conn)
        .await?;
    let by: Option<(String, Option<String>)> = sqlx::query_as("UPDATE batch_attempts SET outcome = 'merged', ended_at = ?2, host = ?3, configs = ?4, solve_seconds = ?5 WHERE batch_id = ?1 AND outcome IS NULL RETURNING worker, build")
        .bind(batch_id)
        .bind(now)
        .bind(&post.host)
        .bind(post.configs.len() as i64)
        .bind(batch_seconds)
        .fetch_optional(&mut *conn)
        .await?;
    by.map(|(worker, build)| {
        Ok(MergedBy {
            worker,
            build: parse_build(batch_id, build.as_deref())?,
            configurations: post.configs.len() as u64,
            solve_seconds: batch_seconds,
        })
    })
    .transpose()
}

fn stats_text(p: &Partial) -> StoreResult<String> {
    serde_json::to_string(p)
        .map_err(|e| StoreError::Corrupt(format!("statistics not serializable: {e}")))
}

/// Every batch of the plan is merged: the job layer decides ([`crate::job::result::decide`])
/// and the decision is applied here, in the merging transaction, so it sees exactly the
/// merged configurations whatever order the batches came in (the rounds are a function of
/// the seed) and is taken once. Returns the job's status.
async fn complete(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    job_id: i64,
    spec: &JobSpec,
    now: i64,
) -> StoreResult<JobStatus> {
    let (merged, _) = merged(tx, job_id, spec, true).await?;
    match crate::job::result::decide(spec, &merged) {
        Decision::Continue(Round::Grow { base, series }) => {
            grow(tx, job_id, spec, base, series).await?;
            Ok(JobStatus::Running)
        }
        Decision::Continue(Round::Escalate { order, series }) => {
            escalate(tx, job_id, spec, order, series).await?;
            Ok(JobStatus::Running)
        }
        Decision::Continue(Round::Stop(why)) => Err(StoreError::Corrupt(format!(
            "job {job_id}: a stop decided as a continuation ({why})"
        ))),
        Decision::Finish(finished) => {
            let result = finished_result(tx, job_id, spec, merged, *finished).await?;
            sqlx::query("UPDATE jobs SET status = 'succeeded', finished_at = ?2, result = ?3 WHERE id = ?1 AND status IN ('queued', 'running')")
                .bind(job_id)
                .bind(now)
                .bind(result_text(job_id, &result)?)
                .execute(&mut **tx)
                .await?;
            Ok(JobStatus::Succeeded)
        }
    }
}

/// Another round of a target job: the base level grows to `base` configurations and every
/// order-difference level to `series`, with their batches, in the stored levels and spec.
async fn grow(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
    base: u32,
    series: u32,
) -> StoreResult<()> {
    let mut grown = spec.clone();
    for (level, l) in grown.plan.iter_mut().enumerate() {
        let to = if l.reference_order.is_none() {
            base
        } else {
            series
        };
        if to <= l.configs {
            continue;
        }
        insert_batches(conn, job_id, level, l.configs..to, spec.batch_size).await?;
        l.configs = to;
    }
    store_spec(conn, job_id, &grown).await?;
    tracing::info!(job_id, base, series, "target not met: another round");
    Ok(())
}

/// Adds the order-`order` difference level on the first `series` configurations of a target
/// job's base level, with its batches, to the stored levels and spec.
async fn escalate(
    conn: &mut SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
    order: u32,
    series: u32,
) -> StoreResult<()> {
    let base = spec
        .plan
        .base_level()
        .map(|b| spec.plan[b])
        .ok_or_else(|| StoreError::Corrupt(format!("job {job_id}: no base level")))?;
    let level = LevelSpec {
        n: base.n,
        order,
        configs: series,
        two_body: base.two_body,
        reference_order: Some(base.order),
    };
    insert_level(conn, job_id, spec.plan.len(), &level, spec.batch_size).await?;
    let mut grown = spec.clone();
    grown.plan.push(level);
    store_spec(conn, job_id, &grown).await?;
    tracing::info!(
        job_id,
        order,
        series,
        "truncation error over the target: escalated the order series"
    );
    Ok(())
}

/// Stores level `index` of a job (its statistics empty) with the batches of all its
/// configurations. The level's spec is the job's stored plan (one copy of each fact).
async fn insert_level(
    conn: &mut SqliteConnection,
    job_id: i64,
    index: usize,
    level: &LevelSpec,
    batch_size: u32,
) -> StoreResult<()> {
    sqlx::query("INSERT INTO levels (job_id, level, stats) VALUES (?1, ?2, ?3)")
        .bind(job_id)
        .bind(index as i64)
        .bind(stats_text(&Partial::default())?)
        .execute(&mut *conn)
        .await?;
    insert_batches(conn, job_id, index, 0..level.configs, batch_size).await
}

/// Pending batches of at most `batch_size` configurations covering `configs` of level `index`.
async fn insert_batches(
    conn: &mut SqliteConnection,
    job_id: i64,
    index: usize,
    configs: std::ops::Range<u32>,
    batch_size: u32,
) -> StoreResult<()> {
    let mut first = configs.start;
    while first < configs.end {
        let count = batch_size.min(configs.end - first);
        sqlx::query("INSERT INTO batches (job_id, level, first_index, count, status) VALUES (?1, ?2, ?3, ?4, 'pending')")
            .bind(job_id)
            .bind(index as i64)
            .bind(first as i64)
            .bind(count as i64)
            .execute(&mut *conn)
            .await?;
        first += count;
    }
    Ok(())
}

/// Replaces a job's stored spec (a target job's plan as its rounds have grown it).
async fn store_spec(conn: &mut SqliteConnection, job_id: i64, spec: &JobSpec) -> StoreResult<()> {
    let text = serde_json::to_string(spec)
        .map_err(|e| StoreError::Corrupt(format!("job {job_id}: spec not serializable: {e}")))?;
    sqlx::query("UPDATE jobs SET spec = ?2 WHERE id = ?1")
        .bind(job_id)
        .bind(text)
        .execute(&mut *conn)
        .await?;
    Ok(())
}
