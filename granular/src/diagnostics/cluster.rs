//! Cluster marking, local packing fraction, caging, and cluster position and
//! size (PHYSICS.md §4.3–4.5, §4.10, A12).
//!
//! **Local packing fraction (A12).** The thesis uses Voronoi cells,
//! φ_ℓ = v_g/V_ℓ. This module uses the Voronoi-free estimate A12 allows for
//! monitoring: the solid volume fraction inside a probe sphere of radius
//! 3R_i centred on grain i,
//! φ_ℓ,i = Σ_j V(B(r_i, 3R_i) ∩ B(r_j, R_j)) / V_probe,
//! where each neighbour's contribution is the *exact* sphere–sphere lens
//! volume (partial overlaps counted properly; grain i itself counts fully).
//! Near the cell walls V_probe can be clipped to the part inside the cell (see
//! [`local_packing_fractions`]). Calibration: on the loosest cage (simple cubic
//! lattice of spacing √6 R, Voronoi φ = 0.2850) this estimator gives 0.286, so
//! the caging threshold 0.285 keeps its meaning; in a dilute random gas it is
//! biased upwards by the self term (≈ 1/27 + (19/27) φ).

use super::geometry::CellExtent;
use super::models::PHI_CAGE;
use super::neighbours::NeighbourGrid;
use super::packing::grain_volume_m3;
use super::{DiagnosticsError, PerGrain};
use nalgebra::Vector3;
use std::collections::VecDeque;
use std::f64::consts::PI;

/// Probe-sphere radius of the local packing fraction, in grain radii (A12).
pub const LOCAL_PROBE_RADIUS_FACTOR: f64 = 3.0;

/// "Significant" number of caged grains: at least this fraction of N (A12).
pub const SIGNIFICANT_CAGED_FRACTION: f64 = 0.01;

/// Settings of the proximity rule (PHYSICS.md §4.3, A12). `Default`:
/// neighbours closer than 2.5 R, seed = grains within 5 R of the centre of mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterConfig {
    /// Two grains are neighbours if their centre distance is below this
    /// factor × the mean of their radii (2.5 in the thesis).
    pub neighbour_factor: f64,
    /// Seed grains lie within this factor × their radius of the centre of mass (5, A12).
    pub seed_factor: f64,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self { neighbour_factor: 2.5, seed_factor: 5.0 }
    }
}

/// Result of the proximity rule (PHYSICS.md §4.3).
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterMarking {
    /// `in_cluster[i]`: grain i belongs to the central cluster.
    pub in_cluster: Vec<bool>,
    /// Number of grains in the cluster, N_cl.
    pub size: usize,
    /// Number of seed grains the growth started from.
    pub seeds: usize,
}

impl ClusterMarking {
    /// N_cl / N (0 for an empty system).
    pub fn fraction(&self) -> f64 {
        if self.in_cluster.is_empty() {
            0.0
        } else {
            self.size as f64 / self.in_cluster.len() as f64
        }
    }
}

fn check_inputs(positions_m: &[Vector3<f64>], radii_m: PerGrain<'_>) -> Result<(), DiagnosticsError> {
    radii_m.check_len("radii_m", positions_m.len())?;
    radii_m.check_positive("radii_m")
}

/// Volume-weighted centre of mass (equal to the mass-weighted one when all
/// grains share a density). `None` if there are no finite positions.
fn centre_of_volume(positions_m: &[Vector3<f64>], radii_m: PerGrain<'_>) -> Option<Vector3<f64>> {
    let mut sum = Vector3::zeros();
    let mut w = 0.0;
    for (i, p) in positions_m.iter().enumerate() {
        if p.iter().all(|c| c.is_finite()) {
            let r = radii_m.get(i);
            let v = r * r * r;
            sum += p * v;
            w += v;
        }
    }
    (w > 0.0).then(|| sum / w)
}

