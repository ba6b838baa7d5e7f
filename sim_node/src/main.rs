//! `sim_node`: runs an experiment protocol on the simulated SpaceGrains instrument and
//! records every sensor stream into an MCAP file (rosbag2 convention), no server needed.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use bridge::RecordingSummary;
use clap::{Parser, Subcommand};
use granular::{EngineKind, Fidelity};
use indicatif::{ProgressBar, ProgressStyle};
use msgs::catalogue::Catalogue;
use sim_node::bus::{CommandCounts, Fanout, Pace, PacingState};
use sim_node::mission::MissionEpoch;
use sim_node::protocol::{CheckOutcome, Protocol};
use sim_node::record::{McapSink, RunReport};
use sim_node::run::{
    check_events, describe_timeline, execute, run_report, Estimate, Machine, RunMonitor, RunOptions,
    RunOutcome, RunPlan,
};

mod cli;

use cli::{startup, studies, transports};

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
    /// recording is finished up to it); 130: interrupted (Ctrl-C, SIGTERM or SIGHUP; the
    /// recording and the report are finished cleanly).
    Run(RunCli),
    /// Validate a protocol as `run` would, without running it: the file, the cell and its
    /// grain placement, the gravity profile, the recording rates, and every drive command of
    /// the timeline through the drive's own validation (envelope, ramps, queue). Prints the
    /// drive commands as the twin will apply them. Exit 0: `run` would start; 2: refused,
    /// with the line and the field. It also estimates the memory, the recording's size and
    /// the wall time, and refuses a run that cannot fit this machine, as `run` does.
    Check {
        /// Protocol file.
        protocol: PathBuf,
        /// Output folder the run would write to (its free space is checked).
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Accept a run estimated to take more than 24 h of wall time.
        #[arg(long)]
        long_run: bool,
    },
    /// Run validation cases against the thesis and write the report (exit 1 if one fails).
    Validate(studies::ValidateArgs),
    /// Parameter sweeps: run, resume, export to Slurm, merge.
    #[command(subcommand)]
    Sweep(studies::SweepCommand),
}

/// `sim_node run`'s options.
#[derive(clap::Args, Debug)]
struct RunCli {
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
    /// Accept a run estimated to take more than 24 h of wall time (memory and disk are
    /// always checked).
    #[arg(long)]
    long_run: bool,
    /// Mission epoch: the UTC time of simulated t = 0 (e.g. 2027-03-14T09:30:00Z); header
    /// stamps, /clock and the MCAP log times are this plus simulated time. Overrides the
    /// protocol's `epoch`; default: the protocol's, else 1970-01-01T00:00:00Z.
    #[arg(long, value_name = "UTC", value_parser = MissionEpoch::parse)]
    epoch: Option<MissionEpoch>,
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
    /// Also serve ground software as a CCSDS / PUS-C payload (docs/pus.md): `udp:HOST:PORT`
    /// or `tcp:HOST:PORT` on the loopback (`,tm=HOST:PORT` for a fixed UDP TM destination,
    /// `,remote` to allow another address). Its TCs and TMs are recorded on `<ns>/pus/packets`.
    #[arg(long, value_name = "ENDPOINT")]
    pus: Option<String>,
    /// ROS node name.
    #[arg(long, default_value = "spacegrains_twin")]
    node_name: String,
    /// Namespace of the node and of its topics (`/clock` and `/diagnostics` stay global).
    #[arg(long, default_value = msgs::catalogue::DEFAULT_NAMESPACE)]
    namespace: String,
    /// max: as fast as the engine runs; realtime: simulated time never runs ahead of the wall
    /// clock (lag and real-time factor in /diagnostics). Default: realtime with --ros2,
    /// --zenoh or --pus, max without a bus.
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
        Command::Check { protocol, out, long_run } => match check(&protocol, &out, long_run) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("error: {e:#}");
                2
            }
        },
        Command::Validate(args) => studies::validate(args),
        Command::Sweep(cmd) => studies::sweep(cmd),
        Command::Run(args) => match run(&args) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("error: {e:#}");
                2
            }
        },
    };
    std::process::exit(code);
}

