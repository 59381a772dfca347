//! Wire types of the job service (`/v1`): what clients submit and read back, and the batch
//! protocol between the server and its workers. The server and the workers own no JSON types of
//! their own; everything that crosses the wire is here.
//!
//! Every request type rejects unknown fields, so a misspelt field is an error naming it rather
//! than a silently ignored option.
//!
//! Statistics travel as [`Welford`] triples `(count, mean, m2)` (`m2` = sum of squared
//! deviations from the mean), merged exactly by Chan's formula: merging the partial sums of
//! any split of a sample gives the statistics of the whole sample up to rounding.

use csm_physics::extrapolation::{CoStats, Stats};
use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Status of a job: `queued -> running -> succeeded | failed`, and `canceled` from either of
/// the first two. `succeeded`, `failed` and `canceled` are final: such a job changes no more.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Canceled,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Canceled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Canceled => "canceled",
        }
    }

    pub fn parse(s: &str) -> Option<JobStatus> {
        JobStatus::ALL.into_iter().find(|v| v.as_str() == s)
    }

    /// Whether the job can change no more.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Canceled
        )
    }
}

/// One level of theory: `configs` equilibrium configurations of `n` particles solved at
/// multipole order `order`, with or without two-body (lubrication) corrections.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LevelSpec {
    /// Particles in the periodic cube (the box side follows from `n` and `phi`).
    pub n: u32,
    /// Multipole order L of the force multipole expansion (1: forces and torques only; 2 and
    /// above carry stresslets, needed for `eta`).
    pub order: u32,
    /// Equilibrium hard-sphere configurations averaged over (configuration k of the level is
    /// the job's stream `seed`, index k).
    pub configs: u32,
    /// Two-body (lubrication) corrections of the rigid-body friction (Dt, Dr, K).
    #[serde(default)]
    pub two_body: bool,
    /// When set, this level is an order-difference level: each configuration is solved at
    /// `reference_order` and at `order`, and the level's averages are of the differences
    /// `X(order) - X(reference_order)` (the order series of the precision scheme; the level
    /// with `order = reference_order`, the same `n` and `two_body` is its base).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub reference_order: Option<u32>,
}

impl LevelSpec {
    /// Whether this level is the base of the order-difference level `diff`: no reference
    /// order of its own, the same N and two-body flag, and `diff`'s reference order as its
    /// order. The one rule the plan's validation, the server's results and the leases use.
    pub fn is_base_of(&self, diff: &LevelSpec) -> bool {
        self.reference_order.is_none()
            && diff.reference_order == Some(self.order)
            && self.n == diff.n
            && self.two_body == diff.two_body
    }

    /// The plan of a precision scheme: its base level, then one order-difference level per
    /// series order on the first `series_configs` configurations.
    pub fn plan_of(scheme: &csm_physics::precision::Scheme) -> Vec<LevelSpec> {
        let base = LevelSpec {
            n: scheme.n as u32,
            order: scheme.base_order as u32,
            configs: scheme.base_configs as u32,
            two_body: scheme.two_body,
            reference_order: None,
        };
        std::iter::once(base)
            .chain(scheme.series_orders().map(|order| LevelSpec {
                order: order as u32,
                configs: scheme.series_configs as u32,
                reference_order: Some(base.order),
                ..base
            }))
            .collect()
    }

    /// Whether this level's configurations have stresslets (`eta`, `nu`): every order it
    /// solves has them (an order-difference level needs its reference order to have them too).
    pub fn has_stresslets(&self) -> bool {
        let lowest = self
            .reference_order
            .map_or(self.order, |r| r.min(self.order));
        csm_physics::precision::has_stresslets(lowest as usize)
    }
}

