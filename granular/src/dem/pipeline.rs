//! The soft-sphere engine: one step = neighbour lists, contact forces, integration, and the
//! per-step wall data the sensors need (PHYSICS.md §1.6–1.7).

use std::time::Instant;

use nalgebra::{Quaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::verlet::NeighborList;
use crate::model::config::{Integrator, SimConfig};
use crate::model::contact::{contact_force, reference_speed_mps, ContactTable};
use crate::model::error::EngineError;
use crate::model::particles::{random_placement, GrainInit, Grains};
use crate::model::walls::{for_each_wall_contact, WallFrame, WallId, Walls};
use crate::model::{
    AccelerationField, ImpactEvent, NoGravity, WallContact, GRAVITY_SAMPLE_S, MAX_PENDING_IMPACTS,
};

#[derive(Clone, Copy, Debug)]
struct ActiveEpisode {
    grain: u32,
    wall: WallId,
    event: ImpactEvent,
}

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
    wall_impulse_ns: Vec<Vector3<f64>>,
    active: Vec<ActiveEpisode>,
    next_active: Vec<ActiveEpisode>,
    impacts: Vec<ImpactEvent>,
    impacts_dropped: u64,
    counters: Counters,
}

/// Smallest number of grains in one parallel chunk of a pass (see `chunk_len`).
pub const MIN_CHUNK_GRAINS: usize = 4096;

