//! End-to-end tests of the `sim_node run` command (issue 3 acceptance): the binary is run as a
//! user runs it, and its exit code, messages, JSON report and MCAP recording are checked, the
//! recording with the independent Python readers (`scripts/oracles/check_mcap.py`) and with the `mcap`
//! crate's streaming reader.
//!
//! Every run but one uses a tiny protocol of `tests/protocols/` (300 grains, a fraction of a
//! second simulated, fast fidelity) and takes a few seconds; `quick_start_*` runs the README's
//! first command (about half a minute on two cores).
//!
//! Needs: Python 3 (the test creates `./.venv` with `scripts/setup-python.sh` if it is missing);
//! `unshare` and the right to mount a tmpfs (root) for the full-disk test.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use mcap::read::{ChunkReader, LinearReader, MessageStream, Options as ReadOptions};
use mcap::records::Record;
use testkit::{repo_root, temp_dir, venv_python};

const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_CHUNK: u8 = 0x06;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn test_protocol(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/protocols").join(name);
    assert!(p.is_file(), "missing test protocol {}", p.display());
    p
}

/// A child process killed (SIGKILL) if the test gives up on it.
struct ChildGuard(Option<Child>);

impl ChildGuard {
    fn pid(&self) -> i32 {
        i32::try_from(self.0.as_ref().unwrap().id()).unwrap()
    }
    fn child(&mut self) -> &mut Child {
        self.0.as_mut().unwrap()
    }
    /// Waits at most `limit` and returns the exit status and what the child wrote.
    fn wait_output(mut self, limit: Duration) -> (ExitStatus, String, String) {
        let t0 = Instant::now();
        loop {
            if self.child().try_wait().unwrap().is_some() {
                break;
            }
            assert!(t0.elapsed() < limit, "sim_node did not finish within {limit:?}");
            std::thread::sleep(Duration::from_millis(50));
        }
        let out = self.0.take().unwrap().wait_with_output().unwrap();
        (
            out.status,
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn_run(protocol: &Path, out: &Path, extra: &[&str]) -> ChildGuard {
    let child = Command::new(SIM_NODE)
        .arg("run")
        .arg(protocol)
        .arg("--out")
        .arg(out)
        .args(extra)
        .current_dir(repo_root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    ChildGuard(Some(child))
}

/// Runs `sim_node run` to the end (at most `limit`).
fn run_sim(protocol: &Path, out: &Path, extra: &[&str], limit: Duration) -> (ExitStatus, String, String) {
    spawn_run(protocol, out, extra).wait_output(limit)
}

fn describe(status: &ExitStatus, stdout: &str, stderr: &str) -> String {
    format!("status {status:?}\n--- stdout\n{stdout}\n--- stderr\n{stderr}")
}

/// Waits until the recording being written at `path` has at least `n` complete chunks.
fn wait_for_complete_chunks(child: &mut ChildGuard, path: &Path, n: usize, limit: Duration) {
    let t0 = Instant::now();
    loop {
        if let Ok(bytes) = std::fs::read(path) {
            if frame_records(&bytes).records.iter().filter(|r| r.opcode == OP_CHUNK).count() >= n {
                return;
            }
        }
        if let Some(status) = child.child().try_wait().unwrap() {
            panic!("sim_node ended ({status:?}) before {} had {n} complete chunks", path.display());
        }
        assert!(
            t0.elapsed() < limit,
            "{} had fewer than {n} complete chunks after {limit:?}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

// --- MCAP framing, independent of the mcap crate -----------------------------------------------

#[derive(Debug, Clone, Copy)]
struct Framed {
    opcode: u8,
    offset: usize,
    /// Record length including opcode and length field.
    len: usize,
}

#[derive(Debug)]
struct Framing {
    /// Records whose length field fits in the file, in file order.
    records: Vec<Framed>,
    /// Offset where the complete records end (start of a truncated tail, if any).
    tail_offset: usize,
    /// Whether the file ends with the closing magic right after the footer.
    closed: bool,
}

/// Walks the record framing (opcode u8, length u64 LE, body) from the leading magic, stopping at
/// the first record that does not fit in the file (a truncated tail, or the chunk placeholder
/// header whose length is still !0).
fn frame_records(bytes: &[u8]) -> Framing {
    let mut records = Vec::new();
    let mut pos = MCAP_MAGIC.len();
    if bytes.len() < pos || &bytes[..pos] != MCAP_MAGIC {
        return Framing { records, tail_offset: 0, closed: false };
    }
    let mut closed = false;
    while bytes.len() - pos >= 9 {
        let opcode = bytes[pos];
        let body = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap());
        let Some(len) = usize::try_from(body).ok().and_then(|b| b.checked_add(9)) else { break };
        if len > bytes.len() - pos {
            break;
        }
        records.push(Framed { opcode, offset: pos, len });
        pos += len;
        if opcode == 0x02 && &bytes[pos..] == MCAP_MAGIC {
            closed = true;
            pos = bytes.len();
            break;
        }
    }
    Framing { records, tail_offset: pos, closed }
}

// --- Decoding with the twin's own message types --------------------------------------------------

/// Decodes one CDR payload as the ROS type `schema` names; returns its header stamp (ns) if it
/// has one (`/clock`: the clock value).
fn decode(schema: &str, data: &[u8]) -> Result<Option<i64>, String> {
    use msgs::{decode_cdr, diagnostic_msgs as d, geometry_msgs as g, rosgraph_msgs as r};
    use msgs::{sensor_msgs as s, spacegrains_msgs as sg};
    fn dec<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, String> {
        decode_cdr::<T>(data).map_err(|e| e.to_string())
    }
    Ok(match schema {
        "rosgraph_msgs/msg/Clock" => Some(dec::<r::Clock>(data)?.clock.as_nanos()),
        "sensor_msgs/msg/Imu" => Some(dec::<s::Imu>(data)?.header.stamp.as_nanos()),
        "sensor_msgs/msg/Image" => {
            let m = dec::<s::Image>(data)?;
            if m.data.len() != (m.step as usize) * (m.height as usize) {
                return Err(format!("image data {} bytes, step*height {}", m.data.len(), m.step * m.height));
            }
            Some(m.header.stamp.as_nanos())
        }
        "sensor_msgs/msg/CameraInfo" => Some(dec::<s::CameraInfo>(data)?.header.stamp.as_nanos()),
        "sensor_msgs/msg/PointCloud2" => {
            let m = dec::<s::PointCloud2>(data)?;
            if m.data.len() != (m.row_step as usize) * (m.height as usize) || m.f32_field("vz").is_none() {
                return Err(format!("point cloud of {} bytes does not match its layout", m.data.len()));
            }
            Some(m.header.stamp.as_nanos())
        }
        "geometry_msgs/msg/WrenchStamped" => Some(dec::<g::WrenchStamped>(data)?.header.stamp.as_nanos()),
        "geometry_msgs/msg/AccelStamped" => Some(dec::<g::AccelStamped>(data)?.header.stamp.as_nanos()),
        "diagnostic_msgs/msg/DiagnosticArray" => {
            Some(dec::<d::DiagnosticArray>(data)?.header.stamp.as_nanos())
        }
        "spacegrains_msgs/msg/SampleBatch" => Some(dec::<sg::SampleBatch>(data)?.header.stamp.as_nanos()),
        "spacegrains_msgs/msg/PistonState" => Some(dec::<sg::PistonState>(data)?.header.stamp.as_nanos()),
        "spacegrains_msgs/msg/ImpactArray" => Some(dec::<sg::ImpactArray>(data)?.header.stamp.as_nanos()),
        "spacegrains_msgs/msg/DriveState" => Some(dec::<sg::DriveState>(data)?.header.stamp.as_nanos()),
        "spacegrains_msgs/msg/ScienceTelemetry" => {
            Some(dec::<sg::ScienceTelemetry>(data)?.header.stamp.as_nanos())
        }
        "spacegrains_msgs/msg/ProtocolEvent" => Some(dec::<sg::ProtocolEvent>(data)?.header.stamp.as_nanos()),
        "spacegrains_msgs/msg/CommandAck" => {
            dec::<sg::CommandAck>(data)?;
            None
        }
        other => return Err(format!("unexpected message type {other}")),
    })
}

/// What a linear read of a (possibly truncated) recording found.
#[derive(Debug, Default)]
struct LinearRead {
    /// Records the reader returned before it stopped.
    records: usize,
    /// Complete chunks and the messages in them.
    chunks: usize,
    messages: usize,
    /// Messages per topic.
    per_topic: BTreeMap<String, usize>,
    /// The reader's error, if it stopped with one.
    error: Option<String>,
    /// Problems: undecodable messages, unknown channels, stamps going back, ...
    problems: Vec<String>,
    /// Whether a footer was read.
    footer: bool,
}

/// Reads `bytes` with the mcap crate's streaming (linear) reader, opens every chunk, decodes
/// every message with the twin's message types and checks per topic that header stamps do not
/// go back and that each message's log time is its header stamp.
fn linear_read(bytes: &[u8]) -> LinearRead {
    let mut out = LinearRead::default();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, (String, u16)> = BTreeMap::new();
    let mut last_stamp: BTreeMap<String, i64> = BTreeMap::new();
    let reader = match LinearReader::new(bytes) {
        Ok(r) => r,
        Err(e) => {
            out.error = Some(format!("{e}"));
            return out;
        }
    };
    let mut check_message = |out: &mut LinearRead,
                             channels: &BTreeMap<u16, (String, u16)>,
                             schemas: &BTreeMap<u16, String>,
                             h: &mcap::records::MessageHeader,
                             data: &[u8]| {
        let Some((topic, schema_id)) = channels.get(&h.channel_id) else {
            out.problems.push(format!("message on unknown channel {}", h.channel_id));
            return;
        };
        let schema = schemas.get(schema_id).map_or("?", String::as_str);
        out.messages += 1;
        *out.per_topic.entry(topic.clone()).or_default() += 1;
        match decode(schema, data) {
            Err(e) => {
                out.problems.push(format!("{topic} seq {}: does not decode as {schema}: {e}", h.sequence))
            }
            Ok(Some(stamp)) => {
                if u64::try_from(stamp).ok() != Some(h.log_time) {
                    out.problems.push(format!(
                        "{topic} seq {}: log time {} is not the header stamp {stamp}",
                        h.sequence, h.log_time
                    ));
                }
                if let Some(&prev) = last_stamp.get(topic) {
                    if stamp < prev {
                        out.problems.push(format!(
                            "{topic} seq {}: header stamp goes back from {prev} to {stamp}",
                            h.sequence
                        ));
                    }
                }
                last_stamp.insert(topic.clone(), stamp);
            }
            Ok(None) => {}
        }
    };
    for rec in reader {
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                out.error = Some(format!("{e} ({e:?})"));
                break;
            }
        };
        out.records += 1;
        match rec {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name.clone());
            }
            Record::Channel(c) => {
                channels.insert(c.id, (c.topic.clone(), c.schema_id));
            }
            Record::Message { header, data } => check_message(&mut out, &channels, &schemas, &header, &data),
            Record::Chunk { header, data } => {
                out.chunks += 1;
                let chunk_no = out.chunks;
                if let Err(e) = chunk_crc(&header, &data) {
                    // A damaged chunk is reported, not parsed: its garbage lengths could make the
                    // record reader allocate without bound.
                    out.problems.push(format!("chunk {chunk_no}: {e}"));
                    continue;
                }
                match ChunkReader::new(header, &data) {
                    Err(e) => out.problems.push(format!("chunk {chunk_no} does not open: {e}")),
                    Ok(inner) => {
                        for r in inner {
                            match r {
                                Ok(Record::Schema { header, .. }) => {
                                    schemas.insert(header.id, header.name.clone());
                                }
                                Ok(Record::Channel(c)) => {
                                    channels.insert(c.id, (c.topic.clone(), c.schema_id));
                                }
                                Ok(Record::Message { header, data }) => {
                                    check_message(&mut out, &channels, &schemas, &header, &data)
                                }
                                Ok(_) => {}
                                Err(e) => {
                                    out.problems.push(format!("chunk {chunk_no}: {e}"));
                                    break;
                                }
                            }
                        }
                    }
                }
            }
            Record::Footer(_) => out.footer = true,
            _ => {}
        }
    }
    out
}

/// Decompresses a chunk and checks its CRC (when it has one).
fn chunk_crc(header: &mcap::records::ChunkHeader, data: &[u8]) -> Result<(), String> {
    if header.uncompressed_crc == 0 {
        return Ok(());
    }
    let size = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
    if size > 512 << 20 {
        return Err(format!("uncompressed size {size} is implausible"));
    }
    let raw = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd: {e}"))?,
        other => return Err(format!("unknown compression {other:?}")),
    };
    let crc = crc32fast::hash(&raw);
    if crc == header.uncompressed_crc {
        Ok(())
    } else {
        Err(format!("CRC {crc:08x}, header says {:08x}", header.uncompressed_crc))
    }
}

/// Messages the crate's `MessageStream` (chunk CRCs validated) yields before it stops, and its
/// error if it stops with one.
fn message_stream_count(bytes: &[u8]) -> (usize, Option<String>) {
    let stream = match MessageStream::new_with_options(bytes, ReadOptions::ValidateChunkCrcs.into()) {
        Ok(s) => s,
        Err(e) => return (0, Some(e.to_string())),
    };
    let mut n = 0;
    for m in stream {
        match m {
            Ok(_) => n += 1,
            Err(e) => return (n, Some(e.to_string())),
        }
    }
    (n, None)
}

/// Checks that a cut-off recording reads up to its last complete chunk and fails only at the
/// tail. Returns the problems found (empty: fine) and the read.
fn check_truncated(bytes: &[u8], min_chunks: usize) -> (Vec<String>, LinearRead) {
    let mut problems = Vec::new();
    let framing = frame_records(bytes);
    let read = linear_read(bytes);
    let framed_chunks = framing.records.iter().filter(|r| r.opcode == OP_CHUNK).count();
    if framed_chunks < min_chunks {
        problems
            .push(format!("only {framed_chunks} complete chunks on disk, expected at least {min_chunks}"));
    }
    if read.records != framing.records.len() {
        problems.push(format!(
            "the mcap reader returned {} records, but the framing holds {} complete records (tail at byte {} of {})",
            read.records,
            framing.records.len(),
            framing.tail_offset,
            bytes.len()
        ));
    }
    if read.chunks != framed_chunks {
        problems.push(format!("the reader opened {} chunks, the framing holds {framed_chunks}", read.chunks));
    }
    if framing.closed {
        problems.push("the file is complete (footer and closing magic): it was not cut off".into());
    } else if read.error.is_none() {
        problems.push("the reader reached the end of a truncated file without an error".into());
    }
    if read.messages == 0 {
        problems.push("no message read".into());
    }
    problems.extend(read.problems.iter().take(20).cloned());
    let (streamed, stream_err) = message_stream_count(bytes);
    // (It may yield more: it streams into a partly written chunk whose length is known.)
    if streamed < read.messages {
        problems.push(format!(
            "MessageStream (chunk CRCs checked) yielded only {streamed} messages before stopping \
             ({stream_err:?}); the complete chunks hold {}",
            read.messages
        ));
    }
    if stream_err.is_none() && !framing.closed {
        problems.push("MessageStream reached the end of a truncated file without an error".into());
    }
    (problems, read)
}

// --- Python readers ---------------------------------------------------------------------------

/// What the Python readers need from the venv: PyPI `mcap` and `mcap-ros2-support`.
const PY_IMPORTS: &str = "mcap.reader, mcap_ros2.decoder";

fn check_mcap_py(file: &Path, topics: &[String]) -> Output {
    let mut cmd = Command::new(venv_python(PY_IMPORTS));
    cmd.arg(testkit::oracle("check_mcap.py")).arg(file).arg("--expect-metadata").arg("spacegrains");
    for t in topics {
        cmd.arg("--expect-topic").arg(t);
    }
    cmd.current_dir(repo_root()).output().unwrap()
}

fn assert_check_mcap_ok(file: &Path, topics: &[String]) -> String {
    let out = check_mcap_py(file, topics);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && stdout.contains("check_mcap: OK"),
        "check_mcap.py rejected {} ({:?}):\n{stdout}\n{stderr}",
        file.display(),
        out.status
    );
    stdout
}