/// The central cluster by the proximity rule (PHYSICS.md §4.3, A12): seed
/// with the grains within `seed_factor`·R_i of the (volume-weighted) centre of
/// mass, then add neighbours (distance < `neighbour_factor`·(R_i + R_j)/2)
/// until none is left. Uses a cell list, so it is O(N).
pub fn mark_cluster(
    positions_m: &[Vector3<f64>],
    radii_m: PerGrain<'_>,
    config: &ClusterConfig,
) -> Result<ClusterMarking, DiagnosticsError> {
    check_inputs(positions_m, radii_m)?;
    let Some(com) = centre_of_volume(positions_m, radii_m) else {
        return Ok(ClusterMarking { in_cluster: vec![false; positions_m.len()], size: 0, seeds: 0 });
    };
    let seeds: Vec<usize> = positions_m
        .iter()
        .enumerate()
        .filter(|(i, p)| (*p - com).norm() < config.seed_factor * radii_m.get(*i))
        .map(|(i, _)| i)
        .collect();
    mark_cluster_from_seeds(positions_m, radii_m, &seeds, config)
}

/// Grow a cluster from given seed grains with the proximity rule of
/// [`mark_cluster`] (PHYSICS.md §4.3) — for clusters away from the centre of
/// mass (Maxwell compartments, asymmetric driving). Out-of-range seed indices
/// are ignored.
pub fn mark_cluster_from_seeds(
    positions_m: &[Vector3<f64>],
    radii_m: PerGrain<'_>,
    seeds: &[usize],
    config: &ClusterConfig,
) -> Result<ClusterMarking, DiagnosticsError> {
    check_inputs(positions_m, radii_m)?;
    let n = positions_m.len();
    let mut in_cluster = vec![false; n];
    let max_r = radii_m.max();
    let reach = config.neighbour_factor * max_r;
    let Some(grid) = NeighbourGrid::new(positions_m, reach) else {
        return Err(DiagnosticsError::InvalidParameter {
            name: "neighbour_factor",
            value: config.neighbour_factor,
            reason: "must be finite and > 0",
        });
    };
    let mut queue = VecDeque::new();
    let mut seed_count = 0;
    for &s in seeds {
        if s < n && !in_cluster[s] && positions_m[s].iter().all(|c| c.is_finite()) {
            in_cluster[s] = true;
            seed_count += 1;
            queue.push_back(s);
        }
    }
    let mut size = seed_count;
    while let Some(i) = queue.pop_front() {
        let ri = radii_m.get(i);
        let search = 0.5 * config.neighbour_factor * (ri + max_r);
        grid.for_each_within(positions_m, &positions_m[i], search, |j, d2| {
            if !in_cluster[j] {
                let cut = 0.5 * config.neighbour_factor * (ri + radii_m.get(j));
                if d2 < cut * cut {
                    in_cluster[j] = true;
                    size += 1;
                    queue.push_back(j);
                }
            }
        });
    }
    Ok(ClusterMarking { in_cluster, size, seeds: seed_count })
}

/// Volume of the intersection of two spheres of radii `a` and `b` whose
/// centres are `d` apart (the lens formula).
pub(crate) fn sphere_intersection_volume(a: f64, b: f64, d: f64) -> f64 {
    if d >= a + b {
        return 0.0;
    }
    if d <= (a - b).abs() {
        let r = a.min(b);
        return 4.0 / 3.0 * PI * r * r * r;
    }
    let s = a + b - d;
    PI * s * s * (d * d + 2.0 * d * (a + b) - 3.0 * (a - b) * (a - b)) / (12.0 * d)
}

/// Fraction of a sphere of radius `a` lying on the inner side of a plane at
/// signed distance `s` from its centre (s ≥ 0 inside; clamped to s ≥ 0).
fn inside_fraction_one_plane(a: f64, s: f64) -> f64 {
    let s = s.max(0.0);
    if s >= a {
        return 1.0;
    }
    let h = a - s;
    let cap = PI * h * h * (3.0 * a - h) / 3.0;
    1.0 - cap / (4.0 / 3.0 * PI * a * a * a)
}

