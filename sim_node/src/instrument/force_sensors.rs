//! The wall impact-force sensors (PHYSICS.md §3: they resolve individual impacts): the normal
//! force the grains put on a wall, box-filtered over each sample period, in full-rate
//! batches, as a mean `WrenchStamped`, and the wall's impact events.

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::output::{emit, Output, OutputSink, SampleSource};
use super::schedule::{due, Schedule};
use super::{InstrumentError, Tick};
use granular::{ImpactEvent, WallId};

/// Wall impact-force sensors (PHYSICS.md §3: they resolve individual impacts). The signal
/// is the normal force the grains put on the wall, box-filtered over each sample period
/// (the engine's impulse ∫F dt over the window divided by its length).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceSensorConfig {
    /// Walls with a sensor (ICD names), default both pistons and x_minus.
    pub walls: Vec<String>,
    /// Full sample rate (Hz), default 100 kHz.
    pub sample_rate_hz: f64,
    /// Rate of the mean-force geometry_msgs/WrenchStamped topic (Hz), default 1 kHz.
    pub mean_rate_hz: f64,
    /// Batches per second of full-rate samples and of impact events, default 100.
    pub batch_rate_hz: f64,
    /// Noise RMS (N), default 1e-4 (assumption).
    pub noise_rms_n: f64,
}

impl Default for ForceSensorConfig {
    fn default() -> Self {
        ForceSensorConfig {
            walls: vec!["bottom".into(), "top".into(), "x_minus".into()],
            sample_rate_hz: 100_000.0,
            mean_rate_hz: 1_000.0,
            batch_rate_hz: 100.0,
            noise_rms_n: 1e-4,
        }
    }
}

/// One wall's sensor between two samples.
struct ForceChannel {
    wall: WallId,
    normal: Vector3<f64>,
    impulse: Vector3<f64>,
    window_steps: u64,
    mean_impulse: Vector3<f64>,
    mean_steps: u64,
    batch: Vec<f64>,
    batch_first_t: f64,
    impacts: Vec<ImpactEvent>,
}

/// The force sensors of the configured walls and their three schedules (samples, mean
/// force, batches).
pub(crate) struct ForceSensors {
    noise_rms_n: f64,
    channels: Vec<ForceChannel>,
    sample: Option<Schedule>,
    mean: Option<Schedule>,
    batch: Option<Schedule>,
}

/// The unit normal of a wall into the cell.
fn inward_normal(w: WallId) -> Vector3<f64> {
    match w {
        WallId::BOTTOM => Vector3::z(),
        WallId::TOP => -Vector3::z(),
        WallId::X_MINUS => Vector3::x(),
        WallId::X_PLUS => -Vector3::x(),
        WallId::Y_MINUS => Vector3::y(),
        WallId::Y_PLUS => -Vector3::y(),
        _ => Vector3::x(),
    }
}

impl ForceSensors {
    /// Sensors on `walls` at the rates of `cfg`, with engine steps of `dt_s`.
    pub(crate) fn new(cfg: &ForceSensorConfig, walls: &[WallId], dt_s: f64) -> Self {
        let channels = walls
            .iter()
            .map(|&w| ForceChannel {
                wall: w,
                normal: inward_normal(w),
                impulse: Vector3::zeros(),
                window_steps: 0,
                mean_impulse: Vector3::zeros(),
                mean_steps: 0,
                batch: Vec::new(),
                batch_first_t: 0.0,
                impacts: Vec::new(),
            })
            .collect();
        ForceSensors {
            noise_rms_n: cfg.noise_rms_n,
            channels,
            sample: Schedule::new(cfg.sample_rate_hz, dt_s),
            mean: Schedule::new(cfg.mean_rate_hz, dt_s),
            batch: Schedule::new(cfg.batch_rate_hz, dt_s),
        }
    }

    /// Next due steps of the streams (service points).
    pub(crate) fn next_due(&self) -> impl Iterator<Item = u64> + '_ {
        [self.sample, self.mean, self.batch].into_iter().flatten().map(|s| s.next)
    }

    /// Adds the wall impulses (N·s, indexed by wall) of the last `since` steps, and the
    /// impacts completed meanwhile on the walls that have a sensor.
    pub(crate) fn gather(&mut self, impulses_n_s: &[Vector3<f64>], since: u64, impacts: Vec<ImpactEvent>) {
        for ch in &mut self.channels {
            let imp = impulses_n_s.get(ch.wall.index()).copied().unwrap_or_else(Vector3::zeros);
            ch.impulse += imp;
            ch.mean_impulse += imp;
            ch.window_steps += since;
            ch.mean_steps += since;
        }
        for ev in impacts {
            if let Some(ch) = self.channels.iter_mut().find(|c| c.wall == ev.wall) {
                ch.impacts.push(ev);
            }
        }
    }

    /// Samples the sensors if due, then emits the mean forces and the batches that are due.
    pub(crate) fn service(
        &mut self,
        tick: &Tick,
        rng: &mut ChaCha8Rng,
        sink: &mut dyn OutputSink,
    ) -> Result<(), InstrumentError> {
        let (t, dt) = (tick.t_s, tick.dt_s);
        if due(&mut self.sample, tick.step) {
            let noise = Normal::new(0.0, self.noise_rms_n.max(0.0)).ok();
            for ch in &mut self.channels {
                let window = ch.window_steps.max(1) as f64 * dt;
                if ch.batch.is_empty() {
                    ch.batch_first_t = t;
                }
                let f_n = -ch.impulse.dot(&ch.normal) / window;
                let n = noise.map_or(0.0, |d| d.sample(rng));
                ch.batch.push(f_n + n);
                ch.impulse = Vector3::zeros();
                ch.window_steps = 0;
            }
        }
        if due(&mut self.mean, tick.step) {
            for ch in &mut self.channels {
                let window = ch.mean_steps.max(1) as f64 * dt;
                let out = Output::WallForce { wall: ch.wall, t_s: t, force_n: ch.mean_impulse / window };
                ch.mean_impulse = Vector3::zeros();
                ch.mean_steps = 0;
                emit(sink, out)?;
            }
        }
        let rate_hz = self.sample.map_or(0.0, |s| 1.0 / (s.period as f64 * dt));
        if due(&mut self.batch, tick.step) {
            for ch in &mut self.channels {
                let samples = std::mem::take(&mut ch.batch);
                if !samples.is_empty() {
                    let source = SampleSource::Force(ch.wall);
                    emit(
                        sink,
                        Output::Samples { source, t_s: t, first_t_s: ch.batch_first_t, rate_hz, samples },
                    )?;
                }
                let impacts = std::mem::take(&mut ch.impacts);
                emit(sink, Output::Impacts { wall: ch.wall, t_s: t, impacts })?;
            }
        }
        Ok(())
    }
}
