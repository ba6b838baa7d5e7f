//! What a run will take, estimated from its plan before anything is allocated: memory, the
//! recording's size on disk and the wall time. `sim_node check` and `sim_node run` compare it
//! with the machine ([`Machine`]) and refuse a run that cannot fit, so that a protocol with
//! 10⁹ grains or a 10³⁰⁰ s wait is refused with a reason instead of aborting on an allocation
//! or filling the disk.
//!
//! The estimates are deliberately simple and stated:
//! - memory: the engine's ([`granular::memory_estimate_bytes`]), plus the cameras' frames and
//!   a fixed allowance for the instrument, the recorder and the bus ([`BASE_MEMORY_BYTES`]);
//! - disk: every recorded stream at its rate, uncompressed, an upper estimate (the ISS
//!   clustering protocol's file is 207 MB, estimated at 408 MB);
//! - wall time: the soft-sphere engine at [`DEM_PARTICLE_STEPS_PER_S`], the event-driven one at
//!   real time for 4000 grains in a gas (it is slower in clusters), and the cameras at
//!   [`CAMERA_S_PER_MEGAPIXEL`]. It is a floor rather than a promise.

use granular::{memory_estimate_bytes, ContactTable, EngineKind};

use super::plan::RunPlan;
use crate::instrument::InstrumentConfig;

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
        let n = plan.config.grain_count() as f64;
        let duration_s = plan.duration_s;
        // Both cameras' pixels per frame, and frames per second of each.
        let (camera_px, camera_fps) =
            plan.instrument.cameras.as_ref().map_or((0.0, 0.0), |c| {
                (2.0 * f64::from(c.width_px) * f64::from(c.height_px), c.frame_rate_hz)
            });
        let memory_bytes = memory_estimate_bytes(plan.engine, &plan.config)
            .saturating_add(BASE_MEMORY_BYTES)
            .saturating_add((8.0 * camera_px) as u64);
        let disk_bytes = recorded_bytes_per_s(&plan.instrument, n) * duration_s;
        let engine_s = match plan.engine {
            EngineKind::Dem => {
                let dt_s = ContactTable::from_config(&plan.config).min_contact_time_s()
                    / plan.config.integration.steps_per_contact;
                n * duration_s / dt_s / DEM_PARTICLE_STEPS_PER_S
            }
            EngineKind::Event => duration_s * n / EVENT_REALTIME_GRAINS,
        };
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

    /// One line for the console: "about 275 MB of memory, up to 408 MB of recording, at least 14 s of wall time".
    pub fn summary(&self) -> String {
        format!(
            "about {} of memory, up to {} of recording, at least {} of wall time",
            bytes(self.memory_bytes as f64),
            bytes(self.disk_bytes),
            duration(self.wall_s)
        )
    }
}

/// Bytes per simulated second of every stream the instrument records, uncompressed (a stream
/// that is off has rate 0).
fn recorded_bytes_per_s(icfg: &InstrumentConfig, grains: f64) -> f64 {
    let (acc, force, r) = (&icfg.accelerometer, &icfg.force, &icfg.rates);
    let walls = force.walls.len() as f64;
    let on = |sampled_hz: f64, message_hz: f64| if sampled_hz > 0.0 { message_hz } else { 0.0 };
    // Sensor batches: 8 B a sample (accelerometers on two pistons, force sensors on each wall),
    // plus their Imu / wrench messages and batch headers.
    let samples = 8.0 * (2.0 * acc.sample_rate_hz + walls * force.sample_rate_hz);
    let sensor_messages = 2.0 * on(acc.sample_rate_hz, acc.imu_rate_hz + acc.batch_rate_hz)
        + walls * on(force.sample_rate_hz, force.mean_rate_hz + force.batch_rate_hz);
    let cameras = icfg.cameras.as_ref().map_or(0.0, |c| {
        2.0 * c.frame_rate_hz * (f64::from(c.width_px) * f64::from(c.height_px) + 2.0 * SMALL_MESSAGE_BYTES)
    });
    // cell/grains: x, y, z, R, v_z as f32.
    let grains = r.grains_hz * (20.0 * grains + SMALL_MESSAGE_BYTES);
    // Clock, two pistons' states, gravity, drive state, science and diagnostics.
    let small = r.clock_hz
        + 2.0 * r.piston_state_hz
        + r.gravity_hz
        + r.drive_state_hz
        + r.science_hz
        + r.diagnostics_hz;
    samples + SMALL_MESSAGE_BYTES * (sensor_messages + small) + cameras + grains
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
