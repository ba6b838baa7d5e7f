//! How each kind of case is measured, and the quantity names each kind produces.
//!
//! | kind | quantities |
//! |---|---|
//! | `binary_collision` | `eps_grain_grain`, `eps_grain_wall`, `contact_time_ratio_grain_grain`, `contact_time_ratio_grain_wall` (measured / eq 2.9), `peak_overlap_over_r100` |
//! | `analytic_constants` | `xi_0_9`, `r0_over_r`, `phi_cage`, `phi_star_falcon`, `f_min`, `k_0_01`, `delta_mm_30_30`, `delta_mm_15_40`, `delta_mm_30_40`, `delta_mm_10_10` |
//! | `runs` | per run label L: `regime.L`, `packing_fraction.L`, `t_z.L`, `t_xy.L`, `central_density_ratio.L`, `cluster_fraction.L`, `cluster_packing_fraction.L`, `caged_fraction.L`, `z_cl_mm.L`, `thickness_mm.L`, `traps.L` |
//! | `regime_scan` | `eta_switch` (midpoint of the first gas → other regime step), `cluster_points` (runs in II or III) |
//! | `threshold` | `n_threshold`, `phi_threshold`, `collapse_ratio` ((δ/R) / f(φ_c)) |
//! | `threshold_collapse` | per set L: `n_c.L`, `collapse_ratio.L` |
//! | `haff` | `tau_h_s`, `tau_ratio_thesis` (fit / eq 1.8), `tau_ratio_kinetic` (fit / kinetic theory, unbounded gas), `tau_ratio_kinetic_box` (fit / kinetic theory with the box walls), `fit_worst_relative_deviation` |

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::study::setup::{CellKind, FidelityName, RunObservables, RunSetup, PARTICLE_STEPS_PER_CORE_S};
use crate::study::StudyError;
use crate::sweep::bisect::{bisect, evaluations_needed, BisectSpec};
use crate::sweep::grid::{apply, run_points, SweepPoint};
use granular::diagnostics::{
    clustering_criterion_f, clustering_criterion_minimum, kolmogorov_quantile, mean_piston_distance_m,
    phi_star, xi, HaffCooling, PistonCell, PHI_CAGE, PHI_RLP, R0_OVER_R,
};
use granular::{CellPreset, EngineKind, GrainInit, SoftSphereEngine, Stiffness, WallId};

/// How a case is measured (`[measure]` of a case file; `kind` picks the variant).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Measure {
    /// Head-on two-grain collision at 2Aω and one grain on a fixed wall at Aω, set-S grains
    /// (PHYSICS.md §6 target 1).
    BinaryCollision {
        /// Time step.
        #[serde(default)]
        fidelity: FidelityName,
    },
    /// The analytic constants of target 2.
    AnalyticConstants,
    /// Independent runs, each with a label.
    Runs {
        /// Label → run.
        runs: BTreeMap<String, RunSetup>,
    },
    /// A scan of one parameter; finds where the gas gives way.
    RegimeScan {
        /// The run every point starts from.
        base: RunSetup,
        /// The scanned parameter ([`RunSetup::set`] name).
        param: String,
        /// Its values, increasing.
        values: Vec<f64>,
    },
    /// Bisection on N for the gas → cluster threshold (T_z at α = 0.01).
    Threshold {
        /// The cell.
        base: RunSetup,
        /// Bracket and resolution.
        bisect: BisectSpec,
    },
    /// Several thresholds, each against the φ-law.
    ThresholdCollapse {
        /// Label → (cell, bracket).
        sets: BTreeMap<String, ThresholdSet>,
    },
    /// Free cooling of a homogeneous gas (target 23).
    Haff {
        /// Cube side (mm).
        side_mm: f64,
        /// Grain radius (mm).
        radius_mm: f64,
        /// Packing fraction.
        phi: f64,
        /// Initial mean speed ⟨|v|⟩ (m/s), Maxwellian.
        v0_m_s: f64,
        /// Coulomb friction (0: smooth spheres, as Haff's law assumes).
        friction: f64,
        /// Simulated duration in units of the thesis's τ_H.
        duration_over_tau: f64,
        /// Time step.
        #[serde(default)]
        fidelity: FidelityName,
        /// Seed.
        #[serde(default)]
        seed: u64,
    },
}

