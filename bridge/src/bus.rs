//! The contract between the twin and a network transport (ROS 2 over DDS, Zenoh, the PUS
//! gateway).
//!
//! The simulation hands each serialised message (CDR with its 4-byte encapsulation header,
//! exactly what goes into the MCAP recording) to every [`Transport`] it runs with, and polls
//! each transport for the telecommands it received. A transport:
//!
//! - never blocks the caller in [`Transport::publish`]: it queues into a bounded buffer that a
//!   named thread of its own drains onto the network, and when that buffer is full it drops the
//!   message and counts the drop ([`TransportStats::dropped`]);
//! - never grows memory without bound, whatever the subscribers do;
//! - returns what it received in [`Transport::poll`], without blocking, as raw CDR: the node
//!   decodes and validates it (a malformed payload is the node's to reject, with a reason);
//! - answers service requests when the node calls [`Transport::respond`] with the token it got.
//!
//! Transports know the catalogue's topics ([`msgs::catalogue::TopicSpec`]: names, types, type
//! hashes, QoS) but nothing of the physics.

#[cfg(any(feature = "dds", feature = "zenoh"))]
use std::sync::atomic::{AtomicU64, Ordering};

use msgs::catalogue::TopicSpec;

/// Error of a transport. Carries the transport's own message; the libraries' error types stay
/// out of the API.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The transport could not be set up (configuration file, participant, session, …).
    #[error("{transport}: setup: {message}")]
    Setup {
        /// `"dds"` or `"zenoh"`.
        transport: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A topic or service could not be declared.
    #[error("{transport}: {topic}: {message}")]
    Declare {
        /// `"dds"` or `"zenoh"`.
        transport: &'static str,
        /// The ROS name of the topic or service.
        topic: String,
        /// What went wrong.
        message: String,
    },
    /// The transport's worker thread has stopped (its error, if it left one).
    #[error("{transport}: worker stopped: {message}")]
    Stopped {
        /// `"dds"` or `"zenoh"`.
        transport: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A reply token was used twice or is unknown.
    #[error("{transport}: unknown reply token {token}")]
    UnknownToken {
        /// `"dds"` or `"zenoh"`.
        transport: &'static str,
        /// The token.
        token: u64,
    },
}

/// What every transport of one twin shares: ROS domain, node identity, buffer sizes, and for
/// DDS the interfaces it uses and who may command it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BusConfig {
    /// ROS domain (`ROS_DOMAIN_ID`, default 0): DDS domain and first chunk of Zenoh keys.
    pub domain_id: u32,
    /// Node name, e.g. `spacegrains_twin` (several twins on one network differ by name or
    /// namespace).
    pub node_name: String,
    /// Namespace of the node and of the catalogue's topics, e.g. `/spacegrains`.
    pub namespace: String,
    /// Depth of each bounded outgoing buffer (messages); beyond it messages are dropped and
    /// counted. The queue of received commands holds [`COMMAND_QUEUE_FACTOR`] times as many.
    pub queue_depth: usize,
    /// DDS: the local IPv4 addresses whose interfaces the participant joins multicast on, sends
    /// multicast from and advertises in discovery (RustDDS's `only_networks`); empty: every
    /// interface. Default `127.0.0.1` ([`DDS_NETWORKS_ENV`]). With one address the sockets bind
    /// it, not `0.0.0.0` (the patched RustDDS in vendor/rustdds; docs/network-safety.md).
    pub dds_networks: Vec<std::net::IpAddr>,
    /// DDS: the participants whose drive commands and SetDrive requests the twin takes
    /// ([`DDS_ALLOWED_SENDERS_ENV`]); `None`: everybody's. A command from any other participant
    /// is refused, counted ([`TransportStats::commands_refused_unauthorised`]) and logged once
    /// per sender.
    pub dds_allowed_senders: Option<Vec<ParticipantId>>,
    /// DDS: the SROS2 enclave directory of the twin's participant for DDS Security
    /// ([`DDS_SECURITY_ENV`]; `scripts/make-dds-security.sh`: `cert.pem`, `key.pem`,
    /// `identity_ca.cert.pem`, `permissions_ca.cert.pem`, `governance.p7s`, `permissions.p7s`);
    /// `None`: no DDS Security. Needs the `dds-security` feature: without it a configured
    /// enclave is an error at open, never ignored.
    pub dds_security: Option<std::path::PathBuf>,
}

