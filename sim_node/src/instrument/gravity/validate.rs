//! Validation: why a profile could not be built, and the field checks every builder shares.

use nalgebra::Vector3;
use thiserror::Error;

use granular::model::error::ConfigError;

/// Why a profile could not be built.
#[derive(Debug, Error)]
pub enum GravityError {
    /// A field with a value that cannot work.
    #[error("invalid gravity profile: {0}")]
    Config(#[from] ConfigError),
    /// The CSV file could not be read.
    #[error("cannot read gravity record {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A header or data row that cannot be parsed.
    #[error("{path}:{line}: {message}")]
    CsvSyntax {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The header lacks a configured column.
    #[error("{path}:{line}: header has no column `{column}`")]
    CsvMissingColumn {
        /// The file.
        path: String,
        /// 1-based line number of the header.
        line: usize,
        /// The missing column name.
        column: String,
    },
    /// A NaN or infinite value.
    #[error("{path}:{line}: column `{column}` is not finite ({value})")]
    CsvNonFinite {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// The column name.
        column: String,
        /// The text found.
        value: String,
    },
    /// Time does not increase strictly.
    #[error("{path}:{line}: time {t_s} s is not after the previous sample's {previous_t_s} s")]
    CsvNonMonotonic {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// The row's time (s).
        t_s: f64,
        /// The previous row's time (s).
        previous_t_s: f64,
    },
    /// No header or no data rows.
    #[error("{path}: no {what}")]
    CsvEmpty {
        /// The file.
        path: String,
        /// `header` or `data rows`.
        what: &'static str,
    },
}

pub(super) fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be finite"))
    }
}

pub(super) fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be finite and ≥ 0"))
    }
}

pub(super) fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be finite and > 0"))
    }
}

pub(super) fn finite_vec(field: &str, v: [f64; 3]) -> Result<Vector3<f64>, ConfigError> {
    for c in v {
        finite(field, c)?;
    }
    Ok(Vector3::from(v))
}

pub(super) fn unit_dir(field: &str, v: [f64; 3]) -> Result<Vector3<f64>, ConfigError> {
    let d = finite_vec(field, v)?;
    let n = d.norm();
    if n > 0.0 {
        Ok(d / n)
    } else {
        Err(ConfigError::new(field, n, "must be a non-zero direction"))
    }
}
