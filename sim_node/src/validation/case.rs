//! A validation case as data (`recordings/validation/<id>.toml`): the setup, the quantities
//! measured, the thesis's values, the tolerances and the source (PHYSICS.md §6).
//!
//! ```toml
//! id = "binary-collision"
//! target = 1
//! title = "Binary collision"
//! source = "Ch.2 eqs 2.8–2.10; EPL12 model section"
//! quick = true
//! [measure]
//! kind = "binary_collision"
//! [[expect]]
//! quantity = "eps_grain_grain"
//! thesis = 0.900
//! tolerance = { abs = 0.003 }
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::measure::Measure;
use crate::study::{read_text, StudyError};
use granular::EngineKind;

/// One validation case.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Stable identifier (the file name without `.toml`).
    pub id: String,
    /// Number of the target in PHYSICS.md §6.
    pub target: u32,
    /// Short title.
    pub title: String,
    /// Where the thesis's value comes from (section, equation, figure, table).
    pub source: String,
    /// Part of the CI subset (`sim_node validate --quick`).
    #[serde(default)]
    pub quick: bool,
    /// What departs from the thesis's setup (reduced size, duration, fidelity) and why.
    #[serde(default)]
    pub deviations: Option<String>,
    /// Reuse the run files of another case with identical runs (its `work/<id>` folder).
    #[serde(default)]
    pub share_work_with: Option<String>,
    /// Engine of every run of the case (`dem` | `event`); absent: each run's own `engine`
    /// (default `dem`). `sim_node validate --engine` overrides both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<EngineKind>,
    /// How the quantities are measured.
    pub measure: Measure,
    /// The comparisons with the thesis.
    pub expect: Vec<Expectation>,
}

/// A thesis value: a number or a label (a regime numeral).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ThesisValue {
    /// A number, in the unit of the expectation.
    Number(f64),
    /// A label, e.g. "IV".
    Label(String),
}

impl std::fmt::Display for ThesisValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ThesisValue::Number(v) => write!(f, "{}", fmt_given(*v)),
            ThesisValue::Label(s) => f.write_str(s),
        }
    }
}

/// How far a measured value may be from the thesis's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Tolerance {
    /// |measured − thesis| ≤ this.
    Abs(f64),
    /// |measured/thesis − 1| ≤ this.
    Rel(f64),
    /// measured in [lo, hi].
    Range([f64; 2]),
    /// The measured label is one of these.
    OneOf(Vec<String>),
}

impl std::fmt::Display for Tolerance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Tolerance::Abs(v) => write!(f, "± {}", fmt_given(*v)),
            Tolerance::Rel(v) => write!(f, "± {}%", fmt_given(100.0 * v)),
            Tolerance::Range([a, b]) => write!(f, "[{}, {}]", fmt_given(*a), fmt_given(*b)),
            Tolerance::OneOf(l) => write!(f, "one of {}", l.join(", ")),
        }
    }
}

/// A measured number with five significant digits.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor() as i32;
    if (-3..5).contains(&mag) {
        let decimals = (4 - mag).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.4e}")
    }
}

/// A number as written in a case file: at most six significant digits, no trailing zeros.
pub fn fmt_given(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor() as i32;
    if (-4..6).contains(&mag) {
        let decimals = (5 - mag).max(0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:e}")
    }
}

/// One comparison: a measured quantity against the thesis's value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    /// Name of the measured quantity (the measure kind documents its names).
    pub quantity: String,
    /// The thesis's (or the analytic) value.
    pub thesis: ThesisValue,
    /// The allowed difference.
    pub tolerance: Tolerance,
    /// Unit of `thesis` and of the measured value as reported.
    #[serde(default)]
    pub unit: String,
}