/// `POST /v1/jobs`: one core-shell particle model at one volume fraction, and either an
/// accuracy `target` or an explicit `plan` (exactly one of the two).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"gamma": 0.9, "y": 10, "phi": 0.25, "target": 0.02}))]
pub struct JobRequest {
    /// gamma = a/b, the rigid core's radius over the particle's outer radius, in [0, 1]
    /// (0: uniformly permeable sphere; 1: hard sphere).
    #[schema(minimum = 0, maximum = 1)]
    pub gamma: f64,
    /// y = kappa b, the outer radius over the shell's hydrodynamic penetration depth
    /// 1/kappa (Brinkman), in [0, inf]; the string `"inf"` is an impermeable shell.
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// Volume fraction of the particles at their outer radius b: (4 pi / 3) b^3 times their
    /// number density.
    pub phi: f64,
    /// Relative total error aimed at for every coefficient,
    /// `sqrt(stderr^2 + systematic^2) / |value|`: the server runs a pilot plan, then adds
    /// configurations in rounds until every coefficient meets it (or `max_configs` is reached,
    /// or the systematic error alone exceeds it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub target: Option<f64>,
    /// Per-coefficient targets (keys `dt`, `dr`, `k`, `eta`; relative total errors),
    /// overriding `target` for those coefficients, e.g. `{"dt": 0.005, "k": 0.02}`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub targets: Option<BTreeMap<String, f64>>,
    /// The coefficients the targets apply to (default: all four, or the keys of `targets`
    /// when only `targets` is given); the others are reported but not judged. `"H(q)"` adds
    /// the hydrodynamic function, `S(q)`, `D(q)/D0`, the peak `H(q_m)`, `Dc` and the
    /// generalized Stokes-Einstein ratio to the result (reported, not judged; also with an
    /// explicit plan).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub quantities: Option<Vec<String>>,
    /// With a target: the most configurations of the base level the rounds may reach
    /// (default 1024).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub max_configs: Option<u32>,
    /// With a target: the most CPU seconds of solving (all levels, all workers: the sum of the
    /// configurations' solve times) the rounds may spend (default: no cap but `max_configs`). The planner picks a plan predicted to fit,
    /// and a round is cut to what the cap leaves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub max_cpu_seconds: Option<f64>,
    /// Largest `|q| b` of the hydrodynamic function `H(q)` when `quantities` asks for
    /// `"H(q)"` (default 12).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq_qmax: Option<f64>,
    /// Explicit levels of theory (instead of `target`); see `LevelSpec`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub plan: Option<Vec<LevelSpec>>,
    /// Seed of the configuration streams: configuration k of every level is the
    /// equilibrium hard-sphere configuration of stream (`seed`, k).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub seed: Option<u64>,
    /// Configurations per leased batch (default: chosen from the cost of one configuration).
    /// Does not change the result: requests that differ only here are the same job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub batch_size: Option<u32>,
}

/// The normalized job as stored: what the result depends on, and how the work is cut into
/// batches. Two requests whose `JobSpec`s differ at most in `batch_size` are the same job.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    /// gamma = a/b, as requested.
    pub gamma: f64,
    /// y = kappa b, as requested (`"inf"`: impermeable shell).
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// Volume fraction at the outer radius b, as requested.
    pub phi: f64,
    /// Seed of the configuration streams (the default when the request gave none).
    pub seed: u64,
    /// The accuracy target the plan was derived from (`null` for an explicit plan).
    pub target: Option<f64>,
    /// A target job's target per judged coefficient (`dt`, `dr`, `k`, `eta`), from
    /// `target`, `targets` and `quantities`; absent for an explicit plan.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub targets: BTreeMap<String, f64>,
    /// With a target: the cap on the base level's configurations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub max_configs: Option<u32>,
    /// With a target: the cap on the CPU seconds of solving, if one was asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub max_cpu_seconds: Option<f64>,
    /// With a target: how the planner chose the plan (the levels of theory considered, with
    /// their predicted counts, cost and errors, and why this one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub planner: Option<PlanChoice>,
    /// When the job computes `H(q)`: its largest `|q| b`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq_qmax: Option<f64>,
    /// The levels of theory run, in order: the request's plan, or, for a target, the pilot
    /// plan grown by the rounds so far (`configs` of each level as it now stands).
    pub plan: Vec<LevelSpec>,
    /// Configurations per leased batch.
    pub batch_size: u32,
    /// Relative tolerance of the Ewald sums of the periodic Green's function.
    pub ewald_tolerance: f64,
}

impl JobSpec {
    /// Whether the job runs in rounds towards a target.
    pub fn is_target_job(&self) -> bool {
        self.target.is_some() || !self.targets.is_empty()
    }

    /// The target of coefficient `q` (`dt`, `dr`, `k`, `eta`), if it is judged. Specs stored
    /// before per-coefficient targets have only `target`, for all four.
    pub fn target_of(&self, q: &str) -> Option<f64> {
        if self.targets.is_empty() {
            self.target
        } else {
            self.targets.get(q).copied()
        }
    }
}

/// How the planner chose a target job's plan, from the error tables measured over the
/// published grid (`csm error-model`): every level of theory it considered with the
/// configurations, CPU seconds and errors it predicts for the targets, and why it took one.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanChoice {
    /// Why this plan, in words.
    pub reason: String,
    /// Index into `alternatives` of the level of theory taken.
    pub chosen: usize,
    /// The tabled particle the predictions were read at (the nearest in gamma and
    /// y / (y + 10)), the volume fraction interpolated between tabled ones.
    pub table_particle: String,
    /// The levels of theory considered, in the planner's order (N = 27, 64, 125).
    pub alternatives: Vec<PlanAlternative>,
}