/// Local packing fraction of every grain: the solid fraction of a probe sphere
/// of radius 3R_i around grain i, with exact lens volumes for partial
/// overlaps (module docs; PHYSICS.md §4.4, A12).
///
/// With `extent` given, the probe volume is reduced to its part inside the
/// cell, approximated as the product over x, y, z of the fraction inside each
/// axis' slab (exact next to one wall, at an edge and at a corner when the
/// centre is on the walls; within a few per cent elsewhere). Without it, grains
/// within 3R of a wall read low, like unclipped Voronoi cells.
///
/// Non-finite positions get φ_ℓ = 0. O(N) with a cell list.
pub fn local_packing_fractions(
    positions_m: &[Vector3<f64>],
    radii_m: PerGrain<'_>,
    extent: Option<&CellExtent>,
) -> Result<Vec<f64>, DiagnosticsError> {
    check_inputs(positions_m, radii_m)?;
    if positions_m.is_empty() {
        return Ok(Vec::new());
    }
    let max_r = radii_m.max();
    let grid_size = (LOCAL_PROBE_RADIUS_FACTOR + 1.0) * max_r;
    let Some(grid) = NeighbourGrid::new(positions_m, grid_size) else {
        return Err(DiagnosticsError::InvalidParameter {
            name: "radii_m",
            value: max_r,
            reason: "must be finite and > 0",
        });
    };
    let phi = positions_m
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if !p.iter().all(|c| c.is_finite()) {
                return 0.0;
            }
            let a = LOCAL_PROBE_RADIUS_FACTOR * radii_m.get(i);
            let mut solid = 0.0;
            grid.for_each_within(positions_m, p, a + max_r, |j, d2| {
                solid += sphere_intersection_volume(a, radii_m.get(j), d2.sqrt());
            });
            let mut probe = grain_volume_m3(a);
            if let Some(e) = extent {
                let s = e.face_distances_m(p);
                for axis in 0..3 {
                    let f = inside_fraction_one_plane(a, s[2 * axis])
                        + inside_fraction_one_plane(a, s[2 * axis + 1])
                        - 1.0;
                    probe *= f.max(0.0);
                }
            }
            if probe > 0.0 {
                solid / probe
            } else {
                0.0
            }
        })
        .collect();
    Ok(phi)
}

/// Count of caged grains (PHYSICS.md §4.4, A12).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CagingSummary {
    /// Grains with φ_ℓ > φ_cage = 0.285.
    pub caged: usize,
    /// Grains considered, N.
    pub n: usize,
    /// `caged ≥ 1 % of N` and at least one grain caged (A12).
    pub significant: bool,
}

/// Count grains with local packing fraction above φ_cage = 0.285 and say
/// whether that count is significant (≥ 1 % of N, A12) (PHYSICS.md §4.4).
pub fn caging_summary(local_phi: &[f64]) -> CagingSummary {
    let caged = local_phi.iter().filter(|&&p| p > PHI_CAGE).count();
    let n = local_phi.len();
    CagingSummary {
        caged,
        n,
        significant: caged > 0 && caged as f64 >= SIGNIFICANT_CAGED_FRACTION * n as f64,
    }
}

/// Median of the finite values (mean of the two middle ones for an even
/// count); `None` if there are none.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) })
}

/// Cluster position z_cl = median of the grains' z (m) (PHYSICS.md §4.5,
/// EPJE-T). Positive towards the top (cold) plate in the twin's frame; flip
/// the sign if the hot plate is on top. `None` for no finite position.
pub fn median_z_m(positions_m: &[Vector3<f64>]) -> Option<f64> {
    let z: Vec<f64> = positions_m.iter().map(|p| p.z).collect();
    median(&z)
}

/// Cluster thickness e: the largest z distance between two grains whose
/// local packing fraction is ≥ `phi_threshold` (0.285 in EPJE-T) (m)
/// (PHYSICS.md §4.5). `Ok(None)` if no grain reaches the threshold; errors if
/// the slices differ in length.
pub fn cluster_thickness_m(
    positions_m: &[Vector3<f64>],
    local_phi: &[f64],
    phi_threshold: f64,
) -> Result<Option<f64>, DiagnosticsError> {
    super::require_same_len("local_phi", local_phi.len(), positions_m.len())?;
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (p, &phi) in positions_m.iter().zip(local_phi) {
        if phi >= phi_threshold && p.z.is_finite() {
            lo = lo.min(p.z);
            hi = hi.max(p.z);
        }
    }
    Ok((hi >= lo).then_some(hi - lo))
}

