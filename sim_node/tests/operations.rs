//! Rehearsing as operations do (issue 18), end to end through `sim_node run`: a `wait_until`
//! protocol waits for the injection and goes on at the right time; each fault kind of
//! `[[faults]]` is announced and visible in the recording, in the affected sensor only (every
//! other topic is the bytes of the same run without the fault); a bad fault is refused by
//! `check` and `run` alike, naming the field; the 31-parabola flight runs at `--pace max` with
//! the event engine and its checks pass.
//!
//! The runs are small (100–150 grains, 60–90 ms simulated, fast fidelity; the flight: 20
//! grains on the event engine); the flight takes a minute or two of the suite.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use msgs::geometry_msgs::{AccelStamped, WrenchStamped};
use msgs::sensor_msgs::{Image, Imu};
use msgs::spacegrains_msgs::{CommandAck, DriveState, ImpactArray, ProtocolEvent};
use testkit::recording::{messages_by_topic, read, Message};

const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");
const G0: f64 = 9.80665;

fn test_protocol(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/protocols").join(name)
}

/// Runs `protocol` into `out` at `--pace max`; the exit code, stderr and the recording by topic.
fn run(protocol: &Path, out: &Path, extra: &[&str]) -> (i32, String, BTreeMap<String, Vec<Message>>) {
    let o = Command::new(SIM_NODE)
        .arg("run")
        .arg(protocol)
        .arg("--out")
        .arg(out)
        .args(["--threads", "1", "--pace", "max"])
        .args(extra)
        .output()
        .unwrap();
    let stem = protocol.file_stem().unwrap().to_str().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let code = o.status.code().unwrap_or(-1);
    let path = out.join(format!("{stem}.mcap"));
    let topics = if path.exists() { messages_by_topic(&read(&path)) } else { BTreeMap::new() };
    (code, err, topics)
}

fn events(topics: &BTreeMap<String, Vec<Message>>) -> Vec<(u64, ProtocolEvent)> {
    topics["/spacegrains/protocol/events"]
        .iter()
        .map(|m| (m.log_time, msgs::decode_cdr(&m.data).unwrap()))
        .collect()
}

#[test]
fn a_wait_until_protocol_waits_for_the_injection_and_goes_on_at_the_right_time() {
    let dir = testkit::temp_dir!("injection");
    let (code, err, topics) = run(&test_protocol("ops-injection.toml"), dir.path(), &[]);
    assert_eq!(code, 0, "{err}");
    // Microgravity from 50 ms; |g| below 0.1 g held 10 ms: the drive starts at 60 ms.
    let ack = &topics["/spacegrains/drive/ack"][0];
    let a: CommandAck = msgs::decode_cdr(&ack.data).unwrap();
    assert!(a.accepted, "{a:?}");
    assert!(ack.log_time.abs_diff(60_000_000) <= 5_000, "drive at {} ns", ack.log_time);
    let ev = events(&topics);
    let kinds: Vec<(u8, &str)> = ev.iter().map(|(_, e)| (e.kind, e.step_name.as_str())).collect();
    assert_eq!(
        kinds,
        [
            (ProtocolEvent::PROMPT, "briefing"),
            (ProtocolEvent::STEP_STARTED, "injection"),
            (ProtocolEvent::STEP_ENDED, "injection"),
            (ProtocolEvent::PROMPT, "injection"),
            (ProtocolEvent::STEP_STARTED, "command 1"),
        ]
    );
    assert!(
        ev[2].0.abs_diff(60_000_000) <= 5_000 && ev[1].0 == 0,
        "{:?}",
        ev.iter().map(|e| e.0).collect::<Vec<_>>()
    );
    assert_eq!(ev[3].1.text, "microgravity: drive on");
    // The gravity topic agrees: 1.8 g before 50 ms, microgravity from then on.
    for m in &topics["/spacegrains/gravity"] {
        let g: AccelStamped = msgs::decode_cdr(&m.data).unwrap();
        let l = &g.accel.linear;
        let norm = (l.x * l.x + l.y * l.y + l.z * l.z).sqrt();
        match m.log_time {
            t if (20_000_000..49_900_000).contains(&t) => {
                assert!((norm - 1.8 * G0).abs() < 1e-9, "{t}: {norm}")
            }
            t if (50_100_000..250_000_000).contains(&t) => assert!(norm < 0.1 * G0, "{t}: {norm}"),
            _ => {}
        }
    }
    // And the drive: at rest until the command, ramping after it.
    for m in &topics["/spacegrains/drive/state"] {
        let s: DriveState = msgs::decode_cdr(&m.data).unwrap();
        if m.log_time < 59_000_000 {
            assert_eq!(s.bottom_target_amplitude_m, 0.0, "{}", m.log_time);
        } else if m.log_time > 61_000_000 {
            assert_eq!(s.bottom_target_amplitude_m, 0.005, "{}", m.log_time);
        }
    }
}

