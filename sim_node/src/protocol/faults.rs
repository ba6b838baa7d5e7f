//! `[[faults]]`: failures a rehearsal injects on purpose, so that operators and ground software
//! can be tested against them. Each fault has a kind (what fails), a target where the kind
//! names one (a piston's accelerometer, a wall's force sensor, a camera), a start (`at_s`, or
//! the first time a condition on gravity holds after `after_s`) and a `duration_s`. The run
//! applies them (`run::faults`); the schedule resolves their windows ([`ScheduledFault`]).
//!
//! Sensor faults change only what the sensor reports; gravity faults change the field the
//! grains feel (and so every physical stream after them); link faults change only what the bus
//! carries, never the recording (the MCAP records what the instrument produced).

use serde::{Deserialize, Serialize};

use super::build::{finite, non_negative, only, positive, required, Origin, R};
use super::raw::{ConditionName, FaultKindName, RawFault};
use super::types::{Condition, RecordingOptions};
use crate::instrument::camera::CameraView;
use crate::instrument::gravity::STANDARD_GRAVITY_MPS2;
use crate::instrument::Piston;
use granular::WallId;

/// What fails.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FaultKind {
    /// The accelerometer reads `bias_mps2` more than the truth.
    AccelerometerBias {
        /// Piston.
        piston: PistonName,
        /// Added to every reading (m/s²).
        bias_mps2: f64,
    },
    /// The accelerometer's offset grows by `drift_mps2_per_s` from the fault's start.
    AccelerometerDrift {
        /// Piston.
        piston: PistonName,
        /// Offset growth (m/s² per s).
        drift_mps2_per_s: f64,
    },
    /// The accelerometer repeats its last reading before the fault.
    AccelerometerStuck {
        /// Piston.
        piston: PistonName,
    },
    /// The accelerometer's messages are lost.
    AccelerometerDropout {
        /// Piston.
        piston: PistonName,
    },
    /// The accelerometer clips at ±`limit_mps2`.
    AccelerometerSaturation {
        /// Piston.
        piston: PistonName,
        /// Clipping level (m/s²).
        limit_mps2: f64,
    },
    /// White Gaussian noise of `noise_rms_mps2` is added to every reading (its own seeded
    /// generator: the instrument's own noise draws do not change).
    AccelerometerNoise {
        /// Piston.
        piston: PistonName,
        /// RMS of the added noise (m/s²).
        noise_rms_mps2: f64,
    },
    /// The wall's force sensor is lost: no mean force, samples or impacts.
    ForceDropout {
        /// Wall.
        wall: WallId,
    },
    /// The force sensor repeats its last reading and detects no impact.
    ForceStuck {
        /// Wall.
        wall: WallId,
    },
    /// The camera's frames (image and camera info) are lost.
    CameraFrameDrop {
        /// Camera.
        camera: CameraName,
    },
    /// The camera repeats its last frame before the fault.
    CameraFreeze {
        /// Camera.
        camera: CameraName,
    },
    /// The camera's frames are black (every pixel 0).
    CameraBlack {
        /// Camera.
        camera: CameraName,
    },
    /// A constant acceleration `accel_mps2` is added to the field the grains feel.
    GSpike {
        /// Added acceleration (m/s², cell frame).
        accel_mps2: [f64; 3],
    },
    /// Band-limited jitter of `jitter_rms_mps2` per axis is added to the field.
    JitterBurst {
        /// RMS per axis (m/s²).
        jitter_rms_mps2: f64,
        /// Band `[lo, hi]` (Hz).
        jitter_band_hz: [f64; 2],
    },
    /// The link is lost: telemetry is not sent on the bus; with `queue`, it is held on board
    /// and sent when the link comes back, else it is dropped.
    LossOfSignal {
        /// Hold telemetry until the link returns (store and forward) instead of dropping it.
        queue: bool,
    },
    /// Every message reaches the bus `delay_s` of simulated time after it was produced.
    BusDelay {
        /// Delay (s).
        delay_s: f64,
    },
    /// The instrument's clock is off by `offset_s`: every stamp it writes (headers, `/clock`,
    /// sample and impact times) jumps by it, and back at the fault's end. The recorder's log
    /// times, the bus's source times and the protocol's own events keep the true time.
    ClockJump {
        /// Jump (s), either sign.
        offset_s: f64,
    },
}

