//! Routes, extractors and handlers. Request bodies go through [`ApiJson`], which reports the
//! path of the offending field for any malformed, mistyped or unknown field; query strings
//! and path ids are parsed by hand for the same reason.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::PathRejection;
use axum::extract::{DefaultBodyLimit, FromRequest, Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use csm_shared::service::{
    ApiErrorBody, BatchView, Estimate, FailPost, Health, HeartbeatBody, HeartbeatResponse, JobList,
    JobRequest, JobStatus, JobView, Lease, LeaseRequest, LevelConfigs, Recorded, Released,
    ResultAck, ResultPost, SiValues, SingleParticleAnswer, SubmitResponse, TokenBody, WorkerList,
    WorkerSeen,
};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;
use subtle::ConstantTimeEq;
use tracing::Instrument;

use crate::ServerConfig;
use crate::error::ApiError;
use crate::store::Store;
use crate::time::{now_ms, rfc3339};

/// Largest request body accepted (a result post of 1000 configurations is about 250 kB).
pub const BODY_LIMIT: usize = 1 << 20;

/// Counters since start-up, for `/metrics`.
#[derive(Default)]
pub struct Metrics {
    pub batches_leased: AtomicU64,
    pub batches_expired: AtomicU64,
    pub batches_failed: AtomicU64,
    pub results_accepted: AtomicU64,
    pub results_duplicate: AtomicU64,
    pub results_rejected: AtomicU64,
    pub configurations: AtomicU64,
    pub jobs_submitted: AtomicU64,
    /// Responses with a 5xx status (the store failed, e.g. stayed busy past its timeout): load
    /// and fuzz runs require zero.
    pub server_errors: AtomicU64,
}

#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub config: Arc<ServerConfig>,
    pub metrics: Arc<Metrics>,
    workers: Arc<Mutex<HashMap<String, Heard>>>,
    started_ms: i64,
}

/// When a worker last called, and the batch it held then.
#[derive(Clone, Copy)]
struct Heard {
    at_ms: i64,
    batch: Option<(i64, i64)>,
}

/// How far back `GET /v1/workers` looks.
pub const WORKER_WINDOW_MS: i64 = 60_000;

/// Workers not heard from for this long are forgotten (bounds the table).
const WORKER_FORGET_MS: i64 = 10 * WORKER_WINDOW_MS;

impl AppState {
    pub fn new(store: Store, config: Arc<ServerConfig>) -> AppState {
        AppState {
            store,
            config,
            metrics: Arc::new(Metrics::default()),
            workers: Arc::default(),
            started_ms: now_ms(),
        }
    }

    /// Records a lease request: the worker is idle (`None`) or holds `(batch, job)`.
    fn heard_from(&self, worker: &str, batch: Option<(i64, i64)>) {
        let now = now_ms();
        let mut w = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        w.retain(|_, h| now - h.at_ms < WORKER_FORGET_MS);
        w.insert(worker.to_string(), Heard { at_ms: now, batch });
    }

    /// Records a call about a leased batch by whichever worker holds it; `done`: the batch
    /// leaves that worker (result, failure, release).
    fn heard_about(&self, batch_id: i64, done: bool) {
        let now = now_ms();
        let mut w = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(h) = w
            .values_mut()
            .find(|h| h.batch.is_some_and(|(b, _)| b == batch_id))
        {
            h.at_ms = now;
            if done {
                h.batch = None;
            }
        }
    }

    /// The workers heard from in the last `WORKER_WINDOW_MS`, most recent first.
    fn workers_seen(&self) -> Vec<WorkerSeen> {
        let now = now_ms();
        let w = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        let mut seen: Vec<(&String, &Heard)> = w
            .iter()
            .filter(|(_, h)| now - h.at_ms < WORKER_WINDOW_MS)
            .collect();
        seen.sort_by_key(|(name, h)| (std::cmp::Reverse(h.at_ms), (*name).clone()));
        seen.into_iter()
            .map(|(name, h)| WorkerSeen {
                worker: name.clone(),
                last_seen: rfc3339(h.at_ms),
                seconds_ago: (now - h.at_ms).max(0) as f64 / 1000.0,
                batch_id: h.batch.map(|(b, _)| b),
                job_id: h.batch.map(|(_, j)| j),
            })
            .collect()
    }

    fn lease_ms(&self) -> i64 {
        self.config.lease.as_millis() as i64
    }

    /// Re-queues expired leases (called by the upkeep loop).
    pub async fn upkeep(&self) {
        match self.store.requeue_expired(now_ms()).await {
            Ok(up) => {
                if up.requeued + up.failed > 0 {
                    tracing::warn!(requeued = up.requeued, failed = up.failed, "expired leases");
                }
                self.metrics
                    .batches_expired
                    .fetch_add(up.requeued + up.failed, Ordering::Relaxed);
                self.metrics
                    .batches_failed
                    .fetch_add(up.failed, Ordering::Relaxed);
            }
            Err(e) => tracing::error!(error = %e, "upkeep failed"),
        }
    }
}