/// Environment variable with the DDS interfaces, as comma-separated IPv4 addresses of this
/// machine (`127.0.0.1`, the default), or `all` for every interface ([`BusConfig::dds_networks`]).
pub const DDS_NETWORKS_ENV: &str = "SPACEGRAINS_DDS_NETWORKS";

/// Environment variable with the DDS participants allowed to command the twin, as
/// comma-separated GUID prefixes of 24 hex digits ([`BusConfig::dds_allowed_senders`]); unset
/// or empty: everybody.
pub const DDS_ALLOWED_SENDERS_ENV: &str = "SPACEGRAINS_DDS_ALLOWED_SENDERS";

/// Environment variable with the twin's DDS Security enclave directory
/// ([`BusConfig::dds_security`]); unset or empty: no DDS Security.
pub const DDS_SECURITY_ENV: &str = "SPACEGRAINS_DDS_SECURITY";

/// A DDS participant: its 12-byte GUID prefix, the first 12 bytes of the GUID (and of the ROS
/// GID) of every writer it owns. Not authenticated: RustDDS 0.15 without DDS Security takes a
/// writer's GUID from the datagram, so the allow-list keeps out mistakes (another twin's
/// operator console, a stray `ros2 topic pub`), not an attacker on the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParticipantId(pub [u8; 12]);

impl ParticipantId {
    /// The participant of a writer GID or GUID (its first 12 bytes), if it has that many.
    pub fn of_writer(gid: &[u8]) -> Option<Self> {
        gid.get(..12).and_then(|p| <[u8; 12]>::try_from(p).ok()).map(Self)
    }
}

impl std::fmt::Display for ParticipantId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

impl std::str::FromStr for ParticipantId {
    type Err = String;

    /// 24 hex digits; `.`, `:` and `-` between them are ignored (`01.0f.aa...` as RustDDS and
    /// Cyclone DDS print GUIDs).
    fn from_str(s: &str) -> Result<Self, String> {
        let digits: Vec<u8> = s.trim().bytes().filter(|b| !matches!(b, b'.' | b':' | b'-')).collect();
        let nibble = |d: u8| char::from(d).to_digit(16).and_then(|v| u8::try_from(v).ok());
        let wrong = || format!("{s:?} is not a DDS GUID prefix (24 hex digits)");
        if digits.len() != 24 {
            return Err(wrong());
        }
        let mut out = [0u8; 12];
        for (byte, pair) in out.iter_mut().zip(digits.chunks_exact(2)) {
            *byte = (nibble(pair[0]).ok_or_else(wrong)? << 4) | nibble(pair[1]).ok_or_else(wrong)?;
        }
        Ok(Self(out))
    }
}

fn env_error(name: &str, message: String) -> BusError {
    BusError::Setup { transport: "bus", message: format!("{name}: {message}") }
}

