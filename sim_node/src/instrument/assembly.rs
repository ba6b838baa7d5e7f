//! The instrument assembled (PHYSICS.md §3): the engine, the drive and its telecommands, and
//! the sensor and housekeeping components, each owning its schedule. [`Instrument::run_until`]
//! steps the engine to each service point (the next step any stream is due) and lets every
//! component take its data, in a fixed order, so every stream is deterministic.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::accelerometers::{AccelerometerConfig, Accelerometers};
use super::camera::{self, CameraConfig};
use super::drive::{self, CommandAck, DriveCommand, MotorEnvelope};
use super::force_sensors::{ForceSensorConfig, ForceSensors};
use super::output::{Output, OutputSink};
use super::pistons::PistonStates;
use super::schedule::Schedule;
use super::science;
use super::streams::{self, CameraStream, GravityStream, Periodic, StreamRates};
use granular::{AccelerationField, Engine, EngineError, WallId};

/// Everything the instrument model needs besides the engine.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InstrumentConfig {
    /// Accelerometers.
    pub accelerometer: AccelerometerConfig,
    /// Force sensors.
    pub force: ForceSensorConfig,
    /// Cameras (None: no camera streams).
    pub cameras: Option<CameraConfig>,
    /// Other streams.
    pub rates: StreamRates,
    /// Motor envelope for telecommands.
    pub envelope: MotorEnvelope,
}

/// The step a service point is at.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tick {
    /// Engine step.
    pub(crate) step: u64,
    /// Simulated time (s).
    pub(crate) t_s: f64,
    /// Engine step length (s).
    pub(crate) dt_s: f64,
}

/// The simulated instrument: engine + drive + sensors + cameras + science.
pub struct Instrument {
    engine: Box<dyn Engine>,
    cfg: InstrumentConfig,
    rng: ChaCha8Rng,
    accelerometers: Accelerometers,
    force: ForceSensors,
    pistons: PistonStates,
    clock: Periodic,
    gravity: GravityStream,
    drive_state: Periodic,
    science: Periodic,
    grains: Periodic,
    cameras: CameraStream,
    diagnostics: Periodic,
    last_command_id: u32,
    /// Engine step of the last service point.
    mark: u64,
    /// Reused buffer for the engine's wall impulses.
    impulses: Vec<Vector3<f64>>,
}

impl std::fmt::Debug for Instrument {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instrument").field("engine", &self.engine.kind()).finish_non_exhaustive()
    }
}

/// Why the instrument stopped.
#[derive(Debug, thiserror::Error)]
pub enum InstrumentError {
    /// The engine failed.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A sink failed (e.g. the recording's disk is full).
    #[error("output: {0:#}")]
    Sink(anyhow::Error),
    /// A configuration value is unusable.
    #[error("instrument configuration: {0}")]
    Config(String),
}

/// The engine's walls named in `force.walls`, checked against the cell.
fn sensor_walls(cfg: &InstrumentConfig, engine: &dyn Engine) -> Result<Vec<WallId>, InstrumentError> {
    cfg.force
        .walls
        .iter()
        .map(|name| {
            WallId::from_name(name)
                .filter(|w| w.index() < engine.walls().count())
                .ok_or_else(|| InstrumentError::Config(format!("force.walls: unknown wall '{name}'")))
        })
        .collect()
}

