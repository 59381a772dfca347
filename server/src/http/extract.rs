//! Extractors whose errors name the field, in the user's words: JSON bodies, path ids and
//! query strings.

use std::collections::HashMap;

use axum::body::Bytes;
use axum::extract::rejection::PathRejection;
use axum::extract::{FromRequest, Path, Query, Request};
use axum::http::StatusCode;
use csm_shared::service::ErrorCode;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::ApiError;
use crate::job::limits::BODY_LIMIT;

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
                    code: ErrorCode::UnreadableBody,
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
            code: ErrorCode::InvalidType,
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
                            code: ErrorCode::InvalidType,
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
                code: ErrorCode::MalformedJson,
                field: None,
                message: "the body is not valid JSON".to_string(),
            });
        }
        kind => {
            return Err(ApiError::BadRequest {
                code: ErrorCode::InvalidType,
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
        code: ErrorCode::MalformedJson,
        field: None,
        message: format!("the body is not valid JSON: {e}"),
    })?;
    let canonical = serde_json::to_value(&parsed).map_err(|e| ApiError::BadRequest {
        code: ErrorCode::InvalidType,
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
            code: ErrorCode::MalformedJson,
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
                code: ErrorCode::MalformedJson,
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
                        code: ErrorCode::UnknownField,
                        // serde's words here name the accepted fields.
                        message: format!("{field}: {message}"),
                        field: Some(field),
                    }
                } else if let Some(f) = named("missing field `") {
                    let field = format!("{prefix}{f}");
                    ApiError::BadRequest {
                        code: ErrorCode::MissingField,
                        message: format!("{field}: missing (required)"),
                        field: Some(field),
                    }
                } else if let Some(f) = named("duplicate field `") {
                    // serde reports a repeated key at the enclosing object's path: name the key.
                    let field = format!("{prefix}{f}");
                    ApiError::BadRequest {
                        code: ErrorCode::DuplicateField,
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
                        code: ErrorCode::InvalidType,
                        field: Some(field),
                        message,
                    }
                }
            }
        }
    })
}

pub(crate) fn parse_id(
    path: Result<Path<String>, PathRejection>,
    what: &str,
) -> Result<i64, ApiError> {
    let Path(raw) = path.map_err(|e| ApiError::BadRequest {
        code: ErrorCode::InvalidPath,
        field: Some("id".into()),
        message: e.body_text(),
    })?;
    raw.parse::<i64>()
        .ok()
        .filter(|v| *v > 0)
        .ok_or_else(|| ApiError::NotFound(format!("no {what} {raw:?} (ids are positive integers)")))
}

pub(crate) type Params =
    Result<Query<Vec<(String, String)>>, axum::extract::rejection::QueryRejection>;

/// The query parameters, each at most once (a repeated one is refused, not overwritten).
pub(crate) fn params(q: Params, allowed: &[&str]) -> Result<HashMap<String, String>, ApiError> {
    let Query(pairs) = q.map_err(|e| ApiError::BadRequest {
        code: ErrorCode::InvalidQuery,
        field: None,
        message: e.body_text(),
    })?;
    let mut map = HashMap::new();
    for (k, v) in pairs {
        if map.contains_key(&k) {
            return Err(ApiError::BadRequest {
                code: ErrorCode::DuplicateField,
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
            code: ErrorCode::UnknownField,
            field: Some(k.clone()),
            message: format!("unknown query parameter {k:?}; expected one of {allowed:?}"),
        });
    }
    Ok(map)
}

pub(crate) fn number(map: &HashMap<String, String>, name: &str) -> Result<Option<f64>, ApiError> {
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
