//! The cell and its grains, as both engines see them (PHYSICS.md §1–2): what a run is made
//! of, independent of how it is integrated.
//!
//! | module | what |
//! |---|---|
//! | [`config`] | cell, grains, material, integration settings; validation |
//! | [`presets`] | the thesis's cells |
//! | [`particles`] | grain state; random non-overlapping placement |
//! | [`contact`] | spring–dashpot + regularised Coulomb law; parameters per contact type |
//! | [`walls`] | pistons and their drives, side walls, partitions, whole-box motion |
//! | [`error`] | configuration and engine errors |
//! | [`interface`] | the [`Engine`] trait both engines implement, and the types they share (g(t), impacts, wall contacts) |

pub mod config;
pub mod contact;
pub mod error;
pub mod interface;
pub mod particles;
pub mod presets;
pub mod walls;

pub use config::{
    CellConfig, CellMotion, Fidelity, GrainSpecies, IntegrationConfig, Integrator, Material, PartitionAxis,
    PartitionConfig, PistonConfig, SimConfig, Stiffness,
};
pub use contact::{ContactParams, ContactTable};
pub use error::{ConfigError, EngineError};
pub use interface::{
    AccelerationField, Engine, EngineKind, ImpactEvent, NoGravity, WallContact, GRAVITY_SAMPLE_S,
    MAX_PENDING_IMPACTS,
};
pub use particles::{GrainInit, Grains, StartStage};
pub use presets::{BidisperseSetup, CellPreset};
pub use walls::{DriveSetting, Kinematics1d, PistonDrive, WallFrame, WallId, Walls};
