//! Golden runs: each shipped protocol's first 0.1 s, run now, compared message by message
//! with its reference recording in `recordings/reference/` (made by
//! `scripts/ci/make-reference-recordings.sh` with the same options). The test reports the same
//! bytes, or names the first topic, time and field that differ. Regenerate the references
//! only on purpose, with the reason in the commit.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use msgs::spacegrains_msgs::{DriveState, PistonState};
use recordings::{golden, reference_recording, PROTOCOLS};

/// The references' length and options (scripts/ci/make-reference-recordings.sh).
const UNTIL_S: &str = "0.1";
const UNTIL_NS: u64 = 100_000_000;

#[test]
fn every_shipped_protocol_matches_its_reference_recording() {
    // One folder per test process: several runs of this test may share the target dir.
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("golden-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let mut failures = Vec::new();
    for p in PROTOCOLS {
        let protocol = recordings::protocols_dir().join(p.path);
        let run = Command::new(env!("CARGO_BIN_EXE_sim_node"))
            .arg("run")
            .arg(&protocol)
            .args(["--out"])
            .arg(&out)
            .args(["--until", UNTIL_S, "--fidelity", "fast", "--threads", "2"])
            .output()
            .unwrap();
        // The checks' windows lie beyond 0.1 s, so a short run may exit 1; never for a
        // refused command, and never 2 or 3.
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(matches!(run.status.code(), Some(0 | 1)), "{}: {:?}\n{stderr}", p.name, run.status);
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(format!("{}.json", p.name))).unwrap()).unwrap();
        assert!(report.get("refused_command").is_none(), "{}: {}", p.name, report["refused_command"]);
        let new = std::fs::read(out.join(format!("{}.mcap", p.name))).unwrap();
        let reference = std::fs::read(reference_recording(p)).unwrap();
        if p.name == "quick-start" {
            quick_start_starts_at_rest_and_ramps_up(&new);
        }
        match golden::compare(&reference, &new, UNTIL_NS).unwrap() {
            None => {
                let n = golden::messages_until(&new, UNTIL_NS, "new").unwrap().len();
                println!("{}: the same {n} messages, byte for byte", p.name);
            }
            Some(d) => failures.push(format!("{}: {d}", p.name)),
        }
    }
    if failures.is_empty() {
        let _ = std::fs::remove_dir_all(&out); // kept for a look when a comparison fails
    }
    assert!(
        failures.is_empty(),
        "recordings differ from their references (regenerate them with \
         scripts/ci/make-reference-recordings.sh only if the change is meant):\n{}",
        failures.join("\n")
    );
}

/// The quick start ramps both pistons from rest to A = 5 mm over 0.2 s (smootherstep): the
/// bottom piston is still at 1 ms (|v| < 1 mm/s, at its rest position z = −20 mm), and the
/// drive's amplitude at 10 ms is that of the ramp, A(s(0.05)) = 5 mm · 0.00116 ≈ 5.8 µm.
fn quick_start_starts_at_rest_and_ramps_up(mcap_bytes: &[u8]) {
    let msgs = golden::messages_until(mcap_bytes, UNTIL_NS, "new").unwrap();
    let first = |topic: &str, t_ns: u64| {
        msgs.iter()
            .find(|m| m.topic == topic && m.log_time_ns >= t_ns)
            .unwrap_or_else(|| panic!("no {topic}"))
    };
    let bottom = first("/spacegrains/piston/bottom/state", 1_000_000);
    let s: PistonState = msgs::cdr::decode_cdr(&bottom.data).unwrap();
    assert!(bottom.log_time_ns < 2_000_000, "{}", bottom.log_time_ns);
    assert!(s.velocity_m_s.abs() < 1e-3, "bottom piston moves at {} m/s at 1 ms", s.velocity_m_s);
    assert!((s.position_m + 0.020).abs() < 1e-6, "bottom piston at {} m at 1 ms", s.position_m);
    let state = first("/spacegrains/drive/state", 10_000_000);
    let d: DriveState = msgs::cdr::decode_cdr(&state.data).unwrap();
    let u = state.log_time_ns as f64 * 1e-9 / 0.2;
    let ramp = 0.005 * u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    assert!(
        (d.bottom_amplitude_m - ramp).abs() < 1e-9,
        "A = {} m at {u} of the ramp, want {ramp}",
        d.bottom_amplitude_m
    );
    assert_eq!((d.bottom_target_amplitude_m, d.top_target_amplitude_m), (0.005, 0.005));
}
