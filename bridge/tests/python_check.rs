//! The recorder's file passes `scripts/oracles/check_mcap.py` (ROS 2's Python MCAP reader and
//! mcap_ros2's CDR decoder), and the check rejects files that break the convention.
//!
//! Needs ./.venv from `scripts/setup-python.sh`; without it the tests print a notice and pass.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use bridge::record::{McapRecorder, RecorderOptions};
use common::*;

/// The venv's Python, or `None` (with a notice) when setup-python.sh has not been run.
fn python_or_skip() -> Option<PathBuf> {
    testkit::python::existing_venv_python("the Python MCAP check")
}

fn check(python: &Path, file: &Path, extra: &[&str]) -> Output {
    let output =
        Command::new(python).arg(testkit::oracle("check_mcap.py")).arg(file).args(extra).output().unwrap();
    eprintln!(
        "check_mcap {} {extra:?} -> {}\n{}{}",
        file.display(),
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// Writes two String topics and the `spacegrains` metadata; `payload` makes message `i`.
fn write_file(name: &str, payload: impl Fn(u64) -> Vec<u8>, log_time: impl Fn(u64) -> u64) -> PathBuf {
    let path = temp_path(name);
    let options =
        RecorderOptions { chunk_size_bytes: 2048, sync_on_finish: false, ..RecorderOptions::default() };
    let mut rec = McapRecorder::create(&path, options).unwrap();
    let chatter = rec.add_channel("/chatter", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    let echo =
        rec.add_channel("/spacegrains/echo", STRING_TYPE, STRING_SCHEMA, QOS_YAML, STRING_HASH).unwrap();
    rec.write_metadata("spacegrains", BTreeMap::from([("seed".into(), "7".into())])).unwrap();
    for i in 0..200 {
        rec.write(chatter, log_time(i), log_time(i), &payload(i)).unwrap();
        if i % 4 == 0 {
            rec.write(echo, i, i, &string_cdr("echo")).unwrap();
        }
    }
    rec.finish().unwrap();
    path
}

#[test]
fn recorder_output_passes_check_mcap() {
    let Some(python) = python_or_skip() else { return };
    let path = write_file("python_ok.mcap", |i| string_cdr(&format!("hello {i}")), |i| i * 10);
    let out = check(
        &python,
        &path,
        &[
            "--expect-topic",
            "/chatter",
            "--expect-topic",
            "/spacegrains/echo",
            "--expect-metadata",
            "spacegrains",
        ],
    );
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let row = stdout.lines().find(|l| l.starts_with("/chatter ")).unwrap();
    assert!(row.contains(STRING_TYPE) && row.contains(" 200 "), "{row}");
    let row = stdout.lines().find(|l| l.starts_with("/spacegrains/echo ")).unwrap();
    assert!(row.contains(" 50 "), "{row}");
    assert!(stdout.contains("check_mcap: OK (250 messages decoded)"), "{stdout}");
}

#[test]
fn check_mcap_rejects_a_missing_topic_or_metadata() {
    let Some(python) = python_or_skip() else { return };
    let path = write_file("python_missing.mcap", |i| string_cdr(&format!("hi {i}")), |i| i);
    let out = check(&python, &path, &["--expect-topic", "/not/recorded", "--expect-metadata", "nope"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("/not/recorded"), "{stderr}");
    assert!(stderr.contains("'nope'"), "{stderr}");
}

#[test]
fn check_mcap_rejects_undecodable_payloads() {
    let Some(python) = python_or_skip() else { return };
    // A valid CDR header, then half of the string's length field. (mcap_ros2's decoder is
    // lenient about a length running past the end, so that would not do.)
    let path = write_file("python_undecodable.mcap", |_| vec![0x00, 0x01, 0x00, 0x00, 0x02, 0x00], |i| i);
    let out = check(&python, &path, &[]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("does not decode"), "{stderr}");
}

#[test]
fn check_mcap_rejects_log_time_going_back() {
    let Some(python) = python_or_skip() else { return };
    let path = write_file(
        "python_backwards.mcap",
        |i| string_cdr(&format!("t {i}")),
        |i| if i == 100 { 5 } else { 1000 + i },
    );
    let out = check(&python, &path, &[]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("/chatter: log time goes back"), "{stderr}");
}

#[test]
fn check_mcap_rejects_a_truncated_file() {
    let Some(python) = python_or_skip() else { return };
    let good = write_file("python_whole.mcap", |i| string_cdr(&format!("w {i}")), |i| i);
    let bytes = std::fs::read(&good).unwrap();
    let cut = temp_path("python_cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = check(&python, &cut, &[]);
    assert!(!out.status.success());
}
