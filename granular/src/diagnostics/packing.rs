//! Packing fractions and number densities (PHYSICS.md §4.1, A10).
//!
//! Piston cells use the largest accessible volume ℓx ℓy (L + 2A)
//! ([`PistonCell::max_volume_m3`]); the rigid Falcon cube uses L³
//! ([`RigidBox::volume_m3`]).

use super::geometry::{PistonCell, RigidBox};
use super::{require_positive, DiagnosticsError};
use std::f64::consts::PI;

/// Volume of a sphere of radius `radius_m`, v_g = (4/3)πR³ (m³) (PHYSICS.md §4.1).
pub fn grain_volume_m3(radius_m: f64) -> f64 {
    4.0 / 3.0 * PI * radius_m * radius_m * radius_m
}

/// Collision cross-section σ = π(2R)² of two equal spheres (m²)
/// (PHYSICS.md §4.1, §5.1).
pub fn collision_cross_section_m2(radius_m: f64) -> f64 {
    PI * 4.0 * radius_m * radius_m
}

/// Number density n_V = N/V (m⁻³) (PHYSICS.md §4.1).
pub fn number_density_per_m3(n_grains: usize, volume_m3: f64) -> Result<f64, DiagnosticsError> {
    Ok(n_grains as f64 / require_positive("volume_m3", volume_m3)?)
}

/// EPL12's identity φ = σ n_V R/3 with σ = π(2R)², which equals n_V v_g
/// (PHYSICS.md §4.1).
pub fn packing_fraction_from_number_density(number_density_per_m3: f64, radius_m: f64) -> f64 {
    collision_cross_section_m2(radius_m) * number_density_per_m3 * radius_m / 3.0
}

/// Sum of the grain volumes divided by `volume_m3` — the general
/// (bi-disperse) packing fraction (PHYSICS.md §4.1, A17). An empty slice
/// gives 0.
pub fn packing_fraction_of_grains(radii_m: &[f64], volume_m3: f64) -> Result<f64, DiagnosticsError> {
    let v = require_positive("volume_m3", volume_m3)?;
    let solid: f64 = radii_m.iter().map(|&r| grain_volume_m3(r)).sum();
    Ok(solid / v)
}

impl PistonCell {
    /// φ = N v_g / (ℓx ℓy (L + A_b + A_t)) for N equal grains (PHYSICS.md §4.1,
    /// PRE13 eq 5, A10).
    pub fn packing_fraction(&self, n_grains: usize, radius_m: f64) -> f64 {
        n_grains as f64 * grain_volume_m3(radius_m) / self.max_volume_m3()
    }

    /// Sum of grain volumes over ℓx ℓy (L + A_b + A_t) (bi-disperse φ,
    /// PHYSICS.md §4.1, A17).
    pub fn packing_fraction_of_grains(&self, radii_m: &[f64]) -> f64 {
        radii_m.iter().map(|&r| grain_volume_m3(r)).sum::<f64>() / self.max_volume_m3()
    }

    /// Number of equal grains of radius `radius_m` that gives packing fraction
    /// `phi` (the inverse of [`PistonCell::packing_fraction`], not rounded).
    pub fn grains_for_packing_fraction(&self, phi: f64, radius_m: f64) -> f64 {
        phi * self.max_volume_m3() / grain_volume_m3(radius_m)
    }
}

impl RigidBox {
    /// Falcon-cube packing fraction η = N v_g / L³ (PHYSICS.md §4.1; PRE11 writes
    /// it η = N (4π/3) (R/L)³).
    pub fn packing_fraction(&self, n_grains: usize, radius_m: f64) -> f64 {
        n_grains as f64 * grain_volume_m3(radius_m) / self.volume_m3()
    }

    /// Number of equal grains that gives packing fraction `eta` (not rounded).
    pub fn grains_for_packing_fraction(&self, eta: f64, radius_m: f64) -> f64 {
        eta * self.volume_m3() / grain_volume_m3(radius_m)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn falcon_packing_fractions() {
        // PHYSICS.md §4.1: R = 0.175 mm, L = 10 mm: N = 1420 → 0.032, 2840 → 0.064,
        // 4510 → 0.101, 6800 → 0.153 (3 significant figures).
        let b = RigidBox::default();
        for (n, eta) in [(1420, 0.0319), (2840, 0.0638), (4510, 0.1012), (6800, 0.1527)] {
            let got = b.packing_fraction(n, 0.175e-3);
            assert!((got - eta).abs() < 1e-4, "N = {n}: {got} vs {eta}");
        }
    }

    #[test]
    fn sigma_identity_equals_nv_vg() {
        // EPL12: φ = σ n_V R/3 (PHYSICS.md §4.1) must equal N v_g / V exactly.
        let cell = PistonCell::set_s();
        let n = 3250;
        let nv = number_density_per_m3(n, cell.max_volume_m3()).unwrap();
        let a = packing_fraction_from_number_density(nv, 0.5e-3);
        let b = cell.packing_fraction(n, 0.5e-3);
        assert!((a / b - 1.0).abs() < 1e-12);
        // Set S, N = 3250 → φ ≈ 0.0378 (PHYSICS.md §5.4 table).
        assert!((b - 0.0378).abs() < 1e-4);
    }

    #[test]
    fn bidisperse_sum() {
        let cell = PistonCell::set_s();
        let radii = [0.5e-3, 0.5e-3, 1.0e-3];
        let expected = (2.0 * grain_volume_m3(0.5e-3) + grain_volume_m3(1.0e-3)) / 4.5e-5;
        assert!((cell.packing_fraction_of_grains(&radii) / expected - 1.0).abs() < 1e-12);
        let general = packing_fraction_of_grains(&radii, cell.max_volume_m3()).unwrap();
        assert!((general / expected - 1.0).abs() < 1e-12);
        assert_eq!(packing_fraction_of_grains(&[], 1.0).unwrap(), 0.0);
        assert!(packing_fraction_of_grains(&radii, 0.0).is_err());
        assert!(number_density_per_m3(1, -1.0).is_err());
    }
}
