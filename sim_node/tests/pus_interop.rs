//! The twin as a PUS-C payload, end to end: `sim_node run --pus udp:127.0.0.1:PORT` operated by
//! PyPI `tmtccmd` 8.2.0 with `spacepackets` 0.28 (scripts/oracles/pus_ground.py), software
//! nobody here wrote: a ping, a good drive command that housekeeping follows, every kind of bad
//! packet (acceptance failures) and of refused drive command (start failures, with the reasons
//! `drive/ack` gives), a housekeeping interval, a stop, a time-tagged command released at its
//! on-board time. The recording holds every TC the ground sent and every TM it received on
//! `<ns>/pus/packets`.
//!
//! Network safety: each test re-executes itself inside a private network namespace with only
//! the loopback interface (`testkit::netns`), and every address is 127.0.0.1.
//!
//! Needs: root (for `unshare -n`), Python 3 (the venv is set up with `scripts/setup-python.sh`).
#![cfg(feature = "pus")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::Duration;

mod bus_support;
use bus_support::*;
use msgs::spacegrains_msgs::{CommandAck, SpacePacket};
use testkit::recording::{messages_by_topic, read};
use testkit::{netns, venv_python};

const PY_IMPORTS: &str = "tmtccmd, spacepackets, space_packet_parser, mcap_ros2";

fn prepare() {
    venv_python(PY_IMPORTS);
}

