//! Why the atlas cannot answer.

/// Why the atlas cannot answer.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum AtlasError {
    #[error("{name} = {value} is outside the atlas ({range})")]
    OutOfRange {
        name: &'static str,
        value: f64,
        range: String,
    },
    #[error("the atlas file is invalid: {0}")]
    Invalid(String),
}
