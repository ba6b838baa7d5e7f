//! The sweep file and its grid, and the runner: `jobs` named worker threads take points in
//! order; each finished point is written atomically to `DIR/points/<key>.json`, and a point
//! whose file exists is not run again.
//!
//! ```toml
//! name = "falcon-large-grains"
//! [base]                      # a RunSetup (millimetres)
//! cell = "falcon"
//! n = 1000
//! radius_mm = 0.30
//! duration_s = 1.0
//! [grid]                      # axes, cartesian product; `eta` is applied last
//! eta = [0.08, 0.10, 0.12]
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::bisect::BisectSpec;
use crate::study::setup::{RunObservables, RunSetup};
use crate::study::{read_text, write_atomic, StudyError};

/// A sweep file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Name (job names, file names).
    pub name: String,
    /// The run every point starts from.
    pub base: RunSetup,
    /// Axes of a grid: parameter name → values ([`RunSetup::set`] names).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub grid: BTreeMap<String, Vec<f64>>,
    /// A bisection instead of a grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bisect: Option<BisectSpec>,
}

/// One point of a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPoint {
    /// File key (`0007`, `bisect-n3525`).
    pub key: String,
    /// The parameters that differ from the base.
    pub params: BTreeMap<String, f64>,
    /// The run.
    pub setup: RunSetup,
}

/// A finished point, as stored in its file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// File key.
    pub key: String,
    /// The parameters that differ from the base.
    pub params: BTreeMap<String, f64>,
    /// The run.
    pub setup: RunSetup,
    /// What it measured.
    pub observables: RunObservables,
    /// When it finished (Unix time, s).
    pub finished_unix_s: f64,
}

impl SweepSpec {
    /// Reads a sweep file.
    pub fn load(path: &Path) -> Result<SweepSpec, StudyError> {
        let text = read_text(path)?;
        let spec: SweepSpec = toml::from_str(&text)
            .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: e.to_string() })?;
        if spec.grid.is_empty() == spec.bisect.is_none() {
            return Err(StudyError::Parse {
                path: path.display().to_string(),
                message: "give either [grid] axes or a [bisect] section, not both or neither".into(),
            });
        }
        if spec.name.is_empty()
            || !spec.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(StudyError::Parse {
                path: path.display().to_string(),
                message: format!("name = \"{}\": letters, digits, '-' and '_' only", spec.name),
            });
        }
        spec.points()?;
        Ok(spec)
    }

    /// The grid's points in a fixed order (last axis fastest; axes sorted by name).
    pub fn points(&self) -> Result<Vec<SweepPoint>, StudyError> {
        let axes: Vec<(&String, &Vec<f64>)> = self.grid.iter().collect();
        if let Some((name, _)) = axes.iter().find(|(_, v)| v.is_empty()) {
            return Err(StudyError::invalid(&format!("grid.{name}"), "[]", "needs at least one value"));
        }
        let total: usize = axes.iter().map(|(_, v)| v.len()).product();
        let mut out = Vec::with_capacity(total);
        for i in 0..total {
            let mut rem = i;
            let mut params = BTreeMap::new();
            for (name, values) in axes.iter().rev() {
                params.insert((*name).clone(), values[rem % values.len()]);
                rem /= values.len();
            }
            let setup = apply(&self.base, &params)?;
            out.push(SweepPoint { key: format!("{i:04}"), params, setup });
        }
        Ok(out)
    }
}

/// The base with `params` applied (`eta`/`phi` last, since they depend on R and the cell).
pub fn apply(base: &RunSetup, params: &BTreeMap<String, f64>) -> Result<RunSetup, StudyError> {
    let mut s = base.clone();
    for (k, v) in params.iter().filter(|(k, _)| *k != "eta" && *k != "phi") {
        s.set(k, *v)?;
    }
    for (k, v) in params.iter().filter(|(k, _)| *k == "eta" || *k == "phi") {
        s.set(k, *v)?;
    }
    s.sim_config()?;
    Ok(s)
}

/// `DIR/points/<key>.json`.
pub fn point_path(dir: &Path, key: &str) -> PathBuf {
    dir.join("points").join(format!("{key}.json"))
}

/// A finished point's result, if its file exists, parses, is for the same setup and used the
/// calibrated number of KS classes.
pub fn load_point(dir: &Path, point: &SweepPoint) -> Option<PointResult> {
    let text = std::fs::read_to_string(point_path(dir, &point.key)).ok()?;
    let r: PointResult = serde_json::from_str(&text).ok()?;
    // A point whose statistics used another number of KS classes is stale: run it again.
    (r.setup == point.setup && r.observables.ks_classes == granular::diagnostics::CALIBRATED_CLASSES)
        .then_some(r)
}

/// Runs one point and writes its file; `max_wall_s` as in [`RunSetup::run_limited`].
pub fn run_point(dir: &Path, point: &SweepPoint, max_wall_s: Option<f64>) -> Result<PointResult, StudyError> {
    let observables = point.setup.run_limited(max_wall_s)?;
    let finished_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    let r = PointResult {
        key: point.key.clone(),
        params: point.params.clone(),
        setup: point.setup.clone(),
        observables,
        finished_unix_s,
    };
    let json = serde_json::to_vec_pretty(&r)
        .map_err(|e| StudyError::Parse { path: point.key.clone(), message: e.to_string() })?;
    write_atomic(&point_path(dir, &point.key), &json)?;
    Ok(r)
}

