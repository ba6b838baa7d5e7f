//! Per-step wall data for the sensors: the wall contacts, the forces and impulses on each
//! wall, and the impact episodes.

use std::time::Instant;

use nalgebra::Vector3;

use super::SoftSphereEngine;
use crate::model::contact::contact_force;
use crate::model::walls::{for_each_wall_contact, WallFrame, WallId};
use crate::model::{ImpactEvent, WallContact, MAX_PENDING_IMPACTS};

#[derive(Clone, Copy, Debug)]
pub(super) struct ActiveEpisode {
    grain: u32,
    wall: WallId,
    event: ImpactEvent,
}

impl SoftSphereEngine {
    /// Grain–wall contacts of the last step, ordered by grain then wall.
    pub fn wall_contacts(&self) -> &[WallContact] {
        &self.wall_contacts
    }

    /// Total force the grains put on each wall during the last step, indexed by
    /// [`WallId::index`] (N).
    pub fn wall_forces_n(&self) -> &[Vector3<f64>] {
        &self.wall_force_n
    }

    /// Moves into `out` the impulse ∫F dt (N·s) the grains put on each wall since the last
    /// call, indexed by [`WallId::index`], and restarts the sums: the sensors' anti-aliased
    /// (box-filtered) force signal over any window, whatever the number of steps in it. The
    /// caller's buffer is reused, so the instrument's 100 kHz sampling allocates nothing.
    pub fn take_wall_impulses_n_s(&mut self, out: &mut Vec<Vector3<f64>>) {
        out.clear();
        out.extend_from_slice(&self.wall_impulse_n_s);
        self.wall_impulse_n_s.fill(Vector3::zeros());
    }

    /// Takes the impact episodes completed since the last call.
    pub fn drain_impacts(&mut self) -> Vec<ImpactEvent> {
        std::mem::take(&mut self.impacts)
    }

    /// Impacts dropped because nobody drained them (bounded memory).
    pub fn impacts_dropped(&self) -> u64 {
        self.impacts_dropped
    }

    /// Collects this step's wall contacts and advances the impact episodes (serial, in grain
    /// order, so the result does not depend on the thread count).
    pub(super) fn collect_wall_data(&mut self, frame: &WallFrame, t_s: f64) {
        let t0 = Instant::now();
        let dt = self.dt_s;
        self.wall_contacts.clear();
        for f in self.wall_force_n.iter_mut() {
            *f = Vector3::zeros();
        }
        let g = &self.grains;
        for &i in self.scratch.iter().flat_map(|sc| &sc.touching) {
            let i = i as usize;
            let (r, v, w, rad) = (g.pos[i], g.vel[i], g.omega[i], g.radius[i]);
            let p = self.table.wall(g.species[i]);
            let contacts = &mut self.wall_contacts;
            for_each_wall_contact(&self.walls, frame, &r, rad, |t| {
                let cf = contact_force(t.d, t.dist_m, t.overlap_m, rad, v - t.wall_velocity_mps, w * rad, p);
                contacts.push(WallContact {
                    grain: i as u32,
                    wall: t.wall,
                    force_on_wall_n: -cf.force_n,
                    point_m: r - t.d,
                    normal: cf.normal,
                    overlap_m: t.overlap_m,
                    normal_velocity_mps: cf.normal_velocity_mps,
                });
            });
        }
        for c in &self.wall_contacts {
            if let Some(f) = self.wall_force_n.get_mut(c.wall.index()) {
                *f += c.force_on_wall_n;
            }
        }
        for (imp, f) in self.wall_impulse_n_s.iter_mut().zip(&self.wall_force_n) {
            *imp += f * dt;
        }
        // Merge-join the sorted active episodes with this step's sorted contacts.
        self.next_active.clear();
        let mut a = 0;
        for c in &self.wall_contacts {
            while a < self.active.len() && (self.active[a].grain, self.active[a].wall) < (c.grain, c.wall) {
                finish_episode(&mut self.impacts, &mut self.impacts_dropped, self.active[a].event);
                a += 1;
            }
            let f_normal = -c.force_on_wall_n.dot(&c.normal);
            let mut ep = if a < self.active.len()
                && (self.active[a].grain, self.active[a].wall) == (c.grain, c.wall)
            {
                a += 1;
                self.active[a - 1]
            } else {
                ActiveEpisode {
                    grain: c.grain,
                    wall: c.wall,
                    event: ImpactEvent {
                        grain: c.grain,
                        wall: c.wall,
                        t_start_s: t_s,
                        t_end_s: t_s,
                        normal_speed_mps: -c.normal_velocity_mps,
                        impulse_normal_n_s: 0.0,
                        impulse_n_s: Vector3::zeros(),
                        peak_force_n: 0.0,
                        point_m: c.point_m,
                    },
                }
            };
            ep.event.t_end_s = t_s;
            ep.event.impulse_normal_n_s += f_normal * dt;
            ep.event.impulse_n_s += c.force_on_wall_n * dt;
            ep.event.peak_force_n = ep.event.peak_force_n.max(f_normal);
            self.next_active.push(ep);
        }
        for ep in &self.active[a..] {
            finish_episode(&mut self.impacts, &mut self.impacts_dropped, ep.event);
        }
        std::mem::swap(&mut self.active, &mut self.next_active);
        self.counters.sensors_s += t0.elapsed().as_secs_f64();
    }
}

fn finish_episode(out: &mut Vec<ImpactEvent>, dropped: &mut u64, ev: ImpactEvent) {
    if out.len() < MAX_PENDING_IMPACTS {
        out.push(ev);
    } else {
        *dropped += 1;
    }
}
