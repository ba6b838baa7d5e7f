//! Telecommands of the drive: per-piston amplitude and phase, common frequency, ramp time;
//! validated against the cell geometry and the motor envelope, always acknowledged
//! (docs/ICD.md "Commands accepted by the twin").

use serde::{Deserialize, Serialize};

use crate::engine::{CellMotion, DriveSetting, Engine, PistonDrive};

/// Which piston(s) a command addresses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PistonSel {
    /// The bottom piston.
    Bottom,
    /// The top piston.
    Top,
    /// Both pistons.
    Both,
}

impl PistonSel {
    /// From the wire code of spacegrains_msgs/DriveCommand (0 bottom, 1 top, 2 both).
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(PistonSel::Bottom),
            1 => Some(PistonSel::Top),
            2 => Some(PistonSel::Both),
            _ => None,
        }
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
}

/// Most ramps that may be queued or running at once; a command beyond is rejected (a flood
/// of ramped commands would otherwise queue without bound).
pub const MAX_PENDING_RAMPS: usize = 16;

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

fn check_finite(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(format!("{name} is {v}: must be a finite number"))
    }
}

/// Checks a command against the envelope and the geometry of the engine's cell; returns the
/// bottom and top target settings if it is acceptable, the reason otherwise.
pub fn validate(
    cmd: &DriveCommand,
    engine: &dyn Engine,
    envelope: &MotorEnvelope,
) -> Result<(DriveSetting, DriveSetting), String> {
    check_finite("amplitude_m", cmd.amplitude_m)?;
    check_finite("frequency_hz", cmd.frequency_hz)?;
    check_finite("ramp_s", cmd.ramp_s)?;
    if let Some(p) = cmd.phase_rad {
        check_finite("phase_rad", p)?;
    }
    if cmd.amplitude_m < 0.0 {
        return Err(format!("amplitude_m = {} is negative", cmd.amplitude_m));
    }
    if cmd.amplitude_m > envelope.max_amplitude_m {
        return Err(format!(
            "amplitude_m = {} exceeds the motor envelope ({} m)",
            cmd.amplitude_m, envelope.max_amplitude_m
        ));
    }
    if cmd.frequency_hz < envelope.min_frequency_hz || cmd.frequency_hz > envelope.max_frequency_hz {
        return Err(format!(
            "frequency_hz = {} is outside the motor envelope [{}, {}] Hz",
            cmd.frequency_hz, envelope.min_frequency_hz, envelope.max_frequency_hz
        ));
    }
    if cmd.ramp_s < 0.0 || cmd.ramp_s > envelope.max_ramp_s {
        return Err(format!("ramp_s = {} is outside [0, {}] s", cmd.ramp_s, envelope.max_ramp_s));
    }
    let w = 2.0 * std::f64::consts::PI * cmd.frequency_hz;
    let peak = cmd.amplitude_m * w * w;
    if peak > envelope.max_acceleration_mps2 {
        return Err(format!(
            "amplitude_m = {} at frequency_hz = {}: peak acceleration A(2πf)² = {peak:.1} m/s² \
             exceeds the motor envelope ({} m/s²)",
            cmd.amplitude_m, cmd.frequency_hz, envelope.max_acceleration_mps2
        ));
    }
    let cfg = engine.config();
    let pending = engine.walls().bottom.pending_ramps(engine.time_s());
    if pending >= MAX_PENDING_RAMPS {
        return Err(format!(
            "{pending} ramps are already queued (the last ends at t = {:.3} s): wait for them",
            engine.walls().bottom.settled_at_s()
        ));
    }
    if cfg.cell.motion == CellMotion::WholeBox && cmd.piston != PistonSel::Both {
        return Err("the whole-box cell moves as one: address piston 'both'".into());
    }
    let walls = engine.walls();
    // A command queues behind a running ramp: it starts from the drive's final target.
    let now_b = walls.bottom.target();
    let now_t = walls.top.target();
    let new = |cur: DriveSetting, addressed: bool| DriveSetting {
        amplitude_m: if addressed { cmd.amplitude_m } else { cur.amplitude_m },
        frequency_hz: cmd.frequency_hz,
        phase_rad: if addressed { cmd.phase_rad.unwrap_or(cur.phase_rad) } else { cur.phase_rad },
    };
    let tb = new(now_b, cmd.piston != PistonSel::Top);
    let tt = new(now_t, cmd.piston != PistonSel::Bottom);
    // The frequency is common: a piston the command does not address runs at it too.
    for (name, s) in [("bottom", tb), ("top", tt)] {
        let peak = s.amplitude_m * w * w;
        if peak > envelope.max_acceleration_mps2 {
            return Err(format!(
                "frequency_hz = {} drives the {name} piston (A = {} m) at a peak acceleration \
                 A(2πf)² = {peak:.1} m/s², beyond the motor envelope ({} m/s²)",
                cmd.frequency_hz, s.amplitude_m, envelope.max_acceleration_mps2
            ));
        }
    }
    // The ramp itself must stay inside the envelope: a short ramp (or none) that changes the
    // setting would jerk, or step, the piston.
    let t = engine.time_s();
    for (name, drive, to) in [("bottom", &walls.bottom, tb), ("top", &walls.top, tt)] {
        let peak = ramp_peak_acceleration_mps2(drive, t, to, cmd.ramp_s);
        if peak > envelope.max_acceleration_mps2 {
            return Err(if peak.is_finite() {
                format!(
                    "ramp_s = {}: ramping the {name} piston this fast needs {peak:.1} m/s², beyond \
                     the motor envelope ({} m/s²): ramp more slowly",
                    cmd.ramp_s, envelope.max_acceleration_mps2
                )
            } else {
                format!(
                    "ramp_s = {}: the {name} piston's setting would change without a ramp, a step \
                     of the piston: give ramp_s > 0",
                    cmd.ramp_s
                )
            });
        }
    }
    if cfg.cell.motion == CellMotion::OpposedPistons {
        // During the ramp each amplitude stays between its start and end values; require the
        // worst case, whatever the phases: the pistons never leave the vessel and never come
        // closer than two grain diameters.
        let ab = walls.bottom.max_excursion_m().max(tb.amplitude_m);
        let at = walls.top.max_excursion_m().max(tt.amplitude_m);
        let half_h = cfg.cell.vessel_height_m / 2.0;
        let (rest_b, rest_t) = (walls.bottom.rest_m(), walls.top.rest_m());
        if rest_b - ab < -half_h - 1e-12 {
            return Err(format!(
                "amplitude_m = {}: the bottom piston would leave the cell: z = {:.4} m < {:.4} m",
                cmd.amplitude_m,
                rest_b - ab,
                -half_h
            ));
        }
        if rest_t + at > half_h + 1e-12 {
            return Err(format!(
                "amplitude_m = {}: the top piston would leave the cell: z = {:.4} m > {half_h:.4} m",
                cmd.amplitude_m,
                rest_t + at
            ));
        }
        let min_gap = (rest_t - rest_b) - ab - at;
        let need = 4.0 * cfg.max_radius_m();
        if min_gap < need {
            return Err(format!(
                "amplitude_m = {}: the pistons could come within {min_gap:.4} m of each other \
                 (need ≥ {need:.4} m)",
                cmd.amplitude_m
            ));
        }
    }
    Ok((tb, tt))
}

