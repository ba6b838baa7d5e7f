//! The gateway's services without IO: raw TCs and the node's published messages in; TM
//! packets, `drive/set` requests for the node and the raw traffic to record out. Its clock is
//! the simulated time of what the node publishes, so what it does at a given simulated time
//! does not depend on the wall clock (only on when the TCs arrive).

use std::collections::{BTreeMap, HashMap};

use msgs::catalogue::{Catalogue, TopicKey};
use msgs::spacegrains_msgs::{DriveState, SetDriveRequest, SetDriveResponse};

use super::hk::{self, EventState, Latest, Value, STRUCTURES};
use super::tc::{self, Acks, DriveArgs, Request, RequestId, Telecommand};
use super::tm::TmWriter;
use super::{codes, ids, PusConfig, MAX_SCHEDULED};
use crate::bus::{BusError, Incoming, ReplyToken};

pub use crate::bus::RawPacket;

/// What the gateway counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GatewayStats {
    /// TCs received (scheduled ones again when released).
    pub tc_received: u64,
    /// TCs that passed acceptance.
    pub tc_accepted: u64,
    /// TCs refused at acceptance (TM[1,2]).
    pub tc_refused: u64,
    /// TCs refused at start (TM[1,4]).
    pub tc_failed_start: u64,
    /// Packets too short to answer (under 4 bytes: no request ID), dropped.
    pub tc_unanswerable: u64,
    /// TM packets generated.
    pub tm_generated: u64,
}

struct Pending {
    req: RequestId,
    acks: Acks,
}

/// The services.
pub struct Gateway {
    apid: u16,
    epoch_unix_ns: i64,
    tm: TmWriter,
    now_ns: i64,
    drive_set: String,
    ground: bool,
    pending: HashMap<u64, Pending>,
    next_token: u64,
    completions: Vec<(i64, RequestId)>,
    latest: Latest,
    events: EventState,
    intervals_ms: [u32; 5],
    next_due_ns: [Option<i64>; 5],
    schedule: BTreeMap<(i64, u64), Vec<u8>>,
    scheduled_count: u64,
    out: Vec<Vec<u8>>,
    traffic: Vec<RawPacket>,
    stats: GatewayStats,
}

impl std::fmt::Debug for Gateway {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gateway")
            .field("apid", &self.apid)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

impl Gateway {
    /// The gateway of `cfg`, handing drive commands to the `drive/set` service of `catalogue`.
    pub fn new(cfg: &PusConfig, catalogue: &Catalogue) -> Self {
        let drive_set = catalogue.get(TopicKey::DriveSet).map_or_else(String::new, |s| s.name.clone());
        Gateway {
            apid: cfg.apid,
            epoch_unix_ns: cfg.epoch_unix_ns,
            tm: TmWriter::new(cfg.apid, cfg.epoch_unix_ns),
            now_ns: 0,
            drive_set,
            ground: false,
            pending: HashMap::new(),
            next_token: 1,
            completions: Vec::new(),
            latest: Latest::default(),
            events: EventState::default(),
            intervals_ms: STRUCTURES.map(|s| s.default_interval_ms),
            next_due_ns: [None; 5],
            schedule: BTreeMap::new(),
            scheduled_count: 0,
            out: Vec::new(),
            traffic: Vec::new(),
            stats: GatewayStats::default(),
        }
    }

    /// The counts so far.
    pub fn stats(&self) -> GatewayStats {
        self.stats
    }

    /// The gateway's clock: the newest stamp published (ns).
    pub fn now_ns(&self) -> i64 {
        self.now_ns
    }

    /// Moves the clock on to `sim_ns` (never back).
    pub fn advance(&mut self, sim_ns: i64) {
        self.now_ns = self.now_ns.max(sim_ns);
    }

    /// Whether a ground is there to receive periodic TM (housekeeping, events): once a TC came
    /// in, or from the start with a fixed TM destination.
    pub fn set_ground(&mut self, known: bool) {
        self.ground = known;
    }

    /// Moves the TM packets generated since the last call into `into`.
    pub fn take_tm(&mut self, into: &mut Vec<Vec<u8>>) {
        into.append(&mut self.out);
    }

    /// Moves the traffic (TCs taken, TMs generated) since the last call into `into`.
    pub fn take_traffic(&mut self, into: &mut Vec<RawPacket>) {
        into.append(&mut self.traffic);
    }