impl Instrument {
    /// Wraps an engine (either kind, see [`Engine`]). `seed` seeds the sensor noise;
    /// `gravity` (also set on the engine) is sampled for the gravity topic.
    pub fn new(
        engine: impl Into<Box<dyn Engine>>,
        cfg: InstrumentConfig,
        gravity: Option<(Box<dyn AccelerationField>, Box<dyn AccelerationField>)>,
        seed: u64,
    ) -> Result<Self, InstrumentError> {
        let mut engine: Box<dyn Engine> = engine.into();
        let dt = engine.dt_s();
        let walls = sensor_walls(&cfg, &*engine)?;
        let (gravity_fn, engine_gravity) = match gravity {
            Some((for_topic, for_engine)) => (Some(for_topic), Some(for_engine)),
            None => (None, None),
        };
        if let Some(g) = engine_gravity {
            engine.set_gravity(g);
        }
        let r = cfg.rates;
        let renderer = cfg
            .cameras
            .map(camera::Renderer::new)
            .transpose()
            .map_err(|e| InstrumentError::Config(format!("cameras: {e}")))?;
        Ok(Instrument {
            accelerometers: Accelerometers::new(cfg.accelerometer, dt),
            force: ForceSensors::new(&cfg.force, &walls, dt),
            pistons: PistonStates::new(r.piston_state_hz, dt),
            clock: Periodic(Schedule::new(r.clock_hz, dt)),
            gravity: GravityStream { schedule: Schedule::new(r.gravity_hz, dt), field: gravity_fn },
            drive_state: Periodic(Schedule::new(r.drive_state_hz, dt)),
            science: Periodic(Schedule::new(r.science_hz, dt)),
            grains: Periodic(Schedule::new(r.grains_hz, dt)),
            cameras: CameraStream {
                schedule: cfg.cameras.as_ref().and_then(|c| Schedule::new(c.frame_rate_hz, dt)),
                cameras: cfg.cameras.zip(renderer),
            },
            diagnostics: Periodic(Schedule::new(r.diagnostics_hz, dt)),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5e45_0125),
            cfg,
            engine,
            last_command_id: 0,
            mark: 0,
            impulses: Vec::new(),
        })
    }

    /// The engine.
    pub fn engine(&self) -> &dyn Engine {
        &*self.engine
    }

    /// The configuration.
    pub fn config(&self) -> &InstrumentConfig {
        &self.cfg
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.engine.time_s()
    }

    /// Sets both drives at rest from t = 0 (see [`drive::start_at_rest`]): the start of a
    /// protocol run. Call before the first step.
    pub fn start_at_rest(&mut self) {
        drive::start_at_rest(&mut *self.engine);
    }

    /// Applies a telecommand now and returns its acknowledgement (also emitted to `sink`).
    pub fn command(
        &mut self,
        cmd: &DriveCommand,
        sink: &mut dyn OutputSink,
    ) -> Result<CommandAck, InstrumentError> {
        let ack = drive::apply(cmd, &mut *self.engine, &self.cfg.envelope);
        if ack.accepted {
            self.last_command_id = ack.id;
        }
        sink.output(Output::Ack(ack.clone())).map_err(InstrumentError::Sink)?;
        Ok(ack)
    }

    /// The next due step of every stream that sets service points (the grains stream is
    /// serviced at the others' points).
    fn schedules(&self) -> impl Iterator<Item = u64> + '_ {
        let single = [
            self.pistons.next_due(),
            self.clock.next_due(),
            self.gravity.schedule.map(|s| s.next),
            self.drive_state.next_due(),
            self.science.next_due(),
            self.diagnostics.next_due(),
            self.cameras.schedule.map(|s| s.next),
        ];
        self.accelerometers.next_due().chain(self.force.next_due()).chain(single.into_iter().flatten())
    }

    /// Runs until simulated time `t_end_s` (rounded to whole steps), emitting outputs.
    pub fn run_until(&mut self, t_end_s: f64, sink: &mut dyn OutputSink) -> Result<(), InstrumentError> {
        let end_step = (t_end_s / self.engine.dt_s()).round().max(0.0) as u64;
        while self.engine.step_index() < end_step {
            let now = self.engine.step_index();
            let next = self.schedules().filter(|&s| s > now).min().unwrap_or(end_step).min(end_step);
            self.engine.run_steps(next - now)?;
            self.service(sink)?;
        }
        Ok(())
    }

    /// One service point: the engine's wall data since the last one to the sensors, then
    /// every component in a fixed order (the order of the outputs and of the noise draws).
    fn service(&mut self, sink: &mut dyn OutputSink) -> Result<(), InstrumentError> {
        let tick =
            Tick { step: self.engine.step_index(), t_s: self.engine.time_s(), dt_s: self.engine.dt_s() };
        let frame = self.gather(tick.step);
        let engine = &*self.engine;
        self.force.service(&tick, &mut self.rng, sink)?;
        self.accelerometers.service(&tick, engine, &mut self.rng, sink)?;
        self.pistons.service(&tick, engine, &frame, sink)?;
        let t = tick.t_s;
        self.clock.emit_if_due(&tick, sink, || Output::Clock { t_s: t })?;
        self.gravity.service(&tick, sink)?;
        let last_command_id = self.last_command_id;
        self.drive_state.emit_if_due(&tick, sink, || streams::drive_state(t, engine, last_command_id))?;
        self.science.emit_if_due(&tick, sink, || Output::Science(science::sample(engine)))?;
        self.grains.emit_if_due(&tick, sink, || streams::grains(t, engine))?;
        self.cameras.service(&tick, engine, &frame, sink)?;
        self.diagnostics.emit_if_due(&tick, sink, || streams::diagnostics(&tick, engine))?;
        self.mark = tick.step;
        Ok(())
    }

    /// Hands the engine's wall impulses and impacts since the last service point to the
    /// sensors; returns the walls' positions and velocities now.
    fn gather(&mut self, step: u64) -> granular::WallFrame {
        let mut impulses = std::mem::take(&mut self.impulses);
        self.engine.take_wall_impulses_n_s(&mut impulses);
        let since = step - self.mark;
        self.accelerometers.gather(&impulses, since);
        let frame = self.engine.wall_frame();
        let impacts = self.engine.drain_impacts();
        self.force.gather(&impulses, since, impacts);
        self.pistons.gather(&impulses, &frame, since);
        self.impulses = impulses;
        frame
    }
}

