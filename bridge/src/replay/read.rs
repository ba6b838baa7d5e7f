//! Reading a recording as a stream, in file order, with every length checked.
//!
//! The `mcap` crate's sans-IO [`LinearReader`] frames the file (magic, each top-level record's
//! opcode and length, the data end) and is fed at most [`READ_BLOCK_BYTES`] per call, so what it
//! buffers is one top-level record (at most one chunk) plus one block, whatever the size of the
//! file; a record that claims more bytes than the file has only ever costs the bytes that are
//! there. It hands chunks over whole: this module decompresses them into a buffer that grows with
//! the output actually produced (never to a declared size alone), checks their CRC before any of
//! their records is used, and parses the records a replay needs itself, checking each string,
//! byte array and map length against the bytes left in its record before anything is allocated.
//! (The crate's own parser reserves a string's declared length before reading it, and its chunk
//! reader zero-fills a chunk's declared uncompressed size: a 62-byte file that declares a 4 GiB
//! string made it abort under a 3 GB address-space limit.)

use std::collections::{BTreeMap, HashMap};
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Arc;

use mcap::records::op;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::ReplayError;

/// Largest record or (decompressed) chunk the reader accepts: a corrupt length field must not
/// make it read or allocate without bound.
pub const RECORD_LENGTH_LIMIT_BYTES: usize = 512 * 1024 * 1024;

/// Most bytes handed to the MCAP framing reader per read: what it buffers beyond the record it is
/// assembling.
pub const READ_BLOCK_BYTES: usize = 1024 * 1024;

/// Buffer of the file reader under the framing reader (its small reads: opcodes and lengths).
const FILE_BUFFER_BYTES: usize = 64 * 1024;

/// Smallest step by which a chunk's decompression buffer grows.
const DECOMPRESS_STEP_BYTES: usize = 64 * 1024;

/// A schema of the recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplaySchema {
    /// Schema (type) name, e.g. `sensor_msgs/msg/Imu`.
    pub name: String,
    /// Schema encoding, e.g. `ros2msg`.
    pub encoding: String,
    /// Schema data (for `ros2msg`, the concatenated definition text).
    pub data: Vec<u8>,
}

/// A channel of the recording, with its schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayChannel {
    /// Channel id in the source file.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Its schema; `None` when the channel has none (schema id 0, or one never defined).
    /// Shared by every channel of the same schema: a file that points many channels at one
    /// large schema costs it once.
    pub schema: Option<Arc<ReplaySchema>>,
    /// Message encoding, e.g. `cdr`.
    pub message_encoding: String,
    /// Channel metadata (rosbag2: `offered_qos_profiles`, `topic_type_hash`).
    pub metadata: BTreeMap<String, String>,
}

/// One message of the recording, borrowed from the reader.
#[derive(Debug, Clone, Copy)]
pub struct ReplayMessage<'a> {
    /// Its channel.
    pub channel: &'a ReplayChannel,
    /// Sequence number as recorded.
    pub sequence: u32,
    /// Log time (ns; for the twin, simulated time).
    pub log_time_ns: u64,
    /// Publish time (ns).
    pub publish_time_ns: u64,
    /// Payload as recorded (for ROS 2: CDR with its 4-byte encapsulation header).
    pub data: &'a [u8],
}

/// What [`read_mcap`] hands its callback, in file order.
#[derive(Debug, Clone, Copy)]
pub enum McapEvent<'a> {
    /// The file header.
    Header {
        /// Profile, `ros2` for rosbag2 recordings.
        profile: &'a str,
        /// Writing library.
        library: &'a str,
    },
    /// A channel (with its schema), before its first message.
    Channel(&'a ReplayChannel),
    /// A metadata record (the twin writes one named `spacegrains`).
    Metadata {
        /// Record name.
        name: &'a str,
        /// Key/value pairs.
        values: &'a BTreeMap<String, String>,
    },
    /// A message.
    Message(ReplayMessage<'a>),
}

/// Whether [`read_mcap`] should read on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Read on.
    Continue,
    /// Stop here (e.g. past the end of a window).
    Stop,
}

/// Where reading stopped early because the file is damaged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Truncation {
    /// Messages read before the damage.
    pub after_messages: u64,
    /// Log time of the last message read (ns), if any.
    pub last_log_time_ns: Option<u64>,
    /// What is wrong, as the MCAP framing reader or the record parser found it.
    pub reason: String,
}

