//! Zenoh configuration handling (clear errors, never a panic, loopback only), the transport →
//! listener path with the shipped client config, and the twin's inputs as a plain Zenoh session
//! sees them (bounded incoming buffer, malformed payloads handed over, queries without an
//! attachment served), each test inside its own private loopback-only network namespace.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod zenoh_support;

use std::path::Path;
use std::time::{Duration, Instant};

use bridge::bus::{BusConfig, BusError, Heard, Listener, Transport};
use bridge::zenoh::{ZenohListener, ZenohTransport};
use msgs::builtin_interfaces::Time;
use msgs::catalogue::{Catalogue, Piston, TopicKey};
use msgs::rosgraph_msgs::Clock;
use msgs::{decode_cdr, encode_cdr};
use testkit::{netns, repo_root};
use zenoh_support::{peer_config, write_config};

fn bus() -> BusConfig {
    BusConfig { queue_depth: 64, ..BusConfig::for_node("spacegrains_twin", "/spacegrains") }
}

/// The setup error of opening a transport (and a listener) with `path`.
fn setup_error(path: &Path) -> String {
    let catalogue = Catalogue::default();
    let err = match ZenohTransport::open(&bus(), path, &catalogue) {
        Ok(_) => panic!("{} was accepted", path.display()),
        Err(e) => e,
    };
    assert!(matches!(err, BusError::Setup { transport: "zenoh", .. }), "{err:?}");
    let listener_err = match ZenohListener::open(&bus(), path, &catalogue) {
        Ok(_) => panic!("{} was accepted by the listener", path.display()),
        Err(e) => e,
    };
    assert_eq!(listener_err.to_string(), err.to_string());
    err.to_string()
}

#[test]
fn bad_config_files_give_clear_errors() {
    netns::run(
        "bad_config_files_give_clear_errors",
        || {},
        || {
            let missing = Path::new("/nonexistent/zenoh.json5");
            let e = setup_error(missing);
            assert!(e.contains("/nonexistent/zenoh.json5") && e.contains("no such file"), "{e}");

            let malformed = write_config("malformed", "{ mode: \"peer\", listen: { endpoints: [ }");
            let e = setup_error(&malformed);
            assert!(e.contains("malformed.json5"), "{e}");

            let bad_mode =
                write_config("bad-mode", "{ mode: \"banana\", scouting: { multicast: { enabled: false } } }");
            let e = setup_error(&bad_mode);
            assert!(e.contains("bad-mode.json5"), "{e}");

            // Zenoh's defaults: multicast scouting on and a peer listening on tcp/[::]:0.
            let defaults = write_config("defaults", "{ mode: \"peer\" }");
            let e = setup_error(&defaults);
            assert!(e.contains("scouting/multicast/enabled"), "{e}");
            assert!(e.contains("tcp/[::]:0"), "{e}");

            let wide = write_config(
                "wide",
                "{ mode: \"peer\", listen: { endpoints: [\"tcp/0.0.0.0:7447\"] }, \
             scouting: { multicast: { enabled: false } } }",
            );
            let e = setup_error(&wide);
            assert!(e.contains("listen/endpoints") && e.contains("tcp/0.0.0.0:7447"), "{e}");
            assert!(!e.contains("multicast"), "{e}");

            let remote = write_config(
                "remote",
                "{ mode: \"client\", connect: { endpoints: [\"tcp/192.0.2.1:7447\"] }, \
             scouting: { multicast: { enabled: false } } }",
            );
            let e = setup_error(&remote);
            assert!(e.contains("connect/endpoints") && e.contains("192.0.2.1"), "{e}");

            // A good config with an unusable buffer size.
            let good = peer_config("good", 7450, &[]);
            let catalogue = Catalogue::default();
            let zero = BusConfig { queue_depth: 0, ..bus() };
            let e = ZenohTransport::open(&zero, &good, &catalogue).err().unwrap().to_string();
            assert!(e.contains("queue_depth"), "{e}");
        },
    );
}

