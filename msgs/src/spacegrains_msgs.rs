//! `spacegrains_msgs`: the twin's own messages and service. Their definitions, with units and
//! meaning of every field, are the `.msg`/`.srv` files in `msgs/msg_defs/spacegrains_msgs/`.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;
use crate::geometry_msgs::Point;
use crate::std_msgs::Header;

/// `spacegrains_msgs/msg/DriveCommand`: set the sinusoidal drive of one or both pistons.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveCommand {
    /// Sender-chosen identifier, echoed in the [`CommandAck`].
    pub id: u32,
    /// Addressed piston(s): [`Self::PISTON_BOTTOM`], [`Self::PISTON_TOP`] or [`Self::PISTON_BOTH`].
    pub piston: u8,
    /// Zero-to-peak displacement amplitude \[m\]; 0 stops the piston(s).
    pub amplitude_m: f64,
    /// Drive frequency \[Hz\], common to both pistons.
    pub frequency_hz: f64,
    /// Phase of the addressed piston(s) relative to the drive clock \[rad\].
    pub phase_rad: f64,
    /// Duration of the ramp to the new state \[s\]: 0.001 to 600, or 0 for the shortest ramp
    /// within the motor envelope (none if nothing changes).
    pub ramp_s: f64,
}

impl DriveCommand {
    /// `piston`: the bottom piston.
    pub const PISTON_BOTTOM: u8 = 0;
    /// `piston`: the top piston.
    pub const PISTON_TOP: u8 = 1;
    /// `piston`: both pistons.
    pub const PISTON_BOTH: u8 = 2;
}

/// `spacegrains_msgs/msg/CommandAck`: acceptance or rejection of a drive command.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandAck {
    /// Identifier of the acknowledged command.
    pub id: u32,
    /// True if the command was accepted (false: rejected, nothing changed).
    pub accepted: bool,
    /// Why it was rejected (empty when accepted).
    pub reason: String,
    /// Simulated time at which the command takes effect (zero when rejected).
    pub effective_time: Time,
}

/// `spacegrains_msgs/msg/DriveState`: drive state of both pistons (100 Hz, latched).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveState {
    /// Simulated time of the state.
    pub header: Header,
    /// Common drive frequency now \[Hz\].
    pub frequency_hz: f64,
    /// Common drive frequency at the end of the ramp \[Hz\].
    pub target_frequency_hz: f64,
    /// Bottom piston amplitude now \[m\].
    pub bottom_amplitude_m: f64,
    /// Bottom piston amplitude at the end of the ramp \[m\].
    pub bottom_target_amplitude_m: f64,
    /// Bottom piston phase \[rad\].
    pub bottom_phase_rad: f64,
    /// Bottom piston ramp progress in \[0, 1\] (1: no ramp in progress).
    pub bottom_ramp_progress: f64,
    /// Top piston amplitude now \[m\].
    pub top_amplitude_m: f64,
    /// Top piston amplitude at the end of the ramp \[m\].
    pub top_target_amplitude_m: f64,
    /// Top piston phase \[rad\].
    pub top_phase_rad: f64,
    /// Top piston ramp progress in \[0, 1\] (1: no ramp in progress).
    pub top_ramp_progress: f64,
    /// Identifier of the last accepted command (0: none yet).
    pub last_command_id: u32,
}

/// `spacegrains_msgs/msg/PistonState`: kinematics and dynamics of one piston (1 kHz).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PistonState {
    /// Simulated acquisition time, frame `cell`.
    pub header: Header,
    /// Position of the piston face along z \[m\].
    pub position_m: f64,
    /// Velocity along z \[m/s\].
    pub velocity_m_s: f64,
    /// Acceleration commanded by the drive along z \[m/s^2\].
    pub commanded_acceleration_m_s2: f64,
    /// Force of the grains on the piston along z \[N\], window mean.
    pub grain_force_n: f64,
    /// Power injected into the grains \[W\], window mean.
    pub injected_power_w: f64,
}

/// `spacegrains_msgs/msg/SampleBatch`: uniformly sampled values of one quantity.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SampleBatch {
    /// Stamp = simulated time of the last sample; frame of the sensor axis.
    pub header: Header,
    /// Sampling rate \[Hz\].
    pub sample_rate_hz: f64,
    /// Simulated time of `samples\[0\]`.
    pub first_sample_time: Time,
    /// What is sampled, e.g. `acceleration_z` or `normal_force`.
    pub quantity: String,
    /// SI unit of the samples, e.g. `m/s^2` or `N`.
    pub unit: String,
    /// The samples, oldest first.
    pub samples: Vec<f64>,
}

/// `spacegrains_msgs/msg/Impact`: one grain impact on a wall.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Impact {
    /// Simulated time of first contact.
    pub time: Time,
    /// Wall hit: one of the `WALL_*` constants.
    pub wall: u8,
    /// Index of the grain.
    pub grain_id: u32,
    /// Contact point in the cell frame \[m\].
    pub point: Point,
    /// Impulse transferred along the wall normal \[N s\].
    pub impulse_n_s: f64,
    /// Peak normal contact force \[N\].
    pub peak_force_n: f64,
    /// Normal speed of the grain relative to the wall before contact \[m/s\].
    pub normal_speed_m_s: f64,
}

