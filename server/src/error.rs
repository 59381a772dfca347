//! API errors: each a sentence a user can act on, a stable code, an HTTP status and, where one
//! field is to blame, its name. Bad input is always a 4xx; a 500 means the store itself failed.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use csm_shared::service::ApiErrorBody;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON, or not JSON of the expected shape (unknown field, wrong type).
    #[error("{message}")]
    BadRequest {
        code: &'static str,
        field: Option<String>,
        message: String,
    },
    /// A well-formed value out of its range.
    #[error("{message}")]
    Invalid { field: String, message: String },
    /// A feature asked for that does not exist yet.
    #[error("{message}")]
    NotAvailable { field: String, message: String },
    #[error("{0}")]
    NotFound(String),
    /// The request conflicts with the current state (a stale lease, a finished job).
    #[error("{message}")]
    Conflict { code: &'static str, message: String },
    #[error("missing or wrong bearer token")]
    Unauthorized,
    #[error("the request body exceeds {0} bytes")]
    TooLarge(usize),
    #[error("method not allowed on this path")]
    MethodNotAllowed,
    #[error("the job store failed: {0}")]
    Store(#[from] sqlx::Error),
    #[error("the job store holds an unreadable record: {0}")]
    Corrupt(String),
}

impl ApiError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn conflict(code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError::Conflict {
            code,
            message: message.into(),
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest { .. } => StatusCode::BAD_REQUEST,
            ApiError::Invalid { .. } | ApiError::NotAvailable { .. } => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict { .. } => StatusCode::CONFLICT,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Store(_) | ApiError::Corrupt(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn body(&self) -> ApiErrorBody {
        let (code, field) = match self {
            ApiError::BadRequest { code, field, .. } => (*code, field.clone()),
            ApiError::Invalid { field, .. } => ("invalid_value", Some(field.clone())),
            ApiError::NotAvailable { field, .. } => ("not_available", Some(field.clone())),
            ApiError::NotFound(_) => ("not_found", None),
            ApiError::Conflict { code, .. } => (*code, None),
            ApiError::Unauthorized => ("unauthorized", None),
            ApiError::TooLarge(_) => ("payload_too_large", None),
            ApiError::MethodNotAllowed => ("method_not_allowed", None),
            ApiError::Store(_) | ApiError::Corrupt(_) => ("internal", None),
        };
        ApiErrorBody {
            code: code.to_string(),
            message: self.to_string(),
            field,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        if status.is_server_error() {
            tracing::error!(error = %self, "request failed");
        }
        let mut response = (status, axum::Json(self.body())).into_response();
        if matches!(self, ApiError::Unauthorized) {
            response.headers_mut().insert(
                axum::http::header::WWW_AUTHENTICATE,
                axum::http::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}