/// The whole API.
pub fn router(state: AppState) -> Router {
    let client = Router::new()
        .route("/v1/jobs", post(submit).get(list_jobs))
        .route("/v1/jobs/{id}", get(get_job))
        .route("/v1/jobs/{id}/cancel", post(cancel_job))
        .route("/v1/jobs/{id}/batches", get(job_batches))
        .route("/v1/jobs/{id}/configs", get(job_configs))
        .route("/v1/workers", get(workers))
        .route("/v1/single-particle", get(single_particle))
        .route("/metrics", get(metrics))
        .route_layer(middleware::from_fn_with_state(state.clone(), client_auth));
    let worker = Router::new()
        .route("/v1/batches/lease", post(lease))
        .route("/v1/batches/{id}/heartbeat", post(heartbeat))
        .route("/v1/batches/{id}/result", post(post_result))
        .route("/v1/batches/{id}/fail", post(fail))
        .route("/v1/batches/{id}/release", post(release))
        .route_layer(middleware::from_fn_with_state(state.clone(), worker_auth));
    Router::new()
        .route("/", get(page))
        .route("/healthz", get(healthz))
        .route("/v1/openapi.json", get(openapi))
        .merge(client)
        .merge(worker)
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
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

// ---------------------------------------------------------------------------------------------
// Extractors.

/// A JSON body whose errors name the field: `plan[0].n`, `colour` (unknown), ...
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Serialize> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let bytes = Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::TooLarge(BODY_LIMIT)
            } else {
                ApiError::BadRequest {
                    code: "unreadable_body",
                    field: None,
                    message: e.body_text(),
                }
            }
        })?;
        parse_json(&bytes).map(ApiJson)
    }
}

/// What the first character of a JSON document says it is.
fn json_kind(bytes: &[u8]) -> Option<&'static str> {
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace())?;
    Some(match first {
        b'{' => "an object",
        b'[' => "an array",
        b'"' => "a string",
        b't' | b'f' => "a boolean",
        b'n' => "null",
        b'-' | b'0'..=b'9' => "a number",
        _ => "not JSON",
    })
}

/// A serde message in the user's terms: `invalid type: floating point `2.5`, expected u32`
/// becomes `expected a non-negative integer, got 2.5`; no Rust or serde type names.
fn user_words(message: &str) -> String {
    // serde_json appends the position: keep it, in words, after the rest.
    let (message, at) = match message.rfind(" at line ") {
        Some(i) => {
            let place = message[i + " at ".len()..].replacen(" column", ", column", 1);
            (&message[..i], format!(" ({place})"))
        }
        None => (message, String::new()),
    };
    format!("{}{at}", user_words_plain(message))
}

fn user_words_plain(message: &str) -> String {
    if message.contains("untagged enum") {
        return "expected a number or \"inf\"".to_string();
    }
    let expected = |e: &str| -> String {
        let e = e.trim();
        match e {
            "u8" | "u16" | "u32" | "u64" | "usize" => "a non-negative integer".to_string(),
            "i8" | "i16" | "i32" | "i64" | "isize" => "an integer".to_string(),
            "f32" | "f64" => "a number".to_string(),
            "a boolean" | "bool" => "true or false".to_string(),
            _ if e.starts_with("struct ") => "an object".to_string(),
            _ if e.starts_with("a sequence") => "an array".to_string(),
            _ => e.to_string(),
        }
    };
    let got = |u: &str| -> String {
        let u = u.trim();
        let inner = || u.split('`').nth(1).unwrap_or(u).to_string();
        if u.starts_with("floating point") || u.starts_with("integer") {
            inner()
        } else if let Some(rest) = u.strip_prefix("string ") {
            format!("the string {rest}")
        } else if u.starts_with("boolean") {
            inner()
        } else if u == "sequence" {
            "an array".to_string()
        } else if u == "map" {
            "an object".to_string()
        } else if u == "unit value" || u == "null" {
            "null".to_string()
        } else {
            u.to_string()
        }
    };
    for prefix in ["invalid type: ", "invalid value: "] {
        if let Some(rest) = message.strip_prefix(prefix)
            && let Some((u, e)) = rest.split_once(", expected ")
        {
            return format!("expected {}, got {}", expected(e), got(u));
        }
    }
    if let Some(rest) = message.strip_prefix("invalid length ")
        && let Some((_, e)) = rest.split_once(", expected ")
    {
        return format!("expected {}", expected(e));
    }
    message.to_string()
}