#[cfg(test)]
mod tests {
    //! The instrument's streams (PHYSICS.md §3, A25; docs/ICD.md rates): stamps, sample rates,
    //! the accelerometer against the commanded motion, injected power two ways, and the force
    //! sensor's impulse against the impact events.
    use super::*;
    use crate::instrument::{Piston, SampleSource};
    use granular::{CellPreset, GrainInit};
    use granular::{ImpactEvent, SoftSphereEngine};
    use std::collections::HashMap;
    use std::f64::consts::PI;

    impl OutputSink for Vec<Output> {
        fn output(&mut self, out: Output) -> anyhow::Result<()> {
            self.push(out);
            Ok(())
        }
    }

    type TestResult = Result<(), InstrumentError>;

    /// Set S drive (PHYSICS.md §2.3): A = 5 mm, f = 10 Hz, bottom φ = 0, top φ = π; ε = 0.9.
    const A: f64 = 0.005;
    const OMEGA: f64 = 2.0 * PI * 10.0;
    const EPS: f64 = 0.9;

    /// Set S with 18 grains at rest: a 3×3 layer (6 mm pitch) centred 1.5 mm from each piston's
    /// t = 0 face (z = ∓18 mm), the top layer shifted by 1.5 mm in x and y so no grain of one
    /// layer meets one of the other. Each grain is hit once by its piston at ≈ 0.3 m/s near
    /// t ≈ 4.9 ms and flies off at ≈ 0.57 m/s, reaching the opposite piston after ≈ 60 ms.
    fn two_layers() -> Result<SoftSphereEngine, EngineError> {
        let cfg = CellPreset::set_s(18).config();
        let mut init = Vec::new();
        for i in -1..=1 {
            for j in -1..=1 {
                let (x, y) = (0.006 * i as f64, 0.006 * j as f64);
                for (dx, z) in [(0.0, -0.018), (0.0015, 0.018)] {
                    init.push(GrainInit {
                        species: 0,
                        pos: Vector3::new(x + dx, y + dx, z),
                        vel: Vector3::zeros(),
                        omega: Vector3::zeros(),
                    });
                }
            }
        }
        SoftSphereEngine::from_grains(cfg, &init)
    }

    /// Noise-free sensors; the accelerometer bandwidth as given.
    fn quiet(bandwidth_hz: f64) -> InstrumentConfig {
        InstrumentConfig {
            accelerometer: AccelerometerConfig { noise_rms_mps2: 0.0, bandwidth_hz, ..Default::default() },
            force: ForceSensorConfig { noise_rms_n: 0.0, ..Default::default() },
            ..Default::default()
        }
    }