impl Expectation {
    /// Whether a measured number passes.
    pub fn passes_number(&self, measured: f64) -> bool {
        if !measured.is_finite() {
            return false;
        }
        let thesis = match self.thesis {
            ThesisValue::Number(v) => Some(v),
            ThesisValue::Label(_) => None,
        };
        match (&self.tolerance, thesis) {
            (Tolerance::Abs(t), Some(v)) => (measured - v).abs() <= *t,
            (Tolerance::Rel(t), Some(v)) => v != 0.0 && (measured / v - 1.0).abs() <= *t,
            (Tolerance::Range([lo, hi]), _) => measured >= *lo && measured <= *hi,
            _ => false,
        }
    }

    /// Whether a measured label passes.
    pub fn passes_label(&self, measured: &str) -> bool {
        match (&self.tolerance, &self.thesis) {
            (Tolerance::OneOf(l), _) => l.iter().any(|x| x == measured),
            (_, ThesisValue::Label(t)) => t == measured,
            _ => false,
        }
    }
}

impl Case {
    /// Reads and checks a case file.
    pub fn load(path: &Path) -> Result<Case, StudyError> {
        let text = read_text(path)?;
        let case: Case = toml::from_str(&text)
            .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: e.to_string() })?;
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        if case.id != stem {
            return Err(StudyError::Parse {
                path: path.display().to_string(),
                message: format!("id = \"{}\" must equal the file name \"{stem}\"", case.id),
            });
        }
        if case.expect.is_empty() {
            return Err(StudyError::Parse {
                path: path.display().to_string(),
                message: "no [[expect]] entry: a case must compare something".into(),
            });
        }
        for e in &case.expect {
            let ok = match (&e.tolerance, &e.thesis) {
                (Tolerance::Abs(t) | Tolerance::Rel(t), ThesisValue::Number(_)) => t.is_finite() && *t >= 0.0,
                (Tolerance::Range([a, b]), ThesisValue::Number(_)) => a <= b,
                (Tolerance::OneOf(l), ThesisValue::Label(_)) => !l.is_empty(),
                _ => false,
            };
            if !ok {
                return Err(StudyError::Parse {
                    path: path.display().to_string(),
                    message: format!(
                        "expect.{}: tolerance {} does not fit thesis value {}",
                        e.quantity, e.tolerance, e.thesis
                    ),
                });
            }
        }
        Ok(case)
    }

    /// The case as it runs with `engine_override` (`sim_node validate --engine`), or with the
    /// case's own `engine`: every run gets that engine. A case run with another engine than
    /// its file says is a different case: its id (so its result file and its `work/` folder)
    /// gets the suffix `@<engine>`, and the DEM results of the file are never overwritten.
    pub fn resolved(&self, engine_override: Option<EngineKind>) -> Result<Case, StudyError> {
        let mut c = self.clone();
        let own = self.engine;
        if let Some(k) = engine_override {
            if k != own.unwrap_or_default() {
                c.id = format!("{}@{}", self.id, k.name());
                c.share_work_with = self.share_work_with.as_ref().map(|w| format!("{w}@{}", k.name()));
            }
        }
        if let Some(k) = engine_override.or(own) {
            c.measure
                .set_engine(k)
                .map_err(|reason| StudyError::invalid(&format!("{}: engine", self.id), k.name(), &reason))?;
            if engine_override.is_some() {
                c.engine = Some(k);
            }
        }
        Ok(c)
    }

    /// Every `*.toml` case in `dir`, sorted by target then id.
    pub fn load_dir(dir: &Path) -> Result<Vec<Case>, StudyError> {
        let entries = std::fs::read_dir(dir).map_err(|e| StudyError::io(dir, e))?;
        let mut cases = Vec::new();
        for entry in entries {
            let path = entry.map_err(|e| StudyError::io(dir, e))?.path();
            if path.extension().is_some_and(|x| x == "toml") {
                cases.push(Case::load(&path)?);
            }
        }
        cases.sort_by(|a, b| (a.target, &a.id).cmp(&(b.target, &b.id)));
        Ok(cases)
    }
}
