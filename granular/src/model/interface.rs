//! The engine interface the instrument drives, and the types both engines share: the
//! soft-sphere DEM engine (`crate::dem::SoftSphereEngine`) and the event-driven hard-sphere
//! engine (`crate::event::EventEngine`) both implement [`Engine`], so the instrument, its
//! sensors and the recording do not know which one runs. This module knows neither engine.
//!
//! Time advances in whole *steps* of [`Engine::dt_s`]: the soft-sphere engine's integration
//! step, and for the event engine the same step used as a clock tick (the events themselves
//! fall anywhere in between), so sensor sample times are identical for both.

use std::str::FromStr;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::config::SimConfig;
use super::error::EngineError;
use super::particles::Grains;
use super::walls::{WallFrame, WallId, Walls};

/// Which engine runs a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EngineKind {
    /// Soft-sphere molecular dynamics (PHYSICS.md §1): spring–dashpot contacts, fixed dt.
    #[default]
    Dem,
    /// Event-driven inelastic rough hard spheres (docs/decisions/0005-event-driven-engine.md).
    Event,
}

impl EngineKind {
    /// The name used in protocols, on the command line and in recordings: `dem` or `event`.
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Dem => "dem",
            EngineKind::Event => "event",
        }
    }
}

impl FromStr for EngineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "dem" => Ok(EngineKind::Dem),
            "event" => Ok(EngineKind::Event),
            other => Err(format!("unknown engine '{other}': dem or event")),
        }
    }
}

/// What the instrument needs from an engine.
pub trait Engine: Send {
    /// Which engine this is.
    fn kind(&self) -> EngineKind;
    /// The configuration the engine was built from.
    fn config(&self) -> &SimConfig;
    /// Length of one step (s).
    fn dt_s(&self) -> f64;
    /// Steps taken so far.
    fn step_index(&self) -> u64;
    /// Simulated time (s) = steps × dt.
    fn time_s(&self) -> f64;
    /// Advances `n` steps.
    fn run_steps(&mut self, n: u64) -> Result<(), EngineError>;
    /// The grains at the current time (cell frame).
    fn grains(&self) -> &Grains;
    /// The walls and their drives.
    fn walls(&self) -> &Walls;
    /// Mutable walls, to change a piston's drive (from the current time on).
    fn walls_mut(&mut self) -> &mut Walls;
    /// Wall positions and velocities now.
    fn wall_frame(&self) -> WallFrame;
    /// Sets the external acceleration field g(t).
    fn set_gravity(&mut self, field: Box<dyn AccelerationField>);
    /// Moves into `out` the impulse ∫F dt (N·s) the grains put on each wall since the last
    /// call, indexed by [`super::WallId::index`].
    fn take_wall_impulses_n_s(&mut self, out: &mut Vec<Vector3<f64>>);
    /// The impacts completed (DEM) or resolved (event engine) since the last call.
    fn drain_impacts(&mut self) -> Vec<ImpactEvent>;
    /// Impacts dropped because nobody drained them.
    fn impacts_dropped(&self) -> u64;
    /// Grain–wall contacts open now (always empty for instantaneous hard-sphere impacts).
    fn wall_contacts(&self) -> &[WallContact];
    /// Translational plus rotational kinetic energy (J).
    fn kinetic_energy_j(&self) -> f64;
    /// Events processed so far, for an event-driven engine (`None` for a time-stepped one).
    fn events_processed(&self) -> Option<u64> {
        None
    }
}

/// A time-dependent external acceleration g(t) applied to every grain (gravity profiles,
/// g-jitter). Must be a pure function of time so runs stay deterministic.
pub trait AccelerationField: Send + Sync {
    /// Acceleration (m/s²) in the cell frame at simulated time `t_s`.
    fn acceleration_mps2(&self, t_s: f64) -> Vector3<f64>;
}

impl<F: Fn(f64) -> Vector3<f64> + Send + Sync> AccelerationField for F {
    fn acceleration_mps2(&self, t_s: f64) -> Vector3<f64> {
        self(t_s)
    }
}

/// Zero external acceleration: microgravity as in every production run of the thesis.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoGravity;

impl AccelerationField for NoGravity {
    fn acceleration_mps2(&self, _t_s: f64) -> Vector3<f64> {
        Vector3::zeros()
    }
}

/// One grain–wall contact during the last step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallContact {
    /// The grain.
    pub grain: u32,
    /// The wall.
    pub wall: WallId,
    /// Force the grain puts on the wall (N).
    pub force_on_wall_n: Vector3<f64>,
    /// Contact point on the wall surface (m).
    pub point_m: Vector3<f64>,
    /// Unit normal from the wall into the cell at the contact.
    pub normal: Vector3<f64>,
    /// Overlap (m), negative.
    pub overlap_m: f64,
    /// Normal relative velocity of grain vs wall (m/s), negative while approaching.
    pub normal_velocity_mps: f64,
}

/// A completed grain–wall contact episode (one impact).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactEvent {
    /// The grain.
    pub grain: u32,
    /// The wall.
    pub wall: WallId,
    /// Time of the first step in contact (s).
    pub t_start_s: f64,
    /// Time of the last step in contact (s).
    pub t_end_s: f64,
    /// Normal impact speed at first contact (m/s, ≥ 0 when approaching).
    pub normal_speed_mps: f64,
    /// Normal impulse ∫F·n dt delivered to the wall (N·s).
    pub impulse_normal_n_s: f64,
    /// Impulse vector ∫F dt on the wall (N·s).
    pub impulse_n_s: Vector3<f64>,
    /// Largest normal force during the episode (N).
    pub peak_force_n: f64,
    /// Contact point at first contact (m).
    pub point_m: Vector3<f64>,
}

/// Sampling period of the external acceleration field (s): 10 kHz, far above the 10 Hz
/// bandwidth of the g-jitter models and the 1 kHz gravity topic.
pub const GRAVITY_SAMPLE_S: f64 = 1e-4;

/// Impact events kept between two [`Engine::drain_impacts`] calls; older ones are
/// counted as dropped so memory stays bounded when nobody reads them.
pub const MAX_PENDING_IMPACTS: usize = 1 << 20;
