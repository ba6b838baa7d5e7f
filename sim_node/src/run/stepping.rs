//! The run loop: the protocol's commands at their times, the bus's commands every chunk,
//! the instrument stepped chunk by chunk, pacing against the wall clock.

use granular::Engine;

use msgs::spacegrains_msgs::ProtocolEvent;

use super::command::{apply_scheduled, RefusedCommand};
use super::faults::{FaultState, Faulting};
use super::observe::Observing;
use super::plan::RunPlan;
use crate::bus::{
    service_commands, Fanout, Link, LinkFault, LinkFaultKind, Pace, Pacer, PacingState, BUS_CHUNK_S,
};
use crate::instrument::gravity::GravityTimeline;
use crate::instrument::Instrument;
use crate::protocol::faults::FaultKind;
use crate::protocol::schedule::condition_holds;
use crate::protocol::{Observation, TimelineEvent, TimelineEventKind};
use crate::record::ProtocolEventOut;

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
        sink.set_link(Link::new(link_faults(plan)));
        sink.recording_mut().set_clock_jumps(&clock_jumps(plan));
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
    let duration = plan.duration_s;
    let mut timeline = Due::new(plan)?;
    let mut sensor_faults = FaultState::new(&plan.schedule.faults, plan.config.seed);
    timeline.report_faults(sink);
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
        if let Some(stop) = timeline.apply_due(plan, inst, sink, &to_step)? {
            match stop {
                Stop::Refused(r) => out.refused = Some(r),
                Stop::Deviated(why) => out.error = Some(why),
            }
            return Ok(());
        }
        service_commands(inst, sink)?;
        let chunk_end = if plan.on_bus {
            ((inst.time_s() / chunk + 1e-6).floor() + 1.0) * chunk
        } else {
            inst.time_s() + chunk
        };
        let next_t = timeline.next_t_s(plan).unwrap_or(duration).min(chunk_end).min(duration);
        // Always advance at least one step (a target within half a step rounds to now).
        let next_t = next_t.max(inst.time_s() + dt);
        if sensor_faults.is_empty() {
            inst.run_until(next_t, &mut Observing { inner: sink, observations: &mut out.observations })?;
        } else {
            let mut faulting = Faulting { inner: sink, state: &mut sensor_faults };
            inst.run_until(
                next_t,
                &mut Observing { inner: &mut faulting, observations: &mut out.observations },
            )?;
        }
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
    if !out.interrupted {
        // The events due at the very end (a fault that ends with the run, a last prompt).
        timeline.publish_events_due(plan, inst, sink, &to_step)?;
    }
    Ok(())
}

/// Why the timeline stopped the run.
enum Stop {
    /// The twin refused one of the protocol's own commands.
    Refused(RefusedCommand),
    /// The run does not follow its protocol (a resolved wait whose condition does not hold).
    Deviated(String),
}

/// The protocol's clock jumps: (start s, end s, offset s).
fn clock_jumps(plan: &RunPlan) -> Vec<(f64, f64, f64)> {
    let jumps = plan.schedule.faults.iter();
    jumps
        .filter_map(|f| match f.fault.kind {
            FaultKind::ClockJump { offset_s } => Some((f.start_s, f.end_s, offset_s)),
            _ => None,
        })
        .collect()
}

/// The protocol's link faults, for the bus.
fn link_faults(plan: &RunPlan) -> Vec<LinkFault> {
    let kind = |k: &FaultKind| match *k {
        FaultKind::LossOfSignal { queue } => Some(LinkFaultKind::LossOfSignal { queue }),
        FaultKind::BusDelay { delay_s } => Some(LinkFaultKind::Delay { delay_s }),
        _ => None,
    };
    let faults = plan.schedule.faults.iter();
    faults
        .filter_map(|f| Some(LinkFault { start_s: f.start_s, end_s: f.end_s, kind: kind(&f.fault.kind)? }))
        .collect()
}

/// The protocol's commands and events still to come, in timeline order.
struct Due {
    next_cmd: usize,
    next_event: usize,
    /// The run's own gravity profile, on which resolved waits are verified.
    gravity: Option<GravityTimeline>,
    /// The faults as `/diagnostics` reports them: (name, kind and target, active).
    faults: Vec<(String, String, bool)>,
}

impl Due {
    fn new(plan: &RunPlan) -> anyhow::Result<Self> {
        let waits = plan.schedule.events.iter().any(|e| e.condition.is_some());
        // Conditions are read on the profile, without the faults injected into it.
        let gravity = if waits { Some(plan.gravity.build(plan.config.seed)?) } else { None };
        let faults = plan
            .schedule
            .faults
            .iter()
            .map(|f| {
                (f.fault.name.clone(), format!("{} on {}", f.fault.kind.name(), f.fault.kind.target()), false)
            })
            .collect();
        Ok(Due { next_cmd: 0, next_event: 0, gravity, faults })
    }