#[test]
fn client_config_without_router_fails_clearly() {
    netns::run(
        "client_config_without_router_fails_clearly",
        || {},
        || {
            let path = repo_root().join("config/zenoh-client-loopback.json5");
            let err = ZenohTransport::open(&bus(), &path, &Catalogue::default())
                .err()
                .expect("opened without a router");
            let text = err.to_string();
            assert!(
                text.contains("opening the Zenoh session") && text.contains("zenoh-client-loopback.json5"),
                "{text}"
            );
        },
    );
}

#[test]
fn listener_hears_the_transport_through_the_client_config() {
    netns::run(
        "listener_hears_the_transport_through_the_client_config",
        || {},
        || {
            let catalogue = Catalogue::default();
            // The listener plays the router's part: a peer on 127.0.0.1:7447, where the shipped
            // client config connects.
            let listener_cfg = peer_config("listener", 7447, &[]);
            let mut listener = ZenohListener::open(
                &BusConfig { node_name: "recorder".into(), ..bus() },
                &listener_cfg,
                &catalogue,
            )
            .unwrap();
            let client = repo_root().join("config/zenoh-client-loopback.json5");
            let mut transport = ZenohTransport::open(&bus(), &client, &catalogue).unwrap();

            let clock = catalogue.get(TopicKey::Clock).unwrap().clone();
            let state = catalogue.get(TopicKey::PistonState(Piston::Top)).unwrap().clone();
            let state_cdr = encode_cdr(&msgs::spacegrains_msgs::PistonState::default()).unwrap();
            let mut heard: Vec<Heard> = Vec::new();
            let start = Instant::now();
            let mut stamp_ns = 0i64;
            while start.elapsed() < Duration::from_secs(20) {
                stamp_ns += 1_000_000;
                let tick = encode_cdr(&Clock { clock: Time::from_nanos(stamp_ns) }).unwrap();
                transport.publish(&clock, stamp_ns, &tick).unwrap();
                transport.publish(&state, stamp_ns, &state_cdr).unwrap();
                listener.recv(&mut heard, Duration::from_millis(10)).unwrap();
                let clocks = heard.iter().filter(|h| h.topic == "/clock").count();
                let states = heard.iter().filter(|h| h.topic == state.name).count();
                if clocks >= 5 && states >= 5 {
                    break;
                }
            }
            let clocks: Vec<&Heard> = heard.iter().filter(|h| h.topic == "/clock").collect();
            assert!(clocks.len() >= 5, "heard {} /clock messages", clocks.len());
            for h in &clocks {
                assert_eq!(h.ros_type, "rosgraph_msgs/msg/Clock");
                let tick: Clock = decode_cdr(&h.cdr).unwrap();
                let t_ns = i64::from(tick.clock.sec) * 1_000_000_000 + i64::from(tick.clock.nanosec);
                // The attachment's source time is the stamp given to publish.
                assert_eq!(h.source_ns, Some(t_ns));
                assert!(h.received_unix_ns > 1_600_000_000_000_000_000);
            }
            let states: Vec<&Heard> = heard.iter().filter(|h| h.topic == state.name).collect();
            assert!(states.len() >= 5);
            assert!(states
                .iter()
                .all(|h| h.cdr == state_cdr && h.ros_type == "spacegrains_msgs/msg/PistonState"));
            assert_eq!(listener.discarded(), 0);
            // The drive command topic is the twin's input, not something the listener records.
            assert!(heard.iter().all(|h| h.ros_type != "spacegrains_msgs/msg/DriveCommand"));
            let stats = transport.shutdown(Duration::from_secs(2)).unwrap();
            assert_eq!(stats.offered, stats.sent + stats.dropped);
            // After shutdown the transport refuses to publish, with an error rather than a panic.
            assert!(transport.publish(&clock, 0, &state_cdr).is_err());
        },
    );
}

