//! The instrument around the engine: a scheduler that steps the engine to each sensor
//! sample and turns the engine's per-step data into the instrument's outputs (plain Rust
//! values; the node maps them to ROS messages). Sample times are whole numbers of engine
//! steps, so every stamp is exact simulated time and every stream is deterministic.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::camera::{self, CameraConfig, CameraIntrinsics, CameraView, Frame, Scene};
use super::drive::{self, CommandAck, DriveCommand, MotorEnvelope};
use super::science::{self, ScienceSample};
#[cfg(test)]
use granular::SoftSphereEngine;
use granular::{Engine, EngineError, ImpactEvent, WallId};

/// Piston-shaft accelerometer model (PHYSICS.md §3, A25). The thesis gives no numbers: the
/// sample rate is the twin's default (docs/ICD.md); the shaft/mount is modelled as a servo
/// that enforces the commanded motion through a compliance, so the sensor reads the
/// commanded acceleration plus the grains' force over the piston's moving mass; noise is
/// white and Gaussian; bandwidth a first-order low-pass.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelerometerConfig {
    /// Full sample rate (Hz), default 10 kHz.
    pub sample_rate_hz: f64,
    /// Rate of the decimated sensor_msgs/Imu topic (Hz), default 1 kHz.
    pub imu_rate_hz: f64,
    /// Batches of full-rate samples per second, default 100.
    pub batch_rate_hz: f64,
    /// −3 dB bandwidth of the sensor (Hz), default 4 kHz.
    pub bandwidth_hz: f64,
    /// Noise RMS (m/s²), default 0.02 (a MEMS-class sensor over its band; assumption).
    pub noise_rms_mps2: f64,
    /// Moving mass of piston + shaft that the grains' force accelerates (kg), default 0.05.
    pub moving_mass_kg: f64,
}

impl Default for AccelerometerConfig {
    fn default() -> Self {
        AccelerometerConfig {
            sample_rate_hz: 10_000.0,
            imu_rate_hz: 1_000.0,
            batch_rate_hz: 100.0,
            bandwidth_hz: 4_000.0,
            noise_rms_mps2: 0.02,
            moving_mass_kg: 0.05,
        }
    }
}

/// Mean and standard deviation of the power a piston injects into the grains, from its
/// accelerometer as the instrument uses it (PHYSICS.md §3: "accelerometers … give the mean
/// injected power and its fluctuations"): the grains' force on the piston is
/// F = m_moving (a_meas − a_cmd), and the piston injects P = −F v. Inputs are sample-aligned
/// series; `None` if they are empty or of different lengths.
pub fn injected_power_w(
    a_meas_mps2: &[f64],
    a_cmd_mps2: &[f64],
    v_mps: &[f64],
    moving_mass_kg: f64,
) -> Option<(f64, f64)> {
    let n = a_meas_mps2.len();
    if n == 0 || a_cmd_mps2.len() != n || v_mps.len() != n {
        return None;
    }
    let p: Vec<f64> = (0..n).map(|i| -moving_mass_kg * (a_meas_mps2[i] - a_cmd_mps2[i]) * v_mps[i]).collect();
    let mean = p.iter().sum::<f64>() / n as f64;
    let var = p.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    Some((mean, var.sqrt()))
}

#[cfg(test)]
mod power_tests {
    use super::injected_power_w;

    #[test]
    fn injected_power_from_accelerometer_samples() {
        // A constant grain force F = −0.02 N (grains push the piston down) on a piston moving
        // up at v = 0.3 m/s injects P = −F v = 6 mW, with no fluctuation.
        let m = 0.05;
        let a_cmd = vec![1.0; 10];
        let a_meas: Vec<f64> = a_cmd.iter().map(|a| a - 0.02 / m).collect();
        let v = vec![0.3; 10];
        let (mean, sd) = injected_power_w(&a_meas, &a_cmd, &v, m).unwrap_or((f64::NAN, f64::NAN));
        assert!((mean - 0.006).abs() < 1e-12, "{mean}");
        assert!(sd < 1e-12);
        assert!(injected_power_w(&a_meas, &a_cmd[..3], &v, m).is_none());
        assert!(injected_power_w(&[], &[], &[], m).is_none());
    }
}

/// Wall impact-force sensors (PHYSICS.md §3: they resolve individual impacts). The signal
/// is the normal force the grains put on the wall, box-filtered over each sample period
/// (the engine's impulse ∫F dt over the window divided by its length).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceSensorConfig {
    /// Walls with a sensor (ICD names), default both pistons and x_minus.
    pub walls: Vec<String>,
    /// Full sample rate (Hz), default 100 kHz.
    pub sample_rate_hz: f64,
    /// Rate of the mean-force geometry_msgs/WrenchStamped topic (Hz), default 1 kHz.
    pub mean_rate_hz: f64,
    /// Batches per second of full-rate samples and of impact events, default 100.
    pub batch_rate_hz: f64,
    /// Noise RMS (N), default 1e-4 (assumption).
    pub noise_rms_n: f64,
}

impl Default for ForceSensorConfig {
    fn default() -> Self {
        ForceSensorConfig {
            walls: vec!["bottom".into(), "top".into(), "x_minus".into()],
            sample_rate_hz: 100_000.0,
            mean_rate_hz: 1_000.0,
            batch_rate_hz: 100.0,
            noise_rms_n: 1e-4,
        }
    }
}