/// Largest |z''| of `drive` over the ramp to `to` that a command at `t_s` would start
/// (sampled at 2049 points of the ramp; the steady part after it is checked separately).
/// Infinite for a zero-length ramp that changes the setting: a step of the piston.
fn ramp_peak_acceleration_mps2(drive: &PistonDrive, t_s: f64, to: DriveSetting, ramp_s: f64) -> f64 {
    if ramp_s <= 0.0 {
        return if drive.target() == to { 0.0 } else { f64::INFINITY };
    }
    let mut d = drive.clone();
    let start = d.retarget(t_s, to, ramp_s);
    const SAMPLES: u32 = 2048;
    (0..=SAMPLES)
        .map(|k| d.kinematics(start + ramp_s * f64::from(k) / f64::from(SAMPLES)).a_mps2.abs())
        .fold(0.0, f64::max)
}

/// Validates and applies a command at the engine's current time (or, behind a running ramp,
/// when that ramp ends: the ack's `effective_t_s`); always returns the ack.
pub fn apply(cmd: &DriveCommand, engine: &mut dyn Engine, envelope: &MotorEnvelope) -> CommandAck {
    let t = engine.time_s();
    match validate(cmd, engine, envelope) {
        Ok((tb, tt)) => {
            let walls = engine.walls_mut();
            let start_b = walls.bottom.retarget(t, tb, cmd.ramp_s);
            let start_t = walls.top.retarget(t, tt, cmd.ramp_s);
            // Both drives always move together, so their queues end at the same time.
            CommandAck {
                id: cmd.id,
                accepted: true,
                reason: String::new(),
                effective_t_s: start_b.max(start_t),
            }
        }
        Err(reason) => CommandAck { id: cmd.id, accepted: false, reason, effective_t_s: t },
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
        };
    };
    let phase_rad = if phase_rad.is_nan() { None } else { Some(phase_rad) };
    apply(&DriveCommand { id, piston, amplitude_m, frequency_hz, phase_rad, ramp_s }, engine, envelope)
}

