//! The four dynamical regimes and their classifier (PHYSICS.md §4.2; PRE11,
//! JPCS11).
//!
//! Order of the tests, applied by [`Regime::from_tests`]:
//! 1. **Bouncing aggregate (IV)** if the central class — the central 10 % of
//!    the analysed z range (A9) — holds less than half the density of a
//!    uniform distribution. Tested first because an aggregate piled against
//!    the driving walls also makes T_z reject, and would otherwise be called a
//!    cluster.
//! 2. **Gas (I)** if T_z accepts uniformity.
//! 3. **Partial cluster (II)** if T_z rejects and T_xy rejects (x and y
//!    distributions differ: a cluster pressed against one lateral wall).
//! 4. **Complete cluster (III)** otherwise (T_z rejects, T_xy accepts).
//!
//! The central-class ratio is noisy for small samples: pool snapshots so that
//! the central class expects at least a few tens of grains.

use super::geometry::{CellExtent, ZRange};
use super::ks::{ks_two_sample_xy, ks_uniform_z, KsConfig, KsResult};
use super::DiagnosticsError;
use nalgebra::Vector3;
use std::fmt;

/// Dynamical regime of a driven granular system (PHYSICS.md §4.2). The code is
/// stable for telemetry: 1–4 as the thesis's Roman numerals; 0 is left free to
/// mean "not computed".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Regime {
    /// I: granular gas, z uniform.
    Gas,
    /// II: partial cluster, pressed against a lateral wall, not filling the xy-plane.
    PartialCluster,
    /// III: complete cluster spanning the xy-plane.
    CompleteCluster,
    /// IV: bouncing aggregate, the grains move as one body against the walls.
    BouncingAggregate,
}

impl Regime {
    /// All regimes in code order.
    pub const ALL: [Regime; 4] =
        [Regime::Gas, Regime::PartialCluster, Regime::CompleteCluster, Regime::BouncingAggregate];

    /// Stable numeric code: I = 1, II = 2, III = 3, IV = 4.
    pub fn code(self) -> u8 {
        match self {
            Regime::Gas => 1,
            Regime::PartialCluster => 2,
            Regime::CompleteCluster => 3,
            Regime::BouncingAggregate => 4,
        }
    }

    /// The regime with this code, if any.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.code() == code)
    }

    /// Stable snake-case name, e.g. `"partial_cluster"`.
    pub fn name(self) -> &'static str {
        match self {
            Regime::Gas => "gas",
            Regime::PartialCluster => "partial_cluster",
            Regime::CompleteCluster => "complete_cluster",
            Regime::BouncingAggregate => "bouncing_aggregate",
        }
    }

    /// The thesis's Roman numeral, "I" to "IV".
    pub fn numeral(self) -> &'static str {
        match self {
            Regime::Gas => "I",
            Regime::PartialCluster => "II",
            Regime::CompleteCluster => "III",
            Regime::BouncingAggregate => "IV",
        }
    }

    /// Apply the documented order of tests (module docs) to test outcomes:
    /// whether T_z and T_xy reject, the central-class density ratio (central
    /// density over uniform density) and the aggregate cut (thesis: 0.5).
    pub fn from_tests(
        t_z_rejects: bool,
        t_xy_rejects: bool,
        central_density_ratio: f64,
        aggregate_density_ratio: f64,
    ) -> Self {
        if central_density_ratio < aggregate_density_ratio {
            Regime::BouncingAggregate
        } else if !t_z_rejects {
            Regime::Gas
        } else if t_xy_rejects {
            Regime::PartialCluster
        } else {
            Regime::CompleteCluster
        }
    }
}

impl fmt::Display for Regime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of the regime classifier (PHYSICS.md §4.2, A9). `Default`: k =
/// [`super::ks::CALIBRATED_CLASSES`] (313), α = 0.01 for both tests, central class = 10 % of the range, aggregate when
/// the central class holds less than half the uniform density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegimeConfig {
    /// Settings of T_z.
    pub t_z: KsConfig,
    /// Settings of T_xy.
    pub t_xy: KsConfig,
    /// Width of the central class as a fraction of the analysed z range (0, 1].
    pub central_fraction: f64,
    /// Regime IV when central density / uniform density is below this.
    pub aggregate_density_ratio: f64,
}

impl Default for RegimeConfig {
    fn default() -> Self {
        Self {
            t_z: KsConfig::default(),
            t_xy: KsConfig::default(),
            central_fraction: 0.1,
            aggregate_density_ratio: 0.5,
        }
    }
}

/// Everything the classifier computed (PHYSICS.md §4.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegimeReport {
    /// The regime.
    pub regime: Regime,
    /// z vs uniform on the analysed range.
    pub t_z: KsResult,
    /// x vs y over the cross-section.
    pub t_xy: KsResult,
    /// Density in the central class over the uniform density (1 for a uniform gas).
    pub central_density_ratio: f64,
}

