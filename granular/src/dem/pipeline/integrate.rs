//! Integration: velocity Verlet (half kicks fused across steps, drift), the thesis's literal
//! scheme, and the rotation updates.

use std::time::Instant;

use nalgebra::{Quaternion, Vector3};
use rayon::prelude::*;

use super::health::{check_grain, finish_pass_check_only, Check};
use super::{SoftSphereEngine, CHECK_EVERY, ROTATE_EVERY};
use crate::model::error::EngineError;

impl SoftSphereEngine {
    /// Applies the pending second half kick of the last Verlet step and checks the state.
    pub(super) fn finish_pending_kick(&mut self) -> Result<(), EngineError> {
        if !self.half_kick_pending {
            return Ok(());
        }
        self.half_kick_pending = false;
        let t0 = Instant::now();
        let h = 0.5 * self.dt_s;
        let t = self.time_s();
        let frame = self.walls.frame(t, t);
        let min_len = self.chunk_len();
        let g = &mut self.grains;
        let worst = (
            g.pos.par_iter(),
            g.vel.par_iter_mut(),
            g.omega.par_iter_mut(),
            g.orientation.par_iter_mut(),
            self.rot_acc.par_iter_mut(),
            self.acc.par_iter(),
            self.alpha.par_iter(),
            g.radius.par_iter(),
        )
            .into_par_iter()
            .with_min_len(min_len)
            .enumerate()
            .map(|(i, (r, v, w, q, rot, a, al, rad))| {
                *v += a * h;
                *w += al * h;
                // Bring the orientation up to date for whoever looks at the state now.
                if *rot != Vector3::zeros() {
                    *q = rotate(*q, *rot, 1.0);
                    *rot = Vector3::zeros();
                }
                check_grain(i, r, v, w, *rad, &frame, &self.walls)
            })
            .reduce(|| Check::OK, Check::merge);
        self.counters.integrate_s += t0.elapsed().as_secs_f64();
        self.check(worst, t)
    }

    pub(super) fn finish_pending_kick_unchecked(&mut self) {
        // A failed check here has already been (or will be) reported by the next step.
        let _ = self.finish_pending_kick();
    }

