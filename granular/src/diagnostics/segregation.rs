//! Bi-disperse segregation measures (PHYSICS.md §4.9, A18, A19; EPJE-S).
//!
//! Per-species clustering uses two [`ks_uniform_1d`](super::ks_uniform_1d)
//! tests (small vs uniform, large vs uniform), each combined with the
//! one-granular-layer minimum of A18 through [`species_clustered`].

use super::geometry::ZRange;
use super::ks::KsResult;
use super::packing::grain_volume_m3;
use super::{require_positive, require_same_len, DiagnosticsError};
use nalgebra::Vector3;

/// Grains in one hexagonally packed layer across a `side_x_m × side_y_m`
/// cross-section, ℓxℓy/(2√3 R²) (PHYSICS.md A18): about 1040 for R = 0.5 mm
/// and 260 for R = 1 mm in the 30 mm cell.
pub fn one_layer_grain_count(side_x_m: f64, side_y_m: f64, radius_m: f64) -> Result<f64, DiagnosticsError> {
    let r = require_positive("radius_m", radius_m)?;
    Ok(require_positive("side_x_m", side_x_m)? * require_positive("side_y_m", side_y_m)?
        / (2.0 * 3_f64.sqrt() * r * r))
}

/// A species counts as clustered if its KS test rejects uniformity *and* its
/// cluster holds at least one granular layer (PHYSICS.md §4.9, A18).
pub fn species_clustered(ks: &KsResult, grains_in_cluster: usize, one_layer_count: f64) -> bool {
    ks.rejects && grains_in_cluster as f64 >= one_layer_count
}

/// Segregation regimes of EPJE-S Table 2 (PHYSICS.md §4.9). Stable codes 1–4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SegregationRegime {
    /// G: both species gas-like.
    Gas,
    /// CL: only the large species clusters.
    ClusterLarge,
    /// CS: only the small species clusters.
    ClusterSmall,
    /// CB: both species cluster.
    ClusterBoth,
}

impl SegregationRegime {
    /// Regime from whether each species is clustered (Table 2).
    pub fn from_species(small_clustered: bool, large_clustered: bool) -> Self {
        match (small_clustered, large_clustered) {
            (false, false) => Self::Gas,
            (false, true) => Self::ClusterLarge,
            (true, false) => Self::ClusterSmall,
            (true, true) => Self::ClusterBoth,
        }
    }

    /// Stable code: G = 1, CL = 2, CS = 3, CB = 4.
    pub fn code(self) -> u8 {
        match self {
            Self::Gas => 1,
            Self::ClusterLarge => 2,
            Self::ClusterSmall => 3,
            Self::ClusterBoth => 4,
        }
    }

    /// The thesis's label: "G", "CL", "CS" or "CB".
    pub fn label(self) -> &'static str {
        match self {
            Self::Gas => "G",
            Self::ClusterLarge => "CL",
            Self::ClusterSmall => "CS",
            Self::ClusterBoth => "CB",
        }
    }
}

