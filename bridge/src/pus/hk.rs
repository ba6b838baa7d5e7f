//! ST[3] housekeeping and ST[5] events, drawn from the messages the node publishes (the same
//! values the MCAP recording holds). Every structure and event is described by a table here
//! ([`STRUCTURES`], [`EVENTS`]): the packets are written from it and the XTCE file is
//! generated from it (`bridge xtce`), so the two cannot disagree.

use std::collections::BTreeMap;

use msgs::catalogue::{Piston, TopicKey, Wall};
use msgs::geometry_msgs::{AccelStamped, WrenchStamped};
use msgs::spacegrains_msgs::{CommandAck, DriveState, PistonState, ProtocolEvent, ScienceTelemetry};

/// How a parameter is encoded (big-endian).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// IEEE 754 binary64.
    F64,
    /// Unsigned 32 bits.
    U32,
    /// Unsigned 16 bits.
    U16,
    /// Unsigned 8 bits.
    U8,
}

impl Kind {
    /// Bytes on the wire.
    pub fn bytes(self) -> usize {
        match self {
            Kind::F64 => 8,
            Kind::U32 => 4,
            Kind::U16 => 2,
            Kind::U8 => 1,
        }
    }
}

/// One parameter of a report or event: name (XTCE parameter name), encoding, unit and meaning.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Param {
    /// Name, with its unit in it where it has one (`amplitude_m`).
    pub name: &'static str,
    /// Encoding.
    pub kind: Kind,
    /// SI unit (empty: none).
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
}

const fn p(name: &'static str, kind: Kind, unit: &'static str, description: &'static str) -> Param {
    Param { name, kind, unit, description }
}

/// A housekeeping structure: TM[3,25] with its SID (u16) and then its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Structure {
    /// Structure ID.
    pub sid: u16,
    /// Name.
    pub name: &'static str,
    /// Default collection interval (ms of simulated time).
    pub default_interval_ms: u32,
    /// Parameters after the SID.
    pub params: &'static [Param],
}

const SAMPLE: Param =
    p("sample_t_s", Kind::F64, "s", "stamp of the newest message summarised (simulated time)");

