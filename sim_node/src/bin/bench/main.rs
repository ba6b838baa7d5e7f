//! Engine benchmark: the main SpaceGrains cell (A = 5 mm, L = 40 mm, R = 0.5 mm, f = 10 Hz,
//! ε = 0.9) at paper fidelity, timed over a fixed number of steps from a state warmed up
//! for 1 s of simulated time (the steady driven gas, not the random start).
//!
//! Prints one line per case: N, threads, particle-steps per second, real-time factor, and
//! where the time went. Warmed states are cached under `target/bench-cache/`.
//!
//! `--case NAME` runs a clustered case instead (issue 14): `iss-cluster` or `falcon-6800`,
//! from its stored warmed state in `recordings/bench/`, and prints the agreement with the
//! stored DEM references (see `sim_node::study::clustered`).

mod clustered;

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Parser;
use granular::event::EventEngine;
use granular::{CellPreset, Engine, EngineKind, Fidelity, GrainInit, SimConfig, SoftSphereEngine};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Time the engines: the soft-sphere DEM (or --engine event) on the main SpaceGrains cell, or
/// either engine on a clustered case (--case) against stored DEM references.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// Grain counts, comma separated. Above 4000 the box is made taller (L grows with N
    /// at the density of N = 4000, L = 40 mm) so the cost per grain can be compared.
    #[arg(long, value_delimiter = ',', default_value = "1000,4000")]
    n: Vec<usize>,
    /// Thread counts, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Timed steps per case (paper fidelity, dt = Δt_c/100).
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Simulated warm-up before timing (s); a whole number of drive periods keeps the piston
    /// phase at 0 at the start of the timed run.
    #[arg(long, default_value_t = 1.0)]
    warmup_s: f64,
    /// Fidelity of the warm-up (the timed run is always paper fidelity).
    #[arg(long, default_value = "fast", value_parser = parse_fidelity)]
    warmup_fidelity: Fidelity,
    /// Seed of the initial placement.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write each warmed state as a LAMMPS data file + parameter JSON into this folder.
    #[arg(long)]
    export_lammps: Option<PathBuf>,
    /// Cache folder for warmed states.
    #[arg(long, default_value = "target/bench-cache")]
    cache: PathBuf,
    /// Also print a hash of the final state's bits (positions, velocities, angular
    /// velocities, orientations), to check that an engine change or the thread count leaves
    /// the trajectory bit-identical.
    #[arg(long)]
    state_hash: bool,
    /// Engine: dem (the soft-sphere engine, timed over --steps) or event (the event-driven
    /// engine, warmed up by itself for --warmup-s and timed over --sim-s simulated seconds;
    /// prints events/s and the real-time factor).
    #[arg(long, default_value = "dem", value_parser = parse_engine)]
    engine: EngineKind,
    /// Simulated seconds timed per case with --engine event.
    #[arg(long, default_value_t = 2.0)]
    sim_s: f64,
    /// A clustered case instead of the main cell: iss-cluster (set S, N = 4000, ISS
    /// profile, clustered after 10 s) or falcon-6800 (Falcon replica, N = 6800, microgravity),
    /// run from its stored state with --engine (event or dem) and compared with the stored
    /// DEM references.
    #[arg(long)]
    case: Option<String>,
    /// With --case: seeds of the stored states (the first is run; all references are read).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    seeds: Vec<u64>,
    /// With --case: the window's length (s) instead of the case's (a smoke run).
    #[arg(long)]
    window_s: Option<f64>,
    /// With --case: the DEM's fidelity (paper, the thesis's step, or fast).
    #[arg(long, default_value = "paper", value_parser = parse_fidelity)]
    fidelity: Fidelity,
    /// With --case: make the stored states of --seeds (event-engine warm-up) and exit.
    #[arg(long)]
    warm_up: bool,
    /// With --case: run the DEM window from each seed's stored state and store it as the
    /// reference, then exit.
    #[arg(long)]
    write_reference: bool,
}

