//! The timeline as a time-ordered list of drive commands, and the geometry rule every
//! command must keep over its whole ramp (PHYSICS.md §2.3: L + 2A within the vessel; the
//! pistons never closer than two grain diameters, 4 R_max, as
//! [`SimConfig::validate`](granular::SimConfig::validate) requires of the preset). The
//! gap rule is the drive's: it holds whatever the phases (L − A_bottom − A_top ≥ 4 R_max, with
//! each A the largest the ramp passes through), so pistons in phase get no more room.
//!
//! The pistons start at rest (amplitude 0 at the preset's frequency and phases; the run sets
//! them so with [`start_at_rest`](crate::instrument::drive::start_at_rest), no command
//! needed). The engine's [`SimConfig`] keeps the preset's *nominal* drive, which sets k_n
//! (the overlap rule's 2Aω) and, for the whole-box Falcon cell, the neighbour grid's sweep.
//!
//! Every command is also validated by the drive itself ([`drive::validate`]) against a model
//! of the two drives that follows the timeline exactly as the run's drives will: the motor
//! envelope, the shortest and longest ramp, the queue of ramps. What the run would refuse, the
//! schedule refuses first, naming the step and the field. A `ramp_s = 0` step gets the ramp
//! the drive gives it (the shortest within the envelope), and the schedule carries that ramp.

use serde::{Deserialize, Serialize};

use super::faults::ScheduledFault;
use super::types::{Condition, OnTimeout, PistonSel, StepAction, TimelineStep};
use crate::instrument::drive::{self, CellLimits, CommandField, DriveCommand, MotorEnvelope};
use granular::model::contact::reference_speed_mps;
use granular::{AccelerationField, CellMotion, DriveSetting, PistonDrive, SimConfig};

/// Simulated time between two evaluations of a `wait_until` condition (s): the conditions are
/// looked at on the whole milliseconds of simulated time, the grid on which commands from the
/// bus take effect too, so a wait ends on a millisecond.
pub const CONDITION_GRID_S: f64 = 1e-3;

/// What a protocol event of the timeline (other than a drive command) says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TimelineEventKind {
    /// A `wait_until` started (protocol event `STEP_STARTED`).
    WaitStarted,
    /// A `wait_until`'s condition held (`STEP_ENDED`).
    WaitMet,
    /// A `wait_until` timed out and the timeline went on (`WAIT_TIMED_OUT`).
    WaitTimedOut,
    /// An operator prompt (`PROMPT`).
    Prompt,
    /// A fault began (`FAULT_STARTED`; `step_index` is the fault's index in `[[faults]]`).
    FaultStarted,
    /// A fault ended (`FAULT_ENDED`).
    FaultEnded,
}

/// A protocol event the run publishes at `t_s` (`<ns>/protocol/events`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimelineEvent {
    /// Simulated time (s).
    pub t_s: f64,
    /// What happened.
    pub kind: TimelineEventKind,
    /// Zero-based index of the expanded step.
    pub step_index: usize,
    /// The step's name.
    pub name: String,
    /// The event in words (a prompt's text).
    pub text: String,
    /// For [`TimelineEventKind::WaitMet`]: the condition the run verifies at `t_s`.
    pub condition: Option<Condition>,
}

/// A drive command drawn from a drive plan (timeline) at simulated time `t_s`; fields as
/// the ICD's `DriveCommand`, SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduledCommand {
    /// Simulated time at which the command takes effect (s).
    pub t_s: f64,
    /// Piston(s) addressed.
    pub piston: PistonSel,
    /// Target amplitude (m); 0 stops the piston(s).
    pub amplitude_m: f64,
    /// Target frequency (Hz), common to both pistons.
    pub frequency_hz: f64,
    /// Target phase of the addressed piston(s) (rad); `None` keeps the current phase.
    pub phase_rad: Option<f64>,
    /// Ramp duration (s), as the drive takes it: the step's `ramp_s`, or for `ramp_s = 0`
    /// the shortest ramp within the motor envelope (0 if the command changes nothing).
    pub ramp_s: f64,
    /// The step's `ramp_s` as written (s).
    pub requested_ramp_s: f64,
    /// Command id: 1, 2, … in order.
    pub id: u32,
    /// Zero-based index of the timeline step that issued it (in the expanded timeline:
    /// repeat blocks unrolled).
    pub step_index: usize,
    /// Where that step is in the file: `timeline[2]`, or `timeline[3].steps[1]` in a repeat
    /// block.
    pub step_path: String,
}