impl Impact {
    /// `wall`: bottom (the bottom piston face).
    pub const WALL_BOTTOM: u8 = 0;
    /// `wall`: top (the top piston face).
    pub const WALL_TOP: u8 = 1;
    /// `wall`: the side wall at -x.
    pub const WALL_X_MINUS: u8 = 2;
    /// `wall`: the side wall at +x.
    pub const WALL_X_PLUS: u8 = 3;
    /// `wall`: the side wall at -y.
    pub const WALL_Y_MINUS: u8 = 4;
    /// `wall`: the side wall at +y.
    pub const WALL_Y_PLUS: u8 = 5;
}

/// `spacegrains_msgs/msg/ImpactArray`: the impacts on one wall in one window.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImpactArray {
    /// Stamp = simulated time at the end of the window, frame `cell`.
    pub header: Header,
    /// Impacts, in time order.
    pub impacts: Vec<Impact>,
}

/// `spacegrains_msgs/msg/ScienceTelemetry`: on-board science quantities (10 Hz).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ScienceTelemetry {
    /// Simulated time of the grain snapshot, frame `cell`.
    pub header: Header,
    /// T_z = D·√(k/2): KS statistic of the grain z positions against a uniform distribution
    /// over the constraint-free zone, k = 313 classes (calibrated, PHYSICS.md §4.2, A9); NaN if
    /// not computed.
    pub ks_statistic_z: f64,
    /// T_xy: two-sample KS statistic between the grains' x and y position distributions,
    /// scaled as T_z; NaN if not computed.
    pub ks_statistic_xy: f64,
    /// K_α at α = 0.01 (≈ 1.628): T_z or T_xy above it rejects uniformity.
    pub ks_threshold: f64,
    /// Regime: one of the `REGIME_*` constants.
    pub regime: u8,
    /// Regime name: `unknown`, `gas`, `partial_cluster`, `complete_cluster` or
    /// `bouncing_aggregate` (see [`ScienceTelemetry::regime_name_of`]).
    pub regime_name: String,
    /// Granular temperature T = ½ m⟨|v|⟩² (PHYSICS.md §4.8) \[J\].
    pub granular_temperature_j: f64,
    /// Cluster centre along z \[m\] (0: no cluster).
    pub cluster_z_m: f64,
    /// Cluster thickness along z \[m\] (0: no cluster).
    pub cluster_thickness_m: f64,
    /// Grains per compartment along z, bottom to top.
    pub compartment_counts: Vec<u32>,
    /// Volume fraction of the cell occupied by grains.
    pub packing_fraction: f64,
}

impl ScienceTelemetry {
    /// `regime`: not computed.
    pub const REGIME_UNKNOWN: u8 = 0;
    /// `regime`: I, granular gas, z positions uniform (PHYSICS.md §4.2).
    pub const REGIME_GAS: u8 = 1;
    /// `regime`: II, partial cluster pressed against a lateral wall, not filling the xy-plane
    /// (PHYSICS.md §4.2).
    pub const REGIME_PARTIAL_CLUSTER: u8 = 2;
    /// `regime`: III, complete cluster spanning the xy-plane (PHYSICS.md §4.2).
    pub const REGIME_COMPLETE_CLUSTER: u8 = 3;
    /// `regime`: IV, bouncing aggregate, the grains move as one body (PHYSICS.md §4.2).
    pub const REGIME_BOUNCING_AGGREGATE: u8 = 4;

    /// The `regime_name` that goes with a `regime` value (`"unknown"` for 0 and for values
    /// outside 1–4). Codes and names are those of `sim_node`'s `Regime::code` / `Regime::name`.
    pub fn regime_name_of(regime: u8) -> &'static str {
        match regime {
            Self::REGIME_GAS => "gas",
            Self::REGIME_PARTIAL_CLUSTER => "partial_cluster",
            Self::REGIME_COMPLETE_CLUSTER => "complete_cluster",
            Self::REGIME_BOUNCING_AGGREGATE => "bouncing_aggregate",
            _ => "unknown",
        }
    }
}

/// `spacegrains_msgs/msg/ProtocolEvent`: an event of the protocol runner.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProtocolEvent {
    /// Simulated time of the event.
    pub header: Header,
    /// What happened: one of the constants below.
    pub kind: u8,
    /// Zero-based step index.
    pub step_index: u32,
    /// Step name.
    pub step_name: String,
    /// Human-readable description.
    pub text: String,
}

