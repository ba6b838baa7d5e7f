//! Grain state (PHYSICS.md §1.1): per-grain radius, mass and moment of inertia of a solid
//! sphere (I = 2/5 m R²), position, velocity, angular velocity and orientation quaternion,
//! stored as structure-of-arrays for the parallel passes.

use nalgebra::{Quaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::config::{PartitionAxis, SimConfig};
use super::error::EngineError;
use super::walls::Walls;

/// The state of every grain.
#[derive(Clone, Debug, Default)]
pub struct Grains {
    /// Centre positions (m), cell frame.
    pub pos: Vec<Vector3<f64>>,
    /// Velocities (m/s).
    pub vel: Vec<Vector3<f64>>,
    /// Angular velocities (rad/s), world frame.
    pub omega: Vec<Vector3<f64>>,
    /// Orientation quaternions P (body → world), eq 2.29.
    pub orientation: Vec<Quaternion<f64>>,
    /// Radii (m).
    pub radius: Vec<f64>,
    /// Masses (kg).
    pub mass: Vec<f64>,
    /// 1/m (1/kg).
    pub inv_mass: Vec<f64>,
    /// 1/I with I = (2/5) m R² (1/(kg·m²)).
    pub inv_inertia: Vec<f64>,
    /// Species index into the configuration's species list.
    pub species: Vec<u8>,
}

/// One grain of a given initial state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrainInit {
    /// Species index.
    pub species: u8,
    /// Position (m).
    pub pos: Vector3<f64>,
    /// Velocity (m/s).
    pub vel: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub omega: Vector3<f64>,
}

impl Grains {
    /// Number of grains.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are no grains.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Builds grains from explicit initial states.
    pub fn from_init(cfg: &SimConfig, init: &[GrainInit]) -> Result<Self, EngineError> {
        let mut g = Grains::default();
        for (k, gi) in init.iter().enumerate() {
            let s = cfg.species.get(gi.species as usize).ok_or_else(|| {
                EngineError::InitialState(format!("grain {k}: species {} does not exist", gi.species))
            })?;
            let finite = gi.pos.iter().chain(gi.vel.iter()).chain(gi.omega.iter()).all(|v| v.is_finite());
            if !finite {
                return Err(EngineError::InitialState(format!("grain {k}: non-finite state")));
            }
            let m = s.mass_kg();
            g.pos.push(gi.pos);
            g.vel.push(gi.vel);
            g.omega.push(gi.omega);
            g.orientation.push(Quaternion::identity());
            g.radius.push(s.radius_m);
            g.mass.push(m);
            g.inv_mass.push(1.0 / m);
            g.inv_inertia.push(1.0 / (0.4 * m * s.radius_m * s.radius_m));
            g.species.push(gi.species);
        }
        Ok(g)
    }

    /// Bytes held by the grain state.
    pub fn memory_bytes(&self) -> usize {
        let v3 = std::mem::size_of::<Vector3<f64>>();
        self.pos.capacity() * v3
            + self.vel.capacity() * v3
            + self.omega.capacity() * v3
            + self.orientation.capacity() * std::mem::size_of::<Quaternion<f64>>()
            + (self.radius.capacity()
                + self.mass.capacity()
                + self.inv_mass.capacity()
                + self.inv_inertia.capacity())
                * 8
            + self.species.capacity()
    }
}

/// Validates `config`, builds its walls and places its grains with [`random_placement`] seeded
/// by `config.seed`: how both engines start, so a seed gives the same grains in either.
pub fn seeded_start(config: &SimConfig) -> Result<(Walls, Vec<GrainInit>), EngineError> {
    seeded_start_reporting(config, &mut |_| {})
}

/// [`seeded_start`], telling `progress` how far the placement is (see [`StartStage`]): the
/// same grains, for a caller that shows a long start (millions of grains take minutes).
pub fn seeded_start_reporting(
    config: &SimConfig,
    progress: &mut dyn FnMut(StartStage),
) -> Result<(Walls, Vec<GrainInit>), EngineError> {
    config.validate()?;
    let walls = Walls::from_config(&config.cell);
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(config.seed);
    let init = random_placement_reporting(config, &walls, &mut rng, progress)?;
    Ok((walls, init))
}

/// Where an engine's start is, for [`seeded_start_reporting`] and
/// [`crate::build_engine_reporting`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StartStage {
    /// Grains being placed (reported every [`PLACEMENT_REPORT_EVERY`] grains and at the end).
    Placing {
        /// Grains placed so far.
        placed: usize,
        /// Grains to place.
        total: usize,
    },
    /// The grains are placed; the engine builds its neighbour structures.
    Building {
        /// Grains placed.
        grains: usize,
    },
}

