//! The clustered benchmark cases of issue 14 (`bench --case`): a shipped protocol's cell and
//! gravity, warmed up into its clustered state by the event engine, stored, and then run by
//! either engine from that same state over a measured window ([`super::window`]).
//!
//! A stored state (`recordings/bench/<case>-seed<k>.state.json.zst`) holds every grain's
//! position, velocity and angular velocity after `warmup_s` of the engine-level run (the
//! preset's nominal drive from t = 0, no ramp, the protocol's gravity profile), with a hash
//! of the configuration it was made with: a state made for another configuration is refused,
//! not used. The window then starts at t = 0 of a new engine, so the drive phase continues
//! (the warm-ups are whole drive periods) and the gravity profile starts again.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::StudyError;
use crate::protocol::Protocol;
use crate::run::{RunOptions, RunPlan};
use granular::event::EventEngine;
use granular::{
    AccelerationField, CellMotion, Engine, EngineKind, Fidelity, GrainInit, SimConfig, SoftSphereEngine,
};

/// A clustered benchmark case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusteredCase {
    /// Name on the command line.
    pub name: &'static str,
    /// Shipped protocol whose cell, grains and gravity it runs.
    pub protocol: &'static str,
    /// Event-engine warm-up into the clustered state (s; whole drive periods).
    pub warmup_s: f64,
    /// Measured window from the stored state (s).
    pub window_s: f64,
}

/// The cases: the ISS clustering state (set S, N = 4000, ISS profile, a complete cluster
/// after 10 s) and the Falcon replica's dense cluster (N = 6800, microgravity).
pub const CLUSTERED_CASES: &[ClusteredCase] = &[
    ClusteredCase { name: "iss-cluster", protocol: "iss-clustering", warmup_s: 10.0, window_s: 1.0 },
    ClusteredCase { name: "falcon-6800", protocol: "falcon-dense-cluster", warmup_s: 2.0, window_s: 0.25 },
];

/// A case by name.
pub fn clustered_case(name: &str) -> Result<ClusteredCase, StudyError> {
    CLUSTERED_CASES.iter().copied().find(|c| c.name == name).ok_or_else(|| StudyError::Invalid {
        field: "case".into(),
        value: name.into(),
        reason: format!(
            "unknown; one of {}",
            CLUSTERED_CASES.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
        ),
    })
}

/// A warmed-up state as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredState {
    /// Case name.
    pub case: String,
    /// Placement seed.
    pub seed: u64,
    /// Warm-up (s).
    pub warmup_s: f64,
    /// Hash of the configuration the state was made with (see [`config_hash`]).
    pub config_hash: String,
    /// Positions (m).
    pub pos: Vec<[f64; 3]>,
    /// Velocities (m/s).
    pub vel: Vec<[f64; 3]>,
    /// Angular velocities (rad/s).
    pub omega: Vec<[f64; 3]>,
}

impl StoredState {
    /// The grains to start an engine from.
    pub fn grains(&self) -> Vec<GrainInit> {
        let v = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
        (0..self.pos.len())
            .map(|i| GrainInit {
                species: 0,
                pos: v(&self.pos[i]),
                vel: v(&self.vel[i]),
                omega: v(&self.omega[i]),
            })
            .collect()
    }

    /// FNV-1a of every stored number's bits: names the state in a DEM reference.
    pub fn hash(&self) -> String {
        let words = self.pos.iter().chain(&self.vel).chain(&self.omega).flatten();
        let h = words.fold(0xcbf2_9ce4_8422_2325_u64, |h, x| (h ^ x.to_bits()).wrapping_mul(0x100_0000_01b3));
        format!("{h:016x}")
    }
}

/// FNV-1a of the configuration's debug form: a changed cell, material, gravity or fidelity
/// changes it.
pub fn config_hash(config: &SimConfig, gravity: &str) -> String {
    let key = format!("{config:?}{gravity}");
    let h =
        key.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
    format!("{h:016x}")
}

/// One case resolved from its protocol: the engine configuration and the gravity.
pub struct CaseSetup {
    /// The case.
    pub case: ClusteredCase,
    /// The run plan of the protocol (its config at the chosen fidelity and seed).
    pub plan: RunPlan,
}