/// One level of theory the planner considered: N particles, base order with the two-body
/// correction, differences up to the high order, geometric tail in L.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanAlternative {
    /// Particles per periodic cell.
    pub n: u32,
    /// Order of the base level (with two-body corrections).
    pub base_order: u32,
    /// Highest order of the order-difference levels.
    pub high_order: u32,
    /// Predicted base-level configurations to meet the targets (at least the pilot's 16).
    pub base_configs: u32,
    /// Predicted configurations of the order-difference levels (at least 4).
    pub series_configs: u32,
    /// Predicted solver seconds (the sum of the configurations' solve times, as the error
    /// table's jobs recorded them and as `max_cpu_seconds` counts them; two-body tables
    /// cached). The table was recorded on a busy 2-core machine: a run on an idle one takes
    /// about half as many CPU seconds.
    pub cpu_seconds: f64,
    /// Whether every judged coefficient is predicted to meet its target within the caps.
    pub meets_target: bool,
    /// Per judged coefficient (`dt`, `dr`, `k`, `eta`): the predicted relative errors.
    pub errors: BTreeMap<String, PredictedError>,
    /// What limits this alternative, or how its numbers were obtained.
    pub note: String,
}

/// Predicted relative errors of one coefficient under one level of theory.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PredictedError {
    /// Relative systematic error: the truncation in L measured in the table plus the bound on
    /// the finite-size law's residual at N.
    pub systematic: f64,
    /// Relative total error `sqrt(stderr^2 + systematic^2) / |value|` at the predicted counts.
    pub total: f64,
}

/// The coefficients' names, as every JSON document writes them.
pub const COEFFICIENTS: [&str; 4] = ["dt", "dr", "k", "eta"];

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

/// A coefficient with its errors. The total error is `sqrt(stderr^2 + systematic^2)`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The best estimate, finite-size term included.
    pub value: f64,
    /// Standard error of the mean (`null` from a single configuration).
    pub stderr: Option<f64>,
    /// Estimated systematic error of the extrapolation (truncation in L beyond the highest
    /// order, uncertainty of the finite-size term); `null` when not extrapolated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub systematic: Option<f64>,
    /// The finite-size term included in `value` (Dt and K only: Ladd's law at the base
    /// level's N; its uncertainty is part of `systematic`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub finite_size: Option<f64>,
    /// The part of `systematic` that bounds the residual of the finite-size law at the base
    /// level's N (`c(phi) / N`, measured over particle counts 27, 64 and 125; every
    /// coefficient, also those without a finite-size term).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub finite_size_residual: Option<f64>,
    /// Effective degrees of freedom of `stderr` (Welch–Satterthwaite over the levels'
    /// sample variances): with few configurations the interval `value ± t stderr` with
    /// Student's t at these degrees of freedom has the coverage of the normal `± stderr`
    /// (absent for an exact value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub dof: Option<f64>,
    /// With a target: the total error `sqrt(stderr^2 + systematic^2)` (a missing systematic
    /// counts as zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub total: Option<f64>,
    /// With a target: the relative total error asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub target: Option<f64>,
    /// With a target: whether `total <= target |value|`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub met: Option<bool>,
}

/// Statistics of one observable over the configurations of a level (for an order-difference
/// level, of the per-configuration difference to its reference order).
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Configurations averaged.
    pub count: u64,
    /// Mean over the configurations (a difference, on an order-difference level).
    pub mean: f64,
    /// Sample standard deviation over configurations (`null` below two).
    pub std_dev: Option<f64>,
    /// Standard error of the mean (`null` below two).
    pub stderr: Option<f64>,
}

impl Summary {
    pub fn of(w: &Welford) -> Summary {
        Summary {
            count: w.count,
            mean: w.mean,
            std_dev: w.std_dev(),
            stderr: w.stderr(),
        }
    }
}

/// Raw averages of one level of theory.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct LevelResult {
    /// The level as the job's plan states it; for an order-difference level
    /// (`reference_order` set) the averages are of `X(order) - X(reference_order)`.
    pub level: LevelSpec,
    /// Configurations merged so far.
    pub configs: u64,
    /// Dt/D0t of the finite periodic system (no finite-size term), or its order difference
    /// (`null` before the first configuration).
    pub dt: Option<Summary>,
    /// Dr/D0r, or its order difference (`null` before the first configuration).
    pub dr: Option<Summary>,
    /// Sedimentation coefficient K = U/U0 of the finite periodic system, or its order
    /// difference (`null` before the first configuration).
    pub k: Option<Summary>,
    /// eta_inf/eta0, or its order difference (`null` at order 1, which has no stresslets, and
    /// before the first configuration).
    pub eta: Option<Summary>,
    /// Largest solve residual seen.
    pub residual_max: Option<f64>,
    /// Solver seconds summed over configurations (as reported by the workers).
    pub solve_seconds: f64,
}

