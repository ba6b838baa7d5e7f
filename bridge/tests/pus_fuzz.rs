//! Property tests of the PUS gateway (issue 17): random and mutated TC packets, 10 000 by
//! default (500 cases of 20 packets into one gateway each; `PROPTEST_CASES` sets the case
//! count). Whatever arrives, the gateway never panics, and each packet is answered or counted:
//! under 4 bytes it is counted as unanswerable; otherwise it is refused with a TM[1,2] that
//! carries its request ID, or accepted (TM[1,1] when asked for) and carried out: a drive
//! command becomes exactly one `drive/set` request, whose response gives TM[1,3] or TM[1,4].
//! Every TM the gateway writes is a PUS-C TM with a good CRC.
#![cfg(feature = "pus")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use arbitrary_int::{u11, u14};
use bridge::pus::{Gateway, PusConfig, PusEndpoint};
use bridge::Incoming;
use msgs::catalogue::{Catalogue, TopicKey};
use msgs::spacegrains_msgs::SetDriveResponse;
use proptest::prelude::*;
use spacepackets::ecss::tc::{PusTcCreator, PusTcSecondaryHeader};
use spacepackets::ecss::tm::PusTmReader;
use spacepackets::ecss::{CreatorConfig, MessageTypeId};
use spacepackets::SpHeader;

const APID: u16 = bridge::pus::APID;

fn tc(service: u8, subtype: u8, ack: u8, seq: u16, apid: u16, data: &[u8]) -> Vec<u8> {
    let mut sp = SpHeader::new_from_apid(u11::new(apid & 0x7ff));
    sp.set_seq_count(u14::new(seq & 0x3fff));
    let mut sec = PusTcSecondaryHeader::new_simple(MessageTypeId::new(service, subtype));
    sec.ack_flags = spacepackets::ecss::tc::AckFlags::new_with_raw_value(arbitrary_int::u4::new(ack & 0xf));
    PusTcCreator::new(sp, sec, data, CreatorConfig::default()).to_vec().unwrap()
}

fn crc16(data: &[u8]) -> u16 {
    spacepackets::crc::CRC_CCITT_FALSE.checksum(data)
}

/// A TC the gateway knows, with arguments anywhere in their range.
fn template() -> impl Strategy<Value = Vec<u8>> {
    let seq = any::<u16>();
    let ack = 0u8..16;
    let f = prop_oneof![Just(0.0), Just(f64::NAN), Just(1e9), -1.0f64..1.0, 0.0f64..0.01, 0.0f64..100.0];
    let drive =
        (any::<u32>(), 0u8..4, f.clone(), f.clone(), f.clone(), f).prop_map(|(id, p, a, fr, ph, r)| {
            let mut d = vec![0, 1];
            d.extend(id.to_be_bytes());
            d.push(p);
            for x in [a, fr, ph, r] {
                d.extend(x.to_be_bytes());
            }
            d
        });
    let stop = (any::<u32>(), 0.0f64..1.0)
        .prop_map(|(id, r)| [vec![0, 2], id.to_be_bytes().to_vec(), r.to_be_bytes().to_vec()].concat());
    let hk = (0u16..8, prop_oneof![Just(0u32), 0u32..10_000])
        .prop_map(|(sid, ms)| [vec![1], sid.to_be_bytes().to_vec(), ms.to_be_bytes().to_vec()].concat());
    let body = prop_oneof![
        Just((17u8, 1u8, Vec::new())),
        drive.prop_map(|d| (8, 1, d)),
        stop.prop_map(|d| (8, 1, d)),
        hk.prop_map(|d| (3, 31, d)),
        (any::<u32>(), 0u16..0x8000).prop_map(|(s, f)| {
            let inner = tc(17, 1, 0xf, 1, APID, &[]);
            (11, 4, [s.min(20).to_be_bytes().to_vec(), f.to_be_bytes().to_vec(), inner].concat())
        }),
        (any::<u8>(), any::<u8>(), proptest::collection::vec(any::<u8>(), 0..48)),
    ];
    let apid = prop_oneof![9 => Just(APID), 1 => 0u16..0x800];
    (body, ack, seq, apid).prop_map(|((s, st, d), ack, seq, apid)| tc(s, st, ack, seq, apid, &d))
}

#[derive(Debug, Clone)]
enum Mutation {
    None,
    Byte(usize, u8),
    Cut(usize),
    Extend(Vec<u8>),
    /// A byte changed, then the CRC made right again, so that the parse goes past it.
    ByteFixCrc(usize, u8),
}

