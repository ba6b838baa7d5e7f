//! Runs validation cases and compares them with the thesis. A case whose estimated cost is
//! above the budget is listed as not run, with the estimate, never guessed.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::case::{fmt_num, Case, ThesisValue};
use super::measure::{MeasureContext, Measurement};
use crate::study::{write_atomic, StudyError};
use granular::EngineKind;

/// Outcome of a case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CaseStatus {
    /// Every comparison within tolerance.
    Pass,
    /// At least one comparison outside tolerance.
    Fail,
    /// Not run: too expensive for the budget.
    NotRun,
    /// The run stopped on an error.
    Error,
}

impl CaseStatus {
    /// Word used in the console and the report.
    pub fn word(self) -> &'static str {
        match self {
            CaseStatus::Pass => "pass",
            CaseStatus::Fail => "FAIL",
            CaseStatus::NotRun => "not run",
            CaseStatus::Error => "ERROR",
        }
    }
}

/// One comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckResult {
    /// Quantity.
    pub quantity: String,
    /// Measured value, formatted ("missing" if the measurement did not produce it).
    pub measured: String,
    /// Thesis value, formatted.
    pub thesis: String,
    /// Tolerance, formatted.
    pub tolerance: String,
    /// Unit.
    pub unit: String,
    /// Within tolerance.
    pub pass: bool,
}

/// A case's result, as stored in `results/<id>.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// Case id.
    pub id: String,
    /// PHYSICS.md §6 target number.
    pub target: u32,
    /// Title.
    pub title: String,
    /// Thesis source.
    pub source: String,
    /// Part of the CI subset.
    pub quick: bool,
    /// Outcome.
    pub status: CaseStatus,
    /// Comparisons.
    pub checks: Vec<CheckResult>,
    /// What was measured (absent when not run).
    pub measurement: Option<Measurement>,
    /// Estimated single-core cost (s).
    pub estimated_core_s: f64,
    /// Wall-clock time of the run (s).
    pub wall_s: f64,
    /// Engine used.
    pub engine: String,
    /// Departures from the thesis's setup.
    pub deviations: Option<String>,
    /// Why not run, or the error.
    pub reason: Option<String>,
    /// The case as it was run (JSON), so that `--reuse` only reuses results of an unchanged case.
    #[serde(default)]
    pub case_json: String,
    /// Number of KS classes k of the regime tests (results written before k was calibrated
    /// read as 100 and are not reused).
    #[serde(default = "granular::diagnostics::ks::uncalibrated_classes")]
    pub ks_classes: usize,
}

/// Options of a validation run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder (`results/`, `work/`, report).
    pub out_dir: PathBuf,
    /// Cases above this estimated single-core cost (s) are not run.
    pub budget_core_s: f64,
    /// Worker threads for the runs inside a case.
    pub jobs: usize,
    /// Reuse `results/<id>.json` from an earlier run of the unchanged case when present,
    /// whether it passed, failed or stopped on an error (delete the file to retry).
    pub reuse: bool,
    /// Run every case with this engine (`sim_node validate --engine`) instead of the one its
    /// file names; see [`Case::resolved`] for the ids such runs get.
    pub engine: Option<EngineKind>,
    /// Wall-clock limit of each run inside a case (s); a run past it stops the case with an
    /// error saying how far it got and its events/s.
    pub max_run_wall_s: Option<f64>,
}

/// Compares a measurement with a case's expectations.
pub fn compare(case: &Case, m: &Measurement) -> Vec<CheckResult> {
    case.expect
        .iter()
        .map(|e| {
            let (measured, pass) = match (&e.thesis, m.numbers.get(&e.quantity), m.labels.get(&e.quantity)) {
                (_, Some(v), _) => (fmt_num(*v), e.passes_number(*v)),
                (ThesisValue::Label(_), None, Some(l)) => (l.clone(), e.passes_label(l)),
                _ => ("missing".to_string(), false),
            };
            CheckResult {
                quantity: e.quantity.clone(),
                measured,
                thesis: e.thesis.to_string(),
                tolerance: e.tolerance.to_string(),
                unit: e.unit.clone(),
                pass,
            }
        })
        .collect()
}

