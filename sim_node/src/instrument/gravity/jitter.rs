//! Band-limited isotropic g-jitter, shared by the ISS, parabolic-flight and sounding-rocket
//! profiles (see the module doc of `gravity`, "Jitter").

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use granular::model::error::ConfigError;

use super::validate::non_negative;
use super::{GravityError, JITTER_TONES_PER_AXIS};

/// Band-limited isotropic jitter: a fixed sum of sinusoids per axis.
#[derive(Clone, Debug)]
pub(super) struct Jitter {
    /// Per axis: (angular frequency rad/s, phase rad).
    tones: [Vec<(f64, f64)>; 3],
    amplitude_mps2: f64,
}

impl Jitter {
    /// `None` when `rms_mps2` is 0.
    pub(super) fn new(
        prefix: &str,
        rms_mps2: f64,
        band_hz: [f64; 2],
        seed: u64,
    ) -> Result<Option<Self>, GravityError> {
        non_negative(&format!("{prefix}.jitter_rms"), rms_mps2)?;
        let [lo, hi] = band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return Err(ConfigError::new(
                &format!("{prefix}.jitter_band_hz"),
                hi,
                "must be [lo, hi] with 0 < lo < hi, finite",
            )
            .into());
        }
        if rms_mps2 == 0.0 {
            return Ok(None);
        }
        let n = JITTER_TONES_PER_AXIS;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let width = (hi - lo) / n as f64;
        let mut axis = || -> Vec<(f64, f64)> {
            (0..n)
                .map(|k| {
                    let f = lo + (k as f64 + rng.random::<f64>()) * width;
                    (2.0 * PI * f, 2.0 * PI * rng.random::<f64>())
                })
                .collect()
        };
        let tones = [axis(), axis(), axis()];
        Ok(Some(Jitter { tones, amplitude_mps2: rms_mps2 * (2.0 / n as f64).sqrt() }))
    }

    pub(super) fn value_mps2(&self, t_s: f64) -> Vector3<f64> {
        let axis = |tones: &[(f64, f64)]| tones.iter().map(|&(w, p)| (w * t_s + p).sin()).sum::<f64>();
        Vector3::new(axis(&self.tones[0]), axis(&self.tones[1]), axis(&self.tones[2])) * self.amplitude_mps2
    }
}
