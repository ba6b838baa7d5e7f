//! Mission time (issue 18): `sim_node run --epoch UTC` stamps every message with the epoch
//! plus simulated time (header stamps, `/clock`, sample and impact times, acknowledgements'
//! effective times, the MCAP log and publish times) and writes the epoch into the recording's
//! metadata; the payloads are otherwise the bytes of the same run without an epoch, and a
//! replay into a copy (`bridge::replay`, what `bridge replay --to-mcap` does) keeps the mission
//! times and the metadata. A protocol's own `epoch` is used when `--epoch` is not given, and a
//! bad one is refused by `check` and `run` alike, naming the field.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use bridge::replay::{self, McapCopySink, ReplayOptions};
use msgs::builtin_interfaces::Time;
use msgs::spacegrains_msgs::{CommandAck, ImpactArray, SampleBatch};
use sim_node::mission::MissionEpoch;
use sim_node::protocol::Protocol;
use sim_node::run::{RunOptions, RunPlan};
use testkit::recording::{messages, metadata, read, Message};

const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");
const EPOCH: &str = "2027-03-14T09:30:00Z";
const EPOCH_NS: u64 = 1_805_016_600_000_000_000;

fn test_protocol(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/protocols").join(name)
}

/// Runs the e2e gas protocol for 30 ms into `out`, with `extra` arguments; the recording.
fn run(out: &Path, extra: &[&str]) -> Vec<u8> {
    let o = Command::new(SIM_NODE)
        .arg("run")
        .arg(test_protocol("e2e-gas.toml"))
        .arg("--out")
        .arg(out)
        .args(["--until", "0.03", "--threads", "1"])
        .args(extra)
        .output()
        .unwrap();
    // The check's window lies beyond 30 ms: exit 1 (a failed check), never 2 or 3.
    assert!(matches!(o.status.code(), Some(0 | 1)), "{:?}\n{}", o.status, String::from_utf8_lossy(&o.stderr));
    read(out.join("e2e-gas.mcap"))
}

fn shifted(t: Time) -> Time {
    let ns = i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec) - EPOCH_NS as i64;
    Time::from_nanos(ns)
}

/// The payload of the epoch run's message `new` with every mission time put back to simulated
/// time, for a byte comparison with the run without an epoch.
fn without_epoch(new: &Message) -> Vec<u8> {
    let mut data = new.data.clone();
    match new.topic.as_str() {
        t if t.ends_with("/samples") => {
            let mut b: SampleBatch = msgs::decode_cdr(&data).unwrap();
            b.header.stamp = shifted(b.header.stamp);
            b.first_sample_time = shifted(b.first_sample_time);
            return msgs::encode_cdr(&b).unwrap();
        }
        t if t.ends_with("/impacts") => {
            let mut a: ImpactArray = msgs::decode_cdr(&data).unwrap();
            a.header.stamp = shifted(a.header.stamp);
            for i in &mut a.impacts {
                i.time = shifted(i.time);
            }
            return msgs::encode_cdr(&a).unwrap();
        }
        t if t.ends_with("/drive/ack") => {
            let mut a: CommandAck = msgs::decode_cdr(&data).unwrap();
            a.effective_time = shifted(a.effective_time);
            return msgs::encode_cdr(&a).unwrap();
        }
        _ => {}
    }
    // Every other message starts with its stamp (a Header's, or /clock's): int32 seconds and
    // uint32 nanoseconds after the 4-byte encapsulation header.
    let sec = i32::from_le_bytes(data[4..8].try_into().unwrap());
    let nanosec = u32::from_le_bytes(data[8..12].try_into().unwrap());
    let t = shifted(Time { sec, nanosec });
    data[4..8].copy_from_slice(&t.sec.to_le_bytes());
    data[8..12].copy_from_slice(&t.nanosec.to_le_bytes());
    data
}

fn spacegrains_metadata(bytes: &[u8]) -> std::collections::BTreeMap<String, String> {
    metadata(bytes).into_iter().find(|m| m.name == "spacegrains").unwrap().metadata
}

