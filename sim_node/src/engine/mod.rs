//! The soft-sphere granular molecular-dynamics engine (PHYSICS.md §1), in stages:
//!
//! | module | what |
//! |---|---|
//! | [`config`] | cell, grains, material, integration settings; validation |
//! | [`particles`] | grain state; random non-overlapping placement |
//! | [`contact`] | spring–dashpot + regularised Coulomb law; parameters per contact type |
//! | [`walls`] | pistons and their drives, side walls, partitions, whole-box motion |
//! | [`neighbors`] | linked cells + Verlet lists |
//! | [`pipeline`] | the step: forces, integration, per-step wall data for sensors |
//! | [`presets`] | the thesis's cells |
//! | [`api`] | the [`Engine`] interface shared with the event-driven engine |

pub mod api;
pub mod config;
pub mod contact;
pub mod error;
pub mod neighbors;
pub mod particles;
pub mod pipeline;
pub mod presets;
pub mod walls;

pub use api::{build_engine, Engine, EngineKind};
pub use config::{
    CellConfig, CellMotion, Fidelity, GrainSpecies, IntegrationConfig, Integrator, Material, PartitionAxis,
    PartitionConfig, PistonConfig, SimConfig, Stiffness,
};
pub use contact::{ContactParams, ContactTable};
pub use error::{ConfigError, EngineError};
pub use particles::{GrainInit, Grains};
pub use pipeline::{AccelerationField, Counters, ImpactEvent, NoGravity, SoftSphereEngine, WallContact};
pub use presets::{BidisperseSetup, CellPreset};
pub use walls::{DriveSetting, Kinematics1d, PistonDrive, WallFrame, WallId, Walls};
