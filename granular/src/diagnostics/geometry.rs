//! Small geometry descriptions the diagnostics need (PHYSICS.md §2).
//!
//! Coordinates follow PHYSICS.md §2: z is the driving axis, x and y are
//! transverse, and the origin is the cell centre (the centre of the *box* for
//! the moving Falcon cube: pass positions in the box frame). Every struct is
//! built through a checking constructor, so a value that exists is valid.

use super::{require_non_negative, require_positive, DiagnosticsError};
use std::f64::consts::PI;

/// A closed interval of z, `min_m ≤ z ≤ max_m`, with `max_m > min_m`
/// (PHYSICS.md §4.2: the range the KS test analyses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZRange {
    min_m: f64,
    max_m: f64,
}

impl ZRange {
    /// A z range; fails unless both ends are finite and `max_m > min_m`.
    pub fn new(min_m: f64, max_m: f64) -> Result<Self, DiagnosticsError> {
        if !(min_m.is_finite() && max_m.is_finite()) || max_m <= min_m {
            return Err(DiagnosticsError::InvalidParameter {
                name: "z_range.max_m",
                value: max_m,
                reason: "both ends finite and max_m > min_m",
            });
        }
        Ok(Self { min_m, max_m })
    }

    /// The symmetric range |z| ≤ `half_height_m`.
    pub fn symmetric(half_height_m: f64) -> Result<Self, DiagnosticsError> {
        let h = require_positive("half_height_m", half_height_m)?;
        Self::new(-h, h)
    }

    /// Lower end (m).
    pub fn min_m(&self) -> f64 {
        self.min_m
    }

    /// Upper end (m).
    pub fn max_m(&self) -> f64 {
        self.max_m
    }

    /// Length `max_m − min_m` (m), always > 0.
    pub fn length_m(&self) -> f64 {
        self.max_m - self.min_m
    }

    /// Midpoint (m).
    pub fn centre_m(&self) -> f64 {
        0.5 * (self.min_m + self.max_m)
    }

    /// Whether `z_m` lies in the closed range.
    pub fn contains(&self, z_m: f64) -> bool {
        z_m >= self.min_m && z_m <= self.max_m
    }

    /// Position of `z_m` in the range mapped to [0, 1] (not clamped).
    pub fn normalise(&self, z_m: f64) -> f64 {
        (z_m - self.min_m) / self.length_m()
    }
}

/// The instantaneous inner extent of a rectangular cell: |x| ≤ `half_width_x_m`,
/// |y| ≤ `half_width_y_m`, `z_min_m ≤ z ≤ z_max_m` (the piston faces or box
/// walls at that moment). Used to normalise T_xy and to clip local-φ probes
/// (PHYSICS.md §4.2, A12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellExtent {
    half_width_x_m: f64,
    half_width_y_m: f64,
    z: ZRange,
}

impl CellExtent {
    /// An extent; the half widths must be > 0 and `z_max_m > z_min_m`.
    pub fn new(
        half_width_x_m: f64,
        half_width_y_m: f64,
        z_min_m: f64,
        z_max_m: f64,
    ) -> Result<Self, DiagnosticsError> {
        Ok(Self {
            half_width_x_m: require_positive("half_width_x_m", half_width_x_m)?,
            half_width_y_m: require_positive("half_width_y_m", half_width_y_m)?,
            z: ZRange::new(z_min_m, z_max_m)?,
        })
    }

    /// Half width along x (m).
    pub fn half_width_x_m(&self) -> f64 {
        self.half_width_x_m
    }

    /// Half width along y (m).
    pub fn half_width_y_m(&self) -> f64 {
        self.half_width_y_m
    }

    /// Lower z face (m).
    pub fn z_min_m(&self) -> f64 {
        self.z.min_m()
    }

    /// Upper z face (m).
    pub fn z_max_m(&self) -> f64 {
        self.z.max_m()
    }

    /// The z interval between the faces.
    pub fn z_range(&self) -> ZRange {
        self.z
    }

    /// Inner volume (m³).
    pub fn volume_m3(&self) -> f64 {
        4.0 * self.half_width_x_m * self.half_width_y_m * self.z.length_m()
    }

    /// Signed distances from a point to the six faces, positive inside:
    /// `[x−, x+, y−, y+, z−, z+]`.
    pub(crate) fn face_distances_m(&self, p: &nalgebra::Vector3<f64>) -> [f64; 6] {
        [
            p.x + self.half_width_x_m,
            self.half_width_x_m - p.x,
            p.y + self.half_width_y_m,
            self.half_width_y_m - p.y,
            p.z - self.z.min_m(),
            self.z.max_m() - p.z,
        ]
    }
}

