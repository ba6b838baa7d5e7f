//! `sim_node`: runs an experiment protocol on the simulated SpaceGrains instrument and
//! records every sensor stream into an MCAP file (rosbag2 convention), no server needed.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use msgs::catalogue::{Catalogue, Direction, TopicKey};
use msgs::spacegrains_msgs::ProtocolEvent;
use sim_node::bus::{Fanout, Pace, Pacer, PacingState, BUS_CHUNK_S};
use sim_node::engine::{build_engine, EngineKind, Fidelity};
use sim_node::instrument::camera::CameraConfig;
use sim_node::instrument::gravity::GravityProfile;
use sim_node::instrument::twin::{Instrument, InstrumentConfig};
use sim_node::protocol::{Observation, Protocol};
use sim_node::record::{McapSink, ProtocolEventOut, RunReport};
use sim_node::run::describe_command;

mod sim_node_bus;
mod study;

/// The SpaceGrains digital twin.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a protocol (TOML, see docs/protocols.md) and write DIR/<name>.mcap plus a JSON
    /// report beside it. Exit code 0: every check held; 1: a check failed, or the twin refused
    /// one of the protocol's own commands (the run stops there; the reason is in the summary
    /// and the report); 2: bad input (nothing ran); 3: the run stopped on an error (the
    /// recording is finished up to it); 130: interrupted (Ctrl-C; the recording is finished
    /// cleanly).
    Run {
        /// Protocol file, e.g. recordings/protocols/quick-start.toml.
        protocol: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Seed (overrides the protocol's).
        #[arg(long)]
        seed: Option<u64>,
        /// Time step: paper (Δt_c/100) or fast (Δt_c/25); overrides the protocol's.
        #[arg(long, value_parser = parse_fidelity)]
        fidelity: Option<Fidelity>,
        /// Worker threads (results are identical whatever the number).
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Engine: dem (soft spheres, the thesis's model) or event (event-driven hard spheres,
        /// fast enough for real time); overrides the protocol's `[engine] kind`. Default: the
        /// protocol's, else event under realtime pace and dem otherwise.
        #[arg(long, value_parser = parse_engine)]
        engine: Option<EngineKind>,
        #[command(flatten)]
        bus: BusArgs,
        /// Stop at this simulated time (s) instead of the protocol's end (short runs, e.g. the
        /// reference recordings); the checks are evaluated on what ran.
        #[arg(long, value_name = "T_S", value_parser = parse_until)]
        until: Option<f64>,
        #[command(flatten)]
        rerun: RerunArgs,
    },
    /// Validate a protocol as `run` would, without running it: the file, the cell and its
    /// grain placement, the gravity profile, the recording rates, and every drive command of
    /// the timeline through the drive's own validation (envelope, ramps, queue). Prints the
    /// drive commands as the twin will apply them. Exit 0: `run` would start; 2: refused,
    /// with the line and the field.
    Check {
        /// Protocol file.
        protocol: PathBuf,
    },
    /// Run validation cases against the thesis and write the report (exit 1 if one fails).
    Validate(study::ValidateArgs),
    /// Parameter sweeps: run, resume, export to Slurm, merge.
    #[command(subcommand)]
    Sweep(study::SweepCommand),
}

/// The bus options of `run` (docs/ICD.md "DDS", "Commands and pacing").
#[derive(clap::Args, Debug, Clone)]
struct BusArgs {
    /// Also publish on ROS 2 over DDS (domain from ROS_DOMAIN_ID, default 0) and take drive
    /// commands from `<ns>/drive/command` and the `<ns>/drive/set` service.
    #[arg(long)]
    ros2: bool,
    /// Also publish over Zenoh (rmw_zenoh key convention) with this Zenoh configuration file.
    #[arg(long, value_name = "CONFIG")]
    zenoh: Option<PathBuf>,
    /// ROS node name.
    #[arg(long, default_value = "spacegrains_twin")]
    node_name: String,
    /// Namespace of the node and of its topics (`/clock` and `/diagnostics` stay global).
    #[arg(long, default_value = msgs::catalogue::DEFAULT_NAMESPACE)]
    namespace: String,
    /// max: as fast as the engine runs; realtime: simulated time never runs ahead of the wall
    /// clock (lag and real-time factor in /diagnostics). Default: realtime with --ros2 or
    /// --zenoh, max without a bus.
    #[arg(long, value_parser = parse_pace)]
    pace: Option<Pace>,
    /// With a bus: seconds to wait after joining it before the first step, so that peers
    /// (recorders, ground software) discover the node and receive the very first messages.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    bus_wait_s: f64,
}

fn parse_pace(s: &str) -> Result<Pace, String> {
    match s {
        "max" => Ok(Pace::Max),
        "realtime" => Ok(Pace::Realtime),
        other => Err(format!("unknown pace '{other}': max or realtime")),
    }
}

/// Live views in Rerun (needs the `rerun` feature). They get what the recording gets; the
/// decimation options thin only what the viewer gets.
#[derive(clap::Args, Debug)]
struct RerunArgs {
    /// Save the views into an .rrd file as the run goes.
    #[arg(long, value_name = "FILE.rrd")]
    rerun_save: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default rerun+http://127.0.0.1:9876/proxy, or HOST:PORT).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    rerun_connect: Option<String>,
    /// Viewer decimation: show every k-th grains frame.
    #[arg(long, default_value_t = 1, value_name = "K")]
    rerun_grains_every: u32,
    /// Viewer decimation: at most this many camera images per second and camera (0: all).
    #[arg(long, default_value_t = 0.0, value_name = "HZ")]
    rerun_image_hz: f64,
    /// Viewer decimation: at most this many points per second on each plot (0: all).
    #[arg(long, default_value_t = 0.0, value_name = "HZ")]
    rerun_scalar_hz: f64,
}

#[cfg(feature = "rerun")]
mod rerun_tap {
    //! The Rerun logger as a [`MessageTap`] of the recording.
    use std::collections::BTreeMap;

    use anyhow::Result;
    use bridge::rerun_sink::{RerunLogger, RerunOptions, RerunTarget};
    use msgs::catalogue::Catalogue;
    use sim_node::record::MessageTap;

    use super::RerunArgs;

    struct Tap(RerunLogger);

    impl MessageTap for Tap {
        fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<()> {
            Ok(self.0.metadata(name, values)?)
        }
        fn message(&mut self, topic: &str, t_ns: u64, cdr: &[u8]) -> Result<()> {
            Ok(self.0.message(topic, t_ns as i64, cdr)?)
        }
        fn finish(&mut self) -> Result<()> {
            Ok(self.0.flush()?)
        }
    }

    /// The taps asked for on the command line.
    pub fn open(args: &RerunArgs, catalogue: &Catalogue) -> Result<Vec<Box<dyn MessageTap>>> {
        let options = RerunOptions {
            grains_every: args.rerun_grains_every,
            image_rate_hz: args.rerun_image_hz,
            scalar_rate_hz: args.rerun_scalar_hz,
            ..RerunOptions::default()
        };
        let mut taps: Vec<Box<dyn MessageTap>> = Vec::new();
        if let Some(path) = &args.rerun_save {
            taps.push(Box::new(Tap(RerunLogger::new(
                &RerunTarget::Save(path.clone()),
                catalogue,
                options.clone(),
            )?)));
        }
        if let Some(addr) = &args.rerun_connect {
            taps.push(Box::new(Tap(RerunLogger::new(
                &RerunTarget::connect(Some(addr)),
                catalogue,
                options,
            )?)));
        }
        Ok(taps)
    }
}

#[cfg(not(feature = "rerun"))]
mod rerun_tap {
    use anyhow::{bail, Result};
    use msgs::catalogue::Catalogue;
    use sim_node::record::MessageTap;

    use super::RerunArgs;

    /// Without the `rerun` feature: an error if a Rerun option was given.
    pub fn open(args: &RerunArgs, _catalogue: &Catalogue) -> Result<Vec<Box<dyn MessageTap>>> {
        if args.rerun_save.is_some() || args.rerun_connect.is_some() {
            bail!("this sim_node was built without the `rerun` feature (cargo build -p sim_node --features rerun)");
        }
        Ok(Vec::new())
    }
}

fn parse_until(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 => Ok(t),
        _ => Err(format!("--until {s:?}: expected a simulated time in seconds > 0")),
    }
}

