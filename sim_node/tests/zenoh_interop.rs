//! The twin on Zenoh (rmw_zenoh convention), end to end: `sim_node run --zenoh` checked against
//! an implementation nobody here wrote (PyPI `eclipse-zenoh` with `rosbags`' CDR, driven by
//! `scripts/oracles/zenoh_twin.py`) and against its own recording (`bridge record`'s Zenoh listener).
//!
//! Network safety: every test re-executes itself through `scripts/ci/netns.sh`, i.e. inside a
//! private network namespace with only the loopback interface, and checks that it is there
//! before anything opens a session (docs/network-safety.md). Multicast scouting is off and
//! every endpoint is on 127.0.0.1. With two peers on loopback and no scouting one listens and
//! the other connects: here the twin listens (tcp/127.0.0.1:7448) for the Python client, and
//! connects to the recorder, which listens first.
//!
//! Needs: root (for `unshare -n`), Python 3 (the test creates `./.venv` with
//! `scripts/setup-python.sh` if eclipse-zenoh or rosbags is missing).
#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

mod bus_support;
use bus_support::*;
use testkit::recording::message_counts;
use testkit::{netns, repo_root, venv_python};

/// What the independent client needs from the venv.
const PY_IMPORTS: &str = "zenoh, zenoh.ext, rosbags.typesys";

/// Outside the namespace, before the test re-runs inside: the venv with the client's imports
/// (setting it up may download the pinned packages).
fn prepare() {
    venv_python(PY_IMPORTS);
}

/// A loopback-only Zenoh peer configuration in `dir`, with the data queue of
/// config/zenoh-peer-loopback.json5 (16 batches, 20 ms before a drop).
fn peer_config(dir: &Path, name: &str, listen: u16, connect: &[u16]) -> PathBuf {
    let connect: Vec<String> = connect.iter().map(|p| format!("\"tcp/127.0.0.1:{p}\"")).collect();
    let path = dir.join(format!("{name}.json5"));
    std::fs::write(
        &path,
        format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"tcp/127.0.0.1:{listen}\"] }}, \
             connect: {{ endpoints: [{}] }}, scouting: {{ multicast: {{ enabled: false }} }}, \
             transport: {{ link: {{ tx: {{ queue: {{ size: {{ data: 16 }}, \
             congestion_control: {{ drop: {{ wait_before_drop: 20000 }} }} }} }} }} }} }}\n",
            connect.join(", ")
        ),
    )
    .unwrap();
    path
}

const FLOOD_S: f64 = 1.0;
const FLOOD_RATE_HZ: u64 = 5000;
const LATENCY_COMMANDS: u64 = 20;

