//! The atlas's answers on the wire: `GET /v1/estimate` (one state point) and
//! `POST /v1/estimates` (many), and a job answered from the atlas.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The atlas's estimate at one state point: per coefficient the interpolated value and its
/// error, the nodes it was interpolated from, and, with a target, whether a job is needed.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AtlasEstimate {
    /// gamma = a/b, as asked.
    pub gamma: f64,
    /// y = kappa b, as asked (`"inf"`: impermeable shell).
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// Volume fraction at the outer radius b, as asked.
    pub phi: f64,
    /// Per coefficient (`dt` = Dt/D0t, `dr` = Dr/D0r, `k` = K, `eta` = eta_inf/eta0, each
    /// normalized as in a job's result).
    pub coefficients: BTreeMap<String, AtlasValue>,
    /// Whether `phi` lies beyond the atlas's densest nodes (`atlas.phi_max` to
    /// `atlas.extrapolates_to`), where the answer is an extrapolation in phi: Dt, Dr and
    /// eta_inf only (no K), each with an `extrapolation_error`. Such an answer is a preview
    /// and never stands in for a job (`job_needed` is true with any target).
    #[serde(default)]
    pub extrapolated: bool,
    /// With a target: whether some coefficient's relative total error exceeds it, or the
    /// answer is extrapolated, so that a job must compute the point (absent without a target).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub job_needed: Option<bool>,
    /// The nodes interpolated from, largest weight first (the weights of a coefficient's value
    /// are these; they sum to 1). K interpolates its nodes' values smoothed over each volume
    /// fraction's layer, so every node of the layers named here enters K's answer
    /// (docs/atlas.md §2).
    pub nodes: Vec<AtlasNodeWeight>,
    /// Which atlas answered.
    pub atlas: AtlasInfo,
}

/// One coefficient of an atlas estimate. `total = sqrt(node_error^2 +
/// interpolation_error^2 + extrapolation_error^2)`, absolute.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AtlasValue {
    /// The interpolated value.
    pub value: f64,
    /// The total error (absolute).
    pub total: f64,
    /// The nodes' total errors carried through the interpolation weights: in quadrature (the
    /// nodes' seeds are independent), but linearly for K, whose smoothed nodes share a fit.
    pub node_error: f64,
    /// The interpolation error measured by leaving nodes out (docs/atlas.md).
    pub interpolation_error: f64,
    /// Beyond the densest nodes only: the error taken for extrapolating in phi, the size of
    /// the extrapolation's step from the densest layer (docs/atlas.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub extrapolation_error: Option<f64>,
    /// With a target: the target this coefficient is judged against (relative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub target: Option<f64>,
    /// With a target: whether `total <= target |value|`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub met: Option<bool>,
}

impl AtlasValue {
    /// Whether an independent value with its own absolute total error agrees with this
    /// answer: `|value - self.value| <= sqrt(total^2 + self.total^2)`. The rule of the
    /// held-out validation and of the atlas's rows in `csm models`.
    pub fn agrees_with(&self, value: f64, total: f64) -> bool {
        (self.value - value).abs() <= self.total.hypot(total)
    }
}

/// The bound on the atlas's relative deviation from a held-out job that its validation asks
/// at every point (issue 28): 2 % for K, whose nodes are good to about 1 %, 1 % for the
/// others.
pub fn held_out_bound(coefficient: &str) -> f64 {
    if coefficient == "k" { 0.02 } else { 0.01 }
}

/// A node of the atlas and its weight in an estimate.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AtlasNodeWeight {
    /// The node's gamma = a/b.
    pub gamma: f64,
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// The node's volume fraction (0: the exact dilute limit, every coefficient 1).
    pub phi: f64,
    /// Interpolation weight (may be negative: the interpolation in phi is cubic).
    pub weight: f64,
}

/// Which atlas: its size, what its nodes were computed at, and when.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AtlasInfo {
    /// Nodes in the atlas (exact ones included).
    pub nodes: usize,
    /// The largest volume fraction of its nodes: it interpolates in `[0, phi_max]`.
    pub phi_max: f64,
    /// The largest volume fraction it answers: beyond `phi_max` it extrapolates (equal to
    /// `phi_max` when it has too few node layers to measure an extrapolation).
    #[serde(default)]
    pub extrapolates_to: f64,
    /// Per coefficient, the loosest target its node jobs below the dense band were run at
    /// (relative total error; nodes at small phi ran some coefficients stricter: the atlas
    /// file records each node's).
    pub node_targets: BTreeMap<String, f64>,
    /// Where its dense band starts, if it has one: the nodes from this volume fraction on ran
    /// at the looser `dense_node_targets`, and an answer at or below the densest layer before
    /// it never reads them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub dense_from: Option<f64>,
    /// Per coefficient, the loosest target of the dense band's node jobs (empty without one).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub dense_node_targets: BTreeMap<String, f64>,
    /// The commits of the server builds its node jobs ran under (12 characters each;
    /// comma-separated, in node order, when the atlas was built over several builds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub commit: Option<String>,
    /// When the atlas file was written (RFC 3339, UTC).
    pub written_at: String,
}

/// One state point of `POST /v1/estimates`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimatePoint {
    /// gamma = a/b in [0, 1].
    pub gamma: f64,
    /// y = kappa b in [0, inf] (`"inf"`: impermeable shell).
    #[serde(with = "crate::extended_f64")]
    #[schema(schema_with = crate::schema::y)]
    pub y: f64,
    /// Volume fraction at the outer radius b.
    pub phi: f64,
}

/// `POST /v1/estimates`: many state points at once (a fit over a series).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimateRequest {
    /// The state points, at most 10 000.
    pub points: Vec<EstimatePoint>,
    /// Relative total error a job would be run for (judges `job_needed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub target: Option<f64>,
}

/// The answer of `POST /v1/estimates`, in the order of the points.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimateList {
    /// One estimate per point, in the order of the request.
    pub estimates: Vec<AtlasEstimate>,
}

/// Most points of one `POST /v1/estimates`.
pub const MAX_ESTIMATE_POINTS: usize = 10_000;
