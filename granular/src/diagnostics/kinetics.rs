//! Granular temperature, kinetic energy and velocity statistics
//! (PHYSICS.md §4.7–4.8).
//!
//! Temperatures are energies in joules (k_B = 1), as in the granular-gas
//! literature.

use super::{DiagnosticsError, PerGrain};
use nalgebra::Vector3;

/// The thesis's simple granular temperature T = ½ m ⟨|v|⟩² (J), ⟨|v|⟩ the mean
/// speed, for a mono-disperse system of grains of mass `mass_kg`
/// (PHYSICS.md §4.8, eq 1.4). `None` if there is no finite velocity.
pub fn granular_temperature_thesis_j(velocities_mps: &[Vector3<f64>], mass_kg: f64) -> Option<f64> {
    let speeds: Vec<f64> = velocities_mps.iter().map(|v| v.norm()).filter(|s| s.is_finite()).collect();
    if speeds.is_empty() {
        return None;
    }
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    Some(0.5 * mass_kg * mean * mean)
}

/// Kinetic (equipartition) temperatures per axis (PHYSICS.md §4.8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KineticTemperature {
    /// ⟨m v_i²⟩ for i = x, y, z (J), raw second moments.
    pub per_component_j: [f64; 3],
    /// ⟨m (v_i − V_i)²⟩ with V the mass-weighted mean velocity (J): the
    /// fluctuation ("granular") temperature per axis.
    pub per_component_fluctuation_j: [f64; 3],
    /// Grains used.
    pub n: usize,
}

impl KineticTemperature {
    /// Mean of the three raw components, (2/3) × mean kinetic energy (J).
    pub fn mean_j(&self) -> f64 {
        self.per_component_j.iter().sum::<f64>() / 3.0
    }

    /// Mean of the three fluctuation components (J).
    pub fn mean_fluctuation_j(&self) -> f64 {
        self.per_component_fluctuation_j.iter().sum::<f64>() / 3.0
    }

    /// Anisotropy T_z / T_x of the fluctuation temperatures (driving along z);
    /// `None` if T_x = 0.
    pub fn anisotropy_z_over_x(&self) -> Option<f64> {
        let tx = self.per_component_fluctuation_j[0];
        (tx > 0.0).then(|| self.per_component_fluctuation_j[2] / tx)
    }
}

/// Per-component kinetic temperatures ⟨m v_i²⟩ (PHYSICS.md §4.8). Grains with
/// a non-finite velocity are left out. Errors on length mismatch or if no
/// grain remains.
pub fn kinetic_temperature_j(
    velocities_mps: &[Vector3<f64>],
    masses_kg: PerGrain<'_>,
) -> Result<KineticTemperature, DiagnosticsError> {
    masses_kg.check_len("masses_kg", velocities_mps.len())?;
    let mut n = 0_usize;
    let mut m_sum = 0.0;
    let mut p = Vector3::zeros();
    let mut second = [0.0; 3];
    for (i, v) in velocities_mps.iter().enumerate() {
        if !v.iter().all(|c| c.is_finite()) {
            continue;
        }
        let m = masses_kg.get(i);
        n += 1;
        m_sum += m;
        p += v * m;
        for (s, c) in second.iter_mut().zip(v.iter()) {
            *s += m * c * c;
        }
    }
    if n == 0 {
        return Err(DiagnosticsError::Empty { what: "finite velocities" });
    }
    let nf = n as f64;
    let mean_v = if m_sum > 0.0 { p / m_sum } else { Vector3::zeros() };
    let mut raw = [0.0; 3];
    let mut fluct = [0.0; 3];
    for axis in 0..3 {
        raw[axis] = second[axis] / nf;
        // Σ m (v − V)² = Σ m v² − M V².
        fluct[axis] = ((second[axis] - m_sum * mean_v[axis] * mean_v[axis]) / nf).max(0.0);
    }
    Ok(KineticTemperature { per_component_j: raw, per_component_fluctuation_j: fluct, n })
}

/// Total kinetic energy of the grains (PHYSICS.md §4.8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KineticEnergy {
    /// Σ ½ m v² (J).
    pub translational_j: f64,
    /// Σ ½ I ω² with I = (2/5) m R² (solid sphere, PHYSICS.md §1.1) (J).
    pub rotational_j: f64,
    /// Grains summed.
    pub n: usize,
}

impl KineticEnergy {
    /// Translational + rotational (J).
    pub fn total_j(&self) -> f64 {
        self.translational_j + self.rotational_j
    }

    /// Total per grain (J); `None` for no grain.
    pub fn mean_per_grain_j(&self) -> Option<f64> {
        (self.n > 0).then(|| self.total_j() / self.n as f64)
    }
}

