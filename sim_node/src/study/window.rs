//! What a window of a run measures, for comparing the two engines in the same state
//! (issue 14, `bench --case`): the regime and T_z of the pooled half-period samples, the
//! cluster (fraction, mean local packing fraction φ_ℓ, caged fraction), the granular
//! temperature, the power each piston injects, the wall-impact statistics and a sample of
//! the pooled z-profile; and the agreement of the event engine's figures with the
//! soft-sphere DEM's within the tolerances of docs/validation/engine-agreement.md.

use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::setup::{Geometry, SampleSums};
use super::StudyError;
use granular::diagnostics::{granular_temperature_thesis_j, ks_two_sample};
use granular::{CellConfig, Engine, WallId};

/// Longest tick (s) between two readings of the wall impulses and impacts.
pub const TICK_S: f64 = 1e-4;

/// Most pooled z values kept in [`WindowObservables::z_sample_m`] (evenly spaced in rank).
pub const Z_SAMPLE_MAX: usize = 20_000;

/// What one engine measured over a window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowObservables {
    /// `dem` or `event`.
    pub engine: String,
    /// Grains.
    pub n: usize,
    /// Length of the window (s of simulated time).
    pub simulated_s: f64,
    /// Wall-clock time of the window (s).
    pub wall_s: f64,
    /// Engine steps of the window.
    pub steps: u64,
    /// Events processed (event engine).
    pub events: Option<u64>,
    /// Regime numeral I–IV of the pooled samples (§4.2).
    pub regime: String,
    /// T_z statistic of the pooled samples.
    pub t_z: f64,
    /// Cluster fraction N_cl/N, mean over the samples.
    pub cluster_fraction: f64,
    /// Mean local packing fraction φ_ℓ of the cluster's grains, mean over the samples.
    pub cluster_packing_fraction: f64,
    /// Fraction of grains caged (φ_ℓ > 0.285), mean over the samples.
    pub caged_fraction: f64,
    /// Granular temperature ½ m ⟨|v|⟩² (thesis eq 1.4), mean over the samples (J).
    pub temperature_j: f64,
    /// Mean power injected by the bottom and top piston (or box face) (W).
    pub power_w: [f64; 2],
    /// Grain impacts on the four side walls per second.
    pub side_impacts_per_s: f64,
    /// Mean normal speed of those impacts (m/s).
    pub side_impact_speed_mps: f64,
    /// Grain impacts on the two pistons (box faces) per second.
    pub piston_impacts_per_s: f64,
    /// Mean normal speed of those impacts (m/s).
    pub piston_impact_speed_mps: f64,
    /// Half-period samples pooled.
    pub samples: usize,
    /// The pooled z values (m, cell frame), sorted, at most [`Z_SAMPLE_MAX`].
    pub z_sample_m: Vec<f64>,
}

impl WindowObservables {
    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        self.simulated_s / self.wall_s.max(1e-12)
    }

    /// Total power injected by both pistons (W).
    pub fn total_power_w(&self) -> f64 {
        self.power_w[0] + self.power_w[1]
    }
}

/// Impacts counted over a window.
#[derive(Default)]
struct ImpactSums {
    side: (u64, f64),
    piston: (u64, f64),
}

impl ImpactSums {
    fn add(&mut self, wall: WallId, normal_speed_mps: f64) {
        let slot =
            if wall == WallId::BOTTOM || wall == WallId::TOP { &mut self.piston } else { &mut self.side };
        slot.0 += 1;
        slot.1 += normal_speed_mps;
    }

    fn mean(slot: (u64, f64)) -> f64 {
        if slot.0 == 0 {
            0.0
        } else {
            slot.1 / slot.0 as f64
        }
    }
}

