//! Physics acceptance tests of the soft-sphere engine (issue 2; PHYSICS.md §1, §6 target 1).
//! Each test states the analytic or thesis value, its tolerance and the source.
#![allow(clippy::unwrap_used)]

use granular::{
    CellMotion, CellPreset, EngineError, GrainInit, Integrator, SimConfig, SoftSphereEngine, Stiffness,
    WallId,
};
use nalgebra::Vector3;

const R: f64 = 0.0005;
const A: f64 = 0.005;
const OMEGA: f64 = 2.0 * std::f64::consts::PI * 10.0;

/// Set S with `n` grains; ε and μ as given.
fn set_s(n: usize, eps: f64, mu: f64) -> SimConfig {
    let mut c = CellPreset::set_s(n).config();
    c.material.restitution = eps;
    c.material.friction = mu;
    c
}

fn grain(pos: [f64; 3], vel: [f64; 3]) -> GrainInit {
    GrainInit { species: 0, pos: Vector3::from(pos), vel: Vector3::from(vel), omega: Vector3::zeros() }
}

/// Measured normal restitution, contact duration (linear interpolation of the zero
/// crossings of the overlap) and peak overlap of a head-on two-grain collision at 2Aω.
fn two_grain_collision(cfg: SimConfig) -> (f64, f64, f64, SoftSphereEngine) {
    let v = 2.0 * A * OMEGA;
    let gap = 0.2 * R;
    let init = [
        grain([-R - gap / 2.0, 0.0, 0.0], [v / 2.0, 0.0, 0.0]),
        grain([R + gap / 2.0, 0.0, 0.0], [-v / 2.0, 0.0, 0.0]),
    ];
    let mut e = SoftSphereEngine::from_grains(cfg, &init).unwrap();
    let overlap = |e: &SoftSphereEngine| {
        let g = e.grains();
        (g.pos[1] - g.pos[0]).norm() - 2.0 * R
    };
    let (mut t_in, mut t_out, mut peak) = (None, None, 0.0f64);
    let mut prev = (e.time_s(), overlap(&e));
    for _ in 0..200_000 {
        e.step().unwrap();
        let cur = (e.time_s(), overlap(&e));
        if prev.1 >= 0.0 && cur.1 < 0.0 {
            t_in = Some(prev.0 + (cur.0 - prev.0) * prev.1 / (prev.1 - cur.1));
        }
        if prev.1 < 0.0 && cur.1 >= 0.0 {
            t_out = Some(prev.0 + (cur.0 - prev.0) * prev.1 / (prev.1 - cur.1));
            break;
        }
        peak = peak.max(-cur.1);
        prev = cur;
    }
    let g = e.grains();
    let eps = (g.vel[1].x - g.vel[0].x) / v;
    (eps, t_out.unwrap() - t_in.unwrap(), peak, e)
}

/// A single grain hitting the fixed x_minus side wall at Aω; returns (ε, Δt_c, peak).
fn wall_collision(cfg: SimConfig) -> (f64, f64, f64) {
    let v = A * OMEGA;
    let x0 = -0.015 + R + 0.1 * R;
    let mut e = SoftSphereEngine::from_grains(cfg, &[grain([x0, 0.0, 0.0], [-v, 0.0, 0.0])]).unwrap();
    let mut last_impact = None;
    let mut peak = 0.0f64;
    for _ in 0..200_000 {
        e.step().unwrap();
        if let Some(c) = e.wall_contacts().first() {
            peak = peak.max(-c.overlap_m);
        }
        if let Some(ev) = e.drain_impacts().into_iter().next() {
            last_impact = Some(ev);
            break;
        }
    }
    let ev = last_impact.unwrap();
    assert_eq!(ev.wall, WallId::X_MINUS);
    let eps = e.grains().vel[0].x / v;
    // Episode steps are whole steps; the duration within one dt.
    (eps, ev.t_end_s - ev.t_start_s + e.dt_s(), peak)
}

/// Closed-form contact duration (eq 2.9) and damped peak overlap for effective mass m.
fn closed_forms(m_eff: f64, k_n: f64, eps: f64, v: f64) -> (f64, f64) {
    let le = eps.ln();
    let root = (std::f64::consts::PI.powi(2) + le * le).sqrt();
    let tc = (m_eff / k_n).sqrt() * root;
    let zeta = -le / root;
    let w0 = (k_n / m_eff).sqrt();
    let s = (1.0 - zeta * zeta).sqrt();
    let peak = v / w0 * (-zeta / s * s.atan2(zeta)).exp();
    (tc, peak)
}

