//! Telecommands of the drive: per-piston amplitude and phase, common frequency, ramp time;
//! validated against the cell geometry and the motor envelope, always acknowledged
//! (docs/ICD.md "Commands accepted by the twin").

use serde::{Deserialize, Serialize};

use granular::{CellMotion, DriveSetting, Engine, PistonDrive, SimConfig};

/// Which piston(s) a command addresses: the drive's, the protocol's and the wire's
/// (`spacegrains_msgs/DriveCommand.piston`) one type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PistonSel {
    /// The bottom piston (z < 0; the hot plate of the asymmetric cell).
    Bottom,
    /// The top piston (z > 0).
    Top,
    /// Both pistons.
    Both,
}

impl PistonSel {
    /// From the wire code of spacegrains_msgs/DriveCommand (0 bottom, 1 top, 2 both).
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            msgs::spacegrains_msgs::DriveCommand::PISTON_BOTTOM => Some(PistonSel::Bottom),
            msgs::spacegrains_msgs::DriveCommand::PISTON_TOP => Some(PistonSel::Top),
            msgs::spacegrains_msgs::DriveCommand::PISTON_BOTH => Some(PistonSel::Both),
            _ => None,
        }
    }

    /// The wire code: `PISTON_BOTTOM = 0`, `PISTON_TOP = 1`, `PISTON_BOTH = 2`.
    pub fn icd_code(self) -> u8 {
        match self {
            PistonSel::Bottom => msgs::spacegrains_msgs::DriveCommand::PISTON_BOTTOM,
            PistonSel::Top => msgs::spacegrains_msgs::DriveCommand::PISTON_TOP,
            PistonSel::Both => msgs::spacegrains_msgs::DriveCommand::PISTON_BOTH,
        }
    }

    /// `"both"`, `"bottom"` or `"top"`.
    pub fn name(self) -> &'static str {
        match self {
            PistonSel::Both => "both",
            PistonSel::Bottom => "bottom",
            PistonSel::Top => "top",
        }
    }

    /// Whether the bottom piston is addressed.
    pub fn has_bottom(self) -> bool {
        matches!(self, PistonSel::Both | PistonSel::Bottom)
    }

    /// Whether the top piston is addressed.
    pub fn has_top(self) -> bool {
        matches!(self, PistonSel::Both | PistonSel::Top)
    }
}

/// A drive telecommand. `frequency_hz` is common to both pistons (it applies to both
/// whichever piston is addressed); `phase_rad = None` keeps each piston's phase.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DriveCommand {
    /// Command id, echoed in the acknowledgement.
    pub id: u32,
    /// Addressed piston(s).
    pub piston: PistonSel,
    /// Target amplitude (m).
    pub amplitude_m: f64,
    /// Target frequency (Hz), both pistons.
    pub frequency_hz: f64,
    /// Target phase (rad); `None` keeps the current phase.
    pub phase_rad: Option<f64>,
    /// Ramp duration (s).
    pub ramp_s: f64,
}

/// The acknowledgement every command gets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CommandAck {
    /// Id of the command.
    pub id: u32,
    /// Whether it was applied.
    pub accepted: bool,
    /// Why it was rejected (empty when accepted).
    pub reason: String,
    /// Simulated time at which it took effect (or was rejected) (s).
    pub effective_t_s: f64,
    /// Simulated time at which the twin received it (s): when the ack is sent and logged, so
    /// a recording stays in time order whatever effective time a command asks for.
    pub received_t_s: f64,
}

/// Most ramps that may be queued or running at once; a command beyond is rejected (a flood
/// of ramped commands would otherwise queue without bound).
pub const MAX_PENDING_RAMPS: usize = 16;

/// Longest time ahead that queued ramps may reach (s): a command whose ramp would end later
/// than this after its arrival is refused, so no sender can lock the drive for hours (16
/// ramps of 600 s would have). A stop is never refused for the queue ([`is_stop`]).
pub const MAX_QUEUED_S: f64 = 600.0;

/// How far above the motor envelope a stop's ramp may take the peak |z''|, when the motion it
/// stops is at the envelope itself (s). Any smooth fade of a motion at the envelope overshoots
/// it by a little (≈ 40√2·A/(ωT³)); 1 % is reached with a stop of about 90 ms at 10 mm, 32 Hz.
pub const STOP_ACCELERATION_MARGIN: f64 = 0.01;

/// Limits of the piston motors. The thesis gives the Falcon motor's range (f 1–60 Hz, A up to
/// 2.5 mm, Ch.1 §1.5) and no SpaceGrains numbers; these defaults are the twin's assumptions:
/// amplitudes up to 10 mm (EPJE-T's largest A_h), 0–60 Hz, and a peak acceleration Aω² of at
/// most 400 m/s² (≈ 40 g: 10 mm at 31.8 Hz, 5 mm at 45 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorEnvelope {
    /// Largest amplitude (m).
    pub max_amplitude_m: f64,
    /// Lowest frequency (Hz).
    pub min_frequency_hz: f64,
    /// Highest frequency (Hz).
    pub max_frequency_hz: f64,
    /// Largest peak acceleration A(2πf)² (m/s²).
    pub max_acceleration_mps2: f64,
    /// Longest ramp (s).
    pub max_ramp_s: f64,
}

impl Default for MotorEnvelope {
    fn default() -> Self {
        MotorEnvelope {
            max_amplitude_m: 0.010,
            min_frequency_hz: 0.0,
            max_frequency_hz: 60.0,
            max_acceleration_mps2: 400.0,
            max_ramp_s: 600.0,
        }
    }
}

/// The shortest ramp the drive takes (s). A command with `ramp_s = 0` is given the shortest
/// ramp that keeps the motor envelope (see [`validate`]); an explicit ramp shorter than this
/// is refused: below it the ramp's acceleration cannot be checked (and a ramp of 1e-300 s is
/// a step of the piston).
pub const MIN_RAMP_S: f64 = 1e-3;

/// The part of the envelope's peak acceleration that a `ramp_s = 0` command's chosen ramp may
/// use. The margin keeps a protocol command that `check` accepted at its nominal time inside
/// the envelope when the run applies it at the nearest engine step (a phase shift of at most
/// half a time step).
pub const RAMP_0_ACCELERATION_SHARE: f64 = 0.95;

/// Which field of a command a refusal is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandField {
    /// `piston`.
    Piston,
    /// `amplitude_m`.
    Amplitude,
    /// `frequency_hz`.
    Frequency,
    /// `phase_rad`.
    Phase,
    /// `ramp_s` (a ramp too short, too long, or too fast for the envelope).
    Ramp,
    /// The queue of ramps is full.
    Queue,
}

/// Why a command is refused: the field and the reason (the ack's `reason`).
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// The field the refusal is about.
    pub field: CommandField,
    /// The reason, naming the field and its value (SI units).
    pub reason: String,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

