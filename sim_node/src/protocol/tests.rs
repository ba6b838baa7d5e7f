//! Tests of the protocol format: shipped files, malformed and impossible protocols, the
//! timeline expansion and the evaluation of checks.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::type_complexity)]

use super::*;
use granular::diagnostics::models::asymmetric_cluster_position_m;
use granular::diagnostics::regime::Regime;
use granular::{CellPreset, Fidelity, Integrator, WallId};

const PROTOCOLS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../recordings/protocols");

/// A minimal valid protocol with `extra` appended (more tables or steps).
fn minimal(extra: &str) -> String {
    format!(
        "name = \"t\"\n\
         [cell]\n\
         preset = \"space_grains_main\"\n\
         grains = 500\n\
         \n\
         [[timeline]]\n\
         action = \"drive\"\n\
         amplitude_mm = 5\n\
         ramp_s = 0.1\n\
         \n\
         [[timeline]]\n\
         action = \"wait\"\n\
         duration_s = 2.0\n\
         {extra}"
    )
}

fn parse(text: &str) -> Result<Protocol, ProtocolError> {
    Protocol::from_toml_str(text, "test.toml")
}

fn err(text: &str) -> ProtocolError {
    match parse(text) {
        Ok(p) => panic!("accepted: {p:?}"),
        Err(e) => e,
    }
}

/// The one-based line of the first line of `text` that contains `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).map(|i| i + 1).expect("needle in text")
}

fn shipped() -> Vec<(String, Protocol)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(PROTOCOLS_DIR).expect("protocols folder") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) == Some("toml") {
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
            let p = Protocol::load(&path).unwrap_or_else(|e| panic!("{e}"));
            out.push((name, p));
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn every_shipped_protocol_parses_and_validates() {
    let all = shipped();
    let names: Vec<&str> = all.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "asymmetric-driving.toml",
            "falcon-dense-cluster.toml",
            "iss-clustering.toml",
            "maxwell-demon.toml",
            "parabolic-flight-parabola.toml",
            "quick-start.toml"
        ]
    );
    for (name, p) in &all {
        let cfg = p.sim_config(None, None).unwrap_or_else(|e| panic!("{name}: {e}"));
        cfg.validate().unwrap();
        assert!(p.sim_config(Some(Fidelity::Fast), Some(7)).is_ok(), "{name}");
        assert!(!p.checks().is_empty(), "{name} has checks");
        assert!(p.duration_s() > 0.0);
        let s = p.schedule();
        // The pistons start at rest without a command: ids count from 1, each from its step.
        assert!(s.commands.iter().enumerate().all(|(k, c)| c.id as usize == k + 1), "{name}: ids");
        assert!(s.commands.iter().all(|c| c.step_index < p.timeline().len()), "{name}: steps");
        assert!(s.commands.windows(2).all(|w| w[0].t_s <= w[1].t_s), "{name}: time order");
        let text = std::fs::read_to_string(format!("{PROTOCOLS_DIR}/{name}")).unwrap();
        assert!(text.starts_with('#'), "{name}: comment header");
        assert!(text.contains("Source"), "{name}: names its thesis source");
    }
}

#[test]
fn quick_start_is_small_and_fast() {
    let (_, p) = shipped().into_iter().find(|(n, _)| n.contains("quick")).expect("a quick-start");
    assert_eq!(p.engine().fidelity, Fidelity::Fast);
    assert!(matches!(p.cell(), CellPreset::SpaceGrainsMain { n, .. } if *n <= 1000));
    assert!(p.duration_s() <= 1.5);
    let c = &p.schedule().commands[0];
    assert_eq!((c.t_s, c.amplitude_m, c.frequency_hz, c.ramp_s), (0.0, 0.005, 10.0, 0.2));
    match &p.checks()[0].kind {
        CheckKind::Regime { expect, .. } => assert_eq!(*expect, RegimeExpectation::Gas),
        k => panic!("{k:?}"),
    }
    assert!(p.checks()[0].from_s >= p.duration_s() / 2.0 - 1e-9);
}

