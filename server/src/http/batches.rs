//! The workers' routes: lease, heartbeat, release, fail, post a result.

use std::sync::atomic::Ordering;

use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use csm_shared::service::{
    ApiErrorBody, FailPost, HeartbeatBody, HeartbeatResponse, Lease, LeaseRequest, Recorded,
    Released, ResultAck, ResultPost, TokenBody,
};
use tracing::Instrument;

use super::error::ApiError;
use super::extract::{ApiJson, parse_id};
use super::state::{AppState, FleetKey};
use crate::job::fleet::{LeaseRefusal, check_lease_request};
use crate::store::leases::LeaseBy;
use crate::time::{now_ms, rfc3339};

/// Lease a batch (workers).
///
/// The next pending batch of the oldest job with work, for `lease_seconds` from now;
/// heartbeats extend the lease, and an expired lease is re-queued (three failures or
/// expiries fail the batch and its job). 204: nothing to do, ask again later. Only a worker
/// of the server's protocol and numerics fingerprint is leased to (409 otherwise): values
/// of another build never merge with this server's.
#[utoipa::path(post, path = "/v1/batches/lease", operation_id = "leaseBatch", tag = "workers", security(("workerToken" = [])),
    request_body(content = LeaseRequest, description = "Who asks."),
    responses(
        (status = 200, description = "A batch to solve.", body = Lease),
        (status = 204, description = "Nothing to do."),
        (status = 400, description = "Malformed body or unknown field.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong worker token.", body = ApiErrorBody),
        (status = 409, description = "The worker's build speaks another protocol or has another numerics fingerprint than the server's, or names none (`incompatible_worker`; the message names both builds).", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody),
        (status = 422, description = "`worker` or `host` is empty or longer than 256 bytes, or a field of `build` is empty or longer than 64 bytes.", body = ApiErrorBody)))]
pub(crate) async fn lease(
    State(s): State<AppState>,
    body: Result<ApiJson<LeaseRequest>, ApiError>,
) -> Result<Response, ApiError> {
    let ApiJson(req) = body?;
    if let Err(refused) = check_lease_request(
        &req.worker,
        req.host.as_deref(),
        req.build.as_ref(),
        &s.config.build,
    ) {
        if let LeaseRefusal::Incompatible(why) = &refused {
            tracing::warn!(worker = %req.worker, "{why}");
            s.metrics.leases_refused.fetch_add(1, Ordering::Relaxed);
        }
        return Err(refused.into());
    }
    let by = LeaseBy {
        worker: &req.worker,
        host: req.host.as_deref(),
        build: req.build.as_ref(),
    };
    let Some(l) = s.store.lease(&by, now_ms(), s.lease_ms()).await? else {
        s.heard_from(&req.worker, req.build.as_ref(), None);
        return Ok(StatusCode::NO_CONTENT.into_response());
    };
    s.heard_from(
        &req.worker,
        req.build.as_ref(),
        Some((l.batch_id, l.job_id)),
    );
    s.metrics.batches_leased.fetch_add(1, Ordering::Relaxed);
    let level = l.spec.plan[l.level];
    tracing::info_span!("batch", batch_id = l.batch_id, job_id = l.job_id)
        .in_scope(|| tracing::info!(worker = %req.worker, attempt = l.attempt, n = level.n, order = level.order, first = l.first_index, count = l.count, "batch leased"));
    let reference = s
        .store
        .reference_values(l.job_id, &l.spec, l.level, l.first_index, l.count)
        .await?;
    let lease = Lease {
        batch_id: l.batch_id,
        token: l.token,
        lease_seconds: s.config.lease.as_secs(),
        deadline: rfc3339(l.deadline_ms),
        attempt: l.attempt,
        job_id: l.job_id,
        gamma: l.spec.gamma,
        y: l.spec.y,
        phi: l.spec.phi,
        seed: l.spec.seed,
        level,
        first_index: l.first_index,
        count: l.count,
        ewald_tolerance: l.spec.ewald_tolerance,
        hq_qmax: l.spec.hq_qmax,
        reference,
    };
    Ok(axum::Json(lease).into_response())
}