/// Translational and rotational kinetic energy (PHYSICS.md §4.8, JPCS11
/// Fig 9). `angular_velocities_rad_s` may be `None` (rotational part 0).
/// Non-finite grains are skipped. An empty system gives zeros; mismatched
/// lengths are an error.
pub fn kinetic_energy_j(
    velocities_mps: &[Vector3<f64>],
    angular_velocities_rad_s: Option<&[Vector3<f64>]>,
    masses_kg: PerGrain<'_>,
    radii_m: PerGrain<'_>,
) -> Result<KineticEnergy, DiagnosticsError> {
    let n = velocities_mps.len();
    masses_kg.check_len("masses_kg", n)?;
    radii_m.check_len("radii_m", n)?;
    if let Some(w) = angular_velocities_rad_s {
        super::require_same_len("angular_velocities_rad_s", w.len(), n)?;
    }
    let mut e = KineticEnergy { translational_j: 0.0, rotational_j: 0.0, n: 0 };
    for (i, v) in velocities_mps.iter().enumerate() {
        let w = angular_velocities_rad_s.and_then(|w| w.get(i)).copied().unwrap_or_else(Vector3::zeros);
        if !(v.iter().chain(w.iter()).all(|c| c.is_finite())) {
            continue;
        }
        let m = masses_kg.get(i);
        let r = radii_m.get(i);
        e.translational_j += 0.5 * m * v.norm_squared();
        e.rotational_j += 0.5 * 0.4 * m * r * r * w.norm_squared();
        e.n += 1;
    }
    Ok(e)
}

/// A Cartesian axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// x (transverse).
    X,
    /// y (transverse).
    Y,
    /// z (driving axis).
    Z,
}

impl Axis {
    fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// A 1-D histogram on given bin edges (velocity PDFs, PHYSICS.md §4.7).
/// Bins are [e_i, e_{i+1}), the last one closed.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    edges: Vec<f64>,
    counts: Vec<u64>,
    underflow: u64,
    overflow: u64,
    non_finite: u64,
}

impl Histogram {
    /// `bins` equal bins on [min, max]. Fails unless min < max (finite) and bins ≥ 1.
    pub fn uniform(min: f64, max: f64, bins: usize) -> Result<Self, DiagnosticsError> {
        if bins == 0 {
            return Err(DiagnosticsError::InvalidParameter {
                name: "bins",
                value: 0.0,
                reason: "need at least one bin",
            });
        }
        let w = (max - min) / bins as f64;
        let edges = (0..=bins).map(|i| min + w * i as f64).collect();
        Self::with_edges(edges)
    }

    /// Bins on the given edges, which must be finite, strictly increasing, ≥ 2.
    pub fn with_edges(edges: Vec<f64>) -> Result<Self, DiagnosticsError> {
        let ok =
            edges.len() >= 2 && edges.iter().all(|e| e.is_finite()) && edges.windows(2).all(|w| w[1] > w[0]);
        if !ok {
            return Err(DiagnosticsError::InvalidParameter {
                name: "edges",
                value: edges.len() as f64,
                reason: "need at least 2 finite, strictly increasing edges",
            });
        }
        let bins = edges.len() - 1;
        Ok(Self { edges, counts: vec![0; bins], underflow: 0, overflow: 0, non_finite: 0 })
    }

    /// Add one value.
    pub fn add(&mut self, value: f64) {
        if !value.is_finite() {
            self.non_finite += 1;
            return;
        }
        let last = self.edges.len() - 1;
        if value < self.edges[0] {
            self.underflow += 1;
        } else if value > self.edges[last] {
            self.overflow += 1;
        } else {
            let i = self.edges.partition_point(|&e| e <= value);
            let bin = i.saturating_sub(1).min(self.counts.len() - 1);
            self.counts[bin] += 1;
        }
    }

    /// Add one velocity component of every grain.
    pub fn add_components(&mut self, velocities_mps: &[Vector3<f64>], axis: Axis) {
        for v in velocities_mps {
            self.add(v[axis.index()]);
        }
    }

    /// Add the speed |v| of every grain.
    pub fn add_speeds(&mut self, velocities_mps: &[Vector3<f64>]) {
        for v in velocities_mps {
            self.add(v.norm());
        }
    }

    /// The bin edges.
    pub fn edges(&self) -> &[f64] {
        &self.edges
    }

    /// Counts per bin.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// Values below the first edge.
    pub fn underflow(&self) -> u64 {
        self.underflow
    }