    /// Hands the faults' state to `/diagnostics` (nothing for a protocol without faults).
    fn report_faults(&self, sink: &mut Fanout) {
        sink.set_faults((!self.faults.is_empty()).then(|| self.faults.clone()));
    }

    /// Simulated time of the next command or event (s).
    fn next_t_s(&self, plan: &RunPlan) -> Option<f64> {
        let c = plan.schedule.commands.get(self.next_cmd).map(|c| c.t_s);
        let e = plan.schedule.events.get(self.next_event).map(|e| e.t_s);
        match (c, e) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Applies every command and publishes every event due at the instrument's step, in
    /// timeline order (an event before a command of the same step); `Some` when the run must
    /// stop.
    fn apply_due(
        &mut self,
        plan: &RunPlan,
        inst: &mut Instrument,
        sink: &mut Fanout,
        to_step: &dyn Fn(f64) -> u64,
    ) -> anyhow::Result<Option<Stop>> {
        let (commands, events) = (&plan.schedule.commands, &plan.schedule.events);
        let now = inst.engine().step_index();
        loop {
            let cmd = commands.get(self.next_cmd).filter(|c| to_step(c.t_s) <= now);
            let ev = events.get(self.next_event).filter(|e| to_step(e.t_s) <= now);
            let command_first = match (cmd, ev) {
                (None, None) => return Ok(None),
                (Some(c), Some(e)) => c.step_index < e.step_index,
                (c, _) => c.is_some(),
            };
            if let (true, Some(c)) = (command_first, cmd) {
                self.next_cmd += 1;
                if let Err(r) = apply_scheduled(&plan.protocol, c, inst, sink)? {
                    return Ok(Some(Stop::Refused(r)));
                }
            } else if let Some(e) = ev {
                self.next_event += 1;
                if let Some(why) = self.unmet(e) {
                    return Ok(Some(Stop::Deviated(why)));
                }
                publish_event(e, inst.time_s(), sink)?;
                if let (TimelineEventKind::FaultStarted | TimelineEventKind::FaultEnded, Some(f)) =
                    (e.kind, self.faults.get_mut(e.step_index))
                {
                    f.2 = e.kind == TimelineEventKind::FaultStarted;
                    self.report_faults(sink);
                }
            }
        }
    }

    /// Publishes the events due at the instrument's step (not the commands: a command at the
    /// run's very end is not applied, as ever).
    fn publish_events_due(
        &mut self,
        plan: &RunPlan,
        inst: &Instrument,
        sink: &mut Fanout,
        to_step: &dyn Fn(f64) -> u64,
    ) -> anyhow::Result<()> {
        let now = inst.engine().step_index();
        while let Some(e) = plan.schedule.events.get(self.next_event).filter(|e| to_step(e.t_s) <= now) {
            self.next_event += 1;
            publish_event(e, inst.time_s(), sink)?;
        }
        Ok(())
    }

    /// Why a resolved wait's condition does not hold on the run's own gravity, if it does not.
    fn unmet(&self, e: &TimelineEvent) -> Option<String> {
        let (c, g) = (e.condition.as_ref()?, self.gravity.as_ref()?);
        (!condition_holds(c, g, e.t_s)).then(|| {
            format!(
                "the run does not follow its protocol: step '{}' was to end at t = {:.3} s when {} held, \
                 and on the run's gravity it does not",
                e.name,
                e.t_s,
                c.describe()
            )
        })
    }
}

/// Publishes a timeline event (recording and bus) at the instrument's time `t_s`.
fn publish_event(e: &TimelineEvent, t_s: f64, sink: &mut Fanout) -> anyhow::Result<()> {
    let kind = match e.kind {
        TimelineEventKind::WaitStarted => ProtocolEvent::STEP_STARTED,
        TimelineEventKind::WaitMet => ProtocolEvent::STEP_ENDED,
        TimelineEventKind::WaitTimedOut => ProtocolEvent::WAIT_TIMED_OUT,
        TimelineEventKind::Prompt => ProtocolEvent::PROMPT,
        TimelineEventKind::FaultStarted => ProtocolEvent::FAULT_STARTED,
        TimelineEventKind::FaultEnded => ProtocolEvent::FAULT_ENDED,
    };
    sink.protocol_event(&ProtocolEventOut {
        t_s,
        kind,
        step_index: u32::try_from(e.step_index).unwrap_or(u32::MAX),
        step_name: e.name.clone(),
        text: e.text.clone(),
    })
}
