//! `sim_node validate` and `sim_node sweep`: argument parsing and console output; the work
//! is in `sim_node::validation` and `sim_node::sweep`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use granular::EngineKind;
use sim_node::sweep::grid::{merge, run_point, run_points, write_spec, SweepSpec};
use sim_node::sweep::{bisect, slurm};
use sim_node::validation::runner::{run_case, summary_line, CaseStatus, RunOptions};
use sim_node::validation::{report, Case};

/// Arguments of `sim_node validate`.
#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// Case ids (file names in the cases folder without .toml); default: every case.
    cases: Vec<String>,
    /// Only the CI subset (cases with quick = true).
    #[arg(long)]
    quick: bool,
    /// Folder of the case files.
    #[arg(long, default_value = "recordings/validation")]
    cases_dir: PathBuf,
    /// Report folder (report.md, PNGs, results/, work/); the shipped report is docs/validation.
    #[arg(long, default_value = "out/validation")]
    out: PathBuf,
    /// Cases estimated to cost more than this many single-core seconds are listed as not run.
    #[arg(long, default_value_t = 900.0)]
    budget_core_s: f64,
    /// Worker threads for the runs inside a case (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Reuse results/<id>.json of an earlier run of the unchanged case (pass, fail or error)
    /// instead of running it again; delete the file to retry a case.
    #[arg(long)]
    reuse: bool,
    /// Run every selected case with this engine (dem | event) instead of the one its file
    /// names; a case run with another engine is stored as `<id>@<engine>`.
    #[arg(long, value_parser = parse_engine)]
    engine: Option<EngineKind>,
    /// Stop a run still going after this many wall-clock seconds (the case is reported as an
    /// error with how far the run got and its events/s); finished runs are kept.
    #[arg(long)]
    max_run_wall_s: Option<f64>,
}

fn parse_engine(s: &str) -> Result<EngineKind, String> {
    s.parse()
}

/// `sim_node sweep …`.
#[derive(Subcommand, Debug)]
pub enum SweepCommand {
    /// Run a sweep file into DIR (resumes if DIR already holds some of its points).
    Run {
        /// Sweep file (TOML, see recordings/sweeps/).
        spec: PathBuf,
        /// Result folder.
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Write a Slurm job array into this folder instead of running.
        #[arg(long)]
        slurm_export: Option<PathBuf>,
    },
    /// Resume the sweep in DIR (reads DIR/sweep.toml), skipping finished points.
    Resume {
        /// Result folder of an earlier `sweep run`.
        dir: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Run one grid point (a Slurm array task); returns at once if it is already done.
    Point {
        /// Sweep file.
        spec: PathBuf,
        /// Point index (0-based, `$SLURM_ARRAY_TASK_ID`).
        #[arg(long)]
        index: usize,
        /// Result folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Collect the point files of DIR into results.csv and results.json (exit 1 if some are missing).
    Merge {
        /// Result folder.
        dir: PathBuf,
    },
}

fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

fn progress(line: &str) {
    eprintln!("  {line}");
}

/// `sim_node validate`: exit 0 when every case run passes, 1 when one fails, 2 on bad input.
pub fn validate(args: ValidateArgs) -> i32 {
    match validate_inner(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            2
        }
    }
}

fn validate_inner(args: ValidateArgs) -> Result<i32> {
    let all =
        Case::load_dir(&args.cases_dir).with_context(|| format!("cases in {}", args.cases_dir.display()))?;
    let selected: Vec<&Case> = if !args.cases.is_empty() {
        let mut v = Vec::new();
        for id in &args.cases {
            match all.iter().find(|c| &c.id == id) {
                Some(c) => v.push(c),
                None => bail!(
                    "no case '{id}' in {} (cases: {})",
                    args.cases_dir.display(),
                    all.iter().map(|c| c.id.as_str()).collect::<Vec<_>>().join(", ")
                ),
            }
        }
        v
    } else if args.quick {
        all.iter().filter(|c| c.quick).collect()
    } else {
        all.iter().collect()
    };
    if !(args.budget_core_s.is_finite() && args.budget_core_s >= 0.0) {
        bail!("--budget-core-s {}: must be a number ≥ 0", args.budget_core_s);
    }
    let opts = RunOptions {
        out_dir: args.out.clone(),
        budget_core_s: args.budget_core_s,
        jobs: args.jobs.unwrap_or_else(cores).max(1),
        reuse: args.reuse,
        engine: args.engine,
        max_run_wall_s: args.max_run_wall_s,
    };
    let mut results = Vec::new();
    for case in &selected {
        let r = run_case(case, &opts, &progress).with_context(|| format!("case {}", case.id))?;
        println!("{}", summary_line(&r));
        results.push(r);
    }
    // Results of the same cases run earlier with another engine (`--engine`, ids `<id>@<engine>`)
    // stay in the report beside them, when stored for the unchanged case.
    for case in &selected {
        for kind in [EngineKind::Dem, EngineKind::Event] {
            if let Some(r) = stored_other_engine(case, kind, &opts) {
                if !results.iter().any(|x| x.id == r.id) {
                    println!("{} (stored)", summary_line(&r));
                    results.push(r);
                }
            }
        }
    }
    results.sort_by(|a, b| (a.target, &a.id).cmp(&(b.target, &b.id)));
    let (figures, note) = figures(&args.out, &results);
    let mut command = String::from("sim_node validate");
    if args.quick {
        command.push_str(" --quick");
    }
    if let Some(k) = args.engine {
        command.push_str(&format!(" --engine {}", k.name()));
    }
    for c in &args.cases {
        command.push(' ');
        command.push_str(c);
    }
    command.push_str(&format!(" --out {}", args.out.display()));
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| {
            l.split_whitespace().next().map(|x| format!(", load average {x} when the report was written"))
        })
        .unwrap_or_default();
    let context = format!(
        "Machine: {} cores{load}; build: {}.",
        cores(),
        if cfg!(debug_assertions) { "dev profile (engine at opt-level 3)" } else { "release" }
    );
    report::write_report(&args.out, &results, &figures, note.as_deref(), &command, &context)?;
    println!("report: {}", args.out.join("report.md").display());
    let bad = results.iter().any(|r| matches!(r.status, CaseStatus::Fail | CaseStatus::Error));
    Ok(if bad { 1 } else { 0 })
}

