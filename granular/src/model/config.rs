//! Engine configuration: the cell, the grains, the material and the integration
//! settings, with the one validation step that every configuration goes through
//! before an engine is built (PHYSICS.md §1–2).
//!
//! Lengths are metres, times seconds, masses kilograms. Millimetres exist only at
//! the protocol/UI edge.

use serde::{Deserialize, Serialize};

use super::error::ConfigError;

/// Everything the soft-sphere engine needs to start a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Cell geometry and drive.
    pub cell: CellConfig,
    /// Grain species (one for mono-disperse runs, two for the segregation study).
    pub species: Vec<GrainSpecies>,
    /// Contact law parameters.
    pub material: Material,
    /// Time step and integrator.
    pub integration: IntegrationConfig,
    /// Seed of the random initial placement.
    pub seed: u64,
}

/// One grain species: radius, density and how many grains of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrainSpecies {
    /// Grain radius R (m).
    pub radius_m: f64,
    /// Grain density ρ (kg/m³); bronze is 8000 (PHYSICS.md §2.11).
    pub density_kg_m3: f64,
    /// Number of grains of this species.
    pub count: usize,
}

impl GrainSpecies {
    /// Mass of one grain, (4/3)πR³ρ.
    pub fn mass_kg(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radius_m.powi(3) * self.density_kg_m3
    }
    /// Volume of one grain, (4/3)πR³.
    pub fn volume_m3(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radius_m.powi(3)
    }
}

/// How the cell's walls move (PHYSICS.md §1.7, §2.2, §2.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellMotion {
    /// Side walls fixed; the two pistons (bottom and top plates) each follow their own drive.
    OpposedPistons,
    /// The whole box moves rigidly along z with the bottom drive (the Falcon replica, §2.2).
    WholeBox,
}

/// Drive settings of one piston: z_i(t) = z_i,rest + A_i sin(2π f t + φ_i).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PistonConfig {
    /// Amplitude A_i (m).
    pub amplitude_m: f64,
    /// Phase φ_i (rad). Phase opposition is φ_bottom = 0, φ_top = π (PHYSICS.md A21).
    pub phase_rad: f64,
}

/// The axis a thin partition wall is normal to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartitionAxis {
    /// The plate lies in the plane x = 0.
    X,
    /// The plate lies in the plane y = 0.
    Y,
}

/// A thin interior partition wall (the Maxwell-demon cell, PHYSICS.md §2.5, A13): a
/// zero-thickness rectangle through the cell axis spanning the full width, with face and
/// edge contacts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartitionConfig {
    /// The axis the plate is normal to.
    pub normal_axis: PartitionAxis,
    /// Height of the plate along z (m).
    pub height_m: f64,
    /// z of the plate's centre (m), in the cell frame.
    pub z_center_m: f64,
}

/// Cell geometry and drive (PHYSICS.md §2). The origin is the cell centre, z the drive axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellConfig {
    /// Inner width along x, ℓ_x (m).
    pub width_x_m: f64,
    /// Inner width along y, ℓ_y (m).
    pub width_y_m: f64,
    /// Inner length of the vessel along z (m): the pistons must stay within ±H/2
    /// (60 mm for SpaceGrains). Ignored for [`CellMotion::WholeBox`].
    pub vessel_height_m: f64,
    /// Distance L between the pistons' rest positions (m); rest positions are ∓L/2.
    pub piston_gap_m: f64,
    /// Drive frequency f (Hz), common to both pistons.
    pub frequency_hz: f64,
    /// Bottom piston (z < 0).
    pub bottom: PistonConfig,
    /// Top piston (z > 0).
    pub top: PistonConfig,
    /// Whether the pistons or the whole box move.
    pub motion: CellMotion,
    /// Thin interior partitions (empty except for the Maxwell-demon cell).
    #[serde(default)]
    pub partitions: Vec<PartitionConfig>,
}

