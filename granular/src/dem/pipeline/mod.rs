//! The soft-sphere engine: one step = neighbour lists, contact forces, integration, and the
//! per-step wall data the sensors need (PHYSICS.md §1.6–1.7).
//!
//! One file per stage of the step (the shape of rapier's `src/pipeline/physics_pipeline/`):
//!
//! | file | stage |
//! |---|---|
//! | `mod.rs` | [`SoftSphereEngine`]: constructor, accessors, energies, the orchestration ([`SoftSphereEngine::run_steps`], [`SoftSphereEngine::step`]), the chunk length of the parallel passes; [`Counters`] |
//! | `neighbors.rs` | neighbour-list upkeep: when to rebuild the Verlet lists and set the near-wall flags again (drift bounds) |
//! | `forces.rs` | contact forces: grain–grain pairs (each once, from the half list) and grain–wall contacts, the deterministic per-grain load summation |
//! | `integrate.rs` | velocity Verlet (fused half kicks and drift, dashpot at the half step), the thesis's scheme, rotation updates |
//! | `gravity.rs` | the gravity cache: g(t) sampled every `GRAVITY_SAMPLE_S` and interpolated |
//! | `walls.rs` | per-step wall data for the sensors: wall contacts, forces, impulses, impact episodes, and their accessors |
//! | `health.rs` | health checks: NaN, escape, runaway |
//! | `tests.rs` | the half-list force pass against a brute-force full-list sum |
//!
//! A Verlet step: integrate (second half kick of the previous step, first half kick, drift;
//! health checks every [`CHECK_EVERY`] steps, orientations every [`ROTATE_EVERY`]) →
//! neighbour upkeep → forces → wall data. Every stage gives the same bits whatever the number
//! of threads (decision 0002).

mod forces;
mod gravity;
mod health;
mod integrate;
mod neighbors;
mod walls;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;

use self::forces::{ForceScratch, Load};
use self::gravity::GravityCache;
use self::walls::ActiveEpisode;
use super::verlet::NeighborList;
use crate::model::config::{Integrator, SimConfig};
use crate::model::contact::{reference_speed_mps, ContactTable};
use crate::model::error::EngineError;
use crate::model::particles::{seeded_start, GrainInit, Grains};
use crate::model::walls::{for_each_wall_contact, WallFrame, Walls};
use crate::model::{AccelerationField, ImpactEvent, NoGravity, WallContact};

/// Per-stage wall-clock timers (rapier's `counters`), in seconds since the engine started.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Counters {
    /// Steps taken.
    pub steps: u64,
    /// Neighbour-list builds.
    pub neighbor_builds: u64,
    /// Time in neighbour search.
    pub neighbor_s: f64,
    /// Time in contact forces (grain–grain and walls).
    pub forces_s: f64,
    /// Time in the integration passes.
    pub integrate_s: f64,
    /// Time collecting wall contacts and impact episodes.
    pub sensors_s: f64,
}

/// The soft-sphere DEM engine of one cell.
pub struct SoftSphereEngine {
    config: SimConfig,
    grains: Grains,
    acc: Vec<Vector3<f64>>,
    alpha: Vec<Vector3<f64>>,
    /// Per parallel chunk of the force pass: its contacts, in grain order.
    scratch: Vec<ForceScratch>,
    /// This step's contact loads, sorted by (grain, summation key).
    loads: Vec<Load>,
    /// Grains whose `acc`/`alpha` hold a contact load (ascending).
    loaded: Vec<u32>,
    walls: Walls,
    table: ContactTable,
    neighbors: NeighborList,
    gravity: Box<dyn AccelerationField>,
    gravity_cache: GravityCache,
    dt_s: f64,
    step: u64,
    forces_valid: bool,
    /// Verlet only: velocities are at the half step and await their second half kick.
    half_kick_pending: bool,
    /// Upper bound of any grain's displacement since the last neighbour build (Verlet).
    drift_bound_m: f64,
    /// Upper bound of any grain's displacement since the near-wall flags were set (Verlet).
    wall_drift_bound_m: f64,
    /// Wall positions (z_bottom, z_top, box dz) when the near-wall flags were set.
    wall_ref_m: [f64; 3],
    /// Per grain: 1 if a wall may come into contact before the flags are next set.
    wall_near: Vec<u8>,
    /// The near-wall flags must be set again before the next force pass (walls changed).
    wall_near_stale: bool,
    /// Grains with `wall_near` set, ascending.
    near_list: Vec<u32>,
    /// `acc`/`alpha` of the grains without a contact load are stale and must be rewritten.
    acc_stale: bool,
    /// External acceleration held by `acc` of every grain without a contact load.
    acc_g: Vector3<f64>,
    /// Verlet only: rotation vector ∫ω dt accumulated since the orientation was last updated.
    rot_acc: Vec<Vector3<f64>>,
    speed_limit_mps: f64,
    z_extent_m: (f64, f64),
    wall_contacts: Vec<WallContact>,
    wall_force_n: Vec<Vector3<f64>>,
    wall_impulse_n_s: Vec<Vector3<f64>>,
    active: Vec<ActiveEpisode>,
    next_active: Vec<ActiveEpisode>,
    impacts: Vec<ImpactEvent>,
    impacts_dropped: u64,
    counters: Counters,
}

