//! The piston-shaft accelerometers (PHYSICS.md §3, A25): each samples the commanded
//! acceleration plus the grains' force over the moving mass, through a first-order low-pass,
//! with white noise; full-rate batches and a decimated `sensor_msgs/Imu` stream.

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::output::{emit, Output, OutputSink, Piston, SampleSource};
use super::schedule::{due, Schedule};
use super::{InstrumentError, Tick};
use granular::Engine;

/// Piston-shaft accelerometer model (PHYSICS.md §3, A25). The thesis gives no numbers: the
/// sample rate is the twin's default (docs/ICD.md); the shaft/mount is modelled as a servo
/// that enforces the commanded motion through a compliance, so the sensor reads the
/// commanded acceleration plus the grains' force over the piston's moving mass; noise is
/// white and Gaussian; bandwidth a first-order low-pass.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelerometerConfig {
    /// Full sample rate (Hz), default 10 kHz.
    pub sample_rate_hz: f64,
    /// Rate of the decimated sensor_msgs/Imu topic (Hz), default 1 kHz.
    pub imu_rate_hz: f64,
    /// Batches of full-rate samples per second, default 100.
    pub batch_rate_hz: f64,
    /// −3 dB bandwidth of the sensor (Hz), default 4 kHz.
    pub bandwidth_hz: f64,
    /// Noise RMS (m/s²), default 0.02 (a MEMS-class sensor over its band; assumption).
    pub noise_rms_mps2: f64,
    /// Moving mass of piston + shaft that the grains' force accelerates (kg), default 0.05.
    pub moving_mass_kg: f64,
}

impl Default for AccelerometerConfig {
    fn default() -> Self {
        AccelerometerConfig {
            sample_rate_hz: 10_000.0,
            imu_rate_hz: 1_000.0,
            batch_rate_hz: 100.0,
            bandwidth_hz: 4_000.0,
            noise_rms_mps2: 0.02,
            moving_mass_kg: 0.05,
        }
    }
}

/// Mean and standard deviation of the power a piston injects into the grains, from its
/// accelerometer as the instrument uses it (PHYSICS.md §3: "accelerometers … give the mean
/// injected power and its fluctuations"): the grains' force on the piston is
/// F = m_moving (a_meas − a_cmd), and the piston injects P = −F v. Inputs are sample-aligned
/// series; `None` if they are empty or of different lengths.
pub fn injected_power_w(
    a_meas_mps2: &[f64],
    a_cmd_mps2: &[f64],
    v_mps: &[f64],
    moving_mass_kg: f64,
) -> Option<(f64, f64)> {
    let n = a_meas_mps2.len();
    if n == 0 || a_cmd_mps2.len() != n || v_mps.len() != n {
        return None;
    }
    let p: Vec<f64> = (0..n).map(|i| -moving_mass_kg * (a_meas_mps2[i] - a_cmd_mps2[i]) * v_mps[i]).collect();
    let mean = p.iter().sum::<f64>() / n as f64;
    let var = p.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    Some((mean, var.sqrt()))
}

/// One piston's accelerometer between two samples.
struct AccelChannel {
    piston: Piston,
    sample: Schedule,
    impulse_z_n_s: f64,
    window_steps: u64,
    filtered: f64,
    batch: Vec<f64>,
    batch_first_t: f64,
    imu_sum: f64,
    imu_n: u32,
}

/// Both accelerometers and their three schedules (samples, Imu, batches).
pub(crate) struct Accelerometers {
    cfg: AccelerometerConfig,
    channels: Vec<AccelChannel>,
    imu: Option<Schedule>,
    batch: Option<Schedule>,
}

impl Accelerometers {
    /// Both pistons' accelerometers at the rates of `cfg`, with engine steps of `dt_s`.
    pub(crate) fn new(cfg: AccelerometerConfig, dt_s: f64) -> Self {
        let channels = [Piston::Bottom, Piston::Top]
            .into_iter()
            .map(|piston| AccelChannel {
                piston,
                sample: Schedule::new(cfg.sample_rate_hz, dt_s).unwrap_or_else(Schedule::never),
                impulse_z_n_s: 0.0,
                window_steps: 0,
                filtered: 0.0,
                batch: Vec::new(),
                batch_first_t: 0.0,
                imu_sum: 0.0,
                imu_n: 0,
            })
            .collect();
        Accelerometers {
            cfg,
            channels,
            imu: Schedule::new(cfg.imu_rate_hz, dt_s),
            batch: Schedule::new(cfg.batch_rate_hz, dt_s),
        }
    }

