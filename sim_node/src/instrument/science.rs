//! Science telemetry: the thesis's diagnostics (PHYSICS.md §4) computed on the live state.

use nalgebra::Vector3;
use serde::Serialize;

use granular::diagnostics::{
    caging_summary, classify_regime, cluster_thickness_m, compartment_counts, local_packing_fractions,
    median_z_m, CellExtent, PerGrain, Regime, RegimeConfig, ZRange,
};
use granular::{CellMotion, Engine};

/// One science sample.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScienceSample {
    /// Simulated time (s).
    pub t_s: f64,
    /// T_z = D√(k/2) of the z-uniformity KS test over the analysed range.
    pub ks_z: f64,
    /// T_xy of the two-sample x/y test.
    pub ks_xy: f64,
    /// K_α at α = 0.01.
    pub ks_threshold: f64,
    /// Regime (None if the diagnostics could not run, e.g. no grain in range).
    pub regime: Option<Regime>,
    /// Granular temperature T = ½ m⟨|v|⟩² (eq 1.4), mass-weighted mean over the grains (J).
    pub granular_temperature_j: f64,
    /// Cluster position: median z (m), EPJE-T §3.
    pub cluster_z_m: f64,
    /// Cluster thickness e (m): z span of grains with local φ ≥ 0.285; 0 if none.
    pub cluster_thickness_m: f64,
    /// Grains caged (local φ > 0.285).
    pub caged: usize,
    /// Compartment counts n_1..n_4 (Maxwell cell; quadrants of x, y, A13).
    pub compartments: Option<[u32; 4]>,
    /// Global packing fraction with the thesis's volume ℓ²(L + 2A) (A10).
    pub packing_fraction: f64,
}

/// The z range the KS test analyses: the constraint-free zone |z| < (L − A_b − A_t)/2 for
/// piston cells (A9), |z| ≤ L/2 in the rigid box's frame.
pub fn analysed_range(engine: &dyn Engine) -> (f64, f64) {
    let c = &engine.config().cell;
    let t = engine.time_s();
    match c.motion {
        CellMotion::WholeBox => {
            let dz = engine.walls().frame(t, t).box_dz_m;
            (dz - c.piston_gap_m / 2.0, dz + c.piston_gap_m / 2.0)
        }
        CellMotion::OpposedPistons => {
            let w = engine.walls();
            let lo = w.bottom.rest_m() + w.bottom.setting_at(t).amplitude_m;
            let hi = w.top.rest_m() - w.top.setting_at(t).amplitude_m;
            (lo, hi)
        }
    }
}

/// Computes a science sample from the engine's current state.
pub fn sample(engine: &dyn Engine) -> ScienceSample {
    let g = engine.grains();
    let t_s = engine.time_s();
    let c = &engine.config().cell;
    let (lo, hi) = analysed_range(engine);
    let mut out = ScienceSample {
        t_s,
        ks_z: f64::NAN,
        ks_xy: f64::NAN,
        ks_threshold: f64::NAN,
        regime: None,
        granular_temperature_j: 0.0,
        cluster_z_m: median_z_m(&g.pos).unwrap_or(f64::NAN),
        cluster_thickness_m: 0.0,
        caged: 0,
        compartments: None,
        packing_fraction: g.radius.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum::<f64>()
            / c.reference_volume_m3(),
    };
    let n = g.len().max(1) as f64;
    let mean_speed = g.vel.iter().map(|v| v.norm()).sum::<f64>() / n;
    let mean_mass = g.mass.iter().sum::<f64>() / n;
    out.granular_temperature_j = 0.5 * mean_mass * mean_speed * mean_speed;
    if hi > lo {
        if let (Ok(range), Ok(extent)) =
            (ZRange::new(lo, hi), CellExtent::new(c.width_x_m / 2.0, c.width_y_m / 2.0, lo, hi))
        {
            if let Ok(rep) = classify_regime(&g.pos, range, &extent, &RegimeConfig::default()) {
                out.ks_z = rep.t_z.statistic;
                out.ks_xy = rep.t_xy.statistic;
                out.ks_threshold = rep.t_z.threshold;
                out.regime = Some(rep.regime);
            }
        }
    }
    let frame = engine.wall_frame();
    if let Ok(extent) = CellExtent::new(c.width_x_m / 2.0, c.width_y_m / 2.0, frame.z_bottom_m, frame.z_top_m)
    {
        if let Ok(phi) = local_packing_fractions(&g.pos, PerGrain::Each(&g.radius), Some(&extent)) {
            out.caged = caging_summary(&phi).caged;
            out.cluster_thickness_m = cluster_thickness_m(&g.pos, &phi, 0.285).ok().flatten().unwrap_or(0.0);
        }
    }
    if !c.partitions.is_empty() {
        let n4 = compartment_counts(&g.pos);
        out.compartments = Some([n4[0] as u32, n4[1] as u32, n4[2] as u32, n4[3] as u32]);
    }
    out
}

/// Speed of the fastest grain (m/s), for health diagnostics.
pub fn max_speed_mps(vel: &[Vector3<f64>]) -> f64 {
    vel.iter().map(|v| v.norm()).fold(0.0, f64::max)
}
