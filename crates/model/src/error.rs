//! Errors written for the person who wrote the input file.

use std::fmt;
use std::path::{Path, PathBuf};

/// A problem with an input file: which file, which element or field, what is wrong and how to fix it.
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    pub file: PathBuf,
    /// The element or field, e.g. `joint 'joint_3' <limit>` or `axis[2].gear_ratio`.
    pub location: String,
    pub problem: String,
    pub fix: String,
}

impl InputError {
    pub fn new(file: &Path, location: impl Into<String>, problem: impl Into<String>, fix: impl Into<String>) -> Self {
        Self {
            file: file.to_path_buf(),
            location: location.into(),
            problem: problem.into(),
            fix: fix.into(),
        }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if !self.location.is_empty() {
            write!(f, ": {}", self.location)?;
        }
        write!(f, ": {}", self.problem)?;
        if !self.fix.is_empty() {
            write!(f, "\n  fix: {}", self.fix)?;
        }
        Ok(())
    }
}

impl std::error::Error for InputError {}

/// Reads a whole text file, mapping I/O errors to an [`InputError`].
pub fn read_text(path: &Path, what: &str) -> Result<String, InputError> {
    std::fs::read_to_string(path).map_err(|e| {
        InputError::new(
            path,
            "",
            format!("cannot read {what}: {e}"),
            "check the path and the file's permissions",
        )
    })
}

/// Parses TOML into `T`, rejecting unknown keys when `T` says `deny_unknown_fields`, and reports
/// the line and the field path of the first problem.
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str, what: &str) -> Result<T, InputError> {
    toml::from_str(text).map_err(|e| {
        let (line, col) = match e.span() {
            Some(span) => line_col(text, span.start),
            None => (0, 0),
        };
        let location = if line > 0 {
            format!("line {line}, column {col}")
        } else {
            String::new()
        };
        InputError::new(
            path,
            location,
            format!("invalid {what}: {}", e.message()),
            format!("see the {what} schema in the README; field names are case-sensitive"),
        )
    })
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
    (line, col)
}