/// One set of a threshold collapse.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdSet {
    /// The cell.
    pub base: RunSetup,
    /// Bracket and resolution.
    pub bisect: BisectSpec,
}

/// JSON has no NaN: serde_json writes a NaN as `null`; read `null` back as NaN, so that a
/// result with a quantity that could not be measured (a bisection whose bracket did not
/// hold) still loads for `--reuse` and the report.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn vec_nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

fn map_nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
    Ok(BTreeMap::<String, Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|(k, v)| (k, v.unwrap_or(f64::NAN)))
        .collect())
}

/// A data series for the plots.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Name.
    pub name: String,
    /// Abscissae.
    #[serde(deserialize_with = "vec_nan_from_null")]
    pub x: Vec<f64>,
    /// Ordinates.
    #[serde(deserialize_with = "vec_nan_from_null")]
    pub y: Vec<f64>,
    /// Optional tag per point (regime numeral, …).
    #[serde(default)]
    pub tags: Vec<String>,
}

/// What a case measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Numeric quantities.
    #[serde(deserialize_with = "map_nan_from_null")]
    pub numbers: BTreeMap<String, f64>,
    /// Label quantities (regimes).
    pub labels: BTreeMap<String, String>,
    /// Series for the plots.
    pub series: Vec<Series>,
    /// Remarks on what was seen.
    pub notes: Vec<String>,
    /// Time-step settings used.
    pub fidelity: String,
    /// Particle-steps computed.
    #[serde(deserialize_with = "nan_from_null")]
    pub particle_steps: f64,
    /// Wall-clock time of the simulations (s), summed over runs, including runs reused from
    /// their point files.
    #[serde(default)]
    pub run_wall_s: f64,
    /// Errors of runs that stopped while the others were measured (the case is an error,
    /// with the finished runs' comparisons).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<String>,
}

/// Where and how a measurement runs.
#[derive(Clone, Debug)]
pub struct MeasureContext {
    /// Folder for point files of runs and bisections (resumable).
    pub work_dir: PathBuf,
    /// Worker threads.
    pub jobs: usize,
    /// Wall-clock limit of each run (s), see [`RunSetup::run_limited`].
    pub max_run_wall_s: Option<f64>,
}

impl Measure {
    /// Sets the engine of every run. The binary collision (the soft-sphere contact itself)
    /// and Haff cooling (started from set velocities) are soft-sphere measurements: `Err`
    /// with the reason for `event`.
    pub fn set_engine(&mut self, kind: EngineKind) -> Result<(), String> {
        match self {
            Measure::AnalyticConstants => {}
            Measure::BinaryCollision { .. } | Measure::Haff { .. } => {
                if kind != EngineKind::Dem {
                    return Err("this measurement is made on the soft-sphere engine only".into());
                }
            }
            Measure::Runs { runs } => runs.values_mut().for_each(|r| r.engine = kind),
            Measure::RegimeScan { base, .. } | Measure::Threshold { base, .. } => base.engine = kind,
            Measure::ThresholdCollapse { sets } => sets.values_mut().for_each(|t| t.base.engine = kind),
        }
        Ok(())
    }

    /// The engines the runs use: `dem`, `event`, `dem+event`, or `none` (analytic values).
    pub fn engine_label(&self) -> String {
        let kinds: Vec<EngineKind> = match self {
            Measure::AnalyticConstants => Vec::new(),
            Measure::BinaryCollision { .. } | Measure::Haff { .. } => vec![EngineKind::Dem],
            Measure::Runs { runs } => runs.values().map(|r| r.engine).collect(),
            Measure::RegimeScan { base, .. } | Measure::Threshold { base, .. } => vec![base.engine],
            Measure::ThresholdCollapse { sets } => sets.values().map(|t| t.base.engine).collect(),
        };
        let dem = kinds.contains(&EngineKind::Dem);
        let event = kinds.contains(&EngineKind::Event);
        match (dem, event) {
            (true, true) => "dem+event".into(),
            (true, false) => "dem".into(),
            (false, true) => "event".into(),
            (false, false) => "none".into(),
        }
    }

