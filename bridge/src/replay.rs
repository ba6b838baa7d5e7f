//! Replay of MCAP recordings (the twin's own, or any that follows the rosbag2 convention).
//!
//! [`read_mcap_file`] (and [`read_mcap`] for bytes in memory) walks a recording in file order
//! and hands each schema-linked channel, metadata record and message to a callback, without
//! decoding payloads: unknown types pass through as raw bytes. It streams: memory is one chunk
//! (compressed and decompressed) plus a 1 MiB read block and the channel table, whatever the
//! size of the file, and every length read from the file is checked before anything is
//! allocated for it. A damaged file (truncated by a crash, a corrupt chunk, a length field that
//! points past its record) is read up to the last record that could be read, and the
//! [`ReadReport`] says where it stopped; a file that is empty or not MCAP at all is an error
//! ([`ReplayError`]), never a panic.
//!
//! [`replay_file`] (and [`replay`] for bytes in memory) drives any number of [`ReplaySink`]s
//! from a recording: with the recorded timing at a rate factor (or as fast as possible), from a
//! start offset, within a window, for chosen topics, looping if asked. Each pass reads the file
//! again from its start; what a replay keeps from message to message and pass to pass is
//! bounded (the lateness statistics are a fixed-size histogram). The sinks are:
//!
//! - [`BusSink`]: publishes onto the bus through every [`Transport`] it holds (DDS, Zenoh),
//!   `/clock` from the recording (synthesised from the message times when it has none);
//! - [`McapCopySink`]: writes a new MCAP file with the same header profile, schemas, channel
//!   metadata, metadata records and messages byte for byte (sequence and times kept);
//! - the Rerun logger (`crate::rerun_sink`, feature `rerun`).

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use msgs::catalogue::{Catalogue, TopicKey};

use crate::bus::{BusError, Transport};
use crate::record::MAX_CHANNELS;

mod read;

pub use read::{
    check_file, load, read_mcap, read_mcap_file, read_mcap_from, Flow, McapEvent, ReadReport, ReplayChannel,
    ReplayMessage, ReplaySchema, Truncation, READ_BLOCK_BYTES, RECORD_LENGTH_LIMIT_BYTES,
};