#[test]
fn restitution_grain_grain_and_grain_wall_within_half_percent() {
    // Target: measured ε within 0.5% of the nominal value (issue 2; PHYSICS.md §6 target 1).
    for eps in [0.5, 0.9, 1.0] {
        let (measured, ..) = two_grain_collision(set_s(2, eps, 0.2));
        assert!((measured - eps).abs() <= 0.005 * eps, "grain–grain ε = {eps}: measured {measured}");
        let (measured_w, ..) = wall_collision(set_s(1, eps, 0.2));
        assert!((measured_w - eps).abs() <= 0.005 * eps, "grain–wall ε = {eps}: measured {measured_w}");
    }
}

#[test]
fn contact_duration_and_peak_overlap_match_closed_forms() {
    let m = 4.0 / 3.0 * std::f64::consts::PI * R.powi(3) * 8000.0;
    for eps in [0.5, 0.9, 1.0] {
        let (_, tc, peak, e) = two_grain_collision(set_s(2, eps, 0.2));
        let k_n = e.contact_table().pair(0, 0).k_n;
        let (tc_exact, peak_exact) = closed_forms(m / 2.0, k_n, eps, 2.0 * A * OMEGA);
        // Contact duration within 1% of eq 2.9.
        assert!((tc / tc_exact - 1.0).abs() < 0.01, "ε = {eps}: Δt_c {tc} vs {tc_exact}");
        // Peak overlap within 1% of the damped closed form.
        assert!((peak / peak_exact - 1.0).abs() < 0.01, "ε = {eps}: peak {peak} vs {peak_exact}");
        if eps == 1.0 {
            // Rule 1 (EPL12): maximum overlap R/100 at relative speed 2Aω, within 5%.
            assert!((peak / (R / 100.0) - 1.0).abs() < 0.05, "peak {peak} vs R/100");
        }
        if eps == 0.9 {
            // PHYSICS.md §6 target 1: 0.93–0.98 × R/100 (the damped value is 0.950 × R/100).
            let ratio = peak / (R / 100.0);
            assert!((0.93..=0.98).contains(&ratio), "peak/(R/100) = {ratio}");
        }
    }
    // Grain–wall: duration within 2% (episode counted in whole steps of Δt_c/100·√2).
    let (_, tc_w, _) = wall_collision(set_s(1, 0.9, 0.2));
    let cfg = set_s(1, 0.9, 0.2);
    let e = SoftSphereEngine::from_grains(cfg, &[grain([0.0; 3], [0.0; 3])]).unwrap();
    let pw = *e.contact_table().wall(0);
    let (tc_exact, _) = closed_forms(pw.effective_mass_kg, pw.k_n, 0.9, A * OMEGA);
    assert!((tc_w / tc_exact - 1.0).abs() < 0.02, "wall Δt_c {tc_w} vs {tc_exact}");
}

#[test]
fn uncalibrated_verlet_is_fix_b() {
    // PHYSICS.md §1.6 (b): velocity Verlet with the half-step dashpot gives 0.9008 at Δt_c/100.
    let mut c = set_s(2, 0.9, 0.2);
    c.integration.calibrate_damping = false;
    let (eps, ..) = two_grain_collision(c);
    assert!((eps - 0.9008).abs() < 0.001, "uncalibrated Verlet ε = {eps}");
}

#[test]
fn thesis_literal_scheme_shows_the_erratum_and_calibration_fixes_it() {
    // PHYSICS.md §1.6: the literal scheme at Δt_c/100 measures 0.922 for a nominal 0.9.
    let mut c = set_s(2, 0.9, 0.2);
    c.integration.integrator = Integrator::Thesis;
    c.integration.calibrate_damping = false;
    let (literal, ..) = two_grain_collision(c.clone());
    assert!((literal - 0.922).abs() < 0.004, "literal scheme ε = {literal}");
    // Fix (a): ν calibrated by bisection, ε within 0.5%.
    for eps in [0.5, 0.9, 1.0] {
        c.material.restitution = eps;
        c.integration.calibrate_damping = true;
        let (cal, ..) = two_grain_collision(c.clone());
        assert!((cal - eps).abs() <= 0.005 * eps, "calibrated thesis scheme ε = {eps}: {cal}");
        let (cal_w, ..) = wall_collision({
            let mut w = c.clone();
            w.species[0].count = 1;
            w
        });
        assert!((cal_w - eps).abs() <= 0.005 * eps, "calibrated thesis scheme, wall, ε = {eps}: {cal_w}");
    }
}