#[test]
fn shipped_physics_targets() {
    let all = shipped();
    let get = |n: &str| all.iter().find(|(f, _)| f.starts_with(n)).map(|(_, p)| p).unwrap();
    // EPJE-T eq. 4: z_cl* = (L − e)/2 (1 − a)/(1 + a), L = 50 mm, e = 10 mm, a = 0.5.
    let asym = get("asymmetric");
    let z_star = asymmetric_cluster_position_m(0.040, 0.5);
    let pos = asym.checks().iter().find_map(|c| match c.kind {
        CheckKind::ClusterPosition { expect_z_m, tolerance_m } => Some((expect_z_m, tolerance_m)),
        _ => None,
    });
    let (z, tol) = pos.unwrap();
    assert!((z - z_star).abs() < 5e-5, "{z} vs {z_star}");
    assert!((tol - 0.002).abs() < 1e-12);
    // Both plates at their nominal amplitudes: two commands (hot 5 mm, cold 2.5 mm).
    let c = &asym.schedule().commands;
    assert_eq!(c.len(), 2);
    assert_eq!((c[0].piston, c[0].amplitude_m), (PistonSel::Bottom, 0.005));
    assert_eq!((c[1].piston, c[1].amplitude_m), (PistonSel::Top, 0.0025));
    assert!(c.iter().all(|c| c.frequency_hz == 5.0 && c.t_s == 0.0 && c.ramp_s == 1.0));
    // ISS set S N = 4000 (above N_c ≈ 3250–3525); Maxwell N = 2000 (one-trap branch).
    let iss = get("iss");
    assert!(matches!(iss.cell(), CellPreset::SpaceGrainsMain { n: 4000, .. }));
    assert_eq!(iss.gravity_profile(), "iss");
    let mx = get("maxwell");
    assert!(matches!(mx.cell(), CellPreset::MaxwellDemon { n: 2000 }));
    assert!(mx
        .checks()
        .iter()
        .any(|c| matches!(c.kind, CheckKind::Compartments { expect: CompartmentState::OneTrap, .. })));
    // Parabola: driven only inside the microgravity phase (25 s … 47 s).
    let pf = get("parabolic");
    assert_eq!(pf.gravity_profile(), "parabolic_flight");
    let g = pf.gravity();
    let ug_start = g["lead_in_1g_s"].as_float().unwrap() + g["pullup_s"].as_float().unwrap();
    let ug_end = ug_start + g["microgravity_s"].as_float().unwrap();
    for c in &pf.schedule().commands {
        assert!(c.t_s >= ug_start && c.t_s + c.ramp_s <= ug_end, "{c:?}");
    }
}

#[test]
fn bad_toml_syntax_names_line_and_field() {
    let text = minimal("").replace("grains = 500", "grains = = 500");
    let e = err(&text);
    assert!(matches!(e, ProtocolError::Malformed { .. }), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "grains =")));
    assert_eq!(e.field(), Some("cell.grains"));
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("test.toml:{}:", line_of(&text, "grains ="))), "{msg}");
}

#[test]
fn misspelled_key_names_line_and_field() {
    let text = minimal("\n[[timeline]]\naction = \"drive\"\namplitde_mm = 3\n");
    let e = err(&text);
    assert!(matches!(e, ProtocolError::Malformed { .. }), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "amplitde_mm")));
    assert_eq!(e.field(), Some("timeline[2].amplitde_mm"));
    assert!(e.to_string().contains("unknown field `amplitde_mm`"), "{e}");
    // A misspelled table and a misspelled top-level key.
    let e = err(&minimal("[recordng]\ncameras = false\n"));
    assert_eq!(e.field(), Some("recordng"), "{e}");
    let text = minimal("").replace("name = \"t\"", "nam = \"t\"");
    let e = err(&text);
    assert_eq!((e.field(), e.line()), (Some("nam"), Some(1)), "{e}");
}

#[test]
fn wrong_type_names_line_and_field() {
    let text = minimal("").replace("amplitude_mm = 5", "amplitude_mm = \"five\"");
    let e = err(&text);
    assert_eq!(e.line(), Some(line_of(&text, "amplitude_mm")), "{e}");
    assert_eq!(e.field(), Some("timeline[0].amplitude_mm"));
    assert!(e.to_string().contains("expected f64"), "{e}");
    // An unknown enum value, in an inline table.
    let text = minimal("[engine]\nfidelity = \"papr\"\n");
    let e = err(&text);
    assert_eq!((e.field(), e.line()), (Some("engine.fidelity"), Some(line_of(&text, "papr"))), "{e}");
    // Inline-table timeline.
    let text = "name = \"t\"\ntimeline = [\n  { action = \"drive\", amplitude_mm = 5 },\n  { action = \"wait\", duration_s = true },\n]\n[cell]\npreset = \"cell15mm\"\n";
    let e = err(text);
    assert_eq!((e.field(), e.line()), (Some("timeline[1].duration_s"), Some(4)), "{e}");
    // A missing key: named with its table.
    let text = minimal("[[checks]]\nkind = \"regime\"\nfrom_s = 1.0\n");
    let e = err(&text);
    assert_eq!(e.field(), Some("checks[0].expect"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "[[checks]]")));
    let e = err("[cell]\npreset = \"cell15mm\"\n");
    assert_eq!(e.field(), Some("name"), "{e}");
}

#[test]
fn impossible_amplitude_is_refused_with_its_field() {
    // A = 11 mm is beyond the motor's 10 mm.
    let text = minimal("\n[[timeline]]\naction = \"drive\"\namplitude_mm = 11\n");
    let e = err(&text);
    assert!(e.is_refusal(), "{e}");
    assert_eq!(e.field(), Some("timeline[2].amplitude_mm"));
    assert_eq!(e.line(), Some(line_of(&text, "amplitude_mm = 11")));
    assert!(e.to_string().contains("motor envelope"), "{e}");
    // L/2 + A = 22 + 9 mm > 30 mm: the piston would leave the 60 mm vessel.
    let text = minimal("\n[[timeline]]\naction = \"drive\"\namplitude_mm = 9\n")
        .replace("grains = 500", "grains = 500\npiston_gap_mm = 44");
    let e = err(&text);
    assert_eq!(e.field(), Some("timeline[2].amplitude_mm"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "amplitude_mm = 9")));
    assert!(e.to_string().contains("vessel"), "{e}");
    // The preset's own geometry: L = 52 mm, A = 5 mm → L + 2A = 62 mm.
    let text = minimal("").replace("grains = 500", "grains = 500\npiston_gap_mm = 52");
    let e = err(&text);
    assert_eq!(e.field(), Some("cell.piston_gap_mm"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "piston_gap_mm")));
    // Pistons meeting: L = 20 mm, A = 9.6 mm each in opposition → 0.8 mm < 4R = 2 mm.
    let text =
        minimal("").replace("grains = 500", "grains = 100\npiston_gap_mm = 20").replace("= 5\n", "= 9.6\n");
    let e = err(&text);
    assert_eq!(e.field(), Some("timeline[0].amplitude_mm"), "{e}");
    assert!(e.to_string().contains("come within 0.0008 m"), "{e}");
    // Too fast for the contact stiffness: 2Aω 6× the nominal.
    let e = err(&minimal("\n[[timeline]]\naction = \"drive\"\nfrequency_hz = 60\n"));
    assert_eq!(e.field(), Some("timeline[2].frequency_hz"), "{e}");
}

