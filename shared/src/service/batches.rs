//! The batch protocol between the server and its workers: lease, heartbeat, release, fail,
//! result.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::fleet::BuildInfo;
use super::plan::{JobStatus, LevelSpec};
use super::stats::{ConfigObservables, Partial};

// ---------------------------------------------------------------------------------------------
// Worker protocol.

/// `POST /v1/batches/lease`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// Who asks (host name and process id), recorded with the lease; 1 to 256 bytes.
    #[schema(min_length = 1, max_length = 256)]
    pub worker: String,
    /// The machine it runs on (recorded with the lease); 1 to 256 bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false, min_length = 1, max_length = 256)]
    pub host: Option<String>,
    /// The worker's build. The server leases only to a build of its own protocol and numerics
    /// fingerprint and answers 409 (`incompatible_worker`, naming both builds) otherwise; a
    /// request without it comes from a worker older than the handshake and is refused the
    /// same way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub build: Option<BuildInfo>,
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