/// The four short-time transport coefficients, each relative to its dilute limit.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[schema(example = json!({
    "dt": {"value": 0.6793, "stderr": 0.0012, "systematic": 0.0021, "finite_size": 0.0581},
    "dr": {"value": 0.8989, "stderr": 0.0004, "systematic": 0.0006},
    "k": {"value": 0.2434, "stderr": 0.0037, "systematic": 0.0030, "finite_size": 0.0377},
    "eta": {"value": 1.718, "stderr": 0.002, "systematic": 0.004}
}))]
pub struct Coefficients {
    /// Dt/D0t: short-time translational self-diffusion coefficient over that of the
    /// isolated core-shell particle, D0t (see `/v1/single-particle` for D0t itself).
    pub dt: Estimate,
    /// Dr/D0r: short-time rotational self-diffusion coefficient over the isolated
    /// core-shell particle's D0r.
    pub dr: Estimate,
    /// K = U/U0: sedimentation velocity of the suspension over that of one isolated
    /// core-shell particle under the same force (velocities relative to zero volume flux).
    pub k: Estimate,
    /// eta_inf/eta0: high-frequency (short-time) shear viscosity over the solvent's
    /// (`null` when the plan has no level at order 2 or above).
    pub eta: Option<Estimate>,
}

/// How the coefficients were obtained from the levels.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Extrapolation {
    /// True when the coefficients were extrapolated in L (from order-difference levels);
    /// false: the averages of `from_level` as they are, except for the finite-size term of Dt
    /// and K, which every result carries (`Estimate::finite_size`).
    pub extrapolated: bool,
    /// The scheme used (a sentence), or `"none"`.
    pub method: String,
    /// Index into `levels` of the base level the coefficients come from.
    pub from_level: usize,
    /// What was done, in words.
    pub note: String,
    /// What makes these numbers less trustworthy than their error bars say (for example a
    /// finite-size term at an N below the range where Ladd's law was checked).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// With a target: why the rounds stopped (every coefficient met the target, the cap on
    /// configurations was reached, or a systematic error alone exceeds the target).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub stopping: Option<String>,
}

/// Where a result comes from.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Provenance {
    /// Version of the code that computed the result.
    pub code_version: String,
    /// Seed of the configuration streams.
    pub seed: u64,
    /// How configuration k of a level is made.
    pub configurations: String,
    /// Configurations merged per level, in plan order.
    pub counts: Vec<u64>,
    /// Hosts of the workers whose results were merged.
    pub worker_hosts: Vec<String>,
    /// Relative tolerance of the Ewald sums.
    pub ewald_tolerance: f64,
}

/// Result of a job: per-level averages always; coefficients once the plan is complete.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct JobResult {
    /// True when every level of the plan is merged and `coefficients` is final.
    pub complete: bool,
    /// The coefficients (`null` until the plan is complete).
    pub coefficients: Option<Coefficients>,
    /// How the coefficients were obtained (`null` until the plan is complete).
    pub extrapolation: Option<Extrapolation>,
    /// Raw averages per level of the plan, in plan order, also while the job runs.
    pub levels: Vec<LevelResult>,
    /// Where the result comes from.
    pub provenance: Provenance,
    /// The hydrodynamic function and what light scattering compares with, for a job that
    /// asked for `"H(q)"` (absent otherwise; `null` until the plan is complete).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq: Option<HqResult>,
}

/// `H(q)` of a finished job (docs/hydrodynamic-function.md): per shell the base level's
/// mean plus the order differences plus the geometric tail in L, plus the finite-size term
/// `c S(q)` (`c`: the `dt` term). Wave numbers in units of 1/b; `H` relative to the isolated
/// particle's translational mobility (so `H(q -> inf) = dt`), `D(q)/D0 = H(q)/S(q)`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HqResult {
    /// Largest `|q| b`.
    pub q_max: f64,
    /// Edge of the periodic cube in units of b (wave vectors `2 pi n / L`).
    pub box_length: f64,
    /// The finite-size coefficient `c` of `H += c S(q)` (Ladd's `1.7601 (phi/N)^(1/3)
    /// eta0/eta_inf`, in units of the particle's `D0t`).
    pub finite_size: f64,
    /// One entry per shell of wave vectors of equal `|n|^2`, increasing `q`.
    pub shells: Vec<HqShellResult>,
    /// The principal peak of `S(q)` and `H` there (`null` without an interior maximum).
    pub peak: Option<HqPeak>,
    /// `S(0)` extrapolated from the shells with `q b <= 1` (a line in `q^2`), when there are two.
    pub s0_measured: Option<Estimate>,
    /// `S(0)` of the Carnahan-Starling equation of state at this `phi`.
    pub s0_carnahan_starling: f64,
    /// Collective diffusion `Dc/D0t = K / S(0)` with the Carnahan-Starling `S(0)`.
    pub dc: Option<Estimate>,
    /// `K / S(0)` with the measured `S(0)`.
    pub dc_measured_s0: Option<Estimate>,
    /// Generalized Stokes-Einstein ratio `(Dt/D0t) (eta_inf/eta0)` (1 where Stokes-Einstein
    /// with the suspension viscosity holds).
    pub gse: Option<Estimate>,
    /// How the numbers were formed, and their caveats.
    pub note: String,
}