/// One fault kind: its `[[faults]]` table, the topics it may change, and what it must show.
struct Case {
    toml: &'static str,
    affected: &'static [&'static str],
    visible: fn(&[Message], &[Message]) -> Result<(), String>,
}

const START_NS: u64 = 20_000_000;
const END_NS: u64 = 35_000_000;

fn inside(m: &Message) -> bool {
    (START_NS..END_NS).contains(&m.log_time)
}

fn imu(m: &Message) -> f64 {
    msgs::decode_cdr::<Imu>(&m.data).unwrap().linear_acceleration.z
}

fn paired<'a>(base: &'a [Message], new: &'a [Message]) -> impl Iterator<Item = (&'a Message, &'a Message)> {
    base.iter().filter(|m| inside(m)).map(move |b| {
        let n = new
            .iter()
            .find(|n| n.log_time == b.log_time)
            .unwrap_or_else(|| panic!("no message at {}", b.log_time));
        (b, n)
    })
}

fn require(ok: bool, why: impl FnOnce() -> String) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(why())
    }
}

fn none_inside(_: &[Message], new: &[Message]) -> Result<(), String> {
    require(new.iter().all(|m| !inside(m)) && !new.is_empty(), || "messages inside the window".into())
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            toml: "kind = \"accelerometer_bias\"\ntarget = \"bottom\"\nbias_mps2 = 5.0",
            affected: &["/spacegrains/piston/bottom/accel"],
            visible: |b, n| {
                paired(b, n).try_for_each(|(b, n)| {
                    require((imu(n) - imu(b) - 5.0).abs() < 1e-9, || format!("{} vs {}", imu(n), imu(b)))
                })
            },
        },
        Case {
            toml: "kind = \"accelerometer_drift\"\ntarget = \"bottom\"\ndrift_mps2_per_s = 1000.0",
            affected: &["/spacegrains/piston/bottom/accel"],
            visible: |b, n| {
                paired(b, n).try_for_each(|(b, n)| {
                    let want = 1000.0 * (n.log_time - START_NS) as f64 * 1e-9;
                    require((imu(n) - imu(b) - want).abs() < 1e-6, || {
                        format!("drift {} vs {want}", imu(n) - imu(b))
                    })
                })
            },
        },
        Case {
            toml: "kind = \"accelerometer_stuck\"\ntarget = \"top\"",
            affected: &["/spacegrains/piston/top/accel"],
            visible: |_, n| {
                let held: Vec<f64> = n.iter().filter(|m| inside(m)).map(imu).collect();
                require(held.len() > 5 && held.windows(2).all(|w| w[0] == w[1]), || format!("{held:?}"))
            },
        },
        Case {
            toml: "kind = \"accelerometer_dropout\"\ntarget = \"bottom\"",
            affected: &["/spacegrains/piston/bottom/accel"],
            visible: none_inside,
        },
        Case {
            toml: "kind = \"accelerometer_saturation\"\ntarget = \"bottom\"\nlimit_mps2 = 0.5",
            affected: &["/spacegrains/piston/bottom/accel"],
            visible: |b, n| {
                let clipped = paired(b, n).filter(|(b, _)| imu(b).abs() > 0.5).count();
                paired(b, n).try_for_each(|(_, n)| require(imu(n).abs() <= 0.5, || format!("{}", imu(n))))?;
                require(clipped > 0, || "nothing to clip in the window".into())
            },
        },
        Case {
            toml: "kind = \"accelerometer_noise\"\ntarget = \"bottom\"\nnoise_rms_mps2 = 2.0",
            affected: &["/spacegrains/piston/bottom/accel"],
            visible: |b, n| {
                require(paired(b, n).all(|(b, n)| imu(b) != imu(n)), || "a reading without noise".into())
            },
        },
        Case {
            toml: "kind = \"force_dropout\"\ntarget = \"bottom\"",
            affected: &["/spacegrains/wall/bottom/force", "/spacegrains/wall/bottom/impacts"],
            visible: none_inside,
        },
        Case {
            toml: "kind = \"force_stuck\"\ntarget = \"top\"",
            affected: &["/spacegrains/wall/top/force", "/spacegrains/wall/top/impacts"],
            visible: |_, n| {
                let f: Vec<f64> = n
                    .iter()
                    .filter(|m| inside(m))
                    .map(|m| msgs::decode_cdr::<WrenchStamped>(&m.data).unwrap().wrench.force.z)
                    .collect();
                require(f.len() > 5 && f.windows(2).all(|w| w[0] == w[1]), || format!("{f:?}"))
            },
        },
        Case {
            toml: "kind = \"camera_frame_drop\"\ntarget = \"a\"",
            affected: &["/spacegrains/camera/a/image_raw", "/spacegrains/camera/a/camera_info"],
            visible: none_inside,
        },
        Case {
            toml: "kind = \"camera_freeze\"\ntarget = \"b\"",
            affected: &["/spacegrains/camera/b/image_raw"],
            visible: |b, n| {
                let last = b.iter().rfind(|m| m.log_time < START_NS).unwrap();
                let img = |m: &Message| msgs::decode_cdr::<Image>(&m.data).unwrap().data;
                paired(b, n).try_for_each(|(_, n)| {
                    require(img(n) == img(last), || format!("frame at {} moves", n.log_time))
                })
            },
        },
        Case {
            toml: "kind = \"camera_black\"\ntarget = \"a\"",
            affected: &["/spacegrains/camera/a/image_raw"],
            visible: |b, n| {
                paired(b, n).try_for_each(|(_, n)| {
                    let img: Image = msgs::decode_cdr(&n.data).unwrap();
                    require(!img.data.is_empty() && img.data.iter().all(|&p| p == 0), || "not black".into())
                })
            },
        },
    ]
}