#[test]
fn check_refuses_what_the_drive_would_refuse_with_the_line() {
    // ramp_s = 1e-300: below the drive's shortest ramp (a step of the piston).
    let text = minimal("\n[[timeline]]\naction = \"drive\"\namplitude_mm = 3\nramp_s = 1e-300\n");
    let e = err(&text);
    assert_eq!(e.field(), Some("timeline[2].ramp_s"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "ramp_s = 1e-300")));
    assert!(e.to_string().contains("1e-300 is shorter than the drive's shortest ramp"), "{e}");
    // 150 Hz: beyond the motor's 60 Hz.
    let text = minimal("\n[[timeline]]\naction = \"drive\"\nfrequency_hz = 150\nramp_s = 1\n");
    let e = err(&text);
    assert_eq!(e.field(), Some("timeline[2].frequency_hz"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "frequency_hz = 150")));
    assert!(e.to_string().contains("outside the motor envelope"), "{e}");
    // A ramp beyond the longest (600 s).
    let e = err(&minimal("\n[[timeline]]\naction = \"drive\"\namplitude_mm = 3\nramp_s = 601\n"));
    assert_eq!(e.field(), Some("timeline[2].ramp_s"), "{e}");
    // 17 ramps queued at the same instant: the 17th overflows the drive's queue of 16.
    let steps: String = (0..17)
        .map(|k| {
            format!(
                "\n[[timeline]]\naction = \"drive\"\nlabel = \"q{k}\"\namplitude_mm = {}\nramp_s = 0.1\n",
                1 + k % 2
            )
        })
        .collect();
    let text = minimal(&steps);
    let e = err(&text);
    // Steps 0 and 1 of `minimal` drive and wait; its 0.1 s ramp has ended by then.
    assert_eq!(e.field(), Some("timeline[18].action"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "label = \"q16\"") - 1));
    assert!(e.to_string().contains("16 ramps are already queued"), "{e}");
    let sixteen: String = (0..16)
        .map(|k| format!("\n[[timeline]]\naction = \"drive\"\namplitude_mm = {}\nramp_s = 0.1\n", 1 + k % 2))
        .collect();
    assert!(parse(&minimal(&sixteen)).is_ok());
}

#[test]
fn geometry_holds_whatever_the_phases() {
    // The drive's rule: L − A_bottom − A_top ≥ 4R whatever the phases, since a later command
    // may change them. In phase, A = 10 mm each in a 21 mm gap keeps the gap at 21 mm, but a
    // phase change would bring them within 1 mm < 4R = 2 mm: refused as the run would.
    let base = "name = \"t\"\n[cell]\npreset = \"space_grains_main\"\ngrains = 100\npiston_gap_mm = 21\n\
                [[timeline]]\naction = \"drive\"\namplitude_mm = AMP\nphase_deg = 0\nramp_s = 1\n\
                [[timeline]]\naction = \"wait\"\nduration_s = 1\n";
    let e = err(&base.replace("AMP", "10"));
    assert_eq!(e.field(), Some("timeline[0].amplitude_mm"), "{e}");
    assert!(e.to_string().contains("come within 0.0010 m"), "{e}");
    // 9.5 mm each: 21 − 19 = 2 mm = 4R, accepted.
    let p = parse(&base.replace("AMP", "9.5")).unwrap();
    assert_eq!(p.schedule().commands[0].phase_rad, Some(0.0));
}

