//! The catalogue of every topic and service of the twin's interface (docs/ICD.md), in code.
//!
//! Build one with [`Catalogue::new`] for a namespace (default [`DEFAULT_NAMESPACE`]); each
//! entry is a [`TopicSpec`] with the ROS name, type, default rate, QoS and direction, and can
//! give the DDS names, the type hash and the MCAP channel metadata a recorder writes.

use std::collections::BTreeMap;

use crate::qos::{QosProfile, ACK_HISTORY_DEPTH, COMMAND_HISTORY_DEPTH};
use crate::registry::{dds_type_name, Registry};
use crate::{
    diagnostic_msgs, geometry_msgs, rosgraph_msgs, sensor_msgs, spacegrains_msgs, MsgsError, RosMessage,
};

/// Default namespace of the twin's topics.
pub const DEFAULT_NAMESPACE: &str = "/spacegrains";

/// A piston of the cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Piston {
    /// The bottom piston (z < 0).
    Bottom,
    /// The top piston (z > 0).
    Top,
}

impl Piston {
    /// Both pistons, bottom first.
    pub const ALL: [Piston; 2] = [Piston::Bottom, Piston::Top];

    /// Name in topic names: `bottom`, `top`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Bottom => "bottom",
            Self::Top => "top",
        }
    }

    /// Value of `DriveCommand.piston` addressing this piston alone.
    pub fn drive_code(self) -> u8 {
        match self {
            Self::Bottom => spacegrains_msgs::DriveCommand::PISTON_BOTTOM,
            Self::Top => spacegrains_msgs::DriveCommand::PISTON_TOP,
        }
    }
}

/// A wall of the cell (the piston faces are the bottom and top walls).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Wall {
    /// Bottom piston face.
    Bottom,
    /// Top piston face.
    Top,
    /// Side wall at -x.
    XMinus,
    /// Side wall at +x.
    XPlus,
    /// Side wall at -y.
    YMinus,
    /// Side wall at +y.
    YPlus,
}

impl Wall {
    /// All walls, in `Impact.WALL_*` order.
    pub const ALL: [Wall; 6] =
        [Wall::Bottom, Wall::Top, Wall::XMinus, Wall::XPlus, Wall::YMinus, Wall::YPlus];

    /// Name in topic names: `bottom`, `top`, `x_minus`, `x_plus`, `y_minus`, `y_plus`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Bottom => "bottom",
            Self::Top => "top",
            Self::XMinus => "x_minus",
            Self::XPlus => "x_plus",
            Self::YMinus => "y_minus",
            Self::YPlus => "y_plus",
        }
    }

    /// Value of `Impact.wall` for this wall.
    pub fn impact_code(self) -> u8 {
        use spacegrains_msgs::Impact;
        match self {
            Self::Bottom => Impact::WALL_BOTTOM,
            Self::Top => Impact::WALL_TOP,
            Self::XMinus => Impact::WALL_X_MINUS,
            Self::XPlus => Impact::WALL_X_PLUS,
            Self::YMinus => Impact::WALL_Y_MINUS,
            Self::YPlus => Impact::WALL_Y_PLUS,
        }
    }
}

/// A camera of the instrument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Camera {
    /// Camera `a`, looking along x.
    A,
    /// Camera `b`, looking along y.
    B,
}

impl Camera {
    /// Both cameras.
    pub const ALL: [Camera; 2] = [Camera::A, Camera::B];

    /// Name in topic names: `a`, `b`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::A => "a",
            Self::B => "b",
        }
    }
}