impl CaseSetup {
    /// Resolves `case` from the protocols in `protocols_dir` at `fidelity` and `seed`.
    pub fn new(
        case: ClusteredCase,
        protocols_dir: &Path,
        fidelity: Fidelity,
        seed: u64,
    ) -> Result<Self, StudyError> {
        let path = protocols_dir.join(format!("{}.toml", case.protocol));
        let protocol = Protocol::load(&path)
            .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: e.to_string() })?;
        let options = RunOptions { seed: Some(seed), fidelity: Some(fidelity), ..RunOptions::default() };
        let plan = RunPlan::new(protocol, &options)
            .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: format!("{e:#}") })?;
        Ok(CaseSetup { case, plan })
    }

    /// Whether the cell is the Falcon replica's moving box.
    pub fn falcon(&self) -> bool {
        self.plan.config.cell.motion == CellMotion::WholeBox
    }

    /// The configuration hash a stored state of this case must carry (fidelity excluded:
    /// the warm-up is always the event engine's).
    pub fn state_hash_key(&self) -> String {
        let mut c = self.plan.config.clone();
        c.integration.steps_per_contact = Fidelity::Paper.steps_per_contact();
        config_hash(&c, &format!("{:?}", self.plan.gravity))
    }

    fn gravity(&self) -> Result<Box<dyn AccelerationField>, StudyError> {
        let field = self.plan.gravity.build(self.plan.config.seed);
        Ok(Box::new(field.map_err(|e| StudyError::invalid("gravity", 0.0, &e.to_string()))?))
    }

    /// Warms the case up from its seeded placement with the event engine; `progress` gets
    /// the simulated time every 0.1 s.
    pub fn warm_up(&self, mut progress: impl FnMut(f64)) -> Result<StoredState, StudyError> {
        let mut e = EventEngine::new(self.plan.config.clone())?;
        e.set_gravity(self.gravity()?);
        let dt = e.dt_s();
        let chunk = ((0.1 / dt).round() as u64).max(1);
        let total = (self.case.warmup_s / dt).round() as u64;
        while e.step_index() < total {
            e.run_steps(chunk.min(total - e.step_index()))?;
            progress(e.time_s());
        }
        let g = e.grains();
        let a = |v: &Vector3<f64>| [v.x, v.y, v.z];
        Ok(StoredState {
            case: self.case.name.into(),
            seed: self.plan.config.seed,
            warmup_s: self.case.warmup_s,
            config_hash: self.state_hash_key(),
            pos: g.pos.iter().map(a).collect(),
            vel: g.vel.iter().map(a).collect(),
            omega: g.omega.iter().map(a).collect(),
        })
    }

    /// An engine of `kind` started from `state`, with the case's gravity.
    pub fn engine_from(&self, kind: EngineKind, state: &StoredState) -> Result<Box<dyn Engine>, StudyError> {
        let key = self.state_hash_key();
        if state.config_hash != key || state.case != self.case.name {
            return Err(StudyError::Invalid {
                field: "stored state".into(),
                value: format!("{} {}", state.case, state.config_hash),
                reason: format!(
                    "was made for another configuration than {} {key} (warm it up again: bench --case {} --warm-up)",
                    self.case.name,
                    self.case.name
                ),
            });
        }
        let init = state.grains();
        let cfg = self.plan.config.clone();
        let mut e: Box<dyn Engine> = match kind {
            EngineKind::Dem => Box::new(SoftSphereEngine::from_grains(cfg, &init)?),
            EngineKind::Event => Box::new(EventEngine::from_grains(cfg, &init)?),
        };
        e.set_gravity(self.gravity()?);
        Ok(e)
    }
}

/// Where the stored files of the benchmark cases live: `recordings/bench/`.
pub fn bench_dir(repo_root: &Path) -> PathBuf {
    repo_root.join("recordings").join("bench")
}

/// File of a case's stored state.
pub fn state_path(dir: &Path, case: &str, seed: u64) -> PathBuf {
    dir.join(format!("{case}-seed{seed}.state.json.zst"))
}

/// File of a case's DEM reference window from the state of `seed`.
pub fn reference_path(dir: &Path, case: &str, seed: u64) -> PathBuf {
    dir.join(format!("{case}-seed{seed}.dem.json"))
}

