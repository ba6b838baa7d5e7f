//! In-process MCAP recorder in the rosbag2 convention (ICD, "Recordings (MCAP)").
//!
//! The file is what `ros2 bag record -s mcap` (Jazzy) writes: header profile `ros2`, one schema
//! per ROS type (`pkg/msg/Type`, encoding `ros2msg`, rosbag2's concatenated definition text), one
//! channel per topic (message encoding `cdr`, metadata `offered_qos_profiles` and
//! `topic_type_hash`), messages in zstd-compressed chunks with message indexes, and a summary
//! (schemas, channels, statistics, chunk and metadata indexes) at the end.
//!
//! The recorder is generic: it takes type names, definition texts, QoS YAML, hashes and
//! already-serialised CDR payloads as strings and bytes, so it depends on no message crate.
//!
//! # Memory
//!
//! The output is seekable, so the MCAP writer streams each chunk through the zstd encoder into
//! the file and seeks back to patch the chunk header when the chunk closes; no chunk is kept
//! whole in memory. What the writer holds is the zstd context, a write buffer, the open chunk's
//! message index (16 bytes per message) and, for the summary written at the end, one chunk index
//! per closed chunk (about 100 bytes plus 16 per channel present in the chunk). Memory is
//! therefore bounded by the chunk size, plus a slow growth of roughly 0.1 % of the uncompressed
//! data with the default 1 MiB chunks (the test `bounded_memory` measures the whole).
//!
//! # Crash safety
//!
//! A chunk is complete on disk (header patched, data written through to the operating system)
//! the moment the writer starts the next one, so a recording cut off by `SIGKILL` or a power
//! cut is readable with a streaming (linear) reader up to its last complete chunk; only the
//! summary is missing. A chunk also closes once it has been open for
//! [`RecorderOptions::max_chunk_wall`] of wall time (1 s by default), so a crash loses at most
//! that much at any data rate; [`McapRecorder::flush`] closes the open chunk on demand.
//! Dropping a recorder without [`finish`](McapRecorder::finish) still tries to finish it.
//!
//! Closing chunks by wall time makes the chunk boundaries, and so the file's bytes, depend on
//! how fast the writer runs; the messages do not. `max_chunk_wall: None` closes chunks by size
//! only, for files that are byte-identical between runs.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use mcap::{McapError, WriteOptions, Writer};

use crate::error::RecordError;

/// MCAP header profile written by rosbag2.
pub const PROFILE: &str = "ros2";
/// Schema encoding of rosbag2's concatenated `.msg` definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// Message encoding of ROS 2 payloads (with their 4-byte encapsulation header).
pub const MESSAGE_ENCODING: &str = "cdr";
/// Channel metadata key holding the publishers' QoS profiles as YAML (rosbag2).
pub const QOS_METADATA_KEY: &str = "offered_qos_profiles";
/// Channel metadata key holding the topic type's RIHS01 hash (rosbag2, Jazzy and later).
pub const TYPE_HASH_METADATA_KEY: &str = "topic_type_hash";
/// Name of the MCAP metadata record with the run's description (protocol, seed, engine, ...).
pub const TWIN_METADATA_NAME: &str = "spacegrains";

/// Size of the buffer between the MCAP writer and the file.
const FILE_BUFFER_BYTES: usize = 256 * 1024;

/// How a recording is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Target uncompressed chunk size in bytes: a chunk closes once it is larger. Bigger chunks
    /// compress better and index less; smaller ones lose less on a crash.
    pub chunk_size_bytes: u64,
    /// zstd compression level (1 fastest ... 19; 0 means zstd's default, 3).
    pub zstd_level: u32,
    /// zstd worker threads: 0 compresses on the calling thread (no extra threads, the default).
    pub compression_threads: u32,
    /// Free-form name of the writing library, stored in the MCAP header.
    pub library: String,
    /// Call `fsync` on the file in [`McapRecorder::finish`].
    pub sync_on_finish: bool,
    /// Longest wall time a chunk stays open: the next message after it closes the chunk and
    /// hands the file to the operating system, so a crash loses at most this much. `None`:
    /// chunks close by size only (the file's bytes then do not depend on the writer's speed).
    pub max_chunk_wall: Option<Duration>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size_bytes: WriteOptions::DEFAULT_CHUNK_SIZE,
            zstd_level: 3,
            compression_threads: 0,
            library: format!(
                "spacegrains-bridge/{}; {}",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ),
            sync_on_finish: true,
            max_chunk_wall: Some(Duration::from_secs(1)),
        }
    }
}

