//! From the file as written ([`super::raw`]) to the checked [`Protocol`]: millimetres and
//! degrees converted to SI once, every field checked, the preset's [`SimConfig`] built and
//! validated, the timeline expanded against the geometry. Every error names the field
//! path and, through the span index, its line.

use super::error::{Location, ProtocolError};
use super::faults::{self, Fault, FaultStart, ScheduledFault};
use super::raw::{
    CheckKindName, EngineKindName, FidelityName, IntegratorName, PresetName, RawCell, RawCheck, RawProtocol,
    RawRecording, SetupName,
};
use super::schedule::{self, Schedule};
use super::spans::{parent_path, LineMap, SpanIndex};
use super::steps;
use super::types::{
    Check, CheckKind, CompartmentState, Condition, EngineSettings, KsExpectation, MaterialOverrides,
    RecordingOptions, RegimeExpectation, StepAction, TimelineStep,
};
use super::Protocol;
use crate::instrument::drive::MotorEnvelope;
use crate::instrument::gravity::{GravityProfile, GravityTimeline};
use crate::mission::MissionEpoch;
use granular::model::contact::ContactTable;
use granular::{
    BidisperseSetup, CellPreset, ConfigError, EngineKind, Fidelity, Integrator, SimConfig, WallId,
};

/// Gravity profile names accepted in `[gravity] profile` (the table itself is checked by
/// the gravity module).
pub const GRAVITY_PROFILES: [&str; 7] =
    ["none", "constant", "iss", "parabolic_flight", "drop_tower", "sounding_rocket", "csv"];

/// Tolerance on times (s) when comparing check windows and the run's duration.
const TIME_EPS_S: f64 = 1e-9;

/// Where errors point: the source name and the span index of its text.
#[derive(Clone)]
pub(crate) struct Origin {
    pub file: String,
    pub index: Option<SpanIndex>,
    pub lines: LineMap,
}

impl std::fmt::Debug for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Origin").field("file", &self.file).finish_non_exhaustive()
    }
}

impl Origin {
    pub(crate) fn new(file: &str, text: &str) -> Self {
        Origin { file: file.to_string(), index: SpanIndex::build(text), lines: LineMap::new(text) }
    }

    /// The location of `path` (or of its nearest enclosing field in the file).
    pub(crate) fn locate(&self, path: &str) -> Location {
        let lc = self.index.as_ref().and_then(|i| i.locate(path));
        Location { file: self.file.clone(), line: lc.map(|p| p.0), column: lc.map(|p| p.1) }
    }

    /// Whether `path` itself is written in the file.
    pub(crate) fn has(&self, path: &str) -> bool {
        self.index.as_ref().is_some_and(|i| i.has(path))
    }

    pub(crate) fn malformed(&self, path: &str, message: impl Into<String>) -> ProtocolError {
        ProtocolError::Malformed { at: self.locate(path), field: path.to_string(), message: message.into() }
    }

    pub(crate) fn refused(&self, path: &str, message: impl Into<String>) -> ProtocolError {
        ProtocolError::Refused { at: self.locate(path), field: path.to_string(), message: message.into() }
    }

    /// `path` if it is in the file, else its nearest enclosing field that is.
    fn present<'p>(&self, path: &'p str) -> &'p str {
        let mut p = path;
        while !self.has(p) {
            match parent_path(p) {
                Some(q) if !q.is_empty() => p = q,
                _ => return path,
            }
        }
        p
    }
}

pub(super) type R<T> = Result<T, ProtocolError>;

pub(super) fn finite(o: &Origin, path: &str, v: f64) -> R<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(o.refused(path, format!("{v} is not a finite number")))
    }
}

pub(super) fn positive(o: &Origin, path: &str, v: f64) -> R<f64> {
    if finite(o, path, v)? > 0.0 {
        Ok(v)
    } else {
        Err(o.refused(path, format!("must be > 0 (got {v})")))
    }
}

pub(super) fn non_negative(o: &Origin, path: &str, v: f64) -> R<f64> {
    if finite(o, path, v)? >= 0.0 {
        Ok(v)
    } else {
        Err(o.refused(path, format!("must be ≥ 0 (got {v})")))
    }
}

fn count(o: &Origin, path: &str, v: i64, allow_zero: bool) -> R<usize> {
    let ok = if allow_zero { v >= 0 } else { v > 0 };
    if !ok {
        let rule = if allow_zero { "≥ 0" } else { "> 0" };
        return Err(o.refused(path, format!("a number of grains must be {rule} (got {v})")));
    }
    usize::try_from(v).map_err(|_| o.refused(path, format!("{v} grains is more than this machine can count")))
}

