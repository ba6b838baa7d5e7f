//! Every shipped protocol has a reference recording, and each replays: into a new MCAP file
//! byte for byte, and onto an in-memory bus with every catalogue topic published.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bridge::bus::{BusError, Incoming, ReplyToken, Transport, TransportStats};
use bridge::replay::{self, BusSink, McapCopySink, ReplayOptions};
use msgs::catalogue::{Catalogue, TopicSpec};
use recordings::{reference_recording, PROTOCOLS};
use testkit::recording::{count_per_topic, messages, metadata};

/// Counts what is published per topic.
struct Counting(Arc<Mutex<BTreeMap<String, u64>>>);

impl Transport for Counting {
    fn name(&self) -> &'static str {
        "memory"
    }
    fn publish(&mut self, topic: &TopicSpec, _stamp_ns: i64, _cdr: &[u8]) -> Result<(), BusError> {
        *self.0.lock().unwrap().entry(topic.name.clone()).or_insert(0) += 1;
        Ok(())
    }
    fn poll(&mut self, _into: &mut Vec<Incoming>) -> Result<(), BusError> {
        Ok(())
    }
    fn respond(&mut self, token: ReplyToken, _response_cdr: &[u8]) -> Result<(), BusError> {
        Err(BusError::UnknownToken { transport: "memory", token: token.0 })
    }
    fn stats(&self) -> TransportStats {
        TransportStats::default()
    }
    fn shutdown(&mut self, _timeout: Duration) -> Result<TransportStats, BusError> {
        Ok(TransportStats::default())
    }
}

#[test]
fn every_reference_recording_replays() {
    let tmp = testkit::temp_dir!("reference-replay");
    let mut total_bytes = 0;
    for protocol in PROTOCOLS {
        let path = reference_recording(protocol);
        let bytes = replay::load(&path)
            .unwrap_or_else(|e| panic!("{e} (regenerate with scripts/ci/make-reference-recordings.sh)"));
        total_bytes += bytes.len();
        let source = messages(&bytes);
        let meta = metadata(&bytes);
        let meta = &meta[0];
        assert_eq!(meta.name, "spacegrains");
        assert_eq!(meta.metadata["protocol"], protocol.name, "{}", path.display());
        for key in ["cell_width_x_m", "cell_width_y_m", "cell_vessel_height_m", "cell_piston_gap_m"] {
            assert!(meta.metadata.contains_key(key), "{}: metadata lacks {key}", protocol.name);
        }
        // The 31-parabola flight records at 10 Hz, without grains, and its science at 2 Hz: its
        // first 0.1 s has neither grains nor science.
        let sparse = protocol.name == "parabolic-flight-31";
        let mut topics = vec!["/clock", "/spacegrains/piston/bottom/state", "/spacegrains/gravity"];
        if !sparse {
            topics.extend(["/spacegrains/cell/grains", "/spacegrains/science"]);
        }
        for topic in topics {
            assert!(source.iter().any(|m| m.topic == topic), "{}: no {topic}", protocol.name);
        }

        // Into a new MCAP file: the same messages, byte for byte.
        let out = tmp.join(format!("{}.mcap", protocol.name));
        let mut copy = McapCopySink::new(&out);
        let log: Arc<Mutex<BTreeMap<String, u64>>> = Arc::default();
        let mut bus = BusSink::new(vec![Box::new(Counting(log.clone()))], Catalogue::default());
        let options = ReplayOptions { rate: None, ..Default::default() };
        let report = replay::replay(&path, &bytes, &options, &mut [&mut copy, &mut bus]).unwrap();
        assert!(report.truncated.is_none(), "{}: {:?}", protocol.name, report.truncated);
        assert_eq!(report.messages as usize, source.len());
        assert_eq!(messages(&std::fs::read(&out).unwrap()), source, "{}: copy differs", protocol.name);

        // Onto the bus: every message of the twin's recording is a catalogue topic.
        assert!(bus.not_on_bus.is_empty(), "{}: {:?}", protocol.name, bus.not_on_bus);
        assert_eq!(*log.lock().unwrap(), count_per_topic(&source), "{}: published per topic", protocol.name);
    }
    // A few MiB in all: nine protocols of 0.1 s, 0.03–2.3 MB each (both cameras' frames are most
    // of it), 11.0 MB with the Falcon N = 6800 one.
    assert!(total_bytes < 12 << 20, "reference recordings take {total_bytes} bytes");
}
