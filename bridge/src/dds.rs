//! ROS 2 over DDS (feature `dds`): the twin as a ROS 2 node on RustDDS, through ros2-client.
//!
//! [`DdsTransport`] publishes every published topic of the catalogue with its QoS, subscribes
//! to `<ns>/drive/command` and serves `<ns>/drive/set` (`spacegrains_msgs/srv/SetDrive`);
//! [`DdsListener`] subscribes to every topic the twin publishes (and to the drive commands) for
//! `bridge record`.
//!
//! Payloads are passed through as they are: the node's CDR bytes (after the 4-byte
//! encapsulation header, which DDS carries itself) go onto the wire unchanged, and what arrives
//! is handed back with a `CDR_LE` header. No message is re-encoded, so the transport needs no
//! knowledge of the types beyond their names.
//!
//! Threads: one named worker (`dds-<node>`) owns the ROS 2 node, its publishers, subscription
//! and service server. [`Transport::publish`] only queues into a bounded channel
//! ([`BusConfig::queue_depth`]) and counts a drop when it is full. The ros2-client spinner is
//! not run: it would subscribe to `/clock` as `builtin_interfaces/Time`, while the twin is the
//! `/clock` source as `rosgraph_msgs/Clock`.
//!
//! DDS Security (feature `dds-security`, [`BusConfig::dds_security`]): the participant uses
//! RustDDS's builtin plugins from an SROS2 enclave; participants it rejects are counted in
//! `commands_refused_unauthorised` (decision 0014).
//!
//! Service mapping: how the request id travels (ros2-client's [`ServiceMapping`]) depends on
//! the client's rmw. `SPACEGRAINS_DDS_SERVICE_MAPPING` = `enhanced` (default; rmw_fastrtps,
//! the Jazzy default), `cyclone` (rmw_cyclonedds) or `basic`.

