//! The protocol run's command path, shared by `sim_node run` and its tests: a protocol's own
//! drive commands applied to the instrument, and what happens when the twin refuses one.

use std::fmt;

use anyhow::Result;
use msgs::spacegrains_msgs::ProtocolEvent;

use crate::bus::Fanout;
use crate::instrument::drive::DriveCommand;
use crate::instrument::Instrument;
use crate::protocol::{Protocol, Schedule, ScheduledCommand, TimelineEventKind};
use crate::record::ProtocolEventOut;

/// One of the protocol's own commands that the twin refused: the run does not follow its
/// protocol from there, so it stops and fails.
#[derive(Clone, Debug, PartialEq)]
pub struct RefusedCommand {
    /// Command id.
    pub id: u32,
    /// Zero-based timeline step that issued it (repeat blocks unrolled).
    pub step_index: usize,
    /// Where that step is in the file (`timeline[2]`, `timeline[3].steps[1]`).
    pub step_path: String,
    /// The step's name.
    pub step_name: String,
    /// Where the step is in the protocol file (`file:line:column`).
    pub location: String,
    /// Simulated time of the refusal (s).
    pub t_s: f64,
    /// The drive's reason (the ack's).
    pub reason: String,
}

impl fmt::Display for RefusedCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the twin refused the protocol's command {} ({} '{}', {}) at t = {:.6} s: {}",
            self.id, self.step_path, self.step_name, self.location, self.t_s, self.reason
        )
    }
}

/// A scheduled drive command in words (the `check` listing and the protocol events).
pub fn describe_command(c: &ScheduledCommand) -> String {
    let ramp = if c.requested_ramp_s == 0.0 && c.ramp_s > 0.0 {
        format!("ramp {} s (ramp_s = 0: the shortest within the motor envelope)", c.ramp_s)
    } else {
        format!("ramp {} s", c.ramp_s)
    };
    format!(
        "t = {:.3} s  command {} ({}): drive {} A = {} m, f = {} Hz, {ramp}",
        c.t_s,
        c.id,
        c.step_path,
        c.piston.name(),
        c.amplitude_m,
        c.frequency_hz
    )
}

/// The schedule in words, in time order (ties in timeline order): each command as
/// [`describe_command`] gives it, and each prompt and wait (`check` prints them).
pub fn describe_timeline(schedule: &Schedule) -> Vec<String> {
    let commands = schedule.commands.iter().map(|c| (c.t_s, c.step_index, 1, describe_command(c)));
    let events = schedule.events.iter().map(|e| {
        let what = match e.kind {
            TimelineEventKind::Prompt => "prompt",
            TimelineEventKind::WaitStarted => "wait",
            TimelineEventKind::WaitMet => "condition held",
            TimelineEventKind::WaitTimedOut => "timed out",
            TimelineEventKind::FaultStarted => "fault",
            TimelineEventKind::FaultEnded => "fault cleared",
        };
        (e.t_s, e.step_index, 0, format!("t = {:.3} s  {what} ({}): {}", e.t_s, e.name, e.text))
    });
    let mut all: Vec<(f64, usize, u8, String)> = commands.chain(events).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    all.into_iter().map(|(.., line)| line).collect()
}

/// Applies one of `proto`'s scheduled commands now: the ack and a protocol event go to
/// `sink`. `Ok(Err(_))` when the twin refused it; `Err` when the sink failed.
pub fn apply_scheduled(
    proto: &Protocol,
    c: &ScheduledCommand,
    inst: &mut Instrument,
    sink: &mut Fanout,
) -> Result<Result<(), RefusedCommand>> {
    let cmd = DriveCommand {
        id: c.id,
        piston: c.piston,
        amplitude_m: c.amplitude_m,
        frequency_hz: c.frequency_hz,
        phase_rad: c.phase_rad,
        ramp_s: c.ramp_s,
    };
    let ack = inst.command(&cmd, sink)?;
    sink.protocol_event(&ProtocolEventOut {
        t_s: inst.time_s(),
        kind: ProtocolEvent::STEP_STARTED,
        step_index: u32::try_from(c.step_index).unwrap_or(u32::MAX),
        step_name: format!("command {}", c.id),
        text: describe_command(c),
    })?;
    if ack.accepted {
        return Ok(Ok(()));
    }
    Ok(Err(RefusedCommand {
        id: c.id,
        step_index: c.step_index,
        step_path: c.step_path.clone(),
        step_name: proto.timeline().get(c.step_index).map(|s| s.name()).unwrap_or_default(),
        location: proto.locate(&c.step_path).to_string(),
        t_s: inst.time_s(),
        reason: ack.reason,
    }))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use msgs::spacegrains_msgs::{CommandAck as WireAck, DriveCommand as WireCommand};

    use super::*;
    use crate::bus::service_commands;
    use crate::bus::tests::{on_topic, setup};

    #[test]
    fn a_protocol_command_the_twin_refuses_is_reported_with_its_step_and_line() {
        // Sixteen 30 s ramps from the bus fill the drive's queue; the protocol's own command
        // that follows is refused by the drive, and the run learns it with the step and line.
        let (mut inst, mut fan, seen, path) = setup("refused");
        let long = |id: u32, a: f64| {
            msgs::encode_cdr(&WireCommand {
                id,
                piston: 2,
                amplitude_m: a,
                frequency_hz: 10.0,
                phase_rad: f64::NAN,
                ramp_s: 30.0,
            })
            .unwrap()
        };
        seen.lock().unwrap().inbox =
            (0..16).map(|k| on_topic(long(100 + k, 0.001 * f64::from(1 + k % 2)))).collect();
        assert_eq!(service_commands(&mut inst, &mut fan).unwrap(), 16);
        let text = "name = \"t\"\n[cell]\npreset = \"space_grains_main\"\ngrains = 1\n\n\
                    [[timeline]]\naction = \"drive\"\nlabel = \"ramp up\"\namplitude_mm = 3\nramp_s = 0.5\n\n\
                    [[timeline]]\naction = \"wait\"\nduration_s = 1\n";
        let proto = crate::protocol::Protocol::from_toml_str(text, "t.toml").unwrap();
        let c = &proto.schedule().commands[0];
        let refused = apply_scheduled(&proto, c, &mut inst, &mut fan).unwrap().unwrap_err();
        assert_eq!((refused.id, refused.step_index, refused.step_name.as_str()), (1, 0, "ramp up"));
        assert_eq!(refused.location, "t.toml:6:1");
        assert!(refused.reason.contains("16 ramps are already queued"), "{refused}");
        assert!(refused.to_string().contains("timeline[0] 'ramp up', t.toml:6:1"), "{refused}");
        // The ack went out with the refusal.
        let s = seen.lock().unwrap();
        let last: WireAck =
            msgs::decode_cdr(&s.published.iter().rev().find(|(t, _)| t.ends_with("drive/ack")).unwrap().1)
                .unwrap();
        assert!(last.id == 1 && !last.accepted, "{last:?}");
        drop(s);
        let _ = std::fs::remove_file(path);
    }
}
