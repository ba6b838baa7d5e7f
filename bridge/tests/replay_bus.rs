//! `bridge replay REC --ros2` and `bridge replay REC --zenoh CONFIG` at ×1, received by clients
//! nobody here wrote: Eclipse Cyclone DDS (PyPI `cyclonedds`) and eclipse-zenoh (PyPI), driven
//! by `scripts/oracles/replay_receiver.py`, which takes topics, types, definitions, QoS and type hashes
//! from the recording itself and subscribes to every topic as a ROS 2 node would.
//!
//! Checked for each transport: every topic of the recording arrives with the recording's
//! message count, in order, each message byte for byte the recorded one, with the recorded
//! time stamps (Header.stamp / Clock.clock / CommandAck.effective_time, decoded by the client;
//! for Zenoh also the attachment's source time = the recorded publish time, and consecutive
//! sequence numbers); the replay dropped nothing. Timing at ×1: per message,
//! (receive − first receive) − (log time − first log time) is printed as a distribution
//! (and, for DDS, the same from the DDS source time stamps, i.e. when the replay wrote each
//! sample), with the replay's own lateness against its schedule. Asserted: no message before
//! it is due; the median within 5 ms only when the load is below the core count (the figures
//! are a CI machine's, shared with other jobs).
//!
//! Network safety: each test re-executes itself inside `scripts/ci/netns.sh` (a loopback-only
//! network namespace); Zenoh endpoints are on 127.0.0.1 only, multicast scouting off.
//! `SPACEGRAINS_REPLAY_BUS_RECORDING=FILE` replays another recording (e.g. a longer one for
//! the timing figures).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Instant;

use common::machine_load;
use testkit::recording::messages_by_topic;
use testkit::{netns, repo_root, venv_python};

const BRIDGE: &str = env!("CARGO_BIN_EXE_bridge");
/// What the receiver needs from the venv.
const IMPORTS: &str = "cyclonedds.domain, zenoh, rosbags.typesys, mcap.reader";
/// ROS domain of the replay and the receiver (DDS domain, first chunk of the Zenoh keys).
const DOMAIN: &str = "11";
/// Where the receiver listens for the replay's Zenoh peer (config/zenoh-replay-loopback.json5
/// connects there, as it would to rmw_zenohd).
const ZENOH_ROUTER_ENDPOINT: &str = "tcp/127.0.0.1:7447";
/// The two tests run one after the other: each measures timing on a machine of two cores.
static SERIAL: Mutex<()> = Mutex::new(());

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Bus {
    Dds,
    Zenoh,
}

#[test]
fn replay_onto_dds_reaches_cyclonedds_intact_and_on_time() {
    in_netns("replay_onto_dds_reaches_cyclonedds_intact_and_on_time", Bus::Dds);
}

#[test]
fn replay_onto_zenoh_reaches_python_zenoh_intact_and_on_time() {
    in_netns("replay_onto_zenoh_reaches_python_zenoh_intact_and_on_time", Bus::Zenoh);
}

/// Runs the test `name` for `bus` inside a private network namespace, one test at a time.
fn in_netns(name: &str, bus: Bus) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    netns::run(
        name,
        || {
            venv_python(IMPORTS);
        },
        || replay_and_check(bus),
    );
}

fn recording() -> PathBuf {
    match std::env::var_os("SPACEGRAINS_REPLAY_BUS_RECORDING") {
        Some(p) => PathBuf::from(p),
        None => repo_root().join("recordings/reference/quick-start.mcap"),
    }
}

/// Median, p90, p99, min and max of `v` (ms), as one line.
fn distribution(v: &mut [f64]) -> (f64, String) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let within = v.iter().filter(|e| e.abs() <= 5.0).count();
    let line = format!(
        "median {:+.3} ms, p90 {:+.3} ms, p99 {:+.3} ms, max {:+.3} ms, min {:+.3} ms; {} of {} within ±5 ms",
        at(0.5),
        at(0.9),
        at(0.99),
        v[v.len() - 1],
        v[0],
        within,
        v.len()
    );
    (at(0.5), line)
}

