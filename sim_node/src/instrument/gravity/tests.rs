//! Unit tests of the gravity profiles.

use super::*;
use granular::AccelerationField;

const G0: f64 = STANDARD_GRAVITY_MPS2;

fn mean_rms(tl: &GravityTimeline, t0: f64, t1: f64, dt: f64) -> (Vector3<f64>, Vector3<f64>) {
    let n = ((t1 - t0) / dt) as usize;
    let mut sum = Vector3::zeros();
    let mut sq = Vector3::zeros();
    for k in 0..n {
        let a = tl.field_mps2(t0 + (k as f64 + 0.5) * dt);
        sum += a;
        sq += a.component_mul(&a);
    }
    let mean = sum / n as f64;
    let var = sq / n as f64 - mean.component_mul(&mean);
    (mean, var.map(|v| v.max(0.0).sqrt()))
}

#[test]
fn parabola_levels_and_phase_timing() -> Result<(), GravityError> {
    let p = ParabolicFlightProfile::default();
    let tl = GravityProfile::ParabolicFlight(p).build(1)?;
    // 10 s lead-in + 31 × (20 + 22 + 20) s + 30 × 100 s between parabolas.
    assert_eq!(tl.duration_s(), Some(10.0 + 31.0 * 62.0 + 30.0 * 100.0));
    let cases = [
        (5.0, FlightPhase::OneG),
        (20.0, FlightPhase::PullUp),
        (41.0, FlightPhase::Microgravity),
        (62.0, FlightPhase::PullOut),
        (100.0, FlightPhase::OneG),
        (172.5, FlightPhase::PullUp),
        (1e6, FlightPhase::OneG),
    ];
    for (t, want) in cases {
        assert_eq!(tl.phase_at(t), want, "t = {t}");
    }
    let segs = tl.segments();
    assert_eq!(segs.len(), 1 + 31 * 3 + 30 + 1);
    let mu: Vec<_> = segs.iter().filter(|s| s.phase == FlightPhase::Microgravity).collect();
    assert_eq!(mu.len(), 31);
    assert_eq!((mu[0].start_s, mu[0].end_s, mu[30].parabola), (30.0, 52.0, 30));
    // 1 g level flight and 1.8 g pull-up / pull-out along −z.
    assert!((tl.field_mps2(5.0) - Vector3::new(0.0, 0.0, -G0)).norm() < 1e-12);
    assert!((tl.field_mps2(15.0).norm() - 1.8 * G0).abs() < 1e-12);
    assert!((tl.field_mps2(60.0).norm() - 1.8 * G0).abs() < 1e-12);
    // Microgravity: mean ≈ 0 within the jitter, RMS ≈ 0.01 g (22 s window: 25 %).
    let rms = p.jitter_rms_g * G0;
    let (mean, sd) = mean_rms(&tl, 30.0, 52.0, 1e-3);
    for k in 0..3 {
        assert!(mean[k].abs() < 0.3 * rms, "axis {k}: mean {} vs rms {rms}", mean[k]);
        assert!((sd[k] / rms - 1.0).abs() < 0.25, "axis {k}: sd {}", sd[k]);
    }
    Ok(())
}

#[test]
fn an_a310_flight_flies_its_parabolas_in_sets_with_longer_breaks() -> Result<(), GravityError> {
    // The first parabola alone, then six sets of five: 1 min within a set, 5 min between sets.
    let p = ParabolicFlightProfile {
        parabolas_per_set: 5,
        first_set_parabolas: Some(1),
        level_1g_s: 60.0,
        set_break_1g_s: 300.0,
        ..ParabolicFlightProfile::default()
    };
    let tl = GravityProfile::ParabolicFlight(p).build(1)?;
    assert_eq!(tl.duration_s(), Some(10.0 + 31.0 * 62.0 + 24.0 * 60.0 + 6.0 * 300.0));
    let starts: Vec<f64> =
        tl.segments().iter().filter(|s| s.phase == FlightPhase::PullUp).map(|s| s.start_s).collect();
    let gaps: Vec<f64> = starts.windows(2).map(|w| w[1] - w[0] - 62.0).collect();
    assert_eq!(gaps.len(), 30);
    for (k, gap) in gaps.iter().enumerate() {
        // Parabola k + 1 starts a set when k + 1 = 1, 6, 11, …
        let want = if k % 5 == 0 { 300.0 } else { 60.0 };
        assert!((gap - want).abs() < 1e-9, "before parabola {}: {gap} s", k + 2);
    }
    let bad = ParabolicFlightProfile { first_set_parabolas: Some(0), ..p };
    assert!(GravityProfile::ParabolicFlight(bad).build(1).is_err());
    Ok(())
}