/// Rates of the remaining streams (docs/ICD.md defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamRates {
    /// /clock (Hz), default 1 kHz.
    pub clock_hz: f64,
    /// Piston state (Hz), default 1 kHz.
    pub piston_state_hz: f64,
    /// Gravity (Hz), default 1 kHz.
    pub gravity_hz: f64,
    /// Drive state (Hz), default 100.
    pub drive_state_hz: f64,
    /// Science telemetry (Hz), default 10.
    pub science_hz: f64,
    /// Diagnostics (Hz), default 1.
    pub diagnostics_hz: f64,
    /// Grain positions, radii and vertical speeds (`cell/grains`) (Hz), default 100; 0 is off.
    pub grains_hz: f64,
}

impl Default for StreamRates {
    fn default() -> Self {
        StreamRates {
            clock_hz: 1000.0,
            piston_state_hz: 1000.0,
            gravity_hz: 1000.0,
            drive_state_hz: 100.0,
            science_hz: 10.0,
            diagnostics_hz: 1.0,
            grains_hz: 100.0,
        }
    }
}

/// Everything the instrument model needs besides the engine.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InstrumentConfig {
    /// Accelerometers.
    pub accelerometer: AccelerometerConfig,
    /// Force sensors.
    pub force: ForceSensorConfig,
    /// Cameras (None: no camera streams).
    pub cameras: Option<CameraConfig>,
    /// Other streams.
    pub rates: StreamRates,
    /// Motor envelope for telecommands.
    pub envelope: MotorEnvelope,
}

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
    fn wall(self) -> WallId {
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

#[derive(Clone, Copy, Debug)]
struct Schedule {
    period: u64,
    next: u64,
}

impl Schedule {
    fn new(rate_hz: f64, dt_s: f64) -> Option<Schedule> {
        if rate_hz.is_finite() && rate_hz > 0.0 {
            let period = ((1.0 / (rate_hz * dt_s)).round() as u64).max(1);
            Some(Schedule { period, next: period })
        } else {
            None
        }
    }
    fn due(&mut self, step: u64) -> bool {
        if step >= self.next {
            self.next += self.period;
            true
        } else {
            false
        }
    }
}

struct AccelChannel {
    piston: Piston,
    sample: Schedule,
    impulse_z_ns: f64,
    window_steps: u64,
    filtered: f64,
    batch: Vec<f64>,
    batch_first_t: f64,
    imu_sum: f64,
    imu_n: u32,
}

struct ForceChannel {
    wall: WallId,
    normal: Vector3<f64>,
    impulse: Vector3<f64>,
    window_steps: u64,
    mean_impulse: Vector3<f64>,
    mean_steps: u64,
    batch: Vec<f64>,
    batch_first_t: f64,
    impacts: Vec<ImpactEvent>,
}

/// The simulated instrument: engine + drive + sensors + cameras + science.
pub struct Instrument {
    engine: Box<dyn Engine>,
    cfg: InstrumentConfig,
    rng: ChaCha8Rng,
    accel: Vec<AccelChannel>,
    accel_imu: Option<Schedule>,
    accel_batch: Option<Schedule>,
    force: Vec<ForceChannel>,
    force_sample: Option<Schedule>,
    force_mean: Option<Schedule>,
    force_batch: Option<Schedule>,
    piston_state: Option<Schedule>,
    piston_impulse_ns: [f64; 2],
    piston_steps: u64,
    piston_energy_j: [f64; 2],
    clock: Option<Schedule>,
    gravity: Option<Schedule>,
    drive_state: Option<Schedule>,
    science: Option<Schedule>,
    diagnostics: Option<Schedule>,
    grains: Option<Schedule>,
    camera: Option<Schedule>,
    last_command_id: u32,
    gravity_fn: Option<Box<dyn granular::AccelerationField>>,
    /// Engine step of the last service point.
    mark: u64,
    /// Reused buffer for the engine's wall impulses.
    impulses: Vec<Vector3<f64>>,
    /// The cameras' renderer, kept for its buffers (None without cameras).
    renderer: Option<camera::Renderer>,
}

impl std::fmt::Debug for Instrument {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instrument").field("engine", &self.engine.kind()).finish_non_exhaustive()
    }
}

/// Why the instrument stopped.
#[derive(Debug, thiserror::Error)]
pub enum InstrumentError {
    /// The engine failed.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A sink failed (e.g. the recording's disk is full).
    #[error("output: {0:#}")]
    Sink(anyhow::Error),
    /// A configuration value is unusable.
    #[error("instrument configuration: {0}")]
    Config(String),
}

