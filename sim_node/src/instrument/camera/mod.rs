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
//! same bytes). Its cost per frame, measured with `four_thousand_grains_are_fast`, is in
//! docs/decisions/0010-camera-fast-path.md.
//!
//! # Stages
//!
//! One file per stage, in the order a frame goes through them:
//!
//! | stage | file | what |
//! |---|---|---|
//! | settings | `mod.rs` | [`CameraView`], [`CameraConfig`], the grey levels, [`CameraError`] |
//! | scene | `scene.rs` | [`Scene`], its [`Projection`] (cell frame → image), the [`Frame`] |
//! | intrinsics | `intrinsics.rs` | [`CameraIntrinsics`] for sensor_msgs/CameraInfo |
//! | rasterise | `render.rs` | [`Renderer`]: walls, grains (AVX2 or baseline), pistons, blur |
//! | grain rule | `raster.rs` | `GrainRaster` (one disc, `LANES` pixels at a time), depth ties |
//! | quantise | `quantise.rs` | exposure gain, rounding, saturation to mono8 (AVX2 or baseline) |
//!
//! The tests (`tests.rs`) hold a straightforward reference renderer that the fast path must match
//! against byte for byte.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use granular::model::error::ConfigError;

mod intrinsics;
mod quantise;
mod raster;
mod render;
mod scene;
#[cfg(test)]
mod tests;

pub use intrinsics::{intrinsics, CameraIntrinsics, DISTORTION_MODEL};
pub use raster::grain_level;
pub use render::{render, Renderer};
pub use scene::{Frame, Projection, Scene};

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