/// Topics of a run with the default force-sensor walls (bottom, top, x_minus), cameras as given.
fn expected_topics(cameras: bool) -> Vec<String> {
    let mut t = vec!["/clock".to_string(), "/spacegrains/cell/grains".to_string()];
    for p in ["bottom", "top"] {
        for s in ["accel", "accel/samples", "state"] {
            t.push(format!("/spacegrains/piston/{p}/{s}"));
        }
    }
    for w in ["bottom", "top", "x_minus"] {
        for s in ["force", "force/samples", "impacts"] {
            t.push(format!("/spacegrains/wall/{w}/{s}"));
        }
    }
    if cameras {
        for c in ["a", "b"] {
            t.push(format!("/spacegrains/camera/{c}/image_raw"));
            t.push(format!("/spacegrains/camera/{c}/camera_info"));
        }
    }
    for s in ["gravity", "drive/state", "drive/ack", "science", "protocol/events"] {
        t.push(format!("/spacegrains/{s}"));
    }
    t.push("/diagnostics".into());
    t
}

fn read_report(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("no report {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

// ---------------------------------------------------------------------------------------------
// 1. The README's first command: its recording decodes completely with the Python readers.
// ---------------------------------------------------------------------------------------------

#[test]
fn quick_start_recording_decodes_with_python_readers() {
    let tmp = temp_dir!("quick-start");
    let protocol = repo_root().join("recordings/protocols/quick-start.toml");
    let (status, stdout, stderr) = run_sim(&protocol, tmp.path(), &[], Duration::from_secs(600));
    assert_eq!(status.code(), Some(0), "quick start did not exit 0\n{}", describe(&status, &stdout, &stderr));
    let mcap_path = tmp.path().join("quick-start.mcap");
    let topics = expected_topics(true);
    assert_check_mcap_ok(&mcap_path, &topics);

    // The run registers exactly these topics (no sensorless wall, nothing missing), and the JSON
    // report's message counts are the recording's.
    let bytes = std::fs::read(&mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("the recording has a summary");
    let recorded: BTreeSet<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    let wanted: BTreeSet<String> = topics.iter().cloned().collect();
    assert_eq!(
        recorded, wanted,
        "registered topics differ from the catalogue's published topics for this run"
    );
    let stats = summary.stats.as_ref().expect("statistics record");
    let report = read_report(&tmp.path().join("quick-start.json"));
    assert_eq!(report["passed"], serde_json::Value::Bool(true), "report: {report:#}");
    for (topic, n) in testkit::recording::summary_counts(&summary) {
        assert_eq!(report["messages"][&topic].as_u64(), Some(n), "report's message count of {topic}");
    }

    // Independently of the recorder's own bookkeeping: every message decodes with the twin's types,
    // header stamps never go back on a topic and each log time is its message's stamp.
    let read = linear_read(&bytes);
    assert!(read.error.is_none() && read.footer, "linear read of a finished file: {read:?}");
    assert!(
        read.problems.is_empty(),
        "{} problems, first: {:#?}",
        read.problems.len(),
        &read.problems[..read.problems.len().min(20)]
    );
    assert_eq!(read.messages as u64, stats.message_count);
}

// ---------------------------------------------------------------------------------------------
// 2. Determinism: --threads 1 and --threads 2 write byte-identical recordings.
// ---------------------------------------------------------------------------------------------

/// Describes the first differences between two recordings, record by record.
fn diff_recordings(a: &[u8], b: &[u8]) -> Vec<String> {
    fn flatten(bytes: &[u8]) -> Vec<(String, Vec<u8>)> {
        // (description, bytes to compare) of every record, chunks opened into their records.
        fn describe_record(r: &Record<'_>) -> (String, Vec<u8>) {
            let full = format!("{r:?}");
            (full.chars().take(160).collect(), full.into_bytes())
        }
        let mut v = Vec::new();
        let mut topics: BTreeMap<u16, String> = BTreeMap::new();
        let Ok(reader) = LinearReader::new(bytes) else { return v };
        for (i, rec) in reader.enumerate() {
            match rec {
                Err(e) => v.push((format!("record {i}: read error {e}"), Vec::new())),
                Ok(Record::Chunk { header, data }) => {
                    let Ok(inner) = ChunkReader::new(header, &data) else { continue };
                    for (j, rec) in inner.enumerate() {
                        match rec {
                            Ok(Record::Message { header, data }) => {
                                let t = topics.get(&header.channel_id).cloned().unwrap_or_default();
                                v.push((
                                    format!(
                                        "record {i} (chunk) #{j}: message {t} seq {} log_time {}",
                                        header.sequence, header.log_time
                                    ),
                                    data.to_vec(),
                                ));
                            }
                            Ok(r) => {
                                if let Record::Channel(c) = &r {
                                    topics.insert(c.id, c.topic.clone());
                                }
                                let (d, full) = describe_record(&r);
                                v.push((format!("record {i} (chunk) #{j}: {d}"), full));
                            }
                            Err(e) => v.push((format!("record {i} (chunk) #{j}: error {e}"), Vec::new())),
                        }
                    }
                }
                Ok(r) => {
                    let (d, full) = describe_record(&r);
                    v.push((format!("record {i}: {d}"), full));
                }
            }
        }
        v
    }
    let (fa, fb) = (flatten(a), flatten(b));
    let mut diffs = Vec::new();
    if fa.len() != fb.len() {
        diffs.push(format!("{} records/messages with --threads 1, {} with --threads 2", fa.len(), fb.len()));
    }
    for (x, y) in fa.iter().zip(&fb) {
        if x != y {
            let at = x.1.iter().zip(&y.1).position(|(p, q)| p != q).unwrap_or(x.1.len().min(y.1.len()));
            diffs.push(format!("threads 1: {} / threads 2: {} (payload differs from byte {at})", x.0, y.0));
            if diffs.len() >= 15 {
                break;
            }
        }
    }
    diffs
}

#[test]
fn recording_is_byte_identical_across_thread_counts() {
    let protocol = test_protocol("e2e-all-streams.toml");
    let (t1, t2) = (temp_dir!("threads1"), temp_dir!("threads2"));
    for (dir, n) in [(&t1, "1"), (&t2, "2")] {
        let (status, stdout, stderr) =
            run_sim(&protocol, dir.path(), &["--threads", n, "--seed", "5"], Duration::from_secs(300));
        assert_eq!(status.code(), Some(0), "--threads {n}\n{}", describe(&status, &stdout, &stderr));
    }
    let a = std::fs::read(t1.path().join("e2e-all-streams.mcap")).unwrap();
    let b = std::fs::read(t2.path().join("e2e-all-streams.mcap")).unwrap();
    // Not vacuous: the recording carries every stream, cameras and six walls included.
    let read = linear_read(&a);
    assert!(read.problems.is_empty(), "{:#?}", read.problems);
    for t in ["/spacegrains/camera/a/image_raw", "/spacegrains/wall/y_plus/impacts", "/spacegrains/science"] {
        assert!(read.per_topic.get(t).copied().unwrap_or(0) > 0, "no message on {t}: {:?}", read.per_topic);
    }
    if a != b {
        let diffs = diff_recordings(&a, &b);
        panic!(
            "recordings differ ({} vs {} bytes); first differences:\n{}",
            a.len(),
            b.len(),
            diffs.join("\n")
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 3. SIGKILL mid-run: the recording reads up to its last complete chunk.
// ---------------------------------------------------------------------------------------------

#[test]
fn event_engine_records_every_stream_reproducibly() {
    // `--engine event` runs the same protocol through the event-driven engine: the same
    // streams (six walls' impacts, cameras, science), the engine named in the report, and the
    // same recording byte for byte when run twice with one seed.
    let protocol = test_protocol("e2e-all-streams.toml");
    let (t1, t2) = (temp_dir!("event1"), temp_dir!("event2"));
    for dir in [&t1, &t2] {
        let (status, stdout, stderr) =
            run_sim(&protocol, dir.path(), &["--engine", "event", "--seed", "5"], Duration::from_secs(300));
        assert_eq!(status.code(), Some(0), "--engine event\n{}", describe(&status, &stdout, &stderr));
    }
    let report = read_report(&t1.path().join("e2e-all-streams.json"));
    assert_eq!(report["engine"], serde_json::Value::String("event".into()), "report: {report:#}");
    let a = std::fs::read(t1.path().join("e2e-all-streams.mcap")).unwrap();
    let b = std::fs::read(t2.path().join("e2e-all-streams.mcap")).unwrap();
    let read = linear_read(&a);
    assert!(read.problems.is_empty(), "{:#?}", read.problems);
    for t in [
        "/spacegrains/camera/a/image_raw",
        "/spacegrains/wall/bottom/impacts",
        "/spacegrains/wall/y_plus/impacts",
        "/spacegrains/science",
    ] {
        assert!(read.per_topic.get(t).copied().unwrap_or(0) > 0, "no message on {t}: {:?}", read.per_topic);
    }
    assert!(a == b, "event-engine recordings differ between two runs with one seed");
}

#[test]
fn sigkill_leaves_a_recording_readable_up_to_its_last_complete_chunk() {
    let tmp = temp_dir!("sigkill");
    let protocol = test_protocol("e2e-long-cameras.toml");
    let mcap_path = tmp.path().join("e2e-long-cameras.mcap");
    let mut child = spawn_run(&protocol, tmp.path(), &[]);
    wait_for_complete_chunks(&mut child, &mcap_path, 4, Duration::from_secs(120));
    child.child().kill().unwrap(); // SIGKILL
    let (status, _, _) = child.wait_output(Duration::from_secs(30));
    assert_eq!(status.signal(), Some(libc::SIGKILL), "{status:?}");
    let bytes = std::fs::read(&mcap_path).unwrap();
    let (problems, read) = check_truncated(&bytes, 4);
    assert!(
        problems.is_empty(),
        "cut-off recording ({} bytes):\n{}\n{read:?}",
        bytes.len(),
        problems.join("\n")
    );
    assert!(
        read.per_topic.get("/spacegrains/camera/a/image_raw").copied().unwrap_or(0) > 0,
        "no camera frame in the complete chunks: {:?}",
        read.per_topic
    );
}

// ---------------------------------------------------------------------------------------------
// 4. Ctrl-C: exit code 130, a finished recording that check_mcap.py accepts.
// ---------------------------------------------------------------------------------------------

#[test]
fn ctrl_c_finishes_the_recording_and_exits_130() {
    interrupt_finishes_the_recording(libc::SIGINT, "sigint");
}

#[test]
fn sigterm_and_sighup_finish_the_recording_as_ctrl_c_does() {
    // What systemd, Docker and Slurm send (SIGTERM), and a closed terminal (SIGHUP).
    interrupt_finishes_the_recording(libc::SIGTERM, "sigterm");
    interrupt_finishes_the_recording(libc::SIGHUP, "sighup");
}

/// `signal` mid-run: exit 130, "interrupted", a finished recording that check_mcap.py and a
/// linear read accept, and a report that says the run did not pass.
fn interrupt_finishes_the_recording(signal: libc::c_int, name: &str) {
    let tmp = temp_dir!(name);
    let protocol = test_protocol("e2e-long-cameras.toml");
    let mcap_path = tmp.path().join("e2e-long-cameras.mcap");
    let mut child = spawn_run(&protocol, tmp.path(), &[]);
    // Well into the run loop (the handler is installed before the first chunk closes).
    wait_for_complete_chunks(&mut child, &mcap_path, 2, Duration::from_secs(120));
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.pid(), signal) }, 0);
    let (status, stdout, stderr) = child.wait_output(Duration::from_secs(60));
    assert_eq!(status.code(), Some(130), "{name}: {}", describe(&status, &stdout, &stderr));
    assert!(stderr.contains("interrupted"), "stderr does not say it was interrupted: {stderr}");

    let bytes = std::fs::read(&mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("an interrupted recording has a summary");
    assert!(summary.stats.is_some_and(|s| s.message_count > 0));
    let stdout_py = assert_check_mcap_ok(&mcap_path, &expected_topics(true)[..5]);
    assert!(stdout_py.contains("/spacegrains/camera/a/image_raw"), "{stdout_py}");
    let read = linear_read(&bytes);
    assert!(read.error.is_none() && read.footer && read.problems.is_empty(), "{read:?}");

    let report = read_report(&tmp.path().join("e2e-long-cameras.json"));
    assert_eq!(
        report["passed"],
        serde_json::Value::Bool(false),
        "an interrupted run has not passed: {report:#}"
    );
    let simulated = report["simulated_s"].as_f64().unwrap();
    assert!(simulated > 0.0 && simulated < 2.0, "interrupted at t = {simulated} s");
}

#[test]
fn chunks_close_every_wall_second_so_a_sigkill_loses_at_most_the_last() {
    // A low-rate run (a 1 MiB chunk would take minutes to fill): chunks close at least once a
    // second of wall time, and after a SIGKILL PyPI mcap's streaming reader reads every message
    // of every closed chunk (the same count as the framing parser here).
    let tmp = temp_dir!("trickle");
    let protocol = test_protocol("e2e-trickle.toml");
    let mcap_path = tmp.path().join("e2e-trickle.mcap");
    let mut child = spawn_run(&protocol, tmp.path(), &[]);
    wait_for_complete_chunks(&mut child, &mcap_path, 1, Duration::from_secs(120));
    // Watch the file for 4 s: a new chunk at least every 1 s, plus the polling and a loaded
    // machine's scheduling (0.5 s).
    let (mut chunks, mut last_new, t0) = (1, Instant::now(), Instant::now());
    let mut longest = Duration::ZERO;
    while t0.elapsed() < Duration::from_secs(4) {
        std::thread::sleep(Duration::from_millis(20));
        let n = std::fs::read(&mcap_path)
            .map(|b| frame_records(&b).records.iter().filter(|r| r.opcode == OP_CHUNK).count())
            .unwrap_or(0);
        if n > chunks {
            longest = longest.max(last_new.elapsed());
            (chunks, last_new) = (n, Instant::now());
        }
    }
    longest = longest.max(last_new.elapsed());
    child.child().kill().unwrap(); // SIGKILL
    let (status, _, _) = child.wait_output(Duration::from_secs(30));
    assert_eq!(status.signal(), Some(libc::SIGKILL), "{status:?}");
    assert!(chunks >= 4, "only {chunks} chunks closed in 4 s of wall time");
    assert!(longest < Duration::from_millis(1500), "a chunk stayed open for {longest:?}");
    let bytes = std::fs::read(&mcap_path).unwrap();
    let (problems, read) = check_truncated(&bytes, 4);
    assert!(problems.is_empty(), "{}\n{read:?}", problems.join("\n"));
    let ours: usize = read.per_topic.values().sum();
    let script = "import sys\nfrom mcap.stream_reader import StreamReader\nfrom mcap.records import Message\n\
                  n = 0\ntry:\n    for r in StreamReader(open(sys.argv[1], 'rb')).records:\n        \
                  n += isinstance(r, Message)\nexcept Exception as e:\n    print('stopped:', type(e).__name__, e, file=sys.stderr)\n\
                  print(n)\n";
    let out = Command::new(venv_python(PY_IMPORTS)).arg("-c").arg(script).arg(&mcap_path).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let theirs: usize = stdout
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("PyPI mcap: {stdout} {}", String::from_utf8_lossy(&out.stderr)));
    assert!(ours > 0 && theirs == ours, "PyPI mcap read {theirs} messages, the closed chunks hold {ours}");
}

// ---------------------------------------------------------------------------------------------
// 5. Bad input: exit 2, a message naming the line and field, nothing written.
// ---------------------------------------------------------------------------------------------

/// Line (1-based) of the first line of `file` that starts with `prefix`.
fn line_of(file: &Path, prefix: &str) -> usize {
    let text = std::fs::read_to_string(file).unwrap();
    text.lines()
        .position(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("{prefix} not in {}", file.display()))
        + 1
}

fn assert_bad_input(protocol: &Path, must_contain: &[String]) {
    let tmp = temp_dir!("bad-input");
    let out = tmp.path().join("out");
    let (status, stdout, stderr) = run_sim(protocol, &out, &[], Duration::from_secs(60));
    let what = format!("{}\n{}", protocol.display(), describe(&status, &stdout, &stderr));
    assert_eq!(status.code(), Some(2), "{what}");
    for s in must_contain {
        assert!(stderr.contains(s.as_str()), "stderr lacks {s:?}: {what}");
    }
    assert!(!out.exists(), "the output folder was created for a bad input: {what}");
    assert!(!stdout.contains("recording"), "a run summary was printed for a bad input: {what}");
    // `check` refuses whatever `run` refuses, with the same message.
    let check = Command::new(SIM_NODE).arg("check").arg(protocol).output().unwrap();
    let check_err = String::from_utf8_lossy(&check.stderr);
    assert_eq!(check.status.code(), Some(2), "check accepted what run refuses: {what}\ncheck: {check_err}");
    for s in must_contain {
        assert!(check_err.contains(s.as_str()), "check's stderr lacks {s:?}: {check_err}");
    }
}

#[test]
fn check_lists_the_commands_as_the_twin_applies_them() {
    let quick = repo_root().join("recordings/protocols/quick-start.toml");
    let out = Command::new(SIM_NODE).arg("check").arg(&quick).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        stdout.contains("command 1 (timeline[0]): drive both A = 0.005 m, f = 10 Hz, ramp 0.2 s"),
        "{stdout}"
    );
    // ramp_s = 0 (and 1e-300) in the same protocol.
    let tmp = temp_dir!("check-ramp");
    let text = std::fs::read_to_string(&quick).unwrap();
    let zero = tmp.path().join("ramp0.toml");
    std::fs::write(&zero, text.replace("ramp_s = 0.2", "ramp_s = 0")).unwrap();
    let out = Command::new(SIM_NODE).arg("check").arg(&zero).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("ramp 0.004 s (ramp_s = 0: the shortest within the motor envelope)"), "{stdout}");
    let tiny = tmp.path().join("tiny.toml");
    std::fs::write(&tiny, text.replace("ramp_s = 0.2", "ramp_s = 1e-300")).unwrap();
    let line = line_of(&tiny, "ramp_s = 1e-300");
    assert_bad_input(
        &tiny,
        &[format!("tiny.toml:{line}:"), "timeline[0].ramp_s".into(), "1e-300 is shorter".into()],
    );
}

#[test]
fn malformed_protocols_exit_2_naming_line_and_field() {
    let p = test_protocol("bad-syntax.toml");
    let line = line_of(&p, "grains = 300 grains");
    assert_bad_input(&p, &[format!("bad-syntax.toml:{line}:"), "cell.grains".into()]);

    let p = test_protocol("bad-misspelled-key.toml");
    let line = line_of(&p, "ramp_sec");
    assert_bad_input(&p, &[format!("bad-misspelled-key.toml:{line}:"), "timeline[0].ramp_sec".into()]);
}

#[test]
fn impossible_protocols_are_refused_before_anything_runs() {
    let p = test_protocol("refused-drive-amplitude.toml");
    let line = line_of(&p, "amplitude_mm = 8");
    assert_bad_input(
        &p,
        &[
            format!("refused-drive-amplitude.toml:{line}:"),
            "timeline[0].amplitude_mm".into(),
            "vessel".into(),
        ],
    );
    // The nominal drive itself leaves the vessel (the error may point at either of L or A).
    let p = test_protocol("refused-cell-amplitude.toml");
    assert_bad_input(&p, &["refused-cell-amplitude.toml:".into(), "cell.".into(), "vessel".into()]);

    let p = test_protocol("refused-too-many-grains.toml");
    let line = line_of(&p, "grains = 300000");
    assert_bad_input(
        &p,
        &[
            format!("refused-too-many-grains.toml:{line}:"),
            "cell.grains".into(),
            "more grains than fit".into(),
        ],
    );
}

#[test]
fn invalid_utf8_and_huge_keys_get_short_clear_errors() {
    let tmp = temp_dir!("bad-bytes");
    let quick = std::fs::read(repo_root().join("recordings/protocols/quick-start.toml")).unwrap();
    // A Latin-1 "é" (0xE9) on line 2: the error names the line and the byte.
    let mut latin1 = b"# protocol\nname = \"caf".to_vec();
    latin1.extend_from_slice(&[0xE9, b'"', b'\n']);
    latin1.extend_from_slice(&quick);
    let bad = tmp.path().join("latin1.toml");
    std::fs::write(&bad, &latin1).unwrap();
    assert_bad_input(&bad, &["latin1.toml:2:".into(), "not UTF-8".into(), "0xe9".into()]);
    // A 200 kB key: the error is short (the key cut, with what was left out counted).
    let mut long = quick.clone();
    // (in the file's last table, which does not take it)
    long.extend_from_slice(format!("\n{} = 1\n", "k".repeat(200_000)).as_bytes());
    let huge = tmp.path().join("huge-key.toml");
    std::fs::write(&huge, &long).unwrap();
    let out = Command::new(SIM_NODE).arg("check").arg(&huge).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.len() < 1000 && stderr.contains("more bytes"),
        "{} bytes of error: {:.300}",
        stderr.len(),
        stderr
    );
    // A file of more than 1 MiB is not read at all.
    let big = tmp.path().join("big.toml");
    std::fs::write(&big, vec![b'#'; 2 << 20]).unwrap();
    assert_bad_input(&big, &["at most 1048576 bytes".into()]);
}

