//! Command authority and interfaces of the DDS transport (issue 20; docs/network-safety.md,
//! decision 0014), each test inside its own private network namespace:
//!
//! - with an allow-list ([`BusConfig::dds_allowed_senders`]), the DriveCommands of the allowed
//!   participant reach the node and those of another participant never do: they are counted
//!   (`commands_refused_unauthorised`) and the transport hands nothing of them over;
//! - on the loopback (the default [`BusConfig::dds_networks`]), the participant joins the SPDP
//!   multicast group on `lo` (the test namespace has only a loopback, by the project's network
//!   rule, so no second interface is tried), and binds its sockets to the loopback and the
//!   SPDP group only, never `0.0.0.0` (the patched RustDDS in vendor/rustdds).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

use bridge::bus::{BusConfig, Incoming, ParticipantId, Transport};
use bridge::dds::DdsTransport;
use msgs::catalogue::Catalogue;
use msgs::spacegrains_msgs::{DriveCommand, SetDriveRequest, SetDriveResponse};
use ros2_client::dds::{Client, Context, Node, Publisher, ServiceMapping};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, ServiceTypeName};
use rustdds::RTPSEntity;
use serde::{Deserialize, Serialize};
use testkit::netns;

/// A DriveCommand as a ros2-client message (the serde layout of `msgs`' type is its CDR).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct WireCommand(DriveCommand);
impl ros2_client::Message for WireCommand {}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct WireRequest(SetDriveRequest);
impl ros2_client::Message for WireRequest {}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct WireResponse(SetDriveResponse);
impl ros2_client::Message for WireResponse {}

/// A publisher on the twin's drive command topic and a client of its SetDrive service.
struct Commander {
    _node: Node,
    commands: Publisher<WireCommand>,
    service: Client<WireRequest, WireResponse>,
}

fn participant(networks: Option<&[IpAddr]>) -> Context {
    let mut builder = rustdds::DomainParticipantBuilder::new(0);
    if let Some(nets) = networks {
        builder = builder.with_only_networks(nets.iter().copied());
    }
    Context::from_domain_participant(builder.build().unwrap()).unwrap()
}

fn prefix(ctx: &Context) -> ParticipantId {
    ParticipantId::of_writer(&ctx.domain_participant().guid().to_bytes()).unwrap()
}

/// A node of `ctx` with a publisher on the twin's drive command topic and a SetDrive client
/// (the catalogue's QoS, the default `enhanced` service mapping).
fn commander(ctx: &Context, name: &str) -> Commander {
    let mut node = ctx
        .new_node(
            NodeName::new("/spacegrains", name).unwrap(),
            NodeOptions::new().enable_rosout(false).start_parameter_services(false),
        )
        .unwrap();
    let qos = ros2_client::QosProfile {
        reliability: ros2_client::qos::Reliability::Reliable {
            when_full: ros2_client::qos::WhenFull::Wait(Duration::from_millis(50)),
        },
        history: ros2_client::qos::History::KeepLast { depth: 100 },
        ..ros2_client::QosProfile::default()
    };
    let topic = node
        .create_topic(
            &Name::parse("/spacegrains/drive/command").unwrap(),
            MessageTypeName::new("spacegrains_msgs", "DriveCommand"),
            &qos,
        )
        .unwrap();
    let commands = node.create_publisher::<WireCommand>(&topic, Some(qos.clone())).unwrap();
    let service = node
        .create_client::<WireRequest, WireResponse>(
            ServiceMapping::Enhanced,
            &Name::parse("/spacegrains/drive/set").unwrap(),
            &ServiceTypeName::new("spacegrains_msgs", "SetDrive"),
            qos.clone(),
            qos,
        )
        .unwrap();
    Commander { _node: node, commands, service }
}

fn command(id: u32) -> WireCommand {
    WireCommand(DriveCommand {
        id,
        piston: 2,
        amplitude_m: 0.001,
        frequency_hz: 20.0,
        ..DriveCommand::default()
    })
}

#[test]
fn commands_of_a_participant_not_allowed_never_reach_the_node() {
    netns::run("commands_of_a_participant_not_allowed_never_reach_the_node", || {}, authority_body);
}