    /// Estimated single-core cost (s).
    pub fn estimated_core_s(&self) -> Result<f64, StudyError> {
        Ok(match self {
            Measure::BinaryCollision { .. } | Measure::AnalyticConstants => 0.1,
            Measure::Runs { runs } => {
                let mut s = 0.0;
                for r in runs.values() {
                    s += r.estimated_core_s()?;
                }
                s
            }
            Measure::RegimeScan { base, param, values } => {
                let mut s = 0.0;
                for v in values {
                    let mut r = base.clone();
                    r.set(param, *v)?;
                    s += r.estimated_core_s()?;
                }
                s
            }
            Measure::Threshold { base, bisect } => threshold_cost(base, bisect)?,
            Measure::ThresholdCollapse { sets } => {
                let mut s = 0.0;
                for t in sets.values() {
                    s += threshold_cost(&t.base, &t.bisect)?;
                }
                s
            }
            Measure::Haff { side_mm, radius_mm, phi, v0_m_s, duration_over_tau, fidelity, .. } => {
                let (cfg, n, _) = haff_config(*side_mm, *radius_mm, *phi, *v0_m_s, 0.0, *fidelity, 0)?;
                let tau = haff_thesis_tau(n, *side_mm, *radius_mm, *v0_m_s)?;
                let dt = granular::ContactTable::from_config(&cfg).min_contact_time_s()
                    / cfg.integration.steps_per_contact;
                n as f64 * duration_over_tau * tau / dt / PARTICLE_STEPS_PER_CORE_S
            }
        })
    }

    /// Runs the measurement.
    pub fn run(
        &self,
        ctx: &MeasureContext,
        progress: &(dyn Fn(&str) + Sync),
    ) -> Result<Measurement, StudyError> {
        match self {
            Measure::BinaryCollision { fidelity } => binary_collision(*fidelity),
            Measure::AnalyticConstants => analytic_constants(),
            Measure::Runs { runs } => {
                let points: Vec<SweepPoint> = runs
                    .iter()
                    .map(|(label, s)| SweepPoint {
                        key: label.clone(),
                        params: BTreeMap::new(),
                        setup: s.clone(),
                    })
                    .collect();
                // A run that stops (too slow, collapsed) does not discard the finished ones:
                // they are measured, the stopped run's quantities stay missing, and the error
                // is kept for the case's status.
                let (res, error) =
                    match run_points(&ctx.work_dir, &points, ctx.jobs, ctx.max_run_wall_s, progress) {
                        Ok((res, _)) => (res, None),
                        Err(e) => (
                            points
                                .iter()
                                .filter_map(|p| crate::sweep::load_point(&ctx.work_dir, p))
                                .collect(),
                            Some(e.to_string()),
                        ),
                    };
                let mut m = Measurement::default();
                for r in &res {
                    add_run(&mut m, &r.key, &r.setup, &r.observables);
                }
                if let Some(e) = error {
                    let missing: Vec<&str> = points
                        .iter()
                        .filter(|p| !res.iter().any(|r| r.key == p.key))
                        .map(|p| p.key.as_str())
                        .collect();
                    m.notes.push(format!("stopped: {e}; runs without a result: {}", missing.join(", ")));
                    m.errors.push(e);
                }
                Ok(m)
            }
            Measure::RegimeScan { base, param, values } => {
                let mut points = Vec::new();
                for (i, v) in values.iter().enumerate() {
                    let mut params = BTreeMap::new();
                    params.insert(param.clone(), *v);
                    points.push(SweepPoint {
                        key: format!("{i:04}"),
                        params: params.clone(),
                        setup: apply(base, &params)?,
                    });
                }
                let (res, _) = run_points(&ctx.work_dir, &points, ctx.jobs, ctx.max_run_wall_s, progress)?;
                let mut m = Measurement::default();
                for r in &res {
                    add_run(
                        &mut m,
                        &format!("{param}={}", r.params.get(param).copied().unwrap_or(f64::NAN)),
                        &r.setup,
                        &r.observables,
                    );
                }
                let mut sorted: Vec<&RunObservables> = res.iter().map(|r| &r.observables).collect();
                sorted.sort_by(|a, b| a.packing_fraction.total_cmp(&b.packing_fraction));
                let switch = sorted
                    .windows(2)
                    .find(|w| w[0].regime == "I" && w[1].regime != "I")
                    .map(|w| 0.5 * (w[0].packing_fraction + w[1].packing_fraction))
                    .unwrap_or(f64::NAN);
                m.numbers.insert("eta_switch".into(), switch);
                let clusters = sorted.iter().filter(|o| o.regime == "II" || o.regime == "III").count();
                m.numbers.insert("cluster_points".into(), clusters as f64);
                Ok(m)
            }
            Measure::Threshold { base, bisect: spec } => {
                let mut m = Measurement::default();
                threshold_into(&mut m, "", base, spec, ctx, progress)?;
                Ok(m)
            }
            Measure::ThresholdCollapse { sets } => {
                let mut m = Measurement::default();
                for (label, t) in sets {
                    let sub = MeasureContext {
                        work_dir: ctx.work_dir.join(label),
                        jobs: ctx.jobs,
                        max_run_wall_s: ctx.max_run_wall_s,
                    };
                    threshold_into(&mut m, label, &t.base, &t.bisect, &sub, progress)?;
                }
                Ok(m)
            }
            Measure::Haff {
                side_mm,
                radius_mm,
                phi,
                v0_m_s,
                friction,
                duration_over_tau,
                fidelity,
                seed,
            } => haff(*side_mm, *radius_mm, *phi, *v0_m_s, *friction, *duration_over_tau, *fidelity, *seed),
        }
    }
}