/// Refuses the first field that is set but not taken by `what`.
pub(super) fn only(o: &Origin, prefix: &str, what: &str, allowed: &[&str], set: &[(&str, bool)]) -> R<()> {
    for (name, is_set) in set {
        if *is_set && !allowed.contains(name) {
            return Err(o.malformed(
                &format!("{prefix}.{name}"),
                format!("`{name}` is not a field of {what} (it takes: {})", allowed.join(", ")),
            ));
        }
    }
    Ok(())
}

pub(super) fn required<T: Copy>(o: &Origin, path: &str, what: &str, v: Option<T>) -> R<T> {
    v.ok_or_else(|| o.malformed(path, format!("missing field (required by {what})")))
}

/// Builds the checked protocol.
pub(crate) fn build(raw: RawProtocol, origin: Origin) -> R<Protocol> {
    let o = &origin;
    if raw.name.trim().is_empty() {
        return Err(o.refused("name", "must not be empty"));
    }
    let seed = raw.seed.unwrap_or(1);
    let epoch = raw.epoch.as_ref().map(|v| build_epoch(o, v)).transpose()?;
    let cell = build_cell(o, &raw.cell)?;
    let material = match &raw.material {
        None => MaterialOverrides::default(),
        Some(m) => MaterialOverrides {
            restitution: m.restitution.map(|v| finite(o, "material.restitution", v)).transpose()?,
            friction: m.friction.map(|v| non_negative(o, "material.friction", v)).transpose()?,
            wall_friction: m
                .wall_friction
                .map(|v| non_negative(o, "material.wall_friction", v))
                .transpose()?,
        },
    };
    let engine = match &raw.engine {
        None => EngineSettings::default(),
        Some(e) => EngineSettings {
            kind: e.kind.map(|k| match k {
                EngineKindName::Dem => EngineKind::Dem,
                EngineKindName::Event => EngineKind::Event,
            }),
            fidelity: match e.fidelity {
                None | Some(FidelityName::Paper) => Fidelity::Paper,
                Some(FidelityName::Fast) => Fidelity::Fast,
            },
            integrator: match e.integrator {
                None | Some(IntegratorName::Verlet) => Integrator::VelocityVerlet,
                Some(IntegratorName::Thesis) => Integrator::Thesis,
            },
            calibrate_damping: e.calibrate_damping.unwrap_or(true),
        },
    };
    let cfg = nominal_config(o, &cell, &material, &engine, engine.fidelity, seed)?;
    let gravity = build_gravity(o, raw.gravity)?;
    let gravity_settings = typed_gravity(o, &gravity)?;
    let recording = build_recording(o, raw.recording.as_ref())?;
    check_rates(o, &recording, &cfg, engine.fidelity)?;

    if raw.timeline.is_empty() {
        return Err(o.refused(
            "timeline",
            "the timeline is empty: give at least one [[timeline]] step (drive, then wait)",
        ));
    }
    let timeline = steps::build_timeline(o, &raw.timeline)?;
    let envelope = MotorEnvelope::default();
    let faults = raw
        .faults
        .iter()
        .enumerate()
        .map(|(i, f)| faults::build_fault(o, i, f, &recording))
        .collect::<R<Vec<Fault>>>()?;
    let field = condition_field(o, &timeline, &faults, &gravity_settings, seed)?;
    let mut schedule = expand_schedule(o, &timeline, &cfg, &envelope, field.as_ref())?;

    let end = schedule.timeline_end_s;
    let duration_s = match raw.duration_s {
        Some(d) => {
            let d = positive(o, "duration_s", d)?;
            if end > d + TIME_EPS_S {
                return Err(o.refused(
                    "duration_s",
                    format!("the timeline runs to t = {end} s, beyond duration_s = {d} s"),
                ));
            }
            d
        }
        None if end > 0.0 => end,
        None => {
            return Err(o.refused(
                "timeline",
                "the protocol would last 0 s: the timeline has no wait, and there is no duration_s",
            ))
        }
    };

    attach_faults(o, &mut schedule, &faults, field.as_ref(), duration_s)?;
    let checks = raw
        .checks
        .iter()
        .enumerate()
        .map(|(i, c)| build_check(o, i, c, duration_s, &cfg, &cell))
        .collect::<R<Vec<Check>>>()?;

    Ok(Protocol {
        name: raw.name,
        description: raw.description,
        seed,
        duration_s,
        epoch,
        cell,
        material,
        engine,
        gravity,
        gravity_settings,
        recording,
        timeline,
        checks,
        faults,
        schedule,
        envelope,
        origin,
    })
}

