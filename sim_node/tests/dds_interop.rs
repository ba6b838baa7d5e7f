//! The twin on ROS 2 over DDS, checked against an implementation nobody here wrote (Eclipse
//! Cyclone DDS, PyPI `cyclonedds`, driven by `scripts/oracles/dds_interop.py`) and against its own
//! recording (`bridge record` over DDS).
//!
//! Network safety: every test re-executes itself through `scripts/ci/netns.sh`, i.e. inside a
//! private network namespace with only the loopback interface; nothing opens DDS in the host
//! namespace (docs/network-safety.md). Each test gets its own namespace, so tests run in
//! parallel without hearing each other.
//!
//! Needs: root (for `unshare -n`), Python 3 (the test creates `./.venv` with
//! `scripts/setup-python.sh` if cyclonedds is missing).
#![cfg(feature = "dds")]
#![allow(clippy::unwrap_used)]

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

mod bus_support;
use bus_support::*;
use testkit::recording::message_counts;
use testkit::{netns, venv_python};

/// What the independent client needs from the venv.
const PY_IMPORTS: &str = "cyclonedds.domain";

/// Outside the namespace, before the test re-runs inside: the venv with the client's imports
/// (setting it up may download the pinned packages).
fn prepare() {
    venv_python(PY_IMPORTS);
}

/// Cyclone DDS receives the twin's accelerometer, force, camera and clock topics and decodes
/// them with its own IDL types; a drive command is acknowledged and drive/state follows; bad
/// commands (NaN, out of range, unknown piston, malformed CDR) are rejected with a reason; the
/// service answers; a 2 s flood at 10 000 commands/s is answered command by command (the full
/// 10 s flood is `cyclonedds_full_flood_10_s_at_10000_per_s`). The twin
/// loses no telemetry in its own recording: every telemetry topic has exactly the messages of
/// the same protocol run without a bus.
#[test]
fn cyclonedds_peer_reads_telemetry_and_commands_the_drive() {
    if !netns::enter("cyclonedds_peer_reads_telemetry_and_commands_the_drive", prepare) {
        return;
    }
    let python = venv_python(PY_IMPORTS);
    let proto = protocol("dds-interop.toml");
    let out_bus = testkit::temp_dir!("bus");
    let mut sim = sim_node(&proto, &out_bus, &["--ros2", "--pace", "max"])
        .env("SPACEGRAINS_DDS_SERVICE_MAPPING", "cyclone")
        .env("ROS_DOMAIN_ID", "7")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let py = Command::new(&python)
        .arg(testkit::oracle("dds_interop.py"))
        .args(["--domain", "7", "--timeout-s", "90", "--flood-s", "2", "--flood-rate", "10000"])
        .args(["--latency-commands", "20"])
        .output()
        .unwrap();
    let sim_status = wait_timeout(&mut sim, Duration::from_secs(240), "sim_node run --ros2");
    let py_out = String::from_utf8_lossy(&py.stdout);
    let py_err = String::from_utf8_lossy(&py.stderr);
    eprintln!("{py_err}");
    assert!(py.status.success(), "dds_interop.py failed ({:?}):\n{py_out}\n{py_err}", py.status);
    let summary: serde_json::Value = serde_json::from_str(py_out.lines().last().unwrap()).unwrap();
    assert_eq!(summary["ok"], true);
    assert_eq!(summary["flood"]["answered"], 20000, "{summary}");
    assert!(sim_status.success(), "sim_node: {sim_status:?}");

    let rep = report(&out_bus, "dds-interop");
    let dds = &rep["transports"]["dds"];
    let offered = dds["offered"].as_u64().unwrap();
    assert_eq!(offered, dds["sent"].as_u64().unwrap() + dds["dropped"].as_u64().unwrap(), "{dds}");
    // 20 000 flood + 20 latency + 1 valid + 4 bad + 1 malformed on the topic, 2 service calls.
    assert_eq!(dds["received"].as_u64().unwrap(), 20_028, "{dds}");
    assert_eq!(rep["pacing"]["commands_received"], 20_028);
    assert_eq!(rep["pacing"]["commands_rejected"], 2000 + 5 + 1);

    let bus_counts = message_counts(out_bus.join("dds-interop.mcap"));
    // Every command recorded on drive/command except the malformed one (it has no valid
    // payload to record), and one ack per command.
    assert_eq!(bus_counts["/spacegrains/drive/command"], 20_027);

    // The same protocol without a bus: the same telemetry, message for message.
    let out_ref = testkit::temp_dir!("ref");
    let st = sim_node(&proto, &out_ref, &[]).stdout(Stdio::null()).status().unwrap();
    assert!(st.success());
    let ref_counts = message_counts(out_ref.join("dds-interop.mcap"));
    // One ack per bus command, besides those of the protocol's own commands.
    assert_eq!(bus_counts["/spacegrains/drive/ack"], 20_028 + ref_counts["/spacegrains/drive/ack"]);
    assert_eq!(telemetry(&bus_counts), telemetry(&ref_counts));
}

