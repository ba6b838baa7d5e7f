//! Analytic models of the thesis (PHYSICS.md §5): Haff cooling, the
//! Fermi-box aggregate criterion, the EPL12 clustering criterion and its
//! threshold N_c, asymmetric-driving cluster position and frequency, and the
//! JPCS11 empirical frontiers of the Falcon cube.

use super::geometry::{PistonCell, RigidBox};
use super::packing::{collision_cross_section_m2, grain_volume_m3};
use super::{require_non_negative, require_positive, DiagnosticsError};
use std::f64::consts::PI;

/// Restitution coefficient of every production study, ε = 0.9 (PHYSICS.md §1.3).
pub const THESIS_RESTITUTION: f64 = 0.9;

/// Random loose packing fraction φ_rlp = 0.59 (PHYSICS.md §4.1, §5.2; PRE11 eq 7).
pub const PHI_RLP: f64 = 0.59;

/// Finite-size correction r_0/R = 3√3/π = 1.6540 (PHYSICS.md §5.4, EPL12 eq 12).
pub const R0_OVER_R: f64 = 1.653_986_686_265_376_3;

/// Loosest-cage packing fraction φ_c = (4π/3)/(√6)³ = 0.2850: 6 neighbours on a
/// simple cubic lattice of spacing √6 R (PHYSICS.md §4.4, EPL12).
pub const PHI_CAGE: f64 = 0.285_011_073_369_303_15;

/// ξ(ε) = −ln[1 + 2/(ε(1 + ε))]/ln ε − 1, the number of collisions above which
/// a crossing cools faster than it propagates (PHYSICS.md §5.4, EPL12 eq 11).
/// ξ(0.9) = 6.3513. `None` unless 0 < ε < 1.
pub fn xi(epsilon: f64) -> Option<f64> {
    (epsilon > 0.0 && epsilon < 1.0)
        .then(|| -(1.0 + 2.0 / (epsilon * (1.0 + epsilon))).ln() / epsilon.ln() - 1.0)
}

/// Fermi-box aggregate threshold φ* = φ_rlp (1 − πA/L) (PHYSICS.md §5.2, PRE11
/// eq 7); 0.1266 for the Falcon cube (A/L = 0.25). `None` unless L > 0 and
/// A ≥ 0 (finite).
pub fn phi_star(phi_rlp: f64, amplitude_m: f64, length_m: f64) -> Option<f64> {
    (length_m.is_finite() && length_m > 0.0 && amplitude_m.is_finite() && amplitude_m >= 0.0)
        .then(|| phi_rlp * (1.0 - PI * amplitude_m / length_m))
}

/// Collect-and-collide threshold amplitude A_0 = L_g/π for clearance L_g (m)
/// (PHYSICS.md §5.2, Ch.3 eq 3.2).
pub fn collect_and_collide_amplitude_m(clearance_m: f64) -> f64 {
    clearance_m / PI
}

/// Haff's law of free cooling of a homogeneous granular gas (PHYSICS.md §5.1,
/// eqs 1.6–1.9): ⟨v(t)⟩ = v_0/(1 + t/τ_H), τ_H = 2/[v_0 (1 − ε²) n_V σ] with
/// σ = π(2R)².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HaffCooling {
    v0_m_s: f64,
    tau_h_s: f64,
}

impl HaffCooling {
    /// Cooling of a gas with initial mean speed `v0_m_s`, restitution
    /// `epsilon` (0 ≤ ε < 1), number density `number_density_per_m3` and grain
    /// radius `radius_m`. Fails for non-positive v_0, n_V or R, or ε outside [0, 1).
    pub fn new(
        v0_m_s: f64,
        epsilon: f64,
        number_density_per_m3: f64,
        radius_m: f64,
    ) -> Result<Self, DiagnosticsError> {
        let v0 = require_positive("v0_m_s", v0_m_s)?;
        let n = require_positive("number_density_per_m3", number_density_per_m3)?;
        let r = require_positive("radius_m", radius_m)?;
        if !(0.0..1.0).contains(&epsilon) {
            return Err(DiagnosticsError::InvalidParameter {
                name: "epsilon",
                value: epsilon,
                reason: "must satisfy 0 <= epsilon < 1",
            });
        }
        let tau = 2.0 / (v0 * (1.0 - epsilon * epsilon) * n * collision_cross_section_m2(r));
        Ok(Self { v0_m_s: v0, tau_h_s: tau })
    }

