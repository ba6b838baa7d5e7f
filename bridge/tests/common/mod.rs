//! Helpers shared by the recorder's integration tests: a real ROS type (std_msgs/msg/String)
//! with its published schema text, RIHS01 hash (TEST-VECTORS.md) and CDR layout.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::PathBuf;

/// ROS type name.
pub const STRING_TYPE: &str = "std_msgs/msg/String";
/// rosbag2's ros2msg schema text for std_msgs/msg/String (no dependencies).
pub const STRING_SCHEMA: &str = "string data\n";
/// RIHS01 hash of std_msgs/msg/String (TEST-VECTORS.md).
pub const STRING_HASH: &str = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
/// A QoS profile list as rosbag2 (Jazzy) writes it: RELIABLE, VOLATILE, keep-last 10.
pub const QOS_YAML: &str = "- history: keep_last
  depth: 10
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false
";

/// Little-endian CDR of std_msgs/msg/String: encapsulation header, u32 length including the
/// terminating NUL, the bytes, the NUL.
pub fn string_cdr(s: &str) -> Vec<u8> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    out.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
    out.push(0);
    out
}

/// Inverse of [`string_cdr`]; `None` if the bytes are not such a payload.
pub fn decode_string_cdr(cdr: &[u8]) -> Option<String> {
    let (header, rest) = cdr.split_at_checked(4)?;
    if header != [0x00, 0x01, 0x00, 0x00] {
        return None;
    }
    let (len, rest) = rest.split_at_checked(4)?;
    let len = u32::from_le_bytes(len.try_into().ok()?) as usize;
    let (text, _padding) = rest.split_at_checked(len)?;
    let (nul, text) = text.split_last()?;
    if *nul != 0 {
        return None;
    }
    String::from_utf8(text.to_vec()).ok()
}

/// CDR payloads (header, then incompressible bytes: the worst case for zstd's buffers) of
/// `message_bytes` each, cut at pseudo-random offsets from an 8 MiB pool of xorshift bytes so
/// that no chunk repeats itself. The pool is allocated by [`IncompressiblePayloads::new`].
pub struct IncompressiblePayloads {
    pool: Vec<u8>,
    state: u64,
    payload: Vec<u8>,
    message_bytes: usize,
}

impl IncompressiblePayloads {
    /// Bytes in the pool.
    pub const POOL_BYTES: usize = 8 * 1024 * 1024;

    /// The pool, and payloads of `message_bytes` (header included, less than the pool).
    pub fn new(message_bytes: usize) -> Self {
        let mut me =
            Self { pool: Vec::new(), state: 0x9e37_79b9_7f4a_7c15, payload: Vec::new(), message_bytes };
        me.pool = (0..Self::POOL_BYTES / 8).flat_map(|_| me.xorshift().to_le_bytes()).collect();
        me
    }

    fn xorshift(&mut self) -> u64 {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        self.state
    }

    /// The next payload.
    pub fn next_payload(&mut self) -> &[u8] {
        let at = self.xorshift() as usize % (Self::POOL_BYTES - self.message_bytes);
        self.payload.clear();
        self.payload.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        self.payload.extend_from_slice(&self.pool[at..at + self.message_bytes - 4]);
        &self.payload
    }
}

/// A fresh path under cargo's per-target temporary directory.
pub fn temp_path(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bridge-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    let _ = std::fs::remove_file(&path);
    path
}

/// One-minute load average and the number of cores (timing checks are tight only where the
/// machine has a core to spare).
pub fn machine_load() -> (f64, f64) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0.0);
    (load, cores)
}

/// How a child process ended, with its peak resident set.
#[derive(Debug)]
pub struct Measured {
    /// Exit code, if it exited.
    pub code: Option<i32>,
    /// The signal that ended it, if one did (6: abort, 11: segfault).
    pub signal: Option<i32>,
    /// Peak resident set size (KiB), from the kernel's accounting (`wait4`'s `ru_maxrss`).
    pub peak_rss_kib: u64,
    /// What it wrote on stdout.
    pub stdout: String,
    /// What it wrote on stderr.
    pub stderr: String,
}

/// Runs `cmd` to the end and measures it. Its output goes through files (no pipe to drain
/// while waiting), and it is reaped with `wait4`, which reports the peak resident set of that
/// child alone.
pub fn run_measured(mut cmd: std::process::Command, tag: &str) -> Measured {
    let out_path = temp_path(&format!("{tag}.stdout"));
    let err_path = temp_path(&format!("{tag}.stderr"));
    cmd.stdout(std::fs::File::create(&out_path).unwrap()).stderr(std::fs::File::create(&err_path).unwrap());
    let child = cmd.spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value; wait4 fills it for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: pid is our child, not yet reaped (`Child` is dropped without waiting).
    let reaped = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(reaped, pid, "wait4: {}", std::io::Error::last_os_error());
    drop(child);
    let read = |p: &std::path::Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    Measured {
        code: libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status)),
        signal: libc::WIFSIGNALED(status).then(|| libc::WTERMSIG(status)),
        peak_rss_kib: u64::try_from(usage.ru_maxrss).unwrap_or(0),
        stdout: read(&out_path),
        stderr: read(&err_path),
    }
}
