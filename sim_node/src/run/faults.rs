//! The protocol's faults applied to a run (`[[faults]]`, docs/protocols.md): sensor faults as
//! a filter on the instrument's outputs ([`Faulting`]), gravity faults as a field added to the
//! profile ([`FaultedGravity`]); link faults are the bus's (`bus::Link`). Only the failing
//! sensor's outputs change; the instrument's own noise draws and every other stream are the
//! bytes of the same run without the fault.

use anyhow::Result;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use granular::{AccelerationField, WallId};

use crate::instrument::camera::{CameraView, Frame};
use crate::instrument::gravity::{GravityProfile, GravityTimeline, IssProfile};
use crate::instrument::{Output, OutputSink, Piston, SampleSource};
use crate::protocol::faults::{FaultKind, ScheduledFault};

/// What the sensor faults remember: the last good readings (for stuck sensors and frozen
/// cameras) and the generators of the extra noise.
pub struct FaultState {
    faults: Vec<ScheduledFault>,
    last_accel_mps2: [Option<f64>; 2],
    last_accel_sample_mps2: [Option<f64>; 2],
    last_force_n: Vec<(WallId, Vector3<f64>)>,
    last_force_sample_n: Vec<(WallId, f64)>,
    last_frame: [Option<Frame>; 2],
    noise: Vec<ChaCha8Rng>,
}

impl FaultState {
    /// The sensor faults of `faults` (the others are ignored here); `seed` seeds their noise.
    pub fn new(faults: &[ScheduledFault], seed: u64) -> Self {
        let faults: Vec<ScheduledFault> =
            faults.iter().filter(|f| is_sensor_fault(&f.fault.kind)).cloned().collect();
        let noise =
            faults.iter().map(|f| ChaCha8Rng::seed_from_u64(seed ^ 0xfa17_0000 ^ f.index as u64)).collect();
        FaultState {
            faults,
            last_accel_mps2: [None; 2],
            last_accel_sample_mps2: [None; 2],
            last_force_n: Vec::new(),
            last_force_sample_n: Vec::new(),
            last_frame: [None, None],
            noise,
        }
    }

    /// Whether there is any sensor fault to apply.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The output as the faulty instrument reports it (`None`: lost).
    fn apply(&mut self, out: Output) -> Option<Output> {
        match out {
            Output::Accel { piston, t_s, a_mps2 } => {
                let a = self.accel(piston, t_s, a_mps2, false)?;
                Some(Output::Accel { piston, t_s, a_mps2: a })
            }
            Output::Samples {
                source: SampleSource::Accelerometer(piston),
                t_s,
                first_t_s,
                rate_hz,
                samples,
            } => {
                let mut kept = Vec::with_capacity(samples.len());
                for (k, v) in samples.iter().enumerate() {
                    let t = first_t_s + k as f64 / rate_hz;
                    kept.push(self.accel(piston, t, *v, true)?);
                }
                let source = SampleSource::Accelerometer(piston);
                Some(Output::Samples { source, t_s, first_t_s, rate_hz, samples: kept })
            }
            Output::Samples { source: SampleSource::Force(wall), t_s, first_t_s, rate_hz, mut samples } => {
                match self.force_fault(wall, t_s)? {
                    true => {
                        let held = last_of(&self.last_force_sample_n, wall).unwrap_or(0.0);
                        samples.iter_mut().for_each(|v| *v = held);
                    }
                    false => {
                        if let Some(&v) = samples.last() {
                            set_last(&mut self.last_force_sample_n, wall, v);
                        }
                    }
                }
                Some(Output::Samples { source: SampleSource::Force(wall), t_s, first_t_s, rate_hz, samples })
            }
            Output::WallForce { wall, t_s, force_n } => {
                let force_n = match self.force_fault(wall, t_s)? {
                    true => last_of(&self.last_force_n, wall).unwrap_or_else(Vector3::zeros),
                    false => {
                        set_last(&mut self.last_force_n, wall, force_n);
                        force_n
                    }
                };
                Some(Output::WallForce { wall, t_s, force_n })
            }
            Output::Impacts { wall, t_s, impacts } => {
                // A stuck sensor detects no impact.
                let impacts = if self.force_fault(wall, t_s)? { Vec::new() } else { impacts };
                Some(Output::Impacts { wall, t_s, impacts })
            }
            Output::CameraFrame { view, t_s, mut frame, intrinsics } => {
                let k = camera_index(view);
                match self.camera_fault(view, t_s) {
                    Some(FaultKind::CameraFrameDrop { .. }) => return None,
                    Some(FaultKind::CameraFreeze { .. }) => {
                        if let Some(last) = &self.last_frame[k] {
                            frame = last.clone();
                        }
                    }
                    Some(FaultKind::CameraBlack { .. }) => frame.data.iter_mut().for_each(|p| *p = 0),
                    _ => self.last_frame[k] = Some(frame.clone()),
                }
                Some(Output::CameraFrame { view, t_s, frame, intrinsics })
            }
            other => Some(other),
        }
    }

