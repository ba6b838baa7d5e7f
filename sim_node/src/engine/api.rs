//! The engine interface the instrument drives: the soft-sphere DEM engine
//! ([`super::SoftSphereEngine`]) and the event-driven hard-sphere engine
//! ([`crate::event::EventEngine`]) both implement [`Engine`], so the instrument, its sensors
//! and the recording do not know which one runs.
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
use super::pipeline::{AccelerationField, ImpactEvent, SoftSphereEngine, WallContact};
use super::walls::{WallFrame, Walls};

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
    fn take_wall_impulses_ns(&mut self, out: &mut Vec<Vector3<f64>>);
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

impl Engine for SoftSphereEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Dem
    }
    fn config(&self) -> &SimConfig {
        SoftSphereEngine::config(self)
    }
    fn dt_s(&self) -> f64 {
        SoftSphereEngine::dt_s(self)
    }
    fn step_index(&self) -> u64 {
        SoftSphereEngine::step_index(self)
    }
    fn time_s(&self) -> f64 {
        SoftSphereEngine::time_s(self)
    }
    fn run_steps(&mut self, n: u64) -> Result<(), EngineError> {
        SoftSphereEngine::run_steps(self, n)
    }
    fn grains(&self) -> &Grains {
        SoftSphereEngine::grains(self)
    }
    fn walls(&self) -> &Walls {
        SoftSphereEngine::walls(self)
    }
    fn walls_mut(&mut self) -> &mut Walls {
        SoftSphereEngine::walls_mut(self)
    }
    fn wall_frame(&self) -> WallFrame {
        SoftSphereEngine::wall_frame(self)
    }
    fn set_gravity(&mut self, field: Box<dyn AccelerationField>) {
        SoftSphereEngine::set_gravity(self, field)
    }
    fn take_wall_impulses_ns(&mut self, out: &mut Vec<Vector3<f64>>) {
        SoftSphereEngine::take_wall_impulses_ns(self, out)
    }
    fn drain_impacts(&mut self) -> Vec<ImpactEvent> {
        SoftSphereEngine::drain_impacts(self)
    }
    fn impacts_dropped(&self) -> u64 {
        SoftSphereEngine::impacts_dropped(self)
    }
    fn wall_contacts(&self) -> &[WallContact] {
        SoftSphereEngine::wall_contacts(self)
    }
    fn kinetic_energy_j(&self) -> f64 {
        SoftSphereEngine::kinetic_energy_j(self)
    }
}

impl From<SoftSphereEngine> for Box<dyn Engine> {
    fn from(e: SoftSphereEngine) -> Self {
        Box::new(e)
    }
}

/// Builds the engine of `kind` for a configuration (random seeded placement).
pub fn build_engine(kind: EngineKind, config: SimConfig) -> Result<Box<dyn Engine>, EngineError> {
    Ok(match kind {
        EngineKind::Dem => Box::new(SoftSphereEngine::new(config)?),
        EngineKind::Event => Box::new(crate::event::EventEngine::new(config)?),
    })
}
