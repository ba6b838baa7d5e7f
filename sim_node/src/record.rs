//! The node side: maps the instrument's outputs onto the ROS 2 messages of the catalogue
//! (docs/ICD.md) and records them into MCAP in the rosbag2 convention. This is the only
//! place where the simulation meets ROS types; the engine and instrument stay ROS-free.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use bridge::{ChannelId, McapRecorder, RecorderOptions, RecordingSummary};
use msgs::builtin_interfaces::Time;
use msgs::catalogue::{Camera, Catalogue, Piston as MPiston, TopicKey, Wall as MWall};
use msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use msgs::geometry_msgs::{Accel, AccelStamped, Point, Quaternion, Vector3 as MVec, Wrench, WrenchStamped};
use msgs::rosgraph_msgs::Clock;
use msgs::sensor_msgs::{CameraInfo, Image, Imu, PointCloud2};
use msgs::spacegrains_msgs::{
    CommandAck, DriveState, Impact, ImpactArray, PistonState, ProtocolEvent, SampleBatch, ScienceTelemetry,
};
use msgs::std_msgs::Header;
use nalgebra::Vector3;
use serde::Serialize;

use crate::instrument::camera::{CameraIntrinsics, CameraView, Frame};
use crate::instrument::drive::CommandAck as DriveAck;
use crate::instrument::science::ScienceSample;
use crate::instrument::{Output, OutputSink, Piston, PistonDriveState, SampleSource};
use crate::mission::MissionEpoch;
use granular::{ImpactEvent, WallId};

/// Simulated time (s) → ROS time, at mission epoch `epoch` (the Unix epoch: simulated time
/// itself).
pub fn ros_time(epoch: MissionEpoch, t_s: f64) -> Time {
    Time::from_nanos(epoch.stamp_ns(t_s))
}

fn header(e: MissionEpoch, t_s: f64, frame: &str) -> Header {
    Header { stamp: ros_time(e, t_s), frame_id: frame.to_string() }
}

fn mvec(v: &Vector3<f64>) -> MVec {
    MVec { x: v.x, y: v.y, z: v.z }
}

fn piston(p: Piston) -> MPiston {
    match p {
        Piston::Bottom => MPiston::Bottom,
        Piston::Top => MPiston::Top,
    }
}

/// Catalogue wall of an engine wall (partitions have no sensor topic).
pub fn wall(w: WallId) -> Option<MWall> {
    Some(match w {
        WallId::BOTTOM => MWall::Bottom,
        WallId::TOP => MWall::Top,
        WallId::X_MINUS => MWall::XMinus,
        WallId::X_PLUS => MWall::XPlus,
        WallId::Y_MINUS => MWall::YMinus,
        WallId::Y_PLUS => MWall::YPlus,
        _ => return None,
    })
}

/// A protocol event for `/protocol/events`.
#[derive(Clone, Debug, PartialEq)]
pub struct ProtocolEventOut {
    /// Time (s).
    pub t_s: f64,
    /// ProtocolEvent kind constant.
    pub kind: u8,
    /// Timeline step index.
    pub step_index: u32,
    /// Step name.
    pub step_name: String,
    /// Text.
    pub text: String,
}

/// Fields of `cell/grains` (PointCloud2, float32 each, in this order).
pub const GRAIN_FIELDS: [&str; 5] = ["x", "y", "z", "radius", "vz"];

/// One encoded message: (topic key, log time (s), CDR bytes).
type Encoded = (TopicKey, f64, Vec<u8>);

