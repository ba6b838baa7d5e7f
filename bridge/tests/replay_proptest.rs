//! Property test: random damage to a small valid recording (bytes flipped, the file cut, bytes
//! inserted, a run of bytes overwritten, several at once; anywhere, or aimed at the first bytes
//! of a record) never panics the reader or a replay into a copy, and what lies before the first damaged byte reads as in the original: the
//! messages read from the damaged file start with exactly those that the original's intact
//! prefix holds. 256 cases by default (a few seconds); `PROPTEST_CASES=N` runs more.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::sync::OnceLock;

use bridge::record::{McapRecorder, RecorderOptions};
use bridge::replay::{self, Flow, McapCopySink, McapEvent, ReplayError, ReplayOptions};
use common::*;
use proptest::prelude::*;

/// The recordings damaged: the twin's (2 channels, a metadata record, 400 messages in 4 KiB
/// zstd chunks with CRCs, so damage can fall between chunks, inside one, or in the summary),
/// and one in uncompressed chunks without CRCs (which the MCAP format allows), where damage
/// inside a chunk reaches the record parser instead of failing the chunk's CRC.
fn originals() -> &'static [Vec<u8>; 2] {
    static BYTES: OnceLock<[Vec<u8>; 2]> = OnceLock::new();
    BYTES.get_or_init(|| [twin_recording(), uncompressed_without_crcs()])
}

fn payload(i: u64) -> Vec<u8> {
    string_cdr(&format!("message {i}"))
}

fn twin_recording() -> Vec<u8> {
    let path = temp_path("proptest-original.mcap");
    let options = RecorderOptions { chunk_size_bytes: 4 * 1024, sync_on_finish: false, ..Default::default() };
    let mut rec = McapRecorder::create(&path, options).unwrap();
    let a = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    let b = rec.add_channel("/other", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    rec.write_metadata("spacegrains", [("seed".to_string(), "7".to_string())].into()).unwrap();
    for i in 0..400u64 {
        let ch = if i % 3 == 0 { b } else { a };
        rec.write(ch, 1_000 + i * 1_000, 1_000 + i * 1_000, &payload(i)).unwrap();
    }
    rec.finish().unwrap();
    std::fs::read(&path).unwrap()
}

fn uncompressed_without_crcs() -> Vec<u8> {
    let options = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .chunk_size(Some(1024))
        .calculate_chunk_crcs(false);
    let mut w = mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), options).unwrap();
    let schema = w.add_schema(STRING_TYPE, "ros2msg", STRING_SCHEMA.as_bytes()).unwrap();
    let meta = [("offered_qos_profiles".to_string(), QOS_YAML.to_string())].into();
    let a = w.add_channel(schema, "/chatter", "cdr", &meta).unwrap();
    let b = w.add_channel(schema, "/other", "cdr", &meta).unwrap();
    w.write_metadata(&mcap::records::Metadata { name: "spacegrains".into(), metadata: meta.clone() })
        .unwrap();
    for i in 0..200u64 {
        let channel_id = if i % 3 == 0 { b } else { a };
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: i as u32,
            log_time: i * 1_000,
            publish_time: i * 1_000,
        };
        w.write_to_known_channel(&header, &payload(i)).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// Where each top-level record of `bytes` starts (opcode and length: the fields damage to
/// which tests the length checks).
fn record_starts(bytes: &[u8]) -> Vec<usize> {
    let mut starts = Vec::new();
    let mut at = 8;
    while let Some(len) = bytes.get(at + 1..at + 9) {
        starts.push(at);
        let len = u64::from_le_bytes(len.try_into().unwrap()) as usize;
        at = at + 9 + len;
    }
    starts
}

/// (topic, sequence, log time, payload) of every message read, and whether the walk failed.
type Read = (Vec<(String, u32, u64, Vec<u8>)>, Result<replay::ReadReport, ReplayError>);

fn read_all(bytes: &[u8]) -> Read {
    let mut got = Vec::new();
    let r = replay::read_mcap(Path::new("damaged.mcap"), bytes, |ev| {
        if let McapEvent::Message(m) = ev {
            got.push((m.channel.topic.clone(), m.sequence, m.log_time_ns, m.data.to_vec()));
        }
        Ok(Flow::Continue)
    });
    (got, r)
}

/// Where damage goes: anywhere (a fraction of the file's length), or within the first bytes of
/// a top-level record (its opcode, length and first fields: chunk sizes, string lengths).
#[derive(Debug, Clone, Copy)]
enum Pos {
    Anywhere(f64),
    NearRecord(f64, usize),
}