#[test]
fn impossible_values_are_refused_with_their_field() {
    let cases: [(String, &str, &str); 10] = [
        (minimal("").replace("grains = 500", "grains = -5"), "cell.grains", "grains ="),
        (minimal("").replace("grains = 500", "grains = 40000"), "cell.grains", "grains ="),
        (
            minimal("[recording]\nforce_sensor_walls = [\"bottom\", \"z_plus\"]\n"),
            "recording.force_sensor_walls[1]",
            "z_plus",
        ),
        (
            minimal("[[checks]]\nkind = \"regime\"\nexpect = \"gas\"\nfrom_s = 1.0\nto_s = 5.0\n"),
            "checks[0].to_s",
            "to_s",
        ),
        (
            minimal("[[checks]]\nkind = \"regime\"\nexpect = \"gas\"\nfrom_s = 1.5\nto_s = 1.0\n"),
            "checks[0].from_s",
            "from_s",
        ),
        (minimal("").replace("duration_s = 2.0", "duration_s = nan"), "timeline[1].duration_s", "nan"),
        (minimal("").replace("ramp_s = 0.1", "ramp_s = -0.1"), "timeline[0].ramp_s", "ramp_s"),
        (
            minimal("").replace("name = \"t\"\n", "name = \"t\"\nduration_s = 1.0\n"),
            "duration_s",
            "duration_s = 1.0",
        ),
        (minimal("[material]\nrestitution = 1.5\n"), "material.restitution", "restitution"),
        (minimal("").replace("grains = 500", "grains = 500\nratio = 0.5"), "cell.ratio", "ratio"),
    ];
    for (text, field, needle) in cases {
        let e = err(&text);
        assert_eq!(e.field(), Some(field), "{e}\n{text}");
        assert_eq!(e.line(), Some(line_of(&text, needle)), "{e}\n{text}");
    }
    // An empty timeline, a timeline that never advances, a compartment check on the wrong cell.
    let e = err("name = \"t\"\n[cell]\npreset = \"cell15mm\"\n");
    assert_eq!(e.field(), Some("timeline"), "{e}");
    let e = err("name = \"t\"\n[cell]\npreset = \"cell15mm\"\n[[timeline]]\naction = \"drive\"\n");
    assert_eq!(e.field(), Some("timeline"), "{e}");
    let e = err(&minimal("[[checks]]\nkind = \"compartments\"\nexpect = \"one_trap\"\n"));
    assert_eq!(e.field(), Some("checks[0].kind"), "{e}");
    let e = err(&minimal("[gravity]\nprofile = \"moon\"\n"));
    assert_eq!(e.field(), Some("gravity.profile"), "{e}");
}

#[test]
fn defaults_units_and_overrides() {
    let p = parse(&minimal(
        "[engine]\nintegrator = \"thesis\"\ncalibrate_damping = false\n[material]\nfriction = 0.3\n",
    ))
    .unwrap();
    assert_eq!(p.seed(), 1);
    assert_eq!(p.duration_s(), 2.0);
    assert_eq!(p.gravity_profile(), "none");
    assert_eq!(p.recording(), &RecordingOptions::default());
    assert_eq!(p.recording().force_sensor_walls, [WallId::BOTTOM, WallId::TOP, WallId::X_MINUS]);
    let cfg = p.sim_config(None, None).unwrap();
    assert_eq!(cfg.seed, 1);
    assert_eq!(cfg.integration.steps_per_contact, 100.0);
    assert_eq!(cfg.integration.integrator, Integrator::Thesis);
    assert!(!cfg.integration.calibrate_damping);
    assert_eq!(cfg.material.friction, 0.3);
    assert_eq!(cfg.species[0].count, 500);
    assert!((cfg.cell.bottom.amplitude_m - 0.005).abs() < 1e-15, "nominal drive kept in the config");
    let cfg = p.sim_config(Some(Fidelity::Fast), Some(9)).unwrap();
    assert_eq!((cfg.integration.steps_per_contact, cfg.seed), (25.0, 9));
    // A later validator (the gravity module) can place its errors.
    let text = minimal("[gravity]\nprofile = \"iss\"\njitter_rms_mps2 = -1\n");
    let p = parse(&text).unwrap();
    let e = p.refusal("gravity.jitter_rms_mps2", "must be ≥ 0");
    assert_eq!(e.line(), Some(line_of(&text, "jitter_rms_mps2")));
}

#[test]
fn timeline_expands_to_the_right_command_times() {
    let text = "name = \"t\"\n[cell]\npreset = \"space_grains_main\"\ngrains = 500\n\
        [[timeline]]\naction = \"drive\"\namplitude_mm = 2\nramp_s = 0.5\n\
        [[timeline]]\naction = \"wait\"\nduration_s = 1.5\n\
        [[timeline]]\naction = \"drive\"\npiston = \"top\"\namplitude_mm = 4\nfrequency_hz = 12\nphase_deg = 90\n\
        [[timeline]]\naction = \"wait\"\nduration_s = 2\n\
        [[timeline]]\naction = \"stop_drive\"\nramp_s = 0.25\nlabel = \"stop\"\n\
        [[timeline]]\naction = \"wait\"\nduration_s = 0.5\n";
    let p = parse(text).unwrap();
    let s = p.schedule();
    let got: Vec<(f64, PistonSel, f64, f64, Option<f64>, f64, u32, usize)> = s
        .commands
        .iter()
        .map(|c| {
            (
                c.t_s,
                c.piston,
                c.amplitude_m,
                c.frequency_hz,
                c.phase_rad,
                c.requested_ramp_s,
                c.id,
                c.step_index,
            )
        })
        .collect();
    let q = std::f64::consts::FRAC_PI_2;
    // The pistons start at rest without a command; ids count from 1.
    assert_eq!(
        got,
        [
            (0.0, PistonSel::Both, 0.002, 10.0, None, 0.5, 1, 0),
            (1.5, PistonSel::Top, 0.004, 12.0, Some(q), 0.0, 2, 2),
            (3.5, PistonSel::Both, 0.0, 12.0, None, 0.25, 3, 4),
        ]
    );
    // Explicit ramps are kept; the top's ramp_s = 0 (2 → 4 mm, 10 → 12 Hz, φ → 90°) becomes
    // the shortest whole-millisecond ramp within the envelope: a few tens of ms, not a step.
    let ramps: Vec<f64> = s.commands.iter().map(|c| c.ramp_s).collect();
    assert_eq!((ramps[0], ramps[2]), (0.5, 0.25));
    let ms = ramps[1] * 1e3;
    assert!(ramps[1] >= 0.001 && ramps[1] < 0.2 && (ms - ms.round()).abs() < 1e-9, "ramp {} s", ramps[1]);
    assert_eq!(s.timeline_end_s, 4.0);
    assert_eq!(p.duration_s(), 4.0);
    let spans: Vec<(f64, f64)> = s.steps.iter().map(|t| (t.start_s, t.end_s)).collect();
    assert_eq!(spans, [(0.0, 0.0), (0.0, 1.5), (1.5, 1.5), (1.5, 3.5), (3.5, 3.5), (3.5, 4.0)]);
    assert_eq!(s.steps[4].name, "stop");
    assert_eq!(PistonSel::Both.icd_code(), 2);
    // An explicit duration beyond the timeline is kept.
    let p = parse(&text.replace("name = \"t\"\n", "name = \"t\"\nduration_s = 6\n")).unwrap();
    assert_eq!(p.duration_s(), 6.0);
}

