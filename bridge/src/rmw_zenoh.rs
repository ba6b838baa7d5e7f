//! The rmw_zenoh wire conventions (ros2/rmw_zenoh `docs/design.md`, Jazzy/Rolling), as plain
//! functions on strings and bytes: data key expressions, liveliness tokens with their QoS chunk,
//! and the per-message attachment. No Zenoh dependency, so these build and are tested without
//! the `zenoh` feature; [`crate::zenoh`] uses them on the wire.
//!
//! | what | format |
//! |---|---|
//! | data / service key | `<domain>/<name without leading slash>/<DDS type name>/<RIHS01 hash>` |
//! | node token | `@ros2_lv/<domain>/<zid>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node>` |
//! | entity token | node token's fields with `<entity_id>`, kind `MP`/`MS`/`SS`/`SC`, then `/<name>/<type>/<hash>/<qos>` |
//! | attachment | `i64` sequence number LE, `i64` source time (ns since the Unix epoch) LE, `0x10`, 16-byte GID |
//!
//! Mangled names replace every `/` by `%`; an empty name (no namespace, no enclave) is `%`.

use msgs::qos::{Durability, History, QosProfile, Reliability};

/// First chunk of every rmw_zenoh liveliness token (a hermetic Zenoh namespace: `*` and `**`
/// never match it).
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// Length of a ROS 2 GID on rmw_zenoh (`RMW_GID_STORAGE_SIZE`).
pub const GID_LEN: usize = 16;

/// Length of an encoded [`Attachment`]: 8 + 8 + 1 + 16 bytes.
pub const ATTACHMENT_LEN: usize = 8 + 8 + 1 + GID_LEN;

/// Kind of a graph entity, as the token's `<entity_kind>` chunk spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EntityKind {
    /// `NN`: a node.
    Node,
    /// `MP`: a message publisher.
    Publisher,
    /// `MS`: a message subscription.
    Subscription,
    /// `SS`: a service server.
    ServiceServer,
    /// `SC`: a service client.
    ServiceClient,
}

impl EntityKind {
    /// The two-letter code of the token.
    pub fn code(self) -> &'static str {
        match self {
            Self::Node => "NN",
            Self::Publisher => "MP",
            Self::Subscription => "MS",
            Self::ServiceServer => "SS",
            Self::ServiceClient => "SC",
        }
    }
}

/// A ROS name with each `/` replaced by `%`; the empty name and `/` give `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() || name == "/" {
        return "%".to_string();
    }
    name.replace('/', "%")
}

/// Data (or service) key expression: `<domain>/<name without its leading slash>/<DDS type
/// name>/<type hash>`, e.g. `0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66…`.
pub fn data_key(domain_id: u32, ros_name: &str, dds_type_name: &str, type_hash: &str) -> String {
    let name = ros_name.strip_prefix('/').unwrap_or(ros_name);
    format!("{domain_id}/{name}/{dds_type_name}/{type_hash}")
}

/// rmw_zenoh's default history depth.
const DEFAULT_DEPTH: u32 = 42;

/// The QoS chunk of an entity token, as rmw_zenoh's `qos_to_keyexpr`:
/// `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`,
/// each field left empty when it equals rmw_zenoh's default (RELIABLE, VOLATILE, KEEP_LAST,
/// depth 42, infinite durations, AUTOMATIC liveliness), else the `rmw_qos_*_policy_e` value
/// (BEST_EFFORT 2, TRANSIENT_LOCAL 1, KEEP_ALL 2). The twin's deadline, lifespan, liveliness
/// and lease are always the defaults, so those chunks are empty:
/// `QosProfile::reliable(10)` gives `::,10:,:,:,,`.
pub fn qos_keyexpr(qos: &QosProfile) -> String {
    let reliability = match qos.reliability {
        Reliability::Reliable => String::new(),
        Reliability::BestEffort => "2".to_string(),
    };
    let durability = match qos.durability {
        Durability::Volatile => String::new(),
        Durability::TransientLocal => "1".to_string(),
    };
    // KEEP_ALL is RMW_QOS_POLICY_HISTORY_KEEP_ALL (2); its depth as rclcpp reports it is 0.
    let (history, depth) = match qos.history {
        History::KeepLast(n) => (String::new(), n),
        History::KeepAll => ("2".to_string(), 0),
    };
    let depth = if depth == DEFAULT_DEPTH { String::new() } else { depth.to_string() };
    // Deadline, lifespan and lease are infinite and liveliness AUTOMATIC: the defaults, so
    // their fields stay empty.
    format!("{reliability}:{durability}:{history},{depth}:,:,:,,")
}