/// Smallest number of grains in one parallel chunk of a pass (see `chunk_len`).
pub const MIN_CHUNK_GRAINS: usize = 4096;

/// Health checks (NaN, escape, runaway) run every this many Verlet steps, and at the end
/// of every [`SoftSphereEngine::run_steps`].
pub const CHECK_EVERY: u64 = 64;

/// Orientations are advanced every this many Verlet steps by the accumulated rotation
/// vector ∫ω dt (orientation has no effect on the dynamics of spheres, PHYSICS.md §1.6), and
/// at the end of every [`SoftSphereEngine::run_steps`].
pub const ROTATE_EVERY: u64 = 16;

impl std::fmt::Debug for SoftSphereEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SoftSphereEngine")
            .field("grains", &self.grains.len())
            .field("dt_s", &self.dt_s)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl SoftSphereEngine {
    /// Validates the configuration and places the grains at random (seeded).
    pub fn new(config: SimConfig) -> Result<Self, EngineError> {
        let (walls, init) = seeded_start(&config)?;
        Self::build(config, walls, &init)
    }

    /// Validates the configuration and starts from the given grains (their species must
    /// exist; the species counts of the configuration are not used for placement).
    pub fn from_grains(config: SimConfig, init: &[GrainInit]) -> Result<Self, EngineError> {
        config.validate()?;
        let walls = Walls::from_config(&config.cell);
        Self::build(config, walls, init)
    }

    fn build(config: SimConfig, walls: Walls, init: &[GrainInit]) -> Result<Self, EngineError> {
        let grains = Grains::from_init(&config, init)?;
        let mut table = ContactTable::from_config(&config);
        let dt_s = table.min_contact_time_s() / config.integration.steps_per_contact;
        if config.integration.calibrate_damping {
            table.calibrate(config.integration.integrator, dt_s, config.material.restitution);
        }
        let r_max = grains.radius.iter().copied().fold(config.max_radius_m(), f64::max);
        let r_min = grains.radius.iter().copied().fold(f64::INFINITY, f64::min).min(r_max);
        let z_extent_m = config.cell.z_extent_m();
        let lo = Vector3::new(-walls.half_x_m, -walls.half_y_m, z_extent_m.0);
        let hi = Vector3::new(walls.half_x_m, walls.half_y_m, z_extent_m.1);
        let skin = 0.2 * r_min.min(r_max);
        let neighbors = NeighborList::new(lo, hi, r_max, skin);
        let v_ref = reference_speed_mps(&config);
        let speed_limit_mps = (10.0 * v_ref).max(20.0);
        let n = grains.len();
        let nwalls = walls.count();
        Ok(SoftSphereEngine {
            config,
            grains,
            acc: vec![Vector3::zeros(); n],
            alpha: vec![Vector3::zeros(); n],
            scratch: Vec::new(),
            loads: Vec::new(),
            loaded: Vec::new(),
            walls,
            table,
            neighbors,
            gravity: Box::new(NoGravity),
            gravity_cache: GravityCache::default(),
            dt_s,
            step: 0,
            forces_valid: false,
            half_kick_pending: false,
            drift_bound_m: 0.0,
            wall_drift_bound_m: 0.0,
            wall_ref_m: [0.0; 3],
            wall_near: vec![1; n],
            wall_near_stale: true,
            near_list: Vec::new(),
            acc_stale: true,
            acc_g: Vector3::zeros(),
            rot_acc: vec![Vector3::zeros(); n],
            speed_limit_mps,
            z_extent_m,
            wall_contacts: Vec::new(),
            wall_force_n: vec![Vector3::zeros(); nwalls],
            wall_impulse_n_s: vec![Vector3::zeros(); nwalls],
            active: Vec::new(),
            next_active: Vec::new(),
            impacts: Vec::new(),
            impacts_dropped: 0,
            counters: Counters::default(),
        })
    }

    /// The configuration the engine was built from.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Time step dt (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Steps taken so far.
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// Simulated time (s) = steps × dt.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.dt_s
    }

    /// The grains (state at the current full step).
    pub fn grains(&self) -> &Grains {
        &self.grains
    }

    /// Mutable access to the grain state (e.g. to set velocities). Forces and neighbour
    /// lists are recomputed before the next step.
    pub fn grains_mut(&mut self) -> &mut Grains {
        self.finish_pending_kick_unchecked();
        self.forces_valid = false;
        self.neighbors = NeighborList::new(
            Vector3::new(-self.walls.half_x_m, -self.walls.half_y_m, self.z_extent_m.0),
            Vector3::new(self.walls.half_x_m, self.walls.half_y_m, self.z_extent_m.1),
            self.neighbors_r_max(),
            self.neighbors.skin_m(),
        );
        &mut self.grains
    }

    fn neighbors_r_max(&self) -> f64 {
        self.grains.radius.iter().copied().fold(self.config.max_radius_m(), f64::max)
    }

    /// The walls and their drives.
    pub fn walls(&self) -> &Walls {
        &self.walls
    }

    /// Mutable walls, to change a piston's drive (the instrument validates commands first).
    pub fn walls_mut(&mut self) -> &mut Walls {
        self.finish_pending_kick_unchecked();
        self.forces_valid = false;
        self.wall_near_stale = true;
        &mut self.walls
    }

    /// The contact parameters in use (after any calibration).
    pub fn contact_table(&self) -> &ContactTable {
        &self.table
    }

    /// Wall positions and velocities at the current time.
    pub fn wall_frame(&self) -> WallFrame {
        let t = self.time_s();
        self.walls.frame(t, t)
    }

    /// Pairs in the current neighbour lists (each pair once: the lists are half lists).
    pub fn neighbor_pairs(&self) -> usize {
        self.neighbors.pair_count()
    }

    /// Stage timers.
    pub fn counters(&self) -> Counters {
        let mut c = self.counters;
        c.steps = self.step;
        c.neighbor_builds = self.neighbors.builds();
        c
    }

    /// Bytes of engine state (grains, forces, neighbour lists, episodes).
    pub fn memory_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<Vector3<f64>>();
        self.grains.memory_bytes()
            + (self.acc.capacity() + self.alpha.capacity()) * v3
            + self.scratch.iter().map(ForceScratch::memory_bytes).sum::<usize>()
            + self.loads.capacity() * std::mem::size_of::<Load>()
            + self.loaded.capacity() * 4
            + self.neighbors.memory_bytes()
            + (self.active.capacity() + self.next_active.capacity()) * std::mem::size_of::<ActiveEpisode>()
            + self.wall_contacts.capacity() * std::mem::size_of::<WallContact>()
    }

    /// Translational plus rotational kinetic energy (J).
    pub fn kinetic_energy_j(&self) -> f64 {
        let g = &self.grains;
        (0..g.len())
            .map(|i| {
                0.5 * g.mass[i] * g.vel[i].norm_squared() + 0.5 / g.inv_inertia[i] * g.omega[i].norm_squared()
            })
            .sum()
    }

    /// Elastic energy stored in the springs of current contacts, ½ k_n δ² (J).
    pub fn elastic_energy_j(&self) -> f64 {
        let g = &self.grains;
        let frame = self.wall_frame();
        let mut e = 0.0;
        for i in 0..g.len() {
            for j in i + 1..g.len() {
                let d = (g.pos[i] - g.pos[j]).norm() - (g.radius[i] + g.radius[j]);
                if d < 0.0 {
                    e += 0.5 * self.table.pair(g.species[i], g.species[j]).k_n * d * d;
                }
            }
            let k = self.table.wall(g.species[i]).k_n;
            for_each_wall_contact(&self.walls, &frame, &g.pos[i], g.radius[i], |t| {
                e += 0.5 * k * t.overlap_m * t.overlap_m;
            });
        }
        e
    }

    /// Total linear momentum Σ m v (kg·m/s).
    pub fn momentum(&self) -> Vector3<f64> {
        let g = &self.grains;
        (0..g.len()).fold(Vector3::zeros(), |acc, i| acc + g.vel[i] * g.mass[i])
    }

    /// Advances `n` steps. The state seen through [`Self::grains`] is always at a full step
    /// when this returns; the Verlet passes of consecutive steps are fused (same arithmetic,
    /// one memory pass), so the result does not depend on how the steps are chunked.
    pub fn run_steps(&mut self, n: u64) -> Result<(), EngineError> {
        for _ in 0..n {
            match self.config.integration.integrator {
                Integrator::VelocityVerlet => self.step_verlet()?,
                Integrator::Thesis => self.step_thesis()?,
            }
        }
        self.finish_pending_kick()
    }

    /// Advances one time step.
    pub fn step(&mut self) -> Result<(), EngineError> {
        self.run_steps(1)
    }

    /// Chunk length of the parallel passes: about two chunks per thread, so that two
    /// threads balance the load, but never fewer than [`MIN_CHUNK_GRAINS`] grains: a pass
    /// over fewer grains is shorter than rayon's fork–join costs (measured: at N = 4000, two
    /// threads on 1000-grain chunks ran 12% slower than one thread).
    fn chunk_len(&self) -> usize {
        let n = self.grains.len();
        (n / (2 * rayon::current_num_threads()).max(1)).max(MIN_CHUNK_GRAINS)
    }
}