    fn stamp(o: &Output) -> (String, f64) {
        match o {
            Output::Clock { t_s } => ("clock".into(), *t_s),
            Output::Grains { t_s, .. } => ("grains".into(), *t_s),
            Output::Accel { piston, t_s, .. } => (format!("accel/{}", piston.name()), *t_s),
            Output::Samples { source, t_s, .. } => (format!("samples/{source:?}"), *t_s),
            Output::PistonState { piston, t_s, .. } => (format!("state/{}", piston.name()), *t_s),
            Output::WallForce { wall, t_s, .. } => (format!("force/{}", wall.name()), *t_s),
            Output::Impacts { wall, t_s, .. } => (format!("impacts/{}", wall.name()), *t_s),
            Output::CameraFrame { view, t_s, .. } => (format!("camera/{view:?}"), *t_s),
            Output::Gravity { t_s, .. } => ("gravity".into(), *t_s),
            Output::DriveState { t_s, .. } => ("drive_state".into(), *t_s),
            Output::Ack(a) => ("ack".into(), a.received_t_s),
            Output::Science(s) => ("science".into(), s.t_s),
            Output::Diagnostics { t_s, .. } => ("diagnostics".into(), *t_s),
        }
    }

    /// (sample time, value) of every full-rate sample of `source`, and the batches' rate.
    fn samples_of(outs: &[Output], which: SampleSource) -> (Vec<(f64, f64)>, Vec<f64>) {
        let (mut all, mut rates) = (Vec::new(), Vec::new());
        for o in outs {
            if let Output::Samples { source, first_t_s, rate_hz, samples, .. } = o {
                if *source == which {
                    rates.push(*rate_hz);
                    all.extend(samples.iter().enumerate().map(|(k, &v)| (first_t_s + k as f64 / rate_hz, v)));
                }
            }
        }
        (all, rates)
    }

    #[test]
    fn stamps_are_monotonic_per_stream_and_force_rate_is_100_khz() -> TestResult {
        let mut cfg = quiet(4_000.0);
        cfg.rates.science_hz = 200.0;
        cfg.rates.diagnostics_hz = 100.0;
        let mut inst = Instrument::new(two_layers()?, cfg, None, 1)?;
        let dt = inst.engine().dt_s();
        let mut outs: Vec<Output> = Vec::new();
        let t_end = 0.05;
        inst.run_until(t_end, &mut outs)?;
        let mut last: HashMap<String, (f64, usize)> = HashMap::new();
        for o in &outs {
            let (key, t) = stamp(o);
            // Every stamp is a whole number of engine steps in (0, t_end].
            assert!(t > 0.0 && t <= t_end + dt, "{key}: t = {t}");
            assert!(((t / dt) - (t / dt).round()).abs() < 1e-6, "{key}: t = {t} is not on a step");
            let e = last.entry(key.clone()).or_insert((f64::NEG_INFINITY, 0));
            assert!(t > e.0, "{key}: stamp {t} after {}", e.0);
            *e = (t, e.1 + 1);
        }
        // Each stream at its rate (docs/ICD.md defaults), ±1 for the rounding of the period.
        for (key, rate) in [
            ("clock", 1000.0),
            ("gravity", 1000.0),
            ("drive_state", 100.0),
            ("science", 200.0),
            ("diagnostics", 100.0),
            ("accel/bottom", 1000.0),
            ("state/top", 1000.0),
            ("force/x_minus", 1000.0),
            ("impacts/bottom", 100.0),
            ("samples/Force(WallId(0))", 100.0),
            ("samples/Accelerometer(Bottom)", 100.0),
        ] {
            let n = last.get(key).map_or(0, |e| e.1) as f64;
            assert!((n - rate * t_end).abs() <= 1.0, "{key}: {n} outputs, expected {}", rate * t_end);
        }
        // Sample batches: contiguous (each batch's first sample one period after the previous
        // batch's last), the last sample not after the batch stamp, and the force sensors at
        // 100 kHz to within one engine step: |1/rate − 10 µs| ≤ dt/2 (whole steps per sample).
        let mut prev_last: HashMap<String, f64> = HashMap::new();
        for o in &outs {
            if let Output::Samples { source, t_s, first_t_s, rate_hz, samples } = o {
                let last_t = first_t_s + (samples.len() as f64 - 1.0) / rate_hz;
                assert!(last_t <= t_s + 1e-12, "{source:?}: last sample {last_t} after stamp {t_s}");
                if let Some(p) = prev_last.insert(format!("{source:?}"), last_t) {
                    assert!((first_t_s - p - 1.0 / rate_hz).abs() < 1e-9, "{source:?}: gap at {first_t_s}");
                }
                let (nominal, what) = match source {
                    SampleSource::Force(_) => (100_000.0, "force"),
                    SampleSource::Accelerometer(_) => (10_000.0, "accel"),
                };
                assert!(
                    (1.0 / rate_hz - 1.0 / nominal).abs() <= 0.5 * dt + 1e-15,
                    "{what} rate {rate_hz} Hz vs {nominal} Hz, dt = {dt}"
                );
            }
        }
        // Every sample up to the last batch came out: n = rate × t_last_batch (±1).
        let (force, rates) = samples_of(&outs, SampleSource::Force(WallId::BOTTOM));
        let t_batch = last.get("samples/Force(WallId(0))").map_or(0.0, |e| e.0);
        let expected = rates[0] * t_batch;
        assert!((force.len() as f64 - expected).abs() <= 1.0, "{} samples, expected {expected}", force.len());
        Ok(())
    }

