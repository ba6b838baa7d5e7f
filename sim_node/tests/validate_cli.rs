//! `sim_node validate --quick` is the CI subset of the validation against the thesis
//! (issue 7): binary collision, analytic constants, Haff cooling and one Falcon regime
//! check at reduced size. Every case states its thesis value and tolerance in
//! recordings/validation/*.toml; this test fails if any of them fails.
#![allow(clippy::unwrap_used)]

use std::process::Command;

use testkit::{repo_root, temp_dir};

const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim_node");

#[test]
fn quick_subset_passes_and_writes_the_report() {
    let out = temp_dir!("quick");
    let o = Command::new(SIM_NODE)
        .current_dir(repo_root())
        .args(["validate", "--quick", "--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "validate --quick failed ({:?}):\n{stdout}\n{stderr}", o.status);
    // One line per quick case, each a pass.
    let ids = ["binary-collision", "analytic-constants", "falcon-aggregate-quick", "haff-cooling"];
    for id in ids {
        let line = stdout
            .lines()
            .find(|l| l.contains(&format!(" {id}:")))
            .unwrap_or_else(|| panic!("no line for {id}:\n{stdout}"));
        assert!(line.starts_with("pass"), "{line}");
    }
    let case_lines = stdout.lines().filter(|l| l.contains(" target ")).count();
    assert_eq!(case_lines, ids.len(), "{stdout}");
    // The report: the table with every case and its measured and thesis values.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains(
        "| target | case | quantity | measured | thesis | tolerance | result | engine | fidelity | run time |"
    ));
    for id in ids {
        assert!(report.contains(&format!("| {id} |")), "{id} missing from the table:\n{report}");
    }
    let row = report.lines().find(|l| l.contains("`eps_grain_grain`")).unwrap();
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let measured: f64 = cells[4].parse().unwrap();
    assert!((measured - 0.9).abs() <= 0.003, "{row}");
    assert_eq!(&cells[5..10], &["0.9", "± 0.003", "pass", "dem", "paper"], "{row}");
    // Result files, one per case, that the report can be regenerated from.
    for id in ids {
        assert!(out.join("results").join(format!("{id}.json")).is_file());
    }
}

#[test]
fn a_wrong_thesis_value_fails_the_case_and_the_exit_code() {
    // The comparison is real: the same measurement against a wrong "thesis" value fails.
    let dir = temp_dir!("wrong");
    let cases = dir.join("cases");
    std::fs::create_dir_all(&cases).unwrap();
    let text =
        std::fs::read_to_string(repo_root().join("recordings/validation/analytic-constants.toml")).unwrap();
    let wrong = text.replace("thesis = 6.3513", "thesis = 6.30");
    assert_ne!(wrong, text);
    std::fs::write(cases.join("analytic-constants.toml"), wrong).unwrap();
    let o = Command::new(SIM_NODE)
        .args(["validate", "--cases-dir"])
        .arg(&cases)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert!(stdout.starts_with("FAIL"), "{stdout}");
    let report = std::fs::read_to_string(dir.join("out/report.md")).unwrap();
    assert!(report.contains("`xi_0_9` | 6.3513 | 6.3 | ± 0.1% | **FAIL**"), "{report}");
}

