//! `bridge`: the twin's bridge tools. `bridge record` records what it hears on the bus into
//! MCAP (rosbag2 convention; logic in `bridge::record_cmd`); `bridge replay FILE.mcap` replays a
//! recording onto the bus, into a new MCAP file and/or into Rerun (logic in `bridge::replay`).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use bridge::bus::Transport;
use bridge::replay::{self, BusSink, McapCopySink, ReplayOptions, ReplaySink, TopicFilter};
use bridge::{BusConfig, Listener};
use clap::{Args, Parser, Subcommand};
use msgs::catalogue::Catalogue;

/// The SpaceGrains twin's bridge tools.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Record what the bus carries into an MCAP file (rosbag2 convention) until Ctrl-C or
    /// --duration. Exit code 0: the file is finished; 2: bad arguments or setup; 3: an error
    /// stopped the recording (the file is finished up to it when possible).
    Record {
        /// Listen on ROS 2 over DDS (domain from ROS_DOMAIN_ID, default 0).
        #[arg(long)]
        ros2: bool,
        /// Listen over Zenoh with this Zenoh configuration file.
        #[arg(long, value_name = "CONFIG")]
        zenoh: Option<PathBuf>,
        /// Output file.
        #[arg(long)]
        out: PathBuf,
        /// Stop after this many seconds (wall clock).
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Namespace of the twin to record.
        #[arg(long, default_value = msgs::catalogue::DEFAULT_NAMESPACE)]
        namespace: String,
        /// Node name of the recorder.
        #[arg(long, default_value = "spacegrains_recorder")]
        node_name: String,
    },
    /// Replay an MCAP recording (the twin's, or any in the rosbag2 convention) onto the bus, into
    /// a new MCAP file (--to-mcap) and/or into Rerun (--rerun-save / --rerun-connect). A damaged
    /// file replays up to where it can be read, and says where it stopped. Exit code 0: done; 2:
    /// bad input (nothing replayed); 3: stopped on an error; 4: the file was damaged (what was
    /// readable was replayed).
    Replay(ReplayArgs),
    /// Write the XTCE 1.2 mission database of the PUS gateway (every TM packet it sends and TC
    /// it takes; docs/pus.md). The repository ships it as spacegrains.xtce.xml.
    Xtce {
        /// Output file.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args, Debug)]
struct ReplayArgs {
    /// The recording.
    file: PathBuf,
    /// Rate factor against the recorded timing, 0.1 … 10.
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    rate: f64,
    /// As fast as possible (no timing).
    #[arg(long)]
    fast: bool,
    /// Start this many seconds after the recording's first message.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    start: f64,
    /// End this many seconds after the recording's first message (exclusive).
    #[arg(long, value_name = "S")]
    end: Option<f64>,
    /// Topics to replay (repeatable): a name, or a prefix ending in `*`. Default: all.
    #[arg(long = "topic", value_name = "PATTERN")]
    topics: Vec<String>,
    /// Topics to leave out (repeatable), same patterns.
    #[arg(long = "exclude", value_name = "PATTERN")]
    exclude: Vec<String>,
    /// Loop until interrupted (Ctrl-C): onto the bus or a Rerun viewer. Not with --to-mcap or
    /// --rerun-save, which would write a file without end (it would fill the disk).
    #[arg(long = "loop", conflicts_with_all = ["to_mcap", "rerun_save"])]
    looping: bool,
    /// Namespace of the catalogue topics (for the bus and Rerun).
    #[arg(long, default_value = msgs::catalogue::DEFAULT_NAMESPACE)]
    namespace: String,
    /// Write the replayed window into a new MCAP file (same schemas, channel metadata and
    /// messages byte for byte).
    #[arg(long, value_name = "OUT.mcap")]
    to_mcap: Option<PathBuf>,
    /// Publish onto ROS 2 over DDS (domain from ROS_DOMAIN_ID, default 0).
    #[arg(long)]
    ros2: bool,
    /// Publish over Zenoh (rmw_zenoh keys) with this Zenoh configuration file.
    #[arg(long, value_name = "CONFIG")]
    zenoh: Option<PathBuf>,
    /// Node name on the bus.
    #[arg(long, default_value = "spacegrains_replay")]
    node_name: String,
    /// With a bus: seconds to wait after joining it before the first message, so that
    /// subscribers discover the replay and receive the very first messages (0 to 600). With
    /// --wait-subscribers, the longest wait.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    bus_wait_s: f64,
    /// With a bus: start as soon as every replayed topic has at least N subscribers on each
    /// transport that can tell (DDS: readers discovered; Zenoh cannot tell and waits
    /// --bus-wait-s), or after --bus-wait-s with a warning naming the topics still without.
    #[arg(long, default_value_t = 0, value_name = "N")]
    wait_subscribers: usize,
    /// With --wait-subscribers: seconds to wait more once the subscribers are there (0 to 60),
    /// before the first message. Discovery is two-sided: the replay sees a reader before that
    /// reader has matched the replay's writers, and a volatile reader misses what was published
    /// before it matched. Like `ros2 bag play --delay`.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    settle_s: f64,
    #[command(flatten)]
    rerun: RerunArgs,
}

/// Rerun output (builds with the `rerun` feature).
#[derive(Args, Debug)]
struct RerunArgs {
    /// Save the views into an .rrd file.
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

/// `bridge xtce --out FILE`.
fn xtce(out: &std::path::Path) -> Result<()> {
    #[cfg(feature = "pus")]
    {
        std::fs::write(out, bridge::pus::xtce::document())
            .with_context(|| format!("writing {}", out.display()))
    }
    #[cfg(not(feature = "pus"))]
    {
        anyhow::bail!("{}: this build has no `pus` feature", out.display())
    }
}

fn main() {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Record { ros2, zenoh, out, duration, namespace, node_name } => {
            match record(ros2, zenoh, out, duration, &namespace, &node_name) {
                Ok(code) => code,
                Err(e) => {
                    eprintln!("error: {e:#}");
                    2
                }
            }
        }
        Command::Xtce { out } => match xtce(&out) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("error: {e:#}");
                2
            }
        },
        Command::Replay(args) => match replay_cmd(args) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("error: {e:#}");
                if e.downcast_ref::<replay::ReplayError>().is_some_and(|r| {
                    matches!(
                        r,
                        replay::ReplayError::Open { .. }
                            | replay::ReplayError::Empty { .. }
                            | replay::ReplayError::NotMcap { .. }
                            | replay::ReplayError::Invalid { .. }
                    )
                }) {
                    2
                } else {
                    3
                }
            }
        },
    };
    std::process::exit(code);
}

