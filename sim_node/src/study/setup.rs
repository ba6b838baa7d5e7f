//! One simulated run as the thesis describes it (cell, N, R, A, L, f, duration), written in
//! millimetres as case and sweep files are, and the observables measured on it: the regime
//! of §4.2 from pooled half-period samples, the cluster (§4.3–4.5), compartment fillings
//! (§4.6).
//!
//! Samples are taken at mid-stroke, t = k·T/2 (A9, A22), from `stats_from_s` to the end.

use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::StudyError;
use granular::diagnostics::{
    caging_summary, compartment_counts, local_packing_fractions, mark_cluster, median, CellExtent,
    ClusterConfig, PerGrain, PistonCell, RegimeConfig, RegimeReport, RigidBox, ZRange, PHI_CAGE,
};
use granular::{build_engine, CellConfig, CellPreset, ContactTable, Engine, EngineKind, Fidelity, SimConfig};

/// Single-core speed of the soft-sphere engine used for cost estimates (particle-steps/s,
/// release build; README's measured figure).
pub const PARTICLE_STEPS_PER_CORE_S: f64 = 7.0e7;

/// Single-core speed of the event-driven engine used for cost estimates, in grain-seconds of
/// simulated time per second of one core: real time at N = 4000 in the dilute driven gas
/// (docs/decisions/0005-event-driven-engine.md). Dense clusters cost more per grain (more
/// collisions per grain and second), so for them this is a lower bound of the cost.
pub const EVENT_GRAIN_S_PER_CORE_S: f64 = 4000.0;

fn is_dem(k: &EngineKind) -> bool {
    *k == EngineKind::Dem
}

/// Which of the thesis's cells (PHYSICS.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellKind {
    /// Falcon replica: rigid cube moving as a whole (§2.2).
    Falcon,
    /// SpaceGrains-type cell with two opposed pistons (§2.3, §2.4).
    Piston,
    /// Maxwell-demon cell with its two partitions (§2.5).
    Maxwell,
    /// Asymmetric driving, hot plate at the bottom (§2.6).
    Asymmetric,
}

/// Time-step setting of a run (PHYSICS.md §1.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FidelityName {
    /// dt = Δt_c/100.
    Paper,
    /// dt = Δt_c/25.
    #[default]
    Fast,
}

impl FidelityName {
    /// The engine's fidelity.
    pub fn fidelity(self) -> Fidelity {
        match self {
            FidelityName::Paper => Fidelity::Paper,
            FidelityName::Fast => Fidelity::Fast,
        }
    }
    /// Name as written in files.
    pub fn name(self) -> &'static str {
        match self {
            FidelityName::Paper => "paper",
            FidelityName::Fast => "fast",
        }
    }
}

/// One run. Unset geometry fields take the cell's thesis values (§2); millimetres here,
/// converted once to SI in [`RunSetup::sim_config`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSetup {
    /// The cell.
    pub cell: CellKind,
    /// Number of grains N.
    pub n: usize,
    /// Grain radius R (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_mm: Option<f64>,
    /// Cross-section side ℓ (mm); for the Falcon cube also its height L.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub side_mm: Option<f64>,
    /// Piston rest distance L (mm) (piston cells).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_mm: Option<f64>,
    /// Drive amplitude A (mm); the hot-plate amplitude A_h for asymmetric driving.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_mm: Option<f64>,
    /// Amplitude ratio a = A_c/A_h (asymmetric driving).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    /// Drive frequency f (Hz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_hz: Option<f64>,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Statistics are pooled from this time on (s); default: the second half of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stats_from_s: Option<f64>,
    /// Time step.
    #[serde(default)]
    pub fidelity: FidelityName,
    /// Seed of the random initial placement.
    #[serde(default)]
    pub seed: u64,
    /// Engine that runs it (`dem` when absent; not written for `dem`, so result files of
    /// soft-sphere runs made before engines could be chosen still match their setups).
    #[serde(default, skip_serializing_if = "is_dem")]
    pub engine: EngineKind,
}

