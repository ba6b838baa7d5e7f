//! The independent Python oracles of `scripts/oracles/`, which the crates' end-to-end tests run
//! against the twin (inside the network namespace, where a broken import shows up late and
//! far from its cause): each loads with its shared module `oracle_common.py`, and that module's
//! pieces do what the oracles rely on. No network is opened here.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

/// Everything the oracles import, between them.
const IMPORTS: &str =
    "cyclonedds.domain, zenoh, zenoh.ext, rosbags.typesys, mcap.reader, mcap_ros2.decoder, \
                       tmtccmd, spacepackets, space_packet_parser";
const ORACLES: &[&str] = &[
    "oracle_common",
    "check_mcap",
    "dds_interop",
    "zenoh_interop",
    "zenoh_twin",
    "replay_receiver",
    "pus_ground",
    "pus_xtce",
];

/// Runs SCRIPT as `python SCRIPT --help` does.
const HELP: &str = r#"
import runpy
sys.argv = [SCRIPT, "--help"]
try:
    runpy.run_path(SCRIPT, run_name="__main__")
except SystemExit as e:
    assert e.code == 0, e.code
"#;

/// Runs `code` with the venv's Python, `scripts/oracles/` first on `sys.path` (as for a script
/// run from there); returns stdout, after checking that it succeeded.
fn python(code: &str) -> String {
    let oracles = testkit::script("oracles");
    let out = Command::new(testkit::venv_python(IMPORTS))
        .arg("-c")
        .arg(format!("import sys\nsys.path.insert(0, {:?})\n{code}", path_str(&oracles)))
        .current_dir(testkit::repo_root())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{code}\n{stdout}{}", String::from_utf8_lossy(&out.stderr));
    stdout
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn every_oracle_loads_with_the_shared_module() {
    for name in ORACLES {
        assert!(testkit::oracle(&format!("{name}.py")).is_file());
        python(&format!("import {name}"));
    }
    // The command-line oracles parse their arguments.
    for name in ["check_mcap", "dds_interop", "zenoh_twin", "replay_receiver", "pus_ground", "pus_xtce"] {
        let script = format!("{:?}", path_str(&testkit::oracle(&format!("{name}.py"))));
        let out = python(&HELP.replace("SCRIPT", &script));
        assert!(out.contains("usage:"), "{name}: {out}");
    }
}

#[test]
fn the_shared_module_plans_the_flood_and_speaks_rmw_zenoh() {
    let out = python(
        r#"
import math, oracle_common as oc
assert oc.ROOT == sys.path[0].rsplit("/scripts/", 1)[0], (oc.ROOT, sys.path[0])
# The flood: every tenth command bad, the five kinds in turn, each naming its field.
commands, expect, kind = oc.flood_plan(100, 0.005)
assert len(commands) == 100 and [c["id"] for c in commands] == list(range(100000, 100100))
bad = [i for i, field in expect.items() if field is not None]
assert bad == [100000 + k for k in range(9, 100, 10)], bad
assert [kind[i] for i in bad[:5]] == [k[0] for k in oc.flood_bad_kinds(0.005)]
assert expect[100009] == "amplitude_m" and expect[100029] == "piston" and expect[100049] == "ramp_s"
valid = commands[0]
assert valid["amplitude_m"] == 0.005 and math.isnan(valid["phase_rad"]) and valid["ramp_s"] == 0.0
# The rmw_zenoh attachment, both ways.
gid = bytes(range(16))
a = oc.decode_attachment(oc.encode_attachment(7, gid, 123))
assert a == {"sequence_number": 7, "source_timestamp_ns": 123, "gid": gid.hex()}, a
assert oc.decode_attachment(None) is None and "invalid" in oc.decode_attachment(b"\x00")
# spacegrains_msgs from the .msg/.srv files: a DriveCommand round trip through rosbags.
ts = oc.spacegrains_typestore()
name = "spacegrains_msgs/msg/DriveCommand"
cdr = ts.serialize_cdr(ts.types[name](**commands[9]), name)
assert ts.deserialize_cdr(cdr, name).amplitude_m == 1.0
assert oc.rosbags_name("spacegrains_msgs/srv/SetDrive_Request") in ts.types
# The summary line.
checks = oc.Checks()
checks.check("one", True, "fine")
assert oc.finish(checks, flood=None) == 0
checks.check("two", False, "not fine")
assert oc.finish(checks) == 1
"#,
    );
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 2, "{out}");
    assert!(lines[0].starts_with(r#"{"ok": true, "checks": [{"check": "one""#), "{out}");
    assert!(lines[1].starts_with(r#"{"ok": false"#), "{out}");
}