#[test]
fn incoming_buffer_is_bounded_and_plain_zenoh_clients_are_served() {
    netns::run(
        "incoming_buffer_is_bounded_and_plain_zenoh_clients_are_served",
        || {},
        || {
            use bridge::bus::Incoming;
            use bridge::zenoh::topic_key;
            use msgs::spacegrains_msgs::{DriveCommand, SetDriveRequest, SetDriveResponse};
            use zenoh::Wait;

            let catalogue = Catalogue::default();
            let cfg = BusConfig { queue_depth: 4, ..bus() };
            let mut transport =
                ZenohTransport::open(&cfg, &peer_config("twin", 7452, &[]), &catalogue).unwrap();
            // A plain Zenoh session (no rmw_zenoh attachment on anything it sends).
            let raw = zenoh::open(zenoh::Config::from_file(peer_config("raw", 7453, &[7452])).unwrap())
                .wait()
                .unwrap();
            let command_key = topic_key(0, catalogue.get(TopicKey::DriveCommand).unwrap()).unwrap();
            let set_key = topic_key(0, catalogue.get(TopicKey::DriveSet).unwrap()).unwrap();
            let command = |id| encode_cdr(&DriveCommand { id, ..DriveCommand::default() }).unwrap();

            // Until the twin's subscription has reached the plain session.
            let start = Instant::now();
            while transport.stats().received == 0 {
                raw.put(&command_key, command(1)).wait().unwrap();
                std::thread::sleep(Duration::from_millis(20));
                assert!(start.elapsed() < Duration::from_secs(20), "the command subscription never matched");
            }
            std::thread::sleep(Duration::from_millis(200));
            let mut got = Vec::new();
            transport.poll(&mut got).unwrap();
            got.clear();
            let before = transport.stats();

            // 150 commands while the node does not poll: 32 x queue_depth = 128 are kept (the
            // first), 22 discarded.
            let kept = 4 * bridge::bus::COMMAND_QUEUE_FACTOR as u32;
            for id in 100..250 {
                raw.put(&command_key, command(id)).wait().unwrap();
            }
            let start = Instant::now();
            while transport.stats().received < before.received + 150 {
                std::thread::sleep(Duration::from_millis(10));
                assert!(start.elapsed() < Duration::from_secs(20), "{:?}", transport.stats());
            }
            transport.poll(&mut got).unwrap();
            let ids: Vec<u32> = got
                .iter()
                .map(|m| match m {
                    Incoming::Message { cdr, .. } => decode_cdr::<DriveCommand>(cdr).unwrap().id,
                    other => panic!("{other:?}"),
                })
                .collect();
            assert_eq!(ids, (100..100 + kept).collect::<Vec<_>>());
            assert_eq!(transport.stats().discarded - before.discarded, 150 - u64::from(kept));

            // A malformed payload is handed over as it came: rejecting it is the node's job.
            raw.put(&command_key, vec![1u8, 2, 3]).wait().unwrap();
            got.clear();
            let start = Instant::now();
            while got.is_empty() && start.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(10));
                transport.poll(&mut got).unwrap();
            }
            assert!(matches!(&got[..], [Incoming::Message { cdr, .. }] if cdr == &[1, 2, 3]), "{got:?}");

            // A query without attachment is served; the reply's attachment then has sequence 0
            // and a zero GID.
            let request = encode_cdr(&SetDriveRequest { id: 5, ..SetDriveRequest::default() }).unwrap();
            let replies = raw.get(&set_key).payload(request.clone()).wait().unwrap();
            got.clear();
            let start = Instant::now();
            while got.is_empty() && start.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(10));
                transport.poll(&mut got).unwrap();
            }
            let [Incoming::Request { cdr, token, .. }] = &got[..] else { panic!("{got:?}") };
            assert_eq!(cdr, &request);
            let response = SetDriveResponse {
                id: 5,
                accepted: false,
                reason: "test".into(),
                ..SetDriveResponse::default()
            };
            transport.respond(*token, &encode_cdr(&response).unwrap()).unwrap();
            let reply = replies.recv_timeout(Duration::from_secs(10)).unwrap().expect("no reply");
            let sample = reply.result().unwrap();
            assert_eq!(decode_cdr::<SetDriveResponse>(&sample.payload().to_bytes()).unwrap(), response);
            let attachment =
                bridge::rmw_zenoh::Attachment::decode(&sample.attachment().unwrap().to_bytes()).unwrap();
            assert_eq!((attachment.sequence_number, attachment.source_gid), (0, [0u8; 16]));
            assert!(attachment.source_timestamp_ns > 1_600_000_000_000_000_000);
            transport.shutdown(Duration::from_secs(2)).unwrap();
        },
    );
}