    /// An accelerometer value at `t_s` through the piston's active faults (`None`: dropped);
    /// `sample`: a full-rate sample rather than the decimated reading.
    fn accel(&mut self, piston: Piston, t_s: f64, truth: f64, sample: bool) -> Option<f64> {
        let k = piston_index(piston);
        let mut a = truth;
        let mut stuck = false;
        for (f, rng) in self.faults.iter().zip(self.noise.iter_mut()) {
            if !f.active_at(t_s) {
                continue;
            }
            match f.fault.kind {
                FaultKind::AccelerometerBias { piston: p, bias_mps2 } if p.piston() == piston => {
                    a += bias_mps2
                }
                FaultKind::AccelerometerDrift { piston: p, drift_mps2_per_s } if p.piston() == piston => {
                    a += drift_mps2_per_s * (t_s - f.start_s)
                }
                FaultKind::AccelerometerNoise { piston: p, noise_rms_mps2 } if p.piston() == piston => {
                    let z: f64 = StandardNormal.sample(rng);
                    a += noise_rms_mps2 * z;
                }
                FaultKind::AccelerometerSaturation { piston: p, limit_mps2 } if p.piston() == piston => {
                    a = a.clamp(-limit_mps2, limit_mps2)
                }
                FaultKind::AccelerometerStuck { piston: p } if p.piston() == piston => stuck = true,
                FaultKind::AccelerometerDropout { piston: p } if p.piston() == piston => return None,
                _ => {}
            }
        }
        let last = if sample { &mut self.last_accel_sample_mps2[k] } else { &mut self.last_accel_mps2[k] };
        if stuck {
            return Some(last.unwrap_or(0.0));
        }
        *last = Some(a);
        Some(a)
    }

    /// `None`: the wall's sensor is lost at `t_s`; `Some(true)`: stuck; `Some(false)`: healthy.
    fn force_fault(&self, wall: WallId, t_s: f64) -> Option<bool> {
        let mut stuck = false;
        for f in self.faults.iter().filter(|f| f.active_at(t_s)) {
            match f.fault.kind {
                FaultKind::ForceDropout { wall: w } if w == wall => return None,
                FaultKind::ForceStuck { wall: w } if w == wall => stuck = true,
                _ => {}
            }
        }
        Some(stuck)
    }

    /// The active fault of camera `view` at `t_s`, if any (the first listed).
    fn camera_fault(&self, view: CameraView, t_s: f64) -> Option<FaultKind> {
        self.faults.iter().filter(|f| f.active_at(t_s)).map(|f| f.fault.kind).find(|k| match k {
            FaultKind::CameraFrameDrop { camera }
            | FaultKind::CameraFreeze { camera }
            | FaultKind::CameraBlack { camera } => camera.view() == view,
            _ => false,
        })
    }
}

fn is_sensor_fault(k: &FaultKind) -> bool {
    !matches!(
        k,
        FaultKind::GSpike { .. }
            | FaultKind::JitterBurst { .. }
            | FaultKind::LossOfSignal { .. }
            | FaultKind::BusDelay { .. }
            | FaultKind::ClockJump { .. }
    )
}

fn piston_index(p: Piston) -> usize {
    match p {
        Piston::Bottom => 0,
        Piston::Top => 1,
    }
}

fn camera_index(v: CameraView) -> usize {
    match v {
        CameraView::A => 0,
        CameraView::B => 1,
    }
}

fn last_of<T: Copy>(v: &[(WallId, T)], wall: WallId) -> Option<T> {
    v.iter().find(|(w, _)| *w == wall).map(|(_, x)| *x)
}

fn set_last<T>(v: &mut Vec<(WallId, T)>, wall: WallId, x: T) {
    match v.iter_mut().find(|(w, _)| *w == wall) {
        Some(slot) => slot.1 = x,
        None => v.push((wall, x)),
    }
}

/// Passes every output to `inner` as the faulty instrument reports it.
pub struct Faulting<'a> {
    /// Where the outputs go.
    pub inner: &'a mut dyn OutputSink,
    /// The faults and what they remember.
    pub state: &'a mut FaultState,
}

impl OutputSink for Faulting<'_> {
    fn output(&mut self, out: Output) -> Result<()> {
        match self.state.apply(out) {
            Some(out) => self.inner.output(out),
            None => Ok(()),
        }
    }
}

/// The profile's field plus the gravity faults: a constant acceleration during a g spike,
/// band-limited jitter during a burst. Both the engine and the gravity topic get it, so the
/// grains feel what the topic reports.
pub struct FaultedGravity {
    inner: Box<dyn AccelerationField>,
    spikes: Vec<(f64, f64, Vector3<f64>)>,
    bursts: Vec<(f64, f64, GravityTimeline)>,
}