fn authority_body() {
    const ALLOWED_ID: u32 = 11;
    const OTHER_ID: u32 = 22;
    let lo = [IpAddr::V4(Ipv4Addr::LOCALHOST)];
    let (allowed_ctx, other_ctx) = (participant(Some(&lo)), participant(Some(&lo)));
    let cfg = BusConfig {
        dds_allowed_senders: Some(vec![prefix(&allowed_ctx)]),
        ..BusConfig::for_node("spacegrains_twin", "/spacegrains")
    };
    let mut transport = DdsTransport::open(&cfg, &Catalogue::default()).unwrap();
    let allowed = commander(&allowed_ctx, "operator");
    let other = commander(&other_ctx, "stranger");

    let (mut ids, mut request_ids) = (Vec::new(), Vec::new());
    let mut incoming = Vec::new();
    let start = Instant::now();
    let (mut sent_allowed, mut sent_other) = (0u64, 0u64);
    // Until both senders have been heard a few times (discovery takes a second or two).
    while start.elapsed() < Duration::from_secs(30) {
        for (who, id, sent) in
            [(&allowed, ALLOWED_ID, &mut sent_allowed), (&other, OTHER_ID, &mut sent_other)]
        {
            if who.commands.publish(command(id)).is_ok() {
                *sent += 1;
            }
            let request = SetDriveRequest { id, piston: 1, ..SetDriveRequest::default() };
            if who.service.send_request(WireRequest(request)).is_ok() {
                *sent += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
        transport.poll(&mut incoming).unwrap();
        for m in incoming.drain(..) {
            match m {
                Incoming::Message { cdr, .. } => ids.push(msgs::decode_cdr::<DriveCommand>(&cdr).unwrap().id),
                Incoming::Request { cdr, token, .. } => {
                    let id = msgs::decode_cdr::<SetDriveRequest>(&cdr).unwrap().id;
                    request_ids.push(id);
                    let response = SetDriveResponse { id, accepted: true, ..SetDriveResponse::default() };
                    transport.respond(token, &msgs::encode_cdr(&response).unwrap()).unwrap();
                }
            }
        }
        let refused = transport.stats().commands_refused_unauthorised;
        if ids.len() >= 5 && request_ids.len() >= 5 && refused >= 10 {
            break;
        }
    }
    let stats = transport.shutdown(Duration::from_secs(2)).unwrap();
    eprintln!(
        "sent {sent_allowed} allowed, {sent_other} other; polled {} commands, {} requests; {stats:?}",
        ids.len(),
        request_ids.len()
    );
    assert!(ids.len() >= 5, "the allowed participant's commands did not reach the node: {stats:?}");
    assert!(request_ids.len() >= 5, "the allowed participant's requests did not reach the node: {stats:?}");
    assert!(ids.iter().chain(&request_ids).all(|id| *id == ALLOWED_ID), "{ids:?} {request_ids:?}");
    assert!(stats.commands_refused_unauthorised >= 10, "{stats:?}");
    let polled = (ids.len() + request_ids.len()) as u64;
    assert_eq!(stats.received, polled + stats.commands_refused_unauthorised, "{stats:?}");
    assert_eq!(stats.discarded, 0, "{stats:?}");
}

/// Interfaces that joined the SPDP multicast group 239.255.0.1 in this network namespace
/// (`/proc/net/igmp`: a device line, then its groups as little-endian hex).
fn interfaces_in_spdp_group() -> Vec<String> {
    let spdp = u32::from_le_bytes([239, 255, 0, 1]);
    let text = std::fs::read_to_string("/proc/net/igmp").unwrap();
    let mut device = String::new();
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        if line.starts_with('\t') {
            let group = line.split_whitespace().next().and_then(|g| u32::from_str_radix(g, 16).ok());
            if group == Some(spdp) && !out.contains(&device) {
                out.push(device.clone());
            }
        } else if let Some(name) = line.split_whitespace().nth(1) {
            device = name.to_string();
        }
    }
    out
}

/// The local address of every UDP socket of this network namespace (`/proc/net/udp`: the
/// address as little-endian hex, then the port).
fn udp_bind_addresses() -> Vec<Ipv4Addr> {
    let text = std::fs::read_to_string("/proc/net/udp").unwrap();
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let local = line.split_whitespace().nth(1).unwrap();
        let hex = local.split(':').next().unwrap();
        out.push(Ipv4Addr::from(u32::from_str_radix(hex, 16).unwrap().to_le_bytes()));
    }
    out
}

#[test]
fn on_the_loopback_the_participant_joins_multicast_on_lo() {
    netns::run("on_the_loopback_the_participant_joins_multicast_on_lo", || {}, loopback_body);
}

/// The default networks are the loopback's, and the participant restricted to them still
/// joins discovery there (a wrong restriction, e.g. to an address no interface has, joins
/// nothing). The project's network rule allows test namespaces only a loopback, so that a
/// second interface is left out is shown by the configuration, not by a second interface.
fn loopback_body() {
    let cfg = BusConfig::for_node("spacegrains_twin", "/spacegrains");
    assert_eq!(cfg.dds_networks, [IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    let mut transport = DdsTransport::open(&cfg, &Catalogue::default()).unwrap();
    let joined = interfaces_in_spdp_group();
    assert_eq!(joined, ["lo"], "the loopback-only participant joined 239.255.0.1 on {joined:?}");
    let bound = udp_bind_addresses();
    println!("UDP sockets of the loopback participant: {bound:?}");
    assert!(bound.len() >= 5, "the participant's sockets: {bound:?}");
    let allowed = [Ipv4Addr::LOCALHOST, Ipv4Addr::new(239, 255, 0, 1)];
    let stray: Vec<_> = bound.iter().filter(|a| !allowed.contains(a)).collect();
    assert!(
        stray.is_empty(),
        "sockets bound outside the loopback and the SPDP group: {stray:?} of {bound:?}"
    );
    transport.shutdown(Duration::from_secs(2)).unwrap();
}
