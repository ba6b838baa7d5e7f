//! Telecommands: a raw Space Packet checked field by field and parsed into what the gateway
//! does with it, or refused with the failure code of the field that is wrong (docs/pus.md,
//! "Telecommands"). Nothing here panics on any input (bridge/tests/pus_fuzz.rs).

use spacepackets::ecss::tc::{GenericPusTcSecondaryHeader, PusTcReader};
use spacepackets::ecss::{PusError, PusPacket};

use super::{codes, ids, MAX_SCHEDULE_ENTRIES, MAX_TC_BYTES};

/// The request ID of a TC (ECSS-E-ST-70-41C 6.1.4.3): its first four bytes, packet ID and
/// packet sequence control, echoed in every ST[1] report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct RequestId(pub [u8; 4]);

impl RequestId {
    /// The request ID of a packet of at least 4 bytes.
    pub fn of(raw: &[u8]) -> Option<Self> {
        raw.get(..4).and_then(|b| <[u8; 4]>::try_from(b).ok()).map(Self)
    }

    /// The packet's sequence count (14 bits).
    pub fn seq_count(&self) -> u16 {
        u16::from_be_bytes([self.0[2], self.0[3]]) & 0x3fff
    }
}

/// Which success reports the TC asked for (its acknowledgement flags); failures are always
/// reported.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Acks {
    /// TM[1,1] acceptance success.
    pub acceptance: bool,
    /// TM[1,3] start success.
    pub start: bool,
    /// TM[1,7] completion success.
    pub completion: bool,
}

/// The drive command of a TC[8,1] SET_DRIVE or STOP_DRIVE, in the fields of
/// `spacegrains_msgs/srv/SetDrive_Request` (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveArgs {
    /// Command identifier, echoed on `drive/ack`.
    pub id: u32,
    /// 0 bottom, 1 top, 2 both.
    pub piston: u8,
    /// Zero-to-peak amplitude (m).
    pub amplitude_m: f64,
    /// Drive frequency (Hz); NaN in a STOP_DRIVE: the drive's frequency now.
    pub frequency_hz: f64,
    /// Phase (rad); NaN keeps the phase.
    pub phase_rad: f64,
    /// Ramp duration (s); 0 the shortest within the motor envelope.
    pub ramp_s: f64,
}

/// What a TC asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// TC[17,1]: are you alive?
    Ping,
    /// TC[8,1] with SET_DRIVE or STOP_DRIVE.
    Drive(DriveArgs),
    /// TC[3,31]: new collection intervals (ms of simulated time, 0: off) per report structure.
    HkIntervals(Vec<(u16, u32)>),
    /// TC[11,4]: time-tagged TCs, each released at its on-board time (ns since the mission
    /// epoch).
    Schedule(Vec<(u64, Vec<u8>)>),
}

/// A TC that passed every acceptance check.
#[derive(Clone, Debug, PartialEq)]
pub struct Telecommand {
    /// Its request ID.
    pub req: RequestId,
    /// The success reports it asked for.
    pub acks: Acks,
    /// What it asks for.
    pub request: Request,
}

/// A TC refused at acceptance: the code of the wrong field and why (docs/pus.md, "Failure
/// codes").
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refused {
    /// The request ID (zeros where the packet had fewer than 4 bytes).
    pub req: RequestId,
    /// The failure code.
    pub code: u16,
    /// The reason, naming the field and its value.
    pub reason: String,
}

fn refuse<T>(req: RequestId, code: u16, reason: String) -> Result<T, Refused> {
    Err(Refused { req, code, reason })
}