impl std::fmt::Display for Truncation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.last_log_time_ns {
            Some(t) => write!(
                f,
                "stopped after {} messages (last log time {:.6} s): {}",
                self.after_messages,
                t as f64 * 1e-9,
                self.reason
            ),
            None => write!(f, "stopped before the first message: {}", self.reason),
        }
    }
}

/// What [`read_mcap`] read.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadReport {
    /// Messages handed to the callback.
    pub messages: u64,
    /// Channels seen.
    pub channels: usize,
    /// Messages skipped because their channel was never defined.
    pub unknown_channel_messages: u64,
    /// Earliest and latest log time seen (ns).
    pub log_time_range_ns: Option<(u64, u64)>,
    /// Set when the file is damaged: how far it could be read.
    pub truncated: Option<Truncation>,
    /// Whether the callback stopped the reading ([`Flow::Stop`]).
    pub stopped_by_caller: bool,
}

/// Reads a whole recording into memory, checking that it is one. For small files and tests:
/// [`read_mcap_file`] and [`super::replay_file`] stream instead.
///
/// # Errors
/// [`ReplayError::Open`], [`ReplayError::Empty`], [`ReplayError::NotMcap`].
pub fn load(path: &Path) -> Result<Vec<u8>, ReplayError> {
    let bytes =
        std::fs::read(path).map_err(|source| ReplayError::Open { path: path.to_path_buf(), source })?;
    check_magic(path, &bytes)?;
    Ok(bytes)
}

/// Checks that `path` can be opened and starts as an MCAP file does (reads its first 8 bytes).
///
/// # Errors
/// [`ReplayError::Open`], [`ReplayError::Read`], [`ReplayError::Empty`], [`ReplayError::NotMcap`].
pub fn check_file(path: &Path) -> Result<(), ReplayError> {
    let mut file = open(path)?;
    read_magic(path, &mut file).map(|_| ())
}

fn open(path: &Path) -> Result<std::fs::File, ReplayError> {
    std::fs::File::open(path).map_err(|source| ReplayError::Open { path: path.to_path_buf(), source })
}

/// The file at `path`, opened for [`read_mcap_from`].
pub(super) fn open_buffered(path: &Path) -> Result<BufReader<std::fs::File>, ReplayError> {
    Ok(BufReader::with_capacity(FILE_BUFFER_BYTES, open(path)?))
}

fn check_magic(path: &Path, bytes: &[u8]) -> Result<(), ReplayError> {
    if bytes.is_empty() {
        return Err(ReplayError::Empty { path: path.to_path_buf() });
    }
    if !bytes.starts_with(mcap::MAGIC) {
        let shown: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
        return Err(ReplayError::NotMcap { path: path.to_path_buf(), first_bytes: shown.join(" ") });
    }
    Ok(())
}

/// Reads the first 8 bytes of `source` (fewer if it is shorter) and checks them.
fn read_magic(path: &Path, source: &mut impl Read) -> Result<[u8; 8], ReplayError> {
    let mut magic = [0u8; 8];
    let mut have = 0;
    while have < magic.len() {
        match read_some(path, source, &mut magic[have..])? {
            0 => break,
            n => have += n,
        }
    }
    check_magic(path, &magic[..have])?;
    Ok(magic)
}

/// One `read`, retried when interrupted by a signal.
fn read_some(path: &Path, source: &mut impl Read, buf: &mut [u8]) -> Result<usize, ReplayError> {
    loop {
        match source.read(buf) {
            Ok(n) => return Ok(n),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(source) => return Err(ReplayError::Read { path: path.to_path_buf(), source }),
        }
    }
}

