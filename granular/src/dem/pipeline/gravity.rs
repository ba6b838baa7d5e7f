//! The gravity cache: g(t) sampled at fixed times and interpolated linearly.

use nalgebra::Vector3;

use super::SoftSphereEngine;
use crate::model::{AccelerationField, GRAVITY_SAMPLE_S};

#[derive(Clone, Copy, Debug, Default)]
pub(super) struct GravityCache {
    valid: bool,
    k: f64,
    g0: Vector3<f64>,
    g1: Vector3<f64>,
}

impl SoftSphereEngine {
    /// Sets the external acceleration field g(t). The engine samples it every
    /// [`GRAVITY_SAMPLE_S`] of simulated time and interpolates linearly in between.
    pub fn set_gravity(&mut self, field: Box<dyn AccelerationField>) {
        self.gravity = field;
        self.gravity_cache = GravityCache::default();
        self.forces_valid = false;
    }

    /// g(t), sampled every [`GRAVITY_SAMPLE_S`] at fixed times k·T and interpolated linearly,
    /// so the field (sums of hundreds of sines for g-jitter) is not evaluated every step.
    pub(super) fn gravity_at(&mut self, t_s: f64) -> Vector3<f64> {
        let c = &mut self.gravity_cache;
        let k = (t_s / GRAVITY_SAMPLE_S).floor();
        if !c.valid || k != c.k {
            c.k = k;
            c.g0 = self.gravity.acceleration_mps2(k * GRAVITY_SAMPLE_S);
            c.g1 = self.gravity.acceleration_mps2((k + 1.0) * GRAVITY_SAMPLE_S);
            c.valid = true;
        }
        let u = t_s / GRAVITY_SAMPLE_S - k;
        c.g0 + (c.g1 - c.g0) * u
    }
}
