//! Parameter sweeps as the thesis maps its phase diagrams: a grid over (N, η, L, A, R, a, …)
//! or a bisection on N for a frontier, run in parallel on the local cores with one result
//! file per point (a killed sweep resumes where it stopped), or exported as a Slurm job
//! array plus a merge step.
//!
//! | module | what |
//! |---|---|
//! | [`grid`] | the sweep file, its points, the parallel resumable runner, the merge |
//! | [`bisect`] | bisection on N for the gas → cluster threshold |
//! | [`slurm`] | `sbatch` array script and merge job |

pub mod bisect;
pub mod grid;
pub mod slurm;

pub use bisect::{BisectOutcome, BisectSpec};
pub use grid::{load_point, merge, run_points, PointResult, SweepPoint, SweepSpec};