/// When a timeline step starts and ends (equal for commands; a wait lasts its duration).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepTiming {
    /// Zero-based step index.
    pub index: usize,
    /// Step name (its label, or a description).
    pub name: String,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

/// The expanded timeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Commands in time order (ties in timeline order).
    pub commands: Vec<ScheduledCommand>,
    /// The other protocol events (prompts, waits for a condition, faults), in time order.
    pub events: Vec<TimelineEvent>,
    /// The faults, with their windows for this run.
    pub faults: Vec<ScheduledFault>,
    /// Start and end of every step.
    pub steps: Vec<StepTiming>,
    /// End of the timeline: the sum of its waits (s).
    pub timeline_end_s: f64,
}

/// A drive faster than this multiple of the preset's reference speed 2Aω is refused: k_n
/// is set so that a head-on impact at 2Aω overlaps 1 % of R; overlaps grow with speed, and
/// at 5× they reach 5 % of R (the engine also stops a run at 10× as a runaway).
pub const MAX_DRIVE_SPEED_RATIO: f64 = 5.0;

/// Why a step cannot be scheduled: the field of the step and the reason.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StepFault {
    pub step: usize,
    pub field: &'static str,
    pub message: String,
}

/// The nominal geometry and drive, from the preset's validated [`SimConfig`].
struct Geometry {
    motion: CellMotion,
    gap_m: f64,
    half_height_m: f64,
    nominal: [DriveSetting; 2],
    v_ref_mps: f64,
}

impl Geometry {
    fn of(cfg: &SimConfig) -> Self {
        let c = &cfg.cell;
        let set = |p: &granular::PistonConfig| DriveSetting {
            amplitude_m: p.amplitude_m,
            frequency_hz: c.frequency_hz,
            phase_rad: p.phase_rad,
        };
        Geometry {
            motion: c.motion,
            gap_m: c.piston_gap_m,
            half_height_m: c.vessel_height_m / 2.0,
            nominal: [set(&c.bottom), set(&c.top)],
            v_ref_mps: reference_speed_mps(cfg),
        }
    }
}

/// Both drives as the engine will run them, and what the drive checks commands against.
struct Drives<'e> {
    d: [PistonDrive; 2],
    frequency_hz: f64,
    limits: CellLimits,
    envelope: &'e MotorEnvelope,
}

/// Expands `timeline` against the nominal configuration `cfg` (already validated), checking
/// each command against the geometry over its ramp and against the drive's own validation
/// with `envelope`; `gravity` is the run's field, on which `wait_until` conditions on gravity
/// are resolved (it is a pure function of the seed and time).
pub(crate) fn expand(
    timeline: &[TimelineStep],
    cfg: &SimConfig,
    envelope: &MotorEnvelope,
    gravity: Option<&dyn AccelerationField>,
) -> Result<Schedule, StepFault> {
    let g = Geometry::of(cfg);
    let f0 = cfg.cell.frequency_hz;
    let rest = |k: usize| DriveSetting { amplitude_m: 0.0, ..g.nominal[k] };
    let mut drives = Drives {
        d: [PistonDrive::new(-g.gap_m / 2.0, rest(0)), PistonDrive::new(g.gap_m / 2.0, rest(1))],
        frequency_hz: f0,
        limits: CellLimits::of(cfg),
        envelope,
    };
    let mut commands = Vec::new();
    let mut events = Vec::new();
    let mut steps = Vec::with_capacity(timeline.len());
    let mut t = 0.0_f64;

    for (i, step) in timeline.iter().enumerate() {
        if let Some(at) = step.at_s {
            if at < t - 1e-9 {
                return Err(StepFault {
                    step: i,
                    field: "at_s",
                    message: format!(
                        "the timeline is already at t = {t} s when this step comes (at_s = {at} s)"
                    ),
                });
            }
            t = at;
        }
        let start = t;
        let (piston, amplitude_m, frequency_hz, phase_rad, ramp_s) = match &step.action {
            StepAction::Wait { duration_s } => {
                t += duration_s;
                steps.push(StepTiming { index: i, name: step.name(), start_s: start, end_s: t });
                continue;
            }
            StepAction::Prompt { text } => {
                let event = event(t, TimelineEventKind::Prompt, i, step, text.clone());
                events.push(event);
                steps.push(StepTiming { index: i, name: step.name(), start_s: start, end_s: t });
                continue;
            }
            StepAction::WaitUntil { condition, timeout_s, on_timeout } => {
                t = wait_until(i, step, (condition, *timeout_s, *on_timeout), t, gravity, &mut events)?;
                steps.push(StepTiming { index: i, name: step.name(), start_s: start, end_s: t });
                continue;
            }
            StepAction::Drive { piston, amplitude_m, frequency_hz, phase_rad, ramp_s } => {
                (*piston, *amplitude_m, *frequency_hz, *phase_rad, *ramp_s)
            }
            StepAction::StopDrive { piston, ramp_s } => (*piston, Some(0.0), None, None, *ramp_s),
        };
        let f = frequency_hz.unwrap_or(drives.frequency_hz);
        let targets = targets(&g, &drives, piston, amplitude_m, f, phase_rad);
        // The motor's own limits first (a 150 Hz step is beyond the motor, whatever the cell),
        // then the protocol's rules, then the drive's full validation.
        for k in [0, 1] {
            let probe = DriveCommand {
                id: 0,
                piston,
                amplitude_m: targets[k].amplitude_m,
                frequency_hz: f,
                phase_rad,
                ramp_s,
            };
            drive::check_numbers(&probe, envelope).map_err(|e| StepFault {
                step: i,
                field: step_field(
                    e.field,
                    Given { amplitude: amplitude_m.is_some(), frequency: frequency_hz.is_some() },
                ),
                message: format!("the drive would refuse this command: {e}"),
            })?;
        }
        check_targets(&g, i, piston, &targets, f, amplitude_m.is_some())?;
        let given = Given { amplitude: amplitude_m.is_some(), frequency: frequency_hz.is_some() };
        let request =
            Request { t_s: t, piston, f, phase_rad, ramp_s, step: i, path: step.path.clone(), given };
        push_commands(&mut commands, &mut drives, &request, &targets)?;
        drives.frequency_hz = f;
        steps.push(StepTiming { index: i, name: step.name(), start_s: start, end_s: t });
    }
    Ok(Schedule { commands, events, faults: Vec::new(), steps, timeline_end_s: t })
}

