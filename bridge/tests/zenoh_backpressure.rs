//! Back-pressure of the Zenoh transport, inside a private loopback-only network namespace: the
//! caller publishes 64 KiB camera frames as fast as it can for 2 s, first with no subscriber,
//! then with a subscriber that never reads (a Python client whose callback never returns, so
//! that its session stops reading the socket). In both cases `publish` returns within a small
//! bound every time (the buffer is bounded and full means drop), the process's peak resident
//! set grows by a bounded amount (about the 64-frame buffer, 4 MiB, plus Zenoh's own queues,
//! where gigabytes are offered), every offered message is either sent or counted as dropped,
//! and with the stalled subscriber the drops are counted. Alone in its test binary, so that no
//! other test shares the process's memory figures.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod zenoh_support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bridge::bus::{BusConfig, Transport, TransportStats};
use bridge::zenoh::{topic_key, ZenohTransport};
use msgs::catalogue::{Camera, Catalogue, TopicKey};
use zenoh_support::{in_private_netns, peer_config, repo_root, venv_python};

const QUEUE_DEPTH: usize = 64;
const FRAME_BYTES: usize = 64 * 1024;
/// A `publish` call taking longer than this would be blocking (it only copies into the
/// buffer); generous, for a loaded 2-core machine.
const PUBLISH_BOUND: Duration = Duration::from_millis(250);
/// Allowed growth of the peak resident set over one phase.
const LIMIT_KIB: u64 = 96 * 1024;

/// Peak resident set size of this process, in KiB.
fn vm_hwm_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

struct Phase {
    stats: TransportStats,
    max_publish: Duration,
    growth_kib: u64,
    offered_bytes: u64,
}

/// Publishes frames on `transport` for `for_s`, then shuts it down.
fn flood(mut transport: ZenohTransport, catalogue: &Catalogue, for_s: f64) -> Phase {
    let image = catalogue.get(TopicKey::CameraImage(Camera::A)).unwrap();
    let mut frame = vec![0u8; FRAME_BYTES];
    frame[..4].copy_from_slice(&[0, 1, 0, 0]);
    let before = vm_hwm_kib();
    let start = Instant::now();
    let mut max_publish = Duration::ZERO;
    let mut n = 0u64;
    while start.elapsed().as_secs_f64() < for_s {
        frame[4..12].copy_from_slice(&n.to_le_bytes());
        let t = Instant::now();
        transport.publish(image, n as i64, &frame).unwrap();
        max_publish = max_publish.max(t.elapsed());
        n += 1;
    }
    let stats = transport.shutdown(Duration::from_secs(5)).unwrap();
    Phase {
        stats,
        max_publish,
        growth_kib: vm_hwm_kib().saturating_sub(before),
        offered_bytes: n * FRAME_BYTES as u64,
    }
}

fn check(name: &str, phase: &Phase) {
    let s = phase.stats;
    eprintln!(
        "{name}: offered {} ({} MiB), sent {}, dropped {}, max publish {:?}, peak RSS growth {} KiB",
        s.offered,
        phase.offered_bytes >> 20,
        s.sent,
        s.dropped,
        phase.max_publish,
        phase.growth_kib
    );
    assert!(phase.max_publish < PUBLISH_BOUND, "{name}: a publish call took {:?}", phase.max_publish);
    assert_eq!(s.offered, s.sent + s.dropped, "{name}: messages unaccounted for: {s:?}");
    assert!(phase.growth_kib < LIMIT_KIB, "{name}: peak RSS grew by {} KiB", phase.growth_kib);
}

#[test]
fn publish_never_blocks_and_memory_stays_bounded() {
    in_private_netns(
        "publish_never_blocks_and_memory_stays_bounded",
        || {
            venv_python();
        },
        || {
            let catalogue = Catalogue::default();
            let cfg = BusConfig {
                domain_id: 0,
                node_name: "spacegrains_twin".into(),
                namespace: "/spacegrains".into(),
                queue_depth: QUEUE_DEPTH,
            };
            let config = peer_config("flood", 7451, &[]);

            // 1. Nobody listens.
            let alone = flood(ZenohTransport::open(&cfg, &config, &catalogue).unwrap(), &catalogue, 2.0);
            check("no subscriber", &alone);

            // 2. A subscriber that never reads.
            let transport = ZenohTransport::open(&cfg, &config, &catalogue).unwrap();
            let image = catalogue.get(TopicKey::CameraImage(Camera::A)).unwrap();
            let mut child = Command::new(venv_python())
                .arg(repo_root().join("scripts/zenoh_interop.py"))
                .args(["--stalled-subscriber", "tcp/127.0.0.1:7451", &topic_key(0, image).unwrap()])
                .stdout(Stdio::piped())
                .spawn()
                .unwrap();
            let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
            assert_eq!(lines.next().unwrap().unwrap(), "READY");
            let mut transport = transport;
            // Feed it until its callback has taken the first sample and stalled.
            let frame = [0u8, 1, 0, 0, 9, 9, 9, 9];
            let (stalled_tx, stalled_rx) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                let _ = stalled_tx.send(lines.next().map(|l| l.unwrap_or_default()));
            });
            let start = Instant::now();
            let stalled = loop {
                transport.publish(image, 0, &frame).unwrap();
                if let Ok(line) = stalled_rx.try_recv() {
                    break line;
                }
                assert!(start.elapsed() < Duration::from_secs(30), "the stalled subscriber got nothing");
                std::thread::sleep(Duration::from_millis(20));
            };
            assert_eq!(stalled.as_deref(), Some("STALLED"));
            let stuck = flood(transport, &catalogue, 2.0);
            let _ = child.kill();
            let _ = child.wait();
            check("stalled subscriber", &stuck);
            assert!(stuck.stats.dropped > 0, "no drop counted against a subscriber that never reads");
        },
    );
}
