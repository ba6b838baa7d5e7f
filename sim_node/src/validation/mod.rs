//! Validation against the thesis (PHYSICS.md §6): cases as data, a runner, a Markdown
//! report with PNG plots.
//!
//! | module | what |
//! |---|---|
//! | [`setup`] | one simulated run described in millimetres ([`RunSetup`]) and what it measures ([`RunObservables`]) |
//! | [`case`] | a validation case file: setup, quantity, thesis value, tolerance, source |
//! | [`measure`] | how each kind of case is measured (binary collision, constants, regimes, thresholds, …) |
//! | [`runner`] | runs cases, compares with the thesis, estimates the cost of the ones it skips |
//! | [`report`] | `report.md` with the results table |
//! | [`plots`] | the report's PNG figures (feature `plots`) |
//!
//! Cases live in `recordings/validation/*.toml`, one file per case.

pub mod case;
pub mod measure;
#[cfg(feature = "plots")]
pub mod plots;
pub mod report;
pub mod runner;
pub mod setup;

pub use case::{Case, Expectation, Tolerance};
pub use measure::{Measurement, Series};
pub use runner::{CaseResult, CaseStatus, CheckResult, RunOptions};
pub use setup::{CellKind, RunObservables, RunSetup};

use crate::diagnostics::DiagnosticsError;
use crate::engine::{ConfigError, EngineError};

/// Why a case, a sweep or the report could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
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

impl ValidationError {
    /// An [`ValidationError::Invalid`] for `field` = `value`.
    pub fn invalid(field: &str, value: impl ToString, reason: &str) -> Self {
        ValidationError::Invalid {
            field: field.to_string(),
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }

    /// An [`ValidationError::Io`] for `path`.
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        ValidationError::Io { path: path.display().to_string(), source }
    }
}

/// Reads a file, naming it in the error.
pub(crate) fn read_text(path: &std::path::Path) -> Result<String, ValidationError> {
    std::fs::read_to_string(path).map_err(|e| ValidationError::io(path, e))
}

/// Writes a file atomically (temporary file + rename), so a killed process leaves either
/// the old file, no file, or the complete new one.
pub(crate) fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), ValidationError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| ValidationError::io(dir, e))?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| ValidationError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| ValidationError::io(path, e))
}
