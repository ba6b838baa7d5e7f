//! The node on the bus: fans every encoded output out to the MCAP recording and to each network
//! transport, takes the drive commands the transports received, and paces simulated time.
//!
//! Commands (docs/ICD.md, "Commands and pacing"): between engine chunks the node polls every
//! transport. Chunks end on whole multiples of [`BUS_CHUNK_S`] of simulated time, so a
//! command received while the engine computes the chunk `(k−1)·1 ms … k·1 ms` is applied at
//! t = k·1 ms (or, with `--pace realtime` when the engine is ahead, at the first boundary after
//! it arrived). Each command is decoded here (a malformed payload is rejected with its reason,
//! never a panic), recorded on `<ns>/drive/command` in the MCAP, applied by the instrument, and
//! acknowledged on `<ns>/drive/ack` (bus and MCAP); a `drive/set` request also gets the
//! acknowledgement as its response.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use bridge::{Incoming, RawPacket, Transport, TransportStats};
use msgs::catalogue::{Catalogue, TopicKey};
use msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use msgs::spacegrains_msgs::{DriveCommand as WireCommand, SetDriveRequest, SetDriveResponse, SpacePacket};

pub mod link;

pub use link::{Link, LinkFault, LinkFaultKind};

use crate::instrument::drive::{CommandAck, DriveCommand, PistonSel};
use crate::instrument::{Instrument, Output, OutputSink};
use crate::record::{encode, ros_time, McapSink, ProtocolEventOut};

/// Simulated time between two polls of the bus (s): commands take effect on these boundaries.
pub const BUS_CHUNK_S: f64 = 1e-3;

/// How simulated time relates to the wall clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pace {
    /// As fast as the engine runs.
    Max,
    /// Simulated time never runs ahead of the wall clock (the node sleeps when it is ahead);
    /// when the engine cannot keep up, the lag is reported.
    Realtime,
}

impl Pace {
    /// `max` or `realtime`.
    pub fn name(self) -> &'static str {
        match self {
            Pace::Max => "max",
            Pace::Realtime => "realtime",
        }
    }
}

/// Where the run stands against the wall clock.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PacingState {
    /// Simulated seconds per wall second since the start.
    pub real_time_factor: f64,
    /// How far simulated time is behind the wall clock (s, ≥ 0).
    pub lag_s: f64,
    /// Largest lag so far (s).
    pub max_lag_s: f64,
}

/// Holds simulated time to the wall clock ([`Pace::Realtime`]) and measures the lag.
#[derive(Debug)]
pub struct Pacer {
    pace: Pace,
    start: Instant,
    t0_s: f64,
    /// The latest figures.
    pub state: PacingState,
}

impl Pacer {
    /// Starts the wall clock now, at simulated time `t0_s`.
    pub fn new(pace: Pace, t0_s: f64) -> Self {
        Pacer { pace, start: Instant::now(), t0_s, state: PacingState::default() }
    }

    /// The pace.
    pub fn pace(&self) -> Pace {
        self.pace
    }

    /// After a chunk that ended at simulated time `t_s`: sleeps while the simulation is ahead
    /// of the wall clock (realtime pace), then updates the figures.
    pub fn after_chunk(&mut self, t_s: f64) {
        let sim = (t_s - self.t0_s).max(0.0);
        if self.pace == Pace::Realtime {
            let ahead = sim - self.start.elapsed().as_secs_f64();
            if ahead > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(ahead));
            }
        }
        let wall = self.start.elapsed().as_secs_f64().max(1e-9);
        let lag = (wall - sim).max(0.0);
        self.state.real_time_factor = sim / wall;
        self.state.lag_s = lag;
        self.state.max_lag_s = self.state.max_lag_s.max(lag);
    }
}

/// One transport and what the node counted for it.
struct Attached {
    transport: Box<dyn Transport>,
    /// `publish` calls that returned an error (the message is lost for this transport).
    errors: u64,
    last_error: Option<String>,
}