/// How long the replay waits, at the end, for the transports to send what they still queue.
const BUS_FLUSH: Duration = Duration::from_secs(5);

/// The bus transports asked for (`--ros2`, `--zenoh CONFIG`), sharing one [`BusConfig`].
fn open_transports(args: &ReplayArgs, catalogue: &Catalogue) -> Result<Vec<Box<dyn Transport>>> {
    if !args.ros2 && args.zenoh.is_none() {
        return Ok(Vec::new());
    }
    let cfg = BusConfig::from_env(&args.node_name, catalogue.namespace())?;
    Ok(bridge::transports::open_transports(&cfg, args.ros2, args.zenoh.as_deref(), catalogue)?)
}

#[cfg(feature = "rerun")]
fn open_rerun(args: &RerunArgs, catalogue: &Catalogue) -> Result<Vec<bridge::rerun_sink::RerunLogger>> {
    use bridge::rerun_sink::{RerunLogger, RerunOptions, RerunTarget};
    let options = RerunOptions {
        grains_every: args.rerun_grains_every,
        image_rate_hz: args.rerun_image_hz,
        scalar_rate_hz: args.rerun_scalar_hz,
        ..RerunOptions::default()
    };
    let mut loggers = Vec::new();
    if let Some(path) = &args.rerun_save {
        loggers.push(RerunLogger::new(&RerunTarget::Save(path.clone()), catalogue, options.clone())?);
    }
    if let Some(addr) = &args.rerun_connect {
        loggers.push(RerunLogger::new(&RerunTarget::connect(Some(addr)), catalogue, options)?);
    }
    Ok(loggers)
}

#[cfg(not(feature = "rerun"))]
fn open_rerun(args: &RerunArgs, _catalogue: &Catalogue) -> Result<Vec<NoRerun>> {
    if args.rerun_save.is_some() || args.rerun_connect.is_some() {
        bail!("this bridge was built without the `rerun` feature (cargo build -p bridge --features rerun)");
    }
    Ok(Vec::new())
}

/// Stands in for the Rerun logger in a build without the `rerun` feature (never constructed).
#[cfg(not(feature = "rerun"))]
enum NoRerun {}

#[cfg(not(feature = "rerun"))]
impl ReplaySink for NoRerun {
    fn name(&self) -> &'static str {
        match *self {}
    }
    fn message(
        &mut self,
        _msg: &replay::ReplayMessage<'_>,
        _loop_offset_ns: u64,
    ) -> Result<(), replay::ReplayError> {
        match *self {}
    }
}