/// Checks the packet's primary header against the gateway's APID and the datagram's length.
fn check_primary(raw: &[u8], req: RequestId, apid: u16) -> Result<(), Refused> {
    if raw.len() < 6 {
        return refuse(
            req,
            codes::LENGTH,
            format!("packet of {} bytes: shorter than a primary header (6)", raw.len()),
        );
    }
    let declared = usize::from(u16::from_be_bytes([raw[4], raw[5]])) + 7;
    if declared != raw.len() {
        return refuse(
            req,
            codes::LENGTH,
            format!("packet data length field says {declared} bytes in all, the packet has {}", raw.len()),
        );
    }
    if raw.len() > MAX_TC_BYTES {
        return refuse(
            req,
            codes::LENGTH,
            format!("{} bytes: beyond the gateway's largest TC ({MAX_TC_BYTES})", raw.len()),
        );
    }
    let version = raw[0] >> 5;
    let is_tc = raw[0] & 0x10 != 0;
    let has_secondary = raw[0] & 0x08 != 0;
    if version != 0 || !is_tc || !has_secondary {
        return refuse(
            req,
            codes::VERSION,
            format!(
                "packet version {version}, type {}, secondary header {}: not a CCSDS version 1 TC with a PUS \
                 secondary header",
                if is_tc { "TC" } else { "TM" },
                if has_secondary { "present" } else { "absent" }
            ),
        );
    }
    let got = u16::from_be_bytes([raw[0], raw[1]]) & 0x07ff;
    if got != apid {
        return refuse(req, codes::APID, format!("apid = {got}: this gateway takes APID {apid}"));
    }
    if raw[2] >> 6 != 0b11 {
        return refuse(
            req,
            codes::SEGMENT,
            format!("sequence flags = {:#04b}: only unsegmented packets (0b11)", raw[2] >> 6),
        );
    }
    Ok(())
}

/// Parses one TC for APID `apid`. `None`: fewer than 4 bytes, no request ID to answer (the
/// caller counts it as dropped).
pub fn parse(raw: &[u8], apid: u16) -> Option<Result<Telecommand, Refused>> {
    let req = RequestId::of(raw)?;
    Some(parse_checked(raw, req, apid))
}

fn parse_checked(raw: &[u8], req: RequestId, apid: u16) -> Result<Telecommand, Refused> {
    check_primary(raw, req, apid)?;
    let tc = match PusTcReader::new(raw) {
        Ok(tc) => tc,
        Err(PusError::ChecksumFailure(crc)) => {
            return refuse(
                req,
                codes::CRC,
                format!("crc = {crc:#06x}: the CRC-16/CCITT-FALSE of the packet does not match"),
            )
        }
        Err(e) => return refuse(req, codes::LENGTH, format!("not a PUS-C TC: {e}")),
    };
    let pus_version = raw[6] >> 4;
    if pus_version != 2 {
        return refuse(req, codes::VERSION, format!("pus_version = {pus_version}: only PUS-C (2)"));
    }
    let flags = tc.ack_flags();
    let acks = Acks { acceptance: flags.acceptance(), start: flags.start(), completion: flags.completion() };
    let (service, subtype) = (PusPacket::service_type_id(&tc), PusPacket::message_subtype_id(&tc));
    let request = parse_request(req, service, subtype, tc.app_data())?;
    Ok(Telecommand { req, acks, request })
}

/// The request of service `service`, subtype `subtype` from its application data.
fn parse_request(req: RequestId, service: u8, subtype: u8, data: &[u8]) -> Result<Request, Refused> {
    let unknown_subtype = || {
        refuse(
            req,
            codes::SUBTYPE,
            format!("subtype = {subtype}: service {service} has no TC[{service},{subtype}] here"),
        )
    };
    match service {
        ids::TEST => match subtype {
            ids::TEST_PING => expect_len(req, data, 0, "TC[17,1]").map(|()| Request::Ping),
            _ => unknown_subtype(),
        },
        ids::FUNCTION => match subtype {
            ids::FUNCTION_PERFORM => parse_function(req, data),
            _ => unknown_subtype(),
        },
        ids::HK => match subtype {
            ids::HK_SET_INTERVALS => parse_intervals(req, data),
            _ => unknown_subtype(),
        },
        ids::SCHEDULING => match subtype {
            ids::SCHEDULING_INSERT => parse_schedule(req, data),
            _ => unknown_subtype(),
        },
        _ => refuse(
            req,
            codes::SERVICE,
            format!("service = {service}: not a service of this gateway (1, 3, 5, 8, 11, 17)"),
        ),
    }
}

fn expect_len(req: RequestId, data: &[u8], n: usize, what: &str) -> Result<(), Refused> {
    if data.len() == n {
        Ok(())
    } else {
        refuse(
            req,
            codes::APP_DATA,
            format!("{what}: application data of {} bytes, expected {n}", data.len()),
        )
    }
}

fn be_f64(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    f64::from_be_bytes(a)
}

fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// TC[8,1]: function ID (u16), then the function's arguments.
fn parse_function(req: RequestId, data: &[u8]) -> Result<Request, Refused> {
    if data.len() < 2 {
        return refuse(
            req,
            codes::APP_DATA,
            format!("TC[8,1]: application data of {} bytes, no function ID", data.len()),
        );
    }
    let function = u16::from_be_bytes([data[0], data[1]]);
    let args = &data[2..];
    match function {
        ids::FN_SET_DRIVE => {
            expect_len(req, args, 37, "TC[8,1] SET_DRIVE arguments")?;
            Ok(Request::Drive(DriveArgs {
                id: be_u32(args, 0),
                piston: args[4],
                amplitude_m: be_f64(args, 5),
                frequency_hz: be_f64(args, 13),
                phase_rad: be_f64(args, 21),
                ramp_s: be_f64(args, 29),
            }))
        }
        ids::FN_STOP_DRIVE => {
            expect_len(req, args, 12, "TC[8,1] STOP_DRIVE arguments")?;
            Ok(Request::Drive(DriveArgs {
                id: be_u32(args, 0),
                piston: 2,
                amplitude_m: 0.0,
                frequency_hz: f64::NAN,
                phase_rad: f64::NAN,
                ramp_s: be_f64(args, 4),
            }))
        }
        _ => refuse(
            req,
            codes::FUNCTION,
            format!("function_id = {function}: no such function (1 SET_DRIVE, 2 STOP_DRIVE)"),
        ),
    }
}

/// TC[3,31]: N (u8), then N × (SID u16, collection interval u32 in ms of simulated time).
fn parse_intervals(req: RequestId, data: &[u8]) -> Result<Request, Refused> {
    let Some((&n, rest)) = data.split_first() else {
        return refuse(
            req,
            codes::APP_DATA,
            "TC[3,31]: no application data (N, then N × (sid, interval_ms))".into(),
        );
    };
    expect_len(req, rest, usize::from(n) * 6, "TC[3,31] (sid u16, interval_ms u32) pairs")?;
    let pairs =
        rest.chunks_exact(6).map(|c| (u16::from_be_bytes([c[0], c[1]]), be_u32(c, 2))).collect::<Vec<_>>();
    for &(sid, interval_ms) in &pairs {
        if !super::hk::SIDS.contains(&sid) {
            return refuse(
                req,
                codes::SID,
                format!("sid = {sid}: no such housekeeping structure ({:?})", super::hk::SIDS),
            );
        }
        if interval_ms != 0
            && !(super::hk::MIN_INTERVAL_MS..=super::hk::MAX_INTERVAL_MS).contains(&interval_ms)
        {
            return refuse(
                req,
                codes::INTERVAL,
                format!(
                    "interval_ms = {interval_ms}: outside [{}, {}] ms (0 stops the report)",
                    super::hk::MIN_INTERVAL_MS,
                    super::hk::MAX_INTERVAL_MS
                ),
            );
        }
    }
    Ok(Request::HkIntervals(pairs))
}

/// TC[11,4]: one or more activities, each a release time (CUC 4 + 2 bytes without P-field)
/// followed by the TC itself, as long as its own packet length says: the layout tmtccmd's
/// `create_time_tagged_cmd` and sat-rs write (no count N before them).
fn parse_schedule(req: RequestId, data: &[u8]) -> Result<Request, Refused> {
    let mut rest = data;
    let mut out = Vec::new();
    while !rest.is_empty() {
        let i = out.len();
        if i == MAX_SCHEDULE_ENTRIES {
            return refuse(
                req,
                codes::APP_DATA,
                format!("TC[11,4]: more than {MAX_SCHEDULE_ENTRIES} activities"),
            );
        }
        if rest.len() < 6 + 6 {
            return refuse(
                req,
                codes::APP_DATA,
                format!("TC[11,4]: activity {i} is cut short ({} bytes left)", rest.len()),
            );
        }
        let release_ns = super::time::cuc_ns(&rest[..6]);
        let len = usize::from(u16::from_be_bytes([rest[10], rest[11]])) + 7;
        let Some(tc) = rest.get(6..6 + len) else {
            return refuse(
                req,
                codes::APP_DATA,
                format!("TC[11,4]: activity {i}'s TC says {len} bytes, {} left", rest.len() - 6),
            );
        };
        out.push((release_ns, tc.to_vec()));
        rest = &rest[6 + len..];
    }
    if out.is_empty() {
        return refuse(req, codes::APP_DATA, "TC[11,4]: no activity (release time, TC)".into());
    }
    Ok(Request::Schedule(out))
}