/// The housekeeping structures.
pub const STRUCTURES: [Structure; 5] = [
    Structure {
        sid: 1,
        name: "drive",
        default_interval_ms: 100,
        params: &[
            SAMPLE,
            p("frequency_hz", Kind::F64, "Hz", "drive frequency now"),
            p("target_frequency_hz", Kind::F64, "Hz", "drive frequency at the end of the ramp"),
            p("bottom_amplitude_m", Kind::F64, "m", "bottom piston amplitude now"),
            p("bottom_target_amplitude_m", Kind::F64, "m", "bottom piston amplitude at the end of the ramp"),
            p("bottom_phase_rad", Kind::F64, "rad", "bottom piston phase"),
            p("bottom_ramp_progress", Kind::F64, "", "bottom piston ramp progress, 0 to 1"),
            p("top_amplitude_m", Kind::F64, "m", "top piston amplitude now"),
            p("top_target_amplitude_m", Kind::F64, "m", "top piston amplitude at the end of the ramp"),
            p("top_phase_rad", Kind::F64, "rad", "top piston phase"),
            p("top_ramp_progress", Kind::F64, "", "top piston ramp progress, 0 to 1"),
            p("last_command_id", Kind::U32, "", "identifier of the last accepted drive command"),
        ],
    },
    Structure {
        sid: 2,
        name: "pistons",
        default_interval_ms: 100,
        params: &[
            SAMPLE,
            p("bottom_position_m", Kind::F64, "m", "bottom piston face position along z"),
            p("bottom_velocity_m_s", Kind::F64, "m/s", "bottom piston velocity along z"),
            p(
                "bottom_commanded_acceleration_m_s2",
                Kind::F64,
                "m/s^2",
                "bottom piston commanded acceleration",
            ),
            p("bottom_grain_force_n", Kind::F64, "N", "force of the grains on the bottom piston along z"),
            p("bottom_injected_power_w", Kind::F64, "W", "power the bottom piston injects into the grains"),
            p("top_position_m", Kind::F64, "m", "top piston face position along z"),
            p("top_velocity_m_s", Kind::F64, "m/s", "top piston velocity along z"),
            p("top_commanded_acceleration_m_s2", Kind::F64, "m/s^2", "top piston commanded acceleration"),
            p("top_grain_force_n", Kind::F64, "N", "force of the grains on the top piston along z"),
            p("top_injected_power_w", Kind::F64, "W", "power the top piston injects into the grains"),
        ],
    },
    Structure {
        sid: 3,
        name: "walls",
        default_interval_ms: 100,
        params: &[
            SAMPLE,
            p(
                "sensor_mask",
                Kind::U8,
                "",
                "bit i: wall i (bottom, top, x_minus, x_plus, y_minus, y_plus) has a force sensor",
            ),
            p("bottom_force_z_n", Kind::F64, "N", "bottom wall sensor force along z (NaN: no sensor)"),
            p("top_force_z_n", Kind::F64, "N", "top wall sensor force along z (NaN: no sensor)"),
            p("x_minus_force_x_n", Kind::F64, "N", "x_minus wall sensor force along x (NaN: no sensor)"),
            p("x_plus_force_x_n", Kind::F64, "N", "x_plus wall sensor force along x (NaN: no sensor)"),
            p("y_minus_force_y_n", Kind::F64, "N", "y_minus wall sensor force along y (NaN: no sensor)"),
            p("y_plus_force_y_n", Kind::F64, "N", "y_plus wall sensor force along y (NaN: no sensor)"),
        ],
    },
    Structure {
        sid: 4,
        name: "gravity",
        default_interval_ms: 1000,
        params: &[
            SAMPLE,
            p("gravity_x_m_s2", Kind::F64, "m/s^2", "residual acceleration along x, cell frame"),
            p("gravity_y_m_s2", Kind::F64, "m/s^2", "residual acceleration along y, cell frame"),
            p("gravity_z_m_s2", Kind::F64, "m/s^2", "residual acceleration along z, cell frame"),
        ],
    },
    Structure {
        sid: 5,
        name: "science",
        default_interval_ms: 1000,
        params: &[
            SAMPLE,
            p("ks_statistic_z", Kind::F64, "", "KS statistic T_z of the grain z positions"),
            p("ks_statistic_xy", Kind::F64, "", "KS statistic T_xy between x and y positions"),
            p("ks_threshold", Kind::F64, "", "critical value K_alpha"),
            p(
                "regime",
                Kind::U8,
                "",
                "0 unknown, 1 gas, 2 partial cluster, 3 complete cluster, 4 bouncing aggregate",
            ),
            p("granular_temperature_j", Kind::F64, "J", "granular temperature"),
            p("cluster_z_m", Kind::F64, "m", "cluster centre along z"),
            p("cluster_thickness_m", Kind::F64, "m", "cluster thickness along z"),
            p("packing_fraction", Kind::F64, "", "volume fraction of the grains"),
        ],
    },
];

/// The SIDs, in order.
pub const SIDS: [u16; 5] = [1, 2, 3, 4, 5];

/// Shortest collection interval a TC may set (ms of simulated time).
pub const MIN_INTERVAL_MS: u32 = 1;
/// Longest collection interval a TC may set (ms of simulated time).
pub const MAX_INTERVAL_MS: u32 = 3_600_000;

/// An ST[5] event: TM[5, subtype] with its event ID (u16) and then its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventDef {
    /// Event definition ID.
    pub id: u16,
    /// Name.
    pub name: &'static str,
    /// What it reports.
    pub description: &'static str,
    /// Auxiliary data after the ID.
    pub params: &'static [Param],
}

/// Event ID: a protocol event (`protocol/events`); TM[5,3] for a failed check, else TM[5,1].
pub const EV_PROTOCOL: u16 = 1;
/// Event ID: the regime of the grains changed (`science`), TM[5,1].
pub const EV_REGIME: u16 = 2;
/// Event ID: a command was rejected, TM[5,2].
pub const EV_REJECTED: u16 = 3;

