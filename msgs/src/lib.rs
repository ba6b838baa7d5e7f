//! # msgs — the SpaceGrains twin's interface
//!
//! The message types the twin speaks (standard ROS 2 Jazzy types and `spacegrains_msgs`),
//! their CDR encoding, and everything a transport or recorder needs to present them as a
//! ROS 2 node would: DDS type names, REP 2011 (RIHS01) type hashes, rosbag2's ros2msg schema
//! text, QoS, and the catalogue of topics of `docs/ICD.md`.
//!
//! The source of truth is the set of `.msg`/`.srv` files under `msgs/msg_defs/` (the standard
//! ones copied verbatim from ROS 2 Jazzy). They are embedded at compile time and parsed on
//! first use ([`Registry::builtin`]); names, schemas and hashes are derived from them, and
//! the tests check the hand-written Rust types against them field by field.
//!
//! ```
//! use msgs::{decode_cdr, encode_cdr, std_msgs, RosMessage};
//! let msg = std_msgs::String { data: "hello".into() };
//! let bytes = encode_cdr(&msg)?;
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
//! assert_eq!(decode_cdr::<std_msgs::String>(&bytes)?, msg);
//! assert_eq!(
//!     msgs::type_hash(std_msgs::String::ROS_NAME)?,
//!     "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
//! );
//! # Ok::<(), msgs::MsgsError>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod builtin_interfaces;
pub mod catalogue;
pub mod cdr;
pub mod diagnostic_msgs;
pub mod dynamic;
mod error;
pub mod geometry_msgs;
pub mod idl;
pub mod qos;
pub mod registry;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod spacegrains_msgs;
pub mod std_msgs;

#[cfg(test)]
mod tests;

pub use catalogue::{
    Camera, Catalogue, Direction, Piston, Rate, TopicKey, TopicSpec, Wall, DEFAULT_NAMESPACE,
};
pub use cdr::{decode_cdr, encode_cdr, CDR_LE_HEADER};
pub use error::MsgsError;
pub use qos::{offered_qos_profiles_yaml, Durability, History, QosProfile, Reliability};
pub use registry::{
    dds_type_name, definition_text, ros2msg_schema, type_hash, type_info, Registry, TypeInfo,
};

/// A Rust type that is a ROS 2 message: it (de)serialises with serde in ROS field order, so
/// [`encode_cdr`] writes exactly what an rmw implementation puts on the wire.
pub trait RosMessage: serde::Serialize + serde::de::DeserializeOwned {
    /// ROS name of the type, e.g. `sensor_msgs/msg/Imu`.
    const ROS_NAME: &'static str;

    /// DDS type name, type hash and schema text of the type (from the built-in registry).
    ///
    /// # Errors
    /// As [`registry::type_info`].
    fn type_info() -> Result<TypeInfo, MsgsError> {
        registry::type_info(Self::ROS_NAME)
    }
}

/// Implements [`RosMessage`] for a type.
macro_rules! ros_message {
    ($ty:ty, $name:literal) => {
        impl $crate::RosMessage for $ty {
            const ROS_NAME: &'static str = $name;
        }
    };
}
pub(crate) use ros_message;
