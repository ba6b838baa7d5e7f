//! Contact forces: grain–grain pairs and grain–wall contacts, and the deterministic per-grain
//! summation of their loads.

use std::time::Instant;

use nalgebra::Vector3;
use rayon::prelude::*;

use super::SoftSphereEngine;
use crate::model::contact::{contact_force, ContactTable};
use crate::model::particles::Grains;
use crate::model::walls::{for_each_wall_contact, WallFrame, Walls};

impl SoftSphereEngine {
    /// Contact forces at the current positions with the current velocities, into acc/alpha.
    ///
    /// Each pair in contact is computed once, from the half list (j > i); grain j gets the
    /// exact negation of the force on i and its own torque, which are the bits a j-side
    /// computation gives (IEEE negation, commutative sums). Every grain then sums its loads
    /// in the fixed order partner ascending, then walls, starting from zero: the same
    /// arithmetic as summing over a full list, whatever the number of threads. Grains without
    /// a load hold a = g, α = 0, rewritten only after a rebuild or when g changes.
    pub(super) fn compute_forces(&mut self, frame: &WallFrame, g: Vector3<f64>) {
        let t0 = Instant::now();
        let min_len = self.chunk_len();
        let n = self.grains.len();
        let grains = &self.grains;
        let nl = &self.neighbors;
        let table = &self.table;
        let walls = &self.walls;
        let near_list = &self.near_list;
        let pairs = nl.pairs();
        // Chunk c takes the c-th share of the pair list and of the near-wall grains.
        let chunks = n.div_ceil(min_len.max(1));
        let pair_len = pairs.len().div_ceil(chunks.max(1)).max(1);
        let near_len = near_list.len().div_ceil(chunks.max(1)).max(1);
        self.scratch.resize_with(chunks, ForceScratch::default);
        self.scratch.par_iter_mut().enumerate().for_each(|(c, sc)| {
            sc.clear();
            let share = |len: usize, total: usize| (c * len).min(total)..((c + 1) * len).min(total);
            pair_contacts(grains, table, &pairs[share(pair_len, pairs.len())], sc);
            for &i in &near_list[share(near_len, near_list.len())] {
                wall_contacts(grains, table, walls, frame, i as usize, sc);
            }
        });
        // Every load, keyed so that each grain sums in the order of a full-list pass.
        self.loads.clear();
        for sc in &self.scratch {
            for pc in &sc.pairs {
                self.loads.push(Load {
                    grain: pc.i,
                    key: u64::from(pc.j),
                    force: pc.force_i,
                    torque: pc.torque_i,
                });
                self.loads.push(Load {
                    grain: pc.j,
                    key: u64::from(pc.i),
                    force: -pc.force_i,
                    torque: pc.torque_j,
                });
            }
            self.loads.extend_from_slice(&sc.walls);
        }
        self.loads.sort_unstable_by_key(|l| (l.grain, l.key));
        let (acc, alpha) = (&mut self.acc, &mut self.alpha);
        if self.acc_stale || self.acc_g != g {
            // 0 + g, as summing no load gives f/m + g with f = 0 (the same bits).
            acc.par_iter_mut().with_min_len(min_len).for_each(|a| *a = Vector3::zeros() + g);
            alpha.par_iter_mut().with_min_len(min_len).for_each(|a| *a = Vector3::zeros());
        } else {
            for &i in &self.loaded {
                acc[i as usize] = Vector3::zeros() + g;
                alpha[i as usize] = Vector3::zeros();
            }
        }
        self.loaded.clear();
        let g_ = &self.grains;
        for group in self.loads.chunk_by(|a, b| a.grain == b.grain) {
            let i = group[0].grain as usize;
            let mut f = Vector3::zeros();
            let mut m = Vector3::zeros();
            for l in group {
                f += l.force;
                m += l.torque;
            }
            if let (Some(a), Some(al)) = (acc.get_mut(i), alpha.get_mut(i)) {
                *a = f * g_.inv_mass[i] + g;
                *al = m * g_.inv_inertia[i];
            }
            self.loaded.push(i as u32);
        }
        self.acc_stale = false;
        self.acc_g = g;
        self.counters.forces_s += t0.elapsed().as_secs_f64();
    }
}

