//! The rasterising stage: [`Renderer`] draws the walls, the grains (the AVX2 or the baseline
//! build of the grain loop, picked at run time) and the pistons into its reference-exposure
//! intensity buffer, then hands it to the quantise stage.

use nalgebra::Vector3;

use granular::model::config::PartitionAxis;

use super::quantise::quantise;
use super::raster::{depth_key, wins_tie, GrainRaster, LANES, LANE_OFFSET};
use super::{
    CameraConfig, CameraError, CameraView, Frame, Projection, Scene, BACKGROUND_LEVEL, PISTON_LEVEL,
    WALL_LEVEL,
};

/// Renders frames, keeping its depth and intensity buffers between calls.
#[derive(Clone, Debug)]
pub struct Renderer {
    pub(super) config: CameraConfig,
    /// Linear intensity at the reference exposure.
    pub(super) intensity: Vec<f32>,
    /// Depth (m) of the surface seen at each pixel; +∞ where only background or lines.
    pub(super) depth: Vec<f32>,
    /// Motion-blur accumulator.
    accum: Vec<f32>,
    /// Per grain, the depth of its nearest surface point as a [`depth_key`]: it decides exact
    /// depth ties ([`wins_tie`]).
    keys: Vec<u64>,
    /// Index of the grain shown at each pixel. Read only where a grain of this frame has
    /// written the pixel's depth, so never cleared.
    owner: Vec<u32>,
    /// Whether grains are drawn by the AVX2 build of the same code (detected at run time).
    pub(super) avx2: bool,
}

impl Renderer {
    /// A renderer for a validated `config`.
    pub fn new(config: CameraConfig) -> Result<Self, CameraError> {
        config.validate()?;
        Ok(Renderer {
            config,
            intensity: Vec::new(),
            depth: Vec::new(),
            accum: Vec::new(),
            keys: Vec::new(),
            owner: Vec::new(),
            #[cfg(target_arch = "x86_64")]
            avx2: std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            avx2: false,
        })
    }

    /// The camera settings.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// Renders `scene` as seen by `view`.
    pub fn render(&mut self, view: CameraView, scene: &Scene<'_>) -> Result<Frame, CameraError> {
        let proj = self.rasterise(view, scene)?;
        Ok(quantise(&self.intensity, &proj, self.config.exposure_gain(), self.avx2))
    }

