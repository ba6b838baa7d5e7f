//! The ISS profile: quasi-steady vector plus broadband jitter, and the vibratory limit curve
//! that sets the default jitter level.

use serde::{Deserialize, Serialize};

use super::jitter::Jitter;
use super::timeline::GravityTimeline;
use super::validate::finite_vec;
use super::{FlightPhase, GravityError, STANDARD_GRAVITY_MPS2};

/// The ISS microgravity environment.
///
/// Sources (approximate: the twin's reading of the ISS microgravity requirements as summarised
/// in DeLombard *et al.*, "Microgravity Environment on the International Space Station", NASA
/// TM, NTRS 20040070758; check against the SSP 41000 / SSP 57000 revision in use):
/// quasi-steady (f < 0.01 Hz) magnitude ≤ 1 µg at the payload locations; vibratory limit in
/// one-third-octave-band RMS per axis of 1.6 µg for 0.01–0.1 Hz, 16 µg × f/Hz for 0.1–100 Hz,
/// 1600 µg for 100–300 Hz ([`iss_vibratory_limit_rms_g`]). Measured levels (NASA PIMS, SAMS /
/// MAMS data) vary with crew activity and can be replayed with [`GravityProfile::Csv`].
///
/// [`GravityProfile::Csv`]: super::GravityProfile::Csv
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

impl IssProfile {
    pub(super) fn build(&self, seed: u64) -> Result<GravityTimeline, GravityError> {
        let qs = finite_vec("iss.quasi_steady_mps2", self.quasi_steady_mps2)?;
        let jitter = Jitter::new("iss", self.jitter_rms_mps2, self.jitter_band_hz, seed)?;
        Ok(GravityTimeline::steady(FlightPhase::Microgravity, qs, jitter))
    }
}