/// Everything that can go wrong while replaying.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReplayError {
    /// The recording could not be opened or read.
    #[error("cannot read {}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Reading the recording failed part way (an I/O error, not damage to the file).
    #[error("reading {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is empty.
    #[error("{}: empty file (0 bytes), not an MCAP recording", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{}: not an MCAP file (starts with {first_bytes}, expected 89 4d 43 41 50 30 0d 0a)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Its first bytes, in hex.
        first_bytes: String,
    },
    /// An option is out of range.
    #[error("invalid {what} {value}: {reason}")]
    Invalid {
        /// Which option.
        what: &'static str,
        /// The value given.
        value: String,
        /// What is accepted.
        reason: &'static str,
    },
    /// A transport refused a message.
    #[error("replay onto the bus")]
    Bus(#[from] BusError),
    /// The output MCAP file could not be written.
    #[error("writing {}: {message}", path.display())]
    Write {
        /// The output file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A sink failed (e.g. the Rerun logger).
    #[error("{sink}: {message}")]
    Sink {
        /// Which sink.
        sink: &'static str,
        /// What went wrong.
        message: String,
    },
}

/// Receives what a replay reads. Every method but [`ReplaySink::message`] has a default that
/// ignores its input.
pub trait ReplaySink {
    /// Short name for messages, e.g. `"bus"`, `"mcap"`, `"rerun"`.
    fn name(&self) -> &'static str;
    /// The source file's header (first pass only).
    fn header(&mut self, _profile: &str, _library: &str) -> Result<(), ReplayError> {
        Ok(())
    }
    /// A channel that passes the topic filter (first pass only).
    fn channel(&mut self, _channel: &ReplayChannel) -> Result<(), ReplayError> {
        Ok(())
    }
    /// A metadata record (first pass only).
    fn metadata(&mut self, _name: &str, _values: &BTreeMap<String, String>) -> Result<(), ReplayError> {
        Ok(())
    }
    /// A message in the window, at its time. `loop_offset_ns` is added to the times of the
    /// second and later passes of a looping replay (0 on the first).
    fn message(&mut self, msg: &ReplayMessage<'_>, loop_offset_ns: u64) -> Result<(), ReplayError>;
    /// The replay is over.
    fn finish(&mut self) -> Result<(), ReplayError> {
        Ok(())
    }
}

/// Which topics a replay keeps.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicFilter {
    /// Patterns: an exact topic name, or a prefix ending in `*` (`/spacegrains/piston/*`).
    /// Empty keeps every topic.
    pub include: Vec<String>,
    /// Patterns of topics to drop (applied after `include`).
    pub exclude: Vec<String>,
}

impl TopicFilter {
    /// Whether `topic` passes.
    pub fn keeps(&self, topic: &str) -> bool {
        let matches = |p: &String| match p.strip_suffix('*') {
            Some(prefix) => topic.starts_with(prefix),
            None => topic == p,
        };
        (self.include.is_empty() || self.include.iter().any(matches)) && !self.exclude.iter().any(matches)
    }
}

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Rate factor against the recorded timing (0.1 … 10; 1 is real time); `None` replays as
    /// fast as possible.
    pub rate: Option<f64>,
    /// Start of the window (s after the first message's log time).
    pub start_s: f64,
    /// End of the window (s after the first message's log time), exclusive; `None`: to the end.
    pub end_s: Option<f64>,
    /// Topics to replay.
    pub topics: TopicFilter,
    /// Passes over the window: 1 plays it once, 0 loops until [`ReplayOptions::stop`] is set.
    pub passes: u32,
    /// Set from another thread (Ctrl-C) to stop a replay between messages.
    pub stop: Option<Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            rate: Some(1.0),
            start_s: 0.0,
            end_s: None,
            topics: TopicFilter::default(),
            passes: 1,
            stop: None,
        }
    }
}

impl ReplayOptions {
    /// Whether the stop flag is set.
    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst))
    }

    /// Checks the options' ranges.
    ///
    /// # Errors
    /// [`ReplayError::Invalid`] naming the option.
    pub fn validate(&self) -> Result<(), ReplayError> {
        if let Some(r) = self.rate {
            if !(0.1..=10.0).contains(&r) {
                return Err(ReplayError::Invalid {
                    what: "rate",
                    value: r.to_string(),
                    reason: "a factor from 0.1 to 10 (or as fast as possible)",
                });
            }
        }
        if !self.start_s.is_finite() || self.start_s < 0.0 {
            return Err(ReplayError::Invalid {
                what: "start offset (s)",
                value: self.start_s.to_string(),
                reason: "a finite number of seconds >= 0",
            });
        }
        if let Some(end) = self.end_s {
            if !end.is_finite() || end <= self.start_s {
                return Err(ReplayError::Invalid {
                    what: "end of window (s)",
                    value: end.to_string(),
                    reason: "a finite number of seconds after the start offset",
                });
            }
        }
        if self.passes == 0 && self.stop.is_none() {
            return Err(ReplayError::Invalid {
                what: "passes",
                value: "0 (loop forever)".into(),
                reason: "looping forever needs a stop flag",
            });
        }
        Ok(())
    }
}

/// How late each message was handed to the sinks, against its scheduled wall time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Lateness {
    /// Median (s).
    pub median_s: f64,
    /// 90th percentile (s).
    pub p90_s: f64,
    /// 99th percentile (s).
    pub p99_s: f64,
    /// Largest (s).
    pub max_s: f64,
}

impl Lateness {
    /// Median, 90th and 99th percentiles and maximum of `samples_s` (sorted in place); zeros
    /// when empty.
    pub fn of(samples_s: &mut [f64]) -> Self {
        if samples_s.is_empty() {
            return Self::default();
        }
        samples_s.sort_by(f64::total_cmp);
        let at = |q: f64| samples_s[((samples_s.len() - 1) as f64 * q).round() as usize];
        Self { median_s: at(0.5), p90_s: at(0.9), p99_s: at(0.99), max_s: samples_s[samples_s.len() - 1] }
    }
}

