//! The recorder's file, read back with the mcap crate: rosbag2 convention, summary, indexes,
//! deduplicated schemas, sequence numbers, metadata; and its failures.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::io::ErrorKind;

use bridge::record::{
    McapRecorder, RecorderOptions, MESSAGE_ENCODING, PROFILE, QOS_METADATA_KEY, SCHEMA_ENCODING,
    TWIN_METADATA_NAME, TYPE_HASH_METADATA_KEY,
};
use bridge::RecordError;
use common::*;
use mcap::records::Record;

fn small_chunks() -> RecorderOptions {
    RecorderOptions { chunk_size_bytes: 4 * 1024, sync_on_finish: false, ..RecorderOptions::default() }
}

#[test]
fn file_follows_the_rosbag2_convention_and_reads_back() {
    let path = temp_path("roundtrip.mcap");
    let mut rec = McapRecorder::create(&path, small_chunks()).unwrap();
    let chatter = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    let echo =
        rec.add_channel("/spacegrains/echo", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    assert_ne!(chatter, echo);
    // Same topic, same everything: same channel.
    let again = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    assert_eq!(again, chatter);

    let meta = BTreeMap::from([
        ("protocol".to_owned(), "vibration-sweep".to_owned()),
        ("seed".to_owned(), "42".to_owned()),
    ]);
    rec.write_metadata(TWIN_METADATA_NAME, meta.clone()).unwrap();

    for i in 0..1000u64 {
        rec.write(chatter, i * 1_000_000, i * 1_000_000 + 7, &string_cdr(&format!("hello {i}"))).unwrap();
        if i % 2 == 0 {
            rec.write(echo, i * 1_000_000, i * 1_000_000, &string_cdr("echo")).unwrap();
        }
    }
    assert_eq!(rec.message_count(chatter).unwrap(), 1000);
    let summary = rec.finish().unwrap();

    assert_eq!(summary.message_count, 1500);
    assert_eq!(summary.topic("/chatter").unwrap().messages, 1000);
    assert_eq!(summary.topic("/spacegrains/echo").unwrap().messages, 500);
    assert_eq!(summary.topic("/spacegrains/echo").unwrap().payload_bytes, 500 * 13);
    assert!(summary.chunk_count > 3, "chunks: {}", summary.chunk_count);
    assert_eq!(summary.metadata_count, 1);
    assert_eq!(summary.message_start_time_ns, 0);
    assert_eq!(summary.message_end_time_ns, 999_000_000);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(summary.file_bytes, bytes.len() as u64);

    // Header.
    let first = mcap::read::LinearReader::new(&bytes).unwrap().next().unwrap().unwrap();
    match first {
        Record::Header(h) => {
            assert_eq!(h.profile, PROFILE);
            assert!(h.library.starts_with("spacegrains-bridge/"), "{}", h.library);
        }
        other => panic!("first record is {other:?}"),
    }

    // Summary: one schema for both topics, channels with rosbag2 metadata, zstd chunks indexed.
    let mcap_summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(mcap_summary.schemas.len(), 1);
    let schema = mcap_summary.schemas.values().next().unwrap();
    assert_eq!(schema.name, STRING_TYPE);
    assert_eq!(schema.encoding, SCHEMA_ENCODING);
    assert_eq!(&schema.data[..], STRING_SCHEMA.as_bytes());
    assert_eq!(mcap_summary.channels.len(), 2);
    for channel in mcap_summary.channels.values() {
        assert_eq!(channel.message_encoding, MESSAGE_ENCODING);
        assert_eq!(channel.schema.as_ref().unwrap().id, schema.id);
        assert_eq!(channel.metadata[QOS_METADATA_KEY], QOS_YAML);
        assert_eq!(channel.metadata[TYPE_HASH_METADATA_KEY], STRING_HASH);
    }
    let stats = mcap_summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, 1500);
    assert_eq!(stats.chunk_count as usize, mcap_summary.chunk_indexes.len());
    assert!(mcap_summary.chunk_indexes.iter().all(|c| c.compression == "zstd"));
    // Every chunk but the first (schemas and channels only: write_metadata closed it) has
    // message indexes for its messages.
    let (first_chunk, message_chunks) = mcap_summary.chunk_indexes.split_first().unwrap();
    assert!(first_chunk.message_index_offsets.is_empty());
    assert!(message_chunks.iter().all(|c| !c.message_index_offsets.is_empty()));
    assert_eq!(mcap_summary.metadata_indexes.len(), 1);
    let read_meta = mcap::read::metadata(&bytes, &mcap_summary.metadata_indexes[0]).unwrap();
    assert_eq!(read_meta.name, TWIN_METADATA_NAME);
    assert_eq!(read_meta.metadata, meta);

    // Every message, in file order: payload, times and per-channel sequence numbers.
    let mut seen: BTreeMap<String, u32> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let seq = seen.entry(message.channel.topic.clone()).or_insert(0);
        *seq += 1;
        assert_eq!(message.sequence, *seq, "{}", message.channel.topic);
        let text = decode_string_cdr(&message.data).unwrap();
        if message.channel.topic == "/chatter" {
            let i = u64::from(message.sequence - 1);
            assert_eq!(text, format!("hello {i}"));
            assert_eq!(message.log_time, i * 1_000_000);
            assert_eq!(message.publish_time, i * 1_000_000 + 7);
        } else {
            assert_eq!(text, "echo");
        }
    }
    assert_eq!(seen["/chatter"], 1000);
    assert_eq!(seen["/spacegrains/echo"], 500);
}

