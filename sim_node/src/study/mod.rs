//! What validation cases and parameter sweeps share: one simulated run as the thesis describes
//! it ([`setup::RunSetup`]) and what it measures ([`setup::RunObservables`]), the error type of
//! both, and their result files (written atomically, so a killed study resumes).
//!
//! | module | what |
//! |---|---|
//! | [`setup`] | one simulated run described in millimetres and what it measures |
//! | [`window`] | a window of a run from a given state: observables, engine agreement |
//! | [`clustered`] | the clustered benchmark cases: stored warmed states, DEM references |

pub mod clustered;
pub mod setup;
pub mod window;

use granular::diagnostics::DiagnosticsError;
use granular::{ConfigError, EngineError};

/// Why a case, a sweep or the report could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A case, sweep or result file does not parse.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What is wrong, with the field.
        message: String,
    },
    /// A parameter of a setup is out of range.
    #[error("invalid {field} = {value}: {reason}")]
    Invalid {
        /// The field, with its unit.
        field: String,
        /// Its value.
        value: String,
        /// What was expected.
        reason: String,
    },
    /// The engine refused the configuration.
    #[error("engine configuration: {0}")]
    Config(#[from] ConfigError),
    /// The engine stopped.
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
    /// A diagnostic failed.
    #[error("diagnostics: {0}")]
    Diagnostics(#[from] DiagnosticsError),
    /// A run went past its wall-clock limit (`--max-run-wall-s`).
    #[error(
        "{engine} run of N = {n} stopped after {wall_s:.0} s wall (limit {limit_s:.0} s) at t = {t_s:.3} s of {duration_s} s \
         (real-time factor {rtf:.3e}){rate}",
        rtf = t_s / wall_s.max(1e-9),
        rate = events.map(|e| format!(": {e} events, {:.3e} events/s", e as f64 / wall_s.max(1e-9))).unwrap_or_default()
    )]
    TooSlow {
        /// Engine name.
        engine: String,
        /// Grains.
        n: usize,
        /// Simulated time reached (s).
        t_s: f64,
        /// Simulated duration asked for (s).
        duration_s: f64,
        /// Wall-clock time spent (s).
        wall_s: f64,
        /// The limit (s).
        limit_s: f64,
        /// Events processed (event engine).
        events: Option<u64>,
    },
    /// A plot could not be drawn.
    #[error("plot {name}: {message}")]
    Plot {
        /// The figure.
        name: String,
        /// The plotting error.
        message: String,
    },
}

impl StudyError {
    /// An [`StudyError::Invalid`] for `field` = `value`.
    pub fn invalid(field: &str, value: impl ToString, reason: &str) -> Self {
        StudyError::Invalid { field: field.to_string(), value: value.to_string(), reason: reason.to_string() }
    }

    /// An [`StudyError::Io`] for `path`.
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        StudyError::Io { path: path.display().to_string(), source }
    }
}

/// Reads a file, naming it in the error.
pub fn read_text(path: &std::path::Path) -> Result<String, StudyError> {
    std::fs::read_to_string(path).map_err(|e| StudyError::io(path, e))
}

/// Writes a file atomically (temporary file + rename), so a killed process leaves either
/// the old file, no file, or the complete new one.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), StudyError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| StudyError::io(dir, e))?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| StudyError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| StudyError::io(path, e))
}