/// `epoch`: a UTC time (`"2027-03-14T09:30:00Z"`, or the same as a TOML date-time).
fn build_epoch(o: &Origin, v: &toml::Value) -> R<MissionEpoch> {
    let text = match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Datetime(d) => d.to_string(),
        other => {
            return Err(o.malformed(
                "epoch",
                format!(
                    "invalid type: {}, expected a UTC time such as \"2027-03-14T09:30:00Z\"",
                    other.type_str()
                ),
            ))
        }
    };
    MissionEpoch::parse(&text).map_err(|e| o.refused("epoch", e))
}

/// The gravity field of a run with `seed`, when a `wait_until` or a fault's start is a
/// condition on gravity (it is a pure function of the seed and time).
pub(crate) fn condition_field(
    o: &Origin,
    timeline: &[TimelineStep],
    faults: &[Fault],
    gravity: &GravityProfile,
    seed: u64,
) -> R<Option<GravityTimeline>> {
    let waits = timeline.iter().any(|s| matches!(s.action, StepAction::WaitUntil { .. }));
    let conditioned = faults.iter().any(|f| matches!(f.start, FaultStart::When { .. }));
    if !(waits || conditioned) {
        return Ok(None);
    }
    gravity.build(seed).map(Some).map_err(|e| o.refused(o.present("gravity"), e.to_string()))
}

/// The timeline expanded, every command validated; `wait_until` conditions on gravity
/// resolved on `field` (from [`condition_field`]).
pub(crate) fn expand_schedule(
    o: &Origin,
    timeline: &[TimelineStep],
    cfg: &SimConfig,
    envelope: &MotorEnvelope,
    field: Option<&GravityTimeline>,
) -> R<Schedule> {
    let field_ref = field.map(|g| g as &dyn granular::AccelerationField);
    schedule::expand(timeline, cfg, envelope, field_ref).map_err(|f| {
        let base = timeline.get(f.step).map_or_else(|| format!("timeline[{}]", f.step), |s| s.path.clone());
        let path = format!("{base}.{}", f.field);
        o.refused(o.present(&path), f.message)
    })
}

/// Resolves each fault's window (a condition on `field`) within the run's `duration_s`, and
/// adds the faults and their start and end events to `schedule`.
pub(crate) fn attach_faults(
    o: &Origin,
    schedule: &mut Schedule,
    faults: &[Fault],
    field: Option<&GravityTimeline>,
    duration_s: f64,
) -> R<()> {
    for (index, f) in faults.iter().enumerate() {
        let start_s = match f.start {
            FaultStart::At(t) => t,
            FaultStart::When { condition, after_s } => {
                let Condition::GravityBelow { threshold_mps2, hold_s } = condition;
                let g = field.map(|g| g as &dyn granular::AccelerationField);
                let found = g.and_then(|g| {
                    schedule::gravity_below(
                        g,
                        threshold_mps2,
                        hold_s,
                        after_s,
                        (duration_s - after_s).max(0.0),
                    )
                });
                found.ok_or_else(|| {
                    o.refused(
                        &format!("{}.condition", f.path),
                        format!(
                            "{} never holds between t = {after_s} s and the end of the run",
                            condition.describe()
                        ),
                    )
                })?
            }
        };
        let end_s = start_s + f.duration_s;
        if end_s > duration_s + TIME_EPS_S {
            return Err(o.refused(
                o.present(&format!("{}.duration_s", f.path)),
                format!("the fault lasts from t = {start_s} s to {end_s} s, after the protocol's end at {duration_s} s"),
            ));
        }
        if let faults::FaultKind::ClockJump { offset_s } = f.kind {
            if start_s + offset_s < 0.0 {
                return Err(o.refused(
                    &format!("{}.offset_s", f.path),
                    format!("a jump of {offset_s} s at t = {start_s} s would stamp before the epoch"),
                ));
            }
        }
        schedule.faults.push(ScheduledFault { index, fault: f.clone(), start_s, end_s });
    }
    schedule.add_fault_events();
    Ok(())
}

pub(super) fn mm(v: f64) -> f64 {
    v * 1e-3
}

