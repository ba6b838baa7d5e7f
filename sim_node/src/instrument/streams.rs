//! The instrument's housekeeping streams, each with its schedule: the simulated clock, the
//! gravity it applies, the drive state, the grains (for 3-D views), the two cameras and the
//! engine's health. The ones that emit a single output when due are a [`Periodic`] and a
//! function that builds the output.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::camera::{self, CameraConfig, CameraView, Renderer, Scene};
use super::output::{emit, Output, OutputSink, PistonDriveState};
use super::schedule::{due, Schedule};
use super::science;
use super::{InstrumentError, Tick};
use granular::{AccelerationField, Engine, PistonDrive, WallFrame};

/// Rates of the remaining streams (docs/ICD.md defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamRates {
    /// /clock (Hz), default 1 kHz.
    pub clock_hz: f64,
    /// Piston state (Hz), default 1 kHz.
    pub piston_state_hz: f64,
    /// Gravity (Hz), default 1 kHz.
    pub gravity_hz: f64,
    /// Drive state (Hz), default 100.
    pub drive_state_hz: f64,
    /// Science telemetry (Hz), default 10.
    pub science_hz: f64,
    /// Diagnostics (Hz), default 1.
    pub diagnostics_hz: f64,
    /// Grain positions, radii and vertical speeds (`cell/grains`) (Hz), default 100; 0 is off.
    pub grains_hz: f64,
}

impl Default for StreamRates {
    fn default() -> Self {
        StreamRates {
            clock_hz: 1000.0,
            piston_state_hz: 1000.0,
            gravity_hz: 1000.0,
            drive_state_hz: 100.0,
            science_hz: 10.0,
            diagnostics_hz: 1.0,
            grains_hz: 100.0,
        }
    }
}

/// A stream that emits one output whenever its schedule is due: the clock, the drive state,
/// the science telemetry, the grains and the engine's health.
pub(crate) struct Periodic(pub(crate) Option<Schedule>);

impl Periodic {
    /// The next due step (a service point), if the stream is on.
    pub(crate) fn next_due(&self) -> Option<u64> {
        self.0.map(|s| s.next)
    }

    /// Emits `make()` if the stream is due at `tick` (the output is built only then).
    pub(crate) fn emit_if_due(
        &mut self,
        tick: &Tick,
        sink: &mut dyn OutputSink,
        make: impl FnOnce() -> Output,
    ) -> Result<(), InstrumentError> {
        if due(&mut self.0, tick.step) {
            emit(sink, make())?;
        }
        Ok(())
    }
}

/// `gravity`: the residual acceleration the cell sees (the same field the engine applies).
pub(crate) struct GravityStream {
    pub(crate) schedule: Option<Schedule>,
    pub(crate) field: Option<Box<dyn AccelerationField>>,
}

impl GravityStream {
    /// Emits the acceleration now if due (zero without a field).
    pub(crate) fn service(&mut self, tick: &Tick, sink: &mut dyn OutputSink) -> Result<(), InstrumentError> {
        if due(&mut self.schedule, tick.step) {
            let g = self.field.as_ref().map_or_else(Vector3::zeros, |f| f.acceleration_mps2(tick.t_s));
            emit(sink, Output::Gravity { t_s: tick.t_s, accel_mps2: g })?;
        }
        Ok(())
    }
}

/// `drive/state` at `t_s`: both drives now and their targets; `last_command_id` is the last
/// accepted command's id.
pub(crate) fn drive_state(t_s: f64, engine: &dyn Engine, last_command_id: u32) -> Output {
    let w = engine.walls();
    let st = |d: &PistonDrive| {
        let now = d.setting_at(t_s);
        PistonDriveState {
            amplitude_m: now.amplitude_m,
            target_amplitude_m: d.target().amplitude_m,
            phase_rad: now.phase_rad,
            ramp_progress: d.ramp_progress(t_s),
        }
    };
    Output::DriveState {
        t_s,
        frequency_hz: w.bottom.setting_at(t_s).frequency_hz,
        target_frequency_hz: w.bottom.target().frequency_hz,
        bottom: st(&w.bottom),
        top: st(&w.top),
        last_command_id,
    }
}

/// `cell/grains` at `t_s`: every grain's position, radius and vertical speed.
pub(crate) fn grains(t_s: f64, engine: &dyn Engine) -> Output {
    let g = engine.grains();
    let points = g
        .pos
        .iter()
        .zip(&g.radius)
        .zip(&g.vel)
        .map(|((p, r), v)| [p.x as f32, p.y as f32, p.z as f32, *r as f32, v.z as f32])
        .collect();
    Output::Grains { t_s, points }
}

/// The two synthetic high-speed cameras (a looks along x, b along y).
pub(crate) struct CameraStream {
    pub(crate) schedule: Option<Schedule>,
    /// The configuration and the renderer (kept for its buffers); `None` without cameras.
    pub(crate) cameras: Option<(CameraConfig, Renderer)>,
}

impl CameraStream {
    /// Renders and emits both cameras' frames if due.
    pub(crate) fn service(
        &mut self,
        tick: &Tick,
        engine: &dyn Engine,
        frame: &WallFrame,
        sink: &mut dyn OutputSink,
    ) -> Result<(), InstrumentError> {
        if !due(&mut self.schedule, tick.step) {
            return Ok(());
        }
        let Some((cam, renderer)) = self.cameras.as_mut() else { return Ok(()) };
        let (z_min, z_max) = engine.config().cell.z_extent_m();
        let scene = Scene::from_engine(engine.grains(), engine.walls(), frame, z_min, z_max);
        for view in [CameraView::A, CameraView::B] {
            let image = renderer.render(view, &scene).map_err(|e| InstrumentError::Config(e.to_string()))?;
            let intrinsics =
                camera::intrinsics(cam, view, &scene).map_err(|e| InstrumentError::Config(e.to_string()))?;
            emit(
                sink,
                Output::CameraFrame { view, t_s: tick.t_s, frame: image, intrinsics: Box::new(intrinsics) },
            )?;
        }
        Ok(())
    }
}

/// `/diagnostics` at `tick`: the engine's health.
pub(crate) fn diagnostics(tick: &Tick, engine: &dyn Engine) -> Output {
    Output::Diagnostics {
        t_s: tick.t_s,
        steps: tick.step,
        max_speed_mps: science::max_speed_mps(&engine.grains().vel),
        impacts_dropped: engine.impacts_dropped(),
    }
}