    /// Activities waiting in the time-based schedule.
    pub fn scheduled(&self) -> usize {
        self.schedule.len()
    }

    fn emit(&mut self, packet: Vec<u8>) {
        self.stats.tm_generated += 1;
        self.traffic.push(RawPacket { stamp_ns: self.now_ns, uplink: false, bytes: packet.clone() });
        self.out.push(packet);
    }

    fn success(&mut self, subtype: u8, req: RequestId) {
        let p = self.tm.success(subtype, req, self.now_ns);
        self.emit(p);
    }

    fn failure(&mut self, subtype: u8, req: RequestId, code: u16, reason: &str) {
        let p = self.tm.failure(subtype, req, code, reason, self.now_ns);
        self.emit(p);
    }

    fn event(&mut self, subtype: u8, id: u16, values: &[Value]) {
        let Some(def) = hk::EVENTS.iter().find(|e| e.id == id) else { return };
        if let Some(data) = hk::pack(id, def.params, values) {
            let p = self.tm.packet(ids::EVENT, subtype, self.now_ns, &data);
            self.emit(p);
        }
    }

    /// A TC from the ground: recorded, checked, answered; a drive command becomes a
    /// `drive/set` request in `into`.
    pub fn on_tc(&mut self, raw: &[u8], into: &mut Vec<Incoming>) {
        self.traffic.push(RawPacket { stamp_ns: self.now_ns, uplink: true, bytes: raw.to_vec() });
        self.handle(raw, into);
    }

    fn handle(&mut self, raw: &[u8], into: &mut Vec<Incoming>) {
        self.stats.tc_received += 1;
        match tc::parse(raw, self.apid) {
            None => self.stats.tc_unanswerable += 1,
            Some(Err(r)) => {
                self.stats.tc_refused += 1;
                self.failure(ids::ACCEPTANCE_FAILURE, r.req, r.code, &r.reason);
                let t_s = self.now_ns as f64 * 1e-9;
                let id = u32::from_be_bytes(r.req.0);
                self.event(
                    2,
                    hk::EV_REJECTED,
                    &[Value::F64(t_s), Value::U8(1), Value::U32(id), Value::U16(r.code)],
                );
            }
            Some(Ok(tc)) => {
                self.stats.tc_accepted += 1;
                if tc.acks.acceptance {
                    self.success(ids::ACCEPTANCE_SUCCESS, tc.req);
                }
                self.execute(tc, into);
            }
        }
    }

    fn start_failure(&mut self, req: RequestId, code: u16, reason: &str) {
        self.stats.tc_failed_start += 1;
        self.failure(ids::START_FAILURE, req, code, reason);
    }

    fn started_and_done(&mut self, tc: &Telecommand) {
        if tc.acks.start {
            self.success(ids::START_SUCCESS, tc.req);
        }
        if tc.acks.completion {
            self.success(ids::COMPLETION_SUCCESS, tc.req);
        }
    }

    fn execute(&mut self, tc: Telecommand, into: &mut Vec<Incoming>) {
        match &tc.request {
            Request::Ping => {
                if tc.acks.start {
                    self.success(ids::START_SUCCESS, tc.req);
                }
                let p = self.tm.packet(ids::TEST, ids::TEST_PONG, self.now_ns, &[]);
                self.emit(p);
                if tc.acks.completion {
                    self.success(ids::COMPLETION_SUCCESS, tc.req);
                }
            }
            Request::Drive(args) => self.drive(tc.req, tc.acks, *args, into),
            Request::HkIntervals(pairs) => {
                for &(sid, ms) in pairs {
                    let i = usize::from(sid - 1);
                    self.intervals_ms[i] = ms;
                    self.next_due_ns[i] = (ms > 0).then_some(self.now_ns);
                }
                self.started_and_done(&tc);
            }
            Request::Schedule(entries) => self.insert_schedule(&tc, entries),
        }
    }

