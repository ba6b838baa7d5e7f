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