/// What `run` does before its first step, without writing anything: the protocol, the
/// engine configuration, the gravity profile and the engine (its grain placement).
fn check(path: &Path, out: &Path, long_run: bool) -> Result<()> {
    let plan = RunPlan::new(Protocol::load(path)?, &RunOptions::default())?;
    let estimate = fits_the_machine(&plan, out, long_run)?;
    startup::with_progress(|progress| plan.build_engine_reporting(&mut |s| progress.record(s)))?;
    let p = &plan.protocol;
    println!("{}: ok ({}, {:.3} s simulated)", path.display(), p.name(), p.duration_s());
    println!("  needs {}", estimate.summary());
    if let Some(e) = p.epoch() {
        println!("  mission epoch {e} (simulated t = 0)");
    }
    for line in describe_timeline(&plan.schedule) {
        println!("  {line}");
    }
    Ok(())
}

/// The run's estimate, or why it cannot fit this machine (memory, disk, and without
/// `long_run` the wall time) or cannot be stamped (past 2038): what `check` and `run` both
/// refuse.
fn fits_the_machine(plan: &RunPlan, out: &Path, long_run: bool) -> Result<Estimate> {
    let estimate = Estimate::of(plan);
    if let Some(reason) = estimate.refusal(&Machine::probe(out), long_run) {
        anyhow::bail!("{reason}");
    }
    match plan.stamp_refusal() {
        Some(e) => Err(e),
        None => Ok(estimate),
    }
}

/// `sim_node run`: plan, engine, outputs, the run, its report; the exit code.
fn run(args: &RunCli) -> Result<i32> {
    let bus = &args.bus;
    if !(0.0..=600.0).contains(&bus.bus_wait_s) {
        anyhow::bail!("--bus-wait-s {}: expected 0 to 600 seconds", bus.bus_wait_s);
    }
    let options = RunOptions {
        seed: args.seed,
        fidelity: args.fidelity,
        engine: args.engine,
        pace: bus.pace,
        on_bus: bus.ros2 || bus.zenoh.is_some() || bus.pus.is_some(),
        until_s: args.until,
        epoch: args.epoch,
    };
    let plan = RunPlan::new(Protocol::load(&args.protocol)?, &options)?;
    let estimate = fits_the_machine(&plan, &args.out, args.long_run)?;
    eprintln!(
        "{}: {} grains, {} engine, {:.3} s simulated; needs {}",
        plan.protocol.name(),
        plan.config.grain_count(),
        plan.engine.name(),
        plan.duration_s,
        estimate.summary()
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.max(1))
        .thread_name(|i| format!("engine-worker-{i}"))
        .build()?;
    // Build the engine (placement can still refuse) before anything is written.
    let engine = startup::with_progress(|progress| {
        pool.install(|| plan.build_engine_reporting(&mut |s| progress.record(s)))
    })?;
    let (mut sink, mcap_path) = open_outputs(&plan, args)?;
    if plan.on_bus && bus.bus_wait_s > 0.0 {
        std::thread::sleep(std::time::Duration::from_secs_f64(bus.bus_wait_s));
    }
    let mut console = Console::new(plan.pace);
    let outcome = pool.install(|| execute(&plan, engine, &mut sink, &mut console));
    console.bar.finish_and_clear();
    let wall_s = console.t_wall.elapsed().as_secs_f64();
    finish(&plan, &outcome, sink, wall_s, &mcap_path, &args.out)
}