    /// Values above the last edge.
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// Non-finite values offered (not counted anywhere else).
    pub fn non_finite(&self) -> u64 {
        self.non_finite
    }

    /// Finite values added, in range or not.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.underflow + self.overflow
    }

    /// Bin centres.
    pub fn centres(&self) -> Vec<f64> {
        self.edges.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
    }

    /// Probability density per bin, count / (total × width), normalised over
    /// every finite value added (so it integrates to the in-range fraction).
    /// All zeros when empty.
    pub fn density(&self) -> Vec<f64> {
        let total = self.total() as f64;
        self.counts
            .iter()
            .zip(self.edges.windows(2))
            .map(|(&c, w)| if total > 0.0 { c as f64 / (total * (w[1] - w[0])) } else { 0.0 })
            .collect()
    }
}

/// Snapshot colour classes of |v_z| relative to the piston speed Aω
/// (PHYSICS.md §4.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SpeedClass {
    /// |v_z| < Aω, "subsonic" (blue).
    Slow,
    /// Aω ≤ |v_z| < 2Aω (green).
    Medium,
    /// |v_z| ≥ 2Aω (orange).
    Fast,
}

impl SpeedClass {
    /// Class of a grain with vertical velocity `v_z_mps` for piston speed
    /// Aω = `piston_speed_mps`. `None` for a non-finite v_z or a non-positive
    /// piston speed.
    pub fn classify(v_z_mps: f64, piston_speed_mps: f64) -> Option<Self> {
        let valid_speed = piston_speed_mps.is_finite() && piston_speed_mps > 0.0;
        if !v_z_mps.is_finite() || !valid_speed {
            return None;
        }
        let u = v_z_mps.abs() / piston_speed_mps;
        Some(if u < 1.0 {
            SpeedClass::Slow
        } else if u < 2.0 {
            SpeedClass::Medium
        } else {
            SpeedClass::Fast
        })
    }

    /// Index 0, 1, 2 in the order slow, medium, fast.
    pub fn index(self) -> usize {
        match self {
            SpeedClass::Slow => 0,
            SpeedClass::Medium => 1,
            SpeedClass::Fast => 2,
        }
    }

    /// The thesis's snapshot colour.
    pub fn colour_name(self) -> &'static str {
        match self {
            SpeedClass::Slow => "blue",
            SpeedClass::Medium => "green",
            SpeedClass::Fast => "orange",
        }
    }
}

/// Grains per [`SpeedClass`] (slow, medium, fast) for piston speed Aω
/// (PHYSICS.md §4.7). Grains that cannot be classified are not counted.
pub fn speed_class_counts(velocities_mps: &[Vector3<f64>], piston_speed_mps: f64) -> [usize; 3] {
    let mut c = [0; 3];
    for v in velocities_mps {
        if let Some(s) = SpeedClass::classify(v.z, piston_speed_mps) {
            c[s.index()] += 1;
        }
    }
    c
}

/// The drive's peak piston speed Aω = A·2πf (m/s), the unit of the thesis's speed classes.
pub fn peak_drive_speed_mps(amplitude_m: f64, frequency_hz: f64) -> f64 {
    amplitude_m * 2.0 * std::f64::consts::PI * frequency_hz
}

