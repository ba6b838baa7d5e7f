//! The two synthetic high-speed cameras of the SpaceGrains instrument (PHYSICS.md §3, A25).
//!
//! The thesis says only that "two high-speed cameras film the cell"; it gives no frame rate,
//! resolution or exposure. Every number here is the twin's own assumption and a configuration
//! input ([`CameraConfig`]).
//!
//! # Views and frames
//!
//! Both cameras are **orthographic** (telecentric): a cell point projects along the view axis,
//! so a grain's image size does not depend on its depth.
//!
//! | camera | looks along | image right | image up | depth |
//! |---|---|---|---|---|
//! | `a` | +x | −y | +z | x + ℓ_x/2 (from the x = −ℓ_x/2 window) |
//! | `b` | +y | +x | +z | y + ℓ_y/2 (from the y = −ℓ_y/2 window) |
//!
//! "Image right = −y" for camera `a` is what a right-handed camera looking along +x with +z
//! up sees (a non-mirrored image); camera `b` gets +x to the right by the same rule. The optical
//! frame follows REP 103: x right, y down, z along the view ([`Projection::cell_from_optical`]).
//!
//! The field of view is the whole vessel cross-section horizontally (ℓ_y for `a`, ℓ_x for `b`)
//! times the scene's `[z_min_m, z_max_m]` vertically, so the side walls lie on the first and last
//! image columns. Pixel `(col, row)` has its centre at image coordinates `(u, v) = (col, row)`
//! (the ROS / OpenCV convention); row 0 is the top (+z).
//!
//! # Rendering
//!
//! Dark background; side walls and partitions as 1-pixel lines behind the grains; grains as
//! discs shaded like a Lambertian sphere lit from the camera (`level ∝ a + (1 − a)·cos θ`, so the
//! centre is brightest) with a per-pixel depth buffer on the sphere surface (nearer grains
//! occlude farther ones whatever the draw order); pistons as filled bright bars from their face
//! outwards. Brightness scales with `exposure_s / REFERENCE_EXPOSURE_S` and saturates at 255.
//!
//! A pixel belongs to a grain's disc by an f64 test on its centre; its shading (cos θ, surface
//! depth, grey level) is computed in f32 (the per-pixel rule is `GrainRaster`'s). An exact
//! depth tie goes to the grain whose nearest point is nearer, then to the lower index, so the
//! image does not depend on the drawing order. Each grain rasterises only its bounding box, in
//! index order, 8 or 16 pixels of a row at a time without branches so that the compiler
//! vectorises it (SSE2, or AVX2 where the CPU has it: the same IEEE operations, no FMA, so the
//! same bytes). A 4000-grain 256 × 512 frame costs about 0.47 ms on one core with AVX2,
//! 0.82 ms on the SSE2 path (shared 2-core Xeon VM, `four_thousand_grains_are_fast`).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use granular::model::config::PartitionAxis;
use granular::model::error::ConfigError;
use granular::model::particles::Grains;
use granular::model::walls::{PartitionGeom, WallFrame, Walls};

/// Exposure time at which the nominal grey levels below are reached (s). It is also the
/// default exposure: 200 µs keeps motion blur under one pixel for the cell's fastest grains at
/// the default resolution (v ≈ Aω = 5 mm · 2π · 10 Hz ≈ 0.31 m/s moves 63 µm ≈ 0.54 px of
/// 117 µm). The twin's own assumption.
pub const REFERENCE_EXPOSURE_S: f64 = 200e-6;
/// Background grey level at the reference exposure (a dark, nearly black field).
pub const BACKGROUND_LEVEL: f64 = 12.0;
/// Grey level of the wall and partition lines at the reference exposure.
pub const WALL_LEVEL: f64 = 90.0;
/// Grey level at a grain's centre (surface normal towards the camera) at the reference exposure.
pub const GRAIN_PEAK_LEVEL: f64 = 200.0;
/// Fraction of [`GRAIN_PEAK_LEVEL`] left at a grain's limb (ambient term of the shading).
pub const GRAIN_AMBIENT_FRACTION: f64 = 0.25;
/// Grey level of the pistons at the reference exposure (bright, lit metal).
pub const PISTON_LEVEL: f64 = 235.0;

/// Largest accepted image side (px): a guard against configuration typos that would allocate
/// gigabytes.
pub const MAX_SIDE_PX: u32 = 16_384;

/// Which of the two cameras.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraView {
    /// Camera `a`: looks along +x; image right = −y, image up = +z.
    A,
    /// Camera `b`: looks along +y; image right = +x, image up = +z.
    B,
}

impl CameraView {
    /// Both cameras, in ICD order.
    pub const ALL: [CameraView; 2] = [CameraView::A, CameraView::B];

    /// The ICD name (`a` or `b`).
    pub fn name(self) -> &'static str {
        match self {
            CameraView::A => "a",
            CameraView::B => "b",
        }
    }
}

/// Settings of one camera (both cameras normally share one). Every default is the twin's own
/// assumption: the thesis gives no camera figures (PHYSICS.md §3, A25).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Image width (px). Default 256: 117 µm per pixel across the 30 mm cell, so a
    /// R = 0.5 mm grain is about 8.5 px wide.
    pub width_px: u32,
    /// Image height (px). Default 512: the same scale over a 60 mm z range (square pixels for
    /// the 30 × 60 mm vessel).
    pub height_px: u32,
    /// Frame rate (Hz). Default 100 (the ICD's rate): 10 frames per period of the EPL12
    /// 10 Hz drive.
    pub frame_rate_hz: f64,
    /// Exposure time (s), at most one frame period. Default [`REFERENCE_EXPOSURE_S`].
    pub exposure_s: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig { width_px: 256, height_px: 512, frame_rate_hz: 100.0, exposure_s: REFERENCE_EXPOSURE_S }
    }
}

impl CameraConfig {
    /// Checks every field; the first violation is returned.
    pub fn validate(&self) -> Result<(), CameraError> {
        for (field, v) in [("camera.width_px", self.width_px), ("camera.height_px", self.height_px)] {
            if v == 0 || v > MAX_SIDE_PX {
                return Err(ConfigError::new(field, v as f64, "must be in 1..=16384").into());
            }
        }
        if !(self.frame_rate_hz.is_finite() && self.frame_rate_hz > 0.0) {
            return Err(ConfigError::new("camera.frame_rate_hz", self.frame_rate_hz, "must be > 0").into());
        }
        if !(self.exposure_s.is_finite() && self.exposure_s > 0.0 && self.exposure_s <= self.frame_period_s())
        {
            return Err(ConfigError::new(
                "camera.exposure_s",
                self.exposure_s,
                "must be > 0 and at most one frame period (1 / frame_rate_hz)",
            )
            .into());
        }
        Ok(())
    }

