//! `sim_node sweep`: a sweep killed midway resumes without redoing finished points, and the
//! Slurm export is a job array whose tasks and merge step work (issue 7).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use testkit::temp_dir;

const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");

/// A grid of small Falcon-cube runs (R = 0.4 mm), `duration_s` each.
fn spec(dir: &Path, name: &str, ns: &[usize], duration_s: f64) -> PathBuf {
    let list: Vec<String> = ns.iter().map(|n| n.to_string()).collect();
    let text = format!(
        "name = \"{name}\"\n[base]\ncell = \"falcon\"\nn = 50\nradius_mm = 0.40\nduration_s = {duration_s}\nfidelity = \"fast\"\nseed = 3\n[grid]\nn = [{}]\n",
        list.join(", ")
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn point_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir.join("points"))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect()
}

#[test]
fn killed_sweep_resumes_without_redoing_finished_points() {
    let dir = temp_dir!("resume");
    let ns = [40, 60, 80, 100, 120, 140];
    let spec = spec(&dir, "resume", &ns, 0.3);
    let out = dir.join("out");
    let mut child = Command::new(SIM_NODE)
        .args(["sweep", "run"])
        .arg(&spec)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while point_files(&out).is_empty() {
        assert!(started.elapsed() < Duration::from_secs(300), "no point finished in 300 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = point_files(&out);
    assert!(
        !before.is_empty() && before.len() < ns.len(),
        "killed after {} of {} points",
        before.len(),
        ns.len()
    );
    // No half-written file is left behind as a result.
    for (name, bytes) in &before {
        assert!(serde_json::from_slice::<serde_json::Value>(bytes).is_ok(), "{name} is not complete JSON");
    }
    let o =
        Command::new(SIM_NODE).args(["sweep", "resume"]).arg(&out).args(["--jobs", "2"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains(&format!("{} of {} points already done, not rerun", before.len(), ns.len())),
        "{stderr}"
    );
    assert!(
        stdout.contains(&format!("{} run now, {} already done", ns.len() - before.len(), before.len())),
        "{stdout}"
    );
    let after = point_files(&out);
    assert_eq!(after.len(), ns.len());
    for (name, bytes) in &before {
        assert_eq!(after.get(name), Some(bytes), "{name} was rewritten by the resume");
    }
    // The merge lists every point once.
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), ns.len() + 1, "{csv}");
    // A different sweep is refused in the same folder.
    let other = self::spec(&dir, "other", &[10], 0.1);
    let o =
        Command::new(SIM_NODE).args(["sweep", "run"]).arg(&other).arg("--out").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds a different sweep"));
}

/// `#SBATCH --key=value` directives of a script.
fn directives(script: &str) -> BTreeMap<String, String> {
    script
        .lines()
        .filter_map(|l| l.strip_prefix("#SBATCH "))
        .filter_map(|d| d.trim().strip_prefix("--"))
        .map(|d| match d.split_once('=') {
            Some((k, v)) => (k.to_string(), v.to_string()),
            None => (d.to_string(), String::new()),
        })
        .collect()
}

#[test]
fn slurm_export_is_a_job_array_whose_tasks_and_merge_work() {
    let dir = temp_dir!("slurm");
    let ns = [20, 30, 40];
    let spec = spec(&dir, "slurmtest", &ns, 0.05);
    let export = dir.join("export");
    let o = Command::new(SIM_NODE)
        .args(["sweep", "run"])
        .arg(&spec)
        .args(["--out", "unused", "--slurm-export"])
        .arg(&export)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!Path::new("unused").exists(), "an export must not run anything");
    let script = std::fs::read_to_string(export.join("sweep.sbatch")).unwrap();
    assert!(script.starts_with("#!/bin/bash\n"), "{script}");
    let d = directives(&script);
    assert_eq!(d.get("array").map(String::as_str), Some("0-2"), "{script}");
    assert_eq!(d.get("job-name").map(String::as_str), Some("sg-slurmtest"));
    assert_eq!(d.get("cpus-per-task").map(String::as_str), Some("1"));
    let time = d.get("time").unwrap();
    let parts: Vec<u64> = time.split(':').map(|p| p.parse().unwrap()).collect();
    assert_eq!(parts.len(), 3, "time {time}");
    assert!(parts[0] * 3600 + parts[1] * 60 + parts[2] >= 600, "time {time}");
    assert!(d.get("output").unwrap().ends_with("/logs/%A_%a.out"));
    // Directives must precede the first command for sbatch to read them.
    let first_cmd = script.lines().position(|l| !l.starts_with('#') && !l.trim().is_empty()).unwrap();
    let lines: Vec<&str> = script.lines().collect();
    let last_directive = lines.iter().rposition(|l| l.starts_with("#SBATCH")).unwrap();
    assert!(last_directive < first_cmd, "{script}");
    let exec = script.lines().find(|l| l.starts_with("exec ")).unwrap();
    assert!(exec.contains("sweep point") && exec.contains("--index \"$SLURM_ARRAY_TASK_ID\""), "{exec}");
    let merge = std::fs::read_to_string(export.join("merge.sbatch")).unwrap();
    assert!(directives(&merge).contains_key("job-name"));
    assert!(merge.lines().any(|l| l.starts_with("exec ") && l.contains("sweep merge")), "{merge}");
    let submit = std::fs::read_to_string(export.join("submit.sh")).unwrap();
    assert!(
        submit.contains("sbatch --parsable sweep.sbatch") && submit.contains("--dependency=afterok:"),
        "{submit}"
    );

    // Play Slurm: run two array tasks, merge (incomplete, exit 1), run the last, merge.
    let task = |i: usize| {
        let o = Command::new("bash")
            .arg(export.join("sweep.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .env("SIM_NODE", SIM_NODE)
            .output()
            .unwrap();
        assert!(o.status.success(), "task {i}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    task(0);
    task(2);
    let m = Command::new("bash").arg(export.join("merge.sbatch")).env("SIM_NODE", SIM_NODE).output().unwrap();
    assert_eq!(m.status.code(), Some(1), "{}", String::from_utf8_lossy(&m.stdout));
    assert!(String::from_utf8_lossy(&m.stderr).contains("missing points: 0001"));
    task(1);
    assert!(task(1).contains("already done"), "a finished task returns at once");
    let m = Command::new("bash").arg(export.join("merge.sbatch")).env("SIM_NODE", SIM_NODE).output().unwrap();
    assert!(m.status.success(), "{}", String::from_utf8_lossy(&m.stderr));
    let csv = std::fs::read_to_string(export.join("results.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    for (row, n) in rows.iter().zip(ns) {
        assert!(row.contains(&format!(",{n},")), "{row}");
    }
}

#[test]
fn bisections_cannot_be_exported_and_are_told_so() {
    let dir = temp_dir!("bisect_export");
    let p = dir.join("b.toml");
    std::fs::write(&p, "name = \"b\"\n[base]\ncell = \"piston\"\nn = 100\nduration_s = 1.0\n[bisect]\nn_lo = 100\nn_hi = 200\nresolution = 10\n").unwrap();
    let o = Command::new(SIM_NODE)
        .args(["sweep", "run"])
        .arg(&p)
        .args(["--out", "x", "--slurm-export"])
        .arg(dir.join("e"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot be a job array"));
}