impl Instrument {
    /// Wraps an engine (either kind, see [`Engine`]). `seed` seeds the sensor noise;
    /// `gravity` (also set on the engine) is sampled for the gravity topic.
    pub fn new(
        engine: impl Into<Box<dyn Engine>>,
        cfg: InstrumentConfig,
        gravity: Option<(Box<dyn granular::AccelerationField>, Box<dyn granular::AccelerationField>)>,
        seed: u64,
    ) -> Result<Self, InstrumentError> {
        let mut engine: Box<dyn Engine> = engine.into();
        let dt = engine.dt_s();
        let mut walls = Vec::new();
        for name in &cfg.force.walls {
            let w = WallId::from_name(name)
                .filter(|w| w.index() < engine.walls().count())
                .ok_or_else(|| InstrumentError::Config(format!("force.walls: unknown wall '{name}'")))?;
            walls.push(w);
        }
        let normal = |w: WallId| match w {
            WallId::BOTTOM => Vector3::z(),
            WallId::TOP => -Vector3::z(),
            WallId::X_MINUS => Vector3::x(),
            WallId::X_PLUS => -Vector3::x(),
            WallId::Y_MINUS => Vector3::y(),
            WallId::Y_PLUS => -Vector3::y(),
            _ => Vector3::x(),
        };
        let a = &cfg.accelerometer;
        let accel = [Piston::Bottom, Piston::Top]
            .into_iter()
            .map(|piston| AccelChannel {
                piston,
                sample: Schedule::new(a.sample_rate_hz, dt)
                    .unwrap_or(Schedule { period: u64::MAX, next: u64::MAX }),
                impulse_z_ns: 0.0,
                window_steps: 0,
                filtered: 0.0,
                batch: Vec::new(),
                batch_first_t: 0.0,
                imu_sum: 0.0,
                imu_n: 0,
            })
            .collect();
        let force = walls
            .iter()
            .map(|&w| ForceChannel {
                wall: w,
                normal: normal(w),
                impulse: Vector3::zeros(),
                window_steps: 0,
                mean_impulse: Vector3::zeros(),
                mean_steps: 0,
                batch: Vec::new(),
                batch_first_t: 0.0,
                impacts: Vec::new(),
            })
            .collect();
        let (gravity_fn, engine_gravity) = match gravity {
            Some((for_topic, for_engine)) => (Some(for_topic), Some(for_engine)),
            None => (None, None),
        };
        if let Some(g) = engine_gravity {
            engine.set_gravity(g);
        }
        let r = cfg.rates;
        let renderer = cfg
            .cameras
            .map(camera::Renderer::new)
            .transpose()
            .map_err(|e| InstrumentError::Config(format!("cameras: {e}")))?;
        Ok(Instrument {
            accel_imu: Schedule::new(a.imu_rate_hz, dt),
            accel_batch: Schedule::new(a.batch_rate_hz, dt),
            force_sample: Schedule::new(cfg.force.sample_rate_hz, dt),
            force_mean: Schedule::new(cfg.force.mean_rate_hz, dt),
            force_batch: Schedule::new(cfg.force.batch_rate_hz, dt),
            piston_state: Schedule::new(r.piston_state_hz, dt),
            clock: Schedule::new(r.clock_hz, dt),
            gravity: Schedule::new(r.gravity_hz, dt),
            drive_state: Schedule::new(r.drive_state_hz, dt),
            science: Schedule::new(r.science_hz, dt),
            diagnostics: Schedule::new(r.diagnostics_hz, dt),
            grains: Schedule::new(r.grains_hz, dt),
            camera: cfg.cameras.as_ref().and_then(|c| Schedule::new(c.frame_rate_hz, dt)),
            piston_impulse_ns: [0.0; 2],
            piston_steps: 0,
            piston_energy_j: [0.0; 2],
            accel,
            force,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5e45_0125),
            cfg,
            engine,
            last_command_id: 0,
            gravity_fn,
            mark: 0,
            impulses: Vec::new(),
            renderer,
        })
    }

    /// The engine.
    pub fn engine(&self) -> &dyn Engine {
        &*self.engine
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.engine.time_s()
    }

    /// Sets both drives at rest from t = 0 (see [`drive::start_at_rest`]): the start of a
    /// protocol run. Call before the first step.
    pub fn start_at_rest(&mut self) {
        drive::start_at_rest(&mut *self.engine);
    }

    /// Applies a telecommand now and returns its acknowledgement (also emitted to `sink`).
    pub fn command(
        &mut self,
        cmd: &DriveCommand,
        sink: &mut dyn OutputSink,
    ) -> Result<CommandAck, InstrumentError> {
        let ack = drive::apply(cmd, &mut *self.engine, &self.cfg.envelope);
        if ack.accepted {
            self.last_command_id = ack.id;
        }
        sink.output(Output::Ack(ack.clone())).map_err(InstrumentError::Sink)?;
        Ok(ack)
    }

    fn schedules(&self) -> impl Iterator<Item = u64> + '_ {
        [
            self.accel.first().map(|c| c.sample),
            self.accel_imu,
            self.accel_batch,
            self.force_sample,
            self.force_mean,
            self.force_batch,
            self.piston_state,
            self.clock,
            self.gravity,
            self.drive_state,
            self.science,
            self.diagnostics,
            self.camera,
        ]
        .into_iter()
        .flatten()
        .map(|s| s.next)
    }

    /// Runs until simulated time `t_end_s` (rounded to whole steps), emitting outputs.
    pub fn run_until(&mut self, t_end_s: f64, sink: &mut dyn OutputSink) -> Result<(), InstrumentError> {
        let end_step = (t_end_s / self.engine.dt_s()).round().max(0.0) as u64;
        while self.engine.step_index() < end_step {
            let now = self.engine.step_index();
            let next = self.schedules().filter(|&s| s > now).min().unwrap_or(end_step).min(end_step);
            self.engine.run_steps(next - now)?;
            self.service(sink)?;
        }
        Ok(())
    }

    fn emit(sink: &mut dyn OutputSink, out: Output) -> Result<(), InstrumentError> {
        sink.output(out).map_err(InstrumentError::Sink)
    }

    fn service(&mut self, sink: &mut dyn OutputSink) -> Result<(), InstrumentError> {
        let step = self.engine.step_index();
        let dt = self.engine.dt_s();
        let t = self.engine.time_s();
        // Gather the engine's wall data since the last service point.
        let mut impulses = std::mem::take(&mut self.impulses);
        self.engine.take_wall_impulses_ns(&mut impulses);
        let since = step - self.mark;
        for ch in &mut self.accel {
            ch.impulse_z_ns += impulses.get(ch.piston.wall().index()).map_or(0.0, |v| v.z);
            ch.window_steps += since;
        }
        for ch in &mut self.force {
            let imp = impulses.get(ch.wall.index()).copied().unwrap_or_else(Vector3::zeros);
            ch.impulse += imp;
            ch.mean_impulse += imp;
            ch.window_steps += since;
            ch.mean_steps += since;
        }
        let frame = self.engine.wall_frame();
        for (k, p) in [Piston::Bottom, Piston::Top].into_iter().enumerate() {
            let iz = impulses.get(p.wall().index()).map_or(0.0, |v| v.z);
            self.piston_impulse_ns[k] += iz;
            let v = if k == 0 { frame.v_bottom_mps } else { frame.v_top_mps };
            // Work done by the piston on the grains over the window: −∫F_grains v dt.
            self.piston_energy_j[k] -= iz * v;
        }
        self.piston_steps += since;
        self.impulses = impulses;
        let impacts = self.engine.drain_impacts();
        for ev in impacts {
            if let Some(ch) = self.force.iter_mut().find(|c| c.wall == ev.wall) {
                ch.impacts.push(ev);
            }
        }
        // Force sensors.
        if self.force_sample.as_mut().is_some_and(|s| s.due(step)) {
            let noise = Normal::new(0.0, self.cfg.force.noise_rms_n.max(0.0)).ok();
            for ch in &mut self.force {
                let window = ch.window_steps.max(1) as f64 * dt;
                if ch.batch.is_empty() {
                    ch.batch_first_t = t;
                }
                let f_n = -ch.impulse.dot(&ch.normal) / window;
                let n = noise.map_or(0.0, |d| d.sample(&mut self.rng));
                ch.batch.push(f_n + n);
                ch.impulse = Vector3::zeros();
                ch.window_steps = 0;
            }
        }
        if self.force_mean.as_mut().is_some_and(|s| s.due(step)) {
            for ch in &mut self.force {
                let window = ch.mean_steps.max(1) as f64 * dt;
                let out = Output::WallForce { wall: ch.wall, t_s: t, force_n: ch.mean_impulse / window };
                ch.mean_impulse = Vector3::zeros();
                ch.mean_steps = 0;
                Self::emit(sink, out)?;
            }
        }
        let force_rate = self.force_sample.map_or(0.0, |s| 1.0 / (s.period as f64 * dt));
        if self.force_batch.as_mut().is_some_and(|s| s.due(step)) {
            for ch in &mut self.force {
                let samples = std::mem::take(&mut ch.batch);
                if !samples.is_empty() {
                    Self::emit(
                        sink,
                        Output::Samples {
                            source: SampleSource::Force(ch.wall),
                            t_s: t,
                            first_t_s: ch.batch_first_t,
                            rate_hz: force_rate,
                            samples,
                        },
                    )?;
                }
                let impacts = std::mem::take(&mut ch.impacts);
                Self::emit(sink, Output::Impacts { wall: ch.wall, t_s: t, impacts })?;
            }
        }
        // Accelerometers.
        let acfg = self.cfg.accelerometer;
        let accel_rate = self.accel.first().map_or(0.0, |c| 1.0 / (c.sample.period as f64 * dt));
        let alpha = if accel_rate > 0.0 {
            let rc = 1.0 / (2.0 * std::f64::consts::PI * acfg.bandwidth_hz.max(1e-9));
            let ts = 1.0 / accel_rate;
            ts / (ts + rc)
        } else {
            1.0
        };
        let noise = Normal::new(0.0, acfg.noise_rms_mps2.max(0.0)).ok();
        for k in 0..self.accel.len() {
            let piston = self.accel[k].piston;
            if !self.accel[k].sample.due(step) {
                continue;
            }
            let drive = match piston {
                Piston::Bottom => &self.engine.walls().bottom,
                Piston::Top => &self.engine.walls().top,
            };
            let a_cmd = drive.kinematics(t).a_mps2;
            let n = noise.map_or(0.0, |d| d.sample(&mut self.rng));
            let ch = &mut self.accel[k];
            let window = ch.window_steps.max(1) as f64 * dt;
            let f_grains = ch.impulse_z_ns / window;
            let raw = a_cmd + f_grains / acfg.moving_mass_kg.max(1e-12);
            ch.filtered += alpha * (raw - ch.filtered);
            let value = ch.filtered + n;
            if ch.batch.is_empty() {
                ch.batch_first_t = t;
            }
            ch.batch.push(value);
            ch.imu_sum += value;
            ch.imu_n += 1;
            ch.impulse_z_ns = 0.0;
            ch.window_steps = 0;
        }
        if self.accel_imu.as_mut().is_some_and(|s| s.due(step)) {
            for ch in &mut self.accel {
                if ch.imu_n > 0 {
                    let a = ch.imu_sum / ch.imu_n as f64;
                    ch.imu_sum = 0.0;
                    ch.imu_n = 0;
                    Self::emit(sink, Output::Accel { piston: ch.piston, t_s: t, a_mps2: a })?;
                }
            }
        }
        if self.accel_batch.as_mut().is_some_and(|s| s.due(step)) {
            for ch in &mut self.accel {
                let samples = std::mem::take(&mut ch.batch);
                if !samples.is_empty() {
                    Self::emit(
                        sink,
                        Output::Samples {
                            source: SampleSource::Accelerometer(ch.piston),
                            t_s: t,
                            first_t_s: ch.batch_first_t,
                            rate_hz: accel_rate,
                            samples,
                        },
                    )?;
                }
            }
        }
        if self.piston_state.as_mut().is_some_and(|s| s.due(step)) {
            let window = self.piston_steps.max(1) as f64 * dt;
            for (k, p) in [Piston::Bottom, Piston::Top].into_iter().enumerate() {
                let drive = if k == 0 { &self.engine.walls().bottom } else { &self.engine.walls().top };
                let kin = drive.kinematics(t);
                let (z, v) = if k == 0 {
                    (frame.z_bottom_m, frame.v_bottom_mps)
                } else {
                    (frame.z_top_m, frame.v_top_mps)
                };
                Self::emit(
                    sink,
                    Output::PistonState {
                        piston: p,
                        t_s: t,
                        z_m: z,
                        v_mps: v,
                        a_cmd_mps2: kin.a_mps2,
                        grain_force_n: self.piston_impulse_ns[k] / window,
                        injected_power_w: self.piston_energy_j[k] / window,
                    },
                )?;
            }
            self.piston_impulse_ns = [0.0; 2];
            self.piston_energy_j = [0.0; 2];
            self.piston_steps = 0;
        }
        if self.clock.as_mut().is_some_and(|s| s.due(step)) {
            Self::emit(sink, Output::Clock { t_s: t })?;
        }
        if self.gravity.as_mut().is_some_and(|s| s.due(step)) {
            let g = self.gravity_fn.as_ref().map_or_else(Vector3::zeros, |f| f.acceleration_mps2(t));
            Self::emit(sink, Output::Gravity { t_s: t, accel_mps2: g })?;
        }
        if self.drive_state.as_mut().is_some_and(|s| s.due(step)) {
            let w = self.engine.walls();
            let st = |d: &granular::PistonDrive| {
                let now = d.setting_at(t);
                PistonDriveState {
                    amplitude_m: now.amplitude_m,
                    target_amplitude_m: d.target().amplitude_m,
                    phase_rad: now.phase_rad,
                    ramp_progress: d.ramp_progress(t),
                }
            };
            Self::emit(
                sink,
                Output::DriveState {
                    t_s: t,
                    frequency_hz: w.bottom.setting_at(t).frequency_hz,
                    target_frequency_hz: w.bottom.target().frequency_hz,
                    bottom: st(&w.bottom),
                    top: st(&w.top),
                    last_command_id: self.last_command_id,
                },
            )?;
        }
        if self.science.as_mut().is_some_and(|s| s.due(step)) {
            Self::emit(sink, Output::Science(science::sample(&*self.engine)))?;
        }
        if self.grains.as_mut().is_some_and(|s| s.due(step)) {
            let g = self.engine.grains();
            let points = g
                .pos
                .iter()
                .zip(&g.radius)
                .zip(&g.vel)
                .map(|((p, r), v)| [p.x as f32, p.y as f32, p.z as f32, *r as f32, v.z as f32])
                .collect();
            Self::emit(sink, Output::Grains { t_s: t, points })?;
        }
        if self.camera.as_mut().is_some_and(|s| s.due(step)) {
            if let (Some(cam), Some(renderer)) = (&self.cfg.cameras, self.renderer.as_mut()) {
                let (z_min, z_max) = self.engine.config().cell.z_extent_m();
                let scene =
                    Scene::from_engine(self.engine.grains(), self.engine.walls(), &frame, z_min, z_max);
                for view in [CameraView::A, CameraView::B] {
                    let image =
                        renderer.render(view, &scene).map_err(|e| InstrumentError::Config(e.to_string()))?;
                    let intrinsics = camera::intrinsics(cam, view, &scene)
                        .map_err(|e| InstrumentError::Config(e.to_string()))?;
                    Self::emit(
                        sink,
                        Output::CameraFrame { view, t_s: t, frame: image, intrinsics: Box::new(intrinsics) },
                    )?;
                }
            }
        }
        if self.diagnostics.as_mut().is_some_and(|s| s.due(step)) {
            Self::emit(
                sink,
                Output::Diagnostics {
                    t_s: t,
                    steps: step,
                    max_speed_mps: science::max_speed_mps(&self.engine.grains().vel),
                    impacts_dropped: self.engine.impacts_dropped(),
                },
            )?;
        }
        self.mark = step;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    //! The instrument's streams (PHYSICS.md §3, A25; docs/ICD.md rates): stamps, sample rates,
    //! the accelerometer against the commanded motion, injected power two ways, and the force
    //! sensor's impulse against the impact events.
    use super::*;
    use granular::{CellPreset, GrainInit};
    use std::collections::HashMap;
    use std::f64::consts::PI;

    impl OutputSink for Vec<Output> {
        fn output(&mut self, out: Output) -> anyhow::Result<()> {
            self.push(out);
            Ok(())
        }
    }

    type TestResult = Result<(), InstrumentError>;

    /// Set S drive (PHYSICS.md §2.3): A = 5 mm, f = 10 Hz, bottom φ = 0, top φ = π; ε = 0.9.
    const A: f64 = 0.005;
    const OMEGA: f64 = 2.0 * PI * 10.0;
    const EPS: f64 = 0.9;

    /// Set S with 18 grains at rest: a 3×3 layer (6 mm pitch) centred 1.5 mm from each piston's
    /// t = 0 face (z = ∓18 mm), the top layer shifted by 1.5 mm in x and y so no grain of one
    /// layer meets one of the other. Each grain is hit once by its piston at ≈ 0.3 m/s near
    /// t ≈ 4.9 ms and flies off at ≈ 0.57 m/s, reaching the opposite piston after ≈ 60 ms.
    fn two_layers() -> Result<SoftSphereEngine, EngineError> {
        let cfg = CellPreset::set_s(18).config();
        let mut init = Vec::new();
        for i in -1..=1 {
            for j in -1..=1 {
                let (x, y) = (0.006 * i as f64, 0.006 * j as f64);
                for (dx, z) in [(0.0, -0.018), (0.0015, 0.018)] {
                    init.push(GrainInit {
                        species: 0,
                        pos: Vector3::new(x + dx, y + dx, z),
                        vel: Vector3::zeros(),
                        omega: Vector3::zeros(),
                    });
                }
            }
        }
        SoftSphereEngine::from_grains(cfg, &init)
    }

    /// Noise-free sensors; the accelerometer bandwidth as given.
    fn quiet(bandwidth_hz: f64) -> InstrumentConfig {
        InstrumentConfig {
            accelerometer: AccelerometerConfig { noise_rms_mps2: 0.0, bandwidth_hz, ..Default::default() },
            force: ForceSensorConfig { noise_rms_n: 0.0, ..Default::default() },
            ..Default::default()
        }
    }

    fn stamp(o: &Output) -> (String, f64) {
        match o {
            Output::Clock { t_s } => ("clock".into(), *t_s),
            Output::Grains { t_s, .. } => ("grains".into(), *t_s),
            Output::Accel { piston, t_s, .. } => (format!("accel/{}", piston.name()), *t_s),
            Output::Samples { source, t_s, .. } => (format!("samples/{source:?}"), *t_s),
            Output::PistonState { piston, t_s, .. } => (format!("state/{}", piston.name()), *t_s),
            Output::WallForce { wall, t_s, .. } => (format!("force/{}", wall.name()), *t_s),
            Output::Impacts { wall, t_s, .. } => (format!("impacts/{}", wall.name()), *t_s),
            Output::CameraFrame { view, t_s, .. } => (format!("camera/{view:?}"), *t_s),
            Output::Gravity { t_s, .. } => ("gravity".into(), *t_s),
            Output::DriveState { t_s, .. } => ("drive_state".into(), *t_s),
            Output::Ack(a) => ("ack".into(), a.effective_t_s),
            Output::Science(s) => ("science".into(), s.t_s),
            Output::Diagnostics { t_s, .. } => ("diagnostics".into(), *t_s),
        }
    }

    /// (sample time, value) of every full-rate sample of `source`, and the batches' rate.
    fn samples_of(outs: &[Output], which: SampleSource) -> (Vec<(f64, f64)>, Vec<f64>) {
        let (mut all, mut rates) = (Vec::new(), Vec::new());
        for o in outs {
            if let Output::Samples { source, first_t_s, rate_hz, samples, .. } = o {
                if *source == which {
                    rates.push(*rate_hz);
                    all.extend(samples.iter().enumerate().map(|(k, &v)| (first_t_s + k as f64 / rate_hz, v)));
                }
            }
        }
        (all, rates)
    }

    #[test]
    fn stamps_are_monotonic_per_stream_and_force_rate_is_100_khz() -> TestResult {
        let mut cfg = quiet(4_000.0);
        cfg.rates.science_hz = 200.0;
        cfg.rates.diagnostics_hz = 100.0;
        let mut inst = Instrument::new(two_layers()?, cfg, None, 1)?;
        let dt = inst.engine().dt_s();
        let mut outs: Vec<Output> = Vec::new();
        let t_end = 0.05;
        inst.run_until(t_end, &mut outs)?;
        let mut last: HashMap<String, (f64, usize)> = HashMap::new();
        for o in &outs {
            let (key, t) = stamp(o);
            // Every stamp is a whole number of engine steps in (0, t_end].
            assert!(t > 0.0 && t <= t_end + dt, "{key}: t = {t}");
            assert!(((t / dt) - (t / dt).round()).abs() < 1e-6, "{key}: t = {t} is not on a step");
            let e = last.entry(key.clone()).or_insert((f64::NEG_INFINITY, 0));
            assert!(t > e.0, "{key}: stamp {t} after {}", e.0);
            *e = (t, e.1 + 1);
        }
        // Each stream at its rate (docs/ICD.md defaults), ±1 for the rounding of the period.
        for (key, rate) in [
            ("clock", 1000.0),
            ("gravity", 1000.0),
            ("drive_state", 100.0),
            ("science", 200.0),
            ("diagnostics", 100.0),
            ("accel/bottom", 1000.0),
            ("state/top", 1000.0),
            ("force/x_minus", 1000.0),
            ("impacts/bottom", 100.0),
            ("samples/Force(WallId(0))", 100.0),
            ("samples/Accelerometer(Bottom)", 100.0),
        ] {
            let n = last.get(key).map_or(0, |e| e.1) as f64;
            assert!((n - rate * t_end).abs() <= 1.0, "{key}: {n} outputs, expected {}", rate * t_end);
        }
        // Sample batches: contiguous (each batch's first sample one period after the previous
        // batch's last), the last sample not after the batch stamp, and the force sensors at
        // 100 kHz to within one engine step: |1/rate − 10 µs| ≤ dt/2 (whole steps per sample).
        let mut prev_last: HashMap<String, f64> = HashMap::new();
        for o in &outs {
            if let Output::Samples { source, t_s, first_t_s, rate_hz, samples } = o {
                let last_t = first_t_s + (samples.len() as f64 - 1.0) / rate_hz;
                assert!(last_t <= t_s + 1e-12, "{source:?}: last sample {last_t} after stamp {t_s}");
                if let Some(p) = prev_last.insert(format!("{source:?}"), last_t) {
                    assert!((first_t_s - p - 1.0 / rate_hz).abs() < 1e-9, "{source:?}: gap at {first_t_s}");
                }
                let (nominal, what) = match source {
                    SampleSource::Force(_) => (100_000.0, "force"),
                    SampleSource::Accelerometer(_) => (10_000.0, "accel"),
                };
                assert!(
                    (1.0 / rate_hz - 1.0 / nominal).abs() <= 0.5 * dt + 1e-15,
                    "{what} rate {rate_hz} Hz vs {nominal} Hz, dt = {dt}"
                );
            }
        }
        // Every sample up to the last batch came out: n = rate × t_last_batch (±1).
        let (force, rates) = samples_of(&outs, SampleSource::Force(WallId::BOTTOM));
        let t_batch = last.get("samples/Force(WallId(0))").map_or(0.0, |e| e.0);
        let expected = rates[0] * t_batch;
        assert!((force.len() as f64 - expected).abs() <= 1.0, "{} samples, expected {expected}", force.len());
        Ok(())
    }

    /// Steady-state response of the accelerometer's discrete first-order low-pass
    /// y_n = y_{n−1} + α (x_n − y_{n−1}), α = T/(T + RC), RC = 1/(2π f_c), to x_n = sin(ω t_n):
    /// y_n = |H| sin(ω t_n + arg H) with H = α / (1 − (1 − α) e^{−jωT}).
    fn low_pass_gain_phase(bandwidth_hz: f64, sample_period_s: f64) -> (f64, f64) {
        let rc = 1.0 / (2.0 * PI * bandwidth_hz);
        let alpha = sample_period_s / (sample_period_s + rc);
        let wt = OMEGA * sample_period_s;
        let (re, im) = (1.0 - (1.0 - alpha) * wt.cos(), (1.0 - alpha) * wt.sin());
        (alpha / re.hypot(im), -im.atan2(re))
    }

    #[test]
    fn accelerometer_without_grains_reads_the_commanded_acceleration() -> TestResult {
        // No grain touches a piston (one grain at rest at the centre, which the pistons, at
        // |z| ≥ 15 mm, never reach: an empty engine rebuilds its neighbour grid every step and
        // is 40× slower), so the sensor reads the commanded −Aω² sin(ωt + φ) through its
        // low-pass. With the default 4 kHz bandwidth at 10 kHz: |H| ≈ 0.99998, arg H ≈ −2.5 mrad
        // (0.05 m/s² at the zero crossings); compared with the analytic filtered sinusoid after
        // 30 samples (transient (1 − α)^30 < 1e-16) to 1e-9·Aω². With a 1 GHz bandwidth the
        // reading is a_cmd itself to 1e-6·Aω² (well inside 1%).
        for (bandwidth_hz, gain_known) in [(4_000.0, true), (1.0e9, false)] {
            let cfg = CellPreset::set_s(1).config();
            let idle = GrainInit {
                species: 0,
                pos: Vector3::zeros(),
                vel: Vector3::zeros(),
                omega: Vector3::zeros(),
            };
            let engine = SoftSphereEngine::from_grains(cfg, &[idle])?;
            let mut inst = Instrument::new(engine, quiet(bandwidth_hz), None, 3)?;
            let mut outs: Vec<Output> = Vec::new();
            inst.run_until(0.05, &mut outs)?;
            assert!(inst.engine().wall_contacts().is_empty());
            for (piston, phi) in [(Piston::Bottom, 0.0), (Piston::Top, PI)] {
                let (s, rates) = samples_of(&outs, SampleSource::Accelerometer(piston));
                let period = 1.0 / rates[0];
                let (gain, lag) =
                    if gain_known { low_pass_gain_phase(bandwidth_hz, period) } else { (1.0, 0.0) };
                let tol = if gain_known { 1e-9 } else { 1e-6 } * A * OMEGA * OMEGA;
                assert!(s.len() >= 390, "{} samples", s.len());
                for &(t, a) in &s[30..] {
                    let want = -A * OMEGA * OMEGA * gain * (OMEGA * t + phi + lag).sin();
                    assert!(
                        (a - want).abs() <= tol,
                        "{piston:?} f_c {bandwidth_hz}: a({t}) = {a}, want {want}"
                    );
                }
                if gain_known {
                    // The lag is really there: the unfiltered a_cmd is off by ≈ Aω²·2.5e-3.
                    let worst = s[30..]
                        .iter()
                        .map(|&(t, a)| (a + A * OMEGA * OMEGA * (OMEGA * t + phi).sin()).abs())
                        .fold(0.0, f64::max);
                    assert!(worst > 1e-3 * A * OMEGA * OMEGA, "no filter lag seen: {worst}");
                }
            }
        }
        Ok(())
    }

    /// ∫P dt of `piston` from its PistonState stream over windows ending at or before `t_max`.
    fn energy_from_state(outs: &[Output], piston: Piston, t_max: f64) -> f64 {
        let (mut e, mut t_prev) = (0.0, 0.0);
        for o in outs {
            if let Output::PistonState { piston: p, t_s, injected_power_w, .. } = o {
                if *p == piston && *t_s <= t_max {
                    e += injected_power_w * (t_s - t_prev);
                    t_prev = *t_s;
                }
            }
        }
        e
    }

    #[test]
    fn injected_power_from_piston_state_equals_the_accelerometer_estimate() -> TestResult {
        // One drive period (0.1 s), noise off, accelerometer bandwidth 1 GHz. PHYSICS.md §3:
        // the shaft accelerometers give the injected power; with a_meas = a_cmd + F_grains/m the
        // instrument's estimate is P = −m (a_meas − a_cmd)·v (v, a_cmd: the commanded motion).
        // PistonState's power is −F·v accumulated at every service point (≤ 10 µs apart).
        // Bound on the difference of the two energies: the grain impulse of each accelerometer
        // window |J_k| times the change of v within a window, ≤ Aω²·(T_acc + T_force).
        let mut inst = Instrument::new(two_layers()?, quiet(1.0e9), None, 5)?;
        let m = inst.cfg.accelerometer.moving_mass_kg;
        let mut outs: Vec<Output> = Vec::new();
        inst.run_until(0.05, &mut outs)?;
        let t_half = inst.time_s();
        let ke_half = inst.engine().kinetic_energy_j();
        assert!(inst.engine().wall_contacts().is_empty(), "a contact is open at t = {t_half}");
        inst.run_until(0.1, &mut outs)?;
        assert!(inst.engine().wall_contacts().is_empty(), "a contact is open at the end");
        for piston in [Piston::Bottom, Piston::Top] {
            let e_state = energy_from_state(&outs, piston, f64::INFINITY);
            let (s, rates) = samples_of(&outs, SampleSource::Accelerometer(piston));
            let drive = match piston {
                Piston::Bottom => &inst.engine().walls().bottom,
                Piston::Top => &inst.engine().walls().top,
            };
            let (mut e_acc, mut gross_impulse) = (0.0, 0.0);
            for &(t, a) in &s {
                let kin = drive.kinematics(t);
                let j = m * (a - kin.a_mps2) / rates[0];
                e_acc -= j * kin.v_mps;
                gross_impulse += j.abs();
            }
            let force_rate = samples_of(&outs, SampleSource::Force(piston.wall())).1[0];
            let tol = gross_impulse * A * OMEGA * OMEGA * (1.0 / rates[0] + 1.0 / force_rate);
            // 9 grains of m_g = 4.19e-6 kg, each given (1 + ε)·0.3 m/s: Σ|J| ≈ 2e-5 N·s.
            assert!(gross_impulse > 1e-5, "{piston:?}: no impacts seen ({gross_impulse} N s)");
            assert!(
                (e_acc - e_state).abs() <= tol,
                "{piston:?}: ∫P dt from PistonState {e_state:e} J, from the accelerometer {e_acc:e} J (tol {tol:e})"
            );
        }
        // Energy balance of the first impacts (grains at rest hit by a piston of ~constant
        // speed V, restitution ε): the piston does W = J·V = m(1 + ε)V² and the grain keeps
        // ½m(1 + ε)²V², so KE/W = (1 + ε)/2 = 0.95. Tolerance 1% (V changes by < 1% during the
        // ~25 µs contacts).
        let w_half =
            energy_from_state(&outs, Piston::Bottom, t_half) + energy_from_state(&outs, Piston::Top, t_half);
        let ratio = ke_half / w_half;
        assert!(
            w_half > 0.0 && (ratio - (1.0 + EPS) / 2.0).abs() < 0.01 * (1.0 + EPS) / 2.0,
            "KE/W = {ratio}"
        );
        Ok(())
    }

    #[test]
    fn force_sensor_impulse_equals_the_impacts_impulse() -> TestResult {
        // The same contacts seen two ways (PHYSICS.md A25: the wall sensor is the sum of the
        // normal contact forces, each impact's impulse ∫F dt recorded). Run to a force-batch
        // boundary (5 × 10 ms, so every completed impact has been emitted) with no contact open;
        // then Σ samples / rate = Σ impulse_normal of the impacts on that wall. Both are sums of
        // the same per-step forces × dt, so they agree to rounding: 1e-9 relative (the
        // acceptance criterion asks for 1%).
        let engine = two_layers()?;
        let dt = engine.dt_s();
        let batch_steps = (1.0 / (100.0 * dt)).round();
        let t_end = 5.0 * batch_steps * dt;
        let mut inst = Instrument::new(engine, quiet(4_000.0), None, 7)?;
        let mut outs: Vec<Output> = Vec::new();
        inst.run_until(t_end, &mut outs)?;
        assert!(inst.engine().wall_contacts().is_empty(), "a contact is open at the end");
        let m_g = inst.engine().grains().mass[0];
        let impacts_on = |wall: WallId| -> Vec<ImpactEvent> {
            outs.iter()
                .filter_map(|o| match o {
                    Output::Impacts { wall: w, impacts, .. } if *w == wall => Some(impacts.clone()),
                    _ => None,
                })
                .flatten()
                .collect()
        };
        for wall in [WallId::BOTTOM, WallId::TOP] {
            let (s, rates) = samples_of(&outs, SampleSource::Force(wall));
            let sensor_ns = s.iter().map(|&(_, f)| f).sum::<f64>() / rates[0];
            let impacts = impacts_on(wall);
            // Each of the 9 grains of the layer hit once (the layers leave at ≈ 0.57 m/s and
            // need ≈ 60 ms to reach the other piston).
            assert_eq!(impacts.len(), 9, "{}: {impacts:#?}", wall.name());
            let events_ns: f64 = impacts.iter().map(|e| e.impulse_normal_ns).sum();
            assert!(
                (sensor_ns - events_ns).abs() <= 1e-9 * events_ns,
                "{}: sensor {sensor_ns:e} N·s, impacts {events_ns:e} N·s",
                wall.name()
            );
            for ev in &impacts {
                // A grain hit by a prescribed (infinitely heavy) wall at normal speed u takes
                // J = m(1 + ε)u; 2% (the piston decelerates by < 1% during the contact).
                let want = m_g * (1.0 + EPS) * ev.normal_speed_mps;
                assert!((ev.impulse_normal_ns - want).abs() <= 0.02 * want, "{ev:?}: want J = {want:e}");
                assert!(
                    ev.wall == wall && 0.0 < ev.t_start_s && ev.t_start_s < ev.t_end_s && ev.t_end_s <= t_end
                );
            }
        }
        // No grain reaches x_minus: its sensor reads exactly 0 (noise off) and has no impact.
        let (s, _) = samples_of(&outs, SampleSource::Force(WallId::X_MINUS));
        assert!(!s.is_empty() && s.iter().all(|&(_, f)| f == 0.0));
        assert!(impacts_on(WallId::X_MINUS).is_empty());
        Ok(())
    }
}
