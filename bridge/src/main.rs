//! `bridge`: the twin's bridge command. `bridge record` records what it hears on the bus into
//! MCAP (rosbag2 convention); the logic lives in `bridge::record_cmd`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use bridge::{BusConfig, Listener};
use clap::{Parser, Subcommand};
use msgs::catalogue::Catalogue;

/// The SpaceGrains twin's bridge.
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
    };
    std::process::exit(code);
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
    let mut listeners: Vec<Box<dyn Listener>> = Vec::new();
    if ros2 {
        listeners.push(open_dds(&cfg, &catalogue)?);
    }
    if let Some(config) = zenoh {
        listeners.push(open_zenoh(&cfg, &config, &catalogue)?);
    }
    if listeners.is_empty() {
        bail!("nothing to listen to: give --ros2 and/or --zenoh CONFIG");
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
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

#[cfg(feature = "dds")]
fn open_dds(cfg: &BusConfig, catalogue: &Catalogue) -> Result<Box<dyn Listener>> {
    Ok(Box::new(bridge::dds::DdsListener::open(cfg, catalogue).context("--ros2")?))
}

#[cfg(not(feature = "dds"))]
fn open_dds(_cfg: &BusConfig, _catalogue: &Catalogue) -> Result<Box<dyn Listener>> {
    bail!("--ros2: this bridge was built without the `dds` feature")
}

#[cfg(feature = "zenoh")]
fn open_zenoh(cfg: &BusConfig, config: &std::path::Path, catalogue: &Catalogue) -> Result<Box<dyn Listener>> {
    let l = bridge::zenoh::ZenohListener::open(cfg, config, catalogue)
        .with_context(|| format!("--zenoh {}", config.display()))?;
    Ok(Box::new(l))
}

#[cfg(not(feature = "zenoh"))]
fn open_zenoh(
    _cfg: &BusConfig,
    config: &std::path::Path,
    _catalogue: &Catalogue,
) -> Result<Box<dyn Listener>> {
    bail!("--zenoh {}: this bridge was built without the `zenoh` feature", config.display())
}
