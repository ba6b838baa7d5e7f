//! Zenoh configuration handling (clear errors, never a panic, loopback only) and the
//! transport → listener path with the shipped client config, each test inside its own private
//! loopback-only network namespace.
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
use zenoh_support::{in_private_netns, peer_config, repo_root, write_config};

fn bus() -> BusConfig {
    BusConfig {
        domain_id: 0,
        node_name: "spacegrains_twin".into(),
        namespace: "/spacegrains".into(),
        queue_depth: 64,
    }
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
    in_private_netns(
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
    in_private_netns(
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
    in_private_netns(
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