/// A piston, as a fault names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PistonName {
    /// z < 0.
    Bottom,
    /// z > 0.
    Top,
}

impl PistonName {
    /// The instrument's piston.
    pub fn piston(self) -> Piston {
        match self {
            PistonName::Bottom => Piston::Bottom,
            PistonName::Top => Piston::Top,
        }
    }
}

/// A camera, as a fault names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CameraName {
    /// Camera a (along x).
    A,
    /// Camera b (along y).
    B,
}

impl CameraName {
    /// The instrument's camera.
    pub fn view(self) -> CameraView {
        match self {
            CameraName::A => CameraView::A,
            CameraName::B => CameraView::B,
        }
    }
}

impl FaultKind {
    /// The file spelling of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::AccelerometerBias { .. } => "accelerometer_bias",
            FaultKind::AccelerometerDrift { .. } => "accelerometer_drift",
            FaultKind::AccelerometerStuck { .. } => "accelerometer_stuck",
            FaultKind::AccelerometerDropout { .. } => "accelerometer_dropout",
            FaultKind::AccelerometerSaturation { .. } => "accelerometer_saturation",
            FaultKind::AccelerometerNoise { .. } => "accelerometer_noise",
            FaultKind::ForceDropout { .. } => "force_dropout",
            FaultKind::ForceStuck { .. } => "force_stuck",
            FaultKind::CameraFrameDrop { .. } => "camera_frame_drop",
            FaultKind::CameraFreeze { .. } => "camera_freeze",
            FaultKind::CameraBlack { .. } => "camera_black",
            FaultKind::GSpike { .. } => "g_spike",
            FaultKind::JitterBurst { .. } => "jitter_burst",
            FaultKind::LossOfSignal { .. } => "loss_of_signal",
            FaultKind::BusDelay { .. } => "bus_delay",
            FaultKind::ClockJump { .. } => "clock_jump",
        }
    }

    /// What the fault affects, in words (`accelerometer bottom`, `the bus`).
    pub fn target(&self) -> String {
        match self {
            FaultKind::AccelerometerBias { piston, .. }
            | FaultKind::AccelerometerDrift { piston, .. }
            | FaultKind::AccelerometerStuck { piston }
            | FaultKind::AccelerometerDropout { piston }
            | FaultKind::AccelerometerSaturation { piston, .. }
            | FaultKind::AccelerometerNoise { piston, .. } => {
                format!("accelerometer {}", piston.piston().name())
            }
            FaultKind::ForceDropout { wall } | FaultKind::ForceStuck { wall } => {
                format!("force sensor {}", wall.name())
            }
            FaultKind::CameraFrameDrop { camera }
            | FaultKind::CameraFreeze { camera }
            | FaultKind::CameraBlack { camera } => {
                format!("camera {}", camera.view().name())
            }
            FaultKind::GSpike { .. } | FaultKind::JitterBurst { .. } => "gravity".into(),
            FaultKind::LossOfSignal { .. } | FaultKind::BusDelay { .. } => "the bus".into(),
            FaultKind::ClockJump { .. } => "the instrument's clock".into(),
        }
    }
}

/// When a fault starts, as written.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FaultStart {
    /// At this simulated time (s).
    At(f64),
    /// The first time `condition` holds at or after `after_s`.
    When {
        /// The condition (on gravity).
        condition: Condition,
        /// From when it is looked for (s).
        after_s: f64,
    },
}

/// One `[[faults]]` entry, checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Its name: `name`, else `faults[i] <kind>`.
    pub name: String,
    /// What fails.
    pub kind: FaultKind,
    /// When it starts.
    pub start: FaultStart,
    /// How long it lasts (s).
    pub duration_s: f64,
    /// Where it is in the file (`faults[i]`).
    pub path: String,
}

/// A fault with its window resolved for a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduledFault {
    /// Zero-based index in `[[faults]]`.
    pub index: usize,
    /// The fault.
    pub fault: Fault,
    /// Start (s).
    pub start_s: f64,
    /// End (s), exclusive.
    pub end_s: f64,
}

impl ScheduledFault {
    /// Whether simulated time `t_s` is inside the window.
    pub fn active_at(&self, t_s: f64) -> bool {
        t_s >= self.start_s - 1e-9 && t_s < self.end_s - 1e-9
    }
}

