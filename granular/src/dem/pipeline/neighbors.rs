//! Neighbour-list upkeep: when to rebuild the Verlet lists ([`crate::dem::verlet`]) and set
//! the near-wall flags again.

use std::time::Instant;

use rayon::prelude::*;

use super::SoftSphereEngine;
use crate::model::walls::{for_each_wall_contact, WallFrame};

impl SoftSphereEngine {
    /// Rebuilds the neighbour lists when a grain may have moved by more than half the skin
    /// (`pair_drift_m` bounds any grain's displacement since the last build: two grains
    /// then close a gap of at most one skin), and sets the near-wall flags again when a
    /// grain and a wall may together have closed one skin since the flags were set:
    /// `wall_grain_drift_m` bounds the grains' displacement since then, and the walls' own
    /// displacement is added (pistons move too). With `wall_grain_drift_m = None` (the thesis
    /// scheme, which measures displacements from the lists' reference positions) both are
    /// rebuilt together, when grain plus wall displacement exceeds half the skin.
    pub(super) fn maybe_rebuild(
        &mut self,
        pair_drift_m: f64,
        wall_grain_drift_m: Option<f64>,
        frame: &WallFrame,
    ) {
        let wall_drift = (frame.z_bottom_m - self.wall_ref_m[0])
            .abs()
            .max((frame.z_top_m - self.wall_ref_m[1]).abs())
            .max((frame.box_dz_m - self.wall_ref_m[2]).abs());
        let skin = self.neighbors.skin_m();
        let (pairs, walls) = match wall_grain_drift_m {
            Some(w) => {
                let pairs = self.neighbors.needs_rebuild(pair_drift_m * pair_drift_m);
                let d = w + wall_drift;
                (pairs, pairs || self.wall_near_stale || d > skin || d.is_nan())
            }
            None => {
                let d = pair_drift_m + wall_drift;
                let both = self.neighbors.needs_rebuild(d * d) || self.wall_near_stale;
                (both, both)
            }
        };
        if !pairs && !walls {
            return;
        }
        let t0 = Instant::now();
        if pairs {
            self.drift_bound_m = 0.0;
            self.neighbors.rebuild(&self.grains.pos, &self.grains.radius);
        }
        if walls {
            self.wall_drift_bound_m = 0.0;
            // A grain can only reach a wall before the flags are next set if it is within
            // one skin of it now.
            let (walls, g) = (&self.walls, &self.grains);
            self.wall_near.par_iter_mut().enumerate().with_min_len(1024).for_each(|(i, near)| {
                let mut any = false;
                for_each_wall_contact(walls, frame, &g.pos[i], g.radius[i] + skin, |_| any = true);
                *near = any as u8;
            });
            self.wall_ref_m = [frame.z_bottom_m, frame.z_top_m, frame.box_dz_m];
            self.wall_near_stale = false;
        }
        if walls {
            self.near_list.clear();
            let near = &self.wall_near;
            self.near_list.extend((0..near.len()).filter(|&i| near[i] != 0).map(|i| i as u32));
        }
        self.acc_stale = true;
        self.counters.neighbor_s += t0.elapsed().as_secs_f64();
    }
}