/// Encodes each instrument output as (topic key, log time, CDR bytes), its stamps in mission
/// time at `e` (the log time stays simulated time: the recorder adds the epoch).
pub fn encode(out: &Output, e: MissionEpoch) -> Result<Vec<(TopicKey, f64, Vec<u8>)>> {
    Ok(match out {
        Output::Clock { t_s } => vec![encode_clock(e, *t_s)?],
        Output::Grains { t_s, points } => vec![encode_grains(e, *t_s, points)?],
        Output::Accel { piston: p, t_s, a_mps2 } => vec![encode_accel(e, *p, *t_s, *a_mps2)?],
        Output::Samples { source, t_s, first_t_s, rate_hz, samples } => {
            encode_samples(e, *source, *t_s, *first_t_s, *rate_hz, samples)?.into_iter().collect()
        }
        Output::PistonState { piston: p, t_s, z_m, v_mps, a_cmd_mps2, grain_force_n, injected_power_w } => {
            let state = PistonState {
                header: header(e, *t_s, "cell"),
                position_m: *z_m,
                velocity_m_s: *v_mps,
                commanded_acceleration_m_s2: *a_cmd_mps2,
                grain_force_n: *grain_force_n,
                injected_power_w: *injected_power_w,
            };
            vec![message(TopicKey::PistonState(piston(*p)), *t_s, &state)?]
        }
        Output::WallForce { wall: w, t_s, force_n } => {
            encode_wall_force(e, *w, *t_s, force_n)?.into_iter().collect()
        }
        Output::Impacts { wall: w, t_s, impacts } => {
            encode_impacts(e, *w, *t_s, impacts)?.into_iter().collect()
        }
        Output::CameraFrame { view, t_s, frame, intrinsics } => {
            encode_camera_frame(e, *view, *t_s, frame, intrinsics)?
        }
        Output::Gravity { t_s, accel_mps2 } => vec![encode_gravity(e, *t_s, accel_mps2)?],
        Output::DriveState { t_s, frequency_hz, target_frequency_hz, bottom, top, last_command_id } => {
            vec![encode_drive_state(
                e,
                *t_s,
                *frequency_hz,
                *target_frequency_hz,
                bottom,
                top,
                *last_command_id,
            )?]
        }
        Output::Ack(a) => vec![encode_ack(e, a)?],
        Output::Science(s) => vec![encode_science(e, s)?],
        Output::Diagnostics { t_s, steps, max_speed_mps, impacts_dropped } => {
            vec![encode_diagnostics(e, *t_s, *steps, *max_speed_mps, *impacts_dropped)?]
        }
    })
}

/// Encodes `msg` as CDR for topic `key` at log time `t_s`.
fn message<M: Serialize>(key: TopicKey, t_s: f64, msg: &M) -> Result<Encoded> {
    Ok((key, t_s, msgs::encode_cdr(msg)?))
}

/// `/clock` (rosgraph_msgs/Clock) at simulated time `t_s`.
fn encode_clock(e: MissionEpoch, t_s: f64) -> Result<Encoded> {
    message(TopicKey::Clock, t_s, &Clock { clock: ros_time(e, t_s) })
}

/// `cell/grains` (PointCloud2 with the [`GRAIN_FIELDS`]).
fn encode_grains(e: MissionEpoch, t_s: f64, points: &[[f32; 5]]) -> Result<Encoded> {
    let cloud = PointCloud2::from_f32_points(
        header(e, t_s, "cell"),
        &GRAIN_FIELDS,
        points.iter().map(|p| p.to_vec()),
    );
    message(TopicKey::CellGrains, t_s, &cloud)
}

/// A piston's decimated accelerometer reading (sensor_msgs/Imu, z only, no orientation).
fn encode_accel(e: MissionEpoch, p: Piston, t_s: f64, a_mps2: f64) -> Result<Encoded> {
    let mut imu = Imu {
        header: header(e, t_s, &format!("piston_{}", p.name())),
        orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
        linear_acceleration: MVec { x: 0.0, y: 0.0, z: a_mps2 },
        ..Default::default()
    };
    imu.orientation_covariance[0] = -1.0;
    imu.angular_velocity_covariance[0] = -1.0;
    message(TopicKey::PistonAccel(piston(p)), t_s, &imu)
}

