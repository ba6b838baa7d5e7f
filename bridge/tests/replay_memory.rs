//! `bridge replay` streams the recording: replaying a 160 MiB recording into a copy keeps the
//! process's peak resident set far below the file's size, where reading the file into memory
//! (as the replay did before) needs at least the file. The child's peak is the kernel's own
//! figure (`wait4`), so other tests in this binary do not disturb it.
#![allow(clippy::unwrap_used)]

mod common;

use std::process::Command;

use bridge::record::{McapRecorder, RecorderOptions};
use common::*;

const BRIDGE: &str = env!("CARGO_BIN_EXE_bridge");

const MESSAGE_BYTES: usize = 64 * 1024;
const FILE_PAYLOAD_BYTES: usize = 160 * 1024 * 1024;
/// Allowed peak resident set of `bridge replay --fast --to-mcap` on that file. Measured
/// (docs/decisions/0006-replay-and-rerun.md): about 15 MiB streaming; 170 MiB before.
const PEAK_LIMIT_KIB: u64 = 64 * 1024;

/// A recording of `total_bytes` of incompressible 64 KiB messages on one channel, in the
/// recorder's 1 MiB zstd chunks (incompressible, so the file is as large as its payload).
fn make_big(name: &str, total_bytes: usize) -> std::path::PathBuf {
    let path = temp_path(name);
    let options = RecorderOptions { sync_on_finish: false, ..RecorderOptions::default() };
    let mut rec = McapRecorder::create(&path, options).unwrap();
    let ch = rec
        .add_channel("/spacegrains/camera/a/image_raw", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH)
        .unwrap();
    let mut payloads = IncompressiblePayloads::new(MESSAGE_BYTES);
    for i in 0..total_bytes / MESSAGE_BYTES {
        rec.write(ch, i as u64 * 1_000_000, i as u64 * 1_000_000, payloads.next_payload()).unwrap();
    }
    rec.finish().unwrap();
    path
}

#[test]
fn replaying_a_large_recording_keeps_peak_memory_far_below_its_size() {
    let big = make_big("replay_memory_big.mcap", FILE_PAYLOAD_BYTES);
    let copy = temp_path("replay_memory_copy.mcap");
    let file_bytes = std::fs::metadata(&big).unwrap().len();
    let mut cmd = Command::new(BRIDGE);
    cmd.arg("replay").arg(&big).args(["--fast", "--to-mcap"]).arg(&copy);
    let t = std::time::Instant::now();
    let run = run_measured(cmd, "replay_memory");
    let wall_s = t.elapsed().as_secs_f64();
    eprintln!(
        "bridge replay --fast --to-mcap of a {:.1} MiB recording: peak RSS {:.1} MiB, {wall_s:.1} s\n{}",
        file_bytes as f64 / 1048576.0,
        run.peak_rss_kib as f64 / 1024.0,
        run.stdout
    );
    assert_eq!(run.code, Some(0), "{run:?}");
    let expected = (FILE_PAYLOAD_BYTES / MESSAGE_BYTES).to_string();
    assert!(run.stdout.contains(&format!("replayed   {expected} messages")), "{}", run.stdout);
    assert!(file_bytes >= 150 * 1024 * 1024, "the recording is only {file_bytes} bytes");
    assert!(
        run.peak_rss_kib < PEAK_LIMIT_KIB,
        "peak RSS {} KiB replaying a {file_bytes}-byte file (limit {PEAK_LIMIT_KIB} KiB)",
        run.peak_rss_kib
    );
    // The copy is whole: same message count in its summary.
    let summary = testkit::recording::summary(&std::fs::read(&copy).unwrap());
    assert_eq!(summary.stats.unwrap().message_count, (FILE_PAYLOAD_BYTES / MESSAGE_BYTES) as u64);
    std::fs::remove_file(&big).unwrap();
    std::fs::remove_file(&copy).unwrap();
}
