//! On-board time: CUC (CCSDS 301.0-B-4 §3.2) counted from the mission epoch, 4 octets of
//! seconds and 2 of binary fraction (2⁻¹⁶ s ≈ 15.3 µs), without P-field in the packets. The
//! implicit P-field is [`P_FIELD`] (agency-defined epoch: the mission epoch). The gateway's
//! clock is the twin's simulated time, as the stamps of what it publishes give it (ns since the
//! Unix epoch; today a run's t = 0 is the Unix epoch), less the mission epoch
//! ([`super::PusConfig::epoch_unix_ns`], by default the Unix epoch too: CUC = simulated time).

use spacepackets::time::cuc::CucTime;

/// The P-field the time stamps imply (never sent): `0b0_010_11_10`: no extension, time code
/// 010 (agency-defined epoch), 4 octets of coarse time, 2 of fine time.
pub const P_FIELD: u8 = 0b0010_1110;

/// Length of a time stamp in a packet (bytes).
pub const STAMP_LEN: usize = 6;

/// The CUC stamp (no P-field) of `ns` nanoseconds since the mission epoch: the seconds
/// counter, then the fraction rounded down to 2⁻¹⁶ s. Before the epoch: 0; beyond 2³² s: the
/// largest stamp.
pub fn cuc_stamp(ns: i64) -> [u8; STAMP_LEN] {
    let ns = ns.max(0) as u64;
    let secs = ns / 1_000_000_000;
    let (counter, fraction) = match u32::try_from(secs) {
        Ok(s) => (s, (((ns % 1_000_000_000) << 16) / 1_000_000_000) as u16),
        Err(_) => (u32::MAX, u16::MAX),
    };
    let cuc = CucTime::new_with_medium_fractions(counter, fraction);
    let mut with_p = [0u8; 1 + STAMP_LEN];
    let mut out = [0u8; STAMP_LEN];
    // 7 bytes always fit a 4 + 2 octet CUC with its 1-byte P-field.
    if cuc.write_to_slice(&mut with_p).is_ok() {
        out.copy_from_slice(&with_p[1..]);
    }
    out
}

/// Nanoseconds since the mission epoch of a 6-byte CUC stamp (no P-field), rounded to the
/// nearest ns.
pub fn cuc_ns(stamp: &[u8]) -> u64 {
    let mut b = [0u8; STAMP_LEN];
    let n = stamp.len().min(STAMP_LEN);
    b[..n].copy_from_slice(&stamp[..n]);
    let secs = u64::from(u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
    let fraction = u64::from(u16::from_be_bytes([b[4], b[5]]));
    secs * 1_000_000_000 + (fraction * 1_000_000_000 + (1 << 15)) / (1 << 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_count_seconds_and_fractions_from_the_epoch() {
        assert_eq!(cuc_stamp(0), [0; 6]);
        assert_eq!(cuc_stamp(-5), [0; 6]);
        assert_eq!(cuc_stamp(1_500_000_000), [0, 0, 0, 1, 0x80, 0]);
        assert_eq!(cuc_stamp(i64::MAX), [0xff; 6]);
        for ns in [0i64, 1_000_000, 1_234_567_890, 86_400_000_000_123] {
            let back = cuc_ns(&cuc_stamp(ns)) as i64;
            assert!((back - ns).abs() <= 15_259, "{ns} -> {back}");
        }
        assert_eq!(cuc_ns(&[0, 0, 0, 2, 0x40, 0]), 2_250_000_000);
    }
}
