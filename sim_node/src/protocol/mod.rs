//! Experiment protocols: a TOML file that says which cell to load, what gravity it sees,
//! how the pistons are driven and when, what to record, and what the run should show.
//! The format reference, with a complete annotated example, is `docs/protocols.md`; the
//! shipped protocols are in `recordings/protocols/`.
//!
//! A protocol is checked once, when it is read ([`Protocol::from_toml_str`],
//! [`Protocol::load`]); what comes out holds SI values only and cannot ask the impossible:
//!
//! * a malformed file (TOML syntax, a misspelled key, a value of the wrong type, a field
//!   the chosen preset / action / check kind does not take) is a
//!   [`ProtocolError::Malformed`] naming the line, the column and the field path;
//! * a well-formed protocol that cannot run (negative or NaN values, more grains than fit,
//!   a drive that makes the pistons meet or leave the 60 mm vessel at any point of its
//!   ramp, a check window outside the run, an unknown wall, an empty timeline) is a
//!   [`ProtocolError::Refused`] naming the field path and, where it is in the file, its line.
//!
//! | module | what |
//! |---|---|
//! | [`error`] | [`ProtocolError`], [`Location`] |
//! | [`types`] | the checked parts: steps, checks, recording and engine options |
//! | [`schedule`] | the timeline as time-ordered [`ScheduledCommand`]s; the geometry rule over ramps |
//! | [`checks`] | [`Observation`], [`evaluate`], [`CheckOutcome`] |
//! | `raw`, `build`, `spans` (private) | the file as written; raw → checked; field path ↔ line |
//!
//! Units: millimetres, degrees, seconds and hertz in the file; metres, radians, seconds and
//! hertz inside, converted once in `build`.
//!
//! The `[gravity]` table is read into the gravity module's typed profile
//! ([`Protocol::gravity_settings`]) when the protocol is read; the table itself stays
//! available ([`Protocol::gravity`]). The run builds the profile (which validates its values);
//! [`Protocol::refusal`] gives those errors the file's line.

#![warn(missing_docs)]

pub mod checks;
pub mod error;
pub mod faults;
pub mod schedule;
pub mod types;

mod build;
mod raw;
mod spans;
mod steps;

#[cfg(test)]
mod tests;

use std::fmt;
use std::path::Path;

pub use build::GRAVITY_PROFILES;
pub use checks::{evaluate, CheckOutcome, Observation};
pub use error::{Location, ProtocolError, MAX_SHOWN_CHARS};
pub use schedule::{
    Schedule, ScheduledCommand, StepTiming, TimelineEvent, TimelineEventKind, CONDITION_GRID_S,
    MAX_DRIVE_SPEED_RATIO,
};
pub use steps::{MAX_EXPANDED_STEPS, MAX_REPEAT_DEPTH, MAX_WAIT_S};
pub use types::{
    Check, CheckKind, CompartmentState, Condition, EngineSettings, KsExpectation, MaterialOverrides,
    OnTimeout, PistonSel, RecordingOptions, RegimeExpectation, StepAction, TimelineStep,
};

use crate::instrument::drive::MotorEnvelope;
use crate::instrument::gravity::GravityProfile;
use crate::mission::MissionEpoch;
use build::Origin;
use granular::{CellPreset, Fidelity, SimConfig};
use spans::guess_field_at_line;

/// A checked experiment protocol (SI units inside). Built only by
/// [`Protocol::from_toml_str`] or [`Protocol::load`].
#[derive(Clone)]
pub struct Protocol {
    name: String,
    description: String,
    seed: u64,
    duration_s: f64,
    epoch: Option<MissionEpoch>,
    cell: CellPreset,
    material: MaterialOverrides,
    engine: EngineSettings,
    gravity: toml::Table,
    gravity_settings: GravityProfile,
    recording: RecordingOptions,
    timeline: Vec<TimelineStep>,
    checks: Vec<Check>,
    faults: Vec<faults::Fault>,
    schedule: Schedule,
    envelope: MotorEnvelope,
    origin: Origin,
}

impl fmt::Debug for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Protocol")
            .field("source", &self.origin.file)
            .field("name", &self.name)
            .field("seed", &self.seed)
            .field("duration_s", &self.duration_s)
            .field("epoch", &self.epoch)
            .field("cell", &self.cell)
            .field("material", &self.material)
            .field("engine", &self.engine)
            .field("gravity", &self.gravity)
            .field("recording", &self.recording)
            .field("timeline", &self.timeline)
            .field("checks", &self.checks)
            .field("faults", &self.faults)
            .finish()
    }
}