#[test]
fn runs_that_cannot_fit_the_machine_are_refused_before_anything_is_allocated() {
    // 10⁹ tiny grains (≈ 1 TB of engine state) once aborted on an 80 GB allocation; a wait of
    // 1e300 s would have recorded forever. Both are refused by check and run, exit 2.
    let p = test_protocol("refused-billion-grains.toml");
    assert_bad_input(&p, &["memory".into(), "available".into()]);
    let p = test_protocol("refused-endless-wait.toml");
    assert_bad_input(&p, &["recording would take".into(), "free".into()]);
    // A long run on purpose: the wall-time limit gives way to --long-run, memory and disk do not.
    let check = |args: &[&str]| Command::new(SIM_NODE).arg("check").args(args).output().unwrap();
    let p = test_protocol("e2e-long-cameras.toml");
    let ok = check(&[p.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(ok.status.success() && stdout.contains("needs about"), "{stdout}");
    let p = test_protocol("refused-endless-wait.toml");
    let still = check(&[p.to_str().unwrap(), "--long-run"]);
    assert_eq!(still.status.code(), Some(2), "--long-run let an endless recording through");
}

#[test]
fn nonexistent_protocol_exits_2_with_a_clear_message() {
    let tmp = temp_dir!("nonexistent");
    let missing = tmp.path().join("no-such-protocol.toml");
    let out = tmp.path().join("out");
    let (status, stdout, stderr) = run_sim(&missing, &out, &[], Duration::from_secs(60));
    let what = describe(&status, &stdout, &stderr);
    assert_eq!(status.code(), Some(2), "{what}");
    assert!(stderr.contains(&*missing.to_string_lossy()), "stderr does not name the path: {what}");
    assert!(stderr.contains("No such file or directory"), "stderr does not say why: {what}");
    assert!(!out.exists(), "{what}");
}

// ---------------------------------------------------------------------------------------------
// 6. Full disk: exit 3, an error about the disk, the recording readable up to its last chunk.
// ---------------------------------------------------------------------------------------------

#[test]
fn full_disk_stops_the_run_with_exit_3_and_a_readable_recording() {
    let tmp = temp_dir!("full-disk");
    let disk = tmp.path().join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let protocol = test_protocol("e2e-long-cameras.toml");
    let copy = tmp.path().join("copy.mcap");
    // A private mount namespace with a 400 MiB tmpfs, room for the run's estimate (278 MB, so
    // `run` starts; with 2 MiB it refuses before writing), filled up by another writer once
    // the recording has started. The file is copied out before the namespace (and its tmpfs)
    // goes away; the script exits with sim_node's code.
    let script = format!(
        "mount -t tmpfs -o size=409600k tmpfs '{disk}' || exit 97\n\
         '{bin}' run '{proto}' --out '{disk}/o' &\n\
         pid=$!\n\
         i=0; while [ ! -s '{disk}/o/e2e-long-cameras.mcap' ] && [ $i -lt 1200 ]; do sleep 0.05; i=$((i+1)); done\n\
         dd if=/dev/zero of='{disk}/fill' bs=1M 2>/dev/null\n\
         wait $pid\n\
         rc=$?\n\
         cp '{disk}/o/e2e-long-cameras.mcap' '{copy}' 2>/dev/null\n\
         exit $rc",
        disk = disk.display(),
        bin = SIM_NODE,
        proto = protocol.display(),
        copy = copy.display()
    );
    let child = Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .current_dir(repo_root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run unshare (util-linux) for the full-disk test: {e}"));
    let (status, stdout, stderr) = ChildGuard(Some(child)).wait_output(Duration::from_secs(300));
    let what = describe(&status, &stdout, &stderr);
    assert!(
        status.code() != Some(97) && !stderr.contains("unshare failed"),
        "cannot mount a tmpfs in a private mount namespace here (needs root / CAP_SYS_ADMIN): {what}"
    );

    let mut problems = Vec::new();
    if status.code() != Some(3) {
        problems.push(format!("exit code {:?}, expected 3 (the run stopped on an error)", status.code()));
    }
    let lower = stderr.to_lowercase();
    if !(lower.contains("no space left on device") || lower.contains("disk full") || lower.contains("space"))
    {
        problems.push("stderr does not say the disk is full (no 'No space left on device')".into());
    }
    match std::fs::read(&copy) {
        Err(e) => problems.push(format!("no partial recording: {e}")),
        Ok(bytes) => {
            let (p, read) = check_truncated(&bytes, 1);
            problems.extend(p.into_iter().map(|p| format!("partial recording: {p}")));
            eprintln!(
                "partial recording: {} bytes, {} complete chunks, {} messages",
                bytes.len(),
                read.chunks,
                read.messages
            );
        }
    }
    assert!(problems.is_empty(), "full disk:\n- {}\n{what}", problems.join("\n- "));
}

// ---------------------------------------------------------------------------------------------
// 7. A check that fails: exit 1, report passed = false.
// ---------------------------------------------------------------------------------------------

#[test]
fn failing_check_exits_1_and_reports_passed_false() {
    // Control: the same run expecting what it is (a gas) passes, so the failure below is the check's.
    let ok = temp_dir!("gas");
    let (status, stdout, stderr) =
        run_sim(&test_protocol("e2e-gas.toml"), ok.path(), &[], Duration::from_secs(300));
    assert_eq!(status.code(), Some(0), "control run\n{}", describe(&status, &stdout, &stderr));
    assert_eq!(read_report(&ok.path().join("e2e-gas.json"))["passed"], serde_json::Value::Bool(true));

    let tmp = temp_dir!("wrong-regime");
    let (status, stdout, stderr) =
        run_sim(&test_protocol("e2e-wrong-regime.toml"), tmp.path(), &[], Duration::from_secs(300));
    let what = describe(&status, &stdout, &stderr);
    assert_eq!(status.code(), Some(1), "{what}");
    assert!(stdout.contains("[FAIL]"), "{what}");
    let report = read_report(&tmp.path().join("e2e-wrong-regime.json"));
    assert_eq!(report["passed"], serde_json::Value::Bool(false), "{report:#}");
    assert_eq!(report["final_regime"], "gas", "{report:#}");
    let checks = report["checks"].as_array().unwrap();
    assert_eq!(checks.len(), 1, "{report:#}");
    assert_eq!(checks[0]["passed"], serde_json::Value::Bool(false), "{report:#}");
    // It failed on real samples, not for want of them.
    let measured = checks[0]["measured"].as_str().unwrap();
    assert!(measured.contains("of") && !measured.contains("no observation"), "{measured}");
    assert!(report["error"].is_null(), "{report:#}");
    assert!(tmp.path().join("e2e-wrong-regime.mcap").is_file());
}

// ---------------------------------------------------------------------------------------------
// The cut-off checker of tests 3 and 6 can fail: it rejects a finished file and a damaged chunk.
// ---------------------------------------------------------------------------------------------

#[test]
fn truncation_checker_rejects_finished_and_damaged_recordings() {
    let tmp = temp_dir!("checker");
    let (status, stdout, stderr) =
        run_sim(&test_protocol("e2e-gas.toml"), tmp.path(), &[], Duration::from_secs(300));
    assert_eq!(status.code(), Some(0), "{}", describe(&status, &stdout, &stderr));
    let bytes = std::fs::read(tmp.path().join("e2e-gas.mcap")).unwrap();
    let framing = frame_records(&bytes);
    assert!(framing.closed, "a finished recording ends with footer and magic");
    let chunks: Vec<Framed> = framing.records.iter().copied().filter(|r| r.opcode == OP_CHUNK).collect();
    assert!(chunks.len() >= 2, "{framing:?}");

    // Finished: not a cut-off file.
    let (problems, _) = check_truncated(&bytes, 1);
    assert!(problems.iter().any(|p| p.contains("not cut off")), "{problems:?}");

    // Cut inside the summary section: every chunk is complete and reads, the tail does not.
    let cut = &bytes[..bytes.len() - 100];
    let (problems, read) = check_truncated(cut, 1);
    assert!(problems.is_empty(), "{problems:?}");
    assert!(read.error.is_some() && read.chunks == chunks.len() && read.messages > 100, "{read:?}");

    // A flipped byte in the compressed data of the chunk holding the messages: detected.
    let mut damaged = cut.to_vec();
    let big = chunks.iter().max_by_key(|c| c.len).unwrap();
    damaged[big.offset + big.len / 2] ^= 0x5a;
    let (problems, _) = check_truncated(&damaged, 1);
    assert!(!problems.is_empty(), "a damaged chunk went unnoticed");
}