impl CellConfig {
    /// Angular drive frequency ω = 2πf.
    pub fn omega_rad_s(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.frequency_hz
    }
    /// Largest piston amplitude, max(A_bottom, A_top).
    pub fn max_amplitude_m(&self) -> f64 {
        self.bottom.amplitude_m.max(self.top.amplitude_m)
    }
    /// Smallest piston-to-piston distance over a period:
    /// L − |A_t e^{iφ_t} − A_b e^{iφ_b}| (the gap is L + A_t sin(ωt+φ_t) − A_b sin(ωt+φ_b)).
    pub fn min_gap_m(&self) -> f64 {
        if self.motion == CellMotion::WholeBox {
            return self.piston_gap_m;
        }
        let (bt, bb) = (self.top, self.bottom);
        let re = bt.amplitude_m * bt.phase_rad.cos() - bb.amplitude_m * bb.phase_rad.cos();
        let im = bt.amplitude_m * bt.phase_rad.sin() - bb.amplitude_m * bb.phase_rad.sin();
        self.piston_gap_m - re.hypot(im)
    }
    /// The largest cell volume ℓ_x ℓ_y (L + 2A) used in the thesis's packing fraction
    /// (PHYSICS.md §4.1, A10); L³-like ℓ_x ℓ_y L for the rigid box.
    pub fn reference_volume_m3(&self) -> f64 {
        match self.motion {
            CellMotion::WholeBox => self.width_x_m * self.width_y_m * self.piston_gap_m,
            CellMotion::OpposedPistons => {
                self.width_x_m
                    * self.width_y_m
                    * (self.piston_gap_m + self.bottom.amplitude_m + self.top.amplitude_m)
            }
        }
    }
    /// z range that the neighbour grid must cover (the vessel, or the box's sweep).
    pub fn z_extent_m(&self) -> (f64, f64) {
        match self.motion {
            CellMotion::WholeBox => {
                let a = self.bottom.amplitude_m;
                (-self.piston_gap_m / 2.0 - a, self.piston_gap_m / 2.0 + a)
            }
            CellMotion::OpposedPistons => (-self.vessel_height_m / 2.0, self.vessel_height_m / 2.0),
        }
    }
}

/// How the normal stiffness k_n is chosen (PHYSICS.md §1.3, A1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum Stiffness {
    /// EPL12 rule 1: two grains meeting head-on at the reference speed reach a maximum
    /// (undamped) overlap of `max_overlap_fraction` × R_min:
    /// k_n = m_ij v² / (fraction · R_min)².
    OverlapAtSpeed {
        /// Maximum overlap as a fraction of the smaller radius (thesis: 1/100).
        max_overlap_fraction: f64,
        /// Reference relative speed (m/s); `None` means 2Aω of the configured drive.
        reference_speed_mps: Option<f64>,
    },
    /// k_n given explicitly (N/m), the same for every contact.
    Explicit {
        /// Normal stiffness (N/m).
        k_n_n_per_m: f64,
    },
}

impl Default for Stiffness {
    fn default() -> Self {
        Stiffness::OverlapAtSpeed { max_overlap_fraction: 0.01, reference_speed_mps: None }
    }
}

/// Contact-law parameters (PHYSICS.md §1.3–1.4, A2–A4, A7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Normal restitution ε, in (0, 1], for grain–grain and grain–wall contacts.
    pub restitution: f64,
    /// Coulomb friction coefficient μ between grains.
    pub friction: f64,
    /// Grain–wall friction; `None` means the same as `friction` (A4).
    #[serde(default)]
    pub wall_friction: Option<f64>,
    /// Normal stiffness rule.
    #[serde(default)]
    pub stiffness: Stiffness,
    /// Tangential regularisation slope k_t (kg/s); `None` is the documented default
    /// k_t = (20/7) m_eff/Δt_c (A3: k_t·dt/m_t = 0.1 at dt = Δt_c/100, m_t = 2m_eff/7).
    #[serde(default)]
    pub tangential_stiffness_kg_per_s: Option<f64>,
}

