//! Opens the transports `sim_node run` was asked for (`--ros2`, `--zenoh CONFIG`).

use anyhow::{Context, Result};
use bridge::{BusConfig, Transport};
use msgs::catalogue::Catalogue;

use crate::BusArgs;

/// One transport per bus option, all sharing one [`BusConfig`] (domain from ROS_DOMAIN_ID).
pub fn open_transports(bus: &BusArgs, catalogue: &Catalogue) -> Result<Vec<Box<dyn Transport>>> {
    if !bus.ros2 && bus.zenoh.is_none() {
        return Ok(Vec::new());
    }
    let cfg = BusConfig::from_env(&bus.node_name, catalogue.namespace())?;
    bridge::transports::open_transports(&cfg, bus.ros2, bus.zenoh.as_deref(), catalogue)
        .context("--ros2/--zenoh")
}