impl FaultedGravity {
    /// `inner` with the gravity faults of `faults`; `seed` fixes the bursts' jitter. `None`
    /// when there is none (the field stays the profile's own).
    pub fn wrap(
        inner: Box<dyn AccelerationField>,
        faults: &[ScheduledFault],
        seed: u64,
    ) -> Result<Box<dyn AccelerationField>> {
        let mut spikes = Vec::new();
        let mut bursts = Vec::new();
        for f in faults {
            match f.fault.kind {
                FaultKind::GSpike { accel_mps2 } => {
                    spikes.push((f.start_s, f.end_s, Vector3::from(accel_mps2)))
                }
                FaultKind::JitterBurst { jitter_rms_mps2, jitter_band_hz } => {
                    let jitter = GravityProfile::Iss(IssProfile {
                        quasi_steady_mps2: [0.0; 3],
                        jitter_rms_mps2,
                        jitter_band_hz,
                    });
                    let field = jitter.build(seed ^ 0xb0_5700 ^ f.index as u64)?;
                    bursts.push((f.start_s, f.end_s, field));
                }
                _ => {}
            }
        }
        if spikes.is_empty() && bursts.is_empty() {
            return Ok(inner);
        }
        Ok(Box::new(FaultedGravity { inner, spikes, bursts }))
    }
}

impl AccelerationField for FaultedGravity {
    fn acceleration_mps2(&self, t_s: f64) -> Vector3<f64> {
        let inside = |a: f64, b: f64| t_s >= a - 1e-9 && t_s < b - 1e-9;
        let mut g = self.inner.acceleration_mps2(t_s);
        for (a, b, v) in &self.spikes {
            if inside(*a, *b) {
                g += v;
            }
        }
        for (a, b, field) in &self.bursts {
            if inside(*a, *b) {
                g += field.acceleration_mps2(t_s);
            }
        }
        g
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use msgs::rosgraph_msgs::Clock;

    use crate::bus::tests::setup;
    use crate::protocol::Protocol;
    use crate::run::{execute, RunMonitor, RunOptions, RunPlan};

    struct Quiet;
    impl RunMonitor for Quiet {}

    /// `/clock` stamps (ns) the bus carried and the recording holds, for a run with `fault`.
    fn clocks(tag: &str, fault: &str) -> (Vec<i64>, Vec<i64>, u64, u64) {
        let text = format!(
            "name = \"link\"\n[cell]\npreset = \"space_grains_main\"\ngrains = 30\n[engine]\nfidelity = \"fast\"\n\
             [recording]\ncameras = false\ngrains = false\nchunk_wall_s = 0\n\
             [[timeline]]\naction = \"wait\"\nduration_s = 0.05\n\n[[faults]]\n{fault}\nat_s = 0.02\nduration_s = 0.01\n"
        );
        let plan = RunPlan::new(Protocol::from_toml_str(&text, "link.toml").unwrap(), &RunOptions::default())
            .unwrap();
        let (_, mut fan, seen, path) = setup(tag);
        let outcome = execute(&plan, plan.build_engine().unwrap(), &mut fan, &mut Quiet);
        assert!(outcome.error.is_none(), "{:?}", outcome.error);
        let (dropped, held) = (fan.link().dropped, fan.link().held_total);
        fan.shutdown(std::time::Duration::from_millis(10));
        fan.recording_mut().finish().unwrap();
        let stamp = |cdr: &[u8]| {
            let c: Clock = msgs::decode_cdr(cdr).unwrap();
            i64::from(c.clock.sec) * 1_000_000_000 + i64::from(c.clock.nanosec)
        };
        let bus: Vec<i64> = seen
            .lock()
            .unwrap()
            .published
            .iter()
            .filter(|(t, _)| t == "/clock")
            .map(|(_, c)| stamp(c))
            .collect();
        let bytes = std::fs::read(&path).unwrap();
        let recorded: Vec<i64> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/clock")
            .map(|m| stamp(&m.data))
            .collect();
        let _ = std::fs::remove_file(path); // a temporary file
        (bus, recorded, dropped, held)
    }

    #[test]
    fn a_lost_link_drops_or_queues_the_bus_only_and_a_slow_one_holds_in_order() {
        let inside = |t: &i64| (20_000_000..30_000_000).contains(t);
        let (bus, recorded, dropped, held) = clocks("los-drop", "kind = \"loss_of_signal\"");
        assert_eq!(recorded.len(), 50, "the recording keeps every message");
        assert!(recorded.iter().any(inside));
        assert_eq!(bus, recorded.iter().copied().filter(|t| !inside(t)).collect::<Vec<_>>());
        assert!(dropped > 10 && held == 0, "{dropped} {held}");

        let (bus, recorded, dropped, held) = clocks("los-queue", "kind = \"loss_of_signal\"\nqueue = true");
        assert_eq!(bus, recorded, "queued and sent when the link returns, in order");
        assert!(dropped == 0 && held > 10, "{dropped} {held}");

        let (bus, recorded, dropped, held) = clocks("delay", "kind = \"bus_delay\"\ndelay_s = 0.005");
        assert_eq!(bus, recorded);
        assert!(dropped == 0 && held > 10, "{dropped} {held}");
    }
}