/// Largest protocol file read (bytes): the shipped ones are a few kB.
pub const MAX_PROTOCOL_BYTES: u64 = 1 << 20;

impl Protocol {
    /// Parses and checks a protocol; `source_name` (a path, or any name) is used in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Protocol, ProtocolError> {
        let origin = Origin::new(source_name, text);
        let raw: raw::RawProtocol = toml::from_str(text).map_err(|e| parse_error(&origin, &e))?;
        build::build(raw, origin)
    }

    /// Reads, parses and checks a protocol file.
    pub fn load(path: impl AsRef<Path>) -> Result<Protocol, ProtocolError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let read = |source| ProtocolError::Read { path: name.clone(), source };
        let size = std::fs::metadata(path).map_err(read)?.len();
        let at = || Location { file: name.clone(), line: None, column: None };
        if size > MAX_PROTOCOL_BYTES {
            return Err(ProtocolError::Malformed {
                at: at(),
                field: "(document)".into(),
                message: format!("{size} bytes: a protocol is at most {MAX_PROTOCOL_BYTES} bytes"),
            });
        }
        let bytes = std::fs::read(path).map_err(read)?;
        let text = String::from_utf8(bytes).map_err(|e| {
            let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
            let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
            let column = good.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
            let byte = e.as_bytes()[good.len()];
            ProtocolError::Malformed {
                at: Location { file: name.clone(), line: Some(line), column: Some(column) },
                field: "(document)".into(),
                message: format!(
                    "not UTF-8 text: byte 0x{byte:02x} here is not valid UTF-8 (save the file as UTF-8)"
                ),
            }
        })?;
        Self::from_toml_str(&text, &name)
    }

    /// The engine configuration: the preset at its nominal drive, with the protocol's
    /// material, integrator and damping calibration, at `fidelity_override` (else the
    /// protocol's fidelity) and `seed_override` (else the protocol's seed), validated.
    /// The run sets the drives at rest ([`start_at_rest`](crate::instrument::drive::start_at_rest))
    /// and applies [`Protocol::schedule`].
    pub fn sim_config(
        &self,
        fidelity_override: Option<Fidelity>,
        seed_override: Option<u64>,
    ) -> Result<SimConfig, ProtocolError> {
        let fidelity = fidelity_override.unwrap_or(self.engine.fidelity);
        let cfg = build::nominal_config(
            &self.origin,
            &self.cell,
            &self.material,
            &self.engine,
            fidelity,
            seed_override.unwrap_or(self.seed),
        )?;
        build::check_rates(&self.origin, &self.recording, &cfg, fidelity)?;
        Ok(cfg)
    }

    /// The timeline expanded to drive commands (already checked against the geometry and
    /// validated by the drive, with [`Protocol::motor_envelope`]) and its other events, for a
    /// run with the protocol's own seed.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The schedule of a run with `seed`: the same as [`Protocol::schedule`] unless a
    /// `wait_until` on gravity depends on the seed's g-jitter, which then is resolved again (and
    /// refused, naming the step, if the run would now time out, or outlast `duration_s`).
    pub fn schedule_for_seed(&self, seed: u64) -> Result<Schedule, ProtocolError> {
        let field =
            build::condition_field(&self.origin, &self.timeline, &self.faults, &self.gravity_settings, seed)?;
        if seed == self.seed || field.is_none() {
            return Ok(self.schedule.clone());
        }
        let cfg = build::nominal_config(
            &self.origin,
            &self.cell,
            &self.material,
            &self.engine,
            self.engine.fidelity,
            seed,
        )?;
        let mut schedule =
            build::expand_schedule(&self.origin, &self.timeline, &cfg, &self.envelope, field.as_ref())?;
        if schedule.timeline_end_s > self.duration_s + 1e-9 {
            return Err(self.refusal(
                "duration_s",
                format!(
                    "with seed {seed} the timeline runs to t = {} s, beyond the protocol's {} s",
                    schedule.timeline_end_s, self.duration_s
                ),
            ));
        }
        build::attach_faults(&self.origin, &mut schedule, &self.faults, field.as_ref(), self.duration_s)?;
        Ok(schedule)
    }

    /// The motor envelope the schedule was validated against: the one the run's drive must
    /// use, so that the run accepts every command `check` accepted.
    pub fn motor_envelope(&self) -> &MotorEnvelope {
        &self.envelope
    }

    /// Evaluates the protocol's checks on `observations`.
    pub fn evaluate(&self, observations: &[Observation]) -> Vec<CheckOutcome> {
        evaluate(&self.checks, observations)
    }

    /// Where `field` (a path such as `gravity.jitter_rms_mps2`) is in the source, or its
    /// nearest enclosing field that is.
    pub fn locate(&self, field: &str) -> Location {
        self.origin.locate(field)
    }

    /// A [`ProtocolError::Refused`] about `field`, located in the source: for checks made
    /// after loading, such as the gravity module's validation of `[gravity]`.
    pub fn refusal(&self, field: &str, message: impl Into<String>) -> ProtocolError {
        self.origin.refused(field, message)
    }

    /// Name of the source the protocol was read from.
    pub fn source_name(&self) -> &str {
        &self.origin.file
    }
    /// `name`.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// `description` (empty if not given).
    pub fn description(&self) -> &str {
        &self.description
    }
    /// `seed` of the random initial placement (default 1).
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Run length (s): `duration_s`, else the end of the timeline.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }
    /// `epoch`: the mission epoch (UTC of simulated t = 0), if the protocol sets one; the
    /// command line's `--epoch` overrides it ([`crate::mission`]).
    pub fn epoch(&self) -> Option<MissionEpoch> {
        self.epoch
    }
    /// The cell preset, SI.
    pub fn cell(&self) -> &CellPreset {
        &self.cell
    }
    /// `[material]` overrides.
    pub fn material(&self) -> &MaterialOverrides {
        &self.material
    }
    /// `[engine]` settings.
    pub fn engine(&self) -> &EngineSettings {
        &self.engine
    }
    /// The `[gravity]` table as written (SI fields; `profile = "none"` when absent).
    pub fn gravity(&self) -> &toml::Table {
        &self.gravity
    }
    /// The `[gravity]` table as the gravity module's typed profile.
    pub fn gravity_settings(&self) -> &GravityProfile {
        &self.gravity_settings
    }
    /// The gravity profile's name.
    pub fn gravity_profile(&self) -> &str {
        self.gravity.get("profile").and_then(toml::Value::as_str).unwrap_or("none")
    }
    /// `[recording]` options.
    pub fn recording(&self) -> &RecordingOptions {
        &self.recording
    }
    /// The timeline steps.
    pub fn timeline(&self) -> &[TimelineStep] {
        &self.timeline
    }
    /// The checks.
    pub fn checks(&self) -> &[Check] {
        &self.checks
    }
    /// The faults (`[[faults]]`); their windows for a run are in its schedule.
    pub fn faults(&self) -> &[faults::Fault] {
        &self.faults
    }
}

