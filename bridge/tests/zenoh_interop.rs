//! The Zenoh transport against an independent client: PyPI `eclipse-zenoh` with `rosbags`'
//! CDR codec (scripts/oracles/zenoh_interop.py), inside a private loopback-only network namespace.
//!
//! Twin → Python: Imu, WrenchStamped, Image and Clock messages (encoded with msgs::encode_cdr)
//! arrive on their rmw_zenoh keys and on `**`, decode with rosbags to the values sent, carry
//! the 33-byte attachment (consecutive sequence numbers, the source time given to publish, a
//! constant GID); a late-joining advanced subscriber (rmw_zenoh's TRANSIENT_LOCAL subscription)
//! gets the one DriveState published before it existed, from the publication cache; the
//! liveliness tokens of the node, its publishers, subscription and service
//! are there, in rmw_zenoh's format.
//! Python → twin: a DriveCommand put on the command key comes out of `poll` with the fields
//! sent; a SetDrive query comes out as a request, and `respond` reaches the Python querier
//! (response fields, echoed sequence number and client GID).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod zenoh_support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use bridge::bus::{BusConfig, Incoming, Transport};
use bridge::rmw_zenoh::qos_keyexpr;
use bridge::zenoh::{topic_key, ZenohTransport};
use msgs::builtin_interfaces::Time;
use msgs::catalogue::{Camera, Catalogue, Piston, TopicKey, Wall};
use msgs::geometry_msgs::{Vector3, Wrench, WrenchStamped};
use msgs::rosgraph_msgs::Clock;
use msgs::sensor_msgs::{Image, Imu};
use msgs::spacegrains_msgs::{DriveCommand, DriveState, SetDriveRequest, SetDriveResponse};
use msgs::std_msgs::Header;
use msgs::{decode_cdr, encode_cdr};
use serde_json::json;
use testkit::{netns, repo_root, venv_python};
use zenoh_support::ZENOH_IMPORTS;

const ACCEL_Z_M_S2: f64 = 3.25;
const FORCE_Z_N: f64 = -0.125;
const IMAGE_W: u32 = 32;
const IMAGE_H: u32 = 8;

fn header(stamp_ns: i64, frame: &str) -> Header {
    Header { stamp: Time::from_nanos(stamp_ns), frame_id: frame.to_string() }
}

#[test]
fn python_zenoh_client_sees_the_twin_and_commands_it() {
    netns::run(
        "python_zenoh_client_sees_the_twin_and_commands_it",
        || {
            venv_python(ZENOH_IMPORTS);
        },
        interop_body,
    );
}

