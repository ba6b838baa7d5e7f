//! `bridge replay` refuses bad arguments with a message naming them, before it opens any bus
//! (none of these runs reaches the network) and without writing an output file.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

const BRIDGE: &str = env!("CARGO_BIN_EXE_bridge");

fn reference() -> PathBuf {
    testkit::repo_root().join("recordings/reference/quick-start.mcap")
}

/// Runs `bridge replay <args>`; returns stderr after checking that it failed cleanly.
fn refused(args: &[&str]) -> String {
    let out = Command::new(BRIDGE).arg("replay").args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    // 2: a bad argument (clap's code and the bridge's); never 101, a panic.
    assert!(matches!(out.status.code(), Some(1 | 2)), "{args:?}: {:?} {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    stderr
}

#[test]
fn bad_replay_arguments_are_named() {
    let rec = reference();
    let rec = rec.to_str().unwrap();
    let out_dir = testkit::temp_dir!("replay");
    let out = out_dir.join("never.mcap");
    let out_s = out.to_str().unwrap();
    for (args, names) in [
        (vec![rec, "--to-mcap", out_s, "--settle-s", "61"], "--settle-s"),
        (vec![rec, "--to-mcap", out_s, "--settle-s=-1"], "--settle-s"),
        (vec![rec, "--to-mcap", out_s, "--bus-wait-s", "NaN"], "--bus-wait-s"),
        (vec![rec, "--to-mcap", out_s, "--bus-wait-s", "601"], "--bus-wait-s"),
        (vec![rec, "--to-mcap", out_s, "--rate", "0"], "rate"),
        (vec![rec, "--to-mcap", out_s, "--rate", "1", "--fast"], "--fast"),
        (vec![rec], "nothing to replay into"),
        (vec![rec, "--to-mcap", out_s, "--loop"], "--loop"),
        (vec!["/nonexistent/run.mcap", "--to-mcap", out_s], "/nonexistent/run.mcap"),
    ] {
        let stderr = refused(&args);
        assert!(stderr.contains(names), "{args:?}: the message does not name {names:?}: {stderr}");
    }
    assert!(!out.exists(), "a refused replay wrote {}", out.display());
}
