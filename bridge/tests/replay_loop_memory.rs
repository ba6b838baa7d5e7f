//! A looping replay keeps the same memory from pass to pass: ten paced passes over 300 000
//! messages (3 million handed over) leave the resident set where it was after the second pass,
//! where keeping one lateness sample per message (as the replay did before) adds 8 bytes a
//! message, 16 MiB or more here. The resident set is read by a sink at the first message of
//! each pass and when the replay finishes, while everything the replay holds is still alive.
//! Alone in its test binary, so no other test shares the process.
#![allow(clippy::unwrap_used)]

mod common;

use bridge::record::{McapRecorder, RecorderOptions};
use bridge::replay::{self, ReplayError, ReplayMessage, ReplayOptions, ReplaySink};
use common::*;

const MESSAGES: u64 = 300_000;
const PASSES: u32 = 10;
/// Allowed growth of the resident set from after pass 2 to after pass 10.
const GROWTH_LIMIT_KIB: u64 = 4 * 1024;

/// Resident set size of this process, in KiB.
fn vm_rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// Reads the resident set when a pass starts (its loop offset changes) and at the end.
#[derive(Default)]
struct RssPerPass {
    offset_ns: Option<u64>,
    /// Resident set (KiB) after each pass, in order.
    after_pass_kib: Vec<u64>,
    messages: u64,
}

impl ReplaySink for RssPerPass {
    fn name(&self) -> &'static str {
        "rss"
    }
    fn message(&mut self, _msg: &ReplayMessage<'_>, loop_offset_ns: u64) -> Result<(), ReplayError> {
        if self.offset_ns != Some(loop_offset_ns) {
            if self.offset_ns.is_some() {
                self.after_pass_kib.push(vm_rss_kib());
            }
            self.offset_ns = Some(loop_offset_ns);
        }
        self.messages += 1;
        Ok(())
    }
    fn finish(&mut self) -> Result<(), ReplayError> {
        self.after_pass_kib.push(vm_rss_kib());
        Ok(())
    }
}

#[test]
fn looping_replay_does_not_grow() {
    // Small messages 1 µs apart: 0.3 s of log time, so a pass at x10 is due in 30 ms and every
    // pass hands over 300 000 messages with their lateness.
    let path = temp_path("loop_memory.mcap");
    let options = RecorderOptions { sync_on_finish: false, ..RecorderOptions::default() };
    let mut rec = McapRecorder::create(&path, options).unwrap();
    let ch = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    for i in 0..MESSAGES {
        let t = 1_000_000_000 + i * 1_000;
        rec.write(ch, t, t, &string_cdr(&format!("{i}"))).unwrap();
    }
    rec.finish().unwrap();

    let mut sink = RssPerPass::default();
    let options = ReplayOptions { rate: Some(10.0), passes: PASSES, ..Default::default() };
    let report = replay::replay_file(&path, &options, &mut [&mut sink]).unwrap();
    assert_eq!(report.passes, PASSES);
    assert_eq!(sink.messages, MESSAGES * u64::from(PASSES));
    assert!(report.lateness.is_some());
    let kib = &sink.after_pass_kib;
    assert_eq!(kib.len(), PASSES as usize, "{kib:?}");
    let growth_kib = kib[PASSES as usize - 1].saturating_sub(kib[1]);
    eprintln!(
        "{PASSES} passes of {MESSAGES} messages at x10: VmRSS after each pass {kib:?} KiB; \
         pass 2 -> pass {PASSES}: +{growth_kib} KiB"
    );
    assert!(growth_kib < GROWTH_LIMIT_KIB, "VmRSS grew by {growth_kib} KiB from pass 2 to {PASSES}: {kib:?}");
    std::fs::remove_file(&path).unwrap();
}