/// Walks the recording `bytes` (a whole file in memory) as [`read_mcap_from`] does.
///
/// # Errors
/// As [`read_mcap_from`].
pub fn read_mcap(
    path: &Path,
    bytes: &[u8],
    on_event: impl FnMut(McapEvent<'_>) -> Result<Flow, ReplayError>,
) -> Result<ReadReport, ReplayError> {
    read_mcap_from(path, bytes, on_event)
}

/// Walks the recording at `path`, streaming it from the file (see [`read_mcap_from`]).
///
/// # Errors
/// [`ReplayError::Open`] if it cannot be opened, else as [`read_mcap_from`].
pub fn read_mcap_file(
    path: &Path,
    on_event: impl FnMut(McapEvent<'_>) -> Result<Flow, ReplayError>,
) -> Result<ReadReport, ReplayError> {
    read_mcap_from(path, open_buffered(path)?, on_event)
}

/// Walks a recording read from `source` in file order, calling `on_event` for the header, each
/// channel (once, before its first message), each metadata record and each message. Summary
/// records are not read. Memory: one top-level record (at most one chunk, compressed and
/// decompressed) plus [`READ_BLOCK_BYTES`], and the schemas and channels. Errors of the
/// callback are returned as they are; damage to the file ends the walk with
/// [`ReadReport::truncated`] set.
///
/// # Errors
/// [`ReplayError::Empty`] or [`ReplayError::NotMcap`] for a source that is no MCAP file (`path`
/// is only for the message), [`ReplayError::Read`] when reading fails, or the callback's error.
pub fn read_mcap_from(
    path: &Path,
    mut source: impl Read,
    mut on_event: impl FnMut(McapEvent<'_>) -> Result<Flow, ReplayError>,
) -> Result<ReadReport, ReplayError> {
    let magic = read_magic(path, &mut source)?;
    let mut source = magic.as_slice().chain(source);
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_record_length_limit(RECORD_LENGTH_LIMIT_BYTES);
    let mut framing = LinearReader::new_with_options(options);
    let mut chunks = ChunkDecoder::default();
    let mut walk = Walk::default();
    loop {
        let step = match framing.next_event() {
            None => Step::End,
            Some(Err(e)) => Step::Damaged(e.to_string()),
            Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                let buf = framing.insert(need.clamp(1, READ_BLOCK_BYTES));
                let n = read_some(path, &mut source, buf)?;
                framing.notify_read(n);
                continue;
            }
            Some(Ok(LinearReadEvent::Record { opcode: op::CHUNK, data })) => match chunks.records(data) {
                Ok(records) => walk.chunk(records, &mut on_event)?,
                Err(reason) => Step::Damaged(reason),
            },
            Some(Ok(LinearReadEvent::Record { opcode, data })) => walk.record(opcode, data, &mut on_event)?,
        };
        match step {
            Step::Continue => {}
            Step::Stop => {
                walk.report.stopped_by_caller = true;
                break;
            }
            Step::End => break,
            Step::Damaged(reason) => {
                walk.report.truncated = Some(Truncation {
                    after_messages: walk.report.messages,
                    last_log_time_ns: walk.last_log_time_ns,
                    reason,
                });
                break;
            }
        }
    }
    Ok(walk.report)
}

/// What the walk does after a record.
enum Step {
    Continue,
    /// The callback asked to stop.
    Stop,
    /// The data section is over (data end record, or the end of the file after its magic).
    End,
    /// The file is damaged here; why.
    Damaged(String),
}

impl From<Flow> for Step {
    fn from(flow: Flow) -> Self {
        match flow {
            Flow::Continue => Step::Continue,
            Flow::Stop => Step::Stop,
        }
    }
}

/// What the walk has seen: schemas and channels by id, the report.
#[derive(Default)]
struct Walk {
    schemas: HashMap<u16, Arc<ReplaySchema>>,
    channels: HashMap<u16, ReplayChannel>,
    report: ReadReport,
    last_log_time_ns: Option<u64>,
}

type OnEvent<'f> = dyn FnMut(McapEvent<'_>) -> Result<Flow, ReplayError> + 'f;

impl Walk {
    /// The records of a (decompressed, CRC-checked) chunk, in order.
    fn chunk(&mut self, mut records: &[u8], on_event: &mut OnEvent<'_>) -> Result<Step, ReplayError> {
        while !records.is_empty() {
            let [opcode, l0, l1, l2, l3, l4, l5, l6, l7, rest @ ..] = records else {
                return Ok(Step::Damaged(format!(
                    "chunk: a record's opcode and length need 9 bytes, {} left in the chunk",
                    records.len()
                )));
            };
            let (opcode, len) = (*opcode, u64::from_le_bytes([*l0, *l1, *l2, *l3, *l4, *l5, *l6, *l7]));
            let Some(body) = usize::try_from(len).ok().and_then(|len| rest.get(..len)) else {
                return Ok(Step::Damaged(format!(
                    "chunk: record (opcode {opcode:#04x}) declares {len} bytes, {} left in the chunk",
                    rest.len()
                )));
            };
            records = &rest[body.len()..];
            match self.record(opcode, body, on_event)? {
                Step::Continue => {}
                other => return Ok(other),
            }
        }
        Ok(Step::Continue)
    }

    /// One record the replay needs (others are skipped): parsed, remembered, handed on.
    fn record(&mut self, opcode: u8, body: &[u8], on_event: &mut OnEvent<'_>) -> Result<Step, ReplayError> {
        let parsed = match opcode {
            op::HEADER => {
                parse_header(body).map(|(profile, library)| on_event(McapEvent::Header { profile, library }))
            }
            op::SCHEMA => parse_schema(body).map(|(id, s)| {
                // Id 0 means "no schema" and cannot be defined; the first definition of an id wins.
                if id != 0 {
                    self.schemas.entry(id).or_insert_with(|| Arc::new(s));
                }
                Ok(Flow::Continue)
            }),
            op::CHANNEL => parse_channel(body).map(|(schema_id, c)| self.channel(schema_id, c, on_event)),
            op::METADATA => parse_metadata(body)
                .map(|(name, values)| on_event(McapEvent::Metadata { name, values: &values })),
            op::MESSAGE => parse_message(body).map(|m| self.message(m, on_event)),
            op::DATA_END => return Ok(Step::End),
            _ => Ok(Ok(Flow::Continue)),
        };
        match parsed {
            Ok(flow) => Ok(flow?.into()),
            Err(reason) => Ok(Step::Damaged(reason)),
        }
    }

    fn channel(
        &mut self,
        schema_id: u16,
        mut channel: ReplayChannel,
        on_event: &mut OnEvent<'_>,
    ) -> Result<Flow, ReplayError> {
        if self.channels.contains_key(&channel.id) {
            return Ok(Flow::Continue);
        }
        channel.schema = self.schemas.get(&schema_id).cloned();
        let id = channel.id;
        let channel = self.channels.entry(id).or_insert(channel);
        self.report.channels += 1;
        on_event(McapEvent::Channel(channel))
    }

    fn message(&mut self, m: MessageFields<'_>, on_event: &mut OnEvent<'_>) -> Result<Flow, ReplayError> {
        let Some(channel) = self.channels.get(&m.channel_id) else {
            self.report.unknown_channel_messages += 1;
            return Ok(Flow::Continue);
        };
        let r = &mut self.report;
        r.messages += 1;
        self.last_log_time_ns = Some(m.log_time_ns);
        r.log_time_range_ns = Some(match r.log_time_range_ns {
            None => (m.log_time_ns, m.log_time_ns),
            Some((a, b)) => (a.min(m.log_time_ns), b.max(m.log_time_ns)),
        });
        on_event(McapEvent::Message(ReplayMessage {
            channel,
            sequence: m.sequence,
            log_time_ns: m.log_time_ns,
            publish_time_ns: m.publish_time_ns,
            data: m.data,
        }))
    }
}

/// The fields of a record body, read front to back; every read checks the bytes left first.
struct Fields<'a> {
    rest: &'a [u8],
    record: &'static str,
}