    /// Steady-state response of the accelerometer's discrete first-order low-pass
    /// y_n = y_{n−1} + α (x_n − y_{n−1}), α = T/(T + RC), RC = 1/(2π f_c), to x_n = sin(ω t_n):
    /// y_n = |H| sin(ω t_n + arg H) with H = α / (1 − (1 − α) e^{−jωT}).
    fn low_pass_gain_phase(bandwidth_hz: f64, sample_period_s: f64) -> (f64, f64) {
        let rc = 1.0 / (2.0 * PI * bandwidth_hz);
        let alpha = sample_period_s / (sample_period_s + rc);
        let wt = OMEGA * sample_period_s;
        let (re, im) = (1.0 - (1.0 - alpha) * wt.cos(), (1.0 - alpha) * wt.sin());
        (alpha / re.hypot(im), -im.atan2(re))
    }

    #[test]
    fn accelerometer_without_grains_reads_the_commanded_acceleration() -> TestResult {
        // No grain touches a piston (one grain at rest at the centre, which the pistons, at
        // |z| ≥ 15 mm, never reach: an empty engine rebuilds its neighbour grid every step and
        // is 40× slower), so the sensor reads the commanded −Aω² sin(ωt + φ) through its
        // low-pass. With the default 4 kHz bandwidth at 10 kHz: |H| ≈ 0.99998, arg H ≈ −2.5 mrad
        // (0.05 m/s² at the zero crossings); compared with the analytic filtered sinusoid after
        // 30 samples (transient (1 − α)^30 < 1e-16) to 1e-9·Aω². With a 1 GHz bandwidth the
        // reading is a_cmd itself to 1e-6·Aω² (well inside 1%).
        for (bandwidth_hz, gain_known) in [(4_000.0, true), (1.0e9, false)] {
            let cfg = CellPreset::set_s(1).config();
            let idle = GrainInit {
                species: 0,
                pos: Vector3::zeros(),
                vel: Vector3::zeros(),
                omega: Vector3::zeros(),
            };
            let engine = SoftSphereEngine::from_grains(cfg, &[idle])?;
            let mut inst = Instrument::new(engine, quiet(bandwidth_hz), None, 3)?;
            let mut outs: Vec<Output> = Vec::new();
            inst.run_until(0.05, &mut outs)?;
            assert!(inst.engine().wall_contacts().is_empty());
            for (piston, phi) in [(Piston::Bottom, 0.0), (Piston::Top, PI)] {
                let (s, rates) = samples_of(&outs, SampleSource::Accelerometer(piston));
                let period = 1.0 / rates[0];
                let (gain, lag) =
                    if gain_known { low_pass_gain_phase(bandwidth_hz, period) } else { (1.0, 0.0) };
                let tol = if gain_known { 1e-9 } else { 1e-6 } * A * OMEGA * OMEGA;
                assert!(s.len() >= 390, "{} samples", s.len());
                for &(t, a) in &s[30..] {
                    let want = -A * OMEGA * OMEGA * gain * (OMEGA * t + phi + lag).sin();
                    assert!(
                        (a - want).abs() <= tol,
                        "{piston:?} f_c {bandwidth_hz}: a({t}) = {a}, want {want}"
                    );
                }
                if gain_known {
                    // The lag is really there: the unfiltered a_cmd is off by ≈ Aω²·2.5e-3.
                    let worst = s[30..]
                        .iter()
                        .map(|&(t, a)| (a + A * OMEGA * OMEGA * (OMEGA * t + phi).sin()).abs())
                        .fold(0.0, f64::max);
                    assert!(worst > 1e-3 * A * OMEGA * OMEGA, "no filter lag seen: {worst}");
                }
            }
        }
        Ok(())
    }