/// The topics of `base` and `new` that differ, each with the first log time where they do.
fn differing(
    base: &BTreeMap<String, Vec<Message>>,
    new: &BTreeMap<String, Vec<Message>>,
) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    for topic in base.keys().chain(new.keys()) {
        let (b, n) = (base.get(topic).map_or(&[][..], |v| v), new.get(topic).map_or(&[][..], |v| v));
        let first = b
            .iter()
            .zip(n)
            .find(|(x, y)| x.log_time != y.log_time || x.data != y.data)
            .map(|(x, _)| x.log_time);
        if let Some(t) = first.or((b.len() != n.len()).then(|| b.len().min(n.len()) as u64)) {
            out.insert(topic.clone(), t);
        }
    }
    out
}

#[test]
fn each_fault_kind_is_visible_in_the_recording_and_in_the_affected_sensor_only() {
    let dir = testkit::temp_dir!("faults");
    let base_toml = std::fs::read_to_string(test_protocol("ops-faults-base.toml")).unwrap();
    let (code, err, base) = run(&test_protocol("ops-faults-base.toml"), &dir.path().join("base"), &[]);
    assert_eq!(code, 0, "{err}");
    for (k, case) in cases().iter().enumerate() {
        let protocol = dir.path().join("ops-faults-base.toml");
        let fault =
            format!("\n[[faults]]\nname = \"drill\"\n{}\nat_s = 0.02\nduration_s = 0.015\n", case.toml);
        std::fs::write(&protocol, format!("{base_toml}{fault}")).unwrap();
        let (code, err, new) = run(&protocol, &dir.path().join(format!("run{k}")), &[]);
        assert_eq!(code, 0, "{}: {err}", case.toml);
        // Announced: a start and an end event, at the window's edges.
        let ev = events(&new);
        let fault_events: Vec<(u64, u8)> =
            ev.iter().filter(|(_, e)| e.step_name == "drill").map(|(t, e)| (*t, e.kind)).collect();
        assert_eq!(fault_events.len(), 2, "{}: {fault_events:?}", case.toml);
        assert_eq!(fault_events[0].1, ProtocolEvent::FAULT_STARTED);
        assert_eq!(fault_events[1].1, ProtocolEvent::FAULT_ENDED);
        assert!(fault_events[0].0.abs_diff(START_NS) <= 5_000 && fault_events[1].0.abs_diff(END_NS) <= 5_000);
        // Only the sensor's topics (and the events, the diagnostics) differ from the run
        // without the fault, and not before it began.
        let diff = differing(&base, &new);
        for (topic, t) in &diff {
            let sensor = case.affected.iter().any(|a| topic.starts_with(a));
            let allowed = sensor || topic == "/spacegrains/protocol/events" || topic == "/diagnostics";
            assert!(allowed, "{}: {topic} differs from {t} ns", case.toml);
            assert!(
                topic == "/spacegrains/protocol/events" || *t >= START_NS - 10_000_000,
                "{}: {topic} at {t}",
                case.toml
            );
        }
        let main = case.affected[0];
        assert!(diff.contains_key(main), "{}: {main} does not change", case.toml);
        (case.visible)(&base[main], new.get(main).map_or(&[][..], |v| v))
            .unwrap_or_else(|e| panic!("{}: {e}", case.toml));
        if case.toml.contains("force_dropout") {
            let imp = &new["/spacegrains/wall/bottom/impacts"];
            assert!(imp.iter().all(|m| !inside(m)), "impacts of a lost sensor");
        }
        if case.toml.contains("force_stuck") {
            for m in new["/spacegrains/wall/top/impacts"].iter().filter(|m| inside(m)) {
                assert!(msgs::decode_cdr::<ImpactArray>(&m.data).unwrap().impacts.is_empty());
            }
        }
    }
}