/// Runs every point not yet finished in `dir` on `jobs` worker threads; returns the results
/// in point order and how many were already done. `progress` gets one line per event;
/// `max_wall_s` limits each run (see [`RunSetup::run_limited`]).
pub fn run_points(
    dir: &Path,
    points: &[SweepPoint],
    jobs: usize,
    max_wall_s: Option<f64>,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<(Vec<PointResult>, usize), StudyError> {
    let mut results: Vec<Option<PointResult>> = points.iter().map(|p| load_point(dir, p)).collect();
    let done = results.iter().filter(|r| r.is_some()).count();
    if done > 0 {
        progress(&format!("{done} of {} points already done, not rerun", points.len()));
    }
    let todo: Vec<usize> = (0..points.len()).filter(|&i| results[i].is_none()).collect();
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<(usize, Result<PointResult, StudyError>)>> = Mutex::new(Vec::new());
    let workers = jobs.max(1).min(todo.len().max(1));
    std::thread::scope(|scope| {
        for w in 0..workers {
            let (next, slots, todo) = (&next, &slots, &todo);
            let spawned = std::thread::Builder::new().name(format!("sweep-worker-{w}")).spawn_scoped(
                scope,
                move || loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&i) = todo.get(k) else { break };
                    let p = &points[i];
                    progress(&format!("point {} start {:?}", p.key, p.params));
                    let r = run_point(dir, p, max_wall_s);
                    if let Ok(res) = &r {
                        let o = &res.observables;
                        let rate = o
                            .events
                            .map(|e| format!(", {e} events, {:.3e} events/s", e as f64 / o.wall_s.max(1e-9)))
                            .unwrap_or_default();
                        progress(&format!(
                            "point {} done: regime {} (T_z {:.2}) in {:.1} s ({}{rate})",
                            p.key,
                            o.regime,
                            o.t_z,
                            o.wall_s,
                            o.engine.name()
                        ));
                    }
                    let failed = r.is_err();
                    slots.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
                    if failed {
                        next.store(todo.len(), Ordering::SeqCst);
                    }
                },
            );
            if let Err(e) = spawned {
                slots
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((usize::MAX, Err(StudyError::Io { path: "worker thread".into(), source: e })));
            }
        }
    });
    for (i, r) in slots.into_inner().unwrap_or_else(|e| e.into_inner()) {
        let r = r?;
        if let Some(slot) = results.get_mut(i) {
            *slot = Some(r);
        }
    }
    let out: Vec<PointResult> = results.into_iter().flatten().collect();
    Ok((out, done))
}

/// Collects the point files of a sweep directory into `results.csv` and `results.json`;
/// returns the results and the keys still missing.
pub fn merge(dir: &Path) -> Result<(Vec<PointResult>, Vec<String>), StudyError> {
    let spec = SweepSpec::load(&dir.join("sweep.toml"))?;
    let points: Vec<SweepPoint> = if spec.grid.is_empty() {
        // A bisection: whatever points it evaluated.
        let mut v = Vec::new();
        let pdir = dir.join("points");
        if let Ok(entries) = std::fs::read_dir(&pdir) {
            for e in entries.flatten() {
                let path = e.path();
                if path.extension().is_some_and(|x| x == "json") {
                    if let Ok(r) = serde_json::from_str::<PointResult>(&read_text(&path)?) {
                        v.push(SweepPoint { key: r.key, params: r.params, setup: r.setup });
                    }
                }
            }
        }
        v.sort_by_key(|p| p.setup.n);
        v
    } else {
        spec.points()?
    };
    let mut found = Vec::new();
    let mut missing = Vec::new();
    for p in &points {
        match load_point(dir, p) {
            Some(r) => found.push(r),
            None => missing.push(p.key.clone()),
        }
    }
    let names: Vec<String> = points.first().map(|p| p.params.keys().cloned().collect()).unwrap_or_default();
    let mut csv = String::from("key,");
    for n in &names {
        csv.push_str(n);
        csv.push(',');
    }
    csv.push_str("n,packing_fraction,regime,t_z,t_xy,central_density_ratio,cluster_fraction,cluster_packing_fraction,median_z_mm,thickness_mm,wall_s\n");
    for r in &found {
        let o = &r.observables;
        csv.push_str(&r.key);
        csv.push(',');
        for n in &names {
            csv.push_str(&format!("{},", r.params.get(n).copied().unwrap_or(f64::NAN)));
        }
        csv.push_str(&format!(
            "{},{:.5},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{:.1}\n",
            o.n,
            o.packing_fraction,
            o.regime,
            o.t_z,
            o.t_xy,
            o.central_density_ratio,
            o.cluster_fraction,
            o.cluster_packing_fraction,
            o.median_z_m * 1e3,
            o.thickness_m * 1e3,
            o.wall_s
        ));
    }
    write_atomic(&dir.join("results.csv"), csv.as_bytes())?;
    let json = serde_json::to_vec_pretty(&found)
        .map_err(|e| StudyError::Parse { path: "results.json".into(), message: e.to_string() })?;
    write_atomic(&dir.join("results.json"), &json)?;
    Ok((found, missing))
}

/// Writes the spec into `dir/sweep.toml` (the copy `resume`, `point` and `merge` read).
pub fn write_spec(dir: &Path, spec: &SweepSpec) -> Result<(), StudyError> {
    let text = toml::to_string_pretty(spec)
        .map_err(|e| StudyError::Parse { path: "sweep.toml".into(), message: e.to_string() })?;
    write_atomic(&dir.join("sweep.toml"), text.as_bytes())
}
