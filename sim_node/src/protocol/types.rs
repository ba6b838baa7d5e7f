//! The checked protocol's parts, in SI units (metres, seconds, radians, joules).

use serde::{Deserialize, Serialize};

use granular::diagnostics::regime::Regime;
use granular::{EngineKind, Fidelity, Integrator, WallId};

pub use crate::instrument::drive::PistonSel;

/// `[material]`: overrides of the preset's contact law (PHYSICS.md §2.11); `None` keeps the
/// preset's value (ε = 0.9; μ = 0.2, or 0.7 for the bi-disperse cell).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MaterialOverrides {
    /// Normal restitution ε, in (0, 1].
    pub restitution: Option<f64>,
    /// Grain–grain Coulomb friction μ.
    pub friction: Option<f64>,
    /// Grain–wall friction (default: the grain–grain value).
    pub wall_friction: Option<f64>,
}

/// `[engine]`: time step and integrator settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EngineSettings {
    /// Which engine runs the cell: soft-sphere DEM (`"dem"`) or event-driven hard spheres
    /// (`"event"`). `None` when the protocol does not say: then `sim_node run` picks the DEM,
    /// or the event engine under `--pace realtime`. The command line may override.
    pub kind: Option<EngineKind>,
    /// dt = Δt_c/100 (paper, the default) or Δt_c/25 (fast); the command line may override.
    pub fidelity: Fidelity,
    /// Velocity Verlet (`"verlet"`, the default) or the thesis's literal scheme (`"thesis"`).
    pub integrator: Integrator,
    /// Calibrate the dashpot so the measured restitution is ε (default true, PHYSICS.md §1.6).
    pub calibrate_damping: bool,
}

impl Default for EngineSettings {
    fn default() -> Self {
        EngineSettings {
            kind: None,
            fidelity: Fidelity::Paper,
            integrator: Integrator::VelocityVerlet,
            calibrate_damping: true,
        }
    }
}

/// `[recording]`: which streams are recorded and at what rates. Defaults are the twin's
/// (docs/ICD.md): accelerometers 10 kHz, force sensors 100 kHz, two cameras at 100 fps,
/// 256 × 512 px, science telemetry 10 Hz, drive state 100 Hz, `/clock`, piston states and
/// gravity 1 kHz, 1 MiB MCAP chunks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingOptions {
    /// Record the two piston-shaft accelerometers.
    pub accelerometers: bool,
    /// Accelerometer sample rate (Hz).
    pub accelerometer_rate_hz: f64,
    /// Record the wall impact-force sensors.
    pub force_sensors: bool,
    /// Force-sensor sample rate (Hz).
    pub force_sensor_rate_hz: f64,
    /// Walls that carry a force sensor (fixed walls only: bottom, top, x_minus, x_plus,
    /// y_minus, y_plus).
    pub force_sensor_walls: Vec<WallId>,
    /// Record the two cameras (a looks along x, b along y).
    pub cameras: bool,
    /// Camera frame rate (frames per second).
    pub camera_fps: f64,
    /// Image width (pixels, across the cell).
    pub camera_width_px: u32,
    /// Image height (pixels, along the drive axis z).
    pub camera_height_px: u32,
    /// Record the science telemetry (regime, KS, cluster position, temperature, …).
    pub science: bool,
    /// Science telemetry rate (Hz).
    pub science_rate_hz: f64,
    /// Record the drive state.
    pub drive_state: bool,
    /// Drive-state rate (Hz).
    pub drive_state_rate_hz: f64,
    /// Record every grain's position, radius and vertical speed (`cell/grains`, for the 3-D
    /// views of live and replayed runs).
    pub grains: bool,
    /// Grain-positions rate (Hz).
    pub grains_rate_hz: f64,
    /// MCAP chunk size (KiB).
    pub chunk_size_kib: u32,
    /// Longest wall time an MCAP chunk stays open (s), so that a crash loses at most that
    /// much; 0: chunks close by size only (byte-identical files between runs).
    pub chunk_wall_s: f64,
    /// `/clock` rate (Hz).
    pub clock_rate_hz: f64,
    /// Each piston's state rate (Hz).
    pub piston_state_rate_hz: f64,
    /// Gravity rate (Hz).
    pub gravity_rate_hz: f64,
}