impl Default for Material {
    /// ε = 0.9, μ = 0.2 (mono-disperse bronze, A4), k_n by rule 1.
    fn default() -> Self {
        Material {
            restitution: 0.9,
            friction: 0.2,
            wall_friction: None,
            stiffness: Stiffness::default(),
            tangential_stiffness_kg_per_s: None,
        }
    }
}

/// Time integration scheme (PHYSICS.md §1.6, A26).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Velocity Verlet with the dashpot and friction evaluated at the half-step velocity
    /// (the fix (b) of PHYSICS.md §1.6; ε = 0.9008 at Δt_c/100 before calibration). The
    /// default.
    VelocityVerlet,
    /// The thesis's literal scheme: forces at t, Euler velocity update, trapezoidal
    /// position update, two half-step quaternions (eqs 2.16–2.29). Not symplectic: at
    /// Δt_c/100 it gives ε ≈ 0.922 for a nominal 0.9 unless ν is calibrated.
    Thesis,
}

/// Named time-step settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// dt = Δt_c/100, as in the thesis (Ch.2 §2.4).
    #[default]
    Paper,
    /// dt = Δt_c/25: four times fewer steps; restitution stays within 1% with Verlet.
    Fast,
}

impl Fidelity {
    /// Steps per (shortest) contact duration.
    pub fn steps_per_contact(self) -> f64 {
        match self {
            Fidelity::Paper => 100.0,
            Fidelity::Fast => 25.0,
        }
    }
}

/// Time step and integrator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegrationConfig {
    /// dt = Δt_c,min / steps_per_contact; at least [`MIN_STEPS_PER_CONTACT`].
    pub steps_per_contact: f64,
    /// Integration scheme.
    pub integrator: Integrator,
    /// Calibrate ν of every contact type by bisection on a two-body collision so that the
    /// *measured* restitution equals ε (PHYSICS.md §1.6 fix (a), A26). On by default: it
    /// corrects Verlet's residual error (−0.7% at ε = 0.5) and the literal scheme's +2.4%
    /// at ε = 0.9. Off reproduces the uncorrected closed-form ν.
    #[serde(default = "default_true")]
    pub calibrate_damping: bool,
}

fn default_true() -> bool {
    true
}

impl Default for IntegrationConfig {
    fn default() -> Self {
        IntegrationConfig {
            steps_per_contact: Fidelity::Paper.steps_per_contact(),
            integrator: Integrator::VelocityVerlet,
            calibrate_damping: true,
        }
    }
}

/// Smallest accepted number of steps per contact: below it the explicit contact
/// integration is inaccurate (and below π/2 unstable).
pub const MIN_STEPS_PER_CONTACT: f64 = 10.0;

/// Largest packing fraction (grain volume over the cell volume at t = 0) that random
/// sequential placement is asked to reach; the RSA jamming limit is ≈ 0.38.
pub const MAX_INITIAL_PACKING_FRACTION: f64 = 0.30;

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be a finite number"))
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be ≥ 0"))
    }
}

impl SimConfig {
    /// Total number of grains.
    pub fn grain_count(&self) -> usize {
        self.species.iter().map(|s| s.count).sum()
    }

    /// Largest grain radius (m), 0 if there are no species.
    pub fn max_radius_m(&self) -> f64 {
        self.species.iter().map(|s| s.radius_m).fold(0.0, f64::max)
    }

