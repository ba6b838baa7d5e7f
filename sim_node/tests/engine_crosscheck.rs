//! Cross-check of the event-driven engine against the soft-sphere engine (issue 6
//! acceptance): the main cell (A = 5 mm, L = 40 mm, R = 0.5 mm, f = 10 Hz, ε = 0.9, μ = 0.2),
//! both engines driven through the same [`Instrument`] (so power comes from the same sensor
//! pipeline), from the same seeded placement at rest. Compared over the measurement window:
//!
//! * mean power injected by each piston (PistonState, −F_grains·v): within 10 %;
//! * granular temperature ½ m ⟨|v|⟩² (thesis eq 1.4), mean over snapshots: within 10 %;
//! * the regime (KS z-uniformity test over the constraint-free zone, PHYSICS.md A9);
//! * z-profiles: two-sample KS at α = 0.01 on the pooled snapshot z values (snapshots one
//!   drive period apart, at the same phase, so they are close to independent);
//! * side-wall impact normal-speed distributions: two-sample KS at α = 0.01.
//!
//! CI size: N = 400, 0.5 s warm-up, 1 s measured, fast DEM fidelity. The long documented
//! run (`CROSSCHECK_N=1000,2500,3500,5000 CROSSCHECK_WARMUP_S=… CROSSCHECK_MEASURE_S=…
//! cargo test --release -p sim_node --test engine_crosscheck -- --ignored --nocapture`)
//! prints the same table for the grain counts.
#![allow(clippy::unwrap_used)]

use sim_node::diagnostics::{classify_regime, ks_two_sample, CellExtent, RegimeConfig, ZRange};
use sim_node::engine::{CellPreset, Engine, EngineKind, Fidelity, SimConfig, SoftSphereEngine, WallId};
use sim_node::event::EventEngine;
use sim_node::instrument::twin::{Instrument, InstrumentConfig, Output, OutputSink, Piston};

#[derive(Default)]
struct Collect {
    t_from: f64,
    power: [Vec<f64>; 2],
    side_speeds: Vec<f64>,
    piston_speeds: Vec<f64>,
    /// Every measured impact (grain, wall index, t_start, t_end, normal speed, normal
    /// impulse), for the optional dump.
    impacts: Vec<(u32, usize, f64, f64, f64, f64)>,
}