/// A grain–grain contact (i < j) found by the force pass.
#[derive(Clone, Copy, Debug)]
struct PairContact {
    i: u32,
    j: u32,
    /// Force on i (the force on j is its negation).
    force_i: Vector3<f64>,
    torque_i: Vector3<f64>,
    torque_j: Vector3<f64>,
}

/// One term of a grain's load, summed in ascending `key` order: the partner's index for a
/// grain, 2³² + the wall's rank in [`for_each_wall_contact`] for a wall (walls last).
#[derive(Clone, Copy, Debug)]
pub(super) struct Load {
    grain: u32,
    key: u64,
    force: Vector3<f64>,
    torque: Vector3<f64>,
}

/// Contacts found by one parallel chunk of the force pass.
#[derive(Clone, Debug, Default)]
pub(super) struct ForceScratch {
    pairs: Vec<PairContact>,
    walls: Vec<Load>,
    /// Grains touching a wall, ascending.
    pub(super) touching: Vec<u32>,
}

impl ForceScratch {
    fn clear(&mut self) {
        self.pairs.clear();
        self.walls.clear();
        self.touching.clear();
    }

    pub(super) fn memory_bytes(&self) -> usize {
        self.pairs.capacity() * std::mem::size_of::<PairContact>()
            + self.walls.capacity() * std::mem::size_of::<Load>()
            + self.touching.capacity() * 4
    }
}

/// The contacts among the listed pairs (i < j), appended to `out` in list order.
#[inline(always)]
fn pair_contacts(g: &Grains, table: &ContactTable, pairs: &[[u32; 2]], out: &mut ForceScratch) {
    for &[i, j] in pairs {
        let (iu, ju) = (i as usize, j as usize);
        let (Some(ri), Some(rj), Some(&rad_i), Some(&rad_j)) =
            (g.pos.get(iu), g.pos.get(ju), g.radius.get(iu), g.radius.get(ju))
        else {
            continue;
        };
        let d = ri - rj;
        let sum_r = rad_i + rad_j;
        let d2 = d.norm_squared();
        if d2 >= sum_r * sum_r {
            continue;
        }
        let dist = d2.sqrt();
        let p = table.pair(g.species[iu], g.species[ju]);
        let rw = g.omega[iu] * rad_i + g.omega[ju] * rad_j;
        let cf = contact_force(d, dist, dist - sum_r, rad_i, g.vel[iu] - g.vel[ju], rw, p);
        // What contact_force computes from j's side: n and F exactly negated.
        let (n_j, f_j) = (-cf.normal, -cf.force_n);
        out.pairs.push(PairContact {
            i,
            j,
            force_i: cf.force_n,
            torque_i: cf.torque_nm,
            torque_j: (n_j * (-rad_j)).cross(&f_j),
        });
    }
}

/// The wall contacts of grain `i`, appended to `out` in wall order.
#[inline(always)]
fn wall_contacts(
    g: &Grains,
    table: &ContactTable,
    walls: &Walls,
    frame: &WallFrame,
    i: usize,
    out: &mut ForceScratch,
) {
    let (ri, vi, wi, rad_i) = (g.pos[i], g.vel[i], g.omega[i], g.radius[i]);
    let pw = table.wall(g.species[i]);
    let mut rank = 0u64;
    let before = out.walls.len();
    for_each_wall_contact(walls, frame, &ri, rad_i, |t| {
        let cf = contact_force(t.d, t.dist_m, t.overlap_m, rad_i, vi - t.wall_velocity_mps, wi * rad_i, pw);
        out.walls.push(Load {
            grain: i as u32,
            key: (1 << 32) + rank,
            force: cf.force_n,
            torque: cf.torque_nm,
        });
        rank += 1;
    });
    if out.walls.len() > before {
        out.touching.push(i as u32);
    }
}