    /// Next due steps of the streams (service points).
    pub(crate) fn next_due(&self) -> impl Iterator<Item = u64> + '_ {
        [self.channels.first().map(|c| c.sample), self.imu, self.batch].into_iter().flatten().map(|s| s.next)
    }

    /// Adds the wall impulses (N·s, indexed by wall) of the last `since` steps.
    pub(crate) fn gather(&mut self, impulses_n_s: &[Vector3<f64>], since: u64) {
        for ch in &mut self.channels {
            ch.impulse_z_n_s += impulses_n_s.get(ch.piston.wall().index()).map_or(0.0, |v| v.z);
            ch.window_steps += since;
        }
    }

    /// Samples the sensors that are due, then emits the Imu readings and the batches that are due.
    pub(crate) fn service(
        &mut self,
        tick: &Tick,
        engine: &dyn Engine,
        rng: &mut ChaCha8Rng,
        sink: &mut dyn OutputSink,
    ) -> Result<(), InstrumentError> {
        let rate_hz = self.channels.first().map_or(0.0, |c| 1.0 / (c.sample.period as f64 * tick.dt_s));
        self.sample(tick, rate_hz, engine, rng);
        if due(&mut self.imu, tick.step) {
            for ch in &mut self.channels {
                if ch.imu_n > 0 {
                    let a = ch.imu_sum / ch.imu_n as f64;
                    ch.imu_sum = 0.0;
                    ch.imu_n = 0;
                    emit(sink, Output::Accel { piston: ch.piston, t_s: tick.t_s, a_mps2: a })?;
                }
            }
        }
        if due(&mut self.batch, tick.step) {
            for ch in &mut self.channels {
                let samples = std::mem::take(&mut ch.batch);
                if !samples.is_empty() {
                    emit(
                        sink,
                        Output::Samples {
                            source: SampleSource::Accelerometer(ch.piston),
                            t_s: tick.t_s,
                            first_t_s: ch.batch_first_t,
                            rate_hz,
                            samples,
                        },
                    )?;
                }
            }
        }
        Ok(())
    }

    /// One sample of each accelerometer that is due: commanded acceleration plus the grains'
    /// force over the moving mass, low-passed, plus noise.
    fn sample(&mut self, tick: &Tick, rate_hz: f64, engine: &dyn Engine, rng: &mut ChaCha8Rng) {
        let acfg = self.cfg;
        let alpha = if rate_hz > 0.0 {
            let rc = 1.0 / (2.0 * std::f64::consts::PI * acfg.bandwidth_hz.max(1e-9));
            let ts = 1.0 / rate_hz;
            ts / (ts + rc)
        } else {
            1.0
        };
        let noise = Normal::new(0.0, acfg.noise_rms_mps2.max(0.0)).ok();
        for ch in &mut self.channels {
            if !ch.sample.due(tick.step) {
                continue;
            }
            let drive = match ch.piston {
                Piston::Bottom => &engine.walls().bottom,
                Piston::Top => &engine.walls().top,
            };
            let a_cmd = drive.kinematics(tick.t_s).a_mps2;
            let n = noise.map_or(0.0, |d| d.sample(rng));
            let window = ch.window_steps.max(1) as f64 * tick.dt_s;
            let f_grains = ch.impulse_z_n_s / window;
            let raw = a_cmd + f_grains / acfg.moving_mass_kg.max(1e-12);
            ch.filtered += alpha * (raw - ch.filtered);
            let value = ch.filtered + n;
            if ch.batch.is_empty() {
                ch.batch_first_t = tick.t_s;
            }
            ch.batch.push(value);
            ch.imu_sum += value;
            ch.imu_n += 1;
            ch.impulse_z_n_s = 0.0;
            ch.window_steps = 0;
        }
    }
}

#[cfg(test)]
mod power_tests {
    use super::injected_power_w;

    #[test]
    fn injected_power_from_accelerometer_samples() {
        // A constant grain force F = −0.02 N (grains push the piston down) on a piston moving
        // up at v = 0.3 m/s injects P = −F v = 6 mW, with no fluctuation.
        let m = 0.05;
        let a_cmd = vec![1.0; 10];
        let a_meas: Vec<f64> = a_cmd.iter().map(|a| a - 0.02 / m).collect();
        let v = vec![0.3; 10];
        let (mean, sd) = injected_power_w(&a_meas, &a_cmd, &v, m).unwrap_or((f64::NAN, f64::NAN));
        assert!((mean - 0.006).abs() < 1e-12, "{mean}");
        assert!(sd < 1e-12);
        assert!(injected_power_w(&a_meas, &a_cmd[..3], &v, m).is_none());
        assert!(injected_power_w(&[], &[], &[], m).is_none());
    }
}
