//! Phase labels of a built timeline, for protocol events.

use serde::{Deserialize, Serialize};

/// Labels of the profile's phases, for protocol events.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FlightPhase {
    /// Level flight or rest at 1 g.
    #[serde(rename = "1g")]
    OneG,
    /// Parabolic-flight pull-up (hypergravity before injection).
    #[serde(rename = "pull-up")]
    PullUp,
    /// Microgravity (also the whole of `None` and `Iss`).
    #[serde(rename = "microgravity")]
    Microgravity,
    /// Parabolic-flight pull-out (hypergravity after the parabola).
    #[serde(rename = "pull-out")]
    PullOut,
    /// Drop-tower deceleration.
    #[serde(rename = "deceleration")]
    Deceleration,
    /// A constant field.
    #[serde(rename = "steady")]
    Steady,
    /// Inside a CSV record.
    #[serde(rename = "recorded")]
    Recorded,
    /// Outside the profile's modelled span, last value held (CSV, after a sounding rocket's
    /// microgravity phase).
    #[serde(rename = "held")]
    Held,
}

impl FlightPhase {
    /// The label: `1g`, `pull-up`, `microgravity`, `pull-out`, `deceleration`, `steady`,
    /// `recorded`, `held`.
    pub fn label(self) -> &'static str {
        match self {
            FlightPhase::OneG => "1g",
            FlightPhase::PullUp => "pull-up",
            FlightPhase::Microgravity => "microgravity",
            FlightPhase::PullOut => "pull-out",
            FlightPhase::Deceleration => "deceleration",
            FlightPhase::Steady => "steady",
            FlightPhase::Recorded => "recorded",
            FlightPhase::Held => "held",
        }
    }
}

/// One phase of a built timeline, `[start_s, end_s)`; the last one of a profile is open-ended
/// (`end_s = +∞`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseSegment {
    /// The phase.
    pub phase: FlightPhase,
    /// Parabola number (0-based) for pull-up, microgravity and pull-out of a parabolic flight;
    /// 0 otherwise.
    pub parabola: u32,
    /// Start (s, simulated time).
    pub start_s: f64,
    /// End (s); +∞ for the last segment.
    pub end_s: f64,
}