/// Runs `engine` on for `window_s` from where it is and measures it: a sample every half
/// drive period (mid-stroke phases, as the validation cases), the wall impulses and impacts
/// every tick of at most [`TICK_S`]. `cell` is the engine's cell, `falcon` whether it is
/// the rigid box of the Falcon replica.
pub fn measure_window(
    engine: &mut dyn Engine,
    cell: &CellConfig,
    falcon: bool,
    window_s: f64,
) -> Result<WindowObservables, StudyError> {
    if !(window_s.is_finite() && window_s > 0.0) {
        return Err(StudyError::invalid("window_s", window_s, "must be > 0"));
    }
    let started = Instant::now();
    let geometry = Geometry::new(cell, falcon)?;
    let f_hz = cell.frequency_hz;
    let half_period_s = 0.5 / f_hz;
    let dt = engine.dt_s();
    let (radius_m, mass_kg) = {
        let g = engine.grains();
        (g.radius.first().copied().unwrap_or(0.0), g.mass.first().copied().unwrap_or(0.0))
    };
    let (step0, events0) = (engine.step_index(), engine.events_processed());
    let t0 = engine.time_s();
    let end_step = step0 + (window_s / dt).round() as u64;
    let tick_steps = ((TICK_S / dt).floor() as u64).max(1);
    let step_of = |t: f64| (t / dt).round() as u64;
    let mut k = (t0 / half_period_s).floor() as u64 + 1;
    let mut sums = SampleSums::default();
    let mut impacts = ImpactSums::default();
    let mut energy_j = [0.0; 2];
    let mut temperature_sum_j = 0.0;
    let mut impulses = Vec::new();
    engine.take_wall_impulses_n_s(&mut impulses);
    let _ = engine.drain_impacts();
    while engine.step_index() < end_step {
        let next_sample = step_of(k as f64 * half_period_s);
        let target =
            (engine.step_index() + tick_steps).min(end_step).min(next_sample.max(engine.step_index() + 1));
        engine.run_steps(target - engine.step_index())?;
        engine.take_wall_impulses_n_s(&mut impulses);
        let frame = engine.wall_frame();
        for (e, (wall, v)) in
            energy_j.iter_mut().zip([(WallId::BOTTOM, frame.v_bottom_mps), (WallId::TOP, frame.v_top_mps)])
        {
            *e -= impulses.get(wall.index()).map_or(0.0, |j| j.z) * v;
        }
        for ev in engine.drain_impacts() {
            impacts.add(ev.wall, ev.normal_speed_mps);
        }
        if engine.step_index() >= next_sample && next_sample <= end_step {
            let g = engine.grains();
            let pos: Vec<Vector3<f64>> =
                g.pos.iter().map(|p| Vector3::new(p.x, p.y, p.z - frame.box_dz_m)).collect();
            temperature_sum_j += granular_temperature_thesis_j(&g.vel, mass_kg).unwrap_or(0.0);
            let extent = geometry.extent_at(engine.time_s(), f_hz)?;
            sums.add(pos, radius_m, &extent)?;
            k += 1;
        }
    }
    if sums.samples == 0 {
        return Err(StudyError::invalid("window_s", window_s, "is shorter than half a drive period"));
    }
    let rep = geometry.regime_of(&sums.pooled, f_hz)?;
    let simulated_s = (engine.step_index() - step0) as f64 * dt;
    let s = sums.samples as f64;
    let mut z: Vec<f64> = sums.pooled.iter().map(|p| p.z).collect();
    z.sort_by(f64::total_cmp);
    let stride = z.len().div_ceil(Z_SAMPLE_MAX).max(1);
    let z_sample_m = z.iter().step_by(stride).copied().collect();
    Ok(WindowObservables {
        engine: engine.kind().name().to_string(),
        n: engine.grains().len(),
        simulated_s,
        wall_s: started.elapsed().as_secs_f64(),
        steps: engine.step_index() - step0,
        events: engine.events_processed().zip(events0).map(|(a, b)| a - b),
        regime: rep.regime.numeral().to_string(),
        t_z: rep.t_z.statistic,
        cluster_fraction: sums.cluster_fraction / s,
        cluster_packing_fraction: sums.cluster_packing_fraction / s,
        caged_fraction: sums.caged_fraction / s,
        temperature_j: temperature_sum_j / s,
        power_w: energy_j.map(|e| e / simulated_s),
        side_impacts_per_s: impacts.side.0 as f64 / simulated_s,
        side_impact_speed_mps: ImpactSums::mean(impacts.side),
        piston_impacts_per_s: impacts.piston.0 as f64 / simulated_s,
        piston_impact_speed_mps: ImpactSums::mean(impacts.piston),
        samples: sums.samples,
        z_sample_m,
    })
}

