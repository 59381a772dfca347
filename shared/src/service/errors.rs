//! Error answers: one stable code per kind of failure, and the body every 4xx and 5xx carries.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The stable machine-readable code of an error answer: one enum for the server, the
/// clients and the API document (which lists every value).
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// The body could not be read (cut off, or over the limit while streaming).
    UnreadableBody,
    /// The body is not valid JSON.
    MalformedJson,
    /// A value of the wrong type (a string for a number, an array for an object, `null`).
    InvalidType,
    /// A field or query parameter this operation does not know.
    UnknownField,
    /// A required field or query parameter is missing.
    MissingField,
    /// A field or query parameter given twice.
    DuplicateField,
    /// A malformed path parameter.
    InvalidPath,
    /// A malformed query string.
    InvalidQuery,
    /// A well-formed value out of its range, or inconsistent with the rest of the request.
    InvalidValue,
    /// A feature asked for that does not exist yet.
    NotAvailable,
    /// No such job, batch or route.
    NotFound,
    /// The lease is no longer this token's (expired and re-queued, released, or the batch
    /// is done under another lease).
    StaleLease,
    /// The batch belongs to a canceled job.
    JobCanceled,
    /// The batch failed three times and is closed.
    BatchFailed,
    /// The job is already final.
    JobFinished,
    /// The worker's build does not match the server's (another protocol or numerics
    /// fingerprint): the message names both builds.
    IncompatibleWorker,
    /// Missing or wrong bearer token.
    Unauthorized,
    /// The body exceeds the limit.
    PayloadTooLarge,
    /// The method is not allowed on this path.
    MethodNotAllowed,
    /// The store failed: the request may be repeated.
    Internal,
}

impl ErrorCode {
    /// Every code, in the order of the API document.
    pub const ALL: [ErrorCode; 20] = [
        ErrorCode::UnreadableBody,
        ErrorCode::MalformedJson,
        ErrorCode::InvalidType,
        ErrorCode::UnknownField,
        ErrorCode::MissingField,
        ErrorCode::DuplicateField,
        ErrorCode::InvalidPath,
        ErrorCode::InvalidQuery,
        ErrorCode::InvalidValue,
        ErrorCode::NotAvailable,
        ErrorCode::NotFound,
        ErrorCode::StaleLease,
        ErrorCode::JobCanceled,
        ErrorCode::BatchFailed,
        ErrorCode::JobFinished,
        ErrorCode::IncompatibleWorker,
        ErrorCode::Unauthorized,
        ErrorCode::PayloadTooLarge,
        ErrorCode::MethodNotAllowed,
        ErrorCode::Internal,
    ];

    /// The code as it travels (`stale_lease`).
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::UnreadableBody => "unreadable_body",
            ErrorCode::MalformedJson => "malformed_json",
            ErrorCode::InvalidType => "invalid_type",
            ErrorCode::UnknownField => "unknown_field",
            ErrorCode::MissingField => "missing_field",
            ErrorCode::DuplicateField => "duplicate_field",
            ErrorCode::InvalidPath => "invalid_path",
            ErrorCode::InvalidQuery => "invalid_query",
            ErrorCode::InvalidValue => "invalid_value",
            ErrorCode::NotAvailable => "not_available",
            ErrorCode::NotFound => "not_found",
            ErrorCode::StaleLease => "stale_lease",
            ErrorCode::JobCanceled => "job_canceled",
            ErrorCode::BatchFailed => "batch_failed",
            ErrorCode::JobFinished => "job_finished",
            ErrorCode::IncompatibleWorker => "incompatible_worker",
            ErrorCode::Unauthorized => "unauthorized",
            ErrorCode::PayloadTooLarge => "payload_too_large",
            ErrorCode::MethodNotAllowed => "method_not_allowed",
            ErrorCode::Internal => "internal",
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Every 4xx and 5xx answer.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[schema(as = ApiError)]
pub struct ApiErrorBody {
    /// Stable machine-readable code (see `ErrorCode` for every value).
    pub code: ErrorCode,
    /// A sentence a user can act on.
    pub message: String,
    /// The offending field (`plan[0].n`), where one is to blame.
    pub field: Option<String>,
}