fn parse_fidelity(s: &str) -> Result<Fidelity, String> {
    match s {
        "paper" => Ok(Fidelity::Paper),
        "fast" => Ok(Fidelity::Fast),
        other => Err(format!("unknown fidelity '{other}': paper or fast")),
    }
}

fn parse_engine(s: &str) -> Result<EngineKind, String> {
    s.parse()
}

fn main() {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Check { protocol } => match check(&protocol) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("error: {e:#}");
                2
            }
        },
        Command::Validate(args) => study::validate(args),
        Command::Sweep(cmd) => study::sweep(cmd),
        Command::Run { protocol, out, seed, fidelity, threads, engine, bus, until, rerun } => {
            match run(protocol, out, seed, fidelity, threads, engine, bus, until, &rerun) {
                Ok(code) => code,
                Err(e) => {
                    eprintln!("error: {e:#}");
                    2
                }
            }
        }
    };
    std::process::exit(code);
}

/// What `run` does before its first step, without writing anything: the protocol, the
/// engine configuration, the gravity profile and the engine (its grain placement).
fn check(path: &std::path::Path) -> Result<()> {
    let proto = Protocol::load(path)?;
    let cfg = proto.sim_config(None, None)?;
    let gravity = gravity_of(&proto)?;
    gravity.build(cfg.seed).context("[gravity]")?;
    let kind = proto.engine().kind.unwrap_or(EngineKind::Dem);
    build_engine(kind, cfg).context("placing the grains")?;
    println!("{}: ok ({}, {:.3} s simulated)", path.display(), proto.name(), proto.duration_s());
    for c in &proto.schedule().commands {
        println!("  {}", describe_command(c));
    }
    Ok(())
}

