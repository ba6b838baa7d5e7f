//! Benchmark (not a test): how much the DDS transport carries, twin side to recorder side, in
//! one process over loopback. Publishes camera frames (`sensor_msgs/Image`, W×H mono8) and
//! `/clock` messages through `DdsTransport` as fast as `publish` accepts them for a few seconds,
//! receives them with `DdsListener`, and prints offered / sent / dropped / received, msgs/s and
//! MB/s. Run inside the loopback-only namespace:
//!
//! ```sh
//! cargo build -p bridge --example dds_throughput
//! scripts/ci/netns.sh target/debug/examples/dds_throughput [SECONDS] [WIDTH] [HEIGHT]
//! ```
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use bridge::dds::{DdsListener, DdsTransport};
use bridge::{BusConfig, Listener, Transport};
use msgs::catalogue::{Camera, Catalogue, TopicKey};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let secs: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let w: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(256);
    let h: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(512);
    let cat = Catalogue::default();
    let cfg = BusConfig::from_env("throughput_twin", "/spacegrains").unwrap();
    let mut tx = DdsTransport::open(&cfg, &cat).unwrap();
    let lcfg = BusConfig::from_env("throughput_recorder", "/spacegrains").unwrap();
    let mut rx = DdsListener::open(&lcfg, &cat).unwrap();
    std::thread::sleep(Duration::from_secs(2)); // discovery
    let image = cat.get(TopicKey::CameraImage(Camera::A)).unwrap().clone();
    let clock = cat.get(TopicKey::Clock).unwrap().clone();
    let frame = msgs::encode_cdr(&msgs::sensor_msgs::Image {
        height: h,
        width: w,
        encoding: "mono8".into(),
        step: w,
        data: vec![7; (w * h) as usize],
        ..Default::default()
    })
    .unwrap();
    let tick = msgs::encode_cdr(&msgs::rosgraph_msgs::Clock::default()).unwrap();
    let mut heard = Vec::new();
    let (mut got, mut got_bytes) = (0u64, 0u64);
    let t0 = Instant::now();
    let mut k = 0u64;
    while t0.elapsed().as_secs_f64() < secs {
        // 10 clock messages per frame, as the twin's 1 kHz clock and 100 Hz cameras.
        tx.publish(&image, 0, &frame).unwrap();
        for _ in 0..10 {
            tx.publish(&clock, 0, &tick).unwrap();
        }
        k += 1;
        if k.is_multiple_of(8) {
            heard.clear();
            rx.recv(&mut heard, Duration::ZERO).unwrap();
            got += heard.len() as u64;
            got_bytes += heard.iter().map(|m| m.cdr.len() as u64).sum::<u64>();
            // Offer at most what a fast reader could take: 1 frame per 100 µs.
            std::thread::sleep(Duration::from_micros(800));
        }
    }
    let send_s = t0.elapsed().as_secs_f64();
    let stats = tx.shutdown(Duration::from_secs(5)).unwrap();
    let t_drain = Instant::now();
    while t_drain.elapsed() < Duration::from_secs(2) {
        heard.clear();
        rx.recv(&mut heard, Duration::from_millis(100)).unwrap();
        got += heard.len() as u64;
        got_bytes += heard.iter().map(|m| m.cdr.len() as u64).sum::<u64>();
    }
    println!(
        "{w}x{h} frames + 10 clocks each, {send_s:.1} s: offered {} sent {} dropped {} | heard {got} msgs, {:.1} MB: {:.0} msgs/s, {:.1} MB/s (listener discarded {})",
        stats.offered,
        stats.sent,
        stats.dropped,
        got_bytes as f64 / 1e6,
        got as f64 / send_s,
        got_bytes as f64 / 1e6 / send_s,
        rx.discarded()
    );
}