use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use msgs::catalogue::{Catalogue, Direction, Rate, TopicKey, TopicSpec};
use ros2_client::dds::{Context, Node, Publisher, Server, ServiceMapping, Subscription};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, RmwRequestId, ServiceTypeName};
use serde::de::{SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::bus::inbox::{inbox, InboxReceiver, InboxSender};
use crate::bus::{
    BusConfig, BusError, Counters, Heard, Incoming, Listener, ParticipantId, ReplyToken, Transport,
    TransportStats, COMMAND_QUEUE_FACTOR, DDS_ALLOWED_SENDERS_ENV, DDS_SECURITY_ENV,
};

const NAME: &str = "dds";

/// How long the node stays on the bus after the last message was written, at shutdown: longer
/// than RustDDS's heartbeat period (1 s), so that a reader that lost the last datagram (and
/// with it the heartbeat that announced it) hears the next heartbeat and asks for the repair.
/// ros2-client does not expose the writers' wait-for-acknowledgements.
const LINGER: Duration = Duration::from_millis(1500);

/// Largest payload accepted from the network (bytes); a longer one is truncated to this and
/// will fail to decode in the node.
const MAX_PAYLOAD_BYTES: usize = 64 << 20;

/// A CDR payload without its encapsulation header, (de)serialised byte for byte: serde's
/// tuple of `u8` writes no length and no padding, so the bytes on the wire are exactly these.
/// On the way in it takes every byte of the payload that DDS hands over.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
struct RawCdr(Vec<u8>);

impl RawCdr {
    /// The payload with a `CDR_LE` encapsulation header in front, as the node wants it.
    fn with_header(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(self.0.len() + 4);
        v.extend_from_slice(&msgs::CDR_LE_HEADER);
        v.extend_from_slice(&self.0);
        v
    }
}

impl Serialize for RawCdr {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut t = serializer.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for RawCdr {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct AllBytes;
        impl<'de> Visitor<'de> for AllBytes {
            type Value = RawCdr;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("the bytes of a CDR payload")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawCdr, A::Error> {
                let mut out = Vec::new();
                // The CDR deserializer reports the end of its input as an error: that error
                // is where the payload ends.
                while out.len() < MAX_PAYLOAD_BYTES {
                    match seq.next_element::<u8>() {
                        Ok(Some(b)) => out.push(b),
                        Ok(None) | Err(_) => break,
                    }
                }
                Ok(RawCdr(out))
            }
        }
        deserializer.deserialize_tuple(MAX_PAYLOAD_BYTES, AllBytes)
    }
}

impl ros2_client::Message for RawCdr {}

/// Strips and checks the `CDR_LE` header of a payload from the node.
fn payload(cdr: &[u8], topic: &str) -> Result<RawCdr, BusError> {
    match cdr.split_first_chunk::<4>() {
        Some((h, rest)) if h[..2] == msgs::CDR_LE_HEADER[..2] => Ok(RawCdr(rest.to_vec())),
        _ => Err(BusError::Declare {
            transport: NAME,
            topic: topic.to_string(),
            message: format!(
                "payload of {} bytes does not start with the CDR_LE header 00 01 00 00",
                cdr.len()
            ),
        }),
    }
}

fn unix_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

fn setup_err(message: impl std::fmt::Display) -> BusError {
    BusError::Setup { transport: NAME, message: message.to_string() }
}

fn declare_err(topic: &str, message: impl std::fmt::Display) -> BusError {
    BusError::Declare { transport: NAME, topic: topic.to_string(), message: message.to_string() }
}

/// The catalogue's QoS as ros2-client's, for an entry of rate `rate`. A write that finds the
/// reliable send window full (a slow reader) fails at once for periodic telemetry (counted as a
/// drop: the next sample follows anyway), and waits up to 50 ms for on-event topics (command
/// acknowledgements, protocol events), which must not be lost to a burst. The worker waits at
/// most once per round (50 ms) before it takes commands again; their reader holds the
/// catalogue's depth (32 768 samples, 3.3 s of a 10 000/s flood).
fn qos_for(q: &msgs::QosProfile, rate: Rate) -> ros2_client::QosProfile {
    use ros2_client::qos::WhenFull;
    let mut p = qos(q);
    if let ros2_client::qos::Reliability::Reliable { when_full } = &mut p.reliability {
        *when_full = match rate {
            Rate::Periodic { .. } => WhenFull::Fail,
            Rate::OnEvent => WhenFull::Wait(Duration::from_millis(50)),
        };
    }
    p
}

/// The catalogue's QoS as ros2-client's (a full reliable send window fails the write).
fn qos(q: &msgs::QosProfile) -> ros2_client::QosProfile {
    use ros2_client::qos::{Durability as D, History as H, Liveliness, Reliability as R, WhenFull};
    ros2_client::QosProfile {
        reliability: match q.reliability {
            msgs::Reliability::Reliable => R::Reliable { when_full: WhenFull::Fail },
            msgs::Reliability::BestEffort => R::BestEffort,
        },
        durability: match q.durability {
            msgs::Durability::Volatile => D::Volatile,
            msgs::Durability::TransientLocal => D::TransientLocal,
        },
        history: match q.history {
            msgs::History::KeepLast(n) => H::KeepLast { depth: n as usize },
            msgs::History::KeepAll => H::KeepAll,
        },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

/// `pkg/msg/Type` → ros2-client's type name (DDS name `pkg::msg::dds_::Type_`).
fn message_type(spec: &TopicSpec) -> Result<MessageTypeName, BusError> {
    let mut parts = spec.ros_type.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some("msg"), Some(ty), None) => Ok(MessageTypeName::new(pkg, ty)),
        _ => Err(declare_err(&spec.name, format!("type {:?} is not pkg/msg/Type", spec.ros_type))),
    }
}

fn service_type(spec: &TopicSpec) -> Result<ServiceTypeName, BusError> {
    let mut parts = spec.ros_type.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some("srv"), Some(ty), None) => Ok(ServiceTypeName::new(pkg, ty)),
        _ => Err(declare_err(&spec.name, format!("type {:?} is not pkg/srv/Type", spec.ros_type))),
    }
}

/// The service mapping from `SPACEGRAINS_DDS_SERVICE_MAPPING` (see the module documentation).
pub fn service_mapping_from_env() -> Result<ServiceMapping, BusError> {
    match std::env::var("SPACEGRAINS_DDS_SERVICE_MAPPING").as_deref() {
        Err(_) | Ok("") | Ok("enhanced") => Ok(ServiceMapping::Enhanced),
        Ok("cyclone") => Ok(ServiceMapping::Cyclone),
        Ok("basic") => Ok(ServiceMapping::Basic),
        Ok(other) => Err(setup_err(format!(
            "SPACEGRAINS_DDS_SERVICE_MAPPING={other:?}: expected enhanced, cyclone or basic"
        ))),
    }
}

fn open_node(cfg: &BusConfig) -> Result<(Context, Node), BusError> {
    let domain = u16::try_from(cfg.domain_id)
        .ok()
        .filter(|d| *d <= 232)
        .ok_or_else(|| setup_err(format!("domain {} is outside 0..=232", cfg.domain_id)))?;
    let mut builder = rustdds::DomainParticipantBuilder::new(domain);
    if !cfg.dds_networks.is_empty() {
        builder = builder.with_only_networks(cfg.dds_networks.iter().copied());
    }
    builder = with_security(builder, cfg)?;
    let participant =
        builder.build().map_err(|e| setup_err(format!("DDS participant on domain {domain}: {e:?}")))?;
    let ctx = Context::from_domain_participant(participant)
        .map_err(|e| setup_err(format!("ROS 2 context on domain {domain}: {e:?}")))?;
    let name = NodeName::new(&cfg.namespace, &cfg.node_name).map_err(|e| {
        setup_err(format!("node name {:?} in namespace {:?}: {e:?}", cfg.node_name, cfg.namespace))
    })?;
    let options = NodeOptions::new().enable_rosout(false).start_parameter_services(false);
    let node = ctx.new_node(name, options).map_err(|e| setup_err(format!("node: {e:?}")))?;
    Ok((ctx, node))
}