impl Default for RecordingOptions {
    fn default() -> Self {
        RecordingOptions {
            accelerometers: true,
            accelerometer_rate_hz: 10_000.0,
            force_sensors: true,
            force_sensor_rate_hz: 100_000.0,
            force_sensor_walls: vec![WallId::BOTTOM, WallId::TOP, WallId::X_MINUS],
            cameras: true,
            camera_fps: 100.0,
            camera_width_px: 256,
            camera_height_px: 512,
            science: true,
            science_rate_hz: 10.0,
            drive_state: true,
            drive_state_rate_hz: 100.0,
            grains: true,
            grains_rate_hz: 100.0,
            chunk_size_kib: 1024,
            chunk_wall_s: 1.0,
            clock_rate_hz: 1000.0,
            piston_state_rate_hz: 1000.0,
            gravity_rate_hz: 1000.0,
        }
    }
}

/// What a timeline step does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum StepAction {
    /// Drive command, effective at the current timeline time. `None` fields keep a default:
    /// the amplitude of a piston that is being driven stays as it is, a piston at rest
    /// starts at the preset's nominal amplitude; the frequency stays the current one
    /// (initially the preset's); each piston keeps its phase (initially bottom 0, top π:
    /// phase opposition).
    Drive {
        /// Piston(s) addressed.
        piston: PistonSel,
        /// Zero-to-peak amplitude A (m).
        amplitude_m: Option<f64>,
        /// Frequency f (Hz), common to both pistons.
        frequency_hz: Option<f64>,
        /// Phase φ of the addressed piston(s) relative to the drive clock (rad).
        phase_rad: Option<f64>,
        /// Ramp from the current drive state (s); 0 = at once.
        ramp_s: f64,
    },
    /// Advance the timeline.
    Wait {
        /// How long (s).
        duration_s: f64,
    },
    /// Amplitude → 0 for the addressed piston(s).
    StopDrive {
        /// Piston(s) addressed.
        piston: PistonSel,
        /// Ramp (s).
        ramp_s: f64,
    },
    /// An operator prompt: published on `<ns>/protocol/events` (kind `PROMPT`) and recorded;
    /// it does not advance the timeline.
    Prompt {
        /// What the operator is told.
        text: String,
    },
    /// Advance the timeline until `condition` holds, at most `timeout_s`.
    WaitUntil {
        /// What is waited for.
        condition: Condition,
        /// Longest wait (s), > 0.
        timeout_s: f64,
        /// What happens when the condition has not held by then.
        on_timeout: OnTimeout,
    },
}

/// A `wait_until` condition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Condition {
    /// The residual acceleration |g| stays below `threshold_mps2` for `hold_s` (a parabola's
    /// injection: the 1.8 g pull-up has ended and microgravity holds). Evaluated on the
    /// gravity profile (a pure function of the seed and time) at every
    /// [`CONDITION_GRID_S`](super::schedule::CONDITION_GRID_S) of simulated time.
    GravityBelow {
        /// Threshold on |g| (m/s²), > 0 (the file gives `threshold_g`, in g).
        threshold_mps2: f64,
        /// How long |g| must stay below it (s), ≥ 0.
        hold_s: f64,
    },
}

impl Condition {
    /// The condition in words.
    pub fn describe(&self) -> String {
        match self {
            Condition::GravityBelow { threshold_mps2, hold_s } => format!(
                "|g| < {:.4} g for {hold_s} s",
                threshold_mps2 / crate::instrument::gravity::STANDARD_GRAVITY_MPS2
            ),
        }
    }
}

/// What a `wait_until` does when its condition has not held by its timeout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum OnTimeout {
    /// The protocol cannot run as written: `check` and `run` refuse it.
    Fail,
    /// The timeline goes on at the timeout (event `WAIT_TIMED_OUT`).
    Continue,
}