/// What one run measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunObservables {
    /// N.
    pub n: usize,
    /// R (m).
    pub radius_m: f64,
    /// Packing fraction on the thesis's volume (L³ for the cube, ℓ²(L + 2A) for pistons).
    pub packing_fraction: f64,
    /// Regime numeral I–IV (§4.2).
    pub regime: String,
    /// T_z statistic.
    pub t_z: f64,
    /// T_xy statistic.
    pub t_xy: f64,
    /// K_0.01, the critical value both are compared with.
    pub ks_threshold: f64,
    /// Number of KS classes k the statistics were computed with (files written before k was
    /// calibrated read as 100, and are not reused: see `sweep::load_point`).
    #[serde(default = "granular::diagnostics::ks::uncalibrated_classes")]
    pub ks_classes: usize,
    /// Central-class density over uniform.
    pub central_density_ratio: f64,
    /// Cluster fraction N_cl/N of the proximity rule, mean over the samples (§4.3).
    pub cluster_fraction: f64,
    /// Mean local packing fraction of the cluster's grains, mean over the samples (§4.4).
    pub cluster_packing_fraction: f64,
    /// Fraction of grains caged (φ_ℓ > 0.285), mean over the samples.
    pub caged_fraction: f64,
    /// Median z of all grains (m), positive towards the top plate, mean over the samples.
    pub median_z_m: f64,
    /// Cluster thickness e (m): z extent holding the central 90% of caged grains, mean
    /// over the samples (0 without caged grains).
    pub thickness_m: f64,
    /// Compartment fillings n_i/N at the last sample, largest first (§4.6).
    pub compartment_fractions: [f64; 4],
    /// Mean grain speed at the last sample (m/s).
    #[serde(rename = "mean_speed_m_s")]
    pub mean_speed_mps: f64,
    /// Samples pooled.
    pub samples: usize,
    /// Time step (s).
    pub dt_s: f64,
    /// Engine steps run (clock ticks of dt for the event engine).
    pub steps: u64,
    /// Wall-clock time (s).
    pub wall_s: f64,
    /// Engine that ran it (`dem` in files written before engines could be chosen).
    #[serde(default)]
    pub engine: EngineKind,
    /// Events processed (collisions, cell crossings, re-predictions; event engine only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub events: Option<u64>,
}

