//! The pistons' state: position and velocity, commanded acceleration, and the grains' mean
//! force and injected power over each window (`piston/<p>/state`).

use nalgebra::Vector3;

use super::output::{emit, Output, OutputSink, Piston};
use super::schedule::{due, Schedule};
use super::{InstrumentError, Tick};
use granular::{Engine, WallFrame};

/// Both pistons' state stream and what it accumulates between two samples.
pub(crate) struct PistonStates {
    schedule: Option<Schedule>,
    impulse_n_s: [f64; 2],
    energy_j: [f64; 2],
    steps: u64,
}

impl PistonStates {
    /// The stream at `rate_hz`, with engine steps of `dt_s`.
    pub(crate) fn new(rate_hz: f64, dt_s: f64) -> Self {
        PistonStates {
            schedule: Schedule::new(rate_hz, dt_s),
            impulse_n_s: [0.0; 2],
            energy_j: [0.0; 2],
            steps: 0,
        }
    }

    /// Next due step (a service point).
    pub(crate) fn next_due(&self) -> Option<u64> {
        self.schedule.map(|s| s.next)
    }

    /// Adds the pistons' impulses (N·s, indexed by wall) of the last `since` steps and the
    /// work they did on the grains, at the pistons' velocities in `frame`.
    pub(crate) fn gather(&mut self, impulses_n_s: &[Vector3<f64>], frame: &WallFrame, since: u64) {
        for (k, p) in [Piston::Bottom, Piston::Top].into_iter().enumerate() {
            let iz = impulses_n_s.get(p.wall().index()).map_or(0.0, |v| v.z);
            self.impulse_n_s[k] += iz;
            let v = if k == 0 { frame.v_bottom_mps } else { frame.v_top_mps };
            // Work done by the piston on the grains over the window: −∫F_grains v dt.
            self.energy_j[k] -= iz * v;
        }
        self.steps += since;
    }

    /// Emits both pistons' state if due.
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
        let window = self.steps.max(1) as f64 * tick.dt_s;
        for (k, p) in [Piston::Bottom, Piston::Top].into_iter().enumerate() {
            let drive = if k == 0 { &engine.walls().bottom } else { &engine.walls().top };
            let kin = drive.kinematics(tick.t_s);
            let (z, v) = if k == 0 {
                (frame.z_bottom_m, frame.v_bottom_mps)
            } else {
                (frame.z_top_m, frame.v_top_mps)
            };
            emit(
                sink,
                Output::PistonState {
                    piston: p,
                    t_s: tick.t_s,
                    z_m: z,
                    v_mps: v,
                    a_cmd_mps2: kin.a_mps2,
                    grain_force_n: self.impulse_n_s[k] / window,
                    injected_power_w: self.energy_j[k] / window,
                },
            )?;
        }
        self.impulse_n_s = [0.0; 2];
        self.energy_j = [0.0; 2];
        self.steps = 0;
        Ok(())
    }
}