#[derive(Debug, Clone)]
enum Damage {
    /// XOR the byte at the position with a non-zero mask.
    Flip(Pos, u8),
    /// Keep this fraction of the file.
    Cut(f64),
    /// Insert bytes at the position.
    Insert(Pos, Vec<u8>),
    /// Overwrite bytes from the position (a length field set to 0xff.., say).
    Overwrite(Pos, Vec<u8>),
}

fn pos() -> impl Strategy<Value = Pos> {
    prop_oneof![
        (0.0..1.0f64).prop_map(Pos::Anywhere),
        (0.0..1.0f64, 0..64usize).prop_map(|(p, off)| Pos::NearRecord(p, off)),
    ]
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (pos(), 1..=255u8).prop_map(|(p, m)| Damage::Flip(p, m)),
        (0.0..1.0f64).prop_map(Damage::Cut),
        (pos(), prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(p, b)| Damage::Insert(p, b)),
        (pos(), prop::collection::vec(prop_oneof![Just(0u8), Just(0xff), any::<u8>()], 1..9))
            .prop_map(|(p, b)| Damage::Overwrite(p, b)),
    ]
}

/// Applies `damages` in order; returns the damaged file and the first byte that differs from
/// the original (or its length if it is a prefix of it).
fn apply(original: &[u8], damages: &[Damage]) -> (Vec<u8>, usize) {
    let starts = record_starts(original);
    let mut bytes = original.to_vec();
    for d in damages {
        let at = |p: Pos, len: usize| {
            let i = match p {
                Pos::Anywhere(f) => (f * len as f64) as usize,
                Pos::NearRecord(f, off) => {
                    starts[((f * starts.len() as f64) as usize).min(starts.len() - 1)] + off
                }
            };
            i.min(len.saturating_sub(1))
        };
        match d {
            Damage::Flip(p, mask) => {
                let i = at(*p, bytes.len());
                if let Some(b) = bytes.get_mut(i) {
                    *b ^= mask;
                }
            }
            Damage::Cut(p) => bytes.truncate((p * bytes.len() as f64) as usize),
            Damage::Insert(p, ins) => {
                let i = at(*p, bytes.len() + 1);
                bytes.splice(i..i, ins.iter().copied());
            }
            Damage::Overwrite(p, new) => {
                let i = at(*p, bytes.len());
                for (b, n) in bytes.iter_mut().skip(i).zip(new) {
                    *b = *n;
                }
            }
        }
    }
    let first_diff =
        bytes.iter().zip(original).position(|(a, b)| a != b).unwrap_or(bytes.len().min(original.len()));
    (bytes, first_diff)
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        // A failure prints its minimal input; no regression file is written into the tree.
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn damage_never_panics_and_the_intact_prefix_reads_as_the_original(
        which in 0..2usize,
        damages in prop::collection::vec(damage(), 1..4)
    ) {
        let original = &originals()[which][..];
        let (bytes, intact) = apply(original, &damages);
        let (got, result) = read_all(&bytes);
        // Only a file whose magic was damaged (or that was cut inside it) may be refused.
        let refused = matches!(result, Err(ReplayError::Empty { .. } | ReplayError::NotMcap { .. }));
        prop_assert!(result.is_ok() || (refused && intact < 8), "{result:?} (intact up to byte {intact})");
        let (expected, _) = read_all(&original[..intact]);
        prop_assert!(
            got.len() >= expected.len(),
            "{} messages read, the intact prefix holds {}",
            got.len(),
            expected.len()
        );
        prop_assert_eq!(&got[..expected.len()], &expected[..]);

        // The replay into a copy: no panic, and the copy is a valid MCAP file.
        let out = temp_path("proptest-copy.mcap");
        let mut copy = McapCopySink::new(&out);
        let options = ReplayOptions { rate: None, ..Default::default() };
        let replayed = replay::replay(Path::new("damaged.mcap"), &bytes, &options, &mut [&mut copy]);
        if let Ok(report) = &replayed {
            prop_assert_eq!(report.messages, got.len() as u64);
            let copied = std::fs::read(&out).unwrap();
            prop_assert!(mcap::Summary::read(&copied).is_ok());
        } else {
            let refused = matches!(replayed, Err(ReplayError::Empty { .. } | ReplayError::NotMcap { .. }));
            prop_assert!(refused && intact < 8, "replay: {replayed:?}");
        }
    }
}
