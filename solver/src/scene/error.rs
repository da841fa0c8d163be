//! The errors of a scene file: one [`SceneError`] per problem (its JSON path, value, what is allowed and, for
//! what was found while parsing, its line and column) and [`SceneErrors`], all of them.

use std::fmt::{self, Display, Write as _};

/// One problem in a scene file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", self.describe())]
pub struct SceneError {
    /// JSON path of the offending field, e.g. `channel.throat.centre_mm` or `capsules[0].shape`; "" for the
    /// document as a whole.
    pub path: String,
    /// The offending value as text; "" when there is none (missing field, malformed JSON).
    pub value: String,
    /// What is wrong and what is allowed.
    pub message: String,
    /// Line in the file (1-based), for errors found while parsing.
    pub line: Option<usize>,
    /// Column in the line (1-based), for errors found while parsing.
    pub column: Option<usize>,
}

impl SceneError {
    /// A validation error: no position, since the file has already been turned into values.
    pub(super) fn new(path: impl Into<String>, value: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError { path: path.into(), value: value.into(), message: message.into(), line: None, column: None }
    }

    /// The error of a file that is not JSON at all (or has text after the closing brace), with its position.
    pub(super) fn malformed(e: &serde_json::Error) -> Self {
        let line = (e.line() > 0).then_some(e.line());
        SceneError {
            path: String::new(),
            value: String::new(),
            message: message(e),
            line,
            column: line.and(Some(e.column())),
        }
    }

    fn describe(&self) -> String {
        let mut s = String::new();
        if let (Some(line), Some(column)) = (self.line, self.column) {
            let _ = write!(s, "line {line}, column {column}: ");
        }
        if !self.path.is_empty() {
            s.push_str(&self.path);
            if !self.value.is_empty() {
                let _ = write!(s, " = {}", self.value);
            }
            s.push_str(": ");
        }
        s.push_str(&self.message);
        s
    }
}

/// All problems found in a scene file: the parse errors in the order they were found, then the checks' in field
/// order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneErrors(pub Vec<SceneError>);

impl SceneErrors {
    /// The individual problems.
    pub fn errors(&self) -> &[SceneError] {
        &self.0
    }
}

impl Display for SceneErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for SceneErrors {}

/// serde_json's message without the position it appends (" at line 3 column 7"), which the error keeps in its own
/// fields instead.
pub(super) fn message(e: &serde_json::Error) -> String {
    let message = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    match message.strip_suffix(&suffix) {
        Some(stripped) if e.line() > 0 => stripped.to_string(),
        _ => message,
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::base;
    use super::super::Scene;
    use serde_json::json;

    #[test]
    fn display_names_field_value_and_limit() {
        let mut v = base();
        v["channel"]["constriction_ratio"] = json!(1.3);
        let errors = Scene::from_json_str(&v.to_string()).unwrap_err();
        assert_eq!(
            errors.to_string(),
            "channel.constriction_ratio = 1.3: must be in (0, 1] (throat gap / inlet height)"
        );
    }
}
