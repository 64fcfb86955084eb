//! The errors of options: a named choice (`Method`, `Hand`, a table format, ...) parsed from its text
//! form, and an option value the library rejects. They name the library's options; a front end (the CLI)
//! words them with its own flag names.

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

/// An option value the library rejects. `option` is the option's name in the library (the field path in
/// its options struct, e.g. `IngestOptions.resample.fps`); the CLI prints its flag instead.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("option `{option}` must be {expected}, got {value}")]
pub struct InvalidOption {
    /// The library option's name.
    pub option: &'static str,
    /// The value given.
    pub value: String,
    /// What the value must be (`positive`, `at least 1`, ...).
    pub expected: &'static str,
}

impl InvalidOption {
    /// An error for `option`, whose `value` is not `expected`.
    pub fn new(option: &'static str, value: impl ToString, expected: &'static str) -> Self {
        Self {
            option,
            value: value.to_string(),
            expected,
        }
    }
}
