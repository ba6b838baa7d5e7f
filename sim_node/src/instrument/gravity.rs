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

use std::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use granular::model::error::ConfigError;
use granular::AccelerationField;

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

/// A constant field.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstantProfile {
    /// The field (m/s², cell frame). Default `[0, 0, −g₀]`: a ground test with the cell upright
    /// (the twin's assumption).
    pub acceleration_mps2: [f64; 3],
}

impl Default for ConstantProfile {
    fn default() -> Self {
        ConstantProfile { acceleration_mps2: [0.0, 0.0, -STANDARD_GRAVITY_MPS2] }
    }
}

/// The ISS microgravity environment.
///
/// Sources (approximate: the twin's reading of the ISS microgravity requirements as summarised
/// in DeLombard *et al.*, "Microgravity Environment on the International Space Station", NASA
/// TM, NTRS 20040070758; check against the SSP 41000 / SSP 57000 revision in use):
/// quasi-steady (f < 0.01 Hz) magnitude ≤ 1 µg at the payload locations; vibratory limit in
/// one-third-octave-band RMS per axis of 1.6 µg for 0.01–0.1 Hz, 16 µg × f/Hz for 0.1–100 Hz,
/// 1600 µg for 100–300 Hz ([`iss_vibratory_limit_rms_g`]). Measured levels (NASA PIMS, SAMS /
/// MAMS data) vary with crew activity and can be replayed with [`GravityProfile::Csv`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IssProfile {
    /// Quasi-steady field (m/s², cell frame). Default `[0, 0, −1 µg]`: the 1 µg requirement
    /// level; the direction (along the drive axis, the most disturbing one) is the twin's
    /// assumption, the real vector depends on the rack location and the attitude.
    pub quasi_steady_mps2: [f64; 3],
    /// Jitter RMS per axis (m/s²). Default: the RMS the vibratory limit allows in the default
    /// band, [`iss_vibratory_limit_rms_g`]`(0.01, 10)` × g₀ ≈ 2.31e-3 m/s² (235 µg): an upper
    /// bound, not a typical level.
    pub jitter_rms_mps2: f64,
    /// Jitter band `[f_lo, f_hi]` (Hz). Default `[0.01, 10]`: the limit curve starts at 0.01 Hz;
    /// above 10 Hz a given acceleration moves the grains by a/(2πf)² < 2.5 µm per mg, negligible
    /// against R = 0.5 mm (the twin's cut-off).
    pub jitter_band_hz: [f64; 2],
}

impl Default for IssProfile {
    fn default() -> Self {
        let band = [0.01, 10.0];
        IssProfile {
            quasi_steady_mps2: [0.0, 0.0, -1e-6 * STANDARD_GRAVITY_MPS2],
            jitter_rms_mps2: iss_vibratory_limit_rms_g(band[0], band[1]) * STANDARD_GRAVITY_MPS2,
            jitter_band_hz: band,
        }
    }
}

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
    /// Level flight at 1 g between two parabolas (s). Default 100 (twin's assumption; real
    /// flights group parabolas in sets with longer breaks, not modelled).
    pub level_1g_s: f64,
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
            g_direction: [0.0, 0.0, -1.0],
        }
    }
}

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

/// Units of the acceleration columns of a CSV record.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvUnits {
    /// Multiples of g₀.
    G,
    /// m/s².
    #[default]
    Mps2,
}

/// What the acceleration columns of a CSV record are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvQuantity {
    /// Accelerometer readings (specific force, e.g. NASA PIMS SAMS / MAMS data): the field is
    /// their opposite. The default, since measured records are accelerometer outputs.
    #[default]
    Accelerometer,
    /// The field itself, as the engine applies it (e.g. a recorded `/spacegrains/gravity`).
    Field,
}

/// Measured accelerations read from a CSV file.
///
/// Format: comma-separated, one header row naming the columns (extra columns are ignored),
/// then one sample per row; blank lines and lines starting with `#` are skipped. Time in seconds,
/// strictly increasing. Between samples the value is interpolated linearly; before the first
/// and after the last sample the nearest sample is held (phase [`FlightPhase::Held`]).
/// Malformed rows, non-finite values and non-increasing times are errors naming the line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsvProfile {
    /// Path of the CSV file (relative paths are resolved against the working directory).
    pub path: String,
    /// Header name of the time column (s). Default `t_s`.
    pub time_column: String,
    /// Header name of the x acceleration column. Default `ax`.
    pub x_column: String,
    /// Header name of the y acceleration column. Default `ay`.
    pub y_column: String,
    /// Header name of the z acceleration column. Default `az`.
    pub z_column: String,
    /// Units of the acceleration columns. Default m/s².
    pub units: CsvUnits,
    /// Accelerometer readings or field. Default accelerometer.
    pub quantity: CsvQuantity,
    /// Record time that maps to simulated t = 0 (s): t_record = t + offset. Default 0.
    pub time_offset_s: f64,
}

