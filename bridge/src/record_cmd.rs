//! `bridge record`: records what the listeners hear on the bus into MCAP, in the same rosbag2
//! convention as the twin's own recordings (ICD, "Recordings (MCAP)"): one channel per topic
//! heard, with the catalogue's schema text, QoS and type hash.
//!
//! Times: log time = when the bridge received the message (wall clock, ns since the Unix
//! epoch, as `ros2 bag record` writes it), publish time = the sender's source timestamp when
//! the transport carries one, else the reception time. Log times never go back on a topic.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use msgs::catalogue::Catalogue;

use crate::bus::{BusError, Heard, Listener};
use crate::error::RecordError;
use crate::record::{ChannelId, McapRecorder, RecorderOptions, RecordingSummary};

/// What can stop a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordCmdError {
    /// Writing the MCAP file.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A listener failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The catalogue could not describe a topic (schema, type hash).
    #[error("topic {topic}: {message}")]
    Catalogue {
        /// ROS name.
        topic: String,
        /// What went wrong.
        message: String,
    },
}

/// What a recording got.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordReport {
    /// The finished file.
    pub summary: RecordingSummary,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Messages heard on topics the catalogue does not know (not recorded).
    pub unknown: u64,
    /// Messages each listener had to discard (its buffer was full), by listener name.
    pub discarded: BTreeMap<String, u64>,
    /// Wall-clock duration of the recording (s).
    pub wall_s: f64,
}

/// Records until `stop` is set or `duration` has passed, then finishes the file cleanly.
///
/// # Errors
/// [`RecordCmdError`]; the file is finished (readable) whenever the recorder itself is intact.
pub fn record(
    listeners: &mut [Box<dyn Listener>],
    catalogue: &Catalogue,
    out: &Path,
    duration: Option<Duration>,
    stop: &AtomicBool,
) -> Result<RecordReport, RecordCmdError> {
    let mut rec = McapRecorder::create(out, RecorderOptions::default())?;
    let mut meta = BTreeMap::new();
    meta.insert("recorder".to_string(), "bridge record".to_string());
    meta.insert("namespace".to_string(), catalogue.namespace().to_string());
    meta.insert("transports".to_string(), listeners.iter().map(|l| l.name()).collect::<Vec<_>>().join(","));
    meta.insert("software_version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    rec.write_metadata("bridge", meta)?;
    let t0 = Instant::now();
    let mut channels: HashMap<String, (ChannelId, u64)> = HashMap::new();
    let mut counts = BTreeMap::new();
    let mut unknown = 0;
    let mut buf: Vec<Heard> = Vec::new();
    let result = (|| -> Result<(), RecordCmdError> {
        loop {
            if stop.load(Ordering::SeqCst) || duration.is_some_and(|d| t0.elapsed() >= d) {
                return Ok(());
            }
            let wait = Duration::from_millis(if listeners.len() > 1 { 5 } else { 50 });
            for l in listeners.iter_mut() {
                buf.clear();
                l.recv(&mut buf, wait)?;
                for h in buf.drain(..) {
                    let Some(spec) = catalogue.find(&h.topic) else {
                        unknown += 1;
                        continue;
                    };
                    let entry = match channels.get_mut(&h.topic) {
                        Some(e) => e,
                        None => {
                            let err = |e: msgs::MsgsError| RecordCmdError::Catalogue {
                                topic: spec.name.clone(),
                                message: e.to_string(),
                            };
                            let id = rec.add_channel(
                                &spec.name,
                                spec.ros_type,
                                &spec.ros2msg_schema().map_err(err)?,
                                &spec.offered_qos_profiles_yaml(),
                                &spec.type_hash().map_err(err)?,
                            )?;
                            channels.entry(h.topic.clone()).or_insert((id, 0))
                        }
                    };
                    let received = u64::try_from(h.received_unix_ns).unwrap_or(0);
                    let log_t = received.max(entry.1);
                    entry.1 = log_t;
                    let publish_t = h.source_ns.and_then(|t| u64::try_from(t).ok()).unwrap_or(received);
                    rec.write(entry.0, log_t, publish_t, &h.cdr)?;
                    *counts.entry(h.topic).or_insert(0) += 1;
                }
            }
        }
    })();
    let discarded = listeners.iter().map(|l| (l.name().to_string(), l.discarded())).collect();
    let summary = rec.finish()?;
    result?;
    Ok(RecordReport { summary, counts, unknown, discarded, wall_s: t0.elapsed().as_secs_f64() })
}
