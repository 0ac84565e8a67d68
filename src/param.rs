//! A parameter outside its domain, named by its key: what the library's
//! `validate` functions return, so that a loader can point at the key (and
//! its line) in the user's file.

use std::fmt::Display;

/// A parameter outside its domain.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key} {expected}, found {found}")]
pub struct ParamError {
    /// The key as written in the input (`soc_points`; in a nested section
    /// `dp.soc_points`).
    pub key: String,
    /// What a valid value is, e.g. "must be in 3–100001".
    pub expected: String,
    /// The value given.
    pub found: String,
}

impl ParamError {
    /// `key` `expected`, found `found`.
    pub fn new(key: impl Into<String>, expected: impl Into<String>, found: impl Display) -> Self {
        Self {
            key: key.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }

    /// The same error under `section`: `soc_points` in `[convex.dp]` is `dp.soc_points`.
    pub fn within(self, section: &str) -> Self {
        Self {
            key: format!("{section}.{}", self.key),
            ..self
        }
    }
}

/// The error's text, for loaders that report a message under their own key.
impl From<ParamError> for String {
    fn from(e: ParamError) -> Self {
        e.to_string()
    }
}

/// `[a, b]` as a user writes a pair.
pub fn pair(a: f64, b: f64) -> String {
    format!("[{a}, {b}]")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_key_the_expectation_and_the_value() {
        let e = ParamError::new("soc_points", "must be in 3–100001", 2).within("dp");
        assert_eq!(e.key, "dp.soc_points");
        assert_eq!(e.to_string(), "dp.soc_points must be in 3–100001, found 2");
    }
}
