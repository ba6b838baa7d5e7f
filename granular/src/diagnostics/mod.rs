//! Diagnostics and analytic models of the thesis (PHYSICS.md §4–5).
//!
//! Every function here takes plain data — grain positions and velocities as
//! `&[nalgebra::Vector3<f64>]`, radii and masses as [`PerGrain`] (one value,
//! or a `&[f64]` per grain), and the small
//! geometry structs of [`geometry`] — so it can run on engine snapshots, on
//! recordings, or on synthetic configurations in tests. SI units throughout.
//!
//! | module | what it holds | PHYSICS.md |
//! |---|---|---|
//! | [`geometry`] | piston cell, rigid Falcon box, instantaneous cell extent, z ranges | §2.2–2.6, A9–A11 |
//! | [`packing`] | packing fractions, number density, φ = σ n_V R/3 | §4.1, A10 |
//! | [`ks`] | Kolmogorov distribution, T_z and T_xy tests | §4.2, A9 |
//! | [`regime`] | regimes I–IV and their classifier | §4.2 |
//! | [`neighbours`] | cell list for fixed-radius neighbour queries | A23 |
//! | [`cluster`] | cluster marking, local φ, caging, z_cl, e, σ_z | §4.3–4.5, §4.10, A12 |
//! | [`kinetics`] | granular temperatures, kinetic energy, velocity histograms, speed classes | §4.7–4.8 |
//! | [`compartments`] | Maxwell-cell quadrants, occupancy, escape counts, c_ij | §4.6, §5.5, A13 |
//! | [`models`] | Haff law, ξ(ε), r_0/R, φ_cage, φ*, δ, f(φ), N_c, z_cl*, ω_cl, Falcon frontiers | §5 |
//! | [`segregation`] | per-species regimes, one-layer minimum, Lacey index | §4.9, A18–A19 |
//!
//! Library code never panics on bad input: functions return
//! [`Result`]`<_, `[`DiagnosticsError`]`>` or [`Option`], and documented
//! finite values otherwise.

#![warn(missing_docs)]

pub mod cluster;
pub mod compartments;
pub mod geometry;
pub mod kinetics;
pub mod ks;
pub mod models;
pub mod neighbours;
pub mod packing;
pub mod regime;
pub mod segregation;

pub use cluster::{
    caging_summary, cluster_thickness_m, local_packing_fractions, mark_cluster, mark_cluster_from_seeds,
    median, median_z_m, z_standard_deviation_m, CagingSummary, ClusterConfig, ClusterMarking,
    LOCAL_PROBE_RADIUS_FACTOR, SIGNIFICANT_CAGED_FRACTION,
};
pub use compartments::{compartment_counts, Compartment, CompartmentTransitions, FluxAccumulator};
pub use geometry::{CellExtent, PistonCell, RigidBox, ZRange};
pub use kinetics::{
    granular_temperature_thesis_j, kinetic_energy_j, kinetic_temperature_j, speed_class_counts, Axis,
    Histogram, KineticEnergy, KineticTemperature, SpeedClass,
};
pub use ks::{
    kolmogorov_cdf, kolmogorov_quantile, kolmogorov_survival, ks_two_sample, ks_two_sample_xy, ks_uniform_1d,
    ks_uniform_z, KsConfig, KsResult, TwoSampleKs, CALIBRATED_CLASSES, K_0_01, K_0_05,
};
pub use models::{
    asymmetric_cluster_position_m, clustering_criterion_f, clustering_criterion_minimum,
    clustering_threshold, collect_and_collide_amplitude_m, mean_piston_distance_m, phi_star, xi,
    AsymmetricDrive, ClusterThreshold, FalconFrontierFit, HaffCooling, PHI_CAGE, PHI_RLP, R0_OVER_R,
    THESIS_RESTITUTION,
};
pub use neighbours::NeighbourGrid;
pub use packing::{
    collision_cross_section_m2, grain_volume_m3, number_density_per_m3, packing_fraction_from_number_density,
    packing_fraction_of_grains,
};
pub use regime::{central_density_ratio, classify_regime, Regime, RegimeConfig, RegimeReport};
pub use segregation::{
    lacey_segregation_intensity, one_layer_grain_count, species_clustered, SegregationRegime,
};

/// Why a diagnostic could not be computed (PHYSICS.md §4).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiagnosticsError {
    /// No sample fell where the diagnostic needs one (empty input or empty range).
    #[error("no samples to analyse: {what}")]
    Empty {
        /// What was empty.
        what: &'static str,
    },
    /// Two inputs that must be parallel arrays have different lengths.
    #[error("length mismatch: {what} has {found} entries, expected {expected}")]
    LengthMismatch {
        /// Which input.
        what: &'static str,
        /// Its length.
        found: usize,
        /// The length it should have.
        expected: usize,
    },
    /// A parameter is out of its valid range (non-finite, non-positive, …).
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name, with its unit.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What was expected.
        reason: &'static str,
    },
}

/// A per-grain quantity (radius in m, mass in kg, …) given either once for a
/// mono-disperse system or grain by grain (PHYSICS.md §1.1: grains are
/// monodisperse except in the segregation study).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PerGrain<'a> {
    /// The same value for every grain.
    Same(f64),
    /// One value per grain, parallel to the positions.
    Each(&'a [f64]),
}

impl PerGrain<'_> {
    /// Value for grain `i` (0 for an index past the end of `Each`; callers
    /// check lengths first with [`PerGrain::check_len`]).
    pub fn get(&self, i: usize) -> f64 {
        match self {
            PerGrain::Same(v) => *v,
            PerGrain::Each(s) => s.get(i).copied().unwrap_or(0.0),
        }
    }

    /// Largest value (the `Same` value, or the slice maximum; 0 for an empty slice).
    pub fn max(&self) -> f64 {
        match self {
            PerGrain::Same(v) => *v,
            PerGrain::Each(s) => s.iter().copied().fold(0.0, f64::max),
        }
    }

    /// Check that an `Each` slice has `n` entries.
    pub fn check_len(&self, what: &'static str, n: usize) -> Result<(), DiagnosticsError> {
        match self {
            PerGrain::Same(_) => Ok(()),
            PerGrain::Each(s) => require_same_len(what, s.len(), n),
        }
    }

    /// Check that every value is finite and > 0.
    pub fn check_positive(&self, what: &'static str) -> Result<(), DiagnosticsError> {
        match self {
            PerGrain::Same(v) => require_positive(what, *v).map(|_| ()),
            PerGrain::Each(s) => s.iter().try_for_each(|&v| require_positive(what, v).map(|_| ())),
        }
    }
}

/// Check that `value` is finite and strictly positive.
pub(crate) fn require_positive(name: &'static str, value: f64) -> Result<f64, DiagnosticsError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DiagnosticsError::InvalidParameter { name, value, reason: "must be finite and > 0" })
    }
}

/// Check that `value` is finite and not negative.
pub(crate) fn require_non_negative(name: &'static str, value: f64) -> Result<f64, DiagnosticsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(DiagnosticsError::InvalidParameter { name, value, reason: "must be finite and >= 0" })
    }
}

/// Check that two parallel arrays have the same length.
pub(crate) fn require_same_len(
    what: &'static str,
    found: usize,
    expected: usize,
) -> Result<(), DiagnosticsError> {
    if found == expected {
        Ok(())
    } else {
        Err(DiagnosticsError::LengthMismatch { what, found, expected })
    }
}