/// A batch of full-rate samples (SampleBatch); `None` for a wall without a sensor topic.
fn encode_samples(
    e: MissionEpoch,
    source: SampleSource,
    t_s: f64,
    first_t_s: f64,
    rate_hz: f64,
    samples: &[f64],
) -> Result<Option<Encoded>> {
    let (key, frame, quantity, unit) = match source {
        SampleSource::Accelerometer(p) => (
            TopicKey::PistonAccelSamples(piston(p)),
            format!("piston_{}", p.name()),
            "acceleration_z",
            "m/s^2",
        ),
        SampleSource::Force(w) => match wall(w) {
            Some(mw) => {
                (TopicKey::WallForceSamples(mw), format!("wall_{}", mw.as_str()), "normal_force", "N")
            }
            None => return Ok(None),
        },
    };
    let msg = SampleBatch {
        header: header(e, t_s, &frame),
        sample_rate_hz: rate_hz,
        first_sample_time: ros_time(e, first_t_s),
        quantity: quantity.into(),
        unit: unit.into(),
        samples: samples.to_vec(),
    };
    message(key, t_s, &msg).map(Some)
}

/// A wall's mean force (WrenchStamped); `None` for a wall without a sensor topic.
fn encode_wall_force(
    e: MissionEpoch,
    w: WallId,
    t_s: f64,
    force_n: &Vector3<f64>,
) -> Result<Option<Encoded>> {
    let Some(mw) = wall(w) else { return Ok(None) };
    let msg = WrenchStamped {
        header: header(e, t_s, "cell"),
        wrench: Wrench { force: mvec(force_n), torque: MVec::default() },
    };
    message(TopicKey::WallForce(mw), t_s, &msg).map(Some)
}

/// A wall's completed impacts (ImpactArray); `None` for a wall without a sensor topic.
fn encode_impacts(e: MissionEpoch, w: WallId, t_s: f64, impacts: &[ImpactEvent]) -> Result<Option<Encoded>> {
    let Some(mw) = wall(w) else { return Ok(None) };
    let msg = ImpactArray {
        header: header(e, t_s, "cell"),
        impacts: impacts
            .iter()
            .map(|i| Impact {
                time: ros_time(e, i.t_start_s),
                wall: mw.impact_code(),
                grain_id: i.grain,
                point: Point { x: i.point_m.x, y: i.point_m.y, z: i.point_m.z },
                impulse_n_s: i.impulse_normal_n_s,
                peak_force_n: i.peak_force_n,
                normal_speed_m_s: i.normal_speed_mps,
            })
            .collect(),
    };
    message(TopicKey::WallImpacts(mw), t_s, &msg).map(Some)
}

/// A camera frame: its Image, then its CameraInfo.
fn encode_camera_frame(
    e: MissionEpoch,
    view: CameraView,
    t_s: f64,
    frame: &Frame,
    intrinsics: &CameraIntrinsics,
) -> Result<Vec<Encoded>> {
    let cam = match view {
        CameraView::A => Camera::A,
        CameraView::B => Camera::B,
    };
    let frame_id = format!("camera_{}", cam.as_str());
    let img = Image {
        header: header(e, t_s, &frame_id),
        height: frame.height,
        width: frame.width,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: frame.width,
        data: frame.data.clone(),
    };
    let info = CameraInfo {
        header: header(e, t_s, &frame_id),
        height: intrinsics.height,
        width: intrinsics.width,
        distortion_model: intrinsics.distortion_model.into(),
        d: intrinsics.d.to_vec(),
        k: intrinsics.k,
        r: intrinsics.r,
        p: intrinsics.p,
        ..Default::default()
    };
    Ok(vec![message(TopicKey::CameraImage(cam), t_s, &img)?, message(TopicKey::CameraInfo(cam), t_s, &info)?])
}

/// The residual acceleration of the cell (AccelStamped).
fn encode_gravity(e: MissionEpoch, t_s: f64, accel_mps2: &Vector3<f64>) -> Result<Encoded> {
    let msg = AccelStamped {
        header: header(e, t_s, "cell"),
        accel: Accel { linear: mvec(accel_mps2), angular: MVec::default() },
    };
    message(TopicKey::Gravity, t_s, &msg)
}

