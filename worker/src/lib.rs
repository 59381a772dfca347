//! The csm worker: leases a batch (a few configurations of one level) from the server, has
//! `csm_compute::LevelJob` solve its configurations, and posts the per-configuration
//! observables with their partial sums. A heartbeat thread keeps the lease while the batch
//! runs; a lost lease (409) abandons the batch, since someone else now owns it. `csm work` is
//! its command line.
//!
//! Stopping: when the `stop` flag rises (SIGTERM), each loop finishes the configuration in
//! progress, releases its batch to the server (no failure counted) and returns.
//!
//! Modules: [`protocol`] (the lease loop, heartbeats, retries, release and failure reports),
//! [`backoff`] (the jittered, capped back-off of the retries and the one-line outage log),
//! [`options`] (a worker process's settings), [`fault_hooks`] (fault injection for the
//! reliability tests, compiled only with the `fault-hooks` feature).

pub mod backoff;
pub mod fault_hooks;
pub mod nap;
pub mod options;
pub mod protocol;

pub use backoff::{Backoff, Link};
pub use fault_hooks::FaultHooks;
pub use options::{WorkerOptions, hostname};
pub use protocol::{WorkerError, WorkerReport, run, stop_on_signals};
