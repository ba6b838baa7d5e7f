//! Helpers of the bridge's Zenoh integration tests: loopback-only Zenoh configurations. Every
//! test body runs inside a private network namespace with only the loopback interface
//! (`testkit::netns::run`, `scripts/ci/netns.sh`), never in the host's.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

/// What the Python Zenoh clients (`scripts/oracles/zenoh_interop.py`) need from the venv:
/// eclipse-zenoh and rosbags' CDR (`testkit::venv_python(ZENOH_IMPORTS)`).
pub const ZENOH_IMPORTS: &str = "zenoh, rosbags.typesys";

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