#[cfg(test)]
mod wire_tests {
    use super::*;
    use crate::engine::{CellPreset, SoftSphereEngine};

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
    use crate::engine::{CellPreset, EngineError, SoftSphereEngine, Walls};

    type TestResult = Result<(), EngineError>;

    /// Set S (PHYSICS.md §2.3: L = 40 mm in a 60 mm vessel, A = 5 mm, f = 10 Hz, φ 0 / π) with
    /// 100 grains, 500 steps in so that t > 0.
    fn set_s_engine() -> Result<SoftSphereEngine, EngineError> {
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
        assert!(validate(&cmd(both, 0.005, 45.0, None, 1.0), &e, &env).is_ok());
        Ok(())
    }

    #[test]
    fn steps_and_too_fast_ramps_are_rejected_and_queues_are_bounded() -> TestResult {
        // Set S runs at A = 5 mm, f = 10 Hz. Without a ramp, a new amplitude is a step of the
        // piston (up to 1 mm here): rejected. The same setting again with ramp 0 changes nothing
        // and is accepted.
        let mut e = set_s_engine()?;
        let env = MotorEnvelope::default();
        let both = PistonSel::Both;
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, 0.0), "ramp_s");
        assert_rejected(&mut e, &env, cmd(both, 0.005, 12.0, None, 0.0), "ramp_s");
        assert!(validate(&cmd(both, 0.005, 10.0, None, 0.0), &e, &env).is_ok());
        // 5 → 10 mm in 2 ms: z'' = A'' sin Θ + 2A'Θ' cos Θ + …, with |A'| up to 15/8·ΔA/T =
        // 4.7 m/s and |A''| up to 10/√3·ΔA/T² = 7.2e3 m/s²; Θ moves by only 0.13 rad, so one of
        // the two terms dominates somewhere on the ramp and the peak exceeds ≈ 550 m/s² > 400
        // whatever the phase: rejected with the peak. Over 0.5 s it is gentle.
        assert_rejected(&mut e, &env, cmd(both, 0.010, 10.0, None, 0.002), "ramp_s");
        let ack = apply(&cmd(both, 0.010, 10.0, None, 0.002), &mut e, &env);
        assert!(ack.reason.contains("m/s²") && ack.reason.contains("ramp more slowly"), "{ack:?}");
        assert!(validate(&cmd(both, 0.010, 10.0, None, 0.5), &e, &env).is_ok());
        // Ramps queue behind each other, at most MAX_PENDING_RAMPS of them.
        for k in 0..MAX_PENDING_RAMPS {
            let a = if k % 2 == 0 { 0.004 } else { 0.005 };
            let ack = apply(&cmd(both, a, 10.0, None, 0.1), &mut e, &env);
            assert!(ack.accepted, "ramp {k}: {ack:?}");
        }
        assert_rejected(&mut e, &env, cmd(both, 0.004, 10.0, None, 0.1), "queued");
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
        assert!(validate(&cmd(PistonSel::Both, 0.001, 60.0, None, 1.0), &e, &env).is_ok());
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
        assert!(validate(&cmd(PistonSel::Both, 0.010, 10.0, None, 1.0), &e, &wide).is_ok());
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
        assert!(validate(&cmd(PistonSel::Both, 0.0089, 10.0, None, 1.0), &e, &env).is_ok());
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
        assert_eq!(ack, CommandAck { id: 42, accepted: true, reason: String::new(), effective_t_s: t });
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