fn packet() -> impl Strategy<Value = Vec<u8>> {
    let mutation = prop_oneof![
        3 => Just(Mutation::None),
        2 => (any::<usize>(), any::<u8>()).prop_map(|(i, v)| Mutation::Byte(i, v)),
        1 => any::<usize>().prop_map(Mutation::Cut),
        1 => proptest::collection::vec(any::<u8>(), 1..8).prop_map(Mutation::Extend),
        3 => (any::<usize>(), any::<u8>()).prop_map(|(i, v)| Mutation::ByteFixCrc(i, v)),
    ];
    prop_oneof![
        8 => (template(), mutation).prop_map(|(mut p, m)| {
            match m {
                Mutation::None => {}
                Mutation::Byte(i, v) => {
                    let n = p.len();
                    p[i % n] = v;
                }
                Mutation::Cut(i) => p.truncate(i % (p.len() + 1)),
                Mutation::Extend(b) => p.extend(b),
                Mutation::ByteFixCrc(i, v) => {
                    let n = p.len() - 2;
                    p[i % n] = v;
                    let crc = crc16(&p[..n]);
                    p[n..].copy_from_slice(&crc.to_be_bytes());
                }
            }
            p
        }),
        1 => proptest::collection::vec(any::<u8>(), 0..80),
    ]
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(500)
}

/// The TMs since the last call, each checked to be a PUS-C TM with a good CRC: (service,
/// subtype, source data).
fn take_tm(g: &mut Gateway) -> Vec<(u8, u8, Vec<u8>)> {
    let mut raw = Vec::new();
    g.take_tm(&mut raw);
    raw.iter()
        .map(|p| {
            let tm = PusTmReader::new(p, 6).expect("a PUS-C TM with a good CRC");
            (tm.service_type_id(), tm.message_subtype_id(), tm.source_data().to_vec())
        })
        .collect()
}

fn reports_of(tms: &[(u8, u8, Vec<u8>)], req: &[u8], subtype: u8) -> usize {
    tms.iter().filter(|(s, st, d)| *s == 1 && *st == subtype && d.get(..4) == Some(req)).count()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn every_packet_is_answered_or_counted(packets in proptest::collection::vec(packet(), 20)) {
        let catalogue = Catalogue::default();
        let cfg = PusConfig::new("udp:127.0.0.1:1".parse::<PusEndpoint>().unwrap());
        let mut g = Gateway::new(&cfg, &catalogue);
        g.set_ground(true);
        let mut now_ns = 0i64;
        for (k, p) in packets.iter().enumerate() {
            now_ns += 1_000_000;
            g.on_publish(TopicKey::Clock, now_ns, &[]);
            let before = g.stats();
            let mut into: Vec<Incoming> = Vec::new();
            g.on_tc(p, &mut into);
            let after = g.stats();
            prop_assert_eq!(after.tc_received, before.tc_received + 1);
            let tms = take_tm(&mut g);
            if p.len() < 4 {
                prop_assert_eq!(after.tc_unanswerable, before.tc_unanswerable + 1);
                prop_assert!(tms.is_empty());
                continue;
            }
            let req = &p[..4];
            let refused = after.tc_refused - before.tc_refused;
            let accepted = after.tc_accepted - before.tc_accepted;
            prop_assert_eq!(refused + accepted, 1, "packet {} {:02x?}", k, p);
            if refused == 1 {
                prop_assert_eq!(reports_of(&tms, req, 2), 1, "no TM[1,2] for {:02x?}", p);
                prop_assert!(into.is_empty());
                continue;
            }
            prop_assert_eq!(reports_of(&tms, req, 2), 0);
            let ack_acceptance = p[6] & 0b1000 != 0;
            prop_assert_eq!(reports_of(&tms, req, 1), usize::from(ack_acceptance));
            prop_assert!(into.len() <= 1, "{} requests for one TC", into.len());
            for inc in into {
                let Incoming::Request { token, .. } = inc else { panic!("a drive command is a drive/set request") };
                let accept = k % 2 == 0;
                let resp = SetDriveResponse {
                    id: 1,
                    accepted: accept,
                    reason: if accept { String::new() } else { "amplitude_m = 1 exceeds the motor envelope".into() },
                    effective_time: msgs::builtin_interfaces::Time::from_nanos(now_ns),
                };
                g.on_response(token, &resp).unwrap();
                // The same token again is an error, not a second report.
                prop_assert!(g.on_response(token, &resp).is_err());
                let tms = take_tm(&mut g);
                prop_assert_eq!(reports_of(&tms, req, 4), usize::from(!accept));
            }
            // Scheduled TCs come back as TCs of their own; they must be answered as well.
            let mut released = Vec::new();
            g.advance(now_ns + 30_000_000_000);
            g.release_due(&mut released);
            let _ = take_tm(&mut g);
            for inc in released {
                if let Incoming::Request { token, .. } = inc {
                    let resp = SetDriveResponse { accepted: true, ..SetDriveResponse::default() };
                    g.on_response(token, &resp).unwrap();
                }
            }
            let _ = take_tm(&mut g);
            now_ns += 30_000_000_000;
        }
        // Housekeeping and events on whatever was published: never a panic.
        g.housekeeping();
        let _ = take_tm(&mut g);
    }
}
