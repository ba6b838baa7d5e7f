//! MCAP recordings read back with the `mcap` crate's own reader, as the tests compare them:
//! every message with its topic, per-topic counts, the summary's statistics, the metadata.

use std::collections::BTreeMap;
use std::path::Path;

/// One message of a recording, as the `mcap` crate's reader yields it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    pub topic: String,
    /// Per-channel sequence number.
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    /// The payload (CDR).
    pub data: Vec<u8>,
}

/// Reads the file at `path`.
pub fn read(path: impl AsRef<Path>) -> Vec<u8> {
    let path = path.as_ref();
    std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// Every message of a recording, in file order (`mcap::MessageStream`); panics on a read error.
pub fn messages(bytes: &[u8]) -> Vec<Message> {
    mcap::MessageStream::new(bytes)
        .expect("an MCAP file")
        .map(|m| {
            let m = m.expect("a readable message");
            Message {
                topic: m.channel.topic.clone(),
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
            }
        })
        .collect()
}

/// The messages of a recording per topic, each topic's in file order.
pub fn messages_by_topic(bytes: &[u8]) -> BTreeMap<String, Vec<Message>> {
    let mut out: BTreeMap<String, Vec<Message>> = BTreeMap::new();
    for m in messages(bytes) {
        out.entry(m.topic.clone()).or_default().push(m);
    }
    out
}

/// How many of `messages` are on each topic.
pub fn count_per_topic<'a>(messages: impl IntoIterator<Item = &'a Message>) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    for m in messages {
        *out.entry(m.topic.clone()).or_insert(0) += 1;
    }
    out
}

/// The summary of a finished recording (panics if it has none).
pub fn summary(bytes: &[u8]) -> mcap::Summary {
    mcap::Summary::read(bytes).expect("a readable summary").expect("the recording has a summary")
}

/// Messages per topic, from a summary's statistics.
pub fn summary_counts(summary: &mcap::Summary) -> BTreeMap<String, u64> {
    let stats = summary.stats.as_ref().expect("the summary has statistics");
    stats.channel_message_counts.iter().map(|(id, n)| (summary.channels[id].topic.clone(), *n)).collect()
}

/// Messages per topic of the finished recording at `path`, from its summary's statistics.
pub fn message_counts(path: impl AsRef<Path>) -> BTreeMap<String, u64> {
    summary_counts(&summary(&read(path)))
}

/// The metadata records of a finished recording, in the summary's order.
pub fn metadata(bytes: &[u8]) -> Vec<mcap::records::Metadata> {
    summary(bytes)
        .metadata_indexes
        .iter()
        .map(|index| mcap::read::metadata(bytes, index).expect("a readable metadata record"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use std::io::Cursor;

    fn two_topics() -> Vec<u8> {
        let mut w = mcap::Writer::new(Cursor::new(Vec::new())).expect("a writer");
        let schema = w.add_schema("std_msgs/msg/String", "ros2msg", b"string data\n").expect("a schema");
        let a = w.add_channel(schema, "/a", "cdr", &BTreeMap::new()).expect("a channel");
        let b = w.add_channel(schema, "/b", "cdr", &BTreeMap::new()).expect("a channel");
        for i in 0..5u32 {
            let header = |channel_id| mcap::records::MessageHeader {
                channel_id,
                sequence: i + 1,
                log_time: u64::from(i) * 10,
                publish_time: u64::from(i) * 10 + 1,
            };
            w.write_to_known_channel(&header(a), &[i as u8]).expect("a message");
            if i % 2 == 0 {
                w.write_to_known_channel(&header(b), &[0xb0 + i as u8]).expect("a message");
            }
        }
        w.write_metadata(&mcap::records::Metadata {
            name: "spacegrains".into(),
            metadata: BTreeMap::from([("seed".to_string(), "7".to_string())]),
        })
        .expect("metadata");
        w.finish().expect("finished");
        w.into_inner().into_inner()
    }

    #[test]
    fn messages_counts_and_metadata_read_back() {
        let bytes = two_topics();
        let all = messages(&bytes);
        assert_eq!(all.len(), 8);
        assert_eq!(
            all[0],
            Message { topic: "/a".into(), sequence: 1, log_time: 0, publish_time: 1, data: vec![0] }
        );
        let counts = count_per_topic(&all);
        assert_eq!(counts, BTreeMap::from([("/a".to_string(), 5), ("/b".to_string(), 3)]));
        assert_eq!(summary_counts(&summary(&bytes)), counts);
        let by_topic = messages_by_topic(&bytes);
        assert_eq!(by_topic["/b"].iter().map(|m| m.log_time).collect::<Vec<_>>(), [0, 20, 40]);
        let meta = metadata(&bytes);
        assert_eq!(meta.len(), 1);
        assert_eq!(meta[0].name, "spacegrains");
        assert_eq!(meta[0].metadata["seed"], "7");
    }
}
