//! Shared harness of the end-to-end bus tests (`dds_interop.rs`, `zenoh_interop.rs`): each test
//! re-runs itself inside `scripts/ci/netns.sh` (a loopback-only network namespace,
//! `testkit::netns`), drives the real `sim_node` binary and reads what it recorded. The
//! repository root, the venv, the namespace, temp dirs and MCAP counts come from `testkit`.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use testkit::recording::message_counts;

/// The `sim_node` binary under test.
pub const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");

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

/// Telemetry: everything the twin publishes on its own schedule (not the command echo).
pub fn telemetry(counts: &BTreeMap<String, u64>) -> BTreeMap<String, u64> {
    counts
        .iter()
        .filter(|(t, _)| !t.ends_with("/drive/ack") && !t.ends_with("/drive/command"))
        .map(|(t, n)| (t.clone(), *n))
        .collect()
}

/// The checks of a full-size command flood (`bus-flood.toml`, `n` commands sent in `flood_s`
/// by the peer whose output is `py`, every tenth bad, plus the peer's 8 other commands: 1
/// valid, 4 bad, 1 malformed, 2 service calls): the peer got a right answer to every command
/// (`peer_zero` are the peer's counters that must be 0), the flood ran at its rate (within
/// 5 %), the twin took every command (`transport`'s counters in its report), ran its 20 s to
/// the end, recorded every command and ack, and its telemetry is the run without a bus,
/// message for message.
#[allow(clippy::too_many_arguments)]
pub fn check_full_flood(
    py: &Output,
    sim_status: ExitStatus,
    proto: &Path,
    out_bus: &Path,
    transport: &str,
    n: u64,
    flood_s: f64,
    peer_zero: &[&str],
) {
    let py_out = String::from_utf8_lossy(&py.stdout);
    let py_err = String::from_utf8_lossy(&py.stderr);
    eprintln!("{py_err}");
    assert!(py.status.success(), "the {transport} peer failed ({:?}):\n{py_out}\n{py_err}", py.status);
    let summary: serde_json::Value = serde_json::from_str(py_out.lines().last().unwrap()).unwrap();
    let flood = &summary["flood"];
    eprintln!("flood (peer): {flood}");
    assert_eq!(summary["ok"], true);
    assert_eq!(flood["sent"], n, "{flood}");
    assert_eq!(flood["answered"], n, "{flood}");
    assert_eq!(flood["accepted"], n - n / 10, "{flood}");
    for k in peer_zero {
        assert_eq!(flood[*k], 0, "{k}: {flood}");
    }
    // The flood was what it claims: n commands in flood_s (within 5 %).
    let send_s = flood["send_s"].as_f64().unwrap();
    assert!((send_s - flood_s).abs() < 0.05 * flood_s, "sent in {send_s} s: {flood}");
    assert!(sim_status.success(), "sim_node: {sim_status:?}");

    let rep = report(out_bus, "bus-flood");
    let t = &rep["transports"][transport];
    let pacing = &rep["pacing"];
    eprintln!("twin: pacing {pacing}, {transport} {t}");
    // Every command on the bus taken, none discarded; on the way out every message is sent or
    // counted as dropped (the peer got every ack, checked above).
    let on_bus = n + 8;
    assert_eq!(t["received"].as_u64().unwrap(), on_bus, "{t}");
    assert_eq!(t["discarded"], 0, "{t}");
    let offered = t["offered"].as_u64().unwrap();
    assert_eq!(offered, t["sent"].as_u64().unwrap() + t["dropped"].as_u64().unwrap(), "{t}");
    assert_eq!(pacing["commands_received"], on_bus);
    assert_eq!(pacing["commands_rejected"], n / 10 + 4 + 1 + 1);
    assert!((rep["simulated_s"].as_f64().unwrap() - 20.0).abs() < 1e-6, "the twin ran to the end");

    let bus_counts = message_counts(out_bus.join("bus-flood.mcap"));
    assert_eq!(bus_counts["/spacegrains/drive/command"], on_bus - 1, "all but the malformed one");
    let out_ref = testkit::temp_dir!("flood-ref");
    let st = sim_node(proto, &out_ref, &[]).stdout(Stdio::null()).status().unwrap();
    assert!(st.success());
    let ref_counts = message_counts(out_ref.join("bus-flood.mcap"));
    assert_eq!(bus_counts["/spacegrains/drive/ack"], on_bus + ref_counts["/spacegrains/drive/ack"]);
    assert_eq!(telemetry(&bus_counts), telemetry(&ref_counts));
    let total: u64 = telemetry(&bus_counts).values().sum();
    eprintln!(
        "telemetry: {total} messages on {} topics, identical to the run without a bus",
        bus_counts.len() - 2
    );
}

/// The resident memory (bytes) of process `pid`, from /proc.
pub fn rss_bytes(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kib| kib * 1024)
}

/// Samples the resident memory of `pid` every 20 ms until [`PeakRss::stop`].
pub struct PeakRss {
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    sampler: std::thread::JoinHandle<u64>,
}

impl PeakRss {
    pub fn start(pid: u32) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        let done = std::sync::Arc::new(AtomicBool::new(false));
        let flag = done.clone();
        let sampler = std::thread::spawn(move || {
            let mut peak = 0;
            while !flag.load(Ordering::SeqCst) {
                peak = peak.max(rss_bytes(pid).unwrap_or(0));
                std::thread::sleep(Duration::from_millis(20));
            }
            peak
        });
        PeakRss { done, sampler }
    }

    /// The peak resident memory (bytes) seen since [`PeakRss::start`].
    pub fn stop(self) -> u64 {
        self.done.store(true, std::sync::atomic::Ordering::SeqCst);
        self.sampler.join().unwrap()
    }
}