    /// Checks every field; the error names the field, its value and the limit.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = &self.cell;
        validate_cell_fields(c)?;
        validate_species(&self.species)?;
        let r_max = self.max_radius_m();
        validate_width(c, r_max)?;
        validate_drive(c, r_max)?;
        validate_partitions(&c.partitions)?;
        validate_material(&self.material, c)?;
        validate_integration(&self.integration)?;
        self.validate_packing()
    }

    /// Checks that the grains fit: their volume against the volume between the pistons at t = 0.
    fn validate_packing(&self) -> Result<(), ConfigError> {
        let c = &self.cell;
        let z0_b = -c.piston_gap_m / 2.0 + c.bottom.amplitude_m * c.bottom.phase_rad.sin();
        let z0_t = c.piston_gap_m / 2.0 + c.top.amplitude_m * c.top.phase_rad.sin();
        let v0 = c.width_x_m * c.width_y_m * (z0_t - z0_b).max(0.0);
        let grain_volume: f64 = self.species.iter().map(|s| s.volume_m3() * s.count as f64).sum();
        let phi0 = grain_volume / v0;
        if phi0 > MAX_INITIAL_PACKING_FRACTION {
            return Err(ConfigError::new(
                "species[].count",
                self.grain_count() as f64,
                &format!(
                    "more grains than fit: they would fill {phi0:.3} of the cell at t = 0 \
                     (limit {MAX_INITIAL_PACKING_FRACTION} for random placement)"
                ),
            ));
        }
        Ok(())
    }
}

/// Checks the cell's scalar fields: widths, gap, frequency, drive amplitudes and phases, height.
fn validate_cell_fields(c: &CellConfig) -> Result<(), ConfigError> {
    positive("cell.width_x_m", c.width_x_m)?;
    positive("cell.width_y_m", c.width_y_m)?;
    positive("cell.piston_gap_m", c.piston_gap_m)?;
    non_negative("cell.frequency_hz", c.frequency_hz)?;
    non_negative("cell.bottom.amplitude_m", c.bottom.amplitude_m)?;
    non_negative("cell.top.amplitude_m", c.top.amplitude_m)?;
    finite("cell.bottom.phase_rad", c.bottom.phase_rad)?;
    finite("cell.top.phase_rad", c.top.phase_rad)?;
    if c.motion == CellMotion::OpposedPistons {
        positive("cell.vessel_height_m", c.vessel_height_m)?;
    }
    Ok(())
}

/// Checks that there is at least one species and that each has a positive radius and density.
fn validate_species(species: &[GrainSpecies]) -> Result<(), ConfigError> {
    if species.is_empty() {
        return Err(ConfigError::new("species", 0.0, "needs at least one grain species"));
    }
    for (k, s) in species.iter().enumerate() {
        positive(&format!("species[{k}].radius_m"), s.radius_m)?;
        positive(&format!("species[{k}].density_kg_m3"), s.density_kg_m3)?;
    }
    Ok(())
}

/// Checks that the cell is wider than one grain diameter (`r_max` is the largest radius).
fn validate_width(c: &CellConfig, r_max: f64) -> Result<(), ConfigError> {
    let min_width = c.width_x_m.min(c.width_y_m);
    if min_width <= 2.0 * r_max {
        return Err(ConfigError::new(
            "cell.width_x_m/width_y_m",
            min_width,
            &format!("must exceed one grain diameter ({:.6} m)", 2.0 * r_max),
        ));
    }
    Ok(())
}

/// Checks the drive against the cell motion: equal drives for the rigid box, piston travel otherwise.
fn validate_drive(c: &CellConfig, r_max: f64) -> Result<(), ConfigError> {
    match c.motion {
        CellMotion::WholeBox => {
            if c.top.amplitude_m != c.bottom.amplitude_m || c.top.phase_rad != c.bottom.phase_rad {
                return Err(ConfigError::new(
                    "cell.top",
                    c.top.amplitude_m,
                    "in whole_box motion the top drive must equal the bottom drive",
                ));
            }
            Ok(())
        }
        CellMotion::OpposedPistons => validate_piston_travel(c, r_max),
    }
}

