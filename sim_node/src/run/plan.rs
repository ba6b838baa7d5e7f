//! A run's plan: the checked protocol and the command line's choices, resolved once, with no
//! IO. `sim_node check` builds the same plan and its engine, so it refuses what `run` would.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use granular::{
    build_engine_reporting, AccelerationField, Engine, EngineKind, Fidelity, SimConfig, StartStage,
};
use msgs::catalogue::{Catalogue, Direction, TopicKey};

use super::faults::FaultedGravity;
use crate::bus::Pace;
use crate::instrument::camera::CameraConfig;
use crate::instrument::gravity::GravityProfile;
use crate::instrument::InstrumentConfig;
use crate::mission::MissionEpoch;
use crate::protocol::{Protocol, Schedule};

/// What the command line may change of a protocol's run (`None`: the protocol's own, or the
/// default).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Seed of the grain placement and the sensor noise.
    pub seed: Option<u64>,
    /// Time step: paper or fast.
    pub fidelity: Option<Fidelity>,
    /// Engine; default: the protocol's, else event under realtime pace and dem otherwise.
    pub engine: Option<EngineKind>,
    /// Pace; default realtime on a bus, max without.
    pub pace: Option<Pace>,
    /// Whether the run publishes on a bus (DDS or Zenoh).
    pub on_bus: bool,
    /// Stop at this simulated time instead of the protocol's end (s).
    pub until_s: Option<f64>,
    /// Mission epoch (`--epoch`); overrides the protocol's `epoch`.
    pub epoch: Option<MissionEpoch>,
}

/// A protocol's run, resolved: everything needed to build the engine, the instrument and the
/// recording.
pub struct RunPlan {
    /// The checked protocol.
    pub protocol: Protocol,
    /// The protocol's timeline expanded for this run's seed: drive commands and protocol
    /// events at their times ([`Protocol::schedule_for_seed`]); what `run` follows and
    /// `check` prints.
    pub schedule: Schedule,
    /// The engine configuration (nominal drive, chosen fidelity and seed).
    pub config: SimConfig,
    /// The engine that runs it.
    pub engine: EngineKind,
    /// The pace.
    pub pace: Pace,
    /// Whether the run publishes on a bus.
    pub on_bus: bool,
    /// Simulated time the run lasts (s).
    pub duration_s: f64,
    /// The gravity profile (`[gravity]`).
    pub gravity: GravityProfile,
    /// The instrument's configuration from `[recording]` and the protocol's motor envelope.
    pub instrument: InstrumentConfig,
    /// Mission time: the UTC instant of simulated t = 0, as nanoseconds since the Unix epoch
    /// ([`MissionEpoch::unix_ns`]). Every stamp, `/clock`, and every MCAP log and publish
    /// time of the run is this epoch plus simulated time; mission time of simulated `t_s` is
    /// [`MissionEpoch::stamp_ns`]. From `--epoch` ([`RunOptions::epoch`]), else the
    /// protocol's `epoch`, else [`MissionEpoch::UNIX`] (stamps are simulated time, as before
    /// mission time existed). Consumers that translate simulated time to on-board time (the
    /// PUS gateway) read it here.
    pub mission_epoch: MissionEpoch,
    /// Whether the epoch came from the command line (for the errors' wording).
    epoch_given_on_command_line: bool,
}

impl std::fmt::Debug for RunPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunPlan")
            .field("protocol", &self.protocol.name())
            .field("engine", &self.engine)
            .field("pace", &self.pace)
            .field("duration_s", &self.duration_s)
            .field("mission_epoch", &self.mission_epoch.to_string())
            .finish_non_exhaustive()
    }
}

