//! Test support of the SpaceGrains workspace, shared by the integration tests of `sim_node`,
//! `bridge`, `recordings` and the `tests` crate (a dev-dependency only, in the manner of
//! zenoh's `commons/zenoh-test`). What every end-to-end test needs, once:
//!
//! - [`repo_root`], [`oracle`], [`script`]: the checkout and the scripts of `scripts/`;
//! - [`python`]: the venv's Python for the independent oracles (`.venv`, made by
//!   `scripts/setup-python.sh`), and the tools it installs (the `rerun` CLI);
//! - [`netns`]: the network rule: a test that opens DDS, Zenoh, UDP or WebSocket endpoints
//!   re-executes itself inside a private loopback-only network namespace
//!   (`scripts/ci/netns.sh`, docs/network-safety.md);
//! - [`TempDir`] and [`temp_dir!`]: a fresh directory per test under cargo's target temp dir;
//! - [`recording`]: MCAP files read back (messages, per-topic counts, metadata).
//!
//! Light on purpose: std and the `mcap` crate, never the crates under test. The helpers panic
//! with a message saying what failed instead of returning errors: they are for tests.

use std::path::{Path, PathBuf};

pub mod netns;
pub mod python;
pub mod recording;
mod temp;

pub use python::{venv_python, venv_tool};
pub use temp::TempDir;

/// The repository root (the workspace directory, one level above this crate's manifest).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("testkit lives in the workspace").to_path_buf()
}

/// `scripts/<rel>` of the checkout, e.g. `script("ci/netns.sh")`.
pub fn script(rel: &str) -> PathBuf {
    repo_root().join("scripts").join(rel)
}

/// An independent Python client of `scripts/oracles/` (run it with [`venv_python`]), e.g.
/// `oracle("check_mcap.py")`.
pub fn oracle(name: &str) -> PathBuf {
    let path = script("oracles").join(name);
    assert!(path.is_file(), "no oracle {}", path.display());
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_root_holds_the_workspace_and_the_scripts() {
        let root = repo_root();
        assert!(root.join("Cargo.toml").is_file(), "{}", root.display());
        assert!(root.join(python::SETUP_SCRIPT).is_file());
        assert!(root.join(netns::SCRIPT).is_file());
        for name in [
            "check_mcap.py",
            "dds_interop.py",
            "zenoh_interop.py",
            "zenoh_twin.py",
            "zenoh_auth.py",
            "replay_receiver.py",
        ] {
            assert!(oracle(name).starts_with(root.join("scripts/oracles")));
        }
    }
}