/// The body as sent against the same body as understood (`canonical`, the parsed value written
/// back): refuses an array where an object belongs (serde would take a struct's fields in
/// order) and `null` for a field that has no null (serde would take it as absent).
fn check_shape(sent: &Value, canonical: &Value, path: &str) -> Result<(), ApiError> {
    let name = |key: &str| {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    };
    match (sent, canonical) {
        (Value::Array(_), Value::Object(_)) => Err(ApiError::BadRequest {
            code: "invalid_type",
            field: Some(if path.is_empty() {
                "body".into()
            } else {
                path.into()
            }),
            message: format!(
                "{}: expected an object with named fields, got an array",
                if path.is_empty() { "body" } else { path }
            ),
        }),
        (Value::Object(sent), Value::Object(canonical)) => {
            for (key, value) in sent {
                match canonical.get(key) {
                    Some(c) => check_shape(value, c, &name(key))?,
                    None if value.is_null() => {
                        let field = name(key);
                        return Err(ApiError::BadRequest {
                            code: "invalid_type",
                            field: Some(field.clone()),
                            message: format!(
                                "{field}: null is not a value here; leave the field out for its default"
                            ),
                        });
                    }
                    None => {}
                }
            }
            Ok(())
        }
        (Value::Array(sent), Value::Array(canonical)) => {
            for (i, (s, c)) in sent.iter().zip(canonical).enumerate() {
                check_shape(s, c, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// Parses a JSON object body, naming the field at fault in any error, in the user's words.
pub fn parse_json<T: DeserializeOwned + Serialize>(bytes: &[u8]) -> Result<T, ApiError> {
    match json_kind(bytes) {
        Some("an object") => {}
        Some("not JSON") => {
            return Err(ApiError::BadRequest {
                code: "malformed_json",
                field: None,
                message: "the body is not valid JSON".to_string(),
            });
        }
        kind => {
            return Err(ApiError::BadRequest {
                code: "invalid_type",
                field: Some("body".to_string()),
                message: format!(
                    "the body must be a JSON object, got {}",
                    kind.unwrap_or("nothing")
                ),
            });
        }
    }
    let parsed: T = parse_typed(bytes)?;
    // Well-formed JSON by now: compare what was sent with what was understood.
    let sent: Value = serde_json::from_slice(bytes).map_err(|e| ApiError::BadRequest {
        code: "malformed_json",
        field: None,
        message: format!("the body is not valid JSON: {e}"),
    })?;
    let canonical = serde_json::to_value(&parsed).map_err(|e| ApiError::BadRequest {
        code: "invalid_type",
        field: None,
        message: format!("the body cannot be represented: {e}"),
    })?;
    check_shape(&sent, &canonical, "")?;
    Ok(parsed)
}

fn parse_typed<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: Result<T, _> = serde_path_to_error::deserialize(&mut de);
    if value.is_ok() {
        de.end().map_err(|e| ApiError::BadRequest {
            code: "malformed_json",
            field: None,
            message: format!("the body is not valid JSON: {e}"),
        })?;
    }
    value.map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let message = inner.to_string();
        let named = |after: &str| {
            message
                .split(after)
                .nth(1)
                .and_then(|r| r.split('`').next())
                .map(str::to_string)
        };
        let prefix = if path == "." {
            String::new()
        } else {
            format!("{path}.")
        };
        match inner.classify() {
            serde_json::error::Category::Syntax
            | serde_json::error::Category::Eof
            | serde_json::error::Category::Io => ApiError::BadRequest {
                code: "malformed_json",
                // Where the text breaks off there is no field to name yet.
                field: (path != "." && !path.contains('?')).then_some(path),
                message: format!("the body is not valid JSON: {message}"),
            },
            serde_json::error::Category::Data => {
                if let Some(f) = named("unknown field `") {
                    let field = if path.ends_with(&f) {
                        path
                    } else {
                        format!("{prefix}{f}")
                    };
                    ApiError::BadRequest {
                        code: "unknown_field",
                        // serde's words here name the accepted fields.
                        message: format!("{field}: {message}"),
                        field: Some(field),
                    }
                } else if let Some(f) = named("missing field `") {
                    let field = format!("{prefix}{f}");
                    ApiError::BadRequest {
                        code: "missing_field",
                        message: format!("{field}: missing (required)"),
                        field: Some(field),
                    }
                } else if let Some(f) = named("duplicate field `") {
                    // serde reports a repeated key at the enclosing object's path: name the key.
                    let field = format!("{prefix}{f}");
                    ApiError::BadRequest {
                        code: "duplicate_field",
                        message: format!("{field}: given twice"),
                        field: Some(field),
                    }
                } else {
                    let field = if path == "." {
                        "body".to_string()
                    } else {
                        path.clone()
                    };
                    let message = format!("{field}: {}", user_words(&message));
                    ApiError::BadRequest {
                        code: "invalid_type",
                        field: Some(field),
                        message,
                    }
                }
            }
        }
    })
}

fn parse_id(path: Result<Path<String>, PathRejection>, what: &str) -> Result<i64, ApiError> {
    let Path(raw) = path.map_err(|e| ApiError::BadRequest {
        code: "invalid_path",
        field: Some("id".into()),
        message: e.body_text(),
    })?;
    raw.parse::<i64>()
        .ok()
        .filter(|v| *v > 0)
        .ok_or_else(|| ApiError::NotFound(format!("no {what} {raw:?} (ids are positive integers)")))
}

type Params = Result<Query<Vec<(String, String)>>, axum::extract::rejection::QueryRejection>;

/// The query parameters, each at most once (a repeated one is refused, not overwritten).
fn params(q: Params, allowed: &[&str]) -> Result<HashMap<String, String>, ApiError> {
    let Query(pairs) = q.map_err(|e| ApiError::BadRequest {
        code: "invalid_query",
        field: None,
        message: e.body_text(),
    })?;
    let mut map = HashMap::new();
    for (k, v) in pairs {
        if map.contains_key(&k) {
            return Err(ApiError::BadRequest {
                code: "duplicate_field",
                message: format!(
                    "query parameter {k:?} given twice; give it once (status takes a comma-separated list)"
                ),
                field: Some(k),
            });
        }
        map.insert(k, v);
    }
    if let Some(k) = map.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(ApiError::BadRequest {
            code: "unknown_field",
            field: Some(k.clone()),
            message: format!("unknown query parameter {k:?}; expected one of {allowed:?}"),
        });
    }
    Ok(map)
}

fn number(map: &HashMap<String, String>, name: &str) -> Result<Option<f64>, ApiError> {
    map.get(name)
        .map(|s| {
            if s == "inf" {
                return Ok(f64::INFINITY);
            }
            s.parse::<f64>()
                .ok()
                .filter(|v| !v.is_nan())
                .ok_or_else(|| {
                    ApiError::invalid(name, format!("{name} must be a number (or inf), got {s:?}"))
                })
        })
        .transpose()
}

// ---------------------------------------------------------------------------------------------
// Auth.

fn check_token(expected: Option<&str>, headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(expected) = expected else {
        return Ok(());
    };
    let got = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .unwrap_or("");
    if bool::from(got.as_bytes().ct_eq(expected.as_bytes())) {
        Ok(())
    } else {
        Err(ApiError::Unauthorized)
    }
}

async fn client_auth(State(s): State<AppState>, req: Request, next: Next) -> Response {
    match check_token(s.config.client_token.as_deref(), req.headers()) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

async fn worker_auth(State(s): State<AppState>, req: Request, next: Next) -> Response {
    match check_token(s.config.worker_token.as_deref(), req.headers()) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

// ---------------------------------------------------------------------------------------------
// Handlers.

async fn not_found() -> ApiError {
    ApiError::NotFound("no such route (see /v1/openapi.json)".to_string())
}

async fn method_not_allowed() -> ApiError {
    ApiError::MethodNotAllowed
}

/// Liveness.
///
/// Answers without a token whenever the server runs.
#[utoipa::path(get, path = "/healthz", operation_id = "healthz", tag = "service", security(()),
    responses((status = 200, description = "The server runs.", body = Health)))]
pub(crate) async fn healthz() -> impl IntoResponse {
    axum::Json(Health {
        status: "ok".into(),
        code_version: csm_shared::CODE_VERSION.into(),
    })
}

/// This document.
///
/// The OpenAPI 3.1 description of every operation, generated from the wire types.
#[utoipa::path(get, path = "/v1/openapi.json", operation_id = "openapi", tag = "service", security(()),
    responses((status = 200, description = "The OpenAPI document.", content_type = "application/json", body = Object)))]
