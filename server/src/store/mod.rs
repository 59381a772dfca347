//! The SQLite job store: SQL only. Every state change is one statement (`UPDATE ...
//! RETURNING`) or one `BEGIN IMMEDIATE` transaction, so two requests can never both win a
//! batch, and a server killed at any instant leaves a consistent store (WAL, synchronous =
//! NORMAL: committed transactions survive a process crash).
//!
//! Batch statuses: `pending -> leased -> done`, back to `pending` on release, failure or expiry
//! (each failure or expiry counted; the third marks the batch `failed` and fails its job), and
//! `canceled` with their job. Times are Unix milliseconds, passed in so that tests control them.
//!
//! Rooms: [`leases`] (the lease state machine), [`merge`] (submissions, result posts, and the
//! decision of the job layer applied in the transaction that merged the last batch),
//! [`reads`] (the projections the API shows; they never decide anything), [`rows`] (the rows
//! read, by name). What a job *is* — validation, rounds, results — lives in
//! [`crate::job`], which the store calls and which knows nothing of SQL.

pub mod leases;
pub mod merge;
pub mod reads;
mod rows;

use std::path::Path;
use std::time::Duration;

use csm_shared::service::{BuildInfo, ErrorCode, JobSpec, JobStatus, Partial};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};

use crate::job::Invalid;

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// SQLite failed (busy past its timeout, disk full, ...).
    #[error("the job store failed: {0}")]
    Sql(#[from] sqlx::Error),
    /// A stored record does not parse: a bug or a damaged file.
    #[error("the job store holds an unreadable record: {0}")]
    Corrupt(String),
    /// No such job or batch.
    #[error("{0}")]
    NotFound(String),
    /// The request conflicts with the stored state (a stale lease, a finished job).
    #[error("{message}")]
    Conflict { code: ErrorCode, message: String },
    /// A posted value that cannot be merged, or a level that is not in the plan.
    #[error(transparent)]
    Invalid(#[from] Invalid),
}

impl StoreError {
    fn conflict(code: ErrorCode, message: impl Into<String>) -> StoreError {
        StoreError::Conflict {
            code,
            message: message.into(),
        }
    }
}

/// A store operation's result.
pub type StoreResult<T> = Result<T, StoreError>;

/// Why the store could not be opened or backed up.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("cannot open the job store: {0}")]
    Store(#[from] sqlx::Error),
    #[error("cannot migrate the job store: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("cannot set up the job store's file: {0}")]
    Io(#[from] std::io::Error),
    #[error("cannot back up the job store: {0}")]
    Backup(String),
}

#[derive(Clone)]
pub struct Store {
    pool: SqlitePool,
}

fn parse_spec(s: &str) -> StoreResult<JobSpec> {
    serde_json::from_str(s).map_err(|e| StoreError::Corrupt(format!("job spec: {e}")))
}

fn parse_stats(s: &str) -> StoreResult<Partial> {
    serde_json::from_str(s).map_err(|e| StoreError::Corrupt(format!("level statistics: {e}")))
}

/// A lease's stored build (JSON of [`BuildInfo`]), if it names one.
fn parse_build(batch_id: i64, s: Option<&str>) -> StoreResult<Option<BuildInfo>> {
    s.map(serde_json::from_str)
        .transpose()
        .map_err(|e| StoreError::Corrupt(format!("batch {batch_id}: stored build: {e}")))
}

fn status_of(s: &str) -> StoreResult<JobStatus> {
    JobStatus::parse(s).ok_or_else(|| StoreError::Corrupt(format!("job status {s:?}")))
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

impl Store {
    /// Opens (creating if need be) the store at `path` and applies the migrations. A new file
    /// is created owner-only (0600): it holds every job and result; SQLite gives its WAL and
    /// shared-memory files the same permissions.
    pub async fn open(path: &Path) -> Result<Store, OpenError> {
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
    pub async fn settings(&self) -> StoreResult<(String, i64)> {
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
    pub async fn backup(&self, dest: &Path) -> Result<(), OpenError> {
        if dest.exists() {
            return Err(OpenError::Backup(format!(
                "{} already exists; choose a new backup path",
                dest.display()
            )));
        }
        let dest_str = dest.to_str().ok_or_else(|| {
            OpenError::Backup(format!("the path {} is not valid UTF-8", dest.display()))
        })?;
        sqlx::query("VACUUM INTO ?1")
            .bind(dest_str)
            .execute(&self.pool)
            .await?;
        set_private(dest)?;
        Ok(())
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }
}
