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
//! * side-wall impact normal-speed distributions. In CI (one seed per engine): two-sample
//!   KS at α = 0.01. In the long run: a permutation test over several seeds per engine
//!   ([`permutation_ks`]), because the impacts of one run are correlated and the plain KS
//!   test already rejects two runs of the *same* engine from different seeds about half the
//!   time from N = 2500 on (docs/decisions/0005-event-driven-engine.md).
//!
//! CI size: N = 400, 0.5 s warm-up, 1 s measured, fast DEM fidelity. The long documented
//! run (`CROSSCHECK_N=1000,2500,3500,5000 CROSSCHECK_WARMUP_S=… CROSSCHECK_MEASURE_S=…
//! CROSSCHECK_DEM_SEEDS=11,12,13 CROSSCHECK_EVENT_SEEDS=11,12,13,14,15,16
//! cargo test -p sim_node --test engine_crosscheck -- --ignored --nocapture
//! event_engine_matches_soft_spheres_long_run`) prints the same table for the grain
//! counts, the regime through the warm-up, and the per-seed figures. `CROSSCHECK_DUMP=DIR`
//! writes every measured impact (CSV) and the pooled z values of each run into DIR.
#![allow(clippy::unwrap_used)]

use granular::diagnostics::{classify_regime, ks_two_sample, CellExtent, RegimeConfig, ZRange};
use granular::event::EventEngine;
use granular::{CellPreset, Engine, EngineKind, Fidelity, SimConfig, SoftSphereEngine, WallId};
use sim_node::instrument::{Instrument, InstrumentConfig, Output, OutputSink, Piston};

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
                        ev.impulse_normal_n_s,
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
        let name = if kind == EngineKind::Dem { "dem" } else { "event" };
        let tag = format!("{dir}/{name}_n{n}_w{warmup_s}_s{seed}");
        let mut csv = String::from("grain,wall,t_start_s,t_end_s,normal_speed_mps,impulse_normal_n_s\n");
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