/// [`BusConfig::dds_networks`] from the text of [`DDS_NETWORKS_ENV`] (`None`: unset).
fn parse_dds_networks(text: Option<&str>) -> Result<Vec<std::net::IpAddr>, BusError> {
    let text = text.map(str::trim).filter(|t| !t.is_empty()).unwrap_or("127.0.0.1");
    if text == "all" {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(|a| match a.trim().parse::<std::net::IpAddr>() {
            Ok(ip) if ip.is_ipv4() && !ip.is_unspecified() => Ok(ip),
            _ => Err(env_error(
                DDS_NETWORKS_ENV,
                format!(
                    "{a:?} is not an IPv4 address of an interface (RustDDS 0.15 uses IPv4 only), nor `all`"
                ),
            )),
        })
        .collect()
}

/// [`BusConfig::dds_allowed_senders`] from the text of [`DDS_ALLOWED_SENDERS_ENV`].
fn parse_allowed_senders(text: Option<&str>) -> Result<Option<Vec<ParticipantId>>, BusError> {
    let Some(text) = text.map(str::trim).filter(|t| !t.is_empty()) else { return Ok(None) };
    let ids = text.split(',').map(|p| p.parse::<ParticipantId>()).collect::<Result<Vec<_>, _>>();
    ids.map(Some).map_err(|e| env_error(DDS_ALLOWED_SENDERS_ENV, e))
}

impl BusConfig {
    /// Node `node_name` in `namespace`, domain 0, 4096-message buffers, DDS on the loopback
    /// interface (`127.0.0.1`), commands taken from everybody.
    pub fn for_node(node_name: &str, namespace: &str) -> Self {
        BusConfig {
            domain_id: 0,
            node_name: node_name.to_string(),
            namespace: namespace.to_string(),
            queue_depth: 4096,
            dds_networks: vec![std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)],
            dds_allowed_senders: None,
            dds_security: None,
        }
    }

    /// [`BusConfig::for_node`] with the domain from `ROS_DOMAIN_ID` (0 when unset), the DDS
    /// interfaces from [`DDS_NETWORKS_ENV`], the allowed DDS senders from
    /// [`DDS_ALLOWED_SENDERS_ENV`] and the DDS Security enclave from [`DDS_SECURITY_ENV`]; an unparsable or out-of-range value is an error naming it.
    pub fn from_env(node_name: &str, namespace: &str) -> Result<Self, BusError> {
        let domain_id = match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => match v.trim().parse::<u32>() {
                Ok(d) if d <= 232 => d,
                _ => {
                    return Err(BusError::Setup {
                        transport: "bus",
                        message: format!("ROS_DOMAIN_ID={v:?}: expected an integer 0..=232"),
                    })
                }
            },
            _ => 0,
        };
        Ok(BusConfig {
            domain_id,
            dds_networks: parse_dds_networks(std::env::var(DDS_NETWORKS_ENV).ok().as_deref())?,
            dds_allowed_senders: parse_allowed_senders(
                std::env::var(DDS_ALLOWED_SENDERS_ENV).ok().as_deref(),
            )?,
            dds_security: std::env::var_os(DDS_SECURITY_ENV)
                .filter(|d| !d.is_empty())
                .map(std::path::PathBuf::from),
            ..BusConfig::for_node(node_name, namespace)
        })
    }
}

/// Commands (topic messages and service requests) a transport holds for the node between two
/// of its polls, per slot of [`BusConfig::queue_depth`]; beyond `COMMAND_QUEUE_FACTOR ×
/// queue_depth` a command is discarded and counted (`TransportStats::discarded`). At the default
/// depth (4096) that is 131 072: the whole flood of the acceptance test (10 000 commands/s for
/// 10 s, docs/ICD.md "Commands and pacing") with 30 % to spare, even if the node took none of it
/// meanwhile. The queue allocates only for what it holds: at most about 25 MB then (a command is
/// ~100 bytes).
pub const COMMAND_QUEUE_FACTOR: usize = 32;

/// Most bytes the received commands may hold between two polls (payloads plus a per-command
/// allowance): a flood of large payloads is discarded and counted beyond it rather than grow
/// the twin (1200 payloads of 512 KiB once took it from 111 to 650 MB).
pub const COMMAND_QUEUE_BYTES: usize = 32 << 20;

/// Largest payload a received command may have (bytes): a DriveCommand is 48 bytes and a
/// SetDrive request as many; anything above is no command of the twin's, discarded and counted
/// before it is queued.
pub const MAX_COMMAND_BYTES: usize = 64 << 10;

/// Identifies a pending service request; given back to [`Transport::respond`] exactly once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ReplyToken(pub u64);

/// Something a transport received for the node.
#[derive(Clone, Debug, PartialEq)]
pub enum Incoming {
    /// A message on an input topic (`Direction::Subscribe` in the catalogue), e.g. a
    /// `spacegrains_msgs/msg/DriveCommand` on `<ns>/drive/command`.
    Message {
        /// ROS name of the topic it arrived on.
        topic: String,
        /// CDR payload including the 4-byte encapsulation header.
        cdr: Vec<u8>,
        /// Wall-clock time of reception (ns since the Unix epoch).
        received_unix_ns: i64,
    },
    /// A request of the `<ns>/drive/set` service (`spacegrains_msgs/srv/SetDrive`).
    Request {
        /// ROS name of the service.
        service: String,
        /// CDR payload of the request (`SetDrive_Request`), including the header.
        cdr: Vec<u8>,
        /// Pass to [`Transport::respond`] with the `SetDrive_Response`.
        token: ReplyToken,
        /// Wall-clock time of reception (ns since the Unix epoch).
        received_unix_ns: i64,
    },
}

