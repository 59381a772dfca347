//! The JSON document of `csm single` and of the server's single-particle endpoint.

use serde::{Deserialize, Serialize};

/// One order's scattering coefficients (published normalization of Abade et al. 2012,
/// Appendix A, b = 1; or divided by the hard-sphere values in `normalized`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrderCoefficients {
    pub l: usize,
    #[serde(rename = "A_l0")]
    pub a_l0: f64,
    #[serde(rename = "A_l1")]
    pub a_l1: f64,
    #[serde(rename = "A_l2")]
    pub a_l2: f64,
    #[serde(rename = "B_l2")]
    pub b_l2: f64,
}

/// The single-particle friction operator of one order (basis of docs/multipole-method.md §2,
/// eta0 = 1, b = 1; see §4 there): the symmetric 2x2 block (rho = 0, 2) and the toroidal scalar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Z0Block {
    pub l: usize,
    pub z00: f64,
    pub z02: f64,
    pub z22: f64,
    pub z11: f64,
}

/// SI-unit results for a particle given in metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicalReport {
    pub b_m: f64,
    pub a_m: f64,
    #[serde(with = "crate::extended_f64")]
    pub penetration_depth_m: f64,
    pub eta0_pa_s: f64,
    pub temperature_k: f64,
    /// Translational self-diffusion of the isolated particle, m^2/s.
    #[serde(with = "crate::extended_f64")]
    pub d0t_m2_per_s: f64,
    /// Rotational self-diffusion of the isolated particle, 1/s.
    #[serde(with = "crate::extended_f64")]
    pub d0r_per_s: f64,
    /// `[eta]`, dimensionless (per volume fraction of spheres of radius b).
    pub intrinsic_viscosity: f64,
}

/// Everything `csm single` reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SingleParticleReport {
    pub code_version: String,
    /// The build that wrote it (commit, dirty mark, numerics fingerprint); absent in reports
    /// written before builds were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<crate::service::BuildInfo>,
    /// a/b.
    pub gamma: f64,
    /// kappa b; `"inf"` for an impermeable shell.
    #[serde(with = "crate::extended_f64")]
    pub y: f64,
    pub lmax: usize,
    /// How the coefficients were evaluated (f64 stable form, multiprecision, exact limit).
    pub method: String,
    /// Published normalization, b = 1.
    pub coefficients: Vec<OrderCoefficients>,
    /// Divided by the hard-sphere values of radius b (all 1 for a hard sphere).
    pub normalized: Vec<OrderCoefficients>,
    pub z0_blocks: Vec<Z0Block>,
    /// D0t / D0t of a hard sphere of radius b = (3/2)/A_10; `"inf"` for gamma = y = 0.
    #[serde(with = "crate::extended_f64")]
    pub d0t_ratio: f64,
    /// D0r / D0r of a hard sphere of radius b = 1/A_11; `"inf"` for gamma = y = 0.
    #[serde(with = "crate::extended_f64")]
    pub d0r_ratio: f64,
    /// [eta] = A_20 (hard sphere 5/2).
    pub intrinsic_viscosity: f64,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub physical: Option<PhysicalReport>,
}
