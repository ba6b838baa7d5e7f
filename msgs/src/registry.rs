//! The interface registry: parsed `.msg`/`.srv` definitions, and what is derived from them —
//! DDS type names, rosbag2's ros2msg schema text, REP 2011 type descriptions and RIHS01 hashes.
//!
//! [`Registry::builtin`] holds every definition under `msgs/msg_defs/` (embedded at compile
//! time, parsed once on first use). Other registries can be built with [`Registry::new`] and
//! [`Registry::add_msg`] / [`Registry::add_srv`].

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

use crate::idl::{
    parse_message, parse_service, split_ros_name, ArrayKind, BaseType, FieldType, MessageSpec, Primitive,
    ServiceSpec,
};
use crate::MsgsError;

/// Separator line rosbag2 writes between the definitions of a ros2msg schema (80 `=`).
pub const SCHEMA_SEPARATOR: &str =
    "================================================================================";

/// Nesting limit when following dependencies (rosbag2 uses the same bound).
const MAX_DEPTH: usize = 50;

/// Every definition shipped in `msgs/msg_defs`: (package, kind, name, text).
const EMBEDDED: &[(&str, &str, &str, &str)] = &[
    ("builtin_interfaces", "msg", "Time", include_str!("../msg_defs/builtin_interfaces/msg/Time.msg")),
    ("std_msgs", "msg", "Header", include_str!("../msg_defs/std_msgs/msg/Header.msg")),
    ("std_msgs", "msg", "String", include_str!("../msg_defs/std_msgs/msg/String.msg")),
    ("rosgraph_msgs", "msg", "Clock", include_str!("../msg_defs/rosgraph_msgs/msg/Clock.msg")),
    ("geometry_msgs", "msg", "Vector3", include_str!("../msg_defs/geometry_msgs/msg/Vector3.msg")),
    ("geometry_msgs", "msg", "Point", include_str!("../msg_defs/geometry_msgs/msg/Point.msg")),
    ("geometry_msgs", "msg", "Quaternion", include_str!("../msg_defs/geometry_msgs/msg/Quaternion.msg")),
    ("geometry_msgs", "msg", "Wrench", include_str!("../msg_defs/geometry_msgs/msg/Wrench.msg")),
    (
        "geometry_msgs",
        "msg",
        "WrenchStamped",
        include_str!("../msg_defs/geometry_msgs/msg/WrenchStamped.msg"),
    ),
    ("geometry_msgs", "msg", "Accel", include_str!("../msg_defs/geometry_msgs/msg/Accel.msg")),
    ("geometry_msgs", "msg", "AccelStamped", include_str!("../msg_defs/geometry_msgs/msg/AccelStamped.msg")),
    ("sensor_msgs", "msg", "Imu", include_str!("../msg_defs/sensor_msgs/msg/Imu.msg")),
    ("sensor_msgs", "msg", "Image", include_str!("../msg_defs/sensor_msgs/msg/Image.msg")),
    ("sensor_msgs", "msg", "CameraInfo", include_str!("../msg_defs/sensor_msgs/msg/CameraInfo.msg")),
    ("sensor_msgs", "msg", "PointField", include_str!("../msg_defs/sensor_msgs/msg/PointField.msg")),
    ("sensor_msgs", "msg", "PointCloud2", include_str!("../msg_defs/sensor_msgs/msg/PointCloud2.msg")),
    (
        "sensor_msgs",
        "msg",
        "RegionOfInterest",
        include_str!("../msg_defs/sensor_msgs/msg/RegionOfInterest.msg"),
    ),
    (
        "diagnostic_msgs",
        "msg",
        "DiagnosticArray",
        include_str!("../msg_defs/diagnostic_msgs/msg/DiagnosticArray.msg"),
    ),
    (
        "diagnostic_msgs",
        "msg",
        "DiagnosticStatus",
        include_str!("../msg_defs/diagnostic_msgs/msg/DiagnosticStatus.msg"),
    ),
    ("diagnostic_msgs", "msg", "KeyValue", include_str!("../msg_defs/diagnostic_msgs/msg/KeyValue.msg")),
    (
        "service_msgs",
        "msg",
        "ServiceEventInfo",
        include_str!("../msg_defs/service_msgs/msg/ServiceEventInfo.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "DriveCommand",
        include_str!("../msg_defs/spacegrains_msgs/msg/DriveCommand.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "CommandAck",
        include_str!("../msg_defs/spacegrains_msgs/msg/CommandAck.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "DriveState",
        include_str!("../msg_defs/spacegrains_msgs/msg/DriveState.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "PistonState",
        include_str!("../msg_defs/spacegrains_msgs/msg/PistonState.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "SampleBatch",
        include_str!("../msg_defs/spacegrains_msgs/msg/SampleBatch.msg"),
    ),
    ("spacegrains_msgs", "msg", "Impact", include_str!("../msg_defs/spacegrains_msgs/msg/Impact.msg")),
    (
        "spacegrains_msgs",
        "msg",
        "ImpactArray",
        include_str!("../msg_defs/spacegrains_msgs/msg/ImpactArray.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "ScienceTelemetry",
        include_str!("../msg_defs/spacegrains_msgs/msg/ScienceTelemetry.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "ProtocolEvent",
        include_str!("../msg_defs/spacegrains_msgs/msg/ProtocolEvent.msg"),
    ),
    (
        "spacegrains_msgs",
        "msg",
        "SpacePacket",
        include_str!("../msg_defs/spacegrains_msgs/msg/SpacePacket.msg"),
    ),
    ("spacegrains_msgs", "srv", "SetDrive", include_str!("../msg_defs/spacegrains_msgs/srv/SetDrive.srv")),
];

/// Everything a transport or recorder needs to announce one interface type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeInfo {
    /// ROS name, e.g. `sensor_msgs/msg/Imu`.
    pub ros_name: String,
    /// DDS type name, e.g. `sensor_msgs::msg::dds_::Imu_`.
    pub dds_type_name: String,
    /// REP 2011 type hash, e.g. `RIHS01_7d9a…`.
    pub type_hash: String,
    /// rosbag2's ros2msg schema text (None for service types, which have no `.msg` file).
    pub ros2msg_schema: Option<String>,
}

/// A set of parsed interface definitions.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    /// Messages by ROS name (`pkg/msg/T`), including the `_Request`, `_Response` and
    /// `_Event` messages of services (`pkg/srv/T_Request`, ...).
    messages: BTreeMap<String, MessageSpec>,
    /// Services by ROS name (`pkg/srv/T`).
    services: BTreeMap<String, ServiceSpec>,
}

/// The DDS type name of a ROS interface type: `pkg/msg/T` → `pkg::msg::dds_::T_`.
///
/// # Errors
/// [`MsgsError::InvalidTypeName`] if `ros_name` is not of the form `pkg/msg/T` or `pkg/srv/T`.
pub fn dds_type_name(ros_name: &str) -> Result<String, MsgsError> {
    let (pkg, interface, name) = split_ros_name(ros_name)?;
    Ok(format!("{pkg}::{interface}::dds_::{name}_"))
}

/// Python `json.dumps(..., ensure_ascii=True)` string quoting.
fn json_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            c if c.is_ascii() && !c.is_ascii_control() => out.push(c),
            c => {
                let mut buf = [0u16; 2];
                for unit in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{unit:04x}");
                }
            }
        }
    }
    out.push('"');
}

/// rosidl's `FieldType` id of a field type (type_description_interfaces/msg/FieldType).
fn field_type_id(field_type: &FieldType) -> u32 {
    let base = match &field_type.base {
        BaseType::Nested(_) => 1,
        BaseType::Primitive(p) => match p {
            Primitive::Int8 => 2,
            // rosidl maps .msg `char` to IDL uint8.
            Primitive::Uint8 | Primitive::Char => 3,
            Primitive::Int16 => 4,
            Primitive::Uint16 => 5,
            Primitive::Int32 => 6,
            Primitive::Uint32 => 7,
            Primitive::Int64 => 8,
            Primitive::Uint64 => 9,
            Primitive::Float32 => 10,
            Primitive::Float64 => 11,
            Primitive::Bool => 15,
            // .msg `byte` is IDL octet.
            Primitive::Byte => 16,
        },
        BaseType::String { max_len: None } => 17,
        BaseType::WString { max_len: None } => 18,
        BaseType::String { max_len: Some(_) } => 21,
        BaseType::WString { max_len: Some(_) } => 22,
    };
    let offset = match field_type.array {
        ArrayKind::Single => 0,
        ArrayKind::Fixed(_) => 48,
        ArrayKind::Bounded(_) => 96,
        ArrayKind::Unbounded => 144,
    };
    base + offset
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// The registry of every definition shipped with this crate (parsed once, on first use).
    ///
    /// # Errors
    /// The parse error of an embedded definition (a bug caught by this crate's tests).
    pub fn builtin() -> Result<&'static Registry, MsgsError> {
        static BUILTIN: OnceLock<Result<Registry, MsgsError>> = OnceLock::new();
        BUILTIN
            .get_or_init(|| {
                let mut registry = Registry::new();
                for (package, kind, name, text) in EMBEDDED {
                    if *kind == "srv" {
                        registry.add_srv(package, name, text)?;
                    } else {
                        registry.add_msg(package, name, text)?;
                    }
                }
                Ok(registry)
            })
            .as_ref()
            .map_err(Clone::clone)
    }

    /// Parses and adds a message definition (`package`/msg/`name`).
    ///
    /// # Errors
    /// [`MsgsError::Parse`], or [`MsgsError::Duplicate`] if the type is already present.
    pub fn add_msg(&mut self, package: &str, name: &str, text: &str) -> Result<(), MsgsError> {
        let spec = parse_message(package, "msg", name, text)?;
        self.insert_message(spec)
    }

    /// Parses and adds a service definition (`package`/srv/`name`), with its request,
    /// response and event messages.
    ///
    /// # Errors
    /// [`MsgsError::Parse`], or [`MsgsError::Duplicate`] if the type is already present.
    pub fn add_srv(&mut self, package: &str, name: &str, text: &str) -> Result<(), MsgsError> {
        let service = parse_service(package, name, text)?;
        let key = service.ros_name();
        if self.services.contains_key(&key) {
            return Err(MsgsError::Duplicate(key));
        }
        self.insert_message(service.request.clone())?;
        self.insert_message(service.response.clone())?;
        self.insert_message(service.event())?;
        self.services.insert(key, service);
        Ok(())
    }

    fn insert_message(&mut self, spec: MessageSpec) -> Result<(), MsgsError> {
        let key = spec.ros_name();
        if self.messages.contains_key(&key) {
            return Err(MsgsError::Duplicate(key));
        }
        self.messages.insert(key, spec);
        Ok(())
    }

    /// ROS names of every message (including service parts) and service, sorted.
    pub fn type_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> =
            self.messages.keys().chain(self.services.keys()).map(String::as_str).collect();
        names.sort_unstable();
        names
    }

    /// The parsed message `ros_name` (`pkg/msg/T`, or `pkg/srv/T_Request` etc.).
    ///
    /// # Errors
    /// [`MsgsError::UnknownType`].
    pub fn message(&self, ros_name: &str) -> Result<&MessageSpec, MsgsError> {
        self.messages.get(ros_name).ok_or_else(|| MsgsError::UnknownType(ros_name.to_string()))
    }

    /// The parsed service `ros_name` (`pkg/srv/T`).
    ///
    /// # Errors
    /// [`MsgsError::UnknownType`].
    pub fn service(&self, ros_name: &str) -> Result<&ServiceSpec, MsgsError> {
        self.services.get(ros_name).ok_or_else(|| MsgsError::UnknownType(ros_name.to_string()))
    }

    /// Looks a dependency up by the name rosbag2 uses (`pkg/T` or `pkg/msg/T`).
    fn message_by_schema_name(&self, schema_name: &str) -> Result<&MessageSpec, MsgsError> {
        let parts: Vec<&str> = schema_name.split('/').collect();
        let key = match parts.as_slice() {
            [pkg, name] => format!("{pkg}/msg/{name}"),
            [_, _, _] => schema_name.to_string(),
            _ => return Err(MsgsError::InvalidTypeName(schema_name.to_string())),
        };
        self.message(&key)
    }

    /// The ros2msg schema text rosbag2 writes into MCAP for `ros_name` (a `pkg/msg/T`):
    /// the `.msg` text, then for each dependency not yet written (depth first, dependencies
    /// of a type in sorted order) a newline, 80 `=`, `MSG: pkg/Type` and that type's text.
    /// This is rosbag2_cpp's `LocalMessageDefinitionSource::get_full_text`.
    ///
    /// # Errors
    /// [`MsgsError::UnknownType`] for a type or dependency not in the registry,
    /// [`MsgsError::NoMsgDefinition`] for service types, [`MsgsError::TooDeep`] on a cycle.
    pub fn ros2msg_schema(&self, ros_name: &str) -> Result<String, MsgsError> {
        if self.services.contains_key(ros_name) {
            return Err(MsgsError::NoMsgDefinition(ros_name.to_string()));
        }
        let root = self.message(ros_name)?;
        if root.interface != "msg" {
            return Err(MsgsError::NoMsgDefinition(ros_name.to_string()));
        }
        let mut seen = BTreeSet::new();
        self.append_schema(root, ros_name, MAX_DEPTH, &mut seen)
    }

    fn append_schema(
        &self,
        spec: &MessageSpec,
        root: &str,
        depth: usize,
        seen: &mut BTreeSet<String>,
    ) -> Result<String, MsgsError> {
        if depth == 0 {
            return Err(MsgsError::TooDeep(root.to_string(), MAX_DEPTH));
        }
        let mut out = spec.text.clone();
        for dependency in spec.schema_dependencies() {
            if seen.insert(dependency.clone()) {
                let dep_spec = self.message_by_schema_name(&dependency)?;
                out.push('\n');
                out.push_str(SCHEMA_SEPARATOR);
                out.push_str("\nMSG: ");
                out.push_str(&dependency);
                out.push('\n');
                out.push_str(&self.append_schema(dep_spec, root, depth - 1, seen)?);
            }
        }
        Ok(out)
    }

    /// Names of the nested types of one type (`pkg/msg/T`, service parts, or a service).
    fn direct_references(&self, ros_name: &str) -> Result<Vec<String>, MsgsError> {
        if let Ok(service) = self.service(ros_name) {
            let base = service.ros_name();
            return Ok(vec![format!("{base}_Request"), format!("{base}_Response"), format!("{base}_Event")]);
        }
        Ok(self
            .message(ros_name)?
            .fields
            .iter()
            .filter_map(|f| match &f.field_type.base {
                BaseType::Nested(r) => Some(r.ros_name()),
                _ => None,
            })
            .collect())
    }

    /// Appends the REP 2011 individual type description of one type, without default values,
    /// as Python's `json.dumps(separators=(', ', ': '))` writes it.
    fn write_individual_description(&self, out: &mut String, ros_name: &str) -> Result<(), MsgsError> {
        out.push_str("{\"type_name\": ");
        json_string(out, ros_name);
        out.push_str(", \"fields\": [");
        let write_field = |out: &mut String,
                           name: &str,
                           id: u32,
                           capacity: u32,
                           string_capacity: u32,
                           nested: &str| {
            out.push_str("{\"name\": ");
            json_string(out, name);
            let _ = write!(
                out,
                ", \"type\": {{\"type_id\": {id}, \"capacity\": {capacity}, \"string_capacity\": {string_capacity}, \"nested_type_name\": "
            );
            json_string(out, nested);
            out.push_str("}}");
        };
        if let Ok(service) = self.service(ros_name) {
            let base = service.ros_name();
            for (i, (field, suffix)) in [
                ("request_message", "_Request"),
                ("response_message", "_Response"),
                ("event_message", "_Event"),
            ]
            .iter()
            .enumerate()
            {
                if i > 0 {
                    out.push_str(", ");
                }
                write_field(out, field, 1, 0, 0, &format!("{base}{suffix}"));
            }
        } else {
            let spec = self.message(ros_name)?;
            if spec.fields.is_empty() {
                // rosidl gives empty structures one dummy member.
                write_field(out, "structure_needs_at_least_one_member", 3, 0, 0, "");
            }
            for (i, field) in spec.fields.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                let ft = &field.field_type;
                let capacity = match ft.array {
                    ArrayKind::Fixed(n) | ArrayKind::Bounded(n) => n,
                    ArrayKind::Single | ArrayKind::Unbounded => 0,
                };
                let (string_capacity, nested) = match &ft.base {
                    BaseType::String { max_len } | BaseType::WString { max_len } => {
                        (max_len.unwrap_or(0), String::new())
                    }
                    BaseType::Nested(r) => (0, r.ros_name()),
                    BaseType::Primitive(_) => (0, String::new()),
                };
                write_field(out, &field.name, field_type_id(ft), capacity, string_capacity, &nested);
            }
        }
        out.push_str("]}");
        Ok(())
    }

    /// The canonical JSON form of `ros_name`'s type description that REP 2011 hashes:
    /// `{"type_description": …, "referenced_type_descriptions": [… sorted by name]}`.
    ///
    /// # Errors
    /// [`MsgsError::UnknownType`] for the type or one it refers to; [`MsgsError::TooDeep`].
    pub fn type_description_json(&self, ros_name: &str) -> Result<String, MsgsError> {
        let mut referenced = BTreeSet::new();
        let mut queue = self.direct_references(ros_name)?;
        let mut steps = 0usize;
        while let Some(name) = queue.pop() {
            steps += 1;
            if steps > 10_000 {
                return Err(MsgsError::TooDeep(ros_name.to_string(), MAX_DEPTH));
            }
            if referenced.insert(name.clone()) {
                queue.extend(self.direct_references(&name)?);
            }
        }
        let mut out = String::with_capacity(1024);
        out.push_str("{\"type_description\": ");
        self.write_individual_description(&mut out, ros_name)?;
        out.push_str(", \"referenced_type_descriptions\": [");
        for (i, name) in referenced.iter().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            self.write_individual_description(&mut out, name)?;
        }
        out.push_str("]}");
        Ok(out)
    }

    /// The REP 2011 type hash of `ros_name`: `RIHS01_` and the hex SHA-256 of
    /// [`Registry::type_description_json`], as rosidl_generator_type_description computes it.
    ///
    /// # Errors
    /// As [`Registry::type_description_json`].
    pub fn type_hash(&self, ros_name: &str) -> Result<String, MsgsError> {
        let json = self.type_description_json(ros_name)?;
        let digest = Sha256::digest(json.as_bytes());
        let mut out = String::with_capacity(7 + 64);
        out.push_str("RIHS01_");
        for byte in digest {
            let _ = write!(out, "{byte:02x}");
        }
        Ok(out)
    }

    /// DDS type name, type hash and (for messages) schema text of `ros_name`.
    ///
    /// # Errors
    /// As [`Registry::type_hash`] and [`Registry::ros2msg_schema`].
    pub fn type_info(&self, ros_name: &str) -> Result<TypeInfo, MsgsError> {
        let ros2msg_schema = match self.ros2msg_schema(ros_name) {
            Ok(schema) => Some(schema),
            Err(MsgsError::NoMsgDefinition(_)) => None,
            Err(e) => return Err(e),
        };
        Ok(TypeInfo {
            ros_name: ros_name.to_string(),
            dds_type_name: dds_type_name(ros_name)?,
            type_hash: self.type_hash(ros_name)?,
            ros2msg_schema,
        })
    }
}