    /// Renders an exposure with motion blur: the mean of `snapshots` (states at equally spaced
    /// instants across the exposure window), then the exposure gain. One snapshot is
    /// [`Renderer::render`]. Every snapshot is imaged with the first one's field of view.
    pub fn render_blurred(
        &mut self,
        view: CameraView,
        snapshots: &[Scene<'_>],
    ) -> Result<Frame, CameraError> {
        let Some(first) = snapshots.first() else {
            return Err(CameraError::NoSnapshot);
        };
        let proj = self.rasterise(view, first)?;
        self.accum.clear();
        self.accum.extend_from_slice(&self.intensity);
        for s in &snapshots[1..] {
            let same_view = Scene {
                half_width_x_m: first.half_width_x_m,
                half_width_y_m: first.half_width_y_m,
                z_min_m: first.z_min_m,
                z_max_m: first.z_max_m,
                ..*s
            };
            self.rasterise(view, &same_view)?;
            for (a, i) in self.accum.iter_mut().zip(&self.intensity) {
                *a += *i;
            }
        }
        let gain = self.config.exposure_gain() / snapshots.len() as f64;
        Ok(quantise(&self.accum, &proj, gain, self.avx2))
    }

    /// Fills `intensity` (reference-exposure grey levels) for one instant.
    fn rasterise(&mut self, view: CameraView, scene: &Scene<'_>) -> Result<Projection, CameraError> {
        scene.validate()?;
        let proj = Projection::for_scene(&self.config, view, scene)?;
        let (w, h) = (proj.width_px as usize, proj.height_px as usize);
        self.intensity.clear();
        self.intensity.resize(w * h + LANES, BACKGROUND_LEVEL as f32);
        self.depth.clear();
        self.depth.resize(w * h + LANES, f32::INFINITY);

        self.owner.resize(w * h + LANES, u32::MAX);

        self.draw_walls(&proj, scene);
        let mut keys = std::mem::take(&mut self.keys);
        keys.clear();
        for (index, (p, &r)) in scene.positions.iter().zip(scene.radii).enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && r.is_finite() && r > 0.0) {
                self.keys = keys;
                return Err(CameraError::InvalidGrain { index });
            }
            keys.push(depth_key(proj.depth_m(p) - r));
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: the CPU has AVX2 (`Renderer::new` detected it), the only requirement of
            // `draw_grains_avx2`.
            unsafe { self.draw_grains_avx2(&proj, scene, &keys) };
            self.keys = keys;
            self.draw_pistons(&proj, scene);
            return Ok(proj);
        }
        self.draw_grains(&proj, scene, &keys);
        self.keys = keys;
        self.draw_pistons(&proj, scene);
        Ok(proj)
    }

    /// Side walls on the first and last columns; partitions seen edge-on as a vertical line,
    /// face-on as their top and bottom edges. Lines lie behind every grain (depth stays +∞).
    pub(super) fn draw_walls(&mut self, proj: &Projection, scene: &Scene<'_>) {
        let (w, h) = (proj.width_px as usize, proj.height_px as usize);
        let level = WALL_LEVEL as f32;
        for row in 0..h {
            self.intensity[row * w] = level;
            self.intensity[row * w + w - 1] = level;
        }
        for part in scene.partitions {
            let z_lo = part.z_lo_m + scene.box_dz_m;
            let z_hi = part.z_hi_m + scene.box_dz_m;
            let row_of = |z: f64| proj.cy_px - (z - proj.z_mid_m) * proj.fy_px_per_m;
            let edge_on = matches!(
                (proj.view, part.axis),
                (CameraView::A, PartitionAxis::Y) | (CameraView::B, PartitionAxis::X)
            );
            if edge_on {
                // The plate lies in the plane through the cell axis: the image column of the axis.
                let col = proj.cx_px.round();
                let (r0, r1) = (row_of(z_hi).ceil().max(0.0), row_of(z_lo).floor().min(h as f64 - 1.0));
                if col >= 0.0 && col < w as f64 && r0 <= r1 {
                    for row in r0 as usize..=r1 as usize {
                        self.intensity[row * w + col as usize] = level;
                    }
                }
            } else {
                let c0 = (proj.cx_px - part.half_span_m * proj.fx_px_per_m).round().max(0.0);
                let c1 = (proj.cx_px + part.half_span_m * proj.fx_px_per_m).round().min(w as f64 - 1.0);
                for z in [z_lo, z_hi] {
                    let row = row_of(z).round();
                    if row >= 0.0 && row < h as f64 && c0 <= c1 {
                        let base = row as usize * w;
                        for c in c0 as usize..=c1 as usize {
                            self.intensity[base + c] = level;
                        }
                    }
                }
            }
        }
    }

    /// [`Renderer::draw_grain`] for every grain, in index order (the image does not depend on
    /// the order: [`wins_tie`] decides exact depth ties).
    #[inline(always)]
    fn draw_grains(&mut self, proj: &Projection, scene: &Scene<'_>, keys: &[u64]) {
        for (index, (p, &r)) in scene.positions.iter().zip(scene.radii).enumerate() {
            self.draw_grain(proj, p, r, index as u32, keys);
        }
    }

    /// [`Renderer::draw_grains`] compiled for AVX2 (twice the lanes of the x86-64 baseline's
    /// SSE2 per instruction). The arithmetic is the same IEEE f32/f64 operations (no FMA), so
    /// the image is the same bytes on either path.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn draw_grains_avx2(&mut self, proj: &Projection, scene: &Scene<'_>, keys: &[u64]) {
        self.draw_grains(proj, scene, keys);
    }

    /// One grain: the pixels whose centres fall inside its disc, shaded as a Lambertian sphere
    /// lit along the view, kept where its surface is nearer than what is already there. A grain
    /// that covers no pixel centre lights its nearest pixel at full level. The per-pixel rule is
    /// [`GrainRaster`]'s, exact ties [`wins_tie`]'s; this applies them 8 or 16 pixels of a row at
    /// a time.
    #[inline(always)]
    fn draw_grain(&mut self, proj: &Projection, p: &Vector3<f64>, r: f64, index: u32, keys: &[u64]) {
        let (w, h) = (proj.width_px as i64, proj.height_px as i64);
        let g = GrainRaster::new(proj, p, r);
        let Some((c0, c1, r0, r1)) = g.bounds(w, h) else {
            return;
        };
        let w = w as usize;
        if c0 == c1 && r0 == r1 {
            let k = r0 as usize * w + c0 as usize;
            let (depth, level) = g.single(c0, r0);
            if let (Some(d), Some(i), Some(o)) =
                (self.depth.get_mut(k), self.intensity.get_mut(k), self.owner.get_mut(k))
            {
                if depth < *d || (depth == *d && wins_tie(keys, index, *o)) {
                    (*d, *i, *o) = (depth, level, index);
                }
            }
            return;
        }
        // Narrow grains (the 8–9 px wide R = 0.5 mm ones at the default scale) in chunks of 8
        // where they fit, the others of 16.
        if c1 - c0 < 8 {
            self.draw_rows::<8>(&g, (c0, c1, r0, r1), w, index, keys);
        } else {
            self.draw_rows::<16>(&g, (c0, c1, r0, r1), w, index, keys);
        }
    }

    /// The rows `r0..=r1` of a grain's box `(c0, c1, r0, r1)` (not a single pixel) in chunks of
    /// `N` ≤ [`LANES`] pixels.
    #[inline(always)]
    fn draw_rows<const N: usize>(
        &mut self,
        g: &GrainRaster,
        (c0, c1, r0, r1): (i64, i64, i64, i64),
        w: usize,
        index: u32,
        keys: &[u64],
    ) {
        const { assert!(N <= LANES) };
        let dx_last = (c1 - g.col_mid) as f32;
        for row in r0..=r1 {
            let base_q = g.base_q(row);
            let row_k = row as usize * w;
            let mut col = c0;
            while col <= c1 {
                let k = row_k + col as usize;
                // The buffers carry LANES ≥ N pixels of padding, so that a chunk at the image's
                // end stays inside them; lanes past c1 keep their values.
                let (Some(depth), Some(level), Some(owner)) = (
                    self.depth.get_mut(k..k + N),
                    self.intensity.get_mut(k..k + N),
                    self.owner.get_mut(k..k + N),
                ) else {
                    break;
                };
                let (Ok(depth), Ok(level), Ok(owner)) = (
                    <&mut [f32; N]>::try_from(depth),
                    <&mut [f32; N]>::try_from(level),
                    <&mut [u32; N]>::try_from(owner),
                ) else {
                    break;
                };
                let dx_col = (col - g.col_mid) as f32;
                if g.shade_chunk(depth, level, owner, index, dx_col, dx_last, base_q) {
                    // Rare: a pixel centre within rounding of the limb (the exact f64 test
                    // decides) or an exact depth tie. The whole rule, lane by lane (it leaves the
                    // lanes shade_chunk has drawn as they are).
                    for (j, off) in LANE_OFFSET.iter().enumerate().take(N.min((c1 - col + 1) as usize)) {
                        let q = g.q(dx_col + off, base_q);
                        let inside = if q.abs() <= g.eps { g.inside(col + j as i64, row) } else { q > 0.0 };
                        if !inside {
                            continue;
                        }
                        let (d, l) = g.shade(q);
                        if d < depth[j] || (d == depth[j] && wins_tie(keys, index, owner[j])) {
                            (depth[j], level[j], owner[j]) = (d, l, index);
                        }
                    }
                }
                col += N as i64;
            }
        }
    }

    /// Pistons: every row whose centre lies beyond a piston face (z ≤ z_bottom or z ≥ z_top).
    pub(super) fn draw_pistons(&mut self, proj: &Projection, scene: &Scene<'_>) {
        let (w, h) = (proj.width_px as usize, proj.height_px as usize);
        let level = PISTON_LEVEL as f32;
        for row in 0..h {
            let z = proj.z_of_row_m(row as f64);
            if z <= scene.z_bottom_m || z >= scene.z_top_m {
                let line = &mut self.intensity[row * w..(row + 1) * w];
                line.fill(level);
                self.depth[row * w..(row + 1) * w].fill(f32::NEG_INFINITY);
            }
        }
    }
}

/// Renders one frame of `scene` seen by `view` (allocates a [`Renderer`]; keep one for a stream
/// of frames).
pub fn render(config: &CameraConfig, view: CameraView, scene: &Scene<'_>) -> Result<Frame, CameraError> {
    Renderer::new(*config)?.render(view, scene)
}