/// The node's output: the MCAP recording plus every transport.
pub struct Fanout {
    /// The recording (always written; telemetry is never dropped there).
    mcap: McapSink,
    transports: Vec<Attached>,
    catalogue: Catalogue,
    /// Pacing figures added to `/diagnostics` when set.
    pacing: Option<(Pace, PacingState)>,
    commands: CommandCounts,
    /// The transports' raw ground traffic on its way to the recording.
    packets: Vec<RawPacket>,
    /// The link to the ground (its faults hold or drop what the bus carries).
    link: Link,
    /// The protocol's faults as `/diagnostics` reports them, when it has any: (name, what,
    /// active now).
    faults: Option<Vec<(String, String, bool)>>,
}

/// The topics a run records: the plan's, and `<ns>/pus/packets` when it has a PUS gateway
/// (only then: a run without one records exactly what it did before the gateway existed).
pub fn recorded_keys(mut plan_keys: Vec<TopicKey>, pus_gateway: bool) -> Vec<TopicKey> {
    if pus_gateway {
        plan_keys.push(TopicKey::PusPackets);
    }
    plan_keys
}

/// Commands the node took from the bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CommandCounts {
    /// Commands received (topic and service), decoded or not.
    pub received: u64,
    /// Commands rejected (malformed, unknown piston, outside the envelope, …).
    pub rejected: u64,
    /// Most commands taken from the transports in one poll (between two engine chunks): how
    /// deep the transports' command queues got at the node's end.
    pub max_per_poll: u64,
}

impl std::fmt::Debug for Fanout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fanout")
            .field("transports", &self.transports.iter().map(|a| a.transport.name()).collect::<Vec<_>>())
            .finish_non_exhaustive()
    }
}

impl Fanout {
    /// The recording and the transports the node runs with (possibly none).
    pub fn new(mcap: McapSink, transports: Vec<Box<dyn Transport>>, catalogue: Catalogue) -> Self {
        Fanout {
            mcap,
            transports: transports
                .into_iter()
                .map(|transport| Attached { transport, errors: 0, last_error: None })
                .collect(),
            catalogue,
            pacing: None,
            commands: CommandCounts::default(),
            packets: Vec::new(),
            link: Link::default(),
            faults: None,
        }
    }

    /// Sets the link's faults (`loss_of_signal`, `bus_delay`): from then on the bus carries
    /// what such a link would; the recording is not affected.
    pub fn set_link(&mut self, link: Link) {
        self.link = link;
    }

    /// The link (its counters).
    pub fn link(&self) -> &Link {
        &self.link
    }

    /// Sets the protocol's faults that `/diagnostics` reports in a status of their own,
    /// `spacegrains: faults` (`None`: no such status, as for a protocol without faults).
    pub fn set_faults(&mut self, faults: Option<Vec<(String, String, bool)>>) {
        self.faults = faults;
    }

    /// The recording.
    pub fn recording(&self) -> &McapSink {
        &self.mcap
    }

    /// The recording, to write metadata or finish it.
    pub fn recording_mut(&mut self) -> &mut McapSink {
        &mut self.mcap
    }

    /// Sets the pace and pacing figures that `/diagnostics` reports (`None`: not paced).
    pub fn set_pacing(&mut self, pacing: Option<(Pace, PacingState)>) {
        self.pacing = pacing;
    }

    /// Commands taken from the bus so far.
    pub fn command_counts(&self) -> CommandCounts {
        self.commands
    }

    /// Whether any transport is attached.
    pub fn has_transports(&self) -> bool {
        !self.transports.is_empty()
    }

    /// Writes one encoded message to the recording and offers it to every transport, through
    /// the link (which may hold or drop it).
    pub fn send(&mut self, key: TopicKey, t_s: f64, cdr: &[u8]) -> Result<()> {
        self.mcap.write_key(key, t_s, cdr)?;
        if self.transports.is_empty() {
            return Ok(());
        }
        if self.link.is_plain() {
            self.publish(key, t_s, cdr);
        } else {
            for h in self.link.due(t_s) {
                self.publish(h.key, h.t_s, &h.cdr);
            }
            if self.link.route(key, t_s, cdr) == link::Route::Now {
                self.publish(key, t_s, cdr);
            }
        }
        self.record_packets()
    }

