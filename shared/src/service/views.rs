//! What clients read back: a job's view and list, its batches and configurations, the
//! workers seen, the service's health, the isolated particle.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::fleet::BuildInfo;
use super::plan::{JobSpec, JobStatus, LevelSpec};
use super::results::{Estimate, JobResult};
use super::stats::ConfigObservables;

/// Answer of `POST /v1/jobs` (201 when created, 200 when an identical job existed).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct SubmitResponse {
    /// The job's id.
    pub id: i64,
    /// The job's status now.
    pub status: JobStatus,
    /// True when an identical job (same parameters, plan and seed) already existed and is
    /// returned instead of a new one.
    pub deduplicated: bool,
    /// Path of the job (`/v1/jobs/{id}`).
    pub location: String,
}

/// Configurations done of one level (of `level.configs`).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct LevelProgress {
    /// The level as the job's plan states it.
    pub level: LevelSpec,
    /// Configurations merged, of `level.configs`.
    pub done: u64,
}

/// How far a job is: configurations merged over all levels.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Progress {
    /// Configurations merged, all levels together.
    pub done: u64,
    /// Configurations of the whole plan.
    pub total: u64,
    /// The same per level, in plan order.
    pub levels: Vec<LevelProgress>,
    /// Leased batches whose worker is still preparing (building or reading the two-body
    /// tables): work under way that `done` does not show yet.
    #[serde(default)]
    pub preparing: u64,
}

/// `GET /v1/jobs/{id}`: a job, its progress and its result so far.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct JobView {
    /// The job's id.
    pub id: i64,
    /// Where the job is; `succeeded`, `failed` and `canceled` are final.
    pub status: JobStatus,
    /// What was asked, normalized: parameters, seed, target and the plan run.
    pub spec: JobSpec,
    /// When the job was submitted (RFC 3339, UTC).
    #[schema(format = DateTime)]
    pub created_at: String,
    /// When the first batch was leased (RFC 3339, UTC; `null` while queued).
    #[schema(format = DateTime)]
    pub started_at: Option<String>,
    /// When the job reached a final status (RFC 3339, UTC; `null` before).
    #[schema(format = DateTime)]
    pub finished_at: Option<String>,
    /// Configurations merged so far.
    pub progress: Progress,
    /// Per-level averages so far; the coefficients once the job has succeeded.
    pub result: JobResult,
    /// Why the job failed.
    pub error: Option<String>,
    /// The coefficients in SI units, when the request gave `b_m`, `eta0_pa_s` and
    /// `temperature_k` (query parameters of `GET /v1/jobs/{id}`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub si: Option<SiValues>,
}

/// A job's diffusion coefficients in SI units for a particle of outer radius `b_m` in a
/// solvent of viscosity `eta0_pa_s` at `temperature_k`: the isolated particle's `D0t`, `D0r`
/// (`kT/(4 pi eta0 A_10 b)`, `kT/(8 pi eta0 A_11 b^3)`) and the suspension's `Dt = (Dt/D0t) D0t`,
/// `Dr = (Dr/D0r) D0r` with their errors scaled alike (`null` until the job has succeeded).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct SiValues {
    /// Outer radius b of the particle, m (as given).
    pub b_m: f64,
    /// Solvent viscosity eta0, Pa s (as given).
    pub eta0_pa_s: f64,
    /// Temperature, K (as given).
    pub temperature_k: f64,
    /// The isolated particle's translational diffusion coefficient D0t, m^2/s.
    pub d0t_m2_per_s: f64,
    /// The isolated particle's rotational diffusion coefficient D0r, 1/s.
    pub d0r_per_s: f64,
    /// The suspension's short-time translational self-diffusion coefficient Dt, m^2/s.
    pub dt_m2_per_s: Option<Estimate>,
    /// The suspension's short-time rotational self-diffusion coefficient Dr, 1/s.
    pub dr_per_s: Option<Estimate>,
}

/// `GET /v1/jobs`: one page, newest first; `next` is the `from` of the next page.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct JobList {
    /// The jobs of this page, newest first.
    pub results: Vec<JobView>,
    /// Largest page size asked for.
    pub limit: u32,
    /// The `from` of this page (the highest id it may hold; `null`: from the newest).
    pub from: Option<i64>,
    /// The `from` of the next page (`null`: this is the last).
    pub next: Option<i64>,
    /// Jobs matching the status filter, all pages together.
    pub total: u64,
}

