//! The SQLite job store. Every state change is one statement (`UPDATE ... RETURNING`) or one
//! `BEGIN IMMEDIATE` transaction, so two requests can never both win a batch, and a server
//! killed at any instant leaves a consistent store (WAL, synchronous = NORMAL: committed
//! transactions survive a process crash).
//!
//! Batch statuses: `pending -> leased -> done`, back to `pending` on release, failure or expiry
//! (each failure or expiry counted; the third marks the batch `failed` and fails its job), and
//! `canceled` with their job. Times are Unix milliseconds, passed in so that tests control them.

use std::path::Path;
use std::time::Duration;

use csm_physics::extrapolation::CoStats;
use csm_physics::hq_estimate::{ConfigShells, ConfigValues};
use csm_physics::precision::Observables;
use csm_shared::service::{
    BatchView, ConfigObservables, JobList, JobResult, JobSpec, JobStatus, JobView, LevelConfigs,
    LevelProgress, LevelResult, LevelSpec, Partial, Progress, ResultAck, ResultPost, Summary,
};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
use subtle::ConstantTimeEq;

use crate::error::ApiError;
use crate::result::build_result;
use crate::time::rfc3339;

/// `jobs` columns: spec, status, error, created_at, started_at, finished_at, result.
type JobRow = (
    String,
    String,
    Option<String>,
    i64,
    Option<i64>,
    Option<i64>,
    Option<String>,
);
/// `done, stats, residual_max, solve_seconds` of a level (its spec is the job's stored plan).
type LevelRow = (i64, String, Option<f64>, f64);
/// `batches` columns: id, level, first_index, count, status, attempts, failures, host,
/// last_error.
type BatchRow = (
    i64,
    i64,
    i64,
    i64,
    String,
    i64,
    i64,
    Option<String>,
    Option<String>,
);
/// `config_results` columns: idx, dt, dr, k, eta, nu, residual, condition_estimate, seconds.
type ConfigRow = (
    i64,
    f64,
    f64,
    f64,
    Option<f64>,
    Option<f64>,
    f64,
    f64,
    f64,
    Option<String>,
);

/// A batch that fails or expires this many times fails its job.
pub const MAX_FAILURES: i64 = 3;

#[derive(Clone)]
pub struct Store {
    pool: SqlitePool,
}

/// A batch just leased, with what the worker needs.
#[derive(Debug, Clone)]
pub struct Leased {
    pub batch_id: i64,
    pub job_id: i64,
    pub spec: JobSpec,
    pub level: usize,
    pub first_index: u64,
    pub count: u32,
    pub attempt: u32,
    pub token: String,
    pub deadline_ms: i64,
}

/// What the upkeep did.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Upkeep {
    pub requeued: u64,
    pub failed: u64,
}

fn parse_spec(s: &str) -> Result<JobSpec, ApiError> {
    serde_json::from_str(s).map_err(|e| ApiError::Corrupt(format!("job spec: {e}")))
}

fn parse_stats(s: &str) -> Result<Partial, ApiError> {
    serde_json::from_str(s).map_err(|e| ApiError::Corrupt(format!("level statistics: {e}")))
}

fn status_of(s: &str) -> Result<JobStatus, ApiError> {
    JobStatus::parse(s).ok_or_else(|| ApiError::Corrupt(format!("job status {s:?}")))
}

/// Creates `path` empty with mode 0600 if it does not exist (an existing file is left as is).
fn create_private(path: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
    {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(e),
    }
}

fn set_private(path: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
}

fn tokens_equal(a: &str, b: &str) -> bool {
    bool::from(a.as_bytes().ct_eq(b.as_bytes()))
}

fn new_token() -> String {
    format!("{:032x}", rand::random::<u128>())
}

impl Store {
    /// Opens (creating if need be) the store at `path` and applies the migrations. A new file
    /// is created owner-only (0600): it holds every job and result; SQLite gives its WAL and
    /// shared-memory files the same permissions.
    pub async fn open(path: &Path) -> Result<Store, crate::ServeError> {
        create_private(path)?;
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(options)
            .await?;
        sqlx::migrate!("../migrations").run(&pool).await?;
        Ok(Store { pool })
    }

    /// The durability settings in force on a connection of the pool: `(journal_mode,
    /// synchronous)`, `("wal", 1)` (1 = NORMAL) by construction. For tests and diagnostics.
    pub async fn settings(&self) -> Result<(String, i64), ApiError> {
        let mut conn = self.pool.acquire().await?;
        let (journal,): (String,) = sqlx::query_as("PRAGMA journal_mode")
            .fetch_one(&mut *conn)
            .await?;
        let (synchronous,): (i64,) = sqlx::query_as("PRAGMA synchronous")
            .fetch_one(&mut *conn)
            .await?;
        Ok((journal, synchronous))
    }