    /// Hands one message to every transport.
    fn publish(&mut self, key: TopicKey, t_s: f64, cdr: &[u8]) {
        let Some(spec) = self.catalogue.get(key) else { return };
        let stamp_ns = self.mcap.epoch().stamp_ns(t_s);
        for a in &mut self.transports {
            if let Err(e) = a.transport.publish(spec, stamp_ns, cdr) {
                a.errors += 1;
                a.last_error = Some(e.to_string());
            }
        }
    }

    /// Writes the raw packets the transports exchanged with their ground (the PUS gateway's
    /// TCs and TMs) to `<ns>/pus/packets`.
    fn record_packets(&mut self) -> Result<()> {
        for a in &mut self.transports {
            a.transport.take_packets(&mut self.packets);
        }
        let epoch_ns = self.mcap.epoch().unix_ns();
        for p in std::mem::take(&mut self.packets) {
            // The gateway stamps in mission time (the epoch plus simulated time), as the bus.
            let t_s = p.stamp_ns.saturating_sub(epoch_ns) as f64 * 1e-9;
            let msg = SpacePacket {
                header: msgs::std_msgs::Header {
                    stamp: msgs::builtin_interfaces::Time::from_nanos(p.stamp_ns),
                    frame_id: String::new(),
                },
                direction: if p.uplink { SpacePacket::UPLINK } else { SpacePacket::DOWNLINK },
                data: p.bytes,
            };
            self.mcap.write_key(TopicKey::PusPackets, t_s, &msgs::encode_cdr(&msg)?)?;
        }
        Ok(())
    }

    /// Writes a protocol event (recording and bus).
    pub fn protocol_event(&mut self, ev: &ProtocolEventOut) -> Result<()> {
        let bytes = crate::record::encode_protocol_event(self.mcap.epoch(), ev)?;
        self.send(TopicKey::ProtocolEvents, ev.t_s, &bytes)
    }

    /// Counters per transport: `(name, stats, publish errors)`.
    pub fn transport_stats(&self) -> Vec<(&'static str, TransportStats, u64)> {
        self.transports.iter().map(|a| (a.transport.name(), a.transport.stats(), a.errors)).collect()
    }

    /// Flushes and closes every transport (each waits at most `timeout`); returns the final
    /// counters as JSON for the run report, and the first error.
    pub fn shutdown(&mut self, timeout: Duration) -> (BTreeMap<String, serde_json::Value>, Option<String>) {
        // What the link still holds goes out as the link returns, before the transports close.
        for h in self.link.due(f64::INFINITY) {
            self.publish(h.key, h.t_s, &h.cdr);
        }
        let mut report = BTreeMap::new();
        let mut first_error = None;
        for a in &mut self.transports {
            let name = a.transport.name();
            let stats = match a.transport.shutdown(timeout) {
                Ok(s) => s,
                Err(e) => {
                    first_error.get_or_insert_with(|| format!("{name}: {e}"));
                    a.transport.stats()
                }
            };
            report.insert(
                name.to_string(),
                serde_json::json!({
                    "offered": stats.offered,
                    "sent": stats.sent,
                    "dropped": stats.dropped,
                    "received": stats.received,
                    "discarded": stats.discarded,
                    "commands_refused_unauthorised": stats.commands_refused_unauthorised,
                    "publish_errors": a.errors,
                    "last_error": a.last_error,
                }),
            );
        }
        (report, first_error)
    }

    /// `/diagnostics` with the faults' status (when the protocol has faults) and the pacing
    /// status (when paced or on a bus) after the engine's.
    fn diagnostics_with_extras(&self, cdr: &[u8]) -> Result<Vec<u8>> {
        if self.pacing.is_none() && self.faults.is_none() {
            return Ok(cdr.to_vec());
        }
        let mut arr: DiagnosticArray = msgs::decode_cdr(cdr)?;
        if let Some(faults) = &self.faults {
            arr.status.push(self.faults_status(faults));
        }
        if let Some((pace, st)) = self.pacing {
            arr.status.push(self.pacing_status(pace, st));
        }
        Ok(msgs::encode_cdr(&arr)?)
    }

