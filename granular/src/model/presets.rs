//! Named cells of the thesis (PHYSICS.md §2), each a ready [`SimConfig`].

use serde::{Deserialize, Serialize};

use super::config::{
    CellConfig, CellMotion, GrainSpecies, IntegrationConfig, Material, PartitionAxis, PartitionConfig,
    PistonConfig, SimConfig,
};

/// Bronze density (kg/m³), PHYSICS.md §2.11.
pub const BRONZE_DENSITY_KG_M3: f64 = 8000.0;
/// SpaceGrains cell: 30 × 30 mm cross-section, 60 mm long (§2.3, A20).
pub const SPACEGRAINS_WIDTH_M: f64 = 0.030;
/// SpaceGrains vessel length along z (m).
pub const SPACEGRAINS_LENGTH_M: f64 = 0.060;

/// Bi-disperse setups of EPJE-S Table 1 (§2.7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BidisperseSetup {
    /// Types 1 + 2: R = 0.5 mm, ρ = 2500 and 8000 kg/m³ (same size, mass ratio 3.2).
    A,
    /// Types 2 + 3: 0.5 mm/8000 and 1.0 mm/1000 (same mass, radius ratio 2).
    B,
    /// Types 2 + 4: 0.5 mm and 1.0 mm bronze (radius ratio 2, mass ratio 8).
    C,
}

/// The thesis's cells.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "preset")]
pub enum CellPreset {
    /// SpaceGrains main cell (§2.3): ℓ = 30 mm, vessel 60 mm, opposed pistons.
    SpaceGrainsMain {
        /// Grains.
        n: usize,
        /// Rest distance L (m); set S is 0.040.
        piston_gap_m: f64,
        /// Amplitude of both pistons (m); set S is 0.005.
        amplitude_m: f64,
        /// Frequency (Hz); 10 in EPL12.
        frequency_hz: f64,
        /// Grain radius (m); 0.5 mm in set S.
        radius_m: f64,
    },
    /// The 15 mm cell (§2.4): ℓ = 15 mm, A = 5 mm, f = 10 Hz, R = 0.5 mm.
    Cell15mm {
        /// Grains.
        n: usize,
        /// Rest distance L (m), 30–47.5 mm in EPL12.
        piston_gap_m: f64,
    },
    /// Maxwell-demon cell (§2.5): main cell with two orthogonal 30 mm partitions through the
    /// axis; L = 50 mm, A = 5 mm, f = 10 Hz, R = 0.5 mm.
    MaxwellDemon {
        /// Grains.
        n: usize,
    },
    /// Asymmetric driving (§2.6): ℓ = 15 mm, L = 50 mm, f = 5 Hz, N = 2000 by default; hot
    /// (bottom) amplitude A_h, cold (top) amplitude a·A_h, φ = π.
    Asymmetric {
        /// Grains.
        n: usize,
        /// Hot-plate amplitude A_h (m).
        hot_amplitude_m: f64,
        /// Amplitude ratio a = A_c/A_h in [0, 1].
        ratio: f64,
    },
    /// Bi-disperse segregation cell (§2.7): ℓ = 30, L = 40, A = 5 mm, f = 10 Hz, μ = 0.7.
    Bidisperse {
        /// Which pair of particle types.
        setup: BidisperseSetup,
        /// Grains of the small (or first) type.
        n_small: usize,
        /// Grains of the large (or second) type.
        n_large: usize,
    },
    /// Falcon replica (§2.2): rigid 10 mm cube moving as a whole, A = 2.5 mm, f = 30 Hz,
    /// R = 0.175 mm, μ = 0.2.
    FalconReplica {
        /// Grains (1420, 2840, 4510, 6800 in the thesis).
        n: usize,
    },
}

fn opposed(width_m: f64, gap_m: f64, amp_b: f64, amp_t: f64, f_hz: f64) -> CellConfig {
    CellConfig {
        width_x_m: width_m,
        width_y_m: width_m,
        vessel_height_m: SPACEGRAINS_LENGTH_M,
        piston_gap_m: gap_m,
        frequency_hz: f_hz,
        bottom: PistonConfig { amplitude_m: amp_b, phase_rad: 0.0 },
        top: PistonConfig { amplitude_m: amp_t, phase_rad: std::f64::consts::PI },
        motion: CellMotion::OpposedPistons,
        partitions: Vec::new(),
    }
}