/// Checks that opposed pistons stay two grain diameters apart and within the vessel.
fn validate_piston_travel(c: &CellConfig, r_max: f64) -> Result<(), ConfigError> {
    let min_gap = c.min_gap_m();
    if min_gap < 4.0 * r_max {
        return Err(ConfigError::new(
            "cell.piston_gap_m",
            c.piston_gap_m,
            &format!(
                "the pistons would come within {min_gap:.6} m of each other; they \
                 must stay at least two grain diameters ({:.6} m) apart",
                4.0 * r_max
            ),
        ));
    }
    let half_h = c.vessel_height_m / 2.0;
    let bottom_low = -c.piston_gap_m / 2.0 - c.bottom.amplitude_m;
    let top_high = c.piston_gap_m / 2.0 + c.top.amplitude_m;
    if bottom_low < -half_h - 1e-12 || top_high > half_h + 1e-12 {
        return Err(ConfigError::new(
            "cell.piston_gap_m",
            c.piston_gap_m,
            &format!(
                "L/2 + A must stay within the vessel's half height {half_h:.6} m \
                 (the pistons would reach z = {bottom_low:.6} … {top_high:.6} m)"
            ),
        ));
    }
    Ok(())
}

/// Checks each partition's height and centre.
fn validate_partitions(partitions: &[PartitionConfig]) -> Result<(), ConfigError> {
    for (k, p) in partitions.iter().enumerate() {
        positive(&format!("cell.partitions[{k}].height_m"), p.height_m)?;
        finite(&format!("cell.partitions[{k}].z_center_m"), p.z_center_m)?;
    }
    Ok(())
}

/// Checks restitution, friction and tangential stiffness, then the normal stiffness rule.
fn validate_material(m: &Material, c: &CellConfig) -> Result<(), ConfigError> {
    finite("material.restitution", m.restitution)?;
    if !(m.restitution > 0.0 && m.restitution <= 1.0) {
        return Err(ConfigError::new("material.restitution", m.restitution, "must be in (0, 1]"));
    }
    non_negative("material.friction", m.friction)?;
    if let Some(w) = m.wall_friction {
        non_negative("material.wall_friction", w)?;
    }
    if let Some(kt) = m.tangential_stiffness_kg_per_s {
        positive("material.tangential_stiffness_kg_per_s", kt)?;
    }
    validate_stiffness(m.stiffness, c)
}

/// Checks the normal stiffness rule; the overlap rule without a speed needs a moving drive.
fn validate_stiffness(stiffness: Stiffness, c: &CellConfig) -> Result<(), ConfigError> {
    match stiffness {
        Stiffness::Explicit { k_n_n_per_m } => positive("material.stiffness.k_n_n_per_m", k_n_n_per_m),
        Stiffness::OverlapAtSpeed { max_overlap_fraction, reference_speed_mps } => {
            positive("material.stiffness.max_overlap_fraction", max_overlap_fraction)?;
            if max_overlap_fraction > 0.1 {
                return Err(ConfigError::new(
                    "material.stiffness.max_overlap_fraction",
                    max_overlap_fraction,
                    "must be ≤ 0.1 (soft-sphere contacts need small overlaps)",
                ));
            }
            match reference_speed_mps {
                Some(v) => positive("material.stiffness.reference_speed_mps", v),
                None if c.max_amplitude_m() * c.omega_rad_s() <= 0.0 => Err(ConfigError::new(
                    "material.stiffness.reference_speed_mps",
                    0.0,
                    "the overlap rule needs a reference speed: the drive's 2Aω is \
                     0, so give reference_speed_mps",
                )),
                None => Ok(()),
            }
        }
    }
}

/// Checks that the steps per contact are finite and between the stable minimum and 100000.
fn validate_integration(i: &IntegrationConfig) -> Result<(), ConfigError> {
    finite("integration.steps_per_contact", i.steps_per_contact)?;
    if i.steps_per_contact < MIN_STEPS_PER_CONTACT {
        return Err(ConfigError::new(
            "integration.steps_per_contact",
            i.steps_per_contact,
            &format!("dt too large for a stable, accurate contact: need dt ≤ Δt_c/{MIN_STEPS_PER_CONTACT}"),
        ));
    }
    if i.steps_per_contact > 1.0e5 {
        return Err(ConfigError::new(
            "integration.steps_per_contact",
            i.steps_per_contact,
            "must be ≤ 100000",
        ));
    }
    Ok(())
}
