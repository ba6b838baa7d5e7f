//! Bisection on N for the gas → cluster threshold, as the thesis finds its frontiers
//! (EPL12: the N where the KS test T_z first rejects uniformity at α = 0.01). Every
//! evaluation is a point file `bisect-n<N>.json`, so a killed bisection resumes without
//! rerunning what it evaluated.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::grid::{run_points, PointResult, SweepPoint};
use crate::validation::setup::RunSetup;
use crate::validation::ValidationError;

/// The `[bisect]` section of a sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BisectSpec {
    /// Smallest N (expected gas).
    pub n_lo: usize,
    /// Largest N (expected clustered).
    pub n_hi: usize,
    /// Stop when the bracket is this narrow (grains).
    pub resolution: usize,
}

/// Result of a bisection.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BisectOutcome {
    /// Largest N found gas (regime I).
    pub n_gas: usize,
    /// Smallest N found clustered (any other regime).
    pub n_clustered: usize,
    /// Whether the starting bracket held (gas at n_lo, clustered at n_hi).
    pub bracket_ok: bool,
    /// Every evaluation, by N.
    pub evaluations: Vec<PointResult>,
}

impl BisectOutcome {
    /// Threshold estimate: the bracket's midpoint (NaN if the bracket did not hold).
    pub fn threshold_n(&self) -> f64 {
        if self.bracket_ok {
            0.5 * (self.n_gas + self.n_clustered) as f64
        } else {
            f64::NAN
        }
    }
}

fn point(base: &RunSetup, n: usize) -> SweepPoint {
    let mut setup = base.clone();
    setup.n = n;
    let mut params = std::collections::BTreeMap::new();
    params.insert("n".to_string(), n as f64);
    SweepPoint { key: format!("bisect-n{n}"), params, setup }
}

fn clustered(r: &PointResult) -> bool {
    r.observables.regime != "I"
}

/// Number of evaluations a bisection makes (for cost estimates): the two ends plus
/// ⌈log2((hi − lo)/resolution)⌉ midpoints.
pub fn evaluations_needed(spec: &BisectSpec) -> usize {
    let span = spec.n_hi.saturating_sub(spec.n_lo) as f64 / spec.resolution.max(1) as f64;
    2 + span.max(1.0).log2().ceil() as usize
}

/// Runs the bisection in `dir` (the two ends in parallel, then one midpoint at a time).
pub fn bisect(
    dir: &Path,
    base: &RunSetup,
    spec: &BisectSpec,
    jobs: usize,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<BisectOutcome, ValidationError> {
    if spec.n_lo == 0 || spec.n_hi <= spec.n_lo || spec.resolution == 0 {
        return Err(ValidationError::invalid(
            "bisect",
            format!("n_lo = {}, n_hi = {}, resolution = {}", spec.n_lo, spec.n_hi, spec.resolution),
            "need 0 < n_lo < n_hi and resolution ≥ 1",
        ));
    }
    let ends = [point(base, spec.n_lo), point(base, spec.n_hi)];
    let (mut evals, _) = run_points(dir, &ends, jobs.min(2), progress)?;
    let (mut lo, mut hi) = (spec.n_lo, spec.n_hi);
    let bracket_ok = evals.len() == 2 && !clustered(&evals[0]) && clustered(&evals[1]);
    if bracket_ok {
        while hi - lo > spec.resolution {
            let mid = (lo + hi) / 2;
            let (r, _) = run_points(dir, &[point(base, mid)], 1, progress)?;
            let Some(r) = r.into_iter().next() else { break };
            if clustered(&r) {
                hi = mid;
            } else {
                lo = mid;
            }
            evals.push(r);
        }
    } else {
        progress(&format!(
            "bracket does not hold: N = {} is {}, N = {} is {}",
            spec.n_lo,
            evals.first().map(|r| r.observables.regime.as_str()).unwrap_or("?"),
            spec.n_hi,
            evals.get(1).map(|r| r.observables.regime.as_str()).unwrap_or("?")
        ));
    }
    evals.sort_by_key(|r| r.setup.n);
    Ok(BisectOutcome { n_gas: lo, n_clustered: hi, bracket_ok, evaluations: evals })
}
