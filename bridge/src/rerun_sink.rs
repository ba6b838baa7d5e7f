//! Rerun sink (feature `rerun`): shows the twin's messages in a Rerun viewer, live or from a
//! saved `.rrd` file.
//!
//! The logger consumes exactly what the MCAP recording gets — (topic, time, CDR bytes) plus
//! the `spacegrains` metadata record — so a live run (`sim_node run --rerun-…`) and a replay
//! (`bridge replay … --rerun-…`) go through the same code and show the same views. Entity
//! paths are listed in [`ENTITY_PATHS`] and in docs/ICD.md ("Rerun entity paths"); the
//! timeline is `sim_time` (simulated seconds, from the message log times).
//!
//! Decimation ([`RerunOptions`]) thins only what goes to the viewer, never the recording.

use granular::diagnostics::kinetics::{peak_drive_speed_mps, speed_class};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use msgs::catalogue::{Camera, Catalogue, Piston, TopicKey, Wall};
use msgs::{decode_cdr, geometry_msgs as g, sensor_msgs as s, spacegrains_msgs as sg, RosMessage};
use rerun::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs,
    TextLogView, TimeSeriesView, Vertical,
};
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::replay::{ReplayError, ReplayMessage, ReplaySink};

/// Name of the timeline (simulated time, seconds).
pub const TIMELINE: &str = "sim_time";

/// Application id of the twin's Rerun recordings.
pub const APPLICATION_ID: &str = "spacegrains_twin";

/// Entity paths the logger writes, with the archetype of each (docs/ICD.md).
pub const ENTITY_PATHS: &[(&str, &str)] = &[
    ("/cell/grains", "Points3D: every grain, radius, colour by |v_z| class"),
    ("/cell/walls", "Boxes3D: the vessel (static; moves with the drive in whole-box mode)"),
    ("/cell/pistons/bottom", "Boxes3D: the bottom piston"),
    ("/cell/pistons/top", "Boxes3D: the top piston"),
    ("/camera/a", "Image: camera a (mono8)"),
    ("/camera/b", "Image: camera b (mono8)"),
    ("/sensors/piston/bottom/accel", "Scalars: shaft acceleration (m/s²)"),
    ("/sensors/piston/top/accel", "Scalars: shaft acceleration (m/s²)"),
    ("/sensors/piston/bottom/position", "Scalars: piston face z (m)"),
    ("/sensors/piston/top/position", "Scalars: piston face z (m)"),
    ("/sensors/piston/bottom/grain_force", "Scalars: grains' force on the piston (N)"),
    ("/sensors/piston/top/grain_force", "Scalars: grains' force on the piston (N)"),
    ("/sensors/piston/bottom/injected_power", "Scalars: power injected (W)"),
    ("/sensors/piston/top/injected_power", "Scalars: power injected (W)"),
    ("/sensors/wall/<wall>/force", "Scalars: |F| on a wall with a sensor (N)"),
    ("/sensors/gravity", "Scalars: |g| residual acceleration (m/s²)"),
    ("/drive/bottom/amplitude", "Scalars: amplitude (m)"),
    ("/drive/top/amplitude", "Scalars: amplitude (m)"),
    ("/drive/frequency", "Scalars: frequency (Hz)"),
    ("/science/ks", "Scalars: KS statistic T_z"),
    ("/science/ks_threshold", "Scalars: KS threshold K_α"),
    ("/science/temperature", "Scalars: granular temperature (J)"),
    ("/science/cluster_z", "Scalars: cluster position (m)"),
    ("/science/packing_fraction", "Scalars: packing fraction"),
    ("/science/regime", "Scalars: regime code (ScienceTelemetry REGIME_*)"),
    ("/log/commands", "TextLog: drive commands and acknowledgements"),
    ("/log/protocol", "TextLog: protocol events"),
    ("/log/diagnostics", "TextLog: diagnostics"),
];

