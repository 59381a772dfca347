//! The lease state machine: a batch is leased under a fresh token, kept by heartbeats, given
//! back, failed, or expired; every change checks the token in the statement that makes it.

use csm_shared::service::{BuildInfo, ErrorCode, JobResult, JobSpec};
use subtle::ConstantTimeEq;

use super::reads::{fleet, result_text};
use super::rows::LeasedRow;
use super::{Store, StoreError, StoreResult, parse_spec};

/// A batch that fails or expires this many times fails its job.
pub const MAX_FAILURES: i64 = 3;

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

/// Who asks for a lease (checked by [`crate::job::fleet::check_lease_request`]).
#[derive(Debug, Clone, Copy)]
pub struct LeaseBy<'a> {
    pub worker: &'a str,
    pub host: Option<&'a str>,
    pub build: Option<&'a BuildInfo>,
}

/// How a lease ended (the `outcome` of its `batch_attempts` row).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeaseEnd {
    Merged,
    Released,
    Failed,
    Expired,
    Canceled,
}

impl LeaseEnd {
    fn as_str(self) -> &'static str {
        match self {
            LeaseEnd::Merged => "merged",
            LeaseEnd::Released => "released",
            LeaseEnd::Failed => "failed",
            LeaseEnd::Expired => "expired",
            LeaseEnd::Canceled => "canceled",
        }
    }
}

/// Closes the open lease record of a batch (at most one is open: the lease that holds it).
pub(super) async fn end_lease(
    conn: &mut sqlx::SqliteConnection,
    batch_id: i64,
    end: LeaseEnd,
    error: Option<&str>,
    now: i64,
) -> StoreResult<()> {
    sqlx::query("UPDATE batch_attempts SET outcome = ?2, error = ?3, ended_at = ?4 WHERE batch_id = ?1 AND outcome IS NULL")
        .bind(batch_id)
        .bind(end.as_str())
        .bind(error)
        .bind(now)
        .execute(&mut *conn)
        .await?;
    Ok(())
}

/// What the upkeep did.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Upkeep {
    pub requeued: u64,
    pub failed: u64,
}

pub(super) fn tokens_equal(a: &str, b: &str) -> bool {
    bool::from(a.as_bytes().ct_eq(b.as_bytes()))
}

fn new_token() -> String {
    format!("{:032x}", rand::random::<u128>())
}

