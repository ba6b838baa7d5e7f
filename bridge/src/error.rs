//! Errors owned by the bridge: callers see these, never the transport's or the MCAP library's.

use std::io;
use std::path::PathBuf;

/// Everything that can go wrong while recording an MCAP file.
///
/// The MCAP library's own error type is not part of this API: I/O failures keep their
/// [`io::Error`] (reachable through [`std::error::Error::source`]), anything else the library
/// reports is carried as text in [`RecordError::Mcap`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The recording file could not be created (missing directory, permissions, ...).
    #[error("cannot create recording file {}", path.display())]
    Create {
        /// The path that was asked for.
        path: PathBuf,
        /// Why the operating system refused.
        source: io::Error,
    },

    /// Writing to the recording failed (disk full, device error, ...). The recorder stops:
    /// every later call returns [`RecordError::Stopped`]. What was chunked before stays readable.
    #[error("cannot write recording file {}", path.display())]
    Io {
        /// The recording's path.
        path: PathBuf,
        /// The operating system's error.
        source: io::Error,
    },

    /// An earlier write error stopped this recorder; nothing more is written.
    #[error(
        "recording {} stopped after an earlier write error; it is readable up to its last complete chunk",
        path.display()
    )]
    Stopped {
        /// The recording's path.
        path: PathBuf,
    },

    /// A schema name was added again with a different definition text.
    #[error("schema {name} was already added with a different definition")]
    SchemaConflict {
        /// The ROS type name, e.g. `sensor_msgs/msg/Imu`.
        name: String,
    },

    /// A topic was added again with a different type, QoS profile or type hash.
    #[error("topic {topic} was already added with a different type, QoS profile or type hash")]
    TopicConflict {
        /// The ROS topic name.
        topic: String,
    },

    /// An argument failed validation at the recorder's edge.
    #[error("invalid {what} {value:?}: {reason}")]
    Invalid {
        /// Which argument: `topic`, `schema name`, `type hash`, `CDR payload`, ...
        what: &'static str,
        /// The offending value (payloads are shown by their first bytes).
        value: String,
        /// What a valid value looks like.
        reason: &'static str,
    },

    /// The channel id was not issued by this recorder.
    #[error("channel id {id} was not issued by this recorder")]
    UnknownChannel {
        /// The raw id.
        id: u16,
    },

    /// More channels than the MCAP writer can number ([`crate::record::MAX_CHANNELS`]).
    #[error(
        "too many channels: a recording holds at most 65534 (MCAP channel ids are u16 and the writer \
         numbers them from 1)"
    )]
    TooManyChannels,

    /// Any other error reported by the MCAP writer.
    #[error("MCAP writer error on {}: {message}", path.display())]
    Mcap {
        /// The recording's path.
        path: PathBuf,
        /// The MCAP library's description.
        message: String,
    },
}