#[test]
fn gravity_faults_reach_the_grains_and_the_gravity_topic_from_their_start() {
    let dir = testkit::temp_dir!("gravity-faults");
    let base_toml = std::fs::read_to_string(test_protocol("ops-faults-base.toml")).unwrap();
    let (_, _, base) = run(&test_protocol("ops-faults-base.toml"), &dir.path().join("base"), &[]);
    for (k, toml) in [
        "kind = \"g_spike\"\naccel_mps2 = [0.0, 0.0, -50.0]",
        "kind = \"jitter_burst\"\njitter_rms_mps2 = 5.0\njitter_band_hz = [1.0, 100.0]",
    ]
    .iter()
    .enumerate()
    {
        let protocol = dir.path().join("ops-faults-base.toml");
        std::fs::write(
            &protocol,
            format!("{base_toml}\n[[faults]]\n{toml}\nat_s = 0.02\nduration_s = 0.015\n"),
        )
        .unwrap();
        let (code, err, new) = run(&protocol, &dir.path().join(format!("run{k}")), &[]);
        assert_eq!(code, 0, "{toml}: {err}");
        let diff = differing(&base, &new);
        for (topic, t) in &diff {
            assert!(
                topic == "/spacegrains/protocol/events" || *t >= START_NS - 1_000_000,
                "{toml}: {topic} at {t}"
            );
        }
        for (b, n) in paired(&base["/spacegrains/gravity"], &new["/spacegrains/gravity"]) {
            let z = |m: &Message| msgs::decode_cdr::<AccelStamped>(&m.data).unwrap().accel.linear.z;
            if k == 0 {
                assert!((z(n) - z(b) + 50.0).abs() < 1e-9, "{}", z(n));
            } else {
                assert_ne!(z(n), z(b));
            }
        }
        // The grains feel it: the pistons' grain forces change within the window.
        assert!(
            diff.get("/spacegrains/piston/bottom/state").is_some_and(|t| *t < END_NS + 20_000_000),
            "{toml}: {diff:?}"
        );
    }
}

