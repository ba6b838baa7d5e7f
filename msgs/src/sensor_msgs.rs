//! `sensor_msgs`: IMU, images, camera calibration and point clouds.

use serde::{Deserialize, Serialize};

use crate::geometry_msgs::{Quaternion, Vector3};
use crate::std_msgs::Header;

/// `sensor_msgs/msg/Imu`: orientation, angular velocity and linear acceleration with
/// covariances (row-major 3x3). Element 0 of a covariance set to -1 means "not provided".
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    /// Stamp and frame.
    pub header: Header,
    /// Orientation.
    pub orientation: Quaternion,
    /// Orientation covariance, row-major about x, y, z.
    pub orientation_covariance: [f64; 9],
    /// Angular velocity \[rad/s\].
    pub angular_velocity: Vector3,
    /// Angular velocity covariance, row-major about x, y, z.
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration \[m/s^2\].
    pub linear_acceleration: Vector3,
    /// Linear acceleration covariance, row-major x, y, z.
    pub linear_acceleration_covariance: [f64; 9],
}

/// `sensor_msgs/msg/Image`: an uncompressed image, (0, 0) at the top-left corner.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    /// Acquisition time and optical frame.
    pub header: Header,
    /// Number of rows.
    pub height: u32,
    /// Number of columns.
    pub width: u32,
    /// Pixel encoding, e.g. `mono8`.
    pub encoding: String,
    /// Non-zero if the data is big-endian.
    pub is_bigendian: u8,
    /// Row length \[bytes\].
    pub step: u32,
    /// Pixel data, `step * height` bytes.
    #[serde(with = "crate::cdr::bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/RegionOfInterest`: a sub-window of an image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost pixel of the ROI.
    pub x_offset: u32,
    /// Topmost pixel of the ROI.
    pub y_offset: u32,
    /// Height \[pixels\].
    pub height: u32,
    /// Width \[pixels\].
    pub width: u32,
    /// Whether a distinct rectified ROI should be computed.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`: calibration and meta information of a camera.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Acquisition time (same as the image's) and optical frame.
    pub header: Header,
    /// Calibrated image height \[pixels\].
    pub height: u32,
    /// Calibrated image width \[pixels\].
    pub width: u32,
    /// Distortion model, e.g. `plumb_bob`.
    pub distortion_model: String,
    /// Distortion parameters (model-dependent count).
    pub d: Vec<f64>,
    /// Intrinsic matrix, 3x3 row-major.
    pub k: [f64; 9],
    /// Rectification matrix, 3x3 row-major.
    pub r: [f64; 9],
    /// Projection matrix, 3x4 row-major.
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1: none).
    pub binning_x: u32,
    /// Vertical binning (0 or 1: none).
    pub binning_y: u32,
    /// Region of interest (all zero: full resolution).
    pub roi: RegionOfInterest,
}

crate::ros_message!(Imu, "sensor_msgs/msg/Imu");
crate::ros_message!(Image, "sensor_msgs/msg/Image");
crate::ros_message!(RegionOfInterest, "sensor_msgs/msg/RegionOfInterest");
crate::ros_message!(CameraInfo, "sensor_msgs/msg/CameraInfo");
crate::ros_message!(PointField, "sensor_msgs/msg/PointField");
crate::ros_message!(PointCloud2, "sensor_msgs/msg/PointCloud2");

/// `sensor_msgs/msg/PointField`: one field of a [`PointCloud2`] point.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointField {
    /// Field name, e.g. `x`.
    pub name: String,
    /// Offset from the start of the point \[bytes\].
    pub offset: u32,
    /// Datatype: one of the `PointField::INT8` … `FLOAT64` constants.
    pub datatype: u8,
    /// Number of elements in the field.
    pub count: u32,
}

impl PointField {
    /// `INT8`.
    pub const INT8: u8 = 1;
    /// `UINT8`.
    pub const UINT8: u8 = 2;
    /// `INT16`.
    pub const INT16: u8 = 3;
    /// `UINT16`.
    pub const UINT16: u8 = 4;
    /// `INT32`.
    pub const INT32: u8 = 5;
    /// `UINT32`.
    pub const UINT32: u8 = 6;
    /// `FLOAT32`.
    pub const FLOAT32: u8 = 7;
    /// `FLOAT64`.
    pub const FLOAT64: u8 = 8;
}

/// `sensor_msgs/msg/PointCloud2`: N-dimensional points as a binary blob laid out by `fields`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Acquisition time and frame of the points.
    pub header: Header,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Layout of one point.
    pub fields: Vec<PointField>,
    /// Whether the data is big-endian.
    pub is_bigendian: bool,
    /// Length of a point \[bytes\].
    pub point_step: u32,
    /// Length of a row \[bytes\].
    pub row_step: u32,
    /// Point data, `row_step * height` bytes.
    #[serde(with = "crate::cdr::bytes")]
    pub data: Vec<u8>,
    /// True if there are no invalid points.
    pub is_dense: bool,
}

impl PointCloud2 {
    /// An unordered cloud of little-endian `float32` fields named `names`, one point per
    /// entry of `points` (each as many values as there are names).
    pub fn from_f32_points(
        header: Header,
        names: &[&str],
        points: impl IntoIterator<Item = Vec<f32>>,
    ) -> Self {
        let fields: Vec<PointField> = names
            .iter()
            .enumerate()
            .map(|(i, n)| PointField {
                name: (*n).to_string(),
                offset: 4 * i as u32,
                datatype: PointField::FLOAT32,
                count: 1,
            })
            .collect();
        let point_step = 4 * names.len() as u32;
        let mut data = Vec::new();
        let mut width = 0u32;
        for p in points {
            for k in 0..names.len() {
                data.extend_from_slice(&p.get(k).copied().unwrap_or(f32::NAN).to_le_bytes());
            }
            width += 1;
        }
        Self {
            header,
            height: 1,
            width,
            fields,
            is_bigendian: false,
            point_step,
            row_step: point_step * width,
            data,
            is_dense: true,
        }
    }

    /// The values of the `float32` field `name` of every point, or `None` if there is no such
    /// field, it is not a little-endian `float32`, or the data is shorter than the layout says.
    pub fn f32_field(&self, name: &str) -> Option<Vec<f32>> {
        let f = self.fields.iter().find(|f| f.name == name)?;
        if f.datatype != PointField::FLOAT32 || self.is_bigendian {
            return None;
        }
        let step = self.point_step as usize;
        let n = self.width as usize * self.height as usize;
        let off = f.offset as usize;
        if step < off + 4 || self.data.len() < n.checked_mul(step)? {
            return None;
        }
        Some(
            (0..n)
                .map(|i| {
                    let at = i * step + off;
                    let b = [self.data[at], self.data[at + 1], self.data[at + 2], self.data[at + 3]];
                    f32::from_le_bytes(b)
                })
                .collect(),
        )
    }
}