    /// Hands a drive command to the node as a `drive/set` request (a STOP_DRIVE at the
    /// drive's frequency now, from `drive/state`).
    fn drive(&mut self, req: RequestId, acks: Acks, mut args: DriveArgs, into: &mut Vec<Incoming>) {
        if args.frequency_hz.is_nan() {
            let state: Option<DriveState> = self.latest.drive_state();
            let Some(state) = state else {
                return self.start_failure(
                    req,
                    codes::FREQUENCY,
                    "STOP_DRIVE: no drive/state published yet to take the frequency from",
                );
            };
            args.frequency_hz = state.target_frequency_hz;
        }
        let request = SetDriveRequest {
            id: args.id,
            piston: args.piston,
            amplitude_m: args.amplitude_m,
            frequency_hz: args.frequency_hz,
            phase_rad: args.phase_rad,
            ramp_s: args.ramp_s,
        };
        let cdr = match msgs::encode_cdr(&request) {
            Ok(c) => c,
            Err(e) => {
                return self.start_failure(req, codes::MALFORMED, &format!("encoding the request: {e}"))
            }
        };
        let token = self.next_token;
        self.next_token += 1;
        self.pending.insert(token, Pending { req, acks });
        into.push(Incoming::Request {
            service: self.drive_set.clone(),
            cdr,
            token: ReplyToken(token),
            received_unix_ns: wall_ns(),
        });
    }

    /// The node's answer to a `drive/set` request: TM[1,3] and TM[1,7] (when the command takes
    /// effect), or TM[1,4] with the drive's reason.
    pub fn on_response(&mut self, token: ReplyToken, resp: &SetDriveResponse) -> Result<(), BusError> {
        let Some(p) = self.pending.remove(&token.0) else {
            return Err(BusError::UnknownToken { transport: "pus", token: token.0 });
        };
        if !resp.accepted {
            let code = codes::of_drive_reason(&resp.reason);
            self.start_failure(p.req, code, &resp.reason);
            return Ok(());
        }
        if p.acks.start {
            self.success(ids::START_SUCCESS, p.req);
        }
        if p.acks.completion {
            let t = &resp.effective_time;
            let effective_ns = i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec);
            if effective_ns <= self.now_ns {
                self.success(ids::COMPLETION_SUCCESS, p.req);
            } else {
                self.completions.push((effective_ns, p.req));
            }
        }
        Ok(())
    }

    /// Checks and inserts the activities of a TC[11,4] (each TC must pass acceptance now, and
    /// be due no earlier than now).
    fn insert_schedule(&mut self, tc: &Telecommand, entries: &[(u64, Vec<u8>)]) {
        if self.schedule.len() + entries.len() > MAX_SCHEDULED {
            let n = self.schedule.len();
            return self.start_failure(
                tc.req,
                codes::SCHEDULE,
                &format!("the schedule holds {n} of {MAX_SCHEDULED} activities"),
            );
        }
        for (i, (release_ns, raw)) in entries.iter().enumerate() {
            let at = i64::try_from(*release_ns).unwrap_or(i64::MAX).saturating_add(self.epoch_unix_ns);
            if at < self.now_ns {
                let reason = format!(
                    "activity {i}: release_t_s = {:.6} is before the on-board time now ({:.6} s)",
                    *release_ns as f64 * 1e-9,
                    (self.now_ns - self.epoch_unix_ns) as f64 * 1e-9
                );
                return self.start_failure(tc.req, codes::SCHEDULE, &reason);
            }
            match tc::parse(raw, self.apid) {
                None => {
                    return self.start_failure(
                        tc.req,
                        codes::SCHEDULE,
                        &format!("activity {i}: not a TC ({} bytes)", raw.len()),
                    )
                }
                Some(Err(r)) => {
                    return self.start_failure(tc.req, r.code, &format!("activity {i}: {}", r.reason))
                }
                Some(Ok(inner)) if matches!(inner.request, Request::Schedule(_)) => {
                    return self.start_failure(
                        tc.req,
                        codes::SCHEDULE,
                        &format!("activity {i}: a TC[11,4] cannot be scheduled"),
                    )
                }
                Some(Ok(_)) => {}
            }
        }
        for (release_ns, raw) in entries {
            let at = i64::try_from(*release_ns).unwrap_or(i64::MAX).saturating_add(self.epoch_unix_ns);
            self.scheduled_count += 1;
            self.schedule.insert((at, self.scheduled_count), raw.clone());
        }
        self.started_and_done(tc);
    }