#[test]
fn a_bad_fault_is_refused_by_check_and_run_naming_the_field() {
    let dir = testkit::temp_dir!("bad-faults");
    let base_toml = std::fs::read_to_string(test_protocol("ops-faults-base.toml")).unwrap();
    for (toml, field) in [
        (
            "kind = \"accelerometer_bias\"\ntarget = \"middle\"\nbias_mps2 = 1.0\nat_s = 0.01",
            "faults[0].target",
        ),
        ("kind = \"accelerometer_bias\"\ntarget = \"bottom\"\nat_s = 0.01", "faults[0].bias_mps2"),
        ("kind = \"force_dropout\"\ntarget = \"y_plus\"\nat_s = 0.01", "faults[0].target"),
        ("kind = \"camera_black\"\ntarget = \"a\"\nat_s = 0.05\nduration_s = 1.0", "faults[0].duration_s"),
        ("kind = \"g_spike\"\naccel_mps2 = [0.0, 0.0, nan]\nat_s = 0.01", "faults[0].accel_mps2[2]"),
        ("kind = \"g_spike\"\naccel_mps2 = [0.0, 0.0, 1.0]\ntarget = \"a\"\nat_s = 0.01", "faults[0].target"),
        ("kind = \"bus_delay\"\ndelay_s = -1\nat_s = 0.01", "faults[0].delay_s"),
        ("kind = \"loss_of_signal\"", "faults[0]"),
        (
            "kind = \"loss_of_signal\"\nat_s = 0.01\ncondition = \"gravity_below\"\nthreshold_g = 0.1",
            "faults[0].condition",
        ),
        ("kind = \"stuck_piston\"\nat_s = 0.01", "faults[0].kind"),
        ("kind = \"clock_jump\"\noffset_s = -1.0\nat_s = 0.01", "faults[0].offset_s"),
    ] {
        let protocol = dir.path().join("bad-fault.toml");
        let dur = if toml.contains("duration_s") { "" } else { "\nduration_s = 0.01" };
        std::fs::write(&protocol, format!("{base_toml}\n[[faults]]\n{toml}{dur}\n")).unwrap();
        for cmd in [vec!["check"], vec!["run", "--out", dir.path().to_str().unwrap()]] {
            let o = Command::new(SIM_NODE).args(&cmd).arg(&protocol).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{cmd:?} {toml}: {err}");
            assert!(err.contains(&format!(": {field}:")), "{cmd:?} {toml}: {err}");
        }
    }
}

#[test]
fn the_31_parabola_flight_runs_at_max_pace_on_the_event_engine_and_its_checks_pass() {
    let dir = testkit::temp_dir!("flight");
    let protocol = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../recordings/protocols/operations/parabolic-flight-31.toml");
    let t0 = Instant::now();
    let (code, err, topics) = run(&protocol, dir.path(), &["--engine", "event"]);
    let wall_s = t0.elapsed().as_secs_f64();
    println!("31-parabola flight: {wall_s:.1} s of wall time at --pace max");
    assert_eq!(code, 0, "{err}");
    let ev = events(&topics);
    let drive_on =
        ev.iter().filter(|(_, e)| e.kind == ProtocolEvent::PROMPT && e.text.contains("drive on")).count();
    assert_eq!(drive_on, 31);
    let passed = ev.iter().filter(|(_, e)| e.kind == ProtocolEvent::CHECK_PASSED).count();
    assert_eq!(
        passed,
        ev.iter()
            .filter(|(_, e)| e.kind >= ProtocolEvent::CHECK_PASSED && e.kind <= ProtocolEvent::CHECK_FAILED)
            .count()
    );
    assert!(passed >= 3);
    // Each injection is 1 s into a microgravity phase of the A310 profile.
    let injections: Vec<f64> = ev
        .iter()
        .filter(|(_, e)| e.kind == ProtocolEvent::STEP_ENDED && e.step_name.starts_with("injection"))
        .map(|(t, _)| *t as f64 * 1e-9)
        .collect();
    assert_eq!(injections.len(), 31);
    for (want, got) in
        [(31.0, injections[0]), (393.0, injections[1]), (1243.0, injections[6]), (5131.0, injections[30])]
    {
        assert!((got - want).abs() < 1e-3, "injection at {got} s, expected {want} s");
    }
}