fn build_cell(o: &Origin, c: &RawCell) -> R<CellPreset> {
    let set = [
        ("grains", c.grains.is_some()),
        ("piston_gap_mm", c.piston_gap_mm.is_some()),
        ("amplitude_mm", c.amplitude_mm.is_some()),
        ("frequency_hz", c.frequency_hz.is_some()),
        ("radius_mm", c.radius_mm.is_some()),
        ("hot_amplitude_mm", c.hot_amplitude_mm.is_some()),
        ("ratio", c.ratio.is_some()),
        ("setup", c.setup.is_some()),
        ("small", c.small.is_some()),
        ("large", c.large.is_some()),
    ];
    let preset_name = preset_file_name(c.preset);
    let what = format!("preset {preset_name}");
    let grains = |default: i64| count(o, "cell.grains", c.grains.unwrap_or(default), false);
    let pos_mm =
        |path: &str, v: Option<f64>, default_mm: f64| positive(o, path, v.unwrap_or(default_mm)).map(mm);
    Ok(match c.preset {
        PresetName::SpaceGrainsMain => {
            only(
                o,
                "cell",
                &what,
                &["preset", "grains", "piston_gap_mm", "amplitude_mm", "frequency_hz", "radius_mm"],
                &set,
            )?;
            CellPreset::SpaceGrainsMain {
                n: grains(1000)?,
                piston_gap_m: pos_mm("cell.piston_gap_mm", c.piston_gap_mm, 40.0)?,
                amplitude_m: pos_mm("cell.amplitude_mm", c.amplitude_mm, 5.0)?,
                frequency_hz: positive(o, "cell.frequency_hz", c.frequency_hz.unwrap_or(10.0))?,
                radius_m: pos_mm("cell.radius_mm", c.radius_mm, 0.5)?,
            }
        }
        PresetName::Cell15mm => {
            only(o, "cell", &what, &["preset", "grains", "piston_gap_mm"], &set)?;
            CellPreset::Cell15mm {
                n: grains(1000)?,
                piston_gap_m: pos_mm("cell.piston_gap_mm", c.piston_gap_mm, 40.0)?,
            }
        }
        PresetName::MaxwellDemon => {
            only(o, "cell", &what, &["preset", "grains"], &set)?;
            CellPreset::MaxwellDemon { n: grains(2000)? }
        }
        PresetName::Asymmetric => {
            only(o, "cell", &what, &["preset", "grains", "hot_amplitude_mm", "ratio"], &set)?;
            let ratio = finite(o, "cell.ratio", c.ratio.unwrap_or(0.5))?;
            if !(0.0..=1.0).contains(&ratio) {
                return Err(o.refused(
                    "cell.ratio",
                    format!(
                        "a = A_cold/A_hot must be in [0, 1] (got {ratio}): the bottom plate is the hot one"
                    ),
                ));
            }
            CellPreset::Asymmetric {
                n: grains(2000)?,
                hot_amplitude_m: pos_mm("cell.hot_amplitude_mm", c.hot_amplitude_mm, 5.0)?,
                ratio,
            }
        }
        PresetName::Bidisperse => {
            only(o, "cell", &what, &["preset", "setup", "small", "large"], &set)?;
            let n_small = count(o, "cell.small", c.small.unwrap_or(1000), true)?;
            let n_large = count(o, "cell.large", c.large.unwrap_or(1000), true)?;
            if n_small + n_large == 0 {
                return Err(o.refused("cell.small", "the cell needs at least one grain (small + large > 0)"));
            }
            let setup = match c.setup.unwrap_or(SetupName::C) {
                SetupName::A => BidisperseSetup::A,
                SetupName::B => BidisperseSetup::B,
                SetupName::C => BidisperseSetup::C,
            };
            CellPreset::Bidisperse { setup, n_small, n_large }
        }
        PresetName::FalconReplica => {
            only(o, "cell", &what, &["preset", "grains"], &set)?;
            CellPreset::FalconReplica { n: grains(1420)? }
        }
    })
}

fn preset_file_name(p: PresetName) -> &'static str {
    match p {
        PresetName::SpaceGrainsMain => "space_grains_main",
        PresetName::Cell15mm => "cell15mm",
        PresetName::MaxwellDemon => "maxwell_demon",
        PresetName::Asymmetric => "asymmetric",
        PresetName::Bidisperse => "bidisperse",
        PresetName::FalconReplica => "falcon_replica",
    }
}

/// The preset's configuration with the protocol's material, engine and seed, at the
/// preset's nominal drive, validated.
pub(crate) fn nominal_config(
    o: &Origin,
    cell: &CellPreset,
    material: &MaterialOverrides,
    engine: &EngineSettings,
    fidelity: Fidelity,
    seed: u64,
) -> R<SimConfig> {
    let mut cfg = cell.config();
    if let Some(e) = material.restitution {
        cfg.material.restitution = e;
    }
    if let Some(mu) = material.friction {
        cfg.material.friction = mu;
    }
    if let Some(w) = material.wall_friction {
        cfg.material.wall_friction = Some(w);
    }
    cfg.integration.steps_per_contact = fidelity.steps_per_contact();
    cfg.integration.integrator = engine.integrator;
    cfg.integration.calibrate_damping = engine.calibrate_damping;
    cfg.seed = seed;
    cfg.validate().map_err(|e| config_error(o, cell, &e))?;
    Ok(cfg)
}

