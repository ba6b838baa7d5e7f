//! The CSV profile: measured accelerations, their units and quantity, and the record's parser.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::timeline::{GravityTimeline, Samples, Source};
use super::validate::finite;
use super::{GravityError, STANDARD_GRAVITY_MPS2};

/// Units of the acceleration columns of a CSV record.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvUnits {
    /// Multiples of g₀.
    G,
    /// m/s².
    #[default]
    Mps2,
}

/// What the acceleration columns of a CSV record are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvQuantity {
    /// Accelerometer readings (specific force, e.g. NASA PIMS SAMS / MAMS data): the field is
    /// their opposite. The default, since measured records are accelerometer outputs.
    #[default]
    Accelerometer,
    /// The field itself, as the engine applies it (e.g. a recorded `/spacegrains/gravity`).
    Field,
}

/// Measured accelerations read from a CSV file.
///
/// Format: comma-separated, one header row naming the columns (extra columns are ignored),
/// then one sample per row; blank lines and lines starting with `#` are skipped. Time in seconds,
/// strictly increasing. Between samples the value is interpolated linearly; before the first
/// and after the last sample the nearest sample is held (phase [`FlightPhase::Held`]).
/// Malformed rows, non-finite values and non-increasing times are errors naming the line.
///
/// [`FlightPhase::Held`]: super::FlightPhase::Held
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsvProfile {
    /// Path of the CSV file (relative paths are resolved against the working directory).
    pub path: String,
    /// Header name of the time column (s). Default `t_s`.
    pub time_column: String,
    /// Header name of the x acceleration column. Default `ax`.
    pub x_column: String,
    /// Header name of the y acceleration column. Default `ay`.
    pub y_column: String,
    /// Header name of the z acceleration column. Default `az`.
    pub z_column: String,
    /// Units of the acceleration columns. Default m/s².
    pub units: CsvUnits,
    /// Accelerometer readings or field. Default accelerometer.
    pub quantity: CsvQuantity,
    /// Record time that maps to simulated t = 0 (s): t_record = t + offset. Default 0.
    pub time_offset_s: f64,
}

impl Default for CsvProfile {
    fn default() -> Self {
        CsvProfile {
            path: String::new(),
            time_column: "t_s".into(),
            x_column: "ax".into(),
            y_column: "ay".into(),
            z_column: "az".into(),
            units: CsvUnits::Mps2,
            quantity: CsvQuantity::Accelerometer,
            time_offset_s: 0.0,
        }
    }
}

impl CsvProfile {
    pub(super) fn build(&self) -> Result<GravityTimeline, GravityError> {
        let text = std::fs::read_to_string(&self.path)
            .map_err(|source| GravityError::Io { path: self.path.clone(), source })?;
        self.build_from_str(&text, &self.path)
    }

    /// Builds the timeline from CSV text (`source_name` is used in error messages); `path` is
    /// not read.
    pub fn build_from_str(&self, text: &str, source_name: &str) -> Result<GravityTimeline, GravityError> {
        finite("csv.time_offset_s", self.time_offset_s)?;
        let samples = parse_csv(self, text, source_name)?;
        let end = samples.t_s.last().copied().unwrap_or(0.0);
        Ok(GravityTimeline { source: Source::Samples(samples), jitter: None, nominal_end_s: Some(end) })
    }
}

fn parse_csv(spec: &CsvProfile, text: &str, path: &str) -> Result<Samples, GravityError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((header_line, header)) = lines.next() else {
        return Err(GravityError::CsvEmpty { path: path.into(), what: "header" });
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let columns = [&spec.time_column, &spec.x_column, &spec.y_column, &spec.z_column];
    let mut idx = [0usize; 4];
    for (slot, want) in idx.iter_mut().zip(columns) {
        *slot = names.iter().position(|n| n == want).ok_or_else(|| GravityError::CsvMissingColumn {
            path: path.into(),
            line: header_line,
            column: want.clone(),
        })?;
    }
    let needed = idx.iter().copied().max().unwrap_or(0) + 1;
    let scale = match (spec.units, spec.quantity) {
        (CsvUnits::G, q) => STANDARD_GRAVITY_MPS2 * sign(q),
        (CsvUnits::Mps2, q) => sign(q),
    };
    let mut t_s = Vec::new();
    let mut field = Vec::new();
    for (line, row) in lines {
        let cells: Vec<&str> = row.split(',').map(str::trim).collect();
        if cells.len() < needed {
            return Err(GravityError::CsvSyntax {
                path: path.into(),
                line,
                message: format!("expected at least {needed} fields, found {}", cells.len()),
            });
        }
        let mut vals = [0.0; 4];
        for ((v, &i), name) in vals.iter_mut().zip(&idx).zip(columns) {
            let cell = cells[i];
            *v = cell.parse::<f64>().map_err(|_| GravityError::CsvSyntax {
                path: path.into(),
                line,
                message: format!("column `{name}`: `{cell}` is not a number"),
            })?;
            if !v.is_finite() {
                return Err(GravityError::CsvNonFinite {
                    path: path.into(),
                    line,
                    column: name.clone(),
                    value: cell.into(),
                });
            }
        }
        let t = vals[0] - spec.time_offset_s;
        if let Some(&prev) = t_s.last() {
            if t <= prev {
                return Err(GravityError::CsvNonMonotonic {
                    path: path.into(),
                    line,
                    t_s: vals[0],
                    previous_t_s: prev + spec.time_offset_s,
                });
            }
        }
        t_s.push(t);
        field.push(Vector3::new(vals[1], vals[2], vals[3]) * scale);
    }
    if t_s.is_empty() {
        return Err(GravityError::CsvEmpty { path: path.into(), what: "data rows" });
    }
    Ok(Samples { t_s, field_mps2: field })
}

fn sign(q: CsvQuantity) -> f64 {
    match q {
        CsvQuantity::Accelerometer => -1.0,
        CsvQuantity::Field => 1.0,
    }
}
