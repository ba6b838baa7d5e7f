//! Bisection on N for the gas → cluster threshold, as the thesis finds its frontiers
//! (EPL12: the N where the KS test T_z first rejects uniformity at α = 0.01). Every
//! evaluation is a point file `bisect-n<N>.json`, so a killed bisection resumes without
//! rerunning what it evaluated.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::grid::{run_points, PointResult, SweepPoint};
use crate::study::setup::RunSetup;
use crate::study::StudyError;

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

/// Runs the bisection in `dir` (the two ends in parallel, then one midpoint at a time);
/// `max_wall_s` limits each run (see [`RunSetup::run_limited`]).
pub fn bisect(
    dir: &Path,
    base: &RunSetup,
    spec: &BisectSpec,
    jobs: usize,
    max_wall_s: Option<f64>,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<BisectOutcome, StudyError> {
    if spec.n_lo == 0 || spec.n_hi <= spec.n_lo || spec.resolution == 0 {
        return Err(StudyError::invalid(
            "bisect",
            format!("n_lo = {}, n_hi = {}, resolution = {}", spec.n_lo, spec.n_hi, spec.resolution),
            "need 0 < n_lo < n_hi and resolution ≥ 1",
        ));
    }
    let ends = [point(base, spec.n_lo), point(base, spec.n_hi)];
    let (mut evals, _) = run_points(dir, &ends, jobs.min(2), max_wall_s, progress)?;
    let (mut lo, mut hi) = (spec.n_lo, spec.n_hi);
    let bracket_ok = evals.len() == 2 && !clustered(&evals[0]) && clustered(&evals[1]);
    if bracket_ok {
        while hi - lo > spec.resolution {
            let mid = (lo + hi) / 2;
            let (r, _) = run_points(dir, &[point(base, mid)], 1, max_wall_s, progress)?;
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::study::setup::{CellKind, FidelityName, RunObservables};
    use crate::study::write_atomic;

    fn observables(n: usize, regime: &str) -> RunObservables {
        RunObservables {
            n,
            radius_m: 5e-4,
            packing_fraction: 0.0,
            regime: regime.into(),
            t_z: 0.0,
            t_xy: 0.0,
            ks_threshold: 1.628,
            ks_classes: granular::diagnostics::CALIBRATED_CLASSES,
            central_density_ratio: 1.0,
            cluster_fraction: 0.0,
            cluster_packing_fraction: 0.0,
            caged_fraction: 0.0,
            median_z_m: 0.0,
            thickness_m: 0.0,
            compartment_fractions: [0.25; 4],
            mean_speed_mps: 0.0,
            samples: 1,
            dt_s: 1e-6,
            steps: 0,
            wall_s: 0.0,
            engine: Default::default(),
            events: None,
        }
    }

    #[test]
    fn bisection_brackets_the_threshold_from_stored_points_without_running() {
        // Every N in [100, 200] already has a result file (gas below 163, cluster from 163):
        // the bisection must read them, run nothing, and stop within the resolution.
        let dir = std::env::temp_dir().join(format!("sg-bisect-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let base = RunSetup {
            cell: CellKind::Piston,
            n: 0,
            radius_mm: None,
            side_mm: None,
            gap_mm: None,
            amplitude_mm: None,
            ratio: None,
            frequency_hz: None,
            duration_s: 1.0,
            stats_from_s: None,
            fidelity: FidelityName::Fast,
            seed: 0,
            engine: Default::default(),
        };
        for n in 100..=200 {
            let p = point(&base, n);
            let r = PointResult {
                key: p.key.clone(),
                params: p.params.clone(),
                setup: p.setup.clone(),
                observables: observables(n, if n < 163 { "I" } else { "III" }),
                finished_unix_s: 0.0,
            };
            let path = crate::sweep::grid::point_path(&dir, &p.key);
            write_atomic(&path, &serde_json::to_vec(&r).unwrap()).unwrap();
        }
        let spec = BisectSpec { n_lo: 100, n_hi: 200, resolution: 10 };
        let out = bisect(&dir, &base, &spec, 2, None, &|_| {}).unwrap();
        assert!(out.bracket_ok);
        assert!(out.n_gas < 163 && out.n_clustered >= 163, "{} {}", out.n_gas, out.n_clustered);
        assert!(out.n_clustered - out.n_gas <= 10);
        let visited: Vec<usize> = out.evaluations.iter().map(|e| e.setup.n).collect();
        assert_eq!(visited, vec![100, 150, 162, 168, 175, 200]);
        assert_eq!(evaluations_needed(&spec), 6);
        // A bracket that does not hold gives no threshold.
        let bad = BisectSpec { n_lo: 170, n_hi: 200, resolution: 10 };
        let out = bisect(&dir, &base, &bad, 1, None, &|_| {}).unwrap();
        assert!(!out.bracket_ok && out.threshold_n().is_nan());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
