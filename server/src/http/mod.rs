//! The HTTP layer: router, state, auth, metrics, extractors, handlers and the OpenAPI
//! document. It parses and answers; what a job is comes from [`crate::job`] and what is stored
//! from [`crate::store`] (arrows run http -> store -> job and http -> job, never back).
//! Request bodies go through [`extract::ApiJson`], which reports the path of the offending
//! field for any malformed, mistyped or unknown field; query strings and path ids are parsed
//! by hand for the same reason.

mod auth;
mod batches;
pub mod error;
mod estimate;
pub mod extract;
mod jobs;
mod metrics;
pub mod openapi;
pub mod page;
pub mod router;
mod service;
pub mod state;