impl<'a> Fields<'a> {
    fn new(record: &'static str, body: &'a [u8]) -> Self {
        Self { rest: body, record }
    }

    /// The next `len` bytes, a length read from the file.
    fn take(&mut self, len: u64, field: &str) -> Result<&'a [u8], String> {
        self.split(len).ok_or_else(|| {
            format!(
                "{} record: {field} declares {len} bytes, {} left in the record",
                self.record,
                self.rest.len()
            )
        })
    }

    fn split(&mut self, len: u64) -> Option<&'a [u8]> {
        let n = usize::try_from(len).ok().filter(|&n| n <= self.rest.len())?;
        let (taken, rest) = self.rest.split_at(n);
        self.rest = rest;
        Some(taken)
    }

    /// A fixed-size field.
    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], String> {
        let bytes = self.split(N as u64).ok_or_else(|| {
            format!("{} record: {field} needs {N} bytes, {} left in the record", self.record, self.rest.len())
        })?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    fn u16(&mut self, field: &str) -> Result<u16, String> {
        self.array(field).map(u16::from_le_bytes)
    }

    fn u32(&mut self, field: &str) -> Result<u32, String> {
        self.array(field).map(u32::from_le_bytes)
    }

    fn u64(&mut self, field: &str) -> Result<u64, String> {
        self.array(field).map(u64::from_le_bytes)
    }

    /// A byte array with a u32 length prefix.
    fn bytes(&mut self, field: &str) -> Result<&'a [u8], String> {
        let len = self.u32(field)?;
        self.take(u64::from(len), field)
    }

    /// A UTF-8 string with a u32 length prefix.
    fn string(&mut self, field: &str) -> Result<&'a str, String> {
        let bytes = self.bytes(field)?;
        std::str::from_utf8(bytes).map_err(|e| format!("{} record: {field} is not UTF-8 ({e})", self.record))
    }

    /// A string → string map: its length in bytes (u32), then key and value strings.
    fn string_map(&mut self, field: &str) -> Result<BTreeMap<String, String>, String> {
        let bytes = self.bytes(field)?;
        let mut entries = Fields { rest: bytes, record: self.record };
        let mut map = BTreeMap::new();
        while !entries.rest.is_empty() {
            let key = entries.string(field)?;
            let value = entries.string(field)?;
            if map.insert(key.to_owned(), value.to_owned()).is_some() {
                return Err(format!("{} record: {field} has the key {key:?} twice", self.record));
            }
        }
        Ok(map)
    }
}

