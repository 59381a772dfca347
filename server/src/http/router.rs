//! The routes, their guards and the request span.

use std::sync::atomic::Ordering;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::routing::{get, post};
use tracing::Instrument;

use super::state::AppState;
use super::{auth, batches, estimate, jobs, metrics, openapi, service};
use crate::job::limits::BODY_LIMIT;

/// The whole API.
pub fn router(state: AppState) -> Router {
    let client = Router::new()
        .route("/v1/jobs", post(jobs::submit).get(jobs::list_jobs))
        .route("/v1/jobs/{id}", get(jobs::get_job))
        .route("/v1/jobs/{id}/cancel", post(jobs::cancel_job))
        .route("/v1/jobs/{id}/batches", get(jobs::job_batches))
        .route("/v1/jobs/{id}/configs", get(jobs::job_configs))
        .route("/v1/workers", get(jobs::workers))
        .route("/v1/single-particle", get(jobs::single_particle))
        .route("/v1/estimate", get(estimate::estimate))
        .route("/v1/estimates", post(estimate::estimates))
        .route("/metrics", get(metrics::metrics))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::client_auth,
        ));
    let worker = Router::new()
        .route("/v1/batches/lease", post(batches::lease))
        .route("/v1/batches/{id}/heartbeat", post(batches::heartbeat))
        .route("/v1/batches/{id}/result", post(batches::post_result))
        .route("/v1/batches/{id}/fail", post(batches::fail))
        .route("/v1/batches/{id}/release", post(batches::release))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::worker_auth,
        ));
    Router::new()
        .route("/", get(service::page))
        .route("/healthz", get(service::healthz))
        .route("/v1/openapi.json", get(openapi::serve))
        .merge(client)
        .merge(worker)
        .fallback(service::not_found)
        .method_not_allowed_fallback(service::method_not_allowed)
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .with_state(state)
}

/// One span per request (method and path only: tokens travel in headers and bodies, which are
/// never logged), and the count of 5xx answers for `/metrics`.
async fn observe(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let span = tracing::debug_span!("request", method = %req.method(), path = %req.uri().path());
    let response = next.run(req).instrument(span.clone()).await;
    if response.status().is_server_error() {
        s.metrics.server_errors.fetch_add(1, Ordering::Relaxed);
        span.in_scope(|| tracing::error!(status = response.status().as_u16(), "server error"));
    }
    response
}
