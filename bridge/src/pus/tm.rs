//! TM packets: the PUS-C TM secondary header (time stamp [`super::time`]), the per-APID
//! sequence count and the per-service message type counters, and the ST[1] and ST[17]
//! reports (docs/pus.md, "Telemetry").

use arbitrary_int::{u11, u14};
use spacepackets::ecss::tm::{PusTmCreator, PusTmSecondaryHeader};
use spacepackets::ecss::{CreatorConfig, MessageTypeId};
use spacepackets::SpHeader;

use super::ids;
use super::tc::RequestId;
use super::time::cuc_stamp;

/// Builds the gateway's TM packets, counting them.
#[derive(Debug, Clone)]
pub struct TmWriter {
    apid: u16,
    epoch_unix_ns: i64,
    seq: u16,
    counters: [u16; 256],
}

impl TmWriter {
    /// Packets of `apid`, stamped from the mission epoch `epoch_unix_ns`.
    pub fn new(apid: u16, epoch_unix_ns: i64) -> Self {
        TmWriter { apid, epoch_unix_ns, seq: 0, counters: [0; 256] }
    }

    /// One TM[service, subtype] at `stamp_ns` (simulated time, ns since the Unix epoch)
    /// with source data `data`: primary header, secondary header, data, CRC.
    pub fn packet(&mut self, service: u8, subtype: u8, stamp_ns: i64, data: &[u8]) -> Vec<u8> {
        let stamp = cuc_stamp(stamp_ns.saturating_sub(self.epoch_unix_ns));
        let counter = &mut self.counters[usize::from(service)];
        let mut sp = SpHeader::new_from_apid(u11::new(self.apid & 0x7ff));
        sp.set_seq_count(u14::new(self.seq));
        let sec = PusTmSecondaryHeader::new(MessageTypeId::new(service, subtype), *counter, 0, &stamp);
        let tm = PusTmCreator::new(sp, sec, data, CreatorConfig::default());
        self.seq = (self.seq + 1) & 0x3fff;
        *counter = counter.wrapping_add(1);
        let mut out = Vec::with_capacity(tm.len_written());
        // Writing into a Vec never runs out of room.
        let _ = tm.append_to_vec(&mut out);
        out
    }

    /// A verification success report TM[1, `subtype`] (1, 3 or 7): the request ID.
    pub fn success(&mut self, subtype: u8, req: RequestId, stamp_ns: i64) -> Vec<u8> {
        self.packet(ids::VERIFICATION, subtype, stamp_ns, &req.0)
    }

    /// A verification failure report TM[1, `subtype`] (2, 4 or 8): the request ID, the failure
    /// code (u16), the reason (UTF-8, at most [`MAX_REASON_BYTES`], cut on a character).
    pub fn failure(
        &mut self,
        subtype: u8,
        req: RequestId,
        code: u16,
        reason: &str,
        stamp_ns: i64,
    ) -> Vec<u8> {
        let mut data = Vec::with_capacity(6 + reason.len());
        data.extend_from_slice(&req.0);
        data.extend_from_slice(&code.to_be_bytes());
        let mut cut = reason.len().min(MAX_REASON_BYTES);
        while !reason.is_char_boundary(cut) {
            cut -= 1;
        }
        data.extend_from_slice(&reason.as_bytes()[..cut]);
        self.packet(ids::VERIFICATION, subtype, stamp_ns, &data)
    }
}

/// Most bytes of a failure reason in a TM[1,x] (a drive refusal is under 300).
pub const MAX_REASON_BYTES: usize = 1024;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use spacepackets::ecss::tm::PusTmReader;

    #[test]
    fn reports_parse_back_with_counts_stamps_and_crc() {
        let mut w = TmWriter::new(0x64, 0);
        let req = RequestId([0x18, 0x64, 0xc0, 0x05]);
        let a = w.success(1, req, 1_500_000_000);
        let b = w.failure(4, req, 0x102, "amplitude_m = 0.5 exceeds the motor envelope", 2_000_000_000);
        let ra = PusTmReader::new(&a, 6).unwrap();
        assert_eq!((ra.service_type_id(), ra.message_subtype_id(), ra.source_data()), (1, 1, &req.0[..]));
        assert_eq!(ra.timestamp(), [0, 0, 0, 1, 0x80, 0]);
        let rb = PusTmReader::new(&b, 6).unwrap();
        assert_eq!(u16::from_be_bytes([b[2], b[3]]) & 0x3fff, 1);
        assert_eq!(&rb.source_data()[4..6], &[0x01, 0x02]);
        assert!(std::str::from_utf8(&rb.source_data()[6..]).unwrap().starts_with("amplitude_m"));
        // Stamps count from the mission epoch: 1 s after the Unix epoch here.
        let mut late = TmWriter::new(0x64, 1_000_000_000);
        let e = late.success(7, req, 2_500_000_000);
        assert_eq!(PusTmReader::new(&e, 6).unwrap().timestamp(), [0, 0, 0, 1, 0x80, 0]);
        let long = "é".repeat(MAX_REASON_BYTES);
        let c = w.failure(2, req, 1, &long, 0);
        let rc = PusTmReader::new(&c, 6).unwrap();
        assert!(std::str::from_utf8(&rc.source_data()[6..]).is_ok());
    }
}