/// Maps an engine validation error to the protocol field that sets the value.
fn config_error(o: &Origin, cell: &CellPreset, e: &ConfigError) -> ProtocolError {
    let main = matches!(cell, CellPreset::SpaceGrainsMain { .. });
    let gap = matches!(cell, CellPreset::SpaceGrainsMain { .. } | CellPreset::Cell15mm { .. });
    let f = e.field.as_str();
    let path = if let Some(m) = f.strip_prefix("material.") {
        match m {
            "restitution" | "friction" | "wall_friction" => format!("material.{m}"),
            _ => "cell.preset".to_string(),
        }
    } else if f.starts_with("integration.") {
        "engine.fidelity".to_string()
    } else if f.starts_with("species") {
        match cell {
            CellPreset::Bidisperse { .. } => "cell.small".to_string(),
            _ if f.ends_with("count") => "cell.grains".to_string(),
            _ if main => "cell.radius_mm".to_string(),
            _ => "cell.preset".to_string(),
        }
    } else {
        match (f, cell) {
            ("cell.piston_gap_m", _) if gap => "cell.piston_gap_mm".to_string(),
            ("cell.width_x_m/width_y_m", _) if main => "cell.radius_mm".to_string(),
            ("cell.frequency_hz", _) if main => "cell.frequency_hz".to_string(),
            ("cell.bottom.amplitude_m" | "cell.top.amplitude_m", CellPreset::Asymmetric { .. }) => {
                "cell.hot_amplitude_mm".to_string()
            }
            ("cell.bottom.amplitude_m" | "cell.top.amplitude_m", _) if main => {
                "cell.amplitude_mm".to_string()
            }
            _ => "cell.preset".to_string(),
        }
    };
    let path = o.present(&path).to_string();
    o.refused(&path, format!("{} (engine check: {} = {})", e.limit, e.field, e.value))
}

/// The `[gravity]` table as the gravity module's typed profile (its field values are checked
/// again when the run builds it).
fn typed_gravity(o: &Origin, table: &toml::Table) -> R<GravityProfile> {
    toml::Value::Table(table.clone()).try_into().map_err(|e: toml::de::Error| {
        let field = o.present("gravity");
        o.malformed(field, e.message().trim().replace('\n', "; "))
    })
}

fn build_gravity(o: &Origin, g: Option<toml::Table>) -> R<toml::Table> {
    let Some(table) = g else {
        let mut t = toml::Table::new();
        t.insert("profile".into(), toml::Value::String("none".into()));
        return Ok(t);
    };
    match table.get("profile") {
        None => Err(o.malformed("gravity.profile", "missing field `profile`")),
        Some(toml::Value::String(p)) if GRAVITY_PROFILES.contains(&p.as_str()) => Ok(table),
        Some(toml::Value::String(p)) => Err(o.malformed(
            "gravity.profile",
            format!("unknown gravity profile `{p}`, expected one of {}", GRAVITY_PROFILES.join(", ")),
        )),
        Some(other) => Err(o.malformed(
            "gravity.profile",
            format!("invalid type: {}, expected a profile name (string)", other.type_str()),
        )),
    }
}