/// The most channels one recording can hold: MCAP channel ids are u16, the mcap writer numbers
/// them from 1 and cannot issue 65 535 (it overflows on the id after it). The same holds for
/// schemas. Refused with [`RecordError::TooManyChannels`], never a panic.
pub const MAX_CHANNELS: usize = u16::MAX as usize - 1;

/// A channel (topic) of one [`McapRecorder`], returned by [`McapRecorder::add_channel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ChannelId(u16);

impl ChannelId {
    /// The MCAP channel id as written in the file.
    pub fn mcap_id(self) -> u16 {
        self.0
    }
}

impl fmt::Display for ChannelId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Per-topic figures of a finished recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSummary {
    /// The ROS topic name.
    pub topic: String,
    /// The ROS type name, e.g. `sensor_msgs/msg/Imu`.
    pub schema_name: String,
    /// Messages written on this topic.
    pub messages: u64,
    /// Payload bytes (CDR, header included) written on this topic.
    pub payload_bytes: u64,
}

/// Figures of a finished recording, returned by [`McapRecorder::finish`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    /// The file written.
    pub path: PathBuf,
    /// One entry per channel, in the order the channels were added.
    pub topics: Vec<TopicSummary>,
    /// Messages written on all topics.
    pub message_count: u64,
    /// Payload bytes written on all topics.
    pub payload_bytes: u64,
    /// Size of the finished file in bytes.
    pub file_bytes: u64,
    /// Chunks in the file.
    pub chunk_count: u32,
    /// Metadata records in the file.
    pub metadata_count: u32,
    /// Earliest message log time (ns), 0 without messages.
    pub message_start_time_ns: u64,
    /// Latest message log time (ns), 0 without messages.
    pub message_end_time_ns: u64,
}

impl RecordingSummary {
    /// The figures of one topic, if it was recorded.
    pub fn topic(&self, topic: &str) -> Option<&TopicSummary> {
        self.topics.iter().find(|t| t.topic == topic)
    }
}

/// What the recorder remembers about a channel.
#[derive(Debug)]
struct ChannelState {
    topic: String,
    schema_name: String,
    qos_yaml: String,
    type_hash: String,
    next_sequence: u32,
    messages: u64,
    payload_bytes: u64,
}

/// Records ROS 2 messages into an MCAP file in the rosbag2 convention.
///
/// ```no_run
/// use bridge::record::{McapRecorder, RecorderOptions};
/// # fn main() -> Result<(), bridge::RecordError> {
/// let mut rec = McapRecorder::create("run.mcap", RecorderOptions::default())?;
/// let chatter = rec.add_channel(
///     "/chatter",
///     "std_msgs/msg/String",
///     "string data\n",
///     "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n",
///     "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
/// )?;
/// rec.write(chatter, 1_000, 1_000, &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0])?;
/// let summary = rec.finish()?;
/// assert_eq!(summary.message_count, 1);
/// # Ok(()) }
/// ```
pub struct McapRecorder {
    path: PathBuf,
    options: RecorderOptions,
    /// `None` once finished or given up.
    writer: Option<Writer<BufWriter<File>>>,
    /// Set by the first I/O error: the MCAP writer's state is then unknown, so nothing more is
    /// written and the file is left as it is (readable up to its last complete chunk).
    stopped: bool,
    /// Schema name → (MCAP schema id, definition text).
    schemas: HashMap<String, (u16, String)>,
    /// Indexed by `mcap id - 1`.
    channels: Vec<ChannelState>,
    topics: HashMap<String, ChannelId>,
    metadata_count: u32,
    /// When the open chunk was last closed (or the file created).
    last_close: Instant,
}