/// The wait before the first message on the bus: `--bus-wait-s`, or with `--wait-subscribers`
/// until the subscribers are there (at most `--bus-wait-s`).
fn wait_for_bus(bus: &BusSink, args: &ReplayArgs, topics: &TopicFilter) -> Result<()> {
    let wait = Duration::from_secs_f64(args.bus_wait_s);
    if args.wait_subscribers == 0 {
        std::thread::sleep(wait);
        return Ok(());
    }
    // The topics that have messages to replay (a channel may have none, e.g. /diagnostics).
    let mut names = std::collections::BTreeSet::new();
    replay::read_mcap_file(&args.file, |ev| {
        if let replay::McapEvent::Message(m) = ev {
            if topics.keeps(&m.channel.topic) && !names.contains(&m.channel.topic) {
                names.insert(m.channel.topic.clone());
            }
        }
        Ok(replay::Flow::Continue)
    })?;
    let names: Vec<String> = names.into_iter().collect();
    let t0 = std::time::Instant::now();
    let missing = bus.wait_for_subscribers(&names, args.wait_subscribers, wait);
    if missing.is_empty() {
        let found_s = t0.elapsed().as_secs_f64();
        // The readers found must also match the replay's writers (and, when reliable, hear
        // their first heartbeat) before the first message.
        std::thread::sleep(Duration::from_secs_f64(args.settle_s));
        eprintln!(
            "subscribers: {} on each replayed topic after {found_s:.2} s; first message {:.2} s later (--settle-s)",
            args.wait_subscribers, args.settle_s
        );
    } else {
        eprintln!(
            "warning: after {:.1} s, fewer than {} subscribers on: {}",
            args.bus_wait_s,
            args.wait_subscribers,
            missing.join(", ")
        );
    }
    Ok(())
}

/// Sets a flag on Ctrl-C, SIGTERM or SIGHUP and returns it.
fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // Best effort: without the handler Ctrl-C still ends the process, only less cleanly.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    stop
}

/// The replay options of the command line, checked, with `--bus-wait-s` and `--settle-s`.
fn replay_options(args: &ReplayArgs, stop: Arc<AtomicBool>) -> Result<ReplayOptions> {
    let options = ReplayOptions {
        rate: (!args.fast).then_some(args.rate),
        start_s: args.start,
        end_s: args.end,
        topics: TopicFilter { include: args.topics.clone(), exclude: args.exclude.clone() },
        passes: if args.looping { 0 } else { 1 },
        stop: Some(stop),
    };
    options.validate()?;
    for (what, value, max_s, reason) in [
        ("--bus-wait-s", args.bus_wait_s, 600.0, "0 to 600 seconds"),
        ("--settle-s", args.settle_s, 60.0, "0 to 60 seconds"),
    ] {
        if !(0.0..=max_s).contains(&value) {
            return Err(replay::ReplayError::Invalid { what, value: value.to_string(), reason }.into());
        }
    }
    Ok(options)
}

/// Whether the command line names at least one sink (MCAP copy, bus or Rerun).
fn has_sink(args: &ReplayArgs) -> bool {
    args.to_mcap.is_some()
        || args.ros2
        || args.zenoh.is_some()
        || args.rerun.rerun_save.is_some()
        || args.rerun.rerun_connect.is_some()
}

/// Flushes and closes the bus transports; returns the report lines (messages not published,
/// per-transport counts). A transport that fails to close is warned about on stderr.
fn close_bus(bus: BusSink) -> Vec<String> {
    let mut bus_lines = Vec::new();
    for (topic, n) in &bus.not_on_bus {
        bus_lines.push(format!("bus        {topic}: {n} messages not published (not in the catalogue)"));
    }
    for mut t in bus.into_transports() {
        match t.shutdown(BUS_FLUSH) {
            Ok(s) => bus_lines.push(format!(
                "bus        {}: offered {}, sent {}, dropped {}",
                t.name(),
                s.offered,
                s.sent,
                s.dropped
            )),
            Err(e) => eprintln!("warning: closing {}: {e}", t.name()),
        }
    }
    bus_lines
}

/// The wall-clock time (ns since the Unix epoch) at which the schedule started.
fn schedule_origin_unix_ns(start: std::time::Instant) -> Option<u64> {
    let since = std::time::Instant::now().saturating_duration_since(start);
    std::time::SystemTime::now().checked_sub(since).and_then(|t| {
        t.duration_since(std::time::UNIX_EPOCH).ok().and_then(|d| u64::try_from(d.as_nanos()).ok())
    })
}