fn build_recording(o: &Origin, r: Option<&RawRecording>) -> R<RecordingOptions> {
    let d = RecordingOptions::default();
    let Some(r) = r else { return Ok(d) };
    let rate = |path: &str, v: Option<f64>, default: f64| positive(o, path, v.unwrap_or(default));
    let px = |path: &str, v: Option<i64>, default: u32| -> R<u32> {
        let v = v.unwrap_or(i64::from(default));
        if (16..=4096).contains(&v) {
            u32::try_from(v).map_err(|_| o.refused(path, "out of range"))
        } else {
            Err(o.refused(path, format!("must be 16 … 4096 pixels (got {v})")))
        }
    };
    let walls = match &r.force_sensor_walls {
        None => d.force_sensor_walls.clone(),
        Some(names) => {
            let mut out: Vec<WallId> = Vec::with_capacity(names.len());
            for (i, n) in names.iter().enumerate() {
                let path = format!("recording.force_sensor_walls[{i}]");
                let w =
                    WallId::from_name(n).filter(|w| w.index() < WallId::FIXED_COUNT).ok_or_else(|| {
                        o.refused(
                            &path,
                            format!(
                                "unknown wall `{n}`: force sensors sit on bottom, top, x_minus, x_plus, \
                                 y_minus or y_plus"
                            ),
                        )
                    })?;
                if out.contains(&w) {
                    return Err(o.refused(&path, format!("wall `{n}` is listed twice")));
                }
                out.push(w);
            }
            out
        }
    };
    let chunk = r.chunk_size_kib.unwrap_or(i64::from(d.chunk_size_kib));
    if !(4..=262_144).contains(&chunk) {
        return Err(o.refused("recording.chunk_size_kib", format!("must be 4 … 262144 KiB (got {chunk})")));
    }
    Ok(RecordingOptions {
        accelerometers: r.accelerometers.unwrap_or(d.accelerometers),
        accelerometer_rate_hz: rate(
            "recording.accelerometer_rate_hz",
            r.accelerometer_rate_hz,
            d.accelerometer_rate_hz,
        )?,
        force_sensors: r.force_sensors.unwrap_or(d.force_sensors),
        force_sensor_rate_hz: rate(
            "recording.force_sensor_rate_hz",
            r.force_sensor_rate_hz,
            d.force_sensor_rate_hz,
        )?,
        force_sensor_walls: walls,
        cameras: r.cameras.unwrap_or(d.cameras),
        camera_fps: rate("recording.camera_fps", r.camera_fps, d.camera_fps)?,
        camera_width_px: px("recording.camera_width_px", r.camera_width_px, d.camera_width_px)?,
        camera_height_px: px("recording.camera_height_px", r.camera_height_px, d.camera_height_px)?,
        science: r.science.unwrap_or(d.science),
        science_rate_hz: rate("recording.science_rate_hz", r.science_rate_hz, d.science_rate_hz)?,
        drive_state: r.drive_state.unwrap_or(d.drive_state),
        drive_state_rate_hz: rate(
            "recording.drive_state_rate_hz",
            r.drive_state_rate_hz,
            d.drive_state_rate_hz,
        )?,
        grains: r.grains.unwrap_or(d.grains),
        grains_rate_hz: rate("recording.grains_rate_hz", r.grains_rate_hz, d.grains_rate_hz)?,
        chunk_size_kib: u32::try_from(chunk)
            .map_err(|_| o.refused("recording.chunk_size_kib", "out of range"))?,
        chunk_wall_s: chunk_wall_s(o, r.chunk_wall_s, d.chunk_wall_s)?,
        clock_rate_hz: rate("recording.clock_rate_hz", r.clock_rate_hz, d.clock_rate_hz)?,
        piston_state_rate_hz: rate(
            "recording.piston_state_rate_hz",
            r.piston_state_rate_hz,
            d.piston_state_rate_hz,
        )?,
        gravity_rate_hz: rate("recording.gravity_rate_hz", r.gravity_rate_hz, d.gravity_rate_hz)?,
    })
}

/// `recording.chunk_wall_s`: 0 (chunks by size only) or 0.01 … 3600 s.
fn chunk_wall_s(o: &Origin, given: Option<f64>, default_s: f64) -> R<f64> {
    let s = given.unwrap_or(default_s);
    if s == 0.0 || (0.01..=3600.0).contains(&s) {
        Ok(s)
    } else {
        Err(o.refused(
            "recording.chunk_wall_s",
            format!("must be 0 (chunks closed by size only) or 0.01 … 3600 s (got {s})"),
        ))
    }
}

/// Refuses a recorded stream sampled faster than the engine steps at `fidelity`.
pub(crate) fn check_rates(o: &Origin, r: &RecordingOptions, cfg: &SimConfig, fidelity: Fidelity) -> R<()> {
    let dt_s = ContactTable::from_config(cfg).min_contact_time_s() / fidelity.steps_per_contact();
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Ok(());
    }
    let step_rate_hz = 1.0 / dt_s;
    let streams = [
        (r.accelerometers, "recording.accelerometer_rate_hz", r.accelerometer_rate_hz),
        (r.force_sensors, "recording.force_sensor_rate_hz", r.force_sensor_rate_hz),
        (r.cameras, "recording.camera_fps", r.camera_fps),
        (r.science, "recording.science_rate_hz", r.science_rate_hz),
        (r.drive_state, "recording.drive_state_rate_hz", r.drive_state_rate_hz),
        (r.grains, "recording.grains_rate_hz", r.grains_rate_hz),
        (true, "recording.clock_rate_hz", r.clock_rate_hz),
        (true, "recording.piston_state_rate_hz", r.piston_state_rate_hz),
        (true, "recording.gravity_rate_hz", r.gravity_rate_hz),
    ];
    for (on, path, rate) in streams {
        if on && rate > step_rate_hz {
            return Err(o.refused(
                o.present(path),
                format!(
                    "{rate} Hz is faster than the engine steps ({step_rate_hz:.0} steps/s at {fidelity:?} \
                     fidelity): a stream cannot be sampled faster than the simulation"
                ),
            ));
        }
    }
    Ok(())
}