    /// Initial mean speed v_0 (m/s).
    pub fn v0_m_s(&self) -> f64 {
        self.v0_m_s
    }

    /// Haff time τ_H (s).
    pub fn tau_h_s(&self) -> f64 {
        self.tau_h_s
    }

    /// ⟨v(t)⟩ = v_0/(1 + t/τ_H) (m/s) (eq 1.8).
    pub fn mean_speed_mps(&self, t_s: f64) -> f64 {
        self.v0_m_s / (1.0 + t_s / self.tau_h_s)
    }

    /// Inhomogeneous form ⟨v⟩ = v_0/[1 + τ_H⁻¹ ∫_0^t f dt′] given the integral
    /// of the density factor f(t) = n_V(t)/n_V (s) (eq 1.9).
    pub fn mean_speed_inhomogeneous_mps(&self, density_factor_integral_s: f64) -> f64 {
        self.v0_m_s / (1.0 + density_factor_integral_s / self.tau_h_s)
    }

    /// Simple granular temperature ratio T(t)/T_0 = (⟨v(t)⟩/v_0)² (T ∝ ⟨v⟩², eq 1.4).
    pub fn temperature_ratio(&self, t_s: f64) -> f64 {
        let r = 1.0 / (1.0 + t_s / self.tau_h_s);
        r * r
    }
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n), n ≥ 1.
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let nf = n as f64;
    for i in 0..n.div_ceil(2) {
        let mut z = (PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let kf = k as f64;
                let p2 = ((2.0 * kf - 1.0) * z * p1 - (kf - 1.0) * p0) / kf;
                p0 = p1;
                p1 = p2;
            }
            // p1 = P_n(z), p0 = P_{n−1}(z).
            dp = nf * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-15 {
                break;
            }
        }
        x[i] = -z;
        x[n - 1 - i] = z;
        let wi = 2.0 / ((1.0 - z * z) * dp * dp);
        w[i] = wi;
        w[n - 1 - i] = wi;
    }
    (x, w)
}

/// δ = ⟨|P1P2|⟩, the mean distance between a random point on one piston face
/// and a random point on the other, the faces being `side_x_m × side_y_m`
/// rectangles `gap_m` apart (PHYSICS.md §5.4, EPL12 eq 7):
/// δ = ∫∫ (ℓx−|u|)(ℓy−|w|)/(ℓx²ℓy²) √(u² + w² + H²) du dw over
/// |u| ≤ ℓx, |w| ≤ ℓy. Composite 16-point Gauss–Legendre on [0, ℓ]² (the
/// integrand is even), with panels refined to the scale of H; relative
/// accuracy better than 1e-9 for H ≥ ℓ/10. δ(30, 30) = 34.465 mm.
pub fn mean_piston_distance_m(side_x_m: f64, side_y_m: f64, gap_m: f64) -> Result<f64, DiagnosticsError> {
    let lx = require_positive("side_x_m", side_x_m)?;
    let ly = require_positive("side_y_m", side_y_m)?;
    let h = require_non_negative("gap_m", gap_m)?;
    let (gx, gw) = gauss_legendre(16);
    let panels = |l: f64| -> usize {
        if h > 0.0 {
            ((2.0 * l / h).ceil() as usize).clamp(4, 64)
        } else {
            64
        }
    };
    let nodes = |l: f64| -> Vec<(f64, f64)> {
        let p = panels(l);
        let width = l / p as f64;
        let mut out = Vec::with_capacity(p * gx.len());
        for k in 0..p {
            let a = k as f64 * width;
            for (x, w) in gx.iter().zip(&gw) {
                let u = a + 0.5 * width * (x + 1.0);
                // Weight includes the triangular density (ℓ − u)/ℓ² and the Jacobian.
                out.push((u, 0.5 * width * w * (l - u) / (l * l)));
            }
        }
        out
    };
    let ux = nodes(lx);
    let uy = nodes(ly);
    let h2 = h * h;
    let mut sum = 0.0;
    for &(u, wu) in &ux {
        let mut row = 0.0;
        for &(v, wv) in &uy {
            row += wv * (u * u + v * v + h2).sqrt();
        }
        sum += wu * row;
    }
    // Four quadrants of the even integrand.
    Ok(4.0 * sum)
}

