//! DDS Security on the twin's command path (issue 20; decision 0014, docs/network-safety.md),
//! feature `dds-security`, inside a private network namespace (127.0.0.1 only).
//!
//! A keystore from `scripts/make-dds-security.sh` (identity CA, permissions CA, enclaves
//! `twin`, `operator`, `observer`, and `rogue/observer`: the observer's genuine identity with
//! permissions to publish the commands signed by another permissions CA). The twin's transport
//! opens with the enclave `twin`; four independent Fast DDS 2.9 participants
//! (`scripts/oracles/fastdds_secure/`, Debian's libfastrtps with its builtin plugins) try to
//! publish DriveCommands, each with its own id:
//!
//! - the operator (may publish the commands and SetDrive requests): its writers match the
//!   twin's reader and service after the PKI-DH handshake, and its commands and requests reach
//!   the transport (one participant with both writers);
//! - the observer (may only subscribe): Fast DDS refuses it the writer, and nothing of it
//!   reaches the twin;
//! - the rogue observer (permissions signed by the wrong CA): the twin rejects the participant
//!   (counted in `commands_refused_unauthorised`), nothing of it reaches the twin;
//! - a plain participant without DDS Security: nothing of it reaches the twin.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bridge::bus::{BusConfig, Incoming, Transport};
use bridge::dds::DdsTransport;
use msgs::catalogue::Catalogue;
use msgs::spacegrains_msgs::{DriveCommand, SetDriveRequest};
use testkit::netns;

const OPERATOR_ID: u32 = 11;
const OBSERVER_ID: u32 = 22;
const ROGUE_ID: u32 = 33;
const PLAIN_ID: u32 = 44;
/// Commands each peer writes, 50 ms apart.
const COUNT: u32 = 40;

/// The peer's binary, in cargo's per-target temp dir (built outside the namespace).
fn peer_binary() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("fastdds_secure")
}

/// Builds the Fast DDS peer (installing libfastrtps-dev when missing: needs the host's network).
fn build_peer() {
    let status = Command::new("sh")
        .arg(testkit::script("oracles/fastdds_secure/build.sh"))
        .arg(peer_binary())
        .status()
        .expect("running scripts/oracles/fastdds_secure/build.sh");
    assert!(status.success(), "building the Fast DDS peer: {status}");
}

fn peer(enclave: &str, id: u32, what: &str) -> Child {
    Command::new(peer_binary())
        .args([enclave, &COUNT.to_string(), &id.to_string(), "15", what])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the Fast DDS peer")
}

#[test]
fn only_the_operators_secure_commands_reach_the_twin() {
    netns::run("only_the_operators_secure_commands_reach_the_twin", build_peer, security_body);
}