/// A closed 10 mm box with the pistons at rest and `n` grains at random velocities.
fn closed_box(n: usize, eps: f64, mu: f64, seed: u64) -> SoftSphereEngine {
    let mut c = set_s(n, eps, mu);
    c.cell.width_x_m = 0.010;
    c.cell.width_y_m = 0.010;
    c.cell.piston_gap_m = 0.010;
    c.cell.bottom.amplitude_m = 0.0;
    c.cell.top.amplitude_m = 0.0;
    c.material.stiffness =
        Stiffness::OverlapAtSpeed { max_overlap_fraction: 0.01, reference_speed_mps: Some(0.63) };
    c.seed = seed;
    let mut e = SoftSphereEngine::new(c).unwrap();
    randomise_velocities(&mut e, 0.3, seed);
    e
}

fn randomise_velocities(e: &mut SoftSphereEngine, scale: f64, seed: u64) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    for v in e.grains_mut().vel.iter_mut() {
        *v = Vector3::new(
            rng.random_range(-scale..scale),
            rng.random_range(-scale..scale),
            rng.random_range(-scale..scale),
        );
    }
}

#[test]
fn elastic_frictionless_gas_conserves_energy() {
    // ε = 1, μ = 0, 200 grains in a closed box: |ΔE|/E < 1e-4 over 1e5 steps (issue 2).
    let mut e = closed_box(200, 1.0, 0.0, 7);
    let e0 = e.kinetic_energy_j() + e.elastic_energy_j();
    let mut worst = 0.0f64;
    for _ in 0..100 {
        e.run_steps(1000).unwrap();
        let en = e.kinetic_energy_j() + e.elastic_energy_j();
        worst = worst.max((en / e0 - 1.0).abs());
    }
    let impacts = e.drain_impacts().len();
    assert!(impacts > 100, "the gas must actually hit the walls ({impacts} impacts)");
    assert!(worst < 1e-4, "relative energy drift {worst:e}");
}

#[test]
fn grain_collisions_conserve_momentum() {
    // A dense cloud in the middle of the main cell, with friction: no wall is touched, so
    // Σ m v is conserved up to rounding (contact forces are exactly antisymmetric).
    let n = 300;
    let mut init = Vec::new();
    let mut k = 0;
    'outer: for ix in 0..7 {
        for iy in 0..7 {
            for iz in 0..7 {
                if k == n {
                    break 'outer;
                }
                let p =
                    [(ix as f64 - 3.0) * 2.2 * R, (iy as f64 - 3.0) * 2.2 * R, (iz as f64 - 3.0) * 2.2 * R];
                let s = ((k * 7919) % 101) as f64 / 101.0 - 0.5;
                init.push(grain(p, [0.3 * s, -0.2 * s, 0.1 * (s * 3.0).sin()]));
                k += 1;
            }
        }
    }
    let mut e = SoftSphereEngine::from_grains(set_s(n, 0.9, 0.5), &init).unwrap();
    let p0 = e.momentum();
    let scale: f64 = e.grains().mass.iter().zip(&e.grains().vel).map(|(m, v)| m * v.norm()).sum();
    let mut touched_wall = false;
    for _ in 0..20_000 {
        e.step().unwrap();
        touched_wall |= !e.wall_contacts().is_empty();
    }
    assert!(!touched_wall);
    assert!(e.kinetic_energy_j() < 0.99 * 0.5 * scale * 0.3, "collisions must have happened");
    let dp = (e.momentum() - p0).norm() / scale;
    assert!(dp < 1e-12, "momentum change {dp:e} of Σ m|v|");
}