/// The events.
pub const EVENTS: [EventDef; 3] = [
    EventDef {
        id: EV_PROTOCOL,
        name: "protocol_event",
        description: "an event of the protocol runner (protocol/events)",
        params: &[
            p("event_t_s", Kind::F64, "s", "simulated time of the event"),
            p("kind", Kind::U8, "", "0 step started, 1 step ended, 2 check passed, 3 check failed"),
            p("step_index", Kind::U32, "", "zero-based index of the protocol step"),
        ],
    },
    EventDef {
        id: EV_REGIME,
        name: "regime_change",
        description: "the regime of the grains changed (science)",
        params: &[
            SAMPLE,
            p("from_regime", Kind::U8, "", "regime before (codes of the science structure)"),
            p("to_regime", Kind::U8, "", "regime now"),
        ],
    },
    EventDef {
        id: EV_REJECTED,
        name: "command_rejected",
        description: "a command was rejected: by the gateway at acceptance, or by the drive (drive/ack)",
        params: &[
            p("rejected_t_s", Kind::F64, "s", "simulated time of the rejection"),
            p(
                "source",
                Kind::U8,
                "",
                "1 the gateway refused a TC at acceptance, 2 the drive refused a command",
            ),
            p("command_id", Kind::U32, "", "the drive command's id, or the TC's request ID (4 bytes)"),
            p("failure_code", Kind::U16, "", "failure code of the field (docs/pus.md)"),
        ],
    },
];

/// A parameter value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// [`Kind::F64`].
    F64(f64),
    /// [`Kind::U32`].
    U32(u32),
    /// [`Kind::U16`].
    U16(u16),
    /// [`Kind::U8`].
    U8(u8),
}

/// `head` (u16) then `values`, big-endian, checked against `params`: `None` if a value's kind
/// is not its parameter's (a programming error the tests catch).
pub fn pack(head: u16, params: &[Param], values: &[Value]) -> Option<Vec<u8>> {
    if params.len() != values.len() {
        return None;
    }
    let mut out = head.to_be_bytes().to_vec();
    for (p, v) in params.iter().zip(values) {
        match (p.kind, v) {
            (Kind::F64, Value::F64(x)) => out.extend_from_slice(&x.to_be_bytes()),
            (Kind::U32, Value::U32(x)) => out.extend_from_slice(&x.to_be_bytes()),
            (Kind::U16, Value::U16(x)) => out.extend_from_slice(&x.to_be_bytes()),
            (Kind::U8, Value::U8(x)) => out.push(*x),
            _ => return None,
        }
    }
    Some(out)
}

