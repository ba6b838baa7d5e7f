//! QoS profiles, and the `offered_qos_profiles` text rosbag2 (Jazzy) stores in MCAP channels.

use std::fmt::Write as _;

/// Reliability policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// Delivery is retried until acknowledged.
    Reliable,
    /// Samples may be lost.
    BestEffort,
}

/// Durability policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Durability {
    /// Late joiners get nothing published before they joined.
    Volatile,
    /// The publisher keeps its last `depth` samples for late joiners ("latched").
    TransientLocal,
}

/// History policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum History {
    /// Keep the last N samples.
    KeepLast(u32),
    /// Keep every sample (bounded by resource limits).
    KeepAll,
}

/// The QoS of a topic endpoint. Deadline, lifespan and liveliness lease are left at their
/// defaults (infinite), liveliness is automatic, as for every endpoint of the twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct QosProfile {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History and depth.
    pub history: History,
}

/// History depth of the twin's command inputs (`drive/command`, the `drive/set` service): a
/// reader keeps this many received commands until the node's transport takes them, 3.3 s of
/// a 10 000 commands/s flood (docs/ICD.md, "Commands and pacing").
pub const COMMAND_HISTORY_DEPTH: u32 = 32_768;

/// History depth of the acknowledgements (`drive/ack`): as many as a reliable writer may have
/// unacknowledged (RustDDS's send window, 8192), 0.8 s of a 10 000 commands/s flood.
pub const ACK_HISTORY_DEPTH: u32 = 8_192;

/// `RMW_DURATION_INFINITE` as rosbag2 writes it: seconds part.
const INFINITE_SEC: u64 = 9_223_372_036;
/// `RMW_DURATION_INFINITE` as rosbag2 writes it: nanoseconds part.
const INFINITE_NSEC: u64 = 854_775_807;

impl QosProfile {
    /// RELIABLE, VOLATILE, keep last `depth`: the twin's sensor and telemetry streams.
    pub const fn reliable(depth: u32) -> Self {
        Self {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            history: History::KeepLast(depth),
        }
    }

    /// RELIABLE, TRANSIENT_LOCAL, keep last 1: latched state.
    pub const fn latched() -> Self {
        Self {
            reliability: Reliability::Reliable,
            durability: Durability::TransientLocal,
            history: History::KeepLast(1),
        }
    }

    /// `rmw_qos_profile_services_default`: RELIABLE, VOLATILE, keep last 10.
    pub const fn services_default() -> Self {
        Self::reliable(10)
    }

    /// History depth (0 for keep-all, as rclcpp reports it).
    pub fn depth(&self) -> u32 {
        match self.history {
            History::KeepLast(n) => n,
            History::KeepAll => 0,
        }
    }

    /// Appends this profile as one item of rosbag2's YAML sequence.
    fn write_rosbag2_yaml(&self, out: &mut String) {
        let history = match self.history {
            History::KeepLast(_) => "keep_last",
            History::KeepAll => "keep_all",
        };
        let reliability = match self.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        let durability = match self.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
        };
        let infinite = format!("\n    sec: {INFINITE_SEC}\n    nsec: {INFINITE_NSEC}");
        let _ = write!(
            out,
            "- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  durability: {durability}\n  deadline:{infinite}\n  lifespan:{infinite}\n  liveliness: automatic\n  liveliness_lease_duration:{infinite}\n  avoid_ros_namespace_conventions: false",
            depth = self.depth(),
        );
    }

    /// This profile as the `offered_qos_profiles` value of an MCAP channel
    /// ([`offered_qos_profiles_yaml`] of a one-element list).
    pub fn rosbag2_yaml(&self) -> String {
        offered_qos_profiles_yaml(std::slice::from_ref(self))
    }
}

/// The `offered_qos_profiles` channel metadata rosbag2 Jazzy writes into MCAP: yaml-cpp's
/// `YAML::Dump` of the list of offered profiles (metadata version 9: policies as strings,
/// durations as `sec`/`nsec`, infinite = 9223372036 s 854775807 ns), no trailing newline.
/// An empty list is `[]`.
pub fn offered_qos_profiles_yaml(profiles: &[QosProfile]) -> String {
    if profiles.is_empty() {
        return "[]".to_string();
    }
    let mut out = String::with_capacity(400 * profiles.len());
    for (i, profile) in profiles.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        profile.write_rosbag2_yaml(&mut out);
    }
    out
}