impl RunPlan {
    /// Resolves `protocol` with `options`: the engine configuration (which can refuse, e.g.
    /// a recording rate the fidelity cannot sample), the gravity profile (checked by building
    /// it), and the instrument.
    pub fn new(protocol: Protocol, options: &RunOptions) -> Result<Self> {
        let pace = options.pace.unwrap_or(if options.on_bus { Pace::Realtime } else { Pace::Max });
        let engine = options.engine.or(protocol.engine().kind).unwrap_or(match pace {
            Pace::Realtime => EngineKind::Event,
            Pace::Max => EngineKind::Dem,
        });
        let config = protocol.sim_config(options.fidelity, options.seed)?;
        let schedule = protocol.schedule_for_seed(config.seed)?;
        let gravity = protocol.gravity_settings().clone();
        gravity.build(config.seed).context("[gravity]")?;
        let duration_s = options.until_s.map_or(protocol.duration_s(), |t| t.min(protocol.duration_s()));
        let instrument = instrument_config(&protocol);
        let mission_epoch = options.epoch.or(protocol.epoch()).unwrap_or(MissionEpoch::UNIX);
        Ok(RunPlan {
            protocol,
            schedule,
            config,
            engine,
            pace,
            on_bus: options.on_bus,
            duration_s,
            gravity,
            instrument,
            mission_epoch,
            epoch_given_on_command_line: options.epoch.is_some(),
        })
    }

    /// Why the run's times cannot all be stamped, if they cannot: `builtin_interfaces/Time`
    /// counts int32 seconds, so mission time must end by 2038-01-19T03:14:07Z (a stamp past it
    /// would saturate, and the recording would lie about time). `check` and `run` ask it after
    /// the budget ([`super::Estimate::refusal`]), which refuses absurd lengths first.
    pub fn stamp_refusal(&self) -> Option<anyhow::Error> {
        if self.mission_epoch.covers(self.duration_s) {
            return None;
        }
        let why = format!(
            "the run ends after 2038-01-19T03:14:07Z, the last time a ROS 2 stamp can carry \
             (builtin_interfaces/Time counts int32 seconds): epoch {} + {} s",
            self.mission_epoch, self.duration_s
        );
        Some(match (self.epoch_given_on_command_line, self.protocol.epoch()) {
            (false, Some(_)) => self.protocol.refusal("epoch", why).into(),
            (true, _) => anyhow::anyhow!("--epoch: {why}"),
            (false, None) => anyhow::anyhow!("{why}"),
        })
    }

