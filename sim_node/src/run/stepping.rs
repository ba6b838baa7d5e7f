//! The run loop: the protocol's commands at their times, the bus's commands every chunk,
//! the instrument stepped chunk by chunk, pacing against the wall clock.

use granular::Engine;

use super::command::{apply_scheduled, RefusedCommand};
use super::observe::Observing;
use super::plan::RunPlan;
use crate::bus::{service_commands, Fanout, Pace, Pacer, PacingState, BUS_CHUNK_S};
use crate::instrument::Instrument;
use crate::protocol::Observation;

/// What the caller sees of a run while it goes, and how it asks it to stop.
pub trait RunMonitor {
    /// After each chunk: simulated time now and the run's length (s), and the pacing figures.
    fn progress(&mut self, _t_s: f64, _duration_s: f64, _pacing: &PacingState) {}
    /// Whether the run should stop now (Ctrl-C, SIGTERM): it then ends as interrupted, with
    /// the recording finished.
    fn stop_requested(&self) -> bool {
        false
    }
}

/// How a run ended.
#[derive(Debug, Default)]
pub struct RunOutcome {
    /// Engine steps taken.
    pub steps: u64,
    /// Simulated time reached (s).
    pub simulated_s: f64,
    /// Stopped on request before the end.
    pub interrupted: bool,
    /// The protocol's own command the twin refused (the run stopped there).
    pub refused: Option<RefusedCommand>,
    /// The error that stopped the run (engine, recording), if any.
    pub error: Option<String>,
    /// Pacing against the wall clock at the end.
    pub pacing: PacingState,
    /// The science samples the protocol's checks read.
    pub observations: Vec<Observation>,
}

/// Runs `plan` on `engine` into `sink` (recording and bus) until its end, a refused protocol
/// command, an error or a stop request. Call it in the run's thread pool.
pub fn execute(
    plan: &RunPlan,
    engine: Box<dyn Engine>,
    sink: &mut Fanout,
    monitor: &mut dyn RunMonitor,
) -> RunOutcome {
    let mut out = RunOutcome::default();
    let result = (|| -> anyhow::Result<()> {
        let [g_topic, g_engine] = plan.gravity_fields()?;
        let mut inst =
            Instrument::new(engine, plan.instrument.clone(), Some((g_topic, g_engine)), plan.config.seed)?;
        inst.start_at_rest();
        let r = step_until_end(plan, &mut inst, sink, monitor, &mut out);
        out.steps = inst.engine().step_index();
        out.simulated_s = inst.time_s();
        r
    })();
    if let Err(e) = result {
        out.error = Some(format!("{e:#}"));
    }
    out
}

/// The loop of [`execute`]; keeps `out`'s progress figures up to date.
fn step_until_end(
    plan: &RunPlan,
    inst: &mut Instrument,
    sink: &mut Fanout,
    monitor: &mut dyn RunMonitor,
    out: &mut RunOutcome,
) -> anyhow::Result<()> {
    let commands = &plan.protocol.schedule().commands;
    let duration = plan.duration_s;
    let mut next_cmd = 0;
    // On a bus, chunks end on whole milliseconds of simulated time: the points where the bus
    // is polled and received commands take effect.
    let chunk = if plan.on_bus { BUS_CHUNK_S } else { (duration / 200.0).clamp(1e-4, 0.05) };
    let mut pacer = Pacer::new(plan.pace, inst.time_s());
    let paced = plan.on_bus || plan.pace == Pace::Realtime;
    if paced {
        sink.set_pacing(Some((plan.pace, pacer.state)));
    }
    let dt = inst.engine().dt_s();
    let to_step = |t: f64| (t / dt).round().max(0.0) as u64;
    let end_step = to_step(duration);
    while inst.engine().step_index() < end_step {
        while next_cmd < commands.len() && to_step(commands[next_cmd].t_s) <= inst.engine().step_index() {
            let applied = apply_scheduled(&plan.protocol, &commands[next_cmd], inst, sink)?;
            next_cmd += 1;
            if let Err(r) = applied {
                out.refused = Some(r);
                return Ok(());
            }
        }
        service_commands(inst, sink)?;
        let chunk_end = if plan.on_bus {
            ((inst.time_s() / chunk + 1e-6).floor() + 1.0) * chunk
        } else {
            inst.time_s() + chunk
        };
        let next_t = commands.get(next_cmd).map_or(duration, |c| c.t_s).min(chunk_end).min(duration);
        // Always advance at least one step (a target within half a step rounds to now).
        let next_t = next_t.max(inst.time_s() + dt);
        inst.run_until(next_t, &mut Observing { inner: sink, observations: &mut out.observations })?;
        out.steps = inst.engine().step_index();
        out.simulated_s = inst.time_s();
        pacer.after_chunk(out.simulated_s);
        out.pacing = pacer.state;
        if paced {
            sink.set_pacing(Some((plan.pace, out.pacing)));
        }
        monitor.progress(out.simulated_s, duration, &out.pacing);
        if monitor.stop_requested() {
            out.interrupted = true;
            break;
        }
    }
    Ok(())
}
