//! What a job is on the wire: a request, the normalized spec the server stores, its plan of
//! levels of theory, and the planner's recorded choice.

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

    /// Whether this level's configurations have stresslets (`eta`, `nu`): every order it
    /// solves has them (an order-difference level needs its reference order to have them too).
    pub fn has_stresslets(&self) -> bool {
        let lowest = self
            .reference_order
            .map_or(self.order, |r| r.min(self.order));
        csm_observables::has_stresslets(lowest as usize)
    }
}

/// A job's plan: its levels in order. The base level and its order series are found by one
/// rule, here, for the server's results, its rounds and its reads alike.
pub trait Plan {
    /// Index of the base level: among the levels without a reference order, those with an
    /// order series first, then the largest N, then the highest order.
    fn base_level(&self) -> Option<usize>;
    /// The order-difference levels of base level `b`, by increasing order.
    fn series_of(&self, b: usize) -> Vec<usize>;
}

impl Plan for [LevelSpec] {
    fn base_level(&self) -> Option<usize> {
        (0..self.len())
            .filter(|&i| self[i].reference_order.is_none())
            .max_by_key(|&i| {
                (
                    !self.series_of(i).is_empty(),
                    self[i].n,
                    self[i].order,
                    self[i].two_body,
                )
            })
    }

    fn series_of(&self, b: usize) -> Vec<usize> {
        let base = &self[b];
        let mut s: Vec<usize> = (0..self.len())
            .filter(|&i| base.is_base_of(&self[i]))
            .collect();
        s.sort_by_key(|&i| self[i].order);
        s
    }
}

impl Plan for Vec<LevelSpec> {
    fn base_level(&self) -> Option<usize> {
        self.as_slice().base_level()
    }
    fn series_of(&self, b: usize) -> Vec<usize> {
        self.as_slice().series_of(b)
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
    /// equilibrium hard-sphere configuration of stream (`seed`, k). Default: derived from
    /// (`gamma`, `y`, `phi`) (SplitMix64 over their bit patterns, recorded in the job's spec),
    /// so that the jobs of different state points are independent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub seed: Option<u64>,
    /// Configurations per leased batch (default: chosen from the cost of one configuration).
    /// Does not change the result: requests that differ only here are the same job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub batch_size: Option<u32>,
    /// With a target: `true` computes the point even when the atlas already meets the target
    /// (by default such a job succeeds at once from the atlas, with `result.source: "atlas"`
    /// and no configurations; docs/atlas.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub compute: Option<bool>,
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
    /// `"atlas"` when the job was answered from the atlas (its plan is then empty); absent
    /// for a computed job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub answered_by: Option<String>,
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
