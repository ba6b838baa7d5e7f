//! The quantising stage: reference-exposure levels times the exposure gain, rounded and
//! saturated to mono8 (the AVX2 or the baseline build of the same loop, picked at run time).

use super::{Frame, Projection};

/// Scales reference-exposure levels by `gain`, rounds and saturates them to mono8.
/// `avx2`: the CPU has AVX2 (the same arithmetic, twice the lanes).
pub(super) fn quantise(levels: &[f32], proj: &Projection, gain: f64, avx2: bool) -> Frame {
    let gain = gain as f32;
    let n = proj.width_px as usize * proj.height_px as usize;
    // The buffers carry padding past the image (see `Renderer::draw_grain`).
    let levels = levels.get(..n).unwrap_or(levels);
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller found AVX2 on this CPU, the only requirement of `mono8_all_avx2`.
        let data = unsafe { mono8_all_avx2(levels, gain) };
        return Frame { width: proj.width_px, height: proj.height_px, data };
    }
    let _ = avx2;
    Frame { width: proj.width_px, height: proj.height_px, data: mono8_all(levels, gain) }
}

/// [`mono8`] of every level times `gain`.
#[inline(always)]
fn mono8_all(levels: &[f32], gain: f32) -> Vec<u8> {
    let mut data = vec![0u8; levels.len()];
    // A plain loop (not `collect`, a call of its own): inlined, so the AVX2 build covers it.
    for (d, &i) in data.iter_mut().zip(levels) {
        *d = mono8(i * gain);
    }
    data
}

/// [`mono8_all`] compiled for AVX2.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn mono8_all_avx2(levels: &[f32], gain: f32) -> Vec<u8> {
    mono8_all(levels, gain)
}

/// `x.round().clamp(0.0, 255.0) as u8` (round half away from zero, NaN → 0) in f32 arithmetic
/// only, so that [`quantise`] vectorises: clamped, floored with the 2²³ trick (`(c + 2²³) − 2²³`
/// is `c` rounded to an integer, exactly, for 0 ≤ c ≤ 255), the exact fraction compared with ½,
/// and the integer read from the low mantissa bits of `level + 2²³`. Checked against the
/// definition on every f32 in [−400, 400], NaN and ±∞.
#[inline(always)]
pub(super) fn mono8(x: f32) -> u8 {
    const TWO_23: f32 = 8_388_608.0;
    let c = if x > 0.0 { x } else { 0.0 };
    let c = if c < 255.0 { c } else { 255.0 };
    let nearest = (c + TWO_23) - TWO_23;
    let floor = if nearest > c { nearest - 1.0 } else { nearest };
    let rounded = if c - floor >= 0.5 { floor + 1.0 } else { floor };
    (rounded + TWO_23).to_bits() as u8
}