/// One shell of a job's `H(q)`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HqShellResult {
    /// `|n|^2`.
    pub n2: u32,
    /// `|q| b`.
    pub q: f64,
    /// Wave vectors in the shell (`n` and `-n` both counted).
    pub count: u32,
    /// `H(q)`.
    pub h: Estimate,
    /// Its distinct part.
    pub h_distinct: Estimate,
    /// `S(q)` of the same configurations.
    pub s: Estimate,
    /// `D(q)/D0t = H(q)/S(q)`.
    pub d_over_d0: Estimate,
}

/// The principal peak of `S(q)`: the vertex of the count-weighted least-squares parabola of
/// `S` over the shells within 0.3/b of its largest (smoothed) value, with `H` and
/// `H_distinct` fitted over the same shells and evaluated there; their standard errors from
/// the per-configuration values of the fit.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HqPeak {
    /// `q_m b`.
    pub q: f64,
    /// `H(q_m)`.
    pub h: Estimate,
    /// `H_distinct(q_m)`.
    pub h_distinct: Estimate,
    /// `S(q_m)`.
    pub s: Estimate,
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
}

// ---------------------------------------------------------------------------------------------
// Worker protocol.

/// `POST /v1/batches/lease`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// Who asks (host name and process id), recorded with the lease; 1 to 256 bytes.
    #[schema(min_length = 1, max_length = 256)]
    pub worker: String,
}

/// A leased batch: configurations `first_index .. first_index + count` of one level. Valid
/// while `token` is current: until `deadline` unless heartbeats extend it.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Lease {
    /// The batch's id.
    pub batch_id: i64,
    /// Proof of the lease, sent back with every heartbeat, result and failure.
    pub token: String,
    /// Seconds a lease lasts from its last heartbeat.
    pub lease_seconds: u64,
    /// When the lease expires without a heartbeat (RFC 3339, UTC).
    #[schema(format = DateTime)]
    pub deadline: String,
    /// Which lease of this batch this is (1 = first).
    pub attempt: u32,
    /// The job the batch belongs to.
    pub job_id: i64,
    /// gamma = a/b.
    pub gamma: f64,
    /// y = kappa b (`"inf"`: impermeable shell).
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// Volume fraction at the outer radius.
    pub phi: f64,
    /// Seed of the configuration streams.
    pub seed: u64,
    /// The level this batch belongs to, as the job's plan states it.
    pub level: LevelSpec,
    /// First configuration index of the batch.
    pub first_index: u64,
    /// Configurations in the batch.
    pub count: u32,
    /// Relative tolerance of the Ewald sums.
    pub ewald_tolerance: f64,
    /// When set, each configuration also carries `H(q)` up to this `|q| b`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq_qmax: Option<f64>,
    /// For an order-difference level: the values at `level.reference_order` of this batch's
    /// configurations, in index order, when the job's base level (same `n` and `two_body`,
    /// `order = reference_order`) has merged them already. The worker then solves each
    /// configuration at `level.order` alone instead of solving the base order again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub reference: Option<Vec<ConfigObservables>>,
}

/// `POST /v1/batches/{id}/release`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TokenBody {
    /// The lease token.
    pub token: String,
}

/// What a worker is doing with a leased batch.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BatchPhase {
    /// Building or reading the two-body tables before the first solve.
    Preparing,
    /// Solving configurations.
    Solving,
}

impl BatchPhase {
    pub fn as_str(&self) -> &'static str {
        match self {
            BatchPhase::Preparing => "preparing",
            BatchPhase::Solving => "solving",
        }
    }
}

/// `POST /v1/batches/{id}/heartbeat`: the lease token, and optionally the worker's phase
/// (kept until the next heartbeat that names one).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatBody {
    /// The lease token.
    pub token: String,
    /// What the worker is doing now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub phase: Option<BatchPhase>,
}

/// Answer of a heartbeat: the new deadline.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct HeartbeatResponse {
    /// The new expiry of the lease (RFC 3339, UTC).
    #[schema(format = DateTime)]
    pub deadline: String,
    /// Seconds a lease lasts from its last heartbeat.
    pub lease_seconds: u64,
}

