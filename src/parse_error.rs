//! The error of parsing a named choice (`Method`, `Hand`, a table format, ...) from its text form.

/// A value that is not one of a choice's names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} `{value}`: expected {expected}")]
pub struct UnknownValue {
    /// What was parsed (`method`, `hand`, ...).
    pub what: &'static str,
    /// The text given.
    pub value: String,
    /// The names accepted.
    pub expected: &'static str,
}

impl UnknownValue {
    /// An error for `value`, which is not one of `expected`.
    pub fn new(what: &'static str, value: &str, expected: &'static str) -> Self {
        Self {
            what,
            value: value.to_string(),
            expected,
        }
    }
}
