//! The CCSDS / PUS-C gateway (cargo feature `pus`; docs/pus.md; decision 0015): the twin as a
//! payload that ground software (Yamcs, OpenC3, tmtccmd, SCOS-2000) operates with CCSDS Space
//! Packets carrying PUS-C services, over UDP or TCP on the loopback unless asked otherwise.
//!
//! It is a [`crate::bus::Transport`] like DDS and Zenoh: fed by the node's fan-out (every
//! message it publishes, from which it builds housekeeping and events), handing the drive
//! commands it receives to the node as `drive/set` requests, so that they take exactly the
//! path and the validation of the bus's (the node answers with the `SetDrive` response, which
//! becomes the ST[1] start and completion reports).
//!
//! | module | what |
//! |---|---|
//! | [`tc`] | a raw TC checked field by field and parsed, or refused with a failure code |
//! | [`tm`] | TM packets: ST[1] verification, ST[17] ping replies, sequence counts |
//! | [`hk`] | ST[3] housekeeping structures and ST[5] events from the published messages |
//! | [`time`] | the CUC on-board time |
//! | [`gateway`] | the services, without IO: TCs and published messages in, TMs and commands out |
//! | [`link`] | the network side: UDP datagrams or TCP with a length-delimited framing |
//! | [`xtce`] | the XTCE 1.2 database of every TM and TC above (`bridge xtce`) |
//! | [`endpoint`] | `udp:127.0.0.1:PORT[,tm=ADDR:PORT][,remote]` and `tcp:…` |

pub mod endpoint;
pub mod gateway;
pub mod hk;
pub mod link;
pub mod tc;
pub mod time;
pub mod tm;
pub mod transport;
pub mod xtce;

pub use endpoint::{Framing, PusEndpoint};
pub use gateway::{Gateway, GatewayStats, RawPacket};
pub use transport::PusTransport;

/// The application process ID of the twin: every TC it takes and every TM it sends.
pub const APID: u16 = 0x064;

/// Largest TC the gateway takes (bytes, whole packet): a SET_DRIVE is 52, a TC[11,4] with
/// [`MAX_SCHEDULE_ENTRIES`] drive commands about 3 kB.
pub const MAX_TC_BYTES: usize = 4096;

/// Most activities one TC[11,4] may insert.
pub const MAX_SCHEDULE_ENTRIES: usize = 64;

/// Most activities waiting in the time-based schedule at once.
pub const MAX_SCHEDULED: usize = 4096;

/// Service and subtype numbers (ECSS-E-ST-70-41C) and the function IDs of ST[8].
pub mod ids {
    /// ST[1] request verification.
    pub const VERIFICATION: u8 = 1;
    /// TM[1,1] acceptance success.
    pub const ACCEPTANCE_SUCCESS: u8 = 1;
    /// TM[1,2] acceptance failure.
    pub const ACCEPTANCE_FAILURE: u8 = 2;
    /// TM[1,3] start success.
    pub const START_SUCCESS: u8 = 3;
    /// TM[1,4] start failure.
    pub const START_FAILURE: u8 = 4;
    /// TM[1,7] completion success.
    pub const COMPLETION_SUCCESS: u8 = 7;
    /// TM[1,8] completion failure.
    pub const COMPLETION_FAILURE: u8 = 8;
    /// ST[3] housekeeping.
    pub const HK: u8 = 3;
    /// TM[3,25] housekeeping parameter report.
    pub const HK_REPORT: u8 = 25;
    /// TC[3,31] modify the collection interval of housekeeping structures.
    pub const HK_SET_INTERVALS: u8 = 31;
    /// ST[5] event reporting.
    pub const EVENT: u8 = 5;
    /// ST[8] function management.
    pub const FUNCTION: u8 = 8;
    /// TC[8,1] perform a function.
    pub const FUNCTION_PERFORM: u8 = 1;
    /// ST[11] time-based scheduling.
    pub const SCHEDULING: u8 = 11;
    /// TC[11,4] insert activities into the time-based schedule.
    pub const SCHEDULING_INSERT: u8 = 4;
    /// ST[17] test.
    pub const TEST: u8 = 17;
    /// TC[17,1] are-you-alive connection test.
    pub const TEST_PING: u8 = 1;
    /// TM[17,2] are-you-alive connection report.
    pub const TEST_PONG: u8 = 2;
    /// TC[8,1] function: set the drive (the fields of `drive/set`).
    pub const FN_SET_DRIVE: u16 = 1;
    /// TC[8,1] function: stop the drive (both pistons to amplitude 0, the drive's frequency).
    pub const FN_STOP_DRIVE: u16 = 2;
}

