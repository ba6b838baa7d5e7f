//! The intrinsics of the orthographic cameras in the sensor_msgs/CameraInfo layout.

use serde::Serialize;

use super::{CameraConfig, CameraError, CameraView, Projection, Scene};

impl Projection {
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