/// The protocol's `[gravity]` table as a typed profile.
fn gravity_of(proto: &Protocol) -> Result<GravityProfile> {
    toml::Value::Table(proto.gravity().clone()).try_into().map_err(|e| anyhow::anyhow!("[gravity]: {e}"))
}

#[allow(clippy::too_many_arguments)] // one per `run` option group
fn run(
    path: PathBuf,
    out: PathBuf,
    seed: Option<u64>,
    fidelity: Option<Fidelity>,
    threads: usize,
    engine_kind: Option<EngineKind>,
    bus: BusArgs,
    until: Option<f64>,
    rerun: &RerunArgs,
) -> Result<i32> {
    let proto = Protocol::load(&path)?;
    if !(0.0..=600.0).contains(&bus.bus_wait_s) {
        anyhow::bail!("--bus-wait-s {}: expected 0 to 600 seconds", bus.bus_wait_s);
    }
    let on_bus = bus.ros2 || bus.zenoh.is_some();
    let pace = bus.pace.unwrap_or(if on_bus { Pace::Realtime } else { Pace::Max });
    let kind = engine_kind.or(proto.engine().kind).unwrap_or(match pace {
        Pace::Realtime => EngineKind::Event,
        Pace::Max => EngineKind::Dem,
    });
    let cfg = proto.sim_config(fidelity, seed)?;
    let seed = cfg.seed;
    let fid = if cfg.integration.steps_per_contact >= 100.0 { "paper" } else { "fast" };
    let gravity = gravity_of(&proto)?;
    let g_engine = gravity.build(seed).context("[gravity]")?;
    let g_topic = gravity.build(seed).context("[gravity]")?;
    let rec = proto.recording();
    let mut icfg = InstrumentConfig { envelope: *proto.motor_envelope(), ..InstrumentConfig::default() };
    if rec.cameras {
        icfg.cameras = Some(CameraConfig {
            width_px: rec.camera_width_px,
            height_px: rec.camera_height_px,
            frame_rate_hz: rec.camera_fps,
            ..CameraConfig::default()
        });
    }
    icfg.accelerometer.sample_rate_hz = if rec.accelerometers { rec.accelerometer_rate_hz } else { 0.0 };
    icfg.force.sample_rate_hz = if rec.force_sensors { rec.force_sensor_rate_hz } else { 0.0 };
    icfg.force.walls = rec.force_sensor_walls.iter().map(|w| w.name()).collect();
    icfg.rates.science_hz = if rec.science { rec.science_rate_hz } else { 0.0 };
    icfg.rates.drive_state_hz = if rec.drive_state { rec.drive_state_rate_hz } else { 0.0 };
    icfg.rates.grains_hz = if rec.grains { rec.grains_rate_hz } else { 0.0 };

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("engine-worker-{i}"))
        .build()?;
    // Build the engine (placement can still refuse) before anything is written.
    let engine = pool.install(|| build_engine(kind, cfg.clone()))?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let stem = path.file_stem().map_or("run".into(), |s| s.to_string_lossy().to_string());
    let mcap_path = out.join(format!("{stem}.mcap"));
    let catalogue = Catalogue::new(&bus.namespace).context("--namespace")?;
    // Register the topics that have a source in this run (walls with a sensor, cameras if on).
    let sensor_walls: Vec<String> = icfg.force.walls.clone();
    let cameras_on = icfg.cameras.is_some();
    let grains_on = icfg.rates.grains_hz > 0.0;
    let keys: Vec<_> = catalogue
        .by_direction(Direction::Published)
        .map(|s| s.key)
        .filter(|k| match k {
            TopicKey::WallForce(w) | TopicKey::WallForceSamples(w) | TopicKey::WallImpacts(w) => {
                sensor_walls.iter().any(|n| n == w.as_str())
            }
            TopicKey::CameraImage(_) | TopicKey::CameraInfo(_) => cameras_on,
            TopicKey::CellGrains => grains_on,
            _ => true,
        })
        // Commands received from the bus are recorded too.
        .chain(on_bus.then_some(TopicKey::DriveCommand))
        .collect();
    let options = bridge::RecorderOptions {
        chunk_size_bytes: u64::from(rec.chunk_size_kib.max(1)) * 1024,
        // zstd's fastest level: the camera frames dominate the bytes and level 3 cost about a
        // quarter of the run's CPU time (docs/decisions/0005-event-driven-engine.md).
        zstd_level: sim_node::record::ZSTD_LEVEL,
        ..bridge::RecorderOptions::default()
    };
    let transports = sim_node_bus::open_transports(&bus, &catalogue)?;
    let mut mcap = McapSink::create(&mcap_path, catalogue.clone(), &keys, options)?;
    for tap in rerun_tap::open(rerun, &catalogue)? {
        mcap.add_tap(tap);
    }
    let mut sink = Fanout::new(mcap, transports, catalogue);
    let mut meta = BTreeMap::new();
    meta.insert("protocol".into(), proto.name().to_string());
    meta.insert("protocol_file".into(), path.display().to_string());
    meta.insert("seed".into(), seed.to_string());
    meta.insert("engine".into(), kind.name().into());
    meta.insert("fidelity".into(), fid.into());
    meta.insert("software_version".into(), env!("CARGO_PKG_VERSION").into());
    // The cell's fixed dimensions, for 3-D views of the recording (docs/ICD.md).
    let cell = &cfg.cell;
    meta.insert("cell_width_x_m".into(), cell.width_x_m.to_string());
    meta.insert("cell_width_y_m".into(), cell.width_y_m.to_string());
    meta.insert("cell_vessel_height_m".into(), cell.vessel_height_m.to_string());
    meta.insert("cell_piston_gap_m".into(), cell.piston_gap_m.to_string());
    meta.insert("cell_motion".into(), format!("{:?}", cell.motion));
    meta.insert("pace".into(), pace.name().into());
    sink.mcap.metadata("spacegrains", meta)?;
    if on_bus && bus.bus_wait_s > 0.0 {
        std::thread::sleep(std::time::Duration::from_secs_f64(bus.bus_wait_s));
    }

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second Ctrl-C while finishing falls back to the default handler's behaviour.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let duration = until.map_or(proto.duration_s(), |t| t.min(proto.duration_s()));
    let grains = cfg.grain_count();
    let t_wall = Instant::now();
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {msg} ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut progress = (0u64, 0.0f64);
    let mut pacing = PacingState::default();
    // The first of the protocol's own commands that the twin refused: the run stops there.
    let mut refused: Option<String> = None;
    let result: Result<(Instrument, bool), anyhow::Error> = pool.install(|| {
        let mut inst = Instrument::new(engine, icfg, Some((Box::new(g_topic), Box::new(g_engine))), seed)?;
        inst.start_at_rest();
        let commands = proto.schedule().commands.clone();
        let mut next_cmd = 0;
        // On a bus, chunks end on whole milliseconds of simulated time: the points where the
        // bus is polled and received commands take effect.
        let chunk = if on_bus { BUS_CHUNK_S } else { (duration / 200.0).clamp(1e-4, 0.05) };
        let mut pacer = Pacer::new(pace, inst.time_s());
        if on_bus || pace == Pace::Realtime {
            sink.pacing = Some((pace, pacer.state));
        }
        let mut interrupted = false;
        let dt = inst.engine().dt_s();
        let to_step = |t: f64| (t / dt).round().max(0.0) as u64;
        let end_step = to_step(duration);
        while inst.engine().step_index() < end_step {
            while next_cmd < commands.len() && to_step(commands[next_cmd].t_s) <= inst.engine().step_index() {
                let applied =
                    sim_node::run::apply_scheduled(&proto, &commands[next_cmd], &mut inst, &mut sink)?;
                next_cmd += 1;
                if let Err(r) = applied {
                    refused = Some(r.to_string());
                    return Ok((inst, false));
                }
            }
            sim_node::bus::service_commands(&mut inst, &mut sink)?;
            let chunk_end = if on_bus {
                ((inst.time_s() / chunk + 1e-6).floor() + 1.0) * chunk
            } else {
                inst.time_s() + chunk
            };
            let next_t = commands.get(next_cmd).map_or(duration, |c| c.t_s).min(chunk_end).min(duration);
            // Always advance at least one step (a target within half a step rounds to now).
            let next_t = next_t.max(inst.time_s() + dt);
            inst.run_until(next_t, &mut sink)?;
            let sim = inst.time_s();
            progress = (inst.engine().step_index(), sim);
            pacer.after_chunk(sim);
            pacing = pacer.state;
            if sink.pacing.is_some() {
                sink.pacing = Some((pace, pacing));
            }
            let rtf = sim / t_wall.elapsed().as_secs_f64().max(1e-9);
            bar.set_position((1000.0 * sim / duration) as u64);
            if pace == Pace::Realtime {
                bar.set_message(format!(
                    "t = {sim:.3}/{duration:.3} s  RTF {rtf:.2e}  lag {:.2} s",
                    pacing.lag_s
                ));
            } else {
                bar.set_message(format!("t = {sim:.3}/{duration:.3} s  RTF {rtf:.2e}"));
            }
            if stop.load(Ordering::SeqCst) {
                interrupted = true;
                break;
            }
        }
        Ok((inst, interrupted))
    });
    bar.finish_and_clear();
    let wall_s = t_wall.elapsed().as_secs_f64();
    let (error, interrupted, steps, simulated) = match &result {
        Ok((inst, intr)) => (None, *intr, inst.engine().step_index(), inst.time_s()),
        Err(e) => (Some(format!("{e:#}")), false, progress.0, progress.1),
    };
    let observations: Vec<Observation> = sink
        .mcap
        .science
        .iter()
        .map(|s| Observation {
            t_s: s.t_s,
            regime: s.regime,
            ks_z_statistic: s.ks_z,
            ks_threshold: s.ks_threshold,
            cluster_z_m: s.cluster_z_m,
            granular_temperature_j: s.granular_temperature_j,
            compartment_counts: s.compartments,
        })
        .collect();
    let outcomes = proto.evaluate(&observations);
    for o in &outcomes {
        let _ = sink.protocol_event(&ProtocolEventOut {
            t_s: simulated,
            kind: if o.passed { ProtocolEvent::CHECK_PASSED } else { ProtocolEvent::CHECK_FAILED },
            step_index: 0,
            step_name: o.name.clone(),
            text: format!("measured {}; expected {}", o.measured, o.expected),
        });
    }
    // Finish the file whatever happened; after a write error (disk full) the recorder has
    // already stopped, and the error that stopped the run is the one to report.
    let (transport_report, bus_error) = sink.shutdown(std::time::Duration::from_secs(2));
    if let Some(e) = &bus_error {
        eprintln!("warning: closing the bus: {e}");
    }
    let summary = match sink.mcap.finish() {
        Ok(s) => Some(s),
        Err(e) => {
            if error.is_none() {
                eprintln!("error: finishing the recording: {e:#}");
                return Ok(3);
            }
            None
        }
    };
    let passed = error.is_none() && refused.is_none() && !interrupted && outcomes.iter().all(|o| o.passed);
    let final_regime = sink
        .mcap
        .science
        .last()
        .and_then(|s| s.regime)
        .map_or("unknown".to_string(), |r| r.name().to_string());
    let report = RunReport {
        protocol: proto.name().to_string(),
        seed,
        fidelity: fid.into(),
        engine: kind.name().into(),
        simulated_s: simulated,
        wall_s,
        real_time_factor: simulated / wall_s.max(1e-9),
        grains,
        steps,
        final_regime: final_regime.clone(),
        checks: outcomes.iter().map(|o| serde_json::to_value(o).unwrap_or_default()).collect(),
        passed,
        messages: sink.mcap.counts.clone(),
        recording: mcap_path.display().to_string(),
        error: error.clone(),
        refused_command: refused.clone(),
        pacing: (on_bus || pace == Pace::Realtime).then(|| {
            serde_json::json!({
                "pace": pace.name(),
                "real_time_factor": pacing.real_time_factor,
                "final_lag_s": pacing.lag_s,
                "max_lag_s": pacing.max_lag_s,
                "commands_received": sink.commands_received,
                "commands_rejected": sink.commands_rejected,
                "commands_max_per_poll": sink.commands_max_per_poll,
            })
        }),
        transports: transport_report.clone(),
    };
    let report_path = out.join(format!("{stem}.json"));
    if let Err(e) = std::fs::write(&report_path, serde_json::to_string_pretty(&report)?) {
        eprintln!("error: writing the report {}: {e}", report_path.display());
    }
    println!("protocol   {} ({})", proto.name(), path.display());
    println!(
        "simulated  {simulated:.3} s of {duration:.3} s, {steps} steps, {grains} grains, {} engine, {fid} fidelity, seed {seed}",
        kind.name()
    );
    println!("wall time  {wall_s:.1} s (real-time factor {:.2e})", report.real_time_factor);
    println!("regime     {final_regime} at the end");
    for o in &outcomes {
        println!(
            "check      [{}] {}: measured {}; expected {}",
            if o.passed { "pass" } else { "FAIL" },
            o.name,
            o.measured,
            o.expected
        );
    }
    match &summary {
        Some(summary) => println!(
            "recording  {} ({} messages on {} topics, {} bytes)",
            mcap_path.display(),
            summary.message_count,
            summary.topics.len(),
            summary.file_bytes
        ),
        None => println!(
            "recording  {} (stopped early: readable up to its last complete chunk)",
            mcap_path.display()
        ),
    }
    for (name, t) in &transport_report {
        println!(
            "bus        {name}: {} offered, {} sent, {} dropped, {} received",
            t["offered"], t["sent"], t["dropped"], t["received"]
        );
    }
    if on_bus || pace == Pace::Realtime {
        println!(
            "pace       {}: lag {:.2} s at the end (max {:.2} s), {} commands ({} rejected)",
            pace.name(),
            pacing.lag_s,
            pacing.max_lag_s,
            sink.commands_received,
            sink.commands_rejected
        );
    }
    println!("report     {}", report_path.display());
    if let Some(r) = &refused {
        println!("refused    {r}");
        eprintln!("error: the run does not follow its protocol: {r}");
        return Ok(1);
    }
    if let Some(e) = error {
        eprintln!("error: the run stopped: {e}");
        return Ok(3);
    }
    if interrupted {
        eprintln!("interrupted: the recording was finished cleanly up to t = {simulated:.3} s");
        return Ok(130);
    }
    Ok(if passed { 0 } else { 1 })
}