/// EPL12 clustering criterion f(φ) = [ξ/(3φ)]·1/(1 − 3(r_0/R)φ): a cell clusters
/// iff δ/R > f(φ) (PHYSICS.md §5.4, eq 13). `None` outside the model's domain
/// 0 < φ < R/(3r_0) = 0.2015 or for ε outside (0, 1).
pub fn clustering_criterion_f(phi: f64, epsilon: f64) -> Option<f64> {
    let xi = xi(epsilon)?;
    let c = 3.0 * R0_OVER_R;
    (phi > 0.0 && phi * c < 1.0).then(|| xi / (3.0 * phi) / (1.0 - c * phi))
}

/// Minimum of f: `(φ_min, f_min)` = (R/(6 r_0), 4 ξ r_0/R) = (0.1008, 42.02) for
/// ε = 0.9 (PHYSICS.md §5.4). A cell with δ/R ≤ f_min never clusters. `None`
/// for ε outside (0, 1).
pub fn clustering_criterion_minimum(epsilon: f64) -> Option<(f64, f64)> {
    let xi = xi(epsilon)?;
    Some((1.0 / (6.0 * R0_OVER_R), 4.0 * xi * R0_OVER_R))
}

/// The model's predicted clustering window (PHYSICS.md §5.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterThreshold {
    /// δ used (m).
    pub delta_m: f64,
    /// δ/R.
    pub delta_over_r: f64,
    /// Lower root φ_c of δ/R = f(φ): the gas → cluster threshold.
    pub phi_c: f64,
    /// Upper root: above it the (dilute) model predicts no cluster again; it
    /// lies where the model is no longer reliable (large φ).
    pub phi_upper: f64,
    /// Predicted threshold grain number N_c = φ_c V/v_g (not rounded).
    pub n_c: f64,
    /// Grain number at the upper root (not rounded).
    pub n_upper: f64,
}

/// Solve δ/R = f(φ) (PHYSICS.md §5.4, eq 13) in closed form,
/// φ = 2ξ/[3t(1 ± √(1 − f_min/t))] with t = δ/R, and convert to grain numbers
/// with `volume_m3` (ℓ²(L + 2A) for piston cells, A10). `Ok(None)` when
/// δ/R ≤ f_min (no clustering at any N). Fails on non-positive inputs or ε
/// outside (0, 1).
pub fn clustering_threshold(
    delta_m: f64,
    radius_m: f64,
    volume_m3: f64,
    epsilon: f64,
) -> Result<Option<ClusterThreshold>, DiagnosticsError> {
    let delta = require_positive("delta_m", delta_m)?;
    let r = require_positive("radius_m", radius_m)?;
    let v = require_positive("volume_m3", volume_m3)?;
    let (Some(xi), Some((_, f_min))) = (xi(epsilon), clustering_criterion_minimum(epsilon)) else {
        return Err(DiagnosticsError::InvalidParameter {
            name: "epsilon",
            value: epsilon,
            reason: "must satisfy 0 < epsilon < 1",
        });
    };
    let t = delta / r;
    if t <= f_min {
        return Ok(None);
    }
    let root = (1.0 - f_min / t).sqrt();
    let phi_c = 2.0 * xi / (3.0 * t * (1.0 + root));
    let phi_upper = (1.0 + root) / (6.0 * R0_OVER_R);
    let per_grain = grain_volume_m3(r);
    Ok(Some(ClusterThreshold {
        delta_m: delta,
        delta_over_r: t,
        phi_c,
        phi_upper,
        n_c: phi_c * v / per_grain,
        n_upper: phi_upper * v / per_grain,
    }))
}

impl PistonCell {
    /// δ for this cell: faces ℓx × ℓy at closest approach H = L − A_b − A_t
    /// (PHYSICS.md §5.4, A11).
    pub fn mean_piston_distance_m(&self) -> Result<f64, DiagnosticsError> {
        mean_piston_distance_m(self.side_x_m(), self.side_y_m(), self.min_gap_m())
    }

    /// Predicted gas → cluster threshold for grains of radius `radius_m`
    /// (PHYSICS.md §5.4): δ from [`PistonCell::mean_piston_distance_m`],
    /// V = ℓx ℓy (L + A_b + A_t). Set S → N_c ≈ 3250.
    pub fn clustering_threshold(
        &self,
        radius_m: f64,
        epsilon: f64,
    ) -> Result<Option<ClusterThreshold>, DiagnosticsError> {
        clustering_threshold(self.mean_piston_distance_m()?, radius_m, self.max_volume_m3(), epsilon)
    }
}