impl Schedule {
    /// Adds a start and an end event for each fault, and keeps the events in time order (a
    /// fault's events after the timeline's own at the same time).
    pub(crate) fn add_fault_events(&mut self) {
        for f in &self.faults {
            let what = format!("{} on {}", f.fault.kind.name(), f.fault.kind.target());
            for (t_s, kind, text) in [
                (
                    f.start_s,
                    TimelineEventKind::FaultStarted,
                    format!("fault injected: {what}, for {} s", f.fault.duration_s),
                ),
                (f.end_s, TimelineEventKind::FaultEnded, format!("fault cleared: {what}")),
            ] {
                self.events.push(TimelineEvent {
                    t_s,
                    kind,
                    step_index: f.index,
                    name: f.fault.name.clone(),
                    text,
                    condition: None,
                });
            }
        }
        self.events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    }
}

fn event(t_s: f64, kind: TimelineEventKind, i: usize, step: &TimelineStep, text: String) -> TimelineEvent {
    TimelineEvent { t_s, kind, step_index: i, name: step.name(), text, condition: None }
}

/// Step `i`, a `wait_until` from `t_s`: its events, and when the timeline goes on.
fn wait_until(
    i: usize,
    step: &TimelineStep,
    (condition, timeout_s, on_timeout): (&Condition, f64, OnTimeout),
    t_s: f64,
    gravity: Option<&dyn AccelerationField>,
    events: &mut Vec<TimelineEvent>,
) -> Result<f64, StepFault> {
    let what = condition.describe();
    let text = format!("waiting until {what}, at most {timeout_s} s");
    events.push(event(t_s, TimelineEventKind::WaitStarted, i, step, text));
    let met = match condition {
        Condition::GravityBelow { threshold_mps2, hold_s } => {
            let g = gravity.ok_or_else(|| StepFault {
                step: i,
                field: "condition",
                message: "a condition on gravity needs the run's gravity profile".into(),
            })?;
            gravity_below(g, *threshold_mps2, *hold_s, t_s, timeout_s)
        }
    };
    match (met, on_timeout) {
        (Some(t_met), _) => {
            let text = format!("{what} held at t = {t_met:.3} s, {:.3} s after the wait began", t_met - t_s);
            events.push(TimelineEvent {
                condition: Some(*condition),
                ..event(t_met, TimelineEventKind::WaitMet, i, step, text)
            });
            Ok(t_met)
        }
        (None, OnTimeout::Continue) => {
            let t_end = t_s + timeout_s;
            let text = format!("{what} did not hold within {timeout_s} s: the timeline goes on (on_timeout = continue)");
            events.push(event(t_end, TimelineEventKind::WaitTimedOut, i, step, text));
            Ok(t_end)
        }
        (None, OnTimeout::Fail) => Err(StepFault {
            step: i,
            field: "timeout_s",
            message: format!(
                "{what} never holds between t = {t_s:.3} s and t = {:.3} s (on_timeout = \"fail\"): the run \
                 would time out here; lengthen timeout_s, change the condition, or give on_timeout = \"continue\"",
                t_s + timeout_s
            ),
        }),
    }
}

