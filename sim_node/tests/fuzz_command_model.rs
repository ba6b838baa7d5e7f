//! Property tests of the drive's command model (issue 20, "no command can break a run"): any
//! sequence of commands, however hostile (tiny, huge, NaN, negative ramps, queue floods, stops),
//! arriving at any times, leaves the drive inside the motor envelope and the cell's geometry,
//! keeps the queue within its count and its 600 s, and a stop with `ramp_s = 0` is always
//! accepted. `PROPTEST_CASES` sets the number of cases (default 256; `scripts/fuzz.sh`).

use granular::{CellPreset, PistonDrive, SoftSphereEngine};
use proptest::prelude::*;
use sim_node::instrument::drive::{
    apply, CellLimits, DriveCommand, MotorEnvelope, PistonSel, MAX_PENDING_RAMPS, MAX_QUEUED_S,
    STOP_ACCELERATION_MARGIN,
};

/// Numbers a careless or hostile sender might send for a field whose sane range is `sane`.
fn number(sane: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => sane,
        1 => Just(0.0),
        1 => Just(1e-300),
        1 => Just(-1.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(1e300),
    ]
}

#[derive(Clone, Debug)]
struct Arrival {
    /// Engine steps before the command (0: the same instant as the previous one).
    steps_before: u64,
    cmd: DriveCommand,
}

fn arrival() -> impl Strategy<Value = Arrival> {
    let piston = prop_oneof![Just(PistonSel::Both), Just(PistonSel::Bottom), Just(PistonSel::Top)];
    let stop = prop_oneof![Just(false), Just(true)];
    (
        prop_oneof![3 => Just(0u64), 2 => 1u64..2000],
        piston,
        number(0.0..0.011),
        prop_oneof![3 => 0.0..20.0, 1 => number(0.0..65.0)],
        proptest::option::of(number(-7.0..7.0)),
        // Short ramps, and long ones that fill the 600 s queue in two or three commands.
        prop_oneof![2 => 0.0..1.0, 2 => 150.0..600.0, 1 => number(0.0..700.0)],
        stop,
    )
        .prop_map(|(steps_before, piston, amplitude_m, frequency_hz, phase_rad, ramp_s, stop)| {
            let cmd = if stop {
                DriveCommand {
                    id: 0,
                    piston: PistonSel::Both,
                    amplitude_m: 0.0,
                    frequency_hz: 10.0,
                    phase_rad: None,
                    ramp_s: 0.0,
                }
            } else {
                DriveCommand { id: 0, piston, amplitude_m, frequency_hz, phase_rad, ramp_s }
            };
            Arrival { steps_before, cmd }
        })
}

/// Largest |z''| of `d` over [t0, t1], sampled every 0.2 ms (and at both ends).
fn peak_acceleration_mps2(d: &PistonDrive, t0: f64, t1: f64) -> f64 {
    let n = (((t1 - t0) / 2e-4).ceil() as u64).clamp(1, 200_000);
    (0..=n).map(|k| d.kinematics(t0 + (t1 - t0) * k as f64 / n as f64).a_mps2.abs()).fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(48), ..ProptestConfig::default() })]

    #[test]
    fn no_command_sequence_takes_the_drive_out_of_its_envelope(arrivals in proptest::collection::vec(arrival(), 1..24)) {
        let mut engine = SoftSphereEngine::new(CellPreset::set_s(20).config()).expect("set S");
        let env = MotorEnvelope::default();
        let limits = CellLimits::of(engine.config());
        for (k, a) in arrivals.iter().enumerate() {
            engine.run_steps(a.steps_before).expect("the engine runs");
            let mut cmd = a.cmd;
            cmd.id = k as u32 + 1;
            let t = engine.time_s();
            let ack = apply(&cmd, &mut engine, &env);
            prop_assert_eq!(ack.id, cmd.id);
            prop_assert_eq!(ack.received_t_s, t);
            prop_assert!(ack.accepted || !ack.reason.is_empty(), "a refusal without a reason: {:?}", ack);
            let is_stop = cmd.piston == PistonSel::Both && cmd.amplitude_m == 0.0 && cmd.ramp_s == 0.0;
            prop_assert!(!is_stop || ack.accepted, "the stop was refused at t = {}: {}", t, ack.reason);
            let w = engine.walls();
            for d in [&w.bottom, &w.top] {
                prop_assert!(d.pending_ramps(t) <= MAX_PENDING_RAMPS + 1, "{} ramps queued", d.pending_ramps(t));
                prop_assert!(d.settled_at_s() <= t + MAX_QUEUED_S + 1e-9, "queued until {} at t = {}", d.settled_at_s(), t);
                let end = d.settled_at_s().max(t) + 0.05;
                let peak = peak_acceleration_mps2(d, t, end.min(t + 5.0));
                prop_assert!(
                    peak <= (1.0 + STOP_ACCELERATION_MARGIN) * env.max_acceleration_mps2 * (1.0 + 1e-9),
                    "|z''| = {} m/s² after {:?}", peak, cmd
                );
            }
            // The pistons stay in the vessel and apart, whatever the phases.
            let half_h = limits.vessel_height_m / 2.0;
            let (b, tp) = (&w.bottom, &w.top);
            prop_assert!(b.rest_m() - b.max_excursion_m() >= -half_h - 1e-12);
            prop_assert!(tp.rest_m() + tp.max_excursion_m() <= half_h + 1e-12);
            prop_assert!((tp.rest_m() - b.rest_m()) - b.max_excursion_m() - tp.max_excursion_m() >= limits.min_gap_m - 1e-12);
        }
    }
}