#[test]
fn an_epoch_shifts_every_time_and_nothing_else_and_replay_keeps_it() {
    let dir = testkit::temp_dir!("mission-time");
    let plain = run(&dir.path().join("plain"), &[]);
    let epoch = run(&dir.path().join("epoch"), &["--epoch", EPOCH]);
    let (old, new) = (messages(&plain), messages(&epoch));
    assert_eq!(old.len(), new.len());
    let mut topics = std::collections::BTreeSet::new();
    for (o, n) in old.iter().zip(&new) {
        assert_eq!((&o.topic, o.sequence), (&n.topic, n.sequence));
        assert_eq!(n.log_time, o.log_time + EPOCH_NS, "{} log time", n.topic);
        assert_eq!(n.publish_time, o.publish_time + EPOCH_NS, "{} publish time", n.topic);
        assert_ne!(n.data, o.data, "{}: its stamp did not move", n.topic);
        assert_eq!(without_epoch(n), o.data, "{} at {} ns differs beyond its stamps", n.topic, o.log_time);
        topics.insert(n.topic.clone());
    }
    for t in ["/clock", "/spacegrains/drive/ack", "/spacegrains/wall/bottom/impacts", "/spacegrains/science"]
    {
        assert!(topics.contains(t), "the test run has no {t}: {topics:?}");
    }
    let meta = spacegrains_metadata(&epoch);
    assert_eq!(meta.get("mission_epoch").map(String::as_str), Some(EPOCH));
    assert_eq!(meta.get("mission_epoch_unix_ns"), Some(&EPOCH_NS.to_string()));
    assert!(!spacegrains_metadata(&plain).contains_key("mission_epoch"), "no epoch: metadata as before");

    // A replay into a copy keeps the mission times and the metadata.
    let copy = dir.path().join("copy.mcap");
    let mut sink = McapCopySink::new(&copy);
    let options = ReplayOptions { rate: None, ..ReplayOptions::default() };
    replay::replay_file(&dir.path().join("epoch/e2e-gas.mcap"), &options, &mut [&mut sink]).unwrap();
    let copied = read(&copy);
    assert_eq!(messages(&copied), new);
    assert_eq!(spacegrains_metadata(&copied), meta);
}

const PROTOCOL: &str = r#"
name = "epoch-test"
epoch = "2027-03-14T09:30:00Z"
[cell]
preset = "space_grains_main"
grains = 50
[[timeline]]
action = "wait"
duration_s = 0.01
"#;

#[test]
fn the_protocol_sets_the_epoch_and_the_command_line_overrides_it() {
    let p = Protocol::from_toml_str(PROTOCOL, "epoch-test.toml").unwrap();
    assert_eq!(p.epoch(), Some(MissionEpoch::parse(EPOCH).unwrap()));
    let plan = RunPlan::new(p.clone(), &RunOptions::default()).unwrap();
    assert_eq!(plan.mission_epoch.unix_ns(), EPOCH_NS as i64);
    assert!(plan.stamp_refusal().is_none());
    let late = MissionEpoch::parse("2038-01-19T03:14:07.995Z").unwrap();
    let plan_late =
        RunPlan::new(p.clone(), &RunOptions { epoch: Some(late), ..RunOptions::default() }).unwrap();
    assert!(plan_late.stamp_refusal().is_some_and(|e| e.to_string().starts_with("--epoch: ")));
    let other = MissionEpoch::parse("2030-01-01T00:00:00Z").unwrap();
    let plan = RunPlan::new(p, &RunOptions { epoch: Some(other), ..RunOptions::default() }).unwrap();
    assert_eq!(plan.mission_epoch, other);
    let none =
        Protocol::from_toml_str(&PROTOCOL.replace("epoch = \"2027-03-14T09:30:00Z\"\n", ""), "x").unwrap();
    assert!(RunPlan::new(none, &RunOptions::default()).unwrap().mission_epoch.is_unix());
}

#[test]
fn a_bad_epoch_is_refused_by_check_and_run_naming_the_field() {
    let dir = testkit::temp_dir!("mission-epoch-bad");
    for (epoch, why) in [
        ("\"2027-02-30T00:00:00Z\"", "no such day"),
        ("\"2027-03-14T09:30:00\"", "must end in Z"),
        ("42", "expected a UTC time"),
        ("\"2038-01-19T03:14:07.995Z\"", "last time a ROS 2 stamp can carry"),
    ] {
        let path = dir.path().join("bad-epoch.toml");
        std::fs::write(&path, PROTOCOL.replace("\"2027-03-14T09:30:00Z\"", epoch)).unwrap();
        for cmd in [vec!["check"], vec!["run", "--out", dir.path().to_str().unwrap()]] {
            let o = Command::new(SIM_NODE).args(&cmd).arg(&path).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{cmd:?} {epoch}: {err}");
            assert!(
                err.contains("bad-epoch.toml:3:1: epoch:") && err.contains(why),
                "{cmd:?} {epoch}: {err}"
            );
        }
    }
    let o = Command::new(SIM_NODE)
        .args(["run", "--epoch", "2027-03-14T09:30:00+02:00"])
        .arg(test_protocol("e2e-gas.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--epoch"), "{}", String::from_utf8_lossy(&o.stderr));
}