impl RunSetup {
    /// Sets a parameter by name (sweep axes): `n`, `eta` (sets N from the packing fraction,
    /// applied by the caller after the others), `radius_mm`, `side_mm`, `gap_mm`,
    /// `amplitude_mm`, `ratio`, `frequency_hz`, `duration_s`, `seed`.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), StudyError> {
        let nonneg_int = |v: f64| -> Result<usize, StudyError> {
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < 1e9 {
                Ok(v as usize)
            } else {
                Err(StudyError::invalid(name, v, "must be a whole number ≥ 0"))
            }
        };
        match name {
            "n" => self.n = nonneg_int(value)?,
            "seed" => self.seed = nonneg_int(value)? as u64,
            "eta" | "phi" => {
                let v_g = 4.0 / 3.0 * std::f64::consts::PI * self.radius_m().powi(3);
                let n = (value * self.reference_volume_m3()? / v_g).round();
                if !(n.is_finite() && n >= 1.0) {
                    return Err(StudyError::invalid(name, value, "gives no grain"));
                }
                self.n = n as usize;
            }
            "radius_mm" => self.radius_mm = Some(value),
            "side_mm" => self.side_mm = Some(value),
            "gap_mm" => self.gap_mm = Some(value),
            "amplitude_mm" => self.amplitude_mm = Some(value),
            "ratio" => self.ratio = Some(value),
            "frequency_hz" => self.frequency_hz = Some(value),
            "duration_s" => self.duration_s = value,
            other => {
                return Err(StudyError::invalid(
                    "parameter",
                    other,
                    "unknown: n, eta, radius_mm, side_mm, gap_mm, amplitude_mm, ratio, frequency_hz, duration_s, seed",
                ))
            }
        }
        Ok(())
    }

    /// Grain radius (m), the cell's default when unset.
    pub fn radius_m(&self) -> f64 {
        self.radius_mm.map(|r| r * 1e-3).unwrap_or(match self.cell {
            CellKind::Falcon => 0.000175,
            _ => 0.0005,
        })
    }

    /// The engine configuration (ε = 0.9, k_n by rule 1, calibrated damping).
    pub fn sim_config(&self) -> Result<SimConfig, StudyError> {
        let mm = |v: Option<f64>| v.map(|x| x * 1e-3);
        let mut c = match self.cell {
            CellKind::Falcon => CellPreset::FalconReplica { n: self.n }.config(),
            CellKind::Piston => CellPreset::set_s(self.n).config(),
            CellKind::Maxwell => CellPreset::MaxwellDemon { n: self.n }.config(),
            CellKind::Asymmetric => CellPreset::Asymmetric {
                n: self.n,
                hot_amplitude_m: mm(self.amplitude_mm).unwrap_or(0.005),
                ratio: self.ratio.unwrap_or(1.0),
            }
            .config(),
        };
        if let Some(s) = mm(self.side_mm) {
            c.cell.width_x_m = s;
            c.cell.width_y_m = s;
            if self.cell == CellKind::Falcon {
                c.cell.piston_gap_m = s;
                c.cell.vessel_height_m = 1.5 * s;
            }
        }
        if let Some(g) = mm(self.gap_mm) {
            if self.cell == CellKind::Falcon {
                return Err(StudyError::invalid("gap_mm", g * 1e3, "the Falcon cube has side_mm only"));
            }
            c.cell.piston_gap_m = g;
        }
        if let (Some(a), false) = (mm(self.amplitude_mm), self.cell == CellKind::Asymmetric) {
            c.cell.bottom.amplitude_m = a;
            c.cell.top.amplitude_m = a;
        }
        if self.ratio.is_some() && self.cell != CellKind::Asymmetric {
            return Err(StudyError::invalid(
                "ratio",
                self.ratio.unwrap_or(0.0),
                "only for cell = asymmetric",
            ));
        }
        if let Some(f) = self.frequency_hz {
            c.cell.frequency_hz = f;
        }
        if let Some(r) = mm(self.radius_mm) {
            for s in c.species.iter_mut() {
                s.radius_m = r;
            }
        }
        c.integration.steps_per_contact = self.fidelity.fidelity().steps_per_contact();
        c.seed = self.seed;
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(StudyError::invalid("duration_s", self.duration_s, "must be > 0"));
        }
        if let Some(t) = self.stats_from_s {
            if !(t.is_finite() && t >= 0.0 && t < self.duration_s) {
                return Err(StudyError::invalid("stats_from_s", t, "must lie in [0, duration_s)"));
            }
        }
        c.validate()?;
        Ok(c)
    }

    /// The thesis's reference volume (m³): L³ for the cube, ℓ²(L + A_b + A_t) for pistons
    /// (PHYSICS.md A10).
    pub fn reference_volume_m3(&self) -> Result<f64, StudyError> {
        let mut probe = self.clone();
        probe.n = 0;
        Ok(probe.sim_config()?.cell.reference_volume_m3())
    }

    /// Time step (s) the engine will use.
    pub fn dt_s(&self) -> Result<f64, StudyError> {
        let c = self.sim_config()?;
        Ok(ContactTable::from_config(&c).min_contact_time_s() / c.integration.steps_per_contact)
    }

    /// Estimated single-core cost (s): at [`PARTICLE_STEPS_PER_CORE_S`] for the soft-sphere
    /// engine, at [`EVENT_GRAIN_S_PER_CORE_S`] for the event-driven engine.
    pub fn estimated_core_s(&self) -> Result<f64, StudyError> {
        Ok(match self.engine {
            EngineKind::Dem => self.n as f64 * self.duration_s / self.dt_s()? / PARTICLE_STEPS_PER_CORE_S,
            EngineKind::Event => {
                self.sim_config()?;
                self.n as f64 * self.duration_s / EVENT_GRAIN_S_PER_CORE_S
            }
        })
    }

    /// Runs the setup and measures it.
    pub fn run(&self) -> Result<RunObservables, StudyError> {
        self.run_limited(None)
    }

    /// Runs the setup and measures it; with `max_wall_s`, a run still going after that many
    /// wall-clock seconds stops with [`StudyError::TooSlow`], which says how far it got
    /// and at how many events per second (the clock is read every half period).
    pub fn run_limited(&self, max_wall_s: Option<f64>) -> Result<RunObservables, StudyError> {
        if let Some(w) = max_wall_s {
            if !(w.is_finite() && w > 0.0) {
                return Err(StudyError::invalid("max_run_wall_s", w, "must be > 0"));
            }
        }
        let deadline = Deadline { started: Instant::now(), max_wall_s };
        let cfg = self.sim_config()?;
        let radius_m = self.radius_m();
        let packing_fraction = self.n as f64 * 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3)
            / cfg.cell.reference_volume_m3();
        let f_hz = cfg.cell.frequency_hz;
        let stats_from_s = self.stats_from_s.unwrap_or(0.5 * self.duration_s);
        let cell = cfg.cell.clone();
        let mut engine = build_engine(self.engine, cfg)?;
        let dt = engine.dt_s();
        let geometry = Geometry::new(&cell, matches!(self.cell, CellKind::Falcon))?;
        let sums = self.sample(engine.as_mut(), &geometry, f_hz, stats_from_s, &deadline)?;
        if sums.samples == 0 {
            return Err(StudyError::invalid("stats_from_s", stats_from_s, "leaves no half-period sample"));
        }
        let s = sums.samples as f64;
        let rep = geometry.regime_of(&sums.pooled, f_hz)?;
        let speeds: f64 = engine.grains().vel.iter().map(|v| v.norm()).sum::<f64>() / self.n.max(1) as f64;
        Ok(RunObservables {
            n: self.n,
            radius_m,
            packing_fraction,
            regime: rep.regime.numeral().to_string(),
            t_z: rep.t_z.statistic,
            t_xy: rep.t_xy.statistic,
            ks_threshold: rep.t_z.threshold,
            ks_classes: rep.t_z.classes,
            central_density_ratio: rep.central_density_ratio,
            cluster_fraction: sums.cluster_fraction / s,
            cluster_packing_fraction: sums.cluster_packing_fraction / s,
            caged_fraction: sums.caged_fraction / s,
            median_z_m: sums.median_z_m / s,
            thickness_m: sums.thickness_m / s,
            compartment_fractions: compartment_fractions(&sums.last),
            mean_speed_mps: speeds,
            samples: sums.samples,
            dt_s: dt,
            steps: engine.step_index(),
            wall_s: deadline.started.elapsed().as_secs_f64(),
            engine: self.engine,
            events: engine.events_processed(),
        })
    }

    /// Runs `engine` to the end, taking a sample at every half period from `stats_from_s`.
    fn sample(
        &self,
        engine: &mut dyn Engine,
        geometry: &Geometry,
        f_hz: f64,
        stats_from_s: f64,
        deadline: &Deadline,
    ) -> Result<SampleSums, StudyError> {
        let half_period_s = 0.5 / f_hz;
        let dt = engine.dt_s();
        let radius_m = self.radius_m();
        let mut sums = SampleSums::default();
        let mut k = (stats_from_s / half_period_s).ceil() as u64;
        loop {
            let t = k as f64 * half_period_s;
            if t > self.duration_s + 1e-12 {
                break;
            }
            let target_step = (t / dt).round() as u64;
            let chunk = ((half_period_s / dt).round() as u64).max(1);
            while target_step > engine.step_index() {
                engine.run_steps((target_step - engine.step_index()).min(chunk))?;
                deadline.check(self, engine)?;
            }
            let dz = engine.wall_frame().box_dz_m;
            let pos: Vec<Vector3<f64>> =
                engine.grains().pos.iter().map(|p| Vector3::new(p.x, p.y, p.z - dz)).collect();
            let extent = geometry.extent_at(engine.time_s(), f_hz)?;
            sums.add(pos, radius_m, &extent)?;
            k += 1;
        }
        Ok(sums)
    }
}

