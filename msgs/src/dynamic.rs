//! Schema-driven decoding of ROS 2 serialized messages, without their Rust types.
//!
//! [`decode_leaves`] walks a message's parsed definition ([`MessageSpec`], from a
//! [`Registry`]) over the bytes of a ROS 2 serialized message and returns every leaf value with
//! its field path, in wire order; [`first_difference`] compares two messages of one type leaf by
//! leaf. Both are sans-IO: they work on a byte slice and allocate nothing that the input did not
//! prove it can fill.
//!
//! Wire format understood (what rmw implementations publish):
//!
//! * a 4-byte encapsulation header: `00 01` little-endian or `00 00` big-endian plain CDR
//!   (XCDR1), then two option bytes that are ignored;
//! * every primitive aligned to its size, counted from the first payload byte (after the
//!   header); `bool` is one byte, 0 or 1;
//! * `string`: `uint32` length in bytes *including* the terminating NUL, then the bytes
//!   (UTF-8); a length of 0 is read as the empty string;
//! * `wstring`: `uint32` length in 16-bit code units, then the UTF-16 units (a final NUL
//!   unit, if present, is dropped);
//! * sequences (`T[]`, `T[<=N]`): `uint32` element count, then the elements; fixed arrays
//!   (`T[N]`): the N elements, no count; nested messages: their fields inline; a message with
//!   no field: one `uint8` (`structure_needs_at_least_one_member`, as rosidl generates it);
//! * up to 3 bytes of end padding after the payload (more is an error, as in
//!   [`decode_cdr`](crate::decode_cdr)).
//!
//! Every length read from the input is checked against the bytes left before anything is
//! allocated or iterated, nesting is bounded by [`MAX_NESTING_DEPTH`], and no input makes
//! these functions panic: a malformed message is an [`MsgsError`].

use std::fmt;
use std::fmt::Write as _;

use crate::idl::{ArrayKind, BaseType, FieldType, MessageSpec, Primitive};
use crate::{MsgsError, Registry};

/// The deepest nesting of messages decoded (the root message is level 1), as rosbag2 bounds
/// it; deeper input (e.g. a self-referencing type) is [`MsgsError::TooDeep`].
pub const MAX_NESTING_DEPTH: usize = 50;

/// Field name rosidl gives the single `uint8` member of a message without fields.
const EMPTY_STRUCT_MEMBER: &str = "structure_needs_at_least_one_member";

/// One leaf value of a decoded message.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A `bool`.
    Bool(bool),
    /// A signed integer (`int8`, `int16`, `int32`, `int64`), widened.
    Int(i64),
    /// An unsigned integer (`uint8`, `byte`, `char`, `uint16`, `uint32`, `uint64`), widened.
    Uint(u64),
    /// A float (`float64`, or `float32` widened exactly).
    Float(f64),
    /// A `string` or `wstring`, without its terminator.
    String(String),
    /// A whole array or sequence of `uint8`, `byte` or `char` (e.g. `sensor_msgs/Image.data`):
    /// one leaf rather than one per byte.
    Bytes(Vec<u8>),
}

impl fmt::Display for Value {
    /// Integers in decimal, floats as Rust's `{:?}` (shortest text that reads back to the same
    /// value: `9.81`, `1e300`, `NaN`), strings quoted and escaped as Rust's `{:?}`, bytes as
    /// `<N bytes: 0a 1b …>` (the first 16 in hex).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bool(v) => write!(f, "{v}"),
            Self::Int(v) => write!(f, "{v}"),
            Self::Uint(v) => write!(f, "{v}"),
            Self::Float(v) => write!(f, "{v:?}"),
            Self::String(v) => write!(f, "{v:?}"),
            Self::Bytes(v) => {
                write!(f, "<{} bytes:", v.len())?;
                for b in v.iter().take(16) {
                    write!(f, " {b:02x}")?;
                }
                if v.len() > 16 {
                    f.write_str(" …")?;
                }
                f.write_str(">")
            }
        }
    }
}

/// A leaf of a decoded message: its field path and its value.
///
/// The path joins field names with `.` and writes array and sequence elements as `[i]`
/// (zero-based): `header.stamp.sec`, `linear_acceleration.x`, `orientation_covariance[4]`,
/// `status[2].values[0].key`. A byte array or sequence is one leaf named after the field
/// (`data`).
#[derive(Debug, Clone, PartialEq)]
pub struct Leaf {
    /// Field path from the root message.
    pub path: String,
    /// The decoded value.
    pub value: Value,
}

/// What the decoder records, in wire order.
enum Item {
    /// A leaf value.
    Leaf(Leaf),
    /// The element count of a sequence (only recorded for [`first_difference`]).
    Len {
        /// Path of the sequence field.
        path: String,
        /// Element count read from the wire.
        len: usize,
    },
}

/// Decodes `bytes`, a ROS 2 serialized message (encapsulation header then CDR payload), as
/// the message type `ros_name` (e.g. `sensor_msgs/msg/Imu`) defined in `registry`, and returns
/// its leaves in wire order.
///
/// # Errors
/// [`MsgsError::UnknownType`] if `ros_name` or a type it nests is not in `registry`;
/// [`MsgsError::TooShort`] if there is no 4-byte header;
/// [`MsgsError::UnsupportedEncapsulation`] for a header other than `00 01` / `00 00`;
/// [`MsgsError::CdrDecode`] (with the payload offset and field path) for a truncated payload,
/// a length or count larger than the bytes left or than the field's bound, a `bool` other than
/// 0 or 1, a string without its NUL or not UTF-8, or invalid UTF-16;
/// [`MsgsError::TooDeep`] beyond [`MAX_NESTING_DEPTH`] levels;
/// [`MsgsError::TrailingBytes`] if more than 3 bytes follow the payload.
pub fn decode_leaves(registry: &Registry, ros_name: &str, bytes: &[u8]) -> Result<Vec<Leaf>, MsgsError> {
    let items = decode_items(registry, ros_name, bytes, false)?;
    Ok(items
        .into_iter()
        .filter_map(|item| match item {
            Item::Leaf(leaf) => Some(leaf),
            Item::Len { .. } => None,
        })
        .collect())
}

