//! Replay: timing onto an in-memory transport, replay into a new MCAP file (byte for byte),
//! and bad input (empty, not MCAP, truncated, corrupt, unknown schemas).
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use bridge::bus::{BusError, Incoming, ReplyToken, Transport, TransportStats};
use bridge::replay::{self, BusSink, McapCopySink, ReplayError, ReplayOptions, ReplaySink, TopicFilter};
use bridge::{McapRecorder, RecorderOptions};
use common::{machine_load, temp_path, QOS_YAML, STRING_HASH, STRING_SCHEMA, STRING_TYPE};
use msgs::catalogue::{Catalogue, Piston, TopicKey, TopicSpec};
use testkit::recording::{messages, metadata};

/// A type no catalogue knows, with a made-up hash: it must pass through untouched.
const FOREIGN_TYPE: &str = "acme_msgs/msg/Thing";
const FOREIGN_TOPIC: &str = "/acme/thing";

/// What the in-memory transport saw: wall time of `publish`, topic, stamp, payload.
type Log = Arc<Mutex<Vec<(Instant, String, i64, Vec<u8>)>>>;

struct MemoryTransport {
    log: Log,
}

impl Transport for MemoryTransport {
    fn name(&self) -> &'static str {
        "memory"
    }
    fn publish(&mut self, topic: &TopicSpec, stamp_ns: i64, cdr: &[u8]) -> Result<(), BusError> {
        let now = Instant::now();
        self.log.lock().unwrap().push((now, topic.name.clone(), stamp_ns, cdr.to_vec()));
        Ok(())
    }
    fn poll(&mut self, _into: &mut Vec<Incoming>) -> Result<(), BusError> {
        Ok(())
    }
    fn respond(&mut self, token: ReplyToken, _response_cdr: &[u8]) -> Result<(), BusError> {
        Err(BusError::UnknownToken { transport: "memory", token: token.0 })
    }
    fn stats(&self) -> TransportStats {
        TransportStats::default()
    }
    fn shutdown(&mut self, _timeout: Duration) -> Result<TransportStats, BusError> {
        Ok(TransportStats::default())
    }
}

fn add(rec: &mut McapRecorder, spec: &TopicSpec) -> bridge::ChannelId {
    rec.add_channel(
        &spec.name,
        spec.ros_type,
        &spec.ros2msg_schema().unwrap(),
        &spec.offered_qos_profiles_yaml(),
        &spec.type_hash().unwrap(),
    )
    .unwrap()
}

/// A recording of `span_ms` ms: `/clock` and the bottom accelerometer every ms, a foreign
/// type every 10 ms, a `std_msgs/String` on `/chatter` every 100 ms, one metadata record.
/// Small chunks, so that truncation cuts between chunks as well as inside them.
fn make_recording(name: &str, span_ms: u64, with_clock: bool) -> std::path::PathBuf {
    let path = temp_path(name);
    let options =
        RecorderOptions { chunk_size_bytes: 16 * 1024, sync_on_finish: false, ..Default::default() };
    let mut rec = McapRecorder::create(&path, options).unwrap();
    let cat = Catalogue::default();
    let clock = with_clock.then(|| add(&mut rec, cat.get(TopicKey::Clock).unwrap()));
    let accel = add(&mut rec, cat.get(TopicKey::PistonAccel(Piston::Bottom)).unwrap());
    let foreign = rec
        .add_channel(
            FOREIGN_TOPIC,
            FOREIGN_TYPE,
            "float64 x\nuint8[] blob\n",
            QOS_YAML,
            &format!("RIHS01_{}", "ab".repeat(32)),
        )
        .unwrap();
    let chatter = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    rec.write_metadata(
        "spacegrains",
        BTreeMap::from([("protocol".to_string(), "test".to_string()), ("seed".into(), "7".into())]),
    )
    .unwrap();
    let t0_ns = 5_000_000_000u64; // recordings need not start at 0
    for ms in 0..span_ms {
        let t = t0_ns + ms * 1_000_000;
        if let Some(clock) = clock {
            let c =
                msgs::rosgraph_msgs::Clock { clock: msgs::builtin_interfaces::Time::from_nanos(t as i64) };
            rec.write(clock, t, t, &msgs::encode_cdr(&c).unwrap()).unwrap();
        }
        let mut imu = msgs::sensor_msgs::Imu::default();
        imu.linear_acceleration.z = ms as f64 * 0.01;
        rec.write(accel, t, t, &msgs::encode_cdr(&imu).unwrap()).unwrap();
        if ms % 10 == 0 {
            let mut blob = vec![0x00, 0x01, 0x00, 0x00];
            blob.extend((0..64u8).map(|i| i.wrapping_mul(ms as u8)));
            rec.write(foreign, t, t + 17, &blob).unwrap();
        }
        if ms % 100 == 0 {
            rec.write(chatter, t, t, &common::string_cdr(&format!("hello {ms}"))).unwrap();
        }
    }
    rec.finish().unwrap();
    path
}