    /// ∫P dt of `piston` from its PistonState stream over windows ending at or before `t_max`.
    fn energy_from_state(outs: &[Output], piston: Piston, t_max: f64) -> f64 {
        let (mut e, mut t_prev) = (0.0, 0.0);
        for o in outs {
            if let Output::PistonState { piston: p, t_s, injected_power_w, .. } = o {
                if *p == piston && *t_s <= t_max {
                    e += injected_power_w * (t_s - t_prev);
                    t_prev = *t_s;
                }
            }
        }
        e
    }

    #[test]
    fn injected_power_from_piston_state_equals_the_accelerometer_estimate() -> TestResult {
        // One drive period (0.1 s), noise off, accelerometer bandwidth 1 GHz. PHYSICS.md §3:
        // the shaft accelerometers give the injected power; with a_meas = a_cmd + F_grains/m the
        // instrument's estimate is P = −m (a_meas − a_cmd)·v (v, a_cmd: the commanded motion).
        // PistonState's power is −F·v accumulated at every service point (≤ 10 µs apart).
        // Bound on the difference of the two energies: the grain impulse of each accelerometer
        // window |J_k| times the change of v within a window, ≤ Aω²·(T_acc + T_force).
        let mut inst = Instrument::new(two_layers()?, quiet(1.0e9), None, 5)?;
        let m = inst.cfg.accelerometer.moving_mass_kg;
        let mut outs: Vec<Output> = Vec::new();
        inst.run_until(0.05, &mut outs)?;
        let t_half = inst.time_s();
        let ke_half = inst.engine().kinetic_energy_j();
        assert!(inst.engine().wall_contacts().is_empty(), "a contact is open at t = {t_half}");
        inst.run_until(0.1, &mut outs)?;
        assert!(inst.engine().wall_contacts().is_empty(), "a contact is open at the end");
        for piston in [Piston::Bottom, Piston::Top] {
            let e_state = energy_from_state(&outs, piston, f64::INFINITY);
            let (s, rates) = samples_of(&outs, SampleSource::Accelerometer(piston));
            let drive = match piston {
                Piston::Bottom => &inst.engine().walls().bottom,
                Piston::Top => &inst.engine().walls().top,
            };
            let (mut e_acc, mut gross_impulse) = (0.0, 0.0);
            for &(t, a) in &s {
                let kin = drive.kinematics(t);
                let j = m * (a - kin.a_mps2) / rates[0];
                e_acc -= j * kin.v_mps;
                gross_impulse += j.abs();
            }
            let force_rate = samples_of(&outs, SampleSource::Force(piston.wall())).1[0];
            let tol = gross_impulse * A * OMEGA * OMEGA * (1.0 / rates[0] + 1.0 / force_rate);
            // 9 grains of m_g = 4.19e-6 kg, each given (1 + ε)·0.3 m/s: Σ|J| ≈ 2e-5 N·s.
            assert!(gross_impulse > 1e-5, "{piston:?}: no impacts seen ({gross_impulse} N s)");
            assert!(
                (e_acc - e_state).abs() <= tol,
                "{piston:?}: ∫P dt from PistonState {e_state:e} J, from the accelerometer {e_acc:e} J (tol {tol:e})"
            );
        }
        // Energy balance of the first impacts (grains at rest hit by a piston of ~constant
        // speed V, restitution ε): the piston does W = J·V = m(1 + ε)V² and the grain keeps
        // ½m(1 + ε)²V², so KE/W = (1 + ε)/2 = 0.95. Tolerance 1% (V changes by < 1% during the
        // ~25 µs contacts).
        let w_half =
            energy_from_state(&outs, Piston::Bottom, t_half) + energy_from_state(&outs, Piston::Top, t_half);
        let ratio = ke_half / w_half;
        assert!(
            w_half > 0.0 && (ratio - (1.0 + EPS) / 2.0).abs() < 0.01 * (1.0 + EPS) / 2.0,
            "KE/W = {ratio}"
        );
        Ok(())
    }