    /// A consistent online copy of the whole store at `dest` (`VACUUM INTO`: a transactionally
    /// consistent snapshot while the server keeps running), owner-only. `dest` must not exist;
    /// `csm serve --db DEST` starts from the copy.
    pub async fn backup(&self, dest: &Path) -> Result<(), crate::ServeError> {
        if dest.exists() {
            return Err(crate::ServeError::Backup(format!(
                "{} already exists; choose a new backup path",
                dest.display()
            )));
        }
        let dest_str = dest.to_str().ok_or_else(|| {
            crate::ServeError::Backup(format!("the path {} is not valid UTF-8", dest.display()))
        })?;
        sqlx::query("VACUUM INTO ?1")
            .bind(dest_str)
            .execute(&self.pool)
            .await?;
        set_private(dest)?;
        Ok(())
    }

    /// Stores a new job, or returns the live (or succeeded) job with the same spec:
    /// `(id, status, created)`. The batch size is not part of a job's identity: it changes how
    /// the work is cut, not the numbers (configuration k is a function of the seed and k).
    pub async fn submit(
        &self,
        spec: &JobSpec,
        now: i64,
    ) -> Result<(i64, JobStatus, bool), ApiError> {
        let json = |s: &JobSpec| {
            serde_json::to_string(s).map_err(|e| ApiError::invalid("spec", e.to_string()))
        };
        let stored = json(spec)?;
        let key = json(&JobSpec {
            batch_size: 0,
            ..spec.clone()
        })?;
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let existing: Option<(i64, String)> =
            sqlx::query_as("SELECT id, status FROM jobs WHERE dedup_key = ?1 AND status NOT IN ('failed', 'canceled')").bind(&key).fetch_optional(&mut *tx).await?;
        if let Some((id, status)) = existing {
            return Ok((id, status_of(&status)?, false));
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

    /// Leases the oldest pending batch of a live job to `worker`, in one statement.
    pub async fn lease(
        &self,
        worker: &str,
        now: i64,
        lease_ms: i64,
    ) -> Result<Option<Leased>, ApiError> {
        let token = new_token();
        let deadline = now + lease_ms;
        let row: Option<(i64, i64, i64, i64, i64, i64)> = sqlx::query_as(
            "UPDATE batches SET status = 'leased', token = ?1, deadline = ?2, worker = ?3, leased_at = ?4, attempts = attempts + 1, phase = NULL
             WHERE id = (SELECT b.id FROM batches b JOIN jobs j ON j.id = b.job_id
                         WHERE b.status = 'pending' AND j.status IN ('queued', 'running')
                         ORDER BY b.job_id, b.id LIMIT 1)
             RETURNING id, job_id, level, first_index, count, attempts",
        )
        .bind(&token)
        .bind(deadline)
        .bind(worker)
        .bind(now)
        .fetch_optional(&self.pool)
        .await?;
        let Some((batch_id, job_id, level, first_index, count, attempts)) = row else {
            return Ok(None);
        };
        sqlx::query("UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, ?2) WHERE id = ?1 AND status = 'queued'")
            .bind(job_id)
            .bind(now)
            .execute(&self.pool)
            .await?;
        let (spec,): (String,) = sqlx::query_as("SELECT spec FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_one(&self.pool)
            .await?;
        Ok(Some(Leased {
            batch_id,
            job_id,
            spec: parse_spec(&spec)?,
            level: level as usize,
            first_index: first_index as u64,
            count: count as u32,
            attempt: attempts as u32,
            token,
            deadline_ms: deadline,
        }))
    }

    /// Why a token is not current for `batch_id`: 404 for an unknown batch, else 409.
    async fn not_current(&self, batch_id: i64) -> ApiError {
        let row: Result<Option<(String,)>, _> =
            sqlx::query_as("SELECT status FROM batches WHERE id = ?1")
                .bind(batch_id)
                .fetch_optional(&self.pool)
                .await;
        match row {
            Err(e) => e.into(),
            Ok(None) => ApiError::NotFound(format!("no batch {batch_id}")),
            Ok(Some((status,))) => match status.as_str() {
                "canceled" => ApiError::conflict(
                    "job_canceled",
                    format!("batch {batch_id} belongs to a canceled job"),
                ),
                "failed" => ApiError::conflict(
                    "batch_failed",
                    format!("batch {batch_id} has failed {MAX_FAILURES} times and is closed"),
                ),
                "done" => ApiError::conflict(
                    "stale_lease",
                    format!("batch {batch_id} is already done under another lease"),
                ),
                _ => ApiError::conflict(
                    "stale_lease",
                    format!(
                        "this lease of batch {batch_id} is no longer current (expired and re-queued, or released)"
                    ),
                ),
            },
        }
    }

    /// Extends a current lease to `now + lease_ms`, recording the worker's phase if it names one.
    pub async fn heartbeat(
        &self,
        batch_id: i64,
        token: &str,
        now: i64,
        lease_ms: i64,
        phase: Option<&str>,
    ) -> Result<i64, ApiError> {
        let row: Option<(i64,)> =
            sqlx::query_as("UPDATE batches SET deadline = ?3, phase = COALESCE(?4, phase) WHERE id = ?1 AND token = ?2 AND status = 'leased' RETURNING deadline")
                .bind(batch_id)
                .bind(token)
                .bind(now + lease_ms)
                .bind(phase)
            .fetch_optional(&self.pool)
            .await?;
        match row {
            Some((d,)) => Ok(d),
            None => Err(self.not_current(batch_id).await),
        }
    }

    /// Gives a leased batch back without counting a failure (a worker shutting down).
    pub async fn release(&self, batch_id: i64, token: &str) -> Result<(), ApiError> {
        let row: Option<(i64,)> =
            sqlx::query_as("UPDATE batches SET status = 'pending', token = NULL, deadline = NULL WHERE id = ?1 AND token = ?2 AND status = 'leased' RETURNING id")
                .bind(batch_id)
                .bind(token)
                .fetch_optional(&self.pool)
                .await?;
        match row {
            Some(_) => Ok(()),
            None => Err(self.not_current(batch_id).await),
        }
    }

    /// Records a failure of a leased batch: re-queued, or failed with its job at the third
    /// (then `true`).
    pub async fn fail(
        &self,
        batch_id: i64,
        token: &str,
        error: &str,
        now: i64,
    ) -> Result<bool, ApiError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row: Option<(i64, String)> = sqlx::query_as(
            "UPDATE batches SET failures = failures + 1, last_error = ?3, token = NULL, deadline = NULL,
                    status = CASE WHEN failures + 1 >= ?4 THEN 'failed' ELSE 'pending' END
             WHERE id = ?1 AND token = ?2 AND status = 'leased' RETURNING job_id, status",
        )
        .bind(batch_id)
        .bind(token)
        .bind(error)
        .bind(MAX_FAILURES)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((job_id, status)) = row else {
            drop(tx);
            return Err(self.not_current(batch_id).await);
        };
        let for_good = status == "failed";
        if for_good {
            fail_job(
                &mut tx,
                job_id,
                &format!("batch {batch_id} failed {MAX_FAILURES} times; last error: {error}"),
                now,
            )
            .await?;
        }
        tx.commit().await?;
        Ok(for_good)
    }

    /// Re-queues every lease past its deadline (counting an expiry as a failure).
    pub async fn requeue_expired(&self, now: i64) -> Result<Upkeep, ApiError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let rows: Vec<(i64, i64, String)> = sqlx::query_as(
            "UPDATE batches SET failures = failures + 1, last_error = 'lease expired (worker ' || COALESCE(worker, '?') || ' stopped heartbeating)',
                    token = NULL, deadline = NULL,
                    status = CASE WHEN failures + 1 >= ?2 THEN 'failed' ELSE 'pending' END
             WHERE status = 'leased' AND deadline < ?1 RETURNING id, job_id, status",
        )
        .bind(now)
        .bind(MAX_FAILURES)
        .fetch_all(&mut *tx)
        .await?;
        let mut up = Upkeep::default();
        for (batch_id, job_id, status) in rows {
            if status == "failed" {
                up.failed += 1;
                fail_job(&mut tx, job_id, &format!("batch {batch_id} expired or failed {MAX_FAILURES} times; last: lease expired"), now).await?;
            } else {
                up.requeued += 1;
            }
        }
        tx.commit().await?;
        Ok(up)
    }

    /// Re-queues every leased batch at once (a local run that owns its store).
    pub async fn requeue_all_leased(&self) -> Result<u64, ApiError> {
        let r = sqlx::query("UPDATE batches SET status = 'pending', token = NULL, deadline = NULL WHERE status = 'leased'").execute(&self.pool).await?;
        Ok(r.rows_affected())
    }

    /// Accepts the result of a batch once, under its current token; a repeat of the accepted
    /// post is acknowledged as a duplicate and merged no second time.
    pub async fn post_result(
        &self,
        batch_id: i64,
        post: &ResultPost,
        now: i64,
    ) -> Result<ResultAck, ApiError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row: Option<(String, Option<String>, i64, i64, i64, i64)> = sqlx::query_as(
            "SELECT status, token, job_id, level, first_index, count FROM batches WHERE id = ?1",
        )
        .bind(batch_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((status, token, job_id, level, first_index, count)) = row else {
            return Err(ApiError::NotFound(format!("no batch {batch_id}")));
        };
        let current = token
            .as_deref()
            .is_some_and(|t| tokens_equal(t, &post.token));
        if status == "done" && current {
            let (js,): (String,) = sqlx::query_as("SELECT status FROM jobs WHERE id = ?1")
                .bind(job_id)
                .fetch_one(&mut *tx)
                .await?;
            return Ok(ResultAck {
                accepted: false,
                duplicate: true,
                job_status: status_of(&js)?,
            });
        }
        if status != "leased" || !current {
            drop(tx);
            return Err(self.not_current(batch_id).await);
        }
        let (stats, residual_max, solve_seconds): (String, Option<f64>, f64) =
            sqlx::query_as("SELECT stats, residual_max, solve_seconds FROM levels WHERE job_id = ?1 AND level = ?2").bind(job_id).bind(level).fetch_one(&mut *tx).await?;
        let (spec,): (String,) = sqlx::query_as("SELECT spec FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_one(&mut *tx)
            .await?;
        let job_spec = parse_spec(&spec)?;
        let Some(level_spec) = job_spec.plan.get(level as usize).copied() else {
            return Err(ApiError::Corrupt(format!(
                "job {job_id} has no level {level} in its plan"
            )));
        };
        let partial = check_post(
            post,
            first_index as u64,
            count as usize,
            level_spec.has_stresslets(),
            job_spec.hq_qmax.is_some(),
        )?;
        for c in &post.configs {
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
            .bind(
                c.hq
                    .as_ref()
                    .map(serde_json::to_string)
                    .transpose()
                    .map_err(|e| ApiError::invalid("configs", e.to_string()))?,
            )
            .execute(&mut *tx)
            .await?;
        }
        let merged = parse_stats(&stats)?.merge(&partial);
        let batch_residual = post.configs.iter().map(|c| c.residual).fold(0.0, f64::max);
        let residual_max = Some(residual_max.map_or(batch_residual, |r| r.max(batch_residual)));
        let seconds = solve_seconds + post.configs.iter().map(|c| c.seconds).sum::<f64>();
        sqlx::query("UPDATE levels SET stats = ?3, done = done + ?4, residual_max = ?5, solve_seconds = ?6 WHERE job_id = ?1 AND level = ?2")
            .bind(job_id)
            .bind(level)
            .bind(serde_json::to_string(&merged).map_err(|e| ApiError::invalid("configs", e.to_string()))?)
            .bind(count)
            .bind(residual_max)
            .bind(seconds)
            .execute(&mut *tx)
            .await?;
        sqlx::query("UPDATE batches SET status = 'done', host = ?2, finished_at = ?3, deadline = NULL WHERE id = ?1")
            .bind(batch_id)
            .bind(&post.host)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let (left,): (i64,) =
            sqlx::query_as("SELECT COUNT(*) FROM batches WHERE job_id = ?1 AND status != 'done'")
                .bind(job_id)
                .fetch_one(&mut *tx)
                .await?;
        let grown = if left == 0 && job_spec.is_target_job() {
            next_round(&mut tx, job_id, &job_spec).await?
        } else {
            false
        };
        let job_status = if left == 0 && !grown {
            sqlx::query("UPDATE jobs SET status = 'succeeded', finished_at = ?2 WHERE id = ?1 AND status IN ('queued', 'running')")
                .bind(job_id)
                .bind(now)
                .execute(&mut *tx)
                .await?;
            JobStatus::Succeeded
        } else {
            JobStatus::Running
        };
        tx.commit().await?;
        Ok(ResultAck {
            accepted: true,
            duplicate: false,
            job_status,
        })
    }

    /// Cancels a queued or running job and its open batches.
    pub async fn cancel(&self, job_id: i64, now: i64) -> Result<(), ApiError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row: Option<(i64,)> = sqlx::query_as("UPDATE jobs SET status = 'canceled', finished_at = ?2 WHERE id = ?1 AND status IN ('queued', 'running') RETURNING id")
            .bind(job_id)
            .bind(now)
            .fetch_optional(&mut *tx)
            .await?;
        if row.is_none() {
            let st: Option<(String,)> = sqlx::query_as("SELECT status FROM jobs WHERE id = ?1")
                .bind(job_id)
                .fetch_optional(&mut *tx)
                .await?;
            return Err(match st {
                None => ApiError::NotFound(format!("no job {job_id}")),
                Some((s,)) => {
                    ApiError::conflict("job_finished", format!("job {job_id} is already {s}"))
                }
            });
        }
        sqlx::query("UPDATE batches SET status = 'canceled', token = NULL WHERE job_id = ?1 AND status IN ('pending', 'leased')").bind(job_id).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(())
    }

    /// The full view of one job (status, progress, per-level results, provenance).
    pub async fn job(&self, job_id: i64) -> Result<Option<JobView>, ApiError> {
        let mut tx = self.pool.begin().await?;
        let row: Option<JobRow> =
            sqlx::query_as("SELECT spec, status, error, created_at, started_at, finished_at, result FROM jobs WHERE id = ?1").bind(job_id).fetch_optional(&mut *tx).await?;
        let Some((spec, status, error, created, started, finished, stored)) = row else {
            return Ok(None);
        };
        let spec = parse_spec(&spec)?;
        let status = status_of(&status)?;
        let levels: Vec<LevelRow> =
            sqlx::query_as("SELECT done, stats, residual_max, solve_seconds FROM levels WHERE job_id = ?1 ORDER BY level")
                .bind(job_id)
                .fetch_all(&mut *tx)
                .await?;
        let hosts: Vec<(String,)> =
            sqlx::query_as("SELECT DISTINCT host FROM batches WHERE job_id = ?1 AND host IS NOT NULL ORDER BY host").bind(job_id).fetch_all(&mut *tx).await?;
        let (preparing,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM batches WHERE job_id = ?1 AND status = 'leased' AND phase = 'preparing'")
            .bind(job_id)
            .fetch_one(&mut *tx)
            .await?;
        tx.commit().await?;
        let mut progress = Progress {
            done: 0,
            total: 0,
            levels: Vec::new(),
            preparing: preparing as u64,
        };
        if levels.len() != spec.plan.len() {
            return Err(ApiError::Corrupt(format!(
                "job {job_id} has {} level rows for a plan of {} levels",
                levels.len(),
                spec.plan.len()
            )));
        }
        let mut results = Vec::new();
        let mut partials = Vec::new();
        for (level, (done, stats, residual_max, solve_seconds)) in spec.plan.iter().zip(levels) {
            let stats = parse_stats(&stats)?;
            progress.done += done as u64;
            progress.total += level.configs as u64;
            progress.levels.push(LevelProgress {
                level: *level,
                done: done as u64,
            });
            let some = |w: &csm_shared::service::Welford| (w.count > 0).then(|| Summary::of(w));
            results.push(LevelResult {
                level: *level,
                configs: done as u64,
                dt: some(&stats.dt),
                dr: some(&stats.dr),
                k: some(&stats.k),
                eta: stats.eta.as_ref().and_then(some),
                residual_max,
                solve_seconds,
            });
            partials.push(stats);
        }
        let result: JobResult = match stored {
            Some(text) => serde_json::from_str(&text)
                .map_err(|e| ApiError::Corrupt(format!("job {job_id}: stored result: {e}")))?,
            None => {
                let complete = status == JobStatus::Succeeded;
                let covariance = if complete {
                    self.series_covariance(job_id, &spec).await?
                } else {
                    Vec::new()
                };
                let hq_configs = if complete && spec.hq_qmax.is_some() {
                    self.hq_configs(job_id, &spec).await?
                } else {
                    None
                };
                let result = build_result(
                    &spec,
                    complete,
                    results,
                    &partials,
                    &covariance,
                    hq_configs.as_ref(),
                    hosts.into_iter().map(|h| h.0).collect(),
                );
                if status.is_terminal() {
                    // Final: nothing merges into a finished job, so its result never changes.
                    let text = serde_json::to_string(&result).map_err(|e| {
                        ApiError::Corrupt(format!("job {job_id}: result not serializable: {e}"))
                    })?;
                    sqlx::query("UPDATE jobs SET result = ?2 WHERE id = ?1 AND result IS NULL")
                        .bind(job_id)
                        .bind(text)
                        .execute(&self.pool)
                        .await?;
                }
                result
            }
        };
        Ok(Some(JobView {
            id: job_id,
            status,
            spec,
            created_at: rfc3339(created),
            started_at: started.map(rfc3339),
            finished_at: finished.map(rfc3339),
            progress,
            result,
            error,
            si: None,
        }))
    }

    /// One page of jobs, newest first, optionally only those in `statuses`.
    pub async fn jobs(
        &self,
        statuses: &[JobStatus],
        limit: u32,
        from: Option<i64>,
    ) -> Result<JobList, ApiError> {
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
    pub async fn batches(&self, job_id: i64) -> Result<Option<Vec<BatchView>>, ApiError> {
        let exists: Option<(i64,)> = sqlx::query_as("SELECT id FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_optional(&self.pool)
            .await?;
        if exists.is_none() {
            return Ok(None);
        }
        let rows: Vec<BatchRow> = sqlx::query_as(
            "SELECT id, level, first_index, count, status, attempts, failures, COALESCE(host, worker), last_error FROM batches WHERE job_id = ?1 ORDER BY id",
        )
        .bind(job_id)
        .fetch_all(&self.pool)
        .await?;
        Ok(Some(
            rows.into_iter()
                .map(
                    |(id, level, first, count, status, attempts, failures, worker, last_error)| {
                        BatchView {
                            id,
                            level: level as u32,
                            first_index: first as u64,
                            count: count as u32,
                            status,
                            attempts: attempts as u32,
                            failures: failures as u32,
                            worker,
                            last_error,
                        }
                    },
                )
                .collect(),
        ))
    }

    /// The per-configuration observables of a level, by index (for checks and exports).
    pub async fn config_results(
        &self,
        job_id: i64,
        level: usize,
    ) -> Result<Vec<ConfigObservables>, ApiError> {
        let rows: Vec<ConfigRow> = sqlx::query_as(
            "SELECT idx, dt, dr, k, eta, nu, residual, condition_estimate, seconds, hq FROM config_results WHERE job_id = ?1 AND level = ?2 ORDER BY idx",
        )
        .bind(job_id)
        .bind(level as i64)
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(config_observables).collect()
    }

    /// The per-configuration `H(q)` of the result's base level and of its last
    /// order-difference level (empty without one), from the stored configurations; `None`
    /// when a configuration has none or the shells differ.
    pub async fn hq_configs(
        &self,
        job_id: i64,
        spec: &JobSpec,
    ) -> Result<Option<ConfigValues>, ApiError> {
        let Some(b) = crate::result::base_level(&spec.plan) else {
            return Ok(None);
        };
        let last = crate::result::series_of(&spec.plan, b).last().copied();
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
        let Some(base) = shells(self.config_results(job_id, b).await?) else {
            return Ok(None);
        };
        let last_difference = match last {
            Some(d) => match shells(self.config_results(job_id, d).await?) {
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
    ) -> Result<Option<Vec<ConfigObservables>>, ApiError> {
        let Some(this) = spec.plan.get(level) else {
            return Ok(None);
        };
        let Some(base) = spec.plan.iter().position(|l| l.is_base_of(this)) else {
            return Ok(None);
        };
        let rows: Vec<ConfigRow> = sqlx::query_as(
            "SELECT idx, dt, dr, k, eta, nu, residual, condition_estimate, seconds, hq FROM config_results WHERE job_id = ?1 AND level = ?2 AND idx >= ?3 AND idx < ?4 ORDER BY idx",
        )
        .bind(job_id)
        .bind(base as i64)
        .bind(first_index as i64)
        .bind((first_index + count as u64) as i64)
        .fetch_all(&self.pool)
        .await?;
        if rows.len() != count as usize {
            return Ok(None);
        }
        Ok(Some(
            rows.into_iter()
                .map(config_observables)
                .collect::<Result<_, _>>()?,
        ))
    }

    /// Per level of the plan, for an order-difference level with its base in the plan: the
    /// co-moments of `(X(base order), X(order) - X(base order))` over the configurations both
    /// levels have merged (the precision scheme's covariance of the two means); `None` for
    /// the other levels.
    async fn series_covariance(
        &self,
        job_id: i64,
        spec: &JobSpec,
    ) -> Result<Vec<Option<Observables<CoStats>>>, ApiError> {
        let mut conn = self.pool.acquire().await?;
        series_covariance(&mut conn, job_id, spec).await
    }

    /// The stored values of level `level`'s merged configurations, in index order (`None`
    /// when there is no such job; an error naming the range when the level is not in its plan).
    pub async fn level_configs(
        &self,
        job_id: i64,
        level: u32,
    ) -> Result<Option<LevelConfigs>, ApiError> {
        let spec: Option<(String,)> = sqlx::query_as("SELECT spec FROM jobs WHERE id = ?1")
            .bind(job_id)
            .fetch_optional(&self.pool)
            .await?;
        let Some((spec,)) = spec else {
            return Ok(None);
        };
        let spec = parse_spec(&spec)?;
        let Some(level_spec) = spec.plan.get(level as usize).copied() else {
            return Err(ApiError::invalid(
                "level",
                format!(
                    "job {job_id} has levels 0 to {}, not {level}",
                    spec.plan.len() - 1
                ),
            ));
        };
        Ok(Some(LevelConfigs {
            level,
            spec: level_spec,
            configs: self.config_results(job_id, level as usize).await?,
        }))
    }

    /// Counts for `/metrics`: jobs by status, batches by status, configurations finished since
    /// `since` (ms).
    pub async fn counts(
        &self,
        since: i64,
    ) -> Result<(Vec<(String, i64)>, Vec<(String, i64)>, i64), ApiError> {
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
        Ok((jobs, batches, recent))
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// Once every batch of a target job is merged: judges its estimate against the target
/// ([`crate::plan::next_round`]) and, when another round is due, grows the plan in the stored
/// spec and the levels, and adds the round's batches. Returns whether it did. Runs inside the
/// transaction that merged the last batch, so the decision sees exactly the merged
/// configurations, whatever order the batches came in: the rounds are a function of the seed.
async fn next_round(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    job_id: i64,
    spec: &JobSpec,
) -> Result<bool, ApiError> {
    let rows: Vec<(String, f64)> =
        sqlx::query_as("SELECT stats, solve_seconds FROM levels WHERE job_id = ?1 ORDER BY level")
            .bind(job_id)
            .fetch_all(&mut **tx)
            .await?;
    let levels: Vec<(Partial, f64)> = rows
        .into_iter()
        .map(|(stats, seconds)| parse_stats(&stats).map(|p| (p, seconds)))
        .collect::<Result<_, _>>()?;
    let covariance = series_covariance(tx, job_id, spec).await?;
    let coefficients = match crate::result::coefficients_of(spec, &levels, &covariance) {
        Ok(c) => c,
        // No estimate to judge: the job ends, and its result says why.
        Err(_) => return Ok(false),
    };
    let (base, series) = match crate::plan::next_round(spec, &coefficients, &levels) {
        crate::plan::Round::Stop(_) => return Ok(false),
        crate::plan::Round::Grow { base, series } => (base, series),
        crate::plan::Round::Escalate { order, series } => {
            escalate(tx, job_id, spec, order, series).await?;
            return Ok(true);
        }
    };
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
        insert_batches(tx, job_id, level, l.configs..to, spec.batch_size).await?;
        sqlx::query("UPDATE levels SET configs = ?3 WHERE job_id = ?1 AND level = ?2")
            .bind(job_id)
            .bind(level as i64)
            .bind(to as i64)
            .execute(&mut **tx)
            .await?;
        l.configs = to;
    }
    store_spec(tx, job_id, &grown).await?;
    tracing::info!(job_id, base, series, "target not met: another round");
    Ok(true)
}

/// Adds the order-`order` difference level on the first `series` configurations of a target
/// job's base level, with its batches, to the stored levels and spec.
async fn escalate(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    job_id: i64,
    spec: &JobSpec,
    order: u32,
    series: u32,
) -> Result<(), ApiError> {
    let base = crate::result::base_level(&spec.plan)
        .map(|b| spec.plan[b])
        .ok_or_else(|| ApiError::Corrupt(format!("job {job_id}: no base level")))?;
    let level = LevelSpec {
        n: base.n,
        order,
        configs: series,
        two_body: base.two_body,
        reference_order: Some(base.order),
    };
    insert_level(tx, job_id, spec.plan.len(), &level, spec.batch_size).await?;
    let mut grown = spec.clone();
    grown.plan.push(level);
    store_spec(tx, job_id, &grown).await?;
    tracing::info!(
        job_id,
        order,
        series,
        "truncation error over the target: escalated the order series"
    );
    Ok(())
}

/// Stores level `index` of a job (its statistics empty) with the batches of all its
/// configurations.
async fn insert_level(
    conn: &mut sqlx::SqliteConnection,
    job_id: i64,
    index: usize,
    level: &LevelSpec,
    batch_size: u32,
) -> Result<(), ApiError> {
    let empty = serde_json::to_string(&Partial::default()).expect("serializable");
    sqlx::query("INSERT INTO levels (job_id, level, n, ord, two_body, configs, stats) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)")
        .bind(job_id)
        .bind(index as i64)
        .bind(level.n as i64)
        .bind(level.order as i64)
        .bind(level.two_body)
        .bind(level.configs as i64)
        .bind(&empty)
        .execute(&mut *conn)
        .await?;
    insert_batches(conn, job_id, index, 0..level.configs, batch_size).await
}

/// Pending batches of at most `batch_size` configurations covering `configs` of level `index`.
async fn insert_batches(
    conn: &mut sqlx::SqliteConnection,
    job_id: i64,
    index: usize,
    configs: std::ops::Range<u32>,
    batch_size: u32,
) -> Result<(), ApiError> {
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
async fn store_spec(
    conn: &mut sqlx::SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
) -> Result<(), ApiError> {
    let text = serde_json::to_string(spec)
        .map_err(|e| ApiError::Corrupt(format!("job {job_id}: spec not serializable: {e}")))?;
    sqlx::query("UPDATE jobs SET spec = ?2 WHERE id = ?1")
        .bind(job_id)
        .bind(text)
        .execute(&mut *conn)
        .await?;
    Ok(())
}

/// See [`Store::series_covariance`].
async fn series_covariance(
    conn: &mut sqlx::SqliteConnection,
    job_id: i64,
    spec: &JobSpec,
) -> Result<Vec<Option<Observables<CoStats>>>, ApiError> {
    let mut out = Vec::with_capacity(spec.plan.len());
    for (this, level) in spec.plan.iter().enumerate() {
        let Some(base) = spec.plan.iter().position(|b| b.is_base_of(level)) else {
            out.push(None);
            continue;
        };
        type Pair = (f64, f64, f64, Option<f64>, f64, f64, f64, Option<f64>);
        let rows: Vec<Pair> = sqlx::query_as(
            "SELECT b.dt, b.dr, b.k, b.eta, d.dt, d.dr, d.k, d.eta FROM config_results d JOIN config_results b ON b.job_id = d.job_id AND b.idx = d.idx AND b.level = ?2 WHERE d.job_id = ?1 AND d.level = ?3 ORDER BY d.idx",
        )
        .bind(job_id)
        .bind(base as i64)
        .bind(this as i64)
        .fetch_all(&mut *conn)
        .await?;
        let stresslets = rows.iter().all(|r| r.3.is_some() && r.7.is_some());
        let mut co = Observables::<CoStats>::empty(stresslets);
        for (bdt, bdr, bk, beta, ddt, ddr, dk, deta) in rows {
            let of = |dt, dr, k, eta| Observables { dt, dr, k, eta };
            co.push_pair(&of(bdt, bdr, bk, beta), &of(ddt, ddr, dk, deta));
        }
        out.push(Some(co));
    }
    Ok(out)
}

fn config_observables(row: ConfigRow) -> Result<ConfigObservables, ApiError> {
    let (i, dt, dr, k, eta, nu, residual, condition_estimate, seconds, hq) = row;
    let hq = hq
        .map(|text| serde_json::from_str(&text))
        .transpose()
        .map_err(|e| ApiError::Corrupt(format!("configuration {i}: stored H(q): {e}")))?;
    Ok(ConfigObservables {
        index: i as u64,
        dt,
        dr,
        k,
        eta,
        nu,
        residual,
        condition_estimate,
        seconds,
        hq,
    })
}

async fn fail_job(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    job_id: i64,
    error: &str,
    now: i64,
) -> Result<(), ApiError> {
    sqlx::query("UPDATE jobs SET status = 'failed', error = ?2, finished_at = ?3 WHERE id = ?1 AND status IN ('queued', 'running')")
        .bind(job_id)
        .bind(error)
        .bind(now)
        .execute(&mut **tx)
        .await?;
    sqlx::query("UPDATE batches SET status = 'canceled', token = NULL WHERE job_id = ?1 AND status IN ('pending', 'leased')").bind(job_id).execute(&mut **tx).await?;
    Ok(())
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300) || (a - b).abs() <= 1e-300
}

/// Checks a result post against its batch: every configuration once, in order, finite
/// values, `eta` present exactly when the order has stresslets, and partial sums that match
/// the values. Returns the partial sums recomputed here (the ones merged).
/// `stresslets`: whether eta and nu must be there
/// ([`csm_shared::service::LevelSpec::has_stresslets`]).
fn check_post(
    post: &ResultPost,
    first_index: u64,
    count: usize,
    stresslets: bool,
    hq: bool,
) -> Result<Partial, ApiError> {
    if post.configs.len() != count {
        return Err(ApiError::invalid(
            "configs",
            format!(
                "the batch has {count} configurations, the post {}",
                post.configs.len()
            ),
        ));
    }
    if post.host.is_empty() || post.host.len() > 256 {
        return Err(ApiError::invalid(
            "host",
            "host must be 1 to 256 characters",
        ));
    }
    for (i, c) in post.configs.iter().enumerate() {
        let field = |name: &str| format!("configs[{i}].{name}");
        if c.index != first_index + i as u64 {
            return Err(ApiError::invalid(
                field("index"),
                format!(
                    "expected configuration {}, got {}",
                    first_index + i as u64,
                    c.index
                ),
            ));
        }
        for (name, v) in [
            ("dt", c.dt),
            ("dr", c.dr),
            ("k", c.k),
            ("residual", c.residual),
            ("condition_estimate", c.condition_estimate),
            ("seconds", c.seconds),
        ] {
            if !v.is_finite() {
                return Err(ApiError::invalid(
                    field(name),
                    format!("{name} must be finite"),
                ));
            }
        }
        if c.seconds < 0.0 || c.residual < 0.0 {
            return Err(ApiError::invalid(
                field("seconds"),
                "seconds and residual must be non-negative",
            ));
        }
        if c.eta.is_some() != stresslets || c.nu.is_some() != stresslets {
            return Err(ApiError::invalid(
                field("eta"),
                if stresslets {
                    "eta and nu are required: every order of this level has stresslets"
                } else {
                    "eta and nu must be absent: an order of this level (order 1) has no stresslets"
                },
            ));
        }
        if c.eta.is_some_and(|v| !v.is_finite()) || c.nu.is_some_and(|v| !v.is_finite()) {
            return Err(ApiError::invalid(field("eta"), "eta and nu must be finite"));
        }
        match (&c.hq, hq) {
            (Some(v), true) => v
                .check()
                .map_err(|why| ApiError::invalid(field("hq"), why))?,
            (None, false) => {}
            (None, true) => {
                return Err(ApiError::invalid(
                    field("hq"),
                    "hq is required: the job asked for H(q)",
                ));
            }
            (Some(_), false) => {
                return Err(ApiError::invalid(
                    field("hq"),
                    "hq must be absent: the job did not ask for H(q)",
                ));
            }
        }
        if let (Some(v), Some(first)) = (&c.hq, post.configs[0].hq.as_ref())
            && v.n2 != first.n2
        {
            return Err(ApiError::invalid(
                field("hq"),
                "every configuration of a batch has the same H(q) shells",
            ));
        }
    }
    let mine = Partial::of(&post.configs);
    let theirs = &post.partial;
    let pairs = [
        ("dt", Some(mine.dt), Some(theirs.dt)),
        ("dr", Some(mine.dr), Some(theirs.dr)),
        ("k", Some(mine.k), Some(theirs.k)),
        ("eta", mine.eta, theirs.eta),
    ];
    for (name, a, b) in pairs {
        let ok = match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => {
                a.count == b.count
                    && close(a.mean, b.mean, 1e-12)
                    && (close(a.m2, b.m2, 1e-6) || (a.m2 - b.m2).abs() <= 1e-12 * a.mean * a.mean)
            }
            _ => false,
        };
        if !ok {
            return Err(ApiError::invalid(
                format!("partial.{name}"),
                format!("the partial sums of {name} do not match the configurations posted"),
            ));
        }
    }
    Ok(mine)
}