    /// Velocity Verlet, dashpot and friction at the half-step velocity (PHYSICS.md §1.6 (b)).
    /// Leaves the velocities at the half step; the second half kick is fused into the next
    /// step's first pass or applied by [`Self::finish_pending_kick`].
    #[allow(clippy::needless_range_loop)] // index loops over several flat arrays vectorise best
    pub(super) fn step_verlet(&mut self) -> Result<(), EngineError> {
        let dt = self.dt_s;
        let h = 0.5 * dt;
        if !self.forces_valid {
            let t = self.time_s();
            let frame = self.walls.frame(t, t);
            self.maybe_rebuild(f64::INFINITY, Some(f64::INFINITY), &frame);
            let gvec = self.gravity_at(t);
            self.compute_forces(&frame, gvec);
            self.forces_valid = true;
        }
        let t0 = Instant::now();
        let pending = self.half_kick_pending;
        let t_now = self.time_s();
        let frame_now = self.walls.frame(t_now, t_now);
        let min_len = self.chunk_len();
        let walls = &self.walls;
        let g = &mut self.grains;
        let check_now = pending && self.step.is_multiple_of(CHECK_EVERY);
        let rotate_now = (self.step + 1).is_multiple_of(ROTATE_EVERY);
        // [second half kick of the previous step (+ checks every CHECK_EVERY steps)] + first
        // half kick + drift; orientations every ROTATE_EVERY steps from the accumulated ∫ω dt.
        let (max_v2, worst) = (
            g.pos.par_chunks_mut(min_len),
            g.vel.par_chunks_mut(min_len),
            g.omega.par_chunks_mut(min_len),
            g.orientation.par_chunks_mut(min_len),
            self.rot_acc.par_chunks_mut(min_len),
            self.acc.par_chunks(min_len),
            self.alpha.par_chunks(min_len),
            g.radius.par_chunks(min_len),
        )
            .into_par_iter()
            .enumerate()
            .map(|(c, (r, v, w, q, rot, a, al, rad))| {
                let base = c * min_len;
                let mut chk = Check::OK;
                // One component-wise pass over the chunk's flat f64 arrays (vectorised): the
                // same arithmetic per element as the per-grain form, so results are
                // bit-identical whatever the chunking.
                let vf: &mut [f64] = bytemuck::cast_slice_mut(v);
                let af: &[f64] = bytemuck::cast_slice(a);
                let wf: &mut [f64] = bytemuck::cast_slice_mut(w);
                let alf: &[f64] = bytemuck::cast_slice(al);
                let rf: &mut [f64] = bytemuck::cast_slice_mut(r);
                let rotf: &mut [f64] = bytemuck::cast_slice_mut(rot);
                let n3 = vf.len();
                let (af, wf, alf, rf, rotf) =
                    (&af[..n3], &mut wf[..n3], &alf[..n3], &mut rf[..n3], &mut rotf[..n3]);
                if pending && !check_now {
                    // Second half kick of the previous step, first half kick, drift.
                    for k in 0..n3 {
                        let vk = (vf[k] + af[k] * h) + af[k] * h;
                        vf[k] = vk;
                        rf[k] += vk * dt;
                        let wk = (wf[k] + alf[k] * h) + alf[k] * h;
                        wf[k] = wk;
                        rotf[k] += wk * dt;
                    }
                } else {
                    if pending {
                        for k in 0..n3 {
                            vf[k] += af[k] * h;
                            wf[k] += alf[k] * h;
                        }
                    }
                    if check_now {
                        let (v, w): (&[Vector3<f64>], &[Vector3<f64>]) =
                            (bytemuck::cast_slice(vf), bytemuck::cast_slice(wf));
                        for k in 0..r.len() {
                            chk = Check::merge(
                                chk,
                                check_grain(base + k, &r[k], &v[k], &w[k], rad[k], &frame_now, walls),
                            );
                        }
                    }
                    let rf: &mut [f64] = bytemuck::cast_slice_mut(r);
                    for k in 0..n3 {
                        vf[k] += af[k] * h;
                        wf[k] += alf[k] * h;
                        rf[k] += vf[k] * dt;
                        rotf[k] += wf[k] * dt;
                    }
                }
                if rotate_now {
                    for (qk, rk) in q.iter_mut().zip(rot.iter_mut()) {
                        *qk = rotate(*qk, *rk, 1.0);
                        *rk = Vector3::zeros();
                    }
                }
                // max as a compare-and-select (NaN ignored, like f64::max), which vectorises.
                let max_v2 = v.iter().map(|x| x.x * x.x + x.y * x.y + x.z * x.z).fold(0.0, |m, v2| {
                    if v2 > m {
                        v2
                    } else {
                        m
                    }
                });
                (max_v2, chk)
            })
            .reduce(|| (0.0, Check::OK), |a, b| (a.0.max(b.0), Check::merge(a.1, b.1)));
        // Displacement bound since the last neighbour build: Σ max|v_half| dt.
        let drift = max_v2.sqrt() * dt;
        self.drift_bound_m += drift;
        self.wall_drift_bound_m += drift;
        self.half_kick_pending = false;
        self.counters.integrate_s += t0.elapsed().as_secs_f64();
        self.check(worst, t_now)?;
        let t_new = (self.step + 1) as f64 * dt;
        let frame = self.walls.frame(t_new, t_new - h);
        self.maybe_rebuild(self.drift_bound_m, Some(self.wall_drift_bound_m), &frame);
        let gvec = self.gravity_at(t_new);
        self.compute_forces(&frame, gvec);
        self.collect_wall_data(&frame, t_new);
        self.step += 1;
        self.half_kick_pending = true;
        Ok(())
    }

