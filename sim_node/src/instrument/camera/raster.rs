//! The per-pixel rule of one grain ([`GrainRaster`]): its disc in image coordinates, its
//! shading, the branch-free chunks of up to [`LANES`] pixels the compiler vectorises, and the
//! depth keys that decide exact depth ties ([`wins_tie`]).

use nalgebra::Vector3;

use super::{Projection, GRAIN_AMBIENT_FRACTION, GRAIN_PEAK_LEVEL};

/// The widest chunk of a row shaded at once by
/// [`Renderer::draw_grain`](super::Renderer::draw_grain), and the buffers' padding.
pub(super) const LANES: usize = 16;
/// Column offsets of the lanes of a chunk.
pub(super) const LANE_OFFSET: [f32; LANES] =
    [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0];

/// All ones where `b`, else zero: a lane mask for bitwise selects (which vectorise).
#[inline(always)]
fn lane_mask(b: bool) -> u32 {
    0u32.wrapping_sub(u32::from(b))
}

/// `if mask { a } else { b }` for a [`lane_mask`].
#[inline(always)]
fn select(mask: u32, a: f32, b: f32) -> f32 {
    f32::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// One grain's disc in image coordinates, and the per-pixel rule that draws it.
///
/// The rule (the reference renderer of the tests applies it pixel by pixel over the bounding
/// box, the fast path a chunk of a row at a time):
/// - the bounding box is the pixels with centres in `[u − r_u, u + r_u] × [v − r_v, v + r_v]`
///   (`r_u`, `r_v` the radius in px), clipped to the image; a grain whose box holds a single
///   pixel is drawn by [`GrainRaster::single`] (f64, the rule of a sub-pixel grain);
/// - a pixel belongs to the disc when `1 − (dx² + dy²)/r² ≥ 0` in f64 (`dx`, `dy` its centre's
///   offsets from the grain's centre in m) ([`GrainRaster::inside`]);
/// - its shading uses `q = (1 − dy²/r²) − dx²/r_u²` in f32 ([`GrainRaster::base_q`],
///   [`GrainRaster::q`]: `dx = (col − col_mid) − u_frac` in px), `cos θ = √max(q, 0)`, the
///   surface depth `depth_c − r·cos θ` and the level `GRAIN_PEAK_LEVEL · (a + (1 − a)·cos θ)`,
///   all in f32 ([`GrainRaster::shade`]).
///
/// The f32 `q` is within [`GrainRaster::eps`] of the f64 one, so the fast path decides the
/// membership from `q` alone except within `eps` of the limb, where it asks
/// [`GrainRaster::inside`].
#[derive(Clone, Copy, Debug)]
pub(super) struct GrainRaster {
    /// Centre, image coordinates (px).
    u: f64,
    /// Centre, image coordinates (px).
    v: f64,
    /// Radius in px, horizontally.
    ru: f64,
    /// Radius in px, vertically.
    rv: f64,
    /// Radius (m).
    r_m: f64,
    /// Depth of the centre (m).
    depth_c_m: f64,
    /// Horizontal scale (px per m).
    fx: f64,
    /// Vertical scale (px per m).
    fy: f64,
    /// The column nearest the centre (`⌊u + ½⌋`).
    pub(super) col_mid: i64,
    /// `u − col_mid` (px), in [−½, ½].
    u_frac: f32,
    /// 1 / r_u² (1/px²).
    inv_ru2: f32,
    /// 1 / r_v² (1/px²).
    inv_rv2: f64,
    /// Bound on |q(f32) − q(f64)| over the bounding box, with a wide margin.
    pub(super) eps: f32,
    /// Depth of the centre (m).
    depth_c: f32,
    /// Radius (m).
    r: f32,
}

impl GrainRaster {
    #[inline(always)]
    pub(super) fn new(proj: &Projection, p: &Vector3<f64>, r: f64) -> Self {
        let (u, v) = proj.pixel_from_cell(p);
        let ru = r * proj.fx_px_per_m;
        let col_mid = floor_i64(u + 0.5);
        let depth_c_m = proj.depth_m(p);
        let rv = r * proj.fy_px_per_m;
        GrainRaster {
            u,
            v,
            ru,
            rv,
            r_m: r,
            depth_c_m,
            fx: proj.fx_px_per_m,
            fy: proj.fy_px_per_m,
            col_mid,
            u_frac: (u - col_mid as f64) as f32,
            inv_ru2: (1.0 / (ru * ru)) as f32,
            inv_rv2: 1.0 / (rv * rv),
            // In the box |dx| ≤ r_u and 0 ≤ 1 − dy²/r² ≤ 1: a few f32 roundings of numbers ≤ 1
            // (≲ 3·10⁻⁷) plus u_frac's rounding (≤ 3·10⁻⁸ px) scaled by 2/r_u.
            eps: (1e-5 + 1e-6 / ru) as f32,
            depth_c: depth_c_m as f32,
            r: r as f32,
        }
    }

    /// The bounding box `(c0, c1, r0, r1)` clipped to a `w × h` image (see the type's rule);
    /// `None` if it lies outside.
    #[inline(always)]
    pub(super) fn bounds(&self, w: i64, h: i64) -> Option<(i64, i64, i64, i64)> {
        let (mut c0, mut c1) = (ceil_i64(self.u - self.ru), floor_i64(self.u + self.ru));
        let (mut r0, mut r1) = (ceil_i64(self.v - self.rv), floor_i64(self.v + self.rv));
        if c0 > c1 || r0 > r1 {
            // Smaller than a pixel and between pixel centres: the nearest pixel, so that the
            // grain does not vanish.
            let (col, row) = (self.u.round() as i64, self.v.round() as i64);
            (c0, c1, r0, r1) = (col, col, row, row);
        }
        let (c0, c1, r0, r1) = (c0.max(0), c1.min(w - 1), r0.max(0), r1.min(h - 1));
        (c0 <= c1 && r0 <= r1).then_some((c0, c1, r0, r1))
    }

    /// Whether the centre of pixel `(col, row)` lies in the disc (f64).
    #[inline]
    pub(super) fn inside(&self, col: i64, row: i64) -> bool {
        let dx = (col as f64 - self.u) / self.fx;
        let dy = (row as f64 - self.v) / self.fy;
        1.0 - (dx * dx + dy * dy) / (self.r_m * self.r_m) >= 0.0
    }

    /// `1 − dy²/r²` of row `row`, as `1 − dy_px²/r_v²` (f64, rounded to f32).
    #[inline(always)]
    pub(super) fn base_q(&self, row: i64) -> f32 {
        let dy_px = row as f64 - self.v;
        (1.0 - dy_px * dy_px * self.inv_rv2) as f32
    }

    /// `q` (f32) of the pixel `dx_col = col − col_mid` columns right of the centre column on a
    /// row of [`GrainRaster::base_q`] `base_q`.
    #[inline(always)]
    pub(super) fn q(&self, dx_col: f32, base_q: f32) -> f32 {
        let dx = dx_col - self.u_frac;
        base_q - dx * dx * self.inv_ru2
    }

    /// Surface depth (m) and level (reference exposure) of a disc pixel of [`GrainRaster::q`] `q`.
    #[inline(always)]
    pub(super) fn shade(&self, q: f32) -> (f32, f32) {
        let cos_theta = if q > 0.0 { q } else { 0.0 }.sqrt();
        (self.depth_c - self.r * cos_theta, GRAIN_LEVEL_0 + GRAIN_LEVEL_1 * cos_theta)
    }

    /// The rule on the `N` ≤ [`LANES`] pixels `dx_col, dx_col + 1, …` (`dx = col − col_mid`) of a row:
    /// those up to `dx_last` that are surely in the disc (`q > eps`) and nearer than `depth` are
    /// drawn (depth, level, owner `index`); the other lanes keep their values. Returns whether a
    /// lane up to `dx_last` is within `eps` of the limb or surely in the disc at exactly the
    /// depth already there (left for the caller: [`GrainRaster::inside`], [`wins_tie`]).
    /// No branches, bitwise selects: this is what the compiler vectorises.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn shade_chunk<const N: usize>(
        &self,
        depth: &mut [f32; N],
        level: &mut [f32; N],
        owner: &mut [u32; N],
        index: u32,
        dx_col: f32,
        dx_last: f32,
        base_q: f32,
    ) -> bool {
        let mut q = [0.0f32; N];
        let mut in_row = [0u32; N];
        for j in 0..N {
            let dxc = dx_col + LANE_OFFSET[j];
            q[j] = self.q(dxc, base_q);
            in_row[j] = lane_mask(dxc <= dx_last);
        }
        let mut rare = 0u32;
        // The new values go to local arrays first and are then stored whole: a store of
        // `select(take, new, old)` back to the same slot is compiled to a masked store
        // (vpmaskmovd), which is microcoded and several times slower on AMD Zen than a blend
        // and a plain store (the whole frame took 4× longer on a Zen 3 EPYC).
        // (`black_box` hides that the copies equal the slots, which would bring the masked
        // store back.)
        let (mut nd, mut nl, mut no) = std::hint::black_box((*depth, *level, *owner));
        for j in 0..N {
            let qj = q[j];
            let cos_theta = f32::from_bits(qj.to_bits() & lane_mask(qj > 0.0)).sqrt();
            let d = self.depth_c - self.r * cos_theta;
            let l = GRAIN_LEVEL_0 + GRAIN_LEVEL_1 * cos_theta;
            let sure = in_row[j] & lane_mask(qj > self.eps);
            let take = sure & lane_mask(d < nd[j]);
            rare |= (in_row[j] & lane_mask(qj.abs() <= self.eps)) | (sure & lane_mask(d == nd[j]));
            nd[j] = select(take, d, nd[j]);
            nl[j] = select(take, l, nl[j]);
            no[j] = (index & take) | (no[j] & !take);
        }
        (*depth, *level, *owner) = (nd, nl, no);
        rare != 0
    }

    /// Depth and level of the single pixel `(col, row)` of a grain whose box holds no other
    /// (f64, as [`grain_level`]): inside the disc it is shaded, else it gets the peak level.
    pub(super) fn single(&self, col: i64, row: i64) -> (f32, f32) {
        let dx = (col as f64 - self.u) / self.fx;
        let dy = (row as f64 - self.v) / self.fy;
        let mut q = 1.0 - (dx * dx + dy * dy) / (self.r_m * self.r_m);
        if q < 0.0 {
            q = 1.0;
        }
        let cos_theta = q.sqrt();
        ((self.depth_c_m - self.r_m * cos_theta) as f32, grain_level(cos_theta) as f32)
    }

    /// The rule on one pixel of the box (not a single-pixel box): `Some((depth, level))` if it
    /// is in the disc.
    #[cfg(test)]
    pub(super) fn pixel(&self, col: i64, row: i64) -> Option<(f32, f32)> {
        self.inside(col, row).then(|| self.shade(self.q((col - self.col_mid) as f32, self.base_q(row))))
    }
}