fn refuse<T>(field: CommandField, reason: String) -> Result<T, Refusal> {
    Err(Refusal { field, reason })
}

/// The cell's fixed geometry that every command is checked against.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellLimits {
    /// Opposed pistons or the whole box.
    pub motion: CellMotion,
    /// Height of the vessel the pistons move in (m).
    pub vessel_height_m: f64,
    /// Closest the pistons may come: two grain diameters, 4 R_max (m).
    pub min_gap_m: f64,
}

impl CellLimits {
    /// The limits of a validated engine configuration.
    pub fn of(cfg: &SimConfig) -> Self {
        CellLimits {
            motion: cfg.cell.motion,
            vessel_height_m: cfg.cell.vessel_height_m,
            min_gap_m: 4.0 * cfg.max_radius_m(),
        }
    }
}

/// An accepted command, resolved: the new target of each piston it moves (`None`: the piston
/// goes on as it was), the ramp and when it starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accepted {
    /// New target of the bottom piston, if it moves.
    pub bottom: Option<DriveSetting>,
    /// New target of the top piston, if it moves.
    pub top: Option<DriveSetting>,
    /// The ramp (s): the command's, or for `ramp_s = 0` the shortest within the envelope (0
    /// when nothing changes).
    pub ramp_s: f64,
    /// When the ramp starts (s): now, or when the queued ramps of the moved pistons end.
    pub start_s: f64,
    /// A stop ([`is_stop`]) of drives that ramp: it clears the queue and fades the motion to
    /// rest from now ([`PistonDrive::stop`]) instead of queueing behind it.
    pub fade: bool,
}

/// Whether a command is the drive's safe command, a stop: both pistons to amplitude 0. A
/// stop is never refused for the queue: it drops every ramp that has not started and brings
/// the pistons to rest from the moment it arrives, fading out whatever runs (z, z', z''
/// continuous). Its own numbers are checked as any command's; with `ramp_s = 0` (the
/// shortest ramp) nothing else can refuse it.
pub fn is_stop(cmd: &DriveCommand) -> bool {
    cmd.piston == PistonSel::Both && cmd.amplitude_m == 0.0
}

fn check_finite(field: CommandField, name: &str, v: f64) -> Result<(), Refusal> {
    if v.is_finite() {
        Ok(())
    } else {
        refuse(field, format!("{name} is {v}: must be a finite number"))
    }
}

/// A number for a message: plain where it reads well, in exponent form where it is tiny or
/// huge (1e-300 would otherwise print 300 digits).
pub fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Checks the command's own numbers against the envelope, which needs no drive state: the
/// first part of [`validate`], which a protocol checks before its own rules.
pub fn check_numbers(cmd: &DriveCommand, envelope: &MotorEnvelope) -> Result<(), Refusal> {
    use CommandField as F;
    check_finite(F::Amplitude, "amplitude_m", cmd.amplitude_m)?;
    check_finite(F::Frequency, "frequency_hz", cmd.frequency_hz)?;
    check_finite(F::Ramp, "ramp_s", cmd.ramp_s)?;
    if let Some(p) = cmd.phase_rad {
        check_finite(F::Phase, "phase_rad", p)?;
    }
    if cmd.amplitude_m < 0.0 {
        return refuse(F::Amplitude, format!("amplitude_m = {} is negative", num(cmd.amplitude_m)));
    }
    if cmd.amplitude_m > envelope.max_amplitude_m {
        return refuse(
            F::Amplitude,
            format!(
                "amplitude_m = {} exceeds the motor envelope ({} m)",
                num(cmd.amplitude_m),
                envelope.max_amplitude_m
            ),
        );
    }
    if cmd.frequency_hz < envelope.min_frequency_hz || cmd.frequency_hz > envelope.max_frequency_hz {
        return refuse(
            F::Frequency,
            format!(
                "frequency_hz = {} is outside the motor envelope [{}, {}] Hz",
                num(cmd.frequency_hz),
                envelope.min_frequency_hz,
                envelope.max_frequency_hz
            ),
        );
    }
    if cmd.ramp_s < 0.0 || cmd.ramp_s > envelope.max_ramp_s {
        return refuse(
            F::Ramp,
            format!("ramp_s = {} is outside [0, {}] s", num(cmd.ramp_s), envelope.max_ramp_s),
        );
    }
    if cmd.ramp_s > 0.0 && cmd.ramp_s < MIN_RAMP_S {
        return refuse(
            F::Ramp,
            format!(
                "ramp_s = {} is shorter than the drive's shortest ramp ({MIN_RAMP_S} s): give 0 for the \
                 shortest ramp within the motor envelope, or at least {MIN_RAMP_S} s",
                num(cmd.ramp_s)
            ),
        );
    }
    let w = 2.0 * std::f64::consts::PI * cmd.frequency_hz;
    let peak = cmd.amplitude_m * w * w;
    if peak > envelope.max_acceleration_mps2 {
        return refuse(
            F::Amplitude,
            format!(
                "amplitude_m = {} at frequency_hz = {}: peak acceleration A(2πf)² = {peak:.1} m/s² \
                 exceeds the motor envelope ({} m/s²)",
                cmd.amplitude_m, cmd.frequency_hz, envelope.max_acceleration_mps2
            ),
        );
    }
    Ok(())
}