/// The stored result of `case` run with `kind` when that is another engine than the case's
/// own (`results/<id>@<kind>.json`), if it was made from the case as it is now.
fn stored_other_engine(
    case: &Case,
    kind: EngineKind,
    opts: &RunOptions,
) -> Option<sim_node::validation::CaseResult> {
    let resolved = case.resolved(Some(kind)).ok()?;
    if resolved.id == case.id || opts.engine.is_some_and(|k| k == kind) {
        return None;
    }
    let path = opts.out_dir.join("results").join(format!("{}.json", resolved.id));
    let r: sim_node::validation::CaseResult =
        serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    let json = serde_json::to_string(&resolved).ok()?;
    (r.case_json == json && matches!(r.status, CaseStatus::Pass | CaseStatus::Fail)).then_some(r)
}

#[cfg(feature = "plots")]
fn figures(
    dir: &Path,
    results: &[sim_node::validation::CaseResult],
) -> (Vec<report::FigureRef>, Option<String>) {
    use sim_node::validation::plots;
    if plots::register_font().is_none() {
        return (
            Vec::new(),
            Some("Figures not drawn: no TrueType font found (set SPACEGRAINS_FONT to a .ttf file).".into()),
        );
    }
    match plots::draw_all(dir, results) {
        Ok(f) => (f.into_iter().map(|f| (f.file, f.caption)).collect(), None),
        Err(e) => (Vec::new(), Some(format!("Figures not drawn: {e}."))),
    }
}

#[cfg(not(feature = "plots"))]
fn figures(
    _dir: &Path,
    _results: &[sim_node::validation::CaseResult],
) -> (Vec<report::FigureRef>, Option<String>) {
    (Vec::new(), Some("Figures not drawn: sim_node was built without the `plots` feature.".into()))
}

/// `sim_node sweep …`: exit 0 on success, 1 when a merge finds missing points, 2 on errors.
pub fn sweep(cmd: SweepCommand) -> i32 {
    match sweep_inner(cmd) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            2
        }
    }
}

fn run_spec(dir: &Path, spec: &SweepSpec, jobs: usize) -> Result<i32> {
    if let Some(b) = &spec.bisect {
        let out = bisect::bisect(dir, &spec.base, b, jobs, None, &progress)?;
        println!(
            "bisection {}: gas at N = {}, clustered at N = {}, threshold N ≈ {} ({} evaluations)",
            spec.name,
            out.n_gas,
            out.n_clustered,
            out.threshold_n(),
            out.evaluations.len()
        );
    } else {
        let points = spec.points()?;
        let (res, skipped) = run_points(dir, &points, jobs, None, &progress)?;
        println!(
            "sweep {}: {} points, {} run now, {} already done",
            spec.name,
            points.len(),
            res.len() - skipped,
            skipped
        );
    }
    let (found, missing) = merge(dir)?;
    println!("merged {} points into {}", found.len(), dir.join("results.csv").display());
    Ok(if missing.is_empty() { 0 } else { 1 })
}

fn sweep_inner(cmd: SweepCommand) -> Result<i32> {
    match cmd {
        SweepCommand::Run { spec, out, jobs, slurm_export } => {
            let s = SweepSpec::load(&spec)?;
            if let Some(dir) = slurm_export {
                let exe = std::env::current_exe().context("path of the sim_node executable")?;
                let e = slurm::export(&dir, &s, &exe)?;
                println!(
                    "slurm: {} array tasks (time limit {} s each) in {}; submit with {}",
                    e.array_len,
                    e.time_limit_s,
                    dir.display(),
                    dir.join("submit.sh").display()
                );
                return Ok(0);
            }
            let existing = out.join("sweep.toml");
            if existing.exists() {
                let old = SweepSpec::load(&existing)?;
                if old != s {
                    bail!("{} holds a different sweep ('{}'); use another --out", out.display(), old.name);
                }
            } else {
                write_spec(&out, &s)?;
            }
            run_spec(&out, &s, jobs.unwrap_or_else(cores))
        }
        SweepCommand::Resume { dir, jobs } => {
            let s = SweepSpec::load(&dir.join("sweep.toml"))?;
            run_spec(&dir, &s, jobs.unwrap_or_else(cores))
        }
        SweepCommand::Point { spec, index, out } => {
            let s = SweepSpec::load(&spec)?;
            let points = s.points()?;
            let Some(p) = points.get(index) else {
                bail!(
                    "--index {index}: the sweep has {} points (0–{})",
                    points.len(),
                    points.len().saturating_sub(1)
                );
            };
            if sim_node::sweep::load_point(&out, p).is_some() {
                println!("point {} already done", p.key);
                return Ok(0);
            }
            let r = run_point(&out, p, None)?;
            println!("point {}: regime {} in {:.1} s", p.key, r.observables.regime, r.observables.wall_s);
            Ok(0)
        }
        SweepCommand::Merge { dir } => {
            let (found, missing) = merge(&dir)?;
            println!("merged {} points into {}", found.len(), dir.join("results.csv").display());
            if !missing.is_empty() {
                eprintln!("missing points: {}", missing.join(", "));
                return Ok(1);
            }
            Ok(0)
        }
    }
}
