//! Back-pressure of the Zenoh transport, inside a private loopback-only network namespace: the
//! caller publishes 64 KiB camera frames as fast as it can for 2 s, first with no subscriber,
//! then with a subscriber that never reads (a Python client whose callback never returns, so
//! that its session stops reading the socket). In both cases `publish` does not wait on the
//! network: its median call stays far below Zenoh's 1 ms wait-before-drop (what a `put` on a
//! congested link costs) and no call comes near the seconds a blocking put would take, while
//! preemption on a loaded machine may stretch a few calls (the buffer is bounded and full means
//! drop); the process's peak resident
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
use testkit::{netns, venv_python};
use zenoh_support::{peer_config, ZENOH_IMPORTS};

const QUEUE_DEPTH: usize = 64;
const FRAME_BYTES: usize = 64 * 1024;
/// No `publish` call may take this long: a put blocking on a congested link would (Zenoh
/// closes such a link after seconds); preemption on a loaded machine stays well below.
const PUBLISH_MAX: Duration = Duration::from_secs(2);
/// The median `publish` call must be faster than this: a copy into the buffer takes
/// microseconds, a put that waits before dropping (Zenoh's *drop* policy) takes 1 ms.
const PUBLISH_MEDIAN: Duration = Duration::from_micros(500);
/// Allowed growth of the peak resident set over one phase.
const LIMIT_KIB: u64 = 96 * 1024;

/// Peak resident set size of this process, in KiB.
fn vm_hwm_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// Histogram of call durations: bucket `i` counts calls of [2^i, 2^(i+1)) µs (bucket 0: < 2 µs).
#[derive(Default)]
struct Latency {
    buckets: [u64; 32],
    max: Duration,
}

impl Latency {
    fn add(&mut self, d: Duration) {
        let us = d.as_micros().max(1) as u64;
        let i = (63 - us.leading_zeros() as usize).min(31);
        self.buckets[i] += 1;
        self.max = self.max.max(d);
    }

    /// Upper edge of the bucket holding the `q` quantile.
    fn quantile(&self, q: f64) -> Duration {
        let total: u64 = self.buckets.iter().sum();
        let mut seen = 0;
        for (i, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen as f64 >= q * total as f64 {
                return Duration::from_micros(2u64 << i);
            }
        }
        self.max
    }
}

struct Phase {
    stats: TransportStats,
    latency: Latency,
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
    let mut latency = Latency::default();
    let mut n = 0u64;
    while start.elapsed().as_secs_f64() < for_s {
        frame[4..12].copy_from_slice(&n.to_le_bytes());
        let t = Instant::now();
        transport.publish(image, n as i64, &frame).unwrap();
        latency.add(t.elapsed());
        n += 1;
    }
    let stats = transport.shutdown(Duration::from_secs(5)).unwrap();
    Phase {
        stats,
        latency,
        growth_kib: vm_hwm_kib().saturating_sub(before),
        offered_bytes: n * FRAME_BYTES as u64,
    }
}

fn check(name: &str, phase: &Phase) {
    let s = phase.stats;
    let (median, p999, max) = (phase.latency.quantile(0.5), phase.latency.quantile(0.999), phase.latency.max);
    eprintln!(
        "{name}: offered {} ({} MiB), sent {}, dropped {}, publish median < {median:?}, p99.9 < {p999:?}, max {max:?}, peak RSS growth {} KiB",
        s.offered,
        phase.offered_bytes >> 20,
        s.sent,
        s.dropped,
        phase.growth_kib
    );
    assert!(median < PUBLISH_MEDIAN, "{name}: median publish call {median:?}");
    assert!(max < PUBLISH_MAX, "{name}: a publish call took {max:?}");
    assert_eq!(s.offered, s.sent + s.dropped, "{name}: messages unaccounted for: {s:?}");
    assert!(phase.growth_kib < LIMIT_KIB, "{name}: peak RSS grew by {} KiB", phase.growth_kib);
}

#[test]
fn publish_never_blocks_and_memory_stays_bounded() {
    netns::run(
        "publish_never_blocks_and_memory_stays_bounded",
        || {
            venv_python(ZENOH_IMPORTS);
        },
        || {
            let catalogue = Catalogue::default();
            let cfg = BusConfig {
                queue_depth: QUEUE_DEPTH,
                ..BusConfig::for_node("spacegrains_twin", "/spacegrains")
            };
            let config = peer_config("flood", 7451, &[]);

            // 1. Nobody listens.
            let alone = flood(ZenohTransport::open(&cfg, &config, &catalogue).unwrap(), &catalogue, 2.0);
            check("no subscriber", &alone);

            // 2. A subscriber that never reads.
            let transport = ZenohTransport::open(&cfg, &config, &catalogue).unwrap();
            let image = catalogue.get(TopicKey::CameraImage(Camera::A)).unwrap();
            let mut child = Command::new(venv_python(ZENOH_IMPORTS))
                .arg(testkit::oracle("zenoh_interop.py"))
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