pub(crate) async fn openapi() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/json")],
        crate::openapi::document(),
    )
}

async fn page() -> Html<&'static str> {
    Html(crate::page::PAGE)
}

/// Submit a job.
///
/// One particle model (`gamma`, `y`) at one volume fraction `phi`, with an accuracy
/// `target` (the server chooses the plan) or an explicit `plan` of levels. A request
/// identical to an existing job's (same parameters, plan and seed; `batch_size` aside)
/// returns that job with `deduplicated: true` and status 200 instead of 201. Workers then
/// lease its batches; poll `GET /v1/jobs/{id}` until the status is final (`succeeded`,
/// `failed` or `canceled`).
#[utoipa::path(post, path = "/v1/jobs", operation_id = "submitJob", tag = "jobs", security(("clientToken" = [])),
    request_body(content = JobRequest, description = "The parameter set and a target or a plan.",
        example = json!({"gamma": 0.9, "y": 10, "phi": 0.25, "target": 0.02})),
    responses(
        (status = 201, description = "Created; `Location` is the job's path.", body = SubmitResponse),
        (status = 200, description = "An identical job existed and is returned.", body = SubmitResponse),
        (status = 400, description = "Malformed body, unknown field, or a value of the wrong type; `field` names it.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody),
        (status = 422, description = "A value out of its range, or a plan the service cannot run; `field` names it.", body = ApiErrorBody)))]
