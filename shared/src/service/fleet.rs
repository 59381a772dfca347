//! Which code computed what: a build's identity (the compatibility handshake of a lease
//! request) and, per job, what each worker contributed.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Version of the worker protocol: the shape of the lease, heartbeat and result bodies. A
/// server leases only to workers of its own protocol (and its own numerics fingerprint).
pub const PROTOCOL_VERSION: u32 = 2;

/// A build of csm: what a worker sends with each lease request, and what a result names.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Eq, Hash)]
#[serde(deny_unknown_fields)]
pub struct BuildInfo {
    /// The crate version (`0.1.0`); 1 to 64 bytes.
    #[schema(min_length = 1, max_length = 64)]
    pub version: String,
    /// The git commit the build was made from (`unknown` without git); 1 to 64 bytes.
    #[schema(min_length = 1, max_length = 64)]
    pub commit: String,
    /// True when the working tree differed from `commit` (tracked files changed).
    pub dirty: bool,
    /// A hash of everything that changes a solved number (the numeric crates' sources and
    /// embedded tables): two builds with the same fingerprint compute the same values; 1 to
    /// 64 bytes.
    #[schema(min_length = 1, max_length = 64)]
    pub numerics: String,
    /// The worker protocol it speaks ([`PROTOCOL_VERSION`]).
    pub protocol: u32,
}

impl BuildInfo {
    /// The commit's first 12 characters, as builds are named to people.
    pub fn short_commit(&self) -> String {
        self.commit.chars().take(12).collect()
    }

    /// `0.1.0 (abc1234, dirty; numerics 0123456789abcdef)`.
    pub fn describe(&self) -> String {
        let commit = self.short_commit();
        format!(
            "{} ({commit}{}; numerics {}; protocol {})",
            self.version,
            if self.dirty { ", dirty" } else { "" },
            self.numerics,
            self.protocol
        )
    }

    /// Why a worker of build `worker` may not compute for a server of build `self`, if it may
    /// not: another protocol or another numerics fingerprint. The crate version and commit
    /// alone do not matter (a change to the docs or the server does not change the numbers).
    pub fn incompatibility(&self, worker: &BuildInfo) -> Option<String> {
        let why = if worker.protocol != self.protocol {
            "it speaks another worker protocol"
        } else if worker.numerics != self.numerics {
            "its numerics differ (it would merge values the server's code does not compute)"
        } else {
            return None;
        };
        Some(format!(
            "worker build {} is incompatible with server build {}: {why}; run a worker built from the server's commit",
            worker.describe(),
            self.describe()
        ))
    }
}

/// What one worker contributed to a job: its leases, by how they ended, and what it merged.
/// A worker's lease loops are named `NAME/K`; they are counted together under `NAME`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct WorkerContribution {
    /// The worker's name (`host:pid` unless it was given one).
    pub worker: String,
    /// The host it posted from (as it reported it), when it posted.
    pub host: Option<String>,
    /// Its build (`null`: a lease from before builds were recorded).
    pub build: Option<BuildInfo>,
    /// Batches it computed that were merged.
    pub batches: u64,
    /// Configurations in them.
    pub configurations: u64,
    /// Solver seconds of those configurations (the workers' own clocks).
    pub solve_seconds: f64,
    /// Leases of this worker that did not end merged: `released + failed + expired +
    /// canceled`.
    pub retries: u64,
    /// Leases it gave back (stopping).
    pub released: u64,
    /// Leases it reported failed.
    pub failed: u64,
    /// Leases that expired without a heartbeat (the worker died or its link was cut).
    pub expired: u64,
    /// Leases closed because the job failed or was canceled.
    pub canceled: u64,
    /// Result posts refused because the lease was no longer its own (late, after expiry).
    pub stale_posts: u64,
}
