//! Engine errors: a configuration that cannot work, and a run that went wrong.

use thiserror::Error;

/// A configuration field that cannot work, with its value and the limit it broke.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value}: {limit}")]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `material.restitution`.
    pub field: String,
    /// The offending value (or a count).
    pub value: f64,
    /// What the value must satisfy.
    pub limit: String,
}

impl ConfigError {
    /// Builds the error for `field`.
    pub fn new(field: &str, value: f64, limit: &str) -> Self {
        ConfigError { field: field.to_string(), value, limit: limit.to_string() }
    }
}

/// Why the engine could not be built or could not go on.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EngineError {
    /// The configuration was rejected before anything ran.
    #[error("invalid configuration: {0}")]
    Config(#[from] ConfigError),
    /// Random placement could not fit every grain.
    #[error(
        "could not place grain {placed} of {total} without overlap after {attempts} attempts: \
         the cell is too full for random placement"
    )]
    Placement {
        /// Grains placed so far.
        placed: usize,
        /// Grains asked for.
        total: usize,
        /// Attempts spent on the last grain.
        attempts: usize,
    },
    /// A given initial state does not match the configuration.
    #[error("initial state: {0}")]
    InitialState(String),
    /// A position, velocity or force became NaN or infinite.
    #[error("non-finite state at t = {t_s:.6e} s (step {step}), grain {grain}: the run is stopped")]
    NonFinite {
        /// Simulated time.
        t_s: f64,
        /// Step index.
        step: u64,
        /// First grain found with a non-finite value.
        grain: usize,
    },
    /// A grain got faster than any physical process here can make it.
    #[error(
        "energy runaway at t = {t_s:.6e} s (step {step}): a grain reached {speed_mps:.3} m/s \
         (limit {limit_mps:.3} m/s); dt is probably too large for the contact stiffness"
    )]
    EnergyRunaway {
        /// Simulated time.
        t_s: f64,
        /// Step index.
        step: u64,
        /// Largest grain speed found.
        speed_mps: f64,
        /// The limit.
        limit_mps: f64,
    },
    /// A grain left the cell.
    #[error("grain {grain} left the cell at t = {t_s:.6e} s (step {step}), position {position_m:?} m")]
    GrainEscaped {
        /// Simulated time.
        t_s: f64,
        /// Step index.
        step: u64,
        /// The grain.
        grain: usize,
        /// Where it was.
        position_m: [f64; 3],
    },
    /// The event-driven engine met a cascade of collisions that stops time from advancing
    /// (inelastic collapse beyond what the TC model absorbs).
    #[error(
        "inelastic collapse at t = {t_s:.9e} s: grain {grain} had {events} events within \
         {window_s:e} s of simulated time (limit {limit}); last partner: {partner}; the run is stopped"
    )]
    InelasticCollapse {
        /// Simulated time.
        t_s: f64,
        /// The grain that hit the limit.
        grain: usize,
        /// Its last collision partner: `grain <j>` or a wall name.
        partner: String,
        /// Events of that grain in the window.
        events: u64,
        /// Length of the counting window (s).
        window_s: f64,
        /// The limit.
        limit: u64,
    },
}
