//! Shared harness of the end-to-end bus tests (`dds_interop.rs`, `zenoh_interop.rs`): each test
//! re-runs itself inside `scripts/netns.sh` (a loopback-only network namespace), drives the real
//! `sim_node` binary and reads what it recorded.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// The `sim_node` binary under test.
pub const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");
/// Set in the environment of the test process re-run inside the namespace.
pub const MARK: &str = "SPACEGRAINS_IN_NETNS";

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Network interfaces this process sees (`/proc/self/net/dev` is per network namespace).
pub fn interfaces() -> Vec<String> {
    let dev = std::fs::read_to_string("/proc/self/net/dev").unwrap();
    dev.lines().skip(2).filter_map(|l| l.split(':').next()).map(|s| s.trim().to_string()).collect()
}

/// Outside the namespace: prepares the Python venv (in the host namespace: it may download the
/// pinned packages; `imports` is what the test's client needs), runs this very test again
/// through `scripts/netns.sh` and returns false (the caller returns). Inside: checks that only
/// `lo` exists and returns true.
pub fn in_netns(test: &str, imports: &str) -> bool {
    if std::env::var_os(MARK).is_some() {
        assert_eq!(interfaces(), vec!["lo".to_string()], "not in a loopback-only network namespace");
        return true;
    }
    venv_python(imports);
    let exe = std::env::current_exe().unwrap();
    let status = Command::new(repo_root().join("scripts/netns.sh"))
        .arg("env")
        .arg(format!("{MARK}=1"))
        .arg(exe)
        // --include-ignored: an ignored test asked for by name runs inside too.
        .args([test, "--exact", "--nocapture", "--test-threads=1", "--include-ignored"])
        .status()
        .expect("running scripts/netns.sh");
    assert!(status.success(), "{test} inside scripts/netns.sh: {status:?}");
    false
}

/// A fresh directory under the cargo target's temp dir.
pub fn temp_dir(suite: &str, tag: &str) -> PathBuf {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(suite).join(format!("{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `.venv/bin/python` able to run `import {imports}` (runs scripts/setup-python.sh if not, which
/// only works outside the namespace).
pub fn venv_python(imports: &str) -> PathBuf {
    let root = repo_root();
    let python = root.join(".venv/bin/python");
    let ok = |p: &Path| {
        Command::new(p).args(["-c", &format!("import {imports}")]).output().is_ok_and(|o| o.status.success())
    };
    if !ok(&python) {
        assert!(std::env::var_os(MARK).is_none(), "no usable .venv inside the namespace");
        let o = Command::new("bash").arg(root.join("scripts/setup-python.sh")).output().unwrap();
        assert!(o.status.success(), "setup-python.sh: {}", String::from_utf8_lossy(&o.stderr));
        assert!(ok(&python), "{} cannot import {imports}", python.display());
    }
    python
}

/// Waits for `child`, killing it and failing the test after `limit`.
pub fn wait_timeout(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A test protocol of `sim_node/tests/protocols/`.
pub fn protocol(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/protocols").join(name)
}

/// `sim_node run PROTO --out OUT EXTRA…`.
pub fn sim_node(proto: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(SIM_NODE);
    c.arg("run").arg(proto).arg("--out").arg(out).args(extra);
    c
}

/// The JSON run report `OUT/STEM.json`.
pub fn report(out: &Path, stem: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join(format!("{stem}.json"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Messages per topic, from an MCAP file's summary statistics.
pub fn mcap_counts(path: &Path) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("the recording has a summary");
    let stats = summary.stats.expect("the summary has statistics");
    stats.channel_message_counts.iter().map(|(id, n)| (summary.channels[id].topic.clone(), *n)).collect()
}

/// Telemetry: everything the twin publishes on its own schedule (not the command echo).
pub fn telemetry(counts: &BTreeMap<String, u64>) -> BTreeMap<String, u64> {
    counts
        .iter()
        .filter(|(t, _)| !t.ends_with("/drive/ack") && !t.ends_with("/drive/command"))
        .map(|(t, n)| (t.clone(), *n))
        .collect()
}
