//! The venv of the independent Python oracles: `.venv` at the repository root, made (and kept
//! up to date with `scripts/requirements.txt`) by `scripts/setup-python.sh`. A test asks for
//! what it needs; when the venv cannot give it, the setup script runs once (it may download the
//! pinned packages, so never inside a network namespace) and the test fails if it still cannot.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use crate::{netns, repo_root};

/// The setup script, relative to the repository root.
pub const SETUP_SCRIPT: &str = "scripts/setup-python.sh";

/// What was found to work in this process (a probe starts Python, which takes a while); the
/// lock also keeps two tests of one binary from running the setup script at once.
static WORKING: Mutex<BTreeSet<String>> = Mutex::new(BTreeSet::new());

/// `.venv/bin/<name>` (whether it exists or not).
pub fn venv_bin(name: &str) -> PathBuf {
    repo_root().join(".venv/bin").join(name)
}

/// `.venv/bin/python` able to run `import {imports}` (e.g. `"mcap.reader, mcap_ros2.decoder"`);
/// runs [`SETUP_SCRIPT`] if it cannot (outside the network namespace only).
pub fn venv_python(imports: &str) -> PathBuf {
    let python = venv_bin("python");
    let works = |p: &Path| {
        Command::new(p).args(["-c", &format!("import {imports}")]).output().is_ok_and(|o| o.status.success())
    };
    ensure(
        &format!("python: import {imports}"),
        || works(&python),
        || format!("{} cannot import {imports}", python.display()),
    );
    python
}

/// `.venv/bin/<name>`, a tool the venv installs (e.g. the `rerun` CLI of PyPI's rerun-sdk), that
/// runs `<name> <probe…>` successfully; runs [`SETUP_SCRIPT`] if it does not.
pub fn venv_tool(name: &str, probe: &[&str]) -> PathBuf {
    let tool = venv_bin(name);
    let works = |p: &Path| Command::new(p).args(probe).output().is_ok_and(|o| o.status.success());
    ensure(
        &format!("{name} {}", probe.join(" ")),
        || works(&tool),
        || format!("{} {} does not run", tool.display(), probe.join(" ")),
    );
    tool
}

/// `.venv/bin/python` if the venv exists, else `None` after printing a notice that the check
/// `purpose` is skipped: for the tests that pass without Python.
pub fn existing_venv_python(purpose: &str) -> Option<PathBuf> {
    let python = venv_bin("python");
    if python.exists() {
        Some(python)
    } else {
        eprintln!("SKIPPED: {} not found; run {SETUP_SCRIPT} to enable {purpose}", python.display());
        None
    }
}

/// Runs [`SETUP_SCRIPT`] from the repository root; panics with its output if it fails.
pub fn setup_python() {
    let root = repo_root();
    let out = Command::new("bash")
        .arg(root.join(SETUP_SCRIPT))
        .current_dir(&root)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {SETUP_SCRIPT}: {e}"));
    assert!(
        out.status.success(),
        "{SETUP_SCRIPT} failed ({:?}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Makes `works()` true, running the setup script once if needed; `what()` says what fails.
fn ensure(key: &str, works: impl Fn() -> bool, what: impl Fn() -> String) {
    let mut working = WORKING.lock().unwrap_or_else(|e| e.into_inner());
    if working.contains(key) {
        return;
    }
    if !works() {
        assert!(
            !netns::inside(),
            "no usable .venv inside the network namespace: {} (the test prepares it outside)",
            what()
        );
        setup_python();
        assert!(works(), "{} even after {SETUP_SCRIPT}", what());
    }
    working.insert(key.to_string());
}
