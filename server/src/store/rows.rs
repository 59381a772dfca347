//! The rows the store reads, by name (no positional tuples).

/// A job's row.
#[derive(sqlx::FromRow)]
pub struct JobRow {
    pub spec: String,
    pub status: String,
    pub error: Option<String>,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    /// The stored result of a finished job.
    pub result: Option<String>,
}

/// A level's merged state (its spec is the job's stored plan).
#[derive(sqlx::FromRow)]
pub struct LevelRow {
    pub done: i64,
    /// JSON of the merged [`csm_shared::service::Partial`].
    pub stats: String,
    pub residual_max: Option<f64>,
    pub solve_seconds: f64,
}

/// A batch as `GET /v1/jobs/{id}/batches` shows it.
#[derive(sqlx::FromRow)]
pub struct BatchRow {
    pub id: i64,
    pub level: i64,
    pub first_index: i64,
    pub count: i64,
    pub status: String,
    pub attempts: i64,
    pub failures: i64,
    /// The host that posted its result, else the worker that holds or held it.
    pub worker: Option<String>,
    pub last_error: Option<String>,
}

/// A batch as the result post sees it.
#[derive(sqlx::FromRow)]
pub struct PostedBatch {
    pub status: String,
    pub token: Option<String>,
    pub job_id: i64,
    pub level: i64,
    pub first_index: i64,
    pub count: i64,
}

/// A batch just leased.
#[derive(sqlx::FromRow)]
pub struct LeasedRow {
    pub id: i64,
    pub job_id: i64,
    pub level: i64,
    pub first_index: i64,
    pub count: i64,
    pub attempts: i64,
}

/// One merged configuration's stored values.
#[derive(sqlx::FromRow)]
pub struct ConfigRow {
    pub idx: i64,
    pub dt: f64,
    pub dr: f64,
    pub k: f64,
    pub eta: Option<f64>,
    pub nu: Option<f64>,
    pub residual: f64,
    pub condition_estimate: f64,
    pub seconds: f64,
    /// JSON of its [`csm_shared::service::HqValues`] (jobs that asked for `H(q)`).
    pub hq: Option<String>,
}

/// One configuration's four values on one level.
#[derive(sqlx::FromRow)]
pub struct LevelValues {
    pub idx: i64,
    pub level: i64,
    pub dt: f64,
    pub dr: f64,
    pub k: f64,
    pub eta: Option<f64>,
}

/// One lease of a job's batch.
#[derive(sqlx::FromRow)]
pub struct LeaseRow {
    pub batch_id: i64,
    pub attempt: i64,
    pub worker: String,
    pub host: Option<String>,
    /// JSON of the worker's [`csm_shared::service::BuildInfo`].
    pub build: Option<String>,
    pub outcome: Option<String>,
    pub error: Option<String>,
    pub configs: Option<i64>,
    pub solve_seconds: Option<f64>,
    pub stale_posts: i64,
}