    /// `paper` or `fast`, from the time step of the configuration.
    pub fn fidelity_name(&self) -> &'static str {
        if self.config.integration.steps_per_contact >= 100.0 {
            "paper"
        } else {
            "fast"
        }
    }

    /// Builds the engine: places the grains (which can still refuse). Call it in the thread
    /// pool the run uses.
    pub fn build_engine(&self) -> Result<Box<dyn Engine>> {
        self.build_engine_reporting(&mut |_| {})
    }

    /// [`RunPlan::build_engine`], telling `progress` how far the start is (the placement, then
    /// the engine's build): the same engine.
    pub fn build_engine_reporting(&self, progress: &mut dyn FnMut(StartStage)) -> Result<Box<dyn Engine>> {
        build_engine_reporting(self.engine, self.config.clone(), progress).context("placing the grains")
    }

    /// The gravity field twice: one for the engine, one for the gravity topic; with the
    /// protocol's gravity faults (g spikes, jitter bursts) added, so that the grains feel what
    /// the topic reports.
    pub fn gravity_fields(&self) -> Result<[Box<dyn AccelerationField>; 2]> {
        let seed = self.config.seed;
        let field = || -> Result<Box<dyn AccelerationField>> {
            let profile: Box<dyn AccelerationField> =
                Box::new(self.gravity.build(seed).context("[gravity]")?);
            FaultedGravity::wrap(profile, &self.schedule.faults, seed)
        };
        Ok([field()?, field()?])
    }

    /// The topics that have a source in this run (walls with a sensor, cameras if on, …), and
    /// on a bus the commands received.
    pub fn topic_keys(&self, catalogue: &Catalogue) -> Vec<TopicKey> {
        let walls = &self.instrument.force.walls;
        let cameras_on = self.instrument.cameras.is_some();
        let grains_on = self.instrument.rates.grains_hz > 0.0;
        catalogue
            .by_direction(Direction::Published)
            .map(|s| s.key)
            .filter(|k| match k {
                TopicKey::WallForce(w) | TopicKey::WallForceSamples(w) | TopicKey::WallImpacts(w) => {
                    walls.iter().any(|n| n == w.as_str())
                }
                TopicKey::CameraImage(_) | TopicKey::CameraInfo(_) => cameras_on,
                TopicKey::CellGrains => grains_on,
                _ => true,
            })
            .chain(self.on_bus.then_some(TopicKey::DriveCommand))
            .collect()
    }

    /// The recording's `spacegrains` metadata: protocol, seed, engine, fidelity, software
    /// version, the cell's fixed dimensions (for 3-D views), the pace and, when one is set,
    /// the mission epoch (`mission_epoch`, RFC 3339 UTC, and `mission_epoch_unix_ns`).
    pub fn metadata(&self, protocol_file: &str) -> BTreeMap<String, String> {
        let cell = &self.config.cell;
        let mut meta = BTreeMap::new();
        let mut put = |k: &str, v: String| meta.insert(k.to_string(), v);
        put("protocol", self.protocol.name().to_string());
        put("protocol_file", protocol_file.to_string());
        put("seed", self.config.seed.to_string());
        put("engine", self.engine.name().into());
        put("fidelity", self.fidelity_name().into());
        put("software_version", env!("CARGO_PKG_VERSION").into());
        put("cell_width_x_m", cell.width_x_m.to_string());
        put("cell_width_y_m", cell.width_y_m.to_string());
        put("cell_vessel_height_m", cell.vessel_height_m.to_string());
        put("cell_piston_gap_m", cell.piston_gap_m.to_string());
        put("cell_motion", format!("{:?}", cell.motion));
        put("pace", self.pace.name().into());
        // Only with an epoch, so that a run without one writes the metadata it always did: a
        // recording without the key is stamped from the Unix epoch.
        if !self.mission_epoch.is_unix() {
            put("mission_epoch", self.mission_epoch.to_string());
            put("mission_epoch_unix_ns", self.mission_epoch.unix_ns().to_string());
        }
        meta
    }
}

/// The instrument as the protocol's `[recording]` asks: a stream that is off has rate 0.
fn instrument_config(protocol: &Protocol) -> InstrumentConfig {
    let rec = protocol.recording();
    let on = |enabled: bool, rate: f64| if enabled { rate } else { 0.0 };
    let mut icfg = InstrumentConfig { envelope: *protocol.motor_envelope(), ..InstrumentConfig::default() };
    if rec.cameras {
        icfg.cameras = Some(CameraConfig {
            width_px: rec.camera_width_px,
            height_px: rec.camera_height_px,
            frame_rate_hz: rec.camera_fps,
            ..CameraConfig::default()
        });
    }
    icfg.accelerometer.sample_rate_hz = on(rec.accelerometers, rec.accelerometer_rate_hz);
    icfg.force.sample_rate_hz = on(rec.force_sensors, rec.force_sensor_rate_hz);
    icfg.force.walls = rec.force_sensor_walls.iter().map(|w| w.name()).collect();
    icfg.rates.science_hz = on(rec.science, rec.science_rate_hz);
    icfg.rates.drive_state_hz = on(rec.drive_state, rec.drive_state_rate_hz);
    icfg.rates.grains_hz = on(rec.grains, rec.grains_rate_hz);
    icfg.rates.clock_hz = rec.clock_rate_hz;
    icfg.rates.piston_state_hz = rec.piston_state_rate_hz;
    icfg.rates.gravity_hz = rec.gravity_rate_hz;
    icfg
}