fn threshold_cost(base: &RunSetup, spec: &BisectSpec) -> Result<f64, StudyError> {
    let mut mid = base.clone();
    mid.n = (spec.n_lo + spec.n_hi) / 2;
    Ok(mid.estimated_core_s()? * evaluations_needed(spec) as f64)
}

/// Compartments holding more than 1.5 × the equal share count as traps (§4.6, §5.5).
fn traps(o: &RunObservables) -> usize {
    o.compartment_fractions.iter().filter(|&&f| f > 0.375).count()
}

fn add_run(m: &mut Measurement, label: &str, setup: &RunSetup, o: &RunObservables) {
    let mut put = |k: &str, v: f64| {
        m.numbers.insert(format!("{k}.{label}"), v);
    };
    put("packing_fraction", o.packing_fraction);
    put("t_z", o.t_z);
    put("t_xy", o.t_xy);
    put("central_density_ratio", o.central_density_ratio);
    put("cluster_fraction", o.cluster_fraction);
    put("cluster_packing_fraction", o.cluster_packing_fraction);
    put("caged_fraction", o.caged_fraction);
    put("z_cl_mm", o.median_z_m * 1e3);
    put("thickness_mm", o.thickness_m * 1e3);
    put("traps", traps(o) as f64);
    m.labels.insert(format!("regime.{label}"), o.regime.clone());
    m.particle_steps += o.n as f64 * o.steps as f64;
    m.run_wall_s += o.wall_s;
    m.fidelity = setup.fidelity.name().to_string();
    let push = |m: &mut Measurement, name: &str, x: f64, y: f64, tag: &str| {
        if let Some(s) = m.series.iter_mut().find(|s| s.name == name) {
            s.x.push(x);
            s.y.push(y);
            s.tags.push(tag.to_string());
        } else {
            m.series.push(Series { name: name.into(), x: vec![x], y: vec![y], tags: vec![tag.into()] });
        }
    };
    match setup.cell {
        CellKind::Falcon => push(m, "regime_points", o.radius_m * 1e3, o.packing_fraction, &o.regime),
        CellKind::Asymmetric => push(m, "z_cl", setup.ratio.unwrap_or(1.0), o.median_z_m * 1e3, &o.regime),
        CellKind::Maxwell => {
            for (i, f) in o.compartment_fractions.iter().enumerate() {
                push(m, &format!("occupancy_{}", i + 1), o.n as f64, *f, &o.regime);
            }
        }
        CellKind::Piston => push(m, "piston_points", o.n as f64, o.t_z, &o.regime),
    }
    m.notes.push(format!(
        "{label}: N = {}, φ = {:.4}, regime {} (T_z = {:.2}, T_xy = {:.2}, K = {:.3}, central/uniform = {:.2}), \
         cluster {:.0}% of grains at φ_ℓ = {:.3}, z_cl = {:.2} mm, {} samples, {:.0} s wall ({} engine{})",
        o.n,
        o.packing_fraction,
        o.regime,
        o.t_z,
        o.t_xy,
        o.ks_threshold,
        o.central_density_ratio,
        100.0 * o.cluster_fraction,
        o.cluster_packing_fraction,
        o.median_z_m * 1e3,
        o.samples,
        o.wall_s,
        o.engine.name(),
        match o.events {
            Some(ev) => format!(", {ev} events, {:.3e} events/s", ev as f64 / o.wall_s.max(1e-9)),
            None => String::new(),
        }
    ));
}