/// Counters a transport keeps; the node reports them in its diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TransportStats {
    /// Messages handed to [`Transport::publish`].
    pub offered: u64,
    /// Messages actually written to the network.
    pub sent: u64,
    /// Messages dropped because the outgoing buffer was full (back-pressure).
    pub dropped: u64,
    /// Messages and requests received.
    pub received: u64,
    /// Received payloads discarded by the transport itself (e.g. incoming buffer full).
    pub discarded: u64,
    /// Commands and requests refused because their sender is not allowed to command the twin
    /// (DDS: [`BusConfig::dds_allowed_senders`]); counted in `received` too, never handed to
    /// the node. Zenoh's access-control list refuses inside Zenoh, before the transport sees
    /// anything: always 0 there (docs/zenoh.md, "Command authority").
    pub commands_refused_unauthorised: u64,
}

/// The live counters behind [`TransportStats`], shared between a transport, its worker thread
/// and its network callbacks.
#[cfg(any(feature = "dds", feature = "zenoh"))]
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub(crate) offered: AtomicU64,
    pub(crate) sent: AtomicU64,
    pub(crate) dropped: AtomicU64,
    pub(crate) received: AtomicU64,
    pub(crate) discarded: AtomicU64,
    pub(crate) commands_refused_unauthorised: AtomicU64,
    /// Payload bytes in the outgoing buffer ([`OUTGOING_QUEUE_BYTES`] at most).
    pub(crate) outgoing_bytes: AtomicU64,
}

/// Most payload bytes a transport's outgoing buffer holds, whatever its depth in messages:
/// when a slow or stalled subscriber holds up the worker, camera frames (131 kB each at 256 ×
/// 512) would otherwise fill the 4096 slots with 537 MB. Beyond it a message is dropped and
/// counted ([`TransportStats::dropped`]).
pub const OUTGOING_QUEUE_BYTES: u64 = 64 << 20;

#[cfg(any(feature = "dds", feature = "zenoh"))]
impl Counters {
    /// Reserves `bytes` of the outgoing buffer for a message, or counts it as dropped and
    /// returns false when the buffer holds [`OUTGOING_QUEUE_BYTES`] already.
    pub(crate) fn reserve_outgoing(&self, bytes: usize) -> bool {
        let bytes = bytes as u64;
        if self.outgoing_bytes.fetch_add(bytes, Ordering::AcqRel) + bytes > OUTGOING_QUEUE_BYTES {
            self.outgoing_bytes.fetch_sub(bytes, Ordering::AcqRel);
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        true
    }

    /// Gives back what [`Counters::reserve_outgoing`] took, once the message left the buffer
    /// (sent, refused by the network, or not queued after all).
    pub(crate) fn release_outgoing(&self, bytes: usize) {
        self.outgoing_bytes.fetch_sub(bytes as u64, Ordering::AcqRel);
    }

    /// The counts now.
    pub(crate) fn snapshot(&self) -> TransportStats {
        TransportStats {
            offered: self.offered.load(Ordering::Relaxed),
            sent: self.sent.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            received: self.received.load(Ordering::Relaxed),
            discarded: self.discarded.load(Ordering::Relaxed),
            commands_refused_unauthorised: self.commands_refused_unauthorised.load(Ordering::Relaxed),
        }
    }
}

/// One packet a transport took from or sent to its ground, kept for the recording
/// (`<ns>/pus/packets`): the PUS gateway's TCs and TMs ([`Transport::take_packets`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawPacket {
    /// Simulated time (ns) when it was taken or sent (the transport's clock: the stamps it
    /// was given).
    pub stamp_ns: i64,
    /// true: from the ground (a TC); false: to it (a TM).
    pub uplink: bool,
    /// The whole packet.
    pub bytes: Vec<u8>,
}

/// A network transport of the twin. See the module documentation for the rules.
pub trait Transport: Send {
    /// Short name, `"dds"`, `"zenoh"` or `"pus"`.
    fn name(&self) -> &'static str;

    /// Offers one message of `topic` with header stamp / source time `stamp_ns` (simulated
    /// time, ns). Never blocks; a full buffer drops the message and counts it.
    fn publish(&mut self, topic: &TopicSpec, stamp_ns: i64, cdr: &[u8]) -> Result<(), BusError>;