/// Error of the Rerun sink (the SDK's errors as text).
#[derive(Debug, thiserror::Error)]
pub enum RerunError {
    /// The recording stream could not be created (bad address, file not writable).
    #[error("rerun: cannot open {target}: {message}")]
    Open {
        /// The address or file.
        target: String,
        /// The SDK's message.
        message: String,
    },
    /// Logging failed.
    #[error("rerun: logging {entity}: {message}")]
    Log {
        /// Entity path.
        entity: String,
        /// The SDK's message.
        message: String,
    },
    /// A decimation option is out of range.
    #[error("rerun: invalid {what} {value}: {reason}")]
    Invalid {
        /// Which option.
        what: &'static str,
        /// The value.
        value: String,
        /// What is accepted.
        reason: &'static str,
    },
}

/// Where the logger sends its data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RerunTarget {
    /// A running viewer (`rerun`), e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// An `.rrd` file.
    Save(PathBuf),
}

/// Default viewer address (`rerun`'s default gRPC port on this machine).
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

impl RerunTarget {
    /// `--rerun-connect [ADDR]`: a full `rerun+http://…/proxy` URL, or `HOST:PORT`.
    pub fn connect(addr: Option<&str>) -> Self {
        match addr {
            None | Some("") => Self::Connect(DEFAULT_CONNECT_URL.to_string()),
            Some(a) if a.contains("://") => Self::Connect(a.to_string()),
            Some(a) => Self::Connect(format!("rerun+http://{a}/proxy")),
        }
    }
}

/// What the viewer gets (the MCAP recording is never thinned).
#[derive(Debug, Clone, PartialEq)]
pub struct RerunOptions {
    /// Log every k-th `cell/grains` frame (1: all).
    pub grains_every: u32,
    /// Largest camera image rate per camera (Hz); 0 logs every frame.
    pub image_rate_hz: f64,
    /// Largest rate of each time series and piston box (Hz); 0 logs every message.
    pub scalar_rate_hz: f64,
    /// Visual thickness of the piston boxes (m).
    pub piston_thickness_m: f64,
}

impl Default for RerunOptions {
    fn default() -> Self {
        Self { grains_every: 1, image_rate_hz: 0.0, scalar_rate_hz: 0.0, piston_thickness_m: 0.003 }
    }
}

impl RerunOptions {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`RerunError::Invalid`] naming the option.
    pub fn validate(&self) -> Result<(), RerunError> {
        if self.grains_every == 0 {
            return Err(RerunError::Invalid {
                what: "grains decimation",
                value: "0".into(),
                reason: "log every k-th grains frame, k >= 1",
            });
        }
        for (what, v) in [("image rate (Hz)", self.image_rate_hz), ("scalar rate (Hz)", self.scalar_rate_hz)]
        {
            if !v.is_finite() || v < 0.0 {
                return Err(RerunError::Invalid {
                    what,
                    value: v.to_string(),
                    reason: "a rate >= 0 (0: no limit)",
                });
            }
        }
        if !(self.piston_thickness_m.is_finite() && self.piston_thickness_m > 0.0) {
            return Err(RerunError::Invalid {
                what: "piston thickness (m)",
                value: self.piston_thickness_m.to_string(),
                reason: "a length > 0",
            });
        }
        Ok(())
    }
}

/// Cell dimensions from the `spacegrains` metadata record.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CellDims {
    width_x_m: f64,
    width_y_m: f64,
    vessel_height_m: f64,
    piston_gap_m: f64,
    whole_box: bool,
}

/// Colours of the thesis's speed classes ([`granular::diagnostics::kinetics::speed_class`]):
/// blue |v_z| < Aω, green Aω ≤ |v_z| < 2Aω, orange 2Aω ≤ |v_z|.
pub const SPEED_CLASS_RGB: [[u8; 3]; 3] = [[31, 119, 180], [44, 160, 44], [255, 127, 14]];

/// Logs the twin's messages to Rerun. See the module documentation.
pub struct RerunLogger {
    rec: RecordingStream,
    options: RerunOptions,
    keys: HashMap<String, TopicKey>,
    cell: Option<CellDims>,
    /// Peak piston speed A·ω from the latest drive state.
    a_omega_mps: f64,
    grains_frames: u64,
    last_logged_ns: HashMap<&'static str, i64>,
    /// Messages logged, per topic.
    pub logged: BTreeMap<String, u64>,
    /// Messages not shown (no view for the topic, or thinned by decimation), per topic.
    pub not_shown: BTreeMap<String, u64>,
}

impl std::fmt::Debug for RerunLogger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RerunLogger").field("options", &self.options).field("logged", &self.logged).finish()
    }
}

