//! A job's result: per-level averages, the extrapolated coefficients with their errors, how
//! they were obtained, and `H(q)`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::fleet::{BuildInfo, WorkerContribution};
use super::plan::LevelSpec;
use super::stats::Welford;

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
    /// The server's build: its commit (marked dirty when the tree differed) and numerics
    /// fingerprint, which every contributing worker shared (the lease handshake); `null` in
    /// results stored before builds were recorded.
    #[serde(default)]
    pub build: Option<BuildInfo>,
    /// Seed of the configuration streams.
    pub seed: u64,
    /// How configuration k of a level is made.
    pub configurations: String,
    /// Configurations merged per level, in plan order.
    pub counts: Vec<u64>,
    /// Hosts of the workers whose results were merged.
    pub worker_hosts: Vec<String>,
    /// The distinct builds of the workers whose results were merged.
    #[serde(default)]
    pub worker_builds: Vec<BuildInfo>,
    /// Every worker that leased a batch of the job, with what it contributed, by name.
    #[serde(default)]
    pub workers: Vec<WorkerContribution>,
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
    /// `computed` (configurations solved by workers) or `atlas` (interpolated from the atlas,
    /// no configuration solved). Results stored before the atlas read as `computed`.
    #[serde(default)]
    pub source: ResultSource,
    /// For a result from the atlas: the atlas's estimate it was made from (its nodes,
    /// weights and errors). Its coefficients' `systematic` and `total` are the atlas's total
    /// error; `stderr` is `null` (nothing in the answer varies from seed to seed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub atlas: Option<super::estimate::AtlasEstimate>,
}

impl JobResult {
    /// Solver seconds summed over the levels (the job's compute cost).
    pub fn solve_seconds(&self) -> f64 {
        self.levels.iter().map(|l| l.solve_seconds).sum()
    }
}

/// Where a result comes from.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ResultSource {
    /// Configurations solved by the workers.
    #[default]
    Computed,
    /// Interpolated from the atlas.
    Atlas,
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
