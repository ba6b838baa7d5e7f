//! The Zenoh transport, in the rmw_zenoh convention ([`crate::rmw_zenoh`]): a ROS 2 node using
//! `rmw_zenoh_cpp` (Jazzy or later) sees the twin as a node, and a plain Zenoh subscriber on
//! `**` sees every message.
//!
//! [`ZenohTransport`] (the twin's side) opens one Zenoh session from a JSON5 configuration
//! file and declares:
//!
//! - one publisher per published topic of the catalogue, on its data key
//!   ([`crate::rmw_zenoh::data_key`]); each message goes out as its CDR bytes (with the 4-byte
//!   header) and the 33-byte rmw_zenoh [`Attachment`] (sequence number from 1, source time =
//!   the `stamp_ns` given to [`Transport::publish`], publisher GID); congestion control *drop*,
//!   as rmw_zenoh does for KEEP_LAST;
//! - a subscriber on the drive command topic ([`Incoming::Message`]);
//! - a complete queryable on the SetDrive service key ([`Incoming::Request`]);
//!   [`Transport::respond`] replies to the query with the response CDR and an attachment
//!   carrying the request's sequence number and client GID;
//! - liveliness tokens for the node (`NN`), each publisher (`MP`), the subscription (`MS`) and
//!   the service server (`SS`).
//!
//! [`ZenohListener`] (the `bridge record` side) subscribes to every published topic of the
//! catalogue and hands over what it hears with the attachment's source time.
//!
//! Safety of the network: a configuration whose multicast scouting is not disabled, or that
//! listens on or connects to anything but the loopback interface, is refused unless the
//! environment variable `SPACEGRAINS_ZENOH_ALLOW_NETWORK=1` is set, in which case the transport
//! opens it and warns on stderr.
//!
//! TRANSIENT_LOCAL topics (`<ns>/drive/state`) are published as rmw_zenoh does: through
//! zenoh-ext's advanced publisher with a cache of `depth` samples, publisher detection and a
//! sporadic heartbeat every 500 ms, so that a late-joining advanced subscriber (rmw_zenoh's
//! TRANSIENT_LOCAL subscription) gets the last message at once.

use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

pub mod acl_stats;

use ::zenoh::bytes::ZBytes;
use ::zenoh::key_expr::KeyExpr;
use ::zenoh::liveliness::LivelinessToken;
use ::zenoh::pubsub::{Publisher, Subscriber};
use ::zenoh::qos::CongestionControl;
use ::zenoh::query::{Query, Queryable};
use ::zenoh::{Session, Wait};
use msgs::catalogue::{Catalogue, Direction, TopicSpec};
use msgs::qos::Durability;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

use crate::bus::inbox::{inbox, InboxReceiver, InboxSender};
use crate::bus::{
    BusConfig, BusError, Counters, Heard, Incoming, Listener, ReplyToken, Transport, TransportStats,
    COMMAND_QUEUE_FACTOR,
};
use crate::rmw_zenoh::{data_key, gid_from_token, Attachment, EntityKind, NodeIdentity, GID_LEN};

/// Transport name in errors and stats.
const NAME: &str = "zenoh";

/// How long the session stays open at shutdown after the last message was handed to Zenoh.
const LINGER: Duration = Duration::from_millis(500);

/// Environment variable that lets a non-loopback or multicast configuration through (warned).
pub const ALLOW_NETWORK_ENV: &str = "SPACEGRAINS_ZENOH_ALLOW_NETWORK";

fn setup(message: impl Into<String>) -> BusError {
    BusError::Setup { transport: NAME, message: message.into() }
}

fn declare(topic: &str, message: impl std::fmt::Display) -> BusError {
    BusError::Declare { transport: NAME, topic: topic.to_string(), message: message.to_string() }
}

/// Wall-clock time, ns since the Unix epoch (0 if the clock is before 1970).
fn unix_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

/// Every endpoint string in a `listen/endpoints` or `connect/endpoints` JSON value for a
/// session in `mode`: a list, or an object of lists per mode (`{ router: [..], peer: [..] }`),
/// of which only `mode`'s counts.
fn endpoint_strings(value: &serde_json::Value, mode: &str, into: &mut Vec<String>) {
    match value {
        serde_json::Value::String(s) => into.push(s.clone()),
        serde_json::Value::Array(items) => items.iter().for_each(|v| endpoint_strings(v, mode, into)),
        serde_json::Value::Object(map) => {
            if let Some(v) = map.get(mode) {
                endpoint_strings(v, mode, into);
            }
        }
        _ => {}
    }
}