fn log_err(entity: &str, e: impl std::fmt::Display) -> RerunError {
    RerunError::Log { entity: entity.to_string(), message: e.to_string() }
}

impl RerunLogger {
    /// Opens the stream to `target` for the topics of `catalogue`, sends the blueprint and the
    /// cell's coordinate frame.
    ///
    /// # Errors
    /// [`RerunError::Open`], or an option out of range.
    pub fn new(
        target: &RerunTarget,
        catalogue: &Catalogue,
        options: RerunOptions,
    ) -> Result<Self, RerunError> {
        options.validate()?;
        let builder = RecordingStreamBuilder::new(APPLICATION_ID);
        let rec = match target {
            RerunTarget::Connect(url) => builder
                .connect_grpc_opts(url.clone())
                .map_err(|e| RerunError::Open { target: url.clone(), message: e.to_string() })?,
            RerunTarget::Save(path) => builder.save(path.clone()).map_err(|e| RerunError::Open {
                target: path.display().to_string(),
                message: e.to_string(),
            })?,
        };
        let keys = catalogue.entries().iter().map(|e| (e.name.clone(), e.key)).collect();
        let logger = Self {
            rec,
            options,
            keys,
            cell: None,
            a_omega_mps: 0.0,
            grains_frames: 0,
            last_logged_ns: HashMap::new(),
            logged: BTreeMap::new(),
            not_shown: BTreeMap::new(),
        };
        blueprint()
            .send(&logger.rec, BlueprintActivation { make_active: true, make_default: true })
            .map_err(|e| log_err("blueprint", e))?;
        logger
            .rec
            .log_static("/cell", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|e| log_err("/cell", e))?;
        Ok(logger)
    }

    /// Takes the `spacegrains` metadata record (cell dimensions: `cell_width_x_m`,
    /// `cell_width_y_m`, `cell_vessel_height_m`, `cell_piston_gap_m`, `cell_motion`); other
    /// records are ignored. Logs the vessel box.
    ///
    /// # Errors
    /// [`RerunError::Log`].
    pub fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<(), RerunError> {
        if name != crate::record::TWIN_METADATA_NAME {
            return Ok(());
        }
        let get =
            |k: &str| values.get(k).and_then(|v| v.parse::<f64>().ok()).filter(|v| v.is_finite() && *v > 0.0);
        let (Some(width_x_m), Some(width_y_m), Some(vessel_height_m), Some(piston_gap_m)) = (
            get("cell_width_x_m"),
            get("cell_width_y_m"),
            get("cell_vessel_height_m"),
            get("cell_piston_gap_m"),
        ) else {
            return Ok(());
        };
        let whole_box = values.get("cell_motion").is_some_and(|m| m == "WholeBox");
        let cell = CellDims { width_x_m, width_y_m, vessel_height_m, piston_gap_m, whole_box };
        self.cell = Some(cell);
        if !whole_box {
            let walls = walls_box(&cell, 0.0);
            self.rec.log_static("/cell/walls", &walls).map_err(|e| log_err("/cell/walls", e))?;
        }
        Ok(())
    }

    /// Logs one message of `topic` at log time `t_ns` (simulated time). Topics without a view
    /// (and every topic outside the catalogue) are counted in [`RerunLogger::not_shown`].
    ///
    /// # Errors
    /// [`RerunError::Log`]. A payload that does not decode as its catalogue type is not an
    /// error: it is counted as not shown.
    pub fn message(&mut self, topic: &str, t_ns: i64, cdr: &[u8]) -> Result<(), RerunError> {
        let shown = match self.keys.get(topic).copied() {
            Some(key) => {
                self.rec.set_duration_secs(TIMELINE, t_ns as f64 * 1e-9);
                self.log_key(key, t_ns, cdr)?
            }
            None => false,
        };
        let counts = if shown { &mut self.logged } else { &mut self.not_shown };
        *counts.entry(topic.to_string()).or_insert(0) += 1;
        Ok(())
    }

    /// Hands everything logged so far to the viewer or file.
    ///
    /// # Errors
    /// [`RerunError::Log`] if the sink could not be flushed.
    pub fn flush(&self) -> Result<(), RerunError> {
        self.rec.flush_blocking().map_err(|e| log_err("flush", e))
    }