/// A cell whose two z faces are pistons in phase opposition (SpaceGrains cell,
/// PHYSICS.md §2.3–2.6): cross-section `side_x_m × side_y_m`, rest gap L
/// (`rest_gap_m`) between the pistons' rest positions ∓L/2, bottom amplitude
/// A_b and top amplitude A_t (A_h and A_c of §2.6 when the hot plate is at the
/// bottom). Pistons: z_bottom(t) = −L/2 + A_b sin ωt, z_top(t) = +L/2 − A_t sin ωt
/// (A21).
///
/// `Default` is the EPL12 reference set S: ℓ = 30 mm, L = 40 mm, A = 5 mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonCell {
    side_x_m: f64,
    side_y_m: f64,
    rest_gap_m: f64,
    amplitude_bottom_m: f64,
    amplitude_top_m: f64,
}

impl Default for PistonCell {
    fn default() -> Self {
        Self::set_s()
    }
}

impl PistonCell {
    /// A piston cell; fails unless sides and gap are > 0, amplitudes ≥ 0 and
    /// the pistons never meet (L − A_b − A_t > 0).
    pub fn new(
        side_x_m: f64,
        side_y_m: f64,
        rest_gap_m: f64,
        amplitude_bottom_m: f64,
        amplitude_top_m: f64,
    ) -> Result<Self, DiagnosticsError> {
        let cell = Self {
            side_x_m: require_positive("side_x_m", side_x_m)?,
            side_y_m: require_positive("side_y_m", side_y_m)?,
            rest_gap_m: require_positive("rest_gap_m", rest_gap_m)?,
            amplitude_bottom_m: require_non_negative("amplitude_bottom_m", amplitude_bottom_m)?,
            amplitude_top_m: require_non_negative("amplitude_top_m", amplitude_top_m)?,
        };
        if cell.min_gap_m() <= 0.0 {
            return Err(DiagnosticsError::InvalidParameter {
                name: "rest_gap_m",
                value: rest_gap_m,
                reason: "must exceed the sum of the two amplitudes",
            });
        }
        Ok(cell)
    }

    /// A square cell of side ℓ with equal amplitudes A on both pistons.
    pub fn symmetric(side_m: f64, rest_gap_m: f64, amplitude_m: f64) -> Result<Self, DiagnosticsError> {
        Self::new(side_m, side_m, rest_gap_m, amplitude_m, amplitude_m)
    }

    /// EPL12 reference set S (PHYSICS.md §2.3): ℓ = 30 mm, L = 40 mm, A = 5 mm.
    pub fn set_s() -> Self {
        Self {
            side_x_m: 0.030,
            side_y_m: 0.030,
            rest_gap_m: 0.040,
            amplitude_bottom_m: 0.005,
            amplitude_top_m: 0.005,
        }
    }

    /// Whole Maxwell's-demon cell (PHYSICS.md §2.5): ℓ = 30 mm, L = 50 mm, A = 5 mm.
    pub fn maxwell_cell() -> Self {
        Self {
            side_x_m: 0.030,
            side_y_m: 0.030,
            rest_gap_m: 0.050,
            amplitude_bottom_m: 0.005,
            amplitude_top_m: 0.005,
        }
    }

    /// One 15 × 15 mm Maxwell subcell treated as a cell of its own (PHYSICS.md
    /// §5.5): ℓ = 15 mm, L = 50 mm, A = 5 mm.
    pub fn maxwell_subcell() -> Self {
        Self {
            side_x_m: 0.015,
            side_y_m: 0.015,
            rest_gap_m: 0.050,
            amplitude_bottom_m: 0.005,
            amplitude_top_m: 0.005,
        }
    }

    /// Side along x (m).
    pub fn side_x_m(&self) -> f64 {
        self.side_x_m
    }

    /// Side along y (m).
    pub fn side_y_m(&self) -> f64 {
        self.side_y_m
    }

    /// Rest gap L (m).
    pub fn rest_gap_m(&self) -> f64 {
        self.rest_gap_m
    }

    /// Bottom-piston amplitude (m).
    pub fn amplitude_bottom_m(&self) -> f64 {
        self.amplitude_bottom_m
    }

    /// Top-piston amplitude (m).
    pub fn amplitude_top_m(&self) -> f64 {
        self.amplitude_top_m
    }

    /// Largest accessible volume ℓx ℓy (L + A_b + A_t) (m³), the volume behind φ
    /// (PHYSICS.md §4.1, A10).
    pub fn max_volume_m3(&self) -> f64 {
        self.side_x_m * self.side_y_m * (self.rest_gap_m + self.amplitude_bottom_m + self.amplitude_top_m)
    }

    /// Closest approach of the pistons, H = L − A_b − A_t (m), the H of the δ
    /// integral (PHYSICS.md §5.4, A11).
    pub fn min_gap_m(&self) -> f64 {
        self.rest_gap_m - self.amplitude_bottom_m - self.amplitude_top_m
    }