impl Store {
    /// Leases the oldest pending batch of a live job to `by`, and records the lease.
    pub async fn lease(
        &self,
        by: &LeaseBy<'_>,
        now: i64,
        lease_ms: i64,
    ) -> StoreResult<Option<Leased>> {
        let token = new_token();
        let deadline = now + lease_ms;
        let build = by
            .build
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| StoreError::Corrupt(format!("build not serializable: {e}")))?;
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row: Option<LeasedRow> = sqlx::query_as(
            "UPDATE batches SET status = 'leased', token = ?1, deadline = ?2, worker = ?3, leased_at = ?4, attempts = attempts + 1, phase = NULL
             WHERE id = (SELECT b.id FROM batches b JOIN jobs j ON j.id = b.job_id
                         WHERE b.status = 'pending' AND j.status IN ('queued', 'running')
                         ORDER BY b.job_id, b.id LIMIT 1)
             RETURNING id, job_id, level, first_index, count, attempts",
        )
        .bind(&token)
        .bind(deadline)
        .bind(by.worker)
        .bind(now)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            return Ok(None);
        };
        sqlx::query("INSERT INTO batch_attempts (batch_id, attempt, job_id, worker, host, build, token, leased_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)")
            .bind(row.id)
            .bind(row.attempts)
            .bind(row.job_id)
            .bind(by.worker)
            .bind(by.host)
            .bind(build)
            .bind(&token)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query("UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, ?2) WHERE id = ?1 AND status = 'queued'")
            .bind(row.job_id)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let (spec,): (String,) = sqlx::query_as("SELECT spec FROM jobs WHERE id = ?1")
            .bind(row.job_id)
            .fetch_one(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Some(Leased {
            batch_id: row.id,
            job_id: row.job_id,
            spec: parse_spec(&spec)?,
            level: row.level as usize,
            first_index: row.first_index as u64,
            count: row.count as u32,
            attempt: row.attempts as u32,
            token,
            deadline_ms: deadline,
        }))
    }

    /// Counts a result post refused because its lease is no longer current, on that lease. A
    /// post refused after its job succeeded (a late worker) is counted in the job's stored
    /// result too: its provenance's record of the workers is rebuilt from the leases, so that
    /// it agrees with the batches' leases.
    pub(super) async fn count_stale_post(&self, batch_id: i64, token: &str) -> StoreResult<()> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let counted = sqlx::query("UPDATE batch_attempts SET stale_posts = stale_posts + 1 WHERE batch_id = ?1 AND token = ?2")
            .bind(batch_id)
            .bind(token)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        let stored: Option<(i64, Option<String>)> = if counted > 0 {
            sqlx::query_as(
                "SELECT jobs.id, jobs.result FROM jobs JOIN batches ON batches.job_id = jobs.id WHERE batches.id = ?1",
            )
            .bind(batch_id)
            .fetch_optional(&mut *tx)
            .await?
        } else {
            None
        };
        if let Some((job_id, Some(text))) = stored {
            let mut result: JobResult = serde_json::from_str(&text)
                .map_err(|e| StoreError::Corrupt(format!("job {job_id}: stored result: {e}")))?;
            result.provenance.workers = fleet(&mut tx, job_id).await?.workers;
            sqlx::query("UPDATE jobs SET result = ?2 WHERE id = ?1")
                .bind(job_id)
                .bind(result_text(job_id, &result)?)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Why a token is not current for `batch_id`: not found for an unknown batch, else a
    /// conflict naming the batch's state.
    pub(super) async fn not_current(&self, batch_id: i64) -> StoreError {
        let row: Result<Option<(String,)>, _> =
            sqlx::query_as("SELECT status FROM batches WHERE id = ?1")
                .bind(batch_id)
                .fetch_optional(&self.pool)
                .await;
        match row {
            Err(e) => e.into(),
            Ok(None) => StoreError::NotFound(format!("no batch {batch_id}")),
            Ok(Some((status,))) => match status.as_str() {
                "canceled" => StoreError::conflict(
                    ErrorCode::JobCanceled,
                    format!("batch {batch_id} belongs to a canceled job"),
                ),
                "failed" => StoreError::conflict(
                    ErrorCode::BatchFailed,
                    format!("batch {batch_id} has failed {MAX_FAILURES} times and is closed"),
                ),
                "done" => StoreError::conflict(
                    ErrorCode::StaleLease,
                    format!("batch {batch_id} is already done under another lease"),
                ),
                _ => StoreError::conflict(
                    ErrorCode::StaleLease,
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
    ) -> StoreResult<i64> {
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
    pub async fn release(&self, batch_id: i64, token: &str, now: i64) -> StoreResult<()> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row: Option<(i64,)> =
            sqlx::query_as("UPDATE batches SET status = 'pending', token = NULL, deadline = NULL WHERE id = ?1 AND token = ?2 AND status = 'leased' RETURNING id")
                .bind(batch_id)
                .bind(token)
                .fetch_optional(&mut *tx)
                .await?;
        if row.is_none() {
            drop(tx);
            return Err(self.not_current(batch_id).await);
        }
        end_lease(&mut tx, batch_id, LeaseEnd::Released, None, now).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Records a failure of a leased batch: re-queued, or failed with its job at the third
    /// (then `true`).
    pub async fn fail(
        &self,
        batch_id: i64,
        token: &str,
        error: &str,
        now: i64,
    ) -> StoreResult<bool> {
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
        end_lease(&mut tx, batch_id, LeaseEnd::Failed, Some(error), now).await?;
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
    pub async fn requeue_expired(&self, now: i64) -> StoreResult<Upkeep> {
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
            end_lease(&mut tx, batch_id, LeaseEnd::Expired, None, now).await?;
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
    pub async fn requeue_all_leased(&self, now: i64) -> StoreResult<u64> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        sqlx::query("UPDATE batch_attempts SET outcome = 'released', error = 'the server restarted and re-queued every lease', ended_at = ?1 WHERE outcome IS NULL")
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let r = sqlx::query("UPDATE batches SET status = 'pending', token = NULL, deadline = NULL WHERE status = 'leased'").execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(r.rows_affected())
    }

    /// Cancels a queued or running job and its open batches.
    pub async fn cancel(&self, job_id: i64, now: i64) -> StoreResult<()> {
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
                None => StoreError::NotFound(format!("no job {job_id}")),
                Some((s,)) => StoreError::conflict(
                    ErrorCode::JobFinished,
                    format!("job {job_id} is already {s}"),
                ),
            });
        }
        close_batches(&mut tx, job_id, now).await?;
        tx.commit().await?;
        Ok(())
    }
}

/// Marks a live job failed with `error` and closes its open batches.
async fn fail_job(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    job_id: i64,
    error: &str,
    now: i64,
) -> StoreResult<()> {
    sqlx::query("UPDATE jobs SET status = 'failed', error = ?2, finished_at = ?3 WHERE id = ?1 AND status IN ('queued', 'running')")
        .bind(job_id)
        .bind(error)
        .bind(now)
        .execute(&mut **tx)
        .await?;
    close_batches(tx, job_id, now).await
}

/// Cancels a job's pending and leased batches (its job failed or was canceled).
async fn close_batches(
    conn: &mut sqlx::SqliteConnection,
    job_id: i64,
    now: i64,
) -> StoreResult<()> {
    sqlx::query("UPDATE batch_attempts SET outcome = 'canceled', ended_at = ?2 WHERE job_id = ?1 AND outcome IS NULL")
        .bind(job_id)
        .bind(now)
        .execute(&mut *conn)
        .await?;
    sqlx::query("UPDATE batches SET status = 'canceled', token = NULL WHERE job_id = ?1 AND status IN ('pending', 'leased')").bind(job_id).execute(&mut *conn).await?;
    Ok(())
}