    /// Whether `entity` is due at `t_ns` under the rate limit `rate_hz` (0: always).
    fn due(&mut self, entity: &'static str, t_ns: i64, rate_hz: f64) -> bool {
        if rate_hz <= 0.0 {
            return true;
        }
        let period_ns = (1e9 / rate_hz) as i64;
        match self.last_logged_ns.get(entity) {
            Some(&last) if t_ns < last + period_ns && t_ns >= last => false,
            _ => {
                self.last_logged_ns.insert(entity, t_ns);
                true
            }
        }
    }

    fn scalar(&mut self, entity: &'static str, t_ns: i64, value: f64) -> Result<bool, RerunError> {
        if !self.due(entity, t_ns, self.options.scalar_rate_hz) {
            return Ok(false);
        }
        self.rec.log(entity, &rerun::Scalars::single(value)).map_err(|e| log_err(entity, e))?;
        Ok(true)
    }

    fn text(&mut self, entity: &'static str, text: String, level: &str) -> Result<bool, RerunError> {
        let entry = rerun::TextLog::new(text).with_level(rerun::TextLogLevel::from(level));
        self.rec.log(entity, &entry).map_err(|e| log_err(entity, e))?;
        Ok(true)
    }

    /// Logs one message of catalogue topic `key`: decodes it as its type and hands it to the
    /// logger of that type. Returns whether anything was shown.
    fn log_key(&mut self, key: TopicKey, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        match key {
            TopicKey::CellGrains => self.log_grains(cdr),
            TopicKey::CameraImage(cam) => self.log_camera_image(cam, t_ns, cdr),
            TopicKey::PistonAccel(p) => self.log_piston_accel(p, t_ns, cdr),
            TopicKey::PistonState(p) => self.log_piston_state(p, t_ns, cdr),
            TopicKey::WallForce(w) => self.log_wall_force(w, t_ns, cdr),
            TopicKey::Gravity => self.log_gravity(t_ns, cdr),
            TopicKey::DriveState => self.log_drive_state(t_ns, cdr),
            TopicKey::Science => self.log_science(t_ns, cdr),
            TopicKey::DriveCommand => self.log_drive_command(cdr),
            TopicKey::DriveAck => self.log_drive_ack(cdr),
            TopicKey::ProtocolEvents => self.log_protocol_event(cdr),
            TopicKey::Diagnostics => self.log_diagnostics(cdr),
            // No view: the clock is the timeline itself; full-rate sample batches, impacts and
            // camera calibration stay in the recording, as do the PUS gateway's raw packets.
            TopicKey::Clock
            | TopicKey::PistonAccelSamples(_)
            | TopicKey::WallForceSamples(_)
            | TopicKey::WallImpacts(_)
            | TopicKey::CameraInfo(_)
            | TopicKey::DriveSet
            | TopicKey::PusPackets => Ok(false),
        }
    }

    /// `cell/grains` (PointCloud2): every k-th frame as points, coloured by |v_z| class.
    fn log_grains(&mut self, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(cloud) = decode::<s::PointCloud2>(cdr) else { return Ok(false) };
        self.grains_frames += 1;
        if !(self.grains_frames - 1).is_multiple_of(u64::from(self.options.grains_every)) {
            return Ok(false);
        }
        let field = |n: &str| cloud.f32_field(n);
        let (Some(x), Some(y), Some(z), Some(r)) = (field("x"), field("y"), field("z"), field("radius"))
        else {
            return Ok(false);
        };
        let vz = field("vz").unwrap_or_else(|| vec![0.0; x.len()]);
        let a_omega = self.a_omega_mps;
        let colors = vz.iter().map(|v| {
            let [r, g, b] = SPEED_CLASS_RGB[speed_class(f64::from(*v), a_omega)];
            rerun::Color::from_rgb(r, g, b)
        });
        let points = rerun::Points3D::new((0..x.len()).map(|i| [x[i], y[i], z[i]]))
            .with_radii(r)
            .with_colors(colors.collect::<Vec<_>>());
        self.rec.log("/cell/grains", &points).map_err(|e| log_err("/cell/grains", e))?;
        Ok(true)
    }