/// A Python Zenoh client finds the twin from its liveliness tokens, receives its accelerometer,
/// force, camera and clock topics and decodes them with rosbags; a drive command is
/// acknowledged and drive/state (a late-joining advanced subscriber) follows; bad commands
/// (NaN, out of range, unknown piston, infinite frequency, malformed CDR) are rejected with a
/// reason; the SetDrive queryable answers a valid and an invalid request; a 1 s flood at
/// 5 000 commands/s is answered command by command. The twin keeps running and loses no
/// telemetry in its own recording: every telemetry topic has exactly the messages of the same
/// protocol run without a bus.
#[test]
fn python_zenoh_client_reads_the_twin_and_commands_the_drive() {
    if !netns::enter("python_zenoh_client_reads_the_twin_and_commands_the_drive", prepare) {
        return;
    }
    let python = venv_python(PY_IMPORTS);
    let proto = protocol("zenoh-interop.toml");
    let out_bus = testkit::temp_dir!("bus");
    let config = repo_root().join("config/zenoh-peer-loopback.json5");
    let mut sim = sim_node(&proto, &out_bus, &["--zenoh", config.to_str().unwrap(), "--pace", "max"])
        .args(["--bus-wait-s", "5"]) // time for the Python client to start and connect
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let py = Command::new(&python)
        .arg(testkit::oracle("zenoh_twin.py"))
        .args(["--endpoint", "tcp/127.0.0.1:7448", "--timeout-s", "90"])
        .args(["--flood-s", &FLOOD_S.to_string(), "--flood-rate", &FLOOD_RATE_HZ.to_string()])
        .args(["--latency-commands", &LATENCY_COMMANDS.to_string()])
        .output()
        .unwrap();
    let sim_status = wait_timeout(&mut sim, Duration::from_secs(240), "sim_node run --zenoh");
    let py_out = String::from_utf8_lossy(&py.stdout);
    let py_err = String::from_utf8_lossy(&py.stderr);
    eprintln!("{py_err}");
    assert!(py.status.success(), "zenoh_twin.py failed ({:?}):\n{py_out}\n{py_err}", py.status);
    let summary: serde_json::Value = serde_json::from_str(py_out.lines().last().unwrap()).unwrap();
    assert_eq!(summary["ok"], true);
    let flood_n = (FLOOD_S * FLOOD_RATE_HZ as f64) as u64;
    assert_eq!(summary["flood"]["answered"], flood_n, "{summary}");
    assert!(sim_status.success(), "sim_node: {sim_status:?}");

    let rep = report(&out_bus, "zenoh-interop");
    let z = &rep["transports"]["zenoh"];
    let offered = z["offered"].as_u64().unwrap();
    assert_eq!(offered, z["sent"].as_u64().unwrap() + z["dropped"].as_u64().unwrap(), "{z}");
    assert_eq!(z["discarded"], 0, "{z}");
    // Flood + latency + 1 valid + 4 bad + 1 malformed on the command key, 2 service queries.
    let on_topic = flood_n + LATENCY_COMMANDS + 6;
    assert_eq!(z["received"].as_u64().unwrap(), on_topic + 2, "{z}");
    assert_eq!(rep["pacing"]["commands_received"], on_topic + 2);
    assert_eq!(rep["pacing"]["commands_rejected"], flood_n / 10 + 4 + 1 + 1);

    let bus_counts = message_counts(out_bus.join("zenoh-interop.mcap"));
    // Every command recorded on drive/command except the malformed one (no valid payload to
    // record), service requests included.
    assert_eq!(bus_counts["/spacegrains/drive/command"], on_topic - 1 + 2);

    // The same protocol without a bus: the same telemetry, message for message.
    let out_ref = testkit::temp_dir!("ref");
    let st = sim_node(&proto, &out_ref, &[]).stdout(Stdio::null()).status().unwrap();
    assert!(st.success());
    let ref_counts = message_counts(out_ref.join("zenoh-interop.mcap"));
    assert_eq!(bus_counts["/spacegrains/drive/ack"], on_topic + 2 + ref_counts["/spacegrains/drive/ack"]);
    assert_eq!(telemetry(&bus_counts), telemetry(&ref_counts));
}

/// Issue 4's flood at full size over Zenoh: 10 000 commands/s for 10 s (every tenth bad, five
/// kinds in turn) from eclipse-zenoh while the twin runs `bus-flood.toml` (event engine, 20 s)
/// in realtime pace. Every command is answered with the right verdict (bad ones with a reason
/// naming the field), none is discarded, the acks are in the twin's MCAP, the twin runs to the
/// end (lag and real-time factor printed, not asserted), and its telemetry is the run without
/// a bus, message for message. Ignored: it takes about 37 s and doubles this file's wall time
/// (25 → 60 s with the other two tests in parallel on two cores); the DDS twin of this test
/// runs in CI.
///
///     cargo test -p sim_node --test zenoh_interop -- --ignored --nocapture full_flood
#[test]
#[ignore = "full-size flood, ~40 s: run with --ignored (docs/ICD.md, Commands and pacing)"]
fn python_zenoh_full_flood_10_s_at_10000_per_s() {
    if !netns::enter("python_zenoh_full_flood_10_s_at_10000_per_s", prepare) {
        return;
    }
    const FLOOD_S: u64 = 10;
    const RATE_HZ: u64 = 10_000;
    let n = FLOOD_S * RATE_HZ;
    let python = venv_python(PY_IMPORTS);
    let proto = protocol("bus-flood.toml");
    let out_bus = testkit::temp_dir!("flood-bus");
    let config = repo_root().join("config/zenoh-peer-loopback.json5");
    let mut sim = sim_node(&proto, &out_bus, &["--zenoh", config.to_str().unwrap(), "--pace", "realtime"])
        .args(["--bus-wait-s", "5"]) // time for the Python client to start and connect
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let py = Command::new(&python)
        .arg(testkit::oracle("zenoh_twin.py"))
        .args(["--endpoint", "tcp/127.0.0.1:7448", "--timeout-s", "120"])
        .args(["--flood-s", &FLOOD_S.to_string(), "--flood-rate", &RATE_HZ.to_string()])
        .output()
        .unwrap();
    let sim_status = wait_timeout(&mut sim, Duration::from_secs(240), "sim_node run --zenoh");
    let peer_zero = ["wrong_verdict", "rejected_without_reason", "wrong_reason", "duplicated"];
    check_full_flood(&py, sim_status, &proto, &out_bus, "zenoh", n, FLOOD_S as f64, &peer_zero);
}

