//! Settings of one server.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use csm_shared::service::BuildInfo;

/// Settings of one server.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    pub listen: SocketAddr,
    pub db: PathBuf,
    /// Bearer token of clients (jobs, metrics); `None`: open (loopback only).
    pub client_token: Option<String>,
    /// Bearer token of workers (batches); `None`: open (loopback only).
    pub worker_token: Option<String>,
    /// Lease length; heartbeats extend it by as much.
    pub lease: Duration,
    /// How often expired leases are looked for.
    pub upkeep_interval: Duration,
    /// Re-queue every leased batch at start-up (for a local run that owns its store: its
    /// previous workers are gone).
    pub requeue_on_start: bool,
    /// The build workers must match to be leased to: this binary's
    /// ([`csm_provenance::this_build`]); a test may pose as another build to see workers
    /// refused.
    pub build: BuildInfo,
    /// The atlas answering `/v1/estimate` and target jobs it meets (`None`: the embedded
    /// atlas of record).
    pub atlas: Option<std::sync::Arc<csm_atlas::Atlas>>,
}

impl ServerConfig {
    pub fn new(listen: SocketAddr, db: PathBuf) -> ServerConfig {
        ServerConfig {
            listen,
            db,
            client_token: None,
            worker_token: None,
            lease: Duration::from_secs(60),
            upkeep_interval: Duration::from_secs(1),
            requeue_on_start: false,
            build: csm_provenance::this_build(),
            atlas: None,
        }
    }
}