#[test]
fn expensive_cases_are_listed_as_not_run_with_their_cost() {
    let out = temp_dir!("not_run");
    let o = Command::new(SIM_NODE)
        .current_dir(repo_root())
        .args(["validate", "maxwell-demon", "falcon-regimes", "--budget-core-s", "60", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}");
    for id in ["maxwell-demon", "falcon-regimes"] {
        let line = stdout.lines().find(|l| l.contains(id)).unwrap();
        assert!(line.starts_with("not run") && line.contains(" h of one core"), "{line}");
    }
}

#[test]
fn bad_case_files_and_unknown_cases_exit_2_naming_the_problem() {
    let dir = temp_dir!("bad");
    std::fs::write(dir.join("bad.toml"), "id = \"bad\"\ntarget = 1\ntitle = \"t\"\nsource = \"s\"\n[measure]\nkind = \"analytic_constants\"\n[[expect]]\nquantity = \"xi_0_9\"\nthesis = 6.35\ntolerance = { one_of = [\"I\"] }\n").unwrap();
    let o = Command::new(SIM_NODE).args(["validate", "--cases-dir"]).arg(&dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bad.toml") && stderr.contains("xi_0_9"), "{stderr}");
    let o =
        Command::new(SIM_NODE).current_dir(repo_root()).args(["validate", "no-such-case"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr.contains("no case 'no-such-case'"), "{stderr}");
}

#[test]
fn every_shipped_case_and_sweep_file_loads() {
    let cases = sim_node::validation::Case::load_dir(&repo_root().join("recordings/validation")).unwrap();
    let targets: std::collections::BTreeSet<u32> = cases.iter().map(|c| c.target).collect();
    for t in [1, 2, 4, 6, 7, 13, 14, 16, 19, 23] {
        assert!(targets.contains(&t), "no case for PHYSICS.md §6 target {t}");
    }
    for c in &cases {
        assert!(c.measure.estimated_core_s().unwrap() > 0.0, "{}", c.id);
    }
    for e in std::fs::read_dir(repo_root().join("recordings/sweeps")).unwrap() {
        let p = e.unwrap().path();
        let spec = sim_node::sweep::SweepSpec::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(!spec.points().unwrap().is_empty());
    }
}

#[test]
fn engine_override_runs_the_event_engine_under_its_own_id_beside_the_dem_result() {
    let out = temp_dir!("engine");
    let run = |extra: &[&str]| {
        Command::new(SIM_NODE)
            .current_dir(repo_root())
            .args(["validate", "falcon-aggregate-quick", "--jobs", "1", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&["--engine", "event"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let line = stdout.lines().find(|l| l.contains(" falcon-aggregate-quick@event: [event]")).unwrap();
    // The event engine gives the thesis's regimes too (gas at η = 0.06, aggregate at 0.16).
    assert!(line.starts_with("pass"), "{line}");
    let stored = out.join("results/falcon-aggregate-quick@event.json");
    let r: sim_node::validation::CaseResult =
        serde_json::from_str(&std::fs::read_to_string(&stored).unwrap()).unwrap();
    assert_eq!(r.engine, "event");
    assert!(r
        .measurement
        .unwrap()
        .notes
        .iter()
        .all(|n| n.contains("event engine") && n.contains("events/s")));
    assert!(!out.join("results/falcon-aggregate-quick.json").exists(), "the DEM result file was written");
    // A run past its wall-clock limit stops with how far it got, and the case is an error
    // (the finished point files are removed first, or they would be reused).
    std::fs::remove_dir_all(out.join("work")).unwrap();
    let o = run(&["--engine", "event", "--max-run-wall-s", "1e-6"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    let line = stdout.lines().find(|l| l.contains("falcon-aggregate-quick@event")).unwrap();
    assert!(line.starts_with("ERROR") && line.contains("events/s") && line.contains("limit"), "{line}");
    let r: sim_node::validation::CaseResult =
        serde_json::from_str(&std::fs::read_to_string(&stored).unwrap()).unwrap();
    assert_eq!(r.status, sim_node::validation::CaseStatus::Error);
    assert!(r.checks.iter().all(|c| c.measured == "missing" && !c.pass), "{:?}", r.checks);
    assert_eq!(r.measurement.unwrap().errors.len(), 1);
    // A soft-sphere-only measurement refuses the event engine, naming the case.
    let o = Command::new(SIM_NODE)
        .current_dir(repo_root())
        .args(["validate", "binary-collision", "--engine", "event", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("binary-collision") && stderr.contains("soft-sphere"), "{stderr}");
}

#[test]
fn shipped_dem_results_stay_reusable_and_event_cases_name_their_engine() {
    // --reuse takes a stored result only if it was made from the case as it is now: the
    // engine field must not change the DEM cases' serialised form.
    let dir = repo_root().join("recordings/validation");
    let results = repo_root().join("docs/validation/results");
    let mut checked = 0;
    for c in sim_node::validation::Case::load_dir(&dir).unwrap() {
        let resolved = c.resolved(None).unwrap();
        let label = resolved.measure.engine_label();
        if c.id.ends_with("-event") {
            assert_eq!(label, "event", "{}", c.id);
        }
        let Ok(text) = std::fs::read_to_string(results.join(format!("{}.json", c.id))) else { continue };
        let r: sim_node::validation::CaseResult = serde_json::from_str(&text).unwrap();
        // "dem" today; results written before engines had short names say "soft-sphere …".
        let dem = r.engine == "dem" || r.engine.starts_with("soft-sphere");
        if dem && r.status != sim_node::validation::CaseStatus::NotRun {
            assert!(label == "dem" || label == "none", "{}: {label}", c.id);
            assert_eq!(r.case_json, serde_json::to_string(&resolved).unwrap(), "{}: not reusable", c.id);
            checked += 1;
        }
    }
    assert!(checked >= 5, "only {checked} DEM results checked");
}