/// The drive's state (DriveState): common frequency and both pistons.
fn encode_drive_state(
    e: MissionEpoch,
    t_s: f64,
    frequency_hz: f64,
    target_frequency_hz: f64,
    bottom: &PistonDriveState,
    top: &PistonDriveState,
    last_command_id: u32,
) -> Result<Encoded> {
    let msg = DriveState {
        header: header(e, t_s, "cell"),
        frequency_hz,
        target_frequency_hz,
        bottom_amplitude_m: bottom.amplitude_m,
        bottom_target_amplitude_m: bottom.target_amplitude_m,
        bottom_phase_rad: bottom.phase_rad,
        bottom_ramp_progress: bottom.ramp_progress,
        top_amplitude_m: top.amplitude_m,
        top_target_amplitude_m: top.target_amplitude_m,
        top_phase_rad: top.phase_rad,
        top_ramp_progress: top.ramp_progress,
        last_command_id,
    };
    message(TopicKey::DriveState, t_s, &msg)
}

/// A command's acknowledgement (CommandAck), logged when the command was received (its
/// effective time is a field): a recording stays in time order whatever a sender asks for.
fn encode_ack(e: MissionEpoch, a: &DriveAck) -> Result<Encoded> {
    let msg = CommandAck {
        id: a.id,
        accepted: a.accepted,
        reason: a.reason.clone(),
        effective_time: ros_time(e, a.effective_t_s),
    };
    message(TopicKey::DriveAck, a.received_t_s, &msg)
}

/// Science telemetry (ScienceTelemetry): KS statistics, regime, cluster, compartments.
fn encode_science(e: MissionEpoch, s: &ScienceSample) -> Result<Encoded> {
    let regime = s.regime.map_or(ScienceTelemetry::REGIME_UNKNOWN, |r| r.code());
    let msg = ScienceTelemetry {
        header: header(e, s.t_s, "cell"),
        ks_statistic_z: s.ks_z,
        ks_statistic_xy: s.ks_xy,
        ks_threshold: s.ks_threshold,
        regime,
        regime_name: ScienceTelemetry::regime_name_of(regime).into(),
        granular_temperature_j: s.granular_temperature_j,
        cluster_z_m: s.cluster_z_m,
        cluster_thickness_m: s.cluster_thickness_m,
        compartment_counts: s.compartments.map(|c| c.to_vec()).unwrap_or_default(),
        packing_fraction: s.packing_fraction,
    };
    message(TopicKey::Science, s.t_s, &msg)
}

/// Engine health (DiagnosticArray with one status; a warning when impacts were dropped).
fn encode_diagnostics(
    e: MissionEpoch,
    t_s: f64,
    steps: u64,
    max_speed_mps: f64,
    impacts_dropped: u64,
) -> Result<Encoded> {
    let kv = |k: &str, v: String| KeyValue { key: k.into(), value: v };
    let msg = DiagnosticArray {
        header: header(e, t_s, ""),
        status: vec![DiagnosticStatus {
            level: if impacts_dropped > 0 { 1 } else { 0 },
            name: "spacegrains: engine".into(),
            message: if impacts_dropped > 0 { "impact events dropped".into() } else { "OK".into() },
            hardware_id: "sim_node".into(),
            values: vec![
                kv("steps", steps.to_string()),
                kv("max_speed_m_s", format!("{max_speed_mps:.6}")),
                kv("impacts_dropped", impacts_dropped.to_string()),
            ],
        }],
    };
    message(TopicKey::Diagnostics, t_s, &msg)
}

/// Encodes a protocol event as `spacegrains_msgs/msg/ProtocolEvent` CDR, stamped in mission
/// time at `e`.
pub fn encode_protocol_event(e: MissionEpoch, ev: &ProtocolEventOut) -> Result<Vec<u8>> {
    let msg = ProtocolEvent {
        header: header(e, ev.t_s, "cell"),
        kind: ev.kind,
        step_index: ev.step_index,
        step_name: ev.step_name.clone(),
        text: ev.text.clone(),
    };
    Ok(msgs::encode_cdr(&msg)?)
}

/// Receives what the recording gets, as it is written: the metadata records and every message
/// as (topic, log time, CDR bytes). The Rerun logger is one (`sim_node run --rerun-…`), so that
/// live views and replays of the file go through the same messages.
pub trait MessageTap: Send {
    /// A metadata record (e.g. `spacegrains`, with the cell's dimensions).
    fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<()>;
    /// One message of `topic` at log time `t_ns` (ns: the mission epoch plus simulated time,
    /// as in the recording).
    fn message(&mut self, topic: &str, t_ns: u64, cdr: &[u8]) -> Result<()>;
    /// The run is over.
    fn finish(&mut self) -> Result<()>;
}