/// The observables of one configuration (as `csm solve` reports them).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConfigObservables {
    /// Configuration index in the job's stream.
    pub index: u64,
    /// Dt/D0t of this configuration: the mean self-mobility trace over the isolated
    /// particle's mobility.
    pub dt: f64,
    /// Dr/D0r of this configuration.
    pub dr: f64,
    /// K of this configuration.
    pub k: f64,
    /// eta_inf/eta0 of this configuration (`null` at order 1).
    pub eta: Option<f64>,
    /// Stresslet response nu per particle in an imposed strain, in units of an isolated hard
    /// sphere of radius b (`eta = 1 + (5/2) phi nu`; `null` at order 1).
    pub nu: Option<f64>,
    /// Relative residual of the linear solve.
    #[schema(minimum = 0)]
    pub residual: f64,
    /// Estimated condition number of the system matrix.
    pub condition_estimate: f64,
    /// Solver wall seconds for this configuration.
    #[schema(minimum = 0)]
    pub seconds: f64,
    /// For a job that asked for `H(q)`: this configuration's hydrodynamic function per shell
    /// of wave vectors (for an order-difference level the differences of `h` and
    /// `h_distinct`; `s` is the configuration's own `S(q)` at every level).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq: Option<HqValues>,
}

/// `H(q)` of one configuration: per shell of wave vectors `q = 2 pi n / L` of equal `|n|^2`
/// (`0 < |q| b <= hq_qmax`), in increasing `|n|^2`; the four lists have one entry per shell.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct HqValues {
    /// `|n|^2` of each shell.
    pub n2: Vec<u32>,
    /// `H(q)` averaged over the shell, relative to the isolated particle's translational
    /// mobility (its self part is `dt`).
    pub h: Vec<f64>,
    /// The distinct part (`i != j`) of `H(q)`.
    pub h_distinct: Vec<f64>,
    /// `S(q) = |sum_i exp(i q.R_i)|^2 / N` averaged over the shell.
    pub s: Vec<f64>,
}

impl HqValues {
    /// Whether the lists are consistent: equal lengths, increasing `n2`, finite values.
    pub fn check(&self) -> Result<(), &'static str> {
        let n = self.n2.len();
        if n == 0 || self.h.len() != n || self.h_distinct.len() != n || self.s.len() != n {
            return Err("hq needs one h, h_distinct and s per shell, and at least one shell");
        }
        if self.n2.windows(2).any(|w| w[0] >= w[1]) || self.n2[0] == 0 {
            return Err("hq.n2 must be positive and increasing");
        }
        if self
            .h
            .iter()
            .chain(&self.h_distinct)
            .chain(&self.s)
            .any(|v| !v.is_finite())
        {
            return Err("hq values must be finite");
        }
        Ok(())
    }

    /// The differences `self - reference` of `h` and `h_distinct` (same shells), `s` kept.
    pub fn difference(&self, reference: &HqValues) -> Option<HqValues> {
        (self.n2 == reference.n2).then(|| HqValues {
            n2: self.n2.clone(),
            h: self
                .h
                .iter()
                .zip(&reference.h)
                .map(|(a, b)| a - b)
                .collect(),
            h_distinct: self
                .h_distinct
                .iter()
                .zip(&reference.h_distinct)
                .map(|(a, b)| a - b)
                .collect(),
            s: self.s.clone(),
        })
    }
}

/// Running statistics of `H(q)` per shell over a set of configurations, merged exactly.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct HqPartial {
    /// `|n|^2` of each shell.
    pub n2: Vec<u32>,
    /// Statistics of `h` per shell.
    pub h: Vec<Welford>,
    /// Statistics of `h_distinct` per shell.
    pub h_distinct: Vec<Welford>,
    /// Statistics of `s` per shell.
    pub s: Vec<Welford>,
}

impl HqPartial {
    /// The statistics of some configurations' values; `None` unless every one has `H(q)` on
    /// the same shells.
    pub fn of(values: &[&HqValues]) -> Option<HqPartial> {
        let first = values.first()?;
        if values.iter().any(|v| v.n2 != first.n2) {
            return None;
        }
        let per = |f: fn(&HqValues) -> &Vec<f64>| -> Vec<Welford> {
            (0..first.n2.len())
                .map(|i| Welford::of(values.iter().map(|v| f(v)[i])))
                .collect()
        };
        Some(HqPartial {
            n2: first.n2.clone(),
            h: per(|v| &v.h),
            h_distinct: per(|v| &v.h_distinct),
            s: per(|v| &v.s),
        })
    }

    /// Exact merge of two disjoint samples of the same shells (`None` if they differ).
    pub fn merge(&self, other: &HqPartial) -> Option<HqPartial> {
        if self.n2 != other.n2 {
            return None;
        }
        let zip = |a: &[Welford], b: &[Welford]| -> Vec<Welford> {
            a.iter().zip(b).map(|(x, y)| x.merge(y)).collect()
        };
        Some(HqPartial {
            n2: self.n2.clone(),
            h: zip(&self.h, &other.h),
            h_distinct: zip(&self.h_distinct, &other.h_distinct),
            s: zip(&self.s, &other.s),
        })
    }
}