/// The first leaf, in wire order, at which two serialized messages `a` and `b` of the type
/// `ros_name` differ, as (path, value in `a`, value in `b`) with the values written as
/// [`Value`]'s `Display`; `None` if every leaf is equal.
///
/// * Sequences of different lengths report the sequence's path with a `.len` suffix and the
///   two element counts: (`samples.len`, `3`, `5`).
/// * Byte arrays and sequences ([`Value::Bytes`]) report the first differing byte as
///   `data[i]` with the two byte values in decimal.
/// * Floats are compared by bit pattern: the same NaN equals itself, and `0.0` differs from
///   `-0.0` (what "the same message" means for a bit-exact replay).
///
/// Padding bytes and the encapsulation options are not compared, and `a` and `b` may have
/// different byte orders.
///
/// # Errors
/// As [`decode_leaves`], for either message.
pub fn first_difference(
    registry: &Registry,
    ros_name: &str,
    a: &[u8],
    b: &[u8],
) -> Result<Option<(String, String, String)>, MsgsError> {
    let left = decode_items(registry, ros_name, a, true)?;
    let right = decode_items(registry, ros_name, b, true)?;
    // Both walks follow the same schema, so they are aligned up to the first difference (a
    // sequence count at the latest).
    for (l, r) in left.iter().zip(&right) {
        match (l, r) {
            (Item::Len { path, len: la }, Item::Len { len: lb, .. }) => {
                if la != lb {
                    return Ok(Some((format!("{path}.len"), la.to_string(), lb.to_string())));
                }
            }
            (Item::Leaf(l), Item::Leaf(r)) => {
                if let Some(difference) = leaf_difference(l, r) {
                    return Ok(Some(difference));
                }
            }
            // Not reachable for one schema; reported rather than assumed.
            (l, r) => return Ok(Some((item_path(l).to_string(), item_text(l), item_text(r)))),
        }
    }
    if left.len() != right.len() {
        let missing = "<absent>".to_string();
        return Ok(Some(match (left.get(right.len()), right.get(left.len())) {
            (Some(l), _) => (item_path(l).to_string(), item_text(l), missing),
            (_, Some(r)) => (item_path(r).to_string(), missing, item_text(r)),
            (None, None) => (String::new(), missing.clone(), missing),
        }));
    }
    Ok(None)
}

fn item_path(item: &Item) -> &str {
    match item {
        Item::Leaf(leaf) => &leaf.path,
        Item::Len { path, .. } => path,
    }
}

fn item_text(item: &Item) -> String {
    match item {
        Item::Leaf(leaf) => leaf.value.to_string(),
        Item::Len { len, .. } => format!("len {len}"),
    }
}

fn leaf_difference(l: &Leaf, r: &Leaf) -> Option<(String, String, String)> {
    match (&l.value, &r.value) {
        (Value::Bytes(x), Value::Bytes(y)) => {
            if x.len() != y.len() {
                return Some((format!("{}.len", l.path), x.len().to_string(), y.len().to_string()));
            }
            let i = x.iter().zip(y).position(|(p, q)| p != q)?;
            Some((format!("{}[{i}]", l.path), x[i].to_string(), y[i].to_string()))
        }
        (Value::Float(x), Value::Float(y)) if x.to_bits() == y.to_bits() => None,
        (x, y) if x == y && !matches!(x, Value::Float(_)) => None,
        (x, y) => Some((l.path.clone(), x.to_string(), y.to_string())),
    }
}

fn decode_items(
    registry: &Registry,
    ros_name: &str,
    bytes: &[u8],
    record_lens: bool,
) -> Result<Vec<Item>, MsgsError> {
    let spec = registry.message(ros_name)?;
    let (header, payload) = match bytes.split_first_chunk::<4>() {
        Some(split) => split,
        None => return Err(MsgsError::TooShort { len: bytes.len() }),
    };
    let big_endian = match (header[0], header[1]) {
        (0x00, 0x01) => false,
        (0x00, 0x00) => true,
        (a, b) => return Err(MsgsError::UnsupportedEncapsulation(a, b)),
    };
    let mut decoder = Decoder {
        registry,
        root: ros_name,
        buf: payload,
        pos: 0,
        big_endian,
        path: String::new(),
        items: Vec::new(),
        record_lens,
    };
    decoder.message(spec, 1)?;
    let trailing = payload.len() - decoder.pos;
    if trailing > 3 {
        return Err(MsgsError::TrailingBytes { trailing });
    }
    Ok(decoder.items)
}

/// Whether an array of this primitive becomes one [`Value::Bytes`] leaf.
fn is_byte_like(p: Primitive) -> bool {
    matches!(p, Primitive::Uint8 | Primitive::Byte | Primitive::Char)
}

/// The fewest payload bytes one element of `base` takes (padding aside): used to reject a
/// count before iterating over it. Every element takes at least one byte (a message without
/// fields has its dummy `uint8`; fixed arrays have at least one element).
fn min_wire_size(base: &BaseType) -> usize {
    match base {
        BaseType::Primitive(p) => p.size_bytes(),
        BaseType::String { .. } | BaseType::WString { .. } => 4,
        BaseType::Nested(_) => 1,
    }
}

struct Decoder<'a> {
    registry: &'a Registry,
    /// The type being decoded, for errors.
    root: &'a str,
    /// The CDR payload (after the encapsulation header).
    buf: &'a [u8],
    /// Read position in `buf`; alignment is relative to `buf`'s start.
    pos: usize,
    big_endian: bool,
    /// Path of the field being decoded.
    path: String,
    items: Vec<Item>,
    record_lens: bool,
}

impl<'a> Decoder<'a> {
    fn error(&self, what: impl fmt::Display) -> MsgsError {
        let field = if self.path.is_empty() { "<root>" } else { &self.path };
        MsgsError::CdrDecode(format!("{}: {what} at payload byte {} (field {field})", self.root, self.pos))
    }

    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// The next `n` bytes; an error, before anything else happens, if fewer are left.
    fn take(&mut self, n: usize) -> Result<&'a [u8], MsgsError> {
        if n > self.remaining() {
            return Err(self.error(format_args!("truncated: {n} bytes needed, {} left", self.remaining())));
        }
        let buf = self.buf;
        let out = &buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    /// Skips the padding that aligns the position to `n` bytes.
    fn align(&mut self, n: usize) -> Result<(), MsgsError> {
        let padding = (n - self.pos % n) % n;
        self.take(padding).map(|_| ())
    }

    /// `N` bytes aligned to `N`.
    fn aligned<const N: usize>(&mut self) -> Result<[u8; N], MsgsError> {
        self.align(N)?;
        let bytes = self.take(N)?;
        bytes.first_chunk::<N>().copied().ok_or_else(|| self.error("internal: short read"))
    }

