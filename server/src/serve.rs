//! Starting and stopping a server: the store opened, the listener bound, the router and the
//! upkeep loop running in the background.

use std::net::SocketAddr;
use std::sync::Arc;

use crate::config::ServerConfig;
use crate::store::{OpenError, Store, StoreError};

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
    #[error(transparent)]
    Open(#[from] OpenError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("the server stopped: {0}")]
    Io(#[from] std::io::Error),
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
        let n = store.requeue_all_leased(crate::time::now_ms()).await?;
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
    let state = crate::http::state::AppState::new(store.clone(), Arc::new(config.clone()));
    let app = crate::http::router::router(state.clone());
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