fn secs(t: &msgs::builtin_interfaces::Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

/// The latest message of each topic the structures summarise.
#[derive(Debug, Default, Clone)]
pub struct Latest {
    cdr: BTreeMap<TopicKey, Vec<u8>>,
}

impl Latest {
    /// Whether `key` feeds a structure.
    pub fn wants(key: TopicKey) -> bool {
        matches!(
            key,
            TopicKey::DriveState
                | TopicKey::PistonState(_)
                | TopicKey::WallForce(_)
                | TopicKey::Gravity
                | TopicKey::Science
        )
    }

    /// Keeps `cdr` as the latest of `key` (if a structure wants it).
    pub fn note(&mut self, key: TopicKey, cdr: &[u8]) {
        if Self::wants(key) {
            let slot = self.cdr.entry(key).or_default();
            slot.clear();
            slot.extend_from_slice(cdr);
        }
    }

    fn get<T: serde::de::DeserializeOwned>(&self, key: TopicKey) -> Option<T> {
        self.cdr.get(&key).and_then(|b| msgs::decode_cdr(b).ok())
    }

    /// The latest `drive/state`, if any.
    pub fn drive_state(&self) -> Option<DriveState> {
        self.get(TopicKey::DriveState)
    }

    /// The values of structure `sid`, or `None` while its topics have not been seen.
    pub fn values(&self, sid: u16) -> Option<Vec<Value>> {
        use Value::{F64, U32, U8};
        Some(match sid {
            1 => {
                let d: DriveState = self.get(TopicKey::DriveState)?;
                vec![
                    F64(secs(&d.header.stamp)),
                    F64(d.frequency_hz),
                    F64(d.target_frequency_hz),
                    F64(d.bottom_amplitude_m),
                    F64(d.bottom_target_amplitude_m),
                    F64(d.bottom_phase_rad),
                    F64(d.bottom_ramp_progress),
                    F64(d.top_amplitude_m),
                    F64(d.top_target_amplitude_m),
                    F64(d.top_phase_rad),
                    F64(d.top_ramp_progress),
                    U32(d.last_command_id),
                ]
            }
            2 => {
                let b: PistonState = self.get(TopicKey::PistonState(Piston::Bottom))?;
                let t: PistonState = self.get(TopicKey::PistonState(Piston::Top))?;
                let mut v = vec![F64(secs(&b.header.stamp).max(secs(&t.header.stamp)))];
                for s in [b, t] {
                    v.extend([
                        F64(s.position_m),
                        F64(s.velocity_m_s),
                        F64(s.commanded_acceleration_m_s2),
                        F64(s.grain_force_n),
                        F64(s.injected_power_w),
                    ]);
                }
                v
            }
            3 => self.walls()?,
            4 => {
                let g: AccelStamped = self.get(TopicKey::Gravity)?;
                let a = g.accel.linear;
                vec![F64(secs(&g.header.stamp)), F64(a.x), F64(a.y), F64(a.z)]
            }
            5 => {
                let s: ScienceTelemetry = self.get(TopicKey::Science)?;
                vec![
                    F64(secs(&s.header.stamp)),
                    F64(s.ks_statistic_z),
                    F64(s.ks_statistic_xy),
                    F64(s.ks_threshold),
                    U8(s.regime),
                    F64(s.granular_temperature_j),
                    F64(s.cluster_z_m),
                    F64(s.cluster_thickness_m),
                    F64(s.packing_fraction),
                ]
            }
            _ => return None,
        })
    }

    fn walls(&self) -> Option<Vec<Value>> {
        let mut mask = 0u8;
        let mut stamp = f64::NEG_INFINITY;
        let mut forces = Vec::with_capacity(6);
        for (i, wall) in Wall::ALL.into_iter().enumerate() {
            let w: Option<WrenchStamped> = self.get(TopicKey::WallForce(wall));
            forces.push(Value::F64(w.as_ref().map_or(f64::NAN, |w| {
                mask |= 1 << i;
                stamp = stamp.max(secs(&w.header.stamp));
                let f = w.wrench.force;
                match wall {
                    Wall::Bottom | Wall::Top => f.z,
                    Wall::XMinus | Wall::XPlus => f.x,
                    Wall::YMinus | Wall::YPlus => f.y,
                }
            })));
        }
        if mask == 0 {
            return None;
        }
        Some([Value::F64(stamp), Value::U8(mask)].into_iter().chain(forces).collect())
    }
}

/// What the events need to remember between messages.
#[derive(Debug, Default, Clone)]
pub struct EventState {
    regime: Option<u8>,
}

impl EventState {
    /// The events a published message raises: `(subtype, event ID, values)`.
    pub fn on_message(&mut self, key: TopicKey, stamp_ns: i64, cdr: &[u8]) -> Option<(u8, u16, Vec<Value>)> {
        use Value::{F64, U16, U32, U8};
        match key {
            TopicKey::ProtocolEvents => {
                let e: ProtocolEvent = msgs::decode_cdr(cdr).ok()?;
                let subtype = if e.kind == ProtocolEvent::CHECK_FAILED { 3 } else { 1 };
                Some((subtype, EV_PROTOCOL, vec![F64(secs(&e.header.stamp)), U8(e.kind), U32(e.step_index)]))
            }
            TopicKey::Science => {
                let s: ScienceTelemetry = msgs::decode_cdr(cdr).ok()?;
                let before = self.regime.replace(s.regime)?;
                (before != s.regime)
                    .then(|| (1, EV_REGIME, vec![F64(secs(&s.header.stamp)), U8(before), U8(s.regime)]))
            }
            TopicKey::DriveAck => {
                let a: CommandAck = msgs::decode_cdr(cdr).ok()?;
                (!a.accepted).then(|| {
                    let code = super::codes::of_drive_reason(&a.reason);
                    (2, EV_REJECTED, vec![F64(stamp_ns as f64 * 1e-9), U8(2), U32(a.id), U16(code)])
                })
            }
            _ => None,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_consistent() {
        assert_eq!(STRUCTURES.map(|s| s.sid), SIDS);
        for s in STRUCTURES {
            assert!((MIN_INTERVAL_MS..=MAX_INTERVAL_MS).contains(&s.default_interval_ms));
            let mut names: Vec<_> = s.params.iter().map(|p| p.name).collect();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), s.params.len(), "{}", s.name);
        }
        assert!(pack(1, STRUCTURES[3].params, &[Value::F64(0.0); 4]).is_some());
        assert!(pack(1, STRUCTURES[3].params, &[Value::U8(0); 4]).is_none());
    }
}