/// Identity of the node an entity belongs to, as its liveliness tokens spell it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeIdentity {
    /// ROS domain.
    pub domain_id: u32,
    /// Zenoh session id, lowercase hex as `ZenohId`'s `Display` writes it.
    pub session_id: String,
    /// Id of the node within the session (context).
    pub node_id: u64,
    /// SROS enclave (`""` or `/` when not set).
    pub enclave: String,
    /// Namespace of the node, e.g. `/spacegrains` (`""` or `/` for none).
    pub namespace: String,
    /// Node name, e.g. `spacegrains_twin`.
    pub node_name: String,
}

impl NodeIdentity {
    /// Common prefix of every token of this node, up to and including `<entity_kind>`.
    fn prefix(&self, entity_id: u64, kind: EntityKind) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{}/{}/{}/{}",
            self.domain_id,
            self.session_id,
            self.node_id,
            kind.code(),
            mangle(&self.enclave),
            mangle(&self.namespace),
            self.node_name
        )
    }

    /// The node's own token: `@ros2_lv/<domain>/<zid>/<node_id>/<node_id>/NN/<enclave>/<ns>/<node>`.
    pub fn node_token(&self) -> String {
        self.prefix(self.node_id, EntityKind::Node)
    }

    /// Token of a publisher, subscription, service server or client of this node:
    /// `…/<entity_id>/<kind>/<enclave>/<ns>/<node>/<mangled name>/<DDS type>/<hash>/<qos>`.
    pub fn entity_token(
        &self,
        entity_id: u64,
        kind: EntityKind,
        ros_name: &str,
        dds_type_name: &str,
        type_hash: &str,
        qos: &QosProfile,
    ) -> String {
        format!(
            "{}/{}/{dds_type_name}/{type_hash}/{}",
            self.prefix(entity_id, kind),
            mangle(ros_name),
            qos_keyexpr(qos)
        )
    }
}

/// The attachment rmw_zenoh sends with every message, request and reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per-publisher (or per-client) sequence number, from 1.
    pub sequence_number: i64,
    /// Source time stamp, ns since the Unix epoch.
    pub source_timestamp_ns: i64,
    /// GID of the publisher (for requests and replies: of the client).
    pub source_gid: [u8; GID_LEN],
}

/// Why bytes are not an rmw_zenoh attachment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// The attachment is not 33 bytes long.
    #[error("rmw_zenoh attachment: expected {ATTACHMENT_LEN} bytes, got {0}")]
    Length(usize),
    /// The GID length byte is not 16.
    #[error("rmw_zenoh attachment: GID length byte is {0}, expected {GID_LEN}")]
    GidLength(u8),
}

impl Attachment {
    /// The 33 bytes: sequence number (`i64` LE), source time stamp (`i64` LE), GID length
    /// (one byte, 16: a LEB128 length as Zenoh's serializer writes it), then the GID.
    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        out[0..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        out[16] = GID_LEN as u8;
        out[17..].copy_from_slice(&self.source_gid);
        out
    }

    /// Parses the 33 bytes of [`Attachment::encode`].
    ///
    /// # Errors
    /// [`AttachmentError`] naming the wrong length.
    pub fn decode(bytes: &[u8]) -> Result<Self, AttachmentError> {
        if bytes.len() != ATTACHMENT_LEN {
            return Err(AttachmentError::Length(bytes.len()));
        }
        if bytes[16] as usize != GID_LEN {
            return Err(AttachmentError::GidLength(bytes[16]));
        }
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&bytes[0..8]);
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&bytes[8..16]);
        let mut source_gid = [0u8; GID_LEN];
        source_gid.copy_from_slice(&bytes[17..]);
        Ok(Self {
            sequence_number: i64::from_le_bytes(seq),
            source_timestamp_ns: i64::from_le_bytes(ts),
            source_gid,
        })
    }
}