    /// A camera's image (Image, mono8 only), at most at the image rate.
    fn log_camera_image(&mut self, cam: Camera, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let entity = match cam {
            Camera::A => "/camera/a",
            Camera::B => "/camera/b",
        };
        let Some(img) = decode::<s::Image>(cdr) else { return Ok(false) };
        if img.encoding != "mono8" || !self.due(entity, t_ns, self.options.image_rate_hz) {
            return Ok(false);
        }
        let Some(pixels) = mono8_pixels(&img) else { return Ok(false) };
        let image = rerun::Image::from_l8(pixels, [img.width, img.height]);
        self.rec.log(entity, &image).map_err(|e| log_err(entity, e))?;
        Ok(true)
    }

    /// A piston's shaft acceleration (Imu): its z component.
    fn log_piston_accel(&mut self, p: Piston, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(imu) = decode::<s::Imu>(cdr) else { return Ok(false) };
        let entity = match p {
            Piston::Bottom => "/sensors/piston/bottom/accel",
            Piston::Top => "/sensors/piston/top/accel",
        };
        self.scalar(entity, t_ns, imu.linear_acceleration.z)
    }

    /// A piston's state (PistonState): position, grain force and injected power as plots, and
    /// the piston box (with the walls in whole-box mode) once the cell is known.
    fn log_piston_state(&mut self, p: Piston, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(st) = decode::<sg::PistonState>(cdr) else { return Ok(false) };
        let (pos, force, power) = match p {
            Piston::Bottom => (
                "/sensors/piston/bottom/position",
                "/sensors/piston/bottom/grain_force",
                "/sensors/piston/bottom/injected_power",
            ),
            Piston::Top => (
                "/sensors/piston/top/position",
                "/sensors/piston/top/grain_force",
                "/sensors/piston/top/injected_power",
            ),
        };
        let mut shown = self.scalar(pos, t_ns, st.position_m)?;
        shown |= self.scalar(force, t_ns, st.grain_force_n)?;
        shown |= self.scalar(power, t_ns, st.injected_power_w)?;
        shown |= self.log_piston_box(p, t_ns, st.position_m)?;
        Ok(shown)
    }

    /// The box of piston `p` with its face at `position_m` (and, for the bottom piston in
    /// whole-box mode, the walls), at most at the scalar rate; nothing before the cell is known.
    fn log_piston_box(&mut self, p: Piston, t_ns: i64, position_m: f64) -> Result<bool, RerunError> {
        let entity = match p {
            Piston::Bottom => "/cell/pistons/bottom",
            Piston::Top => "/cell/pistons/top",
        };
        let Some(cell) = self.cell else { return Ok(false) };
        if !self.due(entity, t_ns, self.options.scalar_rate_hz) {
            return Ok(false);
        }
        let th = self.options.piston_thickness_m;
        let zc = match p {
            Piston::Bottom => position_m - th / 2.0,
            Piston::Top => position_m + th / 2.0,
        };
        let b = rerun::Boxes3D::from_centers_and_half_sizes(
            [[0.0, 0.0, zc as f32]],
            [[(cell.width_x_m / 2.0) as f32, (cell.width_y_m / 2.0) as f32, (th / 2.0) as f32]],
        )
        .with_colors([rerun::Color::from_rgb(160, 160, 170)])
        .with_fill_mode(rerun::FillMode::Solid);
        self.rec.log(entity, &b).map_err(|e| log_err(entity, e))?;
        if cell.whole_box && p == Piston::Bottom {
            let dz = position_m + cell.piston_gap_m / 2.0;
            self.rec.log("/cell/walls", &walls_box(&cell, dz)).map_err(|e| log_err("/cell/walls", e))?;
        }
        Ok(true)
    }

    /// A wall's force sensor (WrenchStamped): |F|.
    fn log_wall_force(&mut self, w: Wall, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(f) = decode::<g::WrenchStamped>(cdr) else { return Ok(false) };
        let v = &f.wrench.force;
        let entity = match w {
            Wall::Bottom => "/sensors/wall/bottom/force",
            Wall::Top => "/sensors/wall/top/force",
            Wall::XMinus => "/sensors/wall/x_minus/force",
            Wall::XPlus => "/sensors/wall/x_plus/force",
            Wall::YMinus => "/sensors/wall/y_minus/force",
            Wall::YPlus => "/sensors/wall/y_plus/force",
        };
        self.scalar(entity, t_ns, (v.x * v.x + v.y * v.y + v.z * v.z).sqrt())
    }

