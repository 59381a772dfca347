//! The service's own routes: liveness, the page, and the fallbacks.

use axum::extract::State;
use axum::response::{Html, IntoResponse};
use csm_shared::service::Health;

use super::error::ApiError;
use super::state::AppState;

pub(super) async fn not_found() -> ApiError {
    ApiError::NotFound("no such route (see /v1/openapi.json)".to_string())
}

pub(super) async fn method_not_allowed() -> ApiError {
    ApiError::MethodNotAllowed
}

/// Liveness.
///
/// Answers without a token whenever the server runs.
#[utoipa::path(get, path = "/healthz", operation_id = "healthz", tag = "service", security(()),
    responses((status = 200, description = "The server runs.", body = Health)))]
pub(crate) async fn healthz(State(s): State<AppState>) -> impl IntoResponse {
    axum::Json(Health {
        status: "ok".into(),
        code_version: csm_shared::CODE_VERSION.into(),
        build: s.config.build.clone(),
    })
}

pub(super) async fn page() -> Html<&'static str> {
    Html(super::page::PAGE)
}