/// A tap that fails is reported once and dropped: the recording goes on without it.
fn keep_tap(result: Result<()>) -> bool {
    match result {
        Ok(()) => true,
        Err(e) => {
            eprintln!("warning: {e:#}; that stream stops here, the recording goes on");
            false
        }
    }
}

/// Records the instrument's outputs into an MCAP file.
pub struct McapSink {
    rec: Option<McapRecorder>,
    catalogue: Catalogue,
    channels: HashMap<TopicKey, ChannelId>,
    /// Messages per topic key.
    pub counts: BTreeMap<String, u64>,
    /// Last log time per topic (monotonic check).
    last_t: HashMap<TopicKey, u64>,
    /// Receivers of every message written (see [`MessageTap`]).
    taps: Vec<Box<dyn MessageTap>>,
    /// Mission epoch: log times and stamps are this plus simulated time.
    epoch: MissionEpoch,
    /// The instrument's clock jumps (clock-jump faults): (start s, end s, offset ns), added to
    /// the stamps of its outputs produced in the window, never to the log times.
    clock_jumps: Vec<(f64, f64, i64)>,
}

impl std::fmt::Debug for McapSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSink").field("counts", &self.counts).finish_non_exhaustive()
    }
}

/// zstd level of the twin's recordings: 1, zstd's fastest. The camera frames are most of the
/// bytes, and the recorder's default level costs a large share of a run's CPU for slightly
/// smaller files (measured in docs/decisions/0005-event-driven-engine.md).
pub const ZSTD_LEVEL: u32 = 1;

impl McapSink {
    /// Creates the recording at `path`; registers every published topic of the catalogue up
    /// front so that the summary lists them all.
    pub fn create(
        path: &Path,
        catalogue: Catalogue,
        keys: &[TopicKey],
        options: RecorderOptions,
    ) -> Result<Self> {
        let mut rec =
            McapRecorder::create(path, options).with_context(|| format!("creating {}", path.display()))?;
        let mut channels = HashMap::new();
        for key in keys {
            let spec = catalogue.get(*key).ok_or_else(|| anyhow!("topic {key:?} is not in the catalogue"))?;
            let meta = spec.mcap_channel_metadata()?;
            let id = rec.add_channel(
                &spec.name,
                spec.ros_type,
                &spec.ros2msg_schema()?,
                meta.get("offered_qos_profiles").map(String::as_str).unwrap_or_default(),
                meta.get("topic_type_hash").map(String::as_str).unwrap_or_default(),
            )?;
            channels.insert(*key, id);
        }
        Ok(McapSink {
            rec: Some(rec),
            catalogue,
            channels,
            counts: BTreeMap::new(),
            last_t: HashMap::new(),
            taps: Vec::new(),
            epoch: MissionEpoch::UNIX,
            clock_jumps: Vec::new(),
        })
    }

    /// Sets the mission epoch (before the first message): from then on every log and publish
    /// time and every stamp is the epoch plus simulated time (`crate::mission`).
    pub fn set_epoch(&mut self, epoch: MissionEpoch) {
        self.epoch = epoch;
    }

    /// The mission epoch of the recording's times.
    pub fn epoch(&self) -> MissionEpoch {
        self.epoch
    }

    /// Sets the instrument's clock jumps: `(start_s, end_s, offset_s)`; an output produced in
    /// `start_s ≤ t < end_s` is stamped `offset_s` off (its log time is not).
    pub fn set_clock_jumps(&mut self, jumps: &[(f64, f64, f64)]) {
        self.clock_jumps = jumps.iter().map(|&(a, b, off)| (a, b, (off * 1e9).round() as i64)).collect();
    }

    /// The epoch the instrument's outputs of time `t_s` are stamped from: the mission epoch,
    /// shifted by the clock jumps in force then.
    pub fn stamp_epoch(&self, t_s: f64) -> MissionEpoch {
        let inside = |a: f64, b: f64| t_s >= a - 1e-9 && t_s < b - 1e-9;
        let off = self.clock_jumps.iter().filter(|j| inside(j.0, j.1)).map(|j| j.2).sum();
        self.epoch.shifted(off)
    }