/// The speed class (0, 1, 2) of a grain in the thesis's snapshots (PHYSICS.md, colour
/// classes): 0 for |v_z| < Aω, 1 for Aω ≤ |v_z| < 2Aω, 2 for 2Aω ≤ |v_z|, with Aω the drive's
/// peak speed ([`peak_drive_speed_mps`]). With the drive off (Aω = 0) every grain is in
/// class 2.
pub fn speed_class(vz_mps: f64, a_omega_mps: f64) -> usize {
    let v = vz_mps.abs();
    if v < a_omega_mps {
        0
    } else if v < 2.0 * a_omega_mps {
        1
    } else {
        2
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn speed_classes_follow_the_thesis() {
        // A = 5 mm at 10 Hz: Aω = 0.314 m/s.
        let a_omega = peak_drive_speed_mps(0.005, 10.0);
        assert!((a_omega - 0.1 * std::f64::consts::PI).abs() < 1e-15);
        let a_omega = 0.5;
        assert_eq!(speed_class(0.1, a_omega), 0);
        assert_eq!(speed_class(-0.49, a_omega), 0);
        assert_eq!(speed_class(0.5, a_omega), 1);
        assert_eq!(speed_class(-0.99, a_omega), 1);
        assert_eq!(speed_class(1.0, a_omega), 2);
        assert_eq!((speed_class(0.0, 0.0), speed_class(1e-9, 0.0)), (2, 2));
    }

    #[test]
    fn thesis_temperature_uses_mean_speed() {
        // T = ½ m ⟨|v|⟩² (eq 1.4): speeds 1 and 3 → ⟨v⟩ = 2 → T = 2 m.
        let v = [Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.0, 0.0, -3.0)];
        let t = granular_temperature_thesis_j(&v, 0.5).unwrap();
        assert!((t - 1.0).abs() < 1e-15);
        assert_eq!(granular_temperature_thesis_j(&[], 1.0), None);
    }

    #[test]
    fn kinetic_temperature_components() {
        let v = [Vector3::new(1.0, 0.0, 2.0), Vector3::new(-1.0, 0.0, 4.0)];
        let t = kinetic_temperature_j(&v, PerGrain::Same(2.0)).unwrap();
        assert_eq!(t.per_component_j, [2.0, 0.0, 20.0]);
        // Mean flow V = (0, 0, 3): fluctuations ±1 in x and z.
        assert!((t.per_component_fluctuation_j[0] - 2.0).abs() < 1e-12);
        assert!((t.per_component_fluctuation_j[2] - 2.0).abs() < 1e-12);
        assert!((t.anisotropy_z_over_x().unwrap() - 1.0).abs() < 1e-12);
        assert!(kinetic_temperature_j(&[], PerGrain::Same(1.0)).is_err());
        assert!(kinetic_temperature_j(&v, PerGrain::Each(&[1.0])).is_err());
    }

    #[test]
    fn kinetic_energy_translation_and_rotation() {
        let v = [Vector3::new(3.0, 4.0, 0.0)];
        let w = [Vector3::new(0.0, 0.0, 10.0)];
        let e = kinetic_energy_j(&v, Some(&w), PerGrain::Same(2.0), PerGrain::Same(0.1)).unwrap();
        assert!((e.translational_j - 25.0).abs() < 1e-12);
        // ½ (2/5) m R² ω² = 0.5·0.4·2·0.01·100 = 0.4.
        assert!((e.rotational_j - 0.4).abs() < 1e-12);
        assert!((e.total_j() - 25.4).abs() < 1e-12);
        let none = kinetic_energy_j(&[], None, PerGrain::Same(1.0), PerGrain::Same(1.0)).unwrap();
        assert_eq!(none.total_j(), 0.0);
        assert_eq!(none.mean_per_grain_j(), None);
        assert!(kinetic_energy_j(&v, Some(&[]), PerGrain::Same(1.0), PerGrain::Same(1.0)).is_err());
    }

    #[test]
    fn histogram_bins_and_density() {
        let mut h = Histogram::uniform(-1.0, 1.0, 4).unwrap();
        for x in [-1.0, -0.6, -0.5, 0.0, 0.49, 1.0, 2.0, -3.0, f64::NAN] {
            h.add(x);
        }
        assert_eq!(h.counts(), &[2, 1, 2, 1]);
        assert_eq!((h.underflow(), h.overflow(), h.non_finite()), (1, 1, 1));
        assert_eq!(h.total(), 8);
        let d = h.density();
        assert!((d[0] - 2.0 / (8.0 * 0.5)).abs() < 1e-12);
        assert!(Histogram::with_edges(vec![0.0, 0.0]).is_err());
        assert!(Histogram::uniform(0.0, 1.0, 0).is_err());
        let mut hz = Histogram::with_edges(vec![-1.0, 0.0, 1.0]).unwrap();
        hz.add_components(&[Vector3::new(5.0, 5.0, -0.5)], Axis::Z);
        assert_eq!(hz.counts(), &[1, 0]);
    }

    #[test]
    fn speed_classes() {
        // Aω = 0.314 m/s (A = 5 mm, f = 10 Hz).
        let aw = 0.005 * 2.0 * std::f64::consts::PI * 10.0;
        assert_eq!(SpeedClass::classify(0.5 * aw, aw), Some(SpeedClass::Slow));
        assert_eq!(SpeedClass::classify(-aw, aw), Some(SpeedClass::Medium));
        assert_eq!(SpeedClass::classify(2.0 * aw, aw), Some(SpeedClass::Fast));
        assert_eq!(SpeedClass::classify(f64::NAN, aw), None);
        assert_eq!(SpeedClass::classify(1.0, 0.0), None);
        let v = [Vector3::new(9.0, 0.0, 0.1), Vector3::new(0.0, 0.0, -0.4), Vector3::new(0.0, 0.0, 0.7)];
        assert_eq!(speed_class_counts(&v, aw), [1, 1, 1]);
        assert_eq!(SpeedClass::Fast.colour_name(), "orange");
    }
}