#[test]
fn grain_sliding_on_a_wall_ends_rolling() {
    // Analytic: a sphere sliding at v0 on a plane with Coulomb friction ends rolling at
    // v = (5/7) v0 with v = ωR. Tolerance 1% (issue 2).
    let mut c = set_s(1, 0.9, 0.2);
    c.cell.bottom.amplitude_m = 0.0;
    c.cell.top.amplitude_m = 0.0;
    c.material.stiffness =
        Stiffness::OverlapAtSpeed { max_overlap_fraction: 0.01, reference_speed_mps: Some(0.63) };
    let g = 9.81;
    let probe = SoftSphereEngine::from_grains(c.clone(), &[grain([0.0; 3], [0.0; 3])]).unwrap();
    let k_n = probe.contact_table().wall(0).k_n;
    let m = probe.grains().mass[0];
    let z_floor = -c.cell.piston_gap_m / 2.0;
    let z0 = z_floor + R - m * g / k_n;
    let v0 = 0.1;
    let mut e = SoftSphereEngine::from_grains(c, &[grain([-0.01, 0.0, z0], [v0, 0.0, 0.0])]).unwrap();
    e.set_gravity(Box::new(move |_t: f64| Vector3::new(0.0, 0.0, -g)));
    let t_roll = 2.0 * v0 / (7.0 * 0.2 * g);
    let steps = (2.0 * t_roll / e.dt_s()) as u64;
    e.run_steps(steps).unwrap();
    let gr = e.grains();
    let (vx, wy) = (gr.vel[0].x, gr.omega[0].y);
    assert!((vx - wy * R).abs() < 0.01 * vx, "v = {vx}, ωR = {}", wy * R);
    assert!((vx / (5.0 / 7.0 * v0) - 1.0).abs() < 0.01, "v = {vx} vs 5/7 v0");
}

#[test]
fn piston_kinematics_follow_the_drive() {
    // z_bottom = −L/2 + A sin ωt, z_top = +L/2 − A sin ωt (phase opposition, §2.3).
    let e = SoftSphereEngine::new(set_s(10, 0.9, 0.2)).unwrap();
    let w = e.walls();
    for k in 0..50 {
        let t = k as f64 * 0.0037;
        let b = w.bottom.kinematics(t);
        let tp = w.top.kinematics(t);
        let s = (OMEGA * t).sin();
        let cs = (OMEGA * t).cos();
        assert!((b.z_m - (-0.02 + A * s)).abs() < 1e-12);
        assert!((tp.z_m - (0.02 - A * s)).abs() < 1e-12);
        assert!((b.v_mps - A * OMEGA * cs).abs() < 1e-9);
        assert!((b.a_mps2 + A * OMEGA * OMEGA * s).abs() < 1e-6);
        let f = w.frame(t, t);
        assert_eq!(f.z_bottom_m, b.z_m);
        assert_eq!(f.v_top_mps, tp.v_mps);
    }
    // Whole-box mode: the top plate and side walls move with the bottom one.
    let fe = SoftSphereEngine::new(CellPreset::FalconReplica { n: 10 }.config()).unwrap();
    assert_eq!(fe.config().cell.motion, CellMotion::WholeBox);
    let f = fe.walls().frame(0.004, 0.004);
    assert!((f.z_top_m - f.z_bottom_m - 0.010).abs() < 1e-15);
    assert_eq!(f.box_vz_mps, f.v_bottom_mps);
}

#[test]
fn four_thousand_grains_stay_in_the_cell_for_two_periods() {
    // Set S, N = 4000, 2 driving periods at paper fidelity: no grain escapes (the engine
    // checks every step and returns GrainEscaped otherwise), none above the pistons.
    let mut e = SoftSphereEngine::new(set_s(4000, 0.9, 0.2)).unwrap();
    let steps = (0.2 / e.dt_s()).ceil() as u64;
    e.run_steps(steps).unwrap();
    let f = e.wall_frame();
    for p in &e.grains().pos {
        assert!(p.x.abs() <= 0.015 && p.y.abs() <= 0.015);
        assert!(p.z > f.z_bottom_m && p.z < f.z_top_m);
    }
    assert!(e.drain_impacts().len() > 1000, "the pistons must have driven the grains");
    // Memory: under 1 KiB of engine state per grain.
    let per_grain = e.memory_bytes() as f64 / 4000.0;
    assert!(per_grain < 1024.0, "{per_grain} bytes per grain");
}

fn state_bits(e: &SoftSphereEngine) -> Vec<u64> {
    let g = e.grains();
    g.pos
        .iter()
        .chain(&g.vel)
        .chain(&g.omega)
        .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
        .chain(g.orientation.iter().flat_map(|q| q.coords.iter().map(|x| x.to_bits()).collect::<Vec<_>>()))
        .collect()
}

#[test]
fn bit_identical_with_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            // 10 000 grains: split into 2 chunks on 1 thread and 3 on 2 threads (chunks hold
            // at least MIN_CHUNK_GRAINS), so the partition really differs.
            let mut e = SoftSphereEngine::new(set_s(10_000, 0.9, 0.2)).unwrap();
            randomise_velocities(&mut e, 2.0 * A * OMEGA, 3);
            e.run_steps(1000).unwrap();
            (state_bits(&e), e.wall_forces_n().to_vec(), e.drain_impacts().len())
        })
    };
    let (a, fa, ia) = run(1);
    let (b, fb, ib) = run(2);
    assert_eq!(ia, ib);
    assert!(ia > 0, "the test must exercise wall contacts");
    assert_eq!(fa, fb);
    assert!(a == b, "state differs between 1 and 2 threads");
}