/// The files of an SROS2 enclave that RustDDS's builtin plugins read (ROS 2's default names).
#[cfg(feature = "dds-security")]
const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// The participant with DDS Security from the enclave [`BusConfig::dds_security`], if any:
/// RustDDS's builtin plugins (PKI-DH authentication, permissions, AES-GCM-GMAC), the key not
/// password-protected. A missing file is named here (RustDDS's own error does not say which).
#[cfg(feature = "dds-security")]
fn with_security(
    builder: rustdds::DomainParticipantBuilder,
    cfg: &BusConfig,
) -> Result<rustdds::DomainParticipantBuilder, BusError> {
    let Some(dir) = &cfg.dds_security else { return Ok(builder) };
    if let Some(missing) = ENCLAVE_FILES.iter().map(|f| dir.join(f)).find(|p| !p.is_file()) {
        return Err(setup_err(format!(
            "{DDS_SECURITY_ENV}: the enclave {} has no {} (scripts/make-dds-security.sh makes one)",
            dir.display(),
            missing.display()
        )));
    }
    eprintln!(
        "dds: DDS Security on, enclave {} (authentication, permissions and encryption by its \
         governance)",
        dir.display()
    );
    let files = rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, String::new());
    Ok(builder.builtin_security(files))
}

/// Without the `dds-security` feature a configured enclave is an error: never ignored.
#[cfg(not(feature = "dds-security"))]
fn with_security(
    builder: rustdds::DomainParticipantBuilder,
    cfg: &BusConfig,
) -> Result<rustdds::DomainParticipantBuilder, BusError> {
    match &cfg.dds_security {
        None => Ok(builder),
        Some(dir) => Err(setup_err(format!(
            "{DDS_SECURITY_ENV}={}: this build has no DDS Security (build with the `dds-security` \
             feature)",
            dir.display()
        ))),
    }
}

/// The remote participants that DDS Security rejected (authentication or permissions), from
/// the participant's status events: each is counted once in
/// [`TransportStats::commands_refused_unauthorised`] and logged once (at most
/// [`MAX_REFUSED_SENDERS_LOGGED`] named). Their samples are never decrypted nor matched, so
/// the twin cannot count their commands, only them.
#[cfg(feature = "dds-security")]
struct SecurityWatch {
    status: rustdds::DomainParticipantStatusListener,
    rejected: HashSet<ParticipantId>,
    /// When the events were last read (every [`SECURITY_POLL`], not at every input poll: each
    /// read locks the participant).
    read_at: Instant,
}

/// Most rejected participants remembered (so that each is counted once); memory stays bounded
/// when a peer keeps coming back under new GUID prefixes.
#[cfg(feature = "dds-security")]
const MAX_REJECTED_TRACKED: usize = 4096;

/// How often the worker reads the participant's status events for rejected participants.
#[cfg(feature = "dds-security")]
const SECURITY_POLL: Duration = Duration::from_millis(100);

#[cfg(feature = "dds-security")]
impl SecurityWatch {
    fn poll(&mut self, counters: &Counters) {
        use rustdds::discovery::AuthenticationStatus;
        use rustdds::{DomainParticipantStatusEvent, StatusEvented};
        if self.read_at.elapsed() < SECURITY_POLL {
            return;
        }
        self.read_at = Instant::now();
        for _ in 0..1024 {
            let Some(event) = self.status.try_recv_status() else { break };
            let DomainParticipantStatusEvent::Authentication { participant, status } = event else {
                continue;
            };
            if status != AuthenticationStatus::Rejected {
                continue;
            }
            let id = ParticipantId::of_writer(participant.as_ref()).unwrap_or(ParticipantId([0; 12]));
            // Beyond the bound each event counts (a participant rejected twice, twice).
            if self.rejected.len() < MAX_REJECTED_TRACKED && !self.rejected.insert(id) {
                continue;
            }
            counters.commands_refused_unauthorised.fetch_add(1, Ordering::Relaxed);
            if self.rejected.len() <= MAX_REFUSED_SENDERS_LOGGED {
                eprintln!(
                    "dds: DDS Security rejected participant {id} (authentication or permissions): \
                     nothing of it is matched or decrypted; counted once in \
                     commands_refused_unauthorised"
                );
            }
        }
    }
}