/// A 16-byte GID for an entity, derived from its liveliness token (unique per session, entity
/// id and name): the first 16 bytes of a 64-bit FNV-1a pair over the token.
pub fn gid_from_token(token: &str) -> [u8; GID_LEN] {
    let fnv = |seed: u64| {
        let mut h = seed;
        for b in token.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    };
    let mut gid = [0u8; GID_LEN];
    gid[..8].copy_from_slice(&fnv(0xcbf2_9ce4_8422_2325).to_le_bytes());
    gid[8..].copy_from_slice(&fnv(0x8422_2325_cbf2_9ce4).to_le_bytes());
    gid
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// `std_msgs/msg/String`'s hash, as published (TEST-VECTORS.md, rmw_zenoh design.md).
    const STRING_HASH: &str = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
    /// `example_interfaces/srv/AddTwoInts`'s hash, as in rmw_zenoh's design.md.
    const ADD_TWO_INTS_HASH: &str = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a";

    #[test]
    fn data_keys_match_the_design_doc_examples() {
        // rmw_zenoh docs/design.md, "Topic and Service name mapping to Zenoh key expressions".
        assert_eq!(
            data_key(0, "/chatter", "std_msgs::msg::dds_::String_", STRING_HASH),
            "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            data_key(0, "/robot1/chatter", "std_msgs::msg::dds_::String_", STRING_HASH),
            "0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            data_key(2, "/add_two_ints", "example_interfaces::srv::dds_::AddTwoInts_", ADD_TWO_INTS_HASH),
            "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
        );
    }

    #[test]
    fn catalogue_keys_use_the_dds_type_name_and_published_hash() {
        let catalogue = msgs::Catalogue::default();
        let accel = catalogue.get(msgs::TopicKey::PistonAccel(msgs::Piston::Bottom)).unwrap();
        let key = data_key(0, &accel.name, &accel.dds_type_name().unwrap(), &accel.type_hash().unwrap());
        // docs/ICD.md, Zenoh; the Imu hash is TEST-VECTORS.md's.
        assert_eq!(
            key,
            "0/spacegrains/piston/bottom/accel/sensor_msgs::msg::dds_::Imu_/RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"
        );
        let set = catalogue.get(msgs::TopicKey::DriveSet).unwrap();
        let key = data_key(7, &set.name, &set.dds_type_name().unwrap(), &set.type_hash().unwrap());
        assert!(
            key.starts_with("7/spacegrains/drive/set/spacegrains_msgs::srv::dds_::SetDrive_/RIHS01_"),
            "{key}"
        );
    }

    fn ids(domain_id: u32, zid: &str, node: &str) -> NodeIdentity {
        NodeIdentity {
            domain_id,
            session_id: zid.to_string(),
            node_id: 0,
            enclave: String::new(),
            namespace: String::new(),
            node_name: node.to_string(),
        }
    }

    #[test]
    fn liveliness_tokens_match_the_design_doc_examples() {
        // rmw_zenoh docs/design.md, "Graph Cache", examples with demo_nodes_cpp (domain 2).
        let listener = ids(2, "aac3178e146ba6f1fc6e6a4085e77f21", "listener");
        assert_eq!(listener.node_token(), "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener");
        let string = "std_msgs::msg::dds_::String_";
        assert_eq!(
            listener.entity_token(10, EntityKind::Subscription, "/chatter", string, STRING_HASH, &QosProfile::reliable(10)),
            "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
        );
        let talker = ids(2, "8b20917502ee955ac4476e0266340d5c", "talker");
        assert_eq!(
            talker.entity_token(10, EntityKind::Publisher, "/chatter", string, STRING_HASH, &QosProfile::reliable(7)),
            "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
        );
        let server = ids(2, "f9980ee0495eaafb3e38f0d19e2eae12", "add_two_ints_server");
        let add = "example_interfaces::srv::dds_::AddTwoInts_";
        assert_eq!(
            server.entity_token(10, EntityKind::ServiceServer, "/add_two_ints", add, ADD_TWO_INTS_HASH, &QosProfile::services_default()),
            "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
        );
        let client = ids(2, "e1dc8d1b45ae8717fce78689cc655685", "add_two_ints_client");
        assert_eq!(
            client.entity_token(10, EntityKind::ServiceClient, "/add_two_ints", add, ADD_TWO_INTS_HASH, &QosProfile::services_default()),
            "@ros2_lv/2/e1dc8d1b45ae8717fce78689cc655685/0/10/SC/%/%/add_two_ints_client/%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
        );
    }

    #[test]
    fn namespaced_tokens_mangle_namespace_and_topic() {
        let node = NodeIdentity { namespace: "/spacegrains".into(), ..ids(0, "1f", "spacegrains_twin") };
        assert_eq!(node.node_token(), "@ros2_lv/0/1f/0/0/NN/%/%spacegrains/spacegrains_twin");
        let token = node.entity_token(
            3,
            EntityKind::Publisher,
            "/spacegrains/drive/state",
            "spacegrains_msgs::msg::dds_::DriveState_",
            "RIHS01_x",
            &QosProfile::latched(),
        );
        assert_eq!(
            token,
            "@ros2_lv/0/1f/0/3/MP/%/%spacegrains/spacegrains_twin/%spacegrains%drive%state/spacegrains_msgs::msg::dds_::DriveState_/RIHS01_x/:1:,1:,:,:,,"
        );
    }

    #[test]
    fn qos_chunk_encodes_only_non_defaults() {
        assert_eq!(qos_keyexpr(&QosProfile::reliable(10)), "::,10:,:,:,,");
        assert_eq!(qos_keyexpr(&QosProfile::reliable(42)), "::,:,:,:,,");
        assert_eq!(qos_keyexpr(&QosProfile::latched()), ":1:,1:,:,:,,");
        let sensor = QosProfile { reliability: Reliability::BestEffort, ..QosProfile::reliable(5) };
        assert_eq!(qos_keyexpr(&sensor), "2::,5:,:,:,,");
        let all = QosProfile { history: History::KeepAll, ..QosProfile::reliable(1) };
        assert_eq!(qos_keyexpr(&all), "::2,0:,:,:,,");
    }

    #[test]
    fn attachment_layout_is_seq_time_len_gid() {
        let gid: [u8; 16] = core::array::from_fn(|i| i as u8 + 0xa0);
        let a =
            Attachment { sequence_number: 0x0102_0304_0506_0708, source_timestamp_ns: -2, source_gid: gid };
        let bytes = a.encode();
        assert_eq!(&bytes[0..8], &[8, 7, 6, 5, 4, 3, 2, 1]);
        assert_eq!(&bytes[8..16], &[0xfe, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        assert_eq!(bytes[16], 16);
        assert_eq!(&bytes[17..], &gid);
        assert_eq!(Attachment::decode(&bytes).unwrap(), a);
        assert_eq!(Attachment::decode(&bytes[..32]), Err(AttachmentError::Length(32)));
        let mut bad = bytes;
        bad[16] = 15;
        assert_eq!(Attachment::decode(&bad), Err(AttachmentError::GidLength(15)));
    }

    #[test]
    fn gids_differ_between_entities() {
        let a = gid_from_token("@ros2_lv/0/1f/0/1/MP/%/%/n/%a/T/H/::,10:,:,:,,");
        let b = gid_from_token("@ros2_lv/0/1f/0/2/MP/%/%/n/%a/T/H/::,10:,:,:,,");
        assert_ne!(a, b);
        assert_eq!(a, gid_from_token("@ros2_lv/0/1f/0/1/MP/%/%/n/%a/T/H/::,10:,:,:,,"));
    }
}