/// [`Registry::type_hash`] in the built-in registry.
///
/// # Errors
/// As [`Registry::type_hash`].
pub fn type_hash(ros_name: &str) -> Result<String, MsgsError> {
    Registry::builtin()?.type_hash(ros_name)
}

/// [`Registry::ros2msg_schema`] in the built-in registry.
///
/// # Errors
/// As [`Registry::ros2msg_schema`].
pub fn ros2msg_schema(ros_name: &str) -> Result<String, MsgsError> {
    Registry::builtin()?.ros2msg_schema(ros_name)
}

/// [`Registry::type_info`] in the built-in registry.
///
/// # Errors
/// As [`Registry::type_info`].
pub fn type_info(ros_name: &str) -> Result<TypeInfo, MsgsError> {
    Registry::builtin()?.type_info(ros_name)
}

/// The `.msg`/`.srv` text of a built-in type, verbatim (`pkg/msg/T` or `pkg/srv/T`).
///
/// # Errors
/// [`MsgsError::UnknownType`] (also for service parts, which have no file of their own).
pub fn definition_text(ros_name: &str) -> Result<&'static str, MsgsError> {
    let (pkg, kind, name) = split_ros_name(ros_name)?;
    EMBEDDED
        .iter()
        .find(|(p, k, n, _)| *p == pkg && *k == kind && *n == name)
        .map(|(_, _, _, text)| *text)
        .ok_or_else(|| MsgsError::UnknownType(ros_name.to_string()))
}