/// Issue 4's flood at full size: 10 000 commands/s for 10 s (every tenth bad, five kinds in
/// turn) from Cyclone DDS while the twin runs `bus-flood.toml` (event engine, 20 s) in realtime
/// pace. Every command is answered with the right verdict (bad ones with a reason naming the
/// field), no command is discarded, every ack reaches the peer and the twin's MCAP, the twin
/// runs its 20 s to the end (its lag and real-time factor are printed, not asserted: speed is
/// for benchmarks), and its telemetry is the run without a bus, message for message. 29–43 s
/// of wall time, in parallel with the other tests of this file (the figures it prints:
/// `cargo test -p sim_node --test dds_interop -- --nocapture full_flood`).
#[test]
fn cyclonedds_full_flood_10_s_at_10000_per_s() {
    if !netns::enter("cyclonedds_full_flood_10_s_at_10000_per_s", prepare) {
        return;
    }
    const FLOOD_S: u64 = 10;
    const RATE_HZ: u64 = 10_000;
    let n = FLOOD_S * RATE_HZ;
    let python = venv_python(PY_IMPORTS);
    let proto = protocol("bus-flood.toml");
    let out_bus = testkit::temp_dir!("flood-bus");
    let mut sim = sim_node(&proto, &out_bus, &["--ros2", "--pace", "realtime"])
        .env("SPACEGRAINS_DDS_SERVICE_MAPPING", "cyclone")
        .env("ROS_DOMAIN_ID", "8")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let py = Command::new(&python)
        .arg(testkit::oracle("dds_interop.py"))
        .args(["--domain", "8", "--timeout-s", "120"])
        .args(["--flood-s", &FLOOD_S.to_string(), "--flood-rate", &RATE_HZ.to_string()])
        .output()
        .unwrap();
    let sim_status = wait_timeout(&mut sim, Duration::from_secs(240), "sim_node run --ros2");
    let peer_zero =
        ["wrong_verdict", "rejected_without_reason", "wrong_reason", "duplicated", "write_errors"];
    check_full_flood(&py, sim_status, &proto, &out_bus, "dds", n, FLOOD_S as f64, &peer_zero);
}

