//! The benchmarks run (CI checks only that; their figures are measured, not asserted): the
//! main-cell event bench and both clustered cases of issue 14, from their stored states in
//! `recordings/bench/`, for a short window, with the agreement table against the stored DEM
//! references.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn bench(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_bench")).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "bench {args:?}: {:?}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn main_cell_event_bench_runs() {
    let out = bench(&["--engine", "event", "--n", "300", "--warmup-s", "0.1", "--sim-s", "0.05"]);
    assert!(out.contains("engine=event case=main N=300") && out.contains("real_time_factor="), "{out}");
}

#[test]
fn clustered_cases_run_from_their_stored_states_with_the_agreement_table() {
    for (case, window) in [("iss-cluster", "0.1"), ("falcon-6800", "0.02")] {
        let out = bench(&["--case", case, "--engine", "event", "--window-s", window]);
        assert!(out.contains(&format!("case={case}-seed1 engine=event")), "{out}");
        assert!(out.contains("real_time_factor=") && out.contains("events_per_s="), "{out}");
        // The stored DEM references are read and compared (a short window: figures only).
        assert!(out.contains("| quantity | event | dem | tolerance | holds |"), "{out}");
        assert!(out.contains("| z-profile (two-sample KS) |"), "{out}");
    }
}

#[test]
fn an_unknown_case_is_refused_with_the_known_ones_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_bench")).args(["--case", "iss"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("iss-cluster") && err.contains("falcon-6800"), "{err}");
}
