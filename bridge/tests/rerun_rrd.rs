//! Rerun: replaying each reference recording into an `.rrd` file gives a file that the pinned
//! `rerun` CLI (PyPI rerun-sdk, in ./.venv) verifies, with the entity paths of docs/ICD.md.
//! Needs the `rerun` feature (scripts/test.sh builds with it) and Python 3 (the test runs
//! scripts/setup-python.sh if ./.venv has no `rerun`).
#![cfg(feature = "rerun")]
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use bridge::replay::{self, ReplayOptions};
use bridge::rerun_sink::{RerunLogger, RerunOptions, RerunTarget, ENTITY_PATHS};
use msgs::catalogue::Catalogue;
use testkit::repo_root;

/// `./.venv/bin/rerun`, installing the pinned Python tools once if it is missing.
fn rerun_cli() -> PathBuf {
    let cli = testkit::venv_tool("rerun", &["--version"]);
    let version = Command::new(&cli).arg("--version").output().unwrap();
    let version = String::from_utf8_lossy(&version.stdout);
    assert!(version.contains("0.36.3"), "the rerun CLI is not the pinned 0.36.3: {version}");
    cli
}

/// Runs `rerun rrd verify` and `rerun rrd print -v` on `rrd`; returns what print printed.
pub fn verify_and_print(rrd: &Path) -> String {
    let cli = rerun_cli();
    let verify = Command::new(&cli).args(["rrd", "verify"]).arg(rrd).output().unwrap();
    assert!(
        verify.status.success(),
        "rerun rrd verify {} failed:\n{}{}",
        rrd.display(),
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );
    let print = Command::new(&cli).args(["rrd", "print", "-v"]).arg(rrd).output().unwrap();
    assert!(print.status.success(), "rerun rrd print: {}", String::from_utf8_lossy(&print.stderr));
    String::from_utf8_lossy(&print.stdout).into_owned() + &String::from_utf8_lossy(&print.stderr)
}

/// Entity paths that a twin recording (grains on, cameras on) must show.
pub const EXPECTED: &[&str] = &[
    "/cell/grains",
    "/cell/walls",
    "/cell/pistons/bottom",
    "/cell/pistons/top",
    "/sensors/piston/bottom/accel",
    "/sensors/piston/top/position",
    "/sensors/wall/bottom/force",
    "/drive/frequency",
    "/science/ks",
    "/log/protocol",
];

#[test]
fn reference_recordings_replay_into_verified_rrd_files() {
    let tmp = testkit::temp_dir!("reference");
    for entry in std::fs::read_dir(repo_root().join("recordings/reference")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "mcap") {
            continue;
        }
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let rrd = tmp.join(format!("{name}.rrd"));
        let bytes = replay::load(&path).unwrap();
        let mut logger =
            RerunLogger::new(&RerunTarget::Save(rrd.clone()), &Catalogue::default(), RerunOptions::default())
                .unwrap();
        let options = ReplayOptions { rate: None, ..Default::default() };
        replay::replay(&path, &bytes, &options, &mut [&mut logger]).unwrap();
        let logged = logger.logged.clone();
        drop(logger); // closes the file
        if name == "parabolic-flight-31" {
            // The 31-parabola flight records no grains and no cameras (a rehearsal of the
            // timeline at 10 Hz): its file still verifies, with the protocol's log.
            assert!(!logged.contains_key("/spacegrains/cell/grains"), "{name}: {logged:?}");
            let printed = verify_and_print(&rrd);
            assert!(
                printed.contains("/log/protocol"),
                "{name}: /log/protocol not in `rerun rrd print -v`:\n{printed}"
            );
            continue;
        }
        assert!(logged.contains_key("/spacegrains/cell/grains"), "{name}: {logged:?}");
        let printed = verify_and_print(&rrd);
        for entity in EXPECTED {
            assert!(printed.contains(entity), "{name}: {entity} not in `rerun rrd print -v`:\n{printed}");
        }
        if name == "quick-start" {
            for entity in ["/camera/a", "/camera/b", "/log/commands"] {
                assert!(printed.contains(entity), "{name}: {entity} missing:\n{printed}");
            }
        }
        for (entity, _) in ENTITY_PATHS {
            assert!(entity.starts_with('/'), "{entity}");
        }
    }
}