#[test]
fn replay_at_rate_one_keeps_recorded_timing() {
    let path = make_recording("timing.mcap", 2000, true);
    let bytes = replay::load(&path).unwrap();
    let log: Log = Arc::default();
    let mut bus = BusSink::new(vec![Box::new(MemoryTransport { log: log.clone() })], Catalogue::default());
    let options = ReplayOptions { rate: Some(1.0), ..Default::default() };
    let report = replay::replay(&path, &bytes, &options, &mut [&mut bus]).unwrap();
    let start = report.schedule_start.unwrap();
    let (window_start_ns, _) = report.window_ns;
    let log = log.lock().unwrap();
    // /clock and the accelerometer: 2 × 2000; the foreign and /chatter topics are not on the bus.
    assert_eq!(log.len(), 4000);
    assert_eq!(bus.not_on_bus.get(FOREIGN_TOPIC), Some(&200));
    assert_eq!(bus.not_on_bus.get("/chatter"), Some(&20));
    // Offset of each publish from its recorded offset, measured on the transport's side.
    let mut errors_s: Vec<f64> = log
        .iter()
        .map(|(at, _, stamp_ns, _)| {
            let recorded_s = (*stamp_ns as u64 - window_start_ns) as f64 * 1e-9;
            at.duration_since(start).as_secs_f64() - recorded_s
        })
        .collect();
    let early = errors_s.iter().cloned().fold(f64::INFINITY, f64::min);
    let l = replay::Lateness::of(&mut errors_s);
    eprintln!(
        "replay x1, {} messages over 2 s: offset from recorded time median {:.3} ms, p99 {:.3} ms, max {:.3} ms, earliest {:.3} ms",
        log.len(),
        l.median_s * 1e3,
        l.p99_s * 1e3,
        l.max_s * 1e3,
        early * 1e3
    );
    assert!(early >= 0.0, "a message went out {:.3} ms before its time", -early * 1e3);
    // Acceptance: within 5 ms of the recorded offset. That holds only where the replay gets a
    // core when it wakes up: on an overloaded machine (load above the core count) the bound is
    // the scheduler's, and only a gross one is checked (the figures are printed either way;
    // examples/replay_timing.rs measures longer runs).
    let (load, cores) = machine_load();
    if load < cores {
        assert!(l.p99_s < 5e-3, "p99 {:.3} ms (load {load:.1} on {cores} cores)", l.p99_s * 1e3);
        assert!(l.median_s < 1e-3, "median {:.3} ms", l.median_s * 1e3);
    } else {
        // A pacing that is wrong (a rate of 0.9 instead of 1, say) is late by 100 ms on average
        // over these 2 s; the scheduler of an overloaded machine is not (a 210 ms maximum was
        // seen at load 11, so the maximum is printed, not checked).
        eprintln!("load {load:.1} on {cores} cores: checking only median < 20 ms");
        assert!(l.median_s < 20e-3, "median {:.3} ms", l.median_s * 1e3);
    }
}

