//! The scene and its projection: what the cameras see at one instant ([`Scene`]), the
//! orthographic mapping of one camera from the cell frame to the image ([`Projection`]), and
//! the image it gives ([`Frame`]).

use nalgebra::{Matrix3, Vector3};

use granular::model::error::ConfigError;
use granular::model::particles::Grains;
use granular::model::walls::{PartitionGeom, WallFrame, Walls};

use super::{CameraConfig, CameraError, CameraView};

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

    pub(super) fn validate(&self) -> Result<(), CameraError> {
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
}