fn bronze(n: usize, radius_m: f64) -> Vec<GrainSpecies> {
    vec![GrainSpecies { radius_m, density_kg_m3: BRONZE_DENSITY_KG_M3, count: n }]
}

impl CellPreset {
    /// Set S of EPL12 (ℓ = 30, A = 5, L = 40 mm, R = 0.5 mm, f = 10 Hz) with `n` grains.
    pub fn set_s(n: usize) -> Self {
        CellPreset::SpaceGrainsMain {
            n,
            piston_gap_m: 0.040,
            amplitude_m: 0.005,
            frequency_hz: 10.0,
            radius_m: 0.0005,
        }
    }

    /// The preset's stable name, as protocols spell it.
    pub fn name(&self) -> &'static str {
        match self {
            CellPreset::SpaceGrainsMain { .. } => "space_grains_main",
            CellPreset::Cell15mm { .. } => "cell15mm",
            CellPreset::MaxwellDemon { .. } => "maxwell_demon",
            CellPreset::Asymmetric { .. } => "asymmetric",
            CellPreset::Bidisperse { .. } => "bidisperse",
            CellPreset::FalconReplica { .. } => "falcon_replica",
        }
    }

    /// The configuration: ε = 0.9, k_n by rule 1, paper fidelity, seed 0.
    pub fn config(&self) -> SimConfig {
        let mut material = Material::default();
        let (cell, species) = match *self {
            CellPreset::SpaceGrainsMain { n, piston_gap_m, amplitude_m, frequency_hz, radius_m } => (
                opposed(SPACEGRAINS_WIDTH_M, piston_gap_m, amplitude_m, amplitude_m, frequency_hz),
                bronze(n, radius_m),
            ),
            CellPreset::Cell15mm { n, piston_gap_m } => {
                (opposed(0.015, piston_gap_m, 0.005, 0.005, 10.0), bronze(n, 0.0005))
            }
            CellPreset::MaxwellDemon { n } => {
                let mut c = opposed(SPACEGRAINS_WIDTH_M, 0.050, 0.005, 0.005, 10.0);
                c.partitions = vec![
                    PartitionConfig { normal_axis: PartitionAxis::X, height_m: 0.030, z_center_m: 0.0 },
                    PartitionConfig { normal_axis: PartitionAxis::Y, height_m: 0.030, z_center_m: 0.0 },
                ];
                (c, bronze(n, 0.0005))
            }
            CellPreset::Asymmetric { n, hot_amplitude_m, ratio } => {
                (opposed(0.015, 0.050, hot_amplitude_m, ratio * hot_amplitude_m, 5.0), bronze(n, 0.0005))
            }
            CellPreset::Bidisperse { setup, n_small, n_large } => {
                material.friction = 0.7;
                let (small, large) = match setup {
                    BidisperseSetup::A => ((0.0005, 2500.0), (0.0005, 8000.0)),
                    BidisperseSetup::B => ((0.0005, 8000.0), (0.0010, 1000.0)),
                    BidisperseSetup::C => ((0.0005, 8000.0), (0.0010, 8000.0)),
                };
                (
                    opposed(SPACEGRAINS_WIDTH_M, 0.040, 0.005, 0.005, 10.0),
                    vec![
                        GrainSpecies { radius_m: small.0, density_kg_m3: small.1, count: n_small },
                        GrainSpecies { radius_m: large.0, density_kg_m3: large.1, count: n_large },
                    ],
                )
            }
            CellPreset::FalconReplica { n } => (
                CellConfig {
                    width_x_m: 0.010,
                    width_y_m: 0.010,
                    vessel_height_m: 0.015,
                    piston_gap_m: 0.010,
                    frequency_hz: 30.0,
                    bottom: PistonConfig { amplitude_m: 0.0025, phase_rad: 0.0 },
                    top: PistonConfig { amplitude_m: 0.0025, phase_rad: 0.0 },
                    motion: CellMotion::WholeBox,
                    partitions: Vec::new(),
                },
                bronze(n, 0.000175),
            ),
        };
        SimConfig { cell, species, material, integration: IntegrationConfig::default(), seed: 0 }
    }
}