/// Lateness samples in a histogram of fixed size, so that a looping replay keeps the same
/// memory however many messages it hands over: 128 buckets per power of two of nanoseconds
/// (7 424 counters, 58 KiB), exact below 256 ns. A quantile is reported as the upper end of its
/// bucket, at most 1/128 (0.8 %) above the exact one and never below it; the maximum is exact.
#[derive(Debug, Clone)]
pub struct LatenessHistogram {
    counts: Box<[u64]>,
    total: u64,
    max_ns: u64,
}

/// Buckets per power of two (the relative resolution is 1 / this).
const LATENESS_SUB_BUCKETS: usize = 128;
const LATENESS_SUB_BUCKET_BITS: u32 = LATENESS_SUB_BUCKETS.trailing_zeros();
/// 256 exact buckets, then 128 for each power of two from 2^8 to 2^63.
const LATENESS_BUCKETS: usize = LATENESS_SUB_BUCKETS * (64 - LATENESS_SUB_BUCKET_BITS as usize + 1);

impl Default for LatenessHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatenessHistogram {
    /// An empty histogram.
    pub fn new() -> Self {
        Self { counts: vec![0; LATENESS_BUCKETS].into_boxed_slice(), total: 0, max_ns: 0 }
    }

    fn bucket(ns: u64) -> usize {
        let bits = 64 - ns.leading_zeros();
        if bits <= LATENESS_SUB_BUCKET_BITS + 1 {
            return ns as usize;
        }
        let shift = bits - LATENESS_SUB_BUCKET_BITS - 1;
        let mantissa = (ns >> shift) as usize; // in 128..256
        (shift as usize + 1) * LATENESS_SUB_BUCKETS + mantissa - LATENESS_SUB_BUCKETS
    }

    /// The largest value (ns) that falls into bucket `i`.
    fn upper_ns(i: usize) -> u64 {
        if i < 2 * LATENESS_SUB_BUCKETS {
            return i as u64;
        }
        let shift = (i / LATENESS_SUB_BUCKETS - 1) as u32;
        let mantissa = (LATENESS_SUB_BUCKETS + i % LATENESS_SUB_BUCKETS) as u64;
        (mantissa << shift) + ((1u64 << shift) - 1)
    }

