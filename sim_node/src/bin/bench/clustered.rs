//! `bench --case`: the clustered cases of issue 14 (`sim_node::study::clustered`), run from
//! their stored warmed states, with the agreement against the stored DEM references.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use granular::{EngineKind, Fidelity};
use sim_node::study::clustered::{
    bench_dir, clustered_case, read_reference, read_state, reference_path, run_window, state_path,
    write_state, CaseSetup, DemReference, StoredState,
};
use sim_node::study::window::{agreement, WindowObservables};

/// What `--case` was asked to do.
pub struct CaseRun<'a> {
    /// The case's name.
    pub case: &'a str,
    /// Seeds of the stored states (the first is timed and compared; the others give the DEM
    /// seed-to-seed spread).
    pub seeds: &'a [u64],
    /// Engine of the timed window.
    pub engine: EngineKind,
    /// Fidelity of a DEM window (paper by default: the thesis's step).
    pub fidelity: Fidelity,
    /// Window length instead of the case's (a smoke run).
    pub window_s: Option<f64>,
    /// Make the stored states (event-engine warm-up) instead of loading them.
    pub warm_up: bool,
    /// Run the DEM window of every seed and store it as the reference.
    pub write_reference: bool,
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn print_window(label: &str, w: &WindowObservables) {
    let events = w
        .events
        .map_or(String::new(), |e| format!(" events={e} events_per_s={:.3e}", e as f64 / w.wall_s.max(1e-9)));
    println!(
        "case={label} engine={} N={} simulated_s={:.3} wall_s={:.2} real_time_factor={:.3e} \
         particle_steps_per_s={:.3e}{events} regime={} t_z={:.2} cluster_fraction={:.3} phi_l={:.3} caged={:.3} \
         temperature_j={:.4e} power_w={:.4e},{:.4e} side_impacts_per_s={:.0} piston_impacts_per_s={:.0}",
        w.engine,
        w.n,
        w.simulated_s,
        w.wall_s,
        w.real_time_factor(),
        (w.n as u64 * w.steps) as f64 / w.wall_s.max(1e-9),
        w.regime,
        w.t_z,
        w.cluster_fraction,
        w.cluster_packing_fraction,
        w.caged_fraction,
        w.temperature_j,
        w.power_w[0],
        w.power_w[1],
        w.side_impacts_per_s,
        w.piston_impacts_per_s,
    );
}

fn load_state(dir: &Path, case: &str, seed: u64) -> Result<StoredState> {
    let path = state_path(dir, case, seed);
    read_state(&path)
        .with_context(|| format!("no usable stored state (make it with: bench --case {case} --warm-up)"))
}

/// Makes the stored state and, or, the DEM reference of each seed.
fn make_stored(run: &CaseRun<'_>, setup_of: &dyn Fn(u64) -> Result<CaseSetup>, dir: &Path) -> Result<()> {
    for &seed in run.seeds {
        let setup = setup_of(seed)?;
        let name = setup.case.name;
        if run.warm_up {
            eprintln!(
                "warming up {name} (seed {seed}) with the event engine: {} s simulated…",
                setup.case.warmup_s
            );
            let state = setup.warm_up(|t| eprint!("\r  t = {t:.1} s"))?;
            eprintln!();
            let path = state_path(dir, name, seed);
            write_state(&path, &state)?;
            eprintln!("wrote {} (state {})", path.display(), state.hash());
        }
        if run.write_reference {
            let state = load_state(dir, name, seed)?;
            let window_s = run.window_s.unwrap_or(setup.case.window_s);
            eprintln!("DEM reference of {name} seed {seed}: {window_s} s at {:?} fidelity…", run.fidelity);
            let window = run_window(&setup, EngineKind::Dem, &state, run.window_s)?;
            print_window(&format!("{name}-seed{seed}"), &window);
            let reference = DemReference {
                state_hash: state.hash(),
                fidelity: format!("{:?}", run.fidelity).to_lowercase(),
                window,
            };
            let out = reference_path(dir, name, seed);
            sim_node::study::write_atomic(&out, serde_json::to_string_pretty(&reference)?.as_bytes())?;
            eprintln!("wrote {}", out.display());
        }
    }
    Ok(())
}

/// Runs `run`.
pub fn run_case(run: &CaseRun<'_>) -> Result<()> {
    let case = clustered_case(run.case)?;
    let dir = bench_dir(&repo_root());
    let protocols = repo_root().join("recordings").join("protocols");
    let Some(&seed) = run.seeds.first() else { bail!("--seeds must name at least one seed") };
    let setup_of = |s: u64| -> Result<CaseSetup> { Ok(CaseSetup::new(case, &protocols, run.fidelity, s)?) };
    if run.warm_up || run.write_reference {
        return make_stored(run, &setup_of, &dir);
    }
    let setup = setup_of(seed)?;
    let state = load_state(&dir, case.name, seed)?;
    let window = run_window(&setup, run.engine, &state, run.window_s)?;
    print_window(&format!("{}-seed{seed}", case.name), &window);
    let mut refs = Vec::new();
    for &s in run.seeds {
        match read_reference(&reference_path(&dir, case.name, s)) {
            Ok(r) => refs.push(r),
            Err(e) => println!("agreement: no DEM reference for seed {s} ({e})"),
        }
    }
    let Some(first) = refs.first() else { return Ok(()) };
    if first.state_hash != state.hash() {
        bail!(
            "the DEM reference {} was made from another state than {}",
            reference_path(&dir, case.name, seed).display(),
            state_path(&dir, case.name, seed).display()
        );
    }
    if (window.simulated_s - first.window.simulated_s).abs() > 1e-9 {
        println!(
            "agreement: (a window of {:.3} s against the references' {:.3} s: the figures only show that it runs)",
            window.simulated_s, first.window.simulated_s
        );
    }
    let fidelity = first.fidelity.clone();
    let dem: Vec<WindowObservables> = refs.into_iter().map(|r| r.window).collect();
    println!(
        "agreement of {} with the DEM ({fidelity} fidelity, {} reference(s)):",
        window.engine,
        dem.len()
    );
    println!("| quantity | {} | dem | tolerance | holds |", window.engine);
    println!("|---|---|---|---|---|");
    for row in agreement(&window, &dem)? {
        let holds = match row.holds {
            Some(true) => "yes",
            Some(false) => "**no**",
            None => "n/a",
        };
        println!("| {} | {} | {} | {} | {holds} |", row.quantity, row.event, row.dem, row.rule);
    }
    Ok(())
}