#[test]
fn jitter_rms_matches_over_a_long_window() -> Result<(), GravityError> {
    let iss = IssProfile { jitter_rms_mps2: 1e-3, jitter_band_hz: [0.1, 10.0], ..IssProfile::default() };
    let tl = GravityProfile::Iss(iss).build(42)?;
    let (mean, sd) = mean_rms(&tl, 0.0, 300.0, 1.0 / 997.0);
    for k in 0..3 {
        assert!((sd[k] / 1e-3 - 1.0).abs() < 0.10, "axis {k}: {}", sd[k]);
        assert!((mean[k] - iss.quasi_steady_mps2[k]).abs() < 0.05e-3, "axis {k}: mean {}", mean[k]);
    }
    let rocket = SoundingRocketProfile { jitter_rms_g: 1e-4, ..SoundingRocketProfile::default() };
    let tl = GravityProfile::SoundingRocket(rocket).build(3)?;
    let (_, sd) = mean_rms(&tl, 0.0, 300.0, 1.0 / 997.0);
    for k in 0..3 {
        assert!((sd[k] / (1e-4 * G0) - 1.0).abs() < 0.10, "axis {k}: {}", sd[k]);
    }
    Ok(())
}

#[test]
fn same_seed_same_values_in_any_order() -> Result<(), GravityError> {
    let p = GravityProfile::Iss(IssProfile::default());
    let (a, b, c) = (p.build(7)?, p.build(7)?, p.build(8)?);
    let times: Vec<f64> = (0..500).map(|k| k as f64 * 1.234_567).collect();
    let forward: Vec<_> = times.iter().map(|&t| a.field_mps2(t)).collect();
    let backward: Vec<_> = times.iter().rev().map(|&t| b.field_mps2(t)).collect();
    for (x, y) in forward.iter().zip(backward.iter().rev()) {
        assert_eq!(x, y);
    }
    let differ = times.iter().filter(|&&t| a.field_mps2(t) != c.field_mps2(t)).count();
    assert!(differ > 490, "{differ}");
    Ok(())
}

#[test]
fn iss_quasi_steady_level() -> Result<(), GravityError> {
    let d = IssProfile::default();
    assert!((Vector3::from(d.quasi_steady_mps2).norm() - 1e-6 * G0).abs() < 1e-18);
    // The default jitter is the limit curve's RMS over 0.01–10 Hz: 235 µg.
    assert!((d.jitter_rms_mps2 / G0 - 2.351e-4).abs() < 1e-6, "{}", d.jitter_rms_mps2 / G0);
    let quiet = IssProfile { jitter_rms_mps2: 0.0, ..d };
    let tl = GravityProfile::Iss(quiet).build(0)?;
    for t in [0.0, 17.0, 599.9] {
        assert_eq!(tl.field_mps2(t), Vector3::from(d.quasi_steady_mps2));
        assert_eq!(tl.phase_at(t), FlightPhase::Microgravity);
    }
    assert_eq!(tl.duration_s(), None);
    // Limit curve: flat 1.6 µg bands integrate to 1.6 µg·√(ln 10 / w) per decade.
    let w = 2f64.powf(1.0 / 6.0) - 2f64.powf(-1.0 / 6.0);
    let decade = iss_vibratory_limit_rms_g(0.01, 0.1);
    assert!((decade - 1.6e-6 * (10f64.ln() / w).sqrt()).abs() < 1e-15);
    Ok(())
}

