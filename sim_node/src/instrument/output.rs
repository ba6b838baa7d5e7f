//! What the instrument emits: plain Rust values stamped in simulated time, and the sink
//! that receives them ([`crate::record`] maps them to ROS messages).

use nalgebra::Vector3;
use serde::Serialize;

use super::camera::{CameraIntrinsics, CameraView, Frame};
use super::drive::CommandAck;
use super::science::ScienceSample;
use granular::{ImpactEvent, WallId};

/// Which piston.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Piston {
    /// z < 0.
    Bottom,
    /// z > 0.
    Top,
}

impl Piston {
    /// ICD name.
    pub fn name(self) -> &'static str {
        match self {
            Piston::Bottom => "bottom",
            Piston::Top => "top",
        }
    }
    /// The piston's wall.
    pub(crate) fn wall(self) -> WallId {
        match self {
            Piston::Bottom => WallId::BOTTOM,
            Piston::Top => WallId::TOP,
        }
    }
}

/// Per-piston drive state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PistonDriveState {
    /// Instantaneous amplitude (m).
    pub amplitude_m: f64,
    /// Target amplitude (m).
    pub target_amplitude_m: f64,
    /// Instantaneous phase (rad).
    pub phase_rad: f64,
    /// Ramp progress in [0, 1].
    pub ramp_progress: f64,
}

/// An output of the instrument, stamped in simulated time.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// Simulated clock tick.
    Clock {
        /// Time (s).
        t_s: f64,
    },
    /// Every grain: `[x, y, z, radius, v_z]` in the cell frame (m, m/s), as `f32`.
    Grains {
        /// Time (s).
        t_s: f64,
        /// One entry per grain, in grain order.
        points: Vec<[f32; 5]>,
    },
    /// Decimated accelerometer reading (mean of the full-rate samples since the last one).
    Accel {
        /// Piston.
        piston: Piston,
        /// Time (s).
        t_s: f64,
        /// Acceleration along z (m/s²).
        a_mps2: f64,
    },
    /// A batch of full-rate samples (accelerometer: m/s²; force sensor: N, compressive > 0).
    Samples {
        /// Source: the piston accelerometer or the wall force sensor.
        source: SampleSource,
        /// Time of the batch (end of the last sample window) (s).
        t_s: f64,
        /// Time of the first sample (s).
        first_t_s: f64,
        /// Actual sample rate (Hz): a whole number of engine steps per sample.
        rate_hz: f64,
        /// Values.
        samples: Vec<f64>,
    },
    /// Piston kinematics and the grains' action on it.
    PistonState {
        /// Piston.
        piston: Piston,
        /// Time (s).
        t_s: f64,
        /// Position (m).
        z_m: f64,
        /// Velocity (m/s).
        v_mps: f64,
        /// Commanded acceleration (m/s²).
        a_cmd_mps2: f64,
        /// Mean z force of the grains on the piston over the window (N).
        grain_force_n: f64,
        /// Mean power injected into the grains, −F_grains·v (W).
        injected_power_w: f64,
    },
    /// Mean force on a wall over the window.
    WallForce {
        /// Wall.
        wall: WallId,
        /// Time (s).
        t_s: f64,
        /// Force the grains put on the wall (N).
        force_n: Vector3<f64>,
    },
    /// Completed impacts on a wall since the last batch.
    Impacts {
        /// Wall.
        wall: WallId,
        /// Time (s).
        t_s: f64,
        /// Impacts.
        impacts: Vec<ImpactEvent>,
    },
    /// A camera frame.
    CameraFrame {
        /// Camera a (along x) or b (along y).
        view: CameraView,
        /// Time (s).
        t_s: f64,
        /// The image.
        frame: Frame,
        /// Orthographic intrinsics for sensor_msgs/CameraInfo.
        intrinsics: Box<CameraIntrinsics>,
    },
    /// Residual acceleration applied to the cell.
    Gravity {
        /// Time (s).
        t_s: f64,
        /// Acceleration (m/s²).
        accel_mps2: Vector3<f64>,
    },
    /// Drive state.
    DriveState {
        /// Time (s).
        t_s: f64,
        /// Instantaneous common frequency (Hz).
        frequency_hz: f64,
        /// Target frequency (Hz).
        target_frequency_hz: f64,
        /// Bottom piston.
        bottom: PistonDriveState,
        /// Top piston.
        top: PistonDriveState,
        /// Id of the last accepted command (0 if none).
        last_command_id: u32,
    },
    /// Acknowledgement of a command.
    Ack(CommandAck),
    /// Science telemetry.
    Science(ScienceSample),
    /// Engine health.
    Diagnostics {
        /// Time (s).
        t_s: f64,
        /// Engine steps so far.
        steps: u64,
        /// Fastest grain (m/s).
        max_speed_mps: f64,
        /// Impacts dropped because the impact buffer was full.
        impacts_dropped: u64,
    },
}

impl Output {
    /// When the output was produced (s): its time stamp (a batch's last sample, an
    /// acknowledgement's receive time).
    pub fn t_s(&self) -> f64 {
        match self {
            Output::Clock { t_s }
            | Output::Grains { t_s, .. }
            | Output::Accel { t_s, .. }
            | Output::Samples { t_s, .. }
            | Output::PistonState { t_s, .. }
            | Output::WallForce { t_s, .. }
            | Output::Impacts { t_s, .. }
            | Output::CameraFrame { t_s, .. }
            | Output::Gravity { t_s, .. }
            | Output::DriveState { t_s, .. }
            | Output::Diagnostics { t_s, .. } => *t_s,
            Output::Ack(a) => a.received_t_s,
            Output::Science(s) => s.t_s,
        }
    }
}

/// Where a sample batch comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleSource {
    /// Piston-shaft accelerometer.
    Accelerometer(Piston),
    /// Wall force sensor.
    Force(WallId),
}

/// Receives the instrument's outputs.
pub trait OutputSink {
    /// Handles one output; an error stops the run.
    fn output(&mut self, out: Output) -> anyhow::Result<()>;
}

/// Passes `out` to `sink`; a sink error becomes the instrument's.
pub(crate) fn emit(sink: &mut dyn OutputSink, out: Output) -> Result<(), super::InstrumentError> {
    sink.output(out).map_err(super::InstrumentError::Sink)
}
