//! Command authority over Zenoh (issue 20; docs/zenoh.md, "Command authority"; decision 0014):
//! the twin's transport opened with the shipped `config/zenoh-peer-tls-loopback.json5` (mutual
//! TLS on tls/127.0.0.1, an access-control list), its certificates made fresh by
//! `scripts/make-test-certs.sh` in a temporary directory, against PyPI `eclipse-zenoh` clients
//! (scripts/oracles/zenoh_auth.py) inside a private loopback-only network namespace:
//!
//! - the operator (the CA's certificate with the authorised common name) watches the telemetry,
//!   and its DriveCommands and its SetDrive query reach the twin, the query is answered;
//! - an observer (same CA, another name) watches the telemetry, but none of its commands and
//!   no query reaches the twin (Zenoh's ACL drops them inside the twin's session), no reply;
//!   the twin counts them from its session's metrics (`commands_refused_unauthorised`, 11);
//! - a rogue (the authorised name, signed by another CA), a client without any certificate and
//!   a plain TCP client get no session at all.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod zenoh_support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use bridge::bus::{BusConfig, Incoming, Transport};
use bridge::zenoh::{topic_key, ZenohTransport};
use msgs::builtin_interfaces::Time;
use msgs::catalogue::{Catalogue, TopicKey};
use msgs::rosgraph_msgs::Clock;
use msgs::spacegrains_msgs::{DriveCommand, SetDriveRequest, SetDriveResponse};
use msgs::{decode_cdr, encode_cdr};
use serde_json::{json, Value};
use testkit::{netns, repo_root, venv_python};

/// The twin's TLS endpoint in the shipped configuration.
const ENDPOINT: &str = "tls/127.0.0.1:7449";
const OPERATOR_ID: u32 = 1001;
const OBSERVER_ID: u32 = 2002;
const ROGUE_ID: u32 = 3003;
const ANONYMOUS_ID: u32 = 4004;
const PLAIN_TCP_ID: u32 = 5005;

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The shipped TLS configuration with its `certs/` paths pointing into `certs`.
fn shipped_config_with(certs: &Path, into: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo_root().join("config/zenoh-peer-tls-loopback.json5")).unwrap();
    assert!(text.contains("\"certs/ca.crt\""), "the shipped config no longer names certs/ca.crt");
    let text = text.replace("\"certs/", &format!("\"{}/", certs.display()));
    let path = into.join("zenoh-peer-tls-loopback.json5");
    std::fs::write(&path, text).unwrap();
    path
}

fn identity(name: &str, certs: &Path, cert: Option<&str>, id: u32) -> Value {
    let pem = |file: String| Value::String(certs.join(file).display().to_string());
    let command =
        DriveCommand { id, piston: 2, amplitude_m: 0.001, frequency_hz: 20.0, ..DriveCommand::default() };
    let request = SetDriveRequest { id, piston: 1, ..SetDriveRequest::default() };
    json!({
        "name": name,
        "ca": pem("ca.crt".into()),
        "cert": cert.map_or(Value::Null, |c| pem(format!("{c}.crt"))),
        "key": cert.map_or(Value::Null, |c| pem(format!("{c}.key"))),
        "command_hex": hex(&encode_cdr(&command).unwrap()),
        "request_hex": hex(&encode_cdr(&request).unwrap()),
    })
}

#[test]
fn only_the_operator_certificate_commands_the_twin() {
    netns::run(
        "only_the_operator_certificate_commands_the_twin",
        || {
            venv_python("zenoh");
        },
        auth_body,
    );
}