    /// Time between two frames (s).
    pub fn frame_period_s(&self) -> f64 {
        1.0 / self.frame_rate_hz
    }

    /// Simulated time of frame `index` (s): frames start at t = 0 and open their shutter then.
    pub fn frame_time_s(&self, index: u64) -> f64 {
        index as f64 / self.frame_rate_hz
    }

    /// Brightness factor of this exposure relative to [`REFERENCE_EXPOSURE_S`].
    pub fn exposure_gain(&self) -> f64 {
        self.exposure_s / REFERENCE_EXPOSURE_S
    }

    /// Number of pixels of one frame.
    pub fn pixel_count(&self) -> usize {
        self.width_px as usize * self.height_px as usize
    }
}

/// Why a frame could not be rendered.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CameraError {
    /// A camera setting or a scene dimension that cannot work.
    #[error("invalid camera setting: {0}")]
    Config(#[from] ConfigError),
    /// `positions` and `radii` of a scene differ in length.
    #[error("scene has {positions} positions but {radii} radii")]
    LengthMismatch {
        /// Number of positions.
        positions: usize,
        /// Number of radii.
        radii: usize,
    },
    /// A grain with a non-finite position or a non-positive / non-finite radius.
    #[error("grain {index} has a non-finite position or an invalid radius")]
    InvalidGrain {
        /// Index of the grain in the scene.
        index: usize,
    },
    /// Motion blur was asked for with no snapshot.
    #[error("motion blur needs at least one snapshot")]
    NoSnapshot,
}

/// What the cameras see at one instant, in the cell frame (m): origin at the cell centre, z the
/// drive axis (PHYSICS.md §2).
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// Grain centres (m).
    pub positions: &'a [Vector3<f64>],
    /// Grain radii (m), one per position.
    pub radii: &'a [f64],
    /// Half inner width of the vessel along x, ℓ_x/2 (m).
    pub half_width_x_m: f64,
    /// Half inner width of the vessel along y, ℓ_y/2 (m).
    pub half_width_y_m: f64,
    /// Lower end of the imaged z range (bottom image edge) (m).
    pub z_min_m: f64,
    /// Upper end of the imaged z range (top image edge) (m).
    pub z_max_m: f64,
    /// Bottom piston face z (m).
    pub z_bottom_m: f64,
    /// Top piston face z (m).
    pub z_top_m: f64,
    /// Partitions, z range in the cell frame at rest ([`Walls::partitions`]).
    pub partitions: &'a [PartitionGeom],
    /// z displacement of the side walls and partitions in whole-box mode
    /// ([`WallFrame::box_dz_m`]), else 0 (m).
    pub box_dz_m: f64,
}

impl<'a> Scene<'a> {
    /// The scene of an engine state: grains, walls and the wall frame at the same instant, imaged
    /// over `[z_min_m, z_max_m]` (typically the vessel's ±H/2).
    pub fn from_engine(
        grains: &'a Grains,
        walls: &'a Walls,
        frame: &WallFrame,
        z_min_m: f64,
        z_max_m: f64,
    ) -> Self {
        Scene {
            positions: &grains.pos,
            radii: &grains.radius,
            half_width_x_m: walls.half_x_m,
            half_width_y_m: walls.half_y_m,
            z_min_m,
            z_max_m,
            z_bottom_m: frame.z_bottom_m,
            z_top_m: frame.z_top_m,
            partitions: &walls.partitions,
            box_dz_m: frame.box_dz_m,
        }
    }

    fn validate(&self) -> Result<(), CameraError> {
        if self.positions.len() != self.radii.len() {
            return Err(CameraError::LengthMismatch {
                positions: self.positions.len(),
                radii: self.radii.len(),
            });
        }
        for (field, v) in
            [("scene.half_width_x_m", self.half_width_x_m), ("scene.half_width_y_m", self.half_width_y_m)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::new(field, v, "must be > 0").into());
            }
        }
        if !(self.z_min_m.is_finite() && self.z_max_m.is_finite() && self.z_max_m > self.z_min_m) {
            return Err(
                ConfigError::new("scene.z_max_m", self.z_max_m, "must be finite and > z_min_m").into()
            );
        }
        for (field, v) in [
            ("scene.z_bottom_m", self.z_bottom_m),
            ("scene.z_top_m", self.z_top_m),
            ("scene.box_dz_m", self.box_dz_m),
        ] {
            if !v.is_finite() {
                return Err(ConfigError::new(field, v, "must be finite").into());
            }
        }
        Ok(())
    }
}

/// One mono8 image, row-major, top row (+z) first: `data[row * width + col]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Grey levels, `width * height` bytes (sensor_msgs/Image encoding `mono8`, step = width).
    pub data: Vec<u8>,
}

impl Frame {
    /// The grey level at `(col, row)`, or `None` outside the image.
    pub fn pixel(&self, col: u32, row: u32) -> Option<u8> {
        if col >= self.width || row >= self.height {
            return None;
        }
        self.data.get(row as usize * self.width as usize + col as usize).copied()
    }
}

/// The orthographic mapping of one camera: cell frame (m) → image (px) and depth (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// The camera.
    pub view: CameraView,
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
    /// Horizontal scale (px per m).
    pub fx_px_per_m: f64,
    /// Vertical scale (px per m).
    pub fy_px_per_m: f64,
    /// Principal point, horizontal (px): the image of the cell axis, `(width − 1) / 2`.
    pub cx_px: f64,
    /// Principal point, vertical (px): the image of `z_mid`, `(height − 1) / 2`.
    pub cy_px: f64,
    /// z of the image's vertical centre, `(z_min + z_max) / 2` (m).
    pub z_mid_m: f64,
    /// Half width of the vessel across the view (ℓ_y/2 for `a`, ℓ_x/2 for `b`) (m).
    pub half_span_m: f64,
    /// Half width of the vessel along the view (ℓ_x/2 for `a`, ℓ_y/2 for `b`) (m).
    pub half_depth_m: f64,
}