/// Most refused senders named in the log; beyond, refusals are still counted.
const MAX_REFUSED_SENDERS_LOGGED: usize = 64;

/// Who may command the twin over DDS ([`BusConfig::dds_allowed_senders`]) and which refused
/// senders have been logged already (each once).
struct Authority {
    allowed: Option<HashSet<ParticipantId>>,
    logged: HashSet<ParticipantId>,
}

impl Authority {
    fn new(cfg: &BusConfig) -> Self {
        let allowed = cfg.dds_allowed_senders.as_ref().map(|ids| ids.iter().copied().collect());
        Authority { allowed, logged: HashSet::new() }
    }

    /// Whether the writer `gid` (a DriveCommand writer, a SetDrive client) may command the
    /// twin; a refusal is counted, and logged the first time for each participant.
    fn admits(&mut self, gid: &[u8], what: &str, counters: &Counters) -> bool {
        let Some(allowed) = &self.allowed else { return true };
        let sender = ParticipantId::of_writer(gid);
        if sender.is_some_and(|p| allowed.contains(&p)) {
            return true;
        }
        counters.commands_refused_unauthorised.fetch_add(1, Ordering::Relaxed);
        let sender = sender.unwrap_or(ParticipantId([0; 12]));
        if self.logged.len() < MAX_REFUSED_SENDERS_LOGGED && self.logged.insert(sender) {
            let more = if self.logged.len() == MAX_REFUSED_SENDERS_LOGGED {
                " (the last refused sender named; further ones are only counted)"
            } else {
                ""
            };
            eprintln!(
                "dds: refused {what} from participant {sender}: not in {DDS_ALLOWED_SENDERS_ENV}; \
                 its commands are dropped and counted (commands_refused_unauthorised){more}"
            );
        }
        false
    }
}

fn ros_name(spec: &TopicSpec) -> Result<Name, BusError> {
    Name::parse(&spec.name).map_err(|e| declare_err(&spec.name, format!("ROS name: {e:?}")))
}

fn create_publisher(node: &mut Node, spec: &TopicSpec) -> Result<Publisher<RawCdr>, BusError> {
    let q = qos_for(&spec.qos, spec.rate);
    let topic = node
        .create_topic(&ros_name(spec)?, message_type(spec)?, &q)
        .map_err(|e| declare_err(&spec.name, format!("{e:?}")))?;
    node.create_publisher::<RawCdr>(&topic, Some(q)).map_err(|e| declare_err(&spec.name, format!("{e:?}")))
}

/// A subscription with the entry's QoS; `min_depth` deepens a keep-last history (a reader's
/// depth is local and does not affect matching), so that a burst of commands is not
/// overwritten before the worker takes it.
fn create_subscription(
    node: &mut Node,
    spec: &TopicSpec,
    min_depth: usize,
) -> Result<Subscription<RawCdr>, BusError> {
    let mut q = qos(&spec.qos);
    if let ros2_client::qos::History::KeepLast { depth } = &mut q.history {
        *depth = (*depth).max(min_depth);
    }
    let topic = node
        .create_topic(&ros_name(spec)?, message_type(spec)?, &q)
        .map_err(|e| declare_err(&spec.name, format!("{e:?}")))?;
    node.create_subscription::<RawCdr>(&topic, Some(q)).map_err(|e| declare_err(&spec.name, format!("{e:?}")))
}

/// What the caller hands the worker.
enum Outgoing {
    /// Publish on the topic with this index of the publisher table.
    Publish { index: usize, payload: RawCdr },
}

enum Control {
    Respond { token: u64, payload: RawCdr },
}

/// The twin as a ROS 2 node over DDS. See the module documentation.
pub struct DdsTransport {
    outgoing: Option<SyncSender<Outgoing>>,
    control: Sender<Control>,
    incoming: InboxReceiver,
    counters: Arc<Counters>,
    index: HashMap<TopicKey, usize>,
    pending: HashSet<u64>,
    worker: Option<JoinHandle<Result<(), BusError>>>,
    /// The node's DDS participant (shared with the worker), for its discovery database.
    participant: rustdds::DomainParticipant,
}

impl std::fmt::Debug for DdsTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DdsTransport").field("stats", &self.counters.snapshot()).finish_non_exhaustive()
    }
}

/// One publisher of the node, and what it has written.
struct Writer {
    publisher: Publisher<RawCdr>,
    /// When the first sample was written.
    first_at: Option<Instant>,
    /// Samples written (saturating).
    written: u64,
}