fn auth_body() {
    let python = venv_python("zenoh");
    let dir = testkit::temp_dir!("zenoh-auth");
    let certs = dir.join("certs");
    let status = Command::new("sh")
        .arg(testkit::script("make-test-certs.sh"))
        .arg(&certs)
        .status()
        .expect("running scripts/make-test-certs.sh (needs openssl)");
    assert!(status.success(), "make-test-certs.sh: {status}");

    let catalogue = Catalogue::default();
    let cfg = BusConfig::for_node("spacegrains_twin", "/spacegrains");
    let mut transport = ZenohTransport::open(&cfg, &shipped_config_with(&certs, &dir), &catalogue).unwrap();
    let clock = catalogue.get(TopicKey::Clock).unwrap().clone();
    let command_key = topic_key(0, catalogue.get(TopicKey::DriveCommand).unwrap()).unwrap();
    let set_key = topic_key(0, catalogue.get(TopicKey::DriveSet).unwrap()).unwrap();

    let mut plain_tcp = identity("plain_tcp", &certs, None, PLAIN_TCP_ID);
    plain_tcp["endpoint"] = json!("tcp/127.0.0.1:7449");
    let spec = json!({
        "endpoint": ENDPOINT,
        "telemetry_s": 10,
        "query_timeout_s": 2,
        "command_key": command_key,
        "set_key": set_key,
        "identities": [
            identity("operator", &certs, Some("operator"), OPERATOR_ID),
            identity("observer", &certs, Some("observer"), OBSERVER_ID),
            identity("rogue", &certs, Some("rogue"), ROGUE_ID),
            identity("anonymous", &certs, None, ANONYMOUS_ID),
            plain_tcp,
        ],
    });
    let spec_path = dir.join("spec.json");
    std::fs::write(&spec_path, serde_json::to_vec_pretty(&spec).unwrap()).unwrap();
    let mut child = Command::new(python)
        .arg(testkit::oracle("zenoh_auth.py"))
        .arg(&spec_path)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let (line_tx, lines) = mpsc::channel::<String>();
    let stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = line_tx.send(line);
        }
    });

    // The twin's side: telemetry every 10 ms; every command and request that reaches it is
    // kept, every request answered.
    let mut commands = Vec::new();
    let mut requests = Vec::new();
    let mut incoming = Vec::new();
    let mut result = None;
    let start = Instant::now();
    let mut stamp_ns = 0i64;
    while start.elapsed() < Duration::from_secs(90) && result.is_none() {
        stamp_ns += 10_000_000;
        let tick = encode_cdr(&Clock { clock: Time::from_nanos(stamp_ns) }).unwrap();
        transport.publish(&clock, stamp_ns, &tick).unwrap();
        transport.poll(&mut incoming).unwrap();
        for item in incoming.drain(..) {
            match item {
                Incoming::Message { cdr, .. } => commands.push(decode_cdr::<DriveCommand>(&cdr).unwrap().id),
                Incoming::Request { cdr, token, .. } => {
                    let id = decode_cdr::<SetDriveRequest>(&cdr).unwrap().id;
                    requests.push(id);
                    let response = SetDriveResponse { id, accepted: true, ..SetDriveResponse::default() };
                    transport.respond(token, &encode_cdr(&response).unwrap()).unwrap();
                }
            }
        }
        match lines.try_recv() {
            Ok(line) => match line.strip_prefix("RESULT ") {
                Some(json) => result = Some(serde_json::from_str::<Value>(json).unwrap()),
                None => eprintln!("python: {line}"),
            },
            Err(_) if child.try_wait().unwrap().is_some() => break,
            Err(_) => {}
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(child.wait().unwrap().success());
    let result = result.expect("zenoh_auth.py printed no RESULT within 90 s");
    eprintln!("{}", serde_json::to_string_pretty(&result).unwrap());
    let stats = transport.shutdown(Duration::from_secs(2)).unwrap();
    eprintln!("twin: commands {commands:?}, requests {requests:?}, {stats:?}");

    let operator = &result["operator"];
    assert_eq!(operator["connected"], true, "{operator}");
    assert!(operator["telemetry"].as_u64().unwrap() > 0, "the operator saw no telemetry: {operator}");
    assert!(commands.contains(&OPERATOR_ID), "no command of the operator reached the twin: {commands:?}");
    assert_eq!(requests, [OPERATOR_ID], "the twin's requests");
    assert_eq!(operator["replies"], 1, "{operator}");

    let observer = &result["observer"];
    assert_eq!(observer["connected"], true, "{observer}");
    assert!(observer["telemetry"].as_u64().unwrap() > 0, "the observer saw no telemetry: {observer}");
    assert_eq!(observer["puts"], 10, "{observer}");
    assert_eq!(observer["replies"], 0, "the observer's query was answered: {observer}");

    for name in ["rogue", "anonymous", "plain_tcp"] {
        assert_eq!(result[name]["connected"], false, "{name} got a session: {}", result[name]);
    }
    // Only the operator's commands reached the twin: nothing of anybody else was received.
    assert!(commands.iter().all(|id| *id == OPERATOR_ID), "{commands:?}");
    assert_eq!(stats.received, commands.len() as u64 + 1, "{stats:?}");
    // The observer's ten puts and its query were refused inside Zenoh, and counted from the
    // session's metrics (the peers without a session sent nothing that could be refused).
    assert_eq!(stats.commands_refused_unauthorised, 11, "{stats:?}");
}
