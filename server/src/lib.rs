//! The csm job service: an axum HTTP API over a SQLite job store.
//!
//! Clients submit jobs (`POST /v1/jobs`: a parameter set and a plan of levels of theory) and
//! read them back (`GET /v1/jobs/{id}`); workers lease batches of configurations
//! (`POST /v1/batches/lease`), keep them with heartbeats, and post per-configuration
//! observables, which the server merges exactly (Chan) into per-level means and standard
//! errors. The store is the only state: a server killed at any instant and restarted on the
//! same file loses nothing but the leases that expire meanwhile, which are handed out again.
//!
//! The one concurrency invariant: every change of a batch's state is a single SQL statement or
//! a `BEGIN IMMEDIATE` transaction that checks the lease token it was given, so a batch is
//! merged at most once whatever the interleaving of workers, retries and upkeep.

pub mod api;
pub mod error;
pub mod openapi;
pub mod page;
pub mod plan;
pub mod planner;
pub mod result;
pub mod store;
pub mod time;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

pub use error::ApiError;
pub use store::Store;

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(
        "refusing to listen on {0}, which is not a loopback address, without both a client token and a worker token (set CSM_CLIENT_TOKEN and CSM_WORKER_TOKEN or pass --client-token and --worker-token)"
    )]
    InsecureListen(SocketAddr),
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot open the job store: {0}")]
    Store(#[from] sqlx::Error),
    #[error("cannot migrate the job store: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("the job store failed: {0}")]
    Api(#[from] ApiError),
    #[error("the server stopped: {0}")]
    Io(#[from] std::io::Error),
    #[error("cannot back up the job store: {0}")]
    Backup(String),
}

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
        }
    }
}

/// A running server.
pub struct Running {
    /// The address actually bound (port 0 resolved).
    pub addr: SocketAddr,
    pub store: Store,
    stop: tokio::sync::watch::Sender<bool>,
    serve: tokio::task::JoinHandle<std::io::Result<()>>,
    upkeep: tokio::task::JoinHandle<()>,
}

impl Running {
    /// Stops accepting, finishes the requests in flight, and closes the store.
    pub async fn shutdown(self) -> Result<(), ServeError> {
        let _ = self.stop.send(true);
        let served = self
            .serve
            .await
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        self.upkeep.abort();
        let _ = self.upkeep.await;
        self.store.close().await;
        Ok(served?)
    }
}

/// Opens the store, binds `config.listen` and serves in the background.
pub async fn start(config: ServerConfig) -> Result<Running, ServeError> {
    if !config.listen.ip().is_loopback()
        && (config.client_token.is_none() || config.worker_token.is_none())
    {
        return Err(ServeError::InsecureListen(config.listen));
    }
    let store = Store::open(&config.db).await?;
    if config.requeue_on_start {
        let n = store.requeue_all_leased().await?;
        if n > 0 {
            tracing::info!(batches = n, "re-queued the leases of a previous run");
        }
    }
    let listener = tokio::net::TcpListener::bind(config.listen)
        .await
        .map_err(|source| ServeError::Bind {
            addr: config.listen,
            source,
        })?;
    let addr = listener.local_addr()?;
    let state = api::AppState::new(store.clone(), Arc::new(config.clone()));
    let app = api::router(state.clone());
    let (stop, mut stopped) = tokio::sync::watch::channel(false);
    let mut stopped2 = stopped.clone();
    let serve = tokio::spawn(async move {
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                let _ = stopped.wait_for(|s| *s).await;
            })
            .await
    });
    let upkeep_state = state.clone();
    let interval = config.upkeep_interval;
    let upkeep = tokio::spawn(async move {
        let mut tick = tokio::time::interval(interval);
        loop {
            tokio::select! {
                _ = tick.tick() => upkeep_state.upkeep().await,
                _ = async { let _ = stopped2.wait_for(|s| *s).await; } => break,
            }
        }
    });
    tracing::info!(%addr, db = %config.db.display(), "csm server listening");
    Ok(Running {
        addr,
        store,
        stop,
        serve,
        upkeep,
    })
}