    /// Adds a receiver of everything written from now on.
    pub fn add_tap(&mut self, tap: Box<dyn MessageTap>) {
        self.taps.push(tap);
    }

    /// Writes the `spacegrains` metadata record.
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<()> {
        self.taps.retain_mut(|tap| keep_tap(tap.metadata(name, &values)));
        self.rec
            .as_mut()
            .ok_or_else(|| anyhow!("recording already finished"))?
            .write_metadata(name, values)?;
        Ok(())
    }

    /// Writes a protocol event.
    pub fn protocol_event(&mut self, ev: &ProtocolEventOut) -> Result<()> {
        let bytes = encode_protocol_event(self.epoch, ev)?;
        self.write(TopicKey::ProtocolEvents, ev.t_s, &bytes)
    }

    /// Writes one already-encoded message of `key` at simulated time `t_s`, logged at the
    /// epoch plus `t_s` (a topic without a channel in this recording is skipped).
    pub fn write_key(&mut self, key: TopicKey, t_s: f64, bytes: &[u8]) -> Result<()> {
        self.write(key, t_s, bytes)
    }

    fn write(&mut self, key: TopicKey, t_s: f64, bytes: &[u8]) -> Result<()> {
        let Some(&id) = self.channels.get(&key) else {
            return Ok(()); // topic not recorded (disabled stream)
        };
        let t_ns = u64::try_from(self.epoch.stamp_ns(t_s)).unwrap_or(0);
        let last = self.last_t.entry(key).or_insert(0);
        let t_ns = t_ns.max(*last);
        *last = t_ns;
        let rec = self.rec.as_mut().ok_or_else(|| anyhow!("recording already finished"))?;
        rec.write(id, t_ns, t_ns, bytes)?;
        if let Some(spec) = self.catalogue.get(key) {
            *self.counts.entry(spec.name.clone()).or_insert(0) += 1;
            let name = &spec.name;
            self.taps.retain_mut(|tap| keep_tap(tap.message(name, t_ns, bytes)));
        }
        Ok(())
    }

    /// Finishes the file (summary, index).
    pub fn finish(&mut self) -> Result<RecordingSummary> {
        let rec = self.rec.take().ok_or_else(|| anyhow!("recording already finished"))?;
        let summary = rec.finish()?;
        for mut tap in self.taps.drain(..) {
            keep_tap(tap.finish());
        }
        Ok(summary)
    }
}

impl OutputSink for McapSink {
    fn output(&mut self, out: Output) -> Result<()> {
        for (key, t_s, bytes) in encode(&out, self.stamp_epoch(out.t_s()))? {
            self.write(key, t_s, &bytes)?;
        }
        Ok(())
    }
}

/// A JSON report written beside the recording.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// Protocol name.
    pub protocol: String,
    /// Seed.
    pub seed: u64,
    /// Fidelity.
    pub fidelity: String,
    /// Engine.
    pub engine: String,
    /// Simulated duration (s).
    pub simulated_s: f64,
    /// Wall-clock duration (s).
    pub wall_s: f64,
    /// Real-time factor.
    pub real_time_factor: f64,
    /// Grains.
    pub grains: usize,
    /// Engine steps.
    pub steps: u64,
    /// Regime at the end.
    pub final_regime: String,
    /// Check outcomes.
    pub checks: Vec<serde_json::Value>,
    /// Whether every check passed.
    pub passed: bool,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Recording path.
    pub recording: String,
    /// Error that stopped the run, if any.
    pub error: Option<String>,
    /// The first of the protocol's own commands that the twin refused (the run stopped
    /// there and failed), with the reason.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refused_command: Option<String>,
    /// Pace (`max` or `realtime`) and figures against the wall clock, when on a bus or paced.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pacing: Option<serde_json::Value>,
    /// Mission epoch (RFC 3339 UTC of simulated t = 0), when the run has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission_epoch: Option<String>,
    /// Counters per transport (`dds`, `zenoh`): offered, sent, dropped, received, discarded.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub transports: BTreeMap<String, serde_json::Value>,
}