/// True if a Zenoh endpoint (`tcp/127.0.0.1:7447`, `tcp/[::1]:0`, `tcp/localhost:7447#…`)
/// names the loopback interface.
pub fn is_loopback_endpoint(endpoint: &str) -> bool {
    let Some((_, rest)) = endpoint.split_once('/') else { return false };
    let address = rest.split(['?', '#']).next().unwrap_or("");
    let host = if let Some(v6) = address.strip_prefix('[') {
        v6.split(']').next().unwrap_or("")
    } else {
        address.rsplit_once(':').map_or(address, |(h, _)| h)
    };
    if host == "localhost" {
        return true;
    }
    host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// What is unsafe in a configuration for a loopback-only run (empty when nothing is).
fn network_exposure(config: &::zenoh::Config) -> Result<Vec<String>, BusError> {
    let mut problems = Vec::new();
    let mode_json = config.get_json("mode").map_err(|e| setup(format!("mode: {e}")))?;
    // Unset, the mode is Zenoh's default: peer.
    let mode =
        serde_json::from_str::<Option<String>>(&mode_json).ok().flatten().unwrap_or_else(|| "peer".into());
    let multicast = config
        .get_json("scouting/multicast/enabled")
        .map_err(|e| setup(format!("scouting/multicast/enabled: {e}")))?;
    if multicast.trim() != "false" {
        problems.push(format!(
            "scouting/multicast/enabled is {} (Zenoh's default is true): set it to false",
            multicast.trim()
        ));
    }
    for key in ["listen/endpoints", "connect/endpoints"] {
        let json = config.get_json(key).map_err(|e| setup(format!("{key}: {e}")))?;
        let value: serde_json::Value =
            serde_json::from_str(&json).map_err(|e| setup(format!("{key}: {e}")))?;
        let mut endpoints = Vec::new();
        endpoint_strings(&value, &mode, &mut endpoints);
        for endpoint in endpoints.iter().filter(|e| !is_loopback_endpoint(e)) {
            problems.push(format!(
                "{key} has {endpoint:?} (Zenoh's default for a peer is tcp/[::]:0): use tcp/127.0.0.1:<port>"
            ));
        }
    }
    Ok(problems)
}

/// Loads a Zenoh configuration file and refuses (or, with [`ALLOW_NETWORK_ENV`]` = 1`, warns
/// about) multicast scouting and non-loopback endpoints.
///
/// # Errors
/// [`BusError::Setup`] naming the file and what is wrong with it.
pub fn load_config(path: &Path) -> Result<::zenoh::Config, BusError> {
    if !path.is_file() {
        return Err(setup(format!("Zenoh config {}: no such file", path.display())));
    }
    let config = ::zenoh::Config::from_file(path)
        .map_err(|e| setup(format!("Zenoh config {}: {e}", path.display())))?;
    let problems = network_exposure(&config)?;
    if !problems.is_empty() {
        let text = problems.join("; ");
        if std::env::var(ALLOW_NETWORK_ENV).is_ok_and(|v| v.trim() == "1") {
            eprintln!(
                "WARNING: zenoh: {} reaches beyond the loopback interface ({ALLOW_NETWORK_ENV}=1): {text}",
                path.display()
            );
        } else {
            return Err(setup(format!(
                "Zenoh config {} reaches beyond the loopback interface: {text} (or set {ALLOW_NETWORK_ENV}=1 to allow it)",
                path.display()
            )));
        }
    }
    Ok(config)
}

/// One line on the access-control list of `config`, for the log (`None` when it has none): Zenoh
/// drops what the list refuses inside the session and counts it nowhere the twin can read, so
/// this is what the twin can say about it (docs/zenoh.md, "Command authority").
pub fn access_control_summary(config: &::zenoh::Config) -> Option<String> {
    let acl: serde_json::Value = serde_json::from_str(&config.get_json("access_control").ok()?).ok()?;
    if acl.get("enabled") != Some(&serde_json::Value::Bool(true)) {
        return None;
    }
    let default = acl.get("default_permission").and_then(|v| v.as_str()).unwrap_or("deny");
    let subjects: Vec<String> = acl
        .get("subjects")
        .and_then(|v| v.as_array())
        .into_iter()
        .flatten()
        .map(|s| {
            let id = s.get("id").and_then(|v| v.as_str()).unwrap_or("?");
            let names: Vec<&str> = ["cert_common_names", "usernames"]
                .iter()
                .filter_map(|k| s.get(*k).and_then(|v| v.as_array()))
                .flatten()
                .filter_map(|v| v.as_str())
                .collect();
            if names.is_empty() {
                id.to_string()
            } else {
                format!("{id} ({})", names.join(", "))
            }
        })
        .collect();
    Some(format!(
        "access control on, default {default}, subjects: {}; what it refuses is dropped inside Zenoh, \
         without a reply, and counted when the transport closes",
        if subjects.is_empty() { "none".to_string() } else { subjects.join(", ") }
    ))
}

/// Opens the session of the configuration at `path`; whether it has an access-control list.
/// A session with one opens its admin space for reading, where the twin counts what the list
/// refused ([`acl_stats`]); peers see the admin space only where the list lets them query `@/**`
/// (the shipped list does not).
fn open_session(path: &Path) -> Result<(Session, bool), BusError> {
    let mut config = load_config(path)?;
    let access_control = match access_control_summary(&config) {
        Some(summary) => {
            eprintln!("zenoh: {}: {summary}", path.display());
            config
                .insert_json5("adminspace", "{ enabled: true, permissions: { read: true, write: false } }")
                .map_err(|e| setup(format!("opening the admin space for the ACL's counts: {e}")))?;
            true
        }
        None => false,
    };
    let session = ::zenoh::open(config)
        .wait()
        .map_err(|e| setup(format!("opening the Zenoh session ({}): {e}", path.display())))?;
    Ok((session, access_control))
}

fn owned_key(topic: &str, key: String) -> Result<KeyExpr<'static>, BusError> {
    KeyExpr::try_from(key).map_err(|e| declare(topic, format!("key expression: {e}")))
}