/// Fraction of the in-range samples that fall in the central `central_fraction`
/// of `range`, divided by `central_fraction` — the central-class density
/// relative to uniform (PHYSICS.md §4.2, A9). Errors if no sample is in range
/// or the fraction is not in (0, 1].
pub fn central_density_ratio(
    z_m: &[f64],
    range: ZRange,
    central_fraction: f64,
) -> Result<f64, DiagnosticsError> {
    if !(central_fraction > 0.0 && central_fraction <= 1.0) {
        return Err(DiagnosticsError::InvalidParameter {
            name: "central_fraction",
            value: central_fraction,
            reason: "must satisfy 0 < fraction <= 1",
        });
    }
    let half = 0.5 * central_fraction * range.length_m();
    let (lo, hi) = (range.centre_m() - half, range.centre_m() + half);
    let mut n_in = 0_usize;
    let mut n_central = 0_usize;
    for &z in z_m.iter().filter(|z| z.is_finite() && range.contains(**z)) {
        n_in += 1;
        if z >= lo && z <= hi {
            n_central += 1;
        }
    }
    if n_in == 0 {
        return Err(DiagnosticsError::Empty { what: "samples inside the analysed z range" });
    }
    Ok(n_central as f64 / n_in as f64 / central_fraction)
}

/// Classify a (pooled) configuration: T_z on `z_range`, T_xy over `extent`'s
/// cross-section, the central-class ratio, then [`Regime::from_tests`]
/// (PHYSICS.md §4.2).
pub fn classify_regime(
    positions_m: &[Vector3<f64>],
    z_range: ZRange,
    extent: &CellExtent,
    config: &RegimeConfig,
) -> Result<RegimeReport, DiagnosticsError> {
    let t_z = ks_uniform_z(positions_m, z_range, &config.t_z)?;
    let t_xy = ks_two_sample_xy(positions_m, extent, &config.t_xy)?;
    let z: Vec<f64> = positions_m.iter().map(|p| p.z).collect();
    let ratio = central_density_ratio(&z, z_range, config.central_fraction)?;
    Ok(RegimeReport {
        regime: Regime::from_tests(t_z.rejects, t_xy.rejects, ratio, config.aggregate_density_ratio),
        t_z,
        t_xy,
        central_density_ratio: ratio,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::diagnostics::geometry::RigidBox;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Synthetic Falcon-box configurations (L = 10 mm, box frame), 4000 grains,
    /// 20 % (10 % for IV) uniform gas plus a dense part.
    fn synthetic(regime: Regime, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h = 0.0048;
        (0..4000)
            .map(|i| {
                let gas = match regime {
                    Regime::Gas => true,
                    Regime::BouncingAggregate => i % 10 == 0,
                    _ => i % 5 == 0,
                };
                let mut u = |a: f64, b: f64| rng.random_range(a..b);
                if gas {
                    return Vector3::new(u(-h, h), u(-h, h), u(-h, h));
                }
                match regime {
                    // Pressed against the x = +L/2 wall, central in z.
                    Regime::PartialCluster => Vector3::new(u(0.0025, h), u(-h, h), u(-0.0015, 0.0015)),
                    // A slab across the whole xy-plane.
                    Regime::CompleteCluster => Vector3::new(u(-h, h), u(-h, h), u(-0.0015, 0.0015)),
                    // Two dense layers against the driving walls.
                    _ => {
                        let z = u(0.0035, h);
                        let z = if i % 2 == 0 { z } else { -z };
                        Vector3::new(u(-h, h), u(-h, h), z)
                    }
                }
            })
            .collect()
    }

    #[test]
    fn classifier_recognises_all_four_regimes() {
        // PHYSICS.md §4.2 order of tests on synthetic configurations of each regime.
        let bx = RigidBox::default();
        let cfg = RegimeConfig::default();
        for (seed, expected) in Regime::ALL.into_iter().enumerate() {
            let pos = synthetic(expected, seed as u64 + 100);
            let rep = classify_regime(&pos, bx.ks_zone(), &bx.extent(), &cfg).unwrap();
            assert_eq!(
                rep.regime, expected,
                "T_z = {}, T_xy = {}, central = {}",
                rep.t_z.statistic, rep.t_xy.statistic, rep.central_density_ratio
            );
        }
    }

    #[test]
    fn codes_and_names_are_stable() {
        for r in Regime::ALL {
            assert_eq!(Regime::from_code(r.code()), Some(r));
        }
        assert_eq!(Regime::from_code(0), None);
        assert_eq!(Regime::BouncingAggregate.code(), 4);
        assert_eq!(Regime::PartialCluster.to_string(), "partial_cluster");
        assert_eq!(Regime::CompleteCluster.numeral(), "III");
    }

    #[test]
    fn central_ratio_uniform_is_one() {
        let z: Vec<f64> = (0..1000).map(|i| -1.0 + 2.0 * (i as f64 + 0.5) / 1000.0).collect();
        let r = central_density_ratio(&z, ZRange::symmetric(1.0).unwrap(), 0.1).unwrap();
        assert!((r - 1.0).abs() < 1e-9);
        assert!(central_density_ratio(&z, ZRange::symmetric(1.0).unwrap(), 0.0).is_err());
        assert!(central_density_ratio(&[], ZRange::symmetric(1.0).unwrap(), 0.1).is_err());
    }
}