#[test]
fn create_fails_clearly_when_the_directory_is_missing() {
    let path = temp_path("no/such/dir/x.mcap");
    let err = McapRecorder::create(&path, RecorderOptions::default()).unwrap_err();
    assert!(matches!(&err, RecordError::Create { source, .. } if source.kind() == ErrorKind::NotFound));
    assert!(err.to_string().contains("no/such/dir/x.mcap"), "{err}");
}

#[test]
fn conflicts_and_bad_arguments_are_errors() {
    let path = temp_path("conflicts.mcap");
    let mut rec = McapRecorder::create(&path, small_chunks()).unwrap();
    let ch = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    let imu_hash = "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b";
    assert!(matches!(
        rec.add_channel("/chatter", "sensor_msgs/msg/Imu", "x\n", QOS_YAML, imu_hash),
        Err(RecordError::TopicConflict { .. })
    ));
    assert!(matches!(
        rec.add_channel("/other", STRING_TYPE, "string text\n", QOS_YAML, STRING_HASH),
        Err(RecordError::SchemaConflict { .. })
    ));
    for (topic, ty, hash) in [
        ("chatter", STRING_TYPE, STRING_HASH),
        ("/ok", "String", STRING_HASH),
        ("/ok", STRING_TYPE, "RIHS01_abc"),
    ] {
        assert!(matches!(
            rec.add_channel(topic, ty, STRING_SCHEMA, QOS_YAML, hash),
            Err(RecordError::Invalid { .. })
        ));
    }
    assert!(matches!(
        rec.add_channel("/ok", STRING_TYPE, STRING_SCHEMA, "  ", STRING_HASH),
        Err(RecordError::Invalid { .. })
    ));
    assert!(matches!(rec.write(ch, 0, 0, b"no"), Err(RecordError::Invalid { .. })));

    // A channel id from another recorder is refused, not written under a wrong topic.
    let mut other = McapRecorder::create(temp_path("conflicts-2.mcap"), small_chunks()).unwrap();
    other.add_channel("/a", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    let foreign = other.add_channel("/b", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    assert!(matches!(rec.write(foreign, 0, 0, &string_cdr("x")), Err(RecordError::UnknownChannel { id: 2 })));
    // After these refusals the recorder still works.
    rec.write(ch, 1, 1, &string_cdr("fine")).unwrap();
    assert_eq!(rec.finish().unwrap().message_count, 1);
    other.finish().unwrap();
}

#[test]
fn drop_without_finish_finishes_the_file() {
    let path = temp_path("dropped.mcap");
    {
        let mut rec = McapRecorder::create(&path, small_chunks()).unwrap();
        let ch = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
        for i in 0..300u64 {
            rec.write(ch, i, i, &string_cdr("dropped")).unwrap();
        }
    }
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.stats.unwrap().message_count, 300);
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 300);
}

#[test]
fn disk_full_is_an_error_not_a_panic() {
    let dev_full = std::path::Path::new("/dev/full");
    if !dev_full.exists() {
        eprintln!("SKIPPED: /dev/full is not available on this system");
        return;
    }
    // The header fits the write buffer, so creating succeeds; the first chunk's start flushes
    // it (the writer asks for the stream position) and every write then fails with ENOSPC.
    let mut rec = McapRecorder::create(dev_full, small_chunks()).unwrap();
    let payload = string_cdr(&"x".repeat(1000));
    let mut written = 0u64;
    let mut record = || -> Result<(), RecordError> {
        let ch = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH)?;
        for i in 0..10_000u64 {
            rec.write(ch, i, i, &payload)?;
            written += 1;
        }
        Ok(())
    };
    let err = record().expect_err("writing 10 MB to /dev/full never failed");
    match &err {
        RecordError::Io { source, .. } => assert_eq!(source.kind(), ErrorKind::StorageFull),
        other => panic!("expected an I/O error, got {other:?}"),
    }
    assert!(err.to_string().contains("/dev/full"), "{err}");
    eprintln!("first error after {written} messages: {err}");

    // Every later call is refused with Stopped; finishing reports it too; nothing panics.
    assert!(matches!(
        rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH),
        Err(RecordError::Stopped { .. })
    ));
    assert!(matches!(rec.write_metadata("spacegrains", BTreeMap::new()), Err(RecordError::Stopped { .. })));
    assert!(matches!(rec.flush(), Err(RecordError::Stopped { .. })));
    assert!(matches!(rec.finish(), Err(RecordError::Stopped { .. })));

    // Dropping a stopped recorder without finish() does not panic either.
    let mut rec = McapRecorder::create(dev_full, small_chunks()).unwrap();
    assert!(rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).is_err());
    drop(rec);

    // Nor does dropping one whose header never left the write buffer (finish fails in drop).
    drop(McapRecorder::create(dev_full, small_chunks()).unwrap());
}

#[test]
fn the_channel_after_the_last_the_writer_can_number_is_refused_not_a_panic() {
    let path = temp_path("max-channels.mcap");
    let mut rec = McapRecorder::create(&path, small_chunks()).unwrap();
    for i in 0..bridge::record::MAX_CHANNELS {
        rec.add_channel(&format!("/t{i}"), STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    }
    // The 65 535th: the mcap writer would overflow numbering it (a panic before the check).
    let e = rec.add_channel("/one_more", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap_err();
    assert!(matches!(e, RecordError::TooManyChannels), "{e}");
    assert!(e.to_string().contains("at most 65534"), "{e}");
    // The recording is still good: a message on the last channel, finished, read back.
    let last = rec.add_channel("/t65533", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    assert_eq!(last.mcap_id(), 65534);
    rec.write(last, 1, 1, &string_cdr("x")).unwrap();
    let summary = rec.finish().unwrap();
    assert_eq!(summary.message_count, 1);
    let channels = testkit::recording::summary(&std::fs::read(&path).unwrap()).channels.len();
    assert_eq!(channels, bridge::record::MAX_CHANNELS);
}