#[test]
fn drop_tower_phases_and_stop() -> Result<(), GravityError> {
    let p = DropTowerProfile::default();
    let tl = GravityProfile::DropTower(p).build(0)?;
    let t_dec = p.deceleration_s();
    assert!((t_dec - 0.1537).abs() < 5e-4, "{t_dec}");
    assert_eq!(tl.duration_s(), Some(1.0 + 4.74 + t_dec + 1.0));
    assert_eq!(tl.phase_at(0.5), FlightPhase::OneG);
    assert_eq!(tl.phase_at(3.0), FlightPhase::Microgravity);
    assert_eq!(tl.phase_at(5.8), FlightPhase::Deceleration);
    assert_eq!(tl.phase_at(7.0), FlightPhase::OneG);
    assert!((tl.field_mps2(3.0).norm() - 1e-6 * G0).abs() < 1e-15);
    // Peak 50 g at mid-pulse; the pulse takes out the velocity of the fall and of itself.
    let t0 = 5.74;
    assert!((tl.field_mps2(t0 + 0.5 * t_dec).norm() - 50.0 * G0).abs() < 1e-9);
    let n = 100_000;
    let h = t_dec / n as f64;
    let impulse: f64 = (0..n).map(|k| -tl.field_mps2(t0 + (k as f64 + 0.5) * h).z * h).sum();
    let want = G0 * (4.74 + t_dec);
    assert!((impulse / want - 1.0).abs() < 1e-6, "{impulse} vs {want}");
    Ok(())
}

#[test]
fn sounding_rocket_residual_and_hold() -> Result<(), GravityError> {
    let tl = GravityProfile::SoundingRocket(SoundingRocketProfile::default()).build(0)?;
    assert_eq!(tl.duration_s(), Some(360.0));
    assert_eq!(tl.phase_at(100.0), FlightPhase::Microgravity);
    assert_eq!(tl.phase_at(400.0), FlightPhase::Held);
    assert!((tl.field_mps2(100.0) - Vector3::new(0.0, 0.0, -1e-4 * G0)).norm() < 1e-15);
    assert_eq!(tl.field_mps2(400.0), tl.field_mps2(100.0));
    Ok(())
}

const CSV: &str = "# SAMS-like record\n\
                   t_s, ax, ay, az, temp\n\
                   0.0, 0.0, 0.0, 1.0, 20\n\
                   \n\
                   1.0, 0.5, 0.0, 0.0, 20\n\
                   3.0, 0.5, -1.0, 0.0, 21\n";

