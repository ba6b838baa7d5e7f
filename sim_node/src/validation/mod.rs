//! Validation against the thesis (PHYSICS.md §6): cases as data, a runner, a Markdown
//! report with PNG plots.
//!
//! | module | what |
//! |---|---|
//! | [`case`] | a validation case file: setup, quantity, thesis value, tolerance, source |
//! | [`measure`] | how each kind of case is measured (binary collision, constants, regimes, thresholds, …) |
//! | [`runner`] | runs cases, compares with the thesis, estimates the cost of the ones it skips |
//! | [`report`] | `report.md` with the results table |
//! | [`plots`] | the report's PNG figures (feature `plots`) |
//!
//! Cases live in `recordings/validation/*.toml`, one file per case. The run a case describes
//! ([`RunSetup`]) and the errors are [`crate::study`]'s, shared with the sweeps.

pub mod case;
pub mod measure;
#[cfg(feature = "plots")]
pub mod plots;
pub mod report;
pub mod runner;

pub use crate::study::setup::{CellKind, RunObservables, RunSetup};
pub use crate::study::StudyError;
pub use case::{Case, Expectation, Tolerance};
pub use measure::{Measurement, Series};
pub use runner::{CaseResult, CaseStatus, CheckResult, RunOptions};