    /// The constraint-free zone never swept by a piston,
    /// −L/2 + A_b ≤ z ≤ L/2 − A_t: the default KS range (PHYSICS.md §2.3, A9).
    pub fn constraint_free_zone(&self) -> ZRange {
        // min_gap > 0 is guaranteed by construction, so max > min.
        ZRange {
            min_m: -0.5 * self.rest_gap_m + self.amplitude_bottom_m,
            max_m: 0.5 * self.rest_gap_m - self.amplitude_top_m,
        }
    }

    /// The cell's inner extent at time `t_s` for drive frequency `frequency_hz`
    /// and piston phase zero (PHYSICS.md §2.3, A21).
    pub fn extent_at(&self, t_s: f64, frequency_hz: f64) -> Result<CellExtent, DiagnosticsError> {
        let s = (2.0 * PI * frequency_hz * t_s).sin();
        CellExtent::new(
            0.5 * self.side_x_m,
            0.5 * self.side_y_m,
            -0.5 * self.rest_gap_m + self.amplitude_bottom_m * s,
            0.5 * self.rest_gap_m - self.amplitude_top_m * s,
        )
    }
}

/// The Falcon replica: a cube of side L that moves rigidly along z
/// (PHYSICS.md §2.2). Diagnostics use the box frame, so positions must be
/// given relative to the box centre.
///
/// `Default` is the PRE11 box: L = 10 mm, A = 2.5 mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBox {
    side_m: f64,
    amplitude_m: f64,
}

impl Default for RigidBox {
    fn default() -> Self {
        Self { side_m: 0.010, amplitude_m: 0.0025 }
    }
}

impl RigidBox {
    /// A rigid cube; fails unless side > 0 and amplitude ≥ 0.
    pub fn new(side_m: f64, amplitude_m: f64) -> Result<Self, DiagnosticsError> {
        Ok(Self {
            side_m: require_positive("side_m", side_m)?,
            amplitude_m: require_non_negative("amplitude_m", amplitude_m)?,
        })
    }

    /// Side L (m).
    pub fn side_m(&self) -> f64 {
        self.side_m
    }

    /// Drive amplitude A (m).
    pub fn amplitude_m(&self) -> f64 {
        self.amplitude_m
    }

    /// Volume L³ (m³), the volume behind η (PHYSICS.md §4.1, A10).
    pub fn volume_m3(&self) -> f64 {
        self.side_m * self.side_m * self.side_m
    }

    /// The KS range |z| ≤ L/2 in the box frame (PHYSICS.md §4.2, A9).
    pub fn ks_zone(&self) -> ZRange {
        ZRange { min_m: -0.5 * self.side_m, max_m: 0.5 * self.side_m }
    }

    /// The box's inner extent in its own frame.
    pub fn extent(&self) -> CellExtent {
        let h = 0.5 * self.side_m;
        CellExtent { half_width_x_m: h, half_width_y_m: h, z: ZRange { min_m: -h, max_m: h } }
    }

    /// Wall-to-wall distance along z used as H in the δ integral: L, since
    /// opposite walls of a rigid box are always L apart (PHYSICS.md A11).
    pub fn min_gap_m(&self) -> f64 {
        self.side_m
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn set_s_geometry() {
        let c = PistonCell::set_s();
        // V_max = 30 × 30 × 50 mm³ (PHYSICS.md §4.1, A10).
        assert!((c.max_volume_m3() - 4.5e-5).abs() < 1e-15);
        assert!((c.min_gap_m() - 0.030).abs() < 1e-15);
        let z = c.constraint_free_zone();
        assert!((z.min_m() + 0.015).abs() < 1e-15 && (z.max_m() - 0.015).abs() < 1e-15);
    }

    #[test]
    fn constructors_reject_bad_values() {
        assert!(PistonCell::symmetric(0.03, 0.010, 0.005).is_err());
        assert!(PistonCell::symmetric(-0.03, 0.040, 0.005).is_err());
        assert!(ZRange::new(1.0, 1.0).is_err());
        assert!(ZRange::new(f64::NAN, 1.0).is_err());
        assert!(CellExtent::new(0.0, 1.0, 0.0, 1.0).is_err());
        assert!(RigidBox::new(0.01, -1.0).is_err());
    }

    #[test]
    fn extent_follows_pistons() {
        let c = PistonCell::set_s();
        // Quarter period: sin = 1, pistons at closest approach, gap L − 2A.
        let e = c.extent_at(0.025, 10.0).unwrap();
        assert!((e.z_range().length_m() - 0.030).abs() < 1e-12);
        assert!((e.volume_m3() - 0.03 * 0.03 * 0.03).abs() < 1e-15);
    }
}