    /// The status `spacegrains: faults`: WARN while a fault is injected; one key per fault
    /// (`active` or `inactive`, with its kind and target), and the link's counters.
    fn faults_status(&self, faults: &[(String, String, bool)]) -> DiagnosticStatus {
        let kv = |k: &str, v: String| KeyValue { key: k.into(), value: v };
        let active: Vec<&str> = faults.iter().filter(|f| f.2).map(|f| f.0.as_str()).collect();
        let mut values = vec![kv("active", active.len().to_string())];
        for (name, what, on) in faults {
            values.push(kv(
                &format!("fault.{name}"),
                format!("{} ({what})", if *on { "active" } else { "inactive" }),
            ));
        }
        values.push(kv("link.dropped", self.link.dropped.to_string()));
        values.push(kv("link.held", self.link.held_now().to_string()));
        DiagnosticStatus {
            level: u8::from(!active.is_empty()),
            name: "spacegrains: faults".into(),
            message: if active.is_empty() {
                "no fault injected".into()
            } else {
                format!("injected: {}", active.join(", "))
            },
            hardware_id: "sim_node".into(),
            values,
        }
    }

    fn pacing_status(&self, pace: Pace, st: PacingState) -> DiagnosticStatus {
        let kv = |k: &str, v: String| KeyValue { key: k.into(), value: v };
        let mut values = vec![
            kv("pace", pace.name().into()),
            kv("real_time_factor", format!("{:.4}", st.real_time_factor)),
            kv("lag_s", format!("{:.3}", st.lag_s)),
            kv("max_lag_s", format!("{:.3}", st.max_lag_s)),
            kv("commands_received", self.commands.received.to_string()),
            kv("commands_rejected", self.commands.rejected.to_string()),
        ];
        let mut dropped = 0;
        for (name, s, errors) in self.transport_stats() {
            dropped += s.dropped + errors;
            values.push(kv(&format!("{name}.offered"), s.offered.to_string()));
            values.push(kv(&format!("{name}.sent"), s.sent.to_string()));
            values.push(kv(&format!("{name}.dropped"), (s.dropped + errors).to_string()));
            values.push(kv(&format!("{name}.received"), s.received.to_string()));
            values.push(kv(&format!("{name}.discarded"), s.discarded.to_string()));
            values.push(kv(
                &format!("{name}.commands_refused_unauthorised"),
                s.commands_refused_unauthorised.to_string(),
            ));
        }
        let behind = pace == Pace::Realtime && st.lag_s > 0.1;
        let level = u8::from(behind || dropped > 0);
        let message = match (behind, dropped > 0) {
            (true, _) => format!("engine cannot keep up: {:.3} s behind the wall clock", st.lag_s),
            (false, true) => format!("{dropped} messages dropped by transports"),
            _ => "OK".into(),
        };
        DiagnosticStatus {
            level,
            name: "spacegrains: pacing and bus".into(),
            message,
            hardware_id: "sim_node".into(),
            values,
        }
    }
}

impl OutputSink for Fanout {
    fn output(&mut self, out: Output) -> Result<()> {
        let is_diag = matches!(out, Output::Diagnostics { .. });
        for (key, t_s, bytes) in encode(&out, self.mcap.stamp_epoch(out.t_s()))? {
            if is_diag {
                let bytes = self.diagnostics_with_extras(&bytes)?;
                self.send(key, t_s, &bytes)?;
            } else {
                self.send(key, t_s, &bytes)?;
            }
        }
        Ok(())
    }
}