/// Builds `faults[i]`, checking its target against what the protocol records.
pub(super) fn build_fault(o: &Origin, i: usize, f: &RawFault, rec: &RecordingOptions) -> R<Fault> {
    let p = format!("faults[{i}]");
    let path = |name: &str| format!("{p}.{name}");
    let kind_name = kind_name(f.kind);
    let what = format!("kind = \"{kind_name}\"");
    let takes = |extra: &[&str]| {
        let common =
            ["kind", "name", "target", "at_s", "condition", "threshold_g", "hold_s", "after_s", "duration_s"];
        let all: Vec<&str> = common.iter().chain(extra).copied().collect();
        only(o, &p, &what, &all, &set_fields(f))
    };
    let kind = match f.kind {
        FaultKindName::AccelerometerBias => {
            takes(&["bias_mps2"])?;
            let bias_mps2 =
                finite(o, &path("bias_mps2"), required(o, &path("bias_mps2"), &what, f.bias_mps2)?)?;
            FaultKind::AccelerometerBias { piston: piston(o, &p, f, rec)?, bias_mps2 }
        }
        FaultKindName::AccelerometerDrift => {
            takes(&["drift_mps2_per_s"])?;
            let v = required(o, &path("drift_mps2_per_s"), &what, f.drift_mps2_per_s)?;
            FaultKind::AccelerometerDrift {
                piston: piston(o, &p, f, rec)?,
                drift_mps2_per_s: finite(o, &path("drift_mps2_per_s"), v)?,
            }
        }
        FaultKindName::AccelerometerStuck => {
            takes(&[])?;
            FaultKind::AccelerometerStuck { piston: piston(o, &p, f, rec)? }
        }
        FaultKindName::AccelerometerDropout => {
            takes(&[])?;
            FaultKind::AccelerometerDropout { piston: piston(o, &p, f, rec)? }
        }
        FaultKindName::AccelerometerSaturation => {
            takes(&["limit_mps2"])?;
            let v = required(o, &path("limit_mps2"), &what, f.limit_mps2)?;
            FaultKind::AccelerometerSaturation {
                piston: piston(o, &p, f, rec)?,
                limit_mps2: positive(o, &path("limit_mps2"), v)?,
            }
        }
        FaultKindName::AccelerometerNoise => {
            takes(&["noise_rms_mps2"])?;
            let v = required(o, &path("noise_rms_mps2"), &what, f.noise_rms_mps2)?;
            FaultKind::AccelerometerNoise {
                piston: piston(o, &p, f, rec)?,
                noise_rms_mps2: positive(o, &path("noise_rms_mps2"), v)?,
            }
        }
        FaultKindName::ForceDropout => {
            takes(&[])?;
            FaultKind::ForceDropout { wall: wall(o, &p, f, rec)? }
        }
        FaultKindName::ForceStuck => {
            takes(&[])?;
            FaultKind::ForceStuck { wall: wall(o, &p, f, rec)? }
        }
        FaultKindName::CameraFrameDrop | FaultKindName::CameraFreeze | FaultKindName::CameraBlack => {
            takes(&[])?;
            let camera = camera(o, &p, f, rec)?;
            match f.kind {
                FaultKindName::CameraFrameDrop => FaultKind::CameraFrameDrop { camera },
                FaultKindName::CameraFreeze => FaultKind::CameraFreeze { camera },
                _ => FaultKind::CameraBlack { camera },
            }
        }
        FaultKindName::GSpike
        | FaultKindName::JitterBurst
        | FaultKindName::LossOfSignal
        | FaultKindName::BusDelay
        | FaultKindName::ClockJump => untargeted(o, &p, f, &what, takes)?,
    };
    let start = start(o, &p, f)?;
    let d = required(o, &path("duration_s"), &what, f.duration_s)?;
    let duration_s = positive(o, &path("duration_s"), d)?;
    let name = f.name.clone().unwrap_or_else(|| format!("{p} {kind_name}"));
    Ok(Fault { name, kind, start, duration_s, path: p })
}