/// Data key of a catalogue entry in `domain_id`.
///
/// # Errors
/// [`BusError::Declare`] if the type has no DDS name or hash.
pub fn topic_key(domain_id: u32, spec: &TopicSpec) -> Result<String, BusError> {
    let dds = spec.dds_type_name().map_err(|e| declare(&spec.name, e))?;
    let hash = spec.type_hash().map_err(|e| declare(&spec.name, e))?;
    Ok(data_key(domain_id, &spec.name, &dds, &hash))
}

/// Declares the node token and returns the identity its entities share.
fn node_identity(session: &Session, cfg: &BusConfig) -> NodeIdentity {
    NodeIdentity {
        domain_id: cfg.domain_id,
        session_id: session.zid().to_string(),
        node_id: 0,
        enclave: String::new(),
        namespace: cfg.namespace.clone(),
        node_name: cfg.node_name.clone(),
    }
}

fn declare_token(session: &Session, topic: &str, token: String) -> Result<LivelinessToken, BusError> {
    session
        .liveliness()
        .declare_token(token)
        .wait()
        .map_err(|e| declare(topic, format!("liveliness token: {e}")))
}

/// Token of one entity of the node, and the GID derived from it.
fn entity_token(
    node: &NodeIdentity,
    entity_id: u64,
    kind: EntityKind,
    spec: &TopicSpec,
) -> Result<(String, [u8; GID_LEN]), BusError> {
    let dds = spec.dds_type_name().map_err(|e| declare(&spec.name, e))?;
    let hash = spec.type_hash().map_err(|e| declare(&spec.name, e))?;
    let token = node.entity_token(entity_id, kind, &spec.name, &dds, &hash, &spec.qos);
    let gid = gid_from_token(&token);
    Ok((token, gid))
}

/// Heartbeat period of a TRANSIENT_LOCAL publisher (rmw_zenoh's
/// `SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD`).
const HEARTBEAT_PERIOD: Duration = Duration::from_millis(500);