/// Runs the twin with `--pus ENDPOINT` and the ground oracle with `oracle_args`; returns the
/// oracle's summary and the twin's output folder.
fn operate(endpoint: &str, oracle_args: &[&str]) -> (serde_json::Value, testkit::TempDir) {
    let python = venv_python(PY_IMPORTS);
    let out = testkit::temp_dir!("pus");
    let mut sim =
        sim_node(&protocol("pus-interop.toml"), out.path(), &["--pus", endpoint, "--bus-wait-s", "0.5"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
    let py = Command::new(&python).arg(testkit::oracle("pus_ground.py")).args(oracle_args).output().unwrap();
    let status = wait_timeout(&mut sim, Duration::from_secs(120), "sim_node run --pus");
    let py_out = String::from_utf8_lossy(&py.stdout);
    eprintln!("{}", String::from_utf8_lossy(&py.stderr));
    assert!(status.success(), "sim_node: {status:?}");
    let summary: serde_json::Value =
        serde_json::from_str(py_out.lines().last().unwrap_or("{}")).unwrap_or(serde_json::Value::Null);
    assert_eq!(summary["ok"], true, "pus_ground.py ({:?}): {py_out}", py.status);
    (summary, out)
}

/// The XTCE file in the repository is what `bridge xtce` writes now.
#[test]
fn the_shipped_xtce_file_is_up_to_date() {
    let shipped =
        std::fs::read_to_string(testkit::repo_root().join(bridge::pus::xtce::SHIPPED_PATH)).unwrap();
    assert!(
        shipped == bridge::pus::xtce::document(),
        "spacegrains.xtce.xml is stale: run `cargo run -p bridge -- xtce --out spacegrains.xtce.xml`"
    );
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn tmtccmd_operates_the_twin_over_udp() {
    if !netns::enter("tmtccmd_operates_the_twin_over_udp", prepare) {
        return;
    }
    let (summary, out) = operate("udp:127.0.0.1:10025", &["--port", "10025"]);
    let by_topic = messages_by_topic(&read(out.path().join("pus-interop.mcap")));

    // Every TC sent and every TM received is in the recording, each way.
    let packets: Vec<SpacePacket> =
        by_topic["/spacegrains/pus/packets"].iter().map(|m| msgs::decode_cdr(&m.data).unwrap()).collect();
    let recorded = |dir: u8| -> BTreeSet<String> {
        packets.iter().filter(|p| p.direction == dir).map(|p| hex(&p.data)).collect()
    };
    let (up, down) = (recorded(SpacePacket::UPLINK), recorded(SpacePacket::DOWNLINK));
    let sent = summary["sent"].as_array().unwrap();
    let received = summary["received"].as_array().unwrap();
    assert!(sent.len() >= 18 && received.len() > 100, "{} sent, {} received", sent.len(), received.len());
    for tc in sent {
        assert!(up.contains(tc.as_str().unwrap()), "TC {tc} not recorded");
    }
    for tm in received {
        assert!(down.contains(tm.as_str().unwrap()), "TM {tm} not recorded");
    }
    assert_eq!(summary["hk_sids"], serde_json::json!([1, 2, 3, 4, 5]), "{}", summary["hk_sids"]);

    // The start failures carry exactly the reasons drive/ack gave.
    let acks: Vec<(u64, CommandAck)> = by_topic["/spacegrains/drive/ack"]
        .iter()
        .map(|m| (m.log_time, msgs::decode_cdr(&m.data).unwrap()))
        .collect();
    let refusals = summary["refusals"].as_array().unwrap();
    assert_eq!(refusals.len(), 4);
    for r in refusals {
        let id = r["id"].as_u64().unwrap() as u32;
        let (_, ack) =
            acks.iter().find(|(_, a)| a.id == id).unwrap_or_else(|| panic!("no drive/ack for {id}"));
        assert!(!ack.accepted);
        assert_eq!(ack.reason, r["reason"].as_str().unwrap(), "command {id}");
    }
    // The time-tagged command was applied within 1 ms of its release time.
    let release_s = summary["scheduled"]["release_t_s"].as_f64().unwrap();
    let (log_ns, ack) = acks.iter().find(|(_, a)| a.id == 103).expect("the scheduled command's ack");
    assert!(ack.accepted, "{ack:?}");
    let applied_s = *log_ns as f64 * 1e-9;
    assert!((applied_s - release_s).abs() <= 1e-3, "released at {release_s} s, applied at {applied_s} s");

    // space-packet-parser decodes every HK and event packet with the shipped XTCE file alone,
    // and the values are the recording's.
    let xtce = Command::new(venv_python(PY_IMPORTS))
        .arg(testkit::oracle("pus_xtce.py"))
        .arg(out.path().join("pus-interop.mcap"))
        .arg("--xtce")
        .arg(testkit::repo_root().join("spacegrains.xtce.xml"))
        .output()
        .unwrap();
    let xtce_out = String::from_utf8_lossy(&xtce.stdout);
    eprintln!("{}", String::from_utf8_lossy(&xtce.stderr));
    let decoded: serde_json::Value = serde_json::from_str(xtce_out.lines().last().unwrap_or("{}")).unwrap();
    assert_eq!(decoded["ok"], true, "pus_xtce.py: {xtce_out}");
    for kind in ["drive", "pistons", "walls", "gravity", "science", "command_rejected"] {
        assert!(decoded["counts"][kind].as_u64().unwrap_or(0) > 0, "no {kind} packet decoded: {decoded}");
    }

    // The run report counts what the gateway did.
    let rep = report(out.path(), "pus-interop");
    let pus = &rep["transports"]["pus"];
    let offered = pus["offered"].as_u64().unwrap();
    assert_eq!(offered, pus["sent"].as_u64().unwrap() + pus["dropped"].as_u64().unwrap(), "{pus}");
    assert_eq!(pus["received"].as_u64().unwrap(), sent.len() as u64, "{pus}");
}

/// The same operations over TCP: tmtccmd's TCP client finds the packets in the stream by their
/// packet IDs, the gateway by their packet lengths (docs/pus.md, "Framing").
#[test]
fn tmtccmd_operates_the_twin_over_tcp() {
    if !netns::enter("tmtccmd_operates_the_twin_over_tcp", prepare) {
        return;
    }
    let (summary, out) = operate("tcp:127.0.0.1:10026", &["--port", "10026", "--framing", "tcp"]);
    assert_eq!(summary["refusals"].as_array().map(Vec::len), Some(4), "{summary}");
    let rep = report(out.path(), "pus-interop");
    let pus = &rep["transports"]["pus"];
    assert_eq!(pus["received"].as_u64().unwrap(), summary["sent"].as_array().unwrap().len() as u64, "{pus}");
}

/// A run without `--pus` records no packet topic: the recordings stay what they were.
#[test]
fn a_run_without_a_gateway_records_no_packet_topic() {
    let out = testkit::temp_dir!("nopus");
    let st = sim_node(&protocol("pus-interop.toml"), out.path(), &["--until", "0.05"])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let by_topic = messages_by_topic(&read(out.path().join("pus-interop.mcap")));
    assert!(!by_topic.contains_key("/spacegrains/pus/packets"));
    let summary = testkit::recording::summary(&read(out.path().join("pus-interop.mcap")));
    assert!(summary.channels.values().all(|c| c.topic != "/spacegrains/pus/packets"));
}

/// CRC-16/CCITT-FALSE, as PUS packets end with.
fn crc16(data: &[u8]) -> u16 {
    let mut crc = 0xffffu16;
    for &b in data {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

/// A PUS-C TC of the gateway's APID (ack flags all set).
fn tc(service: u8, subtype: u8, seq: u16, data: &[u8]) -> Vec<u8> {
    let apid = bridge::pus::APID;
    let len = (5 + data.len() + 2 - 1) as u16;
    let mut p = vec![0x18 | (apid >> 8) as u8, apid as u8, 0xc0 | ((seq >> 8) as u8 & 0x3f), seq as u8];
    p.extend(len.to_be_bytes());
    p.extend([0x2f, service, subtype, 0, 0]);
    p.extend(data);
    let crc = crc16(&p);
    p.extend(crc.to_be_bytes());
    p
}

/// 10 000 packets: pings and drive commands mutated (a byte changed, cut, extended) and plain
/// random bytes, from a fixed xorshift seed.
fn fuzz_packets(n: usize) -> Vec<Vec<u8>> {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut drive = vec![0, 1, 0, 0, 0, 9, 2];
    for v in [0.001f64, 10.0, f64::NAN, 0.05] {
        drive.extend(v.to_be_bytes());
    }
    (0..n)
        .map(|i| {
            let seq = i as u16;
            let mut p = match next() % 3 {
                0 => tc(17, 1, seq, &[]),
                1 => tc(8, 1, seq, &drive),
                _ => (0..next() % 64).map(|_| next() as u8).collect(),
            };
            match next() % 4 {
                0 if !p.is_empty() => {
                    let at = (next() as usize) % p.len();
                    p[at] ^= (next() as u8) | 1;
                }
                1 => p.truncate((next() as usize) % (p.len() + 1)),
                2 => p.extend((0..1 + next() % 8).map(|_| next() as u8)),
                _ => {}
            }
            p
        })
        .collect()
}

/// 10 000 random and mutated TCs while the twin runs: it neither panics nor fails, receives every
/// one (none lost unseen), and its telemetry is what the same run records without a gateway.
#[test]
fn ten_thousand_mutated_tcs_leave_the_recording_unaffected() {
    if !netns::enter("ten_thousand_mutated_tcs_leave_the_recording_unaffected", || {}) {
        return;
    }
    let out = testkit::temp_dir!("fuzz");
    let proto = protocol("pus-interop.toml");
    let args = ["--pus", "udp:127.0.0.1:10027", "--bus-wait-s", "0.2", "--engine", "dem", "--until", "4"];
    let mut sim = sim_node(&proto, out.path(), &args).stdout(Stdio::null()).spawn().unwrap();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    let mut buf = [0u8; 65_536];
    // Connected once the twin answers a ping.
    let connected = (0..100).any(|i| {
        sock.send_to(&tc(17, 1, 0x3000 + i, &[]), "127.0.0.1:10027").unwrap();
        sock.recv_from(&mut buf).is_ok()
    });
    assert!(connected, "the twin never answered a ping");
    // The ground reads while it sends, so that its own socket buffer never overflows.
    let reader = sock.try_clone().unwrap();
    let counting = std::thread::spawn(move || {
        reader.set_read_timeout(Some(Duration::from_millis(1500))).unwrap();
        let mut buf = [0u8; 65_536];
        let mut n = 0u64;
        while reader.recv_from(&mut buf).is_ok() {
            n += 1;
        }
        n
    });
    let packets = fuzz_packets(10_000);
    for (i, p) in packets.iter().enumerate() {
        // Paced (10 per ms, 1 s in all) so that the kernel's socket buffer (about 200 small
        // datagrams) never drops one unseen, even when the twin's reader waits 20 ms for a core.
        if i % 10 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
        sock.send_to(p, "127.0.0.1:10027").unwrap();
    }
    let answers = counting.join().unwrap();
    let status = wait_timeout(&mut sim, Duration::from_secs(120), "sim_node run --pus (fuzz)");
    assert!(status.success(), "sim_node: {status:?}");
    let rep = report(out.path(), "pus-interop");
    let pus = &rep["transports"]["pus"];
    let pings = pus["received"].as_u64().unwrap() - 10_000;
    assert!((1..=100).contains(&pings), "received {pus}");
    assert_eq!(
        pus["discarded"].as_u64().unwrap(),
        packets.iter().filter(|p| p.len() < 4).count() as u64,
        "{pus}"
    );
    eprintln!("{answers} TM received for 10 000 TCs; gateway {pus}");
    assert!(answers > 5_000, "{answers} TM answered 10 000 TCs");

    let out_ref = testkit::temp_dir!("fuzz-ref");
    let st = sim_node(&proto, out_ref.path(), &["--engine", "dem", "--until", "4"])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let bus = testkit::recording::message_counts(out.path().join("pus-interop.mcap"));
    let reference = testkit::recording::message_counts(out_ref.path().join("pus-interop.mcap"));
    let ours: std::collections::BTreeMap<_, _> =
        telemetry(&bus).into_iter().filter(|(t, _)| !t.ends_with("/pus/packets")).collect();
    assert_eq!(ours, telemetry(&reference), "telemetry differs from the run without a gateway");
}