fn parse_header(body: &[u8]) -> Result<(&str, &str), String> {
    let mut f = Fields::new("header", body);
    Ok((f.string("profile")?, f.string("library")?))
}

fn parse_schema(body: &[u8]) -> Result<(u16, ReplaySchema), String> {
    let mut f = Fields::new("schema", body);
    let id = f.u16("id")?;
    let name = f.string("name")?.to_owned();
    let encoding = f.string("encoding")?.to_owned();
    let data = f.bytes("data")?.to_vec();
    Ok((id, ReplaySchema { name, encoding, data }))
}

fn parse_channel(body: &[u8]) -> Result<(u16, ReplayChannel), String> {
    let mut f = Fields::new("channel", body);
    let id = f.u16("id")?;
    let schema_id = f.u16("schema_id")?;
    let topic = f.string("topic")?.to_owned();
    let message_encoding = f.string("message_encoding")?.to_owned();
    let metadata = f.string_map("metadata")?;
    Ok((schema_id, ReplayChannel { id, topic, schema: None, message_encoding, metadata }))
}

fn parse_metadata(body: &[u8]) -> Result<(&str, BTreeMap<String, String>), String> {
    let mut f = Fields::new("metadata", body);
    Ok((f.string("name")?, f.string_map("metadata")?))
}

struct MessageFields<'a> {
    channel_id: u16,
    sequence: u32,
    log_time_ns: u64,
    publish_time_ns: u64,
    data: &'a [u8],
}

fn parse_message(body: &[u8]) -> Result<MessageFields<'_>, String> {
    let mut f = Fields::new("message", body);
    Ok(MessageFields {
        channel_id: f.u16("channel_id")?,
        sequence: f.u32("sequence")?,
        log_time_ns: f.u64("log_time")?,
        publish_time_ns: f.u64("publish_time")?,
        data: f.rest,
    })
}

/// Unpacks chunks: a zstd context and an output buffer, both reused from chunk to chunk (the
/// buffer keeps the capacity of the largest chunk).
#[derive(Default)]
struct ChunkDecoder {
    zstd: Option<zstd::stream::raw::Decoder<'static>>,
    out: Vec<u8>,
}

impl ChunkDecoder {
    /// The records of the chunk record `body`, decompressed, CRC-checked.
    fn records<'a>(&'a mut self, body: &'a [u8]) -> Result<&'a [u8], String> {
        let mut f = Fields::new("chunk", body);
        let _message_start_time = f.u64("message_start_time")?;
        let _message_end_time = f.u64("message_end_time")?;
        let uncompressed_size = f.u64("uncompressed_size")?;
        let crc = f.u32("uncompressed_crc")?;
        let compression = f.string("compression")?;
        let compressed_size = f.u64("compressed_size")?;
        let compressed = f.take(compressed_size, "records (compressed_size)")?;
        let size = usize::try_from(uncompressed_size)
            .ok()
            .filter(|&n| n <= RECORD_LENGTH_LIMIT_BYTES)
            .ok_or_else(|| {
                format!(
                    "chunk record: uncompressed_size {uncompressed_size} bytes is over the reader's limit \
                     ({RECORD_LENGTH_LIMIT_BYTES} bytes)"
                )
            })?;
        let records: &[u8] = match compression {
            "" if compressed.len() == size => compressed,
            "" => {
                return Err(format!(
                    "chunk record: uncompressed, but uncompressed_size {size} differs from compressed_size {}",
                    compressed.len()
                ))
            }
            "zstd" => {
                self.unzstd(compressed, size)?;
                &self.out
            }
            other => {
                return Err(format!(
                    "chunk record: compression {other:?} is not supported (this reader reads zstd and uncompressed chunks)"
                ))
            }
        };
        if crc != 0 {
            let calculated = crc32fast::hash(records);
            if calculated != crc {
                return Err(format!(
                    "chunk record: CRC of the records is {calculated:#010x}, the chunk says {crc:#010x}"
                ));
            }
        }
        Ok(records)
    }