/// FNV-1a over the bits of every grain's state.
fn state_hash(e: &dyn Engine) -> u64 {
    let g = e.grains();
    let words = g
        .pos
        .iter()
        .chain(&g.vel)
        .chain(&g.omega)
        .flat_map(|v| [v.x, v.y, v.z])
        .chain(g.orientation.iter().flat_map(|q| [q.w, q.i, q.j, q.k]));
    words.fold(0xcbf2_9ce4_8422_2325_u64, |h, x| (h ^ x.to_bits()).wrapping_mul(0x100_0000_01b3))
}

fn parse_engine(s: &str) -> Result<EngineKind, String> {
    s.parse()
}

/// Times the event engine on one case: warm-up (not timed), then `sim_s` simulated seconds.
fn bench_event(args: &Args, n: usize) -> Result<()> {
    let cfg = case_config(n, args.seed);
    let mut e = EventEngine::new(cfg)?;
    let dt = e.dt_s();
    let t0 = Instant::now();
    e.run_steps((args.warmup_s / dt).round() as u64)?;
    let warm_s = t0.elapsed().as_secs_f64();
    let before = e.stats();
    let t1 = Instant::now();
    e.run_steps((args.sim_s / dt).round() as u64)?;
    let wall_s = t1.elapsed().as_secs_f64();
    let st = e.stats();
    let events = st.events() - before.events();
    let collisions = (st.pair + st.wall) - (before.pair + before.wall);
    println!(
        "engine=event case=main N={n} simulated_s={:.3} wall_s={wall_s:.3} real_time_factor={:.3} \
         events={events} events_per_s={:.3e} collisions_per_s={:.3e} pair={} wall={} cell={} recheck={} \
         stale={} tc_elastic={} warmup_wall_s={warm_s:.2} bytes_per_grain={}",
        args.sim_s,
        args.sim_s / wall_s,
        events as f64 / wall_s,
        collisions as f64 / wall_s,
        st.pair - before.pair,
        st.wall - before.wall,
        st.cell - before.cell,
        st.recheck - before.recheck,
        st.stale - before.stale,
        st.tc_elastic - before.tc_elastic,
        e.memory_bytes() / n.max(1),
    );
    if args.state_hash {
        println!("state_hash engine=event N={n} hash={:016x}", state_hash(&e));
    }
    Ok(())
}

fn parse_fidelity(s: &str) -> Result<Fidelity, String> {
    match s {
        "paper" => Ok(Fidelity::Paper),
        "fast" => Ok(Fidelity::Fast),
        other => Err(format!("unknown fidelity '{other}' (paper or fast)")),
    }
}

/// Main cell with `n` grains; above 4000 grains the gap L grows to keep N/V of set S.
fn case_config(n: usize, seed: u64) -> SimConfig {
    let gap = if n > 4000 { 0.040 * n as f64 / 4000.0 } else { 0.040 };
    let mut c = CellPreset::SpaceGrainsMain {
        n,
        piston_gap_m: gap,
        amplitude_m: 0.005,
        frequency_hz: 10.0,
        radius_m: 0.0005,
    }
    .config();
    c.cell.vessel_height_m = c.cell.vessel_height_m.max(gap + 0.020);
    c.seed = seed;
    c
}

#[derive(Serialize, Deserialize)]
struct Snapshot {
    n: usize,
    seed: u64,
    warmup_s: f64,
    fidelity: String,
    pos: Vec<[f64; 3]>,
    vel: Vec<[f64; 3]>,
    omega: Vec<[f64; 3]>,
}