/// `value` after `label` on a line of the replay's output, e.g. `offered 12,`.
fn number_after(line: &str, label: &str) -> u64 {
    let rest = line.split(label).nth(1).unwrap_or_else(|| panic!("no {label:?} in {line:?}"));
    rest.trim_start().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

fn replay_and_check(bus: Bus) {
    let python = venv_python(IMPORTS);
    let rec = recording();
    // The recording's messages per topic, in file order, as the Rust `mcap` crate reads them.
    let expected = messages_by_topic(&testkit::recording::read(&rec));
    let total: usize = expected.values().map(Vec::len).sum();
    let dir = testkit::temp_dir!(&format!("{bus:?}"));
    let report_path = dir.join("received.json");

    // The receiver first: subscribed (and, for Zenoh, listening) before the replay joins.
    let mut receiver = Command::new(&python);
    receiver.arg(testkit::oracle("replay_receiver.py")).arg(&rec).arg("--out").arg(&report_path);
    receiver.args(["--domain", DOMAIN, "--timeout-s", "45", "--idle-s", "5"]);
    match bus {
        Bus::Dds => receiver.arg("--dds"),
        Bus::Zenoh => receiver.args(["--zenoh-listen", ZENOH_ROUTER_ENDPOINT]),
    };
    let mut receiver = receiver.stdout(Stdio::piped()).spawn().unwrap();
    let mut lines = BufReader::new(receiver.stdout.take().unwrap()).lines();
    let ready = lines.next().map(|l| l.unwrap());
    assert_eq!(ready.as_deref(), Some("READY"), "the receiver did not get ready");

    // The replay: joins the bus, waits for the receiver (below), then plays the recording at ×1.
    let mut replay = Command::new(BRIDGE);
    replay.arg("replay").arg(&rec).args(["--rate", "1"]).env("ROS_DOMAIN_ID", DOMAIN);
    match bus {
        // Until the replay's DDS participant has discovered the receiver's reader on every
        // topic (a loaded machine can take seconds), then --settle-s (0.5 s) for the
        // receiver's readers to match the replay's writers.
        Bus::Dds => replay.args(["--ros2", "--wait-subscribers", "1", "--bus-wait-s", "30"]),
        // Zenoh cannot tell: the receiver listens before the replay connects and declares its
        // subscribers at once; 2 s for that.
        Bus::Zenoh => replay
            .arg("--zenoh")
            .arg(repo_root().join("config/zenoh-replay-loopback.json5"))
            .args(["--bus-wait-s", "2"]),
    };
    let t0 = Instant::now();
    let out = replay.output().unwrap();
    let replay_wall_s = t0.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("bridge replay ({replay_wall_s:.1} s):\n{stdout}{stderr}");
    assert!(out.status.success(), "bridge replay: {:?}", out.status);
    // The receiver ends by itself: all messages in, 5 s without any, or its 45 s timeout.
    let status = receiver.wait().unwrap();
    assert!(status.success(), "replay_receiver.py: {status:?}");

    // What the replay says it did: every message offered to the transport and sent, none
    // dropped.
    let name = match bus {
        Bus::Dds => "dds:",
        Bus::Zenoh => "zenoh:",
    };
    let stats = stdout.lines().find(|l| l.contains(name) && l.contains("offered")).expect("transport line");
    assert_eq!(number_after(stats, "offered") as usize, total, "{stats}");
    assert_eq!(number_after(stats, "sent") as usize, total, "{stats}");
    assert_eq!(number_after(stats, "dropped"), 0, "{stats}");
    assert!(!stdout.contains("not published"), "{stdout}");
    if bus == Bus::Dds {
        assert!(
            stderr.contains("subscribers: 1 on each replayed topic"),
            "the replay did not see the reader"
        );
    }
    let schedule_origin_ns = stdout
        .lines()
        .find(|l| l.starts_with("schedule"))
        .map(|l| number_after(l, "unix time") as i64)
        .expect("the schedule line");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report_path).unwrap()).unwrap();
    let topics = report["topics"].as_object().unwrap();
    assert_eq!(
        topics.keys().cloned().collect::<Vec<_>>(),
        expected.keys().cloned().collect::<Vec<_>>(),
        "the receiver subscribed to the recording's topics"
    );
    if bus == Bus::Zenoh {
        assert_eq!(report["unexpected_keys"], serde_json::json!({}), "messages on keys of no recorded topic");
    }

    let first_log_ns = expected.values().flatten().map(|m| m.log_time).min().unwrap();
    let mut first_recv_ns = i64::MAX;
    let mut first_source_ns = i64::MAX;
    let mut counts = Vec::new();
    for (topic, recorded) in &expected {
        let t = &topics[topic];
        let received = t["received"].as_array().unwrap();
        let recorded_py = t["recorded"].as_array().unwrap();
        counts.push(format!("{topic} {}/{}", received.len(), recorded.len()));
        assert_eq!(received.len(), recorded.len(), "{topic}: messages received / recorded");
        // The receiver read the same file: same log times.
        let py_log: Vec<u64> = recorded_py.iter().map(|r| r[0].as_u64().unwrap()).collect();
        assert_eq!(py_log, recorded.iter().map(|m| m.log_time).collect::<Vec<_>>(), "{topic}");
        for (i, (got, want)) in received.iter().zip(recorded_py).enumerate() {
            assert_eq!(got[4], true, "{topic} #{i}: not the recorded bytes");
            assert_eq!(got[1], want[2], "{topic} #{i}: stamp received {} / recorded {}", got[1], want[2]);
            assert!(!got[1].is_null(), "{topic} #{i}: no stamp decoded");
            if bus == Bus::Zenoh {
                assert_eq!(
                    got[2].as_u64(),
                    Some(recorded[i].publish_time),
                    "{topic} #{i}: attachment source time"
                );
                assert_eq!(got[3].as_u64(), Some(i as u64 + 1), "{topic} #{i}: attachment sequence number");
            }
            first_recv_ns = first_recv_ns.min(got[0].as_i64().unwrap());
            if let Some(s) = got[2].as_i64() {
                first_source_ns = first_source_ns.min(s);
            }
        }
    }
    eprintln!("{bus:?}: {total} messages, per topic received/recorded: {}", counts.join(", "));

    // Timing at ×1 against the recorded offsets.
    let offset_ms = |at_ns: i64, first_ns: i64, log_ns: u64| {
        ((at_ns - first_ns) as f64 - (log_ns - first_log_ns) as f64) * 1e-6
    };
    let mut recv_err = Vec::new();
    let mut due_err = Vec::new();
    let mut source_err = Vec::new();
    let mut latency = Vec::new();
    for (topic, recorded) in &expected {
        for (got, m) in topics[topic]["received"].as_array().unwrap().iter().zip(recorded) {
            let recv = got[0].as_i64().unwrap();
            recv_err.push(offset_ms(recv, first_recv_ns, m.log_time));
            due_err.push(offset_ms(recv, schedule_origin_ns, m.log_time));
            if bus == Bus::Dds {
                // The DDS source time stamp: the replay's wall clock when it wrote the sample.
                let source = got[2].as_i64().unwrap();
                source_err.push(offset_ms(source, first_source_ns, m.log_time));
                latency.push((recv - source) as f64 * 1e-6);
            }
        }
    }
    let span_s =
        (expected.values().flatten().map(|m| m.log_time).max().unwrap() - first_log_ns) as f64 * 1e-9;
    eprintln!("{bus:?} ×1, {total} messages over {span_s:.3} s of log time:");
    let (recv_median_ms, line) = distribution(&mut recv_err);
    eprintln!("  receive − first receive − recorded offset: {line}");
    let (due_median_ms, line) = distribution(&mut due_err);
    let due_min_ms = due_err[0];
    eprintln!("  receive − replay's schedule (start + offset): {line}");
    if bus == Bus::Dds {
        let (_, line) = distribution(&mut source_err);
        eprintln!("  DDS source time − first − recorded offset: {line}");
        let (_, line) = distribution(&mut latency);
        eprintln!("  receive − DDS source time (latency):      {line}");
    }
    if let Some(l) = stdout.lines().find(|l| l.starts_with("timing")) {
        eprintln!("  replay's own lateness against its schedule: {}", l.trim_start_matches("timing").trim());
    }
    // Causality, which no load can break: nothing arrives before the replay's schedule says it
    // is due (the replay never sends early; 1 ms for the origin's conversion to the wall clock).
    assert!(due_min_ms > -1.0, "a message arrived {:.3} ms before it was due", -due_min_ms);
    // The 5 ms acceptance figure is the scheduler's on a shared machine: asserted (on the
    // median) only where a core is free, printed always.
    let (load, cores) = machine_load();
    if load < cores {
        assert!(recv_median_ms.abs() < 5.0, "median error from the first receive {recv_median_ms:.3} ms");
        assert!(due_median_ms.abs() < 5.0, "median error from the schedule {due_median_ms:.3} ms");
    } else {
        eprintln!("  (load {load:.1} on {cores} cores: the timing is printed, not checked)");
    }
}
