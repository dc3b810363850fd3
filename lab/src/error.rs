//! The lab's one error type.
//!
//! Every error names what was wrong and where: a scenario error carries the file,
//! the line and column (1-based) and the dotted key path (`scheme.kp`), so a user
//! can go straight to the offending line.

use std::path::PathBuf;

/// Where in a scenario file an error sits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The scenario file as given.
    pub file: PathBuf,
    /// Line, 1-based (0 when the position is unknown).
    pub line: usize,
    /// Column, 1-based, in characters (0 when unknown).
    pub column: usize,
    /// Dotted key path (`link.delay_ms`; empty for the document root).
    pub key: String,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Line 0: no place in the file (a field missing from the top level).
        match (self.line, self.column) {
            (0, _) => write!(f, "{}", self.file.display())?,
            (l, c) => write!(f, "{}:{l}:{c}", self.file.display())?,
        }
        if !self.key.is_empty() {
            write!(f, ": key `{}`", self.key)?;
        }
        Ok(())
    }
}

/// Everything that can go wrong in the lab.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// A scenario file could not be read.
    #[error("cannot read scenario {file}: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A scenario file is not valid TOML, has an unknown key or a value of the
    /// wrong type.
    #[error("{location}: {message}")]
    Parse {
        /// Where.
        location: Location,
        /// What the parser said (first line of its message).
        message: String,
    },
    /// A scenario file parses but a value is impossible (out of range, inconsistent).
    #[error("{location}: invalid value: {message}")]
    Invalid {
        /// Where (the key path of the offending value).
        location: Location,
        /// Why the value is refused, with the value.
        message: String,
    },
    /// Two scenarios of one request share a name (their output folders would clash).
    #[error("scenario name `{name}` is used by both {first} and {second}")]
    DuplicateName {
        /// The name.
        name: String,
        /// The first file.
        first: PathBuf,
        /// The second file.
        second: PathBuf,
    },
    /// The pieces refused a configuration the lab had validated (a bug or a
    /// combination only the pieces can judge).
    #[error("scenario {scenario}: cannot build the {what}: {message}")]
    Build {
        /// The scenario name.
        scenario: String,
        /// Which piece (scheme, arm, master, channel, link…).
        what: &'static str,
        /// The piece's error.
        message: String,
    },
    /// Writing results failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Drawing a plot failed.
    #[error("cannot draw plot {path}: {message}")]
    Plot {
        /// The SVG file.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// A `--sweep` is malformed, or one of its values is refused by a scenario
    /// (the message names the scenario file and the value).
    #[error("--sweep {key}: {message}")]
    Sweep {
        /// The swept key as given (`link.delay_ms`), or the whole argument when
        /// it names no key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The request named no scenario and the default set could not be found.
    #[error("no scenario given and none found in {dir}")]
    NoScenarios {
        /// Where the shipped set was looked for.
        dir: PathBuf,
    },
}

impl LabError {
    /// The location of a scenario error, if this is one.
    pub fn location(&self) -> Option<&Location> {
        match self {
            LabError::Parse { location, .. } | LabError::Invalid { location, .. } => Some(location),
            _ => None,
        }
    }
}
