//! The csm job service: an axum HTTP API over a SQLite job store.
//!
//! Clients submit jobs (`POST /v1/jobs`: a parameter set and a plan of levels of theory) and
//! read them back (`GET /v1/jobs/{id}`); workers lease batches of configurations
//! (`POST /v1/batches/lease`), keep them with heartbeats, and post per-configuration
//! observables, which the server merges exactly (Chan) into per-level means and standard
//! errors. The store is the only state: a server killed at any instant and restarted on the
//! same file loses nothing but the leases that expire meanwhile, which are handed out again.
//!
//! Three layers, arrows one way: [`http`] (routes, extractors, auth, metrics, the API
//! document) calls [`store`] (SQL only) and [`job`] (pure: requests, planner, rounds,
//! results; no SQL, no HTTP); [`store`] calls [`job`]; [`job`] calls neither.
//!
//! The one concurrency invariant: every change of a batch's state is a single SQL statement or
//! a `BEGIN IMMEDIATE` transaction that checks the lease token it was given, so a batch is
//! merged at most once whatever the interleaving of workers, retries and upkeep.

pub mod config;
pub mod http;
pub mod job;
pub mod serve;
pub mod store;
pub mod time;

pub use config::ServerConfig;
pub use http::error::ApiError;
pub use serve::{Running, ServeError, start};
pub use store::{Store, StoreError};