/// How long the second sample of a writer waits after its first. RustDDS batches what a writer
/// has queued into one datagram with a trailing HEARTBEAT that announces every sample queued
/// so far. A Cyclone DDS volatile reader that has seen no heartbeat of that writer since it
/// matched it (RustDDS sends one when *it* matches the reader, which is often before Cyclone
/// has matched the writer, and none while nothing is unacknowledged) takes the first heartbeat
/// it sees as its starting point and skips every sample it announces that has not arrived yet.
/// So when two samples are written back to back (a replay's two `drive/ack` at t = 0), the
/// second was lost for good in about one replay of eight. With the first sample alone in its
/// datagram, the first heartbeat announces only what arrived with it. Costs at most this once
/// per writer, at start.
const FIRST_SAMPLE_ALONE: Duration = Duration::from_millis(2);

struct Worker {
    // Kept alive for the node's lifetime.
    _ctx: Context,
    _node: Node,
    publishers: Vec<Writer>,
    commands: Option<(String, Subscription<RawCdr>)>,
    server: Option<(String, Server<RawCdr, RawCdr>)>,
    replies: HashMap<u64, RmwRequestId>,
    next_token: u64,
    authority: Authority,
    #[cfg(feature = "dds-security")]
    security: Option<SecurityWatch>,
}

impl DdsTransport {
    /// Opens the node `cfg.node_name` in `cfg.namespace` on domain `cfg.domain_id`, declares
    /// every entry of `catalogue` and starts the worker thread.
    ///
    /// # Errors
    /// [`BusError::Setup`] (participant, node name, `SPACEGRAINS_DDS_SERVICE_MAPPING`),
    /// [`BusError::Declare`] (a topic or the service).
    pub fn open(cfg: &BusConfig, catalogue: &Catalogue) -> Result<DdsTransport, BusError> {
        let mapping = service_mapping_from_env()?;
        let depth = cfg.queue_depth.max(1);
        let (out_tx, out_rx) = mpsc::sync_channel::<Outgoing>(depth);
        let (ctl_tx, ctl_rx) = mpsc::channel::<Control>();
        // Commands wait here until the node polls between engine chunks (131 072 by default).
        let (in_tx, in_rx) = inbox(depth.saturating_mul(COMMAND_QUEUE_FACTOR));
        type Ready = (HashMap<TopicKey, usize>, rustdds::DomainParticipant);
        let (ready_tx, ready_rx) = mpsc::channel::<Result<Ready, BusError>>();
        let counters = Arc::new(Counters::default());
        let cfg2 = cfg.clone();
        let cat = catalogue.clone();
        let c2 = counters.clone();
        let worker = std::thread::Builder::new()
            .name(format!("dds-{}", cfg.node_name))
            .spawn(move || -> Result<(), BusError> {
                let setup = (|| -> Result<(Worker, Ready), BusError> {
                    let (ctx, mut node) = open_node(&cfg2)?;
                    let participant = ctx.domain_participant();
                    let mut publishers = Vec::new();
                    let mut index = HashMap::new();
                    for spec in cat.by_direction(Direction::Published) {
                        index.insert(spec.key, publishers.len());
                        publishers.push(Writer {
                            publisher: create_publisher(&mut node, spec)?,
                            first_at: None,
                            written: 0,
                        });
                    }
                    let commands = match cat.get(TopicKey::DriveCommand) {
                        Some(spec) => Some((spec.name.clone(), create_subscription(&mut node, spec, depth)?)),
                        None => None,
                    };
                    let server = match cat.get(TopicKey::DriveSet) {
                        Some(spec) => {
                            let q = qos_for(&spec.qos, Rate::OnEvent);
                            let s = node
                                .create_server::<RawCdr, RawCdr>(
                                    mapping,
                                    &ros_name(spec)?,
                                    &service_type(spec)?,
                                    q.clone(),
                                    q,
                                )
                                .map_err(|e| declare_err(&spec.name, format!("{e:?}")))?;
                            Some((spec.name.clone(), s))
                        }
                        None => None,
                    };
                    let w = Worker {
                        _ctx: ctx,
                        _node: node,
                        publishers,
                        commands,
                        server,
                        replies: HashMap::new(),
                        next_token: 1,
                        authority: Authority::new(&cfg2),
                        #[cfg(feature = "dds-security")]
                        security: cfg2.dds_security.as_ref().map(|_| SecurityWatch {
                            status: participant.status_listener(),
                            rejected: HashSet::new(),
                            read_at: Instant::now(),
                        }),
                    };
                    Ok((w, (index, participant)))
                })();
                let mut w = match setup {
                    Ok((w, ready)) => {
                        let _ = ready_tx.send(Ok(ready));
                        w
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(setup_err(&e)));
                        return Err(e);
                    }
                };
                w.run(&out_rx, &ctl_rx, &in_tx, &c2)
            })
            .map_err(|e| setup_err(format!("starting the worker thread: {e}")))?;
        let (index, participant) = match ready_rx.recv() {
            Ok(Ok(ready)) => ready,
            Ok(Err(e)) => {
                let _ = worker.join();
                return Err(e);
            }
            Err(_) => {
                let msg = match worker.join() {
                    Ok(Err(e)) => e.to_string(),
                    _ => "the worker thread ended during setup".to_string(),
                };
                return Err(setup_err(msg));
            }
        };
        Ok(DdsTransport {
            outgoing: Some(out_tx),
            control: ctl_tx,
            incoming: in_rx,
            counters,
            index,
            pending: HashSet::new(),
            worker: Some(worker),
            participant,
        })
    }

    fn stopped(&mut self) -> BusError {
        let message = match self.worker.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => e.to_string(),
            Some(Err(_)) => "the worker thread panicked".to_string(),
            _ => "the worker thread has ended".to_string(),
        };
        BusError::Stopped { transport: NAME, message }
    }
}