impl RigidBox {
    /// δ for the rigid cube: H = L (PHYSICS.md A11); 11.488 mm for L = 10 mm.
    pub fn mean_piston_distance_m(&self) -> Result<f64, DiagnosticsError> {
        mean_piston_distance_m(self.side_m(), self.side_m(), self.min_gap_m())
    }

    /// EPL12 threshold applied to the rigid cube with H = L and V = L³
    /// (PHYSICS.md A11: φ ≈ 0.040 at R = 0.175 mm, none above R ≈ 0.27 mm).
    pub fn clustering_threshold(
        &self,
        radius_m: f64,
        epsilon: f64,
    ) -> Result<Option<ClusterThreshold>, DiagnosticsError> {
        clustering_threshold(self.mean_piston_distance_m()?, radius_m, self.volume_m3(), epsilon)
    }
}

/// Asymmetric driving of a piston cell in phase opposition (PHYSICS.md §5.6,
/// EPJE-T eqs 4, 10): hot (larger-amplitude) plate amplitude A_h, cold plate
/// A_c, rest gap L and cluster thickness e. `Default`: EPJE-T run 1 at a = 1,
/// L = 50 mm, A_h = A_c = 5 mm, e = 10 mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AsymmetricDrive {
    rest_gap_m: f64,
    amplitude_hot_m: f64,
    amplitude_cold_m: f64,
    cluster_thickness_m: f64,
}

impl Default for AsymmetricDrive {
    fn default() -> Self {
        Self {
            rest_gap_m: 0.050,
            amplitude_hot_m: 0.005,
            amplitude_cold_m: 0.005,
            cluster_thickness_m: 0.010,
        }
    }
}

impl AsymmetricDrive {
    /// Fails unless A_h > 0, A_c ≥ 0, e ≥ 0 and L > e.
    pub fn new(
        rest_gap_m: f64,
        amplitude_hot_m: f64,
        amplitude_cold_m: f64,
        cluster_thickness_m: f64,
    ) -> Result<Self, DiagnosticsError> {
        let d = Self {
            rest_gap_m: require_positive("rest_gap_m", rest_gap_m)?,
            amplitude_hot_m: require_positive("amplitude_hot_m", amplitude_hot_m)?,
            amplitude_cold_m: require_non_negative("amplitude_cold_m", amplitude_cold_m)?,
            cluster_thickness_m: require_non_negative("cluster_thickness_m", cluster_thickness_m)?,
        };
        if d.clearance_m() <= 0.0 {
            return Err(DiagnosticsError::InvalidParameter {
                name: "cluster_thickness_m",
                value: cluster_thickness_m,
                reason: "must be smaller than the rest gap",
            });
        }
        Ok(d)
    }

    /// Amplitude ratio a = A_c/A_h.
    pub fn amplitude_ratio(&self) -> f64 {
        self.amplitude_cold_m / self.amplitude_hot_m
    }

    /// Clearance L_g = L − e (m).
    pub fn clearance_m(&self) -> f64 {
        self.rest_gap_m - self.cluster_thickness_m
    }

    /// Equilibrium cluster position z_cl* = [(L − e)/2]·(1 − a)/(1 + a) (m),
    /// positive towards the cold plate (eq 4). 6.67 mm at a = 0.5 with the defaults.
    pub fn cluster_position_m(&self) -> f64 {
        asymmetric_cluster_position_m(self.clearance_m(), self.amplitude_ratio())
    }

    /// ω_cl/ω = [(A_c + A_h)/(L − e)]^{3/2}·[2(N − N_cl)/N_cl]^{1/2} (eq 10).
    /// `None` unless 0 < N_cl ≤ N.
    pub fn pulsation_ratio(&self, n_total: f64, n_cluster: f64) -> Option<f64> {
        if !(n_cluster > 0.0 && n_cluster <= n_total) {
            return None;
        }
        let g = (self.amplitude_cold_m + self.amplitude_hot_m) / self.clearance_m();
        Some(g.powf(1.5) * (2.0 * (n_total - n_cluster) / n_cluster).sqrt())
    }