/// Builds `checks[i]`: its kind's fields, then its window within the run's `duration_s`.
fn build_check(
    o: &Origin,
    i: usize,
    c: &RawCheck,
    duration_s: f64,
    cfg: &SimConfig,
    cell: &CellPreset,
) -> R<Check> {
    let x = CheckFields::new(o, i, c);
    let kind = match c.kind {
        CheckKindName::Regime => regime_check(&x)?,
        CheckKindName::Ks => ks_check(&x)?,
        CheckKindName::Compartments => compartments_check(&x, cell)?,
        CheckKindName::ClusterPosition => cluster_position_check(&x, cfg)?,
        CheckKindName::Temperature => temperature_check(&x)?,
    };
    let (from_s, to_s) = check_window(&x, duration_s)?;
    Ok(Check { name: c.name.clone(), from_s, to_s, kind })
}

/// One `[[checks]]` entry as written, with where it is (`checks[i]`) and what it is
/// (`kind = "…"`), for its error messages.
struct CheckFields<'a> {
    o: &'a Origin,
    c: &'a RawCheck,
    /// `checks[i]`.
    p: String,
    /// `kind = "…"`.
    what: String,
}

impl<'a> CheckFields<'a> {
    /// The entry `c` at `checks[i]`.
    fn new(o: &'a Origin, i: usize, c: &'a RawCheck) -> Self {
        let kind_name = match c.kind {
            CheckKindName::Regime => "regime",
            CheckKindName::ClusterPosition => "cluster_position",
            CheckKindName::Ks => "ks",
            CheckKindName::Compartments => "compartments",
            CheckKindName::Temperature => "temperature",
        };
        CheckFields { o, c, p: format!("checks[{i}]"), what: format!("kind = \"{kind_name}\"") }
    }

    /// The path of field `name` of this entry.
    fn f(&self, name: &str) -> String {
        format!("{}.{name}", self.p)
    }

    /// Refuses a set field that this kind does not take (`kind`, `name`, `from_s`, `to_s`
    /// and `extra`).
    fn only(&self, extra: &[&'static str]) -> R<()> {
        let c = self.c;
        let set = [
            ("expect", c.expect.is_some()),
            ("min_fraction", c.min_fraction.is_some()),
            ("expect_z_mm", c.expect_z_mm.is_some()),
            ("tolerance_mm", c.tolerance_mm.is_some()),
            ("min_j", c.min_j.is_some()),
            ("max_j", c.max_j.is_some()),
        ];
        let common = ["kind", "name", "from_s", "to_s"];
        let takes: Vec<&'static str> = common.iter().chain(extra).copied().collect();
        only(self.o, &self.p, &self.what, &takes, &set)
    }

    /// The `expect` field, which this kind requires.
    fn expect(&self) -> R<&'a str> {
        self.c.expect.as_deref().ok_or_else(|| {
            self.o.malformed(&self.f("expect"), format!("missing field (required by {})", self.what))
        })
    }

    /// The error for an `expect` value `got` that is none of `options`.
    fn unknown_expect(&self, got: &str, options: &str) -> ProtocolError {
        self.o.malformed(
            &self.f("expect"),
            format!("unknown value `{got}` for {}, expected one of {options}", self.what),
        )
    }

    /// The `min_fraction` field, in (0, 1], 0.8 if not set.
    fn min_fraction(&self) -> R<f64> {
        let v = finite(self.o, &self.f("min_fraction"), self.c.min_fraction.unwrap_or(0.8))?;
        if v > 0.0 && v <= 1.0 {
            Ok(v)
        } else {
            Err(self.o.refused(&self.f("min_fraction"), format!("must be in (0, 1] (got {v})")))
        }
    }
}

