//! The recorder's memory does not grow with the recording: 200 MiB of messages raise the
//! process's peak resident set (VmHWM) by a few MiB (the zstd context, the write buffer, one
//! chunk's message index) plus the test's own 8 MiB payload pool, where a writer that kept the
//! file or its chunks in memory would add 200 MiB. Alone in its test binary, so no other test
//! shares the process.
#![allow(clippy::unwrap_used)]

mod common;

use bridge::record::{McapRecorder, RecorderOptions};
use common::*;

const MESSAGE_BYTES: usize = 64 * 1024;
const TOTAL_BYTES: usize = 200 * 1024 * 1024;
/// Allowed growth of the peak resident set while recording TOTAL_BYTES.
const LIMIT_KIB: u64 = 48 * 1024;

/// Peak resident set size of this process, in KiB.
fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn bounded_memory() {
    let path = temp_path("bounded_memory.mcap");
    let options = RecorderOptions { sync_on_finish: false, ..RecorderOptions::default() };
    let mut rec = McapRecorder::create(&path, options).unwrap();
    // Measured from here: the 8 MiB pool below is allocated after the baseline, and counted.
    let Some(before_kib) = vm_hwm_kib() else {
        eprintln!("SKIPPED: /proc/self/status has no VmHWM on this system");
        return;
    };
    let ch = rec
        .add_channel("/spacegrains/camera/a/image_raw", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH)
        .unwrap();

    // The channel says std_msgs/msg/String but only the bytes matter here: incompressible
    // payloads, the worst case for zstd's buffers.
    let mut payloads = IncompressiblePayloads::new(MESSAGE_BYTES);
    let count = TOTAL_BYTES / MESSAGE_BYTES;
    for i in 0..count {
        rec.write(ch, i as u64 * 1_000_000, i as u64 * 1_000_000, payloads.next_payload()).unwrap();
    }
    drop(payloads);
    let summary = rec.finish().unwrap();
    let after_kib = vm_hwm_kib().unwrap();
    let growth_kib = after_kib.saturating_sub(before_kib);
    eprintln!(
        "recorded {} messages, {:.1} MiB payload in {} chunks to a {:.1} MiB file; \
         VmHWM {before_kib} KiB -> {after_kib} KiB (+{:.1} MiB)",
        summary.message_count,
        summary.payload_bytes as f64 / 1048576.0,
        summary.chunk_count,
        summary.file_bytes as f64 / 1048576.0,
        growth_kib as f64 / 1024.0,
    );
    assert_eq!(summary.message_count, count as u64);
    assert!(summary.payload_bytes >= TOTAL_BYTES as u64 - MESSAGE_BYTES as u64);
    assert!(summary.chunk_count >= 150, "chunks: {}", summary.chunk_count);
    assert!(
        growth_kib < LIMIT_KIB,
        "peak RSS grew by {growth_kib} KiB while recording {} MiB",
        TOTAL_BYTES / 1048576
    );
    std::fs::remove_file(&path).unwrap();
}