/// When a run started and how long it may take on the wall clock (s), if limited.
struct Deadline {
    started: Instant,
    max_wall_s: Option<f64>,
}

impl Deadline {
    /// [`StudyError::TooSlow`] (how far `engine` got, how fast) once past the limit.
    fn check(&self, setup: &RunSetup, engine: &dyn Engine) -> Result<(), StudyError> {
        let wall_s = self.started.elapsed().as_secs_f64();
        match self.max_wall_s.filter(|&l| wall_s > l) {
            Some(limit) => Err(StudyError::TooSlow {
                engine: setup.engine.name().into(),
                n: setup.n,
                t_s: engine.time_s(),
                duration_s: setup.duration_s,
                wall_s,
                limit_s: limit,
                events: engine.events_processed(),
            }),
            None => Ok(()),
        }
    }
}

/// The cell as the diagnostics see it: the rigid box (Falcon) or the piston cell.
pub(crate) struct Geometry {
    rigid: RigidBox,
    piston: Option<PistonCell>,
}

impl Geometry {
    /// The rigid box of `cell` (always, as its checks apply to every cell), and its piston
    /// cell unless `falcon`.
    pub(crate) fn new(cell: &CellConfig, falcon: bool) -> Result<Self, StudyError> {
        let rigid = RigidBox::new(cell.width_x_m, cell.bottom.amplitude_m)?;
        let piston = if falcon {
            None
        } else {
            Some(PistonCell::new(
                cell.width_x_m,
                cell.width_y_m,
                cell.piston_gap_m,
                cell.bottom.amplitude_m,
                cell.top.amplitude_m,
            )?)
        };
        Ok(Geometry { rigid, piston })
    }