/// Applies one wire command: an unknown piston code is rejected here with the reason (the
/// instrument never sees it); anything else goes to [`Instrument::command`], which validates
/// it and emits the acknowledgement. `phase_rad` NaN keeps the phase.
fn apply_wire(inst: &mut Instrument, c: &WireCommand, fan: &mut Fanout) -> Result<CommandAck> {
    let Some(piston) = PistonSel::from_code(c.piston) else {
        let ack = CommandAck {
            id: c.id,
            accepted: false,
            reason: format!("piston = {}: unknown piston code (0 bottom, 1 top, 2 both)", c.piston),
            effective_t_s: inst.time_s(),
            received_t_s: inst.time_s(),
        };
        fan.output(Output::Ack(ack.clone()))?;
        return Ok(ack);
    };
    let cmd = DriveCommand {
        id: c.id,
        piston,
        amplitude_m: c.amplitude_m,
        frequency_hz: c.frequency_hz,
        phase_rad: if c.phase_rad.is_nan() { None } else { Some(c.phase_rad) },
        ramp_s: c.ramp_s,
    };
    Ok(inst.command(&cmd, fan)?)
}

fn reject_malformed(
    inst: &Instrument,
    what: &str,
    cdr: &[u8],
    e: &msgs::MsgsError,
    fan: &mut Fanout,
) -> Result<CommandAck> {
    let ack = CommandAck {
        id: 0,
        accepted: false,
        reason: format!("malformed {what} ({} bytes): {e}", cdr.len()),
        effective_t_s: inst.time_s(),
        received_t_s: inst.time_s(),
    };
    fan.output(Output::Ack(ack.clone()))?;
    Ok(ack)
}