/// How often (in grains placed) the placement reports its progress.
pub const PLACEMENT_REPORT_EVERY: usize = 1 << 16;

/// Random sequential placement of non-overlapping grains at rest (PHYSICS.md §1.8), between
/// the pistons' t = 0 positions and clear of partitions, larger species first. Deterministic
/// for a given RNG. A gap of 0.1% of the contact distance is kept so no contact starts
/// pre-loaded.
pub fn random_placement(
    cfg: &SimConfig,
    walls: &Walls,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<GrainInit>, EngineError> {
    random_placement_reporting(cfg, walls, rng, &mut |_| {})
}

/// [`random_placement`], telling `progress` every [`PLACEMENT_REPORT_EVERY`] grains placed.
pub fn random_placement_reporting(
    cfg: &SimConfig,
    walls: &Walls,
    rng: &mut ChaCha8Rng,
    progress: &mut dyn FnMut(StartStage),
) -> Result<Vec<GrainInit>, EngineError> {
    const MAX_ATTEMPTS: usize = 20_000;
    let total = cfg.grain_count();
    let frame = walls.frame(0.0, 0.0);
    let r_max = cfg.max_radius_m();
    let (hx, hy) = (walls.half_x_m, walls.half_y_m);
    let (z_lo, z_hi) = (frame.z_bottom_m, frame.z_top_m);
    // Hash grid of cell size 2 R_max over the region.
    let volume = 4.0 * hx * hy * (z_hi - z_lo);
    let cell = (2.0 * r_max * 1.001).max((volume / (1u64 << 22) as f64).cbrt());
    let nx = ((2.0 * hx / cell).ceil() as usize).max(1);
    let ny = ((2.0 * hy / cell).ceil() as usize).max(1);
    let nz = (((z_hi - z_lo) / cell).ceil() as usize).max(1);
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nx * ny * nz];
    let coord = |p: &Vector3<f64>| {
        let c = |v: f64, lo: f64, n: usize| (((v - lo) / cell).floor().max(0.0) as usize).min(n - 1);
        (c(p.x, -hx, nx), c(p.y, -hy, ny), c(p.z, z_lo, nz))
    };
    let mut order: Vec<usize> = (0..cfg.species.len()).collect();
    order.sort_by(|&a, &b| cfg.species[b].radius_m.total_cmp(&cfg.species[a].radius_m).then(a.cmp(&b)));
    let mut placed: Vec<GrainInit> = Vec::with_capacity(total);
    for s in order {
        let r = cfg.species[s].radius_m;
        for _ in 0..cfg.species[s].count {
            let mut ok = false;
            for _attempt in 0..MAX_ATTEMPTS {
                let p = Vector3::new(
                    rng.random_range(-hx + r..hx - r),
                    rng.random_range(-hy + r..hy - r),
                    rng.random_range(z_lo + r..z_hi - r),
                );
                let clear_of_partitions = walls.partitions.iter().all(|pt| {
                    let n = match pt.axis {
                        PartitionAxis::X => p.x,
                        PartitionAxis::Y => p.y,
                    };
                    let dz = (p.z - p.z.clamp(pt.z_lo_m, pt.z_hi_m)).abs();
                    n * n + dz * dz > (r * 1.001).powi(2)
                });
                if !clear_of_partitions {
                    continue;
                }
                let (cx, cy, cz) = coord(&p);
                let mut free = true;
                'scan: for iz in cz.saturating_sub(1)..=(cz + 1).min(nz - 1) {
                    for iy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                        for ix in cx.saturating_sub(1)..=(cx + 1).min(nx - 1) {
                            for &j in &buckets[(iz * ny + iy) * nx + ix] {
                                let q = &placed[j as usize];
                                let rq = cfg.species[q.species as usize].radius_m;
                                if (q.pos - p).norm_squared() < ((r + rq) * 1.001).powi(2) {
                                    free = false;
                                    break 'scan;
                                }
                            }
                        }
                    }
                }
                if free {
                    buckets[(cz * ny + cy) * nx + cx].push(placed.len() as u32);
                    placed.push(GrainInit {
                        species: s as u8,
                        pos: p,
                        vel: Vector3::zeros(),
                        omega: Vector3::zeros(),
                    });
                    ok = true;
                    if placed.len().is_multiple_of(PLACEMENT_REPORT_EVERY) {
                        progress(StartStage::Placing { placed: placed.len(), total });
                    }
                    break;
                }
            }
            if !ok {
                return Err(EngineError::Placement { placed: placed.len(), total, attempts: MAX_ATTEMPTS });
            }
        }
    }
    progress(StartStage::Placing { placed: placed.len(), total });
    Ok(placed)
}