#[test]
fn rate_factor_start_offset_and_loops() {
    let path = make_recording("rate.mcap", 400, true);
    let bytes = replay::load(&path).unwrap();
    let log: Log = Arc::default();
    let mut bus = BusSink::new(vec![Box::new(MemoryTransport { log: log.clone() })], Catalogue::default());
    // ×4 from 0.2 s: 200 ms of recording in about 50 ms, twice.
    let options = ReplayOptions { rate: Some(4.0), start_s: 0.2, passes: 2, ..Default::default() };
    let t = Instant::now();
    let report = replay::replay(&path, &bytes, &options, &mut [&mut bus]).unwrap();
    let wall = t.elapsed().as_secs_f64();
    assert_eq!(report.passes, 2);
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 2 * 2 * 200);
    assert!((0.09..0.5).contains(&wall), "two passes of 50 ms took {wall:.3} s");
    // The second pass continues the time line: stamps go on increasing on each topic.
    let clocks: Vec<i64> = log.iter().filter(|e| e.1 == "/clock").map(|e| e.2).collect();
    assert!(clocks.windows(2).all(|w| w[1] > w[0]), "clock stamps not increasing over the loop");
    assert_eq!(clocks[0], 5_200_000_000);
}

#[test]
fn clock_is_synthesised_when_the_recording_has_none() {
    let path = make_recording("noclock.mcap", 50, false);
    let bytes = replay::load(&path).unwrap();
    let log: Log = Arc::default();
    let mut bus = BusSink::new(vec![Box::new(MemoryTransport { log: log.clone() })], Catalogue::default());
    let options = ReplayOptions { rate: None, ..Default::default() };
    replay::replay(&path, &bytes, &options, &mut [&mut bus]).unwrap();
    let log = log.lock().unwrap();
    let clocks: Vec<&(Instant, String, i64, Vec<u8>)> = log.iter().filter(|e| e.1 == "/clock").collect();
    assert_eq!(clocks.len(), 50, "one /clock per ms of recording");
    let c: msgs::rosgraph_msgs::Clock = msgs::decode_cdr(&clocks[3].3).unwrap();
    assert_eq!(c.clock, msgs::builtin_interfaces::Time::from_nanos(5_003_000_000));
}