impl OutputSink for Collect {
    fn output(&mut self, out: Output) -> anyhow::Result<()> {
        match out {
            Output::PistonState { piston, t_s, injected_power_w, .. } if t_s > self.t_from => {
                self.power[if piston == Piston::Bottom { 0 } else { 1 }].push(injected_power_w);
            }
            Output::Impacts { impacts, .. } => {
                for ev in impacts.iter().filter(|e| e.t_start_s > self.t_from) {
                    self.impacts.push((
                        ev.grain,
                        ev.wall.index(),
                        ev.t_start_s,
                        ev.t_end_s,
                        ev.normal_speed_mps,
                        ev.impulse_normal_ns,
                    ));
                    if ev.wall == WallId::BOTTOM || ev.wall == WallId::TOP {
                        self.piston_speeds.push(ev.normal_speed_mps);
                    } else {
                        self.side_speeds.push(ev.normal_speed_mps);
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }
}

struct Measured {
    power_w: [f64; 2],
    temperature_j: f64,
    z: Vec<f64>,
    regimes: Vec<String>,
    side_speeds: Vec<f64>,
    piston_speeds: Vec<f64>,
    wall_s: f64,
    /// (t, regime, central density ratio) every 0.25 s of the warm-up.
    warmup_regimes: Vec<(f64, String, f64)>,
}

/// Seed of the cross-check runs.
const SEED: u64 = 11;

fn config(n: usize, seed: u64) -> SimConfig {
    let mut c = CellPreset::SpaceGrainsMain {
        n,
        piston_gap_m: 0.040,
        amplitude_m: 0.005,
        frequency_hz: 10.0,
        radius_m: 0.0005,
    }
    .config();
    c.integration.steps_per_contact = Fidelity::Fast.steps_per_contact();
    c.seed = seed;
    c
}

fn run(kind: EngineKind, n: usize, warmup_s: f64, measure_s: f64, seed: u64) -> Measured {
    let cfg = config(n, seed);
    let engine: Box<dyn Engine> = match kind {
        EngineKind::Dem => Box::new(SoftSphereEngine::new(cfg.clone()).unwrap()),
        EngineKind::Event => Box::new(EventEngine::new(cfg.clone()).unwrap()),
    };
    let mut icfg = InstrumentConfig::default();
    // Force sensors (impact lists) on every wall; the 100 kHz sampling as in a recording.
    icfg.force.walls = ["bottom", "top", "x_minus", "x_plus", "y_minus", "y_plus"].map(String::from).to_vec();
    icfg.rates.science_hz = 0.0;
    let mut inst = Instrument::new(engine, icfg, None, 5).unwrap();
    let mut sink = Collect { t_from: warmup_s, ..Collect::default() };
    let t0 = std::time::Instant::now();
    let lo = -cfg.cell.piston_gap_m / 2.0 + cfg.cell.bottom.amplitude_m;
    let hi = cfg.cell.piston_gap_m / 2.0 - cfg.cell.top.amplitude_m;
    let extent = CellExtent::new(cfg.cell.width_x_m / 2.0, cfg.cell.width_y_m / 2.0, lo, hi).unwrap();
    // The regime through the warm-up (mid-stroke snapshots every 0.25 s), to see whether a
    // cluster forms.
    let mut warmup_regimes = Vec::new();
    let mut k_w = 1;
    while 0.25 * k_w as f64 <= warmup_s + 1e-9 {
        let t = 0.25 * k_w as f64;
        inst.run_until(t, &mut sink).unwrap();
        let rep = classify_regime(
            &inst.engine().grains().pos,
            ZRange::new(lo, hi).unwrap(),
            &extent,
            &RegimeConfig::default(),
        )
        .unwrap();
        warmup_regimes.push((t, rep.regime.name().to_string(), rep.central_density_ratio));
        k_w += 1;
    }
    inst.run_until(warmup_s, &mut sink).unwrap();
    let period = 1.0 / cfg.cell.frequency_hz;
    // Snapshots at mid-stroke (phase 0 of the bottom piston: t = k T) once per period, plus
    // the half-period mid-stroke (A9: every half period at mid-stroke).
    let (mut z, mut temps, mut regimes) = (Vec::new(), Vec::new(), Vec::new());
    let mut k = (warmup_s / (period / 2.0)).ceil() as u64;
    while (k as f64) * period / 2.0 <= warmup_s + measure_s + 1e-9 {
        inst.run_until(k as f64 * period / 2.0, &mut sink).unwrap();
        let g = inst.engine().grains();
        let n_f = g.len() as f64;
        let mean_speed = g.vel.iter().map(|v| v.norm()).sum::<f64>() / n_f;
        temps.push(0.5 * g.mass[0] * mean_speed * mean_speed);
        if k.is_multiple_of(2) {
            z.extend(g.pos.iter().map(|p| p.z));
        }
        let rep =
            classify_regime(&g.pos, ZRange::new(lo, hi).unwrap(), &extent, &RegimeConfig::default()).unwrap();
        regimes.push(rep.regime.name().to_string());
        k += 1;
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    if let Ok(dir) = std::env::var("CROSSCHECK_DUMP") {
        // Raw data for offline analysis: impacts (CSV) and the pooled z values.
        use std::fmt::Write as _;
        let tag =
            format!("{}/{}_n{n}_w{warmup_s}", dir, if kind == EngineKind::Dem { "dem" } else { "event" });
        let mut csv = String::from("grain,wall,t_start_s,t_end_s,normal_speed_mps,impulse_normal_ns\n");
        for (g, w, ts, te, v, j) in &sink.impacts {
            writeln!(csv, "{g},{w},{ts:.9},{te:.9},{v:.9e},{j:.9e}").unwrap();
        }
        std::fs::write(format!("{tag}_impacts.csv"), csv).unwrap();
        let zs: String = z.iter().map(|v| format!("{v:.9e}\n")).collect();
        std::fs::write(format!("{tag}_z.txt"), zs).unwrap();
    }
    Measured {
        power_w: [mean(&sink.power[0]), mean(&sink.power[1])],
        temperature_j: mean(&temps),
        z,
        regimes,
        side_speeds: sink.side_speeds,
        piston_speeds: sink.piston_speeds,
        wall_s: t0.elapsed().as_secs_f64(),
        warmup_regimes,
    }
}

fn majority(r: &[String]) -> String {
    let mut best = (0, String::new());
    for x in r {
        let c = r.iter().filter(|y| *y == x).count();
        if c > best.0 {
            best = (c, x.clone());
        }
    }
    best.1
}

/// Runs both engines and returns the failures (empty when every check holds).
/// `each_tol`: tolerance on each piston's power; the mean of the two pistons (statistically
/// equal in this symmetric cell) must always agree within 10 %.
fn compare(n: usize, warmup_s: f64, measure_s: f64, each_tol: f64) -> Vec<String> {
    let dem = run(EngineKind::Dem, n, warmup_s, measure_s, SEED);
    let ev = run(EngineKind::Event, n, warmup_s, measure_s, SEED);
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-300);
    let mut bad = Vec::new();
    let p = [rel(dem.power_w[0], ev.power_w[0]), rel(dem.power_w[1], ev.power_w[1])];
    let t = rel(dem.temperature_j, ev.temperature_j);
    let kz = ks_two_sample(&dem.z, &ev.z, 0.01).unwrap();
    let ks_side = ks_two_sample(&dem.side_speeds, &ev.side_speeds, 0.01).unwrap();
    let ks_piston = ks_two_sample(&dem.piston_speeds, &ev.piston_speeds, 0.01).unwrap();
    let (rd, re) = (majority(&dem.regimes), majority(&ev.regimes));
    for (name, m) in [("dem", &dem), ("event", &ev)] {
        let w: Vec<String> =
            m.warmup_regimes.iter().map(|(t, r, c)| format!("{t:.2} s {r} ({c:.2})")).collect();
        println!("N={n} {name} regime during the warm-up (central density ratio): {}", w.join(", "));
        println!("N={n} {name} regimes measured: {:?}", m.regimes);
    }
    println!(
        "N={n} warmup={warmup_s}s measure={measure_s}s | power bottom dem {:.4e} W event {:.4e} W ({:+.1} %) | \
         top dem {:.4e} W event {:.4e} W ({:+.1} %) | T dem {:.4e} J event {:.4e} J ({:+.1} %) | regime dem {rd} \
         event {re} | KS z D = {:.4} crit {:.4} p = {:.3} (n = {:?}) | KS side-wall speeds D = {:.4} crit {:.4} \
         p = {:.3} (n = {:?}) | KS piston speeds D = {:.4} crit {:.4} p = {:.3} | wall time dem {:.1} s event {:.1} s",
        dem.power_w[0],
        ev.power_w[0],
        100.0 * (ev.power_w[0] / dem.power_w[0] - 1.0),
        dem.power_w[1],
        ev.power_w[1],
        100.0 * (ev.power_w[1] / dem.power_w[1] - 1.0),
        dem.temperature_j,
        ev.temperature_j,
        100.0 * (ev.temperature_j / dem.temperature_j - 1.0),
        kz.d,
        kz.critical_d,
        kz.p_value,
        kz.n,
        ks_side.d,
        ks_side.critical_d,
        ks_side.p_value,
        ks_side.n,
        ks_piston.d,
        ks_piston.critical_d,
        ks_piston.p_value,
        dem.wall_s,
        ev.wall_s
    );
    for (k, name) in [(0, "bottom"), (1, "top")] {
        if p[k] > each_tol {
            bad.push(format!(
                "N = {n}: {name} piston power differs by {:.1} % (> {:.0} %)",
                100.0 * p[k],
                100.0 * each_tol
            ));
        }
    }
    let both = rel(dem.power_w[0] + dem.power_w[1], ev.power_w[0] + ev.power_w[1]);
    println!("N={n} mean power of the two pistons differs by {:.1} %", 100.0 * both);
    if both > 0.10 {
        bad.push(format!("N = {n}: mean piston power differs by {:.1} % (> 10 %)", 100.0 * both));
    }
    if t > 0.10 {
        bad.push(format!("N = {n}: granular temperature differs by {:.1} % (> 10 %)", 100.0 * t));
    }
    if rd != re {
        bad.push(format!("N = {n}: regime {rd} (dem) vs {re} (event)"));
    }
    if rd == "gas" && kz.rejects {
        bad.push(format!("N = {n}: z-profiles differ (KS D = {:.4} > {:.4})", kz.d, kz.critical_d));
    }
    if ks_side.rejects {
        bad.push(format!(
            "N = {n}: side-wall impact speeds differ (KS D = {:.4} > {:.4})",
            ks_side.d, ks_side.critical_d
        ));
    }
    bad
}

#[test]
fn event_engine_matches_soft_spheres_on_the_main_cell_at_ci_size() {
    // At N = 400 over ten periods one piston's mean power fluctuates by ~10 % between seeds
    // (the two pistons of one DEM run differ by that much), so each piston gets 20 % here and
    // their mean the 10 %; the long run applies 10 % to each.
    let bad = compare(400, 0.5, 1.0, 0.20);
    assert!(bad.is_empty(), "{bad:#?}");
}

/// The documented long run (see the module doc); grain counts and times from the
/// environment.
#[test]
#[ignore]
fn event_engine_matches_soft_spheres_long_run() {
    let ns: Vec<usize> = std::env::var("CROSSCHECK_N")
        .unwrap_or_else(|_| "1000,2500,3500,5000".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let w: f64 = std::env::var("CROSSCHECK_WARMUP_S").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let m: f64 = std::env::var("CROSSCHECK_MEASURE_S").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let mut bad = Vec::new();
    for n in ns {
        bad.extend(compare(n, w, m, 0.10));
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

/// Seed-to-seed spread of one engine (ignored; env `CROSSCHECK_ENGINE` = dem | event,
/// `CROSSCHECK_SEEDS`, and the grain count and times as above): the side-wall impact-speed
/// KS statistic between runs of the *same* engine from different seeds, the scale against
/// which the cross-engine statistic is read (impacts of one run are correlated, so the KS
/// test's n overstates the independent samples). Prints, checks nothing.
#[test]
#[ignore]
fn impact_speed_spread_between_seeds() {
    let kind = match std::env::var("CROSSCHECK_ENGINE").as_deref() {
        Ok("dem") => EngineKind::Dem,
        _ => EngineKind::Event,
    };
    let seeds: Vec<u64> = std::env::var("CROSSCHECK_SEEDS")
        .unwrap_or_else(|_| "11,12,13,14".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let n: usize = std::env::var("CROSSCHECK_N").ok().and_then(|s| s.parse().ok()).unwrap_or(2500);
    let w: f64 = std::env::var("CROSSCHECK_WARMUP_S").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let m: f64 = std::env::var("CROSSCHECK_MEASURE_S").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let runs: Vec<Measured> = seeds.iter().map(|&s| run(kind, n, w, m, s)).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    for (s, r) in seeds.iter().zip(&runs) {
        println!(
            "{kind:?} N={n} seed={s}: power {:.4e} {:.4e} W, T {:.4e} J, side-wall impacts {} mean speed {:.5} m/s, \
             regime {}",
            r.power_w[0],
            r.power_w[1],
            r.temperature_j,
            r.side_speeds.len(),
            mean(&r.side_speeds),
            majority(&r.regimes)
        );
    }
    for a in 0..runs.len() {
        for b in a + 1..runs.len() {
            let ks = ks_two_sample(&runs[a].side_speeds, &runs[b].side_speeds, 0.01).unwrap();
            let kz = ks_two_sample(&runs[a].z, &runs[b].z, 0.01).unwrap();
            println!(
                "{kind:?} N={n} seeds {} vs {}: KS side-wall speeds D = {:.4} crit {:.4} p = {:.3}; KS z D = {:.4} p = {:.3}",
                seeds[a], seeds[b], ks.d, ks.critical_d, ks.p_value, kz.d, kz.p_value
            );
        }
    }
}
