//! What a run will take, estimated from its plan before anything is allocated: memory, the
//! recording's size on disk and the wall time. `sim_node check` and `sim_node run` compare it
//! with the machine ([`Machine`]) and refuse a run that cannot fit, so that a protocol with
//! 10⁹ grains or a 10³⁰⁰ s wait is refused with a reason instead of aborting on an allocation
//! or filling the disk.
//!
//! The estimates are deliberately simple and stated:
//! - memory: the engine's ([`granular::memory_estimate_bytes`]), plus the cameras' frames and
//!   a fixed allowance for the instrument, the recorder and the bus ([`BASE_MEMORY_BYTES`]);
//! - disk: every recorded stream at its rate, uncompressed (the twin's files come out at 0.5
//!   to 0.8 of it: 207 MB for the ISS clustering protocol, estimated at 370 MB);
//! - wall time: the soft-sphere engine at [`DEM_PARTICLE_STEPS_PER_S`], the event-driven one at
//!   real time for 4000 grains in a gas (it is slower in clusters), and the cameras at
//!   [`CAMERA_S_PER_MEGAPIXEL`]. It is a floor rather than a promise.

use granular::{memory_estimate_bytes, ContactTable, EngineKind};

use super::plan::RunPlan;
use crate::protocol::RecordingOptions;

/// What the instrument, the recorder (a 1 MiB chunk, the zstd context), the bus queues and
/// the checks hold besides the engine and the camera frames.
pub const BASE_MEMORY_BYTES: u64 = 256 << 20;

/// Particle-steps per second the wall-time estimate assumes for the soft-sphere engine: what
/// one core of this round's machine does at N = 4000 (1.1·10⁸ measured, `bench`).
pub const DEM_PARTICLE_STEPS_PER_S: f64 = 1.0e8;

/// Grains for which the event-driven engine keeps real time in a gas (one core, `bench
/// --engine event`); the estimate scales its wall time with N.
pub const EVENT_REALTIME_GRAINS: f64 = 4000.0;

/// Wall seconds per megapixel rendered by a camera (0.89 ms for a 256 × 512 frame of 4000
/// grains, docs/decisions/0010-camera-fast-path.md).
pub const CAMERA_S_PER_MEGAPIXEL: f64 = 7.0e-3;

/// Longest estimated wall time a run may take without `--long-run` (24 h).
pub const LONG_RUN_WALL_S: f64 = 24.0 * 3600.0;

/// Bytes of a low-rate message (drive state, science, clock, diagnostics, an Imu) with its
/// MCAP record and index entry.
const SMALL_MESSAGE_BYTES: f64 = 400.0;

/// A run's estimated needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Peak memory (bytes).
    pub memory_bytes: u64,
    /// The recording's size (bytes), uncompressed: an upper estimate.
    pub disk_bytes: f64,
    /// Wall time (s), a floor.
    pub wall_s: f64,
}

/// What the machine offers the run; `None` where it could not be read (the check is then
/// skipped, and says so).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Machine {
    /// Memory available to a new process (bytes, Linux `MemAvailable`).
    pub memory_available_bytes: Option<u64>,
    /// Free space where the recording is written (bytes).
    pub disk_free_bytes: Option<u64>,
}

impl Machine {
    /// This machine, for a recording written under `out` (or its nearest existing parent):
    /// `MemAvailable` from /proc/meminfo and the free space from statvfs(3).
    pub fn probe(out: &std::path::Path) -> Self {
        Machine { memory_available_bytes: memory_available_bytes(), disk_free_bytes: disk_free_bytes(out) }
    }
}

fn memory_available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

fn disk_free_bytes(out: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let absolute = std::path::absolute(out).ok()?;
    let dir = absolute.ancestors().find(|p| p.is_dir())?;
    let c_path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs(3) writes into the zeroed struct we own, from a NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c_path.as_ptr(), &mut st) } != 0 {
        return None;
    }
    #[allow(clippy::useless_conversion)] // the field types differ between targets
    u64::try_from(st.f_bavail).ok()?.checked_mul(u64::try_from(st.f_frsize).ok()?)
}

impl Estimate {
    /// The estimate of `plan`'s run.
    pub fn of(plan: &RunPlan) -> Self {
        let rec = plan.protocol.recording();
        let n = plan.config.grain_count() as f64;
        let duration_s = plan.duration_s;
        let camera_px = if rec.cameras {
            2.0 * f64::from(rec.camera_width_px) * f64::from(rec.camera_height_px)
        } else {
            0.0
        };
        let memory_bytes = memory_estimate_bytes(plan.engine, &plan.config)
            .saturating_add(BASE_MEMORY_BYTES)
            .saturating_add((8.0 * camera_px) as u64);
        let disk_bytes = recorded_bytes_per_s(rec, n) * duration_s;
        let engine_s = match plan.engine {
            EngineKind::Dem => {
                let dt_s = ContactTable::from_config(&plan.config).min_contact_time_s()
                    / plan.config.integration.steps_per_contact;
                n * duration_s / dt_s / DEM_PARTICLE_STEPS_PER_S
            }
            EngineKind::Event => duration_s * n / EVENT_REALTIME_GRAINS,
        };
        let camera_fps = if rec.cameras { rec.camera_fps } else { 0.0 };
        let camera_s = duration_s * camera_fps * camera_px * 1e-6 * CAMERA_S_PER_MEGAPIXEL;
        Estimate { memory_bytes, disk_bytes, wall_s: engine_s + camera_s }
    }

