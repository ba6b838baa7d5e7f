//! Crafted recordings: every length read from a file is checked before anything is allocated
//! for it. Each file below declares a length its bytes do not hold (a 4 GiB string, a record of
//! 2^64 − 1 or 500 MiB bytes, a chunk that unpacks to 4 GiB or 500 MiB, a map or byte array
//! beyond its record, records of length 0, ...). `bridge replay` runs on each under a 3 GB
//! address-space limit (`ulimit -v 3000000`) and must report the damage (exit code 4, the
//! reason named), never abort (134), crash (139) or panic (101), and its peak resident set
//! stays small: nothing was allocated for a declared size.
#![allow(clippy::unwrap_used)]

mod common;

use std::process::Command;

use bridge::replay::{self, Flow};
use common::*;
use mcap::records::op;

const BRIDGE: &str = env!("CARGO_BIN_EXE_bridge");
/// Peak resident set allowed for a replay of any of these files (they are under 1 KiB).
const PEAK_LIMIT_KIB: u64 = 32 * 1024;
const MIB: u64 = 1024 * 1024;

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    record_claiming(opcode, body.len() as u64, body)
}

/// A record whose length field says `len`, whatever `body` holds.
fn record_claiming(opcode: u8, len: u64, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&len.to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn string(s: &str) -> Vec<u8> {
    let mut v = (s.len() as u32).to_le_bytes().to_vec();
    v.extend_from_slice(s.as_bytes());
    v
}

fn map(entries: &[(&str, &str)]) -> Vec<u8> {
    let body: Vec<u8> = entries.iter().flat_map(|(k, v)| [string(k), string(v)].concat()).collect();
    [(body.len() as u32).to_le_bytes().to_vec(), body].concat()
}

fn header() -> Vec<u8> {
    record(op::HEADER, &[string("ros2"), string("crafted")].concat())
}

fn schema(id: u16) -> Vec<u8> {
    let data = b"string data\n";
    let body =
        [id.to_le_bytes().to_vec(), string(STRING_TYPE), string("ros2msg"), string_bytes(data)].concat();
    record(op::SCHEMA, &body)
}

fn string_bytes(b: &[u8]) -> Vec<u8> {
    [(b.len() as u32).to_le_bytes().to_vec(), b.to_vec()].concat()
}

fn channel(id: u16, schema_id: u16) -> Vec<u8> {
    let body = [
        id.to_le_bytes().to_vec(),
        schema_id.to_le_bytes().to_vec(),
        string("/chatter"),
        string("cdr"),
        map(&[("offered_qos_profiles", ""), ("topic_type_hash", STRING_HASH)]),
    ]
    .concat();
    record(op::CHANNEL, &body)
}

fn message(channel_id: u16, t_ns: u64) -> Vec<u8> {
    let body = [
        channel_id.to_le_bytes().to_vec(),
        1u32.to_le_bytes().to_vec(),
        t_ns.to_le_bytes().to_vec(),
        t_ns.to_le_bytes().to_vec(),
        string_cdr("hello"),
    ]
    .concat();
    record(op::MESSAGE, &body)
}

/// A chunk record: `uncompressed_size` and `crc` as given, `data` as its records field.
fn chunk(uncompressed_size: u64, crc: u32, compression: &str, data: &[u8]) -> Vec<u8> {
    let body = [
        0u64.to_le_bytes().to_vec(),
        0u64.to_le_bytes().to_vec(),
        uncompressed_size.to_le_bytes().to_vec(),
        crc.to_le_bytes().to_vec(),
        string(compression),
        (data.len() as u64).to_le_bytes().to_vec(),
        data.to_vec(),
    ]
    .concat();
    record(op::CHUNK, &body)
}

fn file(parts: &[Vec<u8>]) -> Vec<u8> {
    [mcap::MAGIC.to_vec(), parts.concat()].concat()
}

/// The crafted files: name, bytes, what the report must say.
fn crafted() -> Vec<(&'static str, Vec<u8>, &'static str)> {
    let good_records = [schema(1), channel(1, 1), message(1, 5)].concat();
    let zstd_small = zstd::encode_all(&good_records[..], 3).unwrap();
    let mut four_gib_string = file(&[record_claiming(
        op::HEADER,
        45,
        &[u32::MAX.to_le_bytes().to_vec(), b"ros2".to_vec()].concat(),
    )]);
    four_gib_string.resize(62, b'x');
    vec![
        ("header-4gib-string", four_gib_string, "profile declares 4294967295 bytes"),
        (
            "record-length-u64-max",
            file(&[header(), record_claiming(op::SCHEMA, u64::MAX, &[0; 16])]),
            "damaged",
        ),
        (
            "record-length-500mib",
            file(&[header(), record_claiming(op::METADATA, 500 * MIB, &[0; 16])]),
            "damaged",
        ),
        (
            "chunk-length-500mib",
            file(&[header(), record_claiming(op::CHUNK, 500 * MIB, &[0; 64])]),
            "damaged",
        ),
        (
            "schema-data-beyond-record",
            file(&[
                header(),
                record(
                    op::SCHEMA,
                    &[
                        1u16.to_le_bytes().to_vec(),
                        string("a/msg/B"),
                        string("ros2msg"),
                        vec![0xf0, 0xff, 0xff, 0xff],
                    ]
                    .concat(),
                ),
            ]),
            "schema record: data declares 4294967280 bytes, 0 left",
        ),
        (
            "channel-map-beyond-record",
            file(&[
                header(),
                record(
                    op::CHANNEL,
                    &[
                        1u16.to_le_bytes().to_vec(),
                        0u16.to_le_bytes().to_vec(),
                        string("/x"),
                        string("cdr"),
                        vec![0xff; 4],
                    ]
                    .concat(),
                ),
            ]),
            "channel record: metadata declares 4294967295 bytes",
        ),
        (
            "map-entry-beyond-map",
            file(&[
                header(),
                record(
                    op::METADATA,
                    &[string("spacegrains"), 9u32.to_le_bytes().to_vec(), string("k"), vec![9, 0, 0, 0]]
                        .concat(),
                ),
            ]),
            "metadata record: metadata declares 9 bytes, 0 left",
        ),
        (
            "zero-length-header",
            file(&[record(op::HEADER, &[])]),
            "header record: profile needs 4 bytes, 0 left",
        ),
        (
            "zero-length-chunk",
            file(&[header(), record(op::CHUNK, &[])]),
            "chunk record: message_start_time needs 8 bytes",
        ),
        (
            "zero-length-message",
            file(&[header(), schema(1), channel(1, 1), message(1, 5), record(op::MESSAGE, &[])]),
            "stopped after 1 messages",
        ),
        (
            "chunk-unpacks-to-4gib",
            file(&[header(), chunk(4 << 30, 0, "zstd", &zstd_small)]),
            "uncompressed_size 4294967296 bytes is over the reader's limit",
        ),
        (
            "chunk-unpacks-to-500mib",
            file(&[header(), chunk(500 * MIB, 0, "zstd", &zstd_small)]),
            "the zstd data ends after",
        ),
        (
            "chunk-compressed-size-beyond-record",
            {
                let mut c = chunk(good_records.len() as u64, 0, "", &good_records);
                let at = 9 + 8 + 8 + 8 + 4 + 4; // opcode, length, times, size, crc, compression ""
                c[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
                file(&[header(), c])
            },
            "records (compressed_size) declares 18446744073709551615 bytes",
        ),
        (
            "chunk-compression-string-4gib",
            {
                let mut c = chunk(good_records.len() as u64, 0, "", &good_records);
                let at = 9 + 8 + 8 + 8 + 4;
                c[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
                file(&[header(), c])
            },
            "chunk record: compression declares 4294967295 bytes",
        ),
        (
            "record-in-chunk-beyond-chunk",
            {
                let inner = record_claiming(op::MESSAGE, 1 << 40, &[0; 30]);
                file(&[header(), chunk(inner.len() as u64, 0, "", &inner)])
            },
            "declares 1099511627776 bytes, 30 left in the chunk",
        ),
        (
            "chunk-lz4",
            file(&[header(), chunk(good_records.len() as u64, 0, "lz4", &good_records)]),
            "compression \"lz4\" is not supported",
        ),
        (
            "chunk-crc-wrong",
            file(&[header(), chunk(good_records.len() as u64, 0x1234_5678, "", &good_records)]),
            "the chunk says 0x12345678",
        ),
    ]
}

#[test]
fn crafted_lengths_are_reported_not_allocated() {
    // In-process first: the reason is the one expected, the walk ends with a report.
    for (name, bytes, reason) in crafted() {
        let r = replay::read_mcap(std::path::Path::new(name), &bytes, |_| Ok(Flow::Continue)).unwrap();
        let t = r.truncated.unwrap_or_else(|| panic!("{name}: no damage reported"));
        let shown = t.to_string();
        assert!(reason == "damaged" || shown.contains(reason), "{name}: {shown}");
    }
    // Then the command, under a 3 GB address-space limit, measured.
    for (name, bytes, reason) in crafted() {
        let path = temp_path(&format!("crafted-{name}.mcap"));
        std::fs::write(&path, &bytes).unwrap();
        let out = temp_path(&format!("crafted-{name}-copy.mcap"));
        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg(r#"ulimit -v 3000000 && exec "$0" replay "$1" --fast --to-mcap "$2""#)
            .arg(BRIDGE)
            .arg(&path)
            .arg(&out);
        let run = run_measured(cmd, &format!("crafted-{name}"));
        eprintln!(
            "{name} ({} bytes): {:?}, peak RSS {} KiB: {}",
            bytes.len(),
            run.code,
            run.peak_rss_kib,
            run.stderr.trim()
        );
        assert_eq!(run.code, Some(4), "{name}: {run:?}");
        assert!(!run.stderr.contains("panicked"), "{name}: {}", run.stderr);
        assert!(run.stderr.contains("damaged recording"), "{name}: {}", run.stderr);
        assert!(reason == "damaged" || run.stderr.contains(reason), "{name}: {}", run.stderr);
        assert!(run.peak_rss_kib < PEAK_LIMIT_KIB, "{name}: peak RSS {} KiB", run.peak_rss_kib);
        // What was readable was copied into a valid file.
        let copied = std::fs::read(&out).unwrap();
        assert!(mcap::Summary::read(&copied).is_ok(), "{name}: the copy is not a valid MCAP file");
    }
}

/// The same files, each cut at every length: never a panic, an error only for what is no
/// MCAP file at all.
#[test]
fn crafted_files_cut_anywhere_are_handled() {
    for (name, bytes, _) in crafted() {
        for len in 0..bytes.len() {
            match replay::read_mcap(std::path::Path::new(name), &bytes[..len], |_| Ok(Flow::Continue)) {
                Ok(r) => assert!(len >= 8 && r.truncated.is_some(), "{name} cut at {len}: {r:?}"),
                Err(e) => assert!(len < 8, "{name} cut at {len}: {e}"),
            }
        }
    }
}