/// Identifies one entry of the catalogue without string matching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicKey {
    /// `/clock`
    Clock,
    /// `<ns>/cell/grains`
    CellGrains,
    /// `<ns>/piston/<p>/accel`
    PistonAccel(Piston),
    /// `<ns>/piston/<p>/accel/samples`
    PistonAccelSamples(Piston),
    /// `<ns>/piston/<p>/state`
    PistonState(Piston),
    /// `<ns>/wall/<w>/force`
    WallForce(Wall),
    /// `<ns>/wall/<w>/force/samples`
    WallForceSamples(Wall),
    /// `<ns>/wall/<w>/impacts`
    WallImpacts(Wall),
    /// `<ns>/camera/<c>/image_raw`
    CameraImage(Camera),
    /// `<ns>/camera/<c>/camera_info`
    CameraInfo(Camera),
    /// `<ns>/gravity`
    Gravity,
    /// `<ns>/drive/state`
    DriveState,
    /// `<ns>/drive/ack`
    DriveAck,
    /// `<ns>/science`
    Science,
    /// `<ns>/protocol/events`
    ProtocolEvents,
    /// `/diagnostics`
    Diagnostics,
    /// `<ns>/drive/command` (subscribed)
    DriveCommand,
    /// `<ns>/drive/set` (service)
    DriveSet,
    /// `<ns>/pus/packets` (recorded only: the PUS gateway's TCs and TMs)
    PusPackets,
}

/// Which way an entry goes, seen from the twin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// The twin publishes the topic.
    Published,
    /// The twin subscribes to the topic.
    Subscribed,
    /// The twin serves the service.
    Service,
    /// The twin writes it to its recording only; no transport carries it (the PUS gateway's
    /// raw packets, which went to the ground on their own link).
    Recorded,
}

/// Default rate of an entry, in simulated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rate {
    /// Published periodically at `hz` messages per simulated second.
    Periodic {
        /// Messages per second of simulated time.
        hz: f64,
    },
    /// Published (or expected) when something happens: a command, an event, a call.
    OnEvent,
}

/// One topic or service of the interface.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    /// Which entry this is.
    pub key: TopicKey,
    /// Full ROS name, e.g. `/spacegrains/piston/bottom/accel`.
    pub name: String,
    /// ROS type, e.g. `sensor_msgs/msg/Imu` (`pkg/srv/T` for the service).
    pub ros_type: &'static str,
    /// Default rate.
    pub rate: Rate,
    /// QoS the twin offers (publishers) or requests (subscription, service).
    pub qos: QosProfile,
    /// Published, subscribed or service.
    pub direction: Direction,
    /// One line on what it carries.
    pub description: &'static str,
}

impl TopicSpec {
    /// DDS type name, e.g. `sensor_msgs::msg::dds_::Imu_` (for the service:
    /// `pkg::srv::dds_::T_`; the request and reply types add `Request_` / `Response_`).
    ///
    /// # Errors
    /// [`MsgsError::InvalidTypeName`] (not for catalogue entries).
    pub fn dds_type_name(&self) -> Result<String, MsgsError> {
        dds_type_name(self.ros_type)
    }

    /// DDS topic name(s): `rt<name>` for a topic; `rq<name>Request` and `rr<name>Reply` for
    /// the service.
    pub fn dds_topic_names(&self) -> Vec<String> {
        match self.direction {
            Direction::Service => vec![format!("rq{}Request", self.name), format!("rr{}Reply", self.name)],
            Direction::Published | Direction::Subscribed | Direction::Recorded => {
                vec![format!("rt{}", self.name)]
            }
        }
    }

    /// REP 2011 type hash of the type (`RIHS01_…`).
    ///
    /// # Errors
    /// As [`Registry::type_hash`].
    pub fn type_hash(&self) -> Result<String, MsgsError> {
        Registry::builtin()?.type_hash(self.ros_type)
    }

    /// ros2msg schema text of the type, as rosbag2 writes it into MCAP.
    ///
    /// # Errors
    /// As [`Registry::ros2msg_schema`] ([`MsgsError::NoMsgDefinition`] for the service).
    pub fn ros2msg_schema(&self) -> Result<String, MsgsError> {
        Registry::builtin()?.ros2msg_schema(self.ros_type)
    }