/// Extend a lease (workers).
///
/// Keeps the lease alive for another `lease_seconds` and records what the worker is doing.
#[utoipa::path(post, path = "/v1/batches/{id}/heartbeat", operation_id = "heartbeat", tag = "workers", security(("workerToken" = [])),
    params(("id" = i64, Path, description = "The batch's id.", minimum = 1)),
    request_body(content = HeartbeatBody, description = "The lease token and the worker's phase."),
    responses(
        (status = 200, description = "Lease extended.", body = HeartbeatResponse),
        (status = 400, description = "Malformed body or unknown field.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong worker token.", body = ApiErrorBody),
        (status = 404, description = "No such batch.", body = ApiErrorBody),
        (status = 409, description = "The lease is no longer this token's.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody)))]
pub(crate) async fn heartbeat(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    body: Result<ApiJson<HeartbeatBody>, ApiError>,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "batch")?;
    let ApiJson(b) = body?;
    let deadline = s
        .store
        .heartbeat(
            id,
            &b.token,
            now_ms(),
            s.lease_ms(),
            b.phase.map(|p| p.as_str()),
        )
        .await?;
    s.heard_about(id, false);
    Ok(axum::Json(HeartbeatResponse {
        deadline: rfc3339(deadline),
        lease_seconds: s.config.lease.as_secs(),
    })
    .into_response())
}

/// Give a batch back (workers).
///
/// The batch is pending again at once, without counting a failure (a worker shutting down).
#[utoipa::path(post, path = "/v1/batches/{id}/release", operation_id = "releaseBatch", tag = "workers", security(("workerToken" = [])),
    params(("id" = i64, Path, description = "The batch's id.", minimum = 1)),
    request_body(content = TokenBody, description = "The lease token."),
    responses(
        (status = 200, description = "Batch re-queued.", body = Released),
        (status = 400, description = "Malformed body or unknown field.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong worker token.", body = ApiErrorBody),
        (status = 404, description = "No such batch.", body = ApiErrorBody),
        (status = 409, description = "The lease is no longer this token's.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody)))]
pub(crate) async fn release(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    body: Result<ApiJson<TokenBody>, ApiError>,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "batch")?;
    let ApiJson(b) = body?;
    s.store.release(id, &b.token, now_ms()).await?;
    tracing::info_span!("batch", batch_id = id).in_scope(|| tracing::info!("batch released"));
    s.heard_about(id, true);
    Ok(axum::Json(Released { released: true }).into_response())
}

/// Report a failed batch (workers).
///
/// Counts one failure of the batch and re-queues it; the third fails the batch for good and
/// its job with it.
#[utoipa::path(post, path = "/v1/batches/{id}/fail", operation_id = "failBatch", tag = "workers", security(("workerToken" = [])),
    params(("id" = i64, Path, description = "The batch's id.", minimum = 1)),
    request_body(content = FailPost, description = "The lease token and what went wrong."),
    responses(
        (status = 200, description = "Failure recorded.", body = Recorded),
        (status = 400, description = "Malformed body or unknown field.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong worker token.", body = ApiErrorBody),
        (status = 404, description = "No such batch.", body = ApiErrorBody),
        (status = 409, description = "The lease is no longer this token's.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody)))]
pub(crate) async fn fail(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    body: Result<ApiJson<FailPost>, ApiError>,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "batch")?;
    let ApiJson(b) = body?;
    let error: String = b.error.chars().take(2000).collect();
    if s.store.fail(id, &b.token, &error, now_ms()).await? {
        s.metrics.batches_failed.fetch_add(1, Ordering::Relaxed);
    }
    tracing::info_span!("batch", batch_id = id)
        .in_scope(|| tracing::warn!(error = %error, "batch failed"));
    s.heard_about(id, true);
    Ok(axum::Json(Recorded { recorded: true }).into_response())
}

/// Post a batch's result (workers).
///
/// Every configuration's values and their partial sums; the server checks the sums against
/// the values and merges them exactly into the level's averages. A repeat of an accepted
/// post is harmless (`duplicate: true`).
#[utoipa::path(post, path = "/v1/batches/{id}/result", operation_id = "postResult", tag = "workers", security(("workerToken" = [])),
    params(("id" = i64, Path, description = "The batch's id.", minimum = 1)),
    request_body(content = ResultPost, description = "The batch's configurations and partial sums."),
    responses(
        (status = 200, description = "Merged, or a harmless repeat.", body = ResultAck),
        (status = 400, description = "Malformed body or unknown field.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong worker token.", body = ApiErrorBody),
        (status = 404, description = "No such batch.", body = ApiErrorBody),
        (status = 409, description = "The lease is no longer this token's.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody),
        (status = 422, description = "The values do not match the batch or their sums.", body = ApiErrorBody)))]
pub(crate) async fn post_result(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    body: Result<ApiJson<ResultPost>, ApiError>,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "batch")?;
    let ApiJson(post) = body?;
    s.heard_about(id, true);
    let span = tracing::info_span!("batch", batch_id = id);
    let ack = s
        .store
        .post_result(id, &post, now_ms())
        .instrument(span.clone())
        .await;
    match &ack {
        Ok((a, by)) if a.accepted => {
            if let Some(by) = by {
                let key = FleetKey::of(&by.worker, by.build.as_ref());
                s.merged_by(&key, by.configurations, by.solve_seconds);
            }
            s.metrics.results_accepted.fetch_add(1, Ordering::Relaxed);
            s.metrics
                .configurations
                .fetch_add(post.configs.len() as u64, Ordering::Relaxed);
            span.in_scope(|| tracing::info!(host = %post.host, configs = post.configs.len(), job_status = a.job_status.as_str(), "result merged"));
        }
        Ok(_) => {
            s.metrics.results_duplicate.fetch_add(1, Ordering::Relaxed);
            span.in_scope(|| tracing::info!("duplicate result ignored"));
        }
        Err(e) => {
            s.metrics.results_rejected.fetch_add(1, Ordering::Relaxed);
            span.in_scope(|| tracing::warn!(error = %e, "result rejected"));
        }
    }
    Ok(axum::Json(ack?.0).into_response())
}