impl fmt::Debug for McapRecorder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("McapRecorder")
            .field("path", &self.path)
            .field("options", &self.options)
            .field("open", &self.writer.is_some())
            .field("stopped", &self.stopped)
            .field("channels", &self.channels.len())
            .finish_non_exhaustive()
    }
}

impl McapRecorder {
    /// Creates (or truncates) the file at `path` and writes the MCAP header.
    ///
    /// Fails with [`RecordError::Create`] if the file cannot be created.
    pub fn create(path: impl AsRef<Path>, options: RecorderOptions) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let file =
            File::create(&path).map_err(|source| RecordError::Create { path: path.clone(), source })?;
        let write_options = WriteOptions::new()
            .profile(PROFILE)
            .library(options.library.clone())
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            .compression_threads(options.compression_threads)
            .chunk_size(Some(options.chunk_size_bytes.max(1)))
            .use_chunks(true);
        let buffered = BufWriter::with_capacity(FILE_BUFFER_BYTES, file);
        let writer = Writer::with_options(buffered, write_options).map_err(|e| match e {
            McapError::Io(source) => RecordError::Create { path: path.clone(), source },
            other => RecordError::Mcap { path: path.clone(), message: other.to_string() },
        })?;
        Ok(Self {
            path,
            options,
            writer: Some(writer),
            stopped: false,
            schemas: HashMap::new(),
            channels: Vec::new(),
            topics: HashMap::new(),
            metadata_count: 0,
            last_close: Instant::now(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds a topic and returns its channel.
    ///
    /// * `topic`: the ROS name, e.g. `/spacegrains/piston/bottom/accel`.
    /// * `schema_name`: the ROS type, e.g. `sensor_msgs/msg/Imu`; schemas are stored once per
    ///   name (a second, different `schema_text` for the same name is an error).
    /// * `schema_text`: rosbag2's concatenated `.msg` definition (encoding `ros2msg`).
    /// * `offered_qos_profiles_yaml`: the publishers' QoS as rosbag2 writes it.
    /// * `topic_type_hash`: the type's `RIHS01_<64 hex>` hash.
    ///
    /// Adding the same topic again with identical arguments returns the same channel; with
    /// different ones it is a [`RecordError::TopicConflict`].
    pub fn add_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_text: &str,
        offered_qos_profiles_yaml: &str,
        topic_type_hash: &str,
    ) -> Result<ChannelId, RecordError> {
        validate_topic(topic)?;
        validate_schema_name(schema_name)?;
        validate_type_hash(topic_type_hash)?;
        if offered_qos_profiles_yaml.trim().is_empty() {
            return Err(invalid(
                "offered_qos_profiles",
                offered_qos_profiles_yaml,
                "the publishers' QoS profiles as YAML, not empty",
            ));
        }

        if let Some(&id) = self.topics.get(topic) {
            let state = self.channel(id)?;
            let same = state.schema_name == schema_name
                && state.qos_yaml == offered_qos_profiles_yaml
                && state.type_hash == topic_type_hash
                && self.schemas.get(schema_name).is_some_and(|(_, text)| text == schema_text);
            return if same { Ok(id) } else { Err(RecordError::TopicConflict { topic: topic.to_owned() }) };
        }
        if let Some((_, text)) = self.schemas.get(schema_name) {
            if text != schema_text {
                return Err(RecordError::SchemaConflict { name: schema_name.to_owned() });
            }
        }
        if self.channels.len() >= MAX_CHANNELS {
            return Err(RecordError::TooManyChannels);
        }

        let schema_id = match self.schemas.get(schema_name) {
            Some(&(id, _)) => id,
            None => {
                let id =
                    self.with_writer(|w| w.add_schema(schema_name, SCHEMA_ENCODING, schema_text.as_bytes()))?;
                self.schemas.insert(schema_name.to_owned(), (id, schema_text.to_owned()));
                id
            }
        };

        let metadata = BTreeMap::from([
            (QOS_METADATA_KEY.to_owned(), offered_qos_profiles_yaml.to_owned()),
            (TYPE_HASH_METADATA_KEY.to_owned(), topic_type_hash.to_owned()),
        ]);
        let mcap_id = self.with_writer(|w| w.add_channel(schema_id, topic, MESSAGE_ENCODING, &metadata))?;
        // The writer numbers channels 1, 2, ... in the order added; the table relies on it.
        let expected = self.channels.len() + 1;
        if usize::from(mcap_id) != expected {
            return Err(RecordError::Mcap {
                path: self.path.clone(),
                message: format!("writer issued channel id {mcap_id}, expected {expected}"),
            });
        }
        let id = ChannelId(mcap_id);
        self.channels.push(ChannelState {
            topic: topic.to_owned(),
            schema_name: schema_name.to_owned(),
            qos_yaml: offered_qos_profiles_yaml.to_owned(),
            type_hash: topic_type_hash.to_owned(),
            next_sequence: 1,
            messages: 0,
            payload_bytes: 0,
        });
        self.topics.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// Writes one message.
    ///
    /// `cdr` is the serialised message including its 4-byte encapsulation header
    /// (`00 01 00 00` for little-endian CDR). `log_time_ns` is when it was recorded,
    /// `publish_time_ns` when it was published (for the twin both are the simulated time).
    /// Sequence numbers are assigned per channel, from 1. Log times should not go back on a
    /// topic (`scripts/oracles/check_mcap.py` checks it); the recorder does not enforce it.
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), RecordError> {
        validate_cdr(cdr)?;
        let sequence = self.channel(channel)?.next_sequence;
        let header = MessageHeader {
            channel_id: channel.0,
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.with_writer(|w| w.write_to_known_channel(&header, cdr))?;
        let state = self.channel_mut(channel)?;
        state.next_sequence = state.next_sequence.wrapping_add(1);
        state.messages += 1;
        state.payload_bytes += cdr.len() as u64;
        if self.options.max_chunk_wall.is_some_and(|d| self.last_close.elapsed() >= d) {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes a named MCAP metadata record (the twin writes one named
    /// [`TWIN_METADATA_NAME`]). The open chunk is closed first.
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        if name.is_empty() {
            return Err(invalid("metadata name", name, "a non-empty name"));
        }
        let record = Metadata { name: name.to_owned(), metadata };
        self.with_writer(|w| w.write_metadata(&record))?;
        self.metadata_count += 1;
        Ok(())
    }

    /// Closes the open chunk and hands everything written so far to the operating system, so
    /// that it survives a crash of this process.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.last_close = Instant::now();
        self.with_writer(|w| w.flush())
    }

    /// Messages written so far on `channel`.
    pub fn message_count(&self, channel: ChannelId) -> Result<u64, RecordError> {
        Ok(self.channel(channel)?.messages)
    }

    /// Closes the last chunk, writes the summary and footer, flushes (and, if asked, syncs) the
    /// file, and returns the recording's figures.
    pub fn finish(mut self) -> Result<RecordingSummary, RecordError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<RecordingSummary, RecordError> {
        if self.stopped {
            self.abandon();
            return Err(RecordError::Stopped { path: self.path.clone() });
        }
        let Some(mut writer) = self.writer.take() else {
            return Err(RecordError::Stopped { path: self.path.clone() });
        };
        let summary = match writer.finish() {
            Ok(summary) => summary,
            Err(e) => {
                self.stopped = true;
                // Hand the stream back without further writes; its drop flushes what it can.
                drop(writer.into_inner());
                return Err(self.map_error(e));
            }
        };
        let file = writer.into_inner().into_inner().map_err(|e| self.io_error(e.into_error()))?;
        if self.options.sync_on_finish {
            file.sync_all().map_err(|e| self.io_error(e))?;
        }
        let file_bytes = file.metadata().map_err(|e| self.io_error(e))?.len();

        let stats = summary.stats.unwrap_or_default();
        let topics: Vec<TopicSummary> = self
            .channels
            .iter()
            .map(|c| TopicSummary {
                topic: c.topic.clone(),
                schema_name: c.schema_name.clone(),
                messages: c.messages,
                payload_bytes: c.payload_bytes,
            })
            .collect();
        Ok(RecordingSummary {
            path: self.path.clone(),
            message_count: topics.iter().map(|t| t.messages).sum(),
            payload_bytes: topics.iter().map(|t| t.payload_bytes).sum(),
            topics,
            file_bytes,
            chunk_count: stats.chunk_count,
            metadata_count: self.metadata_count,
            message_start_time_ns: stats.message_start_time,
            message_end_time_ns: stats.message_end_time,
        })
    }

    /// Gives the file up as it is, writing nothing more (after an I/O error).
    fn abandon(&mut self) {
        if let Some(writer) = self.writer.take() {
            drop(writer.into_inner());
        }
    }

    /// Runs `f` on the open writer, turning its errors into [`RecordError`]s and stopping the
    /// recorder on I/O errors.
    fn with_writer<T>(
        &mut self,
        f: impl FnOnce(&mut Writer<BufWriter<File>>) -> Result<T, McapError>,
    ) -> Result<T, RecordError> {
        if self.stopped {
            return Err(RecordError::Stopped { path: self.path.clone() });
        }
        let Some(writer) = self.writer.as_mut() else {
            return Err(RecordError::Stopped { path: self.path.clone() });
        };
        f(writer).map_err(|e| {
            if matches!(e, McapError::Io(_) | McapError::AttemptedWriteAfterFailure) {
                self.stopped = true;
            }
            self.map_error(e)
        })
    }

    fn map_error(&self, e: McapError) -> RecordError {
        match e {
            McapError::Io(source) => self.io_error(source),
            McapError::AttemptedWriteAfterFailure => RecordError::Stopped { path: self.path.clone() },
            McapError::TooManyChannels => RecordError::TooManyChannels,
            McapError::ConflictingSchemas(name) => RecordError::SchemaConflict { name },
            other => RecordError::Mcap { path: self.path.clone(), message: other.to_string() },
        }
    }

    fn io_error(&self, source: io::Error) -> RecordError {
        RecordError::Io { path: self.path.clone(), source }
    }

    fn channel(&self, id: ChannelId) -> Result<&ChannelState, RecordError> {
        usize::from(id.0)
            .checked_sub(1)
            .and_then(|i| self.channels.get(i))
            .ok_or(RecordError::UnknownChannel { id: id.0 })
    }

    fn channel_mut(&mut self, id: ChannelId) -> Result<&mut ChannelState, RecordError> {
        usize::from(id.0)
            .checked_sub(1)
            .and_then(|i| self.channels.get_mut(i))
            .ok_or(RecordError::UnknownChannel { id: id.0 })
    }
}

impl Drop for McapRecorder {
    /// Tries to finish the recording; an error is reported on stderr (a destructor cannot return
    /// it). A recorder stopped by an I/O error, which was returned then, is let go silently.
    /// Chunks closed before stay readable either way.
    fn drop(&mut self) {
        if self.writer.is_none() {
            return;
        }
        if self.stopped {
            // The I/O error was already returned to the caller once; just let the file go.
            self.abandon();
            return;
        }
        if let Err(e) = self.finish_inner() {
            eprintln!("bridge: recording dropped without finish() and could not be finished: {e}");
        }
    }
}

fn invalid(what: &'static str, value: &str, reason: &'static str) -> RecordError {
    RecordError::Invalid { what, value: value.chars().take(120).collect(), reason }
}

/// ROS 2 topic names: absolute, segments of `[A-Za-z0-9_]`, not starting with a digit.
fn validate_topic(topic: &str) -> Result<(), RecordError> {
    const REASON: &str = "an absolute ROS name: '/' then segments of [A-Za-z0-9_] separated by '/'";
    let Some(rest) = topic.strip_prefix('/') else {
        return Err(invalid("topic", topic, REASON));
    };
    let ok = !rest.is_empty()
        && rest.split('/').all(|segment| {
            !segment.is_empty()
                && !segment.starts_with(|c: char| c.is_ascii_digit())
                && segment.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        });
    if ok {
        Ok(())
    } else {
        Err(invalid("topic", topic, REASON))
    }
}

/// `pkg/msg/Type` (also `srv` and `action` for the types those generate).
fn validate_schema_name(name: &str) -> Result<(), RecordError> {
    const REASON: &str = "a ROS type name such as sensor_msgs/msg/Imu";
    let parts: Vec<&str> = name.split('/').collect();
    let ident = |s: &str| {
        !s.is_empty()
            && s.starts_with(|c: char| c.is_ascii_alphabetic())
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    match parts.as_slice() {
        [pkg, kind, ty] if ident(pkg) && ["msg", "srv", "action"].contains(kind) && ident(ty) => Ok(()),
        _ => Err(invalid("schema name", name, REASON)),
    }
}

/// `RIHS01_` and 64 lowercase hex digits (REP 2011).
fn validate_type_hash(hash: &str) -> Result<(), RecordError> {
    let ok = hash.strip_prefix("RIHS01_").is_some_and(|hex| {
        hex.len() == 64 && hex.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    });
    if ok {
        Ok(())
    } else {
        Err(invalid("type hash", hash, "RIHS01_ followed by 64 lowercase hex digits"))
    }
}

/// A CDR payload starts with its encapsulation header: `00 kk oo oo`, kind `kk` ≤ 0x0b
/// (plain, parameter-list, XCDR2; big- or little-endian).
fn validate_cdr(cdr: &[u8]) -> Result<(), RecordError> {
    match cdr {
        [0, kind, _, _, ..] if *kind <= 0x0b => Ok(()),
        _ => {
            let shown: Vec<String> = cdr.iter().take(8).map(|b| format!("{b:02x}")).collect();
            Err(RecordError::Invalid {
                what: "CDR payload",
                value: shown.join(" "),
                reason: "serialised message starting with its 4-byte encapsulation header (00 01 00 00)",
            })
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn topic_names() {
        for ok in ["/chatter", "/spacegrains/piston/bottom/accel", "/a_1/b2"] {
            assert!(validate_topic(ok).is_ok(), "{ok}");
        }
        for bad in ["", "/", "chatter", "/a//b", "/a/", "/1a", "/a b", "/a-b"] {
            assert!(validate_topic(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn schema_names() {
        for ok in ["std_msgs/msg/String", "sensor_msgs/msg/Imu", "a/action/B_Feedback"] {
            assert!(validate_schema_name(ok).is_ok(), "{ok}");
        }
        for bad in ["String", "std_msgs/String", "std_msgs/foo/String", "/msg/X", "a/msg/"] {
            assert!(validate_schema_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn type_hashes() {
        let good = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
        assert!(validate_type_hash(good).is_ok());
        assert!(validate_type_hash(&good.to_uppercase()).is_err());
        assert!(validate_type_hash(&good[..good.len() - 1]).is_err());
        assert!(validate_type_hash("").is_err());
        assert!(validate_type_hash(&good.replace("RIHS01", "RIHS02")).is_err());
    }

    #[test]
    fn cdr_headers() {
        assert!(validate_cdr(&[0, 1, 0, 0]).is_ok());
        assert!(validate_cdr(&[0, 0, 0, 0, 1, 2]).is_ok());
        assert!(validate_cdr(&[0, 1, 0]).is_err());
        assert!(validate_cdr(&[]).is_err());
        assert!(validate_cdr(&[1, 0, 0, 0]).is_err());
        let err = validate_cdr(b"hello").unwrap_err().to_string();
        assert!(err.contains("68 65 6c 6c 6f"), "{err}");
    }

    #[test]
    fn default_options_name_the_library() {
        let o = RecorderOptions::default();
        assert!(o.library.starts_with("spacegrains-bridge/"));
        assert!(o.library.contains("mcap-rust/"));
        assert_eq!(o.chunk_size_bytes, 1024 * 1024);
    }
}
