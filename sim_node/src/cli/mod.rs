//! The `sim_node` command's parts beyond `run`: the bus options' transports and the
//! `validate` / `sweep` subcommands. Argument parsing and console output only; the work is in
//! the library.

pub mod startup;
pub mod studies;
pub mod transports;