/// `kind = "regime"`: the expected regime and the fraction of samples that must show it.
fn regime_check(x: &CheckFields) -> R<CheckKind> {
    x.only(&["expect", "min_fraction"])?;
    let e = x.expect()?;
    let names: Vec<&str> = RegimeExpectation::ALL.iter().map(|r| r.name()).collect();
    Ok(CheckKind::Regime {
        expect: RegimeExpectation::from_name(e).ok_or_else(|| x.unknown_expect(e, &names.join(", ")))?,
        min_fraction: x.min_fraction()?,
    })
}

/// `kind = "ks"`: uniform or clustered, and the fraction of samples that must show it.
fn ks_check(x: &CheckFields) -> R<CheckKind> {
    x.only(&["expect", "min_fraction"])?;
    let e = x.expect()?;
    Ok(CheckKind::Ks {
        expect: KsExpectation::from_name(e).ok_or_else(|| x.unknown_expect(e, "uniform, clustered"))?,
        min_fraction: x.min_fraction()?,
    })
}

/// `kind = "compartments"`: the expected filling, in the Maxwell-demon cell only.
fn compartments_check(x: &CheckFields, cell: &CellPreset) -> R<CheckKind> {
    x.only(&["expect", "min_fraction"])?;
    let e = x.expect()?;
    let expect = CompartmentState::from_name(e)
        .ok_or_else(|| x.unknown_expect(e, "one_trap, two_traps, homogeneous"))?;
    if !matches!(cell, CellPreset::MaxwellDemon { .. }) {
        return Err(x.o.refused(
            &x.f("kind"),
            format!("compartment checks need the maxwell_demon cell (this cell is {})", cell.name()),
        ));
    }
    Ok(CheckKind::Compartments { expect, min_fraction: x.min_fraction()? })
}

/// `kind = "cluster_position"`: the expected cluster height (inside the cell) and tolerance.
fn cluster_position_check(x: &CheckFields, cfg: &SimConfig) -> R<CheckKind> {
    let (o, c, what) = (x.o, x.c, &x.what);
    x.only(&["expect_z_mm", "tolerance_mm"])?;
    let z = finite(o, &x.f("expect_z_mm"), required(o, &x.f("expect_z_mm"), what, c.expect_z_mm)?)?;
    let tol = positive(o, &x.f("tolerance_mm"), required(o, &x.f("tolerance_mm"), what, c.tolerance_mm)?)?;
    let (lo, hi) = cfg.cell.z_extent_m();
    if mm(z) < lo || mm(z) > hi {
        return Err(o.refused(
            &x.f("expect_z_mm"),
            format!(
                "z = {z} mm is outside the cell ({:.1} … {:.1} mm): no cluster can be there",
                lo * 1e3,
                hi * 1e3
            ),
        ));
    }
    Ok(CheckKind::ClusterPosition { expect_z_m: mm(z), tolerance_m: mm(tol) })
}

/// `kind = "temperature"`: bounds on the granular temperature (J), at least one of them.
fn temperature_check(x: &CheckFields) -> R<CheckKind> {
    let o = x.o;
    x.only(&["min_j", "max_j"])?;
    let min_j = x.c.min_j.map(|v| non_negative(o, &x.f("min_j"), v)).transpose()?;
    let max_j = x.c.max_j.map(|v| non_negative(o, &x.f("max_j"), v)).transpose()?;
    match (min_j, max_j) {
        (None, None) => {
            return Err(o.malformed(&x.p, format!("{} needs min_j, max_j or both", x.what)));
        }
        (Some(lo), Some(hi)) if lo > hi => {
            return Err(o.refused(&x.f("min_j"), format!("min_j = {lo} J is above max_j = {hi} J")));
        }
        _ => {}
    }
    Ok(CheckKind::Temperature { min_j, max_j })
}

/// The check's window (`from_s`, `to_s`) in s: not empty, and within the run's `duration_s`.
fn check_window(x: &CheckFields, duration_s: f64) -> R<(f64, f64)> {
    let (o, c) = (x.o, x.c);
    let from_s = non_negative(o, &x.f("from_s"), c.from_s.unwrap_or(0.0))?;
    let to_s = non_negative(o, &x.f("to_s"), c.to_s.unwrap_or(duration_s))?;
    if to_s > duration_s + TIME_EPS_S {
        return Err(o.refused(
            o.present(&x.f("to_s")),
            format!("the window ends at t = {to_s} s, after the protocol's end at {duration_s} s"),
        ));
    }
    if from_s >= to_s {
        let path = if c.from_s.is_some() { x.f("from_s") } else { x.f("to_s") };
        return Err(
            o.refused(&path, format!("the window is empty: from_s = {from_s} s must be < to_s = {to_s} s"))
        );
    }
    Ok((from_s, to_s))
}