/// Reads a stored state.
pub fn read_state(path: &Path) -> Result<StoredState, StudyError> {
    let io = |e: std::io::Error| StudyError::Io { path: path.display().to_string(), source: e };
    let bytes = std::fs::read(path).map_err(io)?;
    let json = zstd::decode_all(bytes.as_slice()).map_err(io)?;
    serde_json::from_slice(&json)
        .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: e.to_string() })
}

/// Writes a stored state (zstd-compressed JSON, atomically).
pub fn write_state(path: &Path, state: &StoredState) -> Result<(), StudyError> {
    let io = |e: std::io::Error| StudyError::Io { path: path.display().to_string(), source: e };
    let json = serde_json::to_vec(state)
        .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: e.to_string() })?;
    let bytes = zstd::encode_all(json.as_slice(), 19).map_err(io)?;
    super::write_atomic(path, &bytes)
}

/// A DEM reference window and the state it started from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemReference {
    /// [`StoredState::hash`] of the state.
    pub state_hash: String,
    /// `paper` or `fast`.
    pub fidelity: String,
    /// What the DEM measured.
    pub window: super::window::WindowObservables,
}

/// Reads a DEM reference.
pub fn read_reference(path: &Path) -> Result<DemReference, StudyError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| StudyError::Io { path: path.display().to_string(), source: e })?;
    serde_json::from_str(&text)
        .map_err(|e| StudyError::Parse { path: path.display().to_string(), message: e.to_string() })
}

/// Measures `kind` over the case's window from `state` (or `window_s` if given).
pub fn run_window(
    setup: &CaseSetup,
    kind: EngineKind,
    state: &StoredState,
    window_s: Option<f64>,
) -> Result<super::window::WindowObservables, StudyError> {
    let mut e = setup.engine_from(kind, state)?;
    super::window::measure_window(
        e.as_mut(),
        &setup.plan.config.cell,
        setup.falcon(),
        window_s.unwrap_or(setup.case.window_s),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn protocols() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/protocols")
    }

    #[test]
    fn a_state_made_for_another_configuration_is_refused() {
        let case = clustered_case("iss-cluster").unwrap_or(CLUSTERED_CASES[0]);
        let setup = CaseSetup::new(case, &protocols(), Fidelity::Fast, 1).unwrap_or_else(|e| panic!("{e}"));
        let state = StoredState {
            case: case.name.into(),
            seed: 1,
            warmup_s: case.warmup_s,
            config_hash: setup.state_hash_key(),
            pos: vec![[0.0, 0.0, 0.0]],
            vel: vec![[0.0; 3]],
            omega: vec![[0.0; 3]],
        };
        // The right hash gets past the check (then the engine refuses 1 grain for 4000 or
        // accepts it: either way not the configuration error).
        let right =
            setup.engine_from(EngineKind::Event, &state).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(!right.contains("another configuration"), "{right}");
        let wrong = StoredState { config_hash: "0000000000000000".into(), ..state };
        let err =
            setup.engine_from(EngineKind::Event, &wrong).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("another configuration") && err.contains("--warm-up"), "{err}");
        assert!(clustered_case("nope").is_err());
    }

    #[test]
    fn stored_states_round_trip_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("clustered-{}", std::process::id()));
        let path = state_path(&dir, "x", 3);
        // Positions, velocities and spins of the sizes a state holds, from random bits: with
        // serde_json's default float parser some of them came back one ULP off.
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = |scale: f64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (f64::from_bits(0x3ff0_0000_0000_0000 | (x >> 12)) - 1.5) * scale
        };
        let mut triples =
            |n: usize, scale: f64| (0..n).map(|_| [next(scale), next(scale), next(scale)]).collect();
        let state = StoredState {
            case: "x".into(),
            seed: 3,
            warmup_s: 1.0,
            config_hash: "h".into(),
            pos: triples(3000, 0.03),
            vel: triples(3000, 0.5),
            omega: triples(3000, 2000.0),
        };
        write_state(&path, &state).unwrap_or_else(|e| panic!("{e}"));
        let back = read_state(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.hash(), state.hash());
        assert_eq!(back, state);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