    /// The node's simulated time now (ns), told before each [`Transport::poll`]: a transport
    /// with a clock of its own (the PUS gateway's on-board time, its time-based schedule) keeps
    /// to it. The default ignores it.
    fn set_time(&mut self, _sim_ns: i64) {}

    /// Moves everything received since the last call into `into`, without blocking.
    fn poll(&mut self, into: &mut Vec<Incoming>) -> Result<(), BusError>;

    /// Sends the response (CDR with header) to a service request.
    fn respond(&mut self, token: ReplyToken, response_cdr: &[u8]) -> Result<(), BusError>;

    /// Counters so far.
    fn stats(&self) -> TransportStats;

    /// How many subscribers of `topic` this transport knows of (DDS: readers discovered on the
    /// topic), or `None` where it cannot tell (the default; Zenoh). `bridge replay
    /// --wait-subscribers` waits on it before the first message.
    fn subscribers(&self, _topic: &TopicSpec) -> Option<usize> {
        None
    }

    /// Moves the raw packets exchanged with the ground since the last call into `into`, for
    /// the recording. Transports that carry the catalogue's messages themselves have none (the
    /// default).
    fn take_packets(&mut self, _into: &mut Vec<RawPacket>) {}

    /// Flushes what is queued (waiting at most `timeout`) and closes the transport.
    fn shutdown(&mut self, timeout: std::time::Duration) -> Result<TransportStats, BusError>;
}

/// One message heard on the bus by a [`Listener`] (the `bridge record` side).
#[derive(Clone, Debug, PartialEq)]
pub struct Heard {
    /// ROS name of the topic.
    pub topic: String,
    /// ROS type, `pkg/msg/Type`.
    pub ros_type: String,
    /// CDR payload including the 4-byte encapsulation header.
    pub cdr: Vec<u8>,
    /// Wall-clock time of reception (ns since the Unix epoch).
    pub received_unix_ns: i64,
    /// Source time stamp if the transport carries one (DDS source timestamp, rmw_zenoh
    /// attachment), ns.
    pub source_ns: Option<i64>,
}

/// Subscribes to topics on the bus and hands what it hears to the recorder.
pub trait Listener: Send {
    /// Short name, `"dds"` or `"zenoh"`.
    fn name(&self) -> &'static str;

    /// Moves everything heard since the last call into `into`, waiting at most `timeout` for
    /// the first message.
    fn recv(&mut self, into: &mut Vec<Heard>, timeout: std::time::Duration) -> Result<(), BusError>;

    /// Messages the listener had to discard (its buffer was full).
    fn discarded(&self) -> u64;
}

/// The bounded queue of received commands (`COMMAND_QUEUE_FACTOR × queue_depth`) between a transport's
/// receiving side (a worker thread, a Zenoh callback) and [`Transport::poll`]: unlike a
/// `sync_channel`, it allocates only for the commands it holds.
#[cfg(any(feature = "dds", feature = "zenoh"))]
pub(crate) mod inbox {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
    use std::sync::Arc;

    use super::Incoming;

    use super::{COMMAND_QUEUE_BYTES, MAX_COMMAND_BYTES};

    /// The receiving side's end; clone it for several producers.
    #[derive(Clone, Debug)]
    pub(crate) struct InboxSender {
        tx: Sender<Incoming>,
        queued: Arc<AtomicUsize>,
        queued_bytes: Arc<AtomicUsize>,
        capacity: usize,
    }

    /// The node's end.
    #[derive(Debug)]
    pub(crate) struct InboxReceiver {
        rx: Receiver<Incoming>,
        queued: Arc<AtomicUsize>,
        queued_bytes: Arc<AtomicUsize>,
    }

    /// What a command holds while it waits: its payload and names, plus the queue's own share.
    fn held_bytes(m: &Incoming) -> usize {
        let (name, cdr) = match m {
            Incoming::Message { topic, cdr, .. } => (topic, cdr),
            Incoming::Request { service, cdr, .. } => (service, cdr),
        };
        name.len() + cdr.len() + std::mem::size_of::<Incoming>() + 32
    }

    fn payload_len(m: &Incoming) -> usize {
        match m {
            Incoming::Message { cdr, .. } | Incoming::Request { cdr, .. } => cdr.len(),
        }
    }