    /// Decompresses `src` into `self.out`, which must end up exactly `size` bytes long. The
    /// buffer grows with what the decoder writes (at most doubling), so a chunk that declares
    /// more than its data holds costs what it holds.
    fn unzstd(&mut self, src: &[u8], size: usize) -> Result<(), String> {
        use zstd::stream::raw::{Decoder, InBuffer, Operation, OutBuffer};
        let zstd_err = |e: std::io::Error| format!("chunk record: zstd: {e}");
        let decoder = match &mut self.zstd {
            Some(d) => {
                d.reinit().map_err(zstd_err)?;
                d
            }
            None => self.zstd.insert(Decoder::new().map_err(zstd_err)?),
        };
        self.out.clear();
        let mut input = InBuffer::around(src);
        while self.out.len() < size {
            let start = self.out.len();
            let step = start.max(DECOMPRESS_STEP_BYTES);
            let end = size.min(start.saturating_add(step)).max(size.min(self.out.capacity()));
            self.out.resize(end, 0);
            let consumed_before = input.pos;
            let mut output = OutBuffer::around_pos(&mut self.out[..end], start);
            let result = decoder.run(&mut input, &mut output);
            let written = output.pos();
            self.out.truncate(written);
            result.map_err(zstd_err)?;
            if written == start && input.pos == consumed_before {
                return Err(format!(
                    "chunk record: the zstd data ends after {start} of the {size} bytes the chunk declares"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A record: opcode, u64 length, body.
    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn read(bytes: &[u8]) -> ReadReport {
        read_mcap(Path::new("t.mcap"), bytes, |_| Ok(Flow::Continue)).unwrap()
    }

    #[test]
    fn a_string_longer_than_its_record_is_damage_not_an_allocation() {
        let mut file = mcap::MAGIC.to_vec();
        let mut body = u32::MAX.to_le_bytes().to_vec();
        body.extend_from_slice(b"ros2");
        file.extend(record(op::HEADER, &body));
        let r = read(&file);
        let reason = r.truncated.unwrap().reason;
        assert!(reason.contains("header record: profile declares 4294967295 bytes, 4 left"), "{reason}");
    }

    #[test]
    fn records_inside_a_chunk_are_checked() {
        // An uncompressed chunk whose one record claims more than the chunk holds.
        let inner = [vec![op::MESSAGE], 1000u64.to_le_bytes().to_vec(), vec![0; 10]].concat();
        let mut body = Vec::new();
        body.extend_from_slice(&0u64.to_le_bytes());
        body.extend_from_slice(&0u64.to_le_bytes());
        body.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes());
        body.extend(string(""));
        body.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        body.extend_from_slice(&inner);
        let mut file = mcap::MAGIC.to_vec();
        file.extend(record(op::HEADER, &[string("ros2"), string("x")].concat()));
        file.extend(record(op::CHUNK, &body));
        let reason = read(&file).truncated.unwrap().reason;
        assert!(reason.contains("declares 1000 bytes, 10 left in the chunk"), "{reason}");
    }

    #[test]
    fn a_map_with_a_key_twice_is_damage() {
        let entries = [string("k"), string("a"), string("k"), string("b")].concat();
        let body = [string("spacegrains"), (entries.len() as u32).to_le_bytes().to_vec(), entries].concat();
        let mut file = mcap::MAGIC.to_vec();
        file.extend(record(op::METADATA, &body));
        let reason = read(&file).truncated.unwrap().reason;
        assert!(reason.contains("key \"k\" twice"), "{reason}");
    }
}