pub(crate) async fn submit(
    State(s): State<AppState>,
    body: Result<ApiJson<JobRequest>, ApiError>,
) -> Result<Response, ApiError> {
    let ApiJson(req) = body?;
    let spec = crate::plan::normalize(&req)?;
    let (id, status, created) = s.store.submit(&spec, now_ms()).await?;
    let span = tracing::info_span!("job", job_id = id);
    span.in_scope(|| {
        tracing::info!(
            created,
            gamma = spec.gamma,
            y = spec.y,
            phi = spec.phi,
            levels = spec.plan.len(),
            "job submitted"
        )
    });
    if created {
        s.metrics.jobs_submitted.fetch_add(1, Ordering::Relaxed);
    }
    let location = format!("/v1/jobs/{id}");
    let body = SubmitResponse {
        id,
        status,
        deduplicated: !created,
        location: location.clone(),
    };
    let code = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((code, [(header::LOCATION, location)], axum::Json(body)).into_response())
}

/// Read a job.
///
/// Its status, normalized request, progress, per-level averages so far and, once
/// succeeded, the coefficients with their errors. With `b_m`, `eta0_pa_s` and
/// `temperature_k` (all three), `si` adds the diffusion coefficients in SI units.
#[utoipa::path(get, path = "/v1/jobs/{id}", operation_id = "getJob", tag = "jobs", security(("clientToken" = [])),
    params(
        ("id" = i64, Path, description = "The job's id.", minimum = 1),
        ("b_m" = Option<f64>, Query, description = "Outer radius b of the particle, m (with eta0_pa_s and temperature_k: SI values in `si`).", exclusive_minimum = 0),
        ("eta0_pa_s" = Option<f64>, Query, description = "Solvent viscosity eta0, Pa s.", exclusive_minimum = 0),
        ("temperature_k" = Option<f64>, Query, description = "Temperature, K.", exclusive_minimum = 0)),
    responses(
        (status = 200, description = "The job.", body = JobView),
        (status = 400, description = "A query parameter is malformed, repeated or unknown, or only some SI parameters were given.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 404, description = "No such job.", body = ApiErrorBody),
        (status = 422, description = "An SI parameter is not a positive number, or the three give values beyond double precision.", body = ApiErrorBody)))]
pub(crate) async fn get_job(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    q: Params,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "job")?;
    let map = params(q, &SI_PARAMETERS)?;
    let si = si_units(&map)?;
    match s.store.job(id).await? {
        Some(mut j) => {
            if let Some(units) = si {
                j.si = Some(si_values(&j, units)?);
            }
            Ok(axum::Json(j).into_response())
        }
        None => Err(ApiError::NotFound(format!("no job {id}"))),
    }
}

/// The query parameters that ask for SI values: outer radius (m), solvent viscosity (Pa s),
/// temperature (K).
const SI_PARAMETERS: [&str; 3] = ["b_m", "eta0_pa_s", "temperature_k"];

/// `(b, eta0, T)` when all three are given (each positive and finite), `None` when none is.
fn si_units(map: &HashMap<String, String>) -> Result<Option<[f64; 3]>, ApiError> {
    let given: Vec<&str> = SI_PARAMETERS
        .iter()
        .copied()
        .filter(|k| map.contains_key(*k))
        .collect();
    if given.is_empty() {
        return Ok(None);
    }
    if let Some(missing) = SI_PARAMETERS.iter().find(|k| !map.contains_key(**k)) {
        return Err(ApiError::BadRequest {
            code: "missing_field",
            field: Some(missing.to_string()),
            message: format!(
                "{missing}: missing; SI values need all of b_m (m), eta0_pa_s (Pa s) and temperature_k (K)"
            ),
        });
    }
    let mut out = [0.0; 3];
    for (slot, name) in out.iter_mut().zip(SI_PARAMETERS) {
        let v = number(map, name)?.unwrap_or(f64::NAN);
        if !(v.is_finite() && v > 0.0) {
            return Err(ApiError::invalid(
                name,
                format!("{name} must be a positive finite number, got {}", map[name]),
            ));
        }
        *slot = v;
    }
    Ok(Some(out))
}

fn si_values(job: &JobView, [b, eta0, temperature]: [f64; 3]) -> Result<SiValues, ApiError> {
    let c = crate::result::particle_coefficients(job.spec.gamma, job.spec.y)
        .map_err(|why| ApiError::Corrupt(format!("job {}: {why}", job.id)))?;
    let particle = csm_physics::units::PhysicalParticle {
        b,
        a: job.spec.gamma * b,
        penetration_depth: b / job.spec.y,
        eta0,
        temperature,
    };
    let (d0t, d0r) = (
        particle.d0t(c.orders[0].a_l0),
        particle.d0r(c.orders[0].a_l1),
    );
    let scale = |e: &Estimate, by: f64| Estimate {
        value: e.value * by,
        stderr: e.stderr.map(|s| s * by),
        systematic: e.systematic.map(|s| s * by),
        finite_size: e.finite_size.map(|s| s * by),
        finite_size_residual: e.finite_size_residual.map(|s| s * by),
        dof: e.dof,
        total: e.total.map(|s| s * by),
        target: e.target,
        met: e.met,
    };
    let coefficients = job.result.coefficients.as_ref();
    // Extreme inputs (b_m = 5e-324 cubes to zero) would give infinite values, which JSON
    // cannot carry: refused rather than written as null.
    let finite = |e: &Estimate| {
        e.value.is_finite()
            && [e.stderr, e.systematic, e.finite_size]
                .iter()
                .all(|x| x.is_none_or(f64::is_finite))
    };
    let representable = d0t.is_finite()
        && d0r.is_finite()
        && d0t > 0.0
        && d0r > 0.0
        && coefficients.is_none_or(|c| finite(&scale(&c.dt, d0t)) && finite(&scale(&c.dr, d0r)));
    if !representable {
        return Err(ApiError::invalid(
            "b_m",
            format!(
                "b_m = {b}, eta0_pa_s = {eta0} and temperature_k = {temperature} give diffusion coefficients beyond the range of double precision; give them in SI units (e.g. b_m = 1e-7, eta0_pa_s = 1e-3, temperature_k = 298.15)"
            ),
        ));
    }
    Ok(SiValues {
        b_m: b,
        eta0_pa_s: eta0,
        temperature_k: temperature,
        d0t_m2_per_s: d0t,
        d0r_per_s: d0r,
        dt_m2_per_s: coefficients.map(|c| scale(&c.dt, d0t)),
        dr_per_s: coefficients.map(|c| scale(&c.dr, d0r)),
    })
}

