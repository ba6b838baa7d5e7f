//! Evaluating a protocol's checks on observations — plain data, whatever carried them
//! (the running engine, a recording's science telemetry, a test).

use serde::{Deserialize, Serialize};

use super::types::{Check, CheckKind, CompartmentState, KsExpectation};
use granular::diagnostics::regime::Regime;

/// Sample times are whole engine steps, so a sample meant for the end of a window can land
/// up to half a step after it: windows are widened by this much (far below any science
/// sampling period).
pub const WINDOW_SLACK_S: f64 = 1e-6;

/// One sample of the science observables the checks read (PHYSICS.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Simulated time of the grain snapshot (s).
    pub t_s: f64,
    /// Regime I–IV (§4.2); `None` when it could not be computed.
    pub regime: Option<Regime>,
    /// T_z, the binned KS statistic of z against uniform (§4.2).
    pub ks_z_statistic: f64,
    /// K_α that T_z is compared with.
    pub ks_threshold: f64,
    /// Cluster position: median grain z (m), positive towards the top piston (§4.5).
    pub cluster_z_m: f64,
    /// Granular temperature (J, §4.8).
    pub granular_temperature_j: f64,
    /// Grains in compartments 1–4 of the Maxwell-demon cell (§4.6), `None` elsewhere.
    pub compartment_counts: Option<[u32; 4]>,
}

/// The verdict on one check.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CheckOutcome {
    /// The check's name: its `name` in the file, else `checks[i] <kind>`.
    pub name: String,
    /// What was checked, in words.
    pub description: String,
    /// Whether it passed.
    pub passed: bool,
    /// What was measured (or why nothing could be).
    pub measured: String,
    /// What was expected.
    pub expected: String,
}

impl CheckKind {
    /// The kind's file spelling.
    pub fn name(&self) -> &'static str {
        match self {
            CheckKind::Regime { .. } => "regime",
            CheckKind::ClusterPosition { .. } => "cluster_position",
            CheckKind::Ks { .. } => "ks",
            CheckKind::Compartments { .. } => "compartments",
            CheckKind::Temperature { .. } => "temperature",
        }
    }
}

/// Evaluates every check on `observations` (any order). A check whose window holds no
/// usable observation fails, saying so.
pub fn evaluate(checks: &[Check], observations: &[Observation]) -> Vec<CheckOutcome> {
    checks.iter().enumerate().map(|(i, c)| evaluate_one(i, c, observations)).collect()
}

fn evaluate_one(index: usize, check: &Check, observations: &[Observation]) -> CheckOutcome {
    let name = check.name.clone().unwrap_or_else(|| format!("checks[{index}] {}", check.kind.name()));
    let window = format!("t = {} … {} s", check.from_s, check.to_s);
    let in_window: Vec<&Observation> = observations
        .iter()
        .filter(|o| o.t_s >= check.from_s - WINDOW_SLACK_S && o.t_s <= check.to_s + WINDOW_SLACK_S)
        .collect();
    let (description, expected, verdict) = match &check.kind {
        CheckKind::Regime { expect, min_fraction } => {
            let samples: Vec<bool> =
                in_window.iter().filter_map(|o| o.regime).map(|r| expect.matches(r)).collect();
            let what = match expect {
                super::types::RegimeExpectation::Cluster => "cluster (partial or complete)".to_string(),
                e => e.name().to_string(),
            };
            (
                format!("regime is {what}, {window}"),
                format!("{what} in ≥ {:.0} % of samples", min_fraction * 100.0),
                share(&samples, *min_fraction, in_window.len(), "with a regime"),
            )
        }
        CheckKind::Ks { expect, min_fraction } => {
            let samples: Vec<bool> = in_window
                .iter()
                .filter(|o| o.ks_z_statistic.is_finite() && o.ks_threshold.is_finite())
                .map(|o| match expect {
                    KsExpectation::Uniform => o.ks_z_statistic <= o.ks_threshold,
                    KsExpectation::Clustered => o.ks_z_statistic > o.ks_threshold,
                })
                .collect();
            let rule = match expect {
                KsExpectation::Uniform => "T_z ≤ K_α (uniform)",
                KsExpectation::Clustered => "T_z > K_α (clustered)",
            };
            (
                format!("KS test on z finds {}, {window}", expect.name()),
                format!("{rule} in ≥ {:.0} % of samples", min_fraction * 100.0),
                share(&samples, *min_fraction, in_window.len(), "with a KS value"),
            )
        }
        CheckKind::Compartments { expect, min_fraction } => {
            let samples: Vec<bool> = in_window
                .iter()
                .filter_map(|o| o.compartment_counts)
                .map(|c| CompartmentState::classify(c) == Some(*expect))
                .collect();
            (
                format!("compartments show {}, {window}", expect.name()),
                format!("{} in ≥ {:.0} % of samples", expect.name(), min_fraction * 100.0),
                share(&samples, *min_fraction, in_window.len(), "with compartment counts"),
            )
        }
        CheckKind::ClusterPosition { expect_z_m, tolerance_m } => {
            let v: Vec<f64> = in_window.iter().map(|o| o.cluster_z_m).filter(|z| z.is_finite()).collect();
            let verdict = mean(&v).map(|m| {
                let ok = (m - expect_z_m).abs() <= *tolerance_m;
                (ok, format!("mean z_cl = {:+.2} mm over {} samples", m * 1e3, v.len()))
            });
            (
                format!("cluster position, {window}"),
                format!("z_cl = {:+.2} ± {:.2} mm", expect_z_m * 1e3, tolerance_m * 1e3),
                verdict,
            )
        }
        CheckKind::Temperature { min_j, max_j } => {
            let v: Vec<f64> =
                in_window.iter().map(|o| o.granular_temperature_j).filter(|x| x.is_finite()).collect();
            let bounds = match (min_j, max_j) {
                (Some(lo), Some(hi)) => format!("{lo:.3e} J ≤ T ≤ {hi:.3e} J"),
                (Some(lo), None) => format!("T ≥ {lo:.3e} J"),
                (None, Some(hi)) => format!("T ≤ {hi:.3e} J"),
                (None, None) => "any T".to_string(),
            };
            let verdict = mean(&v).map(|m| {
                let ok = min_j.is_none_or(|lo| m >= lo) && max_j.is_none_or(|hi| m <= hi);
                (ok, format!("mean T = {m:.3e} J over {} samples", v.len()))
            });
            (format!("granular temperature, {window}"), format!("window mean {bounds}"), verdict)
        }
    };
    let (passed, measured) = verdict.unwrap_or_else(|| {
        let why = if in_window.is_empty() {
            format!("no observation in the window {window} ({} observations in all)", observations.len())
        } else {
            format!(
                "none of the {} observations in the window has the value this check needs",
                in_window.len()
            )
        };
        (false, why)
    });
    CheckOutcome { name, description, passed, measured, expected }
}

/// Share of matching samples against `min_fraction`; `None` when there is no sample.
fn share(samples: &[bool], min_fraction: f64, in_window: usize, usable: &str) -> Option<(bool, String)> {
    if samples.is_empty() {
        return None;
    }
    let hits = samples.iter().filter(|&&b| b).count();
    let frac = hits as f64 / samples.len() as f64;
    let skipped = in_window - samples.len();
    let note =
        if skipped > 0 { format!(" ({} of {in_window} {usable})", samples.len()) } else { String::new() };
    Some((frac >= min_fraction, format!("{hits} of {} samples ({:.0} %){note}", samples.len(), frac * 100.0)))
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}