/// The faults without a target: gravity and the link.
fn untargeted(
    o: &Origin,
    p: &str,
    f: &RawFault,
    what: &str,
    takes: impl Fn(&[&str]) -> R<()>,
) -> R<FaultKind> {
    let path = |name: &str| format!("{p}.{name}");
    let kind = match f.kind {
        FaultKindName::GSpike => {
            takes(&["accel_mps2"])?;
            let a = required(o, &path("accel_mps2"), what, f.accel_mps2)?;
            for (k, v) in a.iter().enumerate() {
                finite(o, &format!("{p}.accel_mps2[{k}]"), *v)?;
            }
            FaultKind::GSpike { accel_mps2: a }
        }
        FaultKindName::JitterBurst => {
            takes(&["jitter_rms_mps2", "jitter_band_hz"])?;
            let rms = required(o, &path("jitter_rms_mps2"), what, f.jitter_rms_mps2)?;
            let band = f.jitter_band_hz.unwrap_or([0.1, 10.0]);
            if !(band[0].is_finite() && band[1].is_finite() && band[0] > 0.0 && band[1] > band[0]) {
                return Err(o.refused(
                    &path("jitter_band_hz"),
                    format!("must be [lo, hi] with 0 < lo < hi (got [{}, {}])", band[0], band[1]),
                ));
            }
            FaultKind::JitterBurst {
                jitter_rms_mps2: positive(o, &path("jitter_rms_mps2"), rms)?,
                jitter_band_hz: band,
            }
        }
        FaultKindName::LossOfSignal => {
            takes(&["queue"])?;
            FaultKind::LossOfSignal { queue: f.queue.unwrap_or(false) }
        }
        FaultKindName::ClockJump => {
            takes(&["offset_s"])?;
            let v = finite(o, &path("offset_s"), required(o, &path("offset_s"), what, f.offset_s)?)?;
            if v == 0.0 || v.abs() > MAX_CLOCK_JUMP_S {
                return Err(o.refused(
                    &path("offset_s"),
                    format!("must be non-zero and at most {MAX_CLOCK_JUMP_S} s either way (got {v})"),
                ));
            }
            FaultKind::ClockJump { offset_s: v }
        }
        _ => {
            takes(&["delay_s"])?;
            let d = required(o, &path("delay_s"), what, f.delay_s)?;
            let delay_s = positive(o, &path("delay_s"), d)?;
            if delay_s > MAX_BUS_DELAY_S {
                return Err(
                    o.refused(&path("delay_s"), format!("at most {MAX_BUS_DELAY_S} s (got {delay_s})"))
                );
            }
            FaultKind::BusDelay { delay_s }
        }
    };
    if f.target.is_some() {
        return Err(
            o.malformed(&path("target"), format!("{what} takes no target: it affects {}", kind.target()))
        );
    }
    Ok(kind)
}

/// Largest clock jump (s), either way: a day.
pub const MAX_CLOCK_JUMP_S: f64 = 86_400.0;

/// Longest bus delay (s): a minute of telemetry held on board.
pub const MAX_BUS_DELAY_S: f64 = 60.0;

fn start(o: &Origin, p: &str, f: &RawFault) -> R<FaultStart> {
    let path = |name: &str| format!("{p}.{name}");
    match (f.at_s, f.condition) {
        (Some(_), Some(_)) => Err(o.malformed(&path("condition"), "give at_s or a condition, not both")),
        (None, None) => {
            Err(o.malformed(p, "a fault starts at_s = … or on a condition (condition = \"gravity_below\")"))
        }
        (Some(t), None) => {
            for extra in ["threshold_g", "hold_s", "after_s"] {
                if set_fields(f).iter().any(|(n, set)| *n == extra && *set) {
                    return Err(
                        o.malformed(&path(extra), format!("`{extra}` goes with a condition, not with at_s"))
                    );
                }
            }
            Ok(FaultStart::At(non_negative(o, &path("at_s"), t)?))
        }
        (None, Some(ConditionName::GravityBelow)) => {
            let what = "condition = \"gravity_below\"";
            let th =
                positive(o, &path("threshold_g"), required(o, &path("threshold_g"), what, f.threshold_g)?)?;
            let hold_s = non_negative(o, &path("hold_s"), f.hold_s.unwrap_or(0.0))?;
            let after_s = non_negative(o, &path("after_s"), f.after_s.unwrap_or(0.0))?;
            let condition = Condition::GravityBelow { threshold_mps2: th * STANDARD_GRAVITY_MPS2, hold_s };
            Ok(FaultStart::When { condition, after_s })
        }
    }
}

fn target<'f>(o: &Origin, p: &str, f: &'f RawFault, what: &str, options: &str) -> R<&'f str> {
    f.target.as_deref().ok_or_else(|| {
        o.malformed(&format!("{p}.target"), format!("missing field (required by {what}: {options})"))
    })
}

