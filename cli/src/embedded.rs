//! The embedded service: a server on a local SQLite file and local workers, in this process,
//! for `csm run` and `csm atlas build` without `--server`.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use csm_worker::WorkerOptions;

/// The machine's cores: the default number of solver threads.
pub(crate) fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The async runtime of a server in this process (two threads: it only routes requests).
pub(crate) fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// A running embedded service; [`Embedded::stop`] ends its workers and server.
pub struct Embedded {
    pub url: String,
    /// Raised by SIGINT/SIGTERM: callers stop following their jobs when it rises.
    pub stop: Arc<AtomicBool>,
    done: Arc<AtomicBool>,
    watcher: JoinHandle<()>,
    workers: JoinHandle<()>,
    rt: tokio::runtime::Runtime,
    running: csm_server::Running,
}

impl Embedded {
    /// Starts a server on `db` (batches left leased by an earlier process are queued again)
    /// and local workers with `threads` solver threads.
    pub fn start(db: &Path, threads: usize) -> Result<Embedded> {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global();
        let rt = runtime()?;
        let mut config = csm_server::ServerConfig::new(
            "127.0.0.1:0".parse().expect("literal address"),
            db.into(),
        );
        config.requeue_on_start = true;
        let running = rt
            .block_on(csm_server::start(config))
            .with_context(|| format!("starting the embedded server on {}", db.display()))?;
        let url = format!("http://{}", running.addr);
        let stop = csm_worker::stop_on_signals()?;
        let done = Arc::new(AtomicBool::new(false));
        let mut options = WorkerOptions::new(&url, None, threads);
        options.poll = Duration::from_millis(100);
        let worker_stop = Arc::new(AtomicBool::new(false));
        let ws = Arc::clone(&worker_stop);
        let (st, dn) = (Arc::clone(&stop), Arc::clone(&done));
        let watcher = std::thread::spawn(move || {
            while !st.load(Ordering::Relaxed) && !dn.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
            }
            ws.store(true, Ordering::Relaxed);
        });
        let workers = std::thread::spawn(move || {
            let _ = csm_worker::run(&options, worker_stop);
        });
        Ok(Embedded {
            url,
            stop,
            done,
            watcher,
            workers,
            rt,
            running,
        })
    }

    /// Stops the workers (a batch in progress is released) and the server.
    pub fn stop(self) {
        self.done.store(true, Ordering::Relaxed);
        let _ = self.watcher.join();
        let _ = self.workers.join();
        let _ = self.rt.block_on(self.running.shutdown());
    }
}
