//! The network rule of the project (docs/network-safety.md): every test that opens DDS, Zenoh,
//! UDP or WebSocket endpoints runs inside a private network namespace whose only interface is
//! the loopback, with endpoints on 127.0.0.1 only. [`SCRIPT`] is the one harness:
//!
//! ```sh
//! unshare -n sh -c 'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec CMD'
//! ```
//!
//! A test enters it by re-executing itself: outside, [`enter`] (or [`run`]) prepares what needs
//! the host's network (the Python venv), runs this test alone again through the script with
//! [`MARK`] set and asserts that it passed there; inside, it checks that `lo` is the only
//! interface and the test body runs. Each test gets its own namespace, so tests run in
//! parallel without hearing each other. Needs root (or an unprivileged user namespace).

use std::process::Command;

use crate::repo_root;

/// The harness, relative to the repository root.
pub const SCRIPT: &str = "scripts/ci/netns.sh";

/// Set in the environment of the test re-executed inside the namespace.
pub const MARK: &str = "SPACEGRAINS_IN_NETNS";

/// Whether this process is the re-executed test, inside the namespace.
pub fn inside() -> bool {
    std::env::var_os(MARK).is_some()
}

/// Network interfaces this process sees (`/proc/self/net/dev` is per network namespace).
pub fn interfaces() -> Vec<String> {
    let dev = std::fs::read_to_string("/proc/self/net/dev").expect("reading /proc/self/net/dev");
    dev.lines().skip(2).filter_map(|l| l.split(':').next()).map(|s| s.trim().to_string()).collect()
}

/// `sh scripts/ci/netns.sh`: add the command to run inside a fresh namespace and its arguments.
pub fn command() -> Command {
    let mut c = Command::new("sh");
    c.arg(repo_root().join(SCRIPT));
    c
}

/// Inside the namespace: checks that only `lo` exists and returns true (the caller runs its
/// body). Outside: runs `prepare` (in the host namespace, e.g. to install the Python venv), runs
/// the test `test` of this test binary alone inside a fresh namespace, asserts that it passed
/// there and returns false (the caller returns).
///
/// ```no_run
/// #[test]
/// fn my_bus_test() {
///     if !testkit::netns::enter("my_bus_test", || {
///         testkit::venv_python("zenoh");
///     }) {
///         return;
///     }
///     // Inside: open sessions on 127.0.0.1 only.
/// }
/// ```
pub fn enter(test: &str, prepare: impl FnOnce()) -> bool {
    if inside() {
        assert_eq!(interfaces(), vec!["lo".to_string()], "not in a loopback-only network namespace");
        return true;
    }
    prepare();
    let exe = std::env::current_exe().expect("the test binary's path");
    let status = command()
        .arg(exe)
        // --include-ignored: an ignored test asked for by name runs inside too.
        .args([test, "--exact", "--nocapture", "--test-threads=1", "--include-ignored"])
        .env(MARK, "1")
        .status()
        .unwrap_or_else(|e| panic!("running {SCRIPT} (needs unshare and ip, as root): {e}"));
    assert!(status.success(), "{test} failed inside the network namespace ({SCRIPT}): {status}");
    false
}

/// Runs `body` inside a private network namespace: [`enter`], then `body` where it returns true.
pub fn run(test: &str, prepare: impl FnOnce(), body: impl FnOnce()) {
    if enter(test, prepare) {
        body();
    }
}
