//! Opens the transports `sim_node run` was asked for (`--ros2`, `--zenoh CONFIG`).

use anyhow::{Context, Result};
use bridge::{BusConfig, Transport};
use msgs::catalogue::Catalogue;

use super::BusArgs;

/// One transport per bus option, all sharing one [`BusConfig`] (domain from ROS_DOMAIN_ID).
pub fn open_transports(bus: &BusArgs, catalogue: &Catalogue) -> Result<Vec<Box<dyn Transport>>> {
    let mut out: Vec<Box<dyn Transport>> = Vec::new();
    if !bus.ros2 && bus.zenoh.is_none() {
        return Ok(out);
    }
    let cfg = BusConfig::from_env(&bus.node_name, catalogue.namespace())?;
    if bus.ros2 {
        out.push(open_dds(&cfg, catalogue)?);
    }
    if let Some(config) = &bus.zenoh {
        out.push(open_zenoh(&cfg, config, catalogue)?);
    }
    Ok(out)
}

#[cfg(feature = "zenoh")]
fn open_zenoh(
    cfg: &BusConfig,
    config: &std::path::Path,
    catalogue: &Catalogue,
) -> Result<Box<dyn Transport>> {
    let t = bridge::zenoh::ZenohTransport::open(cfg, config, catalogue)
        .with_context(|| format!("--zenoh {}", config.display()))?;
    Ok(Box::new(t))
}

#[cfg(not(feature = "zenoh"))]
fn open_zenoh(
    _cfg: &BusConfig,
    config: &std::path::Path,
    _catalogue: &Catalogue,
) -> Result<Box<dyn Transport>> {
    anyhow::bail!("--zenoh {}: this sim_node was built without the `zenoh` feature", config.display())
}

#[cfg(feature = "dds")]
fn open_dds(cfg: &BusConfig, catalogue: &Catalogue) -> Result<Box<dyn Transport>> {
    let t = bridge::dds::DdsTransport::open(cfg, catalogue).context("--ros2")?;
    Ok(Box::new(t))
}

#[cfg(not(feature = "dds"))]
fn open_dds(_cfg: &BusConfig, _catalogue: &Catalogue) -> Result<Box<dyn Transport>> {
    anyhow::bail!("--ros2: this sim_node was built without the `dds` feature")
}