    /// The residual gravity (AccelStamped): |g|.
    fn log_gravity(&mut self, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(a) = decode::<g::AccelStamped>(cdr) else { return Ok(false) };
        let v = &a.accel.linear;
        self.scalar("/sensors/gravity", t_ns, (v.x * v.x + v.y * v.y + v.z * v.z).sqrt())
    }

    /// The drive state (DriveState): amplitudes and frequency as plots; sets the peak piston
    /// speed A·ω that colours the grains.
    fn log_drive_state(&mut self, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(d) = decode::<sg::DriveState>(cdr) else { return Ok(false) };
        let amplitude = d.bottom_amplitude_m.max(d.top_amplitude_m);
        self.a_omega_mps = peak_drive_speed_mps(amplitude, d.frequency_hz);
        let mut shown = self.scalar("/drive/bottom/amplitude", t_ns, d.bottom_amplitude_m)?;
        shown |= self.scalar("/drive/top/amplitude", t_ns, d.top_amplitude_m)?;
        shown |= self.scalar("/drive/frequency", t_ns, d.frequency_hz)?;
        Ok(shown)
    }

    /// The science telemetry (ScienceTelemetry): one plot per quantity.
    fn log_science(&mut self, t_ns: i64, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(s) = decode::<sg::ScienceTelemetry>(cdr) else { return Ok(false) };
        let mut shown = self.scalar("/science/ks", t_ns, s.ks_statistic_z)?;
        shown |= self.scalar("/science/ks_threshold", t_ns, s.ks_threshold)?;
        shown |= self.scalar("/science/temperature", t_ns, s.granular_temperature_j)?;
        shown |= self.scalar("/science/cluster_z", t_ns, s.cluster_z_m)?;
        shown |= self.scalar("/science/packing_fraction", t_ns, s.packing_fraction)?;
        shown |= self.scalar("/science/regime", t_ns, f64::from(s.regime))?;
        Ok(shown)
    }

    /// A drive command (DriveCommand): one line in the command log.
    fn log_drive_command(&mut self, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(c) = decode::<sg::DriveCommand>(cdr) else { return Ok(false) };
        let text = format!(
            "command {}: piston {} A = {} m, f = {} Hz, phase {} rad, ramp {} s",
            c.id, c.piston, c.amplitude_m, c.frequency_hz, c.phase_rad, c.ramp_s
        );
        self.text("/log/commands", text, "INFO")
    }

    /// A command acknowledgement (CommandAck): one line in the command log, a warning if rejected.
    fn log_drive_ack(&mut self, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(a) = decode::<sg::CommandAck>(cdr) else { return Ok(false) };
        let text = if a.accepted {
            format!("ack {}: accepted, effective at {:.6} s", a.id, a.effective_time.as_secs_f64())
        } else {
            format!("ack {}: rejected: {}", a.id, a.reason)
        };
        self.text("/log/commands", text, if a.accepted { "INFO" } else { "WARN" })
    }

    /// A protocol event (ProtocolEvent): one line in the protocol log, a warning if a check failed.
    fn log_protocol_event(&mut self, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(e) = decode::<sg::ProtocolEvent>(cdr) else { return Ok(false) };
        let level = if e.kind == sg::ProtocolEvent::CHECK_FAILED { "WARN" } else { "INFO" };
        self.text("/log/protocol", format!("[{}] {}: {}", e.step_index, e.step_name, e.text), level)
    }

    /// The diagnostics (DiagnosticArray): one line per status in the diagnostics log.
    fn log_diagnostics(&mut self, cdr: &[u8]) -> Result<bool, RerunError> {
        let Some(d) = decode::<msgs::diagnostic_msgs::DiagnosticArray>(cdr) else { return Ok(false) };
        let mut shown = false;
        for s in d.status {
            let values: Vec<String> = s.values.iter().map(|kv| format!("{}={}", kv.key, kv.value)).collect();
            let level = if s.level == 0 { "INFO" } else { "WARN" };
            shown |= self.text(
                "/log/diagnostics",
                format!("{}: {} ({})", s.name, s.message, values.join(", ")),
                level,
            )?;
        }
        Ok(shown)
    }
}