/// The first time on the [`CONDITION_GRID_S`] grid, from `start_s` to `start_s + timeout_s`,
/// at which |g| has been below `threshold_mps2` on every grid point of the last `hold_s`
/// (counted from `start_s`); `None` if there is none.
pub fn gravity_below(
    g: &dyn AccelerationField,
    threshold_mps2: f64,
    hold_s: f64,
    start_s: f64,
    timeout_s: f64,
) -> Option<f64> {
    let first = (start_s / CONDITION_GRID_S - 1e-6).ceil() as i64;
    let last = ((start_s + timeout_s) / CONDITION_GRID_S + 1e-6).floor() as i64;
    let need = (hold_s / CONDITION_GRID_S).round() as i64;
    let mut below_since: Option<i64> = None;
    for k in first..=last {
        let t = k as f64 * CONDITION_GRID_S;
        if g.acceleration_mps2(t).norm() < threshold_mps2 {
            let since = *below_since.get_or_insert(k);
            if k - since >= need {
                return Some(t);
            }
        } else {
            below_since = None;
        }
    }
    None
}

/// Whether the gravity condition `c` holds at `t_s` on `g` (the run's check of a resolved
/// wait): |g| below the threshold on every grid point of the `hold_s` before it.
pub fn condition_holds(c: &Condition, g: &dyn AccelerationField, t_s: f64) -> bool {
    match c {
        Condition::GravityBelow { threshold_mps2, hold_s } => {
            let k = (t_s / CONDITION_GRID_S).round() as i64;
            let need = (hold_s / CONDITION_GRID_S).round() as i64;
            (k - need..=k).all(|j| g.acceleration_mps2(j as f64 * CONDITION_GRID_S).norm() < *threshold_mps2)
        }
    }
}

/// Target settings [bottom, top] after a command (unaddressed pistons keep theirs).
fn targets(
    g: &Geometry,
    drives: &Drives,
    piston: PistonSel,
    amplitude_m: Option<f64>,
    f: f64,
    phase_rad: Option<f64>,
) -> [DriveSetting; 2] {
    let addressed = [piston.has_bottom(), piston.has_top()];
    let mut out = [drives.d[0].target(), drives.d[1].target()];
    for k in 0..2 {
        out[k].frequency_hz = f;
        if addressed[k] {
            // Omitted: keep a running drive's amplitude; (re)start a piston at rest at its
            // nominal amplitude.
            let current = out[k].amplitude_m;
            let default = if current > 0.0 { current } else { g.nominal[k].amplitude_m };
            out[k].amplitude_m = amplitude_m.unwrap_or(default);
            if let Some(p) = phase_rad {
                out[k].phase_rad = p;
            }
        }
    }
    out
}

fn check_targets(
    g: &Geometry,
    step: usize,
    piston: PistonSel,
    t: &[DriveSetting; 2],
    f: f64,
    amplitude_given: bool,
) -> Result<(), StepFault> {
    let amp_field = if amplitude_given { "amplitude_mm" } else { "action" };
    let fault = |field: &'static str, message: String| Err(StepFault { step, field, message });
    match g.motion {
        CellMotion::WholeBox => {
            if piston != PistonSel::Both {
                return fault(
                    "piston",
                    "the whole-box cell (falcon_replica) moves as one body: address piston = \"both\"".into(),
                );
            }
            let a_nom = g.nominal[0].amplitude_m;
            if t[0].amplitude_m > a_nom + 1e-12 {
                return fault(
                    amp_field,
                    format!(
                        "A = {:.3} mm exceeds the whole-box cell's nominal amplitude {:.3} mm, which \
                         sizes the engine's neighbour grid: raise cell.amplitude (not a parameter of \
                         this preset) or drive less",
                        t[0].amplitude_m * 1e3,
                        a_nom * 1e3
                    ),
                );
            }
        }
        CellMotion::OpposedPistons => {
            for (k, name) in [(0, "bottom"), (1, "top")] {
                let reach = g.gap_m / 2.0 + t[k].amplitude_m;
                if reach > g.half_height_m + 1e-12 {
                    return fault(
                        amp_field,
                        format!(
                            "the {name} piston would leave the vessel: L/2 + A = {:.3} mm > {:.3} mm \
                             (L + 2A must stay within the {:.1} mm vessel)",
                            reach * 1e3,
                            g.half_height_m * 1e3,
                            2.0 * g.half_height_m * 1e3
                        ),
                    );
                }
            }
        }
    }
    let a_max = t[0].amplitude_m.max(t[1].amplitude_m);
    let speed = 2.0 * a_max * 2.0 * std::f64::consts::PI * f;
    if speed > MAX_DRIVE_SPEED_RATIO * g.v_ref_mps * (1.0 + 1e-12) {
        return fault(
            if amplitude_given { "amplitude_mm" } else { "frequency_hz" },
            format!(
                "2Aω = {speed:.3} m/s is more than {MAX_DRIVE_SPEED_RATIO}× the cell's nominal 2Aω = {:.3} m/s, \
                 from which the contact stiffness is set (overlaps would exceed {MAX_DRIVE_SPEED_RATIO} % of R): \
                 raise the cell's nominal amplitude or frequency instead",
                g.v_ref_mps
            ),
        );
    }
    Ok(())
}