/// List a job's batches.
///
/// Every batch of the job with its lease history: which worker holds or held it, attempts,
/// failures and the last error.
#[utoipa::path(get, path = "/v1/jobs/{id}/batches", operation_id = "jobBatches", tag = "jobs", security(("clientToken" = [])),
    params(("id" = i64, Path, description = "The job's id.", minimum = 1)),
    responses(
        (status = 200, description = "The batches, in id order.", body = Vec<BatchView>),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 404, description = "No such job.", body = ApiErrorBody)))]
pub(crate) async fn job_batches(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "job")?;
    match s.store.batches(id).await? {
        Some(b) => Ok(axum::Json(b).into_response()),
        None => Err(ApiError::NotFound(format!("no job {id}"))),
    }
}

/// Read one level's configurations.
///
/// The stored per-configuration values of a level of the job's plan, in index order, as
/// merged so far: for running means, histograms or a re-analysis of one's own. On an
/// order-difference level the values are the per-configuration differences.
#[utoipa::path(get, path = "/v1/jobs/{id}/configs", operation_id = "jobConfigs", tag = "jobs", security(("clientToken" = [])),
    params(
        ("id" = i64, Path, description = "The job's id.", minimum = 1),
        ("level" = Option<u32>, Query, description = "Index of the level in the job's plan (default 0, the first).", minimum = 0)),
    responses(
        (status = 200, description = "The level's merged configurations.", body = LevelConfigs),
        (status = 400, description = "A query parameter is repeated or unknown.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 404, description = "No such job.", body = ApiErrorBody),
        (status = 422, description = "`level` is not an index of the job's plan.", body = ApiErrorBody)))]
pub(crate) async fn job_configs(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    q: Params,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "job")?;
    let map = params(q, &["level"])?;
    let level = match map.get("level") {
        None => 0,
        Some(v) => v.parse::<u32>().map_err(|_| {
            ApiError::invalid(
                "level",
                format!("level must be a non-negative integer, got {v:?}"),
            )
        })?,
    };
    match s.store.level_configs(id, level).await? {
        Some(c) => Ok(axum::Json(c).into_response()),
        None => Err(ApiError::NotFound(format!("no job {id}"))),
    }
}

/// List the workers seen.
///
/// The workers that called this server in the last minute (a lease request, heartbeat,
/// result, failure or release), and the batch each holds. Kept in the server's memory.
#[utoipa::path(get, path = "/v1/workers", operation_id = "listWorkers", tag = "jobs", security(("clientToken" = [])),
    responses(
        (status = 200, description = "The workers, most recently seen first.", body = WorkerList),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody)))]
pub(crate) async fn workers(State(s): State<AppState>, q: Params) -> Result<Response, ApiError> {
    params(q, &[])?;
    Ok(axum::Json(WorkerList {
        window_seconds: (WORKER_WINDOW_MS / 1000) as u64,
        workers: s.workers_seen(),
    })
    .into_response())
}