/// The message in `cdr` as a `T`, or `None` if it does not decode as one.
fn decode<T: RosMessage>(cdr: &[u8]) -> Option<T> {
    decode_cdr::<T>(cdr).ok()
}

/// The pixels of a mono8 image, row padding removed; `None` if the rows do not fit the data.
fn mono8_pixels(img: &s::Image) -> Option<Vec<u8>> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    if step < w || img.data.len() < step * h {
        return None;
    }
    Some(if step == w {
        img.data[..w * h].to_vec()
    } else {
        img.data.chunks(step).take(h).flat_map(|row| row[..w].iter().copied()).collect()
    })
}

fn walls_box(cell: &CellDims, dz_m: f64) -> rerun::Boxes3D {
    let h = if cell.whole_box { cell.piston_gap_m } else { cell.vessel_height_m };
    rerun::Boxes3D::from_centers_and_half_sizes(
        [[0.0, 0.0, dz_m as f32]],
        [[(cell.width_x_m / 2.0) as f32, (cell.width_y_m / 2.0) as f32, (h / 2.0) as f32]],
    )
    .with_colors([rerun::Color::from_rgb(200, 200, 200)])
}

/// The rehearsal layout: the cell in 3-D beside the two cameras, plots and logs below.
pub fn blueprint() -> Blueprint {
    let cell: ContainerLike = Spatial3DView::new("Cell").with_origin("/cell").into();
    let cameras: ContainerLike = Horizontal::new([
        Spatial2DView::new("Camera a").with_origin("/camera/a").into(),
        Spatial2DView::new("Camera b").with_origin("/camera/b").into(),
    ])
    .into();
    let plots: ContainerLike = Tabs::new([
        TimeSeriesView::new("Pistons").with_origin("/sensors/piston").into(),
        TimeSeriesView::new("Walls and gravity")
            .with_contents(["/sensors/wall/**", "/sensors/gravity"])
            .into(),
        TimeSeriesView::new("Drive").with_origin("/drive").into(),
        TimeSeriesView::new("Science").with_origin("/science").into(),
    ])
    .into();
    let logs: ContainerLike = Tabs::new([
        TextLogView::new("Commands").with_origin("/log/commands").into(),
        TextLogView::new("Protocol").with_origin("/log/protocol").into(),
        TextLogView::new("Diagnostics").with_origin("/log/diagnostics").into(),
    ])
    .into();
    let top: ContainerLike = Horizontal::new([cell, cameras]).with_column_shares([1.0, 1.0]).into();
    let bottom: ContainerLike = Horizontal::new([plots, logs]).with_column_shares([2.0, 1.0]).into();
    Blueprint::new(Vertical::new([top, bottom]).with_row_shares([3.0, 2.0]))
}

impl ReplaySink for RerunLogger {
    fn name(&self) -> &'static str {
        "rerun"
    }

    fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<(), ReplayError> {
        RerunLogger::metadata(self, name, values)
            .map_err(|e| ReplayError::Sink { sink: "rerun", message: e.to_string() })
    }

    fn message(&mut self, msg: &ReplayMessage<'_>, loop_offset_ns: u64) -> Result<(), ReplayError> {
        let t_ns = msg.log_time_ns.saturating_add(loop_offset_ns) as i64;
        RerunLogger::message(self, &msg.channel.topic, t_ns, msg.data)
            .map_err(|e| ReplayError::Sink { sink: "rerun", message: e.to_string() })
    }

    fn finish(&mut self) -> Result<(), ReplayError> {
        self.flush().map_err(|e| ReplayError::Sink { sink: "rerun", message: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connect_addresses() {
        assert_eq!(RerunTarget::connect(None), RerunTarget::Connect(DEFAULT_CONNECT_URL.into()));
        assert_eq!(
            RerunTarget::connect(Some("127.0.0.1:9999")),
            RerunTarget::Connect("rerun+http://127.0.0.1:9999/proxy".into())
        );
    }

    #[test]
    fn options_are_checked() {
        assert!(RerunOptions::default().validate().is_ok());
        assert!(RerunOptions { grains_every: 0, ..Default::default() }.validate().is_err());
        assert!(RerunOptions { image_rate_hz: -1.0, ..Default::default() }.validate().is_err());
    }
}