/// Failure codes of ST[1] failure reports (u16); the report's data is the reason, UTF-8.
pub mod codes {
    /// Acceptance: the CRC does not match.
    pub const CRC: u16 = 1;
    /// Acceptance: the packet length field, the datagram's or frame's length, or a packet too short.
    pub const LENGTH: u16 = 2;
    /// Acceptance: another APID.
    pub const APID: u16 = 3;
    /// Acceptance: a service the gateway does not have.
    pub const SERVICE: u16 = 4;
    /// Acceptance: a subtype the service does not have.
    pub const SUBTYPE: u16 = 5;
    /// Acceptance: application data of the wrong length or layout.
    pub const APP_DATA: u16 = 6;
    /// Acceptance: not a CCSDS version 1 TC with a PUS-C secondary header.
    pub const VERSION: u16 = 7;
    /// Acceptance: an unknown TC[8,1] function ID.
    pub const FUNCTION: u16 = 8;
    /// Acceptance: an unknown housekeeping structure ID.
    pub const SID: u16 = 9;
    /// Acceptance: a collection interval out of range.
    pub const INTERVAL: u16 = 10;
    /// Acceptance: a segmented packet (only unsegmented ones are taken).
    pub const SEGMENT: u16 = 11;
    /// Acceptance: the time-based schedule is full, or a release time is already past.
    pub const SCHEDULE: u16 = 12;
    /// Start: the drive refused `piston`.
    pub const PISTON: u16 = 0x101;
    /// Start: the drive refused `amplitude_m`.
    pub const AMPLITUDE: u16 = 0x102;
    /// Start: the drive refused `frequency_hz`.
    pub const FREQUENCY: u16 = 0x103;
    /// Start: the drive refused `phase_rad`.
    pub const PHASE: u16 = 0x104;
    /// Start: the drive refused `ramp_s`.
    pub const RAMP: u16 = 0x105;
    /// Start: the drive's queue of ramps is full.
    pub const QUEUE: u16 = 0x106;
    /// Start: the node could not read the request (never expected: the gateway encodes it).
    pub const MALFORMED: u16 = 0x107;

    /// The start failure code of a drive refusal, from the field its reason names first
    /// (every `drive/ack` reason names the field it is about, docs/ICD.md).
    pub fn of_drive_reason(reason: &str) -> u16 {
        if reason.starts_with("malformed") {
            return MALFORMED;
        }
        let fields = [
            ("piston", PISTON),
            ("amplitude_m", AMPLITUDE),
            ("frequency_hz", FREQUENCY),
            ("phase_rad", PHASE),
            ("ramp_s", RAMP),
            ("queue", QUEUE),
        ];
        fields
            .iter()
            .filter_map(|&(name, code)| reason.find(name).map(|at| (at, code)))
            .min()
            .map_or(QUEUE, |(_, code)| code)
    }
}

/// What the gateway runs with.
#[derive(Clone, Debug, PartialEq)]
pub struct PusConfig {
    /// Where it listens and sends.
    pub endpoint: PusEndpoint,
    /// Its APID ([`APID`]).
    pub apid: u16,
    /// The mission epoch the CUC time counts from (ns since the Unix epoch, UTC). Default 0:
    /// the run's start, since today's stamps count a run's t = 0 as the Unix epoch.
    pub epoch_unix_ns: i64,
    /// Depth of the outgoing TM queue (packets); beyond it a TM is dropped and counted.
    pub queue_depth: usize,
}

impl PusConfig {
    /// The defaults for `endpoint`.
    pub fn new(endpoint: PusEndpoint) -> Self {
        PusConfig { endpoint, apid: APID, epoch_unix_ns: 0, queue_depth: 4096 }
    }
}

#[cfg(test)]
mod tests {
    use super::codes::*;

    #[test]
    fn drive_refusals_get_the_code_of_the_field_they_name_first() {
        assert_eq!(of_drive_reason("piston = 7: unknown piston code (0 bottom, 1 top, 2 both)"), PISTON);
        assert_eq!(of_drive_reason("amplitude_m is NaN: must be a finite number"), AMPLITUDE);
        assert_eq!(of_drive_reason("amplitude_m = 0.5 at frequency_hz = 10: peak acceleration"), AMPLITUDE);
        assert_eq!(of_drive_reason("frequency_hz = 1e9 is outside the motor envelope"), FREQUENCY);
        assert_eq!(of_drive_reason("ramp_s = 0.0001 is shorter than the drive's shortest ramp"), RAMP);
        assert_eq!(of_drive_reason("60 ramps are already queued (the last ends at t = 1 s)"), QUEUE);
        assert_eq!(of_drive_reason("the whole-box cell moves as one: address piston 'both'"), PISTON);
        assert_eq!(of_drive_reason("malformed spacegrains_msgs/srv/SetDrive_Request (3 bytes)"), MALFORMED);
    }
}