impl ConfigObservables {
    /// The four observables, as the precision scheme keeps them.
    pub fn observables(&self) -> csm_physics::precision::Observables<f64> {
        csm_physics::precision::Observables {
            dt: self.dt,
            dr: self.dr,
            k: self.k,
            eta: self.eta,
        }
    }
}

/// Running statistics `(count, mean, m2)`, `m2 = sum (x - mean)^2`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Welford {
    /// Values summarized.
    pub count: u64,
    /// Their mean.
    pub mean: f64,
    /// Sum of squared deviations from the mean.
    pub m2: f64,
}

/// The statistics arithmetic lives in `csm_physics::extrapolation::Stats`; this is its
/// serializable counterpart on the wire.
impl From<Welford> for Stats {
    fn from(w: Welford) -> Stats {
        Stats {
            count: w.count,
            mean: w.mean,
            m2: w.m2,
        }
    }
}

impl From<Stats> for Welford {
    fn from(s: Stats) -> Welford {
        Welford {
            count: s.count,
            mean: s.mean,
            m2: s.m2,
        }
    }
}

impl Welford {
    /// Adds one value (Welford's update).
    pub fn push(&mut self, x: f64) {
        let mut s = Stats::from(*self);
        s.push(x);
        *self = s.into();
    }

    /// Statistics of a sample, in order.
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Welford {
        let mut w = Welford::default();
        xs.into_iter().for_each(|x| w.push(x));
        w
    }

    /// Chan et al.'s exact combination of the statistics of two disjoint samples.
    pub fn merge(&self, other: &Welford) -> Welford {
        Stats::from(*self).merge(&Stats::from(*other)).into()
    }

    /// Sample standard deviation (`None` below two values).
    pub fn std_dev(&self) -> Option<f64> {
        (self.count >= 2).then(|| (self.m2.max(0.0) / (self.count - 1) as f64).sqrt())
    }

    /// Standard error of the mean (`None` below two values).
    pub fn stderr(&self) -> Option<f64> {
        self.std_dev().map(|s| s / (self.count as f64).sqrt())
    }
}

/// Partial sums of one batch, per observable.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Partial {
    /// Statistics of `dt` over the batch.
    pub dt: Welford,
    /// Statistics of `dr` over the batch.
    pub dr: Welford,
    /// Statistics of `k` over the batch.
    pub k: Welford,
    /// Statistics of `eta` over the batch (`null` at order 1).
    pub eta: Option<Welford>,
    /// Co-moment of `(dt, eta)` over the batch, for the statistical error of the finite-size
    /// term (absent at order 1). The server recomputes it from `configs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub dt_eta: Option<Comoment>,
    /// Co-moment of `(k, eta)` over the batch (absent at order 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub k_eta: Option<Comoment>,
    /// Statistics of `H(q)` per shell over the batch (jobs that asked for `H(q)` only). The
    /// server recomputes them from `configs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq: Option<HqPartial>,
}

/// Running co-moment of two observables of the same configurations: `count`, their means and
/// `c = sum (x - mean_x)(y - mean_y)`; merged exactly like [`Welford`].
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Comoment {
    /// Pairs summarized.
    pub count: u64,
    /// Mean of the first observable.
    pub mean_x: f64,
    /// Mean of the second observable.
    pub mean_y: f64,
    /// Sum of the products of the deviations from the means.
    pub c: f64,
}

impl From<Comoment> for CoStats {
    fn from(m: Comoment) -> CoStats {
        CoStats {
            count: m.count,
            mean_x: m.mean_x,
            mean_y: m.mean_y,
            c: m.c,
        }
    }
}

impl From<CoStats> for Comoment {
    fn from(s: CoStats) -> Comoment {
        Comoment {
            count: s.count,
            mean_x: s.mean_x,
            mean_y: s.mean_y,
            c: s.c,
        }
    }
}

impl Partial {
    /// The partial sums of a list of configurations, in order.
    pub fn of(configs: &[ConfigObservables]) -> Partial {
        let stresslets = configs.iter().all(|c| c.eta.is_some()) && !configs.is_empty();
        let eta = stresslets.then(|| Welford::of(configs.iter().filter_map(|c| c.eta)));
        let comoment = |x: fn(&ConfigObservables) -> f64| {
            stresslets.then(|| {
                let mut m = CoStats::default();
                for c in configs {
                    m.push(x(c), c.eta.unwrap_or(f64::NAN));
                }
                Comoment::from(m)
            })
        };
        Partial {
            dt: Welford::of(configs.iter().map(|c| c.dt)),
            dr: Welford::of(configs.iter().map(|c| c.dr)),
            k: Welford::of(configs.iter().map(|c| c.k)),
            eta,
            dt_eta: comoment(|c| c.dt),
            k_eta: comoment(|c| c.k),
            hq: configs
                .iter()
                .map(|c| c.hq.as_ref())
                .collect::<Option<Vec<_>>>()
                .and_then(|v| HqPartial::of(&v)),
        }
    }