/// Checks a command against the envelope, the queue and the geometry of the cell, with the
/// drives as they are at `t_s`; returns what to apply ([`execute`]) or why it is refused.
///
/// The rule for the ramp (docs/ICD.md "Commands accepted by the twin"): the piston never
/// steps. `ramp_s = 0` asks for the shortest ramp: none if the command changes nothing, else
/// the shortest whole number of milliseconds (at least [`MIN_RAMP_S`]) whose peak |z''| stays
/// within [`RAMP_0_ACCELERATION_SHARE`] of the envelope. An explicit ramp is taken as given if
/// its peak |z''| stays within the envelope.
///
/// A command moves the pistons it addresses, and both when it changes the (common)
/// frequency; a piston it does not move goes on as it was. It queues behind the running or
/// queued ramps of the pistons it moves, at most [`MAX_PENDING_RAMPS`] of them.
pub fn validate(
    cmd: &DriveCommand,
    limits: &CellLimits,
    bottom: &PistonDrive,
    top: &PistonDrive,
    t_s: f64,
    envelope: &MotorEnvelope,
) -> Result<Accepted, Refusal> {
    use CommandField as F;
    check_numbers(cmd, envelope)?;
    if limits.motion == CellMotion::WholeBox && cmd.piston != PistonSel::Both {
        return refuse(F::Piston, "the whole-box cell moves as one: address piston 'both'".into());
    }
    // A command starts from each drive's final target (behind its queued ramps).
    let (now_b, now_t) = (bottom.target(), top.target());
    let new = |cur: DriveSetting, addressed: bool| DriveSetting {
        amplitude_m: if addressed { cmd.amplitude_m } else { cur.amplitude_m },
        frequency_hz: cmd.frequency_hz,
        phase_rad: if addressed { cmd.phase_rad.unwrap_or(cur.phase_rad) } else { cur.phase_rad },
    };
    let tb = new(now_b, cmd.piston.has_bottom());
    let tt = new(now_t, cmd.piston.has_top());
    let frequency_changes = cmd.frequency_hz != now_b.frequency_hz || cmd.frequency_hz != now_t.frequency_hz;
    let moves_b = cmd.piston.has_bottom() || frequency_changes;
    let moves_t = cmd.piston.has_top() || frequency_changes;
    let moved: Vec<(&str, &PistonDrive, DriveSetting)> =
        [(moves_b, "bottom", bottom, tb), (moves_t, "top", top, tt)]
            .into_iter()
            .filter_map(|(m, name, d, to)| m.then_some((name, d, to)))
            .collect();
    // The safe command is never refused for the queue. It fades what runs or is queued, unless
    // the drives already head for its setting with nothing queued behind (then it changes
    // nothing, as any command repeated).
    let safe = is_stop(cmd);
    let fade = safe
        && moved
            .iter()
            .any(|(_, d, to)| d.is_ramping(t_s) && !(d.pending_ramps(t_s) == 1 && d.target() == *to));
    if !safe {
        check_queue(&moved, t_s)?;
    }
    check_common_frequency(cmd, envelope, &[("bottom", tb), ("top", tt)])?;
    let start_s = if fade { t_s } else { moved.iter().map(|(_, d, _)| d.settled_at_s()).fold(t_s, f64::max) };
    let ramp_s = resolve_ramp(cmd.ramp_s, &moved, t_s, start_s, envelope, safe, fade)?;
    if !safe && start_s + ramp_s - t_s > MAX_QUEUED_S {
        return refuse(
            F::Queue,
            format!(
                "ramp_s = {}: queued behind ramps that end at t = {start_s:.3} s, it would end {:.1} s \
                 from now, beyond the drive's queue of {MAX_QUEUED_S} s: wait, or stop the drive",
                num(cmd.ramp_s),
                start_s + ramp_s - t_s
            ),
        );
    }
    if limits.motion == CellMotion::OpposedPistons {
        check_geometry(cmd, limits, bottom, top, tb, tt)?;
    }
    Ok(Accepted { bottom: moves_b.then_some(tb), top: moves_t.then_some(tt), ramp_s, start_s, fade })
}

/// At most [`MAX_PENDING_RAMPS`] ramps may be running or queued on a piston a command moves.
fn check_queue(moved: &[(&str, &PistonDrive, DriveSetting)], t_s: f64) -> Result<(), Refusal> {
    let pending = moved.iter().map(|(_, d, _)| d.pending_ramps(t_s)).max().unwrap_or(0);
    if pending >= MAX_PENDING_RAMPS {
        let last = moved.iter().map(|(_, d, _)| d.settled_at_s()).fold(t_s, f64::max);
        return refuse(
            CommandField::Queue,
            format!(
                "{pending} ramps are already queued (the last ends at t = {last:.3} s): wait for them, \
                 or stop the drive"
            ),
        );
    }
    Ok(())
}