    /// Inverse of [`AsymmetricDrive::pulsation_ratio`]: the cluster population
    /// N_cl = 2N/(2 + (ω_cl/ω)²/g³), g = (A_c + A_h)/(L − e) — the "weighing"
    /// of the cluster (§5.6). `None` for a negative or non-finite ratio.
    pub fn cluster_population(&self, n_total: f64, pulsation_ratio: f64) -> Option<f64> {
        if !(pulsation_ratio.is_finite() && pulsation_ratio >= 0.0) {
            return None;
        }
        let g = (self.amplitude_cold_m + self.amplitude_hot_m) / self.clearance_m();
        Some(2.0 * n_total / (2.0 + pulsation_ratio * pulsation_ratio / (g * g * g)))
    }
}

/// z_cl* = (L_g/2)(1 − a)/(1 + a) for clearance L_g = L − e and amplitude
/// ratio a = A_c/A_h ≥ 0 (m) (PHYSICS.md §5.6, EPJE-T eq 4).
pub fn asymmetric_cluster_position_m(clearance_m: f64, amplitude_ratio: f64) -> f64 {
    0.5 * clearance_m * (1.0 - amplitude_ratio) / (1.0 + amplitude_ratio)
}

/// Fitted constants of the Falcon-cube frontiers, JPCS11 Table 1 (PHYSICS.md
/// §5.3), in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FalconFrontierFit {
    /// Drive amplitude A (m).
    pub amplitude_m: f64,
    /// Drive frequency f (Hz).
    pub frequency_hz: f64,
    /// δ_clust (m).
    pub delta_clust_m: f64,
    /// R_clust (m): no clustering for R ≥ R_clust.
    pub r_clust_m: f64,
    /// δ_ba (m).
    pub delta_ba_m: f64,
    /// R_ba (m).
    pub r_ba_m: f64,
}

impl FalconFrontierFit {
    /// JPCS11 Table 1, A = 2.5 mm, f = 30 Hz.
    pub const A2P5_F30: Self = Self {
        amplitude_m: 2.5e-3,
        frequency_hz: 30.0,
        delta_clust_m: 6.8817e-6,
        r_clust_m: 0.31908e-3,
        delta_ba_m: 6.5718e-5,
        r_ba_m: 0.75250e-3,
    };

    /// JPCS11 Table 1, A = 2.5 mm, f = 60 Hz.
    pub const A2P5_F60: Self = Self {
        amplitude_m: 2.5e-3,
        frequency_hz: 60.0,
        delta_clust_m: 6.3164e-6,
        r_clust_m: 0.31239e-3,
        delta_ba_m: 6.4548e-5,
        r_ba_m: 0.74515e-3,
    };

    /// Gas → cluster frontier η_c(R) = δ_clust/(R_clust − R + δ_clust)
    /// (JPCS11 eq 5). `None` for R ≥ R_clust (no clustering) or R ≤ 0.
    pub fn eta_gas_cluster(&self, radius_m: f64) -> Option<f64> {
        (radius_m > 0.0 && radius_m < self.r_clust_m)
            .then(|| self.delta_clust_m / (self.r_clust_m - radius_m + self.delta_clust_m))
    }