fn obs(t_s: f64, regime: Regime) -> Observation {
    Observation {
        t_s,
        regime: Some(regime),
        ks_z_statistic: if regime == Regime::Gas { 0.8 } else { 3.0 },
        ks_threshold: 1.628,
        cluster_z_m: if regime == Regime::Gas { 0.0005 } else { 0.0062 },
        granular_temperature_j: 2.0e-8,
        compartment_counts: Some(if regime == Regime::Gas {
            [500, 480, 520, 500]
        } else {
            [1800, 70, 60, 70]
        }),
    }
}

#[test]
fn evaluate_passes_and_fails_on_synthetic_observations() {
    let checks = |kind: CheckKind| vec![Check { name: None, from_s: 8.0, to_s: 10.0, kind }];
    // 20 samples at 10 Hz from 8 to 9.9 s; 17 clustered (85 %), 3 gas.
    let series: Vec<Observation> = (0..20)
        .map(|i| {
            let t = 8.0 + 0.1 * f64::from(i);
            let r = if i % 7 == 3 {
                Regime::Gas
            } else if i % 2 == 0 {
                Regime::CompleteCluster
            } else {
                Regime::PartialCluster
            };
            obs(t, r)
        })
        .chain([obs(2.0, Regime::Gas)]) // outside the window
        .collect();
    let run = |kind: CheckKind| evaluate(&checks(kind), &series).remove(0);

    let cluster = run(CheckKind::Regime { expect: RegimeExpectation::Cluster, min_fraction: 0.8 });
    assert!(cluster.passed, "{cluster:?}");
    assert!(cluster.measured.starts_with("17 of 20"), "{cluster:?}");
    assert_eq!(cluster.name, "checks[0] regime");
    assert!(!run(CheckKind::Regime { expect: RegimeExpectation::Cluster, min_fraction: 0.9 }).passed);
    assert!(!run(CheckKind::Regime { expect: RegimeExpectation::CompleteCluster, min_fraction: 0.8 }).passed);
    assert!(run(CheckKind::Ks { expect: KsExpectation::Clustered, min_fraction: 0.8 }).passed);
    assert!(!run(CheckKind::Ks { expect: KsExpectation::Uniform, min_fraction: 0.8 }).passed);
    assert!(run(CheckKind::Compartments { expect: CompartmentState::OneTrap, min_fraction: 0.8 }).passed);
    assert!(
        !run(CheckKind::Compartments { expect: CompartmentState::Homogeneous, min_fraction: 0.5 }).passed
    );
    // Mean z = (17·6.2 + 3·0.5)/20 = 5.345 mm.
    let pos = run(CheckKind::ClusterPosition { expect_z_m: 0.0067, tolerance_m: 0.002 });
    assert!(pos.passed, "{pos:?}");
    assert!(pos.measured.contains("+5.3"), "{pos:?}");
    assert!(!run(CheckKind::ClusterPosition { expect_z_m: 0.0, tolerance_m: 0.002 }).passed);
    assert!(run(CheckKind::Temperature { min_j: Some(1e-8), max_j: Some(3e-8) }).passed);
    assert!(!run(CheckKind::Temperature { min_j: None, max_j: Some(1e-8) }).passed);

    // No observation in the window: fails, saying why.
    let empty = evaluate(
        &[Check {
            name: Some("late".into()),
            from_s: 11.0,
            to_s: 12.0,
            kind: CheckKind::Temperature { min_j: Some(0.0), max_j: None },
        }],
        &series,
    );
    assert!(!empty[0].passed);
    assert_eq!(empty[0].name, "late");
    assert!(empty[0].measured.contains("no observation"), "{:?}", empty[0]);
    // Samples without the needed value do not count; none usable fails.
    let no_counts: Vec<Observation> =
        series.iter().map(|o| Observation { compartment_counts: None, ..*o }).collect();
    let c = evaluate(
        &checks(CheckKind::Compartments { expect: CompartmentState::OneTrap, min_fraction: 0.8 }),
        &no_counts,
    );
    assert!(!c[0].passed && c[0].measured.contains("none of the 20"), "{:?}", c[0]);
}