/// `bridge record`'s Zenoh listener, recording a twin on Zenoh, has the twin's topics and
/// message counts: with every stream on (e2e-all-streams: six force walls, small cameras) and
/// with quick-start's full-size cameras (256x512 at 100 frames/s, 30 MB per simulated second).
/// The recorder listens (tcp/127.0.0.1:7449) before the twin starts; the twin connects to it
/// and waits its second of discovery before the first step.
#[test]
fn bridge_record_over_zenoh_hears_what_the_twin_records() {
    if !netns::enter("bridge_record_over_zenoh_hears_what_the_twin_records", prepare) {
        return;
    }
    record_over_zenoh(&protocol("e2e-all-streams.toml"), "e2e-all-streams");
    record_over_zenoh(&repo_root().join("recordings/protocols/quick-start.toml"), "quick-start");
}

fn record_over_zenoh(proto: &Path, stem: &str) {
    let out = testkit::temp_dir!(&format!("record-{stem}"));
    let heard = out.join("heard.mcap");
    let recorder_cfg = peer_config(&out, "recorder", 7449, &[]);
    let twin_cfg = peer_config(&out, "twin", 7448, &[7449]);
    let catalogue = msgs::catalogue::Catalogue::default();
    let cfg = bridge::BusConfig::from_env("recorder_under_test", "/spacegrains").unwrap();
    let mut listeners: Vec<Box<dyn bridge::Listener>> =
        vec![Box::new(bridge::zenoh::ZenohListener::open(&cfg, &recorder_cfg, &catalogue).unwrap())];
    let stop = AtomicBool::new(false);
    let (rec, sim_status) = std::thread::scope(|s| {
        let recorder = std::thread::Builder::new()
            .name("recorder".into())
            .spawn_scoped(s, || bridge::record_cmd::record(&mut listeners, &catalogue, &heard, None, &stop))
            .unwrap();
        let mut sim = sim_node(proto, &out, &["--zenoh", twin_cfg.to_str().unwrap(), "--pace", "max"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let st = wait_timeout(&mut sim, Duration::from_secs(300), "sim_node run --zenoh");
        // Let the last samples arrive, then finish the file.
        std::thread::sleep(Duration::from_secs(1));
        stop.store(true, Ordering::SeqCst);
        (recorder.join().unwrap(), st)
    });
    // The recorder's session closes here, before the next twin runs.
    drop(listeners);
    assert!(sim_status.success(), "{stem}: {sim_status:?}");
    let rec = rec.unwrap();
    let twin = message_counts(out.join(format!("{stem}.mcap")));
    let got = message_counts(&heard);
    assert_eq!(rec.counts, got);
    let rep = report(&out, stem);
    let z = &rep["transports"]["zenoh"];
    eprintln!("{stem}: twin's zenoh counters: {z}; recorder discarded {:?}", rec.discarded);
    assert_eq!(got.keys().collect::<Vec<_>>(), twin.keys().collect::<Vec<_>>(), "{stem}: the same topics");
    // Counted losses: the twin's bounded publish buffer (`dropped`) and the recorder's bounded
    // incoming buffer (`discarded`). Zenoh's own *drop* congestion control (rmw_zenoh's choice
    // for KEEP_LAST topics) may also lose a message towards a slow subscriber, which nobody can
    // count: at most 1 % of the messages in all, none ever invented.
    let counted = z["dropped"].as_u64().unwrap() + rec.discarded["zenoh"];
    let mut missing = 0;
    for (topic, n) in &twin {
        let h = got[topic];
        assert!(h <= *n, "{stem}: {topic}: heard {h} > recorded {n}");
        missing += n - h;
    }
    let total: u64 = twin.values().sum();
    eprintln!(
        "{stem}: bridge record over zenoh: {} of {total} messages heard, {missing} missing ({counted} counted)",
        total - missing
    );
    assert!(missing >= counted, "{stem}: {missing} missing but {counted} counted as lost");
    assert!(missing * 100 <= total, "{stem}: {missing} of {total} messages missing:\n{got:?}\n{twin:?}");
}

/// Issue 20: 1200 payloads of 512 KiB (600 MB) on the command key from eclipse-zenoh once took
/// the twin from 111 to 650 MB. Now no command is that large: each is discarded and counted
/// before it is queued, the queue is bounded in bytes, the twin's resident memory stays within
/// 100 MB of what it was before the flood, and a valid command after it is still acknowledged.
#[test]
fn a_byte_flood_on_the_command_key_leaves_memory_flat() {
    if !netns::enter("a_byte_flood_on_the_command_key_leaves_memory_flat", prepare) {
        return;
    }
    let python = venv_python(PY_IMPORTS);
    let proto = protocol("bus-flood.toml");
    let out = testkit::temp_dir!("byte-flood");
    let config = repo_root().join("config/zenoh-peer-loopback.json5");
    let mut sim = sim_node(&proto, &out, &["--zenoh", config.to_str().unwrap(), "--pace", "realtime"])
        .args(["--bus-wait-s", "3"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = sim.id();
    std::thread::sleep(Duration::from_secs(4));
    let before = rss_bytes(pid).expect("the twin's VmRSS");
    let peak_rss = PeakRss::start(pid);
    let py = Command::new(&python)
        .arg(testkit::oracle("zenoh_twin.py"))
        .args(["--endpoint", "tcp/127.0.0.1:7448", "--timeout-s", "60", "--no-service"])
        .args(["--byte-flood", "1200", "--byte-flood-kib", "512"])
        .output()
        .unwrap();
    let peak = peak_rss.stop();
    let py_out = String::from_utf8_lossy(&py.stdout);
    let py_err = String::from_utf8_lossy(&py.stderr);
    let sim_status = wait_timeout(&mut sim, Duration::from_secs(120), "sim_node run --zenoh");
    eprintln!("twin RSS before the flood {} MB, peak during it {} MB\n{py_out}", before >> 20, peak >> 20);
    assert!(py.status.success(), "zenoh_twin.py --byte-flood failed:\n{py_out}\n{py_err}");
    assert!(sim_status.success(), "sim_node: {sim_status:?}");
    assert!(peak < before + (100 << 20), "the twin grew from {} MB to {} MB", before >> 20, peak >> 20);
    let rep = report(&out, "bus-flood");
    let z = &rep["transports"]["zenoh"];
    // Zenoh's own congestion control drops part of the flood before it reaches the twin; what
    // arrives is discarded and counted, all but the valid command.
    let (received, discarded) = (z["received"].as_u64().unwrap(), z["discarded"].as_u64().unwrap());
    assert!(discarded >= 1 && discarded == received - 1, "not every payload that arrived was discarded: {z}");
}

/// Issue 18 on the bus, seen by eclipse-zenoh and rosbags: the twin's /clock is in mission time
/// (epoch + simulated time) on Zenoh as in its recording, and a loss of signal acts on the bus
/// only: dropped, the stamps inside the window never arrive; queued, they arrive, in
/// order, the ones held on board only once the link is back (after those before the window by
/// most of the outage's 0.5 s of realtime pace), all but the few that the release's burst may
/// cost /clock's depth of 1. The recording has every message either way.
#[test]
fn a_loss_of_signal_drops_or_holds_mission_time_telemetry_on_the_bus_only() {
    if !netns::enter("a_loss_of_signal_drops_or_holds_mission_time_telemetry_on_the_bus_only", prepare) {
        return;
    }
    const EPOCH_NS: i64 = 1_805_016_600_000_000_000;
    let python = venv_python(PY_IMPORTS);
    let dir = testkit::temp_dir!("zenoh-los");
    let config = repo_root().join("config/zenoh-peer-loopback.json5");
    let text = std::fs::read_to_string(protocol("ops-zenoh-los.toml")).unwrap();
    for queue in [false, true] {
        let proto = dir.path().join("ops-zenoh-los.toml");
        std::fs::write(&proto, text.replace("queue = false", &format!("queue = {queue}"))).unwrap();
        let out = dir.path().join(format!("queue-{queue}"));
        let mut sim = sim_node(&proto, &out, &["--zenoh", config.to_str().unwrap(), "--pace", "realtime"])
            .args(["--bus-wait-s", "4"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let py = Command::new(&python)
            .arg(testkit::oracle("zenoh_clock_listener.py"))
            .args(["--endpoint", "tcp/127.0.0.1:7448", "--timeout-s", "60"])
            .output()
            .unwrap();
        let status = wait_timeout(&mut sim, Duration::from_secs(120), "sim_node run --zenoh");
        assert!(
            status.success() && py.status.success(),
            "{status:?}\n{}",
            String::from_utf8_lossy(&py.stderr)
        );
        let heard: serde_json::Value =
            serde_json::from_str(String::from_utf8_lossy(&py.stdout).lines().last().unwrap()).unwrap();
        let stamps: Vec<i64> =
            heard["stamps_ns"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
        let arrival: Vec<f64> =
            heard["arrival_s"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let recorded: Vec<i64> =
            testkit::recording::messages(&testkit::recording::read(out.join("ops-zenoh-los.mcap")))
                .into_iter()
                .filter(|m| m.topic == "/clock")
                .map(|m| i64::try_from(m.log_time).unwrap())
                .collect();
        assert_eq!(recorded.len(), 200, "the recording keeps every /clock message");
        assert!(recorded.iter().all(|t| *t > EPOCH_NS), "mission time in the recording");
        let inside = |t: &i64| (EPOCH_NS + 1_000_000_000..EPOCH_NS + 1_500_000_000).contains(t);
        if queue {
            // Sent in order when the link returns; the burst of everything held (every topic, 0.5 s)
            // may overrun /clock's depth of 1 in Zenoh's drop congestion control, which loses a
            // few samples the twin cannot count (docs/ICD.md, "Zenoh").
            assert!(stamps.windows(2).all(|w| w[0] < w[1]) && stamps.iter().all(|t| recorded.contains(t)));
            let held = recorded.iter().filter(|t| inside(t)).count();
            let got = stamps.iter().filter(|t| inside(t)).count();
            assert!(got * 10 >= held * 8, "{got} of the {held} held /clock messages arrived");
            let before = recorded.iter().filter(|t| !inside(t) && **t < EPOCH_NS + 1_000_000_000).count();
            assert_eq!(stamps.iter().filter(|t| **t < EPOCH_NS + 1_000_000_000).count(), before);
            let first_held = stamps.iter().position(inside).unwrap();
            assert!(arrival[first_held] - arrival[first_held - 1] > 0.3, "{:?}", &arrival[first_held - 1..]);
        } else {
            let expected: Vec<i64> = recorded.iter().copied().filter(|t| !inside(t)).collect();
            assert_eq!(stamps, expected, "the bus lost what the link lost, and only that");
        }
    }
}