fn threshold_into(
    m: &mut Measurement,
    label: &str,
    base: &RunSetup,
    spec: &BisectSpec,
    ctx: &MeasureContext,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<(), StudyError> {
    let out = bisect(&ctx.work_dir, base, spec, ctx.jobs, ctx.max_run_wall_s, progress)?;
    let suffix = if label.is_empty() { String::new() } else { format!(".{label}") };
    let n_c = out.threshold_n();
    let cfg = base.sim_config()?;
    let c = &cfg.cell;
    let cell =
        PistonCell::new(c.width_x_m, c.width_y_m, c.piston_gap_m, c.bottom.amplitude_m, c.top.amplitude_m)?;
    let r = base.radius_m();
    let phi_c = cell.packing_fraction(n_c.round().max(0.0) as usize, r);
    let delta_over_r = cell.mean_piston_distance_m()? / r;
    let ratio =
        clustering_criterion_f(phi_c, cfg.material.restitution).map(|f| delta_over_r / f).unwrap_or(f64::NAN);
    let key = if label.is_empty() { "n_threshold".to_string() } else { format!("n_c{suffix}") };
    m.numbers.insert(key, n_c);
    m.numbers.insert(format!("phi_threshold{suffix}"), if n_c.is_finite() { phi_c } else { f64::NAN });
    m.numbers.insert(format!("collapse_ratio{suffix}"), ratio);
    let name = "threshold_points";
    if let Some(s) = m.series.iter_mut().find(|s| s.name == name) {
        s.x.push(phi_c);
        s.y.push(delta_over_r);
        s.tags.push(label.to_string());
    } else {
        m.series.push(Series {
            name: name.into(),
            x: vec![phi_c],
            y: vec![delta_over_r],
            tags: vec![label.into()],
        });
    }
    for e in &out.evaluations {
        add_run(
            m,
            &format!("{}N{}", if label.is_empty() { String::new() } else { format!("{label}.") }, e.setup.n),
            &e.setup,
            &e.observables,
        );
    }
    m.notes.push(format!(
        "{}bisection: gas at N = {}, clustered at N = {} (bracket {}held)",
        if label.is_empty() { String::new() } else { format!("{label}: ") },
        out.n_gas,
        out.n_clustered,
        if out.bracket_ok { "" } else { "NOT " }
    ));
    Ok(())
}

fn grain(pos: [f64; 3], vel: [f64; 3]) -> GrainInit {
    GrainInit { species: 0, pos: Vector3::from(pos), vel: Vector3::from(vel), omega: Vector3::zeros() }
}

/// Target 1 on set-S grains (R = 0.5 mm, A = 5 mm, f = 10 Hz, ε = 0.9).
fn binary_collision(fidelity: FidelityName) -> Result<Measurement, StudyError> {
    let mut cfg = CellPreset::set_s(2).config();
    cfg.integration.steps_per_contact = fidelity.fidelity().steps_per_contact();
    let r = cfg.species[0].radius_m;
    let (a, omega) = (cfg.cell.max_amplitude_m(), cfg.cell.omega_rad_s());
    let eps = cfg.material.restitution;
    let closed_tc =
        |m: f64, k: f64| (m / k).sqrt() * (std::f64::consts::PI.powi(2) + eps.ln().powi(2)).sqrt();
    // Grain–grain, head-on at 2Aω.
    let v = 2.0 * a * omega;
    let gap = 0.2 * r;
    let init = [
        grain([-r - gap / 2.0, 0.0, 0.0], [v / 2.0, 0.0, 0.0]),
        grain([r + gap / 2.0, 0.0, 0.0], [-v / 2.0, 0.0, 0.0]),
    ];
    let mut e = SoftSphereEngine::from_grains(cfg.clone(), &init)?;
    let overlap = |e: &SoftSphereEngine| (e.grains().pos[1] - e.grains().pos[0]).norm() - 2.0 * r;
    let (mut t_in, mut t_out, mut peak) = (f64::NAN, f64::NAN, 0.0f64);
    let mut prev = (e.time_s(), overlap(&e));
    let mut steps = 0u64;
    for _ in 0..1_000_000 {
        e.step()?;
        steps += 1;
        let cur = (e.time_s(), overlap(&e));
        if prev.1 >= 0.0 && cur.1 < 0.0 {
            t_in = prev.0 + (cur.0 - prev.0) * prev.1 / (prev.1 - cur.1);
        }
        if prev.1 < 0.0 && cur.1 >= 0.0 {
            t_out = prev.0 + (cur.0 - prev.0) * prev.1 / (prev.1 - cur.1);
            break;
        }
        peak = peak.max(-cur.1);
        prev = cur;
    }
    let eps_gg = (e.grains().vel[1].x - e.grains().vel[0].x) / v;
    let p = *e.contact_table().pair(0, 0);
    let tc_gg = (t_out - t_in) / closed_tc(p.effective_mass_kg, p.k_n);
    // Grain–wall at Aω on the fixed x− side wall.
    let vw = a * omega;
    let x0 = -cfg.cell.width_x_m / 2.0 + 1.1 * r;
    let mut w = SoftSphereEngine::from_grains(cfg.clone(), &[grain([x0, 0.0, 0.0], [-vw, 0.0, 0.0])])?;
    let mut tc_w = f64::NAN;
    for _ in 0..1_000_000 {
        w.step()?;
        steps += 1;
        if let Some(ev) = w.drain_impacts().into_iter().find(|ev| ev.wall == WallId::X_MINUS) {
            tc_w = ev.t_end_s - ev.t_start_s + w.dt_s();
            break;
        }
    }
    let eps_gw = w.grains().vel[0].x / vw;
    let pw = *w.contact_table().wall(0);
    let mut m =
        Measurement { fidelity: fidelity.name().into(), particle_steps: steps as f64, ..Default::default() };
    m.numbers.insert("eps_grain_grain".into(), eps_gg);
    m.numbers.insert("eps_grain_wall".into(), eps_gw);
    m.numbers.insert("contact_time_ratio_grain_grain".into(), tc_gg);
    m.numbers.insert("contact_time_ratio_grain_wall".into(), tc_w / closed_tc(pw.effective_mass_kg, pw.k_n));
    m.numbers.insert("peak_overlap_over_r100".into(), peak / (r / 100.0));
    m.notes.push(format!(
        "grain–grain at {v:.3} m/s: Δt_c = {:.3} µs (eq 2.9: {:.3} µs), peak overlap {:.3} µm; grain–wall at {vw:.3} m/s: Δt_c = {:.3} µs",
        (t_out - t_in) * 1e6,
        closed_tc(p.effective_mass_kg, p.k_n) * 1e6,
        peak * 1e6,
        tc_w * 1e6
    ));
    Ok(m)
}

/// Target 2.
fn analytic_constants() -> Result<Measurement, StudyError> {
    let mut m = Measurement { fidelity: "analytic".into(), ..Default::default() };
    let nan = f64::NAN;
    m.numbers.insert("xi_0_9".into(), xi(0.9).unwrap_or(nan));
    m.numbers.insert("r0_over_r".into(), R0_OVER_R);
    m.numbers.insert("phi_cage".into(), PHI_CAGE);
    m.numbers.insert("phi_star_falcon".into(), phi_star(PHI_RLP, 0.0025, 0.010).unwrap_or(nan));
    m.numbers.insert("f_min".into(), clustering_criterion_minimum(0.9).map(|x| x.1).unwrap_or(nan));
    m.numbers.insert("k_0_01".into(), kolmogorov_quantile(0.01).unwrap_or(nan));
    for (name, l, h) in
        [("30_30", 30.0, 30.0), ("15_40", 15.0, 40.0), ("30_40", 30.0, 40.0), ("10_10", 10.0, 10.0)]
    {
        let d = mean_piston_distance_m(l * 1e-3, l * 1e-3, h * 1e-3)? * 1e3;
        m.numbers.insert(format!("delta_mm_{name}"), d);
    }
    Ok(m)
}

/// Configuration of the Haff gas: a closed cube (pistons at rest), grains of radius R at
/// packing fraction φ, k_n by rule 1 with 2 v_0 as the reference speed.
fn haff_config(
    side_mm: f64,
    radius_mm: f64,
    phi: f64,
    v0: f64,
    friction: f64,
    fidelity: FidelityName,
    seed: u64,
) -> Result<(granular::SimConfig, usize, f64), StudyError> {
    if !(phi > 0.0 && phi < 0.3) {
        return Err(StudyError::invalid("phi", phi, "must lie in (0, 0.3)"));
    }
    if !(v0 > 0.0 && v0.is_finite()) {
        return Err(StudyError::invalid("v0_m_s", v0, "must be > 0"));
    }
    let (l, r) = (side_mm * 1e-3, radius_mm * 1e-3);
    let v_g = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let n = (phi * l.powi(3) / v_g).round() as usize;
    let mut c = CellPreset::set_s(n).config();
    c.cell.width_x_m = l;
    c.cell.width_y_m = l;
    c.cell.piston_gap_m = l;
    c.cell.bottom.amplitude_m = 0.0;
    c.cell.top.amplitude_m = 0.0;
    c.species[0].radius_m = r;
    c.material.friction = friction;
    c.material.stiffness =
        Stiffness::OverlapAtSpeed { max_overlap_fraction: 0.01, reference_speed_mps: Some(2.0 * v0) };
    c.integration.steps_per_contact = fidelity.fidelity().steps_per_contact();
    c.seed = seed;
    c.validate()?;
    Ok((c, n, l.powi(3)))
}

fn haff_thesis_tau(n: usize, side_mm: f64, radius_mm: f64, v0: f64) -> Result<f64, StudyError> {
    Ok(HaffCooling::new(v0, 0.9, n as f64 / (side_mm * 1e-3).powi(3), radius_mm * 1e-3)?.tau_h_s())
}

/// Target 23: fit ⟨v(t)⟩ = v_0/(1 + t/τ) (1/⟨v⟩ linear in t) and compare τ with eq 1.8
/// and with the kinetic-theory value for smooth inelastic spheres,
/// τ_kin = 6/[√2 χ (1 − ε²) n_V σ v_0], χ = (1 − φ/2)/(1 − φ)³ (Carnahan–Starling), both
/// for the unbounded gas and for the closed box (`tau_ratio_kinetic_box`): n_V and φ on
/// the volume (L − 2R)³ the centres can reach, plus the wall impacts, which lose
/// (1 − ε²)T each at a rate 1.5⟨v⟩/(L − 2R) per grain, i.e. τ_wall = 2(L − 2R)/[(1 − ε²)v_0];
/// 1/τ_box = 1/τ_grains + 1/τ_wall.
#[allow(clippy::too_many_arguments)]
fn haff(
    side_mm: f64,
    radius_mm: f64,
    phi: f64,
    v0: f64,
    friction: f64,
    duration_over_tau: f64,
    fidelity: FidelityName,
    seed: u64,
) -> Result<Measurement, StudyError> {
    let (cfg, n, volume) = haff_config(side_mm, radius_mm, phi, v0, friction, fidelity, seed)?;
    let eps = cfg.material.restitution;
    let mut e = SoftSphereEngine::new(cfg)?;
    let sigma = v0 * (std::f64::consts::PI / 8.0).sqrt();
    let normal = Normal::new(0.0, sigma).map_err(|_| StudyError::invalid("v0_m_s", v0, "bad speed"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4AFF);
    let mut vel: Vec<Vector3<f64>> = (0..n)
        .map(|_| Vector3::new(normal.sample(&mut rng), normal.sample(&mut rng), normal.sample(&mut rng)))
        .collect();
    let mean = vel.iter().fold(Vector3::zeros(), |a, v| a + v) / n.max(1) as f64;
    for v in vel.iter_mut() {
        *v -= mean;
    }
    e.grains_mut().vel.copy_from_slice(&vel);
    let mean_speed =
        |e: &SoftSphereEngine| e.grains().vel.iter().map(|v| v.norm()).sum::<f64>() / n.max(1) as f64;
    let v_start = mean_speed(&e);
    let n_v = n as f64 / volume;
    let r = radius_mm * 1e-3;
    let tau_thesis = HaffCooling::new(v_start, eps, n_v, r)?.tau_h_s();
    let chi = (1.0 - phi / 2.0) / (1.0 - phi).powi(3);
    let cross = std::f64::consts::PI * (2.0 * r).powi(2);
    let tau_kin = 6.0 / (2f64.sqrt() * chi * (1.0 - eps * eps) * n_v * cross * v_start);
    // The same gas in the closed box: grain centres stay R from the walls (volume
    // (L − 2R)³), and inelastic wall impacts add dv/dt = −(1 − ε²)v²/(2(L − 2R)).
    let l_eff = side_mm * 1e-3 - 2.0 * r;
    let n_eff = n as f64 / l_eff.powi(3);
    let phi_eff = phi * volume / l_eff.powi(3);
    let chi_eff = (1.0 - phi_eff / 2.0) / (1.0 - phi_eff).powi(3);
    let tau_grains = 6.0 / (2f64.sqrt() * chi_eff * (1.0 - eps * eps) * n_eff * cross * v_start);
    let tau_walls = 2.0 * l_eff / ((1.0 - eps * eps) * v_start);
    let tau_box = 1.0 / (1.0 / tau_grains + 1.0 / tau_walls);
    let t_end = duration_over_tau * tau_thesis;
    let samples = 40;
    let (mut ts, mut vs) = (vec![0.0], vec![v_start]);
    for k in 1..=samples {
        let t = t_end * k as f64 / samples as f64;
        let target = (t / e.dt_s()).round() as u64;
        if target > e.step_index() {
            e.run_steps(target - e.step_index())?;
        }
        ts.push(e.time_s());
        vs.push(mean_speed(&e));
    }
    // Least squares of 1/v = a + b t; τ = a/b.
    let inv: Vec<f64> = vs.iter().map(|v| 1.0 / v).collect();
    let k = ts.len() as f64;
    let (st, sy) = (ts.iter().sum::<f64>(), inv.iter().sum::<f64>());
    let stt = ts.iter().map(|t| t * t).sum::<f64>();
    let sty = ts.iter().zip(&inv).map(|(t, y)| t * y).sum::<f64>();
    let b = (k * sty - st * sy) / (k * stt - st * st);
    let a = (sy - b * st) / k;
    let tau_fit = a / b;
    let worst = ts
        .iter()
        .zip(&vs)
        .map(|(t, v)| (v / (v_start / (1.0 + t / tau_fit)) - 1.0).abs())
        .fold(0.0f64, f64::max);
    let mut m = Measurement { fidelity: fidelity.name().into(), ..Default::default() };
    m.particle_steps = n as f64 * e.step_index() as f64;
    m.numbers.insert("tau_h_s".into(), tau_fit);
    m.numbers.insert("tau_ratio_thesis".into(), tau_fit / tau_thesis);
    m.numbers.insert("tau_ratio_kinetic".into(), tau_fit / tau_kin);
    m.numbers.insert("tau_ratio_kinetic_box".into(), tau_fit / tau_box);
    m.numbers.insert("fit_worst_relative_deviation".into(), worst);
    m.series.push(Series {
        name: "haff_measured".into(),
        x: ts.clone(),
        y: vs.iter().map(|v| v / v_start).collect(),
        tags: vec![],
    });
    m.series.push(Series {
        name: "haff_thesis".into(),
        x: ts.clone(),
        y: ts.iter().map(|t| 1.0 / (1.0 + t / tau_thesis)).collect(),
        tags: vec![],
    });
    m.series.push(Series {
        name: "haff_kinetic".into(),
        x: ts.clone(),
        y: ts.iter().map(|t| 1.0 / (1.0 + t / tau_kin)).collect(),
        tags: vec![],
    });
    m.series.push(Series {
        name: "haff_kinetic_box".into(),
        x: ts.clone(),
        y: ts.iter().map(|t| 1.0 / (1.0 + t / tau_box)).collect(),
        tags: vec![],
    });
    m.notes.push(format!(
        "N = {n} grains (R = {radius_mm} mm, φ = {phi}) in a closed {side_mm} mm cube, μ = {friction}, v_0 = {v_start:.4} m/s; \
         fitted τ = {:.2} ms; thesis eq 1.8 τ_H = {:.2} ms; kinetic theory τ_kin = {:.2} ms (unbounded gas), \
         {:.2} ms in the closed box (grains {:.2} ms, walls {:.2} ms); fit within {:.1}% over {:.2} s",
        tau_fit * 1e3,
        tau_thesis * 1e3,
        tau_kin * 1e3,
        tau_box * 1e3,
        tau_grains * 1e3,
        tau_walls * 1e3,
        100.0 * worst,
        t_end
    ));
    Ok(m)
}
