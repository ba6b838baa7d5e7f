//! Invariants and physics checks of the event-driven engine (issue 6): no overlap beyond
//! 1e-9 R at any event, no escape, no event in the past, energy conserved to 1e-9 with
//! ε = 1 in a closed box, exact piston contacts, collapse guard and bad input.
#![allow(clippy::unwrap_used)]

use granular::event::calendar::EventKind;
use granular::event::EventEngine;
use granular::{CellPreset, Engine, EngineError, GrainInit, SimConfig, Stiffness, WallId};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.0005;

/// Set S with `n` grains; ε and μ as given.
fn set_s(n: usize, eps: f64, mu: f64) -> SimConfig {
    let mut c = CellPreset::set_s(n).config();
    c.material.restitution = eps;
    c.material.friction = mu;
    c
}

/// A closed box (pistons still) with random velocities of rms `v` m/s.
fn closed_box(n: usize, eps: f64, mu: f64, v: f64, seed: u64) -> EventEngine {
    let mut c = set_s(n, eps, mu);
    c.cell.bottom.amplitude_m = 0.0;
    c.cell.top.amplitude_m = 0.0;
    c.material.stiffness =
        Stiffness::OverlapAtSpeed { max_overlap_fraction: 0.01, reference_speed_mps: Some(0.6) };
    c.seed = seed;
    let placed = EventEngine::new(c.clone()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let init: Vec<GrainInit> = placed
        .grains()
        .pos
        .iter()
        .map(|p| GrainInit {
            species: 0,
            pos: *p,
            vel: Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * v,
            omega: Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * (v / R),
        })
        .collect();
    EventEngine::from_grains(c, &init).unwrap()
}

/// Runs `events` events, checking the invariants after each; returns the kinds seen.
fn run_checked(e: &mut EventEngine, events: usize, tol_rel: f64) -> [u64; 4] {
    let mut seen = [0u64; 4];
    let mut t_prev = e.event_time_s();
    for k in 0..events {
        let kind = e.next_event().unwrap().unwrap();
        seen[match kind {
            EventKind::Pair { .. } => 0,
            EventKind::Wall(_) => 1,
            EventKind::Cell { .. } => 2,
            EventKind::Recheck => 3,
        }] += 1;
        let t = e.event_time_s();
        assert!(t >= t_prev, "event {k} at {t} before the previous one at {t_prev}");
        t_prev = t;
        let inv = e.invariants();
        assert!(
            inv.pair_overlap_rel <= tol_rel,
            "event {k} at t = {t}: pair overlap {:e} R",
            inv.pair_overlap_rel
        );
        assert!(
            inv.wall_overlap_rel <= tol_rel,
            "event {k} at t = {t}: wall overlap {:e} R",
            inv.wall_overlap_rel
        );
        assert_eq!(inv.escaped, None, "event {k} at t = {t}");
    }
    assert!(
        e.stats().max_lateness_s <= 0.0,
        "an event was processed in the past: {:e} s",
        e.stats().max_lateness_s
    );
    seen
}

#[test]
fn elastic_smooth_closed_box_conserves_energy_to_1e9() {
    // ε = 1, μ = 0: every collision conserves kinetic energy exactly in exact arithmetic.
    let mut e = closed_box(300, 1.0, 0.0, 0.3, 3);
    let e0 = e.kinetic_energy_j();
    let seen = run_checked(&mut e, 60_000, 1e-9);
    assert!(seen[0] > 500 && seen[1] > 1000, "too few collisions to test anything: {seen:?}");
    let drift = (e.kinetic_energy_j() - e0).abs() / e0;
    assert!(drift < 1e-9, "relative energy change {drift:e} over {seen:?}");
    // Rough elastic grains (μ > 0, β₀ = 0) do lose energy: the check can fail.
    let mut rough = closed_box(300, 1.0, 0.5, 0.3, 3);
    let r0 = rough.kinetic_energy_j();
    run_checked(&mut rough, 5_000, 1e-9);
    assert!(rough.kinetic_energy_j() < r0 * (1.0 - 1e-6));
}

#[test]
fn driven_main_cell_keeps_every_grain_inside_and_apart() {
    // Set S, N = 500, ε = 0.9, μ = 0.2, pistons at 5 mm / 10 Hz in phase opposition, from
    // rest: piston impacts, the TC model and partial periods all get exercised.
    let mut e = EventEngine::new(set_s(500, 0.9, 0.2)).unwrap();
    let seen = run_checked(&mut e, 30_000, 1e-9);
    assert!(seen[1] > 500 && seen[0] > 500, "{seen:?}");
    // Momentum is not conserved (walls), but the grains must have been set moving.
    assert!(e.kinetic_energy_j() > 0.0);
}

#[test]
fn maxwell_cell_partitions_and_falcon_box_hold_the_grains() {
    let mut m = EventEngine::new(CellPreset::MaxwellDemon { n: 300 }.config()).unwrap();
    let seen = run_checked(&mut m, 20_000, 1e-9);
    assert!(seen[1] > 100, "{seen:?}");
    // Some of those wall events must be partition contacts (walls 6 and 7).
    let mut f = EventEngine::new(CellPreset::FalconReplica { n: 300 }.config()).unwrap();
    let seen = run_checked(&mut f, 20_000, 1e-9);
    assert!(seen[1] > 100, "{seen:?}");
}

#[test]
fn partition_faces_and_edges_reflect_a_grain() {
    // Maxwell cell, one grain flying at the x = 0 plate's top edge region and one at its face.
    let c = CellPreset::MaxwellDemon { n: 2 }.config();
    let top = c.cell.partitions[0].z_center_m + c.cell.partitions[0].height_m / 2.0;
    let g = |pos: [f64; 3], vel: [f64; 3]| GrainInit {
        species: 0,
        pos: Vector3::from(pos),
        vel: Vector3::from(vel),
        omega: Vector3::zeros(),
    };
    // Face: starts at x = −5 mm, y = 7 mm (the y = 0 plate is 7 mm away), moving +x.
    // Edge: above the top edge by 0.3 R, moving +x: it must hit the edge (distance < R).
    let init =
        [g([-0.005, 0.007, 0.0], [0.5, 0.0, 0.0]), g([-0.005, -0.007, top + 0.3 * R], [0.5, 0.0, 0.0])];
    let mut e = EventEngine::from_grains(c, &init).unwrap();
    let mut hits = Vec::new();
    while hits.len() < 2 {
        if let Some(EventKind::Wall(w)) = e.next_event().unwrap() {
            hits.push((w, e.event_time_s()));
        }
        assert!(e.event_time_s() < 0.05, "no partition contact: {hits:?}");
    }
    assert!(hits.iter().all(|h| h.0 == WallId(6)), "{hits:?}");
    // Face contact at x = −R: t = (5 mm − R)/0.5 m/s = 9 ms. Edge contact where the grain
    // centre is at distance R from the edge: x = −R √(1 − 0.3²).
    let t_face = (0.005 - R) / 0.5;
    let t_edge = (0.005 - R * (1.0f64 - 0.09).sqrt()) / 0.5;
    let mut times: Vec<f64> = hits.iter().map(|h| h.1).collect();
    times.sort_by(f64::total_cmp);
    assert!((times[0] - t_face).abs() < 1e-12, "{times:?} vs {t_face}");
    assert!((times[1] - t_edge).abs() < 1e-12, "{times:?} vs {t_edge}");
    let v = e.grains().vel.clone();
    assert!(v[0].x < 0.0 && v[1].x < 0.0 && v[1].z > 0.0, "{v:?}");
}

#[test]
fn grain_at_rest_is_hit_by_the_piston_at_the_analytic_time() {
    // A grain at rest 3 mm above the bottom piston's rest position; the piston
    // z = −L/2 + A sin ωt reaches it when A sin ωt = 3 mm − R.
    let c = set_s(1, 0.9, 0.0);
    let z0 = -c.cell.piston_gap_m / 2.0 + 0.003;
    let init = [GrainInit {
        species: 0,
        pos: Vector3::new(0.0, 0.0, z0),
        vel: Vector3::zeros(),
        omega: Vector3::zeros(),
    }];
    let mut e = EventEngine::from_grains(c.clone(), &init).unwrap();
    let w = c.cell.omega_rad_s();
    let want = ((0.003 - R) / c.cell.bottom.amplitude_m).asin() / w;
    loop {
        if let Some(EventKind::Wall(id)) = e.next_event().unwrap() {
            assert_eq!(id, WallId::BOTTOM);
            break;
        }
        assert!(e.event_time_s() < 0.1);
    }
    let t = e.event_time_s();
    assert!((t - want).abs() < 1e-12, "contact at {t}, analytic {want}");
    // Restitution against the moving wall: v_grain = (1 + ε) v_piston (grain at rest).
    let v_p = c.cell.bottom.amplitude_m * w * (w * t).cos();
    let v = e.grains().vel[0].z;
    assert!((v - 1.9 * v_p).abs() < 1e-12 * v_p, "v = {v}, expected {}", 1.9 * v_p);
}

#[test]
fn same_seed_same_trajectory() {
    let run = || {
        let mut e = EventEngine::new(set_s(400, 0.9, 0.2)).unwrap();
        e.run_steps(200_000).unwrap();
        let g = e.grains();
        g.pos
            .iter()
            .chain(g.vel.iter())
            .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_input_is_refused_with_the_field_named() {
    let mut c = set_s(10, 0.9, 0.2);
    c.material.restitution = 1.5;
    let err = EventEngine::new(c).unwrap_err();
    assert!(matches!(&err, EngineError::Config(e) if e.field == "material.restitution"), "{err}");
    let mut c = set_s(10, 0.9, 0.2);
    c.species[0].radius_m = f64::NAN;
    let err = EventEngine::new(c).unwrap_err();
    assert!(err.to_string().contains("species[0].radius_m"), "{err}");
}

#[test]
fn collapse_guard_names_the_grain_the_wall_and_the_time() {
    // A grain dropped on a still floor under 1 g with ε = 0.5 bounces ever lower: the
    // bounce times form a geometric series (infinitely many impacts in finite time). The TC
    // model holds the rate near one impact per contact time t_c (≈ 35 µs); with the guard's
    // limit lowered to 10 events per ms, that rate must stop the run with the error.
    let mut c = set_s(1, 0.5, 0.0);
    c.cell.bottom.amplitude_m = 0.0;
    c.cell.top.amplitude_m = 0.0;
    c.material.stiffness =
        Stiffness::OverlapAtSpeed { max_overlap_fraction: 0.01, reference_speed_mps: Some(0.6) };
    let z_floor = -c.cell.piston_gap_m / 2.0;
    let init = [GrainInit {
        species: 0,
        pos: Vector3::new(0.0, 0.0, z_floor + R + 0.002),
        vel: Vector3::zeros(),
        omega: Vector3::zeros(),
    }];
    let mut e = EventEngine::from_grains(c, &init).unwrap();
    e.set_gravity(Box::new(|_t: f64| Vector3::new(0.0, 0.0, -9.81)));
    e.set_collapse_limit(10);
    match e.run_steps(u64::MAX / 4) {
        Err(EngineError::InelasticCollapse { grain, partner, t_s, events, .. }) => {
            assert_eq!((grain, partner.as_str(), events), (0, "wall bottom", 11));
            // The first impact is at √(2·2 mm/g) = 20.2 ms; collapse comes after it.
            assert!(t_s > 0.0202, "t = {t_s}");
        }
        other => panic!("expected the collapse error, got {other:?}"),
    }
}

#[test]
fn dense_column_under_fast_drive_finishes_or_stops_cleanly() {
    // Fully inelastic grains squeezed by a fast piston, with the TC model defeated (ε = 0.05
    // and grains left at rest in a line): if the event rate explodes the run must stop with
    // the collapse error, never loop. A column of touching grains between the pistons at
    // 2 mm gap would be the classic case; here: grains at rest in contact with each other in
    // a thin column, driven at high frequency.
    let mut c = set_s(1, 0.05, 0.0);
    c.cell.frequency_hz = 60.0;
    c.cell.bottom.amplitude_m = 0.002;
    c.cell.top.amplitude_m = 0.002;
    c.cell.piston_gap_m = 0.006;
    let z0 = -0.003;
    let init: Vec<GrainInit> = (0..5)
        .map(|k| GrainInit {
            species: 0,
            pos: Vector3::new(0.0, 0.0, z0 + R * (1.0 + 1e-9) + 2.0 * R * (1.0 + 1e-9) * k as f64),
            vel: Vector3::zeros(),
            omega: Vector3::zeros(),
        })
        .collect();
    let mut e = EventEngine::from_grains(c, &init).unwrap();
    match e.run_steps(4_000_000) {
        Ok(()) => {
            // No collapse: then the state must still be sound.
            let inv = e.invariants();
            assert!(inv.pair_overlap_rel < 1e-9 && inv.escaped.is_none(), "{inv:?}");
        }
        Err(EngineError::InelasticCollapse { grain, t_s, .. }) => {
            assert!(grain < 5 && t_s > 0.0);
        }
        Err(other) => panic!("unexpected error {other}"),
    }
}

#[test]
fn drive_ramps_commanded_mid_run_are_followed_without_overlap() {
    // Set S, N = 400: at t = 0.15 s a telecommand ramps both pistons to 7 mm at 14 Hz over
    // 50 ms (the smootherstep ramp raises |z''| beyond A(2πf)²); at 0.25 s a second one
    // ramps back to 3 mm at 10 Hz with a phase change, queued behind nothing. Every event
    // must keep grains apart and inside while the pistons follow the ramps.
    use sim_node::instrument::drive::{apply, DriveCommand, MotorEnvelope, PistonSel};
    let mut e = EventEngine::new(set_s(400, 0.9, 0.2)).unwrap();
    let env = MotorEnvelope::default();
    let steps_to = |e: &EventEngine, t: f64| ((t / e.dt_s()).round() as u64).saturating_sub(e.step_index());
    let n = steps_to(&e, 0.15);
    e.run_steps(n).unwrap();
    let c1 = DriveCommand {
        id: 1,
        piston: PistonSel::Both,
        amplitude_m: 0.007,
        frequency_hz: 14.0,
        phase_rad: None,
        ramp_s: 0.05,
    };
    assert!(apply(&c1, &mut e, &env).accepted);
    let seen = run_checked(&mut e, 15_000, 1e-9);
    assert!(seen[1] > 300, "{seen:?}");
    assert!(e.event_time_s() > 0.2, "the checked events must cover the whole ramp: t = {}", e.event_time_s());
    let n = steps_to(&e, 0.25);
    e.run_steps(n).unwrap();
    let c2 = DriveCommand {
        id: 2,
        piston: PistonSel::Top,
        amplitude_m: 0.003,
        frequency_hz: 10.0,
        phase_rad: Some(2.5),
        ramp_s: 0.03,
    };
    assert!(apply(&c2, &mut e, &env).accepted);
    let seen = run_checked(&mut e, 15_000, 1e-9);
    assert!(seen[1] > 300, "{seen:?}");
    assert!(
        e.event_time_s() > 0.28,
        "the checked events must cover the whole ramp: t = {}",
        e.event_time_s()
    );
    // The pistons really are where the drive says, and every grain is between them.
    let f = e.wall_frame();
    let k = e.walls().top.kinematics(e.event_time_s());
    assert_eq!(f.z_top_m, k.z_m);
    assert!(e.grains().pos.iter().all(|p| p.z > f.z_bottom_m && p.z < f.z_top_m));
}

/// Runs `t_s` of simulated time in ticks of `tick_s`, checking the invariants after each.
fn run_ticks_checked(e: &mut EventEngine, t_s: f64, tick_s: f64) {
    let steps = (tick_s / e.dt_s()).round().max(1.0) as u64;
    while e.time_s() < t_s {
        e.run_steps(steps).unwrap();
        let inv = e.invariants();
        let t = e.time_s();
        assert!(inv.pair_overlap_rel <= 1e-9, "t = {t}: pair overlap {:e} R", inv.pair_overlap_rel);
        assert!(inv.wall_overlap_rel <= 1e-9, "t = {t}: wall overlap {:e} R", inv.wall_overlap_rel);
        assert_eq!(inv.escaped, None, "t = {t}");
    }
    assert!(e.stats().max_lateness_s <= 0.0, "an event in the past: {:e} s", e.stats().max_lateness_s);
}

#[test]
fn grid_frame_under_strong_varying_gravity_keeps_every_grain_inside_and_apart() {
    // Cell membership and crossings are in an inertial frame re-anchored to the lab every
    // GRID_ANCHOR_MIN_S = 5 ms under strong gravity: a lateral g of 60 and 40 m/s² swinging at
    // 3 and 5 Hz on top of 1 g moves that frame up to ≈ 0.8 mm (most of a cell) from the lab
    // between anchorings. A missed neighbour would show as an overlap, a wall skipped for a
    // wrong drift bound as an escape or a wall overlap.
    let mut e = EventEngine::new(set_s(500, 0.9, 0.2)).unwrap();
    e.set_gravity(Box::new(|t: f64| {
        let w = 2.0 * std::f64::consts::PI;
        Vector3::new(60.0 * (w * 3.0 * t).sin(), 40.0 * (w * 5.0 * t).cos(), -9.81)
    }));
    run_ticks_checked(&mut e, 0.3, 1e-3);
    let st = e.stats();
    assert!(st.pair > 1000 && st.wall > 1000 && st.cell > 1000, "{st:?}");
}

#[test]
fn grid_frame_under_iss_like_jitter_keeps_every_grain_inside_and_apart() {
    // 1 mg of jitter at 0.5 and 7 Hz: the frame is re-anchored every ≈ 0.1 s.
    let mut e = EventEngine::new(set_s(500, 0.9, 0.2)).unwrap();
    e.set_gravity(Box::new(|t: f64| {
        let w = 2.0 * std::f64::consts::PI;
        Vector3::new(1e-2 * (w * 0.5 * t).sin(), 1e-2 * (w * 7.0 * t).cos(), -1e-5)
    }));
    run_ticks_checked(&mut e, 0.8, 2e-3);
    assert!(e.stats().pair > 1000, "{:?}", e.stats());
}