#[test]
fn every_operations_protocol_passes_check() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/protocols/operations");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let o = Command::new(SIM_NODE).arg("check").arg(&path).output().unwrap();
        assert!(o.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&o.stderr));
        names.push(path.file_name().unwrap().to_string_lossy().to_string());
    }
    names.sort();
    assert_eq!(names, ["fault-drill.toml", "iss-session-los.toml", "parabolic-flight-31.toml"]);
}

/// The stamp at the start of a payload (a Header's, or /clock's), in ns.
fn first_stamp_ns(data: &[u8]) -> i64 {
    let sec = i32::from_le_bytes(data[4..8].try_into().unwrap());
    let nanosec = u32::from_le_bytes(data[8..12].try_into().unwrap());
    i64::from(sec) * 1_000_000_000 + i64::from(nanosec)
}

#[test]
fn a_clock_jump_moves_the_instruments_stamps_and_nothing_else() {
    let dir = testkit::temp_dir!("clock-jump");
    let base_toml = std::fs::read_to_string(test_protocol("ops-faults-base.toml")).unwrap();
    let (_, _, base) = run(&test_protocol("ops-faults-base.toml"), &dir.path().join("base"), &[]);
    let protocol = dir.path().join("ops-faults-base.toml");
    let fault = "\n[[faults]]\nkind = \"clock_jump\"\noffset_s = 2.5\nat_s = 0.02\nduration_s = 0.015\n";
    std::fs::write(&protocol, format!("{base_toml}{fault}")).unwrap();
    let (code, err, new) = run(&protocol, &dir.path().join("jump"), &[]);
    assert_eq!(code, 0, "{err}");
    let mut jumped = 0;
    for (topic, msgs_base) in &base {
        if topic == "/spacegrains/protocol/events" || topic == "/diagnostics" {
            continue;
        }
        let msgs_new = &new[topic];
        assert_eq!(msgs_base.len(), msgs_new.len(), "{topic}");
        for (b, n) in msgs_base.iter().zip(msgs_new) {
            assert_eq!(b.log_time, n.log_time, "{topic}: the recorder's times keep the true time");
            let shift = first_stamp_ns(&n.data) - first_stamp_ns(&b.data);
            if inside(b) {
                assert_eq!(shift, 2_500_000_000, "{topic} at {}", b.log_time);
                jumped += 1;
            } else if b.log_time >= END_NS + 1_000_000 {
                assert_eq!(b.data, n.data, "{topic} at {}: back to the true time", b.log_time);
            }
        }
    }
    assert!(jumped > 100, "{jumped}");
    // The announcements keep the true time.
    let ev = events(&new);
    let start = ev.iter().find(|(_, e)| e.kind == ProtocolEvent::FAULT_STARTED).unwrap();
    assert_eq!(first_stamp_ns(&topics_data(&new, start.0)), start.0 as i64);
}

/// The payload of the protocol event logged at `t_ns`.
fn topics_data(topics: &BTreeMap<String, Vec<Message>>, t_ns: u64) -> Vec<u8> {
    topics["/spacegrains/protocol/events"].iter().find(|m| m.log_time == t_ns).unwrap().data.clone()
}