impl Default for CsvProfile {
    fn default() -> Self {
        CsvProfile {
            path: String::new(),
            time_column: "t_s".into(),
            x_column: "ax".into(),
            y_column: "ay".into(),
            z_column: "az".into(),
            units: CsvUnits::Mps2,
            quantity: CsvQuantity::Accelerometer,
            time_offset_s: 0.0,
        }
    }
}

/// RMS per axis (in g) that the ISS vibratory limit curve allows over `[lo_hz, hi_hz]`: each
/// one-third-octave band's RMS limit b(f) (1.6 µg below 0.1 Hz, 16 µg·f/Hz up to 100 Hz, 1600 µg
/// up to 300 Hz) spread over its band width (2^(1/6) − 2^(−1/6))·f as a PSD and integrated.
/// The band is clipped to the curve's 0.01–300 Hz. See [`IssProfile`] for the source.
pub fn iss_vibratory_limit_rms_g(lo_hz: f64, hi_hz: f64) -> f64 {
    let width = 2f64.powf(1.0 / 6.0) - 2f64.powf(-1.0 / 6.0);
    let seg = |a: f64, b: f64| (a.max(lo_hz), b.min(hi_hz));
    let mut var = 0.0;
    // b = 1.6 µg: ∫ b²/(w f) df = b²/w · ln(f2/f1).
    for (a, b, level) in [(0.01, 0.1, 1.6e-6), (100.0, 300.0, 1.6e-3)] {
        let (f1, f2) = seg(a, b);
        if f2 > f1 {
            var += level * level / width * (f2 / f1).ln();
        }
    }
    // b = 16 µg · f: ∫ (16 µg)² f / w df = (16 µg)²/w · (f2² − f1²)/2.
    let (f1, f2) = seg(0.1, 100.0);
    if f2 > f1 {
        var += 16e-6 * 16e-6 / width * 0.5 * (f2 * f2 - f1 * f1);
    }
    var.sqrt()
}

/// Labels of the profile's phases, for protocol events.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FlightPhase {
    /// Level flight or rest at 1 g.
    #[serde(rename = "1g")]
    OneG,
    /// Parabolic-flight pull-up (hypergravity before injection).
    #[serde(rename = "pull-up")]
    PullUp,
    /// Microgravity (also the whole of `None` and `Iss`).
    #[serde(rename = "microgravity")]
    Microgravity,
    /// Parabolic-flight pull-out (hypergravity after the parabola).
    #[serde(rename = "pull-out")]
    PullOut,
    /// Drop-tower deceleration.
    #[serde(rename = "deceleration")]
    Deceleration,
    /// A constant field.
    #[serde(rename = "steady")]
    Steady,
    /// Inside a CSV record.
    #[serde(rename = "recorded")]
    Recorded,
    /// Outside the profile's modelled span, last value held (CSV, after a sounding rocket's
    /// microgravity phase).
    #[serde(rename = "held")]
    Held,
}

impl FlightPhase {
    /// The label: `1g`, `pull-up`, `microgravity`, `pull-out`, `deceleration`, `steady`,
    /// `recorded`, `held`.
    pub fn label(self) -> &'static str {
        match self {
            FlightPhase::OneG => "1g",
            FlightPhase::PullUp => "pull-up",
            FlightPhase::Microgravity => "microgravity",
            FlightPhase::PullOut => "pull-out",
            FlightPhase::Deceleration => "deceleration",
            FlightPhase::Steady => "steady",
            FlightPhase::Recorded => "recorded",
            FlightPhase::Held => "held",
        }
    }
}

/// One phase of a built timeline, `[start_s, end_s)`; the last one of a profile is open-ended
/// (`end_s = +∞`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseSegment {
    /// The phase.
    pub phase: FlightPhase,
    /// Parabola number (0-based) for pull-up, microgravity and pull-out of a parabolic flight;
    /// 0 otherwise.
    pub parabola: u32,
    /// Start (s, simulated time).
    pub start_s: f64,
    /// End (s); +∞ for the last segment.
    pub end_s: f64,
}