    /// Why a command was not queued.
    #[derive(Debug, PartialEq, Eq)]
    pub(crate) enum Refused {
        /// `capacity` commands, or [`COMMAND_QUEUE_BYTES`], wait already.
        Full,
        /// The payload is larger than [`MAX_COMMAND_BYTES`].
        TooLarge,
        /// The node's end is gone.
        Disconnected,
    }

    /// A queue that holds at most `capacity` commands (at least one) and
    /// [`COMMAND_QUEUE_BYTES`].
    pub(crate) fn inbox(capacity: usize) -> (InboxSender, InboxReceiver) {
        let (tx, rx) = mpsc::channel();
        let queued = Arc::new(AtomicUsize::new(0));
        let queued_bytes = Arc::new(AtomicUsize::new(0));
        (
            InboxSender {
                tx,
                queued: queued.clone(),
                queued_bytes: queued_bytes.clone(),
                capacity: capacity.max(1),
            },
            InboxReceiver { rx, queued, queued_bytes },
        )
    }

    impl InboxSender {
        /// Queues `m`, or refuses it when its payload is too large or the queue is full, by
        /// count or by bytes (never blocks).
        pub(crate) fn try_send(&self, m: Incoming) -> Result<(), Refused> {
            if payload_len(&m) > MAX_COMMAND_BYTES {
                return Err(Refused::TooLarge);
            }
            let bytes = held_bytes(&m);
            if self.queued.fetch_add(1, Ordering::AcqRel) >= self.capacity {
                self.queued.fetch_sub(1, Ordering::AcqRel);
                return Err(Refused::Full);
            }
            if self.queued_bytes.fetch_add(bytes, Ordering::AcqRel) + bytes > COMMAND_QUEUE_BYTES {
                self.queued_bytes.fetch_sub(bytes, Ordering::AcqRel);
                self.queued.fetch_sub(1, Ordering::AcqRel);
                return Err(Refused::Full);
            }
            self.tx.send(m).map_err(|_| {
                self.queued_bytes.fetch_sub(bytes, Ordering::AcqRel);
                self.queued.fetch_sub(1, Ordering::AcqRel);
                Refused::Disconnected
            })
        }
    }

    impl InboxReceiver {
        /// The oldest command, if any; `Err` when every sender is gone and nothing is left.
        pub(crate) fn try_recv(&self) -> Result<Option<Incoming>, TryRecvError> {
            match self.rx.try_recv() {
                Ok(m) => {
                    self.queued_bytes.fetch_sub(held_bytes(&m), Ordering::AcqRel);
                    self.queued.fetch_sub(1, Ordering::AcqRel);
                    Ok(Some(m))
                }
                Err(TryRecvError::Empty) => Ok(None),
                Err(e) => Err(e),
            }
        }
    }

    #[cfg(test)]
    #[allow(clippy::unwrap_used)]
    mod tests {
        use super::*;

        fn command(n: u8) -> Incoming {
            Incoming::Message { topic: "/t".into(), cdr: vec![n], received_unix_ns: 0 }
        }

        #[test]
        fn holds_capacity_commands_in_order_then_refuses_until_one_is_taken() {
            let (tx, rx) = inbox(3);
            for n in 0..3 {
                tx.try_send(command(n)).unwrap();
            }
            assert_eq!(tx.clone().try_send(command(9)), Err(Refused::Full));
            assert_eq!(rx.try_recv().unwrap(), Some(command(0)));
            tx.try_send(command(3)).unwrap();
            assert_eq!(tx.try_send(command(9)), Err(Refused::Full));
            let rest: Vec<_> = std::iter::from_fn(|| rx.try_recv().unwrap()).collect();
            assert_eq!(rest, [command(1), command(2), command(3)]);
            drop(tx);
            assert!(rx.try_recv().is_err(), "every sender gone, nothing left");
        }

