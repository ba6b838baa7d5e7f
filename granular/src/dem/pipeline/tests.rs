//! The half-list force pass against a brute-force full-list sum.

#![allow(clippy::unwrap_used)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::model::contact::contact_force;
use crate::model::CellPreset;

fn bits(v: &Vector3<f64>) -> [u64; 3] {
    [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
}

/// A dense, heavily overlapping pack in the corner of the bottom piston and a side wall:
/// the half-list force pass (each pair once, loads sorted per grain) must give exactly
/// the bits of the brute-force full-list sum it replaced (every j ≠ i ascending, each
/// pair evaluated from both sides, then the walls in order), on the full-rewrite pass
/// (new lists, g ≠ 0) and on the next pass that only rewrites loaded grains.
#[test]
fn half_list_forces_match_a_brute_force_full_list_sum() {
    let cfg = CellPreset::set_s(1).config();
    let r = cfg.species[0].radius_m;
    let walls = Walls::from_config(&cfg.cell);
    let z0 = walls.frame(0.0, 0.0).z_bottom_m;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut v =
        |s: f64| Vector3::new(rng.random_range(-s..s), rng.random_range(-s..s), rng.random_range(-s..s));
    let init: Vec<GrainInit> = (0..400)
        .map(|_| {
            let p = v(1.0);
            GrainInit {
                species: 0,
                pos: Vector3::new(
                    walls.half_x_m - 3.0 * r * (1.0 + p.x),
                    4.0 * r * p.y,
                    z0 + 3.0 * r * (1.0 + p.z),
                ),
                vel: v(0.5),
                omega: v(300.0),
            }
        })
        .collect();
    let mut e = SoftSphereEngine::from_grains(cfg, &init).unwrap();
    let frame = e.walls.frame(0.0, 0.0);
    let gvec = Vector3::new(0.1, -0.2, -9.81);
    e.maybe_rebuild(f64::INFINITY, Some(f64::INFINITY), &frame);
    for pass in 0..2 {
        e.compute_forces(&frame, gvec);
        let g = &e.grains;
        let mut contacts = 0;
        for i in 0..g.len() {
            let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
            for j in (0..g.len()).filter(|&j| j != i) {
                let d = g.pos[i] - g.pos[j];
                let sum_r = g.radius[i] + g.radius[j];
                let d2 = d.norm_squared();
                if d2 >= sum_r * sum_r {
                    continue;
                }
                contacts += 1;
                let dist = d2.sqrt();
                let p = e.table.pair(g.species[i], g.species[j]);
                let rw = g.omega[i] * g.radius[i] + g.omega[j] * g.radius[j];
                let cf = contact_force(d, dist, dist - sum_r, g.radius[i], g.vel[i] - g.vel[j], rw, p);
                f += cf.force_n;
                m += cf.torque_nm;
            }
            let pw = e.table.wall(g.species[i]);
            for_each_wall_contact(&e.walls, &frame, &g.pos[i], g.radius[i], |t| {
                let cf = contact_force(
                    t.d,
                    t.dist_m,
                    t.overlap_m,
                    g.radius[i],
                    g.vel[i] - t.wall_velocity_mps,
                    g.omega[i] * g.radius[i],
                    pw,
                );
                f += cf.force_n;
                m += cf.torque_nm;
            });
            assert_eq!(bits(&e.acc[i]), bits(&(f * g.inv_mass[i] + gvec)), "acc of grain {i}, pass {pass}");
            assert_eq!(bits(&e.alpha[i]), bits(&(m * g.inv_inertia[i])), "alpha of grain {i}, pass {pass}");
        }
        // The pack is dense: thousands of contacts, and grains on both walls.
        assert!(contacts > 2000, "only {contacts} directed contacts");
        let touching: usize = e.scratch.iter().map(|s| s.touching.len()).sum();
        assert!(touching > 20, "only {touching} grains on a wall");
    }
}