/// One step of the expanded timeline: a `[[timeline]]` entry, or one repetition of a step
/// inside a `repeat` block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimelineStep {
    /// Optional label (used as the step name of protocol events).
    pub label: Option<String>,
    /// The action.
    pub action: StepAction,
    /// Absolute time tag (s): the step starts at this simulated time (`at_s`).
    pub at_s: Option<f64>,
    /// Where the step is in the file: `timeline[2]`, or `timeline[3].steps[1]` inside a
    /// `repeat` block (the field path of its errors).
    pub path: String,
    /// Inside `repeat` blocks: the repetition, `" [k/n]"` per enclosing block (empty
    /// outside), appended to the step's name.
    pub repetition: String,
}

impl TimelineStep {
    /// The label, or a short description of the action, with the repetition inside a
    /// `repeat` block.
    pub fn name(&self) -> String {
        format!("{}{}", self.base_name(), self.repetition)
    }

    fn base_name(&self) -> String {
        if let Some(l) = &self.label {
            return l.clone();
        }
        match &self.action {
            StepAction::Drive { piston, amplitude_m, frequency_hz, ramp_s, .. } => {
                let a = amplitude_m.map_or("nominal A".to_string(), |a| format!("A = {:.3} mm", a * 1e3));
                let f = frequency_hz.map_or(String::new(), |f| format!(", f = {f} Hz"));
                format!("drive {} {a}{f}, ramp {ramp_s} s", piston.name())
            }
            StepAction::Wait { duration_s } => format!("wait {duration_s} s"),
            StepAction::StopDrive { piston, ramp_s } => format!("stop {}, ramp {ramp_s} s", piston.name()),
            StepAction::Prompt { .. } => "operator prompt".to_string(),
            StepAction::WaitUntil { condition, timeout_s, .. } => {
                format!("wait until {} (at most {timeout_s} s)", condition.describe())
            }
        }
    }
}

/// Expected regime of a regime check (PHYSICS.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegimeExpectation {
    /// I.
    Gas,
    /// II.
    PartialCluster,
    /// III.
    CompleteCluster,
    /// II or III.
    Cluster,
    /// IV.
    BouncingAggregate,
}

impl RegimeExpectation {
    /// Every expectation, in file spelling order.
    pub const ALL: [RegimeExpectation; 5] = [
        RegimeExpectation::Gas,
        RegimeExpectation::PartialCluster,
        RegimeExpectation::CompleteCluster,
        RegimeExpectation::Cluster,
        RegimeExpectation::BouncingAggregate,
    ];

    /// The file spelling.
    pub fn name(self) -> &'static str {
        match self {
            RegimeExpectation::Gas => "gas",
            RegimeExpectation::PartialCluster => "partial_cluster",
            RegimeExpectation::CompleteCluster => "complete_cluster",
            RegimeExpectation::Cluster => "cluster",
            RegimeExpectation::BouncingAggregate => "bouncing_aggregate",
        }
    }

    /// Parses the file spelling.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == s)
    }

    /// Whether `regime` satisfies the expectation.
    pub fn matches(self, regime: Regime) -> bool {
        match self {
            RegimeExpectation::Gas => regime == Regime::Gas,
            RegimeExpectation::PartialCluster => regime == Regime::PartialCluster,
            RegimeExpectation::CompleteCluster => regime == Regime::CompleteCluster,
            RegimeExpectation::Cluster => {
                matches!(regime, Regime::PartialCluster | Regime::CompleteCluster)
            }
            RegimeExpectation::BouncingAggregate => regime == Regime::BouncingAggregate,
        }
    }
}

/// Expected outcome of the T_z uniformity test (PHYSICS.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KsExpectation {
    /// T_z ≤ K_α: z uniform (H0 accepted).
    Uniform,
    /// T_z > K_α: uniformity rejected.
    Clustered,
}

impl KsExpectation {
    /// The file spelling.
    pub fn name(self) -> &'static str {
        match self {
            KsExpectation::Uniform => "uniform",
            KsExpectation::Clustered => "clustered",
        }
    }

    /// Parses the file spelling.
    pub fn from_name(s: &str) -> Option<Self> {
        [KsExpectation::Uniform, KsExpectation::Clustered].into_iter().find(|e| e.name() == s)
    }
}

/// State of the four Maxwell-demon compartments (PHYSICS.md §5.5), classified from one
/// sample of counts by [`CompartmentState::classify`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CompartmentState {
    /// One compartment holds most grains.
    OneTrap,
    /// Two compartments hold most grains, about half each.
    TwoTraps,
    /// All four about equal.
    Homogeneous,
}

