//! # sim_node — the SpaceGrains digital twin's simulation side
//!
//! The granular physics (the engines, presets and diagnostics) is the `granular` crate; this
//! crate is the twin around it.
//!
//! * [`instrument`]: the instrument around the engine: drive and its command model, sensors,
//!   cameras, gravity profiles, science telemetry.
//! * [`protocol`]: experiment protocols (TOML), checked, with their drive schedule.
//! * [`run`]: the protocol run's command path (a protocol's own commands, refusals).
//! * [`mission`]: mission time, the UTC epoch of simulated t = 0 (`--epoch`).
//! * [`record`]: the MCAP recording and the run report.
//! * [`bus`]: the node on a ROS 2 bus: outputs fanned out to MCAP and transports, drive
//!   commands from the bus, real-time pacing.
//! * [`study`]: what validation and sweeps share: one run's setup and observables, errors,
//!   atomic result files.
//! * [`validation`]: validation cases against the thesis, runner and report (PHYSICS.md §6).
//! * [`sweep`]: parameter grids and threshold bisections, resumable, exportable to Slurm.
//!
//! The physics knows nothing of ROS or of any transport: it is driven by plain Rust calls and
//! exposes plain Rust data.

pub mod bus;
pub mod instrument;
pub mod mission;
pub mod protocol;
pub mod record;
pub mod run;
pub mod study;
pub mod sweep;
pub mod validation;