/// Which of the step's optional fields the file gives.
#[derive(Clone, Copy)]
struct Given {
    amplitude: bool,
    frequency: bool,
}

/// What a drive or stop step asks of the drive.
struct Request {
    t_s: f64,
    piston: PistonSel,
    f: f64,
    phase_rad: Option<f64>,
    ramp_s: f64,
    step: usize,
    path: String,
    given: Given,
}

/// The step as drive commands (one, or for `both` with different amplitudes one per piston),
/// each validated and applied by the drive's own rules on the model of the drives.
fn push_commands(
    commands: &mut Vec<ScheduledCommand>,
    drives: &mut Drives,
    r: &Request,
    targets: &[DriveSetting; 2],
) -> Result<(), StepFault> {
    let split = r.piston == PistonSel::Both && targets[0].amplitude_m != targets[1].amplitude_m;
    let parts: &[(PistonSel, usize)] = match r.piston {
        PistonSel::Both if split => &[(PistonSel::Bottom, 0), (PistonSel::Top, 1)],
        PistonSel::Both | PistonSel::Bottom => &[(r.piston, 0)],
        PistonSel::Top => &[(r.piston, 1)],
    };
    if split && r.f != drives.frequency_hz {
        return Err(StepFault {
            step: r.step,
            field: "frequency_hz",
            message: format!(
                "this step gives the pistons different amplitudes ({:.3} and {:.3} mm), which takes \
                 one command per piston, and changes the common frequency: the second command would \
                 queue behind the first one's frequency ramp. Change the frequency in a step of its own",
                targets[0].amplitude_m * 1e3,
                targets[1].amplitude_m * 1e3
            ),
        });
    }
    for &(piston, k) in parts {
        let id = u32::try_from(commands.len() + 1).unwrap_or(u32::MAX);
        let cmd = DriveCommand {
            id,
            piston,
            amplitude_m: targets[k].amplitude_m,
            frequency_hz: r.f,
            phase_rad: r.phase_rad,
            ramp_s: r.ramp_s,
        };
        let [bottom, top] = &mut drives.d;
        let accepted =
            drive::validate(&cmd, &drives.limits, bottom, top, r.t_s, drives.envelope).map_err(|e| {
                StepFault {
                    step: r.step,
                    field: step_field(e.field, r.given),
                    message: format!("the drive would refuse this command: {e}"),
                }
            })?;
        drive::execute(&accepted, r.t_s, bottom, top);
        commands.push(ScheduledCommand {
            t_s: r.t_s,
            piston,
            amplitude_m: cmd.amplitude_m,
            frequency_hz: r.f,
            phase_rad: r.phase_rad,
            ramp_s: accepted.ramp_s,
            requested_ramp_s: r.ramp_s,
            id,
            step_index: r.step,
            step_path: r.path.clone(),
        });
    }
    Ok(())
}

/// The step's field (as written in the file) that a drive refusal is about.
fn step_field(field: CommandField, given: Given) -> &'static str {
    match field {
        CommandField::Piston => "piston",
        CommandField::Amplitude if given.amplitude => "amplitude_mm",
        // A = the running amplitude, beyond the envelope at the new frequency.
        CommandField::Amplitude if given.frequency => "frequency_hz",
        CommandField::Amplitude | CommandField::Queue => "action",
        CommandField::Frequency => "frequency_hz",
        CommandField::Phase => "phase_deg",
        CommandField::Ramp => "ramp_s",
    }
}