    /// Why the run cannot fit `machine`, if it cannot: memory or disk beyond what there is, or
    /// (without `long_run`) more than [`LONG_RUN_WALL_S`] of wall time.
    pub fn refusal(&self, machine: &Machine, long_run: bool) -> Option<String> {
        if let Some(avail) = machine.memory_available_bytes {
            if self.memory_bytes > avail {
                return Some(format!(
                    "the run needs about {} of memory and {} is available: fewer or larger grains, or a \
                     smaller cell",
                    bytes(self.memory_bytes as f64),
                    bytes(avail as f64)
                ));
            }
        }
        if let Some(free) = machine.disk_free_bytes {
            if self.disk_bytes > free as f64 {
                return Some(format!(
                    "the recording would take up to {} and {} is free where it is written: a shorter \
                     run, lower rates in [recording], or another --out",
                    bytes(self.disk_bytes),
                    bytes(free as f64)
                ));
            }
        }
        // A NaN estimate is no pass.
        if !long_run && self.wall_s.partial_cmp(&LONG_RUN_WALL_S) != Some(std::cmp::Ordering::Less) {
            return Some(format!(
                "the run would take at least {} of wall time (more than {}): give --long-run if that \
                 is meant",
                duration(self.wall_s),
                duration(LONG_RUN_WALL_S)
            ));
        }
        None
    }

    /// One line for the console: "≈ 1.2 GiB memory, ≤ 370 MB recording, ≥ 14 s wall".
    pub fn summary(&self) -> String {
        format!(
            "about {} of memory, up to {} of recording, at least {} of wall time",
            bytes(self.memory_bytes as f64),
            bytes(self.disk_bytes),
            duration(self.wall_s)
        )
    }
}

/// Bytes per simulated second of every stream `rec` records, uncompressed.
fn recorded_bytes_per_s(rec: &RecordingOptions, grains: f64) -> f64 {
    let on = |enabled: bool, rate_hz: f64| if enabled { rate_hz } else { 0.0 };
    let camera_px = 2.0 * f64::from(rec.camera_width_px) * f64::from(rec.camera_height_px);
    let walls = rec.force_sensor_walls.len() as f64;
    // Sensor batches: 8 B a sample (accelerometers on two pistons, force sensors on each wall).
    let samples = 8.0
        * (2.0 * on(rec.accelerometers, rec.accelerometer_rate_hz)
            + walls * on(rec.force_sensors, rec.force_sensor_rate_hz));
    let cameras = on(rec.cameras, rec.camera_fps) * (camera_px + 2.0 * SMALL_MESSAGE_BYTES);
    // cell/grains: x, y, z, R, v_z as f32.
    let grains = on(rec.grains, rec.grains_rate_hz) * (20.0 * grains + SMALL_MESSAGE_BYTES);
    // Drive, pistons, science, clock and diagnostics: small messages at their rates (the
    // per-step streams are batched at 1 kHz at most).
    let small = SMALL_MESSAGE_BYTES
        * (on(rec.drive_state, rec.drive_state_rate_hz)
            + 4.0 * on(rec.drive_state, rec.drive_state_rate_hz)
            + on(rec.science, rec.science_rate_hz)
            + 2.0 * 1000.0);
    samples + cameras + grains + small
}

/// "1.2 GiB", "370 MB", "2.0 kB": bytes for a person.
fn bytes(b: f64) -> String {
    if !b.is_finite() {
        return "an unbounded amount".into();
    }
    match b {
        b if b >= 1e15 => format!("{:.1e} B", b),
        b if b >= (1u64 << 30) as f64 => format!("{:.1} GiB", b / (1u64 << 30) as f64),
        b if b >= 1e6 => format!("{:.0} MB", b / 1e6),
        b => format!("{:.1} kB", b / 1e3),
    }
}

/// "14 s", "3.2 min", "5.1 h", "12 days", "3.2e290 years".
fn duration(s: f64) -> String {
    const YEAR_S: f64 = 365.25 * 86400.0;
    match s {
        s if !s.is_finite() => "forever".into(),
        s if s >= 1e4 * YEAR_S => format!("{:.1e} years", s / YEAR_S),
        s if s >= 2.0 * 86400.0 => format!("{:.0} days", s / 86400.0),
        s if s >= 3600.0 => format!("{:.1} h", s / 3600.0),
        s if s >= 60.0 => format!("{:.1} min", s / 60.0),
        s => format!("{s:.0} s"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn people_read_the_sizes_and_durations() {
        assert_eq!(bytes(2.5 * (1u64 << 30) as f64), "2.5 GiB");
        assert_eq!(bytes(370e6), "370 MB");
        assert_eq!(bytes(f64::INFINITY), "an unbounded amount");
        assert_eq!(duration(14.2), "14 s");
        assert_eq!(duration(5.0 * 3600.0), "5.0 h");
        assert_eq!(duration(1e300), "3.2e292 years");
    }

    #[test]
    fn refusals_name_what_does_not_fit() {
        let e = Estimate { memory_bytes: 80 << 30, disk_bytes: 1e9, wall_s: 10.0 };
        let m = Machine { memory_available_bytes: Some(20 << 30), disk_free_bytes: Some(50 << 30) };
        assert!(e.refusal(&m, false).is_some_and(|r| r.contains("memory")));
        let e = Estimate { memory_bytes: 1 << 30, disk_bytes: 1e300, wall_s: 10.0 };
        assert!(e.refusal(&m, true).is_some_and(|r| r.contains("recording")));
        let e = Estimate { memory_bytes: 1 << 30, disk_bytes: 1e9, wall_s: 2.0 * LONG_RUN_WALL_S };
        assert!(e.refusal(&m, false).is_some_and(|r| r.contains("--long-run")));
        assert_eq!(e.refusal(&m, true), None);
        assert_eq!(e.refusal(&Machine::default(), true), None, "unknown resources are not refused");
        let nan = Estimate { wall_s: f64::NAN, ..e };
        assert!(nan.refusal(&m, false).is_some(), "a NaN estimate is not a pass");
    }
}
