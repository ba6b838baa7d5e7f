//! The soft-sphere DEM engine: the thesis's model (PHYSICS.md §1), in stages.
//!
//! | module | what |
//! |---|---|
//! | [`verlet`] | linked cells + Verlet neighbour lists |
//! | [`pipeline`] | the step, one file per stage: neighbour-list upkeep, forces, integration, gravity cache, per-step wall data for sensors, health checks |
//!
//! The cell, its grains, walls and contact law are the shared [`crate::model`].

pub mod pipeline;
pub mod verlet;

use nalgebra::Vector3;

pub use pipeline::{Counters, SoftSphereEngine};

use crate::model::{
    AccelerationField, Engine, EngineError, EngineKind, Grains, ImpactEvent, SimConfig, WallContact,
    WallFrame, Walls,
};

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
    fn take_wall_impulses_n_s(&mut self, out: &mut Vec<Vector3<f64>>) {
        SoftSphereEngine::take_wall_impulses_n_s(self, out)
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

/// At most how many cells the soft-sphere engine's linked-cell grid has in a box of `spans_m`
/// for grains up to `max_radius_m` (cells at least 2 R_max wide, at most 2²² of them), for
/// [`crate::memory_estimate_bytes`].
pub fn grid_cells_estimate(spans_m: [f64; 3], max_radius_m: f64) -> u64 {
    verlet::grid_cells_estimate(spans_m, max_radius_m)
}