fn warmed_state(args: &Args, n: usize) -> Result<Vec<GrainInit>> {
    let fid = format!("{:?}", args.warmup_fidelity).to_lowercase();
    // The cache key hashes the case configuration (and the crate version), so a changed case
    // never reuses a stale state; after engine changes, clear target/bench-cache.
    let key = format!("{}{:?}", env!("CARGO_PKG_VERSION"), case_config(n, args.seed));
    let hash =
        key.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
    let path =
        args.cache.join(format!("warm_N{n}_seed{}_{}s_{fid}_{hash:016x}.json", args.seed, args.warmup_s));
    let snap: Snapshot = if let Ok(text) = fs::read_to_string(&path) {
        serde_json::from_str(&text).with_context(|| format!("reading cached state {}", path.display()))?
    } else {
        let mut cfg = case_config(n, args.seed);
        cfg.integration.steps_per_contact = args.warmup_fidelity.steps_per_contact();
        let mut e = SoftSphereEngine::new(cfg)?;
        let steps = (args.warmup_s / e.dt_s()).round() as u64;
        eprintln!("warming up N = {n}: {steps} steps ({} s simulated, {fid} fidelity)…", args.warmup_s);
        let t0 = Instant::now();
        let chunk = (steps / 20).max(1);
        let mut done = 0;
        while done < steps {
            let k = chunk.min(steps - done);
            e.run_steps(k)?;
            done += k;
            eprint!("\r  {:>3}% ({:.0} s)", 100 * done / steps, t0.elapsed().as_secs_f64());
        }
        eprintln!();
        let g = e.grains();
        let snap = Snapshot {
            n,
            seed: args.seed,
            warmup_s: args.warmup_s,
            fidelity: fid,
            pos: g.pos.iter().map(|v| [v.x, v.y, v.z]).collect(),
            vel: g.vel.iter().map(|v| [v.x, v.y, v.z]).collect(),
            omega: g.omega.iter().map(|v| [v.x, v.y, v.z]).collect(),
        };
        fs::create_dir_all(&args.cache)?;
        fs::write(&path, serde_json::to_string(&snap)?)
            .with_context(|| format!("writing {}", path.display()))?;
        snap
    };
    if snap.pos.len() != n {
        bail!("cached state {} has {} grains, expected {n}", path.display(), snap.pos.len());
    }
    Ok((0..n)
        .map(|i| GrainInit {
            species: 0,
            pos: Vector3::from(snap.pos[i]),
            vel: Vector3::from(snap.vel[i]),
            omega: Vector3::from(snap.omega[i]),
        })
        .collect())
}

fn export_lammps(dir: &Path, n: usize, init: &[GrainInit], e: &SoftSphereEngine, args: &Args) -> Result<()> {
    fs::create_dir_all(dir)?;
    let c = e.config();
    let s = &c.species[0];
    let (z_lo, z_hi) = c.cell.z_extent_m();
    let mut f = fs::File::create(dir.join(format!("state_N{n}.data")))?;
    writeln!(f, "SpaceGrains main cell, warmed {} s (sim_node bench)\n", args.warmup_s)?;
    writeln!(f, "{n} atoms\n1 atom types\n")?;
    writeln!(f, "{:.9} {:.9} xlo xhi", -c.cell.width_x_m / 2.0, c.cell.width_x_m / 2.0)?;
    writeln!(f, "{:.9} {:.9} ylo yhi", -c.cell.width_y_m / 2.0, c.cell.width_y_m / 2.0)?;
    writeln!(f, "{z_lo:.9} {z_hi:.9} zlo zhi\n")?;
    writeln!(f, "Atoms # sphere\n")?;
    for (i, g) in init.iter().enumerate() {
        writeln!(
            f,
            "{} 1 {:.9e} {:.6} {:.12e} {:.12e} {:.12e}",
            i + 1,
            2.0 * s.radius_m,
            s.density_kg_m3,
            g.pos.x,
            g.pos.y,
            g.pos.z
        )?;
    }
    writeln!(f, "\nVelocities\n")?;
    for (i, g) in init.iter().enumerate() {
        writeln!(
            f,
            "{} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e}",
            i + 1,
            g.vel.x,
            g.vel.y,
            g.vel.z,
            g.omega.x,
            g.omega.y,
            g.omega.z
        )?;
    }
    let pp = e.contact_table().pair(0, 0);
    let pw = e.contact_table().wall(0);
    let params = serde_json::json!({
        "n": n,
        "dt_s": e.dt_s(),
        "steps": args.steps,
        "k_n_n_per_m": pp.k_n,
        "nu_grain_grain_kg_per_s": pp.nu,
        "nu_grain_wall_kg_per_s": pw.nu,
        "k_t_grain_grain_kg_per_s": pp.k_t,
        "k_t_grain_wall_kg_per_s": pw.k_t,
        "mu": pp.mu,
        "radius_m": s.radius_m,
        "density_kg_m3": s.density_kg_m3,
        "half_width_x_m": c.cell.width_x_m / 2.0,
        "half_width_y_m": c.cell.width_y_m / 2.0,
        "z_bottom_rest_m": -c.cell.piston_gap_m / 2.0,
        "z_top_rest_m": c.cell.piston_gap_m / 2.0,
        "amplitude_bottom_m": c.cell.bottom.amplitude_m,
        "amplitude_top_m": c.cell.top.amplitude_m,
        "frequency_hz": c.cell.frequency_hz,
        "phase_bottom_rad": c.cell.bottom.phase_rad,
        "phase_top_rad": c.cell.top.phase_rad,
        "t0_s": args.warmup_s,
    });
    fs::write(dir.join(format!("params_N{n}.json")), serde_json::to_string_pretty(&params)?)?;
    Ok(())
}