/// Runs one case (or lists it as not run), stores its result and returns it.
pub fn run_case(
    case: &Case,
    opts: &RunOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<CaseResult, StudyError> {
    let resolved = case.resolved(opts.engine)?;
    let case = &resolved;
    let result_path = opts.out_dir.join("results").join(format!("{}.json", case.id));
    let case_json = serde_json::to_string(case)
        .map_err(|e| StudyError::Parse { path: case.id.clone(), message: e.to_string() })?;
    if opts.reuse {
        if let Some(r) = std::fs::read_to_string(&result_path)
            .ok()
            .and_then(|t| serde_json::from_str::<CaseResult>(&t).ok())
        {
            if r.status != CaseStatus::NotRun
                && r.case_json == case_json
                && r.ks_classes == granular::diagnostics::CALIBRATED_CLASSES
            {
                progress(&format!("{}: reusing {}", case.id, result_path.display()));
                return Ok(r);
            }
        }
    }
    let estimated_core_s = case.measure.estimated_core_s()?;
    let mut result = CaseResult {
        id: case.id.clone(),
        target: case.target,
        title: case.title.clone(),
        source: case.source.clone(),
        quick: case.quick,
        status: CaseStatus::NotRun,
        checks: Vec::new(),
        measurement: None,
        estimated_core_s,
        wall_s: 0.0,
        engine: case.measure.engine_label(),
        deviations: case.deviations.clone(),
        reason: None,
        case_json,
        ks_classes: granular::diagnostics::CALIBRATED_CLASSES,
    };
    if estimated_core_s > opts.budget_core_s {
        let rate = if result.engine == "event" {
            format!("{:.0} grain-s/s (event engine)", crate::study::setup::EVENT_GRAIN_S_PER_CORE_S)
        } else {
            format!("{:.0e} particle-steps/s", crate::study::setup::PARTICLE_STEPS_PER_CORE_S)
        };
        result.reason = Some(format!(
            "estimated {} of one core at {rate} (budget {} s)",
            human_duration(estimated_core_s),
            super::case::fmt_given(opts.budget_core_s)
        ));
    } else {
        let started = Instant::now();
        let ctx = MeasureContext {
            work_dir: opts.out_dir.join("work").join(case.share_work_with.as_ref().unwrap_or(&case.id)),
            jobs: opts.jobs,
            max_run_wall_s: opts.max_run_wall_s,
        };
        match case.measure.run(&ctx, progress) {
            Ok(mut m) => {
                if m.run_wall_s == 0.0 {
                    m.run_wall_s = started.elapsed().as_secs_f64();
                }
                result.checks = compare(case, &m);
                result.status = if !m.errors.is_empty() {
                    result.reason = Some(m.errors.join("; "));
                    CaseStatus::Error
                } else if result.checks.iter().all(|c| c.pass) {
                    CaseStatus::Pass
                } else {
                    CaseStatus::Fail
                };
                result.measurement = Some(m);
            }
            Err(e) => {
                result.status = CaseStatus::Error;
                result.reason = Some(e.to_string());
            }
        }
        result.wall_s = started.elapsed().as_secs_f64();
    }
    let json = serde_json::to_vec_pretty(&result)
        .map_err(|e| StudyError::Parse { path: result_path.display().to_string(), message: e.to_string() })?;
    write_atomic(&result_path, &json)?;
    Ok(result)
}

/// The engine of a result as the report writes it: `dem`, `event`, `dem+event`, `none`
/// (results written before engines could be chosen name the soft-sphere DEM in words, also
/// for analytic values).
pub fn engine_name(r: &CaseResult) -> &str {
    if r.engine.starts_with("soft-sphere") {
        if r.measurement.as_ref().is_some_and(|m| m.fidelity == "analytic") {
            "none"
        } else {
            "dem"
        }
    } else {
        &r.engine
    }
}

/// Wall-clock time of the case's simulations (s), reused runs included.
pub fn run_time_s(r: &CaseResult) -> f64 {
    r.measurement.as_ref().map(|m| m.run_wall_s).filter(|t| *t > 0.0).unwrap_or(r.wall_s)
}

/// "3.2 h", "12 min", "40 s".
pub fn human_duration(s: f64) -> String {
    if s >= 7200.0 {
        format!("{:.1} h", s / 3600.0)
    } else if s >= 120.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{s:.0} s")
    }
}

/// One console line for a case.
pub fn summary_line(r: &CaseResult) -> String {
    let detail: Vec<String> = r
        .checks
        .iter()
        .map(|c| {
            format!(
                "{} = {}{} (thesis {} {})",
                c.quantity,
                c.measured,
                unit_sfx(&c.unit),
                c.thesis,
                c.tolerance
            )
        })
        .collect();
    let tail = match r.status {
        CaseStatus::NotRun => r.reason.clone().unwrap_or_default(),
        CaseStatus::Error if r.checks.is_empty() => r.reason.clone().unwrap_or_default(),
        CaseStatus::Error => {
            format!("{}; {}; {:.1} s", r.reason.clone().unwrap_or_default(), detail.join(", "), run_time_s(r))
        }
        _ => format!("{}; {:.1} s", detail.join(", "), run_time_s(r)),
    };
    format!("{:<7} target {:>2} {}: [{}] {}", r.status.word(), r.target, r.id, engine_name(r), tail)
}

fn unit_sfx(u: &str) -> String {
    if u.is_empty() {
        String::new()
    } else {
        format!(" {u}")
    }
}

/// Loads the stored results of `out_dir/results`.
pub fn load_results(out_dir: &Path) -> Vec<CaseResult> {
    let mut v: Vec<CaseResult> = std::fs::read_dir(out_dir.join("results"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path()).ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect();
    v.sort_by(|a, b| (a.target, &a.id).cmp(&(b.target, &b.id)));
    v
}