    #[test]
    fn force_sensor_impulse_equals_the_impacts_impulse() -> TestResult {
        // The same contacts seen two ways (PHYSICS.md A25: the wall sensor is the sum of the
        // normal contact forces, each impact's impulse ∫F dt recorded). Run to a force-batch
        // boundary (5 × 10 ms, so every completed impact has been emitted) with no contact open;
        // then Σ samples / rate = Σ impulse_normal of the impacts on that wall. Both are sums of
        // the same per-step forces × dt, so they agree to rounding: 1e-9 relative (the
        // acceptance criterion asks for 1%).
        let engine = two_layers()?;
        let dt = engine.dt_s();
        let batch_steps = (1.0 / (100.0 * dt)).round();
        let t_end = 5.0 * batch_steps * dt;
        let mut inst = Instrument::new(engine, quiet(4_000.0), None, 7)?;
        let mut outs: Vec<Output> = Vec::new();
        inst.run_until(t_end, &mut outs)?;
        assert!(inst.engine().wall_contacts().is_empty(), "a contact is open at the end");
        let m_g = inst.engine().grains().mass[0];
        let impacts_on = |wall: WallId| -> Vec<ImpactEvent> {
            outs.iter()
                .filter_map(|o| match o {
                    Output::Impacts { wall: w, impacts, .. } if *w == wall => Some(impacts.clone()),
                    _ => None,
                })
                .flatten()
                .collect()
        };
        for wall in [WallId::BOTTOM, WallId::TOP] {
            let (s, rates) = samples_of(&outs, SampleSource::Force(wall));
            let sensor_ns = s.iter().map(|&(_, f)| f).sum::<f64>() / rates[0];
            let impacts = impacts_on(wall);
            // Each of the 9 grains of the layer hit once (the layers leave at ≈ 0.57 m/s and
            // need ≈ 60 ms to reach the other piston).
            assert_eq!(impacts.len(), 9, "{}: {impacts:#?}", wall.name());
            let events_ns: f64 = impacts.iter().map(|e| e.impulse_normal_n_s).sum();
            assert!(
                (sensor_ns - events_ns).abs() <= 1e-9 * events_ns,
                "{}: sensor {sensor_ns:e} N·s, impacts {events_ns:e} N·s",
                wall.name()
            );
            for ev in &impacts {
                // A grain hit by a prescribed (infinitely heavy) wall at normal speed u takes
                // J = m(1 + ε)u; 2% (the piston decelerates by < 1% during the contact).
                let want = m_g * (1.0 + EPS) * ev.normal_speed_mps;
                assert!((ev.impulse_normal_n_s - want).abs() <= 0.02 * want, "{ev:?}: want J = {want:e}");
                assert!(
                    ev.wall == wall && 0.0 < ev.t_start_s && ev.t_start_s < ev.t_end_s && ev.t_end_s <= t_end
                );
            }
        }
        // No grain reaches x_minus: its sensor reads exactly 0 (noise off) and has no impact.
        let (s, _) = samples_of(&outs, SampleSource::Force(WallId::X_MINUS));
        assert!(!s.is_empty() && s.iter().all(|&(_, f)| f == 0.0));
        assert!(impacts_on(WallId::X_MINUS).is_empty());
        Ok(())
    }
}