/// Creates the output folder and the recording, opens the bus and the Rerun taps, and writes
/// the recording's metadata.
fn open_outputs(plan: &RunPlan, args: &RunCli) -> Result<(Fanout, PathBuf)> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mcap_path = args.out.join(format!("{}.mcap", stem(&args.protocol)));
    let catalogue = Catalogue::new(&args.bus.namespace).context("--namespace")?;
    let options = bridge::RecorderOptions {
        chunk_size_bytes: u64::from(plan.protocol.recording().chunk_size_kib.max(1)) * 1024,
        // zstd's fastest level: the camera frames dominate the bytes, and the default level
        // costs a large share of a run's CPU (measured in docs/decisions/0005-event-driven-engine.md).
        zstd_level: sim_node::record::ZSTD_LEVEL,
        // A crash loses at most this much wall time of the recording (0: chunks by size only,
        // for byte-identical files).
        max_chunk_wall: Some(plan.protocol.recording().chunk_wall_s)
            .filter(|&s| s > 0.0)
            .map(std::time::Duration::from_secs_f64),
        ..bridge::RecorderOptions::default()
    };
    let transports = transports::open_transports(&args.bus, &catalogue, plan.mission_epoch)?;
    let keys = sim_node::bus::recorded_keys(plan.topic_keys(&catalogue), args.bus.pus.is_some());
    let mut mcap = McapSink::create(&mcap_path, catalogue.clone(), &keys, options)?;
    for tap in rerun_tap::open(&args.rerun, &catalogue)? {
        mcap.add_tap(tap);
    }
    mcap.set_epoch(plan.mission_epoch);
    let mut sink = Fanout::new(mcap, transports, catalogue);
    sink.recording_mut().metadata("spacegrains", plan.metadata(&args.protocol.display().to_string()))?;
    Ok((sink, mcap_path))
}

/// The file stem of a protocol path (`run` when it has none).
fn stem(path: &Path) -> String {
    path.file_stem().map_or("run".into(), |s| s.to_string_lossy().to_string())
}

/// The console side of a run: the progress bar, and Ctrl-C as a stop request.
struct Console {
    bar: ProgressBar,
    stop: Arc<AtomicBool>,
    pace: Pace,
    t_wall: Instant,
    /// When stderr is no terminal (a batch log, a pipe) the bar is hidden: a plain line every
    /// [`PLAIN_PROGRESS_EVERY`] instead, the last one at this wall time.
    last_plain: Instant,
}

/// How often a run whose stderr is no terminal prints its progress.
const PLAIN_PROGRESS_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

impl Console {
    fn new(pace: Pace) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        {
            let stop = stop.clone();
            // A second Ctrl-C while finishing falls back to the default handler's behaviour;
            // without a handler (another one is installed) Ctrl-C still ends the process.
            let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
        }
        let bar = ProgressBar::new(1000);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {msg} ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Console { bar, stop, pace, t_wall: Instant::now(), last_plain: Instant::now() }
    }
}