#[test]
fn bad_configurations_are_rejected_naming_the_field() {
    let base = set_s(100, 0.9, 0.2);
    type Mutation = Box<dyn Fn(&mut SimConfig)>;
    let cases: Vec<(&str, Mutation)> = vec![
        ("species[0].radius_m", Box::new(|c| c.species[0].radius_m = 0.0)),
        ("species[0].radius_m", Box::new(|c| c.species[0].radius_m = -1e-3)),
        ("species[0].radius_m", Box::new(|c| c.species[0].radius_m = f64::NAN)),
        ("material.restitution", Box::new(|c| c.material.restitution = 0.0)),
        ("material.restitution", Box::new(|c| c.material.restitution = 1.2)),
        ("material.restitution", Box::new(|c| c.material.restitution = f64::NAN)),
        ("cell.piston_gap_m", Box::new(|c| c.cell.bottom.amplitude_m = 0.02)), // pistons meet
        ("cell.piston_gap_m", Box::new(|c| c.cell.piston_gap_m = 0.058)),      // leave the vessel
        ("species[].count", Box::new(|c| c.species[0].count = 200_000)),       // do not fit
        ("integration.steps_per_contact", Box::new(|c| c.integration.steps_per_contact = 5.0)),
        ("cell.frequency_hz", Box::new(|c| c.cell.frequency_hz = f64::INFINITY)),
        ("cell.bottom.phase_rad", Box::new(|c| c.cell.bottom.phase_rad = f64::NAN)),
        ("material.friction", Box::new(|c| c.material.friction = -0.1)),
    ];
    for (field, mutate) in cases {
        let mut c = base.clone();
        mutate(&mut c);
        match SoftSphereEngine::new(c) {
            Err(EngineError::Config(err)) => {
                assert_eq!(err.field, field, "{err}");
                assert!(!err.limit.is_empty());
            }
            other => panic!("{field}: expected a configuration error, got {other:?}"),
        }
    }
}

#[test]
fn nan_and_runaway_during_a_run_stop_it_with_an_error() {
    let mut e = SoftSphereEngine::new(set_s(50, 0.9, 0.2)).unwrap();
    e.run_steps(10).unwrap();
    e.grains_mut().vel[7].y = f64::NAN;
    assert!(matches!(e.step(), Err(EngineError::NonFinite { grain: 7, .. })));
    let mut e = SoftSphereEngine::new(set_s(50, 0.9, 0.2)).unwrap();
    e.grains_mut().vel[3].x = 1.0e3;
    match e.step() {
        Err(EngineError::EnergyRunaway { .. }) | Err(EngineError::GrainEscaped { .. }) => {}
        other => panic!("expected a runaway error, got {other:?}"),
    }
}

#[test]
fn no_panic_on_random_configurations() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let specials = [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-12, 1e12, 0.5];
    for _ in 0..300 {
        let mut c = set_s(rng.random_range(0..2000), 0.9, 0.2);
        let pick = |x: &mut f64, rng: &mut rand_chacha::ChaCha8Rng| {
            if rng.random_bool(0.3) {
                *x = if rng.random_bool(0.5) {
                    specials[rng.random_range(0..specials.len())]
                } else {
                    *x * rng.random_range(0.0..3.0)
                };
            }
        };
        pick(&mut c.species[0].radius_m, &mut rng);
        pick(&mut c.species[0].density_kg_m3, &mut rng);
        pick(&mut c.cell.piston_gap_m, &mut rng);
        pick(&mut c.cell.width_x_m, &mut rng);
        pick(&mut c.cell.bottom.amplitude_m, &mut rng);
        pick(&mut c.cell.frequency_hz, &mut rng);
        pick(&mut c.material.restitution, &mut rng);
        pick(&mut c.material.friction, &mut rng);
        pick(&mut c.integration.steps_per_contact, &mut rng);
        let r = std::panic::catch_unwind(|| {
            if let Ok(mut e) = SoftSphereEngine::new(c.clone()) {
                let _ = e.run_steps(20);
            }
        });
        assert!(r.is_ok(), "panicked on {c:?}");
    }
}