/// [`grain_level`] as `GRAIN_LEVEL_0 + GRAIN_LEVEL_1 · cos θ` (f32).
const GRAIN_LEVEL_0: f32 = (GRAIN_PEAK_LEVEL * GRAIN_AMBIENT_FRACTION) as f32;
/// See [`GRAIN_LEVEL_0`].
const GRAIN_LEVEL_1: f32 = (GRAIN_PEAK_LEVEL * (1.0 - GRAIN_AMBIENT_FRACTION)) as f32;

/// `x.floor() as i64` without the libm call (exact for |x| < 2⁶³; NaN → 0).
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

/// `x.ceil() as i64` without the libm call (exact for |x| < 2⁶³; NaN → 0).
#[inline(always)]
fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x {
        t + 1
    } else {
        t
    }
}

/// Whether grain `index` takes a pixel that grain `owner` shows at exactly the same depth: the
/// grain with the nearer [`depth_key`] (its nearest surface point), then the lower index, is
/// seen. This is the order of a stable nearest-first sort, so the image is what drawing in that
/// order with a strict depth test gives, whatever the order the grains are drawn in.
#[inline]
pub(super) fn wins_tie(keys: &[u64], index: u32, owner: u32) -> bool {
    match (keys.get(index as usize), keys.get(owner as usize)) {
        (Some(k_index), Some(k_owner)) => (k_index, index) < (k_owner, owner),
        _ => false,
    }
}

/// An f64 as a u64 of the same order ([`f64::total_cmp`]'s): the sign bit flipped for
/// positive values, every bit for negative ones.
#[inline(always)]
pub(super) fn depth_key(x: f64) -> u64 {
    let bits = x.to_bits();
    if bits >> 63 == 0 {
        bits | 1 << 63
    } else {
        !bits
    }
}

/// Grey level (reference exposure) of a grain surface whose normal makes angle θ with the view:
/// `GRAIN_PEAK_LEVEL · (a + (1 − a) cos θ)`, `a` = [`GRAIN_AMBIENT_FRACTION`].
pub fn grain_level(cos_theta: f64) -> f64 {
    GRAIN_PEAK_LEVEL * (GRAIN_AMBIENT_FRACTION + (1.0 - GRAIN_AMBIENT_FRACTION) * cos_theta)
}