/// Lacey-type segregation intensity (PHYSICS.md A19, implementer's choice):
/// split `z_range` (the constraint-free zone) into `bins` equal z-bins, let c_b
/// be the large-grain share of the solid volume in bin b and c̄ the share over
/// the whole range; I_s = √⟨(c_b − c̄)²⟩_b / √(c̄(1 − c̄)), averaged over bins
/// holding solids. 0 when mixed, 1 when fully segregated.
///
/// `is_large[i]` marks grain i as the large species. `Ok(None)` if no grain is
/// in range or only one species is; errors on length mismatch or `bins = 0`.
pub fn lacey_segregation_intensity(
    positions_m: &[Vector3<f64>],
    radii_m: &[f64],
    is_large: &[bool],
    z_range: ZRange,
    bins: usize,
) -> Result<Option<f64>, DiagnosticsError> {
    require_same_len("radii_m", radii_m.len(), positions_m.len())?;
    require_same_len("is_large", is_large.len(), positions_m.len())?;
    if bins == 0 {
        return Err(DiagnosticsError::InvalidParameter {
            name: "bins",
            value: 0.0,
            reason: "need at least one bin",
        });
    }
    let mut large = vec![0.0; bins];
    let mut total = vec![0.0; bins];
    for ((p, &r), &big) in positions_m.iter().zip(radii_m).zip(is_large) {
        if !(p.z.is_finite() && z_range.contains(p.z)) {
            continue;
        }
        let b = ((z_range.normalise(p.z) * bins as f64).floor().max(0.0) as usize).min(bins - 1);
        let v = grain_volume_m3(r);
        total[b] += v;
        if big {
            large[b] += v;
        }
    }
    let sum_total: f64 = total.iter().sum();
    let sum_large: f64 = large.iter().sum();
    if sum_total <= 0.0 {
        return Ok(None);
    }
    let c_bar = sum_large / sum_total;
    let spread = c_bar * (1.0 - c_bar);
    if spread <= 0.0 {
        return Ok(None);
    }
    let (mut acc, mut used) = (0.0, 0_usize);
    for (l, t) in large.iter().zip(&total) {
        if *t > 0.0 {
            let d = l / t - c_bar;
            acc += d * d;
            used += 1;
        }
    }
    Ok(Some((acc / used as f64).sqrt() / spread.sqrt()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn one_layer_counts_a18() {
        // PHYSICS.md A18: ≈ 1040 small (R = 0.5 mm) or 260 large (R = 1 mm), 30 mm cell.
        let small = one_layer_grain_count(0.03, 0.03, 0.5e-3).unwrap();
        let large = one_layer_grain_count(0.03, 0.03, 1.0e-3).unwrap();
        assert!((small - 1039.2).abs() < 0.1 && (large - 259.8).abs() < 0.1);
        assert!(one_layer_grain_count(0.03, 0.03, 0.0).is_err());
    }

    #[test]
    fn regime_table_2() {
        use SegregationRegime::*;
        assert_eq!(SegregationRegime::from_species(false, false), Gas);
        assert_eq!(SegregationRegime::from_species(false, true), ClusterLarge);
        assert_eq!(SegregationRegime::from_species(true, false), ClusterSmall);
        assert_eq!(SegregationRegime::from_species(true, true).label(), "CB");
        assert_eq!(ClusterLarge.code(), 2);
    }

    #[test]
    fn lacey_limits() {
        // Equal solid volumes: 10 large (R = 1 mm) and 80 small (R = 0.5 mm).
        let zone = ZRange::symmetric(0.015).unwrap();
        let mut pos = Vec::new();
        let mut radii = Vec::new();
        let mut big = Vec::new();
        // Segregated: large in the lower half, small in the upper half.
        for i in 0..10 {
            pos.push(Vector3::new(0.0, 0.0, -0.014 + 0.0013 * i as f64));
            radii.push(1e-3);
            big.push(true);
        }
        for i in 0..80 {
            pos.push(Vector3::new(0.0, 0.0, 0.0005 + 0.00017 * i as f64));
            radii.push(0.5e-3);
            big.push(false);
        }
        let s = lacey_segregation_intensity(&pos, &radii, &big, zone, 10).unwrap().unwrap();
        assert!((s - 1.0).abs() < 1e-12, "{s}");
        // Mixed: every bin holds 1 large and 8 small.
        let mut mixed = Vec::new();
        for b in 0..10 {
            let z = -0.0135 + 0.003 * b as f64;
            mixed.push(Vector3::new(0.0, 0.0, z));
            mixed.extend(std::iter::repeat_n(Vector3::new(0.0, 0.0, z + 0.001), 8));
        }
        let mut r2 = Vec::new();
        let mut b2 = Vec::new();
        for _ in 0..10 {
            r2.push(1e-3);
            b2.push(true);
            r2.extend(std::iter::repeat_n(0.5e-3, 8));
            b2.extend(std::iter::repeat_n(false, 8));
        }
        let m = lacey_segregation_intensity(&mixed, &r2, &b2, zone, 10).unwrap().unwrap();
        assert!(m.abs() < 1e-12, "{m}");
        // One species only: undefined.
        assert_eq!(
            lacey_segregation_intensity(&pos[..10], &radii[..10], &big[..10], zone, 10).unwrap(),
            None
        );
        assert!(lacey_segregation_intensity(&pos, &radii[..3], &big, zone, 10).is_err());
    }
}