    /// `offered_qos_profiles` metadata value: this entry's QoS as rosbag2 Jazzy writes it.
    pub fn offered_qos_profiles_yaml(&self) -> String {
        self.qos.rosbag2_yaml()
    }

    /// The metadata rosbag2 attaches to an MCAP channel: `offered_qos_profiles` and
    /// `topic_type_hash`.
    ///
    /// # Errors
    /// As [`TopicSpec::type_hash`].
    pub fn mcap_channel_metadata(&self) -> Result<BTreeMap<String, String>, MsgsError> {
        let mut metadata = BTreeMap::new();
        metadata.insert("offered_qos_profiles".to_string(), self.offered_qos_profiles_yaml());
        metadata.insert("topic_type_hash".to_string(), self.type_hash()?);
        Ok(metadata)
    }
}

/// Checks a ROS namespace: `/` or `/tok(/tok)*` with tokens of `[A-Za-z0-9_]` not starting
/// with a digit; a trailing `/` is accepted and dropped.
///
/// # Errors
/// [`MsgsError::InvalidNamespace`].
pub fn normalize_namespace(namespace: &str) -> Result<String, MsgsError> {
    let invalid = || MsgsError::InvalidNamespace(namespace.to_string());
    let rest = namespace.strip_prefix('/').ok_or_else(invalid)?;
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    if rest.is_empty() {
        return Ok("/".to_string());
    }
    for token in rest.split('/') {
        let mut chars = token.chars();
        let first_ok = matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_');
        if !first_ok || !chars.all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(invalid());
        }
    }
    Ok(format!("/{rest}"))
}

/// Every topic and service of the twin, for one namespace.
#[derive(Debug, Clone, PartialEq)]
pub struct Catalogue {
    namespace: String,
    entries: Vec<TopicSpec>,
}

impl Default for Catalogue {
    fn default() -> Self {
        Self::with_normalized_namespace(DEFAULT_NAMESPACE.to_string())
    }
}

impl Catalogue {
    /// The catalogue for `namespace` (e.g. `/spacegrains`, `/twin2`). `/clock` and
    /// `/diagnostics` stay global whatever the namespace.
    ///
    /// # Errors
    /// [`MsgsError::InvalidNamespace`].
    pub fn new(namespace: &str) -> Result<Self, MsgsError> {
        Ok(Self::with_normalized_namespace(normalize_namespace(namespace)?))
    }

    /// Builds the catalogue for an already normalised namespace, group by group in ICD order.
    fn with_normalized_namespace(namespace: String) -> Self {
        let prefix = if namespace == "/" { String::new() } else { namespace.clone() };
        let mut entries = Vec::new();
        entries.extend(global_entries(&prefix));
        for piston in Piston::ALL {
            entries.extend(piston_entries(&prefix, piston));
        }
        for wall in Wall::ALL {
            entries.extend(wall_entries(&prefix, wall));
        }
        for camera in Camera::ALL {
            entries.extend(camera_entries(&prefix, camera));
        }
        entries.extend(telemetry_entries(&prefix));
        entries.extend(command_entries(&prefix));
        entries.push(gateway_entry(&prefix));
        Self { namespace, entries }
    }

    /// The namespace, normalised (no trailing `/`).
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// Every entry, in ICD order.
    pub fn entries(&self) -> &[TopicSpec] {
        &self.entries
    }

    /// The entry for `key`.
    pub fn get(&self, key: TopicKey) -> Option<&TopicSpec> {
        self.entries.iter().find(|e| e.key == key)
    }

    /// The entry named `name` (full ROS name).
    pub fn find(&self, name: &str) -> Option<&TopicSpec> {
        self.entries.iter().find(|e| e.name == name)
    }

    /// Entries going one way.
    pub fn by_direction(&self, direction: Direction) -> impl Iterator<Item = &TopicSpec> {
        self.entries.iter().filter(move |e| e.direction == direction)
    }
}