fn main() -> Result<()> {
    let args = Args::parse();
    if let Some(case) = &args.case {
        return clustered::run_case(&clustered::CaseRun {
            case,
            seeds: &args.seeds,
            engine: args.engine,
            fidelity: args.fidelity,
            window_s: args.window_s,
            warm_up: args.warm_up,
            write_reference: args.write_reference,
        });
    }
    if args.n.is_empty() || args.threads.is_empty() || args.steps == 0 {
        bail!("--n, --threads and --steps must be non-empty and positive");
    }
    if args.engine == EngineKind::Event {
        for &n in &args.n {
            bench_event(&args, n)?;
        }
        return Ok(());
    }
    for &n in &args.n {
        let init = warmed_state(&args, n)?;
        let cfg = case_config(n, args.seed);
        if let Some(dir) = &args.export_lammps {
            let e = SoftSphereEngine::from_grains(cfg.clone(), &init)?;
            export_lammps(dir, n, &init, &e, &args)?;
        }
        for &threads in &args.threads {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("bench-worker-{i}"))
                .build()?;
            let (wall_s, e) = pool.install(|| -> Result<(f64, SoftSphereEngine)> {
                let mut e = SoftSphereEngine::from_grains(cfg.clone(), &init)?;
                e.run_steps(200)?; // first neighbour build and page-in, not timed
                let t0 = Instant::now();
                e.run_steps(args.steps)?;
                Ok((t0.elapsed().as_secs_f64(), e))
            })?;
            let c = e.counters();
            let ps = (n as u64 * args.steps) as f64 / wall_s;
            let rtf = args.steps as f64 * e.dt_s() / wall_s;
            println!(
                "engine=sim_node case=main N={n} threads={threads} steps={} particle_steps_per_s={ps:.3e} \
                 real_time_factor={rtf:.3e} dt_s={:.3e} neighbor_builds={} forces_s={:.2} integrate_s={:.2} \
                 neighbor_s={:.2} sensors_s={:.2} bytes_per_grain={} neighbors_per_grain={:.2}",
                args.steps,
                e.dt_s(),
                c.neighbor_builds,
                c.forces_s,
                c.integrate_s,
                c.neighbor_s,
                c.sensors_s,
                e.memory_bytes() / n.max(1),
                2.0 * e.neighbor_pairs() as f64 / n.max(1) as f64
            );
            if args.state_hash {
                println!(
                    "state_hash N={n} threads={threads} steps={} hash={:016x}",
                    args.steps,
                    state_hash(&e)
                );
            }
        }
    }
    Ok(())
}