/// Why a profile could not be built.
#[derive(Debug, Error)]
pub enum GravityError {
    /// A field with a value that cannot work.
    #[error("invalid gravity profile: {0}")]
    Config(#[from] ConfigError),
    /// The CSV file could not be read.
    #[error("cannot read gravity record {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A header or data row that cannot be parsed.
    #[error("{path}:{line}: {message}")]
    CsvSyntax {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The header lacks a configured column.
    #[error("{path}:{line}: header has no column `{column}`")]
    CsvMissingColumn {
        /// The file.
        path: String,
        /// 1-based line number of the header.
        line: usize,
        /// The missing column name.
        column: String,
    },
    /// A NaN or infinite value.
    #[error("{path}:{line}: column `{column}` is not finite ({value})")]
    CsvNonFinite {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// The column name.
        column: String,
        /// The text found.
        value: String,
    },
    /// Time does not increase strictly.
    #[error("{path}:{line}: time {t_s} s is not after the previous sample's {previous_t_s} s")]
    CsvNonMonotonic {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// The row's time (s).
        t_s: f64,
        /// The previous row's time (s).
        previous_t_s: f64,
    },
    /// No header or no data rows.
    #[error("{path}: no {what}")]
    CsvEmpty {
        /// The file.
        path: String,
        /// `header` or `data rows`.
        what: &'static str,
    },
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

impl IssProfile {
    fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
        let qs = finite_vec("iss.quasi_steady_mps2", self.quasi_steady_mps2)?;
        let jitter = Jitter::new("iss", self.jitter_rms_mps2, self.jitter_band_hz, seed)?;
        Ok(GravityTimeline::steady(FlightPhase::Microgravity, qs, jitter))
    }
}

impl ParabolicFlightProfile {
    fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
        if self.parabolas == 0 {
            return Err(ConfigError::new("parabolic_flight.parabolas", 0.0, "must be ≥ 1").into());
        }
        for (f, v) in [
            ("parabolic_flight.lead_in_1g_s", self.lead_in_1g_s),
            ("parabolic_flight.pullup_s", self.pullup_s),
            ("parabolic_flight.pullout_s", self.pullout_s),
            ("parabolic_flight.level_1g_s", self.level_1g_s),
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
                b.push(FlightPhase::OneG, 0, self.level_1g_s, Shape::Constant(dir), false);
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

impl DropTowerProfile {
    /// Length of the half-sine deceleration pulse that stops the capsule (s).
    pub fn deceleration_s(&self) -> f64 {
        self.free_fall_s / (2.0 / PI * self.deceleration_peak_g - 1.0)
    }

    fn build(&self) -> Result<GravityTimeline, GravityError> {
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

impl SoundingRocketProfile {
    fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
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

impl CsvProfile {
    fn build(&self) -> Result<GravityTimeline, GravityError> {
        let text = std::fs::read_to_string(&self.path)
            .map_err(|source| GravityError::Io { path: self.path.clone(), source })?;
        self.build_from_str(&text, &self.path)
    }

    /// Builds the timeline from CSV text (`source_name` is used in error messages); `path` is
    /// not read.
    pub fn build_from_str(&self, text: &str, source_name: &str) -> Result<GravityTimeline, GravityError> {
        finite("csv.time_offset_s", self.time_offset_s)?;
        let samples = parse_csv(self, text, source_name)?;
        let end = samples.t_s.last().copied().unwrap_or(0.0);
        Ok(GravityTimeline { source: Source::Samples(samples), jitter: None, nominal_end_s: Some(end) })
    }
}

/// A built profile: the field as a deterministic function of simulated time.
#[derive(Clone, Debug)]
pub struct GravityTimeline {
    source: Source,
    jitter: Option<Jitter>,
    nominal_end_s: Option<f64>,
}

#[derive(Clone, Debug)]
enum Source {
    Segments(Vec<Level>),
    Samples(Samples),
}

#[derive(Clone, Copy, Debug)]
struct Level {
    segment: PhaseSegment,
    shape: Shape,
    jitter: bool,
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    Constant(Vector3<f64>),
    /// `peak · sin(π (t − start) / (end − start))`.
    HalfSine(Vector3<f64>),
}

/// Samples in simulated time (record time − offset), strictly increasing, at least one.
#[derive(Clone, Debug)]
struct Samples {
    t_s: Vec<f64>,
    field_mps2: Vec<Vector3<f64>>,
}

#[derive(Default)]
struct SegmentBuilder {
    levels: Vec<Level>,
    t_s: f64,
}

impl SegmentBuilder {
    /// Appends a segment of `duration_s` (skipped when zero).
    fn push(&mut self, phase: FlightPhase, parabola: u32, duration_s: f64, shape: Shape, jitter: bool) {
        if duration_s <= 0.0 {
            return;
        }
        let end_s = self.t_s + duration_s;
        self.levels.push(Level {
            segment: PhaseSegment { phase, parabola, start_s: self.t_s, end_s },
            shape,
            jitter,
        });
        self.t_s = end_s;
    }
}

impl GravityTimeline {
    fn steady(phase: FlightPhase, a: Vector3<f64>, jitter: Option<Jitter>) -> Self {
        let segment = PhaseSegment { phase, parabola: 0, start_s: 0.0, end_s: f64::INFINITY };
        GravityTimeline {
            source: Source::Segments(vec![Level { segment, shape: Shape::Constant(a), jitter: true }]),
            jitter,
            nominal_end_s: None,
        }
    }

    /// Duration of the nominal profile (s): the end of the last pull-out, of the drop (with its
    /// rest after the stop), of the rocket's microgravity phase or of the CSV record; `None`
    /// for unbounded steady profiles (`None`, `Constant`, `Iss`).
    pub fn duration_s(&self) -> Option<f64> {
        self.nominal_end_s
    }

    /// The phase at simulated time `t_s` (times before 0 belong to the first phase).
    pub fn phase_at(&self, t_s: f64) -> FlightPhase {
        match &self.source {
            Source::Segments(levels) => self.level_at(levels, t_s).segment.phase,
            Source::Samples(s) => {
                let (first, last) = (s.t_s[0], s.t_s[s.t_s.len() - 1]);
                if t_s >= first && t_s <= last {
                    FlightPhase::Recorded
                } else {
                    FlightPhase::Held
                }
            }
        }
    }

    /// The phases in time order (for a CSV record: one `Recorded` segment over its span).
    pub fn segments(&self) -> Vec<PhaseSegment> {
        match &self.source {
            Source::Segments(levels) => levels.iter().map(|l| l.segment).collect(),
            Source::Samples(s) => vec![PhaseSegment {
                phase: FlightPhase::Recorded,
                parabola: 0,
                start_s: s.t_s[0],
                end_s: s.t_s[s.t_s.len() - 1],
            }],
        }
    }

    fn level_at<'a>(&self, levels: &'a [Level], t_s: f64) -> &'a Level {
        let k = levels.partition_point(|l| l.segment.start_s <= t_s).saturating_sub(1);
        &levels[k.min(levels.len() - 1)]
    }

    /// The field at `t_s` (m/s², cell frame).
    pub fn field_mps2(&self, t_s: f64) -> Vector3<f64> {
        match &self.source {
            Source::Segments(levels) => {
                let l = self.level_at(levels, t_s);
                let base = match l.shape {
                    Shape::Constant(a) => a,
                    Shape::HalfSine(peak) => {
                        let s = &l.segment;
                        let x = ((t_s - s.start_s) / (s.end_s - s.start_s)).clamp(0.0, 1.0);
                        peak * (PI * x).sin()
                    }
                };
                match (&self.jitter, l.jitter) {
                    (Some(j), true) => base + j.value_mps2(t_s),
                    _ => base,
                }
            }
            Source::Samples(s) => s.interpolate(t_s),
        }
    }
}

impl AccelerationField for GravityTimeline {
    fn acceleration_mps2(&self, t_s: f64) -> Vector3<f64> {
        self.field_mps2(t_s)
    }
}

impl Samples {
    fn interpolate(&self, t_s: f64) -> Vector3<f64> {
        let n = self.t_s.len();
        let k = self.t_s.partition_point(|&t| t <= t_s);
        if k == 0 {
            return self.field_mps2[0];
        }
        if k >= n {
            return self.field_mps2[n - 1];
        }
        let (t0, t1) = (self.t_s[k - 1], self.t_s[k]);
        let x = (t_s - t0) / (t1 - t0);
        self.field_mps2[k - 1] * (1.0 - x) + self.field_mps2[k] * x
    }
}

/// Band-limited isotropic jitter: a fixed sum of sinusoids per axis.
#[derive(Clone, Debug)]
struct Jitter {
    /// Per axis: (angular frequency rad/s, phase rad).
    tones: [Vec<(f64, f64)>; 3],
    amplitude_mps2: f64,
}

impl Jitter {
    /// `None` when `rms_mps2` is 0.
    fn new(prefix: &str, rms_mps2: f64, band_hz: [f64; 2], seed: u64) -> Result<Option<Self>, GravityError> {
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

    fn value_mps2(&self, t_s: f64) -> Vector3<f64> {
        let axis = |tones: &[(f64, f64)]| tones.iter().map(|&(w, p)| (w * t_s + p).sin()).sum::<f64>();
        Vector3::new(axis(&self.tones[0]), axis(&self.tones[1]), axis(&self.tones[2])) * self.amplitude_mps2
    }
}

fn parse_csv(spec: &CsvProfile, text: &str, path: &str) -> Result<Samples, GravityError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((header_line, header)) = lines.next() else {
        return Err(GravityError::CsvEmpty { path: path.into(), what: "header" });
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let columns = [&spec.time_column, &spec.x_column, &spec.y_column, &spec.z_column];
    let mut idx = [0usize; 4];
    for (slot, want) in idx.iter_mut().zip(columns) {
        *slot = names.iter().position(|n| n == want).ok_or_else(|| GravityError::CsvMissingColumn {
            path: path.into(),
            line: header_line,
            column: want.clone(),
        })?;
    }
    let needed = idx.iter().copied().max().unwrap_or(0) + 1;
    let scale = match (spec.units, spec.quantity) {
        (CsvUnits::G, q) => STANDARD_GRAVITY_MPS2 * sign(q),
        (CsvUnits::Mps2, q) => sign(q),
    };
    let mut t_s = Vec::new();
    let mut field = Vec::new();
    for (line, row) in lines {
        let cells: Vec<&str> = row.split(',').map(str::trim).collect();
        if cells.len() < needed {
            return Err(GravityError::CsvSyntax {
                path: path.into(),
                line,
                message: format!("expected at least {needed} fields, found {}", cells.len()),
            });
        }
        let mut vals = [0.0; 4];
        for ((v, &i), name) in vals.iter_mut().zip(&idx).zip(columns) {
            let cell = cells[i];
            *v = cell.parse::<f64>().map_err(|_| GravityError::CsvSyntax {
                path: path.into(),
                line,
                message: format!("column `{name}`: `{cell}` is not a number"),
            })?;
            if !v.is_finite() {
                return Err(GravityError::CsvNonFinite {
                    path: path.into(),
                    line,
                    column: name.clone(),
                    value: cell.into(),
                });
            }
        }
        let t = vals[0] - spec.time_offset_s;
        if let Some(&prev) = t_s.last() {
            if t <= prev {
                return Err(GravityError::CsvNonMonotonic {
                    path: path.into(),
                    line,
                    t_s: vals[0],
                    previous_t_s: prev + spec.time_offset_s,
                });
            }
        }
        t_s.push(t);
        field.push(Vector3::new(vals[1], vals[2], vals[3]) * scale);
    }
    if t_s.is_empty() {
        return Err(GravityError::CsvEmpty { path: path.into(), what: "data rows" });
    }
    Ok(Samples { t_s, field_mps2: field })
}

fn sign(q: CsvQuantity) -> f64 {
    match q {
        CsvQuantity::Accelerometer => -1.0,
        CsvQuantity::Field => 1.0,
    }
}

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be finite"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be finite and ≥ 0"))
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, v, "must be finite and > 0"))
    }
}