#[test]
fn compartment_classifier() {
    assert_eq!(CompartmentState::classify([1700, 100, 100, 100]), Some(CompartmentState::OneTrap));
    assert_eq!(CompartmentState::classify([2000, 100, 1900, 200]), Some(CompartmentState::TwoTraps));
    assert_eq!(CompartmentState::classify([1000, 900, 1100, 1000]), Some(CompartmentState::Homogeneous));
    assert_eq!(CompartmentState::classify([1000, 1000, 1000, 100]), None);
    assert_eq!(CompartmentState::classify([0; 4]), None);
}

#[test]
fn protocol_evaluates_its_own_checks() {
    let p =
        parse(&minimal("[[checks]]\nname = \"gas\"\nkind = \"regime\"\nexpect = \"gas\"\nfrom_s = 1.0\n"))
            .unwrap();
    assert_eq!(p.checks()[0].to_s, 2.0, "to_s defaults to the end");
    let series: Vec<Observation> = (0..=10).map(|i| obs(1.0 + 0.1 * f64::from(i), Regime::Gas)).collect();
    let out = p.evaluate(&series);
    assert!(out[0].passed, "{out:?}");
    assert_eq!(out[0].name, "gas");
}

#[test]
fn read_error_names_the_path() {
    let e = Protocol::load("/nonexistent/protocol.toml").unwrap_err();
    assert!(matches!(e, ProtocolError::Read { .. }));
    assert!(e.to_string().contains("/nonexistent/protocol.toml"));
}

#[test]
fn the_documented_example_parses() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocols.md")).unwrap();
    let section = doc.split("## A complete annotated example").nth(1).unwrap();
    let example = section.split("```toml\n").nth(1).and_then(|s| s.split("```").next()).unwrap();
    let p = Protocol::from_toml_str(example, "docs/protocols.md").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.duration_s(), 12.0);
    assert_eq!(p.schedule().timeline_end_s, 11.5);
    assert_eq!(p.checks().len(), 4);
    let top = &p.schedule().commands[1];
    assert_eq!((top.t_s, top.piston, top.amplitude_m), (10.0, PistonSel::Top, 0.003));
}

#[test]
fn engine_kind_is_read_and_checked() {
    // Unset by default (dem, or event under realtime pace); "event" selects the event-driven engine; anything else is refused with
    // the field and its line.
    let p = Protocol::from_toml_str(&minimal(""), "t").unwrap();
    assert_eq!(p.engine().kind, None);
    let p = Protocol::from_toml_str(&minimal("[engine]\nkind = \"event\"\n"), "t").unwrap();
    assert_eq!(p.engine().kind, Some(granular::EngineKind::Event));
    let p = Protocol::from_toml_str(&minimal("[engine]\nkind = \"dem\"\n"), "t").unwrap();
    assert_eq!(p.engine().kind, Some(granular::EngineKind::Dem));
    let text = minimal("[engine]\nkind = \"lammps\"\n");
    let e = err(&text);
    assert_eq!((e.field(), e.line()), (Some("engine.kind"), Some(line_of(&text, "lammps"))), "{e}");
}