#[derive(Clone, Copy, Debug, Default)]
struct GravityCache {
    valid: bool,
    k: f64,
    g0: Vector3<f64>,
    g1: Vector3<f64>,
}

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
        config.validate()?;
        let walls = Walls::from_config(&config.cell);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let init = random_placement(&config, &walls, &mut rng)?;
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
            wall_impulse_ns: vec![Vector3::zeros(); nwalls],
            active: Vec::new(),
            next_active: Vec::new(),
            impacts: Vec::new(),
            impacts_dropped: 0,
            counters: Counters::default(),
        })
    }

    /// Sets the external acceleration field g(t). The engine samples it every
    /// [`GRAVITY_SAMPLE_S`] of simulated time and interpolates linearly in between.
    pub fn set_gravity(&mut self, field: Box<dyn AccelerationField>) {
        self.gravity = field;
        self.gravity_cache = GravityCache::default();
        self.forces_valid = false;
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

    /// Grain–wall contacts of the last step, ordered by grain then wall.
    pub fn wall_contacts(&self) -> &[WallContact] {
        &self.wall_contacts
    }

    /// Total force the grains put on each wall during the last step, indexed by
    /// [`WallId::index`] (N).
    pub fn wall_forces_n(&self) -> &[Vector3<f64>] {
        &self.wall_force_n
    }

    /// Moves into `out` the impulse ∫F dt (N·s) the grains put on each wall since the last
    /// call, indexed by [`WallId::index`], and restarts the sums: the sensors' anti-aliased
    /// (box-filtered) force signal over any window, whatever the number of steps in it. The
    /// caller's buffer is reused, so the instrument's 100 kHz sampling allocates nothing.
    pub fn take_wall_impulses_ns(&mut self, out: &mut Vec<Vector3<f64>>) {
        out.clear();
        out.extend_from_slice(&self.wall_impulse_ns);
        self.wall_impulse_ns.fill(Vector3::zeros());
    }

    /// Takes the impact episodes completed since the last call.
    pub fn drain_impacts(&mut self) -> Vec<ImpactEvent> {
        std::mem::take(&mut self.impacts)
    }

    /// Impacts dropped because nobody drained them (bounded memory).
    pub fn impacts_dropped(&self) -> u64 {
        self.impacts_dropped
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

    /// g(t), sampled every [`GRAVITY_SAMPLE_S`] at fixed times k·T and interpolated linearly,
    /// so the field (sums of hundreds of sines for g-jitter) is not evaluated every step.
    fn gravity_at(&mut self, t_s: f64) -> Vector3<f64> {
        let c = &mut self.gravity_cache;
        let k = (t_s / GRAVITY_SAMPLE_S).floor();
        if !c.valid || k != c.k {
            c.k = k;
            c.g0 = self.gravity.acceleration_mps2(k * GRAVITY_SAMPLE_S);
            c.g1 = self.gravity.acceleration_mps2((k + 1.0) * GRAVITY_SAMPLE_S);
            c.valid = true;
        }
        let u = t_s / GRAVITY_SAMPLE_S - k;
        c.g0 + (c.g1 - c.g0) * u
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

    /// Applies the pending second half kick of the last Verlet step and checks the state.
    fn finish_pending_kick(&mut self) -> Result<(), EngineError> {
        if !self.half_kick_pending {
            return Ok(());
        }
        self.half_kick_pending = false;
        let t0 = Instant::now();
        let h = 0.5 * self.dt_s;
        let t = self.time_s();
        let frame = self.walls.frame(t, t);
        let min_len = self.chunk_len();
        let g = &mut self.grains;
        let worst = (
            g.pos.par_iter(),
            g.vel.par_iter_mut(),
            g.omega.par_iter_mut(),
            g.orientation.par_iter_mut(),
            self.rot_acc.par_iter_mut(),
            self.acc.par_iter(),
            self.alpha.par_iter(),
            g.radius.par_iter(),
        )
            .into_par_iter()
            .with_min_len(min_len)
            .enumerate()
            .map(|(i, (r, v, w, q, rot, a, al, rad))| {
                *v += a * h;
                *w += al * h;
                // Bring the orientation up to date for whoever looks at the state now.
                if *rot != Vector3::zeros() {
                    *q = rotate(*q, *rot, 1.0);
                    *rot = Vector3::zeros();
                }
                check_grain(i, r, v, w, *rad, &frame, &self.walls)
            })
            .reduce(|| Check::OK, Check::merge);
        self.counters.integrate_s += t0.elapsed().as_secs_f64();
        self.check(worst, t)
    }

    fn finish_pending_kick_unchecked(&mut self) {
        // A failed check here has already been (or will be) reported by the next step.
        let _ = self.finish_pending_kick();
    }

    /// Chunk length of the parallel passes: about two chunks per thread, so that two
    /// threads balance the load, but never fewer than [`MIN_CHUNK_GRAINS`] grains: a pass
    /// over fewer grains is shorter than rayon's fork–join costs (measured: at N = 4000, two
    /// threads on 1000-grain chunks ran 12% slower than one thread).
    fn chunk_len(&self) -> usize {
        let n = self.grains.len();
        (n / (2 * rayon::current_num_threads()).max(1)).max(MIN_CHUNK_GRAINS)
    }

    /// Rebuilds the neighbour lists when a grain may have moved by more than half the skin
    /// (`pair_drift_m` bounds any grain's displacement since the last build: two grains
    /// then close a gap of at most one skin), and sets the near-wall flags again when a
    /// grain and a wall may together have closed one skin since the flags were set:
    /// `wall_grain_drift_m` bounds the grains' displacement since then, and the walls' own
    /// displacement is added (pistons move too). With `wall_grain_drift_m = None` (the thesis
    /// scheme, which measures displacements from the lists' reference positions) both are
    /// rebuilt together, when grain plus wall displacement exceeds half the skin.
    fn maybe_rebuild(&mut self, pair_drift_m: f64, wall_grain_drift_m: Option<f64>, frame: &WallFrame) {
        let wall_drift = (frame.z_bottom_m - self.wall_ref_m[0])
            .abs()
            .max((frame.z_top_m - self.wall_ref_m[1]).abs())
            .max((frame.box_dz_m - self.wall_ref_m[2]).abs());
        let skin = self.neighbors.skin_m();
        let (pairs, walls) = match wall_grain_drift_m {
            Some(w) => {
                let pairs = self.neighbors.needs_rebuild(pair_drift_m * pair_drift_m);
                let d = w + wall_drift;
                (pairs, pairs || self.wall_near_stale || d > skin || d.is_nan())
            }
            None => {
                let d = pair_drift_m + wall_drift;
                let both = self.neighbors.needs_rebuild(d * d) || self.wall_near_stale;
                (both, both)
            }
        };
        if !pairs && !walls {
            return;
        }
        let t0 = Instant::now();
        if pairs {
            self.drift_bound_m = 0.0;
            self.neighbors.rebuild(&self.grains.pos, &self.grains.radius);
        }
        if walls {
            self.wall_drift_bound_m = 0.0;
            // A grain can only reach a wall before the flags are next set if it is within
            // one skin of it now.
            let (walls, g) = (&self.walls, &self.grains);
            self.wall_near.par_iter_mut().enumerate().with_min_len(1024).for_each(|(i, near)| {
                let mut any = false;
                for_each_wall_contact(walls, frame, &g.pos[i], g.radius[i] + skin, |_| any = true);
                *near = any as u8;
            });
            self.wall_ref_m = [frame.z_bottom_m, frame.z_top_m, frame.box_dz_m];
            self.wall_near_stale = false;
        }
        if walls {
            self.near_list.clear();
            let near = &self.wall_near;
            self.near_list.extend((0..near.len()).filter(|&i| near[i] != 0).map(|i| i as u32));
        }
        self.acc_stale = true;
        self.counters.neighbor_s += t0.elapsed().as_secs_f64();
    }

    /// Contact forces at the current positions with the current velocities, into acc/alpha.
    ///
    /// Each pair in contact is computed once, from the half list (j > i); grain j gets the
    /// exact negation of the force on i and its own torque, which are the bits a j-side
    /// computation gives (IEEE negation, commutative sums). Every grain then sums its loads
    /// in the fixed order partner ascending, then walls, starting from zero: the same
    /// arithmetic as summing over a full list, whatever the number of threads. Grains without
    /// a load hold a = g, α = 0, rewritten only after a rebuild or when g changes.
    fn compute_forces(&mut self, frame: &WallFrame, g: Vector3<f64>) {
        let t0 = Instant::now();
        let min_len = self.chunk_len();
        let n = self.grains.len();
        let grains = &self.grains;
        let nl = &self.neighbors;
        let table = &self.table;
        let walls = &self.walls;
        let near_list = &self.near_list;
        let pairs = nl.pairs();
        // Chunk c takes the c-th share of the pair list and of the near-wall grains.
        let chunks = n.div_ceil(min_len.max(1));
        let pair_len = pairs.len().div_ceil(chunks.max(1)).max(1);
        let near_len = near_list.len().div_ceil(chunks.max(1)).max(1);
        self.scratch.resize_with(chunks, ForceScratch::default);
        self.scratch.par_iter_mut().enumerate().for_each(|(c, sc)| {
            sc.clear();
            let share = |len: usize, total: usize| (c * len).min(total)..((c + 1) * len).min(total);
            pair_contacts(grains, table, &pairs[share(pair_len, pairs.len())], sc);
            for &i in &near_list[share(near_len, near_list.len())] {
                wall_contacts(grains, table, walls, frame, i as usize, sc);
            }
        });
        // Every load, keyed so that each grain sums in the order of a full-list pass.
        self.loads.clear();
        for sc in &self.scratch {
            for pc in &sc.pairs {
                self.loads.push(Load {
                    grain: pc.i,
                    key: u64::from(pc.j),
                    force: pc.force_i,
                    torque: pc.torque_i,
                });
                self.loads.push(Load {
                    grain: pc.j,
                    key: u64::from(pc.i),
                    force: -pc.force_i,
                    torque: pc.torque_j,
                });
            }
            self.loads.extend_from_slice(&sc.walls);
        }
        self.loads.sort_unstable_by_key(|l| (l.grain, l.key));
        let (acc, alpha) = (&mut self.acc, &mut self.alpha);
        if self.acc_stale || self.acc_g != g {
            // 0 + g, as summing no load gives f/m + g with f = 0 (the same bits).
            acc.par_iter_mut().with_min_len(min_len).for_each(|a| *a = Vector3::zeros() + g);
            alpha.par_iter_mut().with_min_len(min_len).for_each(|a| *a = Vector3::zeros());
        } else {
            for &i in &self.loaded {
                acc[i as usize] = Vector3::zeros() + g;
                alpha[i as usize] = Vector3::zeros();
            }
        }
        self.loaded.clear();
        let g_ = &self.grains;
        for group in self.loads.chunk_by(|a, b| a.grain == b.grain) {
            let i = group[0].grain as usize;
            let mut f = Vector3::zeros();
            let mut m = Vector3::zeros();
            for l in group {
                f += l.force;
                m += l.torque;
            }
            if let (Some(a), Some(al)) = (acc.get_mut(i), alpha.get_mut(i)) {
                *a = f * g_.inv_mass[i] + g;
                *al = m * g_.inv_inertia[i];
            }
            self.loaded.push(i as u32);
        }
        self.acc_stale = false;
        self.acc_g = g;
        self.counters.forces_s += t0.elapsed().as_secs_f64();
    }

    /// Collects this step's wall contacts and advances the impact episodes (serial, in grain
    /// order, so the result does not depend on the thread count).
    fn collect_wall_data(&mut self, frame: &WallFrame, t_s: f64) {
        let t0 = Instant::now();
        let dt = self.dt_s;
        self.wall_contacts.clear();
        for f in self.wall_force_n.iter_mut() {
            *f = Vector3::zeros();
        }
        let g = &self.grains;
        for &i in self.scratch.iter().flat_map(|sc| &sc.touching) {
            let i = i as usize;
            let (r, v, w, rad) = (g.pos[i], g.vel[i], g.omega[i], g.radius[i]);
            let p = self.table.wall(g.species[i]);
            let contacts = &mut self.wall_contacts;
            for_each_wall_contact(&self.walls, frame, &r, rad, |t| {
                let cf = contact_force(t.d, t.dist_m, t.overlap_m, rad, v - t.wall_velocity_mps, w * rad, p);
                contacts.push(WallContact {
                    grain: i as u32,
                    wall: t.wall,
                    force_on_wall_n: -cf.force_n,
                    point_m: r - t.d,
                    normal: cf.normal,
                    overlap_m: t.overlap_m,
                    normal_velocity_mps: cf.normal_velocity_mps,
                });
            });
        }
        for c in &self.wall_contacts {
            if let Some(f) = self.wall_force_n.get_mut(c.wall.index()) {
                *f += c.force_on_wall_n;
            }
        }
        for (imp, f) in self.wall_impulse_ns.iter_mut().zip(&self.wall_force_n) {
            *imp += f * dt;
        }
        // Merge-join the sorted active episodes with this step's sorted contacts.
        self.next_active.clear();
        let mut a = 0;
        for c in &self.wall_contacts {
            while a < self.active.len() && (self.active[a].grain, self.active[a].wall) < (c.grain, c.wall) {
                finish_episode(&mut self.impacts, &mut self.impacts_dropped, self.active[a].event);
                a += 1;
            }
            let f_normal = -c.force_on_wall_n.dot(&c.normal);
            let mut ep = if a < self.active.len()
                && (self.active[a].grain, self.active[a].wall) == (c.grain, c.wall)
            {
                a += 1;
                self.active[a - 1]
            } else {
                ActiveEpisode {
                    grain: c.grain,
                    wall: c.wall,
                    event: ImpactEvent {
                        grain: c.grain,
                        wall: c.wall,
                        t_start_s: t_s,
                        t_end_s: t_s,
                        normal_speed_mps: -c.normal_velocity_mps,
                        impulse_normal_ns: 0.0,
                        impulse_ns: Vector3::zeros(),
                        peak_force_n: 0.0,
                        point_m: c.point_m,
                    },
                }
            };
            ep.event.t_end_s = t_s;
            ep.event.impulse_normal_ns += f_normal * dt;
            ep.event.impulse_ns += c.force_on_wall_n * dt;
            ep.event.peak_force_n = ep.event.peak_force_n.max(f_normal);
            self.next_active.push(ep);
        }
        for ep in &self.active[a..] {
            finish_episode(&mut self.impacts, &mut self.impacts_dropped, ep.event);
        }
        std::mem::swap(&mut self.active, &mut self.next_active);
        self.counters.sensors_s += t0.elapsed().as_secs_f64();
    }

    fn check(&self, worst: Check, t_s: f64) -> Result<(), EngineError> {
        if worst.non_finite != usize::MAX {
            return Err(EngineError::NonFinite { t_s, step: self.step, grain: worst.non_finite });
        }
        if worst.escaped != usize::MAX {
            let p = self.grains.pos[worst.escaped];
            return Err(EngineError::GrainEscaped {
                t_s,
                step: self.step,
                grain: worst.escaped,
                position_m: [p.x, p.y, p.z],
            });
        }
        if worst.max_v2 > self.speed_limit_mps * self.speed_limit_mps {
            return Err(EngineError::EnergyRunaway {
                t_s,
                step: self.step,
                speed_mps: worst.max_v2.sqrt(),
                limit_mps: self.speed_limit_mps,
            });
        }
        Ok(())
    }

    /// Velocity Verlet, dashpot and friction at the half-step velocity (PHYSICS.md §1.6 (b)).
    /// Leaves the velocities at the half step; the second half kick is fused into the next
    /// step's first pass or applied by [`Self::finish_pending_kick`].
    #[allow(clippy::needless_range_loop)] // index loops over several flat arrays vectorise best
    fn step_verlet(&mut self) -> Result<(), EngineError> {
        let dt = self.dt_s;
        let h = 0.5 * dt;
        if !self.forces_valid {
            let t = self.time_s();
            let frame = self.walls.frame(t, t);
            self.maybe_rebuild(f64::INFINITY, Some(f64::INFINITY), &frame);
            let gvec = self.gravity_at(t);
            self.compute_forces(&frame, gvec);
            self.forces_valid = true;
        }
        let t0 = Instant::now();
        let pending = self.half_kick_pending;
        let t_now = self.time_s();
        let frame_now = self.walls.frame(t_now, t_now);
        let min_len = self.chunk_len();
        let walls = &self.walls;
        let g = &mut self.grains;
        let check_now = pending && self.step.is_multiple_of(CHECK_EVERY);
        let rotate_now = (self.step + 1).is_multiple_of(ROTATE_EVERY);
        // [second half kick of the previous step (+ checks every CHECK_EVERY steps)] + first
        // half kick + drift; orientations every ROTATE_EVERY steps from the accumulated ∫ω dt.
        let (max_v2, worst) = (
            g.pos.par_chunks_mut(min_len),
            g.vel.par_chunks_mut(min_len),
            g.omega.par_chunks_mut(min_len),
            g.orientation.par_chunks_mut(min_len),
            self.rot_acc.par_chunks_mut(min_len),
            self.acc.par_chunks(min_len),
            self.alpha.par_chunks(min_len),
            g.radius.par_chunks(min_len),
        )
            .into_par_iter()
            .enumerate()
            .map(|(c, (r, v, w, q, rot, a, al, rad))| {
                let base = c * min_len;
                let mut chk = Check::OK;
                // One component-wise pass over the chunk's flat f64 arrays (vectorised): the
                // same arithmetic per element as the per-grain form, so results are
                // bit-identical whatever the chunking.
                let vf: &mut [f64] = bytemuck::cast_slice_mut(v);
                let af: &[f64] = bytemuck::cast_slice(a);
                let wf: &mut [f64] = bytemuck::cast_slice_mut(w);
                let alf: &[f64] = bytemuck::cast_slice(al);
                let rf: &mut [f64] = bytemuck::cast_slice_mut(r);
                let rotf: &mut [f64] = bytemuck::cast_slice_mut(rot);
                let n3 = vf.len();
                let (af, wf, alf, rf, rotf) =
                    (&af[..n3], &mut wf[..n3], &alf[..n3], &mut rf[..n3], &mut rotf[..n3]);
                if pending && !check_now {
                    // Second half kick of the previous step, first half kick, drift.
                    for k in 0..n3 {
                        let vk = (vf[k] + af[k] * h) + af[k] * h;
                        vf[k] = vk;
                        rf[k] += vk * dt;
                        let wk = (wf[k] + alf[k] * h) + alf[k] * h;
                        wf[k] = wk;
                        rotf[k] += wk * dt;
                    }
                } else {
                    if pending {
                        for k in 0..n3 {
                            vf[k] += af[k] * h;
                            wf[k] += alf[k] * h;
                        }
                    }
                    if check_now {
                        let (v, w): (&[Vector3<f64>], &[Vector3<f64>]) =
                            (bytemuck::cast_slice(vf), bytemuck::cast_slice(wf));
                        for k in 0..r.len() {
                            chk = Check::merge(
                                chk,
                                check_grain(base + k, &r[k], &v[k], &w[k], rad[k], &frame_now, walls),
                            );
                        }
                    }
                    let rf: &mut [f64] = bytemuck::cast_slice_mut(r);
                    for k in 0..n3 {
                        vf[k] += af[k] * h;
                        wf[k] += alf[k] * h;
                        rf[k] += vf[k] * dt;
                        rotf[k] += wf[k] * dt;
                    }
                }
                if rotate_now {
                    for (qk, rk) in q.iter_mut().zip(rot.iter_mut()) {
                        *qk = rotate(*qk, *rk, 1.0);
                        *rk = Vector3::zeros();
                    }
                }
                // max as a compare-and-select (NaN ignored, like f64::max), which vectorises.
                let max_v2 = v.iter().map(|x| x.x * x.x + x.y * x.y + x.z * x.z).fold(0.0, |m, v2| {
                    if v2 > m {
                        v2
                    } else {
                        m
                    }
                });
                (max_v2, chk)
            })
            .reduce(|| (0.0, Check::OK), |a, b| (a.0.max(b.0), Check::merge(a.1, b.1)));
        // Displacement bound since the last neighbour build: Σ max|v_half| dt.
        let drift = max_v2.sqrt() * dt;
        self.drift_bound_m += drift;
        self.wall_drift_bound_m += drift;
        self.half_kick_pending = false;
        self.counters.integrate_s += t0.elapsed().as_secs_f64();
        self.check(worst, t_now)?;
        let t_new = (self.step + 1) as f64 * dt;
        let frame = self.walls.frame(t_new, t_new - h);
        self.maybe_rebuild(self.drift_bound_m, Some(self.wall_drift_bound_m), &frame);
        let gvec = self.gravity_at(t_new);
        self.compute_forces(&frame, gvec);
        self.collect_wall_data(&frame, t_new);
        self.step += 1;
        self.half_kick_pending = true;
        Ok(())
    }

    /// The thesis's literal scheme (eqs 2.16, 2.17, 2.26–2.29).
    fn step_thesis(&mut self) -> Result<(), EngineError> {
        let dt = self.dt_s;
        let t = self.time_s();
        let drift = if self.forces_valid {
            self.neighbors.max_displacement2(&self.grains.pos).sqrt()
        } else {
            f64::INFINITY
        };
        let frame = self.walls.frame(t, t);
        self.maybe_rebuild(drift, None, &frame);
        let gvec = self.gravity_at(t);
        self.compute_forces(&frame, gvec);
        self.forces_valid = true;
        self.collect_wall_data(&frame, t);
        let t0 = Instant::now();
        let min_len = self.chunk_len();
        let g = &mut self.grains;
        (
            g.pos.par_iter_mut(),
            g.vel.par_iter_mut(),
            g.omega.par_iter_mut(),
            g.orientation.par_iter_mut(),
            self.acc.par_iter(),
            self.alpha.par_iter(),
        )
            .into_par_iter()
            .with_min_len(min_len)
            .for_each(|(r, v, w, q, a, al)| {
                let v_new = *v + a * dt;
                *r += (*v + v_new) * (0.5 * dt);
                *v = v_new;
                let p = half_rotation(*w, dt);
                *w += al * dt;
                let qn = half_rotation(*w, dt);
                *q = normalise(qn * p * *q);
            });
        self.step += 1;
        let t_new = self.step as f64 * dt;
        let frame_new = self.walls.frame(t_new, t_new);
        let worst = finish_pass_check_only(g, &frame_new, &self.walls, min_len);
        self.counters.integrate_s += t0.elapsed().as_secs_f64();
        self.check(worst, t_new)
    }
}

fn finish_episode(out: &mut Vec<ImpactEvent>, dropped: &mut u64, ev: ImpactEvent) {
    if out.len() < MAX_PENDING_IMPACTS {
        out.push(ev);
    } else {
        *dropped += 1;
    }
}

/// Worst values found by a checking pass (deterministic reductions: max and min).
#[derive(Clone, Copy, Debug)]
struct Check {
    max_v2: f64,
    non_finite: usize,
    escaped: usize,
}

impl Check {
    const OK: Check = Check { max_v2: 0.0, non_finite: usize::MAX, escaped: usize::MAX };
    fn merge(a: Check, b: Check) -> Check {
        Check {
            max_v2: a.max_v2.max(b.max_v2),
            non_finite: a.non_finite.min(b.non_finite),
            escaped: a.escaped.min(b.escaped),
        }
    }
}

#[inline(always)]
fn check_grain(
    i: usize,
    r: &Vector3<f64>,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    rad: f64,
    frame: &WallFrame,
    walls: &Walls,
) -> Check {
    // A sum of finite numbers of this size is finite; NaN and ±∞ propagate.
    let finite = (r.x + r.y + r.z + v.x + v.y + v.z + w.x + w.y + w.z).is_finite();
    let escaped = r.x.abs() > walls.half_x_m + rad
        || r.y.abs() > walls.half_y_m + rad
        || r.z < frame.z_bottom_m - rad
        || r.z > frame.z_top_m + rad;
    Check {
        max_v2: v.norm_squared(),
        non_finite: if finite { usize::MAX } else { i },
        escaped: if escaped && finite { i } else { usize::MAX },
    }
}

fn finish_pass_check_only(g: &Grains, frame: &WallFrame, walls: &Walls, min_len: usize) -> Check {
    (g.pos.par_iter(), g.vel.par_iter(), g.omega.par_iter(), g.radius.par_iter())
        .into_par_iter()
        .with_min_len(min_len)
        .enumerate()
        .map(|(i, (r, v, w, rad))| check_grain(i, r, v, w, *rad, frame, walls))
        .reduce(|| Check::OK, Check::merge)
}

/// A grain–grain contact (i < j) found by the force pass.
#[derive(Clone, Copy, Debug)]
struct PairContact {
    i: u32,
    j: u32,
    /// Force on i (the force on j is its negation).
    force_i: Vector3<f64>,
    torque_i: Vector3<f64>,
    torque_j: Vector3<f64>,
}

/// One term of a grain's load, summed in ascending `key` order: the partner's index for a
/// grain, 2³² + the wall's rank in [`for_each_wall_contact`] for a wall (walls last).
#[derive(Clone, Copy, Debug)]
struct Load {
    grain: u32,
    key: u64,
    force: Vector3<f64>,
    torque: Vector3<f64>,
}

/// Contacts found by one parallel chunk of the force pass.
#[derive(Clone, Debug, Default)]
struct ForceScratch {
    pairs: Vec<PairContact>,
    walls: Vec<Load>,
    /// Grains touching a wall, ascending.
    touching: Vec<u32>,
}

impl ForceScratch {
    fn clear(&mut self) {
        self.pairs.clear();
        self.walls.clear();
        self.touching.clear();
    }

    fn memory_bytes(&self) -> usize {
        self.pairs.capacity() * std::mem::size_of::<PairContact>()
            + self.walls.capacity() * std::mem::size_of::<Load>()
            + self.touching.capacity() * 4
    }
}

/// The contacts among the listed pairs (i < j), appended to `out` in list order.
#[inline(always)]
fn pair_contacts(g: &Grains, table: &ContactTable, pairs: &[[u32; 2]], out: &mut ForceScratch) {
    for &[i, j] in pairs {
        let (iu, ju) = (i as usize, j as usize);
        let (Some(ri), Some(rj), Some(&rad_i), Some(&rad_j)) =
            (g.pos.get(iu), g.pos.get(ju), g.radius.get(iu), g.radius.get(ju))
        else {
            continue;
        };
        let d = ri - rj;
        let sum_r = rad_i + rad_j;
        let d2 = d.norm_squared();
        if d2 >= sum_r * sum_r {
            continue;
        }
        let dist = d2.sqrt();
        let p = table.pair(g.species[iu], g.species[ju]);
        let rw = g.omega[iu] * rad_i + g.omega[ju] * rad_j;
        let cf = contact_force(d, dist, dist - sum_r, rad_i, g.vel[iu] - g.vel[ju], rw, p);
        // What contact_force computes from j's side: n and F exactly negated.
        let (n_j, f_j) = (-cf.normal, -cf.force_n);
        out.pairs.push(PairContact {
            i,
            j,
            force_i: cf.force_n,
            torque_i: cf.torque_nm,
            torque_j: (n_j * (-rad_j)).cross(&f_j),
        });
    }
}

/// The wall contacts of grain `i`, appended to `out` in wall order.
#[inline(always)]
fn wall_contacts(
    g: &Grains,
    table: &ContactTable,
    walls: &Walls,
    frame: &WallFrame,
    i: usize,
    out: &mut ForceScratch,
) {
    let (ri, vi, wi, rad_i) = (g.pos[i], g.vel[i], g.omega[i], g.radius[i]);
    let pw = table.wall(g.species[i]);
    let mut rank = 0u64;
    let before = out.walls.len();
    for_each_wall_contact(walls, frame, &ri, rad_i, |t| {
        let cf = contact_force(t.d, t.dist_m, t.overlap_m, rad_i, vi - t.wall_velocity_mps, wi * rad_i, pw);
        out.walls.push(Load {
            grain: i as u32,
            key: (1 << 32) + rank,
            force: cf.force_n,
            torque: cf.torque_nm,
        });
        rank += 1;
    });
    if out.walls.len() > before {
        out.touching.push(i as u32);
    }
}

/// Rotation quaternion by |ω| dt/2 about ω̂ (eqs 2.27–2.28: cos(|ω|dt/4), ω̂ sin(|ω|dt/4)).
#[inline(always)]
fn half_rotation(w: Vector3<f64>, dt: f64) -> Quaternion<f64> {
    let n = w.norm();
    if n == 0.0 {
        return Quaternion::identity();
    }
    let (s, c) = (0.25 * n * dt).sin_cos();
    let k = s / n;
    Quaternion::new(c, w.x * k, w.y * k, w.z * k)
}

/// P ← q(ω dt) ∗ P, a rotation by θ = |ω| dt (the thesis's two half rotations with the
/// same ω). For θ < 10⁻² the half-angle sine and cosine come from their Taylor series
/// (error < 10⁻¹⁵), and the norm is restored by one Newton step, so no trigonometry or
/// square root is spent on the common case.
#[inline(always)]
fn rotate(p: Quaternion<f64>, w: Vector3<f64>, dt: f64) -> Quaternion<f64> {
    let n2 = w.norm_squared();
    if n2 == 0.0 {
        return p;
    }
    let x2 = 0.25 * n2 * dt * dt; // (θ/2)²
    let (c, k) = if x2 < 1e-4 {
        (1.0 - x2 * (0.5 - x2 / 24.0), 0.5 * dt * (1.0 - x2 * (1.0 / 6.0 - x2 / 120.0)))
    } else {
        let n = n2.sqrt();
        let (s, c) = (0.5 * n * dt).sin_cos();
        (c, s / n)
    };
    let q = hamilton(c, w.x * k, w.y * k, w.z * k, &p);
    // One Newton step towards |q| = 1: q (3 − |q|²)/2.
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let f = 1.5 - 0.5 * n2;
    Quaternion::new(q[0] * f, q[1] * f, q[2] * f, q[3] * f)
}

/// Hamilton product (q0, q1, q2, q3) ∗ p, written out as eq 2.22 (scalar first).
#[inline(always)]
fn hamilton(q0: f64, q1: f64, q2: f64, q3: f64, p: &Quaternion<f64>) -> [f64; 4] {
    let (p0, p1, p2, p3) = (p.w, p.i, p.j, p.k);
    [
        q0 * p0 - q1 * p1 - q2 * p2 - q3 * p3,
        q0 * p1 + q1 * p0 + q2 * p3 - q3 * p2,
        q0 * p2 + q2 * p0 - q1 * p3 + q3 * p1,
        q0 * p3 + q3 * p0 + q1 * p2 - q2 * p1,
    ]
}

#[inline(always)]
fn normalise(q: Quaternion<f64>) -> Quaternion<f64> {
    let n = q.norm();
    if n > 0.0 {
        q / n
    } else {
        Quaternion::identity()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use rand::Rng;

    use super::*;
    use crate::model::CellPreset;

    fn bits(v: &Vector3<f64>) -> [u64; 3] {
        [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
    }

    /// A dense, heavily overlapping pack in the corner of the bottom piston and a side wall:
    /// the half-list force pass (each pair once, loads sorted per grain) must give exactly
    /// the bits of the brute-force full-list sum it replaced (every j ≠ i ascending, each
    /// pair evaluated from both sides, then the walls in order), on the full-rewrite pass
    /// (new lists, g ≠ 0) and on the next pass that only rewrites loaded grains.
    #[test]
    fn half_list_forces_match_a_brute_force_full_list_sum() {
        let cfg = CellPreset::set_s(1).config();
        let r = cfg.species[0].radius_m;
        let walls = Walls::from_config(&cfg.cell);
        let z0 = walls.frame(0.0, 0.0).z_bottom_m;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut v =
            |s: f64| Vector3::new(rng.random_range(-s..s), rng.random_range(-s..s), rng.random_range(-s..s));
        let init: Vec<GrainInit> = (0..400)
            .map(|_| {
                let p = v(1.0);
                GrainInit {
                    species: 0,
                    pos: Vector3::new(
                        walls.half_x_m - 3.0 * r * (1.0 + p.x),
                        4.0 * r * p.y,
                        z0 + 3.0 * r * (1.0 + p.z),
                    ),
                    vel: v(0.5),
                    omega: v(300.0),
                }
            })
            .collect();
        let mut e = SoftSphereEngine::from_grains(cfg, &init).unwrap();
        let frame = e.walls.frame(0.0, 0.0);
        let gvec = Vector3::new(0.1, -0.2, -9.81);
        e.maybe_rebuild(f64::INFINITY, Some(f64::INFINITY), &frame);
        for pass in 0..2 {
            e.compute_forces(&frame, gvec);
            let g = &e.grains;
            let mut contacts = 0;
            for i in 0..g.len() {
                let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
                for j in (0..g.len()).filter(|&j| j != i) {
                    let d = g.pos[i] - g.pos[j];
                    let sum_r = g.radius[i] + g.radius[j];
                    let d2 = d.norm_squared();
                    if d2 >= sum_r * sum_r {
                        continue;
                    }
                    contacts += 1;
                    let dist = d2.sqrt();
                    let p = e.table.pair(g.species[i], g.species[j]);
                    let rw = g.omega[i] * g.radius[i] + g.omega[j] * g.radius[j];
                    let cf = contact_force(d, dist, dist - sum_r, g.radius[i], g.vel[i] - g.vel[j], rw, p);
                    f += cf.force_n;
                    m += cf.torque_nm;
                }
                let pw = e.table.wall(g.species[i]);
                for_each_wall_contact(&e.walls, &frame, &g.pos[i], g.radius[i], |t| {
                    let cf = contact_force(
                        t.d,
                        t.dist_m,
                        t.overlap_m,
                        g.radius[i],
                        g.vel[i] - t.wall_velocity_mps,
                        g.omega[i] * g.radius[i],
                        pw,
                    );
                    f += cf.force_n;
                    m += cf.torque_nm;
                });
                assert_eq!(
                    bits(&e.acc[i]),
                    bits(&(f * g.inv_mass[i] + gvec)),
                    "acc of grain {i}, pass {pass}"
                );
                assert_eq!(
                    bits(&e.alpha[i]),
                    bits(&(m * g.inv_inertia[i])),
                    "alpha of grain {i}, pass {pass}"
                );
            }
            // The pack is dense: thousands of contacts, and grains on both walls.
            assert!(contacts > 2000, "only {contacts} directed contacts");
            let touching: usize = e.scratch.iter().map(|s| s.touching.len()).sum();
            assert!(touching > 20, "only {touching} grains on a wall");
        }
    }
}