    /// The space the grains can be in at time `t_s` of a drive at `f_hz`.
    pub(crate) fn extent_at(&self, t_s: f64, f_hz: f64) -> Result<CellExtent, StudyError> {
        Ok(match &self.piston {
            Some(p) => p.extent_at(t_s, f_hz)?,
            None => self.rigid.extent(),
        })
    }

    /// The regime (§4.2) of the positions `pooled` from the samples of a drive at `f_hz`.
    pub(crate) fn regime_of(&self, pooled: &[Vector3<f64>], f_hz: f64) -> Result<RegimeReport, StudyError> {
        let extent = self.extent_at(0.0, f_hz)?;
        Ok(granular::diagnostics::classify_regime(pooled, self.ks_zone(), &extent, &RegimeConfig::default())?)
    }

    /// The z range the KS test of the regime looks at.
    pub(crate) fn ks_zone(&self) -> ZRange {
        match &self.piston {
            Some(p) => p.constraint_free_zone(),
            None => self.rigid.ks_zone(),
        }
    }
}

/// Sums over the half-period samples of what [`RunObservables`] reports as means, the pooled
/// positions and the last sample's.
#[derive(Default)]
pub(crate) struct SampleSums {
    pub(crate) pooled: Vec<Vector3<f64>>,
    last: Vec<Vector3<f64>>,
    pub(crate) cluster_fraction: f64,
    pub(crate) cluster_packing_fraction: f64,
    pub(crate) caged_fraction: f64,
    median_z_m: f64,
    thickness_m: f64,
    pub(crate) samples: usize,
}

impl SampleSums {
    /// Adds one sample: grain positions `pos` (m, cell frame) of radius `radius_m` in `extent`.
    pub(crate) fn add(
        &mut self,
        pos: Vec<Vector3<f64>>,
        radius_m: f64,
        extent: &CellExtent,
    ) -> Result<(), StudyError> {
        let marking = mark_cluster(&pos, PerGrain::Same(radius_m), &ClusterConfig::default())?;
        let phi = local_packing_fractions(&pos, PerGrain::Same(radius_m), Some(extent))?;
        self.cluster_fraction += marking.fraction();
        let in_cl: Vec<f64> =
            phi.iter().zip(&marking.in_cluster).filter(|(_, &c)| c).map(|(&p, _)| p).collect();
        self.cluster_packing_fraction +=
            if in_cl.is_empty() { 0.0 } else { in_cl.iter().sum::<f64>() / in_cl.len() as f64 };
        let cs = caging_summary(&phi);
        self.caged_fraction += cs.caged as f64 / pos.len().max(1) as f64;
        let z: Vec<f64> = pos.iter().map(|p| p.z).collect();
        self.median_z_m += median(&z).unwrap_or(0.0);
        let mut zc: Vec<f64> =
            pos.iter().zip(&phi).filter(|(_, &f)| f > PHI_CAGE).map(|(p, _)| p.z).collect();
        zc.sort_by(f64::total_cmp);
        if zc.len() >= 10 {
            let lo = zc[zc.len() / 20];
            let hi = zc[zc.len() - 1 - zc.len() / 20];
            self.thickness_m += hi - lo;
        }
        self.pooled.extend_from_slice(&pos);
        self.last = pos;
        self.samples += 1;
        Ok(())
    }
}

/// Compartment fillings n_i/N of the grains at `pos`, largest first.
fn compartment_fractions(pos: &[Vector3<f64>]) -> [f64; 4] {
    let counts = compartment_counts(pos);
    let total = counts.iter().sum::<usize>().max(1) as f64;
    let mut fr = counts.map(|c| c as f64 / total);
    fr.sort_by(|a, b| b.total_cmp(a));
    fr
}
