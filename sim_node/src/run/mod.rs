//! The protocol run as a library: what `sim_node run` does, in pieces that the CLI, the tests
//! and other tools call.
//!
//! | module | what |
//! |---|---|
//! | [`plan`] | a checked protocol plus the command line's choices: engine, pace, config, gravity, instrument, topics, metadata ([`RunPlan`]); what `check` checks |
//! | [`budget`] | the memory, disk and wall time a run will take, estimated before anything is allocated, and the machine's ([`Estimate`], [`Machine`]); what `check` and `run` refuse |
//! | [`command`] | a protocol's own drive commands, and a refused one ([`RefusedCommand`]) |
//! | [`faults`] | the protocol's faults applied: sensor faults on the outputs, gravity faults on the field ([`faults::Faulting`], [`faults::FaultedGravity`]) |
//! | [`observe`] | the observations the protocol's checks read, collected by their own sink |
//! | [`stepping`] | the run loop: commands, bus, chunks, pacing ([`execute`], [`RunOutcome`]) |
//! | [`report`] | the JSON run report and the checks' protocol events |
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! use sim_node::protocol::Protocol;
//! use sim_node::run::{RunOptions, RunPlan};
//!
//! let protocol = Protocol::load("recordings/protocols/quick-start.toml")?;
//! let plan = RunPlan::new(protocol, &RunOptions::default())?;
//! let engine = plan.build_engine()?; // places the grains: what `check` also does
//! println!("{} grains, {} engine, {} s", plan.config.grain_count(), plan.engine.name(), plan.duration_s);
//! # let _ = engine;
//! # Ok(())
//! # }
//! ```

pub mod budget;
pub mod command;
pub mod faults;
pub mod observe;
pub mod plan;
pub mod report;
pub mod stepping;

pub use budget::{Estimate, Machine};
pub use command::{apply_scheduled, describe_command, describe_timeline, RefusedCommand};
pub use observe::Observing;
pub use plan::{RunOptions, RunPlan};
pub use report::{check_events, run_report};
pub use stepping::{execute, RunMonitor, RunOutcome};
