//! The drop-tower profile: release, free fall and the half-sine stop.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use granular::model::error::ConfigError;

use super::timeline::{GravityTimeline, SegmentBuilder, Shape, Source};
use super::validate::{non_negative, positive, unit_dir};
use super::{FlightPhase, GravityError, STANDARD_GRAVITY_MPS2};

/// One drop in the ZARM Bremen drop tower (drop mode): 1 g while the capsule hangs, free fall
/// at the residual level, then the stop in the polystyrene-pellet decelerator, then 1 g at rest.
///
/// Sources: 4.74 s of free fall from 120 m and a microgravity quality of about 10⁻⁶ g (ZARM,
/// "The Bremen Drop Tower", zarm.uni-bremen.de); deceleration "of up to 50 g" (ESA, "The ZARM
/// drop tower in Bremen"). The deceleration pulse is modelled as a half sine of that peak whose
/// length T makes the capsule stop: (2/π)·a_peak·T = g₀·(t_ff + T), T ≈ 0.154 s at the
/// defaults (shape: the twin's assumption). The catapult mode (9.3 s, up to 35 g launch, ESA) is
/// not modelled beyond setting `free_fall_s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DropTowerProfile {
    /// 1 g before release (s). Default 1 (twin's assumption: lets the grains settle).
    pub pre_release_s: f64,
    /// Free-fall duration (s). Default 4.74 (ZARM, drop mode).
    pub free_fall_s: f64,
    /// Residual level during free fall (g), along `g_direction`. Default 1e-6 (ZARM).
    pub residual_g: f64,
    /// Peak deceleration (accelerometer magnitude, g); must exceed π/2. Default 50 (ESA).
    pub deceleration_peak_g: f64,
    /// 1 g at rest after the stop, counted in the nominal duration (s). Default 1 (twin's
    /// assumption).
    pub post_stop_s: f64,
    /// Direction of the field in the cell frame while the capsule is at rest or braking
    /// (normalised on build). Default `[0, 0, −1]`: cell upright in the capsule.
    pub g_direction: [f64; 3],
}

impl Default for DropTowerProfile {
    fn default() -> Self {
        DropTowerProfile {
            pre_release_s: 1.0,
            free_fall_s: 4.74,
            residual_g: 1e-6,
            deceleration_peak_g: 50.0,
            post_stop_s: 1.0,
            g_direction: [0.0, 0.0, -1.0],
        }
    }
}

impl DropTowerProfile {
    /// Length of the half-sine deceleration pulse that stops the capsule (s).
    pub fn deceleration_s(&self) -> f64 {
        self.free_fall_s / (2.0 / PI * self.deceleration_peak_g - 1.0)
    }

    pub(super) fn build(&self) -> Result<GravityTimeline, GravityError> {
        non_negative("drop_tower.pre_release_s", self.pre_release_s)?;
        positive("drop_tower.free_fall_s", self.free_fall_s)?;
        non_negative("drop_tower.residual_g", self.residual_g)?;
        non_negative("drop_tower.post_stop_s", self.post_stop_s)?;
        if !(self.deceleration_peak_g.is_finite() && self.deceleration_peak_g > PI / 2.0) {
            return Err(ConfigError::new(
                "drop_tower.deceleration_peak_g",
                self.deceleration_peak_g,
                "must exceed π/2 g (a half-sine pulse of lower peak never stops the capsule)",
            )
            .into());
        }
        let dir = unit_dir("drop_tower.g_direction", self.g_direction)? * STANDARD_GRAVITY_MPS2;
        let mut b = SegmentBuilder::default();
        b.push(FlightPhase::OneG, 0, self.pre_release_s, Shape::Constant(dir), false);
        b.push(FlightPhase::Microgravity, 0, self.free_fall_s, Shape::Constant(dir * self.residual_g), false);
        let peak = dir * self.deceleration_peak_g;
        b.push(FlightPhase::Deceleration, 0, self.deceleration_s(), Shape::HalfSine(peak), false);
        let end = b.t_s + self.post_stop_s;
        b.push(FlightPhase::OneG, 0, f64::INFINITY, Shape::Constant(dir), false);
        Ok(GravityTimeline { source: Source::Segments(b.levels), jitter: None, nominal_end_s: Some(end) })
    }
}
