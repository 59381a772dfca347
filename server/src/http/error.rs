//! API errors: each a sentence a user can act on, a stable code ([`ErrorCode`]), an HTTP
//! status and, where one field is to blame, its name. Bad input is always a 4xx; a 500 means
//! the store itself failed.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use csm_shared::service::{ApiErrorBody, ErrorCode};

use crate::job::Invalid;
use crate::job::fleet::LeaseRefusal;
use crate::store::StoreError;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON, or not JSON of the expected shape (unknown field, wrong type).
    #[error("{message}")]
    BadRequest {
        code: ErrorCode,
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
    Conflict { code: ErrorCode, message: String },
    #[error("missing or wrong bearer token")]
    Unauthorized,
    #[error("the request body exceeds {0} bytes")]
    TooLarge(usize),
    #[error("method not allowed on this path")]
    MethodNotAllowed,
    /// The store failed, or holds a record it cannot read.
    #[error("{0}")]
    Internal(String),
}

impl From<Invalid> for ApiError {
    fn from(e: Invalid) -> ApiError {
        ApiError::Invalid {
            field: e.field,
            message: e.message,
        }
    }
}

impl From<LeaseRefusal> for ApiError {
    fn from(e: LeaseRefusal) -> ApiError {
        match e {
            LeaseRefusal::Invalid(i) => i.into(),
            LeaseRefusal::Incompatible(message) => ApiError::Conflict {
                code: ErrorCode::IncompatibleWorker,
                message,
            },
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        match e {
            StoreError::NotFound(message) => ApiError::NotFound(message),
            StoreError::Conflict { code, message } => ApiError::Conflict { code, message },
            StoreError::Invalid(i) => i.into(),
            e @ (StoreError::Sql(_) | StoreError::Corrupt(_)) => ApiError::Internal(e.to_string()),
        }
    }
}

impl ApiError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::Invalid {
            field: field.into(),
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
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn body(&self) -> ApiErrorBody {
        let (code, field) = match self {
            ApiError::BadRequest { code, field, .. } => (*code, field.clone()),
            ApiError::Invalid { field, .. } => (ErrorCode::InvalidValue, Some(field.clone())),
            ApiError::NotAvailable { field, .. } => (ErrorCode::NotAvailable, Some(field.clone())),
            ApiError::NotFound(_) => (ErrorCode::NotFound, None),
            ApiError::Conflict { code, .. } => (*code, None),
            ApiError::Unauthorized => (ErrorCode::Unauthorized, None),
            ApiError::TooLarge(_) => (ErrorCode::PayloadTooLarge, None),
            ApiError::MethodNotAllowed => (ErrorCode::MethodNotAllowed, None),
            ApiError::Internal(_) => (ErrorCode::Internal, None),
        };
        ApiErrorBody {
            code,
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
