//! The instrument around the engine (PHYSICS.md §3): the drive and its telecommands, the
//! piston-shaft accelerometers, the wall impact-force sensors, two synthetic high-speed
//! cameras, gravity profiles, and the thesis's diagnostics as science telemetry. Outputs
//! are plain Rust values; [`crate::record`] maps them to ROS messages.
//!
//! | module | what |
//! |---|---|
//! | [`assembly`] | [`Instrument`]: the engine and the components below, serviced step by step |
//! | [`drive`] | the drive's command model: validation, ramps, queue ([`drive::validate`]) |
//! | [`accelerometers`] | the piston-shaft accelerometers |
//! | [`force_sensors`] | the wall impact-force sensors |
//! | [`pistons`] | the pistons' state: kinematics, grain force, injected power |
//! | [`camera`] | the two synthetic cameras: scene, projection, renderer |
//! | [`gravity`] | gravity profiles (parabolic flight, ISS g-jitter, …) |
//! | [`science`] | science telemetry: the thesis's diagnostics on the live state |
//! | [`streams`] | housekeeping streams: clock, gravity, drive state, grains, cameras, health |
//! | [`output`] | what the instrument emits ([`Output`]) and where ([`OutputSink`]) |
//! | `schedule` | when a stream is due, in whole engine steps |
//!
//! Each component owns its schedule; [`Instrument`] calls them in a fixed order at each
//! service point, so the outputs and the sensor noise are the same on every run.

pub mod accelerometers;
pub mod assembly;
pub mod camera;
pub mod drive;
pub mod force_sensors;
pub mod gravity;
pub mod output;
pub mod pistons;
mod schedule;
pub mod science;
pub mod streams;

pub use accelerometers::{injected_power_w, AccelerometerConfig};
pub(crate) use assembly::Tick;
pub use assembly::{Instrument, InstrumentConfig, InstrumentError};
pub use force_sensors::ForceSensorConfig;
pub use output::{Output, OutputSink, Piston, PistonDriveState, SampleSource};
pub use streams::StreamRates;
