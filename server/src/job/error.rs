//! The one error of the job layer: a value of a request or of a result post that cannot be
//! accepted, with the field to blame.

/// A field's value out of its range, or inconsistent with the rest of the request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct Invalid {
    /// The field at fault, as the user wrote it (`plan[0].n`, `targets.dt`).
    pub field: String,
    /// A sentence the user can act on.
    pub message: String,
}

impl Invalid {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Invalid {
        Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}