/// A Zenoh publisher: plain, or advanced (with a publication cache) for TRANSIENT_LOCAL.
enum AnyPublisher {
    Plain(Publisher<'static>),
    Cached(AdvancedPublisher<'static>),
}

impl AnyPublisher {
    fn put(&self, payload: ZBytes, attachment: ZBytes) -> ::zenoh::Result<()> {
        match self {
            Self::Plain(p) => p.put(payload).attachment(attachment).wait(),
            Self::Cached(p) => p.put(payload).attachment(attachment).wait(),
        }
    }

    fn key_expr(&self) -> &KeyExpr<'static> {
        match self {
            Self::Plain(p) => p.key_expr(),
            Self::Cached(p) => p.key_expr(),
        }
    }
}

/// One declared publisher, owned by the worker.
struct Outlet {
    publisher: AnyPublisher,
    gid: [u8; GID_LEN],
    sequence_number: i64,
}

/// Work for the worker thread.
enum Job {
    /// Publish `cdr` on outlet `index` with source time `stamp_ns`.
    Put { index: usize, stamp_ns: i64, cdr: Vec<u8> },
    /// Reply to a service query.
    Reply { query: Query, attachment: Attachment, cdr: Vec<u8> },
}

/// A service request waiting for [`Transport::respond`].
struct Pending {
    query: Query,
    request: Option<Attachment>,
}

/// The twin's Zenoh transport (see the module documentation).
pub struct ZenohTransport {
    session: Session,
    /// The configuration has an access-control list: count its refusals at shutdown.
    access_control: bool,
    jobs: Option<SyncSender<Job>>,
    worker: Option<JoinHandle<()>>,
    /// Outlet index of each published topic, by ROS name.
    outlets: HashMap<String, usize>,
    counters: Arc<Counters>,
    incoming: InboxReceiver,
    pending: Arc<Mutex<HashMap<u64, Pending>>>,
    worker_error: Arc<Mutex<Option<String>>>,
    _subscriber: Option<Subscriber<()>>,
    _queryable: Option<Queryable<()>>,
    _tokens: Vec<LivelinessToken>,
}

impl ZenohTransport {
    /// Opens a Zenoh session from `zenoh_config` (JSON5) and declares the catalogue's
    /// publishers, the drive command subscriber, the SetDrive queryable and their liveliness
    /// tokens, in domain `cfg.domain_id` as node `cfg.node_name` in `cfg.namespace`.
    ///
    /// # Errors
    /// [`BusError::Setup`] for a missing, malformed or non-loopback configuration (see
    /// [`load_config`]) or a session that does not open; [`BusError::Declare`] naming the topic
    /// whose declaration failed.
    pub fn open(cfg: &BusConfig, zenoh_config: &Path, catalogue: &Catalogue) -> Result<Self, BusError> {
        if cfg.queue_depth == 0 {
            return Err(setup("queue_depth is 0: the outgoing buffer needs at least one slot"));
        }
        let (session, access_control) = open_session(zenoh_config)?;
        let node = node_identity(&session, cfg);
        let mut entities = NodeEntities {
            session: &session,
            node: &node,
            domain_id: cfg.domain_id,
            tokens: vec![declare_token(&session, &cfg.node_name, node.node_token())?],
            next_entity_id: 1,
        };
        let (outlets, worker_outlets) = entities.publishers(catalogue)?;

        let counters = Arc::new(Counters::default());
        // Commands wait here for the node's poll (131 072 by default; beyond, discarded and counted).
        let (incoming_tx, incoming) = inbox(cfg.queue_depth.saturating_mul(COMMAND_QUEUE_FACTOR));
        let subscriber = entities.command_subscriber(catalogue, &incoming_tx, &counters)?;
        let pending: Arc<Mutex<HashMap<u64, Pending>>> = Arc::default();
        let queryable =
            entities.service_queryable(catalogue, &incoming_tx, &counters, &pending, cfg.queue_depth)?;
        drop(incoming_tx);

        let worker = spawn_worker(cfg.queue_depth, worker_outlets, &counters)?;
        let tokens = entities.tokens;
        Ok(Self {
            session,
            access_control,
            jobs: Some(worker.jobs),
            worker: Some(worker.thread),
            outlets,
            counters,
            incoming,
            pending,
            worker_error: worker.error,
            _subscriber: subscriber,
            _queryable: queryable,
            _tokens: tokens,
        })
    }

    /// Adds what the access-control list refused to `commands_refused_unauthorised` and logs it
    /// by peer; a count that cannot be read is logged, never silently taken as zero.
    fn count_acl_refusals(&self) {
        match acl_stats::refused_by_acl(&self.session) {
            Ok(refusals) => {
                self.counters.commands_refused_unauthorised.fetch_add(refusals.total(), Ordering::Relaxed);
                for (peer, n) in &refusals.by_peer {
                    eprintln!("zenoh: the access-control list refused {n} messages from peer {peer}");
                }
            }
            Err(e) => eprintln!("WARNING: zenoh: what the access-control list refused is not counted: {e}"),
        }
    }

    /// The Zenoh session id (lowercase hex), the `<session_id>` of the liveliness tokens.
    pub fn session_id(&self) -> String {
        self.session.zid().to_string()
    }

    fn stopped(&self) -> Option<BusError> {
        let message = self.worker_error.lock().ok().and_then(|e| e.clone());
        message.map(|message| BusError::Stopped { transport: NAME, message })
    }
}

/// The node's entities as they are declared: the session, the node's identity, the liveliness
/// tokens declared so far and the id of the next entity (from 1, in declaration order).
struct NodeEntities<'a> {
    session: &'a Session,
    node: &'a NodeIdentity,
    domain_id: u32,
    tokens: Vec<LivelinessToken>,
    next_entity_id: u64,
}