/// `bridge record` of a twin on the bus has the twin's topics and message counts: every
/// topic, including the commands it heard and their acknowledgements.
#[test]
fn bridge_record_hears_what_the_twin_records() {
    if !netns::enter("bridge_record_hears_what_the_twin_records", prepare) {
        return;
    }
    let out = testkit::temp_dir!("record");
    let heard = out.join("heard.mcap");
    let catalogue = msgs::catalogue::Catalogue::default();
    let cfg = bridge::BusConfig::from_env("recorder_under_test", "/spacegrains").unwrap();
    let mut listeners: Vec<Box<dyn bridge::Listener>> =
        vec![Box::new(bridge::dds::DdsListener::open(&cfg, &catalogue).unwrap())];
    let stop = AtomicBool::new(false);
    let proto = protocol("e2e-all-streams.toml");
    let (rec, sim_status) = std::thread::scope(|s| {
        let recorder = std::thread::Builder::new()
            .name("recorder".into())
            .spawn_scoped(s, || bridge::record_cmd::record(&mut listeners, &catalogue, &heard, None, &stop))
            .unwrap();
        let mut sim = sim_node(&proto, &out, &["--ros2", "--pace", "max"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let st = wait_timeout(&mut sim, Duration::from_secs(180), "sim_node run --ros2");
        // Let the last samples arrive, then finish the file.
        std::thread::sleep(Duration::from_secs(1));
        stop.store(true, Ordering::SeqCst);
        (recorder.join().unwrap(), st)
    });
    assert!(sim_status.success(), "{sim_status:?}");
    let rec = rec.unwrap();
    assert_eq!(rec.discarded["dds"], 0);
    let twin = message_counts(out.join("e2e-all-streams.mcap"));
    let got = message_counts(&heard);
    assert_eq!(rec.counts, got);
    // RELIABLE everywhere, nothing dropped by the twin (checked below), a second of discovery
    // before the first step: the recording over the bus is the twin's own, topic by topic.
    let rep = report(&out, "e2e-all-streams");
    assert_eq!(rep["transports"]["dds"]["dropped"], 0, "{}", rep["transports"]);
    assert_eq!(got.keys().collect::<Vec<_>>(), twin.keys().collect::<Vec<_>>(), "the same topics");
    // KEEP_LAST writers may replace a sample a slow reader has not acknowledged yet (the QoS
    // allows it, and nobody can count it): at most 1 % of the messages, none ever invented.
    let mut missing = 0;
    for (topic, n) in &twin {
        let h = got[topic];
        assert!(h <= *n, "{topic}: heard {h} > recorded {n}");
        missing += n - h;
    }
    let total: u64 = twin.values().sum();
    eprintln!("bridge record: {} of {total} messages heard, {missing} missing", total - missing);
    assert!(missing * 100 <= total, "{missing} of {total} messages missing:\n{got:?}\n{twin:?}");
}

/// Issue 20: a reliable reader that stops acknowledging (a Cyclone DDS process, SIGSTOPped
/// once it has a frame of each camera) made each reliable writer keep every unacknowledged
/// sample, up to RustDDS's 8192 a writer: a camera's 8192 frames of 131 kB are 1 GB. The
/// patched RustDDS (vendor/rustdds/PATCHED.md) bounds a reliable writer's unacknowledged
/// payload at 16 MiB; beyond it the twin's writes fail and are counted as drops. While the
/// twin runs `dds-stalled-reader.toml` (2000 frames, 262 MB of camera topics) its resident
/// memory stays within 100 MB of what it was when the reader stopped, drops are counted, and
/// the run and its recording are whole. Realtime pace: about 14 s of wall time.
#[test]
fn a_stalled_reliable_reader_costs_the_twin_bounded_memory() {
    if !netns::enter("a_stalled_reliable_reader_costs_the_twin_bounded_memory", prepare) {
        return;
    }
    let python = venv_python(PY_IMPORTS);
    let proto = protocol("dds-stalled-reader.toml");
    let out = testkit::temp_dir!("stalled");
    // Realtime pace: the reader is stopped within a few frames of its first, whatever the
    // machine's load, so nearly all 2000 frames meet a reader that never acknowledges.
    let mut sim = sim_node(&proto, &out, &["--ros2", "--pace", "realtime", "--bus-wait-s", "4"])
        .env("ROS_DOMAIN_ID", "9")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut reader = Command::new(&python)
        .arg(testkit::oracle("dds_interop.py"))
        .args(["--domain", "9", "--timeout-s", "60", "--stall"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(reader.stdout.take().unwrap()), &mut line)
        .unwrap();
    let ready: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(ready["ready"], true, "the reader got no frame of each camera: {line}");
    let reader_pid = reader.id().to_string();
    assert!(Command::new("kill").args(["-STOP", &reader_pid]).status().unwrap().success());
    let pid = sim.id();
    let before = rss_bytes(pid).expect("the twin's VmRSS");
    let peak_rss = PeakRss::start(pid);
    let sim_status = wait_timeout(&mut sim, Duration::from_secs(240), "sim_node run --ros2");
    let peak = peak_rss.stop();
    let _ = Command::new("kill").args(["-KILL", &reader_pid]).status();
    let _ = reader.wait();
    assert!(sim_status.success(), "sim_node: {sim_status:?}");
    let rep = report(&out, "dds-stalled-reader");
    let dds = &rep["transports"]["dds"];
    eprintln!(
        "twin RSS when the reader stopped {} MB, peak after {} MB; dds {dds}",
        before >> 20,
        peak >> 20
    );
    assert!(peak < before + (100 << 20), "the twin grew from {} MB to {} MB", before >> 20, peak >> 20);
    let (offered, sent, dropped) =
        (dds["offered"].as_u64().unwrap(), dds["sent"].as_u64().unwrap(), dds["dropped"].as_u64().unwrap());
    assert_eq!(offered, sent + dropped, "{dds}");
    // 2000 frames, less the 2 x 128 the writers' 16 MiB windows hold and those before the stop:
    // 874 to 1245 measured (loaded and quiet machine); without the bound, 0.
    assert!(dropped >= 500, "a reader stalled for 2000 frames, but only {dropped} drops were counted: {dds}");
    let counts = message_counts(out.join("dds-stalled-reader.mcap"));
    assert_eq!(counts["/spacegrains/camera/a/image_raw"], 1000, "{counts:?}");
}