impl Projection {
    /// The projection of `view` for a field of view of the vessel cross-section × `[z_min_m,
    /// z_max_m]`.
    pub fn new(
        config: &CameraConfig,
        view: CameraView,
        half_width_x_m: f64,
        half_width_y_m: f64,
        z_min_m: f64,
        z_max_m: f64,
    ) -> Result<Self, CameraError> {
        config.validate()?;
        for (field, v) in [("scene.half_width_x_m", half_width_x_m), ("scene.half_width_y_m", half_width_y_m)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::new(field, v, "must be > 0").into());
            }
        }
        if !(z_min_m.is_finite() && z_max_m.is_finite() && z_max_m > z_min_m) {
            return Err(ConfigError::new("scene.z_max_m", z_max_m, "must be finite and > z_min_m").into());
        }
        let (half_span_m, half_depth_m) = match view {
            CameraView::A => (half_width_y_m, half_width_x_m),
            CameraView::B => (half_width_x_m, half_width_y_m),
        };
        let (w, h) = (config.width_px as f64, config.height_px as f64);
        Ok(Projection {
            view,
            width_px: config.width_px,
            height_px: config.height_px,
            fx_px_per_m: w / (2.0 * half_span_m),
            fy_px_per_m: h / (z_max_m - z_min_m),
            cx_px: (w - 1.0) / 2.0,
            cy_px: (h - 1.0) / 2.0,
            z_mid_m: 0.5 * (z_min_m + z_max_m),
            half_span_m,
            half_depth_m,
        })
    }

    /// The projection of `view` for `scene`'s field of view.
    pub fn for_scene(
        config: &CameraConfig,
        view: CameraView,
        scene: &Scene<'_>,
    ) -> Result<Self, CameraError> {
        Self::new(config, view, scene.half_width_x_m, scene.half_width_y_m, scene.z_min_m, scene.z_max_m)
    }

    /// Horizontal optical coordinate (m, image right) of a cell point.
    #[inline(always)]
    fn optical_x_m(&self, p: &Vector3<f64>) -> f64 {
        match self.view {
            CameraView::A => -p.y,
            CameraView::B => p.x,
        }
    }

    /// Image coordinates `(u, v)` (px) of a cell point: `u = fx·x_opt + cx`, `v = fy·y_opt + cy`.
    /// Pixel `(col, row)` covers `[col − ½, col + ½] × [row − ½, row + ½]`.
    #[inline(always)]
    pub fn pixel_from_cell(&self, p: &Vector3<f64>) -> (f64, f64) {
        let u = self.fx_px_per_m * self.optical_x_m(p) + self.cx_px;
        let v = self.fy_px_per_m * (self.z_mid_m - p.z) + self.cy_px;
        (u, v)
    }

    /// Depth of a cell point along the view (m) from the front window (x = −ℓ_x/2 for `a`,
    /// y = −ℓ_y/2 for `b`); smaller is nearer.
    #[inline(always)]
    pub fn depth_m(&self, p: &Vector3<f64>) -> f64 {
        match self.view {
            CameraView::A => p.x + self.half_depth_m,
            CameraView::B => p.y + self.half_depth_m,
        }
    }

    /// z (m) at the centre of image row `row`.
    #[inline(always)]
    pub fn z_of_row_m(&self, row: f64) -> f64 {
        self.z_mid_m - (row - self.cy_px) / self.fy_px_per_m
    }

    /// Rotation `cell_from_optical` (columns: optical x, y, z axes in the cell frame) and the
    /// optical origin in the cell frame (m): on the front window, at the cell axis and `z_mid`.
    /// `p_cell = R · p_optical + origin`.
    pub fn cell_from_optical(&self) -> (Matrix3<f64>, Vector3<f64>) {
        match self.view {
            CameraView::A => (
                Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
                Vector3::new(-self.half_depth_m, 0.0, self.z_mid_m),
            ),
            CameraView::B => (
                Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
                Vector3::new(0.0, -self.half_depth_m, self.z_mid_m),
            ),
        }
    }

    /// The intrinsics for sensor_msgs/CameraInfo.
    pub fn intrinsics(&self) -> CameraIntrinsics {
        let (fx, fy, cx, cy) = (self.fx_px_per_m, self.fy_px_per_m, self.cx_px, self.cy_px);
        CameraIntrinsics {
            width: self.width_px,
            height: self.height_px,
            fx_px_per_m: fx,
            fy_px_per_m: fy,
            cx_px: cx,
            cy_px: cy,
            distortion_model: DISTORTION_MODEL,
            d: [0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, 0.0, cx, 0.0, fy, 0.0, cy, 0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// The CameraInfo distortion model: `plumb_bob` with all coefficients zero (no distortion).
pub const DISTORTION_MODEL: &str = "plumb_bob";

/// Intrinsics of an orthographic camera in the sensor_msgs/CameraInfo layout.
///
/// The camera is **orthographic**, not a pinhole: the scales `fx`, `fy` are pixels per metre of
/// the optical frame, not focal lengths in pixels. The projection matrix
/// `P = [fx 0 0 cx; 0 fy 0 cy; 0 0 0 1]` maps an optical-frame point `[X Y Z 1]` to
/// `[u v 1]` whatever its depth Z (the last row `[0 0 0 1]` is what makes it orthographic).
/// `K = [fx 0 cx; 0 fy cy; 0 0 1]` is the same affine map on `(X, Y)`; a consumer that divides by
/// Z as for a pinhole camera will get it wrong. `R` is the identity and `D` is zero
/// (`plumb_bob`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CameraIntrinsics {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Horizontal scale (px per m of the optical frame).
    pub fx_px_per_m: f64,
    /// Vertical scale (px per m of the optical frame).
    pub fy_px_per_m: f64,
    /// Principal point, horizontal (px).
    pub cx_px: f64,
    /// Principal point, vertical (px).
    pub cy_px: f64,
    /// CameraInfo `distortion_model` ([`DISTORTION_MODEL`]).
    pub distortion_model: &'static str,
    /// CameraInfo `d`: plumb_bob coefficients k1, k2, t1, t2, k3 (all zero).
    pub d: [f64; 5],
    /// CameraInfo `k`, row-major 3×3.
    pub k: [f64; 9],
    /// CameraInfo `r`, row-major 3×3 (identity).
    pub r: [f64; 9],
    /// CameraInfo `p`, row-major 3×4 (orthographic).
    pub p: [f64; 12],
}

/// The CameraInfo intrinsics of `view` for `scene`'s field of view.
pub fn intrinsics(
    config: &CameraConfig,
    view: CameraView,
    scene: &Scene<'_>,
) -> Result<CameraIntrinsics, CameraError> {
    Ok(Projection::for_scene(config, view, scene)?.intrinsics())
}

/// Renders frames, keeping its depth and intensity buffers between calls.
#[derive(Clone, Debug)]
pub struct Renderer {
    config: CameraConfig,
    /// Linear intensity at the reference exposure.
    intensity: Vec<f32>,
    /// Depth (m) of the surface seen at each pixel; +∞ where only background or lines.
    depth: Vec<f32>,
    /// Motion-blur accumulator.
    accum: Vec<f32>,
    /// Per grain, the depth of its nearest surface point as a [`depth_key`]: it decides exact
    /// depth ties ([`wins_tie`]).
    keys: Vec<u64>,
    /// Index of the grain shown at each pixel. Read only where a grain of this frame has
    /// written the pixel's depth, so never cleared.
    owner: Vec<u32>,
    /// Whether grains are drawn by the AVX2 build of the same code (detected at run time).
    avx2: bool,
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
    fn draw_walls(&mut self, proj: &Projection, scene: &Scene<'_>) {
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
    fn draw_pistons(&mut self, proj: &Projection, scene: &Scene<'_>) {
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

/// The widest chunk of a row shaded at once by [`Renderer::draw_grain`], and the buffers' padding.
const LANES: usize = 16;
/// Column offsets of the lanes of a chunk.
const LANE_OFFSET: [f32; LANES] =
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
struct GrainRaster {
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
    col_mid: i64,
    /// `u − col_mid` (px), in [−½, ½].
    u_frac: f32,
    /// 1 / r_u² (1/px²).
    inv_ru2: f32,
    /// 1 / r_v² (1/px²).
    inv_rv2: f64,
    /// Bound on |q(f32) − q(f64)| over the bounding box, with a wide margin.
    eps: f32,
    /// Depth of the centre (m).
    depth_c: f32,
    /// Radius (m).
    r: f32,
}

impl GrainRaster {
    #[inline(always)]
    fn new(proj: &Projection, p: &Vector3<f64>, r: f64) -> Self {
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
    fn bounds(&self, w: i64, h: i64) -> Option<(i64, i64, i64, i64)> {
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
    fn inside(&self, col: i64, row: i64) -> bool {
        let dx = (col as f64 - self.u) / self.fx;
        let dy = (row as f64 - self.v) / self.fy;
        1.0 - (dx * dx + dy * dy) / (self.r_m * self.r_m) >= 0.0
    }

    /// `1 − dy²/r²` of row `row`, as `1 − dy_px²/r_v²` (f64, rounded to f32).
    #[inline(always)]
    fn base_q(&self, row: i64) -> f32 {
        let dy_px = row as f64 - self.v;
        (1.0 - dy_px * dy_px * self.inv_rv2) as f32
    }

    /// `q` (f32) of the pixel `dx_col = col − col_mid` columns right of the centre column on a
    /// row of [`GrainRaster::base_q`] `base_q`.
    #[inline(always)]
    fn q(&self, dx_col: f32, base_q: f32) -> f32 {
        let dx = dx_col - self.u_frac;
        base_q - dx * dx * self.inv_ru2
    }

    /// Surface depth (m) and level (reference exposure) of a disc pixel of [`GrainRaster::q`] `q`.
    #[inline(always)]
    fn shade(&self, q: f32) -> (f32, f32) {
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
    fn shade_chunk<const N: usize>(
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
        for j in 0..N {
            let qj = q[j];
            let cos_theta = f32::from_bits(qj.to_bits() & lane_mask(qj > 0.0)).sqrt();
            let d = self.depth_c - self.r * cos_theta;
            let l = GRAIN_LEVEL_0 + GRAIN_LEVEL_1 * cos_theta;
            let sure = in_row[j] & lane_mask(qj > self.eps);
            let take = sure & lane_mask(d < depth[j]);
            rare |= (in_row[j] & lane_mask(qj.abs() <= self.eps)) | (sure & lane_mask(d == depth[j]));
            depth[j] = select(take, d, depth[j]);
            level[j] = select(take, l, level[j]);
            owner[j] = (index & take) | (owner[j] & !take);
        }
        rare != 0
    }

    /// Depth and level of the single pixel `(col, row)` of a grain whose box holds no other
    /// (f64, as [`grain_level`]): inside the disc it is shaded, else it gets the peak level.
    fn single(&self, col: i64, row: i64) -> (f32, f32) {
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
    fn pixel(&self, col: i64, row: i64) -> Option<(f32, f32)> {
        self.inside(col, row).then(|| self.shade(self.q((col - self.col_mid) as f32, self.base_q(row))))
    }
}

/// [`grain_level`] as `GRAIN_LEVEL_0 + GRAIN_LEVEL_1 · cos θ` (f32).
const GRAIN_LEVEL_0: f32 = (GRAIN_PEAK_LEVEL * GRAIN_AMBIENT_FRACTION) as f32;
/// See [`GRAIN_LEVEL_0`].
const GRAIN_LEVEL_1: f32 = (GRAIN_PEAK_LEVEL * (1.0 - GRAIN_AMBIENT_FRACTION)) as f32;

/// Scales reference-exposure levels by `gain`, rounds and saturates them to mono8.
/// `avx2`: the CPU has AVX2 (the same arithmetic, twice the lanes).
fn quantise(levels: &[f32], proj: &Projection, gain: f64, avx2: bool) -> Frame {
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

/// `x.round().clamp(0.0, 255.0) as u8` (round half away from zero, NaN → 0) in f32 arithmetic
/// only, so that [`quantise`] vectorises: clamped, floored with the 2²³ trick (`(c + 2²³) − 2²³`
/// is `c` rounded to an integer, exactly, for 0 ≤ c ≤ 255), the exact fraction compared with ½,
/// and the integer read from the low mantissa bits of `level + 2²³`. Checked against the
/// definition on every f32 in [−400, 400], NaN and ±∞.
#[inline(always)]
fn mono8(x: f32) -> u8 {
    const TWO_23: f32 = 8_388_608.0;
    let c = if x > 0.0 { x } else { 0.0 };
    let c = if c < 255.0 { c } else { 255.0 };
    let nearest = (c + TWO_23) - TWO_23;
    let floor = if nearest > c { nearest - 1.0 } else { nearest };
    let rounded = if c - floor >= 0.5 { floor + 1.0 } else { floor };
    (rounded + TWO_23).to_bits() as u8
}

/// Whether grain `index` takes a pixel that grain `owner` shows at exactly the same depth: the
/// grain with the nearer [`depth_key`] (its nearest surface point), then the lower index, is
/// seen. This is the order of a stable nearest-first sort, so the image is what drawing in that
/// order with a strict depth test gives, whatever the order the grains are drawn in.
#[inline]
fn wins_tie(keys: &[u64], index: u32, owner: u32) -> bool {
    match (keys.get(index as usize), keys.get(owner as usize)) {
        (Some(k_index), Some(k_owner)) => (k_index, index) < (k_owner, owner),
        _ => false,
    }
}

/// An f64 as a u64 of the same order ([`f64::total_cmp`]'s): the sign bit flipped for
/// positive values, every bit for negative ones.
#[inline(always)]
fn depth_key(x: f64) -> u64 {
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

/// Renders one frame of `scene` seen by `view` (allocates a [`Renderer`]; keep one for a stream
/// of frames).
pub fn render(config: &CameraConfig, view: CameraView, scene: &Scene<'_>) -> Result<Frame, CameraError> {
    Renderer::new(*config)?.render(view, scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HALF: f64 = 0.015;
    const R: f64 = 0.5e-3;

    fn scene<'a>(pos: &'a [Vector3<f64>], radii: &'a [f64], parts: &'a [PartitionGeom]) -> Scene<'a> {
        Scene {
            positions: pos,
            radii,
            half_width_x_m: HALF,
            half_width_y_m: HALF,
            z_min_m: -0.03,
            z_max_m: 0.03,
            z_bottom_m: -0.02,
            z_top_m: 0.02,
            partitions: parts,
            box_dz_m: 0.0,
        }
    }

    fn nearest_pixel(proj: &Projection, p: &Vector3<f64>) -> (u32, u32) {
        let (u, v) = proj.pixel_from_cell(p);
        (u.round() as u32, v.round() as u32)
    }

    fn expected_grain_level(proj: &Projection, p: &Vector3<f64>, r: f64, col: u32, row: u32) -> u8 {
        let (u, v) = proj.pixel_from_cell(p);
        let dx = (col as f64 - u) / proj.fx_px_per_m;
        let dy = (row as f64 - v) / proj.fy_px_per_m;
        let q = 1.0 - (dx * dx + dy * dy) / (r * r);
        grain_level(q.max(0.0).sqrt()).round() as u8
    }

    #[test]
    fn frame_size_and_mono8_length() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let f = render(&cfg, CameraView::A, &scene(&[], &[], &[]))?;
        assert_eq!((f.width, f.height), (256, 512));
        assert_eq!(f.data.len(), 256 * 512);
        let cfg = CameraConfig { width_px: 100, height_px: 37, ..cfg };
        let f = render(&cfg, CameraView::B, &scene(&[], &[], &[]))?;
        assert_eq!(f.data.len(), 100 * 37);
        Ok(())
    }

    #[test]
    fn a_grain_is_where_it_is() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        // Camera a: y = +5 mm lies left of centre (image right = −y); z = +4 mm above centre.
        let p = Vector3::new(1e-3, 5e-3, 4e-3);
        let f = render(&cfg, CameraView::A, &scene(&[p], &[R], &[]))?;
        let proj = Projection::new(&cfg, CameraView::A, HALF, HALF, -0.03, 0.03)?;
        let (col, row) = nearest_pixel(&proj, &p);
        // Scale 256 px / 30 mm: y = +5 mm → u = 127.5 − 42.67 ≈ 84.8; z = +4 mm → v = 255.5 − 34.1.
        assert_eq!((col, row), (85, 221));
        let centre = f.pixel(col, row).ok_or(CameraError::NoSnapshot)?;
        assert_eq!(centre, expected_grain_level(&proj, &p, R, col, row));
        assert!(centre > 190, "centre {centre}");
        // Three radii away (12.8 px) along either axis: background.
        let off = (3.0 * R * proj.fx_px_per_m).round() as u32;
        for (c, r) in [(col + off, row), (col - off, row), (col, row + off), (col, row - off)] {
            assert_eq!(f.pixel(c, r), Some(BACKGROUND_LEVEL as u8), "pixel ({c}, {r})");
        }
        // Camera b sees x: x = +1 mm → right of centre.
        let fb = render(&cfg, CameraView::B, &scene(&[p], &[R], &[]))?;
        let pb = Projection::new(&cfg, CameraView::B, HALF, HALF, -0.03, 0.03)?;
        let (cb, rb) = nearest_pixel(&pb, &p);
        assert_eq!((cb, rb), (136, 221));
        assert!(fb.pixel(cb, rb).unwrap_or(0) > 190);
        Ok(())
    }

    #[test]
    fn nearer_grain_occludes_farther_whatever_the_order() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let proj = Projection::new(&cfg, CameraView::A, HALF, HALF, -0.03, 0.03)?;
        // Near (x = −5 mm, small) and far (x = +5 mm, larger, centred 0.6 mm higher) grain.
        let near = Vector3::new(-5e-3, 0.0, 0.0);
        let far = Vector3::new(5e-3, 0.0, 0.6e-3);
        let (col, row) = nearest_pixel(&proj, &near);
        let want_near = expected_grain_level(&proj, &near, R, col, row);
        let want_far = expected_grain_level(&proj, &far, 1e-3, col, row);
        assert!(want_near > want_far + 10, "test needs distinct shading: {want_near} vs {want_far}");
        for (pos, radii) in [([near, far], [R, 1e-3]), ([far, near], [1e-3, R])] {
            let f = render(&cfg, CameraView::A, &scene(&pos, &radii, &[]))?;
            assert_eq!(f.pixel(col, row), Some(want_near));
        }
        // Seen by camera b (depth along y) the two are side by side: both visible.
        let fb = render(&cfg, CameraView::B, &scene(&[near, far], &[R, 1e-3], &[]))?;
        let pb = Projection::new(&cfg, CameraView::B, HALF, HALF, -0.03, 0.03)?;
        for p in [near, far] {
            let (c, r) = nearest_pixel(&pb, &p);
            assert!(fb.pixel(c, r).unwrap_or(0) > 150);
        }
        Ok(())
    }

    #[test]
    fn sub_pixel_grain_still_shows() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        // r = 20 µm is 0.17 px; centred between pixel centres it would cover none of them.
        let p = [Vector3::new(0.0, 0.0, 0.0)];
        let f = render(&cfg, CameraView::A, &scene(&p, &[20e-6], &[]))?;
        assert_eq!(f.pixel(128, 256), Some(GRAIN_PEAK_LEVEL as u8));
        assert_eq!(f.pixel(127, 255), Some(BACKGROUND_LEVEL as u8));
        Ok(())
    }

    #[test]
    fn pistons_on_the_right_rows() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let mut s = scene(&[], &[], &[]);
        s.z_bottom_m = -0.012;
        s.z_top_m = 0.017;
        let f = render(&cfg, CameraView::A, &s)?;
        let proj = Projection::for_scene(&cfg, CameraView::A, &s)?;
        // Face rows: v = 255.5 − z·512/0.06. Bottom −12 mm → 357.9; top +17 mm → 110.4.
        let v_bottom = proj.cy_px - s.z_bottom_m * proj.fy_px_per_m;
        let v_top = proj.cy_px - s.z_top_m * proj.fy_px_per_m;
        assert!((v_bottom - 357.9).abs() < 0.05 && (v_top - 110.4).abs() < 0.05);
        let piston = PISTON_LEVEL as u8;
        let bg = BACKGROUND_LEVEL as u8;
        let col = 100;
        assert_eq!(f.pixel(col, v_bottom.ceil() as u32), Some(piston));
        assert_eq!(f.pixel(col, 511), Some(piston));
        assert_eq!(f.pixel(col, v_bottom.floor() as u32), Some(bg));
        assert_eq!(f.pixel(col, v_top.floor() as u32), Some(piston));
        assert_eq!(f.pixel(col, 0), Some(piston));
        assert_eq!(f.pixel(col, v_top.ceil() as u32), Some(bg));
        // Every pixel of a piston row is piston, walls included.
        assert_eq!(f.pixel(0, 400), Some(piston));
        // Side walls on the first and last columns between the pistons.
        assert_eq!(f.pixel(0, 250), Some(WALL_LEVEL as u8));
        assert_eq!(f.pixel(255, 250), Some(WALL_LEVEL as u8));
        Ok(())
    }

    #[test]
    fn partitions_edge_on_and_face_on() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let parts = [
            PartitionGeom { axis: PartitionAxis::Y, half_span_m: HALF, z_lo_m: -0.015, z_hi_m: 0.015 },
            PartitionGeom { axis: PartitionAxis::X, half_span_m: HALF, z_lo_m: -0.005, z_hi_m: 0.005 },
        ];
        let s = scene(&[], &[], &parts);
        let f = render(&cfg, CameraView::A, &s)?;
        let wall = Some(WALL_LEVEL as u8);
        let bg = Some(BACKGROUND_LEVEL as u8);
        // The y-normal plate is edge-on for camera a: column round(127.5) = 128, |z| ≤ 15 mm.
        assert_eq!(f.pixel(128, 256), wall);
        assert_eq!(f.pixel(128, 140), wall);
        assert_eq!(f.pixel(128, 100), bg);
        // The x-normal plate is face-on: its top and bottom edges as rows.
        let proj = Projection::for_scene(&cfg, CameraView::A, &s)?;
        let row_hi = (proj.cy_px - 0.005 * proj.fy_px_per_m).round() as u32;
        assert_eq!(f.pixel(40, row_hi), wall);
        assert_eq!(f.pixel(40, row_hi - 3), bg);
        // Camera b: the roles swap.
        let fb = render(&cfg, CameraView::B, &s)?;
        assert_eq!(fb.pixel(128, 100), bg);
        assert_eq!(fb.pixel(128, 256), wall);
        assert_eq!(fb.pixel(40, row_hi), bg);
        Ok(())
    }

    #[test]
    fn exposure_scales_brightness_and_saturates() -> Result<(), CameraError> {
        let p = [Vector3::new(0.0, 0.0, 0.0)];
        let cfg = CameraConfig { exposure_s: 2.0 * REFERENCE_EXPOSURE_S, ..CameraConfig::default() };
        let f = render(&cfg, CameraView::A, &scene(&p, &[R], &[]))?;
        assert_eq!(f.pixel(10, 256), Some(2 * BACKGROUND_LEVEL as u8));
        assert_eq!(f.pixel(128, 256), Some(255));
        assert_eq!(f.pixel(0, 511), Some(255));
        let dim = CameraConfig { exposure_s: 0.5 * REFERENCE_EXPOSURE_S, ..CameraConfig::default() };
        let f = render(&dim, CameraView::A, &scene(&p, &[R], &[]))?;
        assert_eq!(f.pixel(10, 256), Some(6));
        Ok(())
    }

    #[test]
    fn motion_blur_averages_snapshots() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let a = [Vector3::new(0.0, 5e-3, 0.0)];
        let b = [Vector3::new(0.0, -5e-3, 0.0)];
        let mut r = Renderer::new(cfg)?;
        let f = r.render_blurred(CameraView::A, &[scene(&a, &[R], &[]), scene(&b, &[R], &[])])?;
        let proj = Projection::new(&cfg, CameraView::A, HALF, HALF, -0.03, 0.03)?;
        for p in [a[0], b[0]] {
            let (c, row) = nearest_pixel(&proj, &p);
            let want = (0.5 * (expected_grain_level(&proj, &p, R, c, row) as f64 + BACKGROUND_LEVEL)).round();
            let got = f.pixel(c, row).unwrap_or(0) as f64;
            assert!((got - want).abs() <= 1.0, "{got} vs {want}");
        }
        assert_eq!(r.render_blurred(CameraView::A, &[]), Err(CameraError::NoSnapshot));
        Ok(())
    }

    #[test]
    fn intrinsics_are_orthographic_and_match_the_projection() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let s = scene(&[], &[], &[]);
        for view in CameraView::ALL {
            let proj = Projection::for_scene(&cfg, view, &s)?;
            let k = intrinsics(&cfg, view, &s)?;
            assert!((k.fx_px_per_m - 256.0 / 0.03).abs() < 1e-9);
            assert!((k.fy_px_per_m - 512.0 / 0.06).abs() < 1e-9);
            assert_eq!((k.cx_px, k.cy_px), (127.5, 255.5));
            assert_eq!(k.distortion_model, "plumb_bob");
            assert_eq!(k.d, [0.0; 5]);
            assert_eq!(&k.p[8..], &[0.0, 0.0, 0.0, 1.0]);
            // P applied to the optical-frame point gives the pixel, whatever the depth.
            let (rot, origin) = proj.cell_from_optical();
            assert!((rot.determinant() - 1.0).abs() < 1e-12);
            let p_cell = Vector3::new(3e-3, -7e-3, 11e-3);
            let o = rot.transpose() * (p_cell - origin);
            let u = k.p[0] * o.x + k.p[1] * o.y + k.p[2] * o.z + k.p[3];
            let v = k.p[4] * o.x + k.p[5] * o.y + k.p[6] * o.z + k.p[7];
            let (pu, pv) = proj.pixel_from_cell(&p_cell);
            assert!((u - pu).abs() < 1e-9 && (v - pv).abs() < 1e-9);
            assert!((o.z - proj.depth_m(&p_cell)).abs() < 1e-12);
        }
        Ok(())
    }

    #[test]
    fn bad_inputs_are_errors() {
        let bad = CameraConfig { exposure_s: 0.02, ..CameraConfig::default() };
        assert!(matches!(Renderer::new(bad), Err(CameraError::Config(_))));
        let zero = CameraConfig { width_px: 0, ..CameraConfig::default() };
        assert!(matches!(Renderer::new(zero), Err(CameraError::Config(_))));
        let cfg = CameraConfig::default();
        let p = [Vector3::new(0.0, 0.0, 0.0)];
        let s = scene(&p, &[], &[]);
        assert_eq!(
            render(&cfg, CameraView::A, &s),
            Err(CameraError::LengthMismatch { positions: 1, radii: 0 })
        );
        let nan = [Vector3::new(f64::NAN, 0.0, 0.0)];
        assert_eq!(
            render(&cfg, CameraView::A, &scene(&nan, &[R], &[])),
            Err(CameraError::InvalidGrain { index: 0 })
        );
        let mut s = scene(&[], &[], &[]);
        s.z_max_m = s.z_min_m;
        assert!(matches!(render(&cfg, CameraView::B, &s), Err(CameraError::Config(_))));
    }

    #[test]
    fn config_toml_defaults_and_unknown_fields() -> Result<(), toml::de::Error> {
        let c: CameraConfig = toml::from_str("frame_rate_hz = 500.0")?;
        assert_eq!(c, CameraConfig { frame_rate_hz: 500.0, ..CameraConfig::default() });
        assert!(toml::from_str::<CameraConfig>("fps = 5.0").is_err());
        let back: CameraConfig = toml::from_str(&toml::to_string(&c).unwrap_or_default())?;
        assert_eq!(back, c);
        Ok(())
    }

    /// Many grains in a dense frame render in a few milliseconds (timing printed; the bound is
    /// loose so a loaded CI machine does not fail it).
    #[test]
    fn four_thousand_grains_are_fast() -> Result<(), CameraError> {
        let mut pos = Vec::new();
        let mut k = 0u64;
        while pos.len() < 4000 {
            // Deterministic quasi-random fill of the slab |z| < 18 mm.
            k += 1;
            let h = |s: u64| ((k.wrapping_mul(s) % 10_007) as f64 / 10_007.0) - 0.5;
            pos.push(Vector3::new(0.028 * h(7919), 0.028 * h(104_729), 0.036 * h(1_299_709)));
        }
        let radii = vec![R; pos.len()];
        let s = scene(&pos, &radii, &[]);
        let mut r = Renderer::new(CameraConfig::default())?;
        let _ = r.render(CameraView::A, &s)?;
        let t0 = std::time::Instant::now();
        let n = 20;
        for _ in 0..n {
            for view in CameraView::ALL {
                let f = r.render(view, &s)?;
                assert_eq!(f.data.len(), 256 * 512);
            }
        }
        let per_frame_ms = t0.elapsed().as_secs_f64() * 1e3 / (2 * n) as f64;
        eprintln!("4000-grain frame: {per_frame_ms:.3} ms");
        assert!(per_frame_ms < 50.0, "{per_frame_ms} ms per frame");
        Ok(())
    }

    /// The straightforward renderer: every grain in index order over its whole bounding box,
    /// each pixel by [`GrainRaster`]'s rule (f64 disc membership, f32 shading), depth-tested
    /// (an exact tie to the nearer key, then the lower index), then `round().clamp()` to mono8.
    fn reference_frame(r: &mut Renderer, view: CameraView, s: &Scene<'_>) -> Result<Vec<u8>, CameraError> {
        let proj = Projection::for_scene(&r.config, view, s)?;
        let (w, h) = (proj.width_px as usize, proj.height_px as usize);
        r.intensity = vec![BACKGROUND_LEVEL as f32; w * h];
        r.depth = vec![f32::INFINITY; w * h];
        let mut owner: Vec<Option<(u64, usize)>> = vec![None; w * h];
        r.draw_walls(&proj, s);
        for (index, (p, &rad)) in s.positions.iter().zip(s.radii).enumerate() {
            let key = (depth_key(proj.depth_m(p) - rad), index);
            let g = GrainRaster::new(&proj, p, rad);
            let Some((c0, c1, r0, r1)) = g.bounds(w as i64, h as i64) else {
                continue;
            };
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let shaded =
                        if c0 == c1 && r0 == r1 { Some(g.single(col, row)) } else { g.pixel(col, row) };
                    let k = row as usize * w + col as usize;
                    if let Some((depth, level)) = shaded {
                        let tie_won = owner[k].is_some_and(|o| key < o);
                        if depth < r.depth[k] || (depth == r.depth[k] && tie_won) {
                            r.depth[k] = depth;
                            r.intensity[k] = level;
                            owner[k] = Some(key);
                        }
                    }
                }
            }
        }
        r.draw_pistons(&proj, s);
        let gain = r.config.exposure_gain() as f32;
        Ok(r.intensity.iter().map(|&i| (i * gain).round().clamp(0.0, 255.0) as u8).collect())
    }

    /// 3000 overlapping grains of mixed radii (0.05 R to 1.55 R, sub-pixel ones included),
    /// a deterministic quasi-random fill of the slab |z| < 18 mm.
    fn mixed_grains() -> (Vec<Vector3<f64>>, Vec<f64>) {
        let mut pos = Vec::new();
        let mut radii = Vec::new();
        let mut k = 0u64;
        while pos.len() < 3000 {
            k += 1;
            let h = |s: u64| ((k.wrapping_mul(s) % 10_007) as f64 / 10_007.0) - 0.5;
            pos.push(Vector3::new(0.028 * h(7919), 0.028 * h(104_729), 0.036 * h(1_299_709)));
            radii.push(R * (0.05 + 1.5 * (h(15_485_863) + 0.5)));
        }
        (pos, radii)
    }

    /// The AVX2 and the baseline (SSE2) builds of the grain loop give the same bytes (where the
    /// CPU has AVX2; elsewhere both renders take the baseline path).
    #[test]
    fn avx2_and_baseline_paths_agree() -> Result<(), CameraError> {
        let (pos, radii) = mixed_grains();
        let s = scene(&pos, &radii, &[]);
        let mut simd = Renderer::new(CameraConfig::default())?;
        let mut baseline = Renderer::new(CameraConfig::default())?;
        baseline.avx2 = false;
        for view in CameraView::ALL {
            assert_eq!(simd.render(view, &s)?, baseline.render(view, &s)?, "{view:?}");
        }
        Ok(())
    }

    /// An exact depth tie at a pixel goes to the grain with the nearer nearest point (the order
    /// of the old nearest-first stable sort), not to the grain drawn first: grain 1 (nearer
    /// key) seen off-centre ties with grain 0 seen at its centre, and grain 1 shows.
    #[test]
    fn exact_depth_tie_goes_to_the_nearer_key() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let proj = Projection::for_scene(&cfg, CameraView::A, &scene(&[], &[], &[]))?;
        let cell = |col: f64, row: f64, x: f64| {
            Vector3::new(
                x,
                -(col - proj.cx_px) / proj.fx_px_per_m,
                proj.z_mid_m - (row - proj.cy_px) / proj.fy_px_per_m,
            )
        };
        let (col, row) = (103i64, 200i64);
        // Grain 1: centred 3 px left of the pixel, so cos θ ≈ 0.7 there.
        let a = cell(100.0, 200.0, -5e-3);
        let ga = GrainRaster::new(&proj, &a, R);
        let (depth_a, level_a) = ga.pixel(col, row).ok_or(CameraError::NoSnapshot)?;
        // Grain 0: centred on the pixel, moved along the view until its depth there is the same f32.
        let r_b = 0.3e-3;
        let x0 = f64::from(depth_a) - proj.half_depth_m + r_b;
        let b = (-3000..3000)
            .map(|k| cell(col as f64, row as f64, x0 + k as f64 * 1e-11))
            .find(|b| GrainRaster::new(&proj, b, r_b).pixel(col, row).is_some_and(|(d, _)| d == depth_a))
            .ok_or(CameraError::NoSnapshot)?;
        let (_, level_b) = GrainRaster::new(&proj, &b, r_b).pixel(col, row).ok_or(CameraError::NoSnapshot)?;
        assert!(depth_key(proj.depth_m(&a) - R) < depth_key(proj.depth_m(&b) - r_b));
        assert!(level_b > level_a + 20.0, "{level_b} vs {level_a}");
        let (pos, radii) = ([b, a], [r_b, R]);
        let s = scene(&pos, &radii, &[]);
        let mut baseline = Renderer::new(cfg)?;
        baseline.avx2 = false;
        for mut renderer in [Renderer::new(cfg)?, baseline] {
            let f = renderer.render(CameraView::A, &s)?;
            assert_eq!(f.pixel(col as u32, row as u32), Some(mono8(level_a)));
            assert_eq!(f.data, reference_frame(&mut Renderer::new(cfg)?, CameraView::A, &s)?);
        }
        Ok(())
    }

    /// Pixel centres on the limb (grains centred on a pixel centre, radii of whole pixels) are
    /// where the f32 `q` cannot decide: the fast path's exact f64 test there gives the
    /// reference's image.
    #[test]
    fn limb_pixels_follow_the_exact_test() -> Result<(), CameraError> {
        let cfg = CameraConfig::default();
        let proj = Projection::for_scene(&cfg, CameraView::A, &scene(&[], &[], &[]))?;
        let mut pos = Vec::new();
        let mut radii = Vec::new();
        for (i, radius_px) in [2.0, 3.0, 4.0, 5.0, 7.0, 10.0].into_iter().enumerate() {
            let (col, row) = (20.0 + 40.0 * i as f64, 100.0 + 40.0 * i as f64);
            let y = -(col - proj.cx_px) / proj.fx_px_per_m;
            let z = proj.z_mid_m - (row - proj.cy_px) / proj.fy_px_per_m;
            pos.push(Vector3::new(-5e-3 + 1e-3 * i as f64, y, z));
            radii.push(radius_px / proj.fx_px_per_m);
        }
        // The scene must hold pixels within eps of the limb, else this tests nothing.
        let mut near_limb = 0;
        for (p, &rad) in pos.iter().zip(&radii) {
            let g = GrainRaster::new(&proj, p, rad);
            let (c0, c1, r0, r1) = g.bounds(256, 512).ok_or(CameraError::NoSnapshot)?;
            for row in r0..=r1 {
                for col in c0..=c1 {
                    near_limb += usize::from(g.q((col - g.col_mid) as f32, g.base_q(row)).abs() <= g.eps);
                }
            }
        }
        assert!(near_limb >= 24, "{near_limb} pixels near the limb");
        let s = scene(&pos, &radii, &[]);
        let (mut fast, mut slow) = (Renderer::new(cfg)?, Renderer::new(cfg)?);
        for view in CameraView::ALL {
            let f = fast.render(view, &s)?;
            assert_eq!(f.data, reference_frame(&mut slow, view, &s)?, "{view:?}");
        }
        Ok(())
    }

    /// The fast path (chunks of LANES pixels, the exact test near the limb, ties by key,
    /// integer rounding) gives the
    /// reference renderer's image: 3000 overlapping grains of mixed radii, both views, a
    /// bright exposure that saturates, sub-pixel grains included.
    #[test]
    fn fast_renderer_matches_the_reference() -> Result<(), CameraError> {
        let (pos, radii) = mixed_grains();
        let s = scene(&pos, &radii, &[]);
        for gain_cfg in [
            CameraConfig::default(),
            CameraConfig { exposure_s: 2.0 * REFERENCE_EXPOSURE_S, ..CameraConfig::default() },
        ] {
            let mut fast = Renderer::new(gain_cfg)?;
            let mut slow = Renderer::new(gain_cfg)?;
            for view in CameraView::ALL {
                let f = fast.render(view, &s)?;
                let reference = reference_frame(&mut slow, view, &s)?;
                let differ = f.data.iter().zip(&reference).filter(|(a, b)| a != b).count();
                assert_eq!(differ, 0, "{view:?}: {differ} pixels differ");
            }
        }
        Ok(())
    }
}
