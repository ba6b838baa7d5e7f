//! `sim_node run --rerun-save`: the quick-start protocol's live views land in an `.rrd` file that
//! the pinned `rerun` CLI verifies, with the entity paths of docs/ICD.md, and they hold the same
//! data as a replay of the run's own MCAP recording (one code path for live and replay; checked
//! with `rerun rrd optimize` and `rerun rrd compare --unordered`). Needs the `rerun` feature
//! (scripts/test.sh builds with it) and Python 3.
#![cfg(feature = "rerun")]
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use bridge::replay::{self, ReplayOptions};
use bridge::rerun_sink::{RerunLogger, RerunOptions, RerunTarget};
use msgs::catalogue::Catalogue;
use testkit::repo_root;

/// `./.venv/bin/rerun` (PyPI rerun-sdk, pinned), installing the Python tools once if needed.
fn rerun_cli() -> PathBuf {
    testkit::venv_tool("rerun", &["--version"])
}

fn rrd(args: &[&str], files: &[&Path]) -> (bool, String) {
    let out = Command::new(rerun_cli()).arg("rrd").args(args).args(files).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

#[test]
fn quick_start_live_rrd_verifies_and_matches_its_replay() {
    let dir = testkit::temp_dir!("live");
    let live = dir.join("live.rrd");
    let out = Command::new(env!("CARGO_BIN_EXE_sim_node"))
        .arg("run")
        .arg(repo_root().join("recordings/protocols/quick-start.toml"))
        .arg("--out")
        .arg(&dir)
        .args(["--until", "0.1", "--rerun-save"])
        .arg(&live)
        .current_dir(repo_root())
        .output()
        .unwrap();
    // The short run fails the protocol's checks (exit 1); anything else is an error.
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "sim_node run: {:?}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    let (ok, text) = rrd(&["verify"], &[&live]);
    assert!(ok, "rerun rrd verify {}:\n{text}", live.display());
    let (ok, printed) = rrd(&["print", "-v"], &[&live]);
    assert!(ok, "rerun rrd print: {printed}");
    for entity in [
        "/cell/grains",
        "/cell/walls",
        "/cell/pistons/bottom",
        "/cell/pistons/top",
        "/camera/a",
        "/camera/b",
        "/sensors/piston/bottom/accel",
        "/sensors/wall/bottom/force",
        "/drive/frequency",
        "/science/ks",
        "/log/commands",
        "/log/protocol",
    ] {
        assert!(printed.contains(entity), "{entity} not in the live .rrd:\n{printed}");
    }

    // Replay the run's own recording into a second file: the same data.
    let mcap = dir.join("quick-start.mcap");
    let replayed = dir.join("replay.rrd");
    let bytes = replay::load(&mcap).unwrap();
    let mut logger = RerunLogger::new(
        &RerunTarget::Save(replayed.clone()),
        &Catalogue::default(),
        RerunOptions::default(),
    )
    .unwrap();
    replay::replay(&mcap, &bytes, &ReplayOptions { rate: None, ..Default::default() }, &mut [&mut logger])
        .unwrap();
    drop(logger);
    let (ok, text) = rrd(&["verify"], &[&replayed]);
    assert!(ok, "rerun rrd verify (replay): {text}");
    // The SDK batches rows into chunks by wall time, so a slow live run and a fast replay chunk
    // the same rows differently: compact both (`rrd optimize`) and compare the data, unordered.
    let compact = |input: &Path, name: &str| {
        let output = dir.join(name);
        let out = Command::new(rerun_cli()).args(["rrd", "optimize"]).arg(input).output().unwrap();
        assert!(out.status.success(), "rerun rrd optimize: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::write(&output, out.stdout).unwrap();
        output
    };
    let (live_c, replayed_c) = (compact(&live, "live-compact.rrd"), compact(&replayed, "replay-compact.rrd"));
    let (same, diff) = rrd(&["compare", "--unordered"], &[&live_c, &replayed_c]);
    assert!(same, "live and replayed .rrd differ:\n{}", &diff[..diff.len().min(4000)]);
}