#[test]
fn csv_interpolates_holds_and_converts() -> Result<(), GravityError> {
    let spec = CsvProfile { units: CsvUnits::G, ..CsvProfile::default() };
    let tl = spec.build_from_str(CSV, "mem.csv")?;
    assert_eq!(tl.duration_s(), Some(3.0));
    // Accelerometer readings → field = −reading, in g.
    let at = |t| tl.field_mps2(t) / -G0;
    assert!((at(0.5) - Vector3::new(0.25, 0.0, 0.5)).norm() < 1e-12);
    assert!((at(2.0) - Vector3::new(0.5, -0.5, 0.0)).norm() < 1e-12);
    assert!((at(-1.0) - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    assert!((at(9.0) - Vector3::new(0.5, -1.0, 0.0)).norm() < 1e-12);
    assert_eq!(tl.phase_at(1.5), FlightPhase::Recorded);
    assert_eq!(tl.phase_at(3.5), FlightPhase::Held);
    let field = CsvProfile { quantity: CsvQuantity::Field, time_offset_s: 1.0, ..CsvProfile::default() };
    let tl = field.build_from_str(CSV, "mem.csv")?;
    assert!((tl.field_mps2(0.0) - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
    // The file path is read by build().
    let path = std::env::temp_dir().join(format!("spacegrains-gravity-{}.csv", std::process::id()));
    std::fs::write(&path, CSV).map_err(|source| GravityError::Io { path: "tmp".into(), source })?;
    let spec = CsvProfile { path: path.to_string_lossy().into_owned(), ..CsvProfile::default() };
    let tl = GravityProfile::Csv(spec).build(0);
    let _ = std::fs::remove_file(&path);
    assert!((tl?.field_mps2(0.0) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    Ok(())
}

#[test]
fn csv_errors_name_the_line() {
    let spec = CsvProfile::default();
    let parse = |text: &str| spec.build_from_str(text, "rec.csv");
    let e = parse("t_s,ax,ay,az\n0,0,0,0\n1,0,zero,0\n");
    assert!(matches!(e, Err(GravityError::CsvSyntax { line: 3, .. })), "{e:?}");
    if let Err(e) = e {
        assert_eq!(e.to_string(), "rec.csv:3: column `ay`: `zero` is not a number");
    }
    let e = parse("t_s,ax,ay,az\n0,0,0,0\n1,0,0\n");
    assert!(matches!(e, Err(GravityError::CsvSyntax { line: 3, .. })), "{e:?}");
    let e = parse("t_s,ax,ay,az\n0,0,0,0\n1,NaN,0,0\n");
    assert!(matches!(e, Err(GravityError::CsvNonFinite { line: 3, .. })), "{e:?}");
    let e = parse("t_s,ax,ay,az\n0,0,0,0\n2,0,0,0\n# note\n2,0,0,0\n");
    assert!(matches!(e, Err(GravityError::CsvNonMonotonic { line: 5, .. })), "{e:?}");
    let e = parse("time,ax,ay,az\n0,0,0,0\n");
    assert!(matches!(e, Err(GravityError::CsvMissingColumn { line: 1, .. })), "{e:?}");
    assert!(matches!(parse("t_s,ax,ay,az\n"), Err(GravityError::CsvEmpty { .. })));
    assert!(matches!(parse("# nothing\n"), Err(GravityError::CsvEmpty { .. })));
    let missing = CsvProfile { path: "/nonexistent/record.csv".into(), ..CsvProfile::default() };
    assert!(matches!(GravityProfile::Csv(missing).build(0), Err(GravityError::Io { .. })));
}

#[test]
fn invalid_settings_are_rejected() {
    let bad = [
        GravityProfile::ParabolicFlight(ParabolicFlightProfile { parabolas: 0, ..Default::default() }),
        GravityProfile::ParabolicFlight(ParabolicFlightProfile {
            jitter_band_hz: [5.0, 1.0],
            ..Default::default()
        }),
        GravityProfile::ParabolicFlight(ParabolicFlightProfile {
            g_direction: [0.0; 3],
            ..Default::default()
        }),
        GravityProfile::DropTower(DropTowerProfile { deceleration_peak_g: 1.5, ..Default::default() }),
        GravityProfile::Iss(IssProfile { jitter_rms_mps2: f64::NAN, ..Default::default() }),
        GravityProfile::Constant(ConstantProfile { acceleration_mps2: [f64::INFINITY, 0.0, 0.0] }),
        GravityProfile::SoundingRocket(SoundingRocketProfile { microgravity_s: 0.0, ..Default::default() }),
    ];
    for p in bad {
        assert!(matches!(p.build(0), Err(GravityError::Config(_))), "{p:?}");
    }
}

#[test]
fn none_and_constant() -> Result<(), GravityError> {
    let none = GravityProfile::default().build(0)?;
    assert_eq!(none.field_mps2(12.0), Vector3::zeros());
    assert_eq!(none.phase_at(12.0), FlightPhase::Microgravity);
    let field: Box<dyn AccelerationField> =
        Box::new(GravityProfile::Constant(ConstantProfile::default()).build(0)?);
    assert_eq!(field.acceleration_mps2(3.0), Vector3::new(0.0, 0.0, -G0));
    Ok(())
}

#[test]
fn toml_protocol_sections() -> Result<(), toml::de::Error> {
    let p: GravityProfile = toml::from_str("profile = \"parabolic_flight\"\nparabolas = 5\n")?;
    assert_eq!(
        p,
        GravityProfile::ParabolicFlight(ParabolicFlightProfile { parabolas: 5, ..Default::default() })
    );
    let p: GravityProfile = toml::from_str("profile = \"none\"")?;
    assert_eq!(p, GravityProfile::None);
    let p: GravityProfile = toml::from_str("profile = \"drop_tower\"")?;
    assert_eq!(p, GravityProfile::DropTower(DropTowerProfile::default()));
    let p: GravityProfile =
        toml::from_str("profile = \"csv\"\npath = \"g.csv\"\nunits = \"g\"\nquantity = \"field\"\n")?;
    assert!(matches!(
        p,
        GravityProfile::Csv(CsvProfile { units: CsvUnits::G, quantity: CsvQuantity::Field, .. })
    ));
    assert!(toml::from_str::<GravityProfile>("profile = \"iss\"\njitter_rms = 1.0\n").is_err());
    assert!(toml::from_str::<GravityProfile>("profile = \"moon\"").is_err());
    for p in [
        GravityProfile::Iss(IssProfile::default()),
        GravityProfile::SoundingRocket(SoundingRocketProfile::default()),
        GravityProfile::Constant(ConstantProfile::default()),
    ] {
        let text = toml::to_string(&p).unwrap_or_default();
        assert_eq!(toml::from_str::<GravityProfile>(&text)?, p, "{text}");
    }
    assert_eq!(FlightPhase::PullUp.label(), "pull-up");
    assert_eq!(serde_json::to_string(&FlightPhase::OneG).unwrap_or_default(), "\"1g\"");
    Ok(())
}