#[test]
fn replay_into_mcap_is_byte_for_byte_for_the_window() {
    let path = make_recording("source.mcap", 1000, true);
    let out = temp_path("copy.mcap");
    let bytes = replay::load(&path).unwrap();
    let mut copy = McapCopySink::new(&out);
    let filter = TopicFilter { include: vec![], exclude: vec!["/clock".into()] };
    let options =
        ReplayOptions { rate: None, start_s: 0.25, end_s: Some(0.75), topics: filter, ..Default::default() };
    let report = replay::replay(&path, &bytes, &options, &mut [&mut copy]).unwrap();
    assert!(report.truncated.is_none());

    let (lo, hi) = (5_250_000_000u64, 5_750_000_000u64);
    let expected: Vec<_> = messages(&bytes)
        .into_iter()
        .filter(|m| m.topic != "/clock" && (lo..hi).contains(&m.log_time))
        .collect();
    let copied_bytes = std::fs::read(&out).unwrap();
    let copied = messages(&copied_bytes);
    assert_eq!(copied.len(), 500 + 50 + 5);
    assert_eq!(copied, expected, "messages differ from the source's in the window");

    // Same schemas and channel metadata; the metadata record is kept; a summary is written.
    let summary = mcap::Summary::read(&copied_bytes).unwrap().unwrap();
    let source = mcap::Summary::read(&bytes).unwrap().unwrap();
    let channels = |s: &mcap::Summary| {
        let mut v: Vec<_> = s
            .channels
            .values()
            .map(|c| {
                let schema = c.schema.as_ref().unwrap();
                (
                    c.topic.clone(),
                    c.message_encoding.clone(),
                    c.metadata.clone(),
                    schema.name.clone(),
                    schema.encoding.clone(),
                    schema.data.to_vec(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let mut want = channels(&source);
    want.retain(|c| c.0 != "/clock");
    assert_eq!(channels(&summary), want);
    let meta = metadata(&copied_bytes);
    assert_eq!(meta.len(), 1);
    let meta = &meta[0];
    assert_eq!(meta.name, "spacegrains");
    assert_eq!(meta.metadata.get("seed").map(String::as_str), Some("7"));
    let header = mcap::read::LinearReader::new(&copied_bytes).unwrap().next().unwrap().unwrap();
    assert!(matches!(header, mcap::records::Record::Header(h) if h.profile == "ros2"));
}

#[test]
fn empty_and_non_mcap_files_are_clear_errors() {
    let empty = temp_path("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = replay::load(&empty).unwrap_err();
    assert!(matches!(e, ReplayError::Empty { .. }));
    assert!(e.to_string().contains("empty file"), "{e}");

    let text = temp_path("not.mcap");
    std::fs::write(&text, b"# a README, not a recording\n").unwrap();
    let e = replay::load(&text).unwrap_err();
    assert!(e.to_string().contains("not an MCAP file"), "{e}");

    let missing = temp_path("missing.mcap");
    assert!(matches!(replay::load(&missing).unwrap_err(), ReplayError::Open { .. }));
}

/// A sink that keeps what it was given.
#[derive(Default)]
struct Collect(Vec<(String, u64, Vec<u8>)>);

impl ReplaySink for Collect {
    fn name(&self) -> &'static str {
        "collect"
    }
    fn message(&mut self, msg: &replay::ReplayMessage<'_>, _loop_offset_ns: u64) -> Result<(), ReplayError> {
        self.0.push((msg.channel.topic.clone(), msg.log_time_ns, msg.data.to_vec()));
        Ok(())
    }
}

#[test]
fn truncated_file_replays_what_is_readable_and_says_where() {
    let path = make_recording("whole.mcap", 1000, true);
    let bytes = std::fs::read(&path).unwrap();
    let all = messages(&bytes);
    let cut = &bytes[..bytes.len() * 6 / 10];
    let cut_path = temp_path("cut.mcap");
    std::fs::write(&cut_path, cut).unwrap();
    let cut = replay::load(&cut_path).unwrap();
    let mut got = Collect::default();
    let out = temp_path("cut-copy.mcap");
    let mut copy = McapCopySink::new(&out);
    let options = ReplayOptions { rate: None, ..Default::default() };
    let report = replay::replay(&cut_path, &cut, &options, &mut [&mut got, &mut copy]).unwrap();
    let t = report.truncated.clone().expect("truncation reported");
    eprintln!("truncated at 60 %: {t}");
    assert!(t.to_string().contains("stopped after"), "{t}");
    assert_eq!(t.after_messages as usize, got.0.len());
    assert!(got.0.len() > all.len() / 3 && got.0.len() < all.len(), "{} of {}", got.0.len(), all.len());
    // What was read is the source's beginning, byte for byte.
    for (g, a) in got.0.iter().zip(&all) {
        assert_eq!((&g.0, g.1, &g.2), (&a.topic, a.log_time, &a.data));
    }
    assert_eq!(t.last_log_time_ns, got.0.last().map(|m| m.1));
    // And the copy of the readable part is a complete, valid file.
    assert_eq!(messages(&std::fs::read(&out).unwrap()).len(), got.0.len());
}

#[test]
fn every_cut_and_corruption_is_handled_without_panic() {
    let path = make_recording("fuzz.mcap", 300, true);
    let bytes = std::fs::read(&path).unwrap();
    let total = messages(&bytes).len() as u64;
    let p = std::path::Path::new("fuzz.mcap");
    let mut previous = 0;
    let step = (bytes.len() / 300).max(1);
    for len in (8..bytes.len()).step_by(step) {
        let r = replay::read_mcap(p, &bytes[..len], |_| Ok(replay::Flow::Continue)).unwrap();
        assert!(r.messages >= previous, "cut at {len}: fewer messages than a shorter cut");
        assert!(r.messages <= total);
        previous = r.messages;
    }
    // Flipped bytes inside the data: read what can be read, never panic.
    for at in (64..bytes.len() - 64).step_by(step * 3) {
        let mut bad = bytes.clone();
        for b in &mut bad[at..at + 16] {
            *b ^= 0x5a;
        }
        let r = replay::read_mcap(p, &bad, |_| Ok(replay::Flow::Continue));
        assert!(r.is_ok(), "corruption at {at}: {r:?}");
    }
}

/// A valid recording with 65 535 channels (ids 1 … 65 535, one schema, one message).
fn many_channels(name: &str) -> std::path::PathBuf {
    let path = temp_path(name);
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::Writer::with_options(file, mcap::WriteOptions::new().profile("ros2")).unwrap();
    let schema = w.add_schema(STRING_TYPE, "ros2msg", STRING_SCHEMA.as_bytes()).unwrap();
    let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), QOS_YAML.to_string())]);
    for id in 1..=u16::MAX {
        w.add_channel_with_id(id, schema, &format!("/t{id}"), "cdr", &metadata).unwrap();
    }
    let header =
        mcap::records::MessageHeader { channel_id: u16::MAX, sequence: 1, log_time: 5, publish_time: 5 };
    w.write_to_known_channel(&header, &common::string_cdr("last")).unwrap();
    w.finish().unwrap();
    path
}

#[test]
fn a_copy_of_65535_channels_is_an_error_naming_the_limit_not_a_panic() {
    let path = many_channels("many-channels.mcap");
    // The file itself reads: every channel, the message on the last one.
    let mut seen = Collect::default();
    let options = ReplayOptions { rate: None, ..Default::default() };
    let report = replay::replay_file(&path, &options, &mut [&mut seen]).unwrap();
    assert_eq!(report.messages, 1);
    assert_eq!(seen.0[0].0, "/t65535");
    // Its copy would need a 65 535th channel id from the mcap writer, which overflows on it.
    let out = temp_path("many-channels-copy.mcap");
    let mut copy = McapCopySink::new(&out);
    let e = replay::replay_file(&path, &options, &mut [&mut copy]).unwrap_err();
    assert!(matches!(e, ReplayError::Write { .. }), "{e}");
    let message = e.to_string();
    assert!(message.contains("channel 65535 (/t65535)") && message.contains("65534 channels"), "{message}");
    // Topics filtered down to what fits: copied.
    let mut copy = McapCopySink::new(&out);
    let fewer = TopicFilter { include: vec![], exclude: vec!["/t1*".into()] };
    let options = ReplayOptions { topics: fewer, ..options };
    let report = replay::replay_file(&path, &options, &mut [&mut copy]).unwrap();
    assert_eq!(report.messages, 1);
    assert_eq!(copy.messages, 1);
}

/// A rehearsal's ground traffic (`<ns>/pus/packets`, recorded only) replays into a copy but not
/// onto the bus: it went to the ground on its own link.
#[test]
fn the_pus_gateways_packets_are_not_replayed_onto_the_bus() {
    let path = temp_path("pus-packets.mcap");
    let mut rec =
        McapRecorder::create(&path, RecorderOptions { sync_on_finish: false, ..Default::default() }).unwrap();
    let cat = Catalogue::default();
    let clock = add(&mut rec, cat.get(TopicKey::Clock).unwrap());
    let packets = add(&mut rec, cat.get(TopicKey::PusPackets).unwrap());
    for ms in 0..10u64 {
        let t = ms * 1_000_000;
        let c = msgs::rosgraph_msgs::Clock { clock: msgs::builtin_interfaces::Time::from_nanos(t as i64) };
        rec.write(clock, t, t, &msgs::encode_cdr(&c).unwrap()).unwrap();
        let p = msgs::spacegrains_msgs::SpacePacket {
            direction: 1,
            data: vec![0x08, 0x64],
            ..Default::default()
        };
        rec.write(packets, t, t, &msgs::encode_cdr(&p).unwrap()).unwrap();
    }
    rec.finish().unwrap();
    let bytes = replay::load(&path).unwrap();
    let log: Log = Arc::default();
    let mut bus = BusSink::new(vec![Box::new(MemoryTransport { log: log.clone() })], Catalogue::default());
    replay::replay(&path, &bytes, &ReplayOptions::default(), &mut [&mut bus]).unwrap();
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 10, "only /clock on the bus");
    assert!(log.iter().all(|(_, topic, _, _)| topic == "/clock"));
    assert_eq!(bus.not_on_bus.get("/spacegrains/pus/packets"), Some(&10));
    let _ = std::fs::remove_file(path);
}
