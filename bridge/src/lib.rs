//! The twin's bridge to the outside world: sinks that take the twin's serialised ROS 2
//! messages and record or publish them.
//!
//! | module | what |
//! |---|---|
//! | [`record`] | in-process MCAP recorder in the rosbag2 convention (ICD, "Recordings (MCAP)") |
//! | [`bus`] | the contract between the twin and a network transport (DDS, Zenoh) |
//! | [`transports`] | opens the transports and listeners a command line asks for (the one module that knows them all) |
//! | [`record_cmd`] | `bridge record`: what the bus carries, into MCAP |
//! | `dds` | ROS 2 over DDS: `DdsTransport`, `DdsListener` (feature `dds`) |
//! | [`rmw_zenoh`] | rmw_zenoh's key expressions, liveliness tokens and attachment (always built) |
//! | `zenoh` | the Zenoh transport and listener (cargo feature `zenoh`) |
//! | `rerun_sink` (feature `rerun`) | logs the same messages to a Rerun viewer or `.rrd` file (speed classes from `granular`) |
//! | `pus` | the CCSDS / PUS-C gateway over UDP or TCP, and its XTCE database (feature `pus`, docs/pus.md) |
//! | [`replay`] | reads MCAP recordings (damaged ones too) and replays them onto the bus, into a new MCAP file or into Rerun |
//!
//! The bridge owns its error types ([`RecordError`]); the libraries it uses stay out of its API.

#![warn(missing_docs)]

pub mod bus;
#[cfg(feature = "dds")]
pub mod dds;
pub mod error;
#[cfg(feature = "pus")]
pub mod pus;
pub mod record;
pub mod record_cmd;
pub mod replay;
#[cfg(feature = "rerun")]
pub mod rerun_sink;
pub mod rmw_zenoh;
pub mod transports;
#[cfg(feature = "zenoh")]
pub mod zenoh;

pub use bus::{
    BusConfig, BusError, Heard, Incoming, Listener, RawPacket, ReplyToken, Transport, TransportStats,
};
pub use error::RecordError;
pub use record::{ChannelId, McapRecorder, RecorderOptions, RecordingSummary, TopicSummary};
