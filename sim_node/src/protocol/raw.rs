//! The file as written: flat serde structs (every key optional where the format allows
//! it, every table `deny_unknown_fields`), in the file's units (mm, degrees). Flat rather
//! than serde-tagged enums so that a wrong type inside a timeline step or a check is
//! reported at the value's own span; [`super::build`] then turns these into the checked,
//! SI-valued types of [`super::types`].

use serde::Deserialize;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a protocol document")]
pub(crate) struct RawProtocol {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub seed: Option<u64>,
    pub duration_s: Option<f64>,
    /// Mission epoch, a UTC time string (or a TOML date-time), checked in `build`.
    pub epoch: Option<toml::Value>,
    pub cell: RawCell,
    pub material: Option<RawMaterial>,
    pub engine: Option<RawEngine>,
    pub gravity: Option<toml::Table>,
    pub recording: Option<RawRecording>,
    #[serde(default)]
    pub timeline: Vec<RawStep>,
    #[serde(default)]
    pub checks: Vec<RawCheck>,
    #[serde(default)]
    pub faults: Vec<RawFault>,
}

/// Names of [`granular::CellPreset`] as [`granular::CellPreset::name`] spells them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum PresetName {
    SpaceGrainsMain,
    #[serde(rename = "cell15mm")]
    Cell15mm,
    MaxwellDemon,
    Asymmetric,
    Bidisperse,
    FalconReplica,
}

/// `[cell]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [cell] table")]
pub(crate) struct RawCell {
    pub preset: PresetName,
    pub grains: Option<i64>,
    pub piston_gap_mm: Option<f64>,
    pub amplitude_mm: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub radius_mm: Option<f64>,
    pub hot_amplitude_mm: Option<f64>,
    pub ratio: Option<f64>,
    pub setup: Option<SetupName>,
    pub small: Option<i64>,
    pub large: Option<i64>,
}

/// Bi-disperse setup letter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum SetupName {
    A,
    B,
    C,
}

/// `[material]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [material] table")]
pub(crate) struct RawMaterial {
    pub restitution: Option<f64>,
    pub friction: Option<f64>,
    pub wall_friction: Option<f64>,
}

/// Fidelity names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum FidelityName {
    Paper,
    Fast,
}

/// Integrator names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum IntegratorName {
    Verlet,
    Thesis,
}

/// Engine kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum EngineKindName {
    Dem,
    Event,
}

/// `[engine]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "an [engine] table")]
pub(crate) struct RawEngine {
    pub kind: Option<EngineKindName>,
    pub fidelity: Option<FidelityName>,
    pub integrator: Option<IntegratorName>,
    pub calibrate_damping: Option<bool>,
}

/// `[recording]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [recording] table")]
pub(crate) struct RawRecording {
    pub accelerometers: Option<bool>,
    pub accelerometer_rate_hz: Option<f64>,
    pub force_sensors: Option<bool>,
    pub force_sensor_rate_hz: Option<f64>,
    pub force_sensor_walls: Option<Vec<String>>,
    pub cameras: Option<bool>,
    pub camera_fps: Option<f64>,
    pub camera_width_px: Option<i64>,
    pub camera_height_px: Option<i64>,
    pub science: Option<bool>,
    pub science_rate_hz: Option<f64>,
    pub drive_state: Option<bool>,
    pub drive_state_rate_hz: Option<f64>,
    pub grains: Option<bool>,
    pub grains_rate_hz: Option<f64>,
    pub chunk_size_kib: Option<i64>,
    pub chunk_wall_s: Option<f64>,
    pub clock_rate_hz: Option<f64>,
    pub piston_state_rate_hz: Option<f64>,
    pub gravity_rate_hz: Option<f64>,
}

/// Timeline actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ActionName {
    Drive,
    Wait,
    StopDrive,
    Prompt,
    WaitUntil,
    Repeat,
}

/// `wait_until` conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ConditionName {
    GravityBelow,
}

/// What a `wait_until` does when its condition is not met in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum OnTimeoutName {
    Fail,
    Continue,
}

/// Piston names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum PistonName {
    Both,
    Bottom,
    Top,
}

/// One `[[timeline]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [[timeline]] step table")]
pub(crate) struct RawStep {
    pub action: ActionName,
    pub label: Option<String>,
    pub piston: Option<PistonName>,
    pub amplitude_mm: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub phase_deg: Option<f64>,
    pub ramp_s: Option<f64>,
    pub duration_s: Option<f64>,
    /// Absolute time tag: the step starts at this simulated time (s).
    pub at_s: Option<f64>,
    /// `prompt`: what the operator is told.
    pub text: Option<String>,
    /// `wait_until`: the condition and its parameters.
    pub condition: Option<ConditionName>,
    pub threshold_g: Option<f64>,
    pub hold_s: Option<f64>,
    pub timeout_s: Option<f64>,
    pub on_timeout: Option<OnTimeoutName>,
    /// `repeat`: how many times, and the steps repeated.
    pub count: Option<i64>,
    pub steps: Option<Vec<RawStep>>,
}

/// Check kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum CheckKindName {
    Regime,
    ClusterPosition,
    Ks,
    Compartments,
    Temperature,
}

/// One `[[checks]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [[checks]] table")]
pub(crate) struct RawCheck {
    pub kind: CheckKindName,
    pub name: Option<String>,
    pub expect: Option<String>,
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
    pub min_fraction: Option<f64>,
    pub expect_z_mm: Option<f64>,
    pub tolerance_mm: Option<f64>,
    pub min_j: Option<f64>,
    pub max_j: Option<f64>,
}

/// Fault kinds (`[[faults]] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum FaultKindName {
    AccelerometerBias,
    AccelerometerDrift,
    AccelerometerStuck,
    AccelerometerDropout,
    AccelerometerSaturation,
    AccelerometerNoise,
    ForceDropout,
    ForceStuck,
    CameraFrameDrop,
    CameraFreeze,
    CameraBlack,
    GSpike,
    JitterBurst,
    LossOfSignal,
    BusDelay,
    ClockJump,
}

/// One `[[faults]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [[faults]] table")]
pub(crate) struct RawFault {
    pub kind: FaultKindName,
    pub name: Option<String>,
    pub target: Option<String>,
    pub at_s: Option<f64>,
    pub condition: Option<ConditionName>,
    pub threshold_g: Option<f64>,
    pub hold_s: Option<f64>,
    pub after_s: Option<f64>,
    pub duration_s: Option<f64>,
    pub bias_mps2: Option<f64>,
    pub drift_mps2_per_s: Option<f64>,
    pub limit_mps2: Option<f64>,
    pub noise_rms_mps2: Option<f64>,
    pub accel_mps2: Option<[f64; 3]>,
    pub jitter_rms_mps2: Option<f64>,
    pub jitter_band_hz: Option<[f64; 2]>,
    pub queue: Option<bool>,
    pub delay_s: Option<f64>,
    pub offset_s: Option<f64>,
}
