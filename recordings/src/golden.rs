//! Golden comparison of two recordings: message by message (topic, log and publish times,
//! sequence, payload bytes) up to a time, naming the first topic, time and field that differ.
//! Used by the golden-run test, which compares a new short run of each shipped protocol with
//! its reference recording (`recordings/reference/`). Sans-IO: it reads bytes.

use std::fmt;

use msgs::dynamic;
use msgs::registry::Registry;

/// One message of a recording, as compared.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Topic name.
    pub topic: String,
    /// Schema (ROS type) name, e.g. `sensor_msgs/msg/Imu`.
    pub schema_name: String,
    /// Channel sequence number.
    pub sequence: u32,
    /// Log time (ns).
    pub log_time_ns: u64,
    /// Publish time (ns).
    pub publish_time_ns: u64,
    /// Payload (CDR with its encapsulation header).
    pub data: Vec<u8>,
}

/// Why a recording could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum GoldenError {
    /// Not a readable MCAP file.
    #[error("{which}: not a readable MCAP recording: {source}")]
    Mcap {
        /// `reference` or `new`.
        which: &'static str,
        /// The reader's error.
        source: mcap::McapError,
    },
}

/// Where two recordings first differ.
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    /// Index of the message (in log-time order, from 0).
    pub index: usize,
    /// Topic of the reference's message there (or the new one's, if the reference ended).
    pub topic: String,
    /// Its log time (ns).
    pub log_time_ns: u64,
    /// What differs: the field path and both values, or the envelope (topic, times, count).
    pub what: String,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "message {}: {} at t = {:.9} s: {}",
            self.index,
            self.topic,
            self.log_time_ns as f64 * 1e-9,
            self.what
        )
    }
}

/// The messages of an MCAP file with log time ≤ `until_ns`, in file order.
pub fn messages_until(
    bytes: &[u8],
    until_ns: u64,
    which: &'static str,
) -> Result<Vec<RecordedMessage>, GoldenError> {
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(bytes).map_err(|source| GoldenError::Mcap { which, source })? {
        let m = m.map_err(|source| GoldenError::Mcap { which, source })?;
        if m.log_time > until_ns {
            continue;
        }
        out.push(RecordedMessage {
            topic: m.channel.topic.clone(),
            schema_name: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
            sequence: m.sequence,
            log_time_ns: m.log_time,
            publish_time_ns: m.publish_time,
            data: m.data.into_owned(),
        });
    }
    Ok(out)
}

/// Compares the messages of `reference` and `new` up to `until_ns`: `None` if they are the
/// same, byte for byte, else the first difference.
pub fn compare(reference: &[u8], new: &[u8], until_ns: u64) -> Result<Option<Difference>, GoldenError> {
    let a = messages_until(reference, until_ns, "reference")?;
    let b = messages_until(new, until_ns, "new")?;
    Ok(first_difference(&a, &b))
}

/// The first difference between two message lists (see [`compare`]).
pub fn first_difference(a: &[RecordedMessage], b: &[RecordedMessage]) -> Option<Difference> {
    for (index, (x, y)) in a.iter().zip(b).enumerate() {
        let at = |what: String| {
            Some(Difference { index, topic: x.topic.clone(), log_time_ns: x.log_time_ns, what })
        };
        if x.topic != y.topic {
            return at(format!(
                "the new recording has {} at t = {:.9} s here",
                y.topic,
                y.log_time_ns as f64 * 1e-9
            ));
        }
        if x.log_time_ns != y.log_time_ns {
            return at(format!("log time {} ns in the new recording", y.log_time_ns));
        }
        if x.publish_time_ns != y.publish_time_ns {
            return at(format!("publish time {} ns, new {} ns", x.publish_time_ns, y.publish_time_ns));
        }
        if x.sequence != y.sequence {
            return at(format!("sequence {}, new {}", x.sequence, y.sequence));
        }
        if x.data != y.data {
            return at(payload_difference(x, y));
        }
    }
    let index = a.len().min(b.len());
    let (longer, which) =
        if a.len() > b.len() { (a, "the new recording lacks it") } else { (b, "only in the new recording") };
    longer.get(index).map(|m| Difference {
        index,
        topic: m.topic.clone(),
        log_time_ns: m.log_time_ns,
        what: format!("{which} ({} messages in the reference, {} in the new)", a.len(), b.len()),
    })
}

/// The first field that differs, decoded with the type's definition.
fn payload_difference(x: &RecordedMessage, y: &RecordedMessage) -> String {
    let decoded =
        Registry::builtin().and_then(|r| dynamic::first_difference(r, &x.schema_name, &x.data, &y.data));
    match decoded {
        Ok(Some((path, old, new))) => format!("field `{path}`: reference {old}, new {new}"),
        Ok(None) => "payload bytes differ in padding only".to_string(),
        Err(e) => {
            let byte = x
                .data
                .iter()
                .zip(&y.data)
                .position(|(p, q)| p != q)
                .unwrap_or(x.data.len().min(y.data.len()));
            format!("payload differs at byte {byte} ({} cannot be decoded: {e})", x.schema_name)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(topic: &str, t: u64, data: Vec<u8>) -> RecordedMessage {
        RecordedMessage {
            topic: topic.into(),
            schema_name: "rosgraph_msgs/msg/Clock".into(),
            sequence: 0,
            log_time_ns: t,
            publish_time_ns: t,
            data,
        }
    }

    fn clock(sec: i32, nanosec: u32) -> Vec<u8> {
        let c = msgs::rosgraph_msgs::Clock { clock: msgs::builtin_interfaces::Time { sec, nanosec } };
        msgs::cdr::encode_cdr(&c).unwrap_or_default()
    }

    #[test]
    fn same_messages_have_no_difference() {
        let a = vec![msg("/clock", 0, clock(0, 0)), msg("/clock", 1, clock(0, 1))];
        assert_eq!(first_difference(&a, &a.clone()), None);
    }

    #[test]
    fn a_changed_field_is_named_with_both_values() {
        let a = vec![msg("/clock", 0, clock(0, 0)), msg("/clock", 1, clock(0, 1))];
        let mut b = a.clone();
        b[1].data = clock(0, 2);
        let d = first_difference(&a, &b).unwrap_or_else(|| panic!("no difference found"));
        assert_eq!((d.index, d.topic.as_str(), d.log_time_ns), (1, "/clock", 1));
        assert_eq!(d.what, "field `clock.nanosec`: reference 1, new 2", "{d}");
    }

    #[test]
    fn topics_times_and_counts_are_compared() {
        let a = vec![msg("/clock", 0, clock(0, 0)), msg("/clock", 5, clock(0, 5))];
        let mut b = a.clone();
        b[1].topic = "/other".into();
        assert!(first_difference(&a, &b).is_some_and(|d| d.index == 1 && d.what.contains("/other")));
        let mut b = a.clone();
        b[0].log_time_ns = 3;
        assert!(first_difference(&a, &b).is_some_and(|d| d.index == 0 && d.what.contains("log time 3")));
        let d = first_difference(&a, &a[..1]).unwrap_or_else(|| panic!("no difference found"));
        assert!(d.index == 1 && d.what.contains("lacks"), "{d}");
        let d = first_difference(&a[..1], &a).unwrap_or_else(|| panic!("no difference found"));
        assert!(d.index == 1 && d.what.contains("only in the new"), "{d}");
    }
}
