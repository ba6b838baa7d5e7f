//! Gravity profiles: the residual acceleration field applied to every grain, in the cell frame
//! (z = drive axis), as a pure function of simulated time (PHYSICS.md §3, A24).
//!
//! The thesis gives **no** g-levels, g-jitter spectra or microgravity durations (PHYSICS.md §3):
//! its production runs have no external field at all, which is [`GravityProfile::None`], the
//! default. Every other number below comes from a public source named in its doc comment, or is
//! marked as the twin's own assumption; all are configuration inputs.
//!
//! # Sign convention
//!
//! The value is the acceleration a free grain would have relative to the cell, i.e. the field
//! the engine adds to every grain ([`AccelerationField`]). An accelerometer fixed to the cell
//! reads the *specific force*, the opposite: standing on the ground it reads +1 g up while the
//! field is 1 g down. Levels quoted "in g" (1.8 g pull-up, 50 g deceleration) are accelerometer
//! magnitudes; the field points along the profile's `g_direction` (default −z: the cell mounted
//! upright, bottom piston towards the floor).
//!
//! # Jitter
//!
//! Broadband g-jitter is band-limited noise built as a sum of [`JITTER_TONES_PER_AXIS`]
//! sinusoids per axis, one in each of as many equal sub-bands of `[f_lo, f_hi]` (so the spectrum
//! is flat in the band), with frequencies and phases drawn once from a ChaCha8 generator seeded
//! by `build`'s `seed`, and equal amplitudes `rms · √(2/N)`. The value at `t` is therefore a pure
//! function of `(seed, t)` whatever the call order, its long-time RMS per axis is exactly the
//! configured RMS, and memory is a few kilobytes whatever the session length. The three axes are
//! independent and carry the same RMS (isotropic jitter).
//!
//! [`AccelerationField`]: granular::AccelerationField
//!
//! # Layout
//!
//! A profile goes through three stages: its TOML form (the profile types, deserialised from a
//! protocol's `[gravity]` table), `build` (validation, then the phase segments or the CSV
//! samples, and the seeded jitter), and the built timeline the engine samples.
//!
//! | module | stage | what |
//! |---|---|---|
//! | `mod.rs` | form, build | [`GravityProfile`] and its `build`, [`STANDARD_GRAVITY_MPS2`] |
//! | `constant` | form | [`ConstantProfile`] (`None` has no fields: built in `mod.rs`) |
//! | `iss` | form, build | [`IssProfile`], the vibratory limit curve [`iss_vibratory_limit_rms_g`] |
//! | `parabolic` | form, build | [`ParabolicFlightProfile`]: 1 g, pull-up, microgravity, pull-out |
//! | `drop_tower` | form, build | [`DropTowerProfile`]: release, free fall, the half-sine stop |
//! | `sounding_rocket` | form, build | [`SoundingRocketProfile`]: microgravity, then held |
//! | `csv` | form, build | [`CsvProfile`], [`CsvUnits`], [`CsvQuantity`]; the record's parser |
//! | `validate` | build | [`GravityError`]; the field checks every builder shares |
//! | `jitter` | build, field | the jitter shared by `iss`, `parabolic`, `sounding_rocket` |
//! | `timeline` | field | [`GravityTimeline`]: segments or samples, plus jitter, in time |
//! | `phase` | field | [`FlightPhase`], [`PhaseSegment`]: the phase labels of protocol events |
//! | `tests` | | unit tests of every profile |

mod constant;
mod csv;
mod drop_tower;
mod iss;
mod jitter;
mod parabolic;
mod phase;
mod sounding_rocket;
mod timeline;
mod validate;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use constant::ConstantProfile;
pub use csv::{CsvProfile, CsvQuantity, CsvUnits};
pub use drop_tower::DropTowerProfile;
pub use iss::{iss_vibratory_limit_rms_g, IssProfile};
pub use parabolic::ParabolicFlightProfile;
pub use phase::{FlightPhase, PhaseSegment};
pub use sounding_rocket::SoundingRocketProfile;
pub use timeline::GravityTimeline;
pub use validate::GravityError;

use validate::finite_vec;

/// Standard gravity g₀ (m/s²), the unit of every `_g` field (CGPM 1901 conventional value).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;

/// Sinusoids per axis in the band-limited jitter (see the module doc).
pub const JITTER_TONES_PER_AXIS: usize = 128;

/// A residual-acceleration profile, as written in a protocol file: `profile = "<name>"` plus
/// the variant's fields (each defaulted when omitted).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "profile", rename_all = "snake_case")]
pub enum GravityProfile {
    /// No external field: ideal microgravity, as in every production run of the thesis
    /// (PHYSICS.md A24). The default.
    #[default]
    None,
    /// A constant field (e.g. a ground test at 1 g).
    Constant(ConstantProfile),
    /// The International Space Station: a quasi-steady vector plus broadband vibratory jitter.
    Iss(IssProfile),
    /// A parabolic-flight campaign on the Novespace A310 ZERO-G.
    ParabolicFlight(ParabolicFlightProfile),
    /// One drop in the ZARM Bremen drop tower (drop mode).
    DropTower(DropTowerProfile),
    /// The microgravity phase of a sounding rocket (TEXUS class).
    SoundingRocket(SoundingRocketProfile),
    /// Measured accelerations read from a CSV file.
    Csv(CsvProfile),
}

impl GravityProfile {
    /// Validates the profile and builds its timeline; `seed` fixes the jitter.
    pub fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
        match self {
            GravityProfile::None => {
                Ok(GravityTimeline::steady(FlightPhase::Microgravity, Vector3::zeros(), None))
            }
            GravityProfile::Constant(c) => {
                let a = finite_vec("constant.acceleration_mps2", c.acceleration_mps2)?;
                Ok(GravityTimeline::steady(FlightPhase::Steady, a, None))
            }
            GravityProfile::Iss(p) => p.build(seed),
            GravityProfile::ParabolicFlight(p) => p.build(seed),
            GravityProfile::DropTower(p) => p.build(),
            GravityProfile::SoundingRocket(p) => p.build(seed),
            GravityProfile::Csv(p) => p.build(),
        }
    }
}