/// A serde/TOML error as a [`ProtocolError::Malformed`] with line, column and field path.
fn parse_error(o: &Origin, e: &toml::de::Error) -> ProtocolError {
    let message = e.message().trim().replace('\n', "; ");
    let Some(span) = e.span() else {
        return ProtocolError::Malformed {
            at: Location { file: o.file.clone(), line: None, column: None },
            field: "(document)".into(),
            message,
        };
    };
    let (line, column) = o.lines.line_col(span.start);
    let field = match &o.index {
        None => guess_field_at_line(&o.lines, line),
        Some(index) => {
            let missing = backticked(&message, "missing field `");
            let named = missing.or_else(|| backticked(&message, "unknown field `"));
            let base =
                if missing.is_some() { index.path_with_span(&span) } else { index.path_at(span.start) };
            match named {
                Some(n) if last_component(&base) != n => {
                    if base.is_empty() {
                        n.to_string()
                    } else {
                        format!("{base}.{n}")
                    }
                }
                _ if base.is_empty() => "(document)".to_string(),
                _ => base,
            }
        }
    };
    ProtocolError::Malformed {
        at: Location { file: o.file.clone(), line: Some(line), column: Some(column) },
        field,
        message,
    }
}

fn backticked<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    message.strip_prefix(prefix)?.split('`').next()
}

fn last_component(path: &str) -> &str {
    path.rsplit(['.', '[']).next().unwrap_or(path)
}