/// List jobs.
///
/// One page of jobs, newest first, optionally of some statuses only; `next` is the `from`
/// of the next page.
#[utoipa::path(get, path = "/v1/jobs", operation_id = "listJobs", tag = "jobs", security(("clientToken" = [])),
    params(
        ("status" = Option<String>, Query, description = "Comma-separated statuses to keep (queued, running, succeeded, failed, canceled); all when absent."),
        ("limit" = Option<u32>, Query, description = "Jobs per page, 1 to 100 (default 20).", minimum = 1, maximum = 100),
        ("from" = Option<i64>, Query, description = "Highest job id of the page (newest first); the previous page's `next`.", minimum = 1)),
    responses(
        (status = 200, description = "One page of jobs.", body = JobList),
        (status = 400, description = "A query parameter is malformed, repeated or unknown.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 422, description = "An unknown status, or limit or from out of range.", body = ApiErrorBody)))]
pub(crate) async fn list_jobs(State(s): State<AppState>, q: Params) -> Result<Response, ApiError> {
    let map = params(q, &["status", "limit", "from"])?;
    let mut statuses = Vec::new();
    if let Some(list) = map.get("status") {
        for part in list.split(',').filter(|p| !p.is_empty()) {
            statuses.push(JobStatus::parse(part).ok_or_else(|| ApiError::invalid("status", format!("unknown status {part:?}; expected queued, running, succeeded, failed or canceled")))?);
        }
    }
    let limit = match map.get("limit") {
        None => 20,
        Some(v) => v
            .parse::<u32>()
            .ok()
            .filter(|l| (1..=100).contains(l))
            .ok_or_else(|| {
                ApiError::invalid(
                    "limit",
                    format!("limit must be an integer in 1..=100, got {v:?}"),
                )
            })?,
    };
    let from = match map.get("from") {
        None => None,
        Some(v) => Some(v.parse::<i64>().ok().filter(|f| *f > 0).ok_or_else(|| {
            ApiError::invalid("from", format!("from must be a positive job id, got {v:?}"))
        })?),
    };
    Ok(axum::Json(s.store.jobs(&statuses, limit, from).await?).into_response())
}

/// Cancel a job.
///
/// A queued or running job stops: no batch is leased any more, results still in flight
/// are refused, and the per-level averages merged so far stay readable.
#[utoipa::path(post, path = "/v1/jobs/{id}/cancel", operation_id = "cancelJob", tag = "jobs", security(("clientToken" = [])),
    params(("id" = i64, Path, description = "The job's id.", minimum = 1)),
    responses(
        (status = 200, description = "The canceled job.", body = JobView),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 404, description = "No such job.", body = ApiErrorBody),
        (status = 409, description = "The job is already final.", body = ApiErrorBody)))]
pub(crate) async fn cancel_job(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
) -> Result<Response, ApiError> {
    let id = parse_id(path, "job")?;
    s.store
        .cancel(id, now_ms())
        .instrument(tracing::info_span!("job", job_id = id))
        .await?;
    tracing::info!(job_id = id, "job canceled");
    match s.store.job(id).await? {
        Some(j) => Ok(axum::Json(j).into_response()),
        None => Err(ApiError::NotFound(format!("no job {id}"))),
    }
}

/// Describe the isolated particle.
///
/// The isolated core-shell particle's translational and rotational diffusion coefficients
/// relative to a hard sphere of radius b, and its intrinsic viscosity: the dilute limits
/// that the coefficients of a job are normalized by.
#[utoipa::path(get, path = "/v1/single-particle", operation_id = "singleParticle", tag = "jobs", security(("clientToken" = [])),
    params(
        ("gamma" = f64, Query, description = "gamma = a/b in [0, 1].", minimum = 0, maximum = 1),
        ("y" = String, Query, description = "y = kappa b: a number >= 0, or inf for an impermeable shell.")),
    responses(
        (status = 200, description = "The isolated particle.", body = SingleParticleAnswer),
        (status = 400, description = "A parameter is missing, repeated or unknown.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 422, description = "A parameter is not a number or out of range, or the particle has no finite mobility (gamma = 0 with y = 0).", body = ApiErrorBody)))]
pub(crate) async fn single_particle(q: Params) -> Result<Response, ApiError> {
    let map = params(q, &["gamma", "y"])?;
    let gamma = number(&map, "gamma")?.ok_or_else(|| ApiError::BadRequest {
        code: "missing_field",
        field: Some("gamma".into()),
        message: "gamma is required".into(),
    })?;
    let y = number(&map, "y")?.ok_or_else(|| ApiError::BadRequest {
        code: "missing_field",
        field: Some("y".into()),
        message: "y is required".into(),
    })?;
    if !(0.0..=1.0).contains(&gamma) {
        return Err(ApiError::invalid(
            "gamma",
            format!("gamma = a/b must lie in [0, 1], got {gamma}"),
        ));
    }
    if y < 0.0 {
        return Err(ApiError::invalid(
            "y",
            format!("y = kappa b must lie in [0, inf], got {y}"),
        ));
    }
    let particle =
        csm_physics::CoreShell::new(gamma, y).map_err(|e| ApiError::invalid("y", e.to_string()))?;
    let c = tokio::task::spawn_blocking(move || particle.coefficients(2))
        .await
        .map_err(|e| ApiError::Corrupt(e.to_string()))?
        .map_err(|e| ApiError::invalid("y", e.to_string()))?;
    let answer = SingleParticleAnswer {
        gamma,
        y,
        d0t_ratio: c.d0t_ratio(),
        d0r_ratio: c.d0r_ratio(),
        intrinsic_viscosity: c.intrinsic_viscosity(),
        code_version: csm_shared::CODE_VERSION.to_string(),
    };
    if [
        answer.d0t_ratio,
        answer.d0r_ratio,
        answer.intrinsic_viscosity,
    ]
    .iter()
    .any(|v| !v.is_finite())
    {
        return Err(ApiError::invalid(
            "y",
            "this particle has no finite isolated-particle mobility (gamma = 0 and y = 0 is invisible)",
        ));
    }
    Ok(axum::Json(answer).into_response())
}

/// Lease a batch (workers).
///
/// The next pending batch of the oldest job with work, for `lease_seconds` from now;
/// heartbeats extend the lease, and an expired lease is re-queued (three failures or
/// expiries fail the batch and its job). 204: nothing to do, ask again later.
#[utoipa::path(post, path = "/v1/batches/lease", operation_id = "leaseBatch", tag = "workers", security(("workerToken" = [])),
    request_body(content = LeaseRequest, description = "Who asks."),
    responses(
        (status = 200, description = "A batch to solve.", body = Lease),
        (status = 204, description = "Nothing to do."),
        (status = 400, description = "Malformed body or unknown field.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong worker token.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody),
        (status = 422, description = "`worker` is empty or longer than 256 bytes.", body = ApiErrorBody)))]
pub(crate) async fn lease(
    State(s): State<AppState>,
    body: Result<ApiJson<LeaseRequest>, ApiError>,
) -> Result<Response, ApiError> {
    let ApiJson(req) = body?;
    if req.worker.is_empty() || req.worker.len() > 256 {
        return Err(ApiError::invalid(
            "worker",
            "worker must be 1 to 256 characters",
        ));
    }
    let Some(l) = s.store.lease(&req.worker, now_ms(), s.lease_ms()).await? else {
        s.heard_from(&req.worker, None);
        return Ok(StatusCode::NO_CONTENT.into_response());
    };
    s.heard_from(&req.worker, Some((l.batch_id, l.job_id)));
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
    s.store.release(id, &b.token).await?;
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
        Ok(a) if a.accepted => {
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
    Ok(axum::Json(ack?).into_response())
}

/// Service metrics.
///
/// Jobs and batches by status, leases, expiries, failures, results and configurations per
/// second, in the Prometheus text format.
#[utoipa::path(get, path = "/metrics", operation_id = "metrics", tag = "service", security(("clientToken" = [])),
    responses(
        (status = 200, description = "Prometheus text format.", content_type = "text/plain", body = String),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody)))]