/// Prints what was replayed (window, schedule origin, timing, MCAP copy, bus lines) and
/// returns the exit code: 4 if the recording was damaged, else 0.
fn print_report(
    report: &replay::ReplayReport,
    args: &ReplayArgs,
    copy: Option<&McapCopySink>,
    bus_lines: &[String],
) -> i32 {
    let (a, b) = report.window_ns;
    println!(
        "replayed   {} messages on {} topics, window {:.6} … {:.6} s, {} pass(es)",
        report.messages,
        report.per_topic.len(),
        a as f64 * 1e-9,
        b as f64 * 1e-9,
        report.passes
    );
    if let Some(start) = report.schedule_start {
        // The schedule's origin on the wall clock, for receivers that time what they get.
        if let Some(ns) = schedule_origin_unix_ns(start) {
            println!("schedule   window start due at unix time {ns} ns");
        }
    }
    if let Some(l) = report.lateness {
        println!(
            "timing     late by median {:.3} ms, p90 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            l.median_s * 1e3,
            l.p90_s * 1e3,
            l.p99_s * 1e3,
            l.max_s * 1e3
        );
    }
    if let (Some(c), Some(out)) = (copy, &args.to_mcap) {
        println!("to-mcap    {} ({} messages)", out.display(), c.messages);
    }
    for line in bus_lines {
        println!("{line}");
    }
    if let Some(t) = &report.truncated {
        eprintln!("warning: {}: damaged recording, {t}", args.file.display());
        return 4;
    }
    0
}

/// `bridge replay`: opens the sinks asked for, replays the recording into them, reports.
fn replay_cmd(args: ReplayArgs) -> Result<i32> {
    let options = replay_options(&args, stop_on_ctrl_c())?;
    if !has_sink(&args) {
        // Bad arguments, found before the file is read or any bus joined.
        eprintln!(
            "error: nothing to replay into: give --to-mcap, --rerun-save, --rerun-connect, --ros2 or --zenoh CONFIG"
        );
        return Ok(2);
    }
    let catalogue =
        Catalogue::new(&args.namespace).with_context(|| format!("--namespace {}", args.namespace))?;
    // Open, empty or not MCAP: refused (exit code 2) before any bus is joined. The replay
    // streams the file: it is never read into memory whole.
    replay::check_file(&args.file)?;

    let transports = open_transports(&args, &catalogue)?;
    let mut bus = (!transports.is_empty()).then(|| BusSink::new(transports, catalogue.clone()));
    let mut copy = args.to_mcap.as_deref().map(McapCopySink::new);
    let mut rerun = open_rerun(&args.rerun, &catalogue)?;
    if let Some(b) = bus.as_ref() {
        wait_for_bus(b, &args, &options.topics)?;
    }
    let mut sinks: Vec<&mut dyn ReplaySink> = Vec::new();
    if let Some(b) = bus.as_mut() {
        sinks.push(b);
    }
    if let Some(c) = copy.as_mut() {
        sinks.push(c);
    }
    for r in rerun.iter_mut() {
        sinks.push(r);
    }
    if sinks.is_empty() {
        // Every sink asked for is open (`has_sink` above), so this is a bug, reported as one.
        bail!("internal error: no sink open although one was asked for");
    }
    let result = replay::replay_file(&args.file, &options, &mut sinks);
    drop(sinks);
    // Whatever happened, flush what the transports still queue (reliable readers get the last
    // messages) before the process ends.
    let bus_lines = bus.take().map(close_bus).unwrap_or_default();
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            for line in &bus_lines {
                eprintln!("{line}");
            }
            return Err(e.into());
        }
    };
    Ok(print_report(&report, &args, copy.as_ref(), &bus_lines))
}

fn record(
    ros2: bool,
    zenoh: Option<PathBuf>,
    out: PathBuf,
    duration: Option<f64>,
    namespace: &str,
    node_name: &str,
) -> Result<i32> {
    let duration = match duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(Duration::from_secs_f64(d)),
        Some(d) => bail!("--duration {d}: expected a positive number of seconds"),
        None => None,
    };
    let catalogue = Catalogue::new(namespace).context("--namespace")?;
    let cfg = BusConfig::from_env(node_name, catalogue.namespace())?;
    let mut listeners: Vec<Box<dyn Listener>> =
        bridge::transports::open_listeners(&cfg, ros2, zenoh.as_deref(), &catalogue)?;
    if listeners.is_empty() {
        bail!("nothing to listen to: give --ros2 and/or --zenoh CONFIG");
    }
    let stop = stop_on_ctrl_c();
    eprintln!("recording {} into {} (Ctrl-C to finish)", catalogue.namespace(), out.display());
    match bridge::record_cmd::record(&mut listeners, &catalogue, &out, duration, &stop) {
        Ok(r) => {
            println!(
                "recording  {} ({} messages on {} topics, {} bytes, {:.1} s)",
                out.display(),
                r.summary.message_count,
                r.summary.topics.len(),
                r.summary.file_bytes,
                r.wall_s
            );
            for (name, d) in &r.discarded {
                println!("listener   {name}: {d} discarded");
            }
            Ok(0)
        }
        Err(e) => {
            eprintln!("error: {e}");
            Ok(3)
        }
    }
}