impl ProtocolEvent {
    /// `kind`: a step started.
    pub const STEP_STARTED: u8 = 0;
    /// `kind`: a step ended.
    pub const STEP_ENDED: u8 = 1;
    /// `kind`: a check passed.
    pub const CHECK_PASSED: u8 = 2;
    /// `kind`: a check failed.
    pub const CHECK_FAILED: u8 = 3;
    /// `kind`: an operator prompt of the timeline.
    pub const PROMPT: u8 = 4;
    /// `kind`: a `wait_until` step timed out and the timeline went on.
    pub const WAIT_TIMED_OUT: u8 = 5;
    /// `kind`: a fault of the protocol began.
    pub const FAULT_STARTED: u8 = 6;
    /// `kind`: a fault of the protocol ended.
    pub const FAULT_ENDED: u8 = 7;
}

/// `spacegrains_msgs/msg/SpacePacket`: a CCSDS Space Packet the PUS gateway took or sent.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SpacePacket {
    /// Simulated time when the gateway took or sent it.
    pub header: Header,
    /// [`Self::UPLINK`] or [`Self::DOWNLINK`].
    pub direction: u8,
    /// The whole packet.
    #[serde(with = "crate::cdr::bytes")]
    pub data: Vec<u8>,
}

impl SpacePacket {
    /// `direction`: a telecommand from the ground.
    pub const UPLINK: u8 = 0;
    /// `direction`: a telemetry packet to the ground.
    pub const DOWNLINK: u8 = 1;
}

/// `spacegrains_msgs/srv/SetDrive_Request`: the request of the SetDrive service (the fields
/// of [`DriveCommand`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SetDriveRequest {
    /// Sender-chosen identifier.
    pub id: u32,
    /// Addressed piston(s), as [`DriveCommand::piston`].
    pub piston: u8,
    /// Zero-to-peak amplitude \[m\].
    pub amplitude_m: f64,
    /// Drive frequency \[Hz\].
    pub frequency_hz: f64,
    /// Phase \[rad\].
    pub phase_rad: f64,
    /// Ramp duration \[s\].
    pub ramp_s: f64,
}

impl SetDriveRequest {
    /// `piston`: the bottom piston.
    pub const PISTON_BOTTOM: u8 = DriveCommand::PISTON_BOTTOM;
    /// `piston`: the top piston.
    pub const PISTON_TOP: u8 = DriveCommand::PISTON_TOP;
    /// `piston`: both pistons.
    pub const PISTON_BOTH: u8 = DriveCommand::PISTON_BOTH;
}

/// `spacegrains_msgs/srv/SetDrive_Response`: the response of the SetDrive service (the fields
/// of [`CommandAck`]).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetDriveResponse {
    /// Identifier of the command.
    pub id: u32,
    /// True if accepted.
    pub accepted: bool,
    /// Why it was rejected (empty when accepted).
    pub reason: String,
    /// Simulated time at which the command takes effect.
    pub effective_time: Time,
}

impl From<SetDriveRequest> for DriveCommand {
    fn from(r: SetDriveRequest) -> Self {
        Self {
            id: r.id,
            piston: r.piston,
            amplitude_m: r.amplitude_m,
            frequency_hz: r.frequency_hz,
            phase_rad: r.phase_rad,
            ramp_s: r.ramp_s,
        }
    }
}

impl From<DriveCommand> for SetDriveRequest {
    fn from(c: DriveCommand) -> Self {
        Self {
            id: c.id,
            piston: c.piston,
            amplitude_m: c.amplitude_m,
            frequency_hz: c.frequency_hz,
            phase_rad: c.phase_rad,
            ramp_s: c.ramp_s,
        }
    }
}

impl From<CommandAck> for SetDriveResponse {
    fn from(a: CommandAck) -> Self {
        Self { id: a.id, accepted: a.accepted, reason: a.reason, effective_time: a.effective_time }
    }
}

impl From<SetDriveResponse> for CommandAck {
    fn from(r: SetDriveResponse) -> Self {
        Self { id: r.id, accepted: r.accepted, reason: r.reason, effective_time: r.effective_time }
    }
}

/// ROS name of the SetDrive service type.
pub const SET_DRIVE_SERVICE: &str = "spacegrains_msgs/srv/SetDrive";

crate::ros_message!(DriveCommand, "spacegrains_msgs/msg/DriveCommand");
crate::ros_message!(CommandAck, "spacegrains_msgs/msg/CommandAck");
crate::ros_message!(DriveState, "spacegrains_msgs/msg/DriveState");
crate::ros_message!(PistonState, "spacegrains_msgs/msg/PistonState");
crate::ros_message!(SampleBatch, "spacegrains_msgs/msg/SampleBatch");
crate::ros_message!(Impact, "spacegrains_msgs/msg/Impact");
crate::ros_message!(ImpactArray, "spacegrains_msgs/msg/ImpactArray");
crate::ros_message!(ScienceTelemetry, "spacegrains_msgs/msg/ScienceTelemetry");
crate::ros_message!(ProtocolEvent, "spacegrains_msgs/msg/ProtocolEvent");
crate::ros_message!(SpacePacket, "spacegrains_msgs/msg/SpacePacket");
crate::ros_message!(SetDriveRequest, "spacegrains_msgs/srv/SetDrive_Request");
crate::ros_message!(SetDriveResponse, "spacegrains_msgs/srv/SetDrive_Response");
