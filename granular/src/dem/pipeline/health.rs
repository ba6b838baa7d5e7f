//! Health checks: non-finite state, grains escaped from the cell, energy runaway.

use nalgebra::Vector3;
use rayon::prelude::*;

use super::SoftSphereEngine;
use crate::model::error::EngineError;
use crate::model::particles::Grains;
use crate::model::walls::{WallFrame, Walls};

impl SoftSphereEngine {
    pub(super) fn check(&self, worst: Check, t_s: f64) -> Result<(), EngineError> {
        if worst.non_finite != usize::MAX {
            return Err(EngineError::NonFinite { t_s, step: self.step, grain: worst.non_finite });
        }
        if worst.escaped != usize::MAX {
            let p = self.grains.pos[worst.escaped];
            return Err(EngineError::GrainEscaped {
                t_s,
                step: self.step,
                grain: worst.escaped,
                position_m: [p.x, p.y, p.z],
            });
        }
        if worst.max_v2 > self.speed_limit_mps * self.speed_limit_mps {
            return Err(EngineError::EnergyRunaway {
                t_s,
                step: self.step,
                speed_mps: worst.max_v2.sqrt(),
                limit_mps: self.speed_limit_mps,
            });
        }
        Ok(())
    }
}

/// Worst values found by a checking pass (deterministic reductions: max and min).
#[derive(Clone, Copy, Debug)]
pub(super) struct Check {
    max_v2: f64,
    non_finite: usize,
    escaped: usize,
}

impl Check {
    pub(super) const OK: Check = Check { max_v2: 0.0, non_finite: usize::MAX, escaped: usize::MAX };
    pub(super) fn merge(a: Check, b: Check) -> Check {
        Check {
            max_v2: a.max_v2.max(b.max_v2),
            non_finite: a.non_finite.min(b.non_finite),
            escaped: a.escaped.min(b.escaped),
        }
    }
}

#[inline(always)]
pub(super) fn check_grain(
    i: usize,
    r: &Vector3<f64>,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    rad: f64,
    frame: &WallFrame,
    walls: &Walls,
) -> Check {
    // A sum of finite numbers of this size is finite; NaN and ±∞ propagate.
    let finite = (r.x + r.y + r.z + v.x + v.y + v.z + w.x + w.y + w.z).is_finite();
    let escaped = r.x.abs() > walls.half_x_m + rad
        || r.y.abs() > walls.half_y_m + rad
        || r.z < frame.z_bottom_m - rad
        || r.z > frame.z_top_m + rad;
    Check {
        max_v2: v.norm_squared(),
        non_finite: if finite { usize::MAX } else { i },
        escaped: if escaped && finite { i } else { usize::MAX },
    }
}

pub(super) fn finish_pass_check_only(g: &Grains, frame: &WallFrame, walls: &Walls, min_len: usize) -> Check {
    (g.pos.par_iter(), g.vel.par_iter(), g.omega.par_iter(), g.radius.par_iter())
        .into_par_iter()
        .with_min_len(min_len)
        .enumerate()
        .map(|(i, (r, v, w, rad))| check_grain(i, r, v, w, *rad, frame, walls))
        .reduce(|| Check::OK, Check::merge)
}