    /// Releases the scheduled TCs whose time has come (in release order), each handled as if
    /// it had just arrived.
    pub fn release_due(&mut self, into: &mut Vec<Incoming>) {
        while let Some(entry) = self.schedule.first_entry() {
            if entry.key().0 > self.now_ns {
                break;
            }
            let raw = entry.remove();
            self.handle(&raw, into);
        }
    }

    /// A message the node published: the clock moves on; completions and events that are due
    /// go out.
    pub fn on_publish(&mut self, key: TopicKey, stamp_ns: i64, cdr: &[u8]) {
        self.now_ns = self.now_ns.max(stamp_ns);
        self.latest.note(key, cdr);
        if !self.completions.is_empty() {
            let now = self.now_ns;
            let (due, later): (Vec<_>, Vec<_>) = self.completions.drain(..).partition(|(t, _)| *t <= now);
            self.completions = later;
            for (_, req) in due {
                self.success(ids::COMPLETION_SUCCESS, req);
            }
        }
        let event = self.events.on_message(key, stamp_ns, cdr);
        if !self.ground {
            return;
        }
        if let Some((subtype, id, values)) = event {
            self.event(subtype, id, &values);
        }
    }

    /// The housekeeping reports due by now, each from the latest message of its topics. Called
    /// at the node's polls, between engine chunks, when every message stamped before now has
    /// been published: a report never mixes two sample times.
    pub fn housekeeping(&mut self) {
        if !self.ground {
            return;
        }
        for (i, s) in STRUCTURES.iter().enumerate() {
            let interval_ns = i64::from(self.intervals_ms[i]) * 1_000_000;
            if interval_ns == 0 {
                continue;
            }
            let due = *self.next_due_ns[i].get_or_insert(self.now_ns.div_euclid(interval_ns) * interval_ns);
            if self.now_ns < due {
                continue;
            }
            self.next_due_ns[i] = Some((self.now_ns.div_euclid(interval_ns) + 1) * interval_ns);
            let Some(values) = self.latest.values(s.sid) else { continue };
            if let Some(data) = hk::pack(s.sid, s.params, &values) {
                let p = self.tm.packet(ids::HK, ids::HK_REPORT, self.now_ns, &data);
                self.emit(p);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use msgs::builtin_interfaces::Time;
    use msgs::std_msgs::Header;
    use spacepackets::ecss::tm::PusTmReader;

    use super::*;
    use crate::pus::PusEndpoint;

    fn gateway() -> Gateway {
        let cfg = PusConfig::new("udp:127.0.0.1:1".parse::<PusEndpoint>().unwrap());
        let mut g = Gateway::new(&cfg, &Catalogue::default());
        g.set_ground(true);
        g
    }

    /// A TC of the gateway's APID with sequence count `seq` and acknowledgement flags `ack`.
    fn tc(service: u8, subtype: u8, seq: u16, ack: u8, data: &[u8]) -> Vec<u8> {
        let len = (5 + data.len() + 1) as u16;
        let mut p = vec![0x18, 0x64, 0xc0 | (seq >> 8) as u8, seq as u8];
        p.extend(len.to_be_bytes());
        p.extend([0x20 | ack, service, subtype, 0, 0]);
        p.extend(data);
        let crc = spacepackets::crc::CRC_CCITT_FALSE.checksum(&p);
        p.extend(crc.to_be_bytes());
        p
    }

    /// (service, subtype, CUC stamp, source data) of every TM since the last call.
    fn tms(g: &mut Gateway) -> Vec<(u8, u8, Vec<u8>, Vec<u8>)> {
        let mut raw = Vec::new();
        g.take_tm(&mut raw);
        raw.iter()
            .map(|p| {
                let tm = PusTmReader::new(p, 6).unwrap();
                let sec = &p[7..9];
                (sec[0], sec[1], tm.timestamp().to_vec(), tm.source_data().to_vec())
            })
            .collect()
    }

    fn drive_state(g: &mut Gateway, t_ns: i64, frequency_hz: f64) {
        let s = DriveState {
            header: Header { stamp: Time::from_nanos(t_ns), frame_id: "cell".into() },
            frequency_hz,
            target_frequency_hz: frequency_hz,
            last_command_id: 4,
            ..DriveState::default()
        };
        g.on_publish(TopicKey::DriveState, t_ns, &msgs::encode_cdr(&s).unwrap());
    }

    #[test]
    fn success_reports_follow_the_ack_flags_and_failures_always_go_out() {
        let mut g = gateway();
        let mut into = Vec::new();
        g.on_tc(&tc(17, 1, 1, 0b0000, &[]), &mut into);
        let got: Vec<(u8, u8)> = tms(&mut g).iter().map(|t| (t.0, t.1)).collect();
        assert_eq!(got, [(17, 2)], "no flags: only the ping's report");
        g.on_tc(&tc(17, 9, 2, 0b0000, &[]), &mut into);
        let got: Vec<(u8, u8)> = tms(&mut g).iter().map(|t| (t.0, t.1)).collect();
        assert_eq!(got, [(1, 2), (5, 2)], "a refusal and its event, whatever the flags");
        assert!(into.is_empty());
    }

    #[test]
    fn a_stop_takes_the_drive_frequency_and_completes_when_the_command_takes_effect() {
        let mut g = gateway();
        let mut into = Vec::new();
        let stop = [vec![0, 2], 9u32.to_be_bytes().to_vec(), 0.5f64.to_be_bytes().to_vec()].concat();
        // No drive/state yet: nothing to take the frequency from.
        g.on_tc(&tc(8, 1, 1, 0b1111, &stop), &mut into);
        let t = tms(&mut g);
        assert_eq!((t[1].0, t[1].1, u16::from_be_bytes([t[1].3[4], t[1].3[5]])), (1, 4, codes::FREQUENCY));
        drive_state(&mut g, 1_000_000, 12.5);
        g.on_tc(&tc(8, 1, 2, 0b1111, &stop), &mut into);
        let Some(Incoming::Request { cdr, token, service, .. }) = into.pop() else { panic!("no request") };
        assert_eq!(service, "/spacegrains/drive/set");
        let req: SetDriveRequest = msgs::decode_cdr(&cdr).unwrap();
        assert_eq!(
            (req.id, req.piston, req.amplitude_m, req.frequency_hz, req.ramp_s),
            (9, 2, 0.0, 12.5, 0.5)
        );
        // Effective at 0.25 s (behind a ramp): start now, completion then.
        let resp = SetDriveResponse {
            id: 9,
            accepted: true,
            reason: String::new(),
            effective_time: Time::from_nanos(250_000_000),
        };
        let _ = tms(&mut g);
        g.on_response(token, &resp).unwrap();
        let got: Vec<(u8, u8)> = tms(&mut g).iter().map(|t| (t.0, t.1)).collect();
        assert_eq!(got, [(1, 3)]);
        g.on_publish(TopicKey::Clock, 249_000_000, &[]);
        assert!(tms(&mut g).is_empty());
        g.on_publish(TopicKey::Clock, 250_000_000, &[]);
        let done = tms(&mut g);
        assert_eq!((done[0].0, done[0].1, &done[0].2[..4]), (1, 7, &[0, 0, 0, 0][..]));
        assert_eq!(u16::from_be_bytes([done[0].2[4], done[0].2[5]]), 0x4000, "0.25 s in 2^-16 s");
    }

    #[test]
    fn housekeeping_is_due_on_multiples_of_its_interval_and_a_tc_changes_it() {
        let mut g = gateway();
        let mut into = Vec::new();
        let reports = |g: &mut Gateway, t_ms: i64| {
            drive_state(g, t_ms * 1_000_000, 10.0);
            g.advance(t_ms * 1_000_000 + 1);
            g.housekeeping();
            tms(g).iter().filter(|t| (t.0, t.1) == (3, 25)).count()
        };
        // Only SID 1 has its topic here; 100 ms by default.
        let first: Vec<usize> = (0..=250).step_by(10).map(|t| reports(&mut g, t)).collect();
        assert_eq!(first.iter().sum::<usize>(), 3, "{first:?}");
        let data = [vec![1u8], 1u16.to_be_bytes().to_vec(), 20u32.to_be_bytes().to_vec()].concat();
        g.on_tc(&tc(3, 31, 1, 0b1111, &data), &mut into);
        let _ = tms(&mut g);
        let later: usize = (260..=460).step_by(10).map(|t| reports(&mut g, t)).sum();
        assert_eq!(later, 11, "every 20 ms from 260 to 460 ms");
    }
}