impl Worker {
    fn run(
        &mut self,
        out_rx: &Receiver<Outgoing>,
        ctl_rx: &Receiver<Control>,
        in_tx: &InboxSender,
        counters: &Counters,
    ) -> Result<(), BusError> {
        let mut last_poll = Instant::now();
        loop {
            // Outgoing first (bounded work per round so that input is polled at least every ms).
            let mut disconnected = false;
            match out_rx.recv_timeout(Duration::from_micros(500)) {
                Ok(m) => {
                    self.publish(m, counters);
                    let mut n = 0;
                    while n < 64 && last_poll.elapsed() < Duration::from_millis(1) {
                        match out_rx.try_recv() {
                            Ok(m) => self.publish(m, counters),
                            Err(mpsc::TryRecvError::Empty) => break,
                            Err(mpsc::TryRecvError::Disconnected) => {
                                disconnected = true;
                                break;
                            }
                        }
                        n += 1;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => disconnected = true,
            }
            while let Ok(Control::Respond { token, payload }) = ctl_rx.try_recv() {
                self.respond(token, payload);
            }
            self.poll_input(in_tx, counters);
            last_poll = Instant::now();
            if disconnected {
                // Shutdown: the queue has been drained (a disconnected channel is empty). The
                // node stays up a little longer so that reliable readers get retransmissions
                // of the last samples (ros2-client does not expose the writers'
                // wait-for-acknowledgements).
                let until = Instant::now() + LINGER;
                while Instant::now() < until {
                    while let Ok(Control::Respond { token, payload }) = ctl_rx.try_recv() {
                        self.respond(token, payload);
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                return Ok(());
            }
        }
    }

    fn publish(&mut self, m: Outgoing, counters: &Counters) {
        let Outgoing::Publish { index, payload } = m;
        counters.release_outgoing(payload.0.len());
        let Some(w) = self.publishers.get_mut(index) else { return };
        // The first sample of each writer goes out alone (see FIRST_SAMPLE_ALONE).
        if w.written == 1 {
            if let Some(first) = w.first_at {
                std::thread::sleep(FIRST_SAMPLE_ALONE.saturating_sub(first.elapsed()));
            }
        }
        if w.written == 0 {
            w.first_at = Some(Instant::now());
        }
        w.written = w.written.saturating_add(1);
        match w.publisher.publish(payload) {
            Ok(()) => counters.sent.fetch_add(1, Ordering::Relaxed),
            Err(_) => counters.dropped.fetch_add(1, Ordering::Relaxed),
        };
    }

    fn respond(&mut self, token: u64, payload: RawCdr) {
        if let (Some(id), Some((_, s))) = (self.replies.remove(&token), &self.server) {
            let _ = s.send_response(id, payload);
        }
    }

    fn poll_input(&mut self, in_tx: &InboxSender, counters: &Counters) {
        #[cfg(feature = "dds-security")]
        if let Some(watch) = &mut self.security {
            watch.poll(counters);
        }
        if let Some((name, sub)) = &self.commands {
            for _ in 0..1024 {
                match sub.take() {
                    Ok(Some((raw, info))) => {
                        counters.received.fetch_add(1, Ordering::Relaxed);
                        let gid = info.publisher_gid();
                        if !self.authority.admits(gid.as_bytes(), "a DriveCommand", counters) {
                            continue;
                        }
                        let m = Incoming::Message {
                            topic: name.clone(),
                            cdr: raw.with_header(),
                            received_unix_ns: unix_ns(),
                        };
                        if in_tx.try_send(m).is_err() {
                            counters.discarded.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Ok(None) => break,
                    Err(_) => {
                        counters.received.fetch_add(1, Ordering::Relaxed);
                        counters.discarded.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
        if let Some((name, server)) = &self.server {
            for _ in 0..1024 {
                match server.receive_request() {
                    Ok(Some((id, raw))) => {
                        counters.received.fetch_add(1, Ordering::Relaxed);
                        // Refused: no reply, the client's call times out (as over Zenoh).
                        if !self.authority.admits(id.writer_gid.as_bytes(), "a SetDrive request", counters) {
                            continue;
                        }
                        let token = self.next_token;
                        self.next_token += 1;
                        let m = Incoming::Request {
                            service: name.clone(),
                            cdr: raw.with_header(),
                            token: ReplyToken(token),
                            received_unix_ns: unix_ns(),
                        };
                        match in_tx.try_send(m) {
                            Ok(()) => {
                                self.replies.insert(token, id);
                            }
                            Err(_) => {
                                counters.discarded.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    }
                    Ok(None) => break,
                    Err(_) => {
                        // A request whose service header cannot be read cannot be answered.
                        counters.received.fetch_add(1, Ordering::Relaxed);
                        counters.discarded.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    }
}

impl Transport for DdsTransport {
    fn name(&self) -> &'static str {
        NAME
    }

    fn publish(&mut self, topic: &TopicSpec, _stamp_ns: i64, cdr: &[u8]) -> Result<(), BusError> {
        self.counters.offered.fetch_add(1, Ordering::Relaxed);
        let Some(&index) = self.index.get(&topic.key) else {
            return Err(declare_err(&topic.name, "not a published topic of this transport's catalogue"));
        };
        let payload = payload(cdr, &topic.name)?;
        let Some(tx) = &self.outgoing else {
            return Err(BusError::Stopped { transport: NAME, message: "shut down".into() });
        };
        let bytes = payload.0.len();
        if !self.counters.reserve_outgoing(bytes) {
            return Ok(()); // the buffer's bytes are full: dropped and counted
        }
        match tx.try_send(Outgoing::Publish { index, payload }) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => {
                self.counters.release_outgoing(bytes);
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => {
                self.counters.release_outgoing(bytes);
                Err(self.stopped())
            }
        }
    }

    fn poll(&mut self, into: &mut Vec<Incoming>) -> Result<(), BusError> {
        loop {
            match self.incoming.try_recv() {
                Ok(Some(m)) => {
                    if let Incoming::Request { token, .. } = &m {
                        self.pending.insert(token.0);
                    }
                    into.push(m);
                }
                Ok(None) => return Ok(()),
                Err(_) => return Err(self.stopped()),
            }
        }
    }

    fn respond(&mut self, token: ReplyToken, response_cdr: &[u8]) -> Result<(), BusError> {
        if !self.pending.remove(&token.0) {
            return Err(BusError::UnknownToken { transport: NAME, token: token.0 });
        }
        let payload = payload(response_cdr, "drive/set response")?;
        self.control.send(Control::Respond { token: token.0, payload }).map_err(|_| self.stopped())
    }

    fn stats(&self) -> TransportStats {
        self.counters.snapshot()
    }

    /// Readers of `topic` in the participant's discovery database (SEDP): remote ones, and
    /// any of this process.
    fn subscribers(&self, topic: &TopicSpec) -> Option<usize> {
        let dds_name = format!("rt{}", topic.name);
        let readers = self.participant.discovered_readers();
        Some(readers.iter().filter(|r| r.subscription_topic_data.topic_name == dds_name).count())
    }

    fn shutdown(&mut self, timeout: Duration) -> Result<TransportStats, BusError> {
        // Closing the queue tells the worker to drain it and stop.
        self.outgoing = None;
        if let Some(worker) = self.worker.take() {
            let t0 = Instant::now();
            while !worker.is_finished() && t0.elapsed() < timeout {
                std::thread::sleep(Duration::from_millis(2));
            }
            if worker.is_finished() {
                match worker.join() {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => return Err(e),
                    Err(_) => {
                        return Err(BusError::Stopped { transport: NAME, message: "worker panicked".into() })
                    }
                }
            }
            // Past the timeout the worker is left to finish on its own (detached).
        }
        Ok(self.counters.snapshot())
    }
}

impl Drop for DdsTransport {
    fn drop(&mut self) {
        self.outgoing = None;
    }
}

/// Subscribes over DDS to every topic the twin publishes (and to its drive commands), for
/// `bridge record`.
pub struct DdsListener {
    heard: Receiver<Heard>,
    discarded: Arc<AtomicU64>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    worker: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for DdsListener {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DdsListener").field("discarded", &self.discarded()).finish_non_exhaustive()
    }
}

impl DdsListener {
    /// Opens a node `cfg.node_name` in `cfg.namespace` and subscribes to the catalogue's
    /// published topics and `drive/command`, each with its QoS.
    ///
    /// # Errors
    /// [`BusError::Setup`], [`BusError::Declare`].
    pub fn open(cfg: &BusConfig, catalogue: &Catalogue) -> Result<DdsListener, BusError> {
        let depth = cfg.queue_depth.max(1);
        let (tx, rx) = mpsc::sync_channel::<Heard>(depth);
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), BusError>>();
        let discarded = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (cfg2, cat, d2, s2) = (cfg.clone(), catalogue.clone(), discarded.clone(), stop.clone());
        let worker = std::thread::Builder::new()
            .name(format!("dds-listen-{}", cfg.node_name))
            .spawn(move || {
                let setup = (|| -> Result<_, BusError> {
                    let (ctx, mut node) = open_node(&cfg2)?;
                    let mut subs = Vec::new();
                    for spec in cat.entries() {
                        if matches!(spec.direction, Direction::Published | Direction::Subscribed) {
                            subs.push((
                                spec.name.clone(),
                                spec.ros_type,
                                create_subscription(&mut node, spec, 64)?,
                            ));
                        }
                    }
                    Ok((ctx, node, subs))
                })();
                let (_ctx, _node, subs) = match setup {
                    Ok(s) => {
                        let _ = ready_tx.send(Ok(()));
                        s
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                while !s2.load(Ordering::Relaxed) {
                    let mut any = false;
                    for (name, ros_type, sub) in &subs {
                        for _ in 0..256 {
                            match sub.take() {
                                Ok(Some((raw, info))) => {
                                    any = true;
                                    let h = Heard {
                                        topic: name.clone(),
                                        ros_type: (*ros_type).to_string(),
                                        cdr: raw.with_header(),
                                        received_unix_ns: unix_ns(),
                                        source_ns: info.source_timestamp().map(|t| t.to_nanos()),
                                    };
                                    if tx.try_send(h).is_err() {
                                        d2.fetch_add(1, Ordering::Relaxed);
                                    }
                                }
                                Ok(None) => break,
                                Err(_) => {
                                    d2.fetch_add(1, Ordering::Relaxed);
                                }
                            }
                        }
                    }
                    if !any {
                        std::thread::sleep(Duration::from_micros(500));
                    }
                }
            })
            .map_err(|e| setup_err(format!("starting the listener thread: {e}")))?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = worker.join();
                return Err(e);
            }
            Err(_) => return Err(setup_err("the listener thread ended during setup")),
        }
        Ok(DdsListener { heard: rx, discarded, stop, worker: Some(worker) })
    }
}

impl Listener for DdsListener {
    fn name(&self) -> &'static str {
        NAME
    }

    fn recv(&mut self, into: &mut Vec<Heard>, timeout: Duration) -> Result<(), BusError> {
        match self.heard.recv_timeout(timeout) {
            Ok(h) => into.push(h),
            Err(RecvTimeoutError::Timeout) => return Ok(()),
            Err(RecvTimeoutError::Disconnected) => {
                return Err(BusError::Stopped { transport: NAME, message: "listener thread ended".into() })
            }
        }
        while let Ok(h) = self.heard.try_recv() {
            into.push(h);
        }
        Ok(())
    }

    fn discarded(&self) -> u64 {
        self.discarded.load(Ordering::Relaxed)
    }
}

impl Drop for DdsListener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn raw_cdr_round_trips_byte_for_byte() {
        // A DriveCommand: u32, u8, then f64s aligned to 8 after the header.
        let cmd = msgs::spacegrains_msgs::DriveCommand {
            id: 7,
            piston: 2,
            amplitude_m: 0.002,
            frequency_hz: 12.5,
            phase_rad: f64::NAN,
            ramp_s: 0.1,
        };
        let cdr = msgs::encode_cdr(&cmd).unwrap();
        let raw = payload(&cdr, "t").unwrap();
        let mut wire = Vec::new();
        cdr_encoding_write(&raw, &mut wire);
        assert_eq!(wire, cdr[4..]);
        let (back, n) = cdr_encoding::from_bytes::<RawCdr, byteorder::LittleEndian>(&wire).unwrap();
        assert_eq!(n, wire.len());
        assert_eq!(back.with_header(), cdr);
    }

    fn cdr_encoding_write(raw: &RawCdr, out: &mut Vec<u8>) {
        cdr_encoding::to_writer::<_, byteorder::LittleEndian, _>(out, raw).unwrap();
    }

    #[test]
    fn payload_without_cdr_le_header_is_refused() {
        assert!(payload(&[0, 0, 0, 0, 1], "t").is_err());
        assert!(payload(&[0, 1], "t").is_err());
    }
}