fn piston(o: &Origin, p: &str, f: &RawFault, rec: &RecordingOptions) -> R<PistonName> {
    let what = format!("kind = \"{}\"", kind_name(f.kind));
    let t = target(o, p, f, &what, "bottom or top")?;
    let piston = match t {
        "bottom" => PistonName::Bottom,
        "top" => PistonName::Top,
        other => {
            return Err(o.refused(
                &format!("{p}.target"),
                format!("unknown piston `{other}`: an accelerometer sits on the bottom or the top piston"),
            ))
        }
    };
    if !rec.accelerometers {
        return Err(o.refused(
            &format!("{p}.target"),
            "the accelerometers are off (recording.accelerometers = false): nothing to fail",
        ));
    }
    Ok(piston)
}

fn wall(o: &Origin, p: &str, f: &RawFault, rec: &RecordingOptions) -> R<WallId> {
    let what = format!("kind = \"{}\"", kind_name(f.kind));
    let t = target(o, p, f, &what, "a wall with a force sensor")?;
    let field = format!("{p}.target");
    let wall = WallId::from_name(t)
        .filter(|w| w.index() < WallId::FIXED_COUNT)
        .ok_or_else(|| o.refused(&field, format!("unknown wall `{t}`")))?;
    if !rec.force_sensors || !rec.force_sensor_walls.contains(&wall) {
        return Err(o.refused(
            &field,
            format!("wall `{t}` has no force sensor in this protocol (recording.force_sensor_walls)"),
        ));
    }
    Ok(wall)
}

fn camera(o: &Origin, p: &str, f: &RawFault, rec: &RecordingOptions) -> R<CameraName> {
    let what = format!("kind = \"{}\"", kind_name(f.kind));
    let t = target(o, p, f, &what, "camera a or b")?;
    let field = format!("{p}.target");
    let camera = match t {
        "a" => CameraName::A,
        "b" => CameraName::B,
        other => return Err(o.refused(&field, format!("unknown camera `{other}`: the cameras are a and b"))),
    };
    if !rec.cameras {
        return Err(o.refused(&field, "the cameras are off (recording.cameras = false): nothing to fail"));
    }
    Ok(camera)
}

fn set_fields(f: &RawFault) -> Vec<(&'static str, bool)> {
    vec![
        ("target", f.target.is_some()),
        ("at_s", f.at_s.is_some()),
        ("condition", f.condition.is_some()),
        ("threshold_g", f.threshold_g.is_some()),
        ("hold_s", f.hold_s.is_some()),
        ("after_s", f.after_s.is_some()),
        ("duration_s", f.duration_s.is_some()),
        ("bias_mps2", f.bias_mps2.is_some()),
        ("drift_mps2_per_s", f.drift_mps2_per_s.is_some()),
        ("limit_mps2", f.limit_mps2.is_some()),
        ("noise_rms_mps2", f.noise_rms_mps2.is_some()),
        ("accel_mps2", f.accel_mps2.is_some()),
        ("jitter_rms_mps2", f.jitter_rms_mps2.is_some()),
        ("jitter_band_hz", f.jitter_band_hz.is_some()),
        ("queue", f.queue.is_some()),
        ("delay_s", f.delay_s.is_some()),
        ("offset_s", f.offset_s.is_some()),
    ]
}

fn kind_name(k: FaultKindName) -> &'static str {
    match k {
        FaultKindName::AccelerometerBias => "accelerometer_bias",
        FaultKindName::AccelerometerDrift => "accelerometer_drift",
        FaultKindName::AccelerometerStuck => "accelerometer_stuck",
        FaultKindName::AccelerometerDropout => "accelerometer_dropout",
        FaultKindName::AccelerometerSaturation => "accelerometer_saturation",
        FaultKindName::AccelerometerNoise => "accelerometer_noise",
        FaultKindName::ForceDropout => "force_dropout",
        FaultKindName::ForceStuck => "force_stuck",
        FaultKindName::CameraFrameDrop => "camera_frame_drop",
        FaultKindName::CameraFreeze => "camera_freeze",
        FaultKindName::CameraBlack => "camera_black",
        FaultKindName::GSpike => "g_spike",
        FaultKindName::JitterBurst => "jitter_burst",
        FaultKindName::LossOfSignal => "loss_of_signal",
        FaultKindName::BusDelay => "bus_delay",
        FaultKindName::ClockJump => "clock_jump",
    }
}