/// Side-wall impact speeds: a permutation test on the KS distances between runs. The
/// impacts of one run are not independent (the same grains, one realisation of the density
/// and temperature fields over the window), so a two-sample KS test between two runs of the
/// *same* engine from different seeds already rejects at α = 0.01 about half the time at
/// N ≥ 2500 (docs/decisions/0005). Under "both engines sample one distribution" the engine
/// labels are exchangeable: the statistic (mean KS D between runs of different engines)
/// − (mean D between runs of the same engine) is compared with its value under every
/// relabelling of the runs. Returns (statistic, p, cross-engine Ds, same-engine Ds, labellings).
fn permutation_ks(dem: &[&[f64]], ev: &[&[f64]]) -> (f64, f64, Vec<f64>, Vec<f64>, usize) {
    let all: Vec<&[f64]> = dem.iter().chain(ev).copied().collect();
    let k = all.len();
    let mut d = vec![vec![0.0; k]; k];
    for a in 0..k {
        for b in a + 1..k {
            let v = ks_two_sample(all[a], all[b], 0.01).unwrap().d;
            d[a][b] = v;
            d[b][a] = v;
        }
    }
    let stat = |is_dem: &[bool]| {
        let (mut cross, mut within) = (Vec::new(), Vec::new());
        for a in 0..k {
            for b in a + 1..k {
                if is_dem[a] == is_dem[b] {
                    within.push(d[a][b])
                } else {
                    cross.push(d[a][b])
                }
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        (mean(&cross) - mean(&within), cross, within)
    };
    let labels: Vec<bool> = (0..k).map(|i| i < dem.len()).collect();
    let (s0, cross, within) = stat(&labels);
    // Every choice of dem.len() runs out of k (C(9, 3) = 84 for 3 + 6 runs).
    let (mut at_least, mut total) = (0usize, 0usize);
    for mask in 0u32..(1 << k) {
        if mask.count_ones() as usize != dem.len() {
            continue;
        }
        let lab: Vec<bool> = (0..k).map(|i| mask & (1 << i) != 0).collect();
        total += 1;
        if stat(&lab).0 >= s0 - 1e-12 {
            at_least += 1;
        }
    }
    (s0, at_least as f64 / total as f64, cross, within, total)
}

/// Runs both engines (the first seed of each list for the single-run comparisons, every
/// seed for the side-wall permutation test) and returns the failures (empty when every
/// check holds). `each_tol`: tolerance on each piston's power; the mean of the two pistons
/// (statistically equal in this symmetric cell) must always agree within 10 %. With a single
/// seed per engine (the CI size) the side-wall speeds take the plain two-sample KS test.
fn compare(
    n: usize,
    warmup_s: f64,
    measure_s: f64,
    each_tol: f64,
    dem_seeds: &[u64],
    ev_seeds: &[u64],
) -> Vec<String> {
    let dem_runs: Vec<Measured> =
        dem_seeds.iter().map(|&s| run(EngineKind::Dem, n, warmup_s, measure_s, s)).collect();
    let ev_runs: Vec<Measured> =
        ev_seeds.iter().map(|&s| run(EngineKind::Event, n, warmup_s, measure_s, s)).collect();
    let (dem, ev) = (&dem_runs[0], &ev_runs[0]);
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-300);
    let mut bad = Vec::new();
    let p = [rel(dem.power_w[0], ev.power_w[0]), rel(dem.power_w[1], ev.power_w[1])];
    let t = rel(dem.temperature_j, ev.temperature_j);
    let kz = ks_two_sample(&dem.z, &ev.z, 0.01).unwrap();
    let ks_side = ks_two_sample(&dem.side_speeds, &ev.side_speeds, 0.01).unwrap();
    let ks_piston = ks_two_sample(&dem.piston_speeds, &ev.piston_speeds, 0.01).unwrap();
    let (rd, re) = (majority(&dem.regimes), majority(&ev.regimes));
    for (name, m) in [("dem", dem), ("event", ev)] {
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
    let ensemble = dem_runs.len() + ev_runs.len() > 2;
    if ensemble {
        let ds: Vec<&[f64]> = dem_runs.iter().map(|m| m.side_speeds.as_slice()).collect();
        let es: Vec<&[f64]> = ev_runs.iter().map(|m| m.side_speeds.as_slice()).collect();
        let (s0, pv, cross, within, total) = permutation_ks(&ds, &es);
        let f = |v: &[f64]| v.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" ");
        println!(
            "N={n} side-wall speeds over seeds dem {dem_seeds:?} event {ev_seeds:?}: KS D between engines [{}], \
             within an engine [{}]; mean(cross) - mean(within) = {s0:+.4}, permutation p = {pv:.3} ({total} labellings)",
            f(&cross),
            f(&within)
        );
        for (name, runs) in [("dem", &dem_runs), ("event", &ev_runs)] {
            let m: Vec<String> = runs
                .iter()
                .map(|r| {
                    let v = &r.side_speeds;
                    format!("{:.5}", v.iter().sum::<f64>() / v.len().max(1) as f64)
                })
                .collect();
            let pw: Vec<String> =
                runs.iter().map(|r| format!("{:.4e}", 0.5 * (r.power_w[0] + r.power_w[1]))).collect();
            let tg: Vec<String> = runs.iter().map(|r| format!("{:.4e}", r.temperature_j)).collect();
            println!(
                "N={n} {name} per seed: mean side-wall speed [{}] m/s, mean power [{}] W, T [{}] J",
                m.join(" "),
                pw.join(" "),
                tg.join(" ")
            );
        }
        // α = 0.05: with 3 + 6 runs the smallest attainable p is 1/84.
        if total >= 20 && pv < 0.05 {
            bad.push(format!(
                "N = {n}: side-wall impact speeds differ between engines beyond the seed-to-seed spread \
                 (permutation p = {pv:.3})"
            ));
        }
    } else if ks_side.rejects {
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
    let bad = compare(400, 0.5, 1.0, 0.20, &[SEED], &[SEED]);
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
    let seeds = |var: &str, default: &str| -> Vec<u64> {
        std::env::var(var)
            .unwrap_or_else(|_| default.into())
            .split(',')
            .filter_map(|s| s.trim().parse().ok())
            .collect()
    };
    let dem_seeds = seeds("CROSSCHECK_DEM_SEEDS", "11,12,13");
    let ev_seeds = seeds("CROSSCHECK_EVENT_SEEDS", "11,12,13,14,15,16");
    let mut bad = Vec::new();
    for n in ns {
        bad.extend(compare(n, w, m, 0.10, &dem_seeds, &ev_seeds));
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
        let w: Vec<String> =
            r.warmup_regimes.iter().map(|(t, g, c)| format!("{t:.2} s {g} ({c:.2})")).collect();
        println!(
            "{kind:?} N={n} seed={s} regime during the warm-up (central density ratio): {}",
            w.join(", ")
        );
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

/// The permutation test rejects runs of one engine drawn from a distribution scaled by 5 %
/// (p = 1/84, the smallest possible) and accepts runs that all sample one distribution.
#[test]
fn permutation_ks_detects_a_scale_shift_and_accepts_exchangeable_runs() {
    // Exponential samples from a 64-bit LCG: one independent stream per run.
    let sample = |seed: u64, scale: f64| -> Vec<f64> {
        let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..5000)
            .map(|_| {
                x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                let u = ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
                -scale * u.ln()
            })
            .collect()
    };
    fn refs(v: &[Vec<f64>]) -> Vec<&[f64]> {
        v.iter().map(Vec::as_slice).collect()
    }
    let ev: Vec<Vec<f64>> = (0..6).map(|s| sample(100 + s, 1.0)).collect();
    let ev_refs: Vec<&[f64]> = ev.iter().map(Vec::as_slice).collect();
    let shifted: Vec<Vec<f64>> = (0..3).map(|s| sample(200 + s, 1.05)).collect();
    let same: Vec<Vec<f64>> = (0..3).map(|s| sample(300 + s, 1.0)).collect();
    let (_, p_shift, _, _, total) = permutation_ks(&refs(&shifted), &ev_refs);
    assert_eq!(total, 84);
    assert!(p_shift <= 1.0 / 84.0 + 1e-12, "p = {p_shift}");
    let (_, p_same, _, _, _) = permutation_ks(&refs(&same), &ev_refs);
    assert!(p_same > 0.05, "p = {p_same}");
}
