//! Protocol errors: a file that cannot be read, a file that is not a protocol (syntax, a
//! misspelled key, a wrong type), and a protocol that asks the impossible. Each error
//! names the file, the line and column where known, and the field path
//! (`timeline[2].amplitude_mm`, zero-based indices).

use std::fmt;

use thiserror::Error;

/// Where in a protocol file something is: the file's name and, where known, a
/// one-based line and column.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// Name of the protocol source (its path, or the name given to
    /// [`Protocol::from_toml_str`](super::Protocol::from_toml_str)).
    pub file: String,
    /// One-based line.
    pub line: Option<usize>,
    /// One-based column (in characters).
    pub column: Option<usize>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(f, "{}:{l}:{c}", self.file),
            (Some(l), None) => write!(f, "{}:{l}", self.file),
            _ => f.write_str(&self.file),
        }
    }
}

/// Why a protocol was not accepted.
#[derive(Debug, Error)]
pub enum ProtocolError {
    /// The file could not be read.
    #[error("{path}: cannot read the protocol file")]
    Read {
        /// The path that was asked for.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not a protocol: bad TOML syntax, an unknown (misspelled) key, a value
    /// of the wrong type, a missing key, a field that the chosen preset, action or check
    /// kind does not take.
    #[error("{at}: {}: {}", short(field), short(message))]
    Malformed {
        /// Where.
        at: Location,
        /// Field path, e.g. `timeline[2].amplitude_mm` (best effort for syntax errors).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The protocol is well formed but asks for something impossible (negative or NaN
    /// values, pistons that would meet or leave the vessel, more grains than fit, a check
    /// window outside the run, …); refused before anything runs.
    #[error("{at}: {}: {}", short(field), short(message))]
    Refused {
        /// Where (the line of the offending field where it is in the file).
        at: Location,
        /// Field path, e.g. `checks[0].to_s`.
        field: String,
        /// What the value must satisfy.
        message: String,
    },
}

/// Longest word (a key, a value: anything between spaces) an error shows, in characters: a
/// protocol's key may be as long as the file, and an error that echoes 200 kB helps nobody.
/// The error's own words are never cut.
pub const MAX_SHOWN_CHARS: usize = 160;

/// `text` with every word longer than [`MAX_SHOWN_CHARS`] characters cut, saying how much was
/// left out.
pub fn short(text: &str) -> std::borrow::Cow<'_, str> {
    let long = |w: &str| w.chars().nth(MAX_SHOWN_CHARS).is_some();
    if !text.split(' ').any(long) {
        return std::borrow::Cow::Borrowed(text);
    }
    let words: Vec<String> = text
        .split(' ')
        .map(|w| match w.char_indices().nth(MAX_SHOWN_CHARS) {
            Some((cut, _)) if long(w) => format!("{}… ({} more bytes)", &w[..cut], w.len() - cut),
            _ => w.to_string(),
        })
        .collect();
    std::borrow::Cow::Owned(words.join(" "))
}

impl ProtocolError {
    /// The field path the error is about (`None` for a read error).
    pub fn field(&self) -> Option<&str> {
        match self {
            ProtocolError::Read { .. } => None,
            ProtocolError::Malformed { field, .. } | ProtocolError::Refused { field, .. } => Some(field),
        }
    }

    /// The one-based line the error is about, where known.
    pub fn line(&self) -> Option<usize> {
        match self {
            ProtocolError::Read { .. } => None,
            ProtocolError::Malformed { at, .. } | ProtocolError::Refused { at, .. } => at.line,
        }
    }

    /// Whether the protocol was refused as impossible (rather than unreadable or malformed).
    pub fn is_refusal(&self) -> bool {
        matches!(self, ProtocolError::Refused { .. })
    }
}