fn finite_vec(field: &str, v: [f64; 3]) -> Result<Vector3<f64>, ConfigError> {
    for c in v {
        finite(field, c)?;
    }
    Ok(Vector3::from(v))
}

fn unit_dir(field: &str, v: [f64; 3]) -> Result<Vector3<f64>, ConfigError> {
    let d = finite_vec(field, v)?;
    let n = d.norm();
    if n > 0.0 {
        Ok(d / n)
    } else {
        Err(ConfigError::new(field, n, "must be a non-zero direction"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G0: f64 = STANDARD_GRAVITY_MPS2;

    fn mean_rms(tl: &GravityTimeline, t0: f64, t1: f64, dt: f64) -> (Vector3<f64>, Vector3<f64>) {
        let n = ((t1 - t0) / dt) as usize;
        let mut sum = Vector3::zeros();
        let mut sq = Vector3::zeros();
        for k in 0..n {
            let a = tl.field_mps2(t0 + (k as f64 + 0.5) * dt);
            sum += a;
            sq += a.component_mul(&a);
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean.component_mul(&mean);
        (mean, var.map(|v| v.max(0.0).sqrt()))
    }

    #[test]
    fn parabola_levels_and_phase_timing() -> Result<(), GravityError> {
        let p = ParabolicFlightProfile::default();
        let tl = GravityProfile::ParabolicFlight(p).build(1)?;
        // 10 s lead-in + 31 × (20 + 22 + 20) s + 30 × 100 s between parabolas.
        assert_eq!(tl.duration_s(), Some(10.0 + 31.0 * 62.0 + 30.0 * 100.0));
        let cases = [
            (5.0, FlightPhase::OneG),
            (20.0, FlightPhase::PullUp),
            (41.0, FlightPhase::Microgravity),
            (62.0, FlightPhase::PullOut),
            (100.0, FlightPhase::OneG),
            (172.5, FlightPhase::PullUp),
            (1e6, FlightPhase::OneG),
        ];
        for (t, want) in cases {
            assert_eq!(tl.phase_at(t), want, "t = {t}");
        }
        let segs = tl.segments();
        assert_eq!(segs.len(), 1 + 31 * 3 + 30 + 1);
        let mu: Vec<_> = segs.iter().filter(|s| s.phase == FlightPhase::Microgravity).collect();
        assert_eq!(mu.len(), 31);
        assert_eq!((mu[0].start_s, mu[0].end_s, mu[30].parabola), (30.0, 52.0, 30));
        // 1 g level flight and 1.8 g pull-up / pull-out along −z.
        assert!((tl.field_mps2(5.0) - Vector3::new(0.0, 0.0, -G0)).norm() < 1e-12);
        assert!((tl.field_mps2(15.0).norm() - 1.8 * G0).abs() < 1e-12);
        assert!((tl.field_mps2(60.0).norm() - 1.8 * G0).abs() < 1e-12);
        // Microgravity: mean ≈ 0 within the jitter, RMS ≈ 0.01 g (22 s window: 25 %).
        let rms = p.jitter_rms_g * G0;
        let (mean, sd) = mean_rms(&tl, 30.0, 52.0, 1e-3);
        for k in 0..3 {
            assert!(mean[k].abs() < 0.3 * rms, "axis {k}: mean {} vs rms {rms}", mean[k]);
            assert!((sd[k] / rms - 1.0).abs() < 0.25, "axis {k}: sd {}", sd[k]);
        }
        Ok(())
    }

    #[test]
    fn jitter_rms_matches_over_a_long_window() -> Result<(), GravityError> {
        let iss = IssProfile { jitter_rms_mps2: 1e-3, jitter_band_hz: [0.1, 10.0], ..IssProfile::default() };
        let tl = GravityProfile::Iss(iss).build(42)?;
        let (mean, sd) = mean_rms(&tl, 0.0, 300.0, 1.0 / 997.0);
        for k in 0..3 {
            assert!((sd[k] / 1e-3 - 1.0).abs() < 0.10, "axis {k}: {}", sd[k]);
            assert!((mean[k] - iss.quasi_steady_mps2[k]).abs() < 0.05e-3, "axis {k}: mean {}", mean[k]);
        }
        let rocket = SoundingRocketProfile { jitter_rms_g: 1e-4, ..SoundingRocketProfile::default() };
        let tl = GravityProfile::SoundingRocket(rocket).build(3)?;
        let (_, sd) = mean_rms(&tl, 0.0, 300.0, 1.0 / 997.0);
        for k in 0..3 {
            assert!((sd[k] / (1e-4 * G0) - 1.0).abs() < 0.10, "axis {k}: {}", sd[k]);
        }
        Ok(())
    }

    #[test]
    fn same_seed_same_values_in_any_order() -> Result<(), GravityError> {
        let p = GravityProfile::Iss(IssProfile::default());
        let (a, b, c) = (p.build(7)?, p.build(7)?, p.build(8)?);
        let times: Vec<f64> = (0..500).map(|k| k as f64 * 1.234_567).collect();
        let forward: Vec<_> = times.iter().map(|&t| a.field_mps2(t)).collect();
        let backward: Vec<_> = times.iter().rev().map(|&t| b.field_mps2(t)).collect();
        for (x, y) in forward.iter().zip(backward.iter().rev()) {
            assert_eq!(x, y);
        }
        let differ = times.iter().filter(|&&t| a.field_mps2(t) != c.field_mps2(t)).count();
        assert!(differ > 490, "{differ}");
        Ok(())
    }

    #[test]
    fn iss_quasi_steady_level() -> Result<(), GravityError> {
        let d = IssProfile::default();
        assert!((Vector3::from(d.quasi_steady_mps2).norm() - 1e-6 * G0).abs() < 1e-18);
        // The default jitter is the limit curve's RMS over 0.01–10 Hz: 235 µg.
        assert!((d.jitter_rms_mps2 / G0 - 2.351e-4).abs() < 1e-6, "{}", d.jitter_rms_mps2 / G0);
        let quiet = IssProfile { jitter_rms_mps2: 0.0, ..d };
        let tl = GravityProfile::Iss(quiet).build(0)?;
        for t in [0.0, 17.0, 599.9] {
            assert_eq!(tl.field_mps2(t), Vector3::from(d.quasi_steady_mps2));
            assert_eq!(tl.phase_at(t), FlightPhase::Microgravity);
        }
        assert_eq!(tl.duration_s(), None);
        // Limit curve: flat 1.6 µg bands integrate to 1.6 µg·√(ln 10 / w) per decade.
        let w = 2f64.powf(1.0 / 6.0) - 2f64.powf(-1.0 / 6.0);
        let decade = iss_vibratory_limit_rms_g(0.01, 0.1);
        assert!((decade - 1.6e-6 * (10f64.ln() / w).sqrt()).abs() < 1e-15);
        Ok(())
    }

    #[test]
    fn drop_tower_phases_and_stop() -> Result<(), GravityError> {
        let p = DropTowerProfile::default();
        let tl = GravityProfile::DropTower(p).build(0)?;
        let t_dec = p.deceleration_s();
        assert!((t_dec - 0.1537).abs() < 5e-4, "{t_dec}");
        assert_eq!(tl.duration_s(), Some(1.0 + 4.74 + t_dec + 1.0));
        assert_eq!(tl.phase_at(0.5), FlightPhase::OneG);
        assert_eq!(tl.phase_at(3.0), FlightPhase::Microgravity);
        assert_eq!(tl.phase_at(5.8), FlightPhase::Deceleration);
        assert_eq!(tl.phase_at(7.0), FlightPhase::OneG);
        assert!((tl.field_mps2(3.0).norm() - 1e-6 * G0).abs() < 1e-15);
        // Peak 50 g at mid-pulse; the pulse takes out the velocity of the fall and of itself.
        let t0 = 5.74;
        assert!((tl.field_mps2(t0 + 0.5 * t_dec).norm() - 50.0 * G0).abs() < 1e-9);
        let n = 100_000;
        let h = t_dec / n as f64;
        let impulse: f64 = (0..n).map(|k| -tl.field_mps2(t0 + (k as f64 + 0.5) * h).z * h).sum();
        let want = G0 * (4.74 + t_dec);
        assert!((impulse / want - 1.0).abs() < 1e-6, "{impulse} vs {want}");
        Ok(())
    }

    #[test]
    fn sounding_rocket_residual_and_hold() -> Result<(), GravityError> {
        let tl = GravityProfile::SoundingRocket(SoundingRocketProfile::default()).build(0)?;
        assert_eq!(tl.duration_s(), Some(360.0));
        assert_eq!(tl.phase_at(100.0), FlightPhase::Microgravity);
        assert_eq!(tl.phase_at(400.0), FlightPhase::Held);
        assert!((tl.field_mps2(100.0) - Vector3::new(0.0, 0.0, -1e-4 * G0)).norm() < 1e-15);
        assert_eq!(tl.field_mps2(400.0), tl.field_mps2(100.0));
        Ok(())
    }

    const CSV: &str = "# SAMS-like record\n\
                       t_s, ax, ay, az, temp\n\
                       0.0, 0.0, 0.0, 1.0, 20\n\
                       \n\
                       1.0, 0.5, 0.0, 0.0, 20\n\
                       3.0, 0.5, -1.0, 0.0, 21\n";

    #[test]
    fn csv_interpolates_holds_and_converts() -> Result<(), GravityError> {
        let spec = CsvProfile { units: CsvUnits::G, ..CsvProfile::default() };
        let tl = spec.build_from_str(CSV, "mem.csv")?;
        assert_eq!(tl.duration_s(), Some(3.0));
        // Accelerometer readings → field = −reading, in g.
        let at = |t| tl.field_mps2(t) / -G0;
        assert!((at(0.5) - Vector3::new(0.25, 0.0, 0.5)).norm() < 1e-12);
        assert!((at(2.0) - Vector3::new(0.5, -0.5, 0.0)).norm() < 1e-12);
        assert!((at(-1.0) - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        assert!((at(9.0) - Vector3::new(0.5, -1.0, 0.0)).norm() < 1e-12);
        assert_eq!(tl.phase_at(1.5), FlightPhase::Recorded);
        assert_eq!(tl.phase_at(3.5), FlightPhase::Held);
        let field = CsvProfile { quantity: CsvQuantity::Field, time_offset_s: 1.0, ..CsvProfile::default() };
        let tl = field.build_from_str(CSV, "mem.csv")?;
        assert!((tl.field_mps2(0.0) - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        // The file path is read by build().
        let path = std::env::temp_dir().join(format!("spacegrains-gravity-{}.csv", std::process::id()));
        std::fs::write(&path, CSV).map_err(|source| GravityError::Io { path: "tmp".into(), source })?;
        let spec = CsvProfile { path: path.to_string_lossy().into_owned(), ..CsvProfile::default() };
        let tl = GravityProfile::Csv(spec).build(0);
        let _ = std::fs::remove_file(&path);
        assert!((tl?.field_mps2(0.0) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        Ok(())
    }

    #[test]
    fn csv_errors_name_the_line() {
        let spec = CsvProfile::default();
        let parse = |text: &str| spec.build_from_str(text, "rec.csv");
        let e = parse("t_s,ax,ay,az\n0,0,0,0\n1,0,zero,0\n");
        assert!(matches!(e, Err(GravityError::CsvSyntax { line: 3, .. })), "{e:?}");
        if let Err(e) = e {
            assert_eq!(e.to_string(), "rec.csv:3: column `ay`: `zero` is not a number");
        }
        let e = parse("t_s,ax,ay,az\n0,0,0,0\n1,0,0\n");
        assert!(matches!(e, Err(GravityError::CsvSyntax { line: 3, .. })), "{e:?}");
        let e = parse("t_s,ax,ay,az\n0,0,0,0\n1,NaN,0,0\n");
        assert!(matches!(e, Err(GravityError::CsvNonFinite { line: 3, .. })), "{e:?}");
        let e = parse("t_s,ax,ay,az\n0,0,0,0\n2,0,0,0\n# note\n2,0,0,0\n");
        assert!(matches!(e, Err(GravityError::CsvNonMonotonic { line: 5, .. })), "{e:?}");
        let e = parse("time,ax,ay,az\n0,0,0,0\n");
        assert!(matches!(e, Err(GravityError::CsvMissingColumn { line: 1, .. })), "{e:?}");
        assert!(matches!(parse("t_s,ax,ay,az\n"), Err(GravityError::CsvEmpty { .. })));
        assert!(matches!(parse("# nothing\n"), Err(GravityError::CsvEmpty { .. })));
        let missing = CsvProfile { path: "/nonexistent/record.csv".into(), ..CsvProfile::default() };
        assert!(matches!(GravityProfile::Csv(missing).build(0), Err(GravityError::Io { .. })));
    }

    #[test]
    fn invalid_settings_are_rejected() {
        let bad = [
            GravityProfile::ParabolicFlight(ParabolicFlightProfile { parabolas: 0, ..Default::default() }),
            GravityProfile::ParabolicFlight(ParabolicFlightProfile {
                jitter_band_hz: [5.0, 1.0],
                ..Default::default()
            }),
            GravityProfile::ParabolicFlight(ParabolicFlightProfile {
                g_direction: [0.0; 3],
                ..Default::default()
            }),
            GravityProfile::DropTower(DropTowerProfile { deceleration_peak_g: 1.5, ..Default::default() }),
            GravityProfile::Iss(IssProfile { jitter_rms_mps2: f64::NAN, ..Default::default() }),
            GravityProfile::Constant(ConstantProfile { acceleration_mps2: [f64::INFINITY, 0.0, 0.0] }),
            GravityProfile::SoundingRocket(SoundingRocketProfile {
                microgravity_s: 0.0,
                ..Default::default()
            }),
        ];
        for p in bad {
            assert!(matches!(p.build(0), Err(GravityError::Config(_))), "{p:?}");
        }
    }

    #[test]
    fn none_and_constant() -> Result<(), GravityError> {
        let none = GravityProfile::default().build(0)?;
        assert_eq!(none.field_mps2(12.0), Vector3::zeros());
        assert_eq!(none.phase_at(12.0), FlightPhase::Microgravity);
        let field: Box<dyn AccelerationField> =
            Box::new(GravityProfile::Constant(ConstantProfile::default()).build(0)?);
        assert_eq!(field.acceleration_mps2(3.0), Vector3::new(0.0, 0.0, -G0));
        Ok(())
    }

    #[test]
    fn toml_protocol_sections() -> Result<(), toml::de::Error> {
        let p: GravityProfile = toml::from_str("profile = \"parabolic_flight\"\nparabolas = 5\n")?;
        assert_eq!(
            p,
            GravityProfile::ParabolicFlight(ParabolicFlightProfile { parabolas: 5, ..Default::default() })
        );
        let p: GravityProfile = toml::from_str("profile = \"none\"")?;
        assert_eq!(p, GravityProfile::None);
        let p: GravityProfile = toml::from_str("profile = \"drop_tower\"")?;
        assert_eq!(p, GravityProfile::DropTower(DropTowerProfile::default()));
        let p: GravityProfile =
            toml::from_str("profile = \"csv\"\npath = \"g.csv\"\nunits = \"g\"\nquantity = \"field\"\n")?;
        assert!(matches!(
            p,
            GravityProfile::Csv(CsvProfile { units: CsvUnits::G, quantity: CsvQuantity::Field, .. })
        ));
        assert!(toml::from_str::<GravityProfile>("profile = \"iss\"\njitter_rms = 1.0\n").is_err());
        assert!(toml::from_str::<GravityProfile>("profile = \"moon\"").is_err());
        for p in [
            GravityProfile::Iss(IssProfile::default()),
            GravityProfile::SoundingRocket(SoundingRocketProfile::default()),
            GravityProfile::Constant(ConstantProfile::default()),
        ] {
            let text = toml::to_string(&p).unwrap_or_default();
            assert_eq!(toml::from_str::<GravityProfile>(&text)?, p, "{text}");
        }
        assert_eq!(FlightPhase::PullUp.label(), "pull-up");
        assert_eq!(serde_json::to_string(&FlightPhase::OneG).unwrap_or_default(), "\"1g\"");
        Ok(())
    }
}
