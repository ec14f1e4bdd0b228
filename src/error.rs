//! The library's error type. Every variant names what went wrong and where, so the
//! command line can print it as one line.

use std::path::PathBuf;

/// Errors raised by the brickgrasp library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{action} {path}")]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The TOML configuration could not be parsed (unknown key, wrong type, ...).
    #[error("config {path}: {message}")]
    ConfigParse { path: String, message: String },
    /// A configuration value is outside its allowed range.
    #[error("config value `{key}` is invalid: {reason}")]
    ConfigValue { key: String, reason: String },
    /// The URDF is malformed or uses something this loader does not support. Printed on
    /// one line: the element and the reason quote the file (names, mesh paths), which may
    /// hold line breaks.
    #[error("URDF {}: {}", one_line(.element), one_line(.reason))]
    Urdf { element: String, reason: String },
    /// The MJCF (MuJoCo XML) is malformed or uses something this loader does not support
    /// (on one line, as `Urdf`).
    #[error("MJCF {}: {}", one_line(.element), one_line(.reason))]
    Mjcf { element: String, reason: String },
    /// A target pose that the arm cannot reach.
    #[error("target unreachable: {0}")]
    Unreachable(String),
    /// A checkpoint is missing, corrupt or from an incompatible version.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    /// A run folder is missing or incomplete.
    #[error("run {path}: {reason}")]
    Run { path: PathBuf, reason: String },
    /// Training diverged (a loss or parameter became NaN/inf).
    #[error("training diverged at update {update}: {what}")]
    Diverged { update: u64, what: String },
    /// Shapes or sizes that do not agree.
    #[error("shape mismatch in {context}: expected {expected}, got {got}")]
    Shape {
        context: &'static str,
        expected: usize,
        got: usize,
    },
    /// An error from the tensor library.
    #[error("tensor: {0}")]
    Tensor(#[from] candle_core::Error),
    /// The renderer could not be set up or failed.
    #[error("render: {0}")]
    Render(String),
    /// Video encoding failed.
    #[error("encode: {0}")]
    Encode(String),
    /// A plot could not be drawn.
    #[error("plot {path}: {reason}")]
    Plot { path: PathBuf, reason: String },
    /// A bad command-line or API argument.
    #[error("invalid argument `{name}`: {reason}")]
    InvalidArgument { name: &'static str, reason: String },
    /// JSON (metadata, manifests) could not be read or written.
    /// (The message may quote the damaged text: kept on one line.)
    #[error("json {path}: {}", one_line(.message))]
    Json { path: String, message: String },
}

/// Result alias used across the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// `text` on one line: line breaks and other control characters as escapes (`\n`).
/// For messages that quote the input, which may hold any of them (a parser's error
/// naming an unknown key or value cut from a damaged file).
pub fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() {
            out.extend(c.escape_debug());
        } else {
            out.push(c);
        }
    }
    out
}

impl Error {
    /// An I/O error with the action and the path it concerned.
    pub fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            action,
            path: path.into(),
            source,
        }
    }

    /// A config value error.
    pub fn config(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::ConfigValue {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

#[cfg(test)]
mod one_line_tests {
    #[test]
    fn control_characters_are_escaped_and_nothing_else() {
        assert_eq!(super::one_line("a\nb\tc \"d\" é"), "a\\nb\\tc \"d\" é");
    }
}