    /// Exact merge of two disjoint samples (an absent `eta` on one side stays absent).
    pub fn merge(&self, other: &Partial) -> Partial {
        let (left, right) = (self.dt.count == 0, other.dt.count == 0);
        fn either<T: Copy>(
            a: Option<T>,
            b: Option<T>,
            a_empty: bool,
            b_empty: bool,
            merge: impl Fn(&T, &T) -> T,
        ) -> Option<T> {
            match (a, b) {
                (Some(a), Some(b)) => Some(merge(&a, &b)),
                (a, None) if b_empty => a,
                (None, b) if a_empty => b,
                _ => None,
            }
        }
        let co = |a: &Comoment, b: &Comoment| -> Comoment {
            CoStats::from(*a).merge(&CoStats::from(*b)).into()
        };
        Partial {
            dt: self.dt.merge(&other.dt),
            dr: self.dr.merge(&other.dr),
            k: self.k.merge(&other.k),
            eta: either(self.eta, other.eta, left, right, Welford::merge),
            dt_eta: either(self.dt_eta, other.dt_eta, left, right, co),
            k_eta: either(self.k_eta, other.k_eta, left, right, co),
            hq: match (&self.hq, &other.hq) {
                (Some(a), Some(b)) => a.merge(b),
                (a, None) if right => a.clone(),
                (None, b) if left => b.clone(),
                _ => None,
            },
        }
    }
}

/// `POST /v1/batches/{id}/result`: the observables of every configuration of the batch, in
/// index order, and their partial sums (checked by the server against the values).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ResultPost {
    /// The lease token.
    pub token: String,
    /// Host that computed the batch (recorded in the provenance); 1 to 256 bytes.
    #[schema(min_length = 1, max_length = 256)]
    pub host: String,
    /// Every configuration of the batch, in index order.
    pub configs: Vec<ConfigObservables>,
    /// Their partial sums.
    pub partial: Partial,
}

/// Answer of a result post.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct ResultAck {
    /// True when this post was merged; false for a harmless repeat of an accepted post.
    pub accepted: bool,
    /// True for a repeat of a post already merged.
    pub duplicate: bool,
    /// The job's status after the post.
    pub job_status: JobStatus,
}

/// `POST /v1/batches/{id}/fail`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FailPost {
    /// The lease token.
    pub token: String,
    /// What went wrong (kept to 2000 characters).
    pub error: String,
}

/// Answer of `POST /v1/batches/{id}/release`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Released {
    /// True: the batch is pending again.
    pub released: bool,
}

/// Answer of `POST /v1/batches/{id}/fail`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct Recorded {
    /// True: the failure is recorded (the third fails the batch for good, and its job).
    pub recorded: bool,
}

/// Every 4xx and 5xx answer.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[schema(as = ApiError)]
pub struct ApiErrorBody {
    /// Stable machine-readable code (`invalid_value`, `unknown_field`, `malformed_json`,
    /// `not_found`, `stale_lease`, `unauthorized`, `not_available`, ...).
    pub code: String,
    /// A sentence a user can act on.
    pub message: String,
    /// The offending field (`plan[0].n`), where one is to blame.
    pub field: Option<String>,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chan_merge_equals_the_whole_sample() {
        let xs: Vec<f64> = (0..37)
            .map(|i| ((i * 7919) % 101) as f64 * 0.013 + 1.0)
            .collect();
        let whole = Welford::of(xs.iter().copied());
        for split in [0, 1, 5, 36, 37] {
            let a = Welford::of(xs[..split].iter().copied());
            let b = Welford::of(xs[split..].iter().copied());
            let m = a.merge(&b);
            assert_eq!(m.count, whole.count);
            assert!((m.mean - whole.mean).abs() <= 1e-15 * whole.mean.abs());
            assert!((m.m2 - whole.m2).abs() <= 1e-12 * whole.m2.abs());
        }
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        assert!((whole.std_dev().unwrap() - var.sqrt()).abs() < 1e-14);
    }

    #[test]
    fn requests_refuse_unknown_fields() {
        let err = serde_json::from_str::<JobRequest>(r#"{"gamma":0.5,"y":1,"phi":0.1,"colour":1}"#)
            .unwrap_err();
        assert!(err.to_string().contains("colour"), "{err}");
        let ok: JobRequest = serde_json::from_str(
            r#"{"gamma":0.5,"y":"inf","phi":0.1,"plan":[{"n":8,"order":2,"configs":3}]}"#,
        )
        .unwrap();
        assert_eq!(ok.y, f64::INFINITY);
        assert!(!ok.plan.unwrap()[0].two_body);
    }
}