impl CompartmentState {
    /// One trap: the fullest compartment holds at least this share of the grains…
    pub const ONE_TRAP_MIN_SHARE: f64 = 0.5;
    /// … and the second fullest less than this (otherwise it is two traps).
    pub const SECOND_TRAP_MIN_SHARE: f64 = 0.3;
    /// Two traps: the two fullest hold at least [`Self::SECOND_TRAP_MIN_SHARE`] each and
    /// the third less than this.
    pub const NON_TRAP_MAX_SHARE: f64 = 0.2;
    /// Homogeneous: every share within ±this of 1/4.
    pub const HOMOGENEOUS_TOLERANCE: f64 = 0.1;

    /// The file spelling.
    pub fn name(self) -> &'static str {
        match self {
            CompartmentState::OneTrap => "one_trap",
            CompartmentState::TwoTraps => "two_traps",
            CompartmentState::Homogeneous => "homogeneous",
        }
    }

    /// Parses the file spelling.
    pub fn from_name(s: &str) -> Option<Self> {
        [CompartmentState::OneTrap, CompartmentState::TwoTraps, CompartmentState::Homogeneous]
            .into_iter()
            .find(|e| e.name() == s)
    }

    /// Classifies counts n_1…n_4 (any order) with the thresholds above — the twin's
    /// reading of PRE13's "almost every grain in one compartment" (one trap) and
    /// "n_i/N ≈ 0.5 each" (two traps); `None` for no grain or a state in between
    /// (e.g. three traps).
    pub fn classify(counts: [u32; 4]) -> Option<Self> {
        let total: f64 = counts.iter().map(|&c| f64::from(c)).sum();
        if total <= 0.0 {
            return None;
        }
        let mut s = counts.map(|c| f64::from(c) / total);
        s.sort_by(|a, b| b.total_cmp(a));
        if s[0] >= Self::ONE_TRAP_MIN_SHARE && s[1] < Self::SECOND_TRAP_MIN_SHARE {
            Some(CompartmentState::OneTrap)
        } else if s[1] >= Self::SECOND_TRAP_MIN_SHARE && s[2] < Self::NON_TRAP_MAX_SHARE {
            Some(CompartmentState::TwoTraps)
        } else if s.iter().all(|x| (x - 0.25).abs() <= Self::HOMOGENEOUS_TOLERANCE) {
            Some(CompartmentState::Homogeneous)
        } else {
            None
        }
    }
}

/// What a check tests.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum CheckKind {
    /// The regime matches in at least `min_fraction` of the samples in the window.
    Regime {
        /// Expected regime.
        expect: RegimeExpectation,
        /// Share of the window's samples that must match, in (0, 1].
        min_fraction: f64,
    },
    /// The cluster position (median grain z, PHYSICS.md §4.5), averaged over the window,
    /// is within `tolerance_m` of `expect_z_m`. z points to the top piston.
    ClusterPosition {
        /// Expected z (m).
        expect_z_m: f64,
        /// Tolerance (m), > 0.
        tolerance_m: f64,
    },
    /// T_z accepts (or rejects) uniformity in at least `min_fraction` of the samples.
    Ks {
        /// Expected outcome.
        expect: KsExpectation,
        /// Share of the samples, in (0, 1].
        min_fraction: f64,
    },
    /// The compartments are in the expected state in at least `min_fraction` of the samples.
    Compartments {
        /// Expected state.
        expect: CompartmentState,
        /// Share of the samples, in (0, 1].
        min_fraction: f64,
    },
    /// The granular temperature, averaged over the window, is within the bounds.
    Temperature {
        /// Lower bound (J).
        min_j: Option<f64>,
        /// Upper bound (J).
        max_j: Option<f64>,
    },
}

/// One `[[checks]]` entry: a test on the observations between `from_s` and `to_s`
/// (inclusive, simulated time).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// Optional name given in the file.
    pub name: Option<String>,
    /// Start of the window (s).
    pub from_s: f64,
    /// End of the window (s).
    pub to_s: f64,
    /// What is tested.
    pub kind: CheckKind,
}