    fn read_u16(&mut self) -> Result<u16, MsgsError> {
        let b = self.aligned::<2>()?;
        Ok(if self.big_endian { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) })
    }

    fn read_u32(&mut self) -> Result<u32, MsgsError> {
        let b = self.aligned::<4>()?;
        Ok(if self.big_endian { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) })
    }

    fn read_u64(&mut self) -> Result<u64, MsgsError> {
        let b = self.aligned::<8>()?;
        Ok(if self.big_endian { u64::from_be_bytes(b) } else { u64::from_le_bytes(b) })
    }

    /// A `uint32` length or count, as `usize`.
    fn read_len(&mut self) -> Result<usize, MsgsError> {
        let n = self.read_u32()?;
        usize::try_from(n).map_err(|_| self.error(format_args!("length {n} does not fit in memory")))
    }

    fn push_leaf(&mut self, value: Value) {
        self.items.push(Item::Leaf(Leaf { path: self.path.clone(), value }));
    }

    /// Appends `.name` (or `name` at the root) to the path; returns the length to truncate to.
    fn enter_field(&mut self, name: &str) -> usize {
        let mark = self.path.len();
        if !self.path.is_empty() {
            self.path.push('.');
        }
        self.path.push_str(name);
        mark
    }

    fn message(&mut self, spec: &MessageSpec, depth: usize) -> Result<(), MsgsError> {
        if depth > MAX_NESTING_DEPTH {
            return Err(MsgsError::TooDeep(self.root.to_string(), MAX_NESTING_DEPTH));
        }
        if spec.fields.is_empty() {
            let mark = self.enter_field(EMPTY_STRUCT_MEMBER);
            let value = self.primitive(Primitive::Uint8)?;
            self.push_leaf(value);
            self.path.truncate(mark);
            return Ok(());
        }
        for field in &spec.fields {
            let mark = self.enter_field(&field.name);
            self.field(&field.field_type, depth)?;
            self.path.truncate(mark);
        }
        Ok(())
    }

    /// Decodes one field (its name already on the path) of a message at nesting `depth`.
    fn field(&mut self, field_type: &FieldType, depth: usize) -> Result<(), MsgsError> {
        let nested = match &field_type.base {
            BaseType::Nested(r) => Some(self.registry.message(&r.ros_name())?),
            _ => None,
        };
        let count = match field_type.array {
            ArrayKind::Single => return self.element(&field_type.base, nested, depth),
            ArrayKind::Fixed(n) => {
                usize::try_from(n).map_err(|_| self.error(format_args!("array of {n} elements")))?
            }
            ArrayKind::Bounded(max) => {
                let n = self.read_len()?;
                if n > max as usize {
                    return Err(self.error(format_args!("sequence of {n} elements exceeds its bound {max}")));
                }
                self.record_len(n);
                n
            }
            ArrayKind::Unbounded => {
                let n = self.read_len()?;
                self.record_len(n);
                n
            }
        };
        if let BaseType::Primitive(p) = field_type.base {
            if is_byte_like(p) {
                let bytes = self.take(count)?;
                self.push_leaf(Value::Bytes(bytes.to_vec()));
                return Ok(());
            }
        }
        let min_bytes = count.checked_mul(min_wire_size(&field_type.base));
        if min_bytes.is_none_or(|m| m > self.remaining()) {
            return Err(self
                .error(format_args!("{count} elements cannot fit in the {} bytes left", self.remaining())));
        }
        for i in 0..count {
            let mark = self.path.len();
            let _ = write!(self.path, "[{i}]");
            self.element(&field_type.base, nested, depth)?;
            self.path.truncate(mark);
        }
        Ok(())
    }

    /// Decodes one element of type `base` (`nested` is its spec when it is a message).
    fn element(
        &mut self,
        base: &BaseType,
        nested: Option<&MessageSpec>,
        depth: usize,
    ) -> Result<(), MsgsError> {
        let value = match base {
            BaseType::Primitive(p) => self.primitive(*p)?,
            BaseType::String { max_len } => Value::String(self.string(*max_len)?),
            BaseType::WString { max_len } => Value::String(self.wstring(*max_len)?),
            BaseType::Nested(r) => {
                let spec = match nested {
                    Some(spec) => spec,
                    None => self.registry.message(&r.ros_name())?,
                };
                return self.message(spec, depth + 1);
            }
        };
        self.push_leaf(value);
        Ok(())
    }

    fn record_len(&mut self, len: usize) {
        if self.record_lens {
            self.items.push(Item::Len { path: self.path.clone(), len });
        }
    }

    fn primitive(&mut self, p: Primitive) -> Result<Value, MsgsError> {
        Ok(match p {
            Primitive::Bool => match self.aligned::<1>()? {
                [0] => Value::Bool(false),
                [1] => Value::Bool(true),
                [x] => return Err(self.error(format_args!("invalid bool {x}"))),
            },
            Primitive::Byte | Primitive::Char | Primitive::Uint8 => {
                let [b] = self.aligned::<1>()?;
                Value::Uint(u64::from(b))
            }
            Primitive::Int8 => Value::Int(i64::from(i8::from_ne_bytes(self.aligned::<1>()?))),
            Primitive::Uint16 => Value::Uint(u64::from(self.read_u16()?)),
            Primitive::Int16 => Value::Int(i64::from(self.read_u16()? as i16)),
            Primitive::Uint32 => Value::Uint(u64::from(self.read_u32()?)),
            Primitive::Int32 => Value::Int(i64::from(self.read_u32()? as i32)),
            Primitive::Uint64 => Value::Uint(self.read_u64()?),
            Primitive::Int64 => Value::Int(self.read_u64()? as i64),
            Primitive::Float32 => Value::Float(f64::from(f32::from_bits(self.read_u32()?))),
            Primitive::Float64 => Value::Float(f64::from_bits(self.read_u64()?)),
        })
    }

    fn string(&mut self, max_len: Option<u32>) -> Result<String, MsgsError> {
        let n = self.read_len()?;
        let bytes = self.take(n)?;
        let text = match bytes.split_last() {
            None => bytes,
            Some((0, text)) => text,
            Some((last, _)) => {
                return Err(self.error(format_args!("string ends with byte {last:#04x}, not NUL")));
            }
        };
        if let Some(max) = max_len {
            if text.len() > max as usize {
                return Err(
                    self.error(format_args!("string of {} bytes exceeds its bound {max}", text.len()))
                );
            }
        }
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_owned()),
            Err(e) => Err(self.error(format_args!("string is not UTF-8 ({e})"))),
        }
    }

    fn wstring(&mut self, max_len: Option<u32>) -> Result<String, MsgsError> {
        let n = self.read_len()?;
        let byte_len = n.checked_mul(2).ok_or_else(|| self.error(format_args!("wstring of {n} units")))?;
        let raw = self.take(byte_len)?;
        let big_endian = self.big_endian;
        let mut units: Vec<u16> = raw
            .chunks_exact(2)
            .map(|c| {
                let b = [c[0], c[1]];
                if big_endian {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                }
            })
            .collect();
        if units.last() == Some(&0) {
            units.pop();
        }
        if let Some(max) = max_len {
            if units.len() > max as usize {
                return Err(
                    self.error(format_args!("wstring of {} units exceeds its bound {max}", units.len()))
                );
            }
        }
        char::decode_utf16(units)
            .collect::<Result<String, _>>()
            .map_err(|e| self.error(format_args!("wstring is not UTF-16 ({e})")))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use std::time::{Duration, Instant};

    use super::*;
    use crate::builtin_interfaces::Time;
    use crate::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
    use crate::geometry_msgs::{Point, Quaternion, Vector3};
    use crate::rosgraph_msgs::Clock;
    use crate::sensor_msgs::{Image, Imu};
    use crate::spacegrains_msgs::{
        CommandAck, DriveCommand, DriveState, Impact, ImpactArray, PistonState, ProtocolEvent, SampleBatch,
        ScienceTelemetry, SetDriveRequest, SetDriveResponse,
    };
    use crate::std_msgs::Header;
    use crate::{encode_cdr, RosMessage};

    fn reg() -> &'static Registry {
        Registry::builtin().unwrap()
    }

    fn leaves<T: RosMessage>(msg: &T) -> Vec<Leaf> {
        decode_leaves(reg(), T::ROS_NAME, &encode_cdr(msg).unwrap()).unwrap()
    }

    fn get<'l>(leaves: &'l [Leaf], path: &str) -> &'l Value {
        match leaves.iter().find(|l| l.path == path) {
            Some(leaf) => &leaf.value,
            None => panic!("no leaf {path} in {:?}", leaves.iter().map(|l| &l.path).collect::<Vec<_>>()),
        }
    }

    fn s(text: &str) -> Value {
        Value::String(text.to_string())
    }

    fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
        Header { stamp: Time { sec, nanosec }, frame_id: frame.to_string() }
    }

    /// Leaves a type has by its schema alone (types without sequences).
    fn schema_leaf_count(name: &str) -> usize {
        let spec = reg().message(name).unwrap();
        spec.fields
            .iter()
            .map(|f| {
                let per_element = match &f.field_type.base {
                    BaseType::Nested(r) => schema_leaf_count(&r.ros_name()),
                    _ => 1,
                };
                match (&f.field_type.base, f.field_type.array) {
                    (_, ArrayKind::Single) => per_element,
                    (BaseType::Primitive(p), ArrayKind::Fixed(_)) if is_byte_like(*p) => 1,
                    (_, ArrayKind::Fixed(n)) => n as usize * per_element,
                    _ => panic!("{name}.{} is a sequence", f.name),
                }
            })
            .sum()
    }

    fn imu() -> Imu {
        let mut cov = [0.0; 9];
        for (i, c) in cov.iter_mut().enumerate() {
            *c = 0.5 + i as f64;
        }
        Imu {
            header: header(1_700_000_123, 456_789, "imu_link"),
            orientation: Quaternion { x: 0.1, y: -0.2, z: 0.3, w: 0.9 },
            orientation_covariance: cov,
            angular_velocity: Vector3 { x: 1.5, y: -2.5, z: 3.25 },
            angular_velocity_covariance: [-1.0; 9],
            linear_acceleration: Vector3 { x: 0.01, y: 0.02, z: -9.81 },
            linear_acceleration_covariance: [1e-4; 9],
        }
    }

    fn image() -> Image {
        let (width, height) = (256u32, 512u32);
        Image {
            header: header(42, 7, "camera_optical"),
            height,
            width,
            encoding: "mono8".to_string(),
            is_bigendian: 0,
            step: width,
            data: (0..width * height).map(|i| (i.wrapping_mul(31) ^ (i >> 8)) as u8).collect(),
        }
    }

    fn diagnostics() -> DiagnosticArray {
        let status = |level: u8, name: &str, values: &[(&str, &str)]| DiagnosticStatus {
            level,
            name: name.to_string(),
            message: format!("{name} message"),
            hardware_id: format!("hw-{name}"),
            values: values
                .iter()
                .map(|(k, v)| KeyValue { key: k.to_string(), value: v.to_string() })
                .collect(),
        };
        DiagnosticArray {
            header: header(3, 4, ""),
            status: vec![
                status(DiagnosticStatus::OK, "engine", &[("rate_hz", "1000")]),
                status(DiagnosticStatus::WARN, "bridge", &[]),
                status(DiagnosticStatus::ERROR, "recorder", &[("disk", "full"), ("files", "12")]),
            ],
        }
    }

    fn impact(k: u32) -> Impact {
        Impact {
            time: Time { sec: 10 + k as i32, nanosec: 500 + k },
            wall: Impact::WALL_X_PLUS,
            grain_id: 1000 + k,
            point: Point { x: 0.001 * f64::from(k), y: -0.002, z: 0.0125 },
            impulse_n_s: 1.5e-6,
            peak_force_n: 0.25 * f64::from(k + 1),
            normal_speed_m_s: 0.75,
        }
    }

    fn science() -> ScienceTelemetry {
        ScienceTelemetry {
            header: header(99, 1, "cell"),
            ks_statistic_z: 2.25,
            ks_statistic_xy: f64::NAN,
            ks_threshold: 1.628,
            regime: ScienceTelemetry::REGIME_PARTIAL_CLUSTER,
            regime_name: "partial_cluster".to_string(),
            granular_temperature_j: 3.5e-9,
            cluster_z_m: 0.0123,
            cluster_thickness_m: 0.004,
            compartment_counts: vec![5, 0, 17, 300],
            packing_fraction: 0.083,
        }
    }

    fn sample_batch() -> SampleBatch {
        SampleBatch {
            header: header(5, 999_999_999, "accel_z"),
            sample_rate_hz: 10_000.0,
            first_sample_time: Time { sec: 4, nanosec: 900_000_000 },
            quantity: "acceleration_z".to_string(),
            unit: "m/s^2".to_string(),
            samples: vec![0.5, -0.25, 1e-300, f64::MAX, -0.0],
        }
    }

    /// (type, encoded message) for every message value the tests use.
    fn corpus() -> Vec<(&'static str, Vec<u8>)> {
        fn e<T: RosMessage>(msg: &T) -> (&'static str, Vec<u8>) {
            (T::ROS_NAME, encode_cdr(msg).unwrap())
        }
        let mut small_image = image();
        small_image.data.truncate(7);
        vec![
            e(&imu()),
            e(&small_image),
            e(&Clock { clock: Time { sec: -3, nanosec: 12 } }),
            e(&diagnostics()),
            e(&DriveCommand {
                id: 77,
                piston: 2,
                amplitude_m: 1e-3,
                frequency_hz: 30.0,
                phase_rad: 0.5,
                ramp_s: 2.0,
            }),
            e(&CommandAck {
                id: 77,
                accepted: false,
                reason: "amplitude out of range".to_string(),
                effective_time: Time { sec: 1, nanosec: 2 },
            }),
            e(&science()),
            e(&sample_batch()),
            e(&ImpactArray { header: header(8, 9, "cell"), impacts: vec![impact(0), impact(1)] }),
            e(&ProtocolEvent {
                header: header(6, 7, "cell"),
                kind: ProtocolEvent::CHECK_FAILED,
                step_index: 3,
                step_name: "ramp".to_string(),
                text: "T_z above threshold".to_string(),
            }),
        ]
    }

    // --- decoding real types ------------------------------------------------------------------

    #[test]
    fn imu_leaves_have_paths_values_and_schema_count() {
        let msg = imu();
        let leaves = leaves(&msg);
        assert_eq!(get(&leaves, "header.stamp.sec"), &Value::Int(1_700_000_123));
        assert_eq!(get(&leaves, "header.stamp.nanosec"), &Value::Uint(456_789));
        assert_eq!(get(&leaves, "header.frame_id"), &s("imu_link"));
        assert_eq!(get(&leaves, "orientation.w"), &Value::Float(0.9));
        assert_eq!(get(&leaves, "orientation_covariance[4]"), &Value::Float(4.5));
        assert_eq!(get(&leaves, "angular_velocity.z"), &Value::Float(3.25));
        assert_eq!(get(&leaves, "linear_acceleration.z"), &Value::Float(-9.81));
        assert_eq!(get(&leaves, "linear_acceleration_covariance[8]"), &Value::Float(1e-4));
        // Header 3 + Quaternion 4 + 9 + Vector3 3 + 9 + Vector3 3 + 9.
        assert_eq!(leaves.len(), 40);
        assert_eq!(leaves.len(), schema_leaf_count(Imu::ROS_NAME));
        // Wire order = definition order.
        assert_eq!(leaves[0].path, "header.stamp.sec");
        assert_eq!(leaves[39].path, "linear_acceleration_covariance[8]");
    }

    #[test]
    fn image_data_is_one_bytes_leaf() {
        let msg = image();
        let leaves = leaves(&msg);
        assert_eq!(get(&leaves, "height"), &Value::Uint(512));
        assert_eq!(get(&leaves, "width"), &Value::Uint(256));
        assert_eq!(get(&leaves, "encoding"), &s("mono8"));
        assert_eq!(get(&leaves, "is_bigendian"), &Value::Uint(0));
        assert_eq!(get(&leaves, "step"), &Value::Uint(256));
        assert_eq!(get(&leaves, "data"), &Value::Bytes(msg.data.clone()));
        assert_eq!(msg.data.len(), 128 * 1024);
        // header 3, height, width, encoding, is_bigendian, step, data.
        assert_eq!(leaves.len(), 9);
    }

    #[test]
    fn clock_and_fixed_size_types_match_schema_counts() {
        let leaves = leaves(&Clock { clock: Time { sec: -3, nanosec: 12 } });
        assert_eq!(
            leaves,
            vec![
                Leaf { path: "clock.sec".into(), value: Value::Int(-3) },
                Leaf { path: "clock.nanosec".into(), value: Value::Uint(12) },
            ]
        );
        for (name, bytes) in corpus() {
            if [Clock::ROS_NAME, DriveCommand::ROS_NAME, CommandAck::ROS_NAME, ProtocolEvent::ROS_NAME]
                .contains(&name)
            {
                assert_eq!(
                    decode_leaves(reg(), name, &bytes).unwrap().len(),
                    schema_leaf_count(name),
                    "{name}"
                );
            }
        }
        assert_eq!(leaves_of_default::<DriveState>(), schema_leaf_count(DriveState::ROS_NAME));
        assert_eq!(leaves_of_default::<PistonState>(), schema_leaf_count(PistonState::ROS_NAME));
        assert_eq!(leaves_of_default::<Impact>(), 10);
    }

    fn leaves_of_default<T: RosMessage + Default>() -> usize {
        leaves(&T::default()).len()
    }

    #[test]
    fn diagnostic_array_nested_sequences() {
        let leaves = leaves(&diagnostics());
        assert_eq!(get(&leaves, "header.frame_id"), &s(""));
        assert_eq!(get(&leaves, "status[0].name"), &s("engine"));
        assert_eq!(get(&leaves, "status[0].values[0].value"), &s("1000"));
        assert_eq!(get(&leaves, "status[1].level"), &Value::Uint(1));
        assert_eq!(get(&leaves, "status[1].hardware_id"), &s("hw-bridge"));
        assert_eq!(get(&leaves, "status[2].values[1].key"), &s("files"));
        assert_eq!(get(&leaves, "status[2].values[1].value"), &s("12"));
        assert!(leaves.iter().all(|l| !l.path.starts_with("status[1].values")));
        // header 3 + per status 4 + 2 per key/value: 3 + 12 + 2 * 3.
        assert_eq!(leaves.len(), 21);
    }

    #[test]
    fn spacegrains_messages_decode() {
        let cmd = DriveCommand {
            id: 77,
            piston: DriveCommand::PISTON_BOTH,
            amplitude_m: 1e-3,
            frequency_hz: 30.0,
            phase_rad: 0.5,
            ramp_s: 2.0,
        };
        let l = leaves(&cmd);
        assert_eq!(get(&l, "id"), &Value::Uint(77));
        assert_eq!(get(&l, "piston"), &Value::Uint(2));
        assert_eq!(get(&l, "amplitude_m"), &Value::Float(1e-3));
        assert_eq!(get(&l, "ramp_s"), &Value::Float(2.0));

        let l = leaves(&CommandAck {
            id: 78,
            accepted: true,
            reason: "ok ✓".to_string(),
            effective_time: Time { sec: 11, nanosec: 22 },
        });
        assert_eq!(get(&l, "accepted"), &Value::Bool(true));
        assert_eq!(get(&l, "reason"), &s("ok ✓"));
        assert_eq!(get(&l, "effective_time.nanosec"), &Value::Uint(22));

        let l = leaves(&DriveState {
            header: header(1, 2, "cell"),
            frequency_hz: 30.0,
            target_frequency_hz: 35.0,
            bottom_amplitude_m: 0.001,
            bottom_target_amplitude_m: 0.002,
            bottom_phase_rad: 0.1,
            bottom_ramp_progress: 0.5,
            top_amplitude_m: 0.003,
            top_target_amplitude_m: 0.004,
            top_phase_rad: 3.1,
            top_ramp_progress: 1.0,
            last_command_id: 9,
        });
        assert_eq!(get(&l, "top_phase_rad"), &Value::Float(3.1));
        assert_eq!(get(&l, "last_command_id"), &Value::Uint(9));
        assert_eq!(l.len(), 14);

        let l = leaves(&PistonState {
            header: header(1, 2, "cell"),
            position_m: -0.004,
            velocity_m_s: 0.2,
            commanded_acceleration_m_s2: 35.5,
            grain_force_n: 0.0125,
            injected_power_w: 1e-5,
        });
        assert_eq!(get(&l, "commanded_acceleration_m_s2"), &Value::Float(35.5));
        assert_eq!(get(&l, "injected_power_w"), &Value::Float(1e-5));

        let l = leaves(&sample_batch());
        assert_eq!(get(&l, "first_sample_time.nanosec"), &Value::Uint(900_000_000));
        assert_eq!(get(&l, "quantity"), &s("acceleration_z"));
        assert_eq!(get(&l, "unit"), &s("m/s^2"));
        assert_eq!(get(&l, "samples[3]"), &Value::Float(f64::MAX));
        assert_eq!(get(&l, "samples[4]"), &Value::Float(-0.0));

        let l = leaves(&impact(4));
        assert_eq!(get(&l, "wall"), &Value::Uint(u64::from(Impact::WALL_X_PLUS)));
        assert_eq!(get(&l, "grain_id"), &Value::Uint(1004));
        assert_eq!(get(&l, "point.x"), &Value::Float(0.004));

        let l = leaves(&ImpactArray { header: header(8, 9, "cell"), impacts: vec![impact(0), impact(1)] });
        assert_eq!(get(&l, "impacts[1].time.sec"), &Value::Int(11));
        assert_eq!(get(&l, "impacts[1].peak_force_n"), &Value::Float(0.5));
        assert_eq!(l.len(), 3 + 2 * 10);

        let l = leaves(&science());
        assert_eq!(get(&l, "regime"), &Value::Uint(2));
        assert_eq!(get(&l, "regime_name"), &s("partial_cluster"));
        assert!(matches!(get(&l, "ks_statistic_xy"), Value::Float(x) if x.is_nan()));
        assert_eq!(get(&l, "compartment_counts[2]"), &Value::Uint(17));
        assert_eq!(get(&l, "compartment_counts[3]"), &Value::Uint(300));
        assert_eq!(get(&l, "packing_fraction"), &Value::Float(0.083));

        let l = leaves(&ProtocolEvent {
            header: header(6, 7, "cell"),
            kind: ProtocolEvent::CHECK_FAILED,
            step_index: 3,
            step_name: "ramp".to_string(),
            text: "T_z above threshold".to_string(),
        });
        assert_eq!(get(&l, "kind"), &Value::Uint(3));
        assert_eq!(get(&l, "step_index"), &Value::Uint(3));
        assert_eq!(get(&l, "text"), &s("T_z above threshold"));

        let l = leaves(&SetDriveRequest::from(cmd));
        assert_eq!(get(&l, "frequency_hz"), &Value::Float(30.0));
        let l = leaves(&SetDriveResponse {
            id: 5,
            accepted: false,
            reason: "busy".to_string(),
            effective_time: Time::default(),
        });
        assert_eq!(get(&l, "accepted"), &Value::Bool(false));
        assert_eq!(get(&l, "reason"), &s("busy"));
    }

    #[test]
    fn service_event_and_char_array() {
        // SetDrive_Event: ServiceEventInfo (char[16] client_gid → one Bytes leaf), then
        // bounded sequences of at most one request / response.
        let mut b = crate::CDR_LE_HEADER.to_vec();
        b.push(2); // event_type
        b.extend([0; 3]);
        b.extend(5i32.to_le_bytes());
        b.extend(6u32.to_le_bytes());
        b.extend(1..=16u8); // client_gid, payload bytes 12..28
        b.extend([0; 4]); // int64 aligned to 8
        b.extend(123i64.to_le_bytes());
        b.extend(0u32.to_le_bytes()); // no request
        let response_count_at = b.len();
        b.extend(1u32.to_le_bytes()); // one response
        b.extend(9u32.to_le_bytes()); // id
        b.push(1); // accepted
        b.extend([0; 3]);
        b.extend(3u32.to_le_bytes());
        b.extend(b"no\0");
        b.push(0);
        b.extend(7i32.to_le_bytes());
        b.extend(8u32.to_le_bytes());
        let l = decode_leaves(reg(), "spacegrains_msgs/srv/SetDrive_Event", &b).unwrap();
        assert_eq!(get(&l, "info.event_type"), &Value::Uint(2));
        assert_eq!(get(&l, "info.client_gid"), &Value::Bytes((1..=16).collect()));
        assert_eq!(get(&l, "info.sequence_number"), &Value::Int(123));
        assert_eq!(get(&l, "response[0].reason"), &s("no"));
        assert_eq!(get(&l, "response[0].effective_time.nanosec"), &Value::Uint(8));
        // A count of 2 exceeds the bound <=1.
        let at = response_count_at;
        let mut over = b.clone();
        over[at..at + 4].copy_from_slice(&2u32.to_le_bytes());
        assert!(decode_leaves(reg(), "spacegrains_msgs/srv/SetDrive_Event", &over).is_err());
    }

    #[test]
    fn big_endian_clock_and_aligned_drive_command() {
        let mut b = vec![0x00, 0x00, 0x00, 0x00];
        b.extend((-2i32).to_be_bytes());
        b.extend(123_456_789u32.to_be_bytes());
        let l = decode_leaves(reg(), Clock::ROS_NAME, &b).unwrap();
        assert_eq!(get(&l, "clock.sec"), &Value::Int(-2));
        assert_eq!(get(&l, "clock.nanosec"), &Value::Uint(123_456_789));

        // u32, u8, 3 bytes padding, then f64s aligned to 8 from the payload start.
        let mut b = vec![0x00, 0x00, 0x00, 0x00];
        b.extend(0x0102_0304u32.to_be_bytes());
        b.push(1);
        b.extend([0xAA; 3]);
        for v in [0.25f64, 40.0, -1.5, 3.0] {
            b.extend(v.to_be_bytes());
        }
        let l = decode_leaves(reg(), DriveCommand::ROS_NAME, &b).unwrap();
        assert_eq!(get(&l, "id"), &Value::Uint(0x0102_0304));
        assert_eq!(get(&l, "piston"), &Value::Uint(1));
        assert_eq!(get(&l, "frequency_hz"), &Value::Float(40.0));
        assert_eq!(get(&l, "ramp_s"), &Value::Float(3.0));
        // The same message in little-endian has no difference.
        let le = encode_cdr(&DriveCommand {
            id: 0x0102_0304,
            piston: 1,
            amplitude_m: 0.25,
            frequency_hz: 40.0,
            phase_rad: -1.5,
            ramp_s: 3.0,
        })
        .unwrap();
        assert_eq!(first_difference(reg(), DriveCommand::ROS_NAME, &le, &b).unwrap(), None);
    }

    #[test]
    fn float32_int_and_wstring_in_a_custom_registry() {
        let mut r = Registry::new();
        r.add_msg(
            "test_msgs",
            "Mixed",
            "int8 a\nint16 b\nfloat32 c\nwstring w\nwstring<=2 wb\nint64[2] d\nbyte[3] e\nstring<=3 sb",
        )
        .unwrap();
        let mut b = crate::CDR_LE_HEADER.to_vec();
        b.push(0xFE); // a = -2
        b.push(0);
        b.extend((-300i16).to_le_bytes());
        b.extend(1.5f32.to_le_bytes());
        b.extend(3u32.to_le_bytes()); // "hé" + NUL unit
        for u in "hé\0".encode_utf16() {
            b.extend(u.to_le_bytes());
        }
        b.extend([0; 2]);
        b.extend(2u32.to_le_bytes());
        for u in "ok".encode_utf16() {
            b.extend(u.to_le_bytes());
        }
        b.extend([0; 4]); // align to 8 (offset 28 → 32)
        b.extend(i64::MIN.to_le_bytes());
        b.extend((-1i64).to_le_bytes());
        b.extend([7, 8, 9]);
        b.push(0);
        b.extend(4u32.to_le_bytes());
        b.extend(b"abc\0");
        let l = decode_leaves(&r, "test_msgs/msg/Mixed", &b).unwrap();
        assert_eq!(get(&l, "a"), &Value::Int(-2));
        assert_eq!(get(&l, "b"), &Value::Int(-300));
        assert_eq!(get(&l, "c"), &Value::Float(1.5));
        assert_eq!(get(&l, "w"), &s("hé"));
        assert_eq!(get(&l, "wb"), &s("ok"));
        assert_eq!(get(&l, "d[0]"), &Value::Int(i64::MIN));
        assert_eq!(get(&l, "d[1]"), &Value::Int(-1));
        assert_eq!(get(&l, "e"), &Value::Bytes(vec![7, 8, 9]));
        assert_eq!(get(&l, "sb"), &s("abc"));
        // A lone surrogate is an error, not a panic.
        let mut bad = b.clone();
        bad[16..18].copy_from_slice(&0xD800u16.to_le_bytes());
        assert!(matches!(decode_leaves(&r, "test_msgs/msg/Mixed", &bad), Err(MsgsError::CdrDecode(_))));
        // string<=3 holding 4 bytes exceeds its bound.
        let mut long = b[..b.len() - 8].to_vec();
        long.extend(5u32.to_le_bytes());
        long.extend(b"abcd\0");
        assert!(decode_leaves(&r, "test_msgs/msg/Mixed", &long).is_err());
    }

    // --- first_difference ---------------------------------------------------------------------

    #[test]
    fn first_difference_equal_is_none() {
        for (name, bytes) in corpus() {
            assert_eq!(first_difference(reg(), name, &bytes, &bytes).unwrap(), None, "{name}");
        }
        // NaN (ScienceTelemetry.ks_statistic_xy) equals itself.
        let a = encode_cdr(&science()).unwrap();
        let b = encode_cdr(&science()).unwrap();
        assert_eq!(first_difference(reg(), ScienceTelemetry::ROS_NAME, &a, &b).unwrap(), None);
    }

    #[test]
    fn first_difference_reports_nested_float() {
        let a = imu();
        let mut b = a.clone();
        b.linear_acceleration.y = 0.03;
        b.linear_acceleration_covariance[2] = 7.0; // later: not reported
        let d = first_difference(reg(), Imu::ROS_NAME, &encode_cdr(&a).unwrap(), &encode_cdr(&b).unwrap());
        assert_eq!(
            d.unwrap(),
            Some(("linear_acceleration.y".to_string(), "0.02".to_string(), "0.03".to_string()))
        );

        let a = diagnostics();
        let mut b = a.clone();
        b.status[2].values[0].value = "nearly full".to_string();
        let d = first_difference(
            reg(),
            DiagnosticArray::ROS_NAME,
            &encode_cdr(&a).unwrap(),
            &encode_cdr(&b).unwrap(),
        );
        assert_eq!(
            d.unwrap(),
            Some((
                "status[2].values[0].value".to_string(),
                "\"full\"".to_string(),
                "\"nearly full\"".to_string()
            ))
        );
    }

    #[test]
    fn first_difference_reports_image_byte_index() {
        let a = image();
        let mut b = a.clone();
        let i = 100_003;
        b.data[i] = b.data[i].wrapping_add(1);
        let d = first_difference(reg(), Image::ROS_NAME, &encode_cdr(&a).unwrap(), &encode_cdr(&b).unwrap())
            .unwrap();
        assert_eq!(d, Some((format!("data[{i}]"), a.data[i].to_string(), b.data[i].to_string())));
    }

    #[test]
    fn first_difference_reports_sequence_length() {
        let a = sample_batch();
        let mut b = a.clone();
        b.samples.push(1.0);
        let d = first_difference(
            reg(),
            SampleBatch::ROS_NAME,
            &encode_cdr(&a).unwrap(),
            &encode_cdr(&b).unwrap(),
        );
        assert_eq!(d.unwrap(), Some(("samples.len".to_string(), "5".to_string(), "6".to_string())));

        let a = image();
        let mut b = a.clone();
        b.data.pop();
        let d = first_difference(reg(), Image::ROS_NAME, &encode_cdr(&a).unwrap(), &encode_cdr(&b).unwrap());
        assert_eq!(d.unwrap(), Some(("data.len".to_string(), "131072".to_string(), "131071".to_string())));

        let a = diagnostics();
        let mut b = a.clone();
        b.status[1].values.push(KeyValue::default());
        let d = first_difference(
            reg(),
            DiagnosticArray::ROS_NAME,
            &encode_cdr(&a).unwrap(),
            &encode_cdr(&b).unwrap(),
        );
        assert_eq!(d.unwrap(), Some(("status[1].values.len".to_string(), "0".to_string(), "1".to_string())));
    }

    #[test]
    fn first_difference_zero_sign_and_errors() {
        let a = sample_batch();
        let mut b = a.clone();
        b.samples[4] = 0.0;
        let d = first_difference(
            reg(),
            SampleBatch::ROS_NAME,
            &encode_cdr(&a).unwrap(),
            &encode_cdr(&b).unwrap(),
        );
        assert_eq!(d.unwrap(), Some(("samples[4]".to_string(), "-0.0".to_string(), "0.0".to_string())));
        let good = encode_cdr(&a).unwrap();
        assert!(first_difference(reg(), SampleBatch::ROS_NAME, &good, &good[..10]).is_err());
        assert!(first_difference(reg(), SampleBatch::ROS_NAME, &[1, 2], &good).is_err());
    }

    // --- robustness -------------------------------------------------------------------------

    #[test]
    fn header_type_and_trailing_errors() {
        let good = encode_cdr(&Clock { clock: Time { sec: 1, nanosec: 2 } }).unwrap();
        assert_eq!(decode_leaves(reg(), Clock::ROS_NAME, &good[..3]), Err(MsgsError::TooShort { len: 3 }));
        let mut xcdr2 = good.clone();
        xcdr2[1] = 0x07;
        assert_eq!(
            decode_leaves(reg(), Clock::ROS_NAME, &xcdr2),
            Err(MsgsError::UnsupportedEncapsulation(0x00, 0x07))
        );
        assert!(matches!(decode_leaves(reg(), "nope_msgs/msg/Nope", &good), Err(MsgsError::UnknownType(_))));
        let mut padded = good.clone();
        padded.extend([0; 3]);
        assert!(decode_leaves(reg(), Clock::ROS_NAME, &padded).is_ok());
        padded.push(0);
        assert_eq!(
            decode_leaves(reg(), Clock::ROS_NAME, &padded),
            Err(MsgsError::TrailingBytes { trailing: 4 })
        );
        // bool other than 0/1.
        let mut ack = encode_cdr(&CommandAck::default()).unwrap();
        ack[8] = 2;
        assert!(matches!(decode_leaves(reg(), CommandAck::ROS_NAME, &ack), Err(MsgsError::CdrDecode(_))));
        // A string whose last byte is not NUL, and one that is not UTF-8.
        let mut text = encode_cdr(&crate::std_msgs::String { data: "ab".into() }).unwrap();
        text[10] = b'c';
        assert!(decode_leaves(reg(), "std_msgs/msg/String", &text).is_err());
        text[10] = 0;
        text[8] = 0xFF;
        assert!(decode_leaves(reg(), "std_msgs/msg/String", &text).is_err());
    }

    #[test]
    fn every_truncation_is_an_error() {
        for (name, bytes) in corpus() {
            assert!(decode_leaves(reg(), name, &bytes).is_ok(), "{name}");
            for len in 0..bytes.len() {
                let result = decode_leaves(reg(), name, &bytes[..len]);
                assert!(result.is_err(), "{name} truncated to {len} of {} bytes decoded", bytes.len());
            }
        }
    }

    #[test]
    fn hostile_lengths_fail_fast() {
        let huge = 0xFFFF_FFF0u32.to_le_bytes();
        let start = Instant::now();
        // A string length.
        let mut text = encode_cdr(&crate::std_msgs::String { data: "x".into() }).unwrap();
        text[4..8].copy_from_slice(&huge);
        assert!(matches!(decode_leaves(reg(), "std_msgs/msg/String", &text), Err(MsgsError::CdrDecode(_))));
        // The count of a byte sequence, of a float64 sequence, and of a nested sequence, each
        // the last 4 bytes of a message whose sequence is empty.
        let mut empty_image = image();
        empty_image.data.clear();
        let mut empty_batch = sample_batch();
        empty_batch.samples.clear();
        let cases = [
            (Image::ROS_NAME, encode_cdr(&empty_image).unwrap()),
            (SampleBatch::ROS_NAME, encode_cdr(&empty_batch).unwrap()),
            (DiagnosticArray::ROS_NAME, encode_cdr(&DiagnosticArray::default()).unwrap()),
            (ImpactArray::ROS_NAME, encode_cdr(&ImpactArray::default()).unwrap()),
        ];
        for (name, mut bytes) in cases {
            let n = bytes.len();
            assert_eq!(bytes[n - 4..], [0; 4], "{name}");
            bytes[n - 4..].copy_from_slice(&huge);
            assert!(decode_leaves(reg(), name, &bytes).is_err(), "{name}");
            assert!(first_difference(reg(), name, &bytes, &bytes).is_err(), "{name}");
        }
        // A wstring length in a custom type.
        let mut r = Registry::new();
        r.add_msg("test_msgs", "W", "wstring w").unwrap();
        let mut w = crate::CDR_LE_HEADER.to_vec();
        w.extend(huge);
        assert!(decode_leaves(&r, "test_msgs/msg/W", &w).is_err());
        assert!(start.elapsed() < Duration::from_secs(2), "took {:?}", start.elapsed());
    }

    #[test]
    fn nesting_depth_is_bounded() {
        let mut r = Registry::new();
        r.add_msg("test_msgs", "Node", "Node[] children").unwrap();
        let chain = |levels: usize| {
            let mut b = crate::CDR_LE_HEADER.to_vec();
            for _ in 0..levels - 1 {
                b.extend(1u32.to_le_bytes());
            }
            b.extend(0u32.to_le_bytes());
            b
        };
        assert_eq!(decode_leaves(&r, "test_msgs/msg/Node", &chain(MAX_NESTING_DEPTH)).unwrap(), vec![]);
        assert_eq!(
            decode_leaves(&r, "test_msgs/msg/Node", &chain(MAX_NESTING_DEPTH + 1)),
            Err(MsgsError::TooDeep("test_msgs/msg/Node".to_string(), MAX_NESTING_DEPTH))
        );
        // A message without fields is rosidl's one dummy byte.
        r.add_msg("test_msgs", "Empty", "# nothing").unwrap();
        let mut e = crate::CDR_LE_HEADER.to_vec();
        e.push(0);
        let l = decode_leaves(&r, "test_msgs/msg/Empty", &e).unwrap();
        assert_eq!(l, vec![Leaf { path: EMPTY_STRUCT_MEMBER.into(), value: Value::Uint(0) }]);
    }

    /// xorshift64: a tiny deterministic generator.
    struct XorShift(u64);

    impl XorShift {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
    }

    #[test]
    fn random_and_mutated_bytes_never_panic() {
        let registry = reg();
        let names: Vec<&str> =
            registry.type_names().into_iter().filter(|n| registry.message(n).is_ok()).collect();
        let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
        let mut decoded = 0usize;
        for round in 0..3000 {
            let len = (rng.next() % 200) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            if round % 2 == 0 && bytes.len() >= 4 {
                // Mostly-valid header so the payload gets parsed.
                bytes[..4].copy_from_slice(&[0, u8::from(round % 4 == 0), 0, 0]);
            }
            if round % 3 == 0 {
                // Small lengths and counts make deeper parses likely.
                for b in bytes.iter_mut().skip(4) {
                    *b %= 4;
                }
            }
            for name in &names {
                decoded += usize::from(decode_leaves(registry, name, &bytes).is_ok());
            }
        }
        // Mutations of valid messages: flip bytes, then also compare against the original.
        for (name, good) in corpus() {
            for _ in 0..300 {
                let mut bytes = good.clone();
                for _ in 0..1 + rng.next() % 4 {
                    let i = (rng.next() as usize) % bytes.len();
                    bytes[i] = rng.next() as u8;
                }
                let _ = decode_leaves(registry, name, &bytes);
                let _ = first_difference(registry, name, &good, &bytes);
            }
        }
        assert!(decoded > 0, "no random input decoded at all: the fuzzing reached no payload");
    }

    #[test]
    fn value_display() {
        assert_eq!(Value::Float(9.81).to_string(), "9.81");
        assert_eq!(Value::Float(1.0).to_string(), "1.0");
        assert_eq!(Value::Int(-4).to_string(), "-4");
        assert_eq!(Value::Bool(true).to_string(), "true");
        assert_eq!(s("a\"b").to_string(), "\"a\\\"b\"");
        assert_eq!(Value::Bytes(vec![1, 0xAB]).to_string(), "<2 bytes: 01 ab>");
        assert_eq!(Value::Bytes(vec![0; 17]).to_string(), format!("<17 bytes:{} …>", " 00".repeat(16)));
    }
}