/// The smallest whole number of milliseconds in 1 ..= `max_ms` for which `fits` holds, assuming
/// that it holds for every longer one once it holds: doubling until one fits, then bisecting
/// between the last that did not and the first that did.
fn shortest_ms(max_ms: u64, fits: impl Fn(u64) -> bool) -> Option<u64> {
    let mut hi = 1_u64;
    while !fits(hi) {
        if hi >= max_ms {
            return None;
        }
        hi = (hi * 2).min(max_ms);
    }
    let mut lo = hi / 2; // does not fit (or is 0)
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if fits(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The frequency is common: a piston the command does not address runs at it too.
fn check_common_frequency(
    cmd: &DriveCommand,
    envelope: &MotorEnvelope,
    targets: &[(&str, DriveSetting)],
) -> Result<(), Refusal> {
    let w = 2.0 * std::f64::consts::PI * cmd.frequency_hz;
    for (name, s) in targets {
        let peak = s.amplitude_m * w * w;
        if peak > envelope.max_acceleration_mps2 {
            return refuse(
                CommandField::Frequency,
                format!(
                    "frequency_hz = {} drives the {name} piston (A = {} m) at a peak acceleration \
                     A(2πf)² = {peak:.1} m/s², beyond the motor envelope ({} m/s²)",
                    cmd.frequency_hz, s.amplitude_m, envelope.max_acceleration_mps2
                ),
            );
        }
    }
    Ok(())
}

/// The ramp a command gets (see [`validate`]): the explicit one if the moved pistons stay in
/// the envelope over it, for 0 the shortest that does. A stop (`safe`) may take the envelope's
/// margin ([`STOP_ACCELERATION_MARGIN`]); with `fade` it fades what runs ([`PistonDrive::stop`]).
fn resolve_ramp(
    ramp_s: f64,
    moved: &[(&str, &PistonDrive, DriveSetting)],
    t_s: f64,
    start_s: f64,
    envelope: &MotorEnvelope,
    safe: bool,
    fade: bool,
) -> Result<f64, Refusal> {
    let worst = |ramp: f64| {
        moved
            .iter()
            .map(|(name, d, to)| (*name, ramp_peak_acceleration_mps2(d, t_s, start_s, *to, ramp, fade)))
            .fold(("", 0.0_f64), |w, p| if p.1 > w.1 { p } else { w })
    };
    let margin = if safe { 1.0 + STOP_ACCELERATION_MARGIN } else { 1.0 };
    if ramp_s > 0.0 {
        let (name, peak) = worst(ramp_s);
        if peak > margin * envelope.max_acceleration_mps2 {
            return refuse(
                CommandField::Ramp,
                format!(
                    "ramp_s = {ramp_s}: ramping the {name} piston this fast needs {peak:.1} m/s², beyond \
                     the motor envelope ({} m/s²): ramp more slowly",
                    envelope.max_acceleration_mps2
                ),
            );
        }
        return Ok(ramp_s);
    }
    if !fade && moved.iter().all(|(_, d, to)| d.target() == *to) {
        return Ok(0.0);
    }
    let max_ms = (envelope.max_ramp_s / MIN_RAMP_S).floor() as u64;
    let mut limits = vec![RAMP_0_ACCELERATION_SHARE * envelope.max_acceleration_mps2];
    if safe {
        limits.push(margin * envelope.max_acceleration_mps2);
    }
    for limit in limits {
        if let Some(ms) = shortest_ms(max_ms, |ms| worst(ms as f64 * MIN_RAMP_S).1 <= limit) {
            return Ok(ms as f64 * MIN_RAMP_S);
        }
    }
    refuse(
        CommandField::Ramp,
        format!(
            "ramp_s = 0: no ramp up to {} s keeps this change within the motor envelope ({} m/s²)",
            envelope.max_ramp_s, envelope.max_acceleration_mps2
        ),
    )
}

/// During a ramp each amplitude stays between its start and end values; require the worst
/// case, whatever the phases: the pistons never leave the vessel and never come closer than
/// two grain diameters.
fn check_geometry(
    cmd: &DriveCommand,
    limits: &CellLimits,
    bottom: &PistonDrive,
    top: &PistonDrive,
    tb: DriveSetting,
    tt: DriveSetting,
) -> Result<(), Refusal> {
    let ab = bottom.max_excursion_m().max(tb.amplitude_m);
    let at = top.max_excursion_m().max(tt.amplitude_m);
    let half_h = limits.vessel_height_m / 2.0;
    let (rest_b, rest_t) = (bottom.rest_m(), top.rest_m());
    let a = cmd.amplitude_m;
    if rest_b - ab < -half_h - 1e-12 {
        return refuse(
            CommandField::Amplitude,
            format!(
                "amplitude_m = {a}: the bottom piston would leave the cell: z = {:.4} m < {:.4} m",
                rest_b - ab,
                -half_h
            ),
        );
    }
    if rest_t + at > half_h + 1e-12 {
        return refuse(
            CommandField::Amplitude,
            format!(
                "amplitude_m = {a}: the top piston would leave the cell: z = {:.4} m > {half_h:.4} m",
                rest_t + at
            ),
        );
    }
    let min_gap = (rest_t - rest_b) - ab - at;
    if min_gap < limits.min_gap_m {
        return refuse(
            CommandField::Amplitude,
            format!(
                "amplitude_m = {a}: the pistons could come within {min_gap:.4} m of each other \
                 (need ≥ {:.4} m)",
                limits.min_gap_m
            ),
        );
    }
    Ok(())
}

/// Largest |z''| of `drive` over the ramp to `to` of a command at `t_s` that starts at
/// `start_s`, or with `fade` of a stop's fade from `t_s` (sampled at 2049 points of the ramp;
/// the steady part after it is checked separately).
fn ramp_peak_acceleration_mps2(
    drive: &PistonDrive,
    t_s: f64,
    start_s: f64,
    to: DriveSetting,
    ramp_s: f64,
    fade: bool,
) -> f64 {
    debug_assert!(ramp_s > 0.0, "a ramp of {ramp_s} s is not sampled");
    let mut d = drive.clone();
    let start = retarget(&mut d, t_s, start_s, to, ramp_s, fade);
    const SAMPLES: u32 = 2048;
    (0..=SAMPLES)
        .map(|k| d.kinematics(start + ramp_s * f64::from(k) / f64::from(SAMPLES)).a_mps2.abs())
        .fold(0.0, f64::max)
}

/// One piston's part of a command at `t_s`: behind its queue from `start_s`, or with `fade` a
/// stop's fade from `t_s`. Returns when its ramp starts.
fn retarget(d: &mut PistonDrive, t_s: f64, start_s: f64, to: DriveSetting, ramp_s: f64, fade: bool) -> f64 {
    if fade {
        d.stop(t_s, to, ramp_s)
    } else {
        d.retarget_after(t_s, start_s, to, ramp_s)
    }
}

/// Applies an accepted command to the drives it moves, at `t_s` (the time it was validated).
pub fn execute(a: &Accepted, t_s: f64, bottom: &mut PistonDrive, top: &mut PistonDrive) {
    for (to, d) in [(a.bottom, bottom), (a.top, top)] {
        if let Some(to) = to {
            retarget(d, t_s, a.start_s, to, a.ramp_s, a.fade);
        }
    }
}

/// Sets both drives of a freshly built engine at rest (amplitude 0, the preset's frequency
/// and phases) from t = 0: a protocol run starts with the pistons still, without a command.
/// The engine's configuration keeps the preset's nominal drive (it sets k_n).
pub fn start_at_rest(engine: &mut dyn Engine) {
    debug_assert_eq!(engine.step_index(), 0, "the drives are set at rest before the first step");
    let walls = engine.walls_mut();
    for d in [&mut walls.bottom, &mut walls.top] {
        *d = PistonDrive::new(d.rest_m(), DriveSetting { amplitude_m: 0.0, ..d.target() });
    }
}

/// Validates a command against the engine's cell and drives now.
pub fn validate_on(
    cmd: &DriveCommand,
    engine: &dyn Engine,
    envelope: &MotorEnvelope,
) -> Result<Accepted, Refusal> {
    let walls = engine.walls();
    validate(cmd, &CellLimits::of(engine.config()), &walls.bottom, &walls.top, engine.time_s(), envelope)
}

/// Validates and applies a command at the engine's current time (or, behind a running ramp,
/// when that ramp ends: the ack's `effective_t_s`); always returns the ack.
pub fn apply(cmd: &DriveCommand, engine: &mut dyn Engine, envelope: &MotorEnvelope) -> CommandAck {
    let t = engine.time_s();
    match validate_on(cmd, engine, envelope) {
        Ok(a) => {
            let walls = engine.walls_mut();
            execute(&a, t, &mut walls.bottom, &mut walls.top);
            CommandAck {
                id: cmd.id,
                accepted: true,
                reason: String::new(),
                effective_t_s: a.start_s,
                received_t_s: t,
            }
        }
        Err(r) => {
            CommandAck { id: cmd.id, accepted: false, reason: r.reason, effective_t_s: t, received_t_s: t }
        }
    }
}

/// A command as it arrives on the wire (spacegrains_msgs/DriveCommand): the piston is a
/// code, and `phase_rad` NaN means "keep the phase". Validates the code and applies the
/// command; an unknown piston code is rejected with the reason, changing nothing.
#[allow(clippy::too_many_arguments)]
pub fn apply_wire(
    id: u32,
    piston_code: u8,
    amplitude_m: f64,
    frequency_hz: f64,
    phase_rad: f64,
    ramp_s: f64,
    engine: &mut dyn Engine,
    envelope: &MotorEnvelope,
) -> CommandAck {
    let Some(piston) = PistonSel::from_code(piston_code) else {
        return CommandAck {
            id,
            accepted: false,
            reason: format!("piston = {piston_code}: unknown piston code (0 bottom, 1 top, 2 both)"),
            effective_t_s: engine.time_s(),
            received_t_s: engine.time_s(),
        };
    };
    let phase_rad = if phase_rad.is_nan() { None } else { Some(phase_rad) };
    apply(&DriveCommand { id, piston, amplitude_m, frequency_hz, phase_rad, ramp_s }, engine, envelope)
}

#[cfg(test)]
mod wire_tests {
    use super::*;
    use granular::{CellPreset, SoftSphereEngine};

    #[test]
    fn unknown_piston_code_is_rejected_and_changes_nothing() {
        let Ok(mut e) = SoftSphereEngine::new(CellPreset::set_s(50).config()) else {
            panic!("set S engine");
        };
        let env = MotorEnvelope::default();
        let before = e.walls().clone();
        let ack = apply_wire(9, 7, 0.002, 10.0, f64::NAN, 0.1, &mut e, &env);
        assert!(!ack.accepted);
        assert!(ack.reason.contains("piston"), "{}", ack.reason);
        assert_eq!(&before, e.walls());
        let ok = apply_wire(10, 2, 0.002, 10.0, f64::NAN, 0.1, &mut e, &env);
        assert!(ok.accepted, "{ok:?}");
        assert_eq!(e.walls().bottom.target().amplitude_m, 0.002);
    }
}

#[cfg(test)]
mod tests {
    //! Telecommand validation and acknowledgement (docs/ICD.md "Commands accepted by the twin":
    //! validated against the cell geometry and the motor envelope; a rejected command changes
    //! nothing and says why; frequency is common to both pistons).
    use super::*;
    use granular::{CellPreset, EngineError, SoftSphereEngine, Walls};

    pub(super) type TestResult = Result<(), EngineError>;

    /// Set S (PHYSICS.md §2.3: L = 40 mm in a 60 mm vessel, A = 5 mm, f = 10 Hz, φ 0 / π) with
    /// 100 grains, 500 steps in so that t > 0.
    pub(super) fn set_s_engine() -> Result<SoftSphereEngine, EngineError> {
        let mut e = SoftSphereEngine::new(CellPreset::set_s(100).config())?;
        e.run_steps(500)?;
        Ok(e)
    }

    fn cmd(
        piston: PistonSel,
        amplitude_m: f64,
        frequency_hz: f64,
        phase: Option<f64>,
        ramp_s: f64,
    ) -> DriveCommand {
        DriveCommand { id: 17, piston, amplitude_m, frequency_hz, phase_rad: phase, ramp_s }
    }

    /// A rejected command leaves both drives exactly as they were (every field, and what they
    /// do now and later), is acknowledged with accepted = false at the engine's time, and its
    /// reason names `field`.
    fn assert_rejected(engine: &mut SoftSphereEngine, env: &MotorEnvelope, c: DriveCommand, field: &str) {
        let before: Walls = engine.walls().clone();
        let t = engine.time_s();
        let ack = apply(&c, engine, env);
        assert!(!ack.accepted, "{c:?} was accepted");
        assert_eq!((ack.id, ack.effective_t_s), (c.id, t), "{ack:?}");
        assert!(ack.reason.contains(field), "reason {:?} of {c:?} does not name {field}", ack.reason);
        let after = engine.walls();
        assert_eq!(&before, after, "{c:?} changed the walls");
        for (b, a) in [(&before.bottom, &after.bottom), (&before.top, &after.top)] {
            assert_eq!(b.target(), a.target());
            for later in [t, t + 0.037, t + 1.0, t + 100.0] {
                assert_eq!(b.setting_at(later), a.setting_at(later));
                assert_eq!(b.kinematics(later), a.kinematics(later));
            }
        }
        assert_eq!(engine.time_s(), t);
    }

    #[test]
    fn invalid_numbers_and_envelope_violations_are_rejected_and_change_nothing() -> TestResult {
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let both = PistonSel::Both;
        // Envelope (defaults): A ≤ 10 mm, 0 ≤ f ≤ 60 Hz, ramp in [0, 600] s, Aω² ≤ 400 m/s².
        assert_rejected(&mut e, &env, cmd(both, 0.0105, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(PistonSel::Top, 0.0105, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(both, f64::NAN, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(both, f64::INFINITY, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(both, -0.001, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(both, 0.004, f64::NAN, None, 1.0), "frequency_hz");
        assert_rejected(&mut e, &env, cmd(both, 0.004, f64::INFINITY, None, 1.0), "frequency_hz");
        assert_rejected(&mut e, &env, cmd(both, 0.004, f64::NEG_INFINITY, None, 1.0), "frequency_hz");
        assert_rejected(&mut e, &env, cmd(both, 0.004, -1.0, None, 1.0), "frequency_hz");
        assert_rejected(&mut e, &env, cmd(both, 0.001, 61.0, None, 1.0), "frequency_hz");
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, Some(f64::NAN), 1.0), "phase_rad");
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, -0.1), "ramp_s");
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, f64::NAN), "ramp_s");
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, 601.0), "ramp_s");
        // 5 mm at 45 Hz: Aω² = 0.005·(2π·45)² = 399.7 m/s² is inside; 5 mm at 46 Hz (417.7) is not.
        assert_rejected(&mut e, &env, cmd(both, 0.005, 46.0, None, 1.0), "amplitude_m");
        assert!(validate_on(&cmd(both, 0.005, 45.0, None, 1.0), &e, &env).is_ok());
        Ok(())
    }

    /// Largest |z''| of a drive over [t0, t1] (sampled every 10 µs).
    pub(super) fn peak_acceleration_mps2(d: &PistonDrive, t0: f64, t1: f64) -> f64 {
        let n = ((t1 - t0) / 1e-5).ceil() as u32;
        (0..=n)
            .map(|k| d.kinematics(t0 + (t1 - t0) * f64::from(k) / f64::from(n)).a_mps2.abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn ramp_0_is_the_shortest_ramp_within_the_envelope_never_a_step() -> TestResult {
        // Set S runs at A = 5 mm, f = 10 Hz. `ramp_s = 0` with a new amplitude is not a step:
        // the drive takes the shortest whole-millisecond ramp whose peak |z''| stays within 95 %
        // of the envelope, so the piston stays C² and inside the envelope.
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let both = PistonSel::Both;
        let t = e.time_s();
        let z_before = e.walls().bottom.kinematics(t);
        let a = validate_on(&cmd(both, 0.0, 10.0, None, 0.0), &e, &env).unwrap_or_else(|r| panic!("{r}"));
        let ms = a.ramp_s * 1e3;
        assert!(a.ramp_s >= MIN_RAMP_S && (ms - ms.round()).abs() < 1e-9, "{a:?}");
        // One millisecond less would need more than 95 % of the envelope.
        let shorter = cmd(both, 0.0, 10.0, None, a.ramp_s - MIN_RAMP_S);
        if shorter.ramp_s >= MIN_RAMP_S {
            let walls = e.walls();
            let mut b = walls.bottom.clone();
            b.retarget(t, DriveSetting { amplitude_m: 0.0, ..b.target() }, shorter.ramp_s);
            let mut tp = walls.top.clone();
            tp.retarget(t, DriveSetting { amplitude_m: 0.0, ..tp.target() }, shorter.ramp_s);
            let worst = peak_acceleration_mps2(&b, t, t + shorter.ramp_s).max(peak_acceleration_mps2(
                &tp,
                t,
                t + shorter.ramp_s,
            ));
            assert!(worst > 0.9 * env.max_acceleration_mps2, "{} ms was enough: {worst} m/s²", ms - 1.0);
        }
        let ack = apply(&cmd(both, 0.0, 10.0, None, 0.0), &mut e, &env);
        assert!(ack.accepted && ack.effective_t_s == t, "{ack:?}");
        let w = e.walls();
        // Continuous in z and v at the start, inside the envelope over the ramp, at rest after.
        let z_after = w.bottom.kinematics(t);
        assert!((z_after.z_m - z_before.z_m).abs() < 1e-15 && (z_after.v_mps - z_before.v_mps).abs() < 1e-12);
        let peak = peak_acceleration_mps2(&w.bottom, t, t + a.ramp_s).max(peak_acceleration_mps2(
            &w.top,
            t,
            t + a.ramp_s,
        ));
        assert!(peak <= env.max_acceleration_mps2, "{peak} m/s²");
        let end = w.bottom.kinematics(t + a.ramp_s + 1e-9);
        assert!(end.v_mps.abs() < 1e-9 && (end.z_m - w.bottom.rest_m()).abs() < 1e-12, "{end:?}");
        // The same setting again with ramp 0 changes nothing and takes no time.
        let again = validate_on(&cmd(both, 0.0, 10.0, None, 0.0), &e, &env).unwrap_or_else(|r| panic!("{r}"));
        assert_eq!(again.ramp_s, 0.0);
        Ok(())
    }

    #[test]
    fn steps_and_too_fast_ramps_are_rejected_and_queues_are_bounded() -> TestResult {
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let both = PistonSel::Both;
        // Below the shortest ramp: a 1e-300 s ramp is a step of the piston, refused.
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, 1e-300), "ramp_s");
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, 0.0009), "ramp_s");
        assert!(validate_on(&cmd(both, 0.005, 10.0, None, 0.0), &e, &env).is_ok());
        // 5 → 10 mm in 2 ms: z'' = A'' sin Θ + 2A'Θ' cos Θ + …, with |A'| up to 15/8·ΔA/T =
        // 4.7 m/s and |A''| up to 10/√3·ΔA/T² = 7.2e3 m/s²; Θ moves by only 0.13 rad, so one of
        // the two terms dominates somewhere on the ramp and the peak exceeds ≈ 550 m/s² > 400
        // whatever the phase: rejected with the peak. Over 0.5 s it is gentle.
        assert_rejected(&mut e, &env, cmd(both, 0.010, 10.0, None, 0.002), "ramp_s");
        let ack = apply(&cmd(both, 0.010, 10.0, None, 0.002), &mut e, &env);
        assert!(ack.reason.contains("m/s²") && ack.reason.contains("ramp more slowly"), "{ack:?}");
        assert!(validate_on(&cmd(both, 0.010, 10.0, None, 0.5), &e, &env).is_ok());
        // Ramps queue behind each other, at most MAX_PENDING_RAMPS of them.
        for k in 0..MAX_PENDING_RAMPS {
            let a = if k % 2 == 0 { 0.004 } else { 0.005 };
            let ack = apply(&cmd(both, a, 10.0, None, 0.1), &mut e, &env);
            assert!(ack.accepted, "ramp {k}: {ack:?}");
        }
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, 0.1), "queued");
        let r = validate_on(&cmd(both, 0.004, 10.0, None, 0.1), &e, &env);
        assert!(matches!(r, Err(Refusal { field: CommandField::Queue, .. })), "{r:?}");
        Ok(())
    }

    #[test]
    fn a_command_moves_only_the_pistons_it_addresses_unless_the_frequency_changes() -> TestResult {
        // Bottom to 4 mm over 0.3 s, then top to 3 mm over 0.2 s at the same instant: the top
        // does not queue behind the bottom's ramp (both start now). A frequency change moves
        // both, and starts when both are free.
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let t = e.time_s();
        let top_before = e.walls().top.clone();
        let a = apply(&cmd(PistonSel::Bottom, 0.004, 10.0, None, 0.3), &mut e, &env);
        assert!(a.accepted && a.effective_t_s == t, "{a:?}");
        assert_eq!(&e.walls().top, &top_before, "the top piston was not addressed");
        let b = apply(&cmd(PistonSel::Top, 0.003, 10.0, None, 0.2), &mut e, &env);
        assert!(b.accepted && b.effective_t_s == t, "{b:?}");
        let c = apply(&cmd(PistonSel::Top, 0.003, 12.0, None, 0.1), &mut e, &env);
        assert!(c.accepted && (c.effective_t_s - (t + 0.3)).abs() < 1e-12, "{c:?}");
        let w = e.walls();
        assert_eq!((w.bottom.target().frequency_hz, w.top.target().frequency_hz), (12.0, 12.0));
        // Both frequency ramps start together: the common frequency stays common.
        for dt in [0.31, 0.35, 0.39, 0.5] {
            assert_eq!(w.bottom.setting_at(t + dt).frequency_hz, w.top.setting_at(t + dt).frequency_hz);
        }
        Ok(())
    }

    #[test]
    fn common_frequency_is_checked_against_the_piston_not_addressed() -> TestResult {
        // Bottom to 1 mm at 60 Hz is within the envelope for the bottom piston (142 m/s²), but
        // the top piston keeps its 5 mm and runs at 60 Hz too: 0.005·(2π·60)² = 711 m/s² > 400.
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        assert_rejected(&mut e, &env, cmd(PistonSel::Bottom, 0.001, 60.0, None, 1.0), "frequency_hz");
        assert_rejected(&mut e, &env, cmd(PistonSel::Top, 0.001, 60.0, None, 1.0), "frequency_hz");
        assert!(validate_on(&cmd(PistonSel::Both, 0.001, 60.0, None, 1.0), &e, &env).is_ok());
        Ok(())
    }

    #[test]
    fn geometry_violations_are_rejected_and_change_nothing() -> TestResult {
        // Set S rests at ∓20 mm in a ±30 mm vessel: an amplitude above 10 mm takes a piston out
        // of the vessel. A wider amplitude envelope lets the geometry check (not the motor
        // check) answer.
        let mut e = set_s_engine()?;
        let wide = MotorEnvelope { max_amplitude_m: 0.05, max_acceleration_mps2: 1e4, ..Default::default() };
        assert_rejected(&mut e, &wide, cmd(PistonSel::Bottom, 0.0101, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &wide, cmd(PistonSel::Top, 0.0101, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &wide, cmd(PistonSel::Both, 0.0101, 10.0, None, 1.0), "amplitude_m");
        let ack = apply(&cmd(PistonSel::Top, 0.0101, 10.0, None, 1.0), &mut e, &wide);
        assert!(ack.reason.contains("top piston would leave"), "{ack:?}");
        assert!(validate_on(&cmd(PistonSel::Both, 0.010, 10.0, None, 1.0), &e, &wide).is_ok());
        // The same cell with L = 20 mm and A = 2 mm (rests ∓10 mm): both at 9.5 mm keep the
        // pistons in the vessel (|z| ≤ 19.5 mm) but let them come within L − 2A = 1 mm < 4R = 2 mm.
        let mut cfg = CellPreset::set_s(100).config();
        cfg.cell.piston_gap_m = 0.020;
        cfg.cell.bottom.amplitude_m = 0.002;
        cfg.cell.top.amplitude_m = 0.002;
        let mut e = SoftSphereEngine::new(cfg)?;
        e.run_steps(100)?;
        let env = MotorEnvelope::default();
        assert_rejected(&mut e, &env, cmd(PistonSel::Both, 0.0095, 10.0, None, 1.0), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(PistonSel::Bottom, 0.0165, 10.0, None, 1.0), "amplitude_m");
        let ack = apply(&cmd(PistonSel::Both, 0.0095, 10.0, None, 1.0), &mut e, &env);
        assert!(ack.reason.contains("come within"), "{ack:?}");
        // 8.9 mm each: min gap 20 − 17.8 = 2.2 mm ≥ 2 mm, accepted.
        assert!(validate_on(&cmd(PistonSel::Both, 0.0089, 10.0, None, 1.0), &e, &env).is_ok());
        Ok(())
    }

    #[test]
    fn whole_box_cell_rejects_a_single_piston() -> TestResult {
        // Falcon replica (PHYSICS.md §2.2): the rigid box moves as one, A = 2.5 mm at 30 Hz.
        let mut e = SoftSphereEngine::new(CellPreset::FalconReplica { n: 100 }.config())?;
        e.run_steps(100)?;
        let env = MotorEnvelope::default();
        assert_rejected(&mut e, &env, cmd(PistonSel::Bottom, 0.002, 30.0, None, 0.1), "piston");
        assert_rejected(&mut e, &env, cmd(PistonSel::Top, 0.002, 30.0, None, 0.1), "piston");
        let ack = apply(&cmd(PistonSel::Both, 0.002, 30.0, None, 0.1), &mut e, &env);
        assert!(ack.accepted, "{ack:?}");
        Ok(())
    }

    #[test]
    fn accepted_command_is_acked_at_engine_time_and_sets_the_target() -> TestResult {
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let t = e.time_s();
        assert!(t > 0.0);
        let z_before = (e.walls().bottom.kinematics(t).z_m, e.walls().top.kinematics(t).z_m);
        let c = DriveCommand { id: 42, ..cmd(PistonSel::Both, 0.003, 12.0, Some(0.5), 0.2) };
        let ack = apply(&c, &mut e, &env);
        assert_eq!(
            ack,
            CommandAck { id: 42, accepted: true, reason: String::new(), effective_t_s: t, received_t_s: t }
        );
        let target = DriveSetting { amplitude_m: 0.003, frequency_hz: 12.0, phase_rad: 0.5 };
        let w = e.walls();
        assert_eq!((w.bottom.target(), w.top.target()), (target, target));
        assert_eq!((w.bottom.ramp_progress(t), w.top.ramp_progress(t)), (0.0, 0.0));
        // The ramp starts where the pistons are (|Δz| < 1e-15 m) and ends on the target.
        assert!((w.bottom.kinematics(t).z_m - z_before.0).abs() < 1e-15);
        assert!((w.top.kinematics(t).z_m - z_before.1).abs() < 1e-15);
        assert_eq!(w.bottom.ramp_progress(t + 0.2 + 1e-9), 1.0);
        let end = w.bottom.setting_at(t + 0.2 + 1e-9);
        assert!((end.amplitude_m - 0.003).abs() < 1e-15 && (end.frequency_hz - 12.0).abs() < 1e-13);

        // One piston, phase kept, sent while the first ramp still runs: it queues behind it
        // (effective when that ramp ends, t + 0.2 s). The top goes to 4 mm with its phase;
        // the bottom keeps its target amplitude and phase, and both take the common 15 Hz.
        e.run_steps(300)?;
        let (now_b, now_t) = (e.walls().bottom.target(), e.walls().top.target());
        let ack = apply(&cmd(PistonSel::Top, 0.004, 15.0, None, 0.1), &mut e, &env);
        assert!(
            ack.accepted && ack.reason.is_empty() && (ack.effective_t_s - (t + 0.2)).abs() < 1e-12,
            "{ack:?}"
        );
        let w = e.walls();
        assert_eq!(
            w.top.target(),
            DriveSetting { amplitude_m: 0.004, frequency_hz: 15.0, phase_rad: now_t.phase_rad }
        );
        assert_eq!(
            w.bottom.target(),
            DriveSetting { amplitude_m: now_b.amplitude_m, frequency_hz: 15.0, phase_rad: now_b.phase_rad }
        );
        Ok(())
    }

    #[test]
    fn rejected_command_during_a_ramp_leaves_the_ramp_running() -> TestResult {
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        assert!(apply(&cmd(PistonSel::Both, 0.002, 15.0, None, 0.3), &mut e, &env).accepted);
        e.run_steps(200)?;
        assert_rejected(&mut e, &env, cmd(PistonSel::Both, f64::NAN, 15.0, None, 0.3), "amplitude_m");
        assert_rejected(&mut e, &env, cmd(PistonSel::Bottom, 0.003, 60.0, None, 0.3), "frequency_hz");
        Ok(())
    }

    #[test]
    fn piston_wire_codes() {
        // spacegrains_msgs/DriveCommand: 0 bottom, 1 top, 2 both; anything else is unknown
        // (the bus layer acknowledges it as rejected).
        assert_eq!(PistonSel::from_code(0), Some(PistonSel::Bottom));
        assert_eq!(PistonSel::from_code(1), Some(PistonSel::Top));
        assert_eq!(PistonSel::from_code(2), Some(PistonSel::Both));
        assert_eq!(PistonSel::from_code(3), None);
        assert_eq!(PistonSel::from_code(7), None);
        assert_eq!(PistonSel::from_code(255), None);
    }
}

#[cfg(test)]
mod queue_tests {
    //! The queue's limits and the safe command (docs/ICD.md "Commands accepted by the twin"):
    //! the queue holds at most 16 ramps and 600 s; a stop is never refused for the queue, drops
    //! what has not started and fades what runs to rest, with z, z' and z'' continuous.
    use super::tests::{peak_acceleration_mps2, set_s_engine, TestResult};
    use super::*;

    fn cmd(id: u32, amplitude_m: f64, frequency_hz: f64, ramp_s: f64) -> DriveCommand {
        DriveCommand { id, piston: PistonSel::Both, amplitude_m, frequency_hz, phase_rad: None, ramp_s }
    }

    /// z, z', z'' at t are the same just before and just after (within what they change over
    /// 2 ps at 2 m/s, 5·10³ m/s² and a jerk of 5·10¹⁰ m/s³).
    fn assert_continuous(d: &PistonDrive, t: f64) {
        let (a, b) = (d.kinematics(t - 1e-12), d.kinematics(t + 1e-12));
        assert!((a.z_m - b.z_m).abs() < 4e-12, "z jumps at {t}: {a:?} {b:?}");
        assert!((a.v_mps - b.v_mps).abs() < 1e-8, "v jumps at {t}: {a:?} {b:?}");
        assert!((a.a_mps2 - b.a_mps2).abs() < 1e-1, "a jumps at {t}: {a:?} {b:?}");
    }

    #[test]
    fn the_queue_holds_at_most_600_s_and_acks_carry_the_receive_time() -> TestResult {
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let t = e.time_s();
        let first = apply(&cmd(1, 0.004, 10.0, 400.0), &mut e, &env);
        assert!(first.accepted && first.effective_t_s == t && first.received_t_s == t, "{first:?}");
        // Behind the 400 s ramp, 150 s more fits (550 s from now) and 250 s does not (650 s).
        let second = apply(&cmd(2, 0.005, 10.0, 150.0), &mut e, &env);
        assert!(second.accepted, "{second:?}");
        assert!((second.effective_t_s - (t + 400.0)).abs() < 1e-9 && second.received_t_s == t, "{second:?}");
        let before = e.walls().clone();
        let third = apply(&cmd(3, 0.004, 10.0, 250.0), &mut e, &env);
        assert!(!third.accepted && third.reason.contains("600 s"), "{third:?}");
        assert_eq!(&before, e.walls(), "a refused command changed the drive");
        let r = validate_on(&cmd(3, 0.004, 10.0, 250.0), &e, &env);
        assert!(matches!(r, Err(Refusal { field: CommandField::Queue, .. })), "{r:?}");
        Ok(())
    }

    #[test]
    fn a_stop_is_accepted_with_a_full_queue_and_fades_a_running_ramp_to_rest() -> TestResult {
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        // Fill the queue: 16 ramps of 30 s, then every other command is refused.
        for k in 0..MAX_PENDING_RAMPS as u32 {
            let ack = apply(&cmd(k + 1, if k % 2 == 0 { 0.004 } else { 0.005 }, 10.0, 30.0), &mut e, &env);
            assert!(ack.accepted, "{ack:?}");
        }
        assert!(!apply(&cmd(90, 0.003, 10.0, 1.0), &mut e, &env).accepted);
        // 10 s into the first ramp (5 → 4 mm), the stop arrives.
        e.run_steps((10.0 / e.dt_s()).round() as u64)?;
        let t = e.time_s();
        let ack = apply(&cmd(99, 0.0, 10.0, 0.0), &mut e, &env);
        assert!(ack.accepted && ack.effective_t_s == t && ack.received_t_s == t, "{ack:?}");
        let w = e.walls().clone();
        let end = w.bottom.settled_at_s();
        assert!(end > t && end - t < 0.1, "the stop takes {} s", end - t);
        for d in [&w.bottom, &w.top] {
            assert_continuous(d, t);
            assert_continuous(d, end);
            let peak = peak_acceleration_mps2(d, t, end);
            assert!(peak <= env.max_acceleration_mps2, "{peak} m/s²");
            let rest = d.kinematics(end + 0.05);
            assert!((rest.z_m - d.rest_m()).abs() < 1e-15 && rest.v_mps == 0.0, "{rest:?}");
            assert_eq!(d.target().amplitude_m, 0.0);
            assert_eq!(d.pending_ramps(end), 0, "the queued ramps were dropped");
        }
        // The queue is free again: the next command starts when the stop ends.
        let next = apply(&cmd(100, 0.003, 10.0, 1.0), &mut e, &env);
        assert!(next.accepted && (next.effective_t_s - end).abs() < 1e-12, "{next:?}");
        Ok(())
    }

    #[test]
    fn a_stop_at_the_edge_of_the_envelope_is_accepted() -> TestResult {
        // 10 mm at the frequency where Aω² is the envelope's 400 m/s²: any smooth fade overshoots
        // 400 by a little, so a stop takes the envelope's 1 % margin rather than being refused.
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let f = (1.0 - 1e-9) * (env.max_acceleration_mps2 / 0.010).sqrt() / (2.0 * std::f64::consts::PI);
        assert!(apply(&cmd(1, 0.008, f, 2.0), &mut e, &env).accepted);
        let ack = apply(&cmd(2, 0.010, f, 2.0), &mut e, &env);
        assert!(ack.accepted, "{ack:?}");
        // While the second ramp is queued, and once everything is steady at the envelope.
        for wait_s in [1.0, 4.5] {
            let mut probe = set_s_engine()?;
            assert!(apply(&cmd(1, 0.008, f, 2.0), &mut probe, &env).accepted);
            assert!(apply(&cmd(2, 0.010, f, 2.0), &mut probe, &env).accepted);
            probe.run_steps((wait_s / probe.dt_s()).round() as u64)?;
            let t = probe.time_s();
            let stop = apply(&cmd(3, 0.0, f, 0.0), &mut probe, &env);
            assert!(stop.accepted, "after {wait_s} s: {stop:?}");
            let w = probe.walls();
            let peak = peak_acceleration_mps2(&w.bottom, t, w.bottom.settled_at_s());
            assert!(peak <= (1.0 + STOP_ACCELERATION_MARGIN) * env.max_acceleration_mps2, "{peak} m/s²");
            assert_continuous(&w.bottom, t);
        }
        Ok(())
    }

    #[test]
    fn a_stop_of_a_steady_drive_is_the_plain_ramp_to_rest() -> TestResult {
        // Nothing queued: the stop is an ordinary ramp of the amplitude to 0 (the same bits as
        // before stops could fade, so recordings of protocols that stop a steady drive keep).
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let t = e.time_s();
        let mut expected = e.walls().bottom.clone();
        expected.retarget(t, DriveSetting { amplitude_m: 0.0, ..expected.target() }, 0.25);
        assert!(apply(&cmd(1, 0.0, 10.0, 0.25), &mut e, &env).accepted);
        assert_eq!(e.walls().bottom, expected);
        Ok(())
    }
}
