//! The parabolic-flight profile: its form and its segment timeline.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use granular::model::error::ConfigError;

use super::jitter::Jitter;
use super::timeline::{GravityTimeline, SegmentBuilder, Shape, Source};
use super::validate::{non_negative, positive, unit_dir};
use super::{FlightPhase, GravityError, STANDARD_GRAVITY_MPS2};

/// A parabolic-flight campaign (Novespace A310 ZERO-G, Bordeaux): level flight at 1 g, then per
/// parabola a pull-up, the microgravity phase and a pull-out, with level flight between
/// parabolas. Levels are piecewise constant (instantaneous transitions: the twin's
/// simplification); jitter is applied in the microgravity phases only, where the quoted
/// residual-level figures apply.
///
/// Sources: 31 parabolas of about 22 s of microgravity per flight (DLR, "Parabolic flights with
/// the A310 ZERO-G", 2023; ESA); 1.8 g pull-up and 1.8 g pull-out of about 20 s each (Flight
/// International on the A300 Zero-G; Flightglobal, "All-new Zero-G set to restart science
/// flights", 2015); residual level 10⁻² to 10⁻³ g
/// depending on axis (Messerschmid & Bertrand 1999, as quoted in Microgravity Sci. Technol.,
/// doi:10.1007/s12217-014-9382-0).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParabolicFlightProfile {
    /// Number of parabolas. Default 31 (DLR, ESA).
    pub parabolas: u32,
    /// Level flight at 1 g before the first pull-up (s). Default 10 (twin's assumption).
    pub lead_in_1g_s: f64,
    /// Pull-up level (accelerometer magnitude, g). Default 1.8 (Flight International).
    pub pullup_g: f64,
    /// Pull-up duration (s). Default 20 (Flight International: "1.8 g for about 20 s").
    pub pullup_s: f64,
    /// Microgravity duration per parabola (s). Default 22 (DLR, Novespace A310).
    pub microgravity_s: f64,
    /// Jitter RMS per axis during microgravity (g). Default 0.05/3 ≈ 0.0167: the "±0.05 g"
    /// microgravity quality usually quoted for the A310 Zero-G taken as a 3σ envelope (the
    /// residual level quoted by Messerschmid & Bertrand is 10⁻²–10⁻³ g, so this errs high).
    pub jitter_rms_g: f64,
    /// Jitter band `[f_lo, f_hi]` (Hz). Default `[0.1, 10]`: piloting corrections to airframe
    /// vibration (twin's assumption; no public spectrum found).
    pub jitter_band_hz: [f64; 2],
    /// Pull-out level (g). Default 1.8 (Flight Daily News: "terminated with a 1.8 g pull out").
    pub pullout_g: f64,
    /// Pull-out duration (s). Default 20 (ESA: "almost twice normal gravity … for around 20 s").
    pub pullout_s: f64,
    /// Level flight at 1 g between two parabolas of a set (s). Default 100 (twin's
    /// assumption).
    pub level_1g_s: f64,
    /// Parabolas per set (0, the default: no sets, every pause is `level_1g_s`). A310 flights
    /// fly their parabolas in sets of 5 with longer breaks between sets (DLR, "Parabolic
    /// flights with the A310 ZERO-G"; Novespace), after a first parabola flown alone.
    pub parabolas_per_set: u32,
    /// Parabolas of the first set (default: `parabolas_per_set`; 1 on an A310 flight, whose
    /// first parabola is flown alone).
    pub first_set_parabolas: Option<u32>,
    /// Level flight at 1 g between two sets (s), instead of `level_1g_s`. Default 300
    /// (about 5 min, as DLR and Novespace describe; the twin's reading, no exact figure
    /// published).
    pub set_break_1g_s: f64,
    /// Direction of the field in the cell frame when the aircraft's apparent gravity acts
    /// (normalised on build). Default `[0, 0, −1]`: cell upright, z towards the cabin ceiling.
    pub g_direction: [f64; 3],
}

impl Default for ParabolicFlightProfile {
    fn default() -> Self {
        ParabolicFlightProfile {
            parabolas: 31,
            lead_in_1g_s: 10.0,
            pullup_g: 1.8,
            pullup_s: 20.0,
            microgravity_s: 22.0,
            jitter_rms_g: 0.05 / 3.0,
            jitter_band_hz: [0.1, 10.0],
            pullout_g: 1.8,
            pullout_s: 20.0,
            level_1g_s: 100.0,
            parabolas_per_set: 0,
            first_set_parabolas: None,
            set_break_1g_s: 300.0,
            g_direction: [0.0, 0.0, -1.0],
        }
    }
}

impl ParabolicFlightProfile {
    /// Whether parabola `k` (zero-based, k > 0) is the first of a set.
    fn starts_a_set(&self, k: u32) -> bool {
        let per_set = self.parabolas_per_set;
        if per_set == 0 {
            return false;
        }
        let first = self.first_set_parabolas.unwrap_or(per_set);
        k == first || (k > first && (k - first).is_multiple_of(per_set))
    }

    pub(super) fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
        if self.parabolas == 0 {
            return Err(ConfigError::new("parabolic_flight.parabolas", 0.0, "must be ≥ 1").into());
        }
        if self.first_set_parabolas == Some(0) {
            return Err(ConfigError::new("parabolic_flight.first_set_parabolas", 0.0, "must be ≥ 1").into());
        }
        for (f, v) in [
            ("parabolic_flight.lead_in_1g_s", self.lead_in_1g_s),
            ("parabolic_flight.pullup_s", self.pullup_s),
            ("parabolic_flight.pullout_s", self.pullout_s),
            ("parabolic_flight.level_1g_s", self.level_1g_s),
            ("parabolic_flight.set_break_1g_s", self.set_break_1g_s),
            ("parabolic_flight.pullup_g", self.pullup_g),
            ("parabolic_flight.pullout_g", self.pullout_g),
        ] {
            non_negative(f, v)?;
        }
        positive("parabolic_flight.microgravity_s", self.microgravity_s)?;
        let dir = unit_dir("parabolic_flight.g_direction", self.g_direction)? * STANDARD_GRAVITY_MPS2;
        let jitter = Jitter::new(
            "parabolic_flight",
            self.jitter_rms_g * STANDARD_GRAVITY_MPS2,
            self.jitter_band_hz,
            seed,
        )?;
        let mut b = SegmentBuilder::default();
        b.push(FlightPhase::OneG, 0, self.lead_in_1g_s, Shape::Constant(dir), false);
        for k in 0..self.parabolas {
            if k > 0 {
                let pause = if self.starts_a_set(k) { self.set_break_1g_s } else { self.level_1g_s };
                b.push(FlightPhase::OneG, 0, pause, Shape::Constant(dir), false);
            }
            b.push(FlightPhase::PullUp, k, self.pullup_s, Shape::Constant(dir * self.pullup_g), false);
            b.push(
                FlightPhase::Microgravity,
                k,
                self.microgravity_s,
                Shape::Constant(Vector3::zeros()),
                true,
            );
            b.push(FlightPhase::PullOut, k, self.pullout_s, Shape::Constant(dir * self.pullout_g), false);
        }
        let end = b.t_s;
        b.push(FlightPhase::OneG, 0, f64::INFINITY, Shape::Constant(dir), false);
        Ok(GravityTimeline { source: Source::Segments(b.levels), jitter, nominal_end_s: Some(end) })
    }
}