pub(crate) async fn metrics(State(s): State<AppState>) -> Result<Response, ApiError> {
    use std::fmt::Write;
    let now = now_ms();
    let window_ms = 60_000.min((now - s.started_ms).max(1000));
    let (jobs, batches, recent) = s.store.counts(now - window_ms).await?;
    let m = &s.metrics;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# HELP csm_jobs Jobs in the store by status.\n# TYPE csm_jobs gauge"
    );
    for st in JobStatus::ALL {
        let c = jobs
            .iter()
            .find(|(s, _)| s == st.as_str())
            .map_or(0, |(_, c)| *c);
        let _ = writeln!(out, "csm_jobs{{status=\"{}\"}} {c}", st.as_str());
    }
    let _ = writeln!(
        out,
        "# HELP csm_batches Batches in the store by status.\n# TYPE csm_batches gauge"
    );
    for st in ["pending", "leased", "done", "failed", "canceled"] {
        let c = batches.iter().find(|(s, _)| s == st).map_or(0, |(_, c)| *c);
        let _ = writeln!(out, "csm_batches{{status=\"{st}\"}} {c}");
    }
    let counters = [
        (
            "csm_batches_leased_total",
            "Leases handed out since start-up.",
            &m.batches_leased,
        ),
        (
            "csm_batches_expired_total",
            "Leases that expired since start-up.",
            &m.batches_expired,
        ),
        (
            "csm_batches_failed_total",
            "Batches failed for good (3 failures or expiries, reported by workers or found by the upkeep) since start-up.",
            &m.batches_failed,
        ),
        (
            "csm_results_accepted_total",
            "Result posts merged since start-up.",
            &m.results_accepted,
        ),
        (
            "csm_results_duplicate_total",
            "Repeated result posts ignored since start-up.",
            &m.results_duplicate,
        ),
        (
            "csm_results_rejected_total",
            "Result posts refused (stale lease, bad values) since start-up.",
            &m.results_rejected,
        ),
        (
            "csm_configurations_total",
            "Configurations merged since start-up.",
            &m.configurations,
        ),
        (
            "csm_jobs_submitted_total",
            "New jobs since start-up.",
            &m.jobs_submitted,
        ),
        (
            "csm_http_server_errors_total",
            "Responses with a 5xx status since start-up.",
            &m.server_errors,
        ),
    ];
    for (name, help, c) in counters {
        let _ = writeln!(
            out,
            "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}",
            c.load(Ordering::Relaxed)
        );
    }
    let _ = writeln!(
        out,
        "# HELP csm_configurations_per_second Configurations merged per second over the last minute.\n# TYPE csm_configurations_per_second gauge\ncsm_configurations_per_second {}",
        recent as f64 * 1000.0 / window_ms as f64
    );
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}
