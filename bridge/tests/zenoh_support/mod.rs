//! Helpers of the bridge's bus integration tests (Zenoh, and the replay onto DDS and Zenoh):
//! every test body runs inside a private network namespace with only the loopback interface
//! (`scripts/netns.sh`), never in the host's.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// Set in the environment of the re-executed test, inside the namespace.
const IN_NETNS: &str = "SPACEGRAINS_TEST_IN_NETNS";

/// The repository root (two levels above this crate's manifest).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Network interfaces this process sees (`/proc/self/net/dev` is per network namespace).
fn interfaces() -> Vec<String> {
    let dev = std::fs::read_to_string("/proc/self/net/dev").unwrap();
    dev.lines().skip(2).filter_map(|l| l.split(':').next()).map(|s| s.trim().to_string()).collect()
}

/// Runs `body` inside a private network namespace. Outside one, `prepare` runs first (in the
/// host namespace, e.g. to install the Python venv) and then this test alone is re-executed
/// through `scripts/netns.sh`; it must pass there. Inside, checks that only `lo` exists.
pub fn in_private_netns(test_name: &str, prepare: impl FnOnce(), body: impl FnOnce()) {
    if std::env::var_os(IN_NETNS).is_some() {
        assert_eq!(interfaces(), vec!["lo".to_string()], "not in a loopback-only network namespace");
        body();
        return;
    }
    prepare();
    let exe = std::env::current_exe().unwrap();
    let status = Command::new("sh")
        .arg(repo_root().join("scripts/netns.sh"))
        .arg(exe)
        .args([test_name, "--exact", "--nocapture", "--test-threads=1"])
        .env(IN_NETNS, "1")
        .status()
        .expect("running scripts/netns.sh (needs unshare and ip, as root)");
    assert!(status.success(), "{test_name} failed inside the network namespace: {status}");
}

/// Writes a Zenoh JSON5 config into a fresh temporary directory and returns its path.
pub fn write_config(name: &str, json5: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spacegrains-zenoh-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.json5"));
    std::fs::write(&path, json5).unwrap();
    path
}

/// A loopback-only peer config listening on `127.0.0.1:<listen>` and connecting to `connect`.
pub fn peer_config(name: &str, listen: u16, connect: &[u16]) -> PathBuf {
    let connect: Vec<String> = connect.iter().map(|p| format!("\"tcp/127.0.0.1:{p}\"")).collect();
    write_config(
        name,
        &format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"tcp/127.0.0.1:{listen}\"] }}, \
             connect: {{ endpoints: [{}] }}, scouting: {{ multicast: {{ enabled: false }} }} }}",
            connect.join(", ")
        ),
    )
}

/// `./.venv/bin/python` with `zenoh` and `rosbags` importable; runs `scripts/setup-python.sh`
/// once (in the host namespace: it may download the pinned packages) if they are not.
pub fn venv_python() -> PathBuf {
    venv_python_with("zenoh, rosbags.typesys")
}

/// `./.venv/bin/python` able to run `import {imports}`; runs `scripts/setup-python.sh` once (in
/// the host namespace only) if it cannot.
pub fn venv_python_with(imports: &str) -> PathBuf {
    let root = repo_root();
    let python = root.join(".venv/bin/python");
    let importable = |p: &Path| {
        Command::new(p).args(["-c", &format!("import {imports}")]).output().is_ok_and(|o| o.status.success())
    };
    if std::env::var_os(IN_NETNS).is_none() && !importable(&python) {
        let out = Command::new("bash")
            .arg(root.join("scripts/setup-python.sh"))
            .current_dir(&root)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "scripts/setup-python.sh failed:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(importable(&python), "{} cannot import {imports}", python.display());
    python
}