impl RunMonitor for Console {
    fn progress(&mut self, t_s: f64, duration_s: f64, pacing: &PacingState) {
        let rtf = t_s / self.t_wall.elapsed().as_secs_f64().max(1e-9);
        self.bar.set_position((1000.0 * t_s / duration_s) as u64);
        let lag =
            if self.pace == Pace::Realtime { format!("  lag {:.2} s", pacing.lag_s) } else { String::new() };
        let message = format!("t = {t_s:.3}/{duration_s:.3} s  RTF {rtf:.2e}{lag}");
        if self.bar.is_hidden() && self.last_plain.elapsed() >= PLAIN_PROGRESS_EVERY {
            self.last_plain = Instant::now();
            eprintln!("run: {message}");
        }
        self.bar.set_message(message);
    }
    fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

/// Ends a run: the checks, the bus and the recording closed, the report written and printed;
/// returns the exit code.
fn finish(
    plan: &RunPlan,
    outcome: &RunOutcome,
    mut sink: Fanout,
    wall_s: f64,
    mcap_path: &Path,
    out: &Path,
) -> Result<i32> {
    let outcomes = plan.protocol.evaluate(&outcome.observations);
    check_events(&mut sink, &outcomes, outcome.simulated_s);
    // Finish the file whatever happened; after a write error (disk full) the recorder has
    // already stopped, and the error that stopped the run is the one to report.
    let (transport_report, bus_error) = sink.shutdown(std::time::Duration::from_secs(2));
    if let Some(e) = &bus_error {
        eprintln!("warning: closing the bus: {e}");
    }
    let summary = match sink.recording_mut().finish() {
        Ok(s) => Some(s),
        Err(e) if outcome.error.is_none() => {
            eprintln!("error: finishing the recording: {e:#}");
            return Ok(3);
        }
        Err(_) => None,
    };
    let report = run_report(plan, outcome, &outcomes, &sink, transport_report, wall_s, mcap_path);
    let report_path = out.join(format!("{}.json", stem(Path::new(plan.protocol.source_name()))));
    if let Err(e) = std::fs::write(&report_path, serde_json::to_string_pretty(&report)?) {
        eprintln!("error: writing the report {}: {e}", report_path.display());
    }
    print_summary(plan, &report, &outcomes, summary.as_ref(), sink.command_counts());
    println!("report     {}", report_path.display());
    Ok(exit_code(outcome, &report))
}

/// The exit code of a finished run, with its reason on stderr.
fn exit_code(outcome: &RunOutcome, report: &RunReport) -> i32 {
    if let Some(r) = &outcome.refused {
        println!("refused    {r}");
        eprintln!("error: the run does not follow its protocol: {r}");
        return 1;
    }
    if let Some(e) = &outcome.error {
        eprintln!("error: the run stopped: {e}");
        return 3;
    }
    if outcome.interrupted {
        eprintln!("interrupted: the recording was finished cleanly up to t = {:.3} s", outcome.simulated_s);
        return 130;
    }
    if report.passed {
        0
    } else {
        1
    }
}

/// The run's summary on stdout.
fn print_summary(
    plan: &RunPlan,
    report: &RunReport,
    outcomes: &[CheckOutcome],
    summary: Option<&RecordingSummary>,
    commands: CommandCounts,
) {
    let p = &plan.protocol;
    println!("protocol   {} ({})", p.name(), p.source_name());
    println!(
        "simulated  {:.3} s of {:.3} s, {} steps, {} grains, {} engine, {} fidelity, seed {}",
        report.simulated_s,
        plan.duration_s,
        report.steps,
        report.grains,
        report.engine,
        report.fidelity,
        report.seed
    );
    if let Some(e) = &report.mission_epoch {
        println!("epoch      {e} (mission time = epoch + simulated time)");
    }
    println!("wall time  {:.1} s (real-time factor {:.2e})", report.wall_s, report.real_time_factor);
    println!("regime     {} at the end", report.final_regime);
    for o in outcomes {
        let verdict = if o.passed { "pass" } else { "FAIL" };
        println!("check      [{verdict}] {}: measured {}; expected {}", o.name, o.measured, o.expected);
    }
    match summary {
        Some(s) => println!(
            "recording  {} ({} messages on {} topics, {} bytes)",
            report.recording,
            s.message_count,
            s.topics.len(),
            s.file_bytes
        ),
        None => println!(
            "recording  {} (stopped early: readable up to its last complete chunk)",
            report.recording
        ),
    }
    for (name, t) in &report.transports {
        println!(
            "bus        {name}: {} offered, {} sent, {} dropped, {} received",
            t["offered"], t["sent"], t["dropped"], t["received"]
        );
    }
    if let Some(pacing) = &report.pacing {
        println!(
            "pace       {}: lag {:.2} s at the end (max {:.2} s), {} commands ({} rejected)",
            plan.pace.name(),
            pacing["final_lag_s"].as_f64().unwrap_or(f64::NAN),
            pacing["max_lag_s"].as_f64().unwrap_or(f64::NAN),
            commands.received,
            commands.rejected
        );
    }
}