/// One line of the agreement table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AgreementRow {
    /// What is compared.
    pub quantity: &'static str,
    /// The event engine's figure.
    pub event: String,
    /// The DEM's figure (the first reference).
    pub dem: String,
    /// The tolerance, in words.
    pub rule: String,
    /// Whether it holds; `None` where it cannot be judged (one DEM reference only).
    pub holds: Option<bool>,
}

/// Relative difference |a − b| / |b|.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The event engine's window `ev` against the DEM's `dem` (the first is the reference of the
/// same state; a second, from another seed's state, sets the seed-to-seed spread the
/// wall-impact figures are judged by). Tolerances of docs/validation/engine-agreement.md and
/// issue 14: the same regime, φ_ℓ within 10 %, cluster fraction within 0.05, T_g within 5 %,
/// z-profiles with a two-sample KS p ≥ 0.05, total piston power within 5 %, impact figures no
/// further from the DEM than the two DEM seeds are from each other.
pub fn agreement(ev: &WindowObservables, dem: &[WindowObservables]) -> Result<Vec<AgreementRow>, StudyError> {
    let Some(d) = dem.first() else {
        return Err(StudyError::invalid("dem references", 0.0, "at least one is needed"));
    };
    // A figure and its DEM counterpart, formatted as `fmt`, and whether `holds(event, dem)`.
    let row = |quantity, (e, dm): (f64, f64), fmt: fn(f64) -> String, rule: &str, holds: bool| AgreementRow {
        quantity,
        event: fmt(e),
        dem: fmt(dm),
        rule: rule.into(),
        holds: Some(holds),
    };
    let fixed3 = |x: f64| format!("{x:.3}");
    let sci4 = |x: f64| format!("{x:.4e}");
    let phi = (ev.cluster_packing_fraction, d.cluster_packing_fraction);
    let fraction = (ev.cluster_fraction, d.cluster_fraction);
    let temperature = (ev.temperature_j, d.temperature_j);
    let mut rows = vec![
        AgreementRow {
            quantity: "regime",
            event: ev.regime.clone(),
            dem: d.regime.clone(),
            rule: "the same".into(),
            holds: Some(ev.regime == d.regime),
        },
        row("φ_ℓ of the cluster", phi, fixed3, "within 10 %", rel(phi.0, phi.1) <= 0.10),
        row("cluster fraction", fraction, fixed3, "within 0.05", (fraction.0 - fraction.1).abs() <= 0.05),
        row("T_g (J)", temperature, sci4, "within 5 %", rel(temperature.0, temperature.1) <= 0.05),
    ];
    let ks = ks_two_sample(&ev.z_sample_m, &d.z_sample_m, 0.05)?;
    rows.push(AgreementRow {
        quantity: "z-profile (two-sample KS)",
        event: format!("D = {:.4}", ks.d),
        dem: format!("p = {:.3}", ks.p_value),
        rule: "p ≥ 0.05".into(),
        holds: Some(ks.p_value >= 0.05),
    });
    // The pooled samples are far from independent (the same grains, half a period apart), so
    // the KS p-value above rejects two DEM seeds of the same state too; judged like the impact
    // figures, the event engine's distance from the DEM is at most the DEM's seed-to-seed one.
    let seed_d = match dem.get(1) {
        Some(d1) => Some(ks_two_sample(&d.z_sample_m, &d1.z_sample_m, 0.05)?),
        None => None,
    };
    rows.push(AgreementRow {
        quantity: "z-profile KS distance",
        event: format!("D = {:.4}", ks.d),
        dem: seed_d.map_or("-".into(), |s| format!("seeds: D = {:.4} (p = {:.3})", s.d, s.p_value)),
        rule: "D ≤ the DEM seed-to-seed D".into(),
        holds: seed_d.map(|s| ks.d <= s.d),
    });
    let power = (ev.total_power_w(), d.total_power_w());
    rows.push(row("piston power, both (W)", power, sci4, "within 5 %", rel(power.0, power.1) <= 0.05));
    let impact = |quantity: &'static str, f: fn(&WindowObservables) -> f64| {
        let spread = dem.get(1).map(|d1| (f(d1) - f(d)).abs());
        AgreementRow {
            quantity,
            event: format!("{:.4}", f(ev)),
            dem: format!("{:.4}", f(d)),
            rule: match spread {
                Some(s) => format!("within the DEM seed spread {s:.4}"),
                None => "needs a second DEM seed".into(),
            },
            holds: spread.map(|s| (f(ev) - f(d)).abs() <= s),
        }
    };
    rows.push(impact("side-wall impacts per s", |w| w.side_impacts_per_s));
    rows.push(impact("side-wall impact speed (m/s)", |w| w.side_impact_speed_mps));
    rows.push(impact("piston impacts per s", |w| w.piston_impacts_per_s));
    rows.push(impact("piston impact speed (m/s)", |w| w.piston_impact_speed_mps));
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(engine: &str) -> WindowObservables {
        WindowObservables {
            engine: engine.into(),
            n: 100,
            simulated_s: 1.0,
            wall_s: 0.5,
            steps: 10,
            events: None,
            regime: "III".into(),
            t_z: 3.0,
            cluster_fraction: 0.80,
            cluster_packing_fraction: 0.40,
            caged_fraction: 0.7,
            temperature_j: 1e-6,
            power_w: [1e-3, 1e-3],
            side_impacts_per_s: 1000.0,
            side_impact_speed_mps: 0.10,
            piston_impacts_per_s: 500.0,
            piston_impact_speed_mps: 0.30,
            samples: 20,
            z_sample_m: (0..400).map(|k| f64::from(k) * 1e-5).collect(),
        }
    }

    #[test]
    fn identical_windows_agree_and_each_tolerance_can_fail() {
        let d0 = window("dem");
        let mut d1 = window("dem");
        d1.side_impacts_per_s = 1100.0;
        let rows = agreement(&window("event"), &[d0.clone(), d1.clone()]).unwrap_or_default();
        assert_eq!(rows.len(), 11);
        assert!(rows.iter().all(|r| r.holds != Some(false)), "{rows:#?}");
        // φ_ℓ 11 % off, cluster fraction 0.06 off, T_g 6 % off, power 6 % off, the impact
        // rate further than the seed spread, another regime, a shifted z-profile: each fails.
        let mut e = window("event");
        e.cluster_packing_fraction = 0.444;
        e.cluster_fraction = 0.86;
        e.temperature_j = 1.06e-6;
        e.power_w = [1.06e-3, 1.06e-3];
        e.side_impacts_per_s = 1200.0;
        e.regime = "IV".into();
        e.z_sample_m = e.z_sample_m.iter().map(|z| z + 1e-3).collect();
        let rows = agreement(&e, &[d0.clone(), d1]).unwrap_or_default();
        let failed: Vec<&str> = rows.iter().filter(|r| r.holds == Some(false)).map(|r| r.quantity).collect();
        assert_eq!(failed.len(), 8, "{failed:?}");
        // One reference: the impact rows and the KS distance cannot be judged.
        let rows = agreement(&window("event"), &[d0]).unwrap_or_default();
        assert_eq!(rows.iter().filter(|r| r.holds.is_none()).count(), 5);
        assert!(agreement(&window("event"), &[]).is_err());
    }
}