/// A batch as listed by `GET /v1/jobs/{id}/batches`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct BatchView {
    /// The batch's id.
    pub id: i64,
    /// Index of its level in the job's plan.
    pub level: u32,
    /// Its first configuration index.
    pub first_index: u64,
    /// Configurations in the batch.
    pub count: u32,
    /// `pending`, `leased`, `done`, `failed` or `canceled`.
    #[schema(schema_with = crate::schema::batch_status)]
    pub status: String,
    /// Leases handed out.
    pub attempts: u32,
    /// Failures and expiries counted (3 fail the batch).
    pub failures: u32,
    /// Who holds or last held the lease.
    pub worker: Option<String>,
    /// The last failure reported or recorded.
    pub last_error: Option<String>,
    /// Every lease of the batch, first to last: who held it, with which build, and how it
    /// ended (empty for batches leased before leases were recorded).
    #[serde(default)]
    pub leases: Vec<BatchLease>,
}

/// One lease of a batch.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct BatchLease {
    /// Which lease of the batch (1 = first).
    pub attempt: u32,
    /// The lease loop that held it (`NAME/K`: loop K of worker `NAME`).
    pub worker: String,
    /// The host named in the lease request, or the one that posted the merged result.
    pub host: Option<String>,
    /// The worker's build.
    pub build: Option<BuildInfo>,
    /// `merged`, `released`, `failed`, `expired` or `canceled`; `null` while it holds.
    #[schema(schema_with = crate::schema::lease_outcome)]
    pub outcome: Option<String>,
    /// The failure reported, for a failed lease.
    pub error: Option<String>,
    /// Solver seconds of its configurations, for a merged lease.
    pub solve_seconds: Option<f64>,
    /// Result posts refused because it was no longer current.
    pub stale_posts: u32,
}

/// `GET /v1/jobs/{id}/configs?level=`: the stored values of one level's merged
/// configurations, in index order (for an order-difference level, the values at its `order`
/// are not kept: the values are the per-configuration differences the level averages).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct LevelConfigs {
    /// Index of the level in the job's plan.
    pub level: u32,
    /// The level as the job's plan states it.
    pub spec: LevelSpec,
    /// The merged configurations, in index order.
    pub configs: Vec<ConfigObservables>,
}

/// `GET /v1/workers`: the workers this server heard from in the last `window_seconds`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct WorkerList {
    /// Length of the window, seconds.
    pub window_seconds: u64,
    /// The workers, most recently seen first (kept by this server process: a restart
    /// forgets them until they call again).
    pub workers: Vec<WorkerSeen>,
}

/// One worker, as last heard from.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct WorkerSeen {
    /// The worker's name (host name and process id), as it leases.
    pub worker: String,
    /// When it last called: a lease request, heartbeat, result, failure or release
    /// (RFC 3339, UTC).
    #[schema(format = DateTime)]
    pub last_seen: String,
    /// Seconds since then.
    pub seconds_ago: f64,
    /// The batch it holds (`null`: idle, asking for work).
    pub batch_id: Option<i64>,
    /// The job of that batch.
    pub job_id: Option<i64>,
}

/// `GET /healthz`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Health {
    /// Always `ok` when the server answers.
    pub status: String,
    /// Version of the server's code.
    pub code_version: String,
    /// The server's build: commit, dirty mark, numerics fingerprint and worker protocol
    /// (a worker must match its fingerprint and protocol to be leased to).
    pub build: BuildInfo,
}

/// `GET /v1/single-particle?gamma=&y=`: the isolated core-shell particle.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct SingleParticleAnswer {
    /// gamma = a/b, as asked.
    pub gamma: f64,
    /// y = kappa b, as asked (`"inf"`: impermeable shell).
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// D0t over the Stokes–Einstein value kT/(6 pi eta0 b) of a hard sphere of radius b.
    pub d0t_ratio: f64,
    /// D0r over the value kT/(8 pi eta0 b^3) of a hard sphere of radius b.
    pub d0r_ratio: f64,
    /// Intrinsic viscosity [eta] of the particle (Einstein's 5/2 for a hard sphere): the
    /// dilute viscosity is eta0 (1 + [eta] phi).
    pub intrinsic_viscosity: f64,
    /// Version of the code that answered.
    pub code_version: String,
}
