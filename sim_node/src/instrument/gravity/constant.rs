//! The constant-field profile (a ground test at 1 g, or any fixed field).

use serde::{Deserialize, Serialize};

use super::STANDARD_GRAVITY_MPS2;

/// A constant field.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConstantProfile {
    /// The field (m/s², cell frame). Default `[0, 0, −g₀]`: a ground test with the cell upright
    /// (the twin's assumption).
    pub acceleration_mps2: [f64; 3],
}

impl Default for ConstantProfile {
    fn default() -> Self {
        ConstantProfile { acceleration_mps2: [0.0, 0.0, -STANDARD_GRAVITY_MPS2] }
    }
}