#[test]
fn gravity_is_typed_when_the_protocol_is_read() {
    // The ISS profile's fields as the gravity module reads them, at load time.
    let p = parse(&minimal("[gravity]\nprofile = \"iss\"\njitter_rms_mps2 = 0.002\n")).unwrap();
    assert!(
        matches!(p.gravity_settings(), crate::instrument::gravity::GravityProfile::Iss(_)),
        "{:?}",
        p.gravity_settings()
    );
    // A field of the wrong type is malformed, located at the [gravity] table.
    let text = minimal("[gravity]\nprofile = \"iss\"\njitter_rms_mps2 = \"loud\"\n");
    let e = err(&text);
    assert!(!e.is_refusal(), "{e}");
    assert!(e.field().is_some_and(|f| f.starts_with("gravity")), "{e}");
    assert!(e.to_string().contains("jitter_rms_mps2") || e.to_string().contains("invalid type"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Operations timeline (issue 18): repeat blocks, time tags, prompts, wait_until
// ---------------------------------------------------------------------------------------------

/// A parabola in miniature: 20 ms of 1 g, 30 ms of 1.8 g pull-up, then 0.2 s of microgravity
/// without jitter, 30 ms of pull-out, and 1 g after.
const SHORT_PARABOLA: &str =
    "\n[gravity]\nprofile = \"parabolic_flight\"\nparabolas = 1\nlead_in_1g_s = 0.02\n\
    pullup_s = 0.03\nmicrogravity_s = 0.2\njitter_rms_g = 0.0\npullout_s = 0.03\n";

fn ops(steps: &str) -> String {
    format!("name = \"ops\"\n[cell]\npreset = \"space_grains_main\"\ngrains = 100\n{SHORT_PARABOLA}\n{steps}")
}

const WAIT_INJECTION: &str = "[[timeline]]\naction = \"wait_until\"\nlabel = \"injection\"\n\
    condition = \"gravity_below\"\nthreshold_g = 0.1\nhold_s = 0.01\ntimeout_s = 1.0\n";

const DRIVE_AND_WAIT: &str = "[[timeline]]\naction = \"drive\"\namplitude_mm = 5\nramp_s = 0.01\n\n\
    [[timeline]]\naction = \"wait\"\nduration_s = 0.05\n";

#[test]
fn wait_until_waits_for_the_injection_and_the_timeline_goes_on_from_there() {
    let p = parse(&ops(&format!("{WAIT_INJECTION}\n{DRIVE_AND_WAIT}"))).unwrap();
    let s = p.schedule();
    // Microgravity from t = 0.05 s; |g| < 0.1 g on every millisecond of the 10 ms after it.
    let c = &s.commands[0];
    assert!((c.t_s - 0.06).abs() < 1e-9, "drive at {}", c.t_s);
    assert_eq!(c.step_path, "timeline[1]");
    let kinds: Vec<(TimelineEventKind, f64)> = s.events.iter().map(|e| (e.kind, e.t_s)).collect();
    assert_eq!(kinds.len(), 2);
    assert_eq!(kinds[0], (TimelineEventKind::WaitStarted, 0.0));
    assert_eq!(kinds[1].0, TimelineEventKind::WaitMet);
    assert!((kinds[1].1 - 0.06).abs() < 1e-9);
    assert!((s.timeline_end_s - 0.11).abs() < 1e-9);
    // Without the hold, the first millisecond of microgravity.
    let p =
        parse(&ops(&format!("{}\n{DRIVE_AND_WAIT}", WAIT_INJECTION.replace("hold_s = 0.01", "hold_s = 0"))))
            .unwrap();
    assert!((p.schedule().commands[0].t_s - 0.05).abs() < 1e-9);
}

#[test]
fn a_wait_that_would_time_out_is_refused_unless_the_protocol_goes_on() {
    let never = WAIT_INJECTION
        .replace("threshold_g = 0.1", "threshold_g = 0.1\n")
        .replace("hold_s = 0.01", "hold_s = 0.5");
    let text = ops(&format!("{never}\n{DRIVE_AND_WAIT}"));
    let e = err(&text);
    assert_eq!(e.field(), Some("timeline[0].timeout_s"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "timeout_s")), "{e}");
    assert!(e.to_string().contains("never holds"), "{e}");
    let go_on = ops(&format!("{}on_timeout = \"continue\"\n\n{DRIVE_AND_WAIT}", never));
    let p = parse(&go_on).unwrap();
    assert!((p.schedule().commands[0].t_s - 1.0).abs() < 1e-9);
    assert_eq!(p.schedule().events[1].kind, TimelineEventKind::WaitTimedOut);
}

#[test]
fn a_bad_condition_is_refused_naming_the_field() {
    let cases: [(&str, &str, &str); 7] = [
        ("condition = \"gravity_below\"", "condition = \"gravity_above\"", "timeline[0].condition"),
        ("threshold_g = 0.1", "threshold_g = -0.1", "timeline[0].threshold_g"),
        ("threshold_g = 0.1", "threshold_g = nan", "timeline[0].threshold_g"),
        ("threshold_g = 0.1\n", "", "timeline[0].threshold_g"),
        ("timeout_s = 1.0", "timeout_s = 0", "timeline[0].timeout_s"),
        ("timeout_s = 1.0", "timeout_s = 1e300", "timeline[0].timeout_s"),
        ("hold_s = 0.01", "hold_s = 0.01\nduration_s = 1", "timeline[0].duration_s"),
    ];
    for (from, to, field) in cases {
        let text = ops(&format!("{}\n{DRIVE_AND_WAIT}", WAIT_INJECTION.replace(from, to)));
        let e = err(&text);
        assert_eq!(e.field(), Some(field), "{to}: {e}");
        assert!(e.line().is_some(), "{to}: {e}");
    }
    let e = err(&ops(&format!("{}on_timeout = \"retry\"\n\n{DRIVE_AND_WAIT}", WAIT_INJECTION)));
    assert_eq!(e.field(), Some("timeline[0].on_timeout"), "{e}");
}

#[test]
fn repeat_blocks_unroll_with_the_path_and_repetition_of_each_step() {
    let text = ops("[[timeline]]\naction = \"repeat\"\nlabel = \"cycle\"\ncount = 3\n\n\
         [[timeline.steps]]\naction = \"drive\"\namplitude_mm = 4\nramp_s = 0.01\n\n\
         [[timeline.steps]]\naction = \"wait\"\nduration_s = 0.02\n\n\
         [[timeline.steps]]\naction = \"stop_drive\"\nramp_s = 0.01\n\n\
         [[timeline.steps]]\naction = \"wait\"\nduration_s = 0.02\n");
    let p = parse(&text).unwrap();
    assert_eq!(p.timeline().len(), 12);
    assert_eq!(p.timeline()[5].path, "timeline[0].steps[1]");
    assert_eq!(p.timeline()[5].name(), "wait 0.02 s [cycle 2/3]");
    let s = p.schedule();
    assert_eq!(s.commands.len(), 6);
    assert!((s.commands[4].t_s - 0.08).abs() < 1e-9);
    assert_eq!(s.commands[4].step_path, "timeline[0].steps[0]");
    assert!((s.timeline_end_s - 0.12).abs() < 1e-9);
    // An error inside the block names the step's own line.
    let bad = text.replace("amplitude_mm = 4", "amplitude_mm = 40");
    let e = err(&bad);
    assert_eq!(e.field(), Some("timeline[0].steps[0].amplitude_mm"), "{e}");
    assert_eq!(e.line(), Some(line_of(&bad, "amplitude_mm = 40")));
    for (from, to, field) in [
        ("count = 3", "count = 0", "timeline[0].count"),
        ("count = 3", "count = 1000000000", "timeline[0].count"),
        ("count = 3\n", "", "timeline[0].count"),
        ("count = 3", "count = 3\nduration_s = 3", "timeline[0].duration_s"),
    ] {
        let e = err(&text.replace(from, to));
        assert_eq!(e.field(), Some(field), "{to}: {e}");
    }
    let empty = ops(
        "[[timeline]]\naction = \"repeat\"\ncount = 2\n\n[[timeline]]\naction = \"wait\"\nduration_s = 1\n",
    );
    assert_eq!(err(&empty).field(), Some("timeline[0].steps"));
}

#[test]
fn time_tags_and_prompts() {
    let text = ops("[[timeline]]\naction = \"prompt\"\ntext = \"stand by\"\n\n\
         [[timeline]]\naction = \"drive\"\nat_s = 0.25\namplitude_mm = 5\nramp_s = 0.01\n\n\
         [[timeline]]\naction = \"wait\"\nduration_s = 0.05\n");
    let p = parse(&text).unwrap();
    let s = p.schedule();
    assert_eq!(
        (s.events[0].kind, s.events[0].t_s, s.events[0].text.as_str()),
        (TimelineEventKind::Prompt, 0.0, "stand by")
    );
    assert!((s.commands[0].t_s - 0.25).abs() < 1e-12);
    assert!((s.timeline_end_s - 0.30).abs() < 1e-9);
    let past = text.replace("at_s = 0.25", "at_s = 0.25\n").replace(
        "duration_s = 0.05\n",
        "duration_s = 0.05\n\n[[timeline]]\naction = \"stop_drive\"\nat_s = 0.1\n",
    );
    let e = err(&past);
    assert_eq!(e.field(), Some("timeline[3].at_s"), "{e}");
    assert!(e.to_string().contains("already at t = 0.3"), "{e}");
    let e = err(&text.replace("text = \"stand by\"", "text = \" \""));
    assert_eq!(e.field(), Some("timeline[0].text"));
    let e = err(&text.replace("text = \"stand by\"", "duration_s = 1"));
    assert_eq!(e.field(), Some("timeline[0].duration_s"), "{e}");
}

#[test]
fn the_schedule_follows_the_seed_of_the_g_jitter() {
    // With jitter near the threshold the injection depends on the seed's jitter: a run with
    // --seed S follows the schedule of the same protocol with `seed = S`.
    let wait = WAIT_INJECTION
        .replace("threshold_g = 0.1", "threshold_g = 0.03")
        .replace("hold_s = 0.01", "hold_s = 0.02\non_timeout = \"continue\"");
    let text = ops(&format!("{wait}\n{DRIVE_AND_WAIT}"))
        .replace("jitter_rms_g = 0.0", "jitter_rms_g = 0.02")
        .replace("name = \"ops\"", "name = \"ops\"\nduration_s = 2");
    let p = parse(&text).unwrap();
    assert_eq!(&p.schedule_for_seed(p.seed()).unwrap(), p.schedule());
    for seed in 2..6 {
        let seeded =
            parse(&text.replace("name = \"ops\"", &format!("name = \"ops\"\nseed = {seed}"))).unwrap();
        assert_eq!(&p.schedule_for_seed(seed).unwrap(), seeded.schedule(), "seed {seed}");
    }
}

#[test]
fn a_fault_starts_on_a_condition_or_is_refused_naming_the_field() {
    let fault = "[[faults]]\nkind = \"accelerometer_bias\"\ntarget = \"bottom\"\nbias_mps2 = 1.0\n\
                 condition = \"gravity_below\"\nthreshold_g = 0.1\nhold_s = 0.005\nduration_s = 0.02\n";
    let text = ops(&format!("{DRIVE_AND_WAIT}\n{fault}"))
        .replace("name = \"ops\"", "name = \"ops\"\nduration_s = 0.2");
    let p = parse(&text).unwrap();
    let f = &p.schedule().faults[0];
    assert!((f.start_s - 0.055).abs() < 1e-9 && (f.end_s - 0.075).abs() < 1e-9, "{f:?}");
    let kinds: Vec<TimelineEventKind> = p.schedule().events.iter().map(|e| e.kind).collect();
    assert_eq!(kinds, [TimelineEventKind::FaultStarted, TimelineEventKind::FaultEnded]);
    // Never holds before the end of the run (0.2 s).
    let e = err(&text.replace("hold_s = 0.005", "hold_s = 0.5"));
    assert_eq!(e.field(), Some("faults[0].condition"), "{e}");
    assert_eq!(e.line(), Some(line_of(&text, "condition = \"gravity_below\"")));
    // A window past the run's end.
    let e = err(&text.replace("duration_s = 0.02", "duration_s = 2"));
    assert_eq!(e.field(), Some("faults[0].duration_s"), "{e}");
}