fn interop_body() {
    let python = venv_python(ZENOH_IMPORTS);
    let catalogue = Catalogue::default();
    let cfg = BusConfig { queue_depth: 256, ..BusConfig::for_node("spacegrains_twin", "/spacegrains") };
    // The shipped example: peer on tcp/127.0.0.1:7448 (its router endpoint 7447 has no router
    // here; the session retries it in the background).
    let config = repo_root().join("config/zenoh-peer-loopback.json5");
    let mut transport = ZenohTransport::open(&cfg, &config, &catalogue).unwrap();
    let zid = transport.session_id();

    // One message on the latched topic before any subscriber exists: only the publication
    // cache can hand it to the late joiner.
    let drive_state = catalogue.get(TopicKey::DriveState).unwrap().clone();
    let latched_stamp_ns = 123_000_000;
    let state_msg = DriveState {
        header: header(latched_stamp_ns, "cell"),
        frequency_hz: 31.5,
        last_command_id: 77,
        ..DriveState::default()
    };
    transport.publish(&drive_state, latched_stamp_ns, &encode_cdr(&state_msg).unwrap()).unwrap();
    std::thread::sleep(Duration::from_millis(300));

    let accel = catalogue.get(TopicKey::PistonAccel(Piston::Bottom)).unwrap().clone();
    let force = catalogue.get(TopicKey::WallForce(Wall::Top)).unwrap().clone();
    let image = catalogue.get(TopicKey::CameraImage(Camera::A)).unwrap().clone();
    let clock = catalogue.get(TopicKey::Clock).unwrap().clone();
    let command = catalogue.get(TopicKey::DriveCommand).unwrap().clone();
    let service = catalogue.get(TopicKey::DriveSet).unwrap().clone();

    let stamps_ns: Vec<i64> = (1..=4000).map(|i| i * 1_000_000).collect();
    let pixels: Vec<u8> = (0..IMAGE_W * IMAGE_H).map(|i| (i * 7 % 251) as u8).collect();
    let key = |spec| topic_key(0, spec).unwrap();
    let token = |id: u64, kind: &str, spec: &msgs::catalogue::TopicSpec| {
        format!(
            "@ros2_lv/0/{zid}/0/{id}/{kind}/%/%spacegrains/spacegrains_twin/{}/{}/{}/{}",
            spec.name.replace('/', "%"),
            spec.dds_type_name().unwrap(),
            spec.type_hash().unwrap(),
            qos_keyexpr(&spec.qos)
        )
    };
    // Entity ids: the node is 0, then the published topics in catalogue order, then the
    // subscription, then the service server.
    let published: Vec<_> = catalogue.by_direction(msgs::catalogue::Direction::Published).collect();
    let id_of = |name: &str| published.iter().position(|s| s.name == name).unwrap() as u64 + 1;
    let n_pub = published.len() as u64;
    let drive_cmd = DriveCommand {
        id: 7,
        piston: 2,
        amplitude_m: 0.004,
        frequency_hz: 30.0,
        phase_rad: 0.5,
        ramp_s: 0.25,
    };
    let set_req = SetDriveRequest {
        id: 9,
        piston: 1,
        amplitude_m: 0.002,
        frequency_hz: 25.0,
        phase_rad: 0.0,
        ramp_s: 0.0,
    };
    let set_resp = SetDriveResponse {
        id: 9,
        accepted: true,
        reason: "accepted by the zenoh interop test".into(),
        effective_time: Time { sec: 12, nanosec: 345 },
    };
    let srv_text = msgs::definition_text(msgs::spacegrains_msgs::SET_DRIVE_SERVICE).unwrap();
    let (req_text, resp_text) = srv_text.split_once("\n---\n").unwrap();
    let spec = json!({
        "endpoint": "tcp/127.0.0.1:7448",
        "domain_id": 0,
        "timeout_s": 30,
        "definitions": {
            "spacegrains_msgs/msg/DriveCommand": msgs::definition_text("spacegrains_msgs/msg/DriveCommand").unwrap(),
            "spacegrains_msgs/srv/SetDrive_Request": req_text,
            "spacegrains_msgs/srv/SetDrive_Response": resp_text,
            "spacegrains_msgs/msg/DriveState": msgs::definition_text("spacegrains_msgs/msg/DriveState").unwrap(),
        },
        "latched": {"name": drive_state.name, "key": key(&drive_state), "ros_type": drive_state.ros_type,
                    "stamp_ns": latched_stamp_ns, "fields": {"frequency_hz": 31.5, "last_command_id": 77}},
        "topics": [
            {"name": accel.name, "key": key(&accel), "ros_type": accel.ros_type, "stamps_ns": stamps_ns, "stamp_field": "header.stamp",
             "fields": {"linear_acceleration.z": ACCEL_Z_M_S2, "header.frame_id": "piston_bottom",
                        "orientation_covariance": [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}},
            {"name": force.name, "key": key(&force), "ros_type": force.ros_type, "stamps_ns": stamps_ns, "stamp_field": "header.stamp",
             "fields": {"wrench.force.z": FORCE_Z_N, "header.frame_id": "wall_top"}},
            {"name": image.name, "key": key(&image), "ros_type": image.ros_type, "stamps_ns": stamps_ns, "stamp_field": "header.stamp",
             "fields": {"width": IMAGE_W, "height": IMAGE_H, "encoding": "mono8", "step": IMAGE_W, "data": pixels}},
            {"name": clock.name, "key": key(&clock), "ros_type": clock.ros_type, "stamps_ns": stamps_ns, "stamp_field": "clock",
             "fields": {}},
        ],
        "tokens": [
            format!("@ros2_lv/0/{zid}/0/0/NN/%/%spacegrains/spacegrains_twin"),
            token(id_of(&accel.name), "MP", &accel),
            token(id_of(&image.name), "MP", &image),
            token(id_of(&clock.name), "MP", &clock),
            token(n_pub + 1, "MS", &command),
            token(n_pub + 2, "SS", &service),
        ],
        "command": {"key": key(&command), "fields": {
            "id": drive_cmd.id, "piston": drive_cmd.piston, "amplitude_m": drive_cmd.amplitude_m,
            "frequency_hz": drive_cmd.frequency_hz, "phase_rad": drive_cmd.phase_rad, "ramp_s": drive_cmd.ramp_s}},
        "service": {"key": key(&service), "timeout_s": 15.0,
            "request": {"id": set_req.id, "piston": set_req.piston, "amplitude_m": set_req.amplitude_m,
                        "frequency_hz": set_req.frequency_hz, "phase_rad": set_req.phase_rad, "ramp_s": set_req.ramp_s},
            "response": {"id": set_resp.id, "accepted": set_resp.accepted, "reason": set_resp.reason,
                         "effective_time": {"sec": 12, "nanosec": 345}}},
    });
    let spec_path = zenoh_support::write_config("interop-spec", "").with_extension("json");
    std::fs::write(&spec_path, serde_json::to_vec_pretty(&spec).unwrap()).unwrap();

    let mut child = Command::new(python)
        .arg(testkit::oracle("zenoh_interop.py"))
        .arg(&spec_path)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let (line_tx, lines) = mpsc::channel::<String>();
    let stdout = child.stdout.take().unwrap();
    std::thread::Builder::new()
        .name("python-stdout".into())
        .spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = line_tx.send(line);
            }
        })
        .unwrap();
    let ready = lines.recv_timeout(Duration::from_secs(60)).expect("zenoh_interop.py did not print READY");
    assert_eq!(ready, "READY");

    let mut commands = Vec::new();
    let mut requests = Vec::new();
    let mut incoming = Vec::new();
    let mut result = None;
    let start = Instant::now();
    let mut i = 0usize;
    while start.elapsed() < Duration::from_secs(90) {
        let stamp = stamps_ns[i % stamps_ns.len()];
        i += 1;
        let imu = Imu {
            header: header(stamp, "piston_bottom"),
            orientation_covariance: [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            linear_acceleration: Vector3 { x: 0.0, y: 0.0, z: ACCEL_Z_M_S2 },
            ..Imu::default()
        };
        let wrench = WrenchStamped {
            header: header(stamp, "wall_top"),
            wrench: Wrench { force: Vector3 { x: 0.0, y: 0.0, z: FORCE_Z_N }, ..Wrench::default() },
        };
        let frame = Image {
            header: header(stamp, "camera_a"),
            height: IMAGE_H,
            width: IMAGE_W,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: IMAGE_W,
            data: pixels.clone(),
        };
        let tick = Clock { clock: Time::from_nanos(stamp) };
        transport.publish(&accel, stamp, &encode_cdr(&imu).unwrap()).unwrap();
        transport.publish(&force, stamp, &encode_cdr(&wrench).unwrap()).unwrap();
        transport.publish(&image, stamp, &encode_cdr(&frame).unwrap()).unwrap();
        transport.publish(&clock, stamp, &encode_cdr(&tick).unwrap()).unwrap();

        transport.poll(&mut incoming).unwrap();
        for item in incoming.drain(..) {
            match item {
                Incoming::Message { topic, cdr, .. } => {
                    assert_eq!(topic, command.name);
                    commands.push(decode_cdr::<DriveCommand>(&cdr).unwrap());
                }
                Incoming::Request { service: name, cdr, token, .. } => {
                    assert_eq!(name, service.name);
                    let req = decode_cdr::<SetDriveRequest>(&cdr).unwrap();
                    requests.push(req);
                    transport.respond(token, &encode_cdr(&set_resp).unwrap()).unwrap();
                    // A token is good for one response only.
                    assert!(transport.respond(token, &encode_cdr(&set_resp).unwrap()).is_err());
                }
            }
        }
        match lines.try_recv() {
            Ok(line) if line.starts_with("RESULT ") => {
                result = Some(serde_json::from_str::<serde_json::Value>(&line["RESULT ".len()..]).unwrap());
                break;
            }
            Ok(line) => eprintln!("python: {line}"),
            Err(_) => {
                if child.try_wait().unwrap().is_some() && lines.try_recv().is_err() {
                    break;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = child.wait().unwrap();
    let result = result.expect("zenoh_interop.py printed no RESULT within 90 s");
    eprintln!("{}", serde_json::to_string_pretty(&result).unwrap());
    let failures = result["failures"].as_array().unwrap();
    assert!(failures.is_empty(), "Python side failures: {failures:#?}");
    assert!(status.success(), "zenoh_interop.py exited with {status}");
    assert!(!commands.is_empty(), "no DriveCommand reached the twin");
    assert!(commands.iter().all(|c| *c == drive_cmd), "{commands:?}");
    assert_eq!(requests, vec![set_req]);
    assert_eq!(result["service_replies"], 1);

    let stats = transport.shutdown(Duration::from_secs(5)).unwrap();
    eprintln!("stats: {stats:?}");
    assert_eq!(stats.offered, stats.sent + stats.dropped);
    assert!(stats.received > commands.len() as u64, "{stats:?}");
}