/// Polls every transport and applies what arrived, in order of arrival per transport
/// (transports in the order given). Returns the number of commands handled.
pub fn service_commands(inst: &mut Instrument, fan: &mut Fanout) -> Result<usize> {
    if fan.transports.is_empty() {
        return Ok(0);
    }
    let mut handled = 0;
    let mut buf = Vec::new();
    for i in 0..fan.transports.len() {
        buf.clear();
        fan.transports[i].transport.set_time((inst.time_s() * 1e9).round() as i64);
        fan.transports[i].transport.poll(&mut buf)?;
        for inc in buf.drain(..) {
            handled += 1;
            fan.commands.received += 1;
            let ack = match &inc {
                Incoming::Message { topic, cdr, .. } => {
                    let is_command =
                        fan.catalogue.get(TopicKey::DriveCommand).is_some_and(|s| &s.name == topic);
                    if !is_command {
                        fan.commands.rejected += 1;
                        continue;
                    }
                    match msgs::decode_cdr::<WireCommand>(cdr) {
                        Ok(c) => {
                            fan.mcap.write_key(TopicKey::DriveCommand, inst.time_s(), cdr)?;
                            apply_wire(inst, &c, fan)?
                        }
                        Err(e) => reject_malformed(inst, "spacegrains_msgs/msg/DriveCommand", cdr, &e, fan)?,
                    }
                }
                Incoming::Request { cdr, token, .. } => {
                    let ack = match msgs::decode_cdr::<SetDriveRequest>(cdr) {
                        Ok(r) => {
                            // Same fields, same layout: the request is recorded as the command.
                            let c = WireCommand::from(r);
                            let as_command = msgs::encode_cdr(&c)?;
                            fan.mcap.write_key(TopicKey::DriveCommand, inst.time_s(), &as_command)?;
                            apply_wire(inst, &c, fan)?
                        }
                        Err(e) => {
                            reject_malformed(inst, "spacegrains_msgs/srv/SetDrive_Request", cdr, &e, fan)?
                        }
                    };
                    let resp = SetDriveResponse {
                        id: ack.id,
                        accepted: ack.accepted,
                        reason: ack.reason.clone(),
                        effective_time: ros_time(fan.mcap.stamp_epoch(ack.received_t_s), ack.effective_t_s),
                    };
                    let bytes = msgs::encode_cdr(&resp)?;
                    fan.transports[i]
                        .transport
                        .respond(*token, &bytes)
                        .map_err(|e| anyhow!("answering drive/set: {e}"))?;
                    ack
                }
            };
            if !ack.accepted {
                fan.commands.rejected += 1;
            }
        }
        fan.record_packets()?;
    }
    fan.commands.max_per_poll = fan.commands.max_per_poll.max(handled as u64);
    Ok(handled)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod tests {
    use std::sync::{Arc, Mutex};

    use bridge::{BusError, ReplyToken};
    use msgs::catalogue::{Direction, TopicSpec};
    use msgs::spacegrains_msgs::CommandAck as WireAck;

    use super::*;
    use crate::instrument::InstrumentConfig;
    use granular::{CellPreset, GrainInit, SoftSphereEngine};

    /// What an in-memory transport saw.
    #[derive(Default)]
    pub(crate) struct Seen {
        pub(crate) inbox: Vec<Incoming>,
        pub(crate) published: Vec<(String, Vec<u8>)>,
        responses: Vec<(u64, Vec<u8>)>,
        fail_publish: bool,
    }

    struct Fake(Arc<Mutex<Seen>>);

    impl Transport for Fake {
        fn name(&self) -> &'static str {
            "fake"
        }
        fn publish(&mut self, topic: &TopicSpec, _stamp_ns: i64, cdr: &[u8]) -> Result<(), BusError> {
            let mut s = self.0.lock().unwrap();
            if s.fail_publish {
                return Err(BusError::Stopped { transport: "fake", message: "down".into() });
            }
            s.published.push((topic.name.clone(), cdr.to_vec()));
            Ok(())
        }
        fn poll(&mut self, into: &mut Vec<Incoming>) -> Result<(), BusError> {
            into.append(&mut self.0.lock().unwrap().inbox);
            Ok(())
        }
        fn respond(&mut self, token: ReplyToken, response_cdr: &[u8]) -> Result<(), BusError> {
            self.0.lock().unwrap().responses.push((token.0, response_cdr.to_vec()));
            Ok(())
        }
        fn stats(&self) -> TransportStats {
            TransportStats::default()
        }
        fn shutdown(&mut self, _timeout: Duration) -> Result<TransportStats, BusError> {
            Ok(self.stats())
        }
    }

    pub(crate) fn setup(tag: &str) -> (Instrument, Fanout, Arc<Mutex<Seen>>, std::path::PathBuf) {
        let cfg = CellPreset::set_s(1).config();
        let idle = GrainInit {
            species: 0,
            pos: nalgebra::Vector3::zeros(),
            vel: nalgebra::Vector3::zeros(),
            omega: nalgebra::Vector3::zeros(),
        };
        let engine = SoftSphereEngine::from_grains(cfg, &[idle]).unwrap();
        let inst = Instrument::new(engine, InstrumentConfig::default(), None, 1).unwrap();
        let catalogue = Catalogue::default();
        let keys: Vec<TopicKey> = catalogue
            .by_direction(Direction::Published)
            .map(|s| s.key)
            .chain([TopicKey::DriveCommand])
            .collect();
        let path = std::env::temp_dir().join(format!("sim_node-bus-{tag}-{}.mcap", std::process::id()));
        let mcap =
            McapSink::create(&path, catalogue.clone(), &keys, bridge::RecorderOptions::default()).unwrap();
        let seen = Arc::new(Mutex::new(Seen::default()));
        let fan = Fanout::new(mcap, vec![Box::new(Fake(seen.clone()))], catalogue);
        (inst, fan, seen, path)
    }

    fn command(id: u32, piston: u8, amplitude_m: f64) -> Vec<u8> {
        msgs::encode_cdr(&WireCommand {
            id,
            piston,
            amplitude_m,
            frequency_hz: 10.0,
            phase_rad: f64::NAN,
            ramp_s: 0.05,
        })
        .unwrap()
    }

    pub(crate) fn on_topic(cdr: Vec<u8>) -> Incoming {
        Incoming::Message { topic: "/spacegrains/drive/command".into(), cdr, received_unix_ns: 0 }
    }

    #[test]
    fn every_command_is_answered_bad_ones_with_a_reason() {
        let (mut inst, mut fan, seen, path) = setup("answers");
        let valid_request = msgs::encode_cdr(&SetDriveRequest {
            id: 21,
            piston: 0,
            amplitude_m: 0.002,
            frequency_hz: 10.0,
            phase_rad: f64::NAN,
            ramp_s: 0.05,
        })
        .unwrap();
        seen.lock().unwrap().inbox = vec![
            on_topic(vec![0, 1, 0, 0, 7]),      // truncated payload
            on_topic(vec![0x12, 0x34]),         // not even a header
            on_topic(command(11, 2, f64::NAN)), // NaN amplitude
            on_topic(command(12, 7, 0.002)),    // unknown piston
            on_topic(command(13, 2, 0.5)),      // beyond the envelope
            on_topic(command(14, 2, 0.002)),    // valid
            Incoming::Request {
                service: "/spacegrains/drive/set".into(),
                cdr: valid_request,
                token: ReplyToken(1),
                received_unix_ns: 0,
            },
            Incoming::Request {
                service: "/spacegrains/drive/set".into(),
                cdr: vec![0, 1, 0, 0],
                token: ReplyToken(2),
                received_unix_ns: 0,
            },
        ];
        assert_eq!(service_commands(&mut inst, &mut fan).unwrap(), 8);
        let s = seen.lock().unwrap();
        let acks: Vec<WireAck> = s
            .published
            .iter()
            .filter(|(t, _)| t == "/spacegrains/drive/ack")
            .map(|(_, b)| msgs::decode_cdr(b).unwrap())
            .collect();
        let verdicts: Vec<(u32, bool)> = acks.iter().map(|a| (a.id, a.accepted)).collect();
        assert_eq!(
            verdicts,
            [
                (0, false),
                (0, false),
                (11, false),
                (12, false),
                (13, false),
                (14, true),
                (21, true),
                (0, false)
            ]
        );
        for a in acks.iter().filter(|a| !a.accepted) {
            assert!(!a.reason.is_empty(), "{a:?}");
        }
        assert!(
            acks[0].reason.starts_with("malformed spacegrains_msgs/msg/DriveCommand"),
            "{}",
            acks[0].reason
        );
        assert!(acks[2].reason.contains("NaN"), "{}", acks[2].reason);
        assert!(acks[3].reason.contains("piston = 7"), "{}", acks[3].reason);
        let responses: Vec<(u64, SetDriveResponse)> =
            s.responses.iter().map(|(t, b)| (*t, msgs::decode_cdr(b).unwrap())).collect();
        assert_eq!(responses.len(), 2);
        assert_eq!((responses[0].0, responses[0].1.id, responses[0].1.accepted), (1, 21, true));
        assert_eq!((responses[1].0, responses[1].1.accepted), (2, false));
        assert!(responses[1].1.reason.starts_with("malformed spacegrains_msgs/srv/SetDrive_Request"));
        assert_eq!((fan.commands.received, fan.commands.rejected, fan.commands.max_per_poll), (8, 6, 8));
        // Recorded: the five decodable commands (rejected ones included), not the malformed.
        assert_eq!(fan.mcap.counts.get("/spacegrains/drive/command"), Some(&5));
        assert_eq!(fan.mcap.counts.get("/spacegrains/drive/ack"), Some(&8));
        drop(s);
        fan.mcap.finish().unwrap();
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn a_failing_transport_loses_nothing_in_the_recording() {
        let (mut inst, mut fan, seen, path) = setup("failing");
        seen.lock().unwrap().fail_publish = true;
        inst.run_until(0.01, &mut fan).unwrap();
        let recorded: u64 = fan.mcap.counts.values().sum();
        assert!(recorded > 20, "{recorded}");
        let (_, _, errors) = fan.transport_stats()[0];
        assert_eq!(errors, recorded, "every message offered, every failure counted");
        fan.mcap.finish().unwrap();
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn realtime_pace_never_runs_ahead_of_the_wall_clock() {
        let mut p = Pacer::new(Pace::Realtime, 0.0);
        let t0 = Instant::now();
        p.after_chunk(0.05);
        assert!(t0.elapsed() >= Duration::from_millis(50));
        assert!(p.state.real_time_factor <= 1.0 + 1e-9, "{:?}", p.state);
        let mut m = Pacer::new(Pace::Max, 0.0);
        let t1 = Instant::now();
        m.after_chunk(10.0);
        assert!(t1.elapsed() < Duration::from_secs(1));
        assert!(m.state.real_time_factor > 10.0);
    }
}