/// QoS of the sensor and telemetry streams: reliable, keep last 10.
const SENSOR_QOS: QosProfile = QosProfile::reliable(10);

/// `/clock` and the grain cloud, the first entries of the catalogue.
fn global_entries(prefix: &str) -> [TopicSpec; 2] {
    [
        TopicSpec {
            key: TopicKey::Clock,
            name: "/clock".to_string(),
            ros_type: rosgraph_msgs::Clock::ROS_NAME,
            rate: Rate::Periodic { hz: 1000.0 },
            qos: QosProfile::reliable(1),
            direction: Direction::Published,
            description: "simulated time, every 1 ms of sim time; the only /clock source",
        },
        TopicSpec {
            key: TopicKey::CellGrains,
            name: format!("{prefix}/cell/grains"),
            ros_type: sensor_msgs::PointCloud2::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: QosProfile::reliable(5),
            direction: Direction::Published,
            description: "every grain: float32 x, y, z (m, cell frame), radius (m), vz (m/s); frame cell",
        },
    ]
}

/// The accelerometer and state topics of one piston.
fn piston_entries(prefix: &str, piston: Piston) -> [TopicSpec; 3] {
    let base = format!("{prefix}/piston/{}", piston.as_str());
    [
        TopicSpec {
            key: TopicKey::PistonAccel(piston),
            name: format!("{base}/accel"),
            ros_type: sensor_msgs::Imu::ROS_NAME,
            rate: Rate::Periodic { hz: 1000.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "shaft accelerometer, decimated; orientation_covariance[0] = -1",
        },
        TopicSpec {
            key: TopicKey::PistonAccelSamples(piston),
            name: format!("{base}/accel/samples"),
            ros_type: spacegrains_msgs::SampleBatch::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "full-rate accelerometer samples (default 10 kHz), quantity acceleration_z",
        },
        TopicSpec {
            key: TopicKey::PistonState(piston),
            name: format!("{base}/state"),
            ros_type: spacegrains_msgs::PistonState::ROS_NAME,
            rate: Rate::Periodic { hz: 1000.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "position, velocity, commanded acceleration, grain force, injected power",
        },
    ]
}

/// The force and impact topics of one wall.
fn wall_entries(prefix: &str, wall: Wall) -> [TopicSpec; 3] {
    let base = format!("{prefix}/wall/{}", wall.as_str());
    [
        TopicSpec {
            key: TopicKey::WallForce(wall),
            name: format!("{base}/force"),
            ros_type: geometry_msgs::WrenchStamped::ROS_NAME,
            rate: Rate::Periodic { hz: 1000.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "wall force sensor, mean over the window; only walls with a sensor",
        },
        TopicSpec {
            key: TopicKey::WallForceSamples(wall),
            name: format!("{base}/force/samples"),
            ros_type: spacegrains_msgs::SampleBatch::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "full-rate normal force samples (default 100 kHz), quantity normal_force",
        },
        TopicSpec {
            key: TopicKey::WallImpacts(wall),
            name: format!("{base}/impacts"),
            ros_type: spacegrains_msgs::ImpactArray::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "grain impacts on the wall since the previous message",
        },
    ]
}

/// The image and calibration topics of one camera.
fn camera_entries(prefix: &str, camera: Camera) -> [TopicSpec; 2] {
    let base = format!("{prefix}/camera/{}", camera.as_str());
    [
        TopicSpec {
            key: TopicKey::CameraImage(camera),
            name: format!("{base}/image_raw"),
            ros_type: sensor_msgs::Image::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: QosProfile::reliable(5),
            direction: Direction::Published,
            description: "mono8 frames; camera a looks along x, b along y",
        },
        TopicSpec {
            key: TopicKey::CameraInfo(camera),
            name: format!("{base}/camera_info"),
            ros_type: sensor_msgs::CameraInfo::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: QosProfile::reliable(5),
            direction: Direction::Published,
            description: "calibration, with each frame and the same stamp",
        },
    ]
}

/// The instrument-wide telemetry: gravity, drive state and acks, science, events, diagnostics.
fn telemetry_entries(prefix: &str) -> [TopicSpec; 6] {
    [
        TopicSpec {
            key: TopicKey::Gravity,
            name: format!("{prefix}/gravity"),
            ros_type: geometry_msgs::AccelStamped::ROS_NAME,
            rate: Rate::Periodic { hz: 1000.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "residual acceleration applied to the cell",
        },
        TopicSpec {
            key: TopicKey::DriveState,
            name: format!("{prefix}/drive/state"),
            ros_type: spacegrains_msgs::DriveState::ROS_NAME,
            rate: Rate::Periodic { hz: 100.0 },
            qos: QosProfile::latched(),
            direction: Direction::Published,
            description: "drive state of both pistons (latched)",
        },
        TopicSpec {
            key: TopicKey::DriveAck,
            name: format!("{prefix}/drive/ack"),
            ros_type: spacegrains_msgs::CommandAck::ROS_NAME,
            rate: Rate::OnEvent,
            qos: QosProfile::reliable(ACK_HISTORY_DEPTH),
            direction: Direction::Published,
            description: "one acknowledgement per drive command received",
        },
        TopicSpec {
            key: TopicKey::Science,
            name: format!("{prefix}/science"),
            ros_type: spacegrains_msgs::ScienceTelemetry::ROS_NAME,
            rate: Rate::Periodic { hz: 10.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "KS statistics, regime, granular temperature, cluster, compartments, packing",
        },
        TopicSpec {
            key: TopicKey::ProtocolEvents,
            name: format!("{prefix}/protocol/events"),
            ros_type: spacegrains_msgs::ProtocolEvent::ROS_NAME,
            rate: Rate::OnEvent,
            qos: QosProfile::reliable(100),
            direction: Direction::Published,
            description: "protocol steps started/ended, checks passed/failed",
        },
        TopicSpec {
            key: TopicKey::Diagnostics,
            name: "/diagnostics".to_string(),
            ros_type: diagnostic_msgs::DiagnosticArray::ROS_NAME,
            rate: Rate::Periodic { hz: 1.0 },
            qos: SENSOR_QOS,
            direction: Direction::Published,
            description: "real-time factor, lag, dropped messages, engine health",
        },
    ]
}

/// The twin's inputs: the drive command topic and the drive service.
fn command_entries(prefix: &str) -> [TopicSpec; 2] {
    [
        TopicSpec {
            key: TopicKey::DriveCommand,
            name: format!("{prefix}/drive/command"),
            ros_type: spacegrains_msgs::DriveCommand::ROS_NAME,
            rate: Rate::OnEvent,
            qos: QosProfile::reliable(COMMAND_HISTORY_DEPTH),
            direction: Direction::Subscribed,
            description: "drive commands; each answered on drive/ack",
        },
        TopicSpec {
            key: TopicKey::DriveSet,
            name: format!("{prefix}/drive/set"),
            ros_type: spacegrains_msgs::SET_DRIVE_SERVICE,
            rate: Rate::OnEvent,
            qos: QosProfile::reliable(COMMAND_HISTORY_DEPTH),
            direction: Direction::Service,
            description: "drive command as a service; the response is the acknowledgement",
        },
    ]
}

/// The PUS gateway's raw packets (docs/pus.md), recorded only, last in the catalogue.
fn gateway_entry(prefix: &str) -> TopicSpec {
    TopicSpec {
        key: TopicKey::PusPackets,
        name: format!("{prefix}/pus/packets"),
        ros_type: spacegrains_msgs::SpacePacket::ROS_NAME,
        rate: Rate::OnEvent,
        qos: SENSOR_QOS,
        direction: Direction::Recorded,
        description: "every TC the PUS gateway took and every TM it sent (sim_node run --pus only); recorded, not on the bus",
    }
}