/// Standard deviation σ_z of the z positions (population form, m), a cluster
/// width measure (PHYSICS.md §4.10, JPCS11 §4.1). `None` for no finite position.
pub fn z_standard_deviation_m(positions_m: &[Vector3<f64>]) -> Option<f64> {
    let z: Vec<f64> = positions_m.iter().map(|p| p.z).filter(|z| z.is_finite()).collect();
    if z.is_empty() {
        return None;
    }
    let n = z.len() as f64;
    let mean = z.iter().sum::<f64>() / n;
    let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    Some(var.sqrt())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::diagnostics::geometry::PistonCell;
    use crate::diagnostics::packing::grain_volume_m3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::time::Instant;

    const R: f64 = 0.5e-3;

    fn cubic_lattice(n_side: usize, spacing: f64) -> Vec<Vector3<f64>> {
        let off = 0.5 * (n_side as f64 - 1.0) * spacing;
        let mut v = Vec::new();
        for i in 0..n_side {
            for j in 0..n_side {
                for k in 0..n_side {
                    v.push(Vector3::new(
                        i as f64 * spacing - off,
                        j as f64 * spacing - off,
                        k as f64 * spacing - off,
                    ));
                }
            }
        }
        v
    }

    #[test]
    fn lens_volume_limits() {
        let full = grain_volume_m3(1.0);
        assert_eq!(sphere_intersection_volume(3.0, 1.0, 4.0), 0.0);
        assert!((sphere_intersection_volume(3.0, 1.0, 1.5) - full).abs() < 1e-12);
        // Continuity at both ends of the partial range.
        assert!((sphere_intersection_volume(3.0, 1.0, 2.0 + 1e-9) - full).abs() < 1e-6);
        assert!(sphere_intersection_volume(3.0, 1.0, 4.0 - 1e-9) < 1e-9);
        // Two unit spheres at d = 1: V = 5π/12.
        assert!((sphere_intersection_volume(1.0, 1.0, 1.0) - 5.0 * PI / 12.0).abs() < 1e-12);
    }

    #[test]
    fn loosest_cage_reads_phi_cage() {
        // PHYSICS.md §4.4: simple cubic lattice of spacing √6 R has φ = 0.285; the 3R
        // probe estimator must read it within 0.005 on an interior grain.
        let pos = cubic_lattice(7, 6_f64.sqrt() * R);
        let phi = local_packing_fractions(&pos, PerGrain::Same(R), None).unwrap();
        let centre = 3 * 49 + 3 * 7 + 3;
        assert!(pos[centre].norm() < 1e-12);
        assert!((phi[centre] - 0.285).abs() < 0.005, "{}", phi[centre]);
    }

    #[test]
    fn wall_clipping_matches_clipped_voronoi() {
        // Cage lattice (spacing s = √6 R) resting on a wall: the bottom layer touches the
        // wall plane z = z_min − R. Its clipped Voronoi cell is s²(s/2 + R), so
        // φ_Voronoi = (4π/3)R³/(s²(s/2 + R)) = 0.3138. The clipped probe must read that
        // within 0.01; the unclipped one reads low (≈ 0.234).
        let s = 6_f64.sqrt() * R;
        let pos = cubic_lattice(9, s);
        let zmin = pos.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let h = 4.0 * s;
        let extent = CellExtent::new(h + 0.1, h + 0.1, zmin - R, 1.0).unwrap();
        let phi = local_packing_fractions(&pos, PerGrain::Same(R), Some(&extent)).unwrap();
        let unclipped = local_packing_fractions(&pos, PerGrain::Same(R), None).unwrap();
        let i = pos
            .iter()
            .position(|p| p.x.abs() < 1e-12 && p.y.abs() < 1e-12 && (p.z - zmin).abs() < 1e-12)
            .unwrap();
        let voronoi = grain_volume_m3(R) / (s * s * (0.5 * s + R));
        assert!((voronoi - 0.3138).abs() < 1e-4);
        assert!((phi[i] - voronoi).abs() < 0.01, "clipped {}", phi[i]);
        assert!((unclipped[i] - 0.234).abs() < 0.005, "unclipped {}", unclipped[i]);
    }

    #[test]
    fn cluster_marking_and_caging() {
        // A dense lattice blob at the centre plus a dilute gas around it.
        let mut pos = cubic_lattice(10, 2.2 * R);
        let blob = pos.len();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        while pos.len() < blob + 300 {
            let p = Vector3::new(
                rng.random_range(-0.015..0.015),
                rng.random_range(-0.015..0.015),
                rng.random_range(-0.02..0.02),
            );
            if p.abs().max() > 0.008 {
                pos.push(p);
            }
        }
        let m = mark_cluster(&pos, PerGrain::Same(R), &ClusterConfig::default()).unwrap();
        assert!(m.in_cluster[..blob].iter().all(|&b| b));
        // The gas starts 3 mm from the blob surface, beyond the 2.5 R = 1.25 mm reach.
        assert_eq!(m.size, blob);
        assert!(m.seeds > 0);
        let phi = local_packing_fractions(&pos, PerGrain::Same(R), None).unwrap();
        let c = caging_summary(&phi);
        assert!(c.significant && c.caged > 300, "{c:?}");
        // e from caged grains: the blob spans 9 × 2.2 R in z.
        let e = cluster_thickness_m(&pos, &phi, PHI_CAGE).unwrap().unwrap();
        assert!(e <= 9.0 * 2.2 * R + 1e-12 && e > 6.0 * 2.2 * R, "{e}");
    }

    #[test]
    fn gas_has_no_significant_caging() {
        // Set S at N = 1000 (φ ≈ 0.012): no grain should be caged.
        let cell = PistonCell::set_s();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let pos: Vec<Vector3<f64>> = (0..1000)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.0145..0.0145),
                    rng.random_range(-0.0145..0.0145),
                    rng.random_range(-0.0245..0.0245),
                )
            })
            .collect();
        assert!(cell.packing_fraction(1000, R) < 0.013);
        let phi = local_packing_fractions(&pos, PerGrain::Same(R), None).unwrap();
        let c = caging_summary(&phi);
        assert!(!c.significant, "{c:?}");
    }

    #[test]
    fn ten_thousand_grains_are_fast() {
        // 10^4 grains in set S: marking + local φ well under a second (optimised test build).
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let pos: Vec<Vector3<f64>> = (0..10_000)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.0145..0.0145),
                    rng.random_range(-0.0145..0.0145),
                    rng.random_range(-0.005..0.005),
                )
            })
            .collect();
        let t = Instant::now();
        let m = mark_cluster(&pos, PerGrain::Same(R), &ClusterConfig::default()).unwrap();
        let phi = local_packing_fractions(&pos, PerGrain::Same(R), None).unwrap();
        assert_eq!(phi.len(), 10_000);
        assert!(m.size > 0);
        assert!(t.elapsed().as_secs_f64() < 2.0, "{:?}", t.elapsed());
    }

    #[test]
    fn median_thickness_sigma_known_data() {
        let pos: Vec<Vector3<f64>> =
            [-3.0, -1.0, 0.5, 2.0, 10.0].iter().map(|&z| Vector3::new(0.0, 0.0, z)).collect();
        assert_eq!(median_z_m(&pos), Some(0.5));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[f64::NAN]), None);
        let phi = [0.1, 0.3, 0.285, 0.4, 0.2];
        // Grains 1–3 reach 0.285: e = 2.0 − (−1.0) = 3.0.
        assert_eq!(cluster_thickness_m(&pos, &phi, 0.285).unwrap(), Some(3.0));
        assert_eq!(cluster_thickness_m(&pos, &phi, 0.9).unwrap(), None);
        assert!(cluster_thickness_m(&pos, &phi[..2], 0.285).is_err());
        // σ_z of {−3, −1, 0.5, 2, 10}: mean 1.7, population variance 19.96.
        let s = z_standard_deviation_m(&pos).unwrap();
        assert!((s - 19.96_f64.sqrt()).abs() < 1e-12);
        assert_eq!(z_standard_deviation_m(&[]), None);
    }

    #[test]
    fn empty_and_mismatched_inputs() {
        let m = mark_cluster(&[], PerGrain::Same(R), &ClusterConfig::default()).unwrap();
        assert_eq!(m.size, 0);
        assert_eq!(m.fraction(), 0.0);
        let pos = [Vector3::zeros(); 3];
        assert!(mark_cluster(&pos, PerGrain::Each(&[R]), &ClusterConfig::default()).is_err());
        assert!(local_packing_fractions(&pos, PerGrain::Same(-R), None).is_err());
        assert!(local_packing_fractions(&[], PerGrain::Same(R), None).unwrap().is_empty());
        assert!(!caging_summary(&[]).significant);
    }
}
