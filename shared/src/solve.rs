//! The JSON document of `csm solve` (one configuration).

use serde::{Deserialize, Serialize};

/// Per-configuration observables of a multipole solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveReport {
    pub code_version: String,
    /// The build that wrote it (commit, dirty mark, numerics fingerprint); absent in reports
    /// written before builds were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<crate::service::BuildInfo>,
    pub config: String,
    pub n: usize,
    /// Cube edge in units of b; 0 = unbounded fluid.
    pub box_length: f64,
    pub gamma: f64,
    #[serde(with = "crate::extended_f64")]
    pub y: f64,
    /// Multipole order L.
    pub order: usize,
    /// Volume fraction `4 pi N / (3 L^3)` of the periodic cube; null in unbounded fluid.
    pub phi: Option<f64>,
    /// `Dt/D0t = (1/3N) sum_i tr mu_ii^tt / mu0`: self translational mobility relative to the
    /// isolated particle (docs/model.md §2).
    pub dt: f64,
    /// `Dr/D0r = (1/3N) sum_i tr mu_ii^rr / mu0r`.
    pub dr: f64,
    /// `K = (1/3N) sum_ij tr mu_ij^tt / mu0`: mean velocity under equal forces relative to the
    /// isolated particle; in a periodic cube in the zero-volume-flux frame (sedimentation
    /// coefficient), in unbounded fluid the cluster's collective mobility.
    pub k: f64,
    /// `eta_inf/eta0 = 1 + (5/2) phi nu` (periodic only; null at L = 1, which has no stresslet).
    pub eta: Option<f64>,
    /// `nu`: total stresslet response per particle, 1 for an isolated hard sphere (null at L = 1).
    pub viscosity_per_particle: Option<f64>,
    /// `|M x - b| / |b|` of the strain solves.
    pub residual: f64,
    /// Lower bound on the condition number of the multipole matrix.
    pub condition_estimate: f64,
    /// Relative tolerance of the Ewald sums (periodic only).
    pub ewald_tolerance: Option<f64>,
    pub seconds_assembly: f64,
    pub seconds_factor: f64,
    pub seconds_projection: f64,
    /// The 6N x 6N mobility (rows), with `--matrix`: per particle (U, Omega) against (F, T),
    /// tt in 1/(6 pi eta0 b), rr in 1/(8 pi eta0 b^3), tr and rt in 1/(6 pi eta0 b^2).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mobility: Option<Vec<Vec<f64>>>,
    /// With `--hq QMAX`: the hydrodynamic function of this configuration, one entry per shell
    /// of wave vectors `q = 2 pi n / L` of equal `|n|^2` with `0 < |q| b <= QMAX`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub hq: Option<Vec<HqShell>>,
}

/// One shell of `H(q)` of one configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HqShell {
    /// `|n|^2`.
    pub n2: u32,
    /// `|q| b`.
    pub q: f64,
    /// Wave vectors in the shell (`n` and `-n` both counted).
    pub count: u32,
    /// `H(q) = (1/N) sum_ij q^.mu_ij.q^ exp(i q.(R_i - R_j)) / mu0`, averaged over the shell;
    /// `mu0` the isolated particle's translational mobility, so that its self part is `dt`.
    #[serde(rename = "H")]
    pub h: f64,
    /// The distinct part (`i != j`) of `H`.
    #[serde(rename = "H_distinct")]
    pub h_distinct: f64,
    /// `S(q) = |sum_i exp(i q.R_i)|^2 / N`, averaged over the shell.
    #[serde(rename = "S")]
    pub s: f64,
}

/// First-order virial coefficients (`csm virial`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VirialReport {
    pub code_version: String,
    /// The build that wrote it (commit, dirty mark, numerics fingerprint); absent in reports
    /// written before builds were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<crate::service::BuildInfo>,
    pub gamma: f64,
    #[serde(with = "crate::extended_f64")]
    pub y: f64,
    pub order: usize,
    pub extrapolation: String,
    pub lambda_t: f64,
    pub lambda_r: f64,
    pub lambda_k: f64,
}