fn security_body() {
    let dir = testkit::temp_dir!("dds-security");
    let keystore = dir.join("keystore");
    let status = Command::new("sh")
        .arg(testkit::script("make-dds-security.sh"))
        .arg(&keystore)
        .status()
        .expect("running scripts/make-dds-security.sh (needs openssl)");
    assert!(status.success(), "make-dds-security.sh: {status}");
    let enclave = |e: &str| keystore.join(e).to_str().unwrap().to_string();

    let cfg = BusConfig {
        dds_security: Some(keystore.join("enclaves/twin")),
        ..BusConfig::for_node("spacegrains_twin", "/spacegrains")
    };
    let mut transport = DdsTransport::open(&cfg, &Catalogue::default()).unwrap();
    let peers = [
        ("operator", peer(&enclave("enclaves/operator"), OPERATOR_ID, "both")),
        ("observer", peer(&enclave("enclaves/observer"), OBSERVER_ID, "command")),
        ("rogue", peer(&enclave("rogue/observer"), ROGUE_ID, "command")),
        ("plain", peer("--plain", PLAIN_ID, "command")),
    ];

    let (mut ids, mut request_ids) = (Vec::new(), Vec::new());
    let mut incoming = Vec::new();
    let start = Instant::now();
    let mut running: Vec<_> = peers.into_iter().map(|(name, child)| (name, Some(child))).collect();
    let mut outputs = Vec::new();
    while start.elapsed() < Duration::from_secs(60) && running.iter().any(|(_, c)| c.is_some()) {
        std::thread::sleep(Duration::from_millis(50));
        transport.poll(&mut incoming).unwrap();
        for m in incoming.drain(..) {
            take(m, &mut ids, &mut request_ids);
        }
        for (name, slot) in &mut running {
            let done = slot.as_mut().is_some_and(|c| c.try_wait().unwrap().is_some());
            if done {
                let out = slot.take().unwrap().wait_with_output().unwrap();
                outputs.push((
                    *name,
                    out.status.code(),
                    String::from_utf8_lossy(&out.stdout).into_owned(),
                    String::from_utf8_lossy(&out.stderr).into_owned(),
                ));
            }
        }
    }
    for (_, slot) in &mut running {
        if let Some(mut c) = slot.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
    // The last commands, and the last status events (read every 100 ms).
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
        transport.poll(&mut incoming).unwrap();
        for m in incoming.drain(..) {
            take(m, &mut ids, &mut request_ids);
        }
    }
    let stats = transport.shutdown(Duration::from_secs(2)).unwrap();
    for (name, code, stdout, stderr) in &outputs {
        eprintln!("--- {name}: exit {code:?}\n{stdout}{}", last_lines(stderr, 12));
    }
    let count = |id| ids.iter().filter(|i| **i == id).count();
    eprintln!(
        "received: operator {} (and {} requests), observer {}, rogue {}, plain {}; {stats:?}",
        count(OPERATOR_ID),
        request_ids.len(),
        count(OBSERVER_ID),
        count(ROGUE_ID),
        count(PLAIN_ID)
    );
    let output =
        |who: &str| outputs.iter().find(|o| o.0 == who).unwrap_or_else(|| panic!("{who} never ended"));

    let (_, code, stdout, _) = output("operator");
    assert_eq!(*code, Some(0), "the operator's peer failed: {stdout}");
    assert!(stdout.contains("matched 2"), "the operator's writers never both matched the twin: {stdout}");
    assert!(count(OPERATOR_ID) >= 5, "the operator's commands did not reach the twin: {ids:?} {stats:?}");

    assert!(request_ids.len() >= 5, "the operator's requests did not reach the twin: {stats:?}");
    assert!(request_ids.iter().all(|id| *id == OPERATOR_ID), "{request_ids:?}");

    let (_, code, stdout, _) = output("observer");
    assert_eq!(*code, Some(3), "the observer was given a writer on the command topic: {stdout}");

    let (_, code, stdout, _) = output("rogue");
    assert_eq!(*code, Some(0), "the rogue peer failed: {stdout}");
    assert!(stdout.contains("matched 0"), "the rogue observer's writer matched the twin: {stdout}");

    let (_, code, stdout, _) = output("plain");
    assert_eq!(*code, Some(0), "the plain peer failed: {stdout}");
    assert!(stdout.contains("matched 0"), "the plain participant's writer matched the twin: {stdout}");

    assert!(ids.iter().all(|id| *id == OPERATOR_ID), "commands of others reached the twin: {ids:?}");
    // The rogue observer (rejected in the handshake: its permissions fail) and the plain
    // participant (rejected at first sight: no security), each once.
    assert_eq!(
        stats.commands_refused_unauthorised, 2,
        "the rogue and the plain participants are not both counted as refused: {stats:?}"
    );
    assert_eq!(stats.received, (ids.len() + request_ids.len()) as u64, "{stats:?}");
}

/// A DriveCommand's id into `ids`, a SetDrive request's into `request_ids` (not answered).
fn take(m: Incoming, ids: &mut Vec<u32>, request_ids: &mut Vec<u32>) {
    match m {
        Incoming::Message { cdr, .. } => ids.push(msgs::decode_cdr::<DriveCommand>(&cdr).unwrap().id),
        Incoming::Request { cdr, .. } => {
            request_ids.push(msgs::decode_cdr::<SetDriveRequest>(&cdr).unwrap().id)
        }
    }
}

fn last_lines(text: &str, n: usize) -> String {
    let lines: Vec<_> = text.lines().collect();
    let tail = &lines[lines.len().saturating_sub(n)..];
    tail.iter().map(|l| format!("{l}\n")).collect()
}

/// An enclave without its files is refused before any socket is opened, naming the file
/// (RustDDS's own error does not say which).
#[test]
fn an_incomplete_enclave_is_refused_by_name() {
    let dir = testkit::temp_dir!("dds-security-empty");
    std::fs::write(dir.join("cert.pem"), "").unwrap();
    let cfg = BusConfig {
        dds_security: Some(dir.path().to_path_buf()),
        ..BusConfig::for_node("spacegrains_twin", "/spacegrains")
    };
    let err = DdsTransport::open(&cfg, &Catalogue::default()).unwrap_err().to_string();
    assert!(err.contains("SPACEGRAINS_DDS_SECURITY") && err.contains("identity_ca.cert.pem"), "{err}");
}