        #[test]
        fn holds_at_most_its_bytes_and_refuses_payloads_no_command_has() {
            let big =
                |n: usize| Incoming::Message { topic: "/t".into(), cdr: vec![0; n], received_unix_ns: 0 };
            let (tx, rx) = inbox(1 << 20);
            assert_eq!(tx.try_send(big(MAX_COMMAND_BYTES + 1)), Err(Refused::TooLarge));
            // 60 KiB payloads: the byte budget, not the count, ends the queue.
            let mut kept = 0;
            while tx.try_send(big(60 << 10)).is_ok() {
                kept += 1;
                assert!(kept < 10_000, "the byte budget never filled");
            }
            let held: usize = kept * held_bytes(&big(60 << 10));
            assert!(
                held <= COMMAND_QUEUE_BYTES && held + held_bytes(&big(60 << 10)) > COMMAND_QUEUE_BYTES,
                "{kept}"
            );
            assert_eq!(tx.try_send(big(60 << 10)), Err(Refused::Full));
            // Taking one makes room for one; small commands still fit meanwhile.
            assert!(rx.try_recv().unwrap().is_some());
            tx.try_send(big(60 << 10)).unwrap();
            assert_eq!(tx.queued_bytes.load(Ordering::Acquire), held);
            while rx.try_recv().unwrap().is_some() {}
            assert_eq!((tx.queued.load(Ordering::Acquire), tx.queued_bytes.load(Ordering::Acquire)), (0, 0));
        }

        #[test]
        fn a_closed_node_end_refuses_without_counting() {
            let (tx, rx) = inbox(1);
            drop(rx);
            assert_eq!(tx.try_send(command(0)), Err(Refused::Disconnected));
            assert_eq!(tx.queued.load(Ordering::Acquire), 0);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use std::net::{IpAddr, Ipv4Addr};

    use super::*;

    #[cfg(any(feature = "dds", feature = "zenoh"))]
    #[test]
    fn the_outgoing_buffer_holds_at_most_its_bytes_and_counts_what_it_drops() {
        let c = Counters::default();
        let frame = 131_072;
        let fits = (OUTGOING_QUEUE_BYTES / frame as u64) as usize;
        for _ in 0..fits {
            assert!(c.reserve_outgoing(frame));
        }
        assert!(!c.reserve_outgoing(frame), "a frame beyond the budget was queued");
        assert_eq!(c.snapshot().dropped, 1);
        c.release_outgoing(frame);
        assert!(c.reserve_outgoing(frame), "a released frame's room was not given back");
        assert_eq!(c.outgoing_bytes.load(Ordering::Acquire), fits as u64 * frame as u64);
    }

    #[test]
    fn dds_networks_default_to_the_loopback_and_refuse_what_rustdds_cannot_use() {
        let lo = IpAddr::V4(Ipv4Addr::LOCALHOST);
        assert_eq!(parse_dds_networks(None).unwrap(), [lo]);
        assert_eq!(parse_dds_networks(Some(" ")).unwrap(), [lo]);
        assert!(parse_dds_networks(Some("all")).unwrap().is_empty());
        // A list (the addresses only parsed here; tests name nothing but the loopback).
        let two = parse_dds_networks(Some("127.0.0.1 , 127.0.0.1")).unwrap();
        assert_eq!(two, [lo, lo]);
        for bad in ["0.0.0.0", "::1", "lo", "127.0.0.1,"] {
            let e = parse_dds_networks(Some(bad)).unwrap_err().to_string();
            assert!(e.contains(DDS_NETWORKS_ENV), "{bad}: {e}");
        }
    }

    #[test]
    fn allowed_senders_are_guid_prefixes() {
        assert_eq!(parse_allowed_senders(None).unwrap(), None);
        assert_eq!(parse_allowed_senders(Some("")).unwrap(), None);
        let ids =
            parse_allowed_senders(Some("010f8a2b.00000001.0000abcd, 01:0f:8a:2b:00:00:00:01:00:00:ab:ce"))
                .unwrap()
                .unwrap();
        assert_eq!(ids[0].0, [0x01, 0x0f, 0x8a, 0x2b, 0, 0, 0, 1, 0, 0, 0xab, 0xcd]);
        assert_eq!(ids[1].to_string(), "010f8a2b000000010000abce");
        assert_eq!(ids[0].to_string().parse::<ParticipantId>().unwrap(), ids[0]);
        for bad in
            ["010f", "010f8a2b000000010000abcdef", "zz0f8a2b000000010000abcd", "é10f8a2b000000010000abc"]
        {
            let e = parse_allowed_senders(Some(bad)).unwrap_err().to_string();
            assert!(e.contains(DDS_ALLOWED_SENDERS_ENV) && e.contains("GUID prefix"), "{bad}: {e}");
        }
        let gid = [7u8; 16];
        assert_eq!(ParticipantId::of_writer(&gid), Some(ParticipantId([7; 12])));
        assert_eq!(ParticipantId::of_writer(&gid[..11]), None);
    }
}
