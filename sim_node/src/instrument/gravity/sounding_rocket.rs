//! The sounding-rocket profile: the microgravity phase, then the residual held.

use serde::{Deserialize, Serialize};

use super::jitter::Jitter;
use super::timeline::{GravityTimeline, SegmentBuilder, Shape, Source};
use super::validate::{non_negative, positive, unit_dir};
use super::{FlightPhase, GravityError, STANDARD_GRAVITY_MPS2};

/// The microgravity phase of a sounding rocket, from motor burn-out to re-entry; launch and
/// re-entry loads are not modelled (after the phase the residual field is held, phase
/// [`FlightPhase::Held`]).
///
/// Sources: TEXUS / MASER microgravity of about 6 min with residual acceleration ≤ 10⁻⁴ g
/// (ESA, "Sounding rockets", performance table; MAXUS: 13 min, same residual); TEXUS 60 gave
/// 362 s (Airbus, March 2024). Mini-TEXUS, which flew Falcon's granular-gas cells
/// (PHYSICS.md §2.1), gave about 200 s (ESA SP-1116).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SoundingRocketProfile {
    /// Microgravity duration (s). Default 360 (TEXUS, ESA / Airbus).
    pub microgravity_s: f64,
    /// Residual level (g), constant along `residual_direction`. Default 1e-4, the quoted upper
    /// bound (ESA).
    pub residual_g: f64,
    /// Direction of the residual field in the cell frame (normalised on build). Default
    /// `[0, 0, −1]` (twin's assumption).
    pub residual_direction: [f64; 3],
    /// Jitter RMS per axis (g). Default 0 (the ESA figure is a bound on the total residual).
    pub jitter_rms_g: f64,
    /// Jitter band `[f_lo, f_hi]` (Hz). Default `[0.1, 10]` (twin's assumption).
    pub jitter_band_hz: [f64; 2],
}

impl Default for SoundingRocketProfile {
    fn default() -> Self {
        SoundingRocketProfile {
            microgravity_s: 360.0,
            residual_g: 1e-4,
            residual_direction: [0.0, 0.0, -1.0],
            jitter_rms_g: 0.0,
            jitter_band_hz: [0.1, 10.0],
        }
    }
}

impl SoundingRocketProfile {
    pub(super) fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
        positive("sounding_rocket.microgravity_s", self.microgravity_s)?;
        non_negative("sounding_rocket.residual_g", self.residual_g)?;
        let dir = unit_dir("sounding_rocket.residual_direction", self.residual_direction)?;
        let residual = dir * (self.residual_g * STANDARD_GRAVITY_MPS2);
        let jitter = Jitter::new(
            "sounding_rocket",
            self.jitter_rms_g * STANDARD_GRAVITY_MPS2,
            self.jitter_band_hz,
            seed,
        )?;
        let mut b = SegmentBuilder::default();
        b.push(FlightPhase::Microgravity, 0, self.microgravity_s, Shape::Constant(residual), true);
        let end = b.t_s;
        b.push(FlightPhase::Held, 0, f64::INFINITY, Shape::Constant(residual), true);
        Ok(GravityTimeline { source: Source::Segments(b.levels), jitter, nominal_end_s: Some(end) })
    }
}