    /// Adds one sample.
    pub fn record(&mut self, late: Duration) {
        let ns = u64::try_from(late.as_nanos()).unwrap_or(u64::MAX);
        if let Some(c) = self.counts.get_mut(Self::bucket(ns)) {
            *c += 1;
        }
        self.total += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The quantiles that [`Lateness::of`] gives, from the histogram (same ranks); zeros when
    /// empty.
    pub fn summary(&self) -> Lateness {
        if self.total == 0 {
            return Lateness::default();
        }
        let at = |q: f64| {
            let rank = ((self.total - 1) as f64 * q).round() as u64;
            let mut seen = 0u64;
            for (i, &c) in self.counts.iter().enumerate() {
                seen += c;
                if seen > rank {
                    return Self::upper_ns(i).min(self.max_ns) as f64 * 1e-9;
                }
            }
            self.max_ns as f64 * 1e-9
        };
        Lateness { median_s: at(0.5), p90_s: at(0.9), p99_s: at(0.99), max_s: self.max_ns as f64 * 1e-9 }
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    /// Messages handed to the sinks (all passes).
    pub messages: u64,
    /// Messages per topic (all passes).
    pub per_topic: BTreeMap<String, u64>,
    /// Passes completed (a stopped loop counts the pass it was in).
    pub passes: u32,
    /// The window replayed, in log time (ns): `[start, end)`.
    pub window_ns: (u64, u64),
    /// Set when the file is damaged: where it stopped.
    pub truncated: Option<Truncation>,
    /// Lateness of the messages against their schedule (paced replays only).
    pub lateness: Option<Lateness>,
    /// Wall time the first pass's schedule started from (paced replays).
    pub schedule_start: Option<Instant>,
}

/// How long before its time a message stops sleeping and spins (the scheduler's usual wake-up
/// delay on Linux is well under this).
const SPIN_BEFORE: Duration = Duration::from_micros(300);

fn wait_until(target: Instant) {
    loop {
        let now = Instant::now();
        if now >= target {
            return;
        }
        let left = target - now;
        if left > SPIN_BEFORE {
            std::thread::sleep(left - SPIN_BEFORE);
        } else {
            std::thread::yield_now();
        }
    }
}

/// Replays the recording at `path` into `sinks` (see the module docs), streaming it from the
/// file: a first pass finds the time range, each replay pass reads the file again from its
/// start. Memory does not grow with the file, the number of messages or the passes.
///
/// Message times are taken from the log times; the window starts at the earliest log time
/// plus `start_s`. At rate `r`, a message of log time `t` is handed over at
/// `wall_start + (t − window_start) / r`, or at once if that has passed (messages recorded
/// out of order go out as soon as they are read).
///
/// # Errors
/// As [`ReplayOptions::validate`], [`read_mcap_file`] or a sink's error.
pub fn replay_file(
    path: &Path,
    options: &ReplayOptions,
    sinks: &mut [&mut dyn ReplaySink],
) -> Result<ReplayReport, ReplayError> {
    replay_from(path, || read::open_buffered(path), options, sinks)
}

/// Replays the recording `bytes` (a whole file in memory, read from `path`) into `sinks`, as
/// [`replay_file`] does.
///
/// # Errors
/// As [`ReplayOptions::validate`], [`read_mcap`] or a sink's error.
pub fn replay(
    path: &Path,
    bytes: &[u8],
    options: &ReplayOptions,
    sinks: &mut [&mut dyn ReplaySink],
) -> Result<ReplayReport, ReplayError> {
    replay_from(path, || Ok(bytes), options, sinks)
}

/// The replay over a source that `open` opens afresh for each pass.
fn replay_from<R: Read>(
    path: &Path,
    mut open: impl FnMut() -> Result<R, ReplayError>,
    options: &ReplayOptions,
    sinks: &mut [&mut dyn ReplaySink],
) -> Result<ReplayReport, ReplayError> {
    options.validate()?;
    // First pass, without decoding: the recording's time range.
    let scan = read_mcap_from(path, open()?, |_| Ok(Flow::Continue))?;
    let mut report = ReplayReport { truncated: scan.truncated.clone(), ..ReplayReport::default() };
    let Some((first_ns, last_ns)) = scan.log_time_range_ns else {
        // Nothing to replay; still pass the channels and metadata on (an empty copy stays valid).
        read_mcap_from(path, open()?, |ev| forward_meta(ev, &options.topics, sinks))?;
        for sink in sinks.iter_mut() {
            sink.finish()?;
        }
        return Ok(report);
    };
    let start_ns = first_ns.saturating_add((options.start_s * 1e9).round() as u64);
    let end_ns = match options.end_s {
        Some(e) => first_ns.saturating_add((e * 1e9).round() as u64),
        None => last_ns.saturating_add(1),
    };
    report.window_ns = (start_ns, end_ns);
    let span_ns = end_ns.saturating_sub(start_ns);
    let mut lateness = LatenessHistogram::new();
    let mut pass = 0u32;
    loop {
        let loop_offset_ns = span_ns.saturating_mul(u64::from(pass));
        let pass_plan = Pass { first: pass == 0, start_ns, end_ns, loop_offset_ns };
        let (wall_start, stop_now) =
            replay_pass(path, open()?, options, &pass_plan, sinks, &mut report, &mut lateness)?;
        pass += 1;
        report.passes = pass;
        if stop_now || options.stopped() || (options.passes != 0 && pass >= options.passes) {
            break;
        }
        // Wait for the end of the window before the next pass starts over.
        if let (Some(rate), Some(start)) = (options.rate, wall_start) {
            wait_until(start + Duration::from_secs_f64(span_ns as f64 * 1e-9 / rate));
        }
    }
    for sink in sinks.iter_mut() {
        sink.finish()?;
    }
    if options.rate.is_some() {
        report.lateness = Some(lateness.summary());
    }
    Ok(report)
}

/// One pass over the window.
struct Pass {
    /// The first pass also hands the header, channels and metadata on.
    first: bool,
    start_ns: u64,
    end_ns: u64,
    /// Added to the message times (the window's length times the passes before).
    loop_offset_ns: u64,
}

/// Hands the window's messages to the sinks on schedule; returns when the pass's schedule
/// started (paced replays that reached a message) and whether the stop flag ended it.
fn replay_pass(
    path: &Path,
    source: impl Read,
    options: &ReplayOptions,
    pass: &Pass,
    sinks: &mut [&mut dyn ReplaySink],
    report: &mut ReplayReport,
    lateness: &mut LatenessHistogram,
) -> Result<(Option<Instant>, bool), ReplayError> {
    // The schedule starts with the first message of the window, once the sinks have taken
    // the channels and metadata (creating files, sending a blueprint, ...).
    let mut wall_start: Option<Instant> = None;
    let mut stop_now = false;
    read_mcap_from(path, source, |ev| {
        if pass.first {
            forward_meta(ev, &options.topics, sinks)?;
        }
        let McapEvent::Message(msg) = ev else { return Ok(Flow::Continue) };
        if options.stopped() {
            stop_now = true;
            return Ok(Flow::Stop);
        }
        if msg.log_time_ns < pass.start_ns
            || msg.log_time_ns >= pass.end_ns
            || !options.topics.keeps(&msg.channel.topic)
        {
            return Ok(Flow::Continue);
        }
        // A window that starts before its first message waits that gap too.
        let start = *wall_start.get_or_insert_with(Instant::now);
        if pass.first && report.schedule_start.is_none() {
            report.schedule_start = Some(start);
        }
        let target = options.rate.map(|rate| {
            let dt_s = (msg.log_time_ns - pass.start_ns) as f64 * 1e-9 / rate;
            start + Duration::from_secs_f64(dt_s)
        });
        if let Some(target) = target {
            wait_until(target);
        }
        for sink in sinks.iter_mut() {
            sink.message(&msg, pass.loop_offset_ns)?;
        }
        if let Some(target) = target {
            lateness.record(Instant::now().saturating_duration_since(target));
        }
        report.messages += 1;
        match report.per_topic.get_mut(&msg.channel.topic) {
            Some(n) => *n += 1,
            None => {
                report.per_topic.insert(msg.channel.topic.clone(), 1);
            }
        }
        Ok(Flow::Continue)
    })?;
    Ok((wall_start, stop_now))
}

fn forward_meta(
    ev: McapEvent<'_>,
    topics: &TopicFilter,
    sinks: &mut [&mut dyn ReplaySink],
) -> Result<Flow, ReplayError> {
    for sink in sinks.iter_mut() {
        match ev {
            McapEvent::Header { profile, library } => sink.header(profile, library)?,
            McapEvent::Channel(c) if topics.keeps(&c.topic) => sink.channel(c)?,
            McapEvent::Metadata { name, values } => sink.metadata(name, values)?,
            _ => {}
        }
    }
    Ok(Flow::Continue)
}

/// Publishes a replay onto the bus through every transport it holds.
///
/// Only topics of the catalogue can go onto the bus (a transport needs the topic's type hash
/// and QoS); the others are counted in [`BusSink::not_on_bus`]. `/clock` is replayed from the
/// recording; a recording without `/clock` gets one synthesised from the message times, at
/// most every [`BusSink::clock_period_ns`].
pub struct BusSink {
    transports: Vec<Box<dyn Transport>>,
    catalogue: Catalogue,
    /// Messages of topics outside the catalogue, per topic.
    pub not_on_bus: BTreeMap<String, u64>,
    /// Period of the synthesised `/clock` (ns), when the recording has none (default 1 ms).
    pub clock_period_ns: u64,
    recording_has_clock: bool,
    last_clock_ns: Option<u64>,
}

impl BusSink {
    /// A sink over `transports`, for the topics of `catalogue`.
    pub fn new(transports: Vec<Box<dyn Transport>>, catalogue: Catalogue) -> Self {
        Self {
            transports,
            catalogue,
            not_on_bus: BTreeMap::new(),
            clock_period_ns: 1_000_000,
            recording_has_clock: false,
            last_clock_ns: None,
        }
    }

    /// The transports (e.g. to read their stats or shut them down).
    pub fn into_transports(self) -> Vec<Box<dyn Transport>> {
        self.transports
    }

    /// Waits until each of `topics` (those of the catalogue; others are skipped) has at least
    /// `min` subscribers on every transport that can tell ([`Transport::subscribers`]; DDS
    /// can, Zenoh cannot), or until `timeout`. Returns what is still missing when it gave up,
    /// as `transport topic (n)` entries; empty when every count was reached.
    pub fn wait_for_subscribers(&self, topics: &[String], min: usize, timeout: Duration) -> Vec<String> {
        let t0 = Instant::now();
        loop {
            let mut missing = Vec::new();
            for t in &self.transports {
                for topic in topics {
                    let Some(spec) = self.catalogue.find(topic) else { continue };
                    match t.subscribers(spec) {
                        Some(n) if n < min => missing.push(format!("{} {topic} ({n})", t.name())),
                        _ => {}
                    }
                }
            }
            if missing.is_empty() || t0.elapsed() >= timeout {
                return missing;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn publish(&mut self, key_topic: &str, stamp_ns: i64, cdr: &[u8]) -> Result<bool, ReplayError> {
        let Some(spec) = self.catalogue.find(key_topic) else { return Ok(false) };
        // The PUS gateway's raw packets went to the ground on their own link: no bus topic.
        if spec.direction == msgs::catalogue::Direction::Recorded {
            return Ok(false);
        }
        for t in self.transports.iter_mut() {
            t.publish(spec, stamp_ns, cdr)?;
        }
        Ok(true)
    }
}

impl ReplaySink for BusSink {
    fn name(&self) -> &'static str {
        "bus"
    }

    fn channel(&mut self, channel: &ReplayChannel) -> Result<(), ReplayError> {
        if self.catalogue.get(TopicKey::Clock).is_some_and(|c| c.name == channel.topic) {
            self.recording_has_clock = true;
        }
        Ok(())
    }

    fn message(&mut self, msg: &ReplayMessage<'_>, loop_offset_ns: u64) -> Result<(), ReplayError> {
        let t_ns = msg.log_time_ns.saturating_add(loop_offset_ns);
        if !self.recording_has_clock && self.last_clock_ns.is_none_or(|c| t_ns >= c + self.clock_period_ns) {
            let clock =
                msgs::rosgraph_msgs::Clock { clock: msgs::builtin_interfaces::Time::from_nanos(t_ns as i64) };
            let cdr = msgs::encode_cdr(&clock)
                .map_err(|e| ReplayError::Sink { sink: "bus", message: format!("/clock: {e}") })?;
            let clock_topic = self.catalogue.get(TopicKey::Clock).map(|c| c.name.clone()).unwrap_or_default();
            self.publish(&clock_topic, t_ns as i64, &cdr)?;
            self.last_clock_ns = Some(t_ns);
        }
        let stamp_ns = msg.publish_time_ns.saturating_add(loop_offset_ns) as i64;
        if !self.publish(&msg.channel.topic, stamp_ns, msg.data)? {
            match self.not_on_bus.get_mut(&msg.channel.topic) {
                Some(n) => *n += 1,
                None => {
                    self.not_on_bus.insert(msg.channel.topic.clone(), 1);
                }
            }
        }
        Ok(())
    }
}

/// Writes the replayed window into a new MCAP file: same header profile, schemas, channel
/// metadata and metadata records; messages byte for byte with their sequence numbers and
/// times. Written as the twin writes (zstd chunks, full summary).
pub struct McapCopySink {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    chunk_size_bytes: u64,
    /// Source channel id → output channel id.
    channels: HashMap<u16, u16>,
    /// Ids the writer has issued: it numbers schemas and channels 1, 2, … and cannot issue
    /// 65 535 (mcap 0.26 overflows there), so at most [`MAX_CHANNELS`] of each.
    schema_ids: HashSet<u16>,
    channel_ids: HashSet<u16>,
    /// Messages written.
    pub messages: u64,
}

impl McapCopySink {
    /// Creates the output at `path` (the file is written when the header is read).
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            writer: None,
            chunk_size_bytes: mcap::WriteOptions::DEFAULT_CHUNK_SIZE,
            channels: HashMap::new(),
            schema_ids: HashSet::new(),
            channel_ids: HashSet::new(),
            messages: 0,
        }
    }

    fn err(&self, e: impl std::fmt::Display) -> ReplayError {
        ReplayError::Write { path: self.path.clone(), message: e.to_string() }
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, ReplayError> {
        if self.writer.is_none() {
            self.header("", "")?;
        }
        let path = self.path.clone();
        self.writer
            .as_mut()
            .ok_or(ReplayError::Write { path, message: "the output was already finished".into() })
    }
}

impl ReplaySink for McapCopySink {
    fn name(&self) -> &'static str {
        "mcap"
    }

    fn header(&mut self, profile: &str, _library: &str) -> Result<(), ReplayError> {
        if self.writer.is_some() {
            return Ok(());
        }
        let file = File::create(&self.path).map_err(|e| self.err(e))?;
        let options = mcap::WriteOptions::new()
            .profile(profile)
            .library(format!(
                "spacegrains-bridge/{} replay; {}",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(self.chunk_size_bytes))
            .use_chunks(true);
        let writer = mcap::Writer::with_options(BufWriter::new(file), options).map_err(|e| self.err(e))?;
        self.writer = Some(writer);
        Ok(())
    }

    fn channel(&mut self, channel: &ReplayChannel) -> Result<(), ReplayError> {
        // Checked before the writer is asked: it panics on the id after the last it can issue.
        // (Refused at the limit even when the writer would have merged this channel or schema
        // with an identical one.)
        for (what, issued) in [("channels", &self.channel_ids), ("schemas", &self.schema_ids)] {
            if issued.len() >= MAX_CHANNELS {
                return Err(self.err(format!(
                    "channel {} ({}): the copy already holds {} {what}, the most an MCAP file written \
                     by the mcap crate can (ids are u16, numbered from 1)",
                    channel.id,
                    channel.topic,
                    issued.len()
                )));
            }
        }
        let w = self.writer()?;
        let schema_id = match &channel.schema {
            None => Ok(0),
            Some(s) => w.add_schema(&s.name, &s.encoding, &s.data),
        };
        let ids = schema_id.and_then(|s| {
            w.add_channel(s, &channel.topic, &channel.message_encoding, &channel.metadata).map(|c| (s, c))
        });
        let (schema_id, id) = ids.map_err(|e| self.err(e))?;
        if schema_id != 0 {
            self.schema_ids.insert(schema_id);
        }
        self.channel_ids.insert(id);
        self.channels.insert(channel.id, id);
        Ok(())
    }

    fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<(), ReplayError> {
        let record = Metadata { name: name.to_owned(), metadata: values.clone() };
        let r = self.writer()?.write_metadata(&record);
        r.map_err(|e| self.err(e))
    }

    fn message(&mut self, msg: &ReplayMessage<'_>, loop_offset_ns: u64) -> Result<(), ReplayError> {
        let Some(&channel_id) = self.channels.get(&msg.channel.id) else {
            return Err(
                self.err(format!("channel {} of {} was not declared", msg.channel.id, msg.channel.topic))
            );
        };
        let header = MessageHeader {
            channel_id,
            sequence: msg.sequence,
            log_time: msg.log_time_ns.saturating_add(loop_offset_ns),
            publish_time: msg.publish_time_ns.saturating_add(loop_offset_ns),
        };
        let r = self.writer()?.write_to_known_channel(&header, msg.data);
        r.map_err(|e| self.err(e))?;
        self.messages += 1;
        Ok(())
    }

    fn finish(&mut self) -> Result<(), ReplayError> {
        if self.writer.is_none() {
            // No header was read (empty replay): still leave a valid, empty file.
            self.header("ros2", "")?;
        }
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| self.err(e))?;
            let file = w.into_inner().into_inner().map_err(|e| self.err(e.error()))?;
            file.sync_all().map_err(|e| self.err(e))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn topic_filter() {
        let all = TopicFilter::default();
        assert!(all.keeps("/x"));
        let f =
            TopicFilter { include: vec!["/spacegrains/piston/*".into(), "/clock".into()], exclude: vec![] };
        assert!(f.keeps("/clock"));
        assert!(f.keeps("/spacegrains/piston/top/state"));
        assert!(!f.keeps("/clocks"));
        assert!(!f.keeps("/spacegrains/science"));
        let g = TopicFilter { include: vec![], exclude: vec!["/spacegrains/camera/*".into()] };
        assert!(!g.keeps("/spacegrains/camera/a/image_raw"));
        assert!(g.keeps("/spacegrains/science"));
    }

    #[test]
    fn lateness_quantiles() {
        let mut v: Vec<f64> = (0..=100).map(f64::from).collect();
        let l = Lateness::of(&mut v);
        assert_eq!((l.median_s, l.p90_s, l.p99_s, l.max_s), (50.0, 90.0, 99.0, 100.0));
        assert_eq!(Lateness::of(&mut []), Lateness::default());
    }

    #[test]
    fn lateness_histogram_is_within_its_resolution_of_the_exact_quantiles() {
        for n in [1usize, 2, 7, 1000, 100_000] {
            // Deterministic samples from 0 to ~10 s, most of them small (as lateness is).
            let mut state = 0x2545_f491_4f6c_dd1d_u64 ^ n as u64;
            let mut exact = Vec::with_capacity(n);
            let mut h = LatenessHistogram::new();
            for _ in 0..n {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let ns = (state % 10_000_000_000) >> (state % 33);
                h.record(Duration::from_nanos(ns));
                exact.push(ns as f64 * 1e-9);
            }
            let e = Lateness::of(&mut exact);
            let got = h.summary();
            assert_eq!(h.count(), n as u64);
            assert_eq!(got.max_s, e.max_s, "n = {n}");
            for (g, x) in [(got.median_s, e.median_s), (got.p90_s, e.p90_s), (got.p99_s, e.p99_s)] {
                assert!(g >= x && g <= x * (1.0 + 1.0 / 128.0) + 1e-12, "n = {n}: {g} against {x}");
            }
        }
        assert_eq!(LatenessHistogram::new().summary(), Lateness::default());
        // Every bucket's upper end maps back to that bucket, and the next value to the next one.
        for i in 0..LATENESS_BUCKETS - 1 {
            let u = LatenessHistogram::upper_ns(i);
            assert_eq!(LatenessHistogram::bucket(u), i);
            assert_eq!(LatenessHistogram::bucket(u + 1), i + 1);
        }
        assert_eq!(LatenessHistogram::bucket(u64::MAX), LATENESS_BUCKETS - 1);
    }

    #[test]
    fn options_are_checked() {
        let ok = ReplayOptions::default();
        assert!(ok.validate().is_ok());
        for bad in [
            ReplayOptions { rate: Some(11.0), ..ok.clone() },
            ReplayOptions { rate: Some(0.05), ..ok.clone() },
            ReplayOptions { start_s: -1.0, ..ok.clone() },
            ReplayOptions { end_s: Some(0.0), ..ok.clone() },
            ReplayOptions { passes: 0, ..ok.clone() },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn not_mcap_and_empty() {
        let p = Path::new("x.mcap");
        assert!(matches!(read_mcap(p, b"", |_| Ok(Flow::Continue)), Err(ReplayError::Empty { .. })));
        let e = read_mcap(p, b"hello world, no mcap", |_| Ok(Flow::Continue)).unwrap_err();
        assert!(e.to_string().contains("68 65 6c 6c 6f"), "{e}");
        // Magic only: readable, nothing in it, and it says where it stopped.
        let r = read_mcap(p, mcap::MAGIC, |_| Ok(Flow::Continue)).unwrap();
        assert_eq!(r.messages, 0);
        assert!(r.truncated.is_some(), "{r:?}");
    }
}