    /// Cluster → bouncing-aggregate frontier as a grain number,
    /// N_ba = exp[(R_ba − R)/δ_ba] (JPCS11 eq 7).
    pub fn n_bouncing_aggregate(&self, radius_m: f64) -> f64 {
        ((self.r_ba_m - radius_m) / self.delta_ba_m).exp()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a / b - 1.0).abs()
    }

    #[test]
    fn validation_target_2_constants() {
        // PHYSICS.md §6 target 2, tolerance 1e-3 relative.
        assert!(rel(xi(0.9).unwrap(), 6.3513) < 1e-3);
        assert!((xi(0.9).unwrap() - 6.3513).abs() < 1e-4);
        assert!(rel(3.0 * 3_f64.sqrt() / PI, 1.6540) < 1e-3);
        assert!((R0_OVER_R - 3.0 * 3_f64.sqrt() / PI).abs() < 1e-15);
        assert!((PHI_CAGE - (4.0 * PI / 3.0) / 6_f64.sqrt().powi(3)).abs() < 1e-15);
        assert!(rel(PHI_CAGE, 0.2850) < 1e-3);
        assert!(rel(phi_star(PHI_RLP, 2.5e-3, 10e-3).unwrap(), 0.1266) < 1e-3);
        let (phi_min, f_min) = clustering_criterion_minimum(0.9).unwrap();
        assert!(rel(f_min, 42.02) < 1e-3);
        assert!(rel(phi_min, 0.1008) < 1e-3);
        // f_min is the minimum of f.
        let f = |p: f64| clustering_criterion_f(p, 0.9).unwrap();
        assert!((f(phi_min) - f_min).abs() < 1e-9);
        assert!(f(phi_min * 0.99) > f_min && f(phi_min * 1.01) > f_min);
        assert!(clustering_criterion_f(0.21, 0.9).is_none());
        assert!(xi(1.0).is_none() && xi(0.0).is_none());
        assert!(phi_star(PHI_RLP, 1.0, 0.0).is_none());
    }

    #[test]
    fn delta_integral_reference_values() {
        // PHYSICS.md §6 target 2 (mm): δ(30, 30) = 34.465, δ(15, 40) = 40.920,
        // δ(30, 40) = 43.499, δ(10, 10) = 11.488; 1e-4 relative.
        for (l, h, want) in
            [(30.0, 30.0, 34.465), (15.0, 40.0, 40.920), (30.0, 40.0, 43.499), (10.0, 10.0, 11.488)]
        {
            let got = mean_piston_distance_m(l * 1e-3, l * 1e-3, h * 1e-3).unwrap() * 1e3;
            assert!(rel(got, want) < 1e-4, "δ({l}, {h}) = {got}");
        }
        // Limits: H ≫ ℓ → δ → H; H = 0 → mean distance between two random points of
        // one square of side ℓ, 0.521405 ℓ.
        let far = mean_piston_distance_m(1.0, 1.0, 1000.0).unwrap();
        assert!((far - 1000.0).abs() < 1e-3);
        let flat = mean_piston_distance_m(1.0, 1.0, 0.0).unwrap();
        assert!((flat - 0.521_405_433).abs() < 1e-5, "{flat}");
        assert!(mean_piston_distance_m(0.0, 1.0, 1.0).is_err());
    }

    #[test]
    fn gauss_legendre_integrates_polynomials() {
        let (x, w) = gauss_legendre(16);
        let s: f64 = w.iter().sum();
        assert!((s - 2.0).abs() < 1e-14);
        // ∫ x^30 dx over [−1, 1] = 2/31, exact for 16 points (degree ≤ 31).
        let i: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(30)).sum();
        assert!((i - 2.0 / 31.0).abs() < 1e-14);
    }

    #[test]
    fn epl12_thresholds_table() {
        // PHYSICS.md §5.4 worked table (ε = 0.9, V = ℓ²(L + 2A)); N_c to 1 %.
        let mm = 1e-3;
        let cases: [(f64, f64, f64, f64, f64); 20] = [
            (30.0, 5.0, 40.0, 0.5, 3250.0),
            (30.0, 4.0, 30.0, 0.5, 3350.0),
            (30.0, 4.0, 35.0, 0.5, 3100.0),
            (30.0, 4.0, 40.0, 0.5, 2925.0),
            (30.0, 4.0, 47.5, 0.5, 2740.0),
            (30.0, 5.0, 30.0, 0.5, 3880.0),
            (30.0, 5.0, 35.0, 0.5, 3500.0),
            (30.0, 5.0, 47.5, 0.5, 2990.0),
            (30.0, 6.0, 35.0, 0.5, 3970.0),
            (30.0, 6.0, 40.0, 0.5, 3620.0),
            (30.0, 6.0, 47.5, 0.5, 3270.0),
            (30.0, 5.0, 32.5, 0.6, 2900.0),
            (30.0, 5.0, 40.0, 0.6, 2415.0),
            (30.0, 5.0, 47.5, 0.6, 2175.0),
            (30.0, 5.0, 35.0, 0.7, 2395.0),
            (30.0, 5.0, 40.0, 0.7, 1950.0),
            (30.0, 5.0, 47.5, 0.7, 1690.0),
            (15.0, 5.0, 30.0, 0.5, 1410.0),
            (15.0, 5.0, 40.0, 0.5, 925.0),
            (15.0, 5.0, 47.5, 0.5, 810.0),
        ];
        for (l, a, gap, r, n_c) in cases {
            let cell = PistonCell::symmetric(l * mm, gap * mm, a * mm).unwrap();
            let t = cell.clustering_threshold(r * mm, 0.9).unwrap().unwrap();
            assert!(rel(t.n_c, n_c) < 0.01, "ℓ={l} A={a} L={gap} R={r}: {}", t.n_c);
            assert!(t.phi_c < t.phi_upper);
        }
        // Set S in detail: δ = 34.465 mm, δ/R = 68.93, φ_c = 0.0378.
        let s = PistonCell::set_s().clustering_threshold(0.5e-3, 0.9).unwrap().unwrap();
        assert!((s.delta_m * 1e3 - 34.465).abs() < 1e-3);
        assert!((s.delta_over_r - 68.93).abs() < 0.01);
        assert!((s.phi_c - 0.0378).abs() < 1e-4);
        assert!((clustering_criterion_f(s.phi_c, 0.9).unwrap() - s.delta_over_r).abs() < 1e-9);
        // Maxwell subcell: δ = 40.92, δ/R = 81.84, φ_c = 0.0305, N_c = 786.
        let m = PistonCell::maxwell_subcell().clustering_threshold(0.5e-3, 0.9).unwrap().unwrap();
        assert!((m.delta_over_r - 81.84).abs() < 0.01);
        assert!((m.phi_c - 0.0305).abs() < 1e-4);
        assert!((m.n_c - 786.0).abs() < 3.0, "{}", m.n_c);
        // R = 1 mm at L = 47.5: δ/R = 41.2 < 42.02, never clusters.
        let big = PistonCell::symmetric(0.030, 0.0475, 0.005).unwrap();
        assert!(big.clustering_threshold(1.0e-3, 0.9).unwrap().is_none());
        // δ values quoted in the table.
        for (l, a, gap, d) in [(30.0, 4.0, 30.0, 27.67), (30.0, 6.0, 47.5, 39.38), (15.0, 5.0, 30.0, 21.75)] {
            let c = PistonCell::symmetric(l * mm, gap * mm, a * mm).unwrap();
            assert!((c.mean_piston_distance_m().unwrap() / mm - d).abs() < 0.006);
        }
    }

    #[test]
    fn falcon_box_model_a11() {
        // PHYSICS.md A11: H = L = 10 mm, δ = 11.49 mm; threshold φ ≈ 0.040 at
        // R = 0.175 mm; no clustering above R ≈ 0.27 mm.
        let b = RigidBox::default();
        let t = b.clustering_threshold(0.175e-3, 0.9).unwrap().unwrap();
        assert!((t.phi_c - 0.040).abs() < 0.001, "{}", t.phi_c);
        assert!(b.clustering_threshold(0.27e-3, 0.9).unwrap().is_some());
        assert!(b.clustering_threshold(0.28e-3, 0.9).unwrap().is_none());
    }

    #[test]
    fn falcon_frontiers_table() {
        // PHYSICS.md §5.3 worked values (f = 30 Hz): R, η_c, N at η_c, N_ba, η at N_ba.
        let fit = FalconFrontierFit::A2P5_F30;
        let bx = RigidBox::default();
        for (r_mm, eta_c, n_c, n_ba, eta_ba) in [
            (0.15, 0.0391, 2770.0, 9590.0, 0.136),
            (0.175, 0.0456, 2030.0, 6550.0, 0.147),
            (0.20, 0.0546, 1630.0, 4480.0, 0.150),
        ] {
            let r = r_mm * 1e-3;
            let e = fit.eta_gas_cluster(r).unwrap();
            assert!((e - eta_c).abs() < 6e-5, "η_c({r_mm}) = {e}");
            assert!(rel(bx.grains_for_packing_fraction(e, r), n_c) < 0.005);
            let nb = fit.n_bouncing_aggregate(r);
            assert!(rel(nb, n_ba) < 0.005, "N_ba({r_mm}) = {nb}");
            assert!((bx.packing_fraction(nb.round() as usize, r) - eta_ba).abs() < 6e-4);
        }
        // f = 60 Hz, R = 0.175 mm: η_c = 0.0440 (N ≈ 1960), N_ba ≈ 6860.
        let f60 = FalconFrontierFit::A2P5_F60;
        let e = f60.eta_gas_cluster(0.175e-3).unwrap();
        assert!((e - 0.0440).abs() < 6e-5);
        assert!(rel(bx.grains_for_packing_fraction(e, 0.175e-3), 1960.0) < 0.005);
        assert!(rel(f60.n_bouncing_aggregate(0.175e-3), 6860.0) < 0.005);
        assert!(fit.eta_gas_cluster(0.33e-3).is_none());
    }

    #[test]
    fn haff_law() {
        // PHYSICS.md §5.1 eq 1.8: τ_H = 2/[v_0 (1 − ε²) n_V σ]. Set S at N = 1000,
        // v_0 = Aω = 0.1π m/s: n_V = 1000/4.5e-5, σ = π(1 mm)².
        let v0 = 0.005 * 2.0 * PI * 10.0;
        let nv = 1000.0 / 4.5e-5;
        let h = HaffCooling::new(v0, 0.9, nv, 0.5e-3).unwrap();
        let expected = 2.0 / (v0 * 0.19 * nv * PI * 1e-6);
        assert!(rel(h.tau_h_s(), expected) < 1e-12);
        assert!(rel(h.tau_h_s(), 0.4799) < 1e-3, "{}", h.tau_h_s());
        assert!(rel(h.mean_speed_mps(h.tau_h_s()), v0 / 2.0) < 1e-12);
        assert_eq!(h.mean_speed_mps(0.0), v0);
        // It solves d⟨v⟩/dt = −½(1 − ε²) n_V σ ⟨v⟩² (eq 1.7).
        let t = 0.3;
        let dt = 1e-6;
        let dv = (h.mean_speed_mps(t + dt) - h.mean_speed_mps(t - dt)) / (2.0 * dt);
        let v = h.mean_speed_mps(t);
        let rhs = -0.5 * 0.19 * nv * PI * 1e-6 * v * v;
        assert!(rel(dv, rhs) < 1e-6);
        // Uniform density factor f = 1 reduces eq 1.9 to eq 1.8.
        assert!(rel(h.mean_speed_inhomogeneous_mps(t), v) < 1e-15);
        assert!(rel(h.temperature_ratio(t), (v / v0).powi(2)) < 1e-12);
        assert!(HaffCooling::new(v0, 1.0, nv, 0.5e-3).is_err());
        assert!(HaffCooling::new(0.0, 0.9, nv, 0.5e-3).is_err());
    }

    #[test]
    fn asymmetric_driving_targets_19_20() {
        // PHYSICS.md §5.6 / target 19: L = 50, e = 10 mm → z_cl* = 20 mm (1 − a)/(1 + a).
        for (a, z_mm) in [(1.0, 0.0), (0.5, 6.667), (0.25, 12.0), (0.1, 16.36), (0.0, 20.0)] {
            let d = AsymmetricDrive::new(0.050, 0.005, 0.005 * a, 0.010).unwrap();
            assert!((d.cluster_position_m() * 1e3 - z_mm).abs() < 0.01, "a = {a}");
            // Independent of A_h at fixed a.
            let d10 = AsymmetricDrive::new(0.050, 0.010, 0.010 * a, 0.010).unwrap();
            assert!((d10.cluster_position_m() - d.cluster_position_m()).abs() < 1e-15);
        }
        // Target 20: N = 2000, N_cl = 1860: a = 1, A_h = 5 → 0.0485; a = 0.5:
        // A_h = 5 → 0.0315, 7.5 → 0.0579, 10 → 0.0891.
        for (ah, a, want) in [(5.0, 1.0, 0.0485), (5.0, 0.5, 0.0315), (7.5, 0.5, 0.0579), (10.0, 0.5, 0.0891)]
        {
            let d = AsymmetricDrive::new(0.050, ah * 1e-3, ah * a * 1e-3, 0.010).unwrap();
            let w = d.pulsation_ratio(2000.0, 1860.0).unwrap();
            assert!((w - want).abs() < 1e-4, "A_h = {ah}, a = {a}: {w}");
            assert!((d.cluster_population(2000.0, w).unwrap() - 1860.0).abs() < 1e-9);
        }
        // ω_cl ≈ 1.52 rad/s at f = 5 Hz for a = 1.
        let w = AsymmetricDrive::default().pulsation_ratio(2000.0, 1860.0).unwrap();
        assert!((w * 2.0 * PI * 5.0 - 1.52).abs() < 0.01);
        assert!(AsymmetricDrive::default().pulsation_ratio(100.0, 200.0).is_none());
        assert!(AsymmetricDrive::new(0.01, 0.005, 0.005, 0.02).is_err());
    }
}
