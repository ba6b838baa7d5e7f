//! # granular — the SpaceGrains cell's granular physics
//!
//! The physics of E. Opsomer's thesis (Liège, 2015), restated in `PHYSICS.md`: bronze grains in
//! a cell driven by two pistons, with no IO, no transport and no file format. The twin
//! (`sim_node`) wraps it in an instrument; anything else (a notebook, a benchmark, another
//! simulator) can use it alone.
//!
//! | module | what |
//! |---|---|
//! | [`model`] | the cell, grains, walls, drives, contact law, presets; the [`Engine`] trait and the types both engines share |
//! | [`dem`] | the soft-sphere DEM engine, the thesis's model ([`SoftSphereEngine`]) |
//! | [`event`] | the event-driven hard-sphere engine, fast enough for real time ([`EventEngine`]) |
//! | [`diagnostics`] | the thesis's observables and analytic models (PHYSICS.md §4–5) |
//!
//! `dem` and `event` depend on `model` only; [`build_engine`] (here, at the root) picks one.
//!
//! # Example
//!
//! The SpaceGrains main cell (set S: 30 × 30 mm, L = 40 mm, A = 5 mm, f = 10 Hz) with 200
//! grains, stepped for 1 ms with the soft-sphere engine:
//!
//! ```
//! use granular::{build_engine, CellPreset, Engine, EngineKind};
//!
//! let config = CellPreset::set_s(200).config();
//! let mut engine = build_engine(EngineKind::Dem, config)?;
//! let steps = (1e-3 / engine.dt_s()).ceil() as u64;
//! engine.run_steps(steps)?;
//! assert!(engine.time_s() >= 1e-3);
//! assert_eq!(engine.grains().len(), 200);
//! // Every grain is still inside the cell, between the pistons.
//! let walls = engine.wall_frame();
//! assert!(engine.grains().pos.iter().all(|p| p.z > walls.z_bottom_m && p.z < walls.z_top_m));
//! # Ok::<(), granular::EngineError>(())
//! ```

#![warn(missing_docs)]

pub mod dem;
pub mod diagnostics;
pub mod event;
pub mod model;

pub use dem::SoftSphereEngine;
pub use event::EventEngine;
pub use model::{
    AccelerationField, BidisperseSetup, CellConfig, CellMotion, CellPreset, ConfigError, ContactParams,
    ContactTable, DriveSetting, Engine, EngineError, EngineKind, Fidelity, GrainInit, GrainSpecies, Grains,
    ImpactEvent, IntegrationConfig, Integrator, Kinematics1d, Material, NoGravity, PartitionAxis,
    PartitionConfig, PistonConfig, PistonDrive, SimConfig, StartStage, Stiffness, WallContact, WallFrame,
    WallId, Walls,
};

/// Builds the engine of `kind` for a configuration (random seeded placement).
///
/// # Errors
/// [`EngineError`] if the configuration is invalid or the grains cannot be placed.
pub fn build_engine(kind: EngineKind, config: SimConfig) -> Result<Box<dyn Engine>, EngineError> {
    build_engine_reporting(kind, config, &mut |_| {})
}

/// [`build_engine`], telling `progress` where the start is: the placement's progress, then
/// the engine's build. The same engine, bit for bit (the engines' `new` is this placement
/// followed by `from_grains`).
///
/// ```
/// use granular::{build_engine_reporting, CellPreset, EngineKind, StartStage};
///
/// let mut stages = Vec::new();
/// let engine = build_engine_reporting(EngineKind::Event, CellPreset::set_s(100).config(), &mut |s| stages.push(s))
///     .unwrap();
/// assert_eq!(stages, [StartStage::Placing { placed: 100, total: 100 }, StartStage::Building { grains: 100 }]);
/// assert_eq!(engine.grains().len(), 100);
/// ```
///
/// # Errors
/// [`EngineError`] if the configuration is invalid or the grains cannot be placed.
pub fn build_engine_reporting(
    kind: EngineKind,
    config: SimConfig,
    progress: &mut dyn FnMut(StartStage),
) -> Result<Box<dyn Engine>, EngineError> {
    let (_, init) = model::particles::seeded_start_reporting(&config, progress)?;
    progress(StartStage::Building { grains: init.len() });
    Ok(match kind {
        EngineKind::Dem => Box::new(SoftSphereEngine::from_grains(config, &init)?),
        EngineKind::Event => Box::new(EventEngine::from_grains(config, &init)?),
    })
}

/// Bytes per grain that [`memory_estimate_bytes`] allows for the engines' grain state and
/// neighbour structures: measured 260–390 (soft spheres, Verlet lists in a gas) and about 450
/// (event-driven, its calendar included) at N = 4000; a dense aggregate's lists hold more.
pub const ESTIMATE_BYTES_PER_GRAIN: u64 = 1024;

/// An estimate of the bytes an engine of `kind` will hold for `config` (grain state,
/// neighbour structures, the cell grid), from the configuration alone and without allocating:
/// what `sim_node check` compares with the machine before a run. It is meant to be above what
/// the engine holds (tested against the engines' `memory_bytes`), within a few times.
///
/// ```
/// use granular::{memory_estimate_bytes, CellPreset, EngineKind};
///
/// let cfg = CellPreset::set_s(4000).config();
/// let bytes = memory_estimate_bytes(EngineKind::Dem, &cfg);
/// assert!(bytes > 4000 * 260 && bytes < 64 << 20);
/// ```
pub fn memory_estimate_bytes(kind: EngineKind, config: &SimConfig) -> u64 {
    let n = config.grain_count() as u64;
    let (z_lo, z_hi) = config.cell.z_extent_m();
    let spans = [config.cell.width_x_m, config.cell.width_y_m, z_hi - z_lo];
    let r_max = config.max_radius_m();
    let cells = match kind {
        EngineKind::Dem => dem::grid_cells_estimate(spans, r_max),
        EngineKind::Event => event::grid_cells_estimate(spans, r_max),
    };
    n.saturating_mul(ESTIMATE_BYTES_PER_GRAIN).saturating_add(cells.saturating_mul(4))
}