    /// The thesis's literal scheme (eqs 2.16, 2.17, 2.26–2.29).
    pub(super) fn step_thesis(&mut self) -> Result<(), EngineError> {
        let dt = self.dt_s;
        let t = self.time_s();
        let drift = if self.forces_valid {
            self.neighbors.max_displacement2(&self.grains.pos).sqrt()
        } else {
            f64::INFINITY
        };
        let frame = self.walls.frame(t, t);
        self.maybe_rebuild(drift, None, &frame);
        let gvec = self.gravity_at(t);
        self.compute_forces(&frame, gvec);
        self.forces_valid = true;
        self.collect_wall_data(&frame, t);
        let t0 = Instant::now();
        let min_len = self.chunk_len();
        let g = &mut self.grains;
        (
            g.pos.par_iter_mut(),
            g.vel.par_iter_mut(),
            g.omega.par_iter_mut(),
            g.orientation.par_iter_mut(),
            self.acc.par_iter(),
            self.alpha.par_iter(),
        )
            .into_par_iter()
            .with_min_len(min_len)
            .for_each(|(r, v, w, q, a, al)| {
                let v_new = *v + a * dt;
                *r += (*v + v_new) * (0.5 * dt);
                *v = v_new;
                let p = half_rotation(*w, dt);
                *w += al * dt;
                let qn = half_rotation(*w, dt);
                *q = normalise(qn * p * *q);
            });
        self.step += 1;
        let t_new = self.step as f64 * dt;
        let frame_new = self.walls.frame(t_new, t_new);
        let worst = finish_pass_check_only(g, &frame_new, &self.walls, min_len);
        self.counters.integrate_s += t0.elapsed().as_secs_f64();
        self.check(worst, t_new)
    }
}

/// Rotation quaternion by |ω| dt/2 about ω̂ (eqs 2.27–2.28: cos(|ω|dt/4), ω̂ sin(|ω|dt/4)).
#[inline(always)]
fn half_rotation(w: Vector3<f64>, dt: f64) -> Quaternion<f64> {
    let n = w.norm();
    if n == 0.0 {
        return Quaternion::identity();
    }
    let (s, c) = (0.25 * n * dt).sin_cos();
    let k = s / n;
    Quaternion::new(c, w.x * k, w.y * k, w.z * k)
}

/// P ← q(ω dt) ∗ P, a rotation by θ = |ω| dt (the thesis's two half rotations with the
/// same ω). For θ < 10⁻² the half-angle sine and cosine come from their Taylor series
/// (error < 10⁻¹⁵), and the norm is restored by one Newton step, so no trigonometry or
/// square root is spent on the common case.
#[inline(always)]
fn rotate(p: Quaternion<f64>, w: Vector3<f64>, dt: f64) -> Quaternion<f64> {
    let n2 = w.norm_squared();
    if n2 == 0.0 {
        return p;
    }
    let x2 = 0.25 * n2 * dt * dt; // (θ/2)²
    let (c, k) = if x2 < 1e-4 {
        (1.0 - x2 * (0.5 - x2 / 24.0), 0.5 * dt * (1.0 - x2 * (1.0 / 6.0 - x2 / 120.0)))
    } else {
        let n = n2.sqrt();
        let (s, c) = (0.5 * n * dt).sin_cos();
        (c, s / n)
    };
    let q = hamilton(c, w.x * k, w.y * k, w.z * k, &p);
    // One Newton step towards |q| = 1: q (3 − |q|²)/2.
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let f = 1.5 - 0.5 * n2;
    Quaternion::new(q[0] * f, q[1] * f, q[2] * f, q[3] * f)
}

/// Hamilton product (q0, q1, q2, q3) ∗ p, written out as eq 2.22 (scalar first).
#[inline(always)]
fn hamilton(q0: f64, q1: f64, q2: f64, q3: f64, p: &Quaternion<f64>) -> [f64; 4] {
    let (p0, p1, p2, p3) = (p.w, p.i, p.j, p.k);
    [
        q0 * p0 - q1 * p1 - q2 * p2 - q3 * p3,
        q0 * p1 + q1 * p0 + q2 * p3 - q3 * p2,
        q0 * p2 + q2 * p0 - q1 * p3 + q3 * p1,
        q0 * p3 + q3 * p0 + q1 * p2 - q2 * p1,
    ]
}

#[inline(always)]
fn normalise(q: Quaternion<f64>) -> Quaternion<f64> {
    let n = q.norm();
    if n > 0.0 {
        q / n
    } else {
        Quaternion::identity()
    }
}