impl NodeEntities<'_> {
    /// The data key of `spec` in this node's domain.
    fn key(&self, spec: &TopicSpec) -> Result<KeyExpr<'static>, BusError> {
        owned_key(&spec.name, topic_key(self.domain_id, spec)?)
    }

    /// Declares the liveliness token of the next entity (`kind`, on `spec`); returns its GID.
    fn announce(&mut self, kind: EntityKind, spec: &TopicSpec) -> Result<[u8; GID_LEN], BusError> {
        let entity_id = self.next_entity_id;
        self.next_entity_id += 1;
        let (token, gid) = entity_token(self.node, entity_id, kind, spec)?;
        self.tokens.push(declare_token(self.session, &spec.name, token)?);
        Ok(gid)
    }

    /// Declares one publisher per published topic of `catalogue`, each with its `MP` token;
    /// returns the outlet index of each topic (by ROS name) and the outlets.
    fn publishers(
        &mut self,
        catalogue: &Catalogue,
    ) -> Result<(HashMap<String, usize>, Vec<Outlet>), BusError> {
        let mut outlets = HashMap::new();
        let mut worker_outlets = Vec::new();
        for spec in catalogue.by_direction(Direction::Published) {
            let publisher = self.publisher(spec)?;
            let gid = self.announce(EntityKind::Publisher, spec)?;
            outlets.insert(spec.name.clone(), worker_outlets.len());
            worker_outlets.push(Outlet { publisher, gid, sequence_number: 0 });
        }
        Ok((outlets, worker_outlets))
    }

    /// Declares the publisher of `spec`: plain when VOLATILE, advanced (cache of `depth`
    /// samples, publisher detection, heartbeat) when TRANSIENT_LOCAL.
    fn publisher(&self, spec: &TopicSpec) -> Result<AnyPublisher, BusError> {
        let key = self.key(spec)?;
        let builder = self.session.declare_publisher(key).congestion_control(CongestionControl::Drop);
        match spec.qos.durability {
            Durability::Volatile => builder.wait().map(AnyPublisher::Plain),
            Durability::TransientLocal => builder
                .cache(CacheConfig::default().max_samples(spec.qos.depth().max(1) as usize))
                .sample_miss_detection(MissDetectionConfig::default().sporadic_heartbeat(HEARTBEAT_PERIOD))
                .publisher_detection()
                .wait()
                .map(AnyPublisher::Cached),
        }
        .map_err(|e| declare(&spec.name, format!("publisher: {e}")))
    }

    /// Declares the subscriber on the catalogue's (first) subscribed topic, the drive commands,
    /// with its `MS` token: each sample goes to `tx` as an [`Incoming::Message`].
    fn command_subscriber(
        &mut self,
        catalogue: &Catalogue,
        tx: &InboxSender,
        counters: &Arc<Counters>,
    ) -> Result<Option<Subscriber<()>>, BusError> {
        let Some(spec) = catalogue.by_direction(Direction::Subscribed).next() else { return Ok(None) };
        let key = self.key(spec)?;
        let topic = spec.name.clone();
        let tx = tx.clone();
        let c = Arc::clone(counters);
        let sub = self
            .session
            .declare_subscriber(key)
            .callback(move |sample| {
                c.received.fetch_add(1, Ordering::Relaxed);
                let message = Incoming::Message {
                    topic: topic.clone(),
                    cdr: sample.payload().to_bytes().into_owned(),
                    received_unix_ns: unix_now_ns(),
                };
                if tx.try_send(message).is_err() {
                    c.discarded.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| declare(&spec.name, format!("subscriber: {e}")))?;
        self.announce(EntityKind::Subscription, spec)?;
        Ok(Some(sub))
    }

    /// Declares the complete queryable on the catalogue's (first) service, SetDrive, with its
    /// `SS` token: each query waits in `pending` (at most `depth`) and goes to `tx` as an
    /// [`Incoming::Request`].
    fn service_queryable(
        &mut self,
        catalogue: &Catalogue,
        tx: &InboxSender,
        counters: &Arc<Counters>,
        pending: &Arc<Mutex<HashMap<u64, Pending>>>,
        depth: usize,
    ) -> Result<Option<Queryable<()>>, BusError> {
        let Some(spec) = catalogue.by_direction(Direction::Service).next() else { return Ok(None) };
        let key = self.key(spec)?;
        let requests = RequestQueue {
            service: spec.name.clone(),
            tx: tx.clone(),
            counters: Arc::clone(counters),
            waiting: Arc::clone(pending),
            depth,
            next_token: AtomicU64::new(1),
        };
        let q = self
            .session
            .declare_queryable(key)
            .complete(true)
            .callback(move |query| requests.accept(query))
            .wait()
            .map_err(|e| declare(&spec.name, format!("queryable: {e}")))?;
        self.announce(EntityKind::ServiceServer, spec)?;
        Ok(Some(q))
    }
}

/// What the service queryable's callback holds: where requests wait for
/// [`Transport::respond`] and where the node hears of them.
struct RequestQueue {
    service: String,
    tx: InboxSender,
    counters: Arc<Counters>,
    waiting: Arc<Mutex<HashMap<u64, Pending>>>,
    /// Most unanswered requests.
    depth: usize,
    next_token: AtomicU64,
}

impl RequestQueue {
    /// Keeps `query` under a new token and hands it to the node as an [`Incoming::Request`];
    /// counts it as discarded (and drops it, a failed call for the client) when either is full.
    fn accept(&self, query: Query) {
        let c = &self.counters;
        c.received.fetch_add(1, Ordering::Relaxed);
        let cdr = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let request = query.attachment().and_then(|a| Attachment::decode(&a.to_bytes()).ok());
        let token = self.next_token.fetch_add(1, Ordering::Relaxed);
        let Ok(mut map) = self.waiting.lock() else {
            c.discarded.fetch_add(1, Ordering::Relaxed);
            return;
        };
        if map.len() >= self.depth {
            // Too many unanswered requests: dropping the query ends it without a
            // reply, which the client sees as a failed call.
            c.discarded.fetch_add(1, Ordering::Relaxed);
            return;
        }
        map.insert(token, Pending { query, request });
        let message = Incoming::Request {
            service: self.service.clone(),
            cdr,
            token: ReplyToken(token),
            received_unix_ns: unix_now_ns(),
        };
        if self.tx.try_send(message).is_err() {
            map.remove(&token);
            c.discarded.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The `zenoh-publish` worker as started: its job queue, its thread and where it records its
/// first error.
struct PublishWorker {
    jobs: SyncSender<Job>,
    thread: JoinHandle<()>,
    error: Arc<Mutex<Option<String>>>,
}

/// Starts the `zenoh-publish` worker over `outlets` with a job queue of `queue_depth`.
fn spawn_worker(
    queue_depth: usize,
    outlets: Vec<Outlet>,
    counters: &Arc<Counters>,
) -> Result<PublishWorker, BusError> {
    let (jobs, job_rx) = mpsc::sync_channel::<Job>(queue_depth);
    let worker_error: Arc<Mutex<Option<String>>> = Arc::default();
    let worker = {
        let c = Arc::clone(counters);
        let err = Arc::clone(&worker_error);
        std::thread::Builder::new()
            .name("zenoh-publish".to_string())
            .spawn(move || run_worker(job_rx, outlets, &c, &err))
            .map_err(|e| setup(format!("spawning the zenoh-publish thread: {e}")))?
    };
    Ok(PublishWorker { jobs, thread: worker, error: worker_error })
}

/// The worker: drains the job queue onto the network until every sender is gone.
fn run_worker(
    jobs: Receiver<Job>,
    mut outlets: Vec<Outlet>,
    counters: &Counters,
    error: &Mutex<Option<String>>,
) {
    let record_error = |message: String| {
        if let Ok(mut e) = error.lock() {
            e.get_or_insert(message);
        }
    };
    while let Ok(job) = jobs.recv() {
        match job {
            Job::Put { index, stamp_ns, cdr } => {
                counters.release_outgoing(cdr.len());
                let Some(outlet) = outlets.get_mut(index) else { continue };
                outlet.sequence_number += 1;
                let attachment = Attachment {
                    sequence_number: outlet.sequence_number,
                    source_timestamp_ns: stamp_ns,
                    source_gid: outlet.gid,
                };
                let result =
                    outlet.publisher.put(ZBytes::from(cdr), ZBytes::from(attachment.encode().to_vec()));
                match result {
                    Ok(()) => counters.sent.fetch_add(1, Ordering::Relaxed),
                    Err(e) => {
                        record_error(format!("put on {}: {e}", outlet.publisher.key_expr()));
                        counters.dropped.fetch_add(1, Ordering::Relaxed)
                    }
                };
            }
            Job::Reply { query, attachment, cdr } => {
                let result = query
                    .reply(query.key_expr().clone(), ZBytes::from(cdr))
                    .attachment(ZBytes::from(attachment.encode().to_vec()))
                    .wait();
                if let Err(e) = result {
                    record_error(format!("reply on {}: {e}", query.key_expr()));
                }
            }
        }
    }
}

impl Transport for ZenohTransport {
    fn name(&self) -> &'static str {
        NAME
    }

    fn publish(&mut self, topic: &TopicSpec, stamp_ns: i64, cdr: &[u8]) -> Result<(), BusError> {
        let Some(&index) = self.outlets.get(&topic.name) else {
            return Err(declare(&topic.name, "not a published topic of this transport's catalogue"));
        };
        self.counters.offered.fetch_add(1, Ordering::Relaxed);
        let Some(jobs) = &self.jobs else {
            return Err(BusError::Stopped { transport: NAME, message: "shut down".into() });
        };
        if !self.counters.reserve_outgoing(cdr.len()) {
            return Ok(()); // the buffer's bytes are full: dropped and counted
        }
        match jobs.try_send(Job::Put { index, stamp_ns, cdr: cdr.to_vec() }) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => {
                self.counters.release_outgoing(cdr.len());
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => {
                self.counters.release_outgoing(cdr.len());
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                Err(self.stopped().unwrap_or(BusError::Stopped {
                    transport: NAME,
                    message: "the zenoh-publish thread has exited".into(),
                }))
            }
        }
    }

    fn poll(&mut self, into: &mut Vec<Incoming>) -> Result<(), BusError> {
        // The callbacks hold senders as long as the session lives: disconnection cannot happen here.
        while let Ok(Some(m)) = self.incoming.try_recv() {
            into.push(m);
        }
        Ok(())
    }

    fn respond(&mut self, token: ReplyToken, response_cdr: &[u8]) -> Result<(), BusError> {
        let pending = self
            .pending
            .lock()
            .ok()
            .and_then(|mut map| map.remove(&token.0))
            .ok_or(BusError::UnknownToken { transport: NAME, token: token.0 })?;
        let (sequence_number, source_gid) =
            pending.request.map_or((0, [0u8; GID_LEN]), |a| (a.sequence_number, a.source_gid));
        let attachment = Attachment { sequence_number, source_timestamp_ns: unix_now_ns(), source_gid };
        let Some(jobs) = &self.jobs else {
            return Err(BusError::Stopped { transport: NAME, message: "shut down".into() });
        };
        let job = Job::Reply { query: pending.query, attachment, cdr: response_cdr.to_vec() };
        match jobs.try_send(job) {
            Ok(()) => Ok(()),
            // The queue is full of messages: the reply is lost like a dropped message (the
            // client's call times out) and counted as one.
            Err(TrySendError::Full(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => Err(self.stopped().unwrap_or(BusError::Stopped {
                transport: NAME,
                message: "the zenoh-publish thread has exited".into(),
            })),
        }
    }

    fn stats(&self) -> TransportStats {
        self.counters.snapshot()
    }

    fn shutdown(&mut self, timeout: Duration) -> Result<TransportStats, BusError> {
        let deadline = Instant::now() + timeout;
        // Closing the queue lets the worker drain what is left, then exit.
        self.jobs = None;
        if let Some(worker) = self.worker.take() {
            while !worker.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(1));
            }
            if worker.is_finished() {
                let _ = worker.join();
            }
        }
        // Zenoh has no flush: what `put` accepted may still wait in the session's batches, and
        // closing the session at once discards it (a replay lost its last ~10 ms so). Stay up a
        // little, within the timeout, as the DDS transport does.
        std::thread::sleep(LINGER.min(deadline.saturating_duration_since(Instant::now())));
        if let Ok(mut map) = self.pending.lock() {
            map.clear();
        }
        self._subscriber = None;
        self._queryable = None;
        self._tokens.clear();
        if self.access_control {
            self.count_acl_refusals();
        }
        let _ = self.session.close().wait();
        Ok(self.counters.snapshot())
    }
}

/// Subscribes to every published topic of a catalogue (the `bridge record` side).
pub struct ZenohListener {
    session: Session,
    heard: Receiver<Heard>,
    discarded: Arc<AtomicU64>,
    _subscribers: Vec<Subscriber<()>>,
    _tokens: Vec<LivelinessToken>,
}

impl ZenohListener {
    /// Opens a Zenoh session from `zenoh_config` and subscribes to the data key of every
    /// published topic of `catalogue` in `cfg.domain_id`, announcing itself as node
    /// `cfg.node_name` with one `MS` token per subscription. Keeps at most `cfg.queue_depth`
    /// unread messages; beyond that it discards and counts them.
    ///
    /// # Errors
    /// As [`ZenohTransport::open`].
    pub fn open(cfg: &BusConfig, zenoh_config: &Path, catalogue: &Catalogue) -> Result<Self, BusError> {
        if cfg.queue_depth == 0 {
            return Err(setup("queue_depth is 0: the incoming buffer needs at least one slot"));
        }
        let (session, _) = open_session(zenoh_config)?;
        let node = node_identity(&session, cfg);
        let mut tokens = vec![declare_token(&session, &cfg.node_name, node.node_token())?];
        let (tx, heard) = mpsc::sync_channel::<Heard>(cfg.queue_depth);
        let discarded = Arc::new(AtomicU64::new(0));
        let mut subscribers = Vec::new();
        for (i, spec) in catalogue.by_direction(Direction::Published).enumerate() {
            let key = owned_key(&spec.name, topic_key(cfg.domain_id, spec)?)?;
            let topic = spec.name.clone();
            let ros_type = spec.ros_type.to_string();
            let tx = tx.clone();
            let d = Arc::clone(&discarded);
            let sub = session
                .declare_subscriber(key)
                .callback(move |sample| {
                    let source_ns = sample
                        .attachment()
                        .and_then(|a| Attachment::decode(&a.to_bytes()).ok())
                        .map(|a| a.source_timestamp_ns);
                    let heard = Heard {
                        topic: topic.clone(),
                        ros_type: ros_type.clone(),
                        cdr: sample.payload().to_bytes().into_owned(),
                        received_unix_ns: unix_now_ns(),
                        source_ns,
                    };
                    if tx.try_send(heard).is_err() {
                        d.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(|e| declare(&spec.name, format!("subscriber: {e}")))?;
            let (token, _) = entity_token(&node, i as u64 + 1, EntityKind::Subscription, spec)?;
            tokens.push(declare_token(&session, &spec.name, token)?);
            subscribers.push(sub);
        }
        drop(tx);
        Ok(Self { session, heard, discarded, _subscribers: subscribers, _tokens: tokens })
    }

    /// The Zenoh session id (lowercase hex).
    pub fn session_id(&self) -> String {
        self.session.zid().to_string()
    }
}

impl Listener for ZenohListener {
    fn name(&self) -> &'static str {
        NAME
    }

    fn recv(&mut self, into: &mut Vec<Heard>, timeout: Duration) -> Result<(), BusError> {
        match self.heard.recv_timeout(timeout) {
            Ok(first) => into.push(first),
            Err(RecvTimeoutError::Timeout) => return Ok(()),
            Err(RecvTimeoutError::Disconnected) => {
                return Err(BusError::Stopped { transport: NAME, message: "subscribers closed".into() })
            }
        }
        into.extend(self.heard.try_iter());
        Ok(())
    }

    fn discarded(&self) -> u64 {
        self.discarded.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::{access_control_summary, is_loopback_endpoint, load_config};

    #[test]
    fn the_shipped_tls_config_is_loopback_only_and_names_the_operator() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
        let tls = load_config(&dir.join("zenoh-peer-tls-loopback.json5")).unwrap();
        let summary = access_control_summary(&tls).unwrap();
        assert!(summary.contains("default deny"), "{summary}");
        assert!(summary.contains("operator (spacegrains-operator)"), "{summary}");
        let plain = load_config(&dir.join("zenoh-peer-loopback.json5")).unwrap();
        assert_eq!(access_control_summary(&plain), None);
    }

    #[test]
    fn loopback_endpoints_are_recognised() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/127.0.0.2:0",
            "tcp/[::1]:7447",
            "tcp/localhost:7447",
            "tcp/127.0.0.1:7447#iface=lo",
            "tls/127.0.0.1:7449",
            "tls/localhost:7449",
            "tls/[::1]:7449?so_sndbuf=65536",
        ] {
            assert!(is_loopback_endpoint(e), "{e}");
        }
        for e in [
            "tcp/[::]:0",
            "tcp/0.0.0.0:7447",
            "tcp/203.0.113.4:7447",
            "tcp/example.org:7447",
            "udp/224.0.0.224:7446",
            "tls/0.0.0.0:7449",
            "tls/192.0.2.7:7449",
            "garbage",
        ] {
            assert!(!is_loopback_endpoint(e), "{e}");
        }
    }
}
